//! `sld engrave`, `sld stream`, `sld sim` and `sld ports` as a user runs them: separate
//! processes talking over a real pseudo-terminal.

mod support;

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use std::path::Path;

use sld::grbl::device::{DeviceConfig, Faults};
use sld::grbl::job::Job;
use sld::grbl::sim::{Sim, SimOptions};
use sld::machine::Profile;
use support::{SimProcess, sld, text};

/// The lines `sld export --format gcode` writes for the same job, as the driver sends them.
fn exported_lines(dir: &std::path::Path, extra: &[&str]) -> usize {
    let out = dir.join("job.gcode");
    let mut args = vec![
        "export",
        "fixtures/horse.sld.json",
        "--format",
        "gcode",
        "--machine",
        "ortur-lm2-pro",
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    assert!(sld(&args).status.success());
    let text = std::fs::read_to_string(out).unwrap();
    text.lines()
        .filter(|l| !sld::gcode::parse::compact(l).unwrap().is_empty())
        .count()
}

#[test]
fn engrave_streams_a_drawing_to_sld_sim() {
    let sim = SimProcess::start_with(&["--machine", "ortur-lm2-pro", "--time-scale", "50"]);
    let out = sld(&[
        "engrave",
        "fixtures/horse.sld.json",
        "--machine",
        "ortur-lm2-pro",
        "--width-mm",
        "60",
        "--port",
        &sim.port,
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("machine idle"));
    let dir = tempfile::tempdir().unwrap();
    let expected = exported_lines(dir.path(), &["--width-mm", "60"]);
    let report = sim.wait_for(&format!("{expected} lines accepted"));
    assert!(report.contains("0 bytes lost"), "{report}");
    assert!(report.contains("0 errors"), "{report}");
    assert!(report.contains("laser off"), "{report}");

    // Resuming at line 100 sends the preamble, then line 100 to the end.
    let out = sld(&[
        "engrave",
        "fixtures/horse.sld.json",
        "--machine",
        "ortur-lm2-pro",
        "--width-mm",
        "60",
        "--port",
        &sim.port,
        "--from-line",
        "100",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let settings = Profile::load("ortur-lm2-pro").unwrap().grbl.unwrap();
    let gcode = std::fs::read_to_string(dir.path().join("job.gcode")).unwrap();
    let job = Job::from_gcode(&gcode, Path::new("job.gcode"), &settings, None).unwrap();
    let from = job.lines.iter().position(|l| l.source >= 100).unwrap();
    let resumed = job.resume_from(from, &settings).lines.len();
    assert!(resumed < job.lines.len());
    sim.wait_for(&format!("{} lines accepted", expected + resumed));
}

#[test]
fn dry_run_prints_the_estimate_without_a_port() {
    let out = sld(&[
        "engrave",
        "fixtures/horse.sld.json",
        "--machine",
        "ortur-lm2-pro",
        "--dry-run",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("nothing sent"), "{stdout}");
    assert!(stdout.contains("total"), "{stdout}");
}

/// `sld stream` on `gcode` with a port that does not exist: it must fail (exit 1) on the job
/// itself, before it opens the port. Returns the message.
fn stream_refused(name: &str, gcode: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let job = dir.path().join(name);
    std::fs::write(&job, gcode).unwrap();
    let out = sld(&[
        "stream",
        job.to_str().unwrap(),
        "--machine",
        "ortur-lm2-pro",
        "--port",
        "/dev/nonexistent-port",
    ]);
    assert_eq!(out.status.code(), Some(1));
    text(&out.stderr)
}

#[test]
fn stream_refuses_a_line_grbl_would_reject_before_opening_the_port() {
    let err = stream_refused(
        "bad.gcode",
        "G21 G90\nM4 S100\nG1 X10 Y10 F1000\nG1 X20 Q5\nM5\n",
    );
    assert!(err.contains("bad.gcode: line 4"), "{err}");
    assert!(err.contains("error:20"), "{err}");
}

#[test]
fn stream_refuses_a_job_off_the_bed() {
    let err = stream_refused("big.gcode", "G21 G90\nM4 S100\nG1 X500 Y10 F1000\nM5\n");
    assert!(err.contains("100.000 mm past X400"), "{err}");
}

#[test]
fn a_missing_port_is_a_clear_error() {
    let out = sld(&[
        "engrave",
        "fixtures/horse.sld.json",
        "--machine",
        "ortur-lm2-pro",
        "--port",
        "/dev/nonexistent-port",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("/dev/nonexistent-port: cannot open"));
}

fn laser_sim(time_scale: f64) -> Sim {
    let p = Profile::load("ortur-lm2-pro").unwrap();
    Sim::start(SimOptions {
        device: DeviceConfig {
            settings: p.grbl.unwrap(),
            travel: p.bed.map(|b| [b.width_mm, b.height_mm]),
            locked: false,
            faults: Faults::default(),
        },
        time_scale,
        baud: Some(115_200),
    })
    .unwrap()
}

/// Starts `sld engrave` on the horse against `sim` and waits until the laser fires.
fn engrave_until_burning(sim: &Sim) -> Child {
    let child = Command::new(env!("CARGO_BIN_EXE_sld"))
        .args([
            "engrave",
            "fixtures/horse.sld.json",
            "--machine",
            "ortur-lm2-pro",
            "--width-mm",
            "150",
            "--port",
            sim.path(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let end = Instant::now() + Duration::from_secs(20);
    while !sim.device().laser_on() {
        assert!(Instant::now() < end, "the job never started");
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

fn ctrl_c(child: &Child) {
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

#[test]
fn ctrl_c_stops_the_machine_and_names_the_resume_line() {
    let sim = laser_sim(1.0);
    let child = engrave_until_burning(&sim);
    std::thread::sleep(Duration::from_millis(500));
    ctrl_c(&child);
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.contains("Ctrl-C"), "{err}");
    assert!(err.contains("--from-line"), "{err}");
    assert!(err.contains("laser off"), "{err}");
    assert!(sim.wait_quiet(Duration::from_secs(5)));
    let d = sim.device();
    assert!(!d.moving());
    assert!(!d.laser_on());
    assert!(d.record.resets >= 1);
}

#[test]
fn a_second_ctrl_c_exits_at_once_after_the_feed_hold() {
    // Slow time: the hold takes 0.2 s of real time to decelerate, so the second Ctrl-C comes
    // while the driver still waits for it.
    let sim = laser_sim(0.1);
    let child = engrave_until_burning(&sim);
    ctrl_c(&child);
    std::thread::sleep(Duration::from_millis(50));
    ctrl_c(&child);
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("exiting at once"));
    // The feed hold went out before the exit: the machine stops, dark.
    std::thread::sleep(Duration::from_millis(600));
    let d = sim.device();
    assert!(!d.moving(), "{:?}", d.state());
    assert!(!d.laser_on());
}

#[test]
fn ports_lists_without_failing() {
    let out = sld(&["ports"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
}

#[test]
fn a_machine_work_origin_that_puts_the_job_off_the_bed_refuses_it_before_a_line_moves() {
    let sim = SimProcess::start_with(&["--machine", "ortur-lm2-pro", "--time-scale", "50"]);
    // Someone set the work origin at X350 (G54 lives in the controller's EEPROM).
    let dir = tempfile::tempdir().unwrap();
    let origin = dir.path().join("origin.gcode");
    std::fs::write(&origin, "G0 X350 Y0\nG10 L20 P1 X0 Y0\n").unwrap();
    let out = sld(&[
        "stream",
        origin.to_str().unwrap(),
        "--machine",
        "ortur-lm2-pro",
        "--port",
        &sim.port,
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let before = sim.accepted().len();
    // The horse at 100 mm fits the 400 mm bed from X0, not from X350.
    let out = sld(&[
        "engrave",
        "fixtures/horse.sld.json",
        "--machine",
        "ortur-lm2-pro",
        "--port",
        &sim.port,
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.contains("leaves the 400 x 430 mm bed"), "{err}");
    assert!(err.contains("work origin is at X350.000"), "{err}");
    assert_eq!(sim.accepted().len(), before, "nothing was sent");
}

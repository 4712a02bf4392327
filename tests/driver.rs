//! The GRBL driver against the simulated controller over a real pseudo-terminal: the host
//! opens the device by its path, as it would a USB serial port.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use sld::grbl::device::{DeviceConfig, DeviceState, Faults};
use sld::grbl::job::Job;
use sld::grbl::link::Link;
use sld::grbl::sim::{Sim, SimOptions};
use sld::grbl::stream::{
    Driver, LaserModeNeed, OnError, Protocol, Stop, StreamError, StreamOptions,
};
use sld::machine::Profile;
use tokio_serial::SerialPortBuilderExt;

fn profile() -> Profile {
    Profile::load("ortur-lm2-pro").unwrap()
}

fn config(faults: Faults) -> DeviceConfig {
    let p = profile();
    DeviceConfig {
        settings: p.grbl.unwrap(),
        travel: p.bed.map(|b| [b.width_mm, b.height_mm]),
        locked: false,
        faults,
    }
}

fn sim_with(device: DeviceConfig, time_scale: f64) -> Sim {
    Sim::start(SimOptions {
        device,
        time_scale,
        baud: None,
    })
    .unwrap()
}

fn sim(faults: Faults, time_scale: f64) -> Sim {
    sim_with(config(faults), time_scale)
}

fn fault(spec: &str) -> Faults {
    let mut f = Faults::default();
    f.add(spec).unwrap();
    f
}

/// The stop report of a job that must stop.
fn stopped(result: Result<sld::grbl::stream::Summary, StreamError>) -> Stop {
    match result {
        Err(StreamError::Stopped(stop)) => stop,
        other => panic!("expected the job to stop, got {other:?}"),
    }
}

/// After a stop the device itself must be still and dark.
fn assert_safe(sim: &Sim) {
    assert!(sim.wait_quiet(Duration::from_secs(5)), "device still busy");
    let d = sim.device();
    assert!(!d.moving(), "device still moving: {:?}", d.state());
    assert!(!d.laser_on(), "laser still on");
}

/// A spiral of `n` short laser moves inside the bed.
fn spiral_gcode(n: usize) -> String {
    let mut s = String::from("G21 G90\nM4 S400\nG0 X200 Y200\nG1 F3000\n");
    for i in 0..n {
        let t = i as f64 * 0.05;
        let r = 5.0 + i as f64 * 0.015;
        s.push_str(&format!(
            "X{:.3} Y{:.3}\n",
            200.0 + r * t.cos(),
            200.0 + r * t.sin()
        ));
    }
    s.push_str("M5\nG0 X0 Y0\n");
    s
}

fn job(text: &str) -> Job {
    let p = profile();
    Job::from_gcode(
        text,
        Path::new("test.gcode"),
        &p.grbl.unwrap(),
        p.bed.as_ref(),
    )
    .unwrap()
}

fn options() -> StreamOptions {
    StreamOptions {
        timeout: Duration::from_secs(2),
        ..StreamOptions::default()
    }
}

async fn stream(
    sim: &Sim,
    job: &Job,
    options: StreamOptions,
    cancel: Arc<AtomicBool>,
) -> Result<sld::grbl::stream::Summary, StreamError> {
    let port = tokio_serial::new(sim.path(), 115_200)
        .open_native_async()
        .expect("open the pseudo-terminal by its path");
    let mut link = Link::new(port, Duration::from_secs(2));
    let mut driver = Driver::new(&mut link, options, cancel);
    let settings = profile().grbl.unwrap();
    driver
        .connect(&settings, LaserModeNeed::of(&profile(), job), &mut |_| {})
        .await?;
    driver.run(job, &mut |_| {}).await
}

fn sent_lines(job: &Job) -> Vec<String> {
    job.lines.iter().map(|l| l.text.clone()).collect()
}

#[tokio::test]
async fn ten_thousand_lines_run_once_each_in_order_without_overflow() {
    let sim = sim(Faults::default(), 500.0);
    let job = job(&spiral_gcode(10_000));
    let summary = stream(&sim, &job, options(), Arc::default()).await.unwrap();
    assert_eq!(summary.lines, job.lines.len());
    let d = sim.device();
    assert_eq!(d.record.accepted, sent_lines(&job));
    assert_eq!(d.record.overflow_bytes, 0);
    assert_eq!(d.state(), DeviceState::Idle);
    assert!(!d.laser_on());
}

#[tokio::test]
async fn a_refused_line_stops_the_job_with_feed_hold_and_reset() {
    // Line 500 of the G-code the device receives is refused; the job's own line numbers
    // count the same lines (the driver sends no G-code of its own before the job).
    let sim = sim(fault("error-at=500:33"), 20.0);
    let job = job(&spiral_gcode(2_000));
    let stop = stopped(stream(&sim, &job, options(), Arc::default()).await);
    assert!(stop.reason.contains("error:33"), "{}", stop.reason);
    assert!(
        stop.reason
            .contains(&format!("line {}", job.lines[499].source))
    );
    assert_eq!(stop.last_acked.as_ref().unwrap().0, job.lines[498].source);
    assert!(stop.halted, "{stop}");
    let resume = stop.resume_at.unwrap();
    assert!(
        resume <= job.lines[499].source,
        "resume {resume} skips the refused line"
    );
    assert_safe(&sim);
    assert!(
        sim.device().record.resets >= 1,
        "no soft reset reached the device"
    );
}

#[tokio::test]
async fn on_error_continue_counts_and_finishes() {
    let sim = sim(fault("error-at=50:20"), 200.0);
    let job = job(&spiral_gcode(300));
    let options = StreamOptions {
        on_error: OnError::Continue,
        ..options()
    };
    let summary = stream(&sim, &job, options, Arc::default()).await.unwrap();
    assert_eq!(summary.errors.len(), 1);
    assert_eq!(summary.errors[0].code, 20);
    assert_eq!(summary.errors[0].line, job.lines[49].source);
    let accepted = sim.device().record.accepted.len();
    assert_eq!(accepted, job.lines.len() - 1);
}

#[tokio::test]
async fn an_alarm_stops_the_job() {
    // A job for a bigger bed: the device's soft limits raise ALARM:2.
    let p = profile();
    let text = "G21 G90\nM4 S300\nG1 F2000 X10 Y10\nX100 Y100\nX500 Y100\nX10 Y10\nM5\n";
    let job = Job::from_gcode(text, Path::new("big.gcode"), &p.grbl.unwrap(), None).unwrap();
    let sim = sim(Faults::default(), 50.0);
    let stop = stopped(stream(&sim, &job, options(), Arc::default()).await);
    assert!(stop.reason.contains("ALARM:2"), "{}", stop.reason);
    assert_safe(&sim);
    assert_eq!(sim.device().record.alarms, vec![2]);
}

#[tokio::test]
async fn an_unexpected_reset_stops_the_job() {
    let sim = sim(fault("reset-at=300"), 10.0);
    let job = job(&spiral_gcode(1_000));
    let stop = stopped(stream(&sim, &job, options(), Arc::default()).await);
    // Reset in motion: GRBL says ALARM:3, then its banner.
    assert!(
        stop.reason.contains("ALARM:3") || stop.reason.contains("reset itself"),
        "{}",
        stop.reason
    );
    assert_safe(&sim);
}

#[tokio::test]
async fn a_withheld_ok_is_a_stall_that_stops_the_job() {
    let sim = sim(fault("withhold-ok-at=200"), 100.0);
    let job = job(&spiral_gcode(400));
    let options = StreamOptions {
        timeout: Duration::from_millis(800),
        ..options()
    };
    let stop = stopped(stream(&sim, &job, options, Arc::default()).await);
    assert!(stop.reason.contains("waited"), "{}", stop.reason);
    assert!(stop.halted);
    assert_safe(&sim);
}

#[tokio::test]
async fn a_delayed_ok_within_the_timeout_is_waited_for() {
    let sim = sim(fault("delay-ok-at=100:0.5"), 1.0);
    let job = job(&spiral_gcode(200));
    let summary = stream(&sim, &job, options(), Arc::default()).await.unwrap();
    assert_eq!(summary.lines, job.lines.len());
    assert_eq!(sim.device().record.accepted, sent_lines(&job));
}

#[tokio::test]
async fn a_vanished_port_names_the_last_line_and_resume_finishes_the_job() {
    let sim1 = sim(fault("drop-at=700"), 200.0);
    let job = job(&spiral_gcode(1_500));
    let stop = stopped(stream(&sim1, &job, options(), Arc::default()).await);
    assert!(stop.reason.contains("vanished"), "{}", stop.reason);
    assert!(!stop.halted);
    let (last, _) = stop.last_acked.clone().unwrap();
    assert_eq!(last, job.lines[698].source, "{stop}");
    // The controller kept power and ran what it had queued: lines up to the last ok.
    assert!(sim1.wait_quiet(Duration::from_secs(5)));
    let ran = sim1.device().record.accepted.clone();
    assert_eq!(ran, sent_lines(&job)[..699]);
    // The report's conservative resume point is never after the first unacknowledged line.
    assert!(stop.resume_at.unwrap() <= last + 1);

    // Reconnect (a fresh port) and resume after the last acknowledged line.
    let sim2 = sim(Faults::default(), 200.0);
    let settings = profile().grbl.unwrap();
    let from = job.lines.iter().position(|l| l.source == last + 1).unwrap();
    let resumed = job.resume_from(from, &settings);
    let preamble = resumed.lines.len() - (job.lines.len() - from);
    stream(&sim2, &resumed, options(), Arc::default())
        .await
        .unwrap();
    let second = sim2.device().record.accepted.clone();
    let mut all = ran;
    all.extend_from_slice(&second[preamble..]);
    assert_eq!(all, sent_lines(&job), "a line was lost or repeated");
    // The preamble moved to where line `from` starts, with the laser off.
    assert!(second[..preamble].iter().any(|l| l.starts_with("M5")));
}

#[tokio::test]
async fn ctrl_c_holds_resets_and_reports_where_to_resume() {
    let sim = sim(Faults::default(), 1.0);
    let job = job(&spiral_gcode(3_000));
    let cancel = Arc::new(AtomicBool::new(false));
    let flag = cancel.clone();
    tokio::spawn(async move {
        tokio::time::sleep(Duration::from_millis(1500)).await;
        flag.store(true, std::sync::atomic::Ordering::SeqCst);
    });
    let stop = stopped(stream(&sim, &job, options(), cancel).await);
    assert!(stop.reason.contains("Ctrl-C"), "{}", stop.reason);
    assert!(stop.halted);
    assert_safe(&sim);
    // Held to a stop first, so the reset raised no alarm and the position is known.
    let (state, at) = {
        let d = sim.device();
        (d.state(), d.position())
    };
    assert_eq!(state, DeviceState::Idle);
    let resume = stop.resume_at.unwrap();
    let index = job.lines.iter().position(|l| l.source == resume).unwrap();
    let path = &job.lines[index].path;
    let on = path.windows(2).any(|w| {
        let (a, b) = (w[0], w[1]);
        let ab = [b[0] - a[0], b[1] - a[1]];
        let t = (((at[0] - a[0]) * ab[0] + (at[1] - a[1]) * ab[1])
            / (ab[0] * ab[0] + ab[1] * ab[1]).max(1e-12))
        .clamp(0.0, 1.0);
        (at[0] - a[0] - t * ab[0]).hypot(at[1] - a[1] - t * ab[1]) < 0.02
    }) || path
        .first()
        .is_some_and(|p| (p[0] - at[0]).hypot(p[1] - at[1]) < 0.02);
    assert!(
        on,
        "the machine stopped at {at:?}, not on line {resume}: {path:?}"
    );
}

#[tokio::test]
async fn an_overfilling_host_loses_bytes_and_the_device_counts_them() {
    // Not the driver: a naive host that writes the whole job at once.
    let sim = sim(Faults::default(), 1.0);
    let text = spiral_gcode(500);
    let mut port = tokio_serial::new(sim.path(), 115_200)
        .open_native_async()
        .unwrap();
    tokio::io::AsyncWriteExt::write_all(&mut port, text.as_bytes())
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    let d = sim.device();
    assert!(d.record.overflow_bytes > 0);
    assert!(d.record.accepted.len() < 500);
}

#[tokio::test]
async fn send_response_streams_every_line() {
    let sim = sim(Faults::default(), 500.0);
    let job = job(&spiral_gcode(1_000));
    let options = StreamOptions {
        protocol: Protocol::SendResponse,
        ..options()
    };
    stream(&sim, &job, options, Arc::default()).await.unwrap();
    assert_eq!(sim.device().record.accepted, sent_lines(&job));
}

#[tokio::test]
async fn an_alarm_locked_machine_is_refused_unless_unlocked() {
    let locked = DeviceConfig {
        locked: true,
        ..config(Faults::default())
    };
    let job = job(&spiral_gcode(50));
    let sim1 = sim_with(locked.clone(), 100.0);
    let err = stream(&sim1, &job, options(), Arc::default())
        .await
        .unwrap_err();
    assert!(matches!(err, StreamError::Locked(_)), "{err}");
    assert!(sim1.device().record.accepted.is_empty());
    let sim2 = sim_with(locked, 100.0);
    let options = StreamOptions {
        unlock: true,
        ..options()
    };
    stream(&sim2, &job, options, Arc::default()).await.unwrap();
    assert_eq!(sim2.device().record.accepted, sent_lines(&job));
}

#[tokio::test]
async fn a_laser_job_needs_laser_mode() {
    let mut device = config(Faults::default());
    device.settings.laser_mode = false;
    let job = job(&spiral_gcode(20));
    let sim = sim_with(device, 100.0);
    let err = stream(&sim, &job, options(), Arc::default())
        .await
        .unwrap_err();
    assert!(matches!(err, StreamError::NoLaserMode), "{err}");
    assert!(sim.device().record.accepted.is_empty());
}

#[tokio::test]
async fn the_machine_settings_win_over_the_profile_with_a_notice() {
    let mut device = config(Faults::default());
    device.settings.max_rate_mm_min.x = 6000.0;
    let sim = sim_with(device, 100.0);
    let port = tokio_serial::new(sim.path(), 115_200)
        .open_native_async()
        .unwrap();
    let mut link = Link::new(port, Duration::from_secs(2));
    let mut driver = Driver::new(&mut link, options(), Arc::default());
    let mut notices = Vec::new();
    let machine = driver
        .connect(&profile().grbl.unwrap(), LaserModeNeed::On, &mut |e| {
            if let sld::grbl::stream::Event::Notice(n) = e {
                notices.push(n)
            }
        })
        .await
        .unwrap();
    assert_eq!(machine.settings.max_rate_mm_min.x, 6000.0);
    assert_eq!(machine.version, "1.1h.20190830");
    assert_eq!(notices.len(), 1, "{notices:?}");
    assert!(notices[0].contains("$110"), "{notices:?}");
}

#[tokio::test]
async fn check_mode_finds_refused_lines_before_anything_moves() {
    let sim = sim(fault("error-at=30:22"), 100.0);
    let job = job(&spiral_gcode(100));
    let port = tokio_serial::new(sim.path(), 115_200)
        .open_native_async()
        .unwrap();
    let mut link = Link::new(port, Duration::from_secs(2));
    let mut driver = Driver::new(&mut link, options(), Arc::default());
    driver
        .connect(&profile().grbl.unwrap(), LaserModeNeed::On, &mut |_| {})
        .await
        .unwrap();
    let err = driver.check(&job).await.unwrap_err();
    match err {
        StreamError::CheckFailed(faults) => {
            assert_eq!(faults.len(), 1);
            assert_eq!(faults[0].line, job.lines[29].source);
        }
        other => panic!("{other}"),
    }
    let d = sim.device();
    assert_eq!(d.record.blocks_done, 0, "check mode moved the machine");
    assert_eq!(d.state(), DeviceState::Idle);
}

#[tokio::test]
async fn the_devices_machine_time_matches_the_estimate() {
    // The device times motion with the estimator's planner; fed by the streamer it should take
    // the time the estimate gives (the planner is kept full, as the estimate assumes).
    let sim = sim(Faults::default(), 50.0);
    let job = job(&spiral_gcode(2_000));
    stream(&sim, &job, options(), Arc::default()).await.unwrap();
    let ran = sim.device().record.motion_seconds;
    let settings = profile().grbl.unwrap();
    let e = sld::estimate::estimate(&job.text(), &settings, None).unwrap();
    let moving = e.cutting_seconds + e.travel_seconds;
    assert!(
        (ran - moving).abs() < 0.01 * moving,
        "device {ran:.2} s, estimate {moving:.2} s"
    );
}

//! Pen plotters as a user runs them: a GRBL servo-pen job streamed by `sld engrave` to the
//! virtual controller over a real pseudo-terminal, HP-GL read back by a reader written here
//! from the HP-GL spec, and the SVG at size read back by vpype (PyPI).

mod support;

use std::path::Path;
use std::process::Command;

use glam::DVec2;
use sld::drawing::Drawing;
use sld::gcode::parse::compact;
use sld::grbl::device::{DeviceConfig, Faults};
use sld::grbl::sim::{Sim, SimOptions};
use sld::machine::Profile;
use sld::place::Placement;
use support::{sld, text};

/// The virtual controller for `profile`, at 10 × real time, its bytes delivered at once: the
/// driver keeps its planner fed, as the estimate assumes (a 115,200-baud link at 50 × would
/// starve it on a plotter's short lines).
fn sim_of(profile: &Profile, laser_mode: bool) -> Sim {
    let mut settings = profile.grbl.unwrap();
    settings.laser_mode = laser_mode;
    Sim::start(SimOptions {
        device: DeviceConfig {
            settings,
            travel: Some(profile.travel_mm()),
            locked: false,
            faults: Faults::default(),
        },
        time_scale: 10.0,
        baud: None,
    })
    .unwrap()
}

fn export(args: &[&str], out: &Path) -> String {
    let mut all = vec![
        "export",
        "fixtures/horse.sld.json",
        "-o",
        out.to_str().unwrap(),
    ];
    all.extend_from_slice(args);
    let o = sld(&all);
    assert!(o.status.success(), "{}", text(&o.stderr));
    std::fs::read_to_string(out).unwrap()
}

#[test]
fn a_servo_pen_job_runs_on_the_simulator_pen_down_once_and_up_at_the_end() {
    let profile = Profile::load("grbl-servo-plotter").unwrap();
    let sim = sim_of(&profile, false);
    let out = sld(&[
        "engrave",
        "fixtures/horse.sld.json",
        "--machine",
        "grbl-servo-plotter",
        "--width-mm",
        "80",
        "--port",
        sim.path(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let device = sim.device();
    let accepted = &device.record.accepted;
    let down = compact("M3 S30").unwrap();
    let up = compact("M3 S50").unwrap();
    assert_eq!(
        accepted.iter().filter(|l| **l == down).count(),
        1,
        "one pen-down"
    );
    let last_pen = accepted
        .iter()
        .rposition(|l| *l == down || *l == up)
        .unwrap();
    assert_eq!(accepted[last_pen], up, "the pen ends up");
    assert_eq!(accepted.last().unwrap(), "M5");
    let first_draw = accepted.iter().position(|l| l.starts_with("G1X")).unwrap();
    let down_at = accepted.iter().position(|l| *l == down).unwrap();
    assert!(down_at < first_draw, "the pen is down before the first G1");
    assert!(
        device.record.errors.is_empty(),
        "{:?}",
        device.record.errors
    );

    // The estimate of the same job against the simulator's machine time (motion and dwells).
    let dir = tempfile::tempdir().unwrap();
    let gcode = export(
        &[
            "--format",
            "gcode",
            "--machine",
            "grbl-servo-plotter",
            "--width-mm",
            "80",
        ],
        &dir.path().join("horse.gcode"),
    );
    let e = sld::estimate::estimate(&gcode, &profile.grbl.unwrap(), None).unwrap();
    let estimated = e.cutting_seconds + e.travel_seconds + e.dwell_seconds;
    let ran = device.record.motion_seconds + device.record.dwell_seconds;
    assert!(
        e.dwell_seconds > 0.4,
        "three settles of 0.15 s: {}",
        e.dwell_seconds
    );
    eprintln!("simulator {ran:.3} s, estimate {estimated:.3} s");
    assert!(
        (ran - estimated).abs() < 0.01 * estimated,
        "simulator {ran:.3} s, estimate {estimated:.3} s"
    );
}

#[test]
fn a_servo_pen_job_is_refused_by_a_machine_in_laser_mode() {
    let profile = Profile::load("grbl-servo-plotter").unwrap();
    let sim = sim_of(&profile, true);
    let out = sld(&[
        "engrave",
        "fixtures/horse.sld.json",
        "--machine",
        "grbl-servo-plotter",
        "--port",
        sim.path(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("$32=0"), "{}", text(&out.stderr));
    assert!(sim.device().record.accepted.is_empty());
}

#[test]
fn no_plotter_job_leaves_the_paper_whatever_the_flags() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.gcode");
    for args in [
        // A4 is 297 x 210 mm: 250 mm tall does not fit.
        vec!["--machine", "grbl-servo-plotter", "--height-mm", "250"],
        vec![
            "--machine",
            "grbl-servo-plotter",
            "--width-mm",
            "100",
            "--at",
            "250,10",
        ],
        vec![
            "--machine",
            "grbl-z-plotter",
            "--paper",
            "A4-portrait",
            "--width-mm",
            "250",
        ],
        // A3 is larger than the servo plotter's 300 x 220 mm bed.
        vec!["--machine", "grbl-servo-plotter", "--paper", "A3"],
    ] {
        let mut all = vec![
            "export",
            "fixtures/horse.sld.json",
            "--format",
            "gcode",
            "-o",
            out.to_str().unwrap(),
        ];
        all.extend_from_slice(&args);
        let o = sld(&all);
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        assert!(!out.exists(), "{args:?} wrote a file");
    }
    // The estimate (and so `engrave --dry-run`) refuses a hand-written job off the paper too.
    std::fs::write(
        &out,
        "G21\nG90\nM3 S50\nG0 X10 Y10\nM3 S30\nG1 X310 Y10 F1000\nM3 S50\nM5\n",
    )
    .unwrap();
    let o = sld(&[
        "stream",
        out.to_str().unwrap(),
        "--machine",
        "grbl-servo-plotter",
        "--port",
        "/dev/nonexistent-port",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o.stderr).contains("297 x 210 mm bed"),
        "{}",
        text(&o.stderr)
    );
}

/// The pen-down polylines of an HP-GL file, read by the spec (HP-GL/2 reference: `;`-ended
/// instructions, two-letter mnemonics, comma-separated parameters in plotter units, `PA`
/// absolute after `IN`, `PU`/`PD` moving through their coordinate pairs).
fn hpgl_strokes(text: &str) -> (Vec<Vec<DVec2>>, Vec<String>) {
    let (mut strokes, mut mnemonics) = (Vec::new(), Vec::new());
    let (mut at, mut down) = (DVec2::ZERO, false);
    for instruction in text.split(';').map(str::trim).filter(|s| !s.is_empty()) {
        let (name, params) = instruction.split_at(2);
        mnemonics.push(name.to_string());
        let numbers: Vec<f64> = params
            .split(',')
            .filter(|v| !v.is_empty())
            .map(|v| v.parse().unwrap())
            .collect();
        match name {
            "PU" => down = false,
            "PD" => {
                if !down {
                    strokes.push(vec![at]);
                }
                down = true;
            }
            _ => continue,
        }
        for pair in numbers.chunks(2) {
            at = DVec2::new(pair[0], pair[1]) * 0.025;
            if down {
                strokes.last_mut().unwrap().push(at);
            }
        }
    }
    (strokes, mnemonics)
}

fn distance_to_polyline(p: DVec2, line: &[DVec2]) -> f64 {
    line.windows(2)
        .map(|w| {
            let d = w[1] - w[0];
            let t = ((p - w[0]).dot(d) / d.length_squared().max(1e-18)).clamp(0.0, 1.0);
            p.distance(w[0] + d * t)
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn hpgl_reads_back_as_the_drawing_within_one_plotter_unit() {
    let dir = tempfile::tempdir().unwrap();
    let hpgl = export(
        &[
            "--format",
            "hpgl",
            "--machine",
            "hpgl-plotter",
            "--width-mm",
            "120",
            "--tolerance",
            "0.005",
        ],
        &dir.path().join("horse.plt"),
    );
    let (strokes, mnemonics) = hpgl_strokes(&hpgl);
    assert_eq!(strokes.len(), 1, "one pen-down: one line");
    assert_eq!(&mnemonics[..2], ["IN", "SP"]);
    assert_eq!(mnemonics.last().unwrap(), "SP", "the pen is put away");
    let drawn = &strokes[0];

    // The drawing's own curve, placed on the A3 paper as the profile places it.
    let profile = Profile::load("hpgl-plotter").unwrap();
    let drawing = Drawing::read(Path::new("fixtures/horse.sld.json")).unwrap();
    let placement = Placement {
        width_mm: Some(120.0),
        height_mm: None,
        at: None,
        rotate_deg: 0.0,
    };
    let margin = profile.plotter.unwrap().margin_mm;
    let path =
        sld::place::place(&drawing, &profile.bed.unwrap(), &placement, margin, 1e-4).unwrap();
    let curve = sld::geom::polyline(&path, 1e-4);
    let worst_vertex = drawn
        .iter()
        .map(|&p| distance_to_polyline(p, &curve))
        .fold(0.0, f64::max);
    let worst_curve = curve
        .iter()
        .step_by(7)
        .map(|&p| distance_to_polyline(p, drawn))
        .fold(0.0, f64::max);
    assert!(
        worst_vertex <= 0.025,
        "an HP-GL point {worst_vertex} mm off the curve"
    );
    assert!(
        worst_curve <= 0.025,
        "the curve {worst_curve} mm off the HP-GL path"
    );
    for p in drawn {
        assert!(
            p.x >= 0.0 && p.y >= 0.0 && p.x <= 420.0 && p.y <= 297.0,
            "{p} off A3"
        );
    }

    // `sld estimate` times the file by the HP-GL model.
    let out = sld(&[
        "estimate",
        dir.path().join("horse.plt").to_str().unwrap(),
        "--machine",
        "hpgl-plotter",
        "--json",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let e: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(e["pen_downs"], 1);
    let length: f64 = drawn.windows(2).map(|w| w[0].distance(w[1])).sum();
    assert!((e["draw_length_mm"].as_f64().unwrap() - length).abs() < 1e-6 * length);
    // At most 100 mm/s, so never faster than the length over the speed.
    assert!(e["drawing_seconds"].as_f64().unwrap() > length / 100.0);
}

const VPYPE: &str = r#"
import json, sys
import vpype
lines, width, height = vpype.read_svg(sys.argv[1], quantization=0.01)
px = 96.0 / 25.4
xmin, ymin, xmax, ymax = lines.bounds()
print(json.dumps({"paths": len(lines), "length_mm": lines.length() / px,
    "width_mm": width / px, "height_mm": height / px,
    "bounds_mm": [xmin / px, ymin / px, xmax / px, ymax / px]}))
"#;

#[test]
fn the_svg_at_size_reads_back_in_vpype_at_its_size() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("horse.svg");
    let svg = export(
        &[
            "--format",
            "svg",
            "--machine",
            "grbl-servo-plotter",
            "--width-mm",
            "150",
            "--at",
            "20,30",
        ],
        &file,
    );
    assert!(svg.contains("width=\"297mm\" height=\"210mm\" viewBox=\"0 0 297 210\""));
    assert!(svg.contains("stroke-width=\"0.5\""), "the pen's width");
    let out = Command::new("python3")
        .arg("-c")
        .arg(VPYPE)
        .arg(&file)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "vpype failed (pip install vpype; .ci/run installs it): {}",
        text(&out.stderr)
    );
    let read: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(read["paths"], 1);
    assert!((read["width_mm"].as_f64().unwrap() - 297.0).abs() < 1e-3);
    assert!((read["height_mm"].as_f64().unwrap() - 210.0).abs() < 1e-3);

    // The same drawing on the same paper, as the plotter's G-code places it.
    let profile = Profile::load("grbl-servo-plotter").unwrap();
    let drawing = Drawing::read(Path::new("fixtures/horse.sld.json")).unwrap();
    let placement = Placement {
        width_mm: Some(150.0),
        height_mm: None,
        at: Some([20.0, 30.0]),
        rotate_deg: 0.0,
    };
    let path = sld::place::place(&drawing, &profile.bed.unwrap(), &placement, 10.0, 1e-4).unwrap();
    let curve = sld::geom::polyline(&path, 1e-4);
    let length: f64 = curve.windows(2).map(|w| w[0].distance(w[1])).sum();
    let got = read["length_mm"].as_f64().unwrap();
    assert!(
        (got - length).abs() < 0.002 * length,
        "vpype {got} mm, drawing {length} mm"
    );
    let b = read["bounds_mm"].as_array().unwrap();
    let b: Vec<f64> = b.iter().map(|v| v.as_f64().unwrap()).collect();
    // The page's y runs down from the paper's back edge.
    let (lo, hi) = sld::curve::bounds_of(&curve);
    let want = [lo.x, 210.0 - hi.y, hi.x, 210.0 - lo.y];
    for (g, w) in b.iter().zip(want) {
        assert!((g - w).abs() < 0.05, "vpype bounds {b:?}, drawing {want:?}");
    }
    assert!(
        (b[0] - 20.0).abs() < 0.05 && (210.0 - b[3] - 30.0).abs() < 0.05,
        "placed at 20,30"
    );
}

#[test]
fn a_plotter_profile_with_a_bad_pen_mode_is_an_error_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("pen.toml");
    let toml =
        include_str!("../machines/grbl-servo-plotter.toml").replace("\"servo\"", "\"pencil\"");
    std::fs::write(&file, toml).unwrap();
    let o = sld(&["machines", "--show", file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let message = text(&o.stderr);
    assert!(message.contains("pen.toml"), "{message}");
    assert!(message.contains("plotter.pen.mode"), "{message}");
    assert!(message.contains("pencil"), "{message}");
}

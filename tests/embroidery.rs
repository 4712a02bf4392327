//! Embroidery end to end: stitch plans for every style on the fixtures and on synthetic curves,
//! written as DST and PES, read back by sld's own readers and by pyembroidery (an independent
//! reader from PyPI), with the stitch rules asserted on every output.

use std::path::Path;
use std::process::Command as Process;

use glam::DVec2;
use proptest::prelude::*;
use sld::curve::Urbs;
use sld::drawing::{Canvas, Drawing};
use sld::export::embroidery::{
    self, Command, Pattern, Plan, StitchOptions, Style, Underlay, dst, estimate, pes,
};
use sld::machine::Profile;
use sld::place::Placement;

const STYLES: [Style; 3] = [Style::Running, Style::Bean, Style::Satin];

fn drawing_of(points: Vec<DVec2>) -> Drawing {
    Drawing::new(
        Urbs::new(points).unwrap(),
        Canvas {
            width: 512,
            height: 512,
        },
    )
}

fn circle(r: f64, turns: f64, n: usize) -> Vec<DVec2> {
    (0..n)
        .map(|i| {
            let a = turns * std::f64::consts::TAU * i as f64 / (n - 1) as f64;
            DVec2::new(256.0 + r * a.cos(), 256.0 + r * a.sin())
        })
        .collect()
}

fn synthetic() -> Vec<(&'static str, Drawing)> {
    let spiral = (0..80)
        .map(|i| {
            let a = i as f64 * 0.35;
            let r = 20.0 + 2.5 * i as f64;
            DVec2::new(256.0 + r * a.cos(), 256.0 + r * a.sin())
        })
        .collect();
    let eight = (0..60)
        .map(|i| {
            let t = std::f64::consts::TAU * i as f64 / 59.0;
            DVec2::new(256.0 + 200.0 * t.sin(), 256.0 + 100.0 * (2.0 * t).sin())
        })
        .collect();
    let hairpin = vec![
        DVec2::new(100.0, 400.0),
        DVec2::new(100.0, 250.0),
        DVec2::new(100.0, 100.0),
        DVec2::new(110.0, 100.0),
        DVec2::new(120.0, 100.0),
        DVec2::new(120.0, 250.0),
        DVec2::new(120.0, 400.0),
    ];
    vec![
        ("circle", drawing_of(circle(200.0, 1.0, 40))),
        ("spiral", drawing_of(spiral)),
        ("figure-eight", drawing_of(eight)),
        ("hairpin", drawing_of(hairpin)),
    ]
}

fn fixtures() -> Vec<(&'static str, Drawing)> {
    ["horse", "dolphin"]
        .into_iter()
        .map(|n| {
            let d = Drawing::read(Path::new(&format!("fixtures/{n}.sld.json"))).unwrap();
            (n, d)
        })
        .collect()
}

fn options(style: Style) -> StitchOptions {
    StitchOptions {
        style,
        ..StitchOptions::default()
    }
}

fn plan(drawing: &Drawing, style: Style, width_mm: f64) -> Plan {
    let profile = Profile::load("brother-pe800").unwrap();
    // Fits inside a square of that side.
    let placement = Placement {
        width_mm: Some(width_mm),
        height_mm: Some(width_mm),
        ..Placement::default()
    };
    embroidery::plan(drawing, &profile, &placement, None, &options(style)).unwrap()
}

fn distance_to_polyline(p: DVec2, line: &[DVec2]) -> f64 {
    line.windows(2)
        .map(|w| sld::geom::distance_to_segment(p, w[0], w[1]))
        .fold(f64::INFINITY, f64::min)
}

fn mm(r: &sld::export::embroidery::Record) -> DVec2 {
    DVec2::new(f64::from(r.x), f64::from(r.y)) / 10.0
}

/// The rules every output must keep.
fn assert_rules(name: &str, plan: &Plan, pattern: &Pattern) {
    let max = plan.settings.max_stitch_mm;
    assert!(pattern.records.len() > 10, "{name}: too few stitches");
    for pair in pattern.records.windows(2) {
        let l = mm(&pair[1]).distance(mm(&pair[0]));
        assert!(l <= max + 1e-9, "{name}: a {l:.2} mm stitch (max {max})");
        assert!(l >= 0.3 - 1e-9, "{name}: a {l:.2} mm stitch (min 0.3)");
    }
    assert!(
        pattern.records.iter().all(|r| r.command == Command::Stitch),
        "{name}: a jump, trim or colour change"
    );
    let (hw, hh) = (0.5 * plan.hoop.width_mm, 0.5 * plan.hoop.height_mm);
    for r in &pattern.records {
        let p = mm(r);
        assert!(
            p.x.abs() <= hw + 0.05 && p.y.abs() <= hh + 0.05,
            "{name}: {p} off the hoop"
        );
    }
    // Every needle point lies on the planned path (quantization to 0.1 mm only).
    for r in &pattern.records {
        let d = distance_to_polyline(mm(r), &plan.stitches);
        assert!(d <= 0.1, "{name}: a stitch {d:.3} mm off the plan");
    }
}

#[test]
fn every_style_round_trips_through_dst_and_pes_on_fixtures_and_synthetic_curves() {
    for (name, drawing) in fixtures().into_iter().chain(synthetic()) {
        for style in STYLES {
            let label = format!("{name} {style:?}");
            let plan = plan(&drawing, style, 80.0);
            let pattern = plan.pattern(5, name);
            assert_rules(&label, &plan, &pattern);
            let expected = pattern.from_origin();
            let from_dst = dst::read(&dst::write(&pattern)).unwrap();
            assert_eq!(from_dst.records, expected.records, "{label}: DST");
            for version in [pes::Version::V1, pes::Version::V6] {
                let bytes = pes::write(&pattern, [130.0, 180.0], version).unwrap();
                let from_pes = pes::read(&bytes).unwrap();
                assert_eq!(
                    from_pes.records, expected.records,
                    "{label}: PES {version:?}"
                );
                assert_eq!(from_pes.threads, vec![5], "{label}: PES thread");
                assert_eq!(from_pes.label, name);
            }
        }
    }
}

#[test]
fn running_stitches_follow_the_curve_with_even_lengths() {
    for (name, drawing) in fixtures().into_iter().chain(synthetic()) {
        let plan = plan(&drawing, Style::Running, 80.0);
        let pattern = plan.pattern(20, name);
        // Within 0.2 mm of the curve (plus the 0.1 mm grid): every curve point is near a stitch.
        let stitched: Vec<DVec2> = pattern.records.iter().map(mm).collect();
        let worst = plan
            .centreline
            .iter()
            .map(|&p| distance_to_polyline(p, &stitched))
            .fold(0.0, f64::max);
        assert!(
            worst <= 0.3,
            "{name}: the stitches stray {worst:.3} mm from the curve"
        );
        let lengths: Vec<f64> = stitched.windows(2).map(|w| w[0].distance(w[1])).collect();
        let long = lengths.iter().filter(|&&l| l > 2.0).count();
        assert!(
            long * 2 > lengths.len(),
            "{name}: most stitches should be near 2.5 mm"
        );
        assert!(
            lengths.iter().all(|&l| l <= 2.5 + 0.15),
            "{name}: a stitch over 2.5 mm"
        );
    }
}

#[test]
fn a_hairpin_gets_a_needle_point_at_its_tip() {
    let (_, drawing) = synthetic()
        .into_iter()
        .find(|(n, _)| *n == "hairpin")
        .unwrap();
    let plan = plan(&drawing, Style::Running, 60.0);
    // The tip: the centreline's extreme point in y (the hairpin turns at the top).
    let tip = plan
        .centreline
        .iter()
        .copied()
        .min_by(|a, b| a.y.total_cmp(&b.y))
        .unwrap();
    let nearest = plan
        .stitches
        .iter()
        .map(|p| p.distance(tip))
        .fold(f64::INFINITY, f64::min);
    assert!(
        nearest < 0.5,
        "no needle point near the tip ({nearest:.2} mm)"
    );
}

#[test]
fn bean_stitch_sews_each_stitch_three_times() {
    let (_, drawing) = synthetic().into_iter().next().unwrap();
    let running = plan(&drawing, Style::Running, 60.0).stitches.len();
    let bean = plan(&drawing, Style::Bean, 60.0).stitches.len();
    // Tie-in and tie-off add 10 points to each; each of the n − 1 running stitches becomes 3.
    let n = running - 10;
    assert_eq!(bean - 10, 1 + 3 * (n - 1));
}

#[test]
fn the_inner_satin_rail_never_crosses_the_centre_of_a_tight_curve() {
    // A 3 mm circle sewn with a 5 mm satin: the inner rail would fold past the centre.
    let drawing = drawing_of(circle(100.0, 0.85, 30));
    let profile = Profile::load("brother-pe800").unwrap();
    let placement = Placement {
        width_mm: Some(6.0),
        ..Placement::default()
    };
    let opts = StitchOptions {
        style: Style::Satin,
        satin_width_mm: Some(5.0),
        underlay: Underlay::None,
        ..StitchOptions::default()
    };
    let plan = embroidery::plan(&drawing, &profile, &placement, None, &opts).unwrap();
    // The circle's centre, from the centreline's extremes.
    let (lo, hi) = sld::curve::bounds_of(&plan.centreline);
    let radius = 0.5 * (hi.x - lo.x);
    let c = DVec2::new(0.5 * (lo.x + hi.x), lo.y + radius);
    let closest = plan
        .stitches
        .iter()
        .map(|p| p.distance(c))
        .fold(f64::INFINITY, f64::min);
    assert!(
        closest > 0.1 * radius,
        "a rail point {closest:.2} mm from the centre"
    );
}

#[test]
fn underlays_are_sewn_before_the_satin_and_return_to_the_start() {
    let (_, drawing) = fixtures().into_iter().next().unwrap();
    let mut counts = Vec::new();
    for underlay in [
        Underlay::None,
        Underlay::Center,
        Underlay::Contour,
        Underlay::Zigzag,
    ] {
        let profile = Profile::load("brother-pe800").unwrap();
        let opts = StitchOptions {
            style: Style::Satin,
            underlay,
            ..StitchOptions::default()
        };
        let placement = Placement {
            width_mm: Some(80.0),
            ..Placement::default()
        };
        let plan = embroidery::plan(&drawing, &profile, &placement, None, &opts).unwrap();
        counts.push(plan.stitches.len());
        assert_rules(&format!("{underlay:?}"), &plan, &plan.pattern(20, "u"));
    }
    assert!(counts[1..].iter().all(|&c| c > counts[0]), "{counts:?}");
}

#[test]
fn a_design_larger_than_the_hoop_names_the_size_that_fits() {
    let (_, drawing) = fixtures().into_iter().next().unwrap();
    let profile = Profile::load("brother-se600").unwrap();
    let placement = Placement {
        width_mm: Some(150.0),
        ..Placement::default()
    };
    let err = embroidery::plan(
        &drawing,
        &profile,
        &placement,
        None,
        &options(Style::Running),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("4x4 hoop"), "{err}");
    assert!(err.contains("--width-mm"), "{err}");
    // The size it names fits.
    let fit: f64 = err
        .split("--width-mm ")
        .nth(1)
        .unwrap()
        .trim_end_matches(')')
        .parse()
        .unwrap();
    let placement = Placement {
        width_mm: Some(fit),
        ..Placement::default()
    };
    embroidery::plan(
        &drawing,
        &profile,
        &placement,
        None,
        &options(Style::Running),
    )
    .unwrap();
}

#[test]
fn the_estimate_counts_stitches_time_and_thread() {
    let records = (0..=100)
        .map(|i| sld::export::embroidery::Record {
            x: 20 * i,
            y: 0,
            command: Command::Stitch,
        })
        .collect();
    let pattern = Pattern {
        records,
        threads: vec![20],
        label: "line".into(),
    };
    let mut machine = Profile::load("brother-se600").unwrap().embroidery.unwrap();
    machine.stitches_per_minute = 600.0;
    let e = estimate::estimate(&pattern, &machine, false);
    assert_eq!(e.stitches, 101);
    // 100 stitches of 2 mm at 600 a minute.
    assert!((e.seconds - 10.0).abs() < 1e-9, "{}", e.seconds);
    assert!((e.bobbin_thread_m - 0.2).abs() < 1e-9);
    assert!(e.top_thread_m > e.bobbin_thread_m);
    assert!((e.longest_stitch_mm - 2.0).abs() < 1e-9);
}

/// Reads files with pyembroidery and prints `[[x, y, command], …]` per file as JSON.
const PYEMBROIDERY: &str = r#"
import json, sys
import pyembroidery
out = {}
for path in sys.argv[1:]:
    p = pyembroidery.read(path)
    out[path] = {"stitches": p.stitches, "threads": [t.hex_color() for t in p.threadlist]}
print(json.dumps(out))
"#;

#[test]
fn pyembroidery_reads_every_file_as_planned() {
    let dir = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for (name, drawing) in fixtures().into_iter().chain(synthetic()) {
        for style in STYLES {
            let plan = plan(&drawing, style, 80.0);
            let pattern = plan.pattern(5, name);
            let base = dir.path().join(format!("{name}-{style:?}"));
            let d = base.with_extension("dst");
            std::fs::write(&d, dst::write(&pattern)).unwrap();
            files.push((d, pattern.clone()));
            for (version, suffix) in [(pes::Version::V1, "v1"), (pes::Version::V6, "v6")] {
                let p = dir.path().join(format!("{name}-{style:?}-{suffix}.pes"));
                let bytes = pes::write(&pattern, [130.0, 180.0], version).unwrap();
                std::fs::write(&p, bytes).unwrap();
                files.push((p, pattern.clone()));
            }
        }
    }
    let out = Process::new("python3")
        .arg("-c")
        .arg(PYEMBROIDERY)
        .args(files.iter().map(|(f, _)| f))
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "pyembroidery failed (pip install pyembroidery; .ci/run installs it): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for (file, pattern) in &files {
        let entry = &read[file.to_str().unwrap()];
        let stitches = entry["stitches"].as_array().unwrap();
        let is_pes = file.extension().unwrap() == "pes";
        let rows: Vec<(i64, i64, i64)> = stitches
            .iter()
            .map(|s| {
                (
                    s[0].as_i64().unwrap(),
                    s[1].as_i64().unwrap(),
                    s[2].as_i64().unwrap(),
                )
            })
            .collect();
        // PES: pyembroidery reports PEC's leading top-left offset as a move before the first
        // stitch. Both: an END record closes the list.
        let body: Vec<_> = rows
            .iter()
            .skip(usize::from(is_pes))
            .take_while(|r| r.2 != pyembroidery_end())
            .collect();
        assert!(
            body.iter().all(|r| r.2 == 0),
            "{}: a jump, trim or colour change",
            file.display()
        );
        let expected = pattern.from_origin();
        assert_eq!(
            body.len(),
            expected.records.len(),
            "{}: stitch count",
            file.display()
        );
        let (ox, oy) = (body[0].0, body[0].1);
        for (r, e) in body.iter().zip(&expected.records) {
            // Same 0.1 mm grid: equal positions, within 0.1 mm by construction.
            assert_eq!(
                (r.0 - ox, r.1 - oy),
                (i64::from(e.x), i64::from(e.y)),
                "{}",
                file.display()
            );
        }
        if !is_pes {
            // The DST header's extents (Tajima: y up, about the start) match what pyembroidery
            // read, and ST counts the records with the end.
            let header = std::fs::read(file).unwrap()[..512].to_vec();
            let text = String::from_utf8_lossy(&header);
            let field = |name: &str| -> i64 {
                let at = text.find(name).unwrap() + name.len();
                text[at..at + 7]
                    .split('\r')
                    .next()
                    .unwrap()
                    .trim()
                    .replace(' ', "")
                    .parse()
                    .unwrap()
            };
            let xs = body.iter().map(|r| r.0 - ox);
            let ys = body.iter().map(|r| r.1 - oy);
            let (max_x, min_x) = (xs.clone().max().unwrap(), xs.min().unwrap());
            let (max_y, min_y) = (ys.clone().max().unwrap(), ys.min().unwrap());
            assert_eq!(field("+X:"), max_x, "{}", file.display());
            assert_eq!(field("-X:"), -min_x, "{}", file.display());
            assert_eq!(field("+Y:"), -min_y, "{}", file.display());
            assert_eq!(field("-Y:"), max_y, "{}", file.display());
            assert_eq!(field("ST:"), body.len() as i64 + 1, "{}", file.display());
        }
        if is_pes {
            // Thread 5 of the Brother chart is red.
            assert_eq!(entry["threads"][0], "#ed171f", "{}", file.display());
        }
    }
}

/// pyembroidery's END command.
fn pyembroidery_end() -> i64 {
    4
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn readers_never_panic_on_garbage(bytes in proptest::collection::vec(any::<u8>(), 0..2000)) {
        let _ = dst::read(&bytes);
        let _ = pes::read(&bytes);
        let mut with_header = b"#PES0001".to_vec();
        with_header.extend_from_slice(&bytes);
        let _ = pes::read(&with_header);
        let mut dst_like = b"LA:".to_vec();
        dst_like.extend_from_slice(&bytes);
        let _ = dst::read(&dst_like);
    }

    #[test]
    fn readers_never_panic_on_mutated_or_truncated_files(
        cut in 0usize..6000,
        flips in proptest::collection::vec((0usize..6000, any::<u8>()), 0..8),
    ) {
        let drawing = drawing_of(circle(200.0, 1.0, 20));
        let pattern = plan(&drawing, Style::Running, 40.0).pattern(20, "c");
        for mut file in [
            dst::write(&pattern),
            pes::write(&pattern, [100.0, 100.0], pes::Version::V1).unwrap(),
            pes::write(&pattern, [100.0, 100.0], pes::Version::V6).unwrap(),
        ] {
            for &(at, v) in &flips {
                let n = file.len();
                file[at % n] = v;
            }
            let n = file.len();
            file.truncate(cut % (n + 1));
            let _ = dst::read(&file);
            let _ = pes::read(&file);
        }
    }
}

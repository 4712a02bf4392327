//! Laser jobs: placement on the bed, G-code the parser accepts, the safety tail, tolerance.

use glam::DVec2;
use sld::drawing::Drawing;
use sld::estimate::estimate;
use sld::export::gcode::{self, DEFAULT_TEMPLATE, LaserJob};
use sld::gcode::parse::{Line, parse_line};
use sld::machine::{Corner, Profile};
use sld::place::{PlaceError, Placement, place};

fn horse() -> Drawing {
    Drawing::read(std::path::Path::new("fixtures/horse.sld.json")).unwrap()
}

fn job() -> LaserJob {
    LaserJob {
        feed_mm_min: 3000.0,
        power_percent: 40.0,
        constant_power: false,
        passes: 1,
        z_step_mm: 0.0,
        tolerance_mm: 0.02,
        arcs: false,
        source: "horse (test)".into(),
    }
}

fn xy(line: &str) -> Option<[f64; 2]> {
    match parse_line(line).unwrap() {
        Line::Block(b) => Some([b.get(b'X')?, b.get(b'Y')?]),
        _ => None,
    }
}

#[test]
fn the_job_stays_on_the_bed_ends_safely_and_parses() {
    let profile = Profile::load("ortur-lm2-pro").unwrap();
    let placement = Placement {
        width_mm: Some(120.0),
        ..Placement::default()
    };
    let text =
        gcode::drawing_job(&horse(), &profile, &placement, &job(), DEFAULT_TEMPLATE).unwrap();
    let again =
        gcode::drawing_job(&horse(), &profile, &placement, &job(), DEFAULT_TEMPLATE).unwrap();
    assert_eq!(text, again, "deterministic");
    assert!(!text.contains('\r'));
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(&lines[lines.len() - 2..], ["M5", "G0 X0 Y0"]);
    assert!(lines.contains(&"M4 S0"));
    let bed = profile.bed.unwrap();
    let mut xs = Vec::new();
    for l in &lines {
        assert!(l.len() <= 79, "{l}");
        assert!(!l.contains("-0 ") && !l.ends_with("-0"), "{l}");
        for word in l.split(' ').filter(|_| !l.starts_with(';')) {
            if let Some((_, frac)) = word.split_once('.') {
                assert!(frac.len() <= 3, "{word}");
            }
        }
        assert!(parse_line(l).is_ok(), "{l}");
        if let Some(p) = xy(l).filter(|_| !l.starts_with("G0 X0 Y0")) {
            assert!(p[0] >= 0.0 && p[0] <= bed.width_mm && p[1] >= 0.0 && p[1] <= bed.height_mm);
            xs.push(p[0]);
        }
    }
    let width =
        xs.iter().cloned().fold(f64::MIN, f64::max) - xs.iter().cloned().fold(f64::MAX, f64::min);
    assert!((width - 120.0).abs() < 0.05, "width {width}");
    // The laser is on for the curve and the estimate agrees with the G-code's own length.
    let e = estimate(&text, &profile.grbl.unwrap(), None).unwrap();
    let curve_mm = horse().curve.length() * horse().source.scale * 120.0 / {
        let (lo, hi) = horse().curve.bounds();
        (hi.x - lo.x) * horse().source.scale
    };
    assert!(
        (e.cut_length_mm - curve_mm).abs() < 0.01 * curve_mm,
        "{} vs {curve_mm}",
        e.cut_length_mm
    );
    assert!(e.laser_on_seconds > 0.9 * e.cutting_seconds);
}

/// Canvas → machine mm for a job scaled by `k` mm per source px (y flipped about `top`),
/// translated so the curve's start lands on the job's first G0 (the path starts exactly there).
/// Distance from `q` to the polyline `dense` (nearest vertex, then its two segments).
fn distance_to_polyline(q: DVec2, dense: &[DVec2]) -> f64 {
    let (i, _) = dense
        .iter()
        .enumerate()
        .map(|(i, c)| (i, c.distance_squared(q)))
        .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
    let seg = |a: DVec2, b: DVec2| {
        let ab = b - a;
        let t = ((q - a).dot(ab) / ab.length_squared().max(1e-300)).clamp(0.0, 1.0);
        q.distance(a + t * ab)
    };
    let mut d = dense[i].distance(q);
    if i > 0 {
        d = d.min(seg(dense[i - 1], dense[i]));
    }
    if i + 1 < dense.len() {
        d = d.min(seg(dense[i], dense[i + 1]));
    }
    d
}

fn mm_map(d: &Drawing, job: &str, k: f64, top: f64) -> impl Fn(DVec2) -> DVec2 {
    let start = job.lines().find_map(xy).unwrap();
    let flip = move |s: DVec2| DVec2::new(s.x * k, (top - s.y) * k);
    let origin = DVec2::new(start[0], start[1]) - flip(d.source.to_source(d.curve.eval(0.0)));
    let frame = d.source;
    move |p: DVec2| origin + flip(frame.to_source(p))
}

#[test]
fn the_path_stays_within_the_tolerance_of_the_curve() {
    let profile = Profile::load("generic-grbl-laser").unwrap();
    let d = horse();
    let placement = Placement {
        width_mm: Some(150.0),
        at: Some([20.0, 30.0]),
        ..Placement::default()
    };
    let text = gcode::drawing_job(&d, &profile, &placement, &job(), DEFAULT_TEMPLATE).unwrap();
    // The exact curve in mm: the same similarity applied to dense samples.
    let (lo, hi) = d.curve.bounds();
    let (lo, hi) = (d.source.to_source(lo), d.source.to_source(hi));
    let k = 150.0 / (hi.x - lo.x);
    let to_mm = mm_map(&d, &text, k, hi.y);
    let dense: Vec<DVec2> = d
        .curve
        .sample(400 * d.curve.spans())
        .into_iter()
        .map(to_mm)
        .collect();
    let mut worst: f64 = 0.0;
    // Every point up to the laser-off (the park move after it is not the drawing).
    for p in text.lines().take_while(|l| *l != "M5").filter_map(xy) {
        worst = worst.max(distance_to_polyline(DVec2::new(p[0], p[1]), &dense));
    }
    // The tolerance, plus the 3-decimal rounding.
    assert!(worst < 0.02 + 0.001, "worst {worst}");
}

#[test]
fn off_bed_jobs_name_the_overshoot_and_origins_map() {
    let mut profile = Profile::load("generic-grbl-laser").unwrap();
    let bed = profile.bed.unwrap();
    let d = horse();
    let too_big = Placement {
        width_mm: Some(300.0),
        ..Placement::default()
    };
    match place(&d, &bed, &too_big, 5.0, 0.01) {
        Err(PlaceError::OffBed {
            side, overshoot, ..
        }) => {
            assert_eq!(side, "right");
            assert!((overshoot - 105.0).abs() < 0.01, "{overshoot}");
        }
        other => panic!("{other:?}"),
    }
    let e = gcode::drawing_job(&d, &profile, &too_big, &job(), DEFAULT_TEMPLATE).unwrap_err();
    assert!(e.to_string().contains("105.0"), "{e}");
    // A back-left origin mirrors y: the same job's y becomes bed height − y.
    let small = Placement {
        width_mm: Some(50.0),
        ..Placement::default()
    };
    let front = gcode::drawing_job(&d, &profile, &small, &job(), DEFAULT_TEMPLATE).unwrap();
    profile.bed = Some(sld::machine::Bed {
        origin: Corner::BackLeft,
        ..bed
    });
    let back = gcode::drawing_job(&d, &profile, &small, &job(), DEFAULT_TEMPLATE).unwrap();
    let (f, b) = (
        front.lines().find_map(xy).unwrap(),
        back.lines().find_map(xy).unwrap(),
    );
    assert!((f[0] - b[0]).abs() < 1e-9 && (f[1] - (200.0 - b[1])).abs() < 0.002);
    // Rotation by 90° swaps the extents.
    let turned = Placement {
        width_mm: Some(50.0),
        rotate_deg: 90.0,
        ..Placement::default()
    };
    let path = place(&d, &bed, &turned, 5.0, 0.01).unwrap();
    let bb = kurbo::Shape::bounding_box(&path);
    assert!((bb.height() - 50.0).abs() < 0.05, "{}", bb.height());
}

#[test]
fn passes_power_modes_and_templates() {
    let profile = Profile::load("ortur-lm2-pro").unwrap();
    let d = horse();
    let p = Placement::default();
    let mut j = job();
    j.passes = 3;
    j.z_step_mm = 0.5;
    j.constant_power = true;
    j.power_percent = 100.0;
    let text = gcode::drawing_job(&d, &profile, &p, &j, DEFAULT_TEMPLATE).unwrap();
    assert_eq!(
        text.matches("G0 X").count(),
        4,
        "three passes and the park move"
    );
    assert!(text.contains("G1 Z-0.5 ") && text.contains("G1 Z-1 "));
    assert!(text.contains("M3 S0") && text.contains("S1000"));
    assert!(text.ends_with("M5\nG0 Z0\nG0 X0 Y0\n"));
    let custom = "(my header {machine} {feed})\n{{job}}\n(bye)\n";
    let text = gcode::drawing_job(&d, &profile, &p, &job(), custom).unwrap();
    assert!(text.starts_with("(my header ortur-lm2-pro 3000)\n"));
    assert!(
        text.ends_with("(bye)\nM5\nG0 X0 Y0\n"),
        "safety tail follows any template"
    );
    let e = gcode::drawing_job(&d, &profile, &p, &job(), "no job line").unwrap_err();
    assert!(e.to_string().contains("{{job}}"));
    let mut bad = job();
    bad.power_percent = 150.0;
    assert!(gcode::drawing_job(&d, &profile, &p, &bad, DEFAULT_TEMPLATE).is_err());
    let embroidery = Profile::load("brother-se600").unwrap();
    let e = gcode::drawing_job(&d, &embroidery, &p, &job(), DEFAULT_TEMPLATE).unwrap_err();
    assert!(e.to_string().contains("laser"), "{e}");
}

#[test]
fn arcs_cut_the_line_count_at_the_same_tolerance() {
    let profile = Profile::load("ortur-lm2-pro").unwrap();
    let d = horse();
    let placement = Placement {
        width_mm: Some(120.0),
        ..Placement::default()
    };
    let lines = gcode::drawing_job(&d, &profile, &placement, &job(), DEFAULT_TEMPLATE).unwrap();
    let mut arc_job = job();
    arc_job.arcs = true;
    let arcs = gcode::drawing_job(&d, &profile, &placement, &arc_job, DEFAULT_TEMPLATE).unwrap();
    let (n_lines, n_arcs) = (lines.lines().count(), arcs.lines().count());
    assert!(
        n_arcs * 2 < n_lines,
        "{n_arcs} arc lines vs {n_lines} G1 lines"
    );
    assert!(arcs.contains("G2 ") || arcs.contains("G3 "));
    // GRBL accepts every arc (its radius check included) and the path has the same length.
    let settings = profile.grbl.unwrap();
    let a = estimate(&arcs, &settings, None).unwrap();
    let l = estimate(&lines, &settings, None).unwrap();
    assert!((a.cut_length_mm - l.cut_length_mm).abs() < 0.002 * l.cut_length_mm);
    assert!((a.total_seconds - l.total_seconds).abs() < 0.02 * l.total_seconds);
    // Points along every arc stay within the tolerance of the exact curve.
    let (lo, hi) = d.curve.bounds();
    let (lo, hi) = (d.source.to_source(lo), d.source.to_source(hi));
    let k = 120.0 / (hi.x - lo.x);
    let to_mm = mm_map(&d, &arcs, k, hi.y);
    let dense: Vec<DVec2> = d
        .curve
        .sample(300 * d.curve.spans())
        .into_iter()
        .map(to_mm)
        .collect();
    let mut at = DVec2::ZERO;
    let mut mode = "G1";
    let mut worst: f64 = 0.0;
    for line in arcs.lines().take_while(|l| *l != "M5") {
        let Line::Block(b) = parse_line(line).unwrap() else {
            continue;
        };
        if b.g.contains(20) {
            mode = "G2";
        } else if b.g.contains(30) {
            mode = "G3";
        } else if b.g.contains(10) || b.g.contains(0) {
            mode = if b.g.contains(0) { "G0" } else { "G1" };
        }
        let Some(end) = b.get(b'X').zip(b.get(b'Y')).map(|(x, y)| DVec2::new(x, y)) else {
            continue;
        };
        if mode == "G2" || mode == "G3" {
            let centre = at + DVec2::new(b.get(b'I').unwrap(), b.get(b'J').unwrap());
            let piece = sld::export::arcs::Piece::Arc {
                end,
                centre,
                ccw: mode == "G3",
            };
            for q in sld::export::arcs::sample_piece(at, &piece, 12) {
                worst = worst.max(distance_to_polyline(q, &dense));
            }
        }
        at = end;
    }
    assert!(worst < 0.02 + 0.002, "arc strays {worst} mm");
}

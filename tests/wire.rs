//! Wire bending: limits, springback, the rebuilt shape, crossings, and every output read back.

use glam::DVec2;
use sld::export::wire::{self, WireError, commanded, crossings, read_csv, rebuild};
use sld::gcode::parse::parse_line;
use sld::machine::{Profile, WireSettings};

fn diwire() -> WireSettings {
    Profile::load("diwire").unwrap().wire.unwrap()
}

fn circle(r: f64) -> Vec<DVec2> {
    (0..=720)
        .map(|i| {
            let a = i as f64 / 720.0 * std::f64::consts::TAU;
            DVec2::new(r * a.cos(), r * a.sin())
        })
        .collect()
}

fn square(side: f64) -> Vec<DVec2> {
    let corners = [
        DVec2::ZERO,
        DVec2::new(side, 0.0),
        DVec2::new(side, side),
        DVec2::new(0.0, side),
        DVec2::ZERO,
    ];
    corners
        .windows(2)
        .flat_map(|w| (0..100).map(move |k| w[0].lerp(w[1], k as f64 / 100.0)))
        .chain(std::iter::once(DVec2::ZERO))
        .collect()
}

fn spiral() -> Vec<DVec2> {
    (0..=3000)
        .map(|i| {
            let a = i as f64 / 3000.0 * 3.0 * std::f64::consts::TAU;
            let r = 20.0 + 6.0 * a;
            DVec2::new(r * a.cos(), r * a.sin())
        })
        .collect()
}

/// Limits every row must respect, `--force` or not: feeds between bends at least the bender's
/// minimum, pin travel within its range, angles on its resolution.
fn assert_limits(plan: &wire::BendPlan, w: &WireSettings) {
    let n = plan.rows.len();
    for (i, r) in plan.rows.iter().enumerate() {
        assert!(
            r.commanded_deg.abs() <= w.max_bend_deg + 1e-9,
            "row {i}: {r:?}"
        );
        let steps = r.bend_deg / w.bend_resolution_deg;
        assert!(
            (steps - steps.round()).abs() < 1e-6,
            "row {i} not on the resolution: {r:?}"
        );
        if i + 1 < n {
            assert!(
                r.feed_mm >= w.min_feed_mm - 1e-9,
                "row {i} feed too short: {r:?}"
            );
        }
        assert!(r.bend_deg == 0.0 || r.bend_deg.abs() >= w.springback.min_kept_deg);
        // Springback: commanded = a·target + b per sign.
        assert!((r.commanded_deg - commanded(w, r.bend_deg)).abs() < 1e-9);
        if r.bend_deg > 0.0 {
            assert!(r.commanded_deg > r.bend_deg, "springback over-bends");
        }
    }
}

#[test]
fn circle_square_and_spiral_bend_within_tolerance() {
    let w = diwire();
    for (name, curve) in [
        ("circle", circle(40.0)),
        ("square", square(60.0)),
        ("spiral", spiral()),
    ] {
        let plan = wire::plan(&curve, &w, 0.5, false, false).unwrap();
        assert!(
            plan.max_deviation_mm <= 0.5,
            "{name}: {}",
            plan.max_deviation_mm
        );
        assert!(plan.mean_deviation_mm < plan.max_deviation_mm);
        assert_limits(&plan, &w);
        assert!(plan.crossings.is_empty(), "{name} does not cross itself");
        let total: f64 = plan.rows.iter().map(|r| r.bend_deg).sum();
        match name {
            // An open loop from a point back to it turns once around, less the closing turn.
            "circle" => assert!((total - 360.0).abs() < 20.0, "{name}: {total}"),
            "square" => assert!((total - 270.0).abs() < 1e-9, "{name}: {total}"),
            _ => {}
        }
    }
    // The square: four corners, long straight feeds between.
    let plan = wire::plan(&square(60.0), &w, 0.5, false, false).unwrap();
    let bends: Vec<_> = plan.rows.iter().filter(|r| r.bend_deg != 0.0).collect();
    assert_eq!(bends.len(), 3, "three bends join four sides: {bends:?}");
    assert!(bends.iter().all(|r| (r.bend_deg - 90.0).abs() < 1e-9));
    // Tight curves get more bends than gentle ones.
    let tight = wire::plan(&circle(15.0), &w, 0.5, false, false).unwrap();
    let gentle = wire::plan(&circle(80.0), &w, 0.5, false, false).unwrap();
    let per_mm = |p: &wire::BendPlan, r: f64| p.rows.len() as f64 / (std::f64::consts::TAU * r);
    assert!(per_mm(&tight, 15.0) > per_mm(&gentle, 80.0));
}

#[test]
fn crossings_are_found_exactly() {
    // A figure eight (lemniscate of Gerono) crosses itself once, at the origin, halfway along.
    let eight: Vec<DVec2> = (0..=4000)
        .map(|i| {
            let t = std::f64::consts::FRAC_PI_2 + i as f64 / 4000.0 * std::f64::consts::TAU;
            DVec2::new(50.0 * t.sin(), 50.0 * t.sin() * t.cos())
        })
        .collect();
    let c = crossings(&eight);
    assert_eq!(c.len(), 1, "{c:?}");
    assert!(DVec2::from(c[0].point).length() < 1e-6);
    let total: f64 = eight.windows(2).map(|w| w[0].distance(w[1])).sum();
    assert!((c[0].first_mm - total / 4.0).abs() < 0.01 * total, "{c:?}");
    assert!((c[0].second_mm - 3.0 * total / 4.0).abs() < 0.01 * total);
    // Through the bend plan: the rebuilt wire has the crossing too, and --hop rotates around it.
    let mut w = Profile::load("diy-grbl-bender").unwrap().wire.unwrap();
    let plan = wire::plan(&eight, &w, 0.5, true, false).unwrap();
    assert_eq!(plan.crossings.len(), 1);
    let rot: Vec<f64> = plan
        .rows
        .iter()
        .map(|r| r.rotate_deg)
        .filter(|&r| r != 0.0)
        .collect();
    assert_eq!(rot, vec![wire::HOP_DEG, -wire::HOP_DEG]);
    w.three_d = false;
    assert_eq!(
        wire::plan(&eight, &w, 0.5, true, false).unwrap_err(),
        WireError::NoRotation
    );
    // A plain sequence has rotation 0.
    let flat = wire::plan(&eight, &w, 0.5, false, false).unwrap();
    assert!(flat.rows.iter().all(|r| r.rotate_deg == 0.0));
}

#[test]
fn outputs_read_back_to_the_same_shape() {
    let w = Profile::load("diy-grbl-bender").unwrap().wire.unwrap();
    let plan = wire::plan(&spiral(), &w, 0.5, false, false).unwrap();
    let csv = wire::to_csv(&plan);
    assert!(csv.starts_with("index,feed_mm,bend_deg,commanded_deg,rotate_deg\n"));
    let rows = read_csv(&csv).unwrap();
    let back = wire::BendPlan {
        rows,
        ..plan.clone()
    };
    let (a, b) = (rebuild(&plan), rebuild(&back));
    let drift = a
        .iter()
        .zip(&b)
        .map(|(p, q)| p.distance(*q))
        .fold(0.0, f64::max);
    assert!(drift < 0.05, "CSV rounding moves the wire {drift} mm");
    let json: serde_json::Value =
        serde_json::from_str(&serde_json::to_string(&plan).unwrap()).unwrap();
    assert_eq!(json["rows"].as_array().unwrap().len(), plan.rows.len());
    // DIWire list: the feeds add up and the bends are the commanded angles.
    let list = wire::to_diwire(&plan);
    let feed: f64 = list
        .lines()
        .filter_map(|l| l.strip_prefix("FEED "))
        .map(|v| v.parse::<f64>().unwrap())
        .sum();
    let expected: f64 = plan.rows.iter().map(|r| r.feed_mm).sum();
    assert!((feed - expected).abs() < 0.01);
    let bends = list.lines().filter(|l| l.starts_with("BEND ")).count();
    assert_eq!(
        bends,
        plan.rows.iter().filter(|r| r.commanded_deg != 0.0).count()
    );
    // GRBL G-code for the DIY bender: every line parses, the feed axis carries the wire.
    let g = wire::to_gcode(&plan, &w, 3000.0).unwrap();
    let mut fed = 0.0;
    for line in g.lines() {
        let block = parse_line(line).unwrap_or_else(|e| panic!("{line}: {e}"));
        if let sld::gcode::parse::Line::Block(b) = block {
            fed += b.get(b'X').unwrap_or(0.0);
        }
    }
    assert!((fed - expected).abs() < 0.01);
    assert!(g.ends_with("M2\n"));
}

#[test]
fn impossible_limits_give_a_clear_error() {
    let mut w = diwire();
    w.max_bend_deg = 5.0;
    match wire::plan(&square(60.0), &w, 0.5, false, false) {
        Err(WireError::BendTooSharp { angle, max, .. }) => {
            assert!((angle - 90.0).abs() < 1e-9 && max == 5.0);
        }
        other => panic!("{other:?}"),
    }
    let mut coarse = diwire();
    coarse.min_feed_mm = 30.0;
    let e = wire::plan(&circle(20.0), &coarse, 0.5, false, false).unwrap_err();
    assert!(e.to_string().contains("minimum feed of 30 mm"), "{e}");
    assert!(
        wire::plan(&circle(20.0), &coarse, 0.5, false, true).is_ok(),
        "--force writes it"
    );
}

#[test]
fn a_fixture_drawing_bends_and_is_timed() {
    let d = sld::drawing::Drawing::read(std::path::Path::new("fixtures/dolphin.sld.json")).unwrap();
    let placement = sld::place::Placement {
        width_mm: Some(300.0),
        ..Default::default()
    };
    let curve = wire::drawing_polyline(&d, &placement).unwrap();
    let w = diwire();
    // The dolphin's fin and tail tips are near-cusps that a 4 mm minimum feed cannot follow
    // within 0.5 mm: the export refuses without --force, and with it stays within 2 mm
    // (measured 1.66 mm at the tips, 0.24 mm on average).
    let e = wire::plan(&curve, &w, 0.5, false, false).unwrap_err();
    assert!(
        matches!(
            e,
            WireError::Deviation { .. } | WireError::FeedTooShort { .. }
        ),
        "{e}"
    );
    let plan = wire::plan(&curve, &w, 0.5, false, true).unwrap();
    assert!(
        plan.max_deviation_mm < 2.0 && plan.mean_deviation_mm < 0.3,
        "{plan:?}"
    );
    assert_limits(&plan, &w);
    let e = wire::estimate(&plan, &w);
    let feed: f64 = plan.rows.iter().map(|r| r.feed_mm).sum();
    assert!((e.wire_length_mm - feed - w.lead_in_mm - w.lead_out_mm).abs() < 1e-9);
    assert!(e.total_seconds > feed / w.feed_speed_mm_s);
    assert!(e.bends > 10);
    let png = wire::preview_png(&curve, &plan, 300).unwrap();
    let img = image::load_from_memory(&png).unwrap();
    assert_eq!(img.width().max(img.height()), 300);
}

#[test]
fn split_corners_do_not_drift_along_the_wire() {
    // The horse's hooves and tail need many split corners; steering from the built wire keeps
    // the rest of the drawing on the curve (measured 0.30 mm on average at 400 mm, 2.7 mm at
    // the worst hoof) and the wire never crosses itself at a split.
    let d = sld::drawing::Drawing::read(std::path::Path::new("fixtures/horse.sld.json")).unwrap();
    let placement = sld::place::Placement {
        width_mm: Some(400.0),
        ..Default::default()
    };
    let curve = wire::drawing_polyline(&d, &placement).unwrap();
    let w = diwire();
    let plan = wire::plan(&curve, &w, 0.5, false, true).unwrap();
    assert!(
        plan.mean_deviation_mm < 0.4,
        "mean {}",
        plan.mean_deviation_mm
    );
    assert!(plan.max_deviation_mm < 3.5, "max {}", plan.max_deviation_mm);
    assert!(plan.crossings.is_empty(), "{:?}", plan.crossings);
    assert_limits(&plan, &w);
}

#[test]
fn a_letter_fixture_bends_within_the_tolerance_without_force() {
    // `sld generate --text O --seed 1`: a drawing with no near-cusps.
    let d =
        sld::drawing::Drawing::read(std::path::Path::new("fixtures/letter-o.sld.json")).unwrap();
    let placement = sld::place::Placement {
        width_mm: Some(150.0),
        ..Default::default()
    };
    let curve = wire::drawing_polyline(&d, &placement).unwrap();
    let w = diwire();
    let plan = wire::plan(&curve, &w, 0.5, false, false).unwrap();
    assert!(plan.max_deviation_mm <= 0.5, "{}", plan.max_deviation_mm);
    assert_limits(&plan, &w);
    // Reading the CSV back rebuilds the same wire.
    let rows = wire::read_csv(&wire::to_csv(&plan)).unwrap();
    assert_eq!(rows.len(), plan.rows.len());
}

/// A random wobbly open curve: a walk of `n` 2 mm steps whose heading turns by the given
/// amounts (radians), densified to 0.25 mm.
fn wobble(turns: &[f64]) -> Vec<DVec2> {
    let (mut p, mut heading) = (DVec2::ZERO, 0.0f64);
    let mut out = vec![p];
    for t in turns {
        heading += t;
        let step = DVec2::from_angle(heading) * 2.0;
        for _ in 0..8 {
            p += step / 8.0;
            out.push(p);
        }
    }
    out
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
    #[test]
    fn force_never_exceeds_a_limit(
        turns in proptest::collection::vec(-1.2f64..1.2, 4..60),
        min_feed in 2.0f64..12.0,
    ) {
        let mut w = diwire();
        w.min_feed_mm = min_feed;
        // With --force a plan either keeps every limit or is refused (a bend past the pin).
        match wire::plan(&wobble(&turns), &w, 0.3, false, true) {
            Ok(plan) => assert_limits(&plan, &w),
            Err(e) => proptest::prop_assert!(matches!(e, WireError::BendTooSharp { .. }), "{e}"),
        }
    }
}

/// The wire a bends CSV describes, rebuilt from the text alone (not sld's reader): straight
/// feeds of `feed_mm`, turning by `bend_deg` after each, from `start` heading `heading_deg`.
fn wire_from_csv(csv: &str, start: DVec2, heading_deg: f64) -> Vec<DVec2> {
    let (mut p, mut heading) = (start, heading_deg.to_radians());
    let mut out = vec![p];
    for line in csv.lines().skip(1) {
        let cols: Vec<f64> = line.split(',').map(|c| c.parse().unwrap()).collect();
        p += DVec2::from_angle(heading) * cols[1];
        out.push(p);
        heading += cols[2].to_radians();
    }
    out
}

fn point_to_polyline(p: DVec2, line: &[DVec2]) -> f64 {
    line.windows(2)
        .map(|w| {
            let d = w[1] - w[0];
            let t = ((p - w[0]).dot(d) / d.length_squared().max(1e-18)).clamp(0.0, 1.0);
            p.distance(w[0] + t * d)
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn drawings_fitted_for_a_bender_bend_without_force() {
    for (fixture, machine, width) in [
        ("fixtures/dolphin.sld.json", "diwire", 100.0),
        ("fixtures/horse.sld.json", "diy-grbl-bender", 80.0),
    ] {
        let mut d = sld::drawing::Drawing::read(std::path::Path::new(fixture)).unwrap();
        let profile = Profile::load(machine).unwrap();
        let w = profile.wire.clone().unwrap();
        let min_radius = sld::machine::radius::min_radius_mm(
            &profile,
            sld::machine::radius::Stitch::Running {
                stitch_mm: sld::machine::radius::RUNNING_STITCH_MM,
            },
            sld::machine::radius::WIRE_TOLERANCE_MM,
        );
        let limit = sld::generate::optimize::RadiusLimit {
            min_radius_mm: min_radius,
            width_mm: width,
            weight: sld::generate::optimize::fit::FIT_RADIUS_WEIGHT,
        };
        let _ = sld::generate::optimize::fit::fit(
            &mut d.curve,
            limit,
            sld::generate::optimize::fit::FIT_STEPS,
            |_, _| std::ops::ControlFlow::Continue(()),
        );
        let placement = sld::place::Placement {
            width_mm: Some(width),
            ..Default::default()
        };
        let curve = wire::drawing_polyline(&d, &placement).unwrap();
        // No --force: every limit and the 0.5 mm tolerance hold.
        let plan = wire::plan(&curve, &w, 0.5, false, false)
            .unwrap_or_else(|e| panic!("{fixture} on {machine}: {e}"));
        assert_limits(&plan, &w);
        assert!(
            plan.max_deviation_mm <= 0.5 && plan.mean_deviation_mm <= 0.3,
            "{fixture} on {machine}: {:.2} / {:.2} mm",
            plan.max_deviation_mm,
            plan.mean_deviation_mm
        );
        // The CSV alone, rebuilt here, lies on the drawing as closely (the CSV rounds feeds
        // to 0.001 mm and angles to 0.01°).
        let csv = wire::to_csv(&plan);
        let rebuilt = wire_from_csv(&csv, DVec2::from(plan.start), plan.heading_deg);
        let far = curve
            .iter()
            .map(|p| point_to_polyline(*p, &rebuilt))
            .fold(0.0, f64::max);
        assert!(far <= 0.55, "{fixture}: the CSV's wire strays {far:.2} mm");
    }
}

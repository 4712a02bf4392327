//! Route initialization and the subject's parts, on images written to disk and decoded: the
//! route visits every chosen fragment exactly once, a two-part image is drawn in both parts,
//! a thin bar is drawn as its outline, the line is attracted to edges the route did not
//! choose (so bridges settle onto them), a bridge follows an edge the route leaves undrawn, a
//! long faint line is chosen before short bright loops of its length, a user's mask of the
//! wrong size is a clear error, the bending energy's gradient is exact, the subject's
//! boundary counts its holes and a thin line once, and `sld bench route` plans a route to its
//! goal, its estimate of TSP art within 10 % of the tour on every fixture.

mod support;

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use glam::DVec2;
use image::{Rgba, RgbaImage};
use sld::generate::edges::graph;
use sld::generate::optimize::losses;
use sld::generate::subject::SubjectChoice;
use sld::generate::target::Target;
use sld::generate::{self, GenerateParams, Source, route};

/// Writes `image` as a PNG in `dir` and returns its path.
fn png(dir: &Path, name: &str, image: &RgbaImage) -> PathBuf {
    let path = dir.join(name);
    image.save(&path).unwrap();
    path
}

/// A black shape on a transparent background: `inside(x, y)` says which pixels are ink.
fn shape(w: u32, h: u32, inside: impl Fn(f64, f64) -> bool) -> RgbaImage {
    RgbaImage::from_fn(w, h, |x, y| {
        if inside(x as f64 + 0.5, y as f64 + 0.5) {
            Rgba([0, 0, 0, 255])
        } else {
            Rgba([0, 0, 0, 0])
        }
    })
}

fn quick(steps: usize) -> GenerateParams {
    let mut p = GenerateParams::default();
    p.optimize.steps = steps;
    p.optimize.samples = 1200;
    p
}

/// The distance from `q` to the polyline.
fn distance_to(line: &[DVec2], q: DVec2) -> f64 {
    line.windows(2)
        .map(|w| sld::geom::distance_to_segment(q, w[0], w[1]))
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn the_route_visits_every_chosen_fragment_exactly_once() {
    let target = Target::from_file(Path::new("fixtures/zebra.png"), &SubjectChoice::Auto).unwrap();
    let fragments = target.fragments();
    let chosen = route::select(
        &fragments,
        0.6,
        route::salience_bar(&target),
        route::route_goal(
            route::tsp_art_length(&target),
            route::boundary_length(&target),
            0.6,
        ),
    );
    assert!(chosen.len() > 20, "{} fragments chosen", chosen.len());
    let line = route::plan(&target, &fragments, &chosen, route::RouteEnds::Free);
    let dense = sld::geom::resample(&line, 0.5);
    for &i in &chosen {
        let f = &fragments[i];
        // Visited: every point of the fragment lies on the route.
        let worst = f
            .points
            .iter()
            .map(|&q| distance_to(&line, q))
            .fold(0.0, f64::max);
        assert!(worst <= 1.0, "fragment {i} is {worst:.2} px off the route");
        // Once: the route does not run along it a second time (its length within 1 px of
        // the fragment is about the fragment's own, not twice it).
        let near: f64 = dense
            .windows(2)
            .filter(|w| f.points.iter().any(|q| q.distance(w[0]) <= 1.0))
            .map(|w| w[0].distance(w[1]))
            .sum();
        assert!(
            near < 1.5 * f.length + 6.0,
            "fragment {i} ({:.0} px) has {near:.0} px of route along it",
            f.length
        );
    }
}

#[test]
fn a_two_part_image_is_drawn_in_both_parts() {
    let dir = tempfile::tempdir().unwrap();
    // Two discs far apart: the old generator kept the larger part only.
    let image = shape(400, 200, |x, y| {
        (x - 100.0).hypot(y - 100.0) < 60.0 || (x - 300.0).hypot(y - 100.0) < 45.0
    });
    let path = png(dir.path(), "two.png", &image);
    let g = generate::generate(&Source::Image(path), &quick(150), |_| {
        ControlFlow::Continue(())
    })
    .unwrap();
    let d = &g.drawing;
    let line = d.source_samples(20 * d.curve.spans() + 1);
    for (centre, r) in [
        (DVec2::new(100.0, 100.0), 60.0),
        (DVec2::new(300.0, 100.0), 45.0),
    ] {
        let rim: Vec<DVec2> = (0..72)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 72.0;
                centre + r * DVec2::new(a.cos(), a.sin())
            })
            .collect();
        let covered = rim.iter().filter(|&&q| distance_to(&line, q) < 4.0).count();
        assert!(
            covered > 60,
            "disc at {centre}: {covered} of 72 rim points drawn"
        );
    }
}

#[test]
fn a_thin_bar_is_drawn_as_its_outline() {
    let dir = tempfile::tempdir().unwrap();
    // A bar 8 px wide and 200 px long.
    let image = shape(300, 60, |x, y| {
        (50.0..250.0).contains(&x) && (26.0..34.0).contains(&y)
    });
    let path = png(dir.path(), "bar.png", &image);
    let g = generate::generate(&Source::Image(path), &quick(200), |_| {
        ControlFlow::Continue(())
    })
    .unwrap();
    let d = &g.drawing;
    let line = d.source_samples(40 * d.curve.spans() + 1);
    // The line crosses the midline only near the bar's ends.
    let mid = 30.0;
    for w in line.windows(2) {
        if (w[0].y - mid) * (w[1].y - mid) < 0.0 {
            let x = 0.5 * (w[0].x + w[1].x);
            assert!(
                !(70.0..230.0).contains(&x),
                "the line crosses the bar's midline at x = {x:.1}"
            );
        }
    }
    // And it runs along both long sides.
    for side in [26.0, 34.0] {
        let along = (60..240)
            .step_by(10)
            .filter(|&x| distance_to(&line, DVec2::new(x as f64, side)) < 2.0)
            .count();
        assert!(along >= 16, "side y = {side}: {along} of 18 points drawn");
    }
}

/// The subject's boundary, which sets the length goal of a subject of many holes, counts a
/// hole's rim beside the outline, and a thin line once along its centre, not round both sides.
#[test]
fn the_boundary_counts_holes_and_a_thin_line_once() {
    let dir = tempfile::tempdir().unwrap();
    let centre = |x: f64, y: f64| (x - 200.0).hypot(y - 200.0);
    let boundary = |name: &str, inside: &dyn Fn(f64, f64) -> bool| {
        let path = png(dir.path(), name, &shape(400, 400, inside));
        let target = Target::from_file(&path, &SubjectChoice::Auto).unwrap();
        (route::boundary_length(&target), target.frame.scale)
    };
    // A ring 60 px thick: its outline and its hole's rim.
    let (ring, scale) = boundary("ring.png", &|x, y| (90.0..=150.0).contains(&centre(x, y)));
    let want = 2.0 * std::f64::consts::PI * (150.0 + 90.0) / scale;
    assert!(
        (ring / want - 1.0).abs() < 0.06,
        "ring {ring:.0} px, want {want:.0}"
    );
    // A circle drawn as a line 2 px wide: once round.
    let (line, scale) = boundary("line.png", &|x, y| (centre(x, y) - 149.0).abs() <= 1.0);
    let want = 2.0 * std::f64::consts::PI * 149.0 / scale;
    assert!(
        (line / want - 1.0).abs() < 0.1,
        "line {line:.0} px, want {want:.0}"
    );
}

#[test]
fn a_mask_of_the_wrong_size_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let mask = png(dir.path(), "mask.png", &shape(50, 50, |_, _| true));
    let choice = SubjectChoice::Mask(mask.clone());
    let Err(err) = Target::from_file(Path::new("fixtures/horse.png"), &choice) else {
        panic!("a 50×50 mask for a 400×328 image was accepted");
    };
    let message = err.to_string();
    assert!(
        message.contains("mask.png") && message.contains("50×50") && message.contains("400×328"),
        "{message}"
    );
    // A mask of the right size is used as the subject.
    let right = png(
        dir.path(),
        "right.png",
        &RgbaImage::from_fn(400, 328, |x, _| {
            if x < 200 {
                Rgba([255, 255, 255, 255])
            } else {
                Rgba([0, 0, 0, 255])
            }
        }),
    );
    let t =
        Target::from_file(Path::new("fixtures/horse.png"), &SubjectChoice::Mask(right)).unwrap();
    assert_eq!(t.method.name(), "mask");
}

/// A wavy polyline with a little zig-zag: every term has curvature to work on.
fn wavy(n: usize, amplitude: f64) -> Vec<DVec2> {
    (0..n)
        .map(|i| {
            let t = i as f64 / (n - 1) as f64;
            DVec2::new(
                50.0 + 300.0 * t + 3.0 * (i % 3) as f64,
                200.0 + amplitude * (7.0 * t).sin(),
            )
        })
        .collect()
}

/// Checks the gradient `loss` adds (at weight 2) against central finite differences of its
/// value, at every sample and axis.
fn assert_matches_finite_differences(
    pts: &[DVec2],
    loss: impl Fn(&[DVec2], f64, &mut [DVec2]) -> f64,
) {
    let mut grad = vec![DVec2::ZERO; pts.len()];
    loss(pts, 2.0, &mut grad);
    let h = 1e-5;
    for i in 0..pts.len() {
        for axis in 0..2 {
            let eval = |d: f64| {
                let mut x = pts.to_vec();
                x[i][axis] += d;
                let mut g = vec![DVec2::ZERO; x.len()];
                2.0 * loss(&x, 1.0, &mut g)
            };
            let fd = (eval(h) - eval(-h)) / (2.0 * h);
            let err = (fd - grad[i][axis]).abs() / (1.0 + fd.abs());
            assert!(
                err < 1e-5,
                "sample {i} axis {axis}: fd {fd} vs {}",
                grad[i][axis]
            );
        }
    }
}

#[test]
fn bending_gradient_matches_finite_differences() {
    assert_matches_finite_differences(&wavy(40, 80.0), losses::bending);
    // It is the discrete ∫κ² ds: a circle of radius r gives about 2π / r.
    let r = 40.0;
    let circle: Vec<DVec2> = (0..=400)
        .map(|k| r * DVec2::from_angle(k as f64 * std::f64::consts::TAU / 400.0))
        .collect();
    let e = losses::bending(&circle, 1.0, &mut vec![DVec2::ZERO; circle.len()]);
    let want = std::f64::consts::TAU / r;
    assert!((e - want).abs() < 0.01 * want, "{e} vs {want}");
}

#[test]
fn curvature_limit_gradient_matches_finite_differences() {
    // Tight wiggles (radius down to a few px) against a limit of 1/15 px⁻¹: some samples over
    // the limit, some under.
    let pts = wavy(60, 60.0);
    let mut probe = vec![DVec2::ZERO; pts.len()];
    assert!(losses::curvature_limit(&pts, 1.0 / 15.0, 1.0, &mut probe) > 0.0);
    assert_matches_finite_differences(&pts, |x, w, g| losses::curvature_limit(x, 1.0 / 15.0, w, g));
    // Nothing bends more than a circle of radius 40 allows at a limit of radius 30: no loss.
    let circle: Vec<DVec2> = (0..=200)
        .map(|k| 40.0 * DVec2::from_angle(k as f64 * std::f64::consts::TAU / 200.0))
        .collect();
    let mut g = vec![DVec2::ZERO; circle.len()];
    assert_eq!(
        losses::curvature_limit(&circle, 1.0 / 30.0, 1.0, &mut g),
        0.0
    );
    assert!(g.iter().all(|v| *v == DVec2::ZERO));
    // At a limit of radius 50 it costs about its length times (1/40 − 1/50)².
    let e = losses::curvature_limit(&circle, 1.0 / 50.0, 1.0, &mut g);
    let want = std::f64::consts::TAU * 40.0 * (1.0 / 40.0 - 1.0 / 50.0f64).powi(2);
    assert!((e - want).abs() < 0.02 * want, "{e} vs {want}");
}

#[test]
fn the_line_is_attracted_to_edges_the_route_did_not_choose() {
    use sld::generate::optimize::guidance::{EdgeChamfer, EdgeWeights, Guidance, SampleView};
    let mut target =
        Target::from_file(Path::new("fixtures/zebra.png"), &SubjectChoice::Auto).unwrap();
    let fragments = graph::trace(&target.edges, &target.strength);
    // At detail 0 the route draws the outline and only the strongest stripes.
    generate::route_curve(&mut target, 0.0, generate::Ends::Free, 1.0).unwrap();
    let unchosen: Vec<&graph::Fragment> = fragments
        .iter()
        .filter(|f| {
            f.length > 40.0
                && f.pixels
                    .iter()
                    .all(|&i| target.edges[i] == sld::generate::edges::Edge::None)
        })
        .collect();
    assert!(unchosen.len() > 10, "{} unchosen fragments", unchosen.len());
    let weights = EdgeWeights {
        contour: 3.0,
        interior: 0.2,
        line: 3.0,
    };
    let mut rng = sld::generate::rng::Rng::new(1);
    let mut chamfer = EdgeChamfer::new(&target, 1.0, 0.0, weights, &mut rng);
    let (mut pull, mut far, mut length) = (0.0, 0.0, 0.0);
    for f in &unchosen {
        // A line lying along the fragment, as a bridge settled onto it would.
        let mut grad = vec![DVec2::ZERO; f.points.len()];
        let view = SampleView {
            positions: &f.points,
            widths: None,
            step: 0,
            steps: 1,
        };
        let terms = chamfer.evaluate(&view, &mut grad, None);
        pull += terms.iter().find(|(n, _)| *n == "attraction").unwrap().1;
        far += f
            .points
            .iter()
            .map(|&p| target.edge_distance.sample(p))
            .sum::<f64>();
        length += f.points.len() as f64;
    }
    // The fragments are far from what the route draws…
    assert!(
        far / length > 3.0,
        "{:.2} px from the chosen edges",
        far / length
    );
    // …but a line along them feels almost no pull away (attraction per px of line).
    assert!(
        pull / length < 0.5,
        "attraction {:.2} per px",
        pull / length
    );
}

/// `sld bench route` on every fixture: the zebra's route planned to its goal, and the
/// closed-form estimate of TSP art within 10 % of the tour on all of them.
#[test]
fn sld_bench_route_times_the_parts_of_a_route_it_plans_to_its_goal() {
    let mut images: Vec<String> = std::fs::read_dir("fixtures")
        .unwrap()
        .map(|e| e.unwrap().path().to_string_lossy().into_owned())
        .filter(|p| p.ends_with(".png"))
        .collect();
    images.sort();
    assert!(images.len() >= 22, "{images:?}");
    let mut args = vec!["bench", "route"];
    args.extend(images.iter().map(String::as_str));
    let text = support::sld_stdout(&args);
    let row = text
        .lines()
        .find(|l| l.starts_with("| zebra.png |"))
        .unwrap_or_else(|| panic!("no row for the zebra:\n{text}"));
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    let (fragments, chosen): (usize, usize) =
        (cells[3].parse().unwrap(), cells[4].parse().unwrap());
    assert!(0 < chosen && chosen < fragments, "{row}");
    // "3217 (3242)", "5790 (51)", "5840 (730)": a length and its goal, or a length and its ms.
    let pair = |cell: &str| -> Vec<f64> {
        cell.split(|c: char| c == '(' || c == ')' || c.is_whitespace())
            .filter_map(|s| s.parse().ok())
            .collect()
    };
    let (route, estimate, tour) = (pair(cells[5]), pair(cells[7]), pair(cells[8]));
    // The goal is set by the estimate of TSP art and the subject's boundary, and the curve
    // the route becomes comes within 2 % of it.
    let target = Target::from_file(Path::new("fixtures/zebra.png"), &SubjectChoice::Auto).unwrap();
    let boundary = route::boundary_length(&target);
    let goal = route::route_goal(estimate[0], boundary, GenerateParams::default().detail);
    assert!((route[1] - goal).abs() <= 1.0, "{row}: goal {goal:.0}");
    assert!(
        (route[0] - goal).abs() <= 0.02 * goal,
        "{row}: goal {goal:.0}"
    );
    // On every fixture the estimate stands for the tour the grader runs: within 10 % of it,
    // and its ratio printed is the two lengths'.
    let rows: Vec<&str> = text.lines().filter(|l| l.contains(".png |")).collect();
    assert_eq!(rows.len(), images.len(), "{text}");
    for row in rows {
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        let (estimate, tour) = (pair(cells[7]), pair(cells[8]));
        let ratio: f64 = cells[9].parse().unwrap();
        assert!((ratio - estimate[0] / tour[0]).abs() < 0.002, "{row}");
        assert!((0.9..1.1).contains(&ratio), "{row}");
    }
    // Every timing a number of milliseconds: the target, trace, estimate, tour, route.
    let times = [cells[2], cells[6], cells[10]];
    assert!(
        times.iter().all(|t| t.parse::<f64>().is_ok()) && estimate.len() == 2 && tour.len() == 2,
        "{row}"
    );
    assert!(
        text.contains("length goal: estimate / TSP-art tour"),
        "{text}"
    );
    assert!(text.contains("choose and route: median"), "{text}");
}

/// A hand-made fragment along `points` (canvas px), its pixels where the points are.
fn fragment(
    points: Vec<DVec2>,
    kind: sld::generate::edges::Edge,
    strength: f64,
) -> graph::Fragment {
    let canvas = sld::generate::canvas::CANVAS;
    let mut pixels: Vec<usize> = points
        .iter()
        .map(|p| p.y.floor() as usize * canvas + p.x.floor() as usize)
        .collect();
    pixels.dedup();
    let length = sld::curve::polyline_length(&points);
    let closed = points.first().unwrap().distance(*points.last().unwrap()) < 1e-9;
    graph::Fragment {
        points,
        pixels,
        kind,
        strength,
        length,
        closed,
        emphasis: 1.0,
    }
}

/// Points every px along the segments through `corners`.
fn along(corners: &[DVec2]) -> Vec<DVec2> {
    let mut out = vec![corners[0]];
    for w in corners.windows(2) {
        let n = w[0].distance(w[1]).ceil().max(1.0) as usize;
        out.extend((1..=n).map(|s| w[0].lerp(w[1], s as f64 / n as f64)));
    }
    out
}

/// A circle of `r` px round `c`, every px, closed.
fn ring(c: DVec2, r: f64) -> Vec<DVec2> {
    let n = (std::f64::consts::TAU * r).ceil() as usize;
    let mut out: Vec<DVec2> = (0..n)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            c + r * DVec2::new(a.cos(), a.sin())
        })
        .collect();
    out.push(out[0]);
    out
}

#[test]
fn a_long_faint_line_is_chosen_before_short_bright_loops_of_its_length() {
    use sld::generate::edges::Edge;
    let centre = DVec2::new(256.0, 256.0);
    let mut fragments = vec![fragment(ring(centre, 200.0), Edge::Contour, 1.0)];
    // A cake's tier: one line across the subject, faint (the icing's pink on pink)…
    fragments.push(fragment(
        along(&[DVec2::new(76.0, 256.0), DVec2::new(436.0, 256.0)]),
        Edge::Line,
        0.14,
    ));
    // …against eight highlights of its icing, small bright loops away from everything.
    for k in 0..8 {
        let a = std::f64::consts::PI * (0.15 + 0.7 * (k % 4) as f64 / 3.0);
        let side = if k < 4 { -1.0 } else { 1.0 };
        let at = centre + 100.0 * DVec2::new(a.cos(), side * a.sin());
        fragments.push(fragment(ring(at, 6.0), Edge::Line, 0.5));
    }
    let outline = fragments[0].length;
    let tier = fragments[1].length;
    let loops: f64 = fragments[2..].iter().map(|f| f.length).sum();
    assert!(
        loops < tier,
        "the loops ({loops:.0} px) fit where the tier ({tier:.0} px) does"
    );
    // Room for the tier or the loops, not both.
    let chosen = route::select(&fragments, 0.5, 15.0, outline + tier + 20.0);
    assert!(
        chosen.contains(&1),
        "the tier is not drawn: chosen {chosen:?}"
    );
}

#[test]
fn a_bridge_follows_an_edge_the_route_leaves_undrawn() {
    use sld::generate::edges::Edge;
    let dir = tempfile::tempdir().unwrap();
    let disc = shape(400, 400, |x, y| (x - 200.0).hypot(y - 200.0) < 190.0);
    let target =
        Target::from_file(&png(dir.path(), "disc.png", &disc), &SubjectChoice::Auto).unwrap();
    let (a, b) = (DVec2::new(180.5, 260.5), DVec2::new(240.5, 260.5));
    let top = DVec2::new(210.5, 240.5);
    let fragments = vec![
        fragment(along(&[DVec2::new(120.5, 260.5), a]), Edge::Line, 0.8),
        fragment(along(&[b, DVec2::new(300.5, 260.5)]), Edge::Line, 0.8),
        // An edge arching over the gap, 72 px where the straight way is 60: not chosen.
        fragment(along(&[a, top, b]), Edge::Line, 0.3),
    ];
    let line = route::plan(&target, &fragments, &[0, 1], route::RouteEnds::Free);
    let d = distance_to(&line, top);
    assert!(d < 2.0, "the bridge passes {d:.1} px from the arch's top");
    // And it is still a bridge, not a detour round the subject.
    let length = sld::curve::polyline_length(&line);
    assert!(length < 120.0 + 2.0 * 72.0, "route of {length:.0} px");
}

#[test]
fn a_route_made_for_a_machine_aims_at_its_share_of_the_length_goal() {
    let target = Target::from_file(Path::new("fixtures/cake.png"), &SubjectChoice::Auto).unwrap();
    let fragments = target.fragments();
    let tsp_art = route::tsp_art_estimate(&target);
    let goal = route::route_goal(tsp_art, route::boundary_length(&target), 0.5);
    let drawn = |share: f64| {
        let (_, line) = route::choose_and_plan(
            &target,
            &fragments,
            tsp_art,
            0.5,
            route::RouteEnds::Free,
            share,
        );
        route::drawn_length(&line)
    };
    let (whole, share) = (drawn(1.0), drawn(0.8));
    assert!(
        (whole - goal).abs() < 0.05 * goal,
        "{whole:.0} px for a goal of {goal:.0}"
    );
    assert!(
        (share - 0.8 * goal).abs() < 0.05 * goal,
        "{share:.0} px for 0.8 of a goal of {goal:.0}"
    );
}

//! The generator: targets decoded from real image files, stippling, tours, every loss's gradient
//! against finite differences, the rasterizer's adjoint, pruning, end conditions, determinism.

use std::ops::ControlFlow;
use std::path::Path;

use glam::DVec2;
use sld::curve::{CurveGradient, SampleBasis, Urbs};
use sld::generate::edges::Edge;
use sld::generate::field::Field;
use sld::generate::optimize::guidance::{Combined, EdgeChamfer, EdgeWeights, Guidance, SampleView};
use sld::generate::optimize::losses;
use sld::generate::optimize::raster::{SoftRaster, tone_loss};
use sld::generate::optimize::{self, OptimizeParams};
use sld::generate::rng::Rng;
use sld::generate::route::{stipple, tour};
use sld::generate::subject::{SubjectChoice, SubjectMethod};
use sld::generate::target::{Target, TargetError};
use sld::generate::{self, Ends, GenerateError, GenerateParams, Init, Source, initial_curve};
use sld::grade::quality;

fn horse() -> Target {
    Target::from_file(Path::new("fixtures/horse.png"), &SubjectChoice::Auto).unwrap()
}

/// A wavy polyline of samples with varied spacing (no two samples coincide).
fn wavy_samples(m: usize, seed: u64) -> Vec<DVec2> {
    let mut rng = Rng::new(seed);
    (0..m)
        .map(|i| {
            let t = i as f64 / (m - 1) as f64;
            DVec2::new(
                60.0 + 380.0 * t + 6.0 * rng.uniform(),
                256.0 + 120.0 * (9.0 * t).sin() + 40.0 * (23.0 * t).cos() + 6.0 * rng.uniform(),
            )
        })
        .collect()
}

/// Checks `grad` of `loss` at `x` against central differences, coordinate by coordinate.
fn check_gradient(
    name: &str,
    x: &[DVec2],
    loss: impl Fn(&[DVec2]) -> f64,
    grad: &[DVec2],
    h: f64,
    tol: f64,
) {
    let mut worst: f64 = 0.0;
    for i in 0..x.len() {
        for axis in 0..2 {
            let mut plus = x.to_vec();
            let mut minus = x.to_vec();
            plus[i][axis] += h;
            minus[i][axis] -= h;
            let fd = (loss(&plus) - loss(&minus)) / (2.0 * h);
            let err = (fd - grad[i][axis]).abs() / (1.0 + fd.abs());
            worst = worst.max(err);
            assert!(
                err < tol,
                "{name}: sample {i} axis {axis}: fd {fd} vs analytic {}",
                grad[i][axis]
            );
        }
    }
    assert!(worst.is_finite());
}

#[test]
fn length_and_attraction_gradients_match_finite_differences() {
    let target = horse();
    let x = wavy_samples(60, 3);
    let mut g = vec![DVec2::ZERO; x.len()];
    losses::length(&x, 1.0, &mut g);
    check_gradient(
        "length",
        &x,
        |s| losses::length(s, 1.0, &mut vec![DVec2::ZERO; s.len()]),
        &g,
        1e-6,
        1e-5,
    );
    let dt = &target.edge_distance;
    let mut g = vec![DVec2::ZERO; x.len()];
    losses::attraction(&x, dt, 1.0, &mut g);
    check_gradient(
        "attraction",
        &x,
        |s| losses::attraction(s, dt, 1.0, &mut vec![DVec2::ZERO; s.len()]),
        &g,
        1e-6,
        1e-4,
    );
}

#[test]
fn coverage_gradient_matches_finite_differences() {
    let x = wavy_samples(80, 5);
    let mut rng = Rng::new(9);
    let targets: Vec<(DVec2, f64)> = (0..300)
        .map(|_| {
            (
                DVec2::new(40.0 + 420.0 * rng.uniform(), 100.0 + 300.0 * rng.uniform()),
                0.5 + rng.uniform(),
            )
        })
        .collect();
    let mut g = vec![DVec2::ZERO; x.len()];
    losses::coverage(&x, &targets, 1.0, &mut g);
    check_gradient(
        "coverage",
        &x,
        |s| losses::coverage(s, &targets, 1.0, &mut vec![DVec2::ZERO; s.len()]),
        &g,
        1e-6,
        1e-4,
    );
}

#[test]
fn repulsion_gradient_matches_finite_differences() {
    // Two strands running side by side 10 px apart (they repel) and crossing a third.
    let mut x: Vec<DVec2> = (0..40)
        .map(|i| DVec2::new(100.0 + 6.0 * i as f64, 200.0 + 3.0 * (i as f64 * 0.4).sin()))
        .collect();
    x.extend(
        (0..40)
            .rev()
            .map(|i| DVec2::new(103.0 + 6.0 * i as f64, 212.0 + 4.0 * (i as f64 * 0.3).cos())),
    );
    x.extend((0..30).map(|i| DVec2::new(230.0 + 1.3 * i as f64, 160.0 + 5.1 * i as f64)));
    let mut g = vec![DVec2::ZERO; x.len()];
    let e = losses::repulsion(&x, 25.0, 1.0, &mut g);
    assert!(e > 0.0, "side-by-side strands repel");
    assert!(g.iter().any(|v| v.length() > 1e-3));
    check_gradient(
        "repulsion",
        &x,
        |s| losses::repulsion(s, 25.0, 1.0, &mut vec![DVec2::ZERO; s.len()]),
        &g,
        1e-6,
        1e-4,
    );
    // Far apart, nothing happens.
    let far: Vec<DVec2> = (0..20).map(|i| DVec2::new(i as f64 * 50.0, 0.0)).collect();
    let mut g = vec![DVec2::ZERO; far.len()];
    assert_eq!(losses::repulsion(&far, 25.0, 1.0, &mut g), 0.0);
}

#[test]
fn soft_rasterizer_adjoint_matches_finite_differences() {
    let raster = SoftRaster {
        size: 64,
        canvas: 512.0,
        sigma: 1.0,
    };
    let x = wavy_samples(50, 11);
    let widths: Vec<f64> = (0..x.len()).map(|i| 0.6 + 0.05 * (i % 7) as f64).collect();
    let mut target = Field::new(64, 64);
    for (i, v) in target.data.iter_mut().enumerate() {
        *v = 0.3 * (((i % 64) as f64 * 0.2).sin() * 0.5 + 0.5);
    }
    let sigmas = [0.0, 2.0];
    let loss = |s: &[DVec2], w: &[f64]| {
        let r = raster.render(s, Some(w), 1.0);
        tone_loss(&r.ink, &target, &sigmas).0
    };
    let rendered = raster.render(&x, Some(&widths), 1.0);
    let (_, d_ink) = tone_loss(&rendered.ink, &target, &sigmas);
    let mut g = vec![DVec2::ZERO; x.len()];
    let mut gw = vec![0.0; x.len()];
    raster.backward(
        &rendered,
        &x,
        Some(&widths),
        1.0,
        &d_ink,
        &mut g,
        Some(&mut gw),
    );
    check_gradient("raster", &x, |s| loss(s, &widths), &g, 1e-5, 1e-3);
    for i in 0..x.len() {
        let h = 1e-6;
        let mut plus = widths.clone();
        let mut minus = widths.clone();
        plus[i] += h;
        minus[i] -= h;
        let fd = (loss(&x, &plus) - loss(&x, &minus)) / (2.0 * h);
        assert!(
            (fd - gw[i]).abs() < 1e-3 * (1.0 + fd.abs()),
            "width {i}: {fd} vs {}",
            gw[i]
        );
    }
    // Ink goes where the curve is.
    let mid = x[25] * (64.0 / 512.0);
    assert!(rendered.ink.sample(mid) > 0.05);
}

#[test]
fn full_loss_gradient_matches_finite_differences_on_curve_parameters() {
    let target = horse();
    let mut rng = Rng::new(2);
    let curve = initial_curve(&target, 40, Ends::Free, &mut rng).unwrap();
    let params = OptimizeParams {
        samples: 400,
        steps: 100,
        ..OptimizeParams::default()
    };
    let basis = SampleBasis::new(curve.len(), params.samples);
    let mut guidance = EdgeChamfer::new(
        &target,
        0.1,
        0.05,
        EdgeWeights {
            contour: 3.0,
            interior: 1.0,
            line: 1.0,
        },
        &mut rng,
    );
    let step = 50;
    let (_, grad) = optimize::loss_and_gradient(&curve, &basis, &mut guidance, &params, step);
    let total = |c: &Urbs, g: &mut dyn Guidance| {
        let (terms, _) = optimize::loss_and_gradient(c, &basis, g, &params, step);
        terms.iter().map(|(_, v)| v).sum::<f64>()
    };
    for k in [0, 7, 19, 33, 39] {
        let h = 1e-5;
        let mut plus = curve.clone();
        let mut minus = curve.clone();
        plus.points_mut()[k].x += h;
        minus.points_mut()[k].x -= h;
        let fd = (total(&plus, &mut guidance) - total(&minus, &mut guidance)) / (2.0 * h);
        assert!(
            (fd - grad.points[k].x).abs() < 2e-3 * (1.0 + fd.abs()),
            "point {k}: fd {fd} vs {}",
            grad.points[k].x
        );
        let mut plus = curve.clone();
        let mut minus = curve.clone();
        plus.weights_mut()[k] -= h;
        minus.weights_mut()[k] -= 3.0 * h;
        // Weights start at 1 (the clamp's edge): differentiate just below it.
        let fd = (total(&plus, &mut guidance) - total(&minus, &mut guidance)) / (2.0 * h);
        let mut below = curve.clone();
        below.weights_mut()[k] -= 2.0 * h;
        let (_, g2) = optimize::loss_and_gradient(&below, &basis, &mut guidance, &params, step);
        assert!(
            (fd - g2.weights[k]).abs() < 2e-3 * (1.0 + fd.abs()),
            "weight {k}: fd {fd} vs {}",
            g2.weights[k]
        );
    }
    let _ = CurveGradient::zeros(&curve);
}

#[test]
fn a_combined_guidance_sums_its_parts_and_reports_each_pull() {
    let target = horse();
    let weights = EdgeWeights {
        contour: 3.0,
        interior: 1.0,
        line: 1.0,
    };
    let chamfer =
        |weight: f64| EdgeChamfer::new(&target, weight, weight, weights, &mut Rng::new(4));
    let samples = wavy_samples(300, 3);
    let view = SampleView {
        positions: &samples,
        widths: None,
        step: 0,
        steps: 1,
    };
    let rms =
        |g: &[DVec2]| (g.iter().map(|v| v.length_squared()).sum::<f64>() / g.len() as f64).sqrt();
    let (mut alone, mut strong) = (vec![DVec2::ZERO; 300], vec![DVec2::ZERO; 300]);
    chamfer(0.1).evaluate(&view, &mut alone, None);
    chamfer(0.3).evaluate(&view, &mut strong, None);
    let mut combined = Combined::new(vec![
        ("weak", Box::new(chamfer(0.1))),
        ("strong", Box::new(chamfer(0.3))),
    ]);
    assert!(
        combined.gradient_norms().is_empty(),
        "nothing measured before a step"
    );
    let mut sum = vec![DVec2::ZERO; 300];
    let terms = combined.evaluate(&view, &mut sum, None);
    assert_eq!(terms.len(), 4);
    for ((s, a), b) in sum.iter().zip(&alone).zip(&strong) {
        assert!((*s - (*a + *b)).length() <= 1e-12 * (1.0 + s.length()));
    }
    let norms = combined.gradient_norms();
    assert_eq!(norms[0].0, "weak");
    assert_eq!(norms[1].0, "strong");
    assert!((norms[0].1 - rms(&alone)).abs() <= 1e-12 && norms[0].1 > 0.0);
    // The same term at three times the weight pulls three times as hard.
    assert!((norms[1].1 / norms[0].1 - 3.0).abs() < 1e-9, "{norms:?}");
}

#[test]
fn targets_come_from_alpha_or_segmentation() {
    let t = horse();
    // horse.png is RGBA but opaque: a black silhouette thresholded against its white border.
    assert_eq!(t.method, SubjectMethod::BorderThreshold);
    let dolphin =
        Target::from_file(Path::new("fixtures/dolphin.png"), &SubjectChoice::Auto).unwrap();
    assert_eq!(dolphin.method, SubjectMethod::Alpha);
    let area = t.mask_area() as f64 / (512.0 * 512.0);
    assert!(area > 0.15 && area < 0.6, "horse covers {area}");
    assert!(t.edges.contains(&Edge::Contour));
    // The mask's bounding box fills 75 % of the canvas on its longer side.
    let xs: Vec<usize> = (0..512 * 512)
        .filter(|&i| t.mask[i])
        .map(|i| i % 512)
        .collect();
    let width = xs.iter().max().unwrap() - xs.iter().min().unwrap() + 1;
    assert!((width as f64 - 384.0).abs() <= 3.0, "width {width}");

    // A photo: the subject is the face — both eyes and the nose inside, a quarter of the
    // frame or more — not a patch of fur.
    let c = Target::from_file(Path::new("fixtures/chelsea.png"), &SubjectChoice::Auto).unwrap();
    assert_eq!(c.method, SubjectMethod::Saliency);
    let src_area: f64 = {
        let f = c.frame;
        c.mask_area() as f64 * f.scale * f.scale / (f.width as f64 * f.height as f64)
    };
    assert!(
        src_area > 0.25,
        "chelsea subject covers {src_area} of the photo"
    );
    let inside = |x: f64, y: f64| {
        let at = (DVec2::new(x, y) - DVec2::from(c.frame.offset)) / c.frame.scale;
        let (px, py) = (at.x.round() as usize, at.y.round() as usize);
        px < 512 && py < 512 && c.mask[py * 512 + px]
    };
    for (feature, x, y) in [
        ("left eye", 170.0, 112.0),
        ("right eye", 318.0, 135.0),
        ("nose", 255.0, 185.0),
    ] {
        assert!(inside(x, y), "chelsea's {feature} is not in the subject");
    }
    // The eyes are outlined: many edge pixels lie within the eye's radius (about 35 px in
    // the photo) of each eye's centre.
    let edges_near = |x: f64, y: f64| {
        let at = (DVec2::new(x, y) - DVec2::from(c.frame.offset)) / c.frame.scale;
        let r = 40.0 / c.frame.scale;
        c.edge_pixels()
            .iter()
            .filter(|(p, _)| p.distance(at) < r)
            .count()
    };
    let (left_eye, right_eye) = (edges_near(170.0, 112.0), edges_near(318.0, 135.0));
    assert!(
        left_eye > 40 && right_eye > 40,
        "eye edges {left_eye} {right_eye}"
    );

    // A flat-colour scan: threshold against the border colour.
    let mut img = image::RgbaImage::from_pixel(200, 150, image::Rgba([250, 250, 245, 255]));
    for y in 40..110 {
        for x in 50..160 {
            img.put_pixel(x, y, image::Rgba([20, 30, 200, 255]));
        }
    }
    let t = Target::from_image(&img, Path::new("box.png"), &SubjectChoice::Auto).unwrap();
    assert_eq!(t.method, SubjectMethod::BorderThreshold);
}

#[test]
fn blank_and_corrupt_images_are_clear_errors() {
    let blank = image::RgbaImage::from_pixel(300, 200, image::Rgba([128, 128, 128, 255]));
    let e = Target::from_image(&blank, Path::new("blank.png"), &SubjectChoice::Auto).unwrap_err();
    assert!(matches!(e, TargetError::NoSubject { .. }));
    assert!(e.to_string().contains("blank.png") && e.to_string().contains("no subject"));

    // A smooth gradient has no subject either.
    let gradient = image::RgbaImage::from_fn(400, 300, |x, _| {
        let v = (x * 255 / 400) as u8;
        image::Rgba([v, v, v, 255])
    });
    let e =
        Target::from_image(&gradient, Path::new("gradient.png"), &SubjectChoice::Auto).unwrap_err();
    assert!(e.to_string().contains("smooth shading"), "{e}");

    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.png");
    let mut bytes = std::fs::read("fixtures/horse.png").unwrap();
    bytes.truncate(bytes.len() / 3);
    std::fs::write(&bad, &bytes).unwrap();
    let e = Target::from_file(&bad, &SubjectChoice::Auto).unwrap_err();
    assert!(matches!(e, TargetError::Decode { .. }), "{e}");
    assert!(e.to_string().contains("broken.png"));
    let text = dir.path().join("notes.png");
    std::fs::write(&text, "hello").unwrap();
    assert!(Target::from_file(&text, &SubjectChoice::Auto).is_err());
}

#[test]
fn stipple_points_cover_the_mask() {
    let t = horse();
    let mut rng = Rng::new(4);
    let pts = stipple::stipple(&t.stipple_density(), 512, 512, 200, 25, &mut rng);
    assert_eq!(pts.len(), 200);
    for p in &pts {
        assert!(
            t.mask[p.y as usize * 512 + p.x as usize],
            "point {p} outside the mask"
        );
    }
    // Lloyd relaxation spreads them: no two much closer than the mean spacing.
    let spacing = (t.mask_area() as f64 / 200.0).sqrt();
    let mut nearest = f64::INFINITY;
    for i in 0..pts.len() {
        for j in 0..i {
            nearest = nearest.min(pts[i].distance(pts[j]));
        }
    }
    assert!(
        nearest > 0.3 * spacing,
        "closest pair {nearest} vs spacing {spacing}"
    );
}

#[test]
fn tours_are_short_permutations_with_the_right_ends() {
    // Points on a circle, shuffled: the optimal tour is the circle.
    let n = 60;
    let mut rng = Rng::new(8);
    let mut pts: Vec<DVec2> = (0..n)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / n as f64;
            DVec2::new(100.0 * a.cos(), 100.0 * a.sin())
        })
        .collect();
    for i in (1..n).rev() {
        pts.swap(i, rng.below(i + 1));
    }
    let path = tour::open_path(&pts);
    let mut seen = path.clone();
    seen.sort();
    assert_eq!(seen, (0..n).collect::<Vec<_>>());
    let chord = 2.0 * 100.0 * (std::f64::consts::PI / n as f64).sin();
    let optimal_open = chord * (n - 1) as f64;
    assert!((tour::path_length(&pts, &path) - optimal_open).abs() < 1e-6);

    // Random points: fixed ends are the path's ends, and the path is far shorter than random.
    let pts: Vec<DVec2> = (0..300)
        .map(|_| DVec2::new(rng.uniform() * 500.0, rng.uniform() * 500.0))
        .collect();
    let path = tour::path_between(&pts, 17, 42);
    assert_eq!((path[0], *path.last().unwrap()), (17, 42));
    assert_eq!(path.len(), 300);
    // A good tour of n uniform points in area A is about 0.7124·√(nA).
    let bound = 0.7124 * (300.0f64 * 500.0 * 500.0).sqrt();
    let len = tour::path_length(&pts, &path);
    assert!(len < 1.1 * bound, "length {len} vs {bound}");
}

fn quick_params(steps: usize) -> GenerateParams {
    let mut p = GenerateParams {
        points: 120,
        ..GenerateParams::default()
    };
    p.optimize.steps = steps;
    p.optimize.samples = 800;
    p
}

#[test]
fn pruning_happens_under_the_sparsity_ramp() {
    let source = Source::Image("fixtures/horse.png".into());
    let mut p = quick_params(800);
    p.init = Init::Tour;
    p.optimize.sparsity = 6000.0;
    let mut counts = Vec::new();
    let g = generate::generate(&source, &p, |e| {
        if let generate::Event::Step(r, c) = e {
            assert!(c.weights().iter().all(|&w| (0.002..=1.0).contains(&w)));
            counts.push(r.points);
        }
        ControlFlow::Continue(())
    })
    .unwrap();
    assert_eq!(counts.len(), 800);
    assert!(
        counts.windows(2).all(|w| w[1] <= w[0]),
        "pruning is permanent"
    );
    assert!(counts[50] == 120, "little pruning early in the ramp");
    assert!(
        *counts.last().unwrap() < 100,
        "points left: {:?}",
        counts.last()
    );
    assert_eq!(g.drawing.curve.len(), *counts.last().unwrap());
}

#[test]
fn a_default_route_drawing_keeps_at_most_half_its_points_and_its_shape() {
    // The route places a point every 5 px; the curve does not need them on its straight runs.
    let source = Source::Image("fixtures/horse.png".into());
    let g = generate::generate(&source, &GenerateParams::default(), |_| {
        ControlFlow::Continue(())
    })
    .unwrap();
    let (kept, initial) = (g.drawing.curve.len(), g.initial.len());
    assert!(2 * kept <= initial, "{kept} of {initial} points kept");
    // The removal on the route itself: over half its points go, and the curve moves by at
    // most the tolerance a pass.
    let mut route = g.initial.clone();
    let removed = sld::curve::simplify::remove_redundant(&mut route, 0.5, 4);
    assert!(2 * removed >= initial, "{removed} of {initial} removed");
    let (before, after) = (g.initial.sample(6000), route.sample(6000));
    let farthest = |a: &[DVec2], b: &[DVec2]| {
        a.iter()
            .step_by(5)
            .map(|&p| {
                b.windows(2)
                    .map(|w| sld::geom::distance_to_segment(p, w[0], w[1]))
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max)
    };
    let moved = farthest(&before, &after).max(farthest(&after, &before));
    assert!(moved <= 4.0 * 0.5, "the route moved {moved} px");
}

#[test]
fn fixed_and_horizontal_ends_are_honoured_exactly() {
    let source = Source::Image("fixtures/horse.png".into());
    let mut p = quick_params(200);
    let (start, end) = (DVec2::new(20.0, 300.0), DVec2::new(380.0, 310.0));
    p.ends = Ends::Fixed { start, end };
    let g = generate::generate(&source, &p, |_| ControlFlow::Continue(())).unwrap();
    let d = &g.drawing;
    let s = d.source.to_source(d.curve.eval(0.0));
    let e = d.source.to_source(d.curve.eval(1.0));
    assert!(
        s.distance(start) < 1e-9 && e.distance(end) < 1e-9,
        "{s} {e}"
    );

    p.ends = Ends::Horizontal;
    let g = generate::generate(&source, &p, |_| ControlFlow::Continue(())).unwrap();
    let c = &g.drawing.curve;
    let (a, b) = (c.eval(0.0), c.eval(1.0));
    assert!((a.y - b.y).abs() < 1e-9, "start and end at one height");
    assert!(a.x < b.x);
    // Two spans of straight horizontal lead at each end.
    for i in 0..=10 {
        let t = i as f64 / 10.0 * 2.0 / c.spans() as f64;
        assert!((c.eval(t).y - a.y).abs() < 1e-9);
        assert!((c.eval(1.0 - t).y - b.y).abs() < 1e-9);
    }
    assert!(c.tangent(0.5 / c.spans() as f64).x > 0.99);
}

#[test]
fn same_seed_same_drawing() {
    let source = Source::Image("fixtures/dolphin.png".into());
    let p = quick_params(150);
    let a = generate::generate(&source, &p, |_| ControlFlow::Continue(())).unwrap();
    let b = generate::generate(&source, &p, |_| ControlFlow::Continue(())).unwrap();
    assert_eq!(a.drawing.to_json(), b.drawing.to_json());
    let mut q = p.clone();
    q.seed = 2;
    let c = generate::generate(&source, &q, |_| ControlFlow::Continue(())).unwrap();
    assert_ne!(a.drawing.curve, c.drawing.curve);
}

#[test]
fn optimized_curve_is_shorter_and_closer_to_the_edges_than_its_tour() {
    let source = Source::Image("fixtures/horse.png".into());
    let mut p = GenerateParams {
        init: Init::Tour,
        ..GenerateParams::default()
    };
    p.optimize.steps = 800;
    let g = generate::generate(&source, &p, |_| ControlFlow::Continue(())).unwrap();
    let before = quality::measure(&g.initial, &g.target);
    let after = quality::measure(&g.drawing.curve, &g.target);
    assert!(
        after.length_px < 0.75 * before.length_px,
        "{before:?}\n{after:?}"
    );
    assert!(after.curve_to_edges_px < 0.5 * before.curve_to_edges_px);
    assert!(after.control_points < before.control_points);
    assert!(after.overdraw < 0.1);
}

#[test]
fn letters_are_drawn_from_the_bundled_font() {
    let source = Source::Text {
        text: "A".into(),
        font: None,
    };
    let mut p = GenerateParams::calligraphy();
    p.optimize.steps = 200;
    let g = generate::generate(&source, &p, |_| ControlFlow::Continue(())).unwrap();
    assert_eq!(g.initial.len(), 97);
    assert_eq!(g.target.method, SubjectMethod::Alpha);
    let q = quality::measure(&g.drawing.curve, &g.target);
    assert!(q.curve_to_edges_px < 4.0, "{q:?}");
    let missing = Source::Text {
        text: "A".into(),
        font: Some("/no/such/font.ttf".into()),
    };
    assert!(matches!(
        generate::generate(&missing, &p, |_| ControlFlow::Continue(())),
        Err(GenerateError::Io { .. })
    ));
}

/// A shaded ball on a grainy backdrop, like a photo: the curve follows the rim. (A backdrop
/// lit unevenly enough to shift its tones across the frame still defeats the colour model;
/// see the README's known weaknesses.)
#[test]
fn a_photo_like_ball_is_drawn_as_its_outline() {
    let mut rng = Rng::new(12);
    let img = image::RgbaImage::from_fn(400, 300, |x, y| {
        let back = 80.0 + 60.0 * (rng.uniform() - 0.5);
        let (dx, dy) = (x as f64 - 210.0, y as f64 - 150.0);
        let d = (dx * dx + dy * dy).sqrt();
        let v = if d < 80.0 {
            245.0 - 0.5 * d - 0.2 * dx
        } else {
            back
        };
        let v = v.clamp(0.0, 255.0);
        image::Rgba([v as u8, (v * 0.8) as u8, (v * 0.6) as u8, 255])
    });
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ball.jpg");
    image::DynamicImage::ImageRgba8(img)
        .to_rgb8()
        .save(&path)
        .unwrap();
    let mut p = GenerateParams::default();
    p.optimize.steps = 600;
    let g = generate::generate(&Source::Image(path), &p, |_| ControlFlow::Continue(())).unwrap();
    assert_eq!(g.target.method, SubjectMethod::Saliency);
    // Every point of the curve lies near the ball's rim (radius 80 image px).
    let d = &g.drawing;
    let worst = d
        .curve
        .sample(400)
        .iter()
        .map(|&p| (d.source.to_source(p).distance(DVec2::new(210.0, 150.0)) - 80.0).abs())
        .fold(0.0, f64::max);
    assert!(worst < 12.0, "curve strays {worst} px from the rim");
}

/// Eye centres in chelsea.png's pixels, and a radius that holds each eye's rim.
const CHELSEA_EYES: [(f64, f64); 2] = [(170.0, 112.0), (318.0, 135.0)];
const EYE_RADIUS: f64 = 40.0;

/// A photo is drawn along its features: chelsea's eyes have edges, the tour's initial points
/// gather on the edges, and the default drawing goes round both eyes.
#[test]
fn a_photo_is_drawn_along_its_features() {
    let path = Path::new("fixtures/chelsea.png");
    let t = Target::from_file(path, &SubjectChoice::Auto).unwrap();
    assert!(t.is_photo());
    let near_eye = |q: DVec2| {
        CHELSEA_EYES
            .iter()
            .position(|&(x, y)| q.distance(DVec2::new(x, y)) < EYE_RADIUS)
    };
    // Both eyes have edges to draw.
    let edges = t.edge_pixels();
    for eye in 0..2 {
        let rim = edges
            .iter()
            .filter(|(p, _)| near_eye(t.frame.to_source(*p)) == Some(eye))
            .count();
        assert!(rim > 100, "eye {eye}: {rim} edge pixels");
    }
    // Weighted stippling (for --init tour): the initial points lie on the edges, uniform ones
    // would not.
    let density = t.stipple_density();
    let mut rng = Rng::new(5);
    let on_edges = stipple::stipple(&density, 512, 512, 385, 25, &mut rng);
    let flat: Vec<f64> = t.mask.iter().map(|&m| f64::from(u8::from(m))).collect();
    let uniform = stipple::stipple(&flat, 512, 512, 385, 25, &mut rng);
    let share_on_lines = |pts: &[DVec2]| {
        let on = pts
            .iter()
            .filter(|&&p| t.edge_distance.sample(p) < 3.0)
            .count();
        on as f64 / pts.len() as f64
    };
    let (weighted, plain) = (share_on_lines(&on_edges), share_on_lines(&uniform));
    assert!(
        weighted > 1.5 * plain,
        "points within 3 px of an edge: weighted {weighted:.2}, uniform {plain:.2}"
    );
    // The default drawing goes round each eye: a good length of line inside each eye's
    // circle (source px), not a stroke across it.
    let g = generate::generate(
        &Source::Image(path.into()),
        &GenerateParams::default(),
        |_| ControlFlow::Continue(()),
    )
    .unwrap();
    let d = &g.drawing;
    let line = d.source_samples(20 * d.curve.spans() + 1);
    for eye in 0..2 {
        let inside: f64 = line
            .windows(2)
            .filter(|w| near_eye(w[0]) == Some(eye))
            .map(|w| w[0].distance(w[1]))
            .sum();
        eprintln!("eye {eye}: {inside:.0} px of line");
        assert!(
            inside > 150.0,
            "eye {eye}: {inside:.0} px of line inside it"
        );
    }
}

/// A soft photo (chelsea blurred by σ = 6 px) still has edges to draw (an empty edge map once
/// gave a NaN curve).
#[test]
fn a_blurred_photo_is_still_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("soft.png");
    image::open("fixtures/chelsea.png")
        .unwrap()
        .blur(6.0)
        .save(&path)
        .unwrap();
    let t = Target::from_file(&path, &SubjectChoice::Auto).unwrap();
    assert!(t.is_photo());
    let g = generate::generate(&Source::Image(path), &quick_params(200), |_| {
        ControlFlow::Continue(())
    })
    .unwrap();
    let length = g.drawing.curve.length();
    assert!(length.is_finite() && length > 100.0, "length {length}");
}

#[test]
fn overdraw_and_smoothness_are_measured() {
    let target = horse();
    // Out along y = 100 and back 1 px below it: almost all of it is overdrawn.
    let mut pts: Vec<DVec2> = (0..=20)
        .map(|i| DVec2::new(100.0 + 10.0 * i as f64, 100.0))
        .collect();
    pts.extend(
        (0..=20)
            .rev()
            .map(|i| DVec2::new(100.0 + 10.0 * i as f64, 101.0)),
    );
    let hairpin = Urbs::new(pts).unwrap();
    let q = quality::measure(&hairpin, &target);
    assert!(q.overdraw > 0.8, "hairpin overdraw {}", q.overdraw);
    // A circle: no overdraw, turning 2π over its length, no inflections.
    let ring: Vec<DVec2> = (0..43)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 40.0;
            DVec2::new(256.0 + 100.0 * a.cos(), 256.0 + 100.0 * a.sin())
        })
        .collect();
    let ring = Urbs::new(ring).unwrap();
    let q = quality::measure(&ring, &target);
    assert!(q.overdraw < 0.05, "ring overdraw {}", q.overdraw);
    assert!(q.inflections_per_100px == 0.0);
    let expected = 100.0 / 100.0; // 1 rad per 100 px on a radius-100 circle
    assert!(
        (q.turning_per_100px - expected).abs() < 0.05,
        "{}",
        q.turning_per_100px
    );
}

#[test]
fn varying_width_follows_the_tone_and_exports_an_outline() {
    let mut p = quick_params(300);
    p.varying_width = true;
    let g = generate::generate(&Source::Image("fixtures/cat.png".into()), &p, |_| {
        ControlFlow::Continue(())
    })
    .unwrap();
    let widths = g.drawing.curve.widths().expect("widths").to_vec();
    assert!(widths.iter().all(|&w| (0.1..=3.0).contains(&w)));
    let (lo, hi) = widths
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &w| (a.min(w), b.max(w)));
    assert!(hi - lo > 0.5, "widths vary with the tone: {lo}..{hi}");
    let svg = sld::drawing::svg::to_svg(&g.drawing, &Default::default());
    assert_eq!(svg.matches("<path").count(), 1);
    assert!(svg.contains("fill=\"#000000\""));
}

/// What `sld generate --for BENDER --width-mm W` records.
fn made_for_bender(profile: &str, width_mm: f64) -> sld::drawing::made_for::MadeFor {
    use sld::machine::radius::{RUNNING_STITCH_MM, Stitch};
    sld::drawing::made_for::MadeFor::new(
        &sld::machine::Profile::load(profile).unwrap(),
        width_mm,
        Stitch::Running {
            stitch_mm: RUNNING_STITCH_MM,
        },
        None,
    )
}

/// Made for a bender, a curve comes out longer than its route (each turn-back a loop of the
/// machine's radius); the generator draws it again to a shorter goal, so it ends near the
/// length the route aims at, where a single pass ends well over it.
#[test]
fn a_drawing_made_for_a_bender_ends_near_its_length_goal() {
    let path = Path::new("fixtures/cake.png");
    let target = Target::from_file(path, &SubjectChoice::Auto).unwrap();
    let goal = generate::route::route_goal(
        generate::route::tsp_art_estimate(&target),
        generate::route::boundary_length(&target),
        generate::DEFAULT_DETAIL,
    );
    let mut params = GenerateParams {
        made_for: Some(made_for_bender("diwire", 150.0)),
        ..GenerateParams::default()
    };
    params.optimize.steps = 100;
    let g = generate::generate(&Source::Image(path.into()), &params, |_| {
        ControlFlow::Continue(())
    })
    .unwrap();
    let length = g.drawing.curve.length();
    assert!(
        (length - goal).abs() < 0.06 * goal,
        "{length:.0} px made for the bender against a goal of {goal:.0}"
    );
}

/// The last pass to a machine's limit holds the curve near its old path as a shape, not each
/// sample to where it started: held sample by sample, the zebra made for the DIY bender at
/// 100 mm ran beside itself over 4.6 % of its length (the bar is 3 %), held as a shape 0.3 %
/// (BENCHMARKS.md, twelfth run).
#[test]
fn a_drawing_made_for_a_bender_does_not_run_beside_itself() {
    let path = Path::new("fixtures/zebra.png");
    let params = GenerateParams {
        made_for: Some(made_for_bender("diy-grbl-bender", 100.0)),
        ..GenerateParams::default()
    };
    let g = generate::generate(&Source::Image(path.into()), &params, |_| {
        ControlFlow::Continue(())
    })
    .unwrap();
    let grader = sld::grade::Grader::open(path).unwrap();
    let overdraw = grader.grade(&grader.frame_line(&g.drawing)).overdraw;
    assert!(overdraw < 0.015, "overdraw {overdraw:.3}");
}

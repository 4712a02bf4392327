//! The URBS: basis, derivatives, Jacobian, pruning, clamped ends, and the Bézier fit.

use glam::DVec2;
use kurbo::{ParamCurve, ParamCurveNearest, PathEl, PathSeg};
use proptest::prelude::*;
use sld::curve::{CurveGradient, Fitter, SampleBasis, Urbs, basis};

/// A wiggly test curve: a spiral of `n` points with some noise-free variety in the weights.
fn spiral(n: usize) -> Urbs {
    let points = (0..n)
        .map(|i| {
            let a = i as f64 * 0.7;
            DVec2::new(
                256.0 + (40.0 + 9.0 * a) * a.cos(),
                256.0 + (40.0 + 9.0 * a) * a.sin(),
            )
        })
        .collect();
    let mut c = Urbs::new(points).unwrap();
    for (i, w) in c.weights_mut().iter_mut().enumerate() {
        *w = 0.3 + 0.7 * ((i * 37 % 11) as f64 / 10.0);
    }
    c
}

#[test]
fn basis_is_a_partition_of_unity_and_c2_across_spans() {
    for i in 0..=100 {
        let u = i as f64 / 100.0;
        let sum: f64 = basis::values(u).iter().sum();
        assert!((sum - 1.0).abs() < 1e-14, "sum at {u} = {sum}");
        assert!(basis::values(u).iter().all(|&b| b >= 0.0));
        assert!(basis::first_derivatives(u).iter().sum::<f64>().abs() < 1e-14);
        assert!(basis::second_derivatives(u).iter().sum::<f64>().abs() < 1e-14);
    }
    // Across a knot the basis function of a point continues from slot k+1 (u = 1) to slot k
    // (u = 0) of the next span, with equal value, slope and curvature.
    let (v1, d1, s1) = (
        basis::values(1.0),
        basis::first_derivatives(1.0),
        basis::second_derivatives(1.0),
    );
    let (v0, d0, s0) = (
        basis::values(0.0),
        basis::first_derivatives(0.0),
        basis::second_derivatives(0.0),
    );
    for k in 0..3 {
        assert!((v1[k + 1] - v0[k]).abs() < 1e-14);
        assert!((d1[k + 1] - d0[k]).abs() < 1e-14);
        assert!((s1[k + 1] - s0[k]).abs() < 1e-14);
    }
    assert!(v1[0].abs() < 1e-14 && d1[0].abs() < 1e-14 && s1[0].abs() < 1e-14);
}

#[test]
fn curve_is_c2_at_every_knot() {
    let c = spiral(12);
    let spans = c.spans() as f64;
    for j in 1..c.spans() {
        let t = j as f64 / spans;
        let (a, b) = (c.eval_full(t - 1e-9), c.eval_full(t + 1e-9));
        assert!(a.position.distance(b.position) < 1e-5);
        assert!(a.d1.distance(b.d1) < 1e-3 * a.d1.length().max(1.0));
        assert!(
            a.d2.distance(b.d2) < 1e-2 * a.d2.length().max(1.0),
            "knot {j}"
        );
    }
}

#[test]
fn derivatives_match_finite_differences() {
    let c = spiral(9);
    for i in 1..40 {
        let t = i as f64 / 40.0;
        let h = 1e-6;
        let p = c.eval_full(t);
        let fd1 = (c.eval(t + h) - c.eval(t - h)) / (2.0 * h);
        let fd2 = (c.eval_full(t + h).d1 - c.eval_full(t - h).d1) / (2.0 * h);
        assert!(
            p.d1.distance(fd1) < 1e-4 * fd1.length().max(1.0),
            "d1 at {t}"
        );
        assert!(
            p.d2.distance(fd2) < 1e-3 * fd2.length().max(1.0),
            "d2 at {t}"
        );
    }
    // A circle-like curve has curvature of one sign and about 1/radius.
    let ring: Vec<DVec2> = (0..40)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 36.0;
            DVec2::new(100.0 * a.cos(), 100.0 * a.sin())
        })
        .collect();
    let ring = Urbs::new(ring).unwrap();
    let k = ring.curvature(0.5);
    assert!(k > 0.0 && (k * 100.0 - 1.0).abs() < 0.05, "curvature {k}");
    assert!(
        ring.normal(0.5).dot(ring.eval(0.5)) < 0.0,
        "normal points inwards"
    );
}

fn random_curve() -> impl Strategy<Value = Urbs> {
    (4usize..14).prop_flat_map(|n| {
        (
            prop::collection::vec((0.0..512.0f64, 0.0..512.0f64), n),
            prop::collection::vec(0.01..1.0f64, n),
            prop::collection::vec(0.1..3.0f64, n),
        )
            .prop_map(|(pts, ws, rs)| {
                let pts = pts.into_iter().map(|(x, y)| DVec2::new(x, y)).collect();
                Urbs::from_parts(pts, ws, Some(rs), 0, 0).unwrap()
            })
    })
}

proptest! {
    /// The closed-form Jacobian (through `backprop_samples`) against central differences of a
    /// random linear functional of the samples and widths.
    #[test]
    fn jacobian_matches_finite_differences(curve in random_curve(), seed in 0u64..1000) {
        let m = 37;
        let basis = SampleBasis::new(curve.len(), m);
        let gx: Vec<DVec2> = (0..m)
            .map(|i| {
                let a = (i as f64 + seed as f64) * 1.37;
                DVec2::new(a.sin(), (a * 0.61).cos())
            })
            .collect();
        let gw: Vec<f64> = (0..m).map(|i| ((i as f64 + seed as f64) * 0.77).sin()).collect();
        let loss = |c: &Urbs| {
            let s = c.eval_samples(&basis);
            let a: f64 = s.positions.iter().zip(&gx).map(|(p, g)| p.dot(*g)).sum();
            let b: f64 = s.widths.unwrap().iter().zip(&gw).map(|(w, g)| w * g).sum();
            a + b
        };
        let samples = curve.eval_samples(&basis);
        let mut grad = CurveGradient::zeros(&curve);
        curve.backprop_samples(&basis, &samples, &gx, Some(&gw), &mut grad);
        let h = 1e-6;
        for k in 0..curve.len() {
            for axis in 0..2 {
                let mut plus = curve.clone();
                let mut minus = curve.clone();
                plus.points_mut()[k][axis] += h;
                minus.points_mut()[k][axis] -= h;
                let fd = (loss(&plus) - loss(&minus)) / (2.0 * h);
                prop_assert!((fd - grad.points[k][axis]).abs() < 1e-5 * (1.0 + fd.abs()));
            }
            let mut plus = curve.clone();
            let mut minus = curve.clone();
            let hw = 1e-7;
            plus.weights_mut()[k] += hw;
            minus.weights_mut()[k] -= hw;
            let fd = (loss(&plus) - loss(&minus)) / (2.0 * hw);
            prop_assert!((fd - grad.weights[k]).abs() < 1e-4 * (1.0 + fd.abs()),
                "weight {} fd {} analytic {}", k, fd, grad.weights[k]);
            let mut plus = curve.clone();
            let mut minus = curve.clone();
            plus.widths_mut().unwrap()[k] += h;
            minus.widths_mut().unwrap()[k] -= h;
            let fd = (loss(&plus) - loss(&minus)) / (2.0 * h);
            prop_assert!((fd - grad.widths.as_ref().unwrap()[k]).abs() < 1e-5 * (1.0 + fd.abs()));
        }
    }

    /// Each Jacobian entry equals the paper's formulas and vanishes outside the four active
    /// points; rows of ∂c/∂P sum to one.
    #[test]
    fn jacobian_entries_are_local(curve in random_curve()) {
        let basis = SampleBasis::new(curve.len(), 23);
        for i in 0..basis.len() {
            let span = basis.span(i);
            let mut row = 0.0;
            for k in 0..curve.len() {
                let (dp, dw) = curve.jacobian_entry(&basis, i, k);
                if k < span || k >= span + 4 {
                    prop_assert_eq!(dp, 0.0);
                    prop_assert_eq!(dw, DVec2::ZERO);
                }
                row += dp;
            }
            prop_assert!((row - 1.0).abs() < 1e-12);
        }
    }
}

#[test]
fn sample_endpoints_and_length() {
    let c = spiral(10);
    let s = c.sample(5000);
    assert_eq!(s.len(), 5000);
    assert!(s[0].distance(c.eval(0.0)) < 1e-12);
    assert!(s[4999].distance(c.eval(1.0)) < 1e-12);
    let fine: f64 = c
        .sample(200_000)
        .windows(2)
        .map(|w| w[0].distance(w[1]))
        .sum();
    assert!((c.length() - fine).abs() < 1e-4 * fine);
    let (lo, hi) = c.bounds();
    assert!(s.iter().all(|p| p.x >= lo.x - 1e-9 && p.y >= lo.y - 1e-9));
    assert!(s.iter().all(|p| p.x <= hi.x + 1e-9 && p.y <= hi.y + 1e-9));
}

#[test]
fn clamped_ends_hit_their_points() {
    let pts = vec![
        DVec2::new(10.0, 20.0),
        DVec2::new(50.0, 80.0),
        DVec2::new(90.0, 10.0),
        DVec2::new(130.0, 70.0),
    ];
    let c = Urbs::clamped(pts.clone()).unwrap();
    assert!(c.eval(0.0).distance(pts[0]) < 1e-12);
    assert!(c.eval(1.0).distance(pts[3]) < 1e-12);
    assert!(c.is_fixed(0) && c.is_fixed(2) && !c.is_fixed(3));

    let (s, e) = (DVec2::new(0.0, 100.0), DVec2::new(300.0, 100.0));
    let h = Urbs::horizontal_ends(s, pts, e, 20.0).unwrap();
    assert!(h.eval(0.0).distance(s) < 1e-12);
    assert!(h.eval(1.0).distance(e) < 1e-12);
    // The first two spans lie on the horizontal line through the start.
    for i in 0..=20 {
        let t = i as f64 / 20.0 * 2.0 / h.spans() as f64;
        assert!((h.eval(t).y - 100.0).abs() < 1e-9);
    }
}

#[test]
fn pruning_keeps_one_continuous_curve() {
    let mut c = spiral(30);
    for (i, w) in c.weights_mut().iter_mut().enumerate() {
        if i % 3 == 1 {
            *w = 0.001;
        }
    }
    let before = c.len();
    let removed = c.prune(0.002);
    assert_eq!(removed.len(), 10);
    assert_eq!(c.len(), before - 10);
    assert!(c.weights().iter().all(|&w| w >= 0.002));
    // Still a single continuous curve: dense samples have no gaps.
    let s = c.sample(20_000);
    let max_step = s
        .windows(2)
        .map(|w| w[0].distance(w[1]))
        .fold(0.0, f64::max);
    assert!(max_step < 1.0, "gap of {max_step}");
    // Pruning never removes fixed points or goes below four points.
    let mut tiny = Urbs::clamped(vec![DVec2::ZERO, DVec2::ONE]).unwrap();
    assert!(tiny.remove_point(0).is_err());
    assert!(tiny.prune(2.0).is_empty());
    let mut four = Urbs::new(vec![DVec2::ZERO, DVec2::X, DVec2::Y, DVec2::ONE]).unwrap();
    four.weights_mut()[1] = 0.0001;
    assert!(four.prune(0.002).is_empty());
}

#[test]
fn weights_clamp_to_range_except_fixed() {
    let mut c = Urbs::clamped((0..6).map(|i| DVec2::new(i as f64, 0.0)).collect()).unwrap();
    for w in c.weights_mut() {
        *w = 5.0;
    }
    c.clamp_weights(0.001, 1.0);
    assert_eq!(c.weights()[0], 5.0);
    assert_eq!(c.weights()[4], 1.0);
}

#[test]
fn invalid_curves_are_rejected() {
    assert!(Urbs::new(vec![DVec2::ZERO; 3]).is_err());
    assert!(Urbs::from_parts(vec![DVec2::ZERO; 4], vec![1.0; 3], None, 0, 0).is_err());
    assert!(Urbs::from_parts(vec![DVec2::ZERO; 4], vec![1.0, -1.0, 1.0, 1.0], None, 0, 0).is_err());
    assert!(Urbs::new(vec![DVec2::ZERO, DVec2::NAN, DVec2::ONE, DVec2::X]).is_err());
}

fn point_segment_distance(q: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let t = ((q - a).dot(ab) / ab.length_squared().max(1e-300)).clamp(0.0, 1.0);
    q.distance(a + t * ab)
}

/// Largest distance from `queries`, taken in order along a curve, to `items` (pieces of the
/// same curve in the same order), with `dist(query, item)`. A cursor follows the queries so each
/// search is local, and it moves to the first item within `tolerance` (so a self-crossing never
/// throws it onto another pass of the curve).
fn max_ordered_distance<Q: Copy, I>(
    queries: &[Q],
    items: &[I],
    tolerance: f64,
    dist: impl Fn(Q, &I) -> f64,
) -> f64 {
    let mut cursor = 0usize;
    let mut worst: f64 = 0.0;
    for &q in queries {
        let window = cursor.saturating_sub(2)..(cursor + 64).min(items.len());
        let found = window.clone().find(|&i| dist(q, &items[i]) <= tolerance);
        let (d, at) = match found {
            Some(i) => (dist(q, &items[i]), i),
            None => {
                window
                    .map(|i| (dist(q, &items[i]), i))
                    .fold(
                        (f64::INFINITY, cursor),
                        |a, b| if b.0 < a.0 { b } else { a },
                    )
            }
        };
        cursor = at;
        worst = worst.max(d);
    }
    worst
}

#[test]
fn fitted_bezpath_stays_within_accuracy_and_has_one_subpath() {
    let cases = [
        (spiral(40), 0.05, Fitter::Fewest),
        (spiral(12), 0.01, Fitter::Fewest),
        (spiral(200), 0.1, Fitter::Fast),
        (spiral(385), 0.02, Fitter::Fast),
    ];
    for (curve, accuracy, fitter) in cases {
        let path = curve.to_bezpath_with(accuracy, fitter);
        let moves = path
            .elements()
            .iter()
            .filter(|e| matches!(e, PathEl::MoveTo(_)))
            .count();
        assert_eq!(moves, 1);
        assert!(matches!(path.elements()[0], PathEl::MoveTo(_)));
        assert!(
            path.elements()[1..]
                .iter()
                .all(|e| matches!(e, PathEl::CurveTo(..)))
        );
        let segs: Vec<PathSeg> = path.segments().collect();
        let along_path: Vec<DVec2> = segs
            .iter()
            .flat_map(|seg| (0..16).map(move |j| seg.eval(j as f64 / 16.0)))
            .map(|p| DVec2::new(p.x, p.y))
            .collect();
        let curve_poly = curve.sample(128 * curve.spans() + 1);
        let curve_chords: Vec<(DVec2, DVec2)> =
            curve_poly.windows(2).map(|w| (w[0], w[1])).collect();
        let tolerance = accuracy * 1.02;
        // Path points lie within the accuracy of the curve, and curve points of the path.
        let away = max_ordered_distance(&along_path, &curve_chords, tolerance, |q, &(a, b)| {
            point_segment_distance(q, a, b)
        });
        assert!(away <= tolerance, "path→curve {away} > {accuracy}");
        let back = max_ordered_distance(
            &curve.sample(16 * curve.spans() + 1),
            &segs,
            tolerance,
            |p, seg| {
                seg.nearest(kurbo::Point::new(p.x, p.y), 1e-9)
                    .distance_sq
                    .sqrt()
            },
        );
        assert!(back <= accuracy * 1.02, "curve→path {back} > {accuracy}");
        let start = path.elements()[0].end_point().unwrap();
        assert!((start.x - curve.eval(0.0).x).abs() < 1e-9);
        let end = segs.last().unwrap().end();
        assert!(DVec2::new(end.x, end.y).distance(curve.eval(1.0)) < 1e-9);
    }
}

#[test]
fn clamped_curve_fits_despite_zero_end_speed() {
    let c = Urbs::clamped(vec![
        DVec2::new(0.0, 0.0),
        DVec2::new(100.0, 50.0),
        DVec2::new(200.0, -30.0),
        DVec2::new(300.0, 0.0),
    ])
    .unwrap();
    let path = c.to_bezpath(0.05);
    let end = path.elements().last().unwrap().end_point().unwrap();
    assert!((end.x - 300.0).abs() < 1e-6 && end.y.abs() < 1e-6);
}

//! The filled outline of a varying-width curve: one closed subpath made of the two offset rails
//! (`c ± r(t)·n(t)`) and round caps, so a plotter, a browser or an embroidery digitizer sees the
//! width the optimizer chose.

use std::ops::Range;

use glam::DVec2;
use kurbo::{Arc, BezPath, CurveFitSample, ParamCurveFit, PathEl, Point, Vec2};

use super::fit::{Fitter, chord_tangent, find_cusp, fit_in_pieces, span_moments, to_point};
use super::urbs::Urbs;

/// One side of the outline, optionally traversed backwards (the right rail runs end → start).
struct Rail<'a> {
    curve: &'a Urbs,
    /// +1 for the left side (along the normal), −1 for the right side.
    side: f64,
    reversed: bool,
}

impl Rail<'_> {
    fn param(&self, t: f64) -> f64 {
        if self.reversed { 1.0 - t } else { t }
    }

    /// Offset point and its derivative with respect to the rail's own parameter.
    fn eval(&self, t: f64) -> (DVec2, DVec2) {
        let s = self.param(t);
        let p = self.curve.eval_full(s);
        let r = p.width.unwrap_or(0.0);
        let dr = p.width_d1.unwrap_or(0.0);
        let speed = p.d1.length();
        let (tangent, tangent_d) = if speed > 1e-9 * self.curve.scale() {
            let tan = p.d1 / speed;
            (tan, (p.d2 - p.d2.dot(tan) * tan) / speed)
        } else {
            // The chord lies inside [0, 1] and points along the curve either way.
            let sign = if s >= 1.0 { -1.0 } else { 1.0 };
            (
                chord_tangent(|x| self.curve.eval(x), s, sign).normalize_or_zero(),
                DVec2::ZERO,
            )
        };
        let normal = tangent.perp();
        let pos = p.position + self.side * r * normal;
        let d = p.d1 + self.side * (dr * normal + r * tangent_d.perp());
        (pos, if self.reversed { -d } else { d })
    }
}

impl ParamCurveFit for Rail<'_> {
    fn sample_pt_tangent(&self, t: f64, sign: f64) -> CurveFitSample {
        let (p, d) = self.eval(t);
        let tangent = if d.length() > 1e-9 * self.curve.scale() {
            d
        } else {
            chord_tangent(|x| self.eval(x).0, t, sign)
        };
        CurveFitSample {
            p: to_point(p),
            tangent: Vec2::new(tangent.x, tangent.y),
        }
    }

    fn sample_pt_deriv(&self, t: f64) -> (Point, Vec2) {
        let (p, d) = self.eval(t);
        (to_point(p), Vec2::new(d.x, d.y))
    }

    fn moment_integrals(&self, range: Range<f64>) -> (f64, f64, f64) {
        span_moments(|t| self.sample_pt_deriv(t), range, self.curve.spans())
    }

    fn break_cusp(&self, range: Range<f64>) -> Option<f64> {
        find_cusp(|t| self.eval(t).1.length(), range, self.curve.spans())
    }
}

impl Urbs {
    /// The stroke of a curve with widths as one closed filled outline within `accuracy`.
    /// A curve without widths uses `default_radius` everywhere.
    pub fn outline_path(&self, accuracy: f64, default_radius: f64, fitter: Fitter) -> BezPath {
        let curve = if self.widths().is_some() {
            self.clone()
        } else {
            self.clone()
                .with_uniform_widths(default_radius)
                .expect("default radius is positive")
        };
        let left = Rail {
            curve: &curve,
            side: 1.0,
            reversed: false,
        };
        let right = Rail {
            curve: &curve,
            side: -1.0,
            reversed: true,
        };
        let spans = curve.spans();
        let mut path = fit_in_pieces(&left, |t| left.eval(t).1.length(), spans, accuracy, fitter);
        append_cap(&mut path, &curve, 1.0, accuracy);
        let right_path = fit_in_pieces(
            &right,
            |t| right.eval(t).1.length(),
            spans,
            accuracy,
            fitter,
        );
        append_continuing(&mut path, right_path);
        append_cap(&mut path, &curve, 0.0, accuracy);
        path.close_path();
        path
    }
}

/// A half circle around the curve's end at `t` (0 or 1), from the left rail to the right rail
/// at the end, or from the right to the left at the start.
fn append_cap(path: &mut BezPath, curve: &Urbs, t: f64, accuracy: f64) {
    let p = curve.eval_full(t);
    let r = p.width.unwrap_or(0.0);
    let sign = if t >= 1.0 { -1.0 } else { 1.0 };
    let dir = if p.d1.length() > 1e-9 * curve.scale() {
        p.d1.normalize()
    } else {
        chord_tangent(|x| curve.eval(x), t, sign).normalize_or_zero()
    };
    // The cap starts on the side we arrive from: left (+normal) at the end, right at the start.
    let from = if t >= 1.0 { dir.perp() } else { -dir.perp() };
    let arc = Arc {
        center: to_point(p.position),
        radii: Vec2::new(r, r),
        start_angle: from.y.atan2(from.x),
        // Clockwise in a y-up frame from +normal through +tangent to −normal.
        sweep_angle: -std::f64::consts::PI,
        x_rotation: 0.0,
    };
    for el in arc.append_iter(accuracy) {
        path.push(el);
    }
}

/// Appends a fitted path that starts where `path` ends, dropping its moveto.
fn append_continuing(path: &mut BezPath, next: BezPath) {
    for el in next.elements() {
        if !matches!(el, PathEl::MoveTo(_)) {
            path.push(*el);
        }
    }
}

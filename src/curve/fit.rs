//! Turning the URBS into cubic Béziers with kurbo's curve fitter, which every exporter consumes.
//!
//! kurbo fits any [`ParamCurveFit`] source to a `BezPath` within an accuracy; the URBS gives it
//! exact points and derivatives. The fitted path has exactly one subpath (one moveto).

use std::ops::Range;

use kurbo::{
    BezPath, CurveFitSample, ParamCurveFit, ParamCurveNearest, Point, Vec2, fit_to_bezpath_opt,
};

use super::urbs::Urbs;

/// A derivative shorter than this (relative to the control polygon's size) is treated as a
/// stop of the curve, where the tangent is taken from a short chord instead.
const STOP_SPEED: f64 = 1e-9;
/// Relative speed under which an interior local minimum of `|c'|` is reported as a cusp.
const CUSP_SPEED: f64 = 1e-3;

impl ParamCurveFit for Urbs {
    fn sample_pt_tangent(&self, t: f64, sign: f64) -> CurveFitSample {
        let p = self.eval_full(t);
        let tangent = if p.d1.length() > STOP_SPEED * self.scale() {
            p.d1
        } else {
            chord_tangent(|t| self.eval(t), t, sign)
        };
        CurveFitSample {
            p: to_point(p.position),
            tangent: Vec2::new(tangent.x, tangent.y),
        }
    }

    fn sample_pt_deriv(&self, t: f64) -> (Point, Vec2) {
        let p = self.eval_full(t);
        (to_point(p.position), Vec2::new(p.d1.x, p.d1.y))
    }

    fn moment_integrals(&self, range: Range<f64>) -> (f64, f64, f64) {
        span_moments(|t| self.sample_pt_deriv(t), range, self.spans())
    }

    fn break_cusp(&self, range: Range<f64>) -> Option<f64> {
        find_cusp(|t| self.eval_full(t).d1.length(), range, self.spans())
    }
}

/// The moment integrals kurbo's fitter needs (∫y dx, ∫xy dx, ∫y² dx), by 16-point
/// Gauss–Legendre quadrature on each span piece inside `range`. kurbo's default uses one
/// 16-point rule over the whole range, which is wrong for ranges covering many spans and made
/// fits both inaccurate and slow.
pub(crate) fn span_moments(
    sample: impl Fn(f64) -> (Point, Vec2),
    range: Range<f64>,
    spans: usize,
) -> (f64, f64, f64) {
    let s = spans as f64;
    let first = (range.start * s).floor() as usize;
    let mut total = (0.0, 0.0, 0.0);
    let mut k = first;
    loop {
        let a = range.start.max(k as f64 / s);
        let b = range.end.min((k + 1) as f64 / s);
        if b > a {
            let (t0, dt) = (0.5 * (a + b), 0.5 * (b - a));
            for &(wi, xi) in kurbo::common::GAUSS_LEGENDRE_COEFFS_16 {
                let (p, d) = sample(t0 + xi * dt);
                let area = wi * d.x * p.y * dt;
                total.0 += area;
                total.1 += p.x * area;
                total.2 += p.y * area;
            }
        }
        if (k + 1) as f64 / s >= range.end {
            break;
        }
        k += 1;
    }
    total
}

/// Spans per independently fitted piece. kurbo's optimizing fitter searches over the whole
/// remaining range for each segment, so its cost grows with the square of the curve's length;
/// pieces of a few spans keep it linear, and since the curve is C2 at the piece boundaries the
/// path stays smooth there.
const SPANS_PER_PIECE: usize = 8;
/// How many times a piece whose fit misses the accuracy is halved before it is accepted.
const MAX_SPLITS: usize = 8;

/// The part `range` of a fitting source, reparameterized to `[0, 1]`, known to hold no cusp
/// (cusps are found once, up front, and become piece boundaries).
struct Piece<'a, S: ParamCurveFit> {
    source: &'a S,
    range: Range<f64>,
}

impl<S: ParamCurveFit> Piece<'_, S> {
    fn map(&self, t: f64) -> f64 {
        self.range.start + t * (self.range.end - self.range.start)
    }
}

impl<S: ParamCurveFit> ParamCurveFit for Piece<'_, S> {
    fn sample_pt_tangent(&self, t: f64, sign: f64) -> CurveFitSample {
        self.source.sample_pt_tangent(self.map(t), sign)
    }

    fn sample_pt_deriv(&self, t: f64) -> (Point, Vec2) {
        let (p, d) = self.source.sample_pt_deriv(self.map(t));
        (p, d * (self.range.end - self.range.start))
    }

    /// The moments are integrals over the traced curve, independent of its parameterization.
    fn moment_integrals(&self, range: Range<f64>) -> (f64, f64, f64) {
        self.source
            .moment_integrals(self.map(range.start)..self.map(range.end))
    }

    fn break_cusp(&self, _: Range<f64>) -> Option<f64> {
        None
    }
}

/// Which of kurbo's fitters turns each piece into Béziers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fitter {
    /// `fit_to_bezpath_opt`: the fewest segments (about 20 % fewer), about 100× slower
    /// (≈ 6 ms per span). For files people keep: SVG.
    Fewest,
    /// `fit_to_bezpath`: recursive subdivision, ≈ 0.07 ms per span. For previews and for
    /// flattening into machine moves, where the segment count does not show.
    Fast,
}

/// Fits `source`, a curve of `spans` spans on `[0, 1]` with speed `|c'(t)|` given by `speed`,
/// into one subpath: cusps are found once, the curve is cut at them and every few spans, each
/// piece goes through kurbo's `fit_to_bezpath_opt`, and a piece whose result strays beyond
/// `accuracy` from the curve (checked on samples) is halved and fitted again.
pub(crate) fn fit_in_pieces(
    source: &impl ParamCurveFit,
    speed: impl Fn(f64) -> f64,
    spans: usize,
    accuracy: f64,
    fitter: Fitter,
) -> BezPath {
    let mut cuts: Vec<f64> = (0..=spans)
        .step_by(SPANS_PER_PIECE)
        .map(|k| k as f64 / spans as f64)
        .collect();
    cuts.push(1.0);
    cuts.extend(all_cusps(&speed, spans));
    cuts.sort_by(f64::total_cmp);
    cuts.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    let job = FitJob {
        source,
        spans,
        accuracy,
        fitter,
    };
    let mut path = BezPath::new();
    for w in cuts.windows(2) {
        fit_piece(&job, w[0]..w[1], MAX_SPLITS, &mut path);
    }
    path
}

struct FitJob<'a, S> {
    source: &'a S,
    spans: usize,
    accuracy: f64,
    fitter: Fitter,
}

fn fit_piece(
    job: &FitJob<'_, impl ParamCurveFit>,
    range: Range<f64>,
    splits_left: usize,
    path: &mut BezPath,
) {
    let FitJob {
        source,
        spans,
        accuracy,
        fitter,
    } = *job;
    let piece = Piece {
        source,
        range: range.clone(),
    };
    let fitted = match fitter {
        Fitter::Fewest => fit_to_bezpath_opt(&piece, accuracy),
        Fitter::Fast => kurbo::fit_to_bezpath(&piece, accuracy),
    };
    if splits_left > 0 && !within(source, &range, spans, &fitted, accuracy) {
        let mid = 0.5 * (range.start + range.end);
        fit_piece(job, range.start..mid, splits_left - 1, path);
        fit_piece(job, mid..range.end, splits_left - 1, path);
        return;
    }
    for el in fitted.elements() {
        if path.elements().is_empty() || !matches!(el, kurbo::PathEl::MoveTo(_)) {
            path.push(*el);
        }
    }
}

/// Whether the fit and the source stay within `accuracy` of each other over `range`, both
/// ways: 7 points inside every fitted segment against a 64-per-span polyline of the source, and
/// 16 source points per span against the fitted segments. kurbo's own error estimate samples
/// the source at a few points only and can overshoot slightly.
fn within(
    source: &impl ParamCurveFit,
    range: &Range<f64>,
    spans: usize,
    fitted: &BezPath,
    accuracy: f64,
) -> bool {
    use kurbo::ParamCurve;
    let at = |i: usize, m: usize| {
        let t = range.start + (range.end - range.start) * i as f64 / m as f64;
        source.sample_pt_deriv(t).0
    };
    let per_span = |k: f64| (((range.end - range.start) * spans as f64 * k).ceil() as usize).max(8);
    let m = per_span(64.0);
    let poly: Vec<Point> = (0..=m).map(|i| at(i, m)).collect();
    let near_source = |q: Point| {
        poly.windows(2)
            .map(|w| kurbo::Line::new(w[0], w[1]).nearest(q, 1e-12).distance_sq)
            .fold(f64::INFINITY, f64::min)
            <= accuracy * accuracy
    };
    let segments: Vec<kurbo::PathSeg> = fitted.segments().collect();
    let near_fit = |q: Point| {
        segments
            .iter()
            .map(|seg| seg.nearest(q, 1e-9).distance_sq)
            .fold(f64::INFINITY, f64::min)
            <= accuracy * accuracy
    };
    let k = per_span(16.0);
    segments
        .iter()
        .all(|seg| (1..8).all(|j| near_source(seg.eval(j as f64 / 8.0))))
        && (0..=k).all(|i| near_fit(at(i, k)))
}

impl Urbs {
    /// The curve as one subpath of cubic Béziers within `accuracy` (in the curve's units),
    /// with the fewest segments (kurbo's `fit_to_bezpath_opt` on pieces of a few spans).
    pub fn to_bezpath(&self, accuracy: f64) -> BezPath {
        self.to_bezpath_with(accuracy, Fitter::Fewest)
    }

    /// [`Urbs::to_bezpath`] with a choice of fitter.
    pub fn to_bezpath_with(&self, accuracy: f64, fitter: Fitter) -> BezPath {
        let speed = |t| self.eval_full(t).d1.length();
        fit_in_pieces(self, speed, self.spans(), accuracy, fitter)
    }

    /// Size of the control polygon's bounding box, for relative tolerances.
    pub(crate) fn scale(&self) -> f64 {
        let (lo, hi) = super::urbs::bounds_of(self.points());
        (hi - lo).length().max(1e-300)
    }
}

/// Tangent from a short chord on the `sign` side of `t`, for points where the curve stops.
pub(crate) fn chord_tangent(eval: impl Fn(f64) -> glam::DVec2, t: f64, sign: f64) -> glam::DVec2 {
    const H: f64 = 1e-5;
    let (a, b) = if sign >= 0.0 {
        (t, (t + H).min(1.0))
    } else {
        ((t - H).max(0.0), t)
    };
    eval(b) - eval(a)
}

/// Every interior cusp of a curve of `spans` spans, scanning the whole of `[0, 1]` once.
fn all_cusps(speed: &impl Fn(f64) -> f64, spans: usize) -> Vec<f64> {
    let mut found = Vec::new();
    let mut start = 0.0;
    while let Some(t) = find_cusp(speed, start..1.0, spans) {
        found.push(t);
        start = t;
    }
    found
}

/// Finds an interior point of `range` where the speed `|c'(t)|` almost vanishes (a cusp), by a
/// scan at 16 samples per span followed by golden-section refinement. Range ends are never
/// reported, so kurbo's subdivision terminates.
pub(crate) fn find_cusp(
    speed: impl Fn(f64) -> f64,
    range: Range<f64>,
    spans: usize,
) -> Option<f64> {
    let width = range.end - range.start;
    if width <= 1e-9 {
        return None;
    }
    let steps = ((width * spans as f64 * 16.0).ceil() as usize).clamp(4, 100_000);
    let ts: Vec<f64> = (0..=steps)
        .map(|i| range.start + width * i as f64 / steps as f64)
        .collect();
    let speeds: Vec<f64> = ts.iter().map(|&t| speed(t)).collect();
    let mean = speeds.iter().sum::<f64>() / speeds.len() as f64;
    if mean <= 0.0 {
        return None;
    }
    let margin = width * 1e-6;
    for i in 1..steps {
        // Only a sampled minimum already well below the mean can hide a true zero.
        if speeds[i] <= speeds[i - 1] && speeds[i] <= speeds[i + 1] && speeds[i] < 0.1 * mean {
            let t = golden_min(&speed, ts[i - 1], ts[i + 1]);
            if speed(t) < CUSP_SPEED * mean && t > range.start + margin && t < range.end - margin {
                return Some(t);
            }
        }
    }
    None
}

fn golden_min(f: &impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    const R: f64 = 0.618_033_988_749_894_8;
    let mut c = b - R * (b - a);
    let mut d = a + R * (b - a);
    for _ in 0..60 {
        if f(c) < f(d) {
            b = d;
        } else {
            a = c;
        }
        c = b - R * (b - a);
        d = a + R * (b - a);
    }
    0.5 * (a + b)
}

pub(crate) fn to_point(p: glam::DVec2) -> Point {
    Point::new(p.x, p.y)
}

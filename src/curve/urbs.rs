//! The curve type: a cubic uniform rational B-spline (URBS) over control points with weights.

use glam::DVec2;

use super::basis;

/// The fewest control points that still make one cubic span.
pub const MIN_POINTS: usize = 4;

/// Errors building or editing a curve. Each names the offending index or count.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CurveError {
    #[error("a curve needs at least {MIN_POINTS} control points, got {0}")]
    TooFewPoints(usize),
    #[error("{what} has {got} entries but there are {points} control points")]
    LengthMismatch {
        what: &'static str,
        got: usize,
        points: usize,
    },
    #[error("{what}[{index}] is not a finite number")]
    NotFinite { what: &'static str, index: usize },
    #[error("weights[{index}] = {value} is not positive")]
    NonPositiveWeight { index: usize, value: f64 },
    #[error("widths[{index}] = {value} is not positive")]
    NonPositiveWidth { index: usize, value: f64 },
    #[error("fixed ends ({head} + {tail}) leave no room in {points} control points")]
    FixedTooMany {
        head: usize,
        tail: usize,
        points: usize,
    },
    #[error("control point {0} is fixed and cannot be removed")]
    FixedPoint(usize),
}

/// A point on the curve with its first two derivatives with respect to `t ∈ [0, 1]`, and the
/// stroke radius there when the curve has per-point widths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    pub position: DVec2,
    pub d1: DVec2,
    pub d2: DVec2,
    pub width: Option<f64>,
    pub width_d1: Option<f64>,
}

/// A cubic URBS on a uniform, open, unclamped knot vector (the paper's curve).
///
/// `c(t) = Σ w_i B_i(t) P_i / Σ w_i B_i(t)`. Control points are in the units of the frame the
/// curve lives in (canvas pixels for generated drawings). Optional per-point widths are stroke
/// radii, blended with the same rational basis as the points.
///
/// `fixed_head` / `fixed_tail` count control points at each end that optimizers and pruning
/// leave alone: tripled end points (see [`Urbs::clamped`]) make the curve start and end exactly on
/// given points, and only stay exact while those points keep weight 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Urbs {
    points: Vec<DVec2>,
    weights: Vec<f64>,
    widths: Option<Vec<f64>>,
    fixed_head: usize,
    fixed_tail: usize,
}

impl Urbs {
    /// A curve through the given control points with unit weights and no widths.
    pub fn new(points: Vec<DVec2>) -> Result<Self, CurveError> {
        let weights = vec![1.0; points.len()];
        Self::from_parts(points, weights, None, 0, 0)
    }

    /// Builds a curve from all its parts, checking every invariant.
    pub fn from_parts(
        points: Vec<DVec2>,
        weights: Vec<f64>,
        widths: Option<Vec<f64>>,
        fixed_head: usize,
        fixed_tail: usize,
    ) -> Result<Self, CurveError> {
        let n = points.len();
        if n < MIN_POINTS {
            return Err(CurveError::TooFewPoints(n));
        }
        check_len("weights", weights.len(), n)?;
        if let Some(index) = points.iter().position(|p| !p.is_finite()) {
            return Err(CurveError::NotFinite {
                what: "points",
                index,
            });
        }
        for (index, &value) in weights.iter().enumerate() {
            if !value.is_finite() {
                return Err(CurveError::NotFinite {
                    what: "weights",
                    index,
                });
            }
            if value <= 0.0 {
                return Err(CurveError::NonPositiveWeight { index, value });
            }
        }
        if let Some(widths) = &widths {
            check_len("widths", widths.len(), n)?;
            for (index, &value) in widths.iter().enumerate() {
                if !value.is_finite() {
                    return Err(CurveError::NotFinite {
                        what: "widths",
                        index,
                    });
                }
                if value <= 0.0 {
                    return Err(CurveError::NonPositiveWidth { index, value });
                }
            }
        }
        if fixed_head + fixed_tail > n {
            return Err(CurveError::FixedTooMany {
                head: fixed_head,
                tail: fixed_tail,
                points: n,
            });
        }
        Ok(Urbs {
            points,
            weights,
            widths,
            fixed_head,
            fixed_tail,
        })
    }

    /// A curve whose first and last control points are tripled, so it starts exactly at
    /// `points[0]` and ends exactly at the last point; the copies are fixed.
    pub fn clamped(points: Vec<DVec2>) -> Result<Self, CurveError> {
        if points.len() < 2 {
            return Err(CurveError::TooFewPoints(points.len()));
        }
        let (first, last) = (points[0], points[points.len() - 1]);
        let mut all = vec![first, first];
        all.extend(points);
        all.extend([last, last]);
        let weights = vec![1.0; all.len()];
        Self::from_parts(all, weights, None, 3, 3)
    }

    /// The paper's horizontal lead-in and lead-out: the curve starts exactly at `start`, runs
    /// `lead` units in +x, passes through the free `interior` points, arrives moving in +x and
    /// ends exactly at `end`. The ends are frozen as `[s, s, s, s+L, s+L]` and
    /// `[e−L, e−L, e, e, e]`, so motifs can be chained side by side.
    pub fn horizontal_ends(
        start: DVec2,
        interior: Vec<DVec2>,
        end: DVec2,
        lead: f64,
    ) -> Result<Self, CurveError> {
        let l = DVec2::new(lead, 0.0);
        let mut all = vec![start, start, start, start + l, start + l];
        all.extend(interior);
        all.extend([end - l, end - l, end, end, end]);
        let weights = vec![1.0; all.len()];
        Self::from_parts(all, weights, None, 5, 5)
    }

    /// Adds per-point widths (stroke radii), all equal to `radius`.
    pub fn with_uniform_widths(mut self, radius: f64) -> Result<Self, CurveError> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(CurveError::NonPositiveWidth {
                index: 0,
                value: radius,
            });
        }
        self.widths = Some(vec![radius; self.points.len()]);
        Ok(self)
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Always false: a curve has at least [`MIN_POINTS`] points. Present for API symmetry.
    pub fn is_empty(&self) -> bool {
        false
    }

    pub fn points(&self) -> &[DVec2] {
        &self.points
    }

    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    pub fn widths(&self) -> Option<&[f64]> {
        self.widths.as_deref()
    }

    /// Mutable access for optimizers; the number of points cannot change through it.
    pub fn points_mut(&mut self) -> &mut [DVec2] {
        &mut self.points
    }

    pub fn weights_mut(&mut self) -> &mut [f64] {
        &mut self.weights
    }

    pub fn widths_mut(&mut self) -> Option<&mut [f64]> {
        self.widths.as_deref_mut()
    }

    pub fn fixed_head(&self) -> usize {
        self.fixed_head
    }

    pub fn fixed_tail(&self) -> usize {
        self.fixed_tail
    }

    /// Whether control point `i` belongs to a frozen end.
    pub fn is_fixed(&self, i: usize) -> bool {
        i < self.fixed_head || i >= self.points.len() - self.fixed_tail
    }

    /// Clamps every free weight to `[lo, hi]` (the paper clamps to `[0.001, 1]` after each step).
    pub fn clamp_weights(&mut self, lo: f64, hi: f64) {
        for i in 0..self.points.len() {
            if !self.is_fixed(i) {
                self.weights[i] = self.weights[i].clamp(lo, hi);
            }
        }
    }

    /// Clamps every free width to `[lo, hi]`.
    pub fn clamp_widths(&mut self, lo: f64, hi: f64) {
        let n = self.points.len();
        let (head, tail) = (self.fixed_head, self.fixed_tail);
        if let Some(widths) = &mut self.widths {
            for (i, w) in widths.iter_mut().enumerate() {
                if i >= head && i < n - tail {
                    *w = w.clamp(lo, hi);
                }
            }
        }
    }

    /// Removes control point `i`; the uniform knots are rebuilt for `n − 1` points (as the
    /// reference code does), so the curve stays one continuous curve whose shape shifts slightly.
    pub fn remove_point(&mut self, i: usize) -> Result<(), CurveError> {
        if self.is_fixed(i) {
            return Err(CurveError::FixedPoint(i));
        }
        if self.points.len() <= MIN_POINTS {
            return Err(CurveError::TooFewPoints(self.points.len() - 1));
        }
        self.points.remove(i);
        self.weights.remove(i);
        if let Some(widths) = &mut self.widths {
            widths.remove(i);
        }
        Ok(())
    }

    /// Removes every free control point whose weight is below `threshold`, never going below
    /// [`MIN_POINTS`]; returns the indices removed (in the numbering before removal). Optimizer
    /// state indexed by control point must drop the same entries.
    pub fn prune(&mut self, threshold: f64) -> Vec<usize> {
        let mut removed = Vec::new();
        let mut keep = Vec::with_capacity(self.points.len());
        let mut remaining = self.points.len();
        for i in 0..self.points.len() {
            let drop = !self.is_fixed(i) && self.weights[i] < threshold && remaining > MIN_POINTS;
            if drop {
                removed.push(i);
                remaining -= 1;
            }
            keep.push(!drop);
        }
        if removed.is_empty() {
            return removed;
        }
        retain_by(&mut self.points, &keep);
        retain_by(&mut self.weights, &keep);
        if let Some(widths) = &mut self.widths {
            retain_by(widths, &keep);
        }
        removed
    }

    /// Number of spans (`n − 3`).
    pub fn spans(&self) -> usize {
        self.points.len() - 3
    }

    /// Position at `t ∈ [0, 1]`.
    pub fn eval(&self, t: f64) -> DVec2 {
        let (span, u) = basis::locate(t, self.len());
        let b = basis::values(u);
        let mut num = DVec2::ZERO;
        let mut den = 0.0;
        for (k, bk) in b.iter().enumerate() {
            let wb = self.weights[span + k] * bk;
            num += wb * self.points[span + k];
            den += wb;
        }
        num / den
    }

    /// Position, first and second derivatives with respect to `t`, and the width if any.
    ///
    /// With `A = Σ w_k b_k P_k` and `W = Σ w_k b_k`: `c = A/W`, `c' = (A' − c W')/W`,
    /// `c'' = (A'' − 2 W' c' − W'' c)/W`.
    pub fn eval_full(&self, t: f64) -> CurvePoint {
        let n = self.len();
        let (span, u) = basis::locate(t, n);
        let s = basis::dt_scale(n);
        let (b, db, ddb) = (
            basis::values(u),
            basis::first_derivatives(u),
            basis::second_derivatives(u),
        );
        let (mut a, mut a1, mut a2) = (DVec2::ZERO, DVec2::ZERO, DVec2::ZERO);
        let (mut w, mut w1, mut w2) = (0.0, 0.0, 0.0);
        let (mut r, mut r1) = (0.0, 0.0);
        for k in 0..basis::ORDER {
            let wk = self.weights[span + k];
            let p = self.points[span + k];
            a += wk * b[k] * p;
            a1 += wk * db[k] * s * p;
            a2 += wk * ddb[k] * s * s * p;
            w += wk * b[k];
            w1 += wk * db[k] * s;
            w2 += wk * ddb[k] * s * s;
            if let Some(widths) = &self.widths {
                r += wk * b[k] * widths[span + k];
                r1 += wk * db[k] * s * widths[span + k];
            }
        }
        let c = a / w;
        let c1 = (a1 - c * w1) / w;
        let c2 = (a2 - 2.0 * w1 * c1 - w2 * c) / w;
        let (width, width_d1) = if self.widths.is_some() {
            let radius = r / w;
            (Some(radius), Some((r1 - radius * w1) / w))
        } else {
            (None, None)
        };
        CurvePoint {
            position: c,
            d1: c1,
            d2: c2,
            width,
            width_d1,
        }
    }

    /// Unit tangent at `t` (zero where the curve stops, as at clamped ends).
    pub fn tangent(&self, t: f64) -> DVec2 {
        self.eval_full(t).d1.normalize_or_zero()
    }

    /// Unit normal at `t`: the tangent turned +90° (counter-clockwise in a y-up frame).
    pub fn normal(&self, t: f64) -> DVec2 {
        self.tangent(t).perp()
    }

    /// Signed curvature `(c' × c'') / |c'|³` at `t` (zero where the curve stops).
    pub fn curvature(&self, t: f64) -> f64 {
        let p = self.eval_full(t);
        let speed = p.d1.length();
        if speed < 1e-12 {
            0.0
        } else {
            p.d1.perp_dot(p.d2) / (speed * speed * speed)
        }
    }

    /// `m ≥ 2` points uniform in `t` from the start to the end of the curve.
    pub fn sample(&self, m: usize) -> Vec<DVec2> {
        sample_params(m).map(|t| self.eval(t)).collect()
    }

    /// Arc length, from a polyline of 64 samples per span (relative error far below 1e-4 for
    /// the curves sld makes).
    pub fn length(&self) -> f64 {
        polyline_length(&self.sample(64 * self.spans() + 1))
    }

    /// Axis-aligned bounds `(min, max)` of the curve itself (not of its control polygon): the
    /// ends plus every interior extremum of x(t) and y(t), found where the derivative changes
    /// sign on a 16-per-span scan and refined by bisection.
    pub fn bounds(&self) -> (DVec2, DVec2) {
        let m = 16 * self.spans() + 1;
        let ts: Vec<f64> = sample_params(m).collect();
        let mut extremes = vec![self.eval(0.0), self.eval(1.0)];
        for axis in 0..2 {
            let slope = |t: f64| self.eval_full(t).d1[axis];
            for w in ts.windows(2) {
                let (mut a, mut b) = (w[0], w[1]);
                let (sa, sb) = (slope(a), slope(b));
                if sa == 0.0 {
                    extremes.push(self.eval(a));
                }
                if sa * sb >= 0.0 {
                    continue;
                }
                for _ in 0..60 {
                    let mid = 0.5 * (a + b);
                    if slope(mid) * sa > 0.0 {
                        a = mid;
                    } else {
                        b = mid;
                    }
                }
                extremes.push(self.eval(0.5 * (a + b)));
            }
        }
        bounds_of(&extremes)
    }
}

/// The `m` parameters of [`Urbs::sample`]: `t_i = i / (m − 1)`.
pub fn sample_params(m: usize) -> impl Iterator<Item = f64> {
    let last = (m.max(2) - 1) as f64;
    (0..m.max(2)).map(move |i| i as f64 / last)
}

/// Sum of segment lengths of a polyline.
pub fn polyline_length(points: &[DVec2]) -> f64 {
    points.windows(2).map(|w| w[0].distance(w[1])).sum()
}

/// Axis-aligned bounds `(min, max)` of a non-empty point set.
pub fn bounds_of(points: &[DVec2]) -> (DVec2, DVec2) {
    points.iter().fold(
        (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    )
}

fn check_len(what: &'static str, got: usize, points: usize) -> Result<(), CurveError> {
    if got == points {
        Ok(())
    } else {
        Err(CurveError::LengthMismatch { what, got, points })
    }
}

fn retain_by<T>(items: &mut Vec<T>, keep: &[bool]) {
    let mut i = 0;
    items.retain(|_| {
        i += 1;
        keep[i - 1]
    });
}

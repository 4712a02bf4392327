//! Fitting a curve to a machine's curvature limit while keeping its look: the optimizer run with
//! only two terms, the limit ([`crate::generate::optimize::RadiusLimit`]) and closeness to the
//! curve as it was (held as a shape, near its old path, so the line moves only where it
//! must). `sld fit` runs it on a finished drawing, and `sld generate --for` as its last stage.

use std::ops::ControlFlow;

use glam::DVec2;

use crate::curve::{SampleBasis, Urbs};
use crate::generate::grid::PointGrid;
use crate::generate::optimize::guidance::{Guidance, SampleView, Terms};
use crate::generate::optimize::{OptimizeParams, RadiusLimit, StepReport, optimize};

/// Steps of the fitting pass.
pub const FIT_STEPS: usize = 400;
/// Samples the fit compares: at least this many, and as many per span as the tightest-bend
/// report reads ([`crate::place::bends::SAMPLES_PER_SPAN`]), so that a bend between two
/// of the fit's samples cannot escape the limit and then be reported UNDER it.
const FIT_SAMPLES: usize = 2000;
/// The fit aims this much wider than the limit at first: its penalty is soft, and a bend it
/// leaves a hair under its aim must still keep to the machine's limit. While a bend stays
/// under the limit, another round aims this much wider again, [`FIT_ROUNDS`] at most.
const FIT_HEADROOM: f64 = 1.05;
/// Rounds of the fit at most.
pub const FIT_ROUNDS: usize = 4;
/// Weight of closeness (per sample, canvas px²) against the limit's [`FIT_RADIUS_WEIGHT`].
const CLOSENESS: f64 = 1.0;
/// The limit's weight in the fit, where it competes only with closeness.
pub const FIT_RADIUS_WEIGHT: f64 = 200_000.0;

/// Holds the curve near where it was, as a shape: each sample is drawn to the nearest point
/// of the curve as it came, and each of those points to the nearest sample (so the curve
/// neither leaves its old path nor retracts from part of it), `Σ d² / m` both ways; the
/// samples may slide along it. Held sample by sample to where each started, as before the
/// twelfth run, drawings made for a bender ran beside themselves far more (the zebra at
/// 100 mm for the DIY bender over 4.6 % of its length, 0.3 % held as a shape; overdraw failed
/// 11–13 of 22 fixtures per machine, now 4–8: BENCHMARKS.md). Both ways read every
/// [`CLOSENESS_STRIDE`]th sample: about one a px.
struct Closeness {
    original: Vec<DVec2>,
    grid: PointGrid,
}

/// The fit samples a span 40 times ([`crate::place::bends::SAMPLES_PER_SPAN`]), about 8 a px
/// on a route's 5 px spans; the closeness reads one in 8 (read at every sample, the made-for
/// benches ran 2–3 times as long and passed about as many: BENCHMARKS.md, twelfth run).
const CLOSENESS_STRIDE: usize = 8;

/// Cell size (px) of the nearest-point grids.
const CLOSENESS_CELL: f64 = 4.0;

impl Closeness {
    fn new(positions: &[DVec2]) -> Self {
        let original: Vec<DVec2> = positions
            .iter()
            .step_by(CLOSENESS_STRIDE)
            .copied()
            .collect();
        let grid = PointGrid::new(&original, CLOSENESS_CELL);
        Closeness { original, grid }
    }
}

impl Guidance for Closeness {
    fn evaluate(
        &mut self,
        view: &SampleView,
        grad: &mut [DVec2],
        _grad_widths: Option<&mut [f64]>,
    ) -> Terms {
        let read: Vec<DVec2> = view
            .positions
            .iter()
            .step_by(CLOSENESS_STRIDE)
            .copied()
            .collect();
        let (m, n) = (read.len().max(1) as f64, self.original.len().max(1) as f64);
        let mut total = 0.0;
        for (i, &s) in read.iter().enumerate() {
            if let Some((k, d2)) = self.grid.nearest(&self.original, s) {
                total += d2 / m;
                grad[i * CLOSENESS_STRIDE] += CLOSENESS * 2.0 * (s - self.original[k]) / m;
            }
        }
        let drawn = PointGrid::new(&read, CLOSENESS_CELL);
        for &o in &self.original {
            if let Some((k, d2)) = drawn.nearest(&read, o) {
                total += d2 / n;
                grad[k * CLOSENESS_STRIDE] += CLOSENESS * 2.0 * (read[k] - o) / n;
            }
        }
        vec![("closeness", CLOSENESS * total)]
    }
}

/// Moves `curve` until its curvature keeps to `limit`, as little as it can: rounds of `steps`
/// steps, each aiming wider than the last, until no bend (read as finely as the tightest-bend
/// report reads it) is under the limit, [`FIT_ROUNDS`] at most. No control point is removed. A
/// `Break` from `progress` stops it.
pub fn fit(
    curve: &mut Urbs,
    limit: RadiusLimit,
    steps: usize,
    mut progress: impl FnMut(&StepReport, &Urbs) -> ControlFlow<()>,
) -> ControlFlow<()> {
    let mut aim = FIT_HEADROOM;
    for _ in 0..FIT_ROUNDS {
        fit_round(curve, limit, aim, steps, &mut progress)?;
        if tightest_radius_mm(curve, limit.width_mm) >= limit.min_radius_mm {
            break;
        }
        aim *= FIT_HEADROOM;
    }
    ControlFlow::Continue(())
}

/// The smallest radius of `curve` (canvas px) at `width_mm` wide, mm, from the same discrete
/// curvature as [`crate::place::bends::tightest`], at as many samples a span.
fn tightest_radius_mm(curve: &Urbs, width_mm: f64) -> f64 {
    let points = curve.sample(crate::place::bends::SAMPLES_PER_SPAN * curve.spans() + 1);
    let (lo, hi) = crate::curve::bounds_of(&points);
    let px_per_mm = (hi.x - lo.x).max(1e-9) / width_mm;
    points
        .windows(3)
        .filter_map(|w| crate::geom::Turn::at(w[0], w[1], w[2]))
        .map(|t| 1.0 / t.curvature().max(1e-12) / px_per_mm)
        .fold(f64::INFINITY, f64::min)
}

/// One round: the limit at `aim` times its radius, and closeness to the curve as it came.
fn fit_round(
    curve: &mut Urbs,
    limit: RadiusLimit,
    aim: f64,
    steps: usize,
    progress: &mut impl FnMut(&StepReport, &Urbs) -> ControlFlow<()>,
) -> ControlFlow<()> {
    let samples = FIT_SAMPLES.max(crate::place::bends::SAMPLES_PER_SPAN * curve.spans() + 1);
    let basis = SampleBasis::new(curve.len(), samples);
    let mut keep = Closeness::new(&curve.eval_samples(&basis).positions);
    let params = OptimizeParams {
        steps,
        samples,
        lr_points: 0.2,
        lr_weights: 0.0,
        lr_widths: 0.0,
        repulsion: 0.0,
        shortening: 0.0,
        bending: 0.0,
        sparsity: 0.0,
        prune_below: 0.0,
        radius_limit: Some(RadiusLimit {
            weight: FIT_RADIUS_WEIGHT,
            min_radius_mm: aim * limit.min_radius_mm,
            ..limit
        }),
        ..OptimizeParams::default()
    };
    optimize(curve, &mut keep, &params, |r, c| progress(r, c))
}

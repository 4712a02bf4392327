//! The optimization loop: Adam on control points, weights (and widths) under
//! `L = guidance + λ_rep·repulsion + λ_short·length + λ_sparse(e)·mean(w)`, with weight clamping
//! and pruning after every step (the reference code's schedule).

pub mod fit;
pub mod guidance;
pub mod losses;
pub mod raster;
#[cfg(feature = "sds")]
pub mod sds;

use std::ops::ControlFlow;

use glam::DVec2;

use crate::curve::{CurveGradient, SampleBasis, Urbs};
use crate::generate::optimize::guidance::{Guidance, SampleView, Terms};

/// Settings of the loop (the paper's defaults unless noted).
#[derive(Debug, Clone, PartialEq)]
pub struct OptimizeParams {
    pub steps: usize,
    /// Samples along the curve per step.
    pub samples: usize,
    pub lr_points: f64,
    pub lr_weights: f64,
    pub lr_widths: f64,
    pub repulsion: f64,
    /// Repulsion support d₀, canvas px.
    pub repulsion_radius: f64,
    pub shortening: f64,
    /// Weight of the bending energy ∫κ² ds (0: off, as in the paper).
    pub bending: f64,
    /// λ_sparse at the end of its linear ramp from 0.
    pub sparsity: f64,
    /// The machine's smallest radius of curvature at the drawing's size, if it has one.
    pub radius_limit: Option<RadiusLimit>,
    pub weight_range: (f64, f64),
    pub prune_below: f64,
    pub width_range: (f64, f64),
}

impl Default for OptimizeParams {
    fn default() -> Self {
        OptimizeParams {
            steps: 1500,
            samples: 2000,
            lr_points: 0.8,
            lr_weights: 0.8 / 512.0,
            lr_widths: 3.0 * 0.8 / 512.0,
            repulsion: 0.004,
            repulsion_radius: 25.0,
            shortening: 0.1,
            bending: DEFAULT_BENDING,
            sparsity: 1000.0,
            radius_limit: None,
            weight_range: (0.001, 1.0),
            prune_below: 0.002,
            width_range: (0.1, 3.0),
        }
    }
}

/// A minimum radius of curvature, in mm at the drawing's physical width: the curve is scaled
/// from canvas pixels as `place::mm_transform` scales it (its width to `width_mm`), each step
/// from the samples' own extent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadiusLimit {
    pub min_radius_mm: f64,
    pub width_mm: f64,
    pub weight: f64,
}

/// Weight of the curvature limit: strong enough that the limit wins over the guidance where
/// they disagree (see BENCHMARKS.md).
pub const DEFAULT_RADIUS_WEIGHT: f64 = 2000.0;

/// The bending weight of default drawings (see BENCHMARKS.md for its calibration).
pub const DEFAULT_BENDING: f64 = 20.0;

/// What one step reports.
#[derive(Debug, Clone)]
pub struct StepReport {
    pub step: usize,
    pub steps: usize,
    pub points: usize,
    pub terms: Terms,
    /// Each guidance part's gradient size ([`Guidance::gradient_norms`]), when it has parts.
    pub gradients: Terms,
}

impl StepReport {
    pub fn total(&self) -> f64 {
        self.terms.iter().map(|(_, v)| v).sum()
    }
}

/// Adam with the reference code's β = (0.9, 0.9), ε = 1e-6, no schedule.
#[derive(Debug, Clone)]
struct Adam {
    m: Vec<f64>,
    v: Vec<f64>,
}

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.9;
const ADAM_EPS: f64 = 1e-6;

impl Adam {
    fn new(n: usize) -> Self {
        Adam {
            m: vec![0.0; n],
            v: vec![0.0; n],
        }
    }

    /// The update for parameter `i` with gradient `g` at step `t` (1-based).
    fn delta(&mut self, i: usize, g: f64, t: usize, lr: f64) -> f64 {
        self.m[i] = BETA1 * self.m[i] + (1.0 - BETA1) * g;
        self.v[i] = BETA2 * self.v[i] + (1.0 - BETA2) * g * g;
        let mh = self.m[i] / (1.0 - BETA1.powi(t as i32));
        let vh = self.v[i] / (1.0 - BETA2.powi(t as i32));
        -lr * mh / (vh.sqrt() + ADAM_EPS)
    }

    /// Drops the state of pruned control points (`stride` values each).
    fn remove(&mut self, removed: &[usize], stride: usize) {
        for &k in removed.iter().rev() {
            self.m.drain(k * stride..(k + 1) * stride);
            self.v.drain(k * stride..(k + 1) * stride);
        }
    }
}

/// Evaluates the full loss and its gradient with respect to the curve's parameters at one
/// step, without changing the curve (the optimizer's inner call, public for gradient tests).
pub fn loss_and_gradient(
    curve: &Urbs,
    basis: &SampleBasis,
    guidance: &mut dyn Guidance,
    params: &OptimizeParams,
    step: usize,
) -> (Terms, CurveGradient) {
    let samples = curve.eval_samples(basis);
    let m = samples.positions.len();
    let mut grad_pos = vec![DVec2::ZERO; m];
    let mut grad_w = samples.widths.as_ref().map(|_| vec![0.0; m]);
    let view = SampleView {
        positions: &samples.positions,
        widths: samples.widths.as_deref(),
        step,
        steps: params.steps,
    };
    let mut terms = guidance.evaluate(&view, &mut grad_pos, grad_w.as_deref_mut());
    if params.repulsion > 0.0 {
        let e = losses::repulsion(
            &samples.positions,
            params.repulsion_radius,
            params.repulsion,
            &mut grad_pos,
        );
        terms.push(("repulsion", params.repulsion * e));
    }
    if params.shortening > 0.0 {
        let l = losses::length(&samples.positions, params.shortening, &mut grad_pos);
        terms.push(("length", params.shortening * l));
    }
    if params.bending > 0.0 {
        let b = losses::bending(&samples.positions, params.bending, &mut grad_pos);
        terms.push(("bending", params.bending * b));
    }
    if let Some(limit) = params.radius_limit {
        let (lo, hi) = crate::curve::bounds_of(&samples.positions);
        let px_per_mm = (hi.x - lo.x).max(1e-9) / limit.width_mm;
        let kappa_max = 1.0 / (limit.min_radius_mm * px_per_mm);
        let r = losses::curvature_limit(&samples.positions, kappa_max, limit.weight, &mut grad_pos);
        terms.push(("radius", limit.weight * r));
    }
    let mut grad = CurveGradient::zeros(curve);
    curve.backprop_samples(basis, &samples, &grad_pos, grad_w.as_deref(), &mut grad);
    let lambda = sparsity_at(params, step);
    if lambda > 0.0 {
        let n = curve.len() as f64;
        let mean = curve.weights().iter().map(|w| w.abs()).sum::<f64>() / n;
        for (g, w) in grad.weights.iter_mut().zip(curve.weights()) {
            *g += lambda * w.signum() / n;
        }
        terms.push(("sparsity", lambda * mean));
    }
    (terms, grad)
}

/// λ_sparse at `step` of the linear ramp.
pub fn sparsity_at(params: &OptimizeParams, step: usize) -> f64 {
    params.sparsity * step as f64 / params.steps.max(1) as f64
}

/// Runs the optimization in place, calling `progress` after every step; a `Break` from it
/// stops there (a cancelled run) and is returned.
pub fn optimize(
    curve: &mut Urbs,
    guidance: &mut dyn Guidance,
    params: &OptimizeParams,
    mut progress: impl FnMut(&StepReport, &Urbs) -> ControlFlow<()>,
) -> ControlFlow<()> {
    let mut basis = SampleBasis::new(curve.len(), params.samples);
    let mut adam_p = Adam::new(2 * curve.len());
    let mut adam_w = Adam::new(curve.len());
    let mut adam_r = Adam::new(curve.len());
    for step in 0..params.steps {
        if basis.points() != curve.len() {
            basis = SampleBasis::new(curve.len(), params.samples);
        }
        let (terms, grad) = loss_and_gradient(curve, &basis, guidance, params, step);
        let t = step + 1;
        for i in 0..curve.len() {
            if curve.is_fixed(i) {
                continue;
            }
            let dx = adam_p.delta(2 * i, grad.points[i].x, t, params.lr_points);
            let dy = adam_p.delta(2 * i + 1, grad.points[i].y, t, params.lr_points);
            curve.points_mut()[i] += DVec2::new(dx, dy);
            let dw = adam_w.delta(i, grad.weights[i], t, params.lr_weights);
            curve.weights_mut()[i] += dw;
            if let (Some(g), Some(widths)) = (&grad.widths, curve.widths_mut()) {
                widths[i] += adam_r.delta(i, g[i], t, params.lr_widths);
            }
        }
        curve.clamp_weights(params.weight_range.0, params.weight_range.1);
        curve.clamp_widths(params.width_range.0, params.width_range.1);
        let removed = curve.prune(params.prune_below);
        if !removed.is_empty() {
            adam_p.remove(&removed, 2);
            adam_w.remove(&removed, 1);
            adam_r.remove(&removed, 1);
        }
        let report = StepReport {
            step,
            steps: params.steps,
            points: curve.len(),
            terms,
            gradients: guidance.gradient_norms(),
        };
        progress(&report, curve)?;
    }
    ControlFlow::Continue(())
}

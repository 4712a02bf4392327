//! Fitting a curve to a machine's curvature limit while keeping its look: the optimizer run with
//! only two terms, the limit ([`super::optimize::RadiusLimit`]) and closeness to the curve as it
//! was (each sample held to where it started, so the line moves only where it must). `sld fit`
//! runs it on a finished drawing, and `sld generate --for` as its last stage.

use std::ops::ControlFlow;

use glam::DVec2;

use super::guidance::{Guidance, SampleView, Terms};
use super::optimize::{OptimizeParams, RadiusLimit, StepReport, optimize};
use crate::curve::{SampleBasis, Urbs};

/// Steps of the fitting pass.
pub const FIT_STEPS: usize = 400;
/// Samples the fit compares.
const FIT_SAMPLES: usize = 2000;
/// Weight of closeness (per sample, canvas px²) against the limit's [`FIT_RADIUS_WEIGHT`].
const CLOSENESS: f64 = 1.0;
/// The limit's weight in the fit, where it competes only with closeness.
pub const FIT_RADIUS_WEIGHT: f64 = 200_000.0;

/// Holds each sample near where it started: `Σ ‖s_i − o_i‖² / m`.
struct Closeness {
    original: Vec<DVec2>,
}

impl Guidance for Closeness {
    fn evaluate(
        &mut self,
        view: &SampleView,
        grad: &mut [DVec2],
        _grad_widths: Option<&mut [f64]>,
    ) -> Terms {
        let m = self.original.len().max(1) as f64;
        let mut total = 0.0;
        for (i, (s, o)) in view.positions.iter().zip(&self.original).enumerate() {
            let d = *s - *o;
            total += d.length_squared() / m;
            grad[i] += CLOSENESS * 2.0 * d / m;
        }
        vec![("closeness", CLOSENESS * total)]
    }
}

/// Moves `curve` until its curvature keeps to `limit`, as little as it can. No control point is
/// removed. A `Break` from `progress` stops it.
pub fn fit(
    curve: &mut Urbs,
    limit: RadiusLimit,
    steps: usize,
    progress: impl FnMut(&StepReport, &Urbs) -> ControlFlow<()>,
) -> ControlFlow<()> {
    let basis = SampleBasis::new(curve.len(), FIT_SAMPLES);
    let mut keep = Closeness {
        original: curve.eval_samples(&basis).positions,
    };
    let params = OptimizeParams {
        steps,
        samples: FIT_SAMPLES,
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
            ..limit
        }),
        ..OptimizeParams::default()
    };
    optimize(curve, &mut keep, &params, progress)
}

//! The curve: one cubic uniform rational B-spline (URBS), as in the paper.
//!
//! - [`basis`]: the closed-form uniform cubic basis (no dense basis matrix).
//! - [`Urbs`]: evaluation, derivatives, curvature, weight clamping, pruning, clamped ends.
//! - [`SampleBasis`] / [`Urbs::backprop_samples`]: fixed-parameter samples and the closed-form
//!   Jacobian that optimizers use.
//! - [`simplify`]: control points the curve does not need, removed within a tolerance.
//! - [`Urbs::to_bezpath`]: kurbo's fitter turns the curve into one subpath of cubic Béziers;
//!   [`Urbs::outline_path`] gives the filled outline of a varying-width curve.

pub mod basis;
mod fit;
mod outline;
mod samples;
pub mod simplify;
mod urbs;

pub use fit::Fitter;
pub use samples::{CurveGradient, SampleBasis, Samples};
pub use urbs::{
    CurveError, CurvePoint, MIN_POINTS, Urbs, bounds_of, polyline_length, sample_params,
};

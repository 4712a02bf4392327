//! Dense samples of a curve and the closed-form Jacobian that carries gradients from samples
//! back to control points, weights and widths.
//!
//! The parameters `t_i` of the samples are fixed, so each sample's basis (its span and four
//! values) is computed once per point count and reused every optimization step. With
//! `N_ik = w_k B_k(t_i) / W_i` and `W_i = Σ_j w_j B_j(t_i)`:
//! `∂c_i/∂P_k = N_ik` and `∂c_i/∂w_k = B_k(t_i) (P_k − c_i) / W_i` (and likewise for widths).

use glam::DVec2;

use super::basis::{self, ORDER};
use super::urbs::{Urbs, sample_params};

/// The fixed basis of `m` samples uniform in `t` for curves with `n` control points.
#[derive(Debug, Clone)]
pub struct SampleBasis {
    n: usize,
    spans: Vec<usize>,
    values: Vec<[f64; ORDER]>,
}

impl SampleBasis {
    pub fn new(n: usize, m: usize) -> Self {
        let (spans, values) = sample_params(m)
            .map(|t| {
                let (span, u) = basis::locate(t, n);
                (span, basis::values(u))
            })
            .unzip();
        SampleBasis { n, spans, values }
    }

    /// Number of control points this basis was built for.
    pub fn points(&self) -> usize {
        self.n
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.spans.len()
    }

    pub fn is_empty(&self) -> bool {
        self.spans.is_empty()
    }

    /// The first control point that sample `i` depends on (it depends on four).
    pub fn span(&self, i: usize) -> usize {
        self.spans[i]
    }
}

/// Curve samples with what the backward pass needs: positions, the rational denominators and,
/// for curves with widths, the stroke radius at each sample.
#[derive(Debug, Clone)]
pub struct Samples {
    pub positions: Vec<DVec2>,
    pub denominators: Vec<f64>,
    pub widths: Option<Vec<f64>>,
}

/// Gradient of a scalar loss with respect to a curve's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveGradient {
    pub points: Vec<DVec2>,
    pub weights: Vec<f64>,
    pub widths: Option<Vec<f64>>,
}

impl CurveGradient {
    pub fn zeros(curve: &Urbs) -> Self {
        CurveGradient {
            points: vec![DVec2::ZERO; curve.len()],
            weights: vec![0.0; curve.len()],
            widths: curve.widths().map(|w| vec![0.0; w.len()]),
        }
    }
}

impl Urbs {
    /// Evaluates the curve at the samples of `basis` (built for this curve's point count).
    pub fn eval_samples(&self, basis: &SampleBasis) -> Samples {
        assert_eq!(
            basis.n,
            self.len(),
            "sample basis built for another point count"
        );
        let m = basis.len();
        let mut positions = Vec::with_capacity(m);
        let mut denominators = Vec::with_capacity(m);
        let mut widths = self.widths().map(|_| Vec::with_capacity(m));
        for (&span, b) in basis.spans.iter().zip(&basis.values) {
            let mut num = DVec2::ZERO;
            let mut den = 0.0;
            let mut rad = 0.0;
            for (k, &bk) in b.iter().enumerate() {
                let wb = self.weights()[span + k] * bk;
                num += wb * self.points()[span + k];
                den += wb;
                if let Some(w) = self.widths() {
                    rad += wb * w[span + k];
                }
            }
            positions.push(num / den);
            denominators.push(den);
            if let Some(widths) = &mut widths {
                widths.push(rad / den);
            }
        }
        Samples {
            positions,
            denominators,
            widths,
        }
    }

    /// Carries `∂L/∂c_i` (and `∂L/∂width_i` when given) back to the control points, weights and
    /// widths: the vector–Jacobian product of the closed-form Jacobian above, accumulated into
    /// `grad`.
    pub fn backprop_samples(
        &self,
        basis: &SampleBasis,
        samples: &Samples,
        grad_positions: &[DVec2],
        grad_widths: Option<&[f64]>,
        grad: &mut CurveGradient,
    ) {
        for i in 0..basis.len() {
            let span = basis.spans[i];
            let b = &basis.values[i];
            let c = samples.positions[i];
            let den = samples.denominators[i];
            let g = grad_positions[i];
            let gw = grad_widths.map(|gw| gw[i]).unwrap_or(0.0);
            for (k, &bk) in b.iter().enumerate() {
                let j = span + k;
                let wk = self.weights()[j];
                grad.points[j] += (wk * bk / den) * g;
                let mut dw = bk * (self.points()[j] - c).dot(g) / den;
                if let (Some(widths), Some(r), Some(gwid)) =
                    (self.widths(), &samples.widths, &mut grad.widths)
                {
                    gwid[j] += (wk * bk / den) * gw;
                    dw += bk * (widths[j] - r[i]) * gw / den;
                }
                grad.weights[j] += dw;
            }
        }
    }

    /// One entry of the Jacobian of sample `i` (of `basis`) with respect to control point `k`:
    /// `(∂c_i/∂P_k, ∂c_i/∂w_k)`, the first a scalar times the identity. Zero outside the
    /// sample's four active points.
    pub fn jacobian_entry(&self, basis: &SampleBasis, i: usize, k: usize) -> (f64, DVec2) {
        let span = basis.spans[i];
        if k < span || k >= span + ORDER {
            return (0.0, DVec2::ZERO);
        }
        let b = basis.values[i][k - span];
        let den: f64 = (0..ORDER)
            .map(|j| self.weights()[span + j] * basis.values[i][j])
            .sum();
        let c = (0..ORDER)
            .map(|j| self.weights()[span + j] * basis.values[i][j] * self.points()[span + j])
            .sum::<DVec2>()
            / den;
        (
            self.weights()[k] * b / den,
            b * (self.points()[k] - c) / den,
        )
    }
}

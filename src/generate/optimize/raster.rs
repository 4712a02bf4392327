//! A soft rasterizer and its analytic adjoint: the seam through which image-space guidance
//! (a tone match, or a diffusion model's score) reaches the curve.
//!
//! Forward: each sample segment deposits ink `2r·ℓ_i` at its midpoint (bilinear splat), a
//! Gaussian blur gives `R`, and the ink image is `D = 1 − e^(−R)`. Backward, given
//! `A = ∂L/∂D`: `Ā = G_σ ∗ (A ⊙ e^(−R))` (the blur is its own adjoint), then
//! `∂L/∂m_i = 2r·ℓ_i·∇Ā(m_i)`, `∂L/∂ℓ_i = 2r·Ā(m_i)`, `∂L/∂r_i = 2ℓ_i·Ā(m_i)`.

use glam::DVec2;

use crate::generate::field::Field;

/// Rasterizer settings: the render size and the canvas it maps from.
#[derive(Debug, Clone, Copy)]
pub struct SoftRaster {
    /// Render side in pixels.
    pub size: usize,
    /// Canvas side in pixels (samples are in canvas pixels).
    pub canvas: f64,
    /// Blur standard deviation in render pixels.
    pub sigma: f64,
}

/// What the backward pass needs from the forward pass.
#[derive(Debug, Clone)]
pub struct Rendered {
    /// Ink `D = 1 − e^(−R)` in `[0, 1)`.
    pub ink: Field,
    exp_neg_r: Field,
}

impl SoftRaster {
    fn zoom(&self) -> f64 {
        self.size as f64 / self.canvas
    }

    /// Ink radius (render px) of segment `i`.
    fn radius(&self, widths: Option<&[f64]>, default_radius: f64, i: usize) -> f64 {
        let r = widths.map_or(default_radius, |w| 0.5 * (w[i] + w[i + 1]));
        r * self.zoom()
    }

    /// Renders samples (canvas px) with per-sample radii (`widths`) or one `default_radius`.
    pub fn render(
        &self,
        samples: &[DVec2],
        widths: Option<&[f64]>,
        default_radius: f64,
    ) -> Rendered {
        let z = self.zoom();
        let mut splat = Field::new(self.size, self.size);
        for i in 0..samples.len().saturating_sub(1) {
            let (a, b) = (samples[i] * z, samples[i + 1] * z);
            let r = self.radius(widths, default_radius, i);
            splat.splat(0.5 * (a + b), 2.0 * r * a.distance(b));
        }
        let blurred = splat.blur(self.sigma);
        let exp_neg_r = Field {
            data: blurred.data.iter().map(|&r| (-r).exp()).collect(),
            ..blurred.clone()
        };
        let ink = Field {
            data: exp_neg_r.data.iter().map(|&e| 1.0 - e).collect(),
            ..blurred
        };
        Rendered { ink, exp_neg_r }
    }

    /// Carries `∂L/∂D` back to the samples (and to per-sample radii when `grad_widths` is
    /// given), accumulating into the gradients.
    #[allow(clippy::too_many_arguments)]
    pub fn backward(
        &self,
        rendered: &Rendered,
        samples: &[DVec2],
        widths: Option<&[f64]>,
        default_radius: f64,
        d_ink: &Field,
        grad: &mut [DVec2],
        mut grad_widths: Option<&mut [f64]>,
    ) {
        let z = self.zoom();
        let weighted = Field {
            data: d_ink
                .data
                .iter()
                .zip(&rendered.exp_neg_r.data)
                .map(|(a, e)| a * e)
                .collect(),
            ..d_ink.clone()
        };
        let a_bar = weighted.blur(self.sigma);
        for i in 0..samples.len().saturating_sub(1) {
            let (a, b) = (samples[i] * z, samples[i + 1] * z);
            let e = b - a;
            let l = e.length();
            let r = self.radius(widths, default_radius, i);
            let (v, g) = a_bar.sample_grad(0.5 * (a + b));
            let t = if l > 1e-12 { e / l } else { DVec2::ZERO };
            // In render pixels: ∂/∂a = r ℓ ∇Ā − 2r Ā t, ∂/∂b = r ℓ ∇Ā + 2r Ā t; ×z to canvas px.
            grad[i] += z * (r * l * g - 2.0 * r * v * t);
            grad[i + 1] += z * (r * l * g + 2.0 * r * v * t);
            if let Some(gw) = grad_widths.as_deref_mut() {
                // r = z·(w_i + w_{i+1})/2, so each width gets z·ℓ·Ā.
                gw[i] += z * l * v;
                gw[i + 1] += z * l * v;
            }
        }
    }
}

/// Multi-scale tone match `Σ_l λ_l ‖G_l D − G_l T‖²` (the Gaussian-pyramid MSE of DiffVG's
/// examples, as blurs at growing σ): returns the loss and `∂L/∂D`.
pub fn tone_loss(ink: &Field, target: &Field, sigmas: &[f64]) -> (f64, Field) {
    let n = ink.data.len() as f64;
    let diff = Field {
        data: ink
            .data
            .iter()
            .zip(&target.data)
            .map(|(d, t)| d - t)
            .collect(),
        ..ink.clone()
    };
    let mut loss = 0.0;
    let mut grad = Field::new(ink.width, ink.height);
    for &s in sigmas {
        let g = diff.blur(s);
        loss += g.data.iter().map(|v| v * v).sum::<f64>() / n;
        let back = Field {
            data: g.data.iter().map(|v| 2.0 * v / n).collect(),
            ..g
        }
        .blur(s);
        for (o, b) in grad.data.iter_mut().zip(&back.data) {
            *o += b;
        }
    }
    (loss, grad)
}

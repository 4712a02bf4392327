//! The guidance term: what pulls the curve toward the subject. A [`Guidance`] returns its loss
//! and adds its gradient with respect to the curve samples; the optimizer does not care how.
//!
//! - [`EdgeChamfer`], the default: a symmetric chamfer to the target's edge map (attraction
//!   along the curve plus coverage of the edges), measured best on the CPU (method, section 10).
//! - [`RasterGuidance`]: any loss on pixels, through the soft rasterizer and its adjoint; with
//!   [`ToneMatch`] it is the multi-scale tone MSE, and a diffusion model's score distillation
//!   plugs in the same way (`PixelLoss`).

use glam::DVec2;

use super::field::Field;
use super::losses;
use super::raster::{Rendered, SoftRaster, tone_loss};
use super::rng::Rng;
use super::target::{Edge, Target};

/// The samples a guidance term sees at one step.
pub struct SampleView<'a> {
    pub positions: &'a [DVec2],
    /// Per-sample stroke radius (canvas px) of varying-width curves.
    pub widths: Option<&'a [f64]>,
    pub step: usize,
    pub steps: usize,
}

/// A guidance term's named, weighted loss values.
pub type Terms = Vec<(&'static str, f64)>;

/// A differentiable loss on curve samples.
pub trait Guidance {
    /// Returns the weighted loss terms and adds their gradients to `grad` (positions) and,
    /// when present, `grad_widths`.
    fn evaluate(
        &mut self,
        view: &SampleView,
        grad: &mut [DVec2],
        grad_widths: Option<&mut [f64]>,
    ) -> Terms;
}

/// Symmetric chamfer to an edge map.
pub struct EdgeChamfer {
    distance: Field,
    targets: Vec<(DVec2, f64)>,
    pub attraction: f64,
    pub coverage: f64,
}

/// Edge pixels sampled for the coverage term.
pub const COVERAGE_SAMPLES: usize = 1500;

impl EdgeChamfer {
    /// Samples `COVERAGE_SAMPLES` edge pixels with weights `|E|/K × (contour or interior
    /// weight)`.
    pub fn new(
        target: &Target,
        attraction: f64,
        coverage: f64,
        (contour_weight, interior_weight): (f64, f64),
        rng: &mut Rng,
    ) -> Self {
        let edges = target.edge_pixels();
        let k = COVERAGE_SAMPLES.min(edges.len());
        let base = edges.len() as f64 / k.max(1) as f64;
        // A partial Fisher–Yates shuffle picks k distinct pixels.
        let mut order: Vec<usize> = (0..edges.len()).collect();
        for i in 0..k {
            let j = i + rng.below(edges.len() - i);
            order.swap(i, j);
        }
        let targets = order[..k]
            .iter()
            .map(|&i| {
                let (p, kind) = edges[i];
                let w = if kind == Edge::Contour {
                    contour_weight
                } else {
                    interior_weight
                };
                (p, base * w)
            })
            .collect();
        EdgeChamfer {
            distance: target.edge_distance.clone(),
            targets,
            attraction,
            coverage,
        }
    }
}

impl Guidance for EdgeChamfer {
    fn evaluate(
        &mut self,
        view: &SampleView,
        grad: &mut [DVec2],
        _grad_widths: Option<&mut [f64]>,
    ) -> Terms {
        let att = losses::attraction(view.positions, &self.distance, self.attraction, grad);
        let cov = losses::coverage(view.positions, &self.targets, self.coverage, grad);
        vec![
            ("attraction", self.attraction * att),
            ("coverage", self.coverage * cov),
        ]
    }
}

/// A loss on the rendered ink image: returns the loss and `∂L/∂D`.
pub trait PixelLoss {
    fn name(&self) -> &'static str;
    fn loss(&mut self, ink: &Field, step: usize, steps: usize) -> (f64, Field);
}

/// Image-space guidance through the soft rasterizer.
pub struct RasterGuidance<L: PixelLoss> {
    pub raster: SoftRaster,
    pub loss: L,
    pub weight: f64,
    /// Stroke radius (canvas px) for constant-width curves.
    pub radius: f64,
    /// Whether the pixel gradient moves the samples, or only the widths (with the edge
    /// chamfer placing the line and the tone setting its width, a tone term on positions would
    /// fill the silhouette with a meander).
    pub move_samples: bool,
}

impl<L: PixelLoss> RasterGuidance<L> {
    pub fn render(&self, view: &SampleView) -> Rendered {
        self.raster.render(view.positions, view.widths, self.radius)
    }
}

impl<L: PixelLoss> Guidance for RasterGuidance<L> {
    fn evaluate(
        &mut self,
        view: &SampleView,
        grad: &mut [DVec2],
        grad_widths: Option<&mut [f64]>,
    ) -> Terms {
        let rendered = self.render(view);
        let (loss, mut d_ink) = self.loss.loss(&rendered.ink, view.step, view.steps);
        for v in &mut d_ink.data {
            *v *= self.weight;
        }
        let mut local = vec![DVec2::ZERO; grad.len()];
        self.raster.backward(
            &rendered,
            view.positions,
            view.widths,
            self.radius,
            &d_ink,
            &mut local,
            grad_widths,
        );
        if self.move_samples {
            for (g, l) in grad.iter_mut().zip(local) {
                *g += l;
            }
        }
        vec![(self.loss.name(), self.weight * loss)]
    }
}

/// Multi-scale tone match against the target's darkness inside the subject.
pub struct ToneMatch {
    target: Field,
    sigmas: Vec<f64>,
}

impl ToneMatch {
    /// The target's darkness at the raster's size, scaled so its mean equals `mean_ink`.
    pub fn new(target: &Target, raster: &SoftRaster, mean_ink: f64) -> Self {
        let n = raster.size;
        let z = target.gray.width as f64 / n as f64;
        let mut t = Field::new(n, n);
        for y in 0..n {
            for x in 0..n {
                let p = DVec2::new((x as f64 + 0.5) * z, (y as f64 + 0.5) * z);
                t.data[y * n + x] = 1.0 - target.gray.sample(p);
            }
        }
        let mean = t.data.iter().sum::<f64>() / t.data.len() as f64;
        if mean > 0.0 {
            for v in &mut t.data {
                *v = (*v * mean_ink / mean).min(1.0);
            }
        }
        ToneMatch {
            target: t,
            sigmas: vec![1.0, 2.0, 4.0, 8.0],
        }
    }
}

impl PixelLoss for ToneMatch {
    fn name(&self) -> &'static str {
        "tone"
    }

    fn loss(&mut self, ink: &Field, _step: usize, _steps: usize) -> (f64, Field) {
        tone_loss(ink, &self.target, &self.sigmas)
    }
}

/// Several guidance terms summed.
pub struct Combined(pub Vec<Box<dyn Guidance>>);

impl Guidance for Combined {
    fn evaluate(
        &mut self,
        view: &SampleView,
        grad: &mut [DVec2],
        mut grad_widths: Option<&mut [f64]>,
    ) -> Terms {
        let mut terms = Vec::new();
        for g in &mut self.0 {
            terms.extend(g.evaluate(view, grad, grad_widths.as_deref_mut()));
        }
        terms
    }
}

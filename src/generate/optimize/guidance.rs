//! The guidance term: what pulls the curve toward the subject. A [`Guidance`] returns its loss
//! and adds its gradient with respect to the curve samples; the optimizer does not care how.
//!
//! - [`EdgeChamfer`], the default: a symmetric chamfer to the target's edge map (attraction
//!   along the curve plus coverage of the edges), measured best on the CPU (method, section 10).
//! - [`RasterGuidance`]: any loss on pixels, through the soft rasterizer and its adjoint; with
//!   [`ToneMatch`] it is the multi-scale tone MSE, and a diffusion model's score distillation
//!   plugs in the same way (`PixelLoss`).

use glam::DVec2;

use crate::generate::edges::Edge;
use crate::generate::field::Field;
use crate::generate::optimize::losses;
use crate::generate::optimize::raster::{Rendered, SoftRaster, tone_loss};
use crate::generate::rng::Rng;
use crate::generate::target::Target;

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

    /// The size of each part's pull at the last evaluation: the root mean square over the
    /// samples of its position gradient. Only a [`Combined`] term has parts to compare; the
    /// numbers are what a user balances weights such as `--sds-weight` by.
    fn gradient_norms(&self) -> Terms {
        Vec::new()
    }
}

/// Symmetric chamfer to an edge map: the line is attracted to the nearest edge of the whole
/// map ([`Target::any_edge_distance`]), and the edges to draw — a route's choice — draw the
/// line to them (coverage).
pub struct EdgeChamfer {
    distance: Field,
    targets: Vec<(DVec2, f64)>,
    pub attraction: f64,
    pub coverage: f64,
}

/// Coverage weight of each kind of edge pixel.
#[derive(Debug, Clone, Copy)]
pub struct EdgeWeights {
    pub contour: f64,
    pub interior: f64,
    pub line: f64,
}

/// Edge pixels sampled for the coverage term.
pub const COVERAGE_SAMPLES: usize = 1500;

impl EdgeChamfer {
    /// Samples `COVERAGE_SAMPLES` edge pixels with weights `|E|/K × (the weight of the
    /// pixel's kind)`.
    pub fn new(
        target: &Target,
        attraction: f64,
        coverage: f64,
        weights: EdgeWeights,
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
                let w = match kind {
                    Edge::Contour => weights.contour,
                    Edge::Line => weights.line,
                    Edge::Interior | Edge::None => weights.interior,
                };
                (p, base * w)
            })
            .collect();
        EdgeChamfer {
            distance: target.any_edge_distance.clone(),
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
        self.raster.backward(
            &rendered,
            view.positions,
            view.widths,
            self.radius,
            &d_ink,
            grad,
            grad_widths,
        );
        vec![(self.loss.name(), self.weight * loss)]
    }
}

/// Multi-scale tone match against the target's darkness inside the subject.
pub struct ToneMatch {
    target: Field,
    sigmas: Vec<f64>,
}

impl ToneMatch {
    /// The target's darkness inside the subject at the raster's size.
    pub fn new(target: &Target, raster: &SoftRaster) -> Self {
        let n = raster.size;
        let z = target.gray.width as f64 / n as f64;
        let mut t = Field::new(n, n);
        for y in 0..n {
            for x in 0..n {
                let p = DVec2::new((x as f64 + 0.5) * z, (y as f64 + 0.5) * z);
                let (cx, cy) = (
                    (p.x as usize).min(target.gray.width - 1),
                    (p.y as usize).min(target.gray.height - 1),
                );
                let inside = target.mask[cy * target.gray.width + cx];
                t.data[y * n + x] = if inside {
                    1.0 - target.gray.sample(p)
                } else {
                    0.0
                };
            }
        }
        ToneMatch {
            target: t,
            sigmas: vec![4.0, 8.0],
        }
    }
}

impl PixelLoss for ToneMatch {
    fn name(&self) -> &'static str {
        "tone"
    }

    /// The target is rescaled each step to the ink the curve lays down now (the scale is held
    /// constant in the gradient), so the term moves ink from light to dark regions instead of
    /// asking for more of it everywhere.
    fn loss(&mut self, ink: &Field, _step: usize, _steps: usize) -> (f64, Field) {
        let have = ink.data.iter().sum::<f64>();
        let want = self.target.data.iter().sum::<f64>().max(1e-12);
        let scaled = Field {
            data: self.target.data.iter().map(|t| t * have / want).collect(),
            ..self.target.clone()
        };
        tone_loss(ink, &scaled, &self.sigmas)
    }
}

/// Stroke width that follows the image's tone: each sample's radius is pulled toward
/// `min + (max − min) · darkness` of the (blurred) image under it, so dark regions get thick
/// lines and light ones thin. Only the widths move; the line itself is placed by the other
/// terms. (A tone match through the rasterizer cannot do this with a line: the line's ink sits
/// on the line, the tone's ink spreads over the subject, and the widths all shrink.)
pub struct WidthFromTone {
    darkness: Field,
    pub range: (f64, f64),
    pub weight: f64,
}

impl WidthFromTone {
    pub fn new(target: &Target, range: (f64, f64), weight: f64) -> Self {
        let g = &target.gray;
        let dark = Field {
            data: g
                .data
                .iter()
                .zip(&target.mask)
                .map(|(v, &m)| if m { 1.0 - v } else { 0.0 })
                .collect(),
            ..g.clone()
        };
        WidthFromTone {
            darkness: dark.blur(4.0),
            range,
            weight,
        }
    }
}

impl Guidance for WidthFromTone {
    fn evaluate(
        &mut self,
        view: &SampleView,
        _grad: &mut [DVec2],
        grad_widths: Option<&mut [f64]>,
    ) -> Terms {
        let (Some(widths), Some(gw)) = (view.widths, grad_widths) else {
            return Vec::new();
        };
        let m = widths.len() as f64;
        let (lo, hi) = self.range;
        let mut loss = 0.0;
        for ((w, g), &p) in widths.iter().zip(gw.iter_mut()).zip(view.positions) {
            let want = lo + (hi - lo) * self.darkness.sample(p).clamp(0.0, 1.0);
            loss += (w - want) * (w - want) / m;
            *g += self.weight * 2.0 * (w - want) / m;
        }
        vec![("width", self.weight * loss)]
    }
}

/// Several guidance terms summed, each under a name, with the size of each one's pull measured
/// at every evaluation ([`Guidance::gradient_norms`]).
pub struct Combined {
    parts: Vec<(&'static str, Box<dyn Guidance>)>,
    norms: Terms,
}

impl Combined {
    pub fn new(parts: Vec<(&'static str, Box<dyn Guidance>)>) -> Self {
        Combined {
            parts,
            norms: Vec::new(),
        }
    }
}

impl Guidance for Combined {
    fn evaluate(
        &mut self,
        view: &SampleView,
        grad: &mut [DVec2],
        mut grad_widths: Option<&mut [f64]>,
    ) -> Terms {
        let mut terms = Vec::new();
        let mut part_grad = vec![DVec2::ZERO; grad.len()];
        self.norms.clear();
        for (name, part) in &mut self.parts {
            part_grad.fill(DVec2::ZERO);
            terms.extend(part.evaluate(view, &mut part_grad, grad_widths.as_deref_mut()));
            let squares: f64 = part_grad.iter().map(|g| g.length_squared()).sum();
            self.norms
                .push((*name, (squares / part_grad.len().max(1) as f64).sqrt()));
            for (g, p) in grad.iter_mut().zip(&part_grad) {
                *g += *p;
            }
        }
        terms
    }

    fn gradient_norms(&self) -> Terms {
        self.norms.clone()
    }
}

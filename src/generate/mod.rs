//! The generator: image or letter → one optimized URBS curve (method, sections 1–5 and 8–10).
//!
//! Four stages, in the order the data flows, each a folder that imports only the ones before
//! it and the shared leaves ([`canvas`], [`field`], [`imageops`], [`grid`], [`rng`]):
//!
//! 1. [`subject`] finds the subject's mask in the image (alpha, a flat border, the saliency
//!    model refined by GrabCut, the user's mask or box);
//! 2. [`edges`] finds its lines on the canvas; [`target`] joins the two (what the later stages
//!    aim at);
//! 3. [`route`] traces the edges into fragments ([`edges::graph`]), selects them by salience
//!    and routes one open line through them (or, `--init tour`, stipples and tours);
//! 4. [`optimize`] runs Adam on the curve under a guidance term plus the paper's regularizers,
//!    and the fit to a machine's limit.
//!
//! This module is the pipeline that calls them in turn and writes the drawing. How good a
//! drawing is, is the bench's to judge ([`crate::grade`]), not the generator's.

pub mod canvas;
pub mod edges;
pub mod field;
pub mod grid;
pub mod imageops;
pub mod letters;
pub mod optimize;
pub mod rng;
pub mod route;
pub mod subject;
pub mod target;

use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use glam::DVec2;
use serde_json::json;
use sha2::{Digest, Sha256};

use crate::curve::{CurveError, Urbs};
use crate::drawing::made_for::MadeFor;
use crate::drawing::{Drawing, Provenance};
use optimize::guidance::{
    Combined, EdgeChamfer, EdgeWeights, Guidance, RasterGuidance, ToneMatch, WidthFromTone,
};
use optimize::raster::SoftRaster;
use optimize::{DEFAULT_RADIUS_WEIGHT, OptimizeParams, RadiusLimit, StepReport};
use rng::Rng;
use subject::{SubjectChoice, SubjectMethod};
use target::{Target, TargetError};

/// Errors of the generator.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    #[error(transparent)]
    Target(#[from] TargetError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Curve(#[from] CurveError),
    #[error("{0}")]
    Parameter(String),
    /// The guidance could not be set up (a missing or mismatched model).
    #[error("{0}")]
    Guidance(String),
    /// The caller stopped the run (the studio's Cancel).
    #[error("cancelled")]
    Cancelled,
    /// The optimization left non-finite numbers in the curve; nothing is written.
    #[error("the optimization diverged (non-finite control points); try other settings")]
    Diverged,
}

/// What to draw.
#[derive(Debug, Clone)]
pub enum Source {
    Image(PathBuf),
    /// A letter (or short text) in a font file, or the bundled font.
    Text {
        text: String,
        font: Option<PathBuf>,
    },
}

/// How the curve's ends are chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ends {
    /// Wherever the tour's longest edge is cut.
    Free,
    /// Start and end exactly at these points (source image pixels), tripled and frozen.
    Fixed { start: DVec2, end: DVec2 },
    /// The paper's horizontal lead-in and lead-out at the subject's left and right, so motifs
    /// chain side by side.
    Horizontal,
}

/// How the initial curve is made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Init {
    /// One route through the salient edge fragments ([`route`]), the default.
    Route,
    /// The paper's stipple points joined by a short tour.
    Tour,
}

/// Which guidance pulls the curve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GuidanceKind {
    /// Symmetric chamfer to the edge map (the default).
    Edges,
    /// Multi-scale tone match through the soft rasterizer (fills silhouettes; for comparison).
    Tone,
    /// Score distillation from a diffusion model ([`GenerateParams::sds`]).
    #[cfg(feature = "sds")]
    Sds,
}

/// The diffusion model and prompt of [`GuidanceKind::Sds`].
#[cfg(feature = "sds")]
#[derive(Debug, Clone)]
pub struct SdsParams {
    /// Directory exported by `scripts/export_sds.py`.
    pub model: PathBuf,
    pub prompt: String,
    /// Classifier-free guidance scale `s` in `ε_c + s (ε_c − ε_u)`.
    pub scale: f64,
    /// Weight of the term's pixel gradient.
    pub weight: f64,
}

/// Every generator setting.
#[derive(Debug, Clone)]
pub struct GenerateParams {
    pub init: Init,
    /// How much of the image's edges the route draws, 0 (the outline and the strongest lines)
    /// to 1 (every fragment).
    pub detail: f64,
    /// Stipple points of the tour initialization.
    pub points: usize,
    pub seed: u64,
    pub ends: Ends,
    pub varying_width: bool,
    pub guidance: GuidanceKind,
    pub attraction: f64,
    pub coverage: f64,
    /// Coverage weight of interior edges (contour edges weigh 3); `None` picks 0.2 for images
    /// with an alpha channel (clip art with flat colour patches) and 1 otherwise.
    pub interior_weight: Option<f64>,
    /// Final λ_sparse; `None` picks [`PHOTO_SPARSITY`] for photos and `optimize.sparsity`
    /// (1000) for everything else.
    pub sparsity: Option<f64>,
    pub optimize: OptimizeParams,
    /// How the subject is found.
    pub subject: SubjectChoice,
    /// The machine and size the drawing is made for: its curvature limit joins the loss, and
    /// the drawing records it.
    pub made_for: Option<MadeFor>,
    #[cfg(feature = "sds")]
    pub sds: Option<SdsParams>,
}

impl Default for GenerateParams {
    fn default() -> Self {
        GenerateParams {
            init: Init::Route,
            detail: DEFAULT_DETAIL,
            points: 385,
            seed: 1,
            ends: Ends::Free,
            varying_width: false,
            guidance: GuidanceKind::Edges,
            attraction: 0.1,
            coverage: 0.05,
            interior_weight: None,
            sparsity: None,
            optimize: OptimizeParams {
                steps: ROUTE_STEPS,
                ..OptimizeParams::default()
            },
            subject: SubjectChoice::Auto,
            made_for: None,
            #[cfg(feature = "sds")]
            sds: None,
        }
    }
}

/// The default `--detail`.
pub const DEFAULT_DETAIL: f64 = 0.5;
/// Optimization steps after a route initialization: the route already lies on the edges, so
/// the optimizer only smooths and thins it.
pub const ROUTE_STEPS: usize = 400;
/// Optimization steps after a tour initialization (the paper's schedule, calibrated in
/// BENCHMARKS.md).
pub const TOUR_STEPS: usize = 1500;
/// Length (canvas px) of the straight horizontal lead-in and lead-out of `--horizontal-ends`.
pub const HORIZONTAL_LEAD: f64 = 12.0;
/// After the optimization, a control point goes where the curve without it stays this close
/// (canvas px) to the curve with it ([`crate::curve::simplify`]): the sparsity alone prunes
/// nothing after a route. On the 22 fixtures a median 0.37 of the route's points stay with
/// the same 15 drawings passing (0.52 at 0.25 px; BENCHMARKS.md).
pub const SIMPLIFY_TOLERANCE_PX: f64 = 0.5;
/// Passes of the removal (neighbours wait for the next pass); four are enough for the
/// fixtures, whose drawings change no more after them.
pub const SIMPLIFY_PASSES: usize = 4;

/// Final λ_sparse for photos. Their strokes are thin and scattered and hold the weights less
/// than a clip-art outline does: with a tour at the default 1000, chelsea.png kept 14–32 of
/// 385 points (seeds 1–4) and lost its eyes; at 300 it kept 64–101 and drew them.
pub const PHOTO_SPARSITY: f64 = 300.0;

impl GenerateParams {
    /// The optimizer's settings for a target, with the sparsity resolved.
    pub fn optimize_for(&self, target: &Target) -> OptimizeParams {
        OptimizeParams {
            sparsity: self.sparsity.unwrap_or(if target.is_photo() {
                PHOTO_SPARSITY
            } else {
                self.optimize.sparsity
            }),
            radius_limit: self.optimize.radius_limit.or_else(|| {
                self.made_for
                    .as_ref()
                    .filter(|m| m.min_radius_mm > 0.0)
                    .map(|m| RadiusLimit {
                        min_radius_mm: m.min_radius_mm,
                        width_mm: m.width_mm,
                        weight: DEFAULT_RADIUS_WEIGHT,
                    })
            }),
            ..self.optimize.clone()
        }
    }

    /// The paper's calligraphy settings for letters: a tour through 97 points, λ_sparse 1000
    /// (`sld generate --text` routes the letter's outline unless `--init tour` asks for this).
    pub fn calligraphy() -> Self {
        let mut p = GenerateParams {
            init: Init::Tour,
            points: 97,
            ..GenerateParams::default()
        };
        p.optimize.steps = TOUR_STEPS;
        p.optimize.sparsity = 1000.0;
        p
    }
}

/// The result: the drawing, the TSP initialization it started from, and the target.
pub struct Generated {
    pub drawing: Drawing,
    pub initial: Urbs,
    pub target: Target,
}

/// Stages before the optimization, for progress display.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Decoding the image and finding the subject and its edges.
    Target,
    /// Stippling and the tour.
    Initialize,
}

/// What the generator reports while it runs.
pub enum Event<'a> {
    Stage(Stage),
    Step(&'a StepReport, &'a Urbs),
}

/// Finds the target of `source`, with its name and content hash for provenance.
pub fn load_target(
    source: &Source,
    subject: &SubjectChoice,
) -> Result<(Target, String, String), GenerateError> {
    match source {
        Source::Image(path) => {
            let bytes = std::fs::read(path).map_err(|e| GenerateError::Io {
                path: path.clone(),
                source: e,
            })?;
            let target = Target::from_file(path, subject)?;
            let name = path.file_name().map_or_else(
                || path.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            );
            Ok((target, name, hex(&Sha256::digest(&bytes))))
        }
        Source::Text { text, font } => {
            let (bytes, font_name) = match font {
                Some(path) => (
                    std::fs::read(path).map_err(|e| GenerateError::Io {
                        path: path.clone(),
                        source: e,
                    })?,
                    path.display().to_string(),
                ),
                None => (
                    crate::font::DEFAULT_FONT.to_vec(),
                    "Liberation Serif".to_string(),
                ),
            };
            let image = letters::render_text(text, &bytes)?;
            let label = format!("text {text:?} in {font_name}");
            let target = Target::from_image(&image, Path::new(&label), subject)?;
            Ok((target, label, hex(&Sha256::digest(&bytes))))
        }
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The initial curve by `params.init`, honouring the end conditions. A route initialization
/// also narrows the target's edges to the fragments it chose, so the guidance pulls toward
/// what the route draws and nothing else.
pub fn initialize(
    target: &mut Target,
    params: &GenerateParams,
    length_share: f64,
    rng: &mut Rng,
) -> Result<Urbs, GenerateError> {
    match params.init {
        Init::Tour => initial_curve(target, params.points, params.ends, rng),
        Init::Route => route_curve(target, params.detail, params.ends, length_share),
    }
}

/// The route initialization: fragments chosen by `detail`, one route through them, its
/// points every [`route::ROUTE_SPACING`] px as control points, aiming at `length_share` of
/// the length goal ([`route::choose_and_plan`]).
pub fn route_curve(
    target: &mut Target,
    detail: f64,
    ends: Ends,
    length_share: f64,
) -> Result<Urbs, GenerateError> {
    let fragments = target.fragments();
    let lead = HORIZONTAL_LEAD;
    let route_ends = match ends {
        Ends::Free => route::RouteEnds::Free,
        Ends::Fixed { start, end } => route::RouteEnds::Fixed {
            start: target.frame.to_canvas(start),
            end: target.frame.to_canvas(end),
        },
        Ends::Horizontal => {
            let (lo, hi) = horizontal_span(target);
            let mid = 0.5 * (lo.y + hi.y);
            route::RouteEnds::Fixed {
                start: DVec2::new(lo.x - lead, mid),
                end: DVec2::new(hi.x + lead, mid),
            }
        }
    };
    let tsp_art = route::tsp_art_estimate(target);
    let (chosen, line) = route::choose_and_plan(
        target,
        &fragments,
        tsp_art,
        detail,
        route_ends,
        length_share,
    );
    if chosen.is_empty() {
        return Err(GenerateError::Parameter(
            "no edge fragment to draw at this --detail".into(),
        ));
    }
    target.keep_edges(chosen.iter().map(|&i| &fragments[i]));
    let mut points = crate::geom::resample(&line, route::ROUTE_SPACING);
    if let Some(&last) = line.last()
        && points.last().is_none_or(|p| p.distance(last) > 1e-9)
    {
        points.push(last);
    }
    let curve = match ends {
        Ends::Free => {
            while points.len() < crate::curve::MIN_POINTS {
                points.push(*points.last().expect("a route has points"));
            }
            Urbs::new(points)?
        }
        Ends::Fixed { .. } => Urbs::clamped(points)?,
        Ends::Horizontal => {
            let start = points[0] - DVec2::new(lead, 0.0);
            let end = points[points.len() - 1] + DVec2::new(lead, 0.0);
            Urbs::horizontal_ends(start, points[1..points.len() - 1].to_vec(), end, lead)?
        }
    };
    Ok(curve)
}

/// The subject's horizontal extent on the canvas (its mask's bounding box).
fn horizontal_span(target: &Target) -> (DVec2, DVec2) {
    let n = target.canvas.width as usize;
    let pts: Vec<DVec2> = (0..target.mask.len())
        .filter(|&i| target.mask[i])
        .map(|i| DVec2::new((i % n) as f64 + 0.5, (i / n) as f64 + 0.5))
        .collect();
    crate::curve::bounds_of(&pts)
}

/// The tour initialization: stipple points joined by a tour, honouring the end conditions.
pub fn initial_curve(
    target: &Target,
    points: usize,
    ends: Ends,
    rng: &mut Rng,
) -> Result<Urbs, GenerateError> {
    if points < 4 {
        return Err(GenerateError::Parameter(format!(
            "--points must be at least 4, got {points}"
        )));
    }
    let n = target.canvas.width as usize;
    let density = target.stipple_density();
    let mut pts = route::stipple::stipple(
        &density,
        n,
        n,
        points,
        route::stipple::LLOYD_ITERATIONS,
        rng,
    );
    let curve = match ends {
        Ends::Free => {
            let order = route::tour::open_path(&pts);
            Urbs::new(order.iter().map(|&i| pts[i]).collect())?
        }
        Ends::Fixed { start, end } => {
            pts.push(target.frame.to_canvas(start));
            pts.push(target.frame.to_canvas(end));
            let order = route::tour::path_between(&pts, pts.len() - 2, pts.len() - 1);
            Urbs::clamped(order.iter().map(|&i| pts[i]).collect())?
        }
        Ends::Horizontal => {
            let (lo, hi) = crate::curve::bounds_of(&pts);
            let mid = 0.5 * (lo.y + hi.y);
            let lead = HORIZONTAL_LEAD;
            let start = DVec2::new(lo.x - 2.0 * lead, mid);
            let end = DVec2::new(hi.x + 2.0 * lead, mid);
            // The tour runs from the inner ends of the lead-in to the lead-out.
            pts.push(start + DVec2::new(lead, 0.0));
            pts.push(end - DVec2::new(lead, 0.0));
            let order = route::tour::path_between(&pts, pts.len() - 2, pts.len() - 1);
            let interior = order[1..order.len() - 1].iter().map(|&i| pts[i]).collect();
            Urbs::horizontal_ends(start, interior, end, lead)?
        }
    };
    Ok(curve)
}

/// Builds the guidance for a target.
pub fn build_guidance(
    target: &Target,
    params: &GenerateParams,
    rng: &mut Rng,
) -> Result<Box<dyn Guidance>, GenerateError> {
    let interior = params.interior_weight.unwrap_or(match target.method {
        SubjectMethod::Alpha => 0.2,
        _ => 1.0,
    });
    // A photo's features are its strokes (its outline is a guess of the segmentation). Thin
    // and few, they need three times a clip-art contour's pull: with a tour at weight 3,
    // chelsea.png's line shrank to 34–41 of 385 points (one eye, a nose); at 9 it kept 64–82
    // (seeds 1–2) and drew both eyes.
    let weights = EdgeWeights {
        contour: 3.0,
        interior,
        line: if target.is_photo() { 9.0 } else { 3.0 },
    };
    // 128² keeps the image-space term to a few milliseconds a step.
    let raster = SoftRaster {
        size: 128,
        canvas: target.canvas.width as f64,
        sigma: 1.0,
    };
    let tone = RasterGuidance {
        raster,
        loss: ToneMatch::new(target, &raster),
        weight: 2000.0,
        radius: 1.0,
    };
    let chamfer = EdgeChamfer::new(target, params.attraction, params.coverage, weights, rng);
    Ok(match (params.guidance, params.varying_width) {
        (GuidanceKind::Edges, false) => Box::new(chamfer),
        // Width follows tone: the chamfer places the line, the tone sets its width.
        (GuidanceKind::Edges, true) => Box::new(Combined::new(vec![
            ("edges", Box::new(chamfer)),
            (
                "width",
                Box::new(WidthFromTone::new(target, (0.4, 2.5), 200.0)),
            ),
        ])),
        (GuidanceKind::Tone, _) => Box::new(tone),
        #[cfg(feature = "sds")]
        (GuidanceKind::Sds, _) => {
            let p = params.sds.as_ref().ok_or_else(|| {
                GenerateError::Parameter("SDS guidance needs --sds-model and --prompt".into())
            })?;
            let model = optimize::sds::TorchScriptModel::load(&p.model, &p.prompt)
                .map_err(|e| GenerateError::Guidance(e.to_string()))?;
            // The edge term keeps the line on the subject (the paper's depth ControlNet does
            // that there); the model adds what the prompt means.
            let sds = RasterGuidance {
                raster,
                loss: optimize::sds::Sds::new(model, p.scale, params.seed),
                weight: p.weight,
                radius: 1.0,
            };
            Box::new(Combined::new(vec![
                ("edges", Box::new(chamfer)),
                ("sds", Box::new(sds)),
            ]))
        }
    })
}

/// How much longer (share) than its route a curve made for a machine may come out before it
/// is drawn again to a shorter goal.
const MADE_LENGTH_SLACK: f64 = 0.02;

/// The initial curve (a route to `length_share` of its goal), the optimization, the knot
/// removal and the fit to a machine: the curve, the initial curve and the target, its edges
/// narrowed by the route.
fn draw(
    mut target: Target,
    params: &GenerateParams,
    length_share: f64,
    events: &mut impl FnMut(Event) -> ControlFlow<()>,
) -> Result<(Urbs, Urbs, Target), GenerateError> {
    let mut rng = Rng::new(params.seed);
    let mut curve = initialize(&mut target, params, length_share, &mut rng)?;
    if params.varying_width {
        curve = curve.with_uniform_widths(1.0)?;
    }
    let initial = curve.clone();
    let mut guidance = build_guidance(&target, params, &mut rng)?;
    let optimize = params.optimize_for(&target);
    let run = optimize::optimize(&mut curve, guidance.as_mut(), &optimize, |r, c| {
        events(Event::Step(r, c))
    });
    if run.is_break() {
        return Err(GenerateError::Cancelled);
    }
    crate::curve::simplify::remove_redundant(&mut curve, SIMPLIFY_TOLERANCE_PX, SIMPLIFY_PASSES);
    // Made for a machine: a last pass enforces its curvature limit, keeping the look.
    if let Some(limit) = optimize.radius_limit {
        let fitted = optimize::fit::fit(&mut curve, limit, optimize::fit::FIT_STEPS, |r, c| {
            events(Event::Step(r, c))
        });
        if fitted.is_break() {
            return Err(GenerateError::Cancelled);
        }
    }
    Ok((curve, initial, target))
}

/// Runs the whole pipeline; a `Break` from `events` cancels it.
pub fn generate(
    source: &Source,
    params: &GenerateParams,
    mut events: impl FnMut(Event) -> ControlFlow<()>,
) -> Result<Generated, GenerateError> {
    if events(Event::Stage(Stage::Target)).is_break() {
        return Err(GenerateError::Cancelled);
    }
    let (source_target, name, sha) = load_target(source, &params.subject)?;
    if events(Event::Stage(Stage::Initialize)).is_break() {
        return Err(GenerateError::Cancelled);
    }
    // Made for a machine, the curve it can make comes out longer than its route (a turn-back
    // becomes a loop of the machine's radius: a quarter for a cake made for the DIWire at
    // 150 mm), so it is drawn again to the share of the length goal that ends it at the goal:
    // the target is kept for that (the route narrows the edges of the one it draws on).
    let limited = params.optimize_for(&source_target).radius_limit.is_some();
    let kept = (limited && params.init == Init::Route).then(|| source_target.clone());
    let (mut curve, mut initial, mut target) = draw(source_target, params, 1.0, &mut events)?;
    let grown = curve.length() / initial.length().max(1e-9);
    if let Some(source_target) = kept
        && grown > 1.0 + MADE_LENGTH_SLACK
    {
        (curve, initial, target) = draw(source_target, params, 1.0 / grown, &mut events)?;
    }
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if !curve.points().iter().all(|p| p.is_finite())
        || !finite(curve.weights())
        || !curve.widths().is_none_or(finite)
    {
        return Err(GenerateError::Diverged);
    }
    let mut drawing = Drawing::new(curve, target.canvas);
    drawing.source = target.frame;
    drawing.provenance = Provenance {
        source: Some(name),
        source_sha256: Some(sha),
        parameters: parameter_record(params, &target),
        seed: Some(params.seed),
        sld_version: env!("CARGO_PKG_VERSION").to_string(),
    };
    drawing.made_for = params.made_for.clone();
    Ok(Generated {
        drawing,
        initial,
        target,
    })
}

fn parameter_record(p: &GenerateParams, target: &Target) -> BTreeMap<String, serde_json::Value> {
    let o = &p.optimize_for(target);
    let ends = match p.ends {
        Ends::Free => json!("free"),
        Ends::Fixed { start, end } => json!({"start": [start.x, start.y], "end": [end.x, end.y]}),
        Ends::Horizontal => json!("horizontal"),
    };
    let guidance = match p.guidance {
        GuidanceKind::Edges => "edges",
        GuidanceKind::Tone => "tone",
        #[cfg(feature = "sds")]
        GuidanceKind::Sds => "sds",
    };
    let init = match p.init {
        Init::Route => json!({"route": {"detail": p.detail}}),
        Init::Tour => json!({"tour": {"points": p.points}}),
    };
    let record = [
        ("init", init),
        ("ends", ends),
        ("varying_width", json!(p.varying_width)),
        ("guidance", json!(guidance)),
        ("attraction", json!(p.attraction)),
        ("coverage", json!(p.coverage)),
        ("interior_weight", json!(p.interior_weight)),
        ("subject", json!(target.method.name())),
        (
            "subject_box",
            match &p.subject {
                SubjectChoice::Within { region, .. } => {
                    json!([region.x, region.y, region.width, region.height])
                }
                _ => serde_json::Value::Null,
            },
        ),
        ("steps", json!(o.steps)),
        ("bending", json!(o.bending)),
        ("samples", json!(o.samples)),
        ("repulsion", json!(o.repulsion)),
        ("shortening", json!(o.shortening)),
        ("sparsity", json!(o.sparsity)),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v));
    #[cfg(feature = "sds")]
    let record = record.chain(p.sds.iter().map(|s| {
        (
            "sds".to_string(),
            json!({"prompt": s.prompt, "scale": s.scale, "weight": s.weight}),
        )
    }));
    record.collect()
}

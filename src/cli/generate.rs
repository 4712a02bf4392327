//! `sld generate IMAGE -o out.sld.json [--svg out.svg] [--preview out.png]`

use std::io::IsTerminal;
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context as _, bail};
use glam::DVec2;
use indicatif::{ProgressBar, ProgressStyle};
use sld::drawing::Drawing;
use sld::drawing::made_for::MadeFor;
use sld::drawing::preview::{self, PreviewOptions};
use sld::drawing::svg::{self, SvgOptions};
use sld::generate::subject::{Region, SubjectChoice};
use sld::generate::{self, Ends, Event, GenerateParams, GuidanceKind, Init, Source, Stage};
use sld::machine::radius::{RUNNING_STITCH_MM, Stitch};
use sld::machine::{Kind, Profile};
use sld::place::bends::tightest;

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum InitArg {
    /// One route through the salient edge fragments (default).
    Route,
    /// The paper's stipple points joined by a short tour.
    Tour,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum SubjectArg {
    /// The alpha channel, else a flat border's threshold, else the salient-object model
    /// refined by the colour model (default).
    Auto,
    /// The alpha channel.
    Alpha,
    /// A threshold on the distance to the border's colour.
    Border,
    /// GrabCut's colour model alone.
    Photo,
    /// The salient-object model (u2netp) refined by the colour model.
    Saliency,
}

/// `--subject-box X,Y,W,H`: four whole numbers of source pixels.
fn subject_box(text: &str) -> Result<Region, String> {
    let v: Vec<u32> = text
        .split(',')
        .map(|s| s.trim().parse::<u32>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("{text:?}: expected X,Y,W,H in whole pixels (0 or more)"))?;
    let [x, y, width, height] = v[..] else {
        return Err(format!(
            "{text:?}: expected four numbers X,Y,W,H, got {}",
            v.len()
        ));
    };
    Ok(Region {
        x,
        y,
        width,
        height,
    })
}

#[derive(Debug, Clone, Copy, PartialEq, clap::ValueEnum)]
pub enum StitchArg {
    Running,
    Bean,
    Satin,
}

impl StitchArg {
    fn name(self) -> &'static str {
        match self {
            StitchArg::Running => "running",
            StitchArg::Bean => "bean",
            StitchArg::Satin => "satin",
        }
    }
}

/// The machine, size and limit `--for PROFILE --width-mm W [--style]` ask for.
pub fn made_for(
    profile: &str,
    width_mm: f64,
    style: StitchArg,
    satin_width_mm: f64,
) -> anyhow::Result<MadeFor> {
    if !(width_mm > 0.0 && width_mm.is_finite()) {
        bail!("--width-mm must be a positive size in mm");
    }
    let profile = Profile::load(profile)?;
    let stitch = match style {
        StitchArg::Satin => Stitch::Satin {
            width_mm: satin_width_mm,
        },
        StitchArg::Running | StitchArg::Bean => Stitch::Running {
            stitch_mm: RUNNING_STITCH_MM,
        },
    };
    let embroidery = profile.kind == Kind::Embroidery;
    Ok(MadeFor::new(
        &profile,
        width_mm,
        stitch,
        embroidery.then(|| style.name().to_string()),
    ))
}

/// Prints where the drawing bends tightest at the size it was made for, against the limit.
pub fn report_tightest(drawing: &Drawing) {
    let Some(made) = &drawing.made_for else {
        return;
    };
    if let Some(t) = tightest(drawing, made.width_mm) {
        let verdict = if t.radius_mm >= made.min_radius_mm {
            "within"
        } else {
            "UNDER"
        };
        eprintln!(
            "for {} at {} mm: tightest bend {:.2} mm radius at {:.1} mm along the curve, {verdict} \
             the machine's {:.2} mm",
            made.profile, made.width_mm, t.radius_mm, t.at_mm, made.min_radius_mm
        );
    }
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum GuidanceArg {
    /// Symmetric chamfer to the image's edges (default).
    Edges,
    /// Multi-scale tone match through the soft rasterizer (fills shapes; for comparison).
    Tone,
    /// Score distillation from a diffusion model (--sds-model, --prompt).
    #[cfg(feature = "sds")]
    Sds,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The image to draw (PNG, JPEG, GIF, BMP; alpha is the subject's mask when present).
    #[arg(required_unless_present = "text")]
    image: Option<PathBuf>,
    /// Draw this letter (or short text) instead of an image (the paper's calligraphy mode).
    #[arg(long, conflicts_with = "image")]
    text: Option<String>,
    /// Font for --text (TrueType/OpenType); the bundled Liberation Serif by default.
    #[arg(long, requires = "text")]
    font: Option<PathBuf>,
    /// Where to write the drawing (`.sld.json`).
    #[arg(short, long)]
    output: PathBuf,
    /// Also write an SVG that overlays the source image.
    #[arg(long)]
    svg: Option<PathBuf>,
    /// Also write a PNG preview coloured from start to end.
    #[arg(long)]
    preview: Option<PathBuf>,
    /// How the initial curve is made: a route along the edges, or the paper's stipple tour.
    #[arg(long, value_enum, default_value = "route")]
    init: InitArg,
    /// How much of the image's edges to draw, 0 (the outline and the strongest lines) to 1
    /// (every edge fragment); route initialization only.
    #[arg(long, default_value_t = generate::DEFAULT_DETAIL)]
    detail: f64,
    /// How the subject is found.
    #[arg(long, value_enum, default_value = "auto", conflicts_with = "mask")]
    subject: SubjectArg,
    /// A mask you made (white = subject, the image's size) instead of finding the subject.
    #[arg(long, conflicts_with = "text")]
    mask: Option<PathBuf>,
    /// Where the subject is, in source pixels: the subject is the salient object inside this
    /// box (in a photo), or what --subject finds inside it.
    #[arg(long, value_name = "X,Y,W,H", value_parser = subject_box, conflicts_with = "text")]
    subject_box: Option<Region>,
    /// Weight of the bending energy ∫κ² ds (0 turns it off).
    #[arg(long)]
    bending: Option<f64>,
    /// Draw the subject's outline faintly in the --preview.
    #[arg(long, requires = "preview")]
    show_mask: bool,
    /// Make the drawing for this machine (a profile name or file): its smallest radius of
    /// curvature at --width-mm joins the optimization, and the drawing records both.
    #[arg(long = "for", value_name = "PROFILE", requires = "width_mm")]
    for_machine: Option<String>,
    /// The width the drawing will be made at, mm (with --for).
    #[arg(long, requires = "for_machine")]
    width_mm: Option<f64>,
    /// The stitch it will be sewn with (with --for an embroidery machine).
    #[arg(long, value_enum, default_value = "running", requires = "for_machine")]
    style: StitchArg,
    /// Satin width, mm (with --style satin).
    #[arg(long, default_value_t = 2.0, requires = "for_machine")]
    satin_width_mm: f64,
    /// Random seed: the same seed gives the same drawing.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Stipple points of --init tour (385; 97 with --text).
    #[arg(long)]
    points: Option<usize>,
    /// Optimization steps.
    #[arg(long)]
    steps: Option<usize>,
    /// Repulsion weight λ_rep (0.004): 0 gives cusps, more gives loops and detail.
    #[arg(long)]
    repulsion: Option<f64>,
    /// Shortening weight λ_short (0.1).
    #[arg(long)]
    shortening: Option<f64>,
    /// Final λ_sparse of the linear ramp (1000; 300 for photos).
    #[arg(long)]
    sparsity: Option<f64>,
    /// Guidance term.
    #[arg(long, value_enum, default_value = "edges")]
    guidance: GuidanceArg,
    /// Per-point stroke width, set by the image's tone (exported as a filled outline).
    #[arg(long)]
    varying_width: bool,
    /// Start and end exactly at X0,Y0 and X1,Y1 (source image pixels).
    #[arg(long, value_parser = super::numbers::<4>, value_name = "X0,Y0,X1,Y1")]
    fixed_ends: Option<[f64; 4]>,
    /// Horizontal lead-in at the left and lead-out at the right, so motifs chain.
    #[arg(long, conflicts_with = "fixed_ends")]
    horizontal_ends: bool,
    /// Text prompt for SDS (the model directory must have been exported with it).
    #[cfg(feature = "sds")]
    #[arg(long, requires = "sds_model")]
    prompt: Option<String>,
    /// Model directory exported by scripts/export_sds.py; implies --guidance sds.
    #[cfg(feature = "sds")]
    #[arg(long, requires = "prompt")]
    sds_model: Option<PathBuf>,
    /// Classifier-free guidance scale s in ε_c + s·(ε_c − ε_u) (99 ≙ the usual 100).
    #[cfg(feature = "sds")]
    #[arg(long, default_value_t = 99.0)]
    sds_scale: f64,
    /// Weight of the SDS pixel gradient (balance it by the pulls the run reports).
    #[cfg(feature = "sds")]
    #[arg(long, default_value_t = 100.0)]
    sds_weight: f64,
    /// Scales the edge term under SDS (0: the model alone places the line).
    #[cfg(feature = "sds")]
    #[arg(long, default_value_t = 1.0, requires = "sds_model")]
    edge_weight: f64,
}

impl Args {
    /// Where the drawing is written.
    pub fn output(&self) -> &std::path::Path {
        &self.output
    }
}

pub fn run(ctx: &super::Context, args: Args) -> anyhow::Result<()> {
    let show = !ctx.quiet && std::io::stderr().is_terminal();
    let bar = if show {
        ProgressBar::new(0)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg:60} [{bar:30}] {pos}/{len} {elapsed}<{eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    let started = Instant::now();
    let route = matches!(args.init, InitArg::Route);
    let mut pulls = Pulls::default();
    let result = write(&args, |event| {
        match event {
            Event::Stage(Stage::Target) => bar.set_message("finding the subject"),
            Event::Stage(Stage::Initialize) => bar.set_message(if route {
                "routing the line along the edges"
            } else {
                "stippling and tour"
            }),
            Event::Step(report, _) => {
                bar.set_length(report.steps as u64);
                if report.step % 10 == 0 || report.step + 1 == report.steps {
                    let terms: Vec<String> = report
                        .terms
                        .iter()
                        .map(|(n, v)| format!("{}={:.1}", &n[..3], v))
                        .collect();
                    bar.set_message(format!(
                        "{} pts {}{}",
                        report.points,
                        terms.join(" "),
                        Pulls::line(&report.gradients)
                    ));
                }
                pulls.add(&report.gradients);
                bar.set_position(report.step as u64 + 1);
            }
        }
        ControlFlow::Continue(())
    })?;
    bar.finish_and_clear();
    let elapsed = started.elapsed().as_secs_f64();
    if !ctx.quiet {
        let drawing = &result.drawing;
        report_tightest(drawing);
        let q = sld::grade::quality::measure(&drawing.curve, &result.target);
        eprintln!(
            "{}: {} steps, {} of {} control points kept, length {:.0} px ({:.1} diagonals), \
             edge distance {:.1}/{:.1} px, {:.1} s",
            args.output.display(),
            bar.length().unwrap_or(0),
            drawing.curve.len(),
            result.initial.len(),
            q.length_px,
            q.length_diagonals,
            q.curve_to_edges_px,
            q.edges_to_curve_px,
            elapsed
        );
        if let Some(summary) = pulls.summary() {
            eprintln!("{summary}");
        }
    }
    Ok(())
}

/// The guidance parts' gradient sizes over a run (see `Guidance::gradient_norms`), so that a
/// user can balance a combined guidance's weights (`--sds-weight` against the edge term).
#[derive(Default)]
struct Pulls {
    /// Each part's name and its sum over the steps (every step reports every part).
    sums: Vec<(&'static str, f64)>,
    steps: usize,
}

impl Pulls {
    fn add(&mut self, gradients: &[(&'static str, f64)]) {
        if gradients.is_empty() {
            return;
        }
        if self.sums.is_empty() {
            self.sums = gradients.iter().map(|&(name, _)| (name, 0.0)).collect();
        }
        for ((_, sum), (_, value)) in self.sums.iter_mut().zip(gradients) {
            *sum += value;
        }
        self.steps += 1;
    }

    /// The progress line's part: `|∇| edges 0.31 sds 0.052`.
    fn line(gradients: &[(&'static str, f64)]) -> String {
        if gradients.is_empty() {
            return String::new();
        }
        let parts: Vec<String> = gradients
            .iter()
            .map(|(n, v)| format!("{n} {v:.3}"))
            .collect();
        format!(" |∇| {}", parts.join(" "))
    }

    /// One line with each part's mean gradient size and each one's ratio to the first part.
    fn summary(&self) -> Option<String> {
        let steps = self.steps as f64;
        let (first, first_sum) = *self.sums.first()?;
        let parts: Vec<String> = self
            .sums
            .iter()
            .map(|&(name, sum)| {
                if name == first {
                    format!("{name} {:.4}", sum / steps)
                } else {
                    format!(
                        "{name} {:.4} ({:.3}× {first})",
                        sum / steps,
                        sum / first_sum
                    )
                }
            })
            .collect();
        Some(format!(
            "guidance gradient per sample (RMS, mean of {} steps): {}",
            self.steps,
            parts.join(", ")
        ))
    }
}

/// Generates as `args` say and writes every output they name (drawing, SVG, preview);
/// `events` hears each stage and step, and a `Break` from it cancels the run, writing nothing.
/// The studio runs this too, so its drawings are the command line's.
pub fn write(
    args: &Args,
    events: impl FnMut(Event) -> ControlFlow<()>,
) -> anyhow::Result<generate::Generated> {
    let (source, params) = params(args)?;
    let result = generate::generate(&source, &params, events)?;
    let drawing = &result.drawing;
    drawing.write(&args.output)?;
    if let Some(path) = &args.svg {
        svg::write_svg(drawing, path, &SvgOptions::default())?;
    }
    if let Some(path) = &args.preview {
        let options = PreviewOptions {
            size_px: 1024,
            gradient: true,
            mask: args.show_mask.then(|| result.target.mask.clone()),
            ..PreviewOptions::default()
        };
        preview::write_png(drawing, path, &options)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(result)
}

/// What to draw and how, from the arguments.
fn params(args: &Args) -> anyhow::Result<(Source, GenerateParams)> {
    let source = match (&args.image, &args.text) {
        (_, Some(text)) => Source::Text {
            text: text.clone(),
            font: args.font.clone(),
        },
        (Some(path), None) => Source::Image(path.clone()),
        (None, None) => bail!("give an IMAGE or --text"),
    };
    let mut params = if args.text.is_some() {
        GenerateParams::calligraphy()
    } else {
        GenerateParams::default()
    };
    params.seed = args.seed;
    if let (Some(machine), Some(width)) = (&args.for_machine, args.width_mm) {
        params.made_for = Some(made_for(machine, width, args.style, args.satin_width_mm)?);
    }
    if !(0.0..=1.0).contains(&args.detail) {
        bail!("--detail must be between 0 and 1, got {}", args.detail);
    }
    params.detail = args.detail;
    params.init = match args.init {
        InitArg::Route => Init::Route,
        InitArg::Tour => Init::Tour,
    };
    params.optimize.steps = match params.init {
        Init::Route => generate::ROUTE_STEPS,
        Init::Tour => generate::TOUR_STEPS,
    };
    let choice = match (&args.mask, args.subject) {
        (Some(path), _) => SubjectChoice::Mask(path.clone()),
        (None, SubjectArg::Auto) => SubjectChoice::Auto,
        (None, SubjectArg::Alpha) => SubjectChoice::Alpha,
        (None, SubjectArg::Border) => SubjectChoice::Border,
        (None, SubjectArg::Photo) => SubjectChoice::Photo,
        (None, SubjectArg::Saliency) => SubjectChoice::Saliency,
    };
    params.subject = match args.subject_box {
        Some(region) => SubjectChoice::Within {
            region,
            inner: Box::new(choice),
        },
        None => choice,
    };
    if let Some(p) = args.points {
        params.points = p;
    }
    let o = &mut params.optimize;
    if let Some(s) = args.steps {
        o.steps = s;
    }
    if let Some(v) = args.repulsion {
        o.repulsion = v;
    }
    if let Some(v) = args.shortening {
        o.shortening = v;
    }
    if let Some(v) = args.bending {
        o.bending = v;
    }
    if args.sparsity.is_some() {
        params.sparsity = args.sparsity;
    }
    params.varying_width = args.varying_width;
    params.guidance = match args.guidance {
        GuidanceArg::Edges => GuidanceKind::Edges,
        GuidanceArg::Tone => GuidanceKind::Tone,
        #[cfg(feature = "sds")]
        GuidanceArg::Sds => GuidanceKind::Sds,
    };
    #[cfg(feature = "sds")]
    if let (Some(model), Some(prompt)) = (&args.sds_model, &args.prompt) {
        params.guidance = GuidanceKind::Sds;
        params.sds = Some(generate::SdsParams {
            model: model.clone(),
            prompt: prompt.clone(),
            scale: args.sds_scale,
            weight: args.sds_weight,
        });
        params.attraction *= args.edge_weight;
        params.coverage *= args.edge_weight;
    }
    params.ends = match (&args.fixed_ends, args.horizontal_ends) {
        (Some(v), _) => Ends::Fixed {
            start: DVec2::new(v[0], v[1]),
            end: DVec2::new(v[2], v[3]),
        },
        (None, true) => Ends::Horizontal,
        (None, false) => Ends::Free,
    };
    Ok((source, params))
}

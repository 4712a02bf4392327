//! `sld bench`: the measurements behind BENCHMARKS.md, printed as Markdown tables.

use std::ops::ControlFlow;
use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use glam::DVec2;
use sld::generate::route::tour;
use sld::generate::{self, GenerateParams, Source, rng::Rng};

#[derive(Debug, clap::Subcommand)]
pub enum Bench {
    /// Default `sld generate` runs graded against TSP art in the subject's frame (see
    /// `sld::grade`): wall time, precision, recall, length, overdraw, outside,
    /// turning, and the verdict.
    Generate {
        /// Images to draw (each with an alpha channel or a mask at `masks/NAME.png` beside it).
        #[arg(required = true)]
        images: Vec<PathBuf>,
        /// Also write a contact sheet: every drawing over its faded image, with its verdict.
        #[arg(long)]
        sheet: Option<PathBuf>,
        /// Also draw each image mirrored and at 70 % of its size (its mask likewise): how
        /// much a verdict owes to the exact picture, a stand-in for images never seen.
        #[arg(long)]
        variants: bool,
        #[command(flatten)]
        knobs: GenerateKnobs,
    },
    /// Photo segmentation against the checked masks (`masks/NAME.png`): the method, its time,
    /// and the intersection over union with the mask, as is and for the image flipped, at 70 %
    /// of its size, and cropped to its middle 90 % (how much the choice of labelling depends on
    /// the framing). Images with an alpha channel are skipped: it is their subject.
    Subject {
        #[arg(required = true)]
        images: Vec<PathBuf>,
    },
    /// The route initialization's parts, timed apart on each image at the default detail: the
    /// target (subject and edges), tracing the edge fragments, the TSP-art estimate that sets
    /// the route's length goal against the real TSP-art tour the grader runs, and choosing the
    /// fragments and routing the line through them (`route::choose_and_plan`).
    Route {
        #[arg(required = true)]
        images: Vec<PathBuf>,
    },
    /// Estimator throughput: parse and plan a synthetic job of short moves.
    Estimate {
        /// Lines of G-code.
        #[arg(long, default_value_t = 1_000_000)]
        lines: usize,
    },
    /// Bézier fitting of drawings: segments and time for each fitter.
    Fit {
        /// Drawings (`.sld.json`).
        #[arg(required = true)]
        drawings: Vec<PathBuf>,
    },
    /// Streaming throughput through the simulated controller at a throttled baud rate:
    /// character counting and send-response against the link's line-rate bound.
    Stream {
        /// Lines of G-code.
        #[arg(long, default_value_t = 5_000)]
        lines: usize,
        /// Link speed the simulator delivers bytes at.
        #[arg(long, default_value_t = 115_200)]
        baud: u32,
    },
    /// Embroidery: stitches and estimated time of drawings in each style on a Brother PE800,
    /// and DST/PES writer speed.
    Stitches {
        /// Drawings (`.sld.json`).
        #[arg(required = true)]
        drawings: Vec<PathBuf>,
        /// Design width, mm.
        #[arg(long, default_value_t = 100.0)]
        width_mm: f64,
    },
    /// What one SDS step costs with an exported model (`scripts/export_sds.py`): the whole
    /// step (encode, noise, the UNet on the batch of 2, the backward pass through the encoder)
    /// and the UNet's forward pass alone, on this machine's CPU.
    #[cfg(feature = "sds")]
    Sds {
        /// The exported model directory.
        #[arg(long)]
        sds_model: PathBuf,
        /// The prompt it was exported for.
        #[arg(long)]
        prompt: String,
        /// Steps to time.
        #[arg(long, default_value_t = 5)]
        steps: usize,
    },
    /// Tour length on random uniform instances, against LKH (PyPI `elkai`) when installed.
    Tour {
        /// Instance sizes.
        #[arg(long, value_delimiter = ',', default_value = "385,1000,10000")]
        sizes: Vec<usize>,
    },
}

/// Generator settings to calibrate (each defaults to `sld generate`'s).
#[derive(Debug, Clone, clap::Args)]
pub struct GenerateKnobs {
    #[arg(long)]
    detail: Option<f64>,
    #[arg(long)]
    steps: Option<usize>,
    #[arg(long)]
    shortening: Option<f64>,
    #[arg(long)]
    bending: Option<f64>,
    /// Another seed than `sld generate`'s default, to see how much a verdict owes to one run.
    #[arg(long)]
    seed: Option<u64>,
    /// Diagnostic: give the generator the grading subject as its `--mask` (what the line would
    /// score with a perfect segmentation; not a verdict on the generator).
    #[arg(long)]
    ideal_subject: bool,
    /// Draw for this machine (as `sld generate --for`), at --width-mm.
    #[arg(long = "for", value_name = "PROFILE", requires = "width_mm")]
    for_machine: Option<String>,
    #[arg(long, requires = "for_machine")]
    width_mm: Option<f64>,
    /// The stitch it will be sewn with (with --for an embroidery machine), as `sld generate`.
    #[arg(long, value_enum, default_value = "running", requires = "for_machine")]
    style: super::generate::StitchArg,
    /// Satin width, mm (with --style satin).
    #[arg(long, default_value_t = 2.0, requires = "for_machine")]
    satin_width_mm: f64,
}

impl GenerateKnobs {
    fn params(&self, image: &std::path::Path) -> anyhow::Result<GenerateParams> {
        let mut p = GenerateParams::default();
        if let (Some(machine), Some(width)) = (&self.for_machine, self.width_mm) {
            p.made_for = Some(super::generate::made_for(
                machine,
                width,
                self.style,
                self.satin_width_mm,
            )?);
        }
        if let Some(d) = self.detail {
            p.detail = d;
        }
        if let Some(s) = self.steps {
            p.optimize.steps = s;
        }
        if let Some(s) = self.shortening {
            p.optimize.shortening = s;
        }
        if let Some(b) = self.bending {
            p.optimize.bending = b;
        }
        if let Some(seed) = self.seed {
            p.seed = seed;
        }
        let mask = sld::grade::mask_path(image);
        if self.ideal_subject && mask.exists() {
            p.subject = sld::generate::subject::SubjectChoice::Mask(mask);
        }
        Ok(p)
    }
}

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    bench: Bench,
}

pub fn run(_ctx: &super::Context, args: Args) -> anyhow::Result<()> {
    match args.bench {
        Bench::Generate {
            images,
            sheet,
            variants,
            knobs,
        } => bench_generate(&images, sheet.as_deref(), variants, &knobs),
        Bench::Subject { images } => bench_subject(&images),
        Bench::Route { images } => bench_route(&images),
        Bench::Tour { sizes } => bench_tour(&sizes),
        Bench::Fit { drawings } => bench_fit(&drawings),
        Bench::Estimate { lines } => bench_estimate(lines),
        Bench::Stream { lines, baud } => bench_stream(lines, baud),
        Bench::Stitches { drawings, width_mm } => bench_stitches(&drawings, width_mm),
        #[cfg(feature = "sds")]
        Bench::Sds {
            sds_model,
            prompt,
            steps,
        } => bench_sds(&sds_model, &prompt, steps),
    }
}

#[cfg(feature = "sds")]
fn bench_sds(dir: &std::path::Path, prompt: &str, steps: usize) -> anyhow::Result<()> {
    use sld::generate::field::Field;
    use sld::generate::optimize::guidance::PixelLoss;
    use sld::generate::optimize::sds::{DiffusionModel, Sds, TorchScriptModel};
    anyhow::ensure!(steps > 0, "--steps must be at least 1");
    let started = Instant::now();
    let model = TorchScriptModel::load(dir, prompt)?;
    let load = started.elapsed().as_secs_f64();
    // A ring of ink on the generator's 128² raster, the image every step encodes.
    let n = 128;
    let mut ink = Field::new(n, n);
    for (i, v) in ink.data.iter_mut().enumerate() {
        let p = DVec2::new((i % n) as f64, (i / n) as f64);
        let d = p.distance(DVec2::splat(n as f64 / 2.0)) - n as f64 / 3.0;
        *v = (-d * d / 2.0).exp();
    }
    let latents = tch::no_grad(|| {
        model.encode(&tch::Tensor::zeros(
            [1, 3, n as i64, n as i64],
            tch::kind::FLOAT_CPU,
        ))
    });
    let mut sds = Sds::new(model, 99.0, 1);
    let mut step_secs = Vec::new();
    let mut unet_secs = Vec::new();
    let both = tch::Tensor::cat(&[&latents, &latents], 0);
    for step in 0..steps {
        let t = Instant::now();
        let (value, _) = sds.loss(&ink, step, steps);
        step_secs.push(t.elapsed().as_secs_f64());
        anyhow::ensure!(value.is_finite(), "step {step}: the SDS value is {value}");
        let t = Instant::now();
        let _noise = tch::no_grad(|| sds.model.predict_noise(&both, 500));
        unet_secs.push(t.elapsed().as_secs_f64());
    }
    let step_median = sort_for_median(&mut step_secs);
    let unet_median = sort_for_median(&mut unet_secs);
    println!(
        "| model | latents | load (s) | SDS step, median (s) | min–max (s) | UNet forward, batch 2 (s) | threads |"
    );
    println!("|---|---|---|---|---|---|---|");
    println!(
        "| {} | {:?} | {load:.1} | {:.2} | {:.2}–{:.2} | {:.2} | {} |",
        dir.file_name().unwrap_or_default().to_string_lossy(),
        latents.size(),
        step_median,
        step_secs[0],
        step_secs[steps - 1],
        unet_median,
        tch::get_num_threads()
    );
    Ok(())
}

/// Sorts `values` (so a caller can read the least and the most) and returns the median — the
/// upper one of an even count, 0 for none.
fn sort_for_median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values.get(values.len() / 2).copied().unwrap_or(0.0)
}

fn bench_subject(images: &[PathBuf]) -> anyhow::Result<()> {
    use image::imageops::crop_imm;
    use sld::generate::subject::{SubjectChoice, SubjectMethod, alpha_mask, subject_mask};
    use sld::grade::{grading_subject, mask_iou};
    println!(
        "| image | method | time (s) | of which the model (s) | IoU | flipped | 70 % size | \
         middle 90 % |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let mut ious = Vec::new();
    for path in images {
        let (image, truth) = grading_subject(path)?;
        if alpha_mask(&image).is_some() {
            continue;
        }
        let segment = |image: &image::RgbaImage| {
            subject_mask(image, &SubjectChoice::Auto)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
        };
        let iou = |image: &image::RgbaImage, truth: &image::GrayImage| -> anyhow::Result<f64> {
            Ok(mask_iou(&segment(image)?.0, truth))
        };
        let started = Instant::now();
        let (mask, method, _) = segment(&image)?;
        let secs = started.elapsed().as_secs_f64();
        // The model's share, timed on its own (the same passes the subject made).
        let model = if method == SubjectMethod::Saliency {
            let started = Instant::now();
            sld::generate::subject::saliency::saliency(&image)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            format!("{:.2}", started.elapsed().as_secs_f64())
        } else {
            "–".to_string()
        };
        let plain = mask_iou(&mask, &truth);
        let changed = |v: Variant| iou(&v.apply(&image), &v.apply(&truth));
        let (flipped, smaller) = (changed(Variant::Mirrored)?, changed(Variant::Smaller)?);
        let (w, h) = image.dimensions();
        let (x, y, cw, ch) = (w / 20, h / 20, w * 9 / 10, h * 9 / 10);
        let cropped = iou(
            &crop_imm(&image, x, y, cw, ch).to_image(),
            &crop_imm(&truth, x, y, cw, ch).to_image(),
        )?;
        println!(
            "| {} | {} | {secs:.2} | {model} | {plain:.2} | {flipped:.2} | {smaller:.2} | \
             {cropped:.2} |",
            path.file_name().unwrap_or_default().to_string_lossy(),
            method.name(),
        );
        ious.extend([plain, flipped, smaller, cropped]);
    }
    anyhow::ensure!(
        !ious.is_empty(),
        "no image without an alpha channel was given"
    );
    let good = ious.iter().filter(|&&v| v >= 0.8).count();
    println!(
        "\nmean IoU {:.2} over {} segmentations, lowest {:.2}; {good} at 0.8 or more",
        ious.iter().sum::<f64>() / ious.len() as f64,
        ious.len(),
        ious.iter().copied().fold(f64::INFINITY, f64::min),
    );
    Ok(())
}

fn bench_generate(
    images: &[PathBuf],
    sheet: Option<&std::path::Path>,
    variants: bool,
    knobs: &GenerateKnobs,
) -> anyhow::Result<()> {
    println!(
        "| image | subject | time (s) | precision px (TSP art) | recall px (TSP art) | \
         length diag. (TSP art) | overdraw | outside | turning/diag. | points kept (initial) | \
         key features drawn | verdict |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let scratch = tempfile::tempdir()?;
    let kinds: &[Variant] = if variants {
        &[Variant::Original, Variant::Mirrored, Variant::Smaller]
    } else {
        &[Variant::Original]
    };
    let mut tallies = Vec::new();
    let (mut times, mut kept) = (Vec::new(), Vec::new());
    let (mut drawn, mut marked) = (0, 0);
    let mut tiles = Vec::new();
    for &kind in kinds {
        let mut tally = Tally::default();
        for image in images {
            let path = kind.write(image, scratch.path())?;
            let row = grade_drawing(&path, &kind.label(image), knobs, sheet.is_some())?;
            if kind == Variant::Original {
                times.push(row.secs);
                kept.push(row.kept);
                drawn += row.features.0;
                marked += row.features.1;
            }
            tally.add(row.pass, row.clip_art);
            tiles.extend(row.tile);
        }
        tallies.push((kind, tally));
    }
    let (_, originals) = tallies[0];
    println!(
        "\n{} of {} pass ({} of {} clip art); {drawn} of {marked} key features drawn; median time \
         {:.1} s; median share of the initial points kept {:.2}",
        originals.passed,
        originals.images,
        originals.clip_art_passed,
        originals.clip_art,
        sort_for_median(&mut times),
        sort_for_median(&mut kept)
    );
    for (kind, t) in &tallies[1..] {
        println!(
            "{}: {} of {} pass ({} of {} clip art)",
            kind.name(),
            t.passed,
            t.images,
            t.clip_art_passed,
            t.clip_art
        );
    }
    if let Some(path) = sheet {
        sld::drawing::sheet::write_png(&tiles, 360, 5, path)?;
        println!("contact sheet: {}", path.display());
    }
    Ok(())
}

/// A bench image as given, or changed the way a new picture of the same subject might be.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Variant {
    Original,
    Mirrored,
    /// At 70 % of the size.
    Smaller,
}

impl Variant {
    fn name(self) -> &'static str {
        match self {
            Variant::Original => "as given",
            Variant::Mirrored => "mirrored",
            Variant::Smaller => "at 70 %",
        }
    }

    fn label(self, image: &std::path::Path) -> String {
        let name = image.file_name().unwrap_or_default().to_string_lossy();
        match self {
            Variant::Original => name.into_owned(),
            _ => format!("{name} ({})", self.name()),
        }
    }

    fn apply<P: image::Pixel + 'static>(
        self,
        image: &image::ImageBuffer<P, Vec<P::Subpixel>>,
    ) -> image::ImageBuffer<P, Vec<P::Subpixel>> {
        use image::imageops::{FilterType, flip_horizontal, resize};
        match self {
            Variant::Original => image.clone(),
            Variant::Mirrored => flip_horizontal(image),
            Variant::Smaller => {
                let (w, h) = image.dimensions();
                resize(image, w * 7 / 10, h * 7 / 10, FilterType::Triangle)
            }
        }
    }

    /// The image to draw: `image` itself, or this variant of it written under `dir` as PNG,
    /// with its checked mask (if it has one) changed alike under `dir/masks` and its key
    /// features under `dir/features`.
    fn write(self, image: &std::path::Path, dir: &std::path::Path) -> anyhow::Result<PathBuf> {
        use sld::grade::features::{mapped, read_features, write_features};
        use sld::grade::mask_path;
        if self == Variant::Original {
            return Ok(image.to_path_buf());
        }
        let stem = image.file_stem().unwrap_or_default().to_string_lossy();
        let name = format!("{stem}-{self:?}.png").to_lowercase();
        let out = dir.join(&name);
        let decoded =
            image::open(image).map_err(|e| anyhow::anyhow!("{}: {e}", image.display()))?;
        self.apply(&decoded.to_rgba8()).save(&out)?;
        let mask = mask_path(image);
        if mask.exists() {
            let m = image::open(&mask).map_err(|e| anyhow::anyhow!("{}: {e}", mask.display()))?;
            let target = mask_path(&out);
            std::fs::create_dir_all(target.parent().unwrap_or(dir))?;
            self.apply(&m.to_luma8()).save(&target)?;
        }
        if let Some(features) = read_features(image)? {
            let width = f64::from(decoded.width());
            let moved = mapped(&features, |p| match self {
                Variant::Original => p,
                Variant::Mirrored => DVec2::new(width - p.x, p.y),
                Variant::Smaller => p * 0.7,
            });
            write_features(&out, &moved)?;
        }
        Ok(out)
    }
}

/// Pass counts of one kind of bench image.
#[derive(Debug, Clone, Copy, Default)]
struct Tally {
    images: usize,
    passed: usize,
    clip_art: usize,
    clip_art_passed: usize,
}

impl Tally {
    fn add(&mut self, pass: bool, clip_art: bool) {
        self.images += 1;
        self.passed += usize::from(pass);
        self.clip_art += usize::from(clip_art);
        self.clip_art_passed += usize::from(clip_art && pass);
    }
}

/// One graded drawing: its verdict, its wall time, the share of its initial control points
/// the optimizer kept, and its contact-sheet tile.
struct Graded {
    pass: bool,
    clip_art: bool,
    /// Key features drawn, of those marked.
    features: (usize, usize),
    secs: f64,
    kept: f64,
    tile: Option<sld::drawing::sheet::Tile>,
}

/// Draws `image` with `knobs`, grades it against TSP art and prints its table row.
fn grade_drawing(
    image: &std::path::Path,
    name: &str,
    knobs: &GenerateKnobs,
    with_tile: bool,
) -> anyhow::Result<Graded> {
    use sld::drawing::sheet::Tile;
    use sld::grade::features::read_features;
    use sld::grade::{Grader, failures};
    let grader = Grader::open(image)?;
    let features = read_features(image)?.unwrap_or_default();
    let tsp_line = grader.tsp_art(1);
    let tsp = grader.grade(&tsp_line);
    let params = knobs.params(image)?;
    let started = Instant::now();
    let g = generate::generate(&Source::Image(image.to_path_buf()), &params, |_| {
        ControlFlow::Continue(())
    })?;
    let secs = started.elapsed().as_secs_f64();
    let line = grader.frame_line(&g.drawing);
    // Made for a machine: graded against the subject as it can make it (`sld::grade::machine`),
    // its smallest radius scaled as the export scales the line (its width to the width asked).
    let grader = match &g.drawing.made_for {
        Some(m) => {
            let (lo, hi) = sld::curve::bounds_of(&line);
            grader.made_for(m.min_radius_mm * (hi.x - lo.x) / m.width_mm)
        }
        None => grader,
    };
    let d = grader.grade(&line);
    let feature_grades = grader.grade_features(&features, &line);
    let failed = failures(&d, &tsp, &feature_grades);
    let pass = failed.is_empty();
    let missed: Vec<String> = feature_grades
        .iter()
        .filter(|f| !f.drawn())
        .map(|f| format!("{} {:.0} %", f.name, 100.0 * f.share))
        .collect();
    let drawn = feature_grades.len() - missed.len();
    let features_cell = if features.is_empty() {
        "none marked".to_string()
    } else if missed.is_empty() {
        format!("{drawn}/{}", features.len())
    } else {
        format!("{drawn}/{} (not: {})", features.len(), missed.join(", "))
    };
    let verdict = if pass {
        "PASS".to_string()
    } else {
        format!("fail: {}", failed.join(", "))
    };
    println!(
        "| {name} | {} | {secs:.1} | {:.1} ({:.1}) | {:.1} ({:.1}) | {:.2} ({:.2}) | {:.3} | \
         {:.3} | {:.1} | {} ({}) | {features_cell} | {verdict} |",
        g.target.method.name(),
        d.precision_px,
        tsp.precision_px,
        d.recall_px,
        tsp.recall_px,
        d.length_diagonals,
        tsp.length_diagonals,
        d.overdraw,
        d.outside,
        d.turning_per_diagonal,
        g.drawing.curve.len(),
        g.initial.len(),
    );
    let tile = with_tile.then(|| Tile {
        background: grader.frame_image(),
        marks: Some(grader.edge_image(&line, [80, 160, 255, 110], [255, 40, 0, 200])),
        // The key features under the line: green where drawn, red where not.
        lines: features
            .iter()
            .zip(&feature_grades)
            .map(|(f, g)| {
                let colour = if g.drawn() {
                    tiny_skia::Color::from_rgba8(0, 170, 60, 200)
                } else {
                    tiny_skia::Color::from_rgba8(230, 0, 0, 220)
                };
                (grader.feature_in_frame(f), colour)
            })
            .chain([(line, tiny_skia::Color::BLACK)])
            .collect(),
        title: format!("{name}  {}", if pass { "PASS" } else { "FAIL" }),
        detail: format!(
            "prec {:.1} rec {:.1} len {:.2}/{:.2} out {:.2} turn {:.0}{}",
            d.precision_px,
            d.recall_px,
            d.length_diagonals,
            d.length_bar(&tsp),
            d.outside,
            d.turning_per_diagonal,
            if pass {
                String::new()
            } else {
                format!(" ({})", failed.join(", "))
            }
        ),
        pass,
    });
    Ok(Graded {
        pass,
        clip_art: !g.target.is_photo(),
        features: (drawn, feature_grades.len()),
        secs,
        kept: g.drawing.curve.len() as f64 / g.initial.len().max(1) as f64,
        tile,
    })
}

fn bench_route(images: &[PathBuf]) -> anyhow::Result<()> {
    use generate::route;
    let params = GenerateParams::default();
    println!(
        "| image | subject and lines (ms) | fragments | chosen | drawn length (goal) px | trace \
         (ms) | TSP art: estimate px (ms) | TSP art: tour px (ms) | estimate / tour | choose and \
         route (ms) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let (mut times, mut ratios) = (Vec::new(), Vec::new());
    for image in images {
        let started = Instant::now();
        let (target, name, _) =
            generate::load_target(&Source::Image(image.clone()), &params.subject)?;
        let load_ms = started.elapsed().as_secs_f64() * 1e3;
        let started = Instant::now();
        let fragments = target.fragments();
        let trace_ms = started.elapsed().as_secs_f64() * 1e3;
        let started = Instant::now();
        let goal = route::tsp_art_estimate(&target);
        let goal_ms = started.elapsed().as_secs_f64() * 1e3;
        let started = Instant::now();
        let tsp_art = route::tsp_art_length(&target);
        let tsp_ms = started.elapsed().as_secs_f64() * 1e3;
        let ratio = goal / tsp_art;
        ratios.push(ratio);
        let started = Instant::now();
        let (chosen, line) = route::choose_and_plan(
            &target,
            &fragments,
            goal,
            params.detail,
            route::RouteEnds::Free,
            1.0,
        );
        let route_ms = started.elapsed().as_secs_f64() * 1e3;
        times.push(route_ms);
        println!(
            "| {name} | {load_ms:.0} | {} | {} | {:.0} ({:.0}) | {trace_ms:.1} | {goal:.0} \
             ({goal_ms:.0}) | {tsp_art:.0} ({tsp_ms:.0}) | {ratio:.3} | {route_ms:.1} |",
            fragments.len(),
            chosen.len(),
            route::drawn_length(&line),
            route::route_goal(goal, route::boundary_length(&target), params.detail),
        );
    }
    sort_for_median(&mut ratios);
    println!(
        "\nlength goal: estimate / TSP-art tour {:.3} … {:.3}",
        ratios.first().copied().unwrap_or(0.0),
        ratios.last().copied().unwrap_or(0.0)
    );
    let median = sort_for_median(&mut times);
    println!(
        "\nchoose and route: median {median:.1} ms, at most {:.1} ms",
        times.last().copied().unwrap_or(0.0)
    );
    Ok(())
}

/// A spiral of 0.1–0.5 mm G1 moves at 3,000 mm/min, like a flattened drawing.
fn synthetic_job(lines: usize) -> String {
    let mut g = String::with_capacity(lines * 20);
    g.push_str("G21 G90\nM4 S500\nG1 F3000\n");
    for i in 0..lines.saturating_sub(4) {
        let a = i as f64 * 0.01;
        let r = 5.0 + 45.0 * i as f64 / lines as f64;
        g.push_str(&format!(
            "X{} Y{}\n",
            sld::decimal::fixed3(100.0 + r * a.cos()),
            sld::decimal::fixed3(100.0 + r * a.sin())
        ));
    }
    g.push_str("M5\n");
    g
}

fn bench_stream(lines: usize, baud: u32) -> anyhow::Result<()> {
    use sld::grbl::stream::{Driver, LaserModeNeed, Protocol, StreamOptions};
    use tokio_serial::SerialPortBuilderExt;
    let profile = sld::machine::Profile::load("ortur-lm2-pro")?;
    let settings = profile.grbl.expect("laser profile");
    let text = synthetic_job(lines);
    let job = sld::grbl::job::Job::from_gcode(
        &text,
        std::path::Path::new("synthetic.gcode"),
        &settings,
        profile.bed.as_ref(),
    )?;
    let bytes: usize = job.lines.iter().map(|l| l.text.len() + 1).sum();
    let mean = bytes as f64 / job.lines.len() as f64;
    let bound = f64::from(baud) / 10.0 / mean;
    println!(
        "{} lines, {bytes} bytes ({mean:.1} bytes a line); {baud} baud carries {:.0} bytes/s, \
         so at most {bound:.0} lines/s",
        job.lines.len(),
        f64::from(baud) / 10.0
    );
    println!("| protocol | wall time (s) | lines/s | of the bound | bytes lost |");
    println!("|---|---|---|---|---|");
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    for (name, protocol) in [
        (
            "character counting (128 B)",
            Protocol::CharacterCounting {
                rx_buffer: settings.rx_buffer_bytes,
            },
        ),
        ("send-response", Protocol::SendResponse),
    ] {
        // Motion takes no time: only the link limits the rate.
        let sim = sld::grbl::sim::Sim::start(sld::grbl::sim::SimOptions {
            device: sld::grbl::device::DeviceConfig {
                settings,
                travel: None,
                locked: false,
                faults: Default::default(),
            },
            time_scale: 1e6,
            baud: Some(baud),
        })?;
        let secs = runtime.block_on(async {
            let port = tokio_serial::new(sim.path(), baud).open_native_async()?;
            let mut link = sld::grbl::link::Link::new(port, std::time::Duration::from_secs(5));
            let options = StreamOptions {
                protocol,
                ..StreamOptions::default()
            };
            let mut driver = Driver::new(&mut link, options, Default::default());
            driver
                .connect(&settings, LaserModeNeed::On, &mut |_| {})
                .await?;
            let started = Instant::now();
            driver.run(&job, &mut |_| {}).await?;
            anyhow::Ok(started.elapsed().as_secs_f64())
        })?;
        let rate = job.lines.len() as f64 / secs;
        println!(
            "| {name} | {secs:.2} | {rate:.0} | {:.1} % | {} |",
            100.0 * rate / bound,
            sim.device().record.overflow_bytes
        );
    }
    Ok(())
}

fn bench_stitches(drawings: &[PathBuf], width_mm: f64) -> anyhow::Result<()> {
    use sld::export::embroidery::{self, StitchOptions, Style, dst, estimate, pes};
    let profile = sld::machine::Profile::load("brother-pe800")?;
    let settings = profile.embroidery.clone().expect("embroidery profile");
    println!(
        "| drawing | style | stitches | estimated time | top / bobbin thread (m) | plan (ms) | \
         DST writer (stitches/s) | PES writer (stitches/s) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for path in drawings {
        let drawing = sld::drawing::Drawing::read(path)?;
        for style in [Style::Running, Style::Bean, Style::Satin] {
            let placement = sld::place::Placement {
                width_mm: Some(width_mm),
                ..Default::default()
            };
            let options = StitchOptions {
                style,
                ..StitchOptions::default()
            };
            let started = Instant::now();
            let plan = embroidery::plan(&drawing, &profile, &placement, None, &options)?;
            let plan_ms = started.elapsed().as_secs_f64() * 1e3;
            let pattern = plan.pattern(20, "bench");
            let e = estimate::estimate(&pattern, &settings, style == Style::Satin);
            // Writers: repeat until 0.5 s has passed.
            let rate = |write: &dyn Fn() -> usize| {
                let started = Instant::now();
                let mut n = 0usize;
                while started.elapsed().as_secs_f64() < 0.5 {
                    n += write();
                }
                n as f64 / started.elapsed().as_secs_f64()
            };
            let dst_rate = rate(&|| {
                std::hint::black_box(dst::write(&pattern));
                pattern.records.len()
            });
            let pes_rate = rate(&|| {
                std::hint::black_box(pes::write(&pattern, [130.0, 180.0], pes::Version::V1).ok());
                pattern.records.len()
            });
            println!(
                "| {} | {style:?} | {} | {} | {:.2} / {:.2} | {plan_ms:.0} | {dst_rate:.2e} | {pes_rate:.2e} |",
                path.file_name().unwrap_or_default().to_string_lossy(),
                e.stitches,
                super::hms(e.seconds),
                e.top_thread_m,
                e.bobbin_thread_m,
            );
        }
    }
    Ok(())
}

fn bench_estimate(lines: usize) -> anyhow::Result<()> {
    let job = synthetic_job(lines);
    let settings = sld::machine::Profile::load("ortur-lm2-pro")?
        .grbl
        .expect("laser profile");
    let started = Instant::now();
    let e = sld::estimate::estimate(&job, &settings, None)?;
    let secs = started.elapsed().as_secs_f64();
    println!("| lines | bytes | wall time (s) | lines/s | estimated job time (s) |");
    println!("|---|---|---|---|---|");
    println!(
        "| {} | {} | {secs:.3} | {:.0} | {:.1} |",
        e.lines,
        job.len(),
        e.lines as f64 / secs,
        e.total_seconds
    );
    Ok(())
}

fn bench_fit(drawings: &[PathBuf]) -> anyhow::Result<()> {
    use sld::curve::Fitter;
    println!("| drawing | control points | fitter | accuracy (px) | segments | time (ms) |");
    println!("|---|---|---|---|---|---|");
    for path in drawings {
        let d = sld::drawing::Drawing::read(path)?;
        for (fitter, name) in [(Fitter::Fewest, "fewest"), (Fitter::Fast, "fast")] {
            for accuracy in [0.05, 0.2] {
                let started = Instant::now();
                let bez = d.curve.to_bezpath_with(accuracy, fitter);
                let ms = started.elapsed().as_secs_f64() * 1e3;
                println!(
                    "| {} | {} | {name} | {accuracy} | {} | {ms:.1} |",
                    path.file_name().unwrap_or_default().to_string_lossy(),
                    d.curve.len(),
                    bez.segments().count()
                );
            }
        }
    }
    Ok(())
}

/// LKH through elkai on the same points, scaled ×10⁶ (LKH rounds distances to integers).
const ELKAI: &str = r#"
import sys, math, elkai
pts = [tuple(map(float, l.split())) for l in sys.stdin if l.strip()]
tour = elkai.Coordinates2D({i: (x * 1e6, y * 1e6) for i, (x, y) in enumerate(pts)}).solve_tsp(runs=1)
print(sum(math.dist(pts[tour[i]], pts[tour[i + 1]]) for i in range(len(tour) - 1)))
"#;

fn elkai_length(points: &[DVec2]) -> Option<(f64, f64)> {
    use std::io::Write;
    let started = Instant::now();
    let mut child = Command::new("python3")
        .args(["-c", ELKAI])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .ok()?;
    let mut input = String::new();
    for p in points {
        input.push_str(&format!("{} {}\n", p.x, p.y));
    }
    child.stdin.take()?.write_all(input.as_bytes()).ok()?;
    let out = child.wait_with_output().ok()?;
    let len = String::from_utf8_lossy(&out.stdout).trim().parse().ok()?;
    Some((len, started.elapsed().as_secs_f64()))
}

fn bench_tour(sizes: &[usize]) -> anyhow::Result<()> {
    println!("| points | sld tour | sld time (s) | LKH (elkai) tour | LKH time (s) | sld / LKH |");
    println!("|---|---|---|---|---|---|");
    for &n in sizes {
        let mut rng = Rng::new(n as u64);
        let points: Vec<DVec2> = (0..n)
            .map(|_| DVec2::new(rng.uniform(), rng.uniform()))
            .collect();
        let started = Instant::now();
        let order = tour::closed_tour(&points);
        let secs = started.elapsed().as_secs_f64();
        let ours = tour::tour_length(&points, &order);
        match elkai_length(&points) {
            Some((lkh, lkh_secs)) => println!(
                "| {n} | {ours:.4} | {secs:.2} | {lkh:.4} | {lkh_secs:.1} | {:.3} |",
                ours / lkh
            ),
            None => println!("| {n} | {ours:.4} | {secs:.2} | (elkai not installed) | | |"),
        }
    }
    Ok(())
}

//! The machine view and exports: a drawing placed on a profile's machine by the same code as
//! `sld export` and `sld estimate` (the laser's or the pen's path on the bed or paper with its
//! estimate, the stitches in the hoop, the rebuilt wire over the drawing), and any export as
//! `sld export`'s own bytes.

use axum::Json;
use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use clap::Parser as _;
use serde::Deserialize;
use serde_json::json;
use sld::drawing::Drawing;
use sld::export::runs::{MarkRun, marked_length};
use sld::machine::{Kind, Profile};

use super::lookup::{option_args, profile, stored};
use super::{Failure, Shared};

/// Options of `sld export` for placement and the laser (or a plotter's pen) the page may set;
/// none names a file.
pub const LASER_OPTIONS: [&str; 12] = [
    "width-mm",
    "height-mm",
    "at",
    "rotate",
    "feed",
    "power",
    "constant-power",
    "passes",
    "z-step",
    "tolerance",
    "arcs",
    "paper",
];

/// Options of `sld export` a wire bender's job takes: its size and tolerance, `--force` and
/// `--hop`.
pub const WIRE_OPTIONS: [&str; 7] = [
    "width-mm",
    "height-mm",
    "rotate",
    "tolerance",
    "force",
    "hop",
    "at",
];

/// Options of `sld export` for embroidery the page may set.
const STITCH_OPTIONS: [&str; 10] = [
    "style",
    "stitch-mm",
    "bean-repeats",
    "satin-width-mm",
    "satin-spacing-mm",
    "pull-compensation-mm",
    "underlay",
    "thread",
    "hoop",
    "pes-version",
];

fn machine_options() -> Vec<&'static str> {
    let mut all: Vec<&str> = LASER_OPTIONS
        .iter()
        .chain(&WIRE_OPTIONS)
        .chain(&STITCH_OPTIONS)
        .copied()
        .collect();
    all.sort_unstable();
    all.dedup();
    all
}

/// `GET /api/machines`: the built-in profiles, with what the page's controls need: the bed
/// or hoops, whether a GRBL controller drives it (it can be connected to and sent jobs) and
/// has homing, the laser's or the plotter's defaults (and where a job goes: the margin) and full power.
pub async fn machines() -> Json<serde_json::Value> {
    let list: Vec<_> = Profile::builtin()
        .iter()
        .map(|p| {
            json!({
                "name": p.name,
                "kind": p.kind.to_string(),
                "summary": p.summary(),
                "bed": p.bed.map(|b| [b.width_mm, b.height_mm]),
                "hoops": p.embroidery.as_ref().map(|e| &e.hoops),
                "grbl": p.grbl.is_some(),
                "homing": p.grbl.is_some_and(|g| g.homing),
                "spindle_max": p.grbl.map(|g| g.spindle_max),
                "laser": p.laser.map(|l| json!({ "feed_mm_min": l.feed_mm_min, "power_percent": l.power_percent, "margin_mm": l.margin_mm })),
                "plotter": p.plotter.map(|pl| json!({ "feed_mm_min": pl.draw_feed_mm_min, "paper": pl.paper.to_string(), "hpgl": pl.hpgl.is_some(), "margin_mm": pl.margin_mm })),
            })
        })
        .collect();
    Json(json!(list))
}

/// `GET /api/threads`: the thread colours `--thread` takes by name.
pub async fn threads() -> Json<serde_json::Value> {
    let list: Vec<_> = sld::export::embroidery::palette::BROTHER
        .iter()
        .map(
            |(name, [r, g, b])| json!({ "name": name, "color": format!("#{r:02x}{g:02x}{b:02x}") }),
        )
        .collect();
    Json(json!(list))
}

#[derive(Deserialize)]
pub struct MachineRequest {
    drawing: u64,
    machine: Option<String>,
    /// An export format, by `sld export`'s name.
    format: Option<String>,
    #[serde(default)]
    options: serde_json::Map<String, serde_json::Value>,
}

#[derive(clap::Parser)]
#[command(no_binary_name = true)]
struct ExportLine {
    #[command(flatten)]
    args: crate::cli::export::Args,
}

/// `sld export`'s arguments for `request`, writing to `output`.
fn export_args(
    studio: &Shared,
    request: &MachineRequest,
    format: &str,
    output: &std::path::Path,
) -> Result<crate::cli::export::Args, Failure> {
    let drawing = stored(studio, request.drawing)?;
    let mut argv = vec![
        drawing.display().to_string(),
        "--format".into(),
        format.into(),
        "--output".into(),
        output.display().to_string(),
    ];
    if let Some(m) = &request.machine {
        profile(m)?;
        argv.extend(["--machine".into(), m.clone()]);
    }
    argv.extend(option_args(&request.options, &machine_options())?);
    ExportLine::try_parse_from(&argv)
        .map(|l| l.args)
        .map_err(|e| Failure::bad(super::clap_message(&e)))
}

/// `POST /api/export`: the bytes `sld export` writes with the same options.
pub async fn export(
    State(studio): State<Shared>,
    Json(request): Json<MachineRequest>,
) -> Result<impl IntoResponse, Failure> {
    let format = request
        .format
        .clone()
        .ok_or_else(|| Failure::bad("give a format"))?;
    let id = studio.id();
    let drawing = stored(&studio, request.drawing)?;
    let stem = drawing
        .file_name()
        .and_then(|n| n.to_str())
        .map_or("drawing", |n| n.trim_end_matches(".sld.json"))
        .to_string();
    // Named by format, as a maker files them: deer.nc, deer-wire.nc, deer-bends.csv, …
    let suffix = match format.as_str() {
        "bends" => "-bends.csv",
        "bends-json" => "-bends.json",
        "diwire" => "-diwire.txt",
        "wire-gcode" => "-wire.nc",
        "gcode" => ".nc",
        "hpgl" => ".plt",
        "dst" => ".dst",
        "pes" => ".pes",
        "svg" => ".svg",
        other => {
            return Err(Failure::bad(format!(
                "format {other:?}: not one sld exports"
            )));
        }
    };
    let name = format!("{stem}{suffix}");
    let output = studio.folder(id)?.join(&name);
    let args = export_args(&studio, &request, &format, &output)?;
    tokio::task::spawn_blocking(move || {
        crate::cli::export::run(&crate::cli::Context { quiet: true }, args)
    })
    .await
    .map_err(|e| Failure::from(anyhow::anyhow!("{e}")))??;
    let bytes = std::fs::read(&output).map_err(|e| Failure::from(anyhow::anyhow!("{e}")))?;
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{name}\""),
            ),
        ],
        bytes,
    ))
}

/// `POST /api/view`: what the drawing becomes on the machine.
pub async fn view(
    State(studio): State<Shared>,
    Json(request): Json<MachineRequest>,
) -> Result<Json<serde_json::Value>, Failure> {
    let name = request
        .machine
        .clone()
        .ok_or_else(|| Failure::bad("give a machine"))?;
    let profile = profile(&name)?;
    let format = match profile.kind {
        Kind::Laser => "gcode",
        Kind::Plotter if profile.grbl.is_none() => "hpgl",
        Kind::Plotter => "gcode",
        Kind::Embroidery => "dst",
        Kind::Wire => "bends",
    };
    let scratch = studio.folder(studio.id())?.join("unused");
    let args = export_args(&studio, &request, format, &scratch)?;
    let path = stored(&studio, request.drawing)?;
    let result = tokio::task::spawn_blocking(move || -> anyhow::Result<serde_json::Value> {
        let drawing = Drawing::read(&path)?;
        Ok(match profile.kind {
            Kind::Plotter if profile.grbl.is_none() => hpgl_view(&args, &drawing, &profile),
            Kind::Laser | Kind::Plotter => grbl_view(&args, &drawing, &path, &profile),
            Kind::Embroidery => embroidery_view(&args, &drawing, &path, &profile)?,
            Kind::Wire => wire_view(&args, &drawing, &profile),
        })
    })
    .await
    .map_err(|e| Failure::from(anyhow::anyhow!("{e}")))??;
    Ok(Json(result))
}

/// The job on the bed (a plotter's paper): marking and travel polylines (bed mm) as GRBL
/// reads the job's own G-code, the estimate, or why it cannot run (off the bed: the error
/// names by how much).
fn grbl_view(
    args: &crate::cli::export::Args,
    drawing: &Drawing,
    path: &std::path::Path,
    profile: &Profile,
) -> serde_json::Value {
    let kind = profile.kind.to_string();
    let bed = profile.bed.map(|b| [b.width_mm, b.height_mm]);
    let made = args.laser.on_paper(profile.clone()).and_then(|p| {
        let text = args.laser.job(drawing, path, &p)?;
        Ok((text, p))
    });
    let (text, profile) = match made {
        Ok(m) => m,
        Err(e) => return json!({ "kind": kind, "bed": bed, "error": format!("{e:#}") }),
    };
    let settings = profile.grbl.expect("GRBL profiles have [grbl]");
    let runs = sld::export::runs::marked_runs(&profile, &text);
    let estimate = sld::estimate::estimate(&text, &settings, Some(settings.baud)).ok();
    json!({
        "kind": kind,
        "bed": profile.bed.map(|b| [b.width_mm, b.height_mm]),
        "runs": runs_json(&runs),
        "marked_mm": marked_length(&runs),
        "estimate": estimate,
        "lines": text.lines().count(),
    })
}

/// An HP-GL plotter's job on its paper: pen-down and pen-up polylines as the file reads back,
/// sld's HP-GL estimate, or why it cannot run.
fn hpgl_view(
    args: &crate::cli::export::Args,
    drawing: &Drawing,
    profile: &Profile,
) -> serde_json::Value {
    let made = args.laser.on_paper(profile.clone()).and_then(|p| {
        let units = p
            .plotter
            .and_then(|pl| pl.hpgl)
            .map_or(40.0, |h| h.units_per_mm);
        let text = args.laser.hpgl(drawing, &p)?;
        let program = sld::export::hpgl::read(&text, units)?;
        let e = sld::export::hpgl::estimate(&program, &p)?;
        Ok((text, program, e, p))
    });
    let (text, program, e, profile) = match made {
        Ok(m) => m,
        Err(e) => {
            let bed = profile.bed.map(|b| [b.width_mm, b.height_mm]);
            return json!({ "kind": "plotter", "bed": bed, "error": format!("{e:#}") });
        }
    };
    let runs = program.runs();
    json!({
        "kind": "plotter",
        "bed": profile.bed.map(|b| [b.width_mm, b.height_mm]),
        "runs": runs_json(&runs),
        "marked_mm": marked_length(&runs),
        "estimate": e,
        "lines": text.lines().count(),
    })
}

/// The runs as the page draws them.
fn runs_json(runs: &[MarkRun]) -> serde_json::Value {
    json!(
        runs.iter()
            .map(|r| json!({ "on": r.marking, "points": r.points }))
            .collect::<Vec<_>>()
    )
}

/// The stitches in the hoop (mm), their count, time and thread.
fn embroidery_view(
    args: &crate::cli::export::Args,
    drawing: &Drawing,
    path: &std::path::Path,
    profile: &Profile,
) -> anyhow::Result<serde_json::Value> {
    let (plan, pattern) = args.embroidery.plan(drawing, path, profile, &args.laser)?;
    let settings = profile
        .embroidery
        .as_ref()
        .expect("embroidery profiles have [embroidery]");
    let e =
        sld::export::embroidery::estimate::estimate(&pattern, settings, args.embroidery.is_satin());
    Ok(json!({
        "kind": "embroidery",
        "hoop": { "name": plan.hoop.name, "width_mm": plan.hoop.width_mm, "height_mm": plan.hoop.height_mm },
        "stitches": plan.stitches.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>(),
        "estimate": e,
    }))
}

/// The rebuilt wire over the drawing (mm), its bends, deviation and crossings.
fn wire_view(
    args: &crate::cli::export::Args,
    drawing: &Drawing,
    profile: &Profile,
) -> serde_json::Value {
    let curve = match sld::export::wire::drawing_polyline(drawing, &args.laser.placement()) {
        Ok(c) => c,
        Err(e) => return json!({ "kind": "wire", "error": e.to_string() }),
    };
    let drawn: Vec<[f64; 2]> = curve.iter().map(|p| [p.x, p.y]).collect();
    match crate::cli::wire::plan(drawing, profile, &args.laser, &args.wire) {
        Ok((plan, settings)) => {
            let wire: Vec<[f64; 2]> = sld::export::wire::rebuild(&plan)
                .iter()
                .map(|p| [p.x, p.y])
                .collect();
            json!({
                "kind": "wire",
                "drawing": drawn,
                "wire": wire,
                "bends": plan.rows.iter().filter(|r| r.bend_deg != 0.0).count(),
                "max_deviation_mm": plan.max_deviation_mm,
                "mean_deviation_mm": plan.mean_deviation_mm,
                "crossings": plan.crossings,
                "estimate": sld::export::wire::estimate(&plan, &settings),
            })
        }
        Err(e) => json!({ "kind": "wire", "drawing": drawn, "error": format!("{e:#}") }),
    }
}

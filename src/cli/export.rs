//! `sld export DRAWING --format FMT -o OUT`

use std::path::PathBuf;

use anyhow::bail;
use sld::drawing::Drawing;
use sld::drawing::svg::{self, SvgOptions};
use sld::machine::Profile;

use super::embroidery::EmbroideryArgs;
use super::laser::LaserArgs;
use super::wire::{self, WireArgs};

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Format {
    /// One path in the source image's pixel frame; with --machine, at size in mm on the
    /// machine's bed or paper (for plotter software: AxiDraw, Inkscape, vpype).
    Svg,
    /// GRBL 1.1 G-code for a laser or a GRBL pen plotter profile (--machine).
    Gcode,
    /// HP-GL for an HP-GL plotter or cutter profile (--machine).
    Hpgl,
    /// Wire bends as CSV: index,feed_mm,bend_deg,commanded_deg,rotate_deg (wire profile).
    Bends,
    /// The same bend plan as JSON, with crossings and deviation.
    BendsJson,
    /// A DIWire-style bend list (FEED / BEND / ROTATE lines).
    Diwire,
    /// G-code for a GRBL-driven bender with the profile's axis mapping.
    WireGcode,
    /// Tajima DST stitches for an embroidery profile.
    Dst,
    /// Brother PES (version 1 with its PEC block) for an embroidery profile.
    Pes,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The drawing (`.sld.json`).
    drawing: PathBuf,
    #[arg(long, value_enum)]
    format: Format,
    /// Where to write the result.
    #[arg(short, long)]
    output: PathBuf,
    /// Machine profile (name or path), for machine formats.
    #[arg(long)]
    machine: Option<String>,
    #[command(flatten)]
    pub laser: LaserArgs,
    #[command(flatten)]
    pub wire: WireArgs,
    #[command(flatten)]
    pub embroidery: EmbroideryArgs,
}

fn machine(ctx: &super::Context, args: &Args, drawing: &Drawing) -> anyhow::Result<Profile> {
    let Some(name) = &args.machine else {
        bail!("this format needs --machine (see `sld machines`)");
    };
    let profile = args.laser.on_paper(Profile::load(name)?)?;
    super::warn_made_for(ctx, drawing, &profile, args.laser.width_mm);
    Ok(profile)
}

fn write(path: &std::path::Path, text: &str) -> anyhow::Result<()> {
    sld::atomic::write(path, text.as_bytes())
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

pub fn run(ctx: &super::Context, args: Args) -> anyhow::Result<()> {
    let drawing = Drawing::read(&args.drawing)?;
    match args.format {
        Format::Svg if args.machine.is_some() => {
            let profile = machine(ctx, &args, &drawing)?;
            let text = sld::export::svg::at_size(&drawing, &profile, &args.laser.placement())?;
            write(&args.output, &text)?;
        }
        Format::Svg => {
            let options = SvgOptions {
                width_mm: args.laser.width_mm,
                ..SvgOptions::default()
            };
            svg::write_svg(&drawing, &args.output, &options)?;
        }
        Format::Gcode => {
            let profile = machine(ctx, &args, &drawing)?;
            let text = args.laser.job(&drawing, &args.drawing, &profile)?;
            write(&args.output, &text)?;
        }
        Format::Hpgl => {
            let profile = machine(ctx, &args, &drawing)?;
            let text = args.laser.hpgl(&drawing, &profile)?;
            write(&args.output, &text)?;
            if !ctx.quiet {
                super::estimate::print_hpgl_summary(
                    &text,
                    &profile,
                    &args.output.display().to_string(),
                )?;
            }
        }
        Format::Dst | Format::Pes => {
            let profile = machine(ctx, &args, &drawing)?;
            let (plan, pattern) =
                args.embroidery
                    .plan(&drawing, &args.drawing, &profile, &args.laser)?;
            let format = if matches!(args.format, Format::Dst) {
                "dst"
            } else {
                "pes"
            };
            args.embroidery
                .write(&plan, &pattern, format, &profile, &args.output)?;
            if !ctx.quiet {
                let settings = profile.embroidery.as_ref().expect("embroidery profile");
                let e = sld::export::embroidery::estimate::estimate(
                    &pattern,
                    settings,
                    args.embroidery.is_satin(),
                );
                eprintln!(
                    "{} stitches, {:.1} x {:.1} mm in the {} hoop, about {} on {}",
                    e.stitches,
                    e.width_mm,
                    e.height_mm,
                    plan.hoop.name,
                    super::hms(e.seconds),
                    profile.name
                );
            }
        }
        Format::Bends | Format::BendsJson | Format::Diwire | Format::WireGcode => {
            let profile = machine(ctx, &args, &drawing)?;
            let (plan, settings) = wire::plan(&drawing, &profile, &args.laser, &args.wire)?;
            let text = match args.format {
                Format::Bends => sld::export::wire::to_csv(&plan),
                Format::BendsJson => serde_json::to_string_pretty(&plan)? + "\n",
                Format::Diwire => sld::export::wire::to_diwire(&plan),
                _ => {
                    let feed = settings.feed_speed_mm_s * 60.0;
                    sld::export::wire::to_gcode(&plan, &settings, feed)
                        .map_err(|e| anyhow::anyhow!("{}: {e}", profile.name))?
                }
            };
            write(&args.output, &text)?;
            if !ctx.quiet {
                wire::report(&plan, &args.output);
            }
        }
    }
    if !ctx.quiet {
        eprintln!("wrote {}", args.output.display());
    }
    Ok(())
}

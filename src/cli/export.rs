//! `sld export DRAWING --format FMT -o OUT`

use std::path::PathBuf;

use anyhow::bail;
use sld::drawing::Drawing;
use sld::drawing::svg::{self, SvgOptions};
use sld::machine::Profile;

use super::laser::LaserArgs;

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Format {
    /// One path in the source image's pixel frame.
    Svg,
    /// GRBL 1.1 laser G-code for a laser profile (--machine).
    Gcode,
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
    laser: LaserArgs,
}

pub fn run(ctx: &super::Context, args: Args) -> anyhow::Result<()> {
    let drawing = Drawing::read(&args.drawing)?;
    match args.format {
        Format::Svg => {
            let options = SvgOptions {
                width_mm: args.laser.width_mm,
                ..SvgOptions::default()
            };
            svg::write_svg(&drawing, &args.output, &options)?;
        }
        Format::Gcode => {
            let Some(name) = &args.machine else {
                bail!("--format gcode needs --machine (see `sld machines`)");
            };
            let profile = Profile::load(name)?;
            let source = args.drawing.display().to_string();
            let text = args.laser.job(&drawing, &source, &profile)?;
            sld::atomic::write(&args.output, text.as_bytes())
                .map_err(|e| anyhow::anyhow!("{}: {e}", args.output.display()))?;
        }
    }
    if !ctx.quiet {
        eprintln!("wrote {}", args.output.display());
    }
    Ok(())
}

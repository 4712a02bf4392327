//! `sld export DRAWING --format FMT -o OUT`

use std::path::PathBuf;

use sld::drawing::Drawing;
use sld::drawing::svg::{self, SvgOptions};

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Format {
    /// One path in the source image's pixel frame.
    Svg,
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
    /// Physical width written into the SVG (`width="120mm"`).
    #[arg(long)]
    width_mm: Option<f64>,
}

pub fn run(ctx: &super::Context, args: Args) -> anyhow::Result<()> {
    let drawing = Drawing::read(&args.drawing)?;
    match args.format {
        Format::Svg => {
            let options = SvgOptions {
                width_mm: args.width_mm,
                ..SvgOptions::default()
            };
            svg::write_svg(&drawing, &args.output, &options)?;
        }
    }
    if !ctx.quiet {
        eprintln!("wrote {}", args.output.display());
    }
    Ok(())
}

//! `sld preview DRAWING|STITCHES.pes|.dst -o out.png`

use std::path::PathBuf;

use anyhow::Context as _;
use sld::drawing::Drawing;
use sld::drawing::preview::{self, PreviewOptions};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The drawing (`.sld.json`), or a stitch file (`.dst`, `.pes`) to draw its stitches.
    drawing: PathBuf,
    /// Where to write the PNG.
    #[arg(short, long)]
    output: PathBuf,
    /// Longest side of the PNG in pixels.
    #[arg(long, default_value_t = 1024)]
    size: u32,
    /// Draw over this image (the drawing's source image, in its own pixel frame).
    #[arg(long)]
    overlay: Option<PathBuf>,
    /// Colour the line from start (blue) to end (orange).
    #[arg(long)]
    gradient: bool,
    /// Show the control polygon and control points.
    #[arg(long)]
    control_points: bool,
}

pub fn run(ctx: &super::Context, args: Args) -> anyhow::Result<()> {
    if super::embroidery::is_stitch_file(&args.drawing) {
        let pattern = super::embroidery::read_stitch_file(&args.drawing)?;
        super::embroidery::write_preview(&pattern, &args.output, args.size)?;
        if !ctx.quiet {
            eprintln!("wrote {}", args.output.display());
        }
        return Ok(());
    }
    let drawing = Drawing::read(&args.drawing)?;
    let overlay = match &args.overlay {
        Some(path) => Some(
            image::open(path)
                .with_context(|| format!("{}: cannot read image", path.display()))?
                .to_rgba8(),
        ),
        None => None,
    };
    let options = PreviewOptions {
        size_px: args.size,
        overlay,
        gradient: args.gradient,
        control_points: args.control_points,
        mask: None,
    };
    preview::write_png(&drawing, &args.output, &options)?;
    if !ctx.quiet {
        eprintln!("wrote {}", args.output.display());
    }
    Ok(())
}

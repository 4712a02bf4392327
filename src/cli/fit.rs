//! `sld fit DRAWING --for PROFILE --width-mm W -o fitted.sld.json`: an existing drawing adapted
//! to a machine's curvature limit at a size, keeping its look (`sld::generate::optimize::fit`).

use std::ops::ControlFlow;
use std::path::PathBuf;

use indicatif::{ProgressBar, ProgressStyle};
use sld::drawing::Drawing;
use sld::generate::optimize::RadiusLimit;
use sld::generate::optimize::fit::{FIT_RADIUS_WEIGHT, FIT_STEPS, fit};

use super::generate::{StitchArg, made_for, report_tightest};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The drawing (`.sld.json`).
    drawing: PathBuf,
    /// The machine to fit it to (a profile name or file).
    #[arg(long = "for", value_name = "PROFILE")]
    for_machine: String,
    /// The width it will be made at, mm.
    #[arg(long)]
    width_mm: f64,
    /// The stitch it will be sewn with (embroidery machines).
    #[arg(long, value_enum, default_value = "running")]
    style: StitchArg,
    /// Satin width, mm (with --style satin).
    #[arg(long, default_value_t = 2.0)]
    satin_width_mm: f64,
    /// Fitting steps.
    #[arg(long, default_value_t = FIT_STEPS)]
    steps: usize,
    /// Where to write the fitted drawing.
    #[arg(short, long)]
    output: PathBuf,
}

pub fn run(ctx: &super::Context, args: Args) -> anyhow::Result<()> {
    let mut drawing = Drawing::read(&args.drawing)?;
    let made = made_for(
        &args.for_machine,
        args.width_mm,
        args.style,
        args.satin_width_mm,
    )?;
    let bar = if ctx.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(args.steps as u64)
    };
    bar.set_style(
        ProgressStyle::with_template("fitting [{bar:30}] {pos}/{len} {elapsed}<{eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    if made.min_radius_mm > 0.0 {
        let limit = RadiusLimit {
            min_radius_mm: made.min_radius_mm,
            width_mm: made.width_mm,
            weight: FIT_RADIUS_WEIGHT,
        };
        let _ = fit(&mut drawing.curve, limit, args.steps, |r, _| {
            bar.set_position(r.step as u64 + 1);
            ControlFlow::Continue(())
        });
    }
    bar.finish_and_clear();
    drawing.made_for = Some(made);
    drawing.write(&args.output)?;
    if !ctx.quiet {
        report_tightest(&drawing);
        eprintln!("wrote {}", args.output.display());
    }
    Ok(())
}

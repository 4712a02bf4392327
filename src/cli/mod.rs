//! clap definitions and dispatch. Exit status: 0 success, 1 failure, 2 usage (clap's own).

mod bench;
mod embroidery;
mod estimate;
mod export;
mod fit;
mod generate;
mod laser;
mod machines;
mod ports;
mod preview;
mod sim;
mod stream;
mod studio;
mod wire;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Single-line drawings: one continuous curve, fabricated.
#[derive(Debug, Parser)]
#[command(name = "sld", version, about, long_about = None)]
struct Cli {
    /// Print nothing but errors (no progress bars, no summaries).
    #[arg(long, short, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Turn an image (or a letter) into one continuous curve.
    Generate(generate::Args),
    /// Adapt a drawing to a machine's curvature limit at a size, keeping its look.
    Fit(fit::Args),
    /// Render a drawing to a PNG preview.
    Preview(preview::Args),
    /// Export a drawing to another format.
    Export(export::Args),
    /// Machine time of a G-code job or a drawing, from GRBL's planner, without a machine.
    Estimate(estimate::Args),
    /// List the built-in machine profiles.
    Machines(machines::Args),
    /// Stream a drawing to a GRBL laser or pen plotter (`--dry-run`: the time estimate only).
    Engrave(stream::EngraveCommand),
    /// Stream any G-code file to a GRBL machine, with the same checks and safety stops.
    Stream(stream::StreamCommand),
    /// List serial ports.
    Ports(ports::Args),
    /// Start the virtual GRBL controller on a pseudo-terminal and print its path.
    Sim(sim::Args),
    /// Measure speed and quality (the figures in BENCHMARKS.md).
    Bench(bench::Args),
    /// A local web app: draw, tune, preview on the machine, export and send a job.
    Studio(studio::Args),
}

/// `N` comma-separated numbers (`--at X,Y`, `--fixed-ends X0,Y0,X1,Y1`).
pub fn numbers<const N: usize>(text: &str) -> Result<[f64; N], String> {
    let values: Vec<f64> = text
        .split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .map_err(|_| format!("{v:?} is not a number"))
        })
        .collect::<Result<_, _>>()?;
    values
        .try_into()
        .map_err(|v: Vec<f64>| format!("expected {N} comma-separated numbers, got {}", v.len()))
}

/// Warns when `drawing` was made for another machine or size than `profile` at `width_mm`.
pub fn warn_made_for(
    ctx: &Context,
    drawing: &sld::drawing::Drawing,
    profile: &sld::machine::Profile,
    width_mm: Option<f64>,
) {
    if ctx.quiet {
        return;
    }
    if let Some(warning) = sld::place::bends::mismatch(drawing, &profile.name, width_mm) {
        eprintln!("sld: warning: {warning}");
    }
}

/// `h:mm:ss`, as a person reads a job time.
pub fn hms(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// Settings every subcommand may read.
pub struct Context {
    pub quiet: bool,
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let ctx = Context { quiet: cli.quiet };
    let result = match cli.command {
        Command::Generate(args) => generate::run(&ctx, args),
        Command::Fit(args) => fit::run(&ctx, args),
        Command::Preview(args) => preview::run(&ctx, args),
        Command::Export(args) => export::run(&ctx, args),
        Command::Estimate(args) => estimate::run(&ctx, args),
        Command::Machines(args) => machines::run(&ctx, args),
        Command::Engrave(args) => stream::run_engrave(&ctx, args),
        Command::Stream(args) => stream::run_stream(&ctx, args),
        Command::Ports(args) => ports::run(&ctx, args),
        Command::Sim(args) => sim::run(&ctx, args),
        Command::Bench(args) => bench::run(&ctx, args),
        Command::Studio(args) => studio::run(&ctx, args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sld: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

//! `sld stream job.gcode --machine P --port DEV` and `sld engrave drawing.sld.json --machine P
//! --port DEV`: the job checked, the controller found and checked, the job streamed with a
//! progress bar (lines acknowledged, machine state, position, elapsed, ETA from the estimator).
//!
//! Ctrl-C: feed hold, soft reset, a report; a second Ctrl-C exits at once.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context as _, bail};
use indicatif::{ProgressBar, ProgressStyle};
use sld::drawing::Drawing;
use sld::grbl::job::Job;
use sld::grbl::link::Link;
use sld::grbl::stream::{
    Driver, Event, JobPlan, LaserModeNeed, Machine, OnError, Progress, Protocol, StreamOptions,
    Summary,
};
use sld::machine::{GrblSettings, Kind, Profile};
use tokio_serial::SerialPortBuilderExt;

use super::laser::LaserArgs;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ErrorPolicy {
    /// Feed hold, soft reset, report.
    Stop,
    /// Count the refused line and go on.
    Continue,
}

#[derive(Debug, Clone, clap::Args)]
pub struct StreamArgs {
    /// Serial port of the controller (`sld ports` lists them; `sld sim` prints one).
    #[arg(long)]
    port: Option<String>,
    /// Serial speed (the profile's otherwise).
    #[arg(long)]
    baud: Option<u32>,
    /// One line at a time instead of character counting.
    #[arg(long)]
    send_response: bool,
    /// The controller's receive buffer for character counting, bytes (the profile's, 128 on
    /// GRBL 1.1; 127 is the classic safe value).
    #[arg(long)]
    rx_buffer: Option<usize>,
    /// Send `$X` if the machine is alarm-locked.
    #[arg(long)]
    unlock: bool,
    /// Stream a laser job even when the machine's laser mode ($32) is off.
    #[arg(long)]
    allow_no_laser_mode: bool,
    /// Run the whole job in GRBL's check mode ($C) first; stream only if no line is refused.
    #[arg(long)]
    check: bool,
    /// What a refused line (error:N) does.
    #[arg(long, value_enum, default_value_t = ErrorPolicy::Stop)]
    on_error: ErrorPolicy,
    /// Resume at this line of the job (as a stop report names it), after restoring the modal
    /// state and moving there with the laser off.
    #[arg(long)]
    from_line: Option<usize>,
    /// Seconds of silence (or of an idle machine owing an ok) before the job is stopped.
    #[arg(long, default_value_t = 10.0)]
    timeout: f64,
}

#[derive(Debug, clap::Args)]
pub struct StreamCommand {
    /// The G-code file.
    gcode: PathBuf,
    /// Machine profile (name or path).
    #[arg(long)]
    machine: String,
    #[command(flatten)]
    stream: StreamArgs,
}

#[derive(Debug, clap::Args)]
pub struct EngraveCommand {
    /// The drawing (`.sld.json`).
    drawing: PathBuf,
    /// Laser or GRBL pen-plotter profile (name or path).
    #[arg(long)]
    machine: String,
    /// Print the time estimate and what would be sent; touch no port.
    #[arg(long)]
    dry_run: bool,
    #[command(flatten)]
    laser: LaserArgs,
    #[command(flatten)]
    stream: StreamArgs,
}

fn grbl_settings(profile: &Profile) -> anyhow::Result<GrblSettings> {
    profile
        .grbl
        .with_context(|| format!("{}: the profile has no [grbl] settings", profile.name))
}

pub fn run_stream(ctx: &super::Context, args: StreamCommand) -> anyhow::Result<()> {
    let profile = Profile::load(&args.machine)?;
    let text = std::fs::read_to_string(&args.gcode)
        .with_context(|| format!("{}: cannot read", args.gcode.display()))?;
    stream(ctx, &text, &args.gcode, &profile, &args.stream)
}

pub fn run_engrave(ctx: &super::Context, args: EngraveCommand) -> anyhow::Result<()> {
    let profile = args.laser.on_paper(Profile::load(&args.machine)?)?;
    if profile.kind != Kind::Plotter {
        profile.expect_kind(Kind::Laser)?;
    }
    let drawing = Drawing::read(&args.drawing)?;
    super::warn_made_for(ctx, &drawing, &profile, args.laser.width_mm);
    let text = args.laser.job(&drawing, &args.drawing, &profile)?;
    if args.dry_run {
        let settings = grbl_settings(&profile)?;
        let job = Job::from_gcode(&text, &args.drawing, &settings, profile.bed.as_ref())?;
        let e = sld::estimate::estimate(&job.text(), &settings, Some(settings.baud))
            .map_err(|e| anyhow::anyhow!("{}: {e}", args.drawing.display()))?;
        println!(
            "dry run: {} lines for {} ({}), nothing sent",
            job.lines.len(),
            profile.name,
            args.stream.port.as_deref().unwrap_or("no port given")
        );
        super::estimate::print_table(&e, profile.kind);
        return Ok(());
    }
    stream(ctx, &text, &args.drawing, &profile, &args.stream)
}

fn options(args: &StreamArgs, settings: &GrblSettings) -> anyhow::Result<StreamOptions> {
    if !args.timeout.is_finite() || args.timeout <= 0.0 {
        bail!("--timeout must be positive");
    }
    let rx_buffer = args.rx_buffer.unwrap_or(settings.rx_buffer_bytes);
    if rx_buffer < 81 {
        bail!("--rx-buffer {rx_buffer}: must hold a whole line (at least 81 bytes)");
    }
    Ok(StreamOptions {
        protocol: if args.send_response {
            Protocol::SendResponse
        } else {
            Protocol::CharacterCounting { rx_buffer }
        },
        on_error: match args.on_error {
            ErrorPolicy::Stop => OnError::Stop,
            ErrorPolicy::Continue => OnError::Continue,
        },
        unlock: args.unlock,
        allow_no_laser_mode: args.allow_no_laser_mode,
        check_first: args.check,
        timeout: Duration::from_secs_f64(args.timeout),
        ..StreamOptions::default()
    })
}

/// Checks the job, then streams it to the port.
fn stream(
    ctx: &super::Context,
    text: &str,
    source: &Path,
    profile: &Profile,
    args: &StreamArgs,
) -> anyhow::Result<()> {
    let prepared = prepare(text, source, profile, args)?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async move {
        let cancel = Arc::new(AtomicBool::new(false));
        watch_ctrl_c(cancel.clone());
        let bar = progress_bar(ctx);
        let mut events = |e: Event| {
            if let Event::Progress(p) = &e {
                bar.set_length(p.total as u64);
            }
            show(&bar, e);
        };
        let result = prepared.run(cancel, &mut events).await;
        bar.finish_and_clear();
        let (summary, machine) = result?;
        if !summary.errors.is_empty() {
            let list: Vec<String> = summary.errors.iter().map(|f| f.to_string()).collect();
            bail!(
                "the job finished with {} refused line(s): {}",
                list.len(),
                list.join("; ")
            );
        }
        if !ctx.quiet {
            println!(
                "done: {} lines acknowledged in {}, machine idle ({} {})",
                summary.lines,
                super::hms(summary.elapsed.as_secs_f64()),
                profile.name,
                machine.version
            );
        }
        Ok(())
    })
}

/// A job checked against GRBL's rules and the bed, with where and how to send it. The studio
/// streams through this too.
pub struct Prepared {
    job: Job,
    settings: GrblSettings,
    options: StreamOptions,
    port: String,
    baud: u32,
    plan: JobPlan,
}

/// Everything GRBL would refuse is refused here, before the port is touched.
pub fn prepare(
    text: &str,
    source: &Path,
    profile: &Profile,
    args: &StreamArgs,
) -> anyhow::Result<Prepared> {
    let settings = grbl_settings(profile)?;
    let options = options(args, &settings)?;
    let job = Job::from_gcode(text, source, &settings, profile.bed.as_ref())?;
    let laser_mode = LaserModeNeed::of(profile, &job);
    let Some(port) = args.port.clone() else {
        bail!("--port is needed to stream (or --dry-run for the estimate)");
    };
    Ok(Prepared {
        job,
        baud: args.baud.unwrap_or(settings.baud),
        settings,
        options,
        port,
        plan: JobPlan {
            from_line: args.from_line,
            bed: profile.bed,
            laser_mode,
        },
    })
}

impl Prepared {
    /// Opens the port, finds and checks the controller (its work offset must keep the job on
    /// the bed), and streams the job (from `--from-line` when given). `cancel` stops it by
    /// the stop procedure.
    pub async fn run(
        self,
        cancel: Arc<AtomicBool>,
        events: &mut dyn FnMut(Event),
    ) -> anyhow::Result<(Summary, Machine)> {
        let serial = tokio_serial::new(&self.port, self.baud)
            .timeout(Duration::from_millis(100))
            .open_native_async()
            .with_context(|| format!("{}: cannot open the serial port", self.port))?;
        let mut link = Link::new(serial, self.options.timeout);
        let mut driver = Driver::new(&mut link, self.options.clone(), cancel);
        let machine = driver
            .connect(&self.settings, self.plan.laser_mode, events)
            .await?;
        let summary = driver
            .stream_job(self.job, &self.plan, &machine, events)
            .await?;
        Ok((summary, machine))
    }
}

/// First Ctrl-C: the driver stops the job safely. Second: exit at once.
fn watch_ctrl_c(cancel: Arc<AtomicBool>) {
    tokio::spawn(async move {
        if tokio::signal::ctrl_c().await.is_err() {
            return;
        }
        eprintln!("sld: stopping: feed hold, then soft reset (Ctrl-C again to exit at once)");
        cancel.store(true, Ordering::SeqCst);
        if tokio::signal::ctrl_c().await.is_ok() {
            eprintln!("sld: exiting at once; check the machine");
            std::process::exit(130);
        }
    });
}

fn progress_bar(ctx: &super::Context) -> ProgressBar {
    if ctx.quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{bar:30.cyan/blue} {pos}/{len} lines  {msg}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar
}

fn show(bar: &ProgressBar, event: Event) {
    match event {
        Event::Notice(text) => bar.println(format!("sld: note: {text}")),
        Event::Progress(p) => {
            bar.set_position(p.acked as u64);
            bar.set_message(describe(&p));
        }
    }
}

fn describe(p: &Progress) -> String {
    let state = p.state.map_or("?".to_string(), |s| format!("{s:?}"));
    let at = p
        .position
        .map_or(String::new(), |[x, y, _]| format!(" X{x:.1} Y{y:.1}"));
    let eta = p.eta.map_or(String::new(), |e| {
        format!("  ETA {}", super::hms(e.as_secs_f64()))
    });
    let errors = if p.errors > 0 {
        format!("  {} refused", p.errors)
    } else {
        String::new()
    };
    format!(
        "{state}{at}  {} elapsed{eta}{errors}",
        super::hms(p.elapsed.as_secs_f64())
    )
}

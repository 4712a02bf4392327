//! `sld sim`: the virtual GRBL 1.1 controller on a pseudo-terminal. It prints the path to open
//! (`port: /dev/pts/N`), then one line each time it falls quiet after work, until Ctrl-C.

use std::io::Write as _;
use std::time::Duration;

use anyhow::Context as _;
use sld::grbl::device::{DeviceConfig, Faults};
use sld::grbl::sim::{Sim, SimOptions};
use sld::machine::Profile;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The machine to imitate (its `[grbl]` settings and bed).
    #[arg(long, default_value = "generic-grbl-laser")]
    machine: String,
    /// Device seconds per real second (10 runs a job ten times faster than the machine).
    #[arg(long, default_value_t = 1.0)]
    time_scale: f64,
    /// Deliver bytes as fast as they come instead of at the profile's baud rate.
    #[arg(long)]
    unthrottled: bool,
    /// Throttle to this baud rate instead of the profile's.
    #[arg(long)]
    baud: Option<u32>,
    /// Power up alarm-locked (as with homing enabled).
    #[arg(long)]
    locked: bool,
    /// No soft limits (the bed is not enforced).
    #[arg(long)]
    no_soft_limits: bool,
    /// Inject a fault: drop-at=N, error-at=N:CODE, reset-at=N, withhold-ok-at=N,
    /// delay-ok-at=N:SECONDS, corrupt-byte=N (N counts G-code lines, or bytes).
    #[arg(long)]
    fault: Vec<String>,
    /// Write every G-code line the controller accepts to this file as it comes (what a
    /// sender really sent: a frame's lines, a resumed job's first line).
    #[arg(long)]
    log: Option<std::path::PathBuf>,
}

/// Starts the simulator `args` describe (the studio starts its own the same way).
pub fn start(args: &Args) -> anyhow::Result<(Sim, Profile)> {
    let profile = Profile::load(&args.machine)?;
    let settings = profile
        .grbl
        .with_context(|| format!("{}: the profile has no [grbl] settings", profile.name))?;
    if !args.time_scale.is_finite() || args.time_scale <= 0.0 {
        anyhow::bail!("--time-scale must be positive");
    }
    let mut faults = Faults::default();
    for f in &args.fault {
        faults.add(f).map_err(anyhow::Error::msg)?;
    }
    let sim = Sim::start(SimOptions {
        device: DeviceConfig {
            settings,
            travel: profile
                .bed
                .filter(|_| !args.no_soft_limits)
                .map(|b| [b.width_mm, b.height_mm]),
            locked: args.locked,
            faults,
        },
        time_scale: args.time_scale,
        baud: (!args.unthrottled).then(|| args.baud.unwrap_or(settings.baud)),
    })
    .context("cannot open a pseudo-terminal")?;
    Ok((sim, profile))
}

pub fn run(ctx: &super::Context, args: Args) -> anyhow::Result<()> {
    let (sim, profile) = start(&args)?;
    println!("port: {}", sim.path());
    if !ctx.quiet {
        println!(
            "sim: GRBL 1.1h as {} — try: sld engrave fixtures/horse.sld.json --machine {} --port {}",
            profile.name,
            profile.name,
            sim.path()
        );
    }
    std::io::stdout().flush()?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let mut log = match &args.log {
        Some(path) => Some(
            std::fs::File::create(path)
                .with_context(|| format!("{}: cannot create the log", path.display()))?,
        ),
        None => None,
    };
    let mut logged = 0;
    runtime.block_on(async {
        let mut reported = None;
        loop {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => break,
                _ = tokio::time::sleep(Duration::from_millis(100)) => {}
            }
            if let Some(file) = log.as_mut() {
                let fresh: Vec<String> = sim.device().record.accepted[logged..].to_vec();
                logged += fresh.len();
                for l in fresh {
                    writeln!(file, "{l}")?;
                }
                file.flush()?;
            }
            let line = {
                let d = sim.device();
                if !d.is_quiet() || d.moving() {
                    continue;
                }
                let r = &d.record;
                let [x, y, _] = d.position();
                format!(
                    "sim: quiet: {} lines accepted, {} blocks run, {} bytes lost, {} errors, \
                     alarms {:?}, {} resets, state {:?}, laser {} ({:.3} s on in all), at \
                     X{x:.3} Y{y:.3}",
                    r.accepted.len(),
                    r.blocks_done,
                    r.overflow_bytes,
                    r.errors.len(),
                    r.alarms,
                    r.resets,
                    d.state(),
                    if d.laser_on() { "ON" } else { "off" },
                    r.laser_on_seconds,
                )
            };
            if reported.as_ref() != Some(&line) {
                println!("{line}");
                std::io::stdout().flush()?;
                reported = Some(line);
            }
        }
        Ok(())
    })
}

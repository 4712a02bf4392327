//! `sld estimate job.gcode|job.hpgl|drawing.sld.json --machine PROFILE [--grbl-settings $$.txt]`

use std::path::PathBuf;

use anyhow::Context as _;
use sld::drawing::Drawing;
use sld::estimate::{Estimate, estimate};
use sld::export::hpgl;
use sld::machine::Profile;

use super::embroidery::{self, EmbroideryArgs};
use super::laser::LaserArgs;
use super::wire::WireArgs;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// A G-code file (an HP-GL file for an HP-GL plotter), or a drawing (`.sld.json`) to
    /// build the machine's job from first.
    input: PathBuf,
    /// Machine profile (name or path).
    #[arg(long)]
    machine: String,
    /// The machine's own settings, a `$$` dump as GRBL prints it (overrides the profile).
    #[arg(long)]
    grbl_settings: Option<PathBuf>,
    /// Also model the serial link at this speed (dense G-code can starve the planner).
    #[arg(long)]
    baud: Option<u32>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    laser: LaserArgs,
    #[command(flatten)]
    wire: WireArgs,
    #[command(flatten)]
    embroidery: EmbroideryArgs,
}

pub fn run(ctx: &super::Context, args: Args) -> anyhow::Result<()> {
    let profile = args.laser.on_paper(Profile::load(&args.machine)?)?;
    if profile.plotter.is_some_and(|p| p.hpgl.is_some()) {
        let is_drawing = args.input.to_string_lossy().ends_with(".json");
        let text = if is_drawing {
            let drawing = Drawing::read(&args.input)?;
            super::warn_made_for(ctx, &drawing, &profile, args.laser.width_mm);
            args.laser.hpgl(&drawing, &profile)?
        } else {
            std::fs::read_to_string(&args.input)
                .with_context(|| format!("{}: cannot read", args.input.display()))?
        };
        let e = hpgl_estimate(&text, &profile, &args.input.display().to_string())?;
        if args.json {
            println!("{}", serde_json::to_string(&e)?);
        } else {
            print_hpgl(&e, &profile);
        }
        return Ok(());
    }
    if profile.kind == sld::machine::Kind::Embroidery {
        let settings = profile.embroidery.as_ref().expect("embroidery profile");
        let pattern = if embroidery::is_stitch_file(&args.input) {
            embroidery::read_stitch_file(&args.input)?
        } else {
            let drawing = Drawing::read(&args.input)?;
            super::warn_made_for(ctx, &drawing, &profile, args.laser.width_mm);
            args.embroidery
                .plan(&drawing, &args.input, &profile, &args.laser)?
                .1
        };
        let e = sld::export::embroidery::estimate::estimate(
            &pattern,
            settings,
            args.embroidery.is_satin(),
        );
        if args.json {
            println!("{}", serde_json::to_string(&e)?);
        } else {
            embroidery::print_estimate(&e);
        }
        return Ok(());
    }
    if profile.kind == sld::machine::Kind::Wire {
        let drawing = Drawing::read(&args.input)?;
        super::warn_made_for(ctx, &drawing, &profile, args.laser.width_mm);
        let (plan, settings) = super::wire::plan(&drawing, &profile, &args.laser, &args.wire)?;
        let e = sld::export::wire::estimate(&plan, &settings);
        if args.json {
            println!("{}", serde_json::to_string(&e)?);
        } else {
            println!("total        {}", clock(e.total_seconds));
            println!("feeding      {}", clock(e.feed_seconds));
            println!(
                "bending      {}  ({} bends)",
                clock(e.bend_seconds),
                e.bends
            );
            println!(
                "wire to cut  {:.1} mm (lead-in and lead-out included)",
                e.wire_length_mm
            );
        }
        return Ok(());
    }
    let mut settings = profile
        .grbl
        .with_context(|| format!("{}: the profile has no [grbl] settings", profile.name))?;
    if let Some(path) = &args.grbl_settings {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read the settings", path.display()))?;
        settings.apply_dump(&text, path)?;
    }
    let is_drawing = args.input.to_string_lossy().ends_with(".json");
    let gcode = if is_drawing {
        let drawing = Drawing::read(&args.input)?;
        super::warn_made_for(ctx, &drawing, &profile, args.laser.width_mm);
        args.laser.job(&drawing, &args.input, &profile)?
    } else {
        std::fs::read_to_string(&args.input)
            .with_context(|| format!("{}: cannot read", args.input.display()))?
    };
    let e = estimate(&gcode, &settings, args.baud)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.input.display()))?;
    if args.json {
        println!("{}", serde_json::to_string(&e)?);
    } else {
        print_table(&e, profile.kind);
    }
    Ok(())
}

/// An HP-GL job (`name` labels its errors) timed by sld's plotter model (`export::hpgl`),
/// refused if it leaves the paper.
fn hpgl_estimate(text: &str, profile: &Profile, name: &str) -> anyhow::Result<hpgl::Estimate> {
    let settings = profile
        .plotter
        .and_then(|p| p.hpgl)
        .context("not an HP-GL plotter")?;
    let program =
        hpgl::read(text, settings.units_per_mm).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
    let e = hpgl::estimate(&program, profile)?;
    let bed = profile.bed.expect("plotters have a bed");
    if let Some([lo, hi]) = e.bounds_mm {
        // Coordinates are whole plotter units: half a unit past the edge is rounding.
        let half_unit = 0.5 / settings.units_per_mm;
        sld::grbl::job::check_bed(
            name,
            &bed,
            [lo[0], lo[1], 0.0],
            [hi[0], hi[1], 0.0],
            half_unit,
        )?;
    }
    Ok(e)
}

/// The one-line estimate `sld export --format hpgl` prints of `file`'s `text`.
pub fn print_hpgl_summary(text: &str, profile: &Profile, file: &str) -> anyhow::Result<()> {
    let e = hpgl_estimate(text, profile, file)?;
    eprintln!(
        "{:.0} mm drawn, pen down {} time(s), about {} on {}",
        e.draw_length_mm,
        e.pen_downs,
        super::hms(e.total_seconds),
        profile.name
    );
    Ok(())
}

fn print_hpgl(e: &hpgl::Estimate, profile: &Profile) {
    println!(
        "total        {}  (sld's HP-GL model, see export::hpgl)",
        clock(e.total_seconds)
    );
    println!(
        "drawing      {}  {:.1} mm",
        clock(e.drawing_seconds),
        e.draw_length_mm
    );
    println!(
        "travel       {}  {:.1} mm",
        clock(e.travel_seconds),
        e.travel_length_mm
    );
    println!(
        "pen          {}  ({} down)",
        clock(e.pen_seconds),
        e.pen_downs
    );
    let baud = profile.plotter.and_then(|p| p.hpgl).map_or(0, |h| h.baud);
    println!("serial       {} at {baud} baud", clock(e.transfer_seconds));
    if let Some([lo, hi]) = e.bounds_mm {
        println!(
            "bounds       X {:.2} … {:.2}  Y {:.2} … {:.2} mm",
            lo[0], hi[0], lo[1], hi[1]
        );
    }
}

/// Hours, minutes and seconds, as a person reads a job time, and the exact seconds.
fn clock(seconds: f64) -> String {
    format!("{} ({seconds:.1} s)", super::hms(seconds))
}

/// The estimate as a table; a plotter's feed moves are its drawing, and its spindle output
/// (a servo's signal) is no laser.
pub fn print_table(e: &Estimate, kind: sld::machine::Kind) {
    let plotter = kind == sld::machine::Kind::Plotter;
    println!("total        {}", clock(e.total_seconds));
    println!(
        "{}      {}  {:.1} mm",
        if plotter { "drawing" } else { "cutting" },
        clock(e.cutting_seconds),
        e.cut_length_mm
    );
    println!(
        "travel       {}  {:.1} mm",
        clock(e.travel_seconds),
        e.travel_length_mm
    );
    if !plotter {
        println!("laser on     {}", clock(e.laser_on_seconds));
    }
    if e.dwell_seconds > 0.0 {
        println!("dwell        {}", clock(e.dwell_seconds));
    }
    if let Some(baud) = e.baud {
        // The first line's own transfer always costs a moment; report real starvation only.
        if e.starved_seconds > 0.01 * e.total_seconds {
            println!(
                "serial       {} waiting for lines at {baud} baud: the link, not the machine, \
                 limits this job",
                clock(e.starved_seconds)
            );
        } else {
            println!("serial       {baud} baud keeps up with the planner");
        }
    }
    println!("lines        {}  ({} moves)", e.lines, e.moves);
    if let Some([lo, hi]) = e.bounds_mm {
        println!(
            "bounds       X {:.2} … {:.2}  Y {:.2} … {:.2}  Z {:.2} … {:.2} mm",
            lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
        );
    }
}

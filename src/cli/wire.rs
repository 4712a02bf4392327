//! Arguments of the wire-bending outputs, shared by `export` and `estimate`.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use sld::drawing::Drawing;
use sld::export::wire::{self, BendPlan};
use sld::machine::radius::WIRE_TOLERANCE_MM;
use sld::machine::{Kind, Profile, WireSettings};

use super::laser::LaserArgs;

#[derive(Debug, Clone, clap::Args)]
pub struct WireArgs {
    /// Write the sequence even when the rebuilt wire strays beyond the tolerance (feeds too
    /// short for the bender grow to its minimum: accuracy is traded, never a machine limit).
    #[arg(long)]
    pub force: bool,
    /// Lift the wire over each self-crossing with a rotation pair (3-D benders).
    #[arg(long)]
    pub hop: bool,
    /// Also write a PNG of the rebuilt wire over the drawing, crossings marked.
    #[arg(long)]
    pub wire_preview: Option<PathBuf>,
}

/// The bend plan of `drawing` on a wire profile, sized and toleranced by the shared placement
/// options (`--tolerance` is 0.5 mm by default for wire).
pub fn plan(
    drawing: &Drawing,
    profile: &Profile,
    laser: &LaserArgs,
    args: &WireArgs,
) -> anyhow::Result<(BendPlan, WireSettings)> {
    profile.expect_kind(Kind::Wire)?;
    let settings = profile
        .wire
        .clone()
        .context("the profile has no [wire] table")?;
    let curve = wire::drawing_polyline(drawing, &laser.placement())?;
    let tolerance = laser.tolerance.unwrap_or(WIRE_TOLERANCE_MM);
    let plan = wire::plan(&curve, &settings, tolerance, args.hop, args.force)?;
    if let Some(path) = &args.wire_preview {
        let png = wire::preview_png(&curve, &plan, 1024).context("rendering the wire preview")?;
        sld::atomic::write(path, &png).with_context(|| format!("{}", path.display()))?;
    }
    Ok((plan, settings))
}

/// The G-code of `drawing` for a GRBL-driven bender (`sld export --format wire-gcode`).
pub fn gcode(
    drawing: &Drawing,
    profile: &Profile,
    laser: &LaserArgs,
    args: &WireArgs,
) -> anyhow::Result<String> {
    let (plan, settings) = plan(drawing, profile, laser, args)?;
    let feed = settings.feed_speed_mm_s * 60.0;
    wire::to_gcode(&plan, &settings, feed).map_err(|e| anyhow::anyhow!("{}: {e}", profile.name))
}

/// Reports crossings on stderr: a planar wire cannot pass through itself.
pub fn report(plan: &BendPlan, output: &Path) {
    eprintln!(
        "{}: {} bends, deviation max {:.2} mm, mean {:.2} mm",
        output.display(),
        plan.rows.iter().filter(|r| r.bend_deg != 0.0).count(),
        plan.max_deviation_mm,
        plan.mean_deviation_mm
    );
    for c in &plan.crossings {
        eprintln!(
            "crossing at {:.1} mm and {:.1} mm along the wire (x {:.1}, y {:.1})",
            c.first_mm, c.second_mm, c.point[0], c.point[1]
        );
    }
}

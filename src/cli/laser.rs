//! Arguments shared by the commands that build a laser job from a drawing.

use std::path::PathBuf;

use anyhow::Context as _;
use sld::drawing::Drawing;
use sld::export::gcode::{self, LaserJob};
use sld::geom::Placement;
use sld::machine::Profile;

#[derive(Debug, Clone, clap::Args)]
pub struct LaserArgs {
    /// Width of the drawing on the bed, mm (aspect kept; 100 mm if no size is given).
    #[arg(long)]
    pub width_mm: Option<f64>,
    /// Height of the drawing on the bed, mm (with --width-mm: fits inside both).
    #[arg(long)]
    pub height_mm: Option<f64>,
    /// Lower-left corner of the drawing on the bed, mm from the origin corner.
    #[arg(long, value_parser = super::numbers::<2>, value_name = "X,Y")]
    pub at: Option<[f64; 2]>,
    /// Rotate the drawing counter-clockwise, degrees.
    #[arg(long, default_value_t = 0.0)]
    pub rotate: f64,
    /// Feed while engraving, mm/min (the profile's default otherwise).
    #[arg(long)]
    pub feed: Option<f64>,
    /// Laser power, percent of $30 (the profile's default otherwise).
    #[arg(long)]
    pub power: Option<f64>,
    /// M3 constant power instead of M4 dynamic power.
    #[arg(long)]
    pub constant_power: bool,
    /// Passes over the whole curve.
    #[arg(long, default_value_t = 1)]
    pub passes: usize,
    /// Lower Z by this much per pass after the first, mm.
    #[arg(long, default_value_t = 0.0)]
    pub z_step: f64,
    /// Largest distance between the curve and the machine's path, mm (0.02 for lasers, 0.5 for
    /// wire benders).
    #[arg(long)]
    pub tolerance: Option<f64>,
    /// Write the curve as G2/G3 arcs (fitted within the tolerance) instead of G1 lines.
    #[arg(long)]
    pub arcs: bool,
    /// Header/footer template with a `{{job}}` line (gcode-templates/grbl-laser.gcode).
    #[arg(long)]
    pub template: Option<PathBuf>,
}

impl LaserArgs {
    /// Size, position and rotation on the bed.
    pub fn placement(&self) -> Placement {
        Placement {
            width_mm: self.width_mm,
            height_mm: self.height_mm,
            at: self.at,
            rotate_deg: self.rotate,
        }
    }

    /// The G-code of `drawing` (read from `path`) on `profile`. The header names the drawing by
    /// its file name, not the directory it was read from, so the same drawing gives the same
    /// bytes wherever it lies (the studio's exports equal the command line's).
    pub fn job(
        &self,
        drawing: &Drawing,
        path: &std::path::Path,
        profile: &Profile,
    ) -> anyhow::Result<String> {
        let source = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        let laser = profile.laser;
        let template = match &self.template {
            Some(p) => std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read the template", p.display()))?,
            None => gcode::DEFAULT_TEMPLATE.to_string(),
        };
        let placement = self.placement();
        let job = LaserJob {
            feed_mm_min: self.feed.or(laser.map(|l| l.feed_mm_min)).unwrap_or(1000.0),
            power_percent: self
                .power
                .or(laser.map(|l| l.power_percent))
                .unwrap_or(50.0),
            constant_power: self.constant_power,
            passes: self.passes,
            z_step_mm: self.z_step,
            tolerance_mm: self.tolerance.unwrap_or(0.02),
            arcs: self.arcs,
            source,
        };
        Ok(gcode::drawing_job(
            drawing, profile, &placement, &job, &template,
        )?)
    }
}

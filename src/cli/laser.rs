//! Arguments shared by the commands that build a laser or pen-plotter job from a drawing.

use std::path::PathBuf;

use anyhow::Context as _;
use sld::drawing::Drawing;
use sld::export::gcode::{self, LaserJob};
use sld::export::hpgl::HpglJob;
use sld::export::plotter::{self, PlotterJob};
use sld::machine::{Kind, Profile};
use sld::place::Placement;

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
    /// A plotter's paper: A4, A3 or letter (landscape), or with -portrait (the profile's
    /// otherwise).
    #[arg(long)]
    pub paper: Option<sld::machine::paper::Paper>,
    /// Feed while engraving or with the pen down, mm/min (the profile's default otherwise).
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

    /// `profile` on the paper `--paper` names (a plotter's; refused for other kinds).
    pub fn on_paper(&self, profile: Profile) -> anyhow::Result<Profile> {
        match self.paper {
            None => Ok(profile),
            Some(_) if profile.kind != Kind::Plotter => {
                anyhow::bail!(
                    "--paper is for plotters; {} is {} profile",
                    profile.name,
                    profile.kind.with_article()
                )
            }
            Some(paper) => {
                let name = profile.name.clone();
                profile
                    .on_paper(paper)
                    .map_err(|e| anyhow::anyhow!("--paper: {name}: {e}"))
            }
        }
    }

    /// Refuses the laser's flags for a plotter: they would be silently ignored.
    fn plotter_flags(&self) -> anyhow::Result<()> {
        let laser_only = [
            ("--power", self.power.is_some()),
            ("--constant-power", self.constant_power),
            ("--z-step", self.z_step != 0.0),
            ("--template", self.template.is_some()),
        ];
        match laser_only.iter().find(|(_, given)| *given) {
            Some((flag, _)) => anyhow::bail!("{flag} is for lasers; a plotter's pen has no power"),
            None => Ok(()),
        }
    }

    /// The HP-GL of `drawing` on an HP-GL plotter profile.
    pub fn hpgl(&self, drawing: &Drawing, profile: &Profile) -> anyhow::Result<String> {
        self.plotter_flags()?;
        let job = HpglJob {
            feed_mm_min: self.plotter_feed(profile),
            passes: self.passes,
            tolerance_mm: self.tolerance.unwrap_or(0.02),
        };
        Ok(sld::export::hpgl::drawing_job(
            drawing,
            profile,
            &self.placement(),
            &job,
        )?)
    }

    fn plotter_feed(&self, profile: &Profile) -> f64 {
        self.feed
            .or(profile.plotter.map(|p| p.draw_feed_mm_min))
            .unwrap_or(1000.0)
    }

    /// The G-code of `drawing` (read from `path`) on `profile`, a laser or a GRBL plotter. The
    /// header names the drawing by its file name, not the directory it was read from, so the
    /// same drawing gives the same bytes wherever it lies (the studio's exports equal the
    /// command line's).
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
        if profile.kind == Kind::Plotter {
            self.plotter_flags()?;
            let job = PlotterJob {
                feed_mm_min: self.plotter_feed(profile),
                passes: self.passes,
                tolerance_mm: self.tolerance.unwrap_or(0.02),
                arcs: self.arcs,
                source,
            };
            return Ok(plotter::drawing_job(
                drawing,
                profile,
                &self.placement(),
                &job,
            )?);
        }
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

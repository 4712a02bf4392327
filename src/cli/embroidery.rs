//! Arguments and steps shared by the commands that sew a drawing: `export --format dst|pes`,
//! `estimate` on an embroidery profile, and `preview` of a stitch file.

use std::path::Path;

use anyhow::{Context as _, bail};
use sld::drawing::Drawing;
use sld::export::embroidery::{
    self, Pattern, Plan, StitchOptions, Style, Underlay, dst, estimate::StitchEstimate, palette,
    pes,
};
use sld::machine::Profile;

use super::laser::LaserArgs;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StyleArg {
    Running,
    Bean,
    Satin,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum UnderlayArg {
    Center,
    Contour,
    Zigzag,
    None,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PesVersion {
    #[value(name = "1")]
    V1,
    #[value(name = "6")]
    V6,
}

#[derive(Debug, Clone, clap::Args)]
pub struct EmbroideryArgs {
    /// Stitch style along the curve (embroidery profiles).
    #[arg(long, value_enum, default_value_t = StyleArg::Running)]
    style: StyleArg,
    /// Running stitch length, mm.
    #[arg(long, default_value_t = 2.5)]
    stitch_mm: f64,
    /// Bean stitch: extra back-and-forth passes per stitch (1 = triple).
    #[arg(long, default_value_t = 1)]
    bean_repeats: usize,
    /// Satin width, mm (default: the curve's own width when it has one, else 2).
    #[arg(long)]
    satin_width_mm: Option<f64>,
    /// Satin spacing between stitches on one rail, mm.
    #[arg(long, default_value_t = 0.4)]
    satin_spacing_mm: f64,
    /// Satin pull compensation per rail, mm.
    #[arg(long, default_value_t = 0.2)]
    pull_compensation_mm: f64,
    /// Satin underlay.
    #[arg(long, value_enum, default_value_t = UnderlayArg::Center)]
    underlay: UnderlayArg,
    /// Thread: a Brother thread name or number, or #rrggbb (nearest Brother thread).
    #[arg(long, default_value = "Black")]
    thread: String,
    /// Hoop by name (the profile's first otherwise; `sld machines --show PROFILE`).
    #[arg(long)]
    hoop: Option<String>,
    /// PES version to write: 1 (the most widely read) or 6 (PE-Design 6's header).
    #[arg(long, value_enum, default_value_t = PesVersion::V1)]
    pes_version: PesVersion,
    /// Also draw the stitches to this PNG.
    #[arg(long)]
    stitch_preview: Option<std::path::PathBuf>,
}

impl EmbroideryArgs {
    fn options(&self) -> StitchOptions {
        StitchOptions {
            style: match self.style {
                StyleArg::Running => Style::Running,
                StyleArg::Bean => Style::Bean,
                StyleArg::Satin => Style::Satin,
            },
            stitch_mm: self.stitch_mm,
            bean_repeats: self.bean_repeats,
            satin_width_mm: self.satin_width_mm,
            satin_spacing_mm: self.satin_spacing_mm,
            pull_compensation_mm: self.pull_compensation_mm,
            underlay: match self.underlay {
                UnderlayArg::Center => Underlay::Center,
                UnderlayArg::Contour => Underlay::Contour,
                UnderlayArg::Zigzag => Underlay::Zigzag,
                UnderlayArg::None => Underlay::None,
            },
            ..StitchOptions::default()
        }
    }

    pub fn is_satin(&self) -> bool {
        self.style == StyleArg::Satin
    }

    /// The stitch plan and its pattern for `drawing` on `profile`.
    pub fn plan(
        &self,
        drawing: &Drawing,
        source: &Path,
        profile: &Profile,
        laser: &LaserArgs,
    ) -> anyhow::Result<(Plan, Pattern)> {
        let thread = palette::thread(&self.thread).map_err(anyhow::Error::msg)?;
        let plan = embroidery::plan(
            drawing,
            profile,
            &laser.placement(),
            self.hoop.as_deref(),
            &self.options(),
        )?;
        let label = source
            .file_name()
            .map(|n| {
                n.to_string_lossy()
                    .trim_end_matches(".sld.json")
                    .to_string()
            })
            .unwrap_or_default();
        let pattern = plan.pattern(thread, &label);
        Ok((plan, pattern))
    }

    /// Writes the design as `format` ("dst" or "pes"), and the stitch preview if asked.
    pub fn write(
        &self,
        plan: &Plan,
        pattern: &Pattern,
        format: &str,
        profile: &Profile,
        output: &Path,
    ) -> anyhow::Result<()> {
        let settings = profile.embroidery.as_ref().expect("embroidery profile");
        if !settings.formats.iter().any(|f| f == format) {
            bail!(
                "{} reads {}, not {format}",
                profile.name,
                settings.formats.join(" and ")
            );
        }
        let bytes = match format {
            "dst" => dst::write(pattern),
            _ => pes::write(
                pattern,
                [plan.hoop.width_mm, plan.hoop.height_mm],
                match self.pes_version {
                    PesVersion::V1 => pes::Version::V1,
                    PesVersion::V6 => pes::Version::V6,
                },
            )
            .map_err(anyhow::Error::msg)?,
        };
        sld::atomic::write(output, &bytes)
            .with_context(|| format!("{}: cannot write", output.display()))?;
        if let Some(png) = &self.stitch_preview {
            write_preview(pattern, png, 1024)?;
        }
        Ok(())
    }
}

/// Reads a `.dst` or `.pes` file.
pub fn read_stitch_file(path: &Path) -> anyhow::Result<Pattern> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let result = match extension(path).as_str() {
        "dst" => dst::read(&bytes),
        "pes" => pes::read(&bytes),
        _ => bail!("{}: not a .dst or .pes file", path.display()),
    };
    result.map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

pub fn is_stitch_file(path: &Path) -> bool {
    matches!(extension(path).as_str(), "dst" | "pes")
}

fn extension(path: &Path) -> String {
    path.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

/// A PNG of the stitches, its longest side `size` pixels.
pub fn write_preview(pattern: &Pattern, path: &Path, size: u32) -> anyhow::Result<()> {
    let (min_x, min_y, max_x, max_y) = pattern.extents();
    let longest_mm = f64::from((max_x - min_x).max(max_y - min_y).max(1)) / 10.0 + 10.0;
    let px_per_mm = (f64::from(size) / longest_mm) as f32;
    let pixmap = embroidery::preview::render(pattern, px_per_mm)
        .with_context(|| format!("{}: nothing to draw", path.display()))?;
    let png = pixmap
        .encode_png()
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    sld::atomic::write(path, &png).with_context(|| format!("{}: cannot write", path.display()))
}

pub fn print_estimate(e: &StitchEstimate) {
    println!(
        "stitches     {}  ({} jumps, {} trims, {} colour changes)",
        e.stitches, e.jumps, e.trims, e.color_changes
    );
    println!(
        "time         {} ({:.0} s)",
        super::hms(e.seconds),
        e.seconds
    );
    println!("size         {:.1} x {:.1} mm", e.width_mm, e.height_mm);
    println!(
        "stitch       {:.2} … {:.2} mm",
        e.shortest_stitch_mm, e.longest_stitch_mm
    );
    println!(
        "thread       {:.2} m top, {:.2} m bobbin",
        e.top_thread_m, e.bobbin_thread_m
    );
}

//! Machine profiles: what each kind of machine can do, read from `machines/*.toml`.
//!
//! One schema for all kinds (`kind = "laser" | "plotter" | "embroidery" | "wire"`); each kind
//! requires its own table (`[grbl]` and `[laser]` with a `[bed]` for lasers; `[plotter]` with a
//! `[bed]` and either `[grbl]` and `[plotter.pen]` or `[plotter.hpgl]` for pen plotters and
//! cutters; `[embroidery]`; `[wire]`).
//! Every missing, unknown or out-of-range field is an error naming the file and the field.
//! The profiles in `machines/` are compiled in, so `--machine NAME` works from anywhere;
//! `--machine path/to/file.toml` reads any other.

pub mod axes;
pub mod paper;
pub mod radius;
mod validate;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Errors loading a profile.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Syntax { path: PathBuf, message: String },
    #[error("{path}: field `{field}`: {message}")]
    Field {
        path: PathBuf,
        field: String,
        message: String,
    },
    #[error("no machine profile named `{0}` (see `sld machines`, or give a path to a .toml file)")]
    Unknown(String),
}

/// The kind of machine a profile describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    Laser,
    Plotter,
    Embroidery,
    Wire,
}

impl std::fmt::Display for Kind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Kind::Laser => "laser",
            Kind::Plotter => "plotter",
            Kind::Embroidery => "embroidery",
            Kind::Wire => "wire",
        })
    }
}

impl Kind {
    /// "a laser", "an embroidery", "a wire", for messages.
    pub fn with_article(self) -> String {
        let article = if self == Kind::Embroidery { "an" } else { "a" };
        format!("{article} {self}")
    }
}

/// The corner of the bed where the machine's (0, 0) is, seen from above with the front at the
/// bottom.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Corner {
    FrontLeft,
    FrontRight,
    BackLeft,
    BackRight,
}

/// A machine profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    pub name: String,
    pub description: String,
    pub kind: Kind,
    /// Where the published figures come from (maker's page, manual), for the next engineer.
    #[serde(default)]
    pub source: Option<String>,
    pub bed: Option<Bed>,
    pub grbl: Option<GrblSettings>,
    pub laser: Option<LaserSettings>,
    pub plotter: Option<PlotterSettings>,
    pub embroidery: Option<EmbroiderySettings>,
    pub wire: Option<WireSettings>,
    /// A plotter's travel (its `[bed]` as written) once its bed is the paper.
    #[serde(skip)]
    pub travel: Option<[f64; 2]>,
}

/// A laser's work area; a plotter's paper once loaded (see [`PlotterSettings::paper`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bed {
    pub width_mm: f64,
    pub height_mm: f64,
    pub origin: Corner,
}

/// Per-axis values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axes {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Axes {
    pub fn to_array(self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
}

/// The GRBL 1.1 settings that shape motion and the laser, named after their `$` numbers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GrblSettings {
    /// Serial speed of the controller.
    pub baud: u32,
    /// `$110`–`$112`, mm/min (also the G0 rate).
    pub max_rate_mm_min: Axes,
    /// `$120`–`$122`, mm/s².
    pub acceleration_mm_s2: Axes,
    /// `$11`, mm.
    pub junction_deviation_mm: f64,
    /// `$12`, mm.
    pub arc_tolerance_mm: f64,
    /// `$30`: the S value of full power.
    pub spindle_max: f64,
    /// `$31`.
    pub spindle_min: f64,
    /// `$32`.
    pub laser_mode: bool,
    /// The controller's serial receive buffer (128 on GRBL 1.1 for the Uno).
    #[serde(default = "default_rx_buffer")]
    pub rx_buffer_bytes: usize,
    /// `$100`–`$102`, steps/mm: GRBL plans in whole steps and times every step.
    #[serde(default = "default_steps_per_mm")]
    pub steps_per_mm: Axes,
    /// `$1`, ms: how long the steppers are held each time motion runs dry (255: always on).
    #[serde(default = "default_idle_lock")]
    pub stepper_idle_lock_ms: u32,
    /// `$22`: the machine has limit switches and homes with `$H` (it then powers up
    /// alarm-locked until homed or unlocked).
    #[serde(default)]
    pub homing: bool,
    /// The axes the controller's build has (`"XYZ"`, the default; `"XYZA"` for a 4-axis
    /// build): a word for any other axis is refused, as the firmware refuses it (error:20).
    #[serde(default)]
    pub axes: axes::AxisLetters,
}

fn default_rx_buffer() -> usize {
    128
}

/// GRBL's compiled-in `$100`–`$102`.
fn default_steps_per_mm() -> Axes {
    Axes {
        x: 250.0,
        y: 250.0,
        z: 250.0,
    }
}

/// GRBL's compiled-in `$1`.
fn default_idle_lock() -> u32 {
    25
}

/// Defaults for laser jobs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaserSettings {
    /// Cutting feed, mm/min.
    pub feed_mm_min: f64,
    /// Laser power in percent of `$30`.
    pub power_percent: f64,
    /// Distance kept from the bed's edges when placing a job by default.
    pub margin_mm: f64,
    /// Where the head goes when the job ends, machine mm.
    pub park_mm: [f64; 2],
}

/// A pen plotter or a cutter: GRBL with a pen lift (`[grbl]` and `[plotter.pen]`), or an
/// HP-GL plotter (`[plotter.hpgl]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlotterSettings {
    /// The sheet the pen draws on, its corner at the bed's origin: `A4`, `A3`, `letter`
    /// (landscape), or with `-portrait`. Once loaded, the profile's bed is this sheet, so
    /// every check that keeps a laser on its bed keeps the pen on the paper.
    pub paper: paper::Paper,
    /// Feed with the pen down, mm/min.
    pub draw_feed_mm_min: f64,
    /// Feed with the pen up, mm/min (a GRBL plotter's G0 runs at `$110`/`$111`, so this
    /// only shapes an HP-GL plotter's travel).
    pub travel_feed_mm_min: f64,
    /// The pen's line width, mm: the stroke of an SVG at size.
    pub pen_width_mm: f64,
    /// Distance kept from the paper's edges when placing a drawing by default.
    pub margin_mm: f64,
    /// Where the pen goes, up, when the job ends (mm from the paper's origin corner).
    pub park_mm: [f64; 2],
    #[serde(default)]
    pub pen: Option<PenLift>,
    #[serde(default)]
    pub hpgl: Option<HpglSettings>,
}

/// How a GRBL plotter lifts its pen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PenMode {
    /// A hobby servo on the spindle PWM: `M3 S<up>` / `M3 S<down>`, then a settle dwell.
    /// Needs laser mode off (`$32=0`): in laser mode GRBL cuts the PWM on every G0.
    Servo,
    /// A Z axis: `G0 Z<up>` / `G1 Z<down> F<z_feed>`.
    Z,
    /// A solenoid on the spindle enable: `M3` down, `M5` up, then a settle dwell.
    Spindle,
}

/// A GRBL plotter's pen lift.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PenLift {
    pub mode: PenMode,
    /// Pen up: the S value (servo) or the Z height, mm (z); unused for spindle.
    #[serde(default)]
    pub up: f64,
    /// Pen down: the S value (servo) or the Z height, mm (z); unused for spindle.
    #[serde(default)]
    pub down: f64,
    /// Dwell after each pen move, seconds (servo and spindle: the pen's travel time).
    #[serde(default)]
    pub settle_s: f64,
    /// Feed lowering the pen (z), mm/min.
    #[serde(default)]
    pub z_feed_mm_min: Option<f64>,
}

/// An HP-GL plotter or cutter (Roland DXY, Graphtec class).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HpglSettings {
    /// Plotter units per mm (40: 0.025 mm each).
    pub units_per_mm: f64,
    /// The pen carriage's acceleration, mm/s², for the time model.
    pub acceleration_mm_s2: f64,
    /// Seconds per pen lift or drop.
    pub pen_switch_s: f64,
    /// Serial speed, for the transfer time.
    pub baud: u32,
}

/// An embroidery hoop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hoop {
    pub name: String,
    pub width_mm: f64,
    pub height_mm: f64,
}

/// An embroidery machine.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmbroiderySettings {
    /// Hoops the machine takes; the first is the default.
    pub hoops: Vec<Hoop>,
    /// Maximum sewing speed.
    pub stitches_per_minute: f64,
    /// Longest stitch the machine sews (longer ones are split).
    pub max_stitch_mm: f64,
    /// Seconds per trim and per colour change.
    pub trim_seconds: f64,
    pub color_change_seconds: f64,
    /// File formats the machine reads (`dst`, `pes`).
    pub formats: Vec<String>,
}

/// A linear springback model for one bend direction: `commanded = a · target + b`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearSpringback {
    pub a: f64,
    pub b_deg: f64,
}

/// Springback per bend sign, and the smallest bend the wire keeps at all.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Springback {
    pub positive: LinearSpringback,
    pub negative: LinearSpringback,
    pub min_kept_deg: f64,
}

/// How a GRBL-driven bender's axes map onto the bender.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WireAxes {
    /// Axis letter that feeds wire (units: mm of wire).
    pub feed: String,
    /// Axis letter that swings the bend pin (units: degrees, or mm when `bend_mm_per_deg` is set).
    pub bend: String,
    /// Axis letter that retracts the pin to pass to the other side.
    pub retract: String,
    /// Axis letter that rotates the wire about its own axis (3-D benders).
    #[serde(default)]
    pub rotate: Option<String>,
    /// When the bend axis is calibrated in mm, mm of axis travel per degree of pin swing.
    #[serde(default)]
    pub bend_mm_per_deg: Option<f64>,
    /// Retract travel, in that axis's units.
    pub retract_travel: f64,
}

/// A CNC wire bender.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WireSettings {
    pub wire_diameter_mm: f64,
    /// Shortest straight feed between two bends (the pin geometry).
    pub min_feed_mm: f64,
    /// Largest bend the pin can make, degrees.
    pub max_bend_deg: f64,
    /// Smallest bend step the machine resolves, degrees.
    pub bend_resolution_deg: f64,
    pub springback: Springback,
    pub feed_speed_mm_s: f64,
    pub bend_speed_deg_s: f64,
    /// Fixed time per bend (pin in/out, settle), seconds.
    pub bend_overhead_s: f64,
    /// Extra straight wire at each end for holding and cutting.
    pub lead_in_mm: f64,
    pub lead_out_mm: f64,
    /// Whether the bender can rotate the wire (needed for `--hop`).
    pub three_d: bool,
    #[serde(default)]
    pub axes: Option<WireAxes>,
}

/// The profiles shipped in `machines/`, compiled in.
const BUILTIN: &[(&str, &str)] = &[
    (
        "generic-grbl-laser",
        include_str!("../../machines/generic-grbl-laser.toml"),
    ),
    (
        "ortur-lm2-pro",
        include_str!("../../machines/ortur-lm2-pro.toml"),
    ),
    ("xtool-d1", include_str!("../../machines/xtool-d1.toml")),
    (
        "grbl-servo-plotter",
        include_str!("../../machines/grbl-servo-plotter.toml"),
    ),
    (
        "grbl-z-plotter",
        include_str!("../../machines/grbl-z-plotter.toml"),
    ),
    (
        "hpgl-plotter",
        include_str!("../../machines/hpgl-plotter.toml"),
    ),
    (
        "brother-se600",
        include_str!("../../machines/brother-se600.toml"),
    ),
    (
        "brother-pe800",
        include_str!("../../machines/brother-pe800.toml"),
    ),
    (
        "tajima-commercial",
        include_str!("../../machines/tajima-commercial.toml"),
    ),
    ("diwire", include_str!("../../machines/diwire.toml")),
    (
        "diy-grbl-bender",
        include_str!("../../machines/diy-grbl-bender.toml"),
    ),
];

impl Profile {
    /// Parses and validates a profile; `path` labels errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ProfileError> {
        let de = toml::Deserializer::parse(text).map_err(|e| ProfileError::Syntax {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let profile: Profile = serde_path_to_error::deserialize(de).map_err(|e| {
            let field = e.path().to_string();
            let inner = e.into_inner();
            ProfileError::Field {
                path: path.to_path_buf(),
                field,
                message: inner.message().to_string(),
            }
        })?;
        profile
            .validate()
            .map_err(|(field, message)| ProfileError::Field {
                path: path.to_path_buf(),
                field,
                message,
            })?;
        if let Some(p) = profile.plotter {
            let paper = p.paper;
            return profile
                .on_paper(paper)
                .map_err(|message| ProfileError::Field {
                    path: path.to_path_buf(),
                    field: "plotter.paper".into(),
                    message,
                });
        }
        Ok(profile)
    }

    /// A plotter profile whose bed is `paper`, its corner at the machine's origin: refused when
    /// the sheet is larger than the machine's travel (its `[bed]`) or leaves the park position
    /// off the sheet.
    pub fn on_paper(mut self, paper: paper::Paper) -> Result<Profile, String> {
        let Some(mut plotter) = self.plotter else {
            return Err(format!("{} is not a plotter", self.name));
        };
        let travel = self.travel_mm();
        let [w, h] = paper.size_mm();
        if w > travel[0] + 1e-9 || h > travel[1] + 1e-9 {
            return Err(format!(
                "{paper} ({w} x {h} mm) is larger than the machine's {} x {} mm travel",
                travel[0], travel[1]
            ));
        }
        let [px, py] = plotter.park_mm;
        if px > w || py > h {
            return Err(format!(
                "the park position {px},{py} lies off {paper} ({w} x {h} mm)"
            ));
        }
        plotter.paper = paper;
        self.plotter = Some(plotter);
        self.travel = Some(travel);
        let bed = self.bed.as_mut().expect("plotter profiles have a bed");
        bed.width_mm = w;
        bed.height_mm = h;
        Ok(self)
    }

    /// Where a job goes on the bed by default, mm from the origin corner: a laser's or a
    /// plotter's margin (0 for the others).
    pub fn margin_mm(&self) -> f64 {
        match (self.laser, self.plotter) {
            (Some(l), _) => l.margin_mm,
            (_, Some(p)) => p.margin_mm,
            _ => 0.0,
        }
    }

    /// The profile as its file gives it: a plotter's bed back to the machine's travel.
    pub fn as_written(&self) -> Profile {
        let mut p = self.clone();
        if let (Some(bed), Some([w, h])) = (p.bed.as_mut(), p.travel.take()) {
            bed.width_mm = w;
            bed.height_mm = h;
        }
        p
    }

    /// The machine's reach: its `[bed]` as written (a plotter's bed is its paper once loaded).
    pub fn travel_mm(&self) -> [f64; 2] {
        self.travel
            .unwrap_or_else(|| self.bed.map_or([0.0, 0.0], |b| [b.width_mm, b.height_mm]))
    }

    /// Reads a profile file.
    pub fn read(path: &Path) -> Result<Self, ProfileError> {
        let text = std::fs::read_to_string(path).map_err(|source| ProfileError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml(&text, path)
    }

    /// A built-in profile by name, or a profile file by path (anything containing a path
    /// separator or ending in `.toml`).
    pub fn load(name_or_path: &str) -> Result<Self, ProfileError> {
        if name_or_path.ends_with(".toml") || name_or_path.contains(std::path::MAIN_SEPARATOR) {
            return Self::read(Path::new(name_or_path));
        }
        let (name, text) = BUILTIN
            .iter()
            .find(|(name, _)| *name == name_or_path)
            .ok_or_else(|| ProfileError::Unknown(name_or_path.to_string()))?;
        Self::from_toml(text, &Path::new("machines").join(format!("{name}.toml")))
    }

    /// Every built-in profile, validated.
    pub fn builtin() -> Vec<Profile> {
        BUILTIN
            .iter()
            .map(|(name, _)| Self::load(name).expect("built-in profiles are valid"))
            .collect()
    }

    /// Names of the built-in profiles.
    pub fn builtin_names() -> impl Iterator<Item = &'static str> {
        BUILTIN.iter().map(|(name, _)| *name)
    }

    /// Requires the profile to be of `kind`, for commands that only make sense on one kind.
    pub fn expect_kind(&self, kind: Kind) -> Result<(), ProfileError> {
        if self.kind == kind {
            Ok(())
        } else {
            Err(ProfileError::Field {
                path: PathBuf::from(&self.name),
                field: "kind".into(),
                message: format!(
                    "this command needs {} profile, not {}",
                    kind.with_article(),
                    self.kind.with_article()
                ),
            })
        }
    }

    /// A one-line summary of the work area and speed, for `sld machines`.
    pub fn summary(&self) -> String {
        match self.kind {
            Kind::Laser => {
                let bed = self.bed.expect("validated");
                let g = self.grbl.expect("validated");
                format!(
                    "bed {}×{} mm, {} mm/min max",
                    bed.width_mm, bed.height_mm, g.max_rate_mm_min.x
                )
            }
            Kind::Plotter => {
                let p = self.plotter.expect("validated");
                let lift: String = match (p.pen, p.hpgl) {
                    (Some(pen), _) => match pen.mode {
                        PenMode::Servo => "GRBL, servo pen".into(),
                        PenMode::Z => "GRBL, Z-axis pen".into(),
                        PenMode::Spindle => "GRBL, solenoid pen".into(),
                    },
                    _ => "HP-GL".into(),
                };
                format!(
                    "{} paper, {} mm/min drawing, {lift}",
                    p.paper, p.draw_feed_mm_min
                )
            }
            Kind::Embroidery => {
                let e = self.embroidery.as_ref().expect("validated");
                let hoops: Vec<String> = e
                    .hoops
                    .iter()
                    .map(|h| format!("{}×{}", h.width_mm, h.height_mm))
                    .collect();
                format!(
                    "hoops {} mm, {} spm",
                    hoops.join(", "),
                    e.stitches_per_minute
                )
            }
            Kind::Wire => {
                let w = self.wire.as_ref().expect("validated");
                format!(
                    "{} mm wire, bends ±{}°, min feed {} mm{}",
                    w.wire_diameter_mm,
                    w.max_bend_deg,
                    w.min_feed_mm,
                    if self.grbl.is_some() { ", GRBL" } else { "" }
                )
            }
        }
    }
}

/// A `$$` line that could not be used.
#[derive(Debug, thiserror::Error)]
#[error("{path}: line {line}: {message}")]
pub struct DumpError {
    pub path: PathBuf,
    pub line: usize,
    pub message: String,
}

impl GrblSettings {
    /// Applies a `$$` dump as GRBL prints it (`$110=500.000`, one per line; `ok`, blank lines,
    /// `[…]` messages, the banner and the `$$` echo of a terminal capture are skipped). Settings that do not shape motion are ignored.
    pub fn apply_dump(&mut self, text: &str, path: &Path) -> Result<(), DumpError> {
        for (i, raw) in text.lines().enumerate() {
            let line = raw.trim();
            // A terminal capture also holds the banner and the `$$` command itself.
            if line.is_empty()
                || line == "ok"
                || line == "$$"
                || line.starts_with('[')
                || line.starts_with("Grbl ")
            {
                continue;
            }
            let fail = |message: String| DumpError {
                path: path.to_path_buf(),
                line: i + 1,
                message,
            };
            let body = line
                .strip_prefix('$')
                .ok_or_else(|| fail(format!("expected `$n=value`, found {line:?}")))?;
            let (key, value) = body
                .split_once('=')
                .ok_or_else(|| fail(format!("expected `$n=value`, found {line:?}")))?;
            // Some senders append a description: `$110=500.000 (x max rate, mm/min)`.
            let value = value.split_whitespace().next().unwrap_or("");
            let number: f64 = value
                .parse()
                .map_err(|_| fail(format!("${key} has no number: {value:?}")))?;
            let key: u32 = key
                .parse()
                .map_err(|_| fail(format!("`${key}` is not a setting number")))?;
            let positive = |v: f64| {
                if v > 0.0 {
                    Ok(v)
                } else {
                    Err(fail(format!("${key}={v} must be positive")))
                }
            };
            match key {
                1 if (0.0..=255.0).contains(&number) && number.fract() == 0.0 => {
                    self.stepper_idle_lock_ms = number as u32
                }
                1 => return Err(fail(format!("$1={number} must be a whole number 0-255"))),
                11 => self.junction_deviation_mm = positive(number)?,
                12 => self.arc_tolerance_mm = positive(number)?,
                30 => self.spindle_max = positive(number)?,
                31 => self.spindle_min = number,
                32 => self.laser_mode = number != 0.0,
                22 => self.homing = number != 0.0,
                110 => self.max_rate_mm_min.x = positive(number)?,
                111 => self.max_rate_mm_min.y = positive(number)?,
                112 => self.max_rate_mm_min.z = positive(number)?,
                120 => self.acceleration_mm_s2.x = positive(number)?,
                121 => self.acceleration_mm_s2.y = positive(number)?,
                122 => self.acceleration_mm_s2.z = positive(number)?,
                100 => self.steps_per_mm.x = positive(number)?,
                101 => self.steps_per_mm.y = positive(number)?,
                102 => self.steps_per_mm.z = positive(number)?,
                _ => {}
            }
        }
        Ok(())
    }
}

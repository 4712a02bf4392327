//! Embroidery: the drawing's one curve sewn as one uninterrupted stitch path — no trims, no
//! jumps — in running, bean or satin stitch, written as DST or PES.
//!
//! Coordinates: the plan is in mm, y down (the image's and PES's sense), the design centred on
//! the hoop's centre. Files store 0.1 mm units; their origin is the first stitch, so no file
//! starts with a jump from the hoop centre (machines centre the design from its extents:
//! Brother's always do; on a Tajima-style machine, frame to the start point before sewing).

pub mod dst;
pub mod estimate;
pub mod palette;
pub mod pes;
pub mod preview;
pub mod stitch;

use glam::DVec2;

use crate::drawing::Drawing;
use crate::machine::{EmbroiderySettings, Hoop, Kind, Profile, ProfileError};
use crate::place;
use crate::place::Placement;

pub use stitch::{StitchOptions, Style, Underlay};

/// What the machine does at a record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    Stitch,
    Jump,
    Trim,
    ColorChange,
}

/// One record of a stitch file: an absolute position in 0.1 mm units (y down).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Record {
    pub x: i32,
    pub y: i32,
    pub command: Command,
}

/// A design as files hold it: records and the threads of its colour blocks.
#[derive(Debug, Clone, PartialEq)]
pub struct Pattern {
    pub records: Vec<Record>,
    /// Palette index (1–64, Brother's thread chart) of each colour block.
    pub threads: Vec<u8>,
    pub label: String,
}

/// Units per mm in the files.
pub const UNITS_PER_MM: f64 = 10.0;
/// The shortest stitch sld sews (thread is about 0.3 mm thick), in units.
pub const MIN_STITCH_UNITS: f64 = 3.0;

impl Pattern {
    /// Quantizes a stitch path (mm) to file units, merging stitches under 0.3 mm into the next
    /// and splitting any longer than `max_stitch_mm` into equal stitches.
    pub fn from_stitches(points: &[DVec2], max_stitch_mm: f64, thread: u8, label: &str) -> Self {
        let max_units = (max_stitch_mm * UNITS_PER_MM).floor();
        let mut records: Vec<Record> = Vec::with_capacity(points.len());
        let quantized: Vec<(i32, i32)> = points
            .iter()
            .map(|p| {
                (
                    (p.x * UNITS_PER_MM).round() as i32,
                    (p.y * UNITS_PER_MM).round() as i32,
                )
            })
            .collect();
        let last = quantized.len().saturating_sub(1);
        for (i, &(x, y)) in quantized.iter().enumerate() {
            let Some(prev) = records.last().copied() else {
                records.push(Record {
                    x,
                    y,
                    command: Command::Stitch,
                });
                continue;
            };
            let (dx, dy) = (f64::from(x - prev.x), f64::from(y - prev.y));
            let length = dx.hypot(dy);
            if length < MIN_STITCH_UNITS {
                // Too short: skip it, unless it is the end, which then replaces the last point.
                if i == last && records.len() > 1 {
                    let prev2 = records[records.len() - 2];
                    if f64::from(x - prev2.x).hypot(f64::from(y - prev2.y)) >= MIN_STITCH_UNITS {
                        records.pop();
                        records.push(Record {
                            x,
                            y,
                            command: Command::Stitch,
                        });
                    }
                }
                continue;
            }
            let pieces = (length / max_units).ceil().max(1.0) as i32;
            for k in 1..=pieces {
                records.push(Record {
                    x: prev.x
                        + ((x - prev.x) as f64 * f64::from(k) / f64::from(pieces)).round() as i32,
                    y: prev.y
                        + ((y - prev.y) as f64 * f64::from(k) / f64::from(pieces)).round() as i32,
                    command: Command::Stitch,
                });
            }
        }
        Pattern {
            records,
            threads: vec![thread],
            label: label.to_string(),
        }
    }

    /// `(min x, min y, max x, max y)` over all records, in units.
    pub fn extents(&self) -> (i32, i32, i32, i32) {
        self.records.iter().fold(
            (i32::MAX, i32::MAX, i32::MIN, i32::MIN),
            |(a, b, c, d), r| (a.min(r.x), b.min(r.y), c.max(r.x), d.max(r.y)),
        )
    }

    pub fn stitches(&self) -> usize {
        self.records
            .iter()
            .filter(|r| r.command == Command::Stitch)
            .count()
    }

    /// The label as both formats store it: printable ASCII, at most 16 characters.
    pub fn file_label(&self) -> String {
        self.label
            .chars()
            .filter(|c| c.is_ascii_graphic() || *c == ' ')
            .take(16)
            .collect()
    }

    /// The same design with its first record at the origin (how the files store it).
    pub fn from_origin(&self) -> Pattern {
        let (ox, oy) = self.records.first().map_or((0, 0), |r| (r.x, r.y));
        Pattern {
            records: self
                .records
                .iter()
                .map(|r| Record {
                    x: r.x - ox,
                    y: r.y - oy,
                    ..*r
                })
                .collect(),
            ..self.clone()
        }
    }
}

/// Why a design cannot be made or read.
#[derive(Debug, thiserror::Error)]
pub enum EmbroideryError {
    #[error(transparent)]
    Profile(#[from] ProfileError),
    #[error(transparent)]
    Place(#[from] place::PlaceError),
    #[error("{profile} has no hoop named {name:?} (it has {known})")]
    NoHoop {
        profile: String,
        name: String,
        known: String,
    },
    #[error(
        "the design is {w:.1} × {h:.1} mm with its stitches, larger than the {hoop} hoop \
         ({hw} × {hh} mm); it fits at {fit_w:.1} × {fit_h:.1} mm (--width-mm {fit_w:.1})"
    )]
    TooBig {
        w: f64,
        h: f64,
        hoop: String,
        hw: f64,
        hh: f64,
        fit_w: f64,
        fit_h: f64,
    },
    #[error("{0}")]
    Option(String),
    #[error("{path}: {message}")]
    Read { path: String, message: String },
}

/// The design's stitches on the hoop.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Needle points in mm, y down, relative to the hoop's centre.
    pub stitches: Vec<DVec2>,
    /// The curve they follow, densely sampled, in the same frame.
    pub centreline: Vec<DVec2>,
    pub hoop: Hoop,
    /// The design's extent with the satin's width, mm.
    pub size_mm: [f64; 2],
    pub settings: EmbroiderySettings,
}

impl Plan {
    pub fn pattern(&self, thread: u8, label: &str) -> Pattern {
        Pattern::from_stitches(&self.stitches, self.settings.max_stitch_mm, thread, label)
    }
}

/// Margin left free on each side of the hoop when no size is given, mm.
const DEFAULT_MARGIN_MM: f64 = 5.0;

/// Samples of the centreline per mm (dense enough for 0.2 mm tolerance checks and normals).
const SAMPLES_PER_MM: f64 = 10.0;

/// The curve at its size, centred on the hoop: dense points (mm, y down) and, with a varying
/// width, the stroke's full width at each.
fn centreline(
    drawing: &Drawing,
    placement: &Placement,
) -> Result<(Vec<DVec2>, Option<Vec<f64>>), EmbroideryError> {
    let (to_mm, mm_per_px) = place::mm_transform(drawing, placement)?;
    // mm_transform is y up; embroidery keeps the image's y down.
    let to_mm = kurbo::Affine::scale_non_uniform(1.0, -1.0) * to_mm;
    let curve = &drawing.curve;
    let length_mm = curve.length() * drawing.source.scale * mm_per_px;
    let n = ((length_mm * SAMPLES_PER_MM).ceil() as usize).max(2 * curve.spans().max(1));
    let mut points = Vec::with_capacity(n + 1);
    let mut widths = curve.widths().map(|_| Vec::with_capacity(n + 1));
    for i in 0..=n {
        let c = curve.eval_full(i as f64 / n as f64);
        let p = drawing.source.to_source(c.position);
        let q = to_mm * kurbo::Point::new(p.x, p.y);
        points.push(DVec2::new(q.x, q.y));
        if let (Some(w), Some(r)) = (widths.as_mut(), c.width) {
            w.push(2.0 * r * drawing.source.scale * mm_per_px);
        }
    }
    Ok((points, widths))
}

/// Plans the stitches of `drawing` on `profile` (an embroidery machine).
pub fn plan(
    drawing: &Drawing,
    profile: &Profile,
    placement: &Placement,
    hoop_name: Option<&str>,
    options: &StitchOptions,
) -> Result<Plan, EmbroideryError> {
    profile.expect_kind(Kind::Embroidery)?;
    let settings = profile
        .embroidery
        .clone()
        .expect("an embroidery profile has [embroidery]");
    let hoop = match hoop_name {
        None => settings.hoops[0].clone(),
        Some(name) => settings
            .hoops
            .iter()
            .find(|h| h.name == name)
            .cloned()
            .ok_or_else(|| EmbroideryError::NoHoop {
                profile: profile.name.clone(),
                name: name.to_string(),
                known: settings
                    .hoops
                    .iter()
                    .map(|h| h.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })?,
    };
    options.validate().map_err(EmbroideryError::Option)?;
    let mut placement = *placement;
    if placement.width_mm.is_none() && placement.height_mm.is_none() {
        // Fill the hoop less a margin; the satin's width is added below and checked.
        let (unit, _) = centreline(
            drawing,
            &Placement {
                width_mm: Some(1.0),
                ..placement
            },
        )?;
        let (lo, hi) = crate::curve::bounds_of(&unit);
        let span = hi - lo;
        let room_w = hoop.width_mm - 2.0 * DEFAULT_MARGIN_MM;
        let room_h = hoop.height_mm - 2.0 * DEFAULT_MARGIN_MM;
        let k = (room_w / span.x.max(1e-9)).min(room_h / span.y.max(1e-9));
        placement.width_mm = Some(k * span.x);
    }
    let (points, widths) = centreline(drawing, &placement)?;
    let stitches = stitch::plan(&points, widths.as_deref(), options);
    let (lo, hi) = crate::curve::bounds_of(&stitches);
    // Centre the stitched design (satin included) on the hoop.
    let centre = 0.5 * (lo + hi);
    let stitches: Vec<DVec2> = stitches.into_iter().map(|p| p - centre).collect();
    let size = hi - lo;
    if size.x > hoop.width_mm + 1e-9 || size.y > hoop.height_mm + 1e-9 {
        let k = (hoop.width_mm / size.x).min(hoop.height_mm / size.y);
        let (clo, chi) = crate::curve::bounds_of(&points);
        return Err(EmbroideryError::TooBig {
            w: size.x,
            h: size.y,
            hoop: hoop.name.clone(),
            hw: hoop.width_mm,
            hh: hoop.height_mm,
            fit_w: ((chi.x - clo.x) * k * 10.0).floor() / 10.0,
            fit_h: ((chi.y - clo.y) * k * 10.0).floor() / 10.0,
        });
    }
    Ok(Plan {
        stitches,
        centreline: points.into_iter().map(|p| p - centre).collect(),
        hoop,
        size_mm: [size.x, size.y],
        settings,
    })
}

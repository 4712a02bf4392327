//! GRBL 1.1 laser G-code from a placed path.
//!
//! A template (`gcode-templates/grbl-laser.gcode`, or the user's own) gives the header and
//! footer around a `{{job}}` line, with placeholders `{source}`, `{machine}`, `{mode}` (M4 or
//! M3), `{power}` (the S value), `{power_percent}`, `{feed}`, `{passes}` and the bounds
//! `{min_x}` … `{max_y}`. Whatever the template says, the job itself always ends with `M5` and
//! a `G0` to the park position: safety does not depend on a template.
//!
//! Each pass is a `G0` to the start (the laser is off during G0 in laser mode), an optional Z
//! step down, then the whole curve as `G1` moves flattened within the tolerance; the first
//! `G1` carries F and S, the rest are modal. Lines stay under GRBL's 79 characters, numbers
//! have at most 3 decimals and never `-0`, and the same input always gives the same bytes.

use glam::DVec2;
use kurbo::BezPath;

use super::arcs::Piece;
use crate::decimal::fixed3;
use crate::machine::Profile;

/// The template shipped with sld.
pub const DEFAULT_TEMPLATE: &str = include_str!("../../gcode-templates/grbl-laser.gcode");

/// Job settings.
#[derive(Debug, Clone, PartialEq)]
pub struct LaserJob {
    pub feed_mm_min: f64,
    /// Percent of the profile's `$30`.
    pub power_percent: f64,
    /// M3 instead of M4 (dynamic power, off at standstill: better for engraving).
    pub constant_power: bool,
    pub passes: usize,
    /// Lowered per pass after the first (mm), for cutting thicker stock; 0 for none.
    pub z_step_mm: f64,
    /// Flattening tolerance, mm.
    pub tolerance_mm: f64,
    /// G2/G3 arcs instead of G1 polylines.
    pub arcs: bool,
    pub source: String,
}

/// Errors building a job.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GcodeError {
    #[error("template has no `{{{{job}}}}` line")]
    NoJobLine,
    #[error("{0}")]
    Setting(String),
}

/// Renders the job for `profile` (a laser profile with `[grbl]` and `[laser]`).
pub fn laser_gcode(
    path: &BezPath,
    profile: &Profile,
    job: &LaserJob,
    template: &str,
) -> Result<String, GcodeError> {
    let grbl = profile
        .grbl
        .ok_or_else(|| GcodeError::Setting("the profile has no [grbl] settings".into()))?;
    let laser = profile
        .laser
        .ok_or_else(|| GcodeError::Setting("the profile has no [laser] settings".into()))?;
    check_motion(job.feed_mm_min, job.passes, job.tolerance_mm)?;
    if !(0.0..=100.0).contains(&job.power_percent) {
        return Err(GcodeError::Setting(format!(
            "--power {} must be between 0 and 100 %",
            job.power_percent
        )));
    }
    let (head, foot) = template
        .split_once("{{job}}")
        .ok_or(GcodeError::NoJobLine)?;
    let s_value =
        grbl.spindle_min + (grbl.spindle_max - grbl.spindle_min) * job.power_percent / 100.0;
    let mode = if job.constant_power { "M3" } else { "M4" };
    let (start, pieces) = moves_of(path, job.tolerance_mm, job.arcs);
    let (lo, hi) = extent(start, &pieces);
    let fill = |t: &str| {
        t.replace("{source}", &sanitize(&job.source))
            .replace("{machine}", &sanitize(&profile.name))
            .replace("{mode}", mode)
            .replace("{power}", &fixed3(s_value))
            .replace("{power_percent}", &fixed3(job.power_percent))
            .replace("{feed}", &fixed3(job.feed_mm_min))
            .replace("{passes}", &job.passes.to_string())
            .replace("{min_x}", &fixed3(lo[0]))
            .replace("{min_y}", &fixed3(lo[1]))
            .replace("{max_x}", &fixed3(hi[0]))
            .replace("{max_y}", &fixed3(hi[1]))
    };
    let mut out = String::new();
    push_lines(&mut out, &fill(head));
    for pass in 0..job.passes {
        out.push_str(&format!("G0 X{} Y{}\n", fixed3(start.x), fixed3(start.y)));
        if job.z_step_mm > 0.0 && pass > 0 {
            let z = -job.z_step_mm * pass as f64;
            out.push_str(&format!("G1 Z{} F{}\n", fixed3(z), fixed3(job.feed_mm_min)));
        }
        let mut moves = MoveWriter::new(start);
        let first = format!(" F{} S{}", fixed3(job.feed_mm_min), fixed3(s_value));
        for (i, piece) in pieces.iter().enumerate() {
            moves.write(&mut out, piece, if i == 0 { &first } else { "" });
        }
    }
    push_lines(&mut out, &fill(foot));
    out.push_str("M5\n");
    if job.z_step_mm > 0.0 && job.passes > 1 {
        out.push_str("G0 Z0\n");
    }
    out.push_str(&format!(
        "G0 X{} Y{}\n",
        fixed3(laser.park_mm[0]),
        fixed3(laser.park_mm[1])
    ));
    Ok(out)
}

/// The checks every G-code job makes of its feed, passes and tolerance.
pub(super) fn check_motion(
    feed_mm_min: f64,
    passes: usize,
    tolerance_mm: f64,
) -> Result<(), GcodeError> {
    if !(feed_mm_min > 0.0 && feed_mm_min.is_finite()) {
        return Err(GcodeError::Setting(format!(
            "--feed {feed_mm_min} must be positive"
        )));
    }
    if passes == 0 {
        return Err(GcodeError::Setting("--passes must be at least 1".into()));
    }
    if tolerance_mm.is_nan() || tolerance_mm <= 0.0 {
        return Err(GcodeError::Setting("--tolerance must be positive".into()));
    }
    Ok(())
}

/// The path as a start point and G1 lines, or G2/G3 arcs where they fit, within `tolerance`.
pub(super) fn moves_of(path: &BezPath, tolerance: f64, arcs: bool) -> (DVec2, Vec<Piece>) {
    if arcs {
        super::arcs::fit(path, tolerance)
    } else {
        let points = flatten(path, tolerance);
        let ends = points[1..].iter().map(|&end| Piece::Line { end });
        (points[0], ends.collect())
    }
}

/// The bounding box of the moves, for the template's bounds placeholders.
fn extent(start: DVec2, pieces: &[Piece]) -> ([f64; 2], [f64; 2]) {
    let mut from = start;
    let mut points = vec![start];
    for p in pieces {
        points.extend(super::arcs::sample_piece(from, p, 8));
        from = p.end();
    }
    let (lo, hi) = crate::curve::bounds_of(&points);
    ([lo.x, lo.y], [hi.x, hi.y])
}

/// Writes moves with modal G1/G2/G3, numbers as GRBL will read them: arc centres are given
/// from the start point as written (rounded), so GRBL's radius check sees what we meant.
pub(super) struct MoveWriter {
    /// The last point as written (3 decimals).
    at: DVec2,
    mode: Option<&'static str>,
}

impl MoveWriter {
    pub(super) fn new(start: DVec2) -> Self {
        MoveWriter {
            at: rounded(start),
            mode: None,
        }
    }

    /// Writes one move with `words` (such as ` F1000 S500`) at its end.
    pub(super) fn write(&mut self, out: &mut String, piece: &Piece, words: &str) {
        let end = rounded(piece.end());
        let (code, extra) = match *piece {
            Piece::Line { .. } => ("G1", String::new()),
            Piece::Arc { centre, ccw, .. } => {
                let ij = centre - self.at;
                (
                    if ccw { "G3" } else { "G2" },
                    format!(" I{} J{}", fixed3(ij.x), fixed3(ij.y)),
                )
            }
        };
        let mut line = String::new();
        if self.mode != Some(code) {
            line.push_str(code);
            line.push(' ');
            self.mode = Some(code);
        }
        line.push_str(&format!(
            "X{} Y{}{extra}{words}",
            fixed3(end.x),
            fixed3(end.y)
        ));
        out.push_str(&line);
        out.push('\n');
        self.at = end;
    }
}

fn rounded(p: DVec2) -> DVec2 {
    let r = |v: f64| fixed3(v).parse::<f64>().expect("fixed3 prints a number");
    DVec2::new(r(p.x), r(p.y))
}

/// Appends template text line by line with `\n` endings, skipping blank lines.
pub(super) fn push_lines(out: &mut String, text: &str) {
    for line in text.lines() {
        let line = line.trim_end();
        if !line.is_empty() {
            out.push_str(line);
            out.push('\n');
        }
    }
}

/// Comments must not open or close other comments, nor run past GRBL's line limit.
pub(super) fn sanitize(s: &str) -> String {
    s.chars()
        .filter(|c| !matches!(c, '(' | ')' | ';' | '\n' | '\r'))
        .take(40)
        .collect()
}

/// The path as G1 targets within `tolerance`: its polyline without the points that print the
/// same at 3 decimals as the one before (they would be zero-length moves).
pub fn flatten(path: &BezPath, tolerance: f64) -> Vec<DVec2> {
    let mut points: Vec<DVec2> = Vec::new();
    for q in crate::geom::polyline(path, tolerance) {
        let same = |l: &DVec2| fixed3(l.x) == fixed3(q.x) && fixed3(l.y) == fixed3(q.y);
        if !points.last().is_some_and(same) {
            points.push(q);
        }
    }
    points
}

/// Errors of [`drawing_job`].
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error(transparent)]
    Place(#[from] crate::place::PlaceError),
    #[error(transparent)]
    Gcode(#[from] GcodeError),
    #[error(transparent)]
    Profile(#[from] crate::machine::ProfileError),
}

/// A drawing placed on a laser profile's bed and rendered as G-code: what `sld export
/// --format gcode` writes and what `sld estimate drawing.sld.json` times.
pub fn drawing_job(
    drawing: &crate::drawing::Drawing,
    profile: &Profile,
    placement: &crate::place::Placement,
    job: &LaserJob,
    template: &str,
) -> Result<String, JobError> {
    profile.expect_kind(crate::machine::Kind::Laser)?;
    let (path, tolerance_mm) = placed(drawing, profile, placement, job.tolerance_mm)?;
    let half = LaserJob {
        tolerance_mm,
        ..job.clone()
    };
    Ok(laser_gcode(&path, profile, &half, template)?)
}

/// The drawing on the profile's bed (its margin from the origin corner unless `placement`
/// says where), within `tolerance_mm` in all: half for fitting the curve, half (returned) for
/// flattening it.
pub(super) fn placed(
    drawing: &crate::drawing::Drawing,
    profile: &Profile,
    placement: &crate::place::Placement,
    tolerance_mm: f64,
) -> Result<(BezPath, f64), JobError> {
    let bed = profile.bed.ok_or_else(|| {
        GcodeError::Setting(format!("{}: the profile has no [bed]", profile.name))
    })?;
    let half = tolerance_mm / 2.0;
    Ok((
        crate::place::place(drawing, &bed, placement, profile.margin_mm(), half)?,
        half,
    ))
}

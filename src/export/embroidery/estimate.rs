//! What a design costs on a machine: stitches, time, thread.
//!
//! Time: each stitch takes one needle cycle at the machine's top speed, longer when the frame
//! must travel more than it can in one cycle (taken as 4 mm, beyond which home machines slow
//! down), plus the profile's seconds per trim and per colour change. Thread: the top thread
//! follows every stitch and wraps the fabric at each penetration (about 1 mm for a 0.5 mm
//! fabric); the bobbin thread lies along running stitches, and along about 40 % of a satin
//! (the top thread is pulled to the back at both edges). A model, not a measurement.

use serde::Serialize;

use super::{Command, Pattern, UNITS_PER_MM};
use crate::machine::EmbroiderySettings;

/// Frame travel a machine covers in one needle cycle at full speed, mm.
const FULL_SPEED_TRAVEL_MM: f64 = 4.0;
/// Top thread per needle penetration, mm.
const TAKE_UP_MM: f64 = 1.0;
/// Bobbin thread per mm of satin stitch, relative to running stitch.
const SATIN_BOBBIN_SHARE: f64 = 0.4;

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct StitchEstimate {
    pub stitches: usize,
    pub jumps: usize,
    pub trims: usize,
    pub color_changes: usize,
    pub seconds: f64,
    pub top_thread_m: f64,
    pub bobbin_thread_m: f64,
    /// Longest and shortest stitch, mm.
    pub longest_stitch_mm: f64,
    pub shortest_stitch_mm: f64,
    pub width_mm: f64,
    pub height_mm: f64,
}

/// Estimates `pattern` on a machine; `satin` says whether it is sewn as satin (for the bobbin).
pub fn estimate(pattern: &Pattern, machine: &EmbroiderySettings, satin: bool) -> StitchEstimate {
    let cycle = 60.0 / machine.stitches_per_minute;
    let count = |c: Command| pattern.records.iter().filter(|r| r.command == c).count();
    let (mut seconds, mut sewn) = (0.0, 0.0);
    let (mut longest, mut shortest) = (0.0f64, f64::INFINITY);
    for pair in pattern.records.windows(2) {
        let length =
            f64::from(pair[1].x - pair[0].x).hypot(f64::from(pair[1].y - pair[0].y)) / UNITS_PER_MM;
        if pair[1].command == Command::Stitch {
            seconds += cycle * (length / FULL_SPEED_TRAVEL_MM).max(1.0);
            sewn += length;
            longest = longest.max(length);
            shortest = shortest.min(length);
        }
    }
    let trims = count(Command::Trim);
    let color_changes = count(Command::ColorChange);
    seconds +=
        trims as f64 * machine.trim_seconds + color_changes as f64 * machine.color_change_seconds;
    let stitches = count(Command::Stitch);
    let (min_x, min_y, max_x, max_y) = pattern.extents();
    StitchEstimate {
        stitches,
        jumps: count(Command::Jump),
        trims,
        color_changes,
        seconds,
        top_thread_m: (sewn + stitches as f64 * TAKE_UP_MM) / 1000.0,
        bobbin_thread_m: sewn * if satin { SATIN_BOBBIN_SHARE } else { 1.0 } / 1000.0,
        longest_stitch_mm: longest,
        shortest_stitch_mm: if shortest.is_finite() { shortest } else { 0.0 },
        width_mm: f64::from(max_x - min_x) / UNITS_PER_MM,
        height_mm: f64::from(max_y - min_y) / UNITS_PER_MM,
    }
}

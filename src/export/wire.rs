//! Wire bending: the placed curve as the feed-and-bend sequence a CNC wire bender runs.
//!
//! Vertices are chosen greedily along a dense polyline of the curve: each straight feed runs as
//! far as it can while the curve stays within the chord tolerance of it (so tight curves get
//! many small bends and gentle ones long feeds), and never shorter than the bender's minimum
//! feed. Bend angles are quantized to the machine's resolution with the rounding error carried
//! into the next bend (so the heading never drifts), bends the wire would not keep are merged
//! into the next, and every bend goes through the profile's springback model. The sequence is
//! then rebuilt from its target angles and compared with the drawing; crossings of the wire
//! with itself are reported, and `hop` lifts the wire over each with a rotation pair.

use glam::DVec2;
use serde::Serialize;

use crate::geom::distance_to_segment;
use crate::machine::WireSettings;

/// One row: feed, then bend (signed, counter-clockwise positive), then rotate the bend plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Bend {
    pub feed_mm: f64,
    pub bend_deg: f64,
    pub commanded_deg: f64,
    pub rotate_deg: f64,
}

/// A place where the wire crosses itself, by distance along the wire from the start.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Crossing {
    pub first_mm: f64,
    pub second_mm: f64,
    pub point: [f64; 2],
}

/// The whole plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BendPlan {
    pub start: [f64; 2],
    /// Direction of the first feed, degrees counter-clockwise from +x.
    pub heading_deg: f64,
    pub rows: Vec<Bend>,
    pub crossings: Vec<Crossing>,
    /// Distance between the rebuilt wire and the drawing, mm.
    pub max_deviation_mm: f64,
    pub mean_deviation_mm: f64,
}

/// Why a drawing cannot be bent.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WireError {
    #[error(
        "a bend of {angle:.1}° at {at_mm:.1} mm along the wire needs {commanded:.1}° of pin \
         travel, beyond this bender's {max:.1}°: draw it larger or smoother"
    )]
    BendTooSharp {
        angle: f64,
        commanded: f64,
        at_mm: f64,
        max: f64,
    },
    #[error(
        "the rebuilt wire strays {max:.2} mm from the drawing (tolerance {tolerance} mm): the \
         bender's minimum feed of {min_feed} mm is too coarse at this size (use --force to \
         write it anyway)"
    )]
    Deviation {
        max: f64,
        tolerance: f64,
        min_feed: f64,
    },
    #[error(
        "a feed of {feed:.2} mm ending {at_mm:.1} mm along the wire is shorter than this \
         bender's minimum of {min} mm (bends too close together): draw it larger or smoother"
    )]
    FeedTooShort { feed: f64, at_mm: f64, min: f64 },
    #[error("--hop needs a bender that can rotate the wire (three_d = true)")]
    NoRotation,
    #[error("the drawing is too small to bend")]
    Empty,
}

/// Rotation each side of a crossing with `hop`, degrees.
pub const HOP_DEG: f64 = 15.0;

/// The commanded pin angle for a target bend under the profile's springback.
pub fn commanded(wire: &WireSettings, target: f64) -> f64 {
    let s = &wire.springback;
    if target > 0.0 {
        s.positive.a * target + s.positive.b_deg
    } else if target < 0.0 {
        -(s.negative.a * -target + s.negative.b_deg)
    } else {
        0.0
    }
}

fn wrap_deg(a: f64) -> f64 {
    (a + 180.0).rem_euclid(360.0) - 180.0
}

/// Plans the bends of `curve` (a dense polyline in mm) within `tolerance` mm.
pub fn plan(
    curve: &[DVec2],
    wire: &WireSettings,
    tolerance: f64,
    hop: bool,
    force: bool,
) -> Result<BendPlan, WireError> {
    if hop && !wire.three_d {
        return Err(WireError::NoRotation);
    }
    if curve.len() < 2 {
        return Err(WireError::Empty);
    }
    let (heading_deg, mut rows, feed) = steer(curve, wire, tolerance)?;
    let mut at = 0.0;
    for r in &mut rows {
        at += r.feed_mm;
        if r.feed_mm < wire.min_feed_mm - 1e-9 {
            if !force {
                return Err(WireError::FeedTooShort {
                    feed: r.feed_mm,
                    at_mm: at,
                    min: wire.min_feed_mm,
                });
            }
            // `--force` trades accuracy, never a machine limit: the feed grows to the
            // minimum, and the deviation below says what that cost.
            r.feed_mm = wire.min_feed_mm;
        }
    }
    rows.push(Bend {
        feed_mm: feed,
        bend_deg: 0.0,
        commanded_deg: 0.0,
        rotate_deg: 0.0,
    });
    let mut plan = BendPlan {
        start: [curve[0].x, curve[0].y],
        heading_deg,
        rows,
        crossings: Vec::new(),
        max_deviation_mm: 0.0,
        mean_deviation_mm: 0.0,
    };
    let wire_path = rebuild(&plan);
    let (max, mean) = deviation(curve, &wire_path);
    plan.max_deviation_mm = max;
    plan.mean_deviation_mm = mean;
    if max > tolerance && !force {
        return Err(WireError::Deviation {
            max,
            tolerance,
            min_feed: wire.min_feed_mm,
        });
    }
    plan.crossings = crossings(&wire_path);
    if hop {
        add_hops(&mut plan);
    }
    Ok(plan)
}

/// Most bends one corner is split into.
const MAX_SPLIT: usize = 8;

/// The bends, by steering the wire as it is built: from the built tip and heading, aim at the
/// farthest point of the curve that a straight feed reaches within the chord tolerance (and at
/// least a minimum feed away), bend toward it by the quantized angle, feed to it. Because each
/// aim starts from where the wire really is, quantization and split corners do not add up
/// along the wire. A corner sharper than the pin can bend is taken as the largest bend the pin
/// makes, a minimum feed, and a fresh aim. Returns the first heading (degrees), the rows
/// before the last feed, and the last feed.
fn steer(
    curve: &[DVec2],
    wire: &WireSettings,
    tolerance: f64,
) -> Result<(f64, Vec<Bend>, f64), WireError> {
    let chord_tol = crate::machine::radius::CHORD_SHARE * tolerance;
    let last = curve.len() - 1;
    let res = wire.bend_resolution_deg;
    let merge_below = wire.springback.min_kept_deg.max(res / 2.0);
    // Arc length along the curve, for progress and the hairpin rule.
    let mut arc = vec![0.0; curve.len()];
    for k in 1..curve.len() {
        arc[k] = arc[k - 1] + curve[k - 1].distance(curve[k]);
    }
    // The farthest curve index a straight feed from `p` reaches, scanning from `from`.
    let target = |p: DVec2, from: usize| {
        let mut j = (from + 1).min(last);
        while j < last {
            let next = j + 1;
            let ok = (from + 1..next)
                .all(|k| distance_to_segment(curve[k], p, curve[next]) <= chord_tol);
            let long_enough = p.distance(curve[j]) >= wire.min_feed_mm;
            // A hairpin whose sides come back together ends its feed after three minimum feeds.
            if !ok && (long_enough || arc[j] - arc[from] >= 3.0 * wire.min_feed_mm) {
                break;
            }
            j = next;
        }
        j
    };
    // The largest quantized bend of `q`'s sign the pin can make.
    let largest = |q: f64| {
        let mut b = (wire.max_bend_deg / res).floor() * res;
        while b > 0.0 && commanded(wire, q.signum() * b).abs() > wire.max_bend_deg {
            b -= res;
        }
        q.signum() * b
    };
    let heading_of = |v: DVec2| v.y.atan2(v.x).to_degrees();
    let mut p = curve[0];
    let mut index = 0;
    let mut j = target(p, 0);
    let first = heading_of(curve[j] - p);
    let mut heading = first;
    let mut feed = p.distance(curve[j]);
    let mut rows = Vec::new();
    let mut along = 0.0;
    // Straight wire since the last bend.
    let mut straight = 0.0;
    // Consecutive largest-possible bends taken for one corner, and the corner's angle.
    let mut split: Option<(usize, f64)> = None;
    let too_sharp = |angle: f64, at_mm: f64| WireError::BendTooSharp {
        angle,
        commanded: commanded(wire, angle),
        at_mm,
        max: wire.max_bend_deg,
    };
    // Every step moves along the curve or turns; this bounds a pathological loop.
    for _ in 0..4 * curve.len() + 16 {
        let u = DVec2::from_angle(heading.to_radians());
        p += feed * u;
        along += feed;
        straight += feed;
        index = index.max(j);
        // Off the curve after a split corner: go on from the nearest curve point ahead, so the
        // next aim never points back over wire already bent.
        if split.is_some() {
            let reach = arc[index] + 3.0 * wire.min_feed_mm;
            if let Some(k) = (index..=last)
                .take_while(|&k| arc[k] <= reach)
                .min_by(|&a, &b| p.distance(curve[a]).total_cmp(&p.distance(curve[b])))
            {
                index = k;
            }
        }
        if index >= last {
            return Ok((first, rows, straight));
        }
        j = target(p, index);
        let wanted = wrap_deg(heading_of(curve[j] - p) - heading);
        let mut q = (wanted / res).round() * res;
        let mut next_feed = p.distance(curve[j]);
        if commanded(wire, q).abs() > wire.max_bend_deg {
            let b = largest(q);
            // A corner is split into at most 8 bends, as a bender's own software allows.
            let (n, corner) = split.map_or((1, q), |(n, a)| (n + 1, a));
            if b == 0.0 || n > MAX_SPLIT {
                return Err(too_sharp(corner, along));
            }
            split = Some((n, corner));
            q = b;
            next_feed = wire.min_feed_mm;
            // Stay at this point of the curve: the next aim starts from the new tip.
            j = index;
        }
        if q.abs() < merge_below {
            // The wire would not keep so small a bend: feed on straight, as far as the aim.
            let ahead = (curve[j] - p).dot(u);
            feed = if ahead > 1e-6 { ahead } else { next_feed };
            continue;
        }
        if j != index {
            split = None;
        }
        rows.push(Bend {
            feed_mm: straight,
            bend_deg: q,
            commanded_deg: commanded(wire, q),
            rotate_deg: 0.0,
        });
        straight = 0.0;
        heading += q;
        feed = next_feed;
    }
    Err(too_sharp(split.map_or(0.0, |s| s.1), along))
}

/// The wire's vertices rebuilt from the rows' target angles.
pub fn rebuild(plan: &BendPlan) -> Vec<DVec2> {
    let mut p = DVec2::from(plan.start);
    let mut heading = plan.heading_deg;
    let mut out = vec![p];
    for row in &plan.rows {
        let dir = DVec2::new(heading.to_radians().cos(), heading.to_radians().sin());
        p += dir * row.feed_mm;
        out.push(p);
        heading += row.bend_deg;
    }
    out
}

/// Max and mean distance between the drawing (dense polyline) and the wire (polyline), both
/// ways.
fn deviation(curve: &[DVec2], wire: &[DVec2]) -> (f64, f64) {
    let to_wire = |q: DVec2| {
        wire.windows(2)
            .map(|w| distance_to_segment(q, w[0], w[1]))
            .fold(f64::INFINITY, f64::min)
    };
    let to_curve = |q: DVec2| {
        curve
            .windows(2)
            .map(|w| distance_to_segment(q, w[0], w[1]))
            .fold(f64::INFINITY, f64::min)
    };
    let d: Vec<f64> = curve.iter().map(|&q| to_wire(q)).collect();
    let back = wire.iter().map(|&q| to_curve(q)).fold(0.0, f64::max);
    let max = d.iter().cloned().fold(back, f64::max);
    (max, d.iter().sum::<f64>() / d.len() as f64)
}

/// Every proper crossing of non-adjacent segments of the wire.
pub fn crossings(wire: &[DVec2]) -> Vec<Crossing> {
    let along: Vec<f64> = std::iter::once(0.0)
        .chain(wire.windows(2).scan(0.0, |s, w| {
            *s += w[0].distance(w[1]);
            Some(*s)
        }))
        .collect();
    let mut out = Vec::new();
    for a in 0..wire.len().saturating_sub(1) {
        for b in a + 2..wire.len() - 1 {
            let (p, r) = (wire[a], wire[a + 1] - wire[a]);
            let (q, s) = (wire[b], wire[b + 1] - wire[b]);
            let denom = r.perp_dot(s);
            if denom.abs() < 1e-12 {
                continue;
            }
            let t = (q - p).perp_dot(s) / denom;
            let u = (q - p).perp_dot(r) / denom;
            if t > 0.0 && t < 1.0 && u > 0.0 && u < 1.0 {
                let x = p + t * r;
                out.push(Crossing {
                    first_mm: along[a] + t * r.length(),
                    second_mm: along[b] + u * s.length(),
                    point: [x.x, x.y],
                });
            }
        }
    }
    out.sort_by(|a, b| a.second_mm.total_cmp(&b.second_mm));
    out
}

/// Lifts the wire over each crossing: the bend plane turns by +[`HOP_DEG`] at the bend before
/// the second pass reaches the crossing and back at the bend after it.
fn add_hops(plan: &mut BendPlan) {
    let mut ends = Vec::with_capacity(plan.rows.len());
    let mut s = 0.0;
    for r in &plan.rows {
        s += r.feed_mm;
        ends.push(s);
    }
    for c in plan.crossings.clone() {
        let before = ends.iter().rposition(|&e| e < c.second_mm);
        let after = ends.iter().position(|&e| e > c.second_mm);
        if let (Some(b), Some(a)) = (before, after) {
            plan.rows[b].rotate_deg += HOP_DEG;
            plan.rows[a].rotate_deg -= HOP_DEG;
        }
    }
}

/// The `bends` CSV.
pub fn to_csv(plan: &BendPlan) -> String {
    let mut out = String::from("index,feed_mm,bend_deg,commanded_deg,rotate_deg\n");
    for (i, r) in plan.rows.iter().enumerate() {
        out.push_str(&format!(
            "{i},{},{},{},{}\n",
            crate::decimal::fixed3(r.feed_mm),
            crate::decimal::fixed3(r.bend_deg),
            crate::decimal::fixed3(r.commanded_deg),
            crate::decimal::fixed3(r.rotate_deg)
        ));
    }
    out
}

/// Reads a `bends` CSV back into rows (for checks and round trips).
pub fn read_csv(text: &str) -> Result<Vec<Bend>, String> {
    let mut lines = text.lines();
    if lines.next() != Some("index,feed_mm,bend_deg,commanded_deg,rotate_deg") {
        return Err("line 1: not a bends CSV header".into());
    }
    lines
        .enumerate()
        .map(|(i, l)| {
            let f: Vec<f64> = l
                .split(',')
                .map(|v| v.parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|e| format!("line {}: {e}", i + 2))?;
            if f.len() != 5 {
                return Err(format!("line {}: expected 5 fields", i + 2));
            }
            Ok(Bend {
                feed_mm: f[1],
                bend_deg: f[2],
                commanded_deg: f[3],
                rotate_deg: f[4],
            })
        })
        .collect()
}

/// A DIWire-style bend list: `FEED mm`, `BEND deg` (commanded), `ROTATE deg`.
pub fn to_diwire(plan: &BendPlan) -> String {
    let mut out = String::new();
    for r in &plan.rows {
        if r.feed_mm > 0.0 {
            out.push_str(&format!("FEED {}\n", crate::decimal::fixed3(r.feed_mm)));
        }
        if r.commanded_deg != 0.0 {
            out.push_str(&format!(
                "BEND {}\n",
                crate::decimal::fixed3(r.commanded_deg)
            ));
        }
        if r.rotate_deg != 0.0 {
            out.push_str(&format!(
                "ROTATE {}\n",
                crate::decimal::fixed3(r.rotate_deg)
            ));
        }
    }
    out
}

/// G-code for a GRBL-driven bender with the profile's axis mapping: the feed axis moves by
/// each feed (relative), the bend axis swings the pin to the commanded angle and back, the
/// retract axis lifts the pin to pass under the wire when the bend changes side, and the
/// rotation axis turns the bend plane.
pub fn to_gcode(
    plan: &BendPlan,
    wire: &WireSettings,
    feed_rate_mm_min: f64,
) -> Result<String, String> {
    let axes = wire
        .axes
        .as_ref()
        .ok_or("this bender has no GRBL axis mapping ([wire.axes])")?;
    let n = crate::decimal::fixed3;
    let bend_units = |deg: f64| axes.bend_mm_per_deg.map_or(deg, |k| deg * k);
    let bend_rate = bend_units(wire.bend_speed_deg_s) * 60.0;
    let mut out = String::from("G21 G91\n");
    let mut side = 1.0;
    for r in &plan.rows {
        if r.feed_mm > 0.0 {
            out.push_str(&format!(
                "G1 {}{} F{}\n",
                axes.feed,
                n(r.feed_mm),
                n(feed_rate_mm_min)
            ));
        }
        if r.commanded_deg != 0.0 {
            let sign = r.commanded_deg.signum();
            if sign != side {
                out.push_str(&format!("G0 {}{}\n", axes.retract, n(axes.retract_travel)));
                out.push_str(&format!("G0 {}{}\n", axes.bend, n(bend_units(-2.0 * side))));
                out.push_str(&format!("G0 {}{}\n", axes.retract, n(-axes.retract_travel)));
                out.push_str(&format!("G0 {}{}\n", axes.bend, n(bend_units(2.0 * side))));
                side = sign;
            }
            let swing = bend_units(r.commanded_deg);
            out.push_str(&format!("G1 {}{} F{}\n", axes.bend, n(swing), n(bend_rate)));
            out.push_str(&format!("G1 {}{}\n", axes.bend, n(-swing)));
        }
        if r.rotate_deg != 0.0 {
            let rot = axes
                .rotate
                .as_deref()
                .ok_or("--hop needs a rotation axis")?;
            out.push_str(&format!("G0 {rot}{}\n", n(r.rotate_deg)));
        }
    }
    out.push_str("G90\nM2\n");
    Ok(out)
}

/// Bender time and wire length.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WireEstimate {
    pub total_seconds: f64,
    pub feed_seconds: f64,
    pub bend_seconds: f64,
    pub bends: usize,
    /// Wire to cut: the feeds plus the lead-in and lead-out allowances.
    pub wire_length_mm: f64,
}

pub fn estimate(plan: &BendPlan, wire: &WireSettings) -> WireEstimate {
    let feed: f64 = plan.rows.iter().map(|r| r.feed_mm).sum();
    let bends = plan.rows.iter().filter(|r| r.commanded_deg != 0.0).count();
    // The pin swings to the commanded angle and back.
    let swing: f64 = plan.rows.iter().map(|r| 2.0 * r.commanded_deg.abs()).sum();
    let feed_seconds = feed / wire.feed_speed_mm_s;
    let bend_seconds = swing / wire.bend_speed_deg_s + bends as f64 * wire.bend_overhead_s;
    WireEstimate {
        total_seconds: feed_seconds + bend_seconds,
        feed_seconds,
        bend_seconds,
        bends,
        wire_length_mm: feed + wire.lead_in_mm + wire.lead_out_mm,
    }
}

/// A PNG of the rebuilt wire (dark blue) over the drawing (grey), crossings ringed in red.
pub fn preview_png(curve: &[DVec2], plan: &BendPlan, size_px: u32) -> Option<Vec<u8>> {
    use crate::drawing::preview::stroke_polyline;
    use tiny_skia::{Color, Paint, PathBuilder, Pixmap, Stroke, Transform};
    let wire = rebuild(plan);
    let all: Vec<DVec2> = curve.iter().chain(&wire).copied().collect();
    let (lo, hi) = crate::curve::bounds_of(&all);
    let span = (hi - lo).max_element().max(1e-9);
    let margin = 0.05 * span;
    let zoom = size_px as f64 / (span + 2.0 * margin);
    let w = (((hi.x - lo.x) + 2.0 * margin) * zoom).ceil() as u32;
    let h = (((hi.y - lo.y) + 2.0 * margin) * zoom).ceil() as u32;
    let mut pixmap = Pixmap::new(w.max(1), h.max(1))?;
    pixmap.fill(Color::WHITE);
    // mm, y up → pixels, y down.
    let view = |p: DVec2| DVec2::new((p.x - lo.x + margin) * zoom, (hi.y - p.y + margin) * zoom);
    let id = Transform::identity();
    let grey = Color::from_rgba8(170, 170, 170, 255);
    let blue = Color::from_rgba8(30, 50, 160, 255);
    let drawn: Vec<DVec2> = curve.iter().map(|&p| view(p)).collect();
    stroke_polyline(&mut pixmap, &drawn, grey, 4.0, id);
    let bent: Vec<DVec2> = wire.iter().map(|&p| view(p)).collect();
    stroke_polyline(&mut pixmap, &bent, blue, 1.5, id);
    let mut paint = Paint::default();
    paint.set_color(Color::from_rgba8(220, 30, 30, 255));
    paint.anti_alias = true;
    for c in &plan.crossings {
        let p = view(DVec2::from(c.point));
        if let Some(ring) = PathBuilder::from_circle(p.x as f32, p.y as f32, 6.0) {
            pixmap.stroke_path(
                &ring,
                &paint,
                &Stroke {
                    width: 2.0,
                    ..Stroke::default()
                },
                id,
                None,
            );
        }
    }
    pixmap.encode_png().ok()
}

/// The placed drawing as a dense polyline in mm (the bender's view of the curve).
pub fn drawing_polyline(
    drawing: &crate::drawing::Drawing,
    placement: &crate::place::Placement,
) -> Result<Vec<DVec2>, crate::place::PlaceError> {
    let path = crate::place::to_mm(drawing, placement, 0.01)?;
    Ok(crate::geom::polyline(&path, 0.01))
}

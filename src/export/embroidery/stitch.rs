//! Stitches along one centreline: running, bean and satin (with underlay), tie-in and tie-off,
//! all in one uninterrupted path.
//!
//! Positions, corners and curvature come from the dense centreline (in f64, by arc length);
//! lyon's path measurements interpolate the stroke's width, stored as a path attribute.

use glam::DVec2;
use lyon_algorithms::measure::{PathMeasurements, PathSampler, SampleType};
use lyon_algorithms::path::Path;
use lyon_algorithms::path::math::point;

/// Stitch style.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Running,
    Bean,
    Satin,
}

/// Satin underlay, sewn from the start to the end and back before the satin covers it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Underlay {
    /// Down the middle and back.
    Center,
    /// Along each edge, inset.
    Contour,
    /// A wide, sparse zig-zag there and back.
    Zigzag,
    None,
}

#[derive(Debug, Clone, PartialEq)]
pub struct StitchOptions {
    pub style: Style,
    /// Running stitch length, mm.
    pub stitch_mm: f64,
    /// Largest distance between a running stitch and the curve, mm.
    pub tolerance_mm: f64,
    /// Extra passes of a bean stitch (1: forward, back, forward).
    pub bean_repeats: usize,
    /// Satin width, mm; `None` takes the curve's own width (2 mm without one).
    pub satin_width_mm: Option<f64>,
    /// Distance between satin stitches on the same rail, mm.
    pub satin_spacing_mm: f64,
    /// Each rail pushed outward by this much, mm.
    pub pull_compensation_mm: f64,
    pub underlay: Underlay,
}

impl Default for StitchOptions {
    fn default() -> Self {
        StitchOptions {
            style: Style::Running,
            stitch_mm: 2.5,
            tolerance_mm: 0.2,
            bean_repeats: 1,
            satin_width_mm: None,
            satin_spacing_mm: 0.4,
            pull_compensation_mm: 0.2,
            underlay: Underlay::Center,
        }
    }
}

/// Satin width without one from the curve or the options, mm.
pub const DEFAULT_SATIN_MM: f64 = 2.0;
/// Satin widths a machine sews well (narrower is a running line, wider snags), mm.
const SATIN_RANGE_MM: (f64, f64) = (1.0, 8.0);
/// Corners sharper than this turn (over ±1 mm of curve) get a needle point.
const CORNER_TURN_RAD: f64 = std::f64::consts::FRAC_PI_4;
/// The arm length over which a corner's turn is measured, mm.
const CORNER_ARM_MM: f64 = 1.0;
/// Lock stitch length, mm.
const LOCK_MM: f64 = 0.5;
/// Ink/Stitch's underlay defaults: 3 mm stitches, edges inset 0.4 mm, zig-zag spacing 3 mm.
const UNDERLAY_STITCH_MM: f64 = 3.0;
const UNDERLAY_INSET_MM: f64 = 0.4;
/// Shortest stitch kept while refining for the tolerance, mm.
const MIN_REFINED_MM: f64 = 0.4;

impl StitchOptions {
    pub fn validate(&self) -> Result<(), String> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{name} must be a positive number of mm, got {v}"))
            }
        };
        positive("--stitch-mm", self.stitch_mm)?;
        if !(1.0..=12.0).contains(&self.stitch_mm) {
            return Err(format!(
                "--stitch-mm {} is outside 1–12 mm (shorter sews a bead, longer snags)",
                self.stitch_mm
            ));
        }
        positive("--satin-spacing-mm", self.satin_spacing_mm)?;
        if let Some(w) = self.satin_width_mm {
            positive("--satin-width-mm", w)?;
        }
        if !(self.pull_compensation_mm.is_finite() && self.pull_compensation_mm >= 0.0) {
            return Err("--pull-compensation-mm must be 0 or more".into());
        }
        if self.bean_repeats == 0 {
            return Err("--bean-repeats must be at least 1".into());
        }
        Ok(())
    }
}

/// The centreline with its arc length, normals and curvature.
struct Line {
    points: Vec<DVec2>,
    /// Arc length at each point.
    s: Vec<f64>,
    path: Path,
    measurements: PathMeasurements,
}

impl Line {
    fn new(points: &[DVec2], widths: &[f64]) -> Line {
        let mut kept: Vec<DVec2> = Vec::with_capacity(points.len());
        let mut kept_w = Vec::with_capacity(points.len());
        for (i, &p) in points.iter().enumerate() {
            if kept.last().is_none_or(|q: &DVec2| q.distance(p) > 1e-6) {
                kept.push(p);
                kept_w.push(widths[i]);
            }
        }
        let mut s = Vec::with_capacity(kept.len());
        let mut acc = 0.0;
        for (i, p) in kept.iter().enumerate() {
            if i > 0 {
                acc += kept[i - 1].distance(*p);
            }
            s.push(acc);
        }
        let mut builder = Path::builder_with_attributes(1);
        builder.begin(
            point(kept[0].x as f32, kept[0].y as f32),
            &[kept_w[0] as f32],
        );
        for (p, w) in kept.iter().zip(&kept_w).skip(1) {
            builder.line_to(point(p.x as f32, p.y as f32), &[*w as f32]);
        }
        builder.end(false);
        let path = builder.build();
        let measurements = PathMeasurements::from_path(&path, 1e-3);
        Line {
            points: kept,
            s,
            path,
            measurements,
        }
    }

    fn length(&self) -> f64 {
        *self.s.last().unwrap_or(&0.0)
    }

    fn sampler(&self) -> PathSampler<'_, Path, Path> {
        self.measurements.create_sampler_with_attributes(
            &self.path,
            &self.path,
            SampleType::Distance,
        )
    }

    /// Index of the last point at or before arc length `d`.
    fn index_at(&self, d: f64) -> usize {
        self.s.partition_point(|&x| x <= d).saturating_sub(1)
    }

    /// The stroke width at arc length `d`, interpolated by lyon along the path.
    fn width_at(&self, sampler: &mut PathSampler<'_, Path, Path>, d: f64) -> f64 {
        let mut sample = sampler.sample(d.clamp(0.0, self.length()) as f32);
        f64::from(sample.attributes()[0])
    }

    /// Unit tangent at arc length `d`, from the chord over ±0.25 mm.
    fn tangent(&self, d: f64) -> DVec2 {
        let a = self.point_at(d - 0.25);
        let b = self.point_at(d + 0.25);
        (b - a).normalize_or_zero()
    }

    fn point_at(&self, d: f64) -> DVec2 {
        let d = d.clamp(0.0, self.length());
        let i = self.index_at(d).min(self.points.len() - 2);
        let f = ((d - self.s[i]) / (self.s[i + 1] - self.s[i]).max(1e-12)).clamp(0.0, 1.0);
        self.points[i].lerp(self.points[i + 1], f)
    }

    /// Signed curvature at arc length `d` (positive turning toward +normal), from the turn
    /// over ±0.5 mm.
    fn curvature(&self, d: f64) -> f64 {
        let h = 0.5;
        let (a, b, c) = (self.point_at(d - h), self.point_at(d), self.point_at(d + h));
        let (u, v) = (b - a, c - b);
        let turn = u.perp_dot(v).atan2(u.dot(v));
        let arm = 0.5 * (u.length() + v.length());
        if arm < 1e-6 { 0.0 } else { turn / arm }
    }

    /// Arc lengths of corners sharper than 45°, local maxima of the turn over ±1 mm.
    fn corners(&self) -> Vec<f64> {
        let turn = |d: f64| {
            let (a, b, c) = (
                self.point_at(d - CORNER_ARM_MM),
                self.point_at(d),
                self.point_at(d + CORNER_ARM_MM),
            );
            let (u, v) = (b - a, c - b);
            u.perp_dot(v).atan2(u.dot(v)).abs()
        };
        let step = 0.05;
        let n = (self.length() / step).floor() as usize;
        let turns: Vec<f64> = (0..=n).map(|k| turn(k as f64 * step)).collect();
        let window = (CORNER_ARM_MM / step).ceil() as usize;
        let mut out = Vec::new();
        for k in 0..turns.len() {
            let d = k as f64 * step;
            if turns[k] <= CORNER_TURN_RAD || d < CORNER_ARM_MM || d > self.length() - CORNER_ARM_MM
            {
                continue;
            }
            let lo = k.saturating_sub(window);
            let hi = (k + window).min(turns.len() - 1);
            // The first maximum of its neighbourhood.
            let is_max = (lo..=hi).all(|j| turns[j] < turns[k] || (turns[j] == turns[k] && j >= k));
            if is_max {
                out.push(d);
            }
        }
        out
    }

    /// Largest distance from the curve between arc lengths `a` and `b` to their chord.
    fn chord_error(&self, a: f64, b: f64) -> f64 {
        let (pa, pb) = (self.point_at(a), self.point_at(b));
        let (i, j) = (self.index_at(a), self.index_at(b));
        self.points[i..=j.min(self.points.len() - 1)]
            .iter()
            .map(|&p| crate::geom::distance_to_segment(p, pa, pb))
            .fold(0.0, f64::max)
    }
}

/// Plans the whole path: tie-in, the style (satin with its underlay), tie-off. `widths` are
/// the curve's own stroke widths (mm) when it has them.
pub fn plan(points: &[DVec2], widths: Option<&[f64]>, options: &StitchOptions) -> Vec<DVec2> {
    let width_of = |i: usize| {
        options
            .satin_width_mm
            .or(widths.map(|w| w[i]))
            .unwrap_or(DEFAULT_SATIN_MM)
            .clamp(SATIN_RANGE_MM.0, SATIN_RANGE_MM.1)
    };
    let w: Vec<f64> = (0..points.len()).map(width_of).collect();
    let line = Line::new(points, &w);
    let mut out = tie(&line, true);
    match options.style {
        Style::Running => out.extend(running(&line, 0.0, line.length(), options)),
        Style::Bean => out.extend(bean(
            &running(&line, 0.0, line.length(), options),
            options.bean_repeats,
        )),
        Style::Satin => {
            out.extend(underlay(&line, options));
            out.extend(satin(&line, options));
            // Back to the centreline for the tie-off.
            out.push(line.point_at(line.length()));
        }
    }
    out.extend(tie(&line, false));
    out
}

/// Lock stitches: half-millimetre stitches forward and back at the start (tie-in) or the end
/// (tie-off), so the thread cannot pull out.
fn tie(line: &Line, start: bool) -> Vec<DVec2> {
    let l = line.length();
    let step = LOCK_MM.min(l / 2.0);
    let at = |k: f64| {
        if start {
            line.point_at(k * step)
        } else {
            line.point_at(l - k * step)
        }
    };
    vec![at(0.0), at(1.0), at(2.0), at(1.0), at(0.0)]
}

/// Running stitches from arc length `a` to `b`: even lengths between needle points at the
/// corners, each stitch shortened where its chord strays more than the tolerance.
fn running(line: &Line, a: f64, b: f64, options: &StitchOptions) -> Vec<DVec2> {
    let mut stops = vec![a];
    stops.extend(line.corners().into_iter().filter(|&c| c > a && c < b));
    stops.push(b);
    let mut positions = vec![a];
    for w in stops.windows(2) {
        let (s0, s1) = (w[0], w[1]);
        let n = ((s1 - s0) / options.stitch_mm).ceil().max(1.0) as usize;
        for k in 1..=n {
            let d0 = *positions.last().expect("a start");
            let d1 = s0 + (s1 - s0) * k as f64 / n as f64;
            refine(line, d0, d1, options.tolerance_mm, &mut positions);
        }
    }
    positions.into_iter().map(|d| line.point_at(d)).collect()
}

/// Appends `d1`, with stitches in between wherever the chord from `d0` strays.
fn refine(line: &Line, d0: f64, d1: f64, tolerance: f64, out: &mut Vec<f64>) {
    if d1 - d0 > 2.0 * MIN_REFINED_MM && line.chord_error(d0, d1) > tolerance {
        let mid = 0.5 * (d0 + d1);
        refine(line, d0, mid, tolerance, out);
        refine(line, mid, d1, tolerance, out);
    } else {
        out.push(d1);
    }
}

/// Each stitch sewn forward, back, forward (`repeats` extra back-and-forth passes).
fn bean(points: &[DVec2], repeats: usize) -> Vec<DVec2> {
    let mut out = vec![points[0]];
    for w in points.windows(2) {
        for _ in 0..repeats {
            out.push(w[1]);
            out.push(w[0]);
        }
        out.push(w[1]);
    }
    out
}

/// Offset of the rail on side `side` (±1) at arc length `d`, half-width `half`: never past
/// 80 % of the radius of curvature on the inside of a bend, so the inner rail cannot fold.
fn rail(line: &Line, d: f64, side: f64, half: f64) -> (DVec2, bool, f64) {
    let t = line.tangent(d);
    let n = DVec2::new(-t.y, t.x);
    let k = line.curvature(d);
    let inner = side * k > 0.0;
    let mut offset = half;
    let radius = if k.abs() > 1e-9 {
        1.0 / k.abs()
    } else {
        f64::INFINITY
    };
    if inner {
        offset = offset.min(0.8 * radius);
    }
    (line.point_at(d) + n * side * offset, inner, radius)
}

/// The satin: alternate rails every half spacing, each rail out by half the width plus the
/// pull compensation; on the inside of tight bends every other inner stitch is shortened so
/// the inner rail does not pile up. Self-crossings are sewn straight through: the column on
/// top simply covers the one below.
fn satin(line: &Line, options: &StitchOptions) -> Vec<DVec2> {
    let mut sampler = line.sampler();
    let l = line.length();
    let step = 0.5 * options.satin_spacing_mm;
    let n = (l / step).ceil().max(1.0) as usize;
    let mut out = Vec::with_capacity(n + 1);
    let mut inner_count = 0usize;
    for k in 0..=n {
        let d = (k as f64 * step).min(l);
        let side = if k % 2 == 0 { 1.0 } else { -1.0 };
        let w = line.width_at(&mut sampler, d);
        let half = 0.5 * w + options.pull_compensation_mm;
        let (mut p, inner, radius) = rail(line, d, side, half);
        // The inner rail advances spacing · (1 − half/r): when that is under half the
        // spacing, shorten every other inner stitch to 60 % (Ink/Stitch's short stitches).
        if inner && half / radius > 0.5 {
            inner_count += 1;
            if inner_count.is_multiple_of(2) {
                let c = line.point_at(d);
                p = c + (p - c) * 0.6;
            }
        }
        out.push(p);
    }
    out
}

/// The underlay, from the start to the end and back, so the satin starts where it starts.
fn underlay(line: &Line, options: &StitchOptions) -> Vec<DVec2> {
    let l = line.length();
    let walk = StitchOptions {
        stitch_mm: UNDERLAY_STITCH_MM,
        ..options.clone()
    };
    let mut sampler = line.sampler();
    let mut half_at = |d: f64| (0.5 * line.width_at(&mut sampler, d) - UNDERLAY_INSET_MM).max(0.0);
    match options.underlay {
        Underlay::None => Vec::new(),
        Underlay::Center => {
            let mut there = running(line, 0.0, l, &walk);
            let back: Vec<DVec2> = there.iter().rev().skip(1).copied().collect();
            there.extend(back);
            there
        }
        Underlay::Contour => {
            let n = (l / UNDERLAY_STITCH_MM).ceil().max(1.0) as usize;
            let ds: Vec<f64> = (0..=n).map(|k| l * k as f64 / n as f64).collect();
            let mut out: Vec<DVec2> = ds
                .iter()
                .map(|&d| rail(line, d, 1.0, half_at(d)).0)
                .collect();
            out.extend(ds.iter().rev().map(|&d| rail(line, d, -1.0, half_at(d)).0));
            out.push(line.point_at(0.0));
            out
        }
        Underlay::Zigzag => {
            let step = 0.5 * UNDERLAY_STITCH_MM;
            let n = (l / step).ceil().max(1.0) as usize;
            let mut out: Vec<DVec2> = (0..=n)
                .map(|k| {
                    let d = (k as f64 * step).min(l);
                    let side = if k % 2 == 0 { 1.0 } else { -1.0 };
                    rail(line, d, side, half_at(d)).0
                })
                .collect();
            // Back with the sides swapped, crossing the first pass.
            out.extend((0..=n).rev().map(|k| {
                let d = (k as f64 * step).min(l);
                let side = if k % 2 == 0 { -1.0 } else { 1.0 };
                rail(line, d, side, half_at(d)).0
            }));
            out.push(line.point_at(0.0));
            out
        }
    }
}

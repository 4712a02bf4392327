//! Plane geometry the other modules share: how a polyline turns at a point, distances to
//! segments, arc-length resampling, flattening a Bézier path. No module of sld below it: the
//! curve, the generator, the G-code model and the placement all stand on it.

use glam::{DVec2, DVec3};
use kurbo::BezPath;

/// How a polyline turns at an interior point: the unit directions of the segments before and
/// after it, their lengths, and half their summed length `m` (the length the point stands for).
/// Its discrete curvature `‖t1 − t0‖ / m` is what the bending energy, the curvature limit and a
/// drawing's tightest bend all measure.
#[derive(Debug, Clone, Copy)]
pub struct Turn {
    pub t0: DVec2,
    pub t1: DVec2,
    pub l0: f64,
    pub l1: f64,
    pub m: f64,
}

impl Turn {
    /// The turn at `here`; `None` when a segment is shorter than 1e-9 (no direction).
    pub fn at(before: DVec2, here: DVec2, after: DVec2) -> Option<Turn> {
        let (e0, e1) = (here - before, after - here);
        let (l0, l1) = (e0.length(), e1.length());
        if l0 < 1e-9 || l1 < 1e-9 {
            return None;
        }
        Some(Turn {
            t0: e0 / l0,
            t1: e1 / l1,
            l0,
            l1,
            m: 0.5 * (l0 + l1),
        })
    }

    /// `t1 − t0`.
    pub fn dt(&self) -> DVec2 {
        self.t1 - self.t0
    }

    /// The discrete curvature `‖t1 − t0‖ / m`.
    pub fn curvature(&self) -> f64 {
        self.dt().length() / self.m
    }
}

/// Arc-length resampling of a dense polyline at `step` px.
pub fn resample(points: &[DVec2], step: f64) -> Vec<DVec2> {
    let mut out = vec![points[0]];
    let mut carry = 0.0;
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        let l = a.distance(b);
        let mut s = step - carry;
        while s <= l {
            out.push(a + (b - a) * (s / l));
            s += step;
        }
        carry = l - (s - step);
    }
    out
}

/// Distance from `q` to the segment `a`–`b` (to `a` when the segment is a point).
pub fn distance_to_segment(q: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let len2 = ab.length_squared();
    if len2 < 1e-24 {
        return q.distance(a);
    }
    let t = ((q - a).dot(ab) / len2).clamp(0.0, 1.0);
    q.distance(a + t * ab)
}

/// Distance between two machine positions (X, Y, Z in mm).
pub fn distance_3d(a: [f64; 3], b: [f64; 3]) -> f64 {
    DVec3::from(a).distance(DVec3::from(b))
}

/// 3-D twin of [`distance_to_segment`], for G-code paths (passes with a Z step-down retrace
/// the same XY).
pub fn distance_to_segment_3d(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    let (p, a, b) = (DVec3::from(p), DVec3::from(a), DVec3::from(b));
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-24)).clamp(0.0, 1.0);
    p.distance(a + t * ab)
}

/// The path as a polyline within `tolerance` (kurbo's flattening), repeated points dropped.
pub fn polyline(path: &BezPath, tolerance: f64) -> Vec<DVec2> {
    let mut points: Vec<DVec2> = Vec::new();
    kurbo::flatten(path.iter(), tolerance, |el| {
        if let kurbo::PathEl::MoveTo(p) | kurbo::PathEl::LineTo(p) = el {
            let q = DVec2::new(p.x, p.y);
            if points.last().is_none_or(|l| l.distance(q) > 1e-9) {
                points.push(q);
            }
        }
    });
    points
}

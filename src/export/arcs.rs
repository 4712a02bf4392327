//! Arc fitting for G2/G3: the path as the fewest circular arcs (and lines) that stay within the
//! tolerance, so G-code carries a curve in far fewer lines than a polyline at the same accuracy
//! (kurbo has no arc fitting).
//!
//! Measured against the textbook biarc (two tangent arcs per cubic, halved until within the
//! tolerance): on the horse at 120 mm and 0.02 mm, biarcs took 715 lines, these greedy arcs
//! 275 (G1 polyline: 802). Joints between greedy arcs are not exactly tangent; the kinks are
//! within the tolerance and GRBL's junction deviation takes them at speed (the estimate moves
//! by 0.3 %).

use glam::DVec2;
use kurbo::BezPath;

use crate::geom::distance_to_segment;

/// One G-code move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Piece {
    Line {
        end: DVec2,
    },
    /// A circular arc to `end` around `centre`, counter-clockwise (G3) or clockwise (G2) in a
    /// y-up frame.
    Arc {
        end: DVec2,
        centre: DVec2,
        ccw: bool,
    },
}

impl Piece {
    pub fn end(&self) -> DVec2 {
        match *self {
            Piece::Line { end } | Piece::Arc { end, .. } => end,
        }
    }
}

/// Points are checked against a slightly tighter bound, since the arc may bow a little between
/// the dense polyline's points.
const POINT_MARGIN: f64 = 0.85;
/// Arcs with radii beyond this (mm) are written as lines: GRBL's arc maths loses precision
/// and the chord is within any useful tolerance.
const MAX_RADIUS: f64 = 5000.0;

/// Greedy arcs over a dense polyline of the path: from each point the longest run whose points
/// all lie within `tolerance` of the circle through its first, middle and last points (or of
/// its chord), found by doubling then bisection.
pub fn fit(path: &BezPath, tolerance: f64) -> (DVec2, Vec<Piece>) {
    let pts = crate::geom::polyline(path, tolerance / 8.0);
    let mut pieces = Vec::new();
    let mut i = 0;
    while i + 1 < pts.len() {
        let tol = POINT_MARGIN * tolerance;
        let fits = |j: usize| run_piece(&pts[i..=j], tol).is_some();
        let mut step = 1;
        let mut good = i + 1;
        while good + step < pts.len() && fits(good + step) {
            good += step;
            step *= 2;
        }
        let (mut lo, mut hi) = (good, (good + step).min(pts.len() - 1));
        while hi > lo + 1 {
            let mid = (lo + hi) / 2;
            if fits(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        if hi > lo && fits(hi) {
            lo = hi;
        }
        pieces.push(run_piece(&pts[i..=lo], tol).unwrap_or(Piece::Line { end: pts[lo] }));
        i = lo;
    }
    (pts.first().copied().unwrap_or(DVec2::ZERO), pieces)
}

/// The line or arc through a run of points if every point lies within `tol` of it.
fn run_piece(run: &[DVec2], tol: f64) -> Option<Piece> {
    let (a, b) = (run[0], run[run.len() - 1]);
    if run.iter().all(|&q| distance_to_segment(q, a, b) <= tol) {
        return Some(Piece::Line { end: b });
    }
    let m = run[run.len() / 2];
    let centre = circumcentre(a, m, b)?;
    if centre.distance(a) > MAX_RADIUS {
        return None;
    }
    let ccw = (m - a).perp_dot(b - m) > 0.0;
    let piece = Piece::Arc {
        end: b,
        centre,
        ccw,
    };
    // Each point on the circle, in order along the arc (no doubling back).
    run.iter()
        .all(|&q| distance_to_piece(q, a, &piece) <= tol)
        .then_some(piece)
}

fn circumcentre(a: DVec2, b: DVec2, c: DVec2) -> Option<DVec2> {
    let d = 2.0 * (a.x * (b.y - c.y) + b.x * (c.y - a.y) + c.x * (a.y - b.y));
    if d.abs() < 1e-12 {
        return None;
    }
    let (a2, b2, c2) = (a.length_squared(), b.length_squared(), c.length_squared());
    Some(DVec2::new(
        (a2 * (b.y - c.y) + b2 * (c.y - a.y) + c2 * (a.y - b.y)) / d,
        (a2 * (c.x - b.x) + b2 * (a.x - c.x) + c2 * (b.x - a.x)) / d,
    ))
}

/// Distance from `q` to a piece starting at `from`.
pub fn distance_to_piece(q: DVec2, from: DVec2, piece: &Piece) -> f64 {
    match *piece {
        Piece::Line { end } => distance_to_segment(q, from, end),
        Piece::Arc { end, centre, ccw } => {
            let r = from.distance(centre);
            let angle = |p: DVec2| (p - centre).y.atan2((p - centre).x);
            let tau = std::f64::consts::TAU;
            let sweep_of = |p: DVec2| {
                let raw = if ccw {
                    angle(p) - angle(from)
                } else {
                    angle(from) - angle(p)
                };
                raw.rem_euclid(tau)
            };
            let sweep = sweep_of(end);
            if sweep_of(q) <= sweep {
                (q.distance(centre) - r).abs()
            } else {
                q.distance(from).min(q.distance(end))
            }
        }
    }
}

/// Points along a piece, for checks and previews (`n` per piece, end included).
pub fn sample_piece(from: DVec2, piece: &Piece, n: usize) -> Vec<DVec2> {
    match *piece {
        Piece::Line { end } => (1..=n)
            .map(|i| from.lerp(end, i as f64 / n as f64))
            .collect(),
        Piece::Arc { end, centre, ccw } => {
            let a0 = (from - centre).y.atan2((from - centre).x);
            let a1 = (end - centre).y.atan2((end - centre).x);
            let tau = std::f64::consts::TAU;
            let sweep = if ccw {
                (a1 - a0).rem_euclid(tau)
            } else {
                -(a0 - a1).rem_euclid(tau)
            };
            let r = from.distance(centre);
            (1..=n)
                .map(|i| {
                    let a = a0 + sweep * i as f64 / n as f64;
                    centre + r * DVec2::new(a.cos(), a.sin())
                })
                .collect()
        }
    }
}

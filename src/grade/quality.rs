//! Quality figures computable offline (method, section 7): how close the curve runs to the
//! image's edges and how much of them it reaches, its length, what survives pruning, how much
//! it overdraws itself, and how smooth it is.

use glam::DVec2;
use serde::Serialize;

use crate::curve::{Urbs, polyline_length};
use crate::generate::grid::PointGrid;
use crate::generate::target::Target;

/// Figures for one curve against one target (canvas px).
#[derive(Debug, Clone, Serialize)]
pub struct Quality {
    /// Mean distance from the curve to the nearest edge pixel (precision).
    pub curve_to_edges_px: f64,
    /// Mean distance from edge pixels to the curve (recall).
    pub edges_to_curve_px: f64,
    pub length_px: f64,
    /// Length in canvas diagonals.
    pub length_diagonals: f64,
    pub control_points: usize,
    /// Fraction of the length running parallel within 2 px of another part of the curve.
    pub overdraw: f64,
    /// Total absolute turning (radians) per 100 px, on a 4 px resampling.
    pub turning_per_100px: f64,
    /// Inflections per 100 px, on the same resampling.
    pub inflections_per_100px: f64,
}

/// Measures `curve` against `target`.
pub fn measure(curve: &Urbs, target: &Target) -> Quality {
    let dense = curve.sample(32 * curve.spans() + 1);
    let length = polyline_length(&dense);
    let fine = crate::geom::resample(&dense, 1.0);
    let precision = fine
        .iter()
        .map(|&p| target.edge_distance.sample(p))
        .sum::<f64>()
        / fine.len() as f64;
    let grid = PointGrid::new(&fine, 4.0);
    let edges = target.edge_pixels();
    let recall = edges
        .iter()
        .map(|(q, _)| grid.nearest(&fine, *q).map_or(0.0, |(_, d2)| d2.sqrt()))
        .sum::<f64>()
        / edges.len().max(1) as f64;
    let overdrawn = overdraw(&fine, &grid, |_| false);
    let (turning, inflections) = turning(&crate::geom::resample(&dense, 4.0));
    let per100 = 100.0 / length.max(1e-9);
    Quality {
        curve_to_edges_px: precision,
        edges_to_curve_px: recall,
        length_px: length,
        length_diagonals: length / (target.canvas.width as f64 * std::f64::consts::SQRT_2),
        control_points: curve.len(),
        overdraw: overdrawn,
        turning_per_100px: turning * per100,
        inflections_per_100px: inflections as f64 * per100,
    }
}

/// Overdraw of a 1-px resampling (`grid` over it, cells of any size ≥ 2 px): the fraction of
/// samples with another sample more than 8 px away along the curve within 2 px of it, running
/// parallel (|cos| > 0.9). Samples where `exempt` holds (a retrace along a hairline, which
/// is a stroke drawn out and back) count as drawn once.
pub fn overdraw(fine: &[DVec2], grid: &PointGrid, exempt: impl Fn(DVec2) -> bool) -> f64 {
    if fine.is_empty() {
        return 0.0;
    }
    let tangent = |i: usize| {
        let (a, b) = (fine[i.saturating_sub(1)], fine[(i + 1).min(fine.len() - 1)]);
        (b - a).normalize_or_zero()
    };
    let overdrawn = (0..fine.len())
        .filter(|&i| !exempt(fine[i]))
        .filter(|&i| {
            let ti = tangent(i);
            let mut hit = false;
            grid.for_each_near(fine[i], 2.0, |j| {
                if !hit
                    && i.abs_diff(j) > 8
                    && fine[i].distance(fine[j]) <= 2.0
                    && ti.dot(tangent(j)).abs() > 0.9
                {
                    hit = true;
                }
            });
            hit
        })
        .count();
    overdrawn as f64 / fine.len() as f64
}

/// Total absolute turning (radians) of a polyline and its inflections (sign changes of turns
/// over 0.02 rad).
pub fn turning(coarse: &[DVec2]) -> (f64, usize) {
    let mut turning = 0.0;
    let mut inflections = 0;
    let mut last_sign = 0.0;
    for w in coarse.windows(3) {
        let (u, v) = (w[1] - w[0], w[2] - w[1]);
        let angle = u.perp_dot(v).atan2(u.dot(v));
        turning += angle.abs();
        if angle.abs() > 0.02 {
            let s = angle.signum();
            if last_sign != 0.0 && s != last_sign {
                inflections += 1;
            }
            last_sign = s;
        }
    }
    (turning, inflections)
}

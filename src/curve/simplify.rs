//! Control points a curve does not need, removed within a tolerance (knot removal for the
//! uniform B-spline): a point is dropped only where the curve without it stays within
//! `tolerance` of the curve with it. The paper's sparsity prunes by weight alone, which after a
//! route (a point every 5 px, 400 steps) removes nothing, and sped up, collapses a thin part
//! whose straight sides lose every point (BENCHMARKS.md); this keeps the shape by construction.
//!
//! A uniform cubic B-spline's span `k` depends on points `k..k+4` only, so removing point `i`
//! changes spans `i − 3 ..= i` into three new ones with the same two ends, and nothing else:
//! each candidate is judged on that piece, both ways (every sample of the old piece near the
//! new one and every sample of the new piece near the old one).

use glam::DVec2;

use super::urbs::{MIN_POINTS, Urbs};

/// Samples per span when comparing pieces.
const PER_SPAN: usize = 12;

/// Samples of spans `from..to` of `curve`.
fn piece(curve: &Urbs, from: usize, to: usize) -> Vec<DVec2> {
    let spans = curve.spans() as f64;
    let mut out = Vec::with_capacity((to - from) * PER_SPAN + 1);
    for span in from..to {
        for j in 0..PER_SPAN {
            out.push(curve.eval((span as f64 + j as f64 / PER_SPAN as f64) / spans));
        }
    }
    out.push(curve.eval(to as f64 / spans));
    out
}

/// The largest distance from a sample of `a` to the polyline `b`.
fn farthest(a: &[DVec2], b: &[DVec2]) -> f64 {
    a.iter()
        .map(|&p| {
            b.windows(2)
                .map(|w| crate::geom::distance_to_segment(p, w[0], w[1]))
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max)
}

/// Removes, in passes from the start, every free control point whose removal moves the curve
/// by at most `tolerance` (in the curve's units), never below [`MIN_POINTS`] and never two
/// neighbours in one pass (so a pass's changes do not add up on one piece); at most `passes`
/// passes. A curve of varying width is left alone (its widths would need the same test).
/// Returns how many points went.
pub fn remove_redundant(curve: &mut Urbs, tolerance: f64, passes: usize) -> usize {
    if curve.widths().is_some() {
        return 0;
    }
    let mut removed = 0;
    for _ in 0..passes {
        let before = removed;
        let mut i = 1;
        while i + 1 < curve.len() && curve.len() > MIN_POINTS {
            if curve.is_fixed(i) || !redundant(curve, i, tolerance) {
                i += 1;
                continue;
            }
            curve
                .remove_point(i)
                .expect("a free point above the minimum");
            removed += 1;
            // The point now at `i` was the removed one's neighbour: leave it for the next pass.
            i += 1;
        }
        if removed == before {
            break;
        }
    }
    removed
}

/// Whether the curve without point `i` stays within `tolerance` of the curve with it.
fn redundant(curve: &Urbs, i: usize, tolerance: f64) -> bool {
    let (from, to) = (i.saturating_sub(3), (i + 1).min(curve.spans()));
    let mut without = curve.clone();
    if without.remove_point(i).is_err() {
        return false;
    }
    let old = piece(curve, from, to);
    let new = piece(&without, from, (to - 1).max(from + 1).min(without.spans()));
    farthest(&old, &new) <= tolerance && farthest(&new, &old) <= tolerance
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_runs_thin_out_and_a_tight_turn_keeps_its_points() {
        // Up a long straight side, round an 8-px end, back down the other: a thin bar's
        // outline with a point every 5 px.
        let mut points: Vec<DVec2> = (0..40).map(|k| DVec2::new(5.0 * k as f64, 0.0)).collect();
        points.push(DVec2::new(198.0, 4.0));
        points.extend((0..40).rev().map(|k| DVec2::new(5.0 * k as f64, 8.0)));
        let mut curve = Urbs::new(points).unwrap();
        let original: Vec<DVec2> = curve.sample(4000);
        let removed = remove_redundant(&mut curve, 0.25, 8);
        assert!(removed > 81 / 2, "only {removed} of 81 removed");
        let simplified = curve.sample(4000);
        assert!(farthest(&simplified, &original) < 1.0);
        assert!(farthest(&original, &simplified) < 1.0);
        // The far end still turns within the bar.
        assert!(simplified.iter().all(|p| p.y > -0.5 && p.y < 8.5));
        assert!(simplified.iter().map(|p| p.x).fold(0.0, f64::max) > 190.0);
    }
}

//! Points spread over the subject by a density: rejection sampling, then Lloyd relaxation
//! (weighted Voronoi stippling). The reference code's density is the mask itself (uniform
//! points); photos use one that follows their edges (see [`Target::stipple_density`]).
//!
//! [`Target::stipple_density`]: crate::generate::target::Target::stipple_density

use glam::DVec2;

use crate::generate::grid::PointGrid;
use crate::generate::rng::Rng;

/// Lloyd iterations of the reference code.
pub const LLOYD_ITERATIONS: usize = 25;

/// `n` points where `density` (`width × height`, row-major, in `[0, 1]`; 0 outside the
/// subject) is positive, relaxed by `iterations` Lloyd steps: each subject pixel goes to its
/// nearest point, each point moves to its pixels' density-weighted centroid. The relaxation
/// runs on every pixel of masks up to 512², so it stays exact on thin parts.
pub fn stipple(
    density: &[f64],
    width: usize,
    height: usize,
    n: usize,
    iterations: usize,
    rng: &mut Rng,
) -> Vec<DVec2> {
    let (pixels, weights): (Vec<DVec2>, Vec<f64>) = density
        .iter()
        .enumerate()
        .filter(|(_, d)| **d > 0.0)
        .map(|(i, &d)| {
            let p = DVec2::new((i % width) as f64 + 0.5, (i / width) as f64 + 0.5);
            (p, d)
        })
        .unzip();
    if pixels.is_empty() || n == 0 {
        return Vec::new();
    }
    // Rejection sampling: uniform in the box, kept with probability density / max density
    // (a pixel at the maximum draws no second number, so a flat density is plain sampling).
    let top = weights.iter().copied().fold(0.0, f64::max);
    let mut points = Vec::with_capacity(n);
    while points.len() < n {
        let p = DVec2::new(rng.uniform() * width as f64, rng.uniform() * height as f64);
        let (x, y) = (p.x as usize, p.y as usize);
        if x >= width || y >= height {
            continue;
        }
        let d = density[y * width + x];
        if d > 0.0 && (d >= top || rng.uniform() * top < d) {
            points.push(p);
        }
    }
    let cell = ((pixels.len() as f64 / n as f64).sqrt()).max(1.0);
    for _ in 0..iterations {
        let grid = PointGrid::new(&points, cell);
        let mut sum = vec![DVec2::ZERO; n];
        let mut count = vec![0.0f64; n];
        let owner: Vec<usize> = pixels
            .iter()
            .map(|&q| grid.nearest(&points, q).map_or(0, |(i, _)| i))
            .collect();
        for ((&q, &w), &i) in pixels.iter().zip(&weights).zip(&owner) {
            sum[i] += w * q;
            count[i] += w;
        }
        let inside = |p: DVec2| {
            let (x, y) = (p.x as usize, p.y as usize);
            x < width && y < height && density[y * width + x] > 0.0
        };
        let mut snap: Vec<Option<(f64, DVec2)>> = vec![None; n];
        for i in 0..n {
            if count[i] > 0.0 {
                points[i] = sum[i] / count[i];
                if !inside(points[i]) {
                    snap[i] = Some((f64::INFINITY, points[i]));
                }
            } else {
                // A point that owns no pixel restarts on a random subject pixel.
                points[i] = pixels[rng.below(pixels.len())];
            }
        }
        // The centroid of a crescent-shaped cell can fall outside the subject: such a point
        // moves to its own cell's pixel nearest that centroid.
        for (&q, &i) in pixels.iter().zip(&owner) {
            if let Some((best, at)) = &mut snap[i] {
                let d = q.distance_squared(points[i]);
                if d < *best {
                    *best = d;
                    *at = q;
                }
            }
        }
        for (p, s) in points.iter_mut().zip(snap) {
            if let Some((_, at)) = s {
                *p = at;
            }
        }
    }
    points
}

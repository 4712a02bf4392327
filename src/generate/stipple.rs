//! Points spread uniformly over the subject: rejection sampling, then Lloyd relaxation
//! (weighted Voronoi stippling with density = mask, as the reference code does).

use glam::DVec2;

use super::grid::PointGrid;
use super::rng::Rng;

/// Lloyd iterations of the reference code.
pub const LLOYD_ITERATIONS: usize = 25;

/// `n` points inside the mask (`width × height`, row-major), relaxed by `iterations` Lloyd
/// steps: each mask pixel goes to its nearest point, each point moves to its pixels' centroid.
/// The relaxation runs on every pixel of masks up to 512², so it stays exact on thin parts.
pub fn stipple(
    mask: &[bool],
    width: usize,
    height: usize,
    n: usize,
    iterations: usize,
    rng: &mut Rng,
) -> Vec<DVec2> {
    let pixels: Vec<DVec2> = mask
        .iter()
        .enumerate()
        .filter(|(_, m)| **m)
        .map(|(i, _)| DVec2::new((i % width) as f64 + 0.5, (i / width) as f64 + 0.5))
        .collect();
    if pixels.is_empty() || n == 0 {
        return Vec::new();
    }
    // Rejection sampling: uniform in the box, kept when inside the mask.
    let mut points = Vec::with_capacity(n);
    while points.len() < n {
        let p = DVec2::new(rng.uniform() * width as f64, rng.uniform() * height as f64);
        let (x, y) = (p.x as usize, p.y as usize);
        if x < width && y < height && mask[y * width + x] {
            points.push(p);
        }
    }
    let cell = ((pixels.len() as f64 / n as f64).sqrt()).max(1.0);
    for _ in 0..iterations {
        let grid = PointGrid::new(&points, cell);
        let mut sum = vec![DVec2::ZERO; n];
        let mut count = vec![0usize; n];
        let owner: Vec<usize> = pixels
            .iter()
            .map(|&q| grid.nearest(&points, q).map_or(0, |(i, _)| i))
            .collect();
        for (&q, &i) in pixels.iter().zip(&owner) {
            sum[i] += q;
            count[i] += 1;
        }
        let inside = |p: DVec2| {
            let (x, y) = (p.x as usize, p.y as usize);
            x < width && y < height && mask[y * width + x]
        };
        let mut snap: Vec<Option<(f64, DVec2)>> = vec![None; n];
        for i in 0..n {
            if count[i] > 0 {
                points[i] = sum[i] / count[i] as f64;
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

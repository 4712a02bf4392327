//! A uniform grid over points for nearest-neighbour and fixed-radius queries: the stippler,
//! the coverage term and the repulsion term all ask "which points are near here?" thousands of
//! times per step.

use glam::DVec2;

/// Points bucketed into square cells.
#[derive(Debug, Clone)]
pub struct PointGrid {
    origin: DVec2,
    cell: f64,
    cols: usize,
    rows: usize,
    /// Start of each cell's run in `items` (length cols·rows + 1).
    starts: Vec<usize>,
    /// Point indices sorted by cell.
    items: Vec<usize>,
}

impl PointGrid {
    /// Buckets `points` into cells of side `cell`.
    pub fn new(points: &[DVec2], cell: f64) -> Self {
        let (lo, hi) = points.iter().fold(
            (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        );
        let (lo, hi) = if points.is_empty() {
            (DVec2::ZERO, DVec2::ONE)
        } else {
            (lo, hi)
        };
        let cols = (((hi.x - lo.x) / cell).floor() as usize + 1).min(4096);
        let rows = (((hi.y - lo.y) / cell).floor() as usize + 1).min(4096);
        let mut grid = PointGrid {
            origin: lo,
            cell,
            cols,
            rows,
            starts: vec![0; cols * rows + 1],
            items: vec![0; points.len()],
        };
        let cells: Vec<usize> = points.iter().map(|&p| grid.cell_of(p)).collect();
        for &c in &cells {
            grid.starts[c + 1] += 1;
        }
        for i in 0..cols * rows {
            grid.starts[i + 1] += grid.starts[i];
        }
        let mut fill = grid.starts.clone();
        for (i, &c) in cells.iter().enumerate() {
            grid.items[fill[c]] = i;
            fill[c] += 1;
        }
        grid
    }

    fn coords(&self, p: DVec2) -> (i64, i64) {
        let q = (p - self.origin) / self.cell;
        (q.x.floor() as i64, q.y.floor() as i64)
    }

    fn cell_of(&self, p: DVec2) -> usize {
        let (cx, cy) = self.coords(p);
        let cx = cx.clamp(0, self.cols as i64 - 1) as usize;
        let cy = cy.clamp(0, self.rows as i64 - 1) as usize;
        cy * self.cols + cx
    }

    fn cell_items(&self, cx: i64, cy: i64) -> &[usize] {
        if cx < 0 || cy < 0 || cx >= self.cols as i64 || cy >= self.rows as i64 {
            return &[];
        }
        let c = cy as usize * self.cols + cx as usize;
        &self.items[self.starts[c]..self.starts[c + 1]]
    }

    /// The nearest point to `q` and its squared distance, or `None` for an empty grid.
    pub fn nearest(&self, points: &[DVec2], q: DVec2) -> Option<(usize, f64)> {
        if points.is_empty() {
            return None;
        }
        let (cx, cy) = self.coords(q);
        let cx = cx.clamp(0, self.cols as i64 - 1);
        let cy = cy.clamp(0, self.rows as i64 - 1);
        let mut best: Option<(usize, f64)> = None;
        let max_ring = self.cols.max(self.rows) as i64;
        for ring in 0..=max_ring {
            for (x, y) in ring_cells(cx, cy, ring) {
                for &i in self.cell_items(x, y) {
                    let d = points[i].distance_squared(q);
                    if best.is_none_or(|(_, b)| d < b) {
                        best = Some((i, d));
                    }
                }
            }
            // Every unvisited cell lies outside the square of rings searched so far, so at
            // least as far from q as that square's nearest side (at least `ring · cell`).
            if let Some((_, b)) = best {
                let lo =
                    self.origin + DVec2::new((cx - ring) as f64, (cy - ring) as f64) * self.cell;
                let hi = lo + DVec2::splat((2 * ring + 1) as f64 * self.cell);
                let margin = (q - lo).min(hi - q).min_element();
                let reach = margin.max(ring as f64 * self.cell);
                if reach * reach >= b {
                    break;
                }
            }
        }
        best
    }

    /// Calls `f(i)` for every point within the cells that a disc of `radius` around `q` touches
    /// (a superset of the points within `radius`).
    pub fn for_each_near(&self, q: DVec2, radius: f64, mut f: impl FnMut(usize)) {
        let (x0, y0) = self.coords(q - DVec2::splat(radius));
        let (x1, y1) = self.coords(q + DVec2::splat(radius));
        for y in y0.max(0)..=y1.min(self.rows as i64 - 1) {
            for x in x0.max(0)..=x1.min(self.cols as i64 - 1) {
                for &i in self.cell_items(x, y) {
                    f(i);
                }
            }
        }
    }
}

/// The cells on the square ring at Chebyshev distance `r` around `(cx, cy)`.
fn ring_cells(cx: i64, cy: i64, r: i64) -> impl Iterator<Item = (i64, i64)> {
    let side = (-r..=r).flat_map(move |d| {
        let top = [(cx + d, cy - r), (cx + d, cy + r)];
        let sides = [(cx - r, cy + d), (cx + r, cy + d)];
        let corner = d == -r || d == r;
        top.into_iter()
            .chain(sides.into_iter().filter(move |_| !corner))
    });
    let centre = std::iter::once((cx, cy)).filter(move |_| r == 0);
    centre.chain(side.filter(move |_| r > 0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::rng::Rng;

    /// The early stop must never skip a nearer point: against a scan of every point, for
    /// clustered and spread points and queries inside, on the border of and far outside the grid.
    #[test]
    fn nearest_agrees_with_a_scan_of_every_point() {
        let mut rng = Rng::new(7);
        for (count, cell) in [(1, 3.0), (40, 5.0), (500, 2.0), (500, 40.0)] {
            let points: Vec<DVec2> = (0..count)
                .map(|k| {
                    let spread = if k % 3 == 0 { 100.0 } else { 10.0 };
                    DVec2::new(rng.uniform() * spread, rng.uniform() * spread)
                })
                .collect();
            let grid = PointGrid::new(&points, cell);
            for _ in 0..2000 {
                let q = DVec2::new(rng.uniform() * 300.0 - 100.0, rng.uniform() * 300.0 - 100.0);
                let scan = points
                    .iter()
                    .map(|p| p.distance_squared(q))
                    .fold(f64::INFINITY, f64::min);
                let (_, found) = grid.nearest(&points, q).expect("points");
                assert_eq!(found, scan, "query {q} among {count} points, cell {cell}");
            }
        }
    }
}

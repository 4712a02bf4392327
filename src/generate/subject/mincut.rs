//! Minimum s–t cut of a pixel grid (the labelling step of a GrabCut-style segmentation).
//!
//! Each pixel is a node with a capacity from the source (the price of calling it background)
//! and to the sink (the price of calling it subject), and each pair of 4-neighbours shares an
//! undirected capacity (the price of a boundary between them). The cut is found by Boykov and
//! Kolmogorov's algorithm (2004), made for such grids: two search trees, one rooted at each
//! terminal, grow until they touch, the path found is augmented, and the nodes it cut off are
//! re-attached to their tree or freed — so each search continues the last one instead of
//! starting again. `pathfinding`'s Edmonds–Karp was the crate on hand, but it searches the
//! whole graph once per augmenting path, and a 200-pixel photo has 10,000–25,000 of them; a
//! hand-written Dinic (one search per phase) took 60–220 ms per cut on them, this 10–30 ms.

use std::collections::VecDeque;

/// Capacities below this count as saturated (the capacities are sums of log-likelihoods).
const EPS: f64 = 1e-9;
/// A node's parent: none (free, or an orphan waiting for one) or its terminal.
const NO_PARENT: usize = usize::MAX;
const TERMINAL: usize = usize::MAX - 1;

#[derive(Clone, Copy, PartialEq, Eq)]
enum Tree {
    Free,
    Source,
    Sink,
}

/// A grid graph for one cut.
pub struct GridCut {
    /// Residual terminal capacity per pixel: > 0 from the source, < 0 to the sink.
    terminal: Vec<f64>,
    /// Residual neighbour graph in compressed rows: `edge_start[v]..edge_start[v + 1]` index
    /// `to`/`cap`, and `rev[e]` is the edge running back.
    edge_start: Vec<usize>,
    to: Vec<usize>,
    cap: Vec<f64>,
    rev: Vec<usize>,
}

/// The search state of [`GridCut::source_side`].
struct Search {
    tree: Vec<Tree>,
    /// The edge from a node to its parent in its tree, or [`NO_PARENT`] / [`TERMINAL`].
    parent: Vec<usize>,
    active: VecDeque<usize>,
    orphans: VecDeque<usize>,
    /// When each node's distance to its root was last known good, and that distance
    /// (Boykov and Kolmogorov's heuristic for choosing short new parents).
    stamp: Vec<usize>,
    depth: Vec<usize>,
    time: usize,
}

impl GridCut {
    /// `source[i]`, `sink[i]`: pixel `i`'s terminal capacities — the price of cutting it off
    /// the source (calling it background) and off the sink; only their difference moves the
    /// cut, so they may be any reals (log-likelihoods of either sign);
    /// `right[i]`, `down[i]`: its capacity to the pixel right of it and below it (≥ 0; the
    /// last column's `right` and last row's `down` are ignored).
    pub fn new(
        width: usize,
        height: usize,
        source: &[f64],
        sink: &[f64],
        right: &[f64],
        down: &[f64],
    ) -> Self {
        let n = width * height;
        // A pixel that pays both terminals pays the smaller one whatever its label.
        let terminal: Vec<f64> = (0..n).map(|i| source[i] - sink[i]).collect();
        let mut edges: Vec<(usize, usize, f64)> = Vec::with_capacity(2 * n);
        for i in 0..n {
            let (x, y) = (i % width, i / width);
            if x + 1 < width {
                edges.push((i, i + 1, right[i]));
            }
            if y + 1 < height {
                edges.push((i, i + width, down[i]));
            }
        }
        let mut edge_start = vec![0usize; n + 1];
        for &(a, b, _) in &edges {
            edge_start[a + 1] += 1;
            edge_start[b + 1] += 1;
        }
        for v in 0..n {
            edge_start[v + 1] += edge_start[v];
        }
        let m = edge_start[n];
        let (mut to, mut cap, mut rev) = (vec![0; m], vec![0.0; m], vec![0; m]);
        let mut next = edge_start.clone();
        for &(a, b, c) in &edges {
            let (ea, eb) = (next[a], next[b]);
            next[a] += 1;
            next[b] += 1;
            (to[ea], cap[ea], rev[ea]) = (b, c, eb);
            (to[eb], cap[eb], rev[eb]) = (a, c, ea);
        }
        GridCut {
            terminal,
            edge_start,
            to,
            cap,
            rev,
        }
    }

    /// Runs the maximum flow and returns, per pixel, whether it lies on the source's side of
    /// the minimum cut (what the source tree holds when no search can grow).
    pub fn source_side(mut self) -> Vec<bool> {
        let n = self.terminal.len();
        let mut search = Search {
            tree: vec![Tree::Free; n],
            parent: vec![NO_PARENT; n],
            active: VecDeque::new(),
            orphans: VecDeque::new(),
            stamp: vec![0; n],
            depth: vec![0; n],
            time: 1,
        };
        for v in 0..n {
            let tree = if self.terminal[v] > EPS {
                Tree::Source
            } else if self.terminal[v] < -EPS {
                Tree::Sink
            } else {
                continue;
            };
            search.tree[v] = tree;
            search.parent[v] = TERMINAL;
            search.stamp[v] = search.time;
            search.depth[v] = 1;
            search.active.push_back(v);
        }
        while let Some(p) = search.active.front().copied() {
            if search.tree[p] == Tree::Free {
                search.active.pop_front();
                continue;
            }
            match self.grow(&mut search, p) {
                Some(meeting) => {
                    search.time += 1;
                    self.augment(&mut search, meeting);
                    self.adopt(&mut search);
                }
                None => {
                    search.active.pop_front();
                }
            }
        }
        search.tree.iter().map(|t| *t == Tree::Source).collect()
    }

    /// Whether edge `e` (from a node of `tree`) can carry flow away from that tree's root.
    fn open(&self, tree: Tree, e: usize) -> bool {
        match tree {
            Tree::Source => self.cap[e] > EPS,
            _ => self.cap[self.rev[e]] > EPS,
        }
    }

    /// Grows `p`'s tree over its open edges into free nodes; the edge from the source tree
    /// to the sink tree where the two meet, if they do.
    fn grow(&self, search: &mut Search, p: usize) -> Option<usize> {
        let tree = search.tree[p];
        for e in self.edge_start[p]..self.edge_start[p + 1] {
            if !self.open(tree, e) {
                continue;
            }
            let q = self.to[e];
            match search.tree[q] {
                Tree::Free => {
                    search.tree[q] = tree;
                    search.parent[q] = self.rev[e];
                    search.stamp[q] = search.stamp[p];
                    search.depth[q] = search.depth[p] + 1;
                    search.active.push_back(q);
                }
                t if t != tree => {
                    return Some(if tree == Tree::Source { e } else { self.rev[e] });
                }
                _ => {}
            }
        }
        None
    }

    /// Pushes the bottleneck along source root → … → meeting edge → … → sink root; nodes
    /// whose edge to their parent (or to their terminal) saturates become orphans.
    fn augment(&mut self, search: &mut Search, meeting: usize) {
        let (from, to) = (self.to[self.rev[meeting]], self.to[meeting]);
        let mut flow = self.cap[meeting];
        // Source side: flow runs parent → child, through rev(parent edge).
        let mut v = from;
        while search.parent[v] != TERMINAL {
            let e = search.parent[v];
            flow = flow.min(self.cap[self.rev[e]]);
            v = self.to[e];
        }
        flow = flow.min(self.terminal[v]);
        // Sink side: flow runs child → parent, through the parent edge.
        let mut v = to;
        while search.parent[v] != TERMINAL {
            let e = search.parent[v];
            flow = flow.min(self.cap[e]);
            v = self.to[e];
        }
        flow = flow.min(-self.terminal[v]);

        self.cap[meeting] -= flow;
        self.cap[self.rev[meeting]] += flow;
        let mut v = from;
        while search.parent[v] != TERMINAL {
            let e = search.parent[v];
            self.cap[self.rev[e]] -= flow;
            self.cap[e] += flow;
            let parent = self.to[e];
            if self.cap[self.rev[e]] <= EPS {
                search.parent[v] = NO_PARENT;
                search.orphans.push_back(v);
            }
            v = parent;
        }
        self.terminal[v] -= flow;
        if self.terminal[v] <= EPS {
            search.parent[v] = NO_PARENT;
            search.orphans.push_back(v);
        }
        let mut v = to;
        while search.parent[v] != TERMINAL {
            let e = search.parent[v];
            self.cap[e] -= flow;
            self.cap[self.rev[e]] += flow;
            let parent = self.to[e];
            if self.cap[e] <= EPS {
                search.parent[v] = NO_PARENT;
                search.orphans.push_back(v);
            }
            v = parent;
        }
        self.terminal[v] += flow;
        if self.terminal[v] >= -EPS {
            search.parent[v] = NO_PARENT;
            search.orphans.push_back(v);
        }
    }

    /// The distance from `q` to its tree's terminal, when its chain of parents still reaches
    /// one (stamping the chain with it); `None` when it ends at an orphan.
    fn rooted_depth(&self, search: &mut Search, q: usize) -> Option<usize> {
        let mut steps = 0;
        let mut u = q;
        let depth = loop {
            if search.stamp[u] == search.time {
                break search.depth[u] + steps;
            }
            steps += 1;
            match search.parent[u] {
                TERMINAL => {
                    search.stamp[u] = search.time;
                    search.depth[u] = 1;
                    break steps;
                }
                NO_PARENT => return None,
                e => u = self.to[e],
            }
        };
        let mut u = q;
        let mut d = depth;
        while search.stamp[u] != search.time {
            search.stamp[u] = search.time;
            search.depth[u] = d;
            d -= 1;
            u = self.to[search.parent[u]];
        }
        Some(depth)
    }

    /// Finds each orphan a new parent in its own tree (the one nearest its terminal), or
    /// frees it, orphaning its children and waking the neighbours that could reclaim it.
    fn adopt(&self, search: &mut Search) {
        while let Some(o) = search.orphans.pop_front() {
            let tree = search.tree[o];
            let mut best: Option<(usize, usize)> = None;
            for e in self.edge_start[o]..self.edge_start[o + 1] {
                let q = self.to[e];
                // The flow must come into `o` from `q`'s side of the tree.
                let inward = self.open(tree, self.rev[e]);
                if search.tree[q] != tree || !inward {
                    continue;
                }
                if let Some(d) = self.rooted_depth(search, q)
                    && best.is_none_or(|(_, bd)| d < bd)
                {
                    best = Some((e, d));
                }
            }
            if let Some((e, d)) = best {
                search.parent[o] = e;
                search.stamp[o] = search.time;
                search.depth[o] = d + 1;
                continue;
            }
            for e in self.edge_start[o]..self.edge_start[o + 1] {
                let q = self.to[e];
                if search.tree[q] != tree {
                    continue;
                }
                if self.open(tree, self.rev[e]) {
                    search.active.push_back(q);
                }
                let pq = search.parent[q];
                if pq != TERMINAL && pq != NO_PARENT && self.to[pq] == o {
                    search.parent[q] = NO_PARENT;
                    search.orphans.push_back(q);
                }
            }
            search.tree[o] = Tree::Free;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every labelling's cut cost, by brute force, on a grid small enough to enumerate.
    fn cut_cost(
        labels: &[bool],
        w: usize,
        source: &[f64],
        sink: &[f64],
        right: &[f64],
        down: &[f64],
    ) -> f64 {
        let mut cost = 0.0;
        for i in 0..labels.len() {
            cost += if labels[i] { sink[i] } else { source[i] };
            if i % w + 1 < w && labels[i] != labels[i + 1] {
                cost += right[i];
            }
            if i + w < labels.len() && labels[i] != labels[i + w] {
                cost += down[i];
            }
        }
        cost
    }

    #[test]
    fn the_cut_is_the_cheapest_labelling() {
        let (w, h) = (4, 4);
        let n = w * h;
        let mut rng = crate::generate::rng::Rng::new(11);
        for _ in 0..20 {
            let mut draw = |scale: f64| (0..n).map(|_| scale * rng.uniform()).collect::<Vec<_>>();
            let (source, sink, right, down) = (draw(3.0), draw(3.0), draw(1.5), draw(1.5));
            // Terminal prices of either sign (log-likelihoods) cut the same way.
            let source: Vec<f64> = source.iter().map(|v| v - 1.0).collect();
            let labels = GridCut::new(w, h, &source, &sink, &right, &down).source_side();
            let found = cut_cost(&labels, w, &source, &sink, &right, &down);
            let best = (0..1u32 << n)
                .map(|bits| {
                    let l: Vec<bool> = (0..n).map(|i| bits >> i & 1 == 1).collect();
                    cut_cost(&l, w, &source, &sink, &right, &down)
                })
                .fold(f64::INFINITY, f64::min);
            assert!((found - best).abs() < 1e-9, "cut {found} vs best {best}");
        }
    }
}

//! The target's edges as a graph of fragments: the edge map thinned to 1-px centre lines,
//! traced into polylines that end at line ends and junctions. Each fragment carries what a
//! drawer would weigh it by — its length, its contrast and its kind (the subject's outline ≫
//! interior lines ≫ colour steps) — and a fragment whose two ends meet is a loop, which a
//! route may enter anywhere.

use glam::DVec2;

use super::Edge;
use crate::generate::canvas::CANVAS;
use crate::generate::imageops::thin;

/// One traced edge fragment (canvas px).
#[derive(Debug, Clone)]
pub struct Fragment {
    /// Pixel centres in order; a loop repeats its first point at the end.
    pub points: Vec<DVec2>,
    /// Canvas pixel indices of its pixels.
    pub pixels: Vec<usize>,
    pub kind: Edge,
    /// Mean contrast of its pixels (0–1).
    pub strength: f64,
    pub length: f64,
    /// Its ends meet: a route may enter it anywhere and leave where it entered.
    pub closed: bool,
    /// How many times its salience a drawer wants it for what it shows: 1, or more for a
    /// face's features ([`Target::fragments`](crate::generate::target::Target::fragments)).
    pub emphasis: f64,
}

impl Fragment {
    /// How much a drawer wants this fragment: length × contrast × the weight of its kind ×
    /// its emphasis.
    pub fn salience(&self) -> f64 {
        self.length * self.strength.max(0.05) * kind_weight(self.kind) * self.emphasis
    }
}

/// The weight of each kind in the salience: the outline ≫ lines ≫ steps.
pub fn kind_weight(kind: Edge) -> f64 {
    match kind {
        Edge::Contour => 10.0,
        Edge::Line => 3.0,
        Edge::Interior => 1.0,
        Edge::None => 0.0,
    }
}

/// Fragments shorter than this (px) are specks, unless they are loops (a dot, an eye).
pub const MIN_FRAGMENT_PX: f64 = 6.0;

/// All fragments of an edge map on the canvas, each pixel's kind in `edges` and its contrast
/// in `strength` (a [`Target`](crate::generate::target::Target)'s fields).
pub fn trace(edges: &[Edge], strength: &[f32]) -> Vec<Fragment> {
    let n = CANVAS;
    let on: Vec<bool> = edges.iter().map(|&e| e != Edge::None).collect();
    let skeleton = thin(&on, n);
    // Each skeleton pixel's kind and strength: its own, or the nearest original edge pixel's
    // within one pixel (thinning can move a line by one).
    let attribute = |i: usize| -> (Edge, f32) {
        let (x, y) = ((i % n) as isize, (i / n) as isize);
        let mut best = (Edge::None, 0.0f32);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let (u, v) = (x + dx, y + dy);
                if u < 0 || v < 0 || u >= n as isize || v >= n as isize {
                    continue;
                }
                let j = v as usize * n + u as usize;
                let k = edges[j];
                if rank(k) > rank(best.0) || (j == i && k != Edge::None) {
                    best = (k, strength[j]);
                }
            }
        }
        best
    };
    let neighbours = |i: usize| -> Vec<usize> {
        let (x, y) = ((i % n) as isize, (i / n) as isize);
        let mut out = Vec::with_capacity(8);
        // 4-neighbours first, so walks prefer straight steps over diagonal shortcuts.
        for (dx, dy) in [
            (1, 0),
            (0, 1),
            (-1, 0),
            (0, -1),
            (1, 1),
            (-1, 1),
            (-1, -1),
            (1, -1),
        ] {
            let (u, v) = (x + dx, y + dy);
            if u >= 0 && v >= 0 && u < n as isize && v < n as isize {
                let j = v as usize * n + u as usize;
                if skeleton[j] {
                    out.push(j);
                }
            }
        }
        out
    };
    // Nodes: ends and junctions (by the crossing number, so a staircase is not a junction).
    let is_node: Vec<bool> = (0..n * n)
        .map(|i| skeleton[i] && crossings(&skeleton, i, n) != 2)
        .collect();
    let mut visited = vec![false; n * n];
    let mut fragments = Vec::new();
    let walk = |start: usize, first: usize, visited: &mut Vec<bool>| -> Vec<usize> {
        let mut path = vec![start, first];
        visited[first] = true;
        let mut cur = first;
        while !is_node[cur] {
            let next = neighbours(cur)
                .into_iter()
                .find(|&j| !visited[j] || (is_node[j] && j != path[path.len() - 2]));
            match next {
                Some(j) => {
                    if !is_node[j] {
                        visited[j] = true;
                    }
                    path.push(j);
                    cur = j;
                }
                None => break,
            }
        }
        path
    };
    for i in 0..n * n {
        if !is_node[i] {
            continue;
        }
        visited[i] = true;
        for j in neighbours(i) {
            if is_node[j] || visited[j] {
                continue;
            }
            let path = walk(i, j, &mut visited);
            fragments.push(path);
        }
    }
    // What is left are loops without a node: start anywhere.
    for i in 0..n * n {
        if skeleton[i] && !visited[i] {
            visited[i] = true;
            let Some(j) = neighbours(i).into_iter().find(|&j| !visited[j]) else {
                continue;
            };
            let mut path = walk(i, j, &mut visited);
            path.push(i);
            fragments.push(path);
        }
    }
    fragments
        .into_iter()
        .filter_map(|pixels| {
            let points: Vec<DVec2> = pixels
                .iter()
                .map(|&i| DVec2::new((i % n) as f64 + 0.5, (i / n) as f64 + 0.5))
                .collect();
            let length: f64 = points.windows(2).map(|w| w[0].distance(w[1])).sum();
            let closed = pixels.len() > 3 && points[0].distance(points[points.len() - 1]) < 1.5;
            if length < MIN_FRAGMENT_PX && !closed {
                return None;
            }
            let mut votes = [0usize; 4];
            let mut strength = 0.0;
            for &p in &pixels {
                let (k, s) = attribute(p);
                votes[rank(k)] += 1;
                strength += s as f64;
            }
            // The kind most of its pixels have; ties go to the higher kind.
            let kind = [Edge::Contour, Edge::Line, Edge::Interior]
                .into_iter()
                .max_by_key(|&k| votes[rank(k)])
                .unwrap_or(Edge::Interior);
            Some(Fragment {
                strength: strength / pixels.len() as f64,
                points,
                pixels,
                kind,
                length,
                closed,
                emphasis: 1.0,
            })
        })
        .collect()
}

fn rank(kind: Edge) -> usize {
    match kind {
        Edge::None => 0,
        Edge::Interior => 1,
        Edge::Line => 2,
        Edge::Contour => 3,
    }
}

/// The number of 0 → 1 transitions around pixel `i` (2 on a line, 1 at an end, 3 or more at a
/// junction).
fn crossings(on: &[bool], i: usize, n: usize) -> usize {
    let (x, y) = ((i % n) as isize, (i / n) as isize);
    let at = |dx: isize, dy: isize| {
        let (u, v) = (x + dx, y + dy);
        u >= 0 && v >= 0 && u < n as isize && v < n as isize && on[v as usize * n + u as usize]
    };
    let ring = [
        at(0, -1),
        at(1, -1),
        at(1, 0),
        at(1, 1),
        at(0, 1),
        at(-1, 1),
        at(-1, 0),
        at(-1, -1),
    ];
    let count = ring.iter().filter(|&&b| b).count();
    if count == 0 {
        return 0;
    }
    if count == 1 {
        return 1;
    }
    (0..8).filter(|&k| !ring[k] && ring[(k + 1) % 8]).count()
}

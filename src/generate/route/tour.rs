//! A short travelling-salesperson tour through the stipple points, opened into a path: nearest
//! neighbour, then 2-opt and Or-opt with neighbour lists and don't-look bits until no move
//! improves it.
//!
//! Open paths: the tour's longest edge is removed. Fixed ends: an auxiliary node costs nothing
//! to both chosen ends and a prohibitive amount to everything else, so the optimal tour passes
//! `start → aux → end` and cutting out the auxiliary node leaves a path between the ends.

use glam::DVec2;

use crate::generate::grid::PointGrid;

/// Neighbours kept per node for the local search.
const NEIGHBOURS: usize = 10;
/// Cost of any edge to the auxiliary node other than its two ends.
const FORBIDDEN: f64 = 1e12;

struct Instance<'a> {
    points: &'a [DVec2],
    /// With fixed ends: the auxiliary node's index (`points.len()`) and the two ends.
    aux: Option<(usize, usize, usize)>,
}

impl Instance<'_> {
    fn len(&self) -> usize {
        self.points.len() + usize::from(self.aux.is_some())
    }

    fn dist(&self, a: usize, b: usize) -> f64 {
        if let Some((x, s, e)) = self.aux
            && (a == x || b == x)
        {
            let other = if a == x { b } else { a };
            return if other == s || other == e || other == x {
                0.0
            } else {
                FORBIDDEN
            };
        }
        self.points[a].distance(self.points[b])
    }

    fn neighbours(&self) -> Vec<Vec<usize>> {
        let n = self.points.len();
        let cell = 2.0 * spacing(self.points);
        let grid = PointGrid::new(self.points, cell);
        let mut lists: Vec<Vec<usize>> = (0..n)
            .map(|i| {
                let mut near: Vec<(f64, usize)> = Vec::new();
                let mut radius = cell;
                while near.len() < NEIGHBOURS.min(n - 1) && radius < 1e7 {
                    near.clear();
                    grid.for_each_near(self.points[i], radius, |j| {
                        if j != i {
                            near.push((self.points[i].distance(self.points[j]), j));
                        }
                    });
                    radius *= 2.0;
                }
                near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                near.truncate(NEIGHBOURS);
                near.into_iter().map(|(_, j)| j).collect()
            })
            .collect();
        if let Some((x, s, e)) = self.aux {
            lists[s].insert(0, x);
            lists[e].insert(0, x);
            lists.push(vec![s, e]);
        }
        lists
    }
}

/// Typical distance between neighbouring points (from the bounding box and the count).
fn spacing(points: &[DVec2]) -> f64 {
    let (lo, hi) = crate::curve::bounds_of(points);
    let area = ((hi.x - lo.x) * (hi.y - lo.y)).max(1.0);
    (area / points.len().max(1) as f64).sqrt().max(1e-6)
}

/// A closed tour through all `points` (indices in visiting order), short by 2-opt and Or-opt.
pub fn closed_tour(points: &[DVec2]) -> Vec<usize> {
    if points.len() < 3 {
        return (0..points.len()).collect();
    }
    let inst = Instance { points, aux: None };
    improve(&inst, nearest_neighbour(&inst, 0))
}

/// An open path through all `points`: the closed tour with its longest edge removed.
pub fn open_path(points: &[DVec2]) -> Vec<usize> {
    if points.len() < 3 {
        return (0..points.len()).collect();
    }
    let tour = closed_tour(points);
    let inst = Instance { points, aux: None };
    let n = tour.len();
    // Cut the longest edge.
    let cut = (0..n)
        .max_by(|&a, &b| {
            let da = inst.dist(tour[a], tour[(a + 1) % n]);
            let db = inst.dist(tour[b], tour[(b + 1) % n]);
            da.total_cmp(&db)
        })
        .expect("non-empty");
    (0..n).map(|k| tour[(cut + 1 + k) % n]).collect()
}

/// An open path from `points[start]` to `points[end]` through all points.
pub fn path_between(points: &[DVec2], start: usize, end: usize) -> Vec<usize> {
    assert!(start != end && start < points.len() && end < points.len());
    let aux = points.len();
    let inst = Instance {
        points,
        aux: Some((aux, start, end)),
    };
    let tour = improve(&inst, nearest_neighbour(&inst, aux));
    let n = tour.len();
    let at = tour
        .iter()
        .position(|&c| c == aux)
        .expect("aux is in the tour");
    let mut path: Vec<usize> = (1..n).map(|k| tour[(at + k) % n]).collect();
    if path[0] != start {
        path.reverse();
    }
    debug_assert_eq!((path[0], path[n - 2]), (start, end));
    path
}

/// Length of a closed tour.
pub fn tour_length(points: &[DVec2], tour: &[usize]) -> f64 {
    let n = tour.len();
    (0..n)
        .map(|k| points[tour[k]].distance(points[tour[(k + 1) % n]]))
        .sum()
}

/// Length of an open path.
pub fn path_length(points: &[DVec2], path: &[usize]) -> f64 {
    path.windows(2)
        .map(|w| points[w[0]].distance(points[w[1]]))
        .sum()
}

/// Greedy nearest-neighbour tour from `first`; with fixed ends it runs aux → start → … → end.
fn nearest_neighbour(inst: &Instance, first: usize) -> Vec<usize> {
    let n = inst.len();
    let mut visited = vec![false; n];
    let mut tour = Vec::with_capacity(n);
    let mut current = first;
    let last = inst.aux.map(|(_, _, e)| e);
    visited[current] = true;
    tour.push(current);
    if let Some((_, s, e)) = inst.aux {
        visited[s] = true;
        visited[e] = true;
        tour.push(s);
        current = s;
    }
    let free = n - tour.len() - usize::from(last.is_some());
    for _ in 0..free {
        let next = (0..inst.points.len())
            .filter(|&j| !visited[j])
            .min_by(|&a, &b| {
                inst.points[current]
                    .distance_squared(inst.points[a])
                    .total_cmp(&inst.points[current].distance_squared(inst.points[b]))
            })
            .expect("an unvisited node remains");
        visited[next] = true;
        tour.push(next);
        current = next;
    }
    if let Some(e) = last {
        tour.push(e);
    }
    tour
}

/// Perturbation rounds of the iterated local search, per node (capped by [`MAX_KICKS`]).
const KICKS_PER_NODE: usize = 20;
const MAX_KICKS: usize = 20_000;
/// Largest span (in tour positions) of a segment double-bridge kick.
const KICK_SPAN: usize = 50;

/// Iterated local search: 2-opt and Or-opt over neighbour lists with don't-look bits to a
/// local optimum, then rounds of a local double-bridge kick followed by local search from the
/// touched nodes, kept when the tour gets shorter. Deterministic for a given instance.
fn improve(inst: &Instance, tour: Vec<usize>) -> Vec<usize> {
    let n = tour.len();
    if n < 8 {
        return tour;
    }
    let neighbours = inst.neighbours();
    let mut search = LocalSearch {
        inst,
        neighbours: &neighbours,
        pos: vec![0; n],
        tour,
    };
    search.reindex();
    search.run((0..n).collect());
    let mut best = search.length();
    let mut rng = crate::generate::rng::Rng::new(0x5EED ^ n as u64);
    for _ in 0..(KICKS_PER_NODE * n).min(MAX_KICKS) {
        let saved = search.tour.clone();
        let touched = search.double_bridge(&mut rng);
        search.run(touched);
        let length = search.length();
        if length < best - 1e-9 {
            best = length;
        } else {
            search.tour = saved;
            search.reindex();
        }
    }
    search.tour
}

struct LocalSearch<'a> {
    inst: &'a Instance<'a>,
    neighbours: &'a [Vec<usize>],
    tour: Vec<usize>,
    pos: Vec<usize>,
}

impl LocalSearch<'_> {
    fn reindex(&mut self) {
        for (i, &c) in self.tour.iter().enumerate() {
            self.pos[c] = i;
        }
    }

    fn length(&self) -> f64 {
        let n = self.tour.len();
        (0..n)
            .map(|k| self.inst.dist(self.tour[k], self.tour[(k + 1) % n]))
            .sum()
    }

    /// Improving moves until none is left, starting from the nodes in `queue`.
    fn run(&mut self, queue: Vec<usize>) {
        const EPS: f64 = 1e-9;
        let n = self.tour.len();
        let mut queued = vec![false; n];
        let mut active = std::collections::VecDeque::new();
        for c in queue {
            if !queued[c] {
                queued[c] = true;
                active.push_back(c);
            }
        }
        while let Some(a) = active.pop_front() {
            queued[a] = false;
            let (inst, nb) = (self.inst, self.neighbours);
            let improved = two_opt_move(inst, nb, &mut self.tour, &mut self.pos, a, EPS)
                .or_else(|| or_opt_move(inst, nb, &mut self.tour, &mut self.pos, a, EPS));
            for c in improved.into_iter().flatten() {
                if !queued[c] {
                    queued[c] = true;
                    active.push_back(c);
                }
            }
        }
    }

    /// Swaps two adjacent short segments B and C after a random position (A B C D → A C B D),
    /// a move 2-opt and Or-opt cannot undo in one step; returns the nodes at the cuts.
    fn double_bridge(&mut self, rng: &mut crate::generate::rng::Rng) -> Vec<usize> {
        let n = self.tour.len();
        let span = KICK_SPAN.min(n / 4).max(3);
        let start = rng.below(n);
        self.tour.rotate_left(start);
        let mut cuts = [
            1 + rng.below(span),
            1 + rng.below(span),
            1 + rng.below(span),
        ];
        cuts.sort_unstable();
        let (a, b, c) = (cuts[0], cuts[1].max(cuts[0] + 1), cuts[2].max(cuts[1] + 2));
        let c = c.min(n - 1);
        let touched = [0, a, a + 1, b, b + 1, c, (c + 1) % n]
            .iter()
            .filter(|&&i| i < n)
            .map(|&i| self.tour[i])
            .collect();
        // After the rotation A = 0..=a, B = a+1..=b, C = b+1..=c; swapping B and C is one
        // rotation of their joint run.
        if b < c {
            self.tour[a + 1..=c].rotate_left(b - a);
        }
        self.reindex();
        touched
    }
}

fn succ(tour: &[usize], pos: &[usize], c: usize) -> usize {
    tour[(pos[c] + 1) % tour.len()]
}

fn pred(tour: &[usize], pos: &[usize], c: usize) -> usize {
    tour[(pos[c] + tour.len() - 1) % tour.len()]
}

/// Reverses the tour between positions `i` and `j` inclusive (cyclically, i → j), by reversing
/// whichever side is shorter (both give the same cyclic tour).
fn reverse(tour: &mut [usize], pos: &mut [usize], i: usize, j: usize) {
    let n = tour.len();
    let inner = (j + n - i) % n + 1;
    let (mut a, mut b, len) = if inner * 2 <= n {
        (i, j, inner)
    } else {
        ((j + 1) % n, (i + n - 1) % n, n - inner)
    };
    for _ in 0..len / 2 {
        tour.swap(a, b);
        pos[tour[a]] = a;
        pos[tour[b]] = b;
        a = (a + 1) % n;
        b = (b + n - 1) % n;
    }
}

/// The best improving 2-opt move at `a`; returns the touched nodes.
fn two_opt_move(
    inst: &Instance,
    neighbours: &[Vec<usize>],
    tour: &mut [usize],
    pos: &mut [usize],
    a: usize,
    eps: f64,
) -> Option<Vec<usize>> {
    for forward in [true, false] {
        let an = if forward {
            succ(tour, pos, a)
        } else {
            pred(tour, pos, a)
        };
        let d_a = inst.dist(a, an);
        for &c in &neighbours[a] {
            let d_ac = inst.dist(a, c);
            if d_ac >= d_a {
                break;
            }
            let cn = if forward {
                succ(tour, pos, c)
            } else {
                pred(tour, pos, c)
            };
            if c == an || cn == a {
                continue;
            }
            let gain = d_a + inst.dist(c, cn) - d_ac - inst.dist(an, cn);
            if gain > eps {
                // forward: a→an … c→cn becomes a→c … an→cn: reverse an..c.
                if forward {
                    reverse(tour, pos, pos[an], pos[c]);
                } else {
                    reverse(tour, pos, pos[c], pos[an]);
                }
                return Some(vec![a, an, c, cn]);
            }
        }
    }
    None
}

/// Or-opt: move a run of 1–3 nodes starting at `a` (forward) between two neighbouring nodes
/// elsewhere, in either orientation; returns the touched nodes.
fn or_opt_move(
    inst: &Instance,
    neighbours: &[Vec<usize>],
    tour: &mut Vec<usize>,
    pos: &mut [usize],
    a: usize,
    eps: f64,
) -> Option<Vec<usize>> {
    let n = tour.len();
    for len in 1..=3usize {
        if n < len + 3 {
            break;
        }
        let i = pos[a];
        let seg: Vec<usize> = (0..len).map(|k| tour[(i + k) % n]).collect();
        let (s1, s2) = (seg[0], seg[len - 1]);
        let p = tour[(i + n - 1) % n];
        let x = tour[(i + len) % n];
        let removal = inst.dist(p, s1) + inst.dist(s2, x) - inst.dist(p, x);
        if removal <= eps {
            continue;
        }
        for &end in &[s1, s2] {
            for &c in &neighbours[end] {
                if seg.contains(&c) {
                    continue;
                }
                for d in [succ(tour, pos, c), pred(tour, pos, c)] {
                    if seg.contains(&d) {
                        continue;
                    }
                    // Insert between c and d with `end` next to c.
                    let other = if end == s1 { s2 } else { s1 };
                    let add = inst.dist(c, end) + inst.dist(other, d) - inst.dist(c, d);
                    if removal - add > eps {
                        // Rebuild: drop the run, then insert it between c and d.
                        let mut rest: Vec<usize> =
                            tour.iter().copied().filter(|v| !seg.contains(v)).collect();
                        let pc = rest.iter().position(|&v| v == c).expect("c stays");
                        let pd = rest.iter().position(|&v| v == d).expect("d stays");
                        let m = rest.len();
                        // Runs are inserted in the orientation that puts `end` beside c.
                        let mut run = seg.clone();
                        let after_c = (pc + 1) % m == pd;
                        if after_c != (end == s1) {
                            run.reverse();
                        }
                        let at = if after_c { pc + 1 } else { pd + 1 };
                        rest.splice(at..at, run);
                        *tour = rest;
                        for (k, &v) in tour.iter().enumerate() {
                            pos[v] = k;
                        }
                        let mut touched = seg.clone();
                        touched.extend([p, x, c, d]);
                        return Some(touched);
                    }
                }
            }
        }
    }
    None
}

//! Faces in a photo: where a portrait's eyes, nose and mouth are, so the route can draw them
//! before the hair's and the background's texture (issue 25's portraits).
//!
//! The detectors are two of OpenCV's Haar cascades, Intel License Agreement
//! (`models/haar/README.md`): Lienhart's tree-based frontal face (`frontalface_alt2`) and
//! Bradley's profile face (`profileface`, run on the image and on its mirror for faces turned
//! either way), converted to JSON by `scripts/haar_cascade.py` with every number kept and
//! compiled in. Each is evaluated as OpenCV's `CascadeClassifier::detectMultiScale` does: the
//! image shrunk by 1.1 a scale by linear interpolation (`INTER_LINEAR`), a 20 × 20 window
//! every 2 px (every px beyond scale 2), each window normalised by its inner 18 × 18 px's
//! standard deviation (a window flatter than 10 grey levels is no face), the stages' sums of
//! tree leaves against their thresholds, and the hits grouped as `groupRectangles` groups them
//! (a face is at least four overlapping hits). On the seven fixture photos and their mirror
//! images each finds what OpenCV 4.10 finds with it, each box within 8 % of its size
//! (`tests/faces.rs`). They need no runtime
//! beyond this file (650 kB of JSON) and take 70–180 ms a photo on two cores, looking for
//! faces of at least an eighth of the subject.

use std::sync::OnceLock;

use glam::DVec2;
use image::imageops::flip_horizontal;
use image::{GrayImage, Luma, RgbaImage};
use serde::Deserialize;

use super::colour::over_white;

/// The cascades, compiled in.
const FRONTAL_FACE: &str = include_str!("../../../models/haar/frontalface_alt2.json");
const PROFILE_FACE: &str = include_str!("../../../models/haar/profileface.json");

/// How much each scale shrinks the image (`detectMultiScale`'s `scaleFactor`).
const SCALE_STEP: f64 = 1.1;
/// Hits a face needs beyond the first (`minNeighbors`).
const MIN_NEIGHBOURS: usize = 3;
/// How near two hits must be to be one face, a share of their size (`groupRectangles`' eps).
const GROUP_EPS: f64 = 0.2;
/// A window whose inner standard deviation is at most this (grey levels) is flat: no face.
const FLAT_DEVIATION: f64 = 10.0;

/// A face found in the image: its box in source pixels (or, for a target's feature zones,
/// canvas pixels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Face {
    pub lo: DVec2,
    pub hi: DVec2,
}

impl Face {
    pub fn centre(&self) -> DVec2 {
        0.5 * (self.lo + self.hi)
    }

    /// Whether `p` lies in the box (its edges included).
    pub fn contains(&self, p: DVec2) -> bool {
        p.cmpge(self.lo).all() && p.cmple(self.hi).all()
    }
}

#[derive(Deserialize)]
struct Cascade {
    width: usize,
    height: usize,
    stages: Vec<Stage>,
    /// Per feature its rectangles `[x, y, w, h, weight]` in the window.
    features: Vec<Vec<[f64; 5]>>,
}

#[derive(Deserialize)]
struct Stage {
    threshold: f64,
    weak: Vec<Weak>,
}

/// A weak classifier: a small tree whose nodes are `[left, right, feature, threshold]`, a
/// child ≤ 0 naming leaf `-child`.
#[derive(Deserialize)]
struct Weak {
    nodes: Vec<(i32, i32, usize, f64)>,
    leaves: Vec<f64>,
}

impl Cascade {
    /// Refuses a cascade whose trees name features, nodes or leaves it does not have, or
    /// lead back to a node already passed, so the evaluation can index without checks and
    /// every walk down a tree ends.
    fn check(&self) -> Result<(), String> {
        for (s, stage) in self.stages.iter().enumerate() {
            for weak in &stage.weak {
                if weak.nodes.is_empty() {
                    return Err(format!("stage {s}: a tree without nodes"));
                }
                for (k, &(left, right, feature, _)) in weak.nodes.iter().enumerate() {
                    let child_ok = |c: i32| {
                        if c > 0 {
                            (c as usize) > k && (c as usize) < weak.nodes.len()
                        } else {
                            ((-c) as usize) < weak.leaves.len()
                        }
                    };
                    if feature >= self.features.len() || !child_ok(left) || !child_ok(right) {
                        return Err(format!("stage {s}: a tree names what it does not have"));
                    }
                }
            }
        }
        let fits = |r: &[f64; 5]| {
            r[0] >= 0.0
                && r[1] >= 0.0
                && r[0] + r[2] <= self.width as f64
                && r[1] + r[3] <= self.height as f64
        };
        if self.width < 3 || self.height < 3 || !self.features.iter().flatten().all(fits) {
            return Err("a feature's rectangle lies outside the window".to_string());
        }
        Ok(())
    }
}

/// Which of the built-in cascades.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    /// Faces seen from the front (`frontalface_alt2`).
    Frontal,
    /// Faces in profile, looking to the image's left (`profileface`); mirror the image for
    /// the other side.
    Profile,
}

/// A built-in cascade, parsed and checked on first use.
fn cascade(view: View) -> Result<&'static Cascade, String> {
    static FRONTAL: OnceLock<Result<Cascade, String>> = OnceLock::new();
    static PROFILE: OnceLock<Result<Cascade, String>> = OnceLock::new();
    let (cell, text) = match view {
        View::Frontal => (&FRONTAL, FRONTAL_FACE),
        View::Profile => (&PROFILE, PROFILE_FACE),
    };
    cell.get_or_init(|| {
        let c: Cascade = serde_json::from_str(text)
            .map_err(|e| format!("the built-in {view:?} face cascade: {e}"))?;
        c.check()
            .map_err(|e| format!("the built-in {view:?} face cascade: {e}"))?;
        Ok(c)
    })
    .as_ref()
    .map_err(Clone::clone)
}

/// Integral images of one scale: sums and sums of squares, `(w + 1) × (h + 1)`.
struct Integral {
    stride: usize,
    sum: Vec<f64>,
    squares: Vec<f64>,
}

impl Integral {
    fn new(gray: &GrayImage) -> Self {
        let (w, h) = (gray.width() as usize, gray.height() as usize);
        let stride = w + 1;
        let mut sum = vec![0.0; stride * (h + 1)];
        let mut squares = vec![0.0; stride * (h + 1)];
        for y in 0..h {
            let (mut row, mut row_sq) = (0.0, 0.0);
            for x in 0..w {
                let v = f64::from(gray.get_pixel(x as u32, y as u32).0[0]);
                row += v;
                row_sq += v * v;
                let i = (y + 1) * stride + x + 1;
                sum[i] = sum[i - stride] + row;
                squares[i] = squares[i - stride] + row_sq;
            }
        }
        Integral {
            stride,
            sum,
            squares,
        }
    }
}

/// A cascade's rectangles as offsets into one scale's integral table from a window's corner,
/// so a rectangle's sum is four lookups: `corners[k]` (top left, top right, bottom left,
/// bottom right) with `weights[k]`, feature `f` holding rectangles `start[f]..start[f + 1]`.
struct Offsets {
    corners: Vec<[usize; 4]>,
    weights: Vec<f64>,
    start: Vec<usize>,
    /// The inner window the normalisation reads.
    norm: [usize; 4],
}

impl Offsets {
    fn new(cascade: &Cascade, stride: usize) -> Self {
        let corners_of = |x: usize, y: usize, w: usize, h: usize| {
            [
                y * stride + x,
                y * stride + x + w,
                (y + h) * stride + x,
                (y + h) * stride + x + w,
            ]
        };
        let (mut corners, mut weights, mut start) = (Vec::new(), Vec::new(), vec![0]);
        for feature in &cascade.features {
            for r in feature {
                corners.push(corners_of(
                    r[0] as usize,
                    r[1] as usize,
                    r[2] as usize,
                    r[3] as usize,
                ));
                weights.push(r[4]);
            }
            start.push(corners.len());
        }
        let norm = corners_of(1, 1, cascade.width - 2, cascade.height - 2);
        Offsets {
            corners,
            weights,
            start,
            norm,
        }
    }
}

/// The sum of `table` over the rectangle of `corners`, from the window at `base`.
fn rect_sum(table: &[f64], base: usize, [a, b, c, d]: [usize; 4]) -> f64 {
    table[base + d] - table[base + b] - table[base + c] + table[base + a]
}

/// Whether the window at `(x, y)` of one scale passes every stage.
fn is_face(cascade: &Cascade, offsets: &Offsets, table: &Integral, x: usize, y: usize) -> bool {
    let base = y * table.stride + x;
    let area = ((cascade.width - 2) * (cascade.height - 2)) as f64;
    let sum = rect_sum(&table.sum, base, offsets.norm);
    let squares = rect_sum(&table.squares, base, offsets.norm);
    // area × the window's standard deviation, as OpenCV normalises.
    let norm = area * squares - sum * sum;
    if norm <= 0.0 || area / norm.sqrt() >= 1.0 / FLAT_DEVIATION {
        return false;
    }
    let inverse = 1.0 / norm.sqrt();
    let feature = |f: usize| {
        (offsets.start[f]..offsets.start[f + 1])
            .map(|k| offsets.weights[k] * rect_sum(&table.sum, base, offsets.corners[k]))
            .sum::<f64>()
            * inverse
    };
    cascade.stages.iter().all(|stage| {
        let total: f64 = stage
            .weak
            .iter()
            .map(|weak| {
                let mut node = 0i32;
                loop {
                    let (left, right, f, threshold) = weak.nodes[node as usize];
                    node = if feature(f) < threshold { left } else { right };
                    if node <= 0 {
                        break weak.leaves[(-node) as usize];
                    }
                }
            })
            .sum();
        total >= stage.threshold
    })
}

/// The image in grey as OpenCV weighs it (0.299 R + 0.587 G + 0.114 B), alpha over white.
fn grey(image: &RgbaImage) -> GrayImage {
    GrayImage::from_fn(image.width(), image.height(), |x, y| {
        let [r, g, b, _] = over_white(image.get_pixel(x, y).0);
        let v = 0.299 * f64::from(r) + 0.587 * f64::from(g) + 0.114 * f64::from(b);
        Luma([v.round().min(255.0) as u8])
    })
}

/// `gray` resized to `w × h` by linear interpolation between the two nearest pixels each
/// way (pixel centres aligned), as OpenCV's `INTER_LINEAR` shrinks each scale: a filter
/// that averages all the pixels a smaller one covers (image's `Triangle`) smooths what the
/// cascade was trained to see sharp, and found a face in the coffee cup's saucer.
fn shrink(gray: &GrayImage, w: usize, h: usize) -> GrayImage {
    let (sw, sh) = (gray.width() as usize, gray.height() as usize);
    let taps = |dst: usize, src: usize| -> Vec<(usize, usize, f64)> {
        let scale = src as f64 / dst as f64;
        (0..dst)
            .map(|d| {
                let f = ((d as f64 + 0.5) * scale - 0.5).max(0.0);
                let i = (f.floor() as usize).min(src - 1);
                (i, (i + 1).min(src - 1), f - i as f64)
            })
            .collect()
    };
    let (xs, ys) = (taps(w, sw), taps(h, sh));
    let px = |x: usize, y: usize| f64::from(gray.get_pixel(x as u32, y as u32).0[0]);
    GrayImage::from_fn(w as u32, h as u32, |x, y| {
        let (x0, x1, fx) = xs[x as usize];
        let (y0, y1, fy) = ys[y as usize];
        let top = px(x0, y0) * (1.0 - fx) + px(x1, y0) * fx;
        let bottom = px(x0, y1) * (1.0 - fx) + px(x1, y1) * fx;
        Luma([(top * (1.0 - fy) + bottom * fy).round().min(255.0) as u8])
    })
}

/// Every window of every scale that passes the cascade, in source pixels `(x, y, w, h)`,
/// sorted; the scales are shared among the cores.
fn hits(cascade: &Cascade, image: &RgbaImage, min_side: f64) -> Vec<[f64; 4]> {
    let gray = grey(image);
    let (w, h) = (f64::from(image.width()), f64::from(image.height()));
    let (cw, ch) = (cascade.width, cascade.height);
    let mut scales = Vec::new();
    let mut factor: f64 = 1.0;
    loop {
        let (sw, sh) = ((w / factor).round() as usize, (h / factor).round() as usize);
        if sw < cw + 1 || sh < ch + 1 {
            break;
        }
        if (cw as f64 * factor).round() >= min_side {
            scales.push((factor, sw, sh));
        }
        factor *= SCALE_STEP;
    }
    let scan = |&(factor, sw, sh): &(f64, usize, usize)| {
        let table = Integral::new(&shrink(&gray, sw, sh));
        let offsets = Offsets::new(cascade, table.stride);
        let step = if factor > 2.0 { 1 } else { 2 };
        let (win_w, win_h) = ((cw as f64 * factor).round(), (ch as f64 * factor).round());
        let mut out = Vec::new();
        for y in (0..=sh - ch).step_by(step) {
            for x in (0..=sw - cw).step_by(step) {
                if is_face(cascade, &offsets, &table, x, y) {
                    let (x, y) = ((x as f64 * factor).round(), (y as f64 * factor).round());
                    out.push([x, y, win_w, win_h]);
                }
            }
        }
        out
    };
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut out: Vec<[f64; 4]> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..threads)
            .map(|t| {
                let (scales, scan) = (&scales, &scan);
                s.spawn(move || {
                    scales
                        .iter()
                        .skip(t)
                        .step_by(threads)
                        .flat_map(scan)
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().expect("a face scan does not panic"))
            .collect()
    });
    out.sort_by(|a, b| a.partial_cmp(b).expect("hits are finite"));
    out
}

/// Whether two hits are one face (OpenCV's `SimilarRects`).
fn similar(a: &[f64; 4], b: &[f64; 4]) -> bool {
    let delta = GROUP_EPS * 0.5 * (a[2].min(b[2]) + a[3].min(b[3]));
    (a[0] - b[0]).abs() <= delta
        && (a[1] - b[1]).abs() <= delta
        && (a[0] + a[2] - b[0] - b[2]).abs() <= delta
        && (a[1] + a[3] - b[1] - b[3]).abs() <= delta
}

/// The hits grouped into faces as `groupRectangles` does: classes of similar hits (their
/// transitive closure), each the mean of its hits when it has more than [`MIN_NEIGHBOURS`];
/// then a face lying inside a larger one that more hits found is dropped.
fn group(hits: &[[f64; 4]]) -> Vec<([f64; 4], usize)> {
    let mut parent: Vec<usize> = (0..hits.len()).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for i in 0..hits.len() {
        for j in 0..i {
            if similar(&hits[i], &hits[j]) {
                let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                parent[a] = b;
            }
        }
    }
    let mut classes: std::collections::BTreeMap<usize, ([f64; 4], usize)> = Default::default();
    for (i, hit) in hits.iter().enumerate() {
        let r = root(&mut parent, i);
        let e = classes.entry(r).or_insert(([0.0; 4], 0));
        for (sum, v) in e.0.iter_mut().zip(hit) {
            *sum += v;
        }
        e.1 += 1;
    }
    let faces: Vec<([f64; 4], usize)> = classes
        .into_values()
        .filter(|(_, n)| *n > MIN_NEIGHBOURS)
        .map(|(s, n)| (s.map(|v| (v / n as f64).round()), n))
        .collect();
    faces
        .iter()
        .enumerate()
        .filter(|(i, (a, na))| {
            !faces.iter().enumerate().any(|(j, (b, nb))| {
                let (dx, dy) = ((b[2] * GROUP_EPS).round(), (b[3] * GROUP_EPS).round());
                *i != j
                    && a[0] >= b[0] - dx
                    && a[1] >= b[1] - dy
                    && a[0] + a[2] <= b[0] + b[2] + dx
                    && a[1] + a[3] <= b[1] + b[3] + dy
                    && (*nb > (*na).max(3) || *na < 3)
            })
        })
        .map(|(_, f)| *f)
        .collect()
}

/// The faces in `image` at least `min_side` px wide: the frontal ones, largest first, then
/// those in profile either way (the profile cascade run on the image and on its mirror)
/// whose centre lies in no face already found.
pub fn faces(image: &RgbaImage, min_side: f64) -> Result<Vec<Face>, String> {
    let mut found = faces_seen(View::Frontal, image, min_side)?;
    let w = f64::from(image.width());
    let mirrored = faces_seen(View::Profile, &flip_horizontal(image), min_side)?
        .into_iter()
        .map(|f| Face {
            lo: DVec2::new(w - f.hi.x, f.lo.y),
            hi: DVec2::new(w - f.lo.x, f.hi.y),
        });
    for p in faces_seen(View::Profile, image, min_side)?
        .into_iter()
        .chain(mirrored)
    {
        if !found.iter().any(|f| f.contains(p.centre())) {
            found.push(p);
        }
    }
    Ok(found)
}

/// The faces `view`'s cascade finds in `image`, at least `min_side` px wide, largest first.
pub fn faces_seen(view: View, image: &RgbaImage, min_side: f64) -> Result<Vec<Face>, String> {
    let cascade = cascade(view)?;
    let mut found: Vec<Face> = group(&hits(cascade, image, min_side))
        .into_iter()
        .map(|(r, _)| Face {
            lo: DVec2::new(r[0], r[1]),
            hi: DVec2::new(r[0] + r[2], r[1] + r[3]),
        })
        .collect();
    found.sort_by(|a, b| (b.hi - b.lo).x.total_cmp(&(a.hi - a.lo).x));
    Ok(found)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_cascade_parses_and_names_only_what_it_has() {
        let c = cascade(View::Frontal).expect("the cascade parses");
        assert_eq!((c.width, c.height), (20, 20));
        assert_eq!(c.stages.len(), 20);
    }

    #[test]
    fn a_cascade_naming_what_it_lacks_or_looping_is_refused() {
        let with_nodes = |nodes: &str| {
            format!(
                r#"{{"width":20,"height":20,"features":[[[0,0,4,4,-1],[0,0,2,4,2]]],
                "stages":[{{"threshold":0.5,"weak":[{{"nodes":{nodes},"leaves":[0.1,0.9]}}]}}]}}"#
            )
        };
        let parse = |text: String| serde_json::from_str::<Cascade>(&text).unwrap().check();
        assert!(parse(with_nodes("[[0,-1,0,0.01]]")).is_ok());
        for bad in [
            "[]",
            "[[0,-2,0,0.01]]",
            "[[0,-1,1,0.01]]",
            "[[1,-1,0,0.01],[1,-1,0,0.02]]",
        ] {
            assert!(parse(with_nodes(bad)).is_err(), "{bad}");
        }
        let outside = with_nodes("[[0,-1,0,0.01]]").replace("[0,0,4,4,-1]", "[18,0,4,4,-1]");
        assert!(parse(outside).is_err());
    }

    #[test]
    fn a_flat_or_noisy_image_has_no_face() {
        let flat = RgbaImage::from_pixel(200, 160, image::Rgba([128, 128, 128, 255]));
        assert!(faces(&flat, 0.0).unwrap().is_empty());
        let mut state = 7u64;
        let noise = RgbaImage::from_fn(200, 160, |_, _| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let v = (state >> 56) as u8;
            image::Rgba([v, v, v, 255])
        });
        assert!(faces(&noise, 0.0).unwrap().is_empty());
    }

    #[test]
    fn hits_of_one_face_group_into_it_and_a_lone_hit_is_dropped() {
        let mut hits: Vec<[f64; 4]> = (0..5)
            .map(|k| [100.0 + k as f64, 50.0, 40.0, 40.0])
            .collect();
        hits.push([300.0, 300.0, 40.0, 40.0]);
        let faces = group(&hits);
        assert_eq!(faces, vec![([102.0, 50.0, 40.0, 40.0], 5)]);
    }
}

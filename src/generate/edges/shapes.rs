//! Closed shapes: the flat patches of colour inside the subject that a person draws round —
//! an eye, a spot, a headlight, a windshield, a flower's centre, and the subject's holes (the
//! paper inside a line-art window) — each as ONE loop along its rim.
//!
//! The edge map finds such a rim as steps and stroke sides, which the tracing cuts into short
//! pieces wherever another edge meets it (the headlight's rim into pieces under the 40 px a
//! fragment needs), and on luminance alone, where a yellow centre on white petals or a black
//! window frame on a dark blue cab is no step at all. A shape is found on colour instead: a
//! region of flat pixels (colour gradient under [`FLAT_PER_PX`]) joined where neighbours
//! differ by at most [`JOIN_STEP`] — so a gradient fill is one region, but the soft ramp
//! where it meets its frame is not a bridge to the next — of a drawable size, compact (not a
//! stripe: strokes are drawn along their centre lines, and a region mostly of a stroke's ink
//! is left to it), off the outline, and standing out from its surroundings by
//! [`MIN_CONTRAST`]. Its loop is the region's outer border (holes filled), grown back out
//! to the rim — where the step to its surroundings is half made ([`grow_to_rim`]) — that the
//! flat test takes off.
//!
//! Photos are left out: their flat patches are few and small, and their shapes not measured.

use std::collections::VecDeque;

use glam::DVec2;

use super::Edge;
use super::graph::Fragment;
use crate::generate::field::Field;
use crate::generate::imageops::{count, dilate, distance_field, fill_holes, neighbours4, to_gray};

/// A pixel is flat when no channel's gradient (0–1 per px, at σ = 1 px) exceeds the level;
/// shapes are found at the first level, then at the second where the first found none. At
/// 6/255 the truck's windshield, a gradient fill, is one region that stops at its frame; at
/// 10/255 it ran round the frame's soft corner into the side window and was no shape. The
/// daisy's yellow centre, a radial gradient of 6.7/255 per px, is flat only at 12/255.
const FLAT_PER_PX: [f64; 2] = [6.0 / 255.0, 12.0 / 255.0];
/// A region at the second level lying this much or more inside a shape already found is
/// that shape again.
const MAX_COVERED: f64 = 0.3;
/// Flat neighbours join when no channel differs by more than this (0–1).
const JOIN_STEP: f64 = 10.0 / 255.0;
/// The smallest shape (canvas px²): an eye of 7 px.
const MIN_SHAPE_PX: usize = 40;
/// The largest shape, a share of the subject's area: a window, not a whole body panel.
const MAX_SHAPE_SHARE: f64 = 0.08;
/// The least compactness 4πA/P² (a disc 1, a 3:1 rectangle 0.59, a stripe 6 px by 60 0.3).
const MIN_COMPACTNESS: f64 = 0.3;
/// The least inner radius (px): a region thinner than this is a sliver between edges.
const MIN_INRADIUS: f64 = 2.5;
/// How far the shape's colour must stand from its surroundings' (0–1, see [`contrast`]).
const MIN_CONTRAST: f64 = 40.0 / 255.0;
/// The ring (px from the grown shape) whose colour the shape is measured against: beyond
/// the pixel of antialiasing the grown rim leaves.
const RING: (f64, f64) = (2.0, 4.0);
/// A shape whose rim lies along the outline for more than this share is the subject's own
/// edge, which the outline draws.
const MAX_ON_OUTLINE: f64 = 0.3;
/// A shape that is mostly a stroke's ink is drawn along the stroke's centre line instead.
const MAX_INK_SHARE: f64 = 0.5;

/// The closed shapes of the subject as loops (kind [`Edge::Line`], strength its contrast).
/// `colour` is the canvas' red, green and blue (composited on white), `mask` the subject with
/// its holes filled, `ink` the strokes drawn along their centre lines, `outline` the
/// subject's outline pixels.
pub fn closed_shapes(
    colour: &[Field; 3],
    mask: &[bool],
    ink: &[bool],
    outline: &[bool],
) -> Vec<Fragment> {
    let n = colour[0].width;
    let gradient: Vec<Vec<f64>> = colour
        .iter()
        .map(|c| crate::generate::imageops::sobel(&c.blur(1.0)))
        .collect();
    let area = count(mask) as f64;
    let near_outline = dilate(outline, n, 2);
    let mut shapes: Vec<Fragment> = Vec::new();
    let mut covered = vec![false; n * n];
    for level in FLAT_PER_PX {
        // Sobel's magnitude on 0–255 is 8 × 255 per unit of value per px.
        let flat: Vec<bool> = (0..n * n)
            .map(|i| mask[i] && gradient.iter().all(|g| g[i] / (8.0 * 255.0) <= level))
            .collect();
        let share =
            |r: &[usize], on: &[bool]| r.iter().filter(|&&i| on[i]).count() as f64 / r.len() as f64;
        let found: Vec<(Fragment, Vec<usize>)> = flat_regions(colour, &flat, n)
            .into_iter()
            .filter(|r| r.len() >= MIN_SHAPE_PX && r.len() as f64 <= MAX_SHAPE_SHARE * area)
            .filter(|r| share(r, ink) < MAX_INK_SHARE && share(r, &covered) < MAX_COVERED)
            .filter_map(|r| shape_loop(&r, colour, mask, &near_outline, n))
            .collect();
        for (shape, inside) in found {
            for i in inside {
                covered[i] = true;
            }
            shapes.push(shape);
        }
    }
    shapes
}

/// The flat pixels in regions: 4-connected, neighbours within [`JOIN_STEP`] on every channel.
fn flat_regions(colour: &[Field; 3], flat: &[bool], n: usize) -> Vec<Vec<usize>> {
    let joins = |a: usize, b: usize| {
        colour
            .iter()
            .all(|c| (c.data[a] - c.data[b]).abs() <= JOIN_STEP)
    };
    let mut seen = vec![false; n * n];
    let mut regions = Vec::new();
    let mut queue = VecDeque::new();
    for start in 0..n * n {
        if !flat[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        queue.push_back(start);
        let mut region = Vec::new();
        while let Some(i) = queue.pop_front() {
            region.push(i);
            for j in neighbours4(i, n, n) {
                if flat[j] && !seen[j] && joins(i, j) {
                    seen[j] = true;
                    queue.push_back(j);
                }
            }
        }
        regions.push(region);
    }
    regions
}

/// The loop round one region, if it is a shape to draw: its holes filled and grown back out
/// to the rim its flat test took off, compact, thick enough, off the outline and standing
/// out from its surroundings; with the loop, the canvas pixels it encloses.
fn shape_loop(
    region: &[usize],
    colour: &[Field; 3],
    mask: &[bool],
    near_outline: &[bool],
    n: usize,
) -> Option<(Fragment, Vec<usize>)> {
    const MARGIN: usize = 7;
    let (mut x0, mut y0, mut x1, mut y1) = (n, n, 0, 0);
    for &i in region {
        let (x, y) = (i % n, i / n);
        (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
    }
    let (x0, y0) = (x0.saturating_sub(MARGIN), y0.saturating_sub(MARGIN));
    let (x1, y1) = ((x1 + MARGIN).min(n - 1), (y1 + MARGIN).min(n - 1));
    let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
    let local = |i: usize| (i / n - y0) * w + (i % n - x0);
    let global = |k: usize| (k / w + y0) * n + (k % w + x0);
    let mut own = vec![false; w * h];
    for &i in region {
        own[local(i)] = true;
    }
    let filled = fill_holes(&own, w);
    let grown: Vec<bool> = dilate(&filled, w, 1)
        .into_iter()
        .enumerate()
        .map(|(k, g)| g && mask[global(k)])
        .collect();
    let own = mean_colour(colour, region);
    let contrast = contrast(&grown, own, colour, w, &global);
    if contrast < MIN_CONTRAST {
        return None;
    }
    let grown = grow_to_rim(grown, own, colour, mask, contrast, w, &global);
    let rim = outer_contour(&grown, w)?;
    let mut points: Vec<DVec2> = rim
        .iter()
        .map(|&k| DVec2::new((k % w + x0) as f64 + 0.5, (k / w + y0) as f64 + 0.5))
        .collect();
    points.push(points[0]);
    let length: f64 = points.windows(2).map(|p| p[0].distance(p[1])).sum();
    let area = count(&grown) as f64;
    if 4.0 * std::f64::consts::PI * area / (length * length) < MIN_COMPACTNESS {
        return None;
    }
    let inradius = distance_field(&grown.iter().map(|&g| !g).collect::<Vec<_>>(), w)
        .data
        .into_iter()
        .fold(0.0, f64::max);
    if inradius < MIN_INRADIUS {
        return None;
    }
    let on_outline = rim.iter().filter(|&&k| near_outline[global(k)]).count() as f64;
    if on_outline > MAX_ON_OUTLINE * rim.len() as f64 {
        return None;
    }
    let inside = (0..grown.len()).filter(|&k| grown[k]).map(global).collect();
    let shape = Fragment {
        pixels: rim.iter().map(|&k| global(k)).collect(),
        points,
        kind: Edge::Line,
        strength: contrast.min(1.0),
        length,
        closed: true,
        emphasis: 1.0,
    };
    Some((shape, inside))
}

/// `shape` (a crop `w` wide) grown out to its rim: by up to [`RIM_GROWTH`] px into the
/// subject's pixels whose colour lies within half of `contrast` of the region's own (`own`) on
/// every channel — to about where the step to its surroundings is half made, which is where an
/// edge detector, and a viewer, puts the shape's edge. The flat test alone stops up to 2 px
/// short of it (its gradient at σ = 1 px), so a line-art window's loop ran 2–3 px inside its
/// frame's ink, off the edges it stands for (the old car's windows: BENCHMARKS.md,
/// thirteenth run).
fn grow_to_rim(
    mut shape: Vec<bool>,
    own: [f64; 3],
    colour: &[Field; 3],
    mask: &[bool],
    contrast: f64,
    w: usize,
    global: &impl Fn(usize) -> usize,
) -> Vec<bool> {
    let h = shape.len() / w;
    let near_own = |i: usize| {
        colour
            .iter()
            .zip(&own)
            .all(|(c, o)| (c.data[i] - o).abs() <= 0.5 * contrast)
    };
    for _ in 0..RIM_GROWTH {
        let ring: Vec<usize> = (0..shape.len())
            .filter(|&k| !shape[k] && neighbours4(k, w, h).any(|j| shape[j]))
            .filter(|&k| mask[global(k)] && near_own(global(k)))
            .collect();
        if ring.is_empty() {
            break;
        }
        for k in ring {
            shape[k] = true;
        }
    }
    shape
}

/// The most a shape grows past its flat pixels' rim ([`grow_to_rim`]), px.
const RIM_GROWTH: usize = 3;

/// The mean colour of the canvas pixels `at`.
fn mean_colour(colour: &[Field; 3], at: &[usize]) -> [f64; 3] {
    let n = at.len().max(1) as f64;
    [0, 1, 2].map(|k| at.iter().map(|&i| colour[k].data[i]).sum::<f64>() / n)
}

/// The largest, over the channels, of the mean difference between the ring [`RING`] px
/// outside a region's (grown) shape and the region's mean colour `own`: a line-art window's
/// frame, a thin dark line with paper beyond, counts as the share of the ring it fills.
/// `shape` is a crop `w` wide, which `global` maps to the canvas.
fn contrast(
    shape: &[bool],
    own: [f64; 3],
    colour: &[Field; 3],
    w: usize,
    global: &impl Fn(usize) -> usize,
) -> f64 {
    let to_shape = distance_field(shape, w);
    let ring: Vec<usize> = (0..shape.len())
        .filter(|&k| (RING.0..=RING.1).contains(&to_shape.data[k]))
        .map(global)
        .collect();
    if ring.is_empty() {
        return 0.0;
    }
    colour
        .iter()
        .zip(own)
        .map(|(c, own)| {
            ring.iter().map(|&i| (c.data[i] - own).abs()).sum::<f64>() / ring.len() as f64
        })
        .fold(0.0, f64::max)
}

/// The longest outer boundary of `on` (`w` wide) as its pixels in order (Suzuki–Abe border
/// following, imageproc's `find_contours`).
fn outer_contour(on: &[bool], w: usize) -> Option<Vec<usize>> {
    use imageproc::contours::{BorderType, find_contours};
    find_contours::<i32>(&to_gray(on, w))
        .into_iter()
        .filter(|c| c.border_type == BorderType::Outer && c.points.len() >= 4)
        .max_by_key(|c| c.points.len())
        .map(|c| {
            c.points
                .iter()
                .map(|p| p.y as usize * w + p.x as usize)
                .collect()
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::canvas::CANVAS;

    /// A grey square subject (100–412) holding, in colours of nearly equal luminance, a blue
    /// ellipse (semi-axes 40 × 22 at 200, 200), a blue stripe 5 px wide and 150 long, and a
    /// blue bar lining the subject's right side.
    fn scene() -> ([Field; 3], Vec<bool>, Vec<bool>) {
        let n = CANVAS;
        let inside = |x: f64, y: f64| (100.0..412.0).contains(&x) && (100.0..412.0).contains(&y);
        let ellipse =
            |x: f64, y: f64| ((x - 200.0) / 40.0).powi(2) + ((y - 200.0) / 22.0).powi(2) <= 1.0;
        let stripe = |x: f64, y: f64| (150.0..300.0).contains(&x) && (330.0..335.0).contains(&y);
        let bar = |x: f64, y: f64| (380.0..412.0).contains(&x) && (150.0..350.0).contains(&y);
        let mut colour = [0, 1, 2].map(|_| Field::new(n, n));
        for y in 0..n {
            for x in 0..n {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let rgb = if !inside(px, py) {
                    [1.0, 1.0, 1.0]
                } else if ellipse(px, py) || stripe(px, py) || bar(px, py) {
                    [0.25, 0.45, 1.0]
                } else {
                    [0.45, 0.45, 0.45]
                };
                for c in 0..3 {
                    colour[c].data[y * n + x] = rgb[c];
                }
            }
        }
        let mask: Vec<bool> = (0..n * n)
            .map(|i| inside((i % n) as f64 + 0.5, (i / n) as f64 + 0.5))
            .collect();
        let outline: Vec<bool> = (0..n * n)
            .map(|i| {
                let (x, y) = (i % n, i / n);
                mask[i] && (x == 100 || x == 411 || y == 100 || y == 411)
            })
            .collect();
        (colour, mask, outline)
    }

    #[test]
    fn a_patch_of_colour_is_one_loop_round_its_rim_and_a_stripe_is_none() {
        let (colour, mask, outline) = scene();
        let ink = vec![false; mask.len()];
        let shapes = closed_shapes(&colour, &mask, &ink, &outline);
        assert_eq!(shapes.len(), 1, "only the ellipse: {} shapes", shapes.len());
        let loop_ = &shapes[0];
        assert!(loop_.closed && loop_.kind == Edge::Line);
        assert_eq!(loop_.points.first(), loop_.points.last());
        // Every point on the ellipse's rim, within 1.25 px: the loop runs through the centres
        // of the shape's own outermost pixels, grown out to the step (the flat test alone,
        // σ = 1 px, leaves it up to 2.2 px inside).
        for p in &loop_.points {
            let (u, v) = ((p.x - 200.0) / 40.0, (p.y - 200.0) / 22.0);
            let r = u.hypot(v);
            let off = (r - 1.0).abs() * 22.0;
            assert!(off <= 1.25, "{p} is {off:.1} px off the rim");
        }
        // Round the whole ellipse: its length within 10 % of the perimeter (Ramanujan).
        let (a, b) = (40.0f64, 22.0f64);
        let h = ((a - b) / (a + b)).powi(2);
        let perimeter =
            std::f64::consts::PI * (a + b) * (1.0 + 3.0 * h / (10.0 + (4.0 - 3.0 * h).sqrt()));
        assert!(
            (loop_.length / perimeter - 1.0).abs() < 0.1,
            "{} of {perimeter:.0}",
            loop_.length
        );
        assert!(loop_.strength > 0.4, "contrast {}", loop_.strength);
    }

    /// Line art: white paper with a window, a 60 × 40 px rectangle framed by a black line
    /// 3 px wide whose sides are antialiased over a pixel, inside a subject of paper.
    #[test]
    fn a_line_art_windows_loop_runs_along_the_inside_of_its_frame() {
        let n = CANVAS;
        // Ink of the frame at a pixel centre: 1 inside the 3-px line, a ramp over a pixel.
        let (x0, y0, x1, y1) = (200.0, 200.0, 260.0, 240.0);
        let ink = |x: f64, y: f64| {
            let inside = (x - x0).min(x1 - x).min(y - y0).min(y1 - y);
            let outside = (x0 - 3.0 - x)
                .max(x - x1 - 3.0)
                .max(y0 - 3.0 - y)
                .max(y - y1 - 3.0);
            // Signed distance into the line: the larger of the two sides' depths.
            let depth = (-inside).min(-outside);
            (depth + 0.5).clamp(0.0, 1.0)
        };
        let mut colour = [0, 1, 2].map(|_| Field::new(n, n));
        for y in 0..n {
            for x in 0..n {
                let v = 1.0 - ink(x as f64 + 0.5, y as f64 + 0.5);
                for c in &mut colour {
                    c.data[y * n + x] = v;
                }
            }
        }
        let mask: Vec<bool> = (0..n * n)
            .map(|i| (100..412).contains(&(i % n)) && (100..412).contains(&(i / n)))
            .collect();
        let outline: Vec<bool> = (0..n * n)
            .map(|i| mask[i] && [100, 411].iter().any(|&e| i % n == e || i / n == e))
            .collect();
        let shapes = closed_shapes(&colour, &mask, &vec![false; n * n], &outline);
        let window = shapes
            .iter()
            .find(|s| s.points.iter().all(|p| (190.0..270.0).contains(&p.x)))
            .expect("the window is a shape");
        // Each point within a pixel and a half of the frame's inner side (the ink's half
        // level lies on it); the flat test alone kept the loop 2–3 px inside.
        for p in &window.points {
            let to_frame = (p.x - x0).min(x1 - p.x).min(p.y - y0).min(y1 - p.y);
            assert!(
                to_frame.abs() <= 1.5,
                "{p} is {to_frame:.1} px from the frame"
            );
        }
    }

    #[test]
    fn a_patch_that_is_a_strokes_ink_is_left_to_the_stroke() {
        let (colour, mask, outline) = scene();
        let n = CANVAS;
        let ellipse_ink: Vec<bool> = (0..n * n)
            .map(|i| {
                let (x, y) = ((i % n) as f64 + 0.5, (i / n) as f64 + 0.5);
                ((x - 200.0) / 40.0).powi(2) + ((y - 200.0) / 22.0).powi(2) <= 1.0
            })
            .collect();
        assert!(closed_shapes(&colour, &mask, &ellipse_ink, &outline).is_empty());
    }
}

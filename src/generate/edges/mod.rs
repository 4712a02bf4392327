//! Edge maps on the canvas: what the line should draw — the subject's outline (section 10 of
//! the method), strokes of ink as their centre lines, and the colour steps between patches
//! (see [`EdgeSettings`]). Photos and clip art are read the same way: which of these edges is
//! worth drawing is the route's choice, by salience ([`crate::generate::route`]).

pub mod graph;
pub mod shapes;

use crate::generate::canvas::CANVAS;
use crate::generate::field::Field;
use crate::generate::imageops::{
    canny_of_pre_blurred, canny_pre_blur, components, count_by_label, dilate, distance_field,
    field_to_gray, from_gray, sobel, thin, to_gray,
};

/// Kind of an edge pixel; each kind has its own weight in the coverage term.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Edge {
    None,
    /// An intensity step inside the subject (Canny).
    Interior,
    /// A stroke's centre line (a dark outline, line art, a stripe, a letter) or a hole's rim.
    Line,
    /// The subject's outline.
    Contour,
}

/// How edges are detected: what an artist would ink — the outline; strokes (a clip art's dark
/// outlines, line art, a zebra's stripes, dark letters on a sign) as their centre lines, found
/// by morphological top-hats; and Canny's colour steps between patches — each kept only where
/// no edge of a higher kind already runs within a few pixels, so a stroke is one line, not its
/// two sides, and a patch's dark outline is not doubled. A photo's texture gives many short,
/// weak fragments among these; the route leaves them out by salience. (Photos once had their
/// own edges — only dark lines and the stretches of outline an image edge backed — which drew
/// an eye and a nose but recalled 40–145 px of the grading edges; the same edges as clip art
/// draw their subjects, BENCHMARKS.md.)
#[derive(Debug, Clone, Copy)]
pub struct EdgeSettings {
    /// Canny's σ.
    sigma: f64,
    /// Interior fragments smaller than this (pixels) are dropped unless they touch the outline
    /// or hold a stroke's centre line of `min_stroke` pixels.
    min_fragment: usize,
    /// The shortest stroke's centre line (pixels) kept under `min_fragment`.
    min_stroke: usize,
    /// Strokes found by top-hats, drawn as their centre lines.
    strokes: Strokes,
    /// Interior edges count this far (px) outside the mask.
    reach: u8,
    /// Canny's hysteresis thresholds on the Sobel magnitude of 0–255 values.
    canny: (f32, f32),
    /// Whether steps inside the subject's holes count. A clip art's hole is transparent and
    /// holds nothing to draw; a photo's shows the background (the grass inside the eagle's
    /// perch's arch, given the checked mask as `--mask`: 24.8 % of the line was outside the
    /// subject with them, 2.8 % without).
    through_holes: bool,
}

/// Strokes by morphological top-hats: a closing (opening) by a disc of `radius` removes dark
/// (light) structures narrower than its diameter; what it removed, deeper than `low` with a
/// part deeper than `high` (luminance, 0–1), is a stroke.
#[derive(Debug, Clone, Copy)]
struct Strokes {
    radius: u8,
    low: f64,
    high: f64,
}

impl EdgeSettings {
    /// Strokes up to 16 px wide and 0.18 deep (black letters on red), Canny at σ = 2 px with
    /// thresholds 8 and 24 (low enough for a clip art's pale patches), fragments of 40 px, the
    /// outline.
    pub const DEFAULT: EdgeSettings = EdgeSettings {
        sigma: 2.0,
        min_fragment: 40,
        min_stroke: MIN_STROKE_PX,
        strokes: Strokes {
            radius: 8,
            low: 0.08,
            high: 0.18,
        },
        reach: 4,
        canny: (8.0, 24.0),
        through_holes: true,
    };

    /// A photo's steps at Canny thresholds 16 and 40: at 8 and 24 (low enough for a clip art's
    /// pale patches) a photo's faint creases and shading became fragments, and the camera's
    /// line ran 5.7 px from the grading edges (a long arc along a crease in the coat); at 16 /
    /// 40 it runs 1.7 px from them. At 12 / 36 the arc stayed.
    pub const PHOTO: EdgeSettings = EdgeSettings {
        canny: (16.0, 40.0),
        // A photo's short dark strokes are creases and shadows more than letters: they are
        // kept only as long as its other fragments. At 20 px the astronaut's line drew her
        // left eye (2 → 3 of 4 features, still failing) but the camera man made for the
        // benders and the SE600 ran beside himself (overdraw 0.03–0.06, from passing); at 12
        // he lost the camera (BENCHMARKS.md, tenth run).
        min_stroke: EdgeSettings::DEFAULT.min_fragment,
        through_holes: false,
        ..EdgeSettings::DEFAULT
    };
}

/// A stroke's centre line this long (px) or longer is kept, under the fragments'
/// `min_fragment`: Canny's texture breaks into short pieces, ink does not, and a letter's
/// stroke (the sign's T, 13 px across the canvas) or a short stripe is a line drawn on purpose.
const MIN_STROKE_PX: usize = 12;
/// A stroke's centre line closer than this (px) to the outline is the outline's own ink (a
/// clip art's dark contour, a thin leg): the outline draws it.
const STROKE_NEAR_OUTLINE: f64 = 7.0;
/// A stroke closer than this to one of the figure's polarity is the paper between two of them
/// (a zebra's white stripe), not a stroke of its own.
const LIGHT_NEAR_DARK: f64 = 12.0;
/// Light strokes are the figure when their centre lines are this many times longer than the
/// dark ones'.
const LIGHT_FIGURE: f64 = 1.5;
/// A colour step within this distance of a stroke's ink is the stroke's side.
const STEP_NEAR_STROKE: u8 = 2;
/// The far side of the outline's own ink, this far (px) or more from the outline, is an edge
/// of its own: the inside of a thick frame (the sign's border, about 7 px wide on the canvas,
/// whose inner side the grading's recall counts 8 frame px from the outline; drawing it took
/// the sign's recall from 7.8 to 5.8 px). A cartoon's outline of 2–5 px stays one line. At 6,
/// like the route's [`crate::generate::route`] parallel distance, a thinner frame's inside would be
/// rejected as running alongside the outline anyway.
const INNER_SIDE_PX: f64 = 6.0;

/// An edge map: each canvas pixel's kind and its strength (the luminance contrast across it,
/// 0–1; 1 for the outline), which weighs how salient its fragment is.
#[derive(Debug, Clone)]
pub struct EdgeMap {
    pub kinds: Vec<Edge>,
    pub strength: Vec<f32>,
    /// The strokes' ink, drawn along their centre lines (not round, as a shape is).
    pub ink: Vec<bool>,
}

/// The edge map: the 1-px mask contour (section 10 of the method) except where the mask is
/// cut by the image's frame, strokes' centre lines, and interior steps (Canny) inside the
/// mask dilated by the reach, short fragments dropped.
pub fn edge_map(
    gray: &Field,
    mask: &[bool],
    opaque: &[bool],
    on_frame: &[bool],
    settings: EdgeSettings,
) -> EdgeMap {
    let n = CANVAS;
    // The outline runs round the subject's own pixels, so a wheel's inside or a window is
    // outlined too (holes too small to draw filled first); the outer outline is drawn always,
    // a hole's rim is a line chosen like the others.
    let body = fill_small_holes(opaque, n, MIN_HOLE_PX);
    let outline: Vec<bool> = (0..n * n)
        .map(|i| {
            let (x, y) = (i % n, i / n);
            if !body[i] || !mask[i] || on_frame[i] {
                return false;
            }
            if x == 0 || y == 0 || x == n - 1 || y == n - 1 {
                return true;
            }
            let near = [i - 1, i + 1, i - n, i + n];
            near.iter().any(|&j| !mask[j])
        })
        .collect();
    let pre = canny_pre_blur(gray, settings.sigma);
    let gradient = sobel(&pre.blur(1.4));
    let canny = canny_of_pre_blurred(&pre, settings.canny.0, settings.canny.1);
    // Strokes of ink that make up the subject are drawn along their centre lines.
    let (contour, ink_centres) = stroke_outline(opaque, &outline, n);
    let seen = if settings.through_holes { mask } else { opaque };
    let grown = dilate(seen, n, settings.reach);
    let near_contour = dilate_square(&contour, n, 2);
    let mut lines = ink_centres.clone();
    let mut depth: Vec<f64> = ink_centres
        .iter()
        .map(|&c| f64::from(u8::from(c)))
        .collect();
    let mut stroke_ink = vec![false; n * n];
    let strokes = settings.strokes;
    let to_outline = distance_field(&contour, n);
    let (dark, dark_depth) = top_hat(gray, strokes, true);
    let dark = without_rims(&dark, gray, true, n);
    let (dark, dark_dots) = without_dots(&dark, n);
    let dark_centre = thin(&dark, n);
    let to_dark = distance_field(&dark_centre, n);
    let (light, light_depth) = top_hat(gray, strokes, false);
    let light = without_rims(&light, gray, false, n);
    let (light, light_dots) = without_dots(&light, n);
    let light_centre = thin(&light, n);
    let to_light = distance_field(&light_centre, n);
    // Ink is dark, but where light strokes are the larger part (white letters on a dark
    // sign, whose thin dark gaps are only paper between them) they are the figure.
    let length = |c: &[bool]| (0..n * n).filter(|&i| c[i] && mask[i]).count();
    let light_figure = length(&light_centre) as f64 > LIGHT_FIGURE * length(&dark_centre) as f64;
    for i in 0..n * n {
        let away = to_outline.data[i] >= STROKE_NEAR_OUTLINE && !ink_centres[i];
        let dark_kept = !light_figure || to_light.data[i] >= LIGHT_NEAR_DARK;
        let light_kept = light_figure || to_dark.data[i] >= LIGHT_NEAR_DARK;
        if dark_centre[i] && away && dark_kept {
            lines[i] = true;
            depth[i] = dark_depth[i];
        } else if light_centre[i] && away && light_kept {
            lines[i] = true;
            depth[i] = light_depth[i];
        }
        stroke_ink[i] = (dark[i] && dark_kept) || (light[i] && light_kept);
    }
    let ink = stroke_ink;
    let stroke_ink = dilate(&ink, n, STEP_NEAR_STROKE);
    // A step at a stroke's ink is the side of a line drawn there: of a stroke's centre line,
    // or of the outline that draws a contour's ink — unless it lies [`INNER_SIDE_PX`] or more
    // from the outline with no centre line near, the inner side of a thick frame.
    let to_lines = distance_field(&lines, n);
    let stroke_reach = f64::from(strokes.radius + STEP_NEAR_STROKE);
    let interior: Vec<bool> = (0..n * n)
        .map(|i| {
            let drawn_beside =
                to_outline.data[i] < INNER_SIDE_PX || to_lines.data[i] <= stroke_reach;
            let step = canny[i] && !(stroke_ink[i] && drawn_beside);
            (step || lines[i]) && grown[i]
        })
        .collect();
    let (labels, size) = components(&interior, n);
    // A stroke's centre line is ink drawn on purpose, kept from a letter's length up.
    let stroke_length = count_by_label(&labels, |i| lines[i]);
    // A fragment touching the outline is kept however small, and so is a dot's rim.
    let dots: Vec<bool> = (0..n * n).map(|i| dark_dots[i] || light_dots[i]).collect();
    let near_dot = dilate(&dots, n, DOT_RIM_PX);
    let touches: std::collections::HashSet<u32> = (0..n * n)
        .filter(|&i| labels[i] > 0 && (near_contour[i] || near_dot[i]))
        .map(|i| labels[i])
        .collect();
    // Sobel of a unit step blurred by σ: 8 · 255 / (σ √(2π)) per unit of luminance.
    let unit_step = 8.0 * 255.0 / (settings.sigma * (2.0 * std::f64::consts::PI).sqrt());
    let mut kinds = vec![Edge::None; n * n];
    let mut strength = vec![0.0f32; n * n];
    for i in 0..n * n {
        let l = labels[i];
        if on_frame[i] {
            continue;
        }
        if contour[i] {
            kinds[i] = Edge::Contour;
            strength[i] = 1.0;
        } else if l > 0
            && (size[&l] >= settings.min_fragment
                || touches.contains(&l)
                || stroke_length
                    .get(&l)
                    .is_some_and(|&s| s >= settings.min_stroke))
        {
            if lines[i] {
                kinds[i] = Edge::Line;
                strength[i] = depth[i].min(1.0) as f32;
            } else {
                kinds[i] = Edge::Interior;
                strength[i] = (gradient[i] / unit_step).min(1.0) as f32;
            }
        }
    }
    EdgeMap {
        kinds,
        strength,
        ink,
    }
}

/// `ink` (`dark` or light) without the pieces that line a wider part of its own tone: a
/// top-hat of a disc or a blob wider than the structuring element leaves a pixel-wide ring
/// at its antialiased rim, which is the shape's edge, not a stroke beside it. A piece goes
/// when most of its pixels touch a pixel of the ink's tone that is not ink.
fn without_rims(ink: &[bool], gray: &Field, dark: bool, n: usize) -> Vec<bool> {
    let toned = |i: usize| {
        let g = gray.data[i];
        if dark { g < 0.5 } else { g > 0.5 }
    };
    let body: Vec<bool> = (0..n * n).map(|i| toned(i) && !ink[i]).collect();
    let near_body = dilate(&body, n, 1);
    let (labels, sizes) = components(ink, n);
    let lining = count_by_label(&labels, |i| near_body[i]);
    (0..n * n)
        .map(|i| {
            let l = labels[i];
            l > 0 && (lining.get(&l).copied().unwrap_or(0) as f64) < RIM_SHARE * sizes[&l] as f64
        })
        .collect()
}

/// The share of a piece of ink that lines a wider part of its tone, beyond which it is a rim.
const RIM_SHARE: f64 = 0.5;

/// `ink` without its dots, and the dots: pieces no longer than twice as wide (their centre
/// line's length squared under twice their area), such as an eye, a nostril or a spot. A dot
/// is not a stroke to draw along its centre (a speck of a line), but a shape to draw round:
/// left out of the strokes, its rim stays a step of the edge map, a loop the route may choose.
fn without_dots(ink: &[bool], n: usize) -> (Vec<bool>, Vec<bool>) {
    let (labels, sizes) = components(ink, n);
    let centre = thin(ink, n);
    let length = count_by_label(&labels, |i| centre[i]);
    let dot = |l: u32| {
        let len = length.get(&l).copied().unwrap_or(0) as f64;
        let area = sizes[&l] as f64;
        area >= MIN_DOT_PX && len * len < 2.0 * area
    };
    let dots: Vec<bool> = (0..n * n)
        .map(|i| labels[i] > 0 && dot(labels[i]))
        .collect();
    let rest = (0..n * n).map(|i| ink[i] && !dots[i]).collect();
    (rest, dots)
}

/// Dots smaller than this (canvas px²) are specks, left as strokes of a point (dropped).
const MIN_DOT_PX: f64 = 12.0;
/// A step this near a dot (px) is its rim: kept however short.
const DOT_RIM_PX: u8 = 2;

/// A part of the subject thinner than `2 · LINE_ART_RADIUS` px is a stroke of ink.
const LINE_ART_RADIUS: u8 = 6;
/// A part whose area is mostly strokes is line art (a hand drawn in outline, a bicycle's
/// tubes): its strokes are drawn once, along their centre lines, not around both sides.
const LINE_ART_FRACTION: f64 = 0.5;
/// Strokes thinner than `2 · HAIRLINE_RADIUS` px (legs of an insect, whiskers) are drawn by
/// their centre line in any subject.
const HAIRLINE_RADIUS: u8 = 3;

/// The outline to draw and the line-art strokes' centre lines: strokes of ink — the thin parts
/// of line-art parts, and hairlines anywhere — are drawn once along their centre lines, not
/// around both sides, so the outline loses them (a hairline's centre line joins it). `mask` is
/// the subject's own pixels (a hand drawn in outline is all strokes, though its filled
/// silhouette is not).
fn stroke_outline(mask: &[bool], outline: &[bool], n: usize) -> (Vec<bool>, Vec<bool>) {
    let opened = |r: u8| {
        from_gray(&imageproc::morphology::open(
            &to_gray(mask, n),
            imageproc::distance_transform::Norm::L2,
            r,
        ))
    };
    let (wide, fat) = (opened(LINE_ART_RADIUS), opened(HAIRLINE_RADIUS));
    let (labels, sizes) = components(mask, n);
    let thin_area = count_by_label(&labels, |i| !wide[i]);
    let line_art = |l: u32| {
        thin_area.get(&l).copied().unwrap_or(0) as f64 >= LINE_ART_FRACTION * sizes[&l] as f64
    };
    let stroke: Vec<bool> = (0..n * n)
        .map(|i| mask[i] && ((!wide[i] && line_art(labels[i])) || !fat[i]))
        .collect();
    // Only strokes long enough to be lines (not a corner the opening rounded off).
    let stroke = long_runs(&stroke, n, 4 * LINE_ART_RADIUS as usize);
    let centre = thin(&stroke, n);
    let near_stroke = dilate(&stroke, n, 1);
    // A hairline is part of the silhouette (a leg, a tail): its centre line is outline, always
    // drawn; line art's strokes are lines, chosen by salience like any other.
    let hairline: Vec<bool> = (0..n * n)
        .map(|i| stroke[i] && !fat[i] && !line_art(labels[i]))
        .collect();
    let hairline = dilate(&hairline, n, 1);
    let kept = (0..n * n)
        .map(|i| (outline[i] && !near_stroke[i]) || (centre[i] && hairline[i]))
        .collect();
    let lines = (0..n * n).map(|i| centre[i] && !hairline[i]).collect();
    (kept, lines)
}

/// Holes in the subject smaller than this (canvas px²) are filled before its outline is
/// traced: specks, not openings.
const MIN_HOLE_PX: usize = 400;

/// `on` with every hole (a region of unset pixels that does not touch the image's border)
/// smaller than `max` pixels set.
fn fill_small_holes(on: &[bool], n: usize, max: usize) -> Vec<bool> {
    let off: Vec<bool> = on.iter().map(|&v| !v).collect();
    let (labels, sizes) = components(&off, n);
    let touches: std::collections::HashSet<u32> = labels
        .iter()
        .enumerate()
        .filter(|&(i, &l)| {
            let (x, y) = (i % n, i / n);
            l > 0 && (x == 0 || y == 0 || x + 1 == n || y + 1 == n)
        })
        .map(|(_, &l)| l)
        .collect();
    (0..n * n)
        .map(|i| {
            let l = labels[i];
            on[i] || (l > 0 && !touches.contains(&l) && sizes[&l] < max)
        })
        .collect()
}

/// Strokes of one polarity by a top-hat (dark: closing − image; light: image − opening) with
/// hysteresis; returns the stroke pixels and the top-hat depth.
fn top_hat(gray: &Field, strokes: Strokes, dark: bool) -> (Vec<bool>, Vec<f64>) {
    use imageproc::morphology::{Mask, grayscale_close, grayscale_open};
    let n = gray.width;
    let img = field_to_gray(gray);
    let disc = Mask::disk(strokes.radius);
    let other = if dark {
        grayscale_close(&img, &disc)
    } else {
        grayscale_open(&img, &disc)
    };
    let depth: Vec<f64> = img
        .as_raw()
        .iter()
        .zip(other.as_raw())
        .map(|(&v, &o)| {
            let d = if dark {
                o as f64 - v as f64
            } else {
                v as f64 - o as f64
            };
            d / 255.0
        })
        .collect();
    let low: Vec<bool> = depth.iter().map(|&d| d > strokes.low).collect();
    let (labels, _) = components(&low, n);
    let strong: std::collections::HashSet<u32> = (0..n * n)
        .filter(|&i| labels[i] > 0 && depth[i] > strokes.high)
        .map(|i| labels[i])
        .collect();
    (labels.iter().map(|l| strong.contains(l)).collect(), depth)
}

/// Dilation by a square of half-side `r`.
fn dilate_square(on: &[bool], width: usize, r: u8) -> Vec<bool> {
    from_gray(&imageproc::morphology::dilate(
        &to_gray(on, width),
        imageproc::distance_transform::Norm::LInf,
        r,
    ))
}

/// The pixels of `on` in 8-connected runs of at least `min` pixels.
fn long_runs(on: &[bool], n: usize, min: usize) -> Vec<bool> {
    let (labels, size) = components(on, n);
    labels.iter().map(|l| *l > 0 && size[l] >= min).collect()
}

/// Exact Euclidean distance transform of the edge map.
pub fn distance_to_edges(edges: &[Edge]) -> Field {
    let on: Vec<bool> = edges.iter().map(|&e| e != Edge::None).collect();
    distance_field(&on, CANVAS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::imageops::count;

    #[test]
    fn long_runs_drop_short_pieces() {
        let n = 32;
        let on: Vec<bool> = (0..n * n)
            .map(|i| (i / n == 5 && i % n < 20) || (i / n == 20 && i % n < 5))
            .collect();
        let kept = long_runs(&on, n, 10);
        assert_eq!(count(&kept), 20);
        assert!(kept[5 * n + 3] && !kept[20 * n + 3]);
    }

    /// Interior edge pixels of `settings`' map within 3 px of column `x`, rows `rows`.
    fn steps_near(map: &EdgeMap, x: usize, rows: std::ops::Range<usize>, n: usize) -> usize {
        rows.flat_map(|y| (x - 3..=x + 3).map(move |u| y * n + u))
            .filter(|&i| map.kinds[i] == Edge::Interior)
            .count()
    }

    #[test]
    fn a_thick_frames_inner_side_is_an_edge_a_thin_outlines_is_not() {
        let n = CANVAS;
        // A pink panel inside a dark frame, `width` px wide, that is the subject's edge.
        let map = |width: usize| {
            let inside = |x: usize, y: usize| (60..452).contains(&x) && (60..452).contains(&y);
            let panel = |x: usize, y: usize| {
                (60 + width..452 - width).contains(&x) && (60 + width..452 - width).contains(&y)
            };
            let mut gray = Field::new(n, n);
            for i in 0..n * n {
                let (x, y) = (i % n, i / n);
                gray.data[i] = match (inside(x, y), panel(x, y)) {
                    (false, _) => 1.0,
                    (true, true) => 0.75,
                    (true, false) => 0.2,
                };
            }
            let mask: Vec<bool> = (0..n * n).map(|i| inside(i % n, i / n)).collect();
            edge_map(
                &gray,
                &mask,
                &mask,
                &vec![false; n * n],
                EdgeSettings::DEFAULT,
            )
        };
        // Steps along the left side of the panel, rows 150..350.
        let thick = map(10);
        assert!(
            steps_near(&thick, 70, 150..350, n) > 150,
            "the inside of a 10 px frame"
        );
        let thin = map(4);
        assert_eq!(
            steps_near(&thin, 64, 150..350, n),
            0,
            "a 4 px outline is drawn once"
        );
    }

    /// Which eighths of the turn round the canvas centre hold an edge pixel at a distance in
    /// `radii`, pixels taken at their corner plus `offset`.
    fn rim_eighths(map: &EdgeMap, offset: f64, radii: std::ops::RangeInclusive<f64>) -> [bool; 8] {
        let n = CANVAS;
        let centre = n as f64 / 2.0;
        let mut eighths = [false; 8];
        for (i, k) in map.kinds.iter().enumerate() {
            let x = (i % n) as f64 + offset - centre;
            let y = (i / n) as f64 + offset - centre;
            if *k != Edge::None && radii.contains(&x.hypot(y)) {
                let a = y.atan2(x).rem_euclid(std::f64::consts::TAU);
                eighths[((a / std::f64::consts::TAU * 8.0) as usize).min(7)] = true;
            }
        }
        eighths
    }

    #[test]
    fn a_dot_inside_the_subject_is_drawn_round_not_lost_as_a_speck() {
        // A black square subject with a white dot of radius 5 at its centre (a silhouette's
        // eye): a light top-hat finds the dot, whose centre line is a point.
        let n = CANVAS;
        let inside = |x: usize, y: usize| (100..412).contains(&x) && (100..412).contains(&y);
        let dot = |x: usize, y: usize| (x as f64 - 256.0).hypot(y as f64 - 256.0) <= 5.0;
        let mut gray = Field::new(n, n);
        for y in 0..n {
            for x in 0..n {
                gray.data[y * n + x] = match (inside(x, y), dot(x, y)) {
                    (true, false) => 0.0,
                    _ => 1.0,
                };
            }
        }
        let mask: Vec<bool> = (0..n * n).map(|i| inside(i % n, i / n)).collect();
        let on_frame = vec![false; n * n];
        let map = edge_map(&gray, &mask, &mask, &on_frame, EdgeSettings::DEFAULT);
        // Edge pixels round the dot, 3–9 px from its centre, in every eighth of the turn.
        assert_eq!(
            rim_eighths(&map, 0.0, 3.0..=9.0),
            [true; 8],
            "the dot's rim"
        );
    }

    #[test]
    fn a_wide_dark_disc_keeps_its_rim_as_an_edge() {
        // A white square subject with an antialiased black disc of radius 16 (a cartoon's
        // eye): the closing leaves a pixel-wide top-hat ring at its rim, which is the disc's
        // edge, not a stroke that would hide it.
        let n = CANVAS;
        let inside = |x: usize, y: usize| (100..412).contains(&x) && (100..412).contains(&y);
        let mut gray = Field::new(n, n);
        for y in 0..n {
            for x in 0..n {
                let r = (x as f64 + 0.5 - 256.0).hypot(y as f64 + 0.5 - 256.0);
                gray.data[y * n + x] = (r - 16.0 + 0.5).clamp(0.0, 1.0);
            }
        }
        let mask: Vec<bool> = (0..n * n).map(|i| inside(i % n, i / n)).collect();
        let on_frame = vec![false; n * n];
        let map = edge_map(&gray, &mask, &mask, &on_frame, EdgeSettings::DEFAULT);
        assert_eq!(
            rim_eighths(&map, 0.5, 13.0..=19.0),
            [true; 8],
            "the disc's rim"
        );
    }

    #[test]
    fn photos_leave_out_faint_steps_and_what_their_holes_show() {
        let n = CANVAS;
        // A square subject with a square hole; a faint step (Sobel ~28 of 0–255) at x = 150 and
        // a strong one at x = 256 inside the hole.
        let inside = |x: usize, y: usize| (60..452).contains(&x) && (60..452).contains(&y);
        let in_hole = |x: usize, y: usize| (196..316).contains(&x) && (196..316).contains(&y);
        let mut gray = Field::new(n, n);
        for y in 0..n {
            for x in 0..n {
                let mut v = if x >= 150 { 0.73 } else { 0.8 };
                if in_hole(x, y) && x >= 256 {
                    v = 0.3;
                }
                gray.data[y * n + x] = v;
            }
        }
        let mask: Vec<bool> = (0..n * n).map(|i| inside(i % n, i / n)).collect();
        let opaque: Vec<bool> = (0..n * n)
            .map(|i| mask[i] && !in_hole(i % n, i / n))
            .collect();
        let on_frame = vec![false; n * n];
        let clip_art = edge_map(&gray, &mask, &opaque, &on_frame, EdgeSettings::DEFAULT);
        let photo = edge_map(&gray, &mask, &opaque, &on_frame, EdgeSettings::PHOTO);
        assert!(
            steps_near(&clip_art, 150, 80..180, n) > 50,
            "clip art keeps a pale step"
        );
        assert_eq!(
            steps_near(&photo, 150, 80..180, n),
            0,
            "a photo's faint crease"
        );
        assert!(steps_near(&clip_art, 256, 210..300, n) > 50);
        assert_eq!(
            steps_near(&photo, 256, 210..300, n),
            0,
            "the background in a hole"
        );
    }
}

//! From an image (or a letter) to what the optimizer aims at: the subject's mask on a 512²
//! canvas, an edge map with its distance transform, and the mapping back to the image.
//!
//! The subject is found, in order of preference, from the alpha channel; from a threshold
//! (Otsu's) on each pixel's colour distance to the border's colour, when the border is one flat
//! colour (clip art, scans, silhouettes); or, for photos whose border is not one colour, by an
//! iterated two-colour-model segmentation in the manner of GrabCut (a border band seeds the
//! background model, everything else the subject's, and each pass relabels pixels by the
//! smoothed log-likelihood ratio). Then: the largest component, holes filled, cropped and
//! scaled to fill 75 % of the canvas.

use std::path::{Path, PathBuf};

use glam::DVec2;
use image::{GrayImage, Luma, RgbaImage};

use super::field::Field;
use crate::drawing::{Canvas, SourceFrame};

/// Canvas side in pixels (the paper's 512²).
pub const CANVAS: usize = 512;
/// Fraction of the canvas the subject's longer side fills.
pub const FILL: f64 = 0.75;

/// Errors finding a subject.
#[derive(Debug, thiserror::Error)]
pub enum TargetError {
    #[error("{path}: cannot read the image: {message}")]
    Decode { path: PathBuf, message: String },
    #[error("{path}: no subject found: {reason}")]
    NoSubject { path: PathBuf, reason: String },
    #[error("{0}")]
    Font(String),
}

/// How the subject was separated from its background.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SubjectMethod {
    Alpha,
    BorderThreshold,
    ColourModel,
}

impl SubjectMethod {
    pub fn name(self) -> &'static str {
        match self {
            SubjectMethod::Alpha => "alpha",
            SubjectMethod::BorderThreshold => "border-threshold",
            SubjectMethod::ColourModel => "colour-model",
        }
    }
}

/// Kind of an edge pixel; contour pixels weigh more in the coverage term.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Edge {
    None,
    Interior,
    Contour,
}

/// Everything the generator needs from the source.
#[derive(Debug, Clone)]
pub struct Target {
    pub canvas: Canvas,
    pub frame: SourceFrame,
    pub method: SubjectMethod,
    /// Subject mask on the canvas, row-major.
    pub mask: Vec<bool>,
    /// Luminance on the canvas in `[0, 1]` (of the image composited on white).
    pub gray: Field,
    pub edges: Vec<Edge>,
    /// Euclidean distance (pixels) from each canvas pixel to the nearest edge pixel.
    pub edge_distance: Field,
}

impl Target {
    /// Decodes an image file and builds its target.
    pub fn from_file(path: &Path) -> Result<Self, TargetError> {
        let decode = |message: String| TargetError::Decode {
            path: path.to_path_buf(),
            message,
        };
        let image = image::ImageReader::open(path)
            .map_err(|e| decode(e.to_string()))?
            .with_guessed_format()
            .map_err(|e| decode(e.to_string()))?
            .decode()
            .map_err(|e| decode(e.to_string()))?;
        Self::from_image(&image.to_rgba8(), path)
    }

    /// Builds the target of a decoded image; `path` labels errors.
    pub fn from_image(image: &RgbaImage, path: &Path) -> Result<Self, TargetError> {
        let no_subject = |reason: &str| TargetError::NoSubject {
            path: path.to_path_buf(),
            reason: reason.to_string(),
        };
        let (w, h) = image.dimensions();
        if w < 8 || h < 8 {
            return Err(no_subject("the image is smaller than 8 × 8 pixels"));
        }
        let (mask, method) = subject_mask(image).map_err(no_subject)?;
        let mask = fill_holes(&largest_component(&mask));
        let area = mask.pixels().filter(|p| p.0[0] > 0).count() as f64;
        let total = (w * h) as f64;
        if area < 0.002 * total {
            return Err(no_subject(
                "the subject would cover under 0.2 % of the image",
            ));
        }
        Ok(Self::from_mask(image, &mask, method))
    }

    /// Crops to the mask's bounding box, scales it to fill the canvas, and builds the edges.
    fn from_mask(image: &RgbaImage, mask: &GrayImage, method: SubjectMethod) -> Self {
        let (lo, hi) = mask_bounds(mask);
        let size = (hi - lo).max_element().max(1.0);
        let k = FILL * CANVAS as f64 / size; // canvas px per source px
        let centre = 0.5 * (lo + hi);
        let scale = 1.0 / k;
        let offset = centre - DVec2::splat(CANVAS as f64 / 2.0) * scale;
        let frame = SourceFrame {
            width: image.width(),
            height: image.height(),
            scale,
            offset: [offset.x, offset.y],
        };
        let n = CANVAS * CANVAS;
        let mut canvas_mask = vec![false; n];
        let mut on_frame = vec![false; n];
        let mut gray = Field::new(CANVAS, CANVAS);
        for y in 0..CANVAS {
            for x in 0..CANVAS {
                let src = frame.to_source(DVec2::new(x as f64 + 0.5, y as f64 + 0.5));
                let m = bilinear(
                    src,
                    image.width(),
                    image.height(),
                    Outside::Zero,
                    |sx, sy| f64::from(mask.get_pixel(sx, sy).0[0] > 0),
                );
                let l = bilinear(
                    src,
                    image.width(),
                    image.height(),
                    Outside::Clamp,
                    |sx, sy| luminance(image.get_pixel(sx, sy).0),
                );
                canvas_mask[y * CANVAS + x] = m >= 0.5;
                let margin = 1.5 * scale.max(1.0);
                on_frame[y * CANVAS + x] = src.x < margin
                    || src.y < margin
                    || src.x > image.width() as f64 - margin
                    || src.y > image.height() as f64 - margin;
                // The real surroundings (not white) stay, so the subject's outline in a photo
                // is not a false step; beyond the frame the border pixels repeat.
                gray.data[y * CANVAS + x] = l;
            }
        }
        let edges = edge_map(
            &gray,
            &canvas_mask,
            &on_frame,
            EdgeSettings::for_method(method),
        );
        let edge_distance = distance_to_edges(&edges);
        Target {
            canvas: Canvas {
                width: CANVAS as u32,
                height: CANVAS as u32,
            },
            frame,
            method,
            mask: canvas_mask,
            gray,
            edges,
            edge_distance,
        }
    }

    /// Number of subject pixels on the canvas.
    pub fn mask_area(&self) -> usize {
        self.mask.iter().filter(|&&m| m).count()
    }

    /// Canvas positions (pixel centres) of the edge pixels, with their kinds.
    pub fn edge_pixels(&self) -> Vec<(DVec2, Edge)> {
        self.edges
            .iter()
            .enumerate()
            .filter(|(_, e)| **e != Edge::None)
            .map(|(i, &e)| {
                let (x, y) = (i % CANVAS, i / CANVAS);
                (DVec2::new(x as f64 + 0.5, y as f64 + 0.5), e)
            })
            .collect()
    }
}

/// Luminance of an RGBA pixel composited on white, in `[0, 1]`.
fn luminance([r, g, b, a]: [u8; 4]) -> f64 {
    let alpha = a as f64 / 255.0;
    let l = (0.2126 * r as f64 + 0.7152 * g as f64 + 0.0722 * b as f64) / 255.0;
    l * alpha + (1.0 - alpha)
}

/// How [`bilinear`] treats positions outside the image.
#[derive(Clone, Copy, PartialEq)]
enum Outside {
    Zero,
    /// The nearest border pixel's value.
    Clamp,
}

/// Bilinear sampling of `f` at source position `p` (pixel centres at +0.5).
fn bilinear(p: DVec2, w: u32, h: u32, outside: Outside, f: impl Fn(u32, u32) -> f64) -> f64 {
    let off = p.x < 0.0 || p.y < 0.0 || p.x > w as f64 || p.y > h as f64;
    if off && outside == Outside::Zero {
        return 0.0;
    }
    let x = (p.x - 0.5).clamp(0.0, (w - 1) as f64);
    let y = (p.y - 0.5).clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (x.floor() as u32, y.floor() as u32);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    f(x0, y0) * (1.0 - fx) * (1.0 - fy)
        + f(x1, y0) * fx * (1.0 - fy)
        + f(x0, y1) * (1.0 - fx) * fy
        + f(x1, y1) * fx * fy
}

/// The subject mask at source resolution (255 = subject), or why there is none.
fn subject_mask(image: &RgbaImage) -> Result<(GrayImage, SubjectMethod), &'static str> {
    let (w, h) = image.dimensions();
    let total = (w * h) as usize;
    let transparent = image.pixels().filter(|p| p.0[3] < 128).count();
    if transparent > total / 100 && transparent < total * 99 / 100 {
        let mask = GrayImage::from_fn(w, h, |x, y| {
            Luma([if image.get_pixel(x, y).0[3] >= 128 {
                255
            } else {
                0
            }])
        });
        return Ok((mask, SubjectMethod::Alpha));
    }
    let border = border_pixels(image);
    let bg = median_colour(&border);
    let spread = border.iter().map(|c| colour_distance(*c, bg)).sum::<f64>() / border.len() as f64;
    let distance = GrayImage::from_fn(w, h, |x, y| {
        let d = colour_distance(rgb(image.get_pixel(x, y).0), bg);
        Luma([(d * 255.0 / 442.0).round().min(255.0) as u8])
    });
    let max = distance.pixels().map(|p| p.0[0]).max().unwrap_or(0);
    if max < 8 {
        return Err("the image is one flat colour (or nearly), with nothing to draw");
    }
    if spread < 12.0 {
        let t = imageproc::contrast::otsu_level(&distance).max(2);
        let mask = GrayImage::from_fn(w, h, |x, y| {
            Luma([if distance.get_pixel(x, y).0[0] > t {
                255
            } else {
                0
            }])
        });
        return Ok((mask, SubjectMethod::BorderThreshold));
    }
    colour_model_mask(image)
        .map(|m| (m, SubjectMethod::ColourModel))
        .ok_or("nothing stands out from its surroundings (only smooth shading or texture)")
}

fn rgb(p: [u8; 4]) -> [f64; 3] {
    [p[0] as f64, p[1] as f64, p[2] as f64]
}

fn colour_distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Pixels of a band 2 % wide (at least one pixel) around the image.
fn border_pixels(image: &RgbaImage) -> Vec<[f64; 3]> {
    let (w, h) = image.dimensions();
    let band = (w.min(h) / 50).max(1);
    image
        .enumerate_pixels()
        .filter(|(x, y, _)| *x < band || *y < band || *x >= w - band || *y >= h - band)
        .map(|(_, _, p)| rgb(p.0))
        .collect()
}

fn median_colour(pixels: &[[f64; 3]]) -> [f64; 3] {
    let mut out = [0.0; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let mut v: Vec<f64> = pixels.iter().map(|p| p[c]).collect();
        v.sort_by(f64::total_cmp);
        *o = v[v.len() / 2];
    }
    out
}

/// Two colour histograms (8 levels per channel), the background seeded by a border band 6 %
/// wide and kept as background, the subject by the rest; eight passes of relabelling by the
/// log-likelihood ratio smoothed over 2 % of the image (the smoothing stands in for GrabCut's
/// pairwise term), at a working size of at most 200 pixels.
fn colour_model_mask(image: &RgbaImage) -> Option<GrayImage> {
    let (w, h) = image.dimensions();
    let shrink = (w.max(h) as f64 / 200.0).max(1.0);
    let (sw, sh) = (
        ((w as f64 / shrink) as u32).max(8),
        ((h as f64 / shrink) as u32).max(8),
    );
    let small = image::imageops::resize(image, sw, sh, image::imageops::FilterType::Triangle);
    let bins: Vec<usize> = small
        .pixels()
        .map(|p| {
            ((p.0[0] as usize >> 5) << 6) | ((p.0[1] as usize >> 5) << 3) | (p.0[2] as usize >> 5)
        })
        .collect();
    let band = ((sw.min(sh) as f64) * 0.06).ceil() as u32;
    let in_band = |i: usize| {
        let (x, y) = (i as u32 % sw, i as u32 / sw);
        x < band || y < band || x >= sw - band || y >= sh - band
    };
    let mut subject: Vec<bool> = (0..bins.len()).map(|i| !in_band(i)).collect();
    let sigma = 0.02 * sw.max(sh) as f64;
    for _ in 0..8 {
        let smooth = likelihood_ratio(&bins, &subject, sw, sh).blur(sigma);
        let next: Vec<bool> = (0..bins.len())
            .map(|i| !in_band(i) && smooth.data[i] > 0.0)
            .collect();
        if next == subject {
            break;
        }
        subject = next;
    }
    if outline_contrast(&small, &subject) < MIN_OUTLINE_CONTRAST {
        return None;
    }
    // The band only seeds the background model: a subject that runs off the photo's edge
    // keeps its pixels there (the contour along the frame is dropped from the edges later).
    let smooth = likelihood_ratio(&bins, &subject, sw, sh).blur(sigma);
    let small_mask = GrayImage::from_fn(sw, sh, |x, y| {
        let i = (y * sw + x) as usize;
        Luma([if subject[i] || smooth.data[i] > 0.0 {
            255
        } else {
            0
        }])
    });
    let mask = image::imageops::resize(&small_mask, w, h, image::imageops::FilterType::Triangle)
        .pixels()
        .map(|p| p.0[0])
        .collect::<Vec<u8>>()
        .chunks(w as usize)
        .enumerate()
        .fold(GrayImage::new(w, h), |mut m, (y, row)| {
            for (x, &v) in row.iter().enumerate() {
                m.put_pixel(x as u32, y as u32, Luma([if v >= 128 { 255 } else { 0 }]));
            }
            m
        });
    Some(mask)
}

/// Below this mean colour step across the subject's outline (0–442 RGB distance, between
/// pixels 4 px inside and 4 px outside at the working size, which spans the smoothing's
/// overshoot), the "subject" is only a region of smooth shading, such as a gradient.
const MIN_OUTLINE_CONTRAST: f64 = 20.0;

/// Mean colour difference across the labelling's outline, away from the image frame.
fn outline_contrast(small: &RgbaImage, subject: &[bool]) -> f64 {
    const REACH: i64 = 4;
    let (w, h) = (small.width() as i64, small.height() as i64);
    let at = |x: i64, y: i64| subject[(y * w + x) as usize];
    let (mut sum, mut count) = (0.0, 0usize);
    for y in REACH..h - REACH {
        for x in REACH..w - REACH {
            if !at(x, y) {
                continue;
            }
            for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                if !at(x + dx, y + dy) {
                    let px =
                        |k: i64| rgb(small.get_pixel((x + k * dx) as u32, (y + k * dy) as u32).0);
                    sum += colour_distance(px(1 - REACH), px(REACH));
                    count += 1;
                }
            }
        }
    }
    if count == 0 { 0.0 } else { sum / count as f64 }
}

/// Per-pixel log-likelihood ratio of subject vs background under colour histograms of the
/// current labelling (with one pseudo-count per bin).
fn likelihood_ratio(bins: &[usize], subject: &[bool], w: u32, h: u32) -> Field {
    let mut hist = [[1.0f64; 512]; 2];
    for (i, &b) in bins.iter().enumerate() {
        hist[usize::from(subject[i])][b] += 1.0;
    }
    let totals = [hist[0].iter().sum::<f64>(), hist[1].iter().sum::<f64>()];
    let mut ratio = Field::new(w as usize, h as usize);
    for (i, &b) in bins.iter().enumerate() {
        ratio.data[i] = (hist[1][b] / totals[1]).ln() - (hist[0][b] / totals[0]).ln();
    }
    ratio
}

/// The largest 8-connected component of a binary mask.
fn largest_component(mask: &GrayImage) -> GrayImage {
    use imageproc::region_labelling::{Connectivity, connected_components};
    let labels = connected_components(mask, Connectivity::Eight, Luma([0u8]));
    let mut counts = std::collections::HashMap::new();
    for p in labels.pixels() {
        if p.0[0] > 0 {
            *counts.entry(p.0[0]).or_insert(0usize) += 1;
        }
    }
    let best = counts
        .iter()
        .max_by_key(|(l, c)| (**c, std::cmp::Reverse(**l)))
        .map(|(l, _)| *l);
    GrayImage::from_fn(mask.width(), mask.height(), |x, y| {
        Luma([if Some(labels.get_pixel(x, y).0[0]) == best {
            255
        } else {
            0
        }])
    })
}

/// Fills every background region that does not touch the image border.
fn fill_holes(mask: &GrayImage) -> GrayImage {
    let (w, h) = mask.dimensions();
    let mut outside = vec![false; (w * h) as usize];
    let mut stack: Vec<(u32, u32)> = Vec::new();
    for x in 0..w {
        stack.push((x, 0));
        stack.push((x, h - 1));
    }
    for y in 0..h {
        stack.push((0, y));
        stack.push((w - 1, y));
    }
    while let Some((x, y)) = stack.pop() {
        let i = (y * w + x) as usize;
        if outside[i] || mask.get_pixel(x, y).0[0] > 0 {
            continue;
        }
        outside[i] = true;
        if x > 0 {
            stack.push((x - 1, y));
        }
        if x + 1 < w {
            stack.push((x + 1, y));
        }
        if y > 0 {
            stack.push((x, y - 1));
        }
        if y + 1 < h {
            stack.push((x, y + 1));
        }
    }
    GrayImage::from_fn(w, h, |x, y| {
        Luma([if outside[(y * w + x) as usize] {
            0
        } else {
            255
        }])
    })
}

/// Bounding box of a mask's set pixels, in pixel-edge coordinates.
fn mask_bounds(mask: &GrayImage) -> (DVec2, DVec2) {
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    for (x, y, p) in mask.enumerate_pixels() {
        if p.0[0] > 0 {
            lo = lo.min(DVec2::new(x as f64, y as f64));
            hi = hi.max(DVec2::new(x as f64 + 1.0, y as f64 + 1.0));
        }
    }
    (lo, hi)
}

/// How edges are detected: Canny at `sigma`, interior fragments under `min_fragment` pixels
/// dropped (unless they touch the contour), with fixed hysteresis thresholds for clean images
/// or thresholds at a percentile of the gradient inside the subject for photos, whose texture
/// (fur, grain) would otherwise draw a meander of short strokes.
#[derive(Debug, Clone, Copy)]
struct EdgeSettings {
    sigma: f64,
    min_fragment: usize,
    /// `Some(p)`: the high threshold is the p-th percentile of the gradient in the mask.
    percentile: Option<f64>,
}

impl EdgeSettings {
    fn for_method(method: SubjectMethod) -> Self {
        match method {
            SubjectMethod::ColourModel => EdgeSettings {
                sigma: 4.0,
                min_fragment: 100,
                percentile: Some(0.88),
            },
            _ => EdgeSettings {
                sigma: 2.0,
                min_fragment: 40,
                percentile: None,
            },
        }
    }
}

/// Canny inside the mask dilated by 4 px, short interior fragments dropped, plus the 1-px mask
/// contour (section 10 of the method) except where the mask is cut by the image's frame.
fn edge_map(gray: &Field, mask: &[bool], on_frame: &[bool], settings: EdgeSettings) -> Vec<Edge> {
    let n = CANVAS;
    let contour: Vec<bool> = (0..n * n)
        .map(|i| {
            let (x, y) = (i % n, i / n);
            mask[i]
                && !on_frame[i]
                && (x == 0
                    || y == 0
                    || x == n - 1
                    || y == n - 1
                    || !mask[i - 1]
                    || !mask[i + 1]
                    || !mask[i - n]
                    || !mask[i + n])
        })
        .collect();
    // imageproc's Canny blurs with σ = 1.4 itself; pre-blurring by √(σ² − 1.4²) gives σ.
    let pre = gray.blur((settings.sigma * settings.sigma - 1.96).max(0.0).sqrt());
    let img = GrayImage::from_fn(n as u32, n as u32, |x, y| {
        Luma([(pre.at(x as usize, y as usize) * 255.0)
            .round()
            .clamp(0.0, 255.0) as u8])
    });
    let (low, high) = match settings.percentile {
        None => (8.0, 24.0),
        Some(p) => {
            let g = sobel_magnitudes(&pre.blur(1.4), mask);
            let high = g[((g.len() as f64 * p) as usize).min(g.len().saturating_sub(1))];
            // A floor keeps smooth shading (a gradient) from being read as edges.
            let high = high.max(30.0);
            (0.4 * high as f32, high as f32)
        }
    };
    let canny = imageproc::edges::canny(&img, low, high.max(low));
    let mask_img = GrayImage::from_fn(n as u32, n as u32, |x, y| {
        Luma([if mask[y as usize * n + x as usize] {
            255
        } else {
            0
        }])
    });
    let grown =
        imageproc::morphology::dilate(&mask_img, imageproc::distance_transform::Norm::L2, 4);
    let near_contour = {
        let c = GrayImage::from_fn(n as u32, n as u32, |x, y| {
            Luma([if contour[y as usize * n + x as usize] {
                255
            } else {
                0
            }])
        });
        imageproc::morphology::dilate(&c, imageproc::distance_transform::Norm::LInf, 2)
    };
    let interior = GrayImage::from_fn(n as u32, n as u32, |x, y| {
        let keep = canny.get_pixel(x, y).0[0] > 0 && grown.get_pixel(x, y).0[0] > 0;
        Luma([if keep { 255 } else { 0 }])
    });
    let labels = imageproc::region_labelling::connected_components(
        &interior,
        imageproc::region_labelling::Connectivity::Eight,
        Luma([0u8]),
    );
    let mut size = std::collections::HashMap::new();
    let mut touches = std::collections::HashSet::new();
    for (x, y, l) in labels.enumerate_pixels() {
        if l.0[0] > 0 {
            *size.entry(l.0[0]).or_insert(0usize) += 1;
            if near_contour.get_pixel(x, y).0[0] > 0 {
                touches.insert(l.0[0]);
            }
        }
    }
    (0..n * n)
        .map(|i| {
            let l = labels.get_pixel((i % n) as u32, (i / n) as u32).0[0];
            if on_frame[i] {
                Edge::None
            } else if contour[i] {
                Edge::Contour
            } else if l > 0 && (size[&l] >= settings.min_fragment || touches.contains(&l)) {
                Edge::Interior
            } else {
                Edge::None
            }
        })
        .collect()
}

/// Sorted Sobel gradient magnitudes (on a 0–255 scale) of `f` inside the mask.
fn sobel_magnitudes(f: &Field, mask: &[bool]) -> Vec<f64> {
    let n = f.width;
    let v = |x: usize, y: usize| f.at(x, y) * 255.0;
    let mut out: Vec<f64> = (1..n - 1)
        .flat_map(|y| (1..n - 1).map(move |x| (x, y)))
        .filter(|&(x, y)| mask[y * n + x])
        .map(|(x, y)| {
            let gx = v(x + 1, y - 1) + 2.0 * v(x + 1, y) + v(x + 1, y + 1)
                - v(x - 1, y - 1)
                - 2.0 * v(x - 1, y)
                - v(x - 1, y + 1);
            let gy = v(x - 1, y + 1) + 2.0 * v(x, y + 1) + v(x + 1, y + 1)
                - v(x - 1, y - 1)
                - 2.0 * v(x, y - 1)
                - v(x + 1, y - 1);
            gx.hypot(gy)
        })
        .collect();
    out.sort_by(f64::total_cmp);
    out
}

/// Exact Euclidean distance transform of the edge map.
fn distance_to_edges(edges: &[Edge]) -> Field {
    let n = CANVAS as u32;
    let img = GrayImage::from_fn(n, n, |x, y| {
        Luma([u8::from(edges[(y * n + x) as usize] != Edge::None)])
    });
    let sq = imageproc::distance_transform::euclidean_squared_distance_transform(&img);
    Field {
        width: CANVAS,
        height: CANVAS,
        data: sq.pixels().map(|p| p.0[0].sqrt()).collect(),
    }
}

/// Renders a letter (or any short text) from a TrueType/OpenType font as a black shape on a
/// transparent image, the target of the paper's calligraphy mode.
pub fn render_text(text: &str, font_bytes: &[u8]) -> Result<RgbaImage, TargetError> {
    use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
    let font = FontRef::try_from_slice(font_bytes)
        .map_err(|e| TargetError::Font(format!("not a usable font: {e}")))?;
    let scale = PxScale::from(400.0);
    let scaled = font.as_scaled(scale);
    let mut caret = 0.0f32;
    let mut outlines = Vec::new();
    for c in text.chars() {
        let id = font.glyph_id(c);
        if id.0 == 0 {
            return Err(TargetError::Font(format!(
                "the font has no glyph for {c:?}"
            )));
        }
        let glyph = id.with_scale_and_position(scale, ab_glyph::point(caret, scaled.ascent()));
        caret += scaled.h_advance(id);
        if let Some(o) = font.outline_glyph(glyph) {
            outlines.push(o);
        }
    }
    if outlines.is_empty() {
        return Err(TargetError::Font(format!("{text:?} has no visible glyphs")));
    }
    let pad = 40.0;
    let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for o in &outlines {
        let b = o.px_bounds();
        x0 = x0.min(b.min.x);
        y0 = y0.min(b.min.y);
        x1 = x1.max(b.max.x);
        y1 = y1.max(b.max.y);
    }
    let (w, h) = ((x1 - x0 + 2.0 * pad) as u32, (y1 - y0 + 2.0 * pad) as u32);
    let mut img = RgbaImage::new(w, h);
    for o in &outlines {
        let b = o.px_bounds();
        o.draw(|x, y, c| {
            let px = (b.min.x - x0 + pad) as u32 + x;
            let py = (b.min.y - y0 + pad) as u32 + y;
            if px < w && py < h {
                let a = img.get_pixel(px, py).0[3].max((c * 255.0).round() as u8);
                img.put_pixel(px, py, image::Rgba([0, 0, 0, a]));
            }
        });
    }
    Ok(img)
}

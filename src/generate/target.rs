//! From an image (or a letter) to what the optimizer aims at: the subject's mask on a 512²
//! canvas, an edge map with its distance transform, and the mapping back to the image.
//!
//! The subject is found, in order of preference, from the alpha channel; from a threshold
//! (Otsu's) on each pixel's colour distance to the border's colour, when the border is one flat
//! colour (clip art, scans, silhouettes); or, for photos whose border is not one colour, by an
//! iterated two-colour-model segmentation in the manner of GrabCut (border pixels seed the
//! background model, everything else the subject's, and each pass relabels pixels by the
//! smoothed log-likelihood ratio), seeded once by the whole border band and once by its
//! out-of-focus part only, the labelling with the stronger outline kept. Then: the largest
//! component, holes filled, cropped and scaled to fill 75 % of the canvas.
//!
//! Edges: for clean images, Canny plus the mask's outline (section 10 of the method); for
//! photos, the dark lines a sketch would draw (a difference of Gaussians with hysteresis,
//! thinned to centre lines) plus the stretches of outline an image edge backs (see
//! `EdgeSettings`).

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

/// Kind of an edge pixel; each kind has its own weight in the coverage term.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Edge {
    None,
    /// An intensity step inside the subject (Canny).
    Interior,
    /// A photo's dark line (eyes, mouths, stripes), the strokes an artist draws first.
    Line,
    /// The subject's outline.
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
        let target = Self::from_mask(image, &mask, method);
        if target.edges.iter().all(|&e| e == Edge::None) {
            return Err(no_subject("the subject has no edges to draw"));
        }
        Ok(target)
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
        let mut edges = edge_map(
            &gray,
            &canvas_mask,
            &on_frame,
            EdgeSettings::for_method(method),
        );
        // A photo with no dark lines and no edge-backed outline (a soft or blurred picture)
        // is drawn by the clean-image edges instead of by nothing.
        let found = |edges: &[Edge]| edges.iter().filter(|&&e| e != Edge::None).count();
        if method == SubjectMethod::ColourModel && found(&edges) < MIN_PHOTO_EDGES {
            edges = edge_map(&gray, &canvas_mask, &on_frame, EdgeSettings::CLEAN);
        }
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

    /// Whether the source is a photo: its subject came from the colour model (no alpha channel,
    /// no flat background), and its edges are its dark lines.
    pub fn is_photo(&self) -> bool {
        self.method == SubjectMethod::ColourModel
    }

    /// Where the initial points go (the stippling density, 0 outside the mask). Clean images
    /// use the mask itself, as the reference code does: points spread uniformly. A photo's
    /// texture leaves its edges sparse and scattered, and a tour through uniform points
    /// crosses the face on lines no edge supports; there the density follows the edges
    /// (a Gaussian of the distance to the nearest edge, σ = 3 px, over a floor of 0.05) so
    /// the initial tour already runs along the features.
    pub fn stipple_density(&self) -> Vec<f64> {
        let photo = self.is_photo();
        self.mask
            .iter()
            .zip(&self.edge_distance.data)
            .map(|(&m, &d)| match (m, photo) {
                (false, _) => 0.0,
                (true, false) => 1.0,
                (true, true) => 0.05 + 0.95 * (-0.5 * (d / 3.0).powi(2)).exp(),
            })
            .collect()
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

/// Two colour histograms (8 levels per channel), the background seeded by border pixels and
/// kept as background, the subject by the rest; eight passes of relabelling by the
/// log-likelihood ratio smoothed over 2 % of the image (the smoothing stands in for GrabCut's
/// pairwise term), at a working size of at most 200 pixels. Two seedings are tried — the whole
/// border band 6 % wide, and only its out-of-focus part (see [`blurry_seeds`]) — and the
/// labelling whose outline is the stronger colour step wins.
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
    let band: Vec<bool> = (0..bins.len())
        .map(|i| {
            let (x, y) = (i as u32 % sw, i as u32 / sw);
            x < band || y < band || x >= sw - band || y >= sh - band
        })
        .collect();
    let sigma = 0.02 * sw.max(sh) as f64;
    let label = |seeds: &[bool]| {
        let mut subject: Vec<bool> = seeds.iter().map(|s| !s).collect();
        for _ in 0..8 {
            let smooth = likelihood_ratio(&bins, &subject, sw, sh).blur(sigma);
            let next: Vec<bool> = (0..bins.len())
                .map(|i| !seeds[i] && smooth.data[i] > 0.0)
                .collect();
            if next == subject {
                break;
            }
            subject = next;
        }
        let contrast = outline_contrast(&small, &subject);
        (subject, contrast)
    };
    let (subject, contrast) = std::iter::once(band.clone())
        .chain(blurry_seeds(&small, &band))
        .map(|seeds| label(&seeds))
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    if contrast < MIN_OUTLINE_CONTRAST {
        return None;
    }
    // The seeds only start the background model: a subject that runs off the photo's edge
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

/// The out-of-focus part of the border band, when there is one. A photo's subject often runs
/// off the frame (a face filling the picture), and then the whole band teaches the background
/// model the subject's own colours; but the subject is usually the part in focus. Band pixels
/// whose local high-frequency energy is under half the in-focus level (the image's 90th
/// percentile) are blurry; they are a seeding when they make 10–90 % of the band.
fn blurry_seeds(small: &RgbaImage, band: &[bool]) -> Option<Vec<bool>> {
    let (w, h) = (small.width() as usize, small.height() as usize);
    let mut gray = Field::new(w, h);
    for (i, p) in small.pixels().enumerate() {
        gray.data[i] = luminance(p.0);
    }
    let fine = gray.blur(1.0);
    let mut detail = Field::new(w, h);
    for i in 0..w * h {
        detail.data[i] = (gray.data[i] - fine.data[i]).abs();
    }
    // Normalised blur: the zero padding outside would make the band look blurry.
    let sigma = 0.03 * w.max(h) as f64;
    let energy = detail.blur(sigma);
    let coverage = Field {
        width: w,
        height: h,
        data: vec![1.0; w * h],
    }
    .blur(sigma);
    let sharpness: Vec<f64> = (0..w * h)
        .map(|i| energy.data[i] / coverage.data[i].max(1e-9))
        .collect();
    let mut sorted = sharpness.clone();
    sorted.sort_by(f64::total_cmp);
    let in_focus = sorted[sorted.len() * 9 / 10];
    let blurry: Vec<bool> = (0..w * h)
        .map(|i| band[i] && sharpness[i] < 0.5 * in_focus)
        .collect();
    let total = band.iter().filter(|&&b| b).count();
    let some = blurry.iter().filter(|&&b| b).count();
    (some * 10 >= total && some * 10 < total * 9).then_some(blurry)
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

/// The 8-connected components of the set pixels of `on` (row-major, `width` wide): a label
/// per pixel (0 where unset) and each label's pixel count.
fn components(on: &[bool], width: usize) -> (Vec<u32>, std::collections::HashMap<u32, usize>) {
    use imageproc::region_labelling::{Connectivity, connected_components};
    let img = GrayImage::from_fn(width as u32, (on.len() / width) as u32, |x, y| {
        Luma([u8::from(on[y as usize * width + x as usize])])
    });
    let labels = connected_components(&img, Connectivity::Eight, Luma([0u8])).into_raw();
    let mut sizes = std::collections::HashMap::new();
    for &l in labels.iter().filter(|&&l| l > 0) {
        *sizes.entry(l).or_insert(0usize) += 1;
    }
    (labels, sizes)
}

/// The largest 8-connected component of a binary mask.
fn largest_component(mask: &GrayImage) -> GrayImage {
    let on: Vec<bool> = mask.pixels().map(|p| p.0[0] > 0).collect();
    let (labels, sizes) = components(&on, mask.width() as usize);
    let best = sizes
        .iter()
        .max_by_key(|(l, c)| (**c, std::cmp::Reverse(**l)))
        .map(|(l, _)| *l);
    GrayImage::from_fn(mask.width(), mask.height(), |x, y| {
        let l = labels[(y * mask.width() + x) as usize];
        Luma([if Some(l) == best { 255 } else { 0 }])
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

/// How edges are detected. Clean images (alpha, flat backgrounds): Canny steps at fixed
/// hysteresis thresholds inside the mask, short fragments dropped, plus the whole mask
/// outline. Photos draw what a sketch of them would: their texture (fur, grain) makes Canny
/// steps a meander of short strokes, and their mask is a guess. There the interior edges are
/// the photo's dark lines (eyes, nose and mouth, stripes; [`dark_lines`]) at two scales,
/// and the outline counts only where a Canny edge backs it (thresholds at a percentile of the
/// gradient in the mask), in runs long enough to be the subject's silhouette.
#[derive(Debug, Clone, Copy)]
struct EdgeSettings {
    /// Canny's σ.
    sigma: f64,
    /// `Some(p)`: Canny's high threshold is the p-th percentile of the gradient in the mask.
    percentile: Option<f64>,
    /// Whether Canny's steps are interior edges (else they only back the outline).
    canny_interior: bool,
    /// Interior fragments smaller than this (pixels) are dropped unless they touch the outline.
    min_fragment: usize,
    /// Dark lines, each scale with its σ, as interior edges.
    dark_lines: &'static [DarkLines],
    /// `Some(min)`: the outline only within 3 px of a Canny edge, in runs of at least `min` px.
    backed_outline: Option<usize>,
    /// Interior edges count this far (px) outside the mask.
    reach: u8,
}

/// Settings of [`dark_lines`]: the inner scale σ and the hysteresis thresholds on the
/// luminance drop (0–1) across a line.
#[derive(Debug, Clone, Copy)]
struct DarkLines {
    sigma: f64,
    low: f64,
    high: f64,
}

/// Photos' dark lines: σ = 3 px holds an eye's rim; σ = 5 px a nose, a mouth and a tabby's
/// stripes. The high threshold 0.06 was measured on chelsea.png: 0.045 also keeps cheek
/// markings that pull the line across the face, 0.07 loses the stripes.
const PHOTO_LINES: [DarkLines; 2] = [
    DarkLines {
        sigma: 3.0,
        low: 0.02,
        high: 0.06,
    },
    DarkLines {
        sigma: 5.0,
        low: 0.02,
        high: 0.06,
    },
];

impl EdgeSettings {
    fn for_method(method: SubjectMethod) -> Self {
        match method {
            SubjectMethod::ColourModel => EdgeSettings {
                sigma: 4.0,
                percentile: Some(0.88),
                canny_interior: false,
                min_fragment: 30,
                dark_lines: &PHOTO_LINES,
                backed_outline: Some(80),
                // The mask of a photo can cut through a feature (an eye at the cheek's edge).
                reach: 24,
            },
            _ => EdgeSettings::CLEAN,
        }
    }

    /// Clean images: Canny (σ = 2, thresholds 8 and 24), fragments of 40 px, the outline.
    const CLEAN: EdgeSettings = EdgeSettings {
        sigma: 2.0,
        percentile: None,
        canny_interior: true,
        min_fragment: 40,
        dark_lines: &[],
        backed_outline: None,
        reach: 4,
    };
}

/// Fewer edge pixels than this in a photo's edge map (a third of an eye's rim) and it is drawn
/// with the clean-image edges.
const MIN_PHOTO_EDGES: usize = 100;

/// The edge map: interior edges (Canny or dark lines) inside the mask dilated by the reach,
/// short fragments dropped, plus the 1-px mask contour (section 10 of the method) except
/// where the mask is cut by the image's frame.
fn edge_map(gray: &Field, mask: &[bool], on_frame: &[bool], settings: EdgeSettings) -> Vec<Edge> {
    let n = CANVAS;
    let binary = |on: &dyn Fn(usize) -> bool| {
        GrayImage::from_fn(n as u32, n as u32, |x, y| {
            Luma([if on(y as usize * n + x as usize) {
                255
            } else {
                0
            }])
        })
    };
    let outline: Vec<bool> = (0..n * n)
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
    let contour: Vec<bool> = match settings.backed_outline {
        None => outline,
        Some(min_run) => {
            let near =
                imageproc::morphology::dilate(&canny, imageproc::distance_transform::Norm::LInf, 3);
            let backed: Vec<bool> = (0..n * n)
                .map(|i| outline[i] && near.get_pixel((i % n) as u32, (i / n) as u32).0[0] > 0)
                .collect();
            long_runs(&backed, n, min_run)
        }
    };
    let grown = imageproc::morphology::dilate(
        &binary(&|i| mask[i]),
        imageproc::distance_transform::Norm::L2,
        settings.reach,
    );
    let near_contour = imageproc::morphology::dilate(
        &binary(&|i| contour[i]),
        imageproc::distance_transform::Norm::LInf,
        2,
    );
    let mut lines = vec![false; n * n];
    for &scale in settings.dark_lines {
        for (on, found) in lines.iter_mut().zip(dark_lines(gray, scale)) {
            *on |= found;
        }
    }
    let lines = thin(&lines, n);
    let interior: Vec<bool> = (0..n * n)
        .map(|i| {
            let step = settings.canny_interior && canny.as_raw()[i] > 0;
            (step || lines[i]) && grown.as_raw()[i] > 0
        })
        .collect();
    let (labels, size) = components(&interior, n);
    let touches: std::collections::HashSet<u32> = (0..n * n)
        .filter(|&i| labels[i] > 0 && near_contour.as_raw()[i] > 0)
        .map(|i| labels[i])
        .collect();
    (0..n * n)
        .map(|i| {
            let l = labels[i];
            if on_frame[i] {
                Edge::None
            } else if contour[i] {
                Edge::Contour
            } else if l > 0 && (size[&l] >= settings.min_fragment || touches.contains(&l)) {
                if lines[i] { Edge::Line } else { Edge::Interior }
            } else {
                Edge::None
            }
        })
        .collect()
}

/// Dark lines by a difference of Gaussians with hysteresis: the pixels where
/// `G_σ − G_1.6σ < −τ_low`, in connected regions that somewhere reach `−τ_high`. The low
/// threshold keeps an eye's outline whole; the high one drops the faint marks of texture.
fn dark_lines(gray: &Field, lines: DarkLines) -> Vec<bool> {
    let n = gray.width;
    let (a, b) = (gray.blur(lines.sigma), gray.blur(1.6 * lines.sigma));
    let response: Vec<f64> = (0..n * n).map(|i| b.data[i] - a.data[i]).collect();
    let low: Vec<bool> = response.iter().map(|&r| r > lines.low).collect();
    let (labels, _) = components(&low, n);
    let strong: std::collections::HashSet<u32> = (0..n * n)
        .filter(|&i| labels[i] > 0 && response[i] > lines.high)
        .map(|i| labels[i])
        .collect();
    labels.iter().map(|l| strong.contains(l)).collect()
}

/// The pixels of `on` in 8-connected runs of at least `min` pixels.
fn long_runs(on: &[bool], n: usize, min: usize) -> Vec<bool> {
    let (labels, size) = components(on, n);
    labels.iter().map(|l| *l > 0 && size[l] >= min).collect()
}

/// Zhang–Suen thinning of a binary `n × n` image to 1-px centre lines (a blob's skeleton):
/// two alternating sub-passes peel boundary pixels whose removal keeps the shape connected.
fn thin(on: &[bool], n: usize) -> Vec<bool> {
    let mut img = on.to_vec();
    for (i, v) in img.iter_mut().enumerate() {
        let (x, y) = (i % n, i / n);
        if x == 0 || y == 0 || x == n - 1 || y == n - 1 {
            *v = false;
        }
    }
    loop {
        let mut changed = false;
        for pass in 0..2 {
            let mut remove = Vec::new();
            for y in 1..n - 1 {
                for x in 1..n - 1 {
                    let i = y * n + x;
                    if !img[i] {
                        continue;
                    }
                    // Neighbours clockwise from north: P2 … P9.
                    let p = [
                        img[i - n],
                        img[i - n + 1],
                        img[i + 1],
                        img[i + n + 1],
                        img[i + n],
                        img[i + n - 1],
                        img[i - 1],
                        img[i - n - 1],
                    ];
                    let count = p.iter().filter(|&&v| v).count();
                    let transitions = (0..8).filter(|&k| !p[k] && p[(k + 1) % 8]).count();
                    let (a, b) = if pass == 0 {
                        (p[0] && p[2] && p[4], p[2] && p[4] && p[6])
                    } else {
                        (p[0] && p[2] && p[6], p[0] && p[4] && p[6])
                    };
                    if (2..=6).contains(&count) && transitions == 1 && !a && !b {
                        remove.push(i);
                    }
                }
            }
            changed |= !remove.is_empty();
            for i in remove {
                img[i] = false;
            }
        }
        if !changed {
            return img;
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn count(on: &[bool]) -> usize {
        on.iter().filter(|&&v| v).count()
    }

    #[test]
    fn thinning_leaves_centre_lines_that_keep_the_shape_connected() {
        let n = 64;
        // A bar 7 px thick and 40 long thins to one line of about its length, on its axis.
        let bar: Vec<bool> = (0..n * n)
            .map(|i| (10..50).contains(&(i % n)) && (20..27).contains(&(i / n)))
            .collect();
        let line = thin(&bar, n);
        let k = count(&line);
        assert!((30..=42).contains(&k), "{k} pixels");
        assert!(
            (0..n * n)
                .filter(|&i| line[i])
                .all(|i| (22..=24).contains(&(i / n)))
        );
        // A ring stays a ring: one piece, with its hole.
        let ring: Vec<bool> = (0..n * n)
            .map(|i| {
                let (x, y) = ((i % n) as f64 - 32.0, (i / n) as f64 - 32.0);
                (12.0..18.0).contains(&x.hypot(y))
            })
            .collect();
        let thinned = thin(&ring, n);
        let (_, pieces) = components(&thinned, n);
        assert_eq!(pieces.len(), 1);
        assert!(!thinned[32 * n + 32], "the hole filled in");
        let k = count(&thinned);
        let circumference = 2.0 * std::f64::consts::PI * 15.0;
        assert!((k as f64) > 0.6 * circumference && (k as f64) < 1.2 * circumference);
    }

    #[test]
    fn dark_lines_keep_strong_strokes_whole_and_drop_faint_ones() {
        let n = 128;
        let mut gray = Field::new(n, n);
        gray.data.fill(0.8);
        for x in 10..118 {
            // A dark stroke fading out to the right: kept whole by the low threshold.
            let depth = (0.5 - 0.35 * (x as f64 - 60.0) / 30.0).clamp(0.15, 0.5);
            for y in 30..34 {
                gray.data[y * n + x] = 0.8 - depth;
            }
            // A faint stroke on its own: dropped.
            for y in 90..94 {
                gray.data[y * n + x] = 0.65;
            }
        }
        let lines = dark_lines(&gray, PHOTO_LINES[0]);
        let on_row = |y0: usize, x0: usize, x1: usize| {
            (y0 - 4..y0 + 8)
                .flat_map(|y| (x0..x1).map(move |x| (x, y)))
                .filter(|&(x, y)| lines[y * n + x])
                .count()
        };
        assert!(on_row(30, 20, 70) > 0, "strong part");
        assert!(on_row(30, 85, 110) > 0, "faint end of the strong stroke");
        assert_eq!(on_row(90, 10, 118), 0, "faint stroke");
    }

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

    /// A synthetic photo: a sharp, textured subject on the left half running off the frame,
    /// a smooth blurred background on the right.
    fn focus_photo() -> RgbaImage {
        let mut rng = super::super::rng::Rng::new(3);
        RgbaImage::from_fn(200, 120, |x, _| {
            let v = if x < 100 {
                (90.0 + 80.0 * rng.uniform()) as u8
            } else {
                (200.0 + 0.1 * x as f64) as u8
            };
            image::Rgba([v, v, v, 255])
        })
    }

    #[test]
    fn only_the_blurry_part_of_the_border_seeds_the_background() {
        let small = focus_photo();
        let (w, h) = small.dimensions();
        let band: Vec<bool> = (0..(w * h) as usize)
            .map(|i| {
                let (x, y) = (i as u32 % w, i as u32 / w);
                x < 8 || y < 8 || x >= w - 8 || y >= h - 8
            })
            .collect();
        let seeds = blurry_seeds(&small, &band).expect("a blurry part");
        let at = |x: u32, y: u32| seeds[(y * w + x) as usize];
        assert!(at(196, 60) && at(150, 2), "the blurred side seeds");
        assert!(!at(2, 60) && !at(50, 2), "the sharp subject does not");
        // A uniformly sharp border has no blurry part.
        let sharp = RgbaImage::from_fn(w, h, |x, y| {
            let v = if (x + y) % 2 == 0 { 40 } else { 200 };
            image::Rgba([v, v, v, 255])
        });
        assert!(blurry_seeds(&sharp, &band).is_none());
    }
}

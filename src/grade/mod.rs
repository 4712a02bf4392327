//! Grading a drawing against its image, independently of how the generator saw it: the
//! measurements and the verdict of `sld bench generate`.
//!
//! Everything is measured in the *subject's frame*: the bounding box of the grading subject
//! plus a margin of 5 % of its longer side on every side, scaled so that its longer side is
//! 512 px. The grading subject is the image's alpha channel, or for an image without one a
//! mask checked by eye and kept beside it (`masks/NAME.png` next to `NAME.png`) — never the
//! generator's own segmentation, which is what is under test.
//!
//! Salient edges are Canny's at σ = 2 px (hysteresis at Sobel magnitudes 20 and 50: a
//! luminance step of about 5 % and 12 %) inside the subject dilated by 6 px, plus the
//! subject's outline (where the image's frame does not cut it). The baseline is TSP art
//! (Kaplan & Bosch): 1,000 stipples weighted by darkness `(1 − gray)²` over the dilated
//! subject, 30 Lloyd steps, one open tour.

pub mod features;
pub mod machine;
pub mod quality;

use std::path::{Path, PathBuf};

use glam::DVec2;
use image::{GrayImage, RgbaImage};
use imageproc::contrast::{ThresholdType, threshold};
use serde::Serialize;

use crate::curve::polyline_length;
use crate::generate::field::Field;
use crate::generate::grid::PointGrid;
use crate::generate::imageops::{
    canny, components, crack_length, dilate, distance_field, narrower_than, neighbours4,
};
use crate::generate::rng::Rng;
use crate::generate::route::{stipple, tour};
use crate::generate::subject;
use crate::geom::resample;
use crate::grade::quality::{overdraw, turning};
use features::FeatureGrade;

/// Longer side of the subject's frame, px.
pub const FRAME: usize = 512;
/// Margin around the subject's bounding box, as a fraction of its longer side.
pub const MARGIN: f64 = 0.05;
/// The subject is dilated by this much (frame px) for "outside" and for the salient edges.
pub const NEAR_SUBJECT_PX: u8 = 6;
/// A part of the grading subject (an 8-connected piece of its mask) is required when it holds
/// at least this share of the subject's area: the generator keeps every such part.
pub const REQUIRED_PART_SHARE: f64 = 0.02;
/// Parts of the subject narrower than this (frame px) are hairlines: a leg, an antenna.
pub const HAIRLINE_PX: u8 = 4;
/// TSP-art stipples and Lloyd steps.
pub const TSP_ART_POINTS: usize = 1000;
pub const TSP_ART_LLOYD: usize = 30;

/// Errors setting up a grading.
#[derive(Debug, thiserror::Error)]
pub enum GradeError {
    #[error("{path}: cannot read the image: {message}")]
    Decode { path: PathBuf, message: String },
    #[error(
        "{image}: no grading subject: the image has no alpha channel and there is no mask at {mask}"
    )]
    NoMask { image: PathBuf, mask: PathBuf },
    #[error("{mask}: the mask is {got:?} but the image is {want:?}")]
    MaskSize {
        mask: PathBuf,
        got: (u32, u32),
        want: (u32, u32),
    },
    #[error("{0}: the grading subject is empty")]
    Empty(PathBuf),
    #[error("{path}: cannot read the key features: {message}")]
    Features { path: PathBuf, message: String },
}

/// The measurements of one line against one image (frame px).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Grade {
    /// Mean distance from the line to the nearest salient edge pixel.
    pub precision_px: f64,
    /// Mean distance from the salient edge pixels to the line.
    pub recall_px: f64,
    /// Length in diagonals of the frame.
    pub length_diagonals: f64,
    /// Fraction of the length running parallel within 2 px of another part of the line.
    pub overdraw: f64,
    /// Fraction of the length outside the subject dilated by 6 px.
    pub outside: f64,
    /// Σ|Δθ| on a 4-px resampling per diagonal of length (radians).
    pub turning_per_diagonal: f64,
    /// The subject's required parts ([`REQUIRED_PART_SHARE`]) and their summed outline
    /// length in diagonals: what drawing every part costs at the least.
    pub required_parts: usize,
    pub parts_outline_diagonals: f64,
}

/// The pass criteria of issue 13, with issue 26's amendments for subjects of several parts:
/// the length bar is the larger of [`LENGTH_OF_TSP`](criteria::LENGTH_OF_TSP) × TSP art and
/// [`LENGTH_OF_PARTS`](criteria::LENGTH_OF_PARTS) × the required parts' outlines, and the
/// turning bar allows one full turn (2π) more for each required part beyond the first.
pub mod criteria {
    pub const PRECISION_PX: f64 = 5.0;
    pub const RECALL_PX: f64 = 8.0;
    /// Of the TSP art's length.
    pub const LENGTH_OF_TSP: f64 = 0.5;
    /// Of the required parts' summed outline length.
    pub const LENGTH_OF_PARTS: f64 = 1.25;
    pub const OVERDRAW: f64 = 0.03;
    pub const OUTSIDE: f64 = 0.05;
    pub const TURNING_PER_DIAGONAL: f64 = 35.0;
}

impl Grade {
    /// The longest a drawing may be, diagonals, against TSP art's grade `tsp`.
    pub fn length_bar(&self, tsp: &Grade) -> f64 {
        (criteria::LENGTH_OF_TSP * tsp.length_diagonals)
            .max(criteria::LENGTH_OF_PARTS * self.parts_outline_diagonals)
    }

    /// The most a drawing may turn per diagonal of its length: 35 rad, plus 2π per required
    /// part beyond the first spread over its length.
    pub fn turning_bar(&self) -> f64 {
        let extra = std::f64::consts::TAU * self.required_parts.saturating_sub(1) as f64;
        criteria::TURNING_PER_DIAGONAL + extra / self.length_diagonals.max(1e-9)
    }
}

/// Which criteria a drawing fails (empty: it passes): the outline's measures against TSP art,
/// and "features" when a key feature of the image is not drawn.
pub fn failures(drawing: &Grade, tsp: &Grade, features: &[FeatureGrade]) -> Vec<&'static str> {
    use criteria::*;
    let mut out = Vec::new();
    if drawing.precision_px > PRECISION_PX.min(tsp.precision_px) {
        out.push("precision");
    }
    if drawing.recall_px > RECALL_PX {
        out.push("recall");
    }
    if drawing.length_diagonals > drawing.length_bar(tsp) {
        out.push("length");
    }
    if drawing.overdraw > OVERDRAW {
        out.push("overdraw");
    }
    if drawing.outside > OUTSIDE {
        out.push("outside");
    }
    if drawing.turning_per_diagonal > drawing.turning_bar() {
        out.push("turning");
    }
    if features.iter().any(|f| !f.drawn()) {
        out.push("features");
    }
    out
}

/// Samples a span of the graded line.
pub const SAMPLES_PER_SPAN: usize = 32;

/// An image prepared for grading.
#[derive(Clone)]
pub struct Grader {
    /// The source image.
    pub image: RgbaImage,
    /// Frame size (px).
    pub width: usize,
    pub height: usize,
    /// Source px of the frame's top-left corner and frame px per source px.
    origin: DVec2,
    zoom: f64,
    /// Luminance in the frame (composited on white).
    gray: Field,
    /// The grading subject and its 6-px dilation, in the frame.
    pub subject: Vec<bool>,
    near_subject: Vec<bool>,
    /// Where the line runs along a hairline of the subject (within 3 px of a part narrower
    /// than [`HAIRLINE_PX`]): a retrace there is a stroke drawn out and back, not overdraw.
    near_hairline: Vec<bool>,
    /// The required parts and their outline length, frame px.
    required_parts: usize,
    parts_outline_px: f64,
    /// Salient edge pixels in the frame.
    pub edges: Vec<bool>,
    /// Distance to what the line may follow: the salient edges, and for a drawing made for a
    /// machine the outline of what it can make ([`machine`]).
    edge_distance: Field,
    /// Made for a machine: where, and by how much (frame px), a key feature may lie farther
    /// from the line than [`features::NEAR_PX`] ([`Grader::made_for`]).
    feature_slack: Option<(Vec<bool>, f64)>,
}

/// Where the grading mask of an image without alpha lives: `masks/NAME.png` beside it.
pub fn mask_path(image: &Path) -> PathBuf {
    beside(image, "masks", "png")
}

/// `FOLDER/NAME.EXT` in the folder of `image` (`NAME.*`): where a bench image's checked
/// companions live.
fn beside(image: &Path, folder: &str, extension: &str) -> PathBuf {
    let stem = image.file_stem().unwrap_or_default();
    image
        .parent()
        .unwrap_or(Path::new(""))
        .join(folder)
        .join(stem)
        .with_extension(extension)
}

/// An image and its grading subject (255 = subject): its alpha channel, or the checked mask
/// at [`mask_path`], which must have the image's size.
pub fn grading_subject(path: &Path) -> Result<(RgbaImage, GrayImage), GradeError> {
    let read = |p: &Path| {
        image::open(p).map_err(|e| GradeError::Decode {
            path: p.to_path_buf(),
            message: e.to_string(),
        })
    };
    let image = read(path)?.to_rgba8();
    if let Some(mask) = subject::alpha_mask(&image) {
        return Ok((image, mask));
    }
    let mask_file = mask_path(path);
    if !mask_file.exists() {
        return Err(GradeError::NoMask {
            image: path.to_path_buf(),
            mask: mask_file,
        });
    }
    let mask = read(&mask_file)?.to_luma8();
    if mask.dimensions() != image.dimensions() {
        return Err(GradeError::MaskSize {
            mask: mask_file,
            got: mask.dimensions(),
            want: image.dimensions(),
        });
    }
    Ok((image, threshold(&mask, 127, ThresholdType::Binary)))
}

/// Intersection over union of two masks of one size (pixels ≥ 128 are set); 1 when both
/// are empty.
pub fn mask_iou(a: &GrayImage, b: &GrayImage) -> f64 {
    assert_eq!(a.dimensions(), b.dimensions(), "masks of different sizes");
    let (mut both, mut either) = (0usize, 0usize);
    for (p, q) in a.pixels().zip(b.pixels()) {
        let (p, q) = (p.0[0] >= 128, q.0[0] >= 128);
        both += usize::from(p && q);
        either += usize::from(p || q);
    }
    if either == 0 {
        1.0
    } else {
        both as f64 / either as f64
    }
}

impl Grader {
    /// Reads an image and its grading subject.
    pub fn open(path: &Path) -> Result<Self, GradeError> {
        let (image, mask) = grading_subject(path)?;
        Self::new(image, &mask).ok_or_else(|| GradeError::Empty(path.to_path_buf()))
    }

    /// Prepares the frame, the subject and the salient edges; `None` for an empty mask.
    pub fn new(image: RgbaImage, mask: &GrayImage) -> Option<Self> {
        let (lo, hi) = subject::mask_bounds(mask)?;
        let size = hi - lo;
        let margin = MARGIN * size.max_element();
        let (lo, size) = (lo - DVec2::splat(margin), size + DVec2::splat(2.0 * margin));
        let zoom = FRAME as f64 / size.max_element();
        let width = ((size.x * zoom).round() as usize).clamp(1, FRAME);
        let height = ((size.y * zoom).round() as usize).clamp(1, FRAME);
        let (iw, ih) = image.dimensions();
        let mut gray = Field::new(width, height);
        let mut subject = vec![false; width * height];
        let mut on_frame = vec![false; width * height];
        for y in 0..height {
            for x in 0..width {
                let src = lo + DVec2::new(x as f64 + 0.5, y as f64 + 0.5) / zoom;
                let i = y * width + x;
                gray.data[i] = subject::sample_luminance(&image, src);
                subject[i] = subject::sample_mask(mask, src) >= 0.5;
                let edge = 1.5 / zoom.min(1.0);
                on_frame[i] = src.x < edge
                    || src.y < edge
                    || src.x > iw as f64 - edge
                    || src.y > ih as f64 - edge;
            }
        }
        let near_subject = dilate(&subject, width, NEAR_SUBJECT_PX);
        let near_hairline = dilate(&hairlines(&subject, width), width, 3);
        let (required_parts, parts_outline_px) = required_parts(&subject, width);
        let canny = canny(&gray, 2.0, 20.0, 50.0);
        let edges: Vec<bool> = (0..width * height)
            .map(|i| {
                let outline = !on_frame[i] && on_outline(&subject, i, width, height);
                outline || (canny[i] && near_subject[i])
            })
            .collect();
        let edge_distance = distance_field(&edges, width);
        Some(Grader {
            image,
            width,
            height,
            origin: lo,
            zoom,
            gray,
            subject,
            near_subject,
            near_hairline,
            required_parts,
            parts_outline_px,
            edges,
            edge_distance,
            feature_slack: None,
        })
    }

    /// A source-pixel position in the frame.
    pub fn to_frame(&self, source: DVec2) -> DVec2 {
        (source - self.origin) * self.zoom
    }

    /// `drawing`'s line in the frame as the bench grades it: [`SAMPLES_PER_SPAN`] a span.
    pub fn frame_line(&self, drawing: &crate::drawing::Drawing) -> Vec<DVec2> {
        drawing
            .source_samples(SAMPLES_PER_SPAN * drawing.curve.spans() + 1)
            .into_iter()
            .map(|p| self.to_frame(p))
            .collect()
    }

    /// The image in the frame (composited on white), for contact sheets.
    pub fn frame_image(&self) -> RgbaImage {
        let (iw, ih) = self.image.dimensions();
        RgbaImage::from_fn(self.width as u32, self.height as u32, |x, y| {
            let src = self.origin + DVec2::new(x as f64 + 0.5, y as f64 + 0.5) / self.zoom;
            let (sx, sy) = (
                (src.x.floor().max(0.0) as u32).min(iw - 1),
                (src.y.floor().max(0.0) as u32).min(ih - 1),
            );
            image::Rgba(crate::generate::subject::colour::over_white(
                self.image.get_pixel(sx, sy).0,
            ))
        })
    }

    /// The salient edges on a transparent image of the frame, for contact sheets: in `near`
    /// where they lie within the recall bar ([`criteria::RECALL_PX`]) of `line` (frame px), in
    /// `far` where the line misses them — what a recall figure is made of, shown where it is.
    pub fn edge_image(&self, line: &[DVec2], near: [u8; 4], far: [u8; 4]) -> RgbaImage {
        let distance = self.line_distance(line);
        RgbaImage::from_fn(self.width as u32, self.height as u32, |x, y| {
            let i = y as usize * self.width + x as usize;
            image::Rgba(
                match (self.edges[i], distance.data[i] > criteria::RECALL_PX) {
                    (false, _) => [0; 4],
                    (true, false) => near,
                    (true, true) => far,
                },
            )
        })
    }

    /// Distance (frame px) from every pixel of the frame to `line`, rasterized at half-pixel
    /// steps.
    fn line_distance(&self, line: &[DVec2]) -> Field {
        let mut on_line = vec![false; self.width * self.height];
        for p in resample(line, 0.5) {
            if let Some(i) = self.pixel(p) {
                on_line[i] = true;
            }
        }
        distance_field(&on_line, self.width)
    }

    /// The index of the frame pixel holding `p` (frame px), `None` off the frame.
    fn pixel(&self, p: DVec2) -> Option<usize> {
        let (x, y) = (p.x.floor(), p.y.floor());
        (x >= 0.0 && y >= 0.0 && (x as usize) < self.width && (y as usize) < self.height)
            .then(|| y as usize * self.width + x as usize)
    }

    /// The frame's diagonal, px.
    pub fn diagonal(&self) -> f64 {
        (self.width as f64).hypot(self.height as f64)
    }

    /// Grades a dense polyline given in frame px.
    pub fn grade(&self, line: &[DVec2]) -> Grade {
        let fine = resample(line, 1.0);
        let length = polyline_length(line);
        let diagonals = length / self.diagonal();
        let precision = fine
            .iter()
            .map(|&p| self.edge_distance.sample(p))
            .sum::<f64>()
            / fine.len() as f64;
        let line_distance = self.line_distance(line);
        let (sum, count) = self
            .edges
            .iter()
            .zip(&line_distance.data)
            .filter(|(e, _)| **e)
            .fold((0.0, 0usize), |(s, c), (_, d)| (s + d, c + 1));
        // Samples off the frame count as outside.
        let outside = fine
            .iter()
            .filter(|&&p| !self.pixel(p).is_some_and(|i| self.near_subject[i]))
            .count();
        let grid = PointGrid::new(&fine, 4.0);
        let on_hairline = |p: DVec2| self.pixel(p).is_some_and(|i| self.near_hairline[i]);
        let (turn, _) = turning(&resample(line, 4.0));
        Grade {
            precision_px: precision,
            recall_px: sum / count.max(1) as f64,
            length_diagonals: diagonals,
            overdraw: overdraw(&fine, &grid, on_hairline),
            outside: outside as f64 / fine.len() as f64,
            turning_per_diagonal: turn / diagonals.max(1e-9),
            required_parts: self.required_parts,
            parts_outline_diagonals: self.parts_outline_px / self.diagonal(),
        }
    }

    /// The TSP-art baseline in frame px: stipples by darkness over the dilated subject, one
    /// open tour.
    pub fn tsp_art(&self, seed: u64) -> Vec<DVec2> {
        let density: Vec<f64> = self
            .gray
            .data
            .iter()
            .zip(&self.near_subject)
            .map(|(&g, &near)| if near { (1.0 - g).powi(2) } else { 0.0 })
            .collect();
        let mut rng = Rng::new(seed);
        let points = stipple::stipple(
            &density,
            self.width,
            self.height,
            TSP_ART_POINTS,
            TSP_ART_LLOYD,
            &mut rng,
        );
        tour::open_path(&points)
            .into_iter()
            .map(|i| points[i])
            .collect()
    }
}

/// Whether pixel `i` of `on` (`width` × `height`) is set and on its outline: beside an unset
/// pixel or the frame's edge (fewer than four set neighbours).
fn on_outline(on: &[bool], i: usize, width: usize, height: usize) -> bool {
    on[i] && neighbours4(i, width, height).filter(|&j| on[j]).count() < 4
}

/// The pixels of `subject` in parts narrower than [`HAIRLINE_PX`]: what an opening by a disc
/// of that diameter removes.
fn hairlines(subject: &[bool], width: usize) -> Vec<bool> {
    narrower_than(subject, width, HAIRLINE_PX / 2)
}

/// The parts of `subject` holding at least [`REQUIRED_PART_SHARE`] of its area, and their
/// summed outline length (frame px): the pixel edges between a part and the rest, times π/4
/// (a staircase's edge count over the length of the curve it steps along, on average over
/// directions). A hairline part's outline is twice its centre line, as a stroke drawn out and
/// back is long.
fn required_parts(subject: &[bool], width: usize) -> (usize, f64) {
    let (labels, sizes) = components(subject, width);
    let area: usize = sizes.values().sum();
    let required: std::collections::HashSet<u32> = sizes
        .iter()
        .filter(|&(_, &n)| n as f64 >= REQUIRED_PART_SHARE * area as f64)
        .map(|(&l, _)| l)
        .collect();
    let in_required: Vec<bool> = labels.iter().map(|l| required.contains(l)).collect();
    (required.len(), crack_length(&in_required, width))
}

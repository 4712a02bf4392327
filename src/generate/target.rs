//! From an image (or a letter) to what the optimizer aims at: the subject's mask on a 512²
//! canvas, an edge map with its distance transform, and the mapping back to the image.
//!
//! The subject comes from [`subject`](crate::generate::subject) (alpha, a flat border's threshold, the
//! colour model, or the user's mask), keeps every part of at least 2 % of its area, has its
//! holes filled, and is cropped and scaled to fill 75 % of the canvas. The edges come from
//! [`edges`](crate::generate::edges). In a photo, the faces in the subject
//! ([`faces`](crate::generate::subject::faces)) mark where its features are.

use std::path::{Path, PathBuf};

use glam::DVec2;
use image::{GrayImage, RgbaImage};

use crate::drawing::{Canvas, SourceFrame};
use crate::generate::canvas::CANVAS;
use crate::generate::edges::graph::{Fragment, trace};
use crate::generate::edges::shapes::closed_shapes;
use crate::generate::edges::{Edge, EdgeSettings, distance_to_edges, edge_map};
use crate::generate::field::Field;
use crate::generate::imageops::distance_field;
use crate::generate::subject::faces::{Face, faces};
use crate::generate::subject::{
    SubjectChoice, SubjectMethod, mask_bounds, parts, sample_channel, sample_luminance,
    sample_mask, subject_mask,
};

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
    /// A built-in model that cannot be used.
    #[error("{0}")]
    Model(String),
}

/// Everything the generator needs from the source.
#[derive(Debug, Clone)]
pub struct Target {
    pub canvas: Canvas,
    pub frame: SourceFrame,
    pub method: SubjectMethod,
    /// Whether the image is a photo (see [`Target::is_photo`]).
    pub photo: bool,
    /// Subject mask on the canvas (holes filled), row-major.
    pub mask: Vec<bool>,
    /// The subject's own pixels (before holes were filled): where a bridge between strokes
    /// may run without crossing the background.
    pub opaque: Vec<bool>,
    /// Luminance on the canvas in `[0, 1]` (of the image composited on white).
    pub gray: Field,
    pub edges: Vec<Edge>,
    /// Each edge pixel's contrast (0–1; 1 on the outline), for the salience of its fragment.
    pub strength: Vec<f32>,
    /// Euclidean distance (pixels) from each canvas pixel to the nearest edge pixel.
    pub edge_distance: Field,
    /// The same distance to every edge the map found, kept when a route narrows `edges` to
    /// what it draws ([`Target::keep_edges`]): the guidance's attraction pulls the line onto
    /// the nearest edge of the image, so a bridge between two fragments runs along the
    /// edges it passes instead of cutting across the paper (the oldcar's precision 0.6 →
    /// 0.5 px, the hand's bridges across its transparent palm 5.5 → 3.1 % outside).
    pub any_edge_distance: Field,
    /// The closed shapes inside the subject as loops ([`closed_shapes`]), fragments the route
    /// may choose beside the edge map's.
    pub shapes: Vec<Fragment>,
    /// Where a photo's faces have their eyes, nose and mouth (canvas boxes;
    /// [`feature_zone`]): the fragments there weigh [`FACE_EMPHASIS`] times their salience.
    pub faces: Vec<Face>,
}

/// How many times its salience a fragment in a face's feature zone weighs. A face's eyes and
/// mouth are short, faint fragments (6–30 px at contrast 0.1–0.5 on the astronaut) that lose
/// to her hair's texture: at 1 the line passed by her left eye and her mouth; at 2 and 4 it
/// drew more of the face but ran over the length bar (the eye still under 60 %); at 8 it draws
/// both eyes, the nose and the mouth within the bar (BENCHMARKS.md, fourteenth run).
pub const FACE_EMPHASIS: f64 = 8.0;

/// A face smaller than this share of the subject's longer side is not looked for: at the
/// canvas's scale its eyes would be a few pixels.
pub const MIN_FACE_SHARE: f64 = 0.125;

/// The part of a detected face's box (source px) that holds its eyes, nose and mouth: the
/// cascade's box runs from the brows to the chin, so its top fifth is forehead and hair and
/// its sides' tenths are cheek and ear.
pub fn feature_zone(face: &Face) -> Face {
    let size = face.hi - face.lo;
    Face {
        lo: face.lo + DVec2::new(0.1 * size.x, 0.2 * size.y),
        hi: face.hi - DVec2::new(0.1 * size.x, 0.0),
    }
}

/// The faces in a photo whose centre lies in its subject `mask` (source px): a face in the
/// background (a poster, a stained-glass window's pattern) is not the subject's.
fn faces_in_subject(image: &RgbaImage, mask: &GrayImage) -> Result<Vec<Face>, TargetError> {
    let (lo, hi) = mask_bounds(mask).expect("the subject is not empty");
    let min_side = MIN_FACE_SHARE * (hi - lo).max_element();
    let found = faces(image, min_side).map_err(TargetError::Model)?;
    Ok(found
        .into_iter()
        .filter(|f| sample_mask(mask, f.centre()) >= 0.5)
        .collect())
}

/// The largest image sld draws from, pixels: 40 megapixels (a 16-bit RGBA image of that size
/// decodes into 320 MB, well inside [`DECODE_ALLOC_LIMIT`]). Checked from the file's header,
/// before anything is decoded: a small file can claim a huge image.
pub const MAX_IMAGE_PIXELS: u64 = 40_000_000;

/// The most memory the decoder may take for one image.
const DECODE_ALLOC_LIMIT: u64 = 1 << 30;

/// Refuses an image over [`MAX_IMAGE_PIXELS`], naming its size and the limit.
pub fn check_image_size(width: u32, height: u32) -> Result<(), String> {
    let pixels = u64::from(width) * u64::from(height);
    if pixels > MAX_IMAGE_PIXELS {
        return Err(format!(
            "the image is {width} × {height} pixels ({:.0} megapixels); sld takes images of \
             up to {} megapixels: scale it down first",
            pixels as f64 / 1e6,
            MAX_IMAGE_PIXELS / 1_000_000
        ));
    }
    Ok(())
}

impl Target {
    /// Decodes an image file and builds its target, the subject found as `choice` asks.
    pub fn from_file(path: &Path, choice: &SubjectChoice) -> Result<Self, TargetError> {
        let decode = |message: String| TargetError::Decode {
            path: path.to_path_buf(),
            message,
        };
        use image::ImageDecoder as _;
        let mut decoder = image::ImageReader::open(path)
            .map_err(|e| decode(e.to_string()))?
            .with_guessed_format()
            .map_err(|e| decode(e.to_string()))?
            .into_decoder()
            .map_err(|e| decode(e.to_string()))?;
        let (w, h) = decoder.dimensions();
        check_image_size(w, h).map_err(decode)?;
        let mut limits = image::Limits::default();
        limits.max_alloc = Some(DECODE_ALLOC_LIMIT);
        decoder
            .set_limits(limits)
            .map_err(|e| decode(e.to_string()))?;
        let image =
            image::DynamicImage::from_decoder(decoder).map_err(|e| decode(e.to_string()))?;
        Self::from_image(&image.to_rgba8(), path, choice)
    }

    /// Builds the target of a decoded image; `path` labels errors.
    pub fn from_image(
        image: &RgbaImage,
        path: &Path,
        choice: &SubjectChoice,
    ) -> Result<Self, TargetError> {
        let no_subject = |reason: &str| TargetError::NoSubject {
            path: path.to_path_buf(),
            reason: reason.to_string(),
        };
        let (w, h) = image.dimensions();
        if w < 8 || h < 8 {
            return Err(no_subject("the image is smaller than 8 × 8 pixels"));
        }
        let (own, method, photo) = subject_mask(image, choice).map_err(|e| no_subject(&e))?;
        let mask = parts(&own);
        let area = mask.pixels().filter(|p| p.0[0] > 0).count() as f64;
        let total = (w * h) as f64;
        if area < 0.002 * total {
            return Err(no_subject(
                "the subject would cover under 0.2 % of the image",
            ));
        }
        let faces = if photo {
            faces_in_subject(image, &mask)?
        } else {
            Vec::new()
        };
        let mut target = Self::from_mask(image, &mask, &own, method, photo);
        if target.edges.iter().all(|&e| e == Edge::None) {
            return Err(no_subject("the subject has no edges to draw"));
        }
        target.faces = faces
            .iter()
            .map(|f| {
                let zone = feature_zone(f);
                Face {
                    lo: target.frame.to_canvas(zone.lo),
                    hi: target.frame.to_canvas(zone.hi),
                }
            })
            .collect();
        Ok(target)
    }

    /// Crops to the mask's bounding box, scales it to fill the canvas, and builds the edges.
    /// `own` is the subject's own pixels before holes were filled (a wheel's inside is not
    /// the bicycle).
    fn from_mask(
        image: &RgbaImage,
        mask: &GrayImage,
        own: &GrayImage,
        method: SubjectMethod,
        photo: bool,
    ) -> Self {
        let (lo, hi) = mask_bounds(mask).expect("the subject is not empty");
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
        let mut opaque = vec![false; n];
        let mut on_frame = vec![false; n];
        let mut gray = Field::new(CANVAS, CANVAS);
        let mut colour = [0, 1, 2].map(|_| Field::new(CANVAS, CANVAS));
        let margin = 1.5 * scale.max(1.0);
        for y in 0..CANVAS {
            for x in 0..CANVAS {
                let i = y * CANVAS + x;
                let src = frame.to_source(DVec2::new(x as f64 + 0.5, y as f64 + 0.5));
                canvas_mask[i] = sample_mask(mask, src) >= 0.5;
                opaque[i] = canvas_mask[i] && sample_mask(own, src) >= 0.5;
                on_frame[i] = src.x < margin
                    || src.y < margin
                    || src.x > image.width() as f64 - margin
                    || src.y > image.height() as f64 - margin;
                // The real surroundings (not white) stay, so the subject's outline in a photo
                // is not a false step; beyond the frame the border pixels repeat.
                gray.data[i] = sample_luminance(image, src);
                for (c, field) in colour.iter_mut().enumerate() {
                    field.data[i] = sample_channel(image, src, c);
                }
            }
        }
        let map = edge_map(
            &gray,
            &canvas_mask,
            &opaque,
            &on_frame,
            if photo {
                EdgeSettings::PHOTO
            } else {
                EdgeSettings::DEFAULT
            },
        );
        let edge_distance = distance_to_edges(&map.kinds);
        let outline: Vec<bool> = map.kinds.iter().map(|&k| k == Edge::Contour).collect();
        // A photo's flat patches are few and its shapes are its texture's (not measured yet).
        let shapes = if photo {
            Vec::new()
        } else {
            closed_shapes(&colour, &canvas_mask, &map.ink, &outline)
        };
        let mut every_edge: Vec<bool> = map.kinds.iter().map(|&k| k != Edge::None).collect();
        for &i in shapes.iter().flat_map(|s| &s.pixels) {
            every_edge[i] = true;
        }
        let any_edge_distance = distance_field(&every_edge, CANVAS);
        Target {
            canvas: Canvas {
                width: CANVAS as u32,
                height: CANVAS as u32,
            },
            frame,
            method,
            photo,
            mask: canvas_mask,
            opaque,
            gray,
            edges: map.kinds,
            strength: map.strength,
            any_edge_distance,
            edge_distance,
            shapes,
            faces: Vec::new(),
        }
    }

    /// Whether the source is a photo (no alpha channel, no flat background): its lines weigh
    /// more in the coverage term and its sparsity ramp is gentler.
    pub fn is_photo(&self) -> bool {
        self.photo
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

    /// What a route may draw: the edge map traced into fragments ([`trace`]) and the closed
    /// shapes' loops; one with at least half its points in a face's feature zone weighs
    /// [`FACE_EMPHASIS`] times its salience.
    pub fn fragments(&self) -> Vec<Fragment> {
        let mut fragments = trace(&self.edges, &self.strength);
        fragments.extend(self.shapes.iter().cloned());
        for f in &mut fragments {
            let inside = f
                .points
                .iter()
                .filter(|&&p| self.faces.iter().any(|zone| zone.contains(p)))
                .count();
            if 2 * inside >= f.points.len() {
                f.emphasis = FACE_EMPHASIS;
            }
        }
        fragments
    }

    /// Narrows the edges to these fragments' pixels (each with its fragment's kind), so the
    /// guidance's coverage pulls toward what a route draws; [`Target::any_edge_distance`]
    /// keeps the whole map for its attraction.
    pub fn keep_edges<'a>(&mut self, fragments: impl IntoIterator<Item = &'a Fragment>) {
        let mut kinds = vec![Edge::None; self.edges.len()];
        for f in fragments {
            for &i in &f.pixels {
                kinds[i] = f.kind;
            }
        }
        self.edges = kinds;
        self.edge_distance = distance_to_edges(&self.edges);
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

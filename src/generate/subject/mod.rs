//! Finding the subject of an image: its mask at source resolution, and how it was found.
//!
//! In order of preference: the alpha channel; a threshold (Otsu's) on each pixel's colour
//! distance to the border's colour, when the border is one flat colour (clip art, scans,
//! silhouettes); or, for photos whose border is not one colour, the salient-object model
//! ([`crate::generate::subject::saliency`]) refined by GrabCut's colour model ([`crate::generate::subject::grabcut`]). Then the parts
//! of the subject, holes filled. The user may give a mask (`--mask`), force a method
//! (`--subject`), or point at the subject with a box (`--subject-box`): in a photo the subject
//! is then the salient object inside the box, in clip art what the method finds inside it.

pub mod colour;
pub mod faces;
pub mod gmm;
pub mod grabcut;
pub mod mincut;
pub mod saliency;

use std::path::{Path, PathBuf};

use glam::DVec2;
use image::{GrayImage, Luma, RgbaImage};
use imageproc::contrast::{ThresholdType, threshold};

use crate::generate::imageops::{self, components, from_gray, to_gray};
use colour::{colour_distance, luminance, rgb};

/// How the subject was separated from its background.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SubjectMethod {
    Alpha,
    BorderThreshold,
    ColourModel,
    /// The user's `--mask`.
    UserMask,
    /// The salient-object model, refined by the colour model.
    Saliency,
}

/// A rectangle of the source image, pixels: where the user says the subject is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

impl Region {
    /// Refuses a box of no size or one that does not lie inside a `w × h` image.
    pub fn check(&self, w: u32, h: u32) -> Result<(), String> {
        if self.width == 0 || self.height == 0 {
            return Err(format!(
                "--subject-box {}: the box has no size (width and height must be at least 1 px)",
                self.describe()
            ));
        }
        let (right, bottom) = (
            u64::from(self.x) + u64::from(self.width),
            u64::from(self.y) + u64::from(self.height),
        );
        if right > u64::from(w) || bottom > u64::from(h) {
            return Err(format!(
                "--subject-box {}: the box reaches x {right}, y {bottom}, outside the \
                 {w} × {h} px image",
                self.describe()
            ));
        }
        Ok(())
    }

    /// `X,Y,W,H`, as the option takes it.
    pub fn describe(&self) -> String {
        format!("{},{},{},{}", self.x, self.y, self.width, self.height)
    }

    fn contains(&self, x: u32, y: u32) -> bool {
        (self.x..self.x + self.width).contains(&x) && (self.y..self.y + self.height).contains(&y)
    }
}

impl SubjectMethod {
    pub fn name(self) -> &'static str {
        match self {
            SubjectMethod::Alpha => "alpha",
            SubjectMethod::BorderThreshold => "border-threshold",
            SubjectMethod::ColourModel => "colour-model",
            SubjectMethod::UserMask => "mask",
            SubjectMethod::Saliency => "saliency",
        }
    }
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

/// How the user wants the subject found (`--subject`, `--mask`).
#[derive(Debug, Clone, PartialEq, Default)]
pub enum SubjectChoice {
    /// Alpha channel, else a flat border's threshold, else the colour model.
    #[default]
    Auto,
    Alpha,
    Border,
    /// GrabCut's colour model alone (what photos had before the saliency model).
    Photo,
    /// The salient-object model, refined by the colour model.
    Saliency,
    /// A user-made mask: white (≥ 128) is the subject, the image's size.
    Mask(PathBuf),
    /// What `inner` finds inside `region` (`--subject-box`).
    Within {
        region: Region,
        inner: Box<SubjectChoice>,
    },
}

/// A photo's subject by the salient-object model: the map ([`saliency::saliency`]) as
/// GrabCut's start and prior ([`grabcut::saliency_refined`]), then [`confident_parts`].
/// Measured on the fixture photos in four variants each (BENCHMARKS.md): the map thresholded
/// at 0.5 has a mean IoU of 0.83 with the checked masks, refined 0.87, with the parts kept
/// 0.88 — the colour model moves the boundary onto the fur, hair and edges the map blurs, and
/// the map keeps it out of a background of the subject's colours; where the two disagree most
/// (the eagle's perch, which neither finds), the map wins on the pixels it is sure of (under
/// 0.02 or over 0.98).
pub fn salient_subject(image: &RgbaImage) -> Result<GrayImage, String> {
    let map = saliency::saliency(image)?;
    let mask = grabcut::saliency_refined(image, &map).ok_or_else(no_subject)?;
    Ok(confident_parts(&mask, &map))
}

/// The parts of `mask` (8-connected) that are the subject: a part under half the largest's
/// area in which the map nowhere reaches [`PART_PEAK`] is something the model half-noticed
/// beside the subject (the bright A-frame behind the eagle: a third of the bird's area, peak
/// 0.90–0.92), not a part of it. Parts of like size stay whatever their peak (the parrots, one
/// of which peaks at 0.63 in a close crop).
fn confident_parts(mask: &GrayImage, map: &saliency::SaliencyMap) -> GrayImage {
    let w = mask.width() as usize;
    let (labels, sizes) = components(&from_gray(mask), w);
    let largest = sizes.values().copied().max().unwrap_or(0);
    let mut peaks: std::collections::HashMap<u32, f32> = Default::default();
    for (&l, &v) in labels.iter().zip(map.as_raw()) {
        if l > 0 {
            let e = peaks.entry(l).or_default();
            *e = e.max(v);
        }
    }
    let kept = |l: u32| l > 0 && (peaks[&l] >= PART_PEAK || 2 * sizes[&l] >= largest);
    GrayImage::from_fn(mask.width(), mask.height(), |x, y| {
        Luma([if kept(labels[y as usize * w + x as usize]) {
            255
        } else {
            0
        }])
    })
}

/// Why a photo has no subject: what was found has no colour step round it.
fn no_subject() -> String {
    "nothing stands out from its surroundings (only smooth shading or texture)".to_string()
}

/// The saliency a small part must reach somewhere to be kept.
const PART_PEAK: f32 = 0.95;

/// The subject mask at source resolution (255 = subject) as `choice` asks, and whether the
/// image is a photo (no alpha and no flat border: its edges are drawn as a sketch would), or
/// why there is none.
pub fn subject_mask(
    image: &RgbaImage,
    choice: &SubjectChoice,
) -> Result<(GrayImage, SubjectMethod, bool), String> {
    let (w, h) = image.dimensions();
    let alpha = alpha_mask(image);
    let border = border_pixels(image);
    let bg = median_colour(&border);
    let spread = border.iter().map(|c| colour_distance(*c, bg)).sum::<f64>() / border.len() as f64;
    let photo = alpha.is_none() && spread >= FLAT_BORDER;
    let border_threshold = || {
        let distance = GrayImage::from_fn(w, h, |x, y| {
            let d = colour_distance(rgb(image.get_pixel(x, y).0), bg);
            Luma([(d * 255.0 / 442.0).round().min(255.0) as u8])
        });
        if distance.pixels().map(|p| p.0[0]).max().unwrap_or(0) < 8 {
            return Err(
                "the image is one flat colour (or nearly), with nothing to draw".to_string(),
            );
        }
        let t = imageproc::contrast::otsu_level(&distance).max(2);
        Ok(threshold(&distance, t, ThresholdType::Binary))
    };
    let colour_model = || grabcut::colour_model_mask(image).ok_or_else(no_subject);
    match choice {
        SubjectChoice::Auto => {
            if let Some(mask) = alpha {
                Ok((mask, SubjectMethod::Alpha, false))
            } else if !photo {
                Ok((border_threshold()?, SubjectMethod::BorderThreshold, false))
            } else {
                Ok((salient_subject(image)?, SubjectMethod::Saliency, true))
            }
        }
        SubjectChoice::Saliency => Ok((salient_subject(image)?, SubjectMethod::Saliency, photo)),
        SubjectChoice::Within { region, inner } => {
            region.check(w, h)?;
            if **inner == SubjectChoice::Auto && photo {
                // GrabCut's own use of a rectangle: the subject is in it, the rest is not.
                let crop = image::imageops::crop_imm(
                    image,
                    region.x,
                    region.y,
                    region.width,
                    region.height,
                )
                .to_image();
                let found = salient_subject(&crop)?;
                let mask = GrayImage::from_fn(w, h, |x, y| {
                    if region.contains(x, y) {
                        *found.get_pixel(x - region.x, y - region.y)
                    } else {
                        Luma([0])
                    }
                });
                return Ok((mask, SubjectMethod::Saliency, true));
            }
            let (mut mask, method, photo) = subject_mask(image, inner)?;
            for (x, y, p) in mask.enumerate_pixels_mut() {
                if !region.contains(x, y) {
                    p.0[0] = 0;
                }
            }
            Ok((mask, method, photo))
        }
        SubjectChoice::Alpha => alpha
            .map(|m| (m, SubjectMethod::Alpha, false))
            .ok_or_else(|| "--subject alpha: the image has no alpha channel".to_string()),
        SubjectChoice::Border => Ok((border_threshold()?, SubjectMethod::BorderThreshold, false)),
        SubjectChoice::Photo => Ok((colour_model()?, SubjectMethod::ColourModel, true)),
        SubjectChoice::Mask(path) => Ok((user_mask(path, w, h)?, SubjectMethod::UserMask, photo)),
    }
}

/// Below this mean colour distance of the border band to its median colour, the border is
/// one flat colour (clip art, scans, silhouettes).
const FLAT_BORDER: f64 = 12.0;

/// Reads a user-made mask (`--mask`): white is the subject; it must have the image's size.
fn user_mask(path: &Path, w: u32, h: u32) -> Result<GrayImage, String> {
    let mask = image::open(path)
        .map_err(|e| format!("--mask {}: cannot read the mask: {e}", path.display()))?
        .to_luma8();
    if mask.dimensions() != (w, h) {
        return Err(format!(
            "--mask {}: the mask is {}×{} px but the image is {w}×{h} px",
            path.display(),
            mask.width(),
            mask.height()
        ));
    }
    Ok(threshold(&mask, 127, ThresholdType::Binary))
}

/// Parts of the subject smaller than this fraction of its area are specks, not parts.
pub const MIN_PART: f64 = 0.02;

/// The subject's parts: holes filled, then every 8-connected component of at least
/// [`MIN_PART`] of the area (a two-part emblem keeps both parts; specks go).
pub fn parts(mask: &GrayImage) -> GrayImage {
    let filled = fill_holes(mask);
    let on = from_gray(&filled);
    let (labels, sizes) = components(&on, filled.width() as usize);
    let total: usize = sizes.values().sum();
    GrayImage::from_fn(filled.width(), filled.height(), |x, y| {
        let l = labels[(y * filled.width() + x) as usize];
        let keep = l > 0 && sizes[&l] as f64 >= MIN_PART * total as f64;
        Luma([if keep { 255 } else { 0 }])
    })
}

/// The alpha channel as a mask (alpha ≥ 128), when it has one: between 1 % and 99 % of the
/// pixels transparent.
pub fn alpha_mask(image: &RgbaImage) -> Option<GrayImage> {
    let total = image.pixels().len();
    let transparent = image.pixels().filter(|p| p.0[3] < 128).count();
    (transparent > total / 100 && transparent < total * 99 / 100).then(|| {
        GrayImage::from_fn(image.width(), image.height(), |x, y| {
            Luma([if image.get_pixel(x, y).0[3] >= 128 {
                255
            } else {
                0
            }])
        })
    })
}

/// Bilinear luminance (composited on white) at source position `p`, the border repeated.
pub fn sample_luminance(image: &RgbaImage, p: DVec2) -> f64 {
    bilinear(p, image.width(), image.height(), Outside::Clamp, |x, y| {
        luminance(image.get_pixel(x, y).0)
    })
}

/// Bilinear value (0–1) of colour channel `c` (0 red, 1 green, 2 blue) at source position
/// `p`, the image composited on white; beyond the image the border pixels repeat.
pub fn sample_channel(image: &RgbaImage, p: DVec2, c: usize) -> f64 {
    bilinear(p, image.width(), image.height(), Outside::Clamp, |x, y| {
        f64::from(colour::over_white(image.get_pixel(x, y).0)[c]) / 255.0
    })
}

/// Bilinear mask value (0–1) at source position `p`, 0 outside the image.
pub fn sample_mask(mask: &GrayImage, p: DVec2) -> f64 {
    bilinear(p, mask.width(), mask.height(), Outside::Zero, |x, y| {
        f64::from(mask.get_pixel(x, y).0[0] > 0)
    })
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

/// Fills every background region that does not touch the image border.
pub fn fill_holes(mask: &GrayImage) -> GrayImage {
    let w = mask.width() as usize;
    to_gray(&imageops::fill_holes(&from_gray(mask), w), w)
}

/// Bounding box of a mask's set pixels, in pixel-edge coordinates (`None` when empty).
pub fn mask_bounds(mask: &GrayImage) -> Option<(DVec2, DVec2)> {
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    for (x, y, p) in mask.enumerate_pixels() {
        if p.0[0] > 0 {
            lo = lo.min(DVec2::new(x as f64, y as f64));
            hi = hi.max(DVec2::new(x as f64 + 1.0, y as f64 + 1.0));
        }
    }
    (lo.x.is_finite()).then_some((lo, hi))
}

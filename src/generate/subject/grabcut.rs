//! A photo's subject by GrabCut (Rother et al. 2004), for images with neither an alpha
//! channel nor a flat border: colour mixtures for subject and background ([`crate::generate::subject::gmm`])
//! refitted around minimum cuts of their log-likelihoods plus a contrast-sensitive boundary
//! price ([`crate::generate::subject::mincut`]), seeded by the whole border band, by its out-of-focus part only,
//! and by what the border reaches without crossing a colour barrier; the labelling most like
//! one object is kept, then its thin parts are restored at twice the working size.

use image::{GrayImage, Luma, RgbaImage};
use imageproc::contrast::{ThresholdType, threshold};
use imageproc::distance_transform::Norm;

use super::colour::{colour_distance, luminance, rgb};
use crate::generate::field::Field;
use crate::generate::imageops::{neighbours4, to_gray};
use crate::generate::subject::gmm::Gmm;
use crate::generate::subject::mincut::GridCut;
use crate::generate::subject::saliency::SaliencyMap;

/// GrabCut at a working size of at most 200 pixels: colour mixtures for the subject and the
/// background ([`Gmm`]), refitted after each minimum cut of their log-likelihoods plus a
/// boundary price that is high between pixels of like colour ([`GridCut`]), until the
/// labelling settles. Three seedings are tried, each holding its seeds as background —
/// the whole border band 6 % wide, only its out-of-focus part (see [`blurry_seeds`]), and the
/// background by barrier ([`background_by_barrier`]) — besides that barrier's own labelling,
/// and the one most like an object ([`objectness`]) wins.
pub(super) fn colour_model_mask(image: &RgbaImage) -> Option<GrayImage> {
    let (w, h) = image.dimensions();
    let (sw, sh) = working_size(w, h, WORKING_SIDE);
    let small = image::imageops::resize(image, sw, sh, image::imageops::FilterType::Triangle);
    let colours: Vec<[f64; 3]> = small.pixels().map(|p| rgb(p.0)).collect();
    let boundary = BoundaryPrices::new(&colours, sw as usize, sh as usize);
    let band = border_band(sw, sh);
    let label = |seeds: &[bool]| {
        let start: Vec<bool> = seeds.iter().map(|s| !s).collect();
        let subject = boundary.settle(&colours, start, Some(seeds), None);
        let contrast = outline_contrast(&small, &subject).unwrap_or(0.0);
        (subject, contrast)
    };
    let blurry = blurry_seeds(&small, &band);
    let barrier = background_by_barrier(&small, blurry.as_deref().unwrap_or(&band));
    let direct: Vec<bool> = barrier.iter().map(|b| !b).collect();
    let direct_contrast = outline_contrast(&small, &direct).unwrap_or(0.0);
    let (subject, contrast) = [Some(barrier), Some(band.clone()), blurry]
        .into_iter()
        .flatten()
        .map(|seeds| label(&seeds))
        .chain(std::iter::once((direct, direct_contrast)))
        .max_by(|a, b| objectness(&a.0, a.1, sw, sh).total_cmp(&objectness(&b.0, b.1, sw, sh)))?;
    if contrast < MIN_OUTLINE_CONTRAST {
        return None;
    }
    // The seeds only start the background model: a subject that runs off the photo's edge
    // keeps its pixels there (the contour along the frame is dropped from the edges later).
    // What a cut without seeds adds is taken only inside the band, only where it joins the
    // subject and only straight out from where the subject meets the band, in its colour
    // there (a subject runs off the frame; the table beside a saucer that does does not):
    // elsewhere the seeds were right.
    let subject = match boundary.cut(&colours, &subject, None, None) {
        Some(free) => {
            let off_frame = runs_off_frame(&subject, &colours, sw, sh);
            let may_join: Vec<bool> = (0..subject.len())
                .map(|i| free[i] && band[i] && off_frame[i])
                .collect();
            grow_into(&subject, &may_join, sw as usize, sh as usize)
        }
        None => subject,
    };
    Some(at_source_size(image, &subject, (sw, sh)))
}

/// A photo's subject from its saliency map (0–1, the image's size): GrabCut at the working
/// size (the map shrunk to it), started from the map's subject (≥ 0.5), with the map as a prior on every pixel — the
/// price of calling a pixel background grows with its saliency, that of calling it subject
/// with its lack of it, [`SALIENCY_WEIGHT`] nats at the extremes — and pixels the map is sure
/// of (under [`SURE`] or over 1 − [`SURE`]) held. The colour model moves the boundary onto the
/// colour step the map only blurs (fur, hair, a perch's bars); the map keeps it from taking the
/// background that has the subject's colours. Thin parts are restored at twice the size as for
/// [`colour_model_mask`]. `None` when nothing stands out: an empty subject, or one whose
/// outline has under [`MIN_OUTLINE_CONTRAST`] of colour step across it (a gradient).
pub(super) fn saliency_refined(image: &RgbaImage, map: &SaliencyMap) -> Option<GrayImage> {
    let (w, h) = image.dimensions();
    let (sw, sh) = working_size(w, h, WORKING_SIDE);
    let saliency = image::imageops::resize(map, sw, sh, image::imageops::FilterType::Triangle);
    let small = image::imageops::resize(image, sw, sh, image::imageops::FilterType::Triangle);
    let colours: Vec<[f64; 3]> = small.pixels().map(|p| rgb(p.0)).collect();
    let boundary = BoundaryPrices::new(&colours, sw as usize, sh as usize);
    let eps: f64 = 1e-3;
    let scale = SALIENCY_WEIGHT / -(eps.ln());
    let prior: Vec<[f64; 2]> = saliency
        .as_raw()
        .iter()
        .map(|&s| {
            let s = f64::from(s).clamp(eps, 1.0 - eps);
            match s {
                s if s >= 1.0 - SURE => [1e9, 0.0],
                s if s <= SURE => [0.0, 1e9],
                // The price of calling it background, then of calling it subject.
                _ => [-(1.0 - s).ln() * scale, -s.ln() * scale],
            }
        })
        .collect();
    let start: Vec<bool> = saliency.as_raw().iter().map(|&s| s >= 0.5).collect();
    let subject = boundary.settle(&colours, start, None, Some(&prior));
    // The model finds "an object" even in a gradient; its outline there has no colour step.
    // A subject whose outline lies only along the frame has nothing to judge, and stands.
    if !subject.iter().any(|&s| s)
        || outline_contrast(&small, &subject).is_some_and(|c| c < MIN_OUTLINE_CONTRAST)
    {
        return None;
    }
    Some(at_source_size(image, &subject, (sw, sh)))
}

/// The working size's subject as a mask at the image's size, its thin parts restored first
/// ([`thin_parts_restored`]).
fn at_source_size(image: &RgbaImage, subject: &[bool], size: (u32, u32)) -> GrayImage {
    let (w, h) = image.dimensions();
    let (fine_size, fine) = thin_parts_restored(image, subject, size);
    let fine_mask = to_gray(&fine, fine_size.0 as usize);
    let mask = image::imageops::resize(&fine_mask, w, h, image::imageops::FilterType::Triangle);
    threshold(&mask, 127, ThresholdType::Binary)
}

/// The working size's longer side, px: GrabCut's colour models and cuts run there.
const WORKING_SIDE: u32 = 200;

/// The saliency prior's weight: nats at a map value of 0.001 or 0.999 (2, 4, 8 and 16 were
/// tried on the fixture photos: mean IoU 0.832, 0.834, 0.830, 0.825).
const SALIENCY_WEIGHT: f64 = 4.0;

/// Map values this close to 0 or 1 hold their pixel as background or subject.
const SURE: f64 = 0.02;

/// The working size's subject at twice that size, with the thin parts the working size could
/// not hold (a tripod's legs, a perch's bars: one or two pixels wide there): one more cut,
/// without seeds, at up to 400 pixels, of which only what is thin (gone after an opening of
/// 5 × 5 pixels), away from the border band and joined to the subject is added. Thick
/// additions are left out: at the working size the same colour models already judged them.
fn thin_parts_restored(
    image: &RgbaImage,
    subject: &[bool],
    (sw, sh): (u32, u32),
) -> ((u32, u32), Vec<bool>) {
    let (w, h) = image.dimensions();
    let (fw, fh) = working_size(w, h, 400);
    debug_assert_eq!(subject.len(), (sw * sh) as usize);
    let coarse: Vec<bool> = image::imageops::resize(
        &to_gray(subject, sw as usize),
        fw,
        fh,
        image::imageops::FilterType::Triangle,
    )
    .pixels()
    .map(|p| p.0[0] >= 128)
    .collect();
    let fine = image::imageops::resize(image, fw, fh, image::imageops::FilterType::Triangle);
    let colours: Vec<[f64; 3]> = fine.pixels().map(|p| rgb(p.0)).collect();
    let Some(free) =
        BoundaryPrices::new(&colours, fw as usize, fh as usize).cut(&colours, &coarse, None, None)
    else {
        return ((fw, fh), coarse);
    };
    let added: Vec<bool> = free.iter().zip(&coarse).map(|(f, c)| *f && !c).collect();
    let thick = imageproc::morphology::open(&to_gray(&added, fw as usize), Norm::LInf, 2);
    let band = border_band(fw, fh);
    let thin: Vec<bool> = (0..free.len())
        .map(|i| {
            let (x, y) = (i as u32 % fw, i as u32 / fw);
            free[i] && !band[i] && thick.get_pixel(x, y).0[0] == 0
        })
        .collect();
    (
        (fw, fh),
        grow_into(&coarse, &thin, fw as usize, fh as usize),
    )
}

/// `w × h` shrunk (never grown) to at most `long_side` px on its longer side, at least 8 px.
fn working_size(w: u32, h: u32, long_side: u32) -> (u32, u32) {
    let shrink = (w.max(h) as f64 / long_side as f64).max(1.0);
    (
        ((w as f64 / shrink) as u32).max(8),
        ((h as f64 / shrink) as u32).max(8),
    )
}

/// The border band's width (px) in a `w × h` image: [`BAND_SHARE`] of the shorter side.
fn band_width(w: u32, h: u32) -> u32 {
    ((w.min(h) as f64) * BAND_SHARE).ceil() as u32
}

/// The pixels of a band [`band_width`] wide around a `w × h` image.
fn border_band(w: u32, h: u32) -> Vec<bool> {
    let band = band_width(w, h);
    (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            x < band || y < band || x >= w - band || y >= h - band
        })
        .collect()
}

/// The pixels of the border band (see [`border_band`]) whose nearest pixel inside it is in
/// `subject` and of a like colour (within [`RUN_OFF_COLOUR`]): where a subject that meets the
/// band would run on to the frame. A saucer running off the photo's bottom goes on in its own
/// colour; the table above a cup's rim, which the free cut also took, does not.
fn runs_off_frame(subject: &[bool], colours: &[[f64; 3]], w: u32, h: u32) -> Vec<bool> {
    let band = band_width(w, h);
    let (x_in, y_in) = (band..w.saturating_sub(band), band..h.saturating_sub(band));
    (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            if x_in.is_empty() || y_in.is_empty() {
                return subject[i as usize];
            }
            let x = x.clamp(x_in.start, x_in.end - 1);
            let y = y.clamp(y_in.start, y_in.end - 1);
            let j = (y * w + x) as usize;
            subject[j] && colour_distance(colours[i as usize], colours[j]) < RUN_OFF_COLOUR
        })
        .collect()
}

/// How far (RGB distance, 0–255 a channel) a band pixel's colour may be from the subject's
/// where it meets the band, for the subject to run on through it.
const RUN_OFF_COLOUR: f64 = 50.0;

/// `subject` together with the pixels of `may_join` that it reaches through them
/// (4-connected).
fn grow_into(subject: &[bool], may_join: &[bool], width: usize, height: usize) -> Vec<bool> {
    let mut grown = subject.to_vec();
    let mut stack: Vec<usize> = (0..subject.len()).filter(|&i| subject[i]).collect();
    while let Some(i) = stack.pop() {
        for j in neighbours4(i, width, height) {
            if may_join[j] && !grown[j] {
                grown[j] = true;
                stack.push(j);
            }
        }
    }
    grown
}

/// The border band's width, share of the shorter side.
const BAND_SHARE: f64 = 0.06;
/// Most refits of GrabCut's colour models per seeding (it settles in 3–6).
const GRABCUT_ROUNDS: usize = 5;
/// GrabCut's weight of a boundary between two pixels of the same colour, against the data
/// terms' log-likelihoods (Rother et al.'s 50).
const BOUNDARY_WEIGHT: f64 = 50.0;

/// The price of a boundary between each pixel and its right and lower neighbours:
/// `BOUNDARY_WEIGHT · exp(−β ‖Δc‖²)`, β the inverse of twice the mean ‖Δc‖² (so the price
/// adapts to the image's contrast).
struct BoundaryPrices {
    width: usize,
    height: usize,
    right: Vec<f64>,
    down: Vec<f64>,
}

impl BoundaryPrices {
    fn new(colours: &[[f64; 3]], width: usize, height: usize) -> Self {
        let step = |i: usize, j: usize| colour_distance(colours[i], colours[j]).powi(2);
        let n = width * height;
        let pairs = |offset: usize, valid: &dyn Fn(usize) -> bool| -> Vec<Option<f64>> {
            (0..n)
                .map(|i| valid(i).then(|| step(i, i + offset)))
                .collect()
        };
        let right = pairs(1, &|i| i % width + 1 < width);
        let down = pairs(width, &|i| i + width < n);
        let all: Vec<f64> = right.iter().chain(&down).flatten().copied().collect();
        let mean = all.iter().sum::<f64>() / all.len().max(1) as f64;
        let beta = 1.0 / (2.0 * mean).max(1e-9);
        let price = |d: &Option<f64>| d.map_or(0.0, |d| BOUNDARY_WEIGHT * (-beta * d).exp());
        BoundaryPrices {
            width,
            height,
            right: right.iter().map(price).collect(),
            down: down.iter().map(price).collect(),
        }
    }

    /// GrabCut from `start`: [`Self::cut`] again and again until the labelling settles or
    /// [`GRABCUT_ROUNDS`] are spent (or a side empties: the last labelling stands).
    fn settle(
        &self,
        colours: &[[f64; 3]],
        start: Vec<bool>,
        fixed: Option<&[bool]>,
        prior: Option<&[[f64; 2]]>,
    ) -> Vec<bool> {
        let mut subject = start;
        for _ in 0..GRABCUT_ROUNDS {
            match self.cut(colours, &subject, fixed, prior) {
                Some(next) if next != subject => subject = next,
                _ => break,
            }
        }
        subject
    }

    /// One GrabCut step: colour models fitted to `subject` and the rest, then the minimum cut
    /// (the `fixed` pixels held as background; `prior`, per pixel, adds the price of calling
    /// it background and of calling it subject); `None` when either side is empty.
    fn cut(
        &self,
        colours: &[[f64; 3]],
        subject: &[bool],
        fixed: Option<&[bool]>,
        prior: Option<&[[f64; 2]]>,
    ) -> Option<Vec<bool>> {
        let side = |want: bool| -> Vec<[f64; 3]> {
            colours
                .iter()
                .zip(subject)
                .filter(|(_, s)| **s == want)
                .map(|(c, _)| *c)
                .collect()
        };
        let (inside, outside) = (Gmm::fit(&side(true))?, Gmm::fit(&side(false))?);
        // Source = subject: its link is the price of calling the pixel background; a held
        // pixel pays nothing to be background and all but infinitely to be subject.
        let held = |i: usize| fixed.is_some_and(|f| f[i]);
        let price = |model: &Gmm, if_held: f64, side: usize| -> Vec<f64> {
            (0..colours.len())
                .map(|i| {
                    if held(i) {
                        if_held
                    } else {
                        -model.log_density(colours[i]) + prior.map_or(0.0, |p| p[i][side])
                    }
                })
                .collect()
        };
        let (source, sink) = (price(&outside, 0.0, 0), price(&inside, 1e9, 1));
        Some(
            GridCut::new(
                self.width,
                self.height,
                &source,
                &sink,
                &self.right,
                &self.down,
            )
            .source_side(),
        )
    }
}

/// How much a labelling looks like one object in front of a background: the colour step
/// across its outline, less for every part of the image's border it covers (a background
/// runs off the frame; a subject mostly does not), for its distance from the centre, for
/// covering more than 60 % of the image, and for covering little of it (see
/// [`SIZE_EXPONENT`]).
fn objectness(subject: &[bool], contrast: f64, w: u32, h: u32) -> f64 {
    let (w, h) = (w as usize, h as usize);
    let on_border = (0..w * h)
        .filter(|&i| {
            let (x, y) = (i % w, i / w);
            x == 0 || y == 0 || x + 1 == w || y + 1 == h
        })
        .collect::<Vec<_>>();
    let touched =
        on_border.iter().filter(|&&i| subject[i]).count() as f64 / on_border.len().max(1) as f64;
    let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
    let half_diagonal = cx.hypot(cy);
    let (mut spread, mut area) = (0.0, 0usize);
    for i in (0..w * h).filter(|&i| subject[i]) {
        let (x, y) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
        spread += (x - cx).hypot(y - cy) / half_diagonal;
        area += 1;
    }
    if area == 0 {
        return 0.0;
    }
    let centred = 1.0 - spread / area as f64;
    let share = area as f64 / (w * h) as f64;
    let size = if share > 0.6 {
        (1.0 - share) / 0.4
    } else {
        (share / 0.6).powf(SIZE_EXPONENT)
    };
    contrast * (1.0 - touched) * centred * size
}

/// Below 60 % of the image, a labelling's objectness grows with this power of its share: a
/// small patch of strong contrast (a camera's lens, a bird's head) is a detail of the subject,
/// not the subject. Without it the choice flipped between the whole and such a patch when
/// the working size moved by 10 % (camera.png at 180 px, coffee.png at 220, eagle.png at
/// 240); with it each photo's mask keeps its IoU with the checked mask within 0.05 from 180 to
/// 240 px, but the eagle's (0.45 → 0.30 at 240, its perch's grass) and the camera's at 160.
const SIZE_EXPONENT: f64 = 0.25;

/// Background seeds by salience: the pixels an image's border reaches without crossing a
/// strong colour barrier. The minimum barrier distance of a pixel to the `sources` (the
/// border band, or its out-of-focus part) is the least, over paths to them, of the range
/// (max − min) of each colour channel along the path, summed over channels; it stays low
/// across a background's texture (grass, clouds) and jumps at an object's outline. Computed by
/// raster scans (Zhang et al.'s FastMBD), weighted by a mild centre prior, thresholded by
/// Otsu; the pixels under half the threshold are background.
fn background_by_barrier(small: &RgbaImage, sources: &[bool]) -> Vec<bool> {
    let (w, h) = (small.width() as usize, small.height() as usize);
    let n = w * h;
    let mut total = vec![0.0f64; n];
    for c in 0..3 {
        let v: Vec<f64> = small.pixels().map(|p| p.0[c] as f64).collect();
        let mut d: Vec<f64> = (0..n)
            .map(|i| if sources[i] { 0.0 } else { f64::INFINITY })
            .collect();
        let (mut hi, mut lo) = (v.clone(), v.clone());
        for pass in 0..4 {
            let forward = pass % 2 == 0;
            for k in 0..n {
                let i = if forward { k } else { n - 1 - k };
                let (x, y) = (i % w, i / w);
                let back: [Option<usize>; 2] = if forward {
                    [(x > 0).then(|| i - 1), (y > 0).then(|| i - w)]
                } else {
                    [(x + 1 < w).then(|| i + 1), (y + 1 < h).then(|| i + w)]
                };
                for j in back.into_iter().flatten() {
                    let (a, b) = (hi[j].max(v[i]), lo[j].min(v[i]));
                    if a - b < d[i] {
                        d[i] = a - b;
                        hi[i] = a;
                        lo[i] = b;
                    }
                }
            }
        }
        for (t, x) in total.iter_mut().zip(&d) {
            *t += if x.is_finite() { *x } else { 0.0 };
        }
    }
    let top = total.iter().copied().fold(0.0, f64::max).max(1e-9);
    let (cx, cy, spread) = (w as f64 / 2.0, h as f64 / 2.0, 0.5 * w.max(h) as f64);
    let salience = GrayImage::from_fn(w as u32, h as u32, |x, y| {
        let i = y as usize * w + x as usize;
        let r2 = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)) / (spread * spread);
        let prior = 0.6 + 0.4 * (-r2).exp();
        Luma([(255.0 * prior * total[i] / top).round() as u8])
    });
    let t = imageproc::contrast::otsu_level(&salience);
    salience.pixels().map(|p| p.0[0] < t / 2).collect()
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

/// Mean colour difference across the labelling's outline, away from the image frame (`None`
/// when none of its outline lies away from the frame).
fn outline_contrast(small: &RgbaImage, subject: &[bool]) -> Option<f64> {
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
    (count > 0).then(|| sum / count as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic photo: a sharp, textured subject on the left half running off the frame,
    /// a smooth blurred background on the right.
    fn focus_photo() -> RgbaImage {
        let mut rng = crate::generate::rng::Rng::new(3);
        RgbaImage::from_fn(200, 120, |x, _| {
            let v = if x < 100 {
                (90.0 + 80.0 * rng.uniform()) as u8
            } else {
                (200.0 + 0.1 * x as f64) as u8
            };
            image::Rgba([v, v, v, 255])
        })
    }

    /// A photo-like scene: a noisy two-tone background, a red disc, and a red pole 4 px wide
    /// (one pixel and a third at the working size) running from the disc towards the bottom.
    fn disc_on_a_pole() -> (RgbaImage, impl Fn(u32, u32) -> Option<bool>) {
        let mut rng = crate::generate::rng::Rng::new(8);
        let disc = |x: u32, y: u32| (x as f64 - 300.0).hypot(y as f64 - 170.0) < 100.0;
        let pole = |x: u32, y: u32| (298..302).contains(&x) && (270..370).contains(&y);
        let image = RgbaImage::from_fn(600, 400, |x, y| {
            let mut noise = || 30.0 * (rng.uniform() - 0.5);
            let c = if disc(x, y) || pole(x, y) {
                [190.0, 50.0, 40.0]
            } else if y < 250 {
                [120.0, 150.0, 200.0]
            } else {
                [110.0, 160.0, 90.0]
            };
            let [r, g, b] = c.map(|v: f64| (v + noise()).clamp(0.0, 255.0) as u8);
            image::Rgba([r, g, b, 255])
        });
        // What each pixel should be: subject, background, or (near an outline) either.
        let truth = move |x: u32, y: u32| {
            let near = (x as f64 - 300.0).hypot(y as f64 - 170.0);
            if (near - 100.0).abs() < 4.0
                || ((294..306).contains(&x) && (266..374).contains(&y) && !pole(x, y))
            {
                None
            } else {
                Some(disc(x, y) || pole(x, y))
            }
        };
        (image, truth)
    }

    #[test]
    fn grabcut_finds_the_subject_and_keeps_its_thin_parts() {
        let (image, truth) = disc_on_a_pole();
        let mask = colour_model_mask(&image).expect("a subject");
        let (mut wrong, mut judged, mut pole_kept, mut pole) = (0, 0, 0, 0);
        for (x, y, p) in mask.enumerate_pixels() {
            let on = p.0[0] > 0;
            if let Some(want) = truth(x, y) {
                judged += 1;
                wrong += usize::from(on != want);
            }
            if (298..302).contains(&x) && (280..360).contains(&y) {
                pole += 1;
                pole_kept += usize::from(on);
            }
        }
        assert!(
            wrong * 100 < judged,
            "{wrong} of {judged} pixels mislabelled"
        );
        assert!(
            pole_kept * 10 >= pole * 9,
            "pole {pole_kept} of {pole} pixels kept"
        );
    }

    #[test]
    fn only_thin_parts_are_restored_at_the_finer_size() {
        let (image, _) = disc_on_a_pole();
        // Red paint beside the disc, thick: 40 × 40 px joined to it.
        let mut image = image;
        for y in 150..190 {
            for x in 395..435 {
                image.put_pixel(x, y, image::Rgba([190, 50, 40, 255]));
            }
        }
        // The working size's subject: the disc alone (200 × 133 px, a third of the size).
        let (sw, sh) = (200, 133);
        let coarse: Vec<bool> = (0..sw * sh)
            .map(|i| {
                let (x, y) = ((i % sw) as f64 * 3.0 + 1.5, (i / sw) as f64 * 3.0 + 1.5);
                (x - 300.0).hypot(y - 170.0) < 100.0
            })
            .collect();
        let ((fw, fh), fine) = thin_parts_restored(&image, &coarse, (sw, sh));
        let at = |x: u32, y: u32| fine[(y * fh / 400 * fw + x * fw / 600) as usize];
        let pole = (280..360).filter(|&y| at(300, y)).count();
        assert!(pole >= 72, "{pole} of 80 rows of the pole restored");
        assert!(!at(420, 170), "the thick paint is not added");
        assert!(
            at(300, 170) && !at(100, 100),
            "the disc stays, the background stays out"
        );
    }

    #[test]
    fn a_small_patch_of_contrast_is_a_detail_not_the_subject() {
        // Two centred squares of equal outline contrast: 5 % and 40 % of the image.
        let (w, h) = (100u32, 100u32);
        let square = |half: f64| -> Vec<bool> {
            (0..w * h)
                .map(|i| {
                    let (x, y) = ((i % w) as f64 - 49.5, (i / w) as f64 - 49.5);
                    x.abs() < half && y.abs() < half
                })
                .collect()
        };
        let (patch, whole) = (square(11.2), square(31.6));
        assert!(objectness(&whole, 100.0, w, h) > objectness(&patch, 100.0, w, h));
        // Past 60 % of the image a labelling is more likely the background.
        let most = square(48.0);
        assert!(objectness(&whole, 100.0, w, h) > objectness(&most, 100.0, w, h));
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

    #[test]
    fn a_subject_runs_off_the_frame_only_in_its_own_colour() {
        // A red post meets the bottom band at x 20–29; below it the band is red at x 20–24 (the
        // post goes on) and blue at x 25–29 (a table the post stands on).
        let (w, h) = (50u32, 50u32);
        let band = band_width(w, h);
        let (red, blue) = ([200.0, 30.0, 30.0], [30.0, 30.0, 200.0]);
        let subject: Vec<bool> = (0..w * h)
            .map(|i| (20..30).contains(&(i % w)) && (10..h - band).contains(&(i / w)))
            .collect();
        let colours: Vec<[f64; 3]> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                if y >= h - band && (25..30).contains(&x) {
                    blue
                } else {
                    red
                }
            })
            .collect();
        let off = runs_off_frame(&subject, &colours, w, h);
        let at = |x: u32, y: u32| off[(y * w + x) as usize];
        assert!((20..25).all(|x| at(x, h - 1)), "the post runs on in red");
        assert!(
            (25..30).all(|x| !at(x, h - 1)),
            "the blue table is not the post"
        );
        assert!(
            !at(10, h - 1) && !at(40, h - 1),
            "beside the post nothing runs off"
        );
    }
}

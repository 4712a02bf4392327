//! Salient-object detection: which pixels of a photo belong to its main subject, by U²-Net
//! small (u2netp; Qin et al. 2020, Apache-2.0 weights; `models/u2netp/README.md` gives its
//! provenance and licences), run in pure Rust by tract-onnx on both cores. The model is
//! compiled into the binary, so `cargo install` users have it and nothing is downloaded;
//! `SLD_SALIENCY_MODEL` names another ONNX file with the same input and output (a missing or
//! corrupt one is an error naming it).
//!
//! Pre- and post-processing are the authors' (`u2net_test.py`) and rembg's: the RGB image
//! (alpha composited on white) resized to 320 × 320 without keeping the aspect, divided by its
//! largest value, normalised with ImageNet's mean and deviation; the fused output `d0` min–max
//! normalised and resized back to the image.
//!
//! One pass of the model takes about 1.2 s on two cores, so a second is spent only when the
//! first is unsure (see [`saliency`]): measured on the seven fixture photos in four variants
//! each (BENCHMARKS.md), the map's decisiveness — the mean of |2s − 1| — is 0.94–0.99 where the
//! model found its subject, 0.91–0.92 where it left a part out (the astronaut's helmet in
//! her mirror image) or half-saw the background (the eagle's A-frame), and 0.70–0.89 where it
//! hesitated between parts (the parrots and the flowers of their window) or saw only a detail
//! of a subject that fills the frame (the cat's eye in a close crop).

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use image::imageops::{FilterType, crop_imm, flip_horizontal};
use image::{ImageBuffer, Luma, RgbaImage};
use tract_onnx::prelude::*;

/// The model's input side, pixels.
pub const SIDE: usize = 320;

/// The u2netp ONNX file, compiled in.
const U2NETP: &[u8] = include_bytes!("../../../models/u2netp/u2netp.onnx");

/// ImageNet's per-channel mean and standard deviation, as the model was trained with.
const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
const STD: [f32; 3] = [0.229, 0.224, 0.225];

/// The environment variable that names another model file.
pub const MODEL_VARIABLE: &str = "SLD_SALIENCY_MODEL";

/// Below this decisiveness the map of one pass is averaged with the mirror image's. At 0.9
/// the astronaut's mirror image (0.916) kept one pass, which left her helmet out (IoU 0.69,
/// her line's recall 17.7 px); at 0.93 its two passes find it (0.89), and the eagle's two
/// variants at 0.92 take a second pass too (BENCHMARKS.md, fourteenth run).
const UNSURE: f32 = 0.93;
/// Below this, the model saw no object at all: it is shown the image inside a margin.
const LOST: f32 = 0.75;
/// The margin, a share of each side, filled by repeating the image's edge.
const MARGIN: f32 = 0.1;
/// A map whose subject covers more of the frame than this found the whole scene, not an
/// object in it (the parrots' window in a margin).
const WHOLE_SCENE: f32 = 0.9;

/// A map of how much each pixel belongs to the subject, 0–1, at the image's size.
pub type SaliencyMap = ImageBuffer<Luma<f32>, Vec<f32>>;

type Runnable = Arc<TypedRunnableModel>;

/// The model, optimised for a 1 × 3 × 320 × 320 input, built on first use (0.15 s).
fn model() -> Result<&'static Runnable, String> {
    static MODEL: OnceLock<Result<Runnable, String>> = OnceLock::new();
    MODEL
        .get_or_init(|| {
            let (bytes, name) = match std::env::var_os(MODEL_VARIABLE) {
                Some(path) => {
                    let path = PathBuf::from(path);
                    let bytes = std::fs::read(&path).map_err(|e| {
                        format!(
                            "{}: cannot read the saliency model ({MODEL_VARIABLE}): {e}",
                            path.display()
                        )
                    })?;
                    (bytes, path.display().to_string())
                }
                None => (U2NETP.to_vec(), "the built-in u2netp model".to_string()),
            };
            build(&bytes).map_err(|e| format!("{name}: not a usable saliency model: {e}"))
        })
        .as_ref()
        .map_err(Clone::clone)
}

fn build(bytes: &[u8]) -> TractResult<Runnable> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    tract_linalg::multithread::set_default_executor(
        tract_linalg::multithread::Executor::multithread(threads),
    );
    tract_onnx::onnx()
        .model_for_read(&mut std::io::Cursor::new(bytes))?
        .with_input_fact(0, f32::fact([1, 3, SIDE, SIDE]).into())?
        .into_optimized()?
        .into_runnable()
}

/// The model's input for `image`: 320 × 320 RGB (alpha over white), divided by its largest
/// value, normalised per channel; NCHW, row by row.
pub fn input(image: &RgbaImage) -> Vec<f32> {
    let on_white = RgbaImage::from_fn(image.width(), image.height(), |x, y| {
        image::Rgba(super::colour::over_white(image.get_pixel(x, y).0))
    });
    let rgb = image::DynamicImage::ImageRgba8(on_white).to_rgb32f();
    let small = image::imageops::resize(&rgb, SIDE as u32, SIDE as u32, FilterType::Triangle);
    let top = small
        .pixels()
        .flat_map(|p| p.0)
        .fold(0.0f32, f32::max)
        .max(1e-6);
    let mut data = vec![0.0f32; 3 * SIDE * SIDE];
    for (x, y, p) in small.enumerate_pixels() {
        for c in 0..3 {
            data[c * SIDE * SIDE + y as usize * SIDE + x as usize] =
                (p.0[c] / top - MEAN[c]) / STD[c];
        }
    }
    data
}

/// The model's raw output (`d0`, after its sigmoid) for an input made by [`input`]:
/// 320 × 320 values, row by row.
pub fn run(input: Vec<f32>) -> Result<Vec<f32>, String> {
    let model = model()?;
    let tensor: Tensor = tract_ndarray::Array4::from_shape_vec((1, 3, SIDE, SIDE), input)
        .map_err(|e| e.to_string())?
        .into();
    let outputs = model
        .run(tvec!(tensor.into()))
        .map_err(|e| format!("the saliency model failed: {e}"))?;
    let view = outputs[0]
        .to_plain_array_view::<f32>()
        .map_err(|e| format!("the saliency model's output: {e}"))?;
    if view.len() != SIDE * SIDE {
        return Err(format!(
            "the saliency model answered {} values, not {SIDE} × {SIDE}",
            view.len()
        ));
    }
    Ok(view.iter().copied().collect())
}

/// One pass: the map of `image`, min–max normalised as rembg does, at the image's size.
fn one_pass(image: &RgbaImage) -> Result<SaliencyMap, String> {
    let out = run(input(image))?;
    let (lo, hi) = out
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let span = (hi - lo).max(1e-6);
    let small = SaliencyMap::from_fn(SIDE as u32, SIDE as u32, |x, y| {
        Luma([(out[y as usize * SIDE + x as usize] - lo) / span])
    });
    let (w, h) = image.dimensions();
    Ok(image::imageops::resize(&small, w, h, FilterType::Triangle))
}

/// How sure a map is of every pixel: the mean of |2s − 1| (1 when every value is 0 or 1).
pub fn decisiveness(map: &SaliencyMap) -> f32 {
    map.pixels()
        .map(|p| (2.0 * p.0[0] - 1.0).abs())
        .sum::<f32>()
        / map.pixels().len().max(1) as f32
}

/// The share of the frame the map calls subject (≥ 0.5).
fn coverage(map: &SaliencyMap) -> f32 {
    map.pixels().filter(|p| p.0[0] >= 0.5).count() as f32 / map.pixels().len().max(1) as f32
}

/// One pass on `image` inside a margin of its own repeated edge, the margin cut off again:
/// a subject that fills the frame becomes an object the model can see whole.
fn with_margin(image: &RgbaImage) -> Result<SaliencyMap, String> {
    let (w, h) = image.dimensions();
    let (mx, my) = (
        (w as f32 * MARGIN).ceil() as u32,
        (h as f32 * MARGIN).ceil() as u32,
    );
    let framed = RgbaImage::from_fn(w + 2 * mx, h + 2 * my, |x, y| {
        let sx = (i64::from(x) - i64::from(mx)).clamp(0, i64::from(w) - 1) as u32;
        let sy = (i64::from(y) - i64::from(my)).clamp(0, i64::from(h) - 1) as u32;
        *image.get_pixel(sx, sy)
    });
    Ok(crop_imm(&one_pass(&framed)?, mx, my, w, h).to_image())
}

/// How much each pixel of `image` belongs to its salient subject (0–1), at the image's size.
/// One pass when the model is sure (decisiveness ≥ 0.93); when it is unsure, the mean of that
/// map and the mirror image's (the model is not mirror-symmetric, and its two guesses at a
/// scene of several candidates differ: the parrots' crop 0.47 → 0.90 IoU); when it saw no
/// object at all (< 0.75), the image inside a margin, if that map is surer and does not
/// take the whole scene (the cat's close crop: 0.07 → 0.93).
pub fn saliency(image: &RgbaImage) -> Result<SaliencyMap, String> {
    let first = one_pass(image)?;
    let sure = decisiveness(&first);
    if sure >= UNSURE {
        return Ok(first);
    }
    if sure >= LOST {
        let mirrored = flip_horizontal(&one_pass(&flip_horizontal(image))?);
        return Ok(SaliencyMap::from_fn(
            first.width(),
            first.height(),
            |x, y| Luma([(first.get_pixel(x, y).0[0] + mirrored.get_pixel(x, y).0[0]) / 2.0]),
        ));
    }
    let framed = with_margin(image)?;
    if decisiveness(&framed) > sure && coverage(&framed) < WHOLE_SCENE {
        Ok(framed)
    } else {
        Ok(first)
    }
}

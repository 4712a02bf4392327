//! Score distillation (`--features sds`) with a toy model built in Rust on tch: a denoiser that
//! "knows" a target image T predicts ε̂ = (x_t − α_t·T)/σ_t, so SDS must pull the rendered curve
//! toward T through the whole path (encode, noise, predict, guide, weight, back-propagate).
#![cfg(feature = "sds")]

use glam::DVec2;
use sld::curve::Urbs;
use sld::generate::field::Field;
use sld::generate::optimize::guidance::{PixelLoss, RasterGuidance};
use sld::generate::optimize::raster::SoftRaster;
use sld::generate::optimize::sds::{DiffusionModel, Sds, guided, sds_gradient};
use sld::generate::optimize::{OptimizeParams, optimize};
use std::ops::ControlFlow;
use tch::Tensor;

/// Stable Diffusion's "scaled linear" schedule: ᾱ_t for t in 0..1000.
fn schedule() -> Vec<f64> {
    let (b0, b1) = (0.00085f64.sqrt(), 0.012f64.sqrt());
    let mut a = 1.0;
    (0..1000)
        .map(|t| {
            let beta = (b0 + (b1 - b0) * t as f64 / 999.0).powi(2);
            a *= 1.0 - beta;
            a
        })
        .collect()
}

/// An encoder that averages 4 × 4 blocks (as a VAE downsamples); the conditional prediction
/// knows T's latents, the unconditional one predicts zero.
struct Toy {
    target: Tensor,
    alphas: Vec<f64>,
}

fn pool(image: &Tensor) -> Tensor {
    image.avg_pool2d([4, 4], [4, 4], [0, 0], false, true, None::<i64>)
}

impl DiffusionModel for Toy {
    fn encode(&self, image: &Tensor) -> Tensor {
        pool(image)
    }
    fn predict_noise(&self, x_t: &Tensor, t: i64) -> Tensor {
        let a = self.alphas[t as usize];
        let x = x_t.get(1);
        let cond = (&x - &self.target.get(0) * a.sqrt()) / (1.0 - a).sqrt();
        Tensor::stack(&[cond.zeros_like(), cond], 0)
    }
    fn alphas_cumprod(&self) -> &[f64] {
        &self.alphas
    }
}

const SIZE: usize = 64;

/// A ring of ink (radius in canvas px of a 512 canvas) as the model's image in [-1, 1].
fn ring(radius: f64) -> (Field, Tensor) {
    let mut ink = Field::new(SIZE, SIZE);
    let z = 512.0 / SIZE as f64;
    for y in 0..SIZE {
        for x in 0..SIZE {
            let p = DVec2::new((x as f64 + 0.5) * z, (y as f64 + 0.5) * z);
            let d = (p.distance(DVec2::splat(256.0)) - radius).abs();
            ink.data[y * SIZE + x] = (-(d * d) / (2.0 * 25.0 * 25.0)).exp();
        }
    }
    let data: Vec<f32> = ink.data.iter().map(|&d| (1.0 - 2.0 * d) as f32).collect();
    let t = Tensor::from_slice(&data)
        .view([1, 1, SIZE as i64, SIZE as i64])
        .repeat([1, 3, 1, 1]);
    (ink, t)
}

#[test]
fn the_gradient_matches_a_hand_computation() {
    let alphas = schedule();
    // Latents are given directly here: the target is in latent space.
    let target = Tensor::from_slice(&[0.5f32, -0.5, 0.25, 0.0]).view([1, 1, 2, 2]);
    let toy = Toy {
        target: target.shallow_clone(),
        alphas: alphas.clone(),
    };
    let sds = Sds::new(toy, 0.0, 7);
    let x = Tensor::from_slice(&[0.1f32, 0.2, -0.3, 0.4]).view([1, 1, 2, 2]);
    let eps = Tensor::from_slice(&[0.3f32, -1.2, 0.8, 0.05]).view([1, 1, 2, 2]);
    let t = 500;
    let g: Vec<f32> = Vec::try_from(sds.latent_gradient(&x, t, &eps).flatten(0, -1)).unwrap();
    // ε̂ − ε = α(x − T)/σ, times σ²: α σ (x − T).
    let a = alphas[t];
    let (xs, ts) = ([0.1, 0.2, -0.3, 0.4], [0.5, -0.5, 0.25, 0.0]);
    for i in 0..4 {
        let want = (a.sqrt() * (1.0 - a).sqrt() * (xs[i] - ts[i])).clamp(-1.0, 1.0);
        assert!(
            (f64::from(g[i]) - want).abs() < 1e-5,
            "{i}: {} vs {want}",
            g[i]
        );
    }
    // And the weighting and clamp alone.
    let big = sds_gradient(
        &Tensor::from_slice(&[10.0f32]),
        &Tensor::from_slice(&[0.0f32]),
        0.5,
    );
    assert_eq!(f64::try_from(big).unwrap(), 1.0);
}

#[test]
fn guidance_scale_zero_is_the_conditional_prediction() {
    let both = Tensor::from_slice(&[1.0f32, 2.0, 5.0, -3.0]).view([2, 2]);
    let g: Vec<f32> = Vec::try_from(guided(&both, 0.0)).unwrap();
    assert_eq!(g, vec![5.0, -3.0]);
    let g: Vec<f32> = Vec::try_from(guided(&both, 2.0)).unwrap();
    assert_eq!(g, vec![5.0 + 2.0 * 4.0, -3.0 + 2.0 * -5.0]);
}

#[test]
fn sds_pulls_the_curve_toward_what_the_model_knows() {
    let alphas = schedule();
    let (_, target) = ring(150.0);
    let toy = Toy {
        target: pool(&target),
        alphas,
    };
    let raster = SoftRaster {
        size: SIZE,
        canvas: 512.0,
        sigma: 1.0,
    };
    let mut guidance = RasterGuidance {
        raster,
        loss: Sds::new(toy, 0.0, 3),
        weight: 50.0,
        radius: 3.0,
    };
    // Start on a circle of radius 100 around the same centre.
    let points: Vec<DVec2> = (0..40)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / 40.0;
            DVec2::new(256.0 + 100.0 * a.cos(), 256.0 + 100.0 * a.sin())
        })
        .collect();
    let mut curve = Urbs::new(points).unwrap();
    let mean_radius = |c: &Urbs| {
        let s = c.sample(400);
        s.iter()
            .map(|p| p.distance(DVec2::splat(256.0)))
            .sum::<f64>()
            / s.len() as f64
    };
    let before = mean_radius(&curve);
    let params = OptimizeParams {
        steps: 300,
        samples: 800,
        repulsion: 0.0,
        shortening: 0.0,
        bending: 0.0,
        sparsity: 0.0,
        ..OptimizeParams::default()
    };
    let _ = optimize(&mut curve, &mut guidance, &params, |_, _| {
        ControlFlow::Continue(())
    });
    let after = mean_radius(&curve);
    assert!(
        (after - 150.0).abs() < 0.4 * (before - 150.0).abs(),
        "mean radius {before:.1} → {after:.1}, target 150"
    );
    // The term reports its mean |gradient|; the pixel gradient is finite.
    let (value, grad) = guidance.loss.loss(&Field::new(SIZE, SIZE), 0, 1);
    assert!(value.is_finite() && grad.data.iter().all(|v| v.is_finite()));
}

#[test]
fn a_missing_or_mismatched_model_is_a_clear_error() {
    use sld::generate::optimize::sds::TorchScriptModel;
    let dir = tempfile::tempdir().unwrap();
    let e = TorchScriptModel::load(dir.path(), "a cat")
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("prompt.txt: missing"), "{e}");
    std::fs::write(dir.path().join("prompt.txt"), "a dog\n").unwrap();
    let e = TorchScriptModel::load(dir.path(), "a cat")
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("\"a dog\", not \"a cat\""), "{e}");
    let e = TorchScriptModel::load(dir.path(), "a dog")
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("encoder.pt: missing"), "{e}");
    std::fs::write(dir.path().join("encoder.pt"), b"not torchscript").unwrap();
    for f in ["unet.pt", "embeddings.npy", "alphas_cumprod.npy"] {
        std::fs::write(dir.path().join(f), b"x").unwrap();
    }
    let e = TorchScriptModel::load(dir.path(), "a dog")
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("encoder.pt:"), "{e}");
    // The command line says the same and exits 1.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_sld"))
        .args(["generate", "fixtures/dolphin.png", "-o"])
        .arg(dir.path().join("d.sld.json"))
        .args(["--prompt", "a cat", "--sds-model"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not \"a cat\""));
    assert!(!dir.path().join("d.sld.json").exists());
}

#[test]
fn an_exported_model_directory_loads_and_runs() {
    use sld::generate::optimize::sds::TorchScriptModel;
    use tch::CModule;
    // TorchScript modules traced from Rust closures, in the layout export_sds.py writes.
    let dir = tempfile::tempdir().unwrap();
    let mut encode = |x: &[Tensor]| vec![pool(&x[0])];
    let encoder = CModule::create_by_tracing(
        "Encoder",
        "forward",
        &[Tensor::zeros([1, 3, 16, 16], tch::kind::FLOAT_CPU)],
        &mut encode,
    )
    .unwrap();
    encoder.save(dir.path().join("encoder.pt")).unwrap();
    // A "unet" that predicts x_t itself, whatever t and the context.
    let mut predict = |x: &[Tensor]| vec![&x[0] * 1.0 + x[2].mean(tch::Kind::Float) * 0.0];
    let inputs = [
        Tensor::zeros([2, 3, 4, 4], tch::kind::FLOAT_CPU),
        Tensor::from_slice(&[500i64, 500]),
        Tensor::zeros([2, 5, 8], tch::kind::FLOAT_CPU),
    ];
    let unet = CModule::create_by_tracing("Unet", "forward", &inputs, &mut predict).unwrap();
    unet.save(dir.path().join("unet.pt")).unwrap();
    Tensor::zeros([2, 5, 8], tch::kind::FLOAT_CPU)
        .write_npy(dir.path().join("embeddings.npy"))
        .unwrap();
    let alphas: Vec<f32> = schedule().iter().map(|&a| a as f32).collect();
    Tensor::from_slice(&alphas)
        .write_npy(dir.path().join("alphas_cumprod.npy"))
        .unwrap();
    std::fs::write(dir.path().join("prompt.txt"), "a ring\n").unwrap();
    let model = TorchScriptModel::load(dir.path(), "a ring").unwrap();
    let mut sds = Sds::new(model, 7.5, 1);
    let (ring_ink, _) = ring(150.0);
    let mut ink = Field::new(16, 16);
    for (i, v) in ink.data.iter_mut().enumerate() {
        *v = ring_ink.data[(i / 16) * 4 * SIZE + (i % 16) * 4];
    }
    let (value, grad) = sds.loss(&ink, 0, 1);
    assert!(value > 0.0 && value.is_finite());
    assert!(grad.data.iter().any(|&g| g != 0.0));
    assert!(grad.data.iter().all(|g| g.is_finite()));
}

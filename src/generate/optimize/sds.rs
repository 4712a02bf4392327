//! Score distillation sampling (SDS) from a diffusion model on libtorch (cargo feature `sds`),
//! as a [`PixelLoss`]: the rendered ink image is encoded, noised to a random time step, and
//! the model's classifier-free-guided noise prediction minus the injected noise, weighted by
//! σ² and clamped to ±1 as the reference code does, is back-propagated through the encoder to
//! the pixels.
//!
//! The model comes from files the user exports on their own machine
//! (`scripts/export_sds.py`), in a directory:
//! - `encoder.pt` — TorchScript: `forward(image: [B, 3, H, W] in [-1, 1]) -> latents`
//!   (differentiable; any resizing to the model's resolution happens inside);
//! - `unet.pt` — TorchScript: `forward(x_t: [B, C, h, w], t: [B] int64, context) -> ε̂`, with
//!   `context` the prompt embeddings, batch 0 unconditional and batch 1 conditional;
//! - `embeddings.npy` — float32 `[2, L, D]`: the unconditional and the prompt's embeddings;
//! - `alphas_cumprod.npy` — float32 `[1000]`: ᾱ_t of the model's noise schedule;
//! - `prompt.txt` — the prompt the embeddings were made for.
//!
//! Nothing is downloaded. Without a GPU a real model takes seconds per step.

use std::path::{Path, PathBuf};

use tch::nn::Module;
use tch::{CModule, Device, Kind, Tensor};

use crate::generate::field::Field;
use crate::generate::optimize::guidance::PixelLoss;
use crate::generate::rng::Rng;

/// The reference code's time-step range, of 1,000.
pub const T_RANGE: (usize, usize) = (20, 980);

/// What SDS needs of a model: a differentiable encoder and a noise predictor.
pub trait DiffusionModel {
    /// Latents of `image` ([B, 3, H, W], values in [-1, 1]); must keep the autograd graph.
    fn encode(&self, image: &Tensor) -> Tensor;
    /// Noise predictions for a batch of 2 (unconditional, conditional) at time step `t`.
    fn predict_noise(&self, x_t: &Tensor, t: i64) -> Tensor;
    /// ᾱ_t for t in 0..1000.
    fn alphas_cumprod(&self) -> &[f64];
}

/// Why a model directory cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SdsError {
    #[error("{path}: missing (export the model with scripts/export_sds.py)")]
    Missing { path: PathBuf },
    #[error("{path}: {message}")]
    Bad { path: PathBuf, message: String },
    #[error(
        "{dir}: the embeddings were made for the prompt {stored:?}, not {asked:?}; export \
         them again with --prompt"
    )]
    Prompt {
        dir: PathBuf,
        stored: String,
        asked: String,
    },
}

/// A TorchScript model exported by `scripts/export_sds.py`.
pub struct TorchScriptModel {
    encoder: CModule,
    unet: CModule,
    embeddings: Tensor,
    alphas: Vec<f64>,
}

impl TorchScriptModel {
    /// Loads `dir` on the CPU and checks that it was exported for `prompt`.
    pub fn load(dir: &Path, prompt: &str) -> Result<Self, SdsError> {
        let file = |name: &str| {
            let path = dir.join(name);
            if path.is_file() {
                Ok(path)
            } else {
                Err(SdsError::Missing { path })
            }
        };
        let bad = |path: &Path, e: tch::TchError| SdsError::Bad {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let prompt_path = file("prompt.txt")?;
        let stored = std::fs::read_to_string(&prompt_path)
            .map_err(|e| SdsError::Bad {
                path: prompt_path.clone(),
                message: e.to_string(),
            })?
            .trim()
            .to_string();
        if stored != prompt.trim() {
            return Err(SdsError::Prompt {
                dir: dir.to_path_buf(),
                stored,
                asked: prompt.to_string(),
            });
        }
        let (enc, unet, emb, sched) = (
            file("encoder.pt")?,
            file("unet.pt")?,
            file("embeddings.npy")?,
            file("alphas_cumprod.npy")?,
        );
        // The graph executor's optimized mode differentiates a traced graph with its own
        // symbolic autodiff, which returns a wrongly shaped gradient through diffusers'
        // `latent_dist.mean` (a `chunk` of the VAE's moments: "got [1, 4, 32, 32] but expected
        // [1, 8, 32, 32]", seen on the tiny pipeline of tests/sds_pipeline.rs); the plain
        // interpreter runs the ops eagerly with autograd's own, correct, backward.
        tch::jit::set_graph_executor_optimize(false);
        let encoder = CModule::load_on_device(&enc, Device::Cpu).map_err(|e| bad(&enc, e))?;
        let unet = CModule::load_on_device(&unet, Device::Cpu).map_err(|e| bad(&unet, e))?;
        let embeddings = Tensor::read_npy(&emb).map_err(|e| bad(&emb, e))?;
        if embeddings.dim() != 3 || embeddings.size()[0] != 2 {
            return Err(SdsError::Bad {
                path: emb,
                message: format!(
                    "expected [2, L, D] (unconditional, prompt), got {:?}",
                    embeddings.size()
                ),
            });
        }
        let schedule = Tensor::read_npy(&sched).map_err(|e| bad(&sched, e))?;
        let alphas: Vec<f64> = Vec::try_from(schedule.to_kind(Kind::Double).flatten(0, -1))
            .map_err(|e| bad(&sched, e))?;
        if alphas.len() != 1000 || alphas.iter().any(|a| !(0.0..=1.0).contains(a)) {
            return Err(SdsError::Bad {
                path: sched,
                message: format!(
                    "expected 1000 values of ᾱ_t in [0, 1], got {}",
                    alphas.len()
                ),
            });
        }
        Ok(TorchScriptModel {
            encoder,
            unet,
            embeddings,
            alphas,
        })
    }
}

impl DiffusionModel for TorchScriptModel {
    fn encode(&self, image: &Tensor) -> Tensor {
        self.encoder.forward(image)
    }

    fn predict_noise(&self, x_t: &Tensor, t: i64) -> Tensor {
        let t = Tensor::from_slice(&[t, t]);
        self.unet
            .forward_ts(&[x_t, &t, &self.embeddings])
            .expect("the exported unet takes (x_t, t, context)")
    }

    fn alphas_cumprod(&self) -> &[f64] {
        &self.alphas
    }
}

/// Classifier-free guidance: `ε_c + s · (ε_c − ε_u)`, so that `s = 0` is the conditional
/// prediction alone. `both` is the batch (unconditional, conditional).
pub fn guided(both: &Tensor, scale: f64) -> Tensor {
    let uncond = both.get(0);
    let cond = both.get(1);
    &cond + (&cond - &uncond) * scale
}

/// The SDS gradient on the latents: `w(t) · (ε̂ − ε)` with `w = σ_t² = 1 − ᾱ_t`, clamped to ±1.
pub fn sds_gradient(predicted: &Tensor, noise: &Tensor, alpha_bar: f64) -> Tensor {
    ((predicted - noise) * (1.0 - alpha_bar)).clamp(-1.0, 1.0)
}

/// The SDS term on the ink image.
pub struct Sds<M: DiffusionModel> {
    pub model: M,
    /// Classifier-free guidance scale.
    pub scale: f64,
    rng: Rng,
}

impl<M: DiffusionModel> Sds<M> {
    /// `seed` fixes the time steps and the noise (deterministic with `--seed`).
    pub fn new(model: M, scale: f64, seed: u64) -> Self {
        tch::manual_seed(seed as i64);
        Sds {
            model,
            scale,
            rng: Rng::new(seed ^ 0x5D5),
        }
    }

    /// The gradient with respect to the latents at time step `t`, with the noise `eps`, and
    /// the latents: one SDS evaluation without the backward pass (for tests).
    pub fn latent_gradient(&self, latents: &Tensor, t: usize, eps: &Tensor) -> Tensor {
        let a = self.model.alphas_cumprod()[t];
        let x_t = latents.detach() * a.sqrt() + eps * (1.0 - a).sqrt();
        let both = tch::no_grad(|| {
            self.model
                .predict_noise(&Tensor::cat(&[&x_t, &x_t], 0), t as i64)
        });
        sds_gradient(&guided(&both, self.scale).unsqueeze(0), eps, a)
    }
}

/// The ink field as the model's image: white paper, black ink, [-1, 1], 3 channels.
fn image_of(ink: &Field) -> Tensor {
    let data: Vec<f32> = ink
        .data
        .iter()
        .map(|&d| (1.0 - 2.0 * d.clamp(0.0, 1.0)) as f32)
        .collect();
    Tensor::from_slice(&data)
        .view([1, 1, ink.height as i64, ink.width as i64])
        .repeat([1, 3, 1, 1])
}

impl<M: DiffusionModel> PixelLoss for Sds<M> {
    fn name(&self) -> &'static str {
        "sds"
    }

    /// Returns the mean |gradient| as the reported value (SDS has no loss of its own) and
    /// `∂L/∂ink`.
    fn loss(&mut self, ink: &Field, _step: usize, _steps: usize) -> (f64, Field) {
        let image = image_of(ink).set_requires_grad(true);
        let latents = self.model.encode(&image);
        let t = T_RANGE.0 + self.rng.below(T_RANGE.1 - T_RANGE.0 + 1);
        let eps = latents.randn_like();
        let grad = self.latent_gradient(&latents, t, &eps);
        let value = f64::try_from(grad.abs().mean(Kind::Float)).unwrap_or(0.0);
        // The vector-Jacobian product through the encoder: d/dimage of Σ latents · grad.
        (&latents * grad.detach()).sum(Kind::Float).backward();
        // image = 1 − 2·ink on every channel: ∂L/∂ink = −2 Σ_c ∂L/∂image_c.
        let d_image = image
            .grad()
            .sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
            * -2.0;
        let data: Vec<f32> = Vec::try_from(d_image.flatten(0, -1)).unwrap_or_default();
        let mut out = Field::new(ink.width, ink.height);
        for (o, v) in out.data.iter_mut().zip(data) {
            *o = f64::from(v);
        }
        (value, out)
    }
}

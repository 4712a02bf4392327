//! The real SDS path end to end (`--features sds`): a Stable-Diffusion-1.x-shaped pipeline
//! built by diffusers and transformers from random weights (`scripts/random_sd_pipeline.py`),
//! exported by `scripts/export_sds.py`, loaded through tch and driven by `sld generate`.
//!
//! Needs a Python with torch, diffusers and transformers: `SLD_SDS_PYTHON` names it (CI's sds
//! job makes one with `.ci/sds-python`); without it these tests fail, they do not skip.
#![cfg(feature = "sds")]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use sld::generate::optimize::sds::{DiffusionModel, TorchScriptModel};
use tch::Tensor;

const PROMPT: &str = "a line drawing of a cat";

fn python() -> Command {
    let python = std::env::var("SLD_SDS_PYTHON").unwrap_or_else(|_| "python3".into());
    let mut command = Command::new(python);
    // The CI's LD_LIBRARY_PATH points at the CPU libtorch for tch, whose libtorch.so is an
    // empty stand-in; Python's torch must load its own libraries.
    command
        .env_remove("LD_LIBRARY_PATH")
        .env("HF_HUB_OFFLINE", "1");
    command
}

fn run(mut command: Command, what: &str) -> std::process::Output {
    let out = command
        .output()
        .unwrap_or_else(|e| panic!("{what}: cannot start: {e}"));
    assert!(
        out.status.success(),
        "{what} failed (set SLD_SDS_PYTHON to a Python with torch, diffusers and \
         transformers, e.g. `eval \"$(.ci/sds-python)\"`):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The pipeline (with diffusers' reference latents for fixtures/cat.png) and its export, made
/// once for all the tests of this file.
fn exported() -> &'static (tempfile::TempDir, PathBuf, PathBuf) {
    static DIRS: OnceLock<(tempfile::TempDir, PathBuf, PathBuf)> = OnceLock::new();
    DIRS.get_or_init(|| {
        let root = tempfile::tempdir().unwrap();
        let pipeline = root.path().join("tiny-sd");
        let model = root.path().join("model");
        let mut build = python();
        build
            .arg("scripts/random_sd_pipeline.py")
            .args([
                "--shape",
                "tiny",
                "--seed",
                "7",
                "--reference",
                "fixtures/cat.png",
            ])
            .arg("--out")
            .arg(&pipeline);
        run(build, "random_sd_pipeline.py");
        let mut export = python();
        export
            .arg("scripts/export_sds.py")
            .arg("--model")
            .arg(&pipeline)
            .args(["--prompt", PROMPT])
            .arg("--out")
            .arg(&model);
        run(export, "export_sds.py");
        (root, pipeline, model)
    })
}

fn read(path: &Path) -> Tensor {
    Tensor::read_npy(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn the_exported_encoder_matches_diffusers_vae_encode() {
    let (_, pipeline, model) = exported();
    let image = read(&pipeline.join("reference-image.npy"));
    let expected = read(&pipeline.join("reference-latents.npy"));
    let model = TorchScriptModel::load(model, PROMPT).unwrap();
    let latents = tch::no_grad(|| model.encode(&image));
    assert_eq!(latents.size(), expected.size());
    assert_eq!(latents.size(), vec![1, 4, 32, 32]);
    let diff = f64::try_from((&latents - &expected).abs().max()).unwrap();
    let scale = f64::try_from(expected.abs().max()).unwrap();
    assert!(
        scale > 1e-3,
        "the reference latents are not all zero: {scale}"
    );
    assert!(diff <= 1e-4, "largest difference {diff} > 1e-4");
}

/// Runs `sld generate` on the cat with the exported model; returns the drawing's bytes and
/// the stderr.
fn generate(dir: &Path, name: &str, weight: &str) -> (Vec<u8>, String) {
    let (_, _, model) = exported();
    let output = dir.join(name);
    let out = Command::new(env!("CARGO_BIN_EXE_sld"))
        .args(["generate", "fixtures/cat.png", "-o"])
        .arg(&output)
        .args(["--prompt", PROMPT, "--sds-model"])
        .arg(model)
        .args(["--steps", "20", "--seed", "5", "--sds-weight", weight])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "sld generate failed:\n{stderr}");
    (std::fs::read(&output).unwrap(), stderr)
}

/// The drawing's curve at 2,000 samples, source px.
fn curve(path: &Path) -> Vec<glam::DVec2> {
    sld::drawing::Drawing::read(path)
        .unwrap()
        .source_samples(2000)
}

/// The mean distance from each sample of `a` to the nearest sample of `b`.
fn mean_distance(a: &[glam::DVec2], b: &[glam::DVec2]) -> f64 {
    a.iter()
        .map(|p| {
            b.iter()
                .map(|q| p.distance(*q))
                .fold(f64::INFINITY, f64::min)
        })
        .sum::<f64>()
        / a.len() as f64
}

/// The run's mean gradient size of a guidance part, from the summary line.
fn pull(stderr: &str, part: &str) -> f64 {
    let line = stderr
        .lines()
        .find(|l| l.starts_with("guidance gradient per sample"))
        .unwrap_or_else(|| panic!("no gradient summary in:\n{stderr}"));
    let after = line
        .split(&format!("{part} "))
        .nth(1)
        .unwrap_or_else(|| panic!("no {part} in {line}"));
    after
        .split([' ', ','])
        .next()
        .unwrap()
        .parse()
        .unwrap_or_else(|e| panic!("{line}: {e}"))
}

#[test]
fn sld_generate_runs_on_the_exported_pipeline() {
    let dir = tempfile::tempdir().unwrap();
    let (first, stderr) = generate(dir.path(), "a.sld.json", "100");
    let (again, _) = generate(dir.path(), "b.sld.json", "100");
    assert!(first == again, "the same seed gave two different files");
    let sds = pull(&stderr, "sds");
    let edges = pull(&stderr, "edges");
    assert!(sds.is_finite() && sds > 0.0, "sds gradient {sds}");
    assert!(edges.is_finite() && edges > 0.0, "edge gradient {edges}");
    let with = curve(&dir.path().join("a.sld.json"));
    assert!(with.iter().all(|p| p.is_finite()));
    // The guidance moves the curve: the same run without its pull ends elsewhere. (Control
    // points cannot be compared one to one: the knot removal after the optimization keeps as
    // many as each curve needs.)
    let (_, stderr0) = generate(dir.path(), "c.sld.json", "0");
    assert_eq!(pull(&stderr0, "sds"), 0.0);
    let without = curve(&dir.path().join("c.sld.json"));
    let moved = 0.5 * (mean_distance(&with, &without) + mean_distance(&without, &with));
    eprintln!("SDS moved the curve {moved:.3} px on average");
    assert!(moved > 0.5, "SDS moved the curve {moved} px on average");
}

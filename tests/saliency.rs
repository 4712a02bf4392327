//! The salient-object model and the photo subject it gives: the model's output on a fixture
//! against onnxruntime's (stored by `scripts/saliency_reference.py`), a photo's subject
//! against its checked mask, the subject box's errors, and a photo drawn twice alike.

mod support;

use std::path::Path;
use std::process::Command;

use sld::generate::subject::saliency;
use sld::generate::subject::{Region, SubjectChoice, SubjectMethod, subject_mask};
use sld::grade::{grading_subject, mask_iou};

const SLD: &str = env!("CARGO_BIN_EXE_sld");

/// tract's run of the compiled-in u2netp on the coffee photo at 320 × 320 matches
/// onnxruntime's within 1e-3 everywhere (the reference is 16-bit, 1.5e-5 a level).
#[test]
fn the_model_matches_onnxruntime_on_a_fixture() {
    let input = image::open("fixtures/saliency/coffee-320.png")
        .unwrap()
        .to_rgba8();
    let reference = image::open("fixtures/saliency/coffee-320-d0.png")
        .unwrap()
        .to_luma16();
    assert_eq!(reference.dimensions(), (320, 320));
    let out = saliency::run(saliency::input(&input)).unwrap();
    let worst = out
        .iter()
        .zip(reference.pixels())
        .map(|(&a, b)| (f64::from(a) - f64::from(b.0[0]) / 65535.0).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-3, "largest difference from onnxruntime: {worst}");
    // Not a flat answer: the cup is subject, the corner is not.
    assert!(out[160 * 320 + 160] > 0.9 && out[5 * 320 + 5] < 0.1);
}

/// A photo (no alpha, no flat border) gets its subject from the model: the coffee cup's
/// within IoU 0.85 of the checked mask, the parrots' two birds both.
#[test]
fn a_photos_subject_is_its_salient_object() {
    for name in ["coffee", "parrots"] {
        let (image, truth) = grading_subject(Path::new(&format!("fixtures/{name}.png"))).unwrap();
        let (mask, method, photo) = subject_mask(&image, &SubjectChoice::Auto).unwrap();
        assert_eq!(method, SubjectMethod::Saliency);
        assert!(photo);
        let iou = mask_iou(&mask, &truth);
        assert!(iou >= 0.85, "{name}: IoU {iou:.3} with the checked mask");
    }
}

/// The mirror image's subject is the same subject: the astronaut's, helmet and all, within IoU
/// 0.85 of her checked mask mirrored. The model is not mirror-symmetric, and on her mirror
/// image its one pass left the helmet out (IoU 0.69) until a map that sure (decisiveness
/// 0.916) counted as unsure and took a second, mirrored pass.
#[test]
fn a_mirror_images_subject_is_the_same_subject() {
    let (image, truth) = grading_subject(Path::new("fixtures/astronaut.png")).unwrap();
    let image = image::imageops::flip_horizontal(&image);
    let truth = image::imageops::flip_horizontal(&truth);
    let (mask, method, _) = subject_mask(&image, &SubjectChoice::Auto).unwrap();
    assert_eq!(method, SubjectMethod::Saliency);
    let iou = mask_iou(&mask, &truth);
    assert!(
        iou >= 0.85,
        "the mirrored astronaut: IoU {iou:.3} with her mirrored mask"
    );
}

/// A box around one of the two parrots: the subject is that parrot, nothing outside the box.
#[test]
fn a_subject_box_picks_the_object_inside_it() {
    let (image, truth) = grading_subject(Path::new("fixtures/parrots.png")).unwrap();
    let (w, h) = image.dimensions();
    let region = Region {
        x: 0,
        y: h / 2,
        width: w * 3 / 4,
        height: h / 2,
    };
    let choice = SubjectChoice::Within {
        region,
        inner: Box::new(SubjectChoice::Auto),
    };
    let (mask, method, _) = subject_mask(&image, &choice).unwrap();
    assert_eq!(method, SubjectMethod::Saliency);
    let (mut inside, mut outside) = (0usize, 0usize);
    for (x, y, p) in mask.enumerate_pixels() {
        if p.0[0] >= 128 {
            if y >= region.y && x < region.width {
                inside += 1;
            } else {
                outside += 1;
            }
        }
    }
    assert_eq!(outside, 0, "subject pixels outside the box");
    // The lower parrot of the checked mask, within the box.
    let lower = image::GrayImage::from_fn(w, h, |x, y| {
        if y >= region.y && x < region.width {
            *truth.get_pixel(x, y)
        } else {
            image::Luma([0])
        }
    });
    let iou = mask_iou(&mask, &lower);
    assert!(iou > 0.75, "the boxed parrot: IoU {iou:.3} ({inside} px)");
}

/// `--subject-box` of no size, outside the image or malformed: a clear error naming the
/// option, a non-zero exit, and no drawing written.
#[test]
fn a_bad_subject_box_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.sld.json");
    // coffee.png is 600 × 400 (the message says so).
    for (b, says) in [
        ("10,10,0,50", "has no size"),
        ("500,300,200,50", "outside the 600 × 400 px image"),
        ("10,10,50", "expected four numbers"),
        ("a,b,c,d", "expected X,Y,W,H"),
    ] {
        let run = Command::new(SLD)
            .args(["generate", "fixtures/coffee.png", "--steps", "5", "-o"])
            .arg(&out)
            .arg(format!("--subject-box={b}"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{b}: succeeded");
        assert!(
            err.contains("subject-box") && err.contains(says),
            "{b}: {err}"
        );
        assert!(!out.exists(), "{b}: a drawing was written");
    }
}

/// A missing or corrupt model named by `SLD_SALIENCY_MODEL` is an error naming the file.
#[test]
fn a_missing_or_corrupt_model_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let corrupt = dir.path().join("corrupt.onnx");
    std::fs::write(&corrupt, b"not a model").unwrap();
    for (model, says) in [
        (
            dir.path().join("missing.onnx"),
            "cannot read the saliency model",
        ),
        (corrupt, "not a usable saliency model"),
    ] {
        let run = Command::new(SLD)
            .args(["generate", "fixtures/coffee.png", "--steps", "5", "-o"])
            .arg(dir.path().join("x.sld.json"))
            .env(saliency::MODEL_VARIABLE, &model)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success());
        assert!(
            err.contains(says) && err.contains(model.file_name().unwrap().to_str().unwrap()),
            "{err}"
        );
    }
}

/// The same photo and seed give the same file, byte for byte, and the box is recorded.
#[test]
fn a_photo_with_the_same_seed_is_the_same_file() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let out = dir.path().join(name);
        support::sld_stdout(&[
            "generate",
            "fixtures/jet.png",
            "--steps",
            "40",
            "--seed",
            "7",
            "--subject-box",
            "0,0,600,300",
            "-o",
            out.to_str().unwrap(),
        ]);
        std::fs::read_to_string(out).unwrap()
    };
    let (a, b) = (run("a.sld.json"), run("b.sld.json"));
    assert_eq!(a, b);
    let json: serde_json::Value = serde_json::from_str(&a).unwrap();
    assert_eq!(
        json["provenance"]["parameters"]["subject_box"],
        serde_json::json!([0, 0, 600, 300])
    );
    assert_eq!(json["provenance"]["parameters"]["subject"], "saliency");
}

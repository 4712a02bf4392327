//! Faces in photos (issue 25's portraits): sld's evaluation of the Haar cascades against
//! what OpenCV itself finds with the same cascades (`fixtures/faces/`, made once by
//! `scripts/haar_cascade.py --reference`), and what a face found in a subject does to the
//! fragments the route chooses from. Images are decoded from disk.

use std::path::Path;

use glam::DVec2;
use serde_json::Value;
use sld::generate::subject::SubjectChoice;
use sld::generate::subject::faces::{View, faces_seen};
use sld::generate::target::{FACE_EMPHASIS, Target};
use sld::grade::features::read_features;

/// Faces per image: its name and each box (x, y, width, height).
type FacesByImage = Vec<(String, Vec<[f64; 4]>)>;

/// OpenCV's faces per fixture photo and mirror image, for one cascade's file, and the
/// smallest side it looked for.
fn opencv_reference(cascade: &str) -> (FacesByImage, f64) {
    let text = std::fs::read_to_string("fixtures/faces/opencv-haar.json").unwrap();
    let v: Value = serde_json::from_str(&text).unwrap();
    let min_side = v["min_side"].as_f64().unwrap();
    let faces = v["cascades"][cascade]
        .as_object()
        .unwrap()
        .iter()
        .map(|(name, boxes)| {
            let boxes = boxes
                .as_array()
                .unwrap()
                .iter()
                .map(|b| {
                    let b: Vec<f64> = b
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|x| x.as_f64().unwrap())
                        .collect();
                    [b[0], b[1], b[2], b[3]]
                })
                .collect();
            (name.clone(), boxes)
        })
        .collect();
    (faces, min_side)
}

/// On each of the seven photos and their mirror images sld finds, with each cascade, the
/// faces OpenCV finds with it, each box within 8 % of its size (or 3 px; faces of 52–122 px:
/// a group's mean of hits one scale apart), and no other.
#[test]
fn sld_finds_the_faces_opencv_finds_with_the_same_cascades() {
    for (view, file, expected_total) in [
        (View::Frontal, "haarcascade_frontalface_alt2.xml", 6),
        (View::Profile, "haarcascade_profileface.xml", 3),
    ] {
        let (reference, min_side) = opencv_reference(file);
        assert_eq!(reference.len(), 14);
        let mut total = 0;
        for (name, expected) in reference {
            let file_name = name.trim_end_matches(" (mirrored)");
            let mut image = image::open(Path::new("fixtures").join(file_name))
                .unwrap()
                .to_rgba8();
            if file_name != name {
                image = image::imageops::flip_horizontal(&image);
            }
            let ours = faces_seen(view, &image, min_side).unwrap();
            assert_eq!(
                ours.len(),
                expected.len(),
                "{view:?} {name}: {ours:?} against {expected:?}"
            );
            for e in &expected {
                let matched = ours.iter().any(|f| {
                    let size = f.hi - f.lo;
                    [f.lo.x - e[0], f.lo.y - e[1], size.x - e[2], size.y - e[3]]
                        .iter()
                        .all(|d| d.abs() <= (0.08 * e[2]).max(3.0))
                });
                assert!(
                    matched,
                    "{view:?} {name}: OpenCV's face {e:?} not among {ours:?}"
                );
            }
            total += expected.len();
        }
        assert_eq!(total, expected_total, "{view:?}");
    }
}

/// The astronaut's face is found in her subject, its feature zone holds both her eyes and
/// her mouth (the hand-marked key features), and the fragments there, and only there, weigh
/// more; the face in the parrots' window lies outside the birds and counts for nothing, clip
/// art is not looked at, and the camera man's profile is found.
#[test]
fn a_face_in_the_subject_weighs_its_features_and_nothing_else() {
    let path = Path::new("fixtures/astronaut.png");
    let t = Target::from_file(path, &SubjectChoice::Auto).unwrap();
    assert_eq!(t.faces.len(), 1, "{:?}", t.faces);
    let zone = t.faces[0];
    let inside = |p: DVec2| zone.contains(p);
    for feature in read_features(path).unwrap().unwrap() {
        if feature.name == "neck ring" {
            continue;
        }
        for p in &feature.points {
            let c = t.frame.to_canvas(DVec2::from_array(*p));
            assert!(
                inside(c),
                "{} at {c} outside the zone {zone:?}",
                feature.name
            );
        }
    }
    let fragments = t.fragments();
    let emphasised: Vec<_> = fragments.iter().filter(|f| f.emphasis > 1.0).collect();
    assert!(
        emphasised.len() >= 5,
        "{} fragments in the face",
        emphasised.len()
    );
    for f in &fragments {
        let share = f.points.iter().filter(|p| inside(**p)).count() as f64 / f.points.len() as f64;
        let expected = if share >= 0.5 { FACE_EMPHASIS } else { 1.0 };
        assert_eq!(
            f.emphasis, expected,
            "a fragment {share:.2} inside the face"
        );
    }
    for other in ["fixtures/parrots.png", "fixtures/cat.png"] {
        let t = Target::from_file(Path::new(other), &SubjectChoice::Auto).unwrap();
        assert!(t.faces.is_empty(), "{other}: {:?}", t.faces);
        assert!(t.fragments().iter().all(|f| f.emphasis == 1.0));
    }
    // The camera man, his face in profile behind the camera, has one.
    let t = Target::from_file(Path::new("fixtures/camera.png"), &SubjectChoice::Auto).unwrap();
    assert_eq!(t.faces.len(), 1, "{:?}", t.faces);
}

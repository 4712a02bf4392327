//! What makes a subject recognisable is drawn at the default detail (issue 26): a face's
//! eyes and mouth inside its outline, every one of many separate parts, and a wheel's rim and
//! spokes along their centre lines rather than loops round the holes between them. Images
//! are written to disk and decoded, drawn by `generate`, and judged by the bench's own grader
//! (`sld::grade`): a feature is drawn when 60 % of it lies within 8 px (grading frame) of
//! the line.

use std::f64::consts::PI;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use glam::DVec2;
use image::{Rgba, RgbaImage};
use sld::generate::{self, GenerateParams, Source};
use sld::grade::Grader;
use sld::grade::features::Feature;

/// `image` written as `name` into a fresh temporary folder (the file lives as long as the
/// folder), and the bench's grader of the file read back.
fn on_disk(image: &RgbaImage, name: &str) -> (tempfile::TempDir, PathBuf, Grader) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    image.save(&path).unwrap();
    let grader = Grader::open(&path).unwrap();
    (dir, path, grader)
}

/// The default drawing of the image at `path`.
fn default_drawing(path: &Path) -> sld::drawing::Drawing {
    generate::generate(
        &Source::Image(path.to_path_buf()),
        &GenerateParams::default(),
        |_| ControlFlow::Continue(()),
    )
    .unwrap()
    .drawing
}

/// The default drawing of the image at `path`, as grading-frame points.
fn default_line(path: &Path, grader: &Grader) -> Vec<DVec2> {
    grader.frame_line(&default_drawing(path))
}

/// A circle's rim as a feature polyline (source px).
fn circle(name: &str, centre: DVec2, radius: f64) -> Feature {
    let points = (0..=48)
        .map(|k| {
            let a = 2.0 * PI * k as f64 / 48.0;
            (centre + radius * DVec2::from_angle(a)).to_array()
        })
        .collect();
    Feature {
        name: name.into(),
        points,
    }
}

const INK: Rgba<u8> = Rgba([40, 30, 20, 255]);

/// A face as clip art on a transparent background: a skin-coloured disc with a dark rim,
/// two dark dots for eyes and a dark arc for a mouth.
fn face() -> RgbaImage {
    let centre = DVec2::new(200.0, 200.0);
    RgbaImage::from_fn(400, 400, |x, y| {
        let p = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
        let r = p.distance(centre);
        let eye = EYES
            .iter()
            .any(|&e| p.distance(DVec2::from(e)) <= EYE_RADIUS);
        let to_mouth = p - DVec2::from(MOUTH_CENTRE);
        let angle = to_mouth.y.atan2(to_mouth.x).to_degrees();
        let mouth =
            (to_mouth.length() - MOUTH_RADIUS).abs() <= 2.5 && (30.0..=150.0).contains(&angle);
        if r > 150.0 {
            Rgba([0, 0, 0, 0])
        } else if r > 146.0 || eye || mouth {
            INK
        } else {
            Rgba([240, 200, 160, 255])
        }
    })
}
const EYES: [[f64; 2]; 2] = [[140.0, 160.0], [260.0, 160.0]];
const EYE_RADIUS: f64 = 10.0;
const MOUTH_CENTRE: [f64; 2] = [200.0, 210.0];
const MOUTH_RADIUS: f64 = 80.0;

#[test]
fn a_face_is_drawn_with_its_eyes_and_mouth() {
    let (_dir, path, grader) = on_disk(&face(), "face.png");
    let mouth = Feature {
        name: "mouth".into(),
        points: (30..=150)
            .step_by(5)
            .map(|d| {
                let a = (d as f64).to_radians();
                (DVec2::from(MOUTH_CENTRE) + MOUTH_RADIUS * DVec2::from_angle(a)).to_array()
            })
            .collect(),
    };
    let features = [
        circle("left eye", DVec2::from(EYES[0]), EYE_RADIUS),
        circle("right eye", DVec2::from(EYES[1]), EYE_RADIUS),
        mouth,
        circle("outline", DVec2::new(200.0, 200.0), 148.0),
    ];
    let line = default_line(&path, &grader);
    for f in grader.grade_features(&features, &line) {
        assert!(f.drawn(), "{} is {:.0} % drawn", f.name, 100.0 * f.share);
    }
}

/// A portrait photo is drawn with its face's features: the astronaut's eyes and mouth, as
/// hand-marked in `fixtures/features/astronaut.json` and graded against her checked mask.
/// The face found in her subject makes its fragments weigh more: without it the line passed
/// by the left eye and the mouth (just under 60 % and 38 % drawn).
#[test]
fn a_portraits_eyes_and_mouth_are_drawn() {
    let path = Path::new("fixtures/astronaut.png");
    let grader = Grader::open(path).unwrap();
    let face: Vec<Feature> = sld::grade::features::read_features(path)
        .unwrap()
        .unwrap()
        .into_iter()
        .filter(|f| f.name.contains("eye") || f.name == "mouth")
        .collect();
    assert_eq!(face.len(), 3);
    let line = default_line(path, &grader);
    for f in grader.grade_features(&face, &line) {
        assert!(f.drawn(), "{} is {:.0} % drawn", f.name, 100.0 * f.share);
    }
}

/// Twenty dots of equal size in rows, apart on a transparent background: each its own part.
fn dots() -> (RgbaImage, Vec<DVec2>) {
    let centres: Vec<DVec2> = (0..20)
        .map(|i| DVec2::new(50.0 + (i % 5) as f64 * 75.0, 50.0 + (i / 5) as f64 * 100.0))
        .collect();
    let image = RgbaImage::from_fn(400, 400, |x, y| {
        let p = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
        if centres.iter().any(|c| p.distance(*c) <= DOT_RADIUS) {
            Rgba([30, 60, 160, 255])
        } else {
            Rgba([0, 0, 0, 0])
        }
    });
    (image, centres)
}
const DOT_RADIUS: f64 = 15.0;

#[test]
fn twenty_separate_dots_are_all_visited() {
    let (image, centres) = dots();
    let (_dir, path, grader) = on_disk(&image, "dots.png");
    let features: Vec<Feature> = centres
        .iter()
        .enumerate()
        .map(|(i, &c)| circle(&format!("dot {i}"), c, DOT_RADIUS))
        .collect();
    let line = default_line(&path, &grader);
    let missed: Vec<String> = grader
        .grade_features(&features, &line)
        .into_iter()
        .filter(|f| !f.drawn())
        .map(|f| format!("{} ({:.0} %)", f.name, 100.0 * f.share))
        .collect();
    assert!(missed.is_empty(), "not drawn: {missed:?}");
}

/// A wheel as clip art: a dark rim, a hub and eight spokes, the holes between them
/// transparent.
fn wheel() -> RgbaImage {
    let centre = DVec2::new(200.0, 200.0);
    RgbaImage::from_fn(400, 400, |x, y| {
        let p = DVec2::new(x as f64 + 0.5, y as f64 + 0.5) - centre;
        let r = p.length();
        let rim = (r - RIM_RADIUS).abs() <= 4.0;
        let hub = r <= 14.0;
        let spoke = r < RIM_RADIUS
            && (0..SPOKES).any(|k| {
                let along = DVec2::from_angle(PI * k as f64 / SPOKES as f64);
                along.perp_dot(p).abs() <= 2.5
            });
        if rim || hub || spoke {
            INK
        } else {
            Rgba([0, 0, 0, 0])
        }
    })
}
const RIM_RADIUS: f64 = 150.0;
const SPOKES: usize = 4;

#[test]
fn a_wheel_is_drawn_with_its_rim_and_spokes_not_round_its_holes() {
    let (_dir, path, grader) = on_disk(&wheel(), "wheel.png");
    let centre = DVec2::new(200.0, 200.0);
    let spokes: Vec<Feature> = (0..2 * SPOKES)
        .map(|k| {
            let along = DVec2::from_angle(PI * k as f64 / SPOKES as f64);
            Feature {
                name: format!("spoke {k}"),
                points: vec![
                    (centre + 14.0 * along).to_array(),
                    (centre + (RIM_RADIUS - 4.0) * along).to_array(),
                ],
            }
        })
        .collect();
    let drawing = default_drawing(&path);
    let line = grader.frame_line(&drawing);
    let source = drawing.source_samples(sld::grade::SAMPLES_PER_SPAN * drawing.curve.spans() + 1);
    // The rim is drawn as a circle: 80 % of it near the line.
    let rim = &grader.grade_features(&[circle("rim", centre, RIM_RADIUS)], &line)[0];
    assert!(
        rim.share >= 0.8,
        "{:.0} % of the rim drawn",
        100.0 * rim.share
    );
    // Some spokes are drawn along their length.
    let drawn = grader
        .grade_features(&spokes, &line)
        .iter()
        .filter(|f| f.drawn())
        .count();
    assert!(drawn >= 2, "{drawn} spokes drawn");
    // And the line stays on the wheel: no loop round a hole between the spokes, which
    // would run inside the hole, away from the rim's and the spokes' centre lines.
    let off_structure = |p: DVec2| {
        let q = p - centre;
        let to_spoke = (0..SPOKES)
            .map(|k| {
                DVec2::from_angle(PI * k as f64 / SPOKES as f64)
                    .perp_dot(q)
                    .abs()
            })
            .fold(f64::INFINITY, f64::min);
        (q.length() - RIM_RADIUS)
            .abs()
            .min(to_spoke)
            .min((q.length() - 14.0).max(0.0))
    };
    let off = source.iter().filter(|&&p| off_structure(p) > 6.0).count();
    assert!(
        off as f64 <= 0.03 * source.len() as f64,
        "{off} of {} points more than 6 px off the rim, the spokes and the hub",
        source.len()
    );
}

/// A sign as clip art: a pale plate with a dark border and, on it, short dark strokes of a
/// letter's size — a T and three bars, each under the 40 px a fragment of the edge map needs
/// (as the fixture sign's T of "Toilette").
fn sign() -> RgbaImage {
    let ink = |x: u32, y: u32| {
        let t = (92..=114).contains(&x) && (118..=123).contains(&y)
            || (100..=105).contains(&x) && (118..=138).contains(&y);
        let bar = STROKE_XS
            .iter()
            .any(|&bx| (bx - 3..=bx + 2).contains(&x) && (116..=138).contains(&y));
        t || bar
    };
    RgbaImage::from_fn(400, 300, |x, y| {
        let plate = (20..380).contains(&x) && (40..260).contains(&y);
        let border = plate && !((24..376).contains(&x) && (44..256).contains(&y));
        if !plate {
            Rgba([0, 0, 0, 0])
        } else if border || ink(x, y) {
            INK
        } else {
            Rgba([240, 170, 170, 255])
        }
    })
}
const STROKE_XS: [u32; 3] = [180, 240, 300];

#[test]
fn a_letter_sized_stroke_of_ink_is_drawn() {
    let (_dir, path, grader) = on_disk(&sign(), "sign.png");
    let mut features = vec![Feature {
        name: "T".into(),
        points: vec![
            [92.0, 120.5],
            [114.0, 120.5],
            [103.0, 120.5],
            [103.0, 138.0],
        ],
    }];
    for (k, &x) in STROKE_XS.iter().enumerate() {
        features.push(Feature {
            name: format!("bar {k}"),
            points: vec![[x as f64, 116.0], [x as f64, 138.0]],
        });
    }
    let line = default_line(&path, &grader);
    for f in grader.grade_features(&features, &line) {
        assert!(f.drawn(), "{} is {:.0} % drawn", f.name, 100.0 * f.share);
    }
}

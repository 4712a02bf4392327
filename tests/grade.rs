//! The benchmark's grading (`sld bench generate`): measurements on lines whose answers are
//! known, the TSP-art baseline, the pass criteria, the grading subject's sources and errors,
//! and the contact sheet read back from disk.

mod support;

use std::path::Path;

use glam::DVec2;
use image::{Rgba, RgbaImage};
use sld::drawing::sheet::{self, Tile};
use sld::grade::features::{Feature, FeatureGrade, features_path, read_features};
use sld::grade::{Grade, GradeError, Grader, failures, mask_iou, mask_path};
use support::sld_stdout;

/// A black disc of radius 100 at (150, 150) on a transparent 300 × 300 image.
fn disc() -> RgbaImage {
    RgbaImage::from_fn(300, 300, |x, y| {
        let d = (x as f64 + 0.5 - 150.0).hypot(y as f64 + 0.5 - 150.0);
        if d < 100.0 {
            Rgba([0, 0, 0, 255])
        } else {
            Rgba([0, 0, 0, 0])
        }
    })
}

fn circle(g: &Grader, r: f64) -> Vec<DVec2> {
    (0..=720)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 720.0;
            g.to_frame(DVec2::new(150.0, 150.0) + r * DVec2::from_angle(a))
        })
        .collect()
}

fn grader() -> Grader {
    let image = disc();
    let mask = image::GrayImage::from_fn(300, 300, |x, y| {
        image::Luma([if image.get_pixel(x, y).0[3] > 0 {
            255
        } else {
            0
        }])
    });
    Grader::new(image, &mask).unwrap()
}

#[test]
fn the_subjects_outline_grades_as_precise_complete_and_smooth() {
    let g = grader();
    // The frame: the disc's box plus 5 %, 512 px on the long side.
    assert_eq!((g.width, g.height), (512, 512));
    let outline = g.grade(&circle(&g, 99.5));
    assert!(outline.precision_px < 1.0, "{outline:?}");
    assert!(outline.recall_px < 1.0, "{outline:?}");
    assert!(
        outline.outside < 0.01 && outline.overdraw < 0.01,
        "{outline:?}"
    );
    // One turn of 2π over the circle's length.
    let want = std::f64::consts::TAU / outline.length_diagonals;
    assert!(
        (outline.turning_per_diagonal - want).abs() < 0.05 * want,
        "{outline:?}"
    );
    // A circle well inside misses the outline by its offset; one well outside is outside.
    let inner = g.grade(&circle(&g, 60.0));
    let zoom = 512.0 / 220.0;
    assert!((inner.precision_px - 40.0 * zoom).abs() < 3.0, "{inner:?}");
    assert!(inner.recall_px > 30.0 * zoom, "{inner:?}");
    let outer = g.grade(&circle(&g, 110.0));
    assert!(outer.outside > 0.99, "{outer:?}");
}

#[test]
fn tsp_art_tours_its_stipples_inside_the_subject() {
    let g = grader();
    let tour = g.tsp_art(1);
    assert_eq!(tour.len(), 1000);
    let grade = g.grade(&tour);
    // 1,000 evenly spread points over a disc of radius 233 px: about 1.07 √(N·A) long.
    let area = std::f64::consts::PI * (100.0f64 * 512.0 / 220.0).powi(2);
    let expected = 1.07 * (1000.0 * area).sqrt() / g.diagonal();
    assert!(
        (grade.length_diagonals - expected).abs() < 0.25 * expected,
        "{} vs {expected}",
        grade.length_diagonals
    );
    assert!(grade.outside < 0.01, "{grade:?}");
    // The same seed, the same tour.
    assert_eq!(tour, g.tsp_art(1));
}

#[test]
fn each_criterion_fails_on_its_own() {
    let tsp = Grade {
        precision_px: 4.0,
        recall_px: 2.0,
        length_diagonals: 10.0,
        overdraw: 0.0,
        outside: 0.0,
        turning_per_diagonal: 50.0,
        required_parts: 1,
        parts_outline_diagonals: 2.0,
    };
    let good = Grade {
        precision_px: 1.0,
        recall_px: 5.0,
        length_diagonals: 4.0,
        overdraw: 0.01,
        outside: 0.01,
        turning_per_diagonal: 20.0,
        required_parts: 1,
        parts_outline_diagonals: 2.0,
    };
    assert!(failures(&good, &tsp, &[]).is_empty());
    type Spoil = fn(&mut Grade);
    let cases: [(&str, Spoil); 6] = [
        ("precision", |g| g.precision_px = 4.5),
        ("recall", |g| g.recall_px = 8.5),
        ("length", |g| g.length_diagonals = 5.5),
        ("overdraw", |g| g.overdraw = 0.04),
        ("outside", |g| g.outside = 0.06),
        ("turning", |g| g.turning_per_diagonal = 36.0),
    ];
    for (name, spoil) in cases {
        let mut bad = good;
        spoil(&mut bad);
        assert_eq!(failures(&bad, &tsp, &[]), vec![name]);
    }
}

/// A feature on the disc of [`grader`]: an arc of the outline (source px), from `from` to
/// `to` radians.
fn arc(name: &str, r: f64, from: f64, to: f64) -> Feature {
    Feature {
        name: name.into(),
        points: (0..=40)
            .map(|k| {
                let a = from + (to - from) * k as f64 / 40.0;
                [150.0 + r * a.cos(), 150.0 + r * a.sin()]
            })
            .collect(),
    }
}

#[test]
fn a_key_feature_is_drawn_when_most_of_it_lies_near_the_line() {
    let g = grader();
    let half = std::f64::consts::PI;
    // The outline drawn only on its upper half (y < 150 in the source).
    let line: Vec<DVec2> = circle(&g, 99.5)
        .into_iter()
        .filter(|p| p.y < 256.0)
        .collect();
    let features = [
        arc("upper arc", 99.5, -0.9 * half, -0.1 * half),
        arc("lower arc", 99.5, 0.1 * half, 0.9 * half),
        // Two thirds on the drawn half, one third on the other: 67 % ≥ 60 %.
        arc("mostly upper", 99.5, -half, 0.5 * half),
        // 3 source px inside the outline: 7 frame px at this zoom, within 8.
        arc("beside the line", 96.5, -0.9 * half, -0.1 * half),
        // 6 source px inside: 14 frame px, not drawn.
        arc("too far", 93.5, -0.9 * half, -0.1 * half),
    ];
    let grades = g.grade_features(&features, &line);
    let drawn: Vec<bool> = grades.iter().map(FeatureGrade::drawn).collect();
    assert_eq!(drawn, [true, false, true, true, false], "{grades:?}");
    assert!(
        grades[0].share > 0.95 && grades[1].share < 0.05,
        "{grades:?}"
    );
    // A missed feature fails the verdict on its own.
    let ok = g.grade(&circle(&g, 99.5));
    assert!(failures(&ok, &ok, &grades[..1]).is_empty());
    assert_eq!(failures(&ok, &ok, &grades), vec!["features"]);
}

#[test]
fn key_features_are_read_from_beside_the_image_and_bad_ones_named() {
    let dir = tempfile::tempdir().unwrap();
    let image = dir.path().join("disc.png");
    assert_eq!(read_features(&image).unwrap(), None);
    let path = features_path(&image);
    assert_eq!(path, dir.path().join("features").join("disc.json"));
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(
        &path,
        r#"{"image":"disc.png","features":[{"name":"rim","points":[[1,2],[3,4]]}]}"#,
    )
    .unwrap();
    let read = read_features(&image).unwrap().unwrap();
    assert_eq!(read[0].name, "rim");
    assert_eq!(read[0].points, vec![[1.0, 2.0], [3.0, 4.0]]);
    for (text, says) in [
        (
            r#"{"image":"disc.png","features":[{"name":"dot","points":[[1,2]]}]}"#,
            "two points",
        ),
        (r#"{"image":"disc.png","feature":[]}"#, "unknown field"),
        ("not json", "expected"),
    ] {
        std::fs::write(&path, text).unwrap();
        let e = read_features(&image).unwrap_err().to_string();
        assert!(e.contains("disc.json") && e.contains(says), "{e}");
    }
}

/// Every bench image has 2–5 key features, each on the image and marked where the image
/// shows it: at least the share a drawing must cover lies within the drawn distance of the
/// grading's salient edges, so a line that traced the image's edges would draw it (a top tube
/// marked in the air above the real one, or a tail down its middle, 10 px from either side,
/// would fail every drawing however well it followed the image).
#[test]
fn every_fixture_has_its_key_features_on_the_image() {
    use sld::generate::imageops::distance_field;
    use sld::geom::resample;
    use sld::grade::features::{DRAWN_SHARE, NEAR_PX};
    let mut images = 0;
    for entry in std::fs::read_dir("fixtures").unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "png") {
            continue;
        }
        images += 1;
        let features = read_features(&path)
            .unwrap()
            .unwrap_or_else(|| panic!("{} has no key features", path.display()));
        assert!((2..=5).contains(&features.len()), "{}", path.display());
        let (w, h) = image::image_dimensions(&path).unwrap();
        for f in &features {
            for &[x, y] in &f.points {
                assert!(
                    (0.0..=w as f64).contains(&x) && (0.0..=h as f64).contains(&y),
                    "{}: {} leaves the image",
                    path.display(),
                    f.name
                );
            }
        }
        let grader = Grader::open(&path).unwrap();
        let to_edge = distance_field(&grader.edges, grader.width);
        for f in &features {
            let samples = resample(&grader.feature_in_frame(f), 1.0);
            let near = samples.iter().filter(|&&p| to_edge.sample(p) <= NEAR_PX);
            let share = near.count() as f64 / samples.len() as f64;
            assert!(
                share >= DRAWN_SHARE,
                "{}: only {:.0} % of {} lies along the image's edges",
                path.display(),
                100.0 * share,
                f.name
            );
        }
    }
    assert_eq!(images, 22);
}

/// A line drawn by hand round each of the 36 hearts of `hearts.png`, in order round the
/// ring, each outline a radial trace from its centre 1.5 px inside its rim (the hearts are
/// star-shaped about it; neighbours nearly touch), entered where it comes nearest the last,
/// joined by straight bridges: what the amended bars must pass, and the old ones did not.
#[test]
fn a_hand_made_line_of_the_hearts_passes_the_bars_for_many_parts() {
    use sld::generate::imageops::components;
    let g = Grader::open(Path::new("fixtures/hearts.png")).unwrap();
    let (labels, sizes) = components(&g.subject, g.width);
    let parts: Vec<u32> = sizes.keys().copied().collect();
    assert_eq!(parts.len(), 36);
    let centre = DVec2::new(g.width as f64, g.height as f64) / 2.0;
    let mut loops: Vec<(f64, Vec<DVec2>)> = parts
        .iter()
        .map(|&l| {
            let pixels: Vec<DVec2> = (0..labels.len())
                .filter(|&i| labels[i] == l)
                .map(|i| DVec2::new((i % g.width) as f64 + 0.5, (i / g.width) as f64 + 0.5))
                .collect();
            let c = pixels.iter().copied().sum::<DVec2>() / pixels.len() as f64;
            // The farthest pixel in each of 32 directions, 1.5 px in: the outline.
            let mut far = [0.0f64; 32];
            for p in &pixels {
                let d = *p - c;
                let k = ((d.y.atan2(d.x) / std::f64::consts::TAU * 32.0).round() as i64)
                    .rem_euclid(32) as usize;
                far[k] = far[k].max(d.length() - 1.5);
            }
            // Smoothed as a hand would, a quarter of each neighbour.
            let outline: Vec<DVec2> = (0..32)
                .map(|k| {
                    let a = k as f64 / 32.0 * std::f64::consts::TAU;
                    let r = 0.5 * far[k] + 0.25 * (far[(k + 31) % 32] + far[(k + 1) % 32]);
                    c + DVec2::new(a.cos(), a.sin()) * r
                })
                .collect();
            let round = (c - centre).y.atan2((c - centre).x);
            (round, outline)
        })
        .collect();
    loops.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut line: Vec<DVec2> = Vec::new();
    for (_, outline) in loops {
        let from = line.last().copied().unwrap_or(outline[0]);
        let enter = (0..outline.len())
            .min_by(|&a, &b| {
                outline[a]
                    .distance(from)
                    .total_cmp(&outline[b].distance(from))
            })
            .unwrap();
        line.extend((0..=outline.len()).map(|k| outline[(enter + k) % outline.len()]));
    }
    let tsp = g.grade(&g.tsp_art(1));
    let d = g.grade(&line);
    assert_eq!(d.required_parts, 36);
    assert!(failures(&d, &tsp, &[]).is_empty(), "{d:?} against {tsp:?}");
    // By the bars of one part, 36 outlines turn too much.
    let one_part = Grade {
        required_parts: 1,
        ..d
    };
    assert!(failures(&one_part, &tsp, &[]).contains(&"turning"), "{d:?}");
}

/// A disc of radius 60 at (150, 120) with a bar 8 px wide hanging 100 px below it (a leg),
/// black on a transparent 300 × 300 image, and its grader.
fn disc_with_leg() -> Grader {
    let image = RgbaImage::from_fn(300, 300, |x, y| {
        let (x, y) = (x as f64 + 0.5, y as f64 + 0.5);
        let disc = (x - 150.0).hypot(y - 120.0) < 60.0;
        let leg = (x - 150.0).abs() < 4.0 && (120.0..280.0).contains(&y);
        Rgba([0, 0, 0, if disc || leg { 255 } else { 0 }])
    });
    let mask = image::GrayImage::from_fn(300, 300, |x, y| {
        image::Luma([if image.get_pixel(x, y).0[3] > 0 {
            255
        } else {
            0
        }])
    });
    Grader::new(image, &mask).unwrap()
}

/// Down the leg `offset` source px to its left, round its end and back up its right, the turn
/// touching the leg's end: what a machine of that smallest radius makes round a part
/// narrower than twice it.
fn round_the_leg(g: &Grader, offset: f64) -> Vec<DVec2> {
    let bottom = 280.0 - offset;
    let side = |x: f64, k: usize| DVec2::new(x, 180.0 + k as f64 * (bottom - 180.0) / 60.0);
    let mut line: Vec<DVec2> = (0..=60).map(|k| side(150.0 - offset, k)).collect();
    line.extend((1..60).map(|k| {
        let a = std::f64::consts::PI * (1.0 - k as f64 / 60.0);
        DVec2::new(150.0, bottom) + offset * DVec2::new(a.cos(), a.sin())
    }));
    line.extend((0..=60).rev().map(|k| side(150.0 + offset, k)));
    line.into_iter().map(|p| g.to_frame(p)).collect()
}

#[test]
fn a_drawing_made_for_a_machine_is_graded_against_what_it_can_make() {
    let plain = disc_with_leg();
    let zoom = plain.to_frame(DVec2::new(1.0, 0.0)).x - plain.to_frame(DVec2::ZERO).x;
    // A machine whose smallest radius is 10 source px goes round the 8-px leg 9 px from its
    // centre line, 5 px beside it.
    let machine = plain.clone().made_for(10.0 * zoom);
    let line = round_the_leg(&plain, 9.0);
    let leg = Feature {
        name: "leg".into(),
        points: vec![[150.0, 190.0], [150.0, 270.0]],
    };
    let (as_drawn, as_made) = (plain.grade(&line), machine.grade(&line));
    assert!(as_drawn.outside > 0.9, "{as_drawn:?}");
    assert!(as_made.outside < 0.02, "{as_made:?}");
    assert!(
        as_made.precision_px < 0.5 * as_drawn.precision_px,
        "{as_made:?} against {as_drawn:?}"
    );
    // Recall is the subject's, machine or not: the line misses the disc's outline either way.
    assert!((as_made.recall_px - as_drawn.recall_px).abs() < 1e-9);
    assert!(!plain.grade_features(std::slice::from_ref(&leg), &line)[0].drawn());
    assert!(machine.grade_features(std::slice::from_ref(&leg), &line)[0].drawn());
    // Beyond the machine's reach the line is still outside: 2.5 radii off the leg.
    let wide = machine.grade(&round_the_leg(&plain, 25.0));
    assert!(wide.outside > 0.5, "{wide:?}");
    // A machine that follows any curve (a laser, a pen) grades as the plain grader.
    let laser = plain.clone().made_for(0.0).grade(&line);
    assert_eq!(laser.outside, as_drawn.outside);
    assert_eq!(laser.precision_px, as_drawn.precision_px);
}

#[test]
fn images_without_alpha_are_graded_against_the_mask_beside_them() {
    assert_eq!(
        mask_path(Path::new("fixtures/horse.png")),
        Path::new("fixtures/masks/horse.png")
    );
    let g = Grader::open(Path::new("fixtures/horse.png")).unwrap();
    assert!(g.subject.iter().filter(|&&s| s).count() > 10_000);
    let dir = tempfile::tempdir().unwrap();
    let opaque = dir.path().join("flat.png");
    RgbaImage::from_pixel(40, 30, Rgba([200, 100, 50, 255]))
        .save(&opaque)
        .unwrap();
    match Grader::open(&opaque) {
        Err(e @ GradeError::NoMask { .. }) => assert!(e.to_string().contains("masks/flat.png")),
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("graded without a subject"),
    }
    std::fs::create_dir(dir.path().join("masks")).unwrap();
    image::GrayImage::new(10, 10)
        .save(dir.path().join("masks/flat.png"))
        .unwrap();
    assert!(matches!(
        Grader::open(&opaque),
        Err(GradeError::MaskSize { .. })
    ));
}

#[test]
fn the_contact_sheet_is_written_and_reads_back() {
    let g = grader();
    let tiles: Vec<Tile> = ["one", "two", "three"]
        .into_iter()
        .enumerate()
        .map(|(k, name)| Tile {
            background: g.frame_image(),
            marks: Some(g.edge_image(&circle(&g, 99.5), [80, 160, 255, 110], [255, 0, 0, 255])),
            lines: vec![(circle(&g, 60.0 + 10.0 * k as f64), tiny_skia::Color::BLACK)],
            title: format!("{name} PASS"),
            detail: "prec 1.0".into(),
            pass: k != 1,
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sheet.png");
    sheet::write_png(&tiles, 200, 2, &path).unwrap();
    let img = image::open(&path).unwrap().to_rgba8();
    // Two columns, two rows of a 200 px tile and its 40 px caption.
    assert_eq!(img.dimensions(), (400, 480));
    // The second tile's title is red, the first's green.
    let reddish = |x0: u32, y0: u32| {
        (x0..x0 + 150).any(|x| {
            (y0..y0 + 20).any(|y| {
                let [r, g, _, _] = img.get_pixel(x, y).0;
                r > 150 && g < 80
            })
        })
    };
    assert!(reddish(200, 0) && !reddish(0, 0));
}

#[test]
fn the_sheets_edges_show_which_the_line_misses() {
    let g = grader();
    let (near, far) = ([0, 0, 255, 255], [255, 0, 0, 255]);
    let count = |img: &RgbaImage, rgba: [u8; 4]| img.pixels().filter(|p| p.0 == rgba).count();
    // Along the outline every edge is near the line; a circle 40 px (93 frame px) inside
    // misses all of them; a half circle misses the other half.
    let along = g.edge_image(&circle(&g, 99.5), near, far);
    assert!(count(&along, near) > 1000 && count(&along, far) == 0);
    let inside = g.edge_image(&circle(&g, 60.0), near, far);
    assert!(count(&inside, near) == 0 && count(&inside, far) > 1000);
    let half = &circle(&g, 99.5)[..=360];
    let split = g.edge_image(half, near, far);
    let (n, f) = (count(&split, near) as f64, count(&split, far) as f64);
    assert!((n / (n + f) - 0.5).abs() < 0.05, "{n} near, {f} far");
}

#[test]
fn masks_are_compared_by_intersection_over_union() {
    let square = |x0: u32, x1: u32| {
        image::GrayImage::from_fn(10, 10, |x, _| {
            image::Luma([if (x0..x1).contains(&x) { 255 } else { 0 }])
        })
    };
    // Columns 0–5 against 3–8: 3 shared of 9.
    assert!((mask_iou(&square(0, 6), &square(3, 9)) - 3.0 / 9.0).abs() < 1e-12);
    assert_eq!(mask_iou(&square(2, 7), &square(2, 7)), 1.0);
    assert_eq!(mask_iou(&square(0, 3), &square(5, 9)), 0.0);
}

#[test]
fn sld_bench_subject_scores_the_photo_segmentation() {
    // The horse has no alpha: it is segmented, against its checked mask, in four framings.
    let text = sld_stdout(&[
        "bench",
        "subject",
        "fixtures/horse.png",
        "fixtures/dolphin.png",
    ]);
    let row = text
        .lines()
        .find(|l| l.starts_with("| horse.png"))
        .expect("a row for the horse");
    let ious: Vec<f64> = row
        .split('|')
        .skip(4)
        .filter_map(|c| c.trim().parse().ok())
        .collect();
    assert_eq!(ious.len(), 4, "{row}");
    assert!(ious[0] > 0.95, "{row}");
    // The dolphin's alpha is its subject: nothing to score.
    assert!(!text.contains("dolphin.png"));
    assert!(text.contains("over 4 segmentations"));
}

#[test]
fn sld_bench_generate_variants_grade_the_mirrored_and_smaller_picture() {
    // The horse has no alpha: its checked mask must be mirrored and shrunk with it, or the
    // variants could not be graded at all.
    let text = sld_stdout(&[
        "bench",
        "generate",
        "--variants",
        "--steps",
        "20",
        "fixtures/horse.png",
    ]);
    for name in ["horse.png", "horse.png (mirrored)", "horse.png (at 70 %)"] {
        let row = text
            .lines()
            .find(|l| l.starts_with(&format!("| {name} |")))
            .unwrap_or_else(|| panic!("no row for {name}:\n{text}"));
        // Graded against its own subject: the line stays on it.
        let outside: f64 = row.split('|').nth(8).unwrap().trim().parse().unwrap();
        assert!(outside < 0.05, "{row}");
        // The horse's five key features, moved with the picture, are graded on every variant.
        let features = row.split('|').nth(11).unwrap().trim();
        assert!(
            features.len() >= 3 && features[1..].starts_with("/5"),
            "{row}"
        );
    }
    assert!(text.contains("of 1 pass"), "{text}");
    assert!(text.contains("of 5 key features drawn"), "{text}");
    assert!(text.contains("\nmirrored: "), "{text}");
    assert!(text.contains("\nat 70 %: "), "{text}");
}

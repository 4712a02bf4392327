//! The drawing document, its SVG (read back by usvg) and its PNG preview (decoded from disk).

use std::path::Path;

use glam::DVec2;
use sld::curve::Urbs;
use sld::drawing::preview::{self, PreviewOptions};
use sld::drawing::svg::{self, SvgOptions};
use sld::drawing::{Canvas, Drawing, DrawingError, SourceFrame};

/// A looping test drawing on a 512² canvas placed into an 800 × 600 source image.
fn looping_drawing(widths: bool) -> Drawing {
    let points: Vec<DVec2> = (0..60)
        .map(|i| {
            let a = i as f64 * 0.45;
            DVec2::new(
                256.0 + 150.0 * (a * 0.5).cos() + 40.0 * a.cos(),
                256.0 + 150.0 * (a * 0.3).sin(),
            )
        })
        .collect();
    let mut curve = Urbs::new(points).unwrap();
    if widths {
        curve = curve.with_uniform_widths(1.0).unwrap();
        for (i, w) in curve.widths_mut().unwrap().iter_mut().enumerate() {
            *w = 0.5 + 2.0 * ((i as f64 * 0.3).sin() * 0.5 + 0.5);
        }
    }
    let mut d = Drawing::new(
        curve,
        Canvas {
            width: 512,
            height: 512,
        },
    );
    d.source = SourceFrame {
        width: 800,
        height: 600,
        scale: 1.1,
        offset: [118.4, 18.4],
    };
    d.provenance.source = Some("test.png".into());
    d.provenance.seed = Some(7);
    d
}

#[test]
fn json_round_trip_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.sld.json");
    for widths in [false, true] {
        let d = looping_drawing(widths);
        d.write(&path).unwrap();
        let back = Drawing::read(&path).unwrap();
        assert_eq!(back, d);
    }
    // No temporary file is left behind.
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(names.len(), 1);
}

fn field_error(text: &str) -> String {
    match Drawing::from_json(text, Path::new("bad.sld.json")) {
        Err(e @ DrawingError::Field { .. }) => e.to_string(),
        Err(e @ DrawingError::Version { .. }) => e.to_string(),
        Err(e @ DrawingError::Syntax { .. }) => e.to_string(),
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("accepted a bad drawing:\n{text}"),
    }
}

#[test]
fn bad_files_are_rejected_naming_the_field() {
    let good = looping_drawing(false).to_json();
    let v: serde_json::Value = serde_json::from_str(&good).unwrap();

    let mut wrong_version = v.clone();
    wrong_version["version"] = 7.into();
    let e = field_error(&wrong_version.to_string());
    assert!(e.contains("version 7") && e.contains("bad.sld.json"), "{e}");

    let mut no_version = v.clone();
    no_version.as_object_mut().unwrap().remove("version");
    assert!(field_error(&no_version.to_string()).contains("`version`"));

    let mut bad_weight = v.clone();
    bad_weight["curve"]["weights"][3] = "heavy".into();
    let e = field_error(&bad_weight.to_string());
    assert!(e.contains("curve.weights[3]"), "{e}");

    let mut negative = v.clone();
    negative["curve"]["weights"][5] = (-1.0).into();
    let e = field_error(&negative.to_string());
    assert!(e.contains("curve") && e.contains("weights[5]"), "{e}");

    let mut short = v.clone();
    short["curve"]["weights"].as_array_mut().unwrap().pop();
    assert!(field_error(&short.to_string()).contains("weights has 59 entries"));

    let mut unknown = v.clone();
    unknown["canvas"]["depth"] = 3.into();
    let e = field_error(&unknown.to_string());
    assert!(e.contains("canvas") && e.contains("depth"), "{e}");

    let mut no_canvas = v.clone();
    no_canvas.as_object_mut().unwrap().remove("canvas");
    assert!(field_error(&no_canvas.to_string()).contains("canvas"));

    let mut zero_scale = v.clone();
    zero_scale["source"]["scale"] = 0.0.into();
    assert!(field_error(&zero_scale.to_string()).contains("source.scale"));

    let e = field_error("{\"version\": 1, \"curve\": [");
    assert!(e.contains("line 1"), "{e}");
    assert!(field_error("not json").contains("not a drawing"));
}

#[test]
fn write_failure_leaves_the_destination_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("keep.sld.json");
    std::fs::write(&path, "old").unwrap();
    // Writing into a directory that does not exist fails without touching anything.
    let missing = dir.path().join("nope").join("x.sld.json");
    assert!(looping_drawing(false).write(&missing).is_err());
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
}

/// Every path in a usvg tree.
fn paths(group: &usvg::Group, out: &mut Vec<usvg::Path>) {
    for node in group.children() {
        match node {
            usvg::Node::Path(p) => out.push((**p).clone()),
            usvg::Node::Group(g) => paths(g, out),
            _ => {}
        }
    }
}

fn parse_svg(text: &str) -> (usvg::Tree, Vec<usvg::Path>) {
    let tree = usvg::Tree::from_str(text, &usvg::Options::default()).expect("usvg parses it");
    let mut found = Vec::new();
    paths(tree.root(), &mut found);
    (tree, found)
}

fn moveto_count(p: &usvg::Path) -> usize {
    p.data()
        .segments()
        .filter(|s| matches!(s, usvg::tiny_skia_path::PathSegment::MoveTo(_)))
        .count()
}

#[test]
fn svg_is_one_path_in_the_source_frame() {
    let d = looping_drawing(false);
    let text = svg::to_svg(&d, &SvgOptions::default());
    assert!(text.contains("viewBox=\"0 0 800 600\""));
    assert_eq!(text.matches("<path").count(), 1);
    let (tree, found) = parse_svg(&text);
    assert_eq!(found.len(), 1);
    let p = &found[0];
    assert_eq!(moveto_count(p), 1);
    assert!(p.stroke().is_some() && p.fill().is_none());
    assert!((p.stroke().unwrap().width().get() - 2.2).abs() < 1e-3);
    assert_eq!((tree.size().width(), tree.size().height()), (800.0, 600.0));
    // The path's bounds are the curve's bounds mapped into the source frame.
    let (lo, hi) = d.curve.bounds();
    let (lo, hi) = (d.source.to_source(lo), d.source.to_source(hi));
    let b = p.data().compute_tight_bounds().unwrap();
    for (a, e) in [
        (b.left(), lo.x),
        (b.top(), lo.y),
        (b.right(), hi.x),
        (b.bottom(), hi.y),
    ] {
        assert!((a as f64 - e).abs() < 0.1, "bounds {a} vs {e}");
    }
}

#[test]
fn svg_physical_size_and_varying_width_outline() {
    let d = looping_drawing(true);
    let options = SvgOptions {
        width_mm: Some(120.0),
        ..SvgOptions::default()
    };
    let text = svg::to_svg(&d, &options);
    assert!(text.contains("width=\"120mm\"") && text.contains("height=\"90mm\""));
    let (_, found) = parse_svg(&text);
    assert_eq!(found.len(), 1);
    let p = &found[0];
    assert!(p.fill().is_some() && p.stroke().is_none());
    assert_eq!(moveto_count(p), 1);
    // The outline encloses the centreline: its bounds are wider than the curve's by about the
    // stroke radius (at most 3 canvas px here).
    let (lo, hi) = d.curve.bounds();
    let (lo, hi) = (d.source.to_source(lo), d.source.to_source(hi));
    let b = p.data().compute_tight_bounds().unwrap();
    assert!((b.left() as f64) < lo.x && (b.right() as f64) > hi.x);
    assert!((b.left() as f64) > lo.x - 3.5 * 1.1 && (b.right() as f64) < hi.x + 3.5 * 1.1);
}

/// Horizontal lead-in and lead-out stop the curve at its ends (tripled control points): the
/// outline's caps must still go round the outside of each end. (Their tangent there once
/// pointed backwards, which put the end cap inside the stroke and sent kurbo's subdivision
/// into a hang for wide ends.)
#[test]
fn horizontal_ends_get_outer_caps_in_a_varying_width_outline() {
    let (start, end) = (DVec2::new(40.0, 256.0), DVec2::new(470.0, 256.0));
    let interior: Vec<DVec2> = (0..30)
        .map(|i| {
            let a = i as f64 / 29.0 * std::f64::consts::TAU;
            DVec2::new(80.0 + 350.0 * i as f64 / 29.0, 256.0 + 120.0 * a.sin())
        })
        .collect();
    let mut curve = Urbs::horizontal_ends(start, interior, end, 12.0)
        .unwrap()
        .with_uniform_widths(3.0)
        .unwrap();
    for (i, w) in curve.widths_mut().unwrap().iter_mut().enumerate() {
        *w = 1.0 + 2.0 * ((i as f64) * 0.7).sin().abs();
    }
    let r_end = curve.eval_full(1.0).width.unwrap();
    let r_start = curve.eval_full(0.0).width.unwrap();
    let outline = curve.outline_path(0.05, 1.0, sld::curve::Fitter::Fast);
    assert_eq!(
        outline
            .elements()
            .iter()
            .filter(|e| matches!(e, kurbo::PathEl::MoveTo(_)))
            .count(),
        1
    );
    use kurbo::Shape;
    let b = outline.bounding_box();
    assert!(
        (b.x1 - (end.x + r_end)).abs() < 0.1,
        "right edge {} vs end cap {}",
        b.x1,
        end.x + r_end
    );
    assert!(
        (b.x0 - (start.x - r_start)).abs() < 0.1,
        "left edge {} vs start cap {}",
        b.x0,
        start.x - r_start
    );
}

#[test]
fn preview_png_shows_the_curve() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.png");
    let d = looping_drawing(false);
    let options = PreviewOptions {
        size_px: 400,
        gradient: true,
        control_points: true,
        ..PreviewOptions::default()
    };
    preview::write_png(&d, &path, &options).unwrap();
    let img = image::open(&path).unwrap().to_rgb8();
    assert_eq!((img.width(), img.height()), (400, 300));
    // Ink lies where the curve is and the corners stay white.
    let zoom = 400.0 / 800.0;
    let on_curve = d.source.to_source(d.curve.eval(0.5)) * zoom;
    let px = img.get_pixel(on_curve.x.round() as u32, on_curve.y.round() as u32);
    assert!(px.0.iter().any(|&c| c < 200), "no ink at the curve: {px:?}");
    assert_eq!(img.get_pixel(2, 2).0, [255, 255, 255]);
    // The gradient runs from blue at the start to orange at the end.
    let at = |t: f64| {
        let p = d.source.to_source(d.curve.eval(t)) * zoom;
        img.get_pixel(p.x.round() as u32, p.y.round() as u32).0
    };
    let (start, end) = (at(0.01), at(0.99));
    assert!(start[2] > start[0], "start is bluish: {start:?}");
    assert!(end[0] > end[2], "end is orange: {end:?}");
}

#[test]
fn preview_overlays_the_source_image() {
    let d = looping_drawing(false);
    let source = image::RgbaImage::from_pixel(80, 60, image::Rgba([0, 200, 0, 255]));
    let options = PreviewOptions {
        size_px: 200,
        overlay: Some(source),
        ..PreviewOptions::default()
    };
    let pixmap = preview::render(&d, &options);
    let corner = pixmap.pixel(1, 1).unwrap();
    assert!(
        corner.green() > corner.red() + 50,
        "overlay visible in the corner"
    );
}

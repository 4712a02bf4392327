//! The `sld` binary end to end: real files in, real files out, exit codes and messages.

use std::path::Path;
use std::process::{Command, Output};

fn sld(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sld"))
        .args(args)
        .output()
        .expect("sld runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn help_lists_only_working_commands() {
    let out = sld(&["--help"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for cmd in ["generate", "preview", "export", "machines"] {
        assert!(text.contains(cmd), "{cmd} missing from --help");
    }
    // Usage errors exit with 2.
    assert_eq!(sld(&["generate"]).status.code(), Some(2));
    assert_eq!(sld(&["frobnicate"]).status.code(), Some(2));
}

#[test]
fn generate_writes_drawing_svg_and_preview() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("d.sld.json");
    let svg = dir.path().join("d.svg");
    let png = dir.path().join("d.png");
    let out = sld(&[
        "generate",
        "fixtures/dolphin.png",
        "-o",
        json.to_str().unwrap(),
        "--svg",
        svg.to_str().unwrap(),
        "--preview",
        png.to_str().unwrap(),
        "--steps",
        "150",
        "--points",
        "120",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("control points kept"));
    let drawing = sld::drawing::Drawing::read(&json).unwrap();
    assert_eq!(drawing.provenance.source.as_deref(), Some("dolphin.png"));
    assert_eq!(drawing.provenance.seed, Some(1));
    assert_eq!(drawing.source.width, 171);
    let text = std::fs::read_to_string(&svg).unwrap();
    assert_eq!(text.matches("<path").count(), 1);
    assert_eq!(text.matches('M').count(), 1, "one subpath");
    assert!(text.contains("viewBox=\"0 0 171 171\""));
    let img = image::open(&png).unwrap();
    assert_eq!(img.width(), 1024);

    // The drawing goes on through the other commands.
    let svg2 = dir.path().join("e.svg");
    let out = sld(&[
        "export",
        json.to_str().unwrap(),
        "--format",
        "svg",
        "--width-mm",
        "80",
        "-o",
        svg2.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        std::fs::read_to_string(&svg2)
            .unwrap()
            .contains("width=\"80mm\"")
    );
    let png2 = dir.path().join("p.png");
    let out = sld(&[
        "preview",
        json.to_str().unwrap(),
        "-o",
        png2.to_str().unwrap(),
        "--overlay",
        "fixtures/dolphin.png",
        "--control-points",
        "--size",
        "300",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(image::open(&png2).unwrap().width(), 300);
}

#[test]
fn bad_input_fails_cleanly_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let blank = dir.path().join("blank.png");
    image::RgbImage::from_pixel(64, 64, image::Rgb([200, 200, 200]))
        .save(&blank)
        .unwrap();
    let out_path = dir.path().join("x.sld.json");
    let out = sld(&[
        "generate",
        blank.to_str().unwrap(),
        "-o",
        out_path.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let msg = stderr(&out);
    assert!(
        msg.contains("blank.png") && msg.contains("no subject"),
        "{msg}"
    );
    assert!(!out_path.exists());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "no stray files"
    );

    let bad = dir.path().join("bad.sld.json");
    std::fs::write(&bad, r#"{"version": 1, "curve": {"points": []}}"#).unwrap();
    let out = sld(&["preview", bad.to_str().unwrap(), "-o", "/tmp/never.png"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("bad.sld.json"));

    let out = sld(&["machines", "--show", "nope"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("no machine profile named `nope`"));
}

#[test]
fn machines_lists_every_profile() {
    let out = sld(&["machines"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for entry in std::fs::read_dir("machines").unwrap() {
        let name = entry.unwrap().path();
        let stem = name.file_stem().unwrap().to_string_lossy().into_owned();
        assert!(text.contains(&stem), "{stem} not listed");
    }
    let out = sld(&["machines", "--show", "machines/diwire.toml"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("max_bend_deg"));
    assert!(Path::new("machines/diwire.toml").exists());
}

#[test]
fn text_mode_draws_a_letter() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("a.sld.json");
    let out = sld(&[
        "generate",
        "--text",
        "S",
        "-o",
        json.to_str().unwrap(),
        "--steps",
        "100",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let d = sld::drawing::Drawing::read(&json).unwrap();
    assert!(d.provenance.source.unwrap().contains("text \"S\""));
}

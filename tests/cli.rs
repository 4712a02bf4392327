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
    for cmd in [
        "generate", "preview", "export", "estimate", "machines", "engrave", "stream", "ports",
        "sim",
    ] {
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

#[test]
fn export_gcode_and_estimate_it() {
    let dir = tempfile::tempdir().unwrap();
    let job = dir.path().join("job.gcode");
    let out = sld(&[
        "export",
        "fixtures/dolphin.sld.json",
        "--format",
        "gcode",
        "--machine",
        "ortur-lm2-pro",
        "--width-mm",
        "80",
        "-o",
        job.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = std::fs::read_to_string(&job).unwrap();
    assert!(text.ends_with("M5\nG0 X0 Y0\n"));
    let out = sld(&[
        "estimate",
        job.to_str().unwrap(),
        "--machine",
        "ortur-lm2-pro",
        "--grbl-settings",
        "fixtures/grbl-1.1h-settings.txt",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "total_seconds",
        "cutting_seconds",
        "travel_seconds",
        "laser_on_seconds",
        "cut_length_mm",
        "travel_length_mm",
        "lines",
    ] {
        assert!(v.get(key).is_some(), "{key} missing");
    }
    assert_eq!(v["lines"].as_u64().unwrap() as usize, text.lines().count());
    // From the drawing directly: the same job, the same estimate.
    let out2 = sld(&[
        "estimate",
        "fixtures/dolphin.sld.json",
        "--machine",
        "ortur-lm2-pro",
        "--grbl-settings",
        "fixtures/grbl-1.1h-settings.txt",
        "--width-mm",
        "80",
        "--json",
    ]);
    let v2: serde_json::Value = serde_json::from_slice(&out2.stdout).unwrap();
    assert_eq!(v["total_seconds"], v2["total_seconds"]);
    // The table names the parts.
    let out = sld(&[
        "estimate",
        job.to_str().unwrap(),
        "--machine",
        "ortur-lm2-pro",
        "--baud",
        "115200",
    ]);
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("cutting") && table.contains("laser on") && table.contains("115200"));
    // Off the bed: an error naming the overshoot, and no file.
    let big = dir.path().join("big.gcode");
    let out = sld(&[
        "export",
        "fixtures/dolphin.sld.json",
        "--format",
        "gcode",
        "--machine",
        "generic-grbl-laser",
        "--width-mm",
        "500",
        "-o",
        big.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("leaves the bed"));
    assert!(!big.exists());
    // A G-code line GRBL would reject names its line and column.
    let bad = dir.path().join("bad.gcode");
    std::fs::write(&bad, "G21\nG1 X1 F100\nG1 X2 Y3 Y4\n").unwrap();
    let out = sld(&[
        "estimate",
        bad.to_str().unwrap(),
        "--machine",
        "generic-grbl-laser",
    ]);
    assert_eq!(out.status.code(), Some(1));
    let msg = stderr(&out);
    assert!(
        msg.contains("line 3") && msg.contains("column 10") && msg.contains("error:25"),
        "{msg}"
    );
}

#[test]
fn export_dst_and_pes_estimate_and_preview_them() {
    let dir = tempfile::tempdir().unwrap();
    let pes = dir.path().join("horse.pes");
    let dst = dir.path().join("horse.dst");
    let png = dir.path().join("horse.png");
    for (file, format) in [(&pes, "pes"), (&dst, "dst")] {
        let out = sld(&[
            "export",
            "fixtures/horse.sld.json",
            "--machine",
            "brother-pe800",
            "--format",
            format,
            "--style",
            "satin",
            "--thread",
            "Red",
            "-o",
            file.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
    }
    let est = sld(&[
        "estimate",
        pes.to_str().unwrap(),
        "--machine",
        "brother-pe800",
        "--json",
    ]);
    assert!(est.status.success(), "{}", stderr(&est));
    let e: serde_json::Value = serde_json::from_slice(&est.stdout).unwrap();
    assert!(e["stitches"].as_u64().unwrap() > 1000);
    assert_eq!(e["jumps"], 0);
    assert!(e["seconds"].as_f64().unwrap() > 60.0);
    let out = sld(&[
        "preview",
        pes.to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    // The stitches are drawn in the thread's colour (Brother 5, red).
    let img = image::open(&png).unwrap().to_rgb8();
    let red = img
        .pixels()
        .filter(|p| p[0] > 200 && p[1] < 60 && p[2] < 60)
        .count();
    assert!(red > 1000, "only {red} red pixels");
}

#[test]
fn embroidery_errors_name_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let out_file = dir.path().join("x.pes");
    let out = sld(&[
        "export",
        "fixtures/horse.sld.json",
        "--machine",
        "tajima-commercial",
        "--format",
        "pes",
        "-o",
        out_file.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("reads dst, not pes"),
        "{}",
        stderr(&out)
    );
    assert!(!out_file.exists());
    let out = sld(&[
        "export",
        "fixtures/horse.sld.json",
        "--machine",
        "brother-se600",
        "--format",
        "dst",
        "--width-mm",
        "300",
        "-o",
        out_file.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("larger than the 4x4 hoop"),
        "{}",
        stderr(&out)
    );
    let bad = dir.path().join("bad.dst");
    std::fs::write(&bad, b"LA:garbage").unwrap();
    let out = sld(&[
        "estimate",
        bad.to_str().unwrap(),
        "--machine",
        "brother-se600",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("bad.dst: truncated"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn generate_refuses_a_wrong_mask_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mask = dir.path().join("mask.png");
    image::GrayImage::from_pixel(20, 20, image::Luma([255]))
        .save(&mask)
        .unwrap();
    let json = dir.path().join("d.sld.json");
    let out = sld(&[
        "generate",
        "fixtures/horse.png",
        "--mask",
        mask.to_str().unwrap(),
        "-o",
        json.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(err.contains("mask.png") && err.contains("20×20"), "{err}");
    assert!(!json.exists(), "a refused run wrote its output");
    // --detail outside 0..1 is refused the same way.
    let out = sld(&[
        "generate",
        "fixtures/horse.png",
        "--detail",
        "1.5",
        "-o",
        json.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("--detail"));
}

#[test]
fn show_mask_draws_the_subjects_outline_in_the_preview() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("d.sld.json");
    let (plain, masked) = (dir.path().join("a.png"), dir.path().join("b.png"));
    for (png, extra) in [(&plain, None), (&masked, Some("--show-mask"))] {
        let mut args = vec![
            "generate",
            "fixtures/dolphin.png",
            "-o",
            json.to_str().unwrap(),
            "--preview",
            png.to_str().unwrap(),
            "--steps",
            "50",
        ];
        args.extend(extra);
        let out = sld(&args);
        assert!(out.status.success(), "{}", stderr(&out));
    }
    // The outline's faint blue appears only with --show-mask.
    let blue = |p: &Path| {
        image::open(p)
            .unwrap()
            .to_rgba8()
            .pixels()
            .filter(|px| {
                let [r, g, b, _] = px.0;
                b as i32 > r as i32 + 20 && b > g && r > 150
            })
            .count()
    };
    assert!(
        blue(&masked) > 200 + blue(&plain),
        "{} vs {}",
        blue(&masked),
        blue(&plain)
    );
}

#[test]
fn estimate_json_names_the_firmware_model_and_its_settings() {
    let o = sld(&[
        "estimate",
        "fixtures/grbl-timing/circle_360.nc",
        "--machine",
        "generic-grbl-laser",
        "--grbl-settings",
        "fixtures/grbl-timing/dump_laser_lock.txt",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["total_seconds"].as_f64().unwrap() > 4.0);
    let m = &v["firmware_model"];
    assert!(m["firmware"].as_str().unwrap().contains("GRBL 1.1h"), "{m}");
    // The dump's values, not the profile's: $110 = 6000, $120 = 500, $1 = 255.
    assert_eq!(m["max_rate_mm_min"][0].as_f64(), Some(6000.0));
    assert_eq!(m["acceleration_mm_s2"][1].as_f64(), Some(500.0));
    assert_eq!(m["steps_per_mm"][2].as_f64(), Some(250.0));
    assert_eq!(m["stepper_idle_lock_ms"].as_u64(), Some(255));
    assert_eq!(m["planner_blocks"].as_u64(), Some(15));
    assert_eq!(v["stepper_lock_seconds"].as_f64(), Some(0.0));
}

#[test]
fn forced_wire_export_and_estimate_share_one_plan_within_the_benders_limits() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("d.csv");
    let common = ["--machine", "diwire", "--width-mm", "100", "--force"];
    let mut args = vec!["export", "fixtures/dolphin.sld.json", "--format", "bends"];
    args.extend(common);
    args.extend(["-o", csv.to_str().unwrap()]);
    let o = sld(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows = sld::export::wire::read_csv(&std::fs::read_to_string(&csv).unwrap()).unwrap();
    let w = sld::machine::Profile::load("diwire").unwrap().wire.unwrap();
    // --force trades accuracy only: every feed between bends is at least the minimum.
    for r in &rows[..rows.len() - 1] {
        assert!(r.feed_mm >= w.min_feed_mm - 1e-3, "{r:?}");
        assert!(r.commanded_deg.abs() <= w.max_bend_deg + 1e-9, "{r:?}");
    }
    let mut args = vec!["estimate", "fixtures/dolphin.sld.json", "--json"];
    args.extend(common);
    let o = sld(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let e: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let bends = rows.iter().filter(|r| r.bend_deg != 0.0).count();
    assert_eq!(e["bends"].as_u64(), Some(bends as u64));
    let fed: f64 = rows.iter().map(|r| r.feed_mm).sum();
    let wire = e["wire_length_mm"].as_f64().unwrap();
    // The CSV rounds feeds to 0.001 mm.
    assert!((wire - fed - w.lead_in_mm - w.lead_out_mm).abs() < 1e-3 * rows.len() as f64);
}

#[test]
fn a_drawing_made_for_a_bender_records_it_and_exports_for_it_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("dolphin.sld.json");
    let o = sld(&[
        "generate",
        "fixtures/dolphin.png",
        "-o",
        d.to_str().unwrap(),
        "--for",
        "diwire",
        "--width-mm",
        "100",
        "--steps",
        "150",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The report reads the bends as finely as the fit enforced them: never under the limit.
    assert!(stderr(&o).contains("tightest bend"), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("within the machine's"),
        "{}",
        stderr(&o)
    );
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&d).unwrap()).unwrap();
    assert_eq!(v["made_for"]["profile"], "diwire");
    assert_eq!(v["made_for"]["width_mm"].as_f64(), Some(100.0));
    assert!(v["made_for"]["min_radius_mm"].as_f64().unwrap() > 4.0);
    let csv = dir.path().join("d.csv");
    let export = |machine: &str, width: &str| {
        sld(&[
            "export",
            d.to_str().unwrap(),
            "--format",
            "bends",
            "--machine",
            machine,
            "--width-mm",
            width,
            "-o",
            csv.to_str().unwrap(),
        ])
    };
    // Made for it: no --force needed, no warning.
    let o = export("diwire", "100");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("warning"), "{}", stderr(&o));
    // Smaller than it was made for: a warning that says so (the export may still fail).
    let o = export("diwire", "50");
    assert!(
        stderr(&o).contains("made for diwire at 100 mm wide"),
        "{}",
        stderr(&o)
    );
    // `sld fit` adapts a drawing made for nothing in particular.
    let fitted = dir.path().join("fitted.sld.json");
    let o = sld(&[
        "fit",
        "fixtures/dolphin.sld.json",
        "--for",
        "diy-grbl-bender",
        "--width-mm",
        "80",
        "-o",
        fitted.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&fitted).unwrap()).unwrap();
    assert_eq!(v["made_for"]["profile"], "diy-grbl-bender");
}

/// What a satin PES read back with pyembroidery shows: rail points that step backwards along
/// the line by more than 0.05 mm, the longest zigzag stitch (mm), and how far (mm) the
/// underlay strays from the satin's centre line (the midpoints of its zigzags), at worst.
struct SatinReadBack {
    back: usize,
    zigzag_mm: f64,
    underlay_off_centre_mm: f64,
    underlay_points: usize,
}

/// Reads `pes` as exported: the tie-in (5 points), the underlay from the start to the end and
/// back to the start (none with `--underlay none`), the satin (points alternating rails), the
/// tie-off. The last 8 points, the tie-off, go back and forth by design.
fn satin_read_back(pes: &Path) -> SatinReadBack {
    let script = r#"
import sys, math, pyembroidery
p = pyembroidery.read(sys.argv[1])
pts = [(x / 10, y / 10) for x, y, c in p.stitches if (c & 0xFF) == pyembroidery.STITCH]
start, far, s = pts[0], False, 4
for i in range(5, len(pts)):
    d = math.dist(pts[i], start)
    if d > 2.0:
        far = True
    elif far and d < 0.15:
        s = i
        break
under, sat = pts[5:s + 1], pts[s + 1:len(pts) - 8]
mid = [((sat[i][0] + sat[i + 1][0]) / 2, (sat[i][1] + sat[i + 1][1]) / 2) for i in range(len(sat) - 1)]
back = 0
for rail in (0, 1):
    idx = list(range(rail, len(sat), 2))
    for a, b in zip(idx, idx[1:]):
        j, k = max(0, a - 1), min(len(mid) - 1, a + 2)
        t = (mid[k][0] - mid[j][0], mid[k][1] - mid[j][1])
        n = math.hypot(*t) or 1.0
        step = ((sat[b][0] - sat[a][0]) * t[0] + (sat[b][1] - sat[a][1]) * t[1]) / n
        back += step < -0.05
zig = max(math.dist(sat[i], sat[i + 1]) for i in range(len(sat) - 1))
samples = [(a[0] + (b[0] - a[0]) * k / 6, a[1] + (b[1] - a[1]) * k / 6) for a, b in zip(under, under[1:]) for k in range(6)]
off = max([min(math.dist(q, m) for m in mid) for q in samples], default=0.0)
print(back, zig, off, len(under))
"#;
    let o = Command::new("python3")
        .args(["-c", script, pes.to_str().unwrap()])
        .output()
        .expect("python3 runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    let v: Vec<f64> = text
        .split_whitespace()
        .map(|w| w.parse().unwrap())
        .collect();
    SatinReadBack {
        back: v[0] as usize,
        zigzag_mm: v[1],
        underlay_off_centre_mm: v[2],
        underlay_points: v[3] as usize,
    }
}

#[test]
fn satin_made_for_the_machine_keeps_its_rails_in_order_over_its_underlay() {
    let dir = tempfile::tempdir().unwrap();
    let pes = dir.path().join("s.pes");
    let export = |drawing: &Path, underlay: &[&str]| {
        let mut args = vec![
            "export",
            drawing.to_str().unwrap(),
            "--format",
            "pes",
            "--machine",
            "brother-se600",
            "--width-mm",
            "60",
            "--style",
            "satin",
            "-o",
            pes.to_str().unwrap(),
        ];
        args.extend(underlay);
        let o = sld(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        satin_read_back(&pes)
    };
    // Made for nothing in particular, the horse's tight bends fold the inner rail back.
    let plain = export(
        Path::new("fixtures/horse.sld.json"),
        &["--underlay", "none"],
    );
    assert!(plain.back > 0, "the check sees the fold");
    assert_eq!(plain.underlay_points, 0, "no underlay read");
    for image in ["fixtures/horse.png", "fixtures/dolphin.png"] {
        let d = dir.path().join("d.sld.json");
        let o = sld(&[
            "generate",
            image,
            "-o",
            d.to_str().unwrap(),
            "--for",
            "brother-se600",
            "--width-mm",
            "60",
            "--style",
            "satin",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        // As exported by default (a centre-walk underlay) and with none.
        for underlay in [&[][..], &["--underlay", "none"][..]] {
            let read = export(&d, underlay);
            assert_eq!(
                read.back, 0,
                "{image} {underlay:?}: inner-rail points step back"
            );
            // 2 mm satin (plus 0.2 mm pull compensation a rail): no spike past 1.5× the width.
            assert!(
                read.zigzag_mm <= 3.0,
                "{image} {underlay:?}: a {:.2} mm stitch on the outer rail",
                read.zigzag_mm
            );
            // The underlay runs under the satin, within its half width of the centre.
            assert!(
                read.underlay_off_centre_mm <= 1.0,
                "{image} {underlay:?}: the underlay strays {:.2} mm from the satin's centre",
                read.underlay_off_centre_mm
            );
        }
        let default = export(&d, &[]);
        assert!(
            default.underlay_points > 20,
            "{image}: the default export's underlay read as {} points",
            default.underlay_points
        );
    }
}

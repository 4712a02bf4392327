//! `sld studio`'s HTTP API end to end, against a real server process: upload, a drawing with
//! its progress events equal to `sld generate`'s file, cancel, exports equal to `sld export`'s
//! bytes, forged requests refused, and bad uploads and options refused with messages that name
//! the limit and never a server path. (The control panel and Send: `tests/studio_control.rs`.)

mod support;

use std::process::Command;

use serde_json::json;
use support::{Studio, png_claiming};

fn sld(args: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_sld"))
        .args(args)
        .arg("--quiet")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Draws `image` with `options`; returns the events seen and the drawing's id.
fn draw(
    studio: &Studio,
    image: u64,
    options: serde_json::Value,
) -> (Vec<(String, serde_json::Value)>, u64) {
    let job = studio.json("/api/draw", &json!({ "image": image, "options": options }))["job"]
        .as_u64()
        .unwrap();
    let events = studio.events(&format!("/api/draw/{job}/events"), |e, _| {
        matches!(e, "done" | "error" | "cancelled")
    });
    let (last, data) = events.last().unwrap();
    assert_eq!(last, "done", "{data}");
    (events.clone(), data["drawing"].as_u64().unwrap())
}

#[test]
fn a_drawing_and_its_exports_are_the_command_lines_own() {
    let studio = Studio::start();
    let dir = tempfile::tempdir().unwrap();
    let image = studio.upload("fixtures/horse.png", "horse.png");
    let (events, drawing) = draw(&studio, image, json!({ "steps": 60, "seed": 3 }));
    // Progress came as frames with the curve in them, and the last one is the final step.
    let steps: Vec<_> = events.iter().filter(|(e, _)| e == "step").collect();
    assert!(!steps.is_empty(), "{events:?}");
    assert!(
        steps
            .iter()
            .all(|(_, f)| f["path"].as_array().unwrap().len() == 400)
    );
    let done = &events.last().unwrap().1;
    assert_eq!(
        (done["step"].as_u64(), done["steps"].as_u64()),
        (Some(60), Some(60))
    );
    assert!(done["terms"].as_array().unwrap().len() >= 4);

    // The drawing is the file `sld generate` writes with the same options.
    let (status, file) = studio.get(&format!("/api/drawings/{drawing}"));
    assert_eq!(status, 200);
    // The last frame counts the drawing's own points (after the spare ones were removed).
    let stored: serde_json::Value = serde_json::from_str(&file).unwrap();
    assert_eq!(
        done["points"].as_u64(),
        Some(stored["curve"]["points"].as_array().unwrap().len() as u64)
    );
    std::fs::copy("fixtures/horse.png", dir.path().join("horse.png")).unwrap();
    let cli = dir.path().join("cli.sld.json");
    sld(&[
        "generate",
        dir.path().join("horse.png").to_str().unwrap(),
        "-o",
        cli.to_str().unwrap(),
        "--steps",
        "60",
        "--seed",
        "3",
    ]);
    assert_eq!(file, std::fs::read_to_string(&cli).unwrap());

    // Exports are `sld export`'s bytes, drawing file name and all.
    let saved = dir.path().join("horse.sld.json");
    std::fs::write(&saved, &file).unwrap();
    for (format, machine, options, ext, flags) in [
        (
            "dst",
            "brother-se600",
            json!({ "width-mm": 60 }),
            "dst",
            vec!["--width-mm", "60"],
        ),
        (
            "pes",
            "brother-se600",
            json!({ "width-mm": 60, "style": "satin" }),
            "pes",
            vec!["--width-mm", "60", "--style", "satin"],
        ),
        (
            "gcode",
            "ortur-lm2-pro",
            json!({ "width-mm": 80, "at": "10,20" }),
            "nc",
            vec!["--width-mm", "80", "--at", "10,20"],
        ),
        (
            "bends",
            "diwire",
            json!({ "width-mm": 100, "force": true }),
            "csv",
            vec!["--width-mm", "100", "--force"],
        ),
        (
            "gcode",
            "grbl-servo-plotter",
            json!({ "width-mm": 90, "paper": "letter" }),
            "nc",
            vec!["--width-mm", "90", "--paper", "letter"],
        ),
        (
            "hpgl",
            "hpgl-plotter",
            json!({ "width-mm": 120 }),
            "plt",
            vec!["--width-mm", "120"],
        ),
        (
            "svg",
            "grbl-z-plotter",
            json!({ "width-mm": 120 }),
            "svg",
            vec!["--width-mm", "120"],
        ),
    ] {
        let (status, bytes) = studio.post_json(
            "/api/export",
            &json!({ "drawing": drawing, "format": format, "machine": machine, "options": options }),
        );
        assert_eq!(status, 200, "{format}: {}", String::from_utf8_lossy(&bytes));
        let out = dir.path().join(format!("cli.{ext}"));
        let mut args = vec![
            "export",
            saved.to_str().unwrap(),
            "--format",
            format,
            "--machine",
            machine,
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend(flags);
        sld(&args);
        assert_eq!(
            bytes,
            std::fs::read(&out).unwrap(),
            "{format} differs from sld export"
        );
    }

    // The machine views: the laser path on the bed with its estimate, stitches in the hoop,
    // the rebuilt wire; and a job off the bed is named as such.
    let view = |machine: &str, options: serde_json::Value| {
        studio.json(
            "/api/view",
            &json!({ "drawing": drawing, "machine": machine, "options": options }),
        )
    };
    let laser = view("ortur-lm2-pro", json!({ "width-mm": 80 }));
    assert!(
        laser["estimate"]["total_seconds"].as_f64().unwrap() > 1.0,
        "{laser}"
    );
    assert!(
        laser["runs"]
            .as_array()
            .unwrap()
            .iter()
            .any(|r| r["on"] == true)
    );
    let off = view(
        "generic-grbl-laser",
        json!({ "width-mm": 150, "at": "100,100" }),
    );
    assert!(
        off["error"].as_str().unwrap().contains("leaves the bed"),
        "{off}"
    );
    let stitches = view("brother-se600", json!({ "width-mm": 60 }));
    assert!(
        stitches["estimate"]["stitches"].as_u64().unwrap() > 50,
        "{stitches}"
    );
    // A plotter's pen: down once along the drawing, up to and from it, on the paper.
    for machine in ["grbl-servo-plotter", "grbl-z-plotter", "hpgl-plotter"] {
        let pen = view(machine, json!({ "width-mm": 100 }));
        assert_eq!(pen["kind"], "plotter", "{pen}");
        let runs = pen["runs"].as_array().unwrap();
        assert_eq!(
            runs.iter().filter(|r| r["on"] == true).count(),
            1,
            "{machine}: {pen}"
        );
        assert_eq!(
            runs.last().unwrap()["on"],
            false,
            "{machine}: the pen ends up"
        );
        let drawn = pen["marked_mm"].as_f64().unwrap();
        assert!(drawn > 100.0, "{machine}: {drawn} mm drawn");
        assert!(pen["estimate"]["total_seconds"].as_f64().unwrap() > drawn / 100.0);
    }
    let wire = view("diwire", json!({ "width-mm": 100, "force": true }));
    assert!(wire["bends"].as_u64().unwrap() > 10 && wire["wire"].as_array().unwrap().len() > 10);
}

#[test]
fn a_drawing_can_be_cancelled() {
    let studio = Studio::start();
    let image = studio.upload("fixtures/cat.png", "cat.png");
    let job = studio.json(
        "/api/draw",
        &json!({ "image": image, "options": { "steps": 1000000 } }),
    )["job"]
        .as_u64()
        .unwrap();
    let mut asked = false;
    let events = studio.events(&format!("/api/draw/{job}/events"), |e, _| {
        if e == "step" && !asked {
            asked = true;
            studio.json(&format!("/api/draw/{job}/cancel"), &json!({}));
        }
        matches!(e, "done" | "error" | "cancelled")
    });
    assert_eq!(events.last().unwrap().0, "cancelled", "{events:?}");
}

#[test]
fn forged_and_bad_requests_are_refused() {
    let studio = Studio::start();
    let h = &studio.host;
    let body = "{}";
    // Another site's page in the same browser: its Origin is not the studio's.
    let forged = format!(
        "POST /api/send/stop HTTP/1.1\r\nHost: {h}\r\nOrigin: http://evil.example\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    assert_eq!(studio.raw(&forged), 403);
    // DNS rebinding: a name that resolves here but is not the studio's.
    let rebound = format!(
        "GET /api/machines HTTP/1.1\r\nHost: evil.example:{}\r\nConnection: close\r\n\r\n",
        h.split(':').nth(1).unwrap()
    );
    assert_eq!(studio.raw(&rebound), 403);
    let own = format!(
        "GET /api/machines HTTP/1.1\r\nHost: {h}\r\nOrigin: http://{h}\r\nConnection: close\r\n\r\n"
    );
    assert_eq!(studio.raw(&own), 200);
    // Not an image; too big; an option naming a file; a machine given as a path.
    let r = Studio::agent()
        .post(&format!("{}/api/images?name=x.png", studio.url))
        .send(&b"not an image"[..])
        .unwrap();
    assert_eq!(r.status().as_u16(), 400);
    let big = vec![0u8; 21 * 1024 * 1024];
    let mut r = Studio::agent()
        .post(&format!("{}/api/images?name=big.png", studio.url))
        .send(&big[..])
        .unwrap();
    assert_eq!(r.status().as_u16(), 413);
    let said = r.body_mut().read_to_string().unwrap();
    assert!(said.contains("20 MB"), "{said}");
    // A small file that claims a huge image: refused from its header, the limit named.
    let mut r = Studio::agent()
        .post(&format!("{}/api/images?name=huge.png", studio.url))
        .send(&png_claiming(20_000, 20_000)[..])
        .unwrap();
    assert_eq!(r.status().as_u16(), 413);
    let said = r.body_mut().read_to_string().unwrap();
    assert!(
        said.contains("40 megapixels") && said.contains("20000 × 20000"),
        "{said}"
    );
    // An image that cannot be decoded: the message names the upload, not where it is kept.
    let mut broken = std::fs::read("fixtures/horse.png").unwrap();
    broken.truncate(4000);
    let broken_image = {
        let mut r = Studio::agent()
            .post(&format!("{}/api/images?name=broken.png", studio.url))
            .send(&broken[..])
            .unwrap();
        assert_eq!(r.status().as_u16(), 200);
        let v: serde_json::Value =
            serde_json::from_str(&r.body_mut().read_to_string().unwrap()).unwrap();
        v["image"].as_u64().unwrap()
    };
    let job = studio.json("/api/draw", &json!({ "image": broken_image }))["job"]
        .as_u64()
        .unwrap();
    let events = studio.events(&format!("/api/draw/{job}/events"), |e, _| {
        matches!(e, "done" | "error" | "cancelled")
    });
    let (kind, frame) = events.last().unwrap();
    assert_eq!(kind, "error");
    let message = frame["message"].as_str().unwrap();
    assert!(message.contains("broken.png"), "{message}");
    assert!(
        !message.contains("/tmp") && !message.contains("sld-studio"),
        "{message}"
    );
    // A bad number: one sentence naming the option, no usage text.
    let horse = studio.upload("fixtures/horse.png", "horse.png");
    let (status, text) = studio.post_json(
        "/api/draw",
        &json!({ "image": horse, "options": { "steps": -5 } }),
    );
    assert_eq!(status, 400);
    let said = String::from_utf8_lossy(&text);
    assert!(said.contains("--steps") && said.contains("-5"), "{said}");
    assert!(!said.contains("Usage") && !said.contains("tip:"), "{said}");
    let image = studio.upload("fixtures/horse.png", "../../etc/passwd");
    let (status, text) = studio.post_json(
        "/api/draw",
        &json!({ "image": image, "options": { "mask": "/etc/passwd" } }),
    );
    assert_eq!(status, 400, "{}", String::from_utf8_lossy(&text));
    let (status, _) = studio.post_json(
        "/api/view",
        &json!({ "drawing": 1, "machine": "/etc/machine.toml" }),
    );
    assert!(status == 400 || status == 404);
}

#[test]
fn a_drawing_can_be_made_for_a_machine_and_only_a_built_in_one() {
    let studio = Studio::start();
    let image = studio.upload("fixtures/dolphin.png", "dolphin.png");
    let (_, drawing) = draw(
        &studio,
        image,
        json!({ "steps": 40, "for": "diwire", "width-mm": 100 }),
    );
    let (_, file) = studio.get(&format!("/api/drawings/{drawing}"));
    let v: serde_json::Value = serde_json::from_str(&file).unwrap();
    assert_eq!(v["made_for"]["profile"], "diwire");
    // Made for it, it bends without --force.
    let (status, bytes) = studio.post_json(
        "/api/export",
        &json!({ "drawing": drawing, "format": "bends", "machine": "diwire", "options": { "width-mm": 100 } }),
    );
    assert_eq!(status, 200, "{}", String::from_utf8_lossy(&bytes));
    // A profile file named by a client is refused.
    let (status, _) = studio.post_json(
        "/api/draw",
        &json!({ "image": image, "options": { "for": "machines/diwire.toml", "width-mm": 100 } }),
    );
    assert_eq!(status, 400);
}

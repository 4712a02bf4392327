//! The studio as the machine's control panel, over HTTP against real processes (`sld studio`
//! and `sld sim` on a pseudo-terminal): a job is sent only as shown (its hash), a stopped job
//! resumes only as itself and a plain Send streams every line, jog, console, work origin and
//! overrides reach the simulator and never leave the bed, the frame runs with the laser off,
//! Ctrl-C stops a job and prints where to resume, and beyond loopback the token is required.

mod support;

use std::time::{Duration, Instant};

use serde_json::{Value, json};
use support::{SimProcess, Studio};

const LASER: &str = "generic-grbl-laser";

/// A letter drawn quickly; returns the drawing's id.
fn letter(studio: &Studio, text: &str) -> u64 {
    let job = studio.json(
        "/api/draw",
        &json!({ "text": text, "options": { "steps": 30 } }),
    )["job"]
        .as_u64()
        .unwrap();
    let events = studio.events(&format!("/api/draw/{job}/events"), |e, _| {
        matches!(e, "done" | "error" | "cancelled")
    });
    let (last, data) = events.last().unwrap();
    assert_eq!(last, "done", "{data}");
    data["drawing"].as_u64().unwrap()
}

fn get_json(studio: &Studio, path: &str) -> Value {
    let (status, text) = studio.get(path);
    assert_eq!(status, 200, "{path}: {text}");
    serde_json::from_str(&text).unwrap()
}

/// Polls `path` until `ok` holds (at most a minute).
fn wait_for(studio: &Studio, path: &str, what: &str, ok: impl Fn(&Value) -> bool) -> Value {
    let end = Instant::now() + Duration::from_secs(60);
    loop {
        let v = get_json(studio, path);
        if ok(&v) {
            return v;
        }
        assert!(Instant::now() < end, "waiting for {what}: {v}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn connect(studio: &Studio, port: &str) -> Value {
    studio.json("/api/connect", &json!({ "port": port, "machine": LASER }))
}

fn error_of(bytes: &[u8]) -> String {
    let v: Value = serde_json::from_slice(bytes).unwrap_or(Value::Null);
    v["error"].as_str().unwrap_or("").to_string()
}

/// The job request of `drawing` at `width` mm, and its shown plan.
fn shown(studio: &Studio, drawing: u64, width: f64) -> (Value, Value) {
    let body = json!({ "drawing": drawing, "machine": LASER, "options": { "width-mm": width } });
    let plan = studio.json("/api/job", &body);
    (body, plan)
}

fn with(body: &Value, extra: Value) -> Value {
    let mut b = body.clone();
    for (k, v) in extra.as_object().unwrap() {
        b[k] = v.clone();
    }
    b
}

#[test]
fn a_job_runs_only_as_shown_and_a_stopped_one_resumes_only_as_itself() {
    let studio = Studio::start();
    // Real time: a letter at 60 mm takes minutes, time enough to hold, resume and stop.
    let sim = SimProcess::start(LASER, 2.0);
    connect(&studio, &sim.port);
    let drawing = letter(&studio, "S");
    let (body, plan) = shown(&studio, drawing, 60.0);
    // What will run, shown before it runs.
    assert_eq!(plan["machine"], LASER);
    assert_eq!(plan["port"], sim.port.as_str());
    assert_eq!(plan["power_percent"], 50.0);
    assert_eq!(plan["feed_mm_min"], 400.0);
    assert_eq!(plan["mode"], "M4");
    let size = plan["size_mm"].as_array().unwrap();
    assert!((size[0].as_f64().unwrap() - 60.0).abs() < 0.5, "{plan}");
    assert!(plan["estimate_s"].as_f64().unwrap() > 10.0, "{plan}");
    let total = plan["file_lines"].as_u64().unwrap();
    let hash = plan["hash"].as_str().unwrap().to_string();

    // Without the shown hash, or with another, nothing runs.
    let (status, bytes) = studio.post_json("/api/send", &body);
    assert_eq!(status, 400, "{}", error_of(&bytes));
    let (status, bytes) = studio.post_json("/api/send", &with(&body, json!({ "hash": "0123" })));
    assert_eq!(status, 409, "{}", error_of(&bytes));
    // A resume line with no stopped job behind it is refused too.
    let (status, _) = studio.post_json(
        "/api/send",
        &with(&body, json!({ "hash": hash, "resume_from": 100 })),
    );
    assert_eq!(status, 409);

    let started = studio.json("/api/send", &with(&body, json!({ "hash": hash })));
    assert_eq!(started["from_line"], 1);
    assert_eq!(started["file_lines"], total);
    wait_for(&studio, "/api/send", "running", |s| {
        s["state"] == "running" && s["acked"].as_u64() > Some(20)
    });
    // One stream at a time; the console waits too.
    let (status, _) = studio.post_json("/api/send", &with(&body, json!({ "hash": hash })));
    assert_eq!(status, 409);
    let (status, _) = studio.post_json("/api/console", &json!({ "line": "G0 X1" }));
    assert_eq!(status, 409);
    studio.json("/api/send/hold", &json!({}));
    let held = wait_for(&studio, "/api/send", "held", |s| {
        s["grbl"].as_str().is_some_and(|g| g.starts_with("Hold"))
    });
    assert_eq!(held["state"], "held");
    studio.json("/api/send/resume", &json!({}));
    wait_for(&studio, "/api/send", "resumed", |s| s["grbl"] == "Run");
    studio.json("/api/send/stop", &json!({}));
    let stopped = wait_for(&studio, "/api/send", "stopped", |s| s["state"] == "stopped");
    assert_eq!(stopped["halted"], true, "{stopped}");
    assert!(stopped["message"].as_str().unwrap().contains("laser off"));
    let resume_at = stopped["resume_at"].as_u64().unwrap();
    assert!(resume_at > 1 && resume_at < total, "{stopped}");

    // The dangerous case: a new drawing after a Stop streams every line, from line 1.
    let other = letter(&studio, "O");
    let (other_body, other_plan) = shown(&studio, other, 30.0);
    let (status, bytes) = studio.post_json(
        "/api/send",
        &with(
            &other_body,
            json!({ "hash": other_plan["hash"], "resume_from": resume_at }),
        ),
    );
    assert_eq!(status, 409, "{}", error_of(&bytes));
    let accepted_before = sim.accepted().len();
    let fresh = studio.json(
        "/api/send",
        &with(&other_body, json!({ "hash": other_plan["hash"] })),
    );
    assert_eq!(fresh["from_line"], 1);
    wait_for(&studio, "/api/send", "running", |s| {
        s["acked"].as_u64() > Some(8)
    });
    // The first lines the controller took of the new job are the new job's first lines (a
    // resume would begin with its preamble, M5 and a move with the laser off).
    let first_new: Vec<String> = sim.accepted()[accepted_before..accepted_before + 5]
        .iter()
        .map(|l| l.replace(' ', ""))
        .collect();
    let job_text = String::from_utf8(
        studio
            .post_json(
                "/api/export",
                &json!({ "drawing": other, "machine": LASER, "format": "gcode", "options": { "width-mm": 30 } }),
            )
            .1,
    )
    .unwrap();
    let first_lines: Vec<String> = job_text
        .lines()
        .map(|l| l.split(';').next().unwrap().trim().replace(' ', ""))
        .filter(|l| !l.is_empty())
        .take(5)
        .collect();
    assert_eq!(first_new, first_lines);
    studio.json("/api/send/stop", &json!({}));
    let stopped_other = wait_for(&studio, "/api/send", "stopped", |s| s["state"] == "stopped");
    let other_resume = stopped_other["resume_at"].as_u64().unwrap();

    // A change of option after the stop: the job is another; no resume.
    let (changed, changed_plan) = shown(&studio, other, 31.0);
    let (status, _) = studio.post_json(
        "/api/send",
        &with(
            &changed,
            json!({ "hash": changed_plan["hash"], "resume_from": other_resume }),
        ),
    );
    assert_eq!(status, 409);
    // Another line than the report's: refused.
    let (status, _) = studio.post_json(
        "/api/send",
        &with(
            &other_body,
            json!({ "hash": other_plan["hash"], "resume_from": other_resume + 3 }),
        ),
    );
    assert_eq!(status, 409);
    // The same job from its report's line: the preamble, then that line.
    let resumed = studio.json(
        "/api/send",
        &with(
            &other_body,
            json!({ "hash": other_plan["hash"], "resume_from": other_resume }),
        ),
    );
    assert_eq!(resumed["from_line"], other_resume);
    wait_for(&studio, "/api/send", "running", |s| {
        s["acked"].as_u64() > Some(8)
    });
    studio.json("/api/send/stop", &json!({}));
    wait_for(&studio, "/api/send", "stopped", |s| s["state"] == "stopped");
}

#[test]
fn jog_console_origin_overrides_and_frame_reach_the_controller_and_stay_on_the_bed() {
    let studio = Studio::start();
    let sim = SimProcess::start(LASER, 20.0);
    let c = connect(&studio, &sim.port);
    assert_eq!(c["phase"], "connected");
    assert_eq!(c["homing"], false);
    let pos = |v: &Value| -> [f64; 2] {
        let m = v["mpos"].as_array().unwrap();
        [m[0].as_f64().unwrap(), m[1].as_f64().unwrap()]
    };
    // A step jog moves the controller by the step.
    studio.json("/api/jog", &json!({ "dx": 10, "dy": 0, "feed": 500 }));
    let after = wait_for(&studio, "/api/connection", "the jog", |v| {
        v["state"] == "Idle" && v["mpos"][0].as_f64() > Some(9.99)
    });
    assert!((pos(&after)[0] - 10.0).abs() < 0.01, "{after}");
    sim.wait_report("the simulator at X10", |l| l.contains("at X10.000 Y0.000"));
    // A jog past the bed stops at its edge; one from the edge outward is refused.
    studio.json("/api/jog", &json!({ "dx": -50, "dy": 0, "feed": 500 }));
    wait_for(&studio, "/api/connection", "the edge", |v| {
        v["state"] == "Idle" && v["mpos"][0].as_f64() == Some(0.0)
    });
    let (status, bytes) = studio.post_json("/api/jog", &json!({ "dx": -1, "dy": 0, "feed": 500 }));
    assert_eq!(status, 409, "{}", error_of(&bytes));
    assert!(error_of(&bytes).contains("edge"));
    // A continuous jog without keep-alives is cancelled by itself (0x85), short of the edge.
    studio.json("/api/jog", &json!({ "direction": [0, 1], "feed": 200 }));
    let stopped = wait_for(&studio, "/api/connection", "the unkept jog to stop", |v| {
        v["state"] == "Idle" && v["busy"].is_null() && v["mpos"][1].as_f64() > Some(0.0)
    });
    assert!(pos(&stopped)[1] < 199.0, "{stopped}");
    studio.json("/api/jog", &json!({ "dx": 20, "dy": 0, "feed": 500 }));
    wait_for(&studio, "/api/connection", "X20", |v| {
        v["state"] == "Idle" && v["mpos"][0].as_f64() == Some(20.0)
    });

    // The console: an answer, a line refused before it is sent (GRBL's own code), a move
    // off the bed refused, each line explained.
    let (status, bytes) = studio.post_json("/api/console", &json!({ "line": "G4" }));
    assert_eq!(status, 409);
    assert!(
        error_of(&bytes).contains("error:28"),
        "{}",
        error_of(&bytes)
    );
    let (status, bytes) = studio.post_json("/api/console", &json!({ "line": "G0 X900" }));
    assert_eq!(status, 409);
    assert!(error_of(&bytes).contains("off the 200 x 200 mm bed"));
    let (status, bytes) = studio.post_json("/api/console", &json!({ "line": "$J=G91 X-500 F100" }));
    assert_eq!(status, 409, "{}", error_of(&bytes));
    studio.json("/api/console", &json!({ "line": "$G" }));
    let log = get_json(&studio, "/api/connection");
    let console: Vec<String> = log["console"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["text"].as_str().unwrap().to_string())
        .collect();
    assert!(console.iter().any(|l| l.starts_with("[GC:")), "{console:?}");
    assert!(!sim.accepted().iter().any(|l| l.contains("X900")));

    // Work origin here: the work position becomes 0, the offset the head's place.
    studio.json("/api/origin", &json!({}));
    let o = wait_for(&studio, "/api/connection", "the origin", |v| {
        v["wco"][0].as_f64() == Some(20.0)
    });
    assert_eq!(o["wpos"][0].as_f64(), Some(0.0), "{o}");
    // Overrides reach the controller and come back in its reports.
    studio.json("/api/override", &json!({ "name": "feed+10" }));
    studio.json("/api/override", &json!({ "name": "power-10" }));
    wait_for(&studio, "/api/connection", "the overrides", |v| {
        v["overrides"] == json!([110, 100, 90])
    });
    studio.json("/api/override", &json!({ "name": "feed-reset" }));
    wait_for(&studio, "/api/connection", "feed back to 100", |v| {
        v["overrides"][0] == 100
    });

    // The job placed from the new origin: the plan says where it lands on the bed.
    let drawing = letter(&studio, "L");
    let (body, plan) = shown(&studio, drawing, 40.0);
    assert_eq!(plan["work_offset"][0].as_f64(), Some(20.0), "{plan}");
    // Frame: the job's box traced with the laser off, nothing but M5 and S0 about the laser.
    let accepted_before = sim.accepted().len();
    let frame = studio.json("/api/frame", &with(&body, json!({ "hash": plan["hash"] })));
    assert_eq!(frame["kind"], "frame");
    let done = wait_for(&studio, "/api/send", "the frame", |s| {
        matches!(s["state"].as_str(), Some("done" | "failed" | "stopped"))
    });
    assert_eq!(done["state"], "done", "{done}");
    let acked = done["acked"].as_u64().unwrap() as usize;
    let framed: Vec<String> =
        sim.accepted_at_least(accepted_before + acked)[accepted_before..].to_vec();
    assert!(framed.len() >= 6, "{framed:?}");
    for l in &framed {
        let up = l.to_ascii_uppercase();
        assert!(
            !up.contains("M3") && !up.contains("M4"),
            "a laser-on line in the frame: {l}"
        );
    }
    let all = format!("{} lines accepted", sim.accepted().len());
    let quiet = sim.wait_report("the frame's end", |l| {
        l.contains(&all) && l.contains("state Idle")
    });
    assert!(quiet.contains("(0.000 s on in all)"), "{quiet}");
    // The four corners are the job's marked box, from the work origin.
    let from = plan["from_mm"].as_array().unwrap();
    let to = plan["to_mm"].as_array().unwrap();
    let corner = format!("X{}", sld::decimal::fixed3(to[0].as_f64().unwrap()));
    assert!(
        framed.iter().any(|l| l.contains(&corner)),
        "{framed:?} {corner}"
    );
    assert!(from[0].as_f64().unwrap() >= 0.0);
}

#[test]
fn bad_control_requests_get_clear_refusals_and_change_nothing() {
    let studio = Studio::start();
    let post = |path: &str, body: Value| studio.post_json(path, &body);
    // Nothing connected yet.
    for path in [
        "/api/jog",
        "/api/home",
        "/api/unlock",
        "/api/origin",
        "/api/console",
    ] {
        let (status, bytes) = post(path, json!({ "dx": 1, "dy": 0, "feed": 100, "line": "$$" }));
        assert_eq!(status, 409, "{path}: {}", error_of(&bytes));
        assert!(error_of(&bytes).contains("not connected"), "{path}");
    }
    let (status, _) = post("/api/send/stop", json!({}));
    assert_eq!(status, 409);
    // Bad connections: a path that is not a port, a machine that takes files, no such one.
    let (status, bytes) = post(
        "/api/connect",
        json!({ "port": "/etc/passwd", "machine": LASER }),
    );
    assert_eq!(status, 400, "{}", error_of(&bytes));
    let (status, bytes) = post(
        "/api/connect",
        json!({ "port": "/dev/pts/0", "machine": "brother-se600" }),
    );
    assert_eq!(status, 400);
    assert!(
        error_of(&bytes).contains("takes files"),
        "{}",
        error_of(&bytes)
    );
    let (status, _) = post(
        "/api/connect",
        json!({ "port": "/dev/pts/0", "machine": "machines/x.toml" }),
    );
    assert_eq!(status, 400);
    let (status, _) = post("/api/sim", json!({ "machine": LASER, "time_scale": -3 }));
    assert_eq!(status, 400);
    let (status, _) = post("/api/connect", json!({ "port": 7 }));
    assert_eq!(status, 422);

    let sim = SimProcess::start(LASER, 20.0);
    connect(&studio, &sim.port);
    let accepted = sim.accepted().len();
    for (body, needle) in [
        (json!({ "dx": 1, "dy": 0, "feed": -5 }), "feed"),
        (json!({ "dx": 1e9, "dy": 0, "feed": 100 }), "at most 1000"),
        (json!({ "dx": 0, "dy": 0, "feed": 100 }), "jog step"),
        (json!({ "direction": [2, 0], "feed": 100 }), "direction"),
    ] {
        let (status, bytes) = post("/api/jog", body.clone());
        assert_eq!(status, 400, "{body}");
        assert!(
            error_of(&bytes).contains(needle),
            "{body}: {}",
            error_of(&bytes)
        );
    }
    let (status, bytes) = post("/api/override", json!({ "name": "laser-max" }));
    assert_eq!(status, 400);
    assert!(error_of(&bytes).contains("feed+10"));
    let (status, _) = post("/api/console", json!({ "line": "G0 X1\nM3 S1000" }));
    assert_eq!(status, 400);
    let (status, _) = post("/api/console", json!({ "line": "x".repeat(81) }));
    assert_eq!(status, 400);
    let (status, bytes) = post("/api/home", json!({}));
    assert_eq!(status, 409);
    assert!(error_of(&bytes).contains("no homing"));
    // Job requests: an unknown drawing, an option the studio does not set, a bad value.
    let (status, _) = post("/api/job", json!({ "drawing": 999, "machine": LASER }));
    assert_eq!(status, 404);
    let drawing = letter(&studio, "T");
    let (status, bytes) = post(
        "/api/job",
        json!({ "drawing": drawing, "machine": LASER, "options": { "template": "/etc/passwd" } }),
    );
    assert_eq!(status, 400);
    assert!(error_of(&bytes).contains("not one the studio sets"));
    let (status, bytes) = post(
        "/api/job",
        json!({ "drawing": drawing, "machine": LASER, "options": { "passes": -2 } }),
    );
    assert_eq!(status, 400);
    let message = error_of(&bytes);
    assert!(message.starts_with("--passes"), "{message}");
    assert!(
        !message.contains("Usage") && !message.contains("tip:"),
        "{message}"
    );
    // A job off the bed: refused, the message names by how much, not where the server keeps
    // its files.
    let (status, bytes) = post(
        "/api/job",
        json!({ "drawing": drawing, "machine": LASER, "options": { "width-mm": 150, "at": "100,100" } }),
    );
    assert_eq!(status, 422);
    let message = error_of(&bytes);
    assert!(
        message.contains("leaves the bed (200 × 200 mm)"),
        "{message}"
    );
    assert!(
        !message.contains("/tmp") && !message.contains("sld-studio"),
        "{message}"
    );
    // A frame is never resumed; nothing of the above reached the controller.
    let (status, _) = post(
        "/api/frame",
        json!({ "drawing": drawing, "machine": LASER, "hash": "x", "resume_from": 3 }),
    );
    assert_eq!(status, 400);
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(sim.accepted().len(), accepted, "{:?}", sim.accepted());
}

#[test]
fn ctrl_c_stops_the_job_and_prints_the_line_to_resume_from() {
    let mut studio = Studio::start();
    let sim = SimProcess::start(LASER, 1.0);
    connect(&studio, &sim.port);
    let drawing = letter(&studio, "S");
    let (body, plan) = shown(&studio, drawing, 60.0);
    studio.json("/api/send", &with(&body, json!({ "hash": plan["hash"] })));
    wait_for(&studio, "/api/send", "running", |s| {
        s["state"] == "running" && s["acked"].as_u64() > Some(10)
    });
    studio.interrupt();
    let status = studio
        .wait_exit(Duration::from_secs(30))
        .expect("the studio exits after Ctrl-C");
    assert!(status.success(), "{status:?}");
    let said = studio.stderr();
    assert!(said.contains("--from-line"), "{said}");
    assert!(said.contains("laser off"), "{said}");
    // The controller was reset (laser off) and left idle, not running.
    let quiet = sim.wait_report("the simulator quiet after a reset", |l| {
        l.contains("resets") && !l.contains(" 0 resets")
    });
    assert!(quiet.contains("laser off"), "{quiet}");
}

#[test]
fn beyond_loopback_every_request_needs_the_token() {
    let studio = Studio::start_with(&["--host", "0.0.0.0"]);
    let (base, token) = studio
        .printed
        .split_once("/?token=")
        .expect("a token in the address");
    assert_eq!(token.len(), 32, "{}", studio.printed);
    let host = base.trim_start_matches("http://");
    let port = host.rsplit(':').next().unwrap();
    let raw = |host_header: &str, path: &str, cookie: Option<&str>| {
        let mut s = std::net::TcpStream::connect(format!("127.0.0.1:{port}")).unwrap();
        let cookie = cookie.map_or(String::new(), |c| format!("Cookie: {c}\r\n"));
        use std::io::{Read, Write};
        write!(
            s,
            "GET {path} HTTP/1.1\r\nHost: {host_header}\r\n{cookie}Connection: close\r\n\r\n"
        )
        .unwrap();
        let mut answer = String::new();
        let _ = s.read_to_string(&mut answer);
        answer
    };
    let status = |a: &str| a.split_whitespace().nth(1).unwrap_or("").to_string();
    // The printed address names this machine, and the studio answers to it.
    let first = raw(host, &format!("/?token={token}"), None);
    assert_eq!(status(&first), "200", "{first:.300}");
    let cookie = first
        .lines()
        .find_map(|l| l.strip_prefix("set-cookie: "))
        .expect("the token as a cookie");
    assert!(
        cookie.contains("HttpOnly") && cookie.contains("SameSite=Strict"),
        "{cookie}"
    );
    let pair = cookie.split(';').next().unwrap();
    assert_eq!(status(&raw(host, "/api/machines", Some(pair))), "200");
    // Without the token, or with a wrong one: 403, the page included.
    assert_eq!(status(&raw(host, "/", None)), "403");
    assert_eq!(status(&raw(host, "/api/machines", None)), "403");
    assert_eq!(
        status(&raw(host, "/api/machines", Some("sld_token=0000"))),
        "403"
    );
    assert_eq!(status(&raw(host, "/api/machines?token=nope", None)), "403");
    // Loopback names work with the token too; another name is still refused.
    assert_eq!(
        status(&raw(
            &format!("127.0.0.1:{port}"),
            "/api/machines",
            Some(pair)
        )),
        "200"
    );
    assert_eq!(
        status(&raw(
            &format!("evil.example:{port}"),
            "/api/machines",
            Some(pair)
        )),
        "403"
    );
}

#[test]
fn a_plotter_job_is_sent_as_shown_and_its_frame_keeps_the_pen_up() {
    const PLOTTER: &str = "grbl-servo-plotter";
    let studio = Studio::start();
    let sim = SimProcess::start(PLOTTER, 20.0);
    studio.json(
        "/api/connect",
        &json!({ "port": sim.port, "machine": PLOTTER }),
    );
    let drawing = letter(&studio, "S");
    let body = json!({ "drawing": drawing, "machine": PLOTTER, "options": { "width-mm": 50 } });
    let plan = studio.json("/api/job", &body);
    assert_eq!(plan["kind"], "plotter", "{plan}");
    assert_eq!(plan["feed_mm_min"], 3000.0, "the profile's pen-down feed");
    assert!(
        plan["power_percent"].is_null(),
        "a pen has no power: {plan}"
    );
    // The size is what the pen draws, not the travel from the park position.
    let size = plan["size_mm"].as_array().unwrap();
    assert!((size[0].as_f64().unwrap() - 50.0).abs() < 0.5, "{plan}");
    assert_eq!(
        plan["bed_mm"],
        json!([297.0, 210.0]),
        "the bed is the A4 paper"
    );

    // Frame first: the pen goes up, and never down.
    let frame = studio.json("/api/frame", &with(&body, json!({ "hash": plan["hash"] })));
    assert_eq!(frame["kind"], "frame");
    let done = wait_for(&studio, "/api/send", "the frame", |s| {
        matches!(s["state"].as_str(), Some("done" | "failed" | "stopped"))
    });
    assert_eq!(done["state"], "done", "{done}");
    let framed = sim.accepted_at_least(done["acked"].as_u64().unwrap() as usize);
    let up = sld::gcode::parse::compact("M3 S50").unwrap();
    let down = sld::gcode::parse::compact("M3 S30").unwrap();
    let lift = framed
        .iter()
        .position(|l| *l == up)
        .expect("the pen lifted");
    let first_move = framed
        .iter()
        .position(|l| l.starts_with("G0") || l.starts_with("G1"));
    assert!(first_move.is_some_and(|m| lift < m), "{framed:?}");
    assert!(
        !framed.contains(&down),
        "the frame lowered the pen: {framed:?}"
    );

    // The job: the pen down once, up at the end, M5 last.
    let before = framed.len();
    studio.json("/api/send", &with(&body, json!({ "hash": plan["hash"] })));
    let done = wait_for(&studio, "/api/send", "the job", |s| {
        matches!(s["state"].as_str(), Some("done" | "failed" | "stopped"))
    });
    assert_eq!(done["state"], "done", "{done}");
    let job =
        sim.accepted_at_least(before + done["acked"].as_u64().unwrap() as usize)[before..].to_vec();
    assert_eq!(job.iter().filter(|l| **l == down).count(), 1, "{job:?}");
    let last_pen = job.iter().rposition(|l| *l == down || *l == up).unwrap();
    assert_eq!(job[last_pen], up);
    assert_eq!(job.last().map(String::as_str), Some("M5"));
}

//! The studio in a real browser: headless Chromium driven over WebDriver (chromedriver, which
//! `.ci/run` installs from Debian). Open the page, load the horse, draw and see its real curve
//! (cubic Béziers) over the source image, switch to the embroidery view, export a DST and read
//! it back with pyembroidery, confirm and stream the laser job to the studio's simulator
//! (reloading the page mid-job: the job and the port survive, the page shows them) and see it
//! finish; drive a `sld sim` as a control panel does (jog, overrides, frame with the laser off,
//! stop, resume from the report's line, a new drawing streamed whole while a huge image is
//! refused); and need the token beyond loopback. Screenshots go to `target/tmp/studio-*.png`.

mod support;

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::json;
use support::{SimProcess, Studio, png_claiming};

const CHROMEDRIVER: &str = "/usr/bin/chromedriver";

struct Driver(Child);

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

async fn browser() -> (Driver, Client) {
    assert!(
        std::path::Path::new(CHROMEDRIVER).exists(),
        "{CHROMEDRIVER} is missing: install Debian's chromium and chromium-driver (.ci/run does)"
    );
    let port = free_port();
    let driver = Driver(
        Command::new(CHROMEDRIVER)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let profile = tempfile::tempdir().unwrap().keep();
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        json!({
            "binary": "/usr/bin/chromium",
            "args": [
                "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync",
                "--window-size=1400,1000",
                format!("--user-data-dir={}", profile.display()),
            ]
        }),
    );
    let end = Instant::now() + Duration::from_secs(20);
    loop {
        let connector = hyper_util::client::legacy::connect::HttpConnector::new();
        match ClientBuilder::new(connector)
            .capabilities(caps.clone())
            .connect(&format!("http://127.0.0.1:{port}"))
            .await
        {
            Ok(c) => return (driver, c),
            Err(e) if Instant::now() > end => panic!("chromedriver: {e}"),
            Err(_) => tokio::time::sleep(Duration::from_millis(200)).await,
        }
    }
}

/// Waits until `script` (a JavaScript expression) is true in the page.
async fn until(c: &Client, script: &str, what: &str, seconds: u64) {
    let end = Instant::now() + Duration::from_secs(seconds);
    loop {
        let v = c
            .execute(&format!("return !!({script});"), vec![])
            .await
            .unwrap();
        if v == json!(true) {
            return;
        }
        if Instant::now() > end {
            let status = c
                .execute("return document.body.innerText;", vec![])
                .await
                .unwrap();
            panic!("waiting for {what} ({script}): {status}");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

async fn set(c: &Client, id: &str, value: &str) {
    // The generator's options sit in a collapsed <details>: open it as a user would.
    c.execute(
        "document.querySelectorAll('details').forEach((d) => { d.open = true; });",
        vec![],
    )
    .await
    .unwrap();
    let e = c.find(Locator::Id(id)).await.unwrap();
    e.clear().await.unwrap();
    e.send_keys(value).await.unwrap();
}

async fn click(c: &Client, id: &str) {
    c.find(Locator::Id(id))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
}

async fn choose(c: &Client, select: &str, value: &str) {
    c.execute(
        "const s = document.getElementById(arguments[0]); s.value = arguments[1]; s.onchange && s.onchange();",
        vec![json!(select), json!(value)],
    )
    .await
    .unwrap();
}

/// One panel of the page, as its own picture.
async fn panel(c: &Client, id: &str, name: &str) {
    c.execute(
        "document.getElementById(arguments[0]).scrollIntoView({ block: 'start' });",
        vec![json!(id)],
    )
    .await
    .unwrap();
    let png = c
        .find(Locator::Id(id))
        .await
        .unwrap()
        .screenshot()
        .await
        .unwrap();
    std::fs::write(
        format!("{}/studio-panel-{name}.png", env!("CARGO_TARGET_TMPDIR")),
        png,
    )
    .unwrap();
}

async fn screenshot(c: &Client, name: &str) {
    let png = c.screenshot().await.unwrap();
    std::fs::write(
        format!("{}/studio-{name}.png", env!("CARGO_TARGET_TMPDIR")),
        png,
    )
    .unwrap();
}

async fn text(c: &Client, id: &str) -> String {
    c.find(Locator::Id(id)).await.unwrap().text().await.unwrap()
}

async fn js(c: &Client, script: &str) -> serde_json::Value {
    c.execute(&format!("return ({script});"), vec![])
        .await
        .unwrap()
}

/// Sends the job shown: Send, then Start in the confirmation; returns the confirmation's text.
async fn send_confirmed(c: &Client, button: &str) -> String {
    until(
        c,
        &format!("!document.getElementById('{button}').disabled"),
        "the button to be enabled",
        20,
    )
    .await;
    click(c, button).await;
    until(
        c,
        "document.getElementById('confirm').open",
        "the confirmation",
        20,
    )
    .await;
    let shown = text(c, "confirm").await;
    panel(c, "confirm", "confirm").await;
    click(c, "confirm-start").await;
    shown
}

/// Chooses the file at `path` in the page's image input, as a user picking it does.
async fn choose_image(c: &Client, path: impl AsRef<std::path::Path>) {
    let path = std::fs::canonicalize(path).unwrap();
    c.find(Locator::Id("image"))
        .await
        .unwrap()
        .send_keys(path.to_str().unwrap())
        .await
        .unwrap();
}

/// A letter drawn in the page (30 steps).
async fn draw_letter(c: &Client, letter: &str) {
    let before = js(c, "document.body.dataset.drawing || ''").await;
    c.execute("document.getElementById('image').value = '';", vec![])
        .await
        .unwrap();
    set(c, "letter", letter).await;
    set(c, "steps", "30").await;
    click(c, "draw").await;
    until(
        c,
        &format!("document.body.dataset.drawing && document.body.dataset.drawing !== {before}"),
        "the letter's drawing",
        60,
    )
    .await;
}

#[tokio::test]
async fn the_page_draws_exports_and_streams_in_a_real_browser() {
    let studio = Studio::start();
    let (_driver, c) = browser().await;
    c.goto(&format!("{}/", studio.url)).await.unwrap();
    until(
        &c,
        "document.getElementById('machine').options.length > 5",
        "the machines",
        10,
    )
    .await;

    // Load the horse and draw: the result is the drawing's real curve, over its image.
    choose_image(&c, "fixtures/horse.png").await;
    // Long enough (about 2 s here) that the page shows its steps before it ends.
    set(&c, "steps", "400").await;
    click(&c, "draw").await;
    // A reload during the draw comes back to it: the page follows the same job to its end.
    until(
        &c,
        "document.getElementById('draw-status').textContent.startsWith('step')",
        "the draw's first steps",
        60,
    )
    .await;
    c.refresh().await.unwrap();
    until(
        &c,
        "document.body.dataset.drawing",
        "the drawing after a reload",
        60,
    )
    .await;
    assert!(text(&c, "draw-status").await.starts_with("done"));
    let d = c
        .find(Locator::Id("curve"))
        .await
        .unwrap()
        .attr("d")
        .await
        .unwrap()
        .unwrap_or_default();
    assert!(
        d.matches('C').count() > 50,
        "the curve as cubic Béziers: {d:.80}"
    );
    assert!(!d.contains('L'), "not a polyline: {d:.80}");
    click(&c, "underlay").await;
    until(
        &c,
        "document.querySelector('#underlay-g image')",
        "the image under the drawing",
        10,
    )
    .await;
    screenshot(&c, "draw").await;
    panel(&c, "draw-panel", "draw").await;

    // The embroidery view, then a DST exported from the page and read back.
    choose(&c, "machine", "brother-se600").await;
    assert_eq!(
        js(
            &c,
            "document.querySelector('[data-opt=power]').closest('label').hidden"
        )
        .await,
        json!(true)
    );
    assert_eq!(
        js(&c, "document.getElementById('job-panel').hidden").await,
        json!(true)
    );
    c.find(Locator::Css("[data-opt='width-mm']"))
        .await
        .unwrap()
        .send_keys("60")
        .await
        .unwrap();
    click(&c, "view").await;
    until(
        &c,
        "document.querySelector('#machine-svg path.stitches')",
        "the stitches",
        20,
    )
    .await;
    let status = text(&c, "view-status").await;
    assert!(
        status.contains("stitches") && status.contains("hoop"),
        "{status}"
    );
    assert!(status.contains("0:0"), "times as h:mm:ss: {status}");
    screenshot(&c, "embroidery").await;
    choose(&c, "format", "dst").await;
    click(&c, "export").await;
    until(
        &c,
        "document.getElementById('last-export')",
        "the export link",
        20,
    )
    .await;
    assert_eq!(text(&c, "last-export").await, "horse.dst");
    let bytes = c
        .execute_async(
            "const done = arguments[arguments.length - 1];
             fetch(document.getElementById('last-export').href)
               .then((r) => r.arrayBuffer())
               .then((b) => done(Array.from(new Uint8Array(b))));",
            vec![],
        )
        .await
        .unwrap();
    let bytes: Vec<u8> = serde_json::from_value(bytes).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let dst = dir.path().join("horse.dst");
    std::fs::write(&dst, &bytes).unwrap();
    let read = Command::new("python3")
        .args([
            "-c",
            "import sys, pyembroidery; p = pyembroidery.read(sys.argv[1]); print(len(p.stitches))",
            dst.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        read.status.success(),
        "{}",
        String::from_utf8_lossy(&read.stderr)
    );
    let stitches: usize = String::from_utf8_lossy(&read.stdout)
        .trim()
        .parse()
        .unwrap();
    assert!(stitches > 50, "pyembroidery read {stitches} stitches");

    // A pen plotter: no power, a paper to choose, the pen's path on the paper; an HP-GL one
    // exports HP-GL and has no control panel.
    choose(&c, "machine", "grbl-servo-plotter").await;
    assert_eq!(
        js(
            &c,
            "[document.querySelector('[data-opt=power]').closest('label').hidden, \
             document.getElementById('paper').closest('label').hidden, \
             document.getElementById('job-panel').hidden, document.getElementById('frame').hidden]"
        )
        .await,
        json!([true, false, false, false])
    );
    choose(&c, "paper", "letter").await;
    click(&c, "view").await;
    until(
        &c,
        "document.querySelector('#machine-svg path.cut') && document.getElementById('view-status').textContent.includes('paper')",
        "the pen's path",
        20,
    )
    .await;
    let status = text(&c, "view-status").await;
    assert!(status.contains("drawn"), "{status}");
    assert_eq!(
        js(
            &c,
            "document.querySelectorAll('#machine-svg path.cut').length"
        )
        .await,
        json!(1),
        "one pen-down"
    );
    screenshot(&c, "plotter").await;
    choose(&c, "paper", "").await;
    choose(&c, "machine", "hpgl-plotter").await;
    assert_eq!(
        js(
            &c,
            "[Array.from(document.getElementById('format').options).map((o) => o.value).join(' '), \
             document.getElementById('job-panel').hidden]"
        )
        .await,
        json!(["hpgl svg", true])
    );

    // The laser job on the bed, with rulers; then the studio's simulator, connected, the job
    // confirmed and streamed, the page reloaded mid-job, finished.
    choose(&c, "machine", "generic-grbl-laser").await;
    click(&c, "view").await;
    until(
        &c,
        "document.querySelector('#machine-svg[data-kind=laser] path.cut')",
        "the laser path",
        20,
    )
    .await;
    assert!(
        js(
            &c,
            "document.querySelectorAll('#machine-svg .ruler text').length"
        )
        .await
        .as_u64()
            > Some(6)
    );
    assert!(text(&c, "view-status").await.contains("on the bed"));
    screenshot(&c, "machine").await;
    panel(&c, "machine-panel", "machine").await;
    click(&c, "start-sim").await;
    until(
        &c,
        "document.getElementById('port').value.startsWith('/dev/pts/')",
        "the simulator",
        10,
    )
    .await;
    let port = js(&c, "document.getElementById('port').value").await;
    click(&c, "connect").await;
    until(
        &c,
        "document.body.dataset.conn === 'connected'",
        "the connection",
        20,
    )
    .await;
    let shown = send_confirmed(&c, "send").await;
    for part in [
        "generic-grbl-laser",
        "50 % (S500)",
        "400 mm/min",
        "estimate",
        "from line 1",
    ] {
        assert!(
            shown.contains(part),
            "the confirmation shows {part}: {shown}"
        );
    }
    until(
        &c,
        "document.body.dataset.send === 'running'",
        "the job to run",
        30,
    )
    .await;
    screenshot(&c, "send").await;
    c.refresh().await.unwrap();
    until(
        &c,
        "['running', 'done'].includes(document.body.dataset.send)",
        "the page to show the job after a reload",
        10,
    )
    .await;
    // The port survives the reload: the field and the badge name the connected one.
    until(
        &c,
        "document.body.dataset.conn === 'connected'",
        "the connection after a reload",
        10,
    )
    .await;
    assert_eq!(js(&c, "document.getElementById('port').value").await, port);
    until(
        &c,
        "document.body.dataset.send === 'done'",
        "the job to finish",
        120,
    )
    .await;
    let status = text(&c, "send-status").await;
    assert!(status.starts_with("job done"), "{status}");
    screenshot(&c, "done").await;
    c.close().await.unwrap();
}

#[tokio::test]
async fn the_control_panel_drives_the_machine_and_a_resume_is_only_ever_explicit() {
    let studio = Studio::start();
    let sim = SimProcess::start("generic-grbl-laser", 4.0);
    let (_driver, c) = browser().await;
    c.goto(&format!("{}/", studio.url)).await.unwrap();
    until(
        &c,
        "document.getElementById('machine').options.length > 5",
        "the machines",
        10,
    )
    .await;
    choose(&c, "machine", "generic-grbl-laser").await;
    set(&c, "machine-width", "30").await;
    draw_letter(&c, "S").await;
    set(&c, "port", &sim.port).await;
    click(&c, "connect").await;
    until(
        &c,
        "document.body.dataset.conn === 'connected'",
        "the connection",
        20,
    )
    .await;

    // Jog: one click of X+ at a 10 mm step moves the controller 10 mm.
    choose(&c, "jog-step", "10").await;
    click(&c, "jog-xp").await;
    sim.wait_report("the simulator at X10", |l| l.contains("at X10.000 Y0.000"));
    until(
        &c,
        "document.getElementById('mx').textContent === '10.00'",
        "the DRO at X10",
        10,
    )
    .await;
    // An override reaches the controller and comes back in its reports.
    c.find(Locator::Css("[data-ov='feed+10']"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    until(
        &c,
        "document.getElementById('ov-feed').textContent === '110 %'",
        "the feed override",
        10,
    )
    .await;
    c.find(Locator::Css("[data-ov='feed-reset']"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    until(
        &c,
        "document.getElementById('ov-feed').textContent === '100 %'",
        "the feed reset",
        10,
    )
    .await;
    // The console explains an error before anything is sent.
    set(&c, "console-input", "G4").await;
    click(&c, "console-send").await;
    until(
        &c,
        "document.getElementById('console-log').textContent.includes('error:28')",
        "the console's refusal",
        10,
    )
    .await;
    screenshot(&c, "control").await;
    panel(&c, "control-panel", "control").await;

    // Frame: the box at laser off.
    let before = sim.accepted().len();
    click(&c, "frame").await;
    until(
        &c,
        "document.body.dataset.sendKind === 'frame' && document.body.dataset.send === 'done'",
        "the frame",
        60,
    )
    .await;
    let framed = sim.accepted()[before..].to_vec();
    assert!(framed.len() >= 6, "{framed:?}");
    assert!(
        framed
            .iter()
            .all(|l| !l.contains("M3") && !l.contains("M4")),
        "{framed:?}"
    );
    let all = format!("{} lines accepted", sim.accepted().len());
    let quiet = sim.wait_report("the frame's end", |l| {
        l.contains(&all) && l.contains("state Idle")
    });
    assert!(quiet.contains("(0.000 s on in all)"), "{quiet}");

    // Send, Stop: the report offers the resume; Resume from line N runs from N.
    send_confirmed(&c, "send").await;
    until(&c, "document.body.dataset.send === 'running' && document.getElementById('send-progress').value > 30", "the job to run", 30).await;
    click(&c, "stop").await;
    until(
        &c,
        "document.body.dataset.send === 'stopped'",
        "the stop",
        30,
    )
    .await;
    until(
        &c,
        "!document.getElementById('resume-box').hidden",
        "the resume button",
        10,
    )
    .await;
    let offer = text(&c, "resume-line").await;
    let line: usize = offer
        .strip_prefix("Resume from line ")
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{offer}"));
    screenshot(&c, "stopped").await;
    panel(&c, "job-panel", "job-stopped").await;
    let shown = send_confirmed(&c, "resume-line").await;
    assert!(shown.contains(&format!("from line {line} of")), "{shown}");
    until(&c, &format!("document.body.dataset.send === 'running' && document.getElementById('job-bar').textContent.includes('from line {line} of')"), "the resumed job", 30).await;
    click(&c, "stop").await;
    until(
        &c,
        "document.body.dataset.send === 'stopped'",
        "the second stop",
        30,
    )
    .await;

    // The dangerous case: a new drawing after a Stop. No resume is offered or applied: Send
    // streams every line, and the job bar says so.
    draw_letter(&c, "L").await;
    assert_eq!(
        js(&c, "document.getElementById('resume-box').hidden").await,
        json!(true)
    );
    let shown = send_confirmed(&c, "send").await;
    assert!(shown.contains("from line 1"), "{shown}");
    until(&c, "document.body.dataset.send === 'running' && document.getElementById('job-bar').textContent.includes('from line 1 of')", "the new job from line 1", 30).await;
    // While it streams, a huge image is refused at once, the limit named; the job goes on.
    let dir = tempfile::tempdir().unwrap();
    let huge = dir.path().join("huge.png");
    std::fs::write(&huge, png_claiming(20_000, 20_000)).unwrap();
    let acked_before = js(&c, "document.getElementById('send-progress').value")
        .await
        .as_u64()
        .unwrap();
    choose_image(&c, &huge).await;
    click(&c, "draw").await;
    until(
        &c,
        "document.getElementById('draw-status').textContent.includes('40 megapixels')",
        "the refusal of the huge image",
        10,
    )
    .await;
    until(&c, &format!("document.getElementById('send-progress').value > {acked_before} || document.body.dataset.send === 'done'"), "the job to go on", 30).await;
    until(
        &c,
        "document.body.dataset.send === 'done'",
        "the new job to finish",
        120,
    )
    .await;
    let bar = text(&c, "job-bar").await;
    let (acked, total) = js(&c, "[document.getElementById('send-progress').value, document.getElementById('send-progress').max]").await
        .as_array()
        .map(|v| (v[0].as_u64().unwrap(), v[1].as_u64().unwrap()))
        .unwrap();
    assert_eq!(acked, total, "every line streamed: {bar}");
    assert!(bar.contains("from line 1 of"), "{bar}");
    screenshot(&c, "console").await;
    panel(&c, "console-panel", "console").await;
    c.close().await.unwrap();
}

#[tokio::test]
async fn beyond_loopback_the_page_needs_its_token() {
    let studio = Studio::start_with(&["--host", "0.0.0.0"]);
    let (_driver, c) = browser().await;
    let (base, _) = studio.printed.split_once("?token=").unwrap();
    c.goto(base).await.unwrap();
    let body = js(&c, "document.body.innerText").await;
    assert!(body.as_str().unwrap().contains("needs its token"), "{body}");
    c.goto(&studio.printed).await.unwrap();
    until(&c, "document.getElementById('machine') && document.getElementById('machine').options.length > 5", "the machines with the token", 10).await;
    // The page's later requests carry the token as a cookie.
    let status = c
        .execute_async(
            "const done = arguments[arguments.length - 1]; fetch('/api/machines').then((r) => done(r.status));",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(status, json!(200));
    c.close().await.unwrap();
}

/// A box dragged on the chosen image with the mouse is the subject's box: the drawing made
/// records it (`--subject-box` in its parameters) and lies inside it; Clear takes it away.
#[tokio::test]
async fn a_box_dragged_on_the_image_bounds_the_subject() {
    use fantoccini::actions::{InputSource, MOUSE_BUTTON_LEFT, MouseActions, PointerAction};
    let studio = Studio::start();
    let (_driver, c) = browser().await;
    c.goto(&format!("{}/", studio.url)).await.unwrap();
    choose_image(&c, "fixtures/horse.png").await;
    until(
        &c,
        "document.getElementById('box-img').naturalWidth > 0 && !document.getElementById('box-pick').hidden",
        "the chosen image to drag on",
        10,
    )
    .await;
    // From the image's top left quarter to just past its centre: the horse's front half.
    let img = c.find(Locator::Id("box-img")).await.unwrap();
    let (_, _, w, h) = img.rectangle().await.unwrap();
    let drag = |from: (f64, f64), to: (f64, f64)| {
        MouseActions::new("mouse".into())
            .then(PointerAction::MoveToElement {
                element: img.clone(),
                duration: None,
                x: from.0,
                y: from.1,
            })
            .then(PointerAction::Down {
                button: MOUSE_BUTTON_LEFT,
            })
            .then(PointerAction::MoveBy {
                duration: Some(Duration::from_millis(150)),
                x: to.0 - from.0,
                y: to.1 - from.1,
            })
            .then(PointerAction::Up {
                button: MOUSE_BUTTON_LEFT,
            })
    };
    c.perform_actions(drag((-0.45 * w, -0.45 * h), (0.05 * w, 0.45 * h)))
        .await
        .unwrap();
    let shown = text(&c, "box-text").await;
    let numbers: Vec<u32> = shown
        .trim_start_matches("box ")
        .trim_end_matches(" px")
        .split(',')
        .map(|n| n.parse().unwrap())
        .collect();
    let natural = js(&c, "[document.getElementById('box-img').naturalWidth, document.getElementById('box-img').naturalHeight]").await;
    let (nw, nh) = (natural[0].as_f64().unwrap(), natural[1].as_f64().unwrap());
    assert_eq!(numbers.len(), 4, "{shown}");
    assert!(
        (f64::from(numbers[0]) - 0.05 * nw).abs() < 0.02 * nw
            && (f64::from(numbers[2]) - 0.5 * nw).abs() < 0.02 * nw
            && (f64::from(numbers[3]) - 0.9 * nh).abs() < 0.02 * nh,
        "the box in the image's own pixels ({nw} × {nh}): {shown}"
    );
    // Clear, then drag again: the box is the new one.
    click(&c, "box-clear").await;
    assert_eq!(text(&c, "box-text").await, "");
    assert_eq!(
        js(&c, "document.getElementById('box-rect').hidden").await,
        json!(true)
    );
    c.perform_actions(drag((-0.45 * w, -0.45 * h), (0.05 * w, 0.45 * h)))
        .await
        .unwrap();
    assert_eq!(text(&c, "box-text").await, shown);
    panel(&c, "draw-panel", "subject-box").await;

    set(&c, "steps", "40").await;
    click(&c, "draw").await;
    until(&c, "document.body.dataset.drawing", "the boxed drawing", 60).await;
    let id = js(&c, "document.body.dataset.drawing").await;
    let (status, body) = studio.get(&format!("/api/drawings/{}", id.as_str().unwrap()));
    assert_eq!(status, 200, "{body}");
    let drawing: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(
        drawing["provenance"]["parameters"]["subject_box"],
        json!(numbers),
        "the drawing records the box"
    );
    // The line lies in the box: in source pixels it stays left of the box's right side (with
    // the curve's slack), where the whole horse reaches past it.
    let curve = sld::drawing::Drawing::from_json(&body, std::path::Path::new("boxed")).unwrap();
    let right = f64::from(numbers[0] + numbers[2]);
    let most = curve
        .source_samples(2000)
        .iter()
        .map(|p| p.x)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        most < right + 0.03 * nw,
        "the line reaches x {most:.0}, the box ends at {right}"
    );
    c.close().await.unwrap();
}

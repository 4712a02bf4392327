//! The studio in a real browser: headless Chromium driven over WebDriver (chromedriver, which
//! `.ci/run` installs from Debian). Open the page, load the horse, draw and see the path in the
//! page's SVG, switch to the embroidery view, export a DST and read it back with pyembroidery,
//! stream the laser job to the studio's simulator (reloading the page mid-job: the job goes on
//! and the page shows it) and see it finish. Screenshots go to `target/studio-*.png`.

mod support;

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::json;
use support::Studio;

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
            panic!("waiting for {what}: {status}");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

async fn set(c: &Client, id: &str, value: &str) {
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

async fn screenshot(c: &Client, name: &str) {
    let png = c.screenshot().await.unwrap();
    std::fs::write(
        format!("{}/studio-{name}.png", env!("CARGO_TARGET_TMPDIR")),
        png,
    )
    .unwrap();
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

    // Load the horse and draw.
    let horse = std::fs::canonicalize("fixtures/horse.png").unwrap();
    c.find(Locator::Id("image"))
        .await
        .unwrap()
        .send_keys(horse.to_str().unwrap())
        .await
        .unwrap();
    set(&c, "steps", "60").await;
    click(&c, "draw").await;
    until(&c, "document.body.dataset.drawing", "the drawing", 60).await;
    let d = c
        .find(Locator::Id("curve"))
        .await
        .unwrap()
        .attr("d")
        .await
        .unwrap()
        .unwrap_or_default();
    assert!(d.matches('L').count() > 300, "the path in the SVG: {d:.80}");
    screenshot(&c, "draw").await;

    // The embroidery view, then a DST exported from the page and read back.
    choose(&c, "machine", "brother-se600").await;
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
    let status = c
        .find(Locator::Id("view-status"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(status.contains("stitches in the"), "{status}");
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

    // The laser job on the studio's simulator: started, the page reloaded mid-job, finished.
    choose(&c, "machine", "generic-grbl-laser").await;
    click(&c, "view").await;
    until(
        &c,
        "document.querySelector('#machine-svg path.cut')",
        "the laser path",
        20,
    )
    .await;
    click(&c, "start-sim").await;
    until(
        &c,
        "document.getElementById('port').value.startsWith('/dev/pts/')",
        "the simulator",
        10,
    )
    .await;
    click(&c, "send").await;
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
    until(
        &c,
        "document.body.dataset.send === 'done'",
        "the job to finish",
        120,
    )
    .await;
    let status = c
        .find(Locator::Id("send-status"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(status.starts_with("done"), "{status}");
    screenshot(&c, "done").await;
    c.close().await.unwrap();
}

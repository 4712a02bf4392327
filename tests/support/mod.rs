//! The real `sld` binary for tests: [`sld_stdout`] runs a command to success, a real
//! `sld studio` process for the studio's tests is started on a free port, its address read
//! from what it prints, killed when dropped, and a real `sld sim` process gives a simulated
//! controller on a pseudo-terminal with its log and its reports.

#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Collects a child's output lines on a thread of their own.
fn collect(stream: impl Read + Send + 'static) -> Arc<Mutex<String>> {
    let text = Arc::new(Mutex::new(String::new()));
    let sink = text.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(stream).lines().map_while(Result::ok) {
            let mut t = sink.lock().unwrap();
            t.push_str(&line);
            t.push('\n');
        }
    });
    text
}

/// Runs `sld ARGS` to its end, whatever it returns.
pub fn sld(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sld"))
        .args(args)
        .output()
        .expect("sld runs")
}

/// A process's output as text.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Runs `sld ARGS`, asserts it succeeded (its stderr as the message) and returns its stdout.
pub fn sld_stdout(args: &[&str]) -> String {
    let out = sld(args);
    assert!(
        out.status.success(),
        "sld {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

pub struct Studio {
    child: Child,
    /// `http://127.0.0.1:PORT`, no trailing slash.
    pub url: String,
    /// `127.0.0.1:PORT`.
    pub host: String,
    /// The address as printed, token included when there is one.
    pub printed: String,
    stderr: Arc<Mutex<String>>,
}

impl Studio {
    pub fn start() -> Studio {
        Self::start_with(&[])
    }

    /// `sld studio --port 0 --quiet ARGS`.
    pub fn start_with(args: &[&str]) -> Studio {
        let mut child = Command::new(env!("CARGO_BIN_EXE_sld"))
            .args(["studio", "--port", "0", "--quiet"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("sld studio starts");
        let stderr = collect(child.stderr.take().unwrap());
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let printed = line
            .trim()
            .strip_prefix("studio: ")
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
            .to_string();
        let url = printed
            .split('?')
            .next()
            .unwrap()
            .trim_end_matches('/')
            .to_string();
        let host = url.trim_start_matches("http://").to_string();
        Studio {
            child,
            url,
            host,
            printed,
            stderr,
        }
    }

    /// What the studio printed on stderr so far.
    pub fn stderr(&self) -> String {
        self.stderr.lock().unwrap().clone()
    }

    /// Ctrl-C (SIGINT), as a user's terminal sends it.
    pub fn interrupt(&self) {
        let ok = Command::new("kill")
            .args(["-INT", &self.child.id().to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok, "kill -INT");
    }

    /// Waits for the process to end (at most `limit`).
    pub fn wait_exit(&mut self, limit: Duration) -> Option<ExitStatus> {
        let end = Instant::now() + limit;
        while Instant::now() < end {
            if let Some(status) = self.child.try_wait().unwrap() {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }

    /// An HTTP client that reads error statuses as answers.
    pub fn agent() -> ureq::Agent {
        ureq::Agent::config_builder()
            .http_status_as_error(false)
            .build()
            .into()
    }

    pub fn get(&self, path: &str) -> (u16, String) {
        let mut r = Self::agent()
            .get(&format!("{}{path}", self.url))
            .call()
            .unwrap();
        (r.status().as_u16(), r.body_mut().read_to_string().unwrap())
    }

    pub fn post_json(&self, path: &str, body: &serde_json::Value) -> (u16, Vec<u8>) {
        let mut r = Self::agent()
            .post(&format!("{}{path}", self.url))
            .header("Content-Type", "application/json")
            .send(body.to_string())
            .unwrap();
        let status = r.status().as_u16();
        (status, r.body_mut().read_to_vec().unwrap())
    }

    pub fn json(&self, path: &str, body: &serde_json::Value) -> serde_json::Value {
        let (status, bytes) = self.post_json(path, body);
        assert_eq!(status, 200, "{path}: {}", String::from_utf8_lossy(&bytes));
        serde_json::from_slice(&bytes).unwrap()
    }

    /// Uploads an image file from disk.
    pub fn upload(&self, path: &str, name: &str) -> u64 {
        let bytes = std::fs::read(path).unwrap();
        let mut r = Self::agent()
            .post(&format!("{}/api/images?name={name}", self.url))
            .send(&bytes[..])
            .unwrap();
        assert_eq!(r.status().as_u16(), 200);
        let v: serde_json::Value =
            serde_json::from_str(&r.body_mut().read_to_string().unwrap()).unwrap();
        v["image"].as_u64().unwrap()
    }

    /// Reads a Server-Sent Events stream: `(event, data)` pairs until `stop` says so.
    pub fn events(
        &self,
        path: &str,
        mut stop: impl FnMut(&str, &serde_json::Value) -> bool,
    ) -> Vec<(String, serde_json::Value)> {
        let r = Self::agent()
            .get(&format!("{}{path}", self.url))
            .call()
            .unwrap();
        assert_eq!(r.status().as_u16(), 200);
        let mut reader = BufReader::new(r.into_body().into_reader());
        let (mut out, mut event) = (Vec::new(), String::new());
        let mut line = String::new();
        loop {
            line.clear();
            if reader.read_line(&mut line).unwrap() == 0 {
                return out;
            }
            let l = line.trim_end();
            if let Some(e) = l.strip_prefix("event: ") {
                event = e.to_string();
            } else if let Some(d) = l.strip_prefix("data: ") {
                let v: serde_json::Value = serde_json::from_str(d).unwrap();
                let done = stop(&event, &v);
                out.push((event.clone(), v));
                if done {
                    return out;
                }
            }
        }
    }

    /// A raw request, headers as given (for forged `Host` and `Origin`); returns the status.
    pub fn raw(&self, request: &str) -> u16 {
        let mut s = TcpStream::connect(&self.host).unwrap();
        s.write_all(request.as_bytes()).unwrap();
        let mut answer = String::new();
        let _ = s.read_to_string(&mut answer);
        answer
            .split_whitespace()
            .nth(1)
            .and_then(|c| c.parse().ok())
            .unwrap_or(0)
    }
}

impl Drop for Studio {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A `sld sim` process: its port, what it printed, and the lines it accepted (`--log`).
pub struct SimProcess {
    child: Child,
    pub port: String,
    stdout: Arc<Mutex<String>>,
    log: tempfile::NamedTempFile,
    /// Where [`Self::wait_for`] goes on looking.
    seen: std::cell::Cell<usize>,
}

impl SimProcess {
    /// `sld sim --machine MACHINE --time-scale SCALE`.
    pub fn start(machine: &str, scale: f64) -> SimProcess {
        Self::start_with(&["--machine", machine, "--time-scale", &scale.to_string()])
    }

    /// `sld sim ARGS --log FILE`.
    pub fn start_with(args: &[&str]) -> SimProcess {
        let log = tempfile::NamedTempFile::new().unwrap();
        let mut child = Command::new(env!("CARGO_BIN_EXE_sld"))
            .arg("sim")
            .args(args)
            .arg("--log")
            .arg(log.path())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("sld sim starts");
        let mut out = BufReader::new(child.stdout.take().unwrap());
        let mut line = String::new();
        out.read_line(&mut line).unwrap();
        let port = line
            .trim()
            .strip_prefix("port: ")
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
            .to_string();
        let stdout = collect(out);
        SimProcess {
            child,
            port,
            stdout,
            log,
            seen: std::cell::Cell::new(0),
        }
    }

    /// The lines the controller accepted so far.
    pub fn accepted(&self) -> Vec<String> {
        std::fs::read_to_string(self.log.path())
            .unwrap()
            .lines()
            .map(str::to_string)
            .collect()
    }

    /// Every line the simulator accepted, once its log holds at least `n` (it writes the log
    /// every 100 ms, so a job the driver saw end may not all be there yet).
    pub fn accepted_at_least(&self, n: usize) -> Vec<String> {
        let end = Instant::now() + Duration::from_secs(20);
        loop {
            let lines = self.accepted();
            if lines.len() >= n {
                return lines;
            }
            assert!(
                Instant::now() < end,
                "the log holds {} of {n} lines",
                lines.len()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// What the simulator printed so far.
    pub fn reports(&self) -> String {
        self.stdout.lock().unwrap().clone()
    }

    /// Waits until the last line printed satisfies `ok`; returns it.
    pub fn wait_report(&self, what: &str, ok: impl Fn(&str) -> bool) -> String {
        let end = Instant::now() + Duration::from_secs(60);
        loop {
            let text = self.reports();
            if let Some(last) = text.lines().last().filter(|l| ok(l)) {
                return last.to_string();
            }
            assert!(Instant::now() < end, "waiting for {what}: {text}");
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Waits for a line containing `needle` printed after the one the last wait found.
    pub fn wait_for(&self, needle: &str) -> String {
        let end = Instant::now() + Duration::from_secs(20);
        loop {
            let text = self.reports();
            let lines: Vec<&str> = text.lines().collect();
            if let Some(i) = (self.seen.get()..lines.len()).find(|&i| lines[i].contains(needle)) {
                self.seen.set(i + 1);
                return lines[i].to_string();
            }
            assert!(
                Instant::now() < end,
                "sld sim never printed {needle:?}: {text}"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for SimProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A PNG whose header claims `width` × `height` pixels (and whose data is one pixel's): what a
/// decompression bomb looks like to a server that reads headers first.
pub fn png_claiming(width: u32, height: u32) -> Vec<u8> {
    let mut bytes = Vec::new();
    image::RgbImage::new(1, 1)
        .write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .unwrap();
    // The IHDR chunk: length at 8, type at 12, width and height at 16 and 20, CRC at 29.
    bytes[16..20].copy_from_slice(&width.to_be_bytes());
    bytes[20..24].copy_from_slice(&height.to_be_bytes());
    let crc = crc32(&bytes[12..29]);
    bytes[29..33].copy_from_slice(&crc.to_be_bytes());
    bytes
}

/// CRC-32 (ISO 3309), as PNG chunks carry it.
fn crc32(data: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in data {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

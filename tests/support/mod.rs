//! The real `sld` binary for tests: [`sld_stdout`] runs a command to success, and a real
//! `sld studio` process for the studio's tests is started on a free port, its address read
//! from what it prints, killed when dropped.

#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};

/// Runs `sld ARGS`, asserts it succeeded (its stderr as the message) and returns its stdout.
pub fn sld_stdout(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_sld"))
        .args(args)
        .output()
        .expect("sld runs");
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
}

impl Studio {
    pub fn start() -> Studio {
        let mut child = Command::new(env!("CARGO_BIN_EXE_sld"))
            .args(["studio", "--port", "0", "--quiet"])
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("sld studio starts");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let url = line
            .trim()
            .strip_prefix("studio: ")
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
            .trim_end_matches('/')
            .to_string();
        let host = url.trim_start_matches("http://").to_string();
        Studio { child, url, host }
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

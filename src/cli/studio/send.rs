//! Send: a drawing streamed to a GRBL laser by `sld engrave`'s own code (the same checks, the
//! same driver, the same stop procedure: feed hold, soft reset, laser off, a report with the
//! line to resume from), one job at a time, with hold, resume and stop from the page.
//!
//! The stream runs on a thread of its own, not on a request: a browser that goes away changes
//! nothing, the job runs on (or stops, by the stop procedure, on its own faults), and the page
//! asks `GET /api/send` when it comes back.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::IntoResponse;
use axum::response::sse::{KeepAlive, Sse};
use clap::Parser as _;
use serde::{Deserialize, Serialize};
use serde_json::json;
use sld::drawing::Drawing;
use sld::grbl::sim::Sim;
use sld::grbl::stream::{Event, StreamError};
use sld::machine::Kind;
use tokio::sync::watch;
use tokio_stream::StreamExt as _;
use tokio_stream::wrappers::WatchStream;

use super::draw::{self, option_args};
use super::machine::{LASER_OPTIONS, profile};
use super::{Failure, Shared, sse_event};

/// `sld stream` options the page may set.
const STREAM_OPTIONS: [&str; 4] = ["send-response", "unlock", "check", "on-error"];

/// The one job (running or last run) and the studio's own simulator.
#[derive(Default)]
pub struct Sender {
    run: Mutex<Option<Arc<Run>>>,
    sim: Mutex<Option<Sim>>,
}

struct Run {
    cancel: Arc<AtomicBool>,
    pause: Arc<AtomicBool>,
    status: watch::Sender<Status>,
}

/// What the page shows of a job.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Status {
    /// `connecting`, `running`, `held`, `done`, `stopped` or `failed`.
    state: &'static str,
    port: String,
    machine: String,
    acked: usize,
    total: usize,
    /// GRBL's own state from its last report.
    grbl: Option<String>,
    /// Work position, mm.
    position: Option<[f64; 3]>,
    elapsed_s: f64,
    eta_s: Option<f64>,
    errors: usize,
    /// The stop report or failure, and notes from the driver.
    message: String,
    /// Where `--from-line` resumes a stopped job.
    resume_at: Option<usize>,
    /// Whether hold, reset and laser off were confirmed after a stop.
    halted: bool,
}

impl Status {
    fn is_over(&self) -> bool {
        matches!(self.state, "done" | "stopped" | "failed")
    }
}

impl Sender {
    fn current(&self) -> Option<Arc<Run>> {
        self.run.lock().expect("run").clone()
    }

    /// Stops a running job by the stop procedure and waits (at most 20 s) for it to end: the
    /// studio does this before it exits.
    pub async fn stop_and_wait(&self) {
        let Some(run) = self.current() else {
            return;
        };
        run.cancel.store(true, Ordering::SeqCst);
        let mut rx = run.status.subscribe();
        let _ = tokio::time::timeout(Duration::from_secs(20), rx.wait_for(Status::is_over)).await;
    }
}

/// `GET /api/ports`: the system's serial ports and the studio's simulator.
pub async fn ports(State(studio): State<Shared>) -> Json<serde_json::Value> {
    let mut list: Vec<String> = serialport::available_ports()
        .map(|ports| ports.into_iter().map(|p| p.port_name).collect())
        .unwrap_or_default();
    if let Some(sim) = studio.send.sim.lock().expect("sim").as_ref() {
        list.push(sim.path().to_string());
    }
    Json(json!(list))
}

#[derive(Deserialize)]
pub struct SimRequest {
    machine: String,
    /// Device seconds per real second.
    time_scale: Option<f64>,
}

#[derive(clap::Parser)]
#[command(no_binary_name = true)]
struct SimLine {
    #[command(flatten)]
    args: crate::cli::sim::Args,
}

/// `POST /api/sim`: starts the studio's own virtual controller (as `sld sim` does) and answers
/// its port.
pub async fn start_sim(
    State(studio): State<Shared>,
    Json(request): Json<SimRequest>,
) -> Result<Json<serde_json::Value>, Failure> {
    profile(&request.machine)?;
    if studio
        .send
        .current()
        .is_some_and(|r| !r.status.borrow().is_over())
    {
        return Err(Failure(StatusCode::CONFLICT, "a job is running".into()));
    }
    let mut argv = vec!["--machine".to_string(), request.machine.clone()];
    if let Some(scale) = request.time_scale {
        argv.extend(["--time-scale".into(), scale.to_string()]);
    }
    let line = SimLine::try_parse_from(&argv).map_err(|e| Failure::bad(e.render()))?;
    let (sim, _) = crate::cli::sim::start(&line.args)?;
    let port = sim.path().to_string();
    *studio.send.sim.lock().expect("sim") = Some(sim);
    Ok(Json(json!({ "port": port })))
}

/// Whether `port` may be opened: a port the system lists, the studio's simulator, or a
/// pseudo-terminal (`sld sim` in another terminal prints `/dev/pts/N`).
fn allowed_port(studio: &Shared, port: &str) -> bool {
    let pts = port
        .strip_prefix("/dev/pts/")
        .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()));
    let ours = studio
        .send
        .sim
        .lock()
        .expect("sim")
        .as_ref()
        .is_some_and(|s| s.path() == port);
    let listed = serialport::available_ports()
        .map(|ports| ports.iter().any(|p| p.port_name == port))
        .unwrap_or(false);
    pts || ours || listed
}

#[derive(Deserialize)]
pub struct SendRequest {
    drawing: u64,
    machine: String,
    port: String,
    from_line: Option<usize>,
    #[serde(default)]
    options: serde_json::Map<String, serde_json::Value>,
    #[serde(default)]
    stream: serde_json::Map<String, serde_json::Value>,
}

#[derive(clap::Parser)]
#[command(no_binary_name = true)]
struct EngraveLine {
    #[command(flatten)]
    laser: crate::cli::laser::LaserArgs,
    #[command(flatten)]
    stream: crate::cli::stream::StreamArgs,
}

/// `POST /api/send`: checks the job and starts streaming it; 409 while another job runs.
pub async fn start(
    State(studio): State<Shared>,
    Json(request): Json<SendRequest>,
) -> Result<Json<Status>, Failure> {
    let profile = profile(&request.machine)?;
    profile.expect_kind(Kind::Laser).map_err(Failure::bad)?;
    if !allowed_port(&studio, &request.port) {
        return Err(Failure::bad(format!(
            "{:?} is not a serial port here",
            request.port
        )));
    }
    let path = draw::stored(&studio, request.drawing)?;
    let mut argv = vec!["--port".to_string(), request.port.clone()];
    if let Some(n) = request.from_line {
        argv.extend(["--from-line".into(), n.to_string()]);
    }
    argv.extend(option_args(&request.options, &LASER_OPTIONS)?);
    argv.extend(option_args(&request.stream, &STREAM_OPTIONS)?);
    let line = EngraveLine::try_parse_from(&argv).map_err(|e| Failure::bad(e.render()))?;
    let drawing = Drawing::read(&path).map_err(|e| Failure::bad(format!("{e}")))?;
    let text = line.laser.job(&drawing, &path, &profile)?;
    let prepared = crate::cli::stream::prepare(&text, &path, &profile, &line.stream)?;
    let mut slot = studio.send.run.lock().expect("run");
    if slot.as_ref().is_some_and(|r| !r.status.borrow().is_over()) {
        return Err(Failure(
            StatusCode::CONFLICT,
            "a job is running: one stream at a time".into(),
        ));
    }
    let status = Status {
        state: "connecting",
        port: request.port.clone(),
        machine: profile.name.clone(),
        total: prepared.lines(),
        ..Status::default()
    };
    let (tx, _) = watch::channel(status.clone());
    let run = Arc::new(Run {
        cancel: Arc::new(AtomicBool::new(false)),
        pause: Arc::new(AtomicBool::new(false)),
        status: tx,
    });
    *slot = Some(run.clone());
    drop(slot);
    std::thread::spawn(move || stream(prepared, &run));
    Ok(Json(status))
}

/// Streams on this thread's own runtime, publishing the driver's progress.
fn stream(prepared: crate::cli::stream::Prepared, run: &Run) {
    let runtime = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            run.status.send_modify(|s| {
                s.state = "failed";
                s.message = e.to_string();
            });
            return;
        }
    };
    let pause = run.pause.clone();
    let result = runtime.block_on(async {
        let mut events = |e: Event| {
            run.status.send_modify(|s| match e {
                Event::Notice(text) => s.message = text,
                Event::Progress(p) => {
                    s.state = if pause.load(Ordering::SeqCst) {
                        "held"
                    } else {
                        "running"
                    };
                    s.acked = p.acked;
                    s.total = p.total;
                    s.grbl = p.state.map(|g| format!("{g:?}"));
                    s.position = p.position;
                    s.elapsed_s = p.elapsed.as_secs_f64();
                    s.eta_s = p.eta.map(|d| d.as_secs_f64());
                    s.errors = p.errors;
                }
            });
        };
        prepared
            .run(run.cancel.clone(), Some(run.pause.clone()), &mut events)
            .await
    });
    run.status.send_modify(|s| match result {
        Ok((summary, machine)) => {
            s.state = "done";
            s.acked = summary.lines;
            s.errors = summary.errors.len();
            s.eta_s = Some(0.0);
            s.message = format!(
                "{} lines in {:.1} s on {}",
                summary.lines,
                summary.elapsed.as_secs_f64(),
                machine.version
            );
        }
        Err(e) => match e.downcast_ref::<StreamError>() {
            Some(StreamError::Stopped(stop)) => {
                s.state = "stopped";
                s.message = stop.to_string();
                s.resume_at = stop.resume_at;
                s.halted = stop.halted;
            }
            _ => {
                s.state = "failed";
                s.message = format!("{e:#}");
            }
        },
    });
}

/// `GET /api/send`: the job's state now (`none` before any).
pub async fn status(State(studio): State<Shared>) -> Json<serde_json::Value> {
    match studio.send.current() {
        Some(run) => Json(json!(*run.status.borrow())),
        None => Json(json!({ "state": "none" })),
    }
}

/// `GET /api/send/events`: the job's state each time it changes.
pub async fn events(State(studio): State<Shared>) -> Result<impl IntoResponse, Failure> {
    let run = studio
        .send
        .current()
        .ok_or_else(|| Failure::missing("job"))?;
    let stream =
        WatchStream::new(run.status.subscribe()).map(|status| sse_event(status.state, &status));
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()))
}

fn running(studio: &Shared) -> Result<Arc<Run>, Failure> {
    studio
        .send
        .current()
        .filter(|r| !r.status.borrow().is_over())
        .ok_or_else(|| Failure(StatusCode::CONFLICT, "no job is running".into()))
}

/// `POST /api/send/hold`: feed hold.
pub async fn hold(State(studio): State<Shared>) -> Result<Json<serde_json::Value>, Failure> {
    running(&studio)?.pause.store(true, Ordering::SeqCst);
    Ok(Json(json!({ "hold": true })))
}

/// `POST /api/send/resume`: cycle resume.
pub async fn resume(State(studio): State<Shared>) -> Result<Json<serde_json::Value>, Failure> {
    running(&studio)?.pause.store(false, Ordering::SeqCst);
    Ok(Json(json!({ "hold": false })))
}

/// `POST /api/send/stop`: the stop procedure (hold, soft reset, laser off, report).
pub async fn stop(State(studio): State<Shared>) -> Result<Json<serde_json::Value>, Failure> {
    running(&studio)?.cancel.store(true, Ordering::SeqCst);
    Ok(Json(json!({ "stopping": true })))
}

//! Send: a drawing streamed on the open connection by `sld engrave`'s own code (the same
//! checks, the same driver, the same stop procedure: feed hold, soft reset, laser off, a report
//! with the line to resume from), one job at a time, with hold, resume and stop from the page.
//!
//! A job is sent exactly as shown. `POST /api/job` makes the G-code from the drawing, the
//! machine and the options, and answers what will run (size and place on the bed, power,
//! speed, passes, estimate) with a hash of the G-code; `POST /api/send` makes it again and runs
//! it only if the hash is the same. A resume is an action on a stopped job: it names that job's
//! hash and its resume line, and nothing else resumes (a new drawing, machine or option gives
//! another hash, and a plain Send always streams from the first line). Frame traces the job's
//! bounding box with the laser off (M5, no M3/M4 anywhere), through the same checks.
//!
//! The stream runs on the connection's thread, not on a request: a browser that goes away
//! changes nothing, and the page asks `GET /api/send` when it comes back.

use std::sync::{Arc, Mutex};

use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::IntoResponse;
use axum::response::sse::{KeepAlive, Sse};
use clap::Parser as _;
use serde::{Deserialize, Serialize};
use serde_json::json;
use sha2::{Digest, Sha256};
use sld::drawing::Drawing;
use sld::grbl::job::Job;
use sld::grbl::session::{JobEvent, JobRun};
use sld::grbl::stream::{Event, JobPlan, LaserModeNeed, StreamError};
use sld::machine::{Kind, Profile};
use tokio::sync::watch;
use tokio_stream::StreamExt as _;
use tokio_stream::wrappers::WatchStream;

use super::lookup::profile;
use super::lookup::{option_args, stored};
use super::machine::{LASER_OPTIONS, WIRE_OPTIONS};
use super::{Failure, Shared, sse_event};

/// The last job (running or ended).
#[derive(Default)]
pub struct Sender {
    run: Mutex<Option<Arc<Run>>>,
}

struct Run {
    status: watch::Sender<Status>,
}

/// What the page shows of a job.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Status {
    /// `connecting`, `running`, `held`, `done`, `stopped` or `failed`.
    state: &'static str,
    /// `job` or `frame`.
    kind: &'static str,
    port: String,
    machine: String,
    drawing: u64,
    /// The G-code's hash: what a resume must match.
    hash: String,
    acked: usize,
    total: usize,
    /// Lines of the job file, and the line streaming began at (1 unless resumed).
    file_lines: usize,
    from_line: usize,
    /// GRBL's own state from its last report.
    grbl: Option<String>,
    /// Work position, mm.
    position: Option<[f64; 3]>,
    /// Feed (mm/min) and laser power (S) from the last report.
    feed: Option<f64>,
    power: Option<f64>,
    elapsed_s: f64,
    eta_s: Option<f64>,
    errors: usize,
    /// The stop report or failure, and notes from the driver.
    message: String,
    /// Where a resume of this stopped job starts.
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

    /// Stops a running job by the stop procedure and waits (at most 10 s) for it to end;
    /// answers its report (with the line to resume from) when it stopped. The studio does
    /// this on Ctrl-C.
    pub async fn stop_and_wait(&self, studio: &Shared) -> Option<String> {
        let run = self.current().filter(|r| !r.status.borrow().is_over())?;
        if let Ok(handle) = super::connection::handle(studio) {
            handle.stop();
        }
        let mut rx = run.status.subscribe();
        let _ = tokio::time::timeout(
            std::time::Duration::from_secs(10),
            rx.wait_for(Status::is_over),
        )
        .await;
        let s = run.status.borrow().clone();
        Some(format!("{} {}: {}", s.kind, s.state, s.message))
    }
}

/// `GET /api/ports`: the system's serial ports and the studio's simulator.
pub async fn ports(State(studio): State<Shared>) -> Json<serde_json::Value> {
    let mut list: Vec<String> = serialport::available_ports()
        .map(|ports| ports.into_iter().map(|p| p.port_name).collect())
        .unwrap_or_default();
    if let Some(sim) = studio.sim.lock().expect("sim").as_ref() {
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
/// its port. Refused while a connection is open to the one it replaces.
pub async fn start_sim(
    State(studio): State<Shared>,
    Json(request): Json<SimRequest>,
) -> Result<Json<serde_json::Value>, Failure> {
    profile(&request.machine)?;
    let scale = request.time_scale.unwrap_or(1.0);
    if !scale.is_finite() || !(0.01..=1000.0).contains(&scale) {
        return Err(Failure::bad("time_scale: between 0.01 and 1000"));
    }
    let ours = studio
        .sim
        .lock()
        .expect("sim")
        .as_ref()
        .map(|s| s.path().to_string());
    let on_ours = studio
        .connection
        .lock()
        .expect("connection")
        .as_ref()
        .is_some_and(|c| Some(c.session.snapshot().port) == ours);
    if on_ours {
        return Err(Failure(
            StatusCode::CONFLICT,
            "disconnect from the simulator first".into(),
        ));
    }
    let argv = vec![
        "--machine".to_string(),
        request.machine.clone(),
        "--time-scale".into(),
        scale.to_string(),
    ];
    let line = SimLine::try_parse_from(&argv).map_err(|e| Failure::bad(super::clap_message(&e)))?;
    let (sim, _) = crate::cli::sim::start(&line.args)?;
    let port = sim.path().to_string();
    *studio.sim.lock().expect("sim") = Some(sim);
    Ok(Json(json!({ "port": port })))
}

#[derive(Deserialize)]
pub struct JobRequest {
    drawing: u64,
    machine: String,
    #[serde(default)]
    options: serde_json::Map<String, serde_json::Value>,
    /// The hash `POST /api/job` answered: the job must be the one shown.
    hash: Option<String>,
    /// Resume the stopped job from its report's line.
    resume_from: Option<usize>,
}

#[derive(clap::Parser)]
#[command(no_binary_name = true)]
struct JobLine {
    #[command(flatten)]
    laser: crate::cli::laser::LaserArgs,
    #[command(flatten)]
    wire: crate::cli::wire::WireArgs,
}

/// A job made from a request: its G-code, checked, with what the page shows of it.
struct Made {
    profile: Profile,
    job: Job,
    hash: String,
    file_lines: usize,
    summary: serde_json::Value,
    /// What the job marks (machine mm, work coordinates): the laser's cuts, a plotter's
    /// pen-down moves, everything a bender moves through.
    marked: Option<([f64; 3], [f64; 3])>,
}

/// Makes the job a request names, as `sld export` would write it, checked as `sld engrave`
/// checks it (GRBL's rules, the bed).
async fn make(studio: &Shared, request: &JobRequest) -> Result<Made, Failure> {
    let profile = profile(&request.machine)?;
    let settings = profile.grbl.ok_or_else(|| {
        Failure::bad(format!(
            "{} is {} machine: export its file instead (Send is for GRBL lasers, plotters and benders)",
            profile.name,
            profile.kind.with_article()
        ))
    })?;
    let allowed: Vec<&str> = match profile.kind {
        Kind::Laser | Kind::Plotter => LASER_OPTIONS.to_vec(),
        _ => WIRE_OPTIONS.to_vec(),
    };
    let argv = option_args(&request.options, &allowed)?;
    let line = JobLine::try_parse_from(&argv).map_err(|e| Failure::bad(super::clap_message(&e)))?;
    let profile = line.laser.on_paper(profile).map_err(Failure::bad)?;
    let path = stored(studio, request.drawing)?;
    let drawing_id = request.drawing;
    let made = tokio::task::spawn_blocking(move || -> anyhow::Result<Made> {
        let drawing = Drawing::read(&path)?;
        let text = match profile.kind {
            Kind::Laser | Kind::Plotter => line.laser.job(&drawing, &path, &profile)?,
            _ => crate::cli::wire::gcode(&drawing, &profile, &line.laser, &line.wire)?,
        };
        let label = path
            .file_name()
            .map_or("drawing".into(), |n| n.to_string_lossy().into_owned());
        let job = Job::from_gcode(
            &text,
            std::path::Path::new(&label),
            &settings,
            profile.bed.as_ref(),
        )?;
        let mut hasher = Sha256::new();
        hasher.update(drawing_id.to_le_bytes());
        hasher.update(profile.name.as_bytes());
        hasher.update([0]);
        hasher.update(text.as_bytes());
        let hash: String = hasher
            .finalize()
            .iter()
            .take(12)
            .map(|b| format!("{b:02x}"))
            .collect();
        // A servo pen's spindle is on while it travels: its marks are its pen-down runs.
        let marked = if profile.kind == Kind::Plotter {
            let runs = sld::export::runs::marked_runs(&profile, &text);
            sld::export::runs::marked_bounds(&runs)
                .map(|(lo, hi)| ([lo[0], lo[1], 0.0], [hi[0], hi[1], 0.0]))
        } else {
            job.marked_bounds()
        };
        let summary = summary(&job, marked, &profile, &line.laser);
        Ok(Made {
            marked,
            file_lines: text.lines().count(),
            profile,
            job,
            hash,
            summary,
        })
    })
    .await
    .map_err(|e| Failure::from(anyhow::anyhow!("{e}")))??;
    Ok(made)
}

/// What will run: size and place (work coordinates of the job), power, speed, passes, mode,
/// estimate.
fn summary(
    job: &Job,
    marked: Option<([f64; 3], [f64; 3])>,
    profile: &Profile,
    laser: &crate::cli::laser::LaserArgs,
) -> serde_json::Value {
    let (lo, hi) = marked.unwrap_or(([0.0; 3], [0.0; 3]));
    let defaults = profile.laser;
    let power = laser
        .power
        .or(defaults.map(|l| l.power_percent))
        .unwrap_or(50.0);
    let feed = laser
        .feed
        .or(defaults.map(|l| l.feed_mm_min))
        .or(profile.plotter.map(|p| p.draw_feed_mm_min))
        .unwrap_or(1000.0);
    let spindle_max = profile.grbl.map_or(1000.0, |g| g.spindle_max);
    let laser_job = profile.kind == Kind::Laser;
    let on_bed = laser_job || profile.kind == Kind::Plotter;
    json!({
        "machine": profile.name,
        "kind": profile.kind.to_string(),
        // A bender's X is the wire it feeds, its Y the pin's angle: no size on a bed.
        "size_mm": on_bed.then_some([hi[0] - lo[0], hi[1] - lo[1]]),
        "wire_mm": (!on_bed).then_some(hi[0] - lo[0]),
        "from_mm": [lo[0], lo[1]],
        "to_mm": [hi[0], hi[1]],
        "bed_mm": profile.bed.map(|b| [b.width_mm, b.height_mm]),
        "power_percent": laser_job.then_some(power),
        "power_s": laser_job.then_some(power / 100.0 * spindle_max),
        "feed_mm_min": on_bed.then_some(feed),
        "passes": laser.passes,
        "arcs": laser.arcs,
        "mode": laser_job.then_some(if laser.constant_power { "M3" } else { "M4" }),
        "estimate_s": job.total_seconds,
        "lines": job.lines.len(),
    })
}

/// `POST /api/job`: what Send would run, and its hash.
pub async fn plan(
    State(studio): State<Shared>,
    Json(request): Json<JobRequest>,
) -> Result<Json<serde_json::Value>, Failure> {
    let made = make(&studio, &request).await?;
    let mut answer = made.summary;
    answer["hash"] = json!(made.hash);
    answer["file_lines"] = json!(made.file_lines);
    if let Some(c) = studio.connection.lock().expect("connection").as_ref() {
        let snap = c.session.snapshot();
        answer["port"] = json!(snap.port);
        answer["work_offset"] = json!(snap.work_offset);
    }
    Ok(Json(answer))
}

/// The frame of `job`: its bounding box at the job's work coordinates, traced with the laser
/// off (M5 and no M3/M4), at the job's feed within the machine's rates.
fn frame(made: &Made, feed: f64) -> Result<Job, Failure> {
    let (lo, hi) = made
        .marked
        .ok_or_else(|| Failure::bad("the job has no moves to frame"))?;
    let settings = made.profile.grbl.expect("GRBL machines only");
    let feed = feed.min(settings.max_rate_mm_min.x.min(settings.max_rate_mm_min.y));
    let n = sld::decimal::fixed3;
    // A plotter's pen goes up first (M5 does not lift a servo pen).
    let lift = sld::export::plotter::pen_up(&made.profile).unwrap_or_default();
    let text = format!(
        "G21 G90\nM5\n{lift}G0 X{x0} Y{y0}\nG1 X{x1} Y{y0} F{f}\nG1 X{x1} Y{y1}\nG1 X{x0} Y{y1}\nG1 X{x0} Y{y0}\nM5\n",
        x0 = n(lo[0]),
        y0 = n(lo[1]),
        x1 = n(hi[0]),
        y1 = n(hi[1]),
        f = n(feed)
    );
    Job::from_gcode(
        &text,
        std::path::Path::new("frame"),
        &settings,
        made.profile.bed.as_ref(),
    )
    .map_err(Failure::bad)
}

/// `POST /api/send`: runs the job shown (the hash must match), from its first line, or from
/// a stopped job's resume line when `resume_from` names it; 409 while something runs.
pub async fn start(
    State(studio): State<Shared>,
    Json(request): Json<JobRequest>,
) -> Result<Json<Status>, Failure> {
    launch(&studio, &request, "job").await
}

/// `POST /api/frame`: traces the job's bounding box with the laser off (a plotter's pen up).
pub async fn start_frame(
    State(studio): State<Shared>,
    Json(request): Json<JobRequest>,
) -> Result<Json<Status>, Failure> {
    if request.resume_from.is_some() {
        return Err(Failure::bad("a frame always runs whole"));
    }
    launch(&studio, &request, "frame").await
}

async fn launch(
    studio: &Shared,
    request: &JobRequest,
    kind: &'static str,
) -> Result<Json<Status>, Failure> {
    let made = make(studio, request).await?;
    let Some(hash) = &request.hash else {
        return Err(Failure::bad(
            "confirm the job first: POST /api/job answers what will run and its hash",
        ));
    };
    if *hash != made.hash {
        return Err(Failure(
            StatusCode::CONFLICT,
            "the job changed since it was shown (drawing, machine or options): look at it \
             again before sending"
                .into(),
        ));
    }
    let (handle, port, machine) = {
        let slot = studio.connection.lock().expect("connection");
        let c = slot
            .as_ref()
            .ok_or_else(|| Failure(StatusCode::CONFLICT, "connect to the machine first".into()))?;
        (
            (*c.session).clone(),
            c.session.snapshot().port,
            c.machine.name.clone(),
        )
    };
    if machine != made.profile.name {
        return Err(Failure::bad(format!(
            "connected as {machine}; this job is for {}: connect as that machine",
            made.profile.name
        )));
    }
    let from_line = match request.resume_from {
        None => None,
        Some(n) => {
            let last = studio.send.current().map(|r| r.status.borrow().clone());
            let resumable = last.as_ref().is_some_and(|s| {
                s.state == "stopped"
                    && s.kind == "job"
                    && s.hash == made.hash
                    && s.resume_at == Some(n)
            });
            if !resumable {
                return Err(Failure(
                    StatusCode::CONFLICT,
                    format!(
                        "line {n} is not where the last stopped job resumes (same drawing, \
                         machine and options, from its report's line)"
                    ),
                ));
            }
            Some(n)
        }
    };
    let job = if kind == "frame" {
        let feed = made.summary["feed_mm_min"].as_f64().unwrap_or(1000.0);
        frame(&made, feed)?
    } else {
        made.job
    };
    let mut slot = studio.send.run.lock().expect("run");
    if slot.as_ref().is_some_and(|r| !r.status.borrow().is_over()) {
        return Err(Failure(
            StatusCode::CONFLICT,
            "a job is running: one stream at a time".into(),
        ));
    }
    let status = Status {
        state: "connecting",
        kind,
        port,
        machine,
        drawing: request.drawing,
        hash: made.hash.clone(),
        total: job.lines.len(),
        file_lines: if kind == "frame" {
            job.lines.len()
        } else {
            made.file_lines
        },
        from_line: from_line.unwrap_or(1),
        ..Status::default()
    };
    let (tx, _) = watch::channel(status.clone());
    let run = Arc::new(Run { status: tx });
    let events = {
        let run = run.clone();
        Box::new(move |e: JobEvent| publish(&run, e))
    };
    let laser_mode = LaserModeNeed::of(&made.profile, &job);
    handle
        .run_job(JobRun {
            job,
            plan: JobPlan {
                from_line,
                bed: made.profile.bed,
                laser_mode,
            },
            kind,
            events,
        })
        .map_err(|why| Failure(StatusCode::CONFLICT, why))?;
    *slot = Some(run);
    Ok(Json(status))
}

/// The driver's progress into the job's status.
fn publish(run: &Run, event: JobEvent) {
    run.status.send_modify(|s| match event {
        JobEvent::Started(_) => s.state = "running",
        JobEvent::Driver(Event::Notice(text)) => s.message = text,
        JobEvent::Driver(Event::Progress(p)) => {
            let held = p
                .state
                .is_some_and(|g| matches!(g, sld::grbl::protocol::State::Hold(_)));
            s.state = if held { "held" } else { "running" };
            s.acked = p.acked;
            s.total = p.total;
            s.grbl = p.state.map(|g| format!("{g:?}"));
            s.position = p.position;
            s.feed = p.report.as_ref().and_then(|r| r.feed);
            s.power = p.report.as_ref().and_then(|r| r.spindle);
            s.elapsed_s = p.elapsed.as_secs_f64();
            s.eta_s = p.eta.map(|d| d.as_secs_f64());
            s.errors = p.errors;
        }
        JobEvent::Finished(Ok(summary)) => {
            s.state = "done";
            s.acked = summary.lines;
            s.errors = summary.errors.len();
            s.eta_s = Some(0.0);
            s.message = format!(
                "{} lines in {}",
                summary.lines,
                crate::cli::hms(summary.elapsed.as_secs_f64())
            );
        }
        JobEvent::Finished(Err(StreamError::Stopped(stop))) => {
            s.state = "stopped";
            s.message = stop.to_string();
            // A frame is traced again whole, never resumed.
            s.resume_at = stop.resume_at.filter(|_| s.kind == "job");
            s.halted = stop.halted;
        }
        JobEvent::Finished(Err(e)) => {
            s.state = "failed";
            s.message = e.to_string();
        }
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

fn running(studio: &Shared) -> Result<sld::grbl::session::Handle, Failure> {
    let live = studio
        .send
        .current()
        .is_some_and(|r| !r.status.borrow().is_over());
    if !live {
        return Err(Failure(StatusCode::CONFLICT, "no job is running".into()));
    }
    super::connection::handle(studio)
}

/// `POST /api/send/hold`: feed hold.
pub async fn hold(State(studio): State<Shared>) -> Result<Json<serde_json::Value>, Failure> {
    running(&studio)?.hold(true);
    Ok(Json(json!({ "hold": true })))
}

/// `POST /api/send/resume`: cycle resume.
pub async fn resume(State(studio): State<Shared>) -> Result<Json<serde_json::Value>, Failure> {
    running(&studio)?.hold(false);
    Ok(Json(json!({ "hold": false })))
}

/// `POST /api/send/stop`: the stop procedure (hold, soft reset, laser off, report) on
/// whatever the machine is doing: a job, a frame, a jog or homing.
pub async fn stop(State(studio): State<Shared>) -> Result<Json<serde_json::Value>, Failure> {
    super::connection::handle(&studio)?.stop();
    Ok(Json(json!({ "stopping": true })))
}

//! The control panel's connection: connect and disconnect (the connection lives in the server,
//! so it survives a reload and the page asks which port it is on), live status, the console,
//! jog, home, unlock, work origin and overrides, all through [`sld::grbl::session`] and its
//! driver.

use std::time::Duration;

use axum::Json;
use axum::extract::{Query, State};
use axum::http::StatusCode;
use axum::response::IntoResponse;
use axum::response::sse::{KeepAlive, Sse};
use serde::Deserialize;
use serde_json::json;
use sld::grbl::protocol::State as GrblState;
use sld::grbl::session::{Handle, Op, Phase, Session, SessionConfig, Snapshot};
use sld::grbl::stream::StreamOptions;
use sld::machine::Profile;
use tokio_stream::StreamExt as _;
use tokio_stream::wrappers::WatchStream;

use super::lookup::{allowed_port, profile};
use super::{Failure, Shared, sse_event};

/// The open connection and the machine it was opened for.
pub struct Connection {
    pub session: Session,
    pub machine: Profile,
}

/// The override bytes the page may send, by name.
const OVERRIDES: [(&str, u8); 10] = [
    ("feed-reset", 0x90),
    ("feed+10", 0x91),
    ("feed-10", 0x92),
    ("feed+1", 0x93),
    ("feed-1", 0x94),
    ("power-reset", 0x99),
    ("power+10", 0x9A),
    ("power-10", 0x9B),
    ("power+1", 0x9C),
    ("power-1", 0x9D),
];

/// Jog feeds above this are taken as typing errors.
const JOG_FEED_LIMIT: f64 = 100_000.0;

fn state_name(s: GrblState) -> String {
    match s {
        GrblState::Hold(n) => format!("Hold:{n}"),
        GrblState::Door(n) => format!("Door:{n}"),
        other => format!("{other:?}"),
    }
}

/// The snapshot as the page reads it, with the console entries after `since`.
pub fn snapshot_json(machine: &Profile, s: &Snapshot, since: u64) -> serde_json::Value {
    let status = s.status.as_ref();
    let phase = match s.phase {
        Phase::Connecting => "connecting",
        Phase::Connected => "connected",
        Phase::Closed => "closed",
    };
    let console: Vec<_> = s
        .console
        .iter()
        .filter(|e| e.seq > since)
        .map(|e| json!({ "seq": e.seq, "dir": e.direction.to_string(), "text": e.text, "meaning": e.meaning }))
        .collect();
    let homing = s
        .settings
        .map_or(machine.grbl.is_some_and(|g| g.homing), |settings| {
            settings.homing
        });
    json!({
        "phase": phase,
        "port": s.port,
        "machine": machine.name,
        "kind": machine.kind.to_string(),
        "version": s.version,
        "state": status.and_then(|st| st.state).map(state_name),
        "mpos": s.machine_position(),
        "wpos": s.work_position(),
        "wco": s.work_offset,
        "buffer": status.and_then(|st| st.buffer),
        "feed": status.and_then(|st| st.feed),
        "power": status.and_then(|st| st.spindle),
        "overrides": status.and_then(|st| st.overrides),
        "busy": s.busy,
        "homing": homing,
        "spindle_max": s.settings.map(|g| g.spindle_max),
        "console": console,
        "message": s.message,
    })
}

#[derive(Deserialize)]
pub struct ConnectRequest {
    port: String,
    machine: String,
}

/// `POST /api/connect`: opens the port for `machine` (a GRBL laser or bender), closing the
/// connection before (refused while it runs a job).
pub async fn connect(
    State(studio): State<Shared>,
    Json(request): Json<ConnectRequest>,
) -> Result<Json<serde_json::Value>, Failure> {
    let machine = profile(&request.machine)?;
    let settings = machine.grbl.ok_or_else(|| {
        Failure::bad(format!(
            "{} is {} machine: it takes files, not a serial stream",
            machine.name,
            machine.kind.with_article()
        ))
    })?;
    if !allowed_port(&studio, &request.port) {
        return Err(Failure::bad(format!(
            "{:?} is not a serial port here",
            request.port
        )));
    }
    let old = {
        let mut slot = studio.connection.lock().expect("connection");
        if slot
            .as_ref()
            .is_some_and(|c| c.session.snapshot().busy.is_some())
        {
            return Err(Failure(
                StatusCode::CONFLICT,
                "the machine is busy: stop it before connecting elsewhere".into(),
            ));
        }
        slot.take()
    };
    if let Some(old) = old {
        tokio::task::spawn_blocking(move || old.session.close())
            .await
            .ok();
    }
    let session = Session::open(SessionConfig {
        port: request.port.clone(),
        baud: settings.baud,
        settings,
        bed: machine.bed,
        options: StreamOptions::default(),
    });
    let mut rx = session.subscribe();
    let _ = tokio::time::timeout(
        Duration::from_secs(12),
        rx.wait_for(|s| s.phase != Phase::Connecting),
    )
    .await;
    let snap = session.snapshot();
    let answer = snapshot_json(&machine, &snap, 0);
    if snap.phase == Phase::Connected {
        *studio.connection.lock().expect("connection") = Some(Connection { session, machine });
        Ok(Json(answer))
    } else {
        let why = if snap.phase == Phase::Connecting {
            "no GRBL controller answered in 12 s".to_string()
        } else {
            snap.message
        };
        tokio::task::spawn_blocking(move || session.close())
            .await
            .ok();
        Err(Failure(StatusCode::BAD_GATEWAY, why))
    }
}

/// `POST /api/disconnect`: stops whatever runs (the stop procedure) and closes the port.
pub async fn disconnect(State(studio): State<Shared>) -> Json<serde_json::Value> {
    let old = studio.connection.lock().expect("connection").take();
    if let Some(old) = old {
        tokio::task::spawn_blocking(move || old.session.close())
            .await
            .ok();
    }
    Json(json!({ "phase": "closed" }))
}

#[derive(Deserialize)]
pub struct Since {
    #[serde(default)]
    since: u64,
}

/// `GET /api/connection?since=N`: the connection now (`none` when there is none), with the
/// console lines after N.
pub async fn status(
    State(studio): State<Shared>,
    Query(q): Query<Since>,
) -> Json<serde_json::Value> {
    match studio.connection.lock().expect("connection").as_ref() {
        Some(c) => Json(snapshot_json(&c.machine, &c.session.snapshot(), q.since)),
        None => Json(json!({ "phase": "none" })),
    }
}

/// `GET /api/connection/events`: the connection each time it changes (at most 5 a second),
/// each console line once.
pub async fn events(State(studio): State<Shared>) -> Result<impl IntoResponse, Failure> {
    let (rx, machine) = {
        let slot = studio.connection.lock().expect("connection");
        let c = slot
            .as_ref()
            .ok_or_else(|| Failure::missing("connection"))?;
        (c.session.subscribe(), c.machine.clone())
    };
    let mut since = 0;
    let stream =
        tokio_stream::StreamExt::throttle(WatchStream::new(rx), Duration::from_millis(200)).map(
            move |snap| {
                let value = snapshot_json(&machine, &snap, since);
                since = snap.console.back().map_or(since, |e| e.seq);
                sse_event("connection", &value)
            },
        );
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()))
}

/// The open connection's handle (taken out of the lock: requests are awaited).
pub fn handle(studio: &Shared) -> Result<Handle, Failure> {
    let slot = studio.connection.lock().expect("connection");
    slot.as_ref()
        .map(|c| (*c.session).clone())
        .ok_or_else(|| Failure(StatusCode::CONFLICT, "not connected".into()))
}

/// Runs one operation on the open connection.
async fn run_op(studio: &Shared, op: Op) -> Result<Json<serde_json::Value>, Failure> {
    let handle = handle(studio)?;
    match handle.request(op).await {
        Ok(answer) => Ok(Json(json!({ "answer": answer }))),
        Err(why) => Err(Failure(StatusCode::CONFLICT, why)),
    }
}

#[derive(Deserialize)]
pub struct ConsoleRequest {
    line: String,
}

/// `POST /api/console`: one line to the controller, checked first (GRBL's rules in its
/// current modes, and the bed).
pub async fn console(
    State(studio): State<Shared>,
    Json(request): Json<ConsoleRequest>,
) -> Result<Json<serde_json::Value>, Failure> {
    let line = request.line.trim();
    if line.len() > 80 || !line.is_ascii() || line.contains(['\n', '\r']) {
        return Err(Failure::bad(
            "a console line is one line of at most 80 ASCII characters (GRBL's limit)",
        ));
    }
    if line.bytes().any(|b| b.is_ascii_control() || b >= 0x80) {
        return Err(Failure::bad("control characters go through the buttons"));
    }
    run_op(&studio, Op::Line(line.to_string())).await
}

#[derive(Deserialize)]
pub struct JogRequest {
    /// Step jog: mm in X and Y.
    #[serde(default)]
    dx: f64,
    #[serde(default)]
    dy: f64,
    /// Continuous jog towards the bed's edge: signs of X and Y (kept alive by `/api/jog/keep`).
    direction: Option<[i8; 2]>,
    feed: f64,
}

/// `POST /api/jog`: a step jog, or a continuous one with `direction`.
pub async fn jog(
    State(studio): State<Shared>,
    Json(request): Json<JogRequest>,
) -> Result<Json<serde_json::Value>, Failure> {
    if !request.feed.is_finite() || request.feed <= 0.0 || request.feed > JOG_FEED_LIMIT {
        return Err(Failure::bad(format!(
            "jog feed {}: give mm/min between 0 and {JOG_FEED_LIMIT}",
            request.feed
        )));
    }
    let op = match request.direction {
        Some(direction) => {
            if direction.iter().any(|d| !(-1..=1).contains(d)) || direction == [0, 0] {
                return Err(Failure::bad("jog direction: -1, 0 or 1 for X and Y"));
            }
            Op::JogHold {
                direction,
                feed: request.feed,
            }
        }
        None => {
            let ok = |v: f64| v.is_finite() && v.abs() <= 1000.0;
            if !ok(request.dx) || !ok(request.dy) || (request.dx == 0.0 && request.dy == 0.0) {
                return Err(Failure::bad("jog step: X and Y in mm, at most 1000"));
            }
            Op::Jog {
                delta: [request.dx, request.dy],
                feed: request.feed,
            }
        }
    };
    run_op(&studio, op).await
}

/// `POST /api/jog/keep`: keeps a continuous jog going.
pub async fn jog_keep(State(studio): State<Shared>) -> Result<Json<serde_json::Value>, Failure> {
    run_op(&studio, Op::JogKeep).await
}

/// `POST /api/jog/cancel`: 0x85.
pub async fn jog_cancel(State(studio): State<Shared>) -> Result<Json<serde_json::Value>, Failure> {
    run_op(&studio, Op::JogCancel).await
}

/// `POST /api/home`: `$H` (machines with homing).
pub async fn home(State(studio): State<Shared>) -> Result<Json<serde_json::Value>, Failure> {
    run_op(&studio, Op::Home).await
}

/// `POST /api/unlock`: `$X`.
pub async fn unlock(State(studio): State<Shared>) -> Result<Json<serde_json::Value>, Failure> {
    run_op(&studio, Op::Unlock).await
}

/// `POST /api/origin`: the head's position becomes the work origin (`G10 L20 P1 X0 Y0`).
pub async fn origin(State(studio): State<Shared>) -> Result<Json<serde_json::Value>, Failure> {
    run_op(&studio, Op::SetOrigin).await
}

#[derive(Deserialize)]
pub struct OverrideRequest {
    /// One of [`OVERRIDES`]' names.
    name: String,
}

/// `POST /api/override`: a feed or laser power override (GRBL's realtime bytes), during a job
/// or not.
pub async fn set_override(
    State(studio): State<Shared>,
    Json(request): Json<OverrideRequest>,
) -> Result<Json<serde_json::Value>, Failure> {
    let Some(&(_, byte)) = OVERRIDES.iter().find(|(n, _)| *n == request.name) else {
        let names: Vec<&str> = OVERRIDES.iter().map(|(n, _)| *n).collect();
        return Err(Failure::bad(format!(
            "override {:?}: one of {}",
            request.name,
            names.join(", ")
        )));
    };
    handle(&studio)?
        .override_byte(byte)
        .map_err(|why| Failure(StatusCode::CONFLICT, why))?;
    Ok(Json(json!({ "sent": request.name })))
}

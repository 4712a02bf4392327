//! A connection to a GRBL controller that stays open between jobs: the studio's control panel.
//!
//! One thread owns the port and a [`Driver`] on it. Between jobs it polls `?` at 5 Hz, keeps
//! every line the controller sends for the console, and takes requests: a console line, a jog,
//! homing, unlocking, setting the work origin, a job (or a frame, which is a job at laser off).
//! A job runs through [`Driver::stream_job`], the same code as `sld engrave`, with its safety
//! stops. Hold, resume, Stop and the overrides do not wait for the thread: they are flags and a
//! byte queue the driver reads every 10 ms, during a job or not.
//!
//! Nothing leaves the bed: a jog is clamped to it (in machine coordinates, from the last
//! status report), a console line is run through GRBL's parser model in the controller's own
//! modal state (read with `$G` and `$#` just before) and refused if it would move off the
//! bed, and a job is refused if its bounds plus the machine's work offset leave it. A
//! continuous jog needs a keep-alive from the page every few hundred milliseconds; without one
//! it is cancelled (0x85), so a browser that goes away cannot leave the head running.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::{mpsc, oneshot, watch};

use super::job::Job;
use super::link::Link;
use super::protocol::{Response, State, Status, alarm_meaning, error_meaning};
use super::stream::{Driver, Event, JobPlan, Machine, StreamError, StreamOptions, Summary};
use crate::gcode::interpret::MachineState;
use crate::gcode::parse::{Line, parse_line};
use crate::machine::{Bed, GrblSettings};

/// Console lines kept.
const CONSOLE_LINES: usize = 300;
/// A continuous jog without a keep-alive for this long is cancelled.
const JOG_KEEPALIVE: Duration = Duration::from_millis(700);
/// How long `$H` may take before the session gives up on it (and stops the machine).
const HOMING_TIMEOUT: Duration = Duration::from_secs(90);

/// Where to connect and what the machine is.
#[derive(Debug, Clone)]
pub struct SessionConfig {
    pub port: String,
    pub baud: u32,
    /// The profile's settings (the machine's `$$` replaces them once read).
    pub settings: GrblSettings,
    /// The bed jogs, console moves and jobs must stay on (machine coordinates from 0).
    pub bed: Option<Bed>,
    pub options: StreamOptions,
}

/// Where the connection is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Connecting,
    Connected,
    /// The port closed, failed or was disconnected; `Snapshot::message` says why.
    Closed,
}

/// One console line.
#[derive(Debug, Clone, PartialEq)]
pub struct ConsoleEntry {
    /// Counts up from 1 over the session: the page asks for what is newer than it has.
    pub seq: u64,
    /// `>` sent, `<` received, `!` a note of sld's own (a refusal, a stop).
    pub direction: char,
    pub text: String,
    /// What an `error:N` or `ALARM:N` means.
    pub meaning: Option<String>,
}

/// What the page shows of the connection.
#[derive(Debug, Clone)]
pub struct Snapshot {
    pub phase: Phase,
    pub port: String,
    pub version: Option<String>,
    /// The machine's settings as read from its `$$`.
    pub settings: Option<GrblSettings>,
    pub status: Option<Status>,
    /// Work less machine coordinates.
    pub work_offset: [f64; 3],
    /// What the controller is doing for the page: `job`, `frame`, `home`, `jog` or none.
    pub busy: Option<&'static str>,
    pub console: VecDeque<ConsoleEntry>,
    pub message: String,
}

impl Snapshot {
    /// Machine position from the last report (MPos, or WPos plus the offset).
    pub fn machine_position(&self) -> Option<[f64; 3]> {
        let s = self.status.as_ref()?;
        s.machine_position.or_else(|| {
            s.work_position
                .map(|w| [0, 1, 2].map(|i| w[i] + self.work_offset[i]))
        })
    }

    /// Work position from the last report.
    pub fn work_position(&self) -> Option<[f64; 3]> {
        let s = self.status.as_ref()?;
        s.work_position.or_else(|| {
            s.machine_position
                .map(|m| [0, 1, 2].map(|i| m[i] - self.work_offset[i]))
        })
    }
}

/// What the session thread is asked to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Op {
    /// A console line, G-code or `$` command.
    Line(String),
    /// A jog by this much (mm, X and Y), at `feed` mm/min, clamped to the bed.
    Jog {
        delta: [f64; 2],
        feed: f64,
    },
    /// A jog towards the bed's edge in `direction` (signs of X and Y) while the page keeps it
    /// alive with [`Op::JogKeep`].
    JogHold {
        direction: [i8; 2],
        feed: f64,
    },
    JogKeep,
    /// Jog cancel (0x85).
    JogCancel,
    /// `$H`.
    Home,
    /// `$X`.
    Unlock,
    /// `G10 L20 P1 X0 Y0`: the head's position becomes the work origin.
    SetOrigin,
}

/// What a job reports as it runs.
#[derive(Debug)]
pub enum JobEvent {
    /// The controller was found ready: the job starts streaming.
    Started(Machine),
    Driver(Event),
    Finished(Result<Summary, StreamError>),
}

/// A job for the session: checked lines, how to run them, and where its progress goes.
pub struct JobRun {
    pub job: Job,
    pub plan: JobPlan,
    /// `job` or `frame`, for the page.
    pub kind: &'static str,
    pub events: Box<dyn FnMut(JobEvent) + Send>,
}

enum Request {
    Op(Op, oneshot::Sender<Result<String, String>>),
    Run(Box<JobRun>),
    Close,
}

/// The flags and queue the driver reads every 10 ms.
#[derive(Clone, Default)]
struct Controls {
    cancel: Arc<AtomicBool>,
    pause: Arc<AtomicBool>,
    realtime: Arc<Mutex<VecDeque<u8>>>,
}

/// An open connection (its thread runs until [`Session::close`] or the port goes). It derefs
/// to its [`Handle`].
pub struct Session {
    handle: Handle,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// What talks to the session thread; cheap to clone, usable without holding the session.
#[derive(Clone)]
pub struct Handle {
    requests: mpsc::UnboundedSender<Request>,
    snapshot: watch::Receiver<Snapshot>,
    controls: Controls,
}

impl std::ops::Deref for Session {
    type Target = Handle;

    fn deref(&self) -> &Handle {
        &self.handle
    }
}

impl Session {
    /// Starts connecting to `config.port`; the snapshot says when it is connected or why not.
    pub fn open(config: SessionConfig) -> Session {
        let (tx, rx) = mpsc::unbounded_channel();
        let (snap_tx, snapshot) = watch::channel(Snapshot {
            phase: Phase::Connecting,
            port: config.port.clone(),
            version: None,
            settings: None,
            status: None,
            work_offset: [0.0; 3],
            busy: None,
            console: VecDeque::new(),
            message: String::new(),
        });
        let controls = Controls::default();
        let thread = {
            let controls = controls.clone();
            std::thread::spawn(move || {
                let runtime = match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(r) => r,
                    Err(e) => {
                        snap_tx.send_modify(|s| {
                            s.phase = Phase::Closed;
                            s.message = e.to_string();
                        });
                        return;
                    }
                };
                runtime.block_on(Worker::run(config, controls, rx, snap_tx));
            })
        };
        Session {
            handle: Handle {
                requests: tx,
                snapshot,
                controls,
            },
            thread: Some(thread),
        }
    }

    /// Stops whatever runs by the stop procedure, closes the port and waits for the thread.
    pub fn close(mut self) {
        self.shut();
    }

    fn shut(&mut self) {
        if self.handle.snapshot.borrow().busy.is_some() {
            self.handle.stop();
        }
        let _ = self.handle.requests.send(Request::Close);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        self.shut();
    }
}

impl Handle {
    pub fn snapshot(&self) -> Snapshot {
        self.snapshot.borrow().clone()
    }

    pub fn subscribe(&self) -> watch::Receiver<Snapshot> {
        self.snapshot.clone()
    }

    fn usable(&self) -> Result<(), String> {
        let s = self.snapshot.borrow();
        match s.phase {
            Phase::Connected => Ok(()),
            Phase::Connecting => Err("still connecting".into()),
            Phase::Closed => Err(format!("not connected: {}", s.message)),
        }
    }

    /// Runs `op` and answers what came of it (the controller's answer, or why it was refused).
    pub async fn request(&self, op: Op) -> Result<String, String> {
        self.usable()?;
        let busy = self.snapshot.borrow().busy;
        let allowed_while_busy = matches!(op, Op::JogKeep | Op::JogCancel)
            || (busy == Some("jog") && matches!(op, Op::Jog { .. } | Op::JogHold { .. }));
        if let Some(what) = busy.filter(|_| !allowed_while_busy) {
            return Err(format!(
                "the machine is busy ({what}): only hold, resume, stop and overrides now"
            ));
        }
        let (tx, rx) = oneshot::channel();
        self.requests
            .send(Request::Op(op, tx))
            .map_err(|_| "the connection is closed".to_string())?;
        rx.await
            .unwrap_or_else(|_| Err("the connection closed".into()))
    }

    /// Starts a job; its progress goes to `run.events`. Refused while anything else runs.
    pub fn run_job(&self, run: JobRun) -> Result<(), String> {
        self.usable()?;
        if let Some(what) = self.snapshot.borrow().busy {
            return Err(format!("the machine is busy ({what})"));
        }
        self.requests
            .send(Request::Run(Box::new(run)))
            .map_err(|_| "the connection is closed".to_string())
    }

    /// Feed hold (`true`) or cycle resume (`false`) of the running job.
    pub fn hold(&self, hold: bool) {
        self.controls.pause.store(hold, Ordering::SeqCst);
    }

    /// The stop procedure on whatever runs: feed hold, soft reset (laser off), a report.
    pub fn stop(&self) {
        self.controls.cancel.store(true, Ordering::SeqCst);
    }

    /// A feed (0x90–0x94) or spindle/laser power (0x99–0x9D) override byte.
    pub fn override_byte(&self, byte: u8) -> Result<(), String> {
        if !matches!(byte, 0x90..=0x94 | 0x99..=0x9D) {
            return Err(format!("0x{byte:02X} is not a feed or power override"));
        }
        self.usable()?;
        self.controls
            .realtime
            .lock()
            .expect("realtime queue")
            .push_back(byte);
        Ok(())
    }
}

/// The session thread's state.
struct Worker {
    config: SessionConfig,
    controls: Controls,
    snapshot: watch::Sender<Snapshot>,
    seq: u64,
    version: String,
    settings: GrblSettings,
    /// A continuous jog runs until this instant unless kept alive.
    jog_until: Option<Instant>,
}

impl Worker {
    async fn run(
        config: SessionConfig,
        controls: Controls,
        mut requests: mpsc::UnboundedReceiver<Request>,
        snapshot: watch::Sender<Snapshot>,
    ) {
        let serial = {
            use tokio_serial::SerialPortBuilderExt as _;
            tokio_serial::new(&config.port, config.baud)
                .timeout(Duration::from_millis(100))
                .open_native_async()
        };
        let serial = match serial {
            Ok(s) => s,
            Err(e) => {
                snapshot.send_modify(|s| {
                    s.phase = Phase::Closed;
                    s.message = format!("{}: cannot open the serial port: {e}", config.port);
                });
                return;
            }
        };
        let mut link = Link::new(serial, config.options.timeout);
        let mut driver = Driver::new(&mut link, config.options.clone(), controls.cancel.clone())
            .with_pause(controls.pause.clone())
            .with_realtime(controls.realtime.clone());
        let mut worker = Worker {
            settings: config.settings,
            config,
            controls,
            snapshot,
            seq: 0,
            version: String::new(),
            jog_until: None,
        };
        match driver.open(&worker.settings).await {
            Ok(machine) => {
                worker.version = machine.version.clone();
                worker.settings = machine.settings;
                worker.snapshot.send_modify(|s| {
                    s.phase = Phase::Connected;
                    s.version = Some(machine.version);
                    s.settings = Some(machine.settings);
                    s.work_offset = machine.work_offset;
                });
                worker.publish(&driver);
            }
            Err(e) => return worker.closed(&e.to_string()),
        }
        let why = worker.serve(&mut driver, &mut requests).await;
        // A job or jog may be running: stop it before the port closes.
        if worker.snapshot.borrow().busy.is_some() || worker.moving(&driver) {
            driver.halt().await;
        }
        worker.closed(&why);
    }

    fn closed(&self, why: &str) {
        self.snapshot.send_modify(|s| {
            s.phase = Phase::Closed;
            s.busy = None;
            s.message = why.to_string();
        });
    }

    fn note(&mut self, direction: char, text: &str, meaning: Option<String>) {
        self.seq += 1;
        let entry = ConsoleEntry {
            seq: self.seq,
            direction,
            text: text.to_string(),
            meaning,
        };
        self.snapshot.send_modify(|s| {
            s.console.push_back(entry);
            while s.console.len() > CONSOLE_LINES {
                s.console.pop_front();
            }
        });
    }

    /// Logs what the controller said (status reports are shown, not logged).
    fn heard(&mut self, response: &Response) {
        let (text, meaning) = match response {
            Response::Status(_) => return,
            Response::Ok => ("ok".to_string(), None),
            Response::Error(code) => (format!("error:{code}"), Some(error_meaning(*code).into())),
            Response::Alarm(code) => (format!("ALARM:{code}"), Some(alarm_meaning(*code).into())),
            Response::Banner { version } => (
                format!("Grbl {version}"),
                Some("the controller (re)started".into()),
            ),
            Response::Message { kind, text } => (format!("[{kind}:{text}]"), None),
            Response::Setting { number, value } => (format!("${number}={value}"), None),
            Response::Other(text) => (text.clone(), None),
        };
        self.note('<', &text, meaning);
    }

    fn publish(&self, driver: &Driver<'_>) {
        let status = driver.status().cloned();
        let offset = driver.work_offset();
        self.snapshot.send_modify(|s| {
            s.status = status;
            s.work_offset = offset;
        });
    }

    /// Whether the last report showed the head moving (a job's hold is `busy`).
    fn moving(&self, driver: &Driver<'_>) -> bool {
        driver
            .status()
            .and_then(|s| s.state)
            .is_some_and(|s| matches!(s, State::Run | State::Jog | State::Home | State::Hold(1)))
    }

    /// The loop between jobs. Returns why the connection ended.
    async fn serve(
        &mut self,
        driver: &mut Driver<'_>,
        requests: &mut mpsc::UnboundedReceiver<Request>,
    ) -> String {
        let mut last_publish = Instant::now();
        loop {
            if self.controls.cancel.swap(false, Ordering::SeqCst) {
                self.stop_here(driver).await;
            }
            if self.jog_until.is_some_and(|t| Instant::now() > t) {
                self.jog_until = None;
                self.note(
                    '!',
                    "jog cancelled: the page stopped keeping it alive",
                    None,
                );
                if let Err(why) = driver.realtime(&[0x85]).await {
                    return why;
                }
            }
            let queued: Vec<u8> = self
                .controls
                .realtime
                .lock()
                .expect("realtime queue")
                .drain(..)
                .collect();
            if !queued.is_empty()
                && let Err(why) = driver.realtime(&queued).await
            {
                return why;
            }
            match requests.try_recv() {
                Ok(Request::Close) | Err(mpsc::error::TryRecvError::Disconnected) => {
                    return "disconnected".into();
                }
                Ok(Request::Op(op, reply)) => {
                    let answer = self.op(driver, op).await;
                    if let Err(why) = &answer {
                        self.note('!', why, None);
                    }
                    let _ = reply.send(answer);
                }
                Ok(Request::Run(run)) => self.job(driver, *run).await,
                Err(mpsc::error::TryRecvError::Empty) => {}
            }
            match driver.listen(Duration::from_millis(10)).await {
                Err(why) => return why,
                Ok(Some(r)) => {
                    self.heard(&r);
                    if matches!(r, Response::Status(_)) {
                        self.publish(driver);
                        last_publish = Instant::now();
                        if self.snapshot.borrow().busy == Some("jog")
                            && driver.status().and_then(|s| s.state) == Some(State::Idle)
                        {
                            self.jog_until = None;
                            self.snapshot.send_modify(|s| s.busy = None);
                        }
                    }
                }
                Ok(None) => {}
            }
            if driver.silent() && last_publish.elapsed() > self.config.options.timeout {
                return format!(
                    "no answer from the machine for {:.1} s",
                    self.config.options.timeout.as_secs_f64()
                );
            }
        }
    }

    /// Stop outside a job: the stop procedure on whatever moves (a jog, homing, a console
    /// move).
    async fn stop_here(&mut self, driver: &mut Driver<'_>) {
        self.jog_until = None;
        let halted = driver.halt().await;
        self.snapshot.send_modify(|s| s.busy = None);
        self.note(
            '!',
            if halted {
                "stopped: feed hold, soft reset (laser off)"
            } else {
                "stop sent, but the controller did not confirm the reset: check the machine"
            },
            None,
        );
    }

    async fn op(&mut self, driver: &mut Driver<'_>, op: Op) -> Result<String, String> {
        match op {
            Op::Line(line) => self.console_line(driver, line.trim()).await,
            Op::Jog { delta, feed } => {
                let from = self.machine_position(driver)?;
                let to = self.clamp([from[0] + delta[0], from[1] + delta[1]]);
                if (to[0] - from[0]).abs() < 1e-4 && (to[1] - from[1]).abs() < 1e-4 {
                    return Err("the head is at the bed's edge: no room to jog that way".into());
                }
                self.jog_to(driver, to, feed).await
            }
            Op::JogHold { direction, feed } => {
                let from = self.machine_position(driver)?;
                let far = self.far_edge(from, direction);
                let answer = self.jog_to(driver, far, feed).await?;
                self.jog_until = Some(Instant::now() + JOG_KEEPALIVE);
                Ok(answer)
            }
            Op::JogKeep => {
                if self.jog_until.is_some() {
                    self.jog_until = Some(Instant::now() + JOG_KEEPALIVE);
                }
                Ok("jogging".into())
            }
            Op::JogCancel => {
                self.jog_until = None;
                driver.realtime(&[0x85]).await?;
                self.note('>', "0x85 (jog cancel)", None);
                Ok("jog cancelled".into())
            }
            Op::Home => self.home(driver).await,
            Op::Unlock => self.command(driver, "$X").await,
            Op::SetOrigin => {
                let answer = self.command(driver, "G10 L20 P1 X0 Y0").await?;
                let offset = driver.read_work_offset().await.map_err(|e| e.to_string())?;
                self.snapshot.send_modify(|s| s.work_offset = offset);
                Ok(answer)
            }
        }
    }

    async fn home(&mut self, driver: &mut Driver<'_>) -> Result<String, String> {
        if !self.settings.homing {
            return Err("this machine has no homing ($22=0)".into());
        }
        self.long_command(driver, "$H", "home").await
    }

    fn machine_position(&self, driver: &Driver<'_>) -> Result<[f64; 3], String> {
        let s = self.snapshot.borrow();
        if driver.status().and_then(|s| s.state) == Some(State::Alarm) {
            return Err("the machine is alarm-locked: unlock ($X) or home ($H) first".into());
        }
        s.machine_position()
            .ok_or_else(|| "no position reported yet".to_string())
    }

    fn clamp(&self, p: [f64; 2]) -> [f64; 2] {
        match &self.config.bed {
            Some(b) => [p[0].clamp(0.0, b.width_mm), p[1].clamp(0.0, b.height_mm)],
            None => p,
        }
    }

    /// The bed's edge from `from` in `direction` (a bed is needed for a continuous jog).
    fn far_edge(&self, from: [f64; 3], direction: [i8; 2]) -> [f64; 2] {
        let Some(b) = &self.config.bed else {
            return [from[0], from[1]];
        };
        let edge = |v: f64, d: i8, max: f64| match d.signum() {
            1 => max,
            -1 => 0.0,
            _ => v,
        };
        [
            edge(from[0], direction[0], b.width_mm),
            edge(from[1], direction[1], b.height_mm),
        ]
    }

    async fn jog_to(
        &mut self,
        driver: &mut Driver<'_>,
        to: [f64; 2],
        feed: f64,
    ) -> Result<String, String> {
        let max = self
            .settings
            .max_rate_mm_min
            .x
            .min(self.settings.max_rate_mm_min.y);
        if !feed.is_finite() || feed <= 0.0 {
            return Err(format!("jog feed {feed}: must be positive"));
        }
        let feed = feed.min(max);
        let line = format!(
            "$J=G53 X{} Y{} F{}",
            crate::decimal::fixed3(to[0]),
            crate::decimal::fixed3(to[1]),
            crate::decimal::fixed3(feed)
        );
        let answer = self.command(driver, &line).await?;
        self.snapshot.send_modify(|s| s.busy = Some("jog"));
        Ok(answer)
    }

    /// Sends one line and logs it with its answer.
    async fn command(&mut self, driver: &mut Driver<'_>, line: &str) -> Result<String, String> {
        self.note('>', line, None);
        match driver.command(line).await {
            Ok(lines) => {
                for r in &lines {
                    self.heard(r);
                }
                self.note('<', "ok", None);
                self.publish(driver);
                Ok("ok".into())
            }
            Err(StreamError::Command { code, .. }) => {
                self.note(
                    '<',
                    &format!("error:{code}"),
                    Some(error_meaning(code).into()),
                );
                Err(format!("error:{code} ({})", error_meaning(code)))
            }
            Err(e) => Err(e.to_string()),
        }
    }

    /// A command whose `ok` comes only when its motion ends (`$H`): waits for it while Stop
    /// stays possible.
    async fn long_command(
        &mut self,
        driver: &mut Driver<'_>,
        line: &str,
        busy: &'static str,
    ) -> Result<String, String> {
        self.note('>', line, None);
        driver.send(line).await?;
        self.snapshot.send_modify(|s| s.busy = Some(busy));
        let started = Instant::now();
        let result = loop {
            if self.controls.cancel.swap(false, Ordering::SeqCst) {
                self.stop_here(driver).await;
                break Err(format!("{line} stopped"));
            }
            if started.elapsed() > HOMING_TIMEOUT {
                self.stop_here(driver).await;
                break Err(format!(
                    "{line}: no answer in {} s; stopped",
                    HOMING_TIMEOUT.as_secs()
                ));
            }
            match driver.listen(Duration::from_millis(10)).await? {
                Some(r @ Response::Ok) => {
                    self.heard(&r);
                    break Ok("ok".into());
                }
                Some(Response::Error(code)) => {
                    self.heard(&Response::Error(code));
                    break Err(format!("error:{code} ({})", error_meaning(code)));
                }
                Some(r @ Response::Alarm(_)) => {
                    self.heard(&r);
                    break Err(format!("{line} raised an alarm"));
                }
                Some(Response::Status(_)) => self.publish(driver),
                Some(r) => self.heard(&r),
                None => {}
            }
        };
        self.snapshot.send_modify(|s| s.busy = None);
        result
    }

    /// A console line: checked as GRBL would check it in the controller's modal state, and
    /// against the bed, then sent.
    async fn console_line(
        &mut self,
        driver: &mut Driver<'_>,
        line: &str,
    ) -> Result<String, String> {
        if line.is_empty() {
            return Err("an empty line".into());
        }
        if let Some(jog) = line
            .strip_prefix("$J=")
            .or_else(|| line.strip_prefix("$j="))
        {
            self.check_moves(driver, jog, true).await?;
        } else if line.eq_ignore_ascii_case("$H") {
            return self.home(driver).await;
        } else if !line.starts_with('$') {
            self.check_moves(driver, line, false).await?;
        }
        self.command(driver, line).await
    }

    /// Refuses a G-code line (or a jog's) that GRBL would refuse in the controller's state, or
    /// that would move the head off the bed.
    async fn check_moves(
        &mut self,
        driver: &mut Driver<'_>,
        text: &str,
        jog: bool,
    ) -> Result<(), String> {
        // A jog is a feed move in its own modes (it changes none of the parser's: the state
        // checked here is a copy).
        let text = if jog {
            format!("G1 {text}")
        } else {
            text.to_string()
        };
        let block = match parse_line(&text) {
            Ok(Line::Block(b)) => b,
            Ok(_) => return Ok(()),
            Err(e) => {
                return Err(format!(
                    "refused before sending: error:{} ({}): {}",
                    e.code,
                    error_meaning(e.code),
                    e.message
                ));
            }
        };
        let mut state = self.modal_state(driver).await?;
        state
            .apply_probe(&block)
            .map_err(|e| {
                format!(
                    "refused before sending: error:{} ({}): {}",
                    e.code,
                    error_meaning(e.code),
                    e.message
                )
            })
            .and_then(|moved| match (&self.config.bed, moved) {
                (Some(bed), Some((lo, hi))) => {
                    let off = lo[0] < -1e-6
                        || lo[1] < -1e-6
                        || hi[0] > bed.width_mm + 1e-6
                        || hi[1] > bed.height_mm + 1e-6;
                    if off {
                        Err(format!(
                            "refused: the line would move the head off the {} x {} mm bed \
                         (to X{:.3} Y{:.3} in machine coordinates)",
                            bed.width_mm,
                            bed.height_mm,
                            if lo[0] < 0.0 { lo[0] } else { hi[0] },
                            if lo[1] < 0.0 { lo[1] } else { hi[1] }
                        ))
                    } else {
                        Ok(())
                    }
                }
                _ => Ok(()),
            })
    }

    /// GRBL's parser state now: its modes from `$G`, offsets from `$#`, at the reported
    /// machine position.
    async fn modal_state(&mut self, driver: &mut Driver<'_>) -> Result<MachineState, String> {
        let machine = self.machine_position(driver)?;
        let modes = driver.command("$G").await.map_err(|e| e.to_string())?;
        let mut state = MachineState::for_machine(&self.settings);
        let words = modes
            .iter()
            .find_map(|r| match r {
                Response::Message { kind, text } if kind == "GC" => Some(text.clone()),
                _ => None,
            })
            .unwrap_or_default();
        state.set_modes(&words);
        let table = driver.command("$#").await.map_err(|e| e.to_string())?;
        for r in &table {
            if let Response::Message { kind, text } = r {
                let v: Vec<f64> = text.split(',').filter_map(|t| t.parse().ok()).collect();
                if v.len() < 3 {
                    continue;
                }
                let value = [v[0], v[1], v[2]];
                match kind.as_str() {
                    "G92" => state.g92 = value,
                    k if k.len() == 3 && k.starts_with("G5") => {
                        if let Some(i) =
                            k[1..].parse::<usize>().ok().and_then(|n| n.checked_sub(54))
                            && i < 6
                        {
                            state.systems[i] = value;
                        }
                    }
                    _ => {}
                }
            }
        }
        state.place_at(machine);
        Ok(state)
    }

    /// Runs a job (or frame) through the driver's own checks and stops.
    async fn job(&mut self, driver: &mut Driver<'_>, mut run: JobRun) {
        self.controls.cancel.store(false, Ordering::SeqCst);
        self.controls.pause.store(false, Ordering::SeqCst);
        self.snapshot.send_modify(|s| s.busy = Some(run.kind));
        self.note(
            '!',
            &format!("{} started: {}", run.kind, run.job.name),
            None,
        );
        let events = &mut run.events;
        let snapshot = &self.snapshot;
        // The control panel's status follows the job's reports too.
        let mut forward = |e: JobEvent| {
            if let JobEvent::Driver(Event::Progress(p)) = &e
                && let Some(report) = &p.report
            {
                snapshot.send_modify(|s| {
                    if let Some(o) = report.work_offset {
                        s.work_offset = o;
                    }
                    s.status = Some((**report).clone());
                });
            }
            events(e);
        };
        let result = async {
            let machine = driver
                .ready_for_job(
                    &self.settings,
                    run.plan.laser_mode,
                    &self.version,
                    &mut |e| forward(JobEvent::Driver(e)),
                )
                .await?;
            forward(JobEvent::Started(machine.clone()));
            driver
                .stream_job(run.job, &run.plan, &machine, &mut |e| {
                    forward(JobEvent::Driver(e))
                })
                .await
        }
        .await;
        let note = match &result {
            Ok(s) => format!("{} done: {} lines", run.kind, s.lines),
            Err(e) => format!("{} ended: {e}", run.kind),
        };
        self.note('!', &note, None);
        (run.events)(JobEvent::Finished(result));
        self.controls.cancel.store(false, Ordering::SeqCst);
        self.controls.pause.store(false, Ordering::SeqCst);
        self.publish(driver);
        self.snapshot.send_modify(|s| s.busy = None);
    }
}

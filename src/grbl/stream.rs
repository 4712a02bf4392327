//! Streaming a job to GRBL 1.1 without losing a line, stalling, or leaving the laser on.
//!
//! Before the job: find the controller (a banner, or an answer to `?`; a soft reset if neither
//! comes), refuse an alarm-locked machine unless asked to unlock it, read `$$` and compare it
//! with the profile, refuse a laser job without laser mode, and optionally run the job in check
//! mode (`$C`) first.
//!
//! During the job: character counting (the unacknowledged lines, newlines included, never
//! exceed the controller's receive buffer) or send-response; `?` polled at 5 Hz; realtime bytes
//! go straight out, never counted. Any fault — `error:N` (unless `--on-error continue`), an
//! alarm, an unexpected reset, silence past the timeout, a stall (the machine idle while lines
//! wait for their `ok`), a vanished port, Ctrl-C — stops the job the same way: feed hold, wait
//! for the machine to stop, soft reset (which turns the laser off), and a report naming the
//! last acknowledged line and the first line not known to have run, which is where
//! `--from-line` resumes.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::job::{Job, POSITION_TOLERANCE_MM};
use super::link::Link;
use super::protocol::{Response, State, Status, alarm_meaning, error_meaning, parse_response};
use crate::gcode::planner::PLANNER_BLOCKS;
use crate::machine::Bed;
use crate::machine::GrblSettings;

/// How lines are paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    /// Keep the unacknowledged bytes within the controller's receive buffer.
    CharacterCounting { rx_buffer: usize },
    /// One line at a time.
    SendResponse,
}

/// What an `error:N` does to the job.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnError {
    Stop,
    /// Count it and go on (the line is skipped by the controller).
    Continue,
}

#[derive(Debug, Clone)]
pub struct StreamOptions {
    pub protocol: Protocol,
    pub on_error: OnError,
    /// Send `$X` when the machine is alarm-locked.
    pub unlock: bool,
    /// Stream a laser job even though `$32` (laser mode) is off.
    pub allow_no_laser_mode: bool,
    /// Run the whole job in check mode (`$C`) first.
    pub check_first: bool,
    /// Silence (or a stall) longer than this stops the job.
    pub timeout: Duration,
    /// Status polling period (GRBL's documentation asks for at most 5 Hz).
    pub status_interval: Duration,
    /// How long to wait for the controller to show itself before resetting it.
    pub hello_wait: Duration,
}

impl Default for StreamOptions {
    fn default() -> Self {
        StreamOptions {
            protocol: Protocol::CharacterCounting { rx_buffer: 128 },
            on_error: OnError::Stop,
            unlock: false,
            allow_no_laser_mode: false,
            check_first: false,
            timeout: Duration::from_secs(10),
            status_interval: Duration::from_millis(200),
            hello_wait: Duration::from_millis(1500),
        }
    }
}

/// What the progress bar shows.
#[derive(Debug, Clone, Default)]
pub struct Progress {
    pub acked: usize,
    pub total: usize,
    pub state: Option<State>,
    /// Work position, mm.
    pub position: Option<[f64; 3]>,
    /// The last status report whole (feed, power, buffer, overrides).
    pub report: Option<Box<Status>>,
    pub elapsed: Duration,
    /// Remaining machine time from the estimator, at the line the machine is on.
    pub eta: Option<Duration>,
    pub errors: usize,
}

/// What the driver tells its user while it works.
#[derive(Debug, Clone)]
pub enum Event {
    Progress(Progress),
    /// Something the user should know (settings that differ from the profile, unlocking).
    Notice(String),
}

/// A line the controller refused.
#[derive(Debug, Clone, PartialEq)]
pub struct LineFault {
    /// 1-based line of the job file.
    pub line: usize,
    pub text: String,
    pub code: u8,
}

impl std::fmt::Display for LineFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "line {} `{}`: error:{} ({})",
            self.line,
            self.text,
            self.code,
            error_meaning(self.code)
        )
    }
}

/// What the controller turned out to be.
#[derive(Debug, Clone)]
pub struct Machine {
    pub version: String,
    /// The profile's settings with the machine's `$$` applied: what the estimate uses.
    pub settings: GrblSettings,
    /// Work coordinates less machine coordinates: the active system of `$G` plus G92 (`$#`).
    /// A job's bounds plus this must stay on the bed.
    pub work_offset: [f64; 3],
}

/// A finished job.
#[derive(Debug, Clone)]
pub struct Summary {
    pub lines: usize,
    /// Lines refused under `--on-error continue` (a job with any is not a success).
    pub errors: Vec<LineFault>,
    pub elapsed: Duration,
}

/// A job that stopped before its end, with what is known about where.
#[derive(Debug, Clone, PartialEq)]
pub struct Stop {
    pub reason: String,
    /// The last line the controller acknowledged (1-based in the job file), with its text.
    pub last_acked: Option<(usize, String)>,
    /// The first line not known to have run: where `--from-line` resumes. `None` when every
    /// line ran.
    pub resume_at: Option<usize>,
    /// Whether feed hold and soft reset were sent and the controller confirmed the reset.
    pub halted: bool,
}

impl std::fmt::Display for Stop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.reason)?;
        match &self.last_acked {
            Some((n, text)) => write!(f, "; last line acknowledged: {n} `{text}`")?,
            None => write!(f, "; no line was acknowledged")?,
        }
        match self.resume_at {
            Some(n) => write!(
                f,
                "; first line not known to have run: {n} (resume with --from-line {n})"
            )?,
            None => write!(f, "; every line ran")?,
        }
        if self.halted {
            write!(f, "; motion stopped and laser off (feed hold, soft reset)")
        } else {
            write!(
                f,
                "; the controller did not confirm a stop: check the machine"
            )
        }
    }
}

#[derive(Debug, Clone, thiserror::Error)]
pub enum StreamError {
    #[error(
        "no GRBL controller answered (no banner, no status report, not even after a soft reset)"
    )]
    NoController,
    #[error("the port failed before the job started: {0}")]
    Port(String),
    #[error(
        "the machine is alarm-locked{}; home it or pass --unlock to send $X",
        .0.map(|a| format!(" (ALARM:{a}: {})", alarm_meaning(a))).unwrap_or_default()
    )]
    Locked(Option<u8>),
    #[error("the machine is busy ({0:?}); wait for it to be idle")]
    Busy(State),
    #[error(
        "laser mode is off on the machine ($32=0): it would stop at every corner with the \
         laser on; set $32=1 or pass --allow-no-laser-mode"
    )]
    NoLaserMode,
    #[error(
        "laser mode is on on the machine ($32=1): GRBL would cut the spindle output that \
         holds the pen on every G0; set $32=0 for this plotter"
    )]
    LaserModeOn,
    #[error("`{command}` failed: error:{code} ({})", error_meaning(*.code))]
    Command { command: String, code: u8 },
    #[error("check mode found {} line(s) GRBL refuses: {}", .0.len(), .0.iter().map(|f| f.to_string()).collect::<Vec<_>>().join("; "))]
    CheckFailed(Vec<LineFault>),
    /// The job is fine, but not where the machine's work origin puts it.
    #[error("{0}")]
    OffBed(String),
    #[error("--from-line {0}: the job has no such line")]
    NoSuchLine(usize),
    #[error("{0}")]
    Stopped(Stop),
}

/// What a job needs of the machine's laser mode (`$32`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum LaserModeNeed {
    /// A laser job: without laser mode GRBL stops at every corner with the laser on.
    On,
    /// A pen on the spindle output (a servo or a solenoid): laser mode would cut it on G0.
    Off,
    /// Neither (a bender, a Z pen).
    #[default]
    Either,
}

impl LaserModeNeed {
    /// What `job` on `profile` needs.
    pub fn of(profile: &crate::machine::Profile, job: &super::job::Job) -> Self {
        use crate::machine::{Kind, PenMode};
        match profile.kind {
            Kind::Laser if job.uses_laser => LaserModeNeed::On,
            Kind::Plotter => match profile.plotter.and_then(|p| p.pen).map(|p| p.mode) {
                Some(PenMode::Servo | PenMode::Spindle) => LaserModeNeed::Off,
                _ => LaserModeNeed::Either,
            },
            _ => LaserModeNeed::Either,
        }
    }
}

/// How a checked job runs once the controller is found.
#[derive(Debug, Clone, Default)]
pub struct JobPlan {
    /// Resume at this line of the job file (a stop report's line).
    pub from_line: Option<usize>,
    /// The bed the job must stay on, with the machine's work offset added.
    pub bed: Option<Bed>,
    /// Checked against the machine's `$32` before the first line.
    pub laser_mode: LaserModeNeed,
}

/// The driver on one link.
pub struct Driver<'a> {
    link: &'a mut Link,
    options: StreamOptions,
    cancel: Arc<AtomicBool>,
    /// Set: hold the job (`!`); cleared: resume it (`~`). The studio's Hold and Resume.
    pause: Option<Arc<AtomicBool>>,
    /// Realtime bytes (overrides) to send at the next look; never counted against the buffer.
    realtime: Option<Arc<Mutex<VecDeque<u8>>>>,
    /// Whether a `!` is in force.
    held: bool,
    status: Option<Status>,
    /// Last work coordinate offset seen (`WCO:` comes only now and then).
    offset: [f64; 3],
    /// The offset when the running job began: its lines' paths are machine coordinates less
    /// this (a job may move the work origin itself).
    job_base: [f64; 3],
    last_heard: Instant,
    last_poll: Instant,
}

/// How often the loop looks at the cancel flag and the clocks while it waits.
const TICK: Duration = Duration::from_millis(10);

impl<'a> Driver<'a> {
    pub fn new(link: &'a mut Link, options: StreamOptions, cancel: Arc<AtomicBool>) -> Self {
        let now = Instant::now();
        Driver {
            link,
            options,
            cancel,
            pause: None,
            realtime: None,
            held: false,
            status: None,
            offset: [0.0; 3],
            job_base: [0.0; 3],
            last_heard: now,
            last_poll: now - Duration::from_secs(1),
        }
    }

    /// Lets `pause` hold and resume the job while it streams.
    pub fn with_pause(mut self, pause: Arc<AtomicBool>) -> Self {
        self.pause = Some(pause);
        self
    }

    /// Sends the bytes `queue` collects (feed and power overrides from the page) as they come.
    pub fn with_realtime(mut self, queue: Arc<Mutex<VecDeque<u8>>>) -> Self {
        self.realtime = Some(queue);
        self
    }

    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::SeqCst)
    }

    /// Sends feed hold or cycle resume when the pause flag has changed since the last look,
    /// and any realtime bytes queued.
    async fn follow_controls(&mut self) -> Result<(), String> {
        let want = self
            .pause
            .as_ref()
            .is_some_and(|p| p.load(Ordering::SeqCst));
        if want != self.held {
            self.link.write(if want { b"!" } else { b"~" }).await?;
            self.held = want;
        }
        let bytes: Vec<u8> = match &self.realtime {
            Some(q) => q.lock().expect("realtime queue").drain(..).collect(),
            None => Vec::new(),
        };
        if !bytes.is_empty() {
            self.link.write(&bytes).await?;
        }
        Ok(())
    }

    /// The last status report.
    pub fn status(&self) -> Option<&Status> {
        self.status.as_ref()
    }

    /// The last work coordinate offset the controller reported.
    pub fn work_offset(&self) -> [f64; 3] {
        self.offset
    }

    /// Polls `?` when due and waits at most `wait` for one line: what an open connection does
    /// between commands.
    pub async fn listen(&mut self, wait: Duration) -> Result<Option<Response>, String> {
        self.poll_status_if_due().await?;
        self.receive(wait).await
    }

    /// Sends one line without waiting for its answer (a command whose `ok` comes only when its
    /// motion ends, such as `$H`; the caller reads the answer with [`Self::listen`]).
    pub async fn send(&mut self, line: &str) -> Result<(), String> {
        self.link.send_line(line).await
    }

    /// Sends realtime bytes at once (outside a job: jog cancel, overrides).
    pub async fn realtime(&mut self, bytes: &[u8]) -> Result<(), String> {
        self.link.write(bytes).await
    }

    /// Whether nothing was heard for longer than the timeout.
    pub fn silent(&self) -> bool {
        self.last_heard.elapsed() > self.options.timeout
    }

    /// Reads one line (waiting at most `wait`) and keeps the status up to date.
    async fn receive(&mut self, wait: Duration) -> Result<Option<Response>, String> {
        let Some(line) = self.link.next_line(wait).await? else {
            return Ok(None);
        };
        self.last_heard = Instant::now();
        let r = parse_response(&line);
        if let Response::Status(s) = &r {
            if let Some(o) = s.work_offset {
                self.offset = o;
            }
            // GRBL sends `WCO:` and `Ov:` only now and then: the last ones stand until then.
            let mut s = s.clone();
            s.work_offset = Some(self.offset);
            if s.overrides.is_none() {
                s.overrides = self.status.as_ref().and_then(|old| old.overrides);
            }
            self.status = Some(s);
        }
        Ok(Some(r))
    }

    async fn poll_status_if_due(&mut self) -> Result<(), String> {
        if self.last_poll.elapsed() >= self.options.status_interval {
            self.last_poll = Instant::now();
            self.link.write(b"?").await?;
        }
        Ok(())
    }

    fn state(&self) -> Option<State> {
        self.status.as_ref().and_then(|s| s.state)
    }

    /// Work position from the last report (WPos, or MPos less the last offset).
    pub fn position(&self) -> Option<[f64; 3]> {
        let s = self.status.as_ref()?;
        s.work_position.or_else(|| {
            s.machine_position
                .map(|m| [0, 1, 2].map(|i| m[i] - self.offset[i]))
        })
    }

    /// Where the head is in the running job's frame (its lines' paths): the machine position
    /// less the offset the job began with.
    fn job_position(&self) -> Option<[f64; 3]> {
        let s = self.status.as_ref()?;
        let machine = s.machine_position.or_else(|| {
            s.work_position
                .map(|w| [0, 1, 2].map(|i| w[i] + self.offset[i]))
        })?;
        Some([0, 1, 2].map(|i| machine[i] - self.job_base[i]))
    }

    /// Finds the controller, checks its state and settings. Returns what it is.
    pub async fn connect(
        &mut self,
        profile: &GrblSettings,
        laser_mode: LaserModeNeed,
        events: &mut dyn FnMut(Event),
    ) -> Result<Machine, StreamError> {
        let version = self.hello().await?;
        self.ready_for_job(profile, laser_mode, &version, events)
            .await
    }

    /// Finds the controller and reads what it is, for a connection that stays open (the
    /// studio's control panel): an alarm is left for the user to clear, not refused.
    pub async fn open(&mut self, profile: &GrblSettings) -> Result<Machine, StreamError> {
        let version = self.hello().await?;
        self.fresh_status().await?;
        self.identify(profile, &version, &mut |_| {}).await
    }

    /// Waits for a status report newer than any seen so far.
    async fn fresh_status(&mut self) -> Result<State, StreamError> {
        self.status = None;
        self.last_poll = Instant::now() - self.options.status_interval;
        let deadline = Instant::now() + self.options.timeout;
        loop {
            if let Some(state) = self.state() {
                return Ok(state);
            }
            if Instant::now() > deadline {
                return Err(StreamError::NoController);
            }
            self.poll_status_if_due().await.map_err(StreamError::Port)?;
            self.receive(TICK).await.map_err(StreamError::Port)?;
        }
    }

    /// A controller found (its banner or version known) made ready for a job: idle (or
    /// unlocked when asked), its `$$`, version and work offset read, laser mode checked as the
    /// job needs it. The studio calls this before each job on its open connection.
    pub async fn ready_for_job(
        &mut self,
        profile: &GrblSettings,
        laser_mode: LaserModeNeed,
        version: &str,
        events: &mut dyn FnMut(Event),
    ) -> Result<Machine, StreamError> {
        match self.fresh_status().await? {
            State::Alarm => {
                if !self.options.unlock {
                    return Err(StreamError::Locked(None));
                }
                events(Event::Notice(
                    "the machine was alarm-locked: sent $X (unlock); its position may be wrong \
                     until it is homed"
                        .into(),
                ));
                self.command("$X").await?;
            }
            State::Idle | State::Check => {}
            other => return Err(StreamError::Busy(other)),
        }
        let machine = self.identify(profile, version, events).await?;
        match laser_mode {
            LaserModeNeed::On
                if !machine.settings.laser_mode && !self.options.allow_no_laser_mode =>
            {
                return Err(StreamError::NoLaserMode);
            }
            LaserModeNeed::Off if machine.settings.laser_mode => {
                return Err(StreamError::LaserModeOn);
            }
            _ => {}
        }
        Ok(machine)
    }

    /// Reads `$$` (noting where it differs from the profile), `$I` and the work offset
    /// (`$G`'s coordinate system plus G92, from `$#`).
    async fn identify(
        &mut self,
        profile: &GrblSettings,
        version: &str,
        events: &mut dyn FnMut(Event),
    ) -> Result<Machine, StreamError> {
        let mut settings = *profile;
        let dump = self.command("$$").await?;
        let mut lines = Vec::new();
        for r in &dump {
            if let Response::Setting { number, value } = r {
                lines.push(format!("${number}={value}"));
            }
        }
        let before = settings;
        let text = lines.join("\n");
        settings
            .apply_dump(&text, std::path::Path::new("the machine's $$"))
            .map_err(|e| StreamError::Port(e.to_string()))?;
        for difference in differences(&before, &settings) {
            events(Event::Notice(format!(
                "{difference}: the machine's value is used for the estimate"
            )));
        }
        // `$I` names the build even when no banner came (the controller was already running).
        let version = match self.command("$I").await {
            Ok(lines) => lines
                .iter()
                .find_map(|r| match r {
                    Response::Message { kind, text } if kind == "VER" => {
                        text.split(':').next().map(str::to_string)
                    }
                    _ => None,
                })
                .unwrap_or_else(|| version.to_string()),
            Err(_) => version.to_string(),
        };
        let work_offset = self.read_work_offset().await?;
        Ok(Machine {
            version,
            settings,
            work_offset,
        })
    }

    /// The offset of work coordinates from machine coordinates: the coordinate system `$G`
    /// names, plus G92, as `$#` lists them.
    pub async fn read_work_offset(&mut self) -> Result<[f64; 3], StreamError> {
        let modes = self.command("$G").await?;
        let system = modes
            .iter()
            .find_map(|r| match r {
                Response::Message { kind, text } if kind == "GC" => text
                    .split_whitespace()
                    .find(|w| w.len() == 3 && w.starts_with("G5"))
                    .map(str::to_string),
                _ => None,
            })
            .unwrap_or_else(|| "G54".into());
        let table = self.command("$#").await?;
        let offset_of = |name: &str| {
            table.iter().find_map(|r| match r {
                Response::Message { kind, text } if kind == name => {
                    let v: Vec<f64> = text.split(',').filter_map(|t| t.parse().ok()).collect();
                    (v.len() >= 3).then(|| [v[0], v[1], v[2]])
                }
                _ => None,
            })
        };
        let base = offset_of(&system).unwrap_or([0.0; 3]);
        let g92 = offset_of("G92").unwrap_or([0.0; 3]);
        let offset = [0, 1, 2].map(|i| base[i] + g92[i]);
        self.offset = offset;
        Ok(offset)
    }

    /// Streams `job` on the controller `machine` describes (found by [`Self::connect`] or
    /// [`Self::ready_for_job`]): refused if the machine's work offset takes it off the bed,
    /// timed with the machine's own settings, resumed from the plan's line when asked, run in
    /// check mode first when the options say so.
    pub async fn stream_job(
        &mut self,
        mut job: Job,
        plan: &JobPlan,
        machine: &Machine,
        events: &mut dyn FnMut(Event),
    ) -> Result<Summary, StreamError> {
        if let Some(bed) = &plan.bed {
            job.check_on_bed(bed, machine.work_offset)
                .map_err(|e| StreamError::OffBed(e.to_string()))?;
        }
        if let Some(from) = plan.from_line {
            let index = job
                .lines
                .iter()
                .position(|l| l.source >= from)
                .ok_or(StreamError::NoSuchLine(from))?;
            job = job.resume_from(index, &machine.settings);
        } else {
            job.retime(&machine.settings);
        }
        if self.options.check_first {
            events(Event::Notice("check mode ($C)".into()));
            self.check(&job).await?;
        }
        self.run(&job, events).await
    }

    /// Waits for a banner or a status report; soft-resets once if neither comes. Returns the
    /// version the banner names.
    pub async fn hello(&mut self) -> Result<String, StreamError> {
        for reset in [false, true] {
            if reset {
                self.link.write(&[0x18]).await.map_err(StreamError::Port)?;
            }
            let deadline = Instant::now() + self.options.hello_wait;
            while Instant::now() < deadline {
                if !reset {
                    self.poll_status_if_due().await.map_err(StreamError::Port)?;
                }
                match self.receive(TICK).await.map_err(StreamError::Port)? {
                    Some(Response::Banner { version }) => return Ok(version),
                    Some(Response::Status(_)) => return Ok(String::from("unknown version")),
                    _ => {}
                }
            }
        }
        Err(StreamError::NoController)
    }

    /// A `$` command (or one line from a console), send-response (EEPROM writes must not
    /// overlap other lines). Returns the lines before its `ok`.
    pub async fn command(&mut self, command: &str) -> Result<Vec<Response>, StreamError> {
        self.link
            .send_line(command)
            .await
            .map_err(StreamError::Port)?;
        let mut got = Vec::new();
        let deadline = Instant::now() + self.options.timeout;
        loop {
            if Instant::now() > deadline {
                return Err(StreamError::Port(format!(
                    "no answer to `{command}` in {:.0} s",
                    self.options.timeout.as_secs_f64()
                )));
            }
            match self.receive(TICK).await.map_err(StreamError::Port)? {
                Some(Response::Ok) => return Ok(got),
                Some(Response::Error(code)) => {
                    return Err(StreamError::Command {
                        command: command.into(),
                        code,
                    });
                }
                Some(Response::Status(_)) | None => {}
                Some(r) => got.push(r),
            }
        }
    }

    /// Runs the job in check mode: every refused line is collected, nothing moves.
    pub async fn check(&mut self, job: &Job) -> Result<(), StreamError> {
        self.command("$C").await?;
        let mut options = self.options.clone();
        options.on_error = OnError::Continue;
        let saved = std::mem::replace(&mut self.options, options);
        let result = self.run(job, &mut |_| {}).await;
        self.options = saved;
        // Leaving check mode resets GRBL: its banner follows the ok.
        self.command("$C").await?;
        self.await_banner(self.options.hello_wait)
            .await
            .map_err(StreamError::Port)?;
        match result {
            Ok(summary) if summary.errors.is_empty() => Ok(()),
            Ok(summary) => Err(StreamError::CheckFailed(summary.errors)),
            Err(e) => Err(e),
        }
    }

    /// Streams the job. Ends when every line is acknowledged and the machine is idle again.
    pub async fn run(
        &mut self,
        job: &Job,
        events: &mut dyn FnMut(Event),
    ) -> Result<Summary, StreamError> {
        let started = Instant::now();
        self.job_base = self.offset;
        let total = job.lines.len();
        let budget = match self.options.protocol {
            Protocol::CharacterCounting { rx_buffer } => rx_buffer,
            Protocol::SendResponse => 0,
        };
        let mut inflight: VecDeque<(usize, usize)> = VecDeque::new();
        let mut used = 0usize;
        let mut next = 0usize;
        let mut acked = 0usize;
        let mut faults = Vec::new();
        let mut last_ack = Instant::now();
        let mut last_progress = Instant::now();
        self.last_heard = Instant::now();
        let mut stop_reason: Option<String> = None;
        let mut port_failed = false;
        'job: loop {
            if self.cancelled() {
                stop_reason = Some("stopped by the user (Ctrl-C or Stop)".into());
                break;
            }
            if let Err(why) = self.follow_controls().await {
                stop_reason = Some(why);
                port_failed = true;
                break;
            }
            // Send what fits.
            while next < total {
                let len = job.lines[next].text.len() + 1;
                let fits = if budget == 0 {
                    inflight.is_empty()
                } else {
                    inflight.is_empty() || used + len <= budget
                };
                if !fits {
                    break;
                }
                if let Err(why) = self.link.send_line(&job.lines[next].text).await {
                    stop_reason = Some(why);
                    port_failed = true;
                    break 'job;
                }
                inflight.push_back((next, len));
                used += len;
                next += 1;
            }
            if next == total && inflight.is_empty() {
                break;
            }
            if let Err(why) = self.poll_status_if_due().await {
                stop_reason = Some(why);
                port_failed = true;
                break;
            }
            let response = match self.receive(TICK).await {
                Ok(r) => r,
                Err(why) => {
                    stop_reason = Some(why);
                    port_failed = true;
                    break;
                }
            };
            match response {
                Some(Response::Ok) | Some(Response::Error(_)) => {
                    let Some((index, len)) = inflight.pop_front() else {
                        stop_reason = Some("the controller acknowledged a line never sent".into());
                        break;
                    };
                    used -= len;
                    acked = index + 1;
                    last_ack = Instant::now();
                    if let Some(Response::Error(code)) = response {
                        let line = &job.lines[index];
                        let fault = LineFault {
                            line: line.source,
                            text: line.text.clone(),
                            code,
                        };
                        if self.options.on_error == OnError::Stop {
                            // The refused line did not run.
                            acked = index;
                            stop_reason = Some(format!("the machine refused {fault}"));
                            faults.push(fault);
                            break;
                        }
                        faults.push(fault);
                    }
                }
                Some(Response::Alarm(code)) => {
                    stop_reason = Some(format!("ALARM:{code} ({})", alarm_meaning(code)));
                    break;
                }
                Some(Response::Banner { .. }) => {
                    stop_reason = Some(
                        "the controller reset itself in the middle of the job (its banner came)"
                            .into(),
                    );
                    break;
                }
                _ => {}
            }
            let now = Instant::now();
            if now - self.last_heard > self.options.timeout {
                stop_reason = Some(format!(
                    "no answer from the machine for {:.1} s",
                    self.options.timeout.as_secs_f64()
                ));
                break;
            }
            if !inflight.is_empty()
                && self.state() == Some(State::Idle)
                && now - last_ack > self.options.timeout
            {
                stop_reason = Some(format!(
                    "the machine is idle but {} line(s) have waited {:.1} s for their ok \
                     (bytes lost on the link?)",
                    inflight.len(),
                    self.options.timeout.as_secs_f64()
                ));
                break;
            }
            if now - last_progress > Duration::from_millis(100) {
                last_progress = now;
                events(Event::Progress(self.progress(
                    job,
                    (acked, next),
                    started,
                    &faults,
                )));
            }
        }
        if stop_reason.is_none() {
            stop_reason = self.wait_idle(job, acked, started, &faults, events).await;
            if stop_reason.is_none() {
                events(Event::Progress(self.progress(
                    job,
                    (acked, next),
                    started,
                    &faults,
                )));
                return Ok(Summary {
                    lines: total,
                    errors: faults,
                    elapsed: started.elapsed(),
                });
            }
        }
        let reason = stop_reason.expect("a reason to stop");
        let halted = if port_failed || self.link.closed.is_some() {
            false
        } else {
            self.halt().await
        };
        let position = if halted { self.job_position() } else { None };
        let resume = job.first_not_run(acked, next, position);
        let source_at = |i: usize| {
            job.lines[i..]
                .iter()
                .find(|l| l.source > 0)
                .map(|l| l.source)
        };
        let last_acked = acked.checked_sub(1).and_then(|i| {
            job.lines[..=i]
                .iter()
                .rev()
                .find(|l| l.source > 0)
                .map(|l| (l.source, l.text.clone()))
        });
        Err(StreamError::Stopped(Stop {
            reason: if port_failed {
                format!("the port vanished: {reason}")
            } else {
                reason
            },
            last_acked,
            resume_at: if resume < total {
                source_at(resume)
            } else {
                None
            },
            halted,
        }))
    }

    /// After the last `ok`: waits until the machine has run everything. Any report that
    /// arrives after the last `ok` was made after it (GRBL answers in order), so the first one
    /// that shows the machine idle, its planner empty (when it reports `Bf:`) and the tool at
    /// the job's last point ends the job.
    async fn wait_idle(
        &mut self,
        job: &Job,
        acked: usize,
        started: Instant,
        faults: &[LineFault],
        events: &mut dyn FnMut(Event),
    ) -> Option<String> {
        let end = job.lines.iter().rev().find_map(|l| l.path.last().copied());
        let mut last_progress = Instant::now();
        self.last_poll = Instant::now() - self.options.status_interval;
        loop {
            if self.cancelled() {
                return Some("stopped by the user (Ctrl-C or Stop)".into());
            }
            if let Err(why) = self.follow_controls().await {
                return Some(why);
            }
            if let Err(why) = self.poll_status_if_due().await {
                return Some(why);
            }
            match self.receive(TICK).await {
                Err(why) => return Some(why),
                Ok(Some(Response::Alarm(code))) => {
                    return Some(format!("ALARM:{code} ({})", alarm_meaning(code)));
                }
                Ok(Some(Response::Banner { .. })) => {
                    return Some("the controller reset itself before the job finished".into());
                }
                Ok(Some(Response::Status(s))) => {
                    let planner_empty = s
                        .buffer
                        .is_none_or(|(blocks, _)| blocks as usize >= PLANNER_BLOCKS);
                    let idle = matches!(s.state, Some(State::Idle) | Some(State::Check));
                    let checking = s.state == Some(State::Check);
                    let at_end = match (end, self.job_position()) {
                        (Some(e), Some(p)) => {
                            (0..3).all(|i| (e[i] - p[i]).abs() < POSITION_TOLERANCE_MM) || checking
                        }
                        _ => true,
                    };
                    if idle && planner_empty && at_end {
                        return None;
                    }
                }
                _ => {}
            }
            if self.last_heard.elapsed() > self.options.timeout {
                return Some(format!(
                    "no answer from the machine for {:.1} s after the last line",
                    self.options.timeout.as_secs_f64()
                ));
            }
            if last_progress.elapsed() > Duration::from_millis(100) {
                last_progress = Instant::now();
                events(Event::Progress(self.progress(
                    job,
                    (acked, acked),
                    started,
                    faults,
                )));
            }
        }
    }

    /// Feed hold, wait for the machine to stop, soft reset, wait for the banner. Returns
    /// whether the controller confirmed the reset.
    pub async fn halt(&mut self) -> bool {
        if self.link.write(b"!").await.is_err() {
            return false;
        }
        let deadline = Instant::now() + Duration::from_secs(3);
        let mut stopped = false;
        while Instant::now() < deadline && !stopped {
            self.last_poll = Instant::now() - self.options.status_interval;
            if self.poll_status_if_due().await.is_err() {
                return false;
            }
            let asked = Instant::now();
            while asked.elapsed() < Duration::from_millis(100) {
                match self.receive(TICK).await {
                    Err(_) => return false,
                    Ok(Some(Response::Status(s))) => {
                        stopped = matches!(
                            s.state,
                            Some(State::Hold(0)) | Some(State::Idle) | Some(State::Alarm)
                        );
                        break;
                    }
                    _ => {}
                }
            }
        }
        if self.link.write(&[0x18]).await.is_err() {
            return false;
        }
        self.await_banner(Duration::from_secs(3))
            .await
            .unwrap_or(false)
    }

    /// Reads until the controller's banner (a reset finished) or `wait` passes; returns
    /// whether the banner came.
    async fn await_banner(&mut self, wait: Duration) -> Result<bool, String> {
        let deadline = Instant::now() + wait;
        while Instant::now() < deadline {
            if let Some(Response::Banner { .. }) = self.receive(TICK).await? {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// Where the job stands, with `(acked, sent)` line counts.
    fn progress(
        &self,
        job: &Job,
        (acked, sent): (usize, usize),
        started: Instant,
        faults: &[LineFault],
    ) -> Progress {
        let position = self.position();
        let on = job.first_not_run(acked, sent, self.job_position());
        let done = on.checked_sub(1).map_or(0.0, |i| job.lines[i].done_at);
        Progress {
            acked,
            total: job.lines.len(),
            state: self.state(),
            position,
            report: self.status.clone().map(Box::new),
            elapsed: started.elapsed(),
            eta: Some(Duration::from_secs_f64((job.total_seconds - done).max(0.0))),
            errors: faults.len(),
        }
    }
}

/// The motion and laser settings where the machine's `$$` differs from the profile.
fn differences(profile: &GrblSettings, machine: &GrblSettings) -> Vec<String> {
    let mut out = Vec::new();
    let mut cmp = |name: &str, p: f64, m: f64| {
        if (p - m).abs() > 1e-9 * p.abs().max(1.0) {
            out.push(format!("{name} is {m} on the machine, {p} in the profile"));
        }
    };
    let axes = |a: &crate::machine::Axes| [a.x, a.y, a.z];
    for (i, (p, m)) in axes(&profile.max_rate_mm_min)
        .into_iter()
        .zip(axes(&machine.max_rate_mm_min))
        .enumerate()
    {
        cmp(&format!("${}", 110 + i), p, m);
    }
    for (i, (p, m)) in axes(&profile.acceleration_mm_s2)
        .into_iter()
        .zip(axes(&machine.acceleration_mm_s2))
        .enumerate()
    {
        cmp(&format!("${}", 120 + i), p, m);
    }
    cmp(
        "$11",
        profile.junction_deviation_mm,
        machine.junction_deviation_mm,
    );
    cmp("$12", profile.arc_tolerance_mm, machine.arc_tolerance_mm);
    cmp("$30", profile.spindle_max, machine.spindle_max);
    cmp("$31", profile.spindle_min, machine.spindle_min);
    cmp(
        "$32",
        f64::from(u8::from(profile.laser_mode)),
        f64::from(u8::from(machine.laser_mode)),
    );
    out
}

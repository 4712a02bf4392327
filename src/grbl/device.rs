//! A GRBL 1.1 controller at the byte level, without any I/O: bytes come in ([`Device::receive`],
//! GRBL's serial interrupt), time passes ([`Device::step`], its main loop and steppers), and
//! bytes go out ([`Device::take_output`]). [`super::sim`] puts it on a pseudo-terminal.
//!
//! What it models, because senders get each of these wrong: a receive buffer that drops bytes
//! when a host overfills it (and counts them), realtime bytes picked out before the buffer,
//! `ok` held back while the 15-block planner is full, motion timed by the estimator's planner,
//! feed hold, soft reset (`ALARM:3` when it interrupts motion), the alarm lock and `$X`, check
//! mode, soft limits (`ALARM:2`) and the laser's state per move. Faults for tests are keyed on
//! the count of G-code lines received (`$` commands and blank lines do not count).

use std::collections::VecDeque;

use crate::decimal::fixed3;
use crate::gcode::interpret::{Action, MachineState};
use crate::gcode::parse::{Line, parse_line};
use crate::gcode::planner::{Limits, Move, PLANNER_BLOCKS};
use crate::gcode::stepper::{Motion, dwell_time};
use crate::machine::GrblSettings;

/// What the controller says after a reset.
pub const BANNER: &str = "Grbl 1.1h ['$' for help]";

/// Faults to inject, each at the `N`th G-code line received (1-based).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Faults {
    /// The link goes down when line N reaches the parser: line N and whatever follows it are
    /// lost with the link, while the planner finishes what it already holds (a USB cable pulled
    /// from a controller that keeps power).
    pub drop_at_line: Option<usize>,
    /// Answer `error:code` to line N instead of running it.
    pub error_at_line: Option<(usize, u8)>,
    /// Reset (as if 0x18 arrived) when line N arrives.
    pub reset_at_line: Option<usize>,
    /// Run line N but never send its `ok`.
    pub withhold_ok_at_line: Option<usize>,
    /// Send line N's `ok` only after this many seconds of device time.
    pub delay_ok: Option<(usize, f64)>,
    /// Flip a bit of the Nth byte received into the buffer (1-based, realtime bytes excluded).
    pub corrupt_byte: Option<usize>,
}

impl Faults {
    /// Adds one fault written as `drop-at=N`, `error-at=N:CODE`, `reset-at=N`,
    /// `withhold-ok-at=N`, `delay-ok-at=N:SECONDS` or `corrupt-byte=N`.
    pub fn add(&mut self, spec: &str) -> Result<(), String> {
        let (name, value) = spec
            .split_once('=')
            .ok_or_else(|| format!("fault {spec:?}: expected NAME=VALUE"))?;
        let bad = || format!("fault {spec:?}: bad value {value:?}");
        let number = |v: &str| v.parse::<usize>().map_err(|_| bad());
        let pair = || value.split_once(':').ok_or_else(bad);
        match name {
            "drop-at" => self.drop_at_line = Some(number(value)?),
            "reset-at" => self.reset_at_line = Some(number(value)?),
            "withhold-ok-at" => self.withhold_ok_at_line = Some(number(value)?),
            "corrupt-byte" => self.corrupt_byte = Some(number(value)?),
            "error-at" => {
                let (n, code) = pair()?;
                self.error_at_line = Some((number(n)?, code.parse().map_err(|_| bad())?));
            }
            "delay-ok-at" => {
                let (n, secs) = pair()?;
                self.delay_ok = Some((number(n)?, secs.parse().map_err(|_| bad())?));
            }
            _ => {
                return Err(format!(
                    "unknown fault {name:?}: one of drop-at, error-at, reset-at, \
                     withhold-ok-at, delay-ok-at, corrupt-byte"
                ));
            }
        }
        Ok(())
    }
}

/// How the device is built.
#[derive(Debug, Clone)]
pub struct DeviceConfig {
    pub settings: GrblSettings,
    /// Soft limits: the travel from the origin, mm (`$130`, `$131`); `None` turns them off.
    pub travel: Option<[f64; 2]>,
    /// Power up alarm-locked, as GRBL with homing enabled (`$22=1`) does.
    pub locked: bool,
    pub faults: Faults,
}

/// The controller's state, as its status report names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceState {
    Idle,
    Run,
    /// `Hold:1` while decelerating, `Hold:0` once stopped.
    Hold(u8),
    Alarm,
    Check,
    /// Running a `$J=` jog.
    Jog,
}

impl DeviceState {
    fn name(self) -> String {
        match self {
            DeviceState::Idle => "Idle".into(),
            DeviceState::Run => "Run".into(),
            DeviceState::Hold(n) => format!("Hold:{n}"),
            DeviceState::Alarm => "Alarm".into(),
            DeviceState::Check => "Check".into(),
            DeviceState::Jog => "Jog".into(),
        }
    }
}

/// Counters and the log the tests read.
#[derive(Debug, Clone, Default)]
pub struct Record {
    /// Every G-code line accepted into the planner (`ok`'d or withheld), in order, as received.
    pub accepted: Vec<String>,
    /// Bytes lost because the receive buffer was full.
    pub overflow_bytes: usize,
    /// Straight blocks the steppers finished.
    pub blocks_done: usize,
    /// `error:N` answers sent, with the G-code line count they answered.
    pub errors: Vec<(usize, u8)>,
    pub alarms: Vec<u8>,
    pub resets: usize,
    /// Seconds (device time) with the laser firing.
    pub laser_on_seconds: f64,
    /// Seconds (device time) the axes spent moving: the job's machine time.
    pub motion_seconds: f64,
    /// Seconds (device time) spent in `G4` dwells.
    pub dwell_seconds: f64,
    /// Status reports sent.
    pub reports: usize,
}

/// The answer a line gets once all its moves are in the planner.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Reply {
    Ok,
    /// `ok` after this many more seconds.
    Delayed(f64),
    Withheld,
}

/// GRBL's `$$` list in its order, with the generic build's defaults.
const DEFAULT_SETTINGS: [(u32, f64); 34] = [
    (0, 10.0),
    (1, 25.0),
    (2, 0.0),
    (3, 0.0),
    (4, 0.0),
    (5, 0.0),
    (6, 0.0),
    (10, 1.0),
    (11, 0.010),
    (12, 0.002),
    (13, 0.0),
    (20, 0.0),
    (21, 0.0),
    (22, 0.0),
    (23, 0.0),
    (24, 25.0),
    (25, 500.0),
    (26, 250.0),
    (27, 1.0),
    (30, 1000.0),
    (31, 0.0),
    (32, 0.0),
    (100, 250.0),
    (101, 250.0),
    (102, 250.0),
    (110, 500.0),
    (111, 500.0),
    (112, 500.0),
    (120, 10.0),
    (121, 10.0),
    (122, 10.0),
    (130, 200.0),
    (131, 200.0),
    (132, 200.0),
];

/// A simulated GRBL 1.1 controller.
pub struct Device {
    config: DeviceConfig,
    /// `$n` values, in `$$` order.
    settings: Vec<(u32, f64)>,
    rx: VecDeque<u8>,
    rx_capacity: usize,
    line: Vec<u8>,
    bytes_received: usize,
    gcode_lines: usize,
    parser: MachineState,
    /// Planner, segment buffer and steppers: the firmware's own timing, as the estimator's.
    motion: Motion,
    /// Actions of the current line still waiting for room in the planner.
    pending: VecDeque<Action>,
    reply: Option<Reply>,
    dwell_left: f64,
    decel_left: f64,
    state: DeviceState,
    position: [f64; 3],
    /// Where the last planned move ends (the position once the planner has run dry).
    planned: [f64; 3],
    /// Feed, rapid and spindle overrides, percent.
    overrides: [u32; 3],
    /// A jog cancel (0x85) is decelerating; the planner is flushed when it ends.
    jog_cancelling: bool,
    /// The next status report carries `WCO:` and `Ov:` (they changed since the last one).
    report_offsets: bool,
    status_requested: bool,
    reset_requested: bool,
    link_down: bool,
    out: Vec<u8>,
    pub record: Record,
}

impl Device {
    pub fn new(config: DeviceConfig) -> Self {
        let settings = Self::settings_from(&config);
        let rx_capacity = config.settings.rx_buffer_bytes;
        let mut d = Device {
            parser: MachineState::for_machine(&config.settings),
            motion: Motion::new(
                Limits::from_grbl(&config.settings),
                config.settings.stepper_idle_lock_ms,
            ),
            config,
            settings,
            rx: VecDeque::with_capacity(rx_capacity),
            rx_capacity,
            line: Vec::new(),
            bytes_received: 0,
            gcode_lines: 0,
            pending: VecDeque::new(),
            reply: None,
            dwell_left: 0.0,
            decel_left: 0.0,
            state: DeviceState::Idle,
            position: [0.0; 3],
            planned: [0.0; 3],
            overrides: [100; 3],
            jog_cancelling: false,
            report_offsets: false,
            status_requested: false,
            reset_requested: false,
            link_down: false,
            out: Vec::new(),
            record: Record::default(),
        };
        d.say(&format!("\r\n{BANNER}"));
        if d.config.locked {
            d.state = DeviceState::Alarm;
            d.say("[MSG:'$H'|'$X' to unlock]");
        }
        d
    }

    fn settings_from(config: &DeviceConfig) -> Vec<(u32, f64)> {
        let g = &config.settings;
        let mut values = DEFAULT_SETTINGS.to_vec();
        let mut set = |n: u32, v: f64| {
            if let Some(slot) = values.iter_mut().find(|(k, _)| *k == n) {
                slot.1 = v;
            }
        };
        set(1, f64::from(g.stepper_idle_lock_ms));
        set(11, g.junction_deviation_mm);
        set(12, g.arc_tolerance_mm);
        set(30, g.spindle_max);
        set(31, g.spindle_min);
        set(32, if g.laser_mode { 1.0 } else { 0.0 });
        for (i, (rate, accel)) in [
            (g.max_rate_mm_min.x, g.acceleration_mm_s2.x),
            (g.max_rate_mm_min.y, g.acceleration_mm_s2.y),
            (g.max_rate_mm_min.z, g.acceleration_mm_s2.z),
        ]
        .into_iter()
        .enumerate()
        {
            set(110 + i as u32, rate);
            set(120 + i as u32, accel);
        }
        for (i, steps) in g.steps_per_mm.to_array().into_iter().enumerate() {
            set(100 + i as u32, steps);
        }
        if config.locked || g.homing {
            set(22, 1.0);
        }
        if let Some([w, h]) = config.travel {
            set(20, 1.0);
            set(130, w);
            set(131, h);
        }
        values
    }

    fn setting(&self, n: u32) -> f64 {
        self.settings
            .iter()
            .find(|(k, _)| *k == n)
            .map_or(0.0, |s| s.1)
    }

    /// The settings now in force, as the estimator's planner reads them.
    fn grbl_settings(&self) -> GrblSettings {
        let mut g = self.config.settings;
        let axes = |base: u32| crate::machine::Axes {
            x: self.setting(base),
            y: self.setting(base + 1),
            z: self.setting(base + 2),
        };
        g.stepper_idle_lock_ms = self.setting(1) as u32;
        g.steps_per_mm = axes(100);
        g.max_rate_mm_min = axes(110);
        g.acceleration_mm_s2 = axes(120);
        g.junction_deviation_mm = self.setting(11);
        g.arc_tolerance_mm = self.setting(12);
        g.spindle_max = self.setting(30);
        g.spindle_min = self.setting(31);
        g.laser_mode = self.setting(32) != 0.0;
        g
    }

    fn say(&mut self, line: &str) {
        self.out.extend_from_slice(line.as_bytes());
        self.out.extend_from_slice(b"\r\n");
    }

    /// Bytes the controller has sent since the last call.
    pub fn take_output(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.out)
    }

    pub fn state(&self) -> DeviceState {
        self.state
    }

    pub fn position(&self) -> [f64; 3] {
        self.position
    }

    /// Whether the link went down (the drop fault): the runner closes the port.
    pub fn link_down(&self) -> bool {
        self.link_down
    }

    /// Whether the axes are moving (a hold still decelerating counts, and a jog).
    pub fn moving(&self) -> bool {
        matches!(
            self.state,
            DeviceState::Run | DeviceState::Hold(1) | DeviceState::Jog
        )
    }

    /// The work coordinate offset in force (G54–G59 plus G92), mm.
    pub fn work_offset(&self) -> [f64; 3] {
        self.parser.work_offset()
    }

    /// Whether the laser fires now: in laser mode only during a feed move that is running; with
    /// laser mode off the spindle output stays on whenever M3/M4 is set with S > 0.
    pub fn laser_on(&self) -> bool {
        if self.setting(32) != 0.0 {
            self.state == DeviceState::Run && self.motion.running_laser()
        } else {
            self.parser.laser_on()
        }
    }

    /// Nothing left to do: no motion, nothing queued, nothing waiting in the buffer.
    pub fn is_quiet(&self) -> bool {
        self.motion.is_idle()
            && self.pending.is_empty()
            && self.reply.is_none()
            && self.rx.is_empty()
            && self.dwell_left <= 0.0
    }

    /// One byte from the host, as GRBL's serial interrupt takes it.
    pub fn receive(&mut self, byte: u8) {
        if self.link_down {
            return;
        }
        match byte {
            b'?' => self.status_requested = true,
            // A feed hold during a jog cancels the jog, as GRBL does.
            b'!' | 0x85 if self.state == DeviceState::Jog => self.cancel_jog(),
            b'!' => {
                if self.state == DeviceState::Run {
                    let speed = self.motion.speed();
                    let accel = self.config.settings.acceleration_mm_s2.x.max(1e-3);
                    self.decel_left = speed / accel;
                    self.state = DeviceState::Hold(1);
                }
            }
            b'~' => {
                if let DeviceState::Hold(_) = self.state {
                    self.state = DeviceState::Run;
                }
            }
            0x18 => self.reset_requested = true,
            0x90..=0x9D => {
                self.report_offsets = true;
                self.set_override(byte);
            }
            // Safety door, jog cancel when not jogging, spindle stop and coolant toggles:
            // accepted, not modelled.
            0x84 | 0x85 | 0x9E | 0xA0 | 0xA1 => {}
            _ => {
                self.bytes_received += 1;
                let byte = if self.config.faults.corrupt_byte == Some(self.bytes_received) {
                    byte ^ 0x04
                } else {
                    byte
                };
                if self.rx.len() < self.rx_capacity {
                    self.rx.push_back(byte);
                } else {
                    self.record.overflow_bytes += 1;
                }
            }
        }
    }

    /// Feed (0x90–0x94), rapid (0x95–0x97) and spindle (0x99–0x9D) overrides, within GRBL's
    /// 10–200 %.
    fn set_override(&mut self, byte: u8) {
        let (slot, change): (usize, i32) = match byte {
            0x90 => (0, 0),
            0x91 => (0, 10),
            0x92 => (0, -10),
            0x93 => (0, 1),
            0x94 => (0, -1),
            0x95 => return self.overrides[1] = 100,
            0x96 => return self.overrides[1] = 50,
            0x97 => return self.overrides[1] = 25,
            0x99 => (2, 0),
            0x9A => (2, 10),
            0x9B => (2, -10),
            0x9C => (2, 1),
            0x9D => (2, -1),
            _ => return,
        };
        self.overrides[slot] = if change == 0 {
            100
        } else {
            (self.overrides[slot] as i32 + change).clamp(10, 200) as u32
        };
    }

    /// 0x85 (or a feed hold) while jogging: decelerate, then drop the rest of the jog.
    fn cancel_jog(&mut self) {
        if !self.jog_cancelling {
            let accel = self.config.settings.acceleration_mm_s2.x.max(1e-3);
            self.decel_left = self.motion.speed() / accel;
            self.jog_cancelling = true;
        }
    }

    /// Lets `dt` seconds of device time pass: realtime requests, motion, then as many lines as
    /// the planner takes.
    pub fn step(&mut self, dt: f64) {
        if self.reset_requested {
            self.reset_requested = false;
            self.soft_reset();
        }
        if self.status_requested {
            self.status_requested = false;
            self.report_status();
        }
        self.advance_motion(dt);
        if let Some(Reply::Delayed(left)) = &mut self.reply {
            *left -= dt;
        }
        while self.feed_planner() {
            if self.link_down {
                break;
            }
            match self.next_line() {
                Some(line) => self.execute_line(&line),
                None => break,
            }
        }
        // GRBL starts the cycle once the serial buffer is drained or the planner is full.
        if matches!(
            self.state,
            DeviceState::Idle | DeviceState::Run | DeviceState::Jog
        ) {
            self.motion.start_cycle();
        }
    }

    fn advance_motion(&mut self, dt: f64) {
        let mut t = dt;
        match self.state {
            DeviceState::Hold(1) => {
                self.decel_left -= t;
                if self.decel_left <= 0.0 {
                    self.state = DeviceState::Hold(0);
                }
                return;
            }
            DeviceState::Hold(_) | DeviceState::Alarm => return,
            DeviceState::Jog if self.jog_cancelling => {
                self.decel_left -= t;
                if self.decel_left <= 0.0 {
                    self.jog_cancelling = false;
                    self.flush_motion();
                    self.state = DeviceState::Idle;
                }
                return;
            }
            _ => {}
        }
        if self.dwell_left > 0.0 {
            let d = self.dwell_left.min(t);
            self.dwell_left -= d;
            self.record.dwell_seconds += d;
            t -= d;
        }
        while t > 0.0 {
            let Some(event) = self.motion.next_event() else {
                break;
            };
            let rate = f64::from(if self.motion.running_rapid() {
                self.overrides[1]
            } else {
                self.overrides[0]
            }) / 100.0;
            let used = (event / rate).min(t);
            let laser = self.laser_on();
            let moving = self.motion.speed() > 0.0;
            let blocks_done = &mut self.record.blocks_done;
            let machine = self.motion.advance(used * rate, |_, _| *blocks_done += 1);
            if moving {
                self.record.motion_seconds += used;
                if laser {
                    self.record.laser_on_seconds += used;
                }
            }
            t -= used;
            if machine <= 0.0 && used <= 0.0 {
                break;
            }
        }
        self.position = self.motion.position();
        if self.motion.is_running() && self.state == DeviceState::Idle {
            self.state = DeviceState::Run;
        }
        if !self.motion.is_running()
            && self.motion.next_event().is_none()
            && matches!(self.state, DeviceState::Run | DeviceState::Jog)
        {
            self.state = DeviceState::Idle;
        }
    }

    /// Moves the current line's actions into the planner while it has room; sends the line's
    /// reply once they are all in. Returns whether the parser is free for the next line.
    fn feed_planner(&mut self) -> bool {
        while let Some(action) = self.pending.front() {
            match action {
                Action::Move(m) => {
                    if self.motion.planner_full() {
                        return false;
                    }
                    let m = *m;
                    self.pending.pop_front();
                    if !self.plan(m) {
                        return true;
                    }
                }
                Action::Sync { dwell_seconds } => {
                    // GRBL's protocol_buffer_synchronize: wait for the planner to empty.
                    if !self.motion.is_idle() || self.dwell_left > 0.0 {
                        return false;
                    }
                    self.dwell_left = if *dwell_seconds > 0.0 {
                        dwell_time(*dwell_seconds)
                    } else {
                        0.0
                    };
                    self.pending.pop_front();
                }
            }
        }
        match self.reply {
            Some(Reply::Ok) => {
                self.reply = None;
                self.say("ok");
                true
            }
            Some(Reply::Delayed(left)) if left <= 0.0 => {
                self.reply = None;
                self.say("ok");
                true
            }
            Some(Reply::Delayed(_)) => false,
            Some(Reply::Withheld) => {
                self.reply = None;
                true
            }
            None => true,
        }
    }

    /// Queues one straight move, checking soft limits first. Returns false when the move
    /// raised an alarm instead.
    fn plan(&mut self, m: Move) -> bool {
        if m.is_empty_in(self.motion.limits()) {
            return true;
        }
        let start = self.planned;
        let end = [0, 1, 2].map(|i| start[i] + m.delta[i]);
        if let Some([w, h]) = self.config.travel {
            let inside = |p: [f64; 3]| {
                (-1e-6..=w + 1e-6).contains(&p[0]) && (-1e-6..=h + 1e-6).contains(&p[1])
            };
            if !inside(end) {
                self.alarm(2, "Reset to continue");
                return false;
            }
        }
        self.planned = end;
        // Check mode blocks the planner; soft limits still apply (as in GRBL's mc_line).
        if self.state == DeviceState::Check {
            return true;
        }
        self.motion.push(&m, 0);
        true
    }

    /// Stops everything at once and locks the controller (limits, reset in motion).
    fn alarm(&mut self, code: u8, message: &str) {
        self.say(&format!("ALARM:{code}"));
        self.record.alarms.push(code);
        self.flush_motion();
        // GRBL resets itself into the alarm state (`mc_reset`): the parser starts afresh.
        self.parser = self.parser.after_reset(self.position);
        self.state = DeviceState::Alarm;
        self.say(&format!("[MSG:{message}]"));
    }

    fn flush_motion(&mut self) {
        self.motion = self.fresh_motion();
        self.pending.clear();
        self.reply = None;
        self.dwell_left = 0.0;
        self.parser.place_at(self.position);
        self.planned = self.position;
    }

    /// 0x18: motion stops, buffers empty, the laser goes off; `ALARM:3` if it was moving.
    fn soft_reset(&mut self) {
        let locked = self.moving() || self.state == DeviceState::Alarm;
        if self.moving() {
            self.say("ALARM:3");
            self.record.alarms.push(3);
        }
        self.flush_motion();
        self.parser = self.parser.after_reset(self.position);
        self.rx.clear();
        self.line.clear();
        self.overrides = [100; 3];
        self.jog_cancelling = false;
        self.record.resets += 1;
        self.say(&format!("\r\n{BANNER}"));
        if locked {
            self.state = DeviceState::Alarm;
            self.say("[MSG:'$H'|'$X' to unlock]");
        } else {
            self.state = DeviceState::Idle;
        }
    }

    fn report_status(&mut self) {
        self.record.reports += 1;
        let [x, y, z] = self.position;
        let blocks = PLANNER_BLOCKS - self.motion.planner_len();
        let feed = 60.0 * self.motion.speed();
        let power = if self.laser_on() {
            self.parser.power
        } else {
            0.0
        };
        let mut s = format!(
            "<{}|MPos:{:.3},{:.3},{:.3}|Bf:{},{}|FS:{:.0},{:.0}",
            self.state.name(),
            x,
            y,
            z,
            blocks,
            self.rx_capacity - self.rx.len(),
            feed,
            power
        );
        if self.record.reports % 10 == 1 || std::mem::take(&mut self.report_offsets) {
            let [ox, oy, oz] = self.parser.work_offset();
            s.push_str(&format!(
                "|WCO:{},{},{}",
                coordinate(ox),
                coordinate(oy),
                coordinate(oz)
            ));
            let [f, r, sp] = self.overrides;
            s.push_str(&format!("|Ov:{f},{r},{sp}"));
        }
        s.push('>');
        self.say(&s);
    }

    /// The next complete line from the receive buffer, if one has arrived.
    fn next_line(&mut self) -> Option<String> {
        while let Some(b) = self.rx.pop_front() {
            match b {
                b'\n' | b'\r' => {
                    let text = String::from_utf8_lossy(&self.line).into_owned();
                    self.line.clear();
                    return Some(text);
                }
                _ => self.line.push(b),
            }
        }
        None
    }

    fn error(&mut self, code: u8) {
        self.record.errors.push((self.gcode_lines, code));
        self.say(&format!("error:{code}"));
    }

    fn execute_line(&mut self, text: &str) {
        let parsed = parse_line(text);
        if let Ok(Line::System(cmd)) = &parsed {
            return self.system(cmd);
        }
        if let Ok(Line::Empty) = &parsed {
            return self.say("ok");
        }
        self.gcode_lines += 1;
        let n = self.gcode_lines;
        let faults = &self.config.faults;
        if faults.drop_at_line == Some(n) {
            self.link_down = true;
            self.rx.clear();
            return;
        }
        if faults.reset_at_line == Some(n) {
            self.soft_reset();
            return;
        }
        if let Some((_, code)) = faults.error_at_line.filter(|(at, _)| *at == n) {
            return self.error(code);
        }
        let reply = if faults.withhold_ok_at_line == Some(n) {
            Reply::Withheld
        } else if let Some((_, secs)) = faults.delay_ok.filter(|(at, _)| *at == n) {
            Reply::Delayed(secs)
        } else {
            Reply::Ok
        };
        if matches!(self.state, DeviceState::Alarm | DeviceState::Jog) {
            return self.error(9);
        }
        let block = match parsed {
            Ok(Line::Block(b)) => b,
            Err(e) => return self.error(e.code),
            Ok(_) => unreachable!("system and empty lines returned above"),
        };
        let mut actions = Vec::new();
        // GRBL checks a whole block before changing any state: work on a copy.
        let mut parser = self.parser.clone();
        if let Err(e) = parser.apply(&block, &mut actions) {
            return self.error(e.code);
        }
        if parser.work_offset() != self.parser.work_offset() {
            self.report_offsets = true;
        }
        self.parser = parser;
        self.record.accepted.push(text.trim().to_string());
        self.pending.extend(actions);
        self.reply = Some(reply);
    }

    /// `$` commands.
    fn system(&mut self, cmd: &str) {
        let idle = matches!(
            self.state,
            DeviceState::Idle | DeviceState::Alarm | DeviceState::Check
        ) && self.is_motionless();
        match cmd {
            "" => {
                self.say("[HLP:$$ $# $G $I $N $x=val $Nx=line $J=line $SLP $C $X $H ~ ! ? ctrl-x]");
            }
            "$" => {
                if !idle {
                    return self.error(8);
                }
                let lines: Vec<String> = self
                    .settings
                    .iter()
                    .map(|(k, v)| format!("${k}={}", setting_text(*k, *v)))
                    .collect();
                lines.iter().for_each(|l| self.say(l));
            }
            "X" | "x" => {
                if self.state == DeviceState::Alarm {
                    self.state = DeviceState::Idle;
                    self.say("[MSG:Caution: Unlocked]");
                }
            }
            "H" | "h" => {
                if self.setting(22) == 0.0 {
                    return self.error(5);
                }
                if !idle {
                    return self.error(8);
                }
                self.position = [0.0; 3];
                self.motion = self.fresh_motion();
                self.parser = self.parser.after_reset(self.position);
                self.planned = self.position;
                self.state = DeviceState::Idle;
            }
            jog if jog.len() > 2 && jog[..2].eq_ignore_ascii_case("J=") => {
                if let Err(code) = self.jog(&jog[2..]) {
                    return self.error(code);
                }
            }
            "C" | "c" => {
                if self.state == DeviceState::Check {
                    self.say("[MSG:Disabled]");
                    self.say("ok");
                    self.state = DeviceState::Idle;
                    self.soft_reset();
                    return;
                }
                if !idle || self.state == DeviceState::Alarm {
                    return self.error(8);
                }
                self.state = DeviceState::Check;
                self.say("[MSG:Enabled]");
            }
            "I" | "i" => {
                self.say("[VER:1.1h.20190830:]");
                self.say(&format!("[OPT:V,{},{}]", PLANNER_BLOCKS, self.rx_capacity));
            }
            "G" | "g" => {
                let m = match self.parser.spindle {
                    crate::gcode::interpret::Spindle::Off => "M5",
                    crate::gcode::interpret::Spindle::Clockwise => "M3",
                    crate::gcode::interpret::Spindle::CounterClockwise => "M4",
                };
                let s = format!(
                    "[GC:G0 {} G17 G21 G90 G94 {m} M9 T0 F0 S{}]",
                    self.parser.system_name(),
                    fixed3(self.parser.power)
                );
                self.say(&s);
            }
            "#" => {
                let triple = |v: [f64; 3]| v.map(coordinate).join(",");
                let systems = self.parser.systems;
                for (i, offset) in systems.iter().enumerate() {
                    self.say(&format!("[G{}:{}]", 54 + i, triple(*offset)));
                }
                self.say(&format!("[G28:{}]", triple([0.0; 3])));
                self.say(&format!("[G30:{}]", triple([0.0; 3])));
                let g92 = self.parser.g92;
                self.say(&format!("[G92:{}]", triple(g92)));
                self.say("[TLO:0.000]");
                self.say("[PRB:0.000,0.000,0.000:0]");
            }
            "N" | "n" => {
                self.say("$N0=");
                self.say("$N1=");
            }
            _ => {
                let Some((key, value)) = cmd.split_once('=') else {
                    return self.error(3);
                };
                if !idle {
                    return self.error(8);
                }
                let (Ok(key), Ok(value)) = (key.trim().parse::<u32>(), value.trim().parse::<f64>())
                else {
                    return self.error(3);
                };
                if value < 0.0 {
                    return self.error(4);
                }
                match self.settings.iter_mut().find(|(k, _)| *k == key) {
                    Some(slot) => slot.1 = value,
                    None => return self.error(3),
                }
                self.motion = self.fresh_motion();
            }
        }
        self.say("ok");
    }

    /// `$J=…`: a jog as GRBL's `gc_execute_line` takes it (only G20/G21, G90/G91 and G53
    /// beside the axis words and a required F; the parser's modes are not changed), checked
    /// against the soft limits (error:15, no alarm), run in the `Jog` state. Only from Idle or
    /// another jog (error:8).
    fn jog(&mut self, text: &str) -> Result<(), u8> {
        if !matches!(self.state, DeviceState::Idle | DeviceState::Jog) {
            return Err(8);
        }
        let block = match parse_line(text) {
            Ok(Line::Block(b)) => b,
            Ok(_) => return Err(16),
            Err(e) => return Err(e.code),
        };
        // The word loop first, as for any line: a letter GRBL does not read, a word twice.
        for word in block.order.iter() {
            let known = matches!(word.letter, b'G' | b'M')
                || crate::gcode::parse::reads_word(self.config.settings.axes, word.letter);
            if !known {
                return Err(20);
            }
            if word.repeated {
                return Err(25);
            }
        }
        let allowed_g = |g: u16| matches!(g, 200 | 210 | 900 | 910 | 530);
        let allowed_word = |l: u8| matches!(l, b'X' | b'Y' | b'Z' | b'F');
        if !block.m.is_empty()
            || !block.g.iter().all(allowed_g)
            || !crate::gcode::parse::WORDS
                .iter()
                .all(|&l| block.get(l).is_none() || allowed_word(l))
        {
            return Err(16);
        }
        let feed = block.get(b'F').ok_or(22u8)?;
        let unit = if block.g.contains(200) || (self.parser.inches() && !block.g.contains(210)) {
            25.4
        } else {
            1.0
        };
        let relative = block.g.contains(910) || (self.parser.relative() && !block.g.contains(900));
        let offset = self.parser.work_offset();
        let start = self.parser.machine_position();
        let mut target = start;
        for (i, letter) in [b'X', b'Y', b'Z'].into_iter().enumerate() {
            if let Some(v) = block.get(letter) {
                target[i] = if block.g.contains(530) {
                    v * unit
                } else if relative {
                    start[i] + v * unit
                } else {
                    v * unit + offset[i]
                };
            }
        }
        if let Some([w, h]) = self.config.travel {
            let inside = |v: f64, max: f64| (-1e-6..=max + 1e-6).contains(&v);
            if !inside(target[0], w) || !inside(target[1], h) {
                return Err(15);
            }
        }
        let delta = [0, 1, 2].map(|i| target[i] - self.planned[i]);
        let m = Move {
            target,
            delta,
            feed: Some(feed * unit / 60.0),
            laser_on: false,
        };
        self.parser.position = [0, 1, 2].map(|i| target[i] - offset[i]);
        if !m.is_empty_in(self.motion.limits()) {
            self.planned = target;
            self.motion.push(&m, 0);
            self.state = DeviceState::Jog;
        }
        Ok(())
    }

    fn is_motionless(&self) -> bool {
        self.motion.is_idle() && self.pending.is_empty()
    }

    /// An empty planner and segment buffer for the settings now in force, at the head.
    fn fresh_motion(&self) -> Motion {
        let g = self.grbl_settings();
        Motion::new(Limits::from_grbl(&g), g.stepper_idle_lock_ms).at(self.position)
    }
}

/// A coordinate as GRBL prints it: three decimals, no `-0.000`.
fn coordinate(v: f64) -> String {
    format!("{:.3}", v + 0.0)
}

/// Integer settings print without decimals, as GRBL does.
fn setting_text(key: u32, v: f64) -> String {
    if key < 100 && !matches!(key, 11 | 12 | 24 | 25 | 27 | 130..=132) {
        format!("{}", v.round() as i64)
    } else {
        format!("{v:.3}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grbl::protocol::{Response, State, parse_response};

    fn device_with(faults: Faults) -> Device {
        let p = crate::machine::Profile::load("ortur-lm2-pro").unwrap();
        let mut d = Device::new(DeviceConfig {
            settings: p.grbl.unwrap(),
            travel: p.bed.map(|b| [b.width_mm, b.height_mm]),
            locked: false,
            faults,
        });
        d.take_output();
        d
    }

    fn device() -> Device {
        device_with(Faults::default())
    }

    fn send(d: &mut Device, text: &str) -> String {
        text.bytes().for_each(|b| d.receive(b));
        d.step(0.0);
        String::from_utf8(d.take_output()).unwrap()
    }

    fn status(d: &mut Device) -> crate::grbl::protocol::Status {
        let out = send(d, "?");
        match parse_response(out.trim_end()) {
            Response::Status(s) => s,
            other => panic!("not a status report: {out:?} → {other:?}"),
        }
    }

    #[test]
    fn check_mode_toggles() {
        let mut d = device();
        assert_eq!(send(&mut d, "$C\n"), "[MSG:Enabled]\r\nok\r\n");
        assert_eq!(send(&mut d, "G1 X10 F100\n"), "ok\r\n");
        let out = send(&mut d, "$C\n");
        assert!(out.starts_with("[MSG:Disabled]\r\nok\r\n"), "{out:?}");
        assert!(out.contains(BANNER));
        assert_eq!(d.record.blocks_done, 0);
    }

    #[test]
    fn a_full_planner_holds_back_the_ok() {
        let mut d = device();
        let mut oks = 0;
        for i in 0..20 {
            let out = send(&mut d, &format!("G1 X{} F600\n", 10 + i * 10));
            oks += out.matches("ok").count();
        }
        // 15 blocks fit (the one running among them); the rest wait in the buffer.
        assert_eq!(oks, PLANNER_BLOCKS);
        assert_eq!(status(&mut d).buffer.unwrap().0, 0);
        d.step(1.1); // the first 10 mm at 10 mm/s, with acceleration
        let out = String::from_utf8(d.take_output()).unwrap();
        assert!(out.contains("ok"), "a finished block frees a slot: {out:?}");
    }

    #[test]
    fn motion_takes_the_planners_time_and_the_laser_fires_only_on_feed_moves() {
        let mut d = device();
        send(&mut d, "M4 S500\nG0 X10\n");
        d.step(0.05);
        assert!(!d.laser_on(), "the laser fired on a rapid");
        send(&mut d, "G1 X110 F6000\n");
        for _ in 0..100 {
            d.step(0.01);
        }
        assert!(d.laser_on());
        assert_eq!(status(&mut d).state, Some(State::Run));
        for _ in 0..300 {
            d.step(0.01);
        }
        assert_eq!(status(&mut d).state, Some(State::Idle));
        assert_eq!(d.position(), [110.0, 0.0, 0.0]);
        assert!(!d.laser_on());
        // 100 mm at 100 mm/s with 2,500 mm/s² ramps: a little over 1 s.
        assert!(
            (d.record.laser_on_seconds - 1.04).abs() < 0.02,
            "{}",
            d.record.laser_on_seconds
        );
    }

    /// Runs the device until it is idle (at most `seconds`).
    fn run_for(d: &mut Device, seconds: f64) {
        for _ in 0..(seconds * 100.0) as usize {
            d.step(0.01);
        }
        d.take_output();
    }

    #[test]
    fn jogs_run_in_their_own_state_refuse_what_grbl_refuses_and_cancel_short() {
        let mut d = device();
        assert_eq!(send(&mut d, "$J=G91 X10 F600\n"), "ok\r\n");
        d.step(0.05);
        assert_eq!(status(&mut d).state, Some(State::Jog));
        // G-code waits while a jog runs (error:9), as GRBL's protocol loop has it.
        assert_eq!(send(&mut d, "G0 X1\n"), "error:9\r\n");
        run_for(&mut d, 2.0);
        assert_eq!(d.position(), [10.0, 0.0, 0.0]);
        assert_eq!(status(&mut d).state, Some(State::Idle));
        // The jog's G91 was its own: the parser is still absolute.
        send(&mut d, "G0 X5\n");
        run_for(&mut d, 1.0);
        assert_eq!(d.position(), [5.0, 0.0, 0.0]);
        // Past the soft limits: error:15 and no alarm; no F: error:22; an M word: error:16.
        assert_eq!(send(&mut d, "$J=X500 F600\n"), "error:15\r\n");
        assert_eq!(send(&mut d, "$J=G91 X1\n"), "error:22\r\n");
        assert_eq!(send(&mut d, "$J=G91 X1 F100 M3\n"), "error:16\r\n");
        assert!(d.record.alarms.is_empty());
        // Jog cancel stops a long jog short of its end and leaves the controller idle.
        send(&mut d, "$J=G91 Y300 F3000\n");
        run_for(&mut d, 0.5);
        d.receive(0x85);
        run_for(&mut d, 1.0);
        let y = d.position()[1];
        assert!(y > 1.0 && y < 100.0, "stopped at Y{y}");
        assert_eq!(status(&mut d).state, Some(State::Idle));
        run_for(&mut d, 5.0);
        assert_eq!(d.position()[1], y, "the rest of the jog was dropped");
    }

    #[test]
    fn work_offsets_are_reported_and_a_reset_keeps_g54_but_not_g92() {
        let mut d = device();
        send(&mut d, "G0 X20 Y10\n");
        run_for(&mut d, 1.0);
        assert_eq!(send(&mut d, "G10 L20 P1 X0 Y0\n"), "ok\r\n");
        let s = status(&mut d);
        assert_eq!(
            s.work_offset,
            Some([20.0, 10.0, 0.0]),
            "WCO comes after a change"
        );
        let table = send(&mut d, "$#\n");
        assert!(table.contains("[G54:20.000,10.000,0.000]"), "{table}");
        // Moves are in work coordinates from here.
        send(&mut d, "G0 X5 Y5\n");
        run_for(&mut d, 1.0);
        assert_eq!(d.position(), [25.0, 15.0, 0.0]);
        send(&mut d, "G92 X0\n");
        assert!(send(&mut d, "$#\n").contains("[G92:5.000,0.000,0.000]"));
        d.receive(0x18);
        d.step(0.0);
        d.take_output();
        let table = send(&mut d, "$#\n");
        assert!(table.contains("[G54:20.000,10.000,0.000]"), "{table}");
        assert!(table.contains("[G92:0.000,0.000,0.000]"), "{table}");
    }

    #[test]
    fn feed_hold_stops_dark_and_resume_goes_on() {
        let mut d = device();
        send(&mut d, "M4 S500\nG1 X200 F3000\n");
        d.step(0.5);
        assert!(d.laser_on());
        send(&mut d, "!");
        d.step(0.1);
        assert!(!d.laser_on(), "the laser stays on in a hold");
        let held = d.position();
        d.step(1.0);
        assert_eq!(d.position(), held);
        assert_eq!(status(&mut d).state, Some(State::Hold(0)));
        send(&mut d, "~");
        d.step(0.5);
        assert!(d.position()[0] > held[0]);
    }

    #[test]
    fn reset_in_motion_alarms_and_locks_until_unlocked() {
        let mut d = device();
        send(&mut d, "M4 S500\nG1 X200 F3000\n");
        d.step(0.5);
        let out = send(&mut d, "\u{18}");
        assert!(out.starts_with("ALARM:3\r\n"), "{out:?}");
        assert!(
            out.contains(BANNER) && out.contains("'$X' to unlock"),
            "{out:?}"
        );
        assert!(!d.moving() && !d.laser_on());
        assert_eq!(send(&mut d, "G1 X10\n"), "error:9\r\n");
        assert!(send(&mut d, "$X\n").ends_with("ok\r\n"));
        assert_eq!(send(&mut d, "G1 X10 F100\n"), "ok\r\n");
    }

    #[test]
    fn settings_can_be_read_and_written() {
        let mut d = device();
        let dump = send(&mut d, "$$\n");
        assert!(dump.contains("$110=10000.000\r\n"), "{dump}");
        assert!(dump.contains("$32=1\r\n"), "{dump}");
        assert_eq!(send(&mut d, "$110=5000\n"), "ok\r\n");
        assert!(send(&mut d, "$$\n").contains("$110=5000.000"));
        assert_eq!(send(&mut d, "$999=1\n"), "error:3\r\n");
        assert_eq!(send(&mut d, "$110=-1\n"), "error:4\r\n");
        assert!(send(&mut d, "$I\n").contains("[OPT:V,15,128]"));
    }

    #[test]
    fn soft_limits_raise_alarm_2() {
        let mut d = device();
        let out = send(&mut d, "G1 X500 F1000\n");
        assert!(out.starts_with("ALARM:2"), "{out:?}");
        assert_eq!(d.state(), DeviceState::Alarm);
        assert!(d.is_quiet());
    }

    #[test]
    fn g_code_errors_carry_grbls_codes() {
        let mut d = device();
        assert_eq!(send(&mut d, "G1 X10\n"), "error:22\r\n"); // no feed yet
        assert_eq!(send(&mut d, "G1 X10 X20 F10\n"), "error:25\r\n");
        assert_eq!(send(&mut d, "Q1\n"), "error:20\r\n");
        assert_eq!(send(&mut d, "\n"), "ok\r\n");
    }

    #[test]
    fn a_corrupted_byte_changes_the_line() {
        let mut f = Faults::default();
        f.add("corrupt-byte=1").unwrap();
        let mut d = device_with(f);
        // 'G' (0x47) becomes 'C' (0x43): not a word GRBL knows.
        assert_eq!(send(&mut d, "G0 X1\n"), "error:20\r\n");
    }

    #[test]
    fn fault_specs_parse_and_bad_ones_are_named() {
        let mut f = Faults::default();
        f.add("error-at=12:33").unwrap();
        f.add("delay-ok-at=3:1.5").unwrap();
        assert_eq!(f.error_at_line, Some((12, 33)));
        assert_eq!(f.delay_ok, Some((3, 1.5)));
        assert!(f.add("error-at=12").unwrap_err().contains("error-at=12"));
        assert!(f.add("explode=1").unwrap_err().contains("unknown fault"));
    }
}

//! Machine time of a G-code job without a machine: the job run through GRBL 1.1h's own motion
//! model ([`crate::gcode::stepper`]: its planner, step segment buffer, step timing and `$1`
//! holds), optionally fed through a serial link of a given speed, which starves the planner on
//! dense G-code.

use serde::Serialize;

use crate::gcode::interpret::{Action, MachineState};
use crate::gcode::parse::{self, Line, ProgramError};
use crate::gcode::planner::{Limits, PLANNER_BLOCKS};
use crate::gcode::stepper::{Motion, SEGMENTS_AHEAD, Totals, dwell_time};
use crate::machine::GrblSettings;

/// The estimate `sld estimate --json` prints.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Estimate {
    pub total_seconds: f64,
    pub cutting_seconds: f64,
    pub travel_seconds: f64,
    pub laser_on_seconds: f64,
    pub cut_length_mm: f64,
    pub travel_length_mm: f64,
    pub lines: usize,
    /// Straight moves the planner executed (arcs count their chords).
    pub moves: usize,
    pub dwell_seconds: f64,
    /// Time the steppers were held after motion ran dry before a sync (`$1`).
    pub stepper_lock_seconds: f64,
    /// Time the machine stood waiting for the serial link (only with a baud rate).
    pub starved_seconds: f64,
    pub baud: Option<u32>,
    /// `[[min x, y, z], [max x, y, z]]` of all motion, mm.
    pub bounds_mm: Option<[[f64; 3]; 2]>,
    pub firmware_model: FirmwareModel,
}

/// What the estimate modelled: the firmware, its build and the settings it ran with.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FirmwareModel {
    pub firmware: &'static str,
    pub build: &'static str,
    pub planner_blocks: usize,
    pub segment_buffer: usize,
    pub segment_ms: f64,
    pub steps_per_mm: [f64; 3],
    pub max_rate_mm_min: [f64; 3],
    pub acceleration_mm_s2: [f64; 3],
    pub junction_deviation_mm: f64,
    pub arc_tolerance_mm: f64,
    pub stepper_idle_lock_ms: u32,
    pub laser_mode: bool,
    /// How lines reach the controller.
    pub link: String,
}

impl FirmwareModel {
    fn new(s: &GrblSettings, baud: Option<u32>) -> Self {
        FirmwareModel {
            firmware: "GRBL 1.1h (gnea/grbl): planner.c, stepper.c, gcode.c, motion_control.c",
            build: "default config.h: 3 axes, AMASS, 16 MHz, no M7, no parking",
            planner_blocks: PLANNER_BLOCKS,
            segment_buffer: SEGMENTS_AHEAD,
            segment_ms: 10.0,
            steps_per_mm: s.steps_per_mm.to_array(),
            max_rate_mm_min: s.max_rate_mm_min.to_array(),
            acceleration_mm_s2: s.acceleration_mm_s2.to_array(),
            junction_deviation_mm: s.junction_deviation_mm,
            arc_tolerance_mm: s.arc_tolerance_mm,
            stepper_idle_lock_ms: s.stepper_idle_lock_ms,
            laser_mode: s.laser_mode,
            link: match baud {
                Some(b) => format!("{b} baud, 10 bits a byte"),
                None => "lines arrive as fast as the controller takes them".into(),
            },
        }
    }
}

/// One thing the machine does, with the time its line has fully arrived.
struct Item {
    arrival: f64,
    /// 0-based index of the line it came from.
    line: usize,
    action: Action,
}

/// Estimates a program's run time on a machine with `settings`; with `baud`, lines arrive no
/// faster than the link carries them (10 bits a byte, 8N1).
pub fn estimate(
    text: &str,
    settings: &GrblSettings,
    baud: Option<u32>,
) -> Result<Estimate, ProgramError> {
    analyse(text, settings, baud, false).map(|(e, _)| e)
}

/// The estimate and, for each line of `text`, the machine time at which its work is done
/// (non-decreasing): the driver's ETA reads it at the line the machine is on.
pub fn timeline(
    text: &str,
    settings: &GrblSettings,
    baud: Option<u32>,
) -> Result<(Estimate, Vec<f64>), ProgramError> {
    analyse(text, settings, baud, true)
}

/// The estimate, and with `record` the per-line timeline (left empty otherwise: the plain
/// estimate is the hot loop and keeps no per-line state).
fn analyse(
    text: &str,
    settings: &GrblSettings,
    baud: Option<u32>,
    record: bool,
) -> Result<(Estimate, Vec<f64>), ProgramError> {
    let mut state = MachineState::for_machine(settings);
    let bytes_per_second = baud.map(|b| b as f64 / 10.0);
    let mut items = Vec::new();
    let mut actions = Vec::new();
    let mut sent = 0usize;
    let mut lines = 0usize;
    for (i, raw) in text.lines().enumerate() {
        let line = parse::parse_line(raw).map_err(|error| ProgramError { line: i + 1, error })?;
        lines += 1;
        sent += raw.len() + 1;
        let arrival = bytes_per_second.map_or(0.0, |r| sent as f64 / r);
        if let Line::Block(block) = line {
            if block.block_delete {
                continue;
            }
            actions.clear();
            state
                .apply(&block, &mut actions)
                .map_err(|error| ProgramError { line: i + 1, error })?;
            items.extend(actions.drain(..).map(|action| Item {
                arrival,
                line: i,
                action,
            }));
        }
    }
    let run = run(&items, record.then_some(lines), settings);
    let mut done = run.done;
    // Lines without work (comments, modal settings) are done when the line before them is.
    for i in 1..done.len() {
        done[i] = done[i].max(done[i - 1]);
    }
    let totals = run.totals;
    let estimate = Estimate {
        total_seconds: run.seconds,
        cutting_seconds: totals.cutting_seconds,
        travel_seconds: totals.travel_seconds,
        laser_on_seconds: totals.laser_on_seconds,
        cut_length_mm: totals.cut_length,
        travel_length_mm: totals.travel_length,
        lines,
        moves: totals.moves,
        dwell_seconds: run.dwell_seconds,
        stepper_lock_seconds: (totals.lock_seconds - run.trailing_lock).max(0.0),
        starved_seconds: run.starved_seconds,
        baud,
        bounds_mm: state.bounds.map(|(lo, hi)| [lo, hi]),
        firmware_model: FirmwareModel::new(settings, baud),
    };
    Ok((estimate, done))
}

/// What running the items gave.
struct Run {
    /// From the first motion to the last step (or the end of the last dwell).
    seconds: f64,
    totals: Totals,
    dwell_seconds: f64,
    starved_seconds: f64,
    /// The `$1` hold after the last step, which is not part of the job's time.
    trailing_lock: f64,
    done: Vec<f64>,
}

/// Executes the items as GRBL's main loop does: each line is taken once it has arrived and the
/// planner has room (a sync waits for all motion, the `$1` hold included, to end); the cycle
/// starts when the planner is full, a sync waits, or no line is waiting. With `lines`, also
/// returns when each of them finished.
fn run(items: &[Item], lines: Option<usize>, settings: &GrblSettings) -> Run {
    let mut motion = Motion::new(Limits::from_grbl(settings), settings.stepper_idle_lock_ms);
    let record = lines.is_some();
    let mut done = vec![0.0f64; lines.unwrap_or(0)];
    let (mut clock, mut busy_until) = (0.0f64, 0.0f64);
    let (mut dwell_seconds, mut starved_seconds) = (0.0, 0.0);
    let mut next = 0;
    loop {
        let mut blocked = false;
        while next < items.len() && items[next].arrival <= clock {
            let item = &items[next];
            match &item.action {
                Action::Move(m) => {
                    if motion.planner_full() {
                        blocked = true;
                        break;
                    }
                    if !motion.push(m, item.line) && record {
                        done[item.line] = done[item.line].max(clock);
                    }
                }
                Action::Sync { dwell_seconds: d } => {
                    if !motion.is_idle() {
                        blocked = true;
                        break;
                    }
                    if *d > 0.0 {
                        let t = dwell_time(*d);
                        clock += t;
                        dwell_seconds += t;
                        busy_until = clock;
                    }
                    if record {
                        done[item.line] = done[item.line].max(clock);
                    }
                }
            }
            next += 1;
        }
        motion.start_cycle();
        let Some(mut dt) = motion.next_event() else {
            if next >= items.len() {
                break;
            }
            // Nothing to run: wait for the next line to arrive.
            let wait = (items[next].arrival - clock).max(0.0);
            starved_seconds += wait;
            clock += wait;
            continue;
        };
        if !blocked && next < items.len() {
            dt = dt.min((items[next].arrival - clock).max(0.0));
        }
        let start = clock;
        let lock_before = motion.totals.lock_seconds;
        let used = motion.advance(dt, |line, at| {
            if record {
                done[line] = start + at;
            }
        });
        // Within one advance the steps come first, a `$1` hold (if any) after them.
        let moving = used - (motion.totals.lock_seconds - lock_before);
        if moving > 0.0 {
            busy_until = start + moving;
        }
        clock += used;
    }
    Run {
        seconds: busy_until,
        totals: motion.totals,
        dwell_seconds,
        starved_seconds,
        trailing_lock: clock - busy_until,
        done,
    }
}

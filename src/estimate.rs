//! Machine time of a G-code job without a machine: GRBL's planner run over the job, optionally
//! fed through a serial link of a given speed, which starves the planner on dense G-code.

use serde::Serialize;

use crate::gcode::interpret::{Action, MachineState};
use crate::gcode::parse::{self, Line, ProgramError};
use std::collections::VecDeque;

use crate::gcode::planner::{Limits, Planner, Totals};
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
    /// Time the machine stood waiting for the serial link (only with a baud rate).
    pub starved_seconds: f64,
    pub baud: Option<u32>,
    /// `[[min x, y, z], [max x, y, z]]` of all motion, mm.
    pub bounds_mm: Option<[[f64; 3]; 2]>,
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
    let mut state = MachineState::new(settings.arc_tolerance_mm);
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
    let (totals, mut done) = run(&items, record.then_some(lines), Limits::from_grbl(settings));
    // Lines without work (comments, modal settings) are done when the line before them is.
    for i in 1..done.len() {
        done[i] = done[i].max(done[i - 1]);
    }
    let estimate = Estimate {
        total_seconds: totals.seconds,
        cutting_seconds: totals.cutting_seconds,
        travel_seconds: totals.travel_seconds,
        laser_on_seconds: totals.laser_on_seconds,
        cut_length_mm: totals.cut_length,
        travel_length_mm: totals.travel_length,
        lines,
        moves: totals.moves,
        dwell_seconds: totals.dwell_seconds,
        starved_seconds: totals.starved_seconds,
        baud,
        bounds_mm: state.bounds.map(|(lo, hi)| [lo, hi]),
    };
    Ok((estimate, done))
}

/// Executes the items: the planner takes every move that has arrived (up to its 15 blocks),
/// runs the head block, and waits for the link when it has nothing to run. With `lines`, also
/// returns when each of them finished.
fn run(items: &[Item], lines: Option<usize>, limits: Limits) -> (Totals, Vec<f64>) {
    let mut planner = Planner::new(limits);
    let record = lines.is_some();
    let mut done = vec![0.0f64; lines.unwrap_or(0)];
    // The line of each block in the planner, in order.
    let mut queued = VecDeque::new();
    let mut clock = 0.0;
    let mut next = 0;
    loop {
        while next < items.len() && !planner.is_full() && items[next].arrival <= clock {
            let line = items[next].line;
            match &items[next].action {
                Action::Move(m) => {
                    if planner.push(*m) && record {
                        queued.push_back(line);
                    }
                }
                Action::Sync { dwell_seconds } => {
                    if !planner.is_empty() {
                        break; // the sync waits for the planner to empty
                    }
                    planner.idle(*dwell_seconds, false);
                    clock += dwell_seconds;
                }
            }
            if record {
                done[line] = done[line].max(clock);
            }
            next += 1;
        }
        if planner.is_empty() {
            if next >= items.len() {
                break;
            }
            // Nothing to run: wait for the next line to arrive.
            let wait = (items[next].arrival - clock).max(0.0);
            planner.idle(wait, true);
            clock += wait;
            continue;
        }
        clock += planner.execute_head().unwrap_or(0.0);
        if let Some(line) = queued.pop_front() {
            done[line] = clock;
        }
    }
    (planner.totals, done)
}

//! A written job read back as runs that mark (the laser on, the pen down) or travel: what the
//! studio's views draw, what the HP-GL time model walks, and how tests measure what a job
//! marks. G-code is read by GRBL's own interpretation of each line; HP-GL by its reader.

use glam::DVec2;

use super::plotter::PenLines;
use crate::machine::Profile;

/// A run of moves with the tool marking (the laser on, a plotter's pen down) or travelling.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkRun {
    pub marking: bool,
    /// Machine mm (x, y), from where the run starts.
    pub points: Vec<[f64; 2]>,
}

/// Adds the move `from` → `to` to `runs`: to the last run if it marks alike, else as a new one.
pub fn add_move(runs: &mut Vec<MarkRun>, marking: bool, from: [f64; 2], to: [f64; 2]) {
    match runs.last_mut() {
        Some(run) if run.marking == marking => run.points.push(to),
        _ => runs.push(MarkRun {
            marking,
            points: vec![from, to],
        }),
    }
}

/// The length of the runs that mark, mm.
pub fn marked_length(runs: &[MarkRun]) -> f64 {
    runs.iter()
        .filter(|r| r.marking)
        .flat_map(|r| {
            r.points
                .windows(2)
                .map(|w| DVec2::from(w[0]).distance(DVec2::from(w[1])))
        })
        .sum()
}

/// The moves of `text`, a job for `profile` as this crate writes it, in runs that mark or
/// travel, read by GRBL's own interpretation of each line (lines GRBL refuses are skipped):
/// a laser marks where the laser is on, a plotter where its pen is down (after its pen-down
/// line and before its pen-up one, [`PenLines`]).
pub fn marked_runs(profile: &Profile, text: &str) -> Vec<MarkRun> {
    use crate::gcode::interpret::{Action, MachineState};
    use crate::gcode::parse::{Line, parse_line};
    let pen = PenLines::of(profile);
    let mut state = match &profile.grbl {
        Some(g) => MachineState::for_machine(g),
        None => MachineState::new(0.002),
    };
    let mut actions = Vec::new();
    let mut runs: Vec<MarkRun> = Vec::new();
    let (mut at, mut pen_down) = ([0.0, 0.0], false);
    for raw in text.lines() {
        if let Some(d) = pen.as_ref().and_then(|p| p.after(raw)) {
            pen_down = d;
        }
        let Ok(Line::Block(block)) = parse_line(raw) else {
            continue;
        };
        actions.clear();
        if state.apply(&block, &mut actions).is_err() {
            continue;
        }
        for a in &actions {
            let Action::Move(m) = a else { continue };
            let to = [m.target[0], m.target[1]];
            if to == at {
                continue;
            }
            let marking = if pen.is_some() { pen_down } else { m.laser_on };
            add_move(&mut runs, marking, at, to);
            at = to;
        }
    }
    runs
}

/// Where a job marks: the bounds of its marking runs.
pub fn marked_bounds(runs: &[MarkRun]) -> Option<([f64; 2], [f64; 2])> {
    let points: Vec<DVec2> = runs
        .iter()
        .filter(|r| r.marking)
        .flat_map(|r| r.points.iter().map(|&p| DVec2::from(p)))
        .collect();
    (!points.is_empty()).then(|| {
        let (lo, hi) = crate::curve::bounds_of(&points);
        ([lo.x, lo.y], [hi.x, hi.y])
    })
}

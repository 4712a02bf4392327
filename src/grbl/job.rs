//! A G-code job ready to stream: every line checked as GRBL would check it before the first
//! byte goes out, compacted (no spaces or comments), with what the driver needs to know about
//! each line while it runs: the estimator's finishing time (for the ETA), its path (to tell,
//! from the machine's position after a stop, which line it was on), and how to resume.

use std::path::Path;

use crate::estimate;
use crate::gcode::interpret::{Action, Extent, MachineState, Spindle};
use crate::gcode::parse::{Line, LineError, compact, parse_line};
use crate::gcode::planner::{Limits, PLANNER_BLOCKS};
use crate::gcode::stepper::SEGMENTS_AHEAD;
use crate::geom::{distance_3d, distance_to_segment_3d};
use crate::machine::{Bed, GrblSettings};

/// How far a reported position may sit from the programmed path: GRBL reports whole steps
/// (0.0125 mm at 80 steps/mm, a common belt drive) rounded to 3 decimals.
pub const POSITION_TOLERANCE_MM: f64 = 0.05;

/// A job line that GRBL would reject, or a job that leaves the bed.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error("{file}: line {line}, {error}")]
    Line {
        file: String,
        line: usize,
        error: LineError,
    },
    #[error(
        "{file}: line {line}: `${command}` is a system command; sld streams G-code only \
         (send settings, homing and unlocking outside the job)"
    )]
    System {
        file: String,
        line: usize,
        command: String,
    },
    #[error("{file}: the job leaves the {width} x {height} mm bed: {detail}")]
    OffBed {
        file: String,
        width: f64,
        height: f64,
        detail: String,
    },
    #[error("{file}: no G-code to send")]
    Empty { file: String },
}

/// One line as it will be sent.
#[derive(Debug, Clone, PartialEq)]
pub struct JobLine {
    pub text: String,
    /// 1-based line in the source file (0 for lines sld added).
    pub source: usize,
    /// Estimated machine time at which this line's work is done, seconds from the job's start.
    pub done_at: f64,
    /// Where the tool is before this line, then after each of its planner blocks: machine
    /// coordinates less the work offset the job starts with (its own G10 or G92 included).
    pub path: Vec<[f64; 3]>,
}

impl JobLine {
    /// Planner blocks this line makes.
    pub fn blocks(&self) -> usize {
        self.path.len().saturating_sub(1)
    }
}

/// A checked job.
#[derive(Debug, Clone)]
pub struct Job {
    /// The file (or drawing) it came from, for messages.
    pub name: String,
    pub lines: Vec<JobLine>,
    pub total_seconds: f64,
    /// Whether any line turns the spindle or laser on (M3/M4).
    pub uses_laser: bool,
    /// Where its moves reach, machine mm with no work offset (add the machine's `WCO`).
    pub bounds: Option<Extent>,
    /// Where its moves with the laser on reach: what it marks.
    pub cut_bounds: Option<Extent>,
}

impl Job {
    /// Checks and prepares `text`. With `bed`, every move must stay on it (machine
    /// coordinates from the origin, as sld's exporter writes them). A job that leaves the
    /// spindle or laser on gets a final `M5`.
    pub fn from_gcode(
        text: &str,
        file: &Path,
        settings: &GrblSettings,
        bed: Option<&Bed>,
    ) -> Result<Job, JobError> {
        let name = file.display().to_string();
        let mut sent = Vec::new();
        let mut state = MachineState::for_machine(settings);
        let limits = Limits::from_grbl(settings);
        let mut actions = Vec::new();
        let mut uses_laser = false;
        let line_error = |line: usize, error: LineError| JobError::Line {
            file: name.clone(),
            line,
            error,
        };
        for (i, raw) in text.lines().enumerate() {
            let block = match parse_line(raw).map_err(|e| line_error(i + 1, e))? {
                Line::Empty => continue,
                Line::System(command) => {
                    return Err(JobError::System {
                        file: name.clone(),
                        line: i + 1,
                        command,
                    });
                }
                Line::Block(b) => b,
            };
            let start = state.machine_position();
            actions.clear();
            state
                .apply(&block, &mut actions)
                .map_err(|e| line_error(i + 1, e))?;
            uses_laser |= state.spindle != Spindle::Off;
            sent.push(JobLine {
                text: compact(raw).map_err(|e| line_error(i + 1, e))?,
                source: i + 1,
                done_at: 0.0,
                path: path_of(start, &actions, &limits),
            });
        }
        if sent.is_empty() {
            return Err(JobError::Empty { file: name });
        }
        if state.spindle != Spindle::Off {
            let start = state.machine_position();
            sent.push(JobLine {
                text: "M5".into(),
                source: 0,
                done_at: 0.0,
                path: vec![start],
            });
        }
        let mut job = Job {
            name,
            lines: sent,
            total_seconds: 0.0,
            uses_laser,
            bounds: state.bounds,
            cut_bounds: state.cut_bounds,
        };
        if let Some(bed) = bed {
            job.check_on_bed(bed, [0.0; 3])?;
        }
        job.retime(settings);
        Ok(job)
    }

    /// What the job marks (its moves with the laser on), or everything it moves through when
    /// nothing is marked (a bender's job).
    pub fn marked_bounds(&self) -> Option<Extent> {
        self.cut_bounds.or(self.bounds)
    }

    /// Refuses a job that would leave `bed` on a machine whose work coordinates are offset by
    /// `offset` from its machine coordinates (the `WCO` of its status reports).
    pub fn check_on_bed(&self, bed: &Bed, offset: [f64; 3]) -> Result<(), JobError> {
        let Some((lo, hi)) = self.bounds else {
            return Ok(());
        };
        let shift = |p: [f64; 3]| [0, 1, 2].map(|i| p[i] + offset[i]);
        check_bed(&self.name, bed, shift(lo), shift(hi), BED_TOLERANCE_MM).map_err(|e| match e {
            JobError::OffBed {
                file,
                width,
                height,
                detail,
            } if offset[..2] != [0.0, 0.0] => JobError::OffBed {
                file,
                width,
                height,
                detail: format!(
                    "{detail} (the machine's work origin is at X{:.3} Y{:.3})",
                    offset[0], offset[1]
                ),
            },
            e => e,
        })
    }

    /// Fills in the estimator's finishing times for a machine with `settings` (the machine's
    /// own, once the driver has read its `$$`).
    pub fn retime(&mut self, settings: &GrblSettings) {
        let text = self.text();
        // Every line was checked above: the estimator cannot fail on it.
        if let Ok((e, done)) = estimate::timeline(&text, settings, Some(settings.baud)) {
            self.total_seconds = e.total_seconds;
            for (l, t) in self.lines.iter_mut().zip(done) {
                l.done_at = t;
            }
        }
    }

    /// The lines as sent, one per line.
    pub fn text(&self) -> String {
        let mut s = String::new();
        for l in &self.lines {
            s.push_str(&l.text);
            s.push('\n');
        }
        s
    }

    /// The job from line `index` (0-based) on, after a preamble that restores the modal state
    /// the earlier lines left (units, distance mode, feed, laser mode and power) and moves to
    /// where line `index` starts with the laser off.
    pub fn resume_from(&self, index: usize, settings: &GrblSettings) -> Job {
        let mut state = MachineState::for_machine(settings);
        let mut actions = Vec::new();
        for l in &self.lines[..index.min(self.lines.len())] {
            if let Ok(Line::Block(b)) = parse_line(&l.text) {
                actions.clear();
                // These lines were all checked when the job was built.
                let _ = state.apply(&b, &mut actions);
            }
        }
        let mut lines: Vec<JobLine> = state
            .resume_preamble()
            .into_iter()
            .map(|text| JobLine {
                text,
                source: 0,
                done_at: 0.0,
                path: Vec::new(),
            })
            .collect();
        lines.extend(self.lines[index.min(self.lines.len())..].iter().cloned());
        let mut job = Job {
            name: self.name.clone(),
            lines,
            total_seconds: 0.0,
            uses_laser: self.uses_laser,
            bounds: self.bounds,
            cut_bounds: self.cut_bounds,
        };
        job.retime(settings);
        job
    }

    /// The first line not known to have run, when `acked` lines were acknowledged, `sent`
    /// lines were sent, and the machine stopped at `position` (in the paths' frame). GRBL
    /// acknowledges a line when it is queued, so the lines still in its planner (at most 15
    /// blocks) or in its step segment buffer (5 segments, each of one block at most) may not
    /// have run; and a line whose `ok` was still on its way when the job
    /// stopped may have run too. The machine's position tells which of those lines it was on.
    /// Without a position, every line that could still have been queued counts as not run.
    pub fn first_not_run(&self, acked: usize, sent: usize, position: Option<[f64; 3]>) -> usize {
        let acked = acked.min(self.lines.len());
        let sent = sent.clamp(acked, self.lines.len());
        // Walk back over the lines the planner could still hold.
        let mut window = acked;
        let mut blocks = 0;
        while window > 0 && blocks <= PLANNER_BLOCKS + SEGMENTS_AHEAD {
            window -= 1;
            blocks += self.lines[window].blocks();
        }
        let Some(p) = position else {
            return window;
        };
        for i in window..sent {
            let path = &self.lines[i].path;
            if path.len() < 2 {
                continue;
            }
            let on_path = path
                .windows(2)
                .any(|w| distance_to_segment_3d(p, w[0], w[1]) <= POSITION_TOLERANCE_MM);
            let at_end = distance_3d(p, *path.last().expect("path")) <= POSITION_TOLERANCE_MM;
            if on_path && !at_end {
                return i;
            }
        }
        // Not on any candidate line's path: at the end of one of them (or of all). Resume
        // after the last candidate line that ends here.
        (window..sent)
            .rev()
            .find(|&i| {
                self.lines[i]
                    .path
                    .last()
                    .is_some_and(|e| distance_3d(p, *e) <= POSITION_TOLERANCE_MM)
            })
            .map_or(window, |i| i + 1)
    }
}

/// The points a line's planned blocks end at (moves GRBL drops for having no steps left out).
fn path_of(start: [f64; 3], actions: &[Action], limits: &Limits) -> Vec<[f64; 3]> {
    let mut path = vec![start];
    let mut at = start;
    for a in actions {
        if let Action::Move(m) = a {
            if m.is_empty_in(limits) {
                continue;
            }
            at = [0, 1, 2].map(|i| at[i] + m.delta[i]);
            path.push(at);
        }
    }
    path
}

/// How far a G-code job's moves may reach past the bed: GRBL runs the numbers as written.
const BED_TOLERANCE_MM: f64 = 1e-6;

/// Refuses moves from `lo` to `hi` (machine mm) that leave `bed` by more than `tol`, naming
/// each side and by how much; `name` labels the job (an HP-GL file's check too).
pub fn check_bed(
    name: &str,
    bed: &Bed,
    lo: [f64; 3],
    hi: [f64; 3],
    tol: f64,
) -> Result<(), JobError> {
    let (w, h) = (bed.width_mm, bed.height_mm);
    let mut over = Vec::new();
    if lo[0] < -tol {
        over.push(format!("{:.3} mm left of X0", -lo[0]));
    }
    if lo[1] < -tol {
        over.push(format!("{:.3} mm below Y0", -lo[1]));
    }
    if hi[0] > w + tol {
        over.push(format!("{:.3} mm past X{w}", hi[0] - w));
    }
    if hi[1] > h + tol {
        over.push(format!("{:.3} mm past Y{h}", hi[1] - h));
    }
    if over.is_empty() {
        Ok(())
    } else {
        Err(JobError::OffBed {
            file: name.to_string(),
            width: w,
            height: h,
            detail: over.join(", "),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Forty 1-mm moves along X, one block each.
    fn straight_job() -> Job {
        let lines = (0..40)
            .map(|i| JobLine {
                text: format!("X{}", i + 1),
                source: i + 1,
                done_at: i as f64,
                path: vec![[i as f64, 0.0, 0.0], [i as f64 + 1.0, 0.0, 0.0]],
            })
            .collect();
        Job {
            name: "straight".into(),
            lines,
            total_seconds: 40.0,
            uses_laser: false,
            bounds: None,
            cut_bounds: None,
        }
    }

    #[test]
    fn a_work_offset_that_takes_the_job_off_the_bed_is_named() {
        let settings = crate::machine::Profile::load("generic-grbl-laser")
            .unwrap()
            .grbl
            .unwrap();
        let bed = Bed {
            width_mm: 200.0,
            height_mm: 200.0,
            origin: crate::machine::Corner::FrontLeft,
        };
        let text = "G21 G90\nG0 X10 Y10\nM4 S500\nG1 X150 Y20 F1000\nM5\n";
        let job = Job::from_gcode(text, Path::new("j.nc"), &settings, Some(&bed)).unwrap();
        assert_eq!(
            job.cut_bounds,
            Some(([10.0, 10.0, 0.0], [150.0, 20.0, 0.0]))
        );
        job.check_on_bed(&bed, [40.0, 0.0, 0.0]).unwrap();
        let e = job
            .check_on_bed(&bed, [60.0, 0.0, 0.0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("10.000 mm past X200"), "{e}");
        assert!(e.contains("work origin is at X60.000"), "{e}");
    }

    #[test]
    fn the_line_the_machine_is_on_is_found_among_queued_and_unacknowledged_lines() {
        let job = straight_job();
        // 30 acknowledged: the planner and the segment buffer may still hold lines 9–29
        // (15 blocks planned, 5 prepped, one more for the block the steppers are on).
        assert_eq!(job.first_not_run(30, 30, None), 9);
        assert_eq!(job.first_not_run(30, 30, Some([20.5, 0.0, 0.0])), 20);
        // At the end of line 24 (where 25 starts): 25 has not run.
        assert_eq!(job.first_not_run(30, 30, Some([25.0, 0.0, 0.0])), 25);
        // The machine ran ahead of the oks the host had read: on line 33, sent not acked.
        assert_eq!(job.first_not_run(30, 36, Some([33.5, 0.0, 0.0])), 33);
        // Nowhere on a candidate line: everything that may be queued counts as not run.
        assert_eq!(job.first_not_run(30, 36, Some([5.0, 3.0, 0.0])), 9);
    }
}

//! GRBL 1.1's motion planner as its source describes it (planner.c), for time estimates and the
//! simulator: per-axis rate and acceleration limits, junction speeds from the junction
//! deviation, trapezoids planned by a backward and a forward pass over the blocks GRBL really
//! holds (15), and a serial link that can starve it.

use std::collections::VecDeque;

/// Blocks GRBL's planner holds (BLOCK_BUFFER_SIZE 16, one slot kept free).
pub const PLANNER_BLOCKS: usize = 15;
/// GRBL's MINIMUM_JUNCTION_SPEED (mm/min), zero by default.
const MIN_JUNCTION_SPEED: f64 = 0.0;

/// Moves shorter than this (mm) are not planned.
const MIN_MOVE_MM: f64 = 1e-6;

fn move_length(m: &Move) -> f64 {
    let d = m.delta;
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// The machine limits the planner obeys (mm/s and mm/s²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub max_rate: [f64; 3],
    pub acceleration: [f64; 3],
    pub junction_deviation: f64,
}

impl Limits {
    /// From GRBL settings: `$110–$112` (mm/min), `$120–$122` (mm/s²), `$11` (mm).
    pub fn from_grbl(g: &crate::machine::GrblSettings) -> Self {
        let r = g.max_rate_mm_min;
        let a = g.acceleration_mm_s2;
        Limits {
            max_rate: [r.x / 60.0, r.y / 60.0, r.z / 60.0],
            acceleration: [a.x, a.y, a.z],
            junction_deviation: g.junction_deviation_mm,
        }
    }

    /// GRBL's `limit_value_by_axis_maximum`: the largest value along `unit` that keeps every
    /// axis within its own maximum.
    fn along(max: &[f64; 3], unit: &[f64; 3]) -> f64 {
        (0..3)
            .filter(|&i| unit[i].abs() > 1e-12)
            .map(|i| max[i] / unit[i].abs())
            .fold(f64::INFINITY, f64::min)
    }
}

/// A straight move handed to the planner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Move {
    /// Displacement in mm.
    pub delta: [f64; 3],
    /// Programmed feed in mm/s; `None` for a rapid (G0) at the axes' maximum rates.
    pub feed: Option<f64>,
    /// Whether the laser (or spindle) is on during this move.
    pub laser_on: bool,
}

#[derive(Debug, Clone, Copy)]
struct Block {
    millimeters: f64,
    acceleration: f64,
    nominal_speed: f64,
    max_entry_speed_sqr: f64,
    entry_speed_sqr: f64,
    laser_on: bool,
    rapid: bool,
}

/// Time of a block from entry to exit speed (squared) under acceleration `a`.
pub fn block_time(length: f64, entry_sqr: f64, exit_sqr: f64, nominal: f64, a: f64) -> f64 {
    let (v0, v1) = (entry_sqr.max(0.0).sqrt(), exit_sqr.max(0.0).sqrt());
    let nominal_sqr = nominal * nominal;
    let accel_d = (nominal_sqr - entry_sqr) / (2.0 * a);
    let decel_d = (nominal_sqr - exit_sqr) / (2.0 * a);
    if accel_d + decel_d <= length {
        (nominal - v0) / a + (nominal - v1) / a + (length - accel_d - decel_d) / nominal
    } else {
        let peak = ((2.0 * a * length + entry_sqr + exit_sqr) / 2.0)
            .max(0.0)
            .sqrt();
        ((peak - v0) + (peak - v1)).max(0.0) / a
    }
}

/// What executed: totals the estimator reports.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Totals {
    pub seconds: f64,
    pub cutting_seconds: f64,
    pub travel_seconds: f64,
    pub laser_on_seconds: f64,
    pub cut_length: f64,
    pub travel_length: f64,
    pub moves: usize,
    /// Time spent waiting for the serial link with an empty planner.
    pub starved_seconds: f64,
    pub dwell_seconds: f64,
}

/// The planner's buffer, executed as GRBL would: the head block runs with the exit speed the
/// current plan gives it, and the plan only sees the blocks already received.
pub struct Planner {
    limits: Limits,
    buffer: VecDeque<Block>,
    previous_unit: Option<[f64; 3]>,
    previous_nominal: f64,
    pub totals: Totals,
}

impl Planner {
    pub fn new(limits: Limits) -> Self {
        Planner {
            limits,
            buffer: VecDeque::with_capacity(PLANNER_BLOCKS + 1),
            previous_unit: None,
            previous_nominal: 0.0,
            totals: Totals::default(),
        }
    }

    pub fn is_full(&self) -> bool {
        self.buffer.len() >= PLANNER_BLOCKS
    }

    pub fn is_empty(&self) -> bool {
        self.buffer.is_empty()
    }

    /// Blocks waiting in the buffer.
    pub fn len(&self) -> usize {
        self.buffer.len()
    }

    /// Whether GRBL's planner would drop a move this short (it plans no zero-length block).
    pub fn is_negligible(m: &Move) -> bool {
        move_length(m) < MIN_MOVE_MM
    }

    /// Adds a move (GRBL's `plan_buffer_line`) and replans. Returns whether it was queued:
    /// zero-length moves are dropped (see [`Planner::is_negligible`]).
    pub fn push(&mut self, m: Move) -> bool {
        let length = move_length(&m);
        if length < MIN_MOVE_MM {
            return false;
        }
        let d = m.delta;
        let unit = [d[0] / length, d[1] / length, d[2] / length];
        let acceleration = Limits::along(&self.limits.acceleration, &unit);
        let max_rate = Limits::along(&self.limits.max_rate, &unit);
        let nominal_speed = m.feed.map_or(max_rate, |f| f.min(max_rate));
        // A block entering an empty planner starts from rest (GRBL: head == tail).
        let max_junction_sqr = match self.previous_unit.filter(|_| !self.buffer.is_empty()) {
            None => 0.0,
            Some(prev) => {
                let cos = -(0..3).map(|i| prev[i] * unit[i]).sum::<f64>();
                if cos > 0.999_999 {
                    MIN_JUNCTION_SPEED * MIN_JUNCTION_SPEED
                } else if cos < -0.999_999 {
                    f64::INFINITY
                } else {
                    let mut ju = [unit[0] - prev[0], unit[1] - prev[1], unit[2] - prev[2]];
                    let n = (ju[0] * ju[0] + ju[1] * ju[1] + ju[2] * ju[2]).sqrt();
                    ju.iter_mut().for_each(|v| *v /= n);
                    let ja = Limits::along(&self.limits.acceleration, &ju);
                    let s = (0.5 * (1.0 - cos)).sqrt();
                    (ja * self.limits.junction_deviation * s / (1.0 - s))
                        .max(MIN_JUNCTION_SPEED * MIN_JUNCTION_SPEED)
                }
            }
        };
        let limit = nominal_speed.min(self.previous_nominal);
        let block = Block {
            millimeters: length,
            acceleration,
            nominal_speed,
            max_entry_speed_sqr: (limit * limit).min(max_junction_sqr),
            entry_speed_sqr: 0.0,
            laser_on: m.laser_on,
            rapid: m.feed.is_none(),
        };
        self.buffer.push_back(block);
        self.previous_unit = Some(unit);
        self.previous_nominal = nominal_speed;
        self.recalculate();
        true
    }

    /// Backward pass from a stop at the end of the buffer, then a forward pass from the head,
    /// whose entry speed is already fixed.
    fn recalculate(&mut self) {
        let n = self.buffer.len();
        if n < 2 {
            return;
        }
        let mut next_entry = 0.0;
        for k in (1..n).rev() {
            let b = &mut self.buffer[k];
            let reachable = next_entry + 2.0 * b.acceleration * b.millimeters;
            b.entry_speed_sqr = b.max_entry_speed_sqr.min(reachable);
            next_entry = b.entry_speed_sqr;
        }
        for k in 0..n - 1 {
            let b = self.buffer[k];
            let reachable = b.entry_speed_sqr + 2.0 * b.acceleration * b.millimeters;
            let next = &mut self.buffer[k + 1];
            next.entry_speed_sqr = next.entry_speed_sqr.min(reachable);
        }
    }

    /// Executes the head block (it is the one the steppers run), removes it, and returns how
    /// long it takes; `None` when the buffer is empty.
    pub fn execute_head(&mut self) -> Option<f64> {
        let b = self.buffer.pop_front()?;
        let exit = self.buffer.front().map_or(0.0, |n| n.entry_speed_sqr);
        let t = block_time(
            b.millimeters,
            b.entry_speed_sqr,
            exit,
            b.nominal_speed,
            b.acceleration,
        );
        let totals = &mut self.totals;
        totals.seconds += t;
        totals.moves += 1;
        if b.rapid || !b.laser_on {
            totals.travel_seconds += t;
            totals.travel_length += b.millimeters;
        } else {
            totals.cutting_seconds += t;
            totals.cut_length += b.millimeters;
        }
        if b.laser_on && !b.rapid {
            totals.laser_on_seconds += t;
        }
        Some(t)
    }

    /// Runs every buffered block to a stop (a planner sync: M3/M4/M5 changes, G4, the end).
    pub fn drain(&mut self) {
        while !self.buffer.is_empty() {
            self.execute_head();
        }
    }

    /// The machine waits `seconds` with nothing to do.
    pub fn idle(&mut self, seconds: f64, starved: bool) {
        self.totals.seconds += seconds;
        if starved {
            self.totals.starved_seconds += seconds;
        } else {
            self.totals.dwell_seconds += seconds;
        }
    }
}

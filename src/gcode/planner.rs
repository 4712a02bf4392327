//! GRBL 1.1h's motion planner (planner.c), line for line where it shapes time: targets rounded
//! to whole steps, per-axis rate and acceleration limits, junction speeds from the junction
//! deviation, and the reverse and forward passes that replan only the blocks after the
//! `planned` pointer. It works in GRBL's own units (mm/min, mm/min²) and single precision, so
//! its speeds are the firmware's to the last bit that matters.
//!
//! The block at the front is the one the step segment buffer is cutting into segments
//! ([`super::stepper`]); it leaves the planner when its last segment is prepped, not when it has
//! run, so the planner's 15 blocks are a look-ahead beyond the segment buffer.

use std::collections::VecDeque;

use crate::machine::GrblSettings;

/// GRBL's BLOCK_BUFFER_SIZE; one slot stays free, so the planner holds 15 blocks.
const BLOCK_BUFFER_SIZE: usize = 16;
/// Blocks the planner holds.
pub const PLANNER_BLOCKS: usize = BLOCK_BUFFER_SIZE - 1;
/// MINIMUM_JUNCTION_SPEED (mm/min), zero by default.
const MINIMUM_JUNCTION_SPEED: f32 = 0.0;
/// MINIMUM_FEED_RATE (mm/min).
const MINIMUM_FEED_RATE: f32 = 1.0;
/// SOME_LARGE_VALUE: the junction speed of a straight continuation.
const SOME_LARGE_VALUE: f32 = 1.0e38;

/// The settings the planner and the stepper read, in GRBL's units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// `$100–$102`.
    pub steps_per_mm: [f32; 3],
    /// `$110–$112`, mm/min.
    pub max_rate: [f32; 3],
    /// `$120–$122` converted to mm/min² as GRBL stores them.
    pub acceleration: [f32; 3],
    /// `$11`, mm.
    pub junction_deviation: f32,
}

impl Limits {
    pub fn from_grbl(g: &GrblSettings) -> Self {
        let axes = |a: &crate::machine::Axes| [a.x as f32, a.y as f32, a.z as f32];
        let accel = axes(&g.acceleration_mm_s2).map(|a| a * 60.0 * 60.0);
        Limits {
            steps_per_mm: axes(&g.steps_per_mm),
            max_rate: axes(&g.max_rate_mm_min),
            acceleration: accel,
            junction_deviation: g.junction_deviation_mm as f32,
        }
    }
}

/// GRBL's `limit_value_by_axis_maximum`: the largest value along `unit` that keeps every axis
/// within its own maximum.
fn limit_by_axis_maximum(max: &[f32; 3], unit: &[f32; 3]) -> f32 {
    let mut limit = SOME_LARGE_VALUE;
    for i in 0..3 {
        if unit[i] != 0.0 {
            limit = limit.min((max[i] / unit[i]).abs());
        }
    }
    limit
}

/// A coordinate in whole steps, rounded as GRBL's `lround` on single-precision floats.
fn to_step(mm: f64, steps_per_mm: f32) -> i32 {
    (mm as f32 * steps_per_mm).round() as i32
}

/// GRBL's `convert_delta_vector_to_unit_vector`: scales `v` to unit length (by the reciprocal,
/// as GRBL does) and returns its length.
fn unit_vector(v: &mut [f32; 3]) -> f32 {
    let magnitude = ((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) as f64).sqrt() as f32;
    let inv = (1.0 / f64::from(magnitude)) as f32;
    v.iter_mut().for_each(|x| *x *= inv);
    magnitude
}

/// A straight move handed to the planner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Move {
    /// Where the move ends, machine mm.
    pub target: [f64; 3],
    /// Displacement from the previous target, mm.
    pub delta: [f64; 3],
    /// Programmed feed in mm/s; `None` for a rapid (G0) at the axes' maximum rates.
    pub feed: Option<f64>,
    /// Whether the laser (or spindle) is on during this move.
    pub laser_on: bool,
}

impl Move {
    /// Whether GRBL plans nothing for this move: it ends on the step it starts on
    /// (`plan_buffer_line` returns PLAN_EMPTY_BLOCK).
    pub fn is_empty_in(&self, limits: &Limits) -> bool {
        (0..3).all(|i| {
            let spm = limits.steps_per_mm[i];
            to_step(self.target[i], spm) == to_step(self.target[i] - self.delta[i], spm)
        })
    }
}

/// One planner block (plan_block_t), with what the estimator and the simulator keep beside it.
#[derive(Debug, Clone, Copy)]
pub struct Block {
    /// Bresenham step count of the dominant axis.
    pub step_event_count: u32,
    /// Distance left to prep, mm (the stepper shortens it as it cuts segments).
    pub millimeters: f32,
    /// mm/min².
    pub acceleration: f32,
    pub entry_speed_sqr: f32,
    pub max_entry_speed_sqr: f32,
    /// mm/min.
    pub nominal_speed: f32,
    pub rapid: bool,
    pub laser_on: bool,
    /// The caller's tag (the estimator's line number).
    pub tag: usize,
    /// Where the block starts and ends, mm, and its full length.
    pub start: [f64; 3],
    pub end: [f64; 3],
    pub length: f32,
}

/// The planner's ring of blocks: the front is GRBL's `block_buffer_tail`.
pub struct Planner {
    limits: Limits,
    blocks: VecDeque<Block>,
    /// `block_buffer_planned` as an offset from the tail.
    planned: usize,
    /// Where the last planned block ends, in steps (`pl.position`).
    position: [i32; 3],
    previous_unit: [f32; 3],
    previous_nominal_speed: f32,
}

impl Planner {
    pub fn new(limits: Limits) -> Self {
        Planner {
            limits,
            blocks: VecDeque::with_capacity(BLOCK_BUFFER_SIZE),
            planned: 0,
            position: [0; 3],
            previous_unit: [0.0; 3],
            previous_nominal_speed: 0.0,
        }
    }

    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Starts planning from `position` (mm), as GRBL's `plan_sync_position` does after a reset.
    pub fn sync_position(&mut self, position: [f64; 3]) {
        self.position = self.to_steps(position);
    }

    fn to_steps(&self, p: [f64; 3]) -> [i32; 3] {
        [0, 1, 2].map(|i| to_step(p[i], self.limits.steps_per_mm[i]))
    }

    pub fn is_full(&self) -> bool {
        self.blocks.len() >= PLANNER_BLOCKS
    }

    pub fn is_empty(&self) -> bool {
        self.blocks.is_empty()
    }

    pub fn len(&self) -> usize {
        self.blocks.len()
    }

    /// The block the stepper preps (`plan_get_current_block`).
    pub fn current(&mut self) -> Option<&mut Block> {
        self.blocks.front_mut()
    }

    /// The current block's exit speed squared (`plan_get_exec_block_exit_speed_sqr`).
    pub fn exit_speed_sqr(&self) -> f32 {
        self.blocks.get(1).map_or(0.0, |b| b.entry_speed_sqr)
    }

    /// `plan_discard_current_block`: the stepper has prepped all of the front block.
    pub fn discard_current(&mut self) {
        if self.blocks.pop_front().is_some() && self.planned > 0 {
            self.planned -= 1;
        }
    }

    /// `plan_buffer_line` and `planner_recalculate`. `prepping` is the speed the segment buffer
    /// has reached inside the front block, if it has started on it: when the new plan changes
    /// that block, its entry becomes that speed (`st_update_plan_block_parameters`), and the
    /// return value says so, so the stepper recomputes its profile. Returns `None` when the move
    /// is empty in steps and nothing was planned.
    pub fn push(&mut self, m: &Move, tag: usize, prepping: Option<f32>) -> Option<bool> {
        let target = self.to_steps(m.target);
        let mut unit = [0f32; 3];
        let mut step_event_count = 0u32;
        for i in 0..3 {
            let steps = target[i] - self.position[i];
            step_event_count = step_event_count.max(steps.unsigned_abs());
            unit[i] = steps as f32 / self.limits.steps_per_mm[i];
        }
        if step_event_count == 0 {
            return None;
        }
        let millimeters = unit_vector(&mut unit);
        let acceleration = limit_by_axis_maximum(&self.limits.acceleration, &unit);
        let rapid_rate = limit_by_axis_maximum(&self.limits.max_rate, &unit);
        let nominal_speed = match m.feed {
            None => rapid_rate,
            Some(f) => ((f * 60.0) as f32).min(rapid_rate),
        }
        .max(MINIMUM_FEED_RATE);

        let max_junction_speed_sqr = if self.blocks.is_empty() {
            0.0
        } else {
            let mut cos = 0f32;
            let mut junction = [0f32; 3];
            for i in 0..3 {
                cos -= self.previous_unit[i] * unit[i];
                junction[i] = unit[i] - self.previous_unit[i];
            }
            if cos > 0.999_999 {
                MINIMUM_JUNCTION_SPEED * MINIMUM_JUNCTION_SPEED
            } else if cos < -0.999_999 {
                SOME_LARGE_VALUE
            } else {
                unit_vector(&mut junction);
                let junction_acceleration =
                    limit_by_axis_maximum(&self.limits.acceleration, &junction);
                let sin_theta_d2 = (0.5 * (1.0 - f64::from(cos))).sqrt() as f32;
                let speed_sqr = f64::from(
                    junction_acceleration * self.limits.junction_deviation * sin_theta_d2,
                ) / (1.0 - f64::from(sin_theta_d2));
                (speed_sqr as f32).max(MINIMUM_JUNCTION_SPEED * MINIMUM_JUNCTION_SPEED)
            }
        };
        let limit = nominal_speed.min(self.previous_nominal_speed);
        let start = [0, 1, 2].map(|i| m.target[i] - m.delta[i]);
        self.blocks.push_back(Block {
            step_event_count,
            millimeters,
            acceleration,
            entry_speed_sqr: 0.0,
            max_entry_speed_sqr: (limit * limit).min(max_junction_speed_sqr),
            nominal_speed,
            rapid: m.feed.is_none(),
            laser_on: m.laser_on,
            tag,
            start,
            end: m.target,
            length: millimeters,
        });
        self.previous_nominal_speed = nominal_speed;
        self.previous_unit = unit;
        self.position = target;
        Some(self.recalculate(prepping))
    }

    /// `planner_recalculate`; returns whether the front block was replanned from `prepping`.
    fn recalculate(&mut self, prepping: Option<f32>) -> bool {
        let n = self.blocks.len();
        let mut index = n - 1;
        if index == self.planned {
            return false;
        }
        let mut updated = false;
        let mut update_tail = |blocks: &mut VecDeque<Block>| {
            if let Some(speed) = prepping {
                blocks[0].entry_speed_sqr = speed * speed;
                updated = true;
            }
        };
        // Reverse pass: the last block must be able to stop.
        {
            let b = &mut self.blocks[index];
            b.entry_speed_sqr = b
                .max_entry_speed_sqr
                .min(2.0 * b.acceleration * b.millimeters);
        }
        index -= 1;
        if index == self.planned {
            if index == 0 {
                update_tail(&mut self.blocks);
            }
        } else {
            let mut current = n - 1;
            while index != self.planned {
                let next = current;
                current = index;
                index -= 1;
                if index == 0 {
                    update_tail(&mut self.blocks);
                }
                let next_entry = self.blocks[next].entry_speed_sqr;
                let b = &mut self.blocks[current];
                if b.entry_speed_sqr != b.max_entry_speed_sqr {
                    let entry = next_entry + 2.0 * b.acceleration * b.millimeters;
                    b.entry_speed_sqr = entry.min(b.max_entry_speed_sqr);
                }
            }
        }
        // Forward pass from the planned pointer, moving it past every block that cannot improve.
        for index in self.planned + 1..n {
            let current = self.blocks[index - 1];
            let next = &mut self.blocks[index];
            if current.entry_speed_sqr < next.entry_speed_sqr {
                let entry =
                    current.entry_speed_sqr + 2.0 * current.acceleration * current.millimeters;
                if entry < next.entry_speed_sqr {
                    next.entry_speed_sqr = entry;
                    self.planned = index;
                }
            }
            if next.entry_speed_sqr == next.max_entry_speed_sqr {
                self.planned = index;
            }
        }
        updated
    }
}

//! GRBL 1.1h's step segment buffer and stepper timing (stepper.c), the half of the firmware that
//! turns planned blocks into time:
//!
//! - `st_prep_buffer` cuts the front planner block into segments of at most
//!   1/ACCELERATION_TICKS_PER_SECOND (10 ms), integrating the ramps of the block's profile as the
//!   plan stood when the segment was cut. Five segments are prepped ahead of the steppers; a block
//!   leaves the planner when its last segment is cut, which frees room for the next line.
//! - A segment runs its whole steps at one rate: `cycles = ceil(F_CPU · dt / steps)` timer cycles
//!   a step, shifted by the AMASS level, and the timer's compare-match period is one cycle more
//!   than its compare value (AVR CTC mode), so a step lasts `(cycles >> level) + 1` cycles per
//!   ISR tick.
//! - When the segment buffer runs dry the ISR calls `st_go_idle`, which holds the steppers for
//!   `$1` ms (unless `$1=255`) before the cycle can stop, so every planner sync after motion
//!   (spindle/laser changes, dwells, program end) costs that much more.
//!
//! The arithmetic is the PC build's: `float` variables, with the expressions that C evaluates in
//! `double` (those with a `0.5` or `2.0` literal, `sqrt`) evaluated in `f64` and stored back.
//! Feed holds and overrides are not part of this model (the simulator handles them around it).

use std::collections::VecDeque;

use super::planner::{Limits, Move, Planner};

/// ACCELERATION_TICKS_PER_SECOND: segments per second of motion.
const ACCELERATION_TICKS_PER_SECOND: f64 = 100.0;
/// DT_SEGMENT, minutes.
const DT_SEGMENT: f64 = 1.0 / (ACCELERATION_TICKS_PER_SECOND * 60.0);
const REQ_MM_INCREMENT_SCALAR: f64 = 1.25;
/// SEGMENT_BUFFER_SIZE; one slot stays free.
const SEGMENT_BUFFER_SIZE: usize = 6;
/// Segments prepped ahead of the steppers, each from one block at most: with the planner's
/// blocks, how far the machine can lag behind the last line GRBL took.
pub const SEGMENTS_AHEAD: usize = SEGMENT_BUFFER_SIZE - 1;
/// The Uno's clock, Hz.
const F_CPU: f64 = 16_000_000.0;
/// TICKS_PER_MICROSECOND·1,000,000·60: timer cycles per minute.
const CYCLES_PER_MINUTE: f32 = 960_000_000.0;
/// AMASS cut-offs (F_CPU/8000, /4000, /2000 cycles a step).
const AMASS_LEVELS: [u32; 3] = [2000, 4000, 8000];
/// DWELL_TIME_STEP: a dwell runs in whole steps of 50 ms.
const DWELL_TIME_STEP_S: f64 = 0.05;

/// How long GRBL's `G4 P…` waits: `delay_sec` rounds up to whole 50 ms steps (single precision).
pub fn dwell_time(seconds: f64) -> f64 {
    let steps = ((1000.0 / 50.0) as f32 * seconds as f32).ceil();
    f64::from(steps.max(0.0)) * DWELL_TIME_STEP_S
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Ramp {
    Accel,
    Cruise,
    Decel,
}

/// `st_prep_t`: the profile of the block being cut.
#[derive(Debug, Clone, Copy)]
struct Prep {
    /// `pl_block != NULL`: the front block's profile is computed.
    loaded: bool,
    /// The planner changed the front block mid-prep: recompute its profile, keep its steps.
    recalculate: bool,
    dt_remainder: f32,
    steps_remaining: f32,
    step_per_mm: f32,
    req_mm_increment: f32,
    ramp: Ramp,
    current_speed: f32,
    maximum_speed: f32,
    exit_speed: f32,
    accelerate_until: f32,
    decelerate_after: f32,
}

impl Prep {
    const fn new() -> Self {
        Prep {
            loaded: false,
            recalculate: false,
            dt_remainder: 0.0,
            steps_remaining: 0.0,
            step_per_mm: 0.0,
            req_mm_increment: 0.0,
            ramp: Ramp::Accel,
            current_speed: 0.0,
            maximum_speed: 0.0,
            exit_speed: 0.0,
            accelerate_until: 0.0,
            decelerate_after: 0.0,
        }
    }
}

/// A prepped segment: a run of steps at one rate.
#[derive(Debug, Clone, Copy)]
struct Segment {
    seconds: f64,
    mm: f64,
    end: [f64; 3],
    rapid: bool,
    laser_on: bool,
    tag: usize,
    /// The block's last segment.
    last: bool,
}

/// What ran: the totals the estimator reports.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Totals {
    pub cutting_seconds: f64,
    pub travel_seconds: f64,
    pub laser_on_seconds: f64,
    pub cut_length: f64,
    pub travel_length: f64,
    /// Blocks planned (arcs count their chords).
    pub moves: usize,
    /// Time the steppers were held after running dry (`$1`).
    pub lock_seconds: f64,
}

/// The firmware's motion: planner, segment buffer and steppers, advanced in machine time.
pub struct Motion {
    planner: Planner,
    prep: Prep,
    /// Prepped segments; the front one is running.
    segments: VecDeque<Segment>,
    /// Seconds into the running segment.
    elapsed: f64,
    /// GRBL's Cycle state: the steppers run segments.
    cycling: bool,
    /// Seconds left of `st_go_idle`'s hold.
    lock_left: f64,
    idle_lock: f64,
    /// Where the last finished segment ended, mm.
    position: [f64; 3],
    pub totals: Totals,
}

impl Motion {
    /// `idle_lock_ms` is `$1`; 255 keeps the steppers enabled with no hold.
    pub fn new(limits: Limits, idle_lock_ms: u32) -> Self {
        let idle_lock = if idle_lock_ms == 255 {
            0.0
        } else {
            f64::from(idle_lock_ms) / 1000.0
        };
        Motion {
            planner: Planner::new(limits),
            prep: Prep::new(),
            segments: VecDeque::with_capacity(SEGMENTS_AHEAD),
            elapsed: 0.0,
            cycling: false,
            lock_left: 0.0,
            idle_lock,
            position: [0.0; 3],
            totals: Totals::default(),
        }
    }

    /// Starts from `position` (mm) with nothing planned.
    pub fn at(mut self, position: [f64; 3]) -> Self {
        self.planner.sync_position(position);
        self.position = position;
        self
    }

    pub fn limits(&self) -> &Limits {
        self.planner.limits()
    }

    pub fn planner_full(&self) -> bool {
        self.planner.is_full()
    }

    /// Blocks in the planner (not yet fully prepped).
    pub fn planner_len(&self) -> usize {
        self.planner.len()
    }

    /// Nothing planned, prepped or running, and the steppers' hold is over: a sync may go on.
    pub fn is_idle(&self) -> bool {
        !self.cycling
            && self.lock_left <= 0.0
            && self.planner.is_empty()
            && self.segments.is_empty()
    }

    /// Whether the steppers are running segments.
    pub fn is_running(&self) -> bool {
        self.cycling
    }

    /// Plans a move (`plan_buffer_line`); false when it is empty in steps and GRBL drops it.
    /// While the cycle runs, the segment buffer is topped up at once, as the main loop does.
    pub fn push(&mut self, m: &Move, tag: usize) -> bool {
        let prepping = self.prep.loaded.then_some(self.prep.current_speed);
        let Some(replanned) = self.planner.push(m, tag, prepping) else {
            return false;
        };
        if replanned {
            // st_update_plan_block_parameters: recompute the front block's profile.
            self.prep.recalculate = true;
            self.prep.loaded = false;
        }
        let length =
            crate::geom::distance_3d(m.target, [0, 1, 2].map(|i| m.target[i] - m.delta[i]));
        let t = &mut self.totals;
        t.moves += 1;
        if m.feed.is_some() && m.laser_on {
            t.cut_length += length;
        } else {
            t.travel_length += length;
        }
        if self.cycling && self.lock_left <= 0.0 {
            self.prep_buffer();
        }
        true
    }

    /// GRBL's cycle start (auto-start when the serial buffer is empty, the planner is full, or
    /// a sync waits).
    pub fn start_cycle(&mut self) {
        if self.cycling || self.lock_left > 0.0 {
            return;
        }
        if !self.planner.is_empty() || !self.segments.is_empty() {
            self.cycling = true;
            self.prep_buffer();
            if self.segments.is_empty() {
                self.cycling = false;
            }
        }
    }

    /// Seconds until something changes on its own: the running segment ends or the hold is over.
    pub fn next_event(&self) -> Option<f64> {
        if self.lock_left > 0.0 {
            return Some(self.lock_left);
        }
        if !self.cycling {
            return None;
        }
        self.segments.front().map(|s| s.seconds - self.elapsed)
    }

    /// Lets up to `dt` seconds pass; `done(tag, at)` hears of each block whose last step ran,
    /// `at` seconds into `dt`. Returns the seconds used (less than `dt` once idle).
    pub fn advance(&mut self, dt: f64, mut done: impl FnMut(usize, f64)) -> f64 {
        let mut used = 0.0;
        loop {
            if self.lock_left > 0.0 {
                let d = self.lock_left.min(dt - used);
                if d <= 0.0 {
                    break;
                }
                self.lock_left -= d;
                self.totals.lock_seconds += d;
                used += d;
                if self.lock_left <= 0.0 {
                    self.lock_left = 0.0;
                    self.cycling = false;
                }
                continue;
            }
            if !self.cycling {
                break;
            }
            let Some(&s) = self.segments.front() else {
                self.go_idle();
                continue;
            };
            let left = s.seconds - self.elapsed;
            if left > dt - used {
                self.account(&s, dt - used);
                self.elapsed += dt - used;
                used = dt;
                break;
            }
            self.account(&s, left);
            used += left;
            self.elapsed = 0.0;
            self.segments.pop_front();
            self.position = s.end;
            if s.last {
                done(s.tag, used);
            }
            self.prep_buffer();
            if self.segments.is_empty() {
                self.go_idle();
            }
        }
        used
    }

    fn account(&mut self, s: &Segment, seconds: f64) {
        let t = &mut self.totals;
        if s.rapid || !s.laser_on {
            t.travel_seconds += seconds;
        } else {
            t.cutting_seconds += seconds;
            t.laser_on_seconds += seconds;
        }
    }

    /// The segment buffer ran dry: `st_go_idle` holds the steppers for `$1`.
    fn go_idle(&mut self) {
        if self.idle_lock > 0.0 {
            self.lock_left = self.idle_lock;
        } else {
            self.cycling = false;
        }
    }

    /// Where the head is now, mm.
    pub fn position(&self) -> [f64; 3] {
        match self
            .segments
            .front()
            .filter(|_| self.cycling && self.elapsed > 0.0)
        {
            Some(s) => {
                let f = (self.elapsed / s.seconds).min(1.0);
                [0, 1, 2].map(|i| self.position[i] + (s.end[i] - self.position[i]) * f)
            }
            None => self.position,
        }
    }

    /// The speed of the running segment, mm/s (0 when stopped).
    pub fn speed(&self) -> f64 {
        match self
            .segments
            .front()
            .filter(|_| self.cycling && self.lock_left <= 0.0)
        {
            Some(s) if s.seconds > 0.0 => s.mm / s.seconds,
            _ => 0.0,
        }
    }

    /// Whether the running segment is a rapid.
    pub fn running_rapid(&self) -> bool {
        self.cycling && self.segments.front().is_some_and(|s| s.rapid)
    }

    /// Whether the running segment fires the laser.
    pub fn running_laser(&self) -> bool {
        self.cycling
            && self.lock_left <= 0.0
            && self
                .segments
                .front()
                .is_some_and(|s| s.laser_on && !s.rapid)
    }

    /// `st_prep_buffer`: fills the segment buffer from the front planner block(s).
    fn prep_buffer(&mut self) {
        while self.segments.len() < SEGMENTS_AHEAD {
            if !self.prep.loaded && !self.load_block() {
                return;
            }
            let segment = self.cut_segment();
            self.segments.push_back(segment);
        }
    }

    /// Loads (or, after a replan, recomputes) the front block's velocity profile.
    fn load_block(&mut self) -> bool {
        let exit_speed_sqr = self.planner.exit_speed_sqr();
        let Some(b) = self.planner.current() else {
            return false;
        };
        let p = &mut self.prep;
        if p.recalculate {
            p.recalculate = false;
        } else {
            p.steps_remaining = b.step_event_count as f32;
            p.step_per_mm = p.steps_remaining / b.millimeters;
            p.req_mm_increment = (REQ_MM_INCREMENT_SCALAR / f64::from(p.step_per_mm)) as f32;
            p.dt_remainder = 0.0;
            p.current_speed = f64::from(b.entry_speed_sqr).sqrt() as f32;
        }
        p.loaded = true;
        let inv_2_accel = (0.5 / f64::from(b.acceleration)) as f32;
        p.ramp = Ramp::Accel;
        p.accelerate_until = b.millimeters;
        p.exit_speed = f64::from(exit_speed_sqr).sqrt() as f32;
        let nominal_speed_sqr = b.nominal_speed * b.nominal_speed;
        let intersect = (0.5
            * f64::from(b.millimeters + inv_2_accel * (b.entry_speed_sqr - exit_speed_sqr)))
            as f32;
        if intersect > 0.0 {
            if intersect < b.millimeters {
                p.decelerate_after = inv_2_accel * (nominal_speed_sqr - exit_speed_sqr);
                if p.decelerate_after < intersect {
                    p.maximum_speed = b.nominal_speed;
                    if b.entry_speed_sqr == nominal_speed_sqr {
                        p.ramp = Ramp::Cruise;
                    } else {
                        p.accelerate_until -= inv_2_accel * (nominal_speed_sqr - b.entry_speed_sqr);
                    }
                } else {
                    p.accelerate_until = intersect;
                    p.decelerate_after = intersect;
                    p.maximum_speed = (2.0 * f64::from(b.acceleration) * f64::from(intersect)
                        + f64::from(exit_speed_sqr))
                    .sqrt() as f32;
                }
            } else {
                p.ramp = Ramp::Decel;
            }
        } else {
            p.accelerate_until = 0.0;
            p.maximum_speed = p.exit_speed;
        }
        true
    }

    /// Cuts one segment off the front block, as `st_prep_buffer`'s loop body does.
    fn cut_segment(&mut self) -> Segment {
        let b = *self.planner.current().expect("a loaded block");
        let p = &mut self.prep;
        let mm_complete = 0.0f32;
        let mut dt_max = DT_SEGMENT as f32;
        let mut dt = 0.0f32;
        let mut time_var = dt_max;
        let mut mm_remaining = b.millimeters;
        let minimum_mm = (mm_remaining - p.req_mm_increment).max(0.0);
        loop {
            match p.ramp {
                Ramp::Accel => {
                    let speed_var = b.acceleration * time_var;
                    mm_remaining = (f64::from(mm_remaining)
                        - f64::from(time_var)
                            * (f64::from(p.current_speed) + 0.5 * f64::from(speed_var)))
                        as f32;
                    if mm_remaining < p.accelerate_until {
                        mm_remaining = p.accelerate_until;
                        time_var = (2.0 * f64::from(b.millimeters - mm_remaining)
                            / f64::from(p.current_speed + p.maximum_speed))
                            as f32;
                        p.ramp = if mm_remaining == p.decelerate_after {
                            Ramp::Decel
                        } else {
                            Ramp::Cruise
                        };
                        p.current_speed = p.maximum_speed;
                    } else {
                        p.current_speed += speed_var;
                    }
                }
                Ramp::Cruise => {
                    let mm_var = mm_remaining - p.maximum_speed * time_var;
                    if mm_var < p.decelerate_after {
                        time_var = (mm_remaining - p.decelerate_after) / p.maximum_speed;
                        mm_remaining = p.decelerate_after;
                        p.ramp = Ramp::Decel;
                    } else {
                        mm_remaining = mm_var;
                    }
                }
                Ramp::Decel => {
                    let speed_var = b.acceleration * time_var;
                    let mut in_ramp = false;
                    if p.current_speed > speed_var {
                        let mm_var = (f64::from(mm_remaining)
                            - f64::from(time_var)
                                * (f64::from(p.current_speed) - 0.5 * f64::from(speed_var)))
                            as f32;
                        if mm_var > mm_complete {
                            mm_remaining = mm_var;
                            p.current_speed -= speed_var;
                            in_ramp = true;
                        }
                    }
                    if !in_ramp {
                        time_var = (2.0 * f64::from(mm_remaining - mm_complete)
                            / f64::from(p.current_speed + p.exit_speed))
                            as f32;
                        mm_remaining = mm_complete;
                        p.current_speed = p.exit_speed;
                    }
                }
            }
            dt += time_var;
            if dt < dt_max {
                time_var = dt_max - dt;
            } else if mm_remaining > minimum_mm {
                // Too slow for a step in this segment: stretch it.
                dt_max = (f64::from(dt_max) + DT_SEGMENT) as f32;
                time_var = dt_max - dt;
            } else {
                break;
            }
            if mm_remaining <= mm_complete {
                break;
            }
        }
        let step_dist_remaining = p.step_per_mm * mm_remaining;
        let n_steps_remaining = step_dist_remaining.ceil();
        let last_n_steps_remaining = p.steps_remaining.ceil();
        let n_step = (last_n_steps_remaining - n_steps_remaining).max(0.0) as u64;
        dt += p.dt_remainder;
        let inv_rate = dt / (last_n_steps_remaining - step_dist_remaining);
        // An infinite rate (a speed of exactly zero) saturates, as the timer does.
        let cycles = (CYCLES_PER_MINUTE * inv_rate).ceil().min(u32::MAX as f32) as u64;
        let level = AMASS_LEVELS
            .iter()
            .filter(|&&l| cycles >= u64::from(l))
            .count();
        let cycles_per_tick = (cycles >> level).min(0xffff);
        let ticks = (n_step << level) * (cycles_per_tick + 1);

        p.steps_remaining = n_steps_remaining;
        p.dt_remainder = (n_steps_remaining - step_dist_remaining) * inv_rate;
        let mm = f64::from(b.millimeters - mm_remaining);
        let last = mm_remaining == mm_complete;
        let done = 1.0 - f64::from(mm_remaining) / f64::from(b.length);
        let end = if last {
            b.end
        } else {
            [0, 1, 2].map(|i| b.start[i] + (b.end[i] - b.start[i]) * done)
        };
        self.planner
            .current()
            .expect("the block being cut")
            .millimeters = mm_remaining;
        if last {
            self.prep.loaded = false;
            self.planner.discard_current();
        }
        Segment {
            seconds: ticks as f64 / F_CPU,
            mm,
            end,
            rapid: b.rapid,
            laser_on: b.laser_on,
            tag: b.tag,
            last,
        }
    }
}

//! The modal state of a GRBL machine, turning parsed blocks into straight moves (arcs cut into
//! chords as GRBL's `mc_arc` does), dwells and planner syncs.

use super::parse::{Block, LineError};
use super::planner::Move;

/// What one block asks of the machine, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    Move(Move),
    /// The planner must empty (spindle/laser or coolant state change, program end), then wait.
    Sync {
        dwell_seconds: f64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Spindle {
    Off,
    /// M3: constant power.
    Clockwise,
    /// M4: dynamic power in laser mode.
    CounterClockwise,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Motion {
    Rapid,
    Linear,
    ArcCw,
    ArcCcw,
}

/// GRBL's parser state that matters for motion.
#[derive(Debug, Clone)]
pub struct MachineState {
    /// Position in mm (work coordinates; offsets are not modelled).
    pub position: [f64; 3],
    motion: Motion,
    inches: bool,
    relative: bool,
    inverse_time: bool,
    /// Feed in mm/min.
    feed: Option<f64>,
    pub spindle: Spindle,
    pub power: f64,
    coolant: (bool, bool),
    /// `$12` arc tolerance, mm.
    arc_tolerance: f64,
    pub bounds: Option<([f64; 3], [f64; 3])>,
}

impl MachineState {
    pub fn new(arc_tolerance: f64) -> Self {
        MachineState {
            position: [0.0; 3],
            motion: Motion::Rapid,
            inches: false,
            relative: false,
            inverse_time: false,
            feed: None,
            spindle: Spindle::Off,
            power: 0.0,
            coolant: (false, false),
            arc_tolerance,
            bounds: None,
        }
    }

    pub fn laser_on(&self) -> bool {
        self.spindle != Spindle::Off && self.power > 0.0
    }

    /// G-code that brings a freshly reset controller into this state, moving there with the
    /// laser off: the preamble of a resumed job (`--from-line`). Coolant is not restored (a
    /// laser job has none). An arc motion mode is not restored either: GRBL refuses a bare
    /// G2/G3, so the resumed line must name its own (sld's exporter writes it on every arc).
    pub fn resume_preamble(&self) -> Vec<String> {
        use crate::decimal::fixed3;
        let [x, y, z] = self.position;
        let mut out = vec![
            "M5".to_string(),
            "G21 G90 G94".to_string(),
            format!("G0 X{} Y{} Z{}", fixed3(x), fixed3(y), fixed3(z)),
        ];
        let mut modes = Vec::new();
        if self.inches {
            modes.push("G20");
        }
        if self.relative {
            modes.push("G91");
        }
        if self.inverse_time {
            modes.push("G93");
        }
        if !modes.is_empty() {
            out.push(modes.join(" "));
        }
        let motion = match self.motion {
            Motion::Rapid => Some("G0"),
            Motion::Linear => Some("G1"),
            Motion::ArcCw | Motion::ArcCcw => None,
        };
        let feed = self
            .feed
            .filter(|_| !self.inverse_time)
            .map(|f| format!("F{}", fixed3(if self.inches { f / 25.4 } else { f })));
        let words: Vec<String> = motion.map(String::from).into_iter().chain(feed).collect();
        if !words.is_empty() {
            out.push(words.join(" "));
        }
        out.push(match self.spindle {
            Spindle::Off => format!("S{}", fixed3(self.power)),
            Spindle::Clockwise => format!("M3 S{}", fixed3(self.power)),
            Spindle::CounterClockwise => format!("M4 S{}", fixed3(self.power)),
        });
        out
    }

    fn err(code: u8, message: impl Into<String>) -> LineError {
        LineError {
            column: 1,
            code,
            message: message.into(),
        }
    }

    /// Applies one block, appending what it asks for to `out`.
    pub fn apply(&mut self, b: &Block, out: &mut Vec<Action>) -> Result<(), LineError> {
        let unit = if b.g.contains(200) {
            self.inches = true;
            25.4
        } else if b.g.contains(210) {
            self.inches = false;
            1.0
        } else if self.inches {
            25.4
        } else {
            1.0
        };
        for g in b.g.iter() {
            match g {
                900 => self.relative = false,
                910 => self.relative = true,
                930 => self.inverse_time = true,
                940 => self.inverse_time = false,
                0 => self.motion = Motion::Rapid,
                10 => self.motion = Motion::Linear,
                20 => self.motion = Motion::ArcCw,
                30 => self.motion = Motion::ArcCcw,
                // Planes, units, offsets, cutter compensation off, path control, WCS, homing
                // moves' modes, G91.1: accepted; they do not change timing here.
                40
                | 100
                | 170
                | 180
                | 190
                | 200
                | 210
                | 280
                | 281
                | 300
                | 301
                | 382..=385
                | 400
                | 430
                | 431
                | 490
                | 530
                | 540..=590
                | 610
                | 800
                | 911
                | 920
                | 921 => {}
                _ => {
                    return Err(Self::err(
                        20,
                        format!("G{} is not supported by GRBL", f64::from(g) / 10.0),
                    ));
                }
            }
        }
        if let Some(f) = b.get(b'F') {
            if f < 0.0 {
                return Err(Self::err(4, "negative feed"));
            }
            self.feed = Some(if self.inverse_time { f } else { f * unit });
        }
        if let Some(s) = b.get(b'S') {
            if s < 0.0 {
                return Err(Self::err(4, "negative S"));
            }
            self.power = s;
        }
        let mut sync = false;
        let mut end = false;
        for m in b.m.iter() {
            match m {
                30 | 40 | 50 => {
                    let next = match m {
                        30 => Spindle::Clockwise,
                        40 => Spindle::CounterClockwise,
                        _ => Spindle::Off,
                    };
                    sync |= next != self.spindle;
                    self.spindle = next;
                }
                70 | 80 | 90 => {
                    let next = match m {
                        70 => (true, self.coolant.1),
                        80 => (self.coolant.0, true),
                        _ => (false, false),
                    };
                    sync |= next != self.coolant;
                    self.coolant = next;
                }
                0 | 10 | 20 | 300 => end = true,
                560 => {}
                _ => {
                    return Err(Self::err(
                        20,
                        format!("M{} is not supported by GRBL", f64::from(m) / 10.0),
                    ));
                }
            }
        }
        if b.g.contains(40) {
            let p = b
                .get(b'P')
                .ok_or_else(|| Self::err(28, "G4 needs a P word (seconds)"))?;
            if p < 0.0 {
                return Err(Self::err(4, "negative dwell"));
            }
            out.push(Action::Sync { dwell_seconds: p });
            return Ok(());
        }
        if sync {
            out.push(Action::Sync { dwell_seconds: 0.0 });
        }
        let non_modal_move = b.g.contains(280) || b.g.contains(300);
        if b.has_axis() && !b.g.contains(100) && !b.g.contains(920) {
            let mut target = self.position;
            for (i, letter) in [b'X', b'Y', b'Z'].into_iter().enumerate() {
                if let Some(v) = b.get(letter) {
                    target[i] = if self.relative {
                        self.position[i] + v * unit
                    } else {
                        v * unit
                    };
                }
            }
            if non_modal_move {
                // G28/G30 go through the given point to the stored home (taken as the origin).
                self.straight(target, None, out);
                self.straight([0.0; 3], None, out);
            } else {
                self.motion_to(b, target, unit, out)?;
            }
        } else if non_modal_move {
            self.straight([0.0; 3], None, out);
        } else if matches!(self.motion, Motion::ArcCw | Motion::ArcCcw)
            && (b.get(b'I').is_some() || b.get(b'J').is_some() || b.get(b'R').is_some())
        {
            return Err(Self::err(26, "arc without axis words"));
        }
        if end {
            out.push(Action::Sync { dwell_seconds: 0.0 });
        }
        Ok(())
    }

    fn feed_for(&self, length: f64) -> Result<f64, LineError> {
        let f = self
            .feed
            .ok_or_else(|| Self::err(22, "feed rate undefined (no F word yet)"))?;
        if f <= 0.0 {
            return Err(Self::err(22, "feed rate is zero"));
        }
        // mm/s; inverse time: the move takes 1/F minutes.
        Ok(if self.inverse_time {
            length * f / 60.0
        } else {
            f / 60.0
        })
    }

    fn motion_to(
        &mut self,
        b: &Block,
        target: [f64; 3],
        unit: f64,
        out: &mut Vec<Action>,
    ) -> Result<(), LineError> {
        match self.motion {
            Motion::Rapid => self.straight(target, None, out),
            Motion::Linear => {
                let d = crate::geom::distance_3d(self.position, target);
                let feed = self.feed_for(d)?;
                self.straight(target, Some(feed), out);
            }
            Motion::ArcCw | Motion::ArcCcw => {
                let cw = self.motion == Motion::ArcCw;
                let centre_offset = match (b.get(b'R'), b.get(b'I'), b.get(b'J')) {
                    (Some(r), _, _) => self.radius_centre(target, r * unit, cw)?,
                    (None, None, None) => return Err(Self::err(35, "arc needs I, J or R")),
                    (None, i, j) => [i.unwrap_or(0.0) * unit, j.unwrap_or(0.0) * unit],
                };
                self.arc(target, centre_offset, cw, out)?;
            }
        }
        Ok(())
    }

    fn straight(&mut self, target: [f64; 3], feed: Option<f64>, out: &mut Vec<Action>) {
        let delta = [
            target[0] - self.position[0],
            target[1] - self.position[1],
            target[2] - self.position[2],
        ];
        out.push(Action::Move(super::planner::Move {
            delta,
            feed,
            laser_on: feed.is_some() && self.laser_on(),
        }));
        self.include(self.position);
        self.include(target);
        self.position = target;
    }

    fn include(&mut self, p: [f64; 3]) {
        let (lo, hi) = self.bounds.get_or_insert((p, p));
        for i in 0..3 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }

    /// The centre offset of an R-form arc (GRBL's formula; negative R takes the long way).
    fn radius_centre(&self, target: [f64; 3], r: f64, cw: bool) -> Result<[f64; 2], LineError> {
        let x = target[0] - self.position[0];
        let y = target[1] - self.position[1];
        let d2 = x * x + y * y;
        if d2 == 0.0 {
            return Err(Self::err(33, "R arc to its own start point"));
        }
        let h = 4.0 * r * r - d2;
        if h < 0.0 {
            return Err(Self::err(33, "arc radius too small for its end point"));
        }
        let mut h_x2_div_d = -h.sqrt() / d2.sqrt();
        if !cw {
            h_x2_div_d = -h_x2_div_d;
        }
        if r < 0.0 {
            h_x2_div_d = -h_x2_div_d;
        }
        Ok([0.5 * (x - y * h_x2_div_d), 0.5 * (y + x * h_x2_div_d)])
    }

    /// GRBL's `mc_arc`: equal chords whose sagitta stays within `$12`.
    fn arc(
        &mut self,
        target: [f64; 3],
        offset: [f64; 2],
        cw: bool,
        out: &mut Vec<Action>,
    ) -> Result<(), LineError> {
        let start = self.position;
        let centre = [start[0] + offset[0], start[1] + offset[1]];
        let radius = offset[0].hypot(offset[1]);
        let end_radius = (target[0] - centre[0]).hypot(target[1] - centre[1]);
        if (radius - end_radius).abs() > 0.005 && (radius - end_radius).abs() > 0.001 * radius {
            return Err(Self::err(33, "arc end point is not on the arc"));
        }
        let (rv0, rv1) = (-offset[0], -offset[1]);
        let (rt0, rt1) = (target[0] - centre[0], target[1] - centre[1]);
        let mut angle = (rv0 * rt1 - rv1 * rt0).atan2(rv0 * rt0 + rv1 * rt1);
        if cw {
            if angle >= -1e-9 {
                angle -= std::f64::consts::TAU;
            }
        } else if angle <= 1e-9 {
            angle += std::f64::consts::TAU;
        }
        let tol = self.arc_tolerance;
        let segments =
            ((0.5 * angle * radius).abs() / (tol * (2.0 * radius - tol)).sqrt()).floor() as usize;
        let feed_total = self.feed_for(angle.abs() * radius)?;
        if segments > 1 {
            let theta = angle / segments as f64;
            let dz = (target[2] - start[2]) / segments as f64;
            for i in 1..segments {
                let a = theta * i as f64;
                let (s, c) = a.sin_cos();
                let p = [
                    centre[0] + rv0 * c - rv1 * s,
                    centre[1] + rv0 * s + rv1 * c,
                    start[2] + dz * i as f64,
                ];
                self.straight(p, Some(feed_total), out);
            }
        }
        self.straight(target, Some(feed_total), out);
        Ok(())
    }
}

//! The modal state of a GRBL machine, turning parsed blocks into straight moves (arcs cut into
//! chords as GRBL's `mc_arc` does), dwells and planner syncs.

use super::parse::{Block, LineError, reads_word};
use super::planner::Move;
use crate::machine::axes::AxisLetters;

/// GRBL's N_ARC_CORRECTION: arc chords between exact recomputations of the radius vector.
const N_ARC_CORRECTION: usize = 12;
/// GRBL's ARC_ANGULAR_TRAVEL_EPSILON, radians.
const ARC_ANGULAR_TRAVEL_EPSILON: f64 = 5e-7;

/// `x` rounded to the nearest single-precision float, as GRBL stores it.
fn single(x: f64) -> f64 {
    f64::from(x as f32)
}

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

/// The plane arcs turn in: its two axes (indices into X, Y, Z) and the offset words that go with
/// them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Plane {
    /// G17: X, Y with I, J.
    Xy,
    /// G18: Z, X with K, I.
    Zx,
    /// G19: Y, Z with J, K.
    Yz,
}

impl Plane {
    fn axes(self) -> ([usize; 2], [u8; 2]) {
        match self {
            Plane::Xy => ([0, 1], [b'I', b'J']),
            Plane::Zx => ([2, 0], [b'K', b'I']),
            Plane::Yz => ([1, 2], [b'J', b'K']),
        }
    }
}

/// Modal group of a G code (in tenths) in GRBL 1.1's parser, and whether it is an axis command
/// (one that uses the axis words; two in one block are error:24). `None`: unsupported.
fn g_group(g: u16) -> Option<(u8, bool)> {
    Some(match g {
        // Non-modal: dwell, G10, homing and G92 (axis commands but G4 and G53).
        40 | 530 => (0, false),
        100 | 280 | 281 | 300 | 301 | 920 | 921 => (0, true),
        // Motion (G38.x, G80 included).
        0 | 10 | 20 | 30 | 382..=385 => (1, true),
        800 => (1, false),
        170 | 180 | 190 => (2, false),
        900 | 910 => (3, false),
        911 => (4, false),
        930 | 940 => (5, false),
        200 | 210 => (6, false),
        400 => (7, false),
        // G49.x: the firmware clears the fraction of any G49 (it reads as G49).
        430 | 431 | 490..=499 => (8, g == 431),
        540 | 550 | 560 | 570 | 580 | 590 => (12, false),
        610 => (13, false),
        _ => return None,
    })
}

/// The code GRBL gives a G code (in tenths) that [`g_group`] does not know: error:23 (a
/// command value that is not an integer) where `gc_execute_line` takes the whole part as a
/// command it knows and then finds the fraction left over — G59.1 reads as G59 with ".1" to
/// spare, so G59.1–G59.3 are 23, as are G1.5 or G54.1 — and error:20 (unsupported) for the
/// rest: unknown whole parts, and the commands that judge their own fraction (G28, G30, G38,
/// G43, G61, G90, G91, G92).
fn unsupported_g_code(g: u16) -> u8 {
    const WHOLE_ONLY: [u16; 22] = [
        0, 1, 2, 3, 4, 10, 17, 18, 19, 20, 21, 40, 53, 54, 55, 56, 57, 58, 59, 80, 93, 94,
    ];
    if !g.is_multiple_of(10) && WHOLE_ONLY.contains(&(g / 10)) {
        23
    } else {
        20
    }
}

/// Modal group of an M code in GRBL's default build (no M7, no M56). `None`: unsupported.
fn m_group(m: u16) -> Option<u8> {
    Some(match m {
        0 | 10 | 20 | 300 => 4,
        30 | 40 | 50 => 7,
        80 | 90 => 8,
        _ => return None,
    })
}

/// A box: its lowest and highest corners, mm.
pub type Extent = ([f64; 3], [f64; 3]);

/// Widens the box `b` to take in `p`.
fn widen(b: &mut Option<Extent>, p: [f64; 3]) {
    let (lo, hi) = b.get_or_insert((p, p));
    for i in 0..3 {
        lo[i] = lo[i].min(p[i]);
        hi[i] = hi[i].max(p[i]);
    }
}

/// The largest line number GRBL takes.
const MAX_LINE_NUMBER: f64 = 9_999_999.0;

/// GRBL's parser state that matters for motion.
#[derive(Debug, Clone)]
pub struct MachineState {
    /// Position in mm, work coordinates (machine coordinates less [`Self::work_offset`]).
    pub position: [f64; 3],
    /// The work coordinate systems G54–G59, machine mm (kept in EEPROM by GRBL: a reset keeps
    /// them, see [`Self::after_reset`]).
    pub systems: [[f64; 3]; 6],
    /// The active one (0 = G54).
    pub system: usize,
    /// The G92 offset, mm (cleared by a reset).
    pub g92: [f64; 3],
    motion: Motion,
    inches: bool,
    relative: bool,
    inverse_time: bool,
    /// Feed in mm/min.
    feed: Option<f64>,
    pub spindle: Spindle,
    pub power: f64,
    /// Flood coolant (M8; the default build has no mist, M7).
    coolant: bool,
    /// The arc plane (G17/G18/G19).
    plane: Plane,
    /// `$12` arc tolerance, mm.
    arc_tolerance: f64,
    /// The axes the build has: a word for another is error:20.
    axes: AxisLetters,
    /// Every point a move went through, machine coordinates (offsets as this state began with
    /// them plus what the blocks set).
    pub bounds: Option<Extent>,
    /// The same for the moves with the laser on: what the job marks (its size, its frame).
    pub cut_bounds: Option<Extent>,
}

impl MachineState {
    pub fn new(arc_tolerance: f64) -> Self {
        MachineState {
            position: [0.0; 3],
            systems: [[0.0; 3]; 6],
            system: 0,
            g92: [0.0; 3],
            motion: Motion::Rapid,
            inches: false,
            relative: false,
            inverse_time: false,
            feed: None,
            spindle: Spindle::Off,
            power: 0.0,
            coolant: false,
            plane: Plane::Xy,
            arc_tolerance,
            axes: AxisLetters::default(),
            bounds: None,
            cut_bounds: None,
        }
    }

    /// The parser state of a machine with `settings` (its `$12` and its axes).
    pub fn for_machine(settings: &crate::machine::GrblSettings) -> Self {
        MachineState {
            axes: settings.axes,
            ..MachineState::new(settings.arc_tolerance_mm)
        }
    }

    pub fn laser_on(&self) -> bool {
        self.spindle != Spindle::Off && self.power > 0.0
    }

    /// What a soft reset leaves (GRBL's `gc_init`): the modal state at its defaults, the
    /// stored coordinate systems kept, G54 active, the G92 offset gone, at `machine` (the
    /// head's machine position).
    pub fn after_reset(&self, machine: [f64; 3]) -> MachineState {
        let mut fresh = MachineState::new(self.arc_tolerance);
        fresh.axes = self.axes;
        fresh.systems = self.systems;
        fresh.place_at(machine);
        fresh
    }

    /// Takes the head's machine position as it is (GRBL's `gc_sync_position`, after motion was
    /// flushed or the machine homed).
    pub fn place_at(&mut self, machine: [f64; 3]) {
        let o = self.work_offset();
        self.position = [0, 1, 2].map(|i| machine[i] - o[i]);
    }

    /// Takes the modes a `$G` report lists (`G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0`): plane,
    /// units, distance and feed modes and the coordinate system; motion, spindle and the
    /// rest are left as they are (a console line names its own).
    pub fn set_modes(&mut self, words: &str) {
        let kept: Vec<&str> = words
            .split_whitespace()
            .filter(|w| {
                matches!(
                    *w,
                    "G17" | "G18" | "G19" | "G20" | "G21" | "G90" | "G91" | "G93" | "G94"
                ) || (w.len() == 3 && w.starts_with("G5"))
            })
            .collect();
        if let Ok(super::parse::Line::Block(b)) = super::parse::parse_line(&kept.join(" ")) {
            let _ = self.apply(&b, &mut Vec::new());
        }
    }

    /// Applies `b` and answers where its moves reach (machine coordinates), `None` when it
    /// moves nothing: the console's check before a line goes out.
    pub fn apply_probe(&mut self, b: &Block) -> Result<Option<Extent>, LineError> {
        self.bounds = None;
        self.apply(b, &mut Vec::new())?;
        Ok(self.bounds)
    }

    /// G20 in force.
    pub fn inches(&self) -> bool {
        self.inches
    }

    /// G91 in force.
    pub fn relative(&self) -> bool {
        self.relative
    }

    /// The work coordinate offset in force (`WCO:` in a status report): the active system plus
    /// G92.
    pub fn work_offset(&self) -> [f64; 3] {
        [0, 1, 2].map(|i| self.systems[self.system][i] + self.g92[i])
    }

    /// The head's machine position.
    pub fn machine_position(&self) -> [f64; 3] {
        let o = self.work_offset();
        [0, 1, 2].map(|i| self.position[i] + o[i])
    }

    /// `$G`'s coordinate system word (G54 … G59).
    pub fn system_name(&self) -> String {
        format!("G{}", 54 + self.system)
    }

    /// Moves the work frame to `offset` (a new system or G92) without moving the head.
    fn reframe(&mut self, change: impl FnOnce(&mut Self)) {
        let machine = self.machine_position();
        change(self);
        let o = self.work_offset();
        self.position = [0, 1, 2].map(|i| machine[i] - o[i]);
    }

    /// G10 L2 / L20 and G92: offsets from the block's axis words (in mm, `unit` applied).
    fn set_offsets(&mut self, b: &Block, unit: f64) {
        let words = [b'X', b'Y', b'Z'].map(|l| b.get(l).map(|v| v * unit));
        let machine = self.machine_position();
        if b.g.contains(100) {
            // GRBL reads L as a whole number; `check` let only L2 and L20 through.
            let l = b.get(b'L').map_or(2.0, f64::trunc);
            // `check` let only P0 (the active system, also when P is missing) to P6 through.
            let p = b.get(b'P').unwrap_or(0.0) as usize;
            let index = if p == 0 { self.system } else { p - 1 };
            self.reframe(|s| {
                for (i, w) in words.iter().enumerate() {
                    if let Some(v) = w {
                        s.systems[index][i] = if l == 20.0 {
                            machine[i] - s.g92[i] - v
                        } else {
                            *v
                        };
                    }
                }
            });
        } else if b.g.contains(920) {
            self.reframe(|s| {
                for (i, w) in words.iter().enumerate() {
                    if let Some(v) = w {
                        s.g92[i] = machine[i] - s.systems[s.system][i] - v;
                    }
                }
            });
        } else if b.g.contains(921) {
            self.reframe(|s| s.g92 = [0.0; 3]);
        }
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

    /// The checks of GRBL 1.1's `gc_execute_line` (grbl/gcode.c), in its order, so a line with
    /// two faults gets the firmware's code: while the words are read, in the line's order, an
    /// unsupported command (error:20, or 23 for a fraction), a second axis command (24), a
    /// second command of one modal group (21), a letter the build does not read (20: an axis it
    /// lacks, A B C on the default three-axis build), a word given twice (25), a negative value
    /// (4); then the line number (27), a missing feed in inverse time (22), G43.1's axis (37),
    /// G10's words (26, 28, then 29 for a system beyond G59, then 20 for its L) and G92's axes
    /// (26), the feed of a feed move (22), an arc's geometry in its plane (32, 33, 34, 35), and
    /// words nothing used (36). The parser refuses bad syntax first (1, 2, 11).
    fn check(&self, b: &Block) -> Result<(), LineError> {
        let mut groups = [false; 16];
        let mut m_groups = [false; 16];
        let mut axis_command = None;
        let (mut g_codes, mut m_codes) = (b.g.iter(), b.m.iter());
        // The firmware's word loop: each word judged in the line's order.
        for word in b.order.iter() {
            let at = |e: LineError| LineError {
                column: word.column,
                ..e
            };
            match word.letter {
                b'G' => {
                    let g = g_codes.next().expect("a code per G word");
                    self.check_g(g, &mut groups, &mut axis_command)
                        .map_err(at)?
                }
                b'M' => {
                    let m = m_codes.next().expect("a code per M word");
                    Self::check_m(m, &mut m_groups).map_err(at)?
                }
                letter => self
                    .check_value_word(b, letter, word.repeated)
                    .map_err(at)?,
            }
        }
        if b.get(b'N').is_some_and(|n| n > MAX_LINE_NUMBER) {
            return Err(Self::err(27, "line number over 9,999,999"));
        }
        self.check_block(b, axis_command)
    }

    /// A G word as the word loop judges it: supported (20, or 23 for a fraction after a known
    /// whole part), one axis command (24), one per modal group (21).
    fn check_g(
        &self,
        g: u16,
        groups: &mut [bool; 16],
        axis_command: &mut Option<u16>,
    ) -> Result<(), LineError> {
        {
            let (group, axis) = g_group(g).ok_or_else(|| match unsupported_g_code(g) {
                23 => Self::err(
                    23,
                    format!(
                        "G{}: G{} takes no fraction (GRBL reads a G code's whole part)",
                        f64::from(g) / 10.0,
                        g / 10
                    ),
                ),
                code => Self::err(
                    code,
                    format!("G{} is not supported by GRBL", f64::from(g) / 10.0),
                ),
            })?;
            if axis {
                if axis_command.is_some() {
                    return Err(Self::err(
                        24,
                        "two commands in one block use the axis words",
                    ));
                }
                *axis_command = Some(g);
            }
            if std::mem::replace(&mut groups[group as usize], true) {
                return Err(Self::err(21, "two commands of one modal group"));
            }
        }
        Ok(())
    }

    /// An M word: no fraction (23), supported (20), one per modal group (21).
    fn check_m(m: u16, m_groups: &mut [bool; 16]) -> Result<(), LineError> {
        {
            // GRBL refuses any M code with a fraction before it looks the code up.
            if !m.is_multiple_of(10) {
                return Err(Self::err(
                    23,
                    format!("M{}: M codes take no fraction", f64::from(m) / 10.0),
                ));
            }
            let group = m_group(m).ok_or_else(|| {
                Self::err(
                    20,
                    format!("M{} is not supported by GRBL", f64::from(m) / 10.0),
                )
            })?;
            if std::mem::replace(&mut m_groups[group as usize], true) {
                return Err(Self::err(21, "two commands of one modal group"));
            }
        }
        Ok(())
    }

    /// Any other word: a letter the build reads (20: an axis it lacks, or no such word), not
    /// given twice (25), and not negative where it may not be (4).
    fn check_value_word(&self, b: &Block, letter: u8, repeated: bool) -> Result<(), LineError> {
        let known = reads_word(self.axes, letter);
        if !known && (b'A'..=b'C').contains(&letter) {
            return Err(Self::err(
                20,
                format!(
                    "{}: the machine has no {} axis (its GRBL build has {})",
                    letter as char, letter as char, self.axes
                ),
            ));
        }
        if !known {
            return Err(Self::err(
                20,
                format!("{} is not a word GRBL knows", letter as char),
            ));
        }
        if repeated {
            return Err(Self::err(25, format!("{} appears twice", letter as char)));
        }
        if b"FNPTS".contains(&letter) && b.get(letter).is_some_and(|v| v < 0.0) {
            return Err(Self::err(4, format!("{} is negative", letter as char)));
        }
        Ok(())
    }

    /// The checks after the word loop, in `gc_execute_line`'s order (see [`Self::check`]).
    fn check_block(&self, b: &Block, axis_command: Option<u16>) -> Result<(), LineError> {
        let axes = b.has_axis() || [b'A', b'B', b'C'].iter().any(|&l| b.get(l).is_some());
        let motion_code =
            b.g.iter()
                .find(|&g| matches!(g, 0 | 10 | 20 | 30 | 382..=385));
        let motion = motion_code.map_or(self.motion, |g| match g {
            0 => Motion::Rapid,
            20 => Motion::ArcCw,
            30 => Motion::ArcCcw,
            _ => Motion::Linear,
        });
        // A motion command: one named in the block, or axis words with no other axis command.
        let moving = motion_code.is_some() || (axes && axis_command.is_none());
        let inverse = b.g.contains(930) || (self.inverse_time && !b.g.contains(940));
        let has_f = b.get(b'F').is_some();
        if inverse && moving && motion != Motion::Rapid && !has_f {
            return Err(Self::err(
                22,
                "inverse time (G93) needs an F word on every feed move",
            ));
        }
        if b.g.contains(431) {
            let only_z = b.get(b'Z').is_some() && b.get(b'X').is_none() && b.get(b'Y').is_none();
            if !only_z {
                return Err(Self::err(37, "G43.1 needs a Z word and no other axis"));
            }
        }
        // G10 as the firmware checks it: axis words, then L and P (only both missing is 28),
        // then P's whole part (P0 to P6: no system beyond G59), then L's (L2 without R, or L20).
        if b.g.contains(100) {
            if !axes {
                return Err(Self::err(26, "G10 needs axis words"));
            }
            let (l, p) = (b.get(b'L'), b.get(b'P'));
            if l.is_none() && p.is_none() {
                return Err(Self::err(28, "G10 needs L and P words"));
            }
            if p.unwrap_or(0.0).trunc() > 6.0 {
                return Err(Self::err(
                    29,
                    "G10: no such coordinate system (P0 to P6, G54 to G59)",
                ));
            }
            match l.map(f64::trunc) {
                Some(20.0) => {}
                Some(2.0) if b.get(b'R').is_some() => {
                    return Err(Self::err(20, "G10 L2 takes no R word"));
                }
                Some(2.0) => {}
                _ => return Err(Self::err(20, "G10 takes L2 or L20 only")),
            }
        }
        if (b.g.contains(920)) && !axes {
            return Err(Self::err(26, "G92 needs axis words"));
        }
        if moving && motion != Motion::Rapid {
            let feed = if inverse {
                b.get(b'F')
            } else {
                b.get(b'F').or(self.feed)
            };
            if feed.is_none_or(|f| f <= 0.0) {
                return Err(Self::err(22, "feed rate undefined (no F word yet)"));
            }
        }
        let arc = moving && matches!(motion, Motion::ArcCw | Motion::ArcCcw);
        if arc {
            self.check_arc(b)?;
        }
        // Words nothing on this line uses.
        let uses_axes = moving || axis_command.is_some();
        let used = |letter: u8| match letter {
            b'F' | b'S' | b'T' | b'N' => true,
            b'X' | b'Y' | b'Z' | b'A' | b'B' | b'C' => uses_axes,
            b'I' | b'J' | b'K' | b'R' => arc,
            b'P' => b.g.contains(40) || b.g.contains(100),
            b'L' => b.g.contains(100),
            _ => false,
        };
        if let Some(&letter) = super::parse::WORDS
            .iter()
            .find(|&&l| b.get(l).is_some() && !used(l))
        {
            return Err(Self::err(
                36,
                format!("{} is not used by this line", letter as char),
            ));
        }
        Ok(())
    }

    /// An arc's geometry, as GRBL checks it in its plane: axis words in the plane (32), then
    /// for R an end point apart from the start (33) and within reach (34), for offsets one in
    /// the plane (35) and an end point on the circle (33).
    fn check_arc(&self, b: &Block) -> Result<(), LineError> {
        let unit = if b.g.contains(200) || (self.inches && !b.g.contains(210)) {
            25.4
        } else {
            1.0
        };
        let relative = b.g.contains(910) || (self.relative && !b.g.contains(900));
        let ([a0, a1], [o0, o1]) = self.plane_after(b).axes();
        let letters = [b'X', b'Y', b'Z'];
        if b.get(letters[a0]).is_none() && b.get(letters[a1]).is_none() {
            return Err(Self::err(32, "arc needs an axis word in its plane"));
        }
        let target = |i: usize| match b.get(letters[i]) {
            Some(v) if relative => self.position[i] + v * unit,
            Some(v) => v * unit,
            None => self.position[i],
        };
        let (x, y) = (
            target(a0) - self.position[a0],
            target(a1) - self.position[a1],
        );
        if let Some(r) = b.get(b'R') {
            if x == 0.0 && y == 0.0 {
                return Err(Self::err(33, "R arc to its own start point"));
            }
            if 4.0 * (r * unit).powi(2) - x * x - y * y < 0.0 {
                return Err(Self::err(34, "arc radius too small for its end point"));
            }
            return Ok(());
        }
        let (i, j) = (b.get(o0), b.get(o1));
        if i.is_none() && j.is_none() {
            return Err(Self::err(
                35,
                "arc needs an offset (I, J, K) in its plane or R",
            ));
        }
        let (i, j) = (i.unwrap_or(0.0) * unit, j.unwrap_or(0.0) * unit);
        let radius = i.hypot(j);
        let end = (x - i).hypot(y - j);
        let delta = (radius - end).abs();
        if delta > 0.005 && delta > 0.001 * radius {
            return Err(Self::err(33, "arc end point is not on the arc"));
        }
        Ok(())
    }

    /// The plane after this block's G17/G18/G19.
    fn plane_after(&self, b: &Block) -> Plane {
        if b.g.contains(170) {
            Plane::Xy
        } else if b.g.contains(180) {
            Plane::Zx
        } else if b.g.contains(190) {
            Plane::Yz
        } else {
            self.plane
        }
    }

    /// Applies one block, appending what it asks for to `out`.
    pub fn apply(&mut self, b: &Block, out: &mut Vec<Action>) -> Result<(), LineError> {
        self.check(b)?;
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
                170 => self.plane = Plane::Xy,
                180 => self.plane = Plane::Zx,
                190 => self.plane = Plane::Yz,
                540..=590 if g % 10 == 0 => {
                    let system = usize::from((g - 540) / 10);
                    self.reframe(|s| s.system = system);
                }
                // Everything else `check` let through (units, path control, homing) does not
                // change the timing here; offsets come below, once F and S are read.
                _ => {}
            }
        }
        if let Some(f) = b.get(b'F') {
            self.feed = Some(if self.inverse_time { f } else { f * unit });
        }
        if let Some(s) = b.get(b'S') {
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
                80 | 90 => {
                    let next = m == 80;
                    sync |= next != self.coolant;
                    self.coolant = next;
                }
                0 | 10 | 20 | 300 => end = true,
                _ => {}
            }
        }
        if b.g.contains(40) {
            let p = b
                .get(b'P')
                .ok_or_else(|| Self::err(28, "G4 needs a P word (seconds)"))?;
            out.push(Action::Sync { dwell_seconds: p });
            return Ok(());
        }
        if sync {
            out.push(Action::Sync { dwell_seconds: 0.0 });
        }
        let non_modal_move = b.g.contains(280) || b.g.contains(300);
        // G28/G30 end at the stored home, taken as the machine origin.
        let home = self.work_offset().map(|o| -o);
        let sets_offsets = b.g.contains(100) || b.g.contains(920) || b.g.contains(921);
        if sets_offsets {
            self.set_offsets(b, unit);
        } else if b.has_axis() {
            let machine_frame = b.g.contains(530);
            let offset = self.work_offset();
            let mut target = self.position;
            for (i, letter) in [b'X', b'Y', b'Z'].into_iter().enumerate() {
                if let Some(v) = b.get(letter) {
                    // GRBL keeps coordinates in single precision: the word as a float, scaled
                    // to mm, added to the float position in G91.
                    let v = single(single(v) * unit);
                    target[i] = if machine_frame {
                        // G53: machine coordinates, whatever the distance mode.
                        single(v - offset[i])
                    } else if self.relative {
                        single(self.position[i] + v)
                    } else {
                        v
                    };
                }
            }
            if non_modal_move {
                self.straight(target, None, out);
                self.straight(home, None, out);
            } else {
                self.motion_to(b, target, unit, out)?;
            }
        } else if non_modal_move {
            self.straight(home, None, out);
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
        let laser_on = feed.is_some() && self.laser_on();
        let o = self.work_offset();
        let machine = |p: [f64; 3]| [0, 1, 2].map(|i| p[i] + o[i]);
        // The planner works in machine coordinates, as GRBL's does.
        out.push(Action::Move(super::planner::Move {
            target: machine(target),
            delta,
            feed,
            laser_on,
        }));
        for p in [machine(self.position), machine(target)] {
            widen(&mut self.bounds, p);
            if laser_on {
                widen(&mut self.cut_bounds, p);
            }
        }
        self.position = target;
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

    /// GRBL's `mc_arc`: equal chords whose sagitta stays within `$12`, their end points rotated
    /// as the firmware rotates them.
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
        // From here GRBL's arithmetic: single-precision floats, with the expressions that C
        // evaluates in double (literals, atan2, sqrt, sin, cos) in f64.
        let (c0, c1) = (centre[0] as f32, centre[1] as f32);
        let (off0, off1) = (offset[0] as f32, offset[1] as f32);
        let (mut r0, mut r1) = (-off0, -off1);
        let (rt0, rt1) = (target[0] as f32 - c0, target[1] as f32 - c1);
        let mut angle = f64::from(r0 * rt1 - r1 * rt0).atan2(f64::from(r0 * rt0 + r1 * rt1)) as f32;
        if cw {
            if f64::from(angle) >= -ARC_ANGULAR_TRAVEL_EPSILON {
                angle = (f64::from(angle) - std::f64::consts::TAU) as f32;
            }
        } else if f64::from(angle) <= ARC_ANGULAR_TRAVEL_EPSILON {
            angle = (f64::from(angle) + std::f64::consts::TAU) as f32;
        }
        let (radius_f, tol) = (radius as f32, self.arc_tolerance as f32);
        let segments = ((0.5 * f64::from(angle) * f64::from(radius_f)).abs()
            / f64::from(tol * (2.0 * radius_f - tol)).sqrt())
        .floor() as usize;
        let feed_total = self.feed_for(f64::from(angle.abs()) * radius)?;
        if segments > 1 {
            let theta = angle / segments as f32;
            let dz = (target[2] - start[2]) / segments as f64;
            // The small-angle rotation, corrected to the exact angle every N_ARC_CORRECTION.
            let mut cos_t = (2.0 - f64::from(theta * theta)) as f32;
            let sin_t = (f64::from(theta) * 0.16666667 * (f64::from(cos_t) + 4.0)) as f32;
            cos_t *= 0.5;
            let mut count = 0;
            for i in 1..segments {
                if count < N_ARC_CORRECTION {
                    let ri = r0 * sin_t + r1 * cos_t;
                    r0 = r0 * cos_t - r1 * sin_t;
                    r1 = ri;
                    count += 1;
                } else {
                    let a = f64::from(i as f32 * theta);
                    let (sin_i, cos_i) = (a.sin() as f32, a.cos() as f32);
                    r0 = -off0 * cos_i + off1 * sin_i;
                    r1 = -off0 * sin_i - off1 * cos_i;
                    count = 0;
                }
                let p = [
                    f64::from(c0 + r0),
                    f64::from(c1 + r1),
                    start[2] + dz * i as f64,
                ];
                self.straight(p, Some(feed_total), out);
            }
        }
        self.straight(target, Some(feed_total), out);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gcode::parse::{Line, parse_line};

    fn run(state: &mut MachineState, line: &str) -> Vec<Action> {
        let Ok(Line::Block(b)) = parse_line(line) else {
            panic!("{line}: not a block");
        };
        let mut out = Vec::new();
        state.apply(&b, &mut out).unwrap();
        out
    }

    fn target(actions: &[Action]) -> [f64; 3] {
        match actions.last() {
            Some(Action::Move(m)) => m.target,
            other => panic!("no move: {other:?}"),
        }
    }

    #[test]
    fn work_offsets_follow_g10_g92_and_the_coordinate_systems() {
        let mut s = MachineState::new(0.002);
        run(&mut s, "G0 X20 Y10");
        // The head's place becomes the origin of G54: moves land offset by it.
        run(&mut s, "G10 L20 P1 X0 Y0");
        assert_eq!(s.work_offset(), [20.0, 10.0, 0.0]);
        assert_eq!(s.position, [0.0, 0.0, 0.0]);
        assert_eq!(target(&run(&mut s, "G0 X5 Y5")), [25.0, 15.0, 0.0]);
        // G92 shifts again; G92.1 takes it back.
        run(&mut s, "G92 X0");
        assert_eq!(s.work_offset(), [25.0, 10.0, 0.0]);
        run(&mut s, "G92.1");
        assert_eq!(s.work_offset(), [20.0, 10.0, 0.0]);
        // G55 has its own (zero) offset: the same head is at work X25 there.
        run(&mut s, "G55");
        assert_eq!(s.position, [25.0, 15.0, 0.0]);
        run(&mut s, "G10 L2 P2 X7");
        assert_eq!(s.systems[1], [7.0, 0.0, 0.0]);
        assert_eq!(s.position, [18.0, 15.0, 0.0]);
        // G53 is in machine coordinates whatever the frame and mode.
        run(&mut s, "G91");
        assert_eq!(target(&run(&mut s, "G53 G0 X1 Y2")), [1.0, 2.0, 0.0]);
        // The bounds are machine coordinates; a reset keeps G54–G59 and drops G92.
        let (lo, hi) = s.bounds.unwrap();
        assert_eq!((lo[0], hi[0]), (0.0, 25.0));
        run(&mut s, "G92 X3");
        let fresh = s.after_reset([1.0, 2.0, 0.0]);
        assert_eq!(fresh.systems, s.systems);
        assert_eq!(fresh.g92, [0.0; 3]);
        assert_eq!(fresh.system, 0);
        assert_eq!(fresh.position, [-19.0, -8.0, 0.0]);
    }

    /// Codes with a fraction, judged as `gc_execute_line` (grbl/gcode.c, 1.1h) reads them:
    /// the whole part first, then what is left of the fraction (derived from the source, not
    /// from the firmware's answers: fixtures/grbl-verdicts holds none of these lines).
    #[test]
    fn a_code_with_a_fraction_gets_the_firmwares_error() {
        let code = |line: &str| {
            let mut s = MachineState::new(0.002);
            let Ok(Line::Block(b)) = parse_line(line) else {
                panic!("{line}")
            };
            s.apply(&b, &mut Vec::new()).err().map(|e| e.code)
        };
        for line in [
            "G59.1",
            "G59.3",
            "G54.1",
            "G1.5 X1 F100",
            "G17.1",
            "G4.1 P1",
            "M3.5",
        ] {
            assert_eq!(code(line), Some(23), "{line}");
        }
        for line in [
            "G61.1", "G90.1", "G28.2", "G92.2", "G43.2", "G38.6 Z1", "G60",
        ] {
            assert_eq!(code(line), Some(20), "{line}");
        }
        for line in ["G59", "G54", "G49.1", "G91.1", "G28.1", "G92.1"] {
            assert_eq!(code(line), None, "{line}");
        }
    }

    #[test]
    fn a_probe_reports_where_one_line_goes_in_the_modes_grbl_reported() {
        let mut s = MachineState::new(0.002);
        s.set_modes("G0 G54 G17 G20 G91 G94 M5 M9 T0 F0 S0");
        assert!(s.inches() && s.relative());
        s.place_at([10.0, 10.0, 0.0]);
        let Ok(Line::Block(b)) = parse_line("G1 X1 F10") else {
            panic!()
        };
        let (_, hi) = s.apply_probe(&b).unwrap().unwrap();
        assert!((hi[0] - 35.4).abs() < 1e-4, "{hi:?}");
        let Ok(Line::Block(none)) = parse_line("M5") else {
            panic!()
        };
        assert_eq!(s.apply_probe(&none).unwrap(), None);
    }
}

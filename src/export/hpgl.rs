//! HP-GL for pen plotters and cutters (Roland DXY, Graphtec class): the writer, a reader of
//! the subset it writes, and the time model `sld estimate` uses for it.
//!
//! The file is `IN;` (initialise), `SP1;` (pen 1), `VS<cm/s>;` (the pen-down speed),
//! `PU<x>,<y>;` to the start, then the whole line as `PD` with at most [`POINTS_PER_PD`]
//! points each (plotters parse an instruction into a small buffer), `PU;`, `PU` to the park
//! position and `SP0;` (the pen put away). Coordinates are whole plotter units from the
//! paper's origin corner (40 per mm: 0.025 mm each), absolute (`PA`, HP-GL's default after
//! `IN`). Points that round to the same unit as the one before are dropped.
//!
//! The time model (no plotter's firmware publishes its motion planner, so this is sld's own,
//! assumed and documented): each pen-down or pen-up run starts and ends at rest (the pen
//! switches between them, `pen_switch_s` each); within a run, a vertex is passed at most at
//! `v · (1 + cos θ) / 2` for a turn of θ (straight on at full speed, a right angle at half,
//! a reversal at rest), and between vertices the carriage accelerates and brakes at
//! `acceleration_mm_s2`, planned forwards and backwards as GRBL's planner does. Pen-down
//! runs go at the `VS` speed, pen-up runs at the profile's travel feed. Plotters buffer
//! what the serial line brings, so the job takes the longer of the motion (with its pen
//! switches) and the transfer (10 bits a byte at the profile's baud).

use std::fmt::Write as _;

use glam::DVec2;
use kurbo::BezPath;
use serde::Serialize;

use super::gcode::{self, GcodeError, JobError};
use crate::machine::{HpglSettings, PlotterSettings, Profile};

/// Points per `PD` instruction.
pub const POINTS_PER_PD: usize = 32;

/// Job settings.
#[derive(Debug, Clone, PartialEq)]
pub struct HpglJob {
    /// Pen-down speed, mm/min (written as `VS` in cm/s).
    pub feed_mm_min: f64,
    pub passes: usize,
    /// Flattening tolerance, mm.
    pub tolerance_mm: f64,
}

fn settings(profile: &Profile) -> Result<(PlotterSettings, HpglSettings), GcodeError> {
    let plotter = profile
        .plotter
        .ok_or_else(|| GcodeError::Setting(format!("{} is not a plotter", profile.name)))?;
    let hpgl = plotter.hpgl.ok_or_else(|| {
        GcodeError::Setting(format!(
            "{} is a GRBL plotter: export --format gcode",
            profile.name
        ))
    })?;
    Ok((plotter, hpgl))
}

/// Renders `path` (mm from the paper's origin corner) for an HP-GL plotter profile.
pub fn to_hpgl(path: &BezPath, profile: &Profile, job: &HpglJob) -> Result<String, GcodeError> {
    let (plotter, hpgl) = settings(profile)?;
    gcode::check_motion(job.feed_mm_min, job.passes, job.tolerance_mm)?;
    let unit = |p: DVec2| {
        [
            (p.x * hpgl.units_per_mm).round() as i64,
            (p.y * hpgl.units_per_mm).round() as i64,
        ]
    };
    let mut points: Vec<[i64; 2]> = Vec::new();
    for p in crate::geom::polyline(path, job.tolerance_mm) {
        let q = unit(p);
        if points.last() != Some(&q) {
            points.push(q);
        }
    }
    let mut out = String::from("IN;SP1;");
    // VS takes cm/s.
    let _ = writeln!(
        out,
        "VS{};",
        crate::decimal::fixed3(job.feed_mm_min / 600.0)
    );
    for _ in 0..job.passes {
        let [x, y] = points[0];
        let _ = writeln!(out, "PU{x},{y};");
        for chunk in points[1..].chunks(POINTS_PER_PD) {
            let coords: Vec<String> = chunk.iter().map(|[x, y]| format!("{x},{y}")).collect();
            let _ = writeln!(out, "PD{};", coords.join(","));
        }
        out.push_str("PU;\n");
    }
    let [x, y] = unit(DVec2::from(plotter.park_mm));
    let _ = writeln!(out, "PU{x},{y};SP0;");
    Ok(out)
}

/// A drawing placed on an HP-GL plotter's paper.
pub fn drawing_job(
    drawing: &crate::drawing::Drawing,
    profile: &Profile,
    placement: &crate::place::Placement,
    job: &HpglJob,
) -> Result<String, JobError> {
    let (path, tolerance_mm) =
        super::plotter::placed(drawing, profile, placement, job.tolerance_mm)?;
    let half = HpglJob {
        tolerance_mm,
        ..job.clone()
    };
    Ok(to_hpgl(&path, profile, &half)?)
}

/// One pen move as read back: where to, and with the pen down or up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Move {
    pub to_mm: DVec2,
    pub pen_down: bool,
}

/// What a file asks for.
#[derive(Debug, Clone, PartialEq)]
pub struct Program {
    pub moves: Vec<Move>,
    /// The last `VS`, mm/s.
    pub speed_mm_s: Option<f64>,
    pub bytes: usize,
}

/// An HP-GL instruction sld does not read.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("HP-GL instruction {number} (`{text}`): {message}")]
pub struct ReadError {
    /// 1-based, in the file's order.
    pub number: usize,
    pub text: String,
    pub message: String,
}

/// Reads the subset of HP-GL sld writes and common files use: `IN`, `SP`, `VS`, `PU`, `PD`,
/// `PA`, `PR` (relative) — anything else that moves or draws is refused by name, as the time
/// model cannot cost it.
pub fn read(text: &str, units_per_mm: f64) -> Result<Program, ReadError> {
    let mut program = Program {
        moves: Vec::new(),
        speed_mm_s: None,
        bytes: text.len(),
    };
    let (mut at, mut down, mut relative) = (DVec2::ZERO, false, false);
    for (i, raw) in text.split(';').enumerate() {
        let instruction = raw.trim();
        if instruction.is_empty() {
            continue;
        }
        let fail = |message: String| ReadError {
            number: i + 1,
            text: instruction.chars().take(40).collect(),
            message,
        };
        if instruction.len() < 2 || !instruction.is_char_boundary(2) {
            return Err(fail("expected a two-letter mnemonic".into()));
        }
        let (name, rest) = instruction.split_at(2);
        let numbers: Vec<f64> = rest
            .split([',', ' '])
            .filter(|v| !v.trim().is_empty())
            .map(|v| v.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| fail(format!("{rest:?} is not a list of numbers")))?;
        match name.to_ascii_uppercase().as_str() {
            "IN" => (down, relative) = (false, false),
            "SP" | "DF" => {}
            "VS" => program.speed_mm_s = numbers.first().map(|v| v * 10.0),
            "PA" => relative = false,
            "PR" => relative = true,
            "PU" => down = false,
            "PD" => down = true,
            other => {
                return Err(fail(format!(
                    "{other} is not read by sld (IN SP VS PU PD PA PR are)"
                )));
            }
        }
        if matches!(
            name.to_ascii_uppercase().as_str(),
            "PU" | "PD" | "PA" | "PR"
        ) {
            if !numbers.len().is_multiple_of(2) {
                return Err(fail("coordinates come in pairs".into()));
            }
            for pair in numbers.chunks(2) {
                let p = DVec2::new(pair[0], pair[1]) / units_per_mm;
                at = if relative { at + p } else { p };
                program.moves.push(Move {
                    to_mm: at,
                    pen_down: down,
                });
            }
        }
    }
    Ok(program)
}

impl Program {
    /// Its moves in runs with the pen down (marking) or up, from the origin.
    pub fn runs(&self) -> Vec<super::runs::MarkRun> {
        let mut runs = Vec::new();
        let mut at = [0.0, 0.0];
        for m in &self.moves {
            let to = [m.to_mm.x, m.to_mm.y];
            super::runs::add_move(&mut runs, m.pen_down, at, to);
            at = to;
        }
        runs
    }
}

/// The time model's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Estimate {
    pub total_seconds: f64,
    /// Pen-down motion.
    pub drawing_seconds: f64,
    /// Pen-up motion.
    pub travel_seconds: f64,
    pub pen_seconds: f64,
    /// Bytes over the serial line.
    pub transfer_seconds: f64,
    pub draw_length_mm: f64,
    pub travel_length_mm: f64,
    /// Pen drops.
    pub pen_downs: usize,
    /// Lowest and highest point reached, mm.
    pub bounds_mm: Option<[[f64; 2]; 2]>,
}

/// Times `program` on `profile` (an HP-GL plotter), by the model in the module docs. The
/// pen-down speed is the file's `VS`, or the profile's drawing feed.
pub fn estimate(program: &Program, profile: &Profile) -> Result<Estimate, GcodeError> {
    let (plotter, hpgl) = settings(profile)?;
    let draw_speed = program
        .speed_mm_s
        .unwrap_or(plotter.draw_feed_mm_min / 60.0);
    let travel_speed = plotter.travel_feed_mm_min / 60.0;
    let a = hpgl.acceleration_mm_s2;
    let mut e = Estimate {
        total_seconds: 0.0,
        drawing_seconds: 0.0,
        travel_seconds: 0.0,
        pen_seconds: 0.0,
        transfer_seconds: program.bytes as f64 * 10.0 / f64::from(hpgl.baud),
        draw_length_mm: 0.0,
        travel_length_mm: 0.0,
        pen_downs: 0,
        bounds_mm: None,
    };
    let mut down = false;
    for run in program.runs() {
        if run.marking != down {
            e.pen_seconds += hpgl.pen_switch_s;
            e.pen_downs += usize::from(run.marking);
            down = run.marking;
        }
        let mut points: Vec<DVec2> = Vec::with_capacity(run.points.len());
        for p in run.points.into_iter().map(DVec2::from) {
            if points.last() != Some(&p) {
                points.push(p);
            }
        }
        let speed = if down { draw_speed } else { travel_speed };
        let (seconds, length) = run_time(&points, speed, a);
        if down {
            e.drawing_seconds += seconds;
            e.draw_length_mm += length;
        } else {
            e.travel_seconds += seconds;
            e.travel_length_mm += length;
        }
    }
    for m in &program.moves {
        let p = [m.to_mm.x, m.to_mm.y];
        e.bounds_mm = Some(match e.bounds_mm {
            None => [p, p],
            Some([lo, hi]) => [
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            ],
        });
    }
    let motion = e.drawing_seconds + e.travel_seconds + e.pen_seconds;
    e.total_seconds = motion.max(e.transfer_seconds);
    Ok(e)
}

/// Seconds and length of a run through `points` from rest to rest at `speed` and `accel`.
fn run_time(points: &[DVec2], speed: f64, accel: f64) -> (f64, f64) {
    let n = points.len();
    if n < 2 {
        return (0.0, 0.0);
    }
    let lengths: Vec<f64> = points.windows(2).map(|w| w[0].distance(w[1])).collect();
    // The speed limit at each vertex: rest at both ends, the turn's share of `speed` between.
    let mut v: Vec<f64> = (0..n)
        .map(|i| {
            if i == 0 || i == n - 1 {
                return 0.0;
            }
            let (d0, d1) = (points[i] - points[i - 1], points[i + 1] - points[i]);
            let cos = d0.normalize_or_zero().dot(d1.normalize_or_zero());
            speed * (1.0 + cos) / 2.0
        })
        .collect();
    for i in 1..n {
        v[i] = v[i].min((v[i - 1] * v[i - 1] + 2.0 * accel * lengths[i - 1]).sqrt());
    }
    for i in (0..n - 1).rev() {
        v[i] = v[i].min((v[i + 1] * v[i + 1] + 2.0 * accel * lengths[i]).sqrt());
    }
    let seconds = lengths
        .iter()
        .enumerate()
        .map(|(i, &d)| trapezoid(d, v[i], v[i + 1], speed, accel))
        .sum();
    (seconds, lengths.iter().sum())
}

/// Time over `d` entering at `u`, leaving at `w`, cruising at most at `v`.
fn trapezoid(d: f64, u: f64, w: f64, v: f64, a: f64) -> f64 {
    let peak = ((2.0 * a * d + u * u + w * w) / 2.0).sqrt();
    if peak <= v {
        (peak - u) / a + (peak - w) / a
    } else {
        let ramps = (v * v - u * u) / (2.0 * a) + (v * v - w * w) / (2.0 * a);
        (v - u) / a + (v - w) / a + (d - ramps) / v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn profile() -> Profile {
        Profile::load("hpgl-plotter").unwrap()
    }

    #[test]
    fn a_long_straight_line_takes_its_length_over_the_speed_plus_the_ramps() {
        // 100 mm at 100 mm/s with 2000 mm/s²: 0.05 s up, 0.05 s down (2.5 mm each), 95 mm
        // at speed.
        let (t, d) = run_time(&[DVec2::ZERO, DVec2::new(100.0, 0.0)], 100.0, 2000.0);
        assert!((d - 100.0).abs() < 1e-12);
        assert!((t - (0.1 + 0.95)).abs() < 1e-9, "{t}");
        // A straight line split in ten is as fast; a zigzag is slower.
        let split: Vec<DVec2> = (0..=10).map(|i| DVec2::new(10.0 * i as f64, 0.0)).collect();
        assert!((run_time(&split, 100.0, 2000.0).0 - t).abs() < 1e-9);
        let zigzag: Vec<DVec2> = (0..=10)
            .map(|i| DVec2::new(10.0 * i as f64, if i % 2 == 0 { 0.0 } else { 10.0 }))
            .collect();
        assert!(run_time(&zigzag, 100.0, 2000.0).0 > 1.3 * t);
    }

    #[test]
    fn what_is_written_reads_back_with_its_pen_states() {
        let mut path = BezPath::new();
        path.move_to((10.0, 20.0));
        path.line_to((30.0, 20.0));
        path.line_to((30.0, 40.0));
        let job = HpglJob {
            feed_mm_min: 6000.0,
            passes: 1,
            tolerance_mm: 0.01,
        };
        let text = to_hpgl(&path, &profile(), &job).unwrap();
        assert!(text.starts_with("IN;SP1;VS10;\nPU400,800;\nPD1200,800,1200,1600;\nPU;\n"));
        assert!(text.ends_with("PU0,0;SP0;\n"));
        let program = read(&text, 40.0).unwrap();
        assert_eq!(program.speed_mm_s, Some(100.0));
        let down: Vec<DVec2> = program
            .moves
            .iter()
            .filter(|m| m.pen_down)
            .map(|m| m.to_mm)
            .collect();
        assert_eq!(down, vec![DVec2::new(30.0, 20.0), DVec2::new(30.0, 40.0)]);
        let e = estimate(&program, &profile()).unwrap();
        assert_eq!(e.pen_downs, 1);
        assert!((e.draw_length_mm - 40.0).abs() < 1e-9);
        assert!(e.total_seconds >= e.drawing_seconds + e.travel_seconds);
    }

    #[test]
    fn an_instruction_the_model_cannot_cost_is_named() {
        let e = read("IN;SP1;PU0,0;CI50;", 40.0).unwrap_err();
        assert_eq!(e.number, 4);
        assert!(e.message.contains("CI"), "{e}");
        assert!(
            read("IN;PD1,2,3;", 40.0)
                .unwrap_err()
                .message
                .contains("pairs")
        );
    }
}

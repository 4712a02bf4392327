//! GRBL G-code for pen plotters: the line drawn with the pen down, lifted and lowered as the
//! profile's `[plotter.pen]` says.
//!
//! The job lifts the pen first (its state at power-up is unknown), moves to the start with
//! `G0`, lowers the pen once, draws the whole curve as `G1` (or `G2`/`G3`) at the pen-down
//! feed, lifts it, parks, and ends with `M5`, whatever the pen mode: the same ending as a
//! laser job, so that a job stopped by the driver also leaves the spindle output off. With
//! `--passes N` the pen goes down once per pass. Pen moves by mode:
//!
//! | mode | down | up |
//! |---|---|---|
//! | `servo` | `M3 S<down>`, `G4 P<settle>` | `M3 S<up>`, `G4 P<settle>` |
//! | `z` | `G1 Z<down> F<z_feed>` | `G0 Z<up>` |
//! | `spindle` | `M3 S<$30>`, `G4 P<settle>` | `M5`, `G4 P<settle>` |
//!
//! GRBL runs a spindle command only once the moves before it are done (`spindle_sync`), so
//! the pen never moves while the head does. On a servo build, `M5` stops the pulses: the pen
//! stays where the last `S` put it (or, on forks that map `M5` to `S0`, goes there).

use kurbo::BezPath;

use super::gcode::{self, GcodeError, JobError, MoveWriter};
use crate::decimal::fixed3;
use crate::machine::{Kind, PenLift, PenMode, Profile};

/// Job settings.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotterJob {
    /// Pen-down feed, mm/min.
    pub feed_mm_min: f64,
    pub passes: usize,
    /// Flattening tolerance, mm.
    pub tolerance_mm: f64,
    /// G2/G3 arcs instead of G1 polylines.
    pub arcs: bool,
    pub source: String,
}

/// The pen's two moves as G-code lines.
struct PenMoves {
    down: Vec<String>,
    up: Vec<String>,
}

impl PenMoves {
    fn of(pen: &PenLift, spindle_max: f64) -> PenMoves {
        let settle = (pen.settle_s > 0.0).then(|| format!("G4 P{}", fixed3(pen.settle_s)));
        let with_settle = |line: String| std::iter::once(line).chain(settle.clone()).collect();
        match pen.mode {
            PenMode::Servo => PenMoves {
                down: with_settle(format!("M3 S{}", fixed3(pen.down))),
                up: with_settle(format!("M3 S{}", fixed3(pen.up))),
            },
            PenMode::Spindle => PenMoves {
                down: with_settle(format!("M3 S{}", fixed3(spindle_max))),
                up: with_settle("M5".into()),
            },
            PenMode::Z => PenMoves {
                down: vec![format!(
                    "G1 Z{} F{}",
                    fixed3(pen.down),
                    fixed3(pen.z_feed_mm_min.expect("validated"))
                )],
                up: vec![format!("G0 Z{}", fixed3(pen.up))],
            },
        }
    }
}

fn push(out: &mut String, lines: &[String]) {
    for line in lines {
        out.push_str(line);
        out.push('\n');
    }
}

/// The lines that lift a GRBL plotter's pen (`None` for other profiles): what the studio's
/// Frame sends first, so that it traces the job's box with the pen up.
pub fn pen_up(profile: &Profile) -> Option<String> {
    let pen = PenMoves::of(&profile.plotter?.pen?, profile.grbl?.spindle_max);
    Some(pen.up.iter().map(|l| format!("{l}\n")).collect())
}

/// How a job for a GRBL plotter says where its pen is: the first line of its pen-down and of
/// its pen-up moves, as this module writes them.
pub struct PenLines {
    down: String,
    up: String,
}

impl PenLines {
    /// `None` for a profile without a GRBL pen lift.
    pub fn of(profile: &Profile) -> Option<PenLines> {
        let pen = PenMoves::of(&profile.plotter?.pen?, profile.grbl?.spindle_max);
        let first = |lines: Vec<String>| lines.into_iter().next().expect("a pen move has a line");
        Some(PenLines {
            down: first(pen.down),
            up: first(pen.up),
        })
    }

    /// Whether `line` leaves the pen down (`Some(true)`) or up (`Some(false)`); `None` for
    /// any other line.
    pub fn after(&self, line: &str) -> Option<bool> {
        let line = line.trim();
        if line == self.down {
            Some(true)
        } else if line == self.up {
            Some(false)
        } else {
            None
        }
    }
}

/// Renders `path` (machine mm, on the paper) for a GRBL plotter profile.
pub fn plotter_gcode(
    path: &BezPath,
    profile: &Profile,
    job: &PlotterJob,
) -> Result<String, GcodeError> {
    let (grbl, plotter) = match (profile.grbl, profile.plotter) {
        (Some(g), Some(p)) => (g, p),
        _ => {
            return Err(GcodeError::Setting(format!(
                "{} is not a GRBL plotter (it needs [grbl] and [plotter.pen])",
                profile.name
            )));
        }
    };
    let pen = plotter.pen.ok_or_else(|| {
        GcodeError::Setting(format!(
            "{} is an HP-GL plotter: export --format hpgl",
            profile.name
        ))
    })?;
    gcode::check_motion(job.feed_mm_min, job.passes, job.tolerance_mm)?;
    let pen = PenMoves::of(&pen, grbl.spindle_max);
    let (start, pieces) = gcode::moves_of(path, job.tolerance_mm, job.arcs);
    let mut out = format!(
        "(sld: {} on {}, pen plotter)\nG21\nG90\nG17\nG94\n",
        gcode::sanitize(&job.source),
        gcode::sanitize(&profile.name)
    );
    push(&mut out, &pen.up);
    let feed = format!(" F{}", fixed3(job.feed_mm_min));
    for _ in 0..job.passes {
        out.push_str(&format!("G0 X{} Y{}\n", fixed3(start.x), fixed3(start.y)));
        push(&mut out, &pen.down);
        let mut moves = MoveWriter::new(start);
        for (i, piece) in pieces.iter().enumerate() {
            moves.write(&mut out, piece, if i == 0 { &feed } else { "" });
        }
        push(&mut out, &pen.up);
    }
    let [px, py] = plotter.park_mm;
    out.push_str(&format!("G0 X{} Y{}\nM5\n", fixed3(px), fixed3(py)));
    Ok(out)
}

/// A drawing placed on a GRBL plotter's paper and rendered as G-code.
pub fn drawing_job(
    drawing: &crate::drawing::Drawing,
    profile: &Profile,
    placement: &crate::place::Placement,
    job: &PlotterJob,
) -> Result<String, JobError> {
    let (path, tolerance_mm) = placed(drawing, profile, placement, job.tolerance_mm)?;
    let half = PlotterJob {
        tolerance_mm,
        ..job.clone()
    };
    Ok(plotter_gcode(&path, profile, &half)?)
}

/// A drawing on a plotter's paper, and the half of `tolerance_mm` left for flattening it.
pub(super) fn placed(
    drawing: &crate::drawing::Drawing,
    profile: &Profile,
    placement: &crate::place::Placement,
    tolerance_mm: f64,
) -> Result<(BezPath, f64), JobError> {
    profile.expect_kind(Kind::Plotter)?;
    gcode::placed(drawing, profile, placement, tolerance_mm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn square() -> BezPath {
        let mut p = BezPath::new();
        p.move_to((10.0, 10.0));
        p.line_to((50.0, 10.0));
        p.line_to((50.0, 50.0));
        p.line_to((10.0, 50.0));
        p
    }

    fn job(passes: usize) -> PlotterJob {
        PlotterJob {
            feed_mm_min: 2000.0,
            passes,
            tolerance_mm: 0.02,
            arcs: false,
            source: "square".into(),
        }
    }

    #[test]
    fn the_pen_goes_down_once_a_pass_and_ends_up_then_m5() {
        let profile = Profile::load("grbl-servo-plotter").unwrap();
        let text = plotter_gcode(&square(), &profile, &job(2)).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.iter().filter(|l| **l == "M3 S30").count(), 2);
        let ups: Vec<usize> = (0..lines.len()).filter(|&i| lines[i] == "M3 S50").collect();
        assert_eq!(ups.len(), 3, "up before, and after each pass");
        assert_eq!(lines[lines.len() - 1], "M5");
        assert!(
            lines[lines.len() - 3].starts_with("G4"),
            "the last lift settles"
        );
        // Every drawing move comes after a pen-down and before the next pen-up.
        let first_draw = lines.iter().position(|l| l.starts_with("G1 ")).unwrap();
        assert!(lines[..first_draw].contains(&"M3 S30"));
        assert!(lines[first_draw].ends_with("F2000"));
    }

    #[test]
    fn a_z_pen_rides_the_z_axis_and_an_hpgl_profile_is_refused() {
        let profile = Profile::load("grbl-z-plotter").unwrap();
        let text = plotter_gcode(&square(), &profile, &job(1)).unwrap();
        assert!(text.contains("G1 Z0 F800\n"));
        assert!(text.contains("G0 Z5\n"));
        assert!(!text.contains("M3"));
        let hpgl = Profile::load("hpgl-plotter").unwrap();
        let e = plotter_gcode(&square(), &hpgl, &job(1)).unwrap_err();
        assert!(e.to_string().contains("hpgl"), "{e}");
    }

    #[test]
    fn a_bad_pen_mode_names_its_field() {
        let text = include_str!("../../machines/grbl-servo-plotter.toml")
            .replace("mode = \"servo\"", "mode = \"laser\"");
        let e = Profile::from_toml(&text, Path::new("pen.toml")).unwrap_err();
        let message = e.to_string();
        assert!(message.contains("pen.toml"), "{message}");
        assert!(message.contains("plotter.pen.mode"), "{message}");
        let on = include_str!("../../machines/grbl-servo-plotter.toml")
            .replace("laser_mode = false", "laser_mode = true");
        let e = Profile::from_toml(&on, Path::new("pen.toml")).unwrap_err();
        assert!(e.to_string().contains("grbl.laser_mode"), "{e}");
    }
}

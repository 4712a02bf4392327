//! Range and presence checks that serde cannot express; each failure names its field.

use super::{Axes, Kind, PenMode, Profile};

type Check = Result<(), (String, String)>;

fn fail(field: &str, message: impl Into<String>) -> Check {
    Err((field.to_string(), message.into()))
}

fn positive(field: &str, v: f64) -> Check {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        fail(field, format!("must be a positive number, got {v}"))
    }
}

fn non_negative(field: &str, v: f64) -> Check {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        fail(field, format!("must be zero or more, got {v}"))
    }
}

fn within(field: &str, v: f64, lo: f64, hi: f64) -> Check {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        fail(field, format!("must be between {lo} and {hi}, got {v}"))
    }
}

fn axes(field: &str, a: &Axes) -> Check {
    positive(&format!("{field}.x"), a.x)?;
    positive(&format!("{field}.y"), a.y)?;
    positive(&format!("{field}.z"), a.z)
}

/// An axis letter the controller's build has (`grbl.axes`).
fn axis_letter(field: &str, s: &str, build: super::axes::AxisLetters) -> Check {
    match s.as_bytes() {
        [letter] if build.has(*letter) => Ok(()),
        [b'A'..=b'C'] => fail(
            field,
            format!("{s} is not an axis of this GRBL build (grbl.axes = \"{build}\")"),
        ),
        _ => fail(field, format!("must be one of X Y Z A B C, got {s:?}")),
    }
}

fn required<'a, T>(field: &str, kind: Kind, v: &'a Option<T>) -> Result<&'a T, (String, String)> {
    v.as_ref().ok_or_else(|| {
        (
            field.to_string(),
            format!("missing: a {kind} profile needs it"),
        )
    })
}

impl Profile {
    pub(super) fn validate(&self) -> Check {
        if self.name.trim().is_empty() {
            return fail("name", "must not be empty");
        }
        if let Some(bed) = &self.bed {
            positive("bed.width_mm", bed.width_mm)?;
            positive("bed.height_mm", bed.height_mm)?;
        }
        if let Some(g) = &self.grbl {
            if g.baud == 0 {
                return fail("grbl.baud", "must be positive");
            }
            axes("grbl.max_rate_mm_min", &g.max_rate_mm_min)?;
            axes("grbl.acceleration_mm_s2", &g.acceleration_mm_s2)?;
            axes("grbl.steps_per_mm", &g.steps_per_mm)?;
            if g.stepper_idle_lock_ms > 255 {
                return fail(
                    "grbl.stepper_idle_lock_ms",
                    "must be between 0 and 255 ($1)",
                );
            }
            positive("grbl.junction_deviation_mm", g.junction_deviation_mm)?;
            positive("grbl.arc_tolerance_mm", g.arc_tolerance_mm)?;
            positive("grbl.spindle_max", g.spindle_max)?;
            non_negative("grbl.spindle_min", g.spindle_min)?;
            if g.spindle_min >= g.spindle_max {
                return fail("grbl.spindle_min", "must be below grbl.spindle_max");
            }
            if !(16..=4096).contains(&g.rx_buffer_bytes) {
                return fail("grbl.rx_buffer_bytes", "must be between 16 and 4096");
            }
        }
        match self.kind {
            Kind::Laser => {
                let bed = required("bed", self.kind, &self.bed)?;
                required("grbl", self.kind, &self.grbl)?;
                let l = required("laser", self.kind, &self.laser)?;
                positive("laser.feed_mm_min", l.feed_mm_min)?;
                within("laser.power_percent", l.power_percent, 0.0, 100.0)?;
                non_negative("laser.margin_mm", l.margin_mm)?;
                within("laser.park_mm[0]", l.park_mm[0], 0.0, bed.width_mm)?;
                within("laser.park_mm[1]", l.park_mm[1], 0.0, bed.height_mm)?;
            }
            Kind::Plotter => self.validate_plotter()?,
            Kind::Embroidery => {
                let e = required("embroidery", self.kind, &self.embroidery)?;
                if e.hoops.is_empty() {
                    return fail("embroidery.hoops", "needs at least one hoop");
                }
                for (i, h) in e.hoops.iter().enumerate() {
                    positive(&format!("embroidery.hoops[{i}].width_mm"), h.width_mm)?;
                    positive(&format!("embroidery.hoops[{i}].height_mm"), h.height_mm)?;
                }
                positive("embroidery.stitches_per_minute", e.stitches_per_minute)?;
                within("embroidery.max_stitch_mm", e.max_stitch_mm, 1.0, 12.7)?;
                non_negative("embroidery.trim_seconds", e.trim_seconds)?;
                non_negative("embroidery.color_change_seconds", e.color_change_seconds)?;
                for (i, f) in e.formats.iter().enumerate() {
                    if !matches!(f.as_str(), "dst" | "pes") {
                        return fail(
                            &format!("embroidery.formats[{i}]"),
                            format!("must be \"dst\" or \"pes\", got {f:?}"),
                        );
                    }
                }
            }
            Kind::Wire => {
                let w = required("wire", self.kind, &self.wire)?;
                positive("wire.wire_diameter_mm", w.wire_diameter_mm)?;
                positive("wire.min_feed_mm", w.min_feed_mm)?;
                within("wire.max_bend_deg", w.max_bend_deg, 1.0, 180.0)?;
                within(
                    "wire.bend_resolution_deg",
                    w.bend_resolution_deg,
                    0.001,
                    10.0,
                )?;
                let s = &w.springback;
                positive("wire.springback.positive.a", s.positive.a)?;
                positive("wire.springback.negative.a", s.negative.a)?;
                non_negative("wire.springback.positive.b_deg", s.positive.b_deg)?;
                non_negative("wire.springback.negative.b_deg", s.negative.b_deg)?;
                non_negative("wire.springback.min_kept_deg", s.min_kept_deg)?;
                positive("wire.feed_speed_mm_s", w.feed_speed_mm_s)?;
                positive("wire.bend_speed_deg_s", w.bend_speed_deg_s)?;
                non_negative("wire.bend_overhead_s", w.bend_overhead_s)?;
                non_negative("wire.lead_in_mm", w.lead_in_mm)?;
                non_negative("wire.lead_out_mm", w.lead_out_mm)?;
                if let Some(a) = &w.axes {
                    let Some(g) = &self.grbl else {
                        return fail("wire.axes", "a GRBL axis mapping needs a [grbl] table");
                    };
                    let build = g.axes;
                    axis_letter("wire.axes.feed", &a.feed, build)?;
                    axis_letter("wire.axes.bend", &a.bend, build)?;
                    axis_letter("wire.axes.retract", &a.retract, build)?;
                    if let Some(r) = &a.rotate {
                        axis_letter("wire.axes.rotate", r, build)?;
                    }
                    if let Some(k) = a.bend_mm_per_deg {
                        positive("wire.axes.bend_mm_per_deg", k)?;
                    }
                    positive("wire.axes.retract_travel", a.retract_travel)?;
                }
            }
        }
        Ok(())
    }

    /// A plotter: its paper and feeds, and exactly one way to drive it — a GRBL pen lift or
    /// HP-GL.
    fn validate_plotter(&self) -> Check {
        required("bed", self.kind, &self.bed)?;
        let p = required("plotter", self.kind, &self.plotter)?;
        positive("plotter.draw_feed_mm_min", p.draw_feed_mm_min)?;
        positive("plotter.travel_feed_mm_min", p.travel_feed_mm_min)?;
        within("plotter.pen_width_mm", p.pen_width_mm, 0.01, 10.0)?;
        non_negative("plotter.margin_mm", p.margin_mm)?;
        non_negative("plotter.park_mm[0]", p.park_mm[0])?;
        non_negative("plotter.park_mm[1]", p.park_mm[1])?;
        match (&p.pen, &p.hpgl) {
            (Some(_), Some(_)) => fail(
                "plotter.hpgl",
                "a plotter takes either [plotter.pen] (GRBL) or [plotter.hpgl], not both",
            ),
            (None, None) => fail(
                "plotter.pen",
                "missing: a plotter needs [plotter.pen] (GRBL) or [plotter.hpgl]",
            ),
            (Some(pen), None) => {
                let Some(g) = &self.grbl else {
                    return fail("grbl", "missing: a GRBL plotter ([plotter.pen]) needs it");
                };
                non_negative("plotter.pen.settle_s", pen.settle_s)?;
                match pen.mode {
                    PenMode::Servo | PenMode::Spindle if g.laser_mode => fail(
                        "grbl.laser_mode",
                        "must be false for a pen on the spindle output: in laser mode GRBL \
                         cuts that output on every G0, and the pen would drop or lift ($32=0)",
                    ),
                    PenMode::Servo => {
                        within("plotter.pen.up", pen.up, g.spindle_min, g.spindle_max)?;
                        within("plotter.pen.down", pen.down, g.spindle_min, g.spindle_max)?;
                        if pen.up == pen.down {
                            return fail("plotter.pen.down", "must differ from plotter.pen.up");
                        }
                        Ok(())
                    }
                    PenMode::Z => {
                        let feed = pen.z_feed_mm_min.ok_or_else(|| {
                            (
                                "plotter.pen.z_feed_mm_min".to_string(),
                                "missing: a Z pen lift needs it".to_string(),
                            )
                        })?;
                        positive("plotter.pen.z_feed_mm_min", feed)?;
                        within("plotter.pen.up", pen.up, -1000.0, 1000.0)?;
                        within("plotter.pen.down", pen.down, -1000.0, 1000.0)?;
                        if pen.up <= pen.down {
                            return fail("plotter.pen.up", "must lie above plotter.pen.down");
                        }
                        Ok(())
                    }
                    PenMode::Spindle => Ok(()),
                }
            }
            (None, Some(h)) => {
                within("plotter.hpgl.units_per_mm", h.units_per_mm, 1.0, 1000.0)?;
                positive("plotter.hpgl.acceleration_mm_s2", h.acceleration_mm_s2)?;
                non_negative("plotter.hpgl.pen_switch_s", h.pen_switch_s)?;
                if h.baud == 0 {
                    return fail("plotter.hpgl.baud", "must be positive");
                }
                Ok(())
            }
        }
    }
}

//! Where a drawing bends tightest at a physical size, and whether it is being made at the
//! machine and size it was made for ([`MadeFor`](crate::drawing::made_for::MadeFor)).

use serde::Serialize;

use super::{DEFAULT_WIDTH_MM, Placement, mm_transform};
use crate::drawing::Drawing;
use crate::geom::Turn;

/// The tightest bend of a drawing at a size: its radius and where it is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tightest {
    pub radius_mm: f64,
    /// Distance along the curve from its start, mm.
    pub at_mm: f64,
}

/// Samples per span when looking for the tightest bend (the fit to a limit samples as finely).
pub const SAMPLES_PER_SPAN: usize = 40;

/// The smallest radius of curvature of `drawing` placed `width_mm` wide, from the same discrete
/// curvature the optimizer limits (turn between neighbouring chords over their mean length).
pub fn tightest(drawing: &Drawing, width_mm: f64) -> Option<Tightest> {
    let placement = Placement {
        width_mm: Some(width_mm),
        ..Placement::default()
    };
    let (to_mm, _) = mm_transform(drawing, &placement).ok()?;
    let points: Vec<glam::DVec2> = drawing
        .source_samples(SAMPLES_PER_SPAN * drawing.curve.spans() + 1)
        .into_iter()
        .map(|p| {
            let q = to_mm * kurbo::Point::new(p.x, p.y);
            glam::DVec2::new(q.x, q.y)
        })
        .collect();
    let mut best: Option<Tightest> = None;
    let mut along = 0.0;
    for w in points.windows(3) {
        along += w[1].distance(w[0]);
        let Some(turn) = Turn::at(w[0], w[1], w[2]) else {
            continue;
        };
        let radius = 1.0 / turn.curvature().max(1e-12);
        if best.is_none_or(|b| radius < b.radius_mm) {
            best = Some(Tightest {
                radius_mm: radius,
                at_mm: along,
            });
        }
    }
    best
}

/// A warning when `drawing` was made for another machine or size than it is being exported at
/// (`width_mm`: the export's width, `None` for the default).
pub fn mismatch(drawing: &Drawing, profile: &str, width_mm: Option<f64>) -> Option<String> {
    let made = drawing.made_for.as_ref()?;
    if made.profile != profile {
        return Some(format!(
            "this drawing was made for {} at {} mm; on {profile} its curves may be tighter than \
             the machine follows (sld fit DRAWING --for {profile} adapts it)",
            made.profile, made.width_mm
        ));
    }
    // Larger is safe: every radius grows with the size.
    let width = width_mm.unwrap_or(DEFAULT_WIDTH_MM);
    if width < 0.99 * made.width_mm {
        return Some(format!(
            "this drawing was made for {profile} at {} mm wide, not {width} mm: smaller, its \
             tightest bends go under the machine's limit (sld fit adapts it)",
            made.width_mm
        ));
    }
    None
}

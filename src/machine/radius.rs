//! The smallest radius of curvature a machine can follow, so that a drawing made for it needs no
//! compromise at export: `sld generate --for` and `sld fit` keep the curve's curvature under
//! `1 / min_radius_mm` at the drawing's physical size.

use super::{Kind, Profile};

/// How an embroidery machine will sew the line (the limit depends on it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stitch {
    /// Running or bean stitch of this length, mm.
    Running { stitch_mm: f64 },
    /// Satin of this full width, mm.
    Satin { width_mm: f64 },
}

/// Safety factor on the geometric limits: the optimizer's curvature is a discrete estimate.
const MARGIN: f64 = 1.1;
/// Deviation a running stitch may cut across a bend, mm (about the thread's width).
const STITCH_SAGITTA_MM: f64 = 0.25;
/// Room left between a satin's inner rail and the centre of its turn, mm: the export's default
/// 0.2 mm pull compensation and 0.8 mm to spare (at 0.5 mm the inner rail still stepped back
/// at a few bends of the fixtures).
const SATIN_CLEARANCE_MM: f64 = 1.0;

/// Share of the wire export's tolerance a straight feed may deviate from the curve: the rest
/// is room for the quantization of angles. Here because the limit and the export must agree.
pub const CHORD_SHARE: f64 = 0.6;

/// The wire export's default tolerance, mm (`sld export --format bends`), at which a drawing
/// made for a bender is limited.
pub const WIRE_TOLERANCE_MM: f64 = 0.5;

/// The running stitch length a drawing made for an embroidery machine is limited at, mm
/// (`sld export`'s default `--stitch-mm`).
pub const RUNNING_STITCH_MM: f64 = 2.5;

/// The smallest radius (mm) `profile` follows: for a wire bender, feeds of its minimum length
/// must stay within the export's chord tolerance (`tolerance_mm` shared by
/// [`CHORD_SHARE`]) and turn no more than its pin's largest bend; for
/// satin, the inner rail must not fold (half the width and a clearance); for running stitch, a
/// stitch must not cut a bend by more than a thread's width. A laser or a pen follows any
/// curve: 0.
pub fn min_radius_mm(profile: &Profile, stitch: Stitch, tolerance_mm: f64) -> f64 {
    match profile.kind {
        // A laser follows any curve, and so does a pen.
        Kind::Laser | Kind::Plotter => 0.0,
        Kind::Wire => {
            let w = profile.wire.as_ref().expect("wire profiles have [wire]");
            let f = w.min_feed_mm;
            let chord = CHORD_SHARE * tolerance_mm;
            let sagitta = f * f / (8.0 * chord);
            let pin = f / w.max_bend_deg.to_radians();
            MARGIN * sagitta.max(pin)
        }
        Kind::Embroidery => match stitch {
            Stitch::Satin { width_mm } => MARGIN * (0.5 * width_mm + SATIN_CLEARANCE_MM),
            Stitch::Running { stitch_mm } => {
                MARGIN * stitch_mm * stitch_mm / (8.0 * STITCH_SAGITTA_MM)
            }
        },
    }
}

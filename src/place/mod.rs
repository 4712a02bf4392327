//! Placement: a drawing at a physical size on a machine's bed, in machine millimetres.
//!
//! The drawing's extent is its curve's bounds in the source image's frame. Machine axes point
//! into the bed from the profile's origin corner: for a front-left origin x runs right and y
//! runs to the back, so the image's y-down is flipped; a back origin keeps it; a right origin
//! mirrors x. `at` is where the drawing's lower-left corner (as seen on the bed, front at the
//! bottom) goes; by default it sits `margin` from the origin corner's edges.

use kurbo::{Affine, BezPath, Shape};

use crate::curve::Fitter;
use crate::drawing::Drawing;
use crate::machine::{Bed, Corner};

pub mod bends;

/// Where and how big.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Placement {
    pub width_mm: Option<f64>,
    pub height_mm: Option<f64>,
    /// Lower-left corner of the drawing on the bed, in bed coordinates (mm from the origin).
    pub at: Option<[f64; 2]>,
    /// Counter-clockwise rotation on the bed, degrees.
    pub rotate_deg: f64,
}

/// Default width when neither width nor height is given.
pub const DEFAULT_WIDTH_MM: f64 = 100.0;

/// Errors placing a job.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlaceError {
    #[error("the job leaves the bed ({bed_w} × {bed_h} mm) by {overshoot:.3} mm on the {side}")]
    OffBed {
        side: &'static str,
        overshoot: f64,
        bed_w: f64,
        bed_h: f64,
    },
    #[error("{0} must be a positive size in mm")]
    BadSize(&'static str),
}

/// The map from the drawing's source-image pixels to mm at its physical size, y up, rotated,
/// centred on the origin, and the scale (mm per source pixel).
pub fn mm_transform(drawing: &Drawing, placement: &Placement) -> Result<(Affine, f64), PlaceError> {
    let (lo, hi) = drawing.curve.bounds();
    let (lo, hi) = (drawing.source.to_source(lo), drawing.source.to_source(hi));
    let (w_px, h_px) = ((hi.x - lo.x).max(1e-9), (hi.y - lo.y).max(1e-9));
    let mm_per_px = match (placement.width_mm, placement.height_mm) {
        (Some(w), _) if !(w > 0.0 && w.is_finite()) => {
            return Err(PlaceError::BadSize("--width-mm"));
        }
        (_, Some(h)) if !(h > 0.0 && h.is_finite()) => {
            return Err(PlaceError::BadSize("--height-mm"));
        }
        (Some(w), Some(h)) => (w / w_px).min(h / h_px),
        (Some(w), None) => w / w_px,
        (None, Some(h)) => h / h_px,
        (None, None) => DEFAULT_WIDTH_MM / w_px,
    };
    let centre = kurbo::Vec2::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y));
    let to_mm = Affine::rotate(placement.rotate_deg.to_radians())
        * Affine::scale_non_uniform(mm_per_px, -mm_per_px)
        * Affine::translate(-centre);
    Ok((to_mm, mm_per_px))
}

/// The drawing's path at its physical size in mm, y up, rotated, centred on the origin,
/// within `accuracy_mm` of the curve (the part of placement that needs no bed).
pub fn to_mm(
    drawing: &Drawing,
    placement: &Placement,
    accuracy_mm: f64,
) -> Result<BezPath, PlaceError> {
    let (to_mm, mm_per_px) = mm_transform(drawing, placement)?;
    let accuracy_px = accuracy_mm / mm_per_px / drawing.source.scale;
    let mut path = drawing.curve.to_bezpath_with(accuracy_px, Fitter::Fast);
    path.apply_affine(drawing.source.affine());
    path.apply_affine(to_mm);
    Ok(path)
}

/// The drawing's path in machine mm on `bed`, within `accuracy_mm` of the curve.
pub fn place(
    drawing: &Drawing,
    bed: &Bed,
    placement: &Placement,
    margin_mm: f64,
    accuracy_mm: f64,
) -> Result<BezPath, PlaceError> {
    let mut path = place_on_bed(drawing, bed, placement, margin_mm, accuracy_mm)?;
    let (w, h) = (bed.width_mm, bed.height_mm);
    let to_machine = match bed.origin {
        Corner::FrontLeft => Affine::IDENTITY,
        Corner::BackLeft => Affine::new([1.0, 0.0, 0.0, -1.0, 0.0, h]),
        Corner::FrontRight => Affine::new([-1.0, 0.0, 0.0, 1.0, w, 0.0]),
        Corner::BackRight => Affine::new([-1.0, 0.0, 0.0, -1.0, w, h]),
    };
    path.apply_affine(to_machine);
    Ok(path)
}

/// The drawing's path on `bed` as seen from above, mm from its front-left corner, y towards
/// the back: where [`place`] puts it before the machine's own frame.
pub fn place_on_bed(
    drawing: &Drawing,
    bed: &Bed,
    placement: &Placement,
    margin_mm: f64,
    accuracy_mm: f64,
) -> Result<BezPath, PlaceError> {
    let mut path = to_mm(drawing, placement, accuracy_mm)?;
    // Lower-left corner to `at` (bed view, y up), then into the machine's frame.
    let b = path.bounding_box();
    let at = placement.at.unwrap_or([margin_mm, margin_mm]);
    path.apply_affine(Affine::translate((at[0] - b.x0, at[1] - b.y0)));
    let b = path.bounding_box();
    let checks = [
        ("left", -b.x0),
        ("front", -b.y0),
        ("right", b.x1 - bed.width_mm),
        ("back", b.y1 - bed.height_mm),
    ];
    if let Some((side, overshoot)) = checks
        .into_iter()
        .filter(|(_, o)| *o > 1e-9)
        .max_by(|a, b| a.1.total_cmp(&b.1))
    {
        return Err(PlaceError::OffBed {
            side,
            overshoot,
            bed_w: bed.width_mm,
            bed_h: bed.height_mm,
        });
    }
    Ok(path)
}

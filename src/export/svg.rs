//! The drawing as an SVG at its physical size for a machine, as plotter software (AxiDraw's,
//! Inkscape, vpype) reads it: one path in mm on the machine's page.

use std::fmt::Write as _;

use crate::decimal::fixed3 as num;
use crate::drawing::Drawing;
use crate::drawing::svg::{escape, path_data};
use crate::machine::Profile;
use crate::place::{PlaceError, Placement, place_on_bed, to_mm};

/// Stroke of an SVG at size for a machine without a pen (a laser's kerf is about this), mm.
const HAIRLINE_MM: f64 = 0.2;

/// The drawing for `profile` at its size, as plotter software reads it: the page is the
/// machine's bed (a plotter's paper) in mm (`width="297mm"`, `viewBox` in mm, so one user unit
/// is one mm), the line placed on it as the machine's job places it (the same margin and
/// `--at`), its top edge the bed's back. A machine without a bed (embroidery, wire) gets a
/// page the size of the drawing. The stroke is the plotter's pen width (0.2 mm otherwise);
/// the path is the centreline the pen follows, even for a drawing of varying width.
pub fn at_size(
    drawing: &Drawing,
    profile: &Profile,
    placement: &Placement,
) -> Result<String, PlaceError> {
    let accuracy_mm = 0.005;
    let (mut path, w, h) = match profile.bed {
        Some(bed) => {
            let margin = profile.margin_mm();
            let path = place_on_bed(drawing, &bed, placement, margin, accuracy_mm)?;
            (path, bed.width_mm, bed.height_mm)
        }
        None => {
            let mut path = to_mm(drawing, placement, accuracy_mm)?;
            let b = kurbo::Shape::bounding_box(&path);
            path.apply_affine(kurbo::Affine::translate((-b.x0, -b.y0)));
            (path, b.width(), b.height())
        }
    };
    // Bed view (y to the back) to the page (y down from the back edge).
    path.apply_affine(kurbo::Affine::new([1.0, 0.0, 0.0, -1.0, 0.0, h]));
    let stroke = profile.plotter.map_or(HAIRLINE_MM, |p| p.pen_width_mm);
    let mut out = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        out,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" width=\"{w}mm\" \
         height=\"{h}mm\" viewBox=\"0 0 {w} {h}\">",
        w = num(w),
        h = num(h)
    );
    let _ = writeln!(
        out,
        "  <title>{} on {}</title>",
        escape(drawing.provenance.source.as_deref().unwrap_or("drawing")),
        escape(&profile.name)
    );
    let _ = writeln!(
        out,
        "  <path fill=\"none\" stroke=\"#000000\" stroke-width=\"{}\" \
         stroke-linecap=\"round\" stroke-linejoin=\"round\" d=\"{}\"/>",
        num(stroke),
        path_data(&path)
    );
    out.push_str("</svg>\n");
    Ok(out)
}

//! SVG output: exactly one `<path>` with exactly one subpath, in the source image's pixel frame
//! (`viewBox="0 0 W H"`), so the drawing overlays its image in Inkscape or a browser. The SVG
//! at a machine's physical size is [`crate::export::svg`]'s.
//!
//! Constant-width curves are a stroked path of cubic Béziers; varying-width curves are their
//! filled outline (still one path, one closed subpath).

use std::fmt::Write as _;
use std::path::Path;

use kurbo::{BezPath, PathEl};

use super::{Drawing, DrawingError};
use crate::curve::Fitter;
use crate::decimal::fixed3 as num;

/// How to write the SVG.
#[derive(Debug, Clone)]
pub struct SvgOptions {
    /// Fitting accuracy in source pixels.
    pub accuracy_px: f64,
    /// Physical width (`width="120mm"`); the height follows the frame's aspect.
    pub width_mm: Option<f64>,
    /// Stroke or fill colour, any SVG colour.
    pub color: String,
}

impl Default for SvgOptions {
    fn default() -> Self {
        SvgOptions {
            accuracy_px: 0.05,
            width_mm: None,
            color: "#000000".into(),
        }
    }
}

/// The drawing's path in source pixels: the centreline for constant width, else the outline.
/// The outline's offset rails can loop where the width exceeds the radius of curvature, which
/// makes kurbo's optimizing fitter panic (kurbo 0.13, fit.rs:646), so rails use the
/// subdivision fitter.
pub fn source_path(drawing: &Drawing, accuracy_px: f64) -> BezPath {
    let accuracy = accuracy_px / drawing.source.scale;
    let mut path = if drawing.curve.widths().is_some() {
        drawing
            .curve
            .outline_path(accuracy, drawing.stroke_width_px / 2.0, Fitter::Fast)
    } else {
        drawing.curve.to_bezpath(accuracy)
    };
    path.apply_affine(drawing.source.affine());
    path
}

/// The SVG document as text.
pub fn to_svg(drawing: &Drawing, options: &SvgOptions) -> String {
    let frame = drawing.source;
    let path = source_path(drawing, options.accuracy_px);
    let mut out = String::new();
    out.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let size = match options.width_mm {
        Some(w) => format!(
            " width=\"{}mm\" height=\"{}mm\"",
            num(w),
            num(w * frame.height as f64 / frame.width as f64)
        ),
        None => String::new(),
    };
    let _ = writeln!(
        out,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\"{size} viewBox=\"0 0 {} {}\">",
        frame.width, frame.height
    );
    if let Some(source) = &drawing.provenance.source {
        let _ = writeln!(out, "  <title>{}</title>", escape(source));
    }
    let style = if drawing.curve.widths().is_some() {
        format!(
            "fill=\"{}\" fill-rule=\"nonzero\" stroke=\"none\"",
            escape(&options.color)
        )
    } else {
        format!(
            "fill=\"none\" stroke=\"{}\" stroke-width=\"{}\" stroke-linecap=\"round\" stroke-linejoin=\"round\"",
            escape(&options.color),
            num(drawing.stroke_width_px * frame.scale)
        )
    };
    let _ = writeln!(out, "  <path {style} d=\"{}\"/>", path_data(&path));
    out.push_str("</svg>\n");
    out
}

/// Writes the SVG atomically.
pub fn write_svg(drawing: &Drawing, path: &Path, options: &SvgOptions) -> Result<(), DrawingError> {
    crate::atomic::write(path, to_svg(drawing, options).as_bytes()).map_err(|source| {
        DrawingError::Io {
            path: path.to_path_buf(),
            source,
        }
    })
}

/// SVG path data with absolute commands and numbers to 3 decimals.
pub fn path_data(path: &BezPath) -> String {
    let mut d = String::new();
    for el in path.elements() {
        if !d.is_empty() {
            d.push(' ');
        }
        match *el {
            PathEl::MoveTo(p) => {
                let _ = write!(d, "M{} {}", num(p.x), num(p.y));
            }
            PathEl::LineTo(p) => {
                let _ = write!(d, "L{} {}", num(p.x), num(p.y));
            }
            PathEl::QuadTo(a, p) => {
                let _ = write!(d, "Q{} {} {} {}", num(a.x), num(a.y), num(p.x), num(p.y));
            }
            PathEl::CurveTo(a, b, p) => {
                let _ = write!(
                    d,
                    "C{} {} {} {} {} {}",
                    num(a.x),
                    num(a.y),
                    num(b.x),
                    num(b.y),
                    num(p.x),
                    num(p.y)
                );
            }
            PathEl::ClosePath => d.push('Z'),
        }
    }
    d
}

/// The text escaped for an XML attribute or element.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

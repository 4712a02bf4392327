//! PNG previews with tiny-skia: the curve on white or over its source image, optionally coloured
//! from start to end (the paper's parameterization figures) and with its control points.

use std::path::Path;

use glam::DVec2;
use tiny_skia::{
    Color, FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, PixmapPaint, Stroke, Transform,
};

use super::{Drawing, DrawingError};

/// What to draw.
#[derive(Debug, Clone, Default)]
pub struct PreviewOptions {
    /// Longest side of the PNG in pixels (0: the source frame's own size).
    pub size_px: u32,
    /// The source image to draw under the curve (faded), in its own pixel frame.
    pub overlay: Option<image::RgbaImage>,
    /// Colour the curve by its parameter, from blue at the start to orange at the end.
    pub gradient: bool,
    /// Draw the control polygon and the control points (dot area ∝ weight).
    pub control_points: bool,
    /// The subject's mask on the drawing's canvas (row-major): its outline is drawn faintly,
    /// so a user sees why the line went where it went.
    pub mask: Option<Vec<bool>>,
}

/// Colour stops of the start-to-end gradient (dark blue, magenta, orange).
const GRADIENT: [[f32; 3]; 3] = [[0.13, 0.20, 0.75], [0.80, 0.15, 0.55], [0.98, 0.62, 0.05]];

/// Renders the preview into a pixmap.
pub fn render(drawing: &Drawing, options: &PreviewOptions) -> Pixmap {
    let frame = drawing.source;
    let longest = frame.width.max(frame.height) as f32;
    let zoom = if options.size_px == 0 {
        1.0
    } else {
        options.size_px as f32 / longest
    };
    let w = ((frame.width as f32 * zoom).round() as u32).max(1);
    let h = ((frame.height as f32 * zoom).round() as u32).max(1);
    let mut pixmap = Pixmap::new(w, h).expect("preview size is positive");
    pixmap.fill(Color::WHITE);
    let view = Transform::from_scale(zoom, zoom);

    if let Some((image, src)) = options
        .overlay
        .as_ref()
        .and_then(|image| Some((image, image_pixmap(image)?)))
    {
        let sx = frame.width as f32 / image.width() as f32;
        let sy = frame.height as f32 / image.height() as f32;
        let paint = PixmapPaint {
            opacity: 0.45,
            quality: tiny_skia::FilterQuality::Bilinear,
            ..PixmapPaint::default()
        };
        pixmap.draw_pixmap(0, 0, src.as_ref(), &paint, view.pre_scale(sx, sy), None);
    }

    // Dense samples in source pixels: 24 per span keeps chords under a tenth of a pixel.
    let curve = &drawing.curve;
    let m = 24 * curve.spans() + 1;
    let points = drawing.source_samples(m);
    let widths: Vec<f32> = (0..m)
        .map(|i| drawing.stroke_width_source_px(i as f64 / (m - 1) as f64) as f32)
        .collect();

    if let Some(mask) = &options.mask {
        draw_mask_outline(&mut pixmap, drawing, mask, view);
    }
    if options.control_points {
        draw_control_points(&mut pixmap, drawing, view, zoom);
    }

    if options.gradient || curve.widths().is_some() {
        // Short runs, each with its own colour and width.
        let runs = 400.min(m - 1);
        for r in 0..runs {
            let (a, b) = (r * (m - 1) / runs, (r + 1) * (m - 1) / runs);
            let f = (r as f32 + 0.5) / runs as f32;
            let color = if options.gradient {
                gradient_color(f)
            } else {
                Color::BLACK
            };
            let width = widths[(a + b) / 2];
            stroke_polyline(&mut pixmap, &points[a..=b], color, width, view);
        }
    } else {
        stroke_polyline(&mut pixmap, &points, Color::BLACK, widths[0], view);
    }
    pixmap
}

/// Renders and writes the PNG atomically.
pub fn write_png(
    drawing: &Drawing,
    path: &Path,
    options: &PreviewOptions,
) -> Result<(), DrawingError> {
    let png = render(drawing, options)
        .encode_png()
        .map_err(|e| DrawingError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(e),
        })?;
    crate::atomic::write(path, &png).map_err(|source| DrawingError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Strokes a polyline (in source pixels) with round caps and joins.
pub fn stroke_polyline(
    pixmap: &mut Pixmap,
    points: &[DVec2],
    color: Color,
    width: f32,
    transform: Transform,
) {
    let Some(path) = polyline_path(points) else {
        return;
    };
    let mut paint = Paint::default();
    paint.set_color(color);
    paint.anti_alias = true;
    let stroke = Stroke {
        width,
        line_cap: LineCap::Round,
        line_join: LineJoin::Round,
        ..Stroke::default()
    };
    pixmap.stroke_path(&path, &paint, &stroke, transform, None);
}

fn polyline_path(points: &[DVec2]) -> Option<tiny_skia::Path> {
    let mut pb = PathBuilder::new();
    let first = points.first()?;
    pb.move_to(first.x as f32, first.y as f32);
    for p in &points[1..] {
        pb.line_to(p.x as f32, p.y as f32);
    }
    pb.finish()
}

/// The boundary pixels of a canvas mask as faint dots in the source frame.
fn draw_mask_outline(pixmap: &mut Pixmap, drawing: &Drawing, mask: &[bool], view: Transform) {
    let w = drawing.canvas.width as usize;
    let h = mask.len() / w.max(1);
    let mut paint = Paint::default();
    paint.set_color(Color::from_rgba8(90, 150, 230, 110));
    let side = drawing.source.scale as f32;
    let at = |x: usize, y: usize| mask[y * w + x];
    for y in 0..h {
        for x in 0..w {
            let edge = at(x, y)
                && (x == 0
                    || y == 0
                    || x + 1 == w
                    || y + 1 == h
                    || !at(x - 1, y)
                    || !at(x + 1, y)
                    || !at(x, y - 1)
                    || !at(x, y + 1));
            if !edge {
                continue;
            }
            let p = drawing.source.to_source(DVec2::new(x as f64, y as f64));
            if let Some(r) = tiny_skia::Rect::from_xywh(p.x as f32, p.y as f32, side, side) {
                pixmap.fill_rect(r, &paint, view, None);
            }
        }
    }
}

fn draw_control_points(pixmap: &mut Pixmap, drawing: &Drawing, view: Transform, zoom: f32) {
    let pts: Vec<DVec2> = drawing
        .curve
        .points()
        .iter()
        .map(|&p| drawing.source.to_source(p))
        .collect();
    let grey = Color::from_rgba8(150, 150, 150, 255);
    stroke_polyline(pixmap, &pts, grey, 0.6 / zoom, view);
    let mut paint = Paint::default();
    paint.set_color(Color::from_rgba8(220, 40, 40, 255));
    paint.anti_alias = true;
    for (p, &w) in pts.iter().zip(drawing.curve.weights()) {
        let r = (2.5 * w.sqrt().max(0.2)) as f32 / zoom;
        if let Some(dot) = PathBuilder::from_circle(p.x as f32, p.y as f32, r) {
            pixmap.fill_path(&dot, &paint, FillRule::Winding, view, None);
        }
    }
}

/// Colour at fraction `f ∈ [0, 1]` of the start-to-end gradient.
pub fn gradient_color(f: f32) -> Color {
    let x = f.clamp(0.0, 1.0) * (GRADIENT.len() - 1) as f32;
    let i = (x.floor() as usize).min(GRADIENT.len() - 2);
    let u = x - i as f32;
    let c: Vec<f32> = (0..3)
        .map(|k| GRADIENT[i][k] * (1.0 - u) + GRADIENT[i + 1][k] * u)
        .collect();
    Color::from_rgba(c[0], c[1], c[2], 1.0).expect("gradient colours are in range")
}

/// Converts an RGBA image to a premultiplied tiny-skia pixmap.
pub fn image_pixmap(image: &image::RgbaImage) -> Option<Pixmap> {
    let mut data = Vec::with_capacity(image.as_raw().len());
    for px in image.pixels() {
        let [r, g, b, a] = px.0;
        let pm = |c: u8| ((c as u16 * a as u16 + 127) / 255) as u8;
        data.extend([pm(r), pm(g), pm(b), a]);
    }
    Pixmap::from_vec(
        data,
        tiny_skia::IntSize::from_wh(image.width(), image.height())?,
    )
}

//! A PNG of the stitches in thread colour: each stitch a thread-wide line with a darker edge,
//! so satin reads as satin and running stitches show their length.

use tiny_skia::{Color, LineCap, Paint, PathBuilder, Pixmap, Stroke, Transform};

use super::{Command, Pattern, UNITS_PER_MM, palette};

/// Thread width on the preview, mm.
const THREAD_MM: f32 = 0.35;

/// Renders `pattern` at `px_per_mm`, with a margin, on fabric white.
pub fn render(pattern: &Pattern, px_per_mm: f32) -> Option<Pixmap> {
    let (min_x, min_y, max_x, max_y) = pattern.extents();
    if pattern.records.is_empty() {
        return None;
    }
    let margin = 5.0 * px_per_mm;
    let scale = px_per_mm / UNITS_PER_MM as f32;
    let w = ((max_x - min_x) as f32 * scale + 2.0 * margin).ceil() as u32;
    let h = ((max_y - min_y) as f32 * scale + 2.0 * margin).ceil() as u32;
    let mut pixmap = Pixmap::new(w.max(1), h.max(1))?;
    pixmap.fill(Color::from_rgba8(250, 248, 242, 255));
    let view = Transform::from_row(
        scale,
        0.0,
        0.0,
        scale,
        margin - min_x as f32 * scale,
        margin - min_y as f32 * scale,
    );
    let [r, g, b] = palette::rgb(pattern.threads.first().copied().unwrap_or(20));
    let shade = |k: f32| {
        Color::from_rgba8(
            (f32::from(r) * k) as u8,
            (f32::from(g) * k) as u8,
            (f32::from(b) * k) as u8,
            255,
        )
    };
    for (color, width) in [(shade(0.55), 1.6), (shade(1.0), 1.0)] {
        let mut pb = PathBuilder::new();
        for pair in pattern.records.windows(2) {
            if pair[1].command != Command::Stitch {
                continue;
            }
            pb.move_to(pair[0].x as f32, pair[0].y as f32);
            pb.line_to(pair[1].x as f32, pair[1].y as f32);
        }
        let Some(path) = pb.finish() else {
            return Some(pixmap);
        };
        let mut paint = Paint::default();
        paint.set_color(color);
        paint.anti_alias = true;
        let stroke = Stroke {
            width: THREAD_MM * width * UNITS_PER_MM as f32,
            line_cap: LineCap::Round,
            ..Stroke::default()
        };
        pixmap.stroke_path(&path, &paint, &stroke, view, None);
    }
    Some(pixmap)
}

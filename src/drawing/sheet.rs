//! Contact sheets: many drawings at a glance, each over its faded image with a caption, so a
//! reader can see whether the numbers of a benchmark match the pictures.

use std::path::Path;

use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use glam::DVec2;
use tiny_skia::{Color, Paint, Pixmap, PixmapPaint, Rect, Transform};

use super::DrawingError;
use super::preview::{image_pixmap, stroke_polyline};

/// One tile: a background image, lines drawn over it in its pixel frame, and a caption.
pub struct Tile {
    /// Drawn faded.
    pub background: image::RgbaImage,
    /// Drawn over the background at full strength (transparent where nothing is marked).
    pub marks: Option<image::RgbaImage>,
    /// Polylines in the background's pixels with their colours.
    pub lines: Vec<(Vec<DVec2>, Color)>,
    pub title: String,
    /// A second, smaller caption line.
    pub detail: String,
    /// Colours the title: green for a pass, red for a failure.
    pub pass: bool,
}

/// Height of the caption band, px.
const CAPTION: u32 = 40;

/// Lays tiles out in `columns` columns, each image scaled into a `tile` px square.
pub fn render(tiles: &[Tile], tile: u32, columns: u32) -> Pixmap {
    let columns = columns.max(1);
    let rows = (tiles.len() as u32).div_ceil(columns).max(1);
    let mut sheet =
        Pixmap::new(columns * tile, rows * (tile + CAPTION)).expect("sheet size is positive");
    sheet.fill(Color::WHITE);
    let font = FontRef::try_from_slice(crate::font::DEFAULT_FONT).expect("bundled font");
    for (k, t) in tiles.iter().enumerate() {
        let (x0, y0) = (
            (k as u32 % columns) * tile,
            (k as u32 / columns) * (tile + CAPTION),
        );
        let (w, h) = t.background.dimensions();
        let zoom = tile as f32 / w.max(h) as f32;
        // Each tile is drawn on its own pixmap, so no line strays into a neighbour.
        let mut own = Pixmap::new(tile, tile).expect("tile size is positive");
        own.fill(Color::WHITE);
        let view = Transform::from_scale(zoom, zoom);
        let layers = [(Some(&t.background), 0.35), (t.marks.as_ref(), 1.0)];
        for (layer, opacity) in layers {
            if let Some(px) = layer.and_then(image_pixmap) {
                let paint = PixmapPaint {
                    opacity,
                    quality: tiny_skia::FilterQuality::Bilinear,
                    ..PixmapPaint::default()
                };
                own.draw_pixmap(0, 0, px.as_ref(), &paint, view, None);
            }
        }
        for (line, colour) in &t.lines {
            stroke_polyline(&mut own, line, *colour, 1.6 / zoom, view);
        }
        sheet.draw_pixmap(
            x0 as i32,
            (y0 + CAPTION) as i32,
            own.as_ref(),
            &PixmapPaint::default(),
            Transform::identity(),
            None,
        );
        let title_colour = if t.pass { [20, 130, 40] } else { [200, 30, 30] };
        text(
            &mut sheet,
            &font,
            &t.title,
            x0 + 6,
            y0 + 19,
            18.0,
            title_colour,
        );
        text(
            &mut sheet,
            &font,
            &t.detail,
            x0 + 6,
            y0 + 35,
            12.0,
            [60, 60, 60],
        );
        // A thin frame between tiles.
        let mut paint = Paint::default();
        paint.set_color(Color::from_rgba8(200, 200, 200, 255));
        for r in [
            Rect::from_xywh(x0 as f32, y0 as f32, tile as f32, 1.0),
            Rect::from_xywh(x0 as f32, y0 as f32, 1.0, (tile + CAPTION) as f32),
        ]
        .into_iter()
        .flatten()
        {
            sheet.fill_rect(r, &paint, Transform::identity(), None);
        }
    }
    sheet
}

/// Renders and writes a sheet atomically.
pub fn write_png(tiles: &[Tile], tile: u32, columns: u32, path: &Path) -> Result<(), DrawingError> {
    let io = |source: std::io::Error| DrawingError::Io {
        path: path.to_path_buf(),
        source,
    };
    let png = render(tiles, tile, columns)
        .encode_png()
        .map_err(|e| io(std::io::Error::other(e)))?;
    crate::atomic::write(path, &png).map_err(io)
}

/// Draws one line of text with its baseline at `(x, y)`.
fn text(pixmap: &mut Pixmap, font: &FontRef, s: &str, x: u32, y: u32, size: f32, rgb: [u8; 3]) {
    let scale = PxScale::from(size);
    let scaled = font.as_scaled(scale);
    let mut caret = x as f32;
    let (w, h) = (pixmap.width() as i64, pixmap.height() as i64);
    for c in s.chars() {
        let id = font.glyph_id(c);
        let glyph = id.with_scale_and_position(scale, ab_glyph::point(caret, y as f32));
        caret += scaled.h_advance(id);
        let Some(outline) = font.outline_glyph(glyph) else {
            continue;
        };
        let b = outline.px_bounds();
        let data = pixmap.data_mut();
        outline.draw(|gx, gy, cov| {
            let (px, py) = (b.min.x as i64 + gx as i64, b.min.y as i64 + gy as i64);
            if px < 0 || py < 0 || px >= w || py >= h {
                return;
            }
            let i = 4 * (py * w + px) as usize;
            // Source-over onto an opaque background (premultiplied, alpha stays 255).
            for (k, &c) in rgb.iter().enumerate() {
                let dst = data[i + k] as f32;
                data[i + k] = (dst + (c as f32 - dst) * cov.clamp(0.0, 1.0)).round() as u8;
            }
        });
    }
}

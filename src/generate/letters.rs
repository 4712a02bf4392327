//! Letters (or any short text) rendered from a font: the target of the paper's calligraphy
//! mode.

use image::RgbaImage;

use crate::generate::target::TargetError;

/// Renders a letter (or any short text) from a TrueType/OpenType font as a black shape on a
/// transparent image, the target of the paper's calligraphy mode.
pub fn render_text(text: &str, font_bytes: &[u8]) -> Result<RgbaImage, TargetError> {
    use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
    let font = FontRef::try_from_slice(font_bytes)
        .map_err(|e| TargetError::Font(format!("not a usable font: {e}")))?;
    let scale = PxScale::from(400.0);
    let scaled = font.as_scaled(scale);
    let mut caret = 0.0f32;
    let mut outlines = Vec::new();
    for c in text.chars() {
        let id = font.glyph_id(c);
        if id.0 == 0 {
            return Err(TargetError::Font(format!(
                "the font has no glyph for {c:?}"
            )));
        }
        let glyph = id.with_scale_and_position(scale, ab_glyph::point(caret, scaled.ascent()));
        caret += scaled.h_advance(id);
        if let Some(o) = font.outline_glyph(glyph) {
            outlines.push(o);
        }
    }
    if outlines.is_empty() {
        return Err(TargetError::Font(format!("{text:?} has no visible glyphs")));
    }
    let pad = 40.0;
    let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for o in &outlines {
        let b = o.px_bounds();
        x0 = x0.min(b.min.x);
        y0 = y0.min(b.min.y);
        x1 = x1.max(b.max.x);
        y1 = y1.max(b.max.y);
    }
    let (w, h) = ((x1 - x0 + 2.0 * pad) as u32, (y1 - y0 + 2.0 * pad) as u32);
    let mut img = RgbaImage::new(w, h);
    for o in &outlines {
        let b = o.px_bounds();
        o.draw(|x, y, c| {
            let px = (b.min.x - x0 + pad) as u32 + x;
            let py = (b.min.y - y0 + pad) as u32 + y;
            if px < w && py < h {
                let a = img.get_pixel(px, py).0[3].max((c * 255.0).round() as u8);
                img.put_pixel(px, py, image::Rgba([0, 0, 0, a]));
            }
        });
    }
    Ok(img)
}

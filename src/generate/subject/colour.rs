//! Pixel colour arithmetic shared by the subject's finders: luminance, compositing on white,
//! channel distances. A leaf, so that the colour model and the saliency model need not
//! import the module that combines them.

/// Luminance of an RGBA pixel composited on white, in `[0, 1]`.
pub fn luminance([r, g, b, a]: [u8; 4]) -> f64 {
    let alpha = a as f64 / 255.0;
    let l = (0.2126 * r as f64 + 0.7152 * g as f64 + 0.0722 * b as f64) / 255.0;
    l * alpha + (1.0 - alpha)
}

/// An RGBA pixel composited on white, opaque.
pub fn over_white([r, g, b, a]: [u8; 4]) -> [u8; 4] {
    let over = |c: u8| ((c as u32 * a as u32 + 255 * (255 - a as u32)) / 255) as u8;
    [over(r), over(g), over(b), 255]
}

/// An RGBA pixel's colour channels as numbers (alpha dropped).
pub fn rgb(p: [u8; 4]) -> [f64; 3] {
    [p[0] as f64, p[1] as f64, p[2] as f64]
}

/// Euclidean distance between two colours (0–255 channels).
pub fn colour_distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

//! Binary and grey image operations shared by the subject, edge and grading code: connected
//! components, thinning to centre lines, dilation, distance transforms and Canny on [`Field`]s.
//! Binary images are `Vec<bool>`, row-major, `width` wide.

use image::{GrayImage, Luma};

use crate::generate::field::Field;

/// A binary image as an 8-bit one (255 where set), for imageproc.
pub fn to_gray(on: &[bool], width: usize) -> GrayImage {
    let height = on.len() / width.max(1);
    GrayImage::from_fn(width as u32, height as u32, |x, y| {
        Luma([if on[y as usize * width + x as usize] {
            255
        } else {
            0
        }])
    })
}

/// How many pixels are set.
pub fn count(on: &[bool]) -> usize {
    on.iter().filter(|&&v| v).count()
}

/// The set pixels of an 8-bit image (any non-zero value).
pub fn from_gray(image: &GrayImage) -> Vec<bool> {
    image.pixels().map(|p| p.0[0] > 0).collect()
}

/// The 4-connected neighbours of pixel `i` in a `width` × `height` image.
pub fn neighbours4(i: usize, width: usize, height: usize) -> impl Iterator<Item = usize> {
    let (x, y) = (i % width, i / width);
    [
        (x > 0).then(|| i - 1),
        (x + 1 < width).then(|| i + 1),
        (y > 0).then(|| i - width),
        (y + 1 < height).then(|| i + width),
    ]
    .into_iter()
    .flatten()
}

/// `on` with its holes set: every unset region that no 4-connected path of unset pixels
/// joins to the image border.
pub fn fill_holes(on: &[bool], width: usize) -> Vec<bool> {
    let height = on.len() / width.max(1);
    let mut outside = vec![false; on.len()];
    let mut stack: Vec<usize> = (0..on.len())
        .filter(|&i| {
            let (x, y) = (i % width, i / width);
            x == 0 || y == 0 || x + 1 == width || y + 1 == height
        })
        .collect();
    while let Some(i) = stack.pop() {
        if outside[i] || on[i] {
            continue;
        }
        outside[i] = true;
        stack.extend(neighbours4(i, width, height));
    }
    outside.into_iter().map(|o| !o).collect()
}

/// The length of the boundary of `on` (beyond the image counts as unset): its pixels' edges
/// to unset pixels, each π/4 long — a staircase's length along the curve it steps round.
pub fn crack_length(on: &[bool], width: usize) -> f64 {
    let height = on.len() / width.max(1);
    let cracks: usize = (0..on.len())
        .filter(|&i| on[i])
        .map(|i| 4 - neighbours4(i, width, height).filter(|&j| on[j]).count())
        .sum();
    cracks as f64 * std::f64::consts::FRAC_PI_4
}

/// Dilation by a disc of radius `r` px.
pub fn dilate(on: &[bool], width: usize, r: u8) -> Vec<bool> {
    from_gray(&imageproc::morphology::dilate(
        &to_gray(on, width),
        imageproc::distance_transform::Norm::L2,
        r,
    ))
}

/// The pixels of `subject` that an opening by a disc of radius `r` removes: parts narrower
/// than `2 r` and the tips of sharper corners.
pub fn narrower_than(subject: &[bool], width: usize, r: u8) -> Vec<bool> {
    let outside: Vec<bool> = subject.iter().map(|&s| !s).collect();
    let eroded: Vec<bool> = dilate(&outside, width, r).iter().map(|&o| !o).collect();
    let opened = dilate(&eroded, width, r);
    subject
        .iter()
        .zip(&opened)
        .map(|(&s, &o)| s && !o)
        .collect()
}

/// Exact Euclidean distance from every pixel to the nearest set pixel (a large value when
/// none is set).
pub fn distance_field(on: &[bool], width: usize) -> Field {
    let height = on.len() / width.max(1);
    let img = GrayImage::from_fn(width as u32, height as u32, |x, y| {
        Luma([u8::from(on[y as usize * width + x as usize])])
    });
    let sq = imageproc::distance_transform::euclidean_squared_distance_transform(&img);
    Field {
        width,
        height,
        data: sq.pixels().map(|p| p.0[0].sqrt()).collect(),
    }
}

/// A field of 0–1 values as an 8-bit image.
pub fn field_to_gray(f: &Field) -> GrayImage {
    GrayImage::from_fn(f.width as u32, f.height as u32, |x, y| {
        Luma([(f.at(x as usize, y as usize) * 255.0)
            .round()
            .clamp(0.0, 255.0) as u8])
    })
}

/// Canny edges of a luminance field at scale `sigma`, thresholds on the Sobel magnitude of
/// 0–255 values.
pub fn canny(gray: &Field, sigma: f64, low: f32, high: f32) -> Vec<bool> {
    canny_of_pre_blurred(&canny_pre_blur(gray, sigma), low, high)
}

/// The field to give imageproc's Canny for an effective scale `sigma`: Canny blurs by
/// σ = 1.4 itself, so the field is pre-blurred by the rest, √(σ² − 1.4²).
pub fn canny_pre_blur(gray: &Field, sigma: f64) -> Field {
    gray.blur((sigma * sigma - 1.96).max(0.0).sqrt())
}

/// Canny edges of a field already pre-blurred by [`canny_pre_blur`].
pub fn canny_of_pre_blurred(pre: &Field, low: f32, high: f32) -> Vec<bool> {
    from_gray(&imageproc::edges::canny(
        &field_to_gray(pre),
        low,
        high.max(low),
    ))
}

/// The 8-connected components of the set pixels of `on` (row-major, `width` wide): a label
/// per pixel (0 where unset) and each label's pixel count.
pub fn components(on: &[bool], width: usize) -> (Vec<u32>, std::collections::HashMap<u32, usize>) {
    use imageproc::region_labelling::{Connectivity, connected_components};
    let img = GrayImage::from_fn(width as u32, (on.len() / width) as u32, |x, y| {
        Luma([u8::from(on[y as usize * width + x as usize])])
    });
    let labels = connected_components(&img, Connectivity::Eight, Luma([0u8])).into_raw();
    let sizes = count_by_label(&labels, |_| true);
    (labels, sizes)
}

/// How many pixels of each component (`labels` from [`components`]) satisfy `on`.
pub fn count_by_label(
    labels: &[u32],
    on: impl Fn(usize) -> bool,
) -> std::collections::HashMap<u32, usize> {
    let mut counts = std::collections::HashMap::new();
    for (i, &l) in labels.iter().enumerate() {
        if l > 0 && on(i) {
            *counts.entry(l).or_insert(0) += 1;
        }
    }
    counts
}

/// Zhang–Suen thinning of a binary image `width` wide to 1-px centre lines (a blob's
/// skeleton): two alternating sub-passes peel boundary pixels whose removal keeps the shape
/// connected.
pub fn thin(on: &[bool], width: usize) -> Vec<bool> {
    let (n, height) = (width, on.len() / width.max(1));
    let mut img = on.to_vec();
    for (i, v) in img.iter_mut().enumerate() {
        let (x, y) = (i % n, i / n);
        if x == 0 || y == 0 || x == n - 1 || y == height - 1 {
            *v = false;
        }
    }
    loop {
        let mut changed = false;
        for pass in 0..2 {
            let mut remove = Vec::new();
            for y in 1..height.saturating_sub(1) {
                for x in 1..n - 1 {
                    let i = y * n + x;
                    if !img[i] {
                        continue;
                    }
                    // Neighbours clockwise from north: P2 … P9.
                    let p = [
                        img[i - n],
                        img[i - n + 1],
                        img[i + 1],
                        img[i + n + 1],
                        img[i + n],
                        img[i + n - 1],
                        img[i - 1],
                        img[i - n - 1],
                    ];
                    let count = p.iter().filter(|&&v| v).count();
                    let transitions = (0..8).filter(|&k| !p[k] && p[(k + 1) % 8]).count();
                    let (a, b) = if pass == 0 {
                        (p[0] && p[2] && p[4], p[2] && p[4] && p[6])
                    } else {
                        (p[0] && p[2] && p[6], p[0] && p[4] && p[6])
                    };
                    if (2..=6).contains(&count) && transitions == 1 && !a && !b {
                        remove.push(i);
                    }
                }
            }
            changed |= !remove.is_empty();
            for i in remove {
                img[i] = false;
            }
        }
        if !changed {
            return img;
        }
    }
}

/// Sobel gradient magnitude (on a 0–255 scale) of `f` at every pixel (0 on the border).
pub fn sobel(f: &Field) -> Vec<f64> {
    let n = f.width;
    let v = |x: usize, y: usize| f.at(x, y) * 255.0;
    let mut out = vec![0.0; f.data.len()];
    for y in 1..f.height - 1 {
        for x in 1..n - 1 {
            let gx = v(x + 1, y - 1) + 2.0 * v(x + 1, y) + v(x + 1, y + 1)
                - v(x - 1, y - 1)
                - 2.0 * v(x - 1, y)
                - v(x - 1, y + 1);
            let gy = v(x - 1, y + 1) + 2.0 * v(x, y + 1) + v(x + 1, y + 1)
                - v(x - 1, y - 1)
                - 2.0 * v(x, y - 1)
                - v(x + 1, y - 1);
            out[y * n + x] = gx.hypot(gy);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_leaves_centre_lines_that_keep_the_shape_connected() {
        let n = 64;
        // A bar 7 px thick and 40 long thins to one line of about its length, on its axis.
        let bar: Vec<bool> = (0..n * n)
            .map(|i| (10..50).contains(&(i % n)) && (20..27).contains(&(i / n)))
            .collect();
        let line = thin(&bar, n);
        let k = count(&line);
        assert!((30..=42).contains(&k), "{k} pixels");
        assert!(
            (0..n * n)
                .filter(|&i| line[i])
                .all(|i| (22..=24).contains(&(i / n)))
        );
        // A ring stays a ring: one piece, with its hole.
        let ring: Vec<bool> = (0..n * n)
            .map(|i| {
                let (x, y) = ((i % n) as f64 - 32.0, (i / n) as f64 - 32.0);
                (12.0..18.0).contains(&x.hypot(y))
            })
            .collect();
        let thinned = thin(&ring, n);
        let (_, pieces) = components(&thinned, n);
        assert_eq!(pieces.len(), 1);
        assert!(!thinned[32 * n + 32], "the hole filled in");
        let k = count(&thinned);
        let circumference = 2.0 * std::f64::consts::PI * 15.0;
        assert!((k as f64) > 0.6 * circumference && (k as f64) < 1.2 * circumference);
    }
}

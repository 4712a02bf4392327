//! The uniform cubic B-spline basis in closed form.
//!
//! On a uniform knot vector every span sees the same four basis polynomials of the local
//! parameter `u ∈ [0, 1]`, so no dense `n × samples` basis matrix is ever built: a sample is a
//! span index and four numbers.

/// Number of control points that influence one span of a cubic B-spline.
pub const ORDER: usize = 4;

/// The four non-zero basis values at local parameter `u` (they sum to one).
#[inline]
pub fn values(u: f64) -> [f64; ORDER] {
    let u2 = u * u;
    let u3 = u2 * u;
    let v = 1.0 - u;
    [
        v * v * v / 6.0,
        (3.0 * u3 - 6.0 * u2 + 4.0) / 6.0,
        (-3.0 * u3 + 3.0 * u2 + 3.0 * u + 1.0) / 6.0,
        u3 / 6.0,
    ]
}

/// First derivatives of [`values`] with respect to `u` (they sum to zero).
#[inline]
pub fn first_derivatives(u: f64) -> [f64; ORDER] {
    let v = 1.0 - u;
    [
        -v * v / 2.0,
        (3.0 * u * u - 4.0 * u) / 2.0,
        (-3.0 * u * u + 2.0 * u + 1.0) / 2.0,
        u * u / 2.0,
    ]
}

/// Second derivatives of [`values`] with respect to `u` (they sum to zero).
#[inline]
pub fn second_derivatives(u: f64) -> [f64; ORDER] {
    [1.0 - u, 3.0 * u - 2.0, 1.0 - 3.0 * u, u]
}

/// Maps a global parameter `t ∈ [0, 1]` of a curve with `n ≥ 4` control points to its span
/// (the index of the first of the four active control points) and the local parameter `u`.
///
/// The curve is defined on `[t_3, t_n]` of the knot vector `linspace(0, 1, n + 4)`; that interval
/// is rescaled to `[0, 1]` here, so each of the `n − 3` spans covers `1 / (n − 3)` of `t`.
/// `t = 1` belongs to the last span with `u = 1`.
#[inline]
pub fn locate(t: f64, n: usize) -> (usize, f64) {
    let spans = n - 3;
    let x = t.clamp(0.0, 1.0) * spans as f64;
    let span = (x.floor() as usize).min(spans - 1);
    (span, x - span as f64)
}

/// How much `d/dt` scales `d/du` for a curve with `n` control points.
#[inline]
pub fn dt_scale(n: usize) -> f64 {
    (n - 3) as f64
}

//! The loss terms on curve samples, each returning its value and adding `weight · ∂L/∂c_i` to a
//! gradient buffer. Samples are in canvas pixels; segment `i` joins samples `i` and `i + 1`.

use glam::DVec2;

use crate::generate::field::Field;
use crate::generate::grid::PointGrid;
use crate::geom::Turn;

/// Curve length `Σ ‖c_{i+1} − c_i‖` (the paper's shortening term).
pub fn length(samples: &[DVec2], weight: f64, grad: &mut [DVec2]) -> f64 {
    let mut total = 0.0;
    for i in 0..samples.len().saturating_sub(1) {
        let e = samples[i + 1] - samples[i];
        let l = e.length();
        total += l;
        if l > 1e-12 {
            let t = e / l;
            grad[i + 1] += weight * t;
            grad[i] -= weight * t;
        }
    }
    total
}

/// Bending energy `∫κ² ds`, discretized at each interior sample `i` as
/// `‖t_i − t_{i−1}‖² / m_i`, with `t` the unit directions of the segments on either side and
/// `m_i` half their summed length (‖Δt‖² = 2 − 2 cos θ ≈ θ², and θ/m ≈ κ). Smooth everywhere,
/// so its gradient is exact; samples closer than 1e-9 px contribute nothing.
pub fn bending(samples: &[DVec2], weight: f64, grad: &mut [DVec2]) -> f64 {
    let mut total = 0.0;
    for i in 1..samples.len().saturating_sub(1) {
        let Some(turn) = Turn::at(samples[i - 1], samples[i], samples[i + 1]) else {
            continue;
        };
        let Turn { t0, t1, l0, l1, m } = turn;
        let dt = turn.dt();
        let k = dt.length_squared() / m;
        total += k;
        // ∂K/∂e1 = (2/m)(I − t1 t1ᵀ)(t1 − t0)/l1 − K/(2m) t1, and the same for e0 with the
        // sign of Δt reversed.
        let g1 = 2.0 / m * project(t1, dt) / l1 - 0.5 * k / m * t1;
        let g0 = -2.0 / m * project(t0, dt) / l0 - 0.5 * k / m * t0;
        add_turn_gradient(grad, i, weight, g0, g1);
    }
    total
}

/// `v` without its component along the unit vector `t`: `(I − t tᵀ) v`.
fn project(t: DVec2, v: DVec2) -> DVec2 {
    v - t * t.dot(v)
}

/// Adds `weight ·` the gradient of a term of the turn at sample `i`, given its gradients
/// `g0`, `g1` with respect to the segments `e0 = s_i − s_{i−1}` and `e1 = s_{i+1} − s_i`.
fn add_turn_gradient(grad: &mut [DVec2], i: usize, weight: f64, g0: DVec2, g1: DVec2) {
    grad[i + 1] += weight * g1;
    grad[i] += weight * (g0 - g1);
    grad[i - 1] -= weight * g0;
}

/// Curvature beyond a limit: `Σ m_i · max(0, κ_i − κ_max)²`, with the discrete curvature
/// `κ_i = ‖t_i − t_{i−1}‖ / m_i` at each interior sample (`t` the unit directions of the segments
/// on either side, `m_i` half their summed length). Zero wherever the curve bends less than
/// `κ_max`, so it only acts where a machine could not follow; its gradient is exact wherever
/// the curvature is not exactly at the limit.
pub fn curvature_limit(samples: &[DVec2], kappa_max: f64, weight: f64, grad: &mut [DVec2]) -> f64 {
    let mut total = 0.0;
    for i in 1..samples.len().saturating_sub(1) {
        let Some(turn) = Turn::at(samples[i - 1], samples[i], samples[i + 1]) else {
            continue;
        };
        let Turn { t0, t1, l0, l1, m } = turn;
        let dt = turn.dt();
        let q = dt.length();
        let kappa = q / m;
        let h = kappa - kappa_max;
        if h <= 0.0 || q < 1e-12 {
            continue;
        }
        total += m * h * h;
        // ∂κ/∂e1 = (I − t1 t1ᵀ)Δt / (q l1 m) − κ/(2m) t1 (and for e0 with Δt reversed);
        // ∂(m h²)/∂e = h² ∂m/∂e + 2 m h ∂κ/∂e, with ∂m/∂e = t/2.
        let dk1 = project(t1, dt) / (q * l1 * m) - 0.5 * kappa / m * t1;
        let dk0 = -project(t0, dt) / (q * l0 * m) - 0.5 * kappa / m * t0;
        let g1 = 0.5 * h * h * t1 + 2.0 * m * h * dk1;
        let g0 = 0.5 * h * h * t0 + 2.0 * m * h * dk0;
        add_turn_gradient(grad, i, weight, g0, g1);
    }
    total
}

/// Attraction to edges: the line integral `Σ ℓ_i · DT(m_i)` of the edge map's distance
/// transform at segment midpoints `m_i` with lengths `ℓ_i`.
pub fn attraction(samples: &[DVec2], dt: &Field, weight: f64, grad: &mut [DVec2]) -> f64 {
    let mut total = 0.0;
    for i in 0..samples.len().saturating_sub(1) {
        let e = samples[i + 1] - samples[i];
        let l = e.length();
        let m = 0.5 * (samples[i] + samples[i + 1]);
        let (d, g) = dt.sample_grad(m);
        total += l * d;
        let t = if l > 1e-12 { e / l } else { DVec2::ZERO };
        grad[i + 1] += weight * (d * t + 0.5 * l * g);
        grad[i] += weight * (-d * t + 0.5 * l * g);
    }
    total
}

/// Coverage of edges: each target point `q_j` (weight `ω_j`) pulls its nearest sample,
/// `Σ ω_j (√(d_j² + 1) − 1)`, so the curve reaches every edge instead of collapsing onto one.
pub fn coverage(
    samples: &[DVec2],
    targets: &[(DVec2, f64)],
    weight: f64,
    grad: &mut [DVec2],
) -> f64 {
    let grid = PointGrid::new(samples, 8.0);
    let mut total = 0.0;
    for &(q, w) in targets {
        if let Some((k, d2)) = grid.nearest(samples, q) {
            let s = (d2 + 1.0).sqrt();
            total += w * (s - 1.0);
            grad[k] += weight * w * (samples[k] - q) / s;
        }
    }
    total
}

/// The repulsion kernel's shape parameter ε of the reference code.
pub const REPULSION_EPS: f64 = 0.1;

/// `f(r) = 1/(r² + ε²) + w r² − w(2 + ε²)` with `w = (1 + ε²)⁻²`, so `f(1) = f′(1) = 0`.
fn kernel(r: f64) -> (f64, f64) {
    let e2 = REPULSION_EPS * REPULSION_EPS;
    let w = 1.0 / ((1.0 + e2) * (1.0 + e2));
    let q = r * r + e2;
    (
        1.0 / q + w * r * r - w * (2.0 + e2),
        -2.0 * r / (q * q) + 2.0 * w * r,
    )
}

/// Repulsion across the curve (Tojo et al.'s wiregrad, as in the reference code): for each
/// segment `a` and each segment `b` sharing no sample with it that crosses `a`'s normal line at
/// distance `h < d₀` from `a`'s midpoint, `E += ℓ_a f(|h|/d₀)`. Parts of the curve running
/// side by side push apart; crossings cost nothing once past.
///
/// The energy is the reference's; its gradient here is exact. With `u₀, u₁` the ends of `b`
/// relative to `m_a`, `e` the vector of `a` and `d_b` that of `b`:
/// `h = −ℓ_a · (u₀ × u₁) / (d_b · e)`, which differentiates in closed form (the reference code
/// drops the terms through `a`'s direction and length).
pub fn repulsion(samples: &[DVec2], d0: f64, weight: f64, grad: &mut [DVec2]) -> f64 {
    let segments = samples.len().saturating_sub(1);
    if segments < 3 {
        return 0.0;
    }
    let mids: Vec<DVec2> = (0..segments)
        .map(|i| 0.5 * (samples[i] + samples[i + 1]))
        .collect();
    let longest = (0..segments)
        .map(|i| samples[i].distance(samples[i + 1]))
        .fold(0.0, f64::max);
    let grid = PointGrid::new(&mids, d0.max(1.0));
    let mut total = 0.0;
    for a in 0..segments {
        let (xa, xa1) = (samples[a], samples[a + 1]);
        let e = xa1 - xa;
        let l = e.length();
        if l < 1e-12 {
            continue;
        }
        let t = e / l;
        let m = mids[a];
        grid.for_each_near(m, d0 + longest, |b| {
            if b + 1 >= a && b <= a + 1 {
                return; // shares a sample with a (or is a)
            }
            let (xb, xb1) = (samples[b], samples[b + 1]);
            let (u0, u1) = (xb - m, xb1 - m);
            let (s0, s1) = (u0.dot(t), u1.dot(t));
            if s0 * s1 >= 0.0 {
                return;
            }
            let db = xb1 - xb;
            let p = db.dot(e);
            let c = u0.perp_dot(u1);
            let h = -c * l / p;
            let r = h.abs() / d0;
            if r >= 1.0 {
                return;
            }
            let (f, df) = kernel(r);
            total += l * f;
            // dE = f dℓ + ℓ f′(r) sign(h)/d₀ dh, dh = −(ℓ dC + C dℓ)/P + C ℓ dP / P².
            let k = weight * l * df * h.signum() / d0;
            let dh_dc = -l / p;
            let dh_dl = -c / p;
            let dh_dp = c * l / (p * p);
            let dl = weight * f + k * dh_dl; // coefficient of dℓ
            // ℓ depends on x_a, x_{a+1}; C on all four (on x_a, x_{a+1} through m); P on all four.
            grad[a + 1] += dl * t + k * (dh_dc * 0.5 * db.perp() + dh_dp * db);
            grad[a] += -dl * t + k * (dh_dc * 0.5 * db.perp() - dh_dp * db);
            grad[b] += k * (dh_dc * -u1.perp() - dh_dp * e);
            grad[b + 1] += k * (dh_dc * u0.perp() + dh_dp * e);
        });
    }
    total
}

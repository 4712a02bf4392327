//! Gaussian mixture colour models (GrabCut's: five full-covariance components in RGB).
//!
//! Fitted by hard expectation–maximisation, as GrabCut does: components seeded by farthest
//! points (deterministic, no random restarts), then each pixel assigned to its likeliest
//! component and the components refitted, a few times.

/// Components per model (GrabCut's choice).
const COMPONENTS: usize = 5;
/// Refits after the seeding.
const ROUNDS: usize = 4;
/// Added to each covariance's diagonal (RGB units²): keeps a flat patch's model finite and
/// stands in for the camera's noise.
const REGULARISE: f64 = 16.0;

/// One Gaussian: its weight, mean, inverse covariance and the log of its normaliser.
#[derive(Debug, Clone)]
struct Component {
    log_weight: f64,
    mean: [f64; 3],
    inverse: [[f64; 3]; 3],
    log_norm: f64,
}

/// A colour model.
#[derive(Debug, Clone)]
pub struct Gmm {
    components: Vec<Component>,
}

impl Gmm {
    /// Fits a model to `colours` (RGB, 0–255); `None` when there are none.
    pub fn fit(colours: &[[f64; 3]]) -> Option<Gmm> {
        if colours.is_empty() {
            return None;
        }
        // Farthest-point seeds: the first colour, then repeatedly the colour farthest from
        // every seed so far.
        let mut means = vec![colours[0]];
        let mut nearest: Vec<f64> = colours.iter().map(|c| distance2(*c, colours[0])).collect();
        while means.len() < COMPONENTS {
            let (far, d) = argmax(nearest.iter().copied());
            if d <= 0.0 {
                break;
            }
            means.push(colours[far]);
            for (n, c) in nearest.iter_mut().zip(colours) {
                *n = n.min(distance2(*c, colours[far]));
            }
        }
        let mut assignment: Vec<usize> = colours
            .iter()
            .map(|c| {
                (0..means.len())
                    .min_by(|&a, &b| distance2(*c, means[a]).total_cmp(&distance2(*c, means[b])))
                    .unwrap_or(0)
            })
            .collect();
        let mut model = Gmm::from_assignment(colours, &assignment, means.len());
        for _ in 0..ROUNDS {
            assignment = colours.iter().map(|c| model.likeliest(*c)).collect();
            model = Gmm::from_assignment(colours, &assignment, means.len());
        }
        Some(model)
    }

    /// Mean and covariance of each assigned group (empty groups dropped).
    fn from_assignment(colours: &[[f64; 3]], assignment: &[usize], k: usize) -> Gmm {
        let mut count = vec![0.0f64; k];
        let mut sum = vec![[0.0f64; 3]; k];
        let mut outer = vec![[[0.0f64; 3]; 3]; k];
        for (c, &a) in colours.iter().zip(assignment) {
            count[a] += 1.0;
            for i in 0..3 {
                sum[a][i] += c[i];
                for j in 0..3 {
                    outer[a][i][j] += c[i] * c[j];
                }
            }
        }
        let total = colours.len() as f64;
        let components = (0..k)
            .filter(|&a| count[a] > 0.0)
            .map(|a| {
                let mean = sum[a].map(|s| s / count[a]);
                let mut cov = [[0.0; 3]; 3];
                for i in 0..3 {
                    for j in 0..3 {
                        cov[i][j] = outer[a][i][j] / count[a] - mean[i] * mean[j];
                    }
                    cov[i][i] += REGULARISE;
                }
                let (inverse, det) = invert(cov);
                Component {
                    log_weight: (count[a] / total).ln(),
                    mean,
                    inverse,
                    log_norm: -0.5 * (det.ln() + 3.0 * (2.0 * std::f64::consts::PI).ln()),
                }
            })
            .collect();
        Gmm { components }
    }

    /// Log density of each component (weight included) at `c`.
    fn component_logs(&self, c: [f64; 3]) -> impl Iterator<Item = f64> + '_ {
        self.components.iter().map(move |g| {
            let d = [c[0] - g.mean[0], c[1] - g.mean[1], c[2] - g.mean[2]];
            let mut q = 0.0;
            for i in 0..3 {
                for j in 0..3 {
                    q += d[i] * g.inverse[i][j] * d[j];
                }
            }
            g.log_weight + g.log_norm - 0.5 * q
        })
    }

    fn likeliest(&self, c: [f64; 3]) -> usize {
        argmax(self.component_logs(c)).0
    }

    /// Log density of the mixture at `c`.
    pub fn log_density(&self, c: [f64; 3]) -> f64 {
        // Log-sum-exp without a buffer: it runs per pixel for every cut.
        let mut logs = [0.0; COMPONENTS];
        let m = self.components.len();
        for (slot, l) in logs.iter_mut().zip(self.component_logs(c)) {
            *slot = l;
        }
        let top = argmax(logs[..m].iter().copied()).1;
        top + logs[..m].iter().map(|l| (l - top).exp()).sum::<f64>().ln()
    }
}

/// The index and value of the largest of `values` (the first of equals; (0, −∞) for none).
fn argmax(values: impl Iterator<Item = f64>) -> (usize, f64) {
    values
        .enumerate()
        .fold((0, f64::NEG_INFINITY), |best, (i, v)| {
            if v > best.1 { (i, v) } else { best }
        })
}

fn distance2(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum()
}

/// Inverse and determinant of a symmetric positive-definite 3 × 3 matrix.
fn invert(m: [[f64; 3]; 3]) -> ([[f64; 3]; 3], f64) {
    let cof =
        |r0: usize, r1: usize, c0: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    let adj = [
        [cof(1, 2, 1, 2), -cof(0, 2, 1, 2), cof(0, 1, 1, 2)],
        [-cof(1, 2, 0, 2), cof(0, 2, 0, 2), -cof(0, 1, 0, 2)],
        [cof(1, 2, 0, 1), -cof(0, 2, 0, 1), cof(0, 1, 0, 1)],
    ];
    let det = m[0][0] * adj[0][0] + m[0][1] * adj[1][0] + m[0][2] * adj[2][0];
    (adj.map(|row| row.map(|v| v / det)), det)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mixture_tells_its_colours_from_others() {
        let mut rng = crate::generate::rng::Rng::new(4);
        let mut jitter = |c: [f64; 3]| c.map(|v| v + 10.0 * (rng.uniform() - 0.5));
        let reds: Vec<[f64; 3]> = (0..300).map(|_| jitter([200.0, 30.0, 30.0])).collect();
        let blues: Vec<[f64; 3]> = (0..300).map(|_| jitter([30.0, 30.0, 200.0])).collect();
        let both: Vec<[f64; 3]> = reds.iter().chain(&blues).copied().collect();
        let model = Gmm::fit(&both).unwrap();
        let reds_only = Gmm::fit(&reds).unwrap();
        // Both colours are likely under the two-colour model, green is not.
        let green = [30.0, 200.0, 30.0];
        assert!(model.log_density([200.0, 30.0, 30.0]) > model.log_density(green) + 20.0);
        assert!(model.log_density([30.0, 30.0, 200.0]) > model.log_density(green) + 20.0);
        assert!(
            reds_only.log_density([200.0, 30.0, 30.0])
                > reds_only.log_density([30.0, 30.0, 200.0]) + 20.0
        );
        // Densities integrate to about one: a single tight cluster's peak is near its
        // Gaussian's (σ² ≈ 8.3 + 16 per channel).
        let peak = reds_only.log_density([200.0, 30.0, 30.0]);
        let expected = -1.5 * (2.0 * std::f64::consts::PI * (100.0 / 12.0 + REGULARISE)).ln();
        assert!((peak - expected).abs() < 1.5, "{peak} vs {expected}");
        assert!(Gmm::fit(&[]).is_none());
    }
}

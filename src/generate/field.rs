//! A scalar image on the canvas (distance transforms, tone, ink) with bilinear sampling, its
//! gradient, and the adjoint of sampling (splatting).

use glam::DVec2;

/// A `width × height` grid of values at pixel centres `(x + 0.5, y + 0.5)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f64>,
}

impl Field {
    pub fn new(width: usize, height: usize) -> Self {
        Field {
            width,
            height,
            data: vec![0.0; width * height],
        }
    }

    pub fn at(&self, x: usize, y: usize) -> f64 {
        self.data[y * self.width + x]
    }

    /// The four pixels and bilinear weights of position `p` (in pixels), clamped at the border.
    fn taps(&self, p: DVec2) -> ([usize; 4], [f64; 4], [DVec2; 4]) {
        let x = (p.x - 0.5).clamp(0.0, (self.width - 1) as f64);
        let y = (p.y - 0.5).clamp(0.0, (self.height - 1) as f64);
        let x0 = (x.floor() as usize).min(self.width.saturating_sub(2));
        let y0 = (y.floor() as usize).min(self.height.saturating_sub(2));
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let idx = [
            y0 * self.width + x0,
            y0 * self.width + x1,
            y1 * self.width + x0,
            y1 * self.width + x1,
        ];
        let w = [
            (1.0 - fx) * (1.0 - fy),
            fx * (1.0 - fy),
            (1.0 - fx) * fy,
            fx * fy,
        ];
        // Weight derivatives; zero along an axis where the position was clamped.
        let inside_x = p.x - 0.5 > 0.0 && p.x - 0.5 < (self.width - 1) as f64;
        let inside_y = p.y - 0.5 > 0.0 && p.y - 0.5 < (self.height - 1) as f64;
        let (sx, sy) = (f64::from(inside_x as u8), f64::from(inside_y as u8));
        let dw = [
            DVec2::new(-(1.0 - fy) * sx, -(1.0 - fx) * sy),
            DVec2::new((1.0 - fy) * sx, -fx * sy),
            DVec2::new(-fy * sx, (1.0 - fx) * sy),
            DVec2::new(fy * sx, fx * sy),
        ];
        (idx, w, dw)
    }

    /// Bilinear value at `p`.
    pub fn sample(&self, p: DVec2) -> f64 {
        let (idx, w, _) = self.taps(p);
        (0..4).map(|k| self.data[idx[k]] * w[k]).sum()
    }

    /// Bilinear value and its gradient at `p`.
    pub fn sample_grad(&self, p: DVec2) -> (f64, DVec2) {
        let (idx, w, dw) = self.taps(p);
        let mut v = 0.0;
        let mut g = DVec2::ZERO;
        for k in 0..4 {
            v += self.data[idx[k]] * w[k];
            g += self.data[idx[k]] * dw[k];
        }
        (v, g)
    }

    /// Adds `amount` at `p` with bilinear weights: the adjoint of [`Field::sample`].
    pub fn splat(&mut self, p: DVec2, amount: f64) {
        let (idx, w, _) = self.taps(p);
        for k in 0..4 {
            self.data[idx[k]] += amount * w[k];
        }
    }

    /// Gaussian blur with standard deviation `sigma` pixels (separable, zero outside). A
    /// symmetric kernel with zero padding makes the blur its own adjoint.
    pub fn blur(&self, sigma: f64) -> Field {
        if sigma <= 0.0 {
            return self.clone();
        }
        let radius = (3.0 * sigma).ceil() as isize;
        let kernel: Vec<f64> = (-radius..=radius)
            .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
            .collect();
        let norm: f64 = kernel.iter().sum();
        let kernel: Vec<f64> = kernel.iter().map(|k| k / norm).collect();
        let rows = self.convolve(&kernel, radius, 1, self.width);
        rows.convolve(&kernel, radius, self.width, self.height)
    }

    /// One pass of a 1-D kernel along rows (`step` 1, `extent` the width) or columns (`step`
    /// the width, `extent` the height), zero outside.
    fn convolve(&self, kernel: &[f64], radius: isize, step: usize, extent: usize) -> Field {
        let mut out = Field::new(self.width, self.height);
        for (i, o) in out.data.iter_mut().enumerate() {
            let along = (i / step % extent) as isize;
            let mut acc = 0.0;
            for (k, &kv) in kernel.iter().enumerate() {
                let j = along + k as isize - radius;
                if j >= 0 && j < extent as isize {
                    acc += kv * self.data[(i as isize + (j - along) * step as isize) as usize];
                }
            }
            *o = acc;
        }
        out
    }
}

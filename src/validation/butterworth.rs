//! A 2nd-order Butterworth low-pass (bilinear transform with pre-warping),
//! one channel, direct form II transposed. The plain baseline's filter.
use core::f64::consts::PI;

#[derive(Clone, Copy, Debug)]
pub struct Butterworth2 {
    b: [f64; 3],
    a: [f64; 2],
    z: [f64; 2],
    started: bool,
}

impl Butterworth2 {
    /// Cut-off `fc` (Hz) at the sample rate `fs` (Hz).
    pub fn new(fc: f64, fs: f64) -> Self {
        let k = (PI * fc / fs).tan();
        let q = core::f64::consts::FRAC_1_SQRT_2;
        let norm = 1.0 / (1.0 + k / q + k * k);
        let b0 = k * k * norm;
        Self {
            b: [b0, 2.0 * b0, b0],
            a: [2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm],
            z: [0.0; 2],
            started: false,
        }
    }

    /// Filter one sample. The first sample sets the filter at rest at that
    /// value, so that a constant input has no start transient.
    pub fn step(&mut self, x: f64) -> f64 {
        if !self.started {
            // At rest at x: y = x, z1 = x (b1 - a1) + z2, z2 = x (b2 - a2).
            self.z[1] = x * (self.b[2] - self.a[1]);
            self.z[0] = x * (self.b[1] - self.a[0]) + self.z[1];
            self.started = true;
        }
        let y = self.b[0] * x + self.z[0];
        self.z[0] = self.b[1] * x - self.a[0] * y + self.z[1];
        self.z[1] = self.b[2] * x - self.a[1] * y;
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_dc_gain_and_minus_3db_at_the_cutoff() {
        let mut f = Butterworth2::new(15.0, 1000.0);
        let mut y = 0.0;
        for _ in 0..2000 {
            y = f.step(1.0);
        }
        assert!((y - 1.0).abs() < 1e-12);
        let mut f = Butterworth2::new(15.0, 1000.0);
        let (mut peak, w) = (0.0f64, 2.0 * PI * 15.0);
        for k in 0..5000 {
            let y = f.step((w * k as f64 * 1e-3).sin());
            if k > 3000 {
                peak = peak.max(y.abs());
            }
        }
        assert!(
            (peak - core::f64::consts::FRAC_1_SQRT_2).abs() < 5e-3,
            "{peak}"
        );
    }
}

//! A 2nd-order low-pass section: the bilinear transform of
//! w_c^2 / (s^2 + (w_c / Q) s + w_c^2) with pre-warping, in direct form II
//! transposed. With Q = 1/sqrt(2) it is the 2nd-order Butterworth filter;
//! cascaded sections of other Q make higher orders. Offline users (the
//! validation's plain baseline, identification's zero-phase filter) share
//! this one copy.
use core::f64::consts::{FRAC_1_SQRT_2, PI};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    z: [f64; 2],
    started: bool,
}

impl Biquad {
    /// Cut-off `fc` (Hz) at the sample rate `fs` (Hz), quality factor `q`.
    pub fn lowpass(fc: f64, fs: f64, q: f64) -> Self {
        let k = libm::tan(PI * fc / fs);
        let norm = 1.0 / (1.0 + k / q + k * k);
        let b0 = k * k * norm;
        Self {
            b: [b0, 2.0 * b0, b0],
            a: [2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm],
            z: [0.0; 2],
            started: false,
        }
    }

    /// The 2nd-order Butterworth low-pass (Q = 1/sqrt(2)).
    pub fn butterworth(fc: f64, fs: f64) -> Self {
        Self::lowpass(fc, fs, FRAC_1_SQRT_2)
    }

    /// Forget the state: the next sample starts the filter again.
    pub fn reset(&mut self) {
        self.z = [0.0; 2];
        self.started = false;
    }

    /// Filter one sample. The first sample sets the filter at rest at that
    /// value, so that a constant input has no start transient.
    pub fn step(&mut self, x: f64) -> f64 {
        let ([b0, b1, b2], [a1, a2]) = (self.b, self.a);
        if !self.started {
            // At rest at x: y = x, z1 = x (b1 - a1) + z2, z2 = x (b2 - a2).
            self.z[1] = x * (b2 - a2);
            self.z[0] = x * (b1 - a1) + self.z[1];
            self.started = true;
        }
        let y = b0 * x + self.z[0];
        self.z[0] = b1 * x - a1 * y + self.z[1];
        self.z[1] = b2 * x - a2 * y;
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_dc_gain_no_start_transient_and_minus_3db_at_the_cutoff() {
        let mut f = Biquad::butterworth(15.0, 1000.0);
        for _ in 0..2000 {
            assert!((f.step(1.0) - 1.0).abs() < 1e-12);
        }
        let mut f = Biquad::butterworth(15.0, 1000.0);
        let (mut peak, w) = (0.0f64, 2.0 * PI * 15.0);
        for k in 0..5000 {
            let y = f.step(libm::sin(w * k as f64 * 1e-3));
            if k > 3000 {
                peak = peak.max(y.abs());
            }
        }
        assert!((peak - FRAC_1_SQRT_2).abs() < 5e-3, "{peak}");
    }

    #[test]
    fn reset_starts_again_at_rest() {
        let mut f = Biquad::butterworth(5.0, 1000.0);
        for _ in 0..100 {
            f.step(3.0);
        }
        f.reset();
        assert_eq!(f.step(-2.0), -2.0);
    }
}

//! Offline signal conditioning for identification: zero-phase low-pass
//! (a 4th-order Butterworth run forward and backward, so no delay between
//! channels) and central differences of the smoothed signals.
//!
//! The order matters: a second derivative multiplies white sensor noise by
//! (2 pi f)^4, which a 2nd-order filter's (fc / f)^4 only cancels, leaving
//! the noise of q'' growing with the whole band (7 rad/s^2 rms from the
//! potentiometers' 0.05 mm); the 4th order's (fc / f)^8 removes it.

use uhp_dyn::biquad::Biquad;

/// Zero-phase low-pass of `x` at `fc` (Hz) for sampling rate `fs` (Hz):
/// |H(f)|^2 = 1 / (1 + (f / fc)^8), no delay.
pub fn zero_phase(x: &[f64], fc: f64, fs: f64) -> Vec<f64> {
    // 4th-order Butterworth as two sections (Q = 1 / (2 cos(pi/8)), 1 / (2 cos(3 pi/8))).
    let mut sections =
        [0.541_196_100_146_197, 1.306_562_964_876_376].map(|q| Biquad::lowpass(fc, fs, q));
    let mut y = x.to_vec();
    for f in &mut sections {
        y.iter_mut().for_each(|v| *v = f.step(*v));
    }
    for f in &mut sections {
        f.reset();
        y.iter_mut().rev().for_each(|v| *v = f.step(*v));
    }
    y
}

/// First and second central differences with step h (the ends repeat
/// their neighbour; callers trim the ends anyway).
pub fn derivatives(x: &[f64], h: f64) -> (Vec<f64>, Vec<f64>) {
    let n = x.len();
    let mut d1 = vec![0.0; n];
    let mut d2 = vec![0.0; n];
    for k in 1..n.saturating_sub(1) {
        d1[k] = (x[k + 1] - x[k - 1]) / (2.0 * h);
        d2[k] = (x[k + 1] - 2.0 * x[k] + x[k - 1]) / (h * h);
    }
    if n >= 3 {
        d1[0] = d1[1];
        d2[0] = d2[1];
        d1[n - 1] = d1[n - 2];
        d2[n - 1] = d2[n - 2];
    }
    (d1, d2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn zero_phase_keeps_a_slow_sine_without_delay_and_removes_a_fast_one() {
        let fs = 1000.0;
        let x: Vec<f64> = (0..4000)
            .map(|k| {
                let t = k as f64 / fs;
                (2.0 * PI * 2.0 * t).sin() + 0.5 * (2.0 * PI * 200.0 * t).sin()
            })
            .collect();
        let y = zero_phase(&x, 15.0, fs);
        for (k, yk) in (500..3500).zip(&y[500..3500]) {
            let t = k as f64 / fs;
            let slow = (2.0 * PI * 2.0 * t).sin();
            assert!((yk - slow).abs() < 2e-3, "k {k}: {yk} vs {slow}");
        }
        let (d1, d2) = derivatives(&y, 1.0 / fs);
        let t = 1.0;
        let w = 2.0 * PI * 2.0;
        assert!((d1[1000] - w * (w * t).cos()).abs() < 0.05);
        assert!((d2[1000] + w * w * (w * t).sin()).abs() < 0.5);
        let big = (2.0 * PI * 200.0).powi(2) * 0.5;
        assert!(d2[500..3500].iter().all(|v| v.abs() < w * w + 1e-3 * big));
    }
}

//! The parameters' check on the force estimate (docs/model.md Sec. 8.5).
//!
//! The potentiometers and the motor torque (through Eq. 11 and the corrected
//! Eq. 12, the paper's test-2 virtual sensor) measure the same spring
//! elongations. On a robot that matches its parameters their difference
//! averages out within a second; with springs softer or stiffer than the
//! file it carries a part proportional to the elongation that does not.
//! A bias of the springs' model moves F_Tr and so F_Cn, and the pose alone
//! cannot tell it from the patient's force: this is the one check the force
//! estimate has. Its running mean over `window` seconds, per drum, above
//! `threshold` raises PARAMS_MISMATCH; beyond `deadband` it widens F_Cn's
//! error bar by the tension error it implies (k_s times the excess).
//! Fixed size, no allocation.

/// The check's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct DriftConfig {
    /// Time constant of the residual's running mean (s).
    pub window: f64,
    /// |running mean| above this raises PARAMS_MISMATCH (m).
    pub threshold: f64,
    /// |running mean| beyond this widens F_Cn's sigma (m).
    pub deadband: f64,
    /// The flag stays this long after the mean falls back (s).
    pub hold: f64,
}

impl Default for DriftConfig {
    fn default() -> Self {
        Self {
            window: 1.0,
            threshold: 4.5e-4,
            deadband: 2.0e-4,
            hold: 2.0,
        }
    }
}

impl DriftConfig {
    /// The first setting that is not finite and positive, or where the
    /// deadband exceeds the threshold.
    pub fn invalid(&self) -> Option<&'static str> {
        for (name, v) in [
            ("drift.window", self.window),
            ("drift.threshold", self.threshold),
            ("drift.deadband", self.deadband),
            ("drift.hold", self.hold),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Some(name);
            }
        }
        (self.deadband > self.threshold).then_some("drift.deadband")
    }
}

/// The check's state: the running mean per drum and the flag's hold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Drift {
    mean: [f64; 2],
    /// Time left on the flag (s).
    hold_left: f64,
}

/// What the check says at one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriftVerdict {
    pub mismatch: bool,
    /// The residual's running mean per drum (m).
    pub mean: [f64; 2],
    /// The spring-force error it implies (N), 0 within the deadband.
    pub force_sigma: f64,
}

impl Drift {
    pub const NEW: Self = Self {
        mean: [0.0; 2],
        hold_left: 0.0,
    };

    pub fn reset(&mut self) {
        *self = Self::NEW;
    }

    /// One sample's residual d_measured - d_from_torque per drum (None when
    /// either is missing or a cable is slack), k_s the springs' stiffness.
    pub fn step(
        &mut self,
        cfg: &DriftConfig,
        dt: f64,
        residual: Option<[f64; 2]>,
        k_s: f64,
    ) -> DriftVerdict {
        if let Some(r) = residual {
            let w = (dt / cfg.window).min(1.0);
            for (m, v) in self.mean.iter_mut().zip(r) {
                *m += (v - *m) * w;
            }
        }
        let worst = libm::fabs(self.mean[0]).max(libm::fabs(self.mean[1]));
        if worst > cfg.threshold {
            self.hold_left = cfg.hold;
        } else {
            self.hold_left = (self.hold_left - dt).max(0.0);
        }
        let excess = |m: f64| (libm::fabs(m) - cfg.deadband).max(0.0) * k_s;
        let (ea, eb) = (excess(self.mean[0]), excess(self.mean[1]));
        DriftVerdict {
            mismatch: self.hold_left > 0.0,
            mean: self.mean,
            force_sigma: libm::sqrt(ea * ea + eb * eb),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_steady_bias_is_flagged_and_noise_is_not() {
        let cfg = DriftConfig::default();
        let mut d = Drift::NEW;
        let mut s = 7u64;
        for _ in 0..5000 {
            let n = crate::test_uniform(&mut s, -3e-4, 3e-4);
            let v = d.step(&cfg, 1e-3, Some([n, -n]), 4000.0);
            assert!(!v.mismatch);
            assert_eq!(v.force_sigma, 0.0);
        }
        let mut first = None;
        for k in 0..5000 {
            let v = d.step(&cfg, 1e-3, Some([6e-4, 0.0]), 4000.0);
            if v.mismatch && first.is_none() {
                first = Some(k);
            }
        }
        // 1 - e^(-t/window) of 0.6 mm crosses 0.45 mm at t = window ln 4.
        let k = first.expect("flagged");
        assert!((1300..1500).contains(&k), "{k}");
        let v = d.step(&cfg, 1e-3, None, 4000.0);
        assert!((v.force_sigma - 4000.0 * 4e-4).abs() < 0.05, "{v:?}");
    }

    #[test]
    fn bad_settings_are_named() {
        let cfg = DriftConfig {
            deadband: 1e-3,
            ..Default::default()
        };
        assert_eq!(cfg.invalid(), Some("drift.deadband"));
        let cfg = DriftConfig {
            window: f64::NAN,
            ..Default::default()
        };
        assert_eq!(cfg.invalid(), Some("drift.window"));
    }
}

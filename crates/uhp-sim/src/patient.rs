//! Patient-force models of the simulator: a force the patient applies at
//! the handle on top of the spring-damper pull of [`crate::sim::HumanConfig`]
//! (docs/model.md Sec. 9). Each is a function of time only, so the estimator
//! can be measured against a known input: a multisine (frequency response),
//! a chirp, force steps (grasping and letting go) and band-limited random
//! force of a chosen band and rms (a patient whose force moves faster or
//! slower than the default one), and bursts of oscillation (clonus). Every
//! random part is drawn from `seed`.
use crate::rng::Rng;
use core::f64::consts::PI;
use nalgebra::Vector3;

/// Components of a multisine.
pub const MULTISINE_FORCE_COMPONENTS: usize = 16;
/// Sinusoids per axis of the band-limited random force.
pub const RANDOM_FORCE_COMPONENTS: usize = 48;

/// Which force the patient adds at the handle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum ForceKind {
    /// No added force (the default): only the pull, if enabled.
    #[default]
    None,
    /// `amplitude ⊙ sum_k a_k sin(2 pi f_k t + phi_k)` over `components`.
    Multisine,
    /// `amplitude ⊙ sin(phase(t))`, frequency swept linearly from
    /// `chirp_hz[0]` to `chirp_hz[1]` over `chirp_duration`, then held.
    Chirp,
    /// `amplitude` on for `step_on` s, off for `step_off` s, repeated, each
    /// edge a smoothstep of `step_rise` s (a patient grasping and letting go).
    Steps,
    /// Independent per axis: a random-phase multisine of
    /// [`RANDOM_FORCE_COMPONENTS`] sinusoids spread evenly (with jitter) over
    /// `band` (Hz), scaled so that each axis has `amplitude` as its rms (N).
    Random,
    /// Bursts of oscillation (clonus): `amplitude ⊙ envelope(t) sin(2 pi f_k
    /// t + phi_k)`, bursts of `step_on` s every `step_on + step_off` s from
    /// `step_delay`, the envelope a smoothstep of `step_rise` s at each end;
    /// burst k has its own frequency f_k drawn uniformly from `band` (Hz)
    /// and its own phase, both from `seed`.
    Bursts,
}

/// A patient-force model (`SimConfig::patient_force`; TOML
/// `[sim.patient_force]`, Python `patient_force={...}`).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct PatientForce {
    pub kind: ForceKind,
    /// Per axis x, y, z (N): the multisine's, chirp's and steps' amplitude,
    /// the random force's rms.
    pub amplitude: [f64; 3],
    /// Multisine components `[frequency (Hz), relative amplitude, phase
    /// (rad)]`; relative amplitude 0 leaves one unused.
    pub components: [[f64; 3]; MULTISINE_FORCE_COMPONENTS],
    /// Chirp start and end frequency (Hz).
    pub chirp_hz: [f64; 2],
    /// Chirp sweep time (s).
    pub chirp_duration: f64,
    /// Steps and bursts: time on, time off, edge time (s); the first edge at
    /// `step_delay`.
    pub step_on: f64,
    pub step_off: f64,
    pub step_rise: f64,
    pub step_delay: f64,
    /// Random force and bursts: frequency band (Hz), lower edge >= 0.
    pub band: [f64; 2],
    /// Seed of the random force's and the bursts' frequencies and phases.
    pub seed: u64,
}

impl Default for PatientForce {
    fn default() -> Self {
        Self {
            kind: ForceKind::None,
            amplitude: [0.0; 3],
            components: [[1.0, 0.0, 0.0]; MULTISINE_FORCE_COMPONENTS],
            chirp_hz: [0.1, 10.0],
            chirp_duration: 20.0,
            step_on: 1.0,
            step_off: 1.0,
            step_rise: 0.001,
            step_delay: 1.0,
            band: [0.0, 3.0],
            seed: 1,
        }
    }
}

/// Why a patient-force model was refused: the setting's name.
pub type PatientForceError = &'static str;

impl PatientForce {
    /// Check every setting the kind uses (finite, positive where it must be).
    pub fn validate(&self) -> Result<(), PatientForceError> {
        let fin = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !fin(&self.amplitude) {
            return Err("patient_force.amplitude");
        }
        match self.kind {
            ForceKind::None => {}
            ForceKind::Multisine => {
                for [f, a, ph] in self.components {
                    if !(f.is_finite() && f > 0.0 && a.is_finite() && ph.is_finite()) {
                        return Err("patient_force.components: frequency positive, amplitude and phase finite");
                    }
                }
            }
            ForceKind::Chirp => {
                let [f0, f1] = self.chirp_hz;
                if !(f0.is_finite() && f1.is_finite() && f0 > 0.0 && f1 > 0.0) {
                    return Err("patient_force.chirp_hz");
                }
                if !(self.chirp_duration.is_finite() && self.chirp_duration > 0.0) {
                    return Err("patient_force.chirp_duration");
                }
            }
            ForceKind::Steps | ForceKind::Bursts => {
                let pos = [self.step_on, self.step_off, self.step_rise];
                if !pos.iter().all(|v| v.is_finite() && *v > 0.0) {
                    return Err("patient_force.step_on, step_off, step_rise");
                }
                if !(self.step_rise <= self.step_on && self.step_rise <= self.step_off) {
                    return Err("patient_force.step_rise longer than step_on or step_off");
                }
                if !(self.step_delay.is_finite() && self.step_delay >= 0.0) {
                    return Err("patient_force.step_delay");
                }
                let [lo, hi] = self.band;
                if self.kind == ForceKind::Bursts
                    && !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi >= lo)
                {
                    return Err("patient_force.band");
                }
            }
            ForceKind::Random => {
                let [lo, hi] = self.band;
                if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && hi > lo) {
                    return Err("patient_force.band");
                }
                if self.amplitude.iter().any(|a| *a < 0.0) {
                    return Err("patient_force.amplitude (an rms) must be >= 0");
                }
            }
        }
        Ok(())
    }
}

/// A [`PatientForce`] ready to evaluate: the random draws made once.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PatientForceSignal {
    model: PatientForce,
    /// Random force per axis: (frequency Hz, phase) of each component.
    random: [[(f64, f64); RANDOM_FORCE_COMPONENTS]; 3],
}

impl PatientForceSignal {
    /// The model's signal; call [`PatientForce::validate`] first.
    pub fn new(model: PatientForce) -> Self {
        let mut random = [[(0.0, 0.0); RANDOM_FORCE_COMPONENTS]; 3];
        if model.kind == ForceKind::Random {
            let mut rng = Rng::new(model.seed);
            let [lo, hi] = model.band;
            let width = (hi - lo) / RANDOM_FORCE_COMPONENTS as f64;
            for axis in random.iter_mut() {
                for (k, c) in axis.iter_mut().enumerate() {
                    // One component per sub-band, anywhere in it: the
                    // spectrum is flat over the band on average.
                    let f = lo + width * (k as f64 + rng.uniform());
                    *c = (f, 2.0 * PI * rng.uniform());
                }
            }
        }
        Self { model, random }
    }

    pub fn model(&self) -> &PatientForce {
        &self.model
    }

    /// The added force at time t (N, world frame).
    pub fn force(&self, t: f64) -> Vector3<f64> {
        let m = &self.model;
        let a = Vector3::from(m.amplitude);
        match m.kind {
            ForceKind::None => Vector3::zeros(),
            ForceKind::Multisine => {
                let s: f64 = m
                    .components
                    .iter()
                    .filter(|c| c[1] != 0.0)
                    .map(|[f, w, ph]| w * libm::sin(2.0 * PI * f * t + ph))
                    .sum();
                a * s
            }
            ForceKind::Chirp => a * libm::sin(chirp_phase(m.chirp_hz, m.chirp_duration, t)),
            ForceKind::Steps => a * steps(m, t),
            ForceKind::Bursts => a * bursts(m, t),
            ForceKind::Random => {
                // rms of a sum of n unit sinusoids is sqrt(n / 2).
                let scale = libm::sqrt(2.0 / RANDOM_FORCE_COMPONENTS as f64);
                Vector3::from_fn(|i, _| {
                    if m.amplitude[i] == 0.0 {
                        return 0.0;
                    }
                    let s: f64 = self.random[i]
                        .iter()
                        .map(|(f, ph)| libm::sin(2.0 * PI * f * t + ph))
                        .sum();
                    m.amplitude[i] * scale * s
                })
            }
        }
    }
}

/// Phase of a linear chirp from f0 to f1 over `duration`, continuing at f1.
pub fn chirp_phase(hz: [f64; 2], duration: f64, t: f64) -> f64 {
    let [f0, f1] = hz;
    let k = (f1 - f0) / duration;
    if t <= duration {
        2.0 * PI * (f0 * t + 0.5 * k * t * t)
    } else {
        2.0 * PI * (f0 * duration + 0.5 * k * duration * duration + f1 * (t - duration))
    }
}

/// Which cycle of the on/off train t falls in, and the time into it; None
/// before the first edge.
fn train_cycle(m: &PatientForce, t: f64) -> Option<(f64, f64)> {
    let t = t - m.step_delay;
    if t < 0.0 {
        return None;
    }
    let period = m.step_on + m.step_off;
    let k = libm::floor(t / period);
    Some((k, t - k * period))
}

/// The step train's level in [0, 1] at time t.
fn steps(m: &PatientForce, t: f64) -> f64 {
    let Some((_, tau)) = train_cycle(m, t) else {
        return 0.0;
    };
    let edge = |x: f64| {
        let x = (x / m.step_rise).clamp(0.0, 1.0);
        x * x * (3.0 - 2.0 * x)
    };
    if tau < m.step_on {
        edge(tau)
    } else {
        1.0 - edge(tau - m.step_on)
    }
}

/// The bursts' unit signal at time t: burst k's smoothstep envelope times
/// its sinusoid, frequency and phase drawn from `seed` and k.
fn bursts(m: &PatientForce, t: f64) -> f64 {
    let Some((k, tau)) = train_cycle(m, t) else {
        return 0.0;
    };
    if tau >= m.step_on {
        return 0.0;
    }
    let edge = |x: f64| {
        let x = (x / m.step_rise).clamp(0.0, 1.0);
        x * x * (3.0 - 2.0 * x)
    };
    let envelope = edge(tau).min(edge(m.step_on - tau));
    let mut rng = Rng::new(m.seed ^ (k as u64).wrapping_mul(0xD1B5_4A32_D192_ED03));
    let [lo, hi] = m.band;
    let f = lo + (hi - lo) * rng.uniform();
    let phase = 2.0 * PI * rng.uniform();
    envelope * libm::sin(2.0 * PI * f * tau + phase)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rms(sig: &PatientForceSignal, axis: usize, seconds: f64) -> f64 {
        let n = (seconds * 1000.0) as usize;
        let s: f64 = (0..n)
            .map(|k| sig.force(k as f64 * 1e-3)[axis].powi(2))
            .sum();
        libm::sqrt(s / n as f64)
    }

    #[test]
    fn random_force_has_its_rms_and_band() {
        let m = PatientForce {
            kind: ForceKind::Random,
            amplitude: [10.0, 5.0, 0.0],
            band: [0.5, 3.0],
            seed: 7,
            ..Default::default()
        };
        m.validate().unwrap();
        let sig = PatientForceSignal::new(m);
        let (x, y) = (rms(&sig, 0, 200.0), rms(&sig, 1, 200.0));
        assert!((x / 10.0 - 1.0).abs() < 0.1, "x rms {x}");
        assert!((y / 5.0 - 1.0).abs() < 0.1, "y rms {y}");
        assert_eq!(sig.force(3.3)[2], 0.0);
        for axis in &sig.random {
            assert!(axis.iter().all(|(f, _)| (0.5..=3.0).contains(f)));
        }
        // Another seed, another force; the same seed, the same force.
        let other = PatientForceSignal::new(PatientForce { seed: 8, ..m });
        assert_ne!(other.force(1.234), sig.force(1.234));
        assert_eq!(PatientForceSignal::new(m).force(1.234), sig.force(1.234));
    }

    #[test]
    fn steps_rise_hold_and_fall() {
        let m = PatientForce {
            kind: ForceKind::Steps,
            amplitude: [10.0, 0.0, 0.0],
            step_on: 0.5,
            step_off: 0.3,
            step_rise: 0.01,
            step_delay: 1.0,
            ..Default::default()
        };
        m.validate().unwrap();
        let sig = PatientForceSignal::new(m);
        assert_eq!(sig.force(0.99)[0], 0.0);
        assert!((sig.force(1.005)[0] - 5.0).abs() < 1e-9);
        assert_eq!(sig.force(1.2)[0], 10.0);
        assert_eq!(sig.force(1.6)[0], 0.0);
        assert_eq!(sig.force(1.85)[0], 10.0);
    }

    #[test]
    fn bursts_oscillate_in_their_band_only_while_on() {
        let m = PatientForce {
            kind: ForceKind::Bursts,
            amplitude: [5.0, 0.0, 0.0],
            step_on: 1.0,
            step_off: 1.5,
            step_rise: 0.1,
            step_delay: 1.0,
            band: [5.0, 8.0],
            seed: 4,
            ..Default::default()
        };
        m.validate().unwrap();
        let sig = PatientForceSignal::new(m);
        assert_eq!(sig.force(0.5)[0], 0.0);
        assert_eq!(sig.force(2.3)[0], 0.0);
        // Inside a burst: zero crossings at 2 f per second, f in the band.
        for start in [1.0, 3.5, 6.0] {
            let (a, b) = (start + 0.2, start + 0.8);
            let n = 6000;
            let mut crossings = 0;
            let mut prev = sig.force(a)[0];
            let mut peak: f64 = 0.0;
            for i in 1..=n {
                let v = sig.force(a + (b - a) * i as f64 / n as f64)[0];
                if (v > 0.0) != (prev > 0.0) {
                    crossings += 1;
                }
                peak = peak.max(v.abs());
                prev = v;
            }
            let hz = crossings as f64 / 2.0 / (b - a);
            assert!((4.5..=8.5).contains(&hz), "burst at {start}: {hz} Hz");
            assert!(peak > 4.5 && peak <= 5.0 + 1e-12, "peak {peak}");
        }
        assert_eq!(
            PatientForce {
                band: [0.0, 8.0],
                ..m
            }
            .validate(),
            Err("patient_force.band")
        );
    }

    #[test]
    fn multisine_and_chirp_follow_their_formulas() {
        let mut m = PatientForce {
            kind: ForceKind::Multisine,
            amplitude: [2.0, 0.0, 1.0],
            ..Default::default()
        };
        m.components[0] = [1.5, 3.0, 0.2];
        m.components[5] = [7.0, 0.5, 0.0];
        m.validate().unwrap();
        let t = 0.37;
        let s = 3.0 * libm::sin(2.0 * PI * 1.5 * t + 0.2) + 0.5 * libm::sin(2.0 * PI * 7.0 * t);
        let f = PatientForceSignal::new(m).force(t);
        assert!((f[0] - 2.0 * s).abs() < 1e-12 && (f[2] - s).abs() < 1e-12);
        // The chirp's instantaneous frequency is f0 + (f1 - f0) t / T.
        let (hz, dur) = ([1.0, 5.0], 10.0);
        let h = 1e-6;
        for t in [0.5, 5.0, 9.0, 12.0] {
            let w = (chirp_phase(hz, dur, t + h) - chirp_phase(hz, dur, t - h)) / (2.0 * h);
            let want = 1.0 + 4.0 * t.min(dur) / dur;
            assert!((w / (2.0 * PI) - want).abs() < 1e-5, "t {t}");
        }
    }

    #[test]
    fn bad_settings_are_named() {
        let bad = [
            (
                PatientForce {
                    kind: ForceKind::Random,
                    band: [3.0, 1.0],
                    ..Default::default()
                },
                "patient_force.band",
            ),
            (
                PatientForce {
                    kind: ForceKind::Chirp,
                    chirp_duration: 0.0,
                    ..Default::default()
                },
                "patient_force.chirp_duration",
            ),
            (
                PatientForce {
                    amplitude: [f64::NAN, 0.0, 0.0],
                    ..Default::default()
                },
                "patient_force.amplitude",
            ),
        ];
        for (m, name) in bad {
            assert_eq!(m.validate(), Err(name));
        }
        let mut m = PatientForce {
            kind: ForceKind::Multisine,
            ..Default::default()
        };
        m.components[3][0] = 0.0;
        assert_eq!(
            m.validate(),
            Err("patient_force.components: frequency positive, amplitude and phase finite")
        );
    }
}

//! The patient classes the virtual force sensor is judged on, each in a
//! tuning and a held-out variant (other seeds, band edges, amplitudes, and
//! the patient's own stiffness and damping), so that constants chosen on one
//! set are reported on the other. Every class is the simulator's patient
//! (docs/model.md Sec. 9) holding the handle while the drums run their
//! default sinusoids; what the patient adds on top is the class.
use uhp_sim::patient::{ForceKind, PatientForce};
use uhp_sim::SimConfig;

/// What the patient does with the handle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Class {
    /// A slow pull toward a moving target (tens of N at 0.1-0.6 Hz).
    SlowPull,
    /// Band-limited random force from rest up to about 3 Hz.
    RandomLow,
    /// Band-limited random force in a band from about 0.3 to 2.5 Hz.
    RandomBand,
    /// Broadband random force up to about 10 Hz.
    Broadband,
    /// Grasping and letting go: force steps.
    Steps,
    /// Bursts of 5-8 Hz oscillation (clonus).
    Clonus,
    /// The handle held at rest: only the hand's reaction to the robot.
    HeldStill,
}

impl Class {
    pub const ALL: [Class; 7] = [
        Class::SlowPull,
        Class::RandomLow,
        Class::RandomBand,
        Class::Broadband,
        Class::Steps,
        Class::Clonus,
        Class::HeldStill,
    ];

    /// A short name (tables, figure labels, file names).
    pub fn name(self) -> &'static str {
        match self {
            Class::SlowPull => "slow pull",
            Class::RandomLow => "random 0-3 Hz",
            Class::RandomBand => "random 0.3-2.5 Hz",
            Class::Broadband => "broadband 0.3-9.7 Hz",
            Class::Steps => "force steps",
            Class::Clonus => "clonus bursts 5-8 Hz",
            Class::HeldStill => "handle held still",
        }
    }
}

/// One patient of a class: its class, what it is, and the simulator setup.
#[derive(Clone, Debug)]
pub struct ClassPatient {
    pub class: Class,
    pub label: String,
    pub sim: SimConfig,
}

/// The variant of a split: the patient's seed, impedance and the class's
/// band edges, amplitudes and timings.
struct Variant {
    seed: u64,
    stiffness: f64,
    damping: f64,
    pull_period: f64,
    random_low: [f64; 2],
    random_band: [f64; 2],
    broadband: [f64; 2],
    /// rms per axis of the random classes (N).
    random_rms: [f64; 2],
    broadband_rms: [f64; 2],
    /// Steps: amplitude x, y (N), on, off, edge (s).
    steps: ([f64; 2], f64, f64, f64),
    /// Bursts: band (Hz), peak x, y (N), on, off (s).
    clonus: ([f64; 2], [f64; 2], f64, f64),
}

const TUNING: Variant = Variant {
    seed: 101,
    stiffness: 600.0,
    damping: 15.0,
    pull_period: 7.0,
    random_low: [0.0, 3.0],
    random_band: [0.3, 2.5],
    broadband: [0.3, 9.7],
    random_rms: [17.68, 17.68],
    broadband_rms: [7.0, 7.0],
    steps: ([15.0, 5.0], 1.2, 0.8, 0.03),
    clonus: ([5.0, 8.0], [6.0, 3.0], 1.0, 1.5),
};

const HELD_OUT: Variant = Variant {
    seed: 202,
    stiffness: 800.0,
    damping: 20.0,
    pull_period: 5.0,
    random_low: [0.0, 2.7],
    random_band: [0.4, 2.2],
    broadband: [0.5, 9.0],
    random_rms: [14.0, 20.0],
    broadband_rms: [6.0, 8.0],
    steps: ([10.0, 12.0], 0.9, 1.4, 0.05),
    clonus: ([5.5, 7.5], [4.0, 5.0], 0.8, 1.2),
};

/// The patients of a split, one per class (and seed): `tuning` for the
/// set the constants are chosen on, otherwise the held-out set.
pub fn patients(tuning: bool) -> Vec<ClassPatient> {
    let (v, seeds): (&Variant, &[u64]) = if tuning {
        (&TUNING, &[TUNING.seed])
    } else {
        (&HELD_OUT, &[HELD_OUT.seed, HELD_OUT.seed + 1])
    };
    let mut out = Vec::new();
    for &seed in seeds {
        for class in Class::ALL {
            let (label, sim) = setup(v, class, seed);
            out.push(ClassPatient {
                class,
                label: format!("{label}, seed {seed}"),
                sim,
            });
        }
    }
    out
}

/// The patient's handle held by a hand of the variant's impedance, the
/// target still (no pull): what every class but the pull starts from.
fn held(v: &Variant, seed: u64) -> SimConfig {
    let mut c = SimConfig {
        seed,
        start_ramp: 1.0,
        ..Default::default()
    };
    c.human.enabled = true;
    c.human.stiffness = v.stiffness;
    c.human.damping = v.damping;
    c.human.amplitude = [0.0; 3];
    c.human.variation = 0.0;
    c
}

fn setup(v: &Variant, class: Class, seed: u64) -> (String, SimConfig) {
    let mut c = held(v, seed);
    let random = |band: [f64; 2], rms: [f64; 2]| PatientForce {
        kind: ForceKind::Random,
        amplitude: [rms[0], rms[1], 0.0],
        band,
        seed,
        ..Default::default()
    };
    let label = match class {
        Class::SlowPull => {
            let d = uhp_sim::HumanConfig::default();
            c.human.amplitude = d.amplitude;
            c.human.variation = d.variation;
            c.human.period = v.pull_period;
            format!("pull toward a target of period {} s", v.pull_period)
        }
        Class::RandomLow | Class::RandomBand | Class::Broadband => {
            let (band, rms) = match class {
                Class::RandomLow => (v.random_low, v.random_rms),
                Class::RandomBand => (v.random_band, v.random_rms),
                _ => (v.broadband, v.broadband_rms),
            };
            c.patient_force = random(band, rms);
            format!(
                "random {}-{} Hz, {} / {} N rms",
                band[0], band[1], rms[0], rms[1]
            )
        }
        Class::Steps => {
            let (a, on, off, rise) = v.steps;
            c.patient_force = PatientForce {
                kind: ForceKind::Steps,
                amplitude: [a[0], a[1], 0.0],
                step_on: on,
                step_off: off,
                step_rise: rise,
                step_delay: 1.5,
                ..Default::default()
            };
            format!(
                "steps of {} / {} N, {on} s on, {off} s off, {} ms edges",
                a[0],
                a[1],
                rise * 1e3
            )
        }
        Class::Clonus => {
            let (band, a, on, off) = v.clonus;
            c.patient_force = PatientForce {
                kind: ForceKind::Bursts,
                amplitude: [a[0], a[1], 0.0],
                band,
                step_on: on,
                step_off: off,
                step_rise: 0.1,
                step_delay: 1.5,
                seed,
                ..Default::default()
            };
            format!(
                "bursts at {}-{} Hz of {} / {} N, {on} s on, {off} s off",
                band[0], band[1], a[0], a[1]
            )
        }
        Class::HeldStill => "handle held at rest".to_string(),
    };
    let label = format!("{label} (hand {} N/m, {} N s/m)", v.stiffness, v.damping);
    (label, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_class_in_both_splits_and_the_splits_differ() {
        let (t, h) = (patients(true), patients(false));
        for class in Class::ALL {
            let tc: Vec<_> = t.iter().filter(|p| p.class == class).collect();
            let hc: Vec<_> = h.iter().filter(|p| p.class == class).collect();
            assert!(!tc.is_empty() && !hc.is_empty(), "{class:?}");
            for a in &tc {
                a.sim.patient_force.validate().unwrap();
                for b in &hc {
                    assert_ne!(a.sim.seed, b.sim.seed, "{class:?}");
                    assert_ne!(a.sim.human, b.sim.human, "{class:?}");
                }
            }
        }
    }
}

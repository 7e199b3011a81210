//! The six validation scenarios on the simulated robot (the paper's
//! tests, the sensors of docs/model.md Sec. 9), each a simulator setup plus the
//! parameters the simulated robot truly has and the CAN cycles it loses.
use uhp_kin::Params;
use uhp_sim::SimConfig;

/// Which metrics a scenario is judged on (the others are reported too).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Test {
    /// Paper test 1: x_Cn, no contact force.
    Kinematics,
    /// Paper test 2: dA, dB through the motor model, pantograph locked.
    Sea,
    /// Paper test 3: F_Tr from both paths, and the sensorless F_Cn.
    FullDynamics,
}

#[derive(Clone, Debug)]
pub struct Scenario {
    /// 1..=6, as numbered in docs/validation.md.
    pub id: usize,
    pub name: &'static str,
    pub test: Test,
    pub description: &'static str,
    /// Samples to simulate (1 kHz).
    pub samples: usize,
    pub sim: SimConfig,
    /// The simulated robot's own parameters (the estimators use Table 1).
    pub true_params: Params,
    /// Fraction of CAN cycles lost before the estimators.
    pub drop_fraction: f64,
    /// Seed of the loss pattern.
    pub drop_seed: u64,
}

/// The drums' strokes and the patient's pull fade in over this time from
/// rest, as a real test starts (the simulator's default is a step at t = 0).
pub const START_RAMP_S: f64 = 1.0;

/// Seconds at the start of each run left out of every metric: the filters
/// start from one sample with zero velocity, the simulated patient from rest.
pub const SETTLE_S: f64 = 1.0;

/// The edge scenario's drum amplitude (rad): with the patient it takes the
/// bar to about 14 deg of tilt (measured from the simulated truth).
pub const EDGE_DRUM_AMPLITUDE: f64 = 1.0;

/// The edge scenario patient target amplitude x, y, z (m).
pub const EDGE_PATIENT_AMPLITUDE: [f64; 3] = [0.17, 0.17, 0.01];

/// The parameters of a heavier, stiffer-running robot than the nominal one:
/// every mass and inertia +10 %, viscous and Coulomb friction +20 %.
pub fn mismatched(p: Params) -> Params {
    let mut t = p;
    t.m_e1 *= 1.1;
    t.m_e2 *= 1.1;
    t.m_e3 *= 1.1;
    t.m_et *= 1.1;
    for i in [&mut t.i_e1, &mut t.i_e2, &mut t.i_e3, &mut t.i_et] {
        i.x *= 1.1;
        i.y *= 1.1;
        i.z *= 1.1;
    }
    for j in 0..2 {
        t.f_c[j] *= 1.2;
        t.b_m[j] *= 1.2;
    }
    t
}

/// The six scenarios, `seconds` long each (20 s for the report).
pub fn all(seconds: f64) -> Vec<Scenario> {
    let samples = (seconds * 1000.0).round() as usize;
    let nominal = Params::default();
    let base = |seed: u64, human: bool| {
        let mut c = SimConfig {
            seed,
            start_ramp: START_RAMP_S,
            ..Default::default()
        };
        c.human.enabled = human;
        c
    };
    let mut edge = base(4, true);
    edge.motors.amplitude = [EDGE_DRUM_AMPLITUDE; 2];
    edge.human.amplitude = EDGE_PATIENT_AMPLITUDE;
    vec![
        Scenario {
            id: 1,
            name: "test 1: kinematics",
            test: Test::Kinematics,
            description: "motors sinusoid (5 s period, 0.5 rad, 90 deg apart), no contact force: \
                x_Cn from q_m, dA, dB; from the inclinometer; fused",
            samples,
            sim: base(1, false),
            true_params: nominal,
            drop_fraction: 0.0,
            drop_seed: 0,
        },
        Scenario {
            id: 2,
            name: "test 2: SEA dynamics",
            test: Test::Sea,
            description: "pantograph locked at x_Tr = 0, motors sinusoid: dA, dB predicted from \
                motor torque and motion through Eq. 11 vs the potentiometers",
            samples,
            sim: SimConfig {
                lock_pantograph: true,
                ..base(2, false)
            },
            true_params: nominal,
            drop_fraction: 0.0,
            drop_seed: 0,
        },
        Scenario {
            id: 3,
            name: "test 3: full dynamics",
            test: Test::FullDynamics,
            description: "motors sinusoid while the simulated patient pulls the handle: F_Tr from \
                the SEA model and from the pantograph model with the measured F_Cn, and the \
                sensorless F_Cn",
            samples,
            sim: base(3, true),
            true_params: nominal,
            drop_fraction: 0.0,
            drop_seed: 0,
        },
        Scenario {
            id: 4,
            name: "test 3 near the workspace edge",
            test: Test::FullDynamics,
            description: "as test 3 with larger drum strokes: the bar tilts up to about 14 deg, \
                where the lower cables come close to slack",
            samples,
            sim: edge,
            true_params: nominal,
            drop_fraction: 0.0,
            drop_seed: 0,
        },
        Scenario {
            id: 5,
            name: "test 3 with parameter mismatch",
            test: Test::FullDynamics,
            description:
                "as test 3, but the simulated robot's masses and inertias are 10 % higher \
                and its friction 20 % higher than the parameters the estimators use",
            samples,
            sim: base(5, true),
            true_params: mismatched(nominal),
            drop_fraction: 0.0,
            drop_seed: 0,
        },
        Scenario {
            id: 6,
            name: "test 3 with lost CAN cycles",
            test: Test::FullDynamics,
            description: "as test 3, with 2 % of the cycles lost at random before the estimators \
                (they see the time gap)",
            samples,
            sim: base(6, true),
            true_params: nominal,
            drop_fraction: 0.02,
            drop_seed: 66,
        },
    ]
}

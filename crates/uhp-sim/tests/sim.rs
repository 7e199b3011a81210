//! The simulator: the stiff Coulomb term, determinism, sensors, the lock.
use uhp_dyn::*;
use uhp_kin::Params;
use uhp_sim::sim::drum_velocity_step;
use uhp_sim::*;

#[test]
fn a_drum_with_no_torque_sticks() {
    let p = Params::default();
    let h = 1e-4;
    for j in 0..2 {
        let mut w = 0.5;
        let mut at_1ms = f64::NAN;
        for k in 1..=500 {
            w = drum_velocity_step(&p, j, w, 0.0, h);
            if k == 10 {
                at_1ms = w;
            }
        }
        assert!(
            w.abs() < 1e-6,
            "drum {j} still turns at {w} rad/s after 50 ms"
        );
        // Before it stops it decelerates at F_c / I, not faster.
        let expected = 0.5 - p.f_c[j] / p.i_m[j] * 1e-3;
        assert!(
            (at_1ms - expected).abs() < 0.02 * expected.abs().max(0.01),
            "{at_1ms} vs {expected}"
        );
    }
    // Below the Coulomb torque the tanh model creeps at atanh(tau / F_c) / beta, no faster.
    let mut w = 0.0;
    for _ in 0..5000 {
        w = drum_velocity_step(&p, 0, w, 0.5 * p.f_c[0], h);
    }
    let creep = libm::atanh(0.5) / p.beta[0];
    assert!((w - creep).abs() < 1e-3 * creep, "{w} vs {creep}");
}

#[test]
fn the_full_robot_sticks_without_a_controller() {
    let p = Params::default();
    let cfg = SimConfig {
        controller: sim::ControllerConfig {
            enabled: false,
            ..Default::default()
        },
        lock_pantograph: true,
        initial_qd_m: [0.5, -0.4],
        ..Default::default()
    };
    let mut sim = Simulator::new(uhp_kin::Model::new(p).unwrap(), cfg).unwrap();
    let mut last = sim.step();
    for _ in 0..49 {
        last = sim.step();
    }
    for j in 0..2 {
        // The springs' torque makes the tanh model creep back at most this fast.
        let bound = libm::atanh(last.truth.tau_s[j].abs() / p.f_c[j]) / p.beta[j];
        assert!(
            last.truth.qd_m[j].abs() <= 1.01 * bound + 1e-9,
            "drum {j}: {} > {bound}",
            last.truth.qd_m[j]
        );
        assert!(bound < 1e-4);
    }
}

#[test]
fn deterministic_per_seed() {
    let p = Params::default();
    let run = |seed| {
        let mut cfg = SimConfig {
            seed,
            ..Default::default()
        };
        cfg.human.enabled = true;
        let mut sim = Simulator::new(uhp_kin::Model::new(p).unwrap(), cfg).unwrap();
        (0..300).map(|_| sim.step()).collect::<Vec<_>>()
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
}

#[test]
fn sensors_follow_spec_section_6() {
    let p = Params::default();
    let mut cfg = SimConfig::default();
    cfg.sensors.noise = false;
    let mut sim = Simulator::new(uhp_kin::Model::new(p).unwrap(), cfg).unwrap();
    let enc = 2.0 * core::f64::consts::PI / 16384.0;
    for _ in 0..2000 {
        let s = sim.step();
        for j in 0..2 {
            let counts = s.sample.q_m[j] / enc;
            assert!((counts - counts.round()).abs() < 1e-6);
            assert!((s.sample.q_m[j] - s.truth.q_m[j]).abs() <= enc / 2.0 + 1e-12);
            assert!((s.sample.d_ab[j] - s.truth.elongation[j]).abs() <= 0.5e-6 + 1e-12);
        }
        assert_eq!(s.sample.tau_m.unwrap(), s.truth.tau_m);
    }
    // With noise the potentiometer error is 0.05 mm rms.
    let mut sim = Simulator::new(uhp_kin::Model::new(p).unwrap(), SimConfig::default()).unwrap();
    let n = 5000;
    let rms = ((0..n)
        .map(|_| {
            let s = sim.step();
            (s.sample.d_ab[0] - s.truth.elongation[0]).powi(2)
        })
        .sum::<f64>()
        / n as f64)
        .sqrt();
    assert!((rms - 5e-5).abs() < 0.3e-5, "{rms}");
}

#[test]
fn the_lock_holds_the_pantograph() {
    let p = Params::default();
    let cfg = SimConfig {
        lock_pantograph: true,
        ..Default::default()
    };
    let mut sim = Simulator::new(uhp_kin::Model::new(p).unwrap(), cfg).unwrap();
    for _ in 0..3000 {
        let s = sim.step();
        assert_eq!(s.truth.q, [0.0, 0.0]);
        assert!(s.truth.x_tr.iter().all(|v| v.abs() < 1e-15));
    }
}

#[test]
fn bad_configs_are_errors() {
    let m = uhp_kin::Model::default();
    assert_eq!(
        Simulator::new(
            m,
            SimConfig {
                substeps: 0,
                ..Default::default()
            }
        )
        .unwrap_err(),
        SimError::Config("substeps")
    );
    assert_eq!(
        Simulator::new(
            m,
            SimConfig {
                sample_period: -1.0,
                ..Default::default()
            }
        )
        .unwrap_err(),
        SimError::Config("sample_period")
    );
    assert_eq!(
        Simulator::new(
            m,
            SimConfig {
                initial_q: [0.0, 0.5],
                ..Default::default()
            }
        )
        .unwrap_err(),
        SimError::Kinematics(uhp_kin::KinError::OutOfWorkspace)
    );
    // Values that used to reach the integrator: a NaN gain, an infinite quantum, a NaN noise.
    let mut c = SimConfig::default();
    c.controller.kp[0] = f64::NAN;
    assert_eq!(
        Simulator::new(m, c).unwrap_err(),
        SimError::Config("controller gains must be finite and >= 0")
    );
    let mut c = SimConfig::default();
    c.sensors.encoder_counts = f64::INFINITY;
    assert_eq!(
        Simulator::new(m, c).unwrap_err(),
        SimError::Config("sensors: counts and quanta must be finite and positive")
    );
    let mut c = SimConfig::default();
    c.sensors.pot_noise = f64::NAN;
    assert_eq!(
        Simulator::new(m, c).unwrap_err(),
        SimError::Config("sensors: noise levels must be finite and >= 0")
    );
    let mut c = SimConfig::default();
    c.motors.amplitude[1] = f64::INFINITY;
    assert_eq!(
        Simulator::new(m, c).unwrap_err(),
        SimError::Config("motors: amplitude, phase and offset must be finite")
    );
    // Bad parameters are refused when the model is built.
    let mut bad = *m.params();
    bad.l3 = -1.0;
    assert_eq!(
        uhp_kin::Model::new(bad),
        Err(uhp_kin::ParamError::NotPositive("l3"))
    );
}

#[test]
fn the_end_stop_keeps_the_robot_inside_the_workspace() {
    let p = Params::default();
    let mut cfg = SimConfig::default();
    cfg.motors.amplitude = [1.6, 1.6];
    cfg.motors.period = [2.0, 2.0];
    let mut sim = Simulator::new(uhp_kin::Model::new(p).unwrap(), cfg).unwrap();
    let mut engaged = false;
    for _ in 0..4000 {
        let s = sim.step();
        engaged |= s.truth.end_stop;
        assert!(uhp_kin::tilt(&s.truth.q.into()) < p.max_tilt());
        assert!(s.truth.x_cn.iter().all(|v| v.is_finite()));
    }
    assert!(engaged);
}

/// A patient-force model reaches the handle: with the pull off, the true
/// F_Cn is the model's force, through TOML-style settings and the seed.
#[test]
fn patient_force_models_act_at_the_handle() {
    use uhp_sim::{ForceKind, PatientForce};
    let p = Params::default();
    let force = PatientForce {
        kind: ForceKind::Steps,
        amplitude: [10.0, -4.0, 0.0],
        step_on: 0.2,
        step_off: 0.2,
        step_rise: 0.01,
        step_delay: 0.1,
        ..Default::default()
    };
    let c = SimConfig {
        patient_force: force,
        ..Default::default()
    };
    let mut sim = Simulator::new(uhp_kin::Model::new(p).unwrap(), c).unwrap();
    let truth: Vec<_> = (0..400).map(|_| sim.step().truth).collect();
    // Before the first edge, then on, then off again.
    assert_eq!(truth[50].f_cn, [0.0; 3]);
    assert_eq!(truth[199].f_cn, [10.0, -4.0, 0.0]);
    assert_eq!(truth[349].f_cn, [0.0; 3]);
    // The force moves the handle: the robot is not locked.
    assert!(
        truth[299].q.iter().any(|v| v.abs() > 1e-3),
        "{:?}",
        truth[299].q
    );
    // A bad setting is refused with its name.
    let bad = SimConfig {
        patient_force: PatientForce {
            kind: ForceKind::Random,
            band: [2.0, 2.0],
            ..Default::default()
        },
        ..Default::default()
    };
    assert_eq!(
        Simulator::new(uhp_kin::Model::new(p).unwrap(), bad).unwrap_err(),
        SimError::Config("patient_force.band")
    );
}

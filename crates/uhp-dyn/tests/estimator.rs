//! The streaming estimator on the simulated robot, and its handling of bad
//! and missing input.
use uhp_dyn::*;
use uhp_kin::Params;
use uhp_sim::*;

fn sim(human: bool, noise: bool) -> Simulator {
    let mut cfg = SimConfig::default();
    cfg.human.enabled = human;
    cfg.sensors.noise = noise;
    Simulator::new(uhp_kin::Model::default(), cfg).unwrap()
}

fn xy_err(e: &Estimate, t: &Truth) -> f64 {
    (e.x_cn[0] - t.x_cn[0]).hypot(e.x_cn[1] - t.x_cn[1])
}

fn f_err(e: &Estimate, t: &Truth) -> f64 {
    (0..3)
        .map(|i| (e.f_cn[i] - t.f_cn_observable[i]).powi(2))
        .sum::<f64>()
        .sqrt()
}

#[test]
fn tracks_the_simulated_robot() {
    let p = Params::default();
    let mut sim = sim(true, true);
    let mut est =
        Estimator::new(uhp_kin::Model::new(p).unwrap(), EstimatorConfig::default()).unwrap();
    let (mut x, mut f2, mut n) = (0.0, 0.0, 0);
    for k in 0..5000 {
        let s = sim.step();
        let e = est.step(&s.sample);
        if k < 500 {
            continue;
        }
        assert!(
            !e.flags().intersects(Flags::UNTRUSTED),
            "flags {:#x} at {k}",
            e.flags
        );
        x += xy_err(&e, &s.truth);
        f2 += f_err(&e, &s.truth).powi(2);
        n += 1;
        assert!(e.f_cn_unobservable.iter().all(|v| v.is_finite()));
        assert!(
            e.f_cn_sigma.iter().all(|v| v.is_finite() && *v > 0.0),
            "sigma {:?} at {k}",
            e.f_cn_sigma
        );
    }
    let (x, f) = (x / n as f64, (f2 / n as f64).sqrt());
    assert!(x < 0.2e-3, "x_Cn mean error {x}");
    assert!(f < 2.0, "F_Cn rmse {f}");
}

/// The default's error bars follow its error: on a random patient force
/// about 95 % of the components lie within +-2 sigma (the validation's
/// held-out classes: docs/validation.md), and a filter that keeps no
/// covariance states none.
#[test]
fn the_force_error_bars_cover_the_error() {
    let p = Params::default();
    let force = PatientForce {
        kind: ForceKind::Random,
        amplitude: [15.0, 15.0, 0.0],
        band: [0.2, 2.8],
        seed: 77,
        ..Default::default()
    };
    let mut c = SimConfig {
        seed: 77,
        start_ramp: 1.0,
        patient_force: force,
        ..Default::default()
    };
    // The patient holds the handle (the hand's spring and damper).
    c.human.enabled = true;
    let run = |cfg: EstimatorConfig| {
        let mut sim = Simulator::new(uhp_kin::Model::new(p).unwrap(), c).unwrap();
        let mut est = Estimator::new(uhp_kin::Model::new(p).unwrap(), cfg).unwrap();
        let (mut inside, mut n, mut nan) = (0usize, 0usize, 0usize);
        for k in 0..8000 {
            let mut st = sim.step();
            st.sample.f_cn = None;
            let e = est.step(&st.sample);
            if k < 2000 {
                continue;
            }
            assert!(
                !e.flags().intersects(Flags::UNTRUSTED),
                "flags {:#x} at {k}",
                e.flags
            );
            for j in 0..3 {
                let d = (e.f_cn[j] - st.truth.f_cn_observable[j]).abs();
                if e.f_cn_sigma[j].is_nan() {
                    nan += 1;
                } else {
                    n += 1;
                    inside += usize::from(d <= 2.0 * e.f_cn_sigma[j]);
                }
            }
        }
        (inside as f64 / n.max(1) as f64, nan)
    };
    let (cover, nan) = run(EstimatorConfig::default());
    assert_eq!(nan, 0);
    assert!((0.88..=0.995).contains(&cover), "coverage {cover}");
    let (_, nan) = run(EstimatorConfig {
        motion_filter: MotionFilter::ForceObserver,
        ..Default::default()
    });
    assert_eq!(nan, 6000 * 3);
}

#[test]
fn a_missing_channel_degrades_and_does_not_poison() {
    let p = Params::default();
    let cfg = EstimatorConfig {
        pose_source: PoseSource::Sea,
        ..Default::default()
    };
    let mut sim = sim(false, true);
    let mut est = Estimator::new(uhp_kin::Model::new(p).unwrap(), cfg).unwrap();
    for _ in 0..1000 {
        est.step(&sim.step().sample);
    }
    for _ in 0..20 {
        let mut s = sim.step();
        s.sample.d_ab[0] = f64::NAN;
        let e = est.step(&s.sample);
        assert!(e
            .flags()
            .contains(Flags::MISSING_INPUT | Flags::PREDICTED_ONLY));
        assert!(e.x_cn.iter().all(|v| v.is_finite()), "prediction continues");
        assert!(xy_err(&e, &s.truth) < 2e-3);
    }
    for k in 0..200 {
        let s = sim.step();
        let e = est.step(&s.sample);
        if k > 50 {
            assert!(!e.flags().intersects(Flags::UNTRUSTED));
            assert!(
                xy_err(&e, &s.truth) < 0.5e-3,
                "recovered: {}",
                xy_err(&e, &s.truth)
            );
        }
    }
}

#[test]
fn out_of_range_values_and_time_jumps_are_flagged() {
    let p = Params::default();
    let mut sim = sim(false, true);
    let mut est =
        Estimator::new(uhp_kin::Model::new(p).unwrap(), EstimatorConfig::default()).unwrap();
    let mut last = sim.step();
    for _ in 0..200 {
        last = sim.step();
        est.step(&last.sample);
    }
    let mut bad = last.sample;
    bad.t += 1e-3;
    bad.d_ab[1] = 1.0;
    let e = est.step(&bad);
    assert!(e.flags().contains(Flags::OUT_OF_RANGE));
    let mut back = bad;
    back.t -= 0.5;
    assert!(est.step(&back).flags().contains(Flags::TIME_JUMP));
    let mut inf = bad;
    inf.t = f64::INFINITY;
    let e = est.step(&inf);
    assert!(e
        .flags()
        .contains(Flags::TIME_JUMP | Flags::DYNAMICS_INVALID));
    let mut torque = last.sample;
    torque.t += 10.0;
    torque.tau_m = Some([1e6, 0.0]);
    assert!(est.step(&torque).flags().contains(Flags::OUT_OF_RANGE));
}

#[test]
fn a_pose_beyond_the_edge_is_flagged_not_nan() {
    let p = Params::default();
    let mut est = Estimator::new(
        uhp_kin::Model::new(p).unwrap(),
        EstimatorConfig {
            pose_source: PoseSource::Sea,
            ..Default::default()
        },
    )
    .unwrap();
    // Potentiometers that put P_Tr far past the edge.
    let s = Sample::new(0.0, [-1.0, 0.0], [0.02, 0.0]);
    let e = est.step(&s);
    assert!(e.flags().contains(Flags::OUT_OF_WORKSPACE));
    assert!(
        e.x_cn.iter().all(|v| v.is_nan()),
        "no pose yet: outputs NaN and flagged"
    );
}

#[test]
fn the_potentiometer_is_checked_against_the_motor_model() {
    let p = Params::default();
    let mut sim = sim(false, true);
    let mut est =
        Estimator::new(uhp_kin::Model::new(p).unwrap(), EstimatorConfig::default()).unwrap();
    let mut disagreements = 0;
    for k in 0..3000 {
        let mut s = sim.step();
        if k >= 2000 {
            s.sample.d_ab[0] += 0.01; // a potentiometer that slipped by 10 mm
        }
        let e = est.step(&s.sample);
        if (1000..2000).contains(&k) {
            assert!(
                !e.flags().contains(Flags::SENSOR_DISAGREEMENT),
                "false alarm at {k}"
            );
        }
        if k >= 2100 && e.flags().contains(Flags::SENSOR_DISAGREEMENT) {
            disagreements += 1;
        }
    }
    assert!(disagreements > 800, "{disagreements}");
}

#[test]
fn inclinometer_only_and_fused() {
    let p = Params::default();
    for source in [PoseSource::Inclinometer, PoseSource::Fused] {
        let mut sim = sim(false, true);
        let mut est = Estimator::new(
            uhp_kin::Model::new(p).unwrap(),
            EstimatorConfig {
                pose_source: source,
                ..Default::default()
            },
        )
        .unwrap();
        let mut x = 0.0;
        for k in 0..3000 {
            let s = sim.step();
            let e = est.step(&s.sample);
            if k >= 500 {
                x += xy_err(&e, &s.truth);
            }
        }
        assert!(x / 2500.0 < 0.5e-3, "{source:?}: {}", x / 2500.0);
    }
}

#[test]
fn bad_configs_are_errors() {
    let p = Params::default();
    let bad = EstimatorConfig {
        q_jerk_psd: -1.0,
        ..Default::default()
    };
    assert_eq!(
        Estimator::new(uhp_kin::Model::new(p).unwrap(), bad).unwrap_err(),
        EstimatorError::Config {
            setting: "q_jerk_psd",
            requirement: "finite and positive"
        }
    );
    let bad = EstimatorConfig {
        elongation_range: [0.1, -0.1],
        ..Default::default()
    };
    assert_eq!(
        Estimator::new(uhp_kin::Model::new(p).unwrap(), bad).unwrap_err(),
        EstimatorError::Config {
            setting: "elongation_range",
            requirement: "finite and increasing"
        }
    );
    let bad = EstimatorConfig {
        contact_band: [4.0, 1.5],
        ..Default::default()
    };
    assert_eq!(
        Estimator::new(uhp_kin::Model::new(p).unwrap(), bad).unwrap_err(),
        EstimatorError::Config {
            setting: "contact_band",
            requirement: "finite, the lower value >= 0 and below the upper"
        }
    );
    // Bad parameters are refused when the model is built.
    let mut bp = p;
    bp.m_e1 = 0.0;
    assert_eq!(
        uhp_kin::Model::new(bp),
        Err(uhp_kin::ParamError::NotPositive("m_e1"))
    );
}

#[test]
fn constant_acceleration_filter_and_alpha_beta_inclinometer() {
    let p = Params::default();
    let cfg = EstimatorConfig {
        motion_filter: MotionFilter::ConstantAcceleration,
        pose_source: PoseSource::Inclinometer,
        inclinometer_kind: InclinometerKind::AlphaBeta,
        ..Default::default()
    };
    let mut sim = sim(true, false);
    let mut est = Estimator::new(uhp_kin::Model::new(p).unwrap(), cfg).unwrap();
    let mut x = 0.0;
    for k in 0..3000 {
        let mut s = sim.step();
        // A sensor that reports (alpha, beta) directly.
        s.sample.inclinometer = Some(s.truth.q);
        let e = est.step(&s.sample);
        if k >= 500 {
            x += xy_err(&e, &s.truth);
        }
    }
    assert!(x / 2500.0 < 0.3e-3, "{}", x / 2500.0);
}

#[test]
fn near_singular_and_slack_are_flagged() {
    let p = Params::default();
    let mut est = Estimator::new(
        uhp_kin::Model::new(p).unwrap(),
        EstimatorConfig {
            pose_source: PoseSource::Sea,
            ..Default::default()
        },
    )
    .unwrap();
    // A steady pose at 16.5 deg of tilt (within the 2 deg margin of 17.77).
    let q = nalgebra::Vector2::new(0.0, -16.5_f64.to_radians());
    let x = uhp_kin::x_tr_from_q(&p, &q);
    // Drums wound so that the springs sit near their equilibrium reading.
    let q_m = nalgebra::Vector2::new(-x[0] / p.r_m[0], x[1] / p.r_m[1]);
    let d = uhp_kin::sea_inverse_kinematics(&p, &x, &q_m);
    let mut last = Estimate::invalid(0.0, Flags::empty());
    for k in 0..1000 {
        last = est.step(&Sample::new(
            k as f64 * 1e-3,
            [q_m[0], q_m[1]],
            [d[0], d[1]],
        ));
    }
    assert!(
        last.flags().contains(Flags::NEAR_SINGULAR),
        "{:#x}",
        last.flags
    );
    assert!((last.tilt - 16.5_f64.to_radians()).abs() < 1e-6);
    // Wind drum 1 far enough that S_C goes slack.
    let q_m = nalgebra::Vector2::new(-0.9, 0.0);
    let x = nalgebra::Vector3::zeros();
    let d = uhp_kin::sea_inverse_kinematics(&p, &x, &q_m);
    let mut est = Estimator::new(
        uhp_kin::Model::new(p).unwrap(),
        EstimatorConfig {
            pose_source: PoseSource::Sea,
            ..Default::default()
        },
    )
    .unwrap();
    for k in 0..50 {
        last = est.step(&Sample::new(
            k as f64 * 1e-3,
            [q_m[0], q_m[1]],
            [d[0], d[1]],
        ));
    }
    assert!(
        last.flags().contains(Flags::SLACK | Flags::slack(0)),
        "{:#x} tensions {:?}",
        last.flags,
        last.tension
    );
    assert_eq!(last.tension[0], 0.0);
}

#[test]
fn test2_virtual_sensor_and_observer_on_the_locked_robot() {
    let p = Params::default();
    let cfg = SimConfig {
        lock_pantograph: true,
        ..Default::default()
    };
    let mut sim = Simulator::new(uhp_kin::Model::new(p).unwrap(), cfg).unwrap();
    let mut est =
        Estimator::new(uhp_kin::Model::new(p).unwrap(), EstimatorConfig::default()).unwrap();
    let (mut err, mut n) = (0.0, 0);
    for k in 0..6000 {
        let s = sim.step();
        let e = est.step(&s.sample);
        if k >= 500 {
            err += (e.d_ab_from_torque[0] - s.truth.elongation[0]).abs()
                + (e.d_ab_from_torque[1] - s.truth.elongation[1]).abs();
            n += 2;
        }
    }
    let mean = err / n as f64;
    assert!(mean < 0.5e-3, "test-2 mean error {mean}");
}

#[test]
fn the_motor_model_holds_through_drum_reversals() {
    // The paper's test 2: pantograph locked, drums reversing every 2.5 s. At
    // each reversal a drum sticks while its friction sweeps [-F_c, F_c]
    // (2.2 mm of dA, dB); the estimator's stiction handling must keep the
    // prediction from the motor torque on the true elongation.
    let p = Params::default();
    let mut cfg = SimConfig::default();
    cfg.human.enabled = false;
    cfg.lock_pantograph = true;
    let mut sim = Simulator::new(uhp_kin::Model::new(p).unwrap(), cfg).unwrap();
    let mut est =
        Estimator::new(uhp_kin::Model::new(p).unwrap(), EstimatorConfig::default()).unwrap();
    let (mut worst, mut sum, mut n) = (0.0f64, 0.0, 0);
    for k in 0..6000 {
        let s = sim.step();
        let e = est.step(&s.sample);
        if k >= 1000 {
            for i in 0..2 {
                let err = (e.d_ab_from_torque[i] - s.truth.elongation[i]).abs();
                assert!(err.is_finite(), "sample {k}");
                worst = worst.max(err);
                sum += err;
                n += 1;
            }
        }
    }
    assert!(worst < 1.0e-3, "max {worst}");
    assert!(sum / (n as f64) < 0.1e-3, "mean {}", sum / n as f64);
}

/// The force observer's knob sets a bandwidth: at 12 Hz a 2 Hz force is
/// followed with gain near 1 and a short delay, and a lower bandwidth has a
/// lower noise floor (no contact force) but a longer delay.
/// The simulated robot with a free handle and a patient force of one sine
/// of `hz` per axis, of these amplitudes (N).
fn sine_force_robot(p: Params, seed: u64, hz: f64, amplitude: [f64; 3]) -> Simulator {
    let mut force = PatientForce {
        kind: ForceKind::Multisine,
        amplitude,
        ..Default::default()
    };
    force.components[0] = [hz, 1.0, 0.0];
    let c = SimConfig {
        seed,
        start_ramp: 1.0,
        patient_force: force,
        ..Default::default()
    };
    Simulator::new(uhp_kin::Model::new(p).unwrap(), c).unwrap()
}

#[test]
fn force_observer_bandwidth_trades_noise_for_delay() {
    let p = Params::default();
    let run = |bw: f64, amplitude: f64| {
        let mut sim = sine_force_robot(p, 8, 2.0, [amplitude, 0.0, 0.0]);
        let cfg = EstimatorConfig {
            motion_filter: MotionFilter::ForceObserver,
            force_bandwidth_hz: bw,
            force_bandwidth_max_hz: bw,
            ..Default::default()
        };
        let mut est = Estimator::new(uhp_kin::Model::new(p).unwrap(), cfg).unwrap();
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for k in 0..6000 {
            let mut st = sim.step();
            st.sample.f_cn = None;
            let e = est.step(&st.sample);
            if k >= 2000 {
                x.push(st.truth.f_cn_observable[0]);
                y.push(e.f_cn[0]);
            }
        }
        (x, y)
    };
    let dft = |v: &[f64]| {
        v.iter().enumerate().fold((0.0, 0.0), |(re, im), (i, x)| {
            let (s, c) = (2.0 * std::f64::consts::PI * 2.0 * i as f64 * 1e-3).sin_cos();
            (re + x * c, im - x * s)
        })
    };
    let response = |bw: f64| {
        let (x, y) = run(bw, 5.0);
        let ((a, b), (c, d)) = (dft(&x), dft(&y));
        let den = a * a + b * b;
        let (re, im) = ((c * a + d * b) / den, (d * a - c * b) / den);
        (
            re.hypot(im),
            -im.atan2(re) / (2.0 * std::f64::consts::PI * 2.0),
        )
    };
    let noise = |bw: f64| {
        let (x, y) = run(bw, 0.0);
        let s: f64 = x.iter().zip(&y).map(|(a, b)| (a - b).powi(2)).sum();
        (s / x.len() as f64).sqrt()
    };
    let (gain, delay) = response(12.0);
    assert!((0.9..=1.1).contains(&gain), "gain {gain}");
    assert!(delay > 0.0 && delay < 0.035, "delay {delay}");
    let (_, slow_delay) = response(4.0);
    assert!(slow_delay > 1.5 * delay, "{slow_delay} vs {delay}");
    let (n4, n12) = (noise(4.0), noise(12.0));
    assert!(n4 < 0.5 * n12, "noise at 4 Hz {n4}, at 12 Hz {n12}");
}

/// The default's adaptive bandwidth: on a force that moves at 4 Hz it
/// follows better than its pattern held at the base bandwidth, and with no
/// contact force its noise stays within 15 % of the base's.
#[test]
fn the_adaptive_bandwidth_follows_a_fast_force_at_the_base_noise() {
    let p = Params::default();
    let rmse = |max_hz: Option<f64>, amplitude: f64| {
        let mut sim = sine_force_robot(p, 9, 4.0, [amplitude, amplitude, 0.0]);
        let d = EstimatorConfig::default();
        let cfg = EstimatorConfig {
            motion_filter: MotionFilter::ForceObserver,
            force_bandwidth_max_hz: max_hz.unwrap_or(d.force_bandwidth_max_hz),
            ..d
        };
        let mut est = Estimator::new(uhp_kin::Model::new(p).unwrap(), cfg).unwrap();
        let (mut e2, mut n) = (0.0, 0);
        for k in 0..6000 {
            let mut st = sim.step();
            st.sample.f_cn = None;
            let e = est.step(&st.sample);
            if k >= 2000 {
                e2 += (0..3)
                    .map(|j| (e.f_cn[j] - st.truth.f_cn_observable[j]).powi(2))
                    .sum::<f64>();
                n += 1;
            }
        }
        (e2 / n as f64).sqrt()
    };
    let base = Some(EstimatorConfig::default().force_bandwidth_hz);
    let (adaptive, fixed) = (rmse(None, 10.0), rmse(base, 10.0));
    assert!(
        adaptive < 0.7 * fixed,
        "4 Hz force: adaptive {adaptive} N, fixed at the base {fixed} N"
    );
    let (adaptive, fixed) = (rmse(None, 0.0), rmse(base, 0.0));
    assert!(
        adaptive < 1.15 * fixed,
        "no force: adaptive {adaptive} N, fixed at the base {fixed} N"
    );
}

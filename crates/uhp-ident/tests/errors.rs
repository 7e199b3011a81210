//! Identification on bad input: a clear typed error, never a panic or NaN.
use uhp_daemon::config::{Config, ConfigError};
use uhp_dyn::Sample;
use uhp_ident::{identify, IdentError, IdentOptions};
use uhp_kin::Params;
use uhp_sim::sim::{SimConfig, Simulator};

fn simulate(seconds: f64, amplitude: f64) -> Vec<Sample> {
    let mut c = SimConfig {
        start_ramp: 0.5,
        ..Default::default()
    };
    c.motors.amplitude = [amplitude; 2];
    run_sim(Params::default(), c, seconds, 0.0)
}

/// `seconds` of the robot `truth` under `c` from rest, starting at log time `t0`.
fn run_sim(truth: Params, c: SimConfig, seconds: f64, t0: f64) -> Vec<Sample> {
    let mut sim = Simulator::new(uhp_kin::Model::new(truth).unwrap(), c).unwrap();
    (0..(seconds * 1000.0) as usize)
        .map(|_| {
            let mut s = sim.step().sample;
            s.t += t0;
            s
        })
        .collect()
}

fn fit(s: &[Sample]) -> Result<(), IdentError> {
    identify(s, &Params::default(), &IdentOptions::default()).map(|_| ())
}

#[test]
fn no_samples_is_an_error() {
    assert_eq!(fit(&[]), Err(IdentError::NoSamples));
}

#[test]
fn a_log_without_motor_torque_names_the_channel() {
    let mut s = simulate(2.0, 0.5);
    s.iter_mut().for_each(|x| x.tau_m = None);
    assert_eq!(
        fit(&s),
        Err(IdentError::MissingChannel("tau_m (motor torque)"))
    );
}

#[test]
fn a_short_log_says_how_much_is_needed() {
    let e = fit(&simulate(4.0, 0.5)).unwrap_err();
    // 4 s less the filter edge at each end (0.3 s plus one sample).
    assert!(
        matches!(e, IdentError::TooShort { seconds, needed: 10.0 } if (seconds - 3.398).abs() < 1e-9),
        "{e:?}"
    );
    assert!(e.to_string().contains("at least 10.0 s"), "{e}");
}

#[test]
fn a_log_without_excitation_is_refused() {
    assert_eq!(
        fit(&simulate(12.0, 0.0)),
        Err(IdentError::NoExcitation(
            "drum 1 moved only 0.0000 rad; run an excitation (config/ident-excitation.toml)".into()
        ))
    );
}

#[test]
fn nan_and_gaps_split_the_log_instead_of_poisoning_it() {
    // 24 s with NaN potentiometers and a gap in the middle: the segments
    // either side are used, every reported value is finite.
    let mut s = simulate(24.0, 0.5);
    for x in &mut s[11_000..11_050] {
        x.d_ab = [f64::NAN; 2];
    }
    s.drain(15_000..15_200);
    let r = identify(&s, &Params::default(), &IdentOptions::default()).unwrap();
    assert!(r.stats.segments >= 2, "{:?}", r.stats);
    assert!(r
        .fitted
        .iter()
        .all(|f| f.value.is_finite() && !f.sigma.is_nan()));
    assert!(r.params.validate().is_ok());
}

#[test]
fn an_unknown_held_parameter_is_an_options_error() {
    let o = IdentOptions {
        hold: vec!["m_e7".into()],
        ..Default::default()
    };
    let Err(e) = identify(&simulate(2.0, 0.5), &Params::default(), &o) else {
        panic!("accepted an unknown parameter")
    };
    assert_eq!(
        e,
        IdentError::Options(format!(
            "hold: `m_e7` is not a fitted parameter (one of {})",
            uhp_ident::fit::NAMES.join(", ")
        ))
    );
}

#[test]
fn params_file_and_params_together_are_refused_with_the_line() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("ident-pf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("p.toml"),
        "[params]\nk_s = [4100.0, 4000.0, 4000.0, 3900.0]\n",
    )
    .unwrap();
    let cfg = dir.join("a.toml");
    std::fs::write(&cfg, "params_file = \"p.toml\"\n[params]\nl1 = 0.575\n").unwrap();
    assert_eq!(
        Config::load(&cfg).unwrap_err(),
        ConfigError {
            file: cfg.display().to_string(),
            line: Some(1),
            key: "params_file".into(),
            message: "give the parameters either in [params] or in params_file, not both".into(),
        }
    );
    std::fs::write(&cfg, "params_file = \"p.toml\"\n").unwrap();
    assert_eq!(
        Config::load(&cfg).unwrap().params.k_s,
        [4100.0, 4000.0, 4000.0, 3900.0]
    );
    // A bad value inside the parameter file names that file and its line.
    std::fs::write(
        dir.join("p.toml"),
        "[params]\n\nk_s = [4100.0, -1.0, 4000.0, 3900.0]\n",
    )
    .unwrap();
    assert_eq!(
        Config::load(&cfg).unwrap_err(),
        ConfigError {
            file: dir.join("p.toml").display().to_string(),
            line: Some(3),
            key: "params.k_s[1]".into(),
            message: "parameter `k_s[1]` must be positive".into(),
        }
    );
}

#[test]
fn a_holdout_out_of_range_is_an_options_error() {
    for holdout in [0.0, 0.05, 0.6, f64::NAN] {
        let o = IdentOptions {
            holdout,
            ..Default::default()
        };
        let Err(e) = identify(&simulate(2.0, 0.5), &Params::default(), &o) else {
            panic!("accepted holdout {holdout}")
        };
        assert_eq!(
            e,
            IdentError::Options(
                "cutoff, threshold and min_seconds must be positive, edge and speed >= 0, tension fraction in [0, 1), holdout in [0.1, 0.5], tolerance in [0, 1)".into()
            ),
            "holdout {holdout}"
        );
    }
}

/// `seconds` of the robot `truth` from rest, starting at log time `t0`.
fn simulate_robot(truth: Params, seed: u64, seconds: f64, t0: f64) -> Vec<Sample> {
    let c = SimConfig {
        seed,
        start_ramp: 0.5,
        ..Default::default()
    };
    run_sim(truth, c, seconds, t0)
}

#[test]
fn a_fit_worse_than_the_prior_on_held_out_data_is_not_written_unless_asked() {
    // The robot changed during the log: its drums ran 50 % stiffer (friction)
    // in the first 16 s, then as Table 1 (the prior) after a pause. The fit
    // on the first part is worse than the prior on the held-out last part.
    let mut stiff = Params::default();
    stiff.f_c = stiff.f_c.map(|f| 1.5 * f);
    let mut s = simulate_robot(stiff, 3, 16.0, 0.0);
    s.extend(simulate_robot(Params::default(), 4, 8.0, 16.5));
    let r = identify(&s, &Params::default(), &IdentOptions::default()).unwrap();
    let worse = r.held_out.worse();
    assert!(
        worse.iter().any(|f| f.name.contains("motor 1 torque")),
        "{:#?}",
        r.held_out
    );
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("ident-worse-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("robot-params.toml");
    let _ = std::fs::remove_file(&file);
    let e = r.write_toml(&file, "changed robot").unwrap_err();
    assert_eq!(e, IdentError::WorseThanPrior(r.held_out.worse_summary()));
    assert!(e.to_string().contains("motor 1 torque"), "{e}");
    assert!(!file.exists(), "refused, yet a file was written");
    // Asked to: written, with the warning and the verdict in the file.
    let o = IdentOptions {
        write_if_worse: true,
        ..Default::default()
    };
    let r = identify(&s, &Params::default(), &o).unwrap();
    r.write_toml(&file, "changed robot").unwrap();
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(text.contains("# WARNING"), "{text}");
    assert!(text.contains("verdict = \"WORSE than the prior"), "{text}");
}

//! Issue 8 acceptance: a log recorded on a simulated robot whose parameters
//! are the nominal ones perturbed by +-20 % (deterministic signs), written to
//! MCAP by the daemon itself, fitted by `identify`; every parameter it calls
//! identified is within 2 % of the truth, the ones without measurable effect
//! are reported so, and the estimator with the fitted parameters meets the
//! nominal case's force targets (issue 5, scenario 3) on that robot, which
//! it misses with Table 1.
#[path = "../src/validation/mod.rs"]
#[allow(dead_code)]
mod validation;

use std::time::Duration;
use uhp_daemon::config::{Config, Pacing};
use uhp_daemon::daemon::{run, Pipeline, RunOptions};
use uhp_daemon::identify::{fit, identify, samples_from_log, IdentOptions, Identification};
use uhp_dyn::rng::Rng;
use uhp_dyn::{Estimator, EstimatorConfig, PoseSource, Simulator};
use uhp_kin::Params;
use validation::baseline::PlainEstimator;
use validation::run::{Run, ScenarioResult, Variant};
use validation::{metrics, scenario, targets};

const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/ident-excitation.toml");

/// Table 1 with every parameter the issue names moved by +-20 % (seeded signs).
fn perturbed() -> Params {
    let mut p = Params::default();
    let mut rng = Rng::new(2026);
    for i in 0..fit::NAMES.len() {
        let f = if rng.uniform() < 0.5 { 0.8 } else { 1.2 };
        let v = fit::get(&p, i) * f;
        fit::set(&mut p, i, v);
    }
    p.validate().expect("the perturbed robot is valid");
    p
}

fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("uhp-ident-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Record `seconds` of the excitation on the robot `truth` through the daemon.
fn record(truth: Params, seconds: u64, dir: &std::path::Path) {
    let mut cfg = Config::load(std::path::Path::new(CONFIG)).unwrap();
    cfg.params = truth;
    cfg.source.pacing = Pacing::Fast;
    cfg.outputs.mcap_dir = dir.to_path_buf();
    cfg.outputs.service = format!("uhp-test/ident/{}", std::process::id());
    let p = Pipeline::new(cfg).unwrap();
    let source = p.open_source().unwrap();
    let mut opts = RunOptions::new();
    opts.status = false;
    opts.duration = Some(Duration::from_secs(seconds));
    run(&p, source, opts).unwrap();
}

/// Scenario 3 of the validation on the robot `truth`, estimated with `model`.
fn scenario3(truth: Params, model: Params) -> Vec<targets::Check> {
    let mut sc = scenario::all(8.0).swap_remove(2);
    assert_eq!(sc.id, 3);
    sc.true_params = truth;
    let mut sim = Simulator::new(truth, sc.sim).unwrap();
    let d = EstimatorConfig::default();
    let mut est = Estimator::new(model, d).unwrap();
    let mut plain =
        PlainEstimator::new(model, d.pose_source, d.q_sea_sigma, d.q_inclinometer_sigma);
    let (mut samples, mut truths, mut e, mut ep) = (vec![], vec![], vec![], vec![]);
    for _ in 0..sc.samples {
        let s = sim.step();
        e.push(est.step(&s.sample));
        ep.push(plain.step(&s.sample));
        samples.push(s.sample);
        truths.push(s.truth);
    }
    let m = |x: &[uhp_dyn::Estimate]| {
        metrics::compute(&truth, &truths, &samples, x, scenario::SETTLE_S)
    };
    let runs = vec![
        Run {
            variant: Variant::ModelAided,
            pose: d.pose_source,
            metrics: m(&e),
            est: e,
        },
        Run {
            variant: Variant::Plain,
            pose: PoseSource::Fused,
            metrics: m(&ep),
            est: ep,
        },
    ];
    let r = ScenarioResult {
        scenario: sc,
        samples,
        truth: truths,
        dropped: 0,
        runs,
        elapsed: Duration::ZERO,
    };
    targets::checks(&r)
}

fn fitted_from_log(truth: Params) -> Identification {
    let dir = scratch("log");
    record(truth, 40, &dir);
    let p = Pipeline::new(Config::load(std::path::Path::new(CONFIG)).unwrap()).unwrap();
    let samples = samples_from_log(&dir, p.assembler()).unwrap();
    identify(&samples, &Params::default(), &IdentOptions::default()).unwrap()
}

#[test]
fn identification_recovers_the_robot_and_the_force_estimate() {
    let truth = perturbed();
    let r = fitted_from_log(truth);
    let mut identified = vec![];
    for f in &r.fitted {
        let t = fit::get(&truth, fit::index_of(f.name).unwrap());
        let err = (f.value - t).abs() / t.abs().max(1e-12);
        eprintln!(
            "{:<8} truth {t:12.5e} fit {:12.5e} ({:+6.2} %) 1-sigma {:9.2e} {}",
            f.name,
            f.value,
            100.0 * (f.value - t) / t.abs().max(1e-12),
            f.sigma,
            if f.identified {
                "identified"
            } else {
                "not identified"
            }
        );
        if f.identified {
            assert!(
                err <= 0.02,
                "{}: fit {} vs truth {t} ({:.2} %)",
                f.name,
                f.value,
                100.0 * err
            );
            identified.push(f.name);
        }
    }
    // Coulomb friction and every spring stiffness are determined by the excitation.
    for name in ["f_c[0]", "f_c[1]", "k_s[0]", "k_s[1]", "k_s[2]", "k_s[3]"] {
        assert!(
            identified.contains(&name),
            "{name} should be identified: {identified:?}"
        );
    }
    // Viscous friction (1e-7 N m s/rad), the tanh slope and ET's mass (its
    // centre at P_G) have no measurable effect: reported, kept at the prior.
    for name in ["b_m[0]", "b_m[1]", "beta[0]", "beta[1]", "m_et"] {
        let f = r.get(name).unwrap();
        assert!(!f.identified && f.value == f.prior, "{name}: {f:?}");
        assert!(f.note.contains("not identifiable"), "{name}: {}", f.note);
    }
    // The residuals with the fit are down to the sensor noise.
    for (g, n, before, after) in &r.residuals {
        eprintln!("{g}: {n} rows, RMS {before:.4} -> {after:.4}");
        assert!(after < &(0.2 * before), "{g}: {before} -> {after}");
    }
    // The parameter file round-trips through the daemon's loader.
    let dir = scratch("file");
    let file = dir.join("robot-params.toml");
    r.write_toml(&file, "test log").unwrap();
    let cfg_path = dir.join("daemon.toml");
    std::fs::write(&cfg_path, "params_file = \"robot-params.toml\"\n").unwrap();
    let loaded = Config::load(&cfg_path).unwrap();
    assert_eq!(loaded.params, r.params);

    // Force targets of the nominal case, on the perturbed robot.
    let with_fit = scenario3(truth, r.params);
    let with_prior = scenario3(truth, Params::default());
    for (a, b) in with_fit.iter().zip(&with_prior) {
        eprintln!(
            "{}: {:.3} {} with the fit, {:.3} with Table 1 (target <= {})",
            a.metric, a.ours, a.unit, b.ours, a.target
        );
    }
    assert!(with_fit.iter().all(|c| c.met()), "{with_fit:#?}");
    assert!(
        with_prior.iter().any(|c| !c.met()),
        "the perturbed robot must miss a target with Table 1, else this test proves nothing"
    );
}

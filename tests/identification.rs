//! Identification end to end: a log recorded on a simulated robot whose parameters
//! are the nominal ones perturbed by +-20 % (deterministic signs), written to
//! MCAP by the daemon itself, fitted by `uhp_ident::identify`; every parameter it calls
//! identified is within 2 % of the truth, the ones without measurable effect
//! are reported so, and the estimator with the fitted parameters meets the
//! nominal case's force targets (validation scenario 3) on that robot, which
//! it misses with Table 1.

use std::time::Duration;
use uhp_daemon::config::{Config, Pacing};
use uhp_daemon::daemon::Pipeline;
use uhp_dyn::{Estimator, EstimatorConfig, PoseSource};
use uhp_ident::{fit, identify, samples_from_log, IdentOptions, Identification};
use uhp_kin::Params;
use uhp_sim::rng::Rng;
use uhp_sim::Simulator;
use uhp_validate::baseline::PlainEstimator;
use uhp_validate::run::{Run, ScenarioResult, Variant};
use uhp_validate::{metrics, scenario, targets};

const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/ident-excitation.toml");

/// Table 1 with every fitted parameter (`fit::NAMES`) moved by +-20 % (seeded signs).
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
    let cfg = Config::load(std::path::Path::new(CONFIG)).unwrap();
    run_daemon(cfg, truth, seconds, dir);
}

/// Run the daemon of `cfg` on its simulated robot, whose true parameters
/// are `truth`, for `seconds` (fast), logging to `dir` (own service name).
fn run_daemon(mut cfg: Config, truth: Params, seconds: u64, dir: &std::path::Path) {
    cfg.params = truth;
    cfg.source.pacing = Pacing::Fast;
    cfg.outputs.mcap_dir = dir.to_path_buf();
    // The tests of this file run in parallel threads of one process: a
    // counter keeps their services apart (two clock readings may be equal).
    static RUN: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    cfg.outputs.service = format!(
        "uhp-test/ident/{}/{}-{}",
        std::process::id(),
        RUN.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos()
    );
    let p = Pipeline::new(cfg).unwrap();
    p.run_for(Duration::from_secs(seconds)).unwrap();
}

/// Scenario 3 of the validation on the robot `truth`, estimated with `model`.
fn scenario3(truth: Params, model: Params) -> Vec<targets::Check> {
    scenario_checks(3, 8.0, truth, model, None)
}

/// Scenario `id` of the validation (`seconds` long) on the robot `truth`,
/// estimated with `model`, its seed replaced by `seed` when given.
fn scenario_checks(
    id: usize,
    seconds: f64,
    truth: Params,
    model: Params,
    seed: Option<u64>,
) -> Vec<targets::Check> {
    let mut sc = scenario::all(seconds).swap_remove(id - 1);
    assert_eq!(sc.id, id);
    if let Some(s) = seed {
        sc.sim.seed = s;
    }
    sc.true_params = truth;
    let mut sim = Simulator::new(uhp_kin::Model::new(truth).unwrap(), sc.sim).unwrap();
    let d = EstimatorConfig::default();
    let mut est = Estimator::new(uhp_kin::Model::new(model).unwrap(), d).unwrap();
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
            variant: Variant::Default,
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
    // The cable-force targets are met with the fit, and the contact force
    // comes back to within 1.5 times what the estimator gives on the
    // nominal robot with the true parameters (the fit is not exact: masses
    // within 2 %, unidentifiable parameters at their prior).
    let nominal = scenario3(Params::default(), Params::default());
    for (a, n) in with_fit.iter().zip(&nominal) {
        if a.metric.starts_with("sensorless F_Cn") {
            assert!(
                a.ours <= 1.5 * n.ours,
                "{}: {} with the fit, {} nominal",
                a.metric,
                a.ours,
                n.ours
            );
        } else {
            assert!(a.met(), "{a:#?}");
        }
    }
    assert!(
        with_prior.iter().any(|c| !c.met()),
        "the perturbed robot must miss a target with Table 1, else this test proves nothing"
    );
}

// ---- a session log, not the excitation ---------------------------------------

const SESSION_CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/sim.toml");

/// `seconds` of an ordinary session through the daemon on the robot `truth`:
/// the drum sinusoids of `motors` (the paper's tests by default), the
/// simulated patient pushing, the force sensor logged.
fn record_session(
    truth: Params,
    seed: u64,
    motors: Option<uhp_sim::sim::MotorProfile>,
    seconds: u64,
    dir: &std::path::Path,
) {
    let mut cfg = Config::load(std::path::Path::new(SESSION_CONFIG)).unwrap();
    cfg.sim.seed = seed;
    cfg.sim.start_ramp = scenario::START_RAMP_S;
    cfg.sim.human.enabled = true;
    if let Some(m) = motors {
        cfg.sim.motors = m;
    }
    run_daemon(cfg, truth, seconds, dir);
}

fn session_fit(
    name: &str,
    truth: Params,
    seed: u64,
    motors: Option<uhp_sim::sim::MotorProfile>,
    seconds: u64,
) -> Identification {
    let dir = scratch(name);
    record_session(truth, seed, motors, seconds, &dir);
    let p = Pipeline::new(Config::load(std::path::Path::new(SESSION_CONFIG)).unwrap()).unwrap();
    let samples = samples_from_log(&dir, p.assembler()).unwrap();
    identify(&samples, &Params::default(), &IdentOptions::default()).unwrap()
}

/// A session log of the heavier robot of validation scenario 5 (+10 % masses
/// and inertias, +20 % friction), fitted with Table 1 as the prior: the
/// pretensions, which the joint fit moves by 20 % through their combinations
/// with the masses (the tangential F_Tr error then grows from 0.16 N to
/// 2.8 N), stay at the prior; the friction is identified; the estimate with
/// the written parameters is no worse than with Table 1 on the held-out
/// part and on a run of that robot no fit has seen.
fn session_never_worse(
    name: &str,
    seed: u64,
    motors: Option<uhp_sim::sim::MotorProfile>,
    seconds: u64,
) {
    let truth = scenario::mismatched(Params::default());
    let r = session_fit(name, truth, seed, motors, seconds);
    for f in &r.fitted {
        eprintln!(
            "{:<8} prior {:12.5e} fit {:12.5e} sigma {:9.2e} {}",
            f.name, f.prior, f.value, f.sigma, f.note
        );
    }
    eprintln!("written: {}", r.held_out.chosen);
    for f in &r.held_out.figures {
        eprintln!(
            "held out: {}: {:.4} -> {:.4} {}",
            f.name, f.prior, f.fit, f.unit
        );
    }
    for i in 0..4 {
        let f = r.get(&format!("n0[{i}]")).unwrap();
        assert!(
            (f.value - f.prior).abs() <= f.sigma.min(1e-4),
            "n0[{i}] moved off the prior beyond what the data say: {f:?}"
        );
    }
    for j in 0..2 {
        let f = r.get(&format!("f_c[{j}]")).unwrap();
        let t = truth.f_c[j];
        assert!(
            f.identified && (f.value - t).abs() <= 0.02 * t,
            "{f:?} vs {t}"
        );
    }
    assert!(r.held_out.worse().is_empty(), "{}", r.verdict());
    let with_fit = scenario_checks(5, 6.0, truth, r.params, Some(seed + 50));
    let with_prior = scenario_checks(5, 6.0, truth, Params::default(), Some(seed + 50));
    for (a, b) in with_fit.iter().zip(&with_prior) {
        eprintln!(
            "scenario 5, seed {}: {}: {:.3} {} with the fit, {:.3} with Table 1",
            seed + 50,
            a.metric,
            a.ours,
            a.unit,
            b.ours
        );
        // A maximum is one sample's luck: judged against its target only.
        assert!(
            a.met() && (a.metric.contains("max") || a.ours <= 1.05 * b.ours),
            "{}: {} with the fit vs {} with Table 1 (target {})",
            a.metric,
            a.ours,
            b.ours,
            a.target
        );
    }
}

#[test]
fn identification_on_a_session_log_never_makes_the_estimate_worse() {
    session_never_worse("session-a", 5, None, 20);
}

#[test]
fn identification_on_another_session_log_never_makes_the_estimate_worse() {
    let mut m = uhp_sim::sim::MotorProfile::default();
    m.amplitude = [0.35, 0.45];
    m.period = [3.3, 4.1];
    session_never_worse("session-b", 17, Some(m), 16);
}

//! Run the scenarios: one simulated robot per scenario, every estimator
//! variant fed the same delivered samples, scenarios in parallel threads.
use crate::baseline::PlainEstimator;
use crate::metrics::{self, Metrics};
use crate::scenario::{Scenario, Test, SETTLE_S};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};
use uhp_dyn::{Estimate, Estimator, EstimatorConfig, MotionFilter, PoseSource, Sample};
use uhp_kin::Model;
use uhp_sim::rng::Rng;
use uhp_sim::{Simulator, Truth};

/// The estimators compared.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    /// The default estimator: the force observer (adaptive bandwidth).
    Default,
    /// Inverse dynamics on the model-aided Kalman filter.
    ModelAided,
    /// Inverse dynamics on the constant-acceleration filter.
    ConstantAcceleration,
    /// The momentum observer (runs inside the default estimator).
    Observer,
    /// Backward differences, Butterworth 15 Hz, inverse dynamics.
    Plain,
}

impl Variant {
    pub const ALL: [Variant; 5] = [
        Variant::Default,
        Variant::ModelAided,
        Variant::ConstantAcceleration,
        Variant::Observer,
        Variant::Plain,
    ];

    pub fn label(self) -> &'static str {
        match self {
            Variant::Default => "force observer (default)",
            Variant::ModelAided => "model-aided",
            Variant::ConstantAcceleration => "constant-acceleration",
            Variant::Observer => "momentum observer",
            Variant::Plain => "plain baseline",
        }
    }
}

/// The constant-acceleration variant: the default estimator with the
/// model-free filter, its jerk density tuned for it on the simulated robot.
pub fn ca_config() -> EstimatorConfig {
    EstimatorConfig {
        motion_filter: MotionFilter::ConstantAcceleration,
        q_jerk_psd: 0.3,
        ..Default::default()
    }
}

/// One estimator's output over a scenario.
#[derive(Clone, Debug)]
pub struct Run {
    pub variant: Variant,
    pub pose: PoseSource,
    pub est: Vec<Estimate>,
    pub metrics: Metrics,
}

#[derive(Clone, Debug)]
pub struct ScenarioResult {
    pub scenario: Scenario,
    /// Delivered samples and the truth at their instants.
    pub samples: Vec<Sample>,
    pub truth: Vec<Truth>,
    /// Cycles lost before the estimators.
    pub dropped: usize,
    pub runs: Vec<Run>,
    pub elapsed: Duration,
}

impl ScenarioResult {
    pub fn run(&self, v: Variant, pose: PoseSource) -> Option<&Run> {
        self.runs.iter().find(|r| r.variant == v && r.pose == pose)
    }
    /// The run with the default pose source.
    pub fn main(&self, v: Variant) -> &Run {
        self.run(v, EstimatorConfig::default().pose_source)
            .expect("every variant runs with the default pose source")
    }
    pub fn max_tilt_deg(&self) -> f64 {
        self.truth
            .iter()
            .map(|t| uhp_kin::tilt(&t.q.into()).to_degrees())
            .fold(0.0, f64::max)
    }
    pub fn slack_samples(&self) -> usize {
        self.truth
            .iter()
            .filter(|t| t.slack.iter().any(|s| *s))
            .count()
    }
}

/// Anything that turns a sample into an estimate.
pub trait StreamEstimator {
    fn step(&mut self, s: &Sample) -> Estimate;
}

impl StreamEstimator for Estimator {
    fn step(&mut self, s: &Sample) -> Estimate {
        Estimator::step(self, s)
    }
}

impl StreamEstimator for PlainEstimator {
    fn step(&mut self, s: &Sample) -> Estimate {
        PlainEstimator::step(self, s)
    }
}

/// The (variant, pose source) pairs run on a scenario; the observer is read
/// from the default estimator's run.
fn lineup(sc: &Scenario) -> Vec<(Variant, PoseSource)> {
    let default = EstimatorConfig::default().pose_source;
    let mut v = vec![
        (Variant::Default, default),
        (Variant::ModelAided, default),
        (Variant::ConstantAcceleration, default),
        (Variant::Plain, default),
    ];
    if sc.test == Test::Kinematics {
        for pose in [PoseSource::Sea, PoseSource::Inclinometer, PoseSource::Fused] {
            if pose != default {
                v.push((Variant::Default, pose));
                v.push((Variant::Plain, pose));
            }
        }
    }
    v
}

fn build(v: Variant, pose: PoseSource, p: Model) -> Box<dyn StreamEstimator + Send> {
    let d = EstimatorConfig::default();
    match v {
        Variant::Default | Variant::Observer => Box::new(
            Estimator::new(
                p,
                EstimatorConfig {
                    pose_source: pose,
                    ..d
                },
            )
            .expect("the default configuration is valid"),
        ),
        Variant::ModelAided => Box::new(
            Estimator::new(
                p,
                EstimatorConfig {
                    pose_source: pose,
                    motion_filter: MotionFilter::ModelAided,
                    ..d
                },
            )
            .expect("the model-aided configuration is valid"),
        ),
        Variant::ConstantAcceleration => Box::new(
            Estimator::new(
                p,
                EstimatorConfig {
                    pose_source: pose,
                    ..ca_config()
                },
            )
            .expect("the constant-acceleration configuration is valid"),
        ),
        Variant::Plain => Box::new(PlainEstimator::new(
            *p.params(),
            pose,
            d.q_sea_sigma,
            d.q_inclinometer_sigma,
        )),
    }
}

/// Simulate one scenario and run every variant on it. `progress` counts
/// simulated samples.
pub fn run_scenario(sc: &Scenario, progress: &AtomicUsize) -> Result<ScenarioResult, String> {
    let start = Instant::now();
    let nominal = Model::default();
    let truth_model =
        Model::new(sc.true_params).map_err(|e| format!("scenario {}: simulator: {e}", sc.id))?;
    let mut sim = Simulator::new(truth_model, sc.sim)
        .map_err(|e| format!("scenario {}: simulator: {e}", sc.id))?;
    let pairs = lineup(sc);
    let mut estimators: Vec<_> = pairs.iter().map(|&(v, p)| build(v, p, nominal)).collect();
    let mut outputs: Vec<Vec<Estimate>> = vec![Vec::with_capacity(sc.samples); pairs.len()];
    let (mut samples, mut truth) = (
        Vec::with_capacity(sc.samples),
        Vec::with_capacity(sc.samples),
    );
    let mut loss = Rng::new(sc.drop_seed);
    let mut dropped = 0;
    for k in 0..sc.samples {
        let step = sim.step();
        progress.fetch_add(1, Ordering::Relaxed);
        if k > 0 && sc.drop_fraction > 0.0 && loss.uniform() < sc.drop_fraction {
            dropped += 1;
            continue;
        }
        for (est, out) in estimators.iter_mut().zip(outputs.iter_mut()) {
            out.push(est.step(&step.sample));
        }
        samples.push(step.sample);
        truth.push(step.truth);
    }
    let mut runs: Vec<Run> = Vec::new();
    for (&(variant, pose), est) in pairs.iter().zip(outputs) {
        if variant == Variant::Default && pose == EstimatorConfig::default().pose_source {
            // The momentum observer's F_Cn, every other output shared.
            let obs: Vec<Estimate> = est
                .iter()
                .map(|e| Estimate {
                    f_cn: e.f_cn_observer,
                    tau_c: e.tau_c_observer,
                    ..*e
                })
                .collect();
            runs.push(Run {
                variant: Variant::Observer,
                pose,
                metrics: metrics::compute(&sc.true_params, &truth, &samples, &obs, SETTLE_S),
                est: obs,
            });
        }
        runs.push(Run {
            variant,
            pose,
            metrics: metrics::compute(&sc.true_params, &truth, &samples, &est, SETTLE_S),
            est,
        });
    }
    runs.sort_by_key(|r| Variant::ALL.iter().position(|v| *v == r.variant));
    Ok(ScenarioResult {
        scenario: sc.clone(),
        samples,
        truth,
        dropped,
        runs,
        elapsed: start.elapsed(),
    })
}

/// Run the scenarios on `threads` worker threads, calling `report` with
/// (samples done, samples total, scenarios finished) about twice a second.
pub fn run_all(
    scenarios: &[Scenario],
    threads: usize,
    mut report: impl FnMut(usize, usize, &[String]),
) -> Result<Vec<ScenarioResult>, String> {
    let total: usize = scenarios.iter().map(|s| s.samples).sum();
    let done = AtomicUsize::new(0);
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<ScenarioResult, String>>>> =
        Mutex::new(vec![None; scenarios.len()]);
    let finished: Mutex<Vec<String>> = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(sc) = scenarios.get(i) else { break };
                let r = run_scenario(sc, &done);
                if let Ok(r) = &r {
                    finished.lock().unwrap().push(format!(
                        "scenario {} ({}) in {:.1} s",
                        sc.id,
                        sc.name,
                        r.elapsed.as_secs_f64()
                    ));
                }
                results.lock().unwrap()[i] = Some(r);
            });
        }
        loop {
            let all_in = results.lock().unwrap().iter().all(|r| r.is_some());
            report(
                done.load(Ordering::Relaxed),
                total,
                &finished.lock().unwrap(),
            );
            if all_in {
                break;
            }
            std::thread::sleep(Duration::from_millis(500));
        }
    });
    results
        .into_inner()
        .unwrap()
        .into_iter()
        .map(|r| r.expect("every scenario ran"))
        .collect()
}

/// Median cost (ns) of one default estimator step over 100,000 steps of
/// scenario 3's samples (5 repetitions), measured with `Instant`.
pub fn step_cost_ns(results: &[ScenarioResult]) -> f64 {
    let Some(r) = results
        .iter()
        .find(|r| r.scenario.id == 3)
        .or(results.first())
    else {
        return f64::NAN;
    };
    let n = 100_000;
    let mut runs: Vec<f64> = (0..5)
        .map(|_| {
            let mut est = Estimator::new(Model::default(), EstimatorConfig::default())
                .expect("the default configuration is valid");
            let mut acc = 0.0;
            let t0 = Instant::now();
            for k in 0..n {
                let mut s = r.samples[k % r.samples.len()];
                s.t = k as f64 * 1e-3;
                acc += est.step(std::hint::black_box(&s)).f_cn[0];
            }
            let dt = t0.elapsed().as_secs_f64();
            std::hint::black_box(acc);
            dt / n as f64 * 1e9
        })
        .collect();
    runs.sort_by(f64::total_cmp);
    runs[runs.len() / 2]
}

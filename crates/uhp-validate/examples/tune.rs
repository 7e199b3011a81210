//! The score the force observer's constants were chosen by, on the tuning
//! patients (or, with `held`, on the held-out ones):
//!   cargo run --release -p uhp-validate --example tune [held] [BASE_HZ,MAX_HZ,WINDOW_S,THRESHOLD ...]
//! Each configuration is the default with those four settings; none given,
//! the default alone. The score sums, over the targets of docs/validation.md
//! (patients' F_Cn RMSE and x_Cn, noise floor, step, gain and delay to 3 Hz,
//! gain at 8 Hz), log(value / target) where a target is missed: 0 meets all.
use uhp_dyn::EstimatorConfig;
use uhp_validate::sensor::{
    accuracy, frequency_response, noise_floor, patients, simulate, step_response, Patient, Sensor,
};

/// How far a value misses a target it must stay below (0 when it meets it).
fn miss(value: f64, target: f64) -> f64 {
    (value / target).max(1.0).ln()
}

fn score(s: Sensor, patients: &[Patient]) -> (f64, String) {
    let samples = 12_000;
    let (mut score, mut out) = (0.0, String::new());
    for (i, p) in patients.iter().enumerate() {
        let (e, t) = simulate(p.sim, s, samples);
        let a = accuracy(s, &e, &t);
        let target = match (i, p.label.starts_with("target")) {
            (0, _) => 0.15,
            (_, true) => 0.5,
            _ => 0.3,
        };
        score += miss(a.f_cn_rmse, target) + miss(a.x_cn_mm, 0.1);
        out += &format!(" {:5.2}", a.f_cn_rmse);
    }
    // Seeds that the report's characterization does not use.
    let noise = noise_floor(s, 2, samples);
    let step = step_response(s, 23);
    score += miss(noise, 0.15) + miss(step.rise_90_ms, 50.0) + miss(step.overshoot.max(1e-9), 0.1);
    out += &format!(
        " | noise {noise:.2} | step {:.0} ms {:.0} % |",
        step.rise_90_ms,
        step.overshoot * 100.0
    );
    for p in &frequency_response(&[s], 0, 15)[0] {
        if p.hz <= 3.0 {
            score +=
                (p.gain / 1.1).max(0.9 / p.gain).max(1.0).ln() + miss(p.delay_ms.abs(), 20.0) / 4.0;
        }
        if p.hz == 8.0 {
            score += miss(0.7, p.gain);
        }
        if [1.0, 3.0, 5.0, 8.0].contains(&p.hz) {
            out += &format!(" {} Hz {:.2}/{:.0} ms", p.hz, p.gain, p.delay_ms);
        }
    }
    (score, out)
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let held = args.first().is_some_and(|a| a == "held");
    if held {
        args.remove(0);
    }
    let patients = patients(!held);
    for p in &patients {
        println!("# {}", p.label);
    }
    let d = EstimatorConfig::default();
    let mut configs = vec![d];
    for a in &args {
        let v: Vec<f64> = a.split(',').map(|x| x.parse().expect("a number")).collect();
        assert_eq!(v.len(), 4, "BASE_HZ,MAX_HZ,WINDOW_S,THRESHOLD");
        configs.push(EstimatorConfig {
            force_bandwidth_hz: v[0],
            force_bandwidth_max_hz: v[1],
            force_lag_window: v[2],
            force_lag_threshold: v[3],
            ..d
        });
    }
    for c in configs {
        let (sc, out) = score(Sensor::Custom(c, false), &patients);
        println!(
            "{sc:6.2}  {} {} {} {} |{out}",
            c.force_bandwidth_hz,
            c.force_bandwidth_max_hz,
            c.force_lag_window,
            c.force_lag_threshold
        );
    }
}

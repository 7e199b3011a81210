//! The virtual force sensor's characterization: frequency response of the
//! estimated observable F_Cn against the true one, the response to a 10 N
//! step, the noise floor, the noise-against-bandwidth curve of the force
//! observer, and the F_Cn error on patients the tuning never saw.
//!
//! Everything runs on the simulated robot with its default sensor models and
//! no force sensor (the estimators never see F_Cn).
use std::f64::consts::PI;
use std::fmt::Write;
use std::path::Path;
use uhp_dyn::{Estimate, Estimator, EstimatorConfig, MotionFilter};
use uhp_plot::{self as plot, Panel, Series, PALETTE};
use uhp_sim::patient::{ForceKind, PatientForce};
use uhp_sim::{SimConfig, Simulator, Truth};

/// The estimators characterized; the momentum observer is read from the
/// default estimator's run.
// Copy and small in number: the custom configuration's size does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Sensor {
    /// The default estimator (the force observer with its adaptive bandwidth).
    Default,
    /// The model-aided Kalman filter and inverse dynamics.
    ModelAided,
    /// The momentum observer inside the default estimator.
    Observer,
    /// `MotionFilter::ForceObserver` at this fixed bandwidth (Hz).
    ForceObserver(f64),
    /// Any configuration; `true` reads the momentum observer's output.
    Custom(EstimatorConfig, bool),
}

impl Sensor {
    pub fn label(&self) -> String {
        match self {
            Sensor::Default => "default (force observer)".into(),
            Sensor::ModelAided => "model-aided".into(),
            Sensor::Observer => "momentum observer".into(),
            Sensor::ForceObserver(bw) => format!("force observer fixed at {bw} Hz"),
            Sensor::Custom(..) => "custom".into(),
        }
    }

    fn config(&self) -> EstimatorConfig {
        match self {
            Sensor::Default | Sensor::Observer => EstimatorConfig::default(),
            Sensor::ModelAided => EstimatorConfig {
                motion_filter: MotionFilter::ModelAided,
                ..Default::default()
            },
            Sensor::ForceObserver(bw) => EstimatorConfig {
                motion_filter: MotionFilter::ForceObserver,
                force_bandwidth_hz: *bw,
                force_bandwidth_max_hz: *bw,
                ..Default::default()
            },
            Sensor::Custom(c, _) => *c,
        }
    }

    fn f_cn(&self, e: &Estimate) -> [f64; 3] {
        match self {
            Sensor::Observer | Sensor::Custom(_, true) => e.f_cn_observer,
            _ => e.f_cn,
        }
    }
}

/// Samples left out at the start of every run (filters and patient settle).
const SETTLE: usize = 2000;

/// Simulate `samples` after the settling time, estimating without a force
/// sensor; the estimates and truth after settling.
pub fn simulate(sim: SimConfig, sensor: Sensor, samples: usize) -> (Vec<Estimate>, Vec<Truth>) {
    let p = uhp_kin::Model::default();
    let mut s = Simulator::new(p, sim).expect("characterization scenarios are valid");
    let mut e = Estimator::new(p, sensor.config()).expect("characterization configs are valid");
    let (mut est, mut truth) = (Vec::with_capacity(samples), Vec::with_capacity(samples));
    for k in 0..SETTLE + samples {
        let mut st = s.step();
        st.sample.f_cn = None;
        let x = e.step(&st.sample);
        if k >= SETTLE {
            est.push(x);
            truth.push(st.truth);
        }
    }
    (est, truth)
}

/// A free handle (no pull), the drums on their default sinusoids, and the
/// given force.
fn forced(seed: u64, force: PatientForce) -> SimConfig {
    let mut c = SimConfig {
        seed,
        start_ramp: 1.0,
        patient_force: force,
        ..Default::default()
    };
    c.human.enabled = false;
    c
}

/// One frequency of a response.
#[derive(Clone, Copy, Debug)]
pub struct FreqPoint {
    pub hz: f64,
    pub gain: f64,
    /// -phase / (2 pi f) (ms).
    pub delay_ms: f64,
}

/// The multisine's frequencies: on the 1/T grid of the 20 s window, none at
/// the drums' 0.2 Hz.
pub const FREQUENCIES: [f64; 14] = [
    0.1, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0,
];
const WINDOW: usize = 20_000;

/// The response of each sensor to a multisine force of 3 N per component
/// along `axis` (0 = x, 1 = y): the DFT of the estimated observable F_Cn
/// over that of the true one, at each frequency.
pub fn frequency_response(sensors: &[Sensor], axis: usize, seed: u64) -> Vec<Vec<FreqPoint>> {
    let mut force = PatientForce {
        kind: ForceKind::Multisine,
        ..Default::default()
    };
    force.amplitude[axis] = 3.0;
    for (k, f) in FREQUENCIES.iter().enumerate() {
        // Schroeder-like phases keep the crest factor low.
        force.components[k] = [*f, 1.0, PI * (k * k) as f64 / FREQUENCIES.len() as f64];
    }
    let mut out = Vec::new();
    let mut cache: Option<(Vec<Estimate>, Vec<Truth>)> = None;
    for s in sensors {
        // The default and the momentum observer share one run.
        let run = match (s, &cache) {
            (Sensor::Observer, Some(c)) => c.clone(),
            _ => {
                let r = simulate(forced(seed, force), *s, WINDOW);
                cache = Some(r.clone());
                r
            }
        };
        let (est, truth) = run;
        let y: Vec<f64> = est.iter().map(|e| s.f_cn(e)[axis]).collect();
        let x: Vec<f64> = truth.iter().map(|t| t.f_cn_observable[axis]).collect();
        out.push(
            FREQUENCIES
                .iter()
                .map(|&hz| {
                    let (h_re, h_im) = ratio(dft(&y, hz), dft(&x, hz));
                    FreqPoint {
                        hz,
                        gain: h_re.hypot(h_im),
                        delay_ms: -h_im.atan2(h_re) / (2.0 * PI * hz) * 1e3,
                    }
                })
                .collect(),
        );
    }
    out
}

/// The DFT of samples at 1 kHz at one frequency.
fn dft(v: &[f64], hz: f64) -> (f64, f64) {
    v.iter().enumerate().fold((0.0, 0.0), |(re, im), (i, x)| {
        let (s, c) = (2.0 * PI * hz * i as f64 * 1e-3).sin_cos();
        (re + x * c, im - x * s)
    })
}

fn ratio(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    let d = b.0 * b.0 + b.1 * b.1;
    ((a.0 * b.0 + a.1 * b.1) / d, (a.1 * b.0 - a.0 * b.1) / d)
}

/// The response to a 10 N step, averaged over the steps of a train.
#[derive(Clone, Copy, Debug)]
pub struct StepStats {
    /// From the step to 90 % of the true level (ms).
    pub rise_90_ms: f64,
    /// Largest excess over the true level, relative.
    pub overshoot: f64,
    /// From the step until the response stays within 5 % (ms).
    pub settling_ms: f64,
}

/// 10 N steps along x, 1 s on and 1 s off with 1 ms edges: the mean of the
/// estimated observable F_Cn over the rising edges against the mean truth.
pub fn step_response(sensor: Sensor, seed: u64) -> StepStats {
    let force = PatientForce {
        kind: ForceKind::Steps,
        amplitude: [10.0, 0.0, 0.0],
        step_on: 1.0,
        step_off: 1.0,
        step_rise: 1e-3,
        // The first edge falls after the settling time, on a sample.
        step_delay: (SETTLE as f64 + 500.0) * 1e-3,
        ..Default::default()
    };
    let steps = 8;
    let (est, truth) = simulate(forced(seed, force), sensor, 500 + steps * 2000);
    let n = 600;
    let (mut e, mut t) = (vec![0.0; n], vec![0.0; n]);
    for k in 0..steps {
        let at = 500 + k * 2000;
        // Relative to the level just before the edge (the drums move it).
        let (e0, t0) = (
            sensor.f_cn(&est[at - 1])[0],
            truth[at - 1].f_cn_observable[0],
        );
        for i in 0..n {
            e[i] += (sensor.f_cn(&est[at + i])[0] - e0) / steps as f64;
            t[i] += (truth[at + i].f_cn_observable[0] - t0) / steps as f64;
        }
    }
    let level = t[n - 1];
    let rel: Vec<f64> = e.iter().map(|v| v / level).collect();
    let rise = rel.iter().position(|v| *v >= 0.9).unwrap_or(n);
    let settle = rel
        .iter()
        .rposition(|v| (v - 1.0).abs() > 0.05)
        .map_or(0, |i| i + 1);
    StepStats {
        rise_90_ms: rise as f64,
        overshoot: (rel.iter().cloned().fold(f64::MIN, f64::max) - 1.0).max(0.0),
        settling_ms: settle as f64,
    }
}

/// RMS of the error of the estimated against the true observable F_Cn (N)
/// and mean x_Cn error (mm), over a run; also the plain SEA kinematics'
/// x_Cn error (mm).
#[derive(Clone, Copy, Debug)]
pub struct Accuracy {
    pub f_cn_rmse: f64,
    pub x_cn_mm: f64,
    pub force_rms: f64,
}

pub fn accuracy(sensor: Sensor, est: &[Estimate], truth: &[Truth]) -> Accuracy {
    let (mut e2, mut f2, mut xe, mut n) = (0.0, 0.0, 0.0, 0usize);
    for (e, t) in est.iter().zip(truth) {
        let f = sensor.f_cn(e);
        let d: f64 = (0..3).map(|j| (f[j] - t.f_cn_observable[j]).powi(2)).sum();
        let dx: f64 = (0..3).map(|j| (e.x_cn[j] - t.x_cn[j]).powi(2)).sum();
        if d.is_finite() && dx.is_finite() {
            e2 += d;
            xe += dx.sqrt();
            f2 += t.f_cn_observable.iter().map(|v| v * v).sum::<f64>();
            n += 1;
        }
    }
    let n = n.max(1) as f64;
    Accuracy {
        f_cn_rmse: (e2 / n).sqrt(),
        x_cn_mm: xe / n * 1e3,
        force_rms: (f2 / n).sqrt(),
    }
}

/// Mean x_Cn error (mm) of the plain SEA kinematics (Eqs. 5-6 on the
/// measured drums and potentiometers, no filter) over the run that
/// [`simulate`] makes of `sim`.
pub fn plain_sea_x_cn_mm(sim: SimConfig, samples: usize) -> f64 {
    let p = uhp_kin::Model::default();
    let mut s = Simulator::new(p, sim).expect("characterization scenarios are valid");
    let (mut sum, mut n) = (0.0, 0usize);
    for k in 0..SETTLE + samples {
        let st = s.step();
        if k < SETTLE {
            continue;
        }
        let (q_m, d_ab) = (st.sample.q_m.into(), st.sample.d_ab.into());
        let x_cn = uhp_kin::sea_forward_kinematics(p.params(), &q_m, &d_ab)
            .and_then(|x_tr| uhp_kin::x_cn_from_x_tr(p.params(), &x_tr));
        if let Ok(x) = x_cn {
            sum += (0..3)
                .map(|j| (x[j] - st.truth.x_cn[j]).powi(2))
                .sum::<f64>()
                .sqrt();
            n += 1;
        }
    }
    sum / n.max(1) as f64 * 1e3
}

/// The noise floor: scenario 1's robot (drums moving, no contact force).
pub fn noise_floor(sensor: Sensor, seed: u64, samples: usize) -> f64 {
    let (est, truth) = simulate(forced(seed, PatientForce::default()), sensor, samples);
    accuracy(sensor, &est, &truth).f_cn_rmse
}

/// A patient scenario: its label and its simulator settings.
pub struct Patient {
    pub label: String,
    pub sim: SimConfig,
}

fn pull(seed: u64) -> SimConfig {
    let mut c = SimConfig {
        seed,
        start_ramp: 1.0,
        ..Default::default()
    };
    c.human.enabled = true;
    c
}

/// The patients of a split: `tuning` (what the constants were chosen on)
/// or held out (other seeds, bands, target periods).
pub fn patients(tuning: bool) -> Vec<Patient> {
    let (seeds, periods, osc, band): (&[u64], &[f64], &[f64], [f64; 2]) = if tuning {
        (&[3, 21], &[7.0, 1.5], &[0.5, 0.3, 0.2], [0.0, 3.0])
    } else {
        (
            &[41, 42],
            &[5.0, 2.2, 1.0],
            &[0.4, 0.27, 0.18, 0.15],
            [0.3, 2.5],
        )
    };
    let mut out = Vec::new();
    for &period in periods {
        let mut c = pull(seeds[0]);
        c.human.period = period;
        out.push(Patient {
            label: format!("pull, target period {period} s, seed {}", seeds[0]),
            sim: c,
        });
    }
    for &period in osc {
        let mut c = pull(seeds[1]);
        c.human.period = period;
        c.human.amplitude = [0.004, 0.004, 0.0];
        c.human.variation = 0.0;
        out.push(Patient {
            label: format!(
                "target oscillating at {:.1} Hz (4 mm), seed {}",
                1.0 / period,
                seeds[1]
            ),
            sim: c,
        });
    }
    for &seed in seeds {
        // 25 N rms in the plane (17.7 N per axis) from a patient who holds
        // the handle: the pull toward the resting point stays on.
        let mut c = pull(seed);
        c.human.amplitude = [0.0; 3];
        c.human.variation = 0.0;
        c.patient_force = PatientForce {
            kind: ForceKind::Random,
            amplitude: [17.68, 17.68, 0.0],
            band,
            seed,
            ..Default::default()
        };
        out.push(Patient {
            label: format!(
                "random force {}-{} Hz, 25 N rms, handle held, seed {seed}",
                band[0], band[1]
            ),
            sim: c,
        });
    }
    out
}

/// Every figure and table of the characterization.
pub struct Characterization {
    pub sensors: Vec<Sensor>,
    /// Per axis, per sensor.
    pub response: [Vec<Vec<FreqPoint>>; 2],
    pub steps: Vec<StepStats>,
    pub noise: Vec<f64>,
    /// (bandwidth Hz, noise floor N, gain at 3 Hz, delay at 2 Hz ms) of the
    /// force observer.
    pub curve: Vec<(f64, f64, f64, f64)>,
    /// (patient label, per sensor accuracy), held-out patients.
    pub held_out: Vec<(String, Vec<Accuracy>)>,
    /// The plain SEA kinematics' mean x_Cn error (mm) on each held-out patient.
    pub held_out_sea_x_cn_mm: Vec<f64>,
    pub tuning: Vec<(String, Vec<Accuracy>)>,
}

/// The force observer's bandwidths of the noise-against-bandwidth curve.
pub const CURVE_HZ: [f64; 6] = [3.0, 4.5, 6.0, 8.0, 12.0, 16.0];

/// Run it all; `seconds` per patient run (12 for the report).
pub fn characterize(seconds: f64) -> Characterization {
    let sensors = vec![
        Sensor::Default,
        Sensor::Observer,
        Sensor::ModelAided,
        // The default's pattern held at its base: what the adaptation adds.
        Sensor::ForceObserver(EstimatorConfig::default().force_bandwidth_hz),
    ];
    let samples = (seconds * 1000.0) as usize;
    let response = [
        frequency_response(&sensors, 0, 11),
        frequency_response(&sensors, 1, 12),
    ];
    let steps = sensors.iter().map(|s| step_response(*s, 13)).collect();
    let noise = sensors
        .iter()
        .map(|s| noise_floor(*s, 1, samples))
        .collect();
    let curve = CURVE_HZ
        .iter()
        .map(|&bw| {
            let s = Sensor::ForceObserver(bw);
            let r = &frequency_response(&[s], 0, 14)[0];
            let at = |hz: f64| r.iter().find(|p| p.hz == hz).copied().expect("on the grid");
            (
                bw,
                noise_floor(s, 1, samples),
                at(3.0).gain,
                at(2.0).delay_ms,
            )
        })
        .collect();
    let run_patients = |tuning: bool| {
        patients(tuning)
            .into_iter()
            .map(|p| {
                let acc = sensors
                    .iter()
                    .map(|s| {
                        let (est, truth) = simulate(p.sim, *s, samples);
                        accuracy(*s, &est, &truth)
                    })
                    .collect();
                (p.label, acc)
            })
            .collect()
    };
    let (held_out, tuning, held_out_sea_x_cn_mm) = std::thread::scope(|sc| {
        let h = sc.spawn(|| {
            let sea: Vec<f64> = patients(false)
                .into_iter()
                .map(|p| plain_sea_x_cn_mm(p.sim, samples))
                .collect();
            (run_patients(false), sea)
        });
        let t = run_patients(true);
        let (h, sea) = h.join().expect("the held-out runs do not panic");
        (h, t, sea)
    });
    Characterization {
        response,
        steps,
        noise,
        curve,
        held_out,
        held_out_sea_x_cn_mm,
        tuning,
        sensors,
    }
}

/// The frequency-response figure: gain and delay against frequency.
pub fn figure(c: &Characterization, dir: &Path) -> Result<String, String> {
    let name = "force-sensor-response.png";
    let series = |axis: usize, delay: bool| -> Vec<Series> {
        c.sensors
            .iter()
            .zip(&c.response[axis])
            .enumerate()
            .map(|(i, (s, pts))| Series {
                label: format!("{} ({})", s.label(), ["x", "y"][axis]),
                color: PALETTE[(2 * i + axis) % PALETTE.len()],
                points: pts
                    .iter()
                    .map(|p| (p.hz, if delay { p.delay_ms } else { p.gain }))
                    .collect(),
            })
            .collect()
    };
    let panels = [
        Panel {
            title:
                "gain |F_est / F_true| of the observable F_Cn (multisine force, 3 N per component)"
                    .into(),
            y_label: "gain".into(),
            series: [series(0, false), series(1, false)].concat(),
        },
        Panel {
            title: "delay -phase / (2 pi f)".into(),
            y_label: "delay (ms)".into(),
            series: [series(0, true), series(1, true)].concat(),
        },
    ];
    plot::figure_with_x(
        &dir.join(name),
        "The virtual force sensor's frequency response",
        &panels,
        1100,
        "frequency (Hz)",
    )?;
    Ok(name.into())
}

/// The report section.
/// One row of the sensor's targets: what, the target, the default's figure,
/// and whether it meets it.
pub struct TargetRow {
    pub what: String,
    pub target: &'static str,
    pub value: String,
    pub met: bool,
}

/// The virtual force sensor's targets for sensor `i` of the
/// characterization: the response, step and noise runs (seeds no constant
/// was chosen on) and the held-out patients.
pub fn target_rows(c: &Characterization, i: usize) -> Vec<TargetRow> {
    let step = c.steps[i];
    let worst = |prefix: &str, f: fn(&Accuracy) -> f64| {
        c.held_out
            .iter()
            .filter(|(label, _)| label.starts_with(prefix))
            .map(|(label, acc)| (f(&acc[i]), label.clone()))
            .fold(
                (f64::MIN, String::new()),
                |a, b| if b.0 > a.0 { b } else { a },
            )
    };
    let (random, _) = worst("random", |a| a.f_cn_rmse);
    let (osc, osc_at) = worst("target oscillating", |a| a.f_cn_rmse);
    let (x_cn, x_at) = worst("target oscillating", |a| a.x_cn_mm);
    let sea_ratio = c
        .held_out
        .iter()
        .zip(&c.held_out_sea_x_cn_mm)
        .map(|((_, acc), sea)| acc[i].x_cn_mm / sea)
        .fold(f64::MIN, f64::max);
    vec![
        TargetRow {
            what: "10 N step: 90 % rise".into(),
            target: "<= 50 ms",
            value: format!("{:.0} ms", step.rise_90_ms),
            met: step.rise_90_ms <= 50.0,
        },
        TargetRow {
            what: "noise floor".into(),
            target: "<= 0.15 N",
            value: format!("{:.3} N", c.noise[i]),
            met: c.noise[i] <= 0.15,
        },
        TargetRow {
            what: "held-out random patient force, worst".into(),
            target: "<= 0.30 N",
            value: format!("{random:.2} N"),
            met: random <= 0.3,
        },
        TargetRow {
            what: "held-out oscillating target, worst F_Cn".into(),
            target: "<= 0.5 N",
            value: format!(
                "{osc:.2} N ({})",
                osc_at.trim_start_matches("target oscillating at ")
            ),
            met: osc <= 0.5,
        },
        TargetRow {
            what: "held-out oscillating target, worst x_Cn".into(),
            target: "<= 0.10 mm",
            value: format!(
                "{x_cn:.3} mm ({})",
                x_at.trim_start_matches("target oscillating at ")
            ),
            met: x_cn <= 0.1,
        },
        TargetRow {
            what: "held-out patients, x_Cn against the plain SEA kinematics".into(),
            target: "below it in every one",
            value: format!("at most {sea_ratio:.2} times it"),
            met: sea_ratio < 1.0,
        },
    ]
}

pub fn markdown(c: &Characterization, figure: &str) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "## The virtual force sensor\n");
    let _ = writeln!(
        o,
        "How the estimated observable F_Cn follows the true one, measured on the simulated robot \
        with the sensors of docs/model.md Sec. 9 and no force sensor. The handle is free (no pull); the drums run \
        their default sinusoids. Every run leaves out its first {} s.\n",
        SETTLE as f64 / 1000.0
    );
    let _ = writeln!(
        o,
        "**Targets**, from the runs below (the response, step and noise runs use seeds no \
        constant was chosen on; the patients are the held-out ones). docs/model.md Sec. 8.1 \
        computes why some cannot be met together by any estimator that reads these sensors.\n"
    );
    let rows: Vec<Vec<TargetRow>> = (0..c.sensors.len()).map(|i| target_rows(c, i)).collect();
    let _ = write!(o, "| what | target |");
    for s in &c.sensors {
        let _ = write!(o, " {} |", s.label());
    }
    let _ = writeln!(o, "\n|---|---|{}", "---|".repeat(c.sensors.len()));
    for (k, first) in rows[0].iter().enumerate() {
        let _ = write!(o, "| {} | {} |", first.what, first.target);
        for r in &rows {
            let r = &r[k];
            let _ = write!(
                o,
                " {}{} |",
                r.value,
                if r.met { "" } else { " (**missed**)" }
            );
        }
        let _ = writeln!(o);
    }
    let _ = writeln!(o);
    let _ = writeln!(
        o,
        "**Frequency response** (figure below): a multisine force of 3 N per component at the \
        listed frequencies along x (seed 11), then along y (seed 12); gain and phase are the DFT \
        of the estimate over the DFT of the truth over a 20 s window; the delay is -phase / (2 pi f).\n"
    );
    let _ = writeln!(o, "![frequency response](figures/{figure})\n");
    let _ = write!(o, "| f (Hz) |");
    for s in &c.sensors {
        let _ = write!(o, " {} gain x / y | delay x / y (ms) |", s.label());
    }
    let _ = writeln!(o);
    let _ = writeln!(o, "|---|{}", "---|---|".repeat(c.sensors.len()));
    for (k, hz) in FREQUENCIES.iter().enumerate() {
        let _ = write!(o, "| {hz} |");
        for i in 0..c.sensors.len() {
            let (x, y) = (c.response[0][i][k], c.response[1][i][k]);
            let _ = write!(
                o,
                " {:.2} / {:.2} | {:.0} / {:.0} |",
                x.gain, y.gain, x.delay_ms, y.delay_ms
            );
        }
        let _ = writeln!(o);
    }
    let _ = writeln!(
        o,
        "\n**Step and noise floor.** The step: 10 N along x, 1 s on and 1 s off with 1 ms edges, \
        the mean response over 8 rising edges (seed 13), each relative to the level just before \
        it. The noise floor: RMS of the estimated F_Cn with no contact force (scenario 1's robot, \
        seed 1).\n"
    );
    let _ = writeln!(
        o,
        "| sensor | 90 % rise (ms) | overshoot | settling to 5 % (ms) | noise floor (N RMS) |"
    );
    let _ = writeln!(o, "|---|---|---|---|---|");
    for ((s, st), n) in c.sensors.iter().zip(&c.steps).zip(&c.noise) {
        let _ = writeln!(
            o,
            "| {} | {:.0} | {:.0} % | {:.0} | {:.3} |",
            s.label(),
            st.rise_90_ms,
            100.0 * st.overshoot,
            st.settling_ms,
            n
        );
    }
    let _ = writeln!(
        o,
        "\n**Noise against bandwidth** of the force observer at a fixed bandwidth \
        (`force_bandwidth_hz = force_bandwidth_max_hz`, no adaptation): noise floor as above, \
        gain at 3 Hz and delay at 2 Hz from the x multisine (seed 14). The default rests at its \
        base bandwidth and rises toward its maximum while it lags the force \
        (docs/model.md Sec. 8.1).\n"
    );
    let _ = writeln!(
        o,
        "| force_bandwidth_hz | noise floor (N RMS) | gain at 3 Hz | delay at 2 Hz (ms) |"
    );
    let _ = writeln!(o, "|---|---|---|---|");
    for (bw, n, g, d) in &c.curve {
        let _ = writeln!(o, "| {bw} | {n:.3} | {g:.2} | {d:.0} |");
    }
    for (title, rows, note) in [
        (
            "Held-out patients",
            &c.held_out,
            "seeds, target periods and the random force's band that no constant was chosen on",
        ),
        (
            "Tuning patients",
            &c.tuning,
            "the scenarios the constants were chosen on, for comparison",
        ),
    ] {
        let _ = writeln!(
            o,
            "\n**{title}** ({note}): RMSE of the observable F_Cn (N) and mean x_Cn error (mm).\n"
        );
        let _ = write!(o, "| patient | force rms (N) |");
        for s in &c.sensors {
            let _ = write!(o, " {} F_Cn | x_Cn |", s.label());
        }
        let _ = writeln!(o);
        let _ = writeln!(o, "|---|---|{}", "---|---|".repeat(c.sensors.len()));
        for (label, acc) in rows {
            let _ = write!(o, "| {label} | {:.1} |", acc[0].force_rms);
            for a in acc {
                let _ = write!(o, " {:.3} | {:.3} |", a.f_cn_rmse, a.x_cn_mm);
            }
            let _ = writeln!(o);
        }
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The target rows read the right sensor's figures and judge them: a
    /// flat, prompt sensor meets the response rows, a peaking one misses.
    #[test]
    fn target_rows_judge_each_sensor() {
        let flat = |gain: f64| -> Vec<FreqPoint> {
            FREQUENCIES
                .iter()
                .map(|&hz| FreqPoint {
                    hz,
                    gain: if hz == 3.0 { gain } else { 1.0 },
                    delay_ms: 5.0,
                })
                .collect()
        };
        let response = || vec![flat(1.0), flat(1.5)];
        let acc = |f: f64| Accuracy {
            f_cn_rmse: f,
            x_cn_mm: 0.05,
            force_rms: 20.0,
        };
        let step = |overshoot: f64| StepStats {
            rise_90_ms: 30.0,
            overshoot,
            settling_ms: 80.0,
        };
        let c = Characterization {
            sensors: vec![Sensor::Default, Sensor::ModelAided],
            response: [response(), response()],
            steps: vec![step(0.05), step(0.5)],
            noise: vec![0.1, 0.2],
            curve: vec![],
            held_out: vec![
                ("random force 0-3 Hz".into(), vec![acc(0.2), acc(2.0)]),
                (
                    "target oscillating at 4 Hz".into(),
                    vec![acc(0.4), acc(3.0)],
                ),
            ],
            held_out_sea_x_cn_mm: vec![0.1, 0.1],
            tuning: vec![],
        };
        let good = target_rows(&c, 0);
        assert!(
            good.iter().all(|r| r.met),
            "{:?}",
            good.iter().map(|r| (&r.what, &r.value)).collect::<Vec<_>>()
        );
        let bad = target_rows(&c, 1);
        let missed: Vec<&str> = bad
            .iter()
            .filter(|r| !r.met)
            .map(|r| r.what.as_str())
            .collect();
        assert_eq!(
            missed,
            [
                "noise floor",
                "held-out random patient force, worst",
                "held-out oscillating target, worst F_Cn",
            ]
        );
    }

    /// The DFT ratio of a delayed, scaled sine is its gain and delay.
    #[test]
    fn dft_ratio_reads_gain_and_delay() {
        let hz = 2.0;
        let x: Vec<f64> = (0..2000)
            .map(|i| (2.0 * PI * hz * i as f64 * 1e-3).sin())
            .collect();
        let y: Vec<f64> = (0..2000)
            .map(|i| 0.8 * (2.0 * PI * hz * (i as f64 * 1e-3 - 0.015)).sin())
            .collect();
        let (re, im) = ratio(dft(&y, hz), dft(&x, hz));
        assert!((re.hypot(im) - 0.8).abs() < 1e-9);
        assert!((-im.atan2(re) / (2.0 * PI * hz) - 0.015).abs() < 1e-9);
    }
}

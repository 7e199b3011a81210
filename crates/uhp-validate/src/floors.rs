//! The virtual force sensor against the floor of its sensors: for each
//! patient class, the least F_Cn error any causal estimator of these sensors
//! can reach (`tools/force_sensor_bound.py`, docs/model.md; its figures in
//! docs/figures/force-floors.csv), the error each estimator reaches, their
//! ratio, and how often the true force lies within the estimate's +-2 sigma.
use crate::classes::{patients, Class, ClassPatient};
use crate::sensor::{accuracy, simulate, Sensor};
use std::collections::HashMap;
use std::fmt::Write;
use std::path::Path;
use uhp_dyn::Estimate;
use uhp_plot::{self as plot, Panel, Series, PALETTE};
use uhp_sim::Truth;

/// Samples of each run after the settling time (12 s at 1 kHz), as the floors assume.
pub const SAMPLES: usize = 12_000;

/// One patient's floors (N RMS of the observable F_Cn).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Floor {
    /// Pose sensors only (encoders, potentiometers, inclinometer).
    pub pose: f64,
    /// Every sensor, motor torque through Eq. 11 included: the yardstick.
    pub all: f64,
}

/// Why the floors could not be read.
#[derive(Debug, PartialEq)]
pub enum FloorsError {
    Read(String),
    /// A line that is not `label,...` with the expected columns (line number, what).
    Line(usize, String),
}

impl std::fmt::Display for FloorsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FloorsError::Read(e) => write!(f, "cannot read the floors: {e}"),
            FloorsError::Line(n, e) => write!(f, "floors line {n}: {e}"),
        }
    }
}

impl std::error::Error for FloorsError {}

/// The floors by patient label, from the bound tool's CSV (a header naming
/// at least `label`, `floor_pose_N` and `floor_all_N`; quoted labels).
pub fn parse_floors(text: &str) -> Result<HashMap<String, Floor>, FloorsError> {
    let mut lines = text.lines().enumerate();
    let (_, header) = lines
        .next()
        .ok_or_else(|| FloorsError::Line(1, "empty file".into()))?;
    let cols = split_csv(header);
    let col = |name: &str| {
        cols.iter()
            .position(|c| c == name)
            .ok_or_else(|| FloorsError::Line(1, format!("no column `{name}`")))
    };
    let (il, ip, ia) = (col("label")?, col("floor_pose_N")?, col("floor_all_N")?);
    let mut out = HashMap::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let f = split_csv(line);
        let num = |k: usize| -> Result<f64, FloorsError> {
            f.get(k)
                .and_then(|v| v.trim().parse::<f64>().ok())
                .filter(|v| v.is_finite() && *v > 0.0)
                .ok_or_else(|| {
                    FloorsError::Line(i + 1, format!("column {k} is not a positive number"))
                })
        };
        let label = f
            .get(il)
            .ok_or_else(|| FloorsError::Line(i + 1, "no label".into()))?;
        out.insert(
            label.clone(),
            Floor {
                pose: num(ip)?,
                all: num(ia)?,
            },
        );
    }
    Ok(out)
}

/// Comma-separated fields, a field in double quotes may hold commas.
fn split_csv(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted) = (Vec::new(), String::new(), false);
    for c in line.chars() {
        match c {
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// The fraction of the components of F_Cn with a finite sigma whose error
/// lies within +-k sigma, and how many had one.
pub fn coverage(est: &[Estimate], truth: &[Truth], k: f64) -> (f64, usize) {
    let (mut inside, mut n) = (0usize, 0usize);
    for (e, t) in est.iter().zip(truth) {
        let (i, m) = within(&e.f_cn, &e.f_cn_sigma, &t.f_cn_observable, k);
        inside += i;
        n += m;
    }
    (inside as f64 / n.max(1) as f64, n)
}

/// Of one sample's components with a finite error and sigma: how many lie
/// within +-k sigma, and how many there are.
fn within(f: &[f64; 3], sigma: &[f64; 3], truth: &[f64; 3], k: f64) -> (usize, usize) {
    let (mut inside, mut n) = (0, 0);
    for j in 0..3 {
        let d = f[j] - truth[j];
        if d.is_finite() && sigma[j].is_finite() {
            n += 1;
            inside += usize::from(d.abs() <= k * sigma[j]);
        }
    }
    (inside, n)
}

/// One patient's result for one estimator.
#[derive(Clone, Debug)]
pub struct Row {
    pub class: Class,
    pub label: String,
    /// None where the bound tool has given no floor for the patient.
    pub floor: Option<Floor>,
    pub rmse: f64,
    /// Within +-2 sigma; None where the estimator states no sigma.
    pub coverage: Option<f64>,
}

impl Row {
    /// RMSE over the all-sensor floor, if there is one.
    pub fn ratio(&self) -> Option<f64> {
        self.floor.map(|f| self.rmse / f.all)
    }
}

/// Run `sensor` on the patients, each with its floor where there is one.
pub fn evaluate(sensor: Sensor, pts: &[ClassPatient], floors: &HashMap<String, Floor>) -> Vec<Row> {
    pts.iter()
        .map(|pt| {
            let (e, t) = simulate(pt.sim, sensor, SAMPLES);
            // f_cn_sigma is the error bar of f_cn, not of the observer's output.
            let reads_f_cn = !matches!(sensor, Sensor::Observer | Sensor::Custom(_, true));
            let (cov, n) = if reads_f_cn {
                coverage(&e, &t, 2.0)
            } else {
                (0.0, 0)
            };
            Row {
                class: pt.class,
                label: pt.label.clone(),
                floor: floors.get(&pt.label).copied(),
                rmse: accuracy(sensor, &e, &t).f_cn_rmse,
                coverage: (n > 0).then_some(cov),
            }
        })
        .collect()
}

/// The geometric mean of the ratios and the largest, over the rows with a
/// floor (None without any).
pub fn ratios(rows: &[Row]) -> Option<(f64, f64)> {
    let r: Vec<f64> = rows.iter().filter_map(Row::ratio).collect();
    if r.is_empty() {
        return None;
    }
    let geo = (r.iter().map(|v| v.ln()).sum::<f64>() / r.len() as f64).exp();
    Some((geo, r.iter().copied().fold(0.0, f64::max)))
}

/// The estimators of the report: the default and the shipped variants.
pub fn sensors() -> Vec<Sensor> {
    let fo = uhp_dyn::EstimatorConfig {
        motion_filter: uhp_dyn::MotionFilter::ForceObserver,
        ..Default::default()
    };
    vec![
        Sensor::Default,
        Sensor::Custom(fo, false),
        Sensor::ModelAided,
        Sensor::Observer,
    ]
}

/// A sensor's name in the report.
pub fn label(s: &Sensor) -> String {
    match s {
        Sensor::Default => "default (force filter bank)".into(),
        Sensor::Custom(c, false) if c.motion_filter == uhp_dyn::MotionFilter::ForceObserver => {
            "force observer (adaptive bandwidth)".into()
        }
        other => other.label(),
    }
}

/// The report: every estimator on the held-out patients (and the default on
/// the tuning ones), with the floors' figure.
pub struct Report {
    pub held_out: Vec<(String, Vec<Row>)>,
    pub tuning_default: Vec<Row>,
}

pub fn report(floors: &HashMap<String, Floor>) -> Report {
    let held = patients(false);
    Report {
        held_out: sensors()
            .iter()
            .map(|s| (label(s), evaluate(*s, &held, floors)))
            .collect(),
        tuning_default: evaluate(Sensor::Default, &patients(true), floors),
    }
}

fn table(md: &mut String, rows: &[Row]) {
    md.push_str("| class | patient | floor, all sensors (N) | floor, pose only (N) | RMSE (N) | ratio to the floor | +-2 sigma coverage |\n|---|---|---|---|---|---|---|\n");
    let or_dash = |v: Option<f64>, digits: usize| v.map_or("-".into(), |v| format!("{v:.digits$}"));
    for r in rows {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.3} | {} | {} |",
            r.class.name(),
            r.label,
            or_dash(r.floor.map(|f| f.all), 3),
            or_dash(r.floor.map(|f| f.pose), 3),
            r.rmse,
            or_dash(r.ratio(), 2),
            r.coverage
                .map_or("-".into(), |c| format!("{:.1} %", 100.0 * c))
        );
    }
    let _ = match ratios(rows) {
        Some((geo, worst)) => writeln!(
            md,
            "\nGeometric mean of the ratios {geo:.2}, largest {worst:.2} (targets: 1.3 and 1.5).\n"
        ),
        None => writeln!(md, "\nNo floor for these patients (-): no ratio.\n"),
    };
}

/// The report section in markdown; `floors_note` says where the floors come
/// from, or why there are none.
pub fn markdown(r: &Report, figure: Option<&str>, floors_note: &str) -> String {
    let mut md = String::from("## The force sensor against its floor\n\n");
    md.push_str(
        "The floor of a patient is the least RMSE of the observable F_Cn that any causal estimator \
         reading these sensors can reach on the force that patient really exerts (the pull, the \
         held handle's reaction and the class's force): `tools/force_sensor_bound.py`, two \
         methods, docs/model.md. The ratio is judged against the floor with every sensor. \
         Held-out patients (seeds 202 and 203, other band edges, amplitudes and impedances) for \
         every estimator; the constants were chosen on the tuning patients (seed 101), whose \
         figures for the default follow. 12 s at 1 kHz per patient after 2 s of settling. \
         Coverage: the share of the components of F_Cn whose error lies within +-2 f_cn_sigma.\n\n",
    );
    let _ = writeln!(md, "Floors: {floors_note}\n");
    for (name, rows) in &r.held_out {
        let _ = writeln!(md, "### {name}, held-out patients\n");
        table(&mut md, rows);
    }
    md.push_str("### default, tuning patients\n\n");
    table(&mut md, &r.tuning_default);
    if let Some(figure) = figure {
        let _ = writeln!(md, "![floor against error]({figure})\n");
    }
    md
}

/// RMSE over the floor for each held-out patient and estimator; None
/// without floors.
pub fn figure(r: &Report, dir: &Path) -> Result<Option<String>, String> {
    if r.held_out.iter().all(|(_, rows)| ratios(rows).is_none()) {
        return Ok(None);
    }
    let name = "force-sensor-floors.png";
    let series: Vec<Series> = r
        .held_out
        .iter()
        .enumerate()
        .map(|(i, (label, rows))| Series {
            label: label.clone(),
            color: PALETTE[i % PALETTE.len()],
            points: rows
                .iter()
                .enumerate()
                .filter_map(|(k, row)| Some((k as f64, row.ratio()?)))
                .collect(),
        })
        .collect();
    let mut floor_line = Series {
        label: "1.5x the floor".into(),
        color: PALETTE[(r.held_out.len()) % PALETTE.len()],
        points: Vec::new(),
    };
    if let Some((_, rows)) = r.held_out.first() {
        floor_line.points = (0..rows.len()).map(|k| (k as f64, 1.5)).collect();
    }
    let panels = [Panel {
        title: "RMSE over the floor (all sensors), held-out patients in table order".into(),
        y_label: "ratio".into(),
        series: [series, vec![floor_line]].concat(),
    }];
    plot::figure_with_x(
        &dir.join(name),
        "The virtual force sensor against its floor",
        &panels,
        1100,
        "held-out patient (table order)",
    )?;
    Ok(Some(name.into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floors_parse_with_quoted_labels_and_reject_bad_lines() {
        let text = "class,label,split,seed,floor_pose_N,floor_all_N\n\
                    slow pull,\"pull, seed 1\",tuning,1,0.30,0.28\n";
        let f = parse_floors(text).unwrap();
        assert_eq!(
            f["pull, seed 1"],
            Floor {
                pose: 0.30,
                all: 0.28
            }
        );
        let bad = "label,floor_pose_N,floor_all_N\nx,abc,1\n";
        assert!(matches!(parse_floors(bad), Err(FloorsError::Line(2, _))));
        assert!(matches!(
            parse_floors("label,x\n"),
            Err(FloorsError::Line(1, _))
        ));
    }

    #[test]
    fn coverage_counts_errors_within_k_sigma() {
        let f = [1.0, 0.0, 0.0];
        let sigma = [1.0, 1.0, f64::NAN];
        assert_eq!(within(&f, &sigma, &[0.0, 3.0, 0.0], 2.0), (1, 2));
        assert_eq!(within(&f, &sigma, &[f64::NAN, 0.0, 0.0], 2.0), (1, 1));
    }
}

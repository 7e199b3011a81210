//! The simulated truth of every patient class, for the floor of the virtual
//! force sensor (tools/force_sensor_bound.py, docs/model.md Sec. 8.1):
//!   cargo run --release -p uhp-validate --example force_traces -- DIR [SECONDS [SPLIT]]
//! writes DIR/index.json (columns, the default sensor models, the robot's
//! linearisation at rest, and per patient its label, class, split, seed,
//! file and linearisation at its operating point) and one
//! DIR/<split>-<n>.npy per patient (float64, samples x columns at 1 kHz,
//! SECONDS long, 120 by default; SPLIT `tuning` or `held-out` for one
//! split, both by default), from `uhp_validate::classes::patients`,
//! the one copy of their setups.
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix2, Vector2};
use uhp_dyn::pantograph::{inverse_dynamics, mass_matrix};
use uhp_dyn::sea::{elongation_from_spring_torque, spring_torques, tensions, transmission_force};
use uhp_kin::{
    inclinometer_from_q, pose, q_from_inclinometer, q_from_x_tr, sea_forward_kinematics,
    spring_elongation, x_tr_from_q, Model,
};
use uhp_sim::sim::SensorConfig;
use uhp_sim::{Simulator, Truth};
use uhp_validate::classes::patients;

const COLUMNS: [&str; NC] = [
    "t",
    "q0",
    "q1",
    "tau_c0",
    "tau_c1",
    "f_cn_obs0",
    "f_cn_obs1",
    "f_cn_obs2",
    "f_cn0",
    "f_cn1",
    "f_cn2",
    "end_stop",
    "q_m0",
    "q_m1",
    "tau_m0",
    "tau_m1",
];
const NC: usize = 16;

fn row(t: &Truth) -> [f64; NC] {
    let o = t.f_cn_observable;
    [
        t.t,
        t.q[0],
        t.q[1],
        t.tau_c[0],
        t.tau_c[1],
        o[0],
        o[1],
        o[2],
        t.f_cn[0],
        t.f_cn[1],
        t.f_cn[2],
        f64::from(u8::from(t.end_stop)),
        t.q_m[0],
        t.q_m[1],
        t.tau_m[0],
        t.tau_m[1],
    ]
}

/// A 2-D float64 array in NumPy's .npy format (version 1.0, C order).
fn write_npy(path: &Path, rows: &[[f64; NC]]) -> std::io::Result<()> {
    let mut header = format!(
        "{{'descr': '<f8', 'fortran_order': False, 'shape': ({}, {}), }}",
        rows.len(),
        COLUMNS.len()
    );
    // Magic (6) + version (2) + length (2) + header + '\n', padded to 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + rows.len() * 8 * COLUMNS.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for r in rows {
        for v in r {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::File::create(path)?.write_all(&out)
}

/// Seconds at the start of a trace that the operating point leaves out.
const SKIP_S: f64 = 2.0;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

/// The central-difference Jacobian of f at x0 with step h.
fn jacobian2(
    f: impl Fn(&Vector2<f64>) -> Res<Vector2<f64>>,
    x0: &Vector2<f64>,
    h: f64,
) -> Res<Matrix2<f64>> {
    let mut jac = Matrix2::zeros();
    for j in 0..2 {
        let mut e = Vector2::zeros();
        e[j] = h;
        jac.set_column(j, &((f(&(x0 + e))? - f(&(x0 - e))?) / (2.0 * h)));
    }
    Ok(jac)
}

/// The robot seen by the sensors, linearised at the operating point (q0,
/// q_m0) (docs/model.md Sec. 6): M, the stiffness K = d tau_c / d q of the
/// static contact torque at fixed drum angles (springs and gravity), J_Cn;
/// and the sensors' sensitivities: d q / d (dA, dB, q_m1, q_m2) through the
/// SEA forward kinematics, d q / d (roll, pitch) through the inclinometer's
/// inverse, d (dA, dB) / d tau_S of Eq. 11's virtual sensor (the motor
/// torque's channel).
fn linearisation(
    model: &Model,
    q0: [f64; 2],
    q_m0: [f64; 2],
) -> Result<String, Box<dyn std::error::Error>> {
    let p = model;
    let (q0, q_m0) = (Vector2::from(q0), Vector2::from(q_m0));
    let m = mass_matrix(p, &q0)?;
    let static_tau = |q: &Vector2<f64>| -> Result<Vector2<f64>, Box<dyn std::error::Error>> {
        let x_tr = x_tr_from_q(p, q);
        let (t, _) = tensions(p, &spring_elongation(p, &x_tr, &q_m0));
        let f_tr = transmission_force(p, &x_tr, &t);
        Ok(inverse_dynamics(
            p,
            q,
            &Vector2::zeros(),
            &Vector2::zeros(),
            &f_tr,
        )?)
    };
    let k = jacobian2(static_tau, &q0, 1e-6)?;
    let k = (k + k.transpose()) * 0.5;
    let j_cn = pose(p, &q0)?.j_cn;
    let x_tr0 = x_tr_from_q(p, &q0);
    let el0 = spring_elongation(p, &x_tr0, &q_m0);
    let d_ab0 = Vector2::new(el0[0], el0[1]);
    let q_of_u = |u: &[f64; 4]| -> Result<Vector2<f64>, Box<dyn std::error::Error>> {
        let q_m = q_m0 + Vector2::new(u[2], u[3]);
        let x_tr = sea_forward_kinematics(p, &q_m, &(d_ab0 + Vector2::new(u[0], u[1])))?;
        Ok(q_from_x_tr(p, &x_tr)?)
    };
    let hu = 1e-7;
    let mut dq_du = [[0.0; 4]; 2];
    for j in 0..4 {
        let (mut a, mut b) = ([0.0; 4], [0.0; 4]);
        a[j] = hu;
        b[j] = -hu;
        let c = (q_of_u(&a)? - q_of_u(&b)?) / (2.0 * hu);
        dq_du[0][j] = c[0];
        dq_du[1][j] = c[1];
    }
    let rp0 = inclinometer_from_q(&q0);
    let dq_drp = jacobian2(|rp| Ok(q_from_inclinometer(rp)?), &rp0, hu)?;
    let (t0, _) = tensions(p, &el0);
    let tau_s0 = spring_torques(p, &t0);
    let dab_dtau = jacobian2(
        |t| Ok(elongation_from_spring_torque(p, &x_tr0, t)?),
        &tau_s0,
        1e-4,
    )?;
    let m2 = |a: &Matrix2<f64>| {
        format!(
            "[[{:e}, {:e}], [{:e}, {:e}]]",
            a[(0, 0)],
            a[(0, 1)],
            a[(1, 0)],
            a[(1, 1)]
        )
    };
    let row = |r: &[f64]| {
        format!(
            "[{}]",
            r.iter()
                .map(|v| format!("{v:e}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    let j3: Vec<String> = (0..3).map(|i| row(&[j_cn[(i, 0)], j_cn[(i, 1)]])).collect();
    Ok(format!(
        "{{\"q0\": {}, \"q_m0\": {}, \"m\": {}, \"k\": {}, \"j_cn\": [{}], \"dq_du\": [{}, {}], \"dq_drp\": {}, \"dab_dtau_s\": {}}}",
        row(q0.as_slice()),
        row(q_m0.as_slice()),
        m2(&m),
        m2(&k),
        j3.join(", "),
        row(&dq_du[0]),
        row(&dq_du[1]),
        m2(&dq_drp),
        m2(&dab_dtau)
    ))
}

/// The simulator's default sensor models (docs/model.md Sec. 9).
fn sensors_json(s: &SensorConfig) -> String {
    format!(
        "{{\"encoder_counts\": {:e}, \"pot_quantum\": {:e}, \"pot_noise\": {:e}, \"inclinometer_quantum\": {:e}, \"inclinometer_noise\": {:e}, \"torque_relative_noise\": {:e}, \"torque_noise\": {:e}}}",
        s.encoder_counts, s.pot_quantum, s.pot_noise, s.inclinometer_quantum, s.inclinometer_noise,
        s.torque_relative_noise, s.torque_noise
    )
}

fn json_str(s: &str) -> String {
    let mut o = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => o.push_str("\\\""),
            '\\' => o.push_str("\\\\"),
            c => o.push(c),
        }
    }
    o.push('"');
    o
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = PathBuf::from(
        args.next()
            .ok_or("usage: force_traces DIR [SECONDS [SPLIT]]")?,
    );
    let seconds: f64 = match args.next() {
        Some(s) => s
            .parse()
            .map_err(|_| format!("SECONDS: not a number: {s}"))?,
        None => 120.0,
    };
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(format!("SECONDS must be positive, got {seconds}").into());
    }
    std::fs::create_dir_all(&dir)?;
    let samples = (seconds * 1000.0).round() as usize;
    let model = Model::default();
    let mut index = String::from("{\"columns\": [");
    index += &COLUMNS.map(json_str).join(", ");
    index += "], \"sensors\": ";
    index += &sensors_json(&SensorConfig::default());
    // The robot at rest (q = 0, drums at 0): the free handle's linear model.
    index += ", \"rest\": ";
    index += &linearisation(&model, [0.0; 2], [0.0; 2])?;
    index += ", \"patients\": [";
    let mut first = true;
    let only = args.next();
    let splits: Vec<(&str, bool)> = [("tuning", true), ("held-out", false)]
        .into_iter()
        .filter(|(name, _)| only.as_deref().is_none_or(|o| o == *name))
        .collect();
    if splits.is_empty() {
        return Err(format!("SPLIT must be tuning or held-out, got {only:?}").into());
    }
    for (split, tuning) in splits {
        for (n, p) in patients(tuning).into_iter().enumerate() {
            if p.sim.sensors != SensorConfig::default() {
                return Err(format!("{}: not the default sensors", p.label).into());
            }
            let mut sim = Simulator::new(model, p.sim)?;
            let rows: Vec<[f64; NC]> = (0..samples).map(|_| row(&sim.step().truth)).collect();
            let skip = ((SKIP_S * 1000.0) as usize).min(samples / 2);
            let mean =
                |c: usize| rows[skip..].iter().map(|r| r[c]).sum::<f64>() / (samples - skip) as f64;
            let lin = linearisation(&model, [mean(1), mean(2)], [mean(12), mean(13)])?;
            let file = format!("{split}-{n}.npy");
            write_npy(&dir.join(&file), &rows)?;
            if !first {
                index += ", ";
            }
            first = false;
            write!(
                index,
                "{{\"label\": {}, \"class\": {}, \"split\": {}, \"seed\": {}, \"file\": {}, \"linear\": {}}}",
                json_str(&p.label),
                json_str(p.class.name()),
                json_str(split),
                p.sim.seed,
                json_str(&file),
                lin
            )?;
        }
    }
    index += "]}\n";
    std::fs::write(dir.join("index.json"), index)?;
    Ok(())
}

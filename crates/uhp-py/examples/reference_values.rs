//! Reference values for the Python tests, computed with the Rust crates
//! directly (not through the bindings): inputs, outputs and ok masks of every
//! model function, and a simulated run with its estimates and observer
//! residuals. Written as JSON (NaN as null; f64 printed shortest-round-trip,
//! so Python reads back the same bits).
//!
//!     cargo run --release -p uhp-py --example reference_values -- out.json
use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector2, Vector3};
use serde_json::{json, Map, Value};
use uhp_dyn::{EstimatorConfig, MomentumObserver};
use uhp_kin::{KinError, Params};
use uhp_sim::SimConfig;

/// A small deterministic generator (SplitMix64), uniform in [lo, hi).
struct Gen(u64);
impl Gen {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
    fn uni(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
    fn vec(&mut self, k: usize, lo: f64, hi: f64) -> Vec<f64> {
        (0..k).map(|_| self.uni(lo, hi)).collect()
    }
}

fn m32(m: &Matrix3x2<f64>) -> Vec<f64> {
    (0..3)
        .flat_map(|r| (0..2).map(move |c| m[(r, c)]))
        .collect()
}
fn m2(m: &Matrix2<f64>) -> Vec<f64> {
    (0..2)
        .flat_map(|r| (0..2).map(move |c| m[(r, c)]))
        .collect()
}
fn m3(m: &Matrix3<f64>) -> Vec<f64> {
    (0..3)
        .flat_map(|r| (0..3).map(move |c| m[(r, c)]))
        .collect()
}
fn v2(r: &[f64]) -> Vector2<f64> {
    Vector2::new(r[0], r[1])
}
fn v3(r: &[f64]) -> Vector3<f64> {
    Vector3::new(r[0], r[1], r[2])
}
fn mat32(r: &[f64]) -> Matrix3x2<f64> {
    Matrix3x2::from_row_slice(r)
}

/// One function's reference: argument names, outputs (each a list of
/// per-sample flat rows), and the ok mask when the Rust function is fallible.
struct Case {
    args: Vec<&'static str>,
    outputs: Vec<Vec<Vec<f64>>>,
    ok: Option<Vec<bool>>,
}

impl Case {
    fn json(self) -> Value {
        json!({"args": self.args, "outputs": self.outputs, "ok": self.ok})
    }
}

/// Evaluate `f` on every sample; `None` rows (errors) become NaN rows.
fn case(
    args: &[&'static str],
    widths: &[usize],
    n: usize,
    fallible: bool,
    f: impl Fn(usize) -> Result<Vec<Vec<f64>>, KinError>,
) -> Case {
    let mut outputs: Vec<Vec<Vec<f64>>> = widths.iter().map(|_| Vec::with_capacity(n)).collect();
    let mut ok = Vec::with_capacity(n);
    for i in 0..n {
        match f(i) {
            Ok(rows) => {
                for (o, r) in outputs.iter_mut().zip(rows) {
                    o.push(r);
                }
                ok.push(true);
            }
            Err(_) => {
                for (o, w) in outputs.iter_mut().zip(widths) {
                    o.push(vec![f64::NAN; *w]);
                }
                ok.push(false);
            }
        }
    }
    Case {
        args: args.to_vec(),
        outputs,
        ok: fallible.then_some(ok),
    }
}

fn main() {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "reference_values.json".into());
    let p = Params::TABLE1;
    let mut g = Gen(20240917);

    // Poses across and beyond the workspace (tilt up to ~0.45 rad > 0.31).
    let mut q: Vec<Vec<f64>> = Vec::new();
    for i in 0..15 {
        for j in 0..15 {
            q.push(vec![
                -0.32 + 0.64 * i as f64 / 14.0,
                -0.32 + 0.64 * j as f64 / 14.0,
            ]);
        }
    }
    for _ in 0..75 {
        q.push(g.vec(2, -0.3, 0.3));
    }
    let n = q.len();
    let qd: Vec<Vec<f64>> = (0..n).map(|_| g.vec(2, -3.0, 3.0)).collect();
    let qdd: Vec<Vec<f64>> = (0..n).map(|_| g.vec(2, -30.0, 30.0)).collect();
    let q_m: Vec<Vec<f64>> = (0..n).map(|_| g.vec(2, -1.0, 1.0)).collect();
    let qd_m: Vec<Vec<f64>> = (0..n).map(|_| g.vec(2, -5.0, 5.0)).collect();
    let qdd_m: Vec<Vec<f64>> = (0..n).map(|_| g.vec(2, -50.0, 50.0)).collect();
    let tau_m: Vec<Vec<f64>> = (0..n).map(|_| g.vec(2, -5.0, 5.0)).collect();
    let tau_s: Vec<Vec<f64>> = (0..n).map(|_| g.vec(2, -5.0, 5.0)).collect();
    let tau_c: Vec<Vec<f64>> = (0..n).map(|_| g.vec(2, -20.0, 20.0)).collect();
    let f_tr: Vec<Vec<f64>> = (0..n).map(|_| g.vec(3, -100.0, 100.0)).collect();
    let f_cn: Vec<Vec<f64>> = (0..n).map(|_| g.vec(3, -40.0, 40.0)).collect();
    let elongation: Vec<Vec<f64>> = (0..n).map(|_| g.vec(4, -0.04, 0.02)).collect();
    let tension: Vec<Vec<f64>> = (0..n).map(|_| g.vec(4, 0.0, 200.0)).collect();
    let roll_pitch: Vec<Vec<f64>> = (0..n).map(|_| g.vec(2, -0.4, 0.4)).collect();
    // x_Tr on the sphere from q (some beyond the edge), every 7th pushed off it.
    let x_tr: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            let mut x = uhp_kin::x_tr_from_q(&p, &v2(&q[i]));
            if i % 7 == 3 {
                x[0] += 1e-3;
            }
            x.as_slice().to_vec()
        })
        .collect();
    // Potentiometer readings near the true ones, some far off (no root).
    let d_ab: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            let d = uhp_kin::sea_inverse_kinematics(&p, &v3(&x_tr[i]), &v2(&q_m[i]));
            let s = if i % 11 == 5 { 0.5 } else { 1e-3 };
            vec![d[0] + g.uni(-s, s), d[1] + g.uni(-s, s)]
        })
        .collect();
    // Jacobians at the poses (zero where out of workspace: rank-deficient).
    let jac = |f: fn(&uhp_kin::Pose) -> Matrix3x2<f64>| -> Vec<Vec<f64>> {
        (0..n)
            .map(|i| match uhp_kin::pose(&p, &v2(&q[i])) {
                Ok(ps) => m32(&f(&ps)),
                Err(_) => vec![0.0; 6],
            })
            .collect()
    };
    let j_tr = jac(|ps| ps.j_tr);
    let j_cn = jac(|ps| ps.j_cn);

    let mut inputs = Map::new();
    for (name, v) in [
        ("q", &q),
        ("qd", &qd),
        ("qdd", &qdd),
        ("q_m", &q_m),
        ("qd_m", &qd_m),
        ("qdd_m", &qdd_m),
        ("tau_m", &tau_m),
        ("tau_s", &tau_s),
        ("tau_c", &tau_c),
        ("f_tr", &f_tr),
        ("f_cn", &f_cn),
        ("elongation", &elongation),
        ("tension", &tension),
        ("roll_pitch", &roll_pitch),
        ("x_tr", &x_tr),
        ("d_ab", &d_ab),
        ("j_tr", &j_tr),
        ("j_cn", &j_cn),
    ] {
        inputs.insert(name.into(), json!(v));
    }

    let mut f = Map::new();
    let mut add = |name: &str, c: Case| {
        f.insert(name.into(), c.json());
    };
    let ok1 = |v: Vec<f64>| Ok(vec![v]);
    add(
        "cable_lengths",
        case(&["x_tr"], &[4], n, false, |i| {
            ok1(uhp_kin::cable_lengths(&p, &v3(&x_tr[i])).to_vec())
        }),
    );
    add(
        "cable_directions",
        case(&["x_tr"], &[12], n, false, |i| {
            ok1(uhp_kin::cable_directions(&p, &v3(&x_tr[i]))
                .iter()
                .flat_map(|u| u.as_slice().to_vec())
                .collect())
        }),
    );
    add(
        "spring_elongation",
        case(&["x_tr", "q_m"], &[4], n, false, |i| {
            ok1(uhp_kin::spring_elongation(&p, &v3(&x_tr[i]), &v2(&q_m[i])).to_vec())
        }),
    );
    add(
        "sea_forward_kinematics",
        case(&["q_m", "d_ab"], &[3], n, true, |i| {
            uhp_kin::sea_forward_kinematics(&p, &v2(&q_m[i]), &v2(&d_ab[i]))
                .map(|x| vec![x.as_slice().to_vec()])
        }),
    );
    add(
        "sea_inverse_kinematics",
        case(&["x_tr", "q_m"], &[2], n, false, |i| {
            ok1(
                uhp_kin::sea_inverse_kinematics(&p, &v3(&x_tr[i]), &v2(&q_m[i]))
                    .as_slice()
                    .to_vec(),
            )
        }),
    );
    add(
        "x_tr_from_q",
        case(&["q"], &[3], n, false, |i| {
            ok1(uhp_kin::x_tr_from_q(&p, &v2(&q[i])).as_slice().to_vec())
        }),
    );
    add(
        "q_from_x_tr",
        case(&["x_tr"], &[2], n, true, |i| {
            uhp_kin::q_from_x_tr(&p, &v3(&x_tr[i])).map(|v| vec![v.as_slice().to_vec()])
        }),
    );
    add(
        "slider_d1",
        case(&["x_tr"], &[1], n, true, |i| {
            uhp_kin::slider_d1(&p, &v3(&x_tr[i])).map(|v| vec![vec![v]])
        }),
    );
    add(
        "x_cn_from_x_tr",
        case(&["x_tr"], &[3], n, true, |i| {
            uhp_kin::x_cn_from_x_tr(&p, &v3(&x_tr[i])).map(|v| vec![v.as_slice().to_vec()])
        }),
    );
    add(
        "jacobian_x",
        case(&["x_tr"], &[9], n, true, |i| {
            uhp_kin::jacobian_x(&p, &v3(&x_tr[i])).map(|m| vec![m3(&m)])
        }),
    );
    add(
        "x_cn_from_q",
        case(&["q"], &[3], n, true, |i| {
            uhp_kin::x_cn_from_q(&p, &v2(&q[i])).map(|v| vec![v.as_slice().to_vec()])
        }),
    );
    add(
        "contact_velocity",
        case(&["q", "qd"], &[3], n, true, |i| {
            uhp_kin::contact_velocity(&p, &v2(&q[i]), &v2(&qd[i]))
                .map(|v| vec![v.as_slice().to_vec()])
        }),
    );
    add(
        "inclinometer_from_q",
        case(&["q"], &[2], n, false, |i| {
            ok1(uhp_kin::inclinometer_from_q(&v2(&q[i])).as_slice().to_vec())
        }),
    );
    add(
        "q_from_inclinometer",
        case(&["roll_pitch"], &[2], n, true, |i| {
            uhp_kin::q_from_inclinometer(&v2(&roll_pitch[i])).map(|v| vec![v.as_slice().to_vec()])
        }),
    );
    add(
        "tilt",
        case(&["q"], &[1], n, false, |i| {
            ok1(vec![uhp_kin::tilt(&v2(&q[i]))])
        }),
    );
    add(
        "pose",
        case(&["q"], &[2, 3, 1, 3, 3, 2, 6, 6, 1, 1], n, true, |i| {
            uhp_kin::pose(&p, &v2(&q[i])).map(|s| {
                vec![
                    s.q.as_slice().to_vec(),
                    s.x_tr.as_slice().to_vec(),
                    vec![s.d1],
                    s.p_f.as_slice().to_vec(),
                    s.x_cn.as_slice().to_vec(),
                    s.gamma_delta.as_slice().to_vec(),
                    m32(&s.j_tr),
                    m32(&s.j_cn),
                    vec![s.tilt],
                    vec![s.near_singular as u8 as f64],
                ]
            })
        }),
    );
    add(
        "tensions",
        case(&["elongation"], &[4, 4], n, false, |i| {
            let e: [f64; 4] = elongation[i].clone().try_into().expect("4");
            let (t, s) = uhp_dyn::tensions(&p, &e);
            Ok(vec![
                t.to_vec(),
                s.iter().map(|b| *b as u8 as f64).collect(),
            ])
        }),
    );
    add(
        "transmission_force",
        case(&["x_tr", "tension"], &[3], n, false, |i| {
            let t: [f64; 4] = tension[i].clone().try_into().expect("4");
            ok1(uhp_dyn::transmission_force(&p, &v3(&x_tr[i]), &t)
                .as_slice()
                .to_vec())
        }),
    );
    add(
        "spring_torques",
        case(&["tension"], &[2], n, false, |i| {
            let t: [f64; 4] = tension[i].clone().try_into().expect("4");
            ok1(uhp_dyn::spring_torques(&p, &t).as_slice().to_vec())
        }),
    );
    add(
        "motor_torque",
        case(&["qd_m", "qdd_m", "tau_s"], &[2], n, false, |i| {
            ok1(
                uhp_dyn::motor_torque(&p, &v2(&qd_m[i]), &v2(&qdd_m[i]), &v2(&tau_s[i]))
                    .as_slice()
                    .to_vec(),
            )
        }),
    );
    add(
        "spring_torque_from_motor",
        case(&["tau_m", "qd_m", "qdd_m"], &[2], n, false, |i| {
            ok1(uhp_dyn::spring_torque_from_motor(
                &p,
                &v2(&tau_m[i]),
                &v2(&qd_m[i]),
                &v2(&qdd_m[i]),
            )
            .as_slice()
            .to_vec())
        }),
    );
    add(
        "elongation_from_motor_torque",
        case(&["x_tr", "tau_m", "qd_m", "qdd_m"], &[2], n, true, |i| {
            uhp_dyn::elongation_from_motor_torque(
                &p,
                &v3(&x_tr[i]),
                &v2(&tau_m[i]),
                &v2(&qd_m[i]),
                &v2(&qdd_m[i]),
            )
            .map(|v| vec![v.as_slice().to_vec()])
        }),
    );
    add(
        "mass_matrix",
        case(&["q"], &[4], n, true, |i| {
            uhp_dyn::mass_matrix(&p, &v2(&q[i])).map(|m| vec![m2(&m)])
        }),
    );
    add(
        "mass_matrix_derivative",
        case(&["q"], &[8], n, true, |i| {
            uhp_dyn::mass_matrix_derivative(&p, &v2(&q[i]))
                .map(|d| vec![[m2(&d[0]), m2(&d[1])].concat()])
        }),
    );
    add(
        "coriolis",
        case(&["q", "qd"], &[2], n, true, |i| {
            uhp_dyn::coriolis(&p, &v2(&q[i]), &v2(&qd[i])).map(|v| vec![v.as_slice().to_vec()])
        }),
    );
    add(
        "coriolis_matrix",
        case(&["q", "qd"], &[4], n, true, |i| {
            uhp_dyn::coriolis_matrix(&p, &v2(&q[i]), &v2(&qd[i])).map(|m| vec![m2(&m)])
        }),
    );
    add(
        "gravity",
        case(&["q"], &[2], n, true, |i| {
            uhp_dyn::gravity(&p, &v2(&q[i])).map(|v| vec![v.as_slice().to_vec()])
        }),
    );
    add(
        "kinetic_energy",
        case(&["q", "qd"], &[1], n, true, |i| {
            uhp_dyn::kinetic_energy(&p, &v2(&q[i]), &v2(&qd[i])).map(|v| vec![vec![v]])
        }),
    );
    add(
        "potential_energy",
        case(&["q"], &[1], n, true, |i| {
            uhp_dyn::potential_energy(&p, &v2(&q[i])).map(|v| vec![vec![v]])
        }),
    );
    add(
        "inverse_dynamics",
        case(&["q", "qd", "qdd", "f_tr"], &[2], n, true, |i| {
            uhp_dyn::inverse_dynamics(&p, &v2(&q[i]), &v2(&qd[i]), &v2(&qdd[i]), &v3(&f_tr[i]))
                .map(|v| vec![v.as_slice().to_vec()])
        }),
    );
    add(
        "forward_dynamics",
        case(&["q", "qd", "f_tr", "f_cn"], &[2], n, true, |i| {
            uhp_dyn::forward_dynamics(&p, &v2(&q[i]), &v2(&qd[i]), &v3(&f_tr[i]), &v3(&f_cn[i]))
                .map(|v| vec![v.as_slice().to_vec()])
        }),
    );
    add(
        "contact_force_min_norm",
        case(&["j_cn", "tau_c"], &[3, 3], n, true, |i| {
            uhp_dyn::contact_force_min_norm(&mat32(&j_cn[i]), &v2(&tau_c[i]))
                .map(|(f, nrm)| vec![f.as_slice().to_vec(), nrm.as_slice().to_vec()])
        }),
    );
    add(
        "f_tr_tangent",
        case(&["j_tr", "f_tr"], &[3], n, true, |i| {
            uhp_dyn::f_tr_tangent(&mat32(&j_tr[i]), &v3(&f_tr[i]))
                .map(|v| vec![v.as_slice().to_vec()])
        }),
    );
    add(
        "f_cn_observable",
        case(&["j_cn", "f_cn"], &[3], n, true, |i| {
            uhp_dyn::f_cn_observable(&mat32(&j_cn[i]), &v3(&f_cn[i]))
                .map(|v| vec![v.as_slice().to_vec()])
        }),
    );
    add(
        "f_tr_tangent_from_contact",
        case(&["q", "qd", "qdd", "f_cn"], &[3], n, true, |i| {
            uhp_dyn::dynamics_terms(&p, &v2(&q[i]), &v2(&qd[i]))
                .and_then(|t| uhp_dyn::f_tr_tangent_from_contact(&t, &v2(&qdd[i]), &v3(&f_cn[i])))
                .map(|v| vec![v.as_slice().to_vec()])
        }),
    );
    add(
        "dynamics_terms",
        case(
            &["q", "qd"],
            &[2, 2, 3, 3, 3, 6, 6, 1, 2, 4, 4, 2, 2, 2, 1, 1, 1, 1, 2, 2],
            n,
            true,
            |i| {
                uhp_dyn::dynamics_terms(&p, &v2(&q[i]), &v2(&qd[i])).map(|t| {
                    vec![
                        t.q.as_slice().to_vec(),
                        t.qd.as_slice().to_vec(),
                        t.x_tr.as_slice().to_vec(),
                        t.x_cn.as_slice().to_vec(),
                        t.x_cn_dot.as_slice().to_vec(),
                        m32(&t.j_tr),
                        m32(&t.j_cn),
                        vec![t.d1],
                        t.gamma_delta.as_slice().to_vec(),
                        m2(&t.m),
                        m2(&t.m_dot),
                        t.c.as_slice().to_vec(),
                        t.g.as_slice().to_vec(),
                        t.dt_dq.as_slice().to_vec(),
                        vec![t.kinetic],
                        vec![t.potential],
                        vec![t.tilt],
                        vec![t.near_singular as u8 as f64],
                        t.observer_beta().as_slice().to_vec(),
                        (t.m * t.qd).as_slice().to_vec(),
                    ]
                })
            },
        ),
    );

    // The fused core, computed here by the chain of public functions it
    // replaces (so the binding is checked against the composition).
    add(
        "contact_force_estimate",
        case(
            &["q_m", "d_ab", "qd", "qdd"],
            &[3, 2, 3, 6, 6, 4, 4, 4, 3, 4, 2, 2, 2, 3, 3, 1],
            n,
            true,
            |i| {
                let (q_m, d_ab) = (v2(&q_m[i]), v2(&d_ab[i]));
                let x_tr = uhp_kin::sea_forward_kinematics(&p, &q_m, &d_ab)?;
                let q = uhp_kin::q_from_x_tr(&p, &x_tr)?;
                let t = uhp_dyn::dynamics_terms(&p, &q, &v2(&qd[i]))?;
                let elong = uhp_kin::spring_elongation(&p, &x_tr, &q_m);
                let (tension, slack) = uhp_dyn::tensions(&p, &elong);
                let f_tr = uhp_dyn::transmission_force(&p, &x_tr, &tension);
                let tau_c = uhp_dyn::inverse_dynamics(&p, &q, &v2(&qd[i]), &v2(&qdd[i]), &f_tr)?;
                let (f_cn, normal) = uhp_dyn::contact_force_min_norm(&t.j_cn, &tau_c)?;
                Ok(vec![
                    x_tr.as_slice().to_vec(),
                    q.as_slice().to_vec(),
                    t.x_cn.as_slice().to_vec(),
                    m32(&t.j_tr),
                    m32(&t.j_cn),
                    elong.to_vec(),
                    tension.to_vec(),
                    slack.iter().map(|b| *b as u8 as f64).collect(),
                    f_tr.as_slice().to_vec(),
                    m2(&t.m),
                    t.c.as_slice().to_vec(),
                    t.g.as_slice().to_vec(),
                    tau_c.as_slice().to_vec(),
                    f_cn.as_slice().to_vec(),
                    normal.as_slice().to_vec(),
                    vec![t.near_singular as u8 as f64],
                ])
            },
        ),
    );

    // A simulated run with a patient, its estimates, and the observer fed
    // from the true state.
    let steps = 1500;
    let mut sim_cfg = SimConfig {
        seed: 7,
        ..SimConfig::default()
    };
    sim_cfg.human.enabled = true;
    let mut sim =
        uhp_sim::Simulator::new(uhp_kin::Model::new(p).unwrap(), sim_cfg).expect("default sim");
    let mut est =
        uhp_dyn::Estimator::new(uhp_kin::Model::new(p).unwrap(), EstimatorConfig::default())
            .expect("default estimator");
    let mut obs = MomentumObserver::new([120.0, 80.0]);
    let mut samples = Vec::new();
    let mut truth = Vec::new();
    let mut estimates = Vec::new();
    let mut residuals = Vec::new();
    let mut observer_tau_tr = Vec::new();
    let nan2 = [f64::NAN; 2];
    let nan3 = [f64::NAN; 3];
    for _ in 0..steps {
        let s = sim.step();
        let sm = s.sample;
        samples.push(json!({
            "t": sm.t, "q_m": sm.q_m, "d_ab": sm.d_ab,
            "inclinometer": sm.inclinometer.unwrap_or(nan2),
            "tau_m": sm.tau_m.unwrap_or(nan2), "f_cn": sm.f_cn.unwrap_or(nan3),
        }));
        let t = s.truth;
        truth.push(json!({
            "t": t.t, "q": t.q, "qd": t.qd, "qdd": t.qdd, "x_cn": t.x_cn, "f_cn": t.f_cn,
            "f_tr": t.f_tr, "tension": t.tension, "slack": t.slack, "end_stop": t.end_stop,
            "f_cn_observable": t.f_cn_observable, "tau_c": t.tau_c, "q_m": t.q_m,
        }));
        let e = est.step(&sm);
        estimates.push(json!({
            "t": e.t, "x_tr": e.x_tr, "q": e.q, "qd": e.qd, "qdd": e.qdd, "x_cn": e.x_cn,
            "x_cn_dot": e.x_cn_dot, "elongation": e.elongation, "tension": e.tension,
            "f_tr": e.f_tr, "tau_s": e.tau_s, "tau_c": e.tau_c, "f_cn": e.f_cn,
            "tau_c_observer": e.tau_c_observer, "f_cn_observer": e.f_cn_observer,
            "f_cn_unobservable": e.f_cn_unobservable, "d_ab_from_torque": e.d_ab_from_torque,
            "f_tr_tangent_from_f_cn": e.f_tr_tangent_from_f_cn, "f_tr_tangent": e.f_tr_tangent,
            "tilt": e.tilt, "f_cn_sigma": e.f_cn_sigma, "flags": e.flags, "reserved": e.reserved,
        }));
        let terms = uhp_dyn::dynamics_terms(&p, &Vector2::from(t.q), &Vector2::from(t.qd))
            .expect("in workspace");
        let tau_tr = terms.j_tr.transpose() * Vector3::from(t.f_tr);
        let r = obs.step(1e-3, &(terms.m * terms.qd), &tau_tr, &terms.observer_beta());
        residuals.push(r.as_slice().to_vec());
        observer_tau_tr.push(tau_tr.as_slice().to_vec());
    }
    let sim_json = json!({
        "seed": 7, "steps": steps, "observer_gain": [120.0, 80.0], "observer_dt": 1e-3,
        "samples": samples, "truth": truth, "estimates": estimates, "observer_residual": residuals,
        "observer_tau_tr": observer_tau_tr,
    });
    let doc = json!({
        "params": serde_json::to_value(p).expect("params serialize"),
        "inputs": inputs,
        "functions": f,
        "sim": sim_json,
        "size_of_estimate": core::mem::size_of::<uhp_dyn::Estimate>(),
    });
    std::fs::write(&path, serde_json::to_string(&doc).expect("json"))
        .expect("write reference file");
    eprintln!("wrote {path}");
}

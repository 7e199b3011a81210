//! Inputs shared by the benchmarks, and the stateless core of one step.
#![allow(dead_code)]
use nalgebra::{Matrix2, Matrix3x2, Vector2, Vector3};
use uhp_dyn::Sample;
use uhp_kin::{KinError, Params};
use uhp_sim::{SimConfig, Simulator};

/// Inputs of the stateless core: what one estimator step feeds the model.
#[derive(Clone, Copy, Debug)]
pub struct CoreInput {
    pub q_m: Vector2<f64>,
    pub d_ab: Vector2<f64>,
    pub qd: Vector2<f64>,
    pub qdd: Vector2<f64>,
}

/// Everything the stateless core gives.
#[derive(Clone, Copy, Debug, Default)]
pub struct CoreOutput {
    pub x_tr: Vector3<f64>,
    pub q: Vector2<f64>,
    pub x_cn: Vector3<f64>,
    pub j_tr: Matrix3x2<f64>,
    pub j_cn: Matrix3x2<f64>,
    pub tension: [f64; 4],
    pub f_tr: Vector3<f64>,
    pub m: Matrix2<f64>,
    pub c: Vector2<f64>,
    pub g: Vector2<f64>,
    pub tau_c: Vector2<f64>,
    pub f_cn: Vector3<f64>,
}

/// The stateless core of one step through the public API (the budget's
/// definition): SEA forward kinematics, q, x_Cn, J_Tr, J_Cn, tensions and
/// F_Tr, M, c, g, tau_c, minimum-norm F_Cn.
#[inline(never)]
pub fn stateless_core(p: &Params, i: &CoreInput) -> Result<CoreOutput, KinError> {
    let x_tr = uhp_kin::sea_forward_kinematics(p, &i.q_m, &i.d_ab)?;
    let q = uhp_kin::q_from_x_tr(p, &x_tr)?;
    let t = uhp_dyn::dynamics_terms(p, &q, &i.qd)?;
    let elong = uhp_kin::spring_elongation(p, &x_tr, &i.q_m);
    let (tension, _slack) = uhp_dyn::tensions(p, &elong);
    let f_tr = uhp_dyn::transmission_force(p, &x_tr, &tension);
    let tau_c = t.contact_torque(&i.qdd, &f_tr);
    let (f_cn, _n) = uhp_dyn::contact_force_min_norm(&t.j_cn, &tau_c)?;
    Ok(CoreOutput {
        x_tr,
        q,
        x_cn: t.x_cn,
        j_tr: t.j_tr,
        j_cn: t.j_cn,
        tension,
        f_tr,
        m: t.m,
        c: t.c,
        g: t.g,
        tau_c,
        f_cn,
    })
}

/// The simulated robot with a patient pushing: `n` steps of 1 ms.
pub fn simulate(n: usize) -> Vec<uhp_sim::SimStep> {
    let mut cfg = SimConfig::default();
    cfg.human.enabled = true;
    let mut sim = Simulator::new(uhp_kin::Model::default(), cfg).expect("default simulator");
    (0..n).map(|_| sim.step()).collect()
}

/// `n` core inputs from the true state of a simulated run (every 5th ms, so
/// the set spans the motion), deterministic.
pub fn core_inputs(n: usize) -> Vec<CoreInput> {
    simulate(5 * n)
        .iter()
        .step_by(5)
        .map(|s| {
            let t = &s.truth;
            CoreInput {
                q_m: Vector2::from(t.q_m),
                d_ab: Vector2::new(t.elongation[0], t.elongation[1]),
                qd: Vector2::from(t.qd),
                qdd: Vector2::from(t.qdd),
            }
        })
        .collect()
}

/// `n` sensor samples (noisy, every channel) with time kept increasing.
pub fn samples(n: usize) -> Vec<Sample> {
    simulate(n).iter().map(|s| s.sample).collect()
}

//! The dynamics as regressor rows, linear in the parameters a fit estimates:
//! value = Y . theta. Each restates a dynamics function of this crate (the
//! tests check the two agree at random states), for identification.
//!
//! - [`motor`]: Eq. 11 with the corrected Eq. 12 (docs/model.md Sec. 5),
//!   tau_mj = r_j (T_up - T_low) + I_mj q_m'' + B_mj q_m' + F_cj tanh(beta_j q_m'),
//!   T_i = k_i (n0_i + d_i), in theta = [I_mj, B_mj, F_cj, k_up, k_low]
//!   ([`motor_parameters`]); the friction shape and the pretensions are inputs.
//! - [`pantograph`]: M q'' + c + g of the pantograph (docs/model.md Sec. 6),
//!   linear in each body's mass and quadratic in its mass centre:
//!   Y_I + sum_b m_b (Y_b0 + c_b Y_b1 + c_b^2 Y_b2), in theta_b =
//!   [m_b, m_b c_b, m_b c_b^2] ([`body_parameters`]); Y_I is the part of the
//!   inertias, which stay fixed.
use crate::pantograph::dynamics_terms;
use nalgebra::Vector2;
use uhp_kin::sea::{A, B, C, D};
use uhp_kin::{KinError, Params, Real};

/// Springs (upper, lower) on drum j (corrected Eq. 12).
pub const SPRINGS: [(usize, usize); 2] = [(A, C), (B, D)];

/// The row of Eq. 11 for motor j: [q_m'', q_m', friction, r_j (n0_up + d_up),
/// -r_j (n0_low + d_low)], with `friction` = tanh(beta_j q_m') (or a filtered
/// copy of it) and d the elongations of the drum's upper and lower spring.
#[inline]
pub fn motor<V: Real>(
    p: &Params,
    j: usize,
    qd_m: V,
    qdd_m: V,
    friction: V,
    d_up: V,
    d_low: V,
) -> [V; 5] {
    let (up, low) = SPRINGS[j];
    [
        qdd_m,
        qd_m,
        friction,
        (d_up + p.n0[up]) * p.r_m[j],
        -((d_low + p.n0[low]) * p.r_m[j]),
    ]
}

/// theta of [`motor`]: [I_mj, B_mj, F_cj, k_up, k_low].
pub fn motor_parameters(p: &Params, j: usize) -> [f64; 5] {
    let (up, low) = SPRINGS[j];
    [p.i_m[j], p.b_m[j], p.f_c[j], p.k_s[up], p.k_s[low]]
}

/// Y . theta, in the order of the row.
#[inline]
pub fn dot<V: Real, const N: usize>(y: &[V; N], theta: &[f64; N]) -> V {
    let mut s = y[0] * theta[0];
    for k in 1..N {
        s += y[k] * theta[k];
    }
    s
}

/// The pantograph's M q'' + c + g in the masses and mass centres of the
/// bodies E1, E2, E3, ET (both coordinates).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PantographRow {
    /// M q'' + c + g of the inertias alone (masses zero).
    pub inertia: [f64; 2],
    /// Per body: Y_b0, Y_b1, Y_b2 (per kg, per kg m, per kg m^2).
    pub body: [[[f64; 2]; 3]; 4],
}

impl PantographRow {
    /// M q'' + c + g (coordinate i) of the parameters `p`'s masses and
    /// centres: Y . theta, summed as Y_I + sum_b m_b (Y_b0 + c_b Y_b1 + c_b^2 Y_b2).
    pub fn required_force(&self, p: &Params, i: usize) -> f64 {
        let m = [p.m_e1, p.m_e2, p.m_e3, p.m_et];
        let c = [p.c_e1, p.c_e2, p.c_e3, p.c_et];
        let mut f = self.inertia[i];
        for (b, y) in self.body.iter().enumerate() {
            f += m[b] * (y[0][i] + c[b] * y[1][i] + c[b] * c[b] * y[2][i]);
        }
        f
    }
}

/// theta_b of [`pantograph`] per body E1, E2, E3, ET: [m_b, m_b c_b, m_b c_b^2].
pub fn body_parameters(p: &Params) -> [[f64; 3]; 4] {
    let m = [p.m_e1, p.m_e2, p.m_e3, p.m_et];
    let c = [p.c_e1, p.c_e2, p.c_e3, p.c_et];
    core::array::from_fn(|b| [m[b], m[b] * c[b], m[b] * c[b] * c[b]])
}

/// The mass centres at which [`pantograph`] evaluates the model (m).
const C_PROBE: f64 = 0.25;

/// The row of the pantograph dynamics at (q, q', q'') with `p`'s geometry
/// and inertias, read off [`dynamics_terms`] on unit-mass parameter sets:
/// exact, as M, c and g are linear in m_b and quadratic in c_b.
pub fn pantograph(
    p: &Params,
    q: &Vector2<f64>,
    qd: &Vector2<f64>,
    qdd: &Vector2<f64>,
) -> Result<PantographRow, KinError> {
    let force = |p: &Params| -> Result<[f64; 2], KinError> {
        let r = dynamics_terms(p, q, qd)?.required_force(qdd);
        Ok([r[0], r[1]])
    };
    let inertia = force(&unit_body(p, None, true))?;
    let mut body = [[[0.0; 2]; 3]; 4];
    for (b, y) in body.iter_mut().enumerate() {
        let [fm, f0, fp] =
            [-C_PROBE, 0.0, C_PROBE].map(|c| force(&unit_body(p, Some((b, c)), false)));
        let [fm, f0, fp] = [fm?, f0?, fp?];
        for i in 0..2 {
            y[0][i] = f0[i];
            y[1][i] = (fp[i] - fm[i]) / (2.0 * C_PROBE);
            y[2][i] = ((fp[i] + fm[i]) / 2.0 - f0[i]) / (C_PROBE * C_PROBE);
        }
    }
    Ok(PantographRow { inertia, body })
}

/// `p` with every mass zero and, unless `inertias`, every inertia zero; with
/// `body` = (b, c), body b of unit mass with its centre at c.
fn unit_body(p: &Params, body: Option<(usize, f64)>, inertias: bool) -> Params {
    let mut p = *p;
    (p.m_e1, p.m_e2, p.m_e3, p.m_et) = (0.0, 0.0, 0.0, 0.0);
    if !inertias {
        let z = uhp_kin::Inertia::new(0.0, 0.0, 0.0);
        (p.i_e1, p.i_e2, p.i_e3, p.i_et) = (z, z, z, z);
    }
    if let Some((b, c)) = body {
        match b {
            0 => (p.m_e1, p.c_e1) = (1.0, c),
            1 => (p.m_e2, p.c_e2) = (1.0, c),
            2 => (p.m_e3, p.c_e3) = (1.0, c),
            _ => (p.m_et, p.c_et) = (1.0, c),
        }
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sea::{motor_torque, spring_torques, tensions};

    use crate::test_uniform as uniform;

    /// Y . theta is Eq. 11 of `motor_torque` with the spring torques of
    /// `tensions` and `spring_torques`, for every taut state.
    #[test]
    fn motor_rows_restate_the_motor_model() {
        let p = Params::default();
        let mut s = 0x9e37_79b9_7f4a_7c15;
        for _ in 0..1000 {
            let qd = Vector2::new(uniform(&mut s, -3.0, 3.0), uniform(&mut s, -3.0, 3.0));
            let qdd = Vector2::new(uniform(&mut s, -40.0, 40.0), uniform(&mut s, -40.0, 40.0));
            let d: [f64; 4] = core::array::from_fn(|i| uniform(&mut s, -0.9 * p.n0[i], 0.02));
            let want = motor_torque(&p, &qd, &qdd, &spring_torques(&p, &tensions(&p, &d).0));
            for j in 0..2 {
                let (up, low) = SPRINGS[j];
                let fric = libm::tanh(p.beta[j] * qd[j]);
                let y = motor(&p, j, qd[j], qdd[j], fric, d[up], d[low]);
                let got = dot(&y, &motor_parameters(&p, j));
                assert!(
                    (got - want[j]).abs() <= 1e-12 * want[j].abs().max(1.0),
                    "{got} vs {}",
                    want[j]
                );
            }
        }
    }

    /// Y . theta is the model's own M q'' + c + g, for the masses and
    /// centres the row was built with and for others.
    #[test]
    fn pantograph_rows_restate_the_pantograph_dynamics() {
        let p = Params::default();
        let mut s = 0x2545_f491_4f6c_dd1d;
        let mut n = 0;
        for _ in 0..300 {
            let q = Vector2::new(uniform(&mut s, -0.25, 0.25), uniform(&mut s, -0.25, 0.25));
            let qd = Vector2::new(uniform(&mut s, -2.0, 2.0), uniform(&mut s, -2.0, 2.0));
            let qdd = Vector2::new(uniform(&mut s, -20.0, 20.0), uniform(&mut s, -20.0, 20.0));
            let Ok(row) = pantograph(&p, &q, &qd, &qdd) else {
                assert_eq!(
                    dynamics_terms(&p, &q, &qd).err(),
                    Some(KinError::OutOfWorkspace)
                );
                continue;
            };
            let mut other = p;
            other.m_e1 *= uniform(&mut s, 0.5, 2.0);
            other.m_et *= uniform(&mut s, 0.5, 2.0);
            other.c_e2 += uniform(&mut s, -0.05, 0.05);
            other.c_e3 += uniform(&mut s, -0.05, 0.05);
            for m in [p, other] {
                let want = dynamics_terms(&m, &q, &qd).unwrap().required_force(&qdd);
                for i in 0..2 {
                    let got = row.required_force(&m, i);
                    assert!(
                        (got - want[i]).abs() <= 1e-9 * want[i].abs().max(1.0),
                        "{got} vs {} at {q:?}",
                        want[i]
                    );
                }
            }
            n += 1;
        }
        assert!(n > 200, "{n} states inside the workspace");
    }
}

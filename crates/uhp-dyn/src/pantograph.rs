//! Dynamics of the pantograph in q = (alpha, beta) (spec Sec. 4, paper Eqs. 18-23):
//!
//! ```text
//! M(q) q'' + c(q, q') + g(q) = J_Tr^T F_Tr + J_Cn^T F_Cn
//! ```
//!
//! One evaluation of the generic linkage of `uhp_kin` on the nested dual
//! `Dual<Dual<f64, 1>, 2>` gives every body centre with its Jacobian, its
//! velocity and the derivative of that velocity along q: enough for M, dM/dt,
//! dT/dq and so c = dM/dt q' - dT/dq, with no second hand-written formula.
use nalgebra::{Matrix2, Matrix3x2, Vector2, Vector3};
use uhp_kin::pantograph::{linkage, tilt, E1, E2, E3, ET};
use uhp_kin::{Dual, KinError, Params, Real, V3};

/// Time direction (along q'), inner part of [`Jet`].
type TimeDual = Dual<f64, 1>;
/// Gradient over q (2 directions) of quantities carrying their time derivative.
type Jet = Dual<TimeDual, 2>;
/// A quantity with its gradient over q.
type QDual = Dual<f64, 2>;

#[inline(always)]
fn val(f: Jet) -> f64 {
    f.re.re
}
/// d/dt of the quantity along q'.
#[inline(always)]
fn rate(f: Jet) -> f64 {
    f.re.eps[0]
}
/// The quantity as a function of q with its gradient.
#[inline(always)]
fn q_dual(f: Jet) -> QDual {
    Dual::new(f.re.re, [f.eps[0].re, f.eps[1].re])
}
/// Its time derivative as a function of q (q' held) with its gradient.
#[inline(always)]
fn rate_q_dual(f: Jet) -> QDual {
    Dual::new(f.re.eps[0], [f.eps[0].eps[0], f.eps[1].eps[0]])
}
/// Column i of the Jacobian, with its time derivative.
#[inline(always)]
fn jac_time_dual(f: Jet, i: usize) -> TimeDual {
    f.eps[i]
}

/// Diagonal inertia in the gimbal frame of the four bodies.
fn gimbal_inertias(p: &Params) -> [[f64; 3]; 4] {
    [
        p.i_e1.gimbal_diag(),
        p.i_e2.gimbal_diag(),
        p.i_e3.gimbal_diag(),
        p.i_et.gimbal_diag(),
    ]
}

fn masses(p: &Params) -> [f64; 4] {
    [p.m_e1, p.m_e2, p.m_e3, p.m_et]
}

/// Rotational metric of a gimbal Rx(a) Ry(b) body with gimbal-frame inertia
/// diag(Jx, Jy, Jz): its body-frame angular velocity is (a' cos b, b', a' sin b),
/// so T_rot = 1/2 (Jx cos^2 b + Jz sin^2 b) a'^2 + 1/2 Jy b'^2.
#[inline(always)]
fn gimbal_metric<S: Real>(j: &[f64; 3], b: S) -> (S, f64) {
    let (sb, cb) = b.sin_cos();
    (cb * cb * j[0] + sb * sb * j[2], j[1])
}

/// Kinetic energy of the four bodies (Eq. 19), generic in the scalar.
///
/// `v[k]` is the mass-centre velocity of body k; `(b, ad, bd)` are the second
/// gimbal angle and the two angle rates of the bar (k = E1, E2) and of the
/// transverse line (k = E3, ET).
fn kinetic_energy_g<S: Real>(p: &Params, v: &[V3<S>; 4], bar: [S; 3], tr: [S; 3]) -> S {
    let (m, j) = (masses(p), gimbal_inertias(p));
    let mut t = S::cst(0.0);
    for k in 0..4 {
        let [b, ad, bd] = if k < E3 { bar } else { tr };
        let (ja, jb) = gimbal_metric(&j[k], b);
        t += v[k].dot(v[k]) * (0.5 * m[k]) + (ja * ad * ad + bd * bd * jb) * 0.5;
    }
    t
}

/// Mass matrix (Eq. 19 as T = 1/2 q'^T M q'), generic in the scalar:
/// M = sum_k m_k Jv_k^T Jv_k + Jang_k^T diag(gimbal metric) Jang_k.
///
/// `jv[k][i]` is column i of body k's centre Jacobian; the bar's angle
/// Jacobian is the identity, the transverse line's is `jang_t[angle][i]`.
fn mass_matrix_g<S: Real>(
    p: &Params,
    jv: &[[V3<S>; 2]; 4],
    beta: S,
    delta: S,
    jang_t: [[S; 2]; 2],
) -> [[S; 2]; 2] {
    let (m, j) = (masses(p), gimbal_inertias(p));
    let mut out = [[S::cst(0.0); 2]; 2];
    for k in 0..4 {
        let (ja, jb) = gimbal_metric(&j[k], if k < E3 { beta } else { delta });
        for r in 0..2 {
            for c in r..2 {
                let mut v = jv[k][r].dot(jv[k][c]) * m[k];
                if k < E3 {
                    if r == c {
                        v += if r == 0 { ja } else { S::cst(jb) };
                    }
                } else {
                    v += ja * jang_t[0][r] * jang_t[0][c] + jang_t[1][r] * jang_t[1][c] * jb;
                }
                out[r][c] += v;
            }
        }
    }
    out[1][0] = out[0][1];
    out
}

/// All the terms of the equation of motion at (q, q'), from one evaluation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DynTerms {
    pub q: Vector2<f64>,
    pub qd: Vector2<f64>,
    pub x_tr: Vector3<f64>,
    pub x_cn: Vector3<f64>,
    /// x_Cn' = J_Cn q'.
    pub x_cn_dot: Vector3<f64>,
    pub j_tr: Matrix3x2<f64>,
    pub j_cn: Matrix3x2<f64>,
    /// Slider extension d1 (m).
    pub d1: f64,
    /// Transverse line angles (gamma, delta).
    pub gamma_delta: Vector2<f64>,
    /// M(q).
    pub m: Matrix2<f64>,
    /// dM/dt = sum_k dM/dq_k q'_k.
    pub m_dot: Matrix2<f64>,
    /// c(q, q') = dM/dt q' - dT/dq.
    pub c: Vector2<f64>,
    /// g(q) = dU/dq.
    pub g: Vector2<f64>,
    /// dT/dq = 1/2 q'^T (dM/dq) q'; the observer's beta = g - dT/dq.
    pub dt_dq: Vector2<f64>,
    /// Kinetic energy T (J).
    pub kinetic: f64,
    /// Potential energy U = sum m g z (J), zero at z = 0.
    pub potential: f64,
    /// Bar tilt (rad) and the near-singular flag.
    pub tilt: f64,
    pub near_singular: bool,
}

fn check_finite(v: &Vector2<f64>) -> Result<(), KinError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(KinError::NotFinite)
    }
}

/// Every term of the dynamics at (q, q').
pub fn dynamics_terms(
    p: &Params,
    q: &Vector2<f64>,
    qd: &Vector2<f64>,
) -> Result<DynTerms, KinError> {
    check_finite(q)?;
    check_finite(qd)?;
    let seed = |i: usize| -> Jet {
        let mut eps = [TimeDual::cst(0.0); 2];
        eps[i] = TimeDual::cst(1.0);
        Dual::new(Dual::new(q[i], [qd[i]]), eps)
    };
    let l = linkage(p, seed(0), seed(1))?;

    // Mass matrix and its time derivative: Jacobians as time duals.
    let jv: [[V3<TimeDual>; 2]; 4] = core::array::from_fn(|k| {
        core::array::from_fn(|i| l.centres[k].map(|f| jac_time_dual(f, i)))
    });
    let jang_t = [
        [jac_time_dual(l.gamma, 0), jac_time_dual(l.gamma, 1)],
        [jac_time_dual(l.delta, 0), jac_time_dual(l.delta, 1)],
    ];
    let mm = mass_matrix_g(p, &jv, l.beta.re, l.delta.re, jang_t);
    let m = Matrix2::from_fn(|r, c| mm[r][c].re);
    let m_dot = Matrix2::from_fn(|r, c| mm[r][c].eps[0]);

    // Kinetic energy as a function of q (q' held): its gradient is dT/dq.
    let v: [V3<QDual>; 4] = core::array::from_fn(|k| l.centres[k].map(rate_q_dual));
    let bar = [q_dual(l.beta), rate_q_dual(l.alpha), rate_q_dual(l.beta)];
    let tr = [q_dual(l.delta), rate_q_dual(l.gamma), rate_q_dual(l.delta)];
    let t = kinetic_energy_g(p, &v, bar, tr);
    let dt_dq = Vector2::new(t.eps[0], t.eps[1]);

    // Potential energy (Eq. 20, every body including ET) and its gradient.
    let ms = masses(p);
    let mut u = QDual::cst(0.0);
    for k in 0..4 {
        u += q_dual(l.centres[k].z) * (ms[k] * p.gravity);
    }
    let col = |f: V3<Jet>, i: usize| Vector3::new(f.x.eps[i].re, f.y.eps[i].re, f.z.eps[i].re);
    let j_tr = Matrix3x2::from_columns(&[col(l.x_tr, 0), col(l.x_tr, 1)]);
    let j_cn = Matrix3x2::from_columns(&[col(l.x_cn, 0), col(l.x_cn, 1)]);
    let tl = tilt(q);
    Ok(DynTerms {
        q: *q,
        qd: *qd,
        x_tr: l.x_tr.map(val).re(),
        x_cn: l.x_cn.map(val).re(),
        x_cn_dot: l.x_cn.map(rate).re(),
        j_tr,
        j_cn,
        d1: val(l.s) - p.l4,
        gamma_delta: Vector2::new(val(l.gamma), val(l.delta)),
        m,
        m_dot,
        c: m_dot * qd - dt_dq,
        g: Vector2::new(u.eps[0], u.eps[1]),
        dt_dq,
        kinetic: t.re,
        potential: u.re,
        tilt: tl,
        near_singular: tl > p.max_tilt() - p.near_singular_margin,
    })
}

/// M(q), symmetric positive definite inside the workspace.
pub fn mass_matrix(p: &Params, q: &Vector2<f64>) -> Result<Matrix2<f64>, KinError> {
    Ok(dynamics_terms(p, q, &Vector2::zeros())?.m)
}

/// dM/dq_k for k = 0, 1 (the directional derivative of M along e_k).
pub fn mass_matrix_derivative(p: &Params, q: &Vector2<f64>) -> Result<[Matrix2<f64>; 2], KinError> {
    Ok([
        dynamics_terms(p, q, &Vector2::new(1.0, 0.0))?.m_dot,
        dynamics_terms(p, q, &Vector2::new(0.0, 1.0))?.m_dot,
    ])
}

/// The Coriolis/centrifugal vector c(q, q').
pub fn coriolis(p: &Params, q: &Vector2<f64>, qd: &Vector2<f64>) -> Result<Vector2<f64>, KinError> {
    Ok(dynamics_terms(p, q, qd)?.c)
}

/// The Christoffel-form Coriolis matrix C(q, q') with C q' = c and
/// dM/dt - 2C skew-symmetric.
pub fn coriolis_matrix(
    p: &Params,
    q: &Vector2<f64>,
    qd: &Vector2<f64>,
) -> Result<Matrix2<f64>, KinError> {
    check_finite(qd)?;
    let dm = mass_matrix_derivative(p, q)?;
    Ok(Matrix2::from_fn(|i, j| {
        (0..2)
            .map(|k| 0.5 * (dm[k][(i, j)] + dm[j][(i, k)] - dm[i][(j, k)]) * qd[k])
            .sum()
    }))
}

/// The gravity vector g(q) = dU/dq.
pub fn gravity(p: &Params, q: &Vector2<f64>) -> Result<Vector2<f64>, KinError> {
    Ok(dynamics_terms(p, q, &Vector2::zeros())?.g)
}

/// Kinetic energy T(q, q') (J).
pub fn kinetic_energy(p: &Params, q: &Vector2<f64>, qd: &Vector2<f64>) -> Result<f64, KinError> {
    Ok(dynamics_terms(p, q, qd)?.kinetic)
}

/// Potential energy U(q) = sum_k m_k g z_k (J).
pub fn potential_energy(p: &Params, q: &Vector2<f64>) -> Result<f64, KinError> {
    Ok(dynamics_terms(p, q, &Vector2::zeros())?.potential)
}

impl DynTerms {
    /// M q'' + c + g: the generalized force the mechanism needs for q''.
    pub fn required_force(&self, qdd: &Vector2<f64>) -> Vector2<f64> {
        self.m * qdd + self.c + self.g
    }

    /// The generalized contact force by inverse dynamics:
    /// tau_c = M q'' + c + g - J_Tr^T F_Tr (spec Sec. 4).
    pub fn contact_torque(&self, qdd: &Vector2<f64>, f_tr: &Vector3<f64>) -> Vector2<f64> {
        self.required_force(qdd) - self.j_tr.transpose() * f_tr
    }

    /// Forward dynamics: q'' = M^-1 (J_Tr^T F_Tr + J_Cn^T F_Cn - c - g).
    pub fn acceleration(
        &self,
        f_tr: &Vector3<f64>,
        f_cn: &Vector3<f64>,
    ) -> Result<Vector2<f64>, KinError> {
        let rhs = self.j_tr.transpose() * f_tr + self.j_cn.transpose() * f_cn - self.c - self.g;
        solve2(&self.m, &rhs).ok_or(KinError::OutOfWorkspace)
    }

    /// The momentum observer's beta(q, q') = g - dT/dq (= g - C^T q').
    pub fn observer_beta(&self) -> Vector2<f64> {
        self.g - self.dt_dq
    }
}

/// tau_c = M q'' + c + g - J_Tr^T F_Tr at (q, q', q'').
pub fn inverse_dynamics(
    p: &Params,
    q: &Vector2<f64>,
    qd: &Vector2<f64>,
    qdd: &Vector2<f64>,
    f_tr: &Vector3<f64>,
) -> Result<Vector2<f64>, KinError> {
    check_finite(qdd)?;
    if !f_tr.iter().all(|v| v.is_finite()) {
        return Err(KinError::NotFinite);
    }
    Ok(dynamics_terms(p, q, qd)?.contact_torque(qdd, f_tr))
}

/// q'' under the cable force F_Tr and the contact force F_Cn.
pub fn forward_dynamics(
    p: &Params,
    q: &Vector2<f64>,
    qd: &Vector2<f64>,
    f_tr: &Vector3<f64>,
    f_cn: &Vector3<f64>,
) -> Result<Vector2<f64>, KinError> {
    if !(f_tr.iter().chain(f_cn.iter()).all(|v| v.is_finite())) {
        return Err(KinError::NotFinite);
    }
    dynamics_terms(p, q, qd)?.acceleration(f_tr, f_cn)
}

/// Solve the 2x2 system A x = b; None if A is singular.
pub fn solve2(a: &Matrix2<f64>, b: &Vector2<f64>) -> Option<Vector2<f64>> {
    let det = a[(0, 0)] * a[(1, 1)] - a[(0, 1)] * a[(1, 0)];
    let scale = a.abs().max().max(f64::MIN_POSITIVE);
    if !(det.abs() > 1e-14 * scale * scale) {
        return None;
    }
    let x = Vector2::new(
        (a[(1, 1)] * b[0] - a[(0, 1)] * b[1]) / det,
        (a[(0, 0)] * b[1] - a[(1, 0)] * b[0]) / det,
    );
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The minimum-norm contact force for a generalized contact force:
/// F_Cn = J_Cn (J_Cn^T J_Cn)^-1 tau_c, with the unit normal of the plane the
/// handle moves in (the unobservable direction).
pub fn contact_force_min_norm(
    j_cn: &Matrix3x2<f64>,
    tau_c: &Vector2<f64>,
) -> Result<(Vector3<f64>, Vector3<f64>), KinError> {
    let w = solve2(&(j_cn.transpose() * j_cn), tau_c).ok_or(KinError::OutOfWorkspace)?;
    let n = j_cn.column(0).cross(&j_cn.column(1));
    let nn = n.norm();
    if !(nn > 0.0) {
        return Err(KinError::OutOfWorkspace);
    }
    Ok((j_cn * w, n / nn))
}

/// The projector onto the column space of a 3x2 Jacobian, J (J^T J)^-1 J^T.
fn tangent_projection(j: &Matrix3x2<f64>, v: &Vector3<f64>) -> Option<Vector3<f64>> {
    solve2(&(j.transpose() * j), &(j.transpose() * v)).map(|w| j * w)
}

/// The part of F_Tr tangent to the sphere of P_Tr, J_Tr (J_Tr^T J_Tr)^-1 J_Tr^T F_Tr:
/// the part the pantograph model determines (spec Sec. 4, paper test 3).
pub fn f_tr_tangent(j_tr: &Matrix3x2<f64>, f_tr: &Vector3<f64>) -> Result<Vector3<f64>, KinError> {
    tangent_projection(j_tr, f_tr).ok_or(KinError::OutOfWorkspace)
}

/// The observable part of a contact force, J_Cn (J_Cn^T J_Cn)^-1 J_Cn^T F_Cn.
pub fn f_cn_observable(
    j_cn: &Matrix3x2<f64>,
    f_cn: &Vector3<f64>,
) -> Result<Vector3<f64>, KinError> {
    tangent_projection(j_cn, f_cn).ok_or(KinError::OutOfWorkspace)
}

/// Paper test 3, pantograph path: the tangential F_Tr that the pantograph
/// model predicts from the motion and a measured F_Cn,
/// J_Tr (J_Tr^T J_Tr)^-1 (M q'' + c + g - J_Cn^T F_Cn).
pub fn f_tr_tangent_from_contact(
    terms: &DynTerms,
    qdd: &Vector2<f64>,
    f_cn: &Vector3<f64>,
) -> Result<Vector3<f64>, KinError> {
    let tau_tr = terms.required_force(qdd) - terms.j_cn.transpose() * f_cn;
    solve2(&(terms.j_tr.transpose() * terms.j_tr), &tau_tr)
        .map(|w| terms.j_tr * w)
        .ok_or(KinError::OutOfWorkspace)
}

/// Indices of bodies, re-exported for callers that name them.
pub const BODIES: [usize; 4] = [E1, E2, E3, ET];

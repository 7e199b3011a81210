//! Dynamics of the pantograph in q = (alpha, beta) (docs/model.md Sec. 6, paper Eqs. 18-23):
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
use uhp_kin::pantograph::{axis_tilt, linkage_checked, E1, E2, E3, ET};
use uhp_kin::{Dual, KinError, Lanes, Model, Params, Real, V3};

/// Time direction (along q'), inner part of [`Jet`]. `V` is the value
/// type: `f64`, or lanes of samples (`uhp_kin::F64s`).
type TimeDual<V> = Dual<V, 1>;
/// Gradient over q (2 directions) of quantities carrying their time derivative.
type Jet<V> = Dual<TimeDual<V>, 2>;
/// A quantity with its gradient over q.
type QDual<V = f64> = Dual<V, 2>;

#[inline(always)]
fn val<V: Lanes>(f: Jet<V>) -> V {
    f.re.re
}
/// d/dt of the quantity along q'.
#[inline(always)]
fn rate<V: Lanes>(f: Jet<V>) -> V {
    f.re.eps[0]
}
/// The quantity as a function of q with its gradient.
#[inline(always)]
fn q_dual<V: Lanes>(f: Jet<V>) -> QDual<V> {
    Dual::new(f.re.re, [f.eps[0].re, f.eps[1].re])
}
/// Its time derivative as a function of q (q' held) with its gradient.
#[inline(always)]
fn rate_q_dual<V: Lanes>(f: Jet<V>) -> QDual<V> {
    Dual::new(f.re.eps[0], [f.eps[0].eps[0], f.eps[1].eps[0]])
}
/// Column i of the Jacobian, with its time derivative.
#[inline(always)]
fn jac_time_dual<V: Lanes>(f: Jet<V>, i: usize) -> TimeDual<V> {
    f.eps[i]
}

/// `m x` in nalgebra's order (column by column: m[:,0] x0, then + m[:,1] x1),
/// so that the generic code gives nalgebra's f64 results bit for bit.
#[inline(always)]
pub(crate) fn mat2_vec<V: Lanes>(m: &Matrix2<V>, x: [V; 2]) -> [V; 2] {
    let mut y = [m[(0, 0)] * x[0], m[(1, 0)] * x[0]];
    for (i, y) in y.iter_mut().enumerate() {
        *y = m[(i, 1)] * x[1] + *y;
    }
    y
}

/// `j x` for a 3x2 `j`, in nalgebra's order.
#[inline(always)]
pub(crate) fn mat32_vec<V: Lanes>(j: &Matrix3x2<V>, x: [V; 2]) -> V3<V> {
    let c = |i: usize| j[(i, 1)] * x[1] + j[(i, 0)] * x[0];
    V3::new(c(0), c(1), c(2))
}

/// `j^T v` for a 3x2 `j`, in nalgebra's order (`j.transpose() * v`).
#[inline(always)]
pub(crate) fn mat32_tr_vec<V: Lanes>(j: &Matrix3x2<V>, v: V3<V>) -> [V; 2] {
    let c = |i: usize| j[(2, i)] * v.z + (j[(1, i)] * v.y + j[(0, i)] * v.x);
    [c(0), c(1)]
}

/// `j^T j` for a 3x2 `j`, in nalgebra's order.
#[inline(always)]
fn gram<V: Lanes>(j: &Matrix3x2<V>) -> Matrix2<V> {
    Matrix2::from_fn(|r, c| j[(2, r)] * j[(2, c)] + (j[(1, r)] * j[(1, c)] + j[(0, r)] * j[(0, c)]))
}

fn masses(p: &Params) -> [f64; 4] {
    [p.m_e1, p.m_e2, p.m_e3, p.m_et]
}

/// Gimbal-frame diagonal inertia of the bodies turning with each gimbal:
/// E1 + E2 with the bar, E3 + ET with the transverse line.
fn group_inertias(p: &Params) -> [[f64; 3]; 2] {
    let add = |a: [f64; 3], b: [f64; 3]| [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
    [
        add(p.i_e1.gimbal_diag(), p.i_e2.gimbal_diag()),
        add(p.i_e3.gimbal_diag(), p.i_et.gimbal_diag()),
    ]
}

/// The a'^2 coefficient of a gimbal body's rotational energy. A gimbal
/// Rx(a) Ry(b) with gimbal-frame inertia diag(Jx, Jy, Jz) has body-frame
/// angular velocity (a' cos b, b', a' sin b), so
/// T_rot = 1/2 (Jx cos^2 b + Jz sin^2 b) a'^2 + 1/2 Jy b'^2, and with the up
/// axis u = (sin b, ...) cos^2 b = 1 - u_x^2: no trigonometry needed.
#[inline(always)]
fn gimbal_metric<S: Real>(j: &[f64; 3], u_x: S) -> S {
    let s2 = u_x * u_x;
    (S::cst(1.0) - s2) * j[0] + s2 * j[2]
}

/// Gimbal angle rates from the up axis u and its rate (or any derivative) du:
/// a' = (u_y du_z - u_z du_y) / (u_y^2 + u_z^2), b' = du_x / sqrt(u_y^2 + u_z^2),
/// the derivatives of a = atan2(-u_y, u_z), b = asin(u_x).
#[inline(always)]
fn gimbal_rates<S: Real>(u: V3<S>, inv_c2: S, inv_c: S, du: V3<S>) -> [S; 2] {
    [(u.y * du.z - u.z * du.y) * inv_c2, du.x * inv_c]
}

/// 1 / cos^2 b and 1 / cos b of a gimbal's second angle from its up axis.
#[inline(always)]
fn inv_cos<S: Real>(u: V3<S>) -> (S, S) {
    let c2 = u.y * u.y + u.z * u.z;
    let inv_c = c2.sqrt().recip();
    (inv_c * inv_c, inv_c)
}

/// The translational kinetic energy, collapsed along the bars. Every mass
/// centre lies on a bar (docs/model.md Sec. 6, Bodies): E1 and E2 on the line through
/// P_E along u_a, at distances c_E1 and s - c_E2; E3 and ET on the line
/// through P_G along u_t, at -c_E3 and -c_ET. With |u| = 1, u . u' = 0, so
/// sum_k m_k |v_k|^2 = A |u_a'|^2 + m_E2 s'^2 + B |u_t'|^2 with
/// A = m_E1 c_E1^2 + m_E2 (s - c_E2)^2 and B = m_E3 c_E3^2 + m_ET c_ET^2:
/// three products of 3-vectors instead of four. `bar_form_matches_the_centres`
/// checks it against the linkage's own centres.
#[inline(always)]
fn bar_coefficients<S: Real>(p: &Params, s: S) -> (S, f64, f64) {
    let d = s - p.c_e2;
    let a = d * d * p.m_e2 + p.m_e1 * p.c_e1 * p.c_e1;
    (
        a,
        p.m_e2,
        p.m_e3 * p.c_e3 * p.c_e3 + p.m_et * p.c_et * p.c_et,
    )
}

/// The kinematic quantities the energies need, generic in the scalar: the
/// bar axis u_a and the slider length s, the transverse axis u_t, and the
/// derivatives of the three along one direction (a time rate, or one
/// column of the Jacobian).
#[derive(Clone, Copy)]
struct Axes<S> {
    u_a_x: S,
    s: S,
    u_t: V3<S>,
}

/// Kinetic energy of the four bodies (Eq. 19), generic in the scalar:
/// translation along the bars ([`bar_coefficients`], from the rates of u_a,
/// s and u_t) plus the rotation of the bar (angle rates q', second angle
/// from u_a) and of the transverse line (rates from its axis u_t and the
/// axis rate du_t).
fn kinetic_energy_g<S: Real>(
    p: &Params,
    x: &Axes<S>,
    du_a: V3<S>,
    ds: S,
    du_t: V3<S>,
    qd: [S; 2],
) -> S {
    let [jb, jt] = group_inertias(p);
    let (a, m2, b) = bar_coefficients(p, x.s);
    let mut t = a * du_a.dot(du_a) + ds * ds * m2 + du_t.dot(du_t) * b;
    t += gimbal_metric(&jb, x.u_a_x) * qd[0] * qd[0] + qd[1] * qd[1] * jb[1];
    let (ic2, ic) = inv_cos(x.u_t);
    let [gd, dd] = gimbal_rates(x.u_t, ic2, ic, du_t);
    t += gimbal_metric(&jt, x.u_t.x) * gd * gd + dd * dd * jt[1];
    t * 0.5
}

/// Mass matrix (Eq. 19 as T = 1/2 q'^T M q'), generic in the scalar: the
/// bilinear form of [`kinetic_energy_g`] on the Jacobian columns `ju_a`,
/// `js`, `ju_t` (the bar's angles are q itself; the transverse line's
/// follow from its axis Jacobian).
fn mass_matrix_g<S: Real>(
    p: &Params,
    x: &Axes<S>,
    ju_a: [V3<S>; 2],
    js: [S; 2],
    ju_t: [V3<S>; 2],
) -> [[S; 2]; 2] {
    let [jb, jt] = group_inertias(p);
    let (a, m2, b) = bar_coefficients(p, x.s);
    let (ic2, ic) = inv_cos(x.u_t);
    let r0 = gimbal_rates(x.u_t, ic2, ic, ju_t[0]);
    let r1 = gimbal_rates(x.u_t, ic2, ic, ju_t[1]);
    let jang = [[r0[0], r1[0]], [r0[1], r1[1]]]; // [angle][q_i]
    let a_t = gimbal_metric(&jt, x.u_t.x);
    let mut out = [[S::cst(0.0); 2]; 2];
    for r in 0..2 {
        for c in r..2 {
            out[r][c] = a * ju_a[r].dot(ju_a[c])
                + js[r] * js[c] * m2
                + ju_t[r].dot(ju_t[c]) * b
                + a_t * jang[0][r] * jang[0][c]
                + jang[1][r] * jang[1][c] * jt[1];
        }
    }
    out[0][0] += gimbal_metric(&jb, x.u_a_x);
    out[1][1] += S::cst(jb[1]);
    out[1][0] = out[0][1];
    out
}

/// All the terms of the equation of motion at (q, q'), from one evaluation.
/// `V` is `f64`, or lanes of samples (`uhp_kin::F64s`) for the batch core.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DynTerms<V: Lanes = f64> {
    pub q: Vector2<V>,
    pub qd: Vector2<V>,
    pub x_tr: Vector3<V>,
    pub x_cn: Vector3<V>,
    /// x_Cn' = J_Cn q'.
    pub x_cn_dot: Vector3<V>,
    pub j_tr: Matrix3x2<V>,
    pub j_cn: Matrix3x2<V>,
    /// Slider extension d1 (m).
    pub d1: V,
    /// Transverse line angles (gamma, delta).
    pub gamma_delta: Vector2<V>,
    /// M(q).
    pub m: Matrix2<V>,
    /// dM/dt = sum_k dM/dq_k q'_k.
    pub m_dot: Matrix2<V>,
    /// c(q, q') = dM/dt q' - dT/dq.
    pub c: Vector2<V>,
    /// g(q) = dU/dq.
    pub g: Vector2<V>,
    /// dT/dq = 1/2 q'^T (dM/dq) q'; the observer's beta = g - dT/dq.
    pub dt_dq: Vector2<V>,
    /// Kinetic energy T (J).
    pub kinetic: V,
    /// Potential energy U = sum m g z (J), zero at z = 0.
    pub potential: V,
    /// Bar tilt (rad) and the near-singular flag.
    pub tilt: V,
    pub near_singular: V::Mask,
}

fn check_finite(v: &Vector2<f64>) -> Result<(), KinError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(KinError::NotFinite)
    }
}

#[inline(always)]
fn arr<V: Lanes>(v: &Vector2<V>) -> [V; 2] {
    [v[0], v[1]]
}

/// Every term of the dynamics at (q, q').
pub fn dynamics_terms(
    p: &Params,
    q: &Vector2<f64>,
    qd: &Vector2<f64>,
) -> Result<DynTerms, KinError> {
    dynamics_terms_impl(p, arr(q), arr(qd), Tilt::Angle(p.max_tilt()), true, &mut ())
}

/// [`dynamics_terms`] with the model's cached `max_tilt` (no asin per
/// call): the same terms, bit for bit.
pub fn dynamics_terms_for(
    m: &Model,
    q: &Vector2<f64>,
    qd: &Vector2<f64>,
) -> Result<DynTerms, KinError> {
    dynamics_terms_impl(m, arr(q), arr(qd), Tilt::Angle(m.max_tilt()), true, &mut ())
}

/// [`dynamics_terms`] for the estimator's step: the model's cached
/// `max_tilt` (no asin per call) and `gamma_delta` left NaN (two libm calls
/// the estimator has no use for). Every other field is the same, bit for bit.
pub(crate) fn dynamics_terms_lean(
    m: &Model,
    q: &Vector2<f64>,
    qd: &Vector2<f64>,
) -> Result<DynTerms, KinError> {
    dynamics_terms_impl(
        m,
        arr(q),
        arr(qd),
        Tilt::Angle(m.max_tilt()),
        false,
        &mut (),
    )
}

/// How [`dynamics_terms_impl`] gets the bar's tilt and the near-singular flag.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Tilt<'a> {
    /// The angle (an atan2), and the flag from it against `max_tilt` (rad).
    Angle(f64),
    /// The flag alone, without the atan2 (`DynTerms::tilt` is NaN).
    Flag(&'a TiltLimit),
}

/// The near-singular threshold `max_tilt - near_singular_margin` with its
/// cosine and sine: the flag "tilt > threshold" as the sign of a cross
/// product, bit for bit the comparison of the atan2 (which costs 5 % of the
/// stateless core).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct TiltLimit {
    threshold: f64,
    cos: f64,
    sin: f64,
}

impl TiltLimit {
    pub(crate) fn new(m: &Model) -> Self {
        let threshold = m.near_singular_tilt();
        TiltLimit {
            threshold,
            cos: libm::cos(threshold),
            sin: libm::sin(threshold),
        }
    }

    /// atan2(|u_xy|, u_z) > threshold, lane-wise. With r = |u_xy| >= 0 and
    /// the threshold in (0, pi/2) (validated), that is d = r cos - z sin > 0:
    /// d = |u| sin(tilt - threshold) up to a few ulp of |u|, and the atan2
    /// is within an ulp, so outside |d| <= 1e-9 (r + |z|) (the tilt within
    /// about 1e-9 rad of the threshold) the sign decides; inside, the atan2
    /// does, for every lane. A NaN lane is false both ways.
    #[inline(always)]
    fn exceeded<V: Lanes>(&self, u: V3<V>) -> V::Mask {
        let r = (u.x * u.x + u.y * u.y).sqrt();
        let d = r * self.cos - u.z * self.sin;
        let band = d.abs().le((r + u.z.abs()) * 1e-9);
        if V::any(band) {
            axis_tilt(u).gt(V::cst(self.threshold))
        } else {
            d.gt(V::cst(0.0))
        }
    }
}

/// One implementation for both (a run-time switch), generic in the value
/// type (one sample or lanes of samples); a lane failing a check joins
/// `failed`. Always inlined, like `linkage_checked`: the terms are ~50
/// numbers of `V` that a call would copy out.
#[inline(always)]
pub(crate) fn dynamics_terms_impl<V: Lanes>(
    p: &Params,
    q: [V; 2],
    qd: [V; 2],
    tilt: Tilt<'_>,
    gimbal_angles: bool,
    failed: &mut V::Failed,
) -> Result<DynTerms<V>, KinError> {
    V::check(
        failed,
        q[0].is_finite() & q[1].is_finite(),
        KinError::NotFinite,
    )?;
    V::check(
        failed,
        qd[0].is_finite() & qd[1].is_finite(),
        KinError::NotFinite,
    )?;
    let seed = |i: usize| -> Jet<V> {
        let mut eps = [TimeDual::cst(0.0); 2];
        eps[i] = TimeDual::cst(1.0);
        Dual::new(Dual::new(q[i], [qd[i]]), eps)
    };
    let l = linkage_checked(p, seed(0), seed(1), failed)?;

    // Mass matrix and its time derivative: Jacobian columns as time duals.
    let time = |v: V3<Jet<V>>| v.map(|f| f.re);
    let jac = |v: V3<Jet<V>>, i: usize| v.map(|f| jac_time_dual(f, i));
    let axes_t = Axes {
        u_a_x: l.u_a.x.re,
        s: l.s.re,
        u_t: time(l.u_t),
    };
    let mm = mass_matrix_g(
        p,
        &axes_t,
        [jac(l.u_a, 0), jac(l.u_a, 1)],
        [jac_time_dual(l.s, 0), jac_time_dual(l.s, 1)],
        [jac(l.u_t, 0), jac(l.u_t, 1)],
    );
    let m = Matrix2::from_fn(|r, c| mm[r][c].re);
    let m_dot = Matrix2::from_fn(|r, c| mm[r][c].eps[0]);

    // Kinetic energy as a function of q (q' held): its gradient is dT/dq.
    let axes_q = Axes {
        u_a_x: q_dual(l.u_a.x),
        s: q_dual(l.s),
        u_t: l.u_t.map(q_dual),
    };
    let held = |v: V| Dual::new(v, [V::cst(0.0); 2]);
    let qd_c = [held(qd[0]), held(qd[1])];
    let t = kinetic_energy_g(
        p,
        &axes_q,
        l.u_a.map(rate_q_dual),
        rate_q_dual(l.s),
        l.u_t.map(rate_q_dual),
        qd_c,
    );
    let dt_dq = Vector2::new(t.eps[0], t.eps[1]);

    // Potential energy (Eq. 20, every body including ET) and its gradient.
    let ms = masses(p);
    let mut u = QDual::<V>::cst(0.0);
    #[allow(clippy::needless_range_loop)] // k indexes centres and ms alike
    for k in 0..4 {
        u += q_dual(l.centres[k].z) * (ms[k] * p.gravity);
    }
    let col = |f: V3<Jet<V>>, i: usize| Vector3::new(f.x.eps[i].re, f.y.eps[i].re, f.z.eps[i].re);
    let j_tr = Matrix3x2::from_columns(&[col(l.x_tr, 0), col(l.x_tr, 1)]);
    let j_cn = Matrix3x2::from_columns(&[col(l.x_cn, 0), col(l.x_cn, 1)]);
    let u_a = l.u_a.map(val);
    let (tl, near_singular) = match tilt {
        Tilt::Angle(max_tilt) => {
            let tl = axis_tilt(u_a);
            (tl, tl.gt(V::cst(max_tilt - p.near_singular_margin)))
        }
        Tilt::Flag(limit) => (V::cst(f64::NAN), limit.exceeded(u_a)),
    };
    let m_dot_qd = mat2_vec(&m_dot, qd);
    Ok(DynTerms {
        q: Vector2::new(q[0], q[1]),
        qd: Vector2::new(qd[0], qd[1]),
        x_tr: l.x_tr.map(val).na(),
        x_cn: l.x_cn.map(val).na(),
        x_cn_dot: l.x_cn.map(rate).na(),
        j_tr,
        j_cn,
        d1: val(l.s) - p.l4,
        gamma_delta: if gimbal_angles {
            let (g, d) = uhp_kin::pantograph::gimbal_angles(l.u_t.map(val));
            Vector2::new(g, d)
        } else {
            Vector2::repeat(V::cst(f64::NAN))
        },
        m,
        m_dot,
        c: Vector2::new(m_dot_qd[0] - dt_dq[0], m_dot_qd[1] - dt_dq[1]),
        g: Vector2::new(u.eps[0], u.eps[1]),
        dt_dq,
        kinetic: t.re,
        potential: u.re,
        tilt: tl,
        near_singular,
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
    /// tau_c = M q'' + c + g - J_Tr^T F_Tr (docs/model.md Sec. 6).
    pub fn contact_torque(&self, qdd: &Vector2<f64>, f_tr: &Vector3<f64>) -> Vector2<f64> {
        let [a, b] = self.contact_torque_g(arr(qdd), V3::from_na(f_tr));
        Vector2::new(a, b)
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

impl<V: Lanes> DynTerms<V> {
    /// [`DynTerms::contact_torque`] for any value type (nalgebra's order).
    #[inline(always)]
    pub(crate) fn contact_torque_g(&self, qdd: [V; 2], f_tr: V3<V>) -> [V; 2] {
        let mq = mat2_vec(&self.m, qdd);
        let jf = mat32_tr_vec(&self.j_tr, f_tr);
        [0, 1].map(|i| mq[i] + self.c[i] + self.g[i] - jf[i])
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
    let (x, ok) = solve2_g(a, arr(b));
    ok.then(|| Vector2::new(x[0], x[1]))
}

/// [`solve2`] for any value type: the solution and where it is valid.
#[inline(always)]
fn solve2_g<V: Lanes>(a: &Matrix2<V>, b: [V; 2]) -> ([V; 2], V::Mask) {
    Factor2::new(a).solve(b)
}

/// A 2x2 matrix with its determinant and regularity test, for several
/// right-hand sides: each [`Factor2::solve`] is bit for bit [`solve2`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct Factor2<V: Lanes = f64> {
    a: Matrix2<V>,
    det: V,
    regular: V::Mask,
}

impl<V: Lanes> Factor2<V> {
    #[inline(always)]
    pub(crate) fn new(a: &Matrix2<V>) -> Self {
        let det = a[(0, 0)] * a[(1, 1)] - a[(0, 1)] * a[(1, 0)];
        let mut scale = a[(0, 0)].abs();
        for v in [a[(1, 0)], a[(0, 1)], a[(1, 1)]] {
            let v = v.abs();
            scale = V::select(v.gt(scale), v, scale);
        }
        let tiny = V::cst(f64::MIN_POSITIVE);
        let scale = V::select(scale.lt(tiny), tiny, scale);
        let regular = det.abs().gt(scale * 1e-14 * scale);
        Self {
            a: *a,
            det,
            regular,
        }
    }

    /// A x = b and where it is valid.
    #[inline(always)]
    pub(crate) fn solve(&self, b: [V; 2]) -> ([V; 2], V::Mask) {
        let (a, det) = (&self.a, self.det);
        let x = [
            (a[(1, 1)] * b[0] - a[(0, 1)] * b[1]) / det,
            (a[(0, 0)] * b[1] - a[(1, 0)] * b[0]) / det,
        ];
        (x, self.regular & x[0].is_finite() & x[1].is_finite())
    }
}

impl Factor2 {
    /// The determinant a00 a11 - a01 a10.
    pub(crate) fn det(&self) -> f64 {
        self.det
    }

    /// [`solve2`] with this matrix.
    #[inline(always)]
    pub(crate) fn solve2(&self, b: &Vector2<f64>) -> Option<Vector2<f64>> {
        let (x, ok) = self.solve(arr(b));
        ok.then(|| Vector2::new(x[0], x[1]))
    }
}

/// The gram matrix J^T J of a 3x2 Jacobian, factored once for several
/// projections through J (the estimator's F_Cn and the observer's, or the
/// two tangential F_Tr): each result is bit for bit the single-use
/// function's.
#[derive(Clone, Copy, Debug)]
pub(crate) struct JacobianGram {
    j: Matrix3x2<f64>,
    gram: Factor2,
}

impl JacobianGram {
    #[inline(always)]
    pub(crate) fn new(j: &Matrix3x2<f64>) -> Self {
        Self {
            j: *j,
            gram: Factor2::new(&gram(j)),
        }
    }

    /// J (J^T J)^-1 tau: [`contact_force_min_norm`]'s force without the
    /// normal; with tau = J^T v, the projection of v onto J's columns.
    #[inline(always)]
    pub(crate) fn lift(&self, tau: &Vector2<f64>) -> Result<Vector3<f64>, KinError> {
        let (w, ok) = self.gram.solve(arr(tau));
        if ok {
            Ok(mat32_vec(&self.j, w).na())
        } else {
            Err(KinError::OutOfWorkspace)
        }
    }

    /// The unit normal of J's column space, as [`contact_force_min_norm`]
    /// gives it (None where J's columns are parallel).
    #[inline(always)]
    pub(crate) fn normal(&self) -> Option<Vector3<f64>> {
        let (n, ok) = column_normal(&self.j);
        ok.then(|| n.na())
    }
}

/// a x b of the columns of a 3x2 `j`, normalised, and whether it has a length.
#[inline(always)]
fn column_normal<V: Lanes>(j_cn: &Matrix3x2<V>) -> (V3<V>, V::Mask) {
    let col = |c: usize| V3::new(j_cn[(0, c)], j_cn[(1, c)], j_cn[(2, c)]);
    let (a, b) = (col(0), col(1));
    let n = V3::new(
        a.y * b.z - a.z * b.y,
        a.z * b.x - a.x * b.z,
        a.x * b.y - a.y * b.x,
    );
    let nn = n.norm();
    (V3::new(n.x / nn, n.y / nn, n.z / nn), nn.gt(V::cst(0.0)))
}

/// The minimum-norm contact force for a generalized contact force:
/// F_Cn = J_Cn (J_Cn^T J_Cn)^-1 tau_c, with the unit normal of the plane the
/// handle moves in (the unobservable direction).
pub fn contact_force_min_norm(
    j_cn: &Matrix3x2<f64>,
    tau_c: &Vector2<f64>,
) -> Result<(Vector3<f64>, Vector3<f64>), KinError> {
    let (f, n) = contact_force_min_norm_g(j_cn, arr(tau_c), &mut ())?;
    Ok((f.na(), n.na()))
}

/// [`contact_force_min_norm`] for any value type; a lane failing a check
/// joins `failed`.
#[inline(always)]
pub(crate) fn contact_force_min_norm_g<V: Lanes>(
    j_cn: &Matrix3x2<V>,
    tau_c: [V; 2],
    failed: &mut V::Failed,
) -> Result<(V3<V>, V3<V>), KinError> {
    let (w, regular) = solve2_g(&gram(j_cn), tau_c);
    V::check(failed, regular, KinError::OutOfWorkspace)?;
    let (n, has_length) = column_normal(j_cn);
    V::check(failed, has_length, KinError::OutOfWorkspace)?;
    Ok((mat32_vec(j_cn, w), n))
}

/// The projector onto the column space of a 3x2 Jacobian, J (J^T J)^-1 J^T.
fn tangent_projection(j: &Matrix3x2<f64>, v: &Vector3<f64>) -> Result<Vector3<f64>, KinError> {
    JacobianGram::new(j).lift(&(j.transpose() * v))
}

/// The part of F_Tr tangent to the sphere of P_Tr, J_Tr (J_Tr^T J_Tr)^-1 J_Tr^T F_Tr:
/// the part the pantograph model determines (docs/model.md Sec. 6, paper test 3).
pub fn f_tr_tangent(j_tr: &Matrix3x2<f64>, f_tr: &Vector3<f64>) -> Result<Vector3<f64>, KinError> {
    tangent_projection(j_tr, f_tr)
}

/// The observable part of a contact force, J_Cn (J_Cn^T J_Cn)^-1 J_Cn^T F_Cn.
pub fn f_cn_observable(
    j_cn: &Matrix3x2<f64>,
    f_cn: &Vector3<f64>,
) -> Result<Vector3<f64>, KinError> {
    tangent_projection(j_cn, f_cn)
}

/// Paper test 3, pantograph path: the tangential F_Tr that the pantograph
/// model predicts from the motion and a measured F_Cn,
/// J_Tr (J_Tr^T J_Tr)^-1 (M q'' + c + g - J_Cn^T F_Cn).
pub fn f_tr_tangent_from_contact(
    terms: &DynTerms,
    qdd: &Vector2<f64>,
    f_cn: &Vector3<f64>,
) -> Result<Vector3<f64>, KinError> {
    f_tr_tangent_from_required(
        &JacobianGram::new(&terms.j_tr),
        &terms.j_cn,
        &terms.required_force(qdd),
        f_cn,
    )
}

/// [`f_tr_tangent_from_contact`] from J_Tr's gram and M q'' + c + g.
#[inline(always)]
pub(crate) fn f_tr_tangent_from_required(
    j_tr: &JacobianGram,
    j_cn: &Matrix3x2<f64>,
    required: &Vector2<f64>,
    f_cn: &Vector3<f64>,
) -> Result<Vector3<f64>, KinError> {
    j_tr.lift(&(required - j_cn.transpose() * f_cn))
}

/// Indices of bodies, re-exported for callers that name them.
pub const BODIES: [usize; 4] = [E1, E2, E3, ET];

#[cfg(test)]
mod tests {
    use super::*;
    use uhp_kin::linkage;

    /// The estimator's lean call gives every field but the gimbal angles
    /// bit for bit.
    #[test]
    fn lean_terms_are_the_full_terms_without_the_gimbal_angles() {
        let p = Params::default();
        let m = Model::default();
        let mut n = 0;
        for i in -6..=6 {
            for j in -6..=6 {
                let q = Vector2::new(i as f64 * 0.05, j as f64 * 0.05);
                let qd = Vector2::new(0.3 * j as f64, -0.2 * i as f64);
                let full = match dynamics_terms(&p, &q, &qd) {
                    Ok(full) => full,
                    Err(e) => {
                        assert_eq!(dynamics_terms_lean(&m, &q, &qd), Err(e));
                        continue;
                    }
                };
                let mut lean = dynamics_terms_lean(&m, &q, &qd).unwrap();
                assert!(lean.gamma_delta.iter().all(|v| v.is_nan()));
                lean.gamma_delta = full.gamma_delta;
                assert_eq!(lean, full);
                n += 1;
            }
        }
        assert!(n > 100);
    }

    /// [`bar_coefficients`] restate where the linkage puts the mass centres:
    /// the collapsed translational energy must equal sum_k m_k |v_k|^2 of the
    /// linkage's own `centres`, over the workspace and in every direction.
    #[test]
    fn bar_form_matches_the_centres() {
        let p = Params::default();
        let m = masses(&p);
        for i in -6..=6 {
            for j in -6..=6 {
                let (a, b) = (i as f64 * 0.05, j as f64 * 0.05);
                let Ok(l) = linkage(&p, QDual::var(a, 0), QDual::var(b, 1)) else {
                    continue;
                };
                for qd in [[1.0, 0.0], [0.0, 1.0], [0.7, -1.3]] {
                    let rate = |f: QDual| f.eps[0] * qd[0] + f.eps[1] * qd[1];
                    let v = |c: V3<QDual>| c.map(rate);
                    let mut sum = 0.0;
                    for (c, m_k) in l.centres.iter().zip(m) {
                        let vk = v(*c);
                        sum += m_k * vk.dot(vk);
                    }
                    let (ka, m2, kb) = bar_coefficients(&p, l.s.re);
                    let (ua, ut) = (v(l.u_a), v(l.u_t));
                    let bars = ka * ua.dot(ua) + m2 * rate(l.s) * rate(l.s) + kb * ut.dot(ut);
                    assert!(
                        (sum - bars).abs() <= 1e-12 * sum.abs().max(1e-9),
                        "q = ({a}, {b}): {sum} vs {bars}"
                    );
                }
            }
        }
    }
}

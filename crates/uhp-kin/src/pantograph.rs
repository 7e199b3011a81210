//! Kinematics of the pantograph in wrist mode (docs/model.md Sec. 4, paper Eqs. 13-17).
//!
//! Generalized coordinates q = (alpha, beta): the actuated bar is a gimbal at
//! P_E = (0, 0, l3) with orientation Rx(alpha) Ry(beta) and up axis
//! u_a = (sin b, -sin a cos b, cos a cos b). Everything here is written once,
//! generic in the scalar ([`linkage`]); Jacobians come from evaluating it on
//! dual numbers.
use crate::dual::Dual;
use crate::error::KinError;
use crate::model::Model;
use crate::params::Params;
use crate::real::{Failed, Lanes, Real, Single};
use crate::vec3::V3;
use nalgebra::{Matrix3, Matrix3x2, Vector2, Vector3};

/// The body indices of [`Linkage::centres`].
pub const E1: usize = 0;
pub const E2: usize = 1;
pub const E3: usize = 2;
pub const ET: usize = 3;

/// Every point and angle of the closed loop for one q, generic in the scalar.
#[derive(Clone, Copy, Debug)]
pub struct Linkage<T> {
    /// Actuated bar gimbal angles (alpha, beta) = q.
    pub alpha: T,
    pub beta: T,
    /// Up axis of the actuated bar.
    pub u_a: V3<T>,
    /// Transmission point P_Tr = P_E - l3 u_a.
    pub x_tr: V3<T>,
    /// |P_E P_F| = l4 + d1.
    pub s: T,
    /// P_F = P_E + s u_a.
    pub p_f: V3<T>,
    /// Up axis of the transverse line, (P_G - P_F) / l6; its gimbal angles
    /// (gamma, delta) are [`gimbal_angles`] of it.
    pub u_t: V3<T>,
    /// Contact point P_Cn = P_G - l8 u_t.
    pub x_cn: V3<T>,
    /// Mass centres of E1, E2, E3, ET (docs/model.md Sec. 6, Bodies).
    pub centres: [V3<T>; 4],
}

/// The up axis of a gimbal Rx(a) Ry(b): (sin b, -sin a cos b, cos a cos b).
#[inline(always)]
pub fn gimbal_axis<T: Real>(a: T, b: T) -> V3<T> {
    let (sa, ca) = a.sin_cos();
    let (sb, cb) = b.sin_cos();
    V3::new(sb, -(sa * cb), ca * cb)
}

/// Gimbal angles (a, b) of a unit up axis u: b = asin(u_x), a = atan2(-u_y, u_z).
#[inline(always)]
pub fn gimbal_angles<T: Real>(u: V3<T>) -> (T, T) {
    ((-u.y).atan2(u.z), u.x.asin())
}

/// Square-root argument of Eq. 16 as a function of cos(tilt) = u_a.z:
/// l10^2 c^2 - l10^2 + l6^2; the workspace is where it is positive.
#[inline(always)]
fn eq16_discriminant<T: Real>(p: &Params, c: T) -> T {
    c * c * (p.l10 * p.l10) + (p.l6 * p.l6 - p.l10 * p.l10)
}

/// The whole loop for q = (alpha, beta), generic in the scalar (docs/model.md Sec. 4).
///
/// The minus branch of Eq. 16 is taken (d1 = 0 at equilibrium). A tilt at or
/// beyond the edge is [`KinError::OutOfWorkspace`].
pub fn linkage<T: Single>(p: &Params, alpha: T, beta: T) -> Result<Linkage<T>, KinError> {
    linkage_checked(p, alpha, beta, &mut ())
}

/// [`linkage`] for any scalar, lanes too: a lane failing a check joins
/// `failed` (see [`Lanes::check`]). Always inlined: its result is 30
/// numbers of the caller's scalar, which a call would copy out.
#[inline(always)]
pub fn linkage_checked<T: Real>(
    p: &Params,
    alpha: T,
    beta: T,
    failed: &mut Failed<T>,
) -> Result<Linkage<T>, KinError> {
    let finite = alpha.value().is_finite() & beta.value().is_finite();
    T::Value::check(failed, finite, KinError::NotFinite)?;
    let u_a = gimbal_axis(alpha, beta);
    let p_e = V3::cst(0.0, 0.0, p.l3);
    let p_g = V3::cst(0.0, 0.0, p.l3 + p.l10);
    let x_tr = x_tr_from_axis(p, u_a);
    let c = u_a.z;
    let disc = eq16_discriminant(p, c);
    let zero = T::Value::cst(0.0);
    let inside = disc.value().gt(zero) & !c.value().le(zero);
    T::Value::check(failed, inside, KinError::OutOfWorkspace)?;
    // |s u_a - l10 e_z| = l6  =>  s = l10 c - sqrt(disc)  (Eq. 16, minus sign)
    let s = c * p.l10 - disc.sqrt();
    let p_f = p_e + u_a.scale(s);
    let u_t = (p_g - p_f) * (1.0 / p.l6);
    let x_cn = p_g - u_t * p.l8;
    let centres = [
        p_e + u_a * p.c_e1,
        p_f - u_a * p.c_e2,
        p_g - u_t * p.c_e3,
        p_g - u_t * p.c_et,
    ];
    Ok(Linkage {
        alpha,
        beta,
        u_a,
        x_tr,
        s,
        p_f,
        u_t,
        x_cn,
        centres,
    })
}

/// The tilt of the actuated bar from vertical (rad) for q.
pub fn tilt(q: &Vector2<f64>) -> f64 {
    axis_tilt(gimbal_axis(q[0], q[1]))
}

/// The angle of a unit up axis u from vertical, atan2(|u_xy|, u_z): the
/// tilt from an axis the caller already has, with no trigonometry of q.
#[inline]
pub fn axis_tilt<T: Real>(u: V3<T>) -> T {
    (u.x * u.x + u.y * u.y).sqrt().atan2(u.z)
}

/// x_Tr from q: P_E - l3 u_a = (-l3 sin b, l3 sin a cos b, l3 (1 - cos a cos b)).
pub fn x_tr_from_q(p: &Params, q: &Vector2<f64>) -> Vector3<f64> {
    x_tr_from_axis(p, gimbal_axis(q[0], q[1])).re()
}

/// The transmission point from the bar's up axis: x_Tr = P_E - l3 u_a
/// (Eq. 13), for a caller that has u_a without q (the inclinometer path).
#[inline]
pub fn x_tr_from_axis<T: Real>(p: &Params, u_a: V3<T>) -> V3<T> {
    V3::cst(0.0, 0.0, p.l3) - u_a * p.l3
}

/// Distance tolerance for "x_Tr is on the sphere" (m).
pub const SPHERE_TOLERANCE: f64 = 1e-6;

fn check_on_sphere(p: &Params, x_tr: &Vector3<f64>) -> Result<(), KinError> {
    check_on_sphere_g(p, p.max_z_tr(), V3::from_na(x_tr), &mut ())
}

/// On the sphere and below the workspace edge `max_z_tr`.
#[inline(always)]
fn check_on_sphere_g<V: Lanes>(
    p: &Params,
    max_z_tr: f64,
    x: V3<V>,
    failed: &mut V::Failed,
) -> Result<(), KinError> {
    let finite = x.x.is_finite() & x.y.is_finite() & x.z.is_finite();
    V::check(failed, finite, KinError::NotFinite)?;
    let dz = V::cst(p.l3) - x.z;
    let r = (x.x * x.x + x.y * x.y + dz * dz).sqrt();
    let off = (r - p.l3).abs().gt(V::cst(SPHERE_TOLERANCE));
    V::check(failed, !off, KinError::OffSphere)?;
    V::check(failed, !x.z.ge(V::cst(max_z_tr)), KinError::OutOfWorkspace)
}

/// q from x_Tr: b = -asin(x / l3), a = atan2(y, l3 - z) (docs/model.md Sec. 4).
pub fn q_from_x_tr(p: &Params, x_tr: &Vector3<f64>) -> Result<Vector2<f64>, KinError> {
    let [a, b] = q_from_x_tr_g(p, p.max_z_tr(), V3::from_na(x_tr), &mut ())?;
    Ok(Vector2::new(a, b))
}

/// [`q_from_x_tr`] for any value type, lanes too (see [`Lanes::check`]),
/// with the model's cached workspace edge.
#[inline(always)]
pub fn q_from_x_tr_checked<V: Lanes>(
    m: &Model,
    x_tr: V3<V>,
    failed: &mut V::Failed,
) -> Result<[V; 2], KinError> {
    q_from_x_tr_g(m, m.max_z_tr(), x_tr, failed)
}

#[inline(always)]
fn q_from_x_tr_g<V: Lanes>(
    p: &Params,
    max_z_tr: f64,
    x_tr: V3<V>,
    failed: &mut V::Failed,
) -> Result<[V; 2], KinError> {
    check_on_sphere_g(p, max_z_tr, x_tr, failed)?;
    let sb = ((-x_tr.x) / p.l3).clamp(-1.0, 1.0);
    Ok([x_tr.y.atan2(V::cst(p.l3) - x_tr.z), sb.asin()])
}

/// The slider extension d1 from x_Tr (Eq. 16, minus branch).
pub fn slider_d1(p: &Params, x_tr: &Vector3<f64>) -> Result<f64, KinError> {
    check_on_sphere(p, x_tr)?;
    eq16_d1(p, x_tr.z)
}

fn eq16_d1<T: Single>(p: &Params, z_tr: T) -> Result<T, KinError> {
    let w = z_tr * (p.l10 / p.l3) - p.l10;
    let disc = w * w - p.l10 * p.l10 + p.l6 * p.l6;
    if !(disc.re() > 0.0) {
        return Err(KinError::OutOfWorkspace);
    }
    Ok(-(z_tr * (p.l10 / p.l3)) + (p.l10 - p.l4) - disc.sqrt())
}

/// x_Cn as the paper writes it (Eq. 14 with d1 from Eq. 16), as a function
/// of all three components of x_Tr. Generic, so that J_x (Eq. 17) is exact.
pub fn x_cn_eq14<T: Single>(p: &Params, x_tr: V3<T>) -> Result<V3<T>, KinError> {
    let s = eq16_d1(p, x_tr.z)? + p.l4;
    let k = -(s * (p.l8 / (p.l3 * p.l6)));
    let z0 = (s - p.l10) * (p.l8 / p.l6) + (p.l3 + p.l10);
    Ok(V3::new(x_tr.x * k, x_tr.y * k, x_tr.z * k + z0))
}

/// x_Cn from x_Tr (Eq. 14).
pub fn x_cn_from_x_tr(p: &Params, x_tr: &Vector3<f64>) -> Result<Vector3<f64>, KinError> {
    check_on_sphere(p, x_tr)?;
    Ok(x_cn_eq14(p, V3::from_na(x_tr))?.re())
}

/// J_x = d x_Cn / d x_Tr, 3x3, exactly as the paper defines it (Eq. 17):
/// Eqs. 14 and 16 differentiated in all three components of x_Tr.
pub fn jacobian_x(p: &Params, x_tr: &Vector3<f64>) -> Result<Matrix3<f64>, KinError> {
    check_on_sphere(p, x_tr)?;
    let x = V3::new(
        Dual::<f64, 3>::var(x_tr.x, 0),
        Dual::var(x_tr.y, 1),
        Dual::var(x_tr.z, 2),
    );
    let c = x_cn_eq14(p, x)?;
    Ok(Matrix3::from_fn(|i, j| [c.x, c.y, c.z][i].eps[j]))
}

/// A pose of the pantograph with its first-order kinematics, in f64.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub q: Vector2<f64>,
    pub x_tr: Vector3<f64>,
    /// Slider extension d1 (m).
    pub d1: f64,
    pub p_f: Vector3<f64>,
    pub x_cn: Vector3<f64>,
    /// Transverse line angles (gamma, delta).
    pub gamma_delta: Vector2<f64>,
    /// J_Tr = d x_Tr / d q.
    pub j_tr: Matrix3x2<f64>,
    /// J_Cn = d x_Cn / d q.
    pub j_cn: Matrix3x2<f64>,
    /// Tilt of the actuated bar from vertical (rad).
    pub tilt: f64,
    /// Within `near_singular_margin` of the workspace edge.
    pub near_singular: bool,
}

/// Extract the f64 value of a V3 of duals and its Jacobian columns.
fn value_and_jacobian(v: V3<Dual<f64, 2>>) -> (Vector3<f64>, Matrix3x2<f64>) {
    let c = [v.x, v.y, v.z];
    (v.re(), Matrix3x2::from_fn(|i, j| c[i].eps[j]))
}

/// The pose for q, with J_Tr and J_Cn (docs/model.md Sec. 4).
pub fn pose(p: &Params, q: &Vector2<f64>) -> Result<Pose, KinError> {
    let l = linkage(p, Dual::<f64, 2>::var(q[0], 0), Dual::var(q[1], 1))?;
    let (x_tr, j_tr) = value_and_jacobian(l.x_tr);
    let (x_cn, j_cn) = value_and_jacobian(l.x_cn);
    let t = axis_tilt(l.u_a.map(|v| v.re));
    Ok(Pose {
        q: *q,
        x_tr,
        d1: l.s.re - p.l4,
        p_f: l.p_f.re(),
        x_cn,
        gamma_delta: {
            let (g, d) = gimbal_angles(l.u_t.map(|v| v.re));
            Vector2::new(g, d)
        },
        j_tr,
        j_cn,
        tilt: t,
        near_singular: t > p.max_tilt() - p.near_singular_margin,
    })
}

/// x_Cn for q (the geometric construction of docs/model.md Sec. 4).
pub fn x_cn_from_q(p: &Params, q: &Vector2<f64>) -> Result<Vector3<f64>, KinError> {
    Ok(linkage(p, q[0], q[1])?.x_cn.re())
}

/// Contact-point velocity x_Cn' = J_Cn q'.
pub fn contact_velocity(
    p: &Params,
    q: &Vector2<f64>,
    qd: &Vector2<f64>,
) -> Result<Vector3<f64>, KinError> {
    if !qd.iter().all(|v| v.is_finite()) {
        return Err(KinError::NotFinite);
    }
    Ok(pose(p, q)?.j_cn * qd)
}

/// What a gravity inclinometer fixed to the bar reports for q (docs/model.md Sec. 4):
/// roll = atan2(sin a, cos a cos b), pitch = asin(cos a sin b), in rad.
pub fn inclinometer_from_q(q: &Vector2<f64>) -> Vector2<f64> {
    let (sa, ca) = libm::sincos(q[0]);
    let (sb, cb) = libm::sincos(q[1]);
    Vector2::new(
        libm::atan2(sa, ca * cb),
        libm::asin((ca * sb).clamp(-1.0, 1.0)),
    )
}

/// [`inclinometer_from_q`] at q = [`q_from_x_tr`] of a point on the sphere,
/// to rounding, with no trigonometry of q: with sin b = -x / l3, (sin a,
/// cos a) = (y, l3 - z) / r, r = |(y, l3 - z)|, roll = atan2(sin a, cos a
/// cos b) = atan2(y, (l3 - z) cos b) and pitch = asin(cos a sin b).
pub fn inclinometer_from_x_tr(p: &Params, x_tr: &Vector3<f64>) -> Vector2<f64> {
    let sb = ((-x_tr.x) / p.l3).clamp(-1.0, 1.0);
    let cb = libm::sqrt(1.0 - sb * sb);
    let (y, h) = (x_tr.y, p.l3 - x_tr.z);
    let r = libm::sqrt(y * y + h * h);
    Vector2::new(
        libm::atan2(y, h * cb),
        libm::asin((h / r * sb).clamp(-1.0, 1.0)),
    )
}

/// The exact inverse of [`inclinometer_from_q`]: a = asin(cos p sin r),
/// b = atan2(sin p, cos p cos r).
pub fn q_from_inclinometer(roll_pitch: &Vector2<f64>) -> Result<Vector2<f64>, KinError> {
    q_and_axis_from_inclinometer(roll_pitch).map(|(q, _)| q)
}

/// [`q_from_inclinometer`] and the bar's up axis u_a at that q
/// ([`gimbal_axis`] to rounding) from the same sines and cosines, with no
/// trigonometry of q: sin a = cos p sin r, (sin b, cos b) = (sin p, cos p
/// cos r) / h with h = |(sin p, cos p cos r)| = cos a.
#[inline]
pub fn q_and_axis_from_inclinometer(
    roll_pitch: &Vector2<f64>,
) -> Result<(Vector2<f64>, Vector3<f64>), KinError> {
    if !roll_pitch.iter().all(|v| v.is_finite()) {
        return Err(KinError::NotFinite);
    }
    let (sr, cr) = libm::sincos(roll_pitch[0]);
    let (sp, cp) = libm::sincos(roll_pitch[1]);
    let sa = (cp * sr).clamp(-1.0, 1.0);
    let (ca_cb, h) = (cp * cr, libm::sqrt(sp * sp + (cp * cr) * (cp * cr)));
    let q = Vector2::new(libm::asin(sa), libm::atan2(sp, ca_cb));
    Ok((q, Vector3::new(sp / h, -(sa * (ca_cb / h)), ca_cb)))
}

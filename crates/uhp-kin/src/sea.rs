//! Kinematics of the drive system: two SEAs, four cables (docs/model.md Sec. 3,
//! paper Eqs. 1-8).
use crate::error::KinError;
use crate::model::Model;
use crate::params::Params;
use crate::real::{Lanes, Real};
use crate::vec3::V3;
use nalgebra::{Vector2, Vector3};

/// Spring indices in every `[_; 4]` array.
pub const A: usize = 0;
pub const B: usize = 1;
pub const C: usize = 2;
pub const D: usize = 3;

/// Cable anchor points P_A = (-l1,0,0), P_B = (0,l1,0), P_C = (l2,0,0),
/// P_D = (0,-l2,0).
pub fn anchors<T: Real>(p: &Params) -> [V3<T>; 4] {
    [
        V3::cst(-p.l1, 0.0, 0.0),
        V3::cst(0.0, p.l1, 0.0),
        V3::cst(p.l2, 0.0, 0.0),
        V3::cst(0.0, -p.l2, 0.0),
    ]
}

/// Cable lengths l_i = |x_Tr - P_i| (Eqs. 3, 7), generic in the scalar.
pub fn cable_lengths_g<T: Real>(p: &Params, x_tr: V3<T>) -> [T; 4] {
    anchors::<T>(p).map(|a| (x_tr - a).norm())
}

/// Cable lengths l_A..l_D (Eqs. 3, 7).
pub fn cable_lengths(p: &Params, x_tr: &Vector3<f64>) -> [f64; 4] {
    cable_lengths_g(p, V3::from_na(x_tr))
}

/// Unit vectors u_i = (P_i - x_Tr) / l_i, from P_Tr toward each anchor.
pub fn cable_directions(p: &Params, x_tr: &Vector3<f64>) -> [Vector3<f64>; 4] {
    let x = V3::from_na(x_tr);
    anchors::<f64>(p).map(|a| {
        let d = a - x;
        (d * (1.0 / d.norm())).re()
    })
}

/// The cables' lengths and unit directions together (one norm per cable),
/// for a caller that needs both: the same values as [`cable_lengths`] and
/// [`cable_directions`], bit for bit.
pub fn cable_geometry(p: &Params, x_tr: &Vector3<f64>) -> ([f64; 4], [Vector3<f64>; 4]) {
    let (l, u) = cable_geometry_g(p, V3::from_na(x_tr));
    (l, u.map(V3::na))
}

/// [`cable_geometry`] generic in the scalar.
#[inline(always)]
pub fn cable_geometry_g<T: Real>(p: &Params, x_tr: V3<T>) -> ([T; 4], [V3<T>; 4]) {
    let mut l = [T::cst(0.0); 4];
    let mut u = [V3::cst(0.0, 0.0, 0.0); 4];
    for (i, a) in anchors::<T>(p).into_iter().enumerate() {
        let d = a - x_tr;
        l[i] = d.norm();
        u[i] = d.scale(l[i].recip());
    }
    (l, u)
}

/// Spring elongations dA..dD relative to the equilibrium reading, with the
/// corrected loop sign of the lower springs (departure D1, docs/model.md Sec. 11):
/// dA = l_A - l1 + r_m1 q_m1, dC = l_C - l2 - r_m1 q_m1, likewise B, D.
pub fn spring_elongations_g<T: Real>(p: &Params, x_tr: V3<T>, q_m: [T; 2]) -> [T; 4] {
    elongations_from_lengths_g(p, cable_lengths_g(p, x_tr), q_m)
}

/// The same from the cable lengths l_A..l_D.
pub fn elongations_from_lengths_g<T: Real>(p: &Params, l: [T; 4], q_m: [T; 2]) -> [T; 4] {
    let w1 = q_m[0] * p.r_m[0];
    let w2 = q_m[1] * p.r_m[1];
    [
        l[A] - p.l1 + w1,
        l[B] - p.l1 + w2,
        l[C] - p.l2 - w1,
        l[D] - p.l2 - w2,
    ]
}

/// Spring elongations dA..dD (m) for x_Tr and the drum angles q_m (rad).
pub fn spring_elongation(p: &Params, x_tr: &Vector3<f64>, q_m: &Vector2<f64>) -> [f64; 4] {
    spring_elongations_g(p, V3::from_na(x_tr), [q_m[0], q_m[1]])
}

/// Spring elongations dA..dD (m) from the cable lengths (e.g. of
/// [`cable_geometry`]) and the drum angles q_m (rad).
pub fn spring_elongation_from_lengths(p: &Params, l: &[f64; 4], q_m: &Vector2<f64>) -> [f64; 4] {
    elongations_from_lengths_g(p, *l, [q_m[0], q_m[1]])
}

/// Closed-form SEA forward kinematics (Eqs. 5-6): x_Tr from the drum angles
/// and the two measured elongations dA, dB. No iteration.
///
/// With the sphere x^2 + y^2 + z^2 = 2 l3 z, x and y are linear in z and the
/// sphere gives a quadratic in z; the root continuous with z = 0 at
/// equilibrium is the smaller one, computed in the cancellation-free form.
/// The result is checked against the workspace (docs/model.md Sec. 4).
pub fn sea_forward_kinematics(
    p: &Params,
    q_m: &Vector2<f64>,
    d_ab: &Vector2<f64>,
) -> Result<Vector3<f64>, KinError> {
    let x = sea_forward_kinematics_g(
        p,
        p.max_z_tr(),
        [q_m[0], q_m[1]],
        [d_ab[0], d_ab[1]],
        &mut (),
    )?;
    Ok(x.na())
}

/// [`sea_forward_kinematics`] for any value type, lanes too (see
/// [`Lanes::check`]), with the model's cached workspace edge.
#[inline(always)]
pub fn sea_forward_kinematics_checked<V: Lanes>(
    m: &Model,
    q_m: [V; 2],
    d_ab: [V; 2],
    failed: &mut V::Failed,
) -> Result<V3<V>, KinError> {
    sea_forward_kinematics_g(m, m.max_z_tr(), q_m, d_ab, failed)
}

/// The forward kinematics with the workspace edge `max_z_tr` given.
#[inline(always)]
fn sea_forward_kinematics_g<V: Lanes>(
    p: &Params,
    max_z_tr: f64,
    q_m: [V; 2],
    d_ab: [V; 2],
    failed: &mut V::Failed,
) -> Result<V3<V>, KinError> {
    let finite =
        q_m[0].is_finite() & q_m[1].is_finite() & d_ab[0].is_finite() & d_ab[1].is_finite();
    V::check(failed, finite, KinError::NotFinite)?;
    let zero = V::cst(0.0);
    let la = d_ab[0] + p.l1 - q_m[0] * p.r_m[0];
    let lb = d_ab[1] + p.l1 - q_m[1] * p.r_m[1];
    V::check(
        failed,
        !(la.le(zero) | lb.le(zero)),
        KinError::InvalidCableLength,
    )?;
    let (l1, l3) = (p.l1, p.l3);
    // x = a0 + a1 z, y = b0 + b1 z
    let a0 = (la * la - l1 * l1) / (2.0 * l1);
    let a1 = -l3 / l1;
    let b0 = (V::cst(l1 * l1) - lb * lb) / (2.0 * l1);
    let b1 = l3 / l1;
    let qa = a1 * a1 + b1 * b1 + 1.0;
    let qb = (a0 * a1 + b0 * b1) * 2.0 - 2.0 * l3;
    let qc = a0 * a0 + b0 * b0;
    let disc = qb * qb - qc * (4.0 * qa);
    V::check(failed, !(disc.lt(zero) | qb.ge(zero)), KinError::NoRealRoot)?;
    // smaller root of qa z^2 + qb z + qc with qb < 0: 2 qc / (-qb + sqrt(disc))
    let z = qc * 2.0 / (-qb + disc.sqrt());
    V::check(failed, !z.ge(V::cst(max_z_tr)), KinError::OutOfWorkspace)?;
    let x = V3::new(a0 + z * a1, b0 + z * b1, z);
    let finite = x.x.is_finite() & x.y.is_finite() & x.z.is_finite();
    V::check(failed, finite, KinError::NoRealRoot)?;
    Ok(x)
}

/// The inverse of [`sea_forward_kinematics`]: the (dA, dB) a calibrated
/// potentiometer pair reads at x_Tr with drum angles q_m.
pub fn sea_inverse_kinematics(p: &Params, x_tr: &Vector3<f64>, q_m: &Vector2<f64>) -> Vector2<f64> {
    let d = spring_elongation(p, x_tr, q_m);
    Vector2::new(d[A], d[B])
}

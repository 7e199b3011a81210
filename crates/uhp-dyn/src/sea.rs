//! Dynamics of the drive system (docs/model.md Sec. 5, paper Eqs. 9-12).
use nalgebra::{Vector2, Vector3};
use uhp_kin::sea::{A, B, C, D};
use uhp_kin::{cable_directions, cable_lengths, KinError, Lanes, Params, V3};

/// Cable tensions with pretension, T_i = k_i (n0_i + d_i) (departure D2, docs/model.md Sec. 11).
/// A cable that would push is slack: tension 0 and its flag set.
pub fn tensions(p: &Params, elongation: &[f64; 4]) -> ([f64; 4], [bool; 4]) {
    tensions_g(p, elongation)
}

/// [`tensions`] for any value type (the slack test as a lane-wise select).
#[inline(always)]
pub(crate) fn tensions_g<V: Lanes>(p: &Params, elongation: &[V; 4]) -> ([V; 4], [V::Mask; 4]) {
    let zero = V::cst(0.0);
    let mut t = [zero; 4];
    let mut slack = [zero.gt(zero); 4];
    for i in 0..4 {
        let v = (elongation[i] + p.n0[i]) * p.k_s[i];
        let pulls = v.gt(zero);
        t[i] = V::select(pulls, v, zero);
        slack[i] = !pulls;
    }
    (t, slack)
}

/// F_Tr = sum_i T_i u_i (Eqs. 9-10): the force of the cables on the pantograph.
pub fn transmission_force(p: &Params, x_tr: &Vector3<f64>, tension: &[f64; 4]) -> Vector3<f64> {
    transmission_force_from_directions(&cable_directions(p, x_tr), tension)
}

/// F_Tr from the cables' unit directions (e.g. of `uhp_kin::cable_geometry`).
pub fn transmission_force_from_directions(
    u: &[Vector3<f64>; 4],
    tension: &[f64; 4],
) -> Vector3<f64> {
    transmission_force_g(&u.map(|v| V3::from_na(&v)), tension).na()
}

/// [`transmission_force_from_directions`] for any value type, in the same
/// order (from zero, cable by cable).
#[inline(always)]
pub(crate) fn transmission_force_g<V: Lanes>(u: &[V3<V>; 4], tension: &[V; 4]) -> V3<V> {
    (0..4).fold(V3::cst(0.0, 0.0, 0.0), |f, i| f + u[i].scale(tension[i]))
}

/// Spring torques on the drums, corrected Eq. 12 (departure D1, docs/model.md Sec. 11):
/// tau_S1 = r_m1 (T_A - T_C), tau_S2 = r_m2 (T_B - T_D).
pub fn spring_torques(p: &Params, tension: &[f64; 4]) -> Vector2<f64> {
    Vector2::new(
        p.r_m[0] * (tension[A] - tension[C]),
        p.r_m[1] * (tension[B] - tension[D]),
    )
}

/// The friction and inertia part of Eq. 11 for motor j:
/// I q'' + B q' + F_c tanh(beta q').
pub fn motor_load(p: &Params, j: usize, qd_m: f64, qdd_m: f64) -> f64 {
    p.i_m[j] * qdd_m + p.b_m[j] * qd_m + p.f_c[j] * libm::tanh(p.beta[j] * qd_m)
}

/// Eq. 11 forward: the motor torque that produces the motion against the springs,
/// tau_m = tau_S + I q'' + B q' + F_c tanh(beta q').
pub fn motor_torque(
    p: &Params,
    qd_m: &Vector2<f64>,
    qdd_m: &Vector2<f64>,
    tau_s: &Vector2<f64>,
) -> Vector2<f64> {
    Vector2::new(
        tau_s[0] + motor_load(p, 0, qd_m[0], qdd_m[0]),
        tau_s[1] + motor_load(p, 1, qd_m[1], qdd_m[1]),
    )
}

/// Eq. 11 backward: the spring torque from the measured motor torque and motion,
/// tau_S = tau_m - I q'' - B q' - F_c tanh(beta q').
pub fn spring_torque_from_motor(
    p: &Params,
    tau_m: &Vector2<f64>,
    qd_m: &Vector2<f64>,
    qdd_m: &Vector2<f64>,
) -> Vector2<f64> {
    Vector2::new(
        tau_m[0] - motor_load(p, 0, qd_m[0], qdd_m[0]),
        tau_m[1] - motor_load(p, 1, qd_m[1], qdd_m[1]),
    )
}

/// The paper's test-2 virtual sensor (docs/model.md Sec. 5): dA, dB predicted from
/// motor torque and motion through the motor model, without the potentiometers.
///
/// tau_S from Eq. 11, T_A - T_C = tau_S1 / r_m1 (corrected Eq. 12), closed with
/// the geometry dA + dC = l_A + l_C - l1 - l2 (the drum angle cancels), then
/// dA = T_A / k_A - n0_A; likewise B with D. Valid while no cable is slack.
pub fn elongation_from_motor_torque(
    p: &Params,
    x_tr: &Vector3<f64>,
    tau_m: &Vector2<f64>,
    qd_m: &Vector2<f64>,
    qdd_m: &Vector2<f64>,
) -> Result<Vector2<f64>, KinError> {
    let all = x_tr
        .iter()
        .chain(tau_m.iter())
        .chain(qd_m.iter())
        .chain(qdd_m.iter());
    if !all.into_iter().all(|v| v.is_finite()) {
        return Err(KinError::NotFinite);
    }
    elongation_from_spring_torque(p, x_tr, &spring_torque_from_motor(p, tau_m, qd_m, qdd_m))
}

/// dA, dB from the spring torques tau_S (the second half of
/// [`elongation_from_motor_torque`]): T_A - T_C = tau_S1 / r_m1 closed with
/// dA + dC = l_A + l_C - l1 - l2, likewise B with D.
pub fn elongation_from_spring_torque(
    p: &Params,
    x_tr: &Vector3<f64>,
    tau_s: &Vector2<f64>,
) -> Result<Vector2<f64>, KinError> {
    if !(x_tr.iter().all(|v| v.is_finite())) {
        return Err(KinError::NotFinite);
    }
    elongation_from_spring_torque_lengths(p, &cable_lengths(p, x_tr), tau_s)
}

/// [`elongation_from_spring_torque`] from the cable lengths at x_Tr (e.g. of
/// `uhp_kin::cable_geometry`, bit for bit `cable_lengths`).
pub(crate) fn elongation_from_spring_torque_lengths(
    p: &Params,
    l: &[f64; 4],
    tau_s: &Vector2<f64>,
) -> Result<Vector2<f64>, KinError> {
    if !(tau_s.iter().all(|v| v.is_finite())) {
        return Err(KinError::NotFinite);
    }
    let pair = |up: usize, low: usize, j: usize| {
        let dt = tau_s[j] / p.r_m[j]; // T_up - T_low
        let sum = l[up] + l[low] - p.l1 - p.l2; // d_up + d_low
        let (ku, kl) = (p.k_s[up], p.k_s[low]);
        // ku (n0u + du) - kl (n0l + sum - du) = dt
        (dt - ku * p.n0[up] + kl * (p.n0[low] + sum)) / (ku + kl)
    };
    Ok(Vector2::new(pair(A, C, 0), pair(B, D, 1)))
}

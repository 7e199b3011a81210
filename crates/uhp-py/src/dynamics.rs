//! uhp_dyn in Python: SEA and pantograph dynamics (docs/model.md Secs. 5-7).
//! Same conventions as `kin`: one sample or N, `ok` mask for `Result`s.
use crate::array::{
    arg, common_len, common_n, first_bad, mask_to_py, outs_to_py, pair, run_batch, run_ranges, Arg,
    InPlace,
};
use crate::kin::{fields_dict, put_m2, put_m32};
use crate::params::PyParams;
use nalgebra::{Vector2, Vector3};
use pyo3::prelude::*;
use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicUsize, Ordering};
use uhp_dyn::{ContactForceInput, LANES};
use uhp_kin::{F64s, LaneMask, Params};

/// Cable tensions with pretension, T_i = k_i (n0_i + d_i) (departure D2, docs/model.md Sec. 11).
/// A cable that would push is slack: tension 0 and its flag set.
///
/// elongation (4,)|(N, 4) -> (tension (4,)|(N, 4), slack bool (4,)|(N, 4)).
#[pyfunction]
pub fn tensions<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    elongation: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let d = arg(py, elongation, "elongation", &[4])?;
    let n = common_n(&[("elongation", &d)])?;
    let (outs, _) = run_batch(py, n, [&[4], &[4]], |i, [t, s]| {
        let (tv, sv) = uhp_dyn::tensions(&p, &d.a::<4>(i));
        t.copy_from_slice(&tv);
        for k in 0..4 {
            s[k] = if sv[k] { 1.0 } else { 0.0 };
        }
        true
    });
    let [t, slack]: [Bound<'py, PyAny>; 2] =
        outs.into_py(py, n, &[1])?.try_into().expect("two outputs");
    pair(py, t, slack)
}

/// F_Tr = sum_i T_i u_i (Eqs. 9-10): the force of the cables on the pantograph.
///
/// x_tr (3,)|(N, 3), tension (4,)|(N, 4) -> (3,)|(N, 3).
#[pyfunction]
pub fn transmission_force<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    x_tr: &Bound<'py, PyAny>,
    tension: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let x = arg(py, x_tr, "x_tr", &[3])?;
    let t = arg(py, tension, "tension", &[4])?;
    let n = common_n(&[("x_tr", &x), ("tension", &t)])?;
    let (outs, _) = run_batch(py, n, [&[3]], |i, [o]| {
        o.copy_from_slice(uhp_dyn::transmission_force(&p, &x.v3(i), &t.a::<4>(i)).as_slice());
        true
    });
    outs_to_py(py, n, outs, None)
}

/// Spring torques on the drums, corrected Eq. 12 (departure D1, docs/model.md Sec. 11):
/// tau_S1 = r_m1 (T_A - T_C), tau_S2 = r_m2 (T_B - T_D).
///
/// tension (4,)|(N, 4) -> (2,)|(N, 2).
#[pyfunction]
pub fn spring_torques<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    tension: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let t = arg(py, tension, "tension", &[4])?;
    let n = common_n(&[("tension", &t)])?;
    let (outs, _) = run_batch(py, n, [&[2]], |i, [o]| {
        o.copy_from_slice(uhp_dyn::spring_torques(&p, &t.a::<4>(i)).as_slice());
        true
    });
    outs_to_py(py, n, outs, None)
}

/// Eq. 11 forward: the motor torque that produces the motion against the
/// springs, tau_m = tau_S + I q'' + B q' + F_c tanh(beta q').
///
/// qd_m, qdd_m, tau_s (2,)|(N, 2) -> (2,)|(N, 2).
#[pyfunction]
pub fn motor_torque<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    qd_m: &Bound<'py, PyAny>,
    qdd_m: &Bound<'py, PyAny>,
    tau_s: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let a = arg(py, qd_m, "qd_m", &[2])?;
    let b = arg(py, qdd_m, "qdd_m", &[2])?;
    let c = arg(py, tau_s, "tau_s", &[2])?;
    let n = common_n(&[("qd_m", &a), ("qdd_m", &b), ("tau_s", &c)])?;
    let (outs, _) = run_batch(py, n, [&[2]], |i, [o]| {
        o.copy_from_slice(uhp_dyn::motor_torque(&p, &a.v2(i), &b.v2(i), &c.v2(i)).as_slice());
        true
    });
    outs_to_py(py, n, outs, None)
}

/// Eq. 11 backward: the spring torque from the measured motor torque and
/// motion, tau_S = tau_m - I q'' - B q' - F_c tanh(beta q').
///
/// tau_m, qd_m, qdd_m (2,)|(N, 2) -> (2,)|(N, 2).
#[pyfunction]
pub fn spring_torque_from_motor<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    tau_m: &Bound<'py, PyAny>,
    qd_m: &Bound<'py, PyAny>,
    qdd_m: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let a = arg(py, tau_m, "tau_m", &[2])?;
    let b = arg(py, qd_m, "qd_m", &[2])?;
    let c = arg(py, qdd_m, "qdd_m", &[2])?;
    let n = common_n(&[("tau_m", &a), ("qd_m", &b), ("qdd_m", &c)])?;
    let (outs, _) = run_batch(py, n, [&[2]], |i, [o]| {
        o.copy_from_slice(
            uhp_dyn::spring_torque_from_motor(&p, &a.v2(i), &b.v2(i), &c.v2(i)).as_slice(),
        );
        true
    });
    outs_to_py(py, n, outs, None)
}

/// The paper's test-2 virtual sensor (docs/model.md Sec. 5): dA, dB predicted from
/// motor torque and motion through the motor model, without the
/// potentiometers. Valid while no cable is slack.
///
/// x_tr (3,)|(N, 3), tau_m, qd_m, qdd_m (2,)|(N, 2) -> (d_ab (2,)|(N, 2), ok).
#[pyfunction]
pub fn elongation_from_motor_torque<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    x_tr: &Bound<'py, PyAny>,
    tau_m: &Bound<'py, PyAny>,
    qd_m: &Bound<'py, PyAny>,
    qdd_m: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let x = arg(py, x_tr, "x_tr", &[3])?;
    let a = arg(py, tau_m, "tau_m", &[2])?;
    let b = arg(py, qd_m, "qd_m", &[2])?;
    let c = arg(py, qdd_m, "qdd_m", &[2])?;
    let n = common_n(&[("x_tr", &x), ("tau_m", &a), ("qd_m", &b), ("qdd_m", &c)])?;
    let (outs, ok) = run_batch(
        py,
        n,
        [&[2]],
        |i, [o]| match uhp_dyn::elongation_from_motor_torque(
            &p,
            &x.v3(i),
            &a.v2(i),
            &b.v2(i),
            &c.v2(i),
        ) {
            Ok(d) => {
                o.copy_from_slice(d.as_slice());
                true
            }
            Err(_) => false,
        },
    );
    outs_to_py(py, n, outs, Some(ok))
}

/// Shared body of the functions of (q) or (q, q') returning one array.
fn of_q<'py>(
    py: Python<'py>,
    p: Params,
    q: &Bound<'py, PyAny>,
    qd: Option<&Bound<'py, PyAny>>,
    tail: &'static [usize],
    f: impl Fn(&Params, &Vector2<f64>, &Vector2<f64>, &mut [f64]) -> bool + Send + Sync,
) -> PyResult<Bound<'py, PyAny>> {
    let qa = arg(py, q, "q", &[2])?;
    let qda: Option<Arg> = match qd {
        Some(v) => Some(arg(py, v, "qd", &[2])?),
        None => None,
    };
    let mut named: Vec<(&str, &Arg)> = vec![("q", &qa)];
    if let Some(a) = &qda {
        named.push(("qd", a));
    }
    let n = common_n(&named)?;
    let (outs, ok) = run_batch(py, n, [tail], |i, [o]| {
        let v = qda.as_ref().map(|a| a.v2(i)).unwrap_or_else(Vector2::zeros);
        f(&p, &qa.v2(i), &v, o)
    });
    outs_to_py(py, n, outs, Some(ok))
}

/// M(q), symmetric positive definite inside the workspace.
///
/// q (2,)|(N, 2) -> (M (2, 2)|(N, 2, 2), ok).
#[pyfunction]
pub fn mass_matrix<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    of_q(
        py,
        params.inner,
        q,
        None,
        &[2, 2],
        |p, q, _, o| match uhp_dyn::mass_matrix(p, q) {
            Ok(m) => {
                put_m2(o, &m);
                true
            }
            Err(_) => false,
        },
    )
}

/// dM/dq_k for k = 0, 1 (the directional derivative of M along e_k).
///
/// q (2,)|(N, 2) -> (dM (2, 2, 2)|(N, 2, 2, 2) indexed [k, i, j], ok).
#[pyfunction]
pub fn mass_matrix_derivative<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    of_q(
        py,
        params.inner,
        q,
        None,
        &[2, 2, 2],
        |p, q, _, o| match uhp_dyn::mass_matrix_derivative(p, q) {
            Ok(dm) => {
                put_m2(&mut o[0..4], &dm[0]);
                put_m2(&mut o[4..8], &dm[1]);
                true
            }
            Err(_) => false,
        },
    )
}

/// The Coriolis/centrifugal vector c(q, q').
///
/// q, qd (2,)|(N, 2) -> (c (2,)|(N, 2), ok).
#[pyfunction]
pub fn coriolis<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    of_q(
        py,
        params.inner,
        q,
        Some(qd),
        &[2],
        |p, q, qd, o| match uhp_dyn::coriolis(p, q, qd) {
            Ok(c) => {
                o.copy_from_slice(c.as_slice());
                true
            }
            Err(_) => false,
        },
    )
}

/// The Christoffel-form Coriolis matrix C(q, q') with C q' = c and
/// dM/dt - 2C skew-symmetric.
///
/// q, qd (2,)|(N, 2) -> (C (2, 2)|(N, 2, 2), ok).
#[pyfunction]
pub fn coriolis_matrix<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    of_q(
        py,
        params.inner,
        q,
        Some(qd),
        &[2, 2],
        |p, q, qd, o| match uhp_dyn::coriolis_matrix(p, q, qd) {
            Ok(c) => {
                put_m2(o, &c);
                true
            }
            Err(_) => false,
        },
    )
}

/// The gravity vector g(q) = dU/dq.
///
/// q (2,)|(N, 2) -> (g (2,)|(N, 2), ok).
#[pyfunction]
pub fn gravity<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    of_q(
        py,
        params.inner,
        q,
        None,
        &[2],
        |p, q, _, o| match uhp_dyn::gravity(p, q) {
            Ok(g) => {
                o.copy_from_slice(g.as_slice());
                true
            }
            Err(_) => false,
        },
    )
}

/// Kinetic energy T(q, q') (J).
///
/// q, qd (2,)|(N, 2) -> (T float|(N,), ok).
#[pyfunction]
pub fn kinetic_energy<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    of_q(
        py,
        params.inner,
        q,
        Some(qd),
        &[],
        |p, q, qd, o| match uhp_dyn::kinetic_energy(p, q, qd) {
            Ok(t) => {
                o[0] = t;
                true
            }
            Err(_) => false,
        },
    )
}

/// Potential energy U(q) = sum_k m_k g z_k (J), zero at z = 0.
///
/// q (2,)|(N, 2) -> (U float|(N,), ok).
#[pyfunction]
pub fn potential_energy<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    of_q(
        py,
        params.inner,
        q,
        None,
        &[],
        |p, q, _, o| match uhp_dyn::potential_energy(p, q) {
            Ok(u) => {
                o[0] = u;
                true
            }
            Err(_) => false,
        },
    )
}

/// The generalized contact force by inverse dynamics,
/// tau_c = M q'' + c + g - J_Tr^T F_Tr at (q, q', q'') (docs/model.md Sec. 6).
///
/// q, qd, qdd (2,)|(N, 2), f_tr (3,)|(N, 3) -> (tau_c (2,)|(N, 2), ok).
#[pyfunction]
pub fn inverse_dynamics<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    qdd: &Bound<'py, PyAny>,
    f_tr: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let a = arg(py, q, "q", &[2])?;
    let b = arg(py, qd, "qd", &[2])?;
    let c = arg(py, qdd, "qdd", &[2])?;
    let f = arg(py, f_tr, "f_tr", &[3])?;
    let n = common_n(&[("q", &a), ("qd", &b), ("qdd", &c), ("f_tr", &f)])?;
    let (outs, ok) = run_batch(py, n, [&[2]], |i, [o]| {
        match uhp_dyn::inverse_dynamics(&p, &a.v2(i), &b.v2(i), &c.v2(i), &f.v3(i)) {
            Ok(t) => {
                o.copy_from_slice(t.as_slice());
                true
            }
            Err(_) => false,
        }
    });
    outs_to_py(py, n, outs, Some(ok))
}

/// q'' under the cable force F_Tr and the contact force F_Cn:
/// q'' = M^-1 (J_Tr^T F_Tr + J_Cn^T F_Cn - c - g).
///
/// q, qd (2,)|(N, 2), f_tr, f_cn (3,)|(N, 3) -> (qdd (2,)|(N, 2), ok).
#[pyfunction]
pub fn forward_dynamics<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    f_tr: &Bound<'py, PyAny>,
    f_cn: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let a = arg(py, q, "q", &[2])?;
    let b = arg(py, qd, "qd", &[2])?;
    let f = arg(py, f_tr, "f_tr", &[3])?;
    let g = arg(py, f_cn, "f_cn", &[3])?;
    let n = common_n(&[("q", &a), ("qd", &b), ("f_tr", &f), ("f_cn", &g)])?;
    let (outs, ok) = run_batch(py, n, [&[2]], |i, [o]| {
        match uhp_dyn::forward_dynamics(&p, &a.v2(i), &b.v2(i), &f.v3(i), &g.v3(i)) {
            Ok(t) => {
                o.copy_from_slice(t.as_slice());
                true
            }
            Err(_) => false,
        }
    });
    outs_to_py(py, n, outs, Some(ok))
}

/// The minimum-norm contact force for a generalized contact force:
/// F_Cn = J_Cn (J_Cn^T J_Cn)^-1 tau_c, with the unit normal of the plane the
/// handle moves in (the unobservable direction).
///
/// j_cn (3, 2)|(N, 3, 2), tau_c (2,)|(N, 2) -> (f_cn, normal, ok), each
/// vector (3,)|(N, 3).
#[pyfunction]
pub fn contact_force_min_norm<'py>(
    py: Python<'py>,
    j_cn: &Bound<'py, PyAny>,
    tau_c: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let j = arg(py, j_cn, "j_cn", &[3, 2])?;
    let t = arg(py, tau_c, "tau_c", &[2])?;
    let n = common_n(&[("j_cn", &j), ("tau_c", &t)])?;
    let (outs, ok) =
        run_batch(
            py,
            n,
            [&[3], &[3]],
            |i, [f, nrm]| match uhp_dyn::contact_force_min_norm(&j.m32(i), &t.v2(i)) {
                Ok((fv, nv)) => {
                    f.copy_from_slice(fv.as_slice());
                    nrm.copy_from_slice(nv.as_slice());
                    true
                }
                Err(_) => false,
            },
        );
    outs_to_py(py, n, outs, Some(ok))
}

type Projection =
    fn(&nalgebra::Matrix3x2<f64>, &Vector3<f64>) -> Result<Vector3<f64>, uhp_kin::KinError>;

/// Shared body of the two projections J (J^T J)^-1 J^T v.
fn projection<'py>(
    py: Python<'py>,
    j: &Bound<'py, PyAny>,
    v: &Bound<'py, PyAny>,
    names: [&str; 2],
    f: Projection,
) -> PyResult<Bound<'py, PyAny>> {
    let ja = arg(py, j, names[0], &[3, 2])?;
    let va = arg(py, v, names[1], &[3])?;
    let n = common_n(&[(names[0], &ja), (names[1], &va)])?;
    let (outs, ok) = run_batch(py, n, [&[3]], |i, [o]| match f(&ja.m32(i), &va.v3(i)) {
        Ok(x) => {
            o.copy_from_slice(x.as_slice());
            true
        }
        Err(_) => false,
    });
    outs_to_py(py, n, outs, Some(ok))
}

/// The part of F_Tr tangent to the sphere of P_Tr,
/// J_Tr (J_Tr^T J_Tr)^-1 J_Tr^T F_Tr: the part the pantograph model
/// determines (docs/model.md Sec. 6, paper test 3).
///
/// j_tr (3, 2)|(N, 3, 2), f_tr (3,)|(N, 3) -> (f_tr_tangent (3,)|(N, 3), ok).
#[pyfunction]
pub fn f_tr_tangent<'py>(
    py: Python<'py>,
    j_tr: &Bound<'py, PyAny>,
    f_tr: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    projection(py, j_tr, f_tr, ["j_tr", "f_tr"], uhp_dyn::f_tr_tangent)
}

/// The observable part of a contact force, J_Cn (J_Cn^T J_Cn)^-1 J_Cn^T F_Cn.
///
/// j_cn (3, 2)|(N, 3, 2), f_cn (3,)|(N, 3) -> (f_cn_observable (3,)|(N, 3), ok).
#[pyfunction]
pub fn f_cn_observable<'py>(
    py: Python<'py>,
    j_cn: &Bound<'py, PyAny>,
    f_cn: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    projection(py, j_cn, f_cn, ["j_cn", "f_cn"], uhp_dyn::f_cn_observable)
}

/// Paper test 3, pantograph path: the tangential F_Tr that the pantograph
/// model predicts from the motion and a measured F_Cn,
/// J_Tr (J_Tr^T J_Tr)^-1 (M q'' + c + g - J_Cn^T F_Cn).
///
/// The Rust function takes the `DynTerms` at (q, q'); this one computes
/// them from q and qd. q, qd, qdd (2,)|(N, 2), f_cn (3,)|(N, 3) ->
/// (f_tr_tangent (3,)|(N, 3), ok).
#[pyfunction]
pub fn f_tr_tangent_from_contact<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    qdd: &Bound<'py, PyAny>,
    f_cn: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let a = arg(py, q, "q", &[2])?;
    let b = arg(py, qd, "qd", &[2])?;
    let c = arg(py, qdd, "qdd", &[2])?;
    let f = arg(py, f_cn, "f_cn", &[3])?;
    let n = common_n(&[("q", &a), ("qd", &b), ("qdd", &c), ("f_cn", &f)])?;
    let (outs, ok) = run_batch(py, n, [&[3]], |i, [o]| {
        let r = uhp_dyn::dynamics_terms(&p, &a.v2(i), &b.v2(i))
            .and_then(|t| uhp_dyn::f_tr_tangent_from_contact(&t, &c.v2(i), &f.v3(i)));
        match r {
            Ok(x) => {
                o.copy_from_slice(x.as_slice());
                true
            }
            Err(_) => false,
        }
    });
    outs_to_py(py, n, outs, Some(ok))
}

/// Per-sample outputs of `dynamics_terms`, in the order of `uhp_dyn::DynTerms`.
const TERMS_FIELDS: [(&str, &[usize]); 20] = [
    ("q", &[2]),
    ("qd", &[2]),
    ("x_tr", &[3]),
    ("x_cn", &[3]),
    ("x_cn_dot", &[3]),
    ("j_tr", &[3, 2]),
    ("j_cn", &[3, 2]),
    ("d1", &[]),
    ("gamma_delta", &[2]),
    ("m", &[2, 2]),
    ("m_dot", &[2, 2]),
    ("c", &[2]),
    ("g", &[2]),
    ("dt_dq", &[2]),
    ("kinetic", &[]),
    ("potential", &[]),
    ("tilt", &[]),
    ("near_singular", &[]),
    // DynTerms::observer_beta(): the momentum observer's beta = g - dT/dq.
    ("observer_beta", &[2]),
    // Not a DynTerms field: M q' (the observer's momentum p).
    ("momentum", &[2]),
];

/// Every term of the dynamics at (q, q'), from one evaluation.
///
/// q, qd (2,)|(N, 2) -> (dict, ok). The dict holds the fields of the Rust
/// `DynTerms` (q, qd, x_tr, x_cn, x_cn_dot, j_tr, j_cn, d1, gamma_delta, m,
/// m_dot, c, g, dt_dq, kinetic, potential, tilt, near_singular) plus
/// observer_beta = g - dT/dq and momentum = M q', each with a leading N axis
/// for a batch.
#[pyfunction]
pub fn dynamics_terms<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let a = arg(py, q, "q", &[2])?;
    let b = arg(py, qd, "qd", &[2])?;
    let n = common_n(&[("q", &a), ("qd", &b)])?;
    let tails = TERMS_FIELDS.map(|f| f.1);
    let (outs, ok) = run_batch(py, n, tails, |i, o| {
        match uhp_dyn::dynamics_terms(&p, &a.v2(i), &b.v2(i)) {
            Ok(t) => {
                o[0].copy_from_slice(t.q.as_slice());
                o[1].copy_from_slice(t.qd.as_slice());
                o[2].copy_from_slice(t.x_tr.as_slice());
                o[3].copy_from_slice(t.x_cn.as_slice());
                o[4].copy_from_slice(t.x_cn_dot.as_slice());
                put_m32(o[5], &t.j_tr);
                put_m32(o[6], &t.j_cn);
                o[7][0] = t.d1;
                o[8].copy_from_slice(t.gamma_delta.as_slice());
                put_m2(o[9], &t.m);
                put_m2(o[10], &t.m_dot);
                o[11].copy_from_slice(t.c.as_slice());
                o[12].copy_from_slice(t.g.as_slice());
                o[13].copy_from_slice(t.dt_dq.as_slice());
                o[14][0] = t.kinetic;
                o[15][0] = t.potential;
                o[16][0] = t.tilt;
                o[17][0] = if t.near_singular { 1.0 } else { 0.0 };
                o[18].copy_from_slice(t.observer_beta().as_slice());
                o[19].copy_from_slice((t.m * t.qd).as_slice());
                true
            }
            Err(_) => false,
        }
    });
    let d = fields_dict(py, n, &TERMS_FIELDS.map(|f| f.0), outs, &["near_singular"])?;
    pair(py, d.into_any(), mask_to_py(py, n, ok)?)
}

const CONTACT_FIELDS: [(&str, &[usize]); 16] = [
    ("x_tr", &[3]),
    ("q", &[2]),
    ("x_cn", &[3]),
    ("j_tr", &[3, 2]),
    ("j_cn", &[3, 2]),
    ("elongation", &[4]),
    ("tension", &[4]),
    ("slack", &[4]),
    ("f_tr", &[3]),
    ("m", &[2, 2]),
    ("c", &[2]),
    ("g", &[2]),
    ("tau_c", &[2]),
    ("f_cn", &[3]),
    ("normal", &[3]),
    ("near_singular", &[]),
];

/// Output rows of `contact_force_estimate` (CONTACT_FIELDS order), not yet
/// initialised: each row is written once, with its width known at compile
/// time (a copy of run-time length per output cost a memmove call each).
type Rows<'a> = [&'a mut [MaybeUninit<f64>]; 16];

/// Write `v` as row `k` of the output `o` of width `W`.
#[inline(always)]
fn put<const W: usize>(o: &mut [MaybeUninit<f64>], k: usize, v: [f64; W]) {
    for (d, x) in o[k * W..(k + 1) * W].iter_mut().zip(v) {
        d.write(x);
    }
}

/// Row `k` of every output from one sample's estimate.
fn put_contact_estimate(o: &mut Rows, k: usize, e: &uhp_dyn::ContactForceEstimate) {
    put_contact_lane(o, k, e, |x: &f64| *x, |b: &bool| *b);
}

/// Row `k` of every output from lane `l` of the core's lanes: read in
/// place, not through a per-sample estimate (one copy of each number).
fn put_contact_lanes(
    o: &mut Rows,
    k: usize,
    e: &uhp_dyn::ContactForceEstimate<F64s<LANES>>,
    l: usize,
) {
    put_contact_lane(
        o,
        k,
        e,
        |x: &F64s<LANES>| x.0[l],
        |b: &LaneMask<LANES>| b.0[l],
    );
}

#[inline(always)]
fn put_contact_lane<V: uhp_kin::Lanes>(
    o: &mut Rows,
    k: usize,
    e: &uhp_dyn::ContactForceEstimate<V>,
    v: impl Fn(&V) -> f64,
    m: impl Fn(&V::Mask) -> bool,
) {
    // Written out element by element: array `map`s here were not inlined
    // (3 % of the call in `try_map`).
    let v2 = |x: &nalgebra::Vector2<V>| [v(&x[0]), v(&x[1])];
    let v3 = |x: &nalgebra::Vector3<V>| [v(&x[0]), v(&x[1]), v(&x[2])];
    let v4 = |x: &[V; 4]| [v(&x[0]), v(&x[1]), v(&x[2]), v(&x[3])];
    // Matrices row-major, as numpy's (3, 2) and (2, 2).
    let t = |x: &nalgebra::Matrix3x2<V>| {
        let e = |i, j| v(&x[(i, j)]);
        [e(0, 0), e(0, 1), e(1, 0), e(1, 1), e(2, 0), e(2, 1)]
    };
    let f = |x: &V::Mask| if m(x) { 1.0 } else { 0.0 };
    put(o[0], k, v3(&e.x_tr));
    put(o[1], k, v2(&e.q));
    put(o[2], k, v3(&e.x_cn));
    put(o[3], k, t(&e.j_tr));
    put(o[4], k, t(&e.j_cn));
    put(o[5], k, v4(&e.elongation));
    put(o[6], k, v4(&e.tension));
    let s = &e.slack;
    put(o[7], k, [f(&s[0]), f(&s[1]), f(&s[2]), f(&s[3])]);
    put(o[8], k, v3(&e.f_tr));
    let mm = |i, j| v(&e.m[(i, j)]);
    put(o[9], k, [mm(0, 0), mm(0, 1), mm(1, 0), mm(1, 1)]);
    put(o[10], k, v2(&e.c));
    put(o[11], k, v2(&e.g));
    put(o[12], k, v2(&e.tau_c));
    put(o[13], k, v3(&e.f_cn));
    put(o[14], k, v3(&e.normal));
    put(o[15], k, [f(&e.near_singular)]);
}

/// The stateless core of one estimate in one call (uhp_dyn::ContactForceModel):
/// SEA forward kinematics, q, x_Cn, J_Tr, J_Cn, elongations, tensions and
/// F_Tr (Eqs. 1-10), M, c, g (Eqs. 13-20), tau_c = M q'' + c + g - J_Tr^T F_Tr
/// and the minimum-norm F_Cn. The same numbers as chaining
/// sea_forward_kinematics, q_from_x_tr, dynamics_terms, spring_elongation,
/// tensions, transmission_force, inverse_dynamics and contact_force_min_norm,
/// without their repeated work; a batch runs on `get_num_threads()` threads.
///
/// q_m, d_ab, qd, qdd (2,)|(N, 2) -> (dict, ok). The dict holds x_tr, q,
/// x_cn, j_tr, j_cn, elongation, tension, slack, f_tr, m, c, g, tau_c, f_cn,
/// normal and near_singular, each with a leading N axis for a batch; the rows
/// of a sample outside the workspace are NaN (False for the flags).
#[pyfunction]
pub fn contact_force_estimate<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q_m: &Bound<'py, PyAny>,
    d_ab: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    qdd: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let model = uhp_kin::Model::new(params.inner)
        .map(uhp_dyn::ContactForceModel::new)
        .map_err(|e| pyo3::exceptions::PyValueError::new_err(format!("params: {e}")))?;
    // Read in place by the batch threads (copying them first was serial).
    let names = ["q_m", "d_ab", "qd", "qdd"];
    let args = [
        InPlace::<2>::new(py, q_m, names[0])?,
        InPlace::<2>::new(py, d_ab, names[1])?,
        InPlace::<2>::new(py, qd, names[2])?,
        InPlace::<2>::new(py, qdd, names[3])?,
    ];
    let [a, b, c, d] = [0, 1, 2, 3].map(|k| args[k].rows);
    let n = common_len(&[0, 1, 2, 3].map(|k| (names[k], args[k].rows.n())))?;
    // The first sample of each input with a NaN or infinity.
    let first_bad_at: [AtomicUsize; 4] = core::array::from_fn(|_| AtomicUsize::new(usize::MAX));
    let tails = CONTACT_FIELDS.map(|f| f.1);
    // LANES samples per call of the core (SIMD lanes; bit for bit the scalar
    // core), read straight into the rows; the last group of a range is
    // padded with its last sample. A lane that failed a check is computed
    // alone (`estimate`), as `estimate_lanes` does.
    let kernel = |start: usize, mine: &mut Rows, ok_mine: &mut [bool]| {
        let len = ok_mine.len();
        let mut k = 0;
        while k < len {
            let g = (len - k).min(LANES);
            let inputs: [ContactForceInput; LANES] = core::array::from_fn(|l| {
                let i = start + k + l.min(g - 1);
                ContactForceInput {
                    q_m: a.at(i).into(),
                    d_ab: b.at(i).into(),
                    qd: c.at(i).into(),
                    qdd: d.at(i).into(),
                }
            });
            let (all, failed) = model.estimate_in_lanes(&inputs);
            for (l, x) in inputs[..g].iter().enumerate() {
                ok_mine[k + l] = match &all {
                    Ok(e) if !failed.0[l] => {
                        put_contact_lanes(mine, k + l, e, l);
                        true
                    }
                    _ => match model.estimate(&x.q_m, &x.d_ab, &x.qd, &x.qdd) {
                        Ok(e) => {
                            put_contact_estimate(mine, k + l, &e);
                            true
                        }
                        Err(_) => {
                            // A bad input always fails a check: looked for here.
                            let v = [x.q_m, x.d_ab, x.qd, x.qdd];
                            for (at, v) in first_bad_at.iter().zip(v) {
                                if !v.iter().all(|x| x.is_finite()) {
                                    at.fetch_min(start + k + l, Ordering::Relaxed);
                                }
                            }
                            false
                        }
                    },
                };
            }
            k += g;
        }
    };
    // SAFETY: the kernel writes every output's row of each sample it marks
    // ok (put_contact_lane writes all 16).
    let (outs, ok) = unsafe { run_ranges(py, n, tails, kernel) };
    let bad = first_bad_at.map(|x| x.load(Ordering::Relaxed));
    first_bad(&[0, 1, 2, 3].map(|k| (names[k], &args[k].rows)), &bad)?;
    let dict = fields_dict(
        py,
        n,
        &CONTACT_FIELDS.map(|f| f.0),
        outs,
        &["slack", "near_singular"],
    )?;
    pair(py, dict.into_any(), mask_to_py(py, n, ok)?)
}

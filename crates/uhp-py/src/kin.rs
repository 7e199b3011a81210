//! uhp_kin in Python: SEA and pantograph kinematics (docs/model.md Secs. 3-4).
//!
//! Every function takes one sample or N samples (leading axis) and loops in
//! Rust with the GIL released. A function whose Rust version returns a
//! `Result` returns its value(s) followed by an `ok` mask: rows where the
//! model has no answer (out of workspace, off the sphere, no real root) are
//! NaN and `ok` is False there.
use crate::array::{arg, common_n, outs_to_py, run_batch, Outs};
use crate::params::PyParams;
use nalgebra::{Matrix3, Matrix3x2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Write a 3x2 matrix in numpy's row-major (3, 2) order.
#[inline]
pub fn put_m32(o: &mut [f64], m: &Matrix3x2<f64>) {
    for r in 0..3 {
        for c in 0..2 {
            o[r * 2 + c] = m[(r, c)];
        }
    }
}

#[inline]
pub fn put_m3(o: &mut [f64], m: &Matrix3<f64>) {
    for r in 0..3 {
        for c in 0..3 {
            o[r * 3 + c] = m[(r, c)];
        }
    }
}

#[inline]
pub fn put_m2(o: &mut [f64], m: &nalgebra::Matrix2<f64>) {
    for r in 0..2 {
        for c in 0..2 {
            o[r * 2 + c] = m[(r, c)];
        }
    }
}

/// Cable lengths l_A..l_D = |x_Tr - P_i| (Eqs. 3, 7).
///
/// x_tr (3,) or (N, 3) -> (4,) or (N, 4).
#[pyfunction]
pub fn cable_lengths<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    x_tr: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let x = arg(py, x_tr, "x_tr", &[3])?;
    let n = common_n(&[("x_tr", &x)])?;
    let (outs, _) = run_batch(py, n, [&[4]], |i, [o]| {
        o.copy_from_slice(&uhp_kin::cable_lengths(&p, &x.v3(i)));
        true
    });
    outs_to_py(py, n, outs, None)
}

/// Unit vectors u_i = (P_i - x_Tr) / l_i from P_Tr toward each anchor A..D.
///
/// x_tr (3,) or (N, 3) -> (4, 3) or (N, 4, 3).
#[pyfunction]
pub fn cable_directions<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    x_tr: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let x = arg(py, x_tr, "x_tr", &[3])?;
    let n = common_n(&[("x_tr", &x)])?;
    let (outs, _) = run_batch(py, n, [&[4, 3]], |i, [o]| {
        for (k, u) in uhp_kin::cable_directions(&p, &x.v3(i)).iter().enumerate() {
            o[3 * k..3 * k + 3].copy_from_slice(u.as_slice());
        }
        true
    });
    outs_to_py(py, n, outs, None)
}

/// Spring elongations dA..dD (m) for x_Tr and the drum angles q_m (rad),
/// with the corrected loop sign of the lower springs (docs/model.md Sec. 3,
/// departure D1): dA = l_A - l1 + r_m1 q_m1, dC = l_C - l2 - r_m1 q_m1.
///
/// x_tr (3,)|(N, 3), q_m (2,)|(N, 2) -> (4,)|(N, 4).
#[pyfunction]
pub fn spring_elongation<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    x_tr: &Bound<'py, PyAny>,
    q_m: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let x = arg(py, x_tr, "x_tr", &[3])?;
    let m = arg(py, q_m, "q_m", &[2])?;
    let n = common_n(&[("x_tr", &x), ("q_m", &m)])?;
    let (outs, _) = run_batch(py, n, [&[4]], |i, [o]| {
        o.copy_from_slice(&uhp_kin::spring_elongation(&p, &x.v3(i), &m.v2(i)));
        true
    });
    outs_to_py(py, n, outs, None)
}

/// Closed-form SEA forward kinematics (Eqs. 5-6): x_Tr from the drum angles
/// and the two measured elongations dA, dB. No iteration.
///
/// q_m (2,)|(N, 2), d_ab (2,)|(N, 2) -> (x_tr (3,)|(N, 3), ok). No real
/// root, or a root outside the workspace, is ok = False.
#[pyfunction]
pub fn sea_forward_kinematics<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q_m: &Bound<'py, PyAny>,
    d_ab: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let m = arg(py, q_m, "q_m", &[2])?;
    let d = arg(py, d_ab, "d_ab", &[2])?;
    let n = common_n(&[("q_m", &m), ("d_ab", &d)])?;
    let (outs, ok) = run_batch(
        py,
        n,
        [&[3]],
        |i, [o]| match uhp_kin::sea_forward_kinematics(&p, &m.v2(i), &d.v2(i)) {
            Ok(x) => {
                o.copy_from_slice(x.as_slice());
                true
            }
            Err(_) => false,
        },
    );
    outs_to_py(py, n, outs, Some(ok))
}

/// The inverse of `sea_forward_kinematics`: the (dA, dB) a calibrated
/// potentiometer pair reads at x_Tr with drum angles q_m.
///
/// x_tr (3,)|(N, 3), q_m (2,)|(N, 2) -> (2,)|(N, 2).
#[pyfunction]
pub fn sea_inverse_kinematics<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    x_tr: &Bound<'py, PyAny>,
    q_m: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let x = arg(py, x_tr, "x_tr", &[3])?;
    let m = arg(py, q_m, "q_m", &[2])?;
    let n = common_n(&[("x_tr", &x), ("q_m", &m)])?;
    let (outs, _) = run_batch(py, n, [&[2]], |i, [o]| {
        o.copy_from_slice(uhp_kin::sea_inverse_kinematics(&p, &x.v3(i), &m.v2(i)).as_slice());
        true
    });
    outs_to_py(py, n, outs, None)
}

/// x_Tr from q = (alpha, beta): P_E - l3 u_a =
/// (-l3 sin b, l3 sin a cos b, l3 (1 - cos a cos b)).
///
/// q (2,)|(N, 2) -> (3,)|(N, 3).
#[pyfunction]
pub fn x_tr_from_q<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let qa = arg(py, q, "q", &[2])?;
    let n = common_n(&[("q", &qa)])?;
    let (outs, _) = run_batch(py, n, [&[3]], |i, [o]| {
        o.copy_from_slice(uhp_kin::x_tr_from_q(&p, &qa.v2(i)).as_slice());
        true
    });
    outs_to_py(py, n, outs, None)
}

/// Generic body of the functions `x_tr (3,) -> Result<(k,)>`.
fn from_x_tr<'py>(
    py: Python<'py>,
    p: uhp_kin::Params,
    x_tr: &Bound<'py, PyAny>,
    tail: &'static [usize],
    f: impl Fn(&uhp_kin::Params, &nalgebra::Vector3<f64>, &mut [f64]) -> bool + Send + Sync,
) -> PyResult<Bound<'py, PyAny>> {
    let x = arg(py, x_tr, "x_tr", &[3])?;
    let n = common_n(&[("x_tr", &x)])?;
    let (outs, ok) = run_batch(py, n, [tail], |i, [o]| f(&p, &x.v3(i), o));
    outs_to_py(py, n, outs, Some(ok))
}

/// q from x_Tr: b = -asin(x / l3), a = atan2(y, l3 - z) (docs/model.md Sec. 4).
///
/// x_tr (3,)|(N, 3) -> (q (2,)|(N, 2), ok). Off the sphere of radius l3
/// about P_E (by more than 1e-6 m) or beyond the workspace edge: ok = False.
#[pyfunction]
pub fn q_from_x_tr<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    x_tr: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    from_x_tr(
        py,
        params.inner,
        x_tr,
        &[2],
        |p, x, o| match uhp_kin::q_from_x_tr(p, x) {
            Ok(q) => {
                o.copy_from_slice(q.as_slice());
                true
            }
            Err(_) => false,
        },
    )
}

/// The slider extension d1 (m) from x_Tr (Eq. 16, minus branch).
///
/// x_tr (3,)|(N, 3) -> (d1 float|(N,), ok).
#[pyfunction]
pub fn slider_d1<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    x_tr: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    from_x_tr(
        py,
        params.inner,
        x_tr,
        &[],
        |p, x, o| match uhp_kin::slider_d1(p, x) {
            Ok(d) => {
                o[0] = d;
                true
            }
            Err(_) => false,
        },
    )
}

/// x_Cn from x_Tr (Eq. 14 with d1 from Eq. 16).
///
/// x_tr (3,)|(N, 3) -> (x_cn (3,)|(N, 3), ok).
#[pyfunction]
pub fn x_cn_from_x_tr<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    x_tr: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    from_x_tr(
        py,
        params.inner,
        x_tr,
        &[3],
        |p, x, o| match uhp_kin::x_cn_from_x_tr(p, x) {
            Ok(c) => {
                o.copy_from_slice(c.as_slice());
                true
            }
            Err(_) => false,
        },
    )
}

/// J_x = d x_Cn / d x_Tr, 3x3, exactly as the paper defines it (Eq. 17):
/// Eqs. 14 and 16 differentiated in all three components of x_Tr.
///
/// x_tr (3,)|(N, 3) -> (J_x (3, 3)|(N, 3, 3), ok).
#[pyfunction]
pub fn jacobian_x<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    x_tr: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    from_x_tr(
        py,
        params.inner,
        x_tr,
        &[3, 3],
        |p, x, o| match uhp_kin::jacobian_x(p, x) {
            Ok(j) => {
                put_m3(o, &j);
                true
            }
            Err(_) => false,
        },
    )
}

/// x_Cn for q (the geometric construction of docs/model.md Sec. 4).
///
/// q (2,)|(N, 2) -> (x_cn (3,)|(N, 3), ok).
#[pyfunction]
pub fn x_cn_from_q<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let qa = arg(py, q, "q", &[2])?;
    let n = common_n(&[("q", &qa)])?;
    let (outs, ok) = run_batch(py, n, [&[3]], |i, [o]| {
        match uhp_kin::x_cn_from_q(&p, &qa.v2(i)) {
            Ok(c) => {
                o.copy_from_slice(c.as_slice());
                true
            }
            Err(_) => false,
        }
    });
    outs_to_py(py, n, outs, Some(ok))
}

/// Contact-point velocity x_Cn' = J_Cn q'.
///
/// q (2,)|(N, 2), qd (2,)|(N, 2) -> (x_cn_dot (3,)|(N, 3), ok).
#[pyfunction]
pub fn contact_velocity<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let qa = arg(py, q, "q", &[2])?;
    let qda = arg(py, qd, "qd", &[2])?;
    let n = common_n(&[("q", &qa), ("qd", &qda)])?;
    let (outs, ok) = run_batch(py, n, [&[3]], |i, [o]| {
        match uhp_kin::contact_velocity(&p, &qa.v2(i), &qda.v2(i)) {
            Ok(v) => {
                o.copy_from_slice(v.as_slice());
                true
            }
            Err(_) => false,
        }
    });
    outs_to_py(py, n, outs, Some(ok))
}

/// What a gravity inclinometer fixed to the bar reports for q (docs/model.md Sec. 4):
/// roll = atan2(sin a, cos a cos b), pitch = asin(cos a sin b), in rad.
///
/// q (2,)|(N, 2) -> (2,)|(N, 2).
#[pyfunction]
pub fn inclinometer_from_q<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let qa = arg(py, q, "q", &[2])?;
    let n = common_n(&[("q", &qa)])?;
    let (outs, _) = run_batch(py, n, [&[2]], |i, [o]| {
        o.copy_from_slice(uhp_kin::inclinometer_from_q(&qa.v2(i)).as_slice());
        true
    });
    outs_to_py(py, n, outs, None)
}

/// The exact inverse of `inclinometer_from_q`: a = asin(cos p sin r),
/// b = atan2(sin p, cos p cos r).
///
/// roll_pitch (2,)|(N, 2) -> (q (2,)|(N, 2), ok).
#[pyfunction]
pub fn q_from_inclinometer<'py>(
    py: Python<'py>,
    roll_pitch: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let r = arg(py, roll_pitch, "roll_pitch", &[2])?;
    let n = common_n(&[("roll_pitch", &r)])?;
    let (outs, ok) = run_batch(py, n, [&[2]], |i, [o]| {
        match uhp_kin::q_from_inclinometer(&r.v2(i)) {
            Ok(q) => {
                o.copy_from_slice(q.as_slice());
                true
            }
            Err(_) => false,
        }
    });
    outs_to_py(py, n, outs, Some(ok))
}

/// The tilt of the actuated bar from vertical (rad) for q.
///
/// q (2,)|(N, 2) -> float|(N,).
#[pyfunction]
pub fn tilt<'py>(py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let qa = arg(py, q, "q", &[2])?;
    let n = common_n(&[("q", &qa)])?;
    let (outs, _) = run_batch(py, n, [&[]], |i, [o]| {
        o[0] = uhp_kin::tilt(&qa.v2(i));
        true
    });
    outs_to_py(py, n, outs, None)
}

/// Per-sample outputs of `pose`, in the order of `uhp_kin::Pose`.
const POSE_FIELDS: [(&str, &[usize]); 10] = [
    ("q", &[2]),
    ("x_tr", &[3]),
    ("d1", &[]),
    ("p_f", &[3]),
    ("x_cn", &[3]),
    ("gamma_delta", &[2]),
    ("j_tr", &[3, 2]),
    ("j_cn", &[3, 2]),
    ("tilt", &[]),
    ("near_singular", &[]),
];

/// The pose for q, with J_Tr = d x_Tr / d q and J_Cn = d x_Cn / d q
/// (docs/model.md Sec. 4).
///
/// q (2,)|(N, 2) -> (dict, ok). The dict holds the fields of the Rust
/// `Pose`: q, x_tr, d1 (slider extension), p_f, x_cn, gamma_delta
/// (transverse line angles), j_tr (3, 2), j_cn (3, 2), tilt and
/// near_singular (bool: within `near_singular_margin` of the edge), each
/// with a leading N axis for a batch.
#[pyfunction]
pub fn pose<'py>(
    py: Python<'py>,
    params: PyRef<'py, PyParams>,
    q: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let p = params.inner;
    let qa = arg(py, q, "q", &[2])?;
    let n = common_n(&[("q", &qa)])?;
    let tails = POSE_FIELDS.map(|f| f.1);
    let (outs, ok) = run_batch(py, n, tails, |i, o| match uhp_kin::pose(&p, &qa.v2(i)) {
        Ok(ps) => {
            o[0].copy_from_slice(ps.q.as_slice());
            o[1].copy_from_slice(ps.x_tr.as_slice());
            o[2][0] = ps.d1;
            o[3].copy_from_slice(ps.p_f.as_slice());
            o[4].copy_from_slice(ps.x_cn.as_slice());
            o[5].copy_from_slice(ps.gamma_delta.as_slice());
            put_m32(o[6], &ps.j_tr);
            put_m32(o[7], &ps.j_cn);
            o[8][0] = ps.tilt;
            o[9][0] = if ps.near_singular { 1.0 } else { 0.0 };
            true
        }
        Err(_) => false,
    });
    let d = fields_dict(py, n, &POSE_FIELDS.map(|f| f.0), outs, &["near_singular"])?;
    crate::array::pair(py, d.into_any(), crate::array::mask_to_py(py, n, ok)?)
}

/// A dict of named outputs; the `flags` outputs (0/1) become booleans.
pub fn fields_dict<'py, const NO: usize>(
    py: Python<'py>,
    n: Option<usize>,
    names: &[&str; NO],
    outs: Outs<NO>,
    flags: &[&str],
) -> PyResult<Bound<'py, PyDict>> {
    let bools: Vec<usize> = (0..NO).filter(|j| flags.contains(&names[*j])).collect();
    let d = PyDict::new(py);
    for (name, v) in names.iter().zip(outs.into_py(py, n, &bools)?) {
        d.set_item(*name, v)?;
    }
    Ok(d)
}

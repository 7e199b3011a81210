//! Weighted nonlinear least squares (Gauss-Newton with step halving) on the
//! physical parameters, and the identifiability test.
//!
//! The equations are linear in I_m, B_m, F_c and in each body's mass, and
//! bilinear in (k, n0) and (m, c): Gauss-Newton converges in a few steps.
//! Each group of rows (motor 1, motor 2, pantograph alpha, beta) is weighted
//! by the inverse RMS of its own residual, so that no unit dominates.
//!
//! Identifiability: with the columns scaled by each parameter's size, the
//! relative 1-sigma of parameter i is sqrt(s^2 [(J^T W J)^-1]_ii) with every
//! other free parameter free too. Those above the threshold keep the joint
//! fit's value only if the held-out check confirms it (`super::choose`).
//! A parameter whose column lies in the span of the others (or is zero) has
//! an infinite sigma.

use super::rows::{MotorRow, PantographRow, Rows, PAIR};
use nalgebra::{DMatrix, DVector};
use uhp_dyn::regressor;
use uhp_kin::Params;

/// A parameter whose whole size changes the fit by less than two noise
/// standard deviations (relative 1-sigma alone above this) has no
/// measurable effect: it keeps its prior before the joint fit.
const NEGLIGIBLE: f64 = 0.5;

/// An eigenvalue of the correlation matrix (unit columns) at or below this
/// is a direction the data do not see.
const NULL_EIGENVALUE: f64 = 1e-10;

/// A direction of the scaled parameters known worse than this (relative
/// 1-sigma) is left at the prior in the written values.
pub const UNSEEN_SIGMA: f64 = 0.05;

/// The candidate parameters, by their `Params` field names.
pub const NAMES: [&str; 24] = [
    "i_m[0]", "i_m[1]", "b_m[0]", "b_m[1]", "f_c[0]", "f_c[1]", "beta[0]", "beta[1]", "k_s[0]",
    "k_s[1]", "k_s[2]", "k_s[3]", "n0[0]", "n0[1]", "n0[2]", "n0[3]", "m_e1", "c_e1", "m_e2",
    "c_e2", "m_e3", "c_e3", "m_et", "c_et",
];

const I_IM: usize = 0;
const I_BM: usize = 2;
const I_FC: usize = 4;
const I_BETA: usize = 6;
const I_K: usize = 8;
const I_N0: usize = 12;
const I_M: usize = 16;

/// A typical size of each parameter when its prior is zero or tiny.
fn floor(i: usize) -> f64 {
    match i {
        0..=1 => 1e-4,
        2..=3 => 1e-4,
        4..=5 => 1e-2,
        6..=7 => 10.0,
        8..=11 => 10.0,
        12..=15 => 1e-3,
        _ => 1e-2,
    }
}

/// The physical lower bound of a parameter (a step is projected onto it).
fn lower_bound(i: usize) -> Option<f64> {
    match i {
        0..=1 => Some(1e-7),
        2..=5 => Some(0.0),
        6..=11 => Some(1e-3),
        12..=15 => Some(0.0),
        16 | 18 | 20 | 22 => Some(1e-4),
        _ => None,
    }
}

pub fn get(p: &Params, i: usize) -> f64 {
    match i {
        0..=1 => p.i_m[i],
        2..=3 => p.b_m[i - 2],
        4..=5 => p.f_c[i - 4],
        6..=7 => p.beta[i - 6],
        8..=11 => p.k_s[i - 8],
        12..=15 => p.n0[i - 12],
        16 => p.m_e1,
        17 => p.c_e1,
        18 => p.m_e2,
        19 => p.c_e2,
        20 => p.m_e3,
        21 => p.c_e3,
        22 => p.m_et,
        _ => p.c_et,
    }
}

pub fn set(p: &mut Params, i: usize, v: f64) {
    match i {
        0..=1 => p.i_m[i] = v,
        2..=3 => p.b_m[i - 2] = v,
        4..=5 => p.f_c[i - 4] = v,
        6..=7 => p.beta[i - 6] = v,
        8..=11 => p.k_s[i - 8] = v,
        12..=15 => p.n0[i - 12] = v,
        16 => p.m_e1 = v,
        17 => p.c_e1 = v,
        18 => p.m_e2 = v,
        19 => p.c_e2 = v,
        20 => p.m_e3 = v,
        21 => p.c_e3 = v,
        22 => p.m_et = v,
        _ => p.c_et = v,
    }
}

pub fn index_of(name: &str) -> Option<usize> {
    NAMES.iter().position(|n| *n == name)
}

/// Residual groups.
pub const GROUPS: [&str; 4] = [
    "motor 1 torque (N m)",
    "motor 2 torque (N m)",
    "pantograph alpha generalized force (N m)",
    "pantograph beta generalized force (N m)",
];

/// Prediction of a motor row: Eq. 11 + corrected Eq. 12.
pub fn motor_prediction(p: &Params, r: &MotorRow, beta0: f64) -> f64 {
    regressor::dot(
        &motor_row(p, r, beta0),
        &regressor::motor_parameters(p, r.j),
    )
}

/// The regressor row of a motor row, its Coulomb column linearised in beta
/// about the `beta0` it was filtered with.
fn motor_row(p: &Params, r: &MotorRow, beta0: f64) -> [f64; 5] {
    let j = r.j;
    let fric = r.fric + (p.beta[j] - beta0) * r.fric_dbeta;
    regressor::motor(p, j, r.qd, r.qdd, fric, r.d_up, r.d_low)
}

/// Both sides of a pantograph row: (cables + contact, M q'' + c + g).
pub fn pantograph_sides(p: &Params, r: &PantographRow, i: usize) -> (f64, f64) {
    let cable: f64 = (0..4)
        .map(|s| p.k_s[s] * (p.n0[s] + r.d[s]) * r.g[s][i])
        .sum();
    (cable + r.contact[i], r.inertial.required_force(p, i))
}

/// Residuals by group, and the Jacobian of the residuals in the free
/// parameters (unscaled), row order: motor rows, then pantograph rows (alpha, beta).
fn residuals(
    p: &Params,
    rows: &Rows,
    beta0: [f64; 2],
    free: &[usize],
    jac: bool,
) -> (Vec<(usize, f64)>, Option<DMatrix<f64>>) {
    let n = rows.motor.len() + 2 * rows.pantograph.len();
    let mut res = Vec::with_capacity(n);
    let mut jm = jac.then(|| DMatrix::<f64>::zeros(n, free.len()));
    let col = |i: usize| free.iter().position(|f| *f == i);
    for (k, r) in rows.motor.iter().enumerate() {
        let j = r.j;
        res.push((j, r.tau - motor_prediction(p, r, beta0[j])));
        if let Some(m) = jm.as_mut() {
            let (up, low) = PAIR[j];
            let y = motor_row(p, r, beta0[j]);
            let d: [(usize, f64); 8] = [
                (I_IM + j, y[0]),
                (I_BM + j, y[1]),
                (I_FC + j, y[2]),
                (I_BETA + j, p.f_c[j] * r.fric_dbeta),
                (I_K + up, y[3]),
                (I_N0 + up, p.r_m[j] * p.k_s[up]),
                (I_K + low, y[4]),
                (I_N0 + low, -p.r_m[j] * p.k_s[low]),
            ];
            for (i, v) in d {
                if let Some(c) = col(i) {
                    m[(k, c)] = -v;
                }
            }
        }
    }
    let m_of = [p.m_e1, p.m_e2, p.m_e3, p.m_et];
    let c_of = [p.c_e1, p.c_e2, p.c_e3, p.c_et];
    for (k, r) in rows.pantograph.iter().enumerate() {
        for i in 0..2 {
            let row = rows.motor.len() + 2 * k + i;
            let (cable, inertial) = pantograph_sides(p, r, i);
            res.push((2 + i, cable - inertial));
            if let Some(m) = jm.as_mut() {
                for s in 0..4 {
                    if let Some(c) = col(I_K + s) {
                        m[(row, c)] = (p.n0[s] + r.d[s]) * r.g[s][i];
                    }
                    if let Some(c) = col(I_N0 + s) {
                        m[(row, c)] = p.k_s[s] * r.g[s][i];
                    }
                }
                for b in 0..4 {
                    let y = r.inertial.body[b];
                    let cb = c_of[b];
                    if let Some(c) = col(I_M + 2 * b) {
                        m[(row, c)] = -(y[0][i] + cb * y[1][i] + cb * cb * y[2][i]);
                    }
                    if let Some(c) = col(I_M + 2 * b + 1) {
                        m[(row, c)] = -m_of[b] * (y[1][i] + 2.0 * cb * y[2][i]);
                    }
                }
            }
        }
    }
    (res, jm)
}

/// Every residual at `p`, with its group (rows built with the tanh slope `beta0`).
pub fn residual_values(p: &Params, rows: &Rows, beta0: [f64; 2]) -> Vec<(usize, f64)> {
    residuals(p, rows, beta0, &[], false).0
}

/// RMS of each residual group at `p`.
pub fn rms_at(p: &Params, rows: &Rows, beta0: [f64; 2]) -> [(usize, f64); 4] {
    group_rms(&residuals(p, rows, beta0, &[], false).0)
}

/// RMS of each residual group (NaN for an empty group).
pub fn group_rms(res: &[(usize, f64)]) -> [(usize, f64); 4] {
    let mut s = [(0usize, 0.0f64); 4];
    for (g, r) in res {
        s[*g].0 += 1;
        s[*g].1 += r * r;
    }
    s.map(|(n, ss)| {
        (
            n,
            if n > 0 {
                (ss / n as f64).sqrt()
            } else {
                f64::NAN
            },
        )
    })
}

/// The outcome of one parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct Fitted {
    pub name: &'static str,
    pub prior: f64,
    pub value: f64,
    /// 1-sigma (absolute); for a parameter not identified, the sigma it
    /// would have had (infinite when the data cannot tell it at all).
    pub sigma: f64,
    pub identified: bool,
    pub note: String,
}

pub struct FitResult {
    pub params: Params,
    pub fitted: Vec<Fitted>,
    pub rms_prior: [(usize, f64); 4],
    pub rms_fit: [(usize, f64); 4],
    pub iterations: usize,
}

fn scales(prior: &Params) -> Vec<f64> {
    (0..NAMES.len())
        .map(|i| get(prior, i).abs().max(floor(i)))
        .collect()
}

/// Weighted, scaled Jacobian and residual vector for the free parameters.
fn weighted(
    p: &Params,
    rows: &Rows,
    beta0: [f64; 2],
    free: &[usize],
    scale: &[f64],
) -> (DMatrix<f64>, DVector<f64>, f64) {
    let (res, j) = residuals(p, rows, beta0, free, true);
    let mut j = j.expect("asked for");
    let rms = group_rms(&res);
    let w: Vec<f64> = rms
        .iter()
        .map(|(_, r)| {
            if r.is_finite() && *r > 0.0 {
                1.0 / r
            } else {
                0.0
            }
        })
        .collect();
    let mut rv = DVector::zeros(res.len());
    for (k, (g, r)) in res.iter().enumerate() {
        rv[k] = w[*g] * r;
        for c in 0..free.len() {
            j[(k, c)] *= w[*g] * scale[free[c]];
        }
    }
    let cost = rv.norm_squared();
    (j, rv, cost)
}

fn cost_at(p: &Params, rows: &Rows, beta0: [f64; 2], w: &[f64; 4]) -> f64 {
    let (res, _) = residuals(p, rows, beta0, &[], false);
    res.iter().map(|(g, r)| (w[*g] * r).powi(2)).sum()
}

/// The relative variance of each variable for J^T J, computed on the
/// correlation form (unit columns) so that the parameters' very different
/// sensitivities do not swamp the eigen decomposition; infinite for one that
/// takes part in a null direction (its column is a combination of others).
/// Also returns the pseudo-inverse of J^T J for the Gauss-Newton step.
fn covariance(jtj: &DMatrix<f64>) -> (DMatrix<f64>, Vec<f64>) {
    let n = jtj.nrows();
    let d: Vec<f64> = (0..n).map(|i| jtj[(i, i)]).collect();
    let inv_sqrt: Vec<f64> = d
        .iter()
        .map(|v| if *v > 0.0 { 1.0 / v.sqrt() } else { 0.0 })
        .collect();
    let c = DMatrix::from_fn(n, n, |i, j| jtj[(i, j)] * inv_sqrt[i] * inv_sqrt[j]);
    let eig = c.symmetric_eigen();
    let mut cinv = DMatrix::zeros(n, n);
    let mut null = vec![false; n];
    for k in 0..n {
        let l = eig.eigenvalues[k];
        let v = eig.eigenvectors.column(k);
        if l > NULL_EIGENVALUE {
            cinv += (v * v.transpose()) / l;
        } else {
            for i in 0..n {
                if v[i] * v[i] > 1e-2 {
                    null[i] = true;
                }
            }
        }
    }
    let inv = DMatrix::from_fn(n, n, |i, j| cinv[(i, j)] * inv_sqrt[i] * inv_sqrt[j]);
    let var = (0..n)
        .map(|i| {
            if null[i] || d[i] <= 0.0 {
                f64::INFINITY
            } else {
                inv[(i, i)]
            }
        })
        .collect();
    (inv, var)
}

/// Levenberg-Marquardt on the free set from `p` (on the correlation form
/// of the normal equations, so the damping treats every parameter alike).
fn gauss_newton(
    mut p: Params,
    prior: &Params,
    rows: &Rows,
    beta0: [f64; 2],
    free: &[usize],
    scale: &[f64],
) -> (Params, usize) {
    let mut it = 0;
    if free.is_empty() {
        return (p, 0);
    }
    let n = free.len();
    let mut mu = 1e-6;
    for _ in 0..60 {
        it += 1;
        let (j, r, cost) = weighted(&p, rows, beta0, free, scale);
        let rms = group_rms(&residuals(&p, rows, beta0, &[], false).0);
        let w = rms.map(|(_, r)| {
            if r.is_finite() && r > 0.0 {
                1.0 / r
            } else {
                0.0
            }
        });
        let jtj = j.transpose() * &j;
        let g = j.transpose() * r;
        // Unit-diagonal scaling; a zero column stays zero (its step is zero).
        let d: Vec<f64> = (0..n)
            .map(|i| {
                if jtj[(i, i)] > 0.0 {
                    1.0 / jtj[(i, i)].sqrt()
                } else {
                    0.0
                }
            })
            .collect();
        let mut accepted = false;
        let mut dz_max = 0.0;
        // Directions the data determine worse than UNSEEN_SIGMA (relative,
        // in the scaled parameters): the step keeps the parameters there at
        // the prior, so noise does not move them (a truncated solution).
        let eig = jtj.clone().symmetric_eigen();
        let unseen: Vec<DVector<f64>> = (0..n)
            .filter(|&k| eig.eigenvalues[k] * UNSEEN_SIGMA * UNSEEN_SIGMA < 1.0)
            .map(|k| eig.eigenvectors.column(k).into_owned())
            .collect();
        let off_prior = DVector::from_fn(n, |c, _| {
            let i = free[c];
            (get(&p, i) - get(prior, i)) / scale[i]
        });
        for _ in 0..16 {
            let a = DMatrix::from_fn(n, n, |i, k| {
                jtj[(i, k)] * d[i] * d[k] + if i == k { mu } else { 0.0 }
            });
            let rhs = DVector::from_fn(n, |i, _| -g[i] * d[i]);
            let Some(y) = a.cholesky().map(|c| c.solve(&rhs)) else {
                mu *= 10.0;
                continue;
            };
            let mut dz = DVector::from_fn(n, |i, _| y[i] * d[i]);
            for v in &unseen {
                let along = v.dot(&dz) + v.dot(&off_prior);
                dz -= v * along;
            }
            let mut q = p;
            for (c, &i) in free.iter().enumerate() {
                let v = get(&p, i) + dz[c] * scale[i];
                set(&mut q, i, lower_bound(i).map_or(v, |lo| v.max(lo)));
            }
            if q.validate().is_ok() && cost_at(&q, rows, beta0, &w) < cost {
                p = q;
                accepted = true;
                dz_max = dz.amax();
                mu = (mu / 10.0).max(1e-12);
                break;
            }
            mu *= 10.0;
        }
        if !accepted || dz_max < 1e-10 {
            break;
        }
    }
    (p, it)
}

/// Fit the candidates not in `hold`, dropping the unidentifiable ones.
pub fn fit(prior: &Params, rows: &Rows, hold: &[usize], threshold: f64) -> FitResult {
    let scale = scales(prior);
    let beta0 = prior.beta;
    let mut free: Vec<usize> = (0..NAMES.len()).filter(|i| !hold.contains(i)).collect();
    let mut dropped: Vec<(usize, f64)> = Vec::new();
    let mut p = *prior;
    let mut iterations = 0;
    // First the parameters whose effect alone is below the noise: no
    // combination with the others can make them identifiable.
    let (q, it) = gauss_newton(p, prior, rows, beta0, &free, &scale);
    iterations += it;
    p = q;
    {
        let (j, r, _) = weighted(&p, rows, beta0, &free, &scale);
        let dof = (r.len().saturating_sub(free.len())).max(1) as f64;
        let s2 = r.norm_squared() / dof;
        let alone: Vec<f64> = (0..free.len())
            .map(|c| (s2 / j.column(c).norm_squared()).sqrt())
            .collect();
        let mut keep = Vec::new();
        for (c, &i) in free.iter().enumerate() {
            if alone[c] <= NEGLIGIBLE {
                keep.push(i);
            } else {
                dropped.push((i, alone[c]));
                set(&mut p, i, get(prior, i));
            }
        }
        free = keep;
    }
    // Then every remaining parameter is fitted together; the covariance of
    // that joint fit says which of them the data determine on their own.
    let (q, it) = gauss_newton(p, prior, rows, beta0, &free, &scale);
    iterations += it;
    let p = q;
    let rel: Vec<f64> = if free.is_empty() {
        Vec::new()
    } else {
        let (j, r, _) = weighted(&p, rows, beta0, &free, &scale);
        let dof = (r.len().saturating_sub(free.len())).max(1) as f64;
        let s2 = r.norm_squared() / dof;
        let (_, var) = covariance(&(j.transpose() * &j));
        var.iter().map(|v| (s2 * v).sqrt()).collect()
    };
    let rms_prior = group_rms(&residuals(prior, rows, beta0, &[], false).0);
    let rms_fit = group_rms(&residuals(&p, rows, beta0, &[], false).0);
    let fitted = (0..NAMES.len())
        .map(|i| {
            let base = Fitted {
                name: NAMES[i],
                prior: get(prior, i),
                value: get(&p, i),
                sigma: f64::INFINITY,
                identified: false,
                note: String::new(),
            };
            if let Some(c) = free.iter().position(|f| *f == i) {
                let r = rel[c];
                if r <= threshold {
                    Fitted { sigma: r * scale[i], identified: true, note: "identified".into(), ..base }
                } else if r.is_finite() {
                    Fitted {
                        sigma: r * scale[i],
                        note: format!(
                            "not identifiable on its own (relative 1-sigma {r:.2e} > {threshold:.1e}): \
                             the value is the joint fit, which keeps the combinations the data do determine"
                        ),
                        ..base
                    }
                } else {
                    Fitted {
                        note: "not identifiable: only combinations with other parameters show in the data; \
                               the value fits those combinations with the unseen direction at the prior".into(),
                        ..base
                    }
                }
            } else if let Some((_, r)) = dropped.iter().find(|(d, _)| *d == i) {
                Fitted {
                    sigma: r * scale[i],
                    note: format!(
                        "not identifiable: its effect is below the noise (relative 1-sigma alone {r:.2e}); kept at its prior"
                    ),
                    ..base
                }
            } else {
                Fitted {
                    note: "held at its prior (not fitted, by option)".into(),
                    ..base
                }
            }
        })
        .collect();
    FitResult {
        params: p,
        fitted,
        rms_prior,
        rms_fit,
        iterations,
    }
}

//! The validation metrics, as docs/validation.md defines them:
//!
//! - x_Cn: e = |(x, y) estimated - (x, y) true|; mean and max of e.
//! - dA, dB through the motor model: e = predicted - reference, both springs;
//!   mean and max of |e|, against the potentiometer reading (the paper's
//!   comparison) and against the true elongation.
//! - F_Tr: the parts tangent to the sphere, e = |F_t - F_t,ref|; mean of e,
//!   and the "relative" error max e / max |F_t,ref|.
//! - F_Cn: the observable parts of estimate and truth (both projected with
//!   J_Cn (J_Cn^T J_Cn)^-1 J_Cn^T); RMSE of |e| in N and as % of the largest
//!   peak-to-peak range of a component of the true observable force.
use nalgebra::{Vector2, Vector3};
use uhp_dyn::pantograph::f_tr_tangent;
use uhp_dyn::{Estimate, Sample};
use uhp_kin::Params;
use uhp_sim::Truth;

/// Mean and max of a set of errors, with the count of samples that had no
/// finite estimate (reported, never silently dropped).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stat {
    pub mean: f64,
    pub max: f64,
    pub rms: f64,
    pub n: usize,
    pub invalid: usize,
}

impl Stat {
    pub fn of(errors: impl IntoIterator<Item = f64>) -> Stat {
        let (mut s, mut s2, mut m, mut n, mut bad) = (0.0, 0.0, 0.0f64, 0usize, 0usize);
        for e in errors {
            if e.is_finite() {
                s += e;
                s2 += e * e;
                m = m.max(e);
                n += 1;
            } else {
                bad += 1;
            }
        }
        let d = n.max(1) as f64;
        Stat {
            mean: s / d,
            max: m,
            rms: (s2 / d).sqrt(),
            n,
            invalid: bad,
        }
    }
}

/// A relative error: mean e, max e over max |reference|.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Relative {
    pub err: Stat,
    pub ref_max: f64,
}

impl Relative {
    pub fn max_relative(&self) -> f64 {
        self.err.max / self.ref_max
    }
}

/// Every metric of one estimator run on one scenario.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Metrics {
    /// x_Cn (x, y) error (m).
    pub x_cn: Stat,
    /// dA, dB from motor torque vs the potentiometers (m).
    pub d_ab_vs_pot: Stat,
    /// dA, dB from motor torque vs the true elongation (m).
    pub d_ab_vs_true: Stat,
    /// Tangential F_Tr of the SEA model vs the true cable force (N).
    pub f_tr_sea: Relative,
    /// Tangential F_Tr of the pantograph model and the measured F_Cn vs the true cable force (N).
    pub f_tr_pantograph: Relative,
    /// The paper's comparison: the SEA path vs the pantograph path (N).
    pub f_tr_paths: Relative,
    /// Observable F_Cn error (N); `rms` is the RMSE.
    pub f_cn: Stat,
    /// Largest peak-to-peak range of a component of the true observable F_Cn (N).
    pub f_cn_range: f64,
}

impl Metrics {
    pub fn f_cn_rmse_pct(&self) -> f64 {
        100.0 * self.f_cn.rms / self.f_cn_range
    }
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::from(a)
}

/// The true tangential cable force J_Tr (J_Tr^T J_Tr)^-1 J_Tr^T F_Tr.
pub fn true_f_tr_tangent(p: &Params, t: &Truth) -> Vector3<f64> {
    match uhp_kin::pose(p, &Vector2::from(t.q)) {
        Ok(pose) => f_tr_tangent(&pose.j_tr, &v3(t.f_tr)).unwrap_or(Vector3::repeat(f64::NAN)),
        Err(_) => Vector3::repeat(f64::NAN),
    }
}

/// The metrics of `est` against `truth` (aligned, delivered samples only),
/// over samples at t >= `from`.
pub fn compute(
    p: &Params,
    truth: &[Truth],
    samples: &[Sample],
    est: &[Estimate],
    from: f64,
) -> Metrics {
    let idx: Vec<usize> = (0..truth.len()).filter(|&k| truth[k].t >= from).collect();
    let x_cn = Stat::of(idx.iter().map(|&k| {
        let (e, t) = (&est[k], &truth[k]);
        (e.x_cn[0] - t.x_cn[0]).hypot(e.x_cn[1] - t.x_cn[1])
    }));
    let d_err = |reference: &dyn Fn(usize, usize) -> f64| {
        Stat::of(idx.iter().flat_map(|&k| {
            (0..2).map(move |i| (est[k].d_ab_from_torque[i] - reference(k, i)).abs())
        }))
    };
    let d_ab_vs_pot = d_err(&|k, i| samples[k].d_ab[i]);
    let d_ab_vs_true = d_err(&|k, i| truth[k].elongation[i]);
    let ft_true: Vec<Vector3<f64>> = idx
        .iter()
        .map(|&k| true_f_tr_tangent(p, &truth[k]))
        .collect();
    let relative = |a: &dyn Fn(usize) -> Vector3<f64>, r: &dyn Fn(usize, usize) -> Vector3<f64>| {
        let err = Stat::of((0..idx.len()).map(|j| (a(idx[j]) - r(j, idx[j])).norm()));
        let ref_max = (0..idx.len())
            .map(|j| r(j, idx[j]).norm())
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max);
        Relative { err, ref_max }
    };
    let f_tr_sea = relative(&|k| v3(est[k].f_tr_tangent), &|j, _| ft_true[j]);
    let f_tr_pantograph = relative(&|k| v3(est[k].f_tr_tangent_from_f_cn), &|j, _| ft_true[j]);
    let f_tr_paths = relative(&|k| v3(est[k].f_tr_tangent), &|_, k| {
        v3(est[k].f_tr_tangent_from_f_cn)
    });
    let f_cn = Stat::of(
        idx.iter()
            .map(|&k| (v3(est[k].f_cn) - v3(truth[k].f_cn_observable)).norm()),
    );
    let f_cn_range = (0..3)
        .map(|i| {
            let (lo, hi) = idx
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &k| {
                    let v = truth[k].f_cn_observable[i];
                    (lo.min(v), hi.max(v))
                });
            hi - lo
        })
        .fold(0.0, f64::max);
    Metrics {
        x_cn,
        d_ab_vs_pot,
        d_ab_vs_true,
        f_tr_sea,
        f_tr_pantograph,
        f_tr_paths,
        f_cn,
        f_cn_range,
    }
}

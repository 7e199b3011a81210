//! The check on data the fit did not use: the last part of the log is held
//! out, and a candidate parameter set is judged there against the prior by
//! the fit's own equations (residual RMS per group) and by what the
//! estimator makes of those samples (its sensorless contact force against
//! the force sensor, or against zero with the handle free; its two F_Tr
//! paths against each other; its motor-model spring elongations against
//! the potentiometers).

use super::fit::{group_rms, residual_values, GROUPS};
use super::rows::Rows;
use super::IdentError;
use nalgebra::Vector3;
use uhp_dyn::{Estimator, EstimatorConfig, Sample};
use uhp_kin::Params;

/// Seconds at the start of the held-out samples left out of the
/// estimator's figures (its filters start from one sample).
pub const SETTLE_S: f64 = 1.0;

/// Held-out rows needed per residual group.
pub const MIN_ROWS: usize = 20;

/// The samples and rows of the log split at `t_split`: rows within
/// `guard` seconds of it are in neither part (the zero-phase filter
/// reaches across the boundary).
pub struct Split {
    pub t_split: f64,
    pub fit_rows: Rows,
    pub held_rows: Rows,
    /// The held-out samples (t >= t_split), for the estimator.
    pub held_samples: Vec<Sample>,
}

/// Split at the time that leaves `fraction` of the rows' span held out.
pub fn split(
    samples: &[Sample],
    rows: &Rows,
    fraction: f64,
    guard: f64,
) -> Result<Split, IdentError> {
    let times = rows
        .motor
        .iter()
        .map(|r| r.t)
        .chain(rows.pantograph.iter().map(|r| r.t));
    let (t0, t1) = times.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| {
        (a.min(t), b.max(t))
    });
    let t_split = t0 + (1.0 - fraction) * (t1 - t0);
    let part = |before: bool| Rows {
        motor: rows
            .motor
            .iter()
            .filter(|r| (r.t < t_split - guard) == before && (r.t - t_split).abs() >= guard)
            .copied()
            .collect(),
        pantograph: rows
            .pantograph
            .iter()
            .filter(|r| (r.t < t_split - guard) == before && (r.t - t_split).abs() >= guard)
            .copied()
            .collect(),
        stats: rows.stats.clone(),
    };
    let (fit_rows, held_rows) = (part(true), part(false));
    let held_samples: Vec<Sample> = samples.iter().filter(|s| s.t >= t_split).copied().collect();
    let held_seconds = t1 - t_split;
    let per_motor = |j| held_rows.motor.iter().filter(|r| r.j == j).count();
    let counts = [per_motor(0), per_motor(1), held_rows.pantograph.len()];
    if held_seconds < SETTLE_S + 2.0 || counts.iter().any(|n| *n < MIN_ROWS) {
        return Err(IdentError::TooShort {
            seconds: held_seconds,
            needed: SETTLE_S + 2.0,
        });
    }
    Ok(Split {
        t_split,
        fit_rows,
        held_rows,
        held_samples,
    })
}

/// One figure on the held-out data, with the prior and with a candidate.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    pub name: String,
    pub unit: &'static str,
    pub prior: f64,
    pub fit: f64,
}

impl Figure {
    /// Worse with the candidate than with the prior by more than `tolerance`
    /// (relative); a figure that cannot be computed with the candidate is worse.
    pub fn worse(&self, tolerance: f64) -> bool {
        let within = self.fit <= self.prior * (1.0 + tolerance);
        let neither = self.prior.is_nan() && self.fit.is_nan();
        !(within || neither)
    }
}

/// What the estimator makes of the held-out samples with one parameter set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimatorFigures {
    /// Sensorless observable F_Cn against the force sensor's observable
    /// part (or zero, handle free), RMSE (N).
    pub f_cn_rmse: f64,
    /// Tangential F_Tr, SEA model against the pantograph model with the
    /// measured F_Cn, mean (N); NaN without a force sensor.
    pub f_tr_paths_mean: f64,
    /// dA, dB from motor torque (Eqs. 11-12) against the potentiometers,
    /// mean (mm).
    pub d_ab_mean_mm: f64,
}

fn mean_rms(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    (
        v.iter().sum::<f64>() / n,
        (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
    )
}

/// Run the estimator with `p` over `samples` (twice: sensorless, for the
/// contact force, and as logged, for the F_Tr paths).
pub fn estimator_figures(
    p: &Params,
    cfg: &EstimatorConfig,
    samples: &[Sample],
    contact_measured: bool,
) -> Result<EstimatorFigures, IdentError> {
    let make = || {
        let model = uhp_kin::Model::new(*p)
            .map_err(|e| IdentError::Options(format!("estimator for the held-out check: {e}")))?;
        Estimator::new(model, *cfg)
            .map_err(|e| IdentError::Options(format!("estimator for the held-out check: {e}")))
    };
    let Some(t0) = samples.first().map(|s| s.t) else {
        return Err(IdentError::NoSamples);
    };
    let (mut sensorless, mut logged) = (make()?, make()?);
    let (mut f_cn, mut f_tr, mut d_ab) = (vec![], vec![], vec![]);
    for s in samples {
        let blind = Sample { f_cn: None, ..*s };
        let e = sensorless.step(&blind);
        let l = if contact_measured {
            Some(logged.step(s))
        } else {
            None
        };
        if s.t < t0 + SETTLE_S {
            continue;
        }
        let measured = if contact_measured {
            s.f_cn.map(Vector3::from)
        } else {
            Some(Vector3::zeros())
        };
        let n = Vector3::from(e.f_cn_unobservable);
        if let Some(f) = measured {
            let observable = f - n * n.dot(&f);
            let err = (Vector3::from(e.f_cn) - observable).norm();
            if err.is_finite() {
                f_cn.push(err);
            }
        }
        for i in 0..2 {
            let err = (e.d_ab_from_torque[i] - s.d_ab[i]).abs() * 1e3;
            if err.is_finite() {
                d_ab.push(err);
            }
        }
        if let Some(l) = l {
            let err =
                (Vector3::from(l.f_tr_tangent) - Vector3::from(l.f_tr_tangent_from_f_cn)).norm();
            if err.is_finite() {
                f_tr.push(err);
            }
        }
    }
    Ok(EstimatorFigures {
        f_cn_rmse: mean_rms(&f_cn).1,
        f_tr_paths_mean: mean_rms(&f_tr).0,
        d_ab_mean_mm: mean_rms(&d_ab).0,
    })
}

/// Every held-out figure of `candidate` beside the prior's.
pub fn figures(
    prior: &Params,
    prior_est: &EstimatorFigures,
    candidate: &Params,
    candidate_est: &EstimatorFigures,
    held_rows: &Rows,
) -> Vec<Figure> {
    let rp = group_rms(&residual_values(prior, held_rows, prior.beta));
    let rc = group_rms(&residual_values(candidate, held_rows, prior.beta));
    let mut v: Vec<Figure> = (0..4)
        .map(|g| Figure {
            name: format!("residual RMS, {}", GROUPS[g]),
            unit: "N m",
            prior: rp[g].1,
            fit: rc[g].1,
        })
        .collect();
    v.push(Figure {
        name: "estimator: sensorless F_Cn (observable) vs the measured contact force, RMSE".into(),
        unit: "N",
        prior: prior_est.f_cn_rmse,
        fit: candidate_est.f_cn_rmse,
    });
    if prior_est.f_tr_paths_mean.is_finite() {
        v.push(Figure {
            name: "estimator: tangential F_Tr, SEA model vs pantograph model with the measured F_Cn, mean".into(),
            unit: "N",
            prior: prior_est.f_tr_paths_mean,
            fit: candidate_est.f_tr_paths_mean,
        });
    }
    v.push(Figure {
        name: "estimator: dA, dB from motor torque vs the potentiometers, mean".into(),
        unit: "mm",
        prior: prior_est.d_ab_mean_mm,
        fit: candidate_est.d_ab_mean_mm,
    });
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_figure_is_worse_beyond_the_tolerance_or_when_it_cannot_be_computed() {
        let f = |prior, fit| Figure {
            name: String::new(),
            unit: "N",
            prior,
            fit,
        };
        assert!(!f(1.0, 1.04).worse(0.05));
        assert!(!f(1.0, 0.5).worse(0.05));
        assert!(f(1.0, 1.06).worse(0.05));
        assert!(f(1.0, f64::NAN).worse(0.05));
        assert!(!f(f64::NAN, f64::NAN).worse(0.05));
    }
}

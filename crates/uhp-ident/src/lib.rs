//! # uhp-ident: grey-box parameter identification from a recorded session
//!
//! Fit the motor parameters of Eq. 11, the spring stiffnesses and
//! pretensions and the pantograph's masses and mass centres to a log, by
//! weighted nonlinear least squares on the equations of [`rows`], say which
//! of them the data determine ([`fit`]), and write a parameter file the
//! daemon loads plus a measured-vs-predicted figure ([`output`]). The fit
//! uses the first part of the log; the last part is held out and judges it
//! against the prior ([`check`]) before anything is written.
//!
//! Geometry (lengths, drum radii) and the bodies' inertias stay at the
//! prior: they come from CAD and Table 1, and the fit needs the geometry to
//! read the pose from the sensors. See docs/identification.md.

pub mod check;
pub mod fit;
pub mod output;
pub mod rows;
pub mod signals;

use std::path::Path;
use uhp_daemon::assembly::{Assembler, Cycle};
use uhp_daemon::mcap_read::{log_files, LogReader, Logged};
use uhp_dyn::{EstimatorConfig, Sample};
use uhp_kin::Params;

/// Settings of the identification (defaults suit the 1 kHz robot and the
/// excitation of config/ident-excitation.toml).
#[derive(Clone, Debug, PartialEq)]
pub struct IdentOptions {
    /// Zero-phase low-pass of every channel (Hz); rows are decimated to 2x this.
    pub cutoff_hz: f64,
    /// Seconds dropped at both ends of every segment (filter start-up).
    pub edge_s: f64,
    /// Usable seconds needed.
    pub min_seconds: f64,
    /// Motor rows within the filter span of a drum speed below this (rad/s)
    /// are left out: a stuck drum's friction is anywhere in [-F_c, F_c].
    pub min_drum_speed: f64,
    /// Pantograph rows where a spring's n0 + d falls below this fraction of
    /// n0 are left out (near slack).
    pub min_tension_fraction: f64,
    /// A parameter is identified when its relative 1-sigma (to the size of
    /// its prior) is at most this; the default, 2 % / 3, makes 3 sigma <= 2 %.
    pub threshold: f64,
    /// Parameters kept at their prior without being tried (`Params` names).
    pub hold: Vec<String>,
    /// Fraction of the log, at its end, held out of the fit to check it.
    pub holdout: f64,
    /// A held-out figure is worse with the fit when it exceeds the prior's
    /// by more than this (relative). Moves of parameters not identified on
    /// their own are kept only when they improve the held-out contact force
    /// by more than this.
    pub tolerance: f64,
    /// The estimator whose figures on the held-out samples are checked.
    pub estimator: EstimatorConfig,
    /// Write the parameter file even when the check finds it worse than the
    /// prior (with a warning in the file); otherwise writing is refused.
    pub write_if_worse: bool,
}

impl Default for IdentOptions {
    fn default() -> Self {
        Self {
            cutoff_hz: 15.0,
            edge_s: 0.3,
            min_seconds: 10.0,
            min_drum_speed: 0.05,
            min_tension_fraction: 0.2,
            threshold: 0.02 / 3.0,
            // ET's centre is at P_G by construction (paper Sec. 3.2): E3 and
            // ET hang on the same line, so only their sums m c and m c^2 show.
            hold: vec!["c_et".into()],
            holdout: 1.0 / 3.0,
            tolerance: 0.05,
            estimator: EstimatorConfig::default(),
            write_if_worse: false,
        }
    }
}

#[derive(Debug, PartialEq, thiserror::Error)]
pub enum IdentError {
    #[error("the log holds no samples")]
    NoSamples,
    #[error("the log has no usable {0} channel; identification needs it")]
    MissingChannel(&'static str),
    #[error("only {seconds:.1} s of complete, evenly spaced samples; identification needs at least {needed:.1} s")]
    TooShort { seconds: f64, needed: f64 },
    #[error("not enough excitation: {0}")]
    NoExcitation(String),
    #[error("identification options: {0}")]
    Options(String),
    #[error("reading the log: {0}")]
    Log(String),
    #[error("writing {path}: {reason}")]
    Write { path: String, reason: String },
    #[error("not written: on the held-out part of the log the fitted parameters are worse than the prior: {0} (write it anyway with --write-anyway)")]
    WorseThanPrior(String),
}

/// Everything the identification found.
pub struct Identification {
    /// The prior with the identified parameters replaced.
    pub params: Params,
    pub prior: Params,
    pub fitted: Vec<fit::Fitted>,
    /// Per residual group: (rows, RMS at the prior, RMS with the fit).
    pub residuals: Vec<(String, usize, f64, f64)>,
    pub stats: rows::RowStats,
    pub rows: rows::Rows,
    pub iterations: usize,
    /// The check on the held-out part of the log.
    pub held_out: HeldOut,
    /// Write even when `held_out` finds the fit worse (`IdentOptions`).
    pub write_if_worse: bool,
}

/// The held-out check of the written parameters against the prior.
#[derive(Clone, Debug, PartialEq)]
pub struct HeldOut {
    /// Log time (s) where the held-out part starts, and its length.
    pub from_t: f64,
    pub seconds: f64,
    /// Which candidate was kept and why.
    pub chosen: String,
    pub figures: Vec<check::Figure>,
    pub tolerance: f64,
}

impl HeldOut {
    /// The figures worse with the fit than with the prior.
    pub fn worse(&self) -> Vec<&check::Figure> {
        self.figures
            .iter()
            .filter(|f| f.worse(self.tolerance))
            .collect()
    }

    /// One line naming each worse figure, prior -> fit.
    pub fn worse_summary(&self) -> String {
        self.worse()
            .iter()
            .map(|f| format!("{} {:.4} -> {:.4} {}", f.name, f.prior, f.fit, f.unit))
            .collect::<Vec<_>>()
            .join("; ")
    }
}

impl Identification {
    pub fn get(&self, name: &str) -> Option<&fit::Fitted> {
        self.fitted.iter().find(|f| f.name == name)
    }
}

/// Fit the model to the samples, starting from (and falling back to) `prior`.
pub fn identify(
    samples: &[Sample],
    prior: &Params,
    o: &IdentOptions,
) -> Result<Identification, IdentError> {
    prior
        .validate()
        .map_err(|e| IdentError::Options(format!("prior parameters: {e}")))?;
    let valid = o.cutoff_hz.is_finite()
        && o.cutoff_hz > 0.0
        && o.threshold.is_finite()
        && o.threshold > 0.0
        && o.edge_s.is_finite()
        && o.edge_s >= 0.0
        && o.min_seconds.is_finite()
        && o.min_seconds > 0.0
        && o.min_drum_speed.is_finite()
        && o.min_drum_speed >= 0.0
        && o.min_tension_fraction.is_finite()
        && (0.0..1.0).contains(&o.min_tension_fraction)
        && (0.1..=0.5).contains(&o.holdout)
        && o.tolerance.is_finite()
        && (0.0..1.0).contains(&o.tolerance);
    if !valid {
        return Err(IdentError::Options(
            "cutoff, threshold and min_seconds must be positive, edge and speed >= 0, tension fraction in [0, 1), holdout in [0.1, 0.5], tolerance in [0, 1)".into(),
        ));
    }
    let mut hold = Vec::new();
    for h in &o.hold {
        hold.push(fit::index_of(h).ok_or_else(|| {
            IdentError::Options(format!(
                "hold: `{h}` is not a fitted parameter (one of {})",
                fit::NAMES.join(", ")
            ))
        })?);
    }
    let rows = rows::build(samples, prior, o)?;
    let s = &rows.stats;
    for j in 0..2 {
        if s.max_drum_stroke[j] < 0.02 {
            return Err(IdentError::NoExcitation(format!(
                "drum {} moved only {:.4} rad; run an excitation (config/ident-excitation.toml)",
                j + 1,
                s.max_drum_stroke[j]
            )));
        }
    }
    let per_motor = |j| rows.motor.iter().filter(|r| r.j == j).count();
    if per_motor(0) < 50 || per_motor(1) < 50 || rows.pantograph.len() < 50 {
        return Err(IdentError::NoExcitation(format!(
            "too few usable rows (motor 1: {}, motor 2: {}, pantograph: {}): the drums stood still or the cables went slack",
            per_motor(0),
            per_motor(1),
            rows.pantograph.len()
        )));
    }
    let split = check::split(samples, &rows, o.holdout, o.edge_s)?;
    let joint = fit::fit(prior, &split.fit_rows, &hold, o.threshold);
    if !joint.fitted.iter().any(|f| f.identified) {
        return Err(IdentError::NoExcitation(
            "no parameter is identifiable from this log".into(),
        ));
    }
    valid_fit(&joint)?;
    let (r, chosen, est) = choose(prior, joint, &split, &hold, o)?;
    valid_fit(&r)?;
    let contact = rows.stats.contact_force_measured;
    let est_prior = check::estimator_figures(prior, &o.estimator, &split.held_samples, contact)?;
    let held_out = HeldOut {
        from_t: split.t_split,
        seconds: split.held_samples.last().map_or(0.0, |s| s.t) - split.t_split,
        chosen,
        figures: check::figures(prior, &est_prior, &r.params, &est, &split.held_rows),
        tolerance: o.tolerance,
    };
    let residuals = (0..4)
        .map(|g| {
            (
                fit::GROUPS[g].to_string(),
                r.rms_fit[g].0,
                r.rms_prior[g].1,
                r.rms_fit[g].1,
            )
        })
        .collect();
    Ok(Identification {
        params: r.params,
        prior: *prior,
        fitted: r.fitted,
        residuals,
        stats: rows.stats.clone(),
        rows,
        iterations: r.iterations,
        held_out,
        write_if_worse: o.write_if_worse,
    })
}

fn valid_fit(r: &fit::FitResult) -> Result<(), IdentError> {
    let finite = r
        .fitted
        .iter()
        .all(|f| f.value.is_finite() && !f.sigma.is_nan());
    if !finite || r.params.validate().is_err() {
        return Err(IdentError::NoExcitation(
            "the fit did not converge to a valid parameter set".into(),
        ));
    }
    Ok(())
}

/// The joint fit moves parameters the data do not determine on their own
/// (only through combinations, which an effect the model lacks can bias):
/// fit again with those at the prior, and keep the joint fit only when it
/// estimates the held-out contact force better by more than the tolerance.
fn choose(
    prior: &Params,
    joint: fit::FitResult,
    split: &check::Split,
    hold: &[usize],
    o: &IdentOptions,
) -> Result<(fit::FitResult, String, check::EstimatorFigures), IdentError> {
    let contact = split.fit_rows.stats.contact_force_measured;
    let est = |p: &Params| check::estimator_figures(p, &o.estimator, &split.held_samples, contact);
    let e_joint = est(&joint.params)?;
    let weak: Vec<usize> = (0..fit::NAMES.len())
        .filter(|&i| {
            let f = &joint.fitted[i];
            !f.identified && f.sigma.is_finite() && f.value != f.prior
        })
        .collect();
    if weak.is_empty() {
        return Ok((
            joint,
            "the fit (every moved parameter identified or in a combination the data determine)"
                .into(),
            e_joint,
        ));
    }
    let names = weak
        .iter()
        .map(|&i| fit::NAMES[i])
        .collect::<Vec<_>>()
        .join(", ");
    let mut held = hold.to_vec();
    held.extend(&weak);
    let mut strict = fit::fit(prior, &split.fit_rows, &held, o.threshold);
    let e_strict = est(&strict.params)?;
    let (a, b) = (e_joint.f_cn_rmse, e_strict.f_cn_rmse);
    if a.is_finite() && (!b.is_finite() || a < (1.0 - o.tolerance) * b) {
        let mut joint = joint;
        for &i in &weak {
            joint.fitted[i].note += &format!(
                "; kept: the held-out contact force is estimated better with it ({a:.3} N RMSE) than with it at the prior ({b:.3} N)"
            );
        }
        return Ok((
            joint,
            format!("the joint fit, {names} moved with the combinations (held-out F_Cn RMSE {a:.3} N, {b:.3} N with them at the prior)"),
            e_joint,
        ));
    }
    for &i in &weak {
        let j = &joint.fitted[i];
        strict.fitted[i] = fit::Fitted {
            value: j.prior,
            note: format!(
                "not identifiable on its own (relative 1-sigma {:.2e} > {:.1e}): kept at its prior; \
                 the joint fit's {:.6e} did not estimate the held-out contact force better ({a:.3} N RMSE, {b:.3} N at the prior)",
                j.sigma / j.prior.abs().max(f64::MIN_POSITIVE),
                o.threshold,
                j.value
            ),
            ..j.clone()
        };
    }
    Ok((
        strict,
        format!("the fit with {names} at the prior (held-out F_Cn RMSE {b:.3} N; {a:.3} N with them moved)"),
        e_strict,
    ))
}

/// The samples of a daemon MCAP log (file or directory), decoded from its
/// raw CAN frames by a configuration's DBC, mapping and cycle assembly
/// (`Pipeline::assembler`), exactly as a replay would.
pub fn samples_from_log(path: &Path, mut asm: Assembler) -> Result<Vec<Sample>, IdentError> {
    let files = log_files(path).map_err(|e| IdentError::Log(format!("{}: {e}", path.display())))?;
    if files.is_empty() {
        return Err(IdentError::Log(format!(
            "{}: no .mcap files",
            path.display()
        )));
    }
    let mut out = Vec::new();
    let mut frames = 0u64;
    for f in &files {
        let reader =
            LogReader::open(f).map_err(|e| IdentError::Log(format!("{}: {e}", f.display())))?;
        for rec in reader {
            match rec {
                Ok(Logged::Frame(fr)) => {
                    frames += 1;
                    asm.on_frame(&fr, &mut |c: &Cycle| out.push(c.sample));
                }
                Ok(_) => {}
                // A damaged chunk or a cut tail: skipped (like a replay).
                Err(_) => {}
            }
        }
    }
    asm.finish(&mut |c: &Cycle| out.push(c.sample));
    if frames == 0 {
        return Err(IdentError::Log(format!(
            "{}: no CAN frames in the log (the identification needs the raw /uhp/can channel)",
            path.display()
        )));
    }
    Ok(out)
}

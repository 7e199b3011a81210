//! The parameter file the daemon loads (`params_file = "..."` in its
//! configuration): `[params]`, what the estimator uses, and, when written by
//! identification (the `uhp-ident` crate), an `[identification]` table with
//! what the values are based on: the fitted values, their 1-sigma,
//! identifiability, the residuals and the check on held-out data.
use serde::{Deserialize, Serialize};
use uhp_kin::Params;

/// One parameter's outcome, as written to the file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParameterRecord {
    pub name: String,
    pub prior: f64,
    pub value: f64,
    /// 1-sigma; for one not identified, what it would have been (inf: none).
    pub sigma: f64,
    pub identified: bool,
    pub note: String,
}

/// One residual group.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResidualRecord {
    pub group: String,
    pub rows: usize,
    pub rms_prior: f64,
    pub rms_fit: f64,
}

/// One figure of the held-out check.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FigureRecord {
    pub name: String,
    pub unit: String,
    pub prior: f64,
    pub fit: f64,
    pub worse: bool,
}

/// The `[identification.held_out]` table: the check on data the fit did not use.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeldOutRecord {
    /// Log time (s) where the held-out part starts, and its length (s).
    pub from_t: f64,
    pub seconds: f64,
    pub chosen: String,
    pub tolerance: f64,
    /// "no worse than the prior" or "WORSE than the prior: ...".
    pub verdict: String,
    pub figure: Vec<FigureRecord>,
}

/// The `[identification]` table: how the parameters were obtained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IdentificationRecord {
    pub log: String,
    pub samples: usize,
    pub seconds: f64,
    pub contact_force_measured: bool,
    pub max_tilt_deg: f64,
    pub parameter: Vec<ParameterRecord>,
    pub residual: Vec<ResidualRecord>,
    /// Absent in files written before the check existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub held_out: Option<HeldOutRecord>,
}

/// A parameter file: `[params]` (what the daemon uses) and, when written
/// by identification, `[identification]` (what it is based on).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamsFile {
    pub params: Params,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identification: Option<IdentificationRecord>,
}

//! The model value the algorithms take: a parameter set that passed
//! [`Params::validate`], with the constants derived from it computed once
//! (docs/model.md Sec. 2).
//!
//! A `Model` exists only for valid parameters, so the estimator, the
//! contact-force model and the simulator do not check them again, and the
//! hot paths read the workspace edge instead of taking an asin or a square
//! root on every sample.

use core::ops::Deref;

use crate::params::{ParamError, Params};

/// Validated parameters plus their derived constants. Field reads go
/// through `Deref` to [`Params`]; the parameters cannot be changed in place
/// (build a new `Model` from changed `Params`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Model {
    params: Params,
    /// [`Params::max_tilt`].
    max_tilt: f64,
    /// [`Params::max_z_tr`].
    max_z_tr: f64,
    /// `max_tilt - near_singular_margin`: above it the near-singular flag is raised.
    near_singular_tilt: f64,
}

impl Model {
    /// Validate `params` and compute the derived constants.
    pub fn new(params: Params) -> Result<Self, ParamError> {
        params.validate()?;
        let max_tilt = params.max_tilt();
        Ok(Self {
            params,
            max_tilt,
            max_z_tr: params.max_z_tr(),
            near_singular_tilt: max_tilt - params.near_singular_margin,
        })
    }

    /// The parameters the model was built from.
    #[inline]
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The largest tilt of the actuated bar (rad), [`Params::max_tilt`].
    #[inline]
    pub fn max_tilt(&self) -> f64 {
        self.max_tilt
    }

    /// The workspace edge as the height of P_Tr (m), [`Params::max_z_tr`].
    #[inline]
    pub fn max_z_tr(&self) -> f64 {
        self.max_z_tr
    }

    /// The tilt above which the near-singular flag is raised (rad):
    /// `max_tilt - near_singular_margin`.
    #[inline]
    pub fn near_singular_tilt(&self) -> f64 {
        self.near_singular_tilt
    }
}

impl Default for Model {
    /// Table 1 ([`Params::TABLE1`]), which is valid.
    fn default() -> Self {
        match Self::new(Params::TABLE1) {
            Ok(m) => m,
            Err(_) => unreachable!("Params::TABLE1 passes Params::validate"),
        }
    }
}

impl Deref for Model {
    type Target = Params;
    #[inline]
    fn deref(&self) -> &Params {
        &self.params
    }
}

impl TryFrom<Params> for Model {
    type Error = ParamError;
    fn try_from(params: Params) -> Result<Self, ParamError> {
        Self::new(params)
    }
}

impl From<Model> for Params {
    fn from(m: Model) -> Params {
        m.params
    }
}

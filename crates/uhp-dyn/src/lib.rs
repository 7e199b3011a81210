//! # uhp-dyn: dynamics and estimator of the UHP (wrist mode)
//!
//! `#![no_std]`, no `alloc`. Builds on `uhp-kin`:
//! - [`sea`]: cable tensions with pretension and slack, F_Tr (Eq. 10), spring
//!   torques (corrected Eq. 12), the motor model (Eq. 11) both ways and the
//!   paper's test-2 virtual sensor;
//! - [`pantograph`]: M, c, g in q = (alpha, beta), inverse and forward
//!   dynamics, the generalized contact force and the minimum-norm F_Cn;
//! - [`contact`]: the stateless core of one estimate (pose, F_Tr, M, c, g,
//!   tau_c, F_Cn) as one call, for batches;
//! - [`observer`]: the generalized-momentum observer;
//! - [`estimator`]: the streaming, fixed-size estimator;
//! - [`monitor`]: the stuck-sensor test it runs on every sample;
//! - [`regressor`]: the motor and pantograph dynamics as regressor rows,
//!   linear in the parameters, for identification;
//! - [`biquad`]: a 2nd-order low-pass section for offline filtering.
//!
//! The simulated robot is the `uhp-sim` crate: a controller never runs it.
#![no_std]
#![forbid(unsafe_code)]
// The negated comparisons (`!(x > y)`) reject NaN on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod biquad;
pub mod contact;
pub mod disturbance;
pub mod drift;
pub mod estimator;
pub mod filter;
pub mod force_bank;
pub mod monitor;
pub mod observer;
pub mod pantograph;
pub mod record;
pub mod regressor;
pub mod sea;
pub mod types;

/// A xorshift uniform number in [lo, hi), for the unit tests' inputs.
#[cfg(test)]
fn test_uniform(s: &mut u64, lo: f64, hi: f64) -> f64 {
    *s ^= *s << 13;
    *s ^= *s >> 7;
    *s ^= *s << 17;
    lo + (hi - lo) * (*s >> 11) as f64 / (1u64 << 53) as f64
}

pub use contact::{ContactForceEstimate, ContactForceInput, ContactForceModel, LANES};
pub use estimator::{Estimator, EstimatorConfig, EstimatorError, MotionFilter, PoseSource};
pub use observer::MomentumObserver;
pub use pantograph::{
    contact_force_min_norm, coriolis, coriolis_matrix, dynamics_terms, dynamics_terms_for,
    f_cn_observable, f_tr_tangent, f_tr_tangent_from_contact, forward_dynamics, gravity,
    inverse_dynamics, kinetic_energy, mass_matrix, mass_matrix_derivative, potential_energy,
    DynTerms,
};
pub use sea::{
    elongation_from_motor_torque, motor_torque, spring_torque_from_motor, spring_torques, tensions,
    transmission_force, transmission_force_from_directions,
};
pub use types::{Estimate, Flags, InclinometerKind, Sample, FLAG_NAMES};
pub use uhp_kin;

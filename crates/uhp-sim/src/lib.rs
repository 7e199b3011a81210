//! # uhp-sim: the simulated robot
//!
//! A deterministic simulator of the whole UHP in wrist mode (docs/model.md
//! Sec. 9): the motors under their position controller, the four cables with
//! pretension and slack, the pantograph's dynamics from `uhp-dyn`, a patient
//! ([`sim::HumanConfig`] and the force models of [`patient`]) and the sensors
//! with quantisation and seeded noise ([`rng`]).
//!
//! It runs on a researcher's laptop, in the daemon's built-in simulated robot
//! and in the tests; a controller never runs it, which is why it is not part
//! of the model crates. `#![no_std]`, no `alloc`, like them.
#![no_std]
#![forbid(unsafe_code)]
// The negated comparisons (`!(x > y)`) reject NaN on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod patient;
pub mod rng;
pub mod sim;

pub use patient::{ForceKind, PatientForce};
pub use sim::{HumanConfig, SimConfig, SimError, SimStep, Simulator, Truth};

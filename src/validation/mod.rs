//! The paper's validation on the simulated robot, every estimator
//! variant side by side, metrics (docs/validation.md), report and figures.
//!
//! Shared by the `uhp-validate` binary and the regression test
//! `tests/validation.rs` (both include this directory by path).
pub mod baseline;
pub mod butterworth;
pub mod figures;
pub mod metrics;
pub mod plot;
pub mod report;
pub mod run;
pub mod scenario;
pub mod sensor;
pub mod targets;

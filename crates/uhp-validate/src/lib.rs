//! # uhp-validate: the paper's validation on the simulated robot
//!
//! Every estimator variant side by side on the six scenarios, the metrics of
//! docs/validation.md, the virtual force sensor's characterization, the
//! report and its figures. The `uhp-validate` binary writes
//! docs/validation.md; the regression tests (tests/validation.rs,
//! tests/identification.rs) use the same library.
pub mod baseline;
pub mod classes;
pub mod figures;
pub mod floors;
pub mod metrics;
pub mod report;
pub mod run;
pub mod scenario;
pub mod sensor;
pub mod targets;

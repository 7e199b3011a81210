//! Umbrella crate of the uhp workspace: re-exports the model crates so that the
//! integration tests in `tests/` and the benchmarks in `benches/` see one API.
#![no_std]
pub use uhp_dyn as dyn_;
pub use uhp_kin as kin;

/// The README's Rust example, compiled and run by `cargo test --doc`.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeExample;

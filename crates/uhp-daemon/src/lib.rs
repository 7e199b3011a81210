//! # uhp-daemon: CAN in, estimates out over iceoryx2, everything logged to MCAP
//!
//! Small modules behind narrow seams:
//! - [`config`]: the one TOML file ([`bridge_config`]: its `[bridge]` table);
//! - [`frame`], [`source`]: the [`source::CanSource`] trait and its SocketCAN,
//!   candump, MCAP-replay and simulated-robot implementations;
//! - [`dbc`], [`mapping`]: decoding by the DBC, signals to estimator inputs;
//! - [`assembly`]: frames to cycles to `uhp_dyn::Sample`s;
//! - [`payload`], [`publish`], [`pooled_ipc`]: the `#[repr(C)]` message and
//!   iceoryx2 (the `ipc` service without a heap allocation per publish);
//!   [`ipc_root`]: the daemon's private iceoryx2 root; [`losses`]: the
//!   subscribers' losses, reported back to the daemon;
//! - the MCAP log: [`cdr`] and [`mcap_schema`] (the record layouts),
//!   [`mcap_writer`] (the writer thread and rotation), [`mcap_read`] (reading
//!   logs back with chunk CRCs checked, damage skipped, and recovery);
//! - [`daemon`]: the estimation loop that ties them together;
//! - [`system`]: real-time scheduling, locked memory, CPU affinity;
//! - [`params_file`]: the parameter file the configuration may name;
//! - [`example`]: the example configuration, built in.
//!
//! [`publish`] and [`daemon`] need the `publish` feature (iceoryx2, default).

// The negated comparisons (`!(x > y)`) reject NaN on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod assembly;
pub mod bridge_config;
pub mod cdr;
pub mod config;
#[cfg(feature = "publish")]
pub mod daemon;
pub mod dbc;
pub mod diag;
pub mod example;
pub mod frame;
#[cfg(feature = "publish")]
pub mod ipc_root;
#[cfg(feature = "publish")]
pub mod losses;
pub mod mapping;
pub mod mcap_read;
pub mod mcap_schema;
pub mod mcap_writer;
pub mod notify;
pub mod params_file;
pub mod payload;
#[cfg(feature = "publish")]
pub mod pooled_ipc;
#[cfg(feature = "publish")]
pub mod publish;
pub mod source;
pub mod stream;
pub mod system;

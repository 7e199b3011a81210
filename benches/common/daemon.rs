//! The daemon's pieces set up as `uhp-daemon run` sets them up, for the
//! pipeline benchmarks: a configuration in a scratch directory, the
//! simulated robot's frames, the publisher and the MCAP logger.
#![allow(dead_code)]
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use uhp_daemon::config::Config;
use uhp_daemon::daemon::{CycleOutputs, Pipeline};
use uhp_daemon::frame::CanFrame;
use uhp_daemon::mcap_writer::{LogOptions, McapLogger};
use uhp_daemon::publish::{EstimatePublisher, Qos};
use uhp_daemon::source::{realtime_ns, FrameFeed};
use uhp_dyn::estimator::Estimator;

pub const QOS: Qos = Qos {
    subscriber_buffer: 1024,
    max_subscribers: 4,
};

pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("uhp-bench-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// A service name no other process uses (the machine's iceoryx2 namespace is shared).
pub fn service(tag: &str) -> String {
    format!(
        "uhp-bench/{tag}/{}-{}",
        std::process::id(),
        realtime_ns() % 1_000_000_000
    )
}

fn dbc() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("config/uhp.dbc")
}

/// The default configuration with `source` as the [source] body.
pub fn pipeline(dir: &Path, service: &str, source: &str) -> Pipeline {
    pipeline_with(dir, service, source, "")
}

/// The same, with `extra` sections appended (e.g. `[system]`).
pub fn pipeline_with(dir: &Path, service: &str, source: &str, extra: &str) -> Pipeline {
    let text = format!(
        "[source]\n{source}\n\n[bus]\ndbc = \"{}\"\n\n[outputs]\nservice = \"{service}\"\nmcap_dir = \"{}\"\nstatus_ms = 0\nsubscriber_buffer = {}\nmax_subscribers = {}\n\n{extra}",
        dbc().display(),
        dir.join("logs").display(),
        QOS.subscriber_buffer,
        QOS.max_subscribers,
    );
    let path = dir.join("uhp.toml");
    std::fs::write(&path, &text).expect("config");
    Pipeline::new(Config::load(&path).expect("config loads")).expect("pipeline")
}

/// The simulated robot's frames for `cycles` cycles (SYNC + the TPDOs each).
pub fn sim_frames(p: &Pipeline, cycles: usize) -> Vec<CanFrame> {
    let c = &p.config;
    let mut feed = p.sim_feed().expect("sim feed");
    let per = p.mapping.expected.count_ones() as usize + usize::from(c.bus.sync);
    (0..cycles * per)
        .map(|_| feed.next_frame().expect("endless").expect("a frame"))
        .collect()
}

/// The MCAP logger with the configured options, at lower priority as for a
/// live source (what the daemon's `run` starts).
pub fn logger(p: &Pipeline) -> McapLogger {
    McapLogger::start(LogOptions::of(&p.config.outputs, BTreeMap::new())).expect("logger")
}

/// The daemon's own per-frame and per-cycle path ([`CycleOutputs`]), live
/// mode (a full log queue drops); `logger` None measures it without MCAP.
pub fn outputs<'a>(
    p: &Pipeline,
    publisher: &'a EstimatePublisher,
    logger: Option<&'a McapLogger>,
) -> CycleOutputs<'a> {
    let estimator = Estimator::new(
        uhp_kin::Model::new(p.config.params).unwrap(),
        p.config.estimator,
    )
    .unwrap();
    CycleOutputs::new(estimator, publisher, logger, logger.is_some(), false)
}

/// Shift a ring of frames forward in time by `laps` ring lengths, so that
/// the frame clock keeps increasing when a benchmark goes round the ring.
pub fn lapped(f: &CanFrame, laps: u64, ring_ns: u64) -> CanFrame {
    let mut g = *f;
    g.t_ns += laps * ring_ns;
    g
}

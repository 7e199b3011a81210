//! The daemon's pieces set up as `uhp-daemon run` sets them up, for the
//! pipeline benchmarks: a configuration in a scratch directory, the
//! simulated robot's frames, the publisher and the MCAP logger.
#![allow(dead_code)]
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;
use uhp_daemon::assembly::Cycle;
use uhp_daemon::config::Config;
use uhp_daemon::daemon::Pipeline;
use uhp_daemon::frame::CanFrame;
use uhp_daemon::mcap_log::{LogOptions, LogRecord, McapLogger};
use uhp_daemon::payload::EstimateMessage;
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

/// The MCAP logger with the configured options (the daemon's `run` does the same).
pub fn logger(p: &Pipeline) -> McapLogger {
    let o = &p.config.outputs;
    McapLogger::start(LogOptions {
        dir: o.mcap_dir.clone(),
        prefix: o.mcap_prefix.clone(),
        compression: o.compression == uhp_daemon::config::Compression::Zstd,
        chunk_bytes: o.chunk_bytes,
        rotate_bytes: o.rotate_mib << 20,
        rotate_after: Duration::from_secs(o.rotate_s),
        flush_every: Duration::from_millis(o.flush_ms),
        fsync: o.fsync,
        queue: o.log_queue,
        yield_to_loop: true,
        metadata: BTreeMap::new(),
    })
    .expect("logger")
}

/// What the daemon does with a closed cycle (daemon.rs `Outputs::on_cycle`):
/// estimate, publish over iceoryx2, queue the estimate to the MCAP writer.
pub struct Sink<'a> {
    pub estimator: Estimator,
    pub publisher: &'a EstimatePublisher,
    pub logger: &'a McapLogger,
    pub block: bool,
    /// Queue records to the MCAP writer (false: to measure the rest alone).
    pub log: bool,
    pub dropped: u64,
    pub published: u64,
}

impl Sink<'_> {
    pub fn on_cycle(&mut self, c: &Cycle) {
        let mut est = self.estimator.step(&c.sample);
        est.flags |= c.input_flags.0;
        let mut msg = EstimateMessage::new(c, est, realtime_ns());
        msg.header.t_publish_ns = realtime_ns();
        if self.publisher.publish(&msg).is_ok() {
            self.published += 1;
        }
        if self.log
            && !self.logger.log(
                LogRecord::Estimate {
                    msg,
                    closed_ns: c.t_last_ns,
                },
                self.block,
            )
        {
            self.dropped += 1;
        }
    }

    pub fn log_frame(&mut self, f: &CanFrame) {
        if self.log && !self.logger.log(LogRecord::Frame(*f), self.block) {
            self.dropped += 1;
        }
    }
}

/// Shift a ring of frames forward in time by `laps` ring lengths, so that
/// the frame clock keeps increasing when a benchmark goes round the ring.
pub fn lapped(f: &CanFrame, laps: u64, ring_ns: u64) -> CanFrame {
    let mut g = *f;
    g.t_ns += laps * ring_ns;
    g
}

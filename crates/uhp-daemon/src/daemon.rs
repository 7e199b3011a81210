//! The estimation loop: source -> assembler -> estimator -> iceoryx2, with
//! every frame, estimate and diagnostics record queued to the MCAP writer
//! thread. Everything is set up before READY; in steady state a cycle makes
//! no heap allocation and no string formatting (those happen once a second,
//! for the status line, or on errors).

use crate::assembly::{Assembler, AssemblyError, Cycle};
use crate::config::{Config, ConfigError, SourceKind};
use crate::dbc::{Dbc, DbcError};
use crate::diag::{cycle_flags as cf, Counters, Diagnostics};
use crate::frame::CanFrame;
use crate::ipc_root::Iceoryx2Root;
use crate::losses::LossCounter;
use crate::mapping::{Mapping, MappingError};
use crate::mcap_writer::{LogError, LogOptions, LogRecord, LogSummary, McapLogger};
use crate::notify::Notifier;
use crate::payload::EstimateMessage;
use crate::publish::{DiagnosticsPublisher, EstimatePublisher, PublishError, Qos};
use crate::source::candump::CandumpFeed;
use crate::source::mcap_replay::McapFeed;
use crate::source::sim::SimFeed;
use crate::source::socketcan::SocketCanSource;
use crate::source::{realtime_ns, CanSource, Paced, SourceError, SourceEvent};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use uhp_dyn::estimator::{Estimator, EstimatorError};
use uhp_dyn::Flags;

#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error("{0}")]
    Config(#[from] ConfigError),
    #[error("{0}")]
    Dbc(#[from] DbcError),
    #[error("{0}")]
    Mapping(#[from] MappingError),
    #[error("{0}")]
    Assembly(#[from] AssemblyError),
    #[error("{0}")]
    Source(#[from] SourceError),
    #[error("estimator: {0}")]
    Estimator(#[from] EstimatorError),
    #[error("{0}")]
    Publish(#[from] PublishError),
    #[error("{0}")]
    Log(#[from] LogError),
    #[error("{0}")]
    Realtime(#[from] crate::system::SystemError),
    #[error("system: {0}")]
    System(String),
    /// A replay in which not one CAN frame could be read (a file in another
    /// format); no log is kept.
    #[error(
        "{input}: no CAN frame could be read ({malformed} malformed item(s){first}){expected}"
    )]
    NoFrames {
        input: String,
        malformed: u64,
        /// `; the first, at path:line: why`, when there was one.
        first: String,
        /// `; expected ...`, when the source knows its format.
        expected: String,
    },
}

/// The decoding side of a configuration, built once.
pub struct Pipeline {
    pub config: Config,
    pub dbc: Dbc,
    pub mapping: Mapping,
}

impl Pipeline {
    pub fn new(config: Config) -> Result<Pipeline, DaemonError> {
        let dbc =
            Dbc::load(&config.dbc_path()).map_err(|e| config.error_at("bus.dbc", e.to_string()))?;
        Pipeline::with_dbc(config, dbc)
    }

    /// With a DBC already read (e.g. the one stored in a log).
    pub fn with_dbc(config: Config, dbc: Dbc) -> Result<Pipeline, DaemonError> {
        let mapping = Mapping::resolve(&config.mapping, &dbc).map_err(|e| {
            config.error_at(&e.key, format!("`{}` is not a signal of the DBC", e.signal))
        })?;
        // Fail on a bad SYNC signal now rather than at run time.
        Assembler::new(dbc.clone(), mapping.clone(), &config.bus)
            .map_err(|e| config.error_at("bus.sync_counter", e.to_string()))?;
        // What `run` would refuse, refused here (so `check-config` does too).
        crate::system::check(&config.system)
            .map_err(|e| config.error_at("system.cpus", e.to_string()))?;
        let p = Pipeline {
            config,
            dbc,
            mapping,
        };
        if p.config.source.kind == SourceKind::Sim {
            p.check_sim()?;
        }
        Ok(p)
    }

    /// What `run` checks of its surroundings before it starts, leaving
    /// nothing behind (`check-config` and the `run` command call it; the
    /// offline users of a configuration, who only decode, do not): the
    /// estimator, `robot_id`, the iceoryx2 root (`ipc_root::check_root`)
    /// and a replay source's file. The log directory is not among them: a
    /// log that cannot be written does not stop a start (see `run`).
    pub fn check_run(&self) -> Result<(), DaemonError> {
        let c = &self.config;
        Estimator::new(c.model()?, c.estimator)
            .map_err(|e| c.error_at("estimator", e.to_string()))?;
        robot_id(c)?;
        let root = Iceoryx2Root::from_setting(c.outputs.iceoryx2_root.as_deref());
        crate::ipc_root::check_root(&root)
            .map_err(|e| c.error_at("outputs.iceoryx2_root", e.to_string()))?;
        if let (SourceKind::Candump | SourceKind::Mcap, Some(path)) =
            (c.source.kind, c.source_path())
        {
            std::fs::metadata(&path)
                .map_err(|e| c.error_at("source.path", format!("{}: {e}", path.display())))?;
        }
        Ok(())
    }

    /// The simulated robot's settings, located in the file.
    fn check_sim(&self) -> Result<(), DaemonError> {
        let c = &self.config;
        if let Err(e) = uhp_sim::sim::Simulator::new(c.model()?, c.sim) {
            let key = match &e {
                uhp_sim::sim::SimError::Config(k) => {
                    format!("sim.{}", k.split(':').next().unwrap_or(k).trim())
                }
                uhp_sim::sim::SimError::Kinematics(_) => "sim.initial_q".into(),
            };
            return Err(c.error_at(&key, e.to_string()).into());
        }
        self.sim_feed()
            .map_err(|e| c.error_at("sim.sample_period", e.to_string()))?;
        Ok(())
    }

    pub fn assembler(&self) -> Assembler {
        Assembler::new(self.dbc.clone(), self.mapping.clone(), &self.config.bus)
            .expect("checked in Pipeline::new")
    }

    /// The simulated robot of this configuration, frames unpaced.
    pub fn sim_feed(&self) -> Result<SimFeed, SourceError> {
        self.sim_feed_with(self.config.params)
    }

    /// The same with other true parameters than the estimator's (a mismatch).
    pub fn sim_feed_with(&self, true_params: uhp_kin::Params) -> Result<SimFeed, SourceError> {
        let c = &self.config;
        SimFeed::new(
            true_params,
            c.sim,
            self.dbc.clone(),
            self.mapping.clone(),
            &c.bus,
            c.source.bitrate,
        )
    }

    /// Open the configured source.
    pub fn open_source(&self) -> Result<Box<dyn CanSource>, DaemonError> {
        let c = &self.config;
        let pacing = c.source.pacing;
        let path = c.source_path();
        Ok(match c.source.kind {
            SourceKind::Sim => Box::new(Paced::new(self.sim_feed()?, pacing)),
            SourceKind::Socketcan => Box::new(SocketCanSource::open(
                &c.source.interface,
                c.source.rx_buffer_bytes,
            )?),
            SourceKind::Candump => Box::new(Paced::new(
                CandumpFeed::open(path.as_deref().expect("validated"))?,
                pacing,
            )),
            SourceKind::Mcap => Box::new(Paced::new(
                McapFeed::open(path.as_deref().expect("validated"))?,
                pacing,
            )),
        })
    }

    /// Run the configured source for `duration` of frame time without the
    /// status line: a recording, e.g. of an excitation.
    pub fn run_for(&self, duration: Duration) -> Result<RunSummary, DaemonError> {
        let mut opts = RunOptions::new();
        opts.status = false;
        opts.duration = Some(duration);
        run(self, self.open_source()?, opts)
    }
}

/// How a run is bounded and reported.
pub struct RunOptions {
    /// Stop after this much time on the frame clock.
    pub duration: Option<Duration>,
    /// Set by SIGTERM/SIGINT (or a test) to stop cleanly.
    pub stop: Arc<AtomicBool>,
    /// Set by SIGHUP: finish the MCAP file and go on in a new one.
    pub reopen: Arc<AtomicBool>,
    /// Print the status line.
    pub status: bool,
    /// The configuration file's text, stored in each MCAP file.
    pub config_text: String,
}

impl RunOptions {
    pub fn new() -> RunOptions {
        RunOptions {
            duration: None,
            stop: Arc::new(AtomicBool::new(false)),
            reopen: Arc::new(AtomicBool::new(false)),
            status: true,
            config_text: String::new(),
        }
    }
}

impl Default for RunOptions {
    fn default() -> Self {
        Self::new()
    }
}

#[derive(Clone, Debug)]
pub struct RunSummary {
    pub counters: Counters,
    pub log: Option<LogSummary>,
    pub source: String,
}

/// What happens to each frame and each closed cycle: the cycle estimated
/// ([`Cycle::estimate`]), published, counted and logged after the frame that
/// closed it. [`run`] drives one; the per-cycle benchmarks drive one the
/// same way, so they measure this code and not a copy.
pub struct CycleOutputs<'a> {
    estimator: Estimator,
    publisher: &'a EstimatePublisher,
    logger: Option<&'a McapLogger>,
    /// MCAP asked for: without a logger (it could not start) every record is a drop.
    logging: bool,
    block: bool,
    /// The source clock now (the latest frame or idle time): when a cycle
    /// closed on the frame clock, the log time of its estimate.
    src_t: u64,
    published: u64,
    publish_errors: u64,
    log_dropped: u64,
    untrusted: u64,
    stuck: u64,
    pending_flags: u32,
    cycle_flags_seen: u32,
    estimate_flags_seen: u32,
    subscribers: u32,
    last_publish_error: Option<String>,
    diagnostics_publish_errors: u64,
    /// Estimates the subscribers reported lost, at the last poll.
    subscriber_lost: u64,
}

impl<'a> CycleOutputs<'a> {
    /// `logger` None with `logging` true: logging was asked for and could not
    /// start, so every record counts as dropped. `block`: wait for room in
    /// the writer's queue (fast replay) instead of dropping (live sources).
    pub fn new(
        estimator: Estimator,
        publisher: &'a EstimatePublisher,
        logger: Option<&'a McapLogger>,
        logging: bool,
        block: bool,
    ) -> Self {
        CycleOutputs {
            estimator,
            publisher,
            logger,
            logging,
            block,
            src_t: 0,
            published: 0,
            publish_errors: 0,
            log_dropped: 0,
            untrusted: 0,
            stuck: 0,
            pending_flags: 0,
            cycle_flags_seen: 0,
            estimate_flags_seen: 0,
            subscribers: 0,
            last_publish_error: None,
            diagnostics_publish_errors: 0,
            subscriber_lost: 0,
        }
    }

    /// A frame from the source: the cycle it closes is estimated and
    /// published first (the controller's latency), then the frame is logged.
    pub fn on_frame(&mut self, asm: &mut Assembler, f: &CanFrame) {
        self.src_t = self.src_t.max(f.t_ns);
        asm.on_frame(f, &mut |c| self.on_cycle(c));
        self.log(LogRecord::Frame(*f));
    }

    /// Estimates published so far.
    pub fn published(&self) -> u64 {
        self.published
    }

    /// Log records dropped so far (a full writer queue, or no writer).
    pub fn log_dropped(&self) -> u64 {
        self.log_dropped
    }

    fn log(&mut self, rec: LogRecord) {
        let logged = match self.logger {
            Some(l) => l.log(rec, self.block),
            None => !self.logging,
        };
        if !logged {
            self.log_dropped += 1;
            self.pending_flags |= cf::LOG_DROPPED;
        }
    }

    fn on_cycle(&mut self, c: &Cycle) {
        let est = c.estimate(&mut self.estimator);
        let mut msg = EstimateMessage::new(c, est, realtime_ns());
        msg.header.cycle_flags |= core::mem::take(&mut self.pending_flags);
        msg.header.t_publish_ns = realtime_ns();
        match self.publisher.publish(&msg) {
            Ok(n) => {
                self.published += 1;
                self.subscribers = n as u32;
            }
            Err(e) => {
                self.publish_errors += 1;
                if self.last_publish_error.is_none() {
                    crate::say!("uhp-daemon: {e} (further publish errors are only counted)");
                    self.last_publish_error = Some(e.to_string());
                }
            }
        }
        if est.flags().intersects(Flags::UNTRUSTED) {
            self.untrusted += 1;
        }
        if est.flags().contains(Flags::SENSOR_STUCK) {
            self.stuck += 1;
        }
        self.cycle_flags_seen |= msg.header.cycle_flags;
        self.estimate_flags_seen |= est.flags;
        self.log(LogRecord::Estimate {
            msg,
            closed_ns: self.src_t,
        });
    }

    /// The once-a-second record, published over iceoryx2 and then logged:
    /// the same record (and CDR bytes) in both. A failed publish is counted
    /// (and said once), never a reason to stop the loop.
    fn on_diagnostics(&mut self, d: Diagnostics, publisher: &mut DiagnosticsPublisher) {
        if let Err(e) = publisher.publish(&d) {
            if self.diagnostics_publish_errors == 0 {
                crate::say!(
                    "uhp-daemon: {e} (further diagnostics publish errors are only counted)"
                );
            }
            self.diagnostics_publish_errors += 1;
        }
        self.log(LogRecord::Diagnostics(d));
    }

    fn merge(&self, mut c: Counters) -> Counters {
        c.published = self.published;
        c.publish_errors = self.publish_errors;
        c.log_dropped = self.log_dropped;
        c.untrusted_estimates = self.untrusted;
        c.stuck_sensor = self.stuck;
        c.stderr_lost_lines = crate::diag::lost_lines();
        c.diagnostics_publish_errors = self.diagnostics_publish_errors;
        c.subscriber_lost = self.subscriber_lost;
        c
    }
}

/// The configured `robot_id`, or the host name when it is empty; checked to
/// be a name a dataset can use as a partition (directory) value.
pub fn robot_id(cfg: &Config) -> Result<String, ConfigError> {
    let id = if cfg.robot_id.is_empty() {
        let mut buf = [0u8; 256];
        // SAFETY: the buffer outlives the call and its length is passed.
        let r = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
        let n = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
        if r != 0 || n == 0 {
            return Err(cfg.error_at(
                "robot_id",
                "is empty and the host name cannot be read: set robot_id".into(),
            ));
        }
        String::from_utf8_lossy(&buf[..n]).into_owned()
    } else {
        cfg.robot_id.clone()
    };
    let ok = |c: char| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-');
    if id.len() > 64 || !id.chars().all(ok) {
        return Err(cfg.error_at(
            "robot_id",
            format!("`{id}`: use 1 to 64 letters, digits, `.`, `_` or `-`"),
        ));
    }
    Ok(id)
}

/// Run until the source ends, the duration is reached or `stop` is set.
pub fn run(
    p: &Pipeline,
    mut source: Box<dyn CanSource>,
    opts: RunOptions,
) -> Result<RunSummary, DaemonError> {
    let cfg = &p.config;
    let mut asm = p.assembler();
    let estimator = Estimator::new(cfg.model()?, cfg.estimator)?;
    let qos = Qos::of(&cfg.outputs);
    let root = Iceoryx2Root::from_setting(cfg.outputs.iceoryx2_root.as_deref());
    let mut publisher = EstimatePublisher::in_root(&cfg.outputs.service, qos, &root)?;
    publisher.set_notify(cfg.outputs.notify);
    // Without the report service the daemon still publishes; the count stays 0.
    let mut losses = match LossCounter::open(&publisher, &cfg.outputs.service, qos) {
        Ok(l) => Some(l),
        Err(e) => {
            crate::say!("uhp-daemon: {e}; subscribers' losses are not counted");
            None
        }
    };
    let mut diagnostics = publisher.diagnostics(qos)?;
    let description = source.describe();
    let mut log_failed = None;
    let fast = source.is_fast();
    let logger = if cfg.outputs.mcap {
        let mut metadata = cfg.metadata.clone();
        metadata.insert("robot_id".into(), robot_id(cfg)?);
        metadata.insert("version".into(), env!("CARGO_PKG_VERSION").into());
        metadata.insert("source".into(), description.clone());
        metadata.insert("config".into(), opts.config_text.clone());
        metadata.insert(
            "dbc".into(),
            std::fs::read_to_string(cfg.dbc_path()).unwrap_or_default(),
        );
        let started = McapLogger::start(LogOptions::of(&cfg.outputs, metadata));
        // One policy for the log, at start and while running: estimation and
        // publishing matter more. A log that cannot be written (a full disk)
        // is said at once, every record is counted as dropped, and the run
        // ends with the error (exit code 1); no empty file is left.
        match started {
            Ok(l) => Some(l),
            Err(e) => {
                crate::say!(
                    "uhp-daemon: MCAP logging could not start: {e}; estimates are still published, \
                     every record is dropped (counted as log drops, cycles flagged log_dropped)"
                );
                log_failed = Some(e);
                None
            }
        }
    } else {
        None
    };
    // After the writer thread exists, so only this thread runs SCHED_FIFO.
    if let Err(e) = crate::system::apply(&cfg.system) {
        if let Some(l) = logger {
            l.discard();
        }
        return Err(e.into());
    }
    let mut out = CycleOutputs::new(
        estimator,
        &publisher,
        logger.as_ref(),
        cfg.outputs.mcap,
        fast,
    );

    let notifier = Notifier::from_env();
    notifier.ready();
    if opts.status {
        let file = match (&logger, &log_failed) {
            (Some(l), _) => l.first_file().display().to_string(),
            (None, Some(_)) => "not written (see above)".into(),
            (None, None) => "off".into(),
        };
        crate::say!(
            "uhp-daemon: source {description}; publishing on iceoryx2 service `{}` (diagnostics on `{}`); MCAP {file}",
            cfg.outputs.service,
            crate::publish::diagnostics_service(&cfg.outputs.service)
        );
    }

    let duration_ns = opts.duration.map(|d| d.as_nanos() as u64);
    let second = 1_000_000_000u64;
    let mut first_t: Option<u64> = None;
    let mut next_diag = u64::MAX;
    let wall_start = Instant::now();
    let status_every = Duration::from_millis(cfg.outputs.status_ms);
    let mut next_status = wall_start + status_every;
    let mut last_status_cycles = 0u64;
    let mut next_kick = wall_start;
    let mut malformed_reported = 0u64;
    let mut first_malformed: Option<String> = None;
    let mut frames_read = 0u64;
    let mut ended = false;
    let max_idle = Duration::from_millis(100);

    let diag = |asm: &Assembler, out: &CycleOutputs, t_ns: u64, progress: Option<f64>| {
        let mut c = out.merge(asm.counters);
        c.encode_clamped = 0;
        Diagnostics {
            t_ns,
            counters: c,
            cycle_flags_seen: out.cycle_flags_seen,
            estimate_flags_seen: out.estimate_flags_seen,
            bus_silent: asm.bus_silent(),
            subscribers: out.subscribers,
            progress: progress.unwrap_or(-1.0),
        }
    };

    loop {
        if opts.stop.load(Ordering::Relaxed) {
            break;
        }
        if opts.reopen.load(Ordering::Relaxed) {
            opts.reopen.store(false, Ordering::Relaxed);
            if let Some(l) = &logger {
                l.reopen();
            }
        }
        let now_src = source.now_ns();
        let wait = match (asm.deadline_ns(), now_src) {
            (Some(d), Some(now)) => Duration::from_nanos(d.saturating_sub(now)).min(max_idle),
            _ => max_idle,
        };
        match source.next(wait)? {
            SourceEvent::Frame(f) => {
                let t0 = *first_t.get_or_insert_with(|| {
                    next_diag = f.t_ns + second;
                    f.t_ns
                });
                if duration_ns.is_some_and(|d| f.t_ns.saturating_sub(t0) >= d) {
                    break;
                }
                frames_read += 1;
                out.on_frame(&mut asm, &f);
            }
            SourceEvent::Idle => {
                if let Some(now) = source.now_ns() {
                    out.src_t = out.src_t.max(now);
                    asm.on_idle(now, &mut |c| out.on_cycle(c));
                    if let (Some(d), Some(t0)) = (duration_ns, first_t) {
                        if now.saturating_sub(t0) >= d {
                            break;
                        }
                    }
                }
            }
            SourceEvent::Malformed(why) => {
                asm.counters.malformed_input += 1;
                asm.flag_next(cf::MALFORMED_INPUT);
                if first_malformed.is_none() {
                    let at = source
                        .position()
                        .map(|p| format!("at {p}: "))
                        .unwrap_or_default();
                    first_malformed = Some(format!("{at}{why}"));
                }
                if malformed_reported < 10 {
                    let at = source
                        .position()
                        .map(|p| format!("{p}: "))
                        .unwrap_or_default();
                    // The first one also says what the input should be.
                    let expected = match source.expected_format() {
                        Some(e) if malformed_reported == 0 => format!(" ({e})"),
                        _ => String::new(),
                    };
                    crate::say!("uhp-daemon: malformed input: {at}{why}{expected}");
                    malformed_reported += 1;
                    if malformed_reported == 10 {
                        crate::say!("uhp-daemon: further malformed input is only counted");
                    }
                }
            }
            SourceEvent::End => {
                ended = true;
                break;
            }
        }

        if out.src_t >= next_diag {
            out.subscriber_lost = losses.as_mut().map_or(0, |l| l.poll());
            let mut d = diag(&asm, &out, out.src_t, source.progress());
            d.counters.encode_clamped = source.encode_clamped();
            out.on_diagnostics(d, &mut diagnostics);
            out.cycle_flags_seen = 0;
            out.estimate_flags_seen = 0;
            next_diag = next_diag.saturating_add(second).max(out.src_t + 1);
        }
        let now = Instant::now();
        if let Some(iv) = notifier.watchdog {
            if now >= next_kick {
                notifier.watchdog();
                next_kick = now + iv;
            }
        }
        if opts.status && !status_every.is_zero() && now >= next_status {
            let c = out.merge(asm.counters);
            let rate = (c.cycles - last_status_cycles) as f64 / status_every.as_secs_f64();
            last_status_cycles = c.cycles;
            let line = status_line(
                &c,
                wall_start.elapsed(),
                rate,
                asm.bus_silent(),
                out.subscribers,
                source.progress(),
            );
            crate::say!("{line}");
            notifier.status(&line);
            next_status = now + status_every;
        }
    }

    asm.finish(&mut |c| out.on_cycle(c));
    out.subscriber_lost = losses.as_mut().map_or(0, |l| l.poll());
    let mut d = diag(&asm, &out, out.src_t, source.progress());
    d.counters.encode_clamped = source.encode_clamped();
    out.on_diagnostics(d, &mut diagnostics);
    notifier.stopping();
    let counters = d.counters;
    drop(out);
    // A replay that ran to its end without one frame read (plain candump
    // output, a CSV, random bytes): an error, and no empty log is kept.
    let replay = matches!(cfg.source.kind, SourceKind::Candump | SourceKind::Mcap);
    if replay && ended && frames_read == 0 {
        if let Some(l) = logger {
            l.discard();
        }
        return Err(DaemonError::NoFrames {
            input: description,
            malformed: counters.malformed_input,
            first: first_malformed
                .map(|m| format!("; the first {m}"))
                .unwrap_or_default(),
            expected: source
                .expected_format()
                .map(|e| format!("; {e}"))
                .unwrap_or_default(),
        });
    }
    // The final status comes even when logging failed (then the error).
    let log = match log_failed {
        Some(e) => Err(e),
        None => logger.map(|l| l.finish()).transpose(),
    };
    if opts.status {
        let files = log.as_ref().ok().and_then(|l| l.as_ref()).map(|l| {
            l.files
                .iter()
                .map(|f| f.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        });
        crate::say!(
            "{}\nuhp-daemon: stopped; MCAP: {}",
            status_line(&counters, wall_start.elapsed(), f64::NAN, false, 0, None),
            files.unwrap_or_else(|| "off".into())
        );
    }
    let log = log?;
    Ok(RunSummary {
        counters,
        log,
        source: description,
    })
}

/// The one-line status: cycles and every problem counter.
pub fn status_line(
    c: &Counters,
    up: Duration,
    rate: f64,
    silent: bool,
    subs: u32,
    progress: Option<f64>,
) -> String {
    let mut s = format!(
        "uhp-daemon: {:.1} s | cycles {}",
        up.as_secs_f64(),
        c.cycles
    );
    if rate.is_finite() {
        s += &format!(" ({rate:.0}/s)");
    }
    s += &format!(
        " | incomplete {} | lost SYNC {} | bad frames {} | out of range {} | bus errors {} | log drops {} | subscribers {subs}",
        c.cycles_incomplete,
        c.lost_sync,
        c.bad_frames(),
        c.out_of_range_values,
        c.error_frames,
        c.log_dropped
    );
    if c.stderr_lost_lines > 0 {
        s += &format!(" | stderr lost {}", c.stderr_lost_lines);
    }
    if c.subscriber_lost > 0 {
        s += &format!(" | subscribers lost {}", c.subscriber_lost);
    }
    if c.diagnostics_publish_errors > 0 {
        s += &format!(
            " | diagnostics publish errors {}",
            c.diagnostics_publish_errors
        );
    }
    if silent {
        s += " | BUS SILENT";
    }
    if let Some(p) = progress {
        s += &format!(" | replay {:.1} %", 100.0 * p);
    }
    s
}

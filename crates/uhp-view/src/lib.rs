//! # uhp-view: the daemon's live estimates in Foxglove
//!
//! A process of its own beside `uhp-daemon`: it subscribes to the daemon's
//! iceoryx2 estimate service and serves every n-th estimate on a Foxglove
//! WebSocket server (subprotocols `foxglove.sdk.v1.1`, `foxglove.sdk.v1` and
//! the legacy `foxglove.websocket.v1`), and every diagnostics
//! record of its diagnostics service. The channels carry the MCAP log's
//! `ros2msg` schemas and CDR bytes, made by the daemon's own encoder
//! ([`uhp_daemon::mcap_schema`]; the diagnostics arrive encoded), so the
//! layout of recorded files works live.
//!
//! Stages, each with its own small type: [`Decimation`] (which estimates to
//! forward), [`SequenceWatch`] (losses and daemon restarts seen in the
//! sequence numbers), both shared with uhp-bridge ([`uhp_daemon::stream`]),
//! [`Estimates`] (the subscription, opened again when a daemon restarts in a
//! private root), [`Viewer`] (iceoryx2 in, WebSocket out, through [`server`]).

pub mod server;

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use uhp_daemon::ipc_root::Iceoryx2Root;
use uhp_daemon::mcap_schema::{
    decode_diagnostics, diagnostics_msg, encode_estimate, estimate_msg, SCHEMA_DIAGNOSTICS,
    SCHEMA_ESTIMATE, TOPIC_DIAGNOSTICS, TOPIC_ESTIMATE,
};
use uhp_daemon::payload::{DiagnosticsMessage, EstimateMessage};
use uhp_daemon::publish::{
    diagnostics_service, DiagnosticsSubscriber, EstimateSubscriber, PublishError, Qos,
};

pub use server::Limits;

/// The Foxglove convention.
pub const DEFAULT_BIND: &str = "127.0.0.1:8765";
/// Estimates per second sent to a client unless asked otherwise.
pub const DEFAULT_RATE_HZ: f64 = 100.0;

#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    #[error("{0}")]
    Rate(#[from] uhp_daemon::stream::RateError),
    #[error("client queue of 0 messages: every message would be dropped")]
    ClientQueue,
    #[error("--max-clients 0: no client could connect")]
    MaxClients,
    #[error("--client-cpu {0}: must be a finite percentage above 0")]
    ClientCpu(f64),
    #[error("{0}")]
    Subscribe(#[from] PublishError),
    #[error("Foxglove WebSocket server on {bind}: {detail}")]
    Server { bind: SocketAddr, detail: String },
}

pub use uhp_daemon::stream::{Decimation, SequenceWatch};

/// How the viewer runs.
#[derive(Clone, Debug)]
pub struct ViewOptions {
    /// The daemon's iceoryx2 service and its QoS (from its configuration).
    pub service: String,
    pub qos: Qos,
    /// Where the daemon's iceoryx2 files are (`outputs.iceoryx2_root`).
    pub iceoryx2_root: Iceoryx2Root,
    /// Cycles per second of the daemon (`1e6 / bus.period_us`).
    pub cycle_hz: f64,
    pub rate_hz: f64,
    pub bind: SocketAddr,
    /// Connections, handshake time, queue and CPU per client.
    pub limits: Limits,
    /// Status line period (zero: none).
    pub status_every: Duration,
    /// Stop after this long (tests, measurements).
    pub duration: Option<Duration>,
}

/// Totals of a run.
#[derive(Clone, Copy, Debug, Default)]
pub struct ViewSummary {
    pub sequence: SequenceWatch,
    pub sent: u64,
    /// Diagnostics records received, and those that were not a record
    /// (refused, not forwarded).
    pub diagnostics: u64,
    pub bad_diagnostics: u64,
}

/// The channel ids the server advertises.
const ESTIMATE_CHANNEL: u32 = 1;
const DIAGNOSTICS_CHANNEL: u32 = 2;

/// The WebSocket side: the server with the MCAP log's channels.
pub struct Viewer {
    server: server::Server,
    buf: Vec<u8>,
    pub sent: u64,
    pub diagnostics_received: u64,
    pub bad_diagnostics: u64,
}

impl Viewer {
    pub fn start(bind: SocketAddr, limits: Limits) -> Result<Viewer, ViewError> {
        if limits.client_queue == 0 {
            return Err(ViewError::ClientQueue);
        }
        if limits.max_clients == 0 {
            return Err(ViewError::MaxClients);
        }
        if !(limits.client_cpu.is_finite() && limits.client_cpu > 0.0) {
            return Err(ViewError::ClientCpu(limits.client_cpu));
        }
        let channels = vec![
            server::Channel {
                id: ESTIMATE_CHANNEL,
                topic: TOPIC_ESTIMATE,
                schema_name: SCHEMA_ESTIMATE,
                schema: estimate_msg(),
            },
            server::Channel {
                id: DIAGNOSTICS_CHANNEL,
                topic: TOPIC_DIAGNOSTICS,
                schema_name: SCHEMA_DIAGNOSTICS,
                schema: diagnostics_msg(),
            },
        ];
        let name = concat!("uhp-view ", env!("CARGO_PKG_VERSION")).to_string();
        let server =
            server::Server::start(bind, name, channels, limits).map_err(|e| ViewError::Server {
                bind,
                detail: e.to_string(),
            })?;
        Ok(Viewer {
            server,
            buf: Vec::with_capacity(1024),
            sent: 0,
            diagnostics_received: 0,
            bad_diagnostics: 0,
        })
    }

    /// The port the server listens on (a free one when asked for port 0).
    pub fn port(&self) -> u16 {
        self.server.port()
    }

    pub fn clients(&self) -> usize {
        self.server.clients()
    }

    /// Encode (only when a client subscribed) and hand to every client's queue.
    pub fn send(&mut self, m: &EstimateMessage) {
        if !self.server.subscribed(ESTIMATE_CHANNEL) {
            return;
        }
        encode_estimate(&mut self.buf, m);
        self.server
            .send(ESTIMATE_CHANNEL, m.header.t_close_ns, &self.buf);
        self.sent += 1;
    }

    /// Forward a diagnostics record's bytes as they came (the daemon encoded
    /// them as it logs them), at its frame time as the log does; what does
    /// not decode as a record is counted and dropped.
    pub fn send_diagnostics(&mut self, m: &DiagnosticsMessage) {
        let Some((bytes, t_ns)) = m
            .bytes()
            .and_then(|b| Some((b, decode_diagnostics(b).ok()?.t_ns)))
        else {
            self.bad_diagnostics += 1;
            return;
        };
        self.diagnostics_received += 1;
        self.server.send(DIAGNOSTICS_CHANNEL, t_ns, bytes);
    }

    /// The connection side of the status line.
    fn status(&self) -> String {
        let c = self.server.counters();
        let n = |a: &std::sync::atomic::AtomicU64| a.load(Ordering::Relaxed);
        format!(
            "clients {} (connections {}, refused {}, failed handshakes {}, accept errors {}, over CPU {}) | \
             dropped for slow clients {} ({} clients)",
            self.server.clients(),
            self.server.connections(),
            n(&c.refused),
            n(&c.handshake_failures),
            n(&c.accept_errors),
            n(&c.over_cpu),
            n(&c.dropped),
            n(&c.overflowed_clients),
        )
    }

    /// Close every connection and wait for the server's threads.
    pub fn stop(self) {
        self.server.stop();
    }
}

/// Whether a daemon publishes on the service, said once per change.
fn report_publisher(service: &str, publishing: bool) {
    if publishing {
        eprintln!("uhp-view: a daemon is publishing on `{service}`");
    } else {
        eprintln!("uhp-view: no daemon is publishing on `{service}` (waiting for one)");
    }
}

/// The diagnostics subscription, opened when it can be: a daemon that does
/// not publish diagnostics (or not yet, in a private root) leaves the
/// estimates served alone, and the viewer tries again.
struct Diagnostics {
    service: String,
    qos: Qos,
    sub: Option<DiagnosticsSubscriber>,
    /// The last failure to open, said once per change.
    said: Option<String>,
}

impl Diagnostics {
    fn new(o: &ViewOptions) -> Diagnostics {
        let mut d = Diagnostics {
            service: diagnostics_service(&o.service),
            qos: o.qos.diagnostics(),
            sub: None,
            said: None,
        };
        d.try_open(&o.iceoryx2_root);
        d
    }

    fn try_open(&mut self, root: &uhp_daemon::ipc_root::Iceoryx2Root) {
        if self.sub.is_some() {
            return;
        }
        match DiagnosticsSubscriber::polling(&self.service, self.qos, root) {
            Ok(s) => {
                if self.said.take().is_some() {
                    eprintln!("uhp-view: subscribed to `{}`", self.service);
                }
                self.sub = Some(s);
            }
            Err(e) => {
                let e = e.to_string();
                if self.said.as_ref() != Some(&e) {
                    eprintln!(
                        "uhp-view: no diagnostics ({e}); serving the estimates, trying again"
                    );
                    self.said = Some(e);
                }
            }
        }
    }
}

/// The estimate subscription, opened when it can be. In a private root a
/// subscriber cannot open a service no daemon created, and each daemon start
/// draws a fresh prefix (written to `<root>/iceoryx2.toml`): before the
/// first daemon the viewer tries again, and once no daemon publishes it
/// re-reads the root's configuration and follows a changed prefix.
pub struct Estimates {
    service: String,
    qos: Qos,
    root: Iceoryx2Root,
    sub: Option<EstimateSubscriber>,
    /// The private root's prefix the subscription was opened under.
    prefix: Option<String>,
    /// The last failure to open, said once per change.
    said: Option<String>,
}

/// The private root's current prefix, from the file the daemon wrote.
fn root_prefix(root: &Iceoryx2Root) -> Option<String> {
    match root {
        Iceoryx2Root::Shared => None,
        Iceoryx2Root::Private(_) => uhp_daemon::ipc_root::subscriber_config(root)
            .ok()
            .map(|c| c.global.prefix.to_string()),
    }
}

impl Estimates {
    pub fn new(o: &ViewOptions) -> Estimates {
        let mut e = Estimates {
            service: o.service.clone(),
            qos: o.qos,
            root: o.iceoryx2_root.clone(),
            sub: None,
            prefix: None,
            said: None,
        };
        e.try_open();
        e
    }

    pub fn subscriber(&self) -> Option<&EstimateSubscriber> {
        self.sub.as_ref()
    }

    pub fn publishing(&self) -> bool {
        self.sub.as_ref().is_some_and(|s| s.publisher_count() > 0)
    }

    fn try_open(&mut self) {
        let prefix = root_prefix(&self.root);
        // Polling, not woken by the daemon's event after every publish: a
        // wake-up per cycle would cost the daemon (its notify) and the viewer
        // far more than a look every output period.
        match EstimateSubscriber::polling(&self.service, self.qos, &self.root) {
            Ok(s) => {
                if self.said.take().is_some() {
                    eprintln!("uhp-view: subscribed to `{}`", self.service);
                }
                self.sub = Some(s);
                self.prefix = prefix;
            }
            Err(e) => {
                let e = e.to_string();
                if self.said.as_ref() != Some(&e) {
                    eprintln!("uhp-view: cannot subscribe yet ({e}); waiting for the daemon, trying again");
                    self.said = Some(e);
                }
            }
        }
    }

    /// Open when closed; follow a new prefix when no daemon publishes on
    /// the old one. True when a new subscription was opened.
    pub fn check(&mut self) -> bool {
        if let Some(s) = &self.sub {
            if s.publisher_count() > 0 || matches!(self.root, Iceoryx2Root::Shared) {
                return false;
            }
            if root_prefix(&self.root) == self.prefix {
                return false;
            }
            eprintln!(
                "uhp-view: the daemon's iceoryx2 root has a new prefix (the daemon started again): subscribing there"
            );
            self.sub = None;
        }
        self.try_open();
        self.sub.is_some()
    }
}

/// Serve until `stop` is set or the duration is up.
pub fn run(o: &ViewOptions, stop: &AtomicBool) -> Result<ViewSummary, ViewError> {
    let decimation = Decimation::new(o.cycle_hz, o.rate_hz)?;
    let mut viewer = Viewer::start(o.bind, o.limits)?;
    eprintln!(
        "uhp-view: Foxglove WebSocket server on ws://{}:{} (no authentication: anyone who reaches this address sees the data); \
         {TOPIC_ESTIMATE} at {:.1} Hz (every {} of {:.0} cycles/s) from iceoryx2 service `{}`; \
         at most {} connections, {:?} to complete the handshake, {:.0} % of a core per client",
        o.bind.ip(),
        viewer.port(),
        o.cycle_hz / decimation.every as f64,
        decimation.every,
        o.cycle_hz,
        o.service,
        o.limits.max_clients,
        o.limits.handshake_timeout,
        o.limits.client_cpu * 100.0,
    );
    let mut estimates = Estimates::new(o);
    let mut diagnostics = Diagnostics::new(o);
    let start = Instant::now();
    let mut watch = SequenceWatch::default();
    let mut publishing: Option<bool> = None;
    let mut next_check = start;
    let mut next_status = start + o.status_every;
    let (mut window_rx, mut window_sent) = (0u64, viewer.sent);
    // One look per output period.
    let wait = Duration::from_secs_f64(decimation.every as f64 / o.cycle_hz)
        .min(Duration::from_millis(100));
    while !stop.load(Ordering::Relaxed) && o.duration.is_none_or(|d| start.elapsed() < d) {
        match estimates.subscriber() {
            Some(sub) => {
                sub.wait_and_drain(wait, &mut |m| {
                    watch.on(m.header.sequence);
                    window_rx += 1;
                    if decimation.keep(m.header.sequence) {
                        viewer.send(m);
                    }
                })?;
            }
            None => std::thread::sleep(wait),
        }
        if let Some(d) = &diagnostics.sub {
            d.poll(&mut |m| viewer.send_diagnostics(m))?;
        }
        let now = Instant::now();
        if now >= next_check {
            if estimates.check() {
                // The diagnostics service follows the estimates' prefix.
                diagnostics.sub = None;
            }
            diagnostics.try_open(&o.iceoryx2_root);
            let p = estimates.publishing();
            if publishing != Some(p) {
                report_publisher(&o.service, p);
                publishing = Some(p);
            }
            // Every 0.1 s while no daemon publishes (its first estimates
            // reach the clients), else every 0.5 s.
            next_check = now + Duration::from_millis(if p { 500 } else { 100 });
        }
        if !o.status_every.is_zero() && now >= next_status {
            let secs = o.status_every.as_secs_f64();
            eprintln!(
                "uhp-view: {:.0} estimates/s in, {:.0}/s sent | diagnostics {} | {} | lost {} | daemon restarts {}",
                window_rx as f64 / secs,
                (viewer.sent - window_sent) as f64 / secs,
                viewer.diagnostics_received,
                viewer.status(),
                watch.lost,
                watch.restarts
            );
            window_rx = 0;
            window_sent = viewer.sent;
            next_status = now + o.status_every;
        }
    }
    let summary = ViewSummary {
        sequence: watch,
        sent: viewer.sent,
        diagnostics: viewer.diagnostics_received,
        bad_diagnostics: viewer.bad_diagnostics,
    };
    viewer.stop();
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_diagnostics_service_is_opened_when_it_appears() {
        use std::os::unix::fs::PermissionsExt;
        use uhp_daemon::ipc_root::Iceoryx2Root;
        use uhp_daemon::publish::EstimatePublisher;
        let dir = std::env::temp_dir().join(format!("uhp-view-diag-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir(&dir).unwrap();
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).unwrap();
        let root = Iceoryx2Root::Private(dir.clone());
        let qos = Qos {
            subscriber_buffer: 16,
            max_subscribers: 2,
        };
        // In a private root a subscriber never creates a service: a daemon
        // publishing estimates only leaves the viewer without diagnostics.
        let publisher = EstimatePublisher::in_root("uhp-view-test/diag", qos, &root).unwrap();
        let o = ViewOptions {
            service: "uhp-view-test/diag".into(),
            qos,
            iceoryx2_root: root.clone(),
            cycle_hz: 1000.0,
            rate_hz: 100.0,
            bind: DEFAULT_BIND.parse().unwrap(),
            limits: Limits {
                max_clients: 4,
                handshake_timeout: Duration::from_secs(1),
                client_queue: 8,
                client_cpu: 0.1,
            },
            status_every: Duration::ZERO,
            duration: None,
        };
        let mut d = Diagnostics::new(&o);
        assert!(d.sub.is_none());
        assert!(d
            .said
            .as_deref()
            .unwrap()
            .contains("uhp-view-test/diag/diagnostics"));
        let mut dp = publisher.diagnostics(qos).unwrap();
        d.try_open(&root);
        let sub = d
            .sub
            .as_ref()
            .expect("opened once the daemon publishes diagnostics");
        assert!(d.said.is_none());
        let mut rec = uhp_daemon::diag::Diagnostics::default();
        rec.counters.cycles = 1234;
        assert_eq!(dp.publish(&rec).unwrap(), 1);
        let mut got = Vec::new();
        sub.poll(&mut |m| got.push(decode_diagnostics(m.bytes().unwrap()).unwrap()))
            .unwrap();
        assert_eq!(got.len(), 1);
        let cycles = uhp_daemon::mcap_schema::counter_fields(&rec.counters)
            .iter()
            .position(|(k, _)| *k == "cycles")
            .unwrap();
        assert_eq!(got[0].counters[cycles], 1234);
        drop((d, dp, publisher));
        let _ = std::fs::remove_dir_all(&dir);
    }
}

//! `uhp-bridge --config FILE`: the daemon's estimates and diagnostics over
//! Zenoh, for other hosts and for ROS 2 (rmw_zenoh).
//!
//! A process of its own beside `uhp-daemon` (nothing runs in the daemon's
//! loop): it polls the daemon's iceoryx2 estimate and diagnostics services
//! and puts each record on the outputs that `uhp_ros2::plan` derives from
//! the configuration's `[bridge]` table:
//! - plain Zenoh keys `uhp/<robot_id>/estimate` and `/diagnostics` with the
//!   MCAP log's CDR bytes (encoding `application/cdr;<schema name>`), the
//!   schemas' `.msg` text answered on `uhp/<robot_id>/schema/*`;
//! - ROS 2 topics as rmw_zenoh lays them out (data keys, liveliness tokens,
//!   attachments): `uhp_msgs/msg/Estimate` and `Diagnostics`,
//!   `geometry_msgs/msg/WrenchStamped` (F_Cn) and `PointStamped` (x_Cn).
//!
//! It survives daemon restarts, also in a private iceoryx2 root, where each
//! daemon start draws a new shared-memory prefix: a subscription whose
//! daemon is gone is dropped and opened again from the root's
//! `iceoryx2.toml`. It survives router restarts (Zenoh reconnects) and
//! waits for a router that is not up yet.

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use uhp_daemon::bridge_config::{BridgeConfig, ZenohMode};
use uhp_daemon::config::Config;
use uhp_daemon::ipc_root::Iceoryx2Root;
use uhp_daemon::mcap_schema::{decode_diagnostics, encode_estimate};
use uhp_daemon::payload::{DiagnosticsMessage, EstimateMessage};
use uhp_daemon::publish::{diagnostics_service, Payload, Qos, ServiceSubscriber};
use uhp_daemon::stream::SequenceWatch;
use uhp_ros2::msgs::{encode_point_stamped, encode_wrench_stamped};
use uhp_ros2::plan::{plan, Content, Output};
use uhp_ros2::rmw_zenoh::attachment;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;
use zenoh::Wait;

/// Republish a running uhp-daemon's estimates over Zenoh (plain keys and ROS 2 topics).
#[derive(Parser)]
#[command(version)]
struct Args {
    /// The daemon's configuration: its iceoryx2 service, cycle period,
    /// robot_id and the `[bridge]` table.
    #[arg(short, long)]
    config: PathBuf,
    /// Status line period in seconds (0: none).
    #[arg(long, default_value_t = 5.0)]
    status: f64,
    /// Stop after this many seconds.
    #[arg(long)]
    duration: Option<f64>,
}

fn seconds(s: f64, what: &str) -> Result<Duration, String> {
    Duration::try_from_secs_f64(s)
        .map_err(|_| format!("--{what} {s}: must be a finite number of seconds >= 0"))
}

fn now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

/// A JSON list of endpoint strings (validated by check-config: printable ASCII).
fn json_list(v: &[String]) -> String {
    let items: Vec<String> = v.iter().map(|e| format!("{e:?}")).collect();
    format!("[{}]", items.join(","))
}

/// The session's configuration: the `zenoh_config` file if any, then the
/// `[bridge]` table's mode and endpoints over it. Listening is on exactly
/// the `listen` endpoints (none by default), and multicast scouting, which
/// would listen on a UDP port, is off.
fn zenoh_config(b: &BridgeConfig) -> Result<zenoh::Config, String> {
    let mut c = match &b.zenoh_config {
        Some(p) => zenoh::Config::from_file(p)
            .map_err(|e| format!("bridge.zenoh_config {}: {e}", p.display()))?,
        None => zenoh::Config::default(),
    };
    let mode = match b.mode {
        ZenohMode::Client => "\"client\"",
        ZenohMode::Peer => "\"peer\"",
    };
    for (key, value) in [
        ("mode", mode.to_string()),
        ("connect/endpoints", json_list(&b.connect)),
        ("listen/endpoints", json_list(&b.listen)),
        ("scouting/multicast/enabled", "false".into()),
    ] {
        c.insert_json5(key, &value)
            .map_err(|e| format!("Zenoh configuration {key} = {value}: {e}"))?;
    }
    Ok(c)
}

/// One of the daemon's services, followed across daemon restarts.
struct Follow<T: Payload> {
    service: String,
    qos: Qos,
    root: Iceoryx2Root,
    sub: Option<ServiceSubscriber<T>>,
    /// A daemon was seen publishing on the current subscription.
    fed: bool,
    said: Option<String>,
}

impl<T: Payload> Follow<T> {
    fn new(service: String, qos: Qos, root: Iceoryx2Root) -> Follow<T> {
        Follow {
            service,
            qos,
            root,
            sub: None,
            fed: false,
            said: None,
        }
    }

    fn say(&mut self, what: String) {
        if self.said.as_ref() != Some(&what) {
            eprintln!("uhp-bridge: {what}");
            self.said = Some(what);
        }
    }

    /// Open the subscription if there is none; in a private root, drop the
    /// one whose daemon left (the next daemon publishes under a new prefix).
    fn check(&mut self) {
        if let Some(s) = &self.sub {
            let publishing = s.publisher_count() > 0;
            if publishing && !self.fed {
                self.fed = true;
                self.say(format!("a daemon is publishing on `{}`", self.service));
            } else if !publishing && self.fed {
                self.fed = false;
                self.say(format!(
                    "no daemon is publishing on `{}` (waiting for one)",
                    self.service
                ));
                if matches!(self.root, Iceoryx2Root::Private(_)) {
                    self.sub = None;
                }
            }
            return;
        }
        match ServiceSubscriber::<T>::polling(&self.service, self.qos, &self.root) {
            Ok(s) => {
                self.say(format!("subscribed to `{}`", self.service));
                self.sub = Some(s);
                self.fed = false;
                self.check();
            }
            Err(e) => self.say(format!(
                "`{}` not open yet ({e}); trying again",
                self.service
            )),
        }
    }

    fn poll(&self, f: &mut dyn FnMut(&T)) -> Result<usize, String> {
        match &self.sub {
            Some(s) => s.poll(f).map_err(|e| e.to_string()),
            None => Ok(0),
        }
    }
}

/// A publisher of one output and its ROS 2 sample count.
struct Pub {
    out: Output,
    publisher: zenoh::pubsub::Publisher<'static>,
    sequence: i64,
    sent: u64,
}

#[derive(Default)]
struct Totals {
    watch: SequenceWatch,
    diagnostics: u64,
    bad_diagnostics: u64,
    put_errors: u64,
}

impl Pub {
    fn put(&mut self, payload: &[u8], totals: &mut Totals) {
        let mut b = self.publisher.put(payload.to_vec());
        if let Some(r) = &self.out.ros2 {
            self.sequence += 1;
            b = b.attachment(attachment(self.sequence, now_ns(), &r.gid).to_vec());
        }
        match b.wait() {
            Ok(()) => self.sent += 1,
            Err(_) => totals.put_errors += 1,
        }
    }
}

fn open_session(
    cfg: zenoh::Config,
    b: &BridgeConfig,
    stop: &AtomicBool,
) -> Result<Option<zenoh::Session>, String> {
    let mut said = None;
    while !stop.load(Ordering::Relaxed) {
        match zenoh::open(cfg.clone()).wait() {
            Ok(s) => return Ok(Some(s)),
            Err(e) => {
                let e = e.to_string();
                if said.as_ref() != Some(&e) {
                    eprintln!(
                        "uhp-bridge: no Zenoh session yet (connect {:?}): {e}; trying again",
                        b.connect
                    );
                    said = Some(e);
                }
                std::thread::sleep(Duration::from_millis(500));
            }
        }
    }
    Ok(None)
}

fn real_main() -> Result<(), String> {
    let a = Args::parse();
    let cfg = Config::load(&a.config).map_err(|e| e.to_string())?;
    let status_every = seconds(a.status, "status")?;
    let duration = a.duration.map(|d| seconds(d, "duration")).transpose()?;
    let b = &cfg.bridge;
    let robot_id = uhp_daemon::daemon::robot_id(&cfg).map_err(|e| e.to_string())?;
    let cycle_hz = 1e6 / cfg.bus.period_us as f64;
    let zcfg = zenoh_config(b)?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, stop.clone()).map_err(|e| e.to_string())?;
    }
    let Some(session) = open_session(zcfg, b, &stop)? else {
        return Ok(());
    };
    let zid = session.zid().to_string();
    let p = plan(b, &robot_id, cycle_hz, &zid).map_err(|e| e.to_string())?;
    let zerr = |what: &str, key: &str, e: zenoh::Error| format!("{what} `{key}`: {e}");
    let mut pubs = Vec::new();
    for o in &p.outputs {
        let mut builder = session
            .declare_publisher(o.key.clone())
            .congestion_control(if o.reliable {
                CongestionControl::Block
            } else {
                CongestionControl::Drop
            })
            .express(true);
        if o.ros2.is_none() {
            builder = builder.encoding(Encoding::APPLICATION_CDR.with_schema(o.type_name.clone()));
        }
        let publisher = builder.wait().map_err(|e| zerr("publisher", &o.key, e))?;
        pubs.push(Pub {
            out: o.clone(),
            publisher,
            sequence: 0,
            sent: 0,
        });
    }
    let mut tokens = Vec::new();
    for t in p.node_token.iter().chain(
        p.outputs
            .iter()
            .filter_map(|o| o.ros2.as_ref().map(|r| &r.token)),
    ) {
        tokens.push(
            session
                .liveliness()
                .declare_token(t.clone())
                .wait()
                .map_err(|e| zerr("liveliness token", t, e))?,
        );
    }
    let mut queryables = Vec::new();
    for s in &p.schemas {
        let (key, text) = (s.key.clone(), s.text.clone());
        let q = session
            .declare_queryable(s.key.clone())
            .callback(move |q| {
                let _ = q
                    .reply(key.clone(), text.clone())
                    .encoding(Encoding::TEXT_PLAIN.with_schema("ros2msg"))
                    .wait();
            })
            .wait()
            .map_err(|e| zerr("queryable", &s.key, e))?;
        queryables.push(q);
    }
    eprintln!(
        "uhp-bridge: Zenoh session {zid} ({:?}, connect {:?}, listen {:?}); {} outputs:",
        b.mode,
        b.connect,
        b.listen,
        pubs.len()
    );
    for p in &pubs {
        eprintln!(
            "uhp-bridge:   {} ({}, {:.1} Hz, {})",
            p.out.key,
            p.out.type_name,
            if p.out.content == Content::Diagnostics {
                1.0
            } else {
                cycle_hz / p.out.every as f64
            },
            if p.out.reliable {
                "reliable"
            } else {
                "best effort"
            }
        );
    }

    let o = &cfg.outputs;
    let root = Iceoryx2Root::from_setting(o.iceoryx2_root.as_deref());
    let qos = Qos::of(o);
    let mut estimates = Follow::<EstimateMessage>::new(o.service.clone(), qos, root.clone());
    let mut diagnostics =
        Follow::<DiagnosticsMessage>::new(diagnostics_service(&o.service), qos.diagnostics(), root);
    let mut totals = Totals::default();
    let mut buf = Vec::with_capacity(1024);
    let start = Instant::now();
    let mut next_check = start;
    let mut next_status = start + status_every;
    let mut routers: Option<usize> = None;
    let mut window = 0u64;
    // One look per cycle: a sample waits at most a cycle period in the
    // daemon's buffer.
    let period = Duration::from_secs_f64(1.0 / cycle_hz);
    while !stop.load(Ordering::Relaxed) && duration.is_none_or(|d| start.elapsed() < d) {
        let n = estimates.poll(&mut |m: &EstimateMessage| {
            totals.watch.on(m.header.sequence);
            let seq = m.header.sequence;
            let mut encoded = false;
            for p in pubs.iter_mut() {
                if p.out.content == Content::Diagnostics || seq % p.out.every != 0 {
                    continue;
                }
                match p.out.content {
                    Content::Estimate => {
                        if !encoded {
                            encode_estimate(&mut buf, m);
                            encoded = true;
                        }
                    }
                    Content::Wrench => {
                        encoded = false;
                        encode_wrench_stamped(
                            &mut buf,
                            m.header.t_close_ns,
                            &b.ros2.frame_id,
                            m.estimate.f_cn,
                            [0.0; 3],
                        );
                    }
                    Content::Point => {
                        encoded = false;
                        encode_point_stamped(
                            &mut buf,
                            m.header.t_close_ns,
                            &b.ros2.frame_id,
                            m.estimate.x_cn,
                        );
                    }
                    Content::Diagnostics => unreachable!("skipped above"),
                }
                p.put(&buf, &mut totals);
            }
        })?;
        window += n as u64;
        diagnostics.poll(&mut |m: &DiagnosticsMessage| match m
            .bytes()
            .filter(|b| decode_diagnostics(b).is_ok())
        {
            Some(bytes) => {
                totals.diagnostics += 1;
                for p in pubs
                    .iter_mut()
                    .filter(|p| p.out.content == Content::Diagnostics)
                {
                    p.put(bytes, &mut totals);
                }
            }
            None => totals.bad_diagnostics += 1,
        })?;
        let now = Instant::now();
        if now >= next_check {
            estimates.check();
            diagnostics.check();
            let r = session.info().routers_zid().wait().count();
            if routers != Some(r) && b.mode == ZenohMode::Client {
                eprintln!("uhp-bridge: connected to {r} Zenoh router(s)");
            }
            routers = Some(r);
            next_check = now + Duration::from_millis(200);
        }
        if !status_every.is_zero() && now >= next_status {
            eprintln!(
                "uhp-bridge: {:.0} estimates/s in | sent {} | diagnostics {} | lost {} | daemon restarts {} | put errors {}",
                window as f64 / status_every.as_secs_f64(),
                pubs.iter().map(|p| p.sent.to_string()).collect::<Vec<_>>().join("/"),
                totals.diagnostics,
                totals.watch.lost,
                totals.watch.restarts,
                totals.put_errors
            );
            window = 0;
            next_status = now + status_every;
        }
        if n == 0 {
            std::thread::sleep(period);
        }
    }
    eprintln!(
        "uhp-bridge: stopped; {} estimates received, {} lost, {} daemon restarts; {} diagnostics records ({} refused); sent {}; {} put errors",
        totals.watch.received,
        totals.watch.lost,
        totals.watch.restarts,
        totals.diagnostics,
        totals.bad_diagnostics,
        pubs.iter().map(|p| format!("{}={}", p.out.key, p.sent)).collect::<Vec<_>>().join(" "),
        totals.put_errors
    );
    drop((queryables, tokens, pubs));
    session.close().wait().map_err(|e| e.to_string())?;
    Ok(())
}

fn main() -> ExitCode {
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("uhp-bridge: error: {e}");
            ExitCode::FAILURE
        }
    }
}

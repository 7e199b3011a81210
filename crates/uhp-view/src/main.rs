//! `uhp-view --config FILE`: the daemon's live estimates in Foxglove
//! (connect it to ws://localhost:8765).

use clap::Parser;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;
use uhp_daemon::config::Config;
use uhp_daemon::publish::Qos;
use uhp_view::{ViewOptions, DEFAULT_BIND, DEFAULT_RATE_HZ};

/// Serve the estimates of a running uhp-daemon to Foxglove over WebSocket.
#[derive(Parser)]
#[command(version)]
struct Args {
    /// The daemon's configuration (its iceoryx2 service and cycle period).
    #[arg(short, long)]
    config: PathBuf,
    /// Override outputs.service.
    #[arg(long)]
    service: Option<String>,
    /// Address to listen on. The protocol has no authentication: another
    /// address than the loopback shows the data to everyone who reaches it.
    #[arg(long, default_value = DEFAULT_BIND)]
    bind: SocketAddr,
    /// Estimates per second sent to the clients (at most the cycle rate).
    #[arg(long, default_value_t = DEFAULT_RATE_HZ)]
    rate: f64,
    /// Messages queued per client; when a client reads slower, the oldest are dropped.
    #[arg(long, default_value_t = 1024)]
    client_queue: usize,
    /// Connections open at once (handshaking or served); more are refused
    /// with HTTP 503. Each costs a thread and a file descriptor.
    #[arg(long, default_value_t = 32)]
    max_clients: usize,
    /// Seconds a connection has to complete its WebSocket upgrade.
    #[arg(long, default_value_t = 5.0)]
    handshake_timeout: f64,
    /// Percent of one core a client may cost (its thread, over 2 s); a
    /// client above it is disconnected.
    #[arg(long, default_value_t = 10.0)]
    client_cpu: f64,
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

fn real_main() -> Result<(), String> {
    let a = Args::parse();
    let cfg = Config::load(&a.config).map_err(|e| e.to_string())?;
    let o = &cfg.outputs;
    let opts = ViewOptions {
        service: a.service.unwrap_or_else(|| o.service.clone()),
        qos: Qos::of(o),
        iceoryx2_root: uhp_daemon::ipc_root::Iceoryx2Root::from_setting(o.iceoryx2_root.as_deref()),
        cycle_hz: 1e6 / cfg.bus.period_us as f64,
        rate_hz: a.rate,
        bind: a.bind,
        limits: uhp_view::Limits {
            max_clients: a.max_clients,
            handshake_timeout: seconds(a.handshake_timeout, "handshake-timeout")?,
            client_queue: a.client_queue,
            client_cpu: a.client_cpu / 100.0,
        },
        status_every: seconds(a.status, "status")?,
        duration: a.duration.map(|d| seconds(d, "duration")).transpose()?,
    };
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, stop.clone()).map_err(|e| e.to_string())?;
    }
    let s = uhp_view::run(&opts, &stop).map_err(|e| e.to_string())?;
    eprintln!(
        "uhp-view: stopped; {} estimates received, {} sent, {} lost, {} daemon restarts; {} diagnostics records ({} refused)",
        s.sequence.received, s.sent, s.sequence.lost, s.sequence.restarts, s.diagnostics, s.bad_diagnostics
    );
    Ok(())
}

fn main() -> ExitCode {
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("uhp-view: error: {e}");
            ExitCode::FAILURE
        }
    }
}

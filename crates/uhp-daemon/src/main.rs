//! `uhp-daemon`: run | replay | check-config | echo | stats | recover | layout.
//! Thin: parsing arguments and printing; the work is in the library.

use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use uhp_daemon::config::{Config, Pacing, SourceKind};
use uhp_daemon::daemon::{run, DaemonError, Pipeline, RunOptions};
use uhp_daemon::ipc_root::Iceoryx2Root;
use uhp_daemon::publish::{EstimateSubscriber, Qos};
use uhp_daemon::say;
use uhp_daemon::source::SourceError;

#[derive(Parser)]
#[command(
    name = "uhp-daemon",
    version,
    about = "CAN in, UHP estimates out over iceoryx2, everything logged to MCAP"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(clap::Args)]
struct Common {
    /// Configuration file (TOML).
    #[arg(short, long)]
    config: PathBuf,
    /// Stop after this many seconds of frame time.
    #[arg(long)]
    duration: Option<f64>,
    /// Play sim/replay sources as fast as possible.
    #[arg(long)]
    fast: bool,
    /// Override outputs.mcap_dir.
    #[arg(long)]
    mcap_dir: Option<PathBuf>,
    /// Do not write MCAP.
    #[arg(long)]
    no_mcap: bool,
    /// Override outputs.service.
    #[arg(long)]
    service: Option<String>,
    /// No status line.
    #[arg(short, long)]
    quiet: bool,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run on the configured source.
    Run(Common),
    /// Replay a candump -L log or an MCAP log (file or directory) through the daemon.
    Replay {
        #[command(flatten)]
        common: Common,
        /// The log: *.mcap or a directory of them = MCAP, anything else = candump.
        input: PathBuf,
    },
    /// Validate a configuration (and its DBC and mapping) without starting.
    CheckConfig { config: PathBuf },
    /// Print estimates live.
    Echo {
        #[arg(short, long)]
        config: PathBuf,
        /// Stop after this many estimates.
        #[arg(short = 'n', long)]
        count: Option<u64>,
        /// Give up after this many seconds without an estimate.
        #[arg(long, default_value_t = 5.0)]
        timeout: f64,
    },
    /// Print rates and flags of the live estimates once a second.
    Stats {
        #[arg(short, long)]
        config: PathBuf,
        /// Stop after this many seconds.
        #[arg(long)]
        seconds: Option<f64>,
    },
    /// Rewrite an MCAP log cut by a crash into a complete file.
    Recover { input: PathBuf, output: PathBuf },
    /// Print the byte layout of the iceoryx2 payload.
    Layout,
}

fn main() -> ExitCode {
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say!("uhp-daemon: error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// A line on stdout; false when stdout is gone (a closed pipe, e.g. `| head`):
/// the caller stops printing instead of panicking.
fn print_line(args: std::fmt::Arguments) -> bool {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    o.write_fmt(args)
        .and_then(|_| o.write_all(b"\n"))
        .and_then(|_| o.flush())
        .is_ok()
}

macro_rules! out {
    ($($t:tt)*) => { print_line(format_args!($($t)*)) };
}

fn load(path: &Path) -> Result<(Config, String), DaemonError> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    Ok((Config::load(path)?, text))
}

fn real_main() -> Result<(), DaemonError> {
    match Cli::parse().cmd {
        Cmd::Run(c) => start(c, None),
        Cmd::Replay { common, input } => start(common, Some(input)),
        Cmd::CheckConfig { config } => {
            let (cfg, _) = load(&config)?;
            let p = Pipeline::new(cfg)?;
            p.check_run()?;
            out!(
                "{}: OK ({} source, {} DBC messages, {} expected per cycle)",
                config.display(),
                format!("{:?}", p.config.source.kind).to_lowercase(),
                p.dbc.messages.len(),
                p.mapping.expected.count_ones()
            );
            Ok(())
        }
        Cmd::Echo {
            config,
            count,
            timeout,
        } => subscribe(&config, count, Some(timeout), None, true),
        Cmd::Stats { config, seconds } => subscribe(&config, None, None, seconds, false),
        Cmd::Recover { input, output } => {
            let n = uhp_daemon::mcap_read::recover(&input, &output)?;
            out!(
                "{}: {} messages and {} metadata records recovered into {}; {} damaged pieces skipped",
                input.display(),
                n.messages,
                n.metadata,
                output.display(),
                n.skipped
            );
            Ok(())
        }
        Cmd::Layout => {
            out!(
                "type_name {}  size {}  align {}  layout_version {}",
                uhp_daemon::payload::TYPE_NAME,
                std::mem::size_of::<uhp_daemon::payload::EstimateMessage>(),
                std::mem::align_of::<uhp_daemon::payload::EstimateMessage>(),
                uhp_daemon::payload::LAYOUT_VERSION
            );
            for f in uhp_daemon::payload::layout() {
                if !out!("{:>4} {:<8} {:>2} {}", f.offset, f.ctype, f.count, f.name) {
                    break;
                }
            }
            Ok(())
        }
    }
}

fn start(c: Common, replay: Option<PathBuf>) -> Result<(), DaemonError> {
    let (mut cfg, text) = load(&c.config)?;
    let replaying = replay.is_some();
    if let Some(input) = replay {
        let mcap = input.is_dir() || input.extension().is_some_and(|e| e == "mcap");
        cfg.source.kind = if mcap {
            SourceKind::Mcap
        } else {
            SourceKind::Candump
        };
        // A command-line path is relative to the working directory.
        cfg.source.path = Some(std::env::current_dir().unwrap_or_default().join(input));
    }
    if c.fast {
        cfg.source.pacing = Pacing::Fast;
    }
    if let Some(d) = c.mcap_dir {
        cfg.outputs.mcap_dir = d;
    }
    if c.no_mcap {
        cfg.outputs.mcap = false;
    }
    if let Some(s) = c.service {
        cfg.outputs.service = s;
    }
    let duration = c.duration.map(|d| seconds("--duration", d)).transpose()?;
    let p = Pipeline::new(cfg)?;
    p.check_run()?;
    let source = match p.open_source() {
        // A log named in the file: its key and line too.
        Err(DaemonError::Source(e @ SourceError::File { .. })) if !replaying => {
            return Err(p.config.error_at("source.path", e.to_string()).into())
        }
        r => r?,
    };
    let mut opts = RunOptions::new();
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, opts.stop.clone())
            .map_err(|e| DaemonError::System(e.to_string()))?;
    }
    // SIGHUP (a closed terminal, logrotate): the log goes on in a new file.
    signal_hook::flag::register(signal_hook::consts::SIGHUP, opts.reopen.clone())
        .map_err(|e| DaemonError::System(e.to_string()))?;
    opts.duration = duration;
    opts.status = !c.quiet;
    opts.config_text = text;
    let summary = run(&p, source, opts)?;
    if summary.counters.publish_errors > 0 {
        say!(
            "uhp-daemon: {} publish errors",
            summary.counters.publish_errors
        );
    }
    Ok(())
}

/// A command-line time: finite, positive and representable (no panic, no
/// endless wait on NaN or infinity).
fn seconds(option: &str, s: f64) -> Result<Duration, DaemonError> {
    match Duration::try_from_secs_f64(s) {
        Ok(d) if s > 0.0 => Ok(d),
        _ => Err(DaemonError::System(format!(
            "{option} {s}: must be a positive, finite number of seconds"
        ))),
    }
}

fn subscribe(
    config: &Path,
    count: Option<u64>,
    timeout: Option<f64>,
    seconds_opt: Option<f64>,
    echo: bool,
) -> Result<(), DaemonError> {
    let timeout = timeout.map(|t| seconds("--timeout", t)).transpose()?;
    let stop_after = seconds_opt.map(|t| seconds("--seconds", t)).transpose()?;
    let (cfg, _) = load(config)?;
    let qos = Qos::of(&cfg.outputs);
    let root = Iceoryx2Root::from_setting(cfg.outputs.iceoryx2_root.as_deref());
    let sub = EstimateSubscriber::in_root(&cfg.outputs.service, qos, &root)?;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, stop.clone())
            .map_err(|e| DaemonError::System(e.to_string()))?;
    }
    let start = Instant::now();
    let mut last_rx = Instant::now();
    let mut n = 0u64;
    let (mut window, mut flags, mut last_seq, mut gaps) = (0u64, 0u32, None::<u64>, 0u64);
    let mut next_print = Instant::now() + Duration::from_secs(1);
    let mut announced = false;
    while !stop.load(Ordering::Relaxed) {
        let mut done = false;
        let got = sub.wait_and_drain(Duration::from_millis(100), &mut |m| {
            if done {
                return;
            }
            let e = &m.estimate;
            if let Some(s) = last_seq {
                gaps += m.header.sequence.saturating_sub(s + 1);
            }
            last_seq = Some(m.header.sequence);
            flags |= e.flags;
            window += 1;
            n += 1;
            if echo && !out!(
                    "seq {} t {:.3} x_cn [{:+.5} {:+.5} {:+.5}] m  f_cn [{:+.2} {:+.2} {:+.2}] N  flags {:#x} cycle {:#x}",
                    m.header.sequence, e.t, e.x_cn[0], e.x_cn[1], e.x_cn[2], e.f_cn[0], e.f_cn[1], e.f_cn[2], e.flags,
                    m.header.cycle_flags
                ) {
                done = true; // stdout closed
            }
            if count.is_some_and(|c| n >= c) {
                done = true;
            }
        })?;
        if got > 0 && !announced {
            announced = true;
            eprintln!(
                "uhp-daemon: `{}` is published by {}",
                cfg.outputs.service,
                sub.publishers().join(", ")
            );
        }
        if done {
            break;
        }
        if got > 0 {
            last_rx = Instant::now();
        } else if let Some(t) = timeout.filter(|&t| last_rx.elapsed() > t) {
            return Err(DaemonError::System(format!(
                "no estimate on `{}` for {:.1} s",
                cfg.outputs.service,
                t.as_secs_f64()
            )));
        }
        if !echo && Instant::now() >= next_print {
            if !out!("{window} estimates/s  total {n}  sequence gaps {gaps}  flags seen {flags:#x}")
            {
                break; // stdout closed
            }
            window = 0;
            flags = 0;
            next_print += Duration::from_secs(1);
        }
        if stop_after.is_some_and(|s| start.elapsed() >= s) {
            break;
        }
    }
    Ok(())
}

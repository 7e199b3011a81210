//! `uhp-daemon`: run | replay | check-config | echo | stats | recover | layout | identify.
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
    /// Fit the robot's parameters to a recorded log (docs/identification.md).
    Identify {
        /// The log: an MCAP file or a directory of them.
        log: PathBuf,
        /// Configuration that decodes the log (DBC, mapping) and whose
        /// parameters are the prior.
        #[arg(short, long)]
        config: PathBuf,
        /// Parameter file to write (load it with `params_file = ...`).
        #[arg(short, long, default_value = "robot-params.toml")]
        out: PathBuf,
        /// Measured-vs-predicted figure (PNG).
        #[arg(long, default_value = "identification.png")]
        plot: PathBuf,
        /// Keep these parameters at the prior (Params names, e.g. m_e3).
        #[arg(long)]
        hold: Vec<String>,
        /// Largest relative 1-sigma of an identified parameter (default: 3 sigma <= 2 %).
        #[arg(long, default_value_t = 0.02 / 3.0)]
        threshold: f64,
    },
}

fn main() -> ExitCode {
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("uhp-daemon: error: {e}");
            ExitCode::FAILURE
        }
    }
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
            println!(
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
            let n = uhp_daemon::mcap_log::recover(&input, &output)?;
            println!(
                "{}: {n} messages recovered into {}",
                input.display(),
                output.display()
            );
            Ok(())
        }
        Cmd::Identify {
            log,
            config,
            out,
            plot,
            hold,
            threshold,
        } => identify(&log, &config, &out, &plot, hold, threshold),
        Cmd::Layout => {
            println!(
                "type_name {}  size {}  align {}  layout_version {}",
                uhp_daemon::payload::TYPE_NAME,
                std::mem::size_of::<uhp_daemon::payload::EstimateMessage>(),
                std::mem::align_of::<uhp_daemon::payload::EstimateMessage>(),
                uhp_daemon::payload::LAYOUT_VERSION
            );
            for f in uhp_daemon::payload::layout() {
                println!("{:>4} {:<8} {:>2} {}", f.offset, f.ctype, f.count, f.name);
            }
            Ok(())
        }
    }
}

fn start(c: Common, replay: Option<PathBuf>) -> Result<(), DaemonError> {
    let (mut cfg, text) = load(&c.config)?;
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
    let duration = match c.duration {
        Some(d) if !(d.is_finite() && d > 0.0) => {
            return Err(DaemonError::System(format!(
                "--duration {d}: must be a positive number of seconds"
            )))
        }
        d => d.map(Duration::from_secs_f64),
    };
    let p = Pipeline::new(cfg)?;
    let source = p.open_source()?;
    let mut opts = RunOptions::new();
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, opts.stop.clone())
            .map_err(|e| DaemonError::System(e.to_string()))?;
    }
    opts.duration = duration;
    opts.status = !c.quiet;
    opts.config_text = text;
    let summary = run(&p, source, opts)?;
    if summary.counters.publish_errors > 0 {
        eprintln!(
            "uhp-daemon: {} publish errors",
            summary.counters.publish_errors
        );
    }
    Ok(())
}

fn identify(
    log: &Path,
    config: &Path,
    out: &Path,
    plot: &Path,
    hold: Vec<String>,
    threshold: f64,
) -> Result<(), DaemonError> {
    use uhp_daemon::identify::{identify, samples_from_log, IdentOptions};
    let sys = |e: uhp_daemon::identify::IdentError| DaemonError::System(e.to_string());
    let (cfg, _) = load(config)?;
    let prior = cfg.params;
    let p = Pipeline::new(cfg)?;
    let samples = samples_from_log(log, p.assembler()).map_err(sys)?;
    let mut o = IdentOptions {
        threshold,
        ..Default::default()
    };
    o.hold.extend(hold);
    let r = identify(&samples, &prior, &o).map_err(sys)?;
    r.write_toml(out, &log.display().to_string()).map_err(sys)?;
    println!(
        "{}: {} samples, {:.1} s used, bar tilt up to {:.1} deg",
        log.display(),
        r.stats.samples,
        r.stats.seconds,
        r.stats.max_tilt_deg
    );
    for f in &r.fitted {
        println!(
            "  {:<8} {:>13.6e} +- {:<10.3e} prior {:>13.6e}  {}",
            f.name, f.value, f.sigma, f.prior, f.note
        );
    }
    for (g, n, a, b) in &r.residuals {
        println!("  residual {g}: {n} rows, RMS {a:.4} with the prior, {b:.4} with the fit");
    }
    println!("wrote {}", out.display());
    match r.plot(plot, 20.0) {
        Ok(()) => println!("wrote {}", plot.display()),
        Err(e) => eprintln!("uhp-daemon: no plot: {e}"),
    }
    Ok(())
}

fn subscribe(
    config: &Path,
    count: Option<u64>,
    timeout: Option<f64>,
    seconds: Option<f64>,
    echo: bool,
) -> Result<(), DaemonError> {
    let (cfg, _) = load(config)?;
    let qos = Qos {
        subscriber_buffer: cfg.outputs.subscriber_buffer,
        max_subscribers: cfg.outputs.max_subscribers,
    };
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
            if echo {
                println!(
                    "seq {} t {:.3} x_cn [{:+.5} {:+.5} {:+.5}] m  f_cn [{:+.2} {:+.2} {:+.2}] N  flags {:#x} cycle {:#x}",
                    m.header.sequence, e.t, e.x_cn[0], e.x_cn[1], e.x_cn[2], e.f_cn[0], e.f_cn[1], e.f_cn[2], e.flags,
                    m.header.cycle_flags
                );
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
        } else if timeout.is_some_and(|t| last_rx.elapsed().as_secs_f64() > t) {
            return Err(DaemonError::System(format!(
                "no estimate on `{}` for {:.1} s",
                cfg.outputs.service,
                timeout.unwrap_or(0.0)
            )));
        }
        if !echo && Instant::now() >= next_print {
            println!(
                "{window} estimates/s  total {n}  sequence gaps {gaps}  flags seen {flags:#x}"
            );
            window = 0;
            flags = 0;
            next_print += Duration::from_secs(1);
        }
        if seconds.is_some_and(|s| start.elapsed().as_secs_f64() >= s) {
            break;
        }
    }
    Ok(())
}

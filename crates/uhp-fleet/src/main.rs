//! `uhp-fleet`: a synthetic clinic on the simulated robot. Several robots
//! (each with its own true parameters, so the estimator's nominal ones
//! mismatch a little), patients who train on them over weeks and improve
//! (the simulated patient's reach, pull and pace grow), faults injected into
//! some sessions and one session cut by a crash. Every session runs through
//! the daemon's own loop (assembler, estimator, iceoryx2, MCAP writer) as fast
//! as possible, on a frame clock moved to the session's planned start, so the
//! logs are exactly what `uhp-daemon run` writes. A `manifest.jsonl` records
//! what was planned (the truth the tests compare the dataset with).

mod plan;

use clap::Parser;
use plan::{FaultPlan, FleetSpec, SessionPlan};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};
use uhp_daemon::config::{Config, Pacing};
use uhp_daemon::daemon::{run, Pipeline, RunOptions};
use uhp_daemon::frame::CanFrame;
use uhp_daemon::source::{FrameFeed, Paced};
use uhp_faults::{Fault, FaultKind, FaultyFeed};

#[derive(Parser)]
#[command(
    name = "uhp-fleet",
    version,
    about = "Generate a synthetic fleet of therapy-session MCAP logs on the simulated robot"
)]
struct Cli {
    /// Output directory (one sub-directory of logs per robot, and manifest.jsonl).
    #[arg(long)]
    out: PathBuf,
    /// Base daemon configuration (its [params] are the estimator's, its [sim] the start of each session's).
    #[arg(long, default_value = "config/sim.toml")]
    config: PathBuf,
    #[arg(long, default_value_t = 2)]
    robots: usize,
    #[arg(long, default_value_t = 3)]
    patients: usize,
    #[arg(long, default_value_t = 4)]
    weeks: usize,
    #[arg(long, default_value_t = 2)]
    sessions_per_week: usize,
    /// Length of each session (s of frame time).
    #[arg(long, default_value_t = 20.0)]
    seconds: f64,
    /// Monday of the first week (YYYY-MM-DD, UTC).
    #[arg(long, default_value = "2026-01-05")]
    start: String,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Sessions simulated at the same time.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// No crash-cut session (a clean fleet, for benchmarks).
    #[arg(long)]
    no_cut: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match generate(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("uhp-fleet: {e}");
            ExitCode::from(2)
        }
    }
}

fn generate(cli: &Cli) -> Result<(), String> {
    let base = Config::load(&cli.config).map_err(|e| e.to_string())?;
    let pipeline = Pipeline::new(base.clone()).map_err(|e| e.to_string())?;
    let spec = FleetSpec {
        robots: cli.robots,
        patients: cli.patients,
        weeks: cli.weeks,
        sessions_per_week: cli.sessions_per_week,
        seconds: cli.seconds,
        start_day: plan::days_from_date(&cli.start)?,
        seed: cli.seed,
        cut_one: !cli.no_cut,
    };
    let sessions = plan::plan(&spec, &base.sim)?;
    std::fs::create_dir_all(&cli.out).map_err(|e| format!("{}: {e}", cli.out.display()))?;
    let manifest_path = cli.out.join("manifest.jsonl");
    let manifest = Mutex::new(
        std::fs::File::create(&manifest_path)
            .map_err(|e| format!("{}: {e}", manifest_path.display()))?,
    );
    let next = AtomicUsize::new(0);
    let failed: Mutex<Vec<String>> = Mutex::new(Vec::new());
    let t0 = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..cli.jobs.max(1) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(p) = sessions.get(i) else { break };
                match run_session(&pipeline, p, &cli.out) {
                    Ok(line) => {
                        let mut m = manifest.lock().unwrap_or_else(|e| e.into_inner());
                        let _ = writeln!(m, "{line}");
                    }
                    Err(e) => failed
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .push(format!("session {i}: {e}")),
                }
            });
        }
    });
    let failed = failed.into_inner().unwrap_or_default();
    if !failed.is_empty() {
        return Err(failed.join("; "));
    }
    eprintln!(
        "uhp-fleet: {} sessions ({:.0} s of robot time) in {:.1} s -> {}",
        sessions.len(),
        sessions.len() as f64 * cli.seconds,
        t0.elapsed().as_secs_f64(),
        cli.out.display()
    );
    Ok(())
}

/// The frames of a feed on a clock moved so that the first frame is at `to_ns`.
struct Shifted<F> {
    inner: F,
    to_ns: u64,
    offset: Option<i64>,
}

impl<F: FrameFeed> FrameFeed for Shifted<F> {
    fn next_frame(&mut self) -> Option<Result<CanFrame, &'static str>> {
        let r = self.inner.next_frame()?;
        Some(r.map(|mut f| {
            let off = *self.offset.get_or_insert(self.to_ns as i64 - f.t_ns as i64);
            f.t_ns = (f.t_ns as i64 + off) as u64;
            f
        }))
    }
    fn encode_clamped(&self) -> u64 {
        self.inner.encode_clamped()
    }
    fn describe(&self) -> String {
        format!(
            "{} (uhp-fleet: frame clock moved to {})",
            self.inner.describe(),
            uhp_daemon::mcap_writer::utc_stamp(
                std::time::UNIX_EPOCH + Duration::from_nanos(self.to_ns)
            )
        )
    }
}

const SYNC_ID: u32 = 0x080;

fn faults(p: &SessionPlan) -> Vec<Fault> {
    p.faults
        .iter()
        .map(|f| match *f {
            FaultPlan::StuckPotentiometer { from, to } => Fault::new(
                from..to,
                FaultKind::Stuck {
                    signal: "DRIVE1_TPDO2.analog_input_1",
                },
            ),
            FaultPlan::LostFrames { p, seed } => {
                Fault::new(0..u64::MAX, FaultKind::DropRandom { p, seed })
            }
            FaultPlan::BusOff { from, to } => Fault::new(from..to, FaultKind::BusOff),
        })
        .collect()
}

/// One session through the daemon's loop; returns its manifest line.
fn run_session(base: &Pipeline, p: &SessionPlan, out: &Path) -> Result<String, String> {
    let mut cfg = base.config.clone();
    cfg.robot_id = p.robot_id.clone();
    cfg.metadata
        .insert("patient_id".into(), p.patient_id.clone());
    cfg.sim = p.sim;
    cfg.source.pacing = Pacing::Fast;
    let o = &mut cfg.outputs;
    o.mcap = true;
    o.mcap_dir = out.join(&p.robot_id);
    o.mcap_prefix = p.robot_id.clone();
    o.service = format!(
        "uhp-fleet/{}/{}/{}",
        std::process::id(),
        p.index,
        uhp_daemon::source::realtime_ns()
    );
    o.status_ms = 0;
    let pipeline = Pipeline::with_dbc(cfg, base.dbc.clone()).map_err(|e| e.to_string())?;
    let sim = pipeline
        .sim_feed_with(p.true_params)
        .map_err(|e| e.to_string())?;
    let faulty = FaultyFeed::new(sim, pipeline.dbc.clone(), SYNC_ID, faults(p))?;
    let feed = Shifted {
        inner: faulty,
        to_ns: p.start_ns,
        offset: None,
    };
    let mut opts = RunOptions::new();
    opts.duration = Some(Duration::from_secs_f64(p.seconds));
    opts.status = false;
    opts.config_text = base.config.text.clone();
    let summary = run(&pipeline, Box::new(Paced::new(feed, Pacing::Fast)), opts)
        .map_err(|e| e.to_string())?;
    let files = summary.log.map(|l| l.files).unwrap_or_default();
    let mut cut_at = None;
    if p.cut {
        let f = files.last().ok_or("the cut session wrote no log")?;
        cut_at = Some(cut(f, 0.6)?);
    }
    let faults: Vec<String> = p.faults.iter().map(|f| format!("{f:?}")).collect();
    let line = serde_json::json!({
        "robot_id": p.robot_id,
        "patient_id": p.patient_id,
        "week": p.week,
        "start_ns": p.start_ns,
        "seconds": p.seconds,
        "seed": p.sim.seed,
        "human": {
            "stiffness": p.sim.human.stiffness,
            "damping": p.sim.human.damping,
            "amplitude": p.sim.human.amplitude,
            "period": p.sim.human.period,
            "variation": p.sim.human.variation,
        },
        "k_s_true": p.true_params.k_s,
        "faults": faults,
        "cut_at_bytes": cut_at,
        "files": files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
        "cycles": summary.counters.cycles,
    });
    Ok(line.to_string())
}

/// Truncate a finished log to `fraction` of its bytes: what a crash (SIGKILL,
/// power loss) leaves of a file, a chunk torn in the middle and no summary.
fn cut(path: &Path, fraction: f64) -> Result<u64, String> {
    let err = |e: std::io::Error| format!("{}: {e}", path.display());
    let f = std::fs::OpenOptions::new()
        .write(true)
        .open(path)
        .map_err(err)?;
    let len = f.metadata().map_err(err)?.len();
    let at = (len as f64 * fraction) as u64;
    f.set_len(at).map_err(err)?;
    Ok(at)
}

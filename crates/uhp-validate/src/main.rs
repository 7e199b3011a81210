//! `uhp-validate`: the six scenarios on the simulated robot, every estimator
//! variant side by side, and the force sensor's characterization, written to
//! docs/validation.md and docs/figures/.
//!
//! `cargo run --release -p uhp-validate [-- --short] [-- --out DIR]`
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;
use uhp_validate::{figures, report, run, scenario};

struct Args {
    short: bool,
    out: PathBuf,
}

fn args() -> Result<Args, String> {
    let mut a = Args {
        short: false,
        out: PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs")),
    };
    let mut it = std::env::args().skip(1);
    while let Some(x) = it.next() {
        match x.as_str() {
            "--short" => a.short = true,
            "--out" => a.out = it.next().ok_or("--out needs a directory")?.into(),
            "-h" | "--help" => {
                return Err(
                    "usage: uhp-validate [--short] [--out DIR]\n  --short  4 s per scenario \
                    instead of 20 s\n  --out    where validation.md and figures/ go (default: the \
                    repository's docs/)"
                        .into(),
                )
            }
            other => return Err(format!("unknown argument `{other}` (try --help)")),
        }
    }
    Ok(a)
}

fn main() {
    if let Err(e) = real_main() {
        eprintln!("uhp-validate: {e}");
        std::process::exit(1);
    }
}

fn real_main() -> Result<(), String> {
    let a = args()?;
    uhp_plot::ensure_font()?;
    let start = Instant::now();
    let scenarios = scenario::all(if a.short { 4.0 } else { 20.0 });
    let threads = std::thread::available_parallelism()
        .map_or(2, |n| n.get())
        .min(scenarios.len());
    let mut printed = 0;
    let results = run::run_all(&scenarios, threads, |done, total, finished| {
        for f in &finished[printed..] {
            eprintln!("\r  done: {f}                    ");
        }
        printed = finished.len();
        eprint!(
            "\rsimulating and estimating: {:5.1} % ({done}/{total} samples)",
            100.0 * done as f64 / total as f64
        );
        let _ = std::io::stderr().flush();
    })?;
    eprintln!();
    eprint!("timing the estimator step ...");
    let step_ns = run::step_cost_ns(&results);
    eprintln!(" {step_ns:.0} ns");
    let fig_dir = a.out.join("figures");
    std::fs::create_dir_all(&fig_dir).map_err(|e| format!("{}: {e}", fig_dir.display()))?;
    let mut figs = Vec::new();
    for r in &results {
        eprint!("\rfigures of scenario {} ...", r.scenario.id);
        figs.push(figures::write(r, &fig_dir)?);
    }
    eprintln!();
    let mut md = report::markdown(
        &results,
        &figs,
        start.elapsed().as_secs_f64(),
        a.short,
        step_ns,
    );
    eprint!("\rcharacterizing the virtual force sensor ...");
    let sensor = uhp_validate::sensor::characterize(if a.short { 4.0 } else { 12.0 });
    let sensor_fig = uhp_validate::sensor::figure(&sensor, &fig_dir)?;
    md.push('\n');
    md.push_str(&uhp_validate::sensor::markdown(&sensor, &sensor_fig));
    eprintln!(" done");
    eprint!("the force sensor against its floor ...");
    let floors_path = fig_dir.join("force-floors.csv");
    // The bound tool's floors (tools/force_sensor_bound.py); without them the
    // section gives the errors and the coverage, and says why.
    let (floors, floors_note) = match std::fs::read_to_string(&floors_path) {
        Ok(t) => (
            uhp_validate::floors::parse_floors(&t)
                .map_err(|e| format!("{}: {e}", floors_path.display()))?,
            format!(
                "`{}`, made by tools/force_sensor_bound.py.",
                floors_path.display()
            ),
        ),
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(format!("{}: {e}", floors_path.display()))
        }
        Err(_) => (
            Default::default(),
            "none yet: tools/force_sensor_bound.py's two methods do not agree on these patients \
             (docs/model.md Sec. 8.6), so no floor is given and no ratio."
                .to_string(),
        ),
    };
    let against = uhp_validate::floors::report(&floors);
    let floors_fig = uhp_validate::floors::figure(&against, &fig_dir)?;
    md.push('\n');
    md.push_str(&uhp_validate::floors::markdown(
        &against,
        floors_fig.as_deref(),
        &floors_note,
    ));
    eprintln!(" done");
    let path = a.out.join("validation.md");
    // Sections written by hand into the report survive its regeneration.
    if let Ok(old) = std::fs::read_to_string(&path) {
        for kept in report::kept_sections(&old) {
            md.push('\n');
            md.push_str(kept);
            md.push('\n');
        }
    }
    std::fs::write(&path, &md).map_err(|e| format!("{}: {e}", path.display()))?;
    for r in &results {
        for c in uhp_validate::targets::checks(r) {
            println!(
                "scenario {} {:<60} ours {:>8.3} plain {:>8.3} target <= {:<5} {}",
                c.scenario,
                format!("{} ({})", c.metric, c.unit),
                c.ours,
                c.plain,
                c.target,
                if c.met() { "met" } else { "MISSED" }
            );
        }
    }
    eprintln!(
        "wrote {} and {} figures in {:.1} s",
        path.display(),
        figs.iter().map(Vec::len).sum::<usize>(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

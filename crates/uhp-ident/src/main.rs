//! `uhp-ident`: fit the robot's parameters to a recorded log and write the
//! parameter file the daemon loads (docs/identification.md). Thin: parsing
//! arguments and printing; the work is in the library.

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use uhp_daemon::config::Config;
use uhp_daemon::daemon::Pipeline;
use uhp_ident::{identify, samples_from_log, IdentOptions};

#[derive(Parser)]
#[command(
    name = "uhp-ident",
    version,
    about = "Fit the UHP's parameters to a recorded log (docs/identification.md)"
)]
struct Cli {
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
    /// Fraction of the log, at its end, held out of the fit to check it.
    #[arg(long, default_value_t = 1.0 / 3.0)]
    holdout: f64,
    /// Write the file even when the held-out check finds the fit worse
    /// than the prior (with a warning in it).
    #[arg(long)]
    write_anyway: bool,
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("uhp-ident: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(a: Cli) -> Result<(), String> {
    let cfg = Config::load(&a.config).map_err(|e| e.to_string())?;
    let prior = cfg.params;
    let estimator = cfg.estimator;
    let p = Pipeline::new(cfg).map_err(|e| e.to_string())?;
    let samples = samples_from_log(&a.log, p.assembler()).map_err(|e| e.to_string())?;
    let mut o = IdentOptions {
        threshold: a.threshold,
        holdout: a.holdout,
        estimator,
        write_if_worse: a.write_anyway,
        ..Default::default()
    };
    o.hold.extend(a.hold);
    let r = identify(&samples, &prior, &o).map_err(|e| e.to_string())?;
    println!(
        "{}: {} samples, {:.1} s used, bar tilt up to {:.1} deg",
        a.log.display(),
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
    for (g, n, before, after) in &r.residuals {
        println!(
            "  residual {g}: {n} rows, RMS {before:.4} with the prior, {after:.4} with the fit"
        );
    }
    let h = &r.held_out;
    println!(
        "held out of the fit: {:.1} s from t = {:.1} s; written: {}",
        h.seconds, h.from_t, h.chosen
    );
    for f in &h.figures {
        println!(
            "  {}: {:.4} {} with the prior, {:.4} with the fit{}",
            f.name,
            f.prior,
            f.unit,
            f.fit,
            if f.worse(h.tolerance) { "  WORSE" } else { "" }
        );
    }
    println!("held-out check: {}", r.verdict());
    if !h.worse().is_empty() && a.write_anyway {
        eprintln!(
            "uhp-ident: WARNING: writing {} although the fit is worse than the prior on held-out data",
            a.out.display()
        );
    }
    r.write_toml(&a.out, &a.log.display().to_string())
        .map_err(|e| e.to_string())?;
    println!("wrote {}", a.out.display());
    match r.plot(&a.plot, 20.0) {
        Ok(()) => println!("wrote {}", a.plot.display()),
        Err(e) => eprintln!("uhp-ident: no plot: {e}"),
    }
    Ok(())
}

//! The `uhp-ident` binary end to end: an excitation recorded to MCAP by the
//! daemon's own loop on its simulated robot, fitted by the binary, and the
//! parameter file it writes loaded by the daemon's configuration.
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;
use uhp_daemon::config::{Config, Pacing};
use uhp_daemon::daemon::Pipeline;

const CONFIG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../config/ident-excitation.toml"
);

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("uhp-ident-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn record(seconds: u64, dir: &Path) {
    let mut cfg = Config::load(Path::new(CONFIG)).unwrap();
    cfg.source.pacing = Pacing::Fast;
    cfg.outputs.mcap_dir = dir.to_path_buf();
    cfg.outputs.service = format!("uhp-test/ident-cli/{}", std::process::id());
    let p = Pipeline::new(cfg).unwrap();
    p.run_for(Duration::from_secs(seconds)).unwrap();
}

fn uhp_ident(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_uhp-ident"))
        .args(args)
        .output()
        .expect("uhp-ident runs")
}

#[test]
fn fits_a_recorded_excitation_and_writes_a_file_the_daemon_loads() {
    let dir = scratch("fit");
    let logs = dir.join("logs");
    record(16, &logs);
    let (out, png) = (dir.join("robot-params.toml"), dir.join("fit.png"));
    let o = uhp_ident(&[
        logs.as_os_str(),
        "--config".as_ref(),
        CONFIG.as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
        "--plot".as_ref(),
        png.as_os_str(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("held-out check:"), "{stdout}");
    assert!(
        stdout.contains(&format!("wrote {}", out.display())),
        "{stdout}"
    );
    // The daemon's configuration takes the file as its parameters.
    let cfg_path = dir.join("daemon.toml");
    let dbc = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/uhp.dbc");
    let text = format!(
        "params_file = \"{}\"\n\n[bus]\ndbc = \"{dbc}\"\n",
        out.display()
    );
    std::fs::write(&cfg_path, text).unwrap();
    let loaded = Config::load(&cfg_path).unwrap();
    let written = std::fs::read_to_string(&out).unwrap();
    assert!(
        written.starts_with("# Robot parameters fitted by `uhp-ident`"),
        "{written}"
    );
    let file: uhp_daemon::params_file::ParamsFile = toml::from_str(&written).unwrap();
    assert_eq!(loaded.params, file.params);
    assert!(file.identification.is_some());
}

#[test]
fn a_missing_log_is_an_error_naming_it() {
    let dir = scratch("missing");
    let (log, out) = (dir.join("none.mcap"), dir.join("robot-params.toml"));
    let o = uhp_ident(&[
        log.as_os_str(),
        "--config".as_ref(),
        CONFIG.as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.starts_with("uhp-ident: ") && stderr.contains("none.mcap"),
        "{stderr}"
    );
    assert!(!out.exists());
}

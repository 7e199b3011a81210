//! SIGKILL mid-log leaves a readable file (all but the last chunk); SIGTERM
//! closes it cleanly; a restarted daemon never overwrites an old file.

mod common;
use common::*;
use std::time::{Duration, Instant};

/// Wait until the live log holds at least `n` flushed estimates (no timing
/// assumption: the daemon may run as slowly as the machine makes it).
fn wait_for_estimates(dir: &std::path::Path, n: usize) -> usize {
    let start = Instant::now();
    loop {
        let logs = dir.join("logs");
        let files = if logs.is_dir() {
            uhp_daemon::mcap_read::log_files(&logs).unwrap()
        } else {
            vec![]
        };
        if let Some(f) = files.first() {
            let got = read_log(f).estimates.len();
            if got >= n {
                return got;
            }
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the log never held {n} estimates"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn sigkill_leaves_a_readable_log_and_a_restart_does_not_overwrite_it() {
    let dir = scratch("sigkill");
    let config = write_config(&dir, &service("sigkill"), "kind = \"sim\"", "", "");
    let mut child = spawn(&["run", "--config", config.to_str().unwrap()]);
    let seen = wait_for_estimates(&dir, 1000);
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let path = only_log(&dir);
    let cut = read_log(&path);
    // Everything flushed before the kill is still there.
    assert!(
        cut.estimates.len() >= seen,
        "{} estimates survived of {seen} flushed",
        cut.estimates.len()
    );
    assert!(cut.frames.len() >= 7 * seen);
    for (i, m) in cut.estimates.iter().enumerate() {
        assert_eq!(
            m.header.sequence, i as u64,
            "recovered estimates are contiguous"
        );
    }
    assert!(
        mcap::Summary::read(&std::fs::read(&path).unwrap())
            .map(|s| s.is_none())
            .unwrap_or(true),
        "no summary after SIGKILL"
    );

    // `recover` rewrites it into a complete file.
    let fixed = dir.join("recovered.mcap");
    run_ok(&["recover", path.to_str().unwrap(), fixed.to_str().unwrap()]);
    let rec = read_log(&fixed);
    assert_eq!(rec.errors, 0);
    assert_eq!(rec.estimates.len(), cut.estimates.len());
    assert!(mcap::Summary::read(&std::fs::read(&fixed).unwrap())
        .unwrap()
        .is_some());

    // A restart in the same directory writes a new file.
    let before = std::fs::read(&path).unwrap();
    run_ok(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--duration",
        "0.3",
        "-q",
    ]);
    let files = uhp_daemon::mcap_read::log_files(&dir.join("logs")).unwrap();
    assert_eq!(files.len(), 2, "{files:?}");
    assert_eq!(std::fs::read(&path).unwrap(), before, "old log untouched");
}

#[test]
fn sigterm_closes_the_log_cleanly() {
    let dir = scratch("sigterm");
    let config = write_config(&dir, &service("sigterm"), "kind = \"sim\"", "", "");
    let child = spawn(&["run", "--config", config.to_str().unwrap()]);
    let seen = wait_for_estimates(&dir, 500);
    // SAFETY: signalling our own child.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let path = only_log(&dir);
    let log = read_log(&path);
    assert_eq!(log.errors, 0, "clean file");
    assert!(log.estimates.len() >= seen);
    let s = mcap::Summary::read(&std::fs::read(&path).unwrap())
        .unwrap()
        .expect("summary written on SIGTERM");
    let counts: u64 = s.stats.map(|st| st.message_count).unwrap_or(0);
    assert_eq!(
        counts as usize,
        log.frames.len() + log.estimates.len() + log.diagnostics
    );
}

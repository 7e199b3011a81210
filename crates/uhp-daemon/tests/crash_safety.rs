//! Crash safety beyond tests/signals.rs (SIGKILL cut file, SIGTERM, restart
//! into a new file): a full disk stops logging while publishing goes on; the
//! iceoryx2 resources of a SIGKILLed daemon are cleaned up by the next start,
//! whose subscribers get every cycle from 0; restarts within one second never
//! overwrite. The full-disk test mounts a tmpfs and needs root
//! (`common::mount_tmpfs`: without root it fails, or with UHP_TEST_NO_ROOT=1
//! reports NOT CHECKED).

mod common;
use common::*;
use std::time::{Duration, Instant};

#[test]
fn a_full_disk_stops_logging_with_a_clear_error_while_publishing_goes_on() {
    let dir = scratch("full-disk");
    let logs = dir.join("logs");
    let Some(_tmpfs) = mount_tmpfs(&logs, "2m") else {
        return;
    };

    let svc = service("full-disk");
    // Uncompressed: ~1 MB/s of frame time, so 2 MiB fill after ~2 s.
    let config = write_config(
        &dir,
        &svc,
        "kind = \"sim\"\npacing = \"fast\"",
        // 64 KiB chunks close by size: what was logged before the disk
        // filled reads back however fast the run goes (with the 4 MiB
        // default only the periodic flush closes one below 2 MiB).
        "compression = \"none\"\nchunk_bytes = 65536",
        "",
    );
    let sub = subscriber(&svc);
    let cfg = config.to_str().unwrap();
    let (got, out) = run_receiving(&sub, &["run", "--config", cfg, "--duration", "8"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Publishing went on to the end: all 8000 cycles, no gap.
    assert_eq!(got.len(), 8000, "published through the full disk");
    assert!(got.iter().enumerate().all(|(i, &s)| s == i as u64));
    // Logging stopped with a clear error (exit code 1 at the end).
    assert!(!out.status.success(), "{stderr}");
    // The error names the file and the cause, and is said when logging
    // stops (before the run's final status), not only at exit.
    let file = uhp_daemon::mcap_read::log_files(&logs).unwrap()[0].clone();
    let stopped = format!(
        "uhp-daemon: MCAP logging stopped: MCAP log {}: ",
        file.display()
    );
    let at = stderr
        .find(&stopped)
        .unwrap_or_else(|| panic!("clear error: {stderr}"));
    let line = stderr[at..].lines().next().unwrap();
    assert!(
        line.contains("No space left on device"),
        "names ENOSPC: {line}"
    );
    assert!(line.contains("estimates are still published"), "{line}");
    let end = stderr
        .find("uhp-daemon: stopped; MCAP:")
        .unwrap_or_else(|| panic!("final status: {stderr}"));
    assert!(at < end, "said when it happened: {stderr}");
    assert!(
        stderr.contains(&format!("uhp-daemon: error: MCAP log {}", file.display()))
            && stderr.contains("No space left on device"),
        "exit error: {stderr}"
    );
    assert!(stderr.contains("log drops"), "{stderr}");
    eprintln!("full disk: {}", stderr.lines().last().unwrap_or(""));
    // What was written before the disk filled reads back.
    let files = uhp_daemon::mcap_read::log_files(&logs).unwrap();
    let log = read_log(&files[0]);
    assert!(
        log.estimates.len() > 100,
        "{} estimates",
        log.estimates.len()
    );
    for (i, m) in log.estimates.iter().enumerate() {
        assert_eq!(m.header.sequence, i as u64);
    }
    eprintln!(
        "full disk: {} of 8000 estimates logged before ENOSPC",
        log.estimates.len()
    );
}

#[test]
fn a_restart_after_sigkill_publishes_again_from_cycle_0() {
    let dir = scratch("iox-cleanup");
    let svc = service("iox-cleanup");
    let config = write_config(&dir, &svc, "kind = \"sim\"", "", "");
    let sub = subscriber(&svc);
    let mut child = spawn(&["run", "--config", config.to_str().unwrap(), "--no-mcap"]);
    let mut first = Vec::new();
    let start = Instant::now();
    while first.len() < 200 {
        sub.wait_and_drain(Duration::from_millis(50), &mut |m| {
            first.push(m.header.sequence)
        })
        .unwrap();
        assert!(start.elapsed() < Duration::from_secs(60), "no estimates");
    }
    child.kill().unwrap(); // SIGKILL: its publisher port stays behind
    child.wait().unwrap();
    drop(sub);
    // The restart on the same service must clean up the dead publisher (one
    // publisher per service: otherwise it is refused) and publish from 0.
    let sub = subscriber(&svc);
    let child = spawn(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--no-mcap",
        "--duration",
        "1",
    ]);
    let mut second = Vec::new();
    let start = Instant::now();
    let mut child = child;
    let mut exited = None;
    loop {
        let n = sub
            .wait_and_drain(Duration::from_millis(50), &mut |m| {
                second.push(m.header.sequence)
            })
            .unwrap();
        if exited.is_none() {
            exited = child.try_wait().unwrap();
        } else if n == 0 {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "restart hung");
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        exited.unwrap().success(),
        "restart refused: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!second.is_empty(), "nothing from the restarted daemon");
    assert_eq!(second[0], 0, "the restarted daemon's first cycle");
    assert!(second.iter().enumerate().all(|(i, &s)| s == i as u64));
}

#[test]
fn restarts_within_one_second_never_overwrite() {
    let dir = scratch("restarts");
    let config = write_config(
        &dir,
        &service("restarts"),
        "kind = \"sim\"\npacing = \"fast\"",
        "",
        "",
    );
    for _ in 0..3 {
        run_ok(&[
            "run",
            "--config",
            config.to_str().unwrap(),
            "--duration",
            "0.05",
            "-q",
        ]);
    }
    let files = uhp_daemon::mcap_read::log_files(&dir.join("logs")).unwrap();
    assert_eq!(files.len(), 3, "{files:?}");
    for f in &files {
        assert_eq!(read_log(f).estimates.len(), 50, "{}", f.display());
    }
}

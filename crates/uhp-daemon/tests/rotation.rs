//! Log rotation: a long run is split into several files, none overwritten,
//! each readable on its own; replaying the directory gives the same
//! estimates as the live run, bit for bit. A replay "as recorded" is paced:
//! it cannot finish before the recorded span (a lower bound that sleeping
//! guarantees; no performance timing).

mod common;
use common::*;
use std::time::{Duration, Instant};
use uhp_daemon::mcap_read::log_files;

#[test]
fn rotated_logs_replay_as_one_run() {
    let dir = scratch("rotation");
    let config = write_config(
        &dir,
        &service("rotation"),
        "kind = \"sim\"\npacing = \"fast\"",
        // Rotation is decided at each flush: flush often enough that a fast
        // run (8 s of frames in well under a second) crosses several.
        "rotate_mib = 1\nflush_ms = 10",
        "",
    );
    run_ok(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--duration",
        "8",
        "-q",
    ]);
    let files = log_files(&dir.join("logs")).unwrap();
    assert!(
        files.len() >= 3,
        "8 s at ~0.6 MB/s with 1 MiB files: {files:?}"
    );
    let mut frames = Vec::new();
    let mut estimates = Vec::new();
    for f in &files {
        let log = read_log(f);
        assert_eq!(log.errors, 0, "{} closed cleanly", f.display());
        assert!(mcap::Summary::read(&std::fs::read(f).unwrap())
            .unwrap()
            .is_some());
        frames.extend(log.frames);
        estimates.extend(log.estimates);
    }
    assert_eq!(estimates.len(), 8000);
    assert_eq!(frames.len(), 8000 * 7);
    assert!(estimates
        .iter()
        .enumerate()
        .all(|(i, m)| m.header.sequence == i as u64));

    let out = scratch("rotation-replay");
    let config2 = write_config(&out, &service("rotation-replay"), "kind = \"sim\"", "", "");
    run_ok(&[
        "replay",
        "--config",
        config2.to_str().unwrap(),
        "--fast",
        dir.join("logs").to_str().unwrap(),
    ]);
    let replayed = read_log(&only_log(&out));
    assert_same_estimates(
        "replay of the rotated directory",
        &replayed.estimates,
        &estimates,
    );
}

#[test]
fn replay_as_recorded_takes_the_recorded_time() {
    let dir = scratch("as-recorded");
    let config = write_config(
        &dir,
        &service("as-recorded"),
        "kind = \"sim\"\npacing = \"fast\"",
        "",
        "",
    );
    run_ok(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--duration",
        "1.5",
        "-q",
    ]);
    let log = only_log(&dir);
    let recorded = read_log(&log);
    let out = scratch("as-recorded-replay");
    let config2 = write_config(
        &out,
        &service("as-recorded-replay"),
        "kind = \"sim\"",
        "",
        "",
    );
    let start = Instant::now();
    run_ok(&[
        "replay",
        "--config",
        config2.to_str().unwrap(),
        "-q",
        log.to_str().unwrap(),
    ]);
    let took = start.elapsed();
    assert!(
        took >= Duration::from_millis(1400),
        "replayed 1.5 s of frames in {took:?}"
    );
    let replayed = read_log(&only_log(&out));
    assert_same_estimates(
        "replay as recorded",
        &replayed.estimates,
        &recorded.estimates,
    );
}

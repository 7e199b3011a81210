//! The daemon survives its own environment (docs/reliability.md, "Its own
//! environment"): stderr that cannot be written, corrupt logs, unbounded
//! settings, duplicated SYNCs, failed starts, odd arguments and signals.
//! Each case runs the real binary or the real loop (`daemon::run`).

mod common;
use common::*;
use std::os::fd::{FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

/// A scratch directory and the configuration of a simulated run (fast
/// pacing) with `key = value` in [outputs].
fn sim_config(tag: &str, key: &str, value: &str) -> (PathBuf, PathBuf) {
    let dir = scratch(tag);
    let sim = "kind = \"sim\"\npacing = \"fast\"";
    let config = write_config(&dir, &service(tag), sim, "", "");
    set_output(&config, key, value);
    (dir, config)
}

/// A simulated run with a status line every 10 ms.
fn chatty_config(tag: &str) -> (PathBuf, PathBuf) {
    sim_config(tag, "status_ms", "10")
}

fn run_with_stderr(config: &Path, stderr: Stdio) -> Output {
    Command::new(bin())
        .args([
            "run",
            "--config",
            config.to_str().unwrap(),
            "--duration",
            "2",
        ])
        .stdout(Stdio::null())
        .stderr(stderr)
        .output()
        .unwrap()
}

/// A pipe whose reading end is closed: every write to it fails (EPIPE).
fn closed_pipe() -> Stdio {
    let mut fds = [0; 2];
    // SAFETY: pipe() fills two fresh descriptors that we then own.
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
    // SAFETY: fds[0] and fds[1] are open and owned by nobody else.
    drop(unsafe { OwnedFd::from_raw_fd(fds[0]) });
    Stdio::from(unsafe { OwnedFd::from_raw_fd(fds[1]) })
}

#[test]
fn stderr_that_cannot_be_written_never_stops_the_loop() {
    for (what, stderr) in [
        (
            "full",
            Stdio::from(std::fs::File::create("/dev/full").unwrap()),
        ),
        ("pipe", closed_pipe()),
    ] {
        let (dir, config) = chatty_config(&format!("env-stderr-{what}"));
        let out = run_with_stderr(&config, stderr);
        assert!(out.status.success(), "stderr {what}: {}", out.status);
        let log = only_log(&dir);
        let n = read_log(&log).estimates.len();
        assert!((1999..=2000).contains(&n), "stderr {what}: {n} estimates");
        let d = last_diagnostics(&log);
        assert!(
            d["stderr_lost_lines"] >= 2,
            "stderr {what}: lost lines counted: {}",
            d["stderr_lost_lines"]
        );
    }
}

/// (offset, length) of each top-level chunk record of an MCAP file.
fn chunks(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut v = Vec::new();
    let mut p = 8;
    while p + 9 <= bytes.len() {
        let op = bytes[p];
        let len = u64::from_le_bytes(bytes[p + 1..p + 9].try_into().unwrap()) as usize;
        if op == 0x0F {
            break;
        }
        if op == 0x06 {
            v.push((p, 9 + len));
        }
        p += 9 + len;
    }
    v
}

/// CAN frames of one chunk record (`bytes[off..off+len]`).
fn frames_in_chunk(bytes: &[u8], (off, len): (usize, usize), can_channel: u16) -> usize {
    let rec = mcap::parse_record(0x06, &bytes[off + 9..off + len]).unwrap();
    let mcap::records::Record::Chunk { header, data } = rec else {
        panic!("not a chunk")
    };
    mcap::read::ChunkReader::new(header, &data)
        .unwrap()
        .filter(|r| {
            matches!(r, Ok(mcap::records::Record::Message { header, .. }) if header.channel_id == can_channel)
        })
        .count()
}

/// A simulated run of `seconds` (fast pacing) logged in chunks of about
/// 60 cycles: its directory and log file.
fn record(tag: &str, seconds: &str) -> (PathBuf, PathBuf) {
    let (dir, config) = sim_config(tag, "chunk_bytes", "65536");
    let config = config.to_str().unwrap();
    run_ok(&["run", "--config", config, "--duration", seconds, "-q"]);
    let log = only_log(&dir);
    (dir, log)
}

/// A 3 s simulated log, replayed after `damage`.
fn replay_damaged(tag: &str, damage: impl Fn(&mut Vec<u8>)) -> (Log, Log, Counters) {
    let (dir, original) = record(&format!("{tag}-rec"), "3");
    let mut bytes = std::fs::read(&original).unwrap();
    damage(&mut bytes);
    let damaged = dir.join("damaged.mcap");
    std::fs::write(&damaged, &bytes).unwrap();

    let dir2 = scratch(tag);
    let config2 = write_config(&dir2, &service(tag), "kind = \"sim\"", "", "");
    let p = Pipeline::new(Config::load(&config2).unwrap()).unwrap();
    let mut opts = RunOptions::new();
    opts.status = false;
    let feed = McapFeed::open(&damaged).unwrap();
    let s = run(&p, Box::new(Paced::new(feed, Pacing::Fast)), opts).unwrap();
    (read_log(&original), read_log(&only_log(&dir2)), s.counters)
}

use uhp_daemon::config::{Config, Pacing};
use uhp_daemon::daemon::{run, Pipeline, RunOptions};
use uhp_daemon::diag::{cycle_flags as cf, Counters};
use uhp_daemon::frame::CanFrame;
use uhp_daemon::source::mcap_replay::McapFeed;
use uhp_daemon::source::Paced;

fn can_channel(bytes: &[u8]) -> u16 {
    let s = mcap::Summary::read(bytes).unwrap().unwrap();
    *s.channels
        .iter()
        .find(|(_, c)| c.topic == uhp_daemon::mcap_schema::TOPIC_CAN)
        .unwrap()
        .0
}

/// Every frame of the replay is one of the recording: none was damaged.
fn only_recorded_frames(orig: &Log, replay: &Log) {
    let known: std::collections::HashSet<_> =
        orig.frames.iter().map(|f| (f.t_ns, f.id, f.data)).collect();
    let bad = replay
        .frames
        .iter()
        .filter(|f| !known.contains(&(f.t_ns, f.id, f.data)))
        .count();
    assert_eq!(bad, 0, "damaged frames used");
}

#[test]
fn a_corrupt_chunk_is_skipped_and_the_intact_rest_replayed() {
    let lost = std::cell::Cell::new(0);
    let (orig, replay, c) = replay_damaged("env-chunk-crc", |b| {
        let ch = chunks(b);
        assert!(ch.len() >= 6, "{} chunks", ch.len());
        lost.set(frames_in_chunk(b, ch[2], can_channel(b)));
        // Three bytes in the middle of chunk 2's compressed records.
        let mid = ch[2].0 + ch[2].1 / 2;
        for i in 0..3 {
            b[mid + 7 * i] ^= 0x5A;
        }
    });
    assert_eq!(c.malformed_input, 1, "the chunk, counted once");
    assert!(lost.get() > 100, "chunk 2 held {} frames", lost.get());
    assert_eq!(
        replay.frames.len(),
        orig.frames.len() - lost.get(),
        "every frame of the intact chunks replayed"
    );
    only_recorded_frames(&orig, &replay);
    // Every SYNC of the skipped chunk is counted lost, also when the chunk
    // held more cycles than the SYNC counter's span (240).
    let syncs = |f: &[CanFrame]| f.iter().filter(|f| f.id == 0x080 && !f.error).count() as u64;
    let skipped = syncs(&orig.frames) - syncs(&replay.frames);
    eprintln!(
        "the skipped chunk held {skipped} SYNCs; lost_sync {}",
        c.lost_sync
    );
    assert_eq!(c.lost_sync, skipped);
    // The cycles around the gap say so: the one open when the chunk was
    // skipped (or the next) is flagged malformed, the next SYNC a gap.
    let w = replay
        .estimates
        .windows(2)
        .find(|w| w[1].header.t_first_frame_ns - w[0].header.t_first_frame_ns > 20_000_000)
        .expect("a gap where the chunk was");
    let (a, b) = (w[0].header.cycle_flags, w[1].header.cycle_flags);
    assert!(
        (a | b) & cf::MALFORMED_INPUT != 0 && b & cf::SYNC_GAP != 0,
        "flags {a:#x} {b:#x}"
    );
}

#[test]
fn random_byte_flips_never_reach_the_estimator() {
    let (orig, replay, c) = replay_damaged("env-flips", |b| {
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        for _ in 0..50 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let i = 8 + (x % (b.len() as u64 - 16)) as usize;
            b[i] ^= 1 << (x >> 61);
        }
    });
    assert!(c.malformed_input >= 1);
    only_recorded_frames(&orig, &replay);
    assert_eq!(c.published, c.cycles);
    eprintln!(
        "50 flips: {} of {} frames replayed, {} damaged pieces skipped",
        replay.frames.len(),
        orig.frames.len(),
        c.malformed_input
    );
}

fn mcap_files(dir: &Path) -> Vec<PathBuf> {
    if !dir.is_dir() {
        return Vec::new();
    }
    uhp_daemon::mcap_read::log_files(dir).unwrap_or_default()
}

#[test]
fn a_disk_full_at_start_is_the_run_time_policy_and_leaves_no_file() {
    let dir = scratch("env-full-at-start");
    let logs = dir.join("logs");
    let Some(_fs) = mount_tmpfs(&logs, "256k") else {
        return;
    };
    // Fill it to the last byte.
    {
        use std::io::Write;
        let mut f = std::fs::File::create(logs.join("filler")).unwrap();
        let block = vec![0u8; 4096];
        while f.write_all(&block).is_ok() {}
        while f.write_all(&[0]).is_ok() {}
    }
    let svc = service("env-full-at-start");
    let config = write_config(&dir, &svc, "kind = \"sim\"\npacing = \"fast\"", "", "");
    let sub = subscriber(&svc);
    let cfg = config.to_str().unwrap();
    let (got, out) = run_receiving(&sub, &["run", "--config", cfg, "--duration", "1"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        got.len(),
        1000,
        "estimation and publishing went on: {stderr}"
    );
    assert!(!out.status.success(), "the log error is the exit status");
    assert!(
        stderr.contains("MCAP logging could not start")
            && stderr.contains("No space left on device"),
        "{stderr}"
    );
    assert!(stderr.contains("log drops"), "counted: {stderr}");
    assert!(
        mcap_files(&logs).is_empty(),
        "no empty file left: {:?}",
        mcap_files(&logs)
    );
}

#[test]
fn a_start_refused_by_the_system_settings_leaves_no_file() {
    let dir = scratch("env-cpus");
    let config = write_config(
        &dir,
        &service("env-cpus"),
        "kind = \"sim\"\npacing = \"fast\"",
        "",
        "[system]\ncpus = [1000]\n",
    );
    let out = run_a_second(&config);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("system.cpus"),
        "{err}"
    );
    assert!(
        mcap_files(&dir.join("logs")).is_empty(),
        "{:?}",
        mcap_files(&dir.join("logs"))
    );
}

/// (name, keys) of each metadata record of a complete MCAP file.
fn metadata_of(path: &Path) -> Vec<(String, Vec<String>)> {
    let bytes = std::fs::read(path).unwrap();
    let mut v = Vec::new();
    for r in mcap::read::LinearReader::new(&bytes).unwrap() {
        if let mcap::records::Record::Metadata(m) = r.unwrap() {
            v.push((m.name, m.metadata.keys().cloned().collect()));
        }
    }
    v
}

#[test]
fn recover_keeps_the_metadata_and_the_intact_chunks_after_a_damaged_one() {
    let (dir, log) = record("env-recover", "2");
    let full = read_log(&log);
    let mut bytes = std::fs::read(&log).unwrap();
    let ch = chunks(&bytes);
    assert!(ch.len() >= 6, "{} chunks", ch.len());
    let lost = frames_in_chunk(&bytes, ch[2], can_channel(&bytes));
    // A damaged chunk and a cut tail (as after a crash).
    let mid = ch[2].0 + ch[2].1 / 2;
    bytes[mid] ^= 0xFF;
    let cut = ch[ch.len() - 1].0 + 100;
    let last = frames_in_chunk(&bytes, ch[ch.len() - 1], can_channel(&bytes));
    bytes.truncate(cut);
    let damaged = dir.join("damaged.mcap");
    std::fs::write(&damaged, &bytes).unwrap();
    let fixed = dir.join("fixed.mcap");
    let out = run_ok_stdout(&[
        "recover",
        damaged.to_str().unwrap(),
        fixed.to_str().unwrap(),
    ]);
    assert!(
        out.contains("1 metadata records") && out.contains("2 damaged pieces skipped"),
        "{out}"
    );
    let meta = metadata_of(&fixed);
    assert_eq!(meta.len(), 1, "{meta:?}");
    assert_eq!(meta[0].0, "uhp-daemon");
    for k in ["version", "config", "dbc", "source"] {
        assert!(meta[0].1.iter().any(|x| x == k), "{k}: {meta:?}");
    }
    let back = read_log(&fixed);
    assert_eq!(back.errors, 0, "a complete file");
    assert_eq!(back.frames.len(), full.frames.len() - lost - last);
}

#[test]
fn read_contents_skips_a_damaged_chunk_and_tells_a_cut_file_from_a_complete_one() {
    use uhp_daemon::mcap_read::read_contents;
    let (dir, log) = record("env-contents", "2");
    let full = read_contents(&log).unwrap();
    assert!(
        full.complete && full.skipped == 0 && full.problem.is_none(),
        "{:?}",
        full.problem
    );
    assert!(full.library.starts_with("uhp-daemon ") && full.profile == "ros2");
    assert_eq!(full.metadata.len(), 1);
    assert!(!full.estimates.is_empty() && !full.diagnostics.is_empty());
    let mut bytes = std::fs::read(&log).unwrap();
    let ch = chunks(&bytes);
    assert!(ch.len() >= 6, "{} chunks", ch.len());
    bytes[ch[2].0 + ch[2].1 / 2] ^= 0xFF;
    let damaged = dir.join("damaged.mcap");
    std::fs::write(&damaged, &bytes).unwrap();
    let d = read_contents(&damaged).unwrap();
    // The damaged chunk is left out, the intact ones after it are read.
    assert!(
        d.complete && d.skipped == 1 && d.problem.is_some(),
        "{} {:?}",
        d.skipped,
        d.problem
    );
    assert!(d.estimates.len() < full.estimates.len());
    assert_eq!(
        d.estimates.last().map(|m| m.header.sequence),
        full.estimates.last().map(|m| m.header.sequence)
    );
    bytes.truncate(ch[ch.len() - 1].0 + 100);
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes).unwrap();
    let c = read_contents(&cut).unwrap();
    assert!(
        !c.complete && c.skipped == 2,
        "{} {:?}",
        c.skipped,
        c.problem
    );
    assert!(c.estimates.len() < d.estimates.len() && c.metadata.len() == 1);
}

fn run_ok_stdout(args: &[&str]) -> String {
    let out = Command::new(bin()).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

#[test]
fn sighup_finishes_the_file_and_goes_on_in_a_new_one() {
    use std::os::unix::net::UnixDatagram;
    let dir = scratch("env-sighup");
    let config = write_config(&dir, &service("env-sighup"), "kind = \"sim\"", "", "");
    let sock_path = dir.join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_secs(60)))
        .unwrap();
    let mut child = Command::new(bin())
        .args([
            "run",
            "--config",
            config.to_str().unwrap(),
            "--duration",
            "2",
            "-q",
        ])
        .env("NOTIFY_SOCKET", &sock_path)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut buf = [0u8; 256];
    let n = sock.recv(&mut buf).expect("READY");
    assert_eq!(&buf[..n], b"READY=1\n");
    std::thread::sleep(Duration::from_millis(700));
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGHUP) };
    let status = child.wait().unwrap();
    assert!(status.success(), "SIGHUP did not stop the daemon: {status}");
    let files = mcap_files(&dir.join("logs"));
    assert_eq!(files.len(), 2, "{files:?}");
    let mut seq = Vec::new();
    for f in &files {
        assert!(
            mcap::Summary::read(&std::fs::read(f).unwrap())
                .unwrap()
                .is_some(),
            "{} is complete",
            f.display()
        );
        seq.extend(read_log(f).estimates.iter().map(|m| m.header.sequence));
    }
    assert!(seq.len() >= 1990, "{} estimates", seq.len());
    assert!(
        seq.iter().enumerate().all(|(i, &s)| s == i as u64),
        "no estimate lost at the change"
    );
}

//! Soak: the daemon binary on the simulated robot with MCAP logging and a
//! subscriber. No memory growth (VmRSS from /proc after warm-up), no lost
//! cycle (every sequence number arrives, the log holds them all). Latency
//! is reported per window, not asserted. Bounded here (default 20 s of
//! frame time, fast pacing); tools/soak.sh runs the 30-minute real-time one:
//! UHP_SOAK_SECONDS=1800 UHP_SOAK_PACING=realtime.

mod common;
use common::*;
use std::time::{Duration, Instant};
use uhp_daemon::publish::{EstimateSubscriber, Qos};

/// VmRSS and its parts (KiB): anonymous (the heap, where a leak shows),
/// file-backed (the binary and libraries), shared memory (iceoryx2 slots).
#[derive(Clone, Copy)]
struct Rss {
    total: u64,
    anon: u64,
    file: u64,
    shmem: u64,
}

fn rss_kib(pid: u32) -> Option<Rss> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| -> Option<u64> {
        let l = s.lines().find(|l| l.starts_with(name))?;
        l.split_whitespace().nth(1)?.parse().ok()
    };
    Some(Rss {
        total: field("VmRSS:")?,
        anon: field("RssAnon:")?,
        file: field("RssFile:")?,
        shmem: field("RssShmem:")?,
    })
}

fn pct(v: &mut [u64], p: f64) -> u64 {
    v.sort_unstable();
    v[((v.len() - 1) as f64 * p) as usize]
}

#[test]
fn soak_no_memory_growth_no_lost_cycle() {
    let secs: u64 = std::env::var("UHP_SOAK_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let pacing = std::env::var("UHP_SOAK_PACING").unwrap_or("fast".into());
    let dir = scratch("soak");
    let svc = service("soak");
    // The MCAP writer keeps one chunk index per chunk (about 300 bytes, one
    // chunk per flush) for the file's summary and frees them when the file
    // is closed. In real time, files rotate every quarter of the run, so the
    // early and the late window each hold a file's worth of index and a
    // growth between them is ours. (Rotation counts wall time: the fast run
    // stays in one file of a few chunks.)
    let rotate_s = (secs / 4).max(1);
    let config = write_config(
        &dir,
        &svc,
        &format!("kind = \"sim\"\npacing = \"{pacing}\""),
        &format!("rotate_s = {rotate_s}"),
        "",
    );
    let sub = EstimateSubscriber::new(
        &svc,
        Qos {
            subscriber_buffer: 16384,
            max_subscribers: 8,
        },
    )
    .unwrap();
    let mut child = spawn(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--duration",
        &secs.to_string(),
    ]);
    let pid = child.id();
    let mut rss: Vec<Rss> = Vec::new();
    let mut next_seq = 0u64;
    let mut lost = 0u64;
    // Latency per 1/10 of the run, at the subscriber: receive - SYNC receive
    // (real time) or receive - cycle close (fast: frames are stamped ahead
    // of the wall clock).
    let window = (secs * 1000 / 10).max(1);
    let mut lat: Vec<Vec<u64>> = vec![Vec::new(); 11];
    let start = Instant::now();
    let mut next_rss = Instant::now();
    let mut exited = None;
    loop {
        let n = sub
            .wait_and_drain(Duration::from_millis(20), &mut |m| {
                let h = m.header;
                if h.sequence != next_seq {
                    lost += h.sequence.saturating_sub(next_seq);
                }
                next_seq = h.sequence + 1;
                let from = if pacing == "fast" {
                    h.t_close_ns
                } else {
                    h.t_first_frame_ns
                };
                let w = ((h.sequence / window) as usize).min(10);
                lat[w].push(uhp_daemon::source::realtime_ns().saturating_sub(from) / 1000);
            })
            .unwrap();
        if Instant::now() >= next_rss {
            if let Some(r) = rss_kib(pid) {
                rss.push(r);
            }
            // Fast pacing runs 20 s of frames in about a second of wall time.
            next_rss += Duration::from_millis(if pacing == "fast" { 10 } else { 200 });
        }
        if exited.is_none() {
            exited = child.try_wait().unwrap();
        } else if n == 0 {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(secs * 3 + 120),
            "soak did not finish"
        );
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        exited.unwrap().success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let cycles = secs * 1000;
    assert_eq!(lost, 0, "cycles lost at the subscriber");
    assert_eq!(next_seq, cycles, "every cycle published");
    let mut logged = 0;
    for f in uhp_daemon::mcap_read::log_files(&dir.join("logs")).unwrap() {
        logged += read_log(&f).estimates.len() as u64;
    }
    assert_eq!(logged, cycles, "every cycle logged");

    eprintln!(
        "soak: {secs} s ({pacing}), {cycles} cycles, wall {:.1} s",
        start.elapsed().as_secs_f64()
    );
    // The simulated robot's stamps carry a constant offset (its clock starts
    // before the daemon's setup): the minimum shows it, p50 - min is the jitter.
    let min = lat.iter().flatten().min().copied().unwrap_or(0);
    eprintln!("soak: latency minimum {min} us");
    for (i, l) in lat.iter_mut().enumerate().filter(|(_, l)| !l.is_empty()) {
        let n = l.len();
        let (p50, p99, p999) = (pct(l, 0.5), pct(l, 0.99), pct(l, 0.999));
        eprintln!(
            "soak: window {i}: {n} cycles, latency us p50 {p50} p99 {p99} p99.9 {p999} max {}",
            l[n - 1]
        );
    }
    // Memory: after the first quarter (buffers, chunk, iceoryx2 segments),
    // the heap (RssAnon, where a leak shows) must not keep growing; VmRSS
    // (with the binary's pages and iceoryx2's shared memory) has the budget.
    assert!(rss.len() >= 8, "only {} RSS samples", rss.len());
    let q = rss.len() / 4;
    let max = |r: &[Rss], f: fn(&Rss) -> u64| r.iter().map(f).max().unwrap();
    let timeline = |name: &str, f: fn(&Rss) -> u64| {
        let t: Vec<String> = (0..=10)
            .map(|i| f(&rss[(rss.len() - 1) * i / 10]).to_string())
            .collect();
        eprintln!("soak: {name} KiB per tenth of the run: {}", t.join(" "));
    };
    timeline("VmRSS", |r| r.total);
    timeline("RssAnon", |r| r.anon);
    timeline("RssFile", |r| r.file);
    timeline("RssShmem", |r| r.shmem);
    let early = max(&rss[q..2 * q], |r| r.anon);
    let late = max(&rss[rss.len() - q..], |r| r.anon);
    let peak = max(&rss, |r| r.total);
    eprintln!("soak: RssAnon KiB after warm-up {early} end {late}; VmRSS max {peak}");
    assert!(
        late <= early + 2048,
        "heap (RssAnon) grew from {early} KiB to {late} KiB"
    );
    assert!(peak < 30 * 1024, "VmRSS reached {peak} KiB (budget 30 MiB)");
}

//! Simulated robot -> daemon -> iceoryx2 subscriber, 10 s at 1 kHz: every
//! cycle arrives, bit for bit what Estimator::step gives on the decoded
//! frames, and every diagnostics record, byte for byte the log's; replaying
//! the MCAP log and a candump log of the same frames reproduces it bit for
//! bit.

mod common;
use common::*;
use std::sync::OnceLock;
use std::time::{Duration, Instant};
use uhp_daemon::config::Config;
use uhp_daemon::payload::{EstimateMessage, LAYOUT_VERSION};
use uhp_daemon::publish::{diagnostics_service, DiagnosticsSubscriber, EstimateSubscriber, Qos};
use uhp_sim::sim::Simulator;

const CYCLES: usize = 10_000;

struct Run {
    dir: std::path::PathBuf,
    config: std::path::PathBuf,
    received: Vec<EstimateMessage>,
    /// The CDR bytes of every diagnostics record received over iceoryx2.
    diagnostics: Vec<Vec<u8>>,
    log: Log,
}

/// One 10 s simulated run (fast pacing), shared by the tests of this file.
fn run() -> &'static Run {
    static RUN: OnceLock<Run> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = scratch("pipeline");
        let svc = service("pipeline");
        let config = write_config(
            &dir,
            &svc,
            "kind = \"sim\"\npacing = \"fast\"",
            "",
            "[sim]\nseed = 7\n",
        );
        // Subscribe before the daemon starts: it must not miss cycle 0.
        let qos = Qos {
            subscriber_buffer: 16384,
            max_subscribers: 8,
        };
        let sub = EstimateSubscriber::new(&svc, qos).unwrap();
        let diag =
            DiagnosticsSubscriber::new(&diagnostics_service(&svc), qos.diagnostics()).unwrap();
        let mut child = spawn(&[
            "run",
            "--config",
            config.to_str().unwrap(),
            "--duration",
            "10",
        ]);
        let mut received = Vec::new();
        let mut diagnostics = Vec::new();
        let start = Instant::now();
        let mut exited = None;
        loop {
            let n = sub
                .wait_and_drain(Duration::from_millis(50), &mut |m| received.push(*m))
                .unwrap()
                + diag
                    .poll(&mut |m| diagnostics.push(m.bytes().expect("within capacity").to_vec()))
                    .unwrap();
            if exited.is_none() {
                exited = child.try_wait().unwrap();
            } else if n == 0 {
                break;
            }
            assert!(
                start.elapsed() < Duration::from_secs(120),
                "daemon did not finish"
            );
        }
        let out = child.wait_with_output().unwrap();
        assert!(
            exited.unwrap().success(),
            "daemon failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let log = read_log(&only_log(&dir));
        Run {
            dir,
            config,
            received,
            diagnostics,
            log,
        }
    })
}

#[test]
fn subscriber_receives_every_cycle_bit_for_bit() {
    let r = run();
    assert_eq!(r.received.len(), CYCLES, "estimates received over iceoryx2");
    for (i, m) in r.received.iter().enumerate() {
        assert_eq!(m.header.sequence, i as u64, "sequence gap");
        assert_eq!(m.header.layout_version, LAYOUT_VERSION);
        assert_eq!(m.header.frames, 7, "cycle {i}: SYNC + 6 TPDOs");
        assert_eq!(m.header.cycle_flags, 0, "cycle {i} flagged");
        assert_eq!(
            m.header.sync_counter,
            (i % 240) as i32 + 1,
            "CANopen SYNC counter 1..=240"
        );
        assert!(m.header.t_close_ns <= m.header.t_publish_ns);
    }
    // The reference: the logged frames decoded and estimated here.
    assert_eq!(r.log.frames.len(), 7 * CYCLES, "every frame logged");
    let want = reference(&r.config, &r.log.frames);
    assert_eq!(want.len(), CYCLES);
    for (m, (c, e)) in r.received.iter().zip(&want) {
        assert_eq!(m.header.t_first_frame_ns, c.t_start_ns);
        if let Err(d) = same_bits(&m.estimate, e) {
            panic!(
                "cycle {}: published estimate differs from Estimator::step: {d}",
                c.seq
            );
        }
    }
    // Most estimates are trusted: the pipeline carried real data.
    let trusted = r
        .received
        .iter()
        .filter(|m| !m.estimate.flags().intersects(uhp_dyn::Flags::UNTRUSTED))
        .count();
    assert!(
        trusted > CYCLES * 9 / 10,
        "only {trusted} trusted estimates"
    );
}

#[test]
fn decoded_samples_are_the_simulators_samples() {
    // Independent of the daemon's encoder: the same simulator, same seed.
    let r = run();
    let cfg = Config::load(&r.config).unwrap();
    let mut sim = Simulator::new(uhp_kin::Model::new(cfg.params).unwrap(), cfg.sim).unwrap();
    let cycles = reference(&r.config, &r.log.frames);
    let mut t0 = None;
    for (c, _) in &cycles {
        let s = sim.step().sample;
        let d = &c.sample;
        let t0 = *t0.get_or_insert(s.t);
        assert!(
            (d.t - (s.t - t0)).abs() < 1e-6,
            "time {} vs {}",
            d.t,
            s.t - t0
        );
        for j in 0..2 {
            assert!(
                (d.q_m[j] - s.q_m[j]).abs() < 1e-12,
                "q_m: encoder increments are exact"
            );
            assert!(
                (d.d_ab[j] - s.d_ab[j]).abs() < 1e-12,
                "d_ab: 1 um = 1 mV is exact"
            );
            assert!(
                (d.tau_m.unwrap()[j] - s.tau_m.unwrap()[j]).abs() <= 0.5e-3 + 1e-12,
                "tau_m: 1 mA"
            );
            assert!(
                (d.inclinometer.unwrap()[j] - s.inclinometer.unwrap()[j]).abs() < 1e-12,
                "0.01 deg exact"
            );
        }
        for k in 0..3 {
            assert!(
                (d.f_cn.unwrap()[k] - s.f_cn.unwrap()[k]).abs() <= 0.5e-2 + 1e-12,
                "f_cn: 0.01 N"
            );
        }
    }
}

#[test]
fn mcap_log_holds_every_estimate_and_diagnostics() {
    let r = run();
    assert_eq!(r.log.errors, 0, "a cleanly closed log reads to the end");
    assert_same_estimates("MCAP estimates vs iceoryx2", &r.log.estimates, &r.received);
    assert!(
        r.log.diagnostics >= 10,
        "diagnostics once a second of frame time: {}",
        r.log.diagnostics
    );
    let s = mcap::Summary::read(&std::fs::read(only_log(&r.dir)).unwrap())
        .unwrap()
        .expect("summary");
    assert!(!s.chunk_indexes.is_empty());
    assert!(
        s.chunk_indexes.iter().all(|c| c.compression == "zstd"),
        "chunks compressed"
    );
}

#[test]
fn diagnostics_subscriber_receives_every_logged_record_byte_for_byte() {
    use uhp_daemon::mcap_schema::{counter_fields, decode_diagnostics, TOPIC_DIAGNOSTICS};
    let r = run();
    let bytes = std::fs::read(only_log(&r.dir)).unwrap();
    let logged: Vec<Vec<u8>> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == TOPIC_DIAGNOSTICS)
        .map(|m| m.data.into_owned())
        .collect();
    // 10 s of frame time: a record at 1 s, 2 s, ..., 9 s and the last at the end.
    assert_eq!(logged.len(), 10, "records in the log");
    assert_eq!(
        r.diagnostics, logged,
        "every record over iceoryx2, in order, the log's CDR bytes"
    );
    let names = counter_fields(&Default::default());
    let at = |n: &str| names.iter().position(|(k, _)| *k == n).unwrap();
    let recs: Vec<_> = r
        .diagnostics
        .iter()
        .map(|b| decode_diagnostics(b).unwrap())
        .collect();
    let cycles: Vec<u64> = recs.iter().map(|d| d.counters[at("cycles")]).collect();
    for (k, w) in recs.windows(2).take(recs.len() - 2).enumerate() {
        let dc = w[1].counters[at("cycles")] - w[0].counters[at("cycles")];
        assert!((990..=1010).contains(&dc), "record {k}: cycles {cycles:?}");
        let dt = w[1].t_ns - w[0].t_ns;
        assert!(
            dt.abs_diff(1_000_000_000) < 10_000_000,
            "record {k}: {dt} ns apart"
        );
    }
    assert!((990..=1010).contains(&cycles[0]), "{cycles:?}");
    let last = recs.last().unwrap();
    assert_eq!(last.counters[at("cycles")], CYCLES as u64);
    assert_eq!(last.counters[at("published")], CYCLES as u64);
    assert_eq!(last.counters[at("diagnostics_publish_errors")], 0);
    assert!(
        recs.iter().all(|d| d.subscribers == 1),
        "this test's estimate subscriber"
    );
}

#[test]
fn mcap_replay_reproduces_the_estimates_bit_for_bit() {
    let r = run();
    let dir = scratch("replay-mcap");
    let config = write_config(
        &dir,
        &service("replay-mcap"),
        "kind = \"sim\"",
        "",
        "[sim]\nseed = 7\n",
    );
    let input = only_log(&r.dir);
    run_ok(&[
        "replay",
        "--config",
        config.to_str().unwrap(),
        "--fast",
        input.to_str().unwrap(),
    ]);
    let replayed = read_log(&only_log(&dir));
    assert_eq!(replayed.frames, r.log.frames, "frames replayed bit for bit");
    assert_same_estimates("MCAP replay", &replayed.estimates, &r.received);
}

#[test]
fn candump_replay_reproduces_the_estimates_bit_for_bit() {
    let r = run();
    let dir = scratch("replay-candump");
    let log: String = r
        .log
        .frames
        .iter()
        .map(|f| uhp_daemon::source::candump::format_line(f, "can0") + "\n")
        .collect();
    let input = dir.join("uhp.log");
    std::fs::write(&input, log).unwrap();
    let config = write_config(&dir, &service("replay-candump"), "kind = \"sim\"", "", "");
    run_ok(&[
        "replay",
        "--config",
        config.to_str().unwrap(),
        "--fast",
        input.to_str().unwrap(),
    ]);
    let replayed = read_log(&only_log(&dir));
    assert_eq!(replayed.frames.len(), r.log.frames.len());
    assert_same_estimates("candump replay", &replayed.estimates, &r.received);
}

/// The simulated robot stamps each frame when it makes it: a simulator built
/// and then left waiting (the daemon opens its publishers and log in
/// between) does not date its cycles back to when it was built, so
/// `t_close_ns - t_first_frame_ns` is the cycle's own span and latency.
#[test]
fn simulated_frames_are_stamped_when_made_not_when_the_simulator_was_built() {
    use uhp_daemon::daemon::{run as run_daemon, Pipeline, RunOptions};
    let dir = scratch("pipeline-stamps");
    let config = write_config(
        &dir,
        &service("pipeline-stamps"),
        "kind = \"sim\"\npacing = \"realtime\"",
        "",
        "",
    );
    let p = Pipeline::new(Config::load(&config).unwrap()).unwrap();
    let source = p.open_source().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let before = uhp_daemon::source::realtime_ns();
    let mut opts = RunOptions::new();
    opts.status = false;
    opts.duration = Some(Duration::from_millis(300));
    run_daemon(&p, source, opts).unwrap();
    let log = read_log(&only_log(&dir));
    assert!(
        log.estimates.len() > 100,
        "{} estimates",
        log.estimates.len()
    );
    // Stamps are whole microseconds: up to 1 us before the clock read.
    let early = log
        .estimates
        .iter()
        .filter(|m| m.header.t_first_frame_ns + 1_000 < before)
        .count();
    assert_eq!(
        early,
        0,
        "cycles stamped before the run began (the first {:.1} ms early)",
        (before - log.estimates[0].header.t_first_frame_ns) as f64 / 1e6
    );
    let mut span: Vec<u64> = log
        .estimates
        .iter()
        .map(|m| {
            (m.header.t_close_ns)
                .checked_sub(m.header.t_first_frame_ns)
                .expect("a cycle closed before its first frame")
        })
        .collect();
    span.sort_unstable();
    eprintln!(
        "t_close_ns - t_first_frame_ns: median {:.3} ms over {} cycles",
        span[span.len() / 2] as f64 / 1e6,
        span.len()
    );
}

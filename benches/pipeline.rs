//! Measurements that criterion cannot make (run by tools/bench.sh):
//!
//! - `count <name> <n>`: call one model function n times, for callgrind's
//!   instruction counts (the stable figure on a shared machine);
//!
//! - `cpu <name> <n> <reps>`: the same calls timed by this thread's CPU time
//!   (CLOCK_THREAD_CPUTIME_ID), reps passes of n calls: per call median
//!   and min. On a shared machine it leaves out the time spent descheduled;
//!   `contact_force_estimate2`/`4`/`8` run the core in lanes of 2, 4, 8
//!   (`ContactForceModel::estimate_lanes`), n samples in n / L calls, so
//!   their figures are per sample like `contact_force_estimate`'s;
//! - `reference <dir>`: the stateless core's inputs and outputs, and the
//!   estimator's samples and estimates, as raw little-endian f64 files with
//!   a JSON index, for the peers in tools/peers to check themselves against;
//!
//! - `cycles <n>`: the daemon's per-cycle path (decode the cycle's frames,
//!   assemble, estimate, publish over iceoryx2, queue to MCAP) for n cycles
//!   paced at 1 kHz, each cycle timed on its own (median, p99, p99.9, max),
//!   and the latency from the arrival of a cycle's last frame to the
//!   estimate being read by an iceoryx2 subscriber in another process
//!   (this executable, `subscriber` mode); `cycles <n> no-mcap` leaves the
//!   MCAP queue out, to show what logging costs the loop; `poll` turns the
//!   publisher's notification off and busy-polls in the subscriber (a
//!   controller on its own core) instead of waking it by the event; `rt`
//!   runs the loop with the daemon's `[system]` real-time settings
//!   (SCHED_FIFO 80, mlockall, pinned to the last CPU; needs root or
//!   LimitRTPRIO/LimitMEMLOCK); `UHP_BENCH_SERVICE` names its iceoryx2
//!   service, so that another process (`uhp-view --service NAME`) can
//!   subscribe during the run;
//! - `replay <seconds>`: record `seconds` of the simulated robot to MCAP with
//!   the daemon's own loop, then replay that log as fast as possible with
//!   logging on: frames per second;
//!
//! Usage: `cargo bench --bench pipeline -- <command> ...`. Results are JSON
//! lines on stdout.
use std::hint::black_box;
use uhp_dyn::{Estimator, EstimatorConfig};
use uhp_kin::Params;

mod common;
use common::*;

#[path = "common/daemon.rs"]
mod daemon;
use daemon::*;
use std::io::{BufRead, Read, Write};
use std::time::{Duration, Instant};
use uhp_daemon::daemon::{run, RunOptions};
use uhp_daemon::publish::{EstimatePublisher, EstimateSubscriber};
use uhp_daemon::source::realtime_ns;

/// median, p99, p99.9, max of ns values, as a JSON object body.
fn dist(v: &mut [u64]) -> String {
    v.sort_unstable();
    let at = |q: f64| v[((v.len() as f64 * q) as usize).min(v.len() - 1)];
    format!(
        "\"n\": {}, \"median_ns\": {}, \"p99_ns\": {}, \"p999_ns\": {}, \"max_ns\": {}",
        v.len(),
        at(0.5),
        at(0.99),
        at(0.999),
        v[v.len() - 1]
    )
}

/// Child process: receive `n` estimates, note (sequence, receive time),
/// write them out. Woken by the event (`wait`) or busy-polling (`poll`: a
/// controller spinning on its own core). `rt`: the controller of a
/// real-time deployment, on the CPUs the loop leaves free, SCHED_FIFO 70
/// (below the loop) when event-woken; a busy-polling one stays at normal
/// priority (SCHED_FIFO would take its CPU from everything else here).
fn subscriber(svc: &str, n: usize, out: &str, poll: bool, rt: bool) {
    let sub = EstimateSubscriber::new(svc, QOS).expect("subscriber");
    if rt {
        uhp_daemon::system::apply(&uhp_daemon::config::SystemConfig {
            realtime_priority: if poll { 0 } else { 70 },
            lock_memory: false,
            cpus: (0..last_cpu()).collect(),
        })
        .expect("subscriber SCHED_FIFO (run as root)");
    }
    let mut got: Vec<(u64, u64)> = Vec::with_capacity(n);
    println!("ready");
    std::io::stdout().flush().unwrap();
    let mut last = Instant::now();
    while got.len() < n && last.elapsed() < Duration::from_secs(5) {
        let mut note =
            |m: &uhp_daemon::payload::EstimateMessage| got.push((m.header.sequence, realtime_ns()));
        let k = if poll {
            sub.poll(&mut note)
        } else {
            sub.wait_and_drain(Duration::from_millis(100), &mut note)
        }
        .expect("receive");
        if k > 0 {
            last = Instant::now();
        }
    }
    let mut bytes = Vec::with_capacity(got.len() * 16);
    for (s, t) in &got {
        bytes.extend_from_slice(&s.to_le_bytes());
        bytes.extend_from_slice(&t.to_le_bytes());
    }
    std::fs::write(out, bytes).expect("write receive times");
}

/// How the cycle benchmark runs: MCAP on or off; the subscriber woken by
/// the event, or busy-polling with the publisher's notification off.
#[derive(Clone, Copy)]
struct CycleMode {
    log: bool,
    poll: bool,
    /// The loop runs with `[system]` realtime_priority = 80, lock_memory,
    /// pinned to the last CPU (the MCAP writer keeps normal scheduling),
    /// applied by the daemon's own `system::apply`; the subscriber runs on
    /// the other CPUs (see `subscriber`).
    rt: bool,
}

/// The CPU a real-time loop is pinned to: the last one.
fn last_cpu() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get()) - 1
}

fn cycles(n: usize, mode: CycleMode) {
    let CycleMode { log, poll, rt } = mode;
    let dir = scratch("cycles");
    let svc = std::env::var("UHP_BENCH_SERVICE").unwrap_or_else(|_| service("cycles"));
    let system = if rt {
        format!(
            "[system]\nrealtime_priority = 80\nlock_memory = true\ncpus = [{}]\n",
            last_cpu()
        )
    } else {
        String::new()
    };
    let p = pipeline_with(&dir, &svc, "kind = \"sim\"", &system);
    let frames = sim_frames(&p, n);
    let per = frames.len() / n;
    let mut publisher = EstimatePublisher::new(&svc, QOS).expect("publisher");
    publisher.set_notify(!poll);
    let recv_path = dir.join("received.bin");
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            if poll {
                "subscriber-poll"
            } else {
                "subscriber"
            },
            &svc,
            &n.to_string(),
            recv_path.to_str().unwrap(),
            if rt { "rt" } else { "-" },
        ])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("subscriber process");
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert_eq!(line.trim(), "ready");
    std::thread::sleep(Duration::from_millis(200));
    let logger = logger(&p);
    // After the subscriber and the writer thread exist, as in `run`.
    uhp_daemon::system::apply(&p.config.system).expect("[system] settings (run as root)");
    let mut out = outputs(&p, &publisher, log.then_some(&logger));
    let mut asm = p.assembler();
    let mut path_ns = Vec::with_capacity(n);
    let mut arrival = vec![0u64; n];
    let period = Duration::from_micros(p.config.bus.period_us as u64);
    let start = Instant::now() + Duration::from_millis(10);
    for k in 0..n {
        // The cycle's frames arrive together at its period (a live bus spreads
        // them over the period; each is handled on arrival the same way).
        let due = start + period * k as u32;
        if let Some(w) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(w);
        }
        let t0 = Instant::now();
        for f in &frames[k * per..(k + 1) * per] {
            arrival[k] = realtime_ns();
            out.on_frame(&mut asm, f);
        }
        path_ns.push(t0.elapsed().as_nanos() as u64);
    }
    let status = child.wait().expect("subscriber exit");
    assert!(status.success(), "subscriber failed");
    let mut raw = Vec::new();
    std::fs::File::open(&recv_path)
        .unwrap()
        .read_to_end(&mut raw)
        .unwrap();
    let mut lat: Vec<u64> = raw
        .chunks_exact(16)
        .filter_map(|c| {
            let seq = u64::from_le_bytes(c[..8].try_into().unwrap()) as usize;
            let t = u64::from_le_bytes(c[8..].try_into().unwrap());
            (seq < n).then(|| t.saturating_sub(arrival[seq]))
        })
        .collect();
    let received = lat.len();
    let tag = format!(
        "{}{}{}",
        if log { "" } else { "_no_mcap" },
        if poll { "_poll" } else { "" },
        if rt { "_rt" } else { "" }
    );
    println!(
        "{{\"what\": \"cycle_path{tag}\", {}, \"log_dropped\": {}}}",
        dist(&mut path_ns),
        out.log_dropped()
    );
    println!(
        "{{\"what\": \"frame_to_subscriber{tag}\", {}, \"published\": {}, \"received\": {received}}}",
        dist(&mut lat),
        out.published()
    );
    let _ = logger.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

fn replay(seconds: u64) {
    let dir = scratch("replay");
    // Record: the daemon's loop on the simulated robot, as fast as possible.
    let rec = pipeline(
        &dir,
        &service("record"),
        "kind = \"sim\"\npacing = \"fast\"",
    );
    let mut opts = RunOptions::new();
    opts.status = false;
    opts.duration = Some(Duration::from_secs(seconds));
    let s = run(&rec, rec.open_source().expect("sim source"), opts).expect("record run");
    let log = s.log.expect("logging on").files[0].clone();
    // Replay that MCAP file with logging on.
    let out = dir.join("replayed");
    std::fs::create_dir_all(&out).unwrap();
    let rp = pipeline(
        &dir,
        &service("replay"),
        &format!(
            "kind = \"mcap\"\npath = \"{}\"\npacing = \"fast\"",
            log.display()
        ),
    );
    let mut cfg = rp.config.clone();
    cfg.outputs.mcap_dir = out.clone();
    let rp = uhp_daemon::daemon::Pipeline::new(cfg).expect("replay pipeline");
    let mut opts = RunOptions::new();
    opts.status = false;
    let t0 = Instant::now();
    let r = run(&rp, rp.open_source().expect("mcap source"), opts).expect("replay run");
    let wall = t0.elapsed().as_secs_f64();
    let frames = r.counters.frames;
    println!(
        "{{\"what\": \"replay\", \"frames\": {frames}, \"cycles\": {}, \"seconds\": {wall:.3}, \"frames_per_s\": {:.0}, \"log_dropped\": {}, \"estimates_logged\": {}}}",
        r.counters.cycles,
        frames as f64 / wall,
        r.counters.log_dropped,
        r.log.map_or(0, |l| l.estimates)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Nanoseconds this thread has run on a CPU (CLOCK_THREAD_CPUTIME_ID).
fn thread_cpu_ns() -> u64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid timespec out-pointer and a constant clock id.
    let r = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    assert_eq!(r, 0, "clock_gettime");
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

fn cpu(name: &str, n: usize, reps: usize) {
    count_quiet(name, 1000); // build the inputs, warm up
    let mut per: Vec<f64> = (0..reps)
        .map(|_| {
            let t0 = thread_cpu_ns();
            count_quiet(name, n);
            (thread_cpu_ns() - t0) as f64 / n as f64
        })
        .collect();
    per.sort_by(f64::total_cmp);
    println!(
        "{{\"what\": \"cpu_{name}\", \"median_ns\": {:.1}, \"min_ns\": {:.1}, \"calls\": {n}, \"reps\": {reps}}}",
        per[reps / 2], per[0]
    );
}

thread_local! {
    static STATE: std::cell::RefCell<Option<State>> = const { std::cell::RefCell::new(None) };
}

/// Inputs and a warmed-up estimator, built once per process.
struct State {
    p: Params,
    model: uhp_dyn::ContactForceModel,
    inputs: Vec<CoreInput>,
    lane_inputs: Vec<uhp_dyn::ContactForceInput>,
    outs: Vec<CoreOutput>,
    samples: Vec<uhp_dyn::Sample>,
    est: Estimator,
    k: usize,
}

fn count_quiet(name: &str, n: usize) -> f64 {
    STATE.with(|st| {
        let mut st = st.borrow_mut();
        let s = st.get_or_insert_with(|| {
            let p = Params::default();
            let inputs = core_inputs(1024);
            let outs = inputs
                .iter()
                .map(|i| stateless_core(&p, i).unwrap())
                .collect();
            let samples = samples(2000);
            let mut est =
                Estimator::new(uhp_kin::Model::new(p).unwrap(), EstimatorConfig::default())
                    .unwrap();
            for (k, x) in samples.iter().enumerate().take(200) {
                let mut x = *x;
                x.t = k as f64 * 1e-3;
                est.step(&x);
            }
            State {
                model: uhp_dyn::ContactForceModel::new(uhp_kin::Model::new(p).unwrap()),
                p,
                lane_inputs: lane_inputs(&inputs),
                inputs,
                outs,
                samples,
                est,
                k: 200,
            }
        });
        let mut acc = 0.0;
        // The lanes: n samples, L per call.
        if let Some(acc) = lanes(&s.model, &s.lane_inputs, name, n) {
            return black_box(acc);
        }
        for k in 0..n {
            let i = &s.inputs[k & 1023];
            acc += match name {
                "stateless_core" => stateless_core(&s.p, black_box(i)).map_or(0.0, |o| o.f_cn[0]),
                "contact_force_estimate" => s
                    .model
                    .estimate(black_box(&i.q_m), black_box(&i.d_ab), &i.qd, &i.qdd)
                    .map_or(0.0, |o| o.f_cn[0]),
                "dynamics_terms" => {
                    uhp_dyn::dynamics_terms(&s.p, black_box(&s.outs[k & 1023].q), black_box(&i.qd))
                        .map_or(0.0, |t| t.c[0])
                }
                "estimator_step" => {
                    let mut x = s.samples[s.k % s.samples.len()];
                    x.t = s.k as f64 * 1e-3;
                    s.k += 1;
                    s.est.step(black_box(&x)).f_cn[0]
                }
                _ => panic!("unknown function {name}"),
            };
        }
        black_box(acc)
    })
}

/// The core's inputs in the batch API's type.
fn lane_inputs(inputs: &[CoreInput]) -> Vec<uhp_dyn::ContactForceInput> {
    inputs
        .iter()
        .map(|i| uhp_dyn::ContactForceInput {
            q_m: i.q_m,
            d_ab: i.d_ab,
            qd: i.qd,
            qdd: i.qdd,
        })
        .collect()
}

/// `contact_force_estimate<L>`: n samples through `estimate_lanes::<L>`
/// (n / L calls), None for any other name.
fn lanes(
    model: &uhp_dyn::ContactForceModel,
    inputs: &[uhp_dyn::ContactForceInput],
    name: &str,
    n: usize,
) -> Option<f64> {
    fn run<const L: usize>(
        model: &uhp_dyn::ContactForceModel,
        inputs: &[uhp_dyn::ContactForceInput],
        n: usize,
    ) -> f64 {
        let mut acc = 0.0;
        let mut out = [Err(uhp_kin::KinError::NotFinite); L];
        for k in (0..n).step_by(L) {
            let at = k & 1023 & !(L - 1);
            let group: &[uhp_dyn::ContactForceInput; L] = inputs[at..at + L].try_into().unwrap();
            model.estimate_lanes(black_box(group), &mut out);
            for r in &out {
                acc += r.as_ref().map_or(0.0, |o| o.f_cn[0]);
            }
        }
        acc
    }
    Some(match name {
        "contact_force_estimate2" => run::<2>(model, inputs, n),
        "contact_force_estimate4" => run::<4>(model, inputs, n),
        "contact_force_estimate8" => run::<8>(model, inputs, n),
        _ => return None,
    })
}

fn count(name: &str, n: usize) {
    let p = Params::default();
    let inputs = core_inputs(1024);
    let outs: Vec<CoreOutput> = inputs
        .iter()
        .map(|i| stateless_core(&p, i).unwrap())
        .collect();
    let samples = samples(2000);
    let model = uhp_dyn::ContactForceModel::new(uhp_kin::Model::new(p).unwrap());
    let mut est =
        Estimator::new(uhp_kin::Model::new(p).unwrap(), EstimatorConfig::default()).unwrap();
    // Warm the estimator past its start-up branch.
    for (k, s) in samples.iter().enumerate().take(200) {
        let mut s = *s;
        s.t = k as f64 * 1e-3;
        est.step(&s);
    }
    if let Some(acc) = lanes(&model, &lane_inputs(&inputs), name, n) {
        println!("{name} x {n}: {acc}");
        return;
    }
    let mut acc = 0.0;
    for k in 0..n {
        let i = &inputs[k & 1023];
        acc += match name {
            "stateless_core" => stateless_core(&p, black_box(i)).map_or(0.0, |o| o.f_cn[0]),
            "contact_force_estimate" => model
                .estimate(black_box(&i.q_m), black_box(&i.d_ab), &i.qd, &i.qdd)
                .map_or(0.0, |o| o.f_cn[0]),
            "dynamics_terms" => {
                uhp_dyn::dynamics_terms(&p, black_box(&outs[k & 1023].q), black_box(&i.qd))
                    .map_or(0.0, |t| t.c[0])
            }
            "pose" => uhp_kin::pose(&p, black_box(&outs[k & 1023].q)).map_or(0.0, |t| t.j_cn[0]),
            "tilt" => uhp_kin::tilt(black_box(&outs[k & 1023].q)),
            "estimator_step" => {
                let mut s = samples[(200 + k) % samples.len()];
                s.t = (200 + k) as f64 * 1e-3;
                est.step(black_box(&s)).f_cn[0]
            }
            _ => panic!("unknown function {name}"),
        };
    }
    println!("{name} x {n}: {acc}");
}

/// Column names and rows of f64, written as `<name>.f64` + `<name>.json`.
fn write_table(dir: &std::path::Path, name: &str, cols: &[(&str, usize)], rows: &[Vec<f64>]) {
    let width: usize = cols.iter().map(|c| c.1).sum();
    let mut bytes = Vec::with_capacity(rows.len() * width * 8);
    for r in rows {
        assert_eq!(r.len(), width, "{name}: row width");
        for v in r {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::write(dir.join(format!("{name}.f64")), bytes).expect("write table");
    let fields: Vec<String> = cols
        .iter()
        .map(|(n, k)| format!("[\"{n}\", {k}]"))
        .collect();
    let json = format!(
        "{{\"rows\": {}, \"columns\": [{}]}}\n",
        rows.len(),
        fields.join(", ")
    );
    std::fs::write(dir.join(format!("{name}.json")), json).expect("write index");
}

fn reference(dir: &str) {
    let dir = std::path::Path::new(dir);
    std::fs::create_dir_all(dir).expect("reference dir");
    let p = Params::default();
    let inputs = core_inputs(8192);
    let mut rin = Vec::new();
    let mut rout = Vec::new();
    for i in &inputs {
        let o = stateless_core(&p, i).expect("simulated poses are inside the workspace");
        rin.push(
            [
                i.q_m.as_slice(),
                i.d_ab.as_slice(),
                i.qd.as_slice(),
                i.qdd.as_slice(),
            ]
            .concat(),
        );
        let rowmajor = |m: &nalgebra::Matrix3x2<f64>| {
            (0..3)
                .flat_map(|r| [m[(r, 0)], m[(r, 1)]])
                .collect::<Vec<_>>()
        };
        rout.push(
            [
                o.x_tr.as_slice(),
                o.q.as_slice(),
                o.x_cn.as_slice(),
                &rowmajor(&o.j_tr),
                &rowmajor(&o.j_cn),
                &o.tension,
                o.f_tr.as_slice(),
                &[o.m[(0, 0)], o.m[(0, 1)], o.m[(1, 0)], o.m[(1, 1)]],
                o.c.as_slice(),
                o.g.as_slice(),
                o.tau_c.as_slice(),
                o.f_cn.as_slice(),
            ]
            .concat(),
        );
    }
    write_table(
        dir,
        "core_in",
        &[("q_m", 2), ("d_ab", 2), ("qd", 2), ("qdd", 2)],
        &rin,
    );
    write_table(
        dir,
        "core_out",
        &[
            ("x_tr", 3),
            ("q", 2),
            ("x_cn", 3),
            ("j_tr", 6),
            ("j_cn", 6),
            ("tension", 4),
            ("f_tr", 3),
            ("m", 4),
            ("c", 2),
            ("g", 2),
            ("tau_c", 2),
            ("f_cn", 3),
        ],
        &rout,
    );
    // The estimator on the simulated robot's noisy samples (no force sensor).
    let samples = samples(20_000);
    let mut est =
        Estimator::new(uhp_kin::Model::new(p).unwrap(), EstimatorConfig::default()).unwrap();
    let nan2 = [f64::NAN; 2];
    let mut sin = Vec::new();
    let mut sout = Vec::new();
    for s in &samples {
        let e = est.step(s);
        sin.push(
            [
                &[s.t][..],
                &s.q_m,
                &s.d_ab,
                &s.inclinometer.unwrap_or(nan2),
                &s.tau_m.unwrap_or(nan2),
            ]
            .concat(),
        );
        sout.push(
            [
                &e.q[..],
                &e.qd,
                &e.qdd,
                &e.x_cn,
                &e.f_tr,
                &e.tau_c,
                &e.f_cn,
                &e.tau_c_observer,
                &[e.flags as f64],
            ]
            .concat(),
        );
    }
    write_table(
        dir,
        "est_in",
        &[
            ("t", 1),
            ("q_m", 2),
            ("d_ab", 2),
            ("inclinometer", 2),
            ("tau_m", 2),
        ],
        &sin,
    );
    write_table(
        dir,
        "est_out",
        &[
            ("q", 2),
            ("qd", 2),
            ("qdd", 2),
            ("x_cn", 3),
            ("f_tr", 3),
            ("tau_c", 2),
            ("f_cn", 3),
            ("tau_c_observer", 2),
            ("flags", 1),
        ],
        &sout,
    );
    println!("reference tables in {}", dir.display());
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    match args
        .iter()
        .map(|s| s.as_str())
        .collect::<Vec<_>>()
        .as_slice()
    {
        ["count", name, n] => count(name, n.parse().expect("n")),
        ["reference", dir] => reference(dir),
        ["cpu", name, n, reps] => cpu(name, n.parse().expect("n"), reps.parse().expect("reps")),
        // `no-mcap`: what the logging costs the loop; `poll`: no notification,
        // the subscriber busy-polls; `rt`: the loop with real-time [system] settings.
        ["cycles", n, opts @ ..] => cycles(
            n.parse().expect("n"),
            CycleMode {
                log: !opts.contains(&"no-mcap"),
                poll: opts.contains(&"poll"),
                rt: opts.contains(&"rt"),
            },
        ),
        ["subscriber", svc, n, out, rt] => {
            subscriber(svc, n.parse().expect("n"), out, false, *rt == "rt")
        }
        ["subscriber-poll", svc, n, out, rt] => {
            subscriber(svc, n.parse().expect("n"), out, true, *rt == "rt")
        }
        ["replay", secs] => replay(secs.parse().expect("seconds")),
        _ => eprintln!(
            "usage: pipeline count <name> <n> | cpu <name> <n> <reps> | reference <dir> | cycles <n> [no-mcap] [poll] [rt] | replay <seconds>"
        ),
    }
}

//! Measurements that criterion cannot make (run by tools/bench.sh):
//!
//! - `count <name> <n>`: call one model function n times, for callgrind's
//!   instruction counts (the stable figure on a shared machine);
//!
//! - `reference <dir>`: the stateless core's inputs and outputs, and the
//!   estimator's samples and estimates, as raw little-endian f64 files with
//!   a JSON index, for the peers in tools/peers to check themselves against;
//!
//! Usage: `cargo bench --bench pipeline -- <command> ...`.
use std::hint::black_box;
use uhp_dyn::{Estimator, EstimatorConfig};
use uhp_kin::Params;

mod common;
use common::*;

fn count(name: &str, n: usize) {
    let p = Params::default();
    let inputs = core_inputs(1024);
    let outs: Vec<CoreOutput> = inputs.iter().map(|i| stateless_core(&p, i).unwrap()).collect();
    let samples = samples(2000);
    let mut est = Estimator::new(p, EstimatorConfig::default()).unwrap();
    // Warm the estimator past its start-up branch.
    for (k, s) in samples.iter().enumerate().take(200) {
        let mut s = *s;
        s.t = k as f64 * 1e-3;
        est.step(&s);
    }
    let mut acc = 0.0;
    for k in 0..n {
        let i = &inputs[k & 1023];
        acc += match name {
            "stateless_core" => stateless_core(&p, black_box(i)).map_or(0.0, |o| o.f_cn[0]),
            "dynamics_terms" => uhp_dyn::dynamics_terms(&p, black_box(&outs[k & 1023].q), black_box(&i.qd))
                .map_or(0.0, |t| t.c[0]),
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
    let fields: Vec<String> = cols.iter().map(|(n, k)| format!("[\"{n}\", {k}]")).collect();
    let json = format!("{{\"rows\": {}, \"columns\": [{}]}}\n", rows.len(), fields.join(", "));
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
        rin.push([i.q_m.as_slice(), i.d_ab.as_slice(), i.qd.as_slice(), i.qdd.as_slice()].concat());
        let rowmajor = |m: &nalgebra::Matrix3x2<f64>| (0..3).flat_map(|r| [m[(r, 0)], m[(r, 1)]]).collect::<Vec<_>>();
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
    write_table(dir, "core_in", &[("q_m", 2), ("d_ab", 2), ("qd", 2), ("qdd", 2)], &rin);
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
    let mut est = Estimator::new(p, EstimatorConfig::default()).unwrap();
    let nan2 = [f64::NAN; 2];
    let mut sin = Vec::new();
    let mut sout = Vec::new();
    for s in &samples {
        let e = est.step(s);
        sin.push(
            [&[s.t][..], &s.q_m, &s.d_ab, &s.inclinometer.unwrap_or(nan2), &s.tau_m.unwrap_or(nan2)].concat(),
        );
        sout.push(
            [&e.q[..], &e.qd, &e.qdd, &e.x_cn, &e.f_tr, &e.tau_c, &e.f_cn, &e.tau_c_observer, &[e.flags as f64]]
                .concat(),
        );
    }
    write_table(dir, "est_in", &[("t", 1), ("q_m", 2), ("d_ab", 2), ("inclinometer", 2), ("tau_m", 2)], &sin);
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
    let args: Vec<String> = std::env::args().skip(1).filter(|a| a != "--bench").collect();
    match args.iter().map(|s| s.as_str()).collect::<Vec<_>>().as_slice() {
        ["count", name, n] => count(name, n.parse().expect("n")),
        ["reference", dir] => reference(dir),
        _ => eprintln!("usage: pipeline count <name> <n>"),
    }
}

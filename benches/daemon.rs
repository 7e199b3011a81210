//! The daemon's per-cycle pieces: DBC decoding of one frame, cycle assembly
//! of one cycle's frames, and the whole per-cycle path (decode the cycle's
//! frames, assemble, estimate, publish over iceoryx2, queue to MCAP), as the
//! daemon's loop runs them. One iteration = one frame or one cycle.
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use uhp_daemon::publish::EstimatePublisher;

#[path = "common/daemon.rs"]
mod daemon;
use daemon::*;

const CYCLES: usize = 4096;

fn benches(c: &mut Criterion) {
    let dir = scratch("criterion");
    let svc = service("criterion");
    let p = pipeline(&dir, &svc, "kind = \"sim\"");
    let frames = sim_frames(&p, CYCLES);
    let per = frames.len() / CYCLES;
    let ring_ns = CYCLES as u64 * p.config.bus.period_us as u64 * 1000;
    let mut g = c.benchmark_group("daemon");

    let mut values = vec![0.0; p.dbc.slots()];
    let mut k = 0usize;
    g.bench_function("decode_frame", |b| {
        b.iter(|| {
            k = (k + 1) % frames.len();
            black_box(p.dbc.decode(black_box(&frames[k]), &mut values))
        })
    });

    let mut asm = p.assembler();
    let (mut cyc, mut laps, mut closed) = (0usize, 0u64, 0u64);
    g.bench_function("assemble_cycle", |b| {
        b.iter(|| {
            for f in &frames[cyc * per..(cyc + 1) * per] {
                asm.on_frame(&lapped(f, laps, ring_ns), &mut |c| {
                    closed += black_box(c).frames as u64
                });
            }
            cyc += 1;
            if cyc == CYCLES {
                cyc = 0;
                laps += 1;
            }
        })
    });

    let publisher = EstimatePublisher::new(&svc, QOS).expect("publisher");
    let logger = logger(&p);
    let mut out = outputs(&p, &publisher, Some(&logger));
    let mut asm = p.assembler();
    let (mut cyc, mut laps) = (0usize, 0u64);
    g.bench_function("cycle_path", |b| {
        b.iter(|| {
            for f in &frames[cyc * per..(cyc + 1) * per] {
                let f = lapped(f, laps, ring_ns);
                out.on_frame(&mut asm, &f);
            }
            cyc += 1;
            if cyc == CYCLES {
                cyc = 0;
                laps += 1;
            }
        })
    });
    g.finish();
    eprintln!(
        "daemon/cycle_path: {} published, {} log records dropped (live mode: a full queue drops)",
        out.published(),
        out.log_dropped()
    );
    let _ = logger.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(daemon_benches, benches);
criterion_main!(daemon_benches);

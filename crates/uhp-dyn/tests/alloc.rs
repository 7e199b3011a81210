//! Zero heap allocations over 100,000 estimator steps (a counting global allocator).
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use uhp_dyn::*;
use uhp_kin::Params;
use uhp_sim::*;

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static A: Counting = Counting;

#[test]
fn estimator_steps_do_not_allocate() {
    let p = Params::default();
    let mut cfg = SimConfig::default();
    cfg.human.enabled = true;
    let mut sim = Simulator::new(uhp_kin::Model::new(p).unwrap(), cfg).unwrap();
    let samples: Vec<Sample> = (0..2000).map(|_| sim.step().sample).collect();
    let mut est =
        Estimator::new(uhp_kin::Model::new(p).unwrap(), EstimatorConfig::default()).unwrap();
    let before = ALLOCS.load(Ordering::SeqCst);
    let mut acc = 0.0;
    for k in 0..100_000 {
        let mut s = samples[k % samples.len()];
        s.t = k as f64 * 1e-3; // keep time increasing across the loop
        let e = est.step(&s);
        acc += e.f_cn[0];
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    assert_eq!(after - before, 0, "allocations during 100,000 steps");
    assert!(acc.is_finite());
    // The simulator does not allocate either.
    let before = ALLOCS.load(Ordering::SeqCst);
    for _ in 0..1000 {
        sim.step();
    }
    assert_eq!(ALLOCS.load(Ordering::SeqCst) - before, 0);
}

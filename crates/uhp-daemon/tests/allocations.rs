//! The estimation loop makes no heap allocation per cycle in steady state:
//! a 6 s run allocates (on the loop's thread) what a 1 s run does, give or
//! take a constant, and 1,000 iceoryx2 publishes with their notifications
//! allocate nothing (`pooled_ipc`: iceoryx2 0.10's `ipc::Service` puts each
//! loan's shared state in a fresh `Rc`, one allocation per publish).
//! Writer-thread allocations (compression) are not counted: that thread is
//! not the 1 kHz loop.

mod common;
use common::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::time::Duration;
use uhp_daemon::config::Config;
use uhp_daemon::daemon::{run, Pipeline, RunOptions};

struct Counting;
thread_local! {
    static COUNT: Cell<Option<u64>> = const { Cell::new(None) };
}
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let _ = COUNT.try_with(|c| c.set(c.get().map(|n| n + 1)));
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        let _ = COUNT.try_with(|c| c.set(c.get().map(|n| n + 1)));
        unsafe { System.realloc(p, l, n) }
    }
}
#[global_allocator]
static A: Counting = Counting;

fn allocations_of_a_run(seconds: u64) -> (u64, u64) {
    let dir = scratch(&format!("alloc-{seconds}"));
    let config = write_config(
        &dir,
        &service("alloc"),
        "kind = \"sim\"\npacing = \"fast\"",
        "",
        "",
    );
    let p = Pipeline::new(Config::load(&config).unwrap()).unwrap();
    let source = p.open_source().unwrap();
    let mut opts = RunOptions::new();
    opts.status = false;
    opts.duration = Some(Duration::from_secs(seconds));
    COUNT.with(|c| c.set(Some(0)));
    let s = run(&p, source, opts).unwrap();
    let n = COUNT.with(|c| c.replace(None)).unwrap();
    (n, s.counters.cycles)
}

/// Allocations of `n` iceoryx2 publishes + notifies, in steady state.
fn publish_allocations(n: usize) -> u64 {
    use uhp_daemon::publish::{EstimatePublisher, Qos};
    let p = EstimatePublisher::new(
        &service("alloc-probe"),
        Qos {
            subscriber_buffer: 16,
            max_subscribers: 2,
        },
    )
    .unwrap();
    let m = uhp_daemon::payload::EstimateMessage {
        header: Default::default(),
        estimate: uhp_dyn::Estimate::invalid(0.0, uhp_dyn::Flags::empty()),
    };
    for _ in 0..10 {
        p.publish(&m).unwrap();
    }
    COUNT.with(|c| c.set(Some(0)));
    for _ in 0..n {
        p.publish(&m).unwrap();
    }
    COUNT.with(|c| c.replace(None)).unwrap()
}

#[test]
fn no_allocation_per_cycle_in_steady_state() {
    let iox = publish_allocations(1000);
    assert_eq!(
        iox, 0,
        "1000 iceoryx2 publishes (with notify) allocated {iox} times"
    );
    let (short, c1) = allocations_of_a_run(1);
    let (long, c6) = allocations_of_a_run(6);
    assert_eq!((c1, c6), (1000, 6000));
    // 5,000 more cycles; a few allocations of a longer run (a status line,
    // a grown counter) are not per cycle.
    assert!(
        long <= short + 5,
        "{short} allocations in 1000 cycles, {long} in 6000"
    );
}

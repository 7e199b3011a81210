//! The estimation loop makes no heap allocation per cycle in steady state: on
//! the loop's thread, at most a few one-time allocations happen between the
//! 1,000th and the 5,900th cycle of a simulated run (counted from inside the
//! loop, by a source that wraps the simulator), and 1,000 iceoryx2 publishes
//! with their notifications allocate nothing, estimates or diagnostics records
//! (encoded on the loop's thread) alike (`pooled_ipc`: iceoryx2 0.10's
//! `ipc::Service` puts each loan's shared state in a fresh `Rc`, one allocation
//! per publish). Start-up and shutdown allocate, and how much varies with the
//! service name's length (iceoryx2 formats paths), so whole runs are not
//! compared. Writer-thread allocations (compression) are not counted: that
//! thread is not the 1 kHz loop.

mod common;
use common::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::rc::Rc;
use std::time::Duration;
use uhp_daemon::config::Config;
use uhp_daemon::daemon::{run, Pipeline, RunOptions};
use uhp_daemon::source::{CanSource, SourceError, SourceEvent};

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

/// The simulator, reading the loop thread's allocation count as the loop
/// asks for the frame after `window[0]` and after `window[1]` frames.
struct Probe {
    inner: Box<dyn CanSource>,
    frames: u64,
    window: [u64; 2],
    counts: Rc<Cell<[Option<u64>; 2]>>,
}
impl CanSource for Probe {
    fn next(&mut self, max_wait: Duration) -> Result<SourceEvent, SourceError> {
        for (i, at) in self.window.into_iter().enumerate() {
            if self.frames == at {
                let mut c = self.counts.get();
                c[i] = COUNT.with(|n| n.get());
                self.counts.set(c);
            }
        }
        let e = self.inner.next(max_wait)?;
        if matches!(e, SourceEvent::Frame(_)) {
            self.frames += 1;
        }
        Ok(e)
    }
    fn now_ns(&self) -> Option<u64> {
        self.inner.now_ns()
    }
    fn describe(&self) -> String {
        self.inner.describe()
    }
}

/// Allocations on the loop's thread between cycles 1,000 and 5,900 of a
/// 6 s simulated run (7 frames a cycle), and the run's cycle count.
fn allocations_in_steady_state() -> (u64, u64) {
    let dir = scratch("alloc");
    let config = write_config(
        &dir,
        &service("alloc"),
        "kind = \"sim\"\npacing = \"fast\"",
        "",
        "",
    );
    let p = Pipeline::new(Config::load(&config).unwrap()).unwrap();
    let counts = Rc::new(Cell::new([None; 2]));
    let source = Box::new(Probe {
        inner: p.open_source().unwrap(),
        frames: 0,
        window: [7 * 1000, 7 * 5900],
        counts: counts.clone(),
    });
    let mut opts = RunOptions::new();
    opts.status = false;
    opts.duration = Some(Duration::from_secs(6));
    COUNT.with(|c| c.set(Some(0)));
    let s = run(&p, source, opts).unwrap();
    COUNT.with(|c| c.set(None));
    match counts.get() {
        [Some(a), Some(b)] => (b - a, s.counters.cycles),
        c => panic!("the loop did not reach both probe points: {c:?}"),
    }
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

/// Allocations of the daemon's once-a-second read of the subscribers' loss
/// reports, while a subscriber that loses estimates reports every round
/// (its own allocations, on this thread too, are not counted); the total
/// counted and the subscriber's own count.
fn loss_poll_allocations(rounds: u64) -> (u64, u64, u64) {
    use uhp_daemon::ipc_root::Iceoryx2Root;
    use uhp_daemon::losses::LossCounter;
    use uhp_daemon::publish::{EstimatePublisher, EstimateSubscriber, Qos};
    let svc = service("alloc-losses");
    let qos = Qos {
        subscriber_buffer: 4,
        max_subscribers: 2,
    };
    let p = EstimatePublisher::new(&svc, qos).unwrap();
    let mut losses = LossCounter::open(&p, &svc, qos).unwrap();
    let sub = EstimateSubscriber::polling(&svc, qos, &Iceoryx2Root::Shared).unwrap();
    let mut m = uhp_daemon::payload::EstimateMessage {
        header: Default::default(),
        estimate: uhp_dyn::Estimate::invalid(0.0, uhp_dyn::Flags::empty()),
    };
    // 10 published, 4 kept: 6 lost a round.
    let mut round = |r: u64| {
        for i in 0..10 {
            m.header.sequence = 10 * r + i;
            p.publish(&m).unwrap();
        }
        sub.poll(&mut |_| {}).unwrap();
    };
    for r in 0..3 {
        round(r);
        losses.poll();
    }
    let mut n = 0;
    let mut total = 0;
    for r in 3..3 + rounds {
        round(r);
        COUNT.with(|c| c.set(Some(0)));
        total = losses.poll();
        n += COUNT.with(|c| c.replace(None)).unwrap();
    }
    (n, total, sub.lost())
}

/// Allocations of `n` diagnostics publishes (CDR encoding included).
fn diagnostics_publish_allocations(n: usize) -> u64 {
    use uhp_daemon::publish::{EstimatePublisher, Qos};
    let qos = Qos {
        subscriber_buffer: 16,
        max_subscribers: 2,
    };
    let p = EstimatePublisher::new(&service("alloc-diag"), qos).unwrap();
    let mut d = p.diagnostics(qos).unwrap();
    let mut rec = uhp_daemon::diag::Diagnostics::default();
    for _ in 0..10 {
        d.publish(&rec).unwrap();
    }
    COUNT.with(|c| c.set(Some(0)));
    for k in 0..n {
        rec.counters.cycles = k as u64;
        d.publish(&rec).unwrap();
    }
    COUNT.with(|c| c.replace(None)).unwrap()
}

#[test]
fn no_allocation_per_cycle_in_steady_state() {
    let (n, counted, lost) = loss_poll_allocations(100);
    assert_eq!(n, 0, "100 reads of loss reports allocated {n} times");
    assert!(lost >= 6 * 100, "the subscriber lost {lost}");
    assert_eq!(counted, lost, "losses counted by the daemon");
    let iox = publish_allocations(1000);
    assert_eq!(
        iox, 0,
        "1000 iceoryx2 publishes (with notify) allocated {iox} times"
    );
    let diag = diagnostics_publish_allocations(1000);
    assert_eq!(
        diag, 0,
        "1000 diagnostics publishes (with notify) allocated {diag} times"
    );
    let (n, cycles) = allocations_in_steady_state();
    assert_eq!(cycles, 6000);
    // Lazy one-time set-up may fall in the window: the first time the
    // MCAP queue is full (a loaded machine) a blocking send allocates its
    // thread's crossbeam context and grows the waker list (2 allocations;
    // live sources never block). One allocation per cycle would be 4,900.
    assert!(
        n <= 8,
        "{n} allocations on the loop's thread in 4,900 steady-state cycles"
    );
}

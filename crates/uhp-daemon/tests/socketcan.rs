//! SocketCAN. Opening an interface that does not exist fails with an error
//! naming it and the cause (on this host: a kernel without CAN, errno 97).
//! The real bus needs a kernel with CAN: the simulated robot's frames
//! written to the bus by this test, received by the daemon with kernel
//! timestamps, estimated and logged, and the estimates equal the reference
//! computed from the logged frames. That test is `#[ignore]`d here and runs
//! in the QEMU guest on vcan0 (tests/vm/rust-socketcan.sh, part of
//! tests/vm/run-all.sh), so `cargo test` reports it as ignored, never as
//! passed.

mod common;
use common::*;
use std::time::{Duration, Instant};
use uhp_daemon::config::Config;
use uhp_daemon::daemon::{run, Pipeline, RunOptions};
use uhp_daemon::source::socketcan::{kernel_has_can, SocketCanSource};
use uhp_daemon::source::{realtime_ns, CanSource, FrameFeed, SourceEvent};

#[test]
fn opening_an_absent_interface_names_it_and_the_cause() {
    let err = SocketCanSource::open("uhpabsent0", 0)
        .err()
        .expect("no interface uhpabsent0")
        .to_string();
    assert!(err.contains("uhpabsent0"), "{err}");
    if kernel_has_can() {
        assert!(err.contains("no such interface"), "unclear error: {err}");
    } else {
        assert!(err.contains("no CAN support"), "unclear error: {err}");
        // The cause once: not the interface lookup's ENODEV as well.
        assert!(
            !err.contains("No such device") && !err.contains("no such interface"),
            "two causes: {err}"
        );
    }
}

#[test]
#[ignore = "needs a kernel with CAN: tests/vm/rust-socketcan.sh runs it in the QEMU guest on vcan0"]
fn the_daemon_on_a_real_bus_receives_every_frame_and_estimates_as_the_reference() {
    let iface = std::env::var("UHP_TEST_CAN_IFACE").expect(
        "set UHP_TEST_CAN_IFACE to a CAN interface that is up (tests/vm/rust-socketcan.sh runs this on vcan0 in a guest)",
    );
    real_bus(&iface);
}

fn real_bus(iface: &str) {
    use socketcan::{CanSocket, EmbeddedFrame, Socket, StandardId};
    // 1. Raw reception with kernel timestamps.
    let mut src = SocketCanSource::open(iface, 1 << 20).expect("open");
    let tx = CanSocket::open(iface).expect("writer socket");
    let before = realtime_ns();
    for i in 0..100u32 {
        let f =
            socketcan::CanFrame::new(StandardId::new(0x181).unwrap(), &i.to_le_bytes()).unwrap();
        tx.write_frame(&f).unwrap();
    }
    let mut got = Vec::new();
    while got.len() < 100 {
        match src.next(Duration::from_secs(2)).unwrap() {
            SourceEvent::Frame(f) => got.push(f),
            SourceEvent::Idle => panic!("only {} of 100 frames arrived", got.len()),
            e => panic!("unexpected {e:?}"),
        }
    }
    for (i, f) in got.iter().enumerate() {
        assert_eq!(
            (f.id, f.dlc, &f.data[..4]),
            (0x181, 4, &(i as u32).to_le_bytes()[..])
        );
        assert!(
            f.t_ns >= before && f.t_ns <= realtime_ns(),
            "kernel timestamp on the wall clock"
        );
    }
    assert_eq!(
        src.next(Duration::from_millis(50)).unwrap(),
        SourceEvent::Idle,
        "no busy loop: waits"
    );

    // 2. The daemon on the bus: 2 s of the simulated robot at 1 kHz.
    let dir = scratch("socketcan");
    // A receive buffer and a log queue for the whole run, and no
    // compression: on an emulated CPU the daemon and its MCAP writer fall
    // seconds behind the bus (the kernel caps the buffer at rmem_max).
    let config = write_config(
        &dir,
        &service("socketcan"),
        &format!("kind = \"socketcan\"\ninterface = \"{iface}\"\nrx_buffer_bytes = 16777216"),
        "compression = \"none\"\nlog_queue = 32768",
        "",
    );
    let p = Pipeline::new(Config::load(&config).unwrap()).unwrap();
    // The robot's frames are made first: the writer stands in for the bus
    // hardware and only sends, on a 1 ms schedule per cycle.
    let mut feed = p.sim_feed().unwrap();
    let frames: Vec<_> = (0..2000 * 7)
        .map(|_| feed.next_frame().unwrap().unwrap())
        .collect();
    let source = p.open_source().unwrap();
    let mut opts = RunOptions::new();
    opts.status = false;
    // The run ends on the frame clock (kernel receive times), past the
    // schedule's 2.2 s with room for an emulated CPU that falls behind it.
    opts.duration = Some(Duration::from_secs(8));
    let writer = std::thread::spawn(move || {
        let start = Instant::now() + Duration::from_millis(200);
        let mut cycle = 0u32;
        for f in &frames {
            if f.id == 0x080 {
                let due = start + Duration::from_millis(cycle.into());
                std::thread::sleep(due.saturating_duration_since(Instant::now()));
                cycle += 1;
            }
            let sf = socketcan::CanFrame::new(StandardId::new(f.id as u16).unwrap(), f.payload())
                .unwrap();
            tx.write_frame_insist(&sf).unwrap();
        }
        start.elapsed()
    });
    let summary = run(&p, source, opts).unwrap();
    let sent_in = writer.join().unwrap();
    let c = &summary.counters;
    assert_eq!(
        c.frames,
        2000 * 7,
        "every frame received (sent in {sent_in:?}): {c:?}"
    );
    assert_eq!(c.log_dropped, 0, "every record logged: {c:?}");
    let log = read_log(&only_log(&dir));
    assert_eq!(log.frames.len(), 2000 * 7, "every frame logged");
    assert!(c.cycles >= 1999, "cycles {}", c.cycles);
    let want = reference(&config, &log.frames);
    assert_eq!(want.len(), log.estimates.len());
    for (m, (_, e)) in log.estimates.iter().zip(&want) {
        same_bits(&m.estimate, e).unwrap();
    }
}

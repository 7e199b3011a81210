//! SocketCAN. This host's kernel has no CAN (AF_CAN fails with errno 97):
//! here the test checks that opening fails with a clear error. With
//! `UHP_TEST_CAN_IFACE=vcan0` (in a guest kernel with vcan), it runs the
//! real thing: the simulated robot's frames written to the bus by this test,
//! received by the daemon with kernel timestamps, estimated and logged, and
//! the estimates equal the reference computed from the logged frames.

mod common;
use common::*;
use std::time::Duration;
use uhp_daemon::config::Config;
use uhp_daemon::daemon::{run, Pipeline, RunOptions};
use uhp_daemon::source::socketcan::{kernel_has_can, SocketCanSource};
use uhp_daemon::source::{realtime_ns, CanSource, FrameFeed, SourceEvent};

#[test]
fn socketcan_source() {
    let Ok(iface) = std::env::var("UHP_TEST_CAN_IFACE") else {
        let err = SocketCanSource::open("vcan0", 0)
            .err()
            .expect("no vcan0 on this host")
            .to_string();
        if kernel_has_can() {
            assert!(err.contains("vcan0"), "{err}");
        } else {
            assert!(
                err.contains("no CAN support") && err.contains("vcan0"),
                "unclear error: {err}"
            );
        }
        return;
    };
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
    let config = write_config(
        &dir,
        &service("socketcan"),
        &format!("kind = \"socketcan\"\ninterface = \"{iface}\""),
        "",
        "",
    );
    let p = Pipeline::new(Config::load(&config).unwrap()).unwrap();
    let mut feed = p.sim_feed().unwrap();
    let source = p.open_source().unwrap();
    let mut opts = RunOptions::new();
    opts.status = false;
    opts.duration = Some(Duration::from_millis(2500));
    let writer = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(200));
        for _ in 0..2000 * 7 {
            let f = feed.next_frame().unwrap().unwrap();
            let sf = socketcan::CanFrame::new(StandardId::new(f.id as u16).unwrap(), f.payload())
                .unwrap();
            tx.write_frame_insist(&sf).unwrap();
            if f.id == 0x080 {
                std::thread::sleep(Duration::from_micros(900));
            }
        }
    });
    let summary = run(&p, source, opts).unwrap();
    writer.join().unwrap();
    let log = read_log(&only_log(&dir));
    assert_eq!(log.frames.len(), 2000 * 7, "every frame received");
    assert!(
        summary.counters.cycles >= 1999,
        "cycles {}",
        summary.counters.cycles
    );
    let want = reference(&config, &log.frames);
    assert_eq!(want.len(), log.estimates.len());
    for (m, (_, e)) in log.estimates.iter().zip(&want) {
        same_bits(&m.estimate, e).unwrap();
    }
}

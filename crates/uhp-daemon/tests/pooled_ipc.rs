//! The daemon publishes on `pooled_ipc::PooledIpc` (the `ipc` service with
//! pooled per-loan state); a subscriber of iceoryx2's plain `ipc::Service`,
//! as any other program (Rust, C, C++, Python) would use, receives every
//! estimate, and the event wakes its listener.

mod common;
use common::*;
use iceoryx2::prelude::*;
use std::time::Duration;
use uhp_daemon::payload::EstimateMessage;
use uhp_daemon::publish::{EstimatePublisher, Qos, EVENT_NEW_ESTIMATE};

#[test]
fn a_plain_ipc_subscriber_receives_the_daemons_estimates() {
    let name = service("pooled-interop");
    let publisher = EstimatePublisher::new(
        &name,
        Qos {
            subscriber_buffer: 16,
            max_subscribers: 4,
        },
    )
    .unwrap();
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap();
    let sname: ServiceName = name.as_str().try_into().unwrap();
    let subscriber = node
        .service_builder(&sname)
        .publish_subscribe::<EstimateMessage>()
        .open()
        .expect("the daemon's service, opened as ipc::Service")
        .subscriber_builder()
        .create()
        .unwrap();
    let listener = node
        .service_builder(&sname)
        .event()
        .open()
        .expect("the daemon's event, opened as ipc::Service")
        .listener_builder()
        .create()
        .unwrap();
    let mut sent = Vec::new();
    for k in 0..10u64 {
        let mut m = EstimateMessage {
            header: Default::default(),
            estimate: uhp_dyn::Estimate::invalid(k as f64 * 1e-3, uhp_dyn::Flags::empty()),
        };
        m.header.sequence = k;
        assert_eq!(publisher.publish(&m).unwrap(), 1, "one subscriber");
        sent.push(m);
    }
    let mut events = 0;
    listener
        .timed_wait(
            |a| {
                assert_eq!(a.id.as_value(), EVENT_NEW_ESTIMATE);
                events += a.count;
            },
            Duration::from_secs(2),
        )
        .unwrap();
    assert_eq!(
        events, 10,
        "one event per estimate, seen by the plain listener"
    );
    let mut got = Vec::new();
    while let Some(s) = subscriber.receive().unwrap() {
        got.push(*s.payload());
    }
    assert_eq!(got.len(), sent.len());
    for (g, s) in got.iter().zip(&sent) {
        assert_eq!(g.header.sequence, s.header.sequence);
        assert_eq!(g.estimate.t.to_bits(), s.estimate.t.to_bits());
    }
}

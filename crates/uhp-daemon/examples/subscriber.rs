//! Subscribe to the daemon's estimates over iceoryx2 and print them.
//!
//!     cargo run -p uhp-daemon --example subscriber -- [SERVICE] [COUNT]
//!
//! Waits on the event service instead of polling; checks the layout version
//! and the sequence numbers. tests/examples.rs runs it against the daemon
//! on the simulated robot.

use std::time::Duration;
use uhp_daemon::payload::LAYOUT_VERSION;
use uhp_daemon::publish::{EstimateSubscriber, Qos};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let service = args.next().unwrap_or_else(|| "uhp/estimate".into());
    let count: u64 = args
        .next()
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(u64::MAX);
    // The same QoS as the daemon's defaults ([outputs] subscriber_buffer, max_subscribers).
    let sub = EstimateSubscriber::new(
        &service,
        Qos {
            subscriber_buffer: 1024,
            max_subscribers: 8,
        },
    )?;
    println!("waiting for estimates on `{service}`");
    let (mut n, mut last) = (0u64, None::<u64>);
    while n < count {
        sub.wait_and_drain(Duration::from_secs(1), &mut |m| {
            if n >= count {
                return;
            }
            assert_eq!(m.header.layout_version, LAYOUT_VERSION, "daemon speaks another layout");
            if let Some(l) = last {
                if m.header.sequence != l + 1 {
                    println!("  ({} cycles lost)", m.header.sequence - l - 1);
                }
            }
            last = Some(m.header.sequence);
            let e = &m.estimate;
            println!(
                "#{:<7} t {:8.3} s  x_cn ({:+.4}, {:+.4}, {:+.4}) m  F_Cn ({:+6.2}, {:+6.2}, {:+6.2}) N  flags {:#06x}/{:#06x}",
                m.header.sequence, e.t, e.x_cn[0], e.x_cn[1], e.x_cn[2], e.f_cn[0], e.f_cn[1], e.f_cn[2],
                e.flags, m.header.cycle_flags
            );
            n += 1;
        })?;
    }
    Ok(())
}

//! Subscribers' losses, counted on the daemon side.
//!
//! iceoryx2 0.10 cannot tell a publisher that a subscriber lost estimates.
//! With safe overflow (the estimate service's setting: a slow subscriber
//! gets the newest estimate and never blocks the loop), `send` overwrites
//! the oldest sample of a full subscriber buffer, counts that subscriber as
//! delivered to, and calls neither the backpressure nor the degradation
//! handler; the publisher has no public view of its connections (docs/daemon.md
//! names the source lines).
//!
//! So every [`crate::publish::EstimateSubscriber`] counts its own losses, the
//! gaps in `header.sequence`, and after a receive that found new ones
//! publishes its running total ([`LossReport`]) on the service
//! `<service>/subscriber_losses`. The daemon reads these reports once a
//! second and counts their increases (`subscriber_lost` in the diagnostics).
//! A subscriber of another program (plain iceoryx2) reports nothing, and one
//! that stopped receiving reports its losses only when it receives again.

use crate::pooled_ipc::PooledIpc;
use crate::publish::{EstimatePublisher, PublishError, Qos};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::cell::{Cell, RefCell};
use std::time::{Duration, Instant};

pub use crate::config::{loss_report_service, LOSS_REPORT_SUFFIX};
/// The iceoryx2 type name of [`LossReport`].
pub const TYPE_NAME: &str = "uhp::LossReport.v1";

/// One subscriber's losses, as it counts them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(C)]
pub struct LossReport {
    /// Estimates lost (gaps in `header.sequence`) since this subscriber
    /// received its first estimate from `publisher`.
    pub lost: u64,
    /// The daemon's estimate publisher (iceoryx2 `UniquePublisherId`), low
    /// and high 64 bits: a report about an earlier daemon is ignored.
    pub publisher: [u64; 2],
}

// SAFETY: repr(C), integers only.
unsafe impl ZeroCopySend for LossReport {
    unsafe fn type_name() -> &'static str {
        TYPE_NAME
    }
}

fn split(id: u128) -> [u64; 2] {
    [id as u64, (id >> 64) as u64]
}

fn join(v: [u64; 2]) -> u128 {
    v[0] as u128 | (v[1] as u128) << 64
}

type Factory =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<PooledIpc, LossReport, ()>;

/// The report service of `estimate_service`; the same settings on both
/// sides (an opener must ask for what the creator set).
fn open_service(
    node: &Node<PooledIpc>,
    estimate_service: &str,
    qos: Qos,
    create: bool,
) -> Result<Factory, String> {
    let name = loss_report_service(estimate_service);
    let name: ServiceName = name.as_str().try_into().map_err(|e| format!("{e:?}"))?;
    let b = node
        .service_builder(&name)
        .publish_subscribe::<LossReport>()
        .max_publishers(qos.max_subscribers.max(1))
        .max_subscribers(1)
        .subscriber_max_buffer_size(qos.max_subscribers.max(1))
        .history_size(0)
        // Only the latest total of each subscriber matters.
        .enable_safe_overflow(true);
    if create {
        b.open_or_create().map_err(|e| format!("{e:?}"))
    } else {
        b.open().map_err(|e| format!("{e:?}"))
    }
}

#[derive(Clone, Copy)]
struct Slot {
    reporter: u128,
    last: u64,
    seen: u64,
}

/// The daemon's side: the reports' subscriber and the last total of each
/// reporting subscriber.
pub struct LossCounter {
    subscriber: Subscriber<PooledIpc, LossReport, ()>,
    _service: Factory,
    own: u128,
    /// At most `max_subscribers` reporters live at once (the service's
    /// publisher limit); allocated at start. When full, the least recently
    /// heard one is replaced (if it was still alive, its next report counts
    /// its whole total again).
    slots: Vec<Slot>,
    cap: usize,
    tick: u64,
    total: u64,
}

impl LossCounter {
    /// Open (or create) the report service of `publisher`'s estimate service.
    pub fn open(
        publisher: &EstimatePublisher,
        service: &str,
        qos: Qos,
    ) -> Result<LossCounter, PublishError> {
        let err = |what: &'static str, detail: String| PublishError {
            service: loss_report_service(service),
            what,
            detail,
        };
        let factory = open_service(publisher.node(), service, qos, true)
            .map_err(|e| err("cannot open or create the loss report service", e))?;
        let subscriber = factory
            .subscriber_builder()
            .create()
            .map_err(|e| err("cannot create the loss report subscriber", format!("{e:?}")))?;
        Ok(LossCounter {
            subscriber,
            _service: factory,
            own: publisher.id(),
            slots: Vec::with_capacity(qos.max_subscribers.max(1)),
            cap: qos.max_subscribers.max(1),
            tick: 0,
            total: 0,
        })
    }

    /// Read the reports that came since the last call (at most twice the
    /// buffer: a flood of reports cannot hold the loop); returns the
    /// estimates subscribers reported lost since the start. No allocation.
    pub fn poll(&mut self) -> u64 {
        self.tick += 1;
        for _ in 0..2 * self.cap {
            match self.subscriber.receive() {
                Ok(Some(s)) => {
                    let from = s.header().publisher_id().value();
                    self.account(from, *s);
                }
                Ok(None) | Err(_) => break,
            }
        }
        self.total
    }

    fn account(&mut self, from: u128, r: LossReport) {
        if join(r.publisher) != self.own {
            return;
        }
        let i = match self.slots.iter().position(|s| s.reporter == from) {
            Some(i) => i,
            None => {
                let fresh = Slot {
                    reporter: from,
                    last: 0,
                    seen: self.tick,
                };
                if self.slots.len() < self.cap {
                    self.slots.push(fresh);
                    self.slots.len() - 1
                } else {
                    let i = self
                        .slots
                        .iter()
                        .enumerate()
                        .min_by_key(|(_, s)| s.seen)
                        .map_or(0, |(i, _)| i);
                    self.slots[i] = fresh;
                    i
                }
            }
        };
        let s = &mut self.slots[i];
        self.total = self.total.saturating_add(r.lost.saturating_sub(s.last));
        s.last = s.last.max(r.lost);
        s.seen = self.tick;
    }
}

/// The subscriber's side: gaps in the sequence of one daemon's estimates,
/// and the report port, created at the first loss (a subscriber that loses
/// nothing has none).
pub(crate) struct LossReporter {
    service: String,
    qos: Qos,
    /// May create the report service (the shared root; in a private root
    /// only the daemon creates services).
    create: bool,
    publisher: Cell<u128>,
    last_seq: Cell<Option<u64>>,
    lost: Cell<u64>,
    reported: Cell<u64>,
    port: RefCell<Option<Publisher<PooledIpc, LossReport, ()>>>,
    _factory: RefCell<Option<Factory>>,
    next_try: Cell<Option<Instant>>,
}

impl LossReporter {
    pub(crate) fn new(service: &str, qos: Qos, create: bool) -> LossReporter {
        LossReporter {
            service: service.to_string(),
            qos,
            create,
            publisher: Cell::new(0),
            last_seq: Cell::new(None),
            lost: Cell::new(0),
            reported: Cell::new(0),
            port: RefCell::new(None),
            _factory: RefCell::new(None),
            next_try: Cell::new(None),
        }
    }

    /// An estimate of sequence `seq` from the estimate publisher `from`.
    pub(crate) fn on_sample(&self, seq: u64, from: u128) {
        if from != self.publisher.get() {
            // Another daemon (a restart): its sequence starts again.
            self.publisher.set(from);
            self.last_seq.set(None);
            self.lost.set(0);
            self.reported.set(0);
        }
        if let Some(last) = self.last_seq.get() {
            if seq > last {
                self.lost
                    .set(self.lost.get().saturating_add(seq - last - 1));
            }
        }
        self.last_seq.set(Some(seq));
    }

    /// Estimates lost since the first one of the current daemon.
    pub(crate) fn lost(&self) -> u64 {
        self.lost.get()
    }

    /// Send the total if it grew since the last report. A report service
    /// that cannot be opened is tried again at most once a second; a
    /// failed send is tried again after the next receive.
    pub(crate) fn report(&self, node: &Node<PooledIpc>) {
        let lost = self.lost.get();
        if lost == self.reported.get() {
            return;
        }
        let mut port = self.port.borrow_mut();
        if port.is_none() {
            let now = Instant::now();
            if self.next_try.get().is_some_and(|t| now < t) {
                return;
            }
            self.next_try.set(Some(now + Duration::from_secs(1)));
            let Ok(f) = open_service(node, &self.service, self.qos, self.create) else {
                return;
            };
            let Ok(p) = f.publisher_builder().create() else {
                return;
            };
            *port = Some(p);
            *self._factory.borrow_mut() = Some(f);
        }
        let Some(p) = port.as_ref() else { return };
        let r = LossReport {
            lost,
            publisher: split(self.publisher.get()),
        };
        if p.send_copy(r).is_ok() {
            self.reported.set(lost);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_split_and_join() {
        let id = 0x0123_4567_89ab_cdef_fedc_ba98_7654_3210u128;
        assert_eq!(join(split(id)), id);
    }

    #[test]
    fn gaps_are_counted_per_daemon() {
        let r = LossReporter::new(
            "unused",
            Qos {
                subscriber_buffer: 1,
                max_subscribers: 1,
            },
            false,
        );
        for s in [0, 1, 2, 5, 6, 10] {
            r.on_sample(s, 7);
        }
        assert_eq!(r.lost(), 2 + 3);
        // A restarted daemon (another publisher) starts from 0 again.
        for s in [0, 1, 3] {
            r.on_sample(s, 8);
        }
        assert_eq!(r.lost(), 1);
    }
}

//! iceoryx2: one publish-subscribe service carrying [`EstimateMessage`] and
//! an event service of the same name, notified after every publish (unless
//! `outputs.notify = false`), so that subscribers can wait instead of polling.

use crate::payload::EstimateMessage;
use crate::pooled_ipc::PooledIpc;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::time::Duration;

/// Event id sent after each published estimate.
pub const EVENT_NEW_ESTIMATE: usize = 1;

#[derive(Debug, thiserror::Error)]
#[error("iceoryx2 service `{service}`: {what}: {detail}")]
pub struct PublishError {
    pub service: String,
    pub what: &'static str,
    pub detail: String,
}

/// Quality of service, identical on both sides (the opener verifies it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Qos {
    pub subscriber_buffer: usize,
    pub max_subscribers: usize,
}

type Pubsub =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<PooledIpc, EstimateMessage, ()>;
type Event = iceoryx2::service::port_factory::event::PortFactory<PooledIpc>;

struct Services {
    node: Node<PooledIpc>,
    pubsub: Pubsub,
    event: Event,
}

fn open(service: &str, qos: Qos) -> Result<Services, PublishError> {
    let err = |what: &'static str, e: &dyn std::fmt::Debug| PublishError {
        service: service.to_string(),
        what,
        detail: format!("{e:?}"),
    };
    // iceoryx2 warns that it runs on its default configuration; that is intended.
    set_log_level_from_env_or(LogLevel::Error);
    let node = NodeBuilder::new()
        // The daemon handles SIGTERM/SIGINT itself.
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<PooledIpc>()
        .map_err(|e| err("cannot create node", &e))?;
    // A daemon killed by SIGKILL (or the watchdog) leaves its ports behind:
    // remove those of dead processes so that the restarted daemon can publish.
    let _ = node.try_cleanup_dead_nodes();
    let name: ServiceName = service
        .try_into()
        .map_err(|e| err("bad service name", &e))?;
    let pubsub = node
        .service_builder(&name)
        .publish_subscribe::<EstimateMessage>()
        .subscriber_max_buffer_size(qos.subscriber_buffer)
        .history_size(0)
        .max_subscribers(qos.max_subscribers)
        // One daemon per service: a second one fails to create its publisher.
        .max_publishers(1)
        .open_or_create()
        .map_err(|e| err("cannot open or create the publish-subscribe service", &e))?;
    let event = node
        .service_builder(&name)
        .event()
        .open_or_create()
        .map_err(|e| err("cannot open or create the event service", &e))?;
    Ok(Services {
        node,
        pubsub,
        event,
    })
}

pub struct EstimatePublisher {
    service: String,
    publisher: Publisher<PooledIpc, EstimateMessage, ()>,
    notifier: Notifier<PooledIpc>,
    event_id: EventId,
    notify: bool,
    _services: Services,
}

impl EstimatePublisher {
    pub fn new(service: &str, qos: Qos) -> Result<EstimatePublisher, PublishError> {
        let s = open(service, qos)?;
        let err = |what: &'static str, e: &dyn std::fmt::Debug| PublishError {
            service: service.to_string(),
            what,
            detail: format!("{e:?}"),
        };
        let publisher = s.pubsub.publisher_builder().create().map_err(|e| {
            use iceoryx2::port::publisher::PublisherCreateError as E;
            match e {
                E::ExceedsMaxSupportedPublishers => err(
                    "cannot create publisher: another daemon publishes on this service \
                     (stop it, or give this one another outputs.service)",
                    &e,
                ),
                _ => err("cannot create publisher", &e),
            }
        })?;
        let notifier = s
            .event
            .notifier_builder()
            .create()
            .map_err(|e| err("cannot create notifier", &e))?;
        Ok(EstimatePublisher {
            service: service.to_string(),
            publisher,
            notifier,
            event_id: EventId::new(EVENT_NEW_ESTIMATE),
            notify: true,
            _services: s,
        })
    }

    /// Whether `publish` notifies the event service (on by default).
    pub fn set_notify(&mut self, notify: bool) {
        self.notify = notify;
    }

    /// Publish one message (zero-copy into shared memory) and notify (if
    /// on); returns how many subscribers received it.
    pub fn publish(&self, msg: &EstimateMessage) -> Result<usize, PublishError> {
        let err = |what: &'static str, e: &dyn std::fmt::Debug| PublishError {
            service: self.service.clone(),
            what,
            detail: format!("{e:?}"),
        };
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| err("loan failed", &e))?;
        let n = sample
            .write_payload(*msg)
            .send()
            .map_err(|e| err("send failed", &e))?;
        if self.notify {
            self.notifier
                .notify_with_custom_event_id(self.event_id)
                .map_err(|e| err("notify failed", &e))?;
        }
        Ok(n)
    }
}

/// A subscriber that waits on the event (used by `echo`/`stats` and tests).
pub struct EstimateSubscriber {
    service: String,
    subscriber: Subscriber<PooledIpc, EstimateMessage, ()>,
    /// None: a polling subscriber, which the daemon's event wakes never.
    listener: Option<Listener<PooledIpc>>,
    _services: Services,
}

impl EstimateSubscriber {
    pub fn new(service: &str, qos: Qos) -> Result<EstimateSubscriber, PublishError> {
        Self::open(service, qos, true)
    }

    /// Without a listener: `wait_and_drain` sleeps for its timeout instead
    /// of waiting for the event, and the daemon's notification after each
    /// publish wakes no process for it (a subscriber that wants every 10th
    /// estimate needs no wake-up per cycle).
    pub fn polling(service: &str, qos: Qos) -> Result<EstimateSubscriber, PublishError> {
        Self::open(service, qos, false)
    }

    fn open(service: &str, qos: Qos, listen: bool) -> Result<EstimateSubscriber, PublishError> {
        let s = open(service, qos)?;
        let err = |what: &'static str, e: &dyn std::fmt::Debug| PublishError {
            service: service.to_string(),
            what,
            detail: format!("{e:?}"),
        };
        let subscriber = s
            .pubsub
            .subscriber_builder()
            .create()
            .map_err(|e| err("cannot create subscriber", &e))?;
        let listener = listen
            .then(|| s.event.listener_builder().create())
            .transpose()
            .map_err(|e| err("cannot create listener", &e))?;
        Ok(EstimateSubscriber {
            service: service.to_string(),
            subscriber,
            listener,
            _services: s,
        })
    }

    /// Wait up to `timeout` for a notification (a polling subscriber:
    /// sleep `timeout`) when nothing is queued, then hand every queued
    /// message to `f`; returns how many there were.
    pub fn wait_and_drain(
        &self,
        timeout: Duration,
        f: &mut dyn FnMut(&EstimateMessage),
    ) -> Result<usize, PublishError> {
        let err = |what: &'static str, e: &dyn std::fmt::Debug| PublishError {
            service: self.service.clone(),
            what,
            detail: format!("{e:?}"),
        };
        let mut n = self.drain(f, &err)?;
        if n == 0 {
            match &self.listener {
                Some(l) => {
                    l.timed_wait(|_| {}, timeout)
                        .map_err(|e| err("wait failed", &e))?;
                }
                None => std::thread::sleep(timeout),
            }
            n = self.drain(f, &err)?;
        }
        Ok(n)
    }

    /// Hand every queued message to `f` without waiting (a subscriber that
    /// polls on its own period, e.g. a controller on its own core).
    pub fn poll(&self, f: &mut dyn FnMut(&EstimateMessage)) -> Result<usize, PublishError> {
        let err = |what: &'static str, e: &dyn std::fmt::Debug| PublishError {
            service: self.service.clone(),
            what,
            detail: format!("{e:?}"),
        };
        self.drain(f, &err)
    }

    fn drain(
        &self,
        f: &mut dyn FnMut(&EstimateMessage),
        err: &dyn Fn(&'static str, &dyn std::fmt::Debug) -> PublishError,
    ) -> Result<usize, PublishError> {
        let mut n = 0;
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(|e| err("receive failed", &e))?
        {
            f(&s);
            n += 1;
        }
        Ok(n)
    }

    /// Publishers on the service now: 0 while no daemon runs on it.
    pub fn publishers(&self) -> usize {
        self._services
            .pubsub
            .dynamic_config()
            .number_of_publishers()
    }

    pub fn node(&self) -> &Node<PooledIpc> {
        &self._services.node
    }
}

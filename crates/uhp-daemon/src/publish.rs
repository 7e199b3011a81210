//! iceoryx2: one publish-subscribe service carrying [`EstimateMessage`] and
//! an event service of the same name, notified after every publish (unless
//! `outputs.notify = false`), so that subscribers can wait instead of polling;
//! and the same pair at [`diagnostics_service`] carrying the once-a-second
//! [`DiagnosticsMessage`], on the same node.

use crate::diag::Diagnostics;
use crate::ipc_root::{describe_process, publisher_config, subscriber_config, Iceoryx2Root};
use crate::losses::LossReporter;
use crate::payload::{DiagnosticsMessage, EstimateMessage, DIAGNOSTICS_CAPACITY};
use crate::pooled_ipc::PooledIpc;
use iceoryx2::node::NodeCreationFailure;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::time::Duration;

/// Event id sent after each published estimate (and diagnostics record).
pub const EVENT_NEW_ESTIMATE: usize = 1;

pub use crate::config::diagnostics_service;

/// Diagnostics records a subscriber may queue (one a second: the estimates'
/// one-second buffer would be twenty minutes of records).
pub const DIAGNOSTICS_BUFFER: usize = 16;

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

impl Qos {
    /// The QoS of the configuration's `[outputs]` (`subscriber_buffer`,
    /// `max_subscribers`), which the daemon and its subscribers share.
    pub fn of(o: &crate::config::OutputsConfig) -> Qos {
        Qos {
            subscriber_buffer: o.subscriber_buffer,
            max_subscribers: o.max_subscribers,
        }
    }

    /// The QoS of the diagnostics service that goes with this one.
    pub fn diagnostics(self) -> Qos {
        Qos {
            subscriber_buffer: self.subscriber_buffer.min(DIAGNOSTICS_BUFFER),
            ..self
        }
    }
}

/// What the daemon's services carry.
pub trait Payload: ZeroCopySend + core::fmt::Debug + Copy + 'static {
    /// The publisher's sequence number of a message that has one (its gaps
    /// are a subscriber's losses).
    fn sequence(&self) -> Option<u64> {
        None
    }
}
impl Payload for EstimateMessage {
    fn sequence(&self) -> Option<u64> {
        Some(self.header.sequence)
    }
}
impl Payload for DiagnosticsMessage {}

type Pubsub<T> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<PooledIpc, T, ()>;
type Event = iceoryx2::service::port_factory::event::PortFactory<PooledIpc>;
/// Live processes at a service, or why they cannot be listed.
type Holders = Result<Vec<String>, String>;

struct Services<T: Payload> {
    node: Node<PooledIpc>,
    /// The node's iceoryx2 configuration (for another service on it).
    config: Config,
    private: bool,
    pubsub: Pubsub<T>,
    event: Event,
    /// Live processes registered at the service before this one opened it.
    holders: Holders,
    /// A publisher's hold on its private root.
    _root_lock: Option<crate::ipc_root::PublisherConfig>,
}

/// Which side opens the service: the daemon creates it (and checks who
/// else holds it), a subscriber in a private root only opens it.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Role {
    Publisher,
    Subscriber,
}

/// A node under `config`, with the resources of dead processes removed.
fn node(config: &Config) -> Result<Node<PooledIpc>, NodeCreationFailure> {
    let node = NodeBuilder::new()
        .config(config)
        // The daemon handles SIGTERM/SIGINT itself.
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<PooledIpc>()?;
    // A daemon killed by SIGKILL (or the watchdog) leaves its ports behind:
    // remove those of dead processes so that the restarted daemon can publish.
    let _ = node.try_cleanup_dead_nodes();
    Ok(node)
}

/// Remove what dead processes left under `config` (a private root's
/// previous prefix).
pub(crate) fn cleanup_dead_nodes(config: &Config) {
    let _ = node(config);
}

/// The live processes registered at an existing service, for a log line
/// (`Err`: the service exists but this user may not read it).
fn live_holders(name: &ServiceName, config: &Config) -> Result<Vec<String>, String> {
    let details = PooledIpc::details(name, config, MessagingPattern::PublishSubscribe)
        .map_err(|e| format!("{e:?}"))?;
    let Some(dynamic) = details.and_then(|d| d.dynamic_details) else {
        return Ok(Vec::new());
    };
    Ok(dynamic
        .nodes
        .iter()
        .filter_map(|n| match n {
            NodeState::Dead(_) => None,
            n => Some(match n.node_id().pid::<PooledIpc>() {
                Ok(pid) => describe_process(pid.value()),
                Err(_) => format!("node {:#x}", n.node_id().value()),
            }),
        })
        .collect())
}

/// "held by pid 1234 (python3, user mallory)", or why nobody can say.
fn holders_text(holders: &Result<Vec<String>, String>) -> String {
    match holders {
        Ok(h) if h.is_empty() => "no live process holds it".into(),
        Ok(h) => format!("held by {}", h.join(", ")),
        Err(e) => format!("created by a process of another user (this user cannot read it: {e})"),
    }
}

/// A node in `root` and `service` opened on it.
fn open<T: Payload>(
    service: &str,
    qos: Qos,
    root: &Iceoryx2Root,
    role: Role,
) -> Result<Services<T>, PublishError> {
    // iceoryx2 warns that it runs on its default configuration; that is intended.
    set_log_level_from_env_or(LogLevel::Error);
    let (config, lock) = match role {
        Role::Publisher => {
            let c = publisher_config(root)?;
            (c.config.clone(), Some(c))
        }
        Role::Subscriber => (subscriber_config(root)?, None),
    };
    let node = node(&config).map_err(|e| PublishError {
        service: service.to_string(),
        what: "cannot create node",
        detail: format!("{e:?}"),
    })?;
    let private = matches!(root, Iceoryx2Root::Private(_));
    let (pubsub, event, holders) = open_on(&node, &config, private, service, qos, role)?;
    Ok(Services {
        node,
        config,
        private,
        pubsub,
        event,
        holders,
        _root_lock: lock,
    })
}

/// `service` (publish-subscribe and event) on an existing node, with the
/// live processes that held it before: a publisher refuses a service that
/// another process publishes on or created with other settings.
fn open_on<T: Payload>(
    node: &Node<PooledIpc>,
    config: &Config,
    private: bool,
    service: &str,
    qos: Qos,
    role: Role,
) -> Result<(Pubsub<T>, Event, Holders), PublishError> {
    let err = |what: &'static str, e: &dyn std::fmt::Debug| PublishError {
        service: service.to_string(),
        what,
        detail: format!("{e:?}"),
    };
    let name: ServiceName = service
        .try_into()
        .map_err(|e| err("bad service name", &e))?;
    // Before opening: who else holds the service, if it exists.
    let holders = match role {
        Role::Publisher => live_holders(&name, config),
        Role::Subscriber => Ok(Vec::new()),
    };
    let refused = |what: &'static str, e: &dyn std::fmt::Debug| PublishError {
        service: service.to_string(),
        what,
        detail: format!("{e:?}; the service is {}", holders_text(&holders)),
    };
    let builder = node
        .service_builder(&name)
        .publish_subscribe::<T>()
        .subscriber_max_buffer_size(qos.subscriber_buffer)
        .history_size(0)
        .max_subscribers(qos.max_subscribers)
        // One daemon per service: a second one fails to create its publisher.
        .max_publishers(1);
    let pubsub = match (role, private) {
        (Role::Subscriber, true) => builder
            .open()
            .map_err(|e| err("no daemon publishes on this service in its root", &e))?,
        (Role::Publisher, _) => builder.open_or_create().map_err(|e| {
            refused(
                "refusing to publish: the service cannot be opened or created",
                &e,
            )
        })?,
        (Role::Subscriber, false) => builder
            .open_or_create()
            .map_err(|e| err("cannot open or create the publish-subscribe service", &e))?,
    };
    if role == Role::Publisher && pubsub.static_config().max_publishers() != 1 {
        return Err(refused(
            "refusing to publish: another process created the service for several publishers",
            &pubsub.static_config().max_publishers(),
        ));
    }
    let event = node
        .service_builder(&name)
        .event()
        .open_or_create()
        .map_err(|e| err("cannot open or create the event service", &e))?;
    Ok((pubsub, event, holders))
}

pub struct EstimatePublisher {
    service: String,
    publisher: Publisher<PooledIpc, EstimateMessage, ()>,
    notifier: Notifier<PooledIpc>,
    event_id: EventId,
    notify: bool,
    _services: Services<EstimateMessage>,
}

impl EstimatePublisher {
    /// Publish in iceoryx2's shared default root (development and tests).
    pub fn new(service: &str, qos: Qos) -> Result<EstimatePublisher, PublishError> {
        Self::in_root(service, qos, &Iceoryx2Root::Shared)
    }

    /// Publish under `root` (see [`crate::ipc_root`]). Refuses a service
    /// that another live process publishes on, or created with other
    /// settings, naming the processes that hold it.
    pub fn in_root(
        service: &str,
        qos: Qos,
        root: &Iceoryx2Root,
    ) -> Result<EstimatePublisher, PublishError> {
        let s = open(service, qos, root, Role::Publisher)?;
        let err = |what: &'static str, e: &dyn std::fmt::Debug| PublishError {
            service: service.to_string(),
            what,
            detail: format!("{e:?}"),
        };
        let publisher = s
            .pubsub
            .publisher_builder()
            .create()
            .map_err(|e| PublishError {
                service: service.to_string(),
                what: "refusing to publish: another process publishes on this service",
                detail: format!("{e:?}; the service is {}", holders_text(&s.holders)),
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

    /// The estimate publisher's iceoryx2 id (`UniquePublisherId`), which
    /// every sample carries.
    pub fn id(&self) -> u128 {
        self.publisher.id().value()
    }

    pub(crate) fn node(&self) -> &Node<PooledIpc> {
        &self._services.node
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

    /// The publisher of the diagnostics service that goes with this one
    /// ([`diagnostics_service`]), on the same node (in a private root the
    /// same prefix), with the same checks of who holds it and the same
    /// notification setting.
    pub fn diagnostics(&self, qos: Qos) -> Result<DiagnosticsPublisher, PublishError> {
        let service = diagnostics_service(&self.service);
        let s = &self._services;
        let (pubsub, event, holders) = open_on::<DiagnosticsMessage>(
            &s.node,
            &s.config,
            s.private,
            &service,
            qos.diagnostics(),
            Role::Publisher,
        )?;
        let publisher = pubsub
            .publisher_builder()
            .create()
            .map_err(|e| PublishError {
                service: service.clone(),
                what: "refusing to publish: another process publishes on this service",
                detail: format!("{e:?}; the service is {}", holders_text(&holders)),
            })?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| PublishError {
                service: service.clone(),
                what: "cannot create notifier",
                detail: format!("{e:?}"),
            })?;
        Ok(DiagnosticsPublisher {
            service,
            publisher,
            notifier,
            notify: self.notify,
            buf: Vec::with_capacity(DIAGNOSTICS_CAPACITY),
            _pubsub: pubsub,
            _event: event,
        })
    }
}

/// Publishes the once-a-second diagnostics record: the MCAP log's CDR bytes
/// of it, encoded into a buffer allocated once.
pub struct DiagnosticsPublisher {
    service: String,
    publisher: Publisher<PooledIpc, DiagnosticsMessage, ()>,
    notifier: Notifier<PooledIpc>,
    notify: bool,
    buf: Vec<u8>,
    _pubsub: Pubsub<DiagnosticsMessage>,
    _event: Event,
}

impl DiagnosticsPublisher {
    /// Encode, publish and notify (if on); returns how many subscribers
    /// received it.
    pub fn publish(&mut self, d: &Diagnostics) -> Result<usize, PublishError> {
        let err = |what: &'static str, e: &dyn std::fmt::Debug| PublishError {
            service: self.service.clone(),
            what,
            detail: format!("{e:?}"),
        };
        crate::mcap_schema::encode_diagnostics(&mut self.buf, d);
        let msg = DiagnosticsMessage::new(&self.buf)
            .ok_or_else(|| err("record larger than the message", &self.buf.len()))?;
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| err("loan failed", &e))?;
        let n = sample
            .write_payload(msg)
            .send()
            .map_err(|e| err("send failed", &e))?;
        if self.notify {
            self.notifier
                .notify_with_custom_event_id(EventId::new(EVENT_NEW_ESTIMATE))
                .map_err(|e| err("notify failed", &e))?;
        }
        Ok(n)
    }
}

/// A subscriber to one of the daemon's services, which waits on its event
/// (used by `echo`/`stats` and tests) or polls.
pub struct ServiceSubscriber<T: Payload> {
    service: String,
    subscriber: Subscriber<PooledIpc, T, ()>,
    /// None: a polling subscriber, which the daemon's event wakes never.
    listener: Option<Listener<PooledIpc>>,
    /// Own losses (sequence gaps), reported to the daemon.
    losses: LossReporter,
    _services: Services<T>,
}

/// The estimates, one per cycle.
pub type EstimateSubscriber = ServiceSubscriber<EstimateMessage>;
/// The diagnostics records, one a second: open it at
/// [`diagnostics_service`] with [`Qos::diagnostics`].
pub type DiagnosticsSubscriber = ServiceSubscriber<DiagnosticsMessage>;

impl<T: Payload> ServiceSubscriber<T> {
    /// Subscribe in iceoryx2's shared default root.
    pub fn new(service: &str, qos: Qos) -> Result<ServiceSubscriber<T>, PublishError> {
        Self::in_root(service, qos, &Iceoryx2Root::Shared)
    }

    /// Subscribe to the daemon publishing under `root` (in a private root
    /// the service must exist: a subscriber never creates it there).
    pub fn in_root(
        service: &str,
        qos: Qos,
        root: &Iceoryx2Root,
    ) -> Result<ServiceSubscriber<T>, PublishError> {
        Self::open(service, qos, root, true)
    }

    /// Without a listener: `wait_and_drain` sleeps for its timeout instead
    /// of waiting for the event, and the daemon's notification after each
    /// publish wakes no process for it (a subscriber that wants every 10th
    /// estimate needs no wake-up per cycle).
    pub fn polling(
        service: &str,
        qos: Qos,
        root: &Iceoryx2Root,
    ) -> Result<ServiceSubscriber<T>, PublishError> {
        Self::open(service, qos, root, false)
    }

    fn open(
        service: &str,
        qos: Qos,
        root: &Iceoryx2Root,
        listen: bool,
    ) -> Result<ServiceSubscriber<T>, PublishError> {
        let s = open(service, qos, root, Role::Subscriber)?;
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
        let shared = !matches!(root, Iceoryx2Root::Private(_));
        Ok(ServiceSubscriber {
            service: service.to_string(),
            subscriber,
            listener,
            losses: LossReporter::new(service, qos, shared),
            _services: s,
        })
    }

    /// Wait up to `timeout` for a notification (a polling subscriber:
    /// sleep `timeout`) when nothing is queued, then hand every queued
    /// message to `f`; returns how many there were.
    pub fn wait_and_drain(
        &self,
        timeout: Duration,
        f: &mut dyn FnMut(&T),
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
    pub fn poll(&self, f: &mut dyn FnMut(&T)) -> Result<usize, PublishError> {
        let err = |what: &'static str, e: &dyn std::fmt::Debug| PublishError {
            service: self.service.clone(),
            what,
            detail: format!("{e:?}"),
        };
        self.drain(f, &err)
    }

    fn drain(
        &self,
        f: &mut dyn FnMut(&T),
        err: &dyn Fn(&'static str, &dyn std::fmt::Debug) -> PublishError,
    ) -> Result<usize, PublishError> {
        let mut n = 0;
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(|e| err("receive failed", &e))?
        {
            if let Some(seq) = s.sequence() {
                self.losses
                    .on_sample(seq, s.header().publisher_id().value());
            }
            f(&s);
            n += 1;
        }
        if n > 0 {
            self.losses.report(&self._services.node);
        }
        Ok(n)
    }

    /// Estimates this subscriber lost since the first one it received from
    /// the current daemon: the gaps in `header.sequence` (a full buffer's
    /// oldest estimates, overwritten). Reported to the daemon, which counts
    /// them as `subscriber_lost`.
    pub fn lost(&self) -> u64 {
        self.losses.lost()
    }

    /// Publishers on the service now: 0 while no daemon runs on it.
    pub fn publisher_count(&self) -> usize {
        self._services
            .pubsub
            .dynamic_config()
            .number_of_publishers()
    }

    pub fn node(&self) -> &Node<PooledIpc> {
        &self._services.node
    }

    /// The processes publishing on the service, for a log line: who feeds
    /// this subscriber (`pid 1234 (uhp-daemon, user uhp)`).
    pub fn publishers(&self) -> Vec<String> {
        let mut out = Vec::new();
        self._services.pubsub.dynamic_config().list_publishers(|p| {
            out.push(match p.node_id.pid::<PooledIpc>() {
                Ok(pid) => describe_process(pid.value()),
                Err(_) => format!("node {:#x}", p.node_id.value()),
            });
            CallbackProgression::Continue
        });
        out
    }
}

//! The Foxglove WebSocket server, sized for what it serves: a few viewers
//! on the robot PC, next to a daemon whose log must not lose a record.
//!
//! Stages: [`Acceptor`] (the listening socket: a connection limit with a
//! clear refusal, accept errors such as EMFILE met by backing off, never by
//! dropping the listener), [`handshake`] (a deadline and a size limit on the
//! HTTP upgrade; the subprotocols of [`Subprotocol`]), [`Outbox`] (each
//! client's bounded queue, oldest dropped, said once per client) and the
//! client thread (subscriptions in, message data out, within a CPU budget).
//!
//! The wire format is the Foxglove WebSocket protocol: `foxglove.sdk.v1` is
//! `foxglove.websocket.v1` under a new name (same messages; Foxglove's
//! statement, quoted by Lichtblick when it added the new name), and
//! `foxglove.sdk.v1.1` sends each schema once in a table that channels
//! refer to by id.

use serde::Deserialize;
use std::collections::{HashMap, VecDeque};
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tungstenite::handshake::server::{Request, Response};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message, WebSocket};

/// The subprotocols this server speaks, newest first (the one chosen when a
/// client offers several).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Subprotocol {
    /// Schemas in a table, sent once per connection.
    SdkV1_1,
    SdkV1,
    /// The protocol's first name (Lichtblick, older Foxglove Studio, bridges).
    WebsocketV1,
}

impl Subprotocol {
    pub const ALL: [Subprotocol; 3] = [
        Subprotocol::SdkV1_1,
        Subprotocol::SdkV1,
        Subprotocol::WebsocketV1,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Subprotocol::SdkV1_1 => "foxglove.sdk.v1.1",
            Subprotocol::SdkV1 => "foxglove.sdk.v1",
            Subprotocol::WebsocketV1 => "foxglove.websocket.v1",
        }
    }

    /// The newest one among a `Sec-WebSocket-Protocol` list (exact tokens).
    pub fn choose<'a>(offered: impl IntoIterator<Item = &'a str>) -> Option<Subprotocol> {
        let offered: Vec<&str> = offered.into_iter().map(str::trim).collect();
        Subprotocol::ALL
            .into_iter()
            .find(|p| offered.contains(&p.name()))
    }
}

/// A channel the server advertises (the MCAP log's topic, schema and encoding).
#[derive(Clone, Debug)]
pub struct Channel {
    pub id: u32,
    pub topic: &'static str,
    pub schema_name: &'static str,
    pub schema: String,
}

/// Limits of the server; each bounds what one client, or all, may cost.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// Connections open at once (handshaking or served); more are refused.
    pub max_clients: usize,
    /// Time a connection has to complete its WebSocket upgrade.
    pub handshake_timeout: Duration,
    /// Messages queued per client before the oldest are dropped.
    pub client_queue: usize,
    /// CPU time a client's thread may use, as a fraction of one core over
    /// [`CPU_WINDOW`]; beyond it the client is disconnected.
    pub client_cpu: f64,
}

/// Over how long a client's CPU use is measured.
pub const CPU_WINDOW: Duration = Duration::from_secs(2);
/// The largest upgrade request read (browsers send about 1 KiB).
const MAX_REQUEST: usize = 16 * 1024;
/// The largest message a client may send (subscriptions are small JSON).
const MAX_CLIENT_MESSAGE: usize = 64 * 1024;
/// How long a client thread sleeps when it has nothing to send (it then
/// reads what the client sent).
const CLIENT_TICK: Duration = Duration::from_millis(20);
/// Messages read from or written to a client per wake-up.
const BATCH: usize = 256;
/// Stack of a client thread (tungstenite and serde_json need little).
const CLIENT_STACK: usize = 256 * 1024;

/// Totals the status line shows.
#[derive(Debug, Default)]
pub struct Counters {
    pub refused: AtomicU64,
    pub handshake_failures: AtomicU64,
    pub accept_errors: AtomicU64,
    pub dropped: AtomicU64,
    /// Clients whose outbox overflowed at least once.
    pub overflowed_clients: AtomicU64,
    pub over_cpu: AtomicU64,
}

/// A message for the clients subscribed to its channel.
struct Data {
    channel: u32,
    log_time: u64,
    payload: Arc<[u8]>,
}

/// One client's queue and subscriptions, shared by the main thread (which
/// fills it) and the client's thread (which empties it).
struct Outbox {
    state: Mutex<OutboxState>,
    ready: Condvar,
}

#[derive(Default)]
struct OutboxState {
    queue: VecDeque<Arc<Data>>,
    /// channel id -> the client's subscription id
    subscriptions: HashMap<u32, u32>,
    dropped: u64,
    closed: bool,
}

impl Outbox {
    fn lock(&self) -> MutexGuard<'_, OutboxState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

struct Client {
    addr: SocketAddr,
    outbox: Arc<Outbox>,
}

/// State shared by the server's threads.
struct Shared {
    channels: Vec<Channel>,
    name: String,
    limits: Limits,
    stop: AtomicBool,
    /// Connections open (handshaking or served).
    open: AtomicUsize,
    clients: Mutex<Vec<Client>>,
    counters: Counters,
}

impl Shared {
    fn clients(&self) -> MutexGuard<'_, Vec<Client>> {
        self.clients.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The running server.
pub struct Server {
    shared: Arc<Shared>,
    port: u16,
    acceptor: Option<JoinHandle<()>>,
}

impl Server {
    pub fn start(
        bind: SocketAddr,
        name: String,
        channels: Vec<Channel>,
        limits: Limits,
    ) -> io::Result<Server> {
        let listener = TcpListener::bind(bind)?;
        let port = listener.local_addr()?.port();
        let shared = Arc::new(Shared {
            channels,
            name,
            limits,
            stop: AtomicBool::new(false),
            open: AtomicUsize::new(0),
            clients: Mutex::new(Vec::new()),
            counters: Counters::default(),
        });
        let s = shared.clone();
        let acceptor = std::thread::Builder::new()
            .name("uhp-view-accept".into())
            .spawn(move || Acceptor::new(listener, s).run())?;
        Ok(Server {
            shared,
            port,
            acceptor: Some(acceptor),
        })
    }

    pub fn port(&self) -> u16 {
        self.port
    }

    /// Connections open (handshaking or served).
    pub fn connections(&self) -> usize {
        self.shared.open.load(Ordering::Relaxed)
    }

    /// Clients past their handshake.
    pub fn clients(&self) -> usize {
        self.shared.clients().len()
    }

    pub fn counters(&self) -> &Counters {
        &self.shared.counters
    }

    /// Whether some client subscribed to the channel (else nothing is encoded).
    pub fn subscribed(&self, channel: u32) -> bool {
        self.shared
            .clients()
            .iter()
            .any(|c| c.outbox.lock().subscriptions.contains_key(&channel))
    }

    /// Queue a message for every client subscribed to its channel; a full
    /// queue drops its oldest message (said once per client).
    pub fn send(&self, channel: u32, log_time: u64, payload: &[u8]) {
        let mut data: Option<Arc<Data>> = None;
        let cap = self.shared.limits.client_queue;
        for c in self.shared.clients().iter() {
            let mut st = c.outbox.lock();
            if !st.subscriptions.contains_key(&channel) {
                continue;
            }
            let d = data.get_or_insert_with(|| {
                Arc::new(Data {
                    channel,
                    log_time,
                    payload: payload.into(),
                })
            });
            if st.queue.len() >= cap {
                st.queue.pop_front();
                if st.dropped == 0 {
                    self.shared
                        .counters
                        .overflowed_clients
                        .fetch_add(1, Ordering::Relaxed);
                    eprintln!(
                        "uhp-view: client {} reads slower than the stream: its queue of {cap} messages is full, \
                         the oldest are dropped (said once per client; counted in the status line)",
                        c.addr
                    );
                }
                st.dropped += 1;
                self.shared.counters.dropped.fetch_add(1, Ordering::Relaxed);
            }
            st.queue.push_back(d.clone());
            drop(st);
            c.outbox.ready.notify_one();
        }
    }

    /// Close every connection and wait for the server's threads.
    pub fn stop(mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for c in self.shared.clients().iter() {
            c.outbox.lock().closed = true;
            c.outbox.ready.notify_one();
        }
        if let Some(a) = self.acceptor.take() {
            let _ = a.join();
        }
    }
}

/// The listening socket's loop; it owns the client threads.
struct Acceptor {
    listener: TcpListener,
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
    /// Refusing (the limit is reached), said once per episode.
    refusing: bool,
    /// The last accept error, said once per kind.
    accept_error: Option<io::ErrorKind>,
    /// Connections open at the last look, and when memory was last trimmed.
    peak: usize,
    trimmed: Instant,
}

impl Acceptor {
    fn new(listener: TcpListener, shared: Arc<Shared>) -> Acceptor {
        Acceptor {
            listener,
            shared,
            threads: Vec::new(),
            refusing: false,
            accept_error: None,
            peak: 0,
            trimmed: Instant::now(),
        }
    }

    /// Once connections have closed, at most once a second: give what their
    /// threads freed back to the system (glibc keeps it in the threads'
    /// arenas otherwise, and a burst of connections would stay in the RSS).
    fn trim(&mut self) {
        let open = self.shared.open.load(Ordering::Relaxed);
        if open < self.peak && self.trimmed.elapsed() >= Duration::from_secs(1) {
            #[cfg(target_env = "gnu")]
            // SAFETY: no arguments beyond the padding to keep; glibc locks
            // its arenas itself.
            unsafe {
                libc::malloc_trim(0);
            }
            self.trimmed = Instant::now();
            self.peak = open;
        }
        self.peak = self.peak.max(open);
    }

    fn run(mut self) {
        let mut backoff = Duration::ZERO;
        while !self.shared.stop.load(Ordering::Relaxed) {
            self.threads.retain(|t| !t.is_finished());
            self.trim();
            if !readable(&self.listener, Duration::from_millis(100)) {
                continue;
            }
            match self.listener.accept() {
                Ok((stream, addr)) => {
                    backoff = Duration::ZERO;
                    if self.accept_error.take().is_some() {
                        eprintln!("uhp-view: accepting connections again");
                    }
                    self.admit(stream, addr);
                }
                Err(e) if transient(&e) => {}
                Err(e) => {
                    // EMFILE, ENFILE, ENOBUFS, ENOMEM: the connection waits
                    // in the kernel's backlog; try again later, never give
                    // up the listener.
                    self.shared
                        .counters
                        .accept_errors
                        .fetch_add(1, Ordering::Relaxed);
                    backoff =
                        (backoff * 2).clamp(Duration::from_millis(10), Duration::from_secs(1));
                    if self.accept_error != Some(e.kind()) {
                        eprintln!(
                            "uhp-view: cannot accept a connection ({e}); backing off up to 1 s and trying again \
                             (lower --max-clients or raise the open-file limit)"
                        );
                        self.accept_error = Some(e.kind());
                    }
                    std::thread::sleep(backoff);
                }
            }
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }

    /// Serve a new connection on its own thread, or refuse it at the limit.
    fn admit(&mut self, stream: TcpStream, addr: SocketAddr) {
        let max = self.shared.limits.max_clients;
        if self.shared.open.load(Ordering::Relaxed) >= max {
            self.refuse(stream, max);
            return;
        }
        if self.refusing {
            self.refusing = false;
            eprintln!("uhp-view: below the connection limit again; accepting clients");
        }
        let open = OpenGuard::new(self.shared.clone());
        let spawned = std::thread::Builder::new()
            .name("uhp-view-client".into())
            .stack_size(CLIENT_STACK)
            .spawn(move || serve(stream, addr, &open.0));
        match spawned {
            Ok(t) => self.threads.push(t),
            Err(e) => {
                // The closure, with the connection and its guard, is
                // dropped with the error.
                eprintln!("uhp-view: cannot start a thread for client {addr}: {e}");
            }
        }
    }

    /// A short HTTP answer that says why, then close. A refused flood costs
    /// at most one refusal per millisecond.
    fn refuse(&mut self, stream: TcpStream, max: usize) {
        self.shared.counters.refused.fetch_add(1, Ordering::Relaxed);
        if !self.refusing {
            self.refusing = true;
            eprintln!(
                "uhp-view: {max} connections are open (--max-clients {max}): refusing new ones with HTTP 503 \
                 until one closes (counted in the status line)"
            );
        }
        let body = format!(
            "uhp-view: {max} connections are already open (--max-clients); try again later\n"
        );
        let reply = format!(
            "HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain\r\nContent-Length: {}\r\n\
             Retry-After: 5\r\nConnection: close\r\n\r\n{body}",
            body.len()
        );
        let _ = stream.set_nonblocking(true);
        let _ = (&stream).write(reply.as_bytes());
        let _ = stream.shutdown(std::net::Shutdown::Both);
        drop(stream);
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Counts a connection open from its accept until its thread ends.
struct OpenGuard(Arc<Shared>);

impl OpenGuard {
    fn new(shared: Arc<Shared>) -> OpenGuard {
        shared.open.fetch_add(1, Ordering::Relaxed);
        OpenGuard(shared)
    }
}

impl Drop for OpenGuard {
    fn drop(&mut self) {
        self.0.open.fetch_sub(1, Ordering::Relaxed);
    }
}

fn transient(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::Interrupted
            | io::ErrorKind::WouldBlock
            | io::ErrorKind::ConnectionAborted
            | io::ErrorKind::ConnectionReset
    )
}

/// Whether the socket has something to read within `timeout` (poll(2)).
fn readable(socket: &impl AsRawFd, timeout: Duration) -> bool {
    let mut fd = libc::pollfd {
        fd: socket.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd, its count, a timeout in ms.
    let n = unsafe { libc::poll(&mut fd, 1, timeout.as_millis() as libc::c_int) };
    n > 0
}

/// CPU time of the calling thread.
fn thread_cpu() -> Duration {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid timespec to fill.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    Duration::new(t.tv_sec as u64, t.tv_nsec as u32)
}

/// A socket whose reads fail once the handshake deadline has passed or the
/// request has grown past [`MAX_REQUEST`]: a client that sends nothing, or
/// one byte at a time, is dropped on time.
struct Deadline {
    tcp: TcpStream,
    until: Option<(Instant, usize)>,
}

impl Read for Deadline {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let Some((until, left)) = self.until else {
            return self.tcp.read(buf);
        };
        let remaining = until.saturating_duration_since(Instant::now());
        if remaining.is_zero() {
            return Err(io::Error::new(io::ErrorKind::TimedOut, "handshake timeout"));
        }
        if left == 0 {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                "upgrade request too long",
            ));
        }
        self.tcp.set_read_timeout(Some(remaining))?;
        let n = buf.len().min(left);
        let got = self.tcp.read(&mut buf[..n]);
        if let Ok(k) = got {
            self.until = Some((until, left - k));
        }
        got
    }
}

impl Write for Deadline {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.tcp.write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.tcp.flush()
    }
}

/// Complete the WebSocket upgrade within the limits, choosing a subprotocol.
fn handshake(
    tcp: TcpStream,
    timeout: Duration,
) -> Result<(WebSocket<Deadline>, Subprotocol), String> {
    tcp.set_write_timeout(Some(timeout))
        .map_err(|e| e.to_string())?;
    let stream = Deadline {
        tcp,
        until: Some((Instant::now() + timeout, MAX_REQUEST)),
    };
    let mut chosen = None;
    let callback = |req: &Request, mut res: Response| {
        let offered = req
            .headers()
            .get_all("sec-websocket-protocol")
            .iter()
            .flat_map(|h| h.to_str().unwrap_or_default().split(','));
        let Some(p) = Subprotocol::choose(offered) else {
            let names: Vec<&str> = Subprotocol::ALL.iter().map(|p| p.name()).collect();
            return Err(Response::builder()
                .status(400)
                .body(Some(format!(
                    "uhp-view speaks the Foxglove WebSocket protocol: offer one of the subprotocols {}\n",
                    names.join(", ")
                )))
                .unwrap_or_default());
        };
        res.headers_mut().insert(
            "sec-websocket-protocol",
            tungstenite::http::HeaderValue::from_static(p.name()),
        );
        chosen = Some(p);
        Ok(res)
    };
    let config = WebSocketConfig::default()
        .read_buffer_size(4096)
        .write_buffer_size(16 * 1024)
        .max_write_buffer_size(4 << 20)
        .max_message_size(Some(MAX_CLIENT_MESSAGE))
        .max_frame_size(Some(MAX_CLIENT_MESSAGE));
    let mut ws = tungstenite::accept_hdr_with_config(stream, callback, Some(config)).map_err(
        |e| match e {
            tungstenite::HandshakeError::Failure(e) => e.to_string(),
            tungstenite::HandshakeError::Interrupted(_) => "handshake interrupted".into(),
        },
    )?;
    let p = chosen.ok_or("no subprotocol")?;
    let s = ws.get_mut();
    s.until = None;
    s.tcp.set_read_timeout(None).map_err(|e| e.to_string())?;
    s.tcp.set_write_timeout(None).map_err(|e| e.to_string())?;
    s.tcp.set_nonblocking(true).map_err(|e| e.to_string())?;
    Ok((ws, p))
}

/// The opening messages: serverInfo and the channels' advertisement.
fn opening(shared: &Shared, p: Subprotocol) -> [String; 2] {
    let info = serde_json::json!({
        "op": "serverInfo",
        "name": shared.name,
        "capabilities": [],
        "metadata": {},
    });
    let chans = &shared.channels;
    let advertise = if p == Subprotocol::SdkV1_1 {
        serde_json::json!({
            "op": "advertise",
            "schemas": chans.iter().map(|c| serde_json::json!({
                "id": c.id, "name": c.schema_name, "encoding": "ros2msg", "data": c.schema,
            })).collect::<Vec<_>>(),
            "channels": chans.iter().map(|c| serde_json::json!({
                "id": c.id, "topic": c.topic, "encoding": "cdr", "schemaId": c.id,
            })).collect::<Vec<_>>(),
        })
    } else {
        serde_json::json!({
            "op": "advertise",
            "channels": chans.iter().map(|c| serde_json::json!({
                "id": c.id, "topic": c.topic, "encoding": "cdr", "schemaName": c.schema_name,
                "schema": c.schema, "schemaEncoding": "ros2msg",
            })).collect::<Vec<_>>(),
        })
    };
    [info.to_string(), advertise.to_string()]
}

/// A client's request, as far as this server acts on it.
#[derive(Deserialize)]
#[serde(tag = "op", rename_all = "camelCase")]
enum ClientOp {
    Subscribe {
        subscriptions: Vec<Subscription>,
    },
    #[serde(rename_all = "camelCase")]
    Unsubscribe {
        subscription_ids: Vec<u32>,
    },
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct Subscription {
    id: u32,
    channel_id: u32,
}

fn status(level: u8, message: &str) -> Message {
    Message::text(
        serde_json::json!({"op": "status", "level": level, "message": message}).to_string(),
    )
}

/// Apply a client's text message to its subscriptions; what the server does
/// not act on gets a warning status back.
fn on_client_text(text: &str, st: &mut OutboxState, channels: &[Channel]) -> Option<Message> {
    match serde_json::from_str::<ClientOp>(text) {
        Ok(ClientOp::Subscribe { subscriptions }) => {
            let mut unknown = Vec::new();
            for s in subscriptions {
                if channels.iter().any(|c| c.id == s.channel_id) {
                    st.subscriptions.retain(|_, sub| *sub != s.id);
                    st.subscriptions.insert(s.channel_id, s.id);
                } else {
                    unknown.push(s.channel_id);
                }
            }
            (!unknown.is_empty())
                .then(|| status(1, &format!("no channel with id {unknown:?}")))
        }
        Ok(ClientOp::Unsubscribe { subscription_ids }) => {
            st.subscriptions
                .retain(|_, sub| !subscription_ids.contains(sub));
            // Messages already queued for them are not sent.
            let subs = st.subscriptions.clone();
            st.queue.retain(|d| subs.contains_key(&d.channel));
            None
        }
        Err(_) => Some(status(
            1,
            "uhp-view acts on subscribe and unsubscribe only (no publishing, parameters or services)",
        )),
    }
}

/// A connection from its upgrade to its end.
fn serve(tcp: TcpStream, addr: SocketAddr, shared: &Shared) {
    let (mut ws, p) = match handshake(tcp, shared.limits.handshake_timeout) {
        Ok(x) => x,
        Err(_) => {
            shared
                .counters
                .handshake_failures
                .fetch_add(1, Ordering::Relaxed);
            return;
        }
    };
    let outbox = Arc::new(Outbox {
        state: Mutex::new(OutboxState::default()),
        ready: Condvar::new(),
    });
    let mut open = true;
    for m in opening(shared, p) {
        open &= write(&mut ws, Message::text(m), &shared.counters).is_ok();
    }
    if !open || flushed(&mut ws).is_err() {
        return;
    }
    shared.clients().push(Client {
        addr,
        outbox: outbox.clone(),
    });
    let end = pump(&mut ws, &outbox, shared);
    shared
        .clients()
        .retain(|c| !Arc::ptr_eq(&c.outbox, &outbox));
    if let End::OverCpu(used) = end {
        shared.counters.over_cpu.fetch_add(1, Ordering::Relaxed);
        eprintln!(
            "uhp-view: client {addr} used {:.0} % of a core over {:?} (budget {:.0} %, --client-cpu): disconnected",
            used * 100.0,
            CPU_WINDOW,
            shared.limits.client_cpu * 100.0
        );
        let _ = ws.send(status(2, "disconnected: over its CPU budget"));
        let _ = ws.close(None);
        let _ = flushed(&mut ws);
    }
}

/// Queue a message on the connection. A full socket is not an error: the
/// frame stays in tungstenite's write buffer (bounded by its
/// `max_write_buffer_size`; past it the message is dropped and counted).
fn write(
    ws: &mut WebSocket<Deadline>,
    m: Message,
    counters: &Counters,
) -> Result<(), tungstenite::Error> {
    match ws.write(m) {
        Ok(()) => Ok(()),
        Err(tungstenite::Error::Io(e)) if e.kind() == io::ErrorKind::WouldBlock => Ok(()),
        Err(tungstenite::Error::WriteBufferFull(_)) => {
            counters.dropped.fetch_add(1, Ordering::Relaxed);
            Ok(())
        }
        Err(e) => Err(e),
    }
}

/// Flush what tungstenite holds; `Ok(false)` while the socket is full.
fn flushed(ws: &mut WebSocket<Deadline>) -> Result<bool, tungstenite::Error> {
    match ws.flush() {
        Ok(()) => Ok(true),
        Err(tungstenite::Error::Io(e)) if e.kind() == io::ErrorKind::WouldBlock => Ok(false),
        Err(e) => Err(e),
    }
}

enum End {
    Closed,
    OverCpu(f64),
}

/// A MessageData frame: opcode 1, subscription id, log time, payload.
fn message_data(sub: u32, d: &Data) -> Message {
    let mut b = Vec::with_capacity(13 + d.payload.len());
    b.push(0x01);
    b.extend_from_slice(&sub.to_le_bytes());
    b.extend_from_slice(&d.log_time.to_le_bytes());
    b.extend_from_slice(&d.payload);
    Message::binary(b)
}

/// The served client's loop: read its requests, write its queue, within
/// its CPU budget.
fn pump(ws: &mut WebSocket<Deadline>, outbox: &Outbox, shared: &Shared) -> End {
    let mut window = (Instant::now(), thread_cpu());
    loop {
        if shared.stop.load(Ordering::Relaxed) {
            let _ = ws.close(None);
            let _ = flushed(ws);
            return End::Closed;
        }
        // Requests.
        let mut replies = Vec::new();
        for _ in 0..BATCH {
            match ws.read() {
                Ok(Message::Text(t)) => {
                    let mut st = outbox.lock();
                    replies.extend(on_client_text(t.as_str(), &mut st, &shared.channels));
                }
                Ok(Message::Close(_)) => {
                    let _ = flushed(ws);
                    return End::Closed;
                }
                Ok(_) => {}
                Err(tungstenite::Error::Io(e)) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(_) => return End::Closed,
            }
        }
        // Data, once what was written before has left.
        let pending = match flushed(ws) {
            Ok(done) => !done,
            Err(_) => return End::Closed,
        };
        let batch: Vec<(u32, Arc<Data>)> = if pending {
            Vec::new()
        } else {
            let mut st = outbox.lock();
            let n = st.queue.len().min(BATCH);
            let picked: Vec<Arc<Data>> = st.queue.drain(..n).collect();
            picked
                .into_iter()
                .filter_map(|d| Some((*st.subscriptions.get(&d.channel)?, d)))
                .collect()
        };
        let wrote = !batch.is_empty() || !replies.is_empty();
        for m in replies {
            if write(ws, m, &shared.counters).is_err() {
                return End::Closed;
            }
        }
        for (sub, d) in batch {
            if write(ws, message_data(sub, &d), &shared.counters).is_err() {
                return End::Closed;
            }
        }
        if wrote && flushed(ws).is_err() {
            return End::Closed;
        }
        // The CPU budget.
        let now = Instant::now();
        if now - window.0 >= CPU_WINDOW {
            let cpu = thread_cpu();
            let used = (cpu - window.1).as_secs_f64() / (now - window.0).as_secs_f64();
            if used > shared.limits.client_cpu {
                return End::OverCpu(used);
            }
            window = (now, cpu);
        }
        // Wait for data (or the next look at the socket).
        let st = outbox.lock();
        if st.queue.is_empty() && !st.closed {
            drop(
                outbox
                    .ready
                    .wait_timeout(st, CLIENT_TICK)
                    .unwrap_or_else(|e| e.into_inner()),
            );
        } else if pending {
            drop(st);
            // The socket is full: wait for it to drain, not for more data.
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_newest_offered_subprotocol_is_chosen_by_exact_name() {
        assert_eq!(
            Subprotocol::choose(["foxglove.websocket.v1"]),
            Some(Subprotocol::WebsocketV1)
        );
        assert_eq!(
            Subprotocol::choose(["foxglove.websocket.v1", " foxglove.sdk.v1"]),
            Some(Subprotocol::SdkV1)
        );
        assert_eq!(
            Subprotocol::choose(["foxglove.sdk.v1", "foxglove.sdk.v1.1"]),
            Some(Subprotocol::SdkV1_1)
        );
        assert_eq!(
            Subprotocol::choose(["foxglove.sdk.v1.10", "foxglove.websocket"]),
            None
        );
    }

    #[test]
    fn subscriptions_follow_the_client_requests() {
        let channels = [Channel {
            id: 1,
            topic: "/t",
            schema_name: "s",
            schema: String::new(),
        }];
        let mut st = OutboxState::default();
        let sub =
            r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":1},{"id":8,"channelId":9}]}"#;
        assert!(
            on_client_text(sub, &mut st, &channels).is_some(),
            "channel 9 is unknown"
        );
        assert_eq!(st.subscriptions.get(&1), Some(&7));
        assert!(on_client_text(
            r#"{"op":"unsubscribe","subscriptionIds":[7]}"#,
            &mut st,
            &channels
        )
        .is_none());
        assert!(st.subscriptions.is_empty());
        assert!(
            on_client_text(r#"{"op":"advertise","channels":[]}"#, &mut st, &channels).is_some()
        );
        assert!(on_client_text("not json", &mut st, &channels).is_some());
    }
}

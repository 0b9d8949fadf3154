//! The server: one TCP port for the control protocol (`ws://ADDR/control`)
//! and the live view (`GET /`), and an optional UDP port for pose datagrams.
//!
//! Threads, none of them the control thread:
//!
//! 1. the **acceptor** gives each connection a thread that reads its
//!    request head (tungstenite's parser, [`view::http::peek_head`]):
//!    `/control` is upgraded to the protocol's WebSocket (at most
//!    [`MAX_CLIENTS`] at once; more are answered 503), anything else is
//!    answered by the run's live view on the same connection
//!    ([`view::View::answer`]: the page, its assets and its frame stream);
//! 2. one **client** thread per WebSocket reads its frames (waking at
//!    once on a frame, at least every 10 ms), answers them, and writes
//!    what is queued for it and its `state` messages at its rate. Its
//!    socket never blocks: a client that does not read fills its bounded
//!    buffers and loses messages (counted), never slows anything else;
//! 3. the **hub** thread reads the live engine's events (`done`, stale,
//!    a refused stream), passes them on, and releases control from a
//!    controlling client quiet for [`CONTROL_TIMEOUT`];
//! 4. with `--udp`, the **datagram** thread.
//!
//! The engine is reached only through the live engine's control channel
//! (its script thread makes the setpoints) and read through its
//! [`StatusCell`] (a seqlock that never makes the control thread wait).

pub use crate::control::ControlSpell;
use crate::control::Controller;
use crate::protocol::{self, error, event, pose_json, reply, Code, Request};
use crate::udp::{self, Refusal, Sequence};
use crossbeam::channel::{bounded, Receiver, RecvTimeoutError, Sender, TrySendError};
use engine::kinematics::why_unreachable;
use engine::live::{ControlMsg, LiveEvent, StreamProbe};
use engine::pose::AXES;
use engine::robot::RobotModel;
use engine::run::Labels;
use engine::script::budget::BudgetConfig;
use engine::script::check::check_program;
use engine::script::{Program, ScriptConfig};
use engine::status::StatusCell;
use rustix::event::{EventfdFlags, PollFd, PollFlags, Timespec};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::ErrorKind;
use std::net::{IpAddr, SocketAddr, TcpListener, TcpStream, ToSocketAddrs, UdpSocket};
use std::os::fd::{AsFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tungstenite::http::StatusCode;
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message, WebSocket};

/// The default `--listen` address.
pub const DEFAULT_LISTEN: &str = "127.0.0.1:8610";
/// WebSocket clients connected at once.
pub const MAX_CLIENTS: usize = 100;
/// Largest message the protocol takes (bytes): 1 MiB.
pub const MAX_MESSAGE: usize = 1 << 20;
/// Largest frame read at all (bytes): a bigger one (up to this) is read,
/// refused with `bad_message` and the connection kept; beyond it the
/// connection is closed after the error.
pub const MAX_FRAME_READ: usize = 128 << 20;
/// Messages a client may send per second.
pub const MAX_RATE: u32 = 1000;
/// A controlling client silent this long loses control.
pub const CONTROL_TIMEOUT: Duration = Duration::from_secs(1);
/// Messages queued for a client before newer ones are dropped.
const QUEUE: usize = 256;
/// Bytes a client's socket buffer may hold unsent before messages are dropped.
const OUT_BUFFER: usize = 1 << 20;
/// Shortest secret `--token-file` may hold.
pub const MIN_TOKEN: usize = 16;

/// Why `serve` cannot start.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("{flag} {addr}: not an address (write HOST:PORT, e.g. 127.0.0.1:8610)")]
    BadAddress { flag: &'static str, addr: String },
    #[error(
        "{flag} {addr}: {ip} is not a loopback address: other machines could drive the platform; \
         give --token-file FILE with a secret of at least 16 characters (clients send it in `hello`), \
         or listen on 127.0.0.1"
    )]
    NeedsToken {
        flag: &'static str,
        addr: String,
        ip: IpAddr,
    },
    #[error("--token-file {}: {why}", path.display())]
    Token { path: PathBuf, why: String },
    #[error("--udp-allow {addr}: not an IP address (write e.g. 192.168.1.20)")]
    BadAllow { addr: String },
    #[error("{flag} {addr}: the port is in use (another mpscript serve?): choose another, e.g. {flag} 127.0.0.1:8611")]
    InUse { flag: &'static str, addr: String },
    #[error("{flag} {addr}: cannot listen: {source}")]
    Io {
        flag: &'static str,
        addr: String,
        source: std::io::Error,
    },
}

/// Read `--token-file`: its first line, trimmed, at least [`MIN_TOKEN`] characters.
pub fn read_token(path: &Path) -> Result<String, ServeError> {
    let err = |why: String| ServeError::Token {
        path: path.to_path_buf(),
        why,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(format!("cannot read it: {e}")))?;
    let token = text.lines().next().unwrap_or("").trim().to_string();
    if token.chars().count() < MIN_TOKEN {
        return Err(err(format!(
            "the secret has {} characters, fewer than {MIN_TOKEN}: write a longer one on its first line",
            token.chars().count()
        )));
    }
    Ok(token)
}

/// What to serve on.
#[derive(Clone, Debug, Default)]
pub struct ServeOptions {
    /// `--listen HOST:PORT`.
    pub listen: String,
    /// `--udp HOST:PORT`.
    pub udp: Option<String>,
    /// `--udp-allow`: datagram senders allowed besides loopback.
    pub udp_allow: Vec<String>,
    /// The secret every client sends in `hello` (`--token-file`).
    pub token: Option<String>,
}

/// A bound, not yet serving, server: bind before anything moves.
pub struct Bound {
    listener: TcpListener,
    addr: SocketAddr,
    udp: Option<(UdpSocket, SocketAddr)>,
    udp_allow: Vec<IpAddr>,
    token: Option<String>,
}

fn resolve(flag: &'static str, addr: &str) -> Result<SocketAddr, ServeError> {
    let bad = || ServeError::BadAddress {
        flag,
        addr: addr.to_string(),
    };
    addr.to_socket_addrs()
        .map_err(|_| bad())?
        .next()
        .ok_or_else(bad)
}

fn listen_err(flag: &'static str, addr: &str, e: std::io::Error) -> ServeError {
    match e.kind() {
        ErrorKind::AddrInUse => ServeError::InUse {
            flag,
            addr: addr.to_string(),
        },
        _ => ServeError::Io {
            flag,
            addr: addr.to_string(),
            source: e,
        },
    }
}

impl Bound {
    /// Bind the ports. A non-loopback `listen` or `udp` needs a token.
    pub fn bind(opts: &ServeOptions) -> Result<Bound, ServeError> {
        let sa = resolve("--listen", &opts.listen)?;
        let mut checks = vec![("--listen", opts.listen.clone(), sa)];
        let udp_sa = match &opts.udp {
            Some(u) => {
                let a = resolve("--udp", u)?;
                checks.push(("--udp", u.clone(), a));
                Some(a)
            }
            None => None,
        };
        if opts.token.is_none() {
            if let Some((flag, addr, a)) = checks.iter().find(|c| !c.2.ip().is_loopback()) {
                return Err(ServeError::NeedsToken {
                    flag,
                    addr: addr.clone(),
                    ip: a.ip(),
                });
            }
        }
        let udp_allow = opts
            .udp_allow
            .iter()
            .map(|a| {
                a.parse::<IpAddr>()
                    .map_err(|_| ServeError::BadAllow { addr: a.clone() })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let listener =
            TcpListener::bind(sa).map_err(|e| listen_err("--listen", &opts.listen, e))?;
        let addr = listener
            .local_addr()
            .map_err(|e| listen_err("--listen", &opts.listen, e))?;
        let udp = match (udp_sa, &opts.udp) {
            (Some(a), Some(text)) => {
                let s = UdpSocket::bind(a).map_err(|e| listen_err("--udp", text, e))?;
                let at = s.local_addr().map_err(|e| listen_err("--udp", text, e))?;
                Some((s, at))
            }
            _ => None,
        };
        Ok(Bound {
            listener,
            addr,
            udp,
            udp_allow,
            token: opts.token.clone(),
        })
    }

    /// The address clients connect to (the port is known once bound).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The UDP address, with `--udp`.
    pub fn udp_addr(&self) -> Option<SocketAddr> {
        self.udp.as_ref().map(|u| u.1)
    }

    /// Start serving the live engine `engine`.
    pub fn serve(self, engine: EngineLink) -> ServeHandle {
        let traj_dir = tempfile::Builder::new()
            .prefix("mpscript-serve-")
            .tempdir()
            .ok();
        let shared = Arc::new(Shared {
            stale_ms: (engine.model.limits.stale * 1e3).round() as u64,
            link: engine,
            hub: Mutex::new(Hub::default()),
            connections: AtomicUsize::new(0),
            quit: AtomicBool::new(false),
            token: self.token,
            traj_dir,
            traj_n: AtomicU64::new(0),
            udp_allow: self.udp_allow,
        });
        let mut threads = Vec::new();
        let listener = self.listener;
        let _ = listener.set_nonblocking(true);
        let sh = shared.clone();
        threads.push(spawn("mpscript-serve", move || accept(sh, listener)));
        let sh = shared.clone();
        threads.push(spawn("mpscript-serve-hub", move || hub(sh)));
        let udp_addr = self.udp.as_ref().map(|u| u.1);
        if let Some((sock, _)) = self.udp {
            let sh = shared.clone();
            threads.push(spawn("mpscript-serve-udp", move || datagrams(sh, sock)));
        }
        ServeHandle {
            shared,
            threads,
            addr: self.addr,
            udp: udp_addr,
        }
    }
}

fn spawn(name: &str, f: impl FnOnce() + Send + 'static) -> JoinHandle<()> {
    std::thread::Builder::new()
        .name(name.into())
        .spawn(f)
        .expect("a server thread starts")
}

/// Writes a marker's text into the run log at the current tick.
pub type MarkFn = Box<dyn Fn(&str) + Send + Sync>;
/// Stops the engine smoothly.
pub type StopFn = Box<dyn Fn() + Send + Sync>;

/// What the server drives and reads: the live engine of a run.
pub struct EngineLink {
    pub model: RobotModel,
    /// The live engine's control channel ([`engine::live::producer`]);
    /// `None` when the engine plays a script of its own (`run --listen`).
    pub control: Option<Sender<ControlMsg>>,
    /// Who holds control: shared with the engine's other transports (the
    /// prompt of `repl --listen`). [`Controller::fixed`] serves read-only.
    pub controller: Controller,
    /// Called on a client's `stop` besides the stop sent to the live
    /// engine (`run --listen`: the run's own smooth stop).
    pub on_stop: Option<StopFn>,
    /// The live program's stop flag: raised before a `Stop` is sent.
    pub stop_flag: Arc<AtomicBool>,
    /// The live engine's events.
    pub events: Receiver<LiveEvent>,
    pub status: Arc<StatusCell>,
    pub labels: Labels,
    /// The motor-current budget the dry run checks requests against.
    pub budget: Option<BudgetConfig>,
    /// The run's live view, which answers every request but `/control`.
    pub view: Option<view::View>,
    /// Writes a marker into the run log at the current tick.
    pub mark: Option<MarkFn>,
    /// Stamps each streamed pose's arrival (`mpscript bench remote`).
    pub probe: Option<Arc<StreamProbe>>,
}

/// A client seen, for the summary.
#[derive(Clone, Debug, PartialEq)]
pub struct ClientSeen {
    pub id: u64,
    pub name: String,
    pub addr: SocketAddr,
    /// Engine time of its connection (s).
    pub at: f64,
}

/// Datagram counters.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UdpCounts {
    pub taken: u64,
    pub malformed: u64,
    pub foreign: u64,
    pub out_of_order: u64,
    /// Dropped while a WebSocket client held control.
    pub controlled: u64,
    /// Dropped while the platform was stopped, or beyond a limit.
    pub refused: u64,
}

/// What `serve` saw: printed at the end.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ServeSummary {
    pub clients: Vec<ClientSeen>,
    pub control: Vec<ControlSpell>,
    /// Streams that went quiet for the stale time.
    pub stale: u64,
    /// Messages refused (bad, unauthorised, over the rate, beyond a limit).
    pub refused: u64,
    /// Messages a client did not read in time, dropped.
    pub dropped: u64,
    /// Connections turned away: more than [`MAX_CLIENTS`].
    pub turned_away: u64,
    /// Markers: engine time (s), the client's name and the text.
    pub markers: Vec<(f64, String, String)>,
    pub udp: UdpCounts,
}

impl std::fmt::Display for ServeSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "serve summary")?;
        writeln!(
            f,
            "  clients     {} seen{}",
            self.clients.len(),
            if self.turned_away > 0 {
                format!(
                    ", {} turned away (over {MAX_CLIENTS} at once)",
                    self.turned_away
                )
            } else {
                String::new()
            }
        )?;
        for c in &self.clients {
            writeln!(f, "    {:<20} from {} at t = {:.3} s", c.name, c.addr, c.at)?;
        }
        if self.control.is_empty() {
            writeln!(f, "  control     nobody took control")?;
        }
        for s in &self.control {
            let to = s.to.map_or("the end".to_string(), |t| format!("{t:.3} s"));
            writeln!(
                f,
                "  control     {} from t = {:.3} s to {to} ({})",
                s.name, s.from, s.ended
            )?;
        }
        writeln!(f, "  stale       {} streams went quiet", self.stale)?;
        writeln!(
            f,
            "  refused     {} messages; {} not read in time and dropped",
            self.refused, self.dropped
        )?;
        let u = &self.udp;
        if *u != UdpCounts::default() {
            writeln!(
                f,
                "  udp         {} taken, {} malformed, {} from a foreign address, {} repeated or reordered, {} while a client held control, {} refused",
                u.taken, u.malformed, u.foreign, u.out_of_order, u.controlled, u.refused
            )?;
        }
        writeln!(f, "  markers     {}", self.markers.len())?;
        for (t, who, text) in &self.markers {
            writeln!(f, "    t = {t:.3} s  {who}: {text}")?;
        }
        Ok(())
    }
}

/// A running server.
pub struct ServeHandle {
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
    addr: SocketAddr,
    udp: Option<SocketAddr>,
}

impl ServeHandle {
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The UDP address, with `--udp`.
    pub fn udp_addr(&self) -> Option<SocketAddr> {
        self.udp
    }

    /// What was seen so far.
    pub fn summary(&self) -> ServeSummary {
        let mut s = self.shared.hub().summary.clone();
        s.control = self.shared.link.controller.spells_until(None);
        s
    }

    /// Close every connection and stop serving; what was seen.
    pub fn shutdown(self) -> ServeSummary {
        self.shared.quit.store(true, Ordering::SeqCst);
        for t in self.threads {
            let _ = t.join();
        }
        let deadline = Instant::now() + Duration::from_secs(2);
        while self.shared.connections.load(Ordering::SeqCst) > 0 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
        let t = self.shared.now();
        let mut s = self.shared.hub().summary.clone();
        s.control = self.shared.link.controller.spells_until(Some(t));
        s
    }
}

struct Client {
    name: String,
    tx: Sender<String>,
    /// Rung after each message queued on `tx`.
    bell: Arc<Doorbell>,
    last_msg: Instant,
}

/// A connection's doorbell (an eventfd): the hub rings it when it queues a
/// message for the client, so that the connection's poll wakes at once, not
/// at its next 10 ms timeout (an event to a client that sends nothing, such
/// as `stale` after its last pose, went out up to 10 ms late).
struct Doorbell(OwnedFd);

impl Doorbell {
    fn new() -> std::io::Result<Self> {
        Ok(Doorbell(rustix::event::eventfd(
            0,
            EventfdFlags::NONBLOCK | EventfdFlags::CLOEXEC,
        )?))
    }

    fn ring(&self) {
        let _ = rustix::io::write(&self.0, &1u64.to_ne_bytes());
    }

    /// Reset it after a wake-up (nonblocking: nothing to read is fine).
    fn clear(&self) {
        let mut count = [0u8; 8];
        let _ = rustix::io::read(&self.0, &mut count);
    }
}

#[derive(Default)]
struct Hub {
    clients: BTreeMap<u64, Client>,
    stopped: bool,
    /// The client waiting for a request's `done`, and the request's id.
    job: Option<(u64, Option<Value>)>,
    summary: ServeSummary,
}

impl Hub {
    fn send_to(&mut self, id: u64, text: String) {
        if let Some(c) = self.clients.get(&id) {
            match c.tx.try_send(text) {
                Ok(()) => c.bell.ring(),
                Err(TrySendError::Full(_)) => self.summary.dropped += 1,
                Err(TrySendError::Disconnected(_)) => {}
            }
        }
    }

    fn broadcast(&mut self, text: &str) {
        let mut dropped = 0;
        for c in self.clients.values() {
            match c.tx.try_send(text.to_string()) {
                Ok(()) => c.bell.ring(),
                Err(TrySendError::Full(_)) => dropped += 1,
                Err(TrySendError::Disconnected(_)) => {}
            }
        }
        self.summary.dropped += dropped;
    }
}

struct Shared {
    link: EngineLink,
    stale_ms: u64,
    hub: Mutex<Hub>,
    connections: AtomicUsize,
    quit: AtomicBool,
    token: Option<String>,
    traj_dir: Option<tempfile::TempDir>,
    traj_n: AtomicU64,
    udp_allow: Vec<IpAddr>,
}

impl Shared {
    fn hub(&self) -> MutexGuard<'_, Hub> {
        self.hub.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Engine time (s).
    fn now(&self) -> f64 {
        self.link.status.read().t
    }

    fn send(&self, msg: ControlMsg) {
        if let Some(c) = &self.link.control {
            let _ = c.send(msg);
        }
    }
}

fn accept(shared: Arc<Shared>, listener: TcpListener) {
    while !shared.quit.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((stream, peer)) => {
                let _ = stream.set_nonblocking(false);
                let sh = shared.clone();
                let _ = std::thread::Builder::new()
                    .name("mpscript-serve-conn".into())
                    .spawn(move || connection(sh, stream, peer));
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(5))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

fn connection(shared: Arc<Shared>, mut stream: TcpStream, peer: SocketAddr) {
    let head = match view::http::peek_head(&stream) {
        Ok(head) => head,
        Err(bad) => {
            if let Some((status, text)) = bad.answer() {
                view::http::answer(stream, status, text);
            }
            return;
        }
    };
    if head.path() == "/control" {
        let n = shared.connections.fetch_add(1, Ordering::SeqCst);
        if n >= MAX_CLIENTS {
            shared.connections.fetch_sub(1, Ordering::SeqCst);
            shared.hub().summary.turned_away += 1;
            head.consume(&mut stream);
            view::http::answer(
                stream,
                StatusCode::SERVICE_UNAVAILABLE,
                &format!("{MAX_CLIENTS} clients are connected, the most this server takes: try again when one has left\n"),
            );
            return;
        }
        client(&shared, stream, peer);
        shared.connections.fetch_sub(1, Ordering::SeqCst);
    } else if let Some(view) = &shared.link.view {
        view.answer(stream, &head);
    } else {
        head.consume(&mut stream);
        view::http::answer(
            stream,
            StatusCode::NOT_FOUND,
            "the control protocol is at ws://HOST:PORT/control\n",
        );
    }
}

/// What a client's message leads to.
#[derive(PartialEq)]
enum Flow {
    Go,
    Close,
}

struct Conn {
    id: u64,
    name: String,
    authorised: bool,
    /// `state` period, with `subscribe`.
    period: Option<Duration>,
    next_state: Instant,
    window: Instant,
    in_window: u32,
    warned: Option<Instant>,
    /// The newest stream message past the rate limit.
    pending: Option<Request>,
}

fn write_text(ws: &mut WebSocket<TcpStream>, text: String, shared: &Shared) -> bool {
    match ws.write(Message::text(text)) {
        Ok(()) => true,
        Err(tungstenite::Error::WriteBufferFull(_)) => {
            shared.hub().summary.dropped += 1;
            true
        }
        Err(tungstenite::Error::Io(e))
            if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) =>
        {
            true
        }
        Err(_) => false,
    }
}

fn client(shared: &Arc<Shared>, stream: TcpStream, peer: SocketAddr) {
    let _ = stream.set_nodelay(true);
    let _ = stream.set_read_timeout(Some(Duration::from_secs(2)));
    let cfg = WebSocketConfig::default()
        .read_buffer_size(16 * 1024)
        .write_buffer_size(0)
        .max_write_buffer_size(OUT_BUFFER)
        .max_message_size(Some(MAX_FRAME_READ))
        .max_frame_size(Some(MAX_FRAME_READ));
    let Ok(mut ws) = tungstenite::accept_with_config(stream, Some(cfg)) else {
        return;
    };
    let Ok(bell) = Doorbell::new().map(Arc::new) else {
        return;
    };
    let id = shared.link.controller.register();
    let (tx, rx) = bounded::<String>(QUEUE);
    let now = Instant::now();
    let mut conn = Conn {
        id,
        name: format!("client-{id}"),
        authorised: shared.token.is_none(),
        period: None,
        next_state: now,
        window: now,
        in_window: 0,
        warned: None,
        pending: None,
    };
    {
        let t = shared.now();
        let mut hub = shared.hub();
        hub.clients.insert(
            id,
            Client {
                name: conn.name.clone(),
                tx,
                bell: bell.clone(),
                last_msg: now,
            },
        );
        hub.summary.clients.push(ClientSeen {
            id,
            name: conn.name.clone(),
            addr: peer,
            at: t,
        });
    }
    let _ = ws.get_mut().set_nonblocking(true);
    'serve: loop {
        if shared.quit.load(Ordering::SeqCst) {
            let _ = ws.close(None);
            let _ = ws.flush();
            break;
        }
        // Wait for a frame, a message queued for the client, or until the
        // next state is due (10 ms at most).
        let wait = match conn.period {
            Some(_) => conn
                .next_state
                .saturating_duration_since(Instant::now())
                .min(Duration::from_millis(10)),
            None => Duration::from_millis(10),
        };
        if !wait.is_zero() {
            let fd = ws.get_ref().as_fd();
            let mut fds = [
                PollFd::from_borrowed_fd(fd, PollFlags::IN),
                PollFd::new(&bell.0, PollFlags::IN),
            ];
            let timeout = Timespec {
                tv_sec: 0,
                tv_nsec: wait.as_nanos() as _,
            };
            let _ = rustix::event::poll(&mut fds, Some(&timeout));
        }
        bell.clear();
        // Every frame that has arrived.
        loop {
            let flow = match ws.read() {
                Ok(Message::Text(t)) => conn.message(shared, &mut ws, t.as_str()),
                Ok(Message::Binary(_)) => {
                    conn.refuse(
                        shared,
                        &mut ws,
                        Code::BadMessage,
                        "a binary frame: send JSON text frames (binary poses go to the --udp port)",
                        &None,
                    );
                    Flow::Go
                }
                Ok(Message::Close(_)) => Flow::Close,
                Ok(_) => Flow::Go,
                Err(tungstenite::Error::Io(e))
                    if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) =>
                {
                    break;
                }
                Err(tungstenite::Error::Capacity(_)) => {
                    conn.refuse(
                        shared,
                        &mut ws,
                        Code::BadMessage,
                        &format!(
                            "a frame over {} MiB: a message may have 1 MiB; the connection is closed",
                            MAX_FRAME_READ >> 20
                        ),
                        &None,
                    );
                    Flow::Close
                }
                Err(tungstenite::Error::Utf8(_)) => {
                    conn.refuse(
                        shared,
                        &mut ws,
                        Code::BadMessage,
                        "a text frame that is not UTF-8",
                        &None,
                    );
                    Flow::Go
                }
                Err(_) => Flow::Close,
            };
            if flow == Flow::Close {
                let _ = ws.flush();
                break 'serve;
            }
        }
        // The newest pose past the rate limit, once the burst is read.
        if let Some(r) = conn.pending.take() {
            if conn.dispatch(shared, &mut ws, r, &None) == Flow::Close {
                break;
            }
        }
        let mut alive = true;
        while let Ok(text) = rx.try_recv() {
            alive &= write_text(&mut ws, text, shared);
        }
        if let Some(period) = conn.period {
            let now = Instant::now();
            if now >= conn.next_state {
                alive &= write_text(&mut ws, state(shared), shared);
                conn.next_state += period;
                if conn.next_state < now {
                    conn.next_state = now + period;
                }
            }
        }
        match ws.flush() {
            Ok(()) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(_) => alive = false,
        }
        if !alive {
            break;
        }
    }
    let t = shared.now();
    let mut hub = shared.hub();
    hub.clients.remove(&id);
    // The platform holds: the stream goes stale by itself.
    shared.link.controller.release(id, t, "disconnected");
    if hub.job.as_ref().is_some_and(|j| j.0 == id) {
        hub.job = None;
    }
}

/// A `state` message from the status cell.
fn state(shared: &Shared) -> String {
    let s = shared.link.status.read();
    let segment = if s.label == 0 {
        Value::Null
    } else {
        shared
            .link
            .labels
            .lock()
            .map(|l| json!(l.name(s.label as u32)))
            .unwrap_or(Value::Null)
    };
    let hub = shared.hub();
    reply(
        "state",
        &None,
        json!({
            "t": s.t,
            "phase": s.phase.name(),
            "pose": pose_json(&s.estimate),
            "target": pose_json(&s.target),
            "joints": s.q.to_vec(),
            "currents": s.current.to_vec(),
            "segment": segment,
            "controller": shared.link.controller.holder_name(),
            "stale": hub.summary.stale,
        }),
    )
}

/// The per-axis pose limits (mm, deg) as `welcome` gives them.
fn limits_json(model: &RobotModel) -> Value {
    let l = &model.limits;
    let lo = engine::units::coords_from_si(l.workspace_min);
    let hi = engine::units::coords_from_si(l.workspace_max);
    let mut m = serde_json::Map::new();
    for i in 0..6 {
        m.insert(AXES[i].into(), json!([lo[i], hi[i]]));
    }
    Value::Object(m)
}

impl Conn {
    fn refuse(
        &mut self,
        shared: &Shared,
        ws: &mut WebSocket<TcpStream>,
        code: Code,
        message: &str,
        id: &Option<Value>,
    ) {
        shared.hub().summary.refused += 1;
        write_text(ws, error(code, message, id, None), shared);
    }

    fn message(&mut self, shared: &Arc<Shared>, ws: &mut WebSocket<TcpStream>, text: &str) -> Flow {
        let now = Instant::now();
        if let Some(c) = shared.hub().clients.get_mut(&self.id) {
            c.last_msg = now;
        }
        if text.len() > MAX_MESSAGE {
            self.refuse(
                shared,
                ws,
                Code::BadMessage,
                &format!(
                    "a message of {} bytes, over the 1 MiB a message may have: send trajectories of fewer rows (or several)",
                    text.len()
                ),
                &None,
            );
            return Flow::Go;
        }
        if now.duration_since(self.window) >= Duration::from_secs(1) {
            self.window = now;
            self.in_window = 0;
        }
        self.in_window += 1;
        let (id, parsed) = protocol::parse(text);
        if self.in_window > MAX_RATE {
            match parsed {
                Ok(r) if r.is_stream() => self.pending = Some(r),
                _ => shared.hub().summary.refused += 1,
            }
            if self
                .warned
                .is_none_or(|w| now.duration_since(w) >= Duration::from_secs(1))
            {
                self.warned = Some(now);
                write_text(
                    ws,
                    error(
                        Code::BadMessage,
                        &format!("more than {MAX_RATE} messages a second: the newest pose wins, other messages are dropped until the next second; send poses at 1 kHz at most"),
                        &None,
                        None,
                    ),
                    shared,
                );
            }
            return Flow::Go;
        }
        let r = match parsed {
            Ok(r) => r,
            Err(e) => {
                if !self.authorised {
                    self.refuse(
                        shared,
                        ws,
                        Code::Auth,
                        "this server needs a token: send {\"op\":\"hello\",\"client\":NAME,\"version\":1,\"token\":SECRET} first",
                        &id,
                    );
                    return Flow::Close;
                }
                self.refuse(shared, ws, Code::BadMessage, &e.0, &id);
                return Flow::Go;
            }
        };
        self.dispatch(shared, ws, r, &id)
    }

    fn dispatch(
        &mut self,
        shared: &Arc<Shared>,
        ws: &mut WebSocket<TcpStream>,
        r: Request,
        id: &Option<Value>,
    ) -> Flow {
        if !self.authorised {
            let good = match (&r, &shared.token) {
                (Request::Hello { token: Some(t), .. }, Some(want)) => t == want,
                _ => false,
            };
            if !good {
                let why = if matches!(r, Request::Hello { token: Some(_), .. }) {
                    "wrong token: the connection is closed"
                } else {
                    "this server needs a token: send {\"op\":\"hello\",\"client\":NAME,\"version\":1,\"token\":SECRET} first"
                };
                self.refuse(shared, ws, Code::Auth, why, id);
                return Flow::Close;
            }
            self.authorised = true;
        }
        match r {
            Request::Hello {
                client, version, ..
            } => {
                if let Some(v) = version.filter(|v| *v != protocol::VERSION) {
                    self.refuse(
                        shared,
                        ws,
                        Code::BadMessage,
                        &format!(
                            "hello: version {v} is not spoken here: this server speaks version {}",
                            protocol::VERSION
                        ),
                        id,
                    );
                    return Flow::Go;
                }
                let name: String = client.chars().take(64).collect();
                self.name = name.clone();
                let phase = shared.link.status.read().phase.name();
                let mut hub = shared.hub();
                if let Some(c) = hub.clients.get_mut(&self.id) {
                    c.name = name.clone();
                }
                if let Some(c) = hub.summary.clients.iter_mut().find(|c| c.id == self.id) {
                    c.name = name;
                }
                drop(hub);
                shared.link.controller.rename(self.id, &self.name);
                let controller = shared.link.controller.holder_name();
                let text = reply(
                    "welcome",
                    id,
                    json!({
                        "version": protocol::VERSION,
                        "robot": shared.link.model.name,
                        "phase": phase,
                        "controller": controller,
                        "stale_ms": shared.stale_ms,
                        "limits": limits_json(&shared.link.model),
                    }),
                );
                write_text(ws, text, shared);
            }
            Request::Acquire => {
                let t = shared.now();
                if let Err(busy) = shared.link.controller.take(self.id, &self.name, t) {
                    let why = if busy.fixed {
                        format!(
                            "{} has control: this engine plays its own script and serves read-only (subscribe, marker, stop); drive the platform through `mpscript serve` or `mpscript repl --listen`",
                            busy.holder
                        )
                    } else if shared
                        .link
                        .controller
                        .holder()
                        .is_some_and(|h| shared.hub().clients.contains_key(&h.id))
                    {
                        format!("{} has control: wait until it releases it (it loses it after 1 s of silence)", busy.holder)
                    } else {
                        format!("{} has control: wait until it releases it", busy.holder)
                    };
                    self.refuse(shared, ws, Code::Busy, &why, id);
                    return Flow::Go;
                }
                write_text(ws, reply("acquired", id, json!({})), shared);
            }
            Request::Release => {
                if !self.in_control(shared, ws, id) {
                    return Flow::Go;
                }
                let t = shared.now();
                shared.link.controller.release(self.id, t, "released");
                write_text(ws, reply("released", id, json!({})), shared);
            }
            Request::Pose { pose, t } => {
                if !self.may_move(shared, ws, id) {
                    return Flow::Go;
                }
                if let Some(why) = why_unreachable(&shared.link.model, &pose) {
                    self.refuse(
                        shared,
                        ws,
                        Code::Limit,
                        &format!("pose refused, the platform holds the last good target: {why}"),
                        id,
                    );
                    return Flow::Go;
                }
                if let Some(p) = &shared.link.probe {
                    p.arrived();
                }
                shared.send(ControlMsg::Pose { t, pose });
            }
            Request::Twist { vel } => {
                if !self.may_move(shared, ws, id) {
                    return Flow::Go;
                }
                let l = &shared.link.model.limits;
                if let Some(i) = (0..6).find(|&i| vel[i].abs() > l.jog_velocity[i]) {
                    let unit = if i < 3 { "mm/s" } else { "deg/s" };
                    let c = engine::units::coords_from_si(l.jog_velocity);
                    self.refuse(
                        shared,
                        ws,
                        Code::Limit,
                        &format!(
                            "twist refused: {} at {:.1} {unit} is beyond the jog speed {:.1} {unit} (`[limits] jog_velocity`)",
                            AXES[i],
                            engine::units::coords_from_si(vel)[i],
                            c[i]
                        ),
                        id,
                    );
                    return Flow::Go;
                }
                shared.send(ControlMsg::Twist(vel));
            }
            Request::Trajectory { rows } => {
                if !self.may_move(shared, ws, id) {
                    return Flow::Go;
                }
                let n = shared.traj_n.fetch_add(1, Ordering::SeqCst);
                let Some(dir) = shared.traj_dir.as_ref().map(|d| d.path().to_path_buf()) else {
                    self.refuse(
                        shared,
                        ws,
                        Code::BadMessage,
                        "no folder for trajectories: the server could not make a temporary folder",
                        id,
                    );
                    return Flow::Go;
                };
                let file = format!("trajectory-{n}.csv");
                let mut csv = String::from("t,x_mm,y_mm,z_mm,roll_deg,pitch_deg,yaw_deg\n");
                for r in &rows {
                    let cells: Vec<String> = r.iter().map(|v| format!("{v}")).collect();
                    csv.push_str(&cells.join(","));
                    csv.push('\n');
                }
                if let Err(e) = std::fs::write(dir.join(&file), csv) {
                    self.refuse(
                        shared,
                        ws,
                        Code::BadMessage,
                        &format!("cannot keep the trajectory: {e}"),
                        id,
                    );
                    return Flow::Go;
                }
                let source = format!("play(trajectory(\"{file}\"));\n");
                return self.play(
                    shared,
                    ws,
                    id,
                    source,
                    format!("trajectory-{n}.rhai"),
                    Some(dir),
                );
            }
            Request::Script { source, name } => {
                if !self.may_move(shared, ws, id) {
                    return Flow::Go;
                }
                let name = name
                    .filter(|n| !n.is_empty())
                    .unwrap_or_else(|| "remote.rhai".into());
                return self.play(shared, ws, id, source, name, None);
            }
            Request::Stop => {
                shared.link.stop_flag.store(true, Ordering::SeqCst);
                shared.send(ControlMsg::Stop);
                if let Some(stop) = &shared.link.on_stop {
                    stop();
                }
                let mut hub = shared.hub();
                hub.stopped = true;
                hub.job = None;
                hub.broadcast(&event(
                    "stopped",
                    &format!(
                        "stopped by {}: motion needs `recover` from the controlling client",
                        self.name
                    ),
                ));
            }
            Request::Recover => {
                if !self.in_control(shared, ws, id) {
                    return Flow::Go;
                }
                shared.hub().stopped = false;
                write_text(ws, reply("recovered", id, json!({})), shared);
            }
            Request::Subscribe { rate } => {
                let period = Duration::from_secs_f64(1.0 / rate);
                self.period = Some(period);
                self.next_state = Instant::now();
            }
            Request::Unsubscribe => self.period = None,
            Request::Marker { text } => {
                let text: String = text.chars().take(1000).collect();
                if let Some(mark) = &shared.link.mark {
                    mark(&text);
                }
                let t = shared.now();
                let mut hub = shared.hub();
                hub.summary
                    .markers
                    .push((t, self.name.clone(), text.clone()));
                let mut msg: Value =
                    serde_json::from_str(&event("marker", &text)).unwrap_or(Value::Null);
                msg["t"] = json!(t);
                msg["client"] = json!(self.name);
                hub.broadcast(&msg.to_string());
            }
            Request::Ping => {
                write_text(ws, reply("pong", id, json!({})), shared);
            }
        }
        Flow::Go
    }

    fn in_control(
        &mut self,
        shared: &Shared,
        ws: &mut WebSocket<TcpStream>,
        id: &Option<Value>,
    ) -> bool {
        let control = &shared.link.controller;
        if control.holds(self.id) {
            return true;
        }
        let why = match control.holder_name() {
            Some(n) => format!("{n} has control: `acquire` it when it is released"),
            None => "nobody has control: send {\"op\":\"acquire\"} first".to_string(),
        };
        self.refuse(shared, ws, Code::NotInControl, &why, id);
        false
    }

    fn may_move(
        &mut self,
        shared: &Shared,
        ws: &mut WebSocket<TcpStream>,
        id: &Option<Value>,
    ) -> bool {
        if !self.in_control(shared, ws, id) {
            return false;
        }
        if shared.hub().stopped {
            self.refuse(
                shared,
                ws,
                Code::Stopped,
                "the platform is stopped: send {\"op\":\"recover\"} to move again",
                id,
            );
            return false;
        }
        true
    }

    /// Dry-run `source` whole, then play it: `accepted`, or `error`.
    fn play(
        &mut self,
        shared: &Arc<Shared>,
        ws: &mut WebSocket<TcpStream>,
        id: &Option<Value>,
        source: String,
        name: String,
        dir: Option<PathBuf>,
    ) -> Flow {
        let model = &shared.link.model;
        let cfg = ScriptConfig::for_script_dir(dir.clone()).for_robot(model);
        let checked = match Program::compile(&name, &source, cfg) {
            Ok(mut p) => check_program(&mut p, model, shared.link.budget, false),
            Err(e) => Err(e),
        };
        // The client waited for the check: its silence starts now.
        if let Some(c) = shared.hub().clients.get_mut(&self.id) {
            c.last_msg = Instant::now();
        }
        let report = match checked {
            Ok(r) => r,
            Err(e) => {
                self.refuse(shared, ws, Code::BadMessage, &e.to_string(), id);
                return Flow::Go;
            }
        };
        if let Some(v) = &report.violation {
            shared.hub().summary.refused += 1;
            let at = if v.origin.is_empty() {
                String::new()
            } else {
                format!(" ({})", v.origin)
            };
            let text = error(
                Code::Limit,
                &format!("at t = {:.3} s{at}: {}; nothing moved", v.t, v.message),
                id,
                Some(v.t),
            );
            write_text(ws, text, shared);
            return Flow::Go;
        }
        if report.duration <= 0.0 {
            self.refuse(
                shared,
                ws,
                Code::BadMessage,
                "it plays no motion: nothing would move",
                id,
            );
            return Flow::Go;
        }
        shared.hub().job = Some((self.id, id.clone()));
        shared.link.stop_flag.store(false, Ordering::SeqCst);
        shared.send(ControlMsg::Replace { source, name, dir });
        write_text(
            ws,
            reply("accepted", id, json!({"duration": report.duration})),
            shared,
        );
        Flow::Go
    }
}

fn hub(shared: Arc<Shared>) {
    while !shared.quit.load(Ordering::SeqCst) {
        match shared.link.events.recv_timeout(Duration::from_millis(10)) {
            Ok(ev) => on_event(&shared, ev),
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => std::thread::sleep(Duration::from_millis(10)),
        }
        let t = shared.now();
        let mut hub = shared.hub();
        // A client waiting for its trajectory or script to play is not silent.
        let playing = hub.job.as_ref().map(|j| j.0);
        // Only a client's silence counts: the prompt (or another transport
        // sharing the controller) releases control itself.
        let holder = shared.link.controller.holder();
        if let Some(c) = holder.filter(|c| Some(c.id) != playing) {
            let silent = hub
                .clients
                .get(&c.id)
                .is_some_and(|cl| cl.last_msg.elapsed() > CONTROL_TIMEOUT);
            if silent {
                let name = c.name;
                shared.link.controller.release(c.id, t, "silent");
                hub.broadcast(&event(
                    "control_lost",
                    &format!("{name} was silent for 1 s: control is released, the platform holds"),
                ));
            }
        }
    }
}

fn on_event(shared: &Shared, ev: LiveEvent) {
    let mut hub = shared.hub();
    match ev {
        LiveEvent::Done { .. } => {
            if let Some((c, id)) = hub.job.take() {
                // Its silence is counted from the end of its motion.
                if let Some(cl) = hub.clients.get_mut(&c) {
                    cl.last_msg = Instant::now();
                }
                hub.send_to(c, reply("done", &id, json!({})));
            }
        }
        LiveEvent::Error(why) => {
            if let Some((c, id)) = hub.job.take() {
                hub.summary.refused += 1;
                hub.send_to(c, error(Code::Limit, &why, &id, None));
            }
        }
        LiveEvent::Stale => {
            hub.summary.stale += 1;
            hub.broadcast(&event(
                "stale",
                &format!(
                    "no pose for {} ms: the platform braked to a hold",
                    shared.stale_ms
                ),
            ));
        }
        LiveEvent::StreamRefused(why) => {
            hub.summary.refused += 1;
            if let Some(c) = shared.link.controller.holder() {
                hub.send_to(
                    c.id,
                    error(
                        Code::Limit,
                        &format!("{why}; the platform holds"),
                        &None,
                        None,
                    ),
                );
            }
        }
        LiveEvent::Ended => {
            hub.broadcast(&event(
                "fault",
                "the engine stopped (an emergency stop or a fault): nothing moves any more",
            ));
        }
        LiveEvent::Value(_)
        | LiveEvent::Warning(_)
        | LiveEvent::Stopped { .. }
        | LiveEvent::Replaced { .. } => {}
    }
}

/// Whether a datagram from `ip` is allowed.
fn allowed(shared: &Shared, ip: IpAddr) -> bool {
    ip.is_loopback() || shared.udp_allow.contains(&ip)
}

fn datagrams(shared: Arc<Shared>, sock: UdpSocket) {
    let _ = sock.set_read_timeout(Some(Duration::from_millis(20)));
    let mut buf = [0u8; 2048];
    let mut seq = Sequence::default();
    let mut last = Instant::now();
    let stale = Duration::from_secs_f64(shared.link.model.limits.stale);
    while !shared.quit.load(Ordering::SeqCst) {
        let (n, from) = match sock.recv_from(&mut buf) {
            Ok(r) => r,
            Err(_) => continue,
        };
        let verdict = (|| {
            if !allowed(&shared, from.ip()) {
                return Err(Refusal::Foreign);
            }
            let d = udp::decode(&buf[..n])?;
            {
                let hub = shared.hub();
                if shared.link.controller.is_held() {
                    return Err(Refusal::Controlled);
                }
                if hub.stopped {
                    return Err(Refusal::Stopped);
                }
            }
            // After a quiet time a sender may start its numbers again.
            if last.elapsed() > stale {
                seq.reset();
            }
            if !seq.take(d.seq) {
                return Err(Refusal::OutOfOrder);
            }
            last = Instant::now();
            if why_unreachable(&shared.link.model, &d.pose).is_some() {
                return Err(Refusal::Limit);
            }
            Ok(d)
        })();
        let mut hub = shared.hub();
        let u = &mut hub.summary.udp;
        match verdict {
            Ok(d) => {
                u.taken += 1;
                drop(hub);
                shared.send(ControlMsg::Pose {
                    t: Some(d.t),
                    pose: d.pose,
                });
            }
            Err(Refusal::Malformed | Refusal::NotFinite) => u.malformed += 1,
            Err(Refusal::Foreign) => u.foreign += 1,
            Err(Refusal::OutOfOrder) => u.out_of_order += 1,
            Err(Refusal::Controlled) => u.controlled += 1,
            Err(Refusal::Stopped | Refusal::Limit) => u.refused += 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether `bell` is readable, polled without waiting.
    fn rung(bell: &Doorbell) -> bool {
        let mut fds = [PollFd::new(&bell.0, PollFlags::IN)];
        let now = Timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        rustix::event::poll(&mut fds, Some(&now)).unwrap() == 1
    }

    #[test]
    fn a_queued_message_rings_the_connections_doorbell_until_it_wakes() {
        let bell = Arc::new(Doorbell::new().unwrap());
        let (tx, rx) = bounded::<String>(2);
        let mut hub = Hub::default();
        hub.clients.insert(
            7,
            Client {
                name: "a".into(),
                tx,
                bell: bell.clone(),
                last_msg: Instant::now(),
            },
        );
        assert!(!rung(&bell), "nothing queued yet");
        hub.send_to(7, "one".into());
        hub.broadcast("two");
        assert!(rung(&bell));
        bell.clear();
        assert!(!rung(&bell), "one wake-up for both");
        assert_eq!(rx.try_iter().collect::<Vec<_>>(), ["one", "two"]);
        // A full queue drops the message, counted.
        hub.broadcast("three");
        hub.broadcast("four");
        hub.broadcast("five");
        assert_eq!(hub.summary.dropped, 1);
        bell.clear();
        let _ = rx.try_recv();
        hub.broadcast("six");
        assert!(rung(&bell), "room again: rung");
    }
}

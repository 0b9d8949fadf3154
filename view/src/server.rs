//! The read-only HTTP and WebSocket server of the live view.
//!
//! Threads, none of them the control thread:
//!
//! 1. the **snapshot** thread ([`View::start`]) reads the [`StatusCell`]
//!    (a seqlock: it never makes the control thread wait) every 20 ms
//!    (50 Hz), builds one JSON frame and offers it to every page's queue
//!    with `try_send`;
//! 2. the **acceptor** of a [`ViewServer`] takes connections and gives each
//!    a short-lived thread that reads one request head (2 s, 8 KiB at
//!    most) and answers it ([`View::answer`]): the page, an asset, or the
//!    WebSocket of `GET /stream` (tungstenite's handshake); anything else
//!    is a 404 (or 405 for another method, 400 for what is not HTTP) and
//!    the connection is closed. `mpscript serve` has no acceptor of its
//!    own for the view: its server passes every request but `/control` to
//!    [`View::answer`];
//! 3. one **page** thread per WebSocket writes its queue to the socket (a
//!    write that takes over 1 s drops the page) and reads what the page
//!    sends: a close or a ping is honoured, anything else closes the
//!    connection (1008, policy violation: the view takes no input).
//!
//! A page whose queue (50 frames, 1 s) is full has stalled: it is dropped. At
//! most [`MAX_PAGES`] pages watch at once; more are answered 503.

use crate::http::{self, Head};
use crossbeam::channel::{bounded, Receiver, RecvTimeoutError, Sender, TrySendError};
use engine::robot::RobotModel;
use engine::run::Labels;
use engine::status::StatusCell;
use engine::view::assets::{ORBIT_JS, PAGE, THREE_JS, THREE_LICENSE, VIEW_JS};
use engine::view::{scene, Frame};
use std::io::ErrorKind;
use std::net::{IpAddr, SocketAddr, TcpListener, TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::http::StatusCode;
use tungstenite::protocol::frame::coding::CloseCode;
use tungstenite::protocol::{CloseFrame, WebSocketConfig};
use tungstenite::{Message, Utf8Bytes, WebSocket};

/// The default address: loopback only.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8600";
/// Pages that may watch at once.
pub const MAX_PAGES: usize = 16;
/// Connections being answered at once (requests not yet answered).
const MAX_REQUESTS: usize = 32;
/// Snapshot period: 50 Hz.
pub const PERIOD: Duration = Duration::from_millis(20);
/// Frames queued per page before it counts as stalled: 1 s at 50 Hz (a
/// browser busy drawing in software may not read for a few hundred ms).
const QUEUE: usize = 50;
/// Largest message a page may send (bytes): control frames are 125 at most.
const MAX_INCOMING: usize = 1024;

/// Why the view cannot start.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    #[error("--view {addr}: not an address (write HOST:PORT, e.g. 127.0.0.1:8600)")]
    BadAddress { addr: String },
    #[error(
        "--view {addr}: {ip} is not a loopback address; the view would be visible from \
         the network: add --view-remote to allow it, or use 127.0.0.1"
    )]
    NotLocal { addr: String, ip: IpAddr },
    #[error(
        "--view {addr}: the port is in use (another mpscript view?): choose another \
         port, e.g. --view 127.0.0.1:8601"
    )]
    InUse { addr: String },
    #[error("--view {addr}: cannot listen: {source}")]
    Io {
        addr: String,
        source: std::io::Error,
    },
}

/// A bound, not yet serving, view: bind before anything moves.
pub struct ViewServer {
    listener: TcpListener,
    addr: SocketAddr,
}

impl ViewServer {
    /// Listen on `addr` (`HOST:PORT`). A non-loopback address is refused
    /// unless `allow_remote`.
    pub fn bind(addr: &str, allow_remote: bool) -> Result<ViewServer, ViewError> {
        let bad = || ViewError::BadAddress {
            addr: addr.to_string(),
        };
        let sa = addr
            .to_socket_addrs()
            .map_err(|_| bad())?
            .next()
            .ok_or_else(bad)?;
        if !sa.ip().is_loopback() && !allow_remote {
            return Err(ViewError::NotLocal {
                addr: addr.to_string(),
                ip: sa.ip(),
            });
        }
        let listener = TcpListener::bind(sa).map_err(|e| match e.kind() {
            ErrorKind::AddrInUse => ViewError::InUse {
                addr: addr.to_string(),
            },
            _ => ViewError::Io {
                addr: addr.to_string(),
                source: e,
            },
        })?;
        let addr = listener.local_addr().map_err(|e| ViewError::Io {
            addr: addr.to_string(),
            source: e,
        })?;
        Ok(ViewServer { listener, addr })
    }

    /// The address it listens on (the port is known once bound, also for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Start serving the status of a run (its cell and label table).
    pub fn serve(self, model: &RobotModel, status: Arc<StatusCell>, labels: Labels) -> ViewHandle {
        let mut handle = View::start(model, status, labels);
        let listener = self.listener;
        let _ = listener.set_nonblocking(true);
        let view = handle.view();
        let acceptor = std::thread::Builder::new()
            .name("view-accept".into())
            .spawn(move || accept_loop(listener, view))
            .expect("spawn the view's acceptor");
        handle.threads.push(acceptor);
        handle.addr = Some(self.addr);
        handle
    }
}

/// The view of one run: its pages and its frames. Cheap to clone: a server
/// hands it the connections that ask for the view ([`View::answer`]).
#[derive(Clone)]
pub struct View {
    shared: Arc<Shared>,
}

impl View {
    /// Start taking snapshots of a run for the pages that will watch it;
    /// the returned handle stops them when dropped.
    pub fn start(model: &RobotModel, status: Arc<StatusCell>, labels: Labels) -> ViewHandle {
        let shared = Arc::new(Shared {
            scene: format!("{{\"scene\":{}}}", scene(model)).into(),
            pages: Mutex::new(Vec::new()),
            requests: AtomicUsize::new(0),
            quit: AtomicBool::new(false),
            dropped: AtomicUsize::new(0),
        });
        let snapshot = {
            let shared = shared.clone();
            let model = model.clone();
            std::thread::Builder::new()
                .name("view-snapshot".into())
                .spawn(move || snapshot_loop(&model, &status, &labels, &shared))
                .expect("spawn the view's snapshot thread")
        };
        ViewHandle {
            shared,
            addr: None,
            threads: vec![snapshot],
        }
    }

    /// Answer one request whose head has been read ([`http::peek_head`],
    /// still in the socket): the page, an asset, the frame stream (the
    /// connection then stays a WebSocket until the page leaves) or a 404.
    /// Blocks for as long as the connection lasts: call it on the
    /// connection's own thread.
    pub fn answer(&self, mut stream: TcpStream, head: &Head) {
        // Assets are up to 0.7 MB: a slow reader gets 10 s (its own thread).
        let _ = stream.set_write_timeout(Some(Duration::from_secs(10)));
        let asset: Option<(&str, &[u8])> = match head.path() {
            "/" | "/index.html" => Some(("text/html; charset=utf-8", PAGE)),
            "/view.js" => Some(("text/javascript", VIEW_JS)),
            "/three.module.min.js" => Some(("text/javascript", THREE_JS)),
            "/OrbitControls.js" => Some(("text/javascript", ORBIT_JS)),
            "/LICENSE-three.txt" => Some(("text/plain; charset=utf-8", THREE_LICENSE)),
            _ => None,
        };
        if let Some((ty, body)) = asset {
            head.consume(&mut stream);
            let _ = http::respond(&mut stream, StatusCode::OK, ty, body);
            return http::close(stream);
        }
        if head.path() != "/stream" {
            head.consume(&mut stream);
            return http::answer(stream, StatusCode::NOT_FOUND, "not found\n");
        }
        if !head.is_upgrade() {
            head.consume(&mut stream);
            return http::answer(
                stream,
                StatusCode::BAD_REQUEST,
                "/stream is the view's frame stream: open it as a WebSocket (ws://HOST:PORT/stream)\n",
            );
        }
        self.stream(stream);
    }

    /// The WebSocket handshake of `/stream` (tungstenite reads the request
    /// head), then the page's frames until it leaves.
    fn stream(&self, stream: TcpStream) {
        let shared = &self.shared;
        let _ = stream.set_read_timeout(Some(Duration::from_secs(2)));
        let (tx, rx) = bounded(QUEUE);
        // The page takes its place in the handshake, or is told there is none.
        let admit = |_: &Request, response: Response| -> Result<Response, ErrorResponse> {
            let mut pages = shared.pages();
            if pages.len() >= MAX_PAGES {
                return Err(http::refusal(
                    StatusCode::SERVICE_UNAVAILABLE,
                    &format!("{MAX_PAGES} pages are watching already: close one and reload\n"),
                ));
            }
            pages.push(tx);
            Ok(response)
        };
        let config = WebSocketConfig::default()
            .max_message_size(Some(MAX_INCOMING))
            .max_frame_size(Some(MAX_INCOMING));
        let Ok(mut ws) = tungstenite::accept_hdr_with_config(stream, admit, Some(config)) else {
            // Refused (503, written by the handshake) or not a handshake.
            return;
        };
        if ws.send(Message::Text(shared.scene.clone())).is_err() {
            return;
        }
        stream_page(ws, rx, shared);
    }
}

/// A serving view; dropping it stops the server.
pub struct ViewHandle {
    shared: Arc<Shared>,
    /// Its own port, when it has one ([`ViewServer::serve`]).
    addr: Option<SocketAddr>,
    threads: Vec<JoinHandle<()>>,
}

impl ViewHandle {
    /// Its own port's address; `None` for a view served by another server
    /// ([`View::start`]).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.addr
    }

    /// The view, for a server to hand connections to.
    pub fn view(&self) -> View {
        View {
            shared: self.shared.clone(),
        }
    }

    /// Pages watching now.
    pub fn pages(&self) -> usize {
        self.shared.pages().len()
    }

    /// Pages dropped so far because they stalled or broke the protocol.
    pub fn dropped(&self) -> usize {
        self.shared.dropped.load(Ordering::Relaxed)
    }
}

impl Drop for ViewHandle {
    fn drop(&mut self) {
        self.shared.quit.store(true, Ordering::SeqCst);
        self.shared.pages().clear();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

struct Shared {
    /// The first message of every stream.
    scene: Utf8Bytes,
    pages: Mutex<Vec<Sender<Utf8Bytes>>>,
    requests: AtomicUsize,
    quit: AtomicBool,
    dropped: AtomicUsize,
}

impl Shared {
    fn pages(&self) -> MutexGuard<'_, Vec<Sender<Utf8Bytes>>> {
        self.pages.lock().unwrap_or_else(|e| e.into_inner())
    }
}

fn accept_loop(listener: TcpListener, view: View) {
    let shared = view.shared.clone();
    while !shared.quit.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                if shared.requests.fetch_add(1, Ordering::SeqCst) >= MAX_REQUESTS {
                    shared.requests.fetch_sub(1, Ordering::SeqCst);
                    drop(stream);
                    continue;
                }
                let view = view.clone();
                let spawned =
                    std::thread::Builder::new()
                        .name("view-page".into())
                        .spawn(move || {
                            let _ = stream.set_nonblocking(false);
                            let head = http::peek_head(&stream);
                            // Answered: a page's stream no longer counts as a request.
                            let answered = || {
                                view.shared.requests.fetch_sub(1, Ordering::SeqCst);
                            };
                            match head {
                                Ok(head) if head.path() == "/stream" && head.is_upgrade() => {
                                    answered();
                                    view.answer(stream, &head);
                                }
                                Ok(head) => {
                                    view.answer(stream, &head);
                                    answered();
                                }
                                Err(bad) => {
                                    if let Some((status, text)) = bad.answer() {
                                        http::answer(stream, status, text);
                                    }
                                    answered();
                                }
                            }
                        });
                if spawned.is_err() {
                    // no thread for it: the connection closed with the stream
                    shared.requests.fetch_sub(1, Ordering::SeqCst);
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(10))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(10)),
        }
    }
}

fn is_timeout(e: &tungstenite::Error) -> bool {
    matches!(e, tungstenite::Error::Io(e)
        if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut))
}

/// Close with `code` and let the close frame go out.
fn close(ws: &mut WebSocket<TcpStream>, code: CloseCode, reason: &'static str) {
    let _ = ws.close(Some(CloseFrame {
        code,
        reason: reason.into(),
    }));
    let _ = ws.flush();
}

/// Write queued frames to one page and read what it sends, until it
/// closes, breaks the protocol or stalls.
fn stream_page(mut ws: WebSocket<TcpStream>, rx: Receiver<Utf8Bytes>, shared: &Shared) {
    let _ = ws
        .get_ref()
        .set_read_timeout(Some(Duration::from_millis(1)));
    let _ = ws.get_ref().set_write_timeout(Some(Duration::from_secs(1)));
    let _ = ws.get_ref().set_nodelay(true);
    loop {
        if shared.quit.load(Ordering::Relaxed) {
            return close(&mut ws, CloseCode::Away, "the run has ended");
        }
        match rx.recv_timeout(Duration::from_millis(10)) {
            Ok(frame) => {
                // Everything queued goes now: a backlog would be latency.
                let mut sent = ws.write(Message::Text(frame));
                while let Ok(more) = rx.try_recv() {
                    sent = sent.and_then(|()| ws.write(Message::Text(more)));
                }
                // A write that could not finish within its 1 s: stalled.
                if sent.and_then(|()| ws.flush()).is_err() {
                    return;
                }
            }
            // The view stopped, or the snapshot thread dropped this page (stalled).
            Err(RecvTimeoutError::Disconnected) => {
                if shared.quit.load(Ordering::Relaxed) {
                    close(&mut ws, CloseCode::Away, "the run has ended");
                }
                return;
            }
            Err(RecvTimeoutError::Timeout) => {}
        }
        // Everything the page has sent (a read waits 1 ms at most).
        loop {
            match ws.read() {
                // tungstenite queues the pong; the next flush sends it.
                Ok(Message::Ping(_) | Message::Pong(_) | Message::Frame(_)) => {}
                Ok(Message::Close(_)) => {
                    // The close is answered by tungstenite; see it out.
                    while ws.flush().is_ok() && ws.read().is_ok() {}
                    return;
                }
                Ok(Message::Text(_) | Message::Binary(_))
                | Err(tungstenite::Error::Capacity(_)) => {
                    shared.dropped.fetch_add(1, Ordering::Relaxed);
                    return close(&mut ws, CloseCode::Policy, "the view takes no messages");
                }
                Err(e) if is_timeout(&e) => break,
                Err(_) => return,
            }
        }
        match ws.flush() {
            Ok(()) => {}
            Err(e) if is_timeout(&e) => {}
            Err(_) => return,
        }
    }
}

fn snapshot_loop(model: &RobotModel, status: &StatusCell, labels: &Labels, shared: &Shared) {
    let mut names: Vec<String> = Vec::new();
    let mut next = Instant::now();
    while !shared.quit.load(Ordering::Relaxed) {
        next += PERIOD;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
        if shared.pages().is_empty() {
            continue;
        }
        let s = status.read();
        let id = s.label as usize;
        if id >= names.len() {
            if let Ok(t) = labels.lock() {
                names = t.names().to_vec();
            }
        }
        let wall = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs_f64() * 1000.0)
            .unwrap_or(0.0);
        let f = Frame {
            t: s.t,
            tick: s.tick,
            state: s.phase.name(),
            segment: names.get(id).cloned().unwrap_or_default(),
            q: s.q,
            current: s.current,
            estimate: s.estimate,
            target: s.target,
        };
        let text: Utf8Bytes = f.json(model, Some(wall)).into();
        shared.pages().retain(|tx| match tx.try_send(text.clone()) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => {
                shared.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
            Err(TrySendError::Disconnected(_)) => false,
        });
    }
}

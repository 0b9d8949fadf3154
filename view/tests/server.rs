//! The view's server over real TCP connections: the handshake and frames
//! through tungstenite's own client, HTTP answers to bad requests, the
//! bound on pages, and the close when the view stops.

use engine::robot::RobotModel;
use engine::run::intern_label;
use engine::status::{Status, StatusCell};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tungstenite::protocol::frame::coding::CloseCode;
use tungstenite::{Message, WebSocket};
use view::{ViewHandle, ViewServer, MAX_PAGES};

/// A view on its own loopback port, over a cell that says t = 1.25 s in
/// the segment "wave".
fn view() -> (ViewHandle, SocketAddr) {
    let model = RobotModel::default_model();
    let status = Arc::new(StatusCell::default());
    let labels = engine::run::Labels::default();
    let label = intern_label(&labels, "wave");
    status.write(&Status {
        tick: 1250,
        t: 1.25,
        label,
        ..Status::default()
    });
    let server = ViewServer::bind("127.0.0.1:0", false).unwrap();
    let addr = server.local_addr();
    let handle = server.serve(&model, status, labels);
    assert_eq!(handle.local_addr(), Some(addr));
    (handle, addr)
}

fn connect(addr: SocketAddr) -> Result<WebSocket<TcpStream>, tungstenite::Error> {
    let s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    match tungstenite::client(format!("ws://{addr}/stream"), s) {
        Ok((ws, response)) => {
            assert_eq!(response.status(), 101);
            Ok(ws)
        }
        Err(tungstenite::HandshakeError::Failure(e)) => Err(e),
        Err(tungstenite::HandshakeError::Interrupted(_)) => panic!("a blocking handshake"),
    }
}

fn next_text(ws: &mut WebSocket<TcpStream>) -> String {
    loop {
        match ws.read().expect("a message") {
            Message::Text(t) => return t.to_string(),
            Message::Close(c) => panic!("closed: {c:?}"),
            _ => {}
        }
    }
}

/// The close frame the server sends next (data frames before it skipped).
fn close_code(ws: &mut WebSocket<TcpStream>) -> Option<CloseCode> {
    loop {
        match ws.read() {
            Ok(Message::Close(c)) => return c.map(|c| c.code),
            Ok(_) => {}
            Err(e) => panic!("no close frame: {e}"),
        }
    }
}

/// `request` as it is; the whole answer, up to the end of the connection.
fn http(addr: SocketAddr, request: &[u8]) -> Vec<u8> {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    s.write_all(request).unwrap();
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    out
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn a_page_gets_the_scene_then_frames_and_may_ping_but_not_talk() {
    let (handle, addr) = view();
    let mut ws = connect(addr).unwrap();
    let scene = next_text(&mut ws);
    assert!(scene.starts_with("{\"scene\":{\"body\":"), "{scene}");
    // Frames at 50 Hz, each the cell's snapshot.
    let start = Instant::now();
    for _ in 0..10 {
        let f = next_text(&mut ws);
        assert!(f.starts_with("{\"t\":1.250,\"tick\":1250,"), "{f}");
        assert!(f.contains("\"seg\":\"wave\""), "{f}");
    }
    // 10 frames at 20 ms: 0.2 s; 2 s leaves room for a loaded machine.
    assert!(start.elapsed() < Duration::from_secs(2));
    assert_eq!(handle.pages(), 1);
    // A ping is answered with its payload.
    ws.send(Message::Ping(b"are you there".to_vec().into()))
        .unwrap();
    let pong = loop {
        match ws.read().unwrap() {
            Message::Pong(p) => break p,
            Message::Text(_) => {}
            other => panic!("{other:?}"),
        }
    };
    assert_eq!(&pong[..], b"are you there");
    // A page that talks is closed: policy violation (1008).
    ws.send(Message::text("{\"cmd\":\"stop\"}")).unwrap();
    assert_eq!(close_code(&mut ws), Some(CloseCode::Policy));
    assert_eq!(handle.dropped(), 1);
}

#[test]
fn bad_requests_get_an_http_error_and_the_assets_their_bytes() {
    let (_handle, addr) = view();
    let answer = text(&http(addr, b"\x16\x03\x01garbage\r\n\r\n"));
    assert!(
        answer.starts_with("HTTP/1.1 400 Bad Request\r\n"),
        "{answer}"
    );
    let answer = text(&http(addr, b"POST /stream HTTP/1.1\r\nHost: x\r\n\r\n"));
    assert!(
        answer.starts_with("HTTP/1.1 405 Method Not Allowed\r\n"),
        "{answer}"
    );
    let answer = text(&http(
        addr,
        b"GET /../Cargo.toml HTTP/1.1\r\nHost: x\r\n\r\n",
    ));
    assert!(answer.starts_with("HTTP/1.1 404 Not Found\r\n"), "{answer}");
    // The stream without the upgrade: told how to open it.
    let answer = text(&http(addr, b"GET /stream HTTP/1.1\r\nHost: x\r\n\r\n"));
    assert!(
        answer.starts_with("HTTP/1.1 400 Bad Request\r\n"),
        "{answer}"
    );
    assert!(answer.contains("open it as a WebSocket"), "{answer}");
    // A head over 8 KiB (20 headers of 500 bytes).
    let mut long = b"GET / HTTP/1.1\r\n".to_vec();
    while long.len() < 10_000 {
        long.extend_from_slice(format!("X-Filler: {}\r\n", "a".repeat(500)).as_bytes());
    }
    let answer = text(&http(addr, &long));
    assert!(answer.starts_with("HTTP/1.1 431 "), "{answer}");
    // The assets: their bytes, with their length.
    for (path, body) in [
        ("/", engine::view::assets::PAGE),
        ("/view.js", engine::view::assets::VIEW_JS),
        ("/three.module.min.js", engine::view::assets::THREE_JS),
    ] {
        let out = http(
            addr,
            format!("GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").as_bytes(),
        );
        let end = out.windows(4).position(|w| w == b"\r\n\r\n").unwrap() + 4;
        let head = text(&out[..end]).to_ascii_lowercase();
        assert!(head.starts_with("http/1.1 200 ok\r\n"), "{path}: {head}");
        assert!(
            head.contains(&format!("content-length: {}\r\n", body.len())),
            "{path}: {head}"
        );
        assert!(&out[end..] == body, "{path}: other bytes");
    }
}

#[test]
fn more_pages_than_the_bound_are_told_so_and_a_left_place_is_taken() {
    let (handle, addr) = view();
    let mut pages: Vec<_> = (0..MAX_PAGES).map(|_| connect(addr).unwrap()).collect();
    match connect(addr) {
        Err(tungstenite::Error::Http(response)) => {
            assert_eq!(response.status(), 503);
            let body = text(response.body().as_deref().unwrap_or_default());
            assert!(
                body.contains(&format!("{MAX_PAGES} pages are watching already")),
                "{body}"
            );
        }
        Err(e) => panic!("refused without a 503: {e}"),
        Ok(_) => panic!("page {} let in", MAX_PAGES + 1),
    }
    // The pages in are served.
    for ws in pages.iter_mut().take(3) {
        assert!(next_text(ws).starts_with("{\"scene\":"));
        assert!(next_text(ws).starts_with("{\"t\":"));
    }
    // One leaves: its place is free within a few snapshots.
    let mut gone = pages.pop().unwrap();
    gone.close(None).unwrap();
    while gone.read().is_ok() {}
    let start = Instant::now();
    let again = loop {
        match connect(addr) {
            Ok(ws) => break ws,
            Err(tungstenite::Error::Http(r)) if start.elapsed() < Duration::from_secs(5) => {
                assert_eq!(r.status(), 503);
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => panic!("the place left is not free after 5 s: {e}"),
        }
    };
    assert_eq!(handle.pages(), MAX_PAGES);
    drop(again);
}

#[test]
fn a_view_that_stops_closes_its_pages_going_away() {
    let (handle, addr) = view();
    let mut ws = connect(addr).unwrap();
    assert!(next_text(&mut ws).starts_with("{\"scene\":"));
    drop(handle);
    assert_eq!(close_code(&mut ws), Some(CloseCode::Away));
}

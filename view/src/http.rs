//! The HTTP side of a connection: its request head read by tungstenite's
//! parser (`httparse` underneath) without consuming it, so that a
//! WebSocket upgrade can be handed to tungstenite's handshake whole, and
//! short answers written with the `http` crate's types.
//!
//! Shared by the view's own server and `mpscript serve`'s (one port for
//! the remote-control protocol and the view).

use std::io::{ErrorKind, Read, Write};
use std::net::{Shutdown, TcpStream};
use std::time::{Duration, Instant};
use tungstenite::error::ProtocolError;
use tungstenite::handshake::machine::TryParse;
use tungstenite::handshake::server::{create_response, write_response, ErrorResponse, Request};
use tungstenite::http::{header, Response, StatusCode};

/// Longest request head read (bytes): a longer one is refused.
pub const MAX_HEAD: usize = 8 * 1024;
/// Time a client has to send its whole request head.
pub const HEAD_TIMEOUT: Duration = Duration::from_secs(2);

/// A request head, parsed and still unread in the socket.
#[derive(Debug)]
pub struct Head {
    request: Request,
    /// Bytes of the head in the socket.
    len: usize,
}

impl Head {
    /// The path without its query (`/stream?x=1` → `/stream`).
    pub fn path(&self) -> &str {
        self.request.uri().path()
    }

    /// Whether it asks for a WebSocket (RFC 6455 §4.2.1: the upgrade
    /// headers, version 13 and a key), as tungstenite's handshake checks it.
    pub fn is_upgrade(&self) -> bool {
        create_response(&self.request).is_ok()
    }

    /// Read the head out of the socket (before answering it over HTTP:
    /// a socket closed with unread bytes resets the connection, and the
    /// client may lose the answer).
    pub fn consume(&self, stream: &mut TcpStream) {
        let mut rest = self.len;
        let mut buf = [0u8; 1024];
        while rest > 0 {
            match stream.read(&mut buf[..rest.min(1024)]) {
                Ok(0) | Err(_) => return,
                Ok(n) => rest -= n,
            }
        }
    }
}

/// Why a request head was not read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum BadHead {
    #[error("the connection closed before a whole request")]
    Closed,
    #[error("no whole request within {} s", HEAD_TIMEOUT.as_secs())]
    Slow,
    #[error("a request head over {MAX_HEAD} bytes")]
    TooLong,
    #[error("not GET")]
    NotGet,
    #[error("not an HTTP request")]
    Malformed,
}

impl BadHead {
    /// The answer it gets, if any (a closed connection gets none).
    pub fn answer(self) -> Option<(StatusCode, &'static str)> {
        match self {
            BadHead::Closed => None,
            BadHead::Slow => Some((StatusCode::REQUEST_TIMEOUT, "the request took too long\n")),
            BadHead::TooLong => Some((
                StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE,
                "the request head is over 8 KiB\n",
            )),
            BadHead::NotGet => Some((
                StatusCode::METHOD_NOT_ALLOWED,
                "only GET is answered here\n",
            )),
            BadHead::Malformed => Some((StatusCode::BAD_REQUEST, "not an HTTP/1.1 request\n")),
        }
    }
}

/// Read the request head of `stream` without consuming it: within
/// [`HEAD_TIMEOUT`] and [`MAX_HEAD`] bytes.
pub fn peek_head(stream: &TcpStream) -> Result<Head, BadHead> {
    let deadline = Instant::now() + HEAD_TIMEOUT;
    let _ = stream.set_read_timeout(Some(Duration::from_millis(50)));
    let mut buf = vec![0u8; MAX_HEAD];
    let mut seen = 0;
    loop {
        match stream.peek(&mut buf) {
            Ok(0) => return Err(BadHead::Closed),
            Ok(n) if n > seen => {
                seen = n;
                match Request::try_parse(&buf[..n]) {
                    Ok(Some((len, request))) => return Ok(Head { request, len }),
                    Ok(None) if n == buf.len() => return Err(BadHead::TooLong),
                    Ok(None) => {}
                    Err(tungstenite::Error::Protocol(ProtocolError::WrongHttpMethod)) => {
                        return Err(BadHead::NotGet)
                    }
                    Err(_) => return Err(BadHead::Malformed),
                }
            }
            // Nothing new: the peek sees the same bytes again.
            Ok(_) => std::thread::sleep(Duration::from_millis(2)),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(_) => return Err(BadHead::Closed),
        }
        if Instant::now() > deadline {
            return Err(BadHead::Slow);
        }
    }
}

/// A response head with the headers every answer here carries.
fn head(status: StatusCode, content_type: &str, len: usize) -> Response<()> {
    let mut r = Response::new(());
    *r.status_mut() = status;
    let h = r.headers_mut();
    if let Ok(v) = content_type.parse() {
        h.insert(header::CONTENT_TYPE, v);
    }
    h.insert(header::CONTENT_LENGTH, len.into());
    h.insert(
        header::CACHE_CONTROL,
        header::HeaderValue::from_static("no-store"),
    );
    h.insert(
        header::CONNECTION,
        header::HeaderValue::from_static("close"),
    );
    r
}

/// Write a whole answer: the status line, the headers and `body` in one
/// write (a client that reads the head alone would miss the sentence).
pub fn respond(
    stream: &mut TcpStream,
    status: StatusCode,
    content_type: &str,
    body: &[u8],
) -> std::io::Result<()> {
    let mut out = Vec::with_capacity(256 + body.len());
    write_response(&mut out, &head(status, content_type, body.len()))
        .map_err(|e| std::io::Error::other(e.to_string()))?;
    out.extend_from_slice(body);
    stream.write_all(&out)?;
    stream.flush()
}

/// Answer with a sentence and close the connection: the client reads the
/// whole answer up to the end of the connection.
pub fn answer(mut stream: TcpStream, status: StatusCode, text: &str) {
    let _ = respond(
        &mut stream,
        status,
        "text/plain; charset=utf-8",
        text.as_bytes(),
    );
    close(stream);
}

/// Close after an answer: no more writes, and what the client still sends
/// (for up to 200 ms) is read, so the close does not reset the connection.
pub fn close(mut stream: TcpStream) {
    let _ = stream.shutdown(Shutdown::Write);
    let _ = stream.set_read_timeout(Some(Duration::from_millis(200)));
    let deadline = Instant::now() + Duration::from_millis(200);
    let mut sink = [0u8; 4096];
    while Instant::now() < deadline {
        match stream.read(&mut sink) {
            Ok(0) | Err(_) => return,
            Ok(_) => {}
        }
    }
}

/// The answer of a WebSocket handshake refused with a sentence (it is
/// written by tungstenite, which then closes the connection).
pub fn refusal(status: StatusCode, text: &str) -> ErrorResponse {
    let mut r = head(status, "text/plain; charset=utf-8", text.len());
    let mut out = ErrorResponse::new(Some(text.to_string()));
    *out.status_mut() = r.status();
    std::mem::swap(out.headers_mut(), r.headers_mut());
    out
}

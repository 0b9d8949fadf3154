//! End-to-end tests of the 3D view: `mpscript run --view` serves its page
//! and stream (frames per second, latency from the tick to the page, 50
//! pages at once, a page that talks, a port in use, a non-local address),
//! and headless Chromium draws the live page and the report's replay.

use base64::Engine as _;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

/// The stream test's timing and the browser's software rendering (both
/// cores busy) are not measured against each other: they take turns.
static TURNS: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mpscript"))
}

/// A moving script: heave, roll and yaw together for `secs` seconds.
fn script(dir: &Path, secs: u32) -> PathBuf {
    let p = dir.join("moving.rhai");
    std::fs::write(
        &p,
        format!(
            "let z = sine(#{{ axis: \"z\", amplitude: 15, freq: 0.5, duration: {secs} }});\n\
             let r = sine(#{{ axis: \"roll\", amplitude: 6, freq: 0.25, duration: {secs} }});\n\
             let y = sine(#{{ axis: \"yaw\", amplitude: 8, freq: 0.5, duration: {secs} }});\n\
             play((z + r + y).label(\"moving\"));\n"
        ),
    )
    .unwrap();
    p
}

/// A wall-clock run on the kinematic backend with `--view 127.0.0.1:0`:
/// the child, the view's address and its stderr lines.
struct ViewRun {
    child: Child,
    addr: String,
    lines: Receiver<String>,
}

fn start_run(dir: &Path, secs: u32) -> ViewRun {
    let mut child = bin()
        .arg("run")
        .arg(script(dir, secs))
        .args(["--backend", "kinematic", "--view", "127.0.0.1:0", "--log"])
        .arg(dir.join("run.csv"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("mpscript runs");
    let (tx, lines) = channel();
    let stderr = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        for l in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(l);
        }
    });
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let Ok(l) = lines.recv_timeout(deadline.saturating_duration_since(Instant::now())) else {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the run did not say where its view is within 60 s");
        };
        if let Some(rest) = l.strip_prefix("view: http://") {
            let addr = rest.trim_end_matches('/').to_string();
            return ViewRun { child, addr, lines };
        }
    }
}

impl ViewRun {
    /// Wait for the run's end: its exit code and the rest of its stderr.
    fn finish(mut self) -> (i32, String) {
        let status = self.child.wait().unwrap();
        let rest: Vec<String> = self.lines.iter().collect();
        (status.code().unwrap_or(-1), rest.join("\n"))
    }
}

/// A minimal WebSocket client: handshake, whole frames, masked sends.
struct Ws {
    s: TcpStream,
    buf: Vec<u8>,
}

impl Ws {
    /// Connect to `ws://addr{path}`; `Err` holds the HTTP answer when not 101.
    fn connect(addr: &str, path: &str) -> Result<Ws, String> {
        let mut s = TcpStream::connect(addr).map_err(|e| e.to_string())?;
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        write!(
            s,
            "GET {path} HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
             Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
        )
        .map_err(|e| e.to_string())?;
        let mut buf = Vec::new();
        let mut chunk = [0u8; 4096];
        let end = loop {
            if let Some(i) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
                break i + 4;
            }
            match s.read(&mut chunk) {
                Ok(0) | Err(_) => return Err(String::from_utf8_lossy(&buf).into_owned()),
                Ok(n) => buf.extend_from_slice(&chunk[..n]),
            }
        };
        let head = String::from_utf8_lossy(&buf[..end]).into_owned();
        if !head.starts_with("HTTP/1.1 101") {
            let mut rest = buf[end..].to_vec();
            let _ = s.read_to_end(&mut rest);
            return Err(head + String::from_utf8_lossy(&rest).as_ref());
        }
        assert!(
            head.contains("s3pPLMBiTxaQ9kYGzzhZRbK+xOo="),
            "accept key: {head}"
        );
        Ok(Ws {
            s,
            buf: buf[end..].to_vec(),
        })
    }

    /// The next whole message: opcode and payload; `None` at EOF.
    fn next(&mut self) -> Option<(u8, Vec<u8>)> {
        let mut chunk = vec![0u8; 1 << 16];
        loop {
            if self.buf.len() >= 2 {
                let op = self.buf[0] & 0x0f;
                let (len, at) = match self.buf[1] & 0x7f {
                    126 if self.buf.len() >= 4 => {
                        (u16::from_be_bytes([self.buf[2], self.buf[3]]) as usize, 4)
                    }
                    127 if self.buf.len() >= 10 => (
                        u64::from_be_bytes(self.buf[2..10].try_into().unwrap()) as usize,
                        10,
                    ),
                    126 | 127 => (usize::MAX, 0),
                    n => (n as usize, 2),
                };
                if len != usize::MAX && self.buf.len() >= at + len {
                    let payload = self.buf[at..at + len].to_vec();
                    self.buf.drain(..at + len);
                    return Some((op, payload));
                }
            }
            match self.s.read(&mut chunk) {
                Ok(0) | Err(_) => return None,
                Ok(n) => self.buf.extend_from_slice(&chunk[..n]),
            }
        }
    }

    fn next_text(&mut self) -> Option<String> {
        loop {
            let (op, p) = self.next()?;
            match op {
                1 => return Some(String::from_utf8(p).unwrap()),
                8 => return None,
                _ => {}
            }
        }
    }

    /// Send a masked text frame.
    fn send_text(&mut self, text: &str) {
        let p = text.as_bytes();
        let mut f = vec![0x81u8];
        if p.len() < 126 {
            f.push(0x80 | p.len() as u8);
        } else {
            f.push(0x80 | 126);
            f.extend_from_slice(&(p.len() as u16).to_be_bytes());
        }
        let mask = [7u8, 11, 13, 17];
        f.extend_from_slice(&mask);
        f.extend(p.iter().enumerate().map(|(i, b)| b ^ mask[i % 4]));
        self.s.write_all(&f).unwrap();
    }
}

/// The number after `"key":` in a flat JSON message.
fn number(msg: &str, key: &str) -> f64 {
    let pat = format!("\"{key}\":");
    let at = msg
        .find(&pat)
        .unwrap_or_else(|| panic!("no {key} in {msg}"))
        + pat.len();
    let rest = &msg[at..];
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e'))
        .unwrap_or(rest.len());
    rest[..end].parse().unwrap()
}

fn wall_ms() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
        * 1000.0
}

fn http(addr: &str, request: &str) -> String {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    s.write_all(request.as_bytes()).unwrap();
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    String::from_utf8_lossy(&out).into_owned()
}

/// One page: ≥ 30 frames/s, the tick-to-page latency; then 50 more pages,
/// a page that talks, garbage and a write request; the run ends as planned.
#[test]
fn the_stream_feeds_pages_and_the_run_goes_on_unharmed() {
    let _turn = TURNS.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let run = start_run(dir.path(), 10);
    let addr = run.addr.clone();

    let mut page = Ws::connect(&addr, "/stream").unwrap();
    let first = page.next_text().unwrap();
    assert!(first.starts_with("{\"scene\":"), "{first}");
    // Frames over 3 s, each with its tick time t (s) and send time wall (ms).
    let mut rows = Vec::new();
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(3) {
        let m = page.next_text().expect("frames until the run ends");
        rows.push((number(&m, "t"), number(&m, "wall"), wall_ms()));
    }
    let rate = rows.len() as f64 / start.elapsed().as_secs_f64();
    // Latency from a tick to the page: the snapshot's age at sending (its
    // send time less the tick's time, less the smallest such offset, when a
    // snapshot caught its tick at once) plus the way to the page.
    let offset = rows
        .iter()
        .map(|(t, w, _)| w - 1000.0 * t)
        .fold(f64::INFINITY, f64::min);
    let mut lat: Vec<f64> = rows
        .iter()
        .map(|(t, w, r)| (w - 1000.0 * t - offset) + (r - w))
        .collect();
    lat.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let (p50, p99) = (lat[lat.len() / 2], lat[lat.len() * 99 / 100]);
    eprintln!(
        "view stream: {rate:.1} frames/s, tick-to-page latency p50 {p50:.1} ms, p99 {p99:.1} ms, max {:.1} ms over {} frames",
        lat[lat.len() - 1],
        rows.len()
    );
    // 50 Hz sent: 30 leaves a 40 % margin for a loaded machine.
    assert!(rate >= 30.0, "{rate:.1} frames/s");
    // A snapshot every 20 ms: the median is about 10 ms; 50 ms is 5 times that.
    assert!(p50 <= 50.0, "tick-to-page latency p50 {p50:.1} ms");

    // 50 pages at once: the first ones are served, the rest told why not.
    let mut served = Vec::new();
    let mut refused = 0;
    for _ in 0..50 {
        match Ws::connect(&addr, "/stream") {
            Ok(ws) => served.push(ws),
            Err(answer) => {
                assert!(answer.contains("503"), "{answer}");
                assert!(answer.contains("pages are watching already"), "{answer}");
                refused += 1;
            }
        }
    }
    assert!(!served.is_empty() && refused > 0, "{} served", served.len());
    // They get frames (and the first page still does).
    for ws in served.iter_mut().take(3) {
        assert!(ws.next_text().unwrap().starts_with("{\"scene\":"));
        assert!(ws.next_text().unwrap().starts_with("{\"t\":"));
    }
    drop(served);

    // A page that talks is closed (policy violation, 1008). (The pages just
    // closed leave within a snapshot or two: retry for up to 5 s.)
    let start = Instant::now();
    let mut talker = loop {
        match Ws::connect(&addr, "/stream") {
            Ok(ws) => break ws,
            Err(e) if start.elapsed() < Duration::from_secs(5) => {
                assert!(e.contains("503"), "{e}");
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => panic!("closed pages still count after 5 s: {e}"),
        }
    };
    talker.send_text("{\"cmd\":\"stop\"}");
    let mut closed = None;
    while let Some((op, p)) = talker.next() {
        if op == 8 {
            closed = Some(p);
            break;
        }
    }
    // Its close: code 1008, then the reason in words.
    let closed = closed.expect("a close frame");
    assert_eq!(closed[..2], 1008u16.to_be_bytes());
    assert_eq!(
        String::from_utf8_lossy(&closed[2..]),
        "the view takes no messages"
    );
    // Garbage and writes: an HTTP error, never a command.
    assert!(http(&addr, "\x16\x03\x01garbage\r\n\r\n").starts_with("HTTP/1.1 4"));
    assert!(http(&addr, "POST /stream HTTP/1.1\r\n\r\n").contains("405"));
    assert!(http(&addr, "GET /../Cargo.toml HTTP/1.1\r\n\r\n").contains("404"));
    assert!(http(&addr, "GET /view.js HTTP/1.1\r\n\r\n").contains("createView"));
    // A stalled page: connected, never read.
    let stalled = Ws::connect(&addr, "/stream").unwrap();

    let m = page.next_text().expect("the first page still gets frames");
    assert!(m.starts_with("{\"t\":"));
    drop(page);
    let (code, rest) = run.finish();
    drop(stalled);
    assert_eq!(code, 0, "{rest}");
    assert!(
        rest.contains("deadline misses 0") || !rest.contains("deadline miss"),
        "{rest}"
    );
}

#[test]
fn a_port_in_use_or_a_remote_address_is_a_setup_error() {
    let dir = tempfile::tempdir().unwrap();
    let taken = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let out = bin()
        .arg("run")
        .arg(script(dir.path(), 1))
        .args(["--backend", "kinematic", "--fast", "--view", &addr])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("the port is in use"), "{err}");
    assert!(err.contains("choose another port"), "{err}");

    let out = bin()
        .arg("run")
        .arg(script(dir.path(), 1))
        .args(["--backend", "kinematic", "--fast", "--view", "0.0.0.0:0"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("not a loopback address"), "{err}");
    assert!(err.contains("--view-remote"), "{err}");
}

/// Headless Chromium driven over its DevTools protocol.
struct Browser {
    child: Child,
    page: Ws,
    id: u64,
    _profile: tempfile::TempDir,
}

impl Browser {
    fn open(url: &str) -> Browser {
        let profile = tempfile::tempdir().unwrap();
        let mut child = Command::new("chromium")
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                // Software WebGL (SwiftShader): no GPU here.
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                "--window-size=1100,760",
                "--remote-debugging-port=0",
            ])
            .arg(format!("--user-data-dir={}", profile.path().display()))
            .arg(url)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("chromium starts");
        let stderr = BufReader::new(child.stderr.take().unwrap());
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            for l in stderr.lines().map_while(Result::ok) {
                let _ = tx.send(l);
            }
        });
        let port = loop {
            let l = rx
                .recv_timeout(Duration::from_secs(60))
                .expect("chromium says where its DevTools listen");
            if let Some(i) = l.find("DevTools listening on ws://") {
                let rest = &l[i + "DevTools listening on ws://".len()..];
                break rest[..rest.find('/').unwrap()].to_string();
            }
        };
        let list = loop {
            let l = http(
                &port,
                &format!("GET /json/list HTTP/1.1\r\nHost: {port}\r\n\r\n"),
            );
            if l.contains("/devtools/page/") {
                break l;
            }
            std::thread::sleep(Duration::from_millis(100));
        };
        let at = list.find("ws://").unwrap();
        let ws_url = &list[at + 5..];
        let ws_url = &ws_url[..ws_url.find('"').unwrap()];
        let (host, path) = ws_url.split_at(ws_url.find('/').unwrap());
        let page = Ws::connect(host, path).unwrap();
        page.s
            .set_read_timeout(Some(Duration::from_secs(60)))
            .unwrap();
        Browser {
            child,
            page,
            id: 0,
            _profile: profile,
        }
    }

    /// Call a DevTools method; its reply.
    fn call(&mut self, method: &str, params: &str) -> String {
        self.id += 1;
        let id = self.id;
        self.page.send_text(&format!(
            "{{\"id\":{id},\"method\":\"{method}\",\"params\":{params}}}"
        ));
        let tag = format!("{{\"id\":{id},");
        if std::env::var_os("VIEW_TEST_TRACE").is_some() {
            eprintln!("devtools call {id} {method}");
        }
        loop {
            let m = self.page.next_text().expect("chromium answers");
            if m.starts_with(&tag) {
                return m;
            }
        }
    }

    /// Evaluate a JavaScript expression whose value is a string.
    fn eval(&mut self, js: &str) -> String {
        let escaped = js.replace('\\', "\\\\").replace('"', "\\\"");
        let r = self.call(
            "Runtime.evaluate",
            &format!("{{\"expression\":\"{escaped}\",\"returnByValue\":true}}"),
        );
        match r.find("\"value\":\"") {
            Some(i) => {
                let rest = &r[i + 9..];
                rest[..rest.find('"').unwrap()].to_string()
            }
            None => String::new(),
        }
    }

    /// Numbers from a comma-separated string expression ("" while not ready).
    fn numbers(&mut self, js: &str) -> Vec<f64> {
        let v = self.eval(js);
        v.split(',').filter_map(|x| x.parse().ok()).collect()
    }

    fn wait_for(&mut self, js: &str, what: &str) -> Vec<f64> {
        let start = Instant::now();
        loop {
            let v = self.numbers(js);
            if !v.is_empty() {
                return v;
            }
            if start.elapsed() > Duration::from_secs(60) {
                let diag = self.eval(
                    "(() => { const c = document.getElementById('conn'); \
                     return (c ? c.textContent : 'no #conn') + ' | errors: ' + (window.mpErrors || []).join(' / '); })()",
                );
                panic!("{what}: {diag}");
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn screenshot(&mut self) -> Shot {
        let r = self.call("Page.captureScreenshot", "{\"format\":\"png\"}");
        let at = r.find("\"data\":\"").unwrap() + 8;
        let b64 = &r[at..at + r[at..].find('"').unwrap()];
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(b64)
            .unwrap();
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes.clone()));
        let mut reader = decoder.read_info().unwrap();
        let mut px = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut px).unwrap();
        Shot {
            png: bytes,
            w: info.width as usize,
            channels: info.color_type.samples(),
            px,
        }
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

struct Shot {
    png: Vec<u8>,
    w: usize,
    channels: usize,
    px: Vec<u8>,
}

impl Shot {
    fn rgb(&self, x: usize, y: usize) -> [u8; 3] {
        let i = (y * self.w + x) * self.channels;
        [self.px[i], self.px[i + 1], self.px[i + 2]]
    }

    /// Pixels of the region `[left, top, right, bottom]` (CSS px = image px).
    fn region(&self, r: &[f64]) -> Vec<[u8; 3]> {
        let h = self.px.len() / self.channels / self.w;
        let clamp = |v: f64, hi: usize| (v.max(0.0) as usize).min(hi - 1);
        let (x0, y0, x1, y1) = (
            clamp(r[0], self.w),
            clamp(r[1], h),
            clamp(r[2], self.w),
            clamp(r[3], h),
        );
        let mut out = Vec::new();
        for y in y0..=y1 {
            for x in x0..=x1 {
                out.push(self.rgb(x, y));
            }
        }
        out
    }
}

/// The scene's background (#f4f5f7).
const BACKGROUND: [u8; 3] = [0xf4, 0xf5, 0xf7];

fn differs(a: [u8; 3], b: [u8; 3]) -> bool {
    a.iter().zip(b).any(|(x, y)| x.abs_diff(y) > 12)
}

/// The platform region of `a` is drawn (not background) and changes in `b`.
fn check_drawn_and_moving(what: &str, region: &[f64], a: &Shot, b: &Shot) {
    let (pa, pb) = (a.region(region), b.region(region));
    let drawn = pa.iter().filter(|p| differs(**p, BACKGROUND)).count() as f64 / pa.len() as f64;
    let changed = pa
        .iter()
        .zip(&pb)
        .filter(|(x, y)| differs(**x, **y))
        .count() as f64
        / pa.len() as f64;
    eprintln!(
        "{what}: platform region {:.0}×{:.0} px, {:.0} % drawn, {:.1} % changed between two frames",
        region[2] - region[0],
        region[3] - region[1],
        100.0 * drawn,
        100.0 * changed
    );
    assert!(pa.len() > 400, "{what}: region {region:?}");
    assert!(drawn > 0.3, "{what}: platform region mostly background");
    assert!(changed > 0.01, "{what}: nothing moved between two frames");
}

fn save(shot: &Shot, name: &str) {
    let p = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    std::fs::write(&p, &shot.png).unwrap();
    eprintln!("screenshot: {}", p.display());
}

const REGION: &str = "(() => { const v = window.mpLive && mpLive.view(); \
     if (!v || mpLive.frames() < 5) return ''; return v.platformRegion().join(','); })()";

#[test]
fn chromium_draws_the_live_view_and_the_report_replay() {
    if testkit::prerequisite(
        "chromium_draws_the_live_view_and_the_report_replay",
        testkit::have("chromium"),
    )
    .is_err()
    {
        return;
    }
    let _turn = TURNS.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let run = start_run(dir.path(), 14);
    let mut b = Browser::open(&format!("http://{}/", run.addr));
    let region = b.wait_for(REGION, "the live page gets frames and draws");
    // Frames received by the page over 2 s.
    let f0 = b.numbers("String(mpLive.frames())")[0];
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs(2));
    let f1 = b.numbers("String(mpLive.frames())")[0];
    let rate = (f1 - f0) / t0.elapsed().as_secs_f64();
    let renders = b.numbers("String(mpLive.view().renders())")[0];
    eprintln!(
        "live page: {rate:.1} frames/s received over its WebSocket ({renders} renders so far)"
    );
    let conn = b.eval("document.getElementById('conn').textContent");
    assert!(
        rate >= 30.0,
        "{rate:.1} frames/s reached the page ({f0} then {f1}: {conn})"
    );
    let region = b
        .wait_for(REGION, "region")
        .into_iter()
        .chain(region)
        .take(4)
        .collect::<Vec<_>>();
    let a = b.screenshot();
    std::thread::sleep(Duration::from_millis(700));
    let c = b.screenshot();
    save(&a, "view-live.png");
    check_drawn_and_moving("live page", &region, &a, &c);
    let (code, rest) = run.finish();
    assert_eq!(code, 0, "{rest}");
    // The run has ended: no frame comes, the page draws nothing more
    // (from 300 ms after the stream closed: its last frames are drawn).
    b.wait_for(
        "document.getElementById('conn').textContent.includes('ended') ? '1' : ''",
        "the page sees the stream close",
    );
    std::thread::sleep(Duration::from_millis(300));
    let idle = b.numbers("String(mpLive.view().renders())")[0];
    std::thread::sleep(Duration::from_secs(1));
    let still = b.numbers("String(mpLive.view().renders())")[0];
    eprintln!("live page: {} renders in 1 s without frames", still - idle);
    assert_eq!(still, idle, "the live page drew without a new frame");
    drop(b);

    // The report's replay of the same log.
    let out = bin()
        .arg("report")
        .arg(dir.path().join("run.csv"))
        .arg("--out")
        .arg(dir.path().join("report"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let html = dir.path().join("report").join("report.html");
    let mut b = Browser::open(&format!("file://{}", html.display()));
    let show = |i: usize| {
        format!(
            "(() => {{ if (!window.mpReplay) return ''; \
             document.getElementById('mp-replay').scrollIntoView(); mpReplay.show({i}); \
             return [mpReplay.frames].concat(mpReplay.view.platformRegion()).join(','); }})()"
        )
    };
    let v = b.wait_for(&show(100), "the replay loads");
    let frames = v[0];
    assert!(
        frames >= 14.0 * 50.0 - 1.0,
        "{frames} frames for 14 s at 50 Hz"
    );
    std::thread::sleep(Duration::from_millis(500));
    let v = b.numbers(&show(100));
    let region = v[1..].to_vec();
    let a = b.screenshot();
    b.numbers(&show(150));
    std::thread::sleep(Duration::from_millis(500));
    let c = b.screenshot();
    save(&a, "view-replay.png");
    check_drawn_and_moving("report replay", &region, &a, &c);
    // Playing at speed 1 walks the log at its 50 frames/s.
    b.eval("(() => { mpReplay.show(0); mpReplay.start(); return ''; })()");
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs(2));
    let i = b.numbers("String(mpReplay.index())")[0];
    let rate = i / t0.elapsed().as_secs_f64();
    eprintln!("report replay: plays {rate:.1} log frames/s at speed 1");
    assert!(rate >= 30.0, "{rate:.1} frames/s");

    // Paused, the replay draws nothing; a drag of the camera draws.
    b.eval("(() => { mpReplay.pause(); return ''; })()");
    std::thread::sleep(Duration::from_millis(200));
    let paused = b.numbers("String(mpReplay.view.renders())")[0];
    std::thread::sleep(Duration::from_secs(1));
    let idle = b.numbers("String(mpReplay.view.renders())")[0];
    eprintln!("report replay: {} renders in 1 s paused", idle - paused);
    assert_eq!(idle, paused, "the paused replay drew");
    let r = b.numbers(
        "(() => { const c = mpReplay.view.renderer.domElement; c.scrollIntoView(); \
         const r = c.getBoundingClientRect(); return [r.left + r.width / 2, r.top + r.height / 2].join(','); })()",
    );
    let mouse = |b: &mut Browser, kind: &str, x: f64, y: f64, buttons: u32| {
        b.call(
            "Input.dispatchMouseEvent",
            &format!(
                "{{\"type\":\"{kind}\",\"x\":{x},\"y\":{y},\"button\":\"left\",\"buttons\":{buttons},\"clickCount\":1}}"
            ),
        );
    };
    mouse(&mut b, "mousePressed", r[0], r[1], 1);
    for k in 1..=5 {
        mouse(&mut b, "mouseMoved", r[0] + 12.0 * k as f64, r[1], 1);
    }
    mouse(&mut b, "mouseReleased", r[0] + 60.0, r[1], 0);
    std::thread::sleep(Duration::from_millis(300));
    let dragged = b.numbers("String(mpReplay.view.renders())")[0];
    eprintln!(
        "report replay: {} renders for a drag of 5 moves",
        dragged - idle
    );
    assert!(dragged > idle, "a drag of the camera did not draw");

    // A click on a figure's time axis seeks the replay there; the figure's
    // mark moves to the click. The click lands on a whole CSS pixel, so the
    // time may be off by a pixel's worth of time and half a frame.
    let at = b.numbers(
        "(() => { const img = document.querySelector('img[data-time-axes]'); \
         img.scrollIntoView(); const s = JSON.parse(img.dataset.timeAxes); const a = s.axes[0]; \
         const r = img.getBoundingClientRect(), k = img.clientWidth / s.size[0]; \
         const x = Math.round(r.left + img.clientLeft + (a[0] + 0.4 * (a[1] - a[0])) * k); \
         const y = Math.round(r.top + img.clientTop + (a[2] + a[3]) / 2 * k); \
         const t = a[4] + ((x - r.left - img.clientLeft) / k - a[0]) / (a[1] - a[0]) * (a[5] - a[4]); \
         return [x, y, t, (a[5] - a[4]) / ((a[1] - a[0]) * k)].join(','); })()",
    );
    let (x, y, t, per_px) = (at[0], at[1], at[2], at[3]);
    mouse(&mut b, "mousePressed", x, y, 1);
    mouse(&mut b, "mouseReleased", x, y, 0);
    let got = b.numbers(
        "(() => { const m = document.querySelector('.mp-mark'); \
         return [mpReplay.time(), m.getBoundingClientRect().left, m.style.display === 'none' ? 0 : 1].join(','); })()",
    );
    eprintln!(
        "report replay: a click at x = {x} px on a figure ({:.3} s/px) asks t = {t:.3} s, \
         the replay shows {:.3} s, the mark at x = {:.1} px",
        per_px, got[0], got[1]
    );
    assert!(
        (got[0] - t).abs() <= per_px + 0.5 / 50.0 + 1e-6,
        "the click asked {t:.3} s, the replay shows {:.3} s",
        got[0]
    );
    assert_eq!(got[2], 1.0, "the mark is hidden");
    assert!(
        (got[1] - x).abs() <= 2.0,
        "the mark at {} px, the click at {x} px",
        got[1]
    );
}

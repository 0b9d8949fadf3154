//! End-to-end tests of `mpscript serve` on the kinematic backend: real
//! sockets on 127.0.0.1, the protocol of docs/remote.md, each safety rule
//! and each bad input of its list.

use serde_json::{json, Value};
use std::io::{BufRead, BufReader};
use std::net::{TcpStream, UdpSocket};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

type Ws = WebSocket<MaybeTlsStream<TcpStream>>;

/// Each test's server runs a 1 kHz loop: they take turns, so that the
/// timings they check are not those of a dozen loops on two cores.
static TURNS: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A running `mpscript serve --backend kinematic --listen 127.0.0.1:0`.
struct Serve {
    _turn: std::sync::MutexGuard<'static, ()>,
    child: Child,
    addr: String,
    udp: Option<String>,
    lines: Receiver<String>,
}

fn serve(dir: &Path, extra: &[&str]) -> Serve {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_mpscript"));
    cmd.args(["serve", "--backend", "kinematic", "--listen", "127.0.0.1:0"])
        .args(extra)
        .arg("--log")
        .arg(dir.join("serve.csv"));
    listening(cmd)
}

/// `cmd` started, once it said where it serves the protocol.
fn listening(mut cmd: Command) -> Serve {
    let turn = TURNS.lock().unwrap_or_else(|e| e.into_inner());
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("mpscript runs");
    let (tx, lines) = channel();
    let stderr = child.stderr.take().unwrap();
    let tx2 = tx.clone();
    std::thread::spawn(move || {
        for l in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(l);
        }
    });
    let stdout = child.stdout.take().unwrap();
    std::thread::spawn(move || {
        for l in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx2.send(l);
        }
    });
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let Ok(l) = lines.recv_timeout(deadline.saturating_duration_since(Instant::now())) else {
            let _ = child.kill();
            let _ = child.wait();
            panic!("serve did not say where it listens within 60 s");
        };
        if let Some(rest) = l.split("ws://").nth(1) {
            let addr = rest.split('/').next().unwrap().to_string();
            let udp = l
                .split("UDP poses on ")
                .nth(1)
                .map(|u| u.split(';').next().unwrap().to_string());
            return Serve {
                _turn: turn,
                child,
                addr,
                udp,
                lines,
            };
        }
    }
}

/// A test that fails leaves no server behind (a spinning engine would
/// starve the tests after it).
impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Serve {
    fn connect(&self) -> Ws {
        let (ws, _) = tungstenite::connect(format!("ws://{}/control", self.addr)).expect("connect");
        if let MaybeTlsStream::Plain(s) = ws.get_ref() {
            s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        }
        ws
    }

    /// A client that said hello as `name`; its welcome.
    fn client(&self, name: &str) -> (Ws, Value) {
        let mut ws = self.connect();
        send(&mut ws, json!({"op":"hello","client":name,"version":1}));
        let w = next(&mut ws, "welcome");
        (ws, w)
    }

    /// End it with SIGINT: the exit code and everything it printed.
    fn finish(mut self) -> (i32, String) {
        nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(self.child.id() as i32),
            nix::sys::signal::Signal::SIGINT,
        )
        .unwrap();
        let status = self.child.wait().unwrap();
        let mut out = String::new();
        while let Ok(l) = self.lines.recv_timeout(Duration::from_secs(2)) {
            out.push_str(&l);
            out.push('\n');
        }
        (status.code().unwrap_or(-1), out)
    }
}

fn send(ws: &mut Ws, v: Value) {
    ws.send(Message::text(v.to_string())).expect("send");
}

/// The next message whose op is `op` (others skipped), within 5 s.
fn next(ws: &mut Ws, op: &str) -> Value {
    let deadline = Instant::now() + Duration::from_secs(5);
    while Instant::now() < deadline {
        match ws.read() {
            Ok(Message::Text(t)) => {
                let v: Value = serde_json::from_str(t.as_str()).unwrap();
                if v["op"] == op {
                    return v;
                }
            }
            Ok(_) => {}
            Err(e) => panic!("waiting for {op}: {e}"),
        }
    }
    panic!("no {op} within 5 s");
}

/// The next `error` (or `event` of `kind`), skipping states.
fn next_error(ws: &mut Ws) -> Value {
    next(ws, "error")
}

fn next_event(ws: &mut Ws, kind: &str) -> Value {
    loop {
        let e = next(ws, "event");
        if e["kind"] == kind {
            return e;
        }
    }
}

/// The last state's target z (mm), read over a fresh subscription.
fn target_z(ws: &mut Ws) -> f64 {
    send(ws, json!({"op":"subscribe","rate":100}));
    let s = next(ws, "state");
    let s = {
        // The second state is surely after the subscription.
        let _ = s;
        next(ws, "state")
    };
    send(ws, json!({"op":"unsubscribe"}));
    s["target"]["z"].as_f64().unwrap()
}

#[test]
fn welcome_then_one_controller_at_a_time() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), &[]);
    let (mut a, w) = s.client("alice");
    assert_eq!(w["version"], 1);
    assert_eq!(w["stale_ms"], 100);
    assert_eq!(w["controller"], Value::Null);
    assert!(w["robot"].as_str().unwrap().contains("solo12"));
    assert!(w["limits"]["z"][1].as_f64().unwrap() > 10.0);
    send(&mut a, json!({"op":"acquire","id":1}));
    assert_eq!(next(&mut a, "acquired")["id"], 1);
    let (mut b, w) = s.client("bob");
    assert_eq!(w["controller"], "alice");
    send(&mut b, json!({"op":"acquire","id":"b"}));
    let e = next_error(&mut b);
    assert_eq!(e["code"], "busy");
    assert_eq!(e["id"], "b");
    assert!(e["message"].as_str().unwrap().contains("alice"), "{e}");
    send(&mut b, json!({"op":"pose","pose":{"z":1}}));
    assert_eq!(next_error(&mut b)["code"], "not_in_control");
    send(&mut a, json!({"op":"release"}));
    next(&mut a, "released");
    send(&mut b, json!({"op":"acquire"}));
    next(&mut b, "acquired");
    // Bob vanishes while in control: control is free at once.
    drop(b);
    std::thread::sleep(Duration::from_millis(300));
    send(&mut a, json!({"op":"acquire"}));
    next(&mut a, "acquired");
    let (code, out) = s.finish();
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("serve summary"), "{out}");
    assert!(out.contains("alice") && out.contains("bob"), "{out}");
    assert!(out.contains("(disconnected)"), "{out}");
}

#[test]
fn bad_input_is_answered_and_the_connection_stays() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), &[]);
    let (mut a, _) = s.client("bad");
    send(&mut a, json!({"op":"acquire"}));
    next(&mut a, "acquired");
    for text in [
        "{not json".to_string(),
        r#"{"op":"fly"}"#.to_string(),
        r#"{"op":"pose","pose":{"z":"up"}}"#.to_string(),
        r#"{"op":"pose","pose":{"z":NaN}}"#.to_string(),
        r#"{"op":"subscribe","rate":"fast"}"#.to_string(),
        // A 2 MiB frame.
        format!(r#"{{"op":"marker","text":"{}"}}"#, "x".repeat(2 << 20)),
    ] {
        a.send(Message::text(text.clone())).unwrap();
        let e = next_error(&mut a);
        assert_eq!(
            e["code"],
            "bad_message",
            "{}: {e}",
            &text[..text.len().min(40)]
        );
        assert!(!e["message"].as_str().unwrap().is_empty());
    }
    // 1e308 mm is a number, far out of reach.
    send(&mut a, json!({"op":"pose","pose":{"z":1e308}}));
    assert_eq!(next_error(&mut a)["code"], "limit");
    a.send(Message::Binary(vec![1, 2, 3].into())).unwrap();
    assert_eq!(next_error(&mut a)["code"], "bad_message");
    // Still up.
    send(&mut a, json!({"op":"ping","id":9}));
    assert_eq!(next(&mut a, "pong")["id"], 9);
    // Nothing moved.
    assert_eq!(target_z(&mut a), 0.0);
    let (code, out) = s.finish();
    assert_eq!(code, 0, "{out}");
}

#[test]
fn a_stream_moves_the_platform_then_goes_stale_and_control_is_lost() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), &[]);
    let (mut a, _) = s.client("streamer");
    send(&mut a, json!({"op":"acquire"}));
    next(&mut a, "acquired");
    // 5 mm up over 0.5 s at 200 Hz, then held 0.5 s.
    for k in 0..200 {
        let z = 5.0 * (k.min(100) as f64) / 100.0;
        send(
            &mut a,
            json!({"op":"pose","pose":{"z":z},"t":k as f64 * 0.005}),
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let quiet = Instant::now();
    let e = next_event(&mut a, "stale");
    // The stale rule's 100 ms, plus this loaded machine's scheduling.
    let waited = quiet.elapsed();
    assert!(waited < Duration::from_millis(400), "{waited:?}");
    let z = target_z(&mut a);
    assert!((z - 5.0).abs() < 0.3, "held at {z} mm");
    assert!(e["message"].as_str().unwrap().contains("100 ms"));
    send(&mut a, json!({"op":"subscribe","rate":10}));
    let st = next(&mut a, "state");
    assert_eq!(st["stale"], 1);
    assert_eq!(st["controller"], "streamer");
    let lost = next_event(&mut a, "control_lost");
    assert!(lost["message"].as_str().unwrap().contains("streamer"));
    let waited = quiet.elapsed();
    assert!(waited >= Duration::from_millis(900), "{waited:?}");
    let (code, out) = s.finish();
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("(silent)"), "{out}");
    assert!(out.contains("stale       1 streams"), "{out}");
}

#[test]
fn a_pose_beyond_a_limit_is_refused_and_the_platform_holds() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), &[]);
    let (mut a, _) = s.client("far");
    send(&mut a, json!({"op":"acquire"}));
    next(&mut a, "acquired");
    for _ in 0..60 {
        send(&mut a, json!({"op":"pose","pose":{"z":3}}));
        std::thread::sleep(Duration::from_millis(5));
    }
    send(&mut a, json!({"op":"pose","pose":{"z":300},"id":"far"}));
    let e = next_error(&mut a);
    assert_eq!(e["code"], "limit");
    assert_eq!(e["id"], "far");
    assert!(
        e["message"].as_str().unwrap().contains("z = 300.0 mm"),
        "{e}"
    );
    for _ in 0..20 {
        send(&mut a, json!({"op":"pose","pose":{"z":3}}));
        std::thread::sleep(Duration::from_millis(5));
    }
    let z = target_z(&mut a);
    assert!((z - 3.0).abs() < 0.5, "{z}");
    s.finish();
}

#[test]
fn trajectories_and_scripts_are_checked_whole_before_anything_moves() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), &[]);
    let (mut a, _) = s.client("planner");
    send(&mut a, json!({"op":"acquire"}));
    next(&mut a, "acquired");
    // Times going backwards.
    send(
        &mut a,
        json!({"op":"trajectory","rows":[[0,0,0,0,0,0,0],[1,0,0,2,0,0,0],[0.5,0,0,4,0,0,0]]}),
    );
    let e = next_error(&mut a);
    assert_eq!(e["code"], "bad_message");
    assert!(e["message"]
        .as_str()
        .unwrap()
        .contains("times must increase"));
    // Out of reach at t = 1 s: refused with the time, nothing moves.
    send(
        &mut a,
        json!({"op":"trajectory","id":2,"rows":[[0,0,0,0,0,0,0],[1,0,0,104,0,0,0],[2,0,0,200,0,0,0]]}),
    );
    let e = next_error(&mut a);
    assert_eq!(e["code"], "limit", "{e}");
    assert_eq!(e["id"], 2);
    assert!(e["t"].as_f64().unwrap() > 0.5, "{e}");
    assert_eq!(target_z(&mut a), 0.0);
    // A script with a syntax error.
    send(
        &mut a,
        json!({"op":"script","name":"wave.rhai","source":"play(sine(#{ axis: \"z\" );"}),
    );
    let e = next_error(&mut a);
    assert_eq!(e["code"], "bad_message");
    assert!(e["message"].as_str().unwrap().contains("wave.rhai"), "{e}");
    // A good trajectory: accepted with its duration, then done, where it ends.
    send(
        &mut a,
        json!({"op":"trajectory","id":"ok","rows":[[0,0,0,0,0,0,0],[0.5,0,0,2,0,0,0],[1,0,0,4,0,0,0],[1.5,0,0,4,0,0,0]]}),
    );
    let acc = next(&mut a, "accepted");
    assert_eq!(acc["id"], "ok");
    let d = acc["duration"].as_f64().unwrap();
    assert!((1.5..1.7).contains(&d), "{acc}");
    let done = next(&mut a, "done");
    assert_eq!(done["id"], "ok");
    let z = target_z(&mut a);
    assert!((z - 4.0).abs() < 0.05, "{z}");
    // And a script.
    send(
        &mut a,
        json!({"op":"script","source":"play(sine(#{ axis: \"x\", amplitude: 2, freq: 2, duration: 0.5 }));"}),
    );
    next(&mut a, "accepted");
    next(&mut a, "done");
    s.finish();
}

#[test]
fn stop_from_anyone_then_recover_from_the_controller() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), &[]);
    let (mut a, _) = s.client("driver");
    let (mut b, _) = s.client("watcher");
    send(&mut a, json!({"op":"acquire"}));
    next(&mut a, "acquired");
    send(&mut b, json!({"op":"stop"}));
    let e = next_event(&mut a, "stopped");
    assert!(e["message"].as_str().unwrap().contains("watcher"));
    next_event(&mut b, "stopped");
    send(&mut a, json!({"op":"pose","pose":{"z":1}}));
    assert_eq!(next_error(&mut a)["code"], "stopped");
    send(&mut b, json!({"op":"recover"}));
    assert_eq!(next_error(&mut b)["code"], "not_in_control");
    send(&mut a, json!({"op":"recover","id":3}));
    assert_eq!(next(&mut a, "recovered")["id"], 3);
    for _ in 0..100 {
        send(&mut a, json!({"op":"pose","pose":{"z":1}}));
        std::thread::sleep(Duration::from_millis(5));
    }
    let z = target_z(&mut a);
    assert!((z - 1.0).abs() < 0.2, "{z}");
    s.finish();
}

#[test]
fn ten_thousand_messages_a_second_are_limited_and_the_newest_pose_wins() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), &[]);
    let (mut a, _) = s.client("flood");
    send(&mut a, json!({"op":"acquire"}));
    next(&mut a, "acquired");
    // 10 000 poses as fast as they go (well over 1000 a second), the last at 2 mm.
    for k in 0..10_000 {
        let z = if k == 9_999 { 2.0 } else { 1.0 };
        a.write(Message::text(
            json!({"op":"pose","pose":{"z":z}}).to_string(),
        ))
        .unwrap();
    }
    a.flush().unwrap();
    let e = next_error(&mut a);
    assert_eq!(e["code"], "bad_message");
    assert!(e["message"]
        .as_str()
        .unwrap()
        .contains("1000 messages a second"));
    // Other messages wait for the next second.
    std::thread::sleep(Duration::from_millis(1100));
    let z = target_z(&mut a);
    assert!((z - 2.0).abs() < 0.5, "{z}");
    s.finish();
}

#[test]
fn markers_are_echoed_and_written_into_the_log() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), &[]);
    let (mut a, _) = s.client("lab");
    let (mut b, _) = s.client("eeg");
    send(&mut a, json!({"op":"marker","text":"trial 1 start"}));
    let e = next_event(&mut b, "marker");
    assert_eq!(e["message"], "trial 1 start");
    assert_eq!(e["client"], "lab");
    std::thread::sleep(Duration::from_millis(100));
    let (code, out) = s.finish();
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("lab: trial 1 start"), "{out}");
    let log = std::fs::read_to_string(dir.path().join("serve.csv")).unwrap();
    let header = log.lines().next().unwrap();
    assert!(header.ends_with(",marker"), "{header}");
    let rows: Vec<&str> = log
        .lines()
        .filter(|l| l.ends_with(",trial 1 start"))
        .collect();
    assert_eq!(rows.len(), 1);
    // The report's reader reads it, the marker with its time.
    let run = engine::log::read::RunLog::read(&dir.path().join("serve.csv")).unwrap();
    assert!(run.t.len() > 100);
    assert_eq!(run.markers.len(), 1, "{:?}", run.markers);
    let (t, text) = &run.markers[0];
    assert_eq!(text, "trial 1 start");
    assert!(*t > 0.0 && *t < *run.t.last().unwrap());
    // `mpscript report` lists it, and report.md has it in its table.
    let out = Command::new(env!("CARGO_BIN_EXE_mpscript"))
        .arg("report")
        .arg(dir.path().join("serve.csv"))
        .arg("--out")
        .arg(dir.path().join("report"))
        .output()
        .unwrap();
    let text_out = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text_out}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text_out.contains(&format!("t = {t:8.3} s  trial 1 start")),
        "{text_out}"
    );
    let md = std::fs::read_to_string(dir.path().join("report/report.md")).unwrap();
    assert!(
        md.contains("## Markers") && md.contains("| trial 1 start |"),
        "{md}"
    );
}

#[test]
fn a_wrong_token_closes_and_a_remote_address_needs_one() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_mpscript"))
        .args([
            "serve",
            "--backend",
            "kinematic",
            "--no-log",
            "--listen",
            "0.0.0.0:0",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--token-file"), "{err}");
    let token = dir.path().join("token");
    std::fs::write(&token, "a-secret-of-twenty-chars\n").unwrap();
    let s = serve(dir.path(), &["--token-file", token.to_str().unwrap()]);
    let mut a = s.connect();
    send(
        &mut a,
        json!({"op":"hello","client":"x","version":1,"token":"wrong-token-0000000"}),
    );
    assert_eq!(next_error(&mut a)["code"], "auth");
    assert!(matches!(a.read(), Err(_) | Ok(Message::Close(_))));
    let mut b = s.connect();
    send(&mut b, json!({"op":"acquire"}));
    assert_eq!(next_error(&mut b)["code"], "auth");
    let mut c = s.connect();
    send(
        &mut c,
        json!({"op":"hello","client":"ok","version":1,"token":"a-secret-of-twenty-chars"}),
    );
    next(&mut c, "welcome");
    send(&mut c, json!({"op":"acquire"}));
    next(&mut c, "acquired");
    s.finish();
}

#[test]
fn a_hundred_clients_at_once_and_the_rest_are_told() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), &[]);
    let mut clients: Vec<Ws> = (0..100).map(|_| s.connect()).collect();
    // The 101st: its whole answer, read to the end of the connection.
    let refused = http_request(
        &s.addr,
        "GET /control HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n",
    );
    assert!(
        refused.starts_with("HTTP/1.1 503") && refused.contains("100 clients"),
        "the 101st client was let in, or not told why: {refused}"
    );
    // The hundred are served.
    send(&mut clients[99], json!({"op":"ping"}));
    next(&mut clients[99], "pong");
    clients.truncate(10);
    std::thread::sleep(Duration::from_millis(300));
    let mut again = s.connect();
    send(&mut again, json!({"op":"ping"}));
    next(&mut again, "pong");
    // The live view's page on the same port.
    let page = http_get(&s.addr, "/");
    assert!(
        page.starts_with("HTTP/1.1 200"),
        "{}",
        &page[..page.len().min(200)]
    );
    let (_, out) = s.finish();
    assert!(out.contains("1 turned away"), "{out}");
}

fn http_get(addr: &str, path: &str) -> String {
    http_request(
        addr,
        &format!("GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"),
    )
}

/// Send `request` as it is; the answer up to the end of the connection.
fn http_request(addr: &str, request: &str) -> String {
    use std::io::{Read, Write};
    let mut s = TcpStream::connect(addr).unwrap();
    s.write_all(request.as_bytes()).unwrap();
    let mut out = Vec::new();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let _ = s.read_to_end(&mut out);
    String::from_utf8_lossy(&out).to_string()
}

#[test]
fn a_client_that_never_reads_slows_nobody() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), &[]);
    let mut deaf = s.connect();
    send(&mut deaf, json!({"op":"subscribe","rate":250}));
    let (mut b, _) = s.client("reader");
    send(&mut b, json!({"op":"subscribe","rate":250}));
    next(&mut b, "state");
    let from = Instant::now();
    let mut n = 0;
    let mut first_t = None;
    let mut last_t = 0.0;
    while from.elapsed() < Duration::from_secs(3) {
        let st = next(&mut b, "state");
        first_t.get_or_insert(st["t"].as_f64().unwrap());
        last_t = st["t"].as_f64().unwrap();
        n += 1;
    }
    // 250 a second, give or take this loaded machine's scheduling.
    assert!(n > 600, "{n} states in 3 s");
    // The engine's clock kept pace with the wall clock.
    let engine = last_t - first_t.unwrap();
    assert!(engine > 2.8, "{engine} s of engine time in 3 s");
    drop(deaf);
    s.finish();
}

#[test]
fn udp_datagrams_drive_only_without_a_websocket_controller() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), &["--udp", "127.0.0.1:0"]);
    let Some(udp) = s.udp.clone() else {
        panic!("serve did not say its UDP address");
    };
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let datagram = |seq: u32, z: f64| {
        remote::udp::encode(seq, seq as f64 * 0.01, [0.0, 0.0, z, 0.0, 0.0, 0.0])
    };
    for seq in 1..=50u32 {
        sock.send_to(&datagram(seq, 2.0), &udp).unwrap();
        if seq == 25 {
            // A repeat and a reorder.
            sock.send_to(&datagram(25, 9.0), &udp).unwrap();
            sock.send_to(&datagram(20, 9.0), &udp).unwrap();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    sock.send_to(b"not a datagram", &udp).unwrap();
    let (mut a, _) = s.client("ws");
    let z = target_z(&mut a);
    assert!((z - 2.0).abs() < 0.3, "{z}");
    // A WebSocket controller wins: datagrams are dropped.
    send(&mut a, json!({"op":"acquire"}));
    next(&mut a, "acquired");
    for seq in 51..=60u32 {
        sock.send_to(&datagram(seq, 4.0), &udp).unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(100));
    let z = target_z(&mut a);
    assert!((z - 2.0).abs() < 0.3, "{z}");
    let (_, out) = s.finish();
    assert!(
        out.contains("50 taken, 1 malformed, 0 from a foreign address, 2 repeated or reordered, 10 while a client held control"),
        "{out}"
    );
}

#[test]
fn run_listen_serves_the_read_only_part() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("long.rhai");
    std::fs::write(
        &script,
        "play(sine(#{ axis: \"z\", amplitude: 5, freq: 0.5, duration: 30 }));\n",
    )
    .unwrap();
    let log = dir.path().join("run.csv");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_mpscript"));
    cmd.args([
        "run",
        "--backend",
        "kinematic",
        "--listen",
        "127.0.0.1:0",
        "--log",
    ])
    .arg(&log)
    .arg(&script);
    let mut s = listening(cmd);
    let (mut a, w) = s.client("eeg");
    let holder = w["controller"].as_str().expect("the script holds control");
    assert!(
        holder.starts_with("run ") && holder.ends_with("long.rhai"),
        "{w}"
    );

    // Acquire is refused: the script plays the platform.
    send(&mut a, json!({"op":"acquire","id":7}));
    let e = next_error(&mut a);
    assert_eq!(
        (e["code"].as_str(), e["id"].as_i64()),
        (Some("busy"), Some(7)),
        "{e}"
    );
    assert!(e["message"].as_str().unwrap().contains("read-only"), "{e}");
    send(&mut a, json!({"op":"pose","pose":{"z": 1}}));
    assert_eq!(next_error(&mut a)["code"], "not_in_control");

    // Subscribe: states of the running script.
    send(&mut a, json!({"op":"subscribe","rate":50}));
    let st = next(&mut a, "state");
    assert_eq!(st["joints"].as_array().map(Vec::len), Some(12), "{st}");
    assert_eq!(st["controller"].as_str(), Some(holder));
    let t0 = st["t"].as_f64().unwrap();
    let later = loop {
        let st = next(&mut a, "state");
        if st["t"].as_f64().unwrap() > t0 + 0.3 {
            break st;
        }
    };
    assert_ne!(later["target"]["z"], st["target"]["z"], "the sine plays");

    // A marker goes into the log; a stop ends the run smoothly.
    send(&mut a, json!({"op":"marker","text":"stimulus on"}));
    assert_eq!(next_event(&mut a, "marker")["message"], "stimulus on");
    std::thread::sleep(Duration::from_millis(50));
    send(&mut a, json!({"op":"stop"}));
    next_event(&mut a, "stopped");
    let deadline = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(st) = s.child.try_wait().unwrap() {
            break st;
        }
        assert!(
            Instant::now() < deadline,
            "the run did not end after the stop"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut out = String::new();
    while let Ok(l) = s.lines.recv_timeout(Duration::from_secs(2)) {
        out.push_str(&l);
        out.push('\n');
    }
    assert!(status.code().is_some(), "{out}");
    assert!(
        out.contains("eeg: stimulus on"),
        "the server's summary: {out}"
    );
    let run = engine::log::read::RunLog::read(&log).unwrap();
    let end = *run.t.last().unwrap();
    assert!(end < 25.0, "stopped long before the script's 30 s: {end}");
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text.lines().next().unwrap().ends_with(",marker"));
    assert_eq!(
        text.lines().filter(|l| l.ends_with(",stimulus on")).count(),
        1
    );
}

#[test]
fn a_100_mb_frame_is_refused_and_the_connection_stays() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), &[]);
    let (mut a, _) = s.client("big");
    let text = format!(r#"{{"op":"marker","text":"{}"}}"#, "x".repeat(100_000_000));
    a.send(Message::text(text)).unwrap();
    let e = next_error(&mut a);
    assert_eq!(e["code"], "bad_message", "{e}");
    assert!(e["message"].as_str().unwrap().contains("1 MiB"), "{e}");
    send(&mut a, json!({"op":"ping","id":1}));
    assert_eq!(next(&mut a, "pong")["id"], 1);
    let (code, out) = s.finish();
    assert_eq!(code, 0, "{out}");
    assert!(
        !out.contains("xxxxxxxx"),
        "the frame is not echoed as a marker"
    );
}

#[test]
fn the_live_view_streams_on_the_protocols_port() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), &[]);
    // The view's frame stream, through the same server as the protocol.
    let (mut page, response) =
        tungstenite::connect(format!("ws://{}/stream", s.addr)).expect("the view's stream");
    assert_eq!(response.status(), 101);
    if let MaybeTlsStream::Plain(t) = page.get_ref() {
        t.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    }
    let mut texts = Vec::new();
    while texts.len() < 3 {
        match page.read().expect("the view's messages") {
            Message::Text(t) => texts.push(t.to_string()),
            Message::Close(c) => panic!("the view closed: {c:?}"),
            _ => {}
        }
    }
    assert!(texts[0].starts_with("{\"scene\":"), "{}", texts[0]);
    assert!(texts[1].starts_with("{\"t\":"), "{}", texts[1]);
    assert!(texts[2].contains("\"state\":\""), "{}", texts[2]);
    // A controlling client beside it is served as ever.
    let (mut c, _) = s.client("beside-the-view");
    send(&mut c, json!({"op":"ping"}));
    next(&mut c, "pong");
    // The page's assets and the view's answers to bad requests.
    let js = http_get(&s.addr, "/view.js");
    assert!(
        js.starts_with("HTTP/1.1 200") && js.contains("createView"),
        "{}",
        &js[..js.len().min(200)]
    );
    let nothing = http_get(&s.addr, "/../Cargo.toml");
    assert!(nothing.starts_with("HTTP/1.1 404"), "{nothing}");
    let garbage = http_request(&s.addr, "\x16\x03\x01garbage\r\n\r\n");
    assert!(garbage.starts_with("HTTP/1.1 400"), "{garbage}");
    let post = http_request(&s.addr, "POST /control HTTP/1.1\r\nHost: x\r\n\r\n");
    assert!(post.starts_with("HTTP/1.1 405"), "{post}");
    drop(page);
    let (code, out) = s.finish();
    assert_eq!(code, 0, "{out}");
}

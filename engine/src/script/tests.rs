//! Tests of the script host: programs run end to end into a `VecSink`,
//! errors asserted with their exact messages.

use super::producer::{discontinuity, pose_stream_sink_for_tests};
use super::*;
use crate::stream::{SP_END, SP_SEGMENT_START, SP_STEP};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

fn run(src: &str) -> (VecSink, Result<RunSummary, ScriptError>) {
    run_with(src, ScriptConfig::default())
}

fn run_with(src: &str, cfg: ScriptConfig) -> (VecSink, Result<RunSummary, ScriptError>) {
    match Program::compile("test.rhai", src, cfg) {
        Ok(mut p) => p.run(VecSink::default()),
        Err(e) => (VecSink::default(), Err(e)),
    }
}

fn run_err(src: &str) -> ScriptError {
    match run(src).1 {
        Err(e) => e,
        Ok(s) => panic!("expected an error, got {s:?}"),
    }
}

#[test]
fn syntax_error_before_anything_runs() {
    let e = run_err("play(hold(1));\nlet x = ;\n");
    assert_eq!(e.kind, ErrorKind::Syntax);
    assert_eq!(
        e.to_string(),
        "syntax error: Unexpected ';'\n  --> test.rhai:2:9\n   |\n 2 | let x = ;\n   |         ^\n   = hint: fix the script here; nothing has run"
    );
}

#[test]
fn unknown_function_suggests() {
    let e = run_err("let m = hold(1);\nplay(sinee(#{ axis: \"z\" }));");
    assert_eq!(e.kind, ErrorKind::UnknownFunction);
    assert_eq!(
        e.to_string(),
        "unknown function: `sinee (map)`\n  --> test.rhai:2:6\n   |\n 2 | play(sinee(#{ axis: \"z\" }));\n   |      ^\n   = hint: did you mean `sine`?"
    );
    let e = run_err("play(hold(1).thn(hold(2)));");
    assert_eq!(e.hint.as_deref(), Some("did you mean `then`?"));
    let e = run_err("play(sine(1, 2));");
    assert!(
        e.hint
            .as_deref()
            .unwrap_or("")
            .starts_with("`sine` takes other arguments: sine(params: map) -> Motion"),
        "{e}"
    );
}

#[test]
fn bad_parameter_names_and_values() {
    let e = run_err("play(sine(#{ axis: \"z\", amplitud: 20 }));");
    assert_eq!(
        e.headline(),
        "runtime error: sine: unknown parameter `amplitud`: did you mean `amplitude`? (parameters: axis, amplitude, freq, duration, phase, ramp, pivot)"
    );
    assert_eq!((e.line, e.col), (1, 6));
    let e = run_err("play(sine(#{ axis: \"q\" }));");
    assert_eq!(
        e.headline(),
        "runtime error: sine: unknown axis \"q\" (axes: x, y, z, roll, pitch, yaw)"
    );
    let e = run_err("play(move_to(pose(0, 0, 1, 0, 0, 0), -1));");
    assert_eq!(
        e.headline(),
        "runtime error: move_to: duration must be positive, not -1"
    );
}

#[test]
fn closure_error_reports_location_and_motion_time() {
    let src = "let m = motion(5, |t| {\n    if t >= 2.5 { throw \"the closure gave up\"; }\n    pose(0, 0, t, 0, 0, 0)\n});\nplay(m);\n";
    let (sink, r) = run(src);
    let e = r.unwrap_err();
    assert_eq!(e.kind, ErrorKind::Closure);
    assert_eq!(e.motion_time, Some(2.5));
    assert_eq!(
        e.to_string(),
        "error in motion closure: the closure gave up (at motion time t = 2.500 s)\n  --> test.rhai:2:19\n   |\n 2 |     if t >= 2.5 { throw \"the closure gave up\"; }\n   |                   ^\n   = hint: the motion was played at test.rhai:5:1"
    );
    // Everything before the failing sample was streamed (the join from home first).
    assert!(sink.setpoints.len() > 2400, "{}", sink.setpoints.len());
    let e = run_err("play(motion(1, |t| 42));");
    assert_eq!(
        e.headline(),
        "error in motion closure: the closure's result must be a pose (pose(...), [x, y, z, roll, pitch, yaw] or #{ z: ... }), not integer (at motion time t = 0.000 s)"
    );
    let e = run_err("play(motion(1, |t| pose(0, 0, 1.0 / (t - t), 0, 0, 0)));");
    assert_eq!(e.kind, ErrorKind::Closure);
    assert!(e.message.contains("pose: z must be finite"), "{e}");
}

#[test]
fn endless_loop_is_stopped_by_the_operation_budget() {
    let e = run_err("let x = 0;\nloop { x += 1; }");
    assert_eq!(e.kind, ErrorKind::Limit);
    assert_eq!(
        e.headline(),
        "limit reached: the script ran 5000000 operations without playing a motion"
    );
    assert_eq!(
        e.hint.as_deref(),
        Some("is there an endless loop? play() or wait() inside long loops")
    );
    assert_eq!(e.line, 2);
    // A loop that plays renews its budget each time.
    let (sink, r) = run("for i in 0..3 { play(hold(0.5)); }");
    assert!(r.is_ok());
    assert_eq!(sink.setpoints.len(), 1501);
}

#[test]
fn stop_flag_stops_an_endless_loop_at_once() {
    let cfg = ScriptConfig {
        max_ops_between_plays: u64::MAX,
        ..ScriptConfig::default()
    };
    let mut p = Program::compile("test.rhai", "let x = 0;\nloop { x += 1; }", cfg).unwrap();
    let stop = p.stop_flag();
    let t0 = Instant::now();
    let h = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(100));
        stop.store(true, Ordering::Relaxed);
    });
    let (_, r) = p.run(VecSink::default());
    let elapsed = t0.elapsed();
    h.join().unwrap();
    let e = r.unwrap_err();
    assert_eq!(e.headline(), "stopped: the script was stopped");
    assert!(elapsed < Duration::from_secs(1), "{elapsed:?}");
}

#[test]
fn deep_recursion_is_refused() {
    let e = run_err("fn down(n) { down(n + 1) }\ndown(0);");
    assert_eq!(e.kind, ErrorKind::Limit);
    assert_eq!(
        e.headline(),
        "limit reached: function calls nested deeper than 64 levels"
    );
    assert_eq!(
        e.hint.as_deref(),
        Some("does a recursive function miss its end case?")
    );
}

#[test]
fn huge_array_is_refused() {
    let e = run_err("let a = [1, 2, 3];\na.pad(200000, 0);");
    assert_eq!(
        e.headline(),
        "limit reached: an array grew beyond the limit of 100000 elements"
    );
    assert_eq!(e.line, 2);
}

#[test]
fn imports_stay_in_the_search_path() {
    let dir = std::env::temp_dir().join(format!("mpscript-import-{}", std::process::id()));
    let inner = dir.join("lab");
    std::fs::create_dir_all(&inner).unwrap();
    std::fs::write(dir.join("secret.rhai"), "fn x() { 1 }").unwrap();
    std::fs::write(
        inner.join("ok.rhai"),
        "/// A recipe.\nfn wave() { sine(#{ axis: \"z\", amplitude: 5, duration: 2 }) }",
    )
    .unwrap();
    let cfg = ScriptConfig {
        search_path: vec![inner.clone()],
        ..ScriptConfig::default()
    };
    let (sink, r) = run_with("import \"ok\" as ok;\nplay(ok::wave());", cfg.clone());
    assert!(r.is_ok(), "{r:?}");
    assert_eq!(sink.setpoints.len(), 2001);
    for (src, msg) in [
        (
            "import \"../secret\" as s;",
            "import error: import \"../secret\" refused: it leaves the module search path",
        ),
        (
            "import \"/etc/passwd\" as s;",
            "import error: import \"/etc/passwd\" refused: it leaves the module search path",
        ),
        (
            "import \"nowhere\" as s;",
            "import error: module \"nowhere\" not found",
        ),
    ] {
        let e = match Program::compile("test.rhai", src, cfg.clone()) {
            Err(e) => e,
            Ok(_) => panic!("{src} compiled"),
        };
        assert_eq!(e.kind, ErrorKind::Import);
        assert_eq!(e.headline(), msg);
        assert_eq!((e.line, e.col), (1, 8), "{e}");
    }
    #[cfg(unix)]
    {
        let link = inner.join("sneaky.rhai");
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink(dir.join("secret.rhai"), &link).unwrap();
        let e = match Program::compile("test.rhai", "import \"sneaky\" as s;", cfg) {
            Err(e) => e,
            Ok(_) => panic!("a link out of the path was followed"),
        };
        assert!(
            e.message
                .ends_with("sneaky.rhai resolves outside the module search path"),
            "{e}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn plays_are_joined_without_jumps() {
    let src = r#"
        play(sine(#{ axis: "x", amplitude: 20, freq: 2, duration: 3, ramp: 0 }));
        play(move_to(pose(#{ z: 10, roll: 3 }), 1));
        play(sine(#{ axis: "roll", amplitude: 10, freq: 2, duration: 3, pivot: [0, 0, 50] }));
        wait(0.5);
        play(motion(2, |t| pose(0, 5 * t, 0, 0, 0, 0)));
        play(circle(#{ rounds: 2, freq: 1 }).label("circle"));
        play(step(pose(#{ z: 2 }), 0.5));
        play(hold(home(), 1));
    "#;
    let (sink, r) = run(src);
    let s = r.unwrap();
    let sps = &sink.setpoints;
    assert_eq!(s.setpoints as usize, sps.len());
    assert!(
        sps.windows(2)
            .all(|w| (w[1].t - w[0].t - 1e-3).abs() < 1e-12),
        "1 kHz, monotonic"
    );
    assert_eq!(discontinuity(sps, 1e-3, 1e-6, 1e-3), None);
    // Exactly one intended step, and the end.
    assert_eq!(sps.iter().filter(|s| s.flags & SP_STEP != 0).count(), 1);
    assert_eq!(sps.last().unwrap().flags, SP_END);
    assert!(
        sps.iter()
            .filter(|s| s.flags & SP_SEGMENT_START != 0)
            .count()
            >= 8
    );
    // The unramped sine started with a velocity: a transition was inserted from rest.
    assert_eq!(sps[0].vel, [0.0; 6]);
    // Labels and origins.
    let labels = {
        let mut p = Program::compile("test.rhai", src, ScriptConfig::default()).unwrap();
        let (sink, _) = p.run(VecSink::default());
        let l = p.labels();
        let o = p.origins();
        let (l, o) = (l.lock().unwrap(), o.lock().unwrap());
        let circle = l.names().iter().position(|n| n == "circle").unwrap() as u16;
        assert!(sink.setpoints.iter().any(|s| s.label == circle));
        assert_eq!(o.name(sink.setpoints[0].origin), "test.rhai:2:9");
        l.names().to_vec()
    };
    assert_eq!(labels, vec!["".to_string(), "circle".into()]);
}

#[test]
fn sampled_sine_is_the_closed_form() {
    let (sink, r) = run("play(sine(#{ axis: \"z\", amplitude: 20, freq: 2, duration: 3 }));");
    r.unwrap();
    let sps = &sink.setpoints;
    assert_eq!(sps.len(), 3001);
    let w = 4.0 * std::f64::consts::PI;
    for sp in &sps[500..2500] {
        assert!((sp.pose[2] - 0.02 * (w * sp.t).sin()).abs() < 1e-12);
    }
}

#[test]
fn lines_share_scope_functions_and_sink() {
    let mut p = Program::interactive("<repl>", ScriptConfig::default());
    p.attach(VecSink::default());
    let _ = p
        .eval_line("let a = 5; fn up(d) { pose(#{ z: d }) }")
        .unwrap();
    let _ = p.eval_line("let m = motion(1, |t| up(a * t));").unwrap();
    let _ = p.eval_line("play(m);").unwrap();
    let e = p.eval_line("play(nope());").unwrap_err();
    assert_eq!(e.kind, ErrorKind::UnknownFunction);
    assert_eq!(e.file, "<input>");
    let d: f64 = p.eval_line("m.duration").unwrap().as_float().unwrap();
    assert_eq!(d, 1.0);
    // Imports persist too.
    let _ = p.eval_line("import \"paper\" as paper;").unwrap();
    let d: f64 = p
        .eval_line("paper::b1().duration")
        .unwrap()
        .as_float()
        .unwrap();
    assert_eq!(d, 32.0);
    let e = p.eval_line("let q = ;").unwrap_err();
    assert_eq!((e.file.as_str(), e.line, e.col), ("<input>", 1, 9));
    let sink: VecSink = p.detach().unwrap();
    let last = sink.setpoints.last().unwrap();
    assert!((last.pose[2] - 0.005 * 0.999).abs() < 1e-9, "{last:?}");
}

#[test]
fn ring_sink_streams_with_backpressure() {
    let (sink, mut cons, signals) = pose_stream_sink_for_tests(8);
    let mut p = Program::compile(
        "test.rhai",
        "loop { play(hold(0.01)); }",
        ScriptConfig::default(),
    )
    .unwrap();
    let stop = p.stop_flag();
    let h = std::thread::spawn(move || p.run(sink).1);
    let mut got = Vec::new();
    while got.len() < 500 {
        if let Some(sp) = crate::stream::take(&mut cons) {
            got.push(sp);
        } else {
            std::thread::yield_now();
        }
        // The producer never runs further ahead than the ring's depth.
        assert!(crate::stream::queued(&cons) <= 8);
    }
    stop.store(true, Ordering::Relaxed);
    signals.stop.store(true, Ordering::Relaxed);
    let e = h.join().unwrap().unwrap_err();
    assert_eq!(e.kind, ErrorKind::Stopped);
    assert!(got
        .windows(2)
        .all(|w| (w[1].t - w[0].t - 1e-3).abs() < 1e-12));
}

#[test]
fn endless_loop_in_a_closure_is_stopped_per_sample() {
    let e = run_err("let m = motion(1, |t| {\n    loop { }\n});\nplay(m);");
    assert_eq!(e.kind, ErrorKind::Closure);
    assert_eq!(
        e.headline(),
        "error in motion closure: a motion closure ran more than 100000 operations for one sample (at motion time t = 0.000 s)"
    );
    assert_eq!(
        e.hint.as_deref(),
        Some("the motion was played at test.rhai:4:1")
    );
}

//! Tests of the script host: programs run end to end into a `VecSink`,
//! errors asserted with their exact messages.

use super::*;
use crate::source::discontinuity;
use crate::source::sink::pose_stream_sink_for_tests;
use crate::stream::{Setpoint, SP_END, SP_SEGMENT_START, SP_STEP};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

fn run(src: &str) -> (VecSink, Result<Produced, ScriptError>) {
    run_with(src, ScriptConfig::default())
}

fn run_with(src: &str, cfg: ScriptConfig) -> (VecSink, Result<Produced, ScriptError>) {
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
    assert_eq!(sps[0].state.v, [0.0; 6]);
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
        assert!((sp.state.p[2] - 0.02 * (w * sp.t).sin()).abs() < 1e-12);
    }
}

#[test]
fn relative_motions_start_where_the_one_before_ends() {
    let z_mm = |src: &str, t: f64| {
        let (sink, r) = run(src);
        r.unwrap();
        let sp = sink
            .setpoints
            .iter()
            .find(|s| s.t >= t - 1e-9)
            .expect("a sample at t");
        (sp.state.p[2] * 1e3, sp.state.p[3].to_degrees())
    };
    let up = "let up = move_to(pose(#{ z: 15 }), 0.5);";
    let tilt =
        r#"let tilt = sine(#{ axis: "roll", amplitude: 5, freq: 1, duration: 2, ramp: 0 });"#;
    // Absolute: the sine's z is 0, so the platform goes back down.
    let (z, _) = z_mm(&format!("{up}{tilt}play(up.then(tilt));"), 2.0);
    assert!(z.abs() < 1e-9, "absolute: z {z} mm");
    // Relative: the sine is played about z 15 mm.
    for src in [
        format!("{up}{tilt}play(up.then_rel(tilt));"),
        format!("{up}{tilt}play(up.then(relative(tilt)));"),
        format!("{up}{tilt}play(up); play(relative(tilt));"),
    ] {
        let (z, _) = z_mm(&src, 2.0);
        assert!((z - 15.0).abs() < 1e-9, "{src}: z {z} mm");
        // the roll sine itself is played as written: ±5°
        let (sink, _) = run(&src);
        let peak = sink
            .setpoints
            .iter()
            .map(|s| s.state.p[3].to_degrees().abs())
            .fold(0.0, f64::max);
        assert!((peak - 5.0).abs() < 1e-3, "{src}: roll ±{peak}°");
    }
    // motion + pose: an offset, either way round
    for src in [
        format!("{tilt}play(tilt + pose(#{{ z: 10 }}));"),
        format!("{tilt}play(pose(#{{ z: 10 }}) + tilt);"),
    ] {
        let (z, _) = z_mm(&src, 1.0);
        assert!((z - 10.0).abs() < 1e-9, "{src}: z {z} mm");
    }
}

#[test]
fn waypoints_do_not_overshoot_unless_told_to() {
    let path = "[[pose(#{ yaw: 3 }), 1], [pose(#{ yaw: 0.5 }), 0.4], [pose(#{ yaw: 0 }), 1], [pose(#{ yaw: 2 }), 1]]";
    let lowest_yaw_deg = |src: String| {
        let (sink, r) = run(&src);
        r.unwrap();
        sink.setpoints
            .iter()
            .map(|s| s.state.p[5].to_degrees())
            .fold(f64::INFINITY, f64::min)
    };
    let default = lowest_yaw_deg(format!("play(waypoints({path}));"));
    assert!(default >= -1e-9, "the default dips to {default}°");
    let told = lowest_yaw_deg(format!(
        "play(waypoints({path}, #{{ shape: \"catmull-rom\" }}));"
    ));
    assert!(told < -0.01, "Catmull-Rom did not overshoot: {told}°");
    let e = run_err(&format!(
        "play(waypoints({path}, #{{ shape: \"spline\" }}));"
    ));
    assert!(e.message.contains("\"monotone\""), "{}", e.message);
}

#[test]
fn a_circle_wobbles_only_when_asked() {
    let peak_tilt_deg = |src: &str| {
        let (sink, r) = run(src);
        r.unwrap();
        let tilt = |p: &[f64; 6]| p[3].abs().max(p[4].abs());
        sink.setpoints
            .iter()
            .map(|s| tilt(&s.state.p))
            .fold(0.0, f64::max)
            .to_degrees()
    };
    let plain = peak_tilt_deg("play(circle(#{ rounds: 2 }));");
    assert_eq!(plain, 0.0, "no wobble unless asked");
    let by_direction = peak_tilt_deg("play(circle(#{ rounds: 2, rotate: \"ccw\" }));");
    assert!((by_direction - 15.0).abs() < 0.01, "{by_direction}°");
    let by_angle = peak_tilt_deg("play(circle(#{ rounds: 2, angle: 10 }));");
    assert!((by_angle - 10.0).abs() < 0.01, "{by_angle}°");
    let off = peak_tilt_deg("play(circle(#{ rounds: 2, angle: 10, rotate: \"off\" }));");
    assert_eq!(off, 0.0);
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
    assert!((last.state.p[2] - 0.005 * 0.999).abs() < 1e-9, "{last:?}");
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

// ---------------------------------------------------------------------------
// A script can never crash or hang the engine.

fn check_src(src: &str) -> Result<check::CheckReport, ScriptError> {
    let mut p = Program::compile("test.rhai", src, ScriptConfig::default())?;
    check::check_program(
        &mut p,
        &crate::robot::RobotModel::default_model(),
        None,
        false,
    )
}

/// `.scale(1.0)` applied `n` times, one statement each, to a 3 s sine.
fn scale_loop(n: u32) -> String {
    format!(
        "play(hold(0.5));\nlet m = sine(#{{ axis: \"z\", amplitude: 5, freq: 1, duration: 3 }});\nfor i in 0..{n} {{ m = m.scale(1.0); }}\nplay(m);\n"
    )
}

#[test]
fn deep_motion_nesting_is_refused_before_anything_moves() {
    for n in [2000, 20_000] {
        let src = scale_loop(n);
        let (sink, r) = run(&src);
        let e = r.unwrap_err();
        assert_eq!(
            e.headline(),
            format!(
                "runtime error: this motion nests combinators {} deep, beyond the limit of {}: build long sequences with then() or a loop, not nested calls",
                value::MAX_MOTION_DEPTH + 1,
                value::MAX_MOTION_DEPTH
            )
        );
        assert_eq!(e.line, 3);
        assert_eq!(sink.setpoints.len(), 500, "the deep motion was not played");
        // The dry run refuses it the same way.
        assert_eq!(check_src(&src).unwrap_err().headline(), e.headline());
    }
    // Chained in one expression, Rhai's expression depth refuses it first.
    let chained = format!("let m = hold(1){};", ".scale(1.0)".repeat(2000));
    assert_eq!(
        run_err(&chained).headline(),
        "syntax error: Expression exceeds maximum complexity"
    );
    // At the limit it plays, in the dry run too.
    let src = scale_loop(value::MAX_MOTION_DEPTH - 1);
    let (sink, r) = run(&src);
    assert_eq!(r.unwrap().setpoints, 3501);
    assert_eq!(sink.setpoints.len(), 3501);
    assert!(check_src(&src).unwrap().violation.is_none());
}

#[test]
fn deepest_allowed_motion_evaluates_on_the_script_stack() {
    // The deepest motion the limit allows, played from the deepest recursion
    // the call limit allows, on a thread with the scripts' stack.
    let src = format!(
        "let m = sine(#{{ axis: \"z\", amplitude: 5, freq: 1, duration: 3 }});\nfor i in 0..{} {{ m = m.scale(1.0).label(\"a\"); }}\nfn down(n, m) {{ if n == 0 {{ play(m) }} else {{ down(n - 1, m) }} }}\ndown(60, m);\n",
        (value::MAX_MOTION_DEPTH - 1) / 2
    );
    let h = std::thread::Builder::new()
        .stack_size(host::SCRIPT_STACK)
        .spawn(move || run(&src).1)
        .unwrap();
    let s = h.join().unwrap().unwrap();
    assert_eq!(s.setpoints, 3001);
}

#[test]
fn long_then_chains_are_sequences_not_nesting() {
    let src = "let m = hold(0.001);\nfor i in 0..10000 { m = m.then(move_to(pose(#{ z: (i % 2) * 0.001 }), 0.001)); }\nplay(m);\n";
    let (sink, r) = run(src);
    let s = r.unwrap();
    assert!(s.setpoints > 10_000, "{s:?}");
    assert_eq!(sink.setpoints.len() as u64, s.setpoints);
    // A chain shares its past: branching off an earlier chain leaves it whole.
    let src = "let a = hold(1).then(hold(1));\nlet b = a.then(hold(2));\nlet c = a.then(hold(3));\nprint(a.duration); play(b); play(c);\n";
    let (_, r) = run(src);
    assert_eq!(r.unwrap().duration, 4.0 + 5.0);
}

#[test]
fn repeats_of_repeats_are_bounded_when_played() {
    let e = run_err("play(hold(0).repeat(1000000).repeat(1000000));");
    assert_eq!(e.kind, ErrorKind::Limit, "{e}");
    assert_eq!(
        e.headline(),
        "limit reached: the motion expands into more than 1000000 parts when played (repeats of repeats?)"
    );
}

fn write_modules(tag: &str, files: &[(&str, &str)]) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("mpscript-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, src) in files {
        std::fs::write(dir.join(name), src).unwrap();
    }
    dir
}

#[test]
fn import_cycles_are_named() {
    let dir = write_modules(
        "cycle",
        &[
            ("a.rhai", "import \"b\" as b;\nfn fa() { 1 }\n"),
            ("b.rhai", "import \"a\" as a;\nfn fb() { 2 }\n"),
            ("me.rhai", "import \"me\" as me;\nfn f() { 3 }\n"),
        ],
    );
    let cfg = ScriptConfig {
        search_path: vec![dir.clone()],
        ..ScriptConfig::default()
    };
    let a = dir.join("a.rhai").display().to_string();
    let b = dir.join("b.rhai").display().to_string();
    let me = dir.join("me.rhai").display().to_string();
    for (src, cycle) in [
        (
            "import \"a\" as a;\nplay(hold(1));",
            format!("{a} imports {b} imports {a}"),
        ),
        ("import \"me\" as m;", format!("{me} imports {me}")),
    ] {
        let e = match Program::compile("test.rhai", src, cfg.clone()) {
            Err(e) => e,
            Ok(mut p) => p.run(VecSink::default()).1.unwrap_err(),
        };
        assert_eq!(e.kind, ErrorKind::Import, "{e}");
        assert_eq!(e.message, format!("import cycle: {cycle}"), "{e}");
    }
    // At the prompt too: the line fails, the session goes on.
    let mut p = Program::interactive("<repl>", cfg.clone());
    p.attach(VecSink::default());
    let e = p.eval_line("import \"a\" as a;").unwrap_err();
    assert_eq!(e.kind, ErrorKind::Import);
    assert_eq!(p.eval_line("1 + 1").unwrap().as_int().unwrap(), 2);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn long_import_chains_are_bounded() {
    let n = resolver::MAX_IMPORT_DEPTH + 2;
    let files: Vec<(String, String)> = (0..n)
        .map(|i| {
            (
                format!("m{i}.rhai"),
                if i + 1 < n {
                    format!("import \"m{}\" as next;\nfn f() {{ {i} }}\n", i + 1)
                } else {
                    "fn f() { 0 }\n".to_string()
                },
            )
        })
        .collect();
    let refs: Vec<(&str, &str)> = files
        .iter()
        .map(|(a, b)| (a.as_str(), b.as_str()))
        .collect();
    let dir = write_modules("chain", &refs);
    let cfg = ScriptConfig {
        search_path: vec![dir.clone()],
        ..ScriptConfig::default()
    };
    let e = match Program::compile("test.rhai", "import \"m0\" as m;", cfg) {
        Err(e) => e,
        Ok(mut p) => p.run(VecSink::default()).1.unwrap_err(),
    };
    assert_eq!(e.kind, ErrorKind::Import, "{e}");
    assert!(
        e.message.starts_with(&format!(
            "imports nested deeper than {} modules",
            resolver::MAX_IMPORT_DEPTH
        )),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn verbs_inside_a_motion_closure_are_refused() {
    for verb in [
        "play(hold(1))",
        "wait(1)",
        "time()",
        "jog(\"z\", 1)",
        "go_home()",
    ] {
        let name = verb.split('(').next().unwrap();
        let src = format!("play(motion(1, |t| {{ {verb}; pose(#{{ z: t }}) }}));");
        // Runs on another thread: a deadlock would hang the join, not the assert.
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let _ = tx.send(run(&src).1);
        });
        let r = rx
            .recv_timeout(Duration::from_secs(60))
            .unwrap_or_else(|_| panic!("{verb} inside a closure did not return"));
        let e = r.unwrap_err();
        assert_eq!(e.kind, ErrorKind::Closure, "{e}");
        assert_eq!(
            e.headline(),
            format!("error in motion closure: {name}() cannot be called inside a motion closure: a closure only computes the pose at its time t; call {name}() at the top level or in a function, outside motion(...) (at motion time t = 0.000 s)")
        );
    }
    // A closure may still build (not play) motions and read their poses.
    let (_, r) = run("play(motion(1, |t| hold(pose(#{ z: t }), 1).pose_at(0.5)));");
    assert!(r.is_ok(), "{r:?}");
}

#[test]
fn absurd_durations_are_refused_at_once() {
    for (src, lasts) in [
        ("play(hold(1e30));", "1.000e30 s (1.157e25 days)"),
        (
            "play(hold(1).speed(1e-6).repeat(100000));",
            "1.000e11 s (1.157e6 days)",
        ),
        (
            "play(circle(#{ rounds: 1e12 }));",
            "1.000e12 s (1.157e7 days)",
        ),
    ] {
        let e = run_err(src);
        assert_eq!(e.kind, ErrorKind::Refused, "{src}: {e}");
        assert_eq!(
            e.headline(),
            format!("refused: this motion lasts {lasts}: a program may last at most 24.0 h of motion (86400 s); shorten it (a smaller duration, fewer rounds or repeats, a speed factor nearer 1)"),
            "{src}"
        );
        assert_eq!(e.line, 1, "{src}: {e}");
    }
    // The total counts: 23 h, then 2 h more.
    let e = run_err("play(hold(23 * 3600));\nplay(hold(2 * 3600));");
    assert!(
        e.message
            .starts_with("this motion lasts 2.0 h, and the program is at 23.0 h already"),
        "{e}"
    );
    assert_eq!(e.line, 2);
    let e = run_err("play(hold(1).speed(1e-12));");
    assert_eq!(
        e.headline(),
        "runtime error: speed: k must be between 1e-6 and 1e6, not 1e-12"
    );
    // A loop that plays nothing is still an endless loop.
    let e = run_err("loop { play(hold(0)); }");
    assert_eq!(e.kind, ErrorKind::Limit, "{e}");
}

#[test]
fn checking_a_long_hold_costs_one_sample() {
    struct Counting(u64, u64);
    impl SetpointSink for Counting {
        fn push(&mut self, _sp: crate::stream::Setpoint) -> Result<(), Stop> {
            self.0 += 1;
            Ok(())
        }
        fn push_held(
            &mut self,
            _sp: crate::stream::Setpoint,
            _k0: u64,
            _dt: f64,
            n: u64,
        ) -> Result<(), Stop> {
            self.1 += n;
            Ok(())
        }
    }
    let src = "play(move_to(pose(#{ z: 5 }), 1));\nplay(hold(20 * 3600));\nwait(3600);\nplay(hold(pose(#{ z: 5 }), 3600).label(\"x\"));";
    let mut p = Program::compile("test.rhai", src, ScriptConfig::default()).unwrap();
    let (c, r) = p.run(Counting(0, 0));
    let s = r.unwrap();
    assert_eq!(c.0 + c.1, s.setpoints);
    assert!(c.0 < 2000, "samples handed over one by one: {}", c.0);
    // The dry run of 22 h of holds: every sample counted, the limits checked.
    let r = check_src(src).unwrap();
    assert!(r.violation.is_none(), "{:?}", r.violation);
    assert_eq!(r.setpoints, s.setpoints);
    assert!(
        (r.duration - (1.0 + 22.0 * 3600.0)).abs() < 1e-6,
        "{}",
        r.duration
    );
    // A default sink still gets every sample, each at its own time.
    let (sink, r) = run("play(hold(0.5));\nplay(hold(pose(#{ z: 1 }), 0.5));");
    r.unwrap();
    assert!(sink
        .setpoints
        .windows(2)
        .all(|w| (w[1].t - w[0].t - 1e-3).abs() < 1e-12));
    // 0.5 s, the 0.1 s join to z = 1 mm, 0.5 s, the end.
    assert_eq!(sink.setpoints.len(), 500 + 100 + 500 + 1);
}

#[test]
fn steps_and_spikes_are_refused_by_the_dry_run_with_the_rate_they_need() {
    let r = check_src("play(move_to(pose(#{ z: 80 }), 0.001));").unwrap();
    let v = r.violation.expect("refused");
    assert_eq!(
        v.message,
        "pose at t = 0.001 s (test.rhai:1:1) moves z by 80.000 mm in one sample: that needs 80000 mm/s, beyond its velocity limit 1500 mm/s: a step or a move too short for its distance; give it more time"
    );
    // A small step passes velocity and acceleration but not jerk.
    let r = check_src("play(hold(0.5));\nplay(step(pose(#{ z: 0.05 }), 0.5));").unwrap();
    let v = r.violation.expect("refused");
    assert_eq!(v.origin, "test.rhai:2:1");
    assert!((v.t - 0.5).abs() < 1e-9, "{}", v.t);
    assert!(
        v.message.contains("beyond its jerk limit 1.000e7 mm/s³"),
        "{}",
        v.message
    );
    // A one-sample spike in a closure.
    let r = check_src(
        "play(motion(1, |t| pose(#{ z: if t > 0.4999 && t < 0.5001 { 0.5 } else { 0 } })));",
    )
    .unwrap();
    let v = r.violation.expect("refused");
    assert!((v.t - 0.5).abs() < 2e-3, "{}", v.t);
    // The same move over a reasonable time passes.
    let r = check_src("play(move_to(pose(#{ z: 20 }), 0.5));").unwrap();
    assert!(r.violation.is_none(), "{:?}", r.violation);
}

#[test]
fn accelerating_into_the_velocity_limit_is_refused() {
    // x from rest at a jerk of 5000 m/s³ up to 90 m/s², then on at 90 m/s²:
    // every sample within the velocity, acceleration and jerk limits until
    // the velocity nears 1.5 m/s, but from 1.14 m/s on no jerk within the
    // limit can stop the acceleration before the velocity passes its limit.
    let src = "play(motion(0.03, |t| {\n    if t < 0.018 { pose(833333.3 * t * t * t, 0, 0, 0, 0, 0) }\n    else { let u = t - 0.018; pose(4.86 + 810 * u + 45000 * u * u, 0, 0, 0, 0, 0) }\n}));\n";
    let r = check_src(src).unwrap();
    let v = r.violation.expect("refused");
    assert!(
        v.message.contains("slowing down before its velocity limit"),
        "{}",
        v.message
    );
    assert!(
        v.message.contains("accelerates x at 90000 mm/s²"),
        "{}",
        v.message
    );
}

#[test]
fn sampled_motion_that_passes_check_passes_the_filter_unaltered() {
    // Whatever the check accepts, the control thread's rate limiter passes
    // exactly: run the checked setpoints through it.
    let model = crate::robot::RobotModel::default_model();
    for src in [
        "play(sine(#{ axis: \"z\", amplitude: 20, freq: 2, duration: 3, ramp: 0 }));",
        "play(move_to(pose(#{ z: 20, roll: 5 }), 0.3));\nplay(circle(#{ rounds: 2, freq: 1 }));",
    ] {
        let mut p = Program::compile("test.rhai", src, ScriptConfig::default()).unwrap();
        let r = check::check_program(&mut p, &model, None, true).unwrap();
        assert!(r.violation.is_none(), "{src}: {:?}", r.violation);
        let mut f = crate::filter::SafetyFilter::new(&model.limits, 1e-3, [0.0; 6]);
        for sp in &r.samples {
            assert!(!f.step(&sp.state.p).any(), "{src}: clamped at t = {}", sp.t);
            assert_eq!(f.state.p, sp.state.p);
        }
    }
}

#[test]
fn messages_cut_long_lines_name_nul_bytes_and_accept_a_bom() {
    // Rhai counts columns up to 65535: a 10 MB line is cut all the same.
    let huge = format!("let x = 1;{}play(hold(\"a\"));\n", " ".repeat(10_000_000));
    let shown = run_err(&huge).to_string();
    assert!(shown.len() < 1000, "{} bytes", shown.len());
    let long = format!("let x = 1;{}play(hold(\"a\"));\n", " ".repeat(50_000));
    let e = run_err(&long);
    let shown = e.to_string();
    assert!(shown.len() < 1000, "{} bytes", shown.len());
    assert!(shown.contains("…"), "{shown}");
    assert!(shown.contains("play(hold(\"a\"))"), "{shown}");
    // The caret still points at the call.
    let lines: Vec<&str> = shown.lines().collect();
    let (src, caret) = (lines[3], lines[4]);
    let at = src[..src.find("hold").unwrap()].chars().count();
    assert_eq!(at, caret.find('^').unwrap(), "{shown}");

    let e = run_err("play(hold(1));\x00\n");
    assert_eq!(e.kind, ErrorKind::Syntax);
    assert_eq!(e.headline(), "syntax error: a NUL byte (\\0) in the script");

    let (sink, r) = run("\u{feff}play(hold(1));\n");
    assert!(r.is_ok(), "{r:?}");
    assert_eq!(sink.setpoints.len(), 1001);

    for src in [
        "play(hold(1).speed(1e300));",
        "let p = pose(#{ z: 1e300 }) * 1e300;",
    ] {
        let e = run_err(src);
        assert_ne!(e.kind, ErrorKind::Closure, "{src}: {e}");
        assert!(!e.to_string().contains("closure"), "{src}: {e}");
    }
    let e = run_err("let p = pose(#{ z: 1e300 }) * 1e300;");
    assert_eq!(
        e.headline(),
        "runtime error: pose arithmetic overflowed: z became inf"
    );
}

#[test]
fn prompt_moves_too_fast_for_the_limits_are_refused_before_moving() {
    // The prompt's `goto 0 0 80 0 0 0 over 0.0001` is `go_to(pose(...), 0.0001)`.
    let cfg = ScriptConfig {
        reach: Some(std::sync::Arc::new(
            crate::robot::RobotModel::default_model(),
        )),
        ..ScriptConfig::default()
    };
    let mut p = Program::interactive("<repl>", cfg);
    p.attach(VecSink::default());
    let e = p
        .eval_line("go_to(pose(0, 0, 80, 0, 0, 0), 0.0001);")
        .unwrap_err();
    assert_eq!(e.kind, ErrorKind::Refused, "{e}");
    assert_eq!(
        e.message,
        "go_to: over 0.001 s it needs z at 80000 mm/s, beyond its velocity limit 1500 mm/s: give it at least 0.105 s; the platform did not move"
    );
    let e = p.eval_line("jog(\"z\", 5, 0.01);").unwrap_err();
    assert_eq!(
        e.message,
        "jog z +5: over 0.010 s it needs z at 288000 mm/s², beyond its acceleration limit 100000 mm/s²: give it at least 0.033 s; the platform did not move"
    );
    // What it proposes passes, and so does the default speed.
    let _ = p
        .eval_line("go_to(pose(0, 0, 80, 0, 0, 0), 0.105);")
        .unwrap();
    let _ = p.eval_line("go_home(); jog(\"z\", 5);").unwrap();
    let sink: VecSink = p.detach().unwrap();
    assert!(sink.setpoints.len() > 300);
}

#[test]
fn without_a_meter_rhai_size_limits_still_refuse_a_huge_array() {
    let cfg = ScriptConfig {
        memory_meter: None,
        ..ScriptConfig::default()
    };
    let e = run_with("let a = [];\na.pad(1000000000, 0);\n", cfg.clone())
        .1
        .unwrap_err();
    assert_eq!(e.kind, ErrorKind::Limit, "{e}");
    assert!(
        e.message
            .contains("an array grew beyond the limit of 100000"),
        "{e}"
    );
    let e = run_with("let a = [1];\nloop { a += a; }\n", cfg)
        .1
        .unwrap_err();
    assert!(e.message.contains("an array grew beyond the limit"), "{e}");
}

#[test]
fn with_a_meter_the_checked_pad_and_blob_take_precedence() {
    // A heap that never grows: only the request itself counts.
    let cfg = ScriptConfig {
        memory_meter: Some(|| 0),
        max_memory: 1 << 20,
        ..ScriptConfig::default()
    };
    // Small requests behave as Rhai's own functions.
    let ok = "let a = [1];\na.pad(3, 7);\nif a != [1, 7, 7] { throw `array ${a}`; }\n\
              let s = \"ab\";\ns.pad(5, \"xy\");\nif s != \"abxyx\" { throw `string ${s}`; }\n\
              s.pad(7, '!');\nif s != \"abxyx!!\" { throw `string ${s}`; }\n\
              let b = blob(2, 0x142);\nb.pad(3, 1);\nif b.to_array() != [0x42, 0x42, 1] { throw `blob ${b}`; }\n\
              if blob(4).len() != 4 { throw \"blob(n)\"; }\n\
              a.pad(1, 0);\nif a.len() != 3 { throw \"pad shortened\"; }\n\
              play(hold(0.01));\n";
    let r = run_with(ok, cfg.clone()).1;
    assert!(r.is_ok(), "{r:?}");
    // 70 000 elements (~1.1 MB) pass no element limit but exceed the budget.
    for call in [
        "a.pad(70000, 0)",
        "s.pad(2000000, 'x')",
        "s.pad(2000000, \"xy\")",
        "b.pad(2000000, 1)",
        "blob(2000000)",
        "blob(2000000, 1)",
    ] {
        let src = format!("let a = [];\nlet s = \"\";\nlet b = blob();\n{call};\n");
        let e = run_with(&src, cfg.clone()).1.unwrap_err();
        assert_eq!(e.kind, ErrorKind::Limit, "{call}: {e}");
        assert_eq!(
            e.headline(),
            "limit reached: this call asks for more memory than is left of the script's 1 MiB",
            "{call}"
        );
        assert_eq!(e.line, 4, "{call}: {e}");
    }
}

#[test]
fn with_a_meter_a_growing_heap_stops_the_script_at_its_budget() {
    use std::sync::atomic::AtomicUsize;
    // A heap that grows by 1 MiB at each reading, whatever the script does.
    static HEAP: AtomicUsize = AtomicUsize::new(0);
    let cfg = ScriptConfig {
        memory_meter: Some(|| HEAP.fetch_add(1 << 20, Ordering::Relaxed)),
        max_memory: 64 << 20,
        ..ScriptConfig::default()
    };
    let e = run_with("let x = 0;\nloop { x += 1; }\n", cfg)
        .1
        .unwrap_err();
    assert_eq!(e.kind, ErrorKind::Limit, "{e}");
    assert_eq!(
        e.headline(),
        "limit reached: the script's data passed 64 MiB of memory"
    );
    assert_eq!(e.line, 2, "{e}");
}

/// A sink whose feed (the operator's `speed`) changes to `to` once `at`
/// setpoints were pushed.
#[derive(Default)]
struct FeedSink {
    setpoints: Vec<Setpoint>,
    at: usize,
    to: f64,
}

impl SetpointSink for FeedSink {
    fn push(&mut self, sp: Setpoint) -> Result<(), Stop> {
        self.setpoints.push(sp);
        Ok(())
    }

    fn feed(&self) -> Option<f64> {
        Some(if self.setpoints.len() < self.at {
            1.0
        } else {
            self.to
        })
    }
}

fn run_feed(src: &str, at: usize, to: f64) -> Vec<Setpoint> {
    let mut p = Program::compile("feed.rhai", src, ScriptConfig::default()).unwrap();
    let (sink, r) = p.run(FeedSink {
        at,
        to,
        ..FeedSink::default()
    });
    r.unwrap();
    sink.setpoints
}

/// `speed 200%` 1 s into a 4 s move: the move speeds up over the ramp and
/// ends sooner by what the warp predicts, continuous in position, velocity
/// and acceleration (the chain rule's `v·dr/dt` term included: without it
/// a sample's velocity is off the trapezoid of its accelerations by 2e-6
/// m/s, ten times the tolerance, within 10 ms of the change), at its target,
/// its peak speed doubled.
#[test]
fn a_feed_change_warps_the_motion_playing() {
    use crate::source::feed::FEED_RAMP_SECONDS;
    let src = "play(move_to(pose(0, 0, 40, 0, 0, 0), 4));";
    let (plain, _) = run(src);
    let plain = plain.setpoints;
    assert_eq!(plain.len(), 4001);
    // A feed that stays at 1 changes nothing, to the bit.
    assert_eq!(run_feed(src, usize::MAX, 2.0), plain);

    let sps = run_feed(src, 1000, 2.0);
    // 1 s as written, the ramp (its mean factor 1.5), the rest at twice.
    let rest = 4.0 - 1.0 - 1.5 * FEED_RAMP_SECONDS;
    let expect = 1000.0 + FEED_RAMP_SECONDS * 1e3 + rest / 2.0 * 1e3 + 1.0;
    assert!(
        (sps.len() as f64 - expect).abs() <= 2.0,
        "{} setpoints, expected {expect}",
        sps.len()
    );
    assert_eq!(sps[..1000], plain[..1000]);
    assert_eq!(discontinuity(&sps, 1e-3, 1e-8, 2e-7), None);
    let end = sps.last().unwrap();
    assert_eq!(end.flags, SP_END);
    assert!((end.state.p[2] - 0.040).abs() < 1e-12 && end.state.v[2] == 0.0);
    let peak = |s: &[Setpoint]| s.iter().map(|sp| sp.state.v[2]).fold(0.0, f64::max);
    let ratio = peak(&sps) / peak(&plain);
    assert!((ratio - 2.0).abs() < 1e-3, "peak speed ×{ratio}");
}

/// `speed 50%` from the start of a move and a hold: both take twice as
/// long, and the hold is still at rest.
#[test]
fn a_slower_feed_stretches_moves_and_holds_alike() {
    use crate::source::feed::FEED_RAMP_SECONDS;
    let src = "play(move_to(pose(0, 0, 10, 0, 0, 0), 1)); play(hold(1));";
    let sps = run_feed(src, 0, 0.5);
    // The ramp covers 0.75 × its duration of motion time; the rest at half.
    let expect = FEED_RAMP_SECONDS * 1e3 + (2.0 - 0.75 * FEED_RAMP_SECONDS) * 2e3 + 1.0;
    assert!(
        (sps.len() as f64 - expect).abs() <= 2.0,
        "{} setpoints, expected {expect}",
        sps.len()
    );
    assert_eq!(discontinuity(&sps, 1e-3, 1e-8, 2e-7), None);
    let tail = &sps[sps.len() - 1900..];
    assert!(tail
        .iter()
        .all(|sp| (sp.state.p[2] - 0.010).abs() < 1e-12 && sp.state.v[2] == 0.0));
}

// ---------------------------------------------------------------------------
// Closures made in modules: sampled against the module they were made in.

/// `lib1` returns closure motions: with captured parameters and locals, a
/// private helper, a module constant, a module of its own (`lib2`), and one
/// that calls a function that does not exist (line 14).
const LIB1: &str = "import \"lib2\" as l2;\n\
const K = 0.5;\n\
fn bounce(h, d) {\n    motion(d, |t| pose(#{ z: h * sin(3.14159 * t / d) }))\n}\n\
private fn arch(h, u) { h * u * (1.0 - u) * 4.0 }\n\
fn arched(h, d) {\n    let w = 1.0 / d;\n    motion(d, |t| pose(#{ z: arch(h, t * w) * global::K }))\n}\n\
fn swaying(a, d) { motion(d, |t| pose(#{ y: l2::sway(a, t) })) }\n\
fn borrowed(a, d) { l2::wave(a, d) }\n\
fn broken(d) {\n    motion(d, |t| pose(#{ z: nothere(t) }))\n}\n";

const LIB2: &str = "fn sway(a, t) { a * sin(t) * sin(t) }\n\
fn wave(a, d) { motion(d, |t| pose(#{ x: sway(a, t) })) }\n";

/// The same motions written as closures in the script itself.
const SCRIPT_SIDE: &str = "fn arch(h, u) { h * u * (1.0 - u) * 4.0 }\n\
fn sway(a, t) { a * sin(t) * sin(t) }\n\
fn bounce(h, d) { motion(d, |t| pose(#{ z: h * sin(3.14159 * t / d) })) }\n";

fn closure_modules(tag: &str) -> (std::path::PathBuf, ScriptConfig) {
    let dir = write_modules(
        tag,
        &[
            ("lib1.rhai", LIB1),
            ("lib2.rhai", LIB2),
            ("path.csv", "t,x_mm\n0,0\n0.5,4\n1,0\n"),
        ],
    );
    let cfg = ScriptConfig {
        search_path: vec![dir.clone()],
        ..ScriptConfig::default()
    };
    (dir, cfg)
}

/// A setpoint's time, pose, rates and accelerations.
type Sample = (f64, [f64; 6], [f64; 6], [f64; 6]);

/// The [`Sample`] of every setpoint.
fn samples(sink: &VecSink) -> Vec<Sample> {
    sink.setpoints
        .iter()
        .map(|s| (s.t, s.state.p, s.state.v, s.state.a))
        .collect()
}

#[test]
fn a_module_closure_plays_as_the_same_closure_in_the_script() {
    let (dir, cfg) = closure_modules("modclosure");
    // (played through the module, the same written in the script)
    let cases = [
        // captured parameters
        ("l::bounce(5, 2)", "bounce(5, 2)"),
        // a private helper, a captured local and a module constant
        (
            "l::arched(6, 2)",
            "motion(2, |t| pose(#{ z: arch(6, t * 0.5) * 0.5 }))",
        ),
        // a module the module imports, called from the closure
        (
            "l::swaying(3, 2)",
            "motion(2, |t| pose(#{ y: sway(3, t) }))",
        ),
        // a closure made in that module, returned through the first
        (
            "l::borrowed(3, 2)",
            "motion(2, |t| pose(#{ x: sway(3, t) }))",
        ),
        // wrapped
        ("relative(l::bounce(5, 2))", "relative(bounce(5, 2))"),
        (
            "hold(pose(#{ x: 5 }), 1).then_rel(l::bounce(5, 2))",
            "hold(pose(#{ x: 5 }), 1).then_rel(bounce(5, 2))",
        ),
        (
            "trajectory(\"path.csv\").then(l::bounce(5, 2)).then(trajectory(\"path.csv\"))",
            "trajectory(\"path.csv\").then(bounce(5, 2)).then(trajectory(\"path.csv\"))",
        ),
        (
            "l::bounce(5, 2).speed(2).reverse().repeat(2) + l::swaying(3, 2)",
            "bounce(5, 2).speed(2).reverse().repeat(2) + motion(2, |t| pose(#{ y: sway(3, t) }))",
        ),
    ];
    for (module_side, script_side) in cases {
        let (m, r) = run_with(
            &format!("import \"lib1\" as l;\nplay({module_side});\n"),
            cfg.clone(),
        );
        r.unwrap_or_else(|e| panic!("{module_side}: {e}"));
        let (s, r) = run_with(&format!("{SCRIPT_SIDE}play({script_side});\n"), cfg.clone());
        r.unwrap_or_else(|e| panic!("{script_side}: {e}"));
        assert!(m.setpoints.len() > 2000, "{module_side}");
        assert_eq!(samples(&m), samples(&s), "{module_side}");
    }
    // The bounce itself: 5 mm high at t = 1 s into it.
    let (sink, _) = run_with("import \"lib1\" as l;\nplay(l::bounce(5, 2));\n", cfg);
    let top = sink
        .setpoints
        .iter()
        .map(|s| s.state.p[2])
        .fold(0.0, f64::max);
    assert!((top - 0.005).abs() < 1e-6, "{top}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_closure_calling_a_missing_function_names_it_where_it_is_written() {
    let (dir, cfg) = closure_modules("modclosure-missing");
    let e = run_with("import \"lib1\" as l;\nplay(l::broken(1));\n", cfg.clone())
        .1
        .unwrap_err();
    assert_eq!(e.kind, ErrorKind::Closure, "{e}");
    assert_eq!(
        e.to_string(),
        format!(
            "error in motion closure: unknown function `nothere (float)` (at motion time t = 0.000 s)\n  --> {}:14:30\n    |\n 14 |     motion(d, |t| pose(#{{ z: nothere(t) }}))\n    |                              ^\n    = hint: the motion was played at test.rhai:2:1",
            dir.join("lib1.rhai").display()
        )
    );
    // In the script too.
    let e = run_err("play(motion(1, |t| pose(#{ z: nothere(t) })));");
    assert_eq!(
        e.headline(),
        "error in motion closure: unknown function `nothere (float)` (at motion time t = 0.000 s)"
    );
    assert_eq!((e.file.as_str(), e.line, e.col), ("test.rhai", 1, 31));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_module_closure_plays_at_the_prompt() {
    let (dir, cfg) = closure_modules("modclosure-prompt");
    let mut p = Program::interactive("<repl>", cfg.clone());
    p.attach(VecSink::default());
    let _ = p.eval_line("import \"lib1\" as l;").unwrap();
    let _ = p.eval_line("play(l::bounce(5, 2));").unwrap();
    let _ = p.eval_line("let m = l::arched(6, 2);").unwrap();
    let _ = p.eval_line("play(m);").unwrap();
    let prompt: VecSink = p.detach().unwrap();
    let (script, r) = run_with(
        &format!("{SCRIPT_SIDE}play(bounce(5, 2));\nplay(motion(2, |t| pose(#{{ z: arch(6, t * 0.5) * 0.5 }})));\n"),
        cfg,
    );
    r.unwrap();
    // The prompt's last setpoint is not the end of a program.
    let n = prompt.setpoints.len();
    assert!(n > 4000, "{n}");
    assert_eq!(samples(&prompt), samples(&script)[..n]);
    let _ = std::fs::remove_dir_all(&dir);
}

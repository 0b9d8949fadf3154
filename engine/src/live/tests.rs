//! The live engine on a live run of the kinematic backend.

use super::*;
use crate::backend::KinematicBackend;
use crate::run::{self, RunOptions};
use crate::source::Source;
use crossbeam::channel::{unbounded, Receiver};

fn next(events: &Receiver<LiveEvent>) -> LiveEvent {
    events
        .recv_timeout(Duration::from_secs(10))
        .expect("an event within 10 s")
}

#[test]
fn jog_refusal_stop_and_quit_on_a_live_run() {
    let (h, events, stop_flag) = live_run(None);

    h.control
        .send(ControlMsg::Jog {
            delta: [0.0, 0.0, 0.005, 0.0, 0.0, 0.0],
            pace: Pace::Over(0.2),
        })
        .unwrap();
    assert_eq!(
        next(&events),
        LiveEvent::Done {
            what: "jog z +5".into(),
            seconds: 0.2
        }
    );
    std::thread::sleep(Duration::from_millis(60));
    let s = h.status.read();
    assert!((s.estimate[2] - 0.005).abs() < 1e-5, "{:?}", s.estimate);

    // Out of reach: refused, nothing moves.
    h.control
        .send(ControlMsg::Goto {
            target: [None, None, Some(0.5), None, None, None],
            pace: Pace::Over(1.0),
        })
        .unwrap();
    match next(&events) {
        LiveEvent::Error(e) => assert!(e.contains("out of reach"), "{e}"),
        e => panic!("not an error: {e}"),
    }
    h.control
        .send(ControlMsg::Eval("play(no_such(1))".into()))
        .unwrap();
    assert!(matches!(next(&events), LiveEvent::Error(e) if e.contains("no_such")));
    std::thread::sleep(Duration::from_millis(30));
    assert!((h.status.read().target[2] - 0.005).abs() < 1e-9);

    // A motion that heads out of reach is checked ahead: refused, nothing moves.
    h.control
        .send(ControlMsg::Eval(
            "play(move_to(pose(0, 0, 150, 0, 0, 0), 1))".into(),
        ))
        .unwrap();
    match next(&events) {
        LiveEvent::Error(e) => {
            assert!(e.contains("heads out of reach"), "{e}");
            assert!(
                e.contains("s into the motion; the platform did not move"),
                "{e}"
            );
        }
        e => panic!("not an error: {e}"),
    }
    std::thread::sleep(Duration::from_millis(100));
    assert!((h.status.read().target[2] - 0.005).abs() < 1e-9);
    assert!(!h.finished(), "a refused motion must not end the run");

    // A long sine, queued jobs behind it, then stop: the queue empties.
    let sine = r#"play(sine(#{ axis: "x", amplitude: 5, freq: 1, duration: 30 }))"#;
    for _ in 0..3 {
        h.control.send(ControlMsg::Eval(sine.into())).unwrap();
    }
    std::thread::sleep(Duration::from_millis(700));
    stop_flag.store(true, Ordering::SeqCst);
    h.control.send(ControlMsg::Stop).unwrap();
    assert_eq!(next(&events), LiveEvent::Stopped { dropped: 2 });
    std::thread::sleep(Duration::from_millis(100));
    let a = h.status.read();
    std::thread::sleep(Duration::from_millis(100));
    let b = h.status.read();
    assert_eq!(a.target, b.target, "still moving after the stop");
    assert!(
        !stop_flag.load(Ordering::SeqCst),
        "the stop flag was lowered"
    );
    assert!(!h.finished(), "a motion stop must not end the run");

    h.control.send(ControlMsg::Quit).unwrap();
    let summary = h.h.join();
    assert_eq!(summary.reason, crate::control::StopReason::EndOfScript);
    assert!(summary.script_error.is_none());
}

/// Largest third difference of a column (the jerk, in its units/s³).
fn max_jerk(x: &[f64], dt: f64) -> f64 {
    (3..x.len())
        .map(|i| ((x[i] - 3.0 * x[i - 1] + 3.0 * x[i - 2] - x[i - 3]) / dt.powi(3)).abs())
        .fold(0.0, f64::max)
}

/// A live run on the kinematic backend, logging to `log`.
struct Live {
    h: run::RunHandle,
    control: Sender<ControlMsg>,
}

impl std::ops::Deref for Live {
    type Target = run::RunHandle;
    fn deref(&self) -> &run::RunHandle {
        &self.h
    }
}

fn live_run(log: Option<&std::path::Path>) -> (Live, Receiver<LiveEvent>, Arc<AtomicBool>) {
    live_run_with(log, LiveConfig::default())
}

fn live_run_with(
    log: Option<&std::path::Path>,
    cfg: LiveConfig,
) -> (Live, Receiver<LiveEvent>, Arc<AtomicBool>) {
    live_run_on(&RobotModel::default_model(), log, cfg, None)
}

fn live_run_model(
    model: &RobotModel,
    cfg: LiveConfig,
) -> (Live, Receiver<LiveEvent>, Arc<AtomicBool>) {
    live_run_on(model, None, cfg, None)
}

/// A live run of `model` on the kinematic backend, the prompt's imports
/// searched in `dir` first.
fn live_run_on(
    model: &RobotModel,
    log: Option<&std::path::Path>,
    cfg: LiveConfig,
    dir: Option<std::path::PathBuf>,
) -> (Live, Receiver<LiveEvent>, Arc<AtomicBool>) {
    let model = model.clone();
    let mut opts = RunOptions::new(&model);
    opts.realtime = false;
    LiveSink::configure(&mut opts.control);
    opts.log_path = log.map(|l| l.to_path_buf());
    let program = interactive_program(dir, Some(&model));
    let stop_flag = program.stop_flag();
    opts.labels = Some(program.labels());
    let (tx, events) = unbounded();
    let (producer, control) = producer(model.clone(), cfg, program, tx);
    let backend = Box::new(KinematicBackend::new(&model, model.home_joints()));
    let h = run::start(&model, backend, opts, producer).unwrap();
    (Live { h, control }, events, stop_flag)
}

#[test]
fn now_blends_out_of_a_moving_sine() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("now.csv");
    let (h, events, stop_flag) = live_run(Some(log.as_path()));
    let sine = r#"play(sine(#{ axis: "x", amplitude: 5, freq: 1, duration: 30 }))"#;
    h.control.send(ControlMsg::Eval(sine.into())).unwrap();
    h.control.send(ControlMsg::Eval(sine.into())).unwrap();
    // The sine starts once it is checked (0.12 s idle; up to 10 s allowed
    // for a loaded machine), then plays 1.6 s.
    let t0 = std::time::Instant::now();
    while h.status.read().target[0].abs() <= 1e-4 {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "the sine never started"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(1600));
    let before = h.status.read();
    assert!(
        before.target[0].abs() > 1e-4,
        "the sine is moving: {:?}",
        before.target
    );
    stop_flag.store(true, Ordering::SeqCst);
    h.control
        .send(ControlMsg::Now(Box::new(ControlMsg::Goto {
            target: [
                Some(0.0),
                Some(0.0),
                Some(0.01),
                Some(0.0),
                Some(0.0),
                Some(0.0),
            ],
            pace: Pace::Auto,
        })))
        .unwrap();
    assert_eq!(next(&events), LiveEvent::Replaced { dropped: 1 });
    match next(&events) {
        LiveEvent::Done { what, seconds } => {
            assert_eq!(what, "goto");
            assert!((0.5..1.0).contains(&seconds), "{seconds}");
        }
        e => panic!("not done: {e}"),
    }
    std::thread::sleep(Duration::from_millis(60));
    let s = h.status.read();
    assert!(
        (s.target[2] - 0.01).abs() < 1e-9 && s.target[0].abs() < 1e-9,
        "{:?}",
        s.target
    );
    h.control.send(ControlMsg::Quit).unwrap();
    h.h.join();

    // The hand-over is as smooth as the motions: no stop, no jump.
    let l = crate::log::read::RunLog::read(&log).unwrap();
    let limits = &RobotModel::default_model().limits;
    for axis in [0, 2] {
        let j = max_jerk(&l.setpoint[axis], 1e-3) * 1e-3;
        assert!(
            j < 0.2 * limits.stop_jerk[axis],
            "axis {axis}: jerk {j} m/s³"
        );
    }
    // No brake to rest between the sine and the goto: the speed never
    // drops to zero before the goto's end.
    let x = &l.setpoint[0];
    let cut = x.iter().rposition(|v| v.abs() > 1e-6).unwrap();
    let still = (1..cut).filter(|&i| x[i] == x[i - 1]).count();
    assert!(still < 1600, "held {still} ticks while moving");
}

/// A recipe module imported at the prompt returns a closure motion: it
/// plays (the 2 s bounce, after the join from rest), 5 mm high; a closure
/// calling a function that does not exist is named where it is written.
#[test]
fn a_recipe_modules_closure_plays_at_the_prompt() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("lib1.rhai"),
        "fn bounce(h, d) {\n    motion(d, |t| pose(#{ z: h * sin(3.14159 * t / d) }))\n}\n\
         fn broken(d) { motion(d, |t| pose(#{ z: nothere(t) })) }\n",
    )
    .unwrap();
    let log = dir.path().join("bounce.csv");
    let (h, events, _) = live_run_on(
        &RobotModel::default_model(),
        Some(log.as_path()),
        LiveConfig::default(),
        Some(dir.path().to_path_buf()),
    );
    for line in ["import \"lib1\" as l;", "play(l::bounce(5, 2))"] {
        h.control.send(ControlMsg::Eval(line.into())).unwrap();
    }
    match next(&events) {
        LiveEvent::Done { seconds, .. } => assert!((2.0..2.5).contains(&seconds), "{seconds}"),
        e => panic!("not done: {e}"),
    }
    h.control
        .send(ControlMsg::Eval("play(l::broken(1))".into()))
        .unwrap();
    match next(&events) {
        LiveEvent::Error(e) => {
            assert!(e.contains("unknown function `nothere (float)`"), "{e}");
            let at = format!("{}:4:", dir.path().join("lib1.rhai").display());
            assert!(e.contains(&at) && !e.contains("anon$"), "{e}");
        }
        e => panic!("not an error: {e}"),
    }
    h.control.send(ControlMsg::Quit).unwrap();
    h.h.join();
    let l = crate::log::read::RunLog::read(&log).unwrap();
    let top = l.setpoint[2].iter().fold(0.0f64, |m, z| m.max(*z));
    assert!((top - 5.0).abs() < 1e-3, "peak z {top} mm");
}

/// A key held for `d`: the jog velocity `vz` (m/s) upwards, refreshed
/// every 100 ms as a held key does, then released.
fn hold_key(h: &run::RunHandle, vz: f64, d: Duration) {
    let t0 = std::time::Instant::now();
    while t0.elapsed() < d {
        h.jog([0.0, 0.0, vz, 0.0, 0.0, 0.0]);
        std::thread::sleep(Duration::from_millis(100));
    }
    h.jog([0.0; 6]);
}

#[test]
fn a_jog_moves_while_refreshed_and_stops_short_of_a_limit() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("jog.csv");
    let side = dir.path().join("side.csv");
    let (h, events, _stop) = live_run(Some(log.as_path()));
    std::thread::sleep(Duration::from_millis(100));
    h.start_side_log(&side).unwrap();
    // 20 mm/s up for 0.5 s, refreshed every 100 ms, then released.
    hold_key(&h, 0.02, Duration::from_millis(500));
    // At rest after the release: the target stays put for 100 ms. The jog
    // brakes within ~0.1 s of engine time; a loaded machine may hold the
    // engine back, so this waits up to 5 s of wall time for it.
    let t0 = std::time::Instant::now();
    let z = loop {
        std::thread::sleep(Duration::from_millis(400));
        let z = h.status.read().target[2];
        std::thread::sleep(Duration::from_millis(100));
        if h.status.read().target[2] == z {
            break z;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "never at rest after the release"
        );
    };
    assert!((z - 0.010).abs() < 0.002, "about 20 mm/s × 0.5 s: z = {z}");
    let side_log = h.stop_side_log().expect("the side log");
    assert!(side_log.rows > 900, "{side_log:?}");

    // A lapsed lease stops the jog too: one command, no refresh.
    h.jog([0.0, 0.0, -0.02, 0.0, 0.0, 0.0]);
    std::thread::sleep(Duration::from_millis(1500));
    let z2 = h.status.read().target[2];
    assert!(
        z - z2 > 0.005 && z - z2 < 0.015,
        "moved for the 0.5 s lease: {z} → {z2}"
    );

    // A motion after the jogs starts where they left the platform.
    h.control
        .send(ControlMsg::Jog {
            delta: [0.0, 0.0, 0.001, 0.0, 0.0, 0.0],
            pace: Pace::Over(0.1),
        })
        .unwrap();
    assert!(matches!(next(&events), LiveEvent::Done { .. }));
    std::thread::sleep(Duration::from_millis(50));
    let z3 = h.status.read().target[2];
    assert!((z3 - (z2 + 0.001)).abs() < 1e-9, "{z2} + 1 mm ≠ {z3}");

    // Held towards the workspace's edge: brakes short of it, says so once.
    hold_key(&h, 0.1, Duration::from_secs(4));
    match next(&events) {
        LiveEvent::Warning(w) => assert!(w.contains("limit ahead"), "{w}"),
        e => panic!("not a warning: {e}"),
    }
    std::thread::sleep(Duration::from_millis(100));
    if let Ok(e) = events.try_recv() {
        panic!("one warning only, then {e}");
    }
    let s = h.status.read();
    let model = RobotModel::default_model();
    assert!(s.target[2] > 0.05, "it went up: {:?}", s.target);
    assert!(why_unreachable(&model, &s.target).is_none());
    h.control.send(ControlMsg::Quit).unwrap();
    let summary = h.h.join();
    assert_eq!(
        summary.counters.rejected, 0,
        "the control thread never saw an unreachable pose"
    );
    assert_eq!(
        summary.counters.underruns, 0,
        "idle and jogging are no underrun"
    );

    // The jogs' own profile within the jog's jerk, seams with the idle
    // holds included, and what was commanded too (the filter passes it
    // exactly). Log columns are mm.
    let l = crate::log::read::RunLog::read(&log).unwrap();
    let lim = model.limits;
    let jog_or_idle =
        |k: usize| l.flags[k].intersects(crate::log::TickFlags::JOG | crate::log::TickFlags::IDLE);
    let mut jog_ticks = 0;
    for col in [&l.target[2], &l.setpoint[2]] {
        for k in 3..col.len() {
            if !(k - 3..=k).all(jog_or_idle) {
                continue;
            }
            jog_ticks += 1;
            let d3 = (col[k] - 3.0 * col[k - 1] + 3.0 * col[k - 2] - col[k - 3]) * 1e-3 / 1e-9;
            assert!(
                d3.abs() <= lim.jog_jerk[2] * 1.001,
                "tick {k}: jerk {d3} m/s³ beyond the jog's {}",
                lim.jog_jerk[2]
            );
        }
    }
    assert!(jog_ticks > 4000, "{jog_ticks}");
    let s = crate::log::read::RunLog::read(&side).unwrap();
    assert_eq!(s.len() as u64, side_log.rows);
    assert!(
        s.tick.windows(2).all(|w| w[1] == w[0] + 1),
        "every tick in the side log"
    );
}

#[test]
fn a_slow_line_at_the_prompt_neither_starves_the_platform_nor_ends_the_session() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("slow.csv");
    let (h, events, _stop) = live_run(Some(&log));
    let sine = r#"play(sine(#{ axis: "z", amplitude: 5, freq: 2, duration: 1 }))"#;
    h.control.send(ControlMsg::Eval(sine.into())).unwrap();
    h.control.send(ControlMsg::Eval("loop { }".into())).unwrap();
    assert!(matches!(next(&events), LiveEvent::Done { .. }));
    match next(&events) {
        LiveEvent::Error(e) => assert!(e.contains("operations"), "{e}"),
        e => panic!("not an error: {e}"),
    }
    assert!(!h.finished(), "a slow line must not end the session");
    // The session goes on: a jog, as usual.
    h.control
        .send(ControlMsg::Jog {
            delta: [0.0, 0.0, 0.002, 0.0, 0.0, 0.0],
            pace: Pace::Over(0.1),
        })
        .unwrap();
    assert!(matches!(next(&events), LiveEvent::Done { .. }));
    std::thread::sleep(Duration::from_millis(50));
    assert!((h.status.read().target[2] - 0.002).abs() < 1e-9);
    h.control.send(ControlMsg::Quit).unwrap();
    h.h.join();
    // Between the sine's last sample and the jog the script computes (the
    // slow line: tens of ms after the ring's 20 ms ran out) and the
    // platform holds: every one of those ticks is an idle hold, none an
    // underrun. (A loaded machine may starve the script thread during the
    // sine itself: those underruns are the sine's, before this stretch.)
    let l = crate::log::read::RunLog::read(&log).unwrap();
    let idle = |f: &crate::log::TickFlags| f.intersects(crate::log::TickFlags::IDLE);
    // The jog rises to 2 mm: its first half is the last stretch below 1 mm,
    // and the tick before it the last of the hold.
    let half = l.target[2].iter().rposition(|z| *z < 1.0).expect("the jog");
    let jog_start = l.flags[..=half].iter().rposition(idle).expect("a hold") + 1;
    assert!(
        half + 1 - jog_start <= 60,
        "the jog's first half took {} ticks: were the hold's ticks idle?",
        half + 1 - jog_start
    );
    let hold = l.flags[..jog_start]
        .iter()
        .rev()
        .take_while(|f| idle(f))
        .count();
    assert!(
        hold >= 5,
        "{hold} idle ticks before the jog (flags {:?})",
        &l.flags[jog_start.saturating_sub(40)..jog_start]
    );
}

#[test]
fn beyond_the_checked_stretch_a_motion_brakes_short_of_the_limit() {
    // Nothing checked ahead: each pushed setpoint is checked, and the
    // platform brakes short of the pose out of reach.
    let model = RobotModel::default_model();
    let cfg = LiveConfig {
        check_ahead: 0.0,
        ..LiveConfig::default()
    };
    let (h, events, _) = live_run_with(None, cfg);
    h.control
        .send(ControlMsg::Eval(
            "play(move_to(pose(0, 0, 150, 0, 0, 0), 1))".into(),
        ))
        .unwrap();
    match next(&events) {
        LiveEvent::Error(e) => {
            assert!(e.contains("heads out of reach"), "{e}");
            assert!(e.contains("stopped short of it"), "{e}");
        }
        e => panic!("not an error: {e}"),
    }
    std::thread::sleep(Duration::from_millis(100));
    let s = h.status.read();
    assert!(s.target[2] > 0.05, "it moved up first: {:?}", s.target);
    assert!(why_unreachable(&model, &s.target).is_none());
    assert!(!h.finished(), "a refused motion must not end the run");
    h.control.send(ControlMsg::Quit).unwrap();
}

#[test]
fn a_play_beyond_the_current_budget_is_refused_before_anything_moves() {
    // 1.2 kg: a 10 Hz ±20 mm heave is within every kinematic limit and
    // needs more current than the budget leaves (as `check` says).
    let mut model = RobotModel::default_model();
    model.payload.mass = 1.2;
    let opts = RunOptions::new(&model);
    let cfg = LiveConfig {
        budget: Some(crate::script::budget::BudgetConfig::new(
            &model,
            &opts.control,
        )),
        ..LiveConfig::default()
    };
    let (h, events, _) = live_run_model(&model, cfg);
    h.control
        .send(ControlMsg::Eval(
            r#"play(hold(0.3)); play(sine(#{ axis: "z", amplitude: 20, freq: 10, duration: 1 }))"#
                .into(),
        ))
        .unwrap();
    match next(&events) {
        LiveEvent::Error(e) => {
            assert!(e.contains("beyond the"), "{e}");
            assert!(e.contains("the platform did not move for it"), "{e}");
        }
        e => panic!("not an error: {e}"),
    }
    std::thread::sleep(Duration::from_millis(50));
    let s = h.status.read();
    assert!(
        s.target.iter().all(|v| v.abs() < 1e-12),
        "it moved: {:?}",
        s.target
    );
    // A lighter motion of the same kind plays.
    h.control
        .send(ControlMsg::Eval(
            r#"play(sine(#{ axis: "z", amplitude: 2, freq: 1, duration: 0.2 }))"#.into(),
        ))
        .unwrap();
    assert!(matches!(next(&events), LiveEvent::Done { .. }));
    h.control.send(ControlMsg::Quit).unwrap();
}

#[test]
fn a_play_beyond_a_rate_limit_is_refused_in_the_dry_runs_words_before_anything_moves() {
    // A ±10 mm, 30 Hz heave: within reach, braking from its start too,
    // but started with a jerk beyond the limit (as `check` says): the look-ahead
    // refuses it before the platform moves, instead of the safety filter
    // bending it on the way.
    let (h, events, _) = live_run(None);
    h.control
        .send(ControlMsg::Eval(
            r#"play(sine(#{ axis: "z", amplitude: 10, freq: 30, duration: 1 }))"#.into(),
        ))
        .unwrap();
    match next(&events) {
        LiveEvent::Error(e) => {
            assert!(e.contains("pose at t = "), "{e}");
            assert!(e.contains("(<input>:1:1)"), "{e}");
            assert!(e.contains("beyond its jerk limit"), "{e}");
            assert!(e.contains("the platform did not move for it"), "{e}");
        }
        e => panic!("not an error: {e}"),
    }
    std::thread::sleep(Duration::from_millis(50));
    let s = h.status.read();
    assert!(
        s.target.iter().all(|v| v.abs() < 1e-12),
        "it moved: {:?}",
        s.target
    );
    // A slower one of the same kind plays.
    h.control
        .send(ControlMsg::Eval(
            r#"play(sine(#{ axis: "z", amplitude: 2, freq: 1, duration: 0.2 }))"#.into(),
        ))
        .unwrap();
    assert!(matches!(next(&events), LiveEvent::Done { .. }));
    h.control.send(ControlMsg::Quit).unwrap();
}

/// A file played into the live engine (the prompt's `run FILE`) imports
/// from its own folder, not the prompt's, and its errors name the file and
/// its line; the session's own imports stay as they were.
#[test]
fn a_file_imports_from_its_folder_and_its_errors_name_it() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("mine.rhai"),
        "fn nudge() { move_to(pose(#{ z: 2 }), 0.1) }\n",
    )
    .unwrap();
    let good = dir.path().join("good.rhai");
    std::fs::write(&good, "import \"mine\" as mine;\nplay(mine::nudge());\n").unwrap();
    let bad = dir.path().join("bad.rhai");
    std::fs::write(&bad, "play(hold(0.05));\nplay(no_such_motion(1));\n").unwrap();
    let (h, events, _) = live_run(None);
    let file = |p: &std::path::Path| ControlMsg::Replace {
        source: std::fs::read_to_string(p).unwrap(),
        name: p.display().to_string(),
        dir: Some(dir.path().to_path_buf()),
    };
    h.control.send(file(&good)).unwrap();
    match next(&events) {
        LiveEvent::Done { what, seconds } => {
            assert_eq!(what, format!("run {}", good.display()));
            assert!((seconds - 0.1).abs() < 1e-9, "{seconds}");
        }
        e => panic!("not done: {e}"),
    }
    h.control.send(file(&bad)).unwrap();
    match next(&events) {
        LiveEvent::Error(e) => {
            let at = format!("{}:2:", bad.display());
            assert!(e.contains(&at) && e.contains("no_such_motion"), "{e}");
            assert!(!e.contains("<input>"), "{e}");
        }
        e => panic!("not an error: {e}"),
    }
    // The file's folder was searched for that file only.
    h.control
        .send(ControlMsg::Eval("import \"mine\" as m2;".into()))
        .unwrap();
    match next(&events) {
        LiveEvent::Error(e) => assert!(e.contains("module \"mine\" not found"), "{e}"),
        e => panic!("not an error: {e}"),
    }
    h.control.send(ControlMsg::Quit).unwrap();
}

/// `goto z 4 at 10`: only z moves, at a peak speed of 10 mm/s (a
/// minimum-jerk move of 4 mm over 1.875 × 4 / 10 = 0.75 s); a goto too fast
/// for the velocity limit is refused in the command's words, the speed
/// factor's durations given as the user wrote them.
#[test]
fn a_partial_goto_keeps_the_other_axes_and_at_sets_its_speed() {
    let (h, events, _) = live_run(None);
    let mm = |v: f64| Some(v * 1e-3);
    h.control
        .send(ControlMsg::Jog {
            delta: [0.003, 0.0, 0.0, 0.0, 0.0, 0.0],
            pace: Pace::Over(0.3),
        })
        .unwrap();
    assert!(matches!(next(&events), LiveEvent::Done { .. }));
    h.control
        .send(ControlMsg::Goto {
            target: [None, None, mm(4.0), None, None, None],
            pace: Pace::At {
                linear: 0.010,
                angular: 5f64.to_radians(),
            },
        })
        .unwrap();
    match next(&events) {
        LiveEvent::Done { what, seconds } => {
            assert_eq!(what, "goto");
            assert!((seconds - 0.75).abs() < 1e-9, "{seconds}");
        }
        e => panic!("not done: {e}"),
    }
    std::thread::sleep(Duration::from_millis(60));
    let t = h.status.read().target;
    assert!(
        (t[0] - 0.003).abs() < 1e-9 && (t[2] - 0.004).abs() < 1e-9,
        "{t:?}"
    );

    let fast = || ControlMsg::Goto {
        target: [None, None, mm(50.0), None, None, None],
        pace: Pace::Over(0.02),
    };
    h.control.send(fast()).unwrap();
    match next(&events) {
        LiveEvent::Error(e) => {
            assert!(e.starts_with("goto: over 0.020 s it needs z at"), "{e}");
            assert!(e.contains("beyond its velocity limit 1500 mm/s"), "{e}");
            assert!(!e.contains("go_to(") && !e.contains("<input>"), "{e}");
        }
        e => panic!("not an error: {e}"),
    }
    assert!(h.feed(3.0));
    h.control.send(fast()).unwrap();
    match next(&events) {
        LiveEvent::Error(e) => {
            assert!(e.contains("over 0.020 s (at speed 300 %: 0.007 s)"), "{e}");
            assert!(e.contains("velocity limit"), "{e}");
        }
        e => panic!("not an error: {e}"),
    }
    std::thread::sleep(Duration::from_millis(30));
    assert!((h.status.read().target[2] - 0.004).abs() < 1e-9);
    h.control.send(ControlMsg::Quit).unwrap();
}

/// `time()` at the prompt answers the engine's time (its ticks), not the
/// time of what the session has played.
#[test]
fn time_at_the_prompt_is_the_engines_time() {
    let (h, events, _) = live_run(None);
    std::thread::sleep(Duration::from_millis(300));
    h.control.send(ControlMsg::Eval("time()".into())).unwrap();
    let engine_t = h.status.read().t;
    match next(&events) {
        LiveEvent::Value(v) => {
            let t: f64 = v.parse().unwrap_or_else(|_| panic!("not a number: {v}"));
            // Nothing was played: the program's own time would be 0.
            assert!(
                t > 0.2 && (t - engine_t).abs() < 0.2,
                "time() {t}, engine {engine_t}"
            );
        }
        e => panic!("not a value: {e}"),
    }
    h.control.send(ControlMsg::Quit).unwrap();
}

/// `speed 200%` while a 6 s move plays: the move itself speeds up (a feed
/// override), smoothly, and ends at its target. Done after 3.125 s + half
/// the time t it had played when the speed changed (t at the old speed, the
/// ramp's 0.5 s covering 0.75 s of the move, the rest at twice the speed);
/// the change is sent 1 s in, and the bounds allow it to land from 0.85 s
/// to 2.5 s in on a loaded machine (unchanged, the move takes 6 s).
#[test]
fn speed_acts_on_the_motion_playing_now() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("feed.csv");
    let (h, events, _) = live_run(Some(log.as_path()));
    let mv = "play(move_to(pose(0, 0, 20, 0, 0, 0), 6))";
    h.control.send(ControlMsg::Eval(mv.into())).unwrap();
    let t0 = std::time::Instant::now();
    while h.status.read().target[2] <= 1e-6 {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "the move never started"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(1000));
    assert!(h.feed(2.0));
    match next(&events) {
        LiveEvent::Done { seconds, .. } => {
            assert!(
                (3.55..4.375).contains(&seconds),
                "the move took {seconds} s"
            );
        }
        e => panic!("not done: {e}"),
    }
    std::thread::sleep(Duration::from_millis(60));
    assert!((h.status.read().target[2] - 0.020).abs() < 1e-9);
    h.control.send(ControlMsg::Quit).unwrap();
    h.h.join();

    // Smooth: the move's own jerk at twice the speed is 8 × 60·D/T³ =
    // 0.044 m/s³, the ramp adds at most ≈ 0.3 m/s³ (v·d²r/dt², 3·a·r·dr/dt);
    // doubling the velocity in one tick would be a jerk of ≈ 5000 m/s³.
    // The log is in mm.
    let l = crate::log::read::RunLog::read(&log).unwrap();
    let j = max_jerk(&l.setpoint[2], 1e-3) * 1e-3;
    assert!(j < 1.0, "jerk {j} m/s³");
    let v = l.setpoint[2]
        .windows(2)
        .map(|w| (w[1] - w[0]) / 1e-3 * 1e-3)
        .fold(0.0, f64::max);
    // The peak of a minimum-jerk move, 1.875 × 20 mm / 6 s, doubled.
    assert!(
        (v / (2.0 * 1.875 * 0.020 / 6.0) - 1.0).abs() < 0.01,
        "peak {v} m/s"
    );
}

/// Poses streamed on the wall clock, each stamped on arrival: every one
/// reaches a setpoint, each such setpoint timed by the take clock (when
/// the control thread takes it) with fewer than the deepest lead
/// ([`STREAM_LEAD_MAX`]) queued ahead of it, and the platform follows the stream to its last pose,
/// near which the quiet stream holds.
#[test]
fn a_streamed_pose_is_taken_within_the_lead() {
    let probe = Arc::new(StreamProbe::default());
    let cfg = LiveConfig {
        probe: Some(probe.clone()),
        ..LiveConfig::default()
    };
    let (h, events, _) = live_run_with(None, cfg);
    // The engine settled at home, idle (its first take is stamped).
    std::thread::sleep(Duration::from_millis(300));
    let n = 300;
    for k in 1..=n {
        let z = 2e-3 * k as f64 / n as f64;
        probe.arrived();
        h.control
            .send(ControlMsg::Pose {
                t: Some(k as f64 * 1e-3),
                pose: [0.0, 0.0, z, 0.0, 0.0, 0.0],
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    loop {
        match next(&events) {
            LiveEvent::Stale => break,
            LiveEvent::Warning(_) => {}
            e => panic!("not the stale hold: {e}"),
        }
    }
    // The quiet stream brakes to rest near the last pose (the tracking
    // was within a fraction of a millimetre of it when it went stale).
    std::thread::sleep(Duration::from_millis(500));
    let z = h.status.read().target[2];
    assert!((z - 2e-3).abs() < 5e-4, "z = {z} m");
    h.control.send(ControlMsg::Quit).unwrap();
    h.h.join();
    let samples = probe.samples();
    assert_eq!(samples.len(), n, "every pose reached a setpoint");
    for s in &samples {
        assert!(s.ahead < STREAM_LEAD_MAX, "{s:?}");
        let to_take = s.to_take.expect("timed by the take clock");
        assert!(to_take >= s.to_push, "{s:?}");
    }
}

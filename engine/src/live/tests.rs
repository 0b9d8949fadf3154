//! The live engine on a live run of the kinematic backend.

use super::*;
use crate::backend::KinematicBackend;
use crate::runner::{self, RunOptions};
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
            duration: 0.2,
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
            target: [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
            duration: 1.0,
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
    h: runner::RunHandle,
    control: Sender<ControlMsg>,
}

impl std::ops::Deref for Live {
    type Target = runner::RunHandle;
    fn deref(&self) -> &runner::RunHandle {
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
    live_run_on(&RobotModel::default_model(), log, cfg)
}

fn live_run_model(
    model: &RobotModel,
    cfg: LiveConfig,
) -> (Live, Receiver<LiveEvent>, Arc<AtomicBool>) {
    live_run_on(model, None, cfg)
}

fn live_run_on(
    model: &RobotModel,
    log: Option<&std::path::Path>,
    cfg: LiveConfig,
) -> (Live, Receiver<LiveEvent>, Arc<AtomicBool>) {
    let model = model.clone();
    let mut opts = RunOptions::new(&model);
    opts.realtime = false;
    opts.control.open_ended = true;
    opts.log_path = log.map(|l| l.to_path_buf());
    let program = interactive_program(None, Some(&model));
    let stop_flag = program.stop_flag();
    opts.labels = Some(program.labels());
    let (tx, events) = unbounded();
    let (producer, control) = producer(model.clone(), cfg, program, tx);
    let backend = Box::new(KinematicBackend::new(&model, model.home_joints()));
    let h = runner::start(&model, backend, opts, producer).unwrap();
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
            target: [0.0, 0.0, 0.01, 0.0, 0.0, 0.0],
            duration: 0.0,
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

/// A key held for `d`: the jog velocity `vz` (m/s) upwards, refreshed
/// every 100 ms as a held key does, then released.
fn hold_key(h: &runner::RunHandle, vz: f64, d: Duration) {
    let t0 = std::time::Instant::now();
    while t0.elapsed() < d {
        h.signals.jog.command([0.0, 0.0, vz, 0.0, 0.0, 0.0]);
        std::thread::sleep(Duration::from_millis(100));
    }
    h.signals.jog.command([0.0; 6]);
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
    h.signals.jog.command([0.0, 0.0, -0.02, 0.0, 0.0, 0.0]);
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
            duration: 0.1,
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
    let jog_or_idle = |k: usize| l.flags[k] & (crate::log::F_JOG | crate::log::F_IDLE) != 0;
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
            duration: 0.1,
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
    let idle = |f: &u32| f & crate::log::F_IDLE != 0;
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

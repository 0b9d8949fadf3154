//! The real-time engine end to end on the kinematic backend, with setpoints
//! produced by Rust closures (the script host has its own tests): complete
//! logs, exact tracking, every way a run can stop, and reproducibility.

use engine::backend::KinematicBackend;
use engine::control::StopReason;
use engine::log::read::RunLog;
use engine::log::TickFlags;
use engine::pose::State;
use engine::robot::RobotModel;
use engine::run::{start, ProducerContext, RunOptions, RunSummary, ScriptBody};
use engine::stream::{Setpoint, SP_END};
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mpscript-engine-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// z sine of `amp` m at `f` Hz, smooth start (1 − cos), for `duration` s;
/// `poison(t)` may replace the pose.
fn producer(duration: f64, amp: f64, f: f64, poison: fn(f64) -> Option<[f64; 6]>) -> ScriptBody {
    Box::new(move |mut ctx: ProducerContext| {
        let label = engine::run::intern_label(&ctx.labels, "z-wave");
        let n = (duration * 1000.0).round() as usize;
        let w = std::f64::consts::TAU * f;
        for k in 0..=n {
            let t = k as f64 * 1e-3;
            let mut pose = [0.0, 0.0, amp * (1.0 - (w * t).cos()), 0.0, 0.0, 0.0];
            if let Some(p) = poison(t) {
                pose = p;
            }
            let sp = Setpoint {
                t,
                state: State {
                    p: pose,
                    v: [0.0, 0.0, amp * w * (w * t).sin(), 0.0, 0.0, 0.0],
                    ..State::default()
                },
                label,
                flags: if k == n { SP_END } else { 0 },
                ..Setpoint::default()
            };
            if ctx.sink.push(sp).is_err() {
                return Ok(());
            }
        }
        Ok(())
    })
}

fn run(p: ScriptBody, fast: bool, log: &Path) -> RunSummary {
    let model = RobotModel::default_model();
    let backend = Box::new(KinematicBackend::new(&model, model.home_joints()));
    let mut opts = RunOptions::new(&model);
    opts.fast = fast;
    opts.realtime = false;
    opts.log_path = Some(log.to_path_buf());
    start(&model, backend, opts, p).unwrap().join()
}

/// The log, read by the engine's reader.
fn read_log(path: &Path) -> RunLog {
    RunLog::read(path).unwrap()
}

trait Checks {
    fn assert_complete(&self);
    fn max_jerk(&self, axis: usize) -> f64;
}

impl Checks for RunLog {
    /// Every tick present, in order.
    fn assert_complete(&self) {
        for (i, &k) in self.tick.iter().enumerate() {
            assert_eq!(k as usize, i, "tick {i} missing");
        }
        assert!(self.t.windows(2).all(|w| w[1] > w[0]));
    }

    /// Largest jerk of the commanded setpoint (mm/s³ or deg/s³ per axis).
    fn max_jerk(&self, axis: usize) -> f64 {
        let p = &self.setpoint[axis];
        let dt3 = 1e-9;
        (3..p.len())
            .map(|i| ((p[i] - 3.0 * p[i - 1] + 3.0 * p[i - 2] - p[i - 3]) / dt3).abs())
            .fold(0.0, f64::max)
    }
}

#[test]
fn kinematic_run_tracks_exactly_and_logs_every_tick() {
    let log = tmp("exact.csv");
    let s = run(producer(1.5, 0.01, 2.0, |_| None), true, &log);
    assert_eq!(s.reason, StopReason::EndOfScript, "{s}");
    assert!(s.ok());
    assert_eq!(s.dropped_records, 0);
    assert_eq!(s.counters.underruns, 0);
    let l = read_log(&log);
    l.assert_complete();
    assert_eq!(l.len() as u64, s.ticks);
    // The state read at tick k answers the command written at tick k − 1.
    let tracking = |i: usize| !l.flags[i].intersects(TickFlags::STOPPING | TickFlags::HOLD);
    for i in (1..l.len()).filter(|i| tracking(*i)) {
        for a in 0..6 {
            let e = l.estimate[a][i] - l.target[a][i - 1];
            // mm and degrees: 1e-6 mm = 1e-9 m.
            assert!(
                e.abs() < 1e-6,
                "row {i} axis {a}: estimate off target by {e}"
            );
        }
    }
    assert_eq!(l.label_names[l.label[100] as usize], "z-wave");
    for r in s.rmse_estimate {
        assert!(r < 1e-6);
    }
}

#[test]
fn same_run_twice_in_fast_mode_gives_identical_logs() {
    let a = tmp("det-a.csv");
    let b = tmp("det-b.csv");
    run(producer(1.0, 0.01, 3.0, |_| None), true, &a);
    run(producer(1.0, 0.01, 3.0, |_| None), true, &b);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

#[test]
fn stalled_script_underruns_then_stops_smoothly() {
    let log = tmp("stall.csv");
    let p: ScriptBody = Box::new(|mut ctx: ProducerContext| {
        let w = std::f64::consts::TAU * 2.0;
        for k in 0..500 {
            let t = k as f64 * 1e-3;
            let sp = Setpoint {
                t,
                state: State::rest([0.0, 0.0, 0.01 * (1.0 - (w * t).cos()), 0.0, 0.0, 0.0]),
                ..Setpoint::default()
            };
            if ctx.sink.push(sp).is_err() {
                return Ok(());
            }
        }
        // The script hangs (a slow closure): wait until the engine gives up.
        while !ctx.signals.control_done.load(Ordering::Relaxed) {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        Ok(())
    });
    let s = run(p, false, &log);
    match s.reason {
        StopReason::Underrun { ms } => assert!((50..60).contains(&ms), "{ms} ms"),
        r => panic!("expected an underrun stop, got {r}"),
    }
    assert!(s.counters.underruns >= 50);
    let l = read_log(&log);
    l.assert_complete();
    // Braking through the underrun and the stop ramp are jerk-limited
    // (limits.stop_jerk = 2000 m/s³ = 2e6 mm/s³, which the logged positions'
    // third difference meets; the margin is for the sine's own jerk).
    assert!(l.max_jerk(2) < 2.5e6, "jerk {} mm/s³", l.max_jerk(2));
}

#[test]
fn interrupt_mid_run_ramps_to_rest_and_keeps_the_log() {
    let log = tmp("sigint.csv");
    let model = RobotModel::default_model();
    let backend = Box::new(KinematicBackend::new(&model, model.home_joints()));
    let mut opts = RunOptions::new(&model);
    opts.realtime = false;
    opts.log_path = Some(log.clone());
    let h = start(&model, backend, opts, producer(10.0, 0.01, 2.0, |_| None)).unwrap();
    while h.status.read().t < 0.6 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    h.interrupt();
    let s = h.join();
    assert_eq!(s.reason, StopReason::Interrupted);
    assert!(s.duration < 2.0, "stopped promptly: {}", s.duration);
    // Every tick is in the lateness histogram, however late.
    let h = s.timing.lateness_histogram;
    assert_eq!(h.iter().sum::<u64>(), s.ticks, "{h:?}");
    let l = read_log(&log);
    l.assert_complete();
    let stopping = (0..l.len())
        .filter(|i| l.flags[*i].intersects(TickFlags::STOPPING))
        .count();
    assert!(stopping > 0, "a stop ramp ran");
    // The ramp is jerk-limited (limits.stop_jerk = 2000 m/s³ = 2e6 mm/s³,
    // which the logged positions' third difference meets, as do holds and
    // rejoins on a stutter), and the sine before it is smooth.
    assert!(l.max_jerk(2) < 2.5e6, "jerk {} mm/s³", l.max_jerk(2));
}

#[test]
fn out_of_reach_pose_is_never_commanded() {
    let log = tmp("reach.csv");
    // At t = 0.5 s the script asks for z + 150 mm: beyond the legs' reach.
    let s = run(
        producer(2.0, 0.01, 2.0, |t| {
            (t >= 0.5).then_some([0.0, 0.0, 0.15, 0.0, 0.0, 0.0])
        }),
        true,
        &log,
    );
    match s.reason {
        StopReason::Unreachable { t, .. } => assert!((t - 0.5).abs() < 1e-9, "t = {t}"),
        r => panic!("expected unreachable, got {r}"),
    }
    let l = read_log(&log);
    l.assert_complete();
    for i in 0..l.len() {
        assert!(
            l.setpoint[2][i] < 30.0,
            "row {i} commanded z {}",
            l.setpoint[2][i]
        );
    }
}

#[test]
fn nan_from_the_script_stops_the_run() {
    let log = tmp("nan.csv");
    let s = run(
        producer(2.0, 0.01, 2.0, |t| (t >= 0.8).then_some([f64::NAN; 6])),
        true,
        &log,
    );
    match s.reason {
        StopReason::NonFinite { t, .. } => assert!((t - 0.8).abs() < 1e-9),
        r => panic!("expected NaN stop, got {r}"),
    }
    let l = read_log(&log);
    l.assert_complete();
    for i in 0..l.len() {
        for a in 0..6 {
            assert!(l.setpoint[a][i].is_finite());
        }
    }
}

#[test]
fn pause_brakes_to_rest_and_resume_goes_on() {
    let log = tmp("pause.csv");
    let model = RobotModel::default_model();
    let backend = Box::new(KinematicBackend::new(&model, model.home_joints()));
    let mut opts = RunOptions::new(&model);
    opts.realtime = false;
    opts.log_path = Some(log.clone());
    let h = start(&model, backend, opts, producer(1.5, 0.01, 2.0, |_| None)).unwrap();
    while h.status.read().t < 0.6 {
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    h.pause();
    std::thread::sleep(std::time::Duration::from_millis(400));
    let held = h.status.read();
    assert_eq!(held.underruns, 0, "a pause is no underrun");
    assert_eq!(held.phase.name(), "paused", "the status says so");
    h.resume();
    // 0.9 s of motion is left: 50 ms later it is still playing (an 18×
    // margin for a loaded machine's sleep).
    std::thread::sleep(std::time::Duration::from_millis(50));
    assert_eq!(h.status.read().phase.name(), "track", "resumed");
    let s = h.join();
    assert_eq!(s.reason, StopReason::EndOfScript, "{s}");
    assert_eq!(s.counters.underruns, 0);
    let l = read_log(&log);
    l.assert_complete();
    let paused: Vec<usize> = (0..l.len())
        .filter(|i| l.flags[*i].intersects(TickFlags::PAUSED))
        .collect();
    assert!(paused.len() > 300, "{} paused ticks", paused.len());
    // At rest by the end of the pause, reached with bounded jerk.
    let last = *paused.last().unwrap();
    let z = |i: usize| l.setpoint[2][i];
    assert!((z(last) - z(last - 1)).abs() < 1e-9, "at rest while paused");
    let jerk = (paused[0]..=last)
        .map(|i| ((z(i) - 3.0 * z(i - 1) + 3.0 * z(i - 2) - z(i - 3)) / 1e-9).abs())
        .fold(0.0, f64::max);
    assert!(jerk < 2.5e6, "jerk {jerk} mm/s³");
    // The whole motion still played: the run is longer by the pause.
    assert!(s.duration > 1.5 + 0.3, "duration {}", s.duration);
}

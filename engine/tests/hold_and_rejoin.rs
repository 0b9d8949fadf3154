//! Underruns and pauses while the platform moves. The [`Controller`] is driven
//! tick by tick on the kinematic backend and the pose stream is fed by hand,
//! one setpoint per tick, so a gap in the stream lasts exactly as many ticks
//! as asked. Through every gap the commanded pose must stay jerk-limited: it
//! brakes on the hold ramp, rejoins the stream on the offset blend, and then
//! follows the stream exactly again.

use engine::backend::{Backend, KinematicBackend};
use engine::control::{ControlConfig, Controller, Counters, StopReason};
use engine::log::{TickFlags, TickRecord};
use engine::pose::State;
use engine::robot::RobotModel;
use engine::signals::Signals;
use engine::status::StatusCell;
use engine::stream::{pose_stream, queued, Setpoint, SP_END};
use ringbuf::traits::Producer;
use std::sync::atomic::Ordering;

const DT: f64 = 1e-3;

/// Amplitudes of the test motion: z (m) and roll (rad).
const Z_AMP: f64 = 0.01;
const ROLL_AMP: f64 = 0.05;

/// Something that happens to the stream when the script reaches a sample.
#[derive(Clone, Copy, Debug)]
enum Event {
    /// The script thread stutters: no setpoint for `ticks` ticks.
    Gap { at: usize, ticks: usize },
    /// The operator pauses for `ticks` ticks.
    Pause { at: usize, ticks: usize },
}

impl Event {
    fn at(&self) -> usize {
        match *self {
            Event::Gap { at, .. } | Event::Pause { at, .. } => at,
        }
    }

    fn ticks(&self) -> usize {
        match *self {
            Event::Gap { ticks, .. } | Event::Pause { ticks, .. } => ticks,
        }
    }
}

struct Run {
    model: RobotModel,
    /// Frequency of the motion (Hz).
    f: f64,
    recs: Vec<TickRecord>,
    reason: Option<StopReason>,
    counters: Counters,
    /// Per event: the index in `recs` of its first tick and of the first tick after it.
    spans: Vec<(usize, usize)>,
    /// Per tick: the duration of the rejoin in progress (s).
    rejoin: Vec<Option<f64>>,
}

/// Sample `k` of the motion (the script's time is `k` ms): z = A(1 − cos ωt)
/// and roll = B(1 − cos(ωt/2)), with their rates; the last of `n` ends the script.
fn sample(k: usize, n: usize, f: f64) -> Setpoint {
    let t = k as f64 * DT;
    let w = std::f64::consts::TAU * f;
    Setpoint {
        t,
        state: State {
            p: [
                0.0,
                0.0,
                Z_AMP * (1.0 - (w * t).cos()),
                ROLL_AMP * (1.0 - (0.5 * w * t).cos()),
                0.0,
                0.0,
            ],
            v: [
                0.0,
                0.0,
                Z_AMP * w * (w * t).sin(),
                ROLL_AMP * 0.5 * w * (0.5 * w * t).sin(),
                0.0,
                0.0,
            ],
            ..State::default()
        },
        label: 1,
        flags: if k == n { SP_END } else { 0 },
        ..Setpoint::default()
    }
}

/// Runs `duration` s of the motion at `f` Hz through the controller with the
/// `events` (sorted by sample) until the run is over.
fn drive(duration: f64, f: f64, events: &[Event]) -> Run {
    let model = RobotModel::default_model();
    let mut backend = KinematicBackend::new(&model, model.home_joints());
    backend.connect(DT).unwrap();
    backend.arm().unwrap();
    let (mut prod, mut cons) = pose_stream(4);
    let signals = Signals::default();
    let status = StatusCell::default();
    let mut ctl = Controller::new(&model, ControlConfig::from_model(&model));
    let n = (duration / DT).round() as usize;
    let mut next = 0;
    let mut pending = 0;
    let mut active: Option<(Event, usize)> = None;
    let mut recs = Vec::new();
    let mut spans = Vec::new();
    let mut rejoin = Vec::new();
    while !ctl.done() {
        assert!(recs.len() < n + 10_000, "the run ends");
        // An event starts when the controller would take its sample next.
        if active.is_none() && queued(&cons) == 0 {
            if let Some(&e) = events.get(pending) {
                if e.at() == next {
                    active = Some((e, e.ticks()));
                    spans.push((recs.len(), 0));
                    pending += 1;
                }
            }
        }
        let mut gap = false;
        match &mut active {
            Some((e, left)) => {
                match e {
                    Event::Gap { .. } => gap = true,
                    Event::Pause { .. } => signals.paused.store(true, Ordering::Relaxed),
                }
                *left -= 1;
                if *left == 0 {
                    active = None;
                    spans.last_mut().unwrap().1 = recs.len() + 1;
                }
            }
            None => signals.paused.store(false, Ordering::Relaxed),
        }
        if !gap && next <= n && queued(&cons) == 0 && ctl.wants_setpoint() {
            assert!(prod.try_push(sample(next, n, f)).is_ok());
            next += 1;
        }
        recs.push(ctl.tick(&mut backend, &mut cons, &signals, &status, 0.0));
        rejoin.push(ctl.rejoin_duration());
    }
    assert_eq!(spans.len(), events.len(), "every event happened");
    Run {
        model,
        f,
        recs,
        reason: ctl.reason(),
        counters: ctl.counters,
        spans,
        rejoin,
    }
}

impl Run {
    /// The motion's own peak jerk on `axis` (m/s³, rad/s³): A·ω³.
    fn own_jerk(&self, axis: usize) -> f64 {
        let w = std::f64::consts::TAU * self.f;
        match axis {
            2 => Z_AMP * w.powi(3),
            3 => ROLL_AMP * (0.5 * w).powi(3),
            _ => 0.0,
        }
    }

    /// Largest jerk (third difference of the commanded pose) on `axis` over
    /// the ticks `from..to`, as a fraction of what it may be: the rejoin
    /// offset's and the stop ramp's `limits.stop_jerk` on top of the
    /// motion's own jerk (1 % of it for z at 2 Hz, 124 % at 10 Hz).
    fn jerk_ratio(&self, axis: usize, from: usize, to: usize) -> f64 {
        let p = |i: usize| self.recs[i].setpoint[axis];
        (from.max(3)..to)
            .map(|i| ((p(i) - 3.0 * p(i - 1) + 3.0 * p(i - 2) - p(i - 3)) / (DT * DT * DT)).abs())
            .fold(0.0, f64::max)
            / (self.model.limits.stop_jerk[axis] + self.own_jerk(axis))
    }

    /// Largest jerk of the commanded z over the whole run (m/s³).
    fn z_jerk(&self) -> f64 {
        self.jerk_ratio(2, 0, self.recs.len()) * (self.model.limits.stop_jerk[2] + self.own_jerk(2))
    }

    /// Largest distance of the commanded pose from the stream's on `axis` (m, rad).
    fn max_offset(&self, axis: usize) -> f64 {
        self.recs
            .iter()
            .map(|r| (r.setpoint[axis] - r.target[axis]).abs())
            .fold(0.0, f64::max)
    }

    /// The whole run's jerk within the bound, on every axis (and the figures printed).
    fn assert_jerk_bounded(&self) {
        let worst = self.worst_jerk_ratio();
        eprintln!(
            "worst jerk: {worst:.6} of the bound (z: {:.1} m/s³); offset at most {:.3} mm",
            self.z_jerk(),
            self.max_offset(2) * 1e3
        );
        assert!(worst <= JERK_TOLERANCE, "jerk {worst} × the bound");
    }

    /// Largest jerk ratio of the whole run on any axis.
    fn worst_jerk_ratio(&self) -> f64 {
        (0..6)
            .map(|a| self.jerk_ratio(a, 0, self.recs.len()))
            .fold(0.0, f64::max)
    }

    fn exact(&self, i: usize) -> bool {
        let r = &self.recs[i];
        (0..6).all(|a| (r.setpoint[a] - r.target[a]).abs() <= 1e-12)
    }

    fn flagged(&self, i: usize, flag: TickFlags) -> bool {
        self.recs[i].flags.intersects(flag)
    }

    /// After event `e`: the number of rejoin ticks before the commanded pose
    /// is the stream's target again. Asserts that the rejoin ticks are
    /// flagged, that they end within the blend's duration T, and that from
    /// then on, up to the next event or the stop, every tick follows the
    /// stream exactly.
    fn rejoin_ticks(&self, e: usize) -> usize {
        let start = self.spans[e].1;
        let end = self
            .spans
            .get(e + 1)
            .map(|s| s.0)
            .unwrap_or(self.recs.len());
        let end = (start..end)
            .find(|i| self.flagged(*i, TickFlags::STOPPING))
            .unwrap_or(end);
        let back = (start..end)
            .find(|i| self.exact(*i))
            .unwrap_or_else(|| panic!("event {e}: the stream was never rejoined"));
        for i in start..back {
            assert!(
                self.flagged(i, TickFlags::REJOIN),
                "tick {i} rejoins: flagged"
            );
        }
        if back > start {
            // Tick `start + n − 1` commands the offset at n·dt, zero from T on.
            let t_end = self.rejoin[start].expect("a rejoin in progress");
            assert_eq!(
                back - start,
                (t_end / DT).ceil() as usize - 1,
                "T = {t_end}"
            );
            eprintln!("event {e}: rejoin T = {:.2} ms", t_end * 1e3);
        }
        for i in back..end {
            assert!(
                self.exact(i),
                "tick {i}: setpoint {:?} off target {:?} after the rejoin",
                self.recs[i].setpoint,
                self.recs[i].target
            );
            assert!(
                !self.flagged(i, TickFlags::REJOIN),
                "tick {i} follows the stream"
            );
        }
        back - start
    }
}

/// Room for rounding in the jerk ratio (a third difference of positions near
/// 0.01 m carries ~1e-18 m of rounding, ~1e-9 of the limit).
const JERK_TOLERANCE: f64 = 1.0 + 1e-6;

#[test]
fn stutters_in_motion_hold_and_rejoin_with_bounded_jerk() {
    // Gaps of 5, 20 and 40 ms: at full speed up (0.625 s), accelerating
    // (1.06 s) and at full speed down (1.37 s); 65 ms in all, within
    // limits.underrun_timeout (50 ms each) and limits.max_lag (0.5 s).
    let events = [
        Event::Gap { at: 625, ticks: 5 },
        Event::Gap {
            at: 1060,
            ticks: 20,
        },
        Event::Gap {
            at: 1370,
            ticks: 40,
        },
    ];
    let run = drive(2.0, 2.0, &events);
    assert_eq!(run.reason, Some(StopReason::EndOfScript), "the run goes on");
    assert_eq!(run.counters.underruns, 65);
    for (e, &(from, to)) in run.spans.iter().enumerate() {
        for i in from..to {
            assert!(
                run.flagged(i, TickFlags::UNDERRUN),
                "event {e}: tick {i} underruns"
            );
        }
        // The platform was moving when the stream stopped.
        let v = (run.recs[from - 1].setpoint[2] - run.recs[from - 2].setpoint[2]) / DT;
        assert!(v.abs() > 0.03, "event {e}: z speed {v} m/s");
    }
    for (e, event) in events.iter().enumerate() {
        let ticks = run.rejoin_ticks(e);
        eprintln!(
            "gap of {} ms: rejoined in {ticks} ms, z jerk {:.6} of the bound",
            event.ticks(),
            run.jerk_ratio(2, run.spans[e].0, run.spans[e].1 + ticks + 3)
        );
        assert!(ticks > 0 && ticks < 150, "event {e}: {ticks} ticks");
    }
    run.assert_jerk_bounded();
}

#[test]
fn a_gap_during_a_rejoin_holds_again_from_where_it_is() {
    // 30 ms without data, 8 ms back (the blend has started), 10 ms without.
    let events = [
        Event::Gap { at: 640, ticks: 30 },
        Event::Gap { at: 648, ticks: 10 },
    ];
    let run = drive(1.5, 2.0, &events);
    assert_eq!(run.reason, Some(StopReason::EndOfScript));
    assert_eq!(run.counters.underruns, 40);
    let (_, back) = run.spans[0];
    for i in back..back + 8 {
        assert!(run.flagged(i, TickFlags::REJOIN), "tick {i} rejoins");
    }
    run.rejoin_ticks(1);
    run.assert_jerk_bounded();
}

#[test]
fn pause_and_resume_in_motion_stay_jerk_limited() {
    // Pause at full speed for 150 ms, then at full acceleration for 10 ms
    // (resumed before the ramp reached rest).
    let events = [
        Event::Pause {
            at: 625,
            ticks: 150,
        },
        Event::Pause {
            at: 1000,
            ticks: 10,
        },
    ];
    let run = drive(1.5, 2.0, &events);
    assert_eq!(run.reason, Some(StopReason::EndOfScript));
    assert_eq!(run.counters.underruns, 0, "a pause is no underrun");
    let (from, to) = run.spans[0];
    assert!(run.flagged(from, TickFlags::PAUSED) && run.flagged(to - 1, TickFlags::PAUSED));
    let z = |i: usize| run.recs[i].setpoint[2];
    assert_eq!(z(to - 1), z(to - 2), "at rest by the end of the pause");
    for (e, event) in events.iter().enumerate() {
        let ticks = run.rejoin_ticks(e);
        eprintln!("pause of {} ms: rejoined in {ticks} ms", event.ticks());
        assert!(ticks > 0 && ticks < 150, "event {e}: {ticks} ticks");
    }
    run.assert_jerk_bounded();
}

#[test]
fn a_gap_longer_than_the_timeout_stops_on_the_hold_ramp() {
    let events = [Event::Gap {
        at: 625,
        ticks: 500,
    }];
    let run = drive(2.0, 2.0, &events);
    // The first underrun tick past limits.underrun_timeout (50 ms) stops the run.
    let timeout_ms = (run.model.limits.underrun_timeout * 1e3).round() as u32;
    let ms = match run.reason {
        Some(StopReason::Underrun { ms }) => ms,
        r => panic!("expected an underrun stop, got {r:?}"),
    };
    assert_eq!(ms, timeout_ms + 1);
    let (from, _) = run.spans[0];
    let stop = (from..run.recs.len())
        .find(|i| run.flagged(*i, TickFlags::STOPPING))
        .expect("a stop ramp");
    assert_eq!(stop - from, ms as usize - 1, "the stop starts on that tick");
    assert!(run.flagged(stop, TickFlags::UNDERRUN));
    assert_eq!(run.counters.underruns, ms as u64);
    run.assert_jerk_bounded();
    // It comes to rest and stays there.
    let last = run.recs.len() - 1;
    assert_eq!(run.recs[last].setpoint, run.recs[last - 1].setpoint);
}

#[test]
fn stutters_in_a_fast_motion_stay_jerk_limited() {
    // z ±10 mm at 10 Hz (B3: 0.63 m/s, 39 m/s², more than
    // limits.stop_acceleration) with gaps of 5, 20 and 40 ms: at full speed
    // up, braking hard, and at speed down while accelerating.
    let events = [
        Event::Gap { at: 525, ticks: 5 },
        Event::Gap {
            at: 1040,
            ticks: 20,
        },
        Event::Gap {
            at: 1262,
            ticks: 40,
        },
    ];
    let run = drive(1.5, 10.0, &events);
    assert_eq!(run.reason, Some(StopReason::EndOfScript));
    assert_eq!(run.counters.underruns, 65);
    assert_eq!(run.counters.rejected, 0, "every commanded pose reachable");
    // Within the filter's limits all along, but for the motion's own start:
    // from rest, 1 − cos at 10 Hz jumps to 39 m/s² at once, a jerk of
    // 39 m/s² per tick, beyond limits.jerk (the dry run would refuse it),
    // which the filter limits until it has caught up, well before the
    // first gap.
    let clamped: Vec<usize> = (0..run.recs.len())
        .filter(|i| run.flagged(*i, TickFlags::CLAMP_VEL | TickFlags::CLAMP_ACC))
        .collect();
    assert!(!clamped.is_empty() && clamped[0] < 3, "{clamped:?}");
    assert!(clamped.windows(2).all(|w| w[1] == w[0] + 1), "{clamped:?}");
    assert!(*clamped.last().unwrap() < run.spans[0].0, "{clamped:?}");
    assert_eq!(run.counters.clamps, clamped.len() as u64);
    for (e, event) in events.iter().enumerate() {
        let ticks = run.rejoin_ticks(e);
        eprintln!("gap of {} ms: rejoined in {ticks} ms", event.ticks());
        assert!(ticks > 0 && ticks < 300, "event {e}: {ticks} ticks");
    }
    // The start-up the filter limited keeps limits.jerk; from its end on,
    // the jerk is the motion's own plus at most stop_jerk.
    let settled = clamped.last().unwrap() + 1;
    for axis in 0..6 {
        let lim = run.model.limits.jerk[axis];
        let bound = run.model.limits.stop_jerk[axis] + run.own_jerk(axis);
        let start = run.jerk_ratio(axis, 0, settled + 3) * bound / lim;
        assert!(
            start <= JERK_TOLERANCE,
            "axis {axis}: start-up jerk {start} × limits.jerk"
        );
        let rest = run.jerk_ratio(axis, settled + 3, run.recs.len());
        assert!(
            rest <= JERK_TOLERANCE,
            "axis {axis}: jerk {rest} × the bound"
        );
    }
}

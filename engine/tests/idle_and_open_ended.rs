//! An interactive run's two rules, tick by tick on the kinematic backend:
//! a producer that says it is idle (`SP_IDLE`) is held at rest for as long
//! as it likes, with no underrun; and an open-ended run holds and rejoins
//! through a gap of any length instead of ending. A jog from the idle hold
//! is the control thread's own motion.

use engine::backend::{Backend, KinematicBackend};
use engine::control::{ControlConfig, Controller, StopReason};
use engine::log::{TickFlags, TickRecord};
use engine::robot::RobotModel;
use engine::signals::Signals;
use engine::status::StatusCell;
use engine::stream::{pose_stream, Setpoint, SetpointConsumer, SetpointProducer, SP_END, SP_IDLE};
use ringbuf::traits::Producer;
use std::sync::atomic::Ordering;

const DT: f64 = 1e-3;

struct Rig {
    model: RobotModel,
    backend: KinematicBackend,
    prod: SetpointProducer,
    cons: SetpointConsumer,
    signals: Signals,
    status: StatusCell,
    ctl: Controller,
    recs: Vec<TickRecord>,
}

impl Rig {
    fn new(open_ended: bool) -> Rig {
        let model = RobotModel::default_model();
        let mut backend = KinematicBackend::new(&model, model.home_joints());
        backend.connect(DT).unwrap();
        backend.arm().unwrap();
        let (prod, cons) = pose_stream(4);
        let mut cfg = ControlConfig::from_model(&model);
        cfg.open_ended = open_ended;
        let ctl = Controller::new(&model, cfg);
        Rig {
            model,
            backend,
            prod,
            cons,
            signals: Signals::default(),
            status: StatusCell::default(),
            ctl,
            recs: Vec::new(),
        }
    }

    /// One tick, after pushing `sp` (if any).
    fn tick(&mut self, sp: Option<Setpoint>) -> TickRecord {
        if let Some(sp) = sp {
            assert!(self.prod.try_push(sp).is_ok());
        }
        let r = self.ctl.tick(
            &mut self.backend,
            &mut self.cons,
            &self.signals,
            &self.status,
            0.0,
        );
        self.recs.push(r);
        r
    }

    /// A 5 mm, 1 Hz z motion from rest to rest (1 − cos), sample `k` of `n`.
    fn sample(k: usize, n: usize, flags: u8) -> Setpoint {
        let w = std::f64::consts::TAU / (n as f64 * DT);
        let t = k as f64 * DT;
        let mut sp = Setpoint {
            t,
            flags,
            ..Setpoint::default()
        };
        sp.state.p[2] = 0.0025 * (1.0 - (w * t).cos());
        sp.state.v[2] = 0.0025 * w * (w * t).sin();
        sp.state.a[2] = 0.0025 * w * w * (w * t).cos();
        sp
    }

    fn count(&self, flag: TickFlags) -> usize {
        self.recs
            .iter()
            .filter(|r| r.flags.intersects(flag))
            .count()
    }
}

#[test]
fn an_idle_producer_is_held_without_underruns_and_the_next_motion_follows_at_once() {
    let mut r = Rig::new(false);
    r.tick(Some(Setpoint {
        flags: SP_IDLE,
        ..Setpoint::default()
    }));
    // Two seconds of nothing: far beyond the underrun timeout (50 ms).
    for _ in 0..2000 {
        let rec = r.tick(None);
        assert_eq!(rec.setpoint, [0.0; 6]);
    }
    assert_eq!(r.ctl.counters.underruns, 0);
    assert!(
        r.ctl.reason().is_none(),
        "still running: {:?}",
        r.ctl.reason()
    );
    assert!(r.count(TickFlags::IDLE) >= 2000);
    // A motion: its first setpoint is commanded on the tick it arrives.
    let n = 1000;
    let first = Rig::sample(1, n, 0);
    let rec = r.tick(Some(first));
    assert_eq!(rec.setpoint, first.state.p, "no latency, no blend");
    for k in 2..=n {
        let rec = r.tick(Some(Rig::sample(k, n, if k == n { SP_END } else { 0 })));
        assert_eq!(rec.setpoint, rec.target, "tick {k}: passed exactly");
    }
    while !r.ctl.done() {
        r.tick(None);
    }
    assert_eq!(r.ctl.reason(), Some(StopReason::EndOfScript));
    assert_eq!(r.ctl.counters.underruns, 0);
}

#[test]
fn an_open_ended_run_holds_through_a_long_gap_and_rejoins() {
    for open_ended in [false, true] {
        let mut r = Rig::new(open_ended);
        let n = 1000;
        for k in 0..300 {
            r.tick(Some(Rig::sample(k, n, 0)));
        }
        // The script thread stalls for 0.5 s while the platform moves.
        for _ in 0..500 {
            r.tick(None);
        }
        if !open_ended {
            assert!(
                matches!(r.ctl.reason(), Some(StopReason::Underrun { .. })),
                "a plain run stops: {:?}",
                r.ctl.reason()
            );
            continue;
        }
        assert!(r.ctl.reason().is_none(), "{:?}", r.ctl.reason());
        assert_eq!(r.count(TickFlags::UNDERRUN), 500, "counted, every tick");
        for k in 300..=n {
            r.tick(Some(Rig::sample(k, n, if k == n { SP_END } else { 0 })));
        }
        assert!(r.count(TickFlags::REJOIN) > 0, "rejoined the stream");
        while !r.ctl.done() {
            r.tick(None);
        }
        assert_eq!(r.ctl.reason(), Some(StopReason::EndOfScript));
        // Through the hold and the rejoin within the stop limits' jerk.
        let j = r.model.limits.stop_jerk[2] * DT.powi(3) * 1.05 + 1e-12;
        let z: Vec<f64> = r.recs.iter().map(|r| r.setpoint[2]).collect();
        for k in 3..z.len() {
            let d3 = (z[k] - 3.0 * z[k - 1] + 3.0 * z[k - 2] - z[k - 3]).abs();
            assert!(d3 <= j, "tick {k}: {d3} > {j}");
        }
    }
}

#[test]
fn a_jog_starts_only_from_the_idle_hold_and_ends_where_the_cell_says() {
    let mut r = Rig::new(true);
    let n = 500;
    // A jog command while a motion plays waits; stale, it is dropped.
    r.signals.jog.command([0.02, 0.0, 0.0, 0.0, 0.0, 0.0]);
    for k in 0..=n {
        let rec = r.tick(Some(Rig::sample(k, n, if k == n { SP_IDLE } else { 0 })));
        assert!(
            !rec.flags.intersects(TickFlags::JOG),
            "no jog while the stream plays"
        );
    }
    for _ in 0..200 {
        let rec = r.tick(None);
        assert!(
            !rec.flags.intersects(TickFlags::JOG),
            "a command older than its lease is none"
        );
    }
    // A fresh one from the idle hold: the control thread makes the motion.
    r.signals.jog.command([0.02, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let rec = r.tick(None);
    assert!(rec.flags.intersects(TickFlags::JOG));
    assert!(r.signals.jog.active());
    r.signals.paused.store(true, Ordering::Relaxed);
    // A pause brakes the jog on its own profile; it ends, and is told.
    for _ in 0..1000 {
        r.tick(None);
    }
    assert!(!r.signals.jog.active());
    assert_eq!(r.signals.jog.ended(), 1);
    let rest = r.signals.jog.rest();
    let last = r.recs.last().unwrap();
    assert_eq!(rest, last.setpoint, "the cell says where it rested");
    assert!(rest[0] > 0.0 && rest[0] < 0.001, "{rest:?}");
    assert_eq!(r.ctl.counters.underruns, 0);
}

/// The control thread stamps each setpoint it takes from the stream on the
/// run's take clock (what a live producer times its pushes by), and none
/// while it holds through a gap of an open-ended run (each tick counted
/// as an underrun); the stream back, it is taken and stamped again.
#[test]
fn each_take_is_stamped_on_the_take_clock_and_a_hold_stamps_none() {
    use engine::clock::now_ns;
    use engine::stream::queued;
    let mut r = Rig::new(true);
    let n = 1000;
    for k in 0..100 {
        r.tick(Some(Rig::sample(k, n, 0)));
    }
    let pushed = 100;
    let took = r.signals.takes.last(pushed, now_ns()).expect("stamped");
    assert_eq!(took.taken, pushed - queued(&r.cons) as u64);
    let underruns = r.ctl.counters.underruns;
    for _ in 0..20 {
        r.tick(None);
    }
    assert_eq!(r.ctl.counters.underruns, underruns + 20, "held, counted");
    let held = r.signals.takes.last(pushed, now_ns()).unwrap();
    assert_eq!(held.taken, took.taken, "nothing taken while held");
    // Within the clock's 1 µs grain: the same take.
    assert!((held.at_ns - took.at_ns).abs() < 1_000, "{held:?} {took:?}");
    r.tick(Some(Rig::sample(100, n, 0)));
    let back = r.signals.takes.last(pushed + 1, now_ns()).unwrap();
    assert_eq!(back.taken, pushed + 1 - queued(&r.cons) as u64);
    assert!(back.at_ns > took.at_ns);
}

//! The 1 kHz tick never allocates: a counting global allocator watches
//! 10 000 ticks of the control loop on the kinematic backend, through every
//! stage (read, take, filter, IK with velocity references, the `full`
//! feed-forward's inverse dynamics, write, FK estimate, record), including a pause in motion (the hold ramp) and the
//! rejoin after it, a stop ramp and the hold after that.

use engine::backend::{Backend, KinematicBackend};
use engine::control::{ControlConfig, ControlMode, Controller};
use engine::log::TickFlags;
use engine::pose::State;
use engine::robot::RobotModel;
use engine::signals::Signals;
use engine::status::StatusCell;
use engine::stream::{pose_stream, Setpoint, SP_END};
use ringbuf::traits::Producer;
use std::sync::atomic::Ordering;

#[global_allocator]
static ALLOC: testkit::CountingAlloc = testkit::CountingAlloc;

#[test]
fn ten_thousand_ticks_allocate_nothing() {
    let model = RobotModel::default_model().with_payload(1.2);
    let mut backend = KinematicBackend::new(&model, model.reference_home());
    backend.connect(1e-3).unwrap();
    backend.arm().unwrap();
    let n = 10_000;
    let (mut prod, mut cons) = pose_stream(n + 10);
    for k in 0..n {
        // The first 1.2 s hold home: the tare (settle, average, estimate).
        let t = (k as f64 * 1e-3 - 1.2).max(0.0);
        let w = std::f64::consts::TAU * 2.0;
        let mut sp = Setpoint {
            t,
            state: State {
                p: [
                    0.0,
                    0.0,
                    0.01 * (1.0 - (w * t).cos()),
                    0.05 * (1.0 - (w * t).cos()),
                    0.0,
                    0.0,
                ],
                v: [
                    0.0,
                    0.0,
                    0.01 * w * (w * t).sin(),
                    0.05 * w * (w * t).sin(),
                    0.0,
                    0.0,
                ],
                a: [
                    0.0,
                    0.0,
                    0.01 * w * w * (w * t).cos(),
                    0.05 * w * w * (w * t).cos(),
                    0.0,
                    0.0,
                ],
            },
            label: 1,
            ..Setpoint::default()
        };
        if k == n - 3000 {
            sp.flags |= SP_END;
        }
        assert!(prod.try_push(sp).is_ok());
    }
    let signals = Signals::default();
    let status = StatusCell::default();
    // Brake-ahead on: every tick also runs the stop ramp to rest and its IK.
    // The full feed-forward: one inverse dynamics per tick.
    // `--payload auto`: the tare's estimate into the feed-forward's model.
    let cfg = ControlConfig {
        brake_ahead: true,
        mode: ControlMode::Full,
        payload_auto: true,
        ..ControlConfig::from_model(&model)
    };
    let mut ctl = Controller::new(&model, cfg);
    let mut sum = 0.0;
    let mut ff: f64 = 0.0;
    let mut flags = TickFlags::NONE;

    let (ticks, alloc) = testkit::count_allocations(|| {
        let mut ticks = 0;
        while ticks < n {
            // A pause at t ≈ 3.1 s (1.9 s into the motion), in motion: the hold ramp, then the rejoin.
            signals
                .paused
                .store((3000..3100).contains(&ticks), Ordering::Relaxed);
            let rec = ctl.tick(&mut backend, &mut cons, &signals, &status, 0.0);
            sum += rec.q_ref[2];
            ff = rec.i_ff.iter().fold(ff, |m, i| m.max(i.abs()));
            flags |= rec.flags;
            ticks += 1;
            if ctl.done() {
                break;
            }
        }
        ticks
    });

    assert!(sum.is_finite());
    assert!(ff > 0.1, "the feed-forward ran ({ff} A)");
    assert!(
        ticks >= 7000,
        "the loop ran through the motion ({ticks} ticks)"
    );
    assert!(ctl.done(), "the stop ramp and the hold ran too");
    assert!(flags.intersects(TickFlags::PAUSED), "the hold ramp ran");
    assert!(flags.intersects(TickFlags::REJOIN), "the rejoin ran");
    assert!(
        matches!(signals.tare.get(), engine::tare::TareState::Done(_)),
        "the tare ran: {:?}",
        signals.tare.get()
    );
    assert_eq!(alloc.count, 0, "allocations on the 1 kHz path");
}

//! The controller's feed-forward on the simulator (`--control pd|gravity|full`):
//! the engine's `Controller` drives the simulated platform through the stages
//! of a real run, with the robot gains, and the true pose is compared with
//! the target of the previous tick (as the run's errors are).

// Per-axis loops over parallel fixed-size arrays read best as index loops.
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use engine::control::ControlMode;
use engine::log::{TickFlags, TickRecord};
use engine::motion::{Motion, SineSpec};
use engine::robot::RobotModel;
use sim::SimConfig;

/// Every tick of `motion` through a controller in `mode` on the simulator;
/// the records of the ticks that tracked the stream.
fn run(model: &RobotModel, motion: &Motion, mode: ControlMode) -> Vec<TickRecord> {
    run_on(model, model, motion, mode)
}

/// [`run`] with the controller's model `model` and the simulator's `machine`
/// (a model error the controller does not know).
fn run_on(
    model: &RobotModel,
    machine: &RobotModel,
    motion: &Motion,
    mode: ControlMode,
) -> Vec<TickRecord> {
    let mut sim = simulator(
        machine,
        SimConfig {
            gravity: machine.gravity,
            ..SimConfig::default()
        },
    );
    controlled(model, &mut sim, motion, mode)
}

/// Worst |true − previous target| per axis (m, rad) over the ticks that
/// tracked the stream from `from` s on.
fn worst_error(recs: &[TickRecord], from: f64) -> [f64; 6] {
    let own = TickFlags::APPROACH | TickFlags::STOPPING | TickFlags::HOLD;
    let mut worst = [0.0f64; 6];
    for w in recs.windows(2) {
        let (prev, r) = (&w[0], &w[1]);
        if r.flags.intersects(own) || prev.flags.intersects(own) || r.t < from {
            continue;
        }
        for i in 0..6 {
            worst[i] = worst[i].max((r.true_pose[i] - prev.target[i]).abs());
        }
    }
    worst
}

/// RMS |true − previous target| per axis (m, rad) over the ticks that
/// tracked the stream.
fn rms_error(recs: &[TickRecord]) -> [f64; 6] {
    let own = TickFlags::APPROACH | TickFlags::STOPPING | TickFlags::HOLD;
    let (mut sum, mut n) = ([0.0f64; 6], 0usize);
    for w in recs.windows(2) {
        let (prev, r) = (&w[0], &w[1]);
        if r.flags.intersects(own) || prev.flags.intersects(own) {
            continue;
        }
        for i in 0..6 {
            sum[i] += (r.true_pose[i] - prev.target[i]).powi(2);
        }
        n += 1;
    }
    sum.map(|s| (s / n.max(1) as f64).sqrt())
}

/// B1's x segment with 1.2 kg carried while the controller is told 0.9 kg:
/// the inertial force the model misses excites the x–pitch mode. The
/// description's default gains (`stiff`) keep x within the bar
/// (3 mm RMS); the paper's robot set, on a mode at 2.2 Hz with ζ 0.09,
/// lets it grow several times larger.
#[test]
fn stiff_gains_hold_the_b1_x_sine_under_a_payload_error() {
    let motion = Motion::sine(SineSpec {
        axis: 0,
        amplitude: 0.020,
        freq: 2.0,
        duration: 1.5,
        ramp: 0.5,
        ..SineSpec::default()
    });
    let machine = RobotModel::default_model().with_payload(1.2);
    let stiff = RobotModel::default_model().with_payload(0.9);
    let robot = paper_robot().with_payload(0.9);
    assert_eq!(stiff.gains, stiff.gain_sets["stiff"], "the default set");
    let e_stiff = rms_error(&run_on(&stiff, &machine, &motion, ControlMode::Full));
    let e_robot = rms_error(&run_on(&robot, &machine, &motion, ControlMode::Full));
    println!(
        "payload 0.9 kg given, 1.2 kg carried: x RMS {:.3} mm (stiff), {:.3} mm (robot)",
        e_stiff[0] * 1e3,
        e_robot[0] * 1e3
    );
    assert!(e_stiff[0] < 3e-3, "stiff: x {:.3} mm", e_stiff[0] * 1e3);
    assert!(
        e_robot[0] > 2.0 * e_stiff[0],
        "robot {:.3} mm against stiff {:.3} mm",
        e_robot[0] * 1e3,
        e_stiff[0] * 1e3
    );
}

/// B1's x segment at 1.2 kg (`stdlib/paper.rhai`: ±20 mm, 2 Hz, 3 s, 0.5 s ramps).
#[test]
fn full_feed_forward_tracks_the_b1_x_sine_where_the_pd_swings() {
    let model = paper_robot().with_payload(1.2);
    let motion = Motion::sine(SineSpec {
        axis: 0,
        amplitude: 0.020,
        freq: 2.0,
        duration: 1.5,
        ramp: 0.5,
        ..SineSpec::default()
    });
    let mut results = Vec::new();
    for mode in [ControlMode::Pd, ControlMode::Gravity, ControlMode::Full] {
        let recs = run(&model, &motion, mode);
        let e = worst_error(&recs, 0.0);
        let peak_ff = recs
            .iter()
            .flat_map(|r| r.i_ff.iter())
            .fold(0.0f64, |m, i| m.max(i.abs()));
        let bounded = recs
            .iter()
            .filter(|r| r.flags.intersects(TickFlags::FF_BOUNDED))
            .count();
        println!(
            "{mode:>7}: worst x {:.3} mm, y {:.3} mm, z {:.3} mm, roll {:.3}°, pitch {:.3}°, yaw {:.3}°; peak i_ff {peak_ff:.2} A, bounded on {bounded} ticks",
            e[0] * 1e3,
            e[1] * 1e3,
            e[2] * 1e3,
            e[3].to_degrees(),
            e[4].to_degrees(),
            e[5].to_degrees()
        );
        assert_eq!(
            bounded, 0,
            "{mode}: the feed-forward stayed within its bound"
        );
        results.push(e);
    }
    let (pd, full) = (results[0], results[2]);
    // The PD alone swings tens of millimetres on the 2.4 Hz x–pitch mode.
    assert!(pd[0] > 0.010, "pd: x {:.3} mm", pd[0] * 1e3);
    // The closed chain's inverse dynamics removes that: every axis within
    // the bar (1 mm, 0.3°).
    for i in 0..3 {
        assert!(full[i] < 1e-3, "full: axis {i} {:.3} mm", full[i] * 1e3);
    }
    for i in 3..6 {
        assert!(
            full[i] < 0.3f64.to_radians(),
            "full: axis {i} {:.3}°",
            full[i].to_degrees()
        );
    }
    assert!(full[0] < pd[0] / 20.0);
}

/// At home with 1.2 kg: the PD alone sags under the weight, gravity
/// compensation holds the platform where it should be.
#[test]
fn gravity_compensation_removes_the_static_sag() {
    let model = paper_robot().with_payload(1.2);
    let motion = Motion::sine(SineSpec {
        axis: 2,
        amplitude: 0.0,
        freq: 1.0,
        duration: 1.0,
        ramp: 0.0,
        ..SineSpec::default()
    });
    let mut sag = Vec::new();
    for mode in [ControlMode::Pd, ControlMode::Gravity, ControlMode::Full] {
        let recs = run(&model, &motion, mode);
        // After 0.8 s the sway has settled (ζ ≈ 0.08 at 2.4 Hz: e^-1 in 0.8 s for pd;
        // with compensation nothing moves in the first place).
        let e = worst_error(&recs, 0.8);
        println!("{mode:>7}: sag {:.4} mm", e[2] * 1e3);
        sag.push(e[2]);
    }
    assert!(
        sag[0] > 3e-3,
        "pd sags millimetres ({:.3} mm)",
        sag[0] * 1e3
    );
    assert!(sag[1] < 1e-4, "gravity: {:.4} mm", sag[1] * 1e3);
    assert!(sag[2] < 1e-4, "full: {:.4} mm", sag[2] * 1e3);
}

//! A preview of benchmark B1 on the simulator, without the engine loop:
//! joint references from the engine's IK of the B1 poses (velocity references
//! from its Jacobian) played straight into the backend at 1 kHz, with the
//! robot gains and a 1.2 kg payload. Prints the RMSE of the true pose per
//! axis (over each axis's own run), the joint RMSE of robot leg FR, the peak
//! currents and the worst ball-joint gap.
//!
//! `cargo run --release -p mpscript-sim --example b1_preview [-- SUBSTEPS ITERATIONS]`

use engine::backend::{Backend, BackendState, JointCommand};
use engine::kinematics::{inverse, joint_velocities};
use engine::pose::{coord_rates_to_twist, Pose};
use engine::robot::{RobotModel, NJ};
use sim::{SimBackend, SimConfig};
use std::f64::consts::TAU;
use std::time::Instant;

const PERIOD: f64 = 1e-3;

/// B1: 2 s hold, then per axis 3 s of a 2 Hz sine (±20 mm, ±10°) and 2 s at
/// home. Returns the offset from home, its rate, and the axis running.
fn b1(t: f64) -> ([f64; 6], [f64; 6], Option<usize>) {
    let (mut o, mut d) = ([0.0; 6], [0.0; 6]);
    if t < 2.0 {
        return (o, d, None);
    }
    let axis = ((t - 2.0) / 5.0) as usize;
    if axis > 5 {
        return (o, d, None);
    }
    let local = t - 2.0 - 5.0 * axis as f64;
    if local >= 3.0 {
        return (o, d, None);
    }
    let amp = if axis < 3 { 0.020 } else { 10f64.to_radians() };
    let w = TAU * 2.0;
    o[axis] = amp * (w * local).sin();
    d[axis] = amp * w * (w * local).cos();
    (o, d, Some(axis))
}

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let mut config = SimConfig::default();
    if let [s, i, ..] = args[..] {
        config.substeps = Some(s);
        config.iterations = i;
    }
    let mut model = RobotModel::default_model().with_payload(1.2);
    // The paper's robot gains, as the numbers in docs/simulator.md.
    model.gains = model.gain_sets["robot"];
    let g = model.gains;
    let mut sim = SimBackend::new(&model, config);
    sim.connect(PERIOD).unwrap();
    sim.arm().unwrap();
    let mut s = BackendState::default();
    let n = 32_000;
    let mut sq = [0.0; 6];
    let mut count = [0usize; 6];
    let mut joint_sq = [0.0; 3];
    let mut joint_n = 0usize;
    let mut peak_i = [0.0f64; NJ];
    let mut worst_gap: f64 = 0.0;
    let t0 = Instant::now();
    for k in 0..n {
        let t = k as f64 * PERIOD;
        let (o, d, _) = b1(t);
        let pose = Pose::from_relative(&model.home, o);
        let q = inverse(&model, &pose).expect("B1 poses are reachable");
        let twist = coord_rates_to_twist(&pose.coords(), &d);
        let v = joint_velocities(&model, &pose, &q, &twist);
        sim.write(&JointCommand::track(
            q,
            v,
            g.kp,
            g.kd,
            model.actuator.current_limit,
        ))
        .unwrap();
        sim.read(&mut s).unwrap();
        // Compare with the target at the time the state is measured.
        let (o1, _, axis) = b1(t + PERIOD);
        let target = Pose::from_relative(&model.home, o1);
        let q1 = inverse(&model, &target).unwrap();
        let actual = Pose::from_coords(s.true_pose.unwrap());
        let err = actual.relative(&target);
        if let Some(a) = axis {
            sq[a] += err[a] * err[a];
            count[a] += 1;
        }
        if axis.is_some() {
            for (j, acc) in joint_sq.iter_mut().enumerate() {
                let e = s.q[3 + j] - q1[3 + j];
                *acc += e * e;
            }
            joint_n += 1;
        }
        for (p, i) in peak_i.iter_mut().zip(s.current) {
            *p = p.max(i.abs());
        }
        worst_gap = worst_gap.max(s.closure_gap.unwrap());
    }
    let wall = t0.elapsed().as_secs_f64();
    let rmse: Vec<f64> = (0..6).map(|a| (sq[a] / count[a] as f64).sqrt()).collect();
    println!(
        "B1 preview ({} substeps, {} iterations): 32 s simulated in {wall:.1} s wall",
        sim.substeps(),
        sim.config().iterations
    );
    println!("| axis | x | y | z | mean | roll | pitch | yaw | mean |");
    println!("|---|---|---|---|---|---|---|---|---|");
    let mm: Vec<f64> = rmse[..3].iter().map(|e| e * 1e3).collect();
    let deg: Vec<f64> = rmse[3..].iter().map(|e| e.to_degrees()).collect();
    println!(
        "| RMSE, true pose | {:.1} mm | {:.1} mm | {:.1} mm | {:.1} mm | {:.2}° | {:.2}° | {:.2}° | {:.2}° |",
        mm[0],
        mm[1],
        mm[2],
        mm.iter().sum::<f64>() / 3.0,
        deg[0],
        deg[1],
        deg[2],
        deg.iter().sum::<f64>() / 3.0
    );
    let j: Vec<f64> = joint_sq
        .iter()
        .map(|s| (s / joint_n as f64).sqrt().to_degrees())
        .collect();
    println!(
        "joint RMSE, robot leg FR (during the sines): HAA {:.2}°, HFE {:.2}°, KFE {:.2}°, mean {:.2}°",
        j[0],
        j[1],
        j[2],
        j.iter().sum::<f64>() / 3.0
    );
    println!(
        "peak |current| per joint (A): {:.2?}",
        peak_i
            .iter()
            .map(|i| (i * 100.0).round() / 100.0)
            .collect::<Vec<_>>()
    );
    println!("worst ball-joint gap {:.4} mm", worst_gap * 1e3);
}

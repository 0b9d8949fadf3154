//! Simulator speed and accuracy.
//!
//! - `tick/*`: one control period (1 ms of simulated time: command, all
//!   substeps, measurements) while playing B1-like motion with a 1.2 kg
//!   payload; simulated seconds per wall second = 1 ms / time per tick.
//! - Before the timings, a table over substeps × solver iterations: wall time
//!   per tick and worst ball-joint gap over 3 s of the same motion.
//!
//! `cargo bench -p mpscript-sim --bench sim`

use criterion::{criterion_group, criterion_main, Criterion};
use engine::backend::{Backend, BackendState, JointCommand};
use engine::kinematics::{inverse, joint_velocities};
use engine::pose::{coord_rates_to_twist, Pose};
use engine::robot::{Joints, RobotModel};
use sim::{MotorMode, SimBackend, SimConfig};
use std::f64::consts::TAU;
use std::hint::black_box;
use std::time::{Duration, Instant};

const PERIOD: f64 = 1e-3;

/// 3 s of B1-like references: a 2 Hz sine on each axis in turn for one
/// period (±20 mm, ±10°), ending where it started.
fn references(model: &RobotModel) -> Vec<JointCommand> {
    let g = model.gains;
    let n = 3000;
    (0..n)
        .map(|k| {
            let t = k as f64 * PERIOD;
            let axis = ((t / 0.5) as usize).min(5);
            let amp = if axis < 3 { 0.020 } else { 10f64.to_radians() };
            let w = TAU * 2.0;
            let ph = w * (t - axis as f64 * 0.5);
            let mut o = [0.0; 6];
            let mut d = [0.0; 6];
            o[axis] = amp * ph.sin();
            d[axis] = amp * w * ph.cos();
            let pose = Pose::from_relative(&model.home, o);
            let q: Joints = inverse(model, &pose).expect("B1 poses are reachable");
            let c = pose.coords();
            // Offsets relative to home, home without rotation: rates are the same.
            let twist = coord_rates_to_twist(&c, &d);
            let v = joint_velocities(model, &pose, &q, &twist);
            JointCommand::track(q, v, g.kp, g.kd, model.actuator.current_limit)
        })
        .collect()
}

fn simulator(model: &RobotModel, config: SimConfig) -> SimBackend {
    let mut sim = SimBackend::new(model, config);
    sim.connect(PERIOD).unwrap();
    sim.arm().unwrap();
    sim
}

fn settings() -> Vec<(String, SimConfig)> {
    let mut out = Vec::new();
    for substeps in [10, 5, 4, 2] {
        for iterations in [1, 2, 4] {
            out.push((
                format!("implicit substeps={substeps} iterations={iterations}"),
                SimConfig {
                    substeps: Some(substeps),
                    iterations,
                    ..SimConfig::default()
                },
            ));
        }
    }
    out.push((
        "explicit substeps=10 iterations=1".into(),
        SimConfig {
            motor_mode: MotorMode::Explicit,
            ..SimConfig::default()
        },
    ));
    out
}

/// CPU time of this thread (s), from the scheduler's statistics: the machine
/// is shared, so wall time overstates the cost. `None` where unavailable.
fn thread_cpu_time() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

fn table(model: &RobotModel, refs: &[JointCommand]) {
    println!(
        "\n| setting | wall µs per tick | CPU µs per tick | × real time (CPU) | worst gap (mm) |"
    );
    println!("|---|---|---|---|---|");
    let mut s = BackendState::default();
    for (name, config) in settings() {
        let mut sim = simulator(model, config);
        let mut worst: f64 = 0.0;
        let t0 = Instant::now();
        let c0 = thread_cpu_time();
        for cmd in refs {
            sim.write(cmd).unwrap();
            sim.read(&mut s).unwrap();
            worst = worst.max(s.closure_gap.unwrap());
        }
        let per_tick = t0.elapsed().as_secs_f64() / refs.len() as f64;
        let cpu = match (c0, thread_cpu_time()) {
            (Some(a), Some(b)) => (b - a) / refs.len() as f64,
            _ => per_tick,
        };
        println!(
            "| {name} | {:.0} | {:.0} | {:.1} | {:.4} |",
            per_tick * 1e6,
            cpu * 1e6,
            PERIOD / cpu,
            worst * 1e3
        );
    }
    println!();
}

fn bench(c: &mut Criterion) {
    let mut model = RobotModel::default_model().with_payload(1.2);
    // The paper's robot gains, as the numbers in docs/simulator.md.
    model.gains = model.gain_sets["robot"];
    let refs = references(&model);
    table(&model, &refs);
    let mut group = c.benchmark_group("tick");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_secs(1));
    for (name, config) in [
        (
            "default (implicit, 10 substeps, 1 iteration)",
            SimConfig::default(),
        ),
        (
            "implicit, 5 substeps",
            SimConfig {
                substeps: Some(5),
                ..SimConfig::default()
            },
        ),
    ] {
        let mut sim = simulator(&model, config);
        let mut k = 0;
        let mut s = BackendState::default();
        group.bench_function(name, |b| {
            b.iter(|| {
                sim.write(&refs[k % refs.len()]).unwrap();
                sim.read(&mut s).unwrap();
                k += 1;
                black_box(&s);
            })
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    // No plots: criterion's plotters backend needs system fonts.
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);

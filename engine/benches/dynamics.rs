//! Dynamics timings: `cargo bench -p mpscript-engine --bench dynamics`.
//!
//! The motion states are B1's (the paper's 6-DoF sine sequence: 2 Hz,
//! ±20 mm or ±10° on one axis at a time) with a 1.2 kg payload: 64 states,
//! each axis at eleven phases of its sine, so the branch predictor sees
//! varied input. Timed in the benchmark thread's CPU time
//! (`CLOCK_THREAD_CPUTIME_ID`), which leaves out the time the thread waits
//! for a core on a loaded machine.
//!
//! - `inverse_dynamics`: [`Dynamics::inverse_dynamics`] from pose
//!   coordinates, rates and accelerations (IK and Jacobian included);
//! - `torques_at`: the controller's call, at the IK's joints and Jacobian;
//! - `gravity`: [`Dynamics::gravity`];
//! - `tick/pd`, `tick/full`: one whole [`Controller::tick`] on the kinematic
//!   backend, following a B1-like sine, with the drivers' PD alone and with
//!   the full feed-forward; their difference is the dynamics stage.

use criterion::{criterion_group, criterion_main, Criterion};
use engine::backend::{Backend, KinematicBackend};
use engine::control::{ControlConfig, ControlMode, Controller};
use engine::dynamics::Dynamics;
use engine::kinematics::{inverse_unchecked, jacobian};
use engine::pose::{Coords, Pose};
use engine::robot::{Joints, RobotModel};
use engine::signals::Signals;
use engine::status::StatusCell;
use engine::stream::{pose_stream, Setpoint};
use nalgebra::SMatrix;
use ringbuf::traits::Producer;
use rustix::time::{clock_gettime, ClockId};
use std::f64::consts::TAU;
use std::hint::black_box;
use std::time::Duration;

fn cpu_now() -> Duration {
    let t = clock_gettime(ClockId::ThreadCPUTime);
    Duration::new(t.tv_sec as u64, t.tv_nsec as u32)
}

/// `iters` calls of `f`, timed in thread CPU time.
fn cpu_time<O>(iters: u64, mut f: impl FnMut() -> O) -> Duration {
    let start = cpu_now();
    for _ in 0..iters {
        black_box(f());
    }
    cpu_now() - start
}

/// B1's amplitude on `axis` (m or rad) and its angular frequency (rad/s).
fn b1(axis: usize) -> (f64, f64) {
    let amp = if axis < 3 { 0.020 } else { 10f64.to_radians() };
    (amp, TAU * 2.0)
}

/// Position, rate and acceleration of B1's sine on `axis` at phase `phi`.
fn b1_state(axis: usize, phi: f64) -> (Coords, Coords, Coords) {
    let (amp, w) = b1(axis);
    let (mut p, mut v, mut a) = ([0.0; 6], [0.0; 6], [0.0; 6]);
    p[axis] = amp * phi.sin();
    v[axis] = amp * w * phi.cos();
    a[axis] = -amp * w * w * phi.sin();
    (p, v, a)
}

type State = (Coords, Coords, Coords, Joints, SMatrix<f64, 12, 6>);

fn states(m: &RobotModel) -> Vec<State> {
    (0..64)
        .map(|k| {
            let (p, v, a) = b1_state(k % 6, k as f64 / 64.0 * 11.0 * TAU);
            let pose = Pose::from_relative(&m.home, p);
            let q = inverse_unchecked(m, &pose).expect("B1's poses are reachable");
            let jq = jacobian(m, &pose, &q);
            (p, v, a, q, jq)
        })
        .collect()
}

/// `amp · (1 − cos 2π f t)` (from rest), its rate and acceleration.
fn sine(amp: f64, f: f64, t: f64) -> (f64, f64, f64) {
    let w = TAU * f;
    let (s, c) = (w * t).sin_cos();
    (amp * (1.0 - c), amp * w * s, amp * w * w * c)
}

/// `iters` controller ticks in `mode`, in thread CPU time: the stream is
/// refilled between timed chunks.
fn ticks(model: &RobotModel, mode: ControlMode, iters: u64) -> Duration {
    const CHUNK: u64 = 1000;
    let mut backend = KinematicBackend::new(model, model.reference_home());
    backend.connect(1e-3).unwrap();
    backend.arm().unwrap();
    let (mut prod, mut cons) = pose_stream(CHUNK as usize + 10);
    let cfg = ControlConfig {
        mode,
        ..ControlConfig::from_model(model)
    };
    let mut ctl = Controller::new(model, cfg);
    let (signals, status) = (Signals::default(), StatusCell::default());
    let mut total = Duration::ZERO;
    let (mut k, mut next) = (0u64, 0u64);
    while k < iters {
        let n = CHUNK.min(iters - k);
        // Top the stream up (a tick takes at most one setpoint).
        loop {
            let t = next as f64 * 1e-3;
            // `mpscript bench fast`'s motion: z 0–20 mm at 2 Hz, roll 0–10° at 1 Hz.
            let (z, zv, za) = sine(0.010, 2.0, t);
            let (r, rv, ra) = sine(5f64.to_radians(), 1.0, t);
            let sp = Setpoint {
                t,
                state: engine::pose::State {
                    p: [0.0, 0.0, z, r, 0.0, 0.0],
                    v: [0.0, 0.0, zv, rv, 0.0, 0.0],
                    a: [0.0, 0.0, za, ra, 0.0, 0.0],
                },
                label: 1,
                ..Setpoint::default()
            };
            if prod.try_push(sp).is_err() {
                break;
            }
            next += 1;
        }
        let start = cpu_now();
        for _ in 0..n {
            black_box(ctl.tick(&mut backend, &mut cons, &signals, &status, 0.0));
        }
        total += cpu_now() - start;
        k += n;
    }
    assert!(!ctl.done(), "the benchmark's motion ran to its end");
    total
}

fn bench(c: &mut Criterion) {
    let m = RobotModel::default_model().with_payload(1.2);
    let d = Dynamics::new(&m);
    let set = states(&m);
    let mut i = 0usize;
    let mut next = move || {
        i = (i + 1) & 63;
        i
    };
    let mut g = c.benchmark_group("cpu");
    g.bench_function("inverse_dynamics", |b| {
        b.iter_custom(|n| {
            cpu_time(n, || {
                let (p, v, a, _, _) = &set[next()];
                d.inverse_dynamics(black_box(p), black_box(v), black_box(a))
            })
        })
    });
    g.bench_function("torques_at", |b| {
        b.iter_custom(|n| {
            cpu_time(n, || {
                let (p, v, a, q, jq) = &set[next()];
                let pm = d.platform_motion(black_box(p), black_box(v), black_box(a));
                d.torques_at(&pm, black_box(q), black_box(jq))
            })
        })
    });
    g.bench_function("gravity", |b| {
        b.iter_custom(|n| cpu_time(n, || d.gravity(black_box(&set[next()].0))))
    });
    g.bench_function("tick/pd", |b| {
        b.iter_custom(|n| ticks(&m, ControlMode::Pd, n))
    });
    g.bench_function("tick/full", |b| {
        b.iter_custom(|n| ticks(&m, ControlMode::Full, n))
    });
    g.finish();
}

criterion_group! {
    name = benches;
    // No plots: the report is the numbers on stdout.
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);

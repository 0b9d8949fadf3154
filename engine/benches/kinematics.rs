//! Kinematics timings: `cargo bench -p mpscript-engine --bench kinematics`.
//!
//! Each iteration handles one pose of a fixed set of 64 reachable poses
//! spread over the workspace, so the branch predictor sees varied input.
//!
//! Two groups: `wall/…` measures wall-clock time (criterion's default);
//! `cpu/…` the same functions in the benchmark thread's CPU time
//! (`CLOCK_THREAD_CPUTIME_ID`), which leaves out the time the thread waits
//! for a core on a loaded machine.

use criterion::{criterion_group, criterion_main, Criterion};
use engine::kinematics::{
    check, feet, forward, forward_paper, inverse, inverse_unchecked, jacobian, joint_velocities,
};
use engine::pose::Pose;
use engine::robot::{Joints, RobotModel};
use rustix::time::{clock_gettime, ClockId};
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

fn poses(m: &RobotModel) -> Vec<(Pose, Joints)> {
    (0..64)
        .map(|k| {
            let s = k as f64 / 64.0 * std::f64::consts::TAU;
            let off = [
                40.0 * s.sin(),
                -30.0 * (2.0 * s).sin(),
                30.0 * (3.0 * s).cos(),
                6.0 * (5.0 * s).sin(),
                -7.0 * s.cos(),
                9.0 * (2.0 * s).cos(),
            ];
            let p = Pose::from_relative_mm_deg(&m.home, off);
            let q = inverse(m, &p).expect("bench poses are reachable");
            (p, q)
        })
        .collect()
}

fn bench_cpu(c: &mut Criterion) {
    let m = RobotModel::default_model();
    let set = poses(&m);
    let mut g = c.benchmark_group("cpu");
    let mut i = 0usize;
    let mut next = move || {
        i = (i + 1) & 63;
        i
    };
    g.bench_function("inverse (all limit checks)", |b| {
        b.iter_custom(|n| cpu_time(n, || inverse(black_box(&m), black_box(&set[next()].0))))
    });
    g.bench_function("inverse_unchecked", |b| {
        b.iter_custom(|n| {
            cpu_time(n, || {
                inverse_unchecked(black_box(&m), black_box(&set[next()].0))
            })
        })
    });
    g.bench_function("check (margins)", |b| {
        b.iter_custom(|n| cpu_time(n, || check(black_box(&m), black_box(&set[next()].0))))
    });
    g.bench_function("forward (rigid fit)", |b| {
        b.iter_custom(|n| cpu_time(n, || forward(black_box(&m), black_box(&set[next()].1))))
    });
    g.bench_function("forward_paper", |b| {
        b.iter_custom(|n| {
            cpu_time(n, || {
                forward_paper(black_box(&m), black_box(&set[next()].1))
            })
        })
    });
    g.bench_function("jacobian", |b| {
        b.iter_custom(|n| {
            cpu_time(n, || {
                let (p, q) = &set[next()];
                jacobian(black_box(&m), black_box(p), black_box(q))
            })
        })
    });
    g.finish();
}

fn bench(c: &mut Criterion) {
    let m = RobotModel::default_model();
    let set = poses(&m);
    let mut i = 0usize;
    let mut next = || {
        i = (i + 1) & 63;
        &set[i]
    };
    let mut c = c.benchmark_group("wall");
    c.bench_function("inverse (all limit checks)", |b| {
        b.iter(|| inverse(black_box(&m), black_box(&next().0)))
    });
    c.bench_function("inverse_unchecked", |b| {
        b.iter(|| inverse_unchecked(black_box(&m), black_box(&next().0)))
    });
    c.bench_function("check (margins)", |b| {
        b.iter(|| check(black_box(&m), black_box(&next().0)))
    });
    c.bench_function("feet", |b| {
        b.iter(|| feet(black_box(&m), black_box(&next().1)))
    });
    c.bench_function("forward (rigid fit)", |b| {
        b.iter(|| forward(black_box(&m), black_box(&next().1)))
    });
    c.bench_function("forward_paper", |b| {
        b.iter(|| forward_paper(black_box(&m), black_box(&next().1)))
    });
    c.bench_function("jacobian", |b| {
        b.iter(|| {
            let (p, q) = next();
            jacobian(black_box(&m), black_box(p), black_box(q))
        })
    });
    let twist = [0.1, -0.05, 0.2, 0.5, -0.3, 1.0];
    c.bench_function("joint_velocities", |b| {
        b.iter(|| {
            let (p, q) = next();
            joint_velocities(black_box(&m), black_box(p), black_box(q), black_box(&twist))
        })
    });
    c.finish();
}

criterion_group! {
    name = benches;
    // No plots: the report is the numbers on stdout.
    config = Criterion::default().without_plots();
    targets = bench, bench_cpu
}
criterion_main!(benches);

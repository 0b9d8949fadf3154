//! Kinematics timings: `cargo bench -p mpscript-engine --bench kinematics`.
//!
//! Each iteration handles one pose of a fixed set of 64 reachable poses
//! spread over the workspace, so the branch predictor sees varied input.

use criterion::{criterion_group, criterion_main, Criterion};
use engine::kinematics::{
    check, feet, forward, forward_paper, inverse, inverse_unchecked, jacobian, joint_velocities,
};
use engine::pose::Pose;
use engine::robot::{Joints, RobotModel};
use std::hint::black_box;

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

fn bench(c: &mut Criterion) {
    let m = RobotModel::default_model();
    let set = poses(&m);
    let mut i = 0usize;
    let mut next = || {
        i = (i + 1) & 63;
        &set[i]
    };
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
}

criterion_group! {
    name = benches;
    // No plots: the report is the numbers on stdout.
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);

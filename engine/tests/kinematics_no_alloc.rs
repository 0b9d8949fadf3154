//! Every kinematics function the 1 kHz thread may call runs without
//! allocating: a counting global allocator watches a thousand poses.

use engine::kinematics::{
    check, feet, forward, forward_paper, inverse, inverse_unchecked, jacobian, joint_velocities,
    twist_from_joint_velocities,
};
use engine::pose::Pose;
use engine::robot::RobotModel;
use std::hint::black_box;

#[global_allocator]
static ALLOC: testkit::CountingAlloc = testkit::CountingAlloc;

#[test]
fn kinematics_allocates_nothing() {
    let m = RobotModel::default_model();
    let twist = [0.1, -0.05, 0.2, 0.5, -0.3, 1.0];
    let mut ok = 0;
    let ((), alloc) = testkit::count_allocations(|| {
        for k in 0..1000 {
            let s = k as f64 * 0.01;
            // Reachable and unreachable poses: the error paths must not allocate either.
            let off = [
                150.0 * s.sin(),
                40.0 * s.cos(),
                30.0 * (2.0 * s).sin(),
                8.0,
                -5.0,
                40.0 * s.sin(),
            ];
            let pose = Pose::from_relative_mm_deg(&m.home, off);
            let _ = black_box(check(&m, &pose));
            let _ = black_box(inverse_unchecked(&m, &pose));
            if let Ok(q) = inverse(&m, &pose) {
                ok += 1;
                black_box(feet(&m, &q));
                black_box(forward(&m, &q));
                black_box(forward_paper(&m, &q));
                black_box(jacobian(&m, &pose, &q));
                let qd = joint_velocities(&m, &pose, &q, &twist);
                black_box(twist_from_joint_velocities(&m, &pose, &q, &qd));
            }
        }
    });
    assert!(
        ok > 100 && ok < 1000,
        "{ok} reachable: both paths exercised"
    );
    assert_eq!(alloc.count, 0);
}

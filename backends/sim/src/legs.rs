//! Leg geometry the simulator needs on its own: forward kinematics of one
//! leg to its ball-joint centre, a Newton solve of the leg for a ball-joint
//! target (used to start a run exactly closed, and by tests to drive poses),
//! and the leg's 3×3 Jacobian.
//!
//! Everything comes from the [`RobotModel`]: joint positions and axes in the
//! robot frame, the mounting into W. Joint angles are right-handed rotations
//! about the listed axes, all zero = legs straight.
//!
//! These functions run off the real-time path (building the world, tests).

use engine::pose::Pose;
use engine::robot::{Joints, Leg, RobotModel, NJ};
use nalgebra::{Matrix3, Rotation3, Vector3};

/// The poses of a leg's three link frames and its ball-joint centre, in W.
///
/// Link frames sit at their joint with the robot frame's axes when all
/// angles are zero; `frames[k]` is the frame of the child of joint `k`
/// (shoulder, upper leg, lower leg) as (rotation, origin).
#[derive(Clone, Copy, Debug)]
pub struct LegFrames {
    pub frames: [(Rotation3<f64>, Vector3<f64>); 3],
    /// Ball-joint centre (m, W).
    pub foot: Vector3<f64>,
}

/// Forward kinematics of robot leg `leg` at joint angles `q` (HAA, HFE, KFE).
pub fn leg_frames(model: &RobotModel, leg: Leg, q: [f64; 3]) -> LegFrames {
    let l = model.leg(leg);
    let mount_r = model.mount.rotation.to_rotation_matrix();
    let mount_t = model.mount.translation.vector;
    let r0 = mount_r * Rotation3::from_axis_angle(&l.haa_axis, q[0]);
    let p0 = mount_r * l.haa_position + mount_t;
    let r1 = r0 * Rotation3::from_axis_angle(&l.hfe_axis, q[1]);
    let p1 = p0 + r0 * l.hfe_offset;
    let r2 = r1 * Rotation3::from_axis_angle(&l.kfe_axis, q[2]);
    let p2 = p1 + r1 * l.kfe_offset;
    let foot = p2 + r2 * l.foot_offset;
    LegFrames {
        frames: [(r0, p0), (r1, p1), (r2, p2)],
        foot,
    }
}

/// Ball-joint centre of leg `leg` in W at joint angles `q`.
pub fn foot(model: &RobotModel, leg: Leg, q: [f64; 3]) -> Vector3<f64> {
    leg_frames(model, leg, q).foot
}

/// ∂foot/∂q of leg `leg` (3×3, columns per joint), analytic.
pub fn leg_jacobian(model: &RobotModel, leg: Leg, q: [f64; 3]) -> Matrix3<f64> {
    let l = model.leg(leg);
    let f = leg_frames(model, leg, q);
    let axes = [l.haa_axis, l.hfe_axis, l.kfe_axis];
    let mut j = Matrix3::zeros();
    for (k, axis) in axes.iter().enumerate() {
        // The axis of joint k is fixed in its child's frame at zero angle, which
        // equals the parent frame's axes: rotate it with the child frame.
        let (r, p) = f.frames[k];
        let a = r * axis.into_inner();
        j.set_column(k, &a.cross(&(f.foot - p)));
    }
    j
}

/// Solve leg `leg` for ball-joint centre `target` (W), starting from `q0`
/// (Newton iterations; the start selects the branch). `None` if it does not
/// converge to 1e-12 m.
pub fn solve_leg(
    model: &RobotModel,
    leg: Leg,
    target: &Vector3<f64>,
    q0: [f64; 3],
) -> Option<[f64; 3]> {
    let mut q = Vector3::from(q0);
    for _ in 0..50 {
        let e = target - foot(model, leg, q.into());
        if e.norm() < 1e-12 {
            return Some(q.into());
        }
        let j = leg_jacobian(model, leg, q.into());
        q += j.lu().solve(&e)?;
    }
    let e = target - foot(model, leg, q.into());
    (e.norm() < 1e-12).then(|| q.into())
}

/// Joint angles holding the platform at `pose`, solved leg by leg from `q0`.
pub fn solve_pose(model: &RobotModel, pose: &Pose, q0: &Joints) -> Option<Joints> {
    let mut q = [0.0; NJ];
    for l in &model.legs {
        let i = 3 * l.name.index();
        let target = pose.transform(&l.ball_in_platform);
        let ql = solve_leg(model, l.name, &target, [q0[i], q0[i + 1], q0[i + 2]])?;
        q[i..i + 3].copy_from_slice(&ql);
    }
    Some(q)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_home_reaches_the_ball_joints() {
        let m = RobotModel::default_model();
        let q = m.reference_home();
        for l in &m.legs {
            let i = 3 * l.name.index();
            let f = foot(&m, l.name, [q[i], q[i + 1], q[i + 2]]);
            let b = m.home.transform(&l.ball_in_platform);
            assert!((f - b).norm() < 2e-5, "{}: {:?} vs {:?}", l.name, f, b);
        }
        let exact = solve_pose(&m, &m.home, &q).unwrap();
        // Two independent solutions: this Newton solve and the engine's closed form.
        let engine = engine::kinematics::inverse(&m, &m.home).unwrap();
        for j in 0..NJ {
            assert!((exact[j] - q[j]).abs() < 1e-4, "joint {j}");
            assert!((exact[j] - engine[j]).abs() < 1e-9, "joint {j}");
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let m = RobotModel::default_model();
        let q = [0.1, 0.7, -1.5];
        let j = leg_jacobian(&m, Leg::FR, q);
        for k in 0..3 {
            let mut qp = q;
            let mut qm = q;
            qp[k] += 1e-6;
            qm[k] -= 1e-6;
            let d = (foot(&m, Leg::FR, qp) - foot(&m, Leg::FR, qm)) / 2e-6;
            assert!((d - j.column(k)).norm() < 1e-8);
        }
    }
}

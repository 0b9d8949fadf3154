//! Differential kinematics: joint velocities from a platform twist, and back.
//!
//! The twist is `[v; ω]`: `v` the velocity of P's origin in W, `ω` the angular
//! velocity in W (see [`crate::pose::coord_rates_to_twist`] to get one from
//! pose-coordinate rates). A ball joint at `r` from P's origin moves at
//! `v + ω × r`; each leg maps that point velocity to its three joint rates
//! through the inverse of its own 3×3 Jacobian. Stacked, the 12×6 matrix
//! [`jacobian`] is `∂q/∂twist`; its transpose maps joint torques to the
//! wrench on the platform, which gravity compensation uses.

use super::forward::leg_chain;
use crate::pose::Pose;
use crate::robot::LegGeometry;
use crate::robot::{Joints, RobotModel};
use nalgebra::{Matrix3, SMatrix, SVector};

/// `d q / d twist`: 12×6, twist = `[v (world, of P's origin); ω (world)]`.
///
/// `q` must be the (regular) solution of `pose`, as [`super::inverse`]
/// returns; at a singular leg configuration that leg's three rows are zero.
///
/// # Real-time
/// No allocation.
pub fn jacobian(model: &RobotModel, pose: &Pose, q: &Joints) -> SMatrix<f64, 12, 6> {
    let mut jac = SMatrix::<f64, 12, 6>::zeros();
    let mount_t = model
        .mount
        .rotation
        .to_rotation_matrix()
        .into_inner()
        .transpose();
    let origin = pose.position();
    for (i, leg) in model.legs.iter().enumerate() {
        let g = leg.geometry;
        let ql = &q[3 * i..3 * i + 3];
        let j = leg_jacobian(leg, &g, ql);
        let Some(j_inv) = j.try_inverse() else {
            continue;
        };
        let r = pose.transform(&leg.ball_in_platform) - origin;
        // Ball velocity in the robot frame: Mᵀ (v − [r]× ω).
        let a = j_inv * mount_t;
        let b = -(a * r.cross_matrix());
        jac.fixed_view_mut::<3, 3>(3 * i, 0).copy_from(&a);
        jac.fixed_view_mut::<3, 3>(3 * i, 3).copy_from(&b);
    }
    jac
}

/// One leg's `∂ball/∂q` (3×3, robot frame): column k is joint k's axis
/// crossed with the lever from the joint to the ball centre.
///
/// # Real-time
/// No allocation.
pub(crate) fn leg_jacobian(
    leg: &crate::robot::LegModel,
    g: &LegGeometry,
    q: &[f64],
) -> Matrix3<f64> {
    let ch = leg_chain(leg, g, q);
    Matrix3::from_columns(&[
        g.a.cross(&(ch.foot - leg.haa_position)),
        ch.b1.cross(&(ch.foot - ch.hfe)),
        ch.b1.cross(&(ch.foot - ch.kfe)),
    ])
}

/// Joint velocities (rad/s) for a platform twist at `pose` (solution `q`).
///
/// # Real-time
/// No allocation.
pub fn joint_velocities(model: &RobotModel, pose: &Pose, q: &Joints, twist: &[f64; 6]) -> Joints {
    let qd = jacobian(model, pose, q) * SVector::<f64, 6>::from(*twist);
    qd.into()
}

/// The platform twist that best explains joint velocities `qd`, by least
/// squares (`(JᵀJ)⁻¹ Jᵀ qd`); zero if the Jacobian has lost rank.
///
/// # Real-time
/// No allocation.
pub fn twist_from_joint_velocities(
    model: &RobotModel,
    pose: &Pose,
    q: &Joints,
    qd: &Joints,
) -> [f64; 6] {
    let j = jacobian(model, pose, q);
    let jt = j.transpose();
    let rhs = jt * SVector::<f64, 12>::from(*qd);
    match (jt * j).cholesky() {
        Some(ch) => ch.solve(&rhs).into(),
        None => [0.0; 6],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::inverse::inverse_unchecked;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

    fn split(twist: &[f64; 6]) -> (Vector3<f64>, Vector3<f64>) {
        (
            Vector3::new(twist[0], twist[1], twist[2]),
            Vector3::new(twist[3], twist[4], twist[5]),
        )
    }

    /// The pose moved by `twist · h` (rotation about P's origin, in W).
    fn moved(pose: &Pose, twist: &[f64; 6], h: f64) -> Pose {
        let (v, w) = split(twist);
        Pose(Isometry3::from_parts(
            Translation3::from(pose.position() + v * h),
            UnitQuaternion::from_scaled_axis(w * h) * pose.0.rotation,
        ))
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let m = RobotModel::default_model();
        for off in [
            [0.0; 6],
            [25.0, -15.0, 20.0, 6.0, -5.0, 9.0],
            [-30.0, 20.0, -25.0, -4.0, 7.0, -12.0],
        ] {
            let pose = Pose::from_relative_mm_deg(&m.home, off);
            let q = inverse_unchecked(&m, &pose).unwrap();
            let jac = jacobian(&m, &pose, &q);
            let h = 1e-5;
            for k in 0..6 {
                let mut tw = [0.0; 6];
                tw[k] = 1.0;
                let qp = inverse_unchecked(&m, &moved(&pose, &tw, h)).unwrap();
                let qm = inverse_unchecked(&m, &moved(&pose, &tw, -h)).unwrap();
                let fd: SVector<f64, 12> = SVector::from_fn(|j, _| (qp[j] - qm[j]) / (2.0 * h));
                let col = jac.column(k);
                let rel = (col - fd).norm() / fd.norm();
                assert!(rel < 1e-6, "{off:?} column {k}: relative error {rel:e}");
            }
        }
    }

    #[test]
    fn twist_round_trip() {
        let m = RobotModel::default_model();
        let pose = Pose::from_relative_mm_deg(&m.home, [10.0, 5.0, -8.0, 3.0, -2.0, 4.0]);
        let q = inverse_unchecked(&m, &pose).unwrap();
        let tw = [0.1, -0.2, 0.05, 1.0, -0.5, 2.0];
        let qd = joint_velocities(&m, &pose, &q, &tw);
        let back = twist_from_joint_velocities(&m, &pose, &q, &qd);
        for k in 0..6 {
            assert!(
                (back[k] - tw[k]).abs() < 1e-10,
                "{k}: {} vs {}",
                back[k],
                tw[k]
            );
        }
    }

    #[test]
    fn pure_heave_moves_the_legs_symmetrically() {
        let m = RobotModel::default_model();
        let q = inverse_unchecked(&m, &m.home).unwrap();
        let qd = joint_velocities(&m, &m.home, &q, &[0.0, 0.0, 0.1, 0.0, 0.0, 0.0]);
        // Mirror symmetry of the X stance: HFE and KFE rates equal in size on all legs.
        for leg in 1..4 {
            assert!((qd[3 * leg + 1].abs() - qd[1].abs()).abs() < 1e-12);
            assert!((qd[3 * leg + 2].abs() - qd[2].abs()).abs() < 1e-12);
        }
        assert!(qd[2].abs() > 0.1);
    }
}

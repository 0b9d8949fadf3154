//! Forward kinematics: 12 joint angles → the four ball-joint centres → the
//! platform pose.
//!
//! [`forward`] fits the platform's four ball points (known in P) to the four
//! leg ends (in W) by least squares over rigid motions, Horn's quaternion
//! method: the rotation is the eigenvector of the largest eigenvalue of a
//! 4×4 symmetric matrix built from the points' cross-covariance. It works for
//! the coplanar ball points (a rank-2 cross-covariance) where a plain
//! Newton polar decomposition would not. The RMS distance of the fit is the
//! [`Estimate::residual`]: near zero when the joint angles are consistent
//! with a rigid platform, larger when a leg deflects, slips or misreads.
//!
//! [`forward_paper`] is the paper's method, kept for comparison: position
//! from the crossing of the diagonals, orientation from two edges.

use super::inverse::{rotate, LegGeometry};
use crate::pose::Pose;
use crate::robot::{Joints, Leg, LegModel, RobotModel};
use nalgebra::{
    Isometry3, Matrix3, Matrix4, Quaternion, Rotation3, SymmetricEigen, Translation3,
    UnitQuaternion, Vector3,
};

/// A pose estimate from joint angles.
#[derive(Clone, Copy, Debug)]
pub struct Estimate {
    /// The best-fit pose of P in W.
    pub pose: Pose,
    /// RMS distance between the fitted ball points and the leg ends (m).
    pub residual: f64,
}

/// The ball-joint centre of one leg in the robot frame, from its three joint angles.
///
/// # Real-time
/// No allocation.
#[inline]
pub(crate) fn leg_foot(leg: &LegModel, g: &LegGeometry, q: &[f64]) -> Vector3<f64> {
    let v = leg.hfe_offset
        + rotate(&g.b, q[1], &leg.kfe_offset)
        + rotate(&g.b, q[1] + q[2], &leg.foot_offset);
    leg.haa_position + rotate(&g.a, q[0], &v)
}

/// Ball-joint centres in W, by ROBOT leg index, from joints.
///
/// # Real-time
/// No allocation.
pub fn feet(model: &RobotModel, q: &Joints) -> [Vector3<f64>; 4] {
    let mut out = [Vector3::zeros(); 4];
    for (i, leg) in model.legs.iter().enumerate() {
        let g = LegGeometry::of(leg);
        let p = leg_foot(leg, &g, &q[3 * i..3 * i + 3]);
        out[i] = model.mount.transform_point(&p.into()).coords;
    }
    out
}

/// Rigid-fit forward kinematics (Horn's quaternion method).
///
/// # Real-time
/// No allocation: fixed-size nalgebra types only.
pub fn forward(model: &RobotModel, q: &Joints) -> Estimate {
    let f = feet(model, q);
    let mut model_pts = [Vector3::zeros(); 4];
    for (i, leg) in model.legs.iter().enumerate() {
        model_pts[i] = leg.ball_in_platform;
    }
    fit(&model_pts, &f)
}

/// Least-squares rigid motion `x ↦ R x + t` taking `a[i]` to `b[i]`, with the RMS residual.
///
/// # Real-time
/// No allocation.
pub fn fit(a: &[Vector3<f64>; 4], b: &[Vector3<f64>; 4]) -> Estimate {
    let ca = (a[0] + a[1] + a[2] + a[3]) / 4.0;
    let cb = (b[0] + b[1] + b[2] + b[3]) / 4.0;
    let mut s = Matrix3::zeros();
    for i in 0..4 {
        s += (a[i] - ca) * (b[i] - cb).transpose();
    }
    let (sxx, sxy, sxz) = (s[(0, 0)], s[(0, 1)], s[(0, 2)]);
    let (syx, syy, syz) = (s[(1, 0)], s[(1, 1)], s[(1, 2)]);
    let (szx, szy, szz) = (s[(2, 0)], s[(2, 1)], s[(2, 2)]);
    #[rustfmt::skip]
    let n = Matrix4::new(
        sxx + syy + szz, syz - szy,       szx - sxz,        sxy - syx,
        syz - szy,       sxx - syy - szz, sxy + syx,        szx + sxz,
        szx - sxz,       sxy + syx,       -sxx + syy - szz, syz + szy,
        sxy - syx,       szx + sxz,       syz + szy,        -sxx - syy + szz,
    );
    let eig = SymmetricEigen::new(n);
    let k = eig.eigenvalues.imax();
    let v = eig.eigenvectors.column(k);
    let rot = UnitQuaternion::from_quaternion(Quaternion::new(v[0], v[1], v[2], v[3]));
    let t = cb - rot * ca;
    let mut sum = 0.0;
    for i in 0..4 {
        sum += (rot * a[i] + t - b[i]).norm_squared();
    }
    Estimate {
        pose: Pose(Isometry3::from_parts(Translation3::from(t), rot)),
        residual: (sum / 4.0).sqrt(),
    }
}

/// The paper's diagonal method: P's position from the (closest) crossing of
/// the diagonals FL–HR and FR–HL of the four leg ends, minus that crossing's
/// fixed offset in P (not rotated, as the paper does: exact without tilt);
/// orientation from the edges FL−HL (x axis) and FL−FR (y axis) and their
/// cross product, made orthonormal.
///
/// # Real-time
/// No allocation.
pub fn forward_paper(model: &RobotModel, q: &Joints) -> Pose {
    let f = feet(model, q);
    let mut by_corner = [Vector3::zeros(); 4];
    let mut balls = [Vector3::zeros(); 4];
    for (i, leg) in model.legs.iter().enumerate() {
        by_corner[leg.corner.index()] = f[i];
        balls[leg.corner.index()] = leg.ball_in_platform;
    }
    let [fl, fr, hl, hr] = [Leg::FL, Leg::FR, Leg::HL, Leg::HR].map(|c| c.index());
    let cross = crossing(
        &by_corner[fl],
        &by_corner[hr],
        &by_corner[fr],
        &by_corner[hl],
    );
    let offset = crossing(&balls[fl], &balls[hr], &balls[fr], &balls[hl]);
    let x = (by_corner[fl] - by_corner[hl]).normalize();
    let y0 = by_corner[fl] - by_corner[fr];
    let z = x.cross(&y0).normalize();
    let y = z.cross(&x);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Pose(Isometry3::from_parts(
        Translation3::from(cross - offset),
        UnitQuaternion::from_rotation_matrix(&r),
    ))
}

/// Midpoint of the closest points of the lines `p1–p2` and `p3–p4`.
fn crossing(
    p1: &Vector3<f64>,
    p2: &Vector3<f64>,
    p3: &Vector3<f64>,
    p4: &Vector3<f64>,
) -> Vector3<f64> {
    let u = p2 - p1;
    let v = p4 - p3;
    let w = p1 - p3;
    let (a, b, c, d, e) = (u.dot(&u), u.dot(&v), v.dot(&v), u.dot(&w), v.dot(&w));
    let den = a * c - b * b;
    if den.abs() < 1e-18 {
        return (p1 + p2 + p3 + p4) / 4.0;
    }
    let s = (b * e - c * d) / den;
    let t = (a * e - b * d) / den;
    ((p1 + u * s) + (p3 + v * t)) / 2.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::inverse::inverse;
    use proptest::prelude::*;

    /// A reachable pose from a random offset: halved towards home until `inverse` accepts it.
    fn reachable(m: &RobotModel, mut off: [f64; 6]) -> (Pose, Joints) {
        loop {
            let pose = Pose::from_relative(&m.home, off);
            if let Ok(q) = inverse(m, &pose) {
                return (pose, q);
            }
            off = off.map(|v| v * 0.5);
        }
    }

    fn offset() -> impl Strategy<Value = [f64; 6]> {
        (
            -0.12..0.12f64,
            -0.13..0.13f64,
            -0.14..0.10f64,
            -0.6..0.6f64,
            -0.6..0.6f64,
            -0.6..0.6f64,
        )
            .prop_map(|(x, y, z, r, p, w)| [x, y, z, r, p, w])
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(10_000))]

        /// IK then FK returns the pose, over the reachable workspace.
        #[test]
        fn inverse_then_forward_is_identity(off in offset()) {
            let m = RobotModel::default_model();
            let (pose, q) = reachable(&m, off);
            prop_assert!(q.iter().all(|v| v.is_finite()));
            let est = forward(&m, &q);
            let err = est.pose.0.inverse() * pose.0;
            prop_assert!(err.translation.vector.norm() < 1e-9, "{:?}: {}", off, err.translation.vector.norm());
            prop_assert!(err.rotation.angle() < 1e-9, "{:?}: {}", off, err.rotation.angle());
            prop_assert!(est.residual < 1e-9, "{:?}: residual {}", off, est.residual);
        }
    }

    #[test]
    fn feet_at_home_match_the_reference_positions() {
        // platform-facts: the feet at (±0.18165, ±0.11889, −0.22573) m in the robot frame.
        let m = RobotModel::default_model();
        let f = feet(&m, &m.reference_home());
        for (i, leg) in m.legs.iter().enumerate() {
            let p = m.mount.inverse_transform_point(&f[i].into());
            assert!((p.x.abs() - 0.18165).abs() < 2e-6, "{} {p}", leg.name);
            assert!((p.y.abs() - 0.11889).abs() < 2e-6, "{} {p}", leg.name);
            assert!((p.z + 0.22573).abs() < 2e-6, "{} {p}", leg.name);
            assert_eq!(p.x.signum(), leg.haa_position.x.signum());
        }
    }

    #[test]
    fn residual_reveals_an_inconsistent_leg() {
        let m = RobotModel::default_model();
        let mut q = inverse(&m, &m.home).unwrap();
        q[2] += 0.01; // FL knee misread by 10 mrad
        let est = forward(&m, &q);
        assert!(est.residual > 1e-4, "{}", est.residual);
    }

    #[test]
    fn paper_method_agrees_without_tilt_and_errs_with_it() {
        let m = RobotModel::default_model();
        let level = Pose::from_relative_mm_deg(&m.home, [20.0, -10.0, 15.0, 0.0, 0.0, 12.0]);
        let p = forward_paper(&m, &inverse(&m, &level).unwrap());
        assert!((p.position() - level.position()).norm() < 1e-9);
        assert!((p.0.rotation.angle_to(&level.0.rotation)) < 1e-9);
        // Tilted: the unrotated offset of the crossing point shifts the position.
        let tilted = Pose::from_relative_mm_deg(&m.home, [0.0, 0.0, 0.0, 0.0, 15.0, 0.0]);
        let p = forward_paper(&m, &inverse(&m, &tilted).unwrap());
        let e = (p.position() - tilted.position()).norm();
        assert!(e > 1e-3 && e < 3e-3, "{e}");
        assert!((p.0.rotation.angle_to(&tilted.0.rotation)) < 1e-9);
    }

    #[test]
    fn ik_is_continuous_along_paths() {
        let m = RobotModel::default_model();
        let step = 1e-4; // 0.1 mm and 0.1 mrad per step
        for axis in 0..6 {
            let mut prev = inverse(&m, &m.home).unwrap();
            for k in 1..800 {
                let mut off = [0.0; 6];
                off[axis] = k as f64 * step;
                let Ok(q) = inverse(&m, &Pose::from_relative(&m.home, off)) else {
                    break;
                };
                for j in 0..12 {
                    assert!(
                        (q[j] - prev[j]).abs() < 100.0 * step,
                        "axis {axis} step {k} joint {j}"
                    );
                }
                prev = q;
            }
        }
    }
}

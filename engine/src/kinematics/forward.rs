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

//! Forward kinematics: 12 joint angles → the four ball-joint centres → the
//! platform pose.
//!
//! [`forward`] fits the platform's four ball points (known in P) to the four
//! leg ends (in W) by least squares over rigid motions, Horn's quaternion
//! method: the rotation is the eigenvector of the largest eigenvalue of a
//! 4×4 symmetric matrix built from the points' cross-covariance, found in
//! closed form by Newton's method on its characteristic polynomial. It works for
//! the coplanar ball points (a rank-2 cross-covariance) where a plain
//! Newton polar decomposition would not. The RMS distance of the fit is the
//! [`Estimate::residual`]: near zero when the joint angles are consistent
//! with a rigid platform, larger when a leg deflects, slips or misreads.
//!
//! [`forward_paper`] is the paper's method, kept for comparison: position
//! from the crossing of the diagonals, orientation from two edges.

use crate::pose::Pose;
use crate::robot::geometry::{rotate_sc, LegGeometry};
use crate::robot::{Joints, Leg, LegModel, RobotModel};
use nalgebra::{
    Isometry3, Matrix3, Matrix4, Quaternion, Rotation3, SymmetricEigen, Translation3,
    UnitQuaternion, Vector3, Vector4,
};

/// A pose estimate from joint angles.
#[derive(Clone, Copy, Debug)]
pub struct Estimate {
    /// The best-fit pose of P in W.
    pub pose: Pose,
    /// RMS distance between the fitted ball points and the leg ends (m).
    pub residual: f64,
}

/// One leg's joint positions and the turned flexion axis, robot frame.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LegChain {
    pub hfe: Vector3<f64>,
    pub kfe: Vector3<f64>,
    /// The ball-joint centre.
    pub foot: Vector3<f64>,
    /// The HFE/KFE axis after HAA.
    pub b1: Vector3<f64>,
}

/// The chain of one leg from its three joint angles (three `sin_cos`).
///
/// # Real-time
/// No allocation.
#[inline]
pub(crate) fn leg_chain(leg: &LegModel, g: &LegGeometry, q: &[f64]) -> LegChain {
    let (s0, c0) = q[0].sin_cos();
    let (s1, c1) = q[1].sin_cos();
    let (s12, c12) = (q[1] + q[2]).sin_cos();
    let haa = |v: &Vector3<f64>| rotate_sc(&g.a, s0, c0, v);
    let hfe = leg.haa_position + haa(&leg.hfe_offset);
    let kfe = hfe + haa(&rotate_sc(&g.b, s1, c1, &leg.kfe_offset));
    let foot = kfe + haa(&rotate_sc(&g.b, s12, c12, &leg.foot_offset));
    LegChain {
        hfe,
        kfe,
        foot,
        b1: haa(&g.b),
    }
}

/// Ball-joint centres in W, by ROBOT leg index, from joints.
///
/// # Real-time
/// No allocation.
pub fn feet(model: &RobotModel, q: &Joints) -> [Vector3<f64>; 4] {
    let mut out = [Vector3::zeros(); 4];
    for (i, leg) in model.legs.iter().enumerate() {
        let g = leg.geometry;
        let p = leg_chain(leg, &g, &q[3 * i..3 * i + 3]).foot;
        out[i] = model.mount.transform_point(&p.into()).coords;
    }
    out
}

/// Each leg's joint centres in W, by ROBOT leg index: HAA, HFE, KFE and the
/// ball-joint centre, from joints (what a drawing of the legs needs).
///
/// # Real-time
/// No allocation.
pub fn leg_points(model: &RobotModel, q: &Joints) -> [[Vector3<f64>; 4]; 4] {
    let mut out = [[Vector3::zeros(); 4]; 4];
    for (i, leg) in model.legs.iter().enumerate() {
        let g = leg.geometry;
        let c = leg_chain(leg, &g, &q[3 * i..3 * i + 3]);
        for (k, p) in [leg.haa_position, c.hfe, c.kfe, c.foot].iter().enumerate() {
            out[i][k] = model.mount.transform_point(&(*p).into()).coords;
        }
    }
    out
}

/// Rigid-fit forward kinematics (Horn's quaternion method).
///
/// Joint angles with a NaN or infinity give a NaN pose and an infinite
/// residual: no estimate.
///
/// # Real-time
/// No allocation: fixed-size nalgebra types only.
pub fn forward(model: &RobotModel, q: &Joints) -> Estimate {
    if !q.iter().all(|v| v.is_finite()) {
        return Estimate {
            pose: Pose(Isometry3::from_parts(
                Translation3::new(f64::NAN, f64::NAN, f64::NAN),
                UnitQuaternion::new_unchecked(Quaternion::new(f64::NAN, 0.0, 0.0, 0.0)),
            )),
            residual: f64::INFINITY,
        };
    }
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
    let ga: f64 = a.iter().map(|p| (p - ca).norm_squared()).sum();
    let gb: f64 = b.iter().map(|p| (p - cb).norm_squared()).sum();
    let v = top_eigenvector(&n, 0.5 * (ga + gb));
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

/// The eigenvector of the largest eigenvalue of Horn's traceless symmetric
/// 4×4 matrix `n`, `upper` an upper bound of that eigenvalue.
///
/// The eigenvalue by Newton's method on the characteristic polynomial
/// `λ⁴ + p2 λ² + p1 λ + p0` from the bound (monotone: the polynomial is
/// increasing and convex beyond its largest root), the eigenvector as the
/// largest column of the adjugate of `n − λI` (Theobald's QCP approach).
/// Falls back to a full symmetric eigendecomposition if the largest
/// eigenvalue is (nearly) repeated, which four non-collinear points never give.
///
/// # Real-time
/// No allocation.
fn top_eigenvector(n: &Matrix4<f64>, upper: f64) -> Vector4<f64> {
    let n2 = n * n;
    let p2 = -0.5 * n2.trace();
    let p1 = -(n2.component_mul(&n.transpose())).sum() / 3.0;
    let p0 = det4(n);
    let mut lambda = upper;
    for _ in 0..50 {
        let l2 = lambda * lambda;
        let f = (l2 + p2) * l2 + p1 * lambda + p0;
        let df = 4.0 * l2 * lambda + 2.0 * p2 * lambda + p1;
        if df <= 0.0 {
            break;
        }
        let step = f / df;
        lambda -= step;
        if step.abs() <= 1e-15 * upper.max(f64::MIN_POSITIVE) {
            break;
        }
    }
    let m = n - Matrix4::identity() * lambda;
    // Diagonal cofactors: the largest picks the best-conditioned adjugate column.
    let mut best = 0;
    let mut best_val = 0.0f64;
    for j in 0..4 {
        let c = minor3(&m, j, j).abs();
        if c > best_val {
            best_val = c;
            best = j;
        }
    }
    let scale = m.norm().max(f64::MIN_POSITIVE);
    if best_val <= 1e-12 * scale * scale * scale {
        // Bounded iterations: never spin on the real-time thread.
        return match SymmetricEigen::try_new(*n, f64::EPSILON, 200) {
            Some(eig) => eig.eigenvectors.column(eig.eigenvalues.imax()).into_owned(),
            None => Vector4::new(1.0, 0.0, 0.0, 0.0),
        };
    }
    let mut v = Vector4::zeros();
    for i in 0..4 {
        let sign = if (i + best) % 2 == 0 { 1.0 } else { -1.0 };
        v[i] = sign * minor3(&m, best, i);
    }
    v.normalize()
}

/// Determinant of `m` without row `r` and column `c`.
#[inline]
fn minor3(m: &Matrix4<f64>, r: usize, c: usize) -> f64 {
    let mut rows = [0usize; 3];
    let mut cols = [0usize; 3];
    let (mut ri, mut ci) = (0, 0);
    for k in 0..4 {
        if k != r {
            rows[ri] = k;
            ri += 1;
        }
        if k != c {
            cols[ci] = k;
            ci += 1;
        }
    }
    let e = |i: usize, j: usize| m[(rows[i], cols[j])];
    e(0, 0) * (e(1, 1) * e(2, 2) - e(1, 2) * e(2, 1))
        - e(0, 1) * (e(1, 0) * e(2, 2) - e(1, 2) * e(2, 0))
        + e(0, 2) * (e(1, 0) * e(2, 1) - e(1, 1) * e(2, 0))
}

/// Determinant of a 4×4 matrix by its 2×2 minors.
#[inline]
fn det4(m: &Matrix4<f64>) -> f64 {
    let s0 = m[(0, 0)] * m[(1, 1)] - m[(1, 0)] * m[(0, 1)];
    let s1 = m[(0, 0)] * m[(1, 2)] - m[(1, 0)] * m[(0, 2)];
    let s2 = m[(0, 0)] * m[(1, 3)] - m[(1, 0)] * m[(0, 3)];
    let s3 = m[(0, 1)] * m[(1, 2)] - m[(1, 1)] * m[(0, 2)];
    let s4 = m[(0, 1)] * m[(1, 3)] - m[(1, 1)] * m[(0, 3)];
    let s5 = m[(0, 2)] * m[(1, 3)] - m[(1, 2)] * m[(0, 3)];
    let c5 = m[(2, 2)] * m[(3, 3)] - m[(3, 2)] * m[(2, 3)];
    let c4 = m[(2, 1)] * m[(3, 3)] - m[(3, 1)] * m[(2, 3)];
    let c3 = m[(2, 1)] * m[(3, 2)] - m[(3, 1)] * m[(2, 2)];
    let c2 = m[(2, 0)] * m[(3, 3)] - m[(3, 0)] * m[(2, 3)];
    let c1 = m[(2, 0)] * m[(3, 2)] - m[(3, 0)] * m[(2, 2)];
    let c0 = m[(2, 0)] * m[(3, 1)] - m[(3, 0)] * m[(2, 1)];
    s0 * c5 - s1 * c4 + s2 * c3 + s3 * c2 - s4 * c1 + s5 * c0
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
    fn fit_matches_a_full_eigendecomposition() {
        // Noisy, non-rigid correspondences: the fast eigenvector equals nalgebra's.
        let m = RobotModel::default_model();
        let a = m.platform.ball_joints;
        let truth = Pose::from_coords([0.01, -0.02, 0.26, 0.2, -0.1, 0.7]);
        let noise = [
            Vector3::new(1e-3, -2e-3, 0.5e-3),
            Vector3::new(-1.5e-3, 0.2e-3, 1e-3),
            Vector3::new(0.3e-3, 1e-3, -2e-3),
            Vector3::new(2e-3, -0.7e-3, 0.1e-3),
        ];
        let b = [0, 1, 2, 3].map(|i| truth.transform(&a[i]) + noise[i]);
        let est = fit(&a, &b);
        // Reference: Kabsch by SVD.
        let ca = (a[0] + a[1] + a[2] + a[3]) / 4.0;
        let cb = (b[0] + b[1] + b[2] + b[3]) / 4.0;
        let h: Matrix3<f64> = (0..4).map(|i| (b[i] - cb) * (a[i] - ca).transpose()).sum();
        let svd = h.svd(true, true);
        let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
        let d = (u * vt).determinant().signum();
        let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt;
        let want = UnitQuaternion::from_matrix(&r);
        assert!(est.pose.0.rotation.angle_to(&want) < 1e-12);
        assert!((est.pose.position() - (cb - want * ca)).norm() < 1e-12);
        assert!(
            est.residual > 5e-4 && est.residual < 3e-3,
            "{}",
            est.residual
        );
    }

    #[test]
    fn degenerate_and_non_finite_input() {
        // Collinear points: the largest eigenvalue is repeated, the fallback answers.
        let a = [0.0, 1.0, 2.0, 3.0].map(|x| Vector3::new(x * 0.1, 0.0, 0.0));
        let shift = Vector3::new(0.01, 0.02, 0.03);
        let b = a.map(|p| p + shift);
        let est = fit(&a, &b);
        assert!(est.residual < 1e-12, "{}", est.residual);
        assert!((est.pose.transform(&a[3]) - b[3]).norm() < 1e-12);
        let m = RobotModel::default_model();
        let mut q = m.reference_home();
        q[4] = f64::NAN;
        let est = forward(&m, &q);
        assert!(est.residual.is_infinite() && est.pose.position().x.is_nan());
    }

    #[test]
    fn residual_reveals_an_inconsistent_leg() {
        let m = RobotModel::default_model();
        let mut q = inverse(&m, &m.home).unwrap();
        q[2] += 0.01; // FL knee misread by 10 mrad
        let est = forward(&m, &q);
        // One ball centre off by ≈ 1.5 mm: an RMS residual of ≈ 0.56 mm.
        assert!(
            est.residual > 3e-4 && est.residual < 1e-3,
            "{}",
            est.residual
        );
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

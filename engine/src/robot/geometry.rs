//! The derived geometry of each leg: its axes, offsets and link lengths as
//! the closed-form inverse kinematics uses them, computed once when the
//! description is validated ([`LegGeometry`], stored in
//! [`LegModel::geometry`]), and the closed form of one leg
//! ([`LegGeometry::solve`]) that the kinematics build the platform's IK on
//! and that the validation uses for the exact home solution
//! ([`home_solution`]).
//!
//! In the leg's own axes — `a` the HAA axis, `b` the HFE (= KFE) axis,
//! `c = a × b` — HAA turns the leg about `a`, then HFE and KFE are a planar
//! two-link chain in the `(c, a)` plane (see [`crate::kinematics::inverse`]
//! for the derivation).

use super::LegModel;
use crate::pose::Pose;
use nalgebra::{Isometry3, Matrix3, Vector3};
use std::f64::consts::PI;
use std::fmt;

/// The smallest knee bend (rad) away from straight or fully folded: closer
/// than this the leg is singular (its Jacobian loses rank and the joint
/// speeds a platform velocity needs grow without bound). 1°.
pub const MIN_KNEE_BEND: f64 = PI / 180.0;

/// The smallest distance (m) of the ball-joint centre from the plane through
/// the HAA axis perpendicular to the leg's lateral offset: closer, the HAA
/// angle is ill-defined (the two hip branches meet). 1 mm.
pub const MIN_HAA_LEVER: f64 = 1e-3;

/// Why one leg cannot reach its ball joint (the kinematics name the leg).
/// Small and `Copy`: made on the real-time thread.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LegReach {
    /// The ball joint is farther from the hip flexion axis than the links
    /// reach (m, in the leg plane).
    OutOfReach { distance: f64, reach: f64 },
    /// The ball joint is closer to the hip flexion axis than the folded links allow (m).
    TooClose { distance: f64, min: f64 },
    /// Stretched or fully folded knee, or the HAA angle ill-defined.
    Singular,
}

impl fmt::Display for LegReach {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            LegReach::OutOfReach { distance, reach } => write!(
                f,
                "cannot reach its ball joint: {:.1} mm from the hip, its links \
                 reach {:.1} mm: bring the pose closer to home",
                distance * 1e3,
                reach * 1e3
            ),
            LegReach::TooClose { distance, min } => write!(
                f,
                "would fold beyond its links: ball joint {:.1} mm from the hip, \
                 at least {:.1} mm needed: bring the pose closer to home",
                distance * 1e3,
                min * 1e3
            ),
            LegReach::Singular => write!(
                f,
                "would be singular (knee stretched or folded, or hip abduction \
                 ill-defined): bring the pose closer to home"
            ),
        }
    }
}

/// One leg's solution and what the limit checks need.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LegSolution {
    /// HAA, HFE, KFE (rad).
    pub q: [f64; 3],
    /// Distance to the nearest solvability boundary (m).
    pub reach_margin: f64,
    /// Cosine of the ball joint's pivot angle.
    pub pivot_cos: f64,
}

/// The geometry of one leg in its own axes (see the module docs), derived
/// once from the [`LegModel`] fields when the robot description is validated
/// ([`LegModel::geometry`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct LegGeometry {
    /// HAA axis, HFE axis, and `c = a × b` (robot frame).
    pub a: Vector3<f64>,
    pub b: Vector3<f64>,
    pub c: Vector3<f64>,
    /// Lateral offset along `b` (m).
    pub d: f64,
    /// In-plane HAA → HFE offset, `(c, a)` coordinates (m).
    pub o: [f64; 2],
    /// Unit direction of the link HFE → KFE, `(c, a)` coordinates: `(cos φ1, sin φ1)`.
    pub dir1: [f64; 2],
    /// Link lengths HFE → KFE and KFE → ball centre (m).
    pub len1: f64,
    pub len2: f64,
    /// `φ2 − φ1`: the lower link's angle relative to the upper at KFE = 0,
    /// and its cosine and sine.
    pub phi21: f64,
    pub cos_phi21: f64,
    pub sin_phi21: f64,
    /// Sign of `w_c` on the home branch (−1: the leg hangs towards −c).
    pub side: f64,
    /// Leg-plane distances HFE → ball at which the knee is [`MIN_KNEE_BEND`]
    /// from straight and from fully folded (m).
    pub r_max: f64,
    pub r_min: f64,
}

impl LegGeometry {
    /// Derive the geometry from a leg's offsets and axes.
    pub fn of(leg: &LegModel) -> LegGeometry {
        let a = leg.haa_axis.into_inner();
        let b = leg.hfe_axis.into_inner();
        let c = a.cross(&b);
        let plane = |v: &Vector3<f64>| [c.dot(v), a.dot(v)];
        let l1 = plane(&leg.kfe_offset);
        let l2 = plane(&leg.foot_offset);
        let o = plane(&leg.hfe_offset);
        let len1 = l1[0].hypot(l1[1]);
        let len2 = l2[0].hypot(l2[1]);
        let phi1 = l1[1].atan2(l1[0]);
        let phi2 = l2[1].atan2(l2[0]);
        let phi21 = wrap(phi2 - phi1);
        let down = o[0] + l1[0] + l2[0];
        let cb = MIN_KNEE_BEND.cos();
        let sum2 = len1 * len1 + len2 * len2;
        LegGeometry {
            a,
            b,
            c,
            d: b.dot(&(leg.hfe_offset + leg.kfe_offset + leg.foot_offset)),
            o,
            dir1: [phi1.cos(), phi1.sin()],
            len1,
            len2,
            phi21,
            cos_phi21: phi21.cos(),
            sin_phi21: phi21.sin(),
            side: if down <= 0.0 { -1.0 } else { 1.0 },
            r_max: (sum2 + 2.0 * len1 * len2 * cb).sqrt(),
            r_min: (sum2 - 2.0 * len1 * len2 * cb).max(0.0).sqrt(),
        }
    }

    /// Solve the leg for its ball-joint centre at `r` from the HAA joint and
    /// the platform normal `normal`, both in the robot frame, on the branch of
    /// `knee_sign`. `bearing` is the ball joint's bearing
    /// axis in the lower-leg frame (robot frame at zero joint angles).
    ///
    /// # Real-time
    /// No allocation.
    #[inline]
    pub(crate) fn solve(
        &self,
        r: &Vector3<f64>,
        knee_sign: f64,
        normal: &Vector3<f64>,
        bearing: &Vector3<f64>,
    ) -> Result<LegSolution, LegReach> {
        let g = self;
        let (ra, rb, rc) = (g.a.dot(r), g.b.dot(r), g.c.dot(r));
        // 1. HAA.
        let rho2 = rb * rb + rc * rc;
        let wc2 = rho2 - g.d * g.d;
        if wc2 < MIN_HAA_LEVER * MIN_HAA_LEVER {
            return Err(LegReach::Singular);
        }
        let wc = g.side * wc2.sqrt();
        // (rb, rc) = R(q0) (d, wc): cos and sin of q0 without trigonometry.
        let cos0 = (rb * g.d + rc * wc) / rho2;
        let sin0 = (rc * g.d - rb * wc) / rho2;
        let q0 = sin0.atan2(cos0);
        // 2. The planar pair.
        let t = [wc - g.o[0], ra - g.o[1]];
        let dist2 = t[0] * t[0] + t[1] * t[1];
        let dist = dist2.sqrt();
        let reach = g.len1 + g.len2;
        if dist > reach {
            return Err(LegReach::OutOfReach {
                distance: dist,
                reach,
            });
        }
        let min = (g.len1 - g.len2).abs();
        if dist < min {
            return Err(LegReach::TooClose {
                distance: dist,
                min,
            });
        }
        if dist > g.r_max || dist < g.r_min {
            return Err(LegReach::Singular);
        }
        let l12 = 2.0 * g.len1 * g.len2;
        let cos_g = ((dist2 - g.len1 * g.len1 - g.len2 * g.len2) / l12).clamp(-1.0, 1.0);
        let gamma = knee_sign * cos_g.acos();
        let sin_g = knee_sign * (1.0 - cos_g * cos_g).sqrt();
        let q2 = wrap(gamma - g.phi21);
        // m = L1 + R(q2) L2 = L1 + |L2| (cos, sin)(φ1 + γ).
        let [cp, sp] = g.dir1;
        let m = [
            g.len1 * cp + g.len2 * (cp * cos_g - sp * sin_g),
            g.len1 * sp + g.len2 * (sp * cos_g + cp * sin_g),
        ];
        // R(q1) m = t, |m| = |t|.
        let (c1, s1) = (m[0] * t[0] + m[1] * t[1], m[0] * t[1] - m[1] * t[0]);
        let q1 = s1.atan2(c1);
        let (c1, s1) = (c1 / dist2, s1 / dist2);
        let reach_margin = (g.r_max - dist)
            .min(dist - g.r_min)
            .min(wc.abs() - MIN_HAA_LEVER);
        // Pivot: the bearing axis turned by HFE + KFE about b, then by HAA about a.
        let c2 = cos_g * g.cos_phi21 + sin_g * g.sin_phi21;
        let s2 = sin_g * g.cos_phi21 - cos_g * g.sin_phi21;
        let (cs, ss) = (c1 * c2 - s1 * s2, s1 * c2 + c1 * s2);
        // Rotation about b by s in (c, a) coordinates, then about a by q0 in (b, c).
        let (nc, na, nb) = (g.c.dot(bearing), g.a.dot(bearing), g.b.dot(bearing));
        let (nc1, na1) = (cs * nc - ss * na, ss * nc + cs * na);
        let (nb2, nc2) = (cos0 * nb - sin0 * nc1, sin0 * nb + cos0 * nc1);
        let pivot_cos = na1 * g.a.dot(normal) + nb2 * g.b.dot(normal) + nc2 * g.c.dot(normal);
        Ok(LegSolution {
            q: [q0, q1, q2],
            reach_margin,
            pivot_cos,
        })
    }
}

/// Wrap an angle to (−π, π].
#[inline]
pub(crate) fn wrap(x: f64) -> f64 {
    if x > PI {
        x - 2.0 * PI
    } else if x <= -PI {
        x + 2.0 * PI
    } else {
        x
    }
}

/// Rotate `v` by `angle` about the unit `axis` (Rodrigues).
#[inline]
pub(crate) fn rotate(axis: &Vector3<f64>, angle: f64, v: &Vector3<f64>) -> Vector3<f64> {
    let (s, c) = angle.sin_cos();
    rotate_sc(axis, s, c, v)
}

/// Rotate `v` about the unit `axis` by the angle of sine `s` and cosine `c`.
#[inline]
pub(crate) fn rotate_sc(axis: &Vector3<f64>, s: f64, c: f64, v: &Vector3<f64>) -> Vector3<f64> {
    v * c + axis.cross(v) * s + axis * (axis.dot(v) * (1.0 - c))
}

/// P → the robot frame, as a rotation matrix and a shift: applied to the
/// four ball points and the platform normal.
#[inline]
pub(crate) fn to_robot(mount: &Isometry3<f64>, pose: &Pose) -> (Matrix3<f64>, Vector3<f64>) {
    let to_robot = mount.inverse() * pose.0;
    (
        to_robot.rotation.to_rotation_matrix().into_inner(),
        to_robot.translation.vector,
    )
}

/// The exact home solution of a leg `[HAA, HFE, KFE]` (rad) and its ball
/// joint's bearing axis (the platform normal at home carried into the
/// lower-leg frame, so the pivot angle is 0 at home), for the description's
/// precomputed fields ([`LegModel::home_joints`], [`LegModel::bearing_axis`]).
/// `leg.geometry` must be derived. Off the real-time path.
pub(crate) fn home_solution(
    mount: &Isometry3<f64>,
    home: &Pose,
    leg: &LegModel,
) -> Result<([f64; 3], Vector3<f64>), LegReach> {
    let g = &leg.geometry;
    let (rot, shift) = to_robot(mount, home);
    let normal = rot.column(2).into_owned();
    let foot = rot * leg.ball_in_platform + shift;
    let s = g.solve(&(foot - leg.haa_position), leg.knee_sign, &normal, &normal)?;
    let [q0, q1, q2] = s.q;
    // The normal expressed in the lower-leg frame: undo HAA, then HFE + KFE.
    let n = rotate(&g.b, -(q1 + q2), &rotate(&g.a, -q0, &normal));
    Ok((s.q, n.normalize()))
}

//! Closed-form inverse kinematics: platform pose → 12 joint angles.
//!
//! Per leg, in the robot frame, with `a` the HAA axis, `b` the HFE (= KFE)
//! axis and `c = a × b` (for the Solo-12: x, y, z):
//!
//! 1. The ball-joint centre must be at `r = foot − haa` (robot frame). HAA
//!    turns the whole leg about `a`, which keeps the `a` component and turns
//!    the `(b, c)` components. The leg's `b` components (its lateral offset
//!    `d`) are fixed, so the leg-plane component is
//!    `w_c = −√(r_b² + r_c² − d²)` (the leg hangs towards −c), and
//!    `HAA = atan2(r_c, r_b) − atan2(w_c, d)`.
//! 2. In the leg plane, coordinates `(c, a)`, HFE and KFE are a planar
//!    two-link chain with link vectors `L1` (HFE → KFE) and `L2` (KFE → ball
//!    centre): the target `t = (w_c, r_a) − o` (`o`: the in-plane part of the
//!    HAA → HFE offset). The law of cosines gives the knee angle
//!    `γ = ±acos((|t|² − ℓ1² − ℓ2²) / (2 ℓ1 ℓ2))`, its sign the leg's
//!    `knee_sign` (the home branch), `KFE = γ − (φ2 − φ1)` (φi: the links'
//!    own angles, 0 for straight links) and
//!    `HFE = atan2(t) − atan2(L1 + R(KFE) L2)`.
//!
//! Only the home branch is returned, so the solution is continuous across the
//! workspace; it ends where the leg cannot reach ([`IkError::OutOfReach`],
//! [`IkError::TooClose`]) or turns singular ([`IkError::Singular`]).
//!
//! [`inverse`] also checks the workspace box, the joint limits and the
//! ball-joint pivot angles; [`inverse_unchecked`] only solvability.

use crate::pose::Pose;
use crate::robot::{Joint, JointKind, Joints, Leg, LegModel, RobotModel};
use crate::units::{m_to_mm, rad_to_deg};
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

/// Why a pose cannot be reached. Small and `Copy`: made on the real-time thread.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum IkError {
    /// NaN or infinite in the pose.
    NotFinite,
    /// The ball joint is farther from the leg's hip flexion axis than the
    /// links reach (m, in the leg plane).
    OutOfReach { leg: Leg, distance: f64, reach: f64 },
    /// The ball joint is closer to the hip flexion axis than the folded links allow (m).
    TooClose { leg: Leg, distance: f64, min: f64 },
    /// Stretched or fully folded knee, or the HAA angle ill-defined.
    Singular { leg: Leg },
    /// A joint angle beyond its limit (rad).
    JointLimit {
        joint: Joint,
        value: f64,
        min: f64,
        max: f64,
    },
    /// A ball joint pivots beyond its maximum (rad); `corner` in platform naming.
    Pivot { corner: Leg, angle: f64, max: f64 },
    /// A pose coordinate relative to home (m or rad; axis 0..6 = x, y, z,
    /// roll, pitch, yaw) outside `model.limits.workspace_min/max`.
    Workspace {
        axis: usize,
        value: f64,
        min: f64,
        max: f64,
    },
}

/// Names of the pose axes, `x` … `yaw`.
pub const AXIS_NAMES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

impl fmt::Display for IkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            IkError::NotFinite => write!(
                f,
                "the pose has a NaN or infinite coordinate: give finite numbers"
            ),
            IkError::OutOfReach {
                leg,
                distance,
                reach,
            } => write!(
                f,
                "leg {leg} cannot reach its ball joint: {:.1} mm from the hip, its links \
                 reach {:.1} mm: bring the pose closer to home",
                m_to_mm(distance),
                m_to_mm(reach)
            ),
            IkError::TooClose { leg, distance, min } => write!(
                f,
                "leg {leg} would fold beyond its links: ball joint {:.1} mm from the hip, \
                 at least {:.1} mm needed: bring the pose closer to home",
                m_to_mm(distance),
                m_to_mm(min)
            ),
            IkError::Singular { leg } => write!(
                f,
                "leg {leg} would be singular (knee stretched or folded, or hip abduction \
                 ill-defined): bring the pose closer to home"
            ),
            IkError::JointLimit {
                joint,
                value,
                min,
                max,
            } => {
                let limit = if value > max { max } else { min };
                write!(
                    f,
                    "needs {joint} {value:.2} rad ({:.1}°), beyond its limit {limit:.2} rad \
                     ({:.1}°): reduce the amplitude",
                    rad_to_deg(value),
                    rad_to_deg(limit)
                )
            }
            IkError::Pivot { corner, angle, max } => write!(
                f,
                "the ball joint at platform corner {corner} would pivot {:.1}°, beyond its \
                 {:.1}° maximum: reduce the tilt or the sideways offset",
                rad_to_deg(angle),
                rad_to_deg(max)
            ),
            IkError::Workspace {
                axis,
                value,
                min,
                max,
            } => {
                let name = AXIS_NAMES.get(axis).copied().unwrap_or("?");
                let (v, lo, hi, unit) = if axis < 3 {
                    (m_to_mm(value), m_to_mm(min), m_to_mm(max), " mm")
                } else {
                    (rad_to_deg(value), rad_to_deg(min), rad_to_deg(max), "°")
                };
                write!(
                    f,
                    "{name} = {v:.1}{unit} relative to home is outside the workspace \
                     [{lo:.1}, {hi:.1}]{unit}: reduce the amplitude or the offset"
                )
            }
        }
    }
}

impl std::error::Error for IkError {}

/// The workspace box of the robot description (`limits.workspace_*`) for a
/// pose relative to home (m, rad).
///
/// # Real-time
/// No allocation.
pub fn check_workspace(model: &RobotModel, rel: &[f64; 6]) -> Result<(), IkError> {
    let lim = &model.limits;
    for (axis, &value) in rel.iter().enumerate() {
        let (min, max) = (lim.workspace_min[axis], lim.workspace_max[axis]);
        if !(min..=max).contains(&value) {
            return Err(IkError::Workspace {
                axis,
                value,
                min,
                max,
            });
        }
    }
    Ok(())
}

/// Absolute pose of P in W → joints, with every limit checked: the workspace
/// box, solvability on the home branch, joint limits, ball-joint pivots (in
/// that order; the first violation is returned).
///
/// # Real-time
/// No allocation, no lock, no formatting.
pub fn inverse(model: &RobotModel, pose: &Pose) -> Result<Joints, IkError> {
    solve(model, pose, Checks::All).map(|s| s.q)
}

/// Same without the workspace box / joint / pivot checks (only solvability),
/// for probes.
///
/// # Real-time
/// No allocation, no lock, no formatting.
pub fn inverse_unchecked(model: &RobotModel, pose: &Pose) -> Result<Joints, IkError> {
    solve(model, pose, Checks::Solvability).map(|s| s.q)
}

/// Which limits [`solve`] checks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Checks {
    /// Only that every leg has a solution on the home branch.
    Solvability,
    /// Solvability, joint limits and pivots, but not the workspace box.
    Machine,
    /// Everything.
    All,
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

/// The full solution.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Solution {
    pub q: Joints,
    /// By robot leg.
    pub legs: [LegSolution; 4],
}

/// The geometry of one leg in its own axes (see the module docs), derived
/// once from the [`LegModel`] fields when the robot description is validated
/// (`LegModel::geometry`).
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

/// Solve one leg for its ball-joint centre `foot` and the platform normal
/// `normal`, both in the robot frame. `bearing` is the ball joint's bearing
/// axis in the lower-leg frame (robot frame at zero joint angles).
///
/// # Real-time
/// No allocation.
#[inline]
pub(crate) fn solve_leg(
    leg: &LegModel,
    g: &LegGeometry,
    foot: &Vector3<f64>,
    normal: &Vector3<f64>,
    bearing: &Vector3<f64>,
) -> Result<LegSolution, IkError> {
    let r = foot - leg.haa_position;
    let (ra, rb, rc) = (g.a.dot(&r), g.b.dot(&r), g.c.dot(&r));
    // 1. HAA.
    let rho2 = rb * rb + rc * rc;
    let wc2 = rho2 - g.d * g.d;
    if wc2 < MIN_HAA_LEVER * MIN_HAA_LEVER {
        return Err(IkError::Singular { leg: leg.name });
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
        return Err(IkError::OutOfReach {
            leg: leg.name,
            distance: dist,
            reach,
        });
    }
    let min = (g.len1 - g.len2).abs();
    if dist < min {
        return Err(IkError::TooClose {
            leg: leg.name,
            distance: dist,
            min,
        });
    }
    if dist > g.r_max || dist < g.r_min {
        return Err(IkError::Singular { leg: leg.name });
    }
    let l12 = 2.0 * g.len1 * g.len2;
    let cos_g = ((dist2 - g.len1 * g.len1 - g.len2 * g.len2) / l12).clamp(-1.0, 1.0);
    let gamma = leg.knee_sign * cos_g.acos();
    let sin_g = leg.knee_sign * (1.0 - cos_g * cos_g).sqrt();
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

/// The platform pose → per-leg targets in the robot frame, then per-leg
/// solutions, with the requested checks.
///
/// # Real-time
/// No allocation.
pub(crate) fn solve(model: &RobotModel, pose: &Pose, checks: Checks) -> Result<Solution, IkError> {
    let iso = &pose.0;
    let t = &iso.translation.vector;
    let qt = iso.rotation.coords;
    if !(t.iter().all(|v| v.is_finite()) && qt.iter().all(|v| v.is_finite())) {
        return Err(IkError::NotFinite);
    }
    if checks == Checks::All {
        check_workspace(model, &pose.relative(&model.home))?;
    }
    let (rot, shift) = to_robot(&model.mount, pose);
    let normal = rot.column(2).into_owned();
    let cos_max = model.max_pivot.cos();
    let mut q = [0.0; 12];
    let mut legs = [LegSolution {
        q: [0.0; 3],
        reach_margin: 0.0,
        pivot_cos: 1.0,
    }; 4];
    for (i, leg) in model.legs.iter().enumerate() {
        let foot = rot * leg.ball_in_platform + shift;
        let s = solve_leg(leg, &leg.geometry, &foot, &normal, &leg.bearing_axis)?;
        if checks != Checks::Solvability {
            for (k, kind) in JointKind::ALL.iter().enumerate() {
                let j = 3 * i + k;
                let (min, max) = (model.joint_min[j], model.joint_max[j]);
                if !(min..=max).contains(&s.q[k]) {
                    return Err(IkError::JointLimit {
                        joint: Joint {
                            leg: leg.name,
                            kind: *kind,
                        },
                        value: s.q[k],
                        min,
                        max,
                    });
                }
            }
            if s.pivot_cos < cos_max {
                return Err(IkError::Pivot {
                    corner: leg.corner,
                    angle: s.pivot_cos.clamp(-1.0, 1.0).acos(),
                    max: model.max_pivot,
                });
            }
        }
        q[3 * i..3 * i + 3].copy_from_slice(&s.q);
        legs[i] = s;
    }
    Ok(Solution { q, legs })
}

/// P → the robot frame, as a rotation matrix and a shift: applied to the
/// four ball points and the platform normal.
#[inline]
fn to_robot(mount: &Isometry3<f64>, pose: &Pose) -> (Matrix3<f64>, Vector3<f64>) {
    let to_robot = mount.inverse() * pose.0;
    (
        to_robot.rotation.to_rotation_matrix().into_inner(),
        to_robot.translation.vector,
    )
}

/// Solve the home pose of a leg, for the robot description's precomputed
/// fields (`home_joints`, `bearing_axis`). Off the real-time path.
pub(crate) fn home_leg(
    model_mount: &Isometry3<f64>,
    home: &Pose,
    leg: &LegModel,
) -> Result<([f64; 3], Vector3<f64>), IkError> {
    let g = LegGeometry::of(leg);
    let (rot, shift) = to_robot(model_mount, home);
    let normal = rot.column(2).into_owned();
    let foot = rot * leg.ball_in_platform + shift;
    let s = solve_leg(leg, &g, &foot, &normal, &normal)?;
    let [q0, q1, q2] = s.q;
    // The normal expressed in the lower-leg frame: undo HAA, then HFE + KFE.
    let n = rotate(&g.b, -(q1 + q2), &rotate(&g.a, -q0, &normal));
    Ok((s.q, n.normalize()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::forward::forward;

    fn model() -> RobotModel {
        RobotModel::default_model()
    }

    #[test]
    fn home_reproduces_the_reference_solution() {
        let m = model();
        let q = inverse(&m, &m.home).unwrap();
        let reference = m.reference_home();
        for j in 0..12 {
            assert!(
                (q[j] - reference[j]).abs() < 1e-5,
                "{}: {} vs reference {}",
                crate::robot::JOINT_NAMES[j],
                q[j],
                reference[j]
            );
        }
        for leg in &m.legs {
            let i = leg.name.index();
            assert_eq!(leg.home_joints, [q[3 * i], q[3 * i + 1], q[3 * i + 2]]);
            assert_eq!(
                q[3 * i + 2].signum(),
                leg.knee_sign,
                "{} knee branch",
                leg.name
            );
        }
    }

    #[test]
    fn pivot_is_zero_at_home() {
        let m = model();
        let s = solve(&m, &m.home, Checks::All).unwrap();
        for l in &s.legs {
            assert!((l.pivot_cos - 1.0).abs() < 1e-14, "{}", l.pivot_cos);
        }
    }

    #[test]
    fn round_trip_through_forward() {
        let m = model();
        for off in [
            [20.0, -10.0, 15.0, 5.0, -4.0, 8.0],
            [-30.0, 20.0, -20.0, -6.0, 3.0, -10.0],
            [0.0, 0.0, 40.0, 0.0, 0.0, 0.0],
        ] {
            let pose = Pose::from_relative_mm_deg(&m.home, off);
            let q = inverse(&m, &pose).unwrap();
            let est = forward(&m, &q);
            let err = est.pose.0.inverse() * pose.0;
            assert!(err.translation.vector.norm() < 1e-9, "{off:?}");
            assert!(err.rotation.angle() < 1e-9, "{off:?}");
            assert!(est.residual < 1e-9);
        }
    }
}

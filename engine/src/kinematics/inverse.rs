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
pub(crate) use crate::robot::geometry::{to_robot, LegSolution};
pub use crate::robot::geometry::{LegGeometry, LegReach, MIN_HAA_LEVER, MIN_KNEE_BEND};
use crate::robot::{Joint, JointKind, Joints, Leg, LegModel, RobotModel};
use crate::units::{m_to_mm, rad_to_deg};
use nalgebra::Vector3;
use std::fmt;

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
    /// A ball joint pivots beyond its maximum (rad); `corner` in platform
    /// naming; `moved`, what the pose has away from home (for the hint).
    Pivot {
        corner: Leg,
        angle: f64,
        max: f64,
        moved: Moved,
    },
    /// A pose coordinate relative to home (m or rad; axis 0..6 = x, y, z,
    /// roll, pitch, yaw) outside `model.limits.workspace_min/max`.
    Workspace {
        axis: usize,
        value: f64,
        min: f64,
        max: f64,
    },
}

/// What a pose has away from home, by kind of motion: the hint of a
/// pivot-limit message names only what the pose does.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Moved {
    /// Roll or pitch.
    pub tilt: bool,
    /// x or y.
    pub sideways: bool,
    /// z.
    pub height: bool,
    /// Yaw.
    pub yaw: bool,
}

impl Moved {
    /// Of a pose relative to home (m, rad); below 1 µm or 1 µrad is home.
    pub fn of(rel: &[f64; 6]) -> Moved {
        let off = |i: usize| rel[i].abs() > 1e-6;
        Moved {
            tilt: off(3) || off(4),
            sideways: off(0) || off(1),
            height: off(2),
            yaw: off(5),
        }
    }

    /// "reduce the tilt or the height": what to make smaller.
    fn hint(&self) -> String {
        let names = [
            (self.tilt, "the tilt"),
            (self.sideways, "the sideways offset"),
            (self.height, "the height change (z)"),
            (self.yaw, "the yaw"),
        ];
        let named: Vec<&str> = names
            .iter()
            .filter(|(on, _)| *on)
            .map(|(_, n)| *n)
            .collect();
        if named.is_empty() {
            "reduce the tilt or the sideways offset".to_string()
        } else {
            format!("reduce {}", named.join(" or "))
        }
    }
}

/// Decimals (from `least`, at most 6) at which `value` and the `limit` it
/// passed print differently, so that a message never reads "30.0°, beyond
/// its 30.0° maximum".
fn distinct_digits(value: f64, limit: f64, least: usize) -> usize {
    (least..=6)
        .find(|&d| format!("{value:.d$}") != format!("{limit:.d$}"))
        .unwrap_or(6)
}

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
            } => write!(f, "leg {leg} {}", LegReach::OutOfReach { distance, reach }),
            IkError::TooClose { leg, distance, min } => {
                write!(f, "leg {leg} {}", LegReach::TooClose { distance, min })
            }
            IkError::Singular { leg } => write!(f, "leg {leg} {}", LegReach::Singular),
            IkError::JointLimit {
                joint,
                value,
                min,
                max,
            } => {
                let limit = if value > max { max } else { min };
                let r = distinct_digits(value, limit, 2);
                let d = distinct_digits(rad_to_deg(value), rad_to_deg(limit), 1);
                write!(
                    f,
                    "needs {joint} {value:.r$} rad ({:.d$}°), beyond its limit {limit:.r$} rad \
                     ({:.d$}°): reduce the amplitude",
                    rad_to_deg(value),
                    rad_to_deg(limit)
                )
            }
            IkError::Pivot {
                corner,
                angle,
                max,
                moved,
            } => {
                let (a, m) = (rad_to_deg(angle), rad_to_deg(max));
                let d = distinct_digits(a, m, 1);
                write!(
                    f,
                    "the ball joint at platform corner {corner} would pivot {a:.d$}°, beyond its \
                     {m:.d$}° maximum: {}",
                    moved.hint()
                )
            }
            IkError::Workspace {
                axis,
                value,
                min,
                max,
            } => {
                let name = crate::pose::AXES.get(axis).copied().unwrap_or("?");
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

/// The full solution.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Solution {
    pub q: Joints,
    /// By robot leg.
    pub legs: [LegSolution; 4],
}

impl IkError {
    /// The error of robot leg `leg` that cannot reach its ball joint.
    #[inline]
    pub(crate) fn of_leg(leg: Leg, e: LegReach) -> IkError {
        match e {
            LegReach::OutOfReach { distance, reach } => IkError::OutOfReach {
                leg,
                distance,
                reach,
            },
            LegReach::TooClose { distance, min } => IkError::TooClose { leg, distance, min },
            LegReach::Singular => IkError::Singular { leg },
        }
    }
}

/// Solve one leg for its ball-joint centre `foot` and the platform normal
/// `normal`, both in the robot frame ([`LegGeometry::solve`]). `bearing` is
/// the ball joint's bearing axis in the lower-leg frame.
///
/// # Real-time
/// No allocation.
#[inline]
pub(crate) fn solve_leg(
    leg: &LegModel,
    foot: &Vector3<f64>,
    normal: &Vector3<f64>,
    bearing: &Vector3<f64>,
) -> Result<LegSolution, IkError> {
    leg.geometry
        .solve(&(foot - leg.haa_position), leg.knee_sign, normal, bearing)
        .map_err(|e| IkError::of_leg(leg.name, e))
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
        let s = solve_leg(leg, &foot, &normal, &leg.bearing_axis)?;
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
                    moved: Moved::of(&pose.relative(&model.home)),
                });
            }
        }
        q[3 * i..3 * i + 3].copy_from_slice(&s.q);
        legs[i] = s;
    }
    Ok(Solution { q, legs })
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

    #[test]
    fn a_value_just_past_its_limit_reads_past_it() {
        let e = IkError::Pivot {
            corner: Leg::FL,
            angle: 30.04f64.to_radians(),
            max: 30f64.to_radians(),
            moved: Moved::default(),
        };
        assert!(
            e.to_string()
                .contains("pivot 30.04°, beyond its 30.00° maximum"),
            "{e}"
        );
        let e = IkError::Pivot {
            corner: Leg::FL,
            angle: 41.0f64.to_radians(),
            max: 30f64.to_radians(),
            moved: Moved::default(),
        };
        assert!(
            e.to_string()
                .contains("pivot 41.0°, beyond its 30.0° maximum"),
            "{e}"
        );
    }
}

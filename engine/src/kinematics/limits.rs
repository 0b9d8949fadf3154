//! The limits of a pose: every check in one place, with margins, and a probe
//! of the reachable range along each axis from home.
//!
//! A pose is reachable when it lies in the workspace box of the robot
//! description (`limits.workspace_min/max`, relative to home), every leg
//! solves on the home branch away from its singularities, every joint is
//! within its limits and every ball joint pivots at most `max_pivot`.
//! [`check`] returns the first violation as [`IkError`] (the same one
//! [`super::inverse`] returns), or the margins to every limit.

use super::inverse::{solve, Checks, IkError, Solution};
use crate::pose::Pose;
use crate::robot::{Joint, Joints, Leg, RobotModel};

/// Why a pose relative to home (m, rad) is out of reach, in words (the pose
/// in the prompt's units and the first limit it violates), or `None` when it
/// is within every limit.
pub fn why_unreachable(model: &RobotModel, p: &[f64; 6]) -> Option<String> {
    let pose = Pose::from_relative(&model.home, *p);
    check(model, &pose).err().map(|e| {
        format!(
            "the pose {} is out of reach: {e}",
            crate::units::format_pose(p).trim()
        )
    })
}

/// A limit of a pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Limit {
    /// A joint's angle range.
    Joint(Joint),
    /// The pivot of the ball joint at a platform corner.
    Pivot(Leg),
    /// A leg's reach: its distance to stretched, folded or HAA-singular.
    Reach(Leg),
    /// The workspace box along an axis (0..6 = x, y, z, roll, pitch, yaw).
    Workspace(usize),
}

/// How far a reachable pose is from each limit.
#[derive(Clone, Copy, Debug)]
pub struct Margins {
    /// rad to the nearer joint limit, by joint.
    pub joint: Joints,
    /// rad below the maximum pivot, by platform corner.
    pub pivot: [f64; 4],
    /// m to the nearest solvability boundary, by robot leg.
    pub reach: [f64; 4],
    /// m or rad to the nearer face of the workspace box, by axis.
    pub workspace: [f64; 6],
    /// The limit closest to binding, measured as the fraction of its home
    /// margin that is left (1 at home, 0 at the limit).
    pub smallest: Limit,
    /// That limit's margin, in its own unit (m or rad).
    pub margin: f64,
}

/// Check a pose against all limits. `Ok` holds the margins; `Err` the first
/// violation, as [`super::inverse`] reports it.
///
/// # Real-time
/// No allocation (two IK solutions: the pose's and home's, for the scale of
/// the margins).
pub fn check(model: &RobotModel, pose: &Pose) -> Result<Margins, IkError> {
    let sol = solve(model, pose, Checks::All)?;
    let home = solve(model, &model.home, Checks::Solvability)?;
    let rel = pose.relative(&model.home);
    let raw = raw_margins(model, &sol, &rel);
    let at_home = raw_margins(model, &home, &[0.0; 6]);

    let mut smallest = Limit::Workspace(0);
    let mut margin = raw.workspace[0];
    let mut fraction = f64::INFINITY;
    let mut consider = |limit: Limit, m: f64, m_home: f64| {
        let f = if m_home > 0.0 { m / m_home } else { m };
        if f < fraction {
            fraction = f;
            smallest = limit;
            margin = m;
        }
    };
    for (axis, (&m, &h)) in raw.workspace.iter().zip(&at_home.workspace).enumerate() {
        consider(Limit::Workspace(axis), m, h);
    }
    for j in 0..12 {
        consider(
            Limit::Joint(Joint::from_index(j)),
            raw.joint[j],
            at_home.joint[j],
        );
    }
    for leg in Leg::ALL {
        let i = leg.index();
        consider(Limit::Reach(leg), raw.reach[i], at_home.reach[i]);
        consider(Limit::Pivot(leg), raw.pivot[i], at_home.pivot[i]);
    }
    Ok(Margins {
        smallest,
        margin,
        ..raw
    })
}

fn raw_margins(model: &RobotModel, sol: &Solution, rel: &[f64; 6]) -> Margins {
    let mut joint = [0.0; 12];
    for (j, m) in joint.iter_mut().enumerate() {
        *m = (sol.q[j] - model.joint_min[j]).min(model.joint_max[j] - sol.q[j]);
    }
    let mut pivot = [0.0; 4];
    let mut reach = [0.0; 4];
    for (i, leg) in model.legs.iter().enumerate() {
        let s = &sol.legs[i];
        pivot[leg.corner.index()] = model.max_pivot - s.pivot_cos.clamp(-1.0, 1.0).acos();
        reach[i] = s.reach_margin;
    }
    let mut workspace = [0.0; 6];
    let lim = &model.limits;
    for (axis, w) in workspace.iter_mut().enumerate() {
        *w = (rel[axis] - lim.workspace_min[axis]).min(lim.workspace_max[axis] - rel[axis]);
    }
    Margins {
        joint,
        pivot,
        reach,
        workspace,
        smallest: Limit::Workspace(0),
        margin: 0.0,
    }
}

/// Whether the pose with relative offset `off` (m, rad) meets every machine
/// limit (solvability, joints, pivots; not the workspace box).
pub fn reachable_offset(model: &RobotModel, off: [f64; 6]) -> Result<Joints, IkError> {
    solve(
        model,
        &Pose::from_relative(&model.home, off),
        Checks::Machine,
    )
    .map(|s| s.q)
}

/// The reachable range along each axis from home, relative coordinates
/// `(min, max)` in m and rad: how far a pose can move along one axis alone
/// before solvability, a joint limit or a pivot limit binds (the workspace
/// box of the description is not applied: this is what it is compared with).
/// Searched in steps of 0.5 mm / 0.25°, then bisected to 1e-9.
pub fn workspace_probe(model: &RobotModel) -> [(f64, f64); 6] {
    std::array::from_fn(|axis| {
        let [lo, hi] = [-1.0, 1.0].map(|dir| {
            dir * travel(axis, |s| {
                let mut off = [0.0; 6];
                off[axis] = dir * s;
                reachable_offset(model, off).is_ok()
            })
        });
        (lo, hi)
    })
}

/// How far `ok` holds from 0 along `axis`: steps of 0.5 mm / 0.25° up to
/// 1 m / π, then bisection to 1e-9 (m or rad).
fn travel(axis: usize, ok: impl Fn(f64) -> bool) -> f64 {
    let (step, limit) = if axis < 3 {
        (0.5e-3, 1.0)
    } else {
        (0.25f64.to_radians(), std::f64::consts::PI)
    };
    let mut good = 0.0;
    let mut s = step;
    while s <= limit {
        if !ok(s) {
            let mut bad = s;
            while bad - good > 1e-9 {
                let mid = 0.5 * (good + bad);
                if ok(mid) {
                    good = mid;
                } else {
                    bad = mid;
                }
            }
            return good;
        }
        good = s;
        s += step;
    }
    good
}

/// The limit an error is the violation of (`None` for a non-finite pose).
pub fn limit_of(e: &IkError) -> Option<Limit> {
    match *e {
        IkError::NotFinite => None,
        IkError::OutOfReach { leg, .. }
        | IkError::TooClose { leg, .. }
        | IkError::Singular { leg } => Some(Limit::Reach(leg)),
        IkError::JointLimit { joint, .. } => Some(Limit::Joint(joint)),
        IkError::Pivot { corner, .. } => Some(Limit::Pivot(corner)),
        IkError::Workspace { axis, .. } => Some(Limit::Workspace(axis)),
    }
}

/// Room to move from a pose, one axis at a time.
#[derive(Clone, Debug, PartialEq)]
pub struct Room {
    /// Travel (m or rad, ≥ 0) along each axis, towards − and towards +.
    pub travel: [[f64; 2]; 6],
    /// The limit that binds at each end (`None`: none within 1 m / π).
    pub binds: [[Option<IkError>; 2]; 6],
}

/// How far the pose with offset `from` (relative to home, m and rad) can
/// move along each axis alone, each way, before any limit binds (the
/// workspace box included): what an operator can still jog. Off the
/// real-time path (a few thousand IK solutions).
pub fn room(model: &RobotModel, from: &[f64; 6]) -> Room {
    let at = |axis: usize, d: f64| {
        let mut off = *from;
        off[axis] += d;
        check(model, &Pose::from_relative(&model.home, off))
    };
    let mut room = Room {
        travel: [[0.0; 2]; 6],
        binds: Default::default(),
    };
    for axis in 0..6 {
        for (k, dir) in [-1.0, 1.0].into_iter().enumerate() {
            let d = travel(axis, |s| at(axis, dir * s).is_ok());
            room.travel[axis][k] = d;
            room.binds[axis][k] = at(axis, dir * (d + 1e-6)).err();
        }
    }
    room
}

/// Why the probe stopped at `end` (relative, m or rad) along `axis`: the
/// error just beyond that end.
pub fn probe_stop(model: &RobotModel, axis: usize, end: f64) -> Option<IkError> {
    let mut off = [0.0; 6];
    off[axis] = end + end.signum() * 1e-6;
    reachable_offset(model, off).err()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::inverse::{inverse, inverse_unchecked};
    use crate::robot::{JointKind, DEFAULT_DESCRIPTION};
    use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

    fn model() -> RobotModel {
        RobotModel::default_model()
    }

    /// The default model with the workspace box opened wide, so the machine limits bind.
    fn open_box() -> RobotModel {
        let mut m = model();
        m.limits.workspace_min = [-1.0, -1.0, -1.0, -3.0, -3.0, -3.0];
        m.limits.workspace_max = [1.0, 1.0, 1.0, 3.0, 3.0, 3.0];
        m
    }

    fn rel(m: &RobotModel, off: [f64; 6]) -> Pose {
        Pose::from_relative(&m.home, off)
    }

    fn edited(from: &str, to: &str) -> RobotModel {
        assert!(DEFAULT_DESCRIPTION.contains(from));
        RobotModel::from_toml_str(&DEFAULT_DESCRIPTION.replace(from, to), "test.toml").unwrap()
    }

    #[test]
    fn nan_and_infinite_poses_are_rejected() {
        let m = model();
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for axis in 0..6 {
                let mut c = m.home.coords();
                c[axis] = bad;
                let p = Pose::from_coords(c);
                assert_eq!(
                    inverse(&m, &p),
                    Err(IkError::NotFinite),
                    "axis {axis} = {bad}"
                );
                assert_eq!(inverse_unchecked(&m, &p), Err(IkError::NotFinite));
                assert_eq!(check(&m, &p).unwrap_err(), IkError::NotFinite);
            }
        }
        let q = UnitQuaternion::new_unchecked(Quaternion::new(f64::NAN, 0.0, 0.0, 0.0));
        let p = Pose(Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.25), q));
        assert_eq!(inverse(&m, &p), Err(IkError::NotFinite));
    }

    #[test]
    fn workspace_box_is_checked_per_axis() {
        let m = model();
        let e = inverse(&m, &rel(&m, [0.26, 0.0, 0.0, 0.0, 0.0, 0.0])).unwrap_err();
        assert!(
            matches!(e, IkError::Workspace { axis: 0, max, .. } if max == 0.255),
            "{e:?}"
        );
        let e = inverse(&m, &rel(&m, [0.0, 0.0, 0.0, 0.0, 0.0, -0.6])).unwrap_err();
        assert!(
            matches!(e, IkError::Workspace { axis: 5, value, .. } if (value + 0.6).abs() < 1e-12)
        );
        assert!(
            e.to_string().contains("yaw = -34.4° relative to home"),
            "{e}"
        );
        // The unchecked solver ignores the box.
        assert!(inverse_unchecked(&m, &rel(&m, [0.0, 0.0, 0.0, 0.0, 0.0, -0.6])).is_ok());
    }

    #[test]
    fn out_of_reach() {
        let m = open_box();
        let e = inverse(&m, &rel(&m, [0.0, 0.0, 0.2, 0.0, 0.0, 0.0])).unwrap_err();
        match e {
            IkError::OutOfReach {
                leg,
                distance,
                reach,
            } => {
                assert_eq!(leg, Leg::FL);
                assert!((reach - 0.32).abs() < 1e-12);
                assert!(distance > reach);
            }
            _ => panic!("{e:?}"),
        }
        assert!(e.to_string().contains("reach 320.0 mm"), "{e}");
    }

    #[test]
    fn stretched_knee_is_singular() {
        let m = model();
        // Bisect on z between home (solvable) and far out (out of reach):
        // just inside the reach the knee is nearly straight, which is singular.
        let (mut lo, mut hi) = (0.0, 0.2);
        let mut found = None;
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            match inverse_unchecked(&m, &rel(&m, [0.0, 0.0, mid, 0.0, 0.0, 0.0])) {
                Ok(_) => lo = mid,
                Err(IkError::OutOfReach { .. }) => hi = mid,
                Err(e) => {
                    found = Some(e);
                    break;
                }
            }
        }
        assert_eq!(found, Some(IkError::Singular { leg: Leg::FL }));
    }

    #[test]
    fn hip_abduction_singularity() {
        // The ball centre brought down to the HAA plane: within the lateral offset of the axis.
        let m = model();
        let e = inverse_unchecked(&m, &rel(&m, [0.0, 0.0, -0.19, 0.0, 0.0, 0.0])).unwrap_err();
        assert_eq!(e, IkError::Singular { leg: Leg::FL });
    }

    #[test]
    fn too_close_with_a_short_lower_leg() {
        let text = DEFAULT_DESCRIPTION
            .replace(
                "foot_offset = [0.0, 0.008, -0.160]",
                "foot_offset = [0.0, 0.008, -0.100]",
            )
            .replace(
                "foot_offset = [0.0, -0.008, -0.160]",
                "foot_offset = [0.0, -0.008, -0.100]",
            );
        let m = RobotModel::from_toml_str(&text, "short.toml").unwrap();
        let e = inverse_unchecked(&m, &rel(&m, [0.0, 0.0, -0.155, 0.0, 0.0, 0.0])).unwrap_err();
        match e {
            IkError::TooClose { leg, distance, min } => {
                assert_eq!(leg, Leg::FL);
                assert!((min - 0.06).abs() < 1e-12);
                assert!(distance < min);
            }
            _ => panic!("{e:?}"),
        }
    }

    #[test]
    fn hfe_joint_limit() {
        let m = open_box();
        let e = inverse(&m, &rel(&m, [0.0, 0.0, -0.13, 0.0, 0.0, 0.0])).unwrap_err();
        match e {
            IkError::JointLimit {
                joint,
                value,
                min,
                max,
            } => {
                assert_eq!(
                    joint,
                    Joint {
                        leg: Leg::FL,
                        kind: JointKind::Hfe
                    }
                );
                assert!(value > max && max == 1.45 && min == -1.45);
            }
            _ => panic!("{e:?}"),
        }
        assert!(e.to_string().starts_with("needs FL_HFE 1.4"), "{e}");
        assert!(e.to_string().contains("beyond its limit 1.45 rad"), "{e}");
        // Without the checks the pose is solvable.
        assert!(inverse_unchecked(&m, &rel(&m, [0.0, 0.0, -0.13, 0.0, 0.0, 0.0])).is_ok());
    }

    #[test]
    fn haa_and_kfe_joint_limits() {
        let m = edited("haa = [-0.9, 0.9]", "haa = [-0.2, 0.2]");
        let e = inverse(&m, &rel(&m, [0.0, 0.05, 0.0, 0.0, 0.0, 0.0])).unwrap_err();
        assert!(
            matches!(e, IkError::JointLimit { joint: Joint { kind: JointKind::Haa, .. }, value, .. } if value.abs() > 0.2),
            "{e:?}"
        );
        let m = edited("kfe = [-2.8, 2.8]", "kfe = [-1.7, 1.7]");
        let e = inverse(&m, &rel(&m, [0.0, 0.0, -0.03, 0.0, 0.0, 0.0])).unwrap_err();
        assert!(
            matches!(e, IkError::JointLimit { joint: Joint { leg: Leg::FL, kind: JointKind::Kfe }, value, min, .. } if value < min),
            "{e:?}"
        );
    }

    #[test]
    fn pivot_limit() {
        let m = model();
        let e = inverse(&m, &rel(&m, [0.1, 0.0, 0.0, 0.0, 0.0, 0.0])).unwrap_err();
        match e {
            IkError::Pivot { angle, max, .. } => {
                assert!(angle > max);
                assert!((max - 30f64.to_radians()).abs() < 1e-12);
            }
            _ => panic!("{e:?}"),
        }
        assert!(e.to_string().contains("beyond its 30.0° maximum"), "{e}");
        // the hint names what the pose does: here only a sideways offset
        assert!(
            e.to_string()
                .ends_with("maximum: reduce the sideways offset"),
            "{e}"
        );
        assert!(inverse_unchecked(&m, &rel(&m, [0.1, 0.0, 0.0, 0.0, 0.0, 0.0])).is_ok());
    }

    #[test]
    fn margins_at_home_and_near_a_limit() {
        let m = model();
        let at_home = check(&m, &m.home).unwrap();
        for c in 0..4 {
            assert!((at_home.pivot[c] - m.max_pivot).abs() < 1e-9);
        }
        let q = inverse(&m, &m.home).unwrap();
        for (j, qj) in q.iter().enumerate() {
            let want = (qj - m.joint_min[j]).min(m.joint_max[j] - qj);
            assert!((at_home.joint[j] - want).abs() < 1e-12);
        }
        assert!(at_home.reach.iter().all(|r| *r > 0.01));
        // Close to the x pivot limit the pivot is the binding limit, with a small margin.
        let near = check(&m, &rel(&m, [0.097, 0.0, 0.0, 0.0, 0.0, 0.0])).unwrap();
        assert!(
            matches!(near.smallest, Limit::Pivot(_)),
            "{:?}",
            near.smallest
        );
        assert!(near.margin > 0.0 && near.margin < 0.02, "{}", near.margin);
        // Over the limit: the same error as inverse.
        let p = rel(&m, [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(check(&m, &p).unwrap_err(), inverse(&m, &p).unwrap_err());
    }

    #[test]
    fn probe_finds_the_machine_limits() {
        let m = model();
        let r = workspace_probe(&m);
        for (axis, &(lo, hi)) in r.iter().enumerate() {
            assert!(lo < 0.0 && hi > 0.0, "axis {axis}");
            // Just inside: reachable; just beyond: a machine limit.
            for end in [lo, hi] {
                let mut off = [0.0; 6];
                off[axis] = end * (1.0 - 1e-6);
                assert!(reachable_offset(&m, off).is_ok(), "axis {axis} {end}");
                assert!(probe_stop(&m, axis, end).is_some(), "axis {axis} {end}");
            }
        }
        // Symmetric in x, y and the angles; the platform and legs are mirror-symmetric.
        for axis in [0, 1, 3, 4, 5] {
            assert!(
                (r[axis].0 + r[axis].1).abs() < 1e-6,
                "axis {axis}: {:?}",
                r[axis]
            );
        }
    }

    /// The room from home is the probe's range clipped to the workspace
    /// box; 15 mm up, the room down grows by 15 mm and the room up shrinks
    /// (the same limit, reached from nearer); each end names a limit that
    /// is really violated just beyond it.
    #[test]
    fn room_to_move_is_the_travel_to_the_first_limit() {
        let m = model();
        let probe = workspace_probe(&m);
        let home = room(&m, &[0.0; 6]);
        for axis in 0..6 {
            let (lo, hi) = probe[axis];
            let want = [
                (-lo).min(-m.limits.workspace_min[axis]),
                hi.min(m.limits.workspace_max[axis]),
            ];
            for k in 0..2 {
                assert!((home.travel[axis][k] - want[k]).abs() < 1e-6, "{axis} {k}");
                assert!(home.binds[axis][k].is_some(), "{axis} {k}");
            }
        }
        let up = room(&m, &[0.0, 0.0, 0.015, 0.0, 0.0, 0.0]);
        assert!((up.travel[2][0] - (home.travel[2][0] + 0.015)).abs() < 1e-6);
        assert!((up.travel[2][1] - (home.travel[2][1] - 0.015)).abs() < 1e-6);
        assert_eq!(
            up.binds[2][1].as_ref().and_then(limit_of),
            home.binds[2][1].as_ref().and_then(limit_of)
        );
    }
}

//! Frames and checks, no I/O: a `PoseStamped` of `platform` in `base`
//! becomes the protocol's pose relative to home, or a [`Refusal`] saying
//! what is wrong; the engine's status becomes poses and transforms.
//!
//! Frames (REP 103: SI, x forward, y left, z up, quaternions):
//! - `base`: the world frame W of the robot description (fixed, on the
//!   floor under the platform);
//! - `platform`: the platform frame P, whose pose in `base` is what a
//!   script moves (home is the description's `[home]` pose);
//! - `robot`: the Solo-12's own frame, mounted upside down in `base`
//!   (the description's mounting; on `/tf_static`).

use crate::msg::{
    FollowJointTrajectoryGoal, FollowJointTrajectoryResult, Point, Pose, PoseStamped, Quaternion,
    Transform, Twist,
};
use engine::pose::{Coords, Pose as EnginePose};
use engine::robot::RobotModel;
use nalgebra::{Isometry3, Quaternion as NQuaternion, Translation3, UnitQuaternion, Vector3};

/// The fixed frame of every command and measurement.
pub const BASE_FRAME: &str = "base";
/// The moving platform's frame.
pub const PLATFORM_FRAME: &str = "platform";
/// The robot's own frame (the mounting, on `/tf_static`).
pub const ROBOT_FRAME: &str = "robot";

/// How far a quaternion's norm may be from 1 (senders that normalise in
/// `float32` are within 1e-6).
pub const QUATERNION_TOLERANCE: f64 = 1e-3;
/// A stamp later than the node's clock by more than this is refused (s).
pub const FUTURE_TOLERANCE: f64 = 0.5;
/// A stamp older than the node's clock by more than this is refused (s).
pub const PAST_TOLERANCE: f64 = 1.0;

/// Why a command was not taken.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Refusal {
    /// `header.frame_id` is not `base`.
    Frame,
    /// A NaN or an infinity.
    NotFinite,
    /// The quaternion's norm (given) is not 1.
    NotUnit(f64),
    /// The stamp is this many seconds ahead of the node's clock.
    Future(f64),
    /// The stamp is this many seconds behind the node's clock.
    Past(f64),
    /// Another node holds the stream (a second commanding publisher).
    SecondCommander,
    /// Another client of the remote protocol holds control.
    Busy,
    /// The platform is stopped: `~/recover` first.
    Stopped,
    /// Beyond a limit (the engine's sentence is in `~/status`).
    Limit,
    /// Another node of the same name is in the domain: commands are not
    /// taken while it is.
    Duplicate,
    /// A trajectory goal this platform cannot play as given (the sentence
    /// is the [`GoalRefusal`]'s).
    Goal,
}

impl Refusal {
    /// A short key for counters and `~/status`.
    pub fn key(self) -> &'static str {
        match self {
            Refusal::Frame => "frame",
            Refusal::NotFinite => "not_finite",
            Refusal::NotUnit(_) => "not_unit",
            Refusal::Future(_) => "future",
            Refusal::Past(_) => "past",
            Refusal::SecondCommander => "second_commander",
            Refusal::Busy => "busy",
            Refusal::Stopped => "stopped",
            Refusal::Limit => "limit",
            Refusal::Duplicate => "duplicate_node",
            Refusal::Goal => "goal",
        }
    }

    /// Every key, in the order `~/status` lists them.
    pub const KEYS: [&'static str; 11] = [
        "frame",
        "not_finite",
        "not_unit",
        "future",
        "past",
        "second_commander",
        "busy",
        "stopped",
        "limit",
        "duplicate_node",
        "goal",
    ];

    /// Index of [`Refusal::key`] in [`Refusal::KEYS`].
    pub fn index(self) -> usize {
        Refusal::KEYS
            .iter()
            .position(|k| *k == self.key())
            .unwrap_or(0)
    }
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::Frame => write!(
                f,
                "header.frame_id is not `{BASE_FRAME}`: commands are poses of `{PLATFORM_FRAME}` in `{BASE_FRAME}`; transform them first"
            ),
            Refusal::NotFinite => write!(f, "a NaN or an infinity in the message: nothing moved"),
            Refusal::NotUnit(n) => write!(
                f,
                "the orientation's quaternion has norm {n:.4}, not 1 (tolerance {QUATERNION_TOLERANCE}): normalise it"
            ),
            Refusal::Future(s) => write!(
                f,
                "header.stamp is {s:.3} s ahead of this machine's clock (more than {FUTURE_TOLERANCE} s): synchronise the clocks, or send a zero stamp"
            ),
            Refusal::Past(s) => write!(
                f,
                "header.stamp is {s:.3} s old (more than {PAST_TOLERANCE} s): a late message is not played; synchronise the clocks, or send a zero stamp"
            ),
            Refusal::SecondCommander => write!(
                f,
                "another publisher's stream holds control: one commanding node at a time (it gives control up after 1 s of quiet)"
            ),
            Refusal::Busy => write!(
                f,
                "another client of the remote protocol holds control: wait until it releases it"
            ),
            Refusal::Stopped => write!(f, "the platform is stopped: call ~/recover to move again"),
            Refusal::Limit => write!(f, "beyond a limit: the platform holds the last good target"),
            Refusal::Goal => write!(
                f,
                "the trajectory goal is not one this platform plays: nothing moved"
            ),
            Refusal::Duplicate => write!(
                f,
                "another node of this name is in the domain: commands are refused until it leaves (give --ros2-namespace)"
            ),
        }
    }
}

/// The stamp check: `stamp` and `now` in seconds since the Unix epoch; a
/// zero stamp (the sender did not stamp) passes.
pub fn check_stamp(stamp: f64, now: f64) -> Result<(), Refusal> {
    if stamp == 0.0 {
        return Ok(());
    }
    let ahead = stamp - now;
    if ahead > FUTURE_TOLERANCE {
        return Err(Refusal::Future(ahead));
    }
    if -ahead > PAST_TOLERANCE {
        return Err(Refusal::Past(-ahead));
    }
    Ok(())
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// The pose of `platform` in `base` a `pose_cmd` gives, as coordinates
/// relative to home (m, rad), after the frame, finiteness and
/// unit-quaternion checks (the stamp is checked by [`check_stamp`]).
pub fn pose_cmd(model: &RobotModel, m: &PoseStamped) -> Result<Coords, Refusal> {
    if m.header.frame_id != BASE_FRAME {
        return Err(Refusal::Frame);
    }
    let p = m.pose.position;
    let q = m.pose.orientation;
    if !finite(&[p.x, p.y, p.z, q.x, q.y, q.z, q.w]) {
        return Err(Refusal::NotFinite);
    }
    let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    if (norm - 1.0).abs() > QUATERNION_TOLERANCE {
        return Err(Refusal::NotUnit(norm));
    }
    let rot = UnitQuaternion::from_quaternion(NQuaternion::new(q.w, q.x, q.y, q.z));
    let abs = EnginePose(Isometry3::from_parts(Translation3::new(p.x, p.y, p.z), rot));
    Ok(abs.relative(&model.home))
}

/// A `twist_cmd`'s velocity (m/s and rad/s in `base`) as the protocol's
/// per-axis jog velocity relative to home (m/s, rad/s): the linear part
/// rotated into the home frame, the angular part taken as the rates of
/// roll, pitch and yaw (exact at home, where the jog starts).
pub fn twist_cmd(model: &RobotModel, frame_id: &str, t: &Twist) -> Result<Coords, Refusal> {
    if frame_id != BASE_FRAME {
        return Err(Refusal::Frame);
    }
    let (l, a) = (t.linear, t.angular);
    if !finite(&[l.x, l.y, l.z, a.x, a.y, a.z]) {
        return Err(Refusal::NotFinite);
    }
    let inv = model.home.0.rotation.inverse();
    let v = inv * Vector3::new(l.x, l.y, l.z);
    let w = inv * Vector3::new(a.x, a.y, a.z);
    Ok([v.x, v.y, v.z, w.x, w.y, w.z])
}

/// The one multi-DOF joint of a trajectory goal: the platform.
pub const PLATFORM_JOINT: &str = PLATFORM_FRAME;

/// Most points a trajectory goal may have: the protocol's message (1 MiB
/// of JSON) holds them with room to spare; resample a longer one.
pub const MAX_GOAL_POINTS: usize = 5000;

/// Why a trajectory goal is not played: the reason counted in `~/status`
/// and the sentence of the action's result.
#[derive(Clone, Debug, PartialEq)]
pub struct GoalRefusal {
    pub reason: Refusal,
    pub message: String,
}

impl GoalRefusal {
    fn new(reason: Refusal, message: String) -> GoalRefusal {
        GoalRefusal { reason, message }
    }

    fn of(reason: Refusal, at: &str) -> GoalRefusal {
        GoalRefusal::new(reason, format!("{at}: {reason}"))
    }

    /// The result's `error_code` for this refusal.
    pub fn error_code(&self) -> i32 {
        match self.reason {
            Refusal::Past(_) => FollowJointTrajectoryResult::OLD_HEADER_TIMESTAMP,
            Refusal::Goal if self.message.contains("joint") => {
                FollowJointTrajectoryResult::INVALID_JOINTS
            }
            _ => FollowJointTrajectoryResult::INVALID_GOAL,
        }
    }
}

impl std::fmt::Display for GoalRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for GoalRefusal {}

/// A `FollowJointTrajectory` goal as the protocol's trajectory rows
/// `[t, x, y, z, roll, pitch, yaw]` (s, mm, deg, relative to home).
///
/// The goal must carry only the multi-DOF trajectory of the one joint
/// [`PLATFORM_JOINT`] (the pose of `platform` in `base`, one transform a
/// point); the joint-space `trajectory` must be empty (the twelve leg
/// joints are the engine's to solve). Times from start must increase;
/// the points' velocities and accelerations are not used (the played
/// motion is smooth through the poses). A first point after t = 0 is
/// reached from `from` (the platform's target now, relative to home),
/// which becomes the row at t = 0. `now` is this machine's clock (s since
/// the epoch) for the header's stamp.
pub fn trajectory_rows(
    model: &RobotModel,
    goal: &FollowJointTrajectoryGoal,
    from: &Coords,
    now: f64,
) -> Result<Vec<[f64; 7]>, GoalRefusal> {
    let jt = &goal.trajectory;
    if !jt.joint_names.is_empty() || !jt.points.is_empty() {
        return Err(GoalRefusal::new(
            Refusal::Goal,
            format!(
                "`trajectory` names joints {:?}: this platform is moved by the pose of its one joint `{PLATFORM_JOINT}` in `multi_dof_trajectory`; leave `trajectory` empty",
                jt.joint_names
            ),
        ));
    }
    let mt = &goal.multi_dof_trajectory;
    if mt.joint_names.len() != 1 || mt.joint_names[0] != PLATFORM_JOINT {
        return Err(GoalRefusal::new(
            Refusal::Goal,
            format!(
                "`multi_dof_trajectory.joint_names` is {:?}: give the one joint [\"{PLATFORM_JOINT}\"]",
                mt.joint_names
            ),
        ));
    }
    if mt.header.frame_id != BASE_FRAME {
        return Err(GoalRefusal::of(
            Refusal::Frame,
            "multi_dof_trajectory.header.frame_id",
        ));
    }
    check_stamp(mt.header.stamp.secs(), now)
        .map_err(|r| GoalRefusal::of(r, "multi_dof_trajectory.header.stamp"))?;
    if mt.points.is_empty() {
        return Err(GoalRefusal::new(
            Refusal::Goal,
            "`multi_dof_trajectory.points` is empty: give the timed poses to play".into(),
        ));
    }
    if mt.points.len() > MAX_GOAL_POINTS {
        return Err(GoalRefusal::new(
            Refusal::Goal,
            format!(
                "{} points are more than {MAX_GOAL_POINTS}: resample the trajectory (the played motion is smooth through its points)",
                mt.points.len()
            ),
        ));
    }
    let mut rows = Vec::with_capacity(mt.points.len() + 1);
    let mut prev = -1.0;
    for (i, pt) in mt.points.iter().enumerate() {
        let at = format!("point {i}");
        if pt.transforms.len() != 1 {
            return Err(GoalRefusal::new(
                Refusal::Goal,
                format!(
                    "{at} has {} transforms: give one, the pose of the one joint `{PLATFORM_JOINT}`",
                    pt.transforms.len()
                ),
            ));
        }
        let t = pt.time_from_start.secs();
        if t <= prev {
            return Err(GoalRefusal::new(
                Refusal::Goal,
                format!(
                    "{at} has time_from_start {t:.3} s, not after the point before it ({prev:.3} s): times must increase"
                ),
            ));
        }
        prev = t;
        let tr = &pt.transforms[0];
        let pose = PoseStamped {
            header: crate::msg::Header {
                frame_id: BASE_FRAME.into(),
                ..Default::default()
            },
            pose: Pose {
                position: tr.translation,
                orientation: tr.rotation,
            },
        };
        let rel = pose_cmd(model, &pose).map_err(|r| GoalRefusal::of(r, &at))?;
        let c = engine::units::coords_from_si(rel);
        if i == 0 && t > 0.0 {
            let f = engine::units::coords_from_si(*from);
            rows.push([0.0, f[0], f[1], f[2], f[3], f[4], f[5]]);
        }
        rows.push([t, c[0], c[1], c[2], c[3], c[4], c[5]]);
    }
    if rows.len() < 2 {
        return Err(GoalRefusal::new(
            Refusal::Goal,
            "one point at time_from_start 0 is no motion: give it a time after 0 to move there"
                .into(),
        ));
    }
    Ok(rows)
}

/// The absolute pose of `platform` in `base` of coordinates relative to
/// home (m, rad).
pub fn absolute(model: &RobotModel, rel: &Coords) -> Pose {
    iso_pose(&EnginePose::from_relative(&model.home, *rel).0)
}

/// An isometry as a `geometry_msgs/Pose`.
pub fn iso_pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation;
    Pose {
        position: Point {
            x: t.x,
            y: t.y,
            z: t.z,
        },
        orientation: Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        },
    }
}

/// How far `desired` is from `actual`, both in `base`: the translation's
/// difference and the rotation taking `actual`'s orientation to
/// `desired`'s (both expressed in `base`).
pub fn pose_error(desired: &Pose, actual: &Pose) -> Pose {
    let q = |p: &Pose| {
        let o = p.orientation;
        UnitQuaternion::from_quaternion(NQuaternion::new(o.w, o.x, o.y, o.z))
    };
    let r = q(desired) * q(actual).inverse();
    let (d, a) = (desired.position, actual.position);
    Pose {
        position: Point {
            x: d.x - a.x,
            y: d.y - a.y,
            z: d.z - a.z,
        },
        orientation: Quaternion {
            x: r.i,
            y: r.j,
            z: r.k,
            w: r.w,
        },
    }
}

/// A `geometry_msgs/Pose` as a `Transform`.
pub fn transform(p: &Pose) -> Transform {
    Transform {
        translation: p.position,
        rotation: p.orientation,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{Header, Time};

    fn model() -> RobotModel {
        RobotModel::default_model()
    }

    fn cmd(frame: &str, pose: Pose) -> PoseStamped {
        PoseStamped {
            header: Header {
                stamp: Time::default(),
                frame_id: frame.into(),
            },
            pose,
        }
    }

    #[test]
    fn home_in_base_is_zero_relative_and_back() {
        let m = model();
        let home = iso_pose(&m.home.0);
        let rel = pose_cmd(&m, &cmd("base", home)).unwrap();
        assert!(rel.iter().all(|v| v.abs() < 1e-12), "{rel:?}");
        // 10 mm up and 5° of yaw, out and in again.
        let want = [0.0, 0.0, 0.01, 0.0, 0.0, 5f64.to_radians()];
        let p = absolute(&m, &want);
        assert!((p.position.z - (m.home.0.translation.vector.z + 0.01)).abs() < 1e-12);
        let back = pose_cmd(&m, &cmd("base", p)).unwrap();
        for i in 0..6 {
            assert!((back[i] - want[i]).abs() < 1e-12, "{back:?}");
        }
    }

    #[test]
    fn bad_poses_are_refused_with_their_reason() {
        let m = model();
        let home = iso_pose(&m.home.0);
        assert_eq!(pose_cmd(&m, &cmd("world", home)), Err(Refusal::Frame));
        assert_eq!(pose_cmd(&m, &cmd("", home)), Err(Refusal::Frame));
        let mut nan = home;
        nan.position.y = f64::NAN;
        assert_eq!(pose_cmd(&m, &cmd("base", nan)), Err(Refusal::NotFinite));
        let mut long = home;
        long.orientation.w = 2.0;
        match pose_cmd(&m, &cmd("base", long)) {
            Err(Refusal::NotUnit(n)) => assert!((n - 2.0).abs() < 1e-12),
            other => panic!("{other:?}"),
        }
        let mut zero = home;
        zero.orientation.w = 0.0;
        assert!(matches!(
            pose_cmd(&m, &cmd("base", zero)),
            Err(Refusal::NotUnit(_))
        ));
        // Within the tolerance: taken.
        let mut near = home;
        near.orientation.w = 1.0 + QUATERNION_TOLERANCE / 2.0;
        assert!(pose_cmd(&m, &cmd("base", near)).is_ok());
    }

    #[test]
    fn stamps_from_the_future_or_far_past_are_refused() {
        let now = 1_700_000_000.0;
        assert_eq!(check_stamp(0.0, now), Ok(()));
        assert_eq!(check_stamp(now - 0.2, now), Ok(()));
        assert_eq!(check_stamp(now + 0.2, now), Ok(()));
        assert!(
            matches!(check_stamp(now + 2.0, now), Err(Refusal::Future(s)) if (s - 2.0).abs() < 1e-6)
        );
        assert!(
            matches!(check_stamp(now - 5.0, now), Err(Refusal::Past(s)) if (s - 5.0).abs() < 1e-6)
        );
    }

    #[test]
    fn twist_in_base_is_a_jog_velocity() {
        let m = model();
        let t = Twist {
            linear: Point {
                x: 0.0,
                y: 0.0,
                z: 0.01,
            },
            angular: Point::default(),
        };
        let v = twist_cmd(&m, "base", &t).unwrap();
        // Home is level: z up stays z up.
        assert!((v[2] - 0.01).abs() < 1e-12, "{v:?}");
        assert_eq!(twist_cmd(&m, "platform", &t), Err(Refusal::Frame));
        let mut bad = t;
        bad.angular.x = f64::INFINITY;
        assert_eq!(twist_cmd(&m, "base", &bad), Err(Refusal::NotFinite));
    }

    fn goal(points: &[(f64, f64)]) -> FollowJointTrajectoryGoal {
        use crate::msg::{Duration, MultiDofJointTrajectory, MultiDofJointTrajectoryPoint};
        let m = model();
        let home = iso_pose(&m.home.0);
        FollowJointTrajectoryGoal {
            multi_dof_trajectory: MultiDofJointTrajectory {
                header: Header {
                    stamp: Time::default(),
                    frame_id: "base".into(),
                },
                joint_names: vec!["platform".into()],
                points: points
                    .iter()
                    .map(|&(t, dz)| {
                        let mut p = home;
                        p.position.z += dz;
                        MultiDofJointTrajectoryPoint {
                            transforms: vec![transform(&p)],
                            time_from_start: Duration::from_secs(t),
                            ..Default::default()
                        }
                    })
                    .collect(),
            },
            ..Default::default()
        }
    }

    #[test]
    fn a_goal_becomes_rows_relative_to_home_from_where_the_platform_is() {
        let m = model();
        let from = [0.0, 0.0, 0.002, 0.0, 0.0, 0.0];
        let rows = trajectory_rows(&m, &goal(&[(1.0, 0.005), (2.0, 0.005)]), &from, 0.0).unwrap();
        assert_eq!(rows.len(), 3);
        // The first point after 0 is reached from the platform's target.
        assert_eq!(rows[0][0], 0.0);
        assert!((rows[0][3] - 2.0).abs() < 1e-9, "{rows:?}");
        assert!((rows[1][0] - 1.0).abs() < 1e-9);
        assert!((rows[1][3] - 5.0).abs() < 1e-9, "{rows:?}");
        // Starting at 0, the goal's own first point is the first row.
        let rows = trajectory_rows(&m, &goal(&[(0.0, 0.0), (1.0, 0.005)]), &from, 0.0).unwrap();
        assert_eq!(rows.len(), 2);
        assert!(rows[0][3].abs() < 1e-9, "{rows:?}");
    }

    #[test]
    fn bad_goals_are_refused_with_their_reason() {
        let m = model();
        let from = [0.0; 6];
        let refuse =
            |g: &FollowJointTrajectoryGoal| trajectory_rows(&m, g, &from, 1000.0).unwrap_err();
        let mut g = goal(&[(1.0, 0.0)]);
        g.multi_dof_trajectory.joint_names = vec!["tool0".into()];
        let r = refuse(&g);
        assert_eq!(r.reason, Refusal::Goal);
        assert_eq!(r.error_code(), FollowJointTrajectoryResult::INVALID_JOINTS);
        assert!(r.message.contains("tool0"), "{r}");
        let mut g = goal(&[(1.0, 0.0)]);
        g.trajectory.joint_names = vec!["FL_HAA".into()];
        assert_eq!(refuse(&g).reason, Refusal::Goal);
        let mut g = goal(&[(1.0, 0.0)]);
        g.multi_dof_trajectory.header.frame_id = "world".into();
        assert_eq!(refuse(&g).reason, Refusal::Frame);
        let mut g = goal(&[(1.0, 0.0)]);
        g.multi_dof_trajectory.header.stamp = Time::from_secs(900.0);
        let r = refuse(&g);
        assert!(matches!(r.reason, Refusal::Past(_)), "{r:?}");
        assert_eq!(
            r.error_code(),
            FollowJointTrajectoryResult::OLD_HEADER_TIMESTAMP
        );
        let mut g = goal(&[(1.0, 0.0), (2.0, 0.0)]);
        g.multi_dof_trajectory.points[1].transforms[0].rotation.w = 0.5;
        let r = refuse(&g);
        assert!(matches!(r.reason, Refusal::NotUnit(_)), "{r:?}");
        assert!(r.message.starts_with("point 1"), "{r}");
        let mut g = goal(&[(1.0, 0.0)]);
        g.multi_dof_trajectory.points[0].transforms[0].translation.x = f64::NAN;
        assert_eq!(refuse(&g).reason, Refusal::NotFinite);
        let r = refuse(&goal(&[(1.0, 0.0), (1.0, 0.001)]));
        assert!(r.message.contains("must increase"), "{r}");
        assert!(refuse(&goal(&[])).message.contains("empty"));
        assert!(refuse(&goal(&[(0.0, 0.0)])).message.contains("no motion"));
        let mut g = goal(&[(1.0, 0.0)]);
        g.multi_dof_trajectory.points[0].transforms.clear();
        assert!(refuse(&g).message.contains("0 transforms"));
    }

    #[test]
    fn every_refusal_has_a_key_and_a_sentence() {
        for r in [
            Refusal::Frame,
            Refusal::NotFinite,
            Refusal::NotUnit(0.5),
            Refusal::Future(1.0),
            Refusal::Past(2.0),
            Refusal::SecondCommander,
            Refusal::Busy,
            Refusal::Stopped,
            Refusal::Limit,
            Refusal::Duplicate,
            Refusal::Goal,
        ] {
            assert_eq!(Refusal::KEYS[r.index()], r.key());
            assert!(r.to_string().len() > 20);
        }
    }
}

//! The ROS 2 messages the node speaks, as serde structs whose field order
//! is the interface definition's: CDR (the DDS wire encoding) is the
//! fields in order, each aligned to its own size from the body's start,
//! a string as a `u32` length counting its NUL and the bytes with the NUL,
//! a sequence as a `u32` count and the elements. The tests below compare
//! each type's encoding with bytes written by hand from the `.msg` files.
//!
//! Only what the node publishes or takes is here: `builtin_interfaces`,
//! `std_msgs/Header`, `geometry_msgs` (`PoseStamped`, `TwistStamped`,
//! `TransformStamped`), `tf2_msgs/TFMessage`, `sensor_msgs/JointState`,
//! `diagnostic_msgs`, `std_srvs/Trigger`, and the goal, result and
//! feedback of `control_msgs/action/FollowJointTrajectory` (Jazzy's,
//! control_msgs 5.8) with the `trajectory_msgs` they carry.

use ros2_client::Message;
use serde::{Deserialize, Serialize};

/// `builtin_interfaces/Time`: seconds and nanoseconds since the Unix epoch.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// From seconds since the Unix epoch.
    pub fn from_secs(s: f64) -> Time {
        let sec = s.floor();
        let nanosec = ((s - sec) * 1e9).round().min(999_999_999.0) as u32;
        Time {
            sec: sec as i32,
            nanosec,
        }
    }

    /// Seconds since the Unix epoch.
    pub fn secs(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }

    /// Whether this is the zero stamp (the sender did not stamp).
    pub fn is_zero(&self) -> bool {
        self.sec == 0 && self.nanosec == 0
    }
}

/// `std_msgs/Header`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `geometry_msgs/Point` (m).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/Vector3`.
pub type Vector3 = Point;

/// `geometry_msgs/Quaternion` (`x, y, z, w`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/Pose`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// `geometry_msgs/PoseStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}
impl Message for PoseStamped {}

/// `geometry_msgs/Twist` (m/s, rad/s).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

/// `geometry_msgs/TwistStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistStamped {
    pub header: Header,
    pub twist: Twist,
}
impl Message for TwistStamped {}

/// `geometry_msgs/Transform`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

/// `geometry_msgs/TransformStamped`: `child_frame_id` in `header.frame_id`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

/// `tf2_msgs/TFMessage` (on `/tf` and `/tf_static`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}
impl Message for TfMessage {}

/// `sensor_msgs/JointState`: rad, rad/s, and (here) motor current in A
/// as the effort.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}
impl Message for JointState {}

/// `diagnostic_msgs/KeyValue`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct KeyValue {
    pub key: String,
    pub value: String,
}

/// `diagnostic_msgs/DiagnosticStatus` (also the node's `~/status`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// [`OK`](DiagnosticStatus::OK), `WARN`, `ERROR` or `STALE`.
    pub level: u8,
    pub name: String,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<KeyValue>,
}
impl Message for DiagnosticStatus {}

impl DiagnosticStatus {
    pub const OK: u8 = 0;
    pub const WARN: u8 = 1;
    pub const ERROR: u8 = 2;
    pub const STALE: u8 = 3;

    /// The value of `key`, if present.
    pub fn value(&self, key: &str) -> Option<&str> {
        self.values
            .iter()
            .find(|kv| kv.key == key)
            .map(|kv| kv.value.as_str())
    }
}

/// `diagnostic_msgs/DiagnosticArray` (on `/diagnostics`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticArray {
    pub header: Header,
    pub status: Vec<DiagnosticStatus>,
}
impl Message for DiagnosticArray {}

/// `std_srvs/Trigger` request: an empty message, which ROS 2 encodes as
/// one placeholder byte.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TriggerRequest {
    pub structure_needs_at_least_one_member: u8,
}
impl Message for TriggerRequest {}

/// `std_srvs/Trigger` response.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TriggerResponse {
    pub success: bool,
    pub message: String,
}
impl Message for TriggerResponse {}

/// `builtin_interfaces/Duration`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Duration {
    pub sec: i32,
    pub nanosec: u32,
}

impl Duration {
    /// From seconds (not negative).
    pub fn from_secs(s: f64) -> Duration {
        let t = Time::from_secs(s.max(0.0));
        Duration {
            sec: t.sec,
            nanosec: t.nanosec,
        }
    }

    /// In seconds.
    pub fn secs(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// `trajectory_msgs/JointTrajectoryPoint`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectoryPoint {
    pub positions: Vec<f64>,
    pub velocities: Vec<f64>,
    pub accelerations: Vec<f64>,
    pub effort: Vec<f64>,
    pub time_from_start: Duration,
}

/// `trajectory_msgs/JointTrajectory`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectory {
    pub header: Header,
    pub joint_names: Vec<String>,
    pub points: Vec<JointTrajectoryPoint>,
}

/// `trajectory_msgs/MultiDOFJointTrajectoryPoint`: one transform (and
/// twists) per joint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiDofJointTrajectoryPoint {
    pub transforms: Vec<Transform>,
    pub velocities: Vec<Twist>,
    pub accelerations: Vec<Twist>,
    pub time_from_start: Duration,
}

/// `trajectory_msgs/MultiDOFJointTrajectory`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiDofJointTrajectory {
    pub header: Header,
    pub joint_names: Vec<String>,
    pub points: Vec<MultiDofJointTrajectoryPoint>,
}

/// `control_msgs/JointTolerance`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointTolerance {
    pub name: String,
    pub position: f64,
    pub velocity: f64,
    pub acceleration: f64,
}

/// `control_msgs/JointComponentTolerance`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointComponentTolerance {
    pub joint_name: String,
    /// `X_AXIS` 1, `Y_AXIS` 2, `Z_AXIS` 3, `TRANSLATION` 4, `ROTATION` 5.
    pub component: u16,
    pub position: f64,
    pub velocity: f64,
    pub acceleration: f64,
}

/// `control_msgs/action/FollowJointTrajectory` goal.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FollowJointTrajectoryGoal {
    pub trajectory: JointTrajectory,
    pub multi_dof_trajectory: MultiDofJointTrajectory,
    pub path_tolerance: Vec<JointTolerance>,
    pub component_path_tolerance: Vec<JointComponentTolerance>,
    pub goal_tolerance: Vec<JointTolerance>,
    pub component_goal_tolerance: Vec<JointComponentTolerance>,
    pub goal_time_tolerance: Duration,
}
impl Message for FollowJointTrajectoryGoal {}

/// `control_msgs/action/FollowJointTrajectory` result.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FollowJointTrajectoryResult {
    /// [`SUCCESSFUL`](FollowJointTrajectoryResult::SUCCESSFUL) or a
    /// negative code.
    pub error_code: i32,
    pub error_string: String,
}
impl Message for FollowJointTrajectoryResult {}

impl FollowJointTrajectoryResult {
    pub const SUCCESSFUL: i32 = 0;
    pub const INVALID_GOAL: i32 = -1;
    pub const INVALID_JOINTS: i32 = -2;
    pub const OLD_HEADER_TIMESTAMP: i32 = -3;
    pub const PATH_TOLERANCE_VIOLATED: i32 = -4;
    pub const GOAL_TOLERANCE_VIOLATED: i32 = -5;
}

/// `control_msgs/action/FollowJointTrajectory` feedback.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FollowJointTrajectoryFeedback {
    pub header: Header,
    pub joint_names: Vec<String>,
    pub desired: JointTrajectoryPoint,
    pub actual: JointTrajectoryPoint,
    pub error: JointTrajectoryPoint,
    pub multi_dof_joint_names: Vec<String>,
    pub multi_dof_desired: MultiDofJointTrajectoryPoint,
    pub multi_dof_actual: MultiDofJointTrajectoryPoint,
    pub multi_dof_error: MultiDofJointTrajectoryPoint,
}
impl Message for FollowJointTrajectoryFeedback {}

#[cfg(test)]
mod tests {
    use super::*;
    use ros2_client::dds::rustdds::cdr_encoding;
    use serde::de::DeserializeOwned;

    /// The CDR (little-endian) body of `m`: what follows the 4-byte
    /// encapsulation header `00 01 00 00` in a DDS sample.
    fn cdr<T: Serialize>(m: &T) -> Vec<u8> {
        cdr_encoding::to_vec::<T, byteorder::LittleEndian>(m).unwrap()
    }

    fn back<T: DeserializeOwned>(b: &[u8]) -> T {
        cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(b)
            .unwrap()
            .0
    }

    fn f64s(v: &[f64]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    fn header(sec: i32, nanosec: u32, frame: &str) -> Header {
        Header {
            stamp: Time { sec, nanosec },
            frame_id: frame.into(),
        }
    }

    /// `std_msgs/Header` `{stamp: {sec: 1, nanosec: 2}, frame_id: "base"}`:
    /// i32, u32, then the string's length 5 (4 letters and the NUL).
    const HEADER_BASE: [u8; 17] = [
        1, 0, 0, 0, // stamp.sec
        2, 0, 0, 0, // stamp.nanosec
        5, 0, 0, 0, b'b', b'a', b's', b'e', 0, // frame_id
    ];

    #[test]
    fn pose_stamped_is_its_msg_definition() {
        let m = PoseStamped {
            header: header(1, 2, "base"),
            pose: Pose {
                position: Point {
                    x: 0.5,
                    y: -1.0,
                    z: 2.0,
                },
                orientation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                },
            },
        };
        let mut want = HEADER_BASE.to_vec();
        // Offset 17: the first f64 is aligned to 8 → 7 bytes of padding.
        want.extend([0; 7]);
        want.extend(f64s(&[0.5, -1.0, 2.0, 0.0, 0.0, 0.0, 1.0]));
        assert_eq!(cdr(&m), want);
        assert_eq!(back::<PoseStamped>(&want), m);
    }

    #[test]
    fn twist_stamped_is_its_msg_definition() {
        let m = TwistStamped {
            header: header(-3, 999_999_999, ""),
            twist: Twist {
                linear: Point {
                    x: 0.01,
                    y: 0.0,
                    z: -0.02,
                },
                angular: Point {
                    x: 0.0,
                    y: 0.1,
                    z: 0.0,
                },
            },
        };
        let mut want = vec![];
        want.extend((-3i32).to_le_bytes());
        want.extend(999_999_999u32.to_le_bytes());
        // The empty string: length 1, its NUL; offset 13 → pad to 16.
        want.extend([1, 0, 0, 0, 0]);
        want.extend([0; 3]);
        want.extend(f64s(&[0.01, 0.0, -0.02, 0.0, 0.1, 0.0]));
        assert_eq!(cdr(&m), want);
        assert_eq!(back::<TwistStamped>(&want), m);
    }

    #[test]
    fn joint_state_is_its_msg_definition() {
        let m = JointState {
            header: header(1, 2, "base"),
            name: vec!["FL_HAA".into(), "FL_HFE".into()],
            position: vec![0.25, -0.5],
            velocity: vec![1.0, 2.0],
            effort: vec![],
        };
        let mut want = HEADER_BASE.to_vec();
        // Offset 17 → the sequence count is aligned to 4 (pad 3).
        want.extend([0; 3]);
        want.extend([2, 0, 0, 0]); // name: 2 strings
        want.extend([7, 0, 0, 0]);
        want.extend(b"FL_HAA\0"); // ends at 35
        want.extend([0]); // the next length at 36
        want.extend([7, 0, 0, 0]);
        want.extend(b"FL_HFE\0"); // ends at 47
        want.extend([0]); // the count at 48
        want.extend([2, 0, 0, 0]); // position: count at 48, f64s at 56
        want.extend([0; 4]);
        want.extend(f64s(&[0.25, -0.5])); // ends at 72
        want.extend([2, 0, 0, 0]); // velocity: count at 72, f64s at 80
        want.extend([0; 4]);
        want.extend(f64s(&[1.0, 2.0])); // ends at 96
        want.extend([0, 0, 0, 0]); // effort: empty
        assert_eq!(cdr(&m), want);
        assert_eq!(back::<JointState>(&want), m);
    }

    #[test]
    fn tf_message_is_its_msg_definition() {
        let m = TfMessage {
            transforms: vec![TransformStamped {
                header: header(1, 2, "base"),
                child_frame_id: "platform".into(),
                transform: Transform {
                    translation: Point {
                        x: 0.0,
                        y: 0.0,
                        z: 0.25,
                    },
                    rotation: Quaternion::default(),
                },
            }],
        };
        let mut want = vec![1, 0, 0, 0]; // one transform
        want.extend(HEADER_BASE); // at 4..21
        want.extend([0; 3]); // the string length at 24
        want.extend([9, 0, 0, 0]);
        want.extend(b"platform\0"); // ends at 37
        want.extend([0; 3]); // the f64s at 40
        want.extend(f64s(&[0.0, 0.0, 0.25, 0.0, 0.0, 0.0, 1.0]));
        assert_eq!(cdr(&m), want);
        assert_eq!(back::<TfMessage>(&want), m);
    }

    #[test]
    fn diagnostic_array_is_its_msg_definition() {
        let m = DiagnosticArray {
            header: header(1, 2, ""),
            status: vec![DiagnosticStatus {
                level: DiagnosticStatus::WARN,
                name: "mp".into(),
                message: "ok".into(),
                hardware_id: "".into(),
                values: vec![KeyValue {
                    key: "a".into(),
                    value: "b".into(),
                }],
            }],
        };
        let mut want = vec![1, 0, 0, 0, 2, 0, 0, 0]; // stamp
        want.extend([1, 0, 0, 0, 0]); // frame_id "", ends at 13
        want.extend([0; 3]);
        want.extend([1, 0, 0, 0]); // one status, at 16
        want.extend([1]); // level (a byte, no alignment), at 20
        want.extend([0; 3]);
        want.extend([3, 0, 0, 0]);
        want.extend(b"mp\0"); // name, ends at 31
        want.extend([0]);
        want.extend([3, 0, 0, 0]);
        want.extend(b"ok\0"); // message, ends at 39
        want.extend([0]);
        want.extend([1, 0, 0, 0, 0]); // hardware_id "", ends at 45
        want.extend([0; 3]);
        want.extend([1, 0, 0, 0]); // one key-value, at 48
        want.extend([2, 0, 0, 0]);
        want.extend(b"a\0"); // key, ends at 58
        want.extend([0; 2]);
        want.extend([2, 0, 0, 0]);
        want.extend(b"b\0"); // value
        assert_eq!(cdr(&m), want);
        assert_eq!(back::<DiagnosticArray>(&want), m);
    }

    #[test]
    fn trigger_is_its_srv_definition() {
        assert_eq!(cdr(&TriggerRequest::default()), vec![0]);
        let r = TriggerResponse {
            success: true,
            message: "held".into(),
        };
        let mut want = vec![1, 0, 0, 0]; // bool, then the length at 4
        want.extend([5, 0, 0, 0]);
        want.extend(b"held\0");
        assert_eq!(cdr(&r), want);
        assert_eq!(back::<TriggerResponse>(&want), r);
    }

    fn platform_at(z: f64) -> Transform {
        Transform {
            translation: Point { x: 0.0, y: 0.0, z },
            rotation: Quaternion::default(),
        }
    }

    #[test]
    fn follow_joint_trajectory_goal_is_its_action_definition() {
        let goal = FollowJointTrajectoryGoal {
            multi_dof_trajectory: MultiDofJointTrajectory {
                header: header(1, 2, "base"),
                joint_names: vec!["platform".into()],
                points: vec![MultiDofJointTrajectoryPoint {
                    transforms: vec![platform_at(0.25)],
                    time_from_start: Duration {
                        sec: 2,
                        nanosec: 500_000_000,
                    },
                    ..Default::default()
                }],
            },
            component_goal_tolerance: vec![JointComponentTolerance {
                joint_name: "platform".into(),
                component: 4,
                position: 0.001,
                velocity: 0.0,
                acceleration: 0.0,
            }],
            ..Default::default()
        };
        // trajectory: an empty header, no joints, no points.
        let mut want = vec![0; 8]; // stamp
        want.extend([1, 0, 0, 0, 0]); // frame_id "", ends at 13
        want.extend([0; 3]);
        want.extend([0; 4]); // joint_names: none, at 16
        want.extend([0; 4]); // points: none, at 20
                             // multi_dof_trajectory, at 24.
        want.extend(HEADER_BASE); // ends at 41
        want.extend([0; 3]);
        want.extend([1, 0, 0, 0]); // one joint name, at 44
        want.extend([9, 0, 0, 0]);
        want.extend(b"platform\0"); // ends at 61
        want.extend([0; 3]);
        want.extend([1, 0, 0, 0]); // one point, at 64
        want.extend([1, 0, 0, 0]); // one transform, at 68; its f64s at 72
        want.extend(f64s(&[0.0, 0.0, 0.25, 0.0, 0.0, 0.0, 1.0])); // ends at 128
        want.extend([0; 4]); // velocities: none
        want.extend([0; 4]); // accelerations: none
        want.extend(2i32.to_le_bytes()); // time_from_start, at 136
        want.extend(500_000_000u32.to_le_bytes());
        want.extend([0; 4]); // path_tolerance, at 144
        want.extend([0; 4]); // component_path_tolerance
        want.extend([0; 4]); // goal_tolerance
        want.extend([1, 0, 0, 0]); // component_goal_tolerance: one, at 156
        want.extend([9, 0, 0, 0]);
        want.extend(b"platform\0"); // ends at 173
        want.extend([0]); // the u16 at 174
        want.extend(4u16.to_le_bytes());
        want.extend(f64s(&[0.001, 0.0, 0.0])); // at 176
        want.extend([0; 8]); // goal_time_tolerance, at 200
        assert_eq!(cdr(&goal), want);
        assert_eq!(back::<FollowJointTrajectoryGoal>(&want), goal);

        // `_SendGoal_Request`: the goal's 16-byte UUID, then the goal (at
        // 16, already aligned: the same bytes).
        let uuid: Vec<u8> = (1..=16).collect();
        let goal_id: ros2_client::action::GoalId = back(&uuid);
        let req = ros2_client::action::SendGoalRequest { goal_id, goal };
        let mut wrapped = uuid.clone();
        wrapped.extend(&want);
        assert_eq!(cdr(&req), wrapped);
    }

    #[test]
    fn follow_joint_trajectory_result_is_its_action_definition() {
        let r = FollowJointTrajectoryResult {
            error_code: FollowJointTrajectoryResult::INVALID_GOAL,
            error_string: "no".into(),
        };
        let mut want = (-1i32).to_le_bytes().to_vec();
        want.extend([3, 0, 0, 0]);
        want.extend(b"no\0");
        assert_eq!(cdr(&r), want);
        assert_eq!(back::<FollowJointTrajectoryResult>(&want), r);
        // `_GetResult_Response`: the status as an int8 (ABORTED 6), then
        // the result aligned to 4.
        let resp = ros2_client::action::GetResultResponse {
            status: ros2_client::action::GoalStatusEnum::Aborted,
            result: r,
        };
        let mut wrapped = vec![6, 0, 0, 0];
        wrapped.extend(&want);
        assert_eq!(cdr(&resp), wrapped);
    }

    #[test]
    fn follow_joint_trajectory_feedback_is_its_action_definition() {
        let f = FollowJointTrajectoryFeedback {
            header: header(1, 2, "base"),
            multi_dof_joint_names: vec!["platform".into()],
            multi_dof_desired: MultiDofJointTrajectoryPoint {
                transforms: vec![platform_at(0.25)],
                time_from_start: Duration {
                    sec: 1,
                    nanosec: 500_000_000,
                },
                ..Default::default()
            },
            ..Default::default()
        };
        let mut want = HEADER_BASE.to_vec();
        want.extend([0; 3]);
        want.extend([0; 4]); // joint_names: none, at 20
                             // desired, actual, error: four empty sequences and a zero
                             // duration each (24 bytes), at 24, 48, 72.
        want.extend([0; 72]);
        want.extend([1, 0, 0, 0]); // multi_dof_joint_names, at 96
        want.extend([9, 0, 0, 0]);
        want.extend(b"platform\0"); // ends at 113
        want.extend([0; 3]);
        want.extend([1, 0, 0, 0]); // multi_dof_desired: one transform, at 116
        want.extend(f64s(&[0.0, 0.0, 0.25, 0.0, 0.0, 0.0, 1.0])); // at 120
        want.extend([0; 8]); // no velocities, no accelerations
        want.extend(1i32.to_le_bytes()); // time_from_start, at 184
        want.extend(500_000_000u32.to_le_bytes());
        want.extend([0; 20]); // multi_dof_actual: empty, at 192
        want.extend([0; 20]); // multi_dof_error: empty, at 212
        assert_eq!(cdr(&f), want);
        assert_eq!(back::<FollowJointTrajectoryFeedback>(&want), f);
    }

    #[test]
    fn time_from_seconds_round_trips() {
        let t = Time::from_secs(1_700_000_000.25);
        assert_eq!(
            t,
            Time {
                sec: 1_700_000_000,
                nanosec: 250_000_000
            }
        );
        assert!((t.secs() - 1_700_000_000.25).abs() < 1e-6);
        assert!(Time::default().is_zero());
    }
}

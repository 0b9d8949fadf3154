//! Exact kinematics of the platform.
//!
//! - [`inverse`](mod@inverse): closed-form IK per leg (HAA, then the planar
//!   HFE/KFE pair) on the home branch, with typed errors ([`IkError`]);
//! - [`forward`](mod@forward): joints → ball-joint centres ([`feet`]) → the
//!   platform pose by a least-squares rigid fit ([`forward`](fn@forward)),
//!   and the paper's diagonal method ([`forward_paper`]);
//! - [`differential`]: the 12×6 Jacobian `∂q/∂twist` ([`jacobian`]), joint
//!   velocities from a twist and back;
//! - [`limits`]: every limit of a pose with its margin ([`check`]) and the
//!   reachable range along each axis ([`workspace_probe`]);
//! - [`table`]: CSV tables of poses and joints (`mpscript ik`, `mpscript fk`).
//!
//! Poses are absolute (P in W, SI); joint vectors use the robot's names,
//! order and sign convention ([`crate::robot::JOINT_NAMES`]).
//!
//! ```
//! use engine::kinematics::{forward, inverse};
//! use engine::pose::Pose;
//! use engine::robot::RobotModel;
//! let model = RobotModel::default_model();
//! let pose = Pose::from_relative_mm_deg(&model.home, [10.0, 0.0, -5.0, 0.0, 3.0, 0.0]);
//! let q = inverse(&model, &pose).unwrap();
//! let est = forward(&model, &q);
//! assert!((est.pose.position() - pose.position()).norm() < 1e-9);
//! assert!(est.residual < 1e-9);
//! ```

pub mod differential;
pub mod forward;
pub mod inverse;
pub mod limits;
pub mod table;

pub use crate::robot::{Joint, Joints, Leg};
pub use differential::{jacobian, joint_velocities, twist_from_joint_velocities};
pub use forward::{feet, forward, forward_paper, leg_points, Estimate};
pub use inverse::{check_workspace, inverse, inverse_unchecked, IkError};
pub use limits::{check, limit_of, room, why_unreachable, workspace_probe, Limit, Margins, Room};

//! # mpscript ros2
//!
//! The motion platform as a node of a lab's ROS 2 graph (`mpscript serve
//! --ros2`, docs/ros2.md), on `ros2-client` and RustDDS: pure Rust, no
//! C DDS, no ROS installation.
//!
//! - [`node`]: [`start`] joins the domain as `/mpscript` and runs the
//!   node's thread ([`Ros2Handle`]); commands in (`~/pose_cmd`,
//!   `~/twist_cmd`, the `std_srvs/Trigger` services), state out
//!   (`/joint_states`, `/tf`, `/tf_static`, `~/pose`, `~/target`,
//!   `~/status`, `/diagnostics`);
//! - [`link`]: the node is a client of the process's own remote-control
//!   server, so control is one token across ROS 2, WebSocket, UDP and the
//!   prompt, and the stale rule, the limits and the dry run are the
//!   protocol's;
//! - [`convert`]: frames (`base`, `platform`, `robot`) and the checks of a
//!   command ([`Refusal`]), no I/O;
//! - [`msg`]: the ROS 2 messages as serde structs, their CDR tested byte
//!   by byte.
//!
//! Nothing here runs on the control thread.
//!
//! ```
//! use mpscript_ros2::convert::{check_stamp, Refusal};
//! // A pose stamped two seconds ahead of this machine's clock is refused.
//! assert!(matches!(check_stamp(12.0, 10.0), Err(Refusal::Future(_))));
//! ```

#![forbid(unsafe_code)]

pub mod convert;
pub mod link;
pub mod msg;
pub mod node;

pub use convert::Refusal;
pub use node::{
    parse_domain, start, NodeLink, Ros2Error, Ros2Handle, Ros2Options, Ros2Summary, NODE_NAME,
};
/// The ROS 2 library the node is built on (a peer of the node in the same
/// process: `mpscript bench ros2`).
pub use ros2_client;

//! The 3D view of the platform: what a live page draws while a run goes
//! on, and the same scene replayed in a report. The live page's server is
//! the `mpscript-view` crate, above the engine (the real-time core carries
//! no server).
//!
//! - [`scene`]: the JSON the page draws — the fixed scene from the robot
//!   description, one [`Frame`] per snapshot (legs through the robot's FK);
//! - [`assets`]: the page, its script and three.js (pinned, MIT licence
//!   kept), embedded in the binary.
//!
//! ```
//! use engine::robot::RobotModel;
//! let scene = engine::view::scene(&RobotModel::default_model());
//! assert!(scene.starts_with('{'));
//! ```

pub mod assets;
pub mod scene;

pub use scene::{scene, Frame};

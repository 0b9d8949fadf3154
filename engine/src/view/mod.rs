//! The 3D view of the platform: a live page served while a run goes on,
//! and the same scene replayed in a report.
//!
//! - [`server`]: [`ViewServer`] binds (before anything moves: a port in use
//!   or a non-local address is a [`ViewError`]) and then serves the page,
//!   its assets and a WebSocket stream of [`Frame`]s taken from the
//!   [`crate::status::StatusCell`] at 50 Hz, never blocking the control thread;
//! - [`scene`]: the JSON the page draws — the fixed scene from the robot
//!   description, one [`Frame`] per snapshot (legs through the robot's FK);
//! - [`ws`]: the handshake and frames of RFC 6455 a read-only stream needs;
//! - [`assets`]: the page, its script and three.js (pinned, MIT licence
//!   kept), embedded in the binary.
//!
//! ```no_run
//! use engine::view::ViewServer;
//! let server = ViewServer::bind("127.0.0.1:8600", false).unwrap();
//! println!("view: http://{}/", server.local_addr());
//! ```

pub mod assets;
pub mod scene;
pub mod server;
pub mod ws;

pub use scene::{scene, Frame};
pub use server::{ViewError, ViewHandle, ViewServer, DEFAULT_ADDR};

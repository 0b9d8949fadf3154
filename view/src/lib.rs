//! # mpscript view
//!
//! The live 3D view of a run, served over HTTP and WebSocket by
//! tungstenite, above the engine (the real-time core carries no server):
//! the engine's [`engine::view`] makes the scene and the frames, and owns
//! the page's files; this crate serves them.
//!
//! - [`server`]: [`ViewServer`] binds its own port (before anything moves:
//!   a port in use or a non-local address is a [`ViewError`]) and serves
//!   the page, its assets and a WebSocket stream of frames taken from the
//!   run's [`engine::status::StatusCell`] at 50 Hz, never blocking the
//!   control thread; [`View::start`] does the same for a server that has a
//!   port already (`mpscript serve`: the view at `/` of the protocol's
//!   port), which passes it the connections ([`View::answer`]);
//! - [`http`]: a request head read without consuming it (tungstenite's
//!   parser) and the short answers (the `http` crate's types).
//!
//! ```no_run
//! use view::ViewServer;
//! let server = ViewServer::bind("127.0.0.1:8600", false).unwrap();
//! println!("view: http://{}/", server.local_addr());
//! ```

#![forbid(unsafe_code)]

pub mod http;
pub mod server;

pub use server::{View, ViewError, ViewHandle, ViewServer, DEFAULT_ADDR, MAX_PAGES};

//! # Solo-12 backend
//!
//! Drives the real robot through its ODRI master board over raw Ethernet.
//!
//! - [`protocol`]: the master-board wire protocol (version 4), pure codec.

#![deny(unsafe_code)]
// Joint-indexed loops over parallel per-joint arrays read best as index loops.
#![allow(clippy::needless_range_loop)]

pub mod fake_board;
pub mod mapping;
pub mod protocol;
pub mod transport;

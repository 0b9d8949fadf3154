//! # Solo-12 backend
//!
//! Drives the real robot through its ODRI master board over raw Ethernet.
//!
//! - [`protocol`]: the master-board wire protocol (version 4), pure codec.

#![deny(unsafe_code)]

pub mod mapping;
pub mod protocol;

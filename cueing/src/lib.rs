//! Motion cueing: what a small motion base renders of a vehicle's motion.
//!
//! A pure library of codecs and filters, no I/O on its hot path:
//! - [`vehicle`]: the normalised [`VehicleState`] (specific force, angular
//!   velocity, attitude, flags, effect inputs) and its conventions;
//! - [`adapter`]: the [`Adapter`] trait and what the codecs share;
//! - [`forza`], [`f1`], [`outsim`], [`xplane`]: the games' packets, bytes ⇄
//!   state;
//! - [`decoders`]: every game's decoder by its [`Game`];
//! - [`drive`]: the recorded drive, a CSV of timed states;
//! - [`filter`]: the filter blocks (second-order sections, rate limiter);
//! - [`condition`]: the input clamp and the per-axis spike limiter;
//! - [`cue`]: the [`Cueing`] trait every cueing algorithm meets;
//! - [`effects`]: the additive effects (road texture, kerbs, engine
//!   vibration) added after the algorithm;
//! - [`washout`]: the classical washout with its safety state machine;
//! - [`optimal`]: the optimal (model-predictive) cueing inside the same
//!   safety state machine;
//! - [`evaluate`]: a maneuver through a cueing, offline: what the occupant
//!   of each would feel, and the figures that compare them;
//! - [`vestibular`]: the otolith and canal models, to measure what is felt;
//! - [`maneuver`]: vehicle models of test maneuvers (what `telemetry fake`
//!   sends).
//!
//! ```
//! use cueing::{forza, Adapter, ClassicalWashout, VehicleState, WashoutParams};
//! let mut buf = [0u8; forza::MOTORSPORT_LEN];
//! let n = forza::encode(&VehicleState::at_rest(0.0), forza::ForzaFormat::Sled, &mut buf);
//! let state = forza::Forza::new(forza::ForzaFormat::Auto).decode(&buf[..n]).unwrap().unwrap();
//! let mut w = ClassicalWashout::new(WashoutParams::default(), 100.0);
//! let target = w.step(Some(&state));
//! assert!(target.iter().all(|v| v.abs() < 1e-9), "a car at rest moves nothing");
//! ```

#![forbid(unsafe_code)]

pub mod adapter;
pub mod condition;
pub mod cue;
pub mod decoders;
pub mod drive;
pub mod effects;
pub mod evaluate;
pub mod f1;
pub mod filter;
pub mod forza;
pub mod maneuver;
pub mod optimal;
pub mod outsim;
pub mod preview;
pub mod vehicle;
pub mod vestibular;
pub mod washout;
pub mod xplane;

pub use adapter::{Adapter, DecodeError, Game, Tally};
pub use cue::Cueing;
pub use decoders::decoder;
pub use effects::{EffectParams, EffectRenderer};
pub use optimal::{EngineLimits, OptimalCueing, OptimalParams};
pub use vehicle::{Effects, Flags, VehicleState, G};
pub use washout::{ClassicalWashout, Target, WashoutParams, Workspace};

//! The one room where setpoints are made, from anything: a played script,
//! the prompt, a network stream, a vehicle's telemetry.
//!
//! - [`sink`]: [`SetpointSink`], where every producer pushes its setpoints,
//!   and its sinks: [`VecSink`], [`CountSink`], [`RingSink`] (the run's ring
//!   to the control thread, with backpressure);
//! - [`sample`]: [`Sampler`], motions sampled at the control rate into
//!   setpoints, joined smoothly, with the feed override ([`feed`]: a speed
//!   factor changed while a motion plays);
//! - [`timed`]: [`TimedPoseSource`], timed poses (or velocities) arriving at
//!   irregular rates from another program, turned into 1 kHz setpoints with
//!   consistent velocity and acceleration; a quiet stream brakes to a hold.
//!
//! - [`lead`]: [`Lead`], how many setpoints a live source keeps queued
//!   ahead of the platform (one, more while the control thread keeps
//!   finding the ring empty);
//! - [`vehicle`]: a vehicle's motion samples, live from a game's telemetry
//!   ([`LiveVehicle`]) or from a recorded drive ([`RecordedVehicle`]);
//! - [`cue`]: [`CueSource`], those samples through a cueing algorithm and
//!   the timed-pose source into setpoints.
//!
//! A source declares how the run that consumes it must behave
//! ([`Source::OPEN_ENDED`], [`Source::BRAKE_AHEAD`]; [`Source::configure`]
//! sets both in a run's [`ControlConfig`]).
//!
//! ```
//! use engine::source::{SetpointSink, VecSink};
//! use engine::stream::Setpoint;
//! let mut sink = VecSink::default();
//! sink.push_held(Setpoint::default(), 0, 1e-3, 3).unwrap();
//! assert_eq!(sink.setpoints.len(), 3);
//! assert_eq!(sink.setpoints[2].t, 2e-3);
//! ```

pub mod cue;
pub mod feed;
pub mod lead;
pub mod sample;
pub mod sink;
pub mod timed;
pub mod vehicle;

pub use cue::CueSource;
pub use lead::Lead;
pub use sample::{
    discontinuity, duration_words, PlayError, ProducerConfig, Sampler, CHECK_AHEAD_SECONDS,
    MAX_PROGRAM_DURATION,
};
pub use sink::{CountSink, RingSink, SetpointSink, Stop, Stopped, VecSink};
pub use timed::{Arrival, SourceStep, StreamState, TimedPoseSource};

use crate::control::ControlConfig;

/// What a source of setpoints declares about the run that consumes it.
pub trait Source {
    /// The run is open-ended: a quiet source holds, it never ends the run
    /// (an underrun is counted, held and rejoined).
    const OPEN_ENDED: bool;
    /// The source's setpoints are not dry-run ahead: the control thread
    /// brakes ahead of limits.
    const BRAKE_AHEAD: bool;

    /// A run's control settings as this source needs them.
    fn configure(control: &mut ControlConfig) {
        control.open_ended = Self::OPEN_ENDED;
        control.brake_ahead = Self::BRAKE_AHEAD;
    }
}

pub use vehicle::{Arrived, LiveVehicle, RecordedVehicle, VehicleError};

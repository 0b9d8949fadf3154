//! The flags and cells the threads of a run share: the operator's and the
//! process's requests (stop, pause, estop, Ctrl-C, SIGTERM), the producer's
//! and the logger's news, the jog command, the feed override and the tare. The control tick
//! reads them once per tick ([`crate::control::Controller::tick`]); the
//! producer, the logger, the prompt and the servers write them.
//!
//! # Real-time
//! Atomics and seqlock cells only: reading them never locks or blocks.

use crate::jog::DriveCell;
use crate::tare::TareCell;
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicU32, AtomicU64, Ordering};

/// Flags shared between the threads of a run.
#[derive(Debug, Default)]
pub struct Signals {
    /// Ctrl-C count: 1 = smooth stop, 2 = immediate safe stop.
    pub interrupts: AtomicU32,
    /// The process was asked to end by this signal (SIGTERM 15, SIGHUP 1;
    /// 0 = not): a smooth stop.
    pub terminate: AtomicI32,
    /// A smooth stop is requested.
    pub stop: AtomicBool,
    /// The script failed (set with `stop`).
    pub script_error: AtomicBool,
    /// Immediate safe stop.
    pub estop: AtomicBool,
    /// Pause: the control loop stops taking setpoints and brakes to rest;
    /// clearing it resumes the stream where it was.
    pub paused: AtomicBool,
    /// The producer will send no more setpoints.
    pub producer_done: AtomicBool,
    /// Brake ahead of limits from now on, as with
    /// [`ControlConfig::brake_ahead`](crate::control::ControlConfig::brake_ahead): set by a look-ahead that refused a
    /// setpoint, so the motion queued before it stops short of a limit its
    /// braking would cross.
    pub brake_ahead: AtomicBool,
    /// The control loop has finished.
    pub control_done: AtomicBool,
    /// The logger has written and flushed the whole log.
    pub log_done: AtomicBool,
    /// The log could not be written (set with `stop`).
    pub log_failed: AtomicBool,
    /// The operator's continuous-jog velocity ([`crate::jog`]): followed
    /// while the producer is idle.
    pub jog: DriveCell,
    /// The operator's feed override ([`crate::source::feed`]): the speed
    /// factor the live engine plays at, set through
    /// [`RunControl::feed`](crate::run::RunControl::feed).
    pub feed: FeedCell,
    /// The tare of the home hold, once measured (or missed).
    pub tare: TareCell,
    /// Ticks the control thread found the stream empty while it followed
    /// it (underruns): a live source deepens its lead when they keep
    /// coming ([`crate::source::Lead`]).
    pub underruns: AtomicU64,
    /// Ticks the control loop has run: the engine's time is this × the period.
    pub ticks: AtomicU64,
    /// The control loop's takes from the stream: when the setpoint a live
    /// producer pushes next is taken ([`crate::source::RingSink::taken_in`]).
    pub takes: crate::stream::TakeClock,
}

impl Signals {
    /// A Ctrl-C, as `mpscript run` takes it: the first a smooth stop, the
    /// second an immediate safe stop. Returns the count so far.
    pub fn interrupt(&self) -> u32 {
        self.interrupts.fetch_add(1, Ordering::SeqCst) + 1
    }

    /// SIGTERM or SIGHUP: a smooth stop, as a first Ctrl-C (never an
    /// immediate one, however many arrive).
    pub fn terminate(&self, signal: i32) {
        let _ = self
            .terminate
            .compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst);
    }
}

/// The feed override: a speed factor (1 = as written) that one thread sets
/// and another reads, stored as the bits of an `f64`.
///
/// # Real-time
/// One atomic load or store: it never locks or blocks.
#[derive(Debug)]
pub struct FeedCell(AtomicU64);

impl Default for FeedCell {
    /// As written: 1.
    fn default() -> Self {
        FeedCell(AtomicU64::new(1.0f64.to_bits()))
    }
}

impl FeedCell {
    /// Set the factor `k`; `false` (and the factor unchanged) unless it is
    /// finite and positive.
    pub fn set(&self, k: f64) -> bool {
        let ok = k.is_finite() && k > 0.0;
        if ok {
            self.0.store(k.to_bits(), Ordering::SeqCst);
        }
        ok
    }

    /// The factor now.
    pub fn get(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::SeqCst))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_feed_starts_as_written_and_keeps_only_positive_factors() {
        let f = FeedCell::default();
        assert_eq!(f.get(), 1.0);
        assert!(f.set(0.25));
        assert_eq!(f.get(), 0.25);
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(!f.set(bad), "{bad}");
        }
        assert_eq!(f.get(), 0.25);
    }
}

//! Where setpoints go: the [`SetpointSink`] trait every producer pushes
//! into, and its sinks — [`VecSink`] (tests, `check --dump`), [`CountSink`]
//! (benchmarks), [`RingSink`] (the run's ring to the control thread, with
//! backpressure).

use crate::motion::track::TableRow;
use crate::signals::Signals;
use crate::stream::{Setpoint, SetpointProducer};
use ringbuf::traits::{Observer, Producer as _};
use std::any::Any;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

/// Why a sink refused a setpoint.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Stop {
    /// A stop was requested (stop flag, Ctrl-C, the consumer went away).
    #[error("stopped by request")]
    Requested,
    /// The sink refused the setpoint (e.g. a limit violation found by `check`).
    #[error("{0}")]
    Refused(String),
}

/// Where sampled setpoints go.
pub trait SetpointSink: Send {
    /// Take one setpoint; may block (backpressure). `Err` ends the program.
    fn push(&mut self, sp: Setpoint) -> Result<(), Stop>;

    /// Take `n` copies of `sp` (a motion at rest at one pose), the `i`-th at
    /// time `(k0 + i)·dt`. The default pushes them one by one; a sink that
    /// can account for a constant stretch at once (the dry run) overrides it,
    /// so a long `hold` costs what one sample costs.
    fn push_held(&mut self, sp: Setpoint, k0: u64, dt: f64, n: u64) -> Result<(), Stop> {
        for i in 0..n {
            self.push(Setpoint {
                t: (k0 + i) as f64 * dt,
                ..sp
            })?;
        }
        Ok(())
    }

    /// The time of the engine the sink feeds (s since its start), when it
    /// knows it (a live engine: what `time()` answers at the prompt).
    /// Default `None`: the program's own time is the answer.
    fn engine_time(&self) -> Option<f64> {
        None
    }

    /// How much of a played motion (s, from its start) the sink checks
    /// before any of it is pushed ([`check_ahead`](Self::check_ahead)).
    /// Default 0: none.
    fn check_ahead_seconds(&self) -> f64 {
        0.0
    }

    /// Check one setpoint of a motion before any of the motion is pushed
    /// (the live engine: a motion that would break a limit or the current
    /// budget is refused while the platform has not moved for it). `Err`
    /// ends the play with nothing of the motion sent. Default: accept.
    fn check_ahead(&mut self, _sp: &Setpoint) -> Result<(), Stop> {
        Ok(())
    }

    /// The setpoint just refused (with `why`) came from `row` of a table
    /// (a `trajectory`): the refusal's reason naming the row too. The
    /// default adds it at the end; a sink that keeps its refusals (the dry
    /// run) puts it beside the script's line.
    fn refused_in_table(&mut self, why: String, row: &TableRow) -> String {
        format!("{why} ({row})")
    }

    /// The speed factor asked for now, applied to the motion playing (a
    /// prompt's `speed 50%`: a [feed override](super::feed), ramped in).
    /// Default `None`: a motion plays at the factor it started with.
    fn feed(&self) -> Option<f64> {
        None
    }

    /// Setpoints queued ahead of the platform (a run's ring), when the
    /// sink knows: a live source keeps it shallow, so what arrives now is
    /// played within a few periods. Default `None`: the sink takes
    /// setpoints as fast as they come (a dry run, a test).
    fn queued(&self) -> Option<usize> {
        None
    }

    /// From now on nothing checks the setpoints ahead of the platform (a
    /// live source): the control thread must brake ahead of limits.
    /// Default: nothing to tell.
    fn brake_ahead(&mut self) {}

    /// The stream's take at which the control thread takes the next
    /// setpoint pushed (its count of setpoints taken then,
    /// [`TickRecord::taken`](crate::log::TickRecord::taken): a run's ring,
    /// the setpoints pushed so far plus one), when the sink feeds a run.
    fn next_take(&self) -> Option<u64> {
        None
    }

    /// Ticks the control thread has found the ring empty so far, when the
    /// sink feeds a run ([`Signals::underruns`](crate::signals::Signals::underruns)).
    fn underruns(&self) -> Option<u64> {
        None
    }

    /// Whether the sink is a dry run (`check`, a preflight): nothing moves,
    /// so a live source is not listened to. Default `false`.
    fn dry_run(&self) -> bool {
        false
    }
}

/// A sink that can be given back to its owner as its own type.
pub(crate) trait AnySink: SetpointSink {
    // A program gives its sink back (a core without the script host has none).
    #[cfg_attr(not(feature = "script"), allow(dead_code))]
    fn into_any(self: Box<Self>) -> Box<dyn Any>;
}

impl<T: SetpointSink + 'static> AnySink for T {
    fn into_any(self: Box<Self>) -> Box<dyn Any> {
        self
    }
}

/// Collects every setpoint (tests, `check --dump`).
#[derive(Debug, Default)]
pub struct VecSink {
    /// Setpoints in order.
    pub setpoints: Vec<Setpoint>,
}

impl SetpointSink for VecSink {
    fn push(&mut self, sp: Setpoint) -> Result<(), Stop> {
        self.setpoints.push(sp);
        Ok(())
    }
}

/// Counts setpoints and keeps the last one (benchmarks, open-ended runs).
#[derive(Debug, Default)]
pub struct CountSink {
    /// Setpoints seen.
    pub count: u64,
    /// The last one.
    pub last: Setpoint,
}

impl SetpointSink for CountSink {
    fn push(&mut self, sp: Setpoint) -> Result<(), Stop> {
        self.count += 1;
        self.last = sp;
        Ok(())
    }

    fn push_held(&mut self, sp: Setpoint, k0: u64, dt: f64, n: u64) -> Result<(), Stop> {
        if n > 0 {
            self.count += n;
            self.last = Setpoint {
                t: (k0 + n - 1) as f64 * dt,
                ..sp
            };
        }
        Ok(())
    }
}

/// The producer end of the pose stream, with backpressure.
pub struct RingSink {
    prod: SetpointProducer,
    signals: Arc<Signals>,
    fast: bool,
    pushed: u64,
}

/// The run is stopping: the producer should return.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stopped;

impl RingSink {
    /// A sink over a ring producer that gives up when `signals` say the run
    /// is stopping; `fast` yields instead of sleeping while the ring is full.
    pub fn new(prod: SetpointProducer, signals: Arc<Signals>, fast: bool) -> Self {
        RingSink {
            prod,
            signals,
            fast,
            pushed: 0,
        }
    }

    /// Seconds until the control thread takes the setpoint pushed next,
    /// `period` the control period, by the take clock
    /// ([`crate::stream::Take::next_ns`]): `None` under the virtual clock
    /// (it waits for the producer) or before the first take.
    pub fn taken_in(&self, period: f64) -> Option<f64> {
        if self.fast {
            return None;
        }
        let now = crate::clock::now_ns();
        let take = self.signals.takes.last(self.pushed, now)?;
        Some((take.next_ns(self.pushed, period) - now) as f64 * 1e-9)
    }

    /// Push one setpoint, waiting while the ring is full. Returns `Err(Stopped)`
    /// as soon as the run stops.
    pub fn push(&mut self, sp: Setpoint) -> Result<(), Stopped> {
        let mut sp = sp;
        loop {
            if self.stopping() {
                return Err(Stopped);
            }
            match self.prod.try_push(sp) {
                Ok(()) => {
                    self.pushed += 1;
                    return Ok(());
                }
                Err(back) => {
                    sp = back;
                    if self.fast {
                        std::thread::yield_now();
                    } else {
                        std::thread::sleep(Duration::from_micros(200));
                    }
                }
            }
        }
    }

    /// Whether the run is stopping (the producer should return).
    pub fn stopping(&self) -> bool {
        let s = &self.signals;
        s.control_done.load(Ordering::Relaxed)
            || s.stop.load(Ordering::Relaxed)
            || s.estop.load(Ordering::Relaxed)
            || s.interrupts.load(Ordering::Relaxed) > 0
    }

    /// Setpoints waiting in the ring for the control thread.
    pub fn queued(&self) -> usize {
        use ringbuf::traits::Observer;
        self.prod.occupied_len()
    }

    /// Setpoints pushed so far.
    pub fn pushed(&self) -> u64 {
        self.pushed
    }

    /// Free places in the ring.
    pub fn vacant(&self) -> usize {
        self.prod.vacant_len()
    }

    /// From now on the control thread brakes ahead of limits
    /// ([`Signals::brake_ahead`]).
    pub fn brake_ahead(&self) {
        self.signals.brake_ahead.store(true, Ordering::SeqCst);
    }
}

/// The run's ring sink over a new ring, the ring's consumer and the run's
/// signals (for tests).
#[cfg(test)]
pub(crate) fn pose_stream_sink_for_tests(
    depth: usize,
) -> (
    RingSink,
    crate::stream::SetpointConsumer,
    Arc<crate::signals::Signals>,
) {
    let (p, c) = crate::stream::pose_stream(depth);
    let signals = Arc::new(crate::signals::Signals::default());
    (RingSink::new(p, signals.clone(), false), c, signals)
}

/// The run's ring sink (with its stop signals) takes setpoints from programs.
impl SetpointSink for RingSink {
    fn push(&mut self, sp: Setpoint) -> Result<(), Stop> {
        RingSink::push(self, sp).map_err(|_| Stop::Requested)
    }

    fn queued(&self) -> Option<usize> {
        Some(RingSink::queued(self))
    }

    fn brake_ahead(&mut self) {
        RingSink::brake_ahead(self);
    }

    fn next_take(&self) -> Option<u64> {
        Some(self.pushed + 1)
    }

    fn underruns(&self) -> Option<u64> {
        Some(self.signals.underruns.load(Ordering::Relaxed))
    }
}

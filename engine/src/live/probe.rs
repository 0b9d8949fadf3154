//! A measuring probe on the live engine's stream (`mpscript bench
//! remote`): how long a streamed pose takes from its arrival at a server
//! to the first setpoint that uses it.
//!
//! The server stamps each pose's arrival ([`StreamProbe::arrived`]) just
//! before it passes it on; the script thread, when the next setpoint made
//! after taking that pose is pushed, records the time since the stamp, how
//! many setpoints are queued in the ring ahead of it, and when the control
//! thread will take it by the run's take clock
//! ([`crate::stream::TakeClock`]: one period after its last take per
//! setpoint between). Off the control thread; without a probe nothing is
//! recorded.

use std::collections::VecDeque;
use std::sync::Mutex;
use std::time::Instant;

/// One pose's way to the control thread.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbeSample {
    /// From the arrival stamp to the push of the first setpoint made after
    /// the script thread took the pose (s).
    pub to_push: f64,
    /// Setpoints queued in the ring ahead of that one.
    pub ahead: usize,
    /// From the arrival stamp to the control thread's take of that
    /// setpoint (s), when the take clock tells (a run on the wall clock).
    pub to_take: Option<f64>,
}

impl ProbeSample {
    /// Arrival → the control thread takes the setpoint (s): by the take
    /// clock, else the push plus `ahead` control periods (`period`, s; it
    /// leaves out the wait for the next tick, up to a period).
    pub fn latency(&self, period: f64) -> f64 {
        self.to_take
            .unwrap_or(self.to_push + self.ahead as f64 * period)
    }
}

/// Shared by a server (which stamps) and the live engine (which records).
#[derive(Debug, Default)]
pub struct StreamProbe {
    stamps: Mutex<VecDeque<Instant>>,
    samples: Mutex<Vec<ProbeSample>>,
}

impl StreamProbe {
    /// A pose arrived now; call just before passing it to the live engine.
    pub fn arrived(&self) {
        let mut s = self.stamps.lock().unwrap_or_else(|e| e.into_inner());
        s.push_back(Instant::now());
    }

    /// The stamp of the pose the script thread takes now, oldest first.
    pub(crate) fn take(&self) -> Option<Instant> {
        let mut s = self.stamps.lock().unwrap_or_else(|e| e.into_inner());
        s.pop_front()
    }

    /// The first setpoint after the poses stamped `stamps` is pushed with
    /// `ahead` setpoints before it in the ring, to be taken `taken_in`
    /// seconds from now (if the take clock tells).
    pub(crate) fn pushed(&self, stamps: &mut Vec<Instant>, ahead: usize, taken_in: Option<f64>) {
        if stamps.is_empty() {
            return;
        }
        let now = Instant::now();
        let mut s = self.samples.lock().unwrap_or_else(|e| e.into_inner());
        for a in stamps.drain(..) {
            let to_push = now.duration_since(a).as_secs_f64();
            s.push(ProbeSample {
                to_push,
                ahead,
                to_take: taken_in.map(|t| to_push + t.max(0.0)),
            });
        }
    }

    /// Everything recorded so far.
    pub fn samples(&self) -> Vec<ProbeSample> {
        self.samples
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }
}

//! The lock-free pose stream between the script thread (producer) and the
//! 1 kHz control thread (consumer): a bounded single-producer single-consumer
//! `ringbuf` ring of fixed-size [`Setpoint`]s.
//!
//! The ring's depth sets the latency from script to motion (default 20
//! setpoints ≈ 20 ms at 1 kHz). The producer blocks politely when it is full
//! (backpressure); the consumer only ever calls `try_pop`.
//!
//! A live producer (a stream, a live cue) keeps the ring shallow instead.
//! The control thread stamps each take on the run's [`TakeClock`] (one
//! atomic word): from the last take, [`Take::next_ns`] says when the next
//! setpoint pushed will be taken (the stream's latency probe).

use crate::pose::State;
use ringbuf::traits::{Consumer, Observer, Split};
use ringbuf::{HeapCons, HeapProd, HeapRb};
use std::sync::atomic::{AtomicU64, Ordering};

/// Setpoint flag: a velocity step here is intended (a `step` motion).
pub const SP_STEP: u8 = 1 << 0;
/// Setpoint flag: first sample of a played motion.
pub const SP_SEGMENT_START: u8 = 1 << 1;
/// Setpoint flag: last sample of the script (a clean end follows).
pub const SP_END: u8 = 1 << 2;
/// Setpoint flag: the producer has nothing more to play for now (an
/// interactive prompt between motions): the control thread holds this pose
/// at rest until the next setpoint, without counting an underrun, and a
/// continuous jog may start from it.
pub const SP_IDLE: u8 = 1 << 3;

/// One platform setpoint, sampled by the script thread at the control rate.
///
/// Its [`State`] is relative to home, `[x, y, z, roll, pitch, yaw]` in m and
/// rad, with the time derivatives of those coordinates.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Setpoint {
    /// Motion time (s) since the start of the script.
    pub t: f64,
    /// Pose relative to home (m, rad), its rates (m/s, rad/s) and
    /// accelerations (m/s², rad/s²).
    pub state: State,
    /// Label id (index in the run's label table; 0 = no label).
    pub label: u16,
    /// Script location id (index in the run's location table; 0 = unknown).
    pub origin: u32,
    /// `SP_*` bits.
    pub flags: u8,
}

/// Producer half of the pose stream.
pub type SetpointProducer = HeapProd<Setpoint>;
/// Consumer half of the pose stream.
pub type SetpointConsumer = HeapCons<Setpoint>;

/// A new pose stream of `depth` setpoints.
pub fn pose_stream(depth: usize) -> (SetpointProducer, SetpointConsumer) {
    HeapRb::<Setpoint>::new(depth.max(1)).split()
}

/// Take one setpoint if there is one.
///
/// # Real-time
/// Lock-free, no allocation.
#[inline]
pub fn take(cons: &mut SetpointConsumer) -> Option<Setpoint> {
    cons.try_pop()
}

/// Whether `sp` holds home, still (pose and rates within 1e-9).
pub fn at_home_still(sp: &Setpoint) -> bool {
    sp.state.p.iter().chain(&sp.state.v).all(|x| x.abs() < 1e-9)
}

/// Whether the next `n` setpoints are queued and each holds home, still.
///
/// # Real-time
/// Reads at most `n` queued setpoints; takes none.
pub fn holds_home(cons: &SetpointConsumer, n: usize) -> bool {
    let mut seen = 0;
    for sp in cons.iter().take(n) {
        if !at_home_still(sp) {
            return false;
        }
        seen += 1;
    }
    seen == n
}

/// Number of setpoints waiting.
pub fn queued(cons: &SetpointConsumer) -> usize {
    cons.occupied_len()
}

/// Bits of the take count in a [`TakeClock`]'s word (the rest: µs).
const COUNT_BITS: u32 = 20;
const COUNT_MASK: u64 = (1 << COUNT_BITS) - 1;
const US_MASK: u64 = (1 << (64 - COUNT_BITS)) - 1;

/// The control thread's takes from the stream, for a producer that pushes
/// just in time: the monotonic time of the last one and how many there
/// have been, in one atomic word (µs modulo 2⁴⁴, about 200 days; the count
/// modulo 2²⁰, read back against the producer's own count of pushes).
#[derive(Debug, Default)]
pub struct TakeClock {
    word: AtomicU64,
    /// Takes so far (written by the control thread only).
    count: AtomicU64,
}

/// The last take, as a producer reads it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Take {
    /// When (ns, `CLOCK_MONOTONIC`).
    pub at_ns: i64,
    /// Setpoints taken so far, that one included.
    pub taken: u64,
}

impl TakeClock {
    /// The control thread took a setpoint from the stream, now.
    ///
    /// # Real-time
    /// A clock read and two atomic stores: never blocks.
    pub fn took(&self) {
        self.stamp(crate::clock::now_ns());
    }

    /// [`TakeClock::took`] at `now_ns` (ns, `CLOCK_MONOTONIC`).
    ///
    /// # Real-time
    pub fn stamp(&self, now_ns: i64) {
        let n = self.count.load(Ordering::Relaxed) + 1;
        self.count.store(n, Ordering::Relaxed);
        let us = (now_ns.max(0) as u64 / 1000) & US_MASK;
        self.word
            .store((us << COUNT_BITS) | (n & COUNT_MASK), Ordering::Release);
    }

    /// The last take (`None` before the first), read at `now_ns` by the
    /// producer that has pushed `pushed` setpoints so far (never fewer than
    /// were taken, nor 2²⁰ more).
    pub fn last(&self, pushed: u64, now_ns: i64) -> Option<Take> {
        let w = self.word.load(Ordering::Acquire);
        if w == 0 {
            return None;
        }
        let taken = pushed - (pushed.wrapping_sub(w & COUNT_MASK) & COUNT_MASK);
        let now_us = now_ns.max(0) as u64 / 1000;
        let ago_us = now_us.wrapping_sub(w >> COUNT_BITS) & US_MASK;
        Some(Take {
            at_ns: now_ns - (ago_us * 1000) as i64,
            taken,
        })
    }
}

impl Take {
    /// When the control thread takes the setpoint pushed next, after
    /// `pushed` others (ns): one period after the last take for each
    /// setpoint between, as it takes one a period while it follows the
    /// stream (an idle or held control thread takes it at its next tick,
    /// earlier than this says).
    pub fn next_ns(&self, pushed: u64, period: f64) -> i64 {
        let between = pushed.saturating_sub(self.taken) + 1;
        self.at_ns + (between as f64 * period * 1e9).round() as i64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ringbuf::traits::Producer;

    #[test]
    fn holds_home_looks_ahead_without_taking() {
        let (mut p, mut c) = pose_stream(10);
        let at = |z: f64| Setpoint {
            state: State::rest([0.0, 0.0, z, 0.0, 0.0, 0.0]),
            ..Setpoint::default()
        };
        for z in [0.0, 0.0, 0.0, 1e-3] {
            assert!(p.try_push(at(z)).is_ok());
        }
        assert!(holds_home(&c, 3));
        // The fourth leaves home; a fifth is not known yet.
        assert!(!holds_home(&c, 4) && !holds_home(&c, 5));
        assert_eq!(queued(&c), 4, "nothing taken");
        let still_moving = Setpoint {
            state: State {
                v: [0.0, 0.0, 0.01, 0.0, 0.0, 0.0],
                ..State::default()
            },
            ..Setpoint::default()
        };
        assert!(!at_home_still(&still_moving));
        assert!(take(&mut c).is_some());
    }

    #[test]
    fn the_take_clock_says_when_the_next_setpoint_is_taken() {
        let c = TakeClock::default();
        assert_eq!(c.last(0, 5_000_000), None, "nothing taken yet");
        let period = 1e-3;
        // Three pushed, the first two taken, the last at 7.000 ms.
        c.stamp(6_000_000);
        c.stamp(7_000_000);
        let now = 7_400_000;
        let take = c.last(3, now).unwrap();
        assert_eq!(
            take,
            Take {
                at_ns: 7_000_000,
                taken: 2
            }
        );
        // The third is taken at 8 ms, the fourth (pushed next) at 9 ms.
        assert_eq!(take.next_ns(3, period), 9_000_000);
        // With none pushed beyond the two taken, the next is the next tick's.
        assert_eq!(take.next_ns(2, period), 8_000_000);
    }

    #[test]
    fn the_take_clocks_count_survives_its_wrap() {
        let c = TakeClock::default();
        let n = (1u64 << COUNT_BITS) + 5;
        for k in 0..n {
            c.stamp(1_000_000 + k as i64 * 1_000_000);
        }
        let now = 1_000_000 + n as i64 * 1_000_000;
        let t = c.last(n + 1, now).unwrap();
        assert_eq!(t.taken, n);
        assert_eq!(t.at_ns, now - 1_000_000);
    }

    #[test]
    fn bounded_fifo() {
        let (mut p, mut c) = pose_stream(3);
        for i in 0..3 {
            let sp = Setpoint {
                t: i as f64,
                ..Setpoint::default()
            };
            assert!(p.try_push(sp).is_ok());
        }
        assert!(
            p.try_push(Setpoint::default()).is_err(),
            "full ring refuses"
        );
        assert_eq!(queued(&c), 3);
        assert_eq!(take(&mut c).map(|s| s.t), Some(0.0));
        assert_eq!(take(&mut c).map(|s| s.t), Some(1.0));
        assert_eq!(take(&mut c).map(|s| s.t), Some(2.0));
        assert_eq!(take(&mut c), None);
    }
}

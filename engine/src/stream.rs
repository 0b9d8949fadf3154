//! The lock-free pose stream between the script thread (producer) and the
//! 1 kHz control thread (consumer): a bounded single-producer single-consumer
//! `ringbuf` ring of fixed-size [`Setpoint`]s.
//!
//! The ring's depth sets the latency from script to motion (default 20
//! setpoints ≈ 20 ms at 1 kHz). The producer blocks politely when it is full
//! (backpressure); the consumer only ever calls `try_pop`.

use crate::pose::State;
use ringbuf::traits::{Consumer, Observer, Split};
use ringbuf::{HeapCons, HeapProd, HeapRb};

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

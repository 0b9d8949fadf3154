//! The flags of one tick ([`TickFlags`]): what the tick did besides
//! following the stream (an underrun, a limit, a stop ramp, …), a small
//! typed bitset. The log writes its bits as the `flags` column
//! ([`TickFlags::bits`]) and the reader takes them back
//! ([`TickFlags::from_bits`]); their names ([`TickFlags::NAMES`]) are the
//! report's.
//!
//! ```
//! use engine::log::TickFlags;
//! let mut f = TickFlags::STOPPING;
//! f.insert(TickFlags::CLAMP_VEL);
//! assert!(f.contains(TickFlags::STOPPING | TickFlags::CLAMP_VEL));
//! assert!(f.intersects(TickFlags::HOLD | TickFlags::STOPPING));
//! assert!(!f.intersects(TickFlags::HOLD));
//! assert_eq!(f.bits(), 16 + 2);
//! ```

use std::ops::{BitOr, BitOrAssign};

/// The flags of one tick. Fixed-size and `Copy`; the bit values are the
/// log's file format (the `flags` column) and never change.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct TickFlags(u32);

impl TickFlags {
    /// No flag.
    pub const NONE: TickFlags = TickFlags(0);
    /// The pose stream was empty: the commanded pose brakes to rest on the
    /// jerk-limited hold ramp (and stays there) until data comes back.
    pub const UNDERRUN: TickFlags = TickFlags(1 << 0);
    /// The safety filter limited velocity.
    pub const CLAMP_VEL: TickFlags = TickFlags(1 << 1);
    /// The safety filter limited acceleration (or jerk).
    pub const CLAMP_ACC: TickFlags = TickFlags(1 << 2);
    /// A setpoint was rejected (workspace, IK or NaN) and the last good one held.
    pub const REJECTED: TickFlags = TickFlags(1 << 3);
    /// The stop ramp is running.
    pub const STOPPING: TickFlags = TickFlags(1 << 4);
    /// At rest after a stop (holding).
    pub const HOLD: TickFlags = TickFlags(1 << 5);
    /// The backend is in its safe (damping) mode.
    pub const SAFE: TickFlags = TickFlags(1 << 6);
    /// This tick started later than its deadline by more than one period.
    pub const DEADLINE_MISS: TickFlags = TickFlags(1 << 7);
    /// A motor current is at its saturation.
    pub const SATURATED: TickFlags = TickFlags(1 << 8);
    /// The backend reported a fault.
    pub const FAULT: TickFlags = TickFlags(1 << 9);
    /// Moving from the initial state to the script's first pose.
    pub const APPROACH: TickFlags = TickFlags(1 << 10);
    /// `--park`: returning home.
    pub const PARK: TickFlags = TickFlags(1 << 11);
    /// Paused: the stream is not consumed and the motion brakes to rest.
    pub const PAUSED: TickFlags = TickFlags(1 << 12);
    /// Rejoining the stream after an underrun or a pause: the commanded pose
    /// is the stream's plus an offset decaying to zero within the stop
    /// ramp's acceleration and jerk limits.
    pub const REJOIN: TickFlags = TickFlags(1 << 13);
    /// Idle: the producer has nothing to play (an interactive prompt between
    /// motions); the pose is held at rest, not an underrun.
    pub const IDLE: TickFlags = TickFlags(1 << 14);
    /// Continuous jog: the control thread follows the operator's velocity
    /// command on the jog profile.
    pub const JOG: TickFlags = TickFlags(1 << 15);
    /// The feed-forward current of some joint was bounded to
    /// `control.feedforward_share` of the current limit.
    pub const FF_BOUNDED: TickFlags = TickFlags(1 << 16);
    /// The tare's dither is added to the script's target (the home hold at
    /// the start, `crate::tare`).
    pub const TARE_DITHER: TickFlags = TickFlags(1 << 17);

    /// Every flag with its name, for logs and reports.
    pub const NAMES: [(TickFlags, &'static str); 18] = [
        (TickFlags::UNDERRUN, "underrun"),
        (TickFlags::CLAMP_VEL, "clamp_vel"),
        (TickFlags::CLAMP_ACC, "clamp_acc"),
        (TickFlags::REJECTED, "rejected"),
        (TickFlags::STOPPING, "stopping"),
        (TickFlags::HOLD, "hold"),
        (TickFlags::SAFE, "safe"),
        (TickFlags::DEADLINE_MISS, "deadline_miss"),
        (TickFlags::SATURATED, "saturated"),
        (TickFlags::FAULT, "fault"),
        (TickFlags::APPROACH, "approach"),
        (TickFlags::PARK, "park"),
        (TickFlags::PAUSED, "paused"),
        (TickFlags::REJOIN, "rejoin"),
        (TickFlags::IDLE, "idle"),
        (TickFlags::JOG, "jog"),
        (TickFlags::FF_BOUNDED, "ff_bounded"),
        (TickFlags::TARE_DITHER, "tare_dither"),
    ];

    /// The bits, as the log's `flags` column holds them.
    pub const fn bits(self) -> u32 {
        self.0
    }

    /// The flags of a log's `flags` column (bits no flag names are kept, so
    /// a row reads back as it was written).
    pub const fn from_bits(bits: u32) -> TickFlags {
        TickFlags(bits)
    }

    /// Both sets of flags (`|` in a constant).
    pub const fn union(self, other: TickFlags) -> TickFlags {
        TickFlags(self.0 | other.0)
    }

    /// Whether every flag of `other` is set.
    pub const fn contains(self, other: TickFlags) -> bool {
        self.0 & other.0 == other.0
    }

    /// Whether any flag of `other` is set.
    pub const fn intersects(self, other: TickFlags) -> bool {
        self.0 & other.0 != 0
    }

    /// Whether no flag is set.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Set the flags of `other`.
    pub fn insert(&mut self, other: TickFlags) {
        self.0 |= other.0;
    }

    /// Clear the flags of `other`.
    pub fn remove(&mut self, other: TickFlags) {
        self.0 &= !other.0;
    }
}

impl BitOr for TickFlags {
    type Output = TickFlags;
    fn bitor(self, other: TickFlags) -> TickFlags {
        self.union(other)
    }
}

impl BitOrAssign for TickFlags {
    fn bitor_assign(&mut self, other: TickFlags) {
        self.insert(other);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bits_are_the_file_format() {
        // The values a log's `flags` column has always held.
        assert_eq!(TickFlags::UNDERRUN.bits(), 1);
        assert_eq!(TickFlags::PAUSED.bits(), 4096);
        assert_eq!(TickFlags::IDLE.bits(), 16384);
        assert_eq!(TickFlags::JOG.bits(), 32768);
        assert_eq!(TickFlags::TARE_DITHER.bits(), 1 << 17);
        // One bit each, all different, named in order.
        for (k, (f, _)) in TickFlags::NAMES.iter().enumerate() {
            assert_eq!(f.bits(), 1 << k);
        }
        let f = TickFlags::from_bits(0b101 | 1 << 30);
        assert_eq!(f.bits(), 0b101 | 1 << 30, "unnamed bits read back");
        assert!(f.contains(TickFlags::UNDERRUN | TickFlags::CLAMP_ACC));
        assert!(!f.contains(TickFlags::UNDERRUN | TickFlags::CLAMP_VEL));
    }

    #[test]
    fn insert_remove_and_tests() {
        let mut f = TickFlags::NONE;
        assert!(f.is_empty() && !f.intersects(TickFlags::HOLD));
        f |= TickFlags::HOLD;
        f.insert(TickFlags::SAFE);
        assert!(f.contains(TickFlags::HOLD) && f.contains(TickFlags::SAFE));
        assert!(f.intersects(TickFlags::SAFE | TickFlags::FAULT));
        assert!(!f.contains(TickFlags::SAFE | TickFlags::FAULT));
        f.remove(TickFlags::HOLD);
        assert_eq!(f, TickFlags::SAFE);
        assert!(TickFlags::NONE.contains(TickFlags::NONE));
    }
}

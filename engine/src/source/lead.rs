//! How many setpoints a live source keeps queued ahead of the platform: a
//! jitter buffer.
//!
//! A live source (a network stream, a game's telemetry) pushes each
//! setpoint as late as it can, so that what arrived is in the next one the
//! control thread takes: with one setpoint queued, an arrival reaches the
//! control thread within two periods. The producer's thread is an
//! ordinary one; when it wakes more than a period late, the control thread
//! finds the ring empty, holds on the hold ramp and rejoins (an underrun,
//! counted). A machine that does that now and then keeps the lead of one
//! (a quiet 2-core virtual machine wakes an ordinary thread's 300 µs
//! sleep 1.5 to 5 ms late two or three times a second); one that keeps doing
//! it (a loaded machine) gets a deeper ring: [`GROW_AFTER`] underruns
//! within [`WINDOW_SECONDS`] add one setpoint, up to the source's maximum,
//! and [`SHRINK_AFTER`] quiet windows in a row give one back. Neither
//! leaves a seam in the motion: a deeper lead is one more setpoint pushed
//! (the source runs a period further ahead of the platform), a shallower
//! one a push that waits for the ring to drain by one. A new stream starts
//! at the minimum again.
//!
//! ```
//! use engine::source::Lead;
//! let mut lead = Lead::new(1, 4);
//! assert_eq!(lead.depth(), 1);
//! // The run's count when the stream starts, then the control thread
//! // finds the ring empty ten times in a second.
//! for k in 0..11 {
//!     lead.watch(5 + k, 0.09 * k as f64);
//! }
//! assert_eq!(lead.depth(), 2);
//! ```

/// Underruns within [`WINDOW_SECONDS`] that deepen the lead by one (the
/// empty ticks between two looks of the producer count as one).
pub const GROW_AFTER: u64 = 10;

/// The window in which [`GROW_AFTER`] underruns deepen the lead (s).
pub const WINDOW_SECONDS: f64 = 1.0;

/// A window with at most this many underruns is quiet.
pub const QUIET_AT_MOST: u64 = 1;

/// Quiet windows in a row after which a deepened lead gives one setpoint
/// back.
pub const SHRINK_AFTER: u32 = 5;

/// A live source's lead: setpoints kept queued ahead of the platform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lead {
    depth: usize,
    min: usize,
    max: usize,
    /// The run's underrun count when last watched.
    seen: Option<u64>,
    /// Underruns since the window opened, and when it opened (s).
    in_window: u64,
    window_start: f64,
    /// Quiet windows in a row (at most [`QUIET_AT_MOST`] underruns).
    quiet: u32,
}

impl Lead {
    /// A lead of `min` setpoints that may deepen to `max`.
    pub fn new(min: usize, max: usize) -> Self {
        let min = min.max(1);
        Lead {
            depth: min,
            min,
            max: max.max(min),
            seen: None,
            in_window: 0,
            window_start: 0.0,
            quiet: 0,
        }
    }

    /// A lead that never changes.
    pub fn fixed(depth: usize) -> Self {
        Lead::new(depth, depth)
    }

    /// Setpoints to keep queued now.
    pub fn depth(&self) -> usize {
        self.depth
    }

    /// The run's underrun count `underruns`, read at `now` (s, any
    /// monotonic clock): deepen the lead when the control thread keeps
    /// finding the ring empty.
    pub fn watch(&mut self, underruns: u64, now: f64) {
        // A late wake-up of a few periods is one underrun: the control
        // thread's empty ticks since the last look count once.
        let new = u64::from(self.seen.is_some_and(|s| underruns > s));
        self.seen = Some(underruns);
        if now - self.window_start > WINDOW_SECONDS {
            // A window closes: after SHRINK_AFTER quiet ones in a row, one
            // setpoint less (the next push waits for the ring to drain by
            // one: the stream goes on without a seam).
            self.quiet = if self.in_window <= QUIET_AT_MOST {
                self.quiet + 1
            } else {
                0
            };
            if self.quiet >= SHRINK_AFTER {
                self.depth = (self.depth - 1).max(self.min);
                self.quiet = 0;
            }
            self.window_start = now;
            self.in_window = 0;
        }
        self.in_window += new;
        if self.in_window >= GROW_AFTER {
            self.depth = (self.depth + 1).min(self.max);
            self.in_window = 0;
            self.quiet = 0;
            self.window_start = now;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One late wake-up a second (a quiet machine) keeps the lead;
    /// [`GROW_AFTER`] in a second deepen it by one, never past the maximum;
    /// [`SHRINK_AFTER`] quiet seconds in a row give one back.
    #[test]
    fn the_lead_deepens_only_while_underruns_keep_coming() {
        let mut lead = Lead::new(1, 3);
        lead.watch(7, 0.0); // the count so far is not news
        for k in 1..=10 {
            lead.watch(7 + k, 1.5 * k as f64);
        }
        assert_eq!(lead.depth(), 1, "{lead:?}");
        let mut n = 17;
        for k in 0..GROW_AFTER {
            n += 1;
            lead.watch(n, 20.0 + 0.05 * k as f64);
        }
        assert_eq!(lead.depth(), 2);
        for k in 0..30 {
            n += 5;
            lead.watch(n, 21.0 + 0.05 * k as f64);
        }
        assert_eq!(lead.depth(), 3, "never past the maximum");
        // Quiet windows (one underrun each) give a setpoint back after
        // SHRINK_AFTER of them, down to the minimum.
        let quiet = |lead: &mut Lead, n: &mut u64, from: f64, windows: u32| {
            for w in 0..windows {
                *n += 1;
                lead.watch(*n, from + 1.01 * f64::from(w) + 0.5);
            }
        };
        // (The first look closes the window of the last deepening.)
        quiet(&mut lead, &mut n, 30.0, SHRINK_AFTER - 1);
        assert_eq!(lead.depth(), 3, "{lead:?}");
        quiet(&mut lead, &mut n, 30.0 + 1.01 * f64::from(SHRINK_AFTER), 1);
        assert_eq!(lead.depth(), 2, "{lead:?}");
        quiet(&mut lead, &mut n, 40.0, 3 * SHRINK_AFTER);
        assert_eq!(lead.depth(), 1, "{lead:?}");
        assert_eq!(Lead::fixed(20).depth(), 20);
    }
}

//! Link quality: losses over a sliding window, against the robot
//! description's `[link]` thresholds.
//!
//! [`QualityMonitor`] keeps ten fixed buckets spanning `link.window` (1 s on
//! the Solo-12): commands sent, commands the board reports lost, sensor
//! packets received and sensor packets missed. Once a whole window has been
//! seen, the loss fraction of the window (commands or sensor packets,
//! whichever is worse) is compared with `link.warn_loss` and
//! `link.stop_loss`; a command latency above `link.warn_latency_ticks` also
//! warns. The verdict ([`LinkQuality`]) latches at its worst.
//!
//! ```
//! use engine::backend::LinkQuality;
//! use engine::robot::RobotModel;
//! use solo::quality::QualityMonitor;
//! let m = RobotModel::default_model();
//! let mut q = QualityMonitor::new(&m.link);
//! q.start(0);
//! for t in 1..=2000u64 {
//!     q.sent(t * 1000);
//!     // Every tenth sensor packet missing: 10 % lost.
//!     q.received(t * 1000, if t % 10 == 0 { 1 } else { 0 }, 0, 1);
//! }
//! assert_eq!(q.quality(), LinkQuality::Warned);
//! assert!((90..=110).contains(&q.worst_permille()));
//! ```
//!
//! # Real-time
//! Fixed-size arrays, no allocation; every method is a few additions.

use engine::backend::LinkQuality;
use engine::robot::LinkLimits;

const BUCKETS: usize = 10;

#[derive(Clone, Copy, Debug, Default)]
struct Bucket {
    sent: u64,
    commands_lost: u64,
    received: u64,
    sensors_lost: u64,
}

/// Losses over a sliding window and the verdict they give.
#[derive(Clone, Copy, Debug)]
pub struct QualityMonitor {
    limits: LinkLimits,
    bucket_us: u64,
    buckets: [Bucket; BUCKETS],
    /// Index of the bucket being filled, and when it began (µs).
    at: usize,
    at_us: u64,
    /// When monitoring began (µs); `None` while off.
    since_us: Option<u64>,
    worst_permille: u32,
    quality: LinkQuality,
    /// Worst loss of the current window (fraction) and which kind.
    last_fraction: f64,
    last_is_commands: bool,
}

impl QualityMonitor {
    /// A monitor with the description's thresholds, off until [`Self::start`].
    pub fn new(limits: &LinkLimits) -> QualityMonitor {
        QualityMonitor {
            limits: *limits,
            bucket_us: ((limits.window * 1e6) as u64 / BUCKETS as u64).max(1),
            buckets: [Bucket::default(); BUCKETS],
            at: 0,
            at_us: 0,
            since_us: None,
            worst_permille: 0,
            quality: LinkQuality::Good,
            last_fraction: 0.0,
            last_is_commands: false,
        }
    }

    /// The thresholds in use.
    pub fn limits(&self) -> &LinkLimits {
        &self.limits
    }

    /// Begin monitoring at `now_us` (the run is armed), forgetting the window.
    pub fn start(&mut self, now_us: u64) {
        self.buckets = [Bucket::default(); BUCKETS];
        self.at = 0;
        self.at_us = now_us;
        self.since_us = Some(now_us);
    }

    /// Stop monitoring (the verdict so far stays).
    pub fn stop(&mut self) {
        self.since_us = None;
    }

    fn roll(&mut self, now_us: u64) -> bool {
        if self.since_us.is_none() {
            return false;
        }
        let mut steps = 0;
        while now_us >= self.at_us + self.bucket_us && steps <= BUCKETS {
            self.at = (self.at + 1) % BUCKETS;
            self.buckets[self.at] = Bucket::default();
            self.at_us += self.bucket_us;
            steps += 1;
        }
        if now_us >= self.at_us + self.bucket_us {
            // A long silence: the whole window is empty.
            self.at_us = now_us;
        }
        true
    }

    /// A command was sent at `now_us`.
    ///
    /// # Real-time
    pub fn sent(&mut self, now_us: u64) {
        if self.roll(now_us) {
            self.buckets[self.at].sent += 1;
        }
    }

    /// A sensor packet arrived at `now_us`, after `sensors_lost` missed ones;
    /// the board reports `commands_lost` more lost commands; `latency` commands
    /// are in flight.
    ///
    /// # Real-time
    pub fn received(&mut self, now_us: u64, sensors_lost: u64, commands_lost: u64, latency: u32) {
        if !self.roll(now_us) {
            return;
        }
        let b = &mut self.buckets[self.at];
        b.received += 1;
        b.sensors_lost += sensors_lost;
        b.commands_lost += commands_lost;
        if latency > self.limits.warn_latency_ticks {
            self.raise(LinkQuality::Warned);
        }
        self.evaluate(now_us);
    }

    fn raise(&mut self, q: LinkQuality) {
        self.quality = self.quality.max(q);
    }

    fn evaluate(&mut self, now_us: u64) {
        let Some(since) = self.since_us else { return };
        // Judge whole windows only: the first packets alone say little.
        if now_us < since + self.bucket_us * BUCKETS as u64 {
            return;
        }
        let mut t = Bucket::default();
        for b in &self.buckets {
            t.sent += b.sent;
            t.commands_lost += b.commands_lost;
            t.received += b.received;
            t.sensors_lost += b.sensors_lost;
        }
        let frac = |lost: u64, of: u64| if of > 0 { lost as f64 / of as f64 } else { 0.0 };
        let c = frac(t.commands_lost, t.sent).min(1.0);
        let s = frac(t.sensors_lost, t.received + t.sensors_lost);
        let worst = c.max(s);
        self.last_fraction = worst;
        self.last_is_commands = c >= s;
        self.worst_permille = self.worst_permille.max((worst * 1000.0).round() as u32);
        if worst > self.limits.stop_loss {
            self.raise(LinkQuality::Stop);
        } else if worst > self.limits.warn_loss {
            self.raise(LinkQuality::Warned);
        }
    }

    /// The verdict so far (latched at its worst).
    pub fn quality(&self) -> LinkQuality {
        self.quality
    }

    /// Worst loss over any whole window so far (‰).
    pub fn worst_permille(&self) -> u32 {
        self.worst_permille
    }

    /// The loss of the latest whole window (fraction), and whether commands
    /// (else sensor packets) were the worse.
    pub fn latest(&self) -> (f64, bool) {
        (self.last_fraction, self.last_is_commands)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use engine::robot::RobotModel;

    fn monitor() -> QualityMonitor {
        let mut q = QualityMonitor::new(&RobotModel::default_model().link);
        q.start(0);
        q
    }

    /// `n` ms at 1 kHz, losing every `every`-th sensor packet and command.
    fn feed(q: &mut QualityMonitor, from_ms: u64, n: u64, every: u64) {
        for t in from_ms..from_ms + n {
            q.sent(t * 1000);
            let lost = u64::from(every > 0 && t % every == 0);
            q.received(t * 1000, lost, lost, 1);
        }
    }

    #[test]
    fn a_clean_link_stays_good() {
        let mut q = monitor();
        feed(&mut q, 1, 5000, 0);
        assert_eq!(q.quality(), LinkQuality::Good);
        assert_eq!(q.worst_permille(), 0);
    }

    #[test]
    fn half_a_percent_is_good_two_percent_warns_half_stops() {
        let mut q = monitor();
        feed(&mut q, 1, 3000, 200);
        assert_eq!(q.quality(), LinkQuality::Good, "{}", q.worst_permille());
        feed(&mut q, 3001, 3000, 50);
        assert_eq!(q.quality(), LinkQuality::Warned);
        assert!(
            (15..=25).contains(&q.worst_permille()),
            "{}",
            q.worst_permille()
        );
        feed(&mut q, 6001, 3000, 2);
        assert_eq!(q.quality(), LinkQuality::Stop);
    }

    #[test]
    fn a_burst_is_judged_over_its_window_not_the_whole_run() {
        let mut q = monitor();
        feed(&mut q, 1, 20_000, 0);
        // 150 ms with every packet lost, inside 20 s of a clean link: 15 %
        // of one window (a run-long average would say 0.75 %).
        for t in 20_001..20_151u64 {
            q.sent(t * 1000);
        }
        q.received(20_151_000, 150, 150, 1);
        feed(&mut q, 20_152, 2000, 0);
        assert_eq!(q.quality(), LinkQuality::Warned);
        assert!(
            (140..=180).contains(&q.worst_permille()),
            "{}",
            q.worst_permille()
        );
    }

    #[test]
    fn the_first_partial_window_is_not_judged() {
        let mut q = monitor();
        q.sent(1000);
        q.received(1000, 5, 5, 1);
        assert_eq!(q.quality(), LinkQuality::Good);
    }

    #[test]
    fn latency_beyond_the_threshold_warns() {
        let mut q = monitor();
        q.received(1000, 0, 0, 11);
        assert_eq!(q.quality(), LinkQuality::Warned);
    }
}

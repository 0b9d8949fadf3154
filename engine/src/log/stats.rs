//! The run's statistics, gathered by the logger thread from every record:
//! tracking errors, peak currents, the feed-forward's share and the loop's
//! timing ([`RunStats`]); what the run summary prints of them.

use super::{TickFlags, TickRecord};
use crate::robot::{ControlMode, JOINT_NAMES, NJ};
use crate::units::coords_from_si;
use hdrhistogram::Histogram;
use std::fmt;

/// Loop timing statistics (µs).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LoopTiming {
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    pub compute_p99_us: f64,
    pub compute_max_us: f64,
    /// Ticks whose start was late by less than each of [`LATENESS_BOUNDS_US`]
    /// (the last bucket: the rest).
    pub lateness_histogram: [u64; LATENESS_BOUNDS_US.len() + 1],
}

/// Upper bounds (µs) of the period-error histogram's buckets.
pub const LATENESS_BOUNDS_US: [u64; 6] = [10, 50, 100, 250, 500, 1000];

/// How much of the current the feed-forward was, over a run (every tick
/// not at rest or in safe mode).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FeedForwardStats {
    /// The controller's mode.
    pub mode: ControlMode,
    /// Largest |i_ff| (A) and its joint (robot order).
    pub peak: f64,
    pub peak_joint: usize,
    /// The current limit the peak is a share of (A).
    pub i_max: f64,
    /// RMS of i_ff over every joint and tick (A).
    pub rms: f64,
    /// `rms(i_ff) / rms(i)`: the share of the measured current that is feed-forward.
    pub rms_share: f64,
    /// Ticks whose feed-forward was bounded (`TickFlags::FF_BOUNDED`).
    pub bounded_ticks: u64,
}

impl fmt::Display for FeedForwardStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.mode == ControlMode::Pd {
            return write!(f, "none (--control pd)");
        }
        write!(
            f,
            "{}: peak {:.2} A on {} ({:.1} % of the {:.1} A limit), RMS {:.2} A = {:.1} % of the RMS current; bounded on {} ticks",
            self.mode,
            self.peak,
            JOINT_NAMES[self.peak_joint],
            100.0 * self.peak / self.i_max.max(f64::MIN_POSITIVE),
            self.i_max,
            self.rms,
            100.0 * self.rms_share,
            self.bounded_ticks
        )
    }
}

/// What [`RunStats`] found over a run.
#[derive(Clone, Copy, Debug)]
pub struct RunFigures {
    /// Run time of the last record (s).
    pub duration: f64,
    /// RMS of estimate − target per axis (mm, deg) over the tracking ticks.
    pub rmse_estimate: [f64; 6],
    /// The same for the true pose, where the backend gives one.
    pub rmse_true: Option<[f64; 6]>,
    /// Largest |current| per leg (A).
    pub peak_current: [f64; 4],
    pub feedforward: FeedForwardStats,
    pub timing: LoopTiming,
}

/// Ticks that move on their own (approach, stop, park, hold, safe mode,
/// pause, the tare's dither): not part of the tracking error.
const MOVING_ON_ITS_OWN: TickFlags = TickFlags::APPROACH
    .union(TickFlags::STOPPING)
    .union(TickFlags::PARK)
    .union(TickFlags::HOLD)
    .union(TickFlags::SAFE)
    .union(TickFlags::PAUSED)
    .union(TickFlags::TARE_DITHER);

/// The statistics of a run, one [`TickRecord`] at a time ([`RunStats::add`]).
pub struct RunStats {
    ff: FeedForwardStats,
    sq_ff: f64,
    sq_i: f64,
    n_ff: u64,
    sq_est: [f64; 6],
    sq_true: [f64; 6],
    n_track: u64,
    any_true: bool,
    prev_target: Option<[f64; 6]>,
    peak: [f64; 4],
    duration: f64,
    period_hist: Histogram<u64>,
    compute_hist: Histogram<u64>,
    lateness: [u64; LATENESS_BOUNDS_US.len() + 1],
}

impl RunStats {
    /// Empty statistics; `ff` carries the controller's mode and current limit.
    pub fn new(ff: FeedForwardStats) -> RunStats {
        // Up to 100 s in ns, so no stall falls off the top.
        let hist = || Histogram::<u64>::new_with_bounds(1, 100_000_000_000, 3).expect("histogram");
        RunStats {
            ff,
            sq_ff: 0.0,
            sq_i: 0.0,
            n_ff: 0,
            sq_est: [0.0; 6],
            sq_true: [0.0; 6],
            n_track: 0,
            any_true: false,
            prev_target: None,
            peak: [0.0; 4],
            duration: 0.0,
            period_hist: hist(),
            compute_hist: hist(),
            lateness: [0; LATENESS_BOUNDS_US.len() + 1],
        }
    }

    /// Take one record in.
    pub fn add(&mut self, r: &TickRecord) {
        self.duration = r.t;
        // The state read at tick k answers the command of tick k − 1:
        // errors compare it with the previous tick's target.
        if let Some(prev) = self.prev_target {
            if !r.flags.intersects(MOVING_ON_ITS_OWN) {
                self.n_track += 1;
                let e = coords_from_si(std::array::from_fn(|i| r.estimate[i] - prev[i]));
                for i in 0..6 {
                    self.sq_est[i] += e[i] * e[i];
                }
                if r.has_true {
                    self.any_true = true;
                    let e = coords_from_si(std::array::from_fn(|i| r.true_pose[i] - prev[i]));
                    for i in 0..6 {
                        self.sq_true[i] += e[i] * e[i];
                    }
                }
            }
        }
        self.prev_target = Some(r.target);
        for j in 0..NJ {
            self.peak[j / 3] = self.peak[j / 3].max(r.current[j].abs());
        }
        if !r.flags.intersects(TickFlags::HOLD | TickFlags::SAFE) {
            self.n_ff += 1;
            for j in 0..NJ {
                if r.i_ff[j].abs() > self.ff.peak {
                    self.ff.peak = r.i_ff[j].abs();
                    self.ff.peak_joint = j;
                }
                self.sq_ff += r.i_ff[j] * r.i_ff[j];
                self.sq_i += r.current[j] * r.current[j];
            }
        }
        if r.flags.intersects(TickFlags::FF_BOUNDED) {
            self.ff.bounded_ticks += 1;
        }
        self.period_hist
            .saturating_record(((r.period_error * 1e9) as u64).max(1));
        // Exact counts: the histogram's buckets are only 3 digits precise
        // at their edges.
        let late_us = r.period_error * 1e6;
        let bucket = LATENESS_BOUNDS_US
            .iter()
            .position(|hi| late_us < *hi as f64)
            .unwrap_or(LATENESS_BOUNDS_US.len());
        self.lateness[bucket] += 1;
        self.compute_hist
            .saturating_record(((r.compute * 1e9) as u64).max(1));
    }

    /// The figures of every record taken in.
    pub fn finish(self) -> RunFigures {
        let n = self.n_track;
        let rms = |sq: &[f64; 6]| -> [f64; 6] {
            std::array::from_fn(|i| {
                if n > 0 {
                    (sq[i] / n as f64).sqrt()
                } else {
                    0.0
                }
            })
        };
        let mut ff = self.ff;
        if self.sq_i > 0.0 {
            ff.rms = (self.sq_ff / (self.n_ff.max(1) * NJ as u64) as f64).sqrt();
            ff.rms_share = (self.sq_ff / self.sq_i).sqrt();
        }
        let us = |h: &Histogram<u64>, q: f64| h.value_at_quantile(q) as f64 / 1e3;
        RunFigures {
            duration: self.duration,
            rmse_estimate: rms(&self.sq_est),
            rmse_true: self.any_true.then(|| rms(&self.sq_true)),
            peak_current: self.peak,
            feedforward: ff,
            timing: LoopTiming {
                p50_us: us(&self.period_hist, 0.5),
                p99_us: us(&self.period_hist, 0.99),
                p999_us: us(&self.period_hist, 0.999),
                max_us: self.period_hist.max() as f64 / 1e3,
                compute_p99_us: us(&self.compute_hist, 0.99),
                compute_max_us: self.compute_hist.max() as f64 / 1e3,
                lateness_histogram: self.lateness,
            },
        }
    }
}

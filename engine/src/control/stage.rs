//! The tick's stages, their timing and the run's counters; what one tick
//! carries from stage to stage.

use crate::log::TickFlags;
use crate::pose::State;
use std::time::Instant;

/// One stage of the tick, in pipeline order: every stage is timed under
/// its own name (the summary and the log's stage columns use this list).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    Read,
    Take,
    Filter,
    BrakeAhead,
    Ik,
    Dynamics,
    Write,
    Estimate,
    Record,
}

impl Stage {
    /// Every stage, in pipeline order.
    pub const ALL: [Stage; 9] = [
        Stage::Read,
        Stage::Take,
        Stage::Filter,
        Stage::BrakeAhead,
        Stage::Ik,
        Stage::Dynamics,
        Stage::Write,
        Stage::Estimate,
        Stage::Record,
    ];
    /// Number of stages.
    pub const COUNT: usize = Stage::ALL.len();

    /// Short name, as in the summary and the log's column names.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Read => "read",
            Stage::Take => "take",
            Stage::Filter => "filter",
            Stage::BrakeAhead => "brake_ahead",
            Stage::Ik => "ik",
            Stage::Dynamics => "dynamics",
            Stage::Write => "write",
            Stage::Estimate => "estimate",
            Stage::Record => "record",
        }
    }
}

/// Counters of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    pub ticks: u64,
    pub underruns: u64,
    pub clamps: u64,
    pub rejected: u64,
    pub deadline_misses: u64,
    pub saturated_ticks: u64,
}

/// Per-stage timing (s): worst and total, indexed by [`Stage`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    pub max: [f64; Stage::COUNT],
    pub sum: [f64; Stage::COUNT],
}

impl StageTimes {
    /// Worst time of `stage` (s).
    pub fn max(&self, stage: Stage) -> f64 {
        self.max[stage as usize]
    }

    /// Mean time of `stage` over `ticks` (s).
    pub fn mean(&self, stage: Stage, ticks: u64) -> f64 {
        self.sum[stage as usize] / ticks.max(1) as f64
    }

    /// The stage with the worst single time, and that time (s).
    pub fn worst(&self) -> (Stage, f64) {
        Stage::ALL
            .iter()
            .map(|s| (*s, self.max(*s)))
            .fold((Stage::Read, 0.0), |w, c| if c.1 > w.1 { c } else { w })
    }
}

/// What one tick carries from stage to stage.
pub(super) struct TickState {
    /// The flags gathered so far.
    pub(super) flags: TickFlags,
    /// Script location and motion time of the setpoint taken.
    pub(super) origin: u32,
    pub(super) sp_time: f64,
    /// Run time of the tick (s).
    pub(super) now: f64,
    /// What the filter is to follow: pose, coordinate rates and accelerations.
    pub(super) goal: Option<State>,
    /// The filter passed the goal unchanged on every axis this tick.
    pub(super) exact: bool,
    pub(super) start: Instant,
    pub(super) stamp: Instant,
}

impl TickState {
    /// # Real-time
    pub(super) fn new(now: f64) -> Self {
        let start = Instant::now();
        TickState {
            flags: TickFlags::NONE,
            origin: 0,
            sp_time: now,
            now,
            goal: None,
            exact: false,
            start,
            stamp: start,
        }
    }

    /// Bill the time since the last lap to `stage`.
    ///
    /// # Real-time
    pub(super) fn lap(&mut self, stage: Stage, times: &mut StageTimes) {
        let now = Instant::now();
        let dt = now.duration_since(self.stamp).as_secs_f64();
        self.stamp = now;
        let k = stage as usize;
        times.max[k] = times.max[k].max(dt);
        times.sum[k] += dt;
    }
}

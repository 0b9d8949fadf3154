//! The tracking verdict of a run: one line per labelled segment, **good**,
//! **degraded** or **failed**, against the thresholds of the robot
//! description (`[limits] tracking_warn`, `tracking_fail`,
//! `tracking_min_amplitude`).
//!
//! Per segment (a maximal run of rows with one label, as the report's
//! segments; a label that comes back is `name #2`), over the rows where the
//! platform *tracks* — not the engine's own motion ([`ENGINE_MOTION`]: the
//! approach, stops, holds, pauses, underrun brakes, rejoins, parking, safe
//! mode, the tare's dither):
//!
//! - **relative RMSE**: translations and rotations apart, the RMS error vector
//!   `√(Σ RMSE²)` (mm or deg) over the motion's amplitude `√(Σ A²)`, where an
//!   axis's amplitude `A` is half the peak-to-peak of its target in the
//!   segment; an amplitude below `tracking_min_amplitude` counts as that
//!   floor, so a still segment is judged on millimetres, not on nothing. The
//!   worse of the two counts.
//! - **saturation**: the share of the tracked rows with a motor current at its
//!   limit (the `saturated` flag).
//!
//! Either above `tracking_fail` fails the segment; either above
//! `tracking_warn` degrades it. A run without any label is judged as one
//! segment, `whole run`.
//!
//! The live run ([`crate::run`]'s logger) and the report feed the same
//! [`SegmentTally`] the same numbers (the log keeps every value exactly), so
//! the two verdicts agree line for line.
//!
//! ```
//! use engine::log::TickFlags;
//! use engine::verdict::{Grade, SegmentTally};
//! use engine::robot::RobotModel;
//! let limits = RobotModel::default_model().limits.tracking;
//! let mut tally = SegmentTally::new(limits);
//! for i in 0..1000 {
//!     let x = 20.0 * (i as f64 * 0.0126).sin(); // mm
//!     let target = [x, 0.0, 0.0, 0.0, 0.0, 0.0];
//!     let estimate = [x + 0.2, 0.0, 0.0, 0.0, 0.0, 0.0];
//!     tally.add(1, "x sine", i as f64 * 1e-3, &target, &estimate, TickFlags::default());
//! }
//! let v = tally.finish();
//! assert_eq!(v.segments[0].grade, Grade::Good); // 0.2 mm on ±20 mm
//! ```

use crate::log::TickFlags;
use crate::robot::{Threshold, TrackingLimits};
use std::fmt;

/// Flags of rows where the engine moves on its own (not tracking the
/// script's target): these rows are not judged.
pub const ENGINE_MOTION: TickFlags = TickFlags::APPROACH
    .union(TickFlags::STOPPING)
    .union(TickFlags::PARK)
    .union(TickFlags::HOLD)
    .union(TickFlags::SAFE)
    .union(TickFlags::PAUSED)
    .union(TickFlags::UNDERRUN)
    .union(TickFlags::REJOIN)
    .union(TickFlags::TARE_DITHER);

/// How a segment went.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Grade {
    Good,
    Degraded,
    Failed,
}

impl Grade {
    /// `good`, `degraded` or `failed`.
    pub fn name(self) -> &'static str {
        match self {
            Grade::Good => "good",
            Grade::Degraded => "degraded",
            Grade::Failed => "failed",
        }
    }
}

/// The verdict of one segment, with the numbers it rests on.
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentVerdict {
    /// Label (with `#2` … for a label that comes back), or `whole run`.
    pub name: String,
    /// Time of the segment's first and last row (s).
    pub t0: f64,
    pub t1: f64,
    /// Rows of the segment, and those judged (tracking, finite).
    pub rows: usize,
    pub tracked: usize,
    /// RMSE of estimate − target per axis over the tracked rows (mm, deg).
    pub rmse: [f64; 6],
    /// Half the peak-to-peak of the target per axis (mm, deg).
    pub amplitude: [f64; 6],
    /// Relative RMSE of translations and of rotations (fractions).
    pub relative: [f64; 2],
    /// Share of the tracked rows at the current limit.
    pub saturation: f64,
    pub grade: Grade,
    /// The thresholds it was judged against.
    pub limits: TrackingLimits,
}

impl SegmentVerdict {
    /// The worse relative RMSE and which group it is (`translation`/`rotation`).
    pub fn worst_relative(&self) -> (f64, &'static str) {
        if self.relative[1] > self.relative[0] {
            (self.relative[1], "rotation")
        } else {
            (self.relative[0], "translation")
        }
    }

    /// Why the grade: one phrase.
    pub fn reason(&self) -> String {
        let (rel, group) = self.worst_relative();
        let l = &self.limits;
        let pct = |v: f64| format!("{:.1} %", 100.0 * v);
        if self.tracked == 0 {
            return "no tracked rows (the engine held or moved on its own throughout)".into();
        }
        let rmse = format!("{group} RMSE {} of the motion's amplitude", pct(rel));
        let sat = format!("{} of the time at the current limit", pct(self.saturation));
        let against = |t: &Threshold, word: &str| {
            let mut parts = Vec::new();
            if rel > t.relative_rmse {
                parts.push(format!("{rmse} ({word} above {})", pct(t.relative_rmse)));
            }
            if self.saturation > t.saturation {
                parts.push(format!("{sat} ({word} above {})", pct(t.saturation)));
            }
            parts.join("; ")
        };
        match self.grade {
            Grade::Failed => against(&l.fail, "fails"),
            Grade::Degraded => against(&l.warn, "degraded"),
            Grade::Good => format!("{rmse}, {sat}"),
        }
    }
}

impl fmt::Display for SegmentVerdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} ({:.3}–{:.3} s): {} — {}",
            self.name,
            self.t0,
            self.t1,
            self.grade.name(),
            self.reason()
        )
    }
}

/// The verdict of a run: one entry per labelled segment.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Verdict {
    pub segments: Vec<SegmentVerdict>,
}

impl Verdict {
    /// The worst grade, `None` without any segment.
    pub fn worst(&self) -> Option<Grade> {
        self.segments.iter().map(|s| s.grade).max()
    }

    /// Whether a segment failed (`mpscript run` then exits with code 3).
    pub fn failed(&self) -> bool {
        self.worst() == Some(Grade::Failed)
    }
}

/// Sums of one segment.
#[derive(Clone, Debug)]
struct Acc {
    name: String,
    label: u32,
    t0: f64,
    t1: f64,
    rows: usize,
    tracked: usize,
    saturated: usize,
    sq: [f64; 6],
    lo: [f64; 6],
    hi: [f64; 6],
}

impl Acc {
    fn new(label: u32, name: String, t: f64) -> Acc {
        Acc {
            name,
            label,
            t0: t,
            t1: t,
            rows: 0,
            tracked: 0,
            saturated: 0,
            sq: [0.0; 6],
            lo: [f64::INFINITY; 6],
            hi: [f64::NEG_INFINITY; 6],
        }
    }

    fn add(&mut self, t: f64, target: &[f64; 6], estimate: &[f64; 6], flags: TickFlags) {
        self.rows += 1;
        self.t1 = t;
        if flags.intersects(ENGINE_MOTION) {
            return;
        }
        if !(target.iter().chain(estimate).all(|v| v.is_finite())) {
            return;
        }
        self.tracked += 1;
        if flags.intersects(TickFlags::SATURATED) {
            self.saturated += 1;
        }
        for a in 0..6 {
            let e = crate::units::axis_error(a, estimate[a], target[a]);
            self.sq[a] += e * e;
            self.lo[a] = self.lo[a].min(target[a]);
            self.hi[a] = self.hi[a].max(target[a]);
        }
    }

    fn judge(&self, limits: &TrackingLimits) -> SegmentVerdict {
        let n = self.tracked;
        let rmse: [f64; 6] = std::array::from_fn(|a| {
            if n > 0 {
                (self.sq[a] / n as f64).sqrt()
            } else {
                f64::NAN
            }
        });
        let amplitude: [f64; 6] = std::array::from_fn(|a| {
            if n > 0 {
                0.5 * (self.hi[a] - self.lo[a])
            } else {
                0.0
            }
        });
        let group = |g: usize| -> f64 {
            let r = &rmse[3 * g..3 * g + 3];
            let a = &amplitude[3 * g..3 * g + 3];
            let err = r.iter().map(|v| v * v).sum::<f64>().sqrt();
            let amp = a.iter().map(|v| v * v).sum::<f64>().sqrt();
            err / amp.max(limits.min_amplitude[g])
        };
        let (relative, saturation) = if n > 0 {
            ([group(0), group(1)], self.saturated as f64 / n as f64)
        } else {
            ([0.0, 0.0], 0.0)
        };
        let worst = relative[0].max(relative[1]);
        let over = |t: &Threshold| worst > t.relative_rmse || saturation > t.saturation;
        let grade = if over(&limits.fail) {
            Grade::Failed
        } else if over(&limits.warn) {
            Grade::Degraded
        } else {
            Grade::Good
        };
        SegmentVerdict {
            name: self.name.clone(),
            t0: self.t0,
            t1: self.t1,
            rows: self.rows,
            tracked: n,
            rmse,
            amplitude,
            relative,
            saturation,
            grade,
            limits: *limits,
        }
    }
}

/// Accumulates the verdict row by row, as a run is logged or a log is read.
/// Allocates only when a segment opens; not for the 1 kHz thread.
#[derive(Clone, Debug)]
pub struct SegmentTally {
    limits: TrackingLimits,
    done: Vec<SegmentVerdict>,
    open: Option<Acc>,
    /// How often each label name has opened a segment.
    seen: Vec<(String, usize)>,
    whole: Option<Acc>,
}

impl SegmentTally {
    /// An empty tally judged against `limits`.
    pub fn new(limits: TrackingLimits) -> SegmentTally {
        SegmentTally {
            limits,
            done: Vec::new(),
            open: None,
            seen: Vec::new(),
            whole: None,
        }
    }

    /// One row: label id (0 = none) and its name, time (s), target and
    /// estimate relative to home (mm, deg), the row's flags.
    pub fn add(
        &mut self,
        label: u32,
        name: &str,
        t: f64,
        target: &[f64; 6],
        estimate: &[f64; 6],
        flags: TickFlags,
    ) {
        self.whole
            .get_or_insert_with(|| Acc::new(0, "whole run".into(), t))
            .add(t, target, estimate, flags);
        if self.open.as_ref().is_some_and(|a| a.label != label) {
            self.close();
        }
        if label == 0 {
            return;
        }
        if self.open.is_none() {
            let count = match self.seen.iter_mut().find(|(n, _)| n == name) {
                Some((_, c)) => {
                    *c += 1;
                    *c
                }
                None => {
                    self.seen.push((name.to_string(), 1));
                    1
                }
            };
            let shown = if count == 1 {
                name.to_string()
            } else {
                format!("{name} #{count}")
            };
            self.open = Some(Acc::new(label, shown, t));
        }
        if let Some(a) = self.open.as_mut() {
            a.add(t, target, estimate, flags);
        }
    }

    fn close(&mut self) {
        if let Some(a) = self.open.take() {
            self.done.push(a.judge(&self.limits));
        }
    }

    /// The verdict: the labelled segments, or the whole run when none.
    pub fn finish(mut self) -> Verdict {
        self.close();
        if self.done.is_empty() {
            if let Some(w) = &self.whole {
                self.done.push(w.judge(&self.limits));
            }
        }
        Verdict {
            segments: self.done,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> TrackingLimits {
        TrackingLimits {
            warn: Threshold {
                relative_rmse: 0.1,
                saturation: 0.01,
            },
            fail: Threshold {
                relative_rmse: 0.5,
                saturation: 0.1,
            },
            min_amplitude: [2.0, 1.0],
        }
    }

    /// `n` rows of a sine of amplitude `amp` on `axis`, the estimate scaled by `gain`.
    fn sine(t: &mut SegmentTally, label: u32, name: &str, axis: usize, amp: f64, gain: f64) {
        for i in 0..2000 {
            let s = amp * (i as f64 * std::f64::consts::TAU / 500.0).sin();
            let mut target = [0.0; 6];
            let mut est = [0.0; 6];
            target[axis] = s;
            est[axis] = gain * s;
            t.add(label, name, i as f64 * 1e-3, &target, &est, TickFlags::NONE);
        }
    }

    #[test]
    fn relative_error_of_a_scaled_sine() {
        // estimate = g · target: RMSE = |g − 1| · A / √2, relative |g − 1| / √2
        for (gain, grade) in [
            (1.05, Grade::Good),
            (1.4, Grade::Degraded),
            (2.0, Grade::Failed),
        ] {
            let mut t = SegmentTally::new(limits());
            sine(&mut t, 1, "x", 0, 20.0, gain);
            let v = t.finish();
            let s = &v.segments[0];
            let expect = (gain - 1.0) / 2f64.sqrt();
            assert!((s.relative[0] - expect).abs() < 1e-3, "{s:?}");
            assert!((s.amplitude[0] - 20.0).abs() < 1e-9);
            assert_eq!(s.grade, grade, "{s}");
        }
    }

    #[test]
    fn segments_split_on_label_changes_and_repeat_names() {
        let mut t = SegmentTally::new(limits());
        sine(&mut t, 1, "a", 0, 20.0, 1.0);
        sine(&mut t, 0, "", 0, 20.0, 3.0); // unlabelled: not a segment
        sine(&mut t, 2, "b", 3, 10.0, 1.0);
        sine(&mut t, 1, "a", 1, 20.0, 1.3);
        let v = t.finish();
        let names: Vec<&str> = v.segments.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["a", "b", "a #2"]);
        assert_eq!(v.worst(), Some(Grade::Degraded));
        assert!(!v.failed());
    }

    #[test]
    fn engine_motion_and_saturation() {
        let mut t = SegmentTally::new(limits());
        // an approach with a huge error is not judged
        for i in 0..500 {
            let e = [30.0, 0.0, 0.0, 0.0, 0.0, 0.0];
            t.add(1, "s", i as f64 * 1e-3, &[0.0; 6], &e, TickFlags::APPROACH);
        }
        // a still target, 1 mm off: 1 mm over the 2 mm floor is 0.5, not above the fail level
        for i in 0..1000 {
            let e = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
            let f = if i < 50 {
                TickFlags::SATURATED
            } else {
                TickFlags::NONE
            };
            t.add(1, "s", 0.5 + i as f64 * 1e-3, &[0.0; 6], &e, f);
        }
        let v = t.finish();
        let s = &v.segments[0];
        assert_eq!((s.rows, s.tracked), (1500, 1000));
        assert!((s.relative[0] - 0.5).abs() < 1e-12);
        assert!((s.saturation - 0.05).abs() < 1e-12);
        assert_eq!(s.grade, Grade::Degraded, "{s}");
        assert!(
            s.reason()
                .contains("5.0 % of the time at the current limit"),
            "{s}"
        );
    }

    #[test]
    fn an_unlabelled_run_is_judged_whole() {
        let mut t = SegmentTally::new(limits());
        sine(&mut t, 0, "", 5, 10.0, 0.2);
        let v = t.finish();
        assert_eq!(v.segments.len(), 1);
        assert_eq!(v.segments[0].name, "whole run");
        assert!(v.failed());
    }
}

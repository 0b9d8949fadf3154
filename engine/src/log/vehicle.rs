//! The vehicle's state in a cued run's log: the `veh_*` columns, before
//! the `marker` column, in a run started with
//! [`crate::runner::RunOptions::vehicle`].
//!
//! The script thread's cue records each vehicle sample it takes with
//! [`VehicleTrack::record`], stamped with the control tick that will take
//! the setpoint made from it (the tick now plus the setpoints queued ahead);
//! the logger thread writes, in each row, the newest sample due by that
//! row's tick (empty fields before the first). Never touched by the
//! control thread. The columns are groups of the log's column table
//! ([`super::columns::COLUMNS`]); [`read_vehicle`] and [`RunLog::vehicle`]
//! give them back from the one reader (`None` for a log without them:
//! every older log).

pub use super::columns::{flag_bits, VEHICLE_COLUMNS};
use super::read::{LogError, RunLog};
use cueing::VehicleState;
use std::collections::VecDeque;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// The vehicle samples of a run: recorded by the cue, read by the logger.
#[derive(Clone, Default)]
pub struct VehicleTrack {
    queue: Arc<Mutex<VecDeque<(u64, VehicleState)>>>,
    waiting: Arc<AtomicUsize>,
}

impl std::fmt::Debug for VehicleTrack {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VehicleTrack")
            .field("waiting", &self.waiting.load(Ordering::Relaxed))
            .finish()
    }
}

impl VehicleTrack {
    /// Record `s`, due with the stream's take `take` (the setpoint made
    /// from it: [`TickRecord::taken`](super::TickRecord::taken)).
    pub fn record(&self, take: u64, s: &VehicleState) {
        let mut q = self.queue.lock().unwrap_or_else(|e| e.into_inner());
        q.push_back((take, *s));
        self.waiting.store(q.len(), Ordering::Release);
    }

    /// The newest sample due by the stream's take `take`, if any came
    /// since the last call.
    pub(crate) fn take_until(&self, take: u64) -> Option<VehicleState> {
        if self.waiting.load(Ordering::Acquire) == 0 {
            return None;
        }
        let mut q = self.queue.lock().unwrap_or_else(|e| e.into_inner());
        let mut out = None;
        while q.front().is_some_and(|m| m.0 <= take) {
            out = q.pop_front().map(|m| m.1);
        }
        self.waiting.store(q.len(), Ordering::Release);
        out
    }
}

/// The `veh_*` columns of a log, row by row (NaN where a row has no
/// sample yet).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VehicleColumns {
    /// The vehicle's time (s).
    pub t: Vec<f64>,
    /// Specific force x, y, z (m/s²).
    pub f: [Vec<f64>; 3],
    /// Angular velocity x, y, z (rad/s).
    pub w: [Vec<f64>; 3],
    /// Attitude w, x, y, z.
    pub q: [Vec<f64>; 4],
    /// `veh_flags` bits (0 where empty).
    pub flags: Vec<u32>,
}

/// Why the vehicle columns could not be read: the log could not.
#[derive(Debug, thiserror::Error)]
pub enum VehicleReadError {
    #[error(transparent)]
    Log(#[from] LogError),
}

/// The vehicle columns of the log at `path`, `None` when it has none.
pub fn read_vehicle(path: &Path) -> Result<Option<VehicleColumns>, VehicleReadError> {
    Ok(RunLog::read(path)?.vehicle())
}

impl RunLog {
    /// The log's vehicle columns ([`VEHICLE_COLUMNS`], kept by name by the
    /// one reader), `None` when it has none.
    pub fn vehicle(&self) -> Option<VehicleColumns> {
        let mut cols = Vec::with_capacity(VEHICLE_COLUMNS.len());
        for name in VEHICLE_COLUMNS {
            cols.push(self.column(name)?);
        }
        let mut it = cols.into_iter();
        let mut next = || it.next().unwrap_or_default();
        Some(VehicleColumns {
            t: next(),
            f: std::array::from_fn(|_| next()),
            w: std::array::from_fn(|_| next()),
            q: std::array::from_fn(|_| next()),
            flags: next()
                .into_iter()
                .map(|b| if b.is_finite() { b as u32 } else { 0 })
                .collect(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::read::RunLog;
    use crate::log::writer::CsvLog;
    use crate::log::TickRecord;

    /// A cued log's rows hold the newest sample due by their tick, empty
    /// before the first; the columns read back, and the log reads as any
    /// other (the vehicle's columns sit before the marker's).
    #[test]
    fn the_vehicle_columns_round_trip_and_the_log_still_reads() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cued.csv");
        let track = VehicleTrack::default();
        let mut braking = VehicleState::at_rest(12.5);
        braking.specific_force.x = -6.0;
        track.record(2, &braking);
        let mut csv = CsvLog::open_cued(&path, &TickRecord::default(), true, true).unwrap();
        for tick in 0..5 {
            let r = TickRecord {
                tick,
                t: tick as f64 * 1e-3,
                ..TickRecord::default()
            };
            let veh = track.take_until(tick);
            csv.row_cued(&r, "", true, veh, None).unwrap();
        }
        csv.writer.flush().unwrap();
        drop(csv);
        let v = read_vehicle(&path).unwrap().expect("the columns");
        assert!(v.t[..2].iter().all(|t| t.is_nan()), "{:?}", v.t);
        assert_eq!(&v.t[2..], &[12.5, 12.5, 12.5]);
        assert_eq!(v.f[0][4], -6.0);
        assert_eq!(v.f[2][4], cueing::G);
        assert_eq!(v.q[0][4], 1.0);
        assert_eq!(v.flags[4], 1);
        let log = RunLog::read(&path).unwrap();
        assert_eq!(log.len(), 5);
    }

    /// The vehicle's and the marker's columns are groups of the one column
    /// table: written where they always were (the vehicle's before the
    /// marker, the marker last, empty fields without a sample), read by the
    /// one reader, and written back by `RunLog::to_csv` as they read.
    #[test]
    fn the_vehicle_and_marker_columns_are_the_tables() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cued.csv");
        let mut csv = CsvLog::open_cued(&path, &TickRecord::default(), true, true).unwrap();
        let mut s = VehicleState::at_rest(2.0);
        s.attitude = None;
        for tick in 0..4 {
            let r = TickRecord {
                tick,
                t: tick as f64 * 1e-3,
                ..TickRecord::default()
            };
            let veh = (tick == 1).then_some(s);
            let marker = [None, Some("trial 1"), None, Some("a, \"b\" | c")][tick as usize];
            csv.row_cued(&r, "", true, veh, marker).unwrap();
        }
        csv.writer.flush().unwrap();
        drop(csv);
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        let tail = format!("{},marker", VEHICLE_COLUMNS.join(","));
        assert!(lines[0].ends_with(&tail), "{}", lines[0]);
        assert!(
            lines[1].ends_with(",0,0.0,0.0,,,,,,,,,,,,,"),
            "{}",
            lines[1]
        );
        assert!(
            lines[2].ends_with(",2.0,0.0,0.0,9.81,0.0,0.0,0.0,,,,,1,trial 1"),
            "{}",
            lines[2]
        );
        assert!(
            lines[4].ends_with(",1,\"a, \"\"b\"\" | c\""),
            "{}",
            lines[4]
        );
        let log = RunLog::read(&path).unwrap();
        let markers = vec![
            (0.001, "trial 1".to_string()),
            (0.003, "a, \"b\" | c".to_string()),
        ];
        assert_eq!(log.markers, markers);
        let v = log.vehicle().expect("the columns");
        assert!(v.t[0].is_nan() && v.q[0][2].is_nan());
        assert_eq!(
            (v.t[3], v.f[2][3], v.flags[0], v.flags[3]),
            (2.0, cueing::G, 0, 1)
        );
        let back = RunLog::from_bytes(log.to_csv().as_bytes(), "again").unwrap();
        assert_eq!(back.markers, markers);
        assert_eq!(back.vehicle().unwrap().t[1..], v.t[1..]);
        assert_eq!(back.vehicle().unwrap().flags, v.flags);
    }

    /// An older log has no vehicle columns: `None`, not an error.
    #[test]
    fn a_log_without_the_columns_reads_none() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("plain.csv");
        let mut csv = CsvLog::open(&path, &TickRecord::default()).unwrap();
        csv.row_cued(&TickRecord::default(), "", true, None, None)
            .unwrap();
        csv.writer.flush().unwrap();
        drop(csv);
        assert_eq!(read_vehicle(&path).unwrap(), None);
    }
}

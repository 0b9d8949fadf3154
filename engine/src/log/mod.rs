//! The run log: the fixed-size [`TickRecord`] the control thread produces once
//! per tick and its flags ([`TickFlags`]), the CSV layout (the column table [`columns`]),
//! the writer ([`writer`]: the log, its disk probe, side logs), the run's
//! statistics ([`stats`]) and the reader ([`read`]).
//!
//! One row per tick, nothing skipped. Units are in the header names. Pose
//! columns are relative to home in mm and degrees; joints in rad and rad/s,
//! robot joint names; currents in A. Optional column groups (true pose, IMU)
//! are present only when the backend provides them, the vehicle's
//! (`veh_*`, [`vehicle`]) only in a cued run and the last column (`marker`,
//! [`marker`]) only in a run that takes markers; a reader finds columns by
//! name ([`Layout`]). A new column is one entry of [`columns::COLUMNS`].

pub mod columns;
pub mod flags;
pub mod marker;
pub mod read;
pub mod stats;
pub mod vehicle;
pub mod writer;

pub use columns::{header_for, Layout, MissingColumn, COLUMNS, MARKER_COLUMN};
pub use flags::TickFlags;
pub use marker::Markers;
pub use vehicle::{read_vehicle, VehicleColumns, VehicleTrack, VEHICLE_COLUMNS};
pub use writer::{check_log, LogWriteError, SideLog, SideLogError};

use crate::backend::LinkStats;
use crate::robot::Joints;

/// Everything one control tick saw and did. Fixed-size and `Copy`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TickRecord {
    /// Tick number from 0.
    pub tick: u64,
    /// Setpoints the control thread has taken from the stream so far, this
    /// tick's included: what the script's samples are matched to (a cue's
    /// vehicle track), whatever the ticks between (an approach, a hold).
    pub taken: u64,
    /// Time since the start of the run (s): `tick · period`.
    pub t: f64,
    /// Label id of the setpoint (0 = none).
    pub label: u16,
    /// The script's target pose relative to home (m, rad).
    pub target: [f64; 6],
    /// The setpoint after the safety filter (m, rad): what was commanded.
    pub setpoint: [f64; 6],
    /// Joint position references sent (rad).
    pub q_ref: Joints,
    /// Feed-forward currents sent (A): 0 with `--control pd`.
    pub i_ff: Joints,
    /// Measured joint positions (rad).
    pub q: Joints,
    /// Measured joint velocities (rad/s).
    pub v: Joints,
    /// Measured motor currents (A).
    pub current: Joints,
    /// Pose estimated from `q` by forward kinematics, relative to home (m, rad).
    pub estimate: [f64; 6],
    /// Rigid-fit residual of the estimate (m, RMS over the four ball joints).
    pub residual: f64,
    /// True pose relative to home (m, rad), when `has_true`.
    pub true_pose: [f64; 6],
    pub has_true: bool,
    /// IMU specific force (m/s²) and gyro (rad/s), when `has_imu`.
    pub imu: [f64; 6],
    pub has_imu: bool,
    /// Link statistics, when the backend talks over a wire (`has_link`).
    pub link: LinkStats,
    pub has_link: bool,
    /// `F_*` bits.
    pub flags: TickFlags,
    /// How late this tick started against its deadline (s).
    pub period_error: f64,
    /// Compute time of the tick (s).
    pub compute: f64,
}

/// The CSV header of a run log, given which optional groups are present.
pub fn header(has_true: bool, has_imu: bool) -> Vec<String> {
    header_with_link(has_true, has_imu, false)
}

/// The CSV header, with the link-statistics group when `has_link`.
pub fn header_with_link(has_true: bool, has_imu: bool, has_link: bool) -> Vec<String> {
    header_for(&TickRecord {
        has_true,
        has_imu,
        has_link,
        ..TickRecord::default()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_and_layout_agree() {
        for (t, i) in [(false, false), (true, false), (true, true)] {
            let h = header(t, i);
            let refs: Vec<&str> = h.iter().map(|s| s.as_str()).collect();
            let c = Layout::find(COLUMNS, &refs).unwrap();
            assert_eq!(c.index("true_x_mm").is_some(), t);
            assert_eq!(c.index("imu_fx_m_s2").is_some(), i);
            assert_eq!(refs[c.index("q_HR_KFE_rad").unwrap()], "q_HR_KFE_rad");
            assert_eq!(c.index("compute_us"), Some(h.len() - 1));
        }
        assert_eq!(header(false, false).len(), 3 + 12 + 60 + 6 + 1 + 3);
        let h = header_with_link(true, false, true);
        let refs: Vec<&str> = h.iter().map(|s| s.as_str()).collect();
        let c = Layout::find(COLUMNS, &refs).unwrap();
        assert_eq!(
            refs[c.index("link_commands_lost").unwrap()],
            "link_commands_lost"
        );
        assert_eq!(
            c.index("flags"),
            c.index("link_latency_ticks").map(|k| k + 1)
        );
    }
}

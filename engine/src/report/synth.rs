//! Synthetic run logs with known content, for tests and benchmarks of the
//! report: every column of the log's column table
//! ([`crate::log::columns`]), filled by the caller.
//!
//! Values are in the log's units (mm, deg, rad, A, µs) and written through
//! the table ([`RunLog::to_csv`]) with Rust's shortest round-trip
//! formatting, so a reader gets them back exactly.
//!
//! ```
//! use engine::report::synth::SyntheticLog;
//! let mut s = SyntheticLog::still(100, 0.001);
//! s.target[0] = s.t.iter().map(|t| 20.0 * (4.0 * std::f64::consts::PI * t).sin()).collect();
//! s.estimate[0] = s.target[0].iter().map(|x| x + 1.0).collect();
//! assert!(s.to_csv().starts_with("tick,t_s,label,target_x_mm"));
//! ```

use crate::log::read::RunLog;
use crate::log::TickFlags;
use crate::log::COLUMNS;
use crate::robot::{Joints, NJ};
use std::path::Path;

/// A run log being made up, column by column.
#[derive(Clone, Debug)]
pub struct SyntheticLog {
    /// Time (s).
    pub t: Vec<f64>,
    /// Label name per row ("" = none).
    pub labels: Vec<String>,
    pub target: [Vec<f64>; 6],
    pub setpoint: [Vec<f64>; 6],
    pub q_ref: [Vec<f64>; NJ],
    pub q: [Vec<f64>; NJ],
    pub v: [Vec<f64>; NJ],
    pub current: [Vec<f64>; NJ],
    /// Feed-forward currents sent (A), 0 unless set.
    pub i_ff: [Vec<f64>; NJ],
    pub estimate: [Vec<f64>; 6],
    pub residual_mm: Vec<f64>,
    pub has_true: bool,
    pub true_pose: [Vec<f64>; 6],
    pub has_imu: bool,
    pub imu: [Vec<f64>; 6],
    pub flags: Vec<TickFlags>,
    pub period_error_us: Vec<f64>,
    pub compute_us: Vec<f64>,
}

impl SyntheticLog {
    /// `n` rows at period `dt` (s), everything at zero (home, no label).
    pub fn still(n: usize, dt: f64) -> SyntheticLog {
        let z = || vec![0.0; n];
        SyntheticLog {
            t: (0..n).map(|i| i as f64 * dt).collect(),
            labels: vec![String::new(); n],
            target: std::array::from_fn(|_| z()),
            setpoint: std::array::from_fn(|_| z()),
            q_ref: std::array::from_fn(|_| z()),
            q: std::array::from_fn(|_| z()),
            v: std::array::from_fn(|_| z()),
            current: std::array::from_fn(|_| z()),
            i_ff: std::array::from_fn(|_| z()),
            estimate: std::array::from_fn(|_| z()),
            residual_mm: z(),
            has_true: false,
            true_pose: std::array::from_fn(|_| z()),
            has_imu: false,
            imu: std::array::from_fn(|_| z()),
            flags: vec![TickFlags::NONE; n],
            period_error_us: z(),
            compute_us: z(),
        }
    }

    /// Set every row's joints (measured and reference) to `q`.
    pub fn with_joints(mut self, q: &Joints) -> SyntheticLog {
        for j in 0..NJ {
            self.q[j].iter_mut().for_each(|v| *v = q[j]);
            self.q_ref[j].iter_mut().for_each(|v| *v = q[j]);
        }
        self
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// No rows.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The log as a [`RunLog`], as the reader would give it.
    pub fn to_run_log(&self) -> RunLog {
        let mut label_names = vec![String::new()];
        let label = self
            .labels
            .iter()
            .map(|l| {
                if l.is_empty() {
                    return 0;
                }
                match label_names.iter().position(|n| n == l) {
                    Some(k) => k as u32,
                    None => {
                        label_names.push(l.clone());
                        (label_names.len() - 1) as u32
                    }
                }
            })
            .collect();
        RunLog {
            source: "synthetic".to_string(),
            tick: (0..self.len() as u64).collect(),
            t: self.t.clone(),
            label,
            label_names,
            target: self.target.clone(),
            setpoint: self.setpoint.clone(),
            q_ref: self.q_ref.clone(),
            q: self.q.clone(),
            v: self.v.clone(),
            current: self.current.clone(),
            i_ff: Some(self.i_ff.clone()),
            estimate: self.estimate.clone(),
            residual_mm: self.residual_mm.clone(),
            true_pose: self.has_true.then(|| self.true_pose.clone()),
            imu: self.has_imu.then(|| self.imu.clone()),
            link: None,
            flags: self.flags.clone(),
            period_error_us: self.period_error_us.clone(),
            compute_us: self.compute_us.clone(),
            markers: Vec::new(),
            cut_at_line: None,
            kept: Vec::new(),
            table: COLUMNS,
        }
    }

    /// The log as CSV text, header first.
    pub fn to_csv(&self) -> String {
        self.to_run_log().to_csv()
    }

    /// Write the log to `path`.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        std::fs::write(path, self.to_csv())
    }
}

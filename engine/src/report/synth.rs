//! Synthetic run logs with known content, for tests and benchmarks of the
//! report: every column of [`crate::log::header`], filled by the caller.
//!
//! Values are in the log's units (mm, deg, rad, A, µs) and written with
//! Rust's shortest round-trip formatting, so a reader gets them back exactly.
//!
//! ```
//! use engine::report::synth::SyntheticLog;
//! let mut s = SyntheticLog::still(100, 0.001);
//! s.target[0] = s.t.iter().map(|t| 20.0 * (4.0 * std::f64::consts::PI * t).sin()).collect();
//! s.estimate[0] = s.target[0].iter().map(|x| x + 1.0).collect();
//! assert!(s.to_csv().starts_with("tick,t_s,label,target_x_mm"));
//! ```

use crate::log::header;
use crate::robot::{Joints, NJ};
use std::fmt::Write as _;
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
    pub flags: Vec<u32>,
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
            flags: vec![0; n],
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

    /// The log as CSV text, header first.
    pub fn to_csv(&self) -> String {
        let h = header(self.has_true, self.has_imu);
        let mut s = String::with_capacity(self.len() * 1200 + 2000);
        s.push_str(&h.join(","));
        s.push('\n');
        for i in 0..self.len() {
            let _ = write!(s, "{},{},{}", i, self.t[i], self.labels[i]);
            let mut put = |v: f64| {
                let _ = write!(s, ",{v}");
            };
            self.target.iter().for_each(|c| put(c[i]));
            self.setpoint.iter().for_each(|c| put(c[i]));
            self.q_ref.iter().for_each(|c| put(c[i]));
            self.q.iter().for_each(|c| put(c[i]));
            self.v.iter().for_each(|c| put(c[i]));
            self.current.iter().for_each(|c| put(c[i]));
            self.i_ff.iter().for_each(|c| put(c[i]));
            self.estimate.iter().for_each(|c| put(c[i]));
            put(self.residual_mm[i]);
            if self.has_true {
                self.true_pose.iter().for_each(|c| put(c[i]));
            }
            if self.has_imu {
                self.imu.iter().for_each(|c| put(c[i]));
            }
            let _ = write!(
                s,
                ",{},{},{}",
                self.flags[i], self.period_error_us[i], self.compute_us[i]
            );
            s.push('\n');
        }
        s
    }

    /// Write the log to `path`.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        std::fs::write(path, self.to_csv())
    }
}

//! Post-processing of a run log: pose estimation, zero-phase filtering,
//! derivatives, error tables and plots — the paper's results section for any
//! run.
//!
//! [`generate`] reads a log ([`crate::log::read::RunLog`]), takes the pose estimate
//! ([`estimate`]), low-pass filters it ([`smooth::LowPass`], Butterworth,
//! forward and backward), derives velocities, accelerations and body rates
//! ([`derive`]), computes the tables ([`metrics`]), the frequency response
//! of excited segments ([`frequency`]), the predicted beside the measured
//! motor currents ([`currents`]), what the occupant of a cued run would feel
//! ([`cueing`]) and the tracking verdict
//! ([`crate::verdict`]), draws the figures ([`plot`]) and writes `report.md` and `report.html` ([`render`]) with
//! its 3D replay ([`replay`]).
//! [`synth`] writes synthetic logs with known content for tests.
//!
//! ```no_run
//! use engine::report::{generate, ReportOptions};
//! use engine::robot::RobotModel;
//! let summary = generate("run.csv".as_ref(), &ReportOptions::default(), &RobotModel::default_model())?;
//! println!("{}", summary.html.display());
//! # Ok::<(), engine::report::ReportError>(())
//! ```

// Numeric code over parallel per-axis and per-joint arrays reads best indexed.
#![allow(clippy::needless_range_loop)]

pub mod analysis;
pub mod cueing;
pub mod currents;
pub mod derive;
pub mod error;
pub mod estimate;
pub mod frequency;
pub mod generate;
pub mod metrics;
pub mod palette;
pub mod plot;
pub mod render;
pub mod replay;
pub mod smooth;
pub mod synth;

pub use analysis::{ReportMetrics, ReportOptions, ReportSummary};
pub use error::ReportError;
pub use estimate::Estimator;
pub use generate::generate;

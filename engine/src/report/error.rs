//! The one error type of the report: what went wrong, where, and what to do.

use super::plot::PlotError;
use super::smooth::SmoothError;
use crate::log::read::LogError;
use std::path::PathBuf;

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The log could not be read, or is too short for the analysis.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The vehicle's columns of a cued run could not be read.
    #[error(transparent)]
    Vehicle(#[from] crate::log::vehicle::VehicleReadError),
    /// Filter design or filtering failed.
    #[error("{0}")]
    Filter(#[from] SmoothError),
    /// An option is out of range.
    #[error("{0}")]
    Option(String),
    /// A figure could not be drawn or written.
    #[error(
        "cannot draw the figure {path}: {error}; check that the folder is writable and has space"
    )]
    Figure { path: PathBuf, error: PlotError },
    /// The output could not be written.
    #[error("cannot write {path}: {message}")]
    Write { path: PathBuf, message: String },
}

impl ReportError {
    pub(crate) fn write(path: &std::path::Path, e: impl std::fmt::Display) -> ReportError {
        ReportError::Write {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }
}

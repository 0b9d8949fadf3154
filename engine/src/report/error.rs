//! The one error type of the report: what went wrong, where, and what to do.

use super::filter::FilterError;
use std::path::PathBuf;

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The log file could not be opened or read.
    #[error("cannot read the run log {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The log's content is not a valid run log.
    #[error("{source_name}: {message}")]
    Invalid {
        /// The log file (or "<input>").
        source_name: String,
        /// What is wrong, with the line or column.
        message: String,
    },
    /// The log is too short for the analysis asked for.
    #[error(
        "{source_name}: the log has {rows} rows ({seconds:.3} s), but the report needs at least \
         {need} rows: {why}; record a longer run{hint}"
    )]
    TooShort {
        source_name: String,
        rows: usize,
        seconds: f64,
        need: usize,
        why: String,
        hint: String,
    },
    /// Filter design or filtering failed.
    #[error("{0}")]
    Filter(#[from] FilterError),
    /// An option is out of range.
    #[error("{0}")]
    Option(String),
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

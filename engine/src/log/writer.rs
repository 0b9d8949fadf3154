//! Writing run logs: the pre-flight probe of the log's disk ([`check_log`]),
//! the CSV writer the logger thread drives ([`CsvLog`]), and the side logs
//! a prompt opens over part of a run ([`SideLog`]).
//!
//! Numbers are written in Rust's shortest round-trip form, so a reader gets
//! back exactly what the engine recorded.

use super::columns::{header_of, Asked, Group, Kind, Row, COLUMNS, GROUP_MAX};
use super::TickRecord;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Why a run log cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum LogWriteError {
    /// The log's folder is missing and cannot be made.
    #[error("cannot create the log's folder {}: {source} ({HINT})", dir.display())]
    Folder {
        dir: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file cannot be created (a directory, no permission, …).
    #[error("cannot create the log {}: {source} ({HINT})", path.display())]
    Create {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file was created but cannot take data (a full disk).
    #[error("cannot write the log {}: {source} (is the disk full? free some space or {HINT})", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A row (or the header) could not be written.
    #[error("{0}")]
    Row(#[from] csv::Error),
}

/// What to do about a log that cannot be written.
const HINT: &str = "choose another with --log";

/// Bytes [`check_log`] writes to prove the log's disk can take a run's
/// start (about 40 ms of log).
const LOG_PROBE: usize = 64 * 1024;

/// Whether a log can be written at `path`, before anything is armed: its
/// folder is made if missing, the file is created and 64 KiB are written and synced (then truncated), so
/// a directory, an unwritable place or a full disk is refused with a
/// message that says what to do. The run itself still watches every write.
pub fn check_log(path: &Path) -> Result<(), LogWriteError> {
    use std::io::Write;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| LogWriteError::Folder {
            dir: dir.to_path_buf(),
            source,
        })?;
    }
    let mut file = create(path)?;
    let written = file
        .write_all(&[b'\n'; LOG_PROBE])
        .and_then(|_| file.sync_data())
        .and_then(|_| file.set_len(0));
    written.map_err(|source| LogWriteError::Write {
        path: path.to_path_buf(),
        source,
    })
}

fn create(path: &Path) -> Result<std::fs::File, LogWriteError> {
    std::fs::File::create(path).map_err(|source| LogWriteError::Create {
        path: path.to_path_buf(),
        source,
    })
}

/// A second log over part of a run (a prompt's `log start FILE` … `log stop`):
/// the same columns as the run's log, for the ticks in between.
#[derive(Clone, Debug, PartialEq)]
pub struct SideLog {
    pub path: PathBuf,
    /// Rows written.
    pub rows: u64,
    /// Run time of the first and the last row (s).
    pub from_t: f64,
    pub to_t: f64,
}

/// Why a side log did not start.
#[derive(Debug, thiserror::Error)]
pub enum SideLogError {
    #[error(transparent)]
    File(#[from] LogWriteError),
    #[error("the logger has stopped")]
    LoggerStopped,
    #[error("the logger did not answer (is the run over?)")]
    NoAnswer,
    #[error("replaced by a newer `log start`")]
    Replaced,
    #[error("stopped before the first row")]
    NoRow,
}

/// The side log the logger thread writes beside the run's log.
pub(crate) struct SideWriter {
    pub(crate) csv: CsvLog,
    pub(crate) log: SideLog,
}

/// The CSV writer of a run log: one row per [`TickRecord`], in the
/// columns of the column table ([`COLUMNS`]) the first record has.
pub(crate) struct CsvLog {
    pub(crate) writer: csv::Writer<std::io::BufWriter<std::fs::File>>,
    /// The groups of the log, in order.
    groups: Vec<&'static Group>,
    field: String,
    float: ryu::Buffer,
    /// The newest vehicle sample taken (a row without a new one repeats it).
    veh_last: Option<cueing::VehicleState>,
}

impl CsvLog {
    pub(crate) fn open(path: &Path, r: &TickRecord) -> Result<CsvLog, LogWriteError> {
        Self::open_with(path, r, false)
    }

    /// [`CsvLog::open`], with the `marker` column last when `marker`.
    pub(crate) fn open_with(
        path: &Path,
        r: &TickRecord,
        marker: bool,
    ) -> Result<CsvLog, LogWriteError> {
        Self::open_cued(path, r, marker, false)
    }

    /// [`CsvLog::open_with`], with the `veh_*` columns before the
    /// marker's when `vehicle`.
    pub(crate) fn open_cued(
        path: &Path,
        r: &TickRecord,
        marker: bool,
        vehicle: bool,
    ) -> Result<CsvLog, LogWriteError> {
        Self::open_table(COLUMNS, path, r, Asked { marker, vehicle })
    }

    /// [`CsvLog::open_cued`] with the columns of `table`, the optional ones
    /// the run asks for as `asked`.
    pub(crate) fn open_table(
        table: &'static [Group],
        path: &Path,
        r: &TickRecord,
        asked: Asked,
    ) -> Result<CsvLog, LogWriteError> {
        let file = create(path)?;
        let mut writer = csv::Writer::from_writer(std::io::BufWriter::with_capacity(1 << 20, file));
        writer.write_record(header_of(table, |g| g.written_for(r, &asked)))?;
        Ok(CsvLog {
            writer,
            groups: table.iter().filter(|g| g.written_for(r, &asked)).collect(),
            field: String::with_capacity(32),
            float: ryu::Buffer::new(),
            veh_last: None,
        })
    }

    /// [`CsvLog::row`], with the marker of the tick (a log with the column).
    pub(crate) fn row_marked(
        &mut self,
        r: &TickRecord,
        label: &str,
        fast: bool,
        marker: Option<&str>,
    ) -> Result<(), csv::Error> {
        self.row_cued(r, label, fast, None, marker)
    }

    /// [`CsvLog::row_marked`], with the vehicle sample that arrived by this
    /// tick (the newest one before stands when none did).
    pub(crate) fn row_cued(
        &mut self,
        r: &TickRecord,
        label: &str,
        fast: bool,
        vehicle: Option<cueing::VehicleState>,
        marker: Option<&str>,
    ) -> Result<(), csv::Error> {
        if vehicle.is_some() {
            self.veh_last = vehicle;
        }
        let veh_last = self.veh_last;
        let row = Row {
            record: r,
            fast,
            label,
            vehicle: veh_last.as_ref(),
            marker,
        };
        self.fields(&row)?;
        self.writer.write_record(None::<&[u8]>)
    }

    fn num(&mut self, v: f64) -> Result<(), csv::Error> {
        // Shortest representation that reads back to the same f64.
        let text = if v.is_finite() {
            self.float.format_finite(v)
        } else if v.is_nan() {
            "NaN"
        } else if v > 0.0 {
            "inf"
        } else {
            "-inf"
        };
        self.writer.write_field(text.as_bytes())
    }

    /// One row: the groups of the log, from `r`; timing written 0 when
    /// `fast` (virtual-clock logs stay reproducible).
    pub(crate) fn row(
        &mut self,
        r: &TickRecord,
        label: &str,
        fast: bool,
    ) -> Result<(), csv::Error> {
        self.row_marked(r, label, fast, None)
    }

    /// The fields of one row, group by group, as the column table says.
    fn fields(&mut self, row: &Row) -> Result<(), csv::Error> {
        let mut values = [0.0; GROUP_MAX];
        for k in 0..self.groups.len() {
            let g = self.groups[k];
            match g.kind {
                Kind::Label => {
                    self.writer.write_field(row.label.as_bytes())?;
                    continue;
                }
                Kind::Marker => {
                    self.writer
                        .write_field(row.marker.unwrap_or("").as_bytes())?;
                    continue;
                }
                _ => {}
            }
            (g.write)(row, &mut values);
            for &v in &values[..g.names.len()] {
                match g.kind {
                    Kind::Sample | Kind::SampleBits if v.is_nan() => {
                        self.writer.write_field(b"")?;
                    }
                    Kind::Number | Kind::Sample => self.num(v)?,
                    _ => {
                        self.field.clear();
                        let _ = write!(self.field, "{}", v as u64);
                        self.writer.write_field(self.field.as_bytes())?;
                    }
                }
            }
        }
        Ok(())
    }
}

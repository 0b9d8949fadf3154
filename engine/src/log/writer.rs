//! Writing run logs: the pre-flight probe of the log's disk ([`check_log`]),
//! the CSV writer the logger thread drives ([`CsvLog`]), and the side logs
//! a prompt opens over part of a run ([`SideLog`]).
//!
//! Numbers are written in Rust's shortest round-trip form, so a reader gets
//! back exactly what the engine recorded.

use super::{header_with_link, TickRecord};
use crate::units::coords_from_si;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Bytes [`check_log`] writes to prove the log's disk can take a run's
/// start (about 40 ms of log).
const LOG_PROBE: usize = 64 * 1024;

/// Whether a log can be written at `path`, before anything is armed: its
/// folder is made if missing, the file is created and 64 KiB are written and synced (then truncated), so
/// a directory, an unwritable place or a full disk is refused with a
/// message that says what to do. The run itself still watches every write.
pub fn check_log(path: &Path) -> Result<(), String> {
    use std::io::Write;
    let hint = "choose another with --log";
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| {
            format!(
                "cannot create the log's folder {}: {e} ({hint})",
                dir.display()
            )
        })?;
    }
    let mut file = std::fs::File::create(path)
        .map_err(|e| format!("cannot create the log {}: {e} ({hint})", path.display()))?;
    let written = file
        .write_all(&[b'\n'; LOG_PROBE])
        .and_then(|_| file.sync_data())
        .and_then(|_| file.set_len(0));
    written.map_err(|e| {
        format!(
            "cannot write the log {}: {e} (is the disk full? free some space or {hint})",
            path.display()
        )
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

/// The side log the logger thread writes beside the run's log.
pub(crate) struct SideWriter {
    pub(crate) csv: CsvLog,
    pub(crate) log: SideLog,
}

/// The CSV writer of a run log: one row per [`TickRecord`], in the
/// columns of [`header_with_link`].
pub(crate) struct CsvLog {
    pub(crate) writer: csv::Writer<std::io::BufWriter<std::fs::File>>,
    field: String,
    float: ryu::Buffer,
}

impl CsvLog {
    pub(crate) fn open(path: &Path, r: &TickRecord) -> Result<CsvLog, String> {
        let file = std::fs::File::create(path)
            .map_err(|e| format!("cannot create the log {}: {e}", path.display()))?;
        let mut writer = csv::Writer::from_writer(std::io::BufWriter::with_capacity(1 << 20, file));
        writer
            .write_record(header_with_link(r.has_true, r.has_imu, r.has_link))
            .map_err(|e| e.to_string())?;
        Ok(CsvLog {
            writer,
            field: String::with_capacity(32),
            float: ryu::Buffer::new(),
        })
    }

    fn num(&mut self, v: f64) -> Result<(), String> {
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
        self.writer
            .write_field(text.as_bytes())
            .map_err(|e| e.to_string())
    }

    pub(crate) fn row(
        &mut self,
        r: &TickRecord,
        label: &str,
        fast: bool,
        has_link: bool,
    ) -> Result<(), String> {
        self.field.clear();
        let _ = write!(self.field, "{}", r.tick);
        let w = |e: csv::Error| e.to_string();
        self.writer.write_field(self.field.as_bytes()).map_err(w)?;
        self.num(r.t)?;
        self.writer.write_field(label.as_bytes()).map_err(w)?;
        for v in coords_from_si(r.target) {
            self.num(v)?;
        }
        for v in coords_from_si(r.setpoint) {
            self.num(v)?;
        }
        for group in [&r.q_ref, &r.q, &r.v, &r.current, &r.i_ff] {
            for v in group.iter() {
                self.num(*v)?;
            }
        }
        for v in coords_from_si(r.estimate) {
            self.num(v)?;
        }
        self.num(r.residual * 1e3)?;
        if r.has_true {
            for v in coords_from_si(r.true_pose) {
                self.num(v)?;
            }
        }
        if r.has_imu {
            for v in r.imu {
                self.num(v)?;
            }
        }
        if has_link {
            let l = &r.link;
            for v in [
                l.sent,
                l.received,
                l.commands_lost,
                l.sensors_lost,
                l.latency_ticks as u64,
            ] {
                self.field.clear();
                let _ = write!(self.field, "{v}");
                self.writer.write_field(self.field.as_bytes()).map_err(w)?;
            }
        }
        self.field.clear();
        let _ = write!(self.field, "{}", r.flags);
        self.writer.write_field(self.field.as_bytes()).map_err(w)?;
        // Timing is real only under the wall clock; virtual-clock logs stay reproducible.
        let (pe, ct) = if fast {
            (0.0, 0.0)
        } else {
            (r.period_error * 1e6, r.compute * 1e6)
        };
        self.num(pe)?;
        self.num(ct)?;
        self.writer.write_record(None::<&[u8]>).map_err(w)
    }
}

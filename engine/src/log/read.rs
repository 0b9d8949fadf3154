//! Reading a run log (the CSV of [`crate::log`]) into columnar arrays.
//!
//! Columns are found by header name ([`Layout::find`] over the column table,
//! [`super::columns`]); the optional groups (true pose, IMU, link) are read
//! when the header has them. Values keep the log's
//! units: poses relative to home in mm and degrees, joints in rad, currents
//! in A, timing in µs. An empty field reads as NaN (an estimate the engine
//! could not compute); the time column must be finite, increasing and evenly
//! spaced (one row per tick), and its spacing gives the sample rate.

use super::columns::{Group, Kind, Layout, Place, COLUMNS};
use super::TickFlags;
use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Why a run log could not be read: what went wrong, where, and what to do.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The log file could not be opened or read.
    #[error("cannot read the run log {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The content is not a valid run log.
    #[error("{source_name}: {message}")]
    Invalid {
        /// The log file (or "<input>").
        source_name: String,
        /// What is wrong, with the line or column.
        message: String,
    },
    /// The log is too short for what is asked of it.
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
}

pub use super::columns::RunLog;

/// The start of a run log: a header line within
/// [`crate::files::MAX_LOG_LINE`] bytes and no NUL byte in it.
fn check_first_line(head: &[u8], source: &str) -> Result<(), LogError> {
    let line = match head.iter().position(|&b| b == b'\n') {
        Some(end) => &head[..end],
        None if head.len() < crate::files::MAX_LOG_LINE => head,
        None => {
            return Err(LogError::Invalid {
                source_name: source.to_string(),
                message: format!(
                    "line 1 is longer than {} KiB: this is not a run log written by `mpscript run`",
                    crate::files::MAX_LOG_LINE >> 10
                ),
            })
        }
    };
    if line.contains(&0) {
        return Err(LogError::Invalid {
            source_name: source.to_string(),
            message: "line 1 holds NUL bytes: this is a binary file, not a run log".into(),
        });
    }
    Ok(())
}

impl RunLog {
    /// Read a run log file.
    ///
    /// The first line is read on its own first (at most
    /// [`crate::files::MAX_LOG_LINE`] bytes): a file that does not start
    /// with a run-log header — a device, a sparse or binary file — is
    /// refused before the rest is read. So is a log too large for the
    /// memory available ([`crate::files::log_fits`]).
    pub fn read(path: &Path) -> Result<RunLog, LogError> {
        let io = |e| LogError::Io {
            path: path.to_path_buf(),
            source: e,
        };
        let source = path.display().to_string();
        let mut head = Vec::new();
        std::fs::File::open(path)
            .map_err(io)?
            .take(crate::files::MAX_LOG_LINE as u64)
            .read_to_end(&mut head)
            .map_err(io)?;
        check_first_line(&head, &source)?;
        let len = std::fs::metadata(path).map_err(io)?.len();
        crate::files::log_fits(len, crate::files::available_memory()).map_err(|e| {
            LogError::Invalid {
                source_name: source.clone(),
                message: e.to_string(),
            }
        })?;
        let bytes = std::fs::read(path).map_err(io)?;
        Self::from_bytes(&bytes, &source)
    }

    /// Read a run log from any reader; `source` names it in messages.
    pub fn from_reader<R: Read>(mut reader: R, source: &str) -> Result<RunLog, LogError> {
        let mut bytes = Vec::new();
        reader
            .read_to_end(&mut bytes)
            .map_err(|e| LogError::Invalid {
                source_name: source.to_string(),
                message: format!("cannot read: {e}"),
            })?;
        Self::from_bytes(&bytes, source)
    }

    /// Parse a run log held in memory. A large log without quoted fields is
    /// parsed in two halves on two threads.
    pub fn from_bytes(bytes: &[u8], source: &str) -> Result<RunLog, LogError> {
        Self::from_bytes_with(COLUMNS, bytes, source)
    }

    /// [`RunLog::from_bytes`] with the columns of `table` (the log's own,
    /// [`COLUMNS`], or one being extended).
    pub fn from_bytes_with(
        table: &'static [Group],
        bytes: &[u8],
        source: &str,
    ) -> Result<RunLog, LogError> {
        let invalid = |message: String| LogError::Invalid {
            source_name: source.to_string(),
            message,
        };
        check_first_line(bytes, source)?;
        let header_end = bytes
            .iter()
            .position(|&b| b == b'\n')
            .unwrap_or(bytes.len());
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .from_reader(&bytes[..header_end]);
        let header = rdr
            .headers()
            .map_err(|e| invalid(format!("cannot read the header line: {e}")))?
            .clone();
        let names: Vec<&str> = header.iter().map(|s| s.trim()).collect();
        if names.len() <= 1 {
            return Err(invalid(
                "the first line is not a run-log header (expected `tick,t_s,label,…`): \
                 is this a run log written by `mpscript run`?"
                    .to_string(),
            ));
        }
        let cols = Layout::find(table, &names).map_err(|m| {
            invalid(format!(
                "{m}: this is not a run log of this version of mpscript"
            ))
        })?;
        let mut body = &bytes[(header_end + 1).min(bytes.len())..];
        // The writer ends every row with a line break: text after the last
        // one is a row cut short. The complete rows before it are the log.
        let mut cut_at_line = None;
        if !body.is_empty() && !body.ends_with(b"\n") {
            let keep = body.iter().rposition(|&b| b == b'\n').map_or(0, |k| k + 1);
            cut_at_line = Some(2 + body[..keep].iter().filter(|&&b| b == b'\n').count() as u64);
            body = &body[..keep];
        }
        let mut log = Self::parse_body(body, &cols, &names, source)?;
        log.cut_at_line = cut_at_line;
        Ok(log)
    }

    /// The data rows of a log (after its header line).
    fn parse_body(
        body: &[u8],
        cols: &Layout,
        names: &[&str],
        source: &str,
    ) -> Result<RunLog, LogError> {
        let invalid = |message: String| LogError::Invalid {
            source_name: source.to_string(),
            message,
        };

        // Split in two at a line break near the middle, unless quoting could
        // put a line break inside a field.
        let split = if body.len() > (1 << 18) && !body.contains(&b'"') {
            body[body.len() / 2..]
                .iter()
                .position(|&b| b == b'\n')
                .map(|k| body.len() / 2 + k + 1)
        } else {
            None
        };
        match split {
            None => parse_rows(body, cols, names, 2, source),
            Some(at) => {
                let (a, b) = body.split_at(at);
                let first_line_b = 2 + a.iter().filter(|&&c| c == b'\n').count() as u64;
                let (ra, rb) = std::thread::scope(|sc| {
                    let hb = sc.spawn(|| parse_rows(b, cols, names, first_line_b, source));
                    let ra = parse_rows(a, cols, names, 2, source);
                    (ra, hb.join())
                });
                let mut log = ra?;
                let tail = match rb {
                    Ok(r) => r?,
                    Err(_) => return Err(invalid("the parser thread panicked".to_string())),
                };
                log.append(tail);
                Ok(log)
            }
        }
    }

    /// Append the rows of `other` (same column groups), remapping its labels.
    fn append(&mut self, mut other: RunLog) {
        let remap: Vec<u32> = other
            .label_names
            .iter()
            .enumerate()
            .map(|(k, name)| {
                if k == 0 {
                    return 0;
                }
                match self.label_names.iter().position(|n| n == name) {
                    Some(id) => id as u32,
                    None => {
                        self.label_names.push(name.clone());
                        (self.label_names.len() - 1) as u32
                    }
                }
            })
            .collect();
        self.tick.append(&mut other.tick);
        self.label
            .extend(other.label.iter().map(|&l| remap[l as usize]));
        self.flags.append(&mut other.flags);
        self.markers.append(&mut other.markers);
        for g in self.table {
            if let Place::Field { get_mut, .. } = g.place {
                let (d, s) = (
                    get_mut(self).columns_mut(),
                    get_mut(&mut other).columns_mut(),
                );
                if let (Some(d), Some(s)) = (d, s) {
                    for (d, s) in d.iter_mut().zip(s) {
                        d.append(s);
                    }
                }
            }
        }
        for ((_, d), (_, s)) in self.kept.iter_mut().zip(&mut other.kept) {
            d.append(s);
        }
    }

    /// Where a log cut short ends, as a clause (`the log ends at t = 1.351 s
    /// in the middle of a row (cut short)`); `None` for a complete log.
    pub fn cut_short(&self) -> Option<String> {
        self.cut_at_line?;
        Some(match self.t.last() {
            Some(t) => format!("the log ends at t = {t:.3} s in the middle of a row (cut short)"),
            None => "the log ends in the middle of its first row (cut short)".to_string(),
        })
    }

    /// What a report says of a log cut short: [`RunLog::cut_short`] and
    /// that the report covers the rows up to there.
    pub fn cut_note(&self) -> Option<String> {
        self.cut_short()
            .map(|c| format!("{c}; reported up to there"))
    }

    /// The sample period (s), from the time column: the mean step, after
    /// checking that every step is within 1 % of it.
    pub fn sample_period(&self) -> Result<f64, LogError> {
        let n = self.len();
        if n < 2 {
            return Err(LogError::TooShort {
                source_name: self.source.clone(),
                rows: n,
                seconds: 0.0,
                need: 2,
                why: "the sample rate comes from the time column".to_string(),
                hint: String::new(),
            });
        }
        let dt = (self.t[n - 1] - self.t[0]) / (n - 1) as f64;
        if dt.is_nan() || dt <= 0.0 {
            return Err(LogError::Invalid {
                source_name: self.source.clone(),
                message: "the time column `t_s` does not increase".to_string(),
            });
        }
        for i in 1..n {
            let step = self.t[i] - self.t[i - 1];
            if (step - dt).abs() > 0.01 * dt {
                return Err(LogError::Invalid {
                    source_name: self.source.clone(),
                    message: format!(
                        "data row {} (t = {:.6} s): the time step is {:.6} ms but the log's \
                         mean step is {:.6} ms; the report needs one row per tick, evenly \
                         spaced (was the log cut or merged?)",
                        i + 1,
                        self.t[i],
                        step * 1e3,
                        dt * 1e3
                    ),
                });
            }
        }
        Ok(dt)
    }
}

/// Empty column arrays for about `capacity` rows of a log laid out as `cols`.
fn empty_log(source: &str, cols: &Layout, capacity: usize) -> RunLog {
    let mut log = RunLog {
        source: source.to_string(),
        tick: Vec::with_capacity(capacity),
        t: Vec::new(),
        label: Vec::with_capacity(capacity),
        label_names: vec![String::new()],
        target: Default::default(),
        setpoint: Default::default(),
        q_ref: Default::default(),
        q: Default::default(),
        v: Default::default(),
        current: Default::default(),
        i_ff: None,
        estimate: Default::default(),
        residual_mm: Vec::new(),
        true_pose: None,
        imu: None,
        link: None,
        flags: Vec::with_capacity(capacity),
        period_error_us: Vec::new(),
        compute_us: Vec::new(),
        markers: Vec::new(),
        cut_at_line: None,
        kept: Vec::new(),
        table: cols.table,
    };
    for (g, c) in cols.table.iter().zip(&cols.groups) {
        match g.place {
            Place::Field { get_mut, .. } => get_mut(&mut log).open(c.is_some(), 0),
            Place::Kept if c.is_some() => log
                .kept
                .extend((0..g.names.len()).map(|k| (g.names.name(k), Vec::new()))),
            _ => {}
        }
    }
    log
}

/// What the reader does with a column.
#[derive(Clone, Copy, PartialEq)]
enum Slot {
    Skip,
    Tick,
    Label,
    Flags,
    Marker,
    /// A number, into numeric column `k` (the table's order).
    Number(usize),
}

/// The slot of each column of a header laid out as `cols`, the number of
/// numeric columns, and which of them is the time.
fn slots(cols: &Layout) -> (Vec<Slot>, usize, Option<usize>) {
    let mut slots = vec![Slot::Skip; cols.width];
    let mut k = 0;
    let mut time = None;
    for (g, c) in cols.table.iter().zip(&cols.groups) {
        let Some(c) = c else { continue };
        for (n, &i) in c.iter().enumerate() {
            slots[i] = match g.kind {
                Kind::Tick => Slot::Tick,
                Kind::Label => Slot::Label,
                Kind::Flags => Slot::Flags,
                Kind::Marker => Slot::Marker,
                Kind::Number | Kind::Count | Kind::Sample | Kind::SampleBits => {
                    if g.names.name(n) == "t_s" {
                        time = Some(k);
                    }
                    k += 1;
                    Slot::Number(k - 1)
                }
            };
        }
    }
    (slots, k, time)
}

/// The numeric columns read, into their places in `log` (the table's order).
fn distribute(log: &mut RunLog, cols: &Layout, data: Vec<Vec<f64>>) {
    let mut it = data.into_iter();
    for (g, c) in cols.table.iter().zip(&cols.groups) {
        if c.is_none() || !g.kind.numeric() {
            continue;
        }
        match g.place {
            Place::Field { get_mut, .. } => {
                if let Some(dst) = get_mut(log).columns_mut() {
                    for d in dst.iter_mut() {
                        *d = it.next().unwrap_or_default();
                    }
                }
            }
            Place::Kept => {
                for k in 0..g.names.len() {
                    let name = g.names.name(k);
                    let col = it.next().unwrap_or_default();
                    if let Some((_, d)) = log.kept.iter_mut().find(|(n, _)| *n == name) {
                        *d = col;
                    }
                }
            }
            Place::Own => {}
        }
    }
}

/// The field count of the row starting at `start` (quoted fields as the
/// CSV format has them), for the message about a damaged row.
fn fields_in_row(b: &[u8], start: usize) -> usize {
    let (mut n, mut quoted) = (1, false);
    for &c in &b[start..] {
        match c {
            b'"' => quoted = !quoted,
            b',' if !quoted => n += 1,
            b'\n' | b'\r' if !quoted => break,
            _ => {}
        }
    }
    n
}

/// Parse the data rows in `chunk`, whose first line is line `first_line`
/// of the file, in one pass over its bytes: each field is parsed where it
/// is found, only the columns the table reads, nothing allocated per row
/// but a new label's name. Quoted fields (a label with a comma, a quote or
/// a line break) are read as the CSV format has them; a blank line is
/// skipped; `\n`, `\r\n` and `\r` end a row. An error names the line and
/// the column.
fn parse_rows(
    chunk: &[u8],
    cols: &Layout,
    names: &[&str],
    first_line: u64,
    source: &str,
) -> Result<RunLog, LogError> {
    let invalid = |message: String| LogError::Invalid {
        source_name: source.to_string(),
        message,
    };
    let b = chunk;
    let width = cols.width;
    // rows are about 1 kB: a capacity hint that avoids most regrowth
    let capacity = b.len() / 700 + 1;
    let (slots, numeric, time) = slots(cols);
    let mut data: Vec<Vec<f64>> = (0..numeric).map(|_| Vec::with_capacity(capacity)).collect();
    let mut log = empty_log(source, cols, capacity);
    let mut label_ids: HashMap<Vec<u8>, u32> = HashMap::new();
    let mut last_label: (Vec<u8>, u32) = (Vec::new(), 0);
    let mut quoted_field: Vec<u8> = Vec::new();
    // The markers, by row, until the rows' times are known.
    let mut markers: Vec<(usize, String)> = Vec::new();
    let mut rows = 0usize;
    let (mut pos, mut line) = (0, first_line);
    while pos < b.len() {
        // a blank line
        match b[pos] {
            b'\n' => {
                pos += 1;
                line += 1;
                continue;
            }
            b'\r' => {
                pos += 1 + (b.get(pos + 1) == Some(&b'\n')) as usize;
                line += 1;
                continue;
            }
            _ => {}
        }
        let (row, row_line) = (pos, line);
        rows += 1;
        let short = |line: u64| {
            invalid(format!(
                "line {line} has {} fields but the header has {width}: the log is damaged there, \
                 before its end (a log cut short at its end is read up to its last \
                 complete row); `head -n {}` keeps the rows before it",
                fields_in_row(b, row),
                line - 1
            ))
        };
        for (k, slot) in slots.iter().enumerate() {
            let start = pos;
            let quoted = b[start..].first() == Some(&b'"');
            if quoted {
                quoted_field.clear();
                pos += 1;
                while pos < b.len() {
                    match b[pos] {
                        b'"' if b.get(pos + 1) == Some(&b'"') => {
                            quoted_field.push(b'"');
                            pos += 2;
                        }
                        b'"' => {
                            pos += 1;
                            break;
                        }
                        c => {
                            line += (c == b'\n') as u64;
                            quoted_field.push(c);
                            pos += 1;
                        }
                    }
                }
                let end = field_end(b, pos);
                quoted_field.extend_from_slice(&b[pos..end]);
                pos = end;
            }
            let not_a = |what: &str, field: &[u8]| {
                invalid(format!(
                    "line {row_line}, column `{}`: `{}` is not {what}",
                    names[k],
                    String::from_utf8_lossy(field).trim()
                ))
            };
            match *slot {
                Slot::Number(c) => {
                    let v = if quoted {
                        std::str::from_utf8(&quoted_field)
                            .ok()
                            .and_then(field_number)
                            .ok_or_else(|| not_a("a number", &quoted_field))?
                    } else {
                        match scan_number(b, start) {
                            Some((v, end)) => {
                                pos = end;
                                v
                            }
                            None => return Err(not_a("a number", &b[start..field_end(b, start)])),
                        }
                    };
                    if Some(c) == time && !v.is_finite() {
                        return Err(invalid(format!(
                            "line {row_line}: the time `t_s` is missing"
                        )));
                    }
                    data[c].push(v);
                }
                Slot::Skip => {
                    if !quoted {
                        pos = field_end(b, start);
                    }
                }
                other => {
                    if !quoted {
                        pos = field_end(b, start);
                    }
                    let f: &[u8] = if quoted {
                        &quoted_field
                    } else {
                        &b[start..pos]
                    };
                    match other {
                        Slot::Tick => log.tick.push(
                            field_integer(f).ok_or_else(|| not_a("a non-negative integer", f))?,
                        ),
                        Slot::Marker => {
                            if !f.is_empty() {
                                markers.push((rows - 1, String::from_utf8_lossy(f).into_owned()));
                            }
                        }
                        Slot::Flags => log.flags.push(TickFlags::from_bits(
                            field_integer(f).ok_or_else(|| not_a("a non-negative integer", f))?
                                as u32,
                        )),
                        _ => {
                            let id = if f.is_empty() {
                                0
                            } else if f == last_label.0.as_slice() {
                                last_label.1
                            } else {
                                let id = match label_ids.get(f) {
                                    Some(&id) => id,
                                    None => {
                                        let id = log.label_names.len() as u32;
                                        log.label_names
                                            .push(String::from_utf8_lossy(f).into_owned());
                                        label_ids.insert(f.to_vec(), id);
                                        id
                                    }
                                };
                                last_label = (f.to_vec(), id);
                                id
                            };
                            log.label.push(id);
                        }
                    }
                }
            }
            // The field's end: a comma between fields, the line's end after the last.
            let next = b.get(pos).copied();
            if k + 1 < width {
                if next != Some(b',') {
                    return Err(short(row_line));
                }
                pos += 1;
            } else {
                match next {
                    None => {}
                    Some(b'\n') => pos += 1,
                    Some(b'\r') => pos += 1 + (b.get(pos + 1) == Some(&b'\n')) as usize,
                    _ => return Err(short(row_line)),
                }
                line += 1;
            }
        }
    }
    distribute(&mut log, cols, data);
    log.markers = markers
        .into_iter()
        .filter_map(|(row, text)| Some((*log.t.get(row)?, text)))
        .collect();
    Ok(log)
}

/// Powers of ten exact in an `f64`.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// A log field as a number, as the CSV reader takes it: `str::parse` of the
/// trimmed field, an empty field NaN; `None` if it is not a number.
fn field_number(s: &str) -> Option<f64> {
    match s.parse::<f64>() {
        Ok(v) => Some(v),
        Err(_) => {
            let t = s.trim();
            if t.is_empty() {
                Some(f64::NAN)
            } else {
                t.parse::<f64>().ok()
            }
        }
    }
}

/// The number field starting at byte `start` of `text`, and where it ends
/// (the `,`, `\n` or `\r` after it, or the end), in one pass over its bytes.
///
/// A plain decimal whose digits make an integer below 2⁵³ with at most 22
/// of them after the point (`-12.375`, `0`, most 16-digit fields) is that
/// integer over a power of ten: both exact in an `f64`, so the one
/// division rounds correctly, the same `f64` as `str::parse` gives
/// (Clinger's fast path). Anything else (larger mantissas, an exponent,
/// `NaN`, spaces) goes to [`field_number`].
fn scan_number(b: &[u8], start: usize) -> Option<(f64, usize)> {
    let mut i = start;
    let neg = b.get(i) == Some(&b'-');
    if neg {
        i += 1;
    }
    let (mut m, mut n, mut frac, mut dot, mut plain) = (0u64, 0usize, 0usize, false, true);
    while i < b.len() {
        let c = b[i];
        match c {
            b'0'..=b'9' => {
                if n < 19 {
                    m = m * 10 + (c - b'0') as u64;
                }
                n += 1;
                frac += dot as usize;
            }
            b'.' => {
                plain &= !dot;
                dot = true;
            }
            b',' | b'\n' | b'\r' => break,
            _ => plain = false,
        }
        i += 1;
    }
    if plain && n > 0 && n <= 19 && m < 1 << 53 && frac < POW10.len() {
        let v = m as f64 / POW10[frac];
        return Some((if neg { -v } else { v }, i));
    }
    Some((field_number(std::str::from_utf8(&b[start..i]).ok()?)?, i))
}

/// Where the field starting at `start` ends: the next `,`, `\n` or `\r`.
fn field_end(b: &[u8], start: usize) -> usize {
    let mut i = start;
    while i < b.len() && !matches!(b[i], b',' | b'\n' | b'\r') {
        i += 1;
    }
    i
}

/// A log field as a non-negative integer (trimmed), `None` if it is not one.
fn field_integer(b: &[u8]) -> Option<u64> {
    if !b.is_empty() && b.len() <= 19 && b.iter().all(u8::is_ascii_digit) {
        return Some(b.iter().fold(0u64, |m, c| m * 10 + (c - b'0') as u64));
    }
    std::str::from_utf8(b).ok()?.trim().parse::<u64>().ok()
}

#[cfg(test)]
// The synthetic writer is the report's.
#[cfg(feature = "report")]
mod tests {
    use super::*;
    use crate::log::columns::{IMU_AXES, POSE_AXES};
    use crate::report::synth::SyntheticLog;
    use crate::robot::JOINT_NAMES;

    #[test]
    fn reads_what_the_synthetic_writer_wrote() {
        for (has_true, has_imu) in [(false, false), (true, false), (true, true)] {
            let mut s = SyntheticLog::still(50, 0.001);
            s.has_true = has_true;
            s.has_imu = has_imu;
            s.labels[10..20]
                .iter_mut()
                .for_each(|l| *l = "x sine".to_string());
            s.target[0] = (0..50).map(|i| i as f64 * 0.5).collect();
            let csv = s.to_csv();
            let log = RunLog::from_reader(csv.as_bytes(), "mem").unwrap();
            assert_eq!(log.len(), 50);
            assert_eq!(log.true_pose.is_some(), has_true);
            assert_eq!(log.imu.is_some(), has_imu);
            assert_eq!(log.target[0][7], 3.5);
            assert_eq!(log.label_names, vec!["".to_string(), "x sine".to_string()]);
            assert_eq!(log.label[9], 0);
            assert_eq!(log.label[10], 1);
            assert!((log.sample_period().unwrap() - 0.001).abs() < 1e-15);
        }
    }

    #[test]
    fn every_header_name_finds_its_own_column() {
        let mut s = SyntheticLog::still(20, 0.001);
        s.has_true = true;
        s.has_imu = true;
        // A distinct value in every column: column k holds k + row / 100.
        let header = crate::log::header(true, true);
        let value = |name: &str, row: usize| {
            header.iter().position(|h| h == name).unwrap() as f64 + row as f64 / 100.0
        };
        let fill = |v: &mut Vec<f64>, name: String| {
            *v = (0..20).map(|r| value(&name, r)).collect();
        };
        for (a, axis) in POSE_AXES.iter().enumerate() {
            fill(&mut s.target[a], format!("target_{axis}"));
            fill(&mut s.setpoint[a], format!("setpoint_{axis}"));
            fill(&mut s.estimate[a], format!("est_{axis}"));
            fill(&mut s.true_pose[a], format!("true_{axis}"));
            fill(&mut s.imu[a], IMU_AXES[a].to_string());
        }
        for (j, n) in JOINT_NAMES.iter().enumerate() {
            fill(&mut s.q_ref[j], format!("qref_{n}_rad"));
            fill(&mut s.q[j], format!("q_{n}_rad"));
            fill(&mut s.v[j], format!("v_{n}_rad_s"));
            fill(&mut s.current[j], format!("i_{n}_A"));
            fill(&mut s.i_ff[j], format!("iff_{n}_A"));
        }
        fill(&mut s.residual_mm, "fit_residual_mm".into());
        fill(&mut s.period_error_us, "period_error_us".into());
        fill(&mut s.compute_us, "compute_us".into());
        let log = RunLog::from_reader(s.to_csv().as_bytes(), "mem").unwrap();
        for name in &header {
            match name.as_str() {
                "label" => assert!(log.column(name).is_none()),
                "tick" => assert_eq!(log.column(name).unwrap()[7], 7.0),
                "t_s" => assert_eq!(log.column(name).unwrap()[7], s.t[7]),
                "flags" => assert_eq!(log.column(name).unwrap()[7], 0.0),
                _ => {
                    let c = log
                        .column(name)
                        .unwrap_or_else(|| panic!("no column {name}"));
                    assert_eq!(c[7], value(name, 7), "{name}");
                }
            }
        }
        assert!(log.column("q_XX_KFE_rad").is_none());
        assert!(log.column("target_x").is_none());
    }

    /// Every column of two logs, bit for bit (NaN equal to NaN).
    fn same_columns(a: &RunLog, b: &RunLog) {
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let groups = |l: &RunLog| -> Vec<Vec<f64>> {
            let mut g: Vec<Vec<f64>> = vec![l.t.clone(), l.residual_mm.clone()];
            for set in [
                &l.target[..],
                &l.setpoint,
                &l.estimate,
                &l.q_ref,
                &l.q,
                &l.v,
                &l.current,
            ] {
                g.extend(set.iter().cloned());
            }
            for set in [&l.i_ff, &None, &None].into_iter().flatten() {
                g.extend(set.iter().cloned());
            }
            for set in [&l.true_pose, &l.imu].into_iter().flatten() {
                g.extend(set.iter().cloned());
            }
            g.push(l.period_error_us.clone());
            g.push(l.compute_us.clone());
            g
        };
        let (ga, gb) = (groups(a), groups(b));
        assert_eq!(ga.len(), gb.len());
        for (k, (x, y)) in ga.iter().zip(&gb).enumerate() {
            assert_eq!(bits(x), bits(y), "column group {k}");
        }
        assert_eq!(a.tick, b.tick);
        assert_eq!(a.label, b.label);
        assert_eq!(a.label_names, b.label_names);
        assert_eq!(a.flags, b.flags);
    }

    #[test]
    fn a_field_scanned_is_the_number_str_parse_gives() {
        let fields = [
            "0",
            "-0",
            "12.375",
            "-0.5",
            "9007199254740991",
            "9007199254740992.5",
            "0.9007199254740991",
            "0.9007199254740993",
            "0.0000000000000000000001",
            "0.00000000000000000000001",
            "1234567890123456789",
            "12345678901234567890.5",
            "-3.141592653589793",
            "2.718281828459045",
            "1e5",
            "-2.5E-3",
            "NaN",
            "inf",
            " 7.25",
            "5.",
            ".5",
            "0.1",
            "0.30000000000000004",
        ];
        for f in fields {
            let text = format!("{f},");
            let (v, end) = scan_number(text.as_bytes(), 0).unwrap();
            let want: f64 = f.trim().parse().unwrap();
            assert_eq!(end, f.len(), "{f}");
            assert!(
                v.to_bits() == want.to_bits() || (v.is_nan() && want.is_nan()),
                "{f}: {v} vs {want}"
            );
        }
        assert!(scan_number(b"", 0).unwrap().0.is_nan());
        assert!(scan_number(b"1.2.3", 0).is_none());
        assert!(scan_number(b"-", 0).is_none());
    }

    #[test]
    fn the_reader_reads_what_the_csv_crate_reads() {
        let n = 400;
        let mut s = SyntheticLog::still(n, 0.001);
        s.has_true = true;
        s.has_imu = true;
        for i in 0..n {
            let x = i as f64;
            s.labels[i] = ["", "x sine", "y-sine #2", "ü"][(i / 50) % 4].to_string();
            // short decimals, 16–17 digits, exponents, negative zero, tiny and huge
            s.target[0][i] = (x * 0.37).sin() * 20.0;
            s.target[1][i] = -x * 0.125;
            s.target[2][i] = if i % 7 == 0 { -0.0 } else { 1e-300 * x };
            s.target[3][i] = 1.0 / (x + 3.0);
            s.estimate[4][i] = if i % 11 == 0 {
                f64::NAN
            } else {
                1e22 * x + 0.5
            };
            s.q[5][i] = 123456789012345.6 + x;
            s.q[6][i] = 0.1 * x;
            s.current[7][i] = f64::MAX / (x + 1.0);
            s.true_pose[2][i] = 5e-324 * (i % 3) as f64;
            s.imu[1][i] = -9.80665 + 1e-9 * x;
            s.flags[i] = TickFlags::from_bits((i % 5) as u32 * 1024);
        }
        let csv = s.to_csv();
        let log = RunLog::from_reader(csv.as_bytes(), "mem").unwrap();
        agrees_with_the_csv_crate(&log, &csv);
        assert!(log.estimate[4][0].is_nan() && log.target[2][0].is_sign_negative());
        // CRLF line ends and blank lines read the same.
        let crlf = csv.replace('\n', "\r\n").replacen("\r\n", "\r\n\r\n", 3);
        let d = RunLog::from_reader(crlf.as_bytes(), "mem").unwrap();
        same_columns(&d, &log);
        // A quoted label (a comma, a doubled quote, a line break in it).
        let quoted = csv.replacen(",x sine,", ",\"x, sine\",", 1).replacen(
            ",y-sine #2,",
            ",\"y \"\"2\"\"\nsine\",",
            1,
        );
        let q = RunLog::from_reader(quoted.as_bytes(), "mem").unwrap();
        agrees_with_the_csv_crate(&q, &quoted);
        assert!(q.label_names.iter().any(|l| l == "x, sine"));
        assert!(q.label_names.iter().any(|l| l == "y \"2\"\nsine"));
        assert_eq!(q.len(), n);
        let bad = csv.replacen(",x sine,", ",x sine,1.2.3", 1);
        let e = RunLog::from_reader(bad.as_bytes(), "mem").unwrap_err();
        assert!(
            e.to_string()
                .contains("line 52, column `target_x_mm`: `1.2.3"),
            "{e}"
        );
    }

    /// Every column of `log` is what the `csv` crate reads from `text`.
    fn agrees_with_the_csv_crate(log: &RunLog, text: &str) {
        let mut rdr = csv::Reader::from_reader(text.as_bytes());
        let names: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
        let columns: Vec<Option<Vec<f64>>> = names.iter().map(|n| log.column(n)).collect();
        let mut rows = 0;
        for (i, rec) in rdr.records().enumerate() {
            let rec = rec.unwrap();
            for (k, name) in names.iter().enumerate() {
                let field = rec.get(k).unwrap().trim();
                if name == "label" {
                    assert_eq!(log.label_names[log.label[i] as usize], field, "row {i}");
                    continue;
                }
                let want = if field.is_empty() {
                    f64::NAN
                } else {
                    field.parse::<f64>().unwrap()
                };
                let got = columns[k].as_ref().unwrap_or_else(|| panic!("{name}"))[i];
                assert!(
                    got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                    "row {i}, {name}: {got} vs {want}"
                );
            }
            rows += 1;
        }
        assert_eq!(rows, log.len());
    }

    #[test]
    fn bad_logs_get_clear_errors() {
        let e = RunLog::from_reader("a,b\n1,2\n".as_bytes(), "x.csv").unwrap_err();
        assert!(e.to_string().contains("no column `tick`"), "{e}");
        let mut csv = SyntheticLog::still(5, 0.001).to_csv();
        csv = csv.replacen("\n0,0,", "\n0,zero,", 1);
        let e = RunLog::from_reader(csv.as_bytes(), "x.csv").unwrap_err();
        assert!(
            e.to_string()
                .contains("line 2, column `t_s`: `zero` is not a number"),
            "{e}"
        );
        let mut s = SyntheticLog::still(10, 0.001);
        s.t[5] += 0.0005;
        let log = RunLog::from_reader(s.to_csv().as_bytes(), "x.csv").unwrap();
        let e = log.sample_period().unwrap_err();
        assert!(e.to_string().contains("one row per tick"), "{e}");
    }

    #[test]
    fn two_halves_parse_as_one() {
        let n = 3000;
        let mut s = SyntheticLog::still(n, 0.001);
        for i in 0..n {
            s.labels[i] = ["", "a", "b", "c"][(i / 400) % 4].to_string();
            s.target[1][i] = i as f64 * 0.25;
            s.q[7][i] = -(i as f64);
        }
        // only "c" first appears in the second half? make "late" appear there only
        for l in &mut s.labels[2900..] {
            *l = "late".to_string();
        }
        let csv = s.to_csv();
        assert!(csv.len() > 1 << 18, "the test needs a log that is split");
        let log = RunLog::from_reader(csv.as_bytes(), "mem").unwrap();
        assert_eq!(log.len(), n);
        for i in 0..n {
            assert_eq!(log.tick[i], i as u64);
            assert_eq!(log.target[1][i], i as f64 * 0.25);
            assert_eq!(log.q[7][i], -(i as f64));
            assert_eq!(log.label_names[log.label[i] as usize], s.labels[i]);
        }
        // an error in the second half names its true line
        let mut lines: Vec<String> = csv.lines().map(|l| l.to_string()).collect();
        lines[2501] = lines[2501].replacen(",0,", ",oops,", 1);
        let bad = lines.join("\n");
        let e = RunLog::from_reader(bad.as_bytes(), "mem").unwrap_err();
        assert!(e.to_string().contains("line 2502"), "{e}");
        // a truncated last line: the complete rows are the log
        let cut = &csv[..csv.len() - 40];
        let log = RunLog::from_reader(cut.as_bytes(), "mem").unwrap();
        assert_eq!(log.len(), n - 1);
        assert_eq!(log.cut_at_line, Some(n as u64 + 1));
        assert!(log.cut_note().unwrap().contains("reported up to there"));
    }

    #[test]
    fn a_log_cut_mid_row_is_read_up_to_its_last_complete_row() {
        let s = SyntheticLog::still(1400, 0.001);
        let csv = s.to_csv();
        assert!(csv.ends_with('\n'));
        let complete = RunLog::from_reader(csv.as_bytes(), "whole.csv").unwrap();
        assert_eq!((complete.cut_at_line, complete.cut_note()), (None, None));
        // Cut in the middle of row 1352 (line 1353: the header is line 1).
        let start = csv.match_indices('\n').nth(1351).unwrap().0 + 1;
        let row_len = csv[start..].find('\n').unwrap();
        for keep in [1, row_len / 2, row_len - 1] {
            let cut = &csv[..start + keep];
            let log = RunLog::from_reader(cut.as_bytes(), "cut.csv").unwrap();
            assert_eq!(log.len(), 1351, "cut {keep} bytes into the row");
            assert_eq!(log.cut_at_line, Some(1353));
            assert_eq!(
                log.cut_note().unwrap(),
                "the log ends at t = 1.350 s in the middle of a row (cut short); reported up to there"
            );
            assert_eq!(log.t, complete.t[..1351]);
        }
        // Cut right after a line break: a complete log, shorter.
        let log = RunLog::from_reader(&csv.as_bytes()[..start], "cut.csv").unwrap();
        assert_eq!((log.len(), log.cut_at_line), (1351, None));
        // Cut inside the first row: no complete row, said so.
        let first = csv.find('\n').unwrap() + 30;
        let log = RunLog::from_reader(&csv.as_bytes()[..first], "cut.csv").unwrap();
        assert!(log.is_empty());
        assert!(log.cut_note().unwrap().contains("first row"));
    }

    #[test]
    fn a_short_row_in_the_middle_is_still_refused_with_its_line() {
        let csv = SyntheticLog::still(50, 0.001).to_csv();
        let mut lines: Vec<&str> = csv.lines().collect();
        let short = &lines[20][..lines[20].len() / 3];
        lines[20] = short;
        let bad = lines.join("\n") + "\n";
        let e = RunLog::from_reader(bad.as_bytes(), "mid.csv").unwrap_err();
        assert!(
            e.to_string().contains("mid.csv: line 21 has") && e.to_string().contains("head -n 20"),
            "{e}"
        );
        // also when the file itself ends mid-row
        let bad = lines.join("\n");
        let e = RunLog::from_reader(&bad.as_bytes()[..bad.len() - 5], "mid.csv").unwrap_err();
        assert!(e.to_string().contains("line 21 has"), "{e}");
    }

    #[test]
    fn a_sparse_or_binary_file_is_refused_after_reading_its_first_line() {
        let dir = tempfile::tempdir().unwrap();
        let sparse = dir.path().join("sparse.csv");
        // 2 GiB of zeros that take no disk: reading it whole would take 2 GiB.
        std::fs::File::create(&sparse)
            .unwrap()
            .set_len(2 << 30)
            .unwrap();
        let e = RunLog::read(&sparse).unwrap_err().to_string();
        assert!(e.contains("line 1 is longer than 64 KiB"), "{e}");
        let binary = dir.path().join("binary.csv");
        std::fs::write(&binary, b"tick,t_s\0\0\n1,2\n").unwrap();
        let e = RunLog::read(&binary).unwrap_err().to_string();
        assert!(e.contains("NUL"), "{e}");
        // A genuine header, then more than the memory could hold (sparse:
        // no disk taken): refused from its size, nothing more read.
        let Some(available) = crate::files::available_memory() else {
            panic!("/proc/meminfo has no MemAvailable");
        };
        let huge = dir.path().join("huge.csv");
        let csv = SyntheticLog::still(3, 0.001).to_csv();
        let header = &csv[..=csv.find('\n').unwrap()];
        let mut f = std::fs::File::create(&huge).unwrap();
        std::io::Write::write_all(&mut f, header.as_bytes()).unwrap();
        f.set_len(available / 2 + (1 << 30)).unwrap();
        // (Read whole, it would be refused at line 2, for its NUL bytes.)
        let e = RunLog::read(&huge).unwrap_err().to_string();
        assert!(e.contains("GB of memory") && e.contains("huge.csv"), "{e}");
    }
}

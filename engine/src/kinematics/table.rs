//! CSV tables of poses and joint angles: what `mpscript ik` and
//! `mpscript fk` read and write.
//!
//! Tables have a header naming the columns; an optional time column (`t`,
//! or `t_s` as `check --dump` and the run log write it) passes through to
//! the output as the first column, under its own name.
//! - `PoseFormat::RelativeMmDeg`: `x_mm,y_mm,z_mm,roll_deg,pitch_deg,yaw_deg`,
//!   relative to home;
//! - `PoseFormat::AbsoluteSi`: the paper's `tx,ty,tz,rx,ry,rz` (m, rad, absolute).
//!
//! Joint tables have the robot's joint names (`FL_HAA,…,HR_KFE`, rad, the
//! robot's convention) and a `status` column: `ok` or why the pose is
//! unreachable (its joint fields then empty). [`fk_table`] also reads a run
//! log as it is: its measured joints `q_FL_HAA_rad,…` and its `t_s`. Pose tables written by
//! [`fk_table`] add `residual_mm` (the rigid fit's RMS residual) and `status`.
//!
//! A malformed line (wrong field count, a field that is no finite number) is
//! reported through the caller's callback with its line number and skipped;
//! processing continues. Off the real-time path.
//!
//! ```
//! use engine::kinematics::table::{fk_table, ik_table, FkMethod, PoseFormat};
//! use engine::robot::RobotModel;
//! let model = RobotModel::default_model();
//! let poses = "t,x_mm,y_mm,z_mm,roll_deg,pitch_deg,yaw_deg\n0.5,10,0,0,0,0,5\n";
//! let mut joints = Vec::new();
//! ik_table(&model, PoseFormat::RelativeMmDeg, poses.as_bytes(), &mut joints, |_| {}).unwrap();
//! let mut back = Vec::new();
//! fk_table(&model, PoseFormat::RelativeMmDeg, FkMethod::Fit, &joints[..], &mut back, |_| {}).unwrap();
//! let text = String::from_utf8(back).unwrap();
//! assert!(text.lines().nth(1).unwrap().starts_with("0.5,10.000000000,"));
//! ```

use super::forward::{forward, forward_paper};
use super::inverse::inverse;
use crate::pose::Pose;
use crate::robot::{Joints, RobotModel, JOINT_NAMES, NJ};
use crate::units::{coords_from_si, coords_to_si, m_to_mm};
use std::io;

/// Columns of a pose table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoseFormat {
    /// `x_mm,y_mm,z_mm,roll_deg,pitch_deg,yaw_deg`, relative to home.
    RelativeMmDeg,
    /// `tx,ty,tz,rx,ry,rz`: absolute, m and rad (the paper's format).
    AbsoluteSi,
}

impl PoseFormat {
    /// The six column names.
    pub fn columns(self) -> [&'static str; 6] {
        match self {
            PoseFormat::RelativeMmDeg => {
                ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg", "yaw_deg"]
            }
            PoseFormat::AbsoluteSi => ["tx", "ty", "tz", "rx", "ry", "rz"],
        }
    }

    fn to_pose(self, model: &RobotModel, c: [f64; 6]) -> Pose {
        match self {
            PoseFormat::RelativeMmDeg => Pose::from_relative(&model.home, coords_to_si(c)),
            PoseFormat::AbsoluteSi => Pose::from_coords(c),
        }
    }

    fn coords_of(self, model: &RobotModel, p: &Pose) -> [f64; 6] {
        match self {
            PoseFormat::RelativeMmDeg => coords_from_si(p.relative(&model.home)),
            PoseFormat::AbsoluteSi => p.coords(),
        }
    }

    fn format(self, c: &[f64; 6]) -> [String; 6] {
        match self {
            PoseFormat::RelativeMmDeg => c.map(|v| fixed(v, 9)),
            PoseFormat::AbsoluteSi => c.map(|v| fixed(v, 12)),
        }
    }
}

/// `v` with `decimals` decimals, without a sign on a value that rounds to zero.
fn fixed(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.bytes().all(|b| b == b'0' || b == b'.') => rest.to_string(),
        _ => s,
    }
}

/// Which forward kinematics `fk` uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FkMethod {
    /// Least-squares rigid fit of the four ball points.
    Fit,
    /// The paper's diagonal method (the residual column is still the fit's).
    Paper,
}

/// A malformed input line.
#[derive(Clone, Debug, PartialEq)]
pub struct RowError {
    /// 1-based line number in the input.
    pub line: u64,
    /// What is wrong.
    pub message: String,
}

/// What a table run did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TableSummary {
    /// Rows written.
    pub rows: usize,
    /// Rows whose status is not `ok`.
    pub not_ok: usize,
    /// Malformed lines skipped.
    pub malformed: usize,
}

/// Why a table could not be processed at all.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// The header lacks a column.
    #[error(
        "the header has no column `{column}`: the first line must name the columns {expected}"
    )]
    Header { column: String, expected: String },
    /// Reading or writing failed.
    #[error("{0}")]
    Io(#[from] io::Error),
    /// The CSV layer failed (not a line's content).
    #[error("{0}")]
    Csv(#[from] csv::Error),
}

impl TableError {
    /// The output's reader went away (`mpscript ik | head`): not a failure
    /// of the table, the end of the output.
    pub fn is_closed_pipe(&self) -> bool {
        let broken = |e: &io::Error| e.kind() == io::ErrorKind::BrokenPipe;
        match self {
            TableError::Io(e) => broken(e),
            TableError::Csv(e) => matches!(e.kind(), csv::ErrorKind::Io(e) if broken(e)),
            TableError::Header { .. } => false,
        }
    }
}

struct Input<R: io::Read> {
    reader: csv::Reader<R>,
    t: Option<usize>,
    /// The time column's name.
    t_name: &'static str,
    cols: Vec<usize>,
    status: Option<usize>,
    width: usize,
}

impl<R: io::Read> Input<R> {
    /// Open a table with the columns of one of `layouts` (the first that
    /// the header has whole).
    fn open(input: R, layouts: &[Vec<String>]) -> Result<Self, TableError> {
        let mut reader = csv::ReaderBuilder::new()
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(input);
        let header = reader.headers()?.clone();
        let find = |name: &str| header.iter().position(|h| h == name);
        let cols = layouts.iter().find_map(|names| {
            names
                .iter()
                .map(|n| find(n))
                .collect::<Option<Vec<usize>>>()
        });
        let Some(cols) = cols else {
            let first = &layouts[0];
            let missing = first
                .iter()
                .find(|n| find(n).is_none())
                .cloned()
                .unwrap_or_default();
            let expected = layouts
                .iter()
                .map(|l| format!("[t,]{}", l.join(",")))
                .collect::<Vec<_>>()
                .join(" or ");
            return Err(TableError::Header {
                column: missing,
                expected,
            });
        };
        let (t, t_name) = match (find("t"), find("t_s")) {
            (Some(c), _) => (Some(c), "t"),
            (None, Some(c)) => (Some(c), "t_s"),
            (None, None) => (None, "t"),
        };
        Ok(Input {
            t,
            t_name,
            status: find("status"),
            cols,
            width: header.len(),
            reader,
        })
    }

    /// The next record, or a malformed line, or the end.
    fn next(
        &mut self,
        record: &mut csv::StringRecord,
    ) -> Result<Option<Result<(), RowError>>, TableError> {
        match self.reader.read_record(record) {
            Ok(false) => Ok(None),
            Ok(true) => {
                let line = record.position().map_or(0, |p| p.line());
                if record.len() != self.width {
                    return Ok(Some(Err(RowError {
                        line,
                        message: format!("has {} fields, the header {}", record.len(), self.width),
                    })));
                }
                Ok(Some(Ok(())))
            }
            Err(e) => match e.kind() {
                csv::ErrorKind::Io(_) => Err(e.into()),
                _ => Ok(Some(Err(RowError {
                    line: e.position().map_or(0, |p| p.line()),
                    message: e.to_string(),
                }))),
            },
        }
    }

    fn numbers<const N: usize>(
        &self,
        record: &csv::StringRecord,
        names: &[&str],
    ) -> Result<[f64; N], RowError> {
        let line = record.position().map_or(0, |p| p.line());
        let mut out = [0.0; N];
        for (k, &c) in self.cols.iter().enumerate() {
            let field = &record[c];
            match field.parse::<f64>() {
                Ok(v) if v.is_finite() => out[k] = v,
                _ => {
                    return Err(RowError {
                        line,
                        message: format!("{} = `{field}` is not a finite number", names[k]),
                    })
                }
            }
        }
        Ok(out)
    }
}

/// Poses in, joint angles out (every limit checked, [`inverse`]).
pub fn ik_table<R: io::Read, W: io::Write>(
    model: &RobotModel,
    format: PoseFormat,
    input: R,
    output: W,
    mut report: impl FnMut(&RowError),
) -> Result<TableSummary, TableError> {
    let names = format.columns();
    let mut input = Input::open(input, &[names.map(String::from).to_vec()])?;
    let mut out = csv::Writer::from_writer(output);
    let mut header: Vec<&str> = Vec::new();
    if input.t.is_some() {
        header.push(input.t_name);
    }
    header.extend(JOINT_NAMES);
    header.push("status");
    out.write_record(&header)?;
    let mut summary = TableSummary::default();
    let mut record = csv::StringRecord::new();
    let mut row: Vec<String> = Vec::with_capacity(header.len());
    while let Some(next) = input.next(&mut record)? {
        let coords = next.and_then(|()| input.numbers::<6>(&record, &names));
        let coords = match coords {
            Ok(c) => c,
            Err(e) => {
                summary.malformed += 1;
                report(&e);
                continue;
            }
        };
        row.clear();
        if let Some(t) = input.t {
            row.push(record[t].to_string());
        }
        match inverse(model, &format.to_pose(model, coords)) {
            Ok(q) => {
                row.extend(q.iter().map(|v| fixed(*v, 12)));
                row.push("ok".into());
            }
            Err(e) => {
                row.extend(std::iter::repeat_n(String::new(), NJ));
                row.push(e.to_string());
                summary.not_ok += 1;
            }
        }
        out.write_record(&row)?;
        summary.rows += 1;
    }
    out.flush()?;
    Ok(summary)
}

/// Joint angles in, poses out, with the rigid fit's residual.
///
/// A row whose `status` column is present and not `ok` (an unreachable pose
/// from [`ik_table`]) passes through with empty pose fields and its status.
pub fn fk_table<R: io::Read, W: io::Write>(
    model: &RobotModel,
    format: PoseFormat,
    method: FkMethod,
    input: R,
    output: W,
    mut report: impl FnMut(&RowError),
) -> Result<TableSummary, TableError> {
    let layouts = [
        JOINT_NAMES.map(String::from).to_vec(),
        JOINT_NAMES.map(|n| format!("q_{n}_rad")).to_vec(),
    ];
    let mut input = Input::open(input, &layouts)?;
    let mut out = csv::Writer::from_writer(output);
    let mut header: Vec<&str> = Vec::new();
    if input.t.is_some() {
        header.push(input.t_name);
    }
    header.extend(format.columns());
    header.push("residual_mm");
    header.push("status");
    out.write_record(&header)?;
    let mut summary = TableSummary::default();
    let mut record = csv::StringRecord::new();
    let mut row: Vec<String> = Vec::with_capacity(header.len());
    while let Some(next) = input.next(&mut record)? {
        if next.is_ok() {
            if let Some(s) = input.status.map(|s| &record[s]).filter(|s| *s != "ok") {
                row.clear();
                if let Some(t) = input.t {
                    row.push(record[t].to_string());
                }
                row.extend(std::iter::repeat_n(String::new(), 7));
                row.push(s.to_string());
                out.write_record(&row)?;
                summary.rows += 1;
                summary.not_ok += 1;
                continue;
            }
        }
        let q: Joints = match next.and_then(|()| input.numbers::<NJ>(&record, &JOINT_NAMES)) {
            Ok(q) => q,
            Err(e) => {
                summary.malformed += 1;
                report(&e);
                continue;
            }
        };
        row.clear();
        if let Some(t) = input.t {
            row.push(record[t].to_string());
        }
        let est = forward(model, &q);
        let pose = match method {
            FkMethod::Fit => est.pose,
            FkMethod::Paper => forward_paper(model, &q),
        };
        row.extend(format.format(&format.coords_of(model, &pose)));
        row.push(fixed(m_to_mm(est.residual), 9));
        row.push("ok".into());
        out.write_record(&row)?;
        summary.rows += 1;
    }
    out.flush()?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn malformed_lines_are_reported_and_skipped() {
        let m = RobotModel::default_model();
        let text = "x_mm,y_mm,z_mm,roll_deg,pitch_deg,yaw_deg\n\
                    1,2,3,0,0,0\n\
                    1,2,oops,0,0,0\n\
                    1,2,3\n\
                    0,0,0,0,0,nan\n\
                    300,0,0,0,0,0\n";
        let mut out = Vec::new();
        let mut errors = Vec::new();
        let s = ik_table(
            &m,
            PoseFormat::RelativeMmDeg,
            text.as_bytes(),
            &mut out,
            |e| errors.push(e.clone()),
        )
        .unwrap();
        assert_eq!(
            s,
            TableSummary {
                rows: 2,
                not_ok: 1,
                malformed: 3
            }
        );
        assert_eq!(errors.iter().map(|e| e.line).collect::<Vec<_>>(), [3, 4, 5]);
        assert!(
            errors[0].message.contains("z_mm = `oops`"),
            "{}",
            errors[0].message
        );
        let text = String::from_utf8(out).unwrap();
        let last = text.lines().last().unwrap();
        assert!(last.starts_with(",,,,,,,,,,,,"), "{last}");
        assert!(last.contains("x = 300.0 mm"), "{last}");
    }

    #[test]
    fn missing_column_is_named() {
        let m = RobotModel::default_model();
        let e = ik_table(
            &m,
            PoseFormat::AbsoluteSi,
            "tx,ty,tz,rx,ry\n".as_bytes(),
            Vec::new(),
            |_| {},
        )
        .unwrap_err();
        assert!(e.to_string().contains("no column `rz`"), "{e}");
    }
}

//! Trajectories read from CSV tables: what `trajectory("file.csv")` plays.
//!
//! A [`Track`] is a table of timed poses (relative to home, m and rad)
//! interpolated smoothly between its rows: a quintic per row interval
//! through each row's pose, with the velocity and acceleration of the
//! quartic through the row and its neighbours, so position, velocity and
//! acceleration are continuous (C²) and a table sampled from a smooth
//! motion is reproduced to within its sampling error (a 1 Hz sine at 100
//! rows/s: acceleration within 10⁻⁴ of its peak between the rows). A value repeated in
//! the next row is a hold: the rows beside it are at rest, so a table that
//! starts (or ends) with its first (last) row twice starts (ends) at rest.
//! A coarse table with sharp corners may swing a little past its rows, as
//! the polynomials do; [`super::WaypointShape::Monotone`] waypoints
//! never do, and the dry run samples what is played either way.
//!
//! The columns are found by name in the header:
//! - `x_mm,y_mm,z_mm,roll_deg,pitch_deg,yaw_deg` (mm, degrees, relative to
//!   home — the project's pose units; any of them, the missing ones 0; a run
//!   log's `target_x_mm,…` when the bare names are absent), or
//! - `tx,ty,tz,rx,ry,rz` (m, rad, absolute: the paper's layout, the one
//!   `mpscript ik --absolute-si` reads);
//! - time in `t` or `t_s` (s, strictly increasing; shifted to start at 0),
//!   or none and a rate given by the caller.
//!
//! Off the real-time path: parsing allocates; [`Track::eval`] does not.
//!
//! ```
//! use engine::pose::Pose;
//! use engine::motion::track::Track;
//! let home = Pose::identity();
//! let csv = "t,z_mm\n0,0\n0.5,5\n1,10\n";
//! let track = Track::parse(csv, &home, None).unwrap();
//! assert_eq!(track.duration(), 1.0);
//! let k = track.eval(0.5);
//! assert!((k.p[2] - 0.005).abs() < 1e-12);
//! ```

use super::super::{quintic, Kin, MotionError};
use super::Primitive;
use crate::pose::{Coords, Pose};
use crate::units::coords_to_si;
use std::sync::Arc;

/// Most rows a trajectory may have (10 minutes at 1 kHz).
pub const MAX_ROWS: usize = 600_000;

/// Largest trajectory file read (bytes): 600 000 rows of seven numbers.
pub const MAX_BYTES: u64 = 64 << 20;

/// Rows a row's velocity and acceleration are estimated from.
const STENCIL: usize = 5;

/// Weights `w[d][k]` of the `d`-th derivative (d ≤ 2) at `z` of the
/// polynomial through the values at `x[k]` (Fornberg, 1988).
fn derivative_weights(z: f64, x: &[f64]) -> [[f64; STENCIL]; 3] {
    let mut c = [[0.0; STENCIL]; 3];
    c[0][0] = 1.0;
    let (mut c1, mut c4) = (1.0, x[0] - z);
    for i in 1..x.len() {
        let mn = i.min(2);
        let (mut c2, c5) = (1.0, c4);
        c4 = x[i] - z;
        for j in 0..i {
            let c3 = x[i] - x[j];
            c2 *= c3;
            if j == i - 1 {
                for k in (1..=mn).rev() {
                    c[k][i] = c1 * (k as f64 * c[k - 1][i - 1] - c5 * c[k][i - 1]) / c2;
                }
                c[0][i] = -c1 * c5 * c[0][i - 1] / c2;
            }
            for k in (1..=mn).rev() {
                c[k][j] = (c4 * c[k][j] - k as f64 * c[k - 1][j]) / c3;
            }
            c[0][j] = c4 * c[0][j] / c3;
        }
        c1 = c2;
    }
    c
}

/// Why a table is not a trajectory.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackError {
    /// The header names no pose column.
    #[error("the header names no pose column: give any of x_mm,y_mm,z_mm,roll_deg,pitch_deg,yaw_deg (mm, degrees, relative to home) or all of tx,ty,tz,rx,ry,rz (m, rad, absolute: the paper's layout)")]
    NoPoseColumns,
    /// Some but not all of the absolute columns.
    #[error("the absolute layout needs all of tx,ty,tz,rx,ry,rz; {0} is missing")]
    PartialAbsolute(&'static str),
    /// Neither a time column nor a rate.
    #[error("the table has no time column (`t` or `t_s`, seconds): give the rate of its rows, e.g. trajectory(\"file.csv\", #{{ rate: 100 }}) for 100 rows per second")]
    NoTime,
    /// Both a time column and a rate.
    #[error("the table has a time column `{0}` and a rate was given: give one of them (remove the rate to use the column)")]
    TimeAndRate(String),
    /// Fewer than two rows.
    #[error("the table has {0} row(s): a trajectory needs at least two")]
    TooShort(usize),
    /// More than [`MAX_ROWS`] rows.
    #[error("the table has more than {MAX_ROWS} rows: split it into several trajectories played one after another")]
    TooLong,
    /// A field that is not a finite number, or a row of the wrong width.
    #[error("line {line}: {message}")]
    Row {
        /// Line in the file (1 = the header).
        line: u64,
        /// What is wrong.
        message: String,
    },
    /// The CSV itself is malformed.
    #[error("{0}")]
    Csv(String),
}

/// Timed poses and the knot states interpolated between them.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    t: Vec<f64>,
    p: Vec<Coords>,
    v: Vec<Coords>,
    a: Vec<Coords>,
    /// The file's line of each row (1 = the header).
    lines: Vec<u64>,
    /// The table's own time of its first row (s): `t` starts at 0.
    t0: f64,
    /// The table's name, for messages ([`Track::named`]).
    name: Arc<str>,
}

/// The row of a table that a motion plays at some instant: what a refusal
/// names beside the script's line (`t.csv line 3, t = 0.002 s`).
#[derive(Debug, Clone, PartialEq)]
pub struct TableRow {
    /// The table's name as the script gave it.
    pub name: Arc<str>,
    /// The row's line in the file (1 = the header).
    pub line: u64,
    /// The row's time in the table's own time column (s).
    pub t: f64,
}

impl std::fmt::Display for TableRow {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} line {}, t = {:.3} s", self.name, self.line, self.t)
    }
}

/// How a table's pose columns read.
enum Layout {
    /// Column per axis (absent: 0), mm and degrees relative to home.
    Relative([Option<usize>; 6]),
    /// `tx,…,rz` absolute, m and rad.
    Absolute([usize; 6]),
}

const RELATIVE: [&str; 6] = ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg", "yaw_deg"];
const ABSOLUTE: [&str; 6] = ["tx", "ty", "tz", "rx", "ry", "rz"];

fn layout(header: &csv::StringRecord) -> Result<Layout, TrackError> {
    let find = |name: &str| header.iter().position(|h| h == name);
    let bare = RELATIVE.map(find);
    if bare.iter().any(Option::is_some) {
        return Ok(Layout::Relative(bare));
    }
    let target = RELATIVE.map(|n| find(&format!("target_{n}")));
    if target.iter().any(Option::is_some) {
        return Ok(Layout::Relative(target));
    }
    let abs = ABSOLUTE.map(find);
    if abs.iter().all(Option::is_none) {
        return Err(TrackError::NoPoseColumns);
    }
    let mut cols = [0; 6];
    for (i, c) in abs.iter().enumerate() {
        cols[i] = c.ok_or(TrackError::PartialAbsolute(ABSOLUTE[i]))?;
    }
    Ok(Layout::Absolute(cols))
}

impl Track {
    /// Read a CSV table (see the module docs); `home` turns absolute poses
    /// into offsets; `rate` (rows per second) times a table without a time
    /// column.
    pub fn parse(text: &str, home: &Pose, rate: Option<f64>) -> Result<Track, TrackError> {
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .from_reader(text.as_bytes());
        let csv_err = |e: csv::Error| match e.position() {
            Some(p) => TrackError::Row {
                line: p.line(),
                message: e.to_string(),
            },
            None => TrackError::Csv(e.to_string()),
        };
        let header = reader.headers().map_err(csv_err)?.clone();
        let layout = layout(&header)?;
        let time = ["t", "t_s"]
            .iter()
            .find_map(|n| header.iter().position(|h| h == *n));
        match (time, rate) {
            (Some(c), Some(_)) => return Err(TrackError::TimeAndRate(header[c].to_string())),
            (None, None) => return Err(TrackError::NoTime),
            _ => {}
        }
        let (mut t, mut p, mut lines) = (Vec::new(), Vec::new(), Vec::new());
        let mut record = csv::StringRecord::new();
        while reader.read_record(&mut record).map_err(csv_err)? {
            let line = record.position().map_or(0, |p| p.line());
            if t.len() >= MAX_ROWS {
                return Err(TrackError::TooLong);
            }
            let field = |c: usize, name: &str| -> Result<f64, TrackError> {
                let f = record.get(c).unwrap_or("");
                match f.parse::<f64>() {
                    Ok(v) if v.is_finite() => Ok(v),
                    _ => Err(TrackError::Row {
                        line,
                        message: format!("{name} = `{f}` is not a finite number"),
                    }),
                }
            };
            let ti = match (time, rate) {
                (Some(c), _) => field(c, &header[c])?,
                (None, Some(r)) => t.len() as f64 / r,
                (None, None) => 0.0,
            };
            if let Some(&last) = t.last() {
                if ti <= last {
                    return Err(TrackError::Row {
                        line,
                        message: format!(
                            "time {ti} s is not after the row before it ({last} s): the times must increase"
                        ),
                    });
                }
            }
            let pose = match &layout {
                Layout::Relative(cols) => {
                    let mut c = [0.0; 6];
                    for i in 0..6 {
                        if let Some(col) = cols[i] {
                            c[i] = field(col, &header[col])?;
                        }
                    }
                    coords_to_si(c)
                }
                Layout::Absolute(cols) => {
                    let mut c = [0.0; 6];
                    for i in 0..6 {
                        c[i] = field(cols[i], ABSOLUTE[i])?;
                    }
                    Pose::from_coords(c).relative(home)
                }
            };
            t.push(ti);
            p.push(pose);
            lines.push(line);
        }
        if t.len() < 2 {
            return Err(TrackError::TooShort(t.len()));
        }
        let t0 = t[0];
        for ti in &mut t {
            *ti -= t0;
        }
        Ok(Track {
            lines,
            t0,
            ..Track::from_rows(t, p)
        })
    }

    /// The same table, named `name` in messages (its file as the script
    /// gave it).
    pub fn named(self, name: &str) -> Track {
        Track {
            name: name.into(),
            ..self
        }
    }

    /// The row nearest to motion time `t`: the one a refusal at `t` names.
    pub fn row_at(&self, t: f64) -> Option<TableRow> {
        let n = self.t.len();
        if n == 0 || self.lines.len() != n {
            return None;
        }
        let i = self.t.partition_point(|&ti| ti < t).min(n - 1);
        let i = if i > 0 && (t - self.t[i - 1]) < (self.t[i] - t) {
            i - 1
        } else {
            i
        };
        Some(TableRow {
            name: self.name.clone(),
            line: self.lines[i],
            t: self.t[i] + self.t0,
        })
    }

    /// A track through poses `p` at times `t` (strictly increasing, from 0).
    ///
    /// At each row, per axis, the velocity and acceleration of the quartic
    /// through it and the two rows on each side (fewer near the ends: the
    /// nearest [`STENCIL`] rows), exact to the fourth order in the row
    /// spacing; a row beside a repeated value (the same value in the next
    /// or previous row: a hold) is at rest.
    fn from_rows(t: Vec<f64>, p: Vec<Coords>) -> Track {
        let n = t.len();
        let mut v = vec![[0.0; 6]; n];
        let mut a = vec![[0.0; 6]; n];
        let width = STENCIL.min(n);
        for i in 0..n {
            let lo = i.saturating_sub(width / 2).min(n - width);
            let w = derivative_weights(t[i], &t[lo..lo + width]);
            for j in 0..6 {
                let held =
                    (i > 0 && p[i - 1][j] == p[i][j]) || (i + 1 < n && p[i + 1][j] == p[i][j]);
                if held {
                    continue;
                }
                for (k, row) in p[lo..lo + width].iter().enumerate() {
                    v[i][j] += w[1][k] * row[j];
                    a[i][j] += w[2][k] * row[j];
                }
            }
        }
        Track {
            t,
            p,
            v,
            a,
            lines: Vec::new(),
            t0: 0.0,
            name: "the table".into(),
        }
    }

    /// Duration (s): the last row's time.
    pub fn duration(&self) -> f64 {
        self.t.last().copied().unwrap_or(0.0)
    }

    /// Rows.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether it has no rows (never, once parsed).
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Pose, velocity and acceleration at `t` (clamped to the table).
    ///
    /// # Real-time
    /// A binary search and one quintic per axis; no allocation.
    pub fn eval(&self, t: f64) -> Kin {
        let n = self.t.len();
        if n < 2 {
            return Kin::rest(self.p.first().copied().unwrap_or_default());
        }
        let t = t.clamp(0.0, self.duration());
        let i = self.t.partition_point(|&ti| ti <= t).clamp(1, n - 1) - 1;
        let h = self.t[i + 1] - self.t[i];
        let mut k = Kin::default();
        for j in 0..6 {
            let (p, v, a) = quintic(
                (self.p[i][j], self.v[i][j], self.a[i][j]),
                (self.p[i + 1][j], self.v[i + 1][j], self.a[i + 1][j]),
                h,
                t - self.t[i],
            );
            k.p[j] = p;
            k.v[j] = v;
            k.a[j] = a;
        }
        k
    }
}

/// A table played: absolute poses (relative to home), as a `move_to`
/// target is.
impl Primitive for Track {
    fn duration(&self) -> f64 {
        Track::duration(self)
    }

    fn name(&self) -> String {
        format!("trajectory({} rows)", self.len())
    }

    fn eval(&self, t: f64) -> Result<Kin, MotionError> {
        Ok(Track::eval(self, t))
    }

    fn table_row_at(&self, t: f64) -> Option<TableRow> {
        self.row_at(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::RobotModel;

    fn sine_table(rate: f64, seconds: f64) -> String {
        let mut s = String::from("t,z_mm,roll_deg\n");
        let n = (rate * seconds) as usize;
        for k in 0..=n {
            let t = k as f64 / rate;
            let w = 2.0 * std::f64::consts::PI;
            s.push_str(&format!(
                "{t},{},{}\n",
                10.0 * (w * t).sin(),
                2.0 * (w * t).cos()
            ));
        }
        s
    }

    /// A 1 Hz sine sampled at 100 rows/s comes back between the rows with
    /// its position, velocity and acceleration (sampling error only).
    #[test]
    fn a_sampled_sine_is_reproduced_between_its_rows() {
        let track = Track::parse(&sine_table(100.0, 2.0), &Pose::identity(), None).unwrap();
        assert_eq!(track.len(), 201);
        let w = 2.0 * std::f64::consts::PI;
        let (mut ep, mut ev, mut ea) = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..2000 {
            let t = 0.1 + k as f64 * 0.0009;
            let e = track.eval(t);
            ep = ep.max((e.p[2] - 0.010 * (w * t).sin()).abs());
            ev = ev.max((e.v[2] - 0.010 * w * (w * t).cos()).abs());
            ea = ea.max((e.a[2] + 0.010 * w * w * (w * t).sin()).abs());
        }
        // Amplitude 10 mm, 63 mm/s, 395 mm/s²: errors below 10⁻⁴ of each.
        assert!(ep < 1e-7, "position {ep}");
        assert!(ev < 5e-6, "velocity {ev}");
        assert!(ea < 4e-5, "acceleration {ea}");
    }

    /// The weights differentiate a quartic exactly, on uneven rows too.
    #[test]
    fn the_weights_differentiate_polynomials_exactly() {
        let x = [0.0, 0.1, 0.25, 0.3, 0.5];
        let f = |t: f64| 1.0 + 2.0 * t - 3.0 * t * t + 4.0 * t.powi(3) - 5.0 * t.powi(4);
        let (df, ddf) = (
            |t: f64| 2.0 - 6.0 * t + 12.0 * t * t - 20.0 * t.powi(3),
            |t: f64| -6.0 + 24.0 * t - 60.0 * t * t,
        );
        for z in [0.0, 0.25, 0.5] {
            let w = derivative_weights(z, &x);
            let d: [f64; 3] = std::array::from_fn(|d| (0..5).map(|k| w[d][k] * f(x[k])).sum());
            assert!((d[0] - f(z)).abs() < 1e-12);
            assert!((d[1] - df(z)).abs() < 1e-10, "{z}: {} {}", d[1], df(z));
            assert!((d[2] - ddf(z)).abs() < 1e-8, "{z}: {} {}", d[2], ddf(z));
        }
    }

    /// C²: position, velocity and acceleration agree on both sides of a row.
    #[test]
    fn rows_join_with_continuous_acceleration() {
        let csv = "t,x_mm\n0,0\n0.3,4\n0.5,4.5\n1.1,9\n1.2,2\n";
        let track = Track::parse(csv, &Pose::identity(), None).unwrap();
        for row in [0.3, 0.5, 1.1] {
            let (a, b) = (track.eval(row - 1e-9), track.eval(row + 1e-9));
            assert!((a.p[0] - b.p[0]).abs() < 1e-9);
            assert!(
                (a.v[0] - b.v[0]).abs() < 1e-6,
                "{row}: {} {}",
                a.v[0],
                b.v[0]
            );
            assert!(
                (a.a[0] - b.a[0]).abs() < 1e-3,
                "{row}: {} {}",
                a.a[0],
                b.a[0]
            );
        }
        // Through the rows exactly.
        assert!((track.eval(0.5).p[0] - 0.0045).abs() < 1e-15);
    }

    /// The paper's absolute layout: home itself is offset zero, and a row
    /// 10 mm above home is z +10 mm.
    #[test]
    fn the_absolute_layout_is_taken_relative_to_home() {
        let model = RobotModel::default_model();
        let h = model.home.coords();
        let csv = format!(
            "tx,ty,tz,rx,ry,rz\n{},{},{},{},{},{}\n{},{},{},{},{},{}\n",
            h[0],
            h[1],
            h[2],
            h[3],
            h[4],
            h[5],
            h[0],
            h[1],
            h[2] + 0.01,
            h[3],
            h[4],
            h[5]
        );
        let track = Track::parse(&csv, &model.home, Some(2.0)).unwrap();
        assert_eq!(track.duration(), 0.5);
        assert!(track.eval(0.0).p.iter().all(|v| v.abs() < 1e-12));
        let end = track.eval(0.5).p;
        assert!((end[2] - 0.01).abs() < 1e-12, "{end:?}");
    }

    #[test]
    fn bad_tables_say_what_is_wrong() {
        let home = Pose::identity();
        let e = |csv: &str, rate| Track::parse(csv, &home, rate).unwrap_err().to_string();
        assert!(e("a,b\n1,2\n", None).contains("names no pose column"));
        assert!(
            e("tx,ty\n1,2\n", Some(1.0)).contains("rz")
                || e("tx,ty\n1,2\n", Some(1.0)).contains("tz")
        );
        assert!(e("z_mm\n1\n2\n", None).contains("no time column"));
        assert!(e("t,z_mm\n0,1\n1,2\n", Some(10.0)).contains("give one of them"));
        assert!(e("t,z_mm\n0,1\n", None).contains("1 row(s)"));
        let m = e("t,z_mm\n0,1\n1,x\n", None);
        assert!(m.contains("line 3") && m.contains("z_mm = `x`"), "{m}");
        let m = e("t,z_mm\n0,1\n1,2\n1,3\n", None);
        assert!(m.contains("line 4") && m.contains("must increase"), "{m}");
    }

    /// A run log's target columns replay, from its first row's time.
    #[test]
    fn a_run_logs_targets_replay() {
        let csv =
            "tick,t_s,target_z_mm,target_yaw_deg,q_FL_HAA_rad\n5,0.005,1,0,0\n6,0.006,2,0.5,0\n";
        let track = Track::parse(csv, &Pose::identity(), None).unwrap();
        assert!((track.duration() - 0.001).abs() < 1e-15);
        let end = track.eval(1.0).p;
        assert!((end[2] - 0.002).abs() < 1e-15 && (end[5] - 0.5f64.to_radians()).abs() < 1e-15);
    }
}

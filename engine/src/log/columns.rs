//! The run log's one column table, [`COLUMNS`]: for each group of columns
//! its names, its unit, whether a log has it, how the writer gets it from a
//! [`TickRecord`] and where the reader puts it in a [`RunLog`]. The header
//! ([`header_for`]), the writer ([`super::writer`]), the reader
//! ([`super::read`], also [`RunLog::column`]) and the synthetic log of the
//! report's tests (written through [`RunLog::to_csv`]) all derive from it.
//! The columnar log itself, [`RunLog`], lives here beside its table (the
//! reader, [`super::read`], fills it from a file).
//!
//! A new column is one [`Group`] here (and the [`TickRecord`] field it
//! reads, or what else a [`Row`] carries). A group the report does not read
//! yet may keep its values by name ([`Place::Kept`], read back with
//! [`RunLog::column`]); an optional group ([`Presence::When`]) is written
//! only when the run's first record has it, one the run asks for
//! ([`Presence::Asked`]: the vehicle's `veh_*` columns, the `marker`
//! column) only when it asks, and either is read when the header has its
//! first name, so logs without it still read.

use super::{TickFlags, TickRecord};
use crate::robot::{JOINT_NAMES, NJ};
use crate::units::coords_from_si;
use cueing::{Flags, VehicleState};

/// The six pose axes of a pose group's names (`target_x_mm`, …), relative
/// to home in mm and degrees.
pub const POSE_AXES: [&str; 6] = ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg", "yaw_deg"];

/// The most columns one group has (the joints').
pub const GROUP_MAX: usize = NJ;

/// How the columns of a group are named.
#[derive(Clone, Copy, Debug)]
pub enum Names {
    /// One column.
    One(&'static str),
    /// `{prefix}_{axis}` for the six [`POSE_AXES`].
    Pose(&'static str),
    /// `{prefix}_{joint}_{unit}` for the twelve joints.
    Joints(&'static str, &'static str),
    /// These names, in order.
    List(&'static [&'static str]),
}

impl Names {
    /// Number of columns.
    pub fn len(&self) -> usize {
        match self {
            Names::One(_) => 1,
            Names::Pose(_) => 6,
            Names::Joints(..) => NJ,
            Names::List(l) => l.len(),
        }
    }

    /// Never: every group has a column.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The name of column `k`.
    pub fn name(&self, k: usize) -> String {
        match *self {
            Names::One(n) => n.to_string(),
            Names::Pose(p) => format!("{p}_{}", POSE_AXES[k]),
            Names::Joints(p, u) => format!("{p}_{}_{u}", JOINT_NAMES[k]),
            Names::List(l) => l[k].to_string(),
        }
    }

    /// Which column `name` is, if it is one of these.
    pub fn position(&self, name: &str) -> Option<usize> {
        match *self {
            Names::One(n) => (n == name).then_some(0),
            Names::Pose(p) => {
                let axis = name.strip_prefix(p)?.strip_prefix('_')?;
                POSE_AXES.iter().position(|a| *a == axis)
            }
            Names::Joints(p, u) => {
                let joint = name
                    .strip_prefix(p)?
                    .strip_prefix('_')?
                    .strip_suffix(u)?
                    .strip_suffix('_')?;
                JOINT_NAMES.iter().position(|n| *n == joint)
            }
            Names::List(l) => l.iter().position(|n| *n == name),
        }
    }
}

/// How a group's values are written and read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Numbers, in Rust's shortest round-trip form; an empty field reads as NaN.
    Number,
    /// Non-negative integers (counters), read back as numbers.
    Count,
    /// The tick number ([`RunLog::tick`]).
    Tick,
    /// The setpoint's label, text ([`RunLog::label`]).
    Label,
    /// The tick's flags, an integer of their bits ([`RunLog::flags`]).
    Flags,
    /// Numbers of a sample a row may not have (a vehicle's, before its
    /// first): NaN is written as an empty field, which reads as NaN.
    Sample,
    /// An integer of such a sample (its flag bits), empty where NaN.
    SampleBits,
    /// The row's marker text ([`Row::marker`], [`RunLog::markers`]).
    Marker,
}

impl Kind {
    /// Whether the reader takes its fields as numbers.
    pub fn numeric(self) -> bool {
        matches!(
            self,
            Kind::Number | Kind::Count | Kind::Sample | Kind::SampleBits
        )
    }
}

/// Which logs have a group.
#[derive(Clone, Copy, Debug)]
pub enum Presence {
    /// Every log.
    Always,
    /// Every log written now; older logs lack it and still read.
    Since,
    /// A log whose run's first record has it (the backend provides it).
    When(fn(&TickRecord) -> bool),
    /// A log whose run asks for it ([`Asked`]).
    Asked(fn(&Asked) -> bool),
}

/// The optional columns a run asks for, beside those its records bring.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Asked {
    /// The `marker` column ([`crate::run::RunOptions::markers`]).
    pub marker: bool,
    /// The vehicle's `veh_*` columns ([`crate::run::RunOptions::vehicle`]).
    pub vehicle: bool,
}

/// What one row of the log is written from: the tick's record and what the
/// logger thread adds to it.
#[derive(Clone, Copy, Debug)]
pub struct Row<'a> {
    pub record: &'a TickRecord,
    /// A run on the virtual clock: its timing is written 0, so that its log
    /// is reproducible.
    pub fast: bool,
    /// The setpoint's label.
    pub label: &'a str,
    /// The newest vehicle sample due by this tick, if one came yet.
    pub vehicle: Option<&'a VehicleState>,
    /// The markers stamped by this tick, joined.
    pub marker: Option<&'a str>,
}

/// The columns of a group in a [`RunLog`], whichever shape the field has:
/// one column, an array of them, or an optional array.
pub trait Store {
    /// Make the field hold a log with (`on`) or without the group.
    fn open(&mut self, on: bool, capacity: usize);
    /// The columns, `None` in a log without the group.
    fn columns(&self) -> Option<&[Vec<f64>]>;
    /// The columns to fill, `None` in a log without the group.
    fn columns_mut(&mut self) -> Option<&mut [Vec<f64>]>;
}

impl Store for Vec<f64> {
    fn open(&mut self, _on: bool, capacity: usize) {
        *self = Vec::with_capacity(capacity);
    }
    fn columns(&self) -> Option<&[Vec<f64>]> {
        Some(std::slice::from_ref(self))
    }
    fn columns_mut(&mut self) -> Option<&mut [Vec<f64>]> {
        Some(std::slice::from_mut(self))
    }
}

impl<const N: usize> Store for [Vec<f64>; N] {
    fn open(&mut self, _on: bool, capacity: usize) {
        *self = std::array::from_fn(|_| Vec::with_capacity(capacity));
    }
    fn columns(&self) -> Option<&[Vec<f64>]> {
        Some(&self[..])
    }
    fn columns_mut(&mut self) -> Option<&mut [Vec<f64>]> {
        Some(&mut self[..])
    }
}

impl<const N: usize> Store for Option<[Vec<f64>; N]> {
    fn open(&mut self, on: bool, capacity: usize) {
        *self = on.then(|| std::array::from_fn(|_| Vec::with_capacity(capacity)));
    }
    fn columns(&self) -> Option<&[Vec<f64>]> {
        self.as_ref().map(|a| &a[..])
    }
    fn columns_mut(&mut self) -> Option<&mut [Vec<f64>]> {
        self.as_mut().map(|a| &mut a[..])
    }
}

/// Where the reader puts a group.
#[derive(Clone, Copy)]
pub enum Place {
    /// A field of [`RunLog`] (a [`Store`]).
    Field {
        get: fn(&RunLog) -> &dyn Store,
        get_mut: fn(&mut RunLog) -> &mut dyn Store,
    },
    /// By column name, in [`RunLog::kept`]: for a group the report does
    /// not read yet ([`RunLog::column`] reads it).
    Kept,
    /// [`RunLog::tick`], [`RunLog::label`] or [`RunLog::flags`] (by [`Kind`]).
    Own,
}

/// `Place::Field` for a field of [`RunLog`].
macro_rules! field {
    ($f:ident) => {
        Place::Field {
            get: |l| &l.$f,
            get_mut: |l| &mut l.$f,
        }
    };
}

/// One group of columns of the run log.
#[derive(Clone, Copy)]
pub struct Group {
    pub names: Names,
    /// Unit of the values as written (the names carry it too).
    pub unit: &'static str,
    pub kind: Kind,
    pub presence: Presence,
    /// The group's values in the log's units from one row, into
    /// `out[..names.len()]` (a text group's, [`Kind::Label`] and
    /// [`Kind::Marker`], are the row's own text).
    pub write: fn(row: &Row, out: &mut [f64; GROUP_MAX]),
    pub place: Place,
}

impl Group {
    /// Whether a log whose first record is `r`, of a run that asks for
    /// `asked`, has this group.
    pub fn written_for(&self, r: &TickRecord, asked: &Asked) -> bool {
        match self.presence {
            Presence::Always | Presence::Since => true,
            Presence::When(has) => has(r),
            Presence::Asked(has) => has(asked),
        }
    }

    /// Whether every log must have it.
    pub fn required(&self) -> bool {
        matches!(self.presence, Presence::Always)
    }
}

fn pose(out: &mut [f64; GROUP_MAX], p: [f64; 6]) {
    out[..6].copy_from_slice(&coords_from_si(p));
}

fn joints(out: &mut [f64; GROUP_MAX], q: &[f64; NJ]) {
    out[..NJ].copy_from_slice(q);
}

pub const IMU_AXES: [&str; 6] = [
    "imu_fx_m_s2",
    "imu_fy_m_s2",
    "imu_fz_m_s2",
    "imu_gx_rad_s",
    "imu_gy_rad_s",
    "imu_gz_rad_s",
];

/// The header name of the marker column, the log's last.
pub const MARKER_COLUMN: &str = "marker";

/// The vehicle's sample columns: its time (s), specific force (m/s²),
/// angular velocity (rad/s) and attitude quaternion (w, x, y, z; empty when
/// the source has none), in the body frame x forward, y left, z up.
pub const VEHICLE_SAMPLE: [&str; 11] = [
    "veh_t_s", "veh_fx", "veh_fy", "veh_fz", "veh_wx", "veh_wy", "veh_wz", "veh_qw", "veh_qx",
    "veh_qy", "veh_qz",
];

/// The vehicle's flags column (bit 0 in control, 1 paused, 2 replay).
pub const VEHICLE_FLAGS: &str = "veh_flags";

/// The vehicle's columns, before the `marker` column, in a cued run's log:
/// [`VEHICLE_SAMPLE`], then [`VEHICLE_FLAGS`].
pub const VEHICLE_COLUMNS: [&str; 12] = {
    let mut all = [VEHICLE_FLAGS; 12];
    let mut k = 0;
    while k < VEHICLE_SAMPLE.len() {
        all[k] = VEHICLE_SAMPLE[k];
        k += 1;
    }
    all
};

/// The flags as the `veh_flags` bits.
pub fn flag_bits(f: &Flags) -> u32 {
    f.in_control as u32 | (f.paused as u32) << 1 | (f.replay as u32) << 2
}

/// A vehicle sample's [`VEHICLE_SAMPLE`] values, NaN (empty) without one
/// and for an attitude the source does not give.
fn vehicle(out: &mut [f64; GROUP_MAX], s: Option<&VehicleState>) {
    out[..VEHICLE_SAMPLE.len()].fill(f64::NAN);
    let Some(s) = s else { return };
    out[0] = s.t;
    for i in 0..3 {
        out[1 + i] = s.specific_force[i];
        out[4 + i] = s.angular_velocity[i];
    }
    if let Some(q) = s.attitude {
        let c = q.quaternion();
        out[7..11].copy_from_slice(&[c.w, c.i, c.j, c.k]);
    }
}

pub const LINK_COLUMNS: [&str; 5] = [
    "link_sent",
    "link_received",
    "link_commands_lost",
    "link_sensors_lost",
    "link_latency_ticks",
];

/// The run log's columns, in the order of the file.
pub static COLUMNS: &[Group] = &[
    Group {
        names: Names::One("tick"),
        unit: "",
        kind: Kind::Tick,
        presence: Presence::Always,
        write: |w, o| o[0] = w.record.tick as f64,
        place: Place::Own,
    },
    Group {
        names: Names::One("t_s"),
        unit: "s",
        kind: Kind::Number,
        presence: Presence::Always,
        write: |w, o| o[0] = w.record.t,
        place: field!(t),
    },
    Group {
        names: Names::One("label"),
        unit: "",
        kind: Kind::Label,
        presence: Presence::Always,
        write: |_, _| {},
        place: Place::Own,
    },
    Group {
        names: Names::Pose("target"),
        unit: "mm, deg",
        kind: Kind::Number,
        presence: Presence::Always,
        write: |w, o| pose(o, w.record.target),
        place: field!(target),
    },
    Group {
        names: Names::Pose("setpoint"),
        unit: "mm, deg",
        kind: Kind::Number,
        presence: Presence::Always,
        write: |w, o| pose(o, w.record.setpoint),
        place: field!(setpoint),
    },
    Group {
        names: Names::Joints("qref", "rad"),
        unit: "rad",
        kind: Kind::Number,
        presence: Presence::Always,
        write: |w, o| joints(o, &w.record.q_ref),
        place: field!(q_ref),
    },
    Group {
        names: Names::Joints("q", "rad"),
        unit: "rad",
        kind: Kind::Number,
        presence: Presence::Always,
        write: |w, o| joints(o, &w.record.q),
        place: field!(q),
    },
    Group {
        names: Names::Joints("v", "rad_s"),
        unit: "rad/s",
        kind: Kind::Number,
        presence: Presence::Always,
        write: |w, o| joints(o, &w.record.v),
        place: field!(v),
    },
    Group {
        names: Names::Joints("i", "A"),
        unit: "A",
        kind: Kind::Number,
        presence: Presence::Always,
        write: |w, o| joints(o, &w.record.current),
        place: field!(current),
    },
    Group {
        names: Names::Joints("iff", "A"),
        unit: "A",
        kind: Kind::Number,
        presence: Presence::Since,
        write: |w, o| joints(o, &w.record.i_ff),
        place: field!(i_ff),
    },
    Group {
        names: Names::Pose("est"),
        unit: "mm, deg",
        kind: Kind::Number,
        presence: Presence::Always,
        write: |w, o| pose(o, w.record.estimate),
        place: field!(estimate),
    },
    Group {
        names: Names::One("fit_residual_mm"),
        unit: "mm",
        kind: Kind::Number,
        presence: Presence::Always,
        write: |w, o| o[0] = w.record.residual * 1e3,
        place: field!(residual_mm),
    },
    Group {
        names: Names::Pose("true"),
        unit: "mm, deg",
        kind: Kind::Number,
        presence: Presence::When(|r| r.has_true),
        write: |w, o| pose(o, w.record.true_pose),
        place: field!(true_pose),
    },
    Group {
        names: Names::List(&IMU_AXES),
        unit: "m/s², rad/s",
        kind: Kind::Number,
        presence: Presence::When(|r| r.has_imu),
        write: |w, o| o[..6].copy_from_slice(&w.record.imu),
        place: field!(imu),
    },
    Group {
        names: Names::List(&LINK_COLUMNS),
        unit: "",
        kind: Kind::Count,
        presence: Presence::When(|r| r.has_link),
        write: |w, o| {
            let l = &w.record.link;
            let counts = [
                l.sent,
                l.received,
                l.commands_lost,
                l.sensors_lost,
                l.latency_ticks as u64,
            ];
            for (o, c) in o.iter_mut().zip(counts) {
                *o = c as f64;
            }
        },
        place: field!(link),
    },
    Group {
        names: Names::One("flags"),
        unit: "",
        kind: Kind::Flags,
        presence: Presence::Always,
        write: |w, o| o[0] = w.record.flags.bits() as f64,
        place: Place::Own,
    },
    Group {
        names: Names::One("period_error_us"),
        unit: "µs",
        kind: Kind::Number,
        presence: Presence::Always,
        write: |w, o| {
            o[0] = if w.fast {
                0.0
            } else {
                w.record.period_error * 1e6
            }
        },
        place: field!(period_error_us),
    },
    Group {
        names: Names::One("compute_us"),
        unit: "µs",
        kind: Kind::Number,
        presence: Presence::Always,
        write: |w, o| o[0] = if w.fast { 0.0 } else { w.record.compute * 1e6 },
        place: field!(compute_us),
    },
    Group {
        names: Names::List(&VEHICLE_SAMPLE),
        unit: "s, m/s², rad/s",
        kind: Kind::Sample,
        presence: Presence::Asked(|a| a.vehicle),
        write: |w, o| vehicle(o, w.vehicle),
        place: Place::Kept,
    },
    Group {
        names: Names::One(VEHICLE_FLAGS),
        unit: "",
        kind: Kind::SampleBits,
        presence: Presence::Asked(|a| a.vehicle),
        write: |w, o| o[0] = w.vehicle.map_or(f64::NAN, |s| flag_bits(&s.flags) as f64),
        place: Place::Kept,
    },
    Group {
        names: Names::One(MARKER_COLUMN),
        unit: "",
        kind: Kind::Marker,
        presence: Presence::Asked(|a| a.marker),
        write: |_, _| {},
        place: Place::Own,
    },
];

/// The header of a log with the groups of `table` that `has` says it has.
pub fn header_of(table: &[Group], has: impl Fn(&Group) -> bool) -> Vec<String> {
    table
        .iter()
        .filter(|g| has(g))
        .flat_map(|g| (0..g.names.len()).map(|k| g.names.name(k)))
        .collect()
}

/// The header of the log whose first record is `r` (of a run that asks
/// for no optional column).
pub fn header_for(r: &TickRecord) -> Vec<String> {
    header_of(COLUMNS, |g| g.written_for(r, &Asked::default()))
}

/// Where each group of `table` is in a header: its columns' indices, `None`
/// for an optional group the header does not have.
#[derive(Clone, Debug)]
pub struct Layout {
    pub table: &'static [Group],
    /// Per group, the index of each of its columns.
    pub groups: Vec<Option<Vec<usize>>>,
    /// Number of columns of the header.
    pub width: usize,
}

impl std::fmt::Debug for Group {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Group({})", self.names.name(0))
    }
}

/// A column every run log has is missing from a header.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("the log has no column `{0}`")]
pub struct MissingColumn(pub String);

impl Layout {
    /// Find the groups of `table` in `header`: a required group entirely,
    /// an optional one when the header has its first name (then all of it);
    /// the error names the first column missing.
    pub fn find(table: &'static [Group], header: &[&str]) -> Result<Layout, MissingColumn> {
        let idx = |name: String| -> Result<usize, MissingColumn> {
            header
                .iter()
                .position(|h| *h == name)
                .ok_or(MissingColumn(name))
        };
        let mut groups = Vec::with_capacity(table.len());
        for g in table {
            let present = g.required() || header.contains(&g.names.name(0).as_str());
            groups.push(if present {
                Some(
                    (0..g.names.len())
                        .map(|k| idx(g.names.name(k)))
                        .collect::<Result<Vec<_>, _>>()?,
                )
            } else {
                None
            });
        }
        Ok(Layout {
            table,
            groups,
            width: header.len(),
        })
    }

    /// The column index of `name`, if the header has it.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.table
            .iter()
            .zip(&self.groups)
            .find_map(|(g, cols)| Some(cols.as_ref()?[g.names.position(name)?]))
    }
}

/// A run log, column by column.
#[derive(Clone, Debug)]
pub struct RunLog {
    /// Where it came from (file name), for messages.
    pub source: String,
    /// Tick numbers.
    pub tick: Vec<u64>,
    /// Time since the start of the run (s).
    pub t: Vec<f64>,
    /// Label per row: index into [`RunLog::label_names`] (0 = no label).
    pub label: Vec<u32>,
    /// Label names; entry 0 is the empty name (no label).
    pub label_names: Vec<String>,
    /// Target pose relative to home `[x, y, z]` mm, `[roll, pitch, yaw]` deg.
    pub target: [Vec<f64>; 6],
    /// Commanded setpoint after the safety filter (mm, deg).
    pub setpoint: [Vec<f64>; 6],
    /// Joint references sent (rad).
    pub q_ref: [Vec<f64>; NJ],
    /// Measured joint positions (rad).
    pub q: [Vec<f64>; NJ],
    /// Measured joint velocities (rad/s).
    pub v: [Vec<f64>; NJ],
    /// Measured motor currents (A).
    pub current: [Vec<f64>; NJ],
    /// Feed-forward currents sent (A), in logs that have them.
    pub i_ff: Option<[Vec<f64>; NJ]>,
    /// The engine's estimate of the pose (mm, deg).
    pub estimate: [Vec<f64>; 6],
    /// Rigid-fit residual (mm).
    pub residual_mm: Vec<f64>,
    /// True pose (mm, deg), on the simulator.
    pub true_pose: Option<[Vec<f64>; 6]>,
    /// IMU specific force (m/s²) and gyro (rad/s), platform frame.
    pub imu: Option<[Vec<f64>; 6]>,
    /// The link's counters (`link_sent`, `link_received`,
    /// `link_commands_lost`, `link_sensors_lost`, `link_latency_ticks`), in
    /// logs of a backend that talks over a wire.
    pub link: Option<[Vec<f64>; 5]>,
    /// The flags of each tick.
    pub flags: Vec<TickFlags>,
    /// Tick start lateness (µs).
    pub period_error_us: Vec<f64>,
    /// Tick compute time (µs).
    pub compute_us: Vec<f64>,
    /// The markers of a log with the `marker` column ([`MARKER_COLUMN`]):
    /// `(t_s, text)` of every row with a text, in order.
    pub markers: Vec<(f64, String)>,
    /// The file ended in the middle of a row (the writer was killed, the
    /// disk filled, the power went): the line of that partial row. The rows
    /// before it are complete and are the log; [`RunLog::cut_note`] says so.
    pub cut_at_line: Option<u64>,
    /// The columns of groups the report does not read into a field of its
    /// own ([`Place::Kept`]), by name.
    pub kept: Vec<(String, Vec<f64>)>,
    /// The column table the log was read with.
    pub table: &'static [Group],
}

impl RunLog {
    /// One column by its header name (the names of the column table,
    /// [`super::columns`]), as numbers — ticks and flags converted — for a
    /// tool or a test that wants a column, not the whole log. `None` for a
    /// name the log does not hold, and for the label.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let g = self
            .table
            .iter()
            .find(|g| g.names.position(name).is_some())?;
        let k = g.names.position(name)?;
        match (g.kind, g.place) {
            (Kind::Tick, _) => Some(self.tick.iter().map(|&t| t as f64).collect()),
            (Kind::Flags, _) => Some(self.flags.iter().map(|f| f.bits() as f64).collect()),
            (Kind::Label | Kind::Marker, _) | (_, Place::Own) => None,
            (_, Place::Field { get, .. }) => Some(get(self).columns()?[k].clone()),
            (_, Place::Kept) => self
                .kept
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, c)| c.clone()),
        }
    }

    /// The log as CSV text in the columns of its table (the groups it
    /// holds), numbers in Rust's shortest round-trip form: what
    /// [`RunLog::from_bytes`] reads back as this log.
    pub fn to_csv(&self) -> String {
        use std::fmt::Write as _;
        let has = |g: &Group| match g.place {
            Place::Own if g.kind == Kind::Marker => !self.markers.is_empty(),
            Place::Own => true,
            Place::Field { get, .. } => get(self).columns().is_some(),
            Place::Kept => self.kept.iter().any(|(n, _)| *n == g.names.name(0)),
        };
        let header = header_of(self.table, has);
        // Each group's columns, once.
        let groups: Vec<(Kind, Vec<&[f64]>)> = self
            .table
            .iter()
            .filter(|g| has(g))
            .map(|g| {
                let cols = match g.place {
                    Place::Own => Vec::new(),
                    Place::Field { get, .. } => get(self)
                        .columns()
                        .unwrap_or(&[])
                        .iter()
                        .map(Vec::as_slice)
                        .collect(),
                    Place::Kept => (0..g.names.len())
                        .filter_map(|k| {
                            let name = g.names.name(k);
                            self.kept.iter().find(|(n, _)| *n == name)
                        })
                        .map(|(_, c)| c.as_slice())
                        .collect(),
                };
                (g.kind, cols)
            })
            .collect();
        let mut s = String::with_capacity(self.len() * 1200 + 2000);
        s.push_str(&header.join(","));
        s.push('\n');
        let mut markers = self.markers.iter().peekable();
        for i in 0..self.len() {
            for (n, (kind, cols)) in groups.iter().enumerate() {
                if n > 0 {
                    s.push(',');
                }
                match kind {
                    Kind::Tick => {
                        let _ = write!(s, "{}", self.tick[i]);
                    }
                    Kind::Label => s.push_str(&self.label_names[self.label[i] as usize]),
                    Kind::Flags => {
                        let _ = write!(s, "{}", self.flags[i].bits());
                    }
                    Kind::Marker => {
                        if let Some((_, text)) = markers.next_if(|(t, _)| *t == self.t[i]) {
                            // Quoted as the writer's CSV quotes it: when needed.
                            if text.contains([',', '"', '\n', '\r']) {
                                let _ = write!(s, "\"{}\"", text.replace('"', "\"\""));
                            } else {
                                s.push_str(text);
                            }
                        }
                    }
                    Kind::Number | Kind::Count | Kind::Sample | Kind::SampleBits => {
                        for (k, c) in cols.iter().enumerate() {
                            if k > 0 {
                                s.push(',');
                            }
                            let _ = match kind {
                                Kind::Sample | Kind::SampleBits if c[i].is_nan() => Ok(()),
                                Kind::Count | Kind::SampleBits => write!(s, "{}", c[i] as u64),
                                _ => write!(s, "{}", c[i]),
                            };
                        }
                    }
                }
            }
            s.push('\n');
        }
        s
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// No rows.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Duration covered (s).
    pub fn duration(&self) -> f64 {
        match (self.t.first(), self.t.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::TickFlags;

    fn header_names(r: &TickRecord) -> Vec<String> {
        header_for(r)
    }

    #[test]
    fn the_header_has_every_group_the_record_has() {
        let mut r = TickRecord::default();
        let h = header_names(&r);
        assert_eq!(h.len(), 3 + 12 + 60 + 6 + 1 + 3);
        assert_eq!(&h[..4], ["tick", "t_s", "label", "target_x_mm"]);
        assert_eq!(h.last().unwrap(), "compute_us");
        r.has_true = true;
        r.has_imu = true;
        r.has_link = true;
        let h = header_names(&r);
        assert_eq!(h.len(), 3 + 12 + 60 + 6 + 1 + 3 + 6 + 6 + 5);
        let refs: Vec<&str> = h.iter().map(String::as_str).collect();
        let layout = Layout::find(COLUMNS, &refs).unwrap();
        assert_eq!(refs[layout.index("q_HR_KFE_rad").unwrap()], "q_HR_KFE_rad");
        assert_eq!(
            layout.index("link_commands_lost"),
            layout.index("flags").map(|f| f - 3)
        );
        assert!(layout.index("q_XX_KFE_rad").is_none());
        r.flags = TickFlags::JOG;
        let mut out = [0.0; GROUP_MAX];
        let flags = COLUMNS.iter().find(|g| g.kind == Kind::Flags).unwrap();
        let row = Row {
            record: &r,
            fast: false,
            label: "",
            vehicle: None,
            marker: None,
        };
        (flags.write)(&row, &mut out);
        assert_eq!(out[0], TickFlags::JOG.bits() as f64);
    }

    #[test]
    fn an_old_log_without_an_optional_group_is_laid_out_without_it() {
        let h: Vec<String> = header_names(&TickRecord::default())
            .into_iter()
            .filter(|n| !n.starts_with("iff_"))
            .collect();
        let refs: Vec<&str> = h.iter().map(String::as_str).collect();
        let layout = Layout::find(COLUMNS, &refs).unwrap();
        let iff = COLUMNS
            .iter()
            .position(|g| g.names.name(0) == "iff_FL_HAA_A")
            .unwrap();
        assert!(layout.groups[iff].is_none());
        let e = Layout::find(COLUMNS, &refs[1..]).unwrap_err();
        assert_eq!(e.to_string(), "the log has no column `tick`");
    }

    #[test]
    fn a_group_added_to_the_table_alone_is_written_and_read_back() {
        use crate::log::writer::CsvLog;
        let mut table = COLUMNS.to_vec();
        let at = table.len() - 6;
        table.insert(
            at,
            Group {
                names: Names::List(&["extra_a_m", "extra_b_m"]),
                unit: "m",
                kind: Kind::Number,
                presence: Presence::When(|r| r.has_imu),
                write: |w, o| {
                    o[0] = w.record.t * 2.0;
                    o[1] = -w.record.residual;
                },
                place: Place::Kept,
            },
        );
        let table: &'static [Group] = table.leak();
        let dir = tempfile::tempdir().unwrap();
        let write = |name: &str, has_imu: bool| {
            let path = dir.path().join(name);
            let mut r = TickRecord {
                has_imu,
                ..TickRecord::default()
            };
            let mut log = CsvLog::open_table(table, &path, &r, Asked::default()).unwrap();
            for k in 0..5 {
                r.tick = k;
                r.t = k as f64 * 1e-3;
                r.residual = k as f64 * 0.25;
                log.row(&r, "", true).unwrap();
            }
            log.writer.flush().unwrap();
            std::fs::read(path).unwrap()
        };
        let bytes = write("with.csv", true);
        let back = RunLog::from_bytes_with(table, &bytes, "with.csv").unwrap();
        let a: Vec<f64> = (0..5).map(|k| k as f64 * 1e-3 * 2.0).collect();
        let b: Vec<f64> = (0..5).map(|k| -(k as f64 * 0.25)).collect();
        assert_eq!(back.column("extra_a_m").unwrap(), a);
        assert_eq!(back.column("extra_b_m").unwrap(), b);
        assert_eq!(back.column("t_s").unwrap()[3], 3.0 * 1e-3);
        // The log's own table reads the file, without the new group.
        let plain = RunLog::from_bytes(&bytes, "with.csv").unwrap();
        assert_eq!((plain.len(), plain.column("extra_a_m")), (5, None));
        // A run whose records lack the group writes none of it, and the
        // extended table still reads its log.
        let bytes = write("without.csv", false);
        assert!(!String::from_utf8_lossy(&bytes).contains("extra_a_m"));
        let back = RunLog::from_bytes_with(table, &bytes, "without.csv").unwrap();
        assert_eq!((back.len(), back.column("extra_a_m")), (5, None));
    }
}

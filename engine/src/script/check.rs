//! The dry run behind `mpscript check`: a program sampled at 1 kHz through
//! IK and every limit of the robot description, without a backend.
//!
//! [`check_program`] runs the program into a [`CheckSink`] that, for each
//! setpoint, checks the pose against every pose limit
//! ([`crate::kinematics::check`]: workspace, solvability, joints, ball-joint
//! pivots), the per-axis velocity and acceleration limits, and the joint
//! speed limit (joint rates from the differential kinematics of the
//! setpoint's twist). It stops at the first violation and says where: the
//! motion time, the script location of the `play` that produced it, the
//! limit and the value.
//!
//! With a [`BudgetConfig`], every setpoint also goes through the
//! controller's feed-forward law ([`super::budget`]): the current each joint
//! needs, its peak and RMS, the ball-joint forces, and a violation (time,
//! script line, joint, needed and available current) where a joint needs
//! more than the description's `limits.current_margin` leaves.

use super::budget::{BudgetConfig, BudgetReport};
use super::lookahead::LookAhead;
pub use super::lookahead::Violation;
use super::program::Program;
use super::ScriptError;
use crate::kinematics::{IkError, Limit, Margins};
use crate::motion::track::TableRow;
use crate::names::SharedTable;
use crate::pose::coord_rates_to_twist;
use crate::robot::{Joints, RobotModel};
use crate::source::{SetpointSink, Stop};
use crate::stream::Setpoint;

/// The smallest margin met and where.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarginAt {
    /// Fraction of the home margin left (1 at home, 0 at the limit).
    pub fraction: f64,
    /// The limit.
    pub limit: Limit,
    /// The margin in the limit's unit (m or rad).
    pub margin: f64,
    /// Program time (s).
    pub t: f64,
    /// Origin id of the setpoint.
    pub origin: u32,
}

/// The longest the script computed between two setpoints (wall time).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ComputeStretch {
    /// Wall-clock seconds between the setpoint before and the one after.
    pub seconds: f64,
    /// Program time of the setpoint it ended with (s).
    pub t: f64,
    /// Origin id of that setpoint.
    pub origin: u32,
}

/// What a dry run found.
#[derive(Clone, Debug, Default)]
pub struct CheckReport {
    /// Setpoints checked.
    pub setpoints: u64,
    /// Program duration (s).
    pub duration: f64,
    /// Per-axis (min, max) of the pose relative to home (m, rad).
    pub range: [(f64, f64); 6],
    /// Peak linear speed (m/s), angular speed (rad/s).
    pub peak_speed: (f64, f64),
    /// Peak linear acceleration (m/s²) and Euler-angle acceleration norm (rad/s²).
    pub peak_accel: (f64, f64),
    /// Peak joint speed (rad/s), its joint and time.
    pub peak_joint_speed: (f64, usize, f64),
    /// Smallest margin to a limit.
    pub smallest: Option<MarginAt>,
    /// The first violation, if any.
    pub violation: Option<Violation>,
    /// Every setpoint, when asked for.
    pub samples: Vec<Setpoint>,
    /// Origin table, to name `smallest.origin`.
    pub origins: Vec<String>,
    /// Label table, to name a setpoint's segment.
    pub labels: Vec<String>,
    /// The motor-current budget, when asked for.
    pub budget: Option<BudgetReport>,
    /// The current each joint needs at every kept setpoint (A; with `samples`).
    pub currents: Vec<Joints>,
    /// The longest stretch the script computed without producing a
    /// setpoint, after its first (a real-time run streams meanwhile from
    /// what it buffered ahead; `run`'s buffer is its `--ring`).
    pub longest_compute: Option<ComputeStretch>,
    /// The motion went on beyond this many seconds, where the check ended
    /// ([`check_program_until`]): the report covers its first `horizon`
    /// seconds (`duration`).
    pub horizon: Option<f64>,
}

/// Checks every setpoint against the robot's limits ([`LookAhead`]) and
/// keeps the figures of the report.
pub struct CheckSink {
    look: LookAhead,
    keep: bool,
    /// The currents of the last setpoint budgeted (repeated by a held stretch).
    last_current: Joints,
    /// When the last setpoint was taken (the script's compute stretches).
    last_taken: Option<std::time::Instant>,
    /// Sample period (s).
    dt: f64,
    /// The last setpoint checked: the one at `horizon` (s) or before it.
    horizon: f64,
    /// The report so far.
    pub report: CheckReport,
}

fn norm3(a: &[f64]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

fn home_margin(h: &Margins, l: Limit) -> f64 {
    match l {
        Limit::Joint(j) => h.joint[j.index()],
        Limit::Pivot(leg) => h.pivot[leg.index()],
        Limit::Reach(leg) => h.reach[leg.index()],
        Limit::Workspace(a) => h.workspace[a],
    }
}

/// A limit in words.
pub fn limit_name(l: Limit) -> String {
    match l {
        Limit::Joint(j) => format!("joint {j} range"),
        Limit::Pivot(c) => format!("ball-joint pivot at corner {}", c.name()),
        Limit::Reach(leg) => format!("reach of leg {}", leg.name()),
        Limit::Workspace(a) => format!("workspace along {}", crate::pose::AXES[a]),
    }
}

impl CheckSink {
    /// A sink checking against `model` (with its payload), budgeting the
    /// current by `budget` if given; `keep` keeps every setpoint (for `--dump`).
    pub fn new(
        model: &RobotModel,
        origins: SharedTable,
        labels: SharedTable,
        budget: Option<BudgetConfig>,
        keep: bool,
    ) -> Result<Self, IkError> {
        Ok(CheckSink {
            look: LookAhead::new(model, budget)?.with_names(origins, labels),
            keep,
            last_current: [0.0; 12],
            last_taken: None,
            dt: 1.0 / crate::source::ProducerConfig::default().rate_hz,
            horizon: f64::INFINITY,
            report: CheckReport {
                range: [(f64::INFINITY, f64::NEG_INFINITY); 6],
                ..CheckReport::default()
            },
        })
    }

    /// Check the motion up to `seconds` only; the program is stopped at the
    /// first setpoint after it ([`CheckReport::horizon`]).
    pub fn with_horizon(mut self, seconds: f64) -> Self {
        self.horizon = seconds;
        self
    }

    /// Sample `k` (at `k·dt`) lies beyond the horizon: the check ends there.
    fn beyond_horizon(&mut self, k: u64) -> bool {
        let beyond = k as f64 * self.dt > self.horizon + 1e-9;
        if beyond {
            self.report.horizon = Some(self.horizon);
        }
        beyond
    }

    /// [`SetpointSink::refused_in_table`]: the violation names the table's
    /// row beside the script's line.
    fn name_the_row(&mut self, why: String, row: &TableRow) -> String {
        let Some(v) = self.report.violation.as_mut() else {
            return format!("{why} ({row})");
        };
        let place = if v.origin.is_empty() {
            row.to_string()
        } else {
            format!("{}, {row}", v.origin)
        };
        v.message = v
            .message
            .replacen(&format!("({})", v.origin), &format!("({place})"), 1);
        v.origin = place;
        v.message.clone()
    }
}

impl SetpointSink for CheckSink {
    fn dry_run(&self) -> bool {
        true
    }

    fn refused_in_table(&mut self, why: String, row: &TableRow) -> String {
        self.name_the_row(why, row)
    }

    /// The first three samples of a constant stretch are checked in full
    /// (their backward differences reach back before it); every later one
    /// is the third again (same pose, all differences zero), so it is only
    /// counted.
    fn push_held(&mut self, sp: Setpoint, k0: u64, dt: f64, n: u64) -> Result<(), Stop> {
        let full = n.min(3);
        for i in 0..full {
            self.push(Setpoint {
                t: (k0 + i) as f64 * dt,
                ..sp
            })?;
        }
        // The samples up to the horizon, then the one after it.
        let last = (self.horizon / dt + 1e-9).floor();
        let (n, beyond) = match last < (k0 + n) as f64 - 1.0 {
            true => ((last as u64 + 1).saturating_sub(k0).max(full), true),
            false => (n, false),
        };
        if n > full {
            let r = &mut self.report;
            if self.keep {
                r.samples.extend((full..n).map(|i| Setpoint {
                    t: (k0 + i) as f64 * dt,
                    ..sp
                }));
            }
            r.setpoints += n - full;
            r.duration = (k0 + n - 1) as f64 * dt;
            if let Some(b) = self.look.budget_mut() {
                b.repeat(&self.last_current, n - full);
                if self.keep {
                    r.currents
                        .extend(std::iter::repeat_n(self.last_current, (n - full) as usize));
                }
            }
        }
        if beyond && self.beyond_horizon(k0 + n) {
            return Err(Stop::Requested);
        }
        Ok(())
    }

    fn push(&mut self, sp: Setpoint) -> Result<(), Stop> {
        if self.beyond_horizon((sp.t / self.dt).round() as u64) {
            return Err(Stop::Requested);
        }
        if let Some(then) = self.last_taken {
            let seconds = then.elapsed().as_secs_f64();
            if self
                .report
                .longest_compute
                .is_none_or(|c| seconds > c.seconds)
            {
                self.report.longest_compute = Some(ComputeStretch {
                    seconds,
                    t: sp.t,
                    origin: sp.origin,
                });
            }
        }
        let r = self.check_setpoint(sp);
        self.last_taken = Some(std::time::Instant::now());
        r
    }
}

impl CheckSink {
    /// [`SetpointSink::push`]'s checks of one setpoint: the figures of the
    /// report, then [`LookAhead::check`].
    fn check_setpoint(&mut self, sp: Setpoint) -> Result<(), Stop> {
        let r = &mut self.report;
        r.setpoints += 1;
        r.duration = sp.t;
        if self.keep {
            r.samples.push(sp);
        }
        for i in 0..6 {
            r.range[i].0 = r.range[i].0.min(sp.state.p[i]);
            r.range[i].1 = r.range[i].1.max(sp.state.p[i]);
        }
        let twist = coord_rates_to_twist(&sp.state.p, &sp.state.v);
        r.peak_speed.0 = r.peak_speed.0.max(norm3(&twist[..3]));
        r.peak_speed.1 = r.peak_speed.1.max(norm3(&twist[3..]));
        r.peak_accel.0 = r.peak_accel.0.max(norm3(&sp.state.a[..3]));
        r.peak_accel.1 = r.peak_accel.1.max(norm3(&sp.state.a[3..]));
        let c = match self.look.check(&sp) {
            Ok(c) => c,
            Err(v) => {
                let message = v.message.clone();
                self.report.violation = Some(v);
                return Err(Stop::Refused(message));
            }
        };
        let r = &mut self.report;
        let m = c.margins;
        let h = home_margin(self.look.home_margins(), m.smallest);
        let fraction = if h > 0.0 { m.margin / h } else { m.margin };
        if r.smallest.is_none_or(|s| fraction < s.fraction) {
            r.smallest = Some(MarginAt {
                fraction,
                limit: m.smallest,
                margin: m.margin,
                t: sp.t,
                origin: sp.origin,
            });
        }
        if c.joint_speed.0 > r.peak_joint_speed.0 {
            r.peak_joint_speed = (c.joint_speed.0, c.joint_speed.1, sp.t);
        }
        if let Some(i) = c.current {
            self.last_current = i;
            if self.keep {
                r.currents.push(i);
            }
        }
        Ok(())
    }
}

/// Run `program` through a [`CheckSink`]. `Ok` holds the report (with
/// `violation` set when a limit was broken); `Err` a script error.
pub fn check_program(
    program: &mut Program,
    model: &RobotModel,
    budget: Option<BudgetConfig>,
    keep: bool,
) -> Result<CheckReport, ScriptError> {
    check_program_until(program, model, budget, keep, f64::INFINITY)
}

/// [`check_program`] of the motion's first `horizon` seconds: a program
/// that plays on beyond them (an open-ended `loop { play(...) }`) is
/// stopped there, and its report says so ([`CheckReport::horizon`]).
pub fn check_program_until(
    program: &mut Program,
    model: &RobotModel,
    budget: Option<BudgetConfig>,
    keep: bool,
    horizon: f64,
) -> Result<CheckReport, ScriptError> {
    let sink = CheckSink::new(model, program.origins(), program.labels(), budget, keep)
        .map_err(|e| {
            ScriptError::new(
                super::ErrorKind::Refused,
                program.file(),
                format!("home is not reachable: {e}"),
            )
        })?
        .with_horizon(horizon);
    // On a thread with the run's script stack: what passes here cannot
    // overflow the run's script thread.
    let (sink, r) = std::thread::scope(|sc| {
        std::thread::Builder::new()
            .name("mpscript-check".into())
            .stack_size(super::host::SCRIPT_STACK)
            .spawn_scoped(sc, || program.run(sink))
            .map(|h| h.join())
    })
    .map_err(|e| {
        ScriptError::new(
            super::ErrorKind::Runtime,
            program.file(),
            format!("cannot start the dry run: {e}"),
        )
    })?
    .unwrap_or_else(|p| std::panic::resume_unwind(p));
    let mut report = sink.report;
    report.budget = sink.look.into_budget_report();
    report.origins = program
        .origins()
        .lock()
        .map(|o| o.names().to_vec())
        .unwrap_or_default();
    report.labels = program
        .labels()
        .lock()
        .map(|o| o.names().to_vec())
        .unwrap_or_default();
    match r {
        Ok(_) => Ok(report),
        Err(_) if report.violation.is_some() || report.horizon.is_some() => Ok(report),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::script::ScriptConfig;

    fn check(src: &str) -> CheckReport {
        let mut p = Program::compile("check.rhai", src, ScriptConfig::default()).unwrap();
        check_program(&mut p, &RobotModel::default_model(), None, false).unwrap()
    }

    #[test]
    fn reachable_sine_passes_with_figures() {
        let r = check("play(sine(#{ axis: \"z\", amplitude: 20, freq: 2, duration: 3 }));");
        assert!(r.violation.is_none(), "{:?}", r.violation);
        assert_eq!(r.setpoints, 3001);
        assert!((r.range[2].1 - 0.02).abs() < 1e-6 && (r.range[2].0 + 0.02).abs() < 1e-6);
        let w = 4.0 * std::f64::consts::PI;
        assert!(
            (r.peak_speed.0 - 0.02 * w).abs() < 1e-3,
            "{:?}",
            r.peak_speed
        );
        assert!(r.peak_joint_speed.0 > 0.0);
        let s = r.smallest.unwrap();
        assert!(s.fraction > 0.0 && s.fraction < 1.0);
    }

    #[test]
    fn out_of_reach_pose_is_located() {
        let src = "play(hold(1));\nplay(move_to(pose(#{ z: 200 }), 2));\n";
        let r = check(src);
        let v = r.violation.expect("a violation");
        assert_eq!(v.origin, "check.rhai:2:1");
        assert!(v.t > 1.0 && v.t < 3.2, "{}", v.t);
        assert_eq!(
            v.message,
            "pose at t = 1.929 s (check.rhai:2:1) is out of reach: the ball joint at platform corner HL would pivot 30.1°, beyond its 30.0° maximum: reduce the height change (z)"
        );
    }
}

//! The look-ahead: one setpoint at a time through every check of the dry
//! run, before it enters the ring.
//!
//! [`LookAhead::check`] takes a [`Setpoint`] and answers with what it found
//! ([`Checked`]: the margins, the joint speed, the current) or the first
//! limit it breaks, as a [`Violation`] whose message is the dry run's (the
//! motion time, the script location, the limit, the value and what to
//! change). The checks, in order:
//!
//! 1. the pose: workspace, solvability, joints, ball-joint pivots
//!    ([`crate::kinematics::check`]);
//! 2. the setpoint's own velocity and acceleration per axis
//!    (`limits.velocity`, `limits.acceleration`);
//! 3. the sampled motion's rates by backward differences, as the control
//!    thread's safety filter sees them: velocity, acceleration, jerk, and
//!    whether the jerk limit can still hold the velocity within its limit;
//! 4. the joint speed (the differential kinematics of the setpoint's twist);
//! 5. the motor-current budget ([`super::budget`]), when given one.
//!
//! It keeps the last three poses it accepted; a gap in time since the last
//! one is a stretch held at that pose (a sampler hands a `hold` over at
//! once). It knows no script language: the dry run ([`super::check`]), the
//! run's script thread ([`LookAheadSink`]) and the prompt's live engine
//! ([`crate::live`]) use it alike, and so can any source of setpoints that
//! names its origins and labels in [`SharedTable`]s.
//!
//! ```
//! use engine::robot::RobotModel;
//! use engine::script::lookahead::LookAhead;
//! use engine::stream::Setpoint;
//! let model = RobotModel::default_model();
//! let mut look = LookAhead::new(&model, None).unwrap();
//! let mut sp = Setpoint::default();
//! assert!(look.check(&sp).is_ok());
//! sp.t = 0.001;
//! sp.state.p[2] = 0.010; // 10 mm in one sample: 10 m/s
//! let v = look.check(&sp).unwrap_err();
//! assert!(v.message.starts_with("pose at t = 0.001 s"), "{}", v.message);
//! assert!(v.message.contains("beyond its velocity limit"), "{}", v.message);
//! ```
//!
//! Its cost per setpoint is in docs/engine.md (`cargo bench -p
//! mpscript-engine --bench lookahead`).

use super::budget::{Budget, BudgetConfig, BudgetReport};
use crate::filter::velocity_in_reach;
use crate::kinematics::{self, IkError, Margins};
use crate::names::SharedTable;
use crate::pose::{coord_rates_to_twist, Pose, AXES};
use crate::robot::{Joint, Joints, RobotModel};
use crate::source::{ProducerConfig, RingSink, SetpointSink, Stop};
use crate::stream::Setpoint;

/// The first limit a motion breaks.
#[derive(Clone, Debug, PartialEq)]
pub struct Violation {
    /// Program time (s).
    pub t: f64,
    /// Script location of the `play` (`file:line:col`).
    pub origin: String,
    /// The limit, the value and what to change.
    pub message: String,
}

/// Where a [`LookAhead`] is in the stream ([`LookAhead::snapshot`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Snapshot {
    history: [[f64; 6]; 3],
    last_t: Option<f64>,
}

/// What one accepted setpoint was found to need.
#[derive(Clone, Copy, Debug)]
pub struct Checked {
    /// Its margins to every pose limit.
    pub margins: Margins,
    /// Its twist (m/s, rad/s).
    pub twist: [f64; 6],
    /// Its fastest joint: |q̇| (rad/s) and the joint (robot order).
    pub joint_speed: (f64, usize),
    /// The current each joint needs (A), with a budget.
    pub current: Option<Joints>,
}

/// Checks setpoints, one after the other, against every limit of a robot.
#[derive(Clone)]
pub struct LookAhead {
    model: RobotModel,
    home_margins: Margins,
    budget: Option<Budget>,
    origins: Option<SharedTable>,
    labels: Option<SharedTable>,
    /// The last three accepted poses, newest first (start: at rest at home).
    history: [[f64; 6]; 3],
    /// Time of the last accepted setpoint (s).
    last_t: Option<f64>,
    /// Sample period (s).
    dt: f64,
}

impl LookAhead {
    /// A look-ahead against `model` (with its payload), budgeting the
    /// current by `budget` if given, starting at rest at home. `Err` when
    /// home itself is out of reach.
    pub fn new(model: &RobotModel, budget: Option<BudgetConfig>) -> Result<Self, IkError> {
        let home_margins = kinematics::check(model, &model.home)?;
        Ok(LookAhead {
            model: model.clone(),
            home_margins,
            budget: budget.map(|c| Budget::new(model, c)),
            origins: None,
            labels: None,
            history: [[0.0; 6]; 3],
            last_t: None,
            dt: 1.0 / ProducerConfig::default().rate_hz,
        })
    }

    /// Name origins and labels in messages from these tables.
    pub fn with_names(mut self, origins: SharedTable, labels: SharedTable) -> Self {
        self.origins = Some(origins);
        self.labels = Some(labels);
        self
    }

    /// The robot it checks against.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// The home margins (each limit's margin at home).
    pub fn home_margins(&self) -> &Margins {
        &self.home_margins
    }

    /// The budget, when it has one.
    pub fn budget_mut(&mut self) -> Option<&mut Budget> {
        self.budget.as_mut()
    }

    /// What the budget found so far.
    pub fn into_budget_report(self) -> Option<BudgetReport> {
        self.budget.map(|b| b.report)
    }

    /// The stream went on with `sp` unchecked (a stop ramp, an idle mark
    /// made by the source itself): take it as the last setpoint.
    pub fn follow(&mut self, sp: &Setpoint) {
        self.fill_gap(sp.t);
        self.accept(sp);
    }

    /// The platform rests at `p` (m, rad, relative to home), moved there
    /// by something else (a jog): the next setpoint continues from rest.
    pub fn rest_at(&mut self, p: [f64; 6]) {
        self.history = [p; 3];
        self.last_t = None;
    }

    /// Where it is in the stream, to [`restore`](Self::restore) after
    /// checking a stretch that is not pushed yet.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            history: self.history,
            last_t: self.last_t,
        }
    }

    /// Back to where [`snapshot`](Self::snapshot) was taken.
    pub fn restore(&mut self, s: Snapshot) {
        self.history = s.history;
        self.last_t = s.last_t;
    }

    /// Sample period (s).
    pub fn period(&self) -> f64 {
        self.dt
    }

    fn accept(&mut self, sp: &Setpoint) {
        let [p1, p2, _] = self.history;
        self.history = [sp.state.p, p1, p2];
        self.last_t = Some(sp.t);
    }

    /// A gap in time since the last accepted setpoint: the samples in it
    /// held its pose.
    fn fill_gap(&mut self, t: f64) {
        let Some(last) = self.last_t else { return };
        let missing = ((t - last) / self.dt).round() as i64 - 1;
        for _ in 0..missing.clamp(0, 3) {
            let [p1, p2, _] = self.history;
            self.history = [p1, p1, p2];
        }
    }

    /// The dry run's message for `sp`: `pose at t = … s (origin) what`.
    fn violation(&self, sp: &Setpoint, what: String) -> Violation {
        let origin = self
            .origins
            .as_ref()
            .and_then(|o| o.lock().ok().map(|o| o.name(sp.origin).to_string()))
            .unwrap_or_default();
        let message = format!("pose at t = {:.3} s ({origin}) {what}", sp.t);
        Violation {
            t: sp.t,
            origin,
            message,
        }
    }

    /// Check `sp` against every limit. `Ok` takes it as the last setpoint
    /// (the next one's rates are reckoned from it); `Err` leaves the
    /// look-ahead as it was.
    pub fn check(&mut self, sp: &Setpoint) -> Result<Checked, Violation> {
        let saved = (self.history, self.last_t);
        self.fill_gap(sp.t);
        match self.check_limits(sp) {
            Ok(c) => {
                self.accept(sp);
                Ok(c)
            }
            Err(Broken(what)) => {
                (self.history, self.last_t) = saved;
                Err(self.violation(sp, what))
            }
        }
    }

    /// The checks of [`check`](Self::check); `Err` says what is broken.
    fn check_limits(&mut self, sp: &Setpoint) -> Result<Checked, Broken> {
        let pose = Pose::from_relative(&self.model.home, sp.state.p);
        let margins = kinematics::check(&self.model, &pose)
            .map_err(|e| Broken(format!("is out of reach: {e}")))?;
        self.setpoint_rates(sp)?;
        self.sampled_rates(sp)?;
        // `check` has verified every limit of this pose: solve once more for q.
        let q = kinematics::inverse_unchecked(&self.model, &pose)
            .map_err(|e| Broken(format!("is out of reach: {e}")))?;
        let twist = coord_rates_to_twist(&sp.state.p, &sp.state.v);
        let qd = kinematics::joint_velocities(&self.model, &pose, &q, &twist);
        let mut joint_speed = (0.0, 0);
        for (j, v) in qd.iter().enumerate() {
            if v.abs() > joint_speed.0 {
                joint_speed = (v.abs(), j);
            }
        }
        if joint_speed.0 > self.model.joint_speed_max {
            return Err(Broken(format!(
                "needs joint {} to turn at {:.1} rad/s, beyond its limit {:.1} rad/s: slow the motion down",
                Joint::from_index(joint_speed.1),
                joint_speed.0,
                self.model.joint_speed_max
            )));
        }
        let current = self.budget_current(sp, &pose, &q)?;
        Ok(Checked {
            margins,
            twist,
            joint_speed,
            current,
        })
    }

    /// The setpoint's own velocity and acceleration per axis.
    fn setpoint_rates(&self, sp: &Setpoint) -> Result<(), Broken> {
        let lim = self.model.limits;
        for (i, axis) in AXES.iter().enumerate() {
            let (unit, k) = unit_of(i);
            if sp.state.v[i].abs() > lim.velocity[i] {
                return Err(Broken(format!(
                    "moves {} at {:.1} {unit}/s, beyond its velocity limit {:.1} {unit}/s: lower the amplitude or the frequency",
                    axis,
                    sp.state.v[i].abs() * k,
                    lim.velocity[i] * k
                )));
            }
            if sp.state.a[i].abs() > lim.acceleration[i] {
                return Err(Broken(format!(
                    "accelerates {} at {:.0} {unit}/s², beyond its acceleration limit {:.0} {unit}/s²: lower the amplitude or the frequency",
                    axis,
                    sp.state.a[i].abs() * k,
                    lim.acceleration[i] * k
                )));
            }
        }
        Ok(())
    }

    /// The sampled motion's rates by backward differences, as the control
    /// thread's safety filter sees them: velocity `(p − p₁)/dt`, its change
    /// per sample against `acceleration·dt`, and the change of that against
    /// `jerk·dt` (`limits.velocity`, `acceleration`, `jerk`), and whether
    /// the jerk limit can still keep the velocity within its limit
    /// ([`velocity_in_reach`]). A setpoint stream that passes is one the
    /// filter passes unaltered; a step or a one-sample spike is refused
    /// here with the rate it needs.
    fn sampled_rates(&self, sp: &Setpoint) -> Result<(), Broken> {
        let lim = self.model.limits;
        let dt = self.dt;
        let [p1, p2, p3] = self.history;
        for i in 0..6 {
            let v = (sp.state.p[i] - p1[i]) / dt;
            let v1 = (p1[i] - p2[i]) / dt;
            let v2 = (p2[i] - p3[i]) / dt;
            let (dv, dv1) = (v - v1, v1 - v2);
            let (unit, k) = unit_of(i);
            let axis = AXES[i];
            if v.abs() > lim.velocity[i] {
                return Err(Broken(format!(
                    "moves {axis} by {:.3} {unit} in one sample: that needs {:.0} {unit}/s, beyond its velocity limit {:.0} {unit}/s: a step or a move too short for its distance; give it more time",
                    (sp.state.p[i] - p1[i]) * k,
                    v.abs() * k,
                    lim.velocity[i] * k
                )));
            } else if dv.abs() > lim.acceleration[i] * dt {
                return Err(Broken(format!(
                    "changes the speed of {axis} by {:.1} {unit}/s in one sample: that needs {:.0} {unit}/s², beyond its acceleration limit {:.0} {unit}/s²: a step or a sudden start; make the motion smoother or slower",
                    dv.abs() * k,
                    dv.abs() / dt * k,
                    lim.acceleration[i] * k
                )));
            } else if (dv - dv1).abs() / dt > lim.jerk[i] * dt {
                return Err(Broken(format!(
                    "changes the acceleration of {axis} by {:.0} {unit}/s² in one sample: that needs a jerk of {:.3e} {unit}/s³, beyond its jerk limit {:.3e} {unit}/s³: a step, a one-sample spike or an abrupt start; make the motion smoother (a longer move, a ramp)",
                    (dv - dv1).abs() / dt * k,
                    (dv - dv1).abs() / (dt * dt) * k,
                    lim.jerk[i] * k
                )));
            } else if !velocity_in_reach(v, dv / dt, lim.velocity[i], lim.jerk[i], dt) {
                return Err(Broken(format!(
                    "accelerates {axis} at {:.0} {unit}/s² at {:.0} {unit}/s: slowing down before its velocity limit {:.0} {unit}/s needs a jerk beyond its jerk limit {:.3e} {unit}/s³; accelerate more gently near top speed, or give the move more time",
                    dv.abs() / dt * k,
                    v.abs() * k,
                    lim.velocity[i] * k,
                    lim.jerk[i] * k
                )));
            }
        }
        Ok(())
    }

    /// The current setpoint `sp` needs (at its IK joints `q`), into the budget.
    fn budget_current(
        &mut self,
        sp: &Setpoint,
        pose: &Pose,
        q: &Joints,
    ) -> Result<Option<Joints>, Broken> {
        let Some(b) = &mut self.budget else {
            return Ok(None);
        };
        let jq = kinematics::jacobian(&self.model, pose, q);
        match b.sample(&sp.state, q, &jq, sp.t, sp.label, sp.origin, 1) {
            Ok(i) => Ok(Some(i)),
            Err(e) => {
                let c = b.report.config;
                let segment = self
                    .labels
                    .as_ref()
                    .and_then(|l| {
                        l.lock()
                            .ok()
                            .map(|l| l.name(u32::from(sp.label)).to_string())
                    })
                    .filter(|s| !s.is_empty())
                    .map(|s| format!(" in segment \"{s}\""))
                    .unwrap_or_default();
                Err(Broken(format!(
                    "needs {:.2} A on joint {}{segment}, beyond the {:.2} A available (the {:.2} A current limit less the {:.0} % kept free by `[limits] current_margin`): make the motion slower or smaller, or lighten the payload",
                    e.need,
                    Joint::from_index(e.joint),
                    e.available,
                    c.i_max,
                    c.margin * 100.0
                )))
            }
        }
    }
}

/// A limit a setpoint breaks: the limit, the value and what to change (the
/// tail of a [`Violation`]'s message).
#[derive(Debug)]
struct Broken(String);

/// The display unit of axis `i` and its factor from SI.
fn unit_of(i: usize) -> (&'static str, f64) {
    if i < 3 {
        ("mm", 1e3)
    } else {
        ("deg", 180.0 / std::f64::consts::PI)
    }
}

/// The run's ring behind a look-ahead: every setpoint the script thread
/// produces is checked before it enters the ring, which holds the next
/// seconds of motion (`run --ring`, 2 s). A setpoint that breaks a limit is
/// refused while what is queued ahead of it still plays: the program ends
/// there, and the control thread stops smoothly at the last good setpoint
/// once the ring has run dry — or sooner, short of a limit, where a stop
/// from a queued setpoint would cross one (the control thread brakes ahead
/// from the refusal on, [`Signals::brake_ahead`](crate::signals::Signals::brake_ahead)).
pub struct LookAheadSink {
    ring: RingSink,
    look: LookAhead,
    refusal: Option<Refusal>,
}

/// A setpoint the look-ahead refused, and how far ahead of the platform.
#[derive(Clone, Debug, PartialEq)]
pub struct Refusal {
    /// What it breaks, in the dry run's words.
    pub violation: Violation,
    /// Motion queued in the ring ahead of it when it was refused (s): how
    /// long before it would have played.
    pub ahead: f64,
}

impl LookAheadSink {
    /// `ring` behind `look`.
    pub fn new(ring: RingSink, look: LookAhead) -> Self {
        LookAheadSink {
            ring,
            look,
            refusal: None,
        }
    }

    /// The setpoint refused, if one was.
    pub fn refusal(&self) -> Option<&Refusal> {
        self.refusal.as_ref()
    }
}

impl SetpointSink for LookAheadSink {
    fn push(&mut self, sp: Setpoint) -> Result<(), Stop> {
        if self.ring.stopping() {
            return Err(Stop::Requested);
        }
        if let Err(violation) = self.look.check(&sp) {
            let ahead = self.ring.queued() as f64 * self.look.dt;
            let message = violation.message.clone();
            self.refusal = Some(Refusal { violation, ahead });
            // What is queued plays on; where braking from it would cross a
            // limit, the control thread stops short of it.
            self.ring.brake_ahead();
            return Err(Stop::Refused(message));
        }
        self.ring.push(sp).map_err(|_| Stop::Requested)
    }

    fn queued(&self) -> Option<usize> {
        Some(self.ring.queued())
    }

    fn brake_ahead(&mut self) {
        self.ring.brake_ahead();
    }

    fn next_take(&self) -> Option<u64> {
        SetpointSink::next_take(&self.ring)
    }

    fn underruns(&self) -> Option<u64> {
        SetpointSink::underruns(&self.ring)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(t: f64, z: f64) -> Setpoint {
        let mut sp = Setpoint {
            t,
            ..Setpoint::default()
        };
        sp.state.p[2] = z;
        sp
    }

    /// A refused setpoint leaves the look-ahead as it was: the same stream
    /// without it goes on as if it had never come.
    #[test]
    fn a_refusal_leaves_the_history_untouched() {
        let model = RobotModel::default_model();
        let mut look = LookAhead::new(&model, None).unwrap();
        look.check(&at(0.0, 0.0)).unwrap();
        let v = look.check(&at(0.001, 0.01)).unwrap_err();
        assert!(v.message.contains("velocity limit"), "{}", v.message);
        assert_eq!(look.history, [[0.0; 6]; 3]);
        assert_eq!(look.last_t, Some(0.0));
        look.check(&at(0.001, 0.0)).unwrap();
    }

    /// A gap is a stretch held at the last pose: the step out of it is
    /// reckoned from rest there, not from the motion before it.
    #[test]
    fn a_gap_in_time_is_a_hold_at_the_last_pose() {
        let model = RobotModel::default_model();
        // Accelerating gently up to t = 2 ms, then held there until 10 ms.
        let mut slow = LookAhead::new(&model, None).unwrap();
        for k in 0..3 {
            let mut sp = at(k as f64 * 1e-3, 0.0);
            sp.state.p[2] = 1e-7 * (k * k) as f64;
            slow.check(&sp).unwrap();
        }
        let held = slow.history[0];
        slow.check(&at(0.010, held[2])).unwrap();
        assert_eq!(slow.history, [held; 3], "three samples at the held pose");
    }
}

//! The [`Controller`]: the run's state, the tick's stages in order, and
//! the stages after the take (filter, brake-ahead, the tick's own
//! profiles, IK, dynamics, write, estimate, tare, record). The take stage
//! is in `take.rs`, the states and their transitions in `state.rs`.

use super::config::ControlConfig;
use super::feedforward::feedforward;
use super::stage::{Counters, Stage, StageTimes, TickState};
use super::state::{Event, Flow, Follow};
use super::stop::StopReason;
use crate::backend::{Backend, BackendState, JointCommand};
use crate::dynamics::Dynamics;
use crate::filter::{MinJerkMove, PoseHistory, SafetyFilter, StopRamp};
use crate::jog::JogInput;
use crate::kinematics::{forward, inverse, jacobian, Estimate, IkError};
use crate::log::*;
use crate::pose::{coord_rates_to_twist, Pose, State};
use crate::robot::{Joints, RobotModel, NJ};
use crate::signals::Signals;
use crate::status::{Phase, Status, StatusCell};
use crate::stream::SetpointConsumer;
use crate::tare::{Tare, TareState};
use nalgebra::{SMatrix, SVector};
use std::sync::atomic::Ordering;

/// The control loop's state. Built off the real-time thread; every buffer
/// allocated here.
pub struct Controller {
    pub(super) model: RobotModel,
    pub(super) cfg: ControlConfig,
    /// Where the run is, and how it follows the stream while tracking.
    pub(super) flow: Flow,
    pub(super) filter: SafetyFilter,
    pub(super) state: BackendState,
    pub(super) cmd: JointCommand,
    pub(super) last_q: Joints,
    /// The script's pose of the last setpoint taken (m, rad), with its
    /// coordinate rates (m/s, rad/s) and accelerations (m/s², rad/s²).
    pub(super) target: State,
    /// The mass model of the feed-forward (with the run's payload).
    pub(super) dynamics: Dynamics,
    /// The tare of the home hold at the start.
    pub(super) tare: Tare,
    /// The commanded motion of this tick: pose, rates, accelerations.
    pub(super) motion: State,
    /// The Jacobian `Jq` at the commanded pose (from the IK stage).
    pub(super) jq: SMatrix<f64, 12, 6>,
    /// What the last tick told the loop (not a state of the run): it held
    /// the platform at rest with nothing to play (an idle prompt), so the
    /// loop may sleep instead of spinning to the next
    /// deadline ([`Controller::resting`]), and that tick's lateness is not
    /// a deadline miss.
    pub(super) resting: bool,
    /// The operator's jog command as this loop has read it.
    pub(super) jog_input: JogInput,
    /// What the last tick told the prompt's side (not a state of the run):
    /// a jog was in progress.
    pub(super) jogging: bool,
    /// The commanded poses (the filter's output) of the last three ticks.
    pub(super) sent: PoseHistory,
    /// The poses of the last three setpoints taken from the stream.
    pub(super) seen: PoseHistory,
    pub(super) label: u16,
    pub(super) underrun_ticks: u64,
    /// Underrun ticks of the whole run: how far the motion is behind its schedule.
    pub(super) lag_ticks: u64,
    pub(super) reason: Option<StopReason>,
    pub(super) tick: u64,
    /// Setpoints taken from the stream so far.
    pub(super) taken: u64,
    pub counters: Counters,
    pub stages: StageTimes,
    pub(super) worst_late: f64,
    pub(super) worst_compute: f64,
}

impl Controller {
    /// A controller for `model`; the first tick reads where the robot is.
    pub fn new(model: &RobotModel, cfg: ControlConfig) -> Self {
        let home_q = model.home_joints();
        Controller {
            model: model.clone(),
            cfg,
            flow: Flow::Start,
            filter: SafetyFilter::new(&model.limits, cfg.period, [0.0; 6]),
            state: BackendState::default(),
            cmd: JointCommand::track(home_q, [0.0; NJ], cfg.kp, cfg.kd, cfg.i_max),
            last_q: home_q,
            target: State::default(),
            dynamics: Dynamics::new(model),
            tare: Tare::new(cfg.tare, model.payload.mass),
            motion: State::default(),
            jq: SMatrix::zeros(),
            resting: false,
            jog_input: JogInput::new(&model.limits, cfg.period),
            jogging: false,
            sent: PoseHistory::default(),
            seen: PoseHistory::default(),
            label: 0,
            underrun_ticks: 0,
            lag_ticks: 0,
            reason: None,
            tick: 0,
            taken: 0,
            counters: Counters::default(),
            stages: StageTimes::default(),
            worst_late: 0.0,
            worst_compute: 0.0,
        }
    }

    /// Whether the run is over.
    pub fn done(&self) -> bool {
        matches!(self.flow, Flow::Done)
    }

    /// Why it stopped (None while running).
    pub fn reason(&self) -> Option<StopReason> {
        self.reason
    }

    /// Whether the next tick would take a setpoint from the stream.
    pub fn wants_setpoint(&self) -> bool {
        matches!(self.flow, Flow::Start | Flow::Track(_))
    }

    /// How many setpoints the next tick looks ahead in the stream, when it
    /// decides whether the tare dithers ([`Tare::dither_lookahead`]): under
    /// the virtual clock the loop waits for them (or the script's end), so
    /// the decision does not depend on the two threads' race.
    pub fn wants_lookahead(&self) -> Option<usize> {
        let t = self.tick as f64 * self.cfg.period;
        self.tare.dither_lookahead(t, self.cfg.period)
    }

    /// The duration (s) of the rejoin blend in progress, if one is.
    pub fn rejoin_duration(&self) -> Option<f64> {
        match self.flow.follow() {
            Some(Follow::Rejoin(blend)) => Some(blend.duration()),
            _ => None,
        }
    }

    /// Current phase.
    pub fn phase(&self) -> Phase {
        self.flow.phase()
    }

    /// A smooth stop for `reason` (the first reason given is kept): from a
    /// moving platform, the stop ramp ([`Event::Stop`]).
    ///
    /// # Real-time
    pub(super) fn begin_stop(&mut self, reason: StopReason) {
        if self.reason.is_none() {
            self.reason = Some(reason);
        }
        // A stop, a park or a hold in progress goes on undisturbed (and
        // needs no ramp).
        if self.flow.moving() {
            self.flow = self.flow.on(Event::Stop(self.ramp_from_here()));
        }
    }

    /// A stop ramp from the commanded state, continuing the last commanded
    /// poses without a jerk spike ([`PoseHistory::state`]).
    ///
    /// # Real-time
    pub(super) fn ramp_from_here(&self) -> StopRamp {
        let period = self.cfg.period;
        StopRamp::new(&self.model.limits, period, self.sent.state(period))
    }

    /// Whether the stop ramp from `st` comes to rest at a pose the IK accepts.
    ///
    /// # Real-time
    pub(super) fn rest_in_reach(&self, st: State) -> Result<(), IkError> {
        if st.v.iter().chain(&st.a).all(|x| x.abs() < 1e-12) {
            // At rest: the pose itself goes through the IK this tick.
            return Ok(());
        }
        // From the fastest allowed speed the ramp rests within ~0.2 s.
        let p = StopRamp::new(&self.model.limits, self.cfg.period, st).rest(5_000);
        let rest = Pose::from_relative(&self.model.home, p);
        inverse(&self.model, &rest).map(|_| ())
    }

    /// The immediate safe stop for `reason` (an emergency stop's reason
    /// wins over any other): [`Event::Safe`].
    ///
    /// # Real-time
    pub(super) fn begin_safe(&mut self, reason: StopReason) {
        if self.reason.is_none() || reason == StopReason::EmergencyStop {
            self.reason = Some(reason);
        }
        let ticks = (self.cfg.safe_duration / self.cfg.period).ceil() as u64;
        self.flow = self.flow.on(Event::Safe {
            until: self.tick + ticks,
        });
    }

    /// The stop ramp came to rest: park (with `--park`, away from home),
    /// else the final hold ([`Event::Rested`]).
    ///
    /// # Real-time
    fn rest_after_stop(&mut self) {
        let at = self.filter.state.p;
        let park = (self.cfg.park && MinJerkMove::distance(&at, &[0.0; 6]) > 1e-7).then(|| {
            MinJerkMove::new(
                at,
                [0.0; 6],
                &self.model.limits.park_speed,
                self.cfg.approach_min,
                self.cfg.period,
            )
        });
        let until = self.hold_until();
        self.flow = self.flow.on(Event::Rested { park, until });
    }

    /// The tick the final hold, started now, ends.
    ///
    /// # Real-time
    fn hold_until(&self) -> u64 {
        self.tick + (self.cfg.hold_after / self.cfg.period).ceil() as u64
    }

    /// One control tick, the stages of the module's documentation in order,
    /// each timed ([`Stage`]). `late` is how late the tick started (s).
    ///
    /// # Real-time
    /// No allocation, lock, formatting or blocking.
    pub fn tick(
        &mut self,
        backend: &mut dyn Backend,
        stream: &mut SetpointConsumer,
        signals: &Signals,
        status: &StatusCell,
        late: f64,
    ) -> TickRecord {
        let mut t = TickState::new(self.tick as f64 * self.cfg.period);
        self.signals(signals, late, &mut t);
        self.read(backend, &mut t);
        t.lap(Stage::Read, &mut self.stages);
        self.take(stream, signals, &mut t);
        t.lap(Stage::Take, &mut self.stages);
        self.filter(&mut t);
        self.publish_jog(&signals.jog);
        t.lap(Stage::Filter, &mut self.stages);
        self.brake_ahead(&t);
        t.lap(Stage::BrakeAhead, &mut self.stages);
        // The tick's own profiles (stop ramp, park, hold) are filter work.
        self.profiles(&mut t);
        t.lap(Stage::Filter, &mut self.stages);
        self.ik(&mut t);
        t.lap(Stage::Ik, &mut self.stages);
        self.dynamics(&mut t);
        t.lap(Stage::Dynamics, &mut self.stages);
        self.write(backend, &mut t);
        t.lap(Stage::Write, &mut self.stages);
        let estimate = self.estimate();
        self.tare(signals, &t);
        t.lap(Stage::Estimate, &mut self.stages);
        let rec = self.record(backend, stream, status, estimate, late, &mut t);
        t.lap(Stage::Record, &mut self.stages);

        if self
            .flow
            .tracking_mut()
            .is_some_and(|tr| std::mem::take(&mut tr.ending))
        {
            self.begin_stop(StopReason::EndOfScript);
        }
        self.tick += 1;
        self.counters.ticks = self.tick;
        rec
    }

    /// Deadline accounting and the operator's and threads' signals (timed
    /// with the read stage).
    ///
    /// # Real-time
    fn signals(&mut self, signals: &Signals, late: f64, t: &mut TickState) {
        signals.ticks.store(self.tick, Ordering::Relaxed);
        if signals.brake_ahead.load(Ordering::Relaxed) {
            self.cfg.brake_ahead = true;
        }
        // A tick woken from rest was not paced by the spin: its lateness is
        // the kernel's wake-up, harmless while the platform holds still.
        if !std::mem::take(&mut self.resting) {
            if late > self.cfg.period {
                t.flags.insert(TickFlags::DEADLINE_MISS);
                self.counters.deadline_misses += 1;
            }
            self.worst_late = self.worst_late.max(late);
        }
        let interrupts = signals.interrupts.load(Ordering::Relaxed);
        let estop = signals.estop.load(Ordering::Relaxed);
        if estop || (interrupts >= 2 && !matches!(self.flow, Flow::Done)) {
            self.begin_safe(StopReason::EmergencyStop);
        } else if interrupts == 1 {
            self.begin_stop(StopReason::Interrupted);
        } else if signals.terminate.load(Ordering::Relaxed) != 0 {
            self.begin_stop(StopReason::Terminated {
                signal: signals.terminate.load(Ordering::Relaxed),
            });
        } else if signals.log_failed.load(Ordering::Relaxed) {
            self.begin_stop(StopReason::LogFailed);
        } else if signals.stop.load(Ordering::Relaxed) {
            let r = if signals.script_error.load(Ordering::Relaxed) {
                StopReason::ScriptError
            } else {
                StopReason::Requested
            };
            self.begin_stop(r);
        }
    }

    /// Stage 1: the backend's state; a fault latches safe mode.
    ///
    /// # Real-time
    fn read(&mut self, backend: &mut dyn Backend, t: &mut TickState) {
        if let Err(fault) = backend.read(&mut self.state) {
            t.flags.insert(TickFlags::FAULT);
            self.begin_safe(StopReason::Fault(fault));
        }
        if let Some(fault) = backend.fault() {
            t.flags.insert(TickFlags::FAULT);
            self.begin_safe(StopReason::Fault(fault));
        }
    }

    /// Stage 3: the safety filter follows the goal while tracking.
    ///
    /// # Real-time
    fn filter(&mut self, t: &mut TickState) {
        if let (true, Some(goal)) = (self.flow.tracking(), t.goal) {
            // After poses the tick made up itself, the filter's limits
            // continue what was commanded, to the sample.
            if self.filter.past() != &self.sent {
                self.filter.resume(&self.sent);
            }
            let clamp = self.filter.step(&goal.p);
            if clamp.any() {
                self.counters.clamps += 1;
            }
            t.exact = !clamp.any();
            if clamp.velocity {
                t.flags.insert(TickFlags::CLAMP_VEL);
            }
            if clamp.acceleration {
                t.flags.insert(TickFlags::CLAMP_ACC);
            }
        }
    }

    /// Stage 4 (with `brake_ahead`): a stop from the pose about to be
    /// commanded must end within reach; else brake now (the stop ramp of
    /// [`Controller::profiles`] takes this tick), from the last commanded
    /// state, whose own rest was checked a tick ago (a hold is such a stop
    /// already).
    ///
    /// # Real-time
    /// At most one stop ramp run to rest (≤ 5 000 steps) and one IK.
    fn brake_ahead(&mut self, t: &TickState) {
        if !self.cfg.brake_ahead
            || !matches!(self.flow.follow(), Some(Follow::Stream | Follow::Rejoin(_)))
        {
            return;
        }
        let mut next = self.sent;
        next.push(self.filter.state.p);
        if let Err(error) = self.rest_in_reach(next.state(self.cfg.period)) {
            self.begin_stop(StopReason::LimitAhead {
                error,
                t: t.sp_time,
                origin: t.origin,
            });
        }
    }

    /// The motions the tick makes up itself once it no longer tracks: the
    /// stop ramp, the park move, the final hold.
    ///
    /// # Real-time
    fn profiles(&mut self, t: &mut TickState) {
        match &mut self.flow {
            Flow::Stopping(ramp) => {
                t.flags.insert(TickFlags::STOPPING);
                let at_rest = ramp.step();
                let st = ramp.state;
                self.filter.reset(st);
                if at_rest {
                    self.rest_after_stop();
                }
            }
            Flow::Park(mv) => {
                t.flags.insert(TickFlags::PARK);
                let (st, complete) = mv.step();
                self.filter.reset(st);
                if complete {
                    let until = self.hold_until();
                    self.flow = self.flow.on(Event::Parked { until });
                }
            }
            Flow::Hold { until } => {
                t.flags.insert(TickFlags::HOLD);
                self.filter.state.v = [0.0; 6];
                self.filter.state.a = [0.0; 6];
                if self.tick >= *until {
                    self.flow = self.flow.on(Event::Elapsed);
                }
            }
            _ => {}
        }
        self.sent.push(self.filter.state.p);
        // The commanded motion with its exact derivatives: the goal's own
        // while the filter passed it unchanged, else the filter's or the
        // profile's state.
        self.motion = self.filter.state;
        if let (true, true, Some(goal)) = (t.exact, self.flow.tracking(), t.goal) {
            self.motion.v = goal.v;
            self.motion.a = goal.a;
        }
    }

    /// How far ahead the command is sent (s): `lead_ticks` periods while
    /// the script's motion is tracked, none in the engine's own profiles
    /// (stop ramps, holds, park), whose states are not known ahead.
    fn lead(&self) -> f64 {
        match self.flow {
            Flow::Track(_) => self.cfg.lead_ticks as f64 * self.cfg.period,
            _ => 0.0,
        }
    }

    /// Stage 5: the exact inverse kinematics of the commanded pose with every
    /// limit, and joint velocity references from the Jacobian; a pose the IK
    /// rejects is never commanded (the last good joints are held and the run
    /// stops).
    ///
    /// # Real-time
    fn ik(&mut self, t: &mut TickState) {
        if matches!(self.flow, Flow::Safe { .. }) {
            return;
        }
        let s = crate::lead::ahead(&self.filter.state, self.lead());
        let pose = Pose::from_relative(&self.model.home, s.p);
        match inverse(&self.model, &pose) {
            Ok(q) => {
                self.jq = jacobian(&self.model, &pose, &q);
                let v = if self.cfg.velocity_feedforward {
                    let twist = coord_rates_to_twist(&s.p, &s.v);
                    (self.jq * SVector::<f64, 6>::from(twist)).into()
                } else {
                    [0.0; NJ]
                };
                self.last_q = q;
                self.cmd.q = q;
                self.cmd.v = v;
            }
            Err(error) => {
                // Never command a rejected pose: hold the last good joints.
                t.flags.insert(TickFlags::REJECTED);
                self.counters.rejected += 1;
                self.cmd.q = self.last_q;
                self.cmd.v = [0.0; NJ];
                self.jq = SMatrix::repeat(f64::NAN);
                if matches!(self.flow, Flow::Track(_) | Flow::Approach { .. }) {
                    self.begin_stop(StopReason::Unreachable {
                        error,
                        t: t.sp_time,
                        origin: t.origin,
                    });
                }
            }
        }
    }

    /// Stage 6: the feed-forward current of the commanded motion (see the
    /// module's *Feed-forward*), bounded per joint.
    ///
    /// # Real-time
    /// One inverse dynamics ([`Dynamics::torques_at`]) at the IK's joints and
    /// Jacobian: fixed-size arithmetic only.
    fn dynamics(&mut self, t: &mut TickState) {
        self.cmd.i_ff = [0.0; NJ];
        if matches!(self.flow, Flow::Safe { .. } | Flow::Done)
            || t.flags.intersects(TickFlags::REJECTED)
        {
            return;
        }
        let Some(torques) = feedforward(
            &self.dynamics,
            self.cfg.mode,
            self.cfg.period,
            &crate::lead::ahead(&self.motion, self.lead()),
            &self.cmd.q,
            &self.jq,
        ) else {
            return;
        };
        if !torques.current.iter().all(|i| i.is_finite()) {
            return;
        }
        let bound = self.cfg.feedforward_bound();
        for (out, i) in self.cmd.i_ff.iter_mut().zip(torques.current) {
            if i.abs() > bound {
                t.flags.insert(TickFlags::FF_BOUNDED);
            }
            *out = i.clamp(-bound, bound);
        }
        let ktg = self.model.actuator.torque_per_amp();
        crate::lead::wind_up(
            &mut self.cmd.q,
            &self.cmd.i_ff,
            ktg,
            self.cfg.belt_stiffness,
        );
    }

    /// Stage 7: the joint command (or the safe command) to the backend.
    ///
    /// # Real-time
    fn write(&mut self, backend: &mut dyn Backend, t: &mut TickState) {
        if let Flow::Safe { until } = self.flow {
            t.flags.insert(TickFlags::SAFE);
            backend.safe();
            if self.tick >= until {
                self.flow = self.flow.on(Event::Elapsed);
            }
            return;
        }
        self.cmd.kp = [self.cfg.kp; NJ];
        self.cmd.kd = [self.cfg.kd; NJ];
        self.cmd.i_max = [self.cfg.i_max; NJ];
        if let Err(fault) = backend.write(&self.cmd) {
            t.flags.insert(TickFlags::FAULT);
            self.begin_safe(StopReason::Fault(fault));
        }
    }

    /// Stage 8: the pose from the measured joints (rigid-fit FK).
    ///
    /// # Real-time
    fn estimate(&self) -> Estimate {
        forward(&self.model, &self.state.q)
    }

    /// Stage 8, at the start: the tare, while the target holds home still
    /// (tracking, no fault, no safe mode); its result goes to `signals`
    /// and, with `payload_auto`, into the feed-forward's payload.
    ///
    /// # Real-time
    /// No allocation (see [`Tare::observe`]).
    fn tare(&mut self, signals: &Signals, t: &TickState) {
        if !matches!(self.tare.state(), TareState::Waiting) {
            return;
        }
        let still = self.target.p.iter().all(|x| x.abs() < 1e-9)
            && self.target.v.iter().all(|x| x.abs() < 1e-9)
            && !t.flags.intersects(TickFlags::FAULT | TickFlags::SAFE);
        let at_home = match self.flow {
            // Not started yet: nothing commanded but home.
            Flow::Start => true,
            // The approach to a first pose at home is the encoders'
            // quantum of a move.
            Flow::Track(_) | Flow::Approach { .. } => still,
            _ => false,
        };
        let (q, i) = (self.state.q, self.state.current);
        if let Some(state) = self.tare.observe(&self.dynamics, t.now, at_home, &q, &i) {
            if let (TareState::Done(e), true) = (state, self.cfg.payload_auto) {
                self.dynamics.set_payload_mass(e.mass);
            }
            signals.tare.publish(state);
        }
    }

    /// Stage 9: the tick's [`TickRecord`] and [`Status`] snapshot.
    ///
    /// # Real-time
    fn record(
        &mut self,
        backend: &dyn Backend,
        stream: &SetpointConsumer,
        status: &StatusCell,
        est: Estimate,
        late: f64,
        t: &mut TickState,
    ) -> TickRecord {
        let estimate = est.pose.relative(&self.model.home);
        let applied = backend.applied();
        let saturated = (0..NJ).any(|j| self.state.current[j].abs() >= applied.i_max[j] * 0.999);
        if saturated {
            t.flags.insert(TickFlags::SATURATED);
            self.counters.saturated_ticks += 1;
        }
        let flags = t.flags;
        let (true_pose, has_true) = match self.state.true_pose {
            Some(c) => (Pose::from_coords(c).relative(&self.model.home), true),
            None => ([0.0; 6], false),
        };
        let (imu, has_imu) = match self.state.imu {
            Some(i) => (
                [
                    i.specific_force[0],
                    i.specific_force[1],
                    i.specific_force[2],
                    i.gyro[0],
                    i.gyro[1],
                    i.gyro[2],
                ],
                true,
            ),
            None => ([0.0; 6], false),
        };
        let rec = TickRecord {
            tick: self.tick,
            taken: self.taken,
            t: t.now,
            label: self.label,
            target: self.target.p,
            setpoint: self.filter.state.p,
            q_ref: self.cmd.q,
            i_ff: self.cmd.i_ff,
            q: self.state.q,
            v: self.state.v,
            current: self.state.current,
            estimate,
            residual: est.residual,
            true_pose,
            has_true,
            imu,
            has_imu,
            link: self.state.link,
            has_link: self.state.link.sent > 0 || self.state.link.received > 0,
            flags,
            period_error: late,
            compute: t.start.elapsed().as_secs_f64(),
        };
        self.worst_compute = self.worst_compute.max(rec.compute);
        self.publish_status(&rec, stream, status);
        rec
    }

    /// The tick's [`Status`] snapshot, for the prompt and the live view.
    ///
    /// # Real-time
    fn publish_status(&self, rec: &TickRecord, stream: &SetpointConsumer, status: &StatusCell) {
        status.write(&Status {
            tick: self.tick,
            t: rec.t,
            phase: match self.phase() {
                Phase::Track if rec.flags.intersects(TickFlags::PAUSED) => Phase::Paused,
                p => p,
            },
            target: rec.target,
            setpoint: rec.setpoint,
            estimate: rec.estimate,
            true_pose: rec.true_pose,
            has_true: rec.has_true,
            current: rec.current,
            q: rec.q,
            queued: crate::stream::queued(stream) as u64,
            underruns: self.counters.underruns,
            rejected: self.counters.rejected,
            clamps: self.counters.clamps,
            deadline_misses: self.counters.deadline_misses,
            worst_late: self.worst_late,
            worst_compute: self.worst_compute,
            flags: rec.flags,
            label: rec.label,
        });
    }
}

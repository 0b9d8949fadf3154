//! The 1 kHz control tick: one staged pipeline, the same under the wall clock
//! and the virtual clock.
//!
//! Each [`Controller::tick`] runs, in order, and times each stage:
//!
//! 1. **read** ([`Stage::Read`]) — the backend's state (joint positions,
//!    velocities, currents, …) and the operator's signals;
//! 2. **take** — one setpoint from the pose stream, NaN/inf and the
//!    workspace box checked (an empty stream is an *underrun*, counted; see
//!    *Holding and rejoining* below; held longer than the robot's
//!    `underrun_timeout`, or underruns adding up to `max_lag`, stop the run);
//! 3. **filter** — per-axis velocity and acceleration limited
//!    ([`SafetyFilter`]); during a stop the jerk-limited [`StopRamp`], the
//!    park move or the final hold replace the stream;
//! 4. **brake_ahead** — without a preflight, a stop from the pose about to be
//!    commanded must end within reach, else the motion brakes now;
//! 5. **ik** — exact inverse kinematics of the filtered pose with every limit,
//!    and joint velocity references from the Jacobian; a pose the IK rejects is
//!    never commanded (the last good one is held and the run stops);
//! 6. **write** — the joint command (position, velocity, gains, current limit);
//! 7. **estimate** — the pose from the measured joints (rigid-fit FK);
//! 8. **record** — a fixed-size [`TickRecord`] and the [`Status`] snapshot.
//!
//! Each stage is one method of [`Controller`], billed to its [`Stage`].
//!
//! # Holding and rejoining
//! Every motion the tick makes up itself continues the last three commanded
//! poses through [`PoseHistory::state`], so no seam adds a jerk spike.
//!
//! - **Hold.** When the stream runs dry while tracking (an underrun, flag
//!   `F_UNDERRUN`) or the operator pauses (`F_PAUSED`), the commanded pose
//!   brakes on one jerk-limited [`StopRamp`] (`limits.stop_acceleration`,
//!   `limits.stop_jerk`) from its present state, reaches rest and stays
//!   there for as long as the hold lasts. A stop during a hold (the underrun
//!   timeout, `max_lag`, Ctrl-C, …) is that same ramp going on.
//! - **Rejoin.** When setpoints come back, the offset of the commanded poses
//!   from the stream's (in position, velocity and acceleration) decays to
//!   zero along a quintic ([`Rejoin`]) whose duration keeps the offset within
//!   the stop ramp's acceleration and jerk limits; each tick commands the
//!   stream's pose plus the offset, through the safety filter as usual
//!   (`F_REJOIN`). After the blend the stream passes exactly again. Another
//!   gap during a rejoin starts a new hold from where the pose is.
//!
//! So the commanded jerk is at most `limits.stop_jerk` on top of the script's
//! own (while stream plus offset stay within the filter's limits, which then
//! pass them exactly). In a 10 mm, 2 Hz z motion a stutter of 5–40 ms, or a
//! pause, at speed is rejoined in T = 33–39 ms, the pose at most 1 mm off
//! the stream's (`tests/hold_and_rejoin.rs`); in a 10 Hz motion (39 m/s²,
//! more than the stop ramp's 20 m/s²) in 42–232 ms, up to 40 mm off it.
//! Whatever the hold or the blend commands still passes the IK with every
//! limit (stage 4): a pose it rejects is never sent, and the run stops.
//!
//! # Real-time
//! Nothing reachable from [`Controller::tick`] allocates, locks, formats or
//! blocks; a test with a counting global allocator runs 10 000 ticks and
//! asserts zero allocations (`tests/no_alloc.rs` of this crate).

use crate::backend::{Backend, BackendState, Fault, JointCommand};
use crate::filter::{AxisState, MinJerkMove, PoseHistory, Rejoin, SafetyFilter, StopRamp};
use crate::kinematics::{check_workspace, forward, inverse, joint_velocities, Estimate, IkError};
use crate::log::*;
use crate::pose::{coord_rates_to_twist, Pose};
use crate::robot::{Joints, RobotModel, NJ};
use crate::status::{Phase, Status, StatusCell};
use crate::stream::{take, Setpoint, SetpointConsumer, SP_END};
use std::fmt;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::Instant;

/// One stage of the tick, in pipeline order: every stage is timed under
/// its own name (the summary and the log's stage columns use this list).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    Read,
    Take,
    Filter,
    BrakeAhead,
    Ik,
    Write,
    Estimate,
    Record,
}

impl Stage {
    /// Every stage, in pipeline order.
    pub const ALL: [Stage; 8] = [
        Stage::Read,
        Stage::Take,
        Stage::Filter,
        Stage::BrakeAhead,
        Stage::Ik,
        Stage::Write,
        Stage::Estimate,
        Stage::Record,
    ];
    /// Number of stages.
    pub const COUNT: usize = Stage::ALL.len();

    /// Short name, as in the summary and the log's column names.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Read => "read",
            Stage::Take => "take",
            Stage::Filter => "filter",
            Stage::BrakeAhead => "brake_ahead",
            Stage::Ik => "ik",
            Stage::Write => "write",
            Stage::Estimate => "estimate",
            Stage::Record => "record",
        }
    }
}

/// Why the motion stopped. Small and `Copy`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StopReason {
    /// The script ended.
    EndOfScript,
    /// Ctrl-C.
    Interrupted,
    /// A stop was requested (by the script thread or an operator).
    Requested,
    /// The script failed (its message is with the script thread).
    ScriptError,
    /// The pose stream stayed empty for `ms`.
    Underrun { ms: u32 },
    /// Underruns added up to `ms` over the run: the motion is that far behind its schedule.
    Behind { ms: u32 },
    /// A setpoint the IK or the workspace rejects, at run time `t`, from script location `origin`.
    Unreachable { error: IkError, t: f64, origin: u32 },
    /// Braking from the setpoint of run time `t` would end at a pose the IK
    /// rejects (with brake-ahead): the motion stopped short of the limit.
    LimitAhead { error: IkError, t: f64, origin: u32 },
    /// A setpoint with NaN or infinity.
    NonFinite { t: f64, origin: u32 },
    /// The backend latched a fault.
    Fault(Fault),
    /// Immediate safe stop (second Ctrl-C, `estop`).
    EmergencyStop,
}

impl StopReason {
    /// Whether the run ended as it should (exit status 0).
    pub fn is_clean(&self) -> bool {
        matches!(self, StopReason::EndOfScript | StopReason::Requested)
    }
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StopReason::EndOfScript => write!(f, "end of script"),
            StopReason::Interrupted => write!(f, "interrupted (Ctrl-C): smooth stop"),
            StopReason::Requested => write!(f, "stop requested"),
            StopReason::ScriptError => write!(f, "script error"),
            StopReason::Underrun { ms } => write!(
                f,
                "the script fell behind: no setpoint for {ms} ms (make the script's closures cheaper, or raise limits.underrun_timeout)"
            ),
            StopReason::Behind { ms } => write!(
                f,
                "the script fell behind: the motion ran {ms} ms late in all (its closures are too slow for 1 kHz: simplify them or precompute tables)"
            ),
            StopReason::Unreachable { error, t, .. } => {
                write!(f, "pose at t = {t:.3} s is unreachable: {error}")
            }
            StopReason::LimitAhead { error, t, .. } => write!(
                f,
                "the motion at t = {t:.3} s heads out of reach (a stop from there would end beyond a limit: {error}); it braked short of the limit"
            ),
            StopReason::NonFinite { t, .. } => write!(
                f,
                "the script produced a NaN or infinite pose at t = {t:.3} s"
            ),
            StopReason::Fault(fault) => write!(f, "backend fault: {fault}"),
            StopReason::EmergencyStop => write!(f, "emergency stop: safe mode (damping)"),
        }
    }
}

/// Flags shared between the threads of a run.
#[derive(Debug, Default)]
pub struct Signals {
    /// Ctrl-C count: 1 = smooth stop, 2 = immediate safe stop.
    pub interrupts: AtomicU32,
    /// A smooth stop is requested.
    pub stop: AtomicBool,
    /// The script failed (set with `stop`).
    pub script_error: AtomicBool,
    /// Immediate safe stop.
    pub estop: AtomicBool,
    /// Pause: the control loop stops taking setpoints and brakes to rest;
    /// clearing it resumes the stream where it was.
    pub paused: AtomicBool,
    /// The producer will send no more setpoints.
    pub producer_done: AtomicBool,
    /// The control loop has finished.
    pub control_done: AtomicBool,
}

/// Settings of the control loop.
#[derive(Clone, Copy, Debug)]
pub struct ControlConfig {
    /// Control period (s), typically 0.001.
    pub period: f64,
    /// Joint position gain (N·m/rad).
    pub kp: f64,
    /// Joint velocity gain (N·m·s/rad).
    pub kd: f64,
    /// Current limit (A).
    pub i_max: f64,
    /// Send joint velocity references from the Jacobian (else 0).
    pub velocity_feedforward: bool,
    /// Return home after stopping.
    pub park: bool,
    /// Hold at rest this long before finishing (s).
    pub hold_after: f64,
    /// Shortest approach move to the first pose (s).
    pub approach_min: f64,
    /// Stay in safe mode this long before finishing (s).
    pub safe_duration: f64,
    /// Brake ahead of limits (a run without preflight): before a pose is
    /// commanded, the stop ramp from it must come to rest at a pose the IK
    /// accepts; otherwise the motion stops now, from the previous pose (whose
    /// rest was checked), and ends with [`StopReason::LimitAhead`].
    pub brake_ahead: bool,
}

impl ControlConfig {
    /// Defaults from the robot description.
    pub fn from_model(model: &RobotModel) -> Self {
        ControlConfig {
            period: 1e-3,
            kp: model.gains.kp,
            kd: model.gains.kd,
            i_max: model
                .gains
                .torque_limit
                .map(|t| t / model.actuator.torque_per_amp())
                .unwrap_or(model.actuator.current_limit),
            velocity_feedforward: true,
            park: false,
            hold_after: 0.2,
            approach_min: 0.5,
            safe_duration: 0.5,
            brake_ahead: false,
        }
    }
}

/// Counters of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    pub ticks: u64,
    pub underruns: u64,
    pub clamps: u64,
    pub rejected: u64,
    pub deadline_misses: u64,
    pub saturated_ticks: u64,
}

/// Per-stage timing (s): worst and total, indexed by [`Stage`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    pub max: [f64; Stage::COUNT],
    pub sum: [f64; Stage::COUNT],
}

impl StageTimes {
    /// Worst time of `stage` (s).
    pub fn max(&self, stage: Stage) -> f64 {
        self.max[stage as usize]
    }

    /// Mean time of `stage` over `ticks` (s).
    pub fn mean(&self, stage: Stage, ticks: u64) -> f64 {
        self.sum[stage as usize] / ticks.max(1) as f64
    }

    /// The stage with the worst single time, and that time (s).
    pub fn worst(&self) -> (Stage, f64) {
        Stage::ALL
            .iter()
            .map(|s| (*s, self.max(*s)))
            .fold((Stage::Read, 0.0), |w, c| if c.1 > w.1 { c } else { w })
    }
}

/// What one tick carries from stage to stage.
struct TickState {
    /// `F_*` bits gathered so far.
    flags: u32,
    /// Script location and motion time of the setpoint taken.
    origin: u32,
    sp_time: f64,
    /// Run time of the tick (s).
    now: f64,
    /// What the filter is to follow: pose and coordinate rates.
    goal: Option<([f64; 6], [f64; 6])>,
    start: Instant,
    stamp: Instant,
}

impl TickState {
    /// # Real-time
    fn new(now: f64) -> Self {
        let start = Instant::now();
        TickState {
            flags: 0,
            origin: 0,
            sp_time: now,
            now,
            goal: None,
            start,
            stamp: start,
        }
    }

    /// Bill the time since the last lap to `stage`.
    ///
    /// # Real-time
    fn lap(&mut self, stage: Stage, times: &mut StageTimes) {
        let now = Instant::now();
        let dt = now.duration_since(self.stamp).as_secs_f64();
        self.stamp = now;
        let k = stage as usize;
        times.max[k] = times.max[k].max(dt);
        times.sum[k] += dt;
    }
}

/// How the tick follows the stream while tracking.
#[derive(Clone, Copy, Debug)]
enum Follow {
    /// Each setpoint goes to the safety filter as it comes.
    Stream,
    /// No setpoints (an underrun or a pause): the commanded pose brakes to
    /// rest, and stays there, on this ramp. A stop continues it.
    Hold(StopRamp),
    /// Setpoints again after a hold: the stream plus a decaying offset.
    Rejoin(Rejoin),
}

enum Mode {
    Start,
    Approach(MinJerkMove),
    Track,
    Stopping(StopRamp),
    Park(MinJerkMove),
    Hold { until: u64 },
    Safe { until: u64 },
    Done,
}

/// The control loop's state. Built off the real-time thread; every buffer
/// allocated here.
pub struct Controller {
    model: RobotModel,
    cfg: ControlConfig,
    mode: Mode,
    filter: SafetyFilter,
    state: BackendState,
    cmd: JointCommand,
    last_q: Joints,
    /// The script's pose of the last setpoint taken (m, rad).
    target: [f64; 6],
    /// Its coordinate rates (m/s, rad/s).
    target_vel: [f64; 6],
    /// Following the stream, holding, or rejoining it.
    follow: Follow,
    /// The commanded poses (the filter's output) of the last three ticks.
    sent: PoseHistory,
    /// The poses of the last three setpoints taken from the stream.
    seen: PoseHistory,
    label: u16,
    pending: Option<Setpoint>,
    end_after_tick: bool,
    underrun_ticks: u64,
    /// Underrun ticks of the whole run: how far the motion is behind its schedule.
    lag_ticks: u64,
    reason: Option<StopReason>,
    tick: u64,
    pub counters: Counters,
    pub stages: StageTimes,
    worst_late: f64,
    worst_compute: f64,
}

impl Controller {
    /// A controller for `model`; the first tick reads where the robot is.
    pub fn new(model: &RobotModel, cfg: ControlConfig) -> Self {
        let home_q = model.home_joints();
        Controller {
            model: model.clone(),
            cfg,
            mode: Mode::Start,
            filter: SafetyFilter::new(&model.limits, cfg.period, [0.0; 6]),
            state: BackendState::default(),
            cmd: JointCommand::track(home_q, [0.0; NJ], cfg.kp, cfg.kd, cfg.i_max),
            last_q: home_q,
            target: [0.0; 6],
            target_vel: [0.0; 6],
            follow: Follow::Stream,
            sent: PoseHistory::default(),
            seen: PoseHistory::default(),
            label: 0,
            pending: None,
            end_after_tick: false,
            underrun_ticks: 0,
            lag_ticks: 0,
            reason: None,
            tick: 0,
            counters: Counters::default(),
            stages: StageTimes::default(),
            worst_late: 0.0,
            worst_compute: 0.0,
        }
    }

    /// Whether the run is over.
    pub fn done(&self) -> bool {
        matches!(self.mode, Mode::Done)
    }

    /// Why it stopped (None while running).
    pub fn reason(&self) -> Option<StopReason> {
        self.reason
    }

    /// Whether the next tick would take a setpoint from the stream.
    pub fn wants_setpoint(&self) -> bool {
        matches!(self.mode, Mode::Start | Mode::Track)
    }

    /// The duration (s) of the rejoin blend in progress, if one is.
    pub fn rejoin_duration(&self) -> Option<f64> {
        match self.follow {
            Follow::Rejoin(blend) => Some(blend.duration()),
            _ => None,
        }
    }

    /// Current phase.
    pub fn phase(&self) -> Phase {
        match self.mode {
            Mode::Start => Phase::Idle,
            Mode::Approach(_) => Phase::Approach,
            Mode::Track => Phase::Track,
            Mode::Stopping(_) => Phase::Stopping,
            Mode::Park(_) => Phase::Park,
            Mode::Hold { .. } => Phase::Hold,
            Mode::Safe { .. } => Phase::Safe,
            Mode::Done => Phase::Done,
        }
    }

    fn begin_stop(&mut self, reason: StopReason) {
        if self.reason.is_none() {
            self.reason = Some(reason);
        }
        // Only a moving platform starts a stop; a stop, a park or a hold in
        // progress goes on undisturbed.
        if !matches!(self.mode, Mode::Start | Mode::Approach(_) | Mode::Track) {
            return;
        }
        // A hold ramp (underrun, pause) is already braking: the stop is that
        // ramp, going on. Otherwise a ramp from what was commanded.
        let ramp = match self.follow {
            Follow::Hold(ramp) => ramp,
            _ => self.ramp_from_here(),
        };
        self.follow = Follow::Stream;
        self.mode = Mode::Stopping(ramp);
    }

    /// A stop ramp from the commanded state, continuing the last commanded
    /// poses without a jerk spike ([`PoseHistory::state`]).
    ///
    /// # Real-time
    fn ramp_from_here(&self) -> StopRamp {
        let period = self.cfg.period;
        StopRamp::new(&self.model.limits, period, self.sent.state(period))
    }

    /// Whether the stop ramp from `st` comes to rest at a pose the IK accepts.
    ///
    /// # Real-time
    fn rest_in_reach(&self, st: AxisState) -> Result<(), IkError> {
        if st.v.iter().chain(&st.a).all(|x| x.abs() < 1e-12) {
            // At rest: the pose itself goes through the IK this tick.
            return Ok(());
        }
        // From the fastest allowed speed the ramp rests within ~0.2 s.
        let p = StopRamp::new(&self.model.limits, self.cfg.period, st).rest(5_000);
        let rest = Pose::from_relative(&self.model.home, p);
        inverse(&self.model, &rest).map(|_| ())
    }

    /// Start braking on the hold ramp, unless it already is.
    ///
    /// # Real-time
    fn start_hold(&mut self) {
        if !matches!(self.follow, Follow::Hold(_)) {
            self.follow = Follow::Hold(self.ramp_from_here());
        }
    }

    /// One tick of the hold ramp: the commanded pose brakes to rest, or stays there.
    ///
    /// # Real-time
    fn step_hold(&mut self) {
        self.start_hold();
        if let Follow::Hold(ramp) = &mut self.follow {
            ramp.step();
            self.filter.reset(ramp.state);
        }
    }

    fn begin_safe(&mut self, reason: StopReason) {
        if self.reason.is_none() || reason == StopReason::EmergencyStop {
            self.reason = Some(reason);
        }
        if !matches!(self.mode, Mode::Safe { .. } | Mode::Done) {
            let ticks = (self.cfg.safe_duration / self.cfg.period).ceil() as u64;
            self.mode = Mode::Safe {
                until: self.tick + ticks,
            };
        }
    }

    fn rest_after_stop(&mut self) {
        let at = self.filter.state.p;
        if self.cfg.park && MinJerkMove::distance(&at, &[0.0; 6]) > 1e-7 {
            self.mode = Mode::Park(MinJerkMove::new(
                at,
                [0.0; 6],
                &self.model.limits.park_speed,
                self.cfg.approach_min,
                self.cfg.period,
            ));
        } else {
            self.enter_hold();
        }
    }

    fn enter_hold(&mut self) {
        let ticks = (self.cfg.hold_after / self.cfg.period).ceil() as u64;
        self.mode = Mode::Hold {
            until: self.tick + ticks,
        };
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
        t.lap(Stage::Filter, &mut self.stages);
        self.brake_ahead(&t);
        t.lap(Stage::BrakeAhead, &mut self.stages);
        // The tick's own profiles (stop ramp, park, hold) are filter work.
        self.profiles(&mut t);
        t.lap(Stage::Filter, &mut self.stages);
        self.ik(&mut t);
        t.lap(Stage::Ik, &mut self.stages);
        self.write(backend, &mut t);
        t.lap(Stage::Write, &mut self.stages);
        let estimate = self.estimate();
        t.lap(Stage::Estimate, &mut self.stages);
        let rec = self.record(backend, stream, status, estimate, late, &mut t);
        t.lap(Stage::Record, &mut self.stages);

        if self.end_after_tick && matches!(self.mode, Mode::Track) {
            self.end_after_tick = false;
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
        if late > self.cfg.period {
            t.flags |= F_DEADLINE_MISS;
            self.counters.deadline_misses += 1;
        }
        self.worst_late = self.worst_late.max(late);
        let interrupts = signals.interrupts.load(Ordering::Relaxed);
        let estop = signals.estop.load(Ordering::Relaxed);
        if estop || (interrupts >= 2 && !matches!(self.mode, Mode::Done)) {
            self.begin_safe(StopReason::EmergencyStop);
        } else if interrupts == 1 {
            self.begin_stop(StopReason::Interrupted);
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
            t.flags |= F_FAULT;
            self.begin_safe(StopReason::Fault(fault));
        }
        if let Some(fault) = backend.fault() {
            t.flags |= F_FAULT;
            self.begin_safe(StopReason::Fault(fault));
        }
    }

    /// Stage 2: at the start, where the platform is and the approach to the
    /// first setpoint; while tracking, one setpoint from the stream (or the
    /// hold through an underrun or a pause), which becomes the filter's goal.
    ///
    /// # Real-time
    fn take(&mut self, stream: &mut SetpointConsumer, signals: &Signals, t: &mut TickState) {
        let period = self.cfg.period;
        if matches!(self.mode, Mode::Start) {
            self.start(stream, signals, t);
        } else if let Mode::Approach(mv) = &mut self.mode {
            t.flags |= F_APPROACH;
            let (st, complete) = mv.step();
            self.filter.reset(st);
            if complete {
                self.mode = Mode::Track;
            }
        }
        if !matches!(self.mode, Mode::Track) {
            return;
        }
        if signals.paused.load(Ordering::Relaxed) {
            // Brake to rest on the hold ramp; the stream waits (backpressure).
            t.flags |= F_PAUSED;
            self.step_hold();
            return;
        }
        // What the filter is to follow this tick: the stream's target, plus
        // the rejoin offset after a hold. A held tick sets the filter's state
        // itself. The approach's last tick does not consume the stream.
        t.goal = Some((self.target, self.target_vel));
        if t.flags & F_APPROACH != 0 {
            return;
        }
        match self.pending.take().or_else(|| take(stream)) {
            Some(sp) => self.follow_setpoint(sp, t),
            None if signals.producer_done.load(Ordering::Relaxed) => {
                self.begin_stop(StopReason::EndOfScript);
            }
            None => {
                t.flags |= F_UNDERRUN;
                self.counters.underruns += 1;
                self.underrun_ticks += 1;
                self.lag_ticks += 1;
                // Brake on the hold ramp from the commanded state; a stop for
                // the underrun continues that ramp.
                self.start_hold();
                t.goal = None;
                let held = self.underrun_ticks as f64 * period;
                let lag = self.lag_ticks as f64 * period;
                if held > self.model.limits.underrun_timeout {
                    self.begin_stop(StopReason::Underrun {
                        ms: (held * 1e3).round() as u32,
                    });
                } else if lag > self.model.limits.max_lag {
                    self.begin_stop(StopReason::Behind {
                        ms: (lag * 1e3).round() as u32,
                    });
                } else {
                    self.step_hold();
                }
            }
        }
    }

    /// The first tick: where the platform is, and the approach to the first
    /// setpoint (if it is elsewhere).
    ///
    /// # Real-time
    fn start(&mut self, stream: &mut SetpointConsumer, signals: &Signals, t: &mut TickState) {
        let est = forward(&self.model, &self.state.q);
        let here = est.pose.relative(&self.model.home);
        self.last_q = self.state.q;
        self.filter.reset(AxisState {
            p: here,
            ..AxisState::default()
        });
        // At rest where the platform is: a stop from here starts still.
        self.sent = PoseHistory::at(here);
        match self.pending.take().or_else(|| take(stream)) {
            Some(sp) => {
                self.pending = Some(sp);
                self.target = sp.pose;
                // The approach ends at rest on this pose.
                self.seen = PoseHistory::at(sp.pose);
                if MinJerkMove::distance(&here, &sp.pose) > 1e-7
                    && sp.pose.iter().all(|v| v.is_finite())
                {
                    self.mode = Mode::Approach(MinJerkMove::new(
                        here,
                        sp.pose,
                        &self.model.limits.park_speed,
                        self.cfg.approach_min,
                        self.cfg.period,
                    ));
                    t.flags |= F_APPROACH;
                } else {
                    self.mode = Mode::Track;
                }
            }
            None if signals.producer_done.load(Ordering::Relaxed) => {
                self.begin_stop(StopReason::EndOfScript);
            }
            None => {}
        }
    }

    /// A setpoint taken while tracking: checked (finite, inside the
    /// workspace box), then the goal of the filter — with the decaying
    /// offset of a rejoin after a hold.
    ///
    /// # Real-time
    fn follow_setpoint(&mut self, sp: Setpoint, t: &mut TickState) {
        self.underrun_ticks = 0;
        t.origin = sp.origin;
        t.sp_time = sp.t;
        self.label = sp.label;
        if !sp.pose.iter().all(|v| v.is_finite()) {
            t.flags |= F_REJECTED;
            self.counters.rejected += 1;
            self.begin_stop(StopReason::NonFinite {
                t: sp.t,
                origin: sp.origin,
            });
            return;
        }
        if let Err(err) = check_workspace(&self.model, &sp.pose) {
            t.flags |= F_REJECTED;
            self.counters.rejected += 1;
            self.target = sp.pose;
            self.begin_stop(StopReason::Unreachable {
                error: err,
                t: sp.t,
                origin: sp.origin,
            });
            return;
        }
        let period = self.cfg.period;
        self.target = sp.pose;
        self.target_vel = sp.vel;
        if matches!(self.follow, Follow::Hold(_)) {
            // Data again after a hold: the offset of the commanded poses from
            // the stream's, decaying to zero within the stop ramp's limits.
            let offset = self.sent.minus(&self.seen).state(period);
            self.follow = Follow::Rejoin(Rejoin::new(&self.model.limits, period, offset));
        }
        self.seen.push(sp.pose);
        let (mut p, mut v) = (sp.pose, sp.vel);
        if let Follow::Rejoin(blend) = &mut self.follow {
            match blend.step() {
                Some(o) => {
                    t.flags |= F_REJOIN;
                    for i in 0..6 {
                        p[i] += o.p[i];
                        v[i] += o.v[i];
                    }
                }
                None => self.follow = Follow::Stream,
            }
        }
        t.goal = Some((p, v));
        if sp.flags & SP_END != 0 {
            self.end_after_tick = true;
        }
    }

    /// Stage 3: the safety filter follows the goal while tracking.
    ///
    /// # Real-time
    fn filter(&mut self, t: &mut TickState) {
        if let (Mode::Track, Some((p, v))) = (&self.mode, t.goal) {
            let clamp = self.filter.step(&p, &v);
            if clamp != 0 {
                self.counters.clamps += 1;
            }
            t.flags |= clamp;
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
            || !matches!(self.mode, Mode::Track)
            || matches!(self.follow, Follow::Hold(_))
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
        match &mut self.mode {
            Mode::Stopping(ramp) => {
                t.flags |= F_STOPPING;
                let at_rest = ramp.step();
                let st = ramp.state;
                self.filter.reset(st);
                if at_rest {
                    self.rest_after_stop();
                }
            }
            Mode::Park(mv) => {
                t.flags |= F_PARK;
                let (st, complete) = mv.step();
                self.filter.reset(st);
                if complete {
                    self.enter_hold();
                }
            }
            Mode::Hold { until } => {
                t.flags |= F_HOLD;
                self.filter.state.v = [0.0; 6];
                self.filter.state.a = [0.0; 6];
                if self.tick >= *until {
                    self.mode = Mode::Done;
                }
            }
            _ => {}
        }
        self.sent.push(self.filter.state.p);
    }

    /// Stage 5: the exact inverse kinematics of the commanded pose with every
    /// limit, and joint velocity references from the Jacobian; a pose the IK
    /// rejects is never commanded (the last good joints are held and the run
    /// stops).
    ///
    /// # Real-time
    fn ik(&mut self, t: &mut TickState) {
        if matches!(self.mode, Mode::Safe { .. }) {
            return;
        }
        let s = self.filter.state;
        let pose = Pose::from_relative(&self.model.home, s.p);
        match inverse(&self.model, &pose) {
            Ok(q) => {
                let v = if self.cfg.velocity_feedforward {
                    let twist = coord_rates_to_twist(&s.p, &s.v);
                    joint_velocities(&self.model, &pose, &q, &twist)
                } else {
                    [0.0; NJ]
                };
                self.last_q = q;
                self.cmd.q = q;
                self.cmd.v = v;
            }
            Err(error) => {
                // Never command a rejected pose: hold the last good joints.
                t.flags |= F_REJECTED;
                self.counters.rejected += 1;
                self.cmd.q = self.last_q;
                self.cmd.v = [0.0; NJ];
                if matches!(self.mode, Mode::Track | Mode::Approach(_)) {
                    self.begin_stop(StopReason::Unreachable {
                        error,
                        t: t.sp_time,
                        origin: t.origin,
                    });
                }
            }
        }
    }

    /// Stage 6: the joint command (or the safe command) to the backend.
    ///
    /// # Real-time
    fn write(&mut self, backend: &mut dyn Backend, t: &mut TickState) {
        if let Mode::Safe { until } = self.mode {
            t.flags |= F_SAFE;
            backend.safe();
            if self.tick >= until {
                self.mode = Mode::Done;
            }
            return;
        }
        self.cmd.kp = [self.cfg.kp; NJ];
        self.cmd.kd = [self.cfg.kd; NJ];
        self.cmd.i_max = [self.cfg.i_max; NJ];
        if let Err(fault) = backend.write(&self.cmd) {
            t.flags |= F_FAULT;
            self.begin_safe(StopReason::Fault(fault));
        }
    }

    /// Stage 7: the pose from the measured joints (rigid-fit FK).
    ///
    /// # Real-time
    fn estimate(&self) -> Estimate {
        forward(&self.model, &self.state.q)
    }

    /// Stage 8: the tick's [`TickRecord`] and [`Status`] snapshot.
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
            t.flags |= F_SATURATED;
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
            t: t.now,
            label: self.label,
            target: self.target,
            setpoint: self.filter.state.p,
            q_ref: self.cmd.q,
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
        status.write(&Status {
            tick: self.tick,
            t: rec.t,
            phase: self.phase(),
            target: rec.target,
            setpoint: rec.setpoint,
            estimate,
            true_pose,
            has_true,
            current: rec.current,
            q: rec.q,
            queued: crate::stream::queued(stream) as u64,
            underruns: self.counters.underruns,
            rejected: self.counters.rejected,
            clamps: self.counters.clamps,
            deadline_misses: self.counters.deadline_misses,
            worst_late: self.worst_late,
            worst_compute: self.worst_compute,
            flags,
        });
        rec
    }

}

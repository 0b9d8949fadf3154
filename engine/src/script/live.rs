//! The live engine behind an interactive prompt: [`producer`] is the script
//! thread's body of an open-ended run that evaluates what the prompt sends.
//!
//! The prompt (another thread) only sends [`ControlMsg`]s; the script thread
//! owns the [`Program`] and does, forever:
//!
//! 1. read the control channel (`try_recv`): `Eval`/`Jog`/`Goto` queue a job,
//!    `Stop` empties the queue, `Speed` sets the speed of following motions,
//!    `Quit` ends the loop;
//! 2. run the next job: a line of Rhai through [`Program::eval_line`] (a
//!    `play` samples into a [`LiveSink`] and blends smoothly from the last
//!    pushed state), a jog or goto as a minimum-jerk move whose target was
//!    checked against every limit first;
//! 3. with nothing queued, push *hold* setpoints at the last pose, keeping a
//!    few ms queued in the pose stream ([`LiveConfig::idle_lead`]): the
//!    control thread never underruns, and a new motion reaches it after that
//!    lead only.
//!
//! The [`LiveSink`] polls the channel between setpoints, so `stop` ends a long
//! `play` at once: the queue is emptied and the platform brakes on the
//! control thread's own jerk-limited [`StopRamp`] profile, computed here as
//! setpoints: a motion stop never ends the run. Every setpoint, and the pose
//! where a stop ramp from it would come to rest, is checked with
//! [`kinematics::check`] before it is pushed: a motion heading out of reach is
//! refused (the line fails with a message) and the platform brakes short of
//! the limit; the control thread never sees a pose it would reject.
//!
//! `Quit` (or the end of the channel) brakes to rest and returns: the control
//! thread then ends the run cleanly and the log is flushed.

use super::command::AXES;
use super::host::ScriptConfig;
use super::producer::{SetpointSink, Stop};
use super::program::Program;
use crate::filter::{AxisState, StopRamp};
use crate::kinematics;
use crate::motion::Kin;
use crate::pose::Pose;
use crate::robot::{PoseLimits, RobotModel};
use crate::runner::{ControlMsg, ProducerContext, RingSink};
use crate::stream::Setpoint;
use crate::units::coords_from_si;
use crossbeam::channel::{Receiver, RecvTimeoutError, Sender, TryRecvError};
use std::collections::VecDeque;
use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How the live engine behaves.
#[derive(Clone, Debug)]
pub struct LiveConfig {
    /// Depth of the run's pose stream (setpoints); must match `RunOptions::ring_depth`.
    pub ring_depth: usize,
    /// Hold setpoints kept queued while idle (≈ ms of latency to a new motion; typical 10).
    pub idle_lead: usize,
    /// Control period (s), 0.001.
    pub period: f64,
    /// Continuous jog: acceleration (m/s², rad/s²; typical 0.2, 2) and jerk
    /// (m/s³, rad/s³; typical 2, 20) of speeding up and slowing down.
    pub drive_accel: (f64, f64),
    pub drive_jerk: (f64, f64),
    /// How long one `Drive` message holds without a refresh (s, typical 0.5).
    pub drive_lease: f64,
}

impl Default for LiveConfig {
    fn default() -> Self {
        LiveConfig {
            ring_depth: 20,
            idle_lead: 10,
            period: 1e-3,
            drive_accel: (0.2, 2.0),
            drive_jerk: (2.0, 20.0),
            drive_lease: 0.5,
        }
    }
}

/// What the live engine tells the prompt.
#[derive(Clone, Debug, PartialEq)]
pub enum LiveEvent {
    /// A job finished: what it was and the seconds of motion it played.
    Done { what: String, seconds: f64 },
    /// A line evaluated to a value (printed as the prompt's answer).
    Value(String),
    /// A job failed; the platform was left where it was (braking if it moved).
    Error(String),
    /// Something the user should know; the motion goes on.
    Warning(String),
    /// A stop ended the motion and emptied `dropped` queued jobs.
    Stopped { dropped: usize },
    /// A `now` command replaced the running motion (and `dropped` queued jobs).
    Replaced { dropped: usize },
    /// The control loop ended the run (estop, fault): the session is over.
    Ended,
}

impl fmt::Display for LiveEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LiveEvent::Done { what, seconds } => write!(f, "done: {what} ({seconds:.3} s)"),
            LiveEvent::Value(v) => write!(f, "{v}"),
            LiveEvent::Error(e) => write!(f, "error: {e}"),
            LiveEvent::Warning(w) => write!(f, "warning: {w}"),
            LiveEvent::Stopped { dropped: 0 } => write!(f, "stopped"),
            LiveEvent::Stopped { dropped } => {
                write!(f, "stopped ({dropped} queued motions dropped)")
            }
            LiveEvent::Replaced { dropped: 0 } => write!(f, "replaced the running motion"),
            LiveEvent::Replaced { dropped } => {
                write!(
                    f,
                    "replaced the running motion ({dropped} queued motions dropped)"
                )
            }
            LiveEvent::Ended => write!(f, "the engine stopped"),
        }
    }
}

/// A pose in prompt units: `x y z mm, roll pitch yaw deg`.
pub fn format_pose(p: &[f64; 6]) -> String {
    let c = coords_from_si(*p);
    format!(
        "x {:8.3} y {:8.3} z {:8.3} mm  roll {:7.3} pitch {:7.3} yaw {:7.3} deg",
        c[0], c[1], c[2], c[3], c[4], c[5]
    )
}

/// The setpoint sink of the live engine: checks each setpoint, pushes it
/// into the run's ring (blocking while it is full), and reads the control
/// channel between pushes.
pub struct LiveSink {
    ring: RingSink,
    control: Receiver<ControlMsg>,
    model: RobotModel,
    queue: VecDeque<ControlMsg>,
    dropped: usize,
    last: Kin,
    pushed: u64,
    period: f64,
    speed: f64,
    stop: bool,
    /// A `Now` message arrived: end the running motion without braking.
    replace: bool,
    quit: bool,
    ended: bool,
    /// The latest continuous-jog velocity and when it expires.
    drive: Option<([f64; 6], Instant)>,
    drive_lease: Duration,
    /// The continuous-jog velocity that met a limit: held at rest (and said
    /// once) until the command changes.
    blocked: Option<[f64; 6]>,
    /// Warnings for the prompt.
    notes: Vec<String>,
    /// The pose stream's depth (setpoints).
    depth: usize,
}

impl LiveSink {
    fn new(
        ring: RingSink,
        control: Receiver<ControlMsg>,
        model: RobotModel,
        cfg: &LiveConfig,
    ) -> Self {
        LiveSink {
            ring,
            control,
            model,
            queue: VecDeque::new(),
            dropped: 0,
            last: Kin::default(),
            pushed: 0,
            period: cfg.period,
            speed: 1.0,
            stop: false,
            replace: false,
            quit: false,
            ended: false,
            drive: None,
            drive_lease: Duration::from_secs_f64(cfg.drive_lease.max(0.0)),
            blocked: None,
            notes: Vec::new(),
            depth: cfg.ring_depth.max(1),
        }
    }

    /// Setpoints waiting in the pose stream.
    fn queued(&self) -> usize {
        self.depth - self.ring.vacant()
    }

    /// Whether the last pushed state moves (velocity or acceleration).
    fn moving(&self) -> bool {
        self.last
            .v
            .iter()
            .chain(&self.last.a)
            .any(|x| x.abs() > 1e-12)
    }

    /// Act on one control message.
    fn handle(&mut self, msg: ControlMsg) {
        match msg {
            ControlMsg::Stop => {
                // A stop empties what was queued before it, not what follows.
                self.stop = true;
                self.dropped += self.queue.len();
                self.queue.clear();
                if let Some(d) = self.drive.as_mut() {
                    d.0 = [0.0; 6];
                }
            }
            ControlMsg::Quit => self.quit = true,
            ControlMsg::Speed(k) => {
                if k.is_finite() && k > 0.0 {
                    self.speed = k;
                }
            }
            ControlMsg::Now(msg) => {
                self.replace = true;
                self.dropped += self.queue.len();
                self.queue.clear();
                self.queue.push_back(*msg);
            }
            ControlMsg::Drive(v) => {
                let v_max = &self.model.limits.velocity;
                let v = if v.iter().all(|x| x.is_finite()) {
                    std::array::from_fn(|i| v[i].clamp(-v_max[i], v_max[i]))
                } else {
                    [0.0; 6]
                };
                self.drive = Some((v, Instant::now() + self.drive_lease));
            }
            msg => self.queue.push_back(msg),
        }
    }

    /// Wait up to `timeout` for the message a raised stop flag announces.
    fn wait_message(&mut self, timeout: Duration) {
        match self.control.recv_timeout(timeout) {
            Ok(msg) => self.handle(msg),
            Err(RecvTimeoutError::Disconnected) => self.quit = true,
            Err(RecvTimeoutError::Timeout) => {}
        }
        self.poll();
    }

    /// Read every waiting control message.
    fn poll(&mut self) {
        loop {
            match self.control.try_recv() {
                Ok(msg) => self.handle(msg),
                Err(TryRecvError::Disconnected) => {
                    self.quit = true;
                    return;
                }
                Err(TryRecvError::Empty) => return,
            }
            if self.quit {
                return;
            }
        }
    }

    fn interrupted(&self) -> bool {
        self.stop || self.replace || self.quit || self.ended
    }

    /// Push without checks; `Err` when the run is over.
    fn push_raw(&mut self, mut sp: Setpoint) -> Result<(), Stop> {
        sp.t = self.pushed as f64 * self.period;
        if self.ring.push(sp).is_err() {
            self.ended = true;
            return Err(Stop::Requested);
        }
        self.pushed += 1;
        self.last = Kin {
            p: sp.pose,
            v: sp.vel,
            a: sp.acc,
            label: sp.label,
            step: false,
        };
        Ok(())
    }

    /// One hold setpoint at the last pose.
    fn hold(&mut self) -> Result<(), Stop> {
        self.push_raw(Setpoint {
            pose: self.last.p,
            ..Setpoint::default()
        })
    }

    /// Where a stop ramp from `sp` comes to rest (m, rad).
    fn rest_of(&self, sp: &Setpoint) -> [f64; 6] {
        rest_of(&self.model.limits, self.period, sp)
    }

    /// One setpoint of the continuous jog, at most `lead` queued; the drive
    /// ends once it has come to rest with a zero velocity command.
    fn drive_step(&mut self, limits: &PoseLimits, lead: usize) {
        let Some((cmd, expiry)) = self.drive else {
            return;
        };
        if self.queued() >= lead {
            std::thread::sleep(Duration::from_micros(200));
            return;
        }
        let cmd = if Instant::now() > expiry {
            [0.0; 6]
        } else {
            cmd
        };
        let step = |cmd: &[f64; 6], last: &Kin| -> Setpoint {
            // The stop ramp on the velocity error: reaches `cmd` with v and a
            // landing together, jerk-limited.
            let mut ramp = StopRamp::new(
                limits,
                self.period,
                AxisState {
                    p: [0.0; 6],
                    v: std::array::from_fn(|i| last.v[i] - cmd[i]),
                    a: last.a,
                },
            );
            ramp.step();
            let v: [f64; 6] = std::array::from_fn(|i| ramp.state.v[i] + cmd[i]);
            Setpoint {
                pose: std::array::from_fn(|i| last.p[i] + 0.5 * (last.v[i] + v[i]) * self.period),
                vel: v,
                acc: ramp.state.a,
                ..Setpoint::default()
            }
        };
        if self.blocked.is_some_and(|b| b != cmd) {
            self.blocked = None;
        }
        let cmd = if self.blocked.is_some() {
            [0.0; 6]
        } else {
            cmd
        };
        let moving = cmd.iter().any(|v| *v != 0.0);
        let mut sp = step(&cmd, &self.last);
        if moving {
            let why = unreachable(&self.model, &sp.pose)
                .or_else(|| unreachable(&self.model, &rest_of(limits, self.period, &sp)));
            if let Some(why) = why {
                // Brake to rest short of the limit, and stay until the keys change.
                self.blocked = Some(cmd);
                self.notes
                    .push(format!("jog: a limit ahead, stopping short of it: {why}"));
                sp = step(&[0.0; 6], &self.last);
            }
        }
        let at_rest = sp.vel.iter().chain(&sp.acc).all(|x| x.abs() < 1e-9);
        if !moving && at_rest && self.blocked.is_none() {
            self.drive = None;
            self.last.v = [0.0; 6];
            self.last.a = [0.0; 6];
            return;
        }
        // A refused push means the run is over (`ended` says so).
        let _ = self.push_raw(sp);
    }

    /// Brake from the last pushed state to rest on the stop ramp.
    fn brake(&mut self) {
        if !self.moving() {
            return;
        }
        let mut ramp = StopRamp::new(
            &self.model.limits,
            self.period,
            AxisState {
                p: self.last.p,
                v: self.last.v,
                a: self.last.a,
            },
        );
        for _ in 0..100_000 {
            let at_rest = ramp.step();
            let s = ramp.state;
            let sp = Setpoint {
                pose: s.p,
                vel: s.v,
                acc: s.a,
                label: self.last.label,
                ..Setpoint::default()
            };
            if self.push_raw(sp).is_err() || at_rest {
                break;
            }
        }
        self.last.v = [0.0; 6];
        self.last.a = [0.0; 6];
    }
}

/// Where a stop ramp on `limits` from `sp` comes to rest (m, rad).
fn rest_of(limits: &PoseLimits, period: f64, sp: &Setpoint) -> [f64; 6] {
    if sp.vel.iter().chain(&sp.acc).all(|x| x.abs() <= 1e-12) {
        return sp.pose;
    }
    StopRamp::new(
        limits,
        period,
        AxisState {
            p: sp.pose,
            v: sp.vel,
            a: sp.acc,
        },
    )
    .rest(100_000)
}

/// Why a pose is out of reach, in words, or `None` when it is reachable.
pub fn unreachable(model: &RobotModel, p: &[f64; 6]) -> Option<String> {
    let pose = Pose::from_relative(&model.home, *p);
    kinematics::check(model, &pose)
        .err()
        .map(|e| format!("the pose {} is out of reach: {e}", format_pose(p).trim()))
}

impl SetpointSink for LiveSink {
    fn push(&mut self, sp: Setpoint) -> Result<(), Stop> {
        self.poll();
        if self.interrupted() {
            return Err(Stop::Requested);
        }
        if let Some(why) = unreachable(&self.model, &sp.pose) {
            return Err(Stop::Refused(format!(
                "{why}; the platform stopped short of it"
            )));
        }
        // A stop from this setpoint must end within reach too: then braking
        // from the last pushed setpoint is always possible.
        let rest = self.rest_of(&sp);
        if let Some(why) = unreachable(&self.model, &rest) {
            return Err(Stop::Refused(format!(
                "the motion heads out of reach (braking from it would end at {}): {why}; the platform stopped short of it",
                format_pose(&rest).trim()
            )));
        }
        self.push_raw(sp)
    }
}

struct Live {
    program: Program,
    sink: Option<LiveSink>,
    stop_flag: Arc<AtomicBool>,
    events: Sender<LiveEvent>,
    cfg: LiveConfig,
    /// The last job was cut short by a `Now`.
    cut: bool,
}

impl Live {
    fn sink(&mut self) -> &mut LiveSink {
        match self.sink.as_mut() {
            Some(s) => s,
            None => unreachable!("the sink is attached only while a job runs"),
        }
    }

    fn send(&self, e: LiveEvent) {
        let _ = self.events.send(e);
    }

    /// Evaluate Rhai source; `what` names it in the `done` message.
    fn eval(&mut self, src: &str, what: &str) {
        let Some(sink) = self.sink.take() else {
            return;
        };
        let (last, speed, before) = (sink.last, sink.speed, sink.pushed);
        self.program.attach(sink);
        self.program.set_state(last);
        self.program.set_speed(speed);
        let r = self.program.eval_line(src);
        let end = self.program.state();
        self.sink = self.program.detach::<LiveSink>();
        if self.sink.is_none() {
            unreachable!("the sink attached for a job comes back");
        }
        let flagged = self.stop_flag.load(Ordering::SeqCst);
        let sink = self.sink();
        if flagged && !sink.interrupted() {
            // The prompt raises the flag just before it sends the message.
            sink.wait_message(Duration::from_millis(200));
        }
        let played = (sink.pushed - before) as f64 * sink.period;
        let interrupted = sink.interrupted() || flagged;
        match r {
            Ok(v) => {
                // Hold exactly where the motion ends (its last sample is one
                // period before the end).
                if let Some(end) = end.filter(|_| played > 0.0) {
                    self.sink().last = end;
                }
                if played > 0.0 {
                    self.send(LiveEvent::Done {
                        what: what.into(),
                        seconds: played,
                    });
                }
                if !v.is_unit() {
                    self.send(LiveEvent::Value(super::value::show(&v)));
                }
            }
            Err(_) if interrupted => {}
            Err(e) => self.send(LiveEvent::Error(e.to_string())),
        }
        // A motion that ends moving (or was refused mid-way) comes to rest,
        // unless the next one replaces it from where it is.
        self.cut = interrupted && played > 0.0;
        if !self.sink().replace {
            self.sink().brake();
        }
    }

    /// A jog or goto: the script verbs `jog`, `go_to`, `go_home` (which check
    /// the target before anything moves, and blend out of a moving state).
    fn goto(&mut self, target: [f64; 6], duration: f64, what: &str) {
        // Said here in the command's own words (the verb would quote the
        // generated line).
        if let Some(why) = unreachable(&self.sink().model, &target) {
            self.send(LiveEvent::Error(format!(
                "{what}: {why}; the platform did not move"
            )));
            return;
        }
        let c = coords_from_si(target);
        let over = if duration > 0.0 {
            format!(", {duration:.6}")
        } else {
            String::new()
        };
        let src = format!(
            "go_to(pose({:.9}, {:.9}, {:.9}, {:.9}, {:.9}, {:.9}){over});",
            c[0], c[1], c[2], c[3], c[4], c[5]
        );
        self.eval(&src, what);
    }

    fn job(&mut self, msg: ControlMsg) {
        match msg {
            ControlMsg::Eval(src) => self.eval(&src, "input"),
            ControlMsg::Replace { source, name } => self.eval(&source, &name),
            ControlMsg::Jog { delta, duration } => {
                let from = self.sink().last.p;
                let target = std::array::from_fn(|i| from[i] + delta[i]);
                let what = match delta.iter().position(|v| *v != 0.0) {
                    Some(i) if delta.iter().filter(|v| **v != 0.0).count() == 1 => {
                        let c = coords_from_si(delta);
                        format!("jog {} {:+}", AXES[i], c[i])
                    }
                    _ => "jog".into(),
                };
                self.goto(target, duration, &what);
            }
            ControlMsg::Goto { target, duration } => self.goto(target, duration, "goto"),
            // The prompt pauses the control loop itself (`Signals::paused`):
            // a paused loop stops draining the ring this thread writes to.
            ControlMsg::Pause | ControlMsg::Resume => {}
            // Read by the sink's poll; never queued.
            ControlMsg::Stop
            | ControlMsg::Speed(_)
            | ControlMsg::Quit
            | ControlMsg::Now(_)
            | ControlMsg::Drive(_) => {}
        }
    }

    fn run(mut self) -> Result<(), String> {
        let idle_lead = self.cfg.idle_lead.clamp(1, self.cfg.ring_depth.max(1));
        let mut drive_limits = self.sink().model.limits;
        let (a, j) = (self.cfg.drive_accel, self.cfg.drive_jerk);
        drive_limits.stop_acceleration = [a.0, a.0, a.0, a.1, a.1, a.1];
        drive_limits.stop_jerk = [j.0, j.0, j.0, j.1, j.1, j.1];
        loop {
            self.sink().poll();
            for note in std::mem::take(&mut self.sink().notes) {
                self.send(LiveEvent::Warning(note));
            }
            let s = self.sink();
            if s.ring.stopping() {
                s.ended = true;
            }
            if s.ended {
                self.send(LiveEvent::Ended);
                return Ok(());
            }
            if s.quit {
                s.brake();
                return Ok(());
            }
            if s.replace {
                s.replace = false;
                // The cut motion's next state (the last one was pushed).
                s.last = s.last.advanced(s.period);
                let dropped = std::mem::take(&mut s.dropped);
                self.stop_flag.store(false, Ordering::SeqCst);
                if std::mem::take(&mut self.cut) || dropped > 0 {
                    self.send(LiveEvent::Replaced { dropped });
                }
                continue;
            }
            if s.stop {
                s.stop = false;
                let dropped = std::mem::take(&mut s.dropped);
                let moving = s.moving();
                s.brake();
                s.drive = None;
                // Raised by the prompt before it sent the Stop just read.
                self.stop_flag.store(false, Ordering::SeqCst);
                if std::mem::take(&mut self.cut) || moving || dropped > 0 {
                    self.send(LiveEvent::Stopped { dropped });
                }
                continue;
            }
            if s.drive.is_some() {
                // A continuous jog runs until it comes to rest; jobs wait.
                s.drive_step(&drive_limits, idle_lead);
                continue;
            }
            if let Some(msg) = s.queue.pop_front() {
                self.job(msg);
                continue;
            }
            // Idle: keep `idle_lead` hold setpoints queued.
            if s.queued() < idle_lead {
                if s.hold().is_err() {
                    continue;
                }
            } else {
                std::thread::sleep(Duration::from_micros(200));
            }
        }
    }
}

/// Build the script thread's body for a live, open-ended run.
///
/// `program` is the interactive program (from [`Program::interactive`]);
/// its stop flag must be raised by the prompt *before* it sends
/// `ControlMsg::Stop` or `Quit` (so a busy script is aborted too); the live
/// engine lowers it once the stop is handled. `events` receives what the
/// prompt should print.
pub fn producer(
    model: RobotModel,
    cfg: LiveConfig,
    program: Program,
    events: Sender<LiveEvent>,
) -> crate::runner::Producer {
    Box::new(move |ctx: ProducerContext| {
        let stop_flag = program.stop_flag();
        let sink = LiveSink::new(ctx.sink, ctx.control, model, &cfg);
        let live = Live {
            program,
            sink: Some(sink),
            stop_flag,
            events,
            cfg,
            cut: false,
        };
        live.run()
    })
}

/// The interactive program of a prompt started in `dir`: imports from there,
/// `stdlib/` and `MPSCRIPT_PATH`; `jog`, `go_to` and `go_home` check their
/// targets against `model` before anything moves.
pub fn interactive_program(dir: Option<std::path::PathBuf>, model: Option<&RobotModel>) -> Program {
    let mut cfg = ScriptConfig::for_script_dir(dir);
    cfg.reach = model.map(|m| Arc::new(m.clone()));
    Program::interactive("<input>", cfg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::KinematicBackend;
    use crate::runner::{self, RunOptions};
    use crossbeam::channel::unbounded;

    fn next(events: &Receiver<LiveEvent>) -> LiveEvent {
        events
            .recv_timeout(Duration::from_secs(10))
            .expect("an event within 10 s")
    }

    #[test]
    fn jog_refusal_stop_and_quit_on_a_live_run() {
        let model = RobotModel::default_model();
        let (h, events, stop_flag) = live_run(None);

        h.control
            .send(ControlMsg::Jog {
                delta: [0.0, 0.0, 0.005, 0.0, 0.0, 0.0],
                duration: 0.2,
            })
            .unwrap();
        assert_eq!(
            next(&events),
            LiveEvent::Done {
                what: "jog z +5".into(),
                seconds: 0.2
            }
        );
        std::thread::sleep(Duration::from_millis(60));
        let s = h.status.read();
        assert!((s.estimate[2] - 0.005).abs() < 1e-5, "{:?}", s.estimate);

        // Out of reach: refused, nothing moves.
        h.control
            .send(ControlMsg::Goto {
                target: [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
                duration: 1.0,
            })
            .unwrap();
        match next(&events) {
            LiveEvent::Error(e) => assert!(e.contains("out of reach"), "{e}"),
            e => panic!("not an error: {e}"),
        }
        h.control
            .send(ControlMsg::Eval("play(no_such(1))".into()))
            .unwrap();
        assert!(matches!(next(&events), LiveEvent::Error(e) if e.contains("no_such")));
        std::thread::sleep(Duration::from_millis(30));
        assert!((h.status.read().target[2] - 0.005).abs() < 1e-9);

        // A motion that heads out of reach brakes short of the limit; the run goes on.
        h.control
            .send(ControlMsg::Eval(
                "play(move_to(pose(0, 0, 150, 0, 0, 0), 1))".into(),
            ))
            .unwrap();
        match next(&events) {
            LiveEvent::Error(e) => assert!(e.contains("heads out of reach"), "{e}"),
            e => panic!("not an error: {e}"),
        }
        std::thread::sleep(Duration::from_millis(100));
        let s = h.status.read();
        assert!(s.target[2] > 0.05, "it moved up first: {:?}", s.target);
        assert!(unreachable(&model, &s.target).is_none());
        assert!(!h.finished(), "a refused motion must not end the run");

        // A long sine, queued jobs behind it, then stop: the queue empties.
        let sine = r#"play(sine(#{ axis: "x", amplitude: 5, freq: 1, duration: 30 }))"#;
        for _ in 0..3 {
            h.control.send(ControlMsg::Eval(sine.into())).unwrap();
        }
        std::thread::sleep(Duration::from_millis(700));
        stop_flag.store(true, Ordering::SeqCst);
        h.control.send(ControlMsg::Stop).unwrap();
        assert_eq!(next(&events), LiveEvent::Stopped { dropped: 2 });
        std::thread::sleep(Duration::from_millis(100));
        let a = h.status.read();
        std::thread::sleep(Duration::from_millis(100));
        let b = h.status.read();
        assert_eq!(a.target, b.target, "still moving after the stop");
        assert!(
            !stop_flag.load(Ordering::SeqCst),
            "the stop flag was lowered"
        );
        assert!(!h.finished(), "a motion stop must not end the run");

        h.control.send(ControlMsg::Quit).unwrap();
        let summary = h.join();
        assert_eq!(summary.reason, crate::control::StopReason::EndOfScript);
        assert!(summary.script_error.is_none());
    }

    /// Largest third difference of a column (the jerk, in its units/s³).
    fn max_jerk(x: &[f64], dt: f64) -> f64 {
        (3..x.len())
            .map(|i| ((x[i] - 3.0 * x[i - 1] + 3.0 * x[i - 2] - x[i - 3]) / dt.powi(3)).abs())
            .fold(0.0, f64::max)
    }

    /// A live run on the kinematic backend, logging to `log`.
    fn live_run(
        log: Option<&std::path::Path>,
    ) -> (runner::RunHandle, Receiver<LiveEvent>, Arc<AtomicBool>) {
        let model = RobotModel::default_model();
        let mut opts = RunOptions::new(&model);
        opts.realtime = false;
        opts.log_path = log.map(|l| l.to_path_buf());
        let program = interactive_program(None, Some(&model));
        let stop_flag = program.stop_flag();
        opts.labels = Some(program.labels());
        let (tx, events) = unbounded();
        let producer = producer(model.clone(), LiveConfig::default(), program, tx);
        let backend = Box::new(KinematicBackend::new(&model, model.home_joints()));
        let h = runner::start(&model, backend, opts, producer).unwrap();
        (h, events, stop_flag)
    }

    #[test]
    fn now_blends_out_of_a_moving_sine() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("now.csv");
        let (h, events, stop_flag) = live_run(Some(log.as_path()));
        let sine = r#"play(sine(#{ axis: "x", amplitude: 5, freq: 1, duration: 30 }))"#;
        h.control.send(ControlMsg::Eval(sine.into())).unwrap();
        h.control.send(ControlMsg::Eval(sine.into())).unwrap();
        std::thread::sleep(Duration::from_millis(1600));
        let before = h.status.read();
        assert!(
            before.target[0].abs() > 1e-4,
            "the sine is moving: {:?}",
            before.target
        );
        stop_flag.store(true, Ordering::SeqCst);
        h.control
            .send(ControlMsg::Now(Box::new(ControlMsg::Goto {
                target: [0.0, 0.0, 0.01, 0.0, 0.0, 0.0],
                duration: 0.0,
            })))
            .unwrap();
        assert_eq!(next(&events), LiveEvent::Replaced { dropped: 1 });
        match next(&events) {
            LiveEvent::Done { what, seconds } => {
                assert_eq!(what, "goto");
                assert!((0.5..1.0).contains(&seconds), "{seconds}");
            }
            e => panic!("not done: {e}"),
        }
        std::thread::sleep(Duration::from_millis(60));
        let s = h.status.read();
        assert!(
            (s.target[2] - 0.01).abs() < 1e-9 && s.target[0].abs() < 1e-9,
            "{:?}",
            s.target
        );
        h.control.send(ControlMsg::Quit).unwrap();
        h.join();

        // The hand-over is as smooth as the motions: no stop, no jump.
        let l = crate::report::read::RunLog::read(&log).unwrap();
        let limits = &RobotModel::default_model().limits;
        for axis in [0, 2] {
            let j = max_jerk(&l.setpoint[axis], 1e-3) * 1e-3;
            assert!(
                j < 0.2 * limits.stop_jerk[axis],
                "axis {axis}: jerk {j} m/s³"
            );
        }
        // No brake to rest between the sine and the goto: the speed never
        // drops to zero before the goto's end.
        let x = &l.setpoint[0];
        let cut = x.iter().rposition(|v| v.abs() > 1e-6).unwrap();
        let still = (1..cut).filter(|&i| x[i] == x[i - 1]).count();
        assert!(still < 1600, "held {still} ticks while moving");
    }

    /// A key held for `d`: `Drive` at `vz` (m/s) upwards, refreshed every
    /// 100 ms, then released.
    fn hold_key(h: &runner::RunHandle, vz: f64, d: Duration) {
        let t0 = std::time::Instant::now();
        while t0.elapsed() < d {
            h.control
                .send(ControlMsg::Drive([0.0, 0.0, vz, 0.0, 0.0, 0.0]))
                .unwrap();
            std::thread::sleep(Duration::from_millis(100));
        }
        h.control.send(ControlMsg::Drive([0.0; 6])).unwrap();
    }

    #[test]
    fn drive_moves_while_refreshed_and_stops_short_of_a_limit() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("drive.csv");
        let side = dir.path().join("side.csv");
        let (h, events, _stop) = live_run(Some(log.as_path()));
        std::thread::sleep(Duration::from_millis(100));
        h.start_side_log(&side).unwrap();
        // 20 mm/s up for 0.5 s, refreshed every 100 ms, then released.
        hold_key(&h, 0.02, Duration::from_millis(500));
        std::thread::sleep(Duration::from_millis(400));
        let z = h.status.read().target[2];
        assert!((z - 0.010).abs() < 0.002, "about 20 mm/s × 0.5 s: z = {z}");
        std::thread::sleep(Duration::from_millis(100));
        assert_eq!(h.status.read().target[2], z, "at rest after the release");
        let side_log = h.stop_side_log().expect("the side log");
        assert!(side_log.rows > 900, "{side_log:?}");

        // A lapsed lease stops the drive too: one Drive message, no refresh.
        h.control
            .send(ControlMsg::Drive([0.0, 0.0, -0.02, 0.0, 0.0, 0.0]))
            .unwrap();
        std::thread::sleep(Duration::from_millis(1500));
        let z2 = h.status.read().target[2];
        assert!(
            z - z2 > 0.005 && z - z2 < 0.015,
            "moved for the 0.5 s lease: {z} → {z2}"
        );

        // Held towards the workspace's edge: brakes short of it, says so once.
        hold_key(&h, 0.1, Duration::from_secs(6));
        match next(&events) {
            LiveEvent::Warning(w) => assert!(w.contains("limit ahead"), "{w}"),
            e => panic!("not a warning: {e}"),
        }
        if let Ok(e) = events.try_recv() {
            panic!("one warning only, then {e}");
        }
        let s = h.status.read();
        let model = RobotModel::default_model();
        assert!(s.target[2] > 0.05, "it went up: {:?}", s.target);
        assert!(unreachable(&model, &s.target).is_none());
        h.control.send(ControlMsg::Quit).unwrap();
        let summary = h.join();
        assert_eq!(
            summary.counters.rejected, 0,
            "the control thread never saw an unreachable pose"
        );

        let l = crate::report::read::RunLog::read(&log).unwrap();
        let j = max_jerk(&l.setpoint[2], 1e-3) * 1e-3;
        let cfg = LiveConfig::default();
        // The third difference of trapezoid-integrated samples reaches 1.25 J
        // where the jerk switches on.
        assert!(j <= cfg.drive_jerk.0 * 1.3, "jerk {j} m/s³");
        let s = crate::report::read::RunLog::read(&side).unwrap();
        assert_eq!(s.len() as u64, side_log.rows);
        assert!(
            s.tick.windows(2).all(|w| w[1] == w[0] + 1),
            "every tick in the side log"
        );
    }
}

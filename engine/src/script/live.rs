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
use crate::robot::RobotModel;
use crate::runner::{ControlMsg, ProducerContext, RingSink};
use crate::stream::Setpoint;
use crate::units::coords_from_si;
use crossbeam::channel::{Receiver, Sender, TryRecvError};
use std::collections::VecDeque;
use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// How the live engine behaves.
#[derive(Clone, Debug)]
pub struct LiveConfig {
    /// Depth of the run's pose stream (setpoints); must match `RunOptions::ring_depth`.
    pub ring_depth: usize,
    /// Hold setpoints kept queued while idle (≈ ms of latency to a new motion; typical 10).
    pub idle_lead: usize,
    /// Jog and goto speed without `over`: (m/s, rad/s), typical (0.02, 10°/s).
    pub jog_speed: (f64, f64),
    /// Shortest jog or goto (s), typical 0.3.
    pub min_duration: f64,
    /// Control period (s), 0.001.
    pub period: f64,
}

impl Default for LiveConfig {
    fn default() -> Self {
        LiveConfig {
            ring_depth: 20,
            idle_lead: 10,
            jog_speed: (0.02, 10f64.to_radians()),
            min_duration: 0.3,
            period: 1e-3,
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
    /// A stop ended the motion and emptied `dropped` queued jobs.
    Stopped { dropped: usize },
    /// The control loop ended the run (estop, fault): the session is over.
    Ended,
}

impl fmt::Display for LiveEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LiveEvent::Done { what, seconds } => write!(f, "done: {what} ({seconds:.3} s)"),
            LiveEvent::Value(v) => write!(f, "{v}"),
            LiveEvent::Error(e) => write!(f, "error: {e}"),
            LiveEvent::Stopped { dropped: 0 } => write!(f, "stopped"),
            LiveEvent::Stopped { dropped } => {
                write!(f, "stopped ({dropped} queued motions dropped)")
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
    quit: bool,
    ended: bool,
}

impl LiveSink {
    fn new(ring: RingSink, control: Receiver<ControlMsg>, model: RobotModel, period: f64) -> Self {
        LiveSink {
            ring,
            control,
            model,
            queue: VecDeque::new(),
            dropped: 0,
            last: Kin::default(),
            pushed: 0,
            period,
            speed: 1.0,
            stop: false,
            quit: false,
            ended: false,
        }
    }

    /// Read every waiting control message.
    fn poll(&mut self) {
        loop {
            match self.control.try_recv() {
                Ok(ControlMsg::Stop) => {
                    // A stop empties what was queued before it, not what follows.
                    self.stop = true;
                    self.dropped += self.queue.len();
                    self.queue.clear();
                }
                Ok(ControlMsg::Quit) | Err(TryRecvError::Disconnected) => {
                    self.quit = true;
                    return;
                }
                Ok(ControlMsg::Speed(k)) => {
                    if k.is_finite() && k > 0.0 {
                        self.speed = k;
                    }
                }
                Ok(msg) => self.queue.push_back(msg),
                Err(TryRecvError::Empty) => return,
            }
        }
    }

    fn interrupted(&self) -> bool {
        self.stop || self.quit || self.ended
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
        if sp.vel.iter().chain(&sp.acc).all(|x| x.abs() <= 1e-12) {
            return sp.pose;
        }
        let mut ramp = StopRamp::new(
            &self.model.limits,
            self.period,
            AxisState {
                p: sp.pose,
                v: sp.vel,
                a: sp.acc,
            },
        );
        for _ in 0..100_000 {
            if ramp.step() {
                break;
            }
        }
        ramp.state.p
    }

    /// Brake from the last pushed state to rest on the stop ramp.
    fn brake(&mut self) {
        let moving = self
            .last
            .v
            .iter()
            .chain(&self.last.a)
            .any(|x| x.abs() > 1e-12);
        if !moving {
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
                    self.send(LiveEvent::Value(v.to_string()));
                }
            }
            Err(_) if interrupted => {}
            Err(e) => self.send(LiveEvent::Error(e.to_string())),
        }
        // A motion that ends moving (or was refused mid-way) comes to rest.
        self.sink().brake();
    }

    /// A minimum-jerk move to `target` (m, rad), checked before it starts.
    fn goto(&mut self, target: [f64; 6], duration: f64, what: &str) {
        if let Some(why) = unreachable(&self.sink().model, &target) {
            self.send(LiveEvent::Error(format!(
                "{what}: {why}; the platform did not move"
            )));
            return;
        }
        let from = self.sink().last.p;
        let d = if duration > 0.0 {
            duration
        } else {
            let (lin, ang) = self.cfg.jog_speed;
            (0..6)
                .map(|i| (target[i] - from[i]).abs() / if i < 3 { lin } else { ang })
                .fold(self.cfg.min_duration, f64::max)
        };
        let c = coords_from_si(target);
        let src = format!(
            "play(move_to(pose({:.9}, {:.9}, {:.9}, {:.9}, {:.9}, {:.9}), {d:.6}));",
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
            ControlMsg::Stop | ControlMsg::Speed(_) | ControlMsg::Quit => {}
        }
    }

    fn run(mut self) -> Result<(), String> {
        let idle_lead = self.cfg.idle_lead.clamp(1, self.cfg.ring_depth.max(1));
        let depth = self.cfg.ring_depth.max(1);
        loop {
            self.sink().poll();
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
            if s.stop {
                s.stop = false;
                let dropped = std::mem::take(&mut s.dropped);
                s.brake();
                // Raised by the prompt before it sent the Stop just read.
                self.stop_flag.store(false, Ordering::SeqCst);
                self.send(LiveEvent::Stopped { dropped });
                continue;
            }
            if let Some(msg) = s.queue.pop_front() {
                self.job(msg);
                continue;
            }
            // Idle: keep `idle_lead` hold setpoints queued.
            if depth - s.ring.vacant() < idle_lead {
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
        let sink = LiveSink::new(ctx.sink, ctx.control, model, cfg.period);
        let live = Live {
            program,
            sink: Some(sink),
            stop_flag,
            events,
            cfg,
        };
        live.run()
    })
}

/// The interactive program of a prompt started in `dir`: imports from there,
/// `stdlib/` and `MPSCRIPT_PATH`.
pub fn interactive_program(dir: Option<std::path::PathBuf>) -> Program {
    Program::interactive("<input>", ScriptConfig::for_script_dir(dir))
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
        let mut opts = RunOptions::new(&model);
        opts.realtime = false;
        let program = interactive_program(None);
        let stop_flag = program.stop_flag();
        opts.labels = Some(program.labels());
        let (tx, events) = unbounded();
        let producer = producer(model.clone(), LiveConfig::default(), program, tx);
        let backend = Box::new(KinematicBackend::new(&model, model.home_joints()));
        let h = runner::start(&model, backend, opts, producer).unwrap();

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
}

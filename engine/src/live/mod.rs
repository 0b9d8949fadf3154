//! The live engine behind an interactive prompt: [`producer`] is the script
//! thread's body of an open-ended run that evaluates what the prompt sends.
//!
//! - `mod.rs` (here): the loop, the messages it takes ([`ControlMsg`]) and
//!   the events it gives back ([`LiveEvent`]);
//! - [`sink`]: [`LiveSink`], the checked setpoint sink;
//! - [`command`]: the prompt's short command language (`jog`, `goto`, …).
//!
//! The prompt (another thread) only sends [`ControlMsg`]s; the script thread
//! owns the [`Program`] and does, forever:
//!
//! 1. read the control channel: `Eval`/`Jog`/`Goto` queue a job, `Stop`
//!    empties the queue, `Quit` ends the loop (the feed override is no
//!    message: the prompt sets it with [`crate::run::RunControl::feed`], and
//!    the sink reads it at every setpoint, so the motion playing now speeds
//!    up or slows down on a ramp, and every following one);
//! 2. run the next job: a line of Rhai through [`Program::eval_line`] (a
//!    `play` samples into a [`LiveSink`] and blends smoothly from the last
//!    pushed state), a jog or goto as a minimum-jerk move whose target was
//!    checked against every limit first;
//! 3. with nothing queued, push one setpoint at rest marked `SP_IDLE` and
//!    block on the channel: the control thread holds the platform by itself
//!    (no underrun, however long the next line takes to evaluate — a
//!    `loop { }` at the prompt starves nothing), and takes a new motion's
//!    first setpoint on the tick after it is pushed.
//!
//! The continuous jog does not pass through here: the prompt writes the
//! velocity into the run's [`crate::jog::DriveCell`] and the control thread
//! makes the motion ([`crate::jog`]); this loop only waits while a jog
//! moves, says when it braked short of a limit, and starts the next motion
//! where the jog left the platform.
//!
//! The [`LiveSink`] polls the channel between setpoints, so `stop` ends a long
//! `play` at once: the queue is emptied and the platform brakes on the
//! control thread's own jerk-limited stop profile, computed here as
//! setpoints: a motion stop never ends the run. Every setpoint, and the pose
//! where a stop ramp from it would come to rest, is checked with
//! [`crate::kinematics::check`] before it is pushed: a motion heading out of
//! reach is refused (the line fails with a message) and the platform brakes
//! short of the limit; the control thread never sees a pose it would reject.
//!
//! `Quit` (or the end of the channel) brakes to rest and returns: the control
//! thread then ends the run cleanly and the log is flushed.

pub mod command;
mod probe;
pub mod sink;
#[cfg(test)]
mod tests;

use crate::kinematics::why_unreachable;
use crate::pose::AXES;
use crate::robot::RobotModel;
use crate::run::ProducerContext;
use crate::script::lookahead::LookAhead;
use crate::script::{Program, ScriptConfig};
use crate::script::{SetpointSink, Stop};
use crate::signals::Signals;
use crate::source::{Lead, StreamState, TimedPoseSource};
use crate::stream::Setpoint;
use crate::units::coords_from_si;
pub use command::Pace;
use crossbeam::channel::Sender;
pub use probe::{ProbeSample, StreamProbe};
pub use sink::LiveSink;
use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Messages to the live engine's script thread (from the prompt).
#[derive(Clone, Debug, PartialEq)]
pub enum ControlMsg {
    /// Smooth stop: end the motion (and a jog) and empty the queue.
    Stop,
    /// Play a script file's source, `name` naming it in messages and error
    /// locations, its imports searched in `dir` (its folder) first: after
    /// what is queued, or in place of the running motion inside a
    /// [`ControlMsg::Now`].
    Replace {
        source: String,
        name: String,
        dir: Option<std::path::PathBuf>,
    },
    /// Evaluate one line of script against the live engine.
    Eval(String),
    /// Jog: a relative move `[x, y, z, roll, pitch, yaw]` (m, rad) at `pace`.
    Jog { delta: [f64; 6], pace: Pace },
    /// A minimum-jerk move to `target` `[x, y, z, roll, pitch, yaw]` relative
    /// to home (m, rad) at `pace`; an axis that is `None` keeps its value.
    Goto {
        target: [Option<f64>; 6],
        pace: Pace,
    },
    /// A streamed pose `[x, y, z, roll, pitch, yaw]` relative to home (m,
    /// rad), with the sender's time `t` (s) if it gave one: followed by the
    /// timed-pose source ([`crate::source::TimedPoseSource`]) from where the
    /// platform is, until the stream goes quiet or a job or stop comes.
    Pose { t: Option<f64>, pose: [f64; 6] },
    /// A streamed velocity `[x, y, z, roll, pitch, yaw]` (m/s, rad/s): the
    /// same source, the same stale rule.
    Twist([f64; 6]),
    /// Replace the running motion by this one, blending out of its state
    /// (velocity and acceleration included); the queue is emptied.
    Now(Box<ControlMsg>),
    /// Finish: no more input.
    Quit,
}

/// How the live engine behaves.
#[derive(Clone, Debug)]
pub struct LiveConfig {
    /// Control period (s), 0.001.
    pub period: f64,
    /// The controller's motor-current budget: a setpoint that needs more
    /// current than it allows is refused (see [`LiveSink`]).
    pub budget: Option<crate::script::budget::BudgetConfig>,
    /// How much of a played motion (s, from its start) is checked against
    /// the reach, the braking reach and the budget before any of it is
    /// pushed: a motion that breaks one there is refused with the platform
    /// where it was. Beyond it each pushed setpoint is still checked, and
    /// the platform brakes short of a violation. Default
    /// [`CHECK_AHEAD_SECONDS`](crate::source::CHECK_AHEAD_SECONDS).
    pub check_ahead: f64,
    /// Measures streamed poses' way to the control thread (`mpscript
    /// bench remote`); `None` in a run.
    pub probe: Option<Arc<StreamProbe>>,
}

impl Default for LiveConfig {
    fn default() -> Self {
        LiveConfig {
            period: 1e-3,
            budget: None,
            check_ahead: crate::source::CHECK_AHEAD_SECONDS,
            probe: None,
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
    /// A streamed pose or velocity went quiet for the stale time: the
    /// platform braked to a hold.
    Stale,
    /// A streamed target was refused (beyond a limit ahead): the platform
    /// braked short of it and holds.
    StreamRefused(String),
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
            LiveEvent::Stale => write!(f, "the stream went quiet: the platform braked to a hold"),
            LiveEvent::StreamRefused(why) => write!(f, "stream refused: {why}"),
            LiveEvent::Ended => write!(f, "the engine stopped"),
        }
    }
}

struct Live {
    program: Program,
    sink: Option<LiveSink>,
    stop_flag: Arc<AtomicBool>,
    events: Sender<LiveEvent>,
    signals: Arc<Signals>,
    /// The jog counters last seen ([`crate::jog::DriveCell`]).
    jog_blocked: u64,
    jog_ended: u64,
    /// The last job was cut short by a `Now`.
    cut: bool,
    probe: Option<Arc<StreamProbe>>,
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
        self.eval_in(src, what, None);
    }

    /// [`Live::eval`]; with `file` (name, folder) the source is that file's:
    /// located in it, its imports searched in its folder first.
    fn eval_in(&mut self, src: &str, what: &str, file: Option<(&str, Option<&std::path::Path>)>) {
        let Some(sink) = self.sink.take() else {
            return;
        };
        let (last, speed, before) = (sink.last, sink.speed(), sink.pushed);
        self.program.attach(sink);
        self.program.set_state(last);
        self.program.set_speed(speed);
        let r = match file {
            Some((name, dir)) => self.program.eval_file(src, name, dir),
            None => self.program.eval_line(src),
        };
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
                    self.send(LiveEvent::Value(crate::script::value::show(&v)));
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
    fn goto(&mut self, target: [f64; 6], pace: Pace, what: &str) {
        // Said here in the command's own words (the verb would quote the
        // generated line).
        let refuse =
            |why: String| LiveEvent::Error(format!("{what}: {why}; the platform did not move"));
        if let Some(why) = why_unreachable(&self.sink().model, &target) {
            self.send(refuse(why));
            return;
        }
        let min_duration = self.program.config().jog.min_duration;
        let s = self.sink();
        let duration = match pace {
            Pace::Auto => 0.0,
            Pace::Over(d) => d,
            Pace::At { linear, angular } => {
                // The peak speed of a minimum-jerk move is 1.875 times its mean.
                let d: [f64; 6] = std::array::from_fn(|i| target[i] - s.last.p[i]);
                let lin = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() / linear;
                let ang = d[3..].iter().fold(0.0f64, |m, v| m.max(v.abs())) / angular;
                (1.875 * lin.max(ang)).max(min_duration)
            }
        };
        if duration > 0.0 {
            let limits = &s.model.limits;
            let speed = s.speed();
            let played = duration / speed;
            let why = crate::script::play_mod::too_fast(
                limits, &s.last, &target, played, s.period, speed,
            );
            if let Some(why) = why {
                self.send(refuse(why));
                return;
            }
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

    /// Follow streamed poses or velocities through the timed-pose source,
    /// keeping the ring [`STREAM_LEAD`] setpoints deep (a pose reaches the
    /// control thread within one period more than that of its arrival),
    /// deeper while the control thread keeps finding it empty ([`Lead`], up
    /// to [`STREAM_LEAD_MAX`]), until the stream is stale and at rest, a job
    /// is queued, or a stop comes.
    fn stream(&mut self) {
        let s = self.sink();
        let limits = s.model.limits;
        let from = s.last.state;
        let mut src = TimedPoseSource::new(&limits, s.period, limits.stale, from);
        let events = self.events.clone();
        let probe = self.probe.clone();
        let mut stamps = Vec::new();
        let mut lead = Lead::new(STREAM_LEAD, STREAM_LEAD_MAX);
        let start = std::time::Instant::now();
        loop {
            let s = self.sink();
            while let Some(msg) = s.stream_in.pop_front() {
                match msg {
                    ControlMsg::Pose { t, pose } => {
                        src.pose(t, pose);
                        stamps.extend(probe.as_ref().and_then(|p| p.take()));
                    }
                    ControlMsg::Twist(vel) => {
                        src.twist(vel);
                    }
                    _ => {}
                }
            }
            if s.interrupted() || !s.queue.is_empty() {
                return;
            }
            lead.watch(
                SetpointSink::underruns(&s.ring).unwrap_or(0),
                start.elapsed().as_secs_f64(),
            );
            while s.ring.queued() < lead.depth() {
                let step = src.step();
                if step.went_stale {
                    let _ = events.send(LiveEvent::Stale);
                }
                let sp = Setpoint {
                    state: step.state,
                    label: s.last.label,
                    ..Setpoint::default()
                };
                let ahead = s.ring.queued();
                // When the control thread takes it, by the take clock.
                let taken_in = s.ring.taken_in(s.period);
                match s.push(sp) {
                    Ok(()) => {
                        if let Some(p) = &probe {
                            p.pushed(&mut stamps, ahead, taken_in);
                        }
                    }
                    Err(Stop::Refused(why)) => {
                        s.brake();
                        let _ = events.send(LiveEvent::StreamRefused(why));
                        s.stream_in.clear();
                        return;
                    }
                    Err(_) => return,
                }
            }
            if src.stream() == StreamState::Stale && s.stream_in.is_empty() {
                return;
            }
            s.wait_message(STREAM_POLL);
        }
    }

    fn job(&mut self, msg: ControlMsg) {
        match msg {
            ControlMsg::Eval(src) => self.eval(&src, "input"),
            ControlMsg::Replace { source, name, dir } => self.eval_in(
                &source,
                &format!("run {name}"),
                Some((&name, dir.as_deref())),
            ),
            ControlMsg::Jog { delta, pace } => {
                let from = self.sink().last.p;
                let target = std::array::from_fn(|i| from[i] + delta[i]);
                let what = match delta.iter().position(|v| *v != 0.0) {
                    Some(i) if delta.iter().filter(|v| **v != 0.0).count() == 1 => {
                        let c = coords_from_si(delta);
                        format!("jog {} {:+}", AXES[i], c[i])
                    }
                    _ => "jog".into(),
                };
                self.goto(target, pace, &what);
            }
            ControlMsg::Goto { target, pace } => {
                let from = self.sink().last.p;
                let target = std::array::from_fn(|i| target[i].unwrap_or(from[i]));
                self.goto(target, pace, "goto");
            }
            // Read by the sink's poll; never queued.
            ControlMsg::Stop
            | ControlMsg::Quit
            | ControlMsg::Now(_)
            | ControlMsg::Pose { .. }
            | ControlMsg::Twist(_) => {}
        }
    }

    /// The jog's warnings, and where a jog left the platform: the next
    /// motion starts there.
    fn follow_jogs(&mut self) {
        let jog = &self.signals.jog;
        let (blocked, ended) = (jog.blocked(), jog.ended());
        if blocked != self.jog_blocked {
            self.jog_blocked = blocked;
            self.send(LiveEvent::Warning(
                "jog: a limit ahead, stopping short of it (jog the other way, or leave with Esc)"
                    .into(),
            ));
        }
        if ended != self.jog_ended {
            self.jog_ended = ended;
            let rest = jog.rest();
            self.sink().moved_to(rest);
        }
    }

    fn run(mut self) {
        // At rest at home until the first motion (the control thread
        // approaches it first if the platform is elsewhere).
        self.sink().mark_idle();
        loop {
            self.sink().poll();
            self.follow_jogs();
            let s = self.sink();
            if s.ring.stopping() {
                s.ended = true;
            }
            if s.ended {
                self.send(LiveEvent::Ended);
                return;
            }
            if s.quit {
                s.brake();
                return;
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
                s.mark_idle();
                // A stop ends a jog too (on the jog's own profile).
                self.signals.jog.command([0.0; 6]);
                // Raised by the prompt before it sent the Stop just read.
                self.stop_flag.store(false, Ordering::SeqCst);
                if std::mem::take(&mut self.cut) || moving || dropped > 0 {
                    self.send(LiveEvent::Stopped { dropped });
                }
                continue;
            }
            if self.signals.jog.active() {
                // A jog runs until it comes to rest; jobs wait.
                self.sink().wait_message(JOG_POLL);
                continue;
            }
            if let Some(msg) = self.sink().queue.pop_front() {
                self.job(msg);
                // What was streamed while a job played is stale by now.
                self.sink().stream_in.clear();
                self.sink().mark_idle();
                continue;
            }
            if !self.sink().stream_in.is_empty() {
                self.stream();
                self.sink().mark_idle();
                continue;
            }
            // Idle: the control thread holds by itself; wait for the prompt.
            self.sink().wait_message(IDLE_POLL);
        }
    }
}

/// How long the idle loop waits for a message before it looks at the run
/// and the jog again (the prompt's messages wake it at once).
const IDLE_POLL: Duration = Duration::from_millis(20);
/// The same while a jog moves.
const JOG_POLL: Duration = Duration::from_millis(2);
/// The same while a stream plays (a message wakes it at once).
const STREAM_POLL: Duration = Duration::from_micros(300);
/// Setpoints a stream keeps in the ring: its latency to the control thread
/// in periods, less one (the wait for the tick after the push), and its
/// margin against a late wake-up of this thread.
pub const STREAM_LEAD: usize = 1;
/// The deepest a stream's lead grows on a machine that keeps waking this
/// thread late ([`Lead`]).
pub const STREAM_LEAD_MAX: usize = 4;

/// Build the script thread's body for a live, open-ended run, and the
/// sender of its control messages.
///
/// `program` is the interactive program (from [`interactive_program`]);
/// its stop flag must be raised by the prompt *before* it sends
/// [`ControlMsg::Stop`] or `Quit` (so a busy script is aborted too); the
/// live engine lowers it once the stop is handled. `events` receives what
/// the prompt should print. The run should be open-ended
/// (`ControlConfig::open_ended`): an underrun then holds and rejoins but
/// never ends the session.
pub fn producer(
    model: RobotModel,
    cfg: LiveConfig,
    program: Program,
    events: Sender<LiveEvent>,
) -> (crate::run::ScriptBody, Sender<ControlMsg>) {
    let (tx, rx) = crossbeam::channel::unbounded();
    let body: crate::run::ScriptBody = Box::new(move |ctx: ProducerContext| {
        let stop_flag = program.stop_flag();
        let look =
            LookAhead::new(&model, cfg.budget)?.with_names(program.origins(), program.labels());
        let mut sink = LiveSink::new(ctx.sink, rx, model, look);
        sink.period = cfg.period;
        sink.check_ahead = cfg.check_ahead;
        sink.signals = Some(ctx.signals.clone());
        let live = Live {
            program,
            sink: Some(sink),
            stop_flag,
            events,
            signals: ctx.signals,
            jog_blocked: 0,
            jog_ended: 0,
            cut: false,
            probe: cfg.probe.clone(),
        };
        live.run();
        Ok(())
    });
    (body, tx)
}

/// The interactive program of a prompt started in `dir`: imports from there,
/// `stdlib/` and `MPSCRIPT_PATH`; `jog`, `go_to` and `go_home` check their
/// targets against `model` before anything moves.
pub fn interactive_program(dir: Option<std::path::PathBuf>, model: Option<&RobotModel>) -> Program {
    let mut cfg = ScriptConfig::for_script_dir(dir);
    cfg.reach = model.map(|m| Arc::new(m.clone()));
    cfg.home = model.map(|m| m.home);
    Program::interactive("<input>", cfg)
}

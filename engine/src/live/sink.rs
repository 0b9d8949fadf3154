//! The live engine's setpoint sink: every setpoint checked against the
//! robot's limits before it is pushed (the dry run's checks, by a
//! [`LookAhead`], and the braking reach), the control channel read between
//! pushes.

use super::ControlMsg;
use crate::filter::StopRamp;
use crate::kinematics::why_unreachable;
use crate::motion::Kin;
use crate::pose::State;
use crate::robot::{PoseLimits, RobotModel};
use crate::script::lookahead::{LookAhead, Snapshot};
use crate::source::{RingSink, SetpointSink, Stop, CHECK_AHEAD_SECONDS};
use crate::stream::{Setpoint, SP_IDLE};
use crate::units::format_pose;
use crossbeam::channel::{Receiver, RecvTimeoutError, TryRecvError};
use std::collections::VecDeque;
use std::time::Duration;

/// A prompt's session is open-ended (an idle prompt holds, an underrun
/// never ends it); every setpoint is checked before it is pushed, so the
/// control thread need not brake ahead.
impl crate::source::Source for LiveSink {
    const OPEN_ENDED: bool = true;
    const BRAKE_AHEAD: bool = false;
}

/// Streamed messages kept while the live engine is busy: the newest win.
pub const STREAM_BACKLOG: usize = 64;

/// The setpoint sink of the live engine: checks each setpoint, pushes it
/// into the run's ring (blocking while it is full), and reads the control
/// channel between pushes.
pub struct LiveSink {
    pub(super) ring: RingSink,
    control: Receiver<ControlMsg>,
    pub(super) model: RobotModel,
    /// Jobs waiting, in order.
    pub(super) queue: VecDeque<ControlMsg>,
    /// Streamed poses and velocities not yet taken (the newest
    /// [`STREAM_BACKLOG`] at most).
    pub(super) stream_in: VecDeque<ControlMsg>,
    /// Jobs a stop or a `now` dropped since the last report.
    pub(super) dropped: usize,
    /// The last pushed state.
    pub(super) last: Kin,
    pub(super) pushed: u64,
    pub(super) period: f64,
    pub(super) stop: bool,
    /// A `Now` message arrived: end the running motion without braking.
    pub(super) replace: bool,
    pub(super) quit: bool,
    pub(super) ended: bool,
    /// The last push was the idle mark ([`SP_IDLE`]).
    idle: bool,
    /// Every limit of the dry run, the motor-current budget with them,
    /// for each setpoint before it is pushed.
    pub(super) look: LookAhead,
    /// While a motion is checked ahead: where the look-ahead was in the
    /// pushed stream, and the offset (s) from the motion's times to the
    /// stream's.
    ahead: Option<(Snapshot, f64)>,
    /// Seconds of a played motion checked before any of it is pushed
    /// ([`LiveConfig::check_ahead`](super::LiveConfig::check_ahead)).
    pub(super) check_ahead: f64,
    /// The run's signals: the engine's tick count (`time()`), the feed
    /// override ([`LiveSink::speed`]).
    pub(super) signals: Option<std::sync::Arc<crate::signals::Signals>>,
}

impl LiveSink {
    pub(super) fn new(
        ring: RingSink,
        control: Receiver<ControlMsg>,
        model: RobotModel,
        look: LookAhead,
    ) -> Self {
        LiveSink {
            ring,
            control,
            model,
            queue: VecDeque::new(),
            stream_in: VecDeque::with_capacity(STREAM_BACKLOG),
            dropped: 0,
            last: Kin::default(),
            pushed: 0,
            period: 1e-3,
            stop: false,
            replace: false,
            quit: false,
            ended: false,
            idle: false,
            look,
            ahead: None,
            check_ahead: CHECK_AHEAD_SECONDS,
            signals: None,
        }
    }

    /// The operator's feed override ([`crate::run::RunControl::feed`]);
    /// 1 (as written) without the run's signals.
    pub(super) fn speed(&self) -> f64 {
        self.signals.as_ref().map_or(1.0, |s| s.feed.get())
    }

    /// Whether the last pushed state moves (velocity or acceleration).
    pub(super) fn moving(&self) -> bool {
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
                self.stream_in.clear();
            }
            ControlMsg::Quit => self.quit = true,
            ControlMsg::Now(msg) => {
                self.replace = true;
                self.dropped += self.queue.len();
                self.queue.clear();
                self.queue.push_back(*msg);
            }
            msg @ (ControlMsg::Pose { .. } | ControlMsg::Twist(_)) => {
                if self.stream_in.len() >= STREAM_BACKLOG {
                    self.stream_in.pop_front();
                }
                self.stream_in.push_back(msg);
            }
            msg => self.queue.push_back(msg),
        }
    }

    /// Wait up to `timeout` for a control message, then read every other
    /// one waiting.
    pub(super) fn wait_message(&mut self, timeout: Duration) {
        match self.control.recv_timeout(timeout) {
            Ok(msg) => self.handle(msg),
            Err(RecvTimeoutError::Disconnected) => self.quit = true,
            Err(RecvTimeoutError::Timeout) => {}
        }
        self.poll();
    }

    /// Read every waiting control message.
    pub(super) fn poll(&mut self) {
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

    pub(super) fn interrupted(&self) -> bool {
        self.stop || self.replace || self.quit || self.ended
    }

    /// Push without checks; `Err` when the run is over. The look-ahead
    /// follows.
    fn push_raw(&mut self, mut sp: Setpoint) -> Result<(), Stop> {
        self.end_ahead();
        sp.t = self.pushed as f64 * self.period;
        self.look.follow(&sp);
        self.enqueue(sp)
    }

    /// The look-ahead back where the pushed stream is, after a motion was
    /// checked ahead.
    fn end_ahead(&mut self) {
        if let Some((snapshot, _)) = self.ahead.take() {
            self.look.restore(snapshot);
        }
    }

    /// Into the ring, its time the stream's; `Err` when the run is over.
    fn enqueue(&mut self, mut sp: Setpoint) -> Result<(), Stop> {
        sp.t = self.pushed as f64 * self.period;
        if self.ring.push(sp).is_err() {
            self.ended = true;
            return Err(Stop::Requested);
        }
        self.pushed += 1;
        self.idle = sp.flags & SP_IDLE != 0;
        self.last = Kin {
            label: sp.label,
            ..Kin::from(sp.state)
        };
        Ok(())
    }

    /// Nothing more to play for now: one setpoint at rest at the last pose
    /// marked [`SP_IDLE`] (once), after which the control thread holds
    /// there by itself, counts no underrun, and lets the operator jog.
    pub(super) fn mark_idle(&mut self) {
        if self.idle || self.moving() {
            return;
        }
        let _ = self.push_raw(Setpoint {
            state: State::rest(self.last.p),
            label: self.last.label,
            flags: SP_IDLE,
            ..Setpoint::default()
        });
    }

    /// The platform was moved by the control thread itself (a jog) and
    /// rests at `p`: the next motion starts there.
    pub(super) fn moved_to(&mut self, p: [f64; 6]) {
        self.end_ahead();
        self.look.rest_at(p);
        self.last = Kin {
            label: self.last.label,
            ..Kin::rest(p)
        };
    }

    /// Where a stop ramp from `sp` comes to rest (m, rad).
    fn rest_of(&self, sp: &Setpoint) -> [f64; 6] {
        rest_of(&self.model.limits, self.period, sp)
    }

    /// Brake from the last pushed state to rest on the stop ramp.
    pub(super) fn brake(&mut self) {
        if !self.moving() {
            return;
        }
        let mut ramp = StopRamp::new(&self.model.limits, self.period, self.last.state);
        for _ in 0..100_000 {
            let at_rest = ramp.step();
            let sp = Setpoint {
                state: ramp.state,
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
    let s = sp.state;
    if s.v.iter().chain(&s.a).all(|x| x.abs() <= 1e-12) {
        return s.p;
    }
    StopRamp::new(limits, period, s).rest(100_000)
}

impl SetpointSink for LiveSink {
    fn push(&mut self, mut sp: Setpoint) -> Result<(), Stop> {
        self.end_ahead();
        self.poll();
        if self.interrupted() {
            return Err(Stop::Requested);
        }
        sp.t = self.pushed as f64 * self.period;
        if let Some(why) = self.refusal(&sp) {
            return Err(Stop::Refused(format!(
                "{why}; the platform stopped short of it"
            )));
        }
        self.enqueue(sp)
    }

    /// A played motion is checked (its first `check_ahead` seconds) before
    /// any of it is pushed.
    fn engine_time(&self) -> Option<f64> {
        let s = self.signals.as_ref()?;
        Some(s.ticks.load(std::sync::atomic::Ordering::Relaxed) as f64 * self.period)
    }

    fn check_ahead_seconds(&self) -> f64 {
        self.check_ahead
    }

    fn next_take(&self) -> Option<u64> {
        SetpointSink::next_take(&self.ring)
    }

    fn underruns(&self) -> Option<u64> {
        SetpointSink::underruns(&self.ring)
    }

    /// The operator's `speed`: it acts on the motion playing now as well.
    fn feed(&self) -> Option<f64> {
        Some(self.speed())
    }

    /// Checked from where the pushed stream is, in its time; the stream
    /// is left as it was.
    fn check_ahead(&mut self, sp: &Setpoint) -> Result<(), Stop> {
        // A long check still hears a stop.
        self.poll();
        if self.interrupted() {
            self.end_ahead();
            return Err(Stop::Requested);
        }
        let offset = match self.ahead {
            Some((_, offset)) => offset,
            None => {
                let offset = self.pushed as f64 * self.period - sp.t;
                self.ahead = Some((self.look.snapshot(), offset));
                offset
            }
        };
        let sp = Setpoint {
            t: sp.t + offset,
            ..*sp
        };
        match self.refusal(&sp) {
            Some(why) => {
                self.end_ahead();
                Err(Stop::Refused(why))
            }
            None => Ok(()),
        }
    }
}

impl LiveSink {
    /// Why `sp` may not be pushed: it breaks a limit of the dry run (the
    /// pose, the velocity, acceleration and jerk, the joint speed, the
    /// motor-current budget), said in the dry run's words, or braking from
    /// it would end out of reach (then braking from the last pushed
    /// setpoint is always possible). Accepted, it is the look-ahead's last.
    fn refusal(&mut self, sp: &Setpoint) -> Option<String> {
        let before = self.look.snapshot();
        if let Err(v) = self.look.check(sp) {
            return Some(v.message);
        }
        let rest = self.rest_of(sp);
        let why = why_unreachable(&self.model, &rest)?;
        self.look.restore(before);
        Some(format!(
            "the motion heads out of reach (braking from it would end at {}): {why}",
            format_pose(&rest).trim()
        ))
    }
}

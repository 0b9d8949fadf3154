//! Stage 2, the take: at the start, where the platform is and the approach
//! to the first setpoint; while tracking, one setpoint from the stream —
//! or, without one, the hold (an underrun, a pause), the idle hold, or the
//! operator's jog — and the rejoin after a hold.

use super::controller::Controller;
use super::stage::TickState;
use super::state::{Event, Flow, Follow, Tracking};
use super::stop::{end_reason, StopReason};
use crate::filter::{MinJerkMove, PoseHistory, Rejoin, StopRamp};
use crate::jog::{Drive, DriveCell};
use crate::kinematics::{check_workspace, forward, inverse};
use crate::log::*;
use crate::pose::{Pose, State};
use crate::signals::Signals;
use crate::stream::{at_home_still, holds_home, take, Setpoint, SetpointConsumer, SP_END, SP_IDLE};
use std::sync::atomic::Ordering;

impl Controller {
    /// Stage 2: at the start, where the platform is and the approach to the
    /// first setpoint; while tracking, one setpoint from the stream (or the
    /// hold through an underrun or a pause), which becomes the filter's goal.
    ///
    /// # Real-time
    pub(super) fn take(
        &mut self,
        stream: &mut SetpointConsumer,
        signals: &Signals,
        t: &mut TickState,
    ) {
        if let Some(n) = self.tare.dither_lookahead(t.now, self.cfg.period) {
            // The setpoint held back for the approach comes first.
            let pending = self.flow.pending();
            let pending_home = pending.is_none_or(at_home_still);
            let ahead = n.saturating_sub(usize::from(pending.is_some()));
            let tracking = matches!(self.flow, Flow::Approach { .. } | Flow::Track(_));
            self.tare
                .decide_dither(tracking && pending_home && holds_home(stream, ahead));
        }
        if matches!(self.flow, Flow::Start) {
            self.start(stream, signals, t);
        } else if let Flow::Approach { mv, .. } = &mut self.flow {
            t.flags.insert(TickFlags::APPROACH);
            let (mut st, complete) = mv.step();
            // The approach to home at the start is the tare's hold too.
            if let Some(d) = self.tare.dither(t.now) {
                t.flags.insert(TickFlags::TARE_DITHER);
                st.add(&d);
            }
            self.filter.reset(st);
            if complete {
                self.flow = self.flow.on(Event::Arrived);
            }
        }
        let Some(&follow) = self.flow.follow() else {
            return;
        };
        self.jog_input.update(signals.jog.read(), self.tick);
        let paused = signals.paused.load(Ordering::Relaxed);
        if paused {
            // Brake to rest on the hold ramp (a jog on its own profile); the
            // stream waits (backpressure).
            t.flags.insert(TickFlags::PAUSED);
            if matches!(follow, Follow::Jog(_)) {
                self.step_jog(true, &signals.jog, t);
            } else {
                self.step_hold();
            }
            return;
        }
        if matches!(follow, Follow::Jog(_)) {
            // The jog goes on to rest; the stream waits (backpressure).
            self.step_jog(false, &signals.jog, t);
            return;
        }
        // What the filter is to follow this tick: the stream's target, plus
        // the rejoin offset after a hold. A held tick sets the filter's state
        // itself. The approach's last tick does not consume the stream.
        t.goal = Some(self.target);
        if t.flags.intersects(TickFlags::APPROACH) {
            return;
        }
        let Some(tr) = self.flow.tracking_mut() else {
            return;
        };
        let idle = tr.idle;
        let sp = tr.pending.take().or_else(|| {
            let sp = take(stream);
            if sp.is_some() {
                self.taken += 1;
                signals.takes.took();
            }
            sp
        });
        match sp {
            Some(sp) => self.follow_setpoint(sp, t),
            None if signals.producer_done.load(Ordering::Relaxed) => {
                self.begin_stop(end_reason(signals));
            }
            None if idle => self.idle_tick(signals, t),
            None => self.underrun_tick(signals, t),
        }
    }

    /// An idle engine's tick with nothing to play: hold at rest; the
    /// operator may jog.
    ///
    /// # Real-time
    fn idle_tick(&mut self, signals: &Signals, t: &mut TickState) {
        t.flags.insert(TickFlags::IDLE);
        t.goal = None;
        if self.jog_input.moving(self.tick) {
            let period = self.cfg.period;
            self.flow.set_follow(Follow::Jog(Drive::new(
                &self.model.limits,
                period,
                self.sent.state(period),
            )));
            self.step_jog(false, &signals.jog, t);
        } else {
            self.start_idle_hold();
            self.step_hold();
            self.resting = true;
        }
    }

    /// Whether the last tick held the platform at rest with nothing to play
    /// and no jog: the next tick may wake late without harm (the wall clock
    /// sleeps instead of spinning, [`crate::clock::Clock::relax`]).
    pub fn resting(&self) -> bool {
        self.resting
    }

    /// The stream ran dry: count it (here and in `signals`), brake on the
    /// hold ramp from the commanded state (a stop for the underrun
    /// continues that ramp), and stop when the underrun or the total lag is
    /// beyond the description's limits.
    ///
    /// # Real-time
    fn underrun_tick(&mut self, signals: &Signals, t: &mut TickState) {
        let period = self.cfg.period;
        t.flags.insert(TickFlags::UNDERRUN);
        self.counters.underruns += 1;
        // A live producer deepens its lead when these keep coming.
        signals.underruns.fetch_add(1, Ordering::Relaxed);
        self.underrun_ticks += 1;
        self.lag_ticks += 1;
        self.start_hold();
        t.goal = None;
        let held = self.underrun_ticks as f64 * period;
        let lag = self.lag_ticks as f64 * period;
        if self.cfg.open_ended {
            self.step_hold();
        } else if held > self.model.limits.underrun_timeout {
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

    /// The first tick: where the platform is, and the approach to the first
    /// setpoint (if it is elsewhere).
    ///
    /// # Real-time
    fn start(&mut self, stream: &mut SetpointConsumer, signals: &Signals, t: &mut TickState) {
        let est = forward(&self.model, &self.state.q);
        let here = est.pose.relative(&self.model.home);
        self.last_q = self.state.q;
        self.filter.reset(State {
            p: here,
            ..State::default()
        });
        // At rest where the platform is: a stop from here starts still.
        self.sent = PoseHistory::at(here);
        match take(stream) {
            Some(sp) => {
                self.taken += 1;
                signals.takes.took();
                self.target.p = sp.state.p;
                // The approach ends at rest on this pose.
                self.seen = PoseHistory::at(sp.state.p);
                let approach = (MinJerkMove::distance(&here, &sp.state.p) > 1e-7
                    && sp.state.p.iter().all(|v| v.is_finite()))
                .then(|| {
                    MinJerkMove::new(
                        here,
                        sp.state.p,
                        &self.model.limits.park_speed,
                        self.cfg.approach_min,
                        self.cfg.period,
                    )
                });
                if approach.is_some() {
                    t.flags.insert(TickFlags::APPROACH);
                }
                self.flow = self.flow.on(Event::First { sp, approach });
            }
            None if signals.producer_done.load(Ordering::Relaxed) => {
                self.begin_stop(end_reason(signals));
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
        if let Some(tr) = self.flow.tracking_mut() {
            tr.idle = sp.flags & SP_IDLE != 0;
        }
        t.origin = sp.origin;
        t.sp_time = sp.t;
        self.label = sp.label;
        if !sp.state.p.iter().all(|v| v.is_finite()) {
            t.flags.insert(TickFlags::REJECTED);
            self.counters.rejected += 1;
            self.begin_stop(StopReason::NonFinite {
                t: sp.t,
                origin: sp.origin,
            });
            return;
        }
        if let Err(err) = check_workspace(&self.model, &sp.state.p) {
            t.flags.insert(TickFlags::REJECTED);
            self.counters.rejected += 1;
            self.target.p = sp.state.p;
            self.begin_stop(StopReason::Unreachable {
                error: err,
                t: sp.t,
                origin: sp.origin,
            });
            return;
        }
        let period = self.cfg.period;
        self.target = sp.state;
        if matches!(self.flow.follow(), Some(Follow::Hold(_))) {
            // Data again after a hold: the offset of the commanded poses from
            // the stream's, decaying to zero within the stop ramp's limits.
            let offset = self.sent.minus(&self.seen).state(period);
            self.flow.set_follow(Follow::Rejoin(Rejoin::new(
                &self.model.limits,
                period,
                offset,
            )));
        }
        self.seen.push(sp.state.p);
        let mut goal = sp.state;
        if let Some(tr) = self.flow.tracking_mut() {
            if let Follow::Rejoin(blend) = &mut tr.follow {
                match blend.step() {
                    Some(o) => {
                        t.flags.insert(TickFlags::REJOIN);
                        goal.add(&o);
                    }
                    None => tr.follow = Follow::Stream,
                }
            }
        }
        if let Some(d) = self.tare.dither(t.now) {
            t.flags.insert(TickFlags::TARE_DITHER);
            goal.add(&d);
        }
        t.goal = Some(goal);
        if let (true, Some(tr)) = (sp.flags & SP_END != 0, self.flow.tracking_mut()) {
            tr.ending = true;
        }
    }

    /// Start braking on the hold ramp, unless it already is.
    ///
    /// # Real-time
    fn start_hold(&mut self) {
        if !matches!(self.flow.follow(), Some(Follow::Hold(_))) {
            self.flow.set_follow(Follow::Hold(self.ramp_from_here()));
        }
    }

    /// The hold of an idle producer: at rest where it said it rests, when
    /// the commanded pose is there (the motion came to rest by itself);
    /// else braking from the commanded state, as any hold.
    ///
    /// # Real-time
    fn start_idle_hold(&mut self) {
        if matches!(self.flow.follow(), Some(Follow::Hold(_))) {
            return;
        }
        let from = if self.filter.state.p == self.target.p {
            State::rest(self.target.p)
        } else {
            self.sent.state(self.cfg.period)
        };
        self.flow.set_follow(Follow::Hold(StopRamp::new(
            &self.model.limits,
            self.cfg.period,
            from,
        )));
    }

    /// One tick of the hold ramp: the commanded pose brakes to rest, or stays there.
    ///
    /// # Real-time
    fn step_hold(&mut self) {
        self.start_hold();
        if let Some(tr) = self.flow.tracking_mut() {
            if let Follow::Hold(ramp) = &mut tr.follow {
                ramp.step();
                self.filter.reset(ramp.state);
            }
        }
    }

    /// One tick of the jog in progress: towards the operator's velocity
    /// (zero when `pause`d), braking short of any pose out of reach; at rest
    /// with nothing commanded, back to the idle hold. The jog's pose is the
    /// tick's target, and the filter's goal (within its limits, it passes
    /// exactly).
    ///
    /// # Real-time
    /// See [`Drive::step`]: two reach checks (IK with every limit) and one
    /// jog-profile stop run to rest.
    fn step_jog(&mut self, paused: bool, cell: &DriveCell, t: &mut TickState) {
        let cmd = if paused {
            [0.0; 6]
        } else {
            self.jog_input.velocity(self.tick)
        };
        let model = &self.model;
        let Some(Tracking {
            follow: Follow::Jog(drive),
            ..
        }) = self.flow.tracking_mut()
        else {
            return;
        };
        let step = drive.step(cmd, |p| {
            check_workspace(model, p).is_ok()
                && inverse(model, &Pose::from_relative(&model.home, *p)).is_ok()
        });
        let st = drive.state;
        if step.blocked {
            cell.count_blocked();
        }
        t.flags.insert(TickFlags::JOG);
        self.target = st;
        self.seen.push(st.p);
        if paused {
            self.filter.reset(st);
        } else {
            t.goal = Some(st);
        }
        if step.done {
            let ramp = StopRamp::new(&self.model.limits, self.cfg.period, st);
            self.flow.set_follow(Follow::Hold(ramp));
        }
    }

    /// Tell the prompt's side when a jog starts and ends (and where it
    /// rested: the pose the next motion starts from).
    ///
    /// # Real-time
    pub(super) fn publish_jog(&mut self, cell: &DriveCell) {
        let jogging = matches!(self.flow.follow(), Some(Follow::Jog(_)));
        if jogging != self.jogging {
            if jogging {
                cell.begin();
            } else {
                cell.end(&self.filter.state.p);
            }
            self.jogging = jogging;
        }
    }
}

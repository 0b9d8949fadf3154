//! The sampler: played motions sampled at the control rate into
//! [`Setpoint`]s and handed to a [`SetpointSink`](super::SetpointSink).
//!
//! The sampler runs on the producer's thread, never on the real-time one: a
//! played motion is resolved against the state the previous one ended in
//! (binding relative starts, inserting a minimum-jerk transition where they do
//! not meet), then sampled at `k · dt` and pushed one setpoint at a time. A
//! sink that blocks when its ring is full (backpressure, [`RingSink`](super::RingSink)) makes
//! the producer run ahead of the platform by exactly the ring's depth, so
//! open-ended programs (`loop { play(...) }`) stream.
//!
//! Every sink shares this code: [`VecSink`](super::VecSink) (tests, `check`),
//! [`RingSink`](super::RingSink) (the real-time engine's ring) and any sink of the caller's.

use super::feed::Feed;
use super::sink::{AnySink, Stop};
use crate::motion::{transition, Coords, JoinConfig, Kin, Motion, MotionError, Quintic, State};
use crate::stream::{Setpoint, SP_END, SP_SEGMENT_START, SP_STEP};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Longest a program's motion may last (s): 24 h. A `play` (or `wait`,
/// `jog`, …) that would take the program's time past it is refused before
/// any of it is sampled, so `play(hold(1e30))`, `speed(1e-12)` or a circle of
/// 10¹² rounds end with an error at once instead of running without end.
/// A prompt session counts its motion the same way.
pub const MAX_PROGRAM_DURATION: f64 = 86_400.0;

/// How much of a played motion (s, from its start) the live engine checks
/// before the first setpoint is pushed: 60 s. Each sample costs about 4 µs
/// (IK, the braking reach, the current budget), so the check delays the
/// motion's start by at most about 0.25 s on an idle machine (a 30 s sine:
/// 0.12 s). Beyond it the checks of each pushed setpoint still stop the
/// platform short of a violation.
pub const CHECK_AHEAD_SECONDS: f64 = 60.0;

/// How the producer samples.
#[derive(Clone, Debug)]
pub struct ProducerConfig {
    /// Sample rate (Hz); the control rate, 1000.
    pub rate_hz: f64,
    /// Limits of the transitions inserted between motions.
    pub join: JoinConfig,
    /// Longest program (s); [`MAX_PROGRAM_DURATION`].
    pub max_duration: f64,
}

impl Default for ProducerConfig {
    fn default() -> Self {
        ProducerConfig {
            rate_hz: 1000.0,
            join: JoinConfig::default(),
            max_duration: MAX_PROGRAM_DURATION,
        }
    }
}

/// A duration in words: seconds, minutes, hours or days as fits.
pub fn duration_words(s: f64) -> String {
    if !s.is_finite() {
        return format!("{s} s");
    }
    if s < 120.0 {
        format!("{s:.3} s")
    } else if s < 7200.0 {
        format!("{:.1} min", s / 60.0)
    } else if s < 2.0 * 86_400.0 {
        format!("{:.1} h", s / 3600.0)
    } else {
        format!("{:.3e} s ({:.3e} days)", s, s / 86_400.0)
    }
}

/// Why playing a motion failed.
#[derive(Debug, Clone, thiserror::Error)]
pub enum PlayError {
    /// The motion could not be evaluated.
    #[error(transparent)]
    Motion(#[from] MotionError),
    /// The sink refused.
    #[error(transparent)]
    Stop(#[from] Stop),
}

/// Samples motions into a sink, keeping time and the state the last one ended in.
pub struct Sampler {
    pub(crate) sink: Box<dyn AnySink>,
    cfg: ProducerConfig,
    dt: f64,
    k: u64,
    last: Kin,
    stop: Arc<AtomicBool>,
    speed: f64,
    /// The factor the motion plays at now; differs from `speed` while a
    /// sink's [feed](super::SetpointSink::feed) overrides it.
    feed: Feed,
    /// Origin of the last sampled motion (the end setpoint carries it).
    last_origin: u32,
}

/// The time warp of the feed override at one sample: the rate `r` at which
/// motion time runs and its derivative (1/s).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Warp {
    r: f64,
    dr: f64,
}

impl Warp {
    const NONE: Warp = Warp { r: 1.0, dr: 0.0 };

    /// The state `kin` of a motion, as played at this rate.
    fn apply(self, kin: Kin) -> Kin {
        if self == Warp::NONE {
            return kin;
        }
        Kin {
            state: State {
                v: kin.v.map(|v| v * self.r),
                a: std::array::from_fn(|i| kin.a[i] * self.r * self.r + kin.v[i] * self.dr),
                ..kin.state
            },
            ..kin
        }
    }
}

impl Sampler {
    // The script host's programs make samplers (a core without it makes none).
    #[cfg_attr(not(feature = "script"), allow(dead_code))]
    pub(crate) fn new(sink: Box<dyn AnySink>, cfg: ProducerConfig, stop: Arc<AtomicBool>) -> Self {
        let dt = 1.0 / cfg.rate_hz;
        let mut cfg = cfg;
        cfg.join.dt = dt;
        Sampler {
            sink,
            cfg,
            dt,
            k: 0,
            last: Kin::default(),
            stop,
            speed: 1.0,
            feed: Feed::steady(1.0),
            last_origin: 0,
        }
    }

    /// Program time of the next setpoint (s).
    pub fn time(&self) -> f64 {
        self.k as f64 * self.dt
    }

    /// The engine's time, when the sink knows it ([`SetpointSink::engine_time`](super::SetpointSink::engine_time)).
    pub fn engine_time(&self) -> Option<f64> {
        self.sink.engine_time()
    }

    /// Setpoints produced so far.
    pub fn count(&self) -> u64 {
        self.k
    }

    /// The state the last motion ended in, in the terms of the motions
    /// played (what the next one joins).
    pub fn last(&self) -> Kin {
        self.last
    }

    /// The state the last motion ended in, as played: its velocity and
    /// acceleration at the feed it ended at.
    pub fn played(&self) -> Kin {
        self.warp().apply(self.last)
    }

    /// Continue from `state` (e.g. the platform's present pose in a REPL).
    pub fn set_last(&mut self, state: Kin) {
        self.last = state;
    }

    /// Play every following motion `k` times as fast (`k` > 0; 1 = as written).
    /// The motion playing now, if any, is over: the feed settles at `k`.
    pub fn set_speed(&mut self, k: f64) {
        if k.is_finite() && k > 0.0 {
            self.speed = k;
            self.feed = Feed::steady(k);
        }
    }

    /// The warp of the present sample: the feed against the factor the
    /// motions are played with.
    fn warp(&self) -> Warp {
        Warp {
            r: self.feed.f / self.speed,
            dr: self.feed.df / self.speed,
        }
    }

    /// Follow the sink's feed, if it has one: the warp of the next sample.
    fn follow_feed(&mut self) -> Warp {
        if let Some(k) = self.sink.feed() {
            self.feed.aim(k);
        }
        self.warp()
    }

    /// The speed factor of following motions (1 = as written).
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// The join settings (transition speed and acceleration per axis).
    pub fn join(&self) -> &JoinConfig {
        &self.cfg.join
    }

    /// A minimum-jerk move from the last state, moving or not, to rest at
    /// `target` (m, rad) over `duration` s (rounded to whole samples): the
    /// quintic matches the last state's velocity and acceleration, so a move
    /// that replaces a running motion blends out of it. Not scaled by the
    /// speed factor (the caller chose the duration).
    pub fn move_from_here(
        &mut self,
        target: Coords,
        duration: f64,
        origin: u32,
    ) -> Result<(), PlayError> {
        self.within_duration(duration)?;
        let d = (duration / self.dt).round().max(1.0) * self.dt;
        let m = Motion::prim(Quintic {
            from: self.last.state,
            to: State::rest(target),
            duration: d,
        });
        self.check_ahead(&[&m], origin)?;
        self.sample(&m, origin)
    }

    /// Play a motion: resolve it against the last state, join smoothly,
    /// sample and push. Blocks while the sink does.
    pub fn play(&mut self, m: &Motion, origin: u32) -> Result<(), PlayError> {
        let scaled;
        let m = if self.speed != 1.0 {
            scaled = Motion::Speed(Arc::new(m.clone()), self.speed);
            &scaled
        } else {
            m
        };
        self.within_duration(m.duration())?;
        let r = m.resolve(&self.last, &self.cfg.join)?;
        let tr = match r.starts_with_step() {
            true => None,
            false => transition(&self.last, &r.eval(0.0)?, &self.cfg.join),
        };
        match &tr {
            Some(tr) => self.check_ahead(&[tr, &r], origin)?,
            None => self.check_ahead(&[&r], origin)?,
        }
        if let Some(tr) = &tr {
            self.sample(tr, origin)?;
        }
        self.sample(&r, origin)
    }

    /// Show the sink the start of `parts` (played one after the other from
    /// here) as far as it [checks ahead](super::SetpointSink::check_ahead_seconds);
    /// a refusal names how far into the motion it falls.
    fn check_ahead(&mut self, parts: &[&Motion], origin: u32) -> Result<(), PlayError> {
        let limit = (self.sink.check_ahead_seconds() / self.dt).round().max(0.0) as u64;
        // Checked at the feed of now, held there.
        let warp = Warp {
            dr: 0.0,
            ..self.follow_feed()
        };
        let mut k = 0;
        for m in parts {
            let n = (m.duration() / self.dt).round().max(0.0) as u64;
            let end = n as f64 * self.dt;
            let mut j = 0;
            let mut t = 0.0;
            while k < limit {
                if self.stop.load(Ordering::Relaxed) {
                    return Err(Stop::Requested.into());
                }
                if warp == Warp::NONE {
                    if j >= n {
                        break;
                    }
                    t = j as f64 * self.dt;
                } else if t >= end - WARP_END_TOLERANCE {
                    break;
                }
                let sp = self.setpoint(m, t, j == 0, self.k + k, origin, warp)?;
                if let Err(e) = self.sink.check_ahead(&sp) {
                    return Err(match self.in_table(e, m, t) {
                        Stop::Refused(why) => Stop::Refused(format!(
                            "{why}, {:.3} s into the motion; the platform did not move for it",
                            k as f64 * self.dt
                        )),
                        other => other,
                    }
                    .into());
                }
                if warp == Warp::NONE {
                    let held = held_after(m, t, j + 1, n, self.dt);
                    j += 1 + held;
                    k += 1 + held;
                } else {
                    t += warp.r * self.dt;
                    j += 1;
                    k += 1;
                }
            }
        }
        Ok(())
    }

    /// A refusal of the setpoint of `m` at its time `t`, naming the table
    /// row it came from when a table plays there.
    fn in_table(&mut self, e: Stop, m: &Motion, t: f64) -> Stop {
        match (e, m.table_row_at(t)) {
            (Stop::Refused(why), Some(row)) => Stop::Refused(self.sink.refused_in_table(why, &row)),
            (e, _) => e,
        }
    }

    /// The setpoint of motion `m` at its time `t`, sample `k` of the
    /// program, played at `warp`.
    fn setpoint(
        &self,
        m: &Motion,
        t: f64,
        first: bool,
        k: u64,
        origin: u32,
        warp: Warp,
    ) -> Result<Setpoint, MotionError> {
        let kin = warp.apply(m.eval(t)?);
        let mut flags = if first { SP_SEGMENT_START } else { 0 };
        if kin.step {
            flags |= SP_STEP;
        }
        Ok(Setpoint {
            t: k as f64 * self.dt,
            state: kin.state,
            label: kin.label,
            origin,
            flags,
        })
    }

    /// Refuse a motion of `d` s that would take the program past
    /// `max_duration` (joins are short and not counted).
    fn within_duration(&self, d: f64) -> Result<(), PlayError> {
        let max = self.cfg.max_duration;
        let now = self.time();
        if d.is_finite() && now + d <= max {
            return Ok(());
        }
        let what = if now > 0.0 {
            format!(
                "this motion lasts {}, and the program is at {} already",
                duration_words(d),
                duration_words(now)
            )
        } else {
            format!("this motion lasts {}", duration_words(d))
        };
        Err(Stop::Refused(format!(
            "{what}: a program may last at most {} of motion ({max} s); shorten it (a smaller duration, fewer rounds or repeats, a speed factor nearer 1)",
            duration_words(max)
        ))
        .into())
    }

    /// Sample `m` from its start into the sink: at `j · dt` while the feed
    /// is the factor it was played with; once the feed differs, at a motion
    /// time advancing by the warp's rate (the trapezoid of its rate between
    /// two samples), until that time reaches the motion's end.
    fn sample(&mut self, m: &Motion, origin: u32) -> Result<(), PlayError> {
        let n = (m.duration() / self.dt).round().max(0.0) as u64;
        let end = n as f64 * self.dt;
        let (mut j, mut t, mut warped) = (0, 0.0, false);
        loop {
            if self.stop.load(Ordering::Relaxed) {
                return Err(Stop::Requested.into());
            }
            let warp = self.follow_feed();
            if !warped {
                t = j as f64 * self.dt;
            }
            warped |= !self.feed.settled_at(self.speed);
            if !warped {
                if j >= n {
                    break;
                }
            } else if t >= end - WARP_END_TOLERANCE {
                break;
            }
            let sp = self.setpoint(m, t, j == 0, self.k, origin, warp)?;
            if let Err(e) = self.sink.push(sp) {
                return Err(self.in_table(e, m, t).into());
            }
            self.k += 1;
            j += 1;
            if warped {
                self.feed.step(self.dt);
                t += 0.5 * (warp.r + self.warp().r) * self.dt;
                continue;
            }
            // A stretch at rest at this pose: the samples up to its end are
            // this one again, handed over at once (not while a feed may
            // change: it would not be heard before the stretch ends).
            let held = match self.sink.feed() {
                None => held_after(m, t, j, n, self.dt),
                Some(_) => 0,
            };
            if held > 0 {
                let same = Setpoint { flags: 0, ..sp };
                self.sink.push_held(same, self.k, self.dt, held)?;
                self.k += held;
                j += held;
            }
        }
        if n > 0 {
            self.last_origin = origin;
        }
        let end = m.end()?;
        self.last = Kin { label: 0, ..end };
        if n > 0 {
            // Remember the label for the end sample.
            self.last.label = end.label;
        }
        Ok(())
    }

    /// The sampling period (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Whether a stop was requested.
    pub fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// Setpoints queued ahead of the platform ([`SetpointSink::queued`]).
    pub fn queued(&self) -> Option<usize> {
        self.sink.queued()
    }

    /// The stream's take of the next setpoint ([`SetpointSink::next_take`]).
    pub fn next_take(&self) -> Option<u64> {
        self.sink.next_take()
    }

    /// The run's underruns so far ([`SetpointSink::underruns`]).
    pub fn underruns(&self) -> Option<u64> {
        self.sink.underruns()
    }

    /// Whether the sink is a dry run ([`SetpointSink::dry_run`]).
    pub fn dry_run(&self) -> bool {
        self.sink.dry_run()
    }

    /// Tell the sink that nothing checks what follows ahead
    /// ([`SetpointSink::brake_ahead`]).
    pub fn brake_ahead(&mut self) {
        self.sink.brake_ahead();
    }

    /// Push one setpoint a source made (a cue's), `first` its first: the
    /// state, at the program's next sample time. The next motion joins
    /// the last one pushed. Not scaled by the speed factor (a source keeps
    /// its own time).
    pub fn push_state(&mut self, state: State, origin: u32, first: bool) -> Result<(), PlayError> {
        let sp = Setpoint {
            t: self.time(),
            state,
            label: 0,
            origin,
            flags: if first { SP_SEGMENT_START } else { 0 },
        };
        self.sink.push(sp)?;
        self.k += 1;
        self.last = Kin::from(state);
        self.last_origin = origin;
        Ok(())
    }

    /// Hold at the last state's pose, at rest, for `seconds` (a dry run's
    /// stand-in for a live source: the sink accounts for the stretch at
    /// once, a horizon cuts it).
    pub fn hold_here(&mut self, seconds: f64, origin: u32) -> Result<(), PlayError> {
        let n = (seconds / self.dt).round().max(0.0) as u64;
        let sp = Setpoint {
            t: self.time(),
            state: State::rest(self.last.p),
            label: 0,
            origin,
            flags: SP_SEGMENT_START,
        };
        self.sink.push_held(sp, self.k, self.dt, n)?;
        self.k += n;
        self.last = Kin::rest(self.last.p);
        self.last_origin = origin;
        Ok(())
    }

    /// The last setpoint of a program: the end state, flagged `SP_END`.
    /// With `origin` 0 it carries the origin of the last motion played.
    pub fn finish(&mut self, origin: u32) -> Result<(), Stop> {
        let origin = if origin == 0 {
            self.last_origin
        } else {
            origin
        };
        let end = self.played();
        let sp = Setpoint {
            t: self.time(),
            state: end.state,
            label: end.label,
            origin,
            flags: SP_END,
        };
        self.sink.push(sp)?;
        self.k += 1;
        Ok(())
    }
}

/// How close (s) a warped motion's time may come to its end before the
/// sample there is left to the next motion (which starts at that pose).
const WARP_END_TOLERANCE: f64 = 1e-9;

/// How many samples from `j` on (of `n`, every `dt`) repeat the sample at
/// `t`: `m` rests at its pose from `t` to some end (less a nanosecond).
fn held_after(m: &Motion, t: f64, j: u64, n: u64, dt: f64) -> u64 {
    match m.rest_until(t) {
        Some(end) => {
            let first_past = ((end - 1e-9) / dt).ceil().max(0.0);
            (first_past.min(n as f64) as u64).saturating_sub(j)
        }
        None => 0,
    }
}

/// The first place where a setpoint stream is not continuous in position or
/// velocity (outside samples flagged `SP_STEP`): each step must agree with
/// the trapezoid of the reported derivatives within `tol_pos` (m or rad) and
/// `tol_vel` (m/s or rad/s). Returns the index and a description.
pub fn discontinuity(
    sps: &[Setpoint],
    dt: f64,
    tol_pos: f64,
    tol_vel: f64,
) -> Option<(usize, String)> {
    for i in 1..sps.len() {
        let (a, b) = (&sps[i - 1], &sps[i]);
        if b.flags & SP_STEP != 0 {
            continue;
        }
        for j in 0..6 {
            let dp = b.state.p[j] - a.state.p[j] - 0.5 * (a.state.v[j] + b.state.v[j]) * dt;
            let dv = b.state.v[j] - a.state.v[j] - 0.5 * (a.state.a[j] + b.state.a[j]) * dt;
            if dp.abs() > tol_pos || dv.abs() > tol_vel {
                return Some((
                    i,
                    format!(
                        "axis {j} at t = {:.3} s: position off by {dp:.3e}, velocity off by {dv:.3e}",
                        b.t
                    ),
                ));
            }
        }
    }
    None
}

//! The timed-pose source: poses (or velocities) that another program sends
//! at its own, irregular rate — 20 to 1000 a second, late, out of order —
//! turned into one setpoint per control period.
//!
//! 1. **Arrival** ([`TimedPoseSource::pose`], [`TimedPoseSource::twist`]):
//!    a pose is stamped on the source's clock, the time of the last step
//!    it produced. A sender's own time `t` (s) is mapped onto that clock by
//!    the smallest offset seen (the quickest delivery), so a delivery's
//!    delay does not bend the motion; without it the arrival time counts.
//!    A pose older than (or as old as) the newest one taken is dropped and
//!    counted ([`TimedPoseSource::late`]); a non-finite one is refused.
//! 2. **Reference**: the straight line through the two newest poses,
//!    followed up to one input period past the newest (where the next is
//!    due); when none has come by then, the newest pose itself, at rest:
//!    never extrapolated further, and a quiet stream holds what was sent. A twist's reference is its velocity,
//!    integrated, inside the workspace box.
//! 3. **Tracking**: a critically damped third-order filter (three poles at
//!    [`TRACK_BANDWIDTH`] by default), the reference's velocity fed forward
//!    (whole by default; both per axis [`TimedPoseSource::with_tracking`]), follows the
//!    reference within `limits.velocity` and `limits.acceleration`. It is integrated so that the pose's finite
//!    differences *are* the velocity and acceleration it reports: each
//!    tick's velocity is the pose's change over the period, each tick's
//!    acceleration the velocity's.
//! 4. **Joining**: a stream starts where the platform is. Its first pose
//!    starts the filter there at rest; the difference to the platform's
//!    state decays on the engine's [`Rejoin`] (within `limits.stop_acceleration`
//!    and `limits.stop_jerk`), so a first pose far away is reached smoothly,
//!    never by a jump.
//! 5. **Stale**: with nothing new for `stale` seconds (the description's
//!    `limits.stale_ms`), the source brakes on the stop ramp from its state to
//!    rest, counts the timeout ([`TimedPoseSource::stale_count`]) and holds
//!    there; the next pose starts a new stream from that rest.
//!
//! A source declares how its run must behave: it is open-ended (an empty
//! ring is a pause of the sender, not the end of the motion:
//! [`Source::OPEN_ENDED`](super::Source::OPEN_ENDED)) and its setpoints are not checked ahead
//! by a dry run, so the control thread brakes ahead of limits
//! ([`Source::BRAKE_AHEAD`](super::Source::BRAKE_AHEAD)).
//!
//! ```
//! use engine::pose::State;
//! use engine::robot::RobotModel;
//! use engine::source::{StreamState, TimedPoseSource};
//! let limits = RobotModel::default_model().limits;
//! let mut src = TimedPoseSource::new(&limits, 1e-3, 0.1, State::default());
//! for k in 0..500 {
//!     if k % 10 == 0 {
//!         // 100 poses a second, rising 10 mm/s.
//!         src.pose(None, [0.0, 0.0, 1e-5 * k as f64, 0.0, 0.0, 0.0]);
//!     }
//!     src.step();
//! }
//! assert_eq!(src.stream(), StreamState::Streaming);
//! assert!((src.output().v[2] - 0.01).abs() < 1e-3);
//! for _ in 0..400 {
//!     src.step(); // quiet: brakes, then holds
//! }
//! assert_eq!(src.stream(), StreamState::Stale);
//! assert_eq!(src.output().v, [0.0; 6]);
//! ```
//!
//! # Real-time
//! Everything here is plain arithmetic on fixed-size state; nothing
//! allocates.

use crate::filter::{Rejoin, StopRamp};
use crate::pose::State;
use crate::robot::PoseLimits;

/// Bandwidth of the tracking filter (rad/s): its three poles. 10 Hz: a 1 Hz
/// motion streamed at any rate is followed within 3 % of its amplitude, and
/// the corners of a 20 Hz stream, or of a late pose, are rounded off over
/// ≈ 100 ms (a 2.5 mm catch-up peaks below 10 m/s²).
pub const TRACK_BANDWIDTH: f64 = 2.0 * std::f64::consts::PI * 10.0;

/// What the source is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StreamState {
    /// No stream yet: at rest where it was started.
    Idle,
    /// Following the stream.
    Streaming,
    /// Braking to rest (the stream went quiet, or [`TimedPoseSource::brake`]).
    Braking,
    /// At rest after a quiet stream, holding; a new pose starts a new stream.
    Stale,
}

/// What became of an arriving pose or velocity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arrival {
    /// Taken into the reference.
    Taken,
    /// Older than, or as old as, the newest pose taken: dropped (counted).
    Late,
    /// Not a finite number on some axis: refused.
    NotFinite,
}

/// One step of the source.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SourceStep {
    /// The setpoint's state (m, m/s, m/s²; rad, rad/s, rad/s²), relative to home.
    pub state: State,
    /// This step began braking because the stream went quiet.
    pub went_stale: bool,
}

/// Where the reference comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Reference {
    /// Timed poses: the line through the two newest.
    Poses,
    /// A velocity (m/s, rad/s) integrated from where the stream started.
    Twist([f64; 6]),
}

/// Timed poses in, one setpoint per period out (see the module's front page).
#[derive(Clone, Debug)]
pub struct TimedPoseSource {
    limits: PoseLimits,
    /// Control period (s), 0.001.
    dt: f64,
    /// Quiet time before the stream is stale (s), 0.02–0.5.
    stale_after: f64,
    /// The source's clock: the time of the last step (s), and its count
    /// of steps.
    now: f64,
    ticks: u64,
    /// The step count when the last input was taken.
    last_input: u64,
    /// Steps without input before the stream is stale.
    stale_ticks: u64,
    /// The two newest poses: times (s, source clock) and poses (m, rad).
    t0: f64,
    p0: [f64; 6],
    t1: f64,
    p1: [f64; 6],
    /// Source clock minus sender clock (s): the smallest seen.
    sender_offset: Option<f64>,
    /// The newest sender time taken (s).
    sender_last: Option<f64>,
    reference: Reference,
    /// The twist's integrated pose (m, rad).
    twist_pose: [f64; 6],
    /// The tracking filter's state.
    track: State,
    /// The tracking's velocity feed-forward per axis (1: none of the
    /// reference's rate lost) and its bandwidth per axis (rad/s;
    /// [`TRACK_BANDWIDTH`]): [`TimedPoseSource::with_tracking`].
    feedforward: [f64; 6],
    bandwidth: [f64; 6],
    /// The join from where the platform was onto the filter.
    rejoin: Option<Rejoin>,
    /// The brake to rest of a quiet stream.
    ramp: Option<StopRamp>,
    /// The last output.
    out: State,
    state: StreamState,
    late: u64,
    stale: u64,
}

/// A quiet stream holds, it never ends the run; the stream is not dry-run
/// ahead, so the control thread brakes ahead of limits.
impl super::Source for TimedPoseSource {
    const OPEN_ENDED: bool = true;
    const BRAKE_AHEAD: bool = true;
}

impl TimedPoseSource {
    /// A source at rest at `from.p` (or moving as `from` says), idle, with a
    /// control period `dt` (s) and a quiet time `stale` (s) before a stream
    /// is stale.
    pub fn new(limits: &PoseLimits, dt: f64, stale: f64, from: State) -> Self {
        TimedPoseSource {
            limits: *limits,
            dt,
            stale_after: stale,
            now: 0.0,
            ticks: 0,
            last_input: 0,
            stale_ticks: (stale / dt).round() as u64,
            t0: 0.0,
            p0: from.p,
            t1: 0.0,
            p1: from.p,
            sender_offset: None,
            sender_last: None,
            reference: Reference::Poses,
            twist_pose: from.p,
            track: from,
            feedforward: [1.0; 6],
            bandwidth: [TRACK_BANDWIDTH; 6],
            rejoin: None,
            ramp: None,
            out: from,
            state: StreamState::Idle,
            late: 0,
            stale: 0,
        }
    }

    /// The platform was moved by something else and is at `from`: the
    /// source is idle there and the next pose starts a new stream.
    ///
    /// # Real-time
    pub fn reset(&mut self, from: State) {
        let (late, stale, now, ticks) = (self.late, self.stale, self.now, self.ticks);
        *self = TimedPoseSource::new(&self.limits, self.dt, self.stale_after, from)
            .with_tracking(self.bandwidth, self.feedforward);
        self.late = late;
        self.stale = stale;
        self.now = now;
        self.ticks = ticks;
    }

    /// Start a stream from where the source is now.
    fn begin(&mut self, reference: Reference, at: [f64; 6]) {
        self.ramp = None;
        self.state = StreamState::Streaming;
        self.reference = reference;
        self.sender_offset = None;
        self.sender_last = None;
        match reference {
            Reference::Poses => {
                // The filter starts at rest on the stream; the platform's
                // difference to it decays on the rejoin.
                self.track = State {
                    p: at,
                    ..State::default()
                };
                let mut offset = self.out;
                for i in 0..6 {
                    offset.p[i] -= at[i];
                }
                self.rejoin = Some(Rejoin::new(&self.limits, self.dt, offset));
            }
            Reference::Twist(_) => {
                // A velocity starts from the platform's own state.
                self.track = self.out;
                self.rejoin = None;
                self.twist_pose = self.out.p;
            }
        }
    }

    /// A pose `[x, y, z, roll, pitch, yaw]` (m, rad, relative to home)
    /// arriving now, with the sender's time `sender_t` (s) if it gave one.
    ///
    /// # Real-time
    pub fn pose(&mut self, sender_t: Option<f64>, pose: [f64; 6]) -> Arrival {
        if !pose.iter().all(|v| v.is_finite()) || !sender_t.is_none_or(f64::is_finite) {
            return Arrival::NotFinite;
        }
        let fresh = self.state != StreamState::Streaming || self.reference != Reference::Poses;
        if !fresh {
            if let (Some(ts), Some(last)) = (sender_t, self.sender_last) {
                if ts <= last {
                    self.late += 1;
                    return Arrival::Late;
                }
            }
        }
        if fresh {
            self.begin(Reference::Poses, pose);
        }
        let t = match sender_t {
            Some(ts) => {
                let offset = self
                    .sender_offset
                    .map_or(self.now - ts, |o| o.min(self.now - ts));
                self.sender_offset = Some(offset);
                self.sender_last = Some(ts);
                ts + offset
            }
            None => self.now,
        };
        if fresh {
            (self.t0, self.p0, self.t1, self.p1) = (t, pose, t, pose);
        } else if t <= self.t1 {
            // Two in one period (or a shifted mapping): the newest wins.
            self.p1 = pose;
        } else {
            (self.t0, self.p0) = (self.t1, self.p1);
            (self.t1, self.p1) = (t, pose);
        }
        self.last_input = self.ticks;
        Arrival::Taken
    }

    /// A velocity `[x, y, z, roll, pitch, yaw]` (m/s, rad/s) arriving now.
    ///
    /// # Real-time
    pub fn twist(&mut self, vel: [f64; 6]) -> Arrival {
        if !vel.iter().all(|v| v.is_finite()) {
            return Arrival::NotFinite;
        }
        if self.state != StreamState::Streaming || matches!(self.reference, Reference::Poses) {
            self.begin(Reference::Twist(vel), self.out.p);
        }
        self.reference = Reference::Twist(vel);
        self.last_input = self.ticks;
        Arrival::Taken
    }

    /// Brake to rest now and hold there (a refused pose, a stop): the next
    /// pose starts a new stream. Not counted as a stale timeout.
    ///
    /// # Real-time
    pub fn brake(&mut self) {
        if matches!(self.state, StreamState::Streaming) {
            self.ramp = Some(StopRamp::new(&self.limits, self.dt, self.out));
            self.state = StreamState::Braking;
        }
    }

    /// The reference pose and velocity at the source's time.
    fn reference(&mut self) -> ([f64; 6], [f64; 6]) {
        match self.reference {
            Reference::Poses => {
                let period = self.t1 - self.t0;
                let ahead = self.now - self.t1;
                let mut p = self.p1;
                let mut v = [0.0; 6];
                // Up to one period past the newest pose (that tick
                // included), on to where the next one is due; later, back
                // on the newest pose, at rest.
                if period > 0.0 && ahead <= period + 1e-9 {
                    let follow = ahead.max(0.0);
                    for i in 0..6 {
                        let rate = (self.p1[i] - self.p0[i]) / period;
                        p[i] += rate * follow;
                        v[i] = rate;
                    }
                }
                (p, v)
            }
            Reference::Twist(vel) => {
                let l = &self.limits;
                let mut v = vel;
                for i in 0..6 {
                    let p = self.twist_pose[i] + vel[i] * self.dt;
                    let inside = p.clamp(l.workspace_min[i], l.workspace_max[i]);
                    if inside != p {
                        v[i] = 0.0;
                    }
                    self.twist_pose[i] = inside;
                }
                (self.twist_pose, v)
            }
        }
    }

    /// The tracking with its three poles at `bandwidth` (rad/s) per axis
    /// ([`TRACK_BANDWIDTH`] by default) and its velocity feed-forward scaled
    /// per axis by `feedforward` (0 to 1). At 1, the default, a ramp is followed with no lag,
    /// but the rate overshoots where the reference's rate turns (by 15 %
    /// at a rate limit's corner); at 1/3 the tracking is a critically
    /// damped second order from rate to rate, `ω²/(s + ω)²`, which never
    /// overshoots a rate (to the integration's 0.01 %), and lags `2/ω`
    /// (32 ms at 10 Hz). At 0, `3/ω` (48 ms).
    ///
    /// ```
    /// use engine::pose::State;
    /// use engine::robot::RobotModel;
    /// use engine::source::timed::TRACK_BANDWIDTH;
    /// use engine::source::TimedPoseSource;
    /// let limits = RobotModel::default_model().limits;
    /// let fastest = |gain: f64| {
    ///     let mut src = TimedPoseSource::new(&limits, 1e-3, 0.1, State::default())
    ///         .with_tracking([TRACK_BANDWIDTH; 6], [gain; 6]);
    ///     let mut v = 0.0f64;
    ///     for k in 0..1000 {
    ///         // 0.05 rad/s of roll for 0.3 s, then held.
    ///         src.pose(None, [0.0, 0.0, 0.0, 5e-5 * k.min(300) as f64, 0.0, 0.0]);
    ///         v = v.max(src.step().state.v[3]);
    ///     }
    ///     v
    /// };
    /// assert!(fastest(1.0) > 0.055, "the full feed-forward overshoots the rate");
    /// // (to the integration's 0.01 %)
    /// assert!(fastest(1.0 / 3.0) <= 0.05 * 1.0001, "a third never does");
    /// ```
    pub fn with_tracking(mut self, bandwidth: [f64; 6], feedforward: [f64; 6]) -> Self {
        self.bandwidth = bandwidth;
        self.feedforward = feedforward;
        self
    }

    /// One step of the tracking filter towards `(p_ref, v_ref)`.
    fn track(&mut self, p_ref: [f64; 6], v_ref: [f64; 6]) {
        let dt = self.dt;
        let s = &mut self.track;
        for i in 0..6 {
            let w = self.bandwidth[i];
            let jerk = w * w * w * (p_ref[i] - s.p[i])
                + 3.0 * w * w * (self.feedforward[i] * v_ref[i] - s.v[i])
                - 3.0 * w * s.a[i];
            let a_max = self.limits.acceleration[i];
            let v_max = self.limits.velocity[i];
            let a = (s.a[i] + jerk * dt).clamp(-a_max, a_max);
            let v = (s.v[i] + a * dt).clamp(-v_max, v_max);
            // The pose's finite differences are the velocity and acceleration.
            s.a[i] = (v - s.v[i]) / dt;
            s.v[i] = v;
            s.p[i] += v * dt;
        }
    }

    /// Advance one period: the next setpoint's state.
    ///
    /// # Real-time
    pub fn step(&mut self) -> SourceStep {
        self.ticks += 1;
        self.now = self.ticks as f64 * self.dt;
        let mut went_stale = false;
        if self.state == StreamState::Streaming && self.ticks - self.last_input > self.stale_ticks {
            self.stale += 1;
            went_stale = true;
            self.brake();
        }
        match self.state {
            StreamState::Streaming => {
                let (p, v) = self.reference();
                self.track(p, v);
                let mut out = self.track;
                if let Some(r) = self.rejoin.as_mut() {
                    match r.step() {
                        Some(o) => out.add(&o),
                        None => self.rejoin = None,
                    }
                }
                self.out = out;
            }
            StreamState::Braking => {
                if let Some(ramp) = self.ramp.as_mut() {
                    let at_rest = ramp.step();
                    self.out = ramp.state;
                    if at_rest {
                        self.ramp = None;
                        self.state = StreamState::Stale;
                    }
                }
            }
            StreamState::Idle | StreamState::Stale => {
                self.out.v = [0.0; 6];
                self.out.a = [0.0; 6];
            }
        }
        SourceStep {
            state: self.out,
            went_stale,
        }
    }

    /// The last output.
    pub fn output(&self) -> State {
        self.out
    }

    /// What the source is doing.
    pub fn stream(&self) -> StreamState {
        self.state
    }

    /// Whether the last output is at rest and no stream moves it.
    pub fn at_rest(&self) -> bool {
        matches!(self.state, StreamState::Idle | StreamState::Stale)
    }

    /// Poses dropped as older than the newest one taken.
    pub fn late(&self) -> u64 {
        self.late
    }

    /// Times a stream went quiet for the stale time.
    pub fn stale_count(&self) -> u64 {
        self.stale
    }

    /// The source's clock: the time of the last step (s).
    pub fn now(&self) -> f64 {
        self.now
    }

    /// The quiet time before a stream is stale (s).
    pub fn stale_after(&self) -> f64 {
        self.stale_after
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::RobotModel;

    const DT: f64 = 1e-3;

    fn source() -> TimedPoseSource {
        let limits = RobotModel::default_model().limits;
        TimedPoseSource::new(&limits, DT, 0.1, State::default())
    }

    fn z(v: f64) -> [f64; 6] {
        [0.0, 0.0, v, 0.0, 0.0, 0.0]
    }

    /// A 1 Hz, 10 mm sine on z, as a sender samples it at `t` (s).
    fn sine(t: f64) -> f64 {
        0.01 * (2.0 * std::f64::consts::PI * t).sin()
    }

    /// Run `src` for `ticks` periods, sending the sine whenever `send(k)`
    /// says; the outputs.
    fn run(src: &mut TimedPoseSource, ticks: usize, send: impl Fn(usize) -> bool) -> Vec<State> {
        let mut out = Vec::new();
        for k in 0..ticks {
            if send(k) {
                let t = k as f64 * DT;
                assert_eq!(src.pose(Some(t), z(sine(t))), Arrival::Taken);
            }
            out.push(src.step().state);
        }
        out
    }

    /// Largest mismatch of the reported velocity and acceleration with the
    /// pose's finite differences, per axis, over `out`.
    fn derivative_mismatch(out: &[State]) -> (f64, f64) {
        let (mut dv, mut da) = (0.0f64, 0.0f64);
        for w in out.windows(2) {
            for i in 0..6 {
                let v = (w[1].p[i] - w[0].p[i]) / DT;
                let a = (w[1].v[i] - w[0].v[i]) / DT;
                dv = dv.max((v - w[1].v[i]).abs());
                da = da.max((a - w[1].a[i]).abs());
            }
        }
        (dv, da)
    }

    #[test]
    fn irregular_rates_follow_the_motion_with_consistent_derivatives() {
        for rate in [20usize, 50, 250, 1000] {
            let every = 1000 / rate;
            let mut src = source();
            let out = run(&mut src, 3000, |k| k % every == 0);
            // After the first second, within 2 mm of the ±10 mm sine, or of
            // it one input period earlier (at 20 Hz, the filter rounds the
            // stream's corners).
            let worst = out[1000..]
                .iter()
                .enumerate()
                .map(|(k, s)| {
                    let t = (k + 1000 + 1) as f64 * DT;
                    let lag = every as f64 * DT;
                    (s.p[2] - sine(t)).abs().min((s.p[2] - sine(t - lag)).abs())
                })
                .fold(0.0f64, f64::max);
            assert!(worst < 2e-3, "{rate} Hz: {worst} m off");
            let (dv, da) = derivative_mismatch(&out);
            assert!(dv < 1e-9 && da < 1e-6, "{rate} Hz: {dv} m/s, {da} m/s²");
            // Smooth once under way (the sine's 0.4 m/s² peak, and the
            // rounding of the stream's corners), within the limits at its
            // start (a stream starts at its first pose at rest).
            let peak = out[300..].iter().map(|s| s.a[2].abs()).fold(0.0, f64::max);
            assert!(peak < 5.0, "{rate} Hz: {peak} m/s²");
            let peak = out.iter().map(|s| s.a[2].abs()).fold(0.0, f64::max);
            assert!(peak < 25.0, "{rate} Hz: {peak} m/s² at the start");
        }
    }

    #[test]
    fn jittered_arrivals_are_followed_without_spikes() {
        // Arrivals 5 to 45 ms apart (a deterministic pattern), each stamped
        // with its sending time.
        let gaps = [5usize, 45, 20, 12, 38, 7, 30, 25];
        let mut at = std::collections::HashSet::new();
        let mut k = 0;
        for g in gaps.iter().cycle() {
            k += g;
            if k > 3000 {
                break;
            }
            at.insert(k);
        }
        let mut src = source();
        let out = run(&mut src, 3000, |k| at.contains(&k));
        let worst = out[1000..]
            .iter()
            .enumerate()
            .map(|(k, s)| (s.p[2] - sine((k + 1001) as f64 * DT)).abs())
            .fold(0.0f64, f64::max);
        // The line through the newest two is followed for the gap before
        // them: after a 5 ms gap, a 45 ms one lags by 40 ms at most (2.5 mm
        // at the sine's 63 mm/s).
        assert!(worst < 3e-3, "{worst} m off");
        let peak = out.iter().map(|s| s.a[2].abs()).fold(0.0, f64::max);
        assert!(peak < 10.0, "{peak} m/s²");
        assert_eq!(src.stream(), StreamState::Streaming);
    }

    #[test]
    fn out_of_order_and_repeated_poses_are_dropped_and_counted() {
        let mut src = source();
        assert_eq!(src.pose(Some(1.00), z(0.001)), Arrival::Taken);
        src.step();
        assert_eq!(src.pose(Some(1.02), z(0.002)), Arrival::Taken);
        src.step();
        // Older, then the same again: dropped; the newest stays the reference.
        assert_eq!(src.pose(Some(1.01), z(0.009)), Arrival::Late);
        assert_eq!(src.pose(Some(1.02), z(0.009)), Arrival::Late);
        assert_eq!(src.late(), 2);
        for _ in 0..50 {
            assert_eq!(src.pose(Some(1.02), z(0.009)), Arrival::Late);
            src.step();
        }
        // A late pose does not keep the stream alive: it goes stale.
        for _ in 0..250 {
            src.step();
        }
        assert_eq!(src.stream(), StreamState::Stale);
        // Held on the newest good pose (followed one period past it at most).
        let p = src.output().p[2];
        assert!((p - 0.002).abs() < 0.0011, "{p}");
        assert_eq!(src.pose(Some(1.03), [f64::NAN; 6]), Arrival::NotFinite);
        assert_eq!(src.pose(Some(f64::INFINITY), z(0.0)), Arrival::NotFinite);
    }

    #[test]
    fn never_extrapolates_past_one_input_period() {
        let mut src = source();
        // Rising 10 mm/s, at 20 Hz, then silence.
        let mut last = 0.0;
        for k in 0..1000usize {
            if k % 50 == 0 && k < 500 {
                last = 1e-5 * k as f64;
                src.pose(None, z(last));
            }
            src.step();
        }
        let period_rise = 0.01 * 0.050;
        let peak = src.output().p[2];
        assert!(peak <= last + period_rise + 1e-4, "{peak} past {last}");
    }

    #[test]
    fn a_step_then_silence_holds_the_newest_pose_not_beyond_it() {
        let mut src = source();
        src.pose(None, z(0.0));
        src.step();
        // 1 mm in one period (1 m/s), then nothing more.
        src.pose(None, z(0.001));
        let mut peak = 0.0f64;
        for _ in 0..95 {
            peak = peak.max(src.step().state.p[2]);
        }
        assert_eq!(src.stream(), StreamState::Streaming);
        let p = src.output().p[2];
        assert!((p - 0.001).abs() < 1e-4, "{p}");
        assert!(peak < 0.00125, "{peak}");
    }

    #[test]
    fn a_quiet_stream_goes_stale_brakes_and_holds() {
        let mut src = source();
        let mut stale_at = None;
        for k in 0..1000usize {
            if k < 500 {
                src.pose(None, z(2e-5 * k as f64)); // 20 mm/s at 1 kHz
            }
            let s = src.step();
            if s.went_stale {
                assert!(stale_at.is_none());
                stale_at = Some(k);
            }
        }
        // The last pose was taken before step 500; stale on the 101st
        // step without one (k = 599).
        assert_eq!(stale_at, Some(599));
        assert_eq!(src.stale_count(), 1);
        assert_eq!(src.stream(), StreamState::Stale);
        let held = src.output();
        assert_eq!(held.v, [0.0; 6]);
        for _ in 0..100 {
            assert_eq!(src.step().state.p, held.p);
        }
        // Braked smoothly: the rest is a little beyond the last pose, not a jump.
        assert!(held.p[2] > 0.0098 && held.p[2] < 0.0115, "{}", held.p[2]);
        // A new pose starts a new stream from that rest.
        src.pose(None, z(0.010));
        assert_eq!(src.stream(), StreamState::Streaming);
        let first = src.step().state;
        assert!((first.p[2] - held.p[2]).abs() < 1e-5);
    }

    #[test]
    fn a_stream_far_away_is_joined_without_a_jump() {
        let limits = RobotModel::default_model().limits;
        // The platform rests 20 mm up; the stream starts at home.
        let from = State {
            p: z(0.02),
            ..State::default()
        };
        let mut src = TimedPoseSource::new(&limits, DT, 0.1, from);
        let mut out = vec![from];
        for k in 0..2000usize {
            if k % 10 == 0 {
                src.pose(None, z(0.0));
            }
            out.push(src.step().state);
        }
        // No jump: each step is a small move; the join keeps the stop ramp's
        // acceleration (plus rounding of the filter's start).
        let biggest = out
            .windows(2)
            .map(|w| (w[1].p[2] - w[0].p[2]).abs())
            .fold(0.0f64, f64::max);
        assert!(biggest < 0.5e-3, "{biggest} m in one period");
        let peak = out.iter().map(|s| s.a[2].abs()).fold(0.0, f64::max);
        assert!(peak <= limits.stop_acceleration[2] * 1.01, "{peak} m/s²");
        assert!(out.last().unwrap().p[2].abs() < 1e-9);
        let (dv, da) = derivative_mismatch(&out[1..]);
        // The join's quintic is evaluated at each tick: its differences
        // match its derivatives to a period's change.
        assert!(dv < 0.02 && da < 2.0, "{dv} m/s, {da} m/s²");
    }

    #[test]
    fn a_twist_moves_at_its_velocity_and_stops_when_quiet() {
        let mut src = source();
        for _ in 0..500 {
            src.twist([0.0, 0.01, 0.0, 0.0, 0.0, 0.0]);
            src.step();
        }
        let s = src.output();
        assert!((s.v[1] - 0.01).abs() < 1e-4, "{}", s.v[1]);
        assert!((s.p[1] - 0.005).abs() < 5e-4, "{}", s.p[1]);
        for _ in 0..400 {
            src.step();
        }
        assert_eq!(src.stream(), StreamState::Stale);
        assert_eq!(src.output().v, [0.0; 6]);
    }
}

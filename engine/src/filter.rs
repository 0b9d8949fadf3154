//! The pose-space safety filter and the motion profiles the control thread
//! generates itself (approach, stop ramp, hold, rejoin, park).
//!
//! The filter keeps a commanded state `(p, v, a)` per axis (relative to home;
//! m and rad). A setpoint within the velocity and acceleration limits passes
//! through exactly; one beyond them is rate-limited and the clamp flagged.
//!
//! - [`SafetyFilter`]: the velocity- and acceleration-limited rate limiter.
//! - [`StopRamp`]: a jerk-limited ramp to rest from any state (stops, pauses,
//!   and the hold through an underrun).
//! - [`Rejoin`]: an offset that decays to zero along a quintic whose duration
//!   keeps it within `limits.stop_acceleration` and `limits.stop_jerk`: how the
//!   commanded pose catches up with the stream after a hold.
//! - [`PoseHistory`]: the last three commanded poses, and the state a ramp or
//!   a blend must start from to continue them without a jerk spike.
//! - [`MinJerkMove`]: rest-to-rest moves (approach, park).
//!
//! # Real-time
//! Everything here is plain arithmetic on fixed-size arrays.

use crate::log::{F_CLAMP_ACC, F_CLAMP_VEL};
use crate::motion::quintic_coefficients;
use crate::robot::PoseLimits;

/// Commanded state per axis.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AxisState {
    pub p: [f64; 6],
    pub v: [f64; 6],
    pub a: [f64; 6],
}

/// The rate limiter.
#[derive(Clone, Copy, Debug)]
pub struct SafetyFilter {
    pub state: AxisState,
    v_max: [f64; 6],
    a_max: [f64; 6],
    dt: f64,
}

impl SafetyFilter {
    pub fn new(limits: &PoseLimits, dt: f64, start: [f64; 6]) -> Self {
        SafetyFilter {
            state: AxisState {
                p: start,
                ..AxisState::default()
            },
            v_max: limits.velocity,
            a_max: limits.acceleration,
            dt,
        }
    }

    /// Move towards `target`, which moves at `target_vel`; returns the
    /// `F_CLAMP_*` bits that applied.
    ///
    /// A target reachable within the acceleration limit is met exactly.
    /// Otherwise the filter accelerates towards it at the limit, and brakes
    /// (relative to the target's own velocity) as soon as it could not stop
    /// in time, so it closes the gap without overshooting it again and again.
    ///
    /// # Real-time
    pub fn step(&mut self, target: &[f64; 6], target_vel: &[f64; 6]) -> u32 {
        let mut flags = 0;
        let dt = self.dt;
        let s = &mut self.state;
        for i in 0..6 {
            let e = target[i] - s.p[i];
            let v_des = e / dt;
            let dv_max = self.a_max[i] * dt;
            let mut v = v_des;
            if (v_des - s.v[i]).abs() > dv_max {
                flags |= F_CLAMP_ACC;
                let vr = s.v[i] - target_vel[i];
                let closing = vr != 0.0 && (e == 0.0 || sgn(vr) == sgn(e));
                // Stopping distance, with one tick of look-ahead.
                let stopping = vr * vr / (2.0 * self.a_max[i]) + vr.abs() * dt;
                v = if closing && stopping >= e.abs() {
                    s.v[i] - sgn(vr) * dv_max
                } else {
                    s.v[i] + sgn(v_des - s.v[i]) * dv_max
                };
            }
            if v.abs() > self.v_max[i] {
                v = v.signum() * self.v_max[i];
                flags |= F_CLAMP_VEL;
            }
            let a = (v - s.v[i]) / dt;
            if v == v_des {
                s.p[i] = target[i];
            } else {
                s.p[i] += v * dt;
            }
            s.a[i] = a;
            s.v[i] = v;
        }
        flags
    }

    /// Restart from a state (after the controller moved on its own).
    ///
    /// # Real-time
    pub fn reset(&mut self, state: AxisState) {
        self.state = state;
    }
}

/// A jerk-limited ramp to rest from any state: per axis the acceleration
/// moves toward `−sign(v)·min(A, √(2·J·|v|))` at a jerk of at most `J`, so
/// velocity and acceleration reach zero together.
///
/// The ramp integrates a piecewise-linear acceleration (trapezoids for `v` and
/// `p`), so the third difference of its positions is a weighted mean of its
/// jerks: never more than `J·dt³`. It lands exactly: as soon as the velocity
/// can be brought to zero by a linear run-down of the acceleration over a
/// whole number of ticks (each step within `J·dt`), it follows that run-down,
/// and reaches `v = a = 0` on a tick, without clipping the velocity.
#[derive(Clone, Copy, Debug)]
pub struct StopRamp {
    /// The ramp's state (m, m/s, m/s²; rad, rad/s, rad/s²).
    pub state: AxisState,
    /// `limits.stop_acceleration` (m/s², rad/s²).
    a_max: [f64; 6],
    /// `limits.stop_jerk` (m/s³, rad/s³).
    j_max: [f64; 6],
    /// Tick period (s).
    dt: f64,
}

impl StopRamp {
    /// The ramp from `from`; for a ramp that continues a sampled sequence
    /// without a seam, take `from` from [`PoseHistory::state`].
    ///
    /// # Real-time
    pub fn new(limits: &PoseLimits, dt: f64, from: AxisState) -> Self {
        StopRamp {
            state: from,
            a_max: limits.stop_acceleration,
            j_max: limits.stop_jerk,
            dt,
        }
    }

    /// Where the ramp comes to rest (m, rad), stepping it at most
    /// `max_ticks` times.
    ///
    /// # Real-time
    pub fn rest(mut self, max_ticks: usize) -> [f64; 6] {
        for _ in 0..max_ticks {
            if self.step() {
                break;
            }
        }
        self.state.p
    }

    /// One tick; returns true when at rest.
    ///
    /// # Real-time
    pub fn step(&mut self) -> bool {
        let dt = self.dt;
        let s = &mut self.state;
        let mut at_rest = true;
        for i in 0..6 {
            let (v, a) = (s.v[i], s.a[i]);
            let jdt = self.j_max[i] * dt;
            if v.abs() < 1e-9 && a.abs() <= jdt {
                s.v[i] = 0.0;
                s.a[i] = 0.0;
                continue;
            }
            at_rest = false;
            let a_new = match landing(v, a, jdt, self.a_max[i], dt) {
                Some(a_new) => a_new,
                None => {
                    // Braking acceleration that lands v and a on zero
                    // together, for the velocity this tick would reach; aim
                    // at zero acceleration once that velocity crosses zero.
                    let v_pred = v + a * dt;
                    let a_target = if v != 0.0 && sgn(v_pred) != sgn(v) {
                        0.0
                    } else {
                        -sgn(v_pred)
                            * self.a_max[i].min((2.0 * self.j_max[i] * v_pred.abs()).sqrt())
                    };
                    a + (a_target - a).clamp(-jdt, jdt)
                }
            };
            let v_new = v + 0.5 * (a + a_new) * dt;
            s.p[i] += 0.5 * (v + v_new) * dt;
            s.v[i] = v_new;
            s.a[i] = a_new;
        }
        at_rest
    }
}

/// The next acceleration of an exact landing from `(v, a)`, if there is one:
/// a first step to `a₁`, then `k` equal steps down to zero, with `v` reaching
/// zero on the last (trapezoidal integration makes the velocity change of a
/// linear run-down exactly `a₁·k·dt/2`). Every step within `jdt`, `|a₁| ≤
/// a_max`; the fewest ticks first.
///
/// # Real-time
fn landing(v: f64, a: f64, jdt: f64, a_max: f64, dt: f64) -> Option<f64> {
    // v + (a + a₁)·dt/2 = −a₁·k·dt/2  ⇔  a₁ = u / (k + 1)
    let u = -(2.0 * v + a * dt) / dt;
    let slack = jdt * (1.0 + 1e-9);
    if u == 0.0 {
        return (a.abs() <= slack).then_some(0.0);
    }
    // The fewest steps that can run |a₁| down: |u| ≤ k·(k + 1)·jdt.
    let ratio = u.abs() / jdt;
    let k_min = ((-1.0 + (1.0 + 4.0 * ratio).sqrt()) / 2.0).ceil().max(1.0);
    (0..3).map(|n| k_min + n as f64).find_map(|k| {
        let a1 = u / (k + 1.0);
        ((a1 - a).abs() <= slack && a1.abs() <= a_max && a1.abs() <= k * slack).then_some(a1)
    })
}

/// The last three poses of a sequence sampled every `dt` (newest first;
/// m and rad), e.g. what was commanded or what the stream sent.
///
/// [`PoseHistory::state`] gives the state a [`StopRamp`] or a [`Rejoin`] has
/// to start from so that the positions they produce continue these three
/// without a jerk spike at the seam.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PoseHistory {
    /// `p[0]` newest, `p[2]` oldest (m, rad).
    pub p: [[f64; 6]; 3],
}

impl PoseHistory {
    /// At rest at `p`.
    ///
    /// # Real-time
    pub fn at(p: [f64; 6]) -> Self {
        PoseHistory { p: [p; 3] }
    }

    /// Add the newest pose.
    ///
    /// # Real-time
    pub fn push(&mut self, p: [f64; 6]) {
        self.p[2] = self.p[1];
        self.p[1] = self.p[0];
        self.p[0] = p;
    }

    /// Element-wise `self − other`: the history of an offset.
    ///
    /// # Real-time
    pub fn minus(&self, other: &PoseHistory) -> PoseHistory {
        let mut d = PoseHistory::default();
        for k in 0..3 {
            for i in 0..6 {
                d.p[k][i] = self.p[k][i] - other.p[k][i];
            }
        }
        d
    }

    /// The state that continues the sequence: `p` the newest pose, `a` the
    /// second backward difference, `v` the first backward difference plus
    /// `a·dt/2`.
    ///
    /// With the backward differences themselves as `(v, a)` (what
    /// [`SafetyFilter::state`] holds) the next position would fall short by
    /// `a·dt²/2`: a jerk spike of `a/(2·dt)`, 500·a per second at 1 kHz. With
    /// this state, the next position of a [`StopRamp`] differs from the
    /// sequence's own continuation by `(a₁ − a)·dt²/4` (a third difference of
    /// at most `J·dt³/4`), and that of a polynomial by its jerk term alone.
    ///
    /// # Real-time
    pub fn state(&self, dt: f64) -> AxisState {
        let mut s = AxisState::default();
        for i in 0..6 {
            let (p0, p1, p2) = (self.p[0][i], self.p[1][i], self.p[2][i]);
            let v_b = (p0 - p1) / dt;
            let a_b = (p0 - 2.0 * p1 + p2) / (dt * dt);
            s.p[i] = p0;
            s.v[i] = v_b + 0.5 * a_b * dt;
            s.a[i] = a_b;
        }
        s
    }
}

/// How the commanded pose rejoins the stream after a hold: an offset
/// (commanded − stream, in `p`, `v` and `a` per axis) that decays to exactly
/// zero along a quintic, the minimum-jerk polynomial that matches the
/// offset's position, velocity and acceleration at its start and is at rest
/// at zero at its end. The commanded pose is the stream's plus the offset.
///
/// The duration `T` is the shortest (on a 0.03 % grid) for which the offset's
/// acceleration stays within `limits.stop_acceleration` (or its initial
/// acceleration, if that is already larger) and its jerk within
/// `limits.stop_jerk`, on every axis, over the whole blend; both are checked
/// exactly (the extrema of the polynomials, not samples). All axes share `T`.
/// A stutter of 5–40 ms at speed in a 10 mm, 2 Hz motion gives `T` ≈
/// 33–39 ms; in a 10 mm, 10 Hz one (39 m/s²) 42–232 ms, the longest when the
/// stream accelerates hard against the hold ramp's braking.
#[derive(Clone, Copy, Debug)]
pub struct Rejoin {
    /// Quintic coefficients per axis, `c[k][i]` of `t^k` (m/sᵏ, rad/sᵏ).
    c: [[f64; 6]; 6],
    /// Duration of the blend (s).
    duration: f64,
    /// Ticks since the start.
    n: u64,
    /// Tick period (s).
    dt: f64,
}

/// Longest blend the search considers (s); the jerk of any offset a stop
/// ramp leaves is far within the limit by then.
const REJOIN_MAX: f64 = 5.0;

impl Rejoin {
    /// The blend from `offset` (at the tick before the first one it steps).
    ///
    /// # Real-time
    /// A bounded search: at most 50 trials of six closed-form checks.
    pub fn new(limits: &PoseLimits, dt: f64, offset: AxisState) -> Self {
        let mut a_lim = limits.stop_acceleration;
        for (lim, a) in a_lim.iter_mut().zip(offset.a) {
            *lim = lim.max(a.abs());
        }
        let j_lim = limits.stop_jerk;
        let fits = |t: f64| {
            (0..6).all(|i| {
                let c = to_rest(offset.p[i], offset.v[i], offset.a[i], t);
                quintic_within(&c, t, a_lim[i], j_lim[i])
            })
        };
        let still = (0..6).all(|i| offset.p[i] == 0.0 && offset.v[i] == 0.0 && offset.a[i] == 0.0);
        let duration = if still {
            0.0
        } else if fits(dt) {
            dt
        } else {
            // Grow until it fits, then bisect between the last misfit and the fit.
            let (mut lo, mut hi) = (dt, dt * 1.25);
            while hi < REJOIN_MAX && !fits(hi) {
                lo = hi;
                hi *= 1.25;
            }
            if hi >= REJOIN_MAX {
                REJOIN_MAX
            } else {
                for _ in 0..10 {
                    let mid = 0.5 * (lo + hi);
                    if fits(mid) {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                }
                hi
            }
        };
        let mut c = [[0.0; 6]; 6];
        if duration > 0.0 {
            for i in 0..6 {
                let ci = to_rest(offset.p[i], offset.v[i], offset.a[i], duration);
                for k in 0..6 {
                    c[k][i] = ci[k];
                }
            }
        }
        Rejoin {
            c,
            duration,
            n: 0,
            dt,
        }
    }

    /// Duration of the blend (s).
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// Advance one tick: the offset there, or `None` once the blend is over
    /// (from then on the offset is zero and the stream passes as it is).
    ///
    /// # Real-time
    pub fn step(&mut self) -> Option<AxisState> {
        self.n += 1;
        let t = self.n as f64 * self.dt;
        if t >= self.duration {
            return None;
        }
        let c = &self.c;
        let mut o = AxisState::default();
        for i in 0..6 {
            o.p[i] = c[0][i]
                + t * (c[1][i] + t * (c[2][i] + t * (c[3][i] + t * (c[4][i] + t * c[5][i]))));
            o.v[i] = c[1][i]
                + t * (2.0 * c[2][i]
                    + t * (3.0 * c[3][i] + t * (4.0 * c[4][i] + t * 5.0 * c[5][i])));
            o.a[i] =
                2.0 * c[2][i] + t * (6.0 * c[3][i] + t * (12.0 * c[4][i] + t * 20.0 * c[5][i]));
        }
        Some(o)
    }
}

/// Coefficients of the quintic from `(p, v, a)` at `t = 0` to rest at zero
/// at `t = t_end`.
fn to_rest(p: f64, v: f64, a: f64, t_end: f64) -> [f64; 6] {
    quintic_coefficients((p, v, a), (0.0, 0.0, 0.0), t_end)
}

/// Whether the quintic `c` keeps `|acceleration| ≤ a_lim` and `|jerk| ≤
/// j_lim` over `[0, t_end]`. The jerk is a parabola (extrema at the ends or
/// its vertex); the acceleration a cubic (extrema at the ends or where the
/// jerk is zero).
fn quintic_within(c: &[f64; 6], t_end: f64, a_lim: f64, j_lim: f64) -> bool {
    let jerk = |t: f64| 6.0 * c[3] + t * (24.0 * c[4] + t * 60.0 * c[5]);
    let acc = |t: f64| 2.0 * c[2] + t * (6.0 * c[3] + t * (12.0 * c[4] + t * 20.0 * c[5]));
    let inside = |t: f64| t > 0.0 && t < t_end;
    // Room for rounding in the polynomials, far below anything a limit means.
    let (a_lim, j_lim) = (a_lim * (1.0 + 1e-9), j_lim * (1.0 + 1e-9));
    if jerk(0.0).abs() > j_lim || jerk(t_end).abs() > j_lim {
        return false;
    }
    if acc(0.0).abs() > a_lim || acc(t_end).abs() > a_lim {
        return false;
    }
    // jerk(t) = q2·t² + q1·t + q0
    let (q2, q1, q0) = (60.0 * c[5], 24.0 * c[4], 6.0 * c[3]);
    if q2 != 0.0 {
        let vertex = -q1 / (2.0 * q2);
        if inside(vertex) && jerk(vertex).abs() > j_lim {
            return false;
        }
        let disc = q1 * q1 - 4.0 * q2 * q0;
        if disc >= 0.0 {
            let r = disc.sqrt();
            for t in [(-q1 - r) / (2.0 * q2), (-q1 + r) / (2.0 * q2)] {
                if inside(t) && acc(t).abs() > a_lim {
                    return false;
                }
            }
        }
    } else if q1 != 0.0 {
        let t = -q0 / q1;
        if inside(t) && acc(t).abs() > a_lim {
            return false;
        }
    }
    true
}

/// Sign with `sgn(0) = 0` (unlike `f64::signum`).
fn sgn(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// A minimum-jerk move between two rest poses over `duration`.
#[derive(Clone, Copy, Debug)]
pub struct MinJerkMove {
    from: [f64; 6],
    to: [f64; 6],
    duration: f64,
    t: f64,
    dt: f64,
}

impl MinJerkMove {
    /// The move from `from` to `to` at peak speeds no higher than `speed`
    /// per axis, lasting at least `min_duration`.
    ///
    /// # Real-time
    pub fn new(from: [f64; 6], to: [f64; 6], speed: &[f64; 6], min_duration: f64, dt: f64) -> Self {
        // Minimum-jerk peak speed is 1.875 · distance / duration.
        let mut duration = min_duration;
        for i in 0..6 {
            duration = duration.max(1.875 * (to[i] - from[i]).abs() / speed[i]);
        }
        MinJerkMove {
            from,
            to,
            duration,
            t: 0.0,
            dt,
        }
    }

    /// Largest distance on any axis (m or rad).
    ///
    /// # Real-time
    pub fn distance(from: &[f64; 6], to: &[f64; 6]) -> f64 {
        (0..6).fold(0.0, |m, i| f64::max(m, (to[i] - from[i]).abs()))
    }

    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// Advance one tick; the state and whether the move is complete.
    ///
    /// # Real-time
    pub fn step(&mut self) -> (AxisState, bool) {
        self.t = (self.t + self.dt).min(self.duration);
        let s = if self.duration > 0.0 {
            self.t / self.duration
        } else {
            1.0
        };
        let (pos, vel, acc) = min_jerk(s);
        let mut st = AxisState::default();
        for i in 0..6 {
            let d = self.to[i] - self.from[i];
            st.p[i] = self.from[i] + d * pos;
            if self.duration > 0.0 {
                st.v[i] = d * vel / self.duration;
                st.a[i] = d * acc / (self.duration * self.duration);
            }
        }
        (st, self.t >= self.duration)
    }
}

/// The minimum-jerk profile at `s ∈ [0, 1]`: position, d/ds, d²/ds².
pub fn min_jerk(s: f64) -> (f64, f64, f64) {
    let s = s.clamp(0.0, 1.0);
    let (s2, s3) = (s * s, s * s * s);
    (
        10.0 * s3 - 15.0 * s3 * s + 6.0 * s3 * s2,
        30.0 * s2 - 60.0 * s3 + 30.0 * s2 * s2,
        60.0 * s - 180.0 * s2 + 120.0 * s3,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::RobotModel;

    fn limits() -> PoseLimits {
        RobotModel::default_model().limits
    }

    #[test]
    fn filter_passes_motion_within_limits_exactly() {
        let dt = 1e-3;
        let mut f = SafetyFilter::new(&limits(), dt, [0.0; 6]);
        for k in 1..2000 {
            let t = k as f64 * dt;
            // Starts at rest (a sine would start with a velocity step).
            let target = [
                0.01 * (1.0 - (std::f64::consts::TAU * 2.0 * t).cos()),
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
            ];
            assert_eq!(f.step(&target, &[0.0; 6]), 0);
            assert_eq!(f.state.p, target);
        }
    }

    #[test]
    fn filter_clamps_a_jump() {
        let l = limits();
        let dt = 1e-3;
        let mut f = SafetyFilter::new(&l, dt, [0.0; 6]);
        let flags = f.step(&[0.05, 0.0, 0.0, 0.0, 0.0, 0.0], &[0.0; 6]);
        assert_ne!(flags & F_CLAMP_ACC, 0);
        assert!((f.state.v[0] - l.acceleration[0] * dt).abs() < 1e-12);
        let mut peak: f64 = 0.0;
        for _ in 0..5000 {
            f.step(&[0.05, 0.0, 0.0, 0.0, 0.0, 0.0], &[0.0; 6]);
            assert!(f.state.v[0].abs() <= l.velocity[0] + 1e-12);
            peak = peak.max(f.state.p[0]);
        }
        assert_eq!(f.state.p[0], 0.05, "converges exactly");
        // At most one tick at full speed past the target (1.5 mm).
        assert!(peak < 0.05 + l.velocity[0] * dt, "overshoot: {peak}");
    }

    #[test]
    fn filter_stays_bounded_when_the_stream_stutters() {
        // A sine whose setpoints arrive only on some ticks (held in between):
        // the filtered pose stays within the sine's range.
        let l = limits();
        let dt = 1e-3;
        let mut f = SafetyFilter::new(&l, dt, [0.0; 6]);
        let w = std::f64::consts::TAU * 2.0;
        let (mut target, mut vel) = ([0.0; 6], [0.0; 6]);
        for k in 0..20_000 {
            let t = k as f64 * dt;
            if k % 2 == 0 || k % 7 == 0 {
                target[2] = 0.02 * (w * t).sin();
                vel[2] = 0.02 * w * (w * t).cos();
            } else {
                vel[2] = 0.0;
            }
            f.step(&target, &vel);
            assert!(f.state.p[2].abs() < 0.021, "tick {k}: {}", f.state.p[2]);
        }
    }

    #[test]
    fn stop_ramp_comes_to_rest_with_bounded_jerk() {
        let l = limits();
        let dt = 1e-3;
        let from = AxisState {
            p: [0.0; 6],
            v: [0.25, -0.1, 0.0, 2.0, 0.0, 0.0],
            a: [-5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        };
        let mut r = StopRamp::new(&l, dt, from);
        let mut prev = from;
        let mut steps = 0;
        while !r.step() {
            for i in 0..6 {
                let jerk = (r.state.a[i] - prev.a[i]) / dt;
                assert!(
                    jerk.abs() <= l.stop_jerk[i] * 1.0001,
                    "axis {i} jerk {jerk}"
                );
                assert!(r.state.a[i].abs() <= l.stop_acceleration[i] * 1.0001);
            }
            prev = r.state;
            steps += 1;
            assert!(steps < 5000, "the ramp ends");
        }
        assert!(r.state.v.iter().all(|v| *v == 0.0));
        // It stops ahead of where it started, in the direction of motion.
        assert!(r.state.p[0] > 0.0 && r.state.p[1] < 0.0 && r.state.p[3] > 0.0);
    }

    /// Positions `p[−2], p[−1]` before a state `(p, v, a)` that
    /// [`PoseHistory::state`] gives back.
    fn history_before(p: f64, v: f64, a: f64, dt: f64) -> [f64; 3] {
        let v_b = v - 0.5 * a * dt;
        let p1 = p - v_b * dt;
        let p2 = p1 - (v_b - a * dt) * dt;
        [p, p1, p2]
    }

    /// Largest `|third difference| / dt³` of `p`.
    fn max_jerk(p: &[f64], dt: f64) -> f64 {
        p.windows(4)
            .map(|w| ((w[3] - 3.0 * w[2] + 3.0 * w[1] - w[0]) / (dt * dt * dt)).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn stop_ramp_positions_stay_within_the_jerk_limit_and_land_exactly() {
        // From many states, including accelerations beyond the ramp's own
        // limit and ones that push the wrong way: the positions' third
        // difference (seam included) never exceeds stop_jerk, and the ramp
        // lands on v = a = 0 without clipping its velocity.
        let l = limits();
        let dt = 1e-3;
        let (j, a_max) = (l.stop_jerk[2], l.stop_acceleration[2]);
        let mut worst: f64 = 0.0;
        for v0 in [-1.5, -0.6, -0.126, -0.01, -1e-4, 0.0, 1e-6, 2e-3, 0.3, 1.5] {
            for a0 in [
                -100.0, -28.0, -20.0, -5.0, -0.5, 0.0, 1.0, 15.0, 39.0, 100.0,
            ] {
                let mut from = AxisState::default();
                from.v[2] = v0;
                from.a[2] = a0;
                let h = history_before(0.0, v0, a0, dt);
                let mut p = vec![h[2], h[1], h[0]];
                let mut r = StopRamp::new(&l, dt, from);
                let mut prev_a = a0;
                let mut steps = 0;
                while !r.step() {
                    let a = r.state.a[2];
                    assert!((a - prev_a).abs() <= j * dt * (1.0 + 1e-6), "{v0} {a0}: Δa");
                    assert!(
                        a.abs() <= a_max.max(a0.abs()) * (1.0 + 1e-9),
                        "{v0} {a0}: a"
                    );
                    prev_a = a;
                    p.push(r.state.p[2]);
                    steps += 1;
                    assert!(steps < 2000, "{v0} {a0}: the ramp ends");
                }
                p.push(r.state.p[2]);
                p.push(r.state.p[2]);
                assert_eq!((r.state.v[2], r.state.a[2]), (0.0, 0.0));
                let jerk = max_jerk(&p, dt) / j;
                assert!(
                    jerk <= 1.0 + 1e-6,
                    "v0 {v0} a0 {a0}: jerk {jerk} × stop_jerk"
                );
                worst = worst.max(jerk);
            }
        }
        assert!(worst > 0.99, "the limit is used: {worst}");
    }

    #[test]
    fn a_ramp_from_the_history_continues_a_motion_without_a_seam() {
        // z = 10 mm (1 − cos ωt) at 10 Hz, stopped at a moment of high
        // acceleration (|a| ≈ 32 m/s²).
        let l = limits();
        let dt = 1e-3;
        let w = std::f64::consts::TAU * 10.0;
        let z = |k: usize| 0.01 * (1.0 - (w * k as f64 * dt).cos());
        let seam_jerk = |from: AxisState, h: &PoseHistory| {
            let mut p: Vec<f64> = (0..3).rev().map(|k| h.p[k][2]).collect();
            let mut r = StopRamp::new(&l, dt, from);
            for _ in 0..5 {
                r.step();
                p.push(r.state.p[2]);
            }
            max_jerk(&p, dt) / l.stop_jerk[2]
        };
        let mut h = PoseHistory::default();
        for k in 0..=98 {
            h.push([0.0, 0.0, z(k), 0.0, 0.0, 0.0]);
        }
        let smooth = seam_jerk(h.state(dt), &h);
        assert!(smooth <= 1.0 + 1e-6, "{smooth} × stop_jerk");
        // The backward differences themselves (what the safety filter keeps)
        // put a spike of a/(2·dt) ≈ 16 000 m/s³ in the seam.
        let mut naive = h.state(dt);
        naive.v[2] -= 0.5 * naive.a[2] * dt;
        assert!(seam_jerk(naive, &h) > 5.0);
    }

    #[test]
    fn rejoin_offset_decays_to_zero_within_the_limits() {
        let l = limits();
        let dt = 1e-3;
        let (j, a_max) = (l.stop_jerk[2], l.stop_acceleration[2]);
        let cases = [
            // (p m, v m/s, a m/s²): a 20 ms stutter at 2 Hz, a pause at
            // rest behind the stream, a 40 ms stutter at 10 Hz (a beyond
            // stop_acceleration), a tiny one.
            (1.2e-3, -0.126, -8.0),
            (-4e-3, -0.126, 0.0),
            (-0.02, 0.45, 48.0),
            (1e-9, 0.0, 0.0),
        ];
        for (p0, v0, a0) in cases {
            let mut o = AxisState::default();
            o.p[2] = p0;
            o.v[2] = v0;
            o.a[2] = a0;
            o.p[3] = -10.0 * p0;
            let mut b = Rejoin::new(&l, dt, o);
            let t_end = b.duration();
            assert!(t_end > 0.0 && t_end < 0.5, "T = {t_end}");
            let h = history_before(p0, v0, a0, dt);
            let mut p = vec![h[2], h[1], h[0]];
            let mut n = 0;
            while let Some(s) = b.step() {
                n += 1;
                assert!(s.a[2].abs() <= a_max.max(a0.abs()) * (1.0 + 1e-9));
                p.push(s.p[2]);
            }
            assert_eq!(n + 1, (t_end / dt).ceil() as usize, "over at T = {t_end}");
            assert!(b.step().is_none(), "and stays over");
            p.extend([0.0; 3]);
            let jerk = max_jerk(&p, dt) / j;
            assert!(
                jerk <= 1.0 + 1e-6,
                "{p0} {v0} {a0}: jerk {jerk} × stop_jerk"
            );
        }
        // No offset, no blend.
        let mut b = Rejoin::new(&l, dt, AxisState::default());
        assert_eq!(b.duration(), 0.0);
        assert!(b.step().is_none());
    }

    #[test]
    fn min_jerk_move_is_smooth_and_arrives() {
        let speed = [0.05; 6];
        let mut m = MinJerkMove::new(
            [0.0; 6],
            [0.01, 0.0, -0.02, 0.0, 0.0, 0.1],
            &speed,
            0.5,
            1e-3,
        );
        assert!(m.duration() >= 1.875 * 0.1 / 0.05 - 1e-12);
        let last = loop {
            let (s, done) = m.step();
            for i in 0..6 {
                assert!(s.v[i].abs() <= speed[i] + 1e-9);
            }
            if done {
                break s;
            }
        };
        assert!((last.p[2] + 0.02).abs() < 1e-12);
        assert!(last.v.iter().all(|v| v.abs() < 1e-12));
        let (p0, v0, a0) = min_jerk(0.0);
        let (p1, v1, a1) = min_jerk(1.0);
        assert_eq!((p0, v0, a0), (0.0, 0.0, 0.0));
        assert!((p1 - 1.0).abs() < 1e-12 && v1.abs() < 1e-12 && a1.abs() < 1e-12);
    }
}

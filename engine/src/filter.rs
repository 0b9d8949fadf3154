//! The pose-space safety filter and the motion profiles the control thread
//! generates itself (approach, stop ramp, park).
//!
//! The filter keeps a commanded state `(p, v, a)` per axis (relative to home;
//! m and rad). A setpoint within the velocity and acceleration limits passes
//! through exactly; one beyond them is rate-limited and the clamp flagged.
//!
//! # Real-time
//! Everything here is plain arithmetic on fixed-size arrays.

use crate::log::{F_CLAMP_ACC, F_CLAMP_VEL};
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
    pub fn reset(&mut self, state: AxisState) {
        self.state = state;
    }
}

/// A jerk-limited ramp to rest from any state: per axis the acceleration
/// moves toward `−sign(v)·min(A, √(2·J·|v|))` at a jerk of at most `J`, so
/// velocity and acceleration reach zero together.
#[derive(Clone, Copy, Debug)]
pub struct StopRamp {
    pub state: AxisState,
    a_max: [f64; 6],
    j_max: [f64; 6],
    dt: f64,
}

impl StopRamp {
    pub fn new(limits: &PoseLimits, dt: f64, from: AxisState) -> Self {
        StopRamp {
            state: from,
            a_max: limits.stop_acceleration,
            j_max: limits.stop_jerk,
            dt,
        }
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
            // Braking acceleration that lands v and a on zero together, for
            // the velocity this tick would reach; aim at zero acceleration
            // once that velocity crosses zero.
            let v_pred = v + a * dt;
            let a_target = if v != 0.0 && sgn(v_pred) != sgn(v) {
                0.0
            } else {
                -sgn(v_pred) * self.a_max[i].min((2.0 * self.j_max[i] * v_pred.abs()).sqrt())
            };
            let a_new = a + (a_target - a).clamp(-jdt, jdt);
            let mut v_new = v + 0.5 * (a + a_new) * dt;
            if v != 0.0 && sgn(v_new) != sgn(v) {
                v_new = 0.0;
            }
            let a_out = a_new;
            s.p[i] += 0.5 * (v + v_new) * dt;
            s.v[i] = v_new;
            s.a[i] = a_out;
        }
        at_rest
    }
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

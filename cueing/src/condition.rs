//! Before cueing: an input clamp and a per-axis spike limiter.
//!
//! The clamp bounds the specific force (per horizontal axis, and the
//! vertical's departure from 1 g) and the angular velocity; a 10⁶ m/s²
//! glitch becomes the clamp's value. The spike limiter then compares each
//! axis with the mean of its last three inputs: a jump beyond the threshold
//! engages it at once (the output holds its last value), and when the input
//! is within the threshold again it releases over [`ConditionParams::release_s`]
//! (the output blends back to the input). A real step survives: three
//! samples later the mean has caught up and the blend takes it in.
//!
//! # Real-time
//! Allocation-free, `Copy`.

use crate::vehicle::G;
use nalgebra::Vector3;

/// The clamp's and the spike limiter's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConditionParams {
    /// Largest |specific force| per horizontal axis, and vertical departure
    /// from 1 g (m/s²; 10–20 typical).
    pub force_max: f64,
    /// Largest |angular velocity| per axis (rad/s).
    pub rate_max: f64,
    /// Spike threshold of the specific force (m/s² from the mean of the last 3).
    pub force_spike: f64,
    /// Spike threshold of the angular velocity (rad/s).
    pub rate_spike: f64,
    /// Release time of the spike limiter (s).
    pub release_s: f64,
}

impl Default for ConditionParams {
    fn default() -> Self {
        Self {
            force_max: 15.0,
            rate_max: 3.0,
            force_spike: 8.0,
            rate_spike: 1.5,
            release_s: 1.0,
        }
    }
}

/// One axis's spike limiter.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SpikeLimiter {
    last3: [f64; 3],
    filled: usize,
    held: f64,
    blend: f64,
    out: f64,
    /// Spikes caught.
    pub spikes: u64,
}

impl SpikeLimiter {
    /// One input `x` after `dt` seconds: the limited value.
    ///
    /// # Real-time
    /// Allocation-free.
    pub fn step(&mut self, x: f64, threshold: f64, release_s: f64, dt: f64) -> f64 {
        if self.filled == 0 {
            self.last3 = [x; 3];
            self.filled = 3;
            self.held = x;
            self.blend = 1.0;
            self.out = x;
            return x;
        }
        let mean = self.last3.iter().sum::<f64>() / 3.0;
        let spike = (x - mean).abs() > threshold;
        self.last3 = [self.last3[1], self.last3[2], x];
        if spike {
            if self.blend > 0.0 {
                self.spikes += 1;
            }
            self.held = self.out;
            self.blend = 0.0;
        } else {
            self.blend = (self.blend + dt / release_s.max(1e-9)).min(1.0);
        }
        self.out = self.held + self.blend * (x - self.held);
        self.out
    }
}

impl ConditionParams {
    /// The input clamp alone: the specific force within `force_max` (the
    /// vertical about 1 g), the angular velocity within `rate_max`.
    ///
    /// # Real-time
    pub fn clamp(&self, f: Vector3<f64>, w: Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let fc = Vector3::new(
            f.x.clamp(-self.force_max, self.force_max),
            f.y.clamp(-self.force_max, self.force_max),
            f.z.clamp(G - self.force_max, G + self.force_max),
        );
        (fc, w.map(|v| v.clamp(-self.rate_max, self.rate_max)))
    }
}

/// The clamp and six spike limiters (f x, y, z; ω x, y, z).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Conditioner {
    axes: [SpikeLimiter; 6],
}

impl Conditioner {
    /// Clamp and limit one sample, `dt` seconds after the last.
    ///
    /// # Real-time
    /// Allocation-free.
    pub fn step(
        &mut self,
        p: &ConditionParams,
        f: Vector3<f64>,
        w: Vector3<f64>,
        dt: f64,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let (fc, wc) = p.clamp(f, w);
        let mut fo = fc;
        let mut wo = wc;
        for i in 0..3 {
            fo[i] = self.axes[i].step(fc[i], p.force_spike, p.release_s, dt);
            wo[i] = self.axes[3 + i].step(wc[i], p.rate_spike, p.release_s, dt);
        }
        (fo, wo)
    }

    /// Spikes caught, all axes.
    pub fn spikes(&self) -> u64 {
        self.axes.iter().map(|a| a.spikes).sum()
    }

    /// Forget the history (a new stream).
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_huge_spike_is_clamped_then_held_and_released_over_a_second() {
        let p = ConditionParams::default();
        let mut c = Conditioner::default();
        let dt = 1.0 / 60.0;
        let rest = Vector3::new(0.0, 0.0, G);
        for _ in 0..10 {
            c.step(&p, rest, Vector3::zeros(), dt);
        }
        let (f, _) = c.step(&p, Vector3::new(1e6, 0.0, G), Vector3::zeros(), dt);
        assert_eq!(f.x, 0.0, "held at the last value");
        assert_eq!(c.spikes(), 1);
        // Back to normal: the output blends in, never above the input.
        let mut outs = Vec::new();
        for _ in 0..70 {
            outs.push(c.step(&p, rest, Vector3::zeros(), dt).0.x);
        }
        assert!(outs.iter().all(|v| v.abs() < 1e-12), "{outs:?}");
    }

    #[test]
    fn a_real_step_is_taken_in_smoothly_within_the_release_time() {
        let p = ConditionParams::default();
        let mut s = SpikeLimiter::default();
        let dt = 1.0 / 60.0;
        for _ in 0..5 {
            s.step(0.0, p.force_spike, p.release_s, dt);
        }
        let mut last = 0.0;
        let mut out = 0.0;
        for _ in 0..90 {
            out = s.step(12.0, p.force_spike, p.release_s, dt);
            assert!(out - last <= 12.0 * dt / p.release_s + 1e-9 || last == 0.0);
            last = out;
        }
        assert_eq!(out, 12.0);
        assert_eq!(s.spikes, 1);
    }

    #[test]
    fn the_clamp_bounds_each_axis() {
        let p = ConditionParams::default();
        let mut c = Conditioner::default();
        let (f, w) = c.step(
            &p,
            Vector3::new(-40.0, 3.0, 100.0),
            Vector3::new(0.0, 9.0, 0.0),
            0.01,
        );
        assert_eq!(f, Vector3::new(-15.0, 3.0, G + 15.0));
        assert_eq!(w.y, 3.0);
    }
}

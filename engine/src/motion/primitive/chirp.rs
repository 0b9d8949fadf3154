//! `chirp`: a linear frequency sweep on one axis.

use super::super::profile::envelope;
use super::{axis_name, Kin, MotionError, Primitive};
use std::f64::consts::PI;

/// A linear chirp on one axis: frequency from `f0` to `f1` over the duration.
#[derive(Clone, Debug, PartialEq)]
pub struct ChirpSpec {
    /// Axis index 0..6.
    pub axis: usize,
    /// Amplitude (m or rad).
    pub amplitude: f64,
    /// Start frequency (Hz).
    pub f0: f64,
    /// End frequency (Hz).
    pub f1: f64,
    /// Duration (s), ramps included.
    pub duration: f64,
    /// Smooth amplitude ramp in and out (s).
    pub ramp: f64,
}

impl Primitive for ChirpSpec {
    fn duration(&self) -> f64 {
        self.duration
    }

    fn name(&self) -> String {
        format!("chirp({})", axis_name(self.axis))
    }

    fn eval(&self, t: f64) -> Result<Kin, MotionError> {
        let c = self;
        // φ = 2π (f0 t + (f1 − f0) t² / 2D); ω = φ', ω' constant.
        let k1 = (c.f1 - c.f0) / c.duration;
        let phi = 2.0 * PI * (c.f0 * t + 0.5 * k1 * t * t);
        let w = 2.0 * PI * (c.f0 + k1 * t);
        let dw = 2.0 * PI * k1;
        let (e0, e1, e2) = envelope(t, c.ramp, c.duration);
        let (s, co) = phi.sin_cos();
        let a = c.amplitude;
        let mut k = Kin::default();
        k.p[c.axis] = a * e0 * s;
        k.v[c.axis] = a * (e1 * s + e0 * w * co);
        k.a[c.axis] = a * (e2 * s + 2.0 * e1 * w * co + e0 * (dw * co - w * w * s));
        Ok(k)
    }
}

//! `sine`: a sine on one axis with smooth ramps.

use super::super::profile::{envelope, enveloped_sine};
use super::{axis_name, Kin, MotionError, Primitive};
use std::f64::consts::PI;

/// Parameters of a sine on one axis (the paper's sine generator).
#[derive(Clone, Debug, PartialEq)]
pub struct SineSpec {
    /// Axis index 0..6 (`x y z roll pitch yaw`).
    pub axis: usize,
    /// Amplitude (m or rad); typical 0.02 m or 0.17 rad.
    pub amplitude: f64,
    /// Frequency (Hz); typical 2.
    pub freq: f64,
    /// Phase at t = 0 (rad).
    pub phase: f64,
    /// Duration (s), ramps included.
    pub duration: f64,
    /// Smooth amplitude ramp in and out (s); 0 = none.
    pub ramp: f64,
    /// Centre of rotation for rotation axes, in the platform frame (m).
    pub pivot: [f64; 3],
}

impl Default for SineSpec {
    fn default() -> Self {
        SineSpec {
            axis: 2,
            amplitude: 0.0,
            freq: 1.0,
            phase: 0.0,
            duration: 1.0,
            ramp: 0.0,
            pivot: [0.0; 3],
        }
    }
}

impl Primitive for SineSpec {
    fn duration(&self) -> f64 {
        self.duration
    }

    fn name(&self) -> String {
        format!("sine({})", axis_name(self.axis))
    }

    fn eval(&self, t: f64) -> Result<Kin, MotionError> {
        let e = envelope(t, self.ramp, self.duration);
        let (p, v, a) = enveloped_sine(self.amplitude, 2.0 * PI * self.freq, self.phase, t, e);
        let mut k = Kin::default();
        k.p[self.axis] = p;
        k.v[self.axis] = v;
        k.a[self.axis] = a;
        Ok(k)
    }
}

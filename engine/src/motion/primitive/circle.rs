//! `circle`: the paper's circular translation and wobble.

use super::super::profile::{envelope, enveloped_sine};
use super::{Kin, MotionError, Primitive};
use std::f64::consts::PI;

/// Parameters of the paper's circle: circular translation and wobble.
#[derive(Clone, Debug, PartialEq)]
pub struct CircleSpec {
    /// Radius of the translation (m).
    pub radius: f64,
    /// Tilt of the wobble (rad).
    pub angle: f64,
    /// Frequency (Hz).
    pub freq: f64,
    /// Rounds at full amplitude.
    pub rounds: f64,
    /// Translation: +1 clockwise (`y = −r sin ωt`), −1 counter-clockwise, 0 off.
    pub translate: f64,
    /// Wobble: +1 clockwise (`pitch = +θ cos ωt`), −1 counter-clockwise, 0 off.
    pub rotate: f64,
    /// Ramp in and out (s), before and after the rounds.
    pub ramp: f64,
}

impl CircleSpec {
    /// Total duration (s): ramp + rounds / freq + ramp.
    pub fn duration(&self) -> f64 {
        2.0 * self.ramp + self.rounds / self.freq
    }
}

impl Primitive for CircleSpec {
    fn duration(&self) -> f64 {
        CircleSpec::duration(self)
    }

    fn name(&self) -> String {
        "circle".into()
    }

    fn eval(&self, t: f64) -> Result<Kin, MotionError> {
        let c = self;
        let w = 2.0 * PI * c.freq;
        let e = envelope(t, c.ramp, c.duration());
        let mut k = Kin::default();
        let mut set = |i: usize, (p, v, a): (f64, f64, f64)| {
            k.p[i] = p;
            k.v[i] = v;
            k.a[i] = a;
        };
        // x = r cos ωt, y = ∓r sin ωt, roll = θ sin ωt, pitch = ±θ cos ωt.
        set(
            0,
            enveloped_sine(c.radius * c.translate.abs(), w, PI / 2.0, t, e),
        );
        set(1, enveloped_sine(-c.radius * c.translate, w, 0.0, t, e));
        set(3, enveloped_sine(c.angle * c.rotate.abs(), w, 0.0, t, e));
        set(4, enveloped_sine(c.angle * c.rotate, w, PI / 2.0, t, e));
        Ok(k)
    }
}

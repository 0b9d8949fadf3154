//! `move_to`: a minimum-jerk move from the start pose to a target.

use super::super::profile::min_jerk;
use super::{Coords, Kin, Motion, MotionError, Primitive};

/// Minimum-jerk move from the start pose to a target.
#[derive(Clone, Debug, PartialEq)]
pub struct MoveTo {
    /// Start pose (`None`: where the motion starts).
    pub from: Option<Coords>,
    /// Target pose.
    pub target: Coords,
    /// Duration (s).
    pub duration: f64,
}

impl Primitive for MoveTo {
    fn duration(&self) -> f64 {
        self.duration
    }

    fn name(&self) -> String {
        "move_to".into()
    }

    fn eval(&self, t: f64) -> Result<Kin, MotionError> {
        let (from, target, duration) = (self.from.unwrap_or_default(), self.target, self.duration);
        let (s, ds, dds) = min_jerk(t / duration);
        let mut k = Kin::default();
        for i in 0..6 {
            let h = target[i] - from[i];
            k.p[i] = from[i] + h * s;
            k.v[i] = h * ds / duration;
            k.a[i] = h * dds / (duration * duration);
        }
        Ok(k)
    }

    fn bind(&self, from: Coords) -> Option<Motion> {
        self.from.is_none().then(|| {
            Motion::prim(MoveTo {
                from: Some(from),
                ..*self
            })
        })
    }
}

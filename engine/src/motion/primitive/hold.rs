//! `hold`: stay at a pose.

use super::{Coords, Kin, Motion, MotionError, Primitive};

/// Stay at a pose (`None`: where the motion starts).
#[derive(Clone, Debug, PartialEq)]
pub struct Hold {
    /// Pose held, or `None` to hold the starting pose.
    pub pose: Option<Coords>,
    /// Duration (s).
    pub duration: f64,
}

impl Primitive for Hold {
    fn duration(&self) -> f64 {
        self.duration
    }

    fn name(&self) -> String {
        "hold".into()
    }

    fn eval(&self, _t: f64) -> Result<Kin, MotionError> {
        Ok(Kin::rest(self.pose.unwrap_or_default()))
    }

    fn bind(&self, from: Coords) -> Option<Motion> {
        self.pose.is_none().then(|| {
            Motion::prim(Hold {
                pose: Some(from),
                ..*self
            })
        })
    }

    fn rest_until(&self, t: f64) -> Option<f64> {
        (self.pose.is_some() && t < self.duration).then_some(self.duration)
    }
}

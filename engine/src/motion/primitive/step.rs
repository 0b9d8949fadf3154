//! `step`: jump to a target and hold it.

use super::super::STEP_WINDOW;
use super::{Coords, Kin, MotionError, Primitive};

/// Jump to a target and hold it.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// Target pose.
    pub target: Coords,
    /// Hold time after the jump (s).
    pub hold: f64,
}

impl Primitive for Step {
    fn duration(&self) -> f64 {
        self.hold
    }

    fn name(&self) -> String {
        "step".into()
    }

    fn eval(&self, t: f64) -> Result<Kin, MotionError> {
        Ok(Kin {
            step: t < STEP_WINDOW,
            ..Kin::rest(self.target)
        })
    }

    fn rest_until(&self, t: f64) -> Option<f64> {
        (t >= STEP_WINDOW && t < self.hold).then_some(self.hold)
    }

    fn starts_with_step(&self) -> bool {
        true
    }
}

//! The one interface every cueing algorithm meets: [`Cueing`], vehicle
//! samples in, platform pose targets out, stepped at the algorithm's own
//! fixed rate. The engine plays any of them the same way
//! (`engine::source::cue`); `cue(source, #{ algorithm: … })` chooses one.
//!
//! ```
//! use cueing::{ClassicalWashout, Cueing, VehicleState, WashoutParams};
//! let mut c: Box<dyn Cueing> = Box::new(ClassicalWashout::new(WashoutParams::default(), 1000.0));
//! assert_eq!(c.rate_hz(), 1000.0);
//! let at_rest = VehicleState::at_rest(0.0);
//! assert_eq!(c.step(Some(&at_rest)), [0.0; 6]);
//! ```

use crate::optimal::OptimalCueing;
use crate::vehicle::VehicleState;
use crate::washout::ClassicalWashout;
pub use crate::washout::{Mode, Target};

/// A cueing algorithm: a fixed-rate filter from the vehicle's motion to the
/// platform's pose, with the safety modes of the washout's front page
/// (stale hold, neutral, ramp-in) built in.
pub trait Cueing: Send {
    /// One step: `sample` is the motion sample that arrived since the last
    /// step, if one did. Returns the platform's pose target relative to
    /// home: `[x, y, z]` mm, `[roll, pitch, yaw]` deg (`R = Rz·Ry·Rx`).
    ///
    /// # Real-time
    /// Allocation-free.
    fn step(&mut self, sample: Option<&VehicleState>) -> Target;

    /// How many steps a second it takes (Hz): the rate it was built for.
    fn rate_hz(&self) -> f64;

    /// What it is doing (waiting, cueing, holding, going to neutral).
    fn mode(&self) -> Mode;

    /// Spikes its input limiter caught so far.
    fn spikes(&self) -> u64;

    /// Its name in `cue(…, #{ algorithm })` and in messages.
    fn name(&self) -> &'static str;
}

impl Cueing for ClassicalWashout {
    fn step(&mut self, sample: Option<&VehicleState>) -> Target {
        ClassicalWashout::step(self, sample)
    }

    fn rate_hz(&self) -> f64 {
        ClassicalWashout::rate_hz(self)
    }

    fn mode(&self) -> Mode {
        ClassicalWashout::mode(self)
    }

    fn spikes(&self) -> u64 {
        ClassicalWashout::spikes(self)
    }

    fn name(&self) -> &'static str {
        "classical"
    }
}

impl Cueing for OptimalCueing {
    /// Not real-time: an update solves four small programs (see
    /// [`crate::optimal`]); the engine steps it on the script thread.
    fn step(&mut self, sample: Option<&VehicleState>) -> Target {
        OptimalCueing::step(self, sample)
    }

    fn rate_hz(&self) -> f64 {
        OptimalCueing::rate_hz(self)
    }

    fn mode(&self) -> Mode {
        OptimalCueing::mode(self)
    }

    fn spikes(&self) -> u64 {
        OptimalCueing::spikes(self)
    }

    fn name(&self) -> &'static str {
        "optimal"
    }
}

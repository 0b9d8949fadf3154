//! What is known of the vehicle ahead: a recorded drive's samples, for a
//! cueing that plans toward them ([`crate::optimal::OptimalCueing::with_preview`],
//! [`crate::ClassicalWashout::with_preview`]).

use crate::vehicle::VehicleState;

/// What is known of the vehicle ahead of now: a recorded drive's samples,
/// on their own clock. The optimal cueing plans toward them over its
/// horizon instead of holding the newest sample (constant prediction); the
/// classical washout plans its tilt over the whole drive.
///
/// ```
/// use cueing::preview::Preview;
/// use cueing::VehicleState;
/// let drive: Vec<VehicleState> = (0..10).map(|k| VehicleState::at_rest(0.1 * k as f64)).collect();
/// let p = Preview::new(drive);
/// assert_eq!(p.at(0.25).map(|s| s.t), Some(0.2));
/// assert!(p.at(1.05).is_none(), "past the drive's end");
/// ```
#[derive(Clone, Debug, Default)]
pub struct Preview {
    samples: Vec<VehicleState>,
}

impl Preview {
    /// A drive's samples, oldest first (their times rising).
    pub fn new(samples: Vec<VehicleState>) -> Self {
        Preview { samples }
    }

    /// The drive's samples, oldest first.
    pub fn samples(&self) -> &[VehicleState] {
        &self.samples
    }

    /// The sample that holds at drive time `t` (s): the last one at or
    /// before it; `None` before the first and past the last one's period.
    pub fn at(&self, t: f64) -> Option<&VehicleState> {
        let n = self.samples.partition_point(|s| s.t <= t);
        let last = self.samples.last()?;
        let period = match self.samples.len() {
            0 | 1 => 0.0,
            len => (last.t - self.samples[0].t) / (len - 1) as f64,
        };
        if n == 0 || t > last.t + period {
            return None;
        }
        Some(&self.samples[n - 1])
    }
}

//! The quintic join: from one full state to another.

use super::super::profile::quintic;
use super::{Kin, MotionError, Primitive};
use crate::pose::State;

/// Quintic from one full state to another (a smooth join).
#[derive(Clone, Debug, PartialEq)]
pub struct Quintic {
    /// Start state.
    pub from: State,
    /// End state.
    pub to: State,
    /// Duration (s).
    pub duration: f64,
}

impl Primitive for Quintic {
    fn duration(&self) -> f64 {
        self.duration
    }

    fn name(&self) -> String {
        "join".into()
    }

    fn eval(&self, t: f64) -> Result<Kin, MotionError> {
        let (from, to) = (&self.from, &self.to);
        let mut k = Kin::default();
        for i in 0..6 {
            let (p, v, a) = quintic(
                (from.p[i], from.v[i], from.a[i]),
                (to.p[i], to.v[i], to.a[i]),
                self.duration,
                t,
            );
            k.p[i] = p;
            k.v[i] = v;
            k.a[i] = a;
        }
        Ok(k)
    }
}

//! `motion(closure)`: a user callback, differentiated by central
//! differences (h = [`CLOSURE_H`]) and memoised.

use super::super::CLOSURE_H;
use super::{Coords, Kin, MotionError, Primitive};
use std::sync::{Arc, Mutex};

/// A user callback: motion time (s, in `[0, duration]`) → pose offset (m, rad).
pub type CustomFn = Arc<dyn Fn(f64) -> Result<Coords, MotionError> + Send + Sync>;

/// A user callback (a script closure).
#[derive(Clone)]
pub struct Custom {
    /// Duration (s).
    pub duration: f64,
    /// The callback.
    pub f: CustomFn,
    /// Memo of recent evaluations (t in ns → pose).
    pub memo: Arc<Mutex<Memo>>,
}

impl Custom {
    /// The callback `f` over `duration` s, with an empty memo.
    pub fn new(duration: f64, f: CustomFn) -> Custom {
        Custom {
            duration,
            f,
            memo: Arc::new(Mutex::new(Memo::default())),
        }
    }
}

impl Primitive for Custom {
    fn duration(&self) -> f64 {
        self.duration
    }

    fn name(&self) -> String {
        "motion(closure)".into()
    }

    fn eval(&self, t: f64) -> Result<Kin, MotionError> {
        let (duration, f, memo) = (self.duration, &self.f, &self.memo);
        let call = |t: f64| -> Result<Coords, MotionError> {
            if let Some(c) = memo.lock().ok().and_then(|m| m.get(t)) {
                return Ok(c);
            }
            let c = f(t)?;
            if let Ok(mut m) = memo.lock() {
                m.put(t, c);
            }
            Ok(c)
        };
        let h = CLOSURE_H;
        let p = call(t)?;
        if duration < 2.0 * h {
            return Ok(Kin::rest(p));
        }
        let (v, a) = if t - h < 0.0 {
            let (p1, p2) = (call(t + h)?, call(t + 2.0 * h)?);
            (
                std::array::from_fn(|i| (-3.0 * p[i] + 4.0 * p1[i] - p2[i]) / (2.0 * h)),
                std::array::from_fn(|i| (p[i] - 2.0 * p1[i] + p2[i]) / (h * h)),
            )
        } else if t + h > duration {
            let (p1, p2) = (call(t - h)?, call(t - 2.0 * h)?);
            (
                std::array::from_fn(|i| (3.0 * p[i] - 4.0 * p1[i] + p2[i]) / (2.0 * h)),
                std::array::from_fn(|i| (p[i] - 2.0 * p1[i] + p2[i]) / (h * h)),
            )
        } else {
            let (pm, pp) = (call(t - h)?, call(t + h)?);
            (
                std::array::from_fn(|i| (pp[i] - pm[i]) / (2.0 * h)),
                std::array::from_fn(|i| (pp[i] - 2.0 * p[i] + pm[i]) / (h * h)),
            )
        };
        Ok(Kin::new(p, v, a))
    }
}

/// Memo of the last closure evaluations, keyed by time in whole nanoseconds.
#[derive(Default)]
pub struct Memo {
    entries: [(u64, Coords); 4],
    used: usize,
    next: usize,
}

impl Memo {
    /// Key of a time: nanoseconds, so that `j·dt + dt` and `(j + 1)·dt` meet.
    fn key(t: f64) -> u64 {
        (t * 1e9).round() as i64 as u64
    }
    fn get(&self, t: f64) -> Option<Coords> {
        let b = Self::key(t);
        self.entries[..self.used]
            .iter()
            .find(|e| e.0 == b)
            .map(|e| e.1)
    }
    fn put(&mut self, t: f64, c: Coords) {
        self.entries[self.next] = (Self::key(t), c);
        self.next = (self.next + 1) % self.entries.len();
        self.used = (self.used + 1).min(self.entries.len());
    }
}

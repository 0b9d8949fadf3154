//! Motion values: functions of time → platform pose over a duration.
//!
//! A [`Motion`] is an immutable tree of primitives (sine, circle, step,
//! minimum-jerk move, waypoints, hold, quintic transition, user closure) and
//! combinators (sequence, sum, scale, repeat, speed, reverse, blend, about a
//! point, label). It knows nothing of Rhai: the script host builds these
//! values, and a user closure reaches it only as a [`CustomFn`] callback.
//!
//! Poses are offsets relative to home, `[x, y, z, roll, pitch, yaw]` in m and
//! rad ([`Coords`]); [`Motion::eval`] returns the pose with its first and
//! second time derivatives, a [`State`], in a [`Kin`] that adds the label
//! in force and whether it is a `step`'s jump.
//!
//! ## Where things are
//!
//! - `value.rs` — the [`Motion`] tree, the chain `then` builds, durations
//!   and names;
//! - `primitive/` — the [`Primitive`] trait and one file per primitive
//!   (`hold`, `sine`, `circle`, `chirp`, `step`, `move_to`, `waypoints`,
//!   `track` for tables of timed poses, `quintic` for joins, `custom` for
//!   closures): its parameters, duration, name and evaluation, listed in
//!   one table in `primitive/mod.rs`;
//! - `eval.rs` — [`Motion::eval`], the combinators' rules, and what else is
//!   asked at a time (the table row played, a stretch at rest, a leading step);
//! - `resolve.rs` — [`Motion::resolve`]: relative starts bound, joins inserted;
//! - `profile.rs` — [`min_jerk`], the quintic, envelopes, the pivot offset.
//!
//! ## Derivatives
//!
//! - Primitives and combinators are differentiated **analytically** (chain and
//!   product rules; `about` uses the Euler-rate matrix of [`crate::pose`]).
//! - A user closure is differentiated by **central differences with
//!   h = 1 ms** (one-sided second-order differences at its two ends, so the
//!   closure is never evaluated outside `[0, duration]`). Evaluations are
//!   memoised, so sampling a closure on the 1 kHz grid costs one call per sample.
//!
//! ## Relative starts and joins
//!
//! `hold`, `move_to`, `step` and `waypoints` start "from wherever the platform
//! is": [`Motion::resolve`] binds them to the state the motion starts from
//! (unbound, they start from home). Resolving a sequence also inserts a
//! minimum-jerk (quintic) transition wherever one part does not start where
//! the previous one ended, in position, velocity and acceleration, unless the
//! next part begins with a `step` (a jump the script asked for).
//!
//! ```
//! use engine::motion::{Motion, SineSpec};
//! let m = Motion::sine(SineSpec { axis: 2, amplitude: 0.02, freq: 2.0, duration: 3.0, ..SineSpec::default() });
//! let k = m.eval(0.125 + 1.0).unwrap(); // a crest, past the ramp
//! assert!((k.p[2] - 0.02).abs() < 1e-12);
//! ```

mod eval;
pub mod primitive;
mod profile;
mod resolve;
mod value;

pub use crate::pose::{Coords, State};
pub use primitive::track;
pub use primitive::{
    ChirpSpec, CircleSpec, Custom, CustomFn, Hold, Memo, MoveTo, Primitive, Quintic, SineSpec,
    Step, WaypointShape, Waypoints,
};
pub use profile::min_jerk;
pub(crate) use profile::{quintic, quintic_coefficients};
pub use resolve::{states_meet, transition, JoinConfig};
pub use value::{Link, Motion};

/// Step of the closure's finite differences (s).
pub const CLOSURE_H: f64 = 1e-3;

/// A sample counts as the first sample of a `step` when its local time is
/// below this (s): one sample at 1 kHz.
pub const STEP_WINDOW: f64 = 0.999e-3;

/// Why a motion could not be evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MotionError {
    /// A user closure failed.
    #[error("{message}")]
    Closure {
        /// Motion time of the closure (s).
        t: f64,
        /// What went wrong.
        message: String,
        /// Source of the failing expression (file), when known.
        file: Option<String>,
        /// Line and column in the script of the failing expression, when known.
        line_col: Option<(usize, usize)>,
    },
    /// A motion produced a NaN or an infinity.
    #[error("the motion gave a non-finite {what} at motion time t = {t:.3} s")]
    NotFinite {
        /// Motion time (s).
        t: f64,
        /// Which quantity ("pose", "velocity", "acceleration").
        what: &'static str,
    },
    /// A run was stopped.
    #[error("stopped")]
    Stopped,
    /// Resolving the motion would expand it into more parts than
    /// [`MAX_RESOLVED_PARTS`] (e.g. repeats of repeats).
    #[error("the motion expands into more than {limit} parts when played (repeats of repeats?)")]
    TooLarge {
        /// The limit, [`MAX_RESOLVED_PARTS`].
        limit: usize,
    },
}

/// Most parts one played motion may expand into when it is resolved
/// (sequence parts, repetitions and inserted joins counted together): a
/// bound on the memory a `play` takes, whatever the script nests.
pub const MAX_RESOLVED_PARTS: usize = 1_000_000;

/// A motion's sample: its [`State`] at one instant (pose, velocity and
/// acceleration) with what the motion says of that instant, the label in
/// force and whether it is a `step`'s jump.
///
/// It dereferences to its state (`k.p` is `k.state.p`): the samples are
/// read as states at every use (blends, checks, sinks), and the two tags
/// travel with them untouched; one state type, with no second copy of its
/// fields.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Kin {
    /// Pose offset (m, rad), coordinate rates (m/s, rad/s) and
    /// accelerations (m/s², rad/s²).
    pub state: State,
    /// Innermost label id in force (0 = none).
    pub label: u16,
    /// First sample of a `step` (an intended jump).
    pub step: bool,
}

impl std::ops::Deref for Kin {
    type Target = State;
    fn deref(&self) -> &State {
        &self.state
    }
}

impl std::ops::DerefMut for Kin {
    fn deref_mut(&mut self) -> &mut State {
        &mut self.state
    }
}

impl From<State> for Kin {
    /// The state, unlabelled, no jump.
    fn from(state: State) -> Kin {
        Kin {
            state,
            ..Kin::default()
        }
    }
}

impl Kin {
    /// The state `p`, `v`, `a`, unlabelled, no jump.
    pub fn new(p: Coords, v: Coords, a: Coords) -> Kin {
        Kin::from(State { p, v, a })
    }

    /// The sample `dt` later at constant acceleration ([`State::advanced`]),
    /// its tags kept.
    pub fn advanced(&self, dt: f64) -> Kin {
        Kin {
            state: self.state.advanced(dt),
            ..*self
        }
    }

    /// At rest at `p`.
    pub fn rest(p: Coords) -> Kin {
        Kin::from(State::rest(p))
    }

    fn check_finite(&self, t: f64) -> Result<(), MotionError> {
        for (what, c) in [
            ("pose", &self.p),
            ("velocity", &self.v),
            ("acceleration", &self.a),
        ] {
            if c.iter().any(|x| !x.is_finite()) {
                return Err(MotionError::NotFinite { t, what });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;

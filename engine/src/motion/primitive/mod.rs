//! The primitives: the motions with no inner motion, each in a file of its
//! own with its parameters, duration, name and evaluation, behind the
//! [`Primitive`] trait that [`Motion::Prim`] holds.
//!
//! A new primitive is one file here (a parameter struct implementing
//! [`Primitive`]) and one line in the table below; its Rhai constructor is
//! the one other line, in `script/motion_mod.rs`. The combinators
//! (`eval.rs`, `resolve.rs`) never name a primitive.

use super::{Coords, Kin, Motion, MotionError};
use std::sync::Arc;
use track::TableRow;

/// A motion with no inner motion: a function of its own local time.
pub trait Primitive: Send + Sync {
    /// Duration (s).
    fn duration(&self) -> f64;

    /// Its name in messages, without the duration ("sine(z)").
    fn name(&self) -> String;

    /// Pose, rates and accelerations at local time `t`, in
    /// `[0, duration]`.
    ///
    /// # Real-time
    /// Sampled once per setpoint: no allocation (a closure's own
    /// evaluation aside).
    fn eval(&self, t: f64) -> Result<Kin, MotionError>;

    /// The primitive bound to the pose `from` where it starts, when it
    /// starts "from wherever the platform is" and is not bound yet
    /// ([`Motion::resolve`]); `None` when it starts where it is written.
    fn bind(&self, _from: Coords) -> Option<Motion> {
        None
    }

    /// The end (s) of its stretch at rest at one pose from `t` on
    /// ([`Motion::rest_until`]); `None` when it is not at rest at `t` or
    /// cannot tell.
    fn rest_until(&self, _t: f64) -> Option<f64> {
        None
    }

    /// Whether it begins with an intended jump (a `step`): a sequence
    /// inserts no join before it.
    fn starts_with_step(&self) -> bool {
        false
    }

    /// The row of a table it plays at `t` ([`Motion::table_row_at`]).
    fn table_row_at(&self, _t: f64) -> Option<TableRow> {
        None
    }
}

impl Motion {
    /// The motion of the primitive `p`.
    pub fn prim(p: impl Primitive + 'static) -> Motion {
        Motion::Prim(Arc::new(p))
    }
}

/// The table of primitives: a file each, its parameter type re-exported.
macro_rules! primitives {
    ($($file:ident: $($ty:ident),+;)*) => {
        $(mod $file; pub use $file::{$($ty),+};)*
    };
}

primitives! {
    hold: Hold;
    sine: SineSpec;
    circle: CircleSpec;
    chirp: ChirpSpec;
    step: Step;
    move_to: MoveTo;
    waypoints: Waypoints, WaypointShape;
    quintic: Quintic;
    custom: Custom, CustomFn, Memo;
}

pub mod track;

/// The name of axis `i` (`x` … `yaw`).
fn axis_name(i: usize) -> &'static str {
    crate::pose::AXES.get(i).copied().unwrap_or("?")
}

//! Dynamics of the closed chain: the platform (with its payload) held by
//! four 3-joint legs through ball joints.
//!
//! The platform pose is the natural set of minimal coordinates of the
//! mechanism: the exact IK gives every joint angle from it, and so every
//! joint velocity and acceleration from its rates. Everything here is built
//! once from the robot description ([`Dynamics::new`]) and evaluated per
//! sample without allocating:
//!
//! - [`motion`](mod@motion): second-order kinematics — pose coordinates,
//!   their rates and accelerations ([`PlatformMotion`]) → joint angles,
//!   velocities and accelerations ([`JointMotion`]), centripetal terms
//!   included;
//! - [`inverse`](mod@inverse): inverse dynamics — the 12 joint torques
//!   ([`Torques`]) that produce a motion: platform + payload Newton–Euler,
//!   each leg's recursive Newton–Euler with its ball-joint force at the tip,
//!   and the six internal-force directions chosen for the least Σ current²;
//!   gravity torques alone;
//! - [`lagrange`](mod@lagrange): the task-space mass matrix `M(x)` and bias
//!   `h(x, ẋ)` with `M ṫ + h = Jqᵀ τ`, and the mechanism's energy;
//! - [`regressor`](mod@regressor): the identification regressor, linear in
//!   the payload's ten inertial parameters and the joints' friction and
//!   armature ([`Theta`]);
//! - [`modes`](mod@modes): the PD law linearised at the loaded equilibrium
//!   with gravity ([`Linearisation`]): stiffness, damping, mass, the modes
//!   and the transfer function from the reference to the pose.
//!
//! The model ([`body`](mod@body)) is the simulator's: leg links from
//! `RobotModel::leg_links` (the foot merged into the lower leg), the
//! platform and the payload block as one rigid body, gravity from the
//! description's `gravity` key.
//!
//! ```
//! use engine::dynamics::Dynamics;
//! use engine::robot::RobotModel;
//! let model = RobotModel::default_model().with_payload(1.2);
//! let dynamics = Dynamics::new(&model);
//! // A 2 Hz, ±20 mm sine along x, at its zero crossing (full speed).
//! let w = std::f64::consts::TAU * 2.0;
//! let (p, v, a) = ([0.0; 6], [0.02 * w, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0; 6]);
//! let t = dynamics.inverse_dynamics(&p, &v, &a).unwrap();
//! assert!(t.peak_current < model.actuator.current_limit && !t.saturated);
//! let g = dynamics.gravity(&[0.0; 6]).unwrap();
//! assert!(g.tau.iter().any(|x| x.abs() > 0.1)); // N·m: the knees hold the weight
//! ```

pub mod body;
pub mod inverse;
pub mod lagrange;
pub mod model;
pub mod modes;
pub mod motion;
pub mod regressor;

#[cfg(test)]
mod tests;

pub use body::Body;
pub use inverse::Torques;
pub use lagrange::Energy;
pub use model::Dynamics;
pub use modes::{DelayMargin, Linearisation, Mode};
pub use motion::{JointMotion, PlatformMotion};
pub use regressor::{smooth_sign, ConsistencyError, Regressor, Theta, N_THETA, THETA_NAMES};

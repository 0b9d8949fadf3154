//! The 1 kHz control tick: one staged pipeline, the same under the wall clock
//! and the virtual clock.
//!
//! Each [`Controller::tick`] runs, in order, and times each stage:
//!
//! 1. **read** ([`Stage::Read`]) — the backend's state (joint positions,
//!    velocities, currents, …) and the operator's signals;
//! 2. **take** — one setpoint from the pose stream, NaN/inf and the
//!    workspace box checked (an empty stream is an *underrun*, counted; see
//!    *Holding and rejoining* below; held longer than the robot's
//!    `underrun_timeout`, or underruns adding up to `max_lag`, stop the run);
//! 3. **filter** — per-axis velocity, acceleration and jerk limited
//!    ([`SafetyFilter`]); during a stop the jerk-limited [`StopRamp`], the
//!    park move or the final hold replace the stream;
//! 4. **brake_ahead** — without a preflight, a stop from the pose about to be
//!    commanded must end within reach, else the motion brakes now;
//! 5. **ik** — exact inverse kinematics of the filtered pose with every limit,
//!    and joint velocity references from the Jacobian; a pose the IK rejects is
//!    never commanded (the last good one is held and the run stops);
//! 6. **dynamics** ([`Stage::Dynamics`]) — the feed-forward current `i_ff`
//!    of the commanded motion, by the [`ControlMode`]: none (`pd`), the
//!    gravity torques of the commanded pose (`gravity`), or the closed
//!    chain's inverse dynamics of its pose, rates and accelerations (`full`),
//!    bounded to `control.feedforward_share` of the current limit (see
//!    *Feed-forward* below);
//! 7. **write** — the joint command (position, velocity, feed-forward
//!    current, gains, current limit);
//! 8. **estimate** — the pose from the measured joints (rigid-fit FK);
//!    during the home hold at the start, the tare ([`crate::tare`]): the
//!    payload's mass from the gravity currents (averaged while the target
//!    dithers about home so the joints' dry friction averages out: the
//!    dither is added to the script's target at stage 2, and to the start's
//!    approach, flagged `TickFlags::TARE_DITHER`), published in
//!    [`Signals::tare`] (and, with [`ControlConfig::payload_auto`], taken
//!    into the feed-forward's mass model) before the motion starts;
//! 9. **record** — a fixed-size [`TickRecord`] and the [`Status`] snapshot.
//!
//! Each stage is one method of [`Controller`], billed to its [`Stage`].
//!
//! # Where things are
//! - `controller.rs` — [`Controller`] and [`Controller::tick`], the stages
//!   in order, and every stage but the take;
//! - `take.rs` — stage 2: the start, the approach, the setpoint taken, the
//!   hold, the idle hold, the jog, the rejoin;
//! - `state.rs` — the run's states and their transitions, in one enum and
//!   one function (start, approach, track, stopping, park, hold, safe,
//!   done; within track: stream, hold, rejoin, jog);
//! - `feedforward.rs` — the feed-forward law ([`feedforward`]), shared with
//!   the dry run's current budget and the report;
//! - `config.rs` — [`ControlConfig`], [`HoldError`]; `stop.rs` —
//!   [`StopReason`]; `stage.rs` — [`Stage`], [`StageTimes`], [`Counters`].
//!
//! # Holding and rejoining
//! Every motion the tick makes up itself continues the last three commanded
//! poses through [`PoseHistory::state`], so no seam adds a jerk spike.
//!
//! - **Hold.** When the stream runs dry while tracking (an underrun, flag
//!   `TickFlags::UNDERRUN`) or the operator pauses (`TickFlags::PAUSED`), the commanded pose
//!   brakes on one jerk-limited [`StopRamp`] (`limits.stop_acceleration`,
//!   `limits.stop_jerk`) from its present state, reaches rest and stays
//!   there for as long as the hold lasts. A stop during a hold (the underrun
//!   timeout, `max_lag`, Ctrl-C, …) is that same ramp going on.
//! - **Rejoin.** When setpoints come back, the offset of the commanded poses
//!   from the stream's (in position, velocity and acceleration) decays to
//!   zero along a quintic ([`Rejoin`]) whose duration keeps the offset within
//!   the stop ramp's acceleration and jerk limits; each tick commands the
//!   stream's pose plus the offset, through the safety filter as usual
//!   (`TickFlags::REJOIN`). After the blend the stream passes exactly again. Another
//!   gap during a rejoin starts a new hold from where the pose is.
//!
//! So the commanded jerk is at most `limits.stop_jerk` on top of the script's
//! own (while stream plus offset stay within the filter's limits, which then
//! pass them exactly). In a 10 mm, 2 Hz z motion a stutter of 5–40 ms, or a
//! pause, at speed is rejoined in T = 33–39 ms, the pose at most 1 mm off
//! the stream's (`tests/hold_and_rejoin.rs`); in a 10 Hz motion (39 m/s²,
//! more than the stop ramp's 20 m/s²) in 42–232 ms, up to 40 mm off it.
//! Whatever the hold or the blend commands still passes the IK with every
//! limit (stage 4): a pose it rejects is never sent, and the run stops.
//!
//! # Feed-forward
//! The motion the feed-forward is computed for is the commanded one, with
//! its own exact derivatives: while the safety filter passes the stream
//! unchanged, the setpoint's analytic rates and accelerations (the script
//! sampler fills `Setpoint::vel` and `acc`), plus the rejoin offset's own;
//! when the filter limits an axis, its output state (rates, accelerations and
//! jerks bounded by `limits.velocity`, `limits.acceleration` and
//! `limits.jerk`, so a step or a seam never commands a spike); the
//! hold and stop ramps, the approach and the park moves the tick makes up
//! itself give their own exact state. No differencing of the pose stream.
//!
//! The pose commanded at tick `k` is the PD's reference over the next
//! period, and the platform reaches it at the end of that period (the state
//! read at tick `k + 1`, which the run's errors compare with the target of
//! tick `k`). The drivers hold `i_ff` over that whole period, so it is the
//! torque of the period's middle: the commanded rates taken back half a
//! period, `v − a·T/2` (the configuration is the commanded pose's; the
//! half-period difference in pose changes the torques by far less).
//!
//! Each joint's `i_ff` is clamped to `±control.feedforward_share · i_max`,
//! keeping the rest of the current for the feedback (`TickFlags::FF_BOUNDED` marks
//! such a tick); a singular Jacobian (which the IK refuses before) gives no
//! feed-forward at all. `gravity` and `full` give the same current at rest.
//!
//! When the description has a `[sim]` table (joint friction and armature,
//! e.g. written by `mpscript identify`), `full` adds each joint's
//! `b q̇ + c · tanh(q̇ / ε) + I_a q̈` of the commanded motion
//! ([`Dynamics::joint_terms`]; the smooth sign with [`FF_COULOMB_EPS`]
//! fades the Coulomb term to 0 at rest and through reversals).
//!
//! # Real-time
//! Nothing reachable from [`Controller::tick`] allocates, locks, formats or
//! blocks; a test with a counting global allocator runs 10 000 ticks and
//! asserts zero allocations (`tests/no_alloc.rs` of this crate).

mod config;
mod controller;
mod feedforward;
mod stage;
mod state;
mod stop;
mod take;

pub use crate::robot::ControlMode;
pub use config::{ControlConfig, HoldError};
pub use controller::Controller;
pub use feedforward::{feedforward, FF_COULOMB_EPS};
pub use stage::{Counters, Stage, StageTimes};
pub use stop::{signal_name, StopReason};

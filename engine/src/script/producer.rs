//! The producer side of the pose stream: sampling played motions at the
//! control rate into [`Setpoint`]s and handing them to a [`SetpointSink`].
//!
//! The sampler runs on the script thread, never on the real-time one: a
//! played motion is resolved against the state the previous one ended in
//! (binding relative starts, inserting a minimum-jerk transition where they do
//! not meet), then sampled at `k · dt` and pushed one setpoint at a time. A
//! sink that blocks when its ring is full (backpressure, [`crate::runner::RingSink`]) makes
//! the script run ahead of the platform by exactly the ring's depth, so
//! open-ended programs (`loop { play(...) }`) stream.
//!
//! Three sinks share this code: [`VecSink`] (tests, `check`), [`crate::runner::RingSink`]
//! (the real-time engine's ring) and any sink of the caller's.

use crate::motion::{transition, Coords, JoinConfig, Kin, Motion, MotionError};
use crate::stream::{Setpoint, SP_END, SP_SEGMENT_START, SP_STEP};
use std::any::Any;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Why a sink refused a setpoint.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Stop {
    /// A stop was requested (stop flag, Ctrl-C, the consumer went away).
    #[error("stopped by request")]
    Requested,
    /// The sink refused the setpoint (e.g. a limit violation found by `check`).
    #[error("{0}")]
    Refused(String),
}

/// Where sampled setpoints go.
pub trait SetpointSink: Send {
    /// Take one setpoint; may block (backpressure). `Err` ends the program.
    fn push(&mut self, sp: Setpoint) -> Result<(), Stop>;
}

/// A sink that can be given back to its owner as its own type.
pub(crate) trait AnySink: SetpointSink {
    fn into_any(self: Box<Self>) -> Box<dyn Any>;
}

impl<T: SetpointSink + 'static> AnySink for T {
    fn into_any(self: Box<Self>) -> Box<dyn Any> {
        self
    }
}

/// Collects every setpoint (tests, `check --dump`).
#[derive(Debug, Default)]
pub struct VecSink {
    /// Setpoints in order.
    pub setpoints: Vec<Setpoint>,
}

impl SetpointSink for VecSink {
    fn push(&mut self, sp: Setpoint) -> Result<(), Stop> {
        self.setpoints.push(sp);
        Ok(())
    }
}

/// Counts setpoints and keeps the last one (benchmarks, open-ended runs).
#[derive(Debug, Default)]
pub struct CountSink {
    /// Setpoints seen.
    pub count: u64,
    /// The last one.
    pub last: Setpoint,
}

impl SetpointSink for CountSink {
    fn push(&mut self, sp: Setpoint) -> Result<(), Stop> {
        self.count += 1;
        self.last = sp;
        Ok(())
    }
}

pub use crate::names::{NameTable, SharedTable};

/// How the producer samples.
#[derive(Clone, Debug)]
pub struct ProducerConfig {
    /// Sample rate (Hz); the control rate, 1000.
    pub rate_hz: f64,
    /// Limits of the transitions inserted between motions.
    pub join: JoinConfig,
}

impl Default for ProducerConfig {
    fn default() -> Self {
        ProducerConfig {
            rate_hz: 1000.0,
            join: JoinConfig::default(),
        }
    }
}

/// Why playing a motion failed.
#[derive(Debug, Clone, thiserror::Error)]
pub enum PlayError {
    /// The motion could not be evaluated.
    #[error(transparent)]
    Motion(#[from] MotionError),
    /// The sink refused.
    #[error(transparent)]
    Stop(#[from] Stop),
}

/// Samples motions into a sink, keeping time and the state the last one ended in.
pub struct Producer {
    pub(crate) sink: Box<dyn AnySink>,
    cfg: ProducerConfig,
    dt: f64,
    k: u64,
    last: Kin,
    stop: Arc<AtomicBool>,
    speed: f64,
}

impl Producer {
    pub(crate) fn new(sink: Box<dyn AnySink>, cfg: ProducerConfig, stop: Arc<AtomicBool>) -> Self {
        let dt = 1.0 / cfg.rate_hz;
        let mut cfg = cfg;
        cfg.join.dt = dt;
        Producer {
            sink,
            cfg,
            dt,
            k: 0,
            last: Kin::default(),
            stop,
            speed: 1.0,
        }
    }

    /// Program time of the next setpoint (s).
    pub fn time(&self) -> f64 {
        self.k as f64 * self.dt
    }

    /// Setpoints produced so far.
    pub fn count(&self) -> u64 {
        self.k
    }

    /// The state the last motion ended in.
    pub fn last(&self) -> Kin {
        self.last
    }

    /// Continue from `state` (e.g. the platform's present pose in a REPL).
    pub fn set_last(&mut self, state: Kin) {
        self.last = state;
    }

    /// Play every following motion `k` times as fast (`k` > 0; 1 = as written).
    pub fn set_speed(&mut self, k: f64) {
        if k.is_finite() && k > 0.0 {
            self.speed = k;
        }
    }

    /// The speed factor of following motions (1 = as written).
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// The join settings (transition speed and acceleration per axis).
    pub fn join(&self) -> &JoinConfig {
        &self.cfg.join
    }

    /// A minimum-jerk move from the last state, moving or not, to rest at
    /// `target` (m, rad) over `duration` s (rounded to whole samples): the
    /// quintic matches the last state's velocity and acceleration, so a move
    /// that replaces a running motion blends out of it. Not scaled by the
    /// speed factor (the caller chose the duration).
    pub fn move_from_here(
        &mut self,
        target: Coords,
        duration: f64,
        origin: u32,
    ) -> Result<(), PlayError> {
        let d = (duration / self.dt).round().max(1.0) * self.dt;
        let from = Kin {
            label: 0,
            step: false,
            ..self.last
        };
        let m = Motion::Quintic {
            from: Box::new(from),
            to: Box::new(Kin::rest(target)),
            duration: d,
        };
        self.sample(&m, origin)
    }

    /// Play a motion: resolve it against the last state, join smoothly,
    /// sample and push. Blocks while the sink does.
    pub fn play(&mut self, m: &Motion, origin: u32) -> Result<(), PlayError> {
        let scaled;
        let m = if self.speed != 1.0 {
            scaled = Motion::Speed(Arc::new(m.clone()), self.speed);
            &scaled
        } else {
            m
        };
        let r = m.resolve(&self.last, &self.cfg.join)?;
        if !r.starts_with_step() {
            if let Some(tr) = transition(&self.last, &r.eval(0.0)?, &self.cfg.join) {
                self.sample(&tr, origin)?;
            }
        }
        self.sample(&r, origin)
    }

    fn sample(&mut self, m: &Motion, origin: u32) -> Result<(), PlayError> {
        let n = (m.duration() / self.dt).round().max(0.0) as u64;
        for j in 0..n {
            if self.stop.load(Ordering::Relaxed) {
                return Err(Stop::Requested.into());
            }
            let kin = m.eval(j as f64 * self.dt)?;
            let mut flags = if j == 0 { SP_SEGMENT_START } else { 0 };
            if kin.step {
                flags |= SP_STEP;
            }
            self.sink.push(Setpoint {
                t: self.time(),
                pose: kin.p,
                vel: kin.v,
                acc: kin.a,
                label: kin.label,
                origin,
                flags,
            })?;
            self.k += 1;
        }
        let end = m.end()?;
        self.last = Kin { label: 0, ..end };
        if n > 0 {
            // Remember the label for the end sample.
            self.last.label = end.label;
        }
        Ok(())
    }

    /// The last setpoint of a program: the end state, flagged `SP_END`.
    pub fn finish(&mut self, origin: u32) -> Result<(), Stop> {
        let sp = Setpoint {
            t: self.time(),
            pose: self.last.p,
            vel: self.last.v,
            acc: self.last.a,
            label: self.last.label,
            origin,
            flags: SP_END,
        };
        self.sink.push(sp)?;
        self.k += 1;
        Ok(())
    }
}

/// The first place where a setpoint stream is not continuous in position or
/// velocity (outside samples flagged `SP_STEP`): each step must agree with
/// the trapezoid of the reported derivatives within `tol_pos` (m or rad) and
/// `tol_vel` (m/s or rad/s). Returns the index and a description.
pub fn discontinuity(
    sps: &[Setpoint],
    dt: f64,
    tol_pos: f64,
    tol_vel: f64,
) -> Option<(usize, String)> {
    for i in 1..sps.len() {
        let (a, b) = (&sps[i - 1], &sps[i]);
        if b.flags & SP_STEP != 0 {
            continue;
        }
        for j in 0..6 {
            let dp = b.pose[j] - a.pose[j] - 0.5 * (a.vel[j] + b.vel[j]) * dt;
            let dv = b.vel[j] - a.vel[j] - 0.5 * (a.acc[j] + b.acc[j]) * dt;
            if dp.abs() > tol_pos || dv.abs() > tol_vel {
                return Some((
                    i,
                    format!(
                        "axis {j} at t = {:.3} s: position off by {dp:.3e}, velocity off by {dv:.3e}",
                        b.t
                    ),
                ));
            }
        }
    }
    None
}

/// The run's ring sink over a new ring, the ring's consumer and the run's
/// signals (for tests).
#[cfg(test)]
pub(crate) fn pose_stream_sink_for_tests(
    depth: usize,
) -> (
    crate::runner::RingSink,
    crate::stream::SetpointConsumer,
    Arc<crate::control::Signals>,
) {
    let (p, c) = crate::stream::pose_stream(depth);
    let signals = Arc::new(crate::control::Signals::default());
    (
        crate::runner::RingSink::new(p, signals.clone(), false),
        c,
        signals,
    )
}

/// The run's ring sink (with its stop signals) takes setpoints from programs.
impl SetpointSink for crate::runner::RingSink {
    fn push(&mut self, sp: Setpoint) -> Result<(), Stop> {
        crate::runner::RingSink::push(self, sp).map_err(|_| Stop::Requested)
    }
}

//! Resolution: binding the relative starts (`hold`, `move_to`, `waypoints`)
//! to the state a motion starts from, and joining a sequence's parts that do
//! not meet with a minimum-jerk (quintic) transition.

use super::profile::scale6;
use super::{Coords, Kin, Motion, MotionError, Quintic, State, MAX_RESOLVED_PARTS};
use std::sync::Arc;

/// How `resolve` joins parts that do not meet: limits of the inserted
/// minimum-jerk transition.
#[derive(Clone, Debug, PartialEq)]
pub struct JoinConfig {
    /// Peak coordinate speed of a transition (m/s ×3, rad/s ×3).
    pub speed: Coords,
    /// Peak coordinate acceleration of a transition (m/s² ×3, rad/s² ×3).
    pub accel: Coords,
    /// Shortest transition (s).
    pub min_duration: f64,
    /// Position mismatch below which parts count as joined (m or rad).
    pub tol_pos: f64,
    /// Velocity mismatch below which parts count as joined (m/s or rad/s).
    pub tol_vel: f64,
    /// Acceleration mismatch below which parts count as joined.
    pub tol_acc: f64,
    /// Sample period the transition duration is rounded up to (s).
    pub dt: f64,
}

impl Default for JoinConfig {
    fn default() -> Self {
        JoinConfig {
            speed: [0.1, 0.1, 0.1, 1.0, 1.0, 1.0],
            accel: [1.0, 1.0, 1.0, 10.0, 10.0, 10.0],
            min_duration: 0.1,
            tol_pos: 1e-9,
            tol_vel: 1e-6,
            tol_acc: 1e-3,
            dt: 1e-3,
        }
    }
}

impl Motion {
    /// Bind relative starts (`hold`, `move_to`, `waypoints`) to `start`, and
    /// insert smooth transitions between parts of sequences that do not meet.
    ///
    /// Refused with [`MotionError::TooLarge`] when the resolved motion would
    /// have more than [`MAX_RESOLVED_PARTS`] parts.
    pub fn resolve(&self, start: &Kin, cfg: &JoinConfig) -> Result<Motion, MotionError> {
        let mut budget = MAX_RESOLVED_PARTS;
        self.resolve_in(start, cfg, &mut budget)
    }

    fn resolve_in(
        &self,
        start: &Kin,
        cfg: &JoinConfig,
        budget: &mut usize,
    ) -> Result<Motion, MotionError> {
        let rest = Kin::default();
        *budget = budget.checked_sub(1).ok_or(MotionError::TooLarge {
            limit: MAX_RESOLVED_PARTS,
        })?;
        Ok(match self {
            Motion::Prim(p) => p.bind(start.p).unwrap_or_else(|| self.clone()),
            Motion::Seq(parts) => Motion::Seq(Arc::new(resolve_seq(
                parts.iter().cloned(),
                start,
                cfg,
                budget,
            )?)),
            Motion::Chain(l) => Motion::Seq(Arc::new(resolve_seq(
                l.parts().into_iter(),
                start,
                cfg,
                budget,
            )?)),
            Motion::Repeat(m, n) => Motion::Seq(Arc::new(resolve_seq(
                (0..*n).map(|_| (**m).clone()),
                start,
                cfg,
                budget,
            )?)),
            Motion::Sum(a, b) => Motion::Sum(
                Arc::new(a.resolve_in(start, cfg, budget)?),
                Arc::new(b.resolve_in(&rest, cfg, budget)?),
            ),
            Motion::Scale(m, k) => {
                let s = if *k != 0.0 {
                    Kin {
                        state: State {
                            p: scale6(&start.p, 1.0 / k),
                            v: scale6(&start.v, 1.0 / k),
                            a: scale6(&start.a, 1.0 / k),
                        },
                        ..*start
                    }
                } else {
                    rest
                };
                Motion::Scale(Arc::new(m.resolve_in(&s, cfg, budget)?), *k)
            }
            Motion::Speed(m, k) => {
                let s = Kin {
                    state: State {
                        v: scale6(&start.v, 1.0 / k),
                        a: scale6(&start.a, 1.0 / (k * k)),
                        ..start.state
                    },
                    ..*start
                };
                Motion::Speed(Arc::new(m.resolve_in(&s, cfg, budget)?), *k)
            }
            Motion::Reverse(m) => {
                Motion::Reverse(Arc::new(m.resolve_in(&Kin::rest(start.p), cfg, budget)?))
            }
            Motion::Blend(a, b, s) => {
                let a = a.resolve_in(start, cfg, budget)?;
                let b = b.resolve_in(&a.end()?, cfg, budget)?;
                Motion::Blend(Arc::new(a), Arc::new(b), *s)
            }
            Motion::About(m, c) => Motion::About(Arc::new(m.resolve_in(start, cfg, budget)?), *c),
            Motion::Label(m, id, n) => {
                Motion::Label(Arc::new(m.resolve_in(start, cfg, budget)?), *id, n.clone())
            }
            Motion::Relative(m) => {
                // The inner motion starts at offset zero, moving as the
                // platform moves; the start pose is added for good.
                let from_here = Kin {
                    state: State {
                        p: [0.0; 6],
                        ..start.state
                    },
                    ..*start
                };
                Motion::Sum(
                    Arc::new(m.resolve_in(&from_here, cfg, budget)?),
                    Arc::new(Motion::offset(start.p)),
                )
            }
        })
    }
}

/// Do two states meet (position, velocity, acceleration within tolerance)?
pub fn states_meet(a: &Kin, b: &Kin, cfg: &JoinConfig) -> bool {
    (0..6).all(|i| {
        (a.p[i] - b.p[i]).abs() <= cfg.tol_pos
            && (a.v[i] - b.v[i]).abs() <= cfg.tol_vel
            && (a.a[i] - b.a[i]).abs() <= cfg.tol_acc
    })
}

/// The minimum-jerk transition from `from` to `to`, or `None` when they meet.
/// Its duration respects `cfg.speed` and `cfg.accel` for the distance to cover
/// and the velocity to change, rounded up to whole samples.
pub fn transition(from: &Kin, to: &Kin, cfg: &JoinConfig) -> Option<Motion> {
    if states_meet(from, to, cfg) {
        return None;
    }
    let mut d = cfg.min_duration;
    for i in 0..6 {
        let dp = (to.p[i] - from.p[i]).abs();
        let dv = (to.v[i] - from.v[i]).abs();
        d = d
            .max(1.875 * dp / cfg.speed[i])
            .max((5.7735 * dp / cfg.accel[i]).sqrt())
            .max(2.0 * dv / cfg.accel[i]);
    }
    let d = (d / cfg.dt - 1e-9).ceil() * cfg.dt;
    Some(Motion::prim(Quintic {
        from: from.state,
        to: to.state,
        duration: d,
    }))
}

fn resolve_seq(
    parts: impl Iterator<Item = Motion>,
    start: &Kin,
    cfg: &JoinConfig,
    budget: &mut usize,
) -> Result<Vec<Motion>, MotionError> {
    let mut out = Vec::new();
    let mut cur = *start;
    let mut first = true;
    for m in parts {
        let r = m.resolve_in(&cur, cfg, budget)?;
        if !first && !r.starts_with_step() {
            if let Some(tr) = transition(&cur, &r.eval(0.0)?, cfg) {
                *budget = budget.checked_sub(1).ok_or(MotionError::TooLarge {
                    limit: MAX_RESOLVED_PARTS,
                })?;
                out.push(tr);
            }
        }
        first = false;
        cur = r.end()?;
        out.push(r);
    }
    Ok(out)
}

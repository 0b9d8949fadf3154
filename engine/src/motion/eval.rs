//! Evaluation: a motion's pose, rates and accelerations at a time, the
//! combinators' rules (sequence, sum, scale, repeat, speed, reverse, blend,
//! about, label) over their parts' evaluations, and what else is asked of a
//! motion at a time (the table row it plays, a stretch at rest, a leading
//! `step`). The primitives evaluate themselves (`primitive/`).

use super::profile::{add6, min_jerk, pivot_offset, scale6};
use super::{track, Coords, Kin, Motion, MotionError, State};
use nalgebra::Vector3;

impl Motion {
    /// Pose only, at motion time `t` (clamped to `[0, duration]`).
    pub fn pose(&self, t: f64) -> Result<Coords, MotionError> {
        Ok(self.eval(t)?.p)
    }

    /// Pose, velocity and acceleration at motion time `t`, clamped to
    /// `[0, duration]` (before the start a motion is at its start, after its
    /// end at its end, at rest only if it ends at rest).
    pub fn eval(&self, t: f64) -> Result<Kin, MotionError> {
        let d = self.duration();
        let t = if t < 0.0 {
            0.0
        } else if t > d {
            d
        } else {
            t
        };
        let k = self.eval_in(t)?;
        k.check_finite(t)?;
        Ok(k)
    }

    /// The state at the end.
    pub fn end(&self) -> Result<Kin, MotionError> {
        let mut k = self.eval(self.duration())?;
        k.step = false;
        Ok(k)
    }

    pub(super) fn eval_in(&self, t: f64) -> Result<Kin, MotionError> {
        Ok(match self {
            Motion::Seq(parts) => match part_at(parts, t) {
                Some((m, start, d)) => return m.eval_in((t - start).clamp(0.0, d)),
                None => Kin::default(),
            },
            Motion::Chain(last) => {
                let (part, start, d) = last.part_at(t);
                part.eval_in((t - start).clamp(0.0, d))?
            }
            Motion::Sum(a, b) => {
                let ka = a.eval_in(t.min(a.duration()))?;
                let kb = b.eval_in(t.min(b.duration()))?;
                let ka = if t > a.duration() {
                    at_rest_end(ka)
                } else {
                    ka
                };
                let kb = if t > b.duration() {
                    at_rest_end(kb)
                } else {
                    kb
                };
                Kin {
                    state: State {
                        p: add6(&ka.p, &kb.p),
                        v: add6(&ka.v, &kb.v),
                        a: add6(&ka.a, &kb.a),
                    },
                    label: if ka.label != 0 { ka.label } else { kb.label },
                    step: ka.step || kb.step,
                }
            }
            Motion::Scale(m, s) => {
                let k = m.eval_in(t)?;
                Kin {
                    state: State {
                        p: scale6(&k.p, *s),
                        v: scale6(&k.v, *s),
                        a: scale6(&k.a, *s),
                    },
                    ..k
                }
            }
            Motion::Repeat(m, _) => {
                let d = m.duration();
                let local = if d > 0.0 {
                    t - (t / d).floor() * d
                } else {
                    0.0
                };
                // The very end of the last repetition is its end, not its start.
                let local = if t >= self.duration() { d } else { local };
                m.eval_in(local)?
            }
            Motion::Speed(m, s) => {
                let k = m.eval_in((t * s).min(m.duration()))?;
                Kin {
                    state: State {
                        v: scale6(&k.v, *s),
                        a: scale6(&k.a, s * s),
                        ..k.state
                    },
                    ..k
                }
            }
            Motion::Reverse(m) => {
                let k = m.eval_in((m.duration() - t).max(0.0))?;
                Kin {
                    state: State {
                        v: scale6(&k.v, -1.0),
                        ..k.state
                    },
                    step: false,
                    ..k
                }
            }
            Motion::Blend(a, b, s) => {
                let da = a.duration();
                let t0 = da - s;
                if t < t0 {
                    a.eval_in(t)?
                } else if t >= da {
                    b.eval_in((t - t0).min(b.duration()))?
                } else {
                    let ka = a.eval_in(t)?;
                    let kb = b.eval_in((t - t0).min(b.duration()))?;
                    let (w, dw, ddw) = min_jerk((t - t0) / s);
                    let (dw, ddw) = (dw / s, ddw / (s * s));
                    let mut k = Kin {
                        label: if w < 0.5 { ka.label } else { kb.label },
                        ..Kin::default()
                    };
                    for i in 0..6 {
                        let dp = kb.p[i] - ka.p[i];
                        k.p[i] = ka.p[i] + w * dp;
                        k.v[i] = (1.0 - w) * ka.v[i] + w * kb.v[i] + dw * dp;
                        k.a[i] = (1.0 - w) * ka.a[i]
                            + w * kb.a[i]
                            + 2.0 * dw * (kb.v[i] - ka.v[i])
                            + ddw * dp;
                    }
                    k
                }
            }
            Motion::About(m, c) => {
                let k = m.eval_in(t)?;
                let c = Vector3::from(*c);
                let [p, v, a] = pivot_offset(
                    &c,
                    [k.p[3], k.p[4], k.p[5]],
                    [k.v[3], k.v[4], k.v[5]],
                    [k.a[3], k.a[4], k.a[5]],
                );
                let mut out = k;
                for i in 0..3 {
                    out.p[i] += p[i];
                    out.v[i] += v[i];
                    out.a[i] += a[i];
                }
                out
            }
            Motion::Label(m, id, _) => {
                let k = m.eval_in(t)?;
                Kin {
                    label: if k.label != 0 { k.label } else { *id },
                    ..k
                }
            }
            Motion::Relative(m) => m.eval_in(t)?,
            Motion::Prim(p) => p.eval(t)?,
        })
    }

    /// The row of a [`trajectory`](Motion::Track) table this motion plays
    /// at motion time `t`, when a table is what plays there (inside sums,
    /// labels, relatives, repeats and the like): what a refusal of the pose
    /// at `t` names beside the script's line. `None` where no table plays.
    pub fn table_row_at(&self, t: f64) -> Option<track::TableRow> {
        match self {
            Motion::Prim(p) => p.table_row_at(t),
            Motion::Seq(parts) => {
                let (m, start, d) = part_at(parts, t)?;
                m.table_row_at((t - start).clamp(0.0, d))
            }
            Motion::Chain(last) => {
                let (part, start, d) = last.part_at(t);
                part.table_row_at((t - start).clamp(0.0, d))
            }
            Motion::Sum(a, b) => a
                .table_row_at(t.min(a.duration()))
                .or_else(|| b.table_row_at(t.min(b.duration()))),
            Motion::Scale(m, _)
            | Motion::About(m, _)
            | Motion::Label(m, _, _)
            | Motion::Relative(m) => m.table_row_at(t),
            Motion::Repeat(m, _) => {
                let d = m.duration();
                let local = if d > 0.0 {
                    t - (t / d).floor() * d
                } else {
                    0.0
                };
                let local = if t >= self.duration() { d } else { local };
                m.table_row_at(local)
            }
            Motion::Speed(m, s) => m.table_row_at((t * s).min(m.duration())),
            Motion::Reverse(m) => m.table_row_at((m.duration() - t).max(0.0)),
            Motion::Blend(a, b, s) => {
                let t0 = a.duration() - s;
                if t < t0 + 0.5 * s {
                    a.table_row_at(t)
                } else {
                    b.table_row_at((t - t0).min(b.duration()))
                }
            }
        }
    }

    /// When the motion is at rest at one pose (zero velocity and
    /// acceleration, the same label, no step) from motion time `t` on: the
    /// time that stretch ends, or `None` when it is not at rest at `t` (or
    /// cannot tell). Evaluating at any time in `[t, end)` gives
    /// `eval(t)` again. For a resolved motion.
    pub fn rest_until(&self, t: f64) -> Option<f64> {
        match self {
            Motion::Prim(p) => p.rest_until(t),
            Motion::Label(m, ..) | Motion::Scale(m, _) | Motion::Relative(m) => m.rest_until(t),
            Motion::Speed(m, k) => m.rest_until(t * k).map(|e| e / k),
            Motion::Seq(parts) => {
                let (m, start, d) = part_at(parts, t)?;
                let end = m.rest_until(t - start)?;
                Some(start + end.min(d))
            }
            _ => None,
        }
    }

    /// Does the motion begin with a `step` (an intended jump)?
    pub fn starts_with_step(&self) -> bool {
        match self {
            Motion::Prim(p) => p.starts_with_step(),
            Motion::Seq(p) => p.first().is_some_and(|m| m.starts_with_step()),
            Motion::Chain(l) => l.iter().last().is_some_and(|f| f.part.starts_with_step()),
            Motion::Scale(m, _)
            | Motion::Repeat(m, _)
            | Motion::Speed(m, _)
            | Motion::About(m, _)
            | Motion::Label(m, ..)
            | Motion::Relative(m)
            | Motion::Blend(m, ..) => m.starts_with_step(),
            Motion::Sum(a, b) => a.starts_with_step() || b.starts_with_step(),
            _ => false,
        }
    }
}

/// After its end a part of a sum holds its end pose.
fn at_rest_end(k: Kin) -> Kin {
    Kin {
        state: State::rest(k.p),
        step: false,
        ..k
    }
}

/// The part of a sequence that holds time `t` (the last one past the end),
/// with its start and duration; `None` for an empty sequence.
fn part_at(parts: &[Motion], t: f64) -> Option<(&Motion, f64, f64)> {
    let mut start = 0.0;
    let last = parts.len().checked_sub(1)?;
    for (i, m) in parts.iter().enumerate() {
        let d = m.duration();
        if t < start + d || i == last {
            return Some((m, start, d));
        }
        start += d;
    }
    None
}

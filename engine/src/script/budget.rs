//! The motor-current budget of the dry run: every sampled setpoint through
//! the controller's own feed-forward law ([`crate::control::feedforward`]),
//! the current each joint needs compared with what the drivers can give.
//!
//! The current a motion *needs* is the feed-forward of the `full` law (the
//! closed chain's inverse dynamics of the commanded pose, rates and
//! accelerations, with the payload), whatever the controller's mode: with
//! `pd` or `gravity` the feedback has to make up the rest, so the motors
//! carry it all the same. A joint needing more than
//! `(1 − limits.current_margin) · i_max` is refused. With `gravity` or
//! `full`, the samples at which the mode's feed-forward would exceed the
//! controller's `feedforward_share · i_max` bound (and be clamped,
//! `TickFlags::FF_BOUNDED` in a run's log) are counted.
//!
//! [`Budget::sample`] takes the IK joints and Jacobian the checker has
//! already solved for, so a sample costs one inverse dynamics.

use crate::control::{feedforward, ControlConfig, ControlMode};
use crate::dynamics::{Dynamics, Torques};
use crate::pose::State;
use crate::robot::{Joints, RobotModel, NJ};
use nalgebra::SMatrix;

/// What the budget compares the currents with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BudgetConfig {
    /// The controller's mode (`--control`).
    pub mode: ControlMode,
    /// Control period (s), 0.001.
    pub period: f64,
    /// Current limit of the drivers (A), from the gain set.
    pub i_max: f64,
    /// Share of `i_max` the feed-forward may take (`control.feedforward_share`).
    pub feedforward_share: f64,
    /// Share of `i_max` kept free (`limits.current_margin`).
    pub margin: f64,
}

impl BudgetConfig {
    /// The budget of a controller set up as `cfg` on `model`.
    pub fn new(model: &RobotModel, cfg: &ControlConfig) -> Self {
        BudgetConfig {
            mode: cfg.mode,
            period: cfg.period,
            i_max: cfg.i_max,
            feedforward_share: cfg.feedforward_share,
            margin: model.limits.current_margin,
        }
    }

    /// The controller's defaults for `model` (its description's gains and mode).
    pub fn from_model(model: &RobotModel) -> Self {
        BudgetConfig::new(model, &ControlConfig::from_model(model))
    }

    /// The most current a motion may need per joint (A).
    pub fn available(&self) -> f64 {
        (1.0 - self.margin) * self.i_max
    }
}

/// Where a peak was met.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PeakAt {
    /// The value (A, N).
    pub value: f64,
    /// Program time (s).
    pub t: f64,
    /// Label id of the setpoint (segment).
    pub label: u16,
    /// Origin id of the setpoint (script location).
    pub origin: u32,
}

impl PeakAt {
    fn update(&mut self, value: f64, t: f64, label: u16, origin: u32) {
        if value > self.value {
            *self = PeakAt {
                value,
                t,
                label,
                origin,
            };
        }
    }
}

/// What the budget found over the run.
#[derive(Clone, Debug, PartialEq)]
pub struct BudgetReport {
    /// What it was checked against.
    pub config: BudgetConfig,
    /// Per joint (robot order): the peak |current| needed (A) and where.
    pub peak: [PeakAt; NJ],
    /// Per joint: Σ current² · samples (A²), for the RMS.
    pub sum_sq: Joints,
    /// Samples counted.
    pub samples: u64,
    /// Largest ball-joint force (N) and where; `ball_leg` is its leg (robot order).
    pub ball_force: PeakAt,
    pub ball_leg: usize,
    /// Samples at which the mode's feed-forward exceeds its bound.
    pub ff_bounded: u64,
}

impl BudgetReport {
    fn new(config: BudgetConfig) -> Self {
        BudgetReport {
            config,
            peak: [PeakAt::default(); NJ],
            sum_sq: [0.0; NJ],
            samples: 0,
            ball_force: PeakAt::default(),
            ball_leg: 0,
            ff_bounded: 0,
        }
    }

    /// RMS current per joint (A).
    pub fn rms(&self) -> Joints {
        let n = self.samples.max(1) as f64;
        self.sum_sq.map(|s| (s / n).sqrt())
    }

    /// The joint with the largest peak, and that peak.
    pub fn worst(&self) -> (usize, PeakAt) {
        let mut w = (0, self.peak[0]);
        for (j, p) in self.peak.iter().enumerate() {
            if p.value > w.1.value {
                w = (j, *p);
            }
        }
        w
    }

    /// The least margin to the current limit over the run (A): `i_max`
    /// less the largest peak.
    pub fn headroom(&self) -> f64 {
        self.config.i_max - self.worst().1.value
    }
}

/// A joint that needs more current than the budget allows at a sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OverBudget {
    /// Joint (robot order).
    pub joint: usize,
    /// Current it needs (A).
    pub need: f64,
    /// Current available (A).
    pub available: f64,
}

/// The budget over a dry run: the dynamics of the run's payload, the
/// controller's law and the report so far.
#[derive(Clone)]
pub struct Budget {
    dynamics: Dynamics,
    /// What was found so far.
    pub report: BudgetReport,
}

impl Budget {
    /// The budget of `model` (with its payload) under `config`.
    pub fn new(model: &RobotModel, config: BudgetConfig) -> Self {
        Budget {
            dynamics: Dynamics::new(model),
            report: BudgetReport::new(config),
        }
    }

    /// `n` more samples needing `current` (a held stretch: same pose, at rest).
    pub fn repeat(&mut self, current: &Joints, n: u64) {
        let r = &mut self.report;
        let bound = r.config.feedforward_share * r.config.i_max;
        if r.config.mode != ControlMode::Pd && current.iter().any(|i| i.abs() > bound) {
            r.ff_bounded += n;
        }
        r.samples += n;
        for (s, i) in r.sum_sq.iter_mut().zip(current) {
            *s += i * i * n as f64;
        }
    }

    /// The torques the motion `m` needs at joints `q`, Jacobian `jq`, by
    /// the controller's `full` law (`None` if singular).
    pub fn needed(&self, m: &State, q: &Joints, jq: &SMatrix<f64, 12, 6>) -> Option<Torques> {
        let c = &self.report.config;
        feedforward(&self.dynamics, ControlMode::Full, c.period, m, q, jq)
            .filter(|t| t.current.iter().all(|i| i.is_finite()))
    }

    /// Count `n` samples of motion `m` at `t` (label, origin): the currents
    /// it needs, returned, or the first joint over budget.
    #[allow(clippy::too_many_arguments)]
    pub fn sample(
        &mut self,
        m: &State,
        q: &Joints,
        jq: &SMatrix<f64, 12, 6>,
        t: f64,
        label: u16,
        origin: u32,
        n: u64,
    ) -> Result<Joints, OverBudget> {
        let c = self.report.config;
        // A singular Jacobian (which the IK and the pose limits refuse
        // first) gives no feed-forward in the controller either.
        let Some(need) = self.needed(m, q, jq) else {
            return Ok([0.0; NJ]);
        };
        let bound = c.feedforward_share * c.i_max;
        let sent = match c.mode {
            ControlMode::Pd => None,
            ControlMode::Full => Some(need.current),
            ControlMode::Gravity => {
                feedforward(&self.dynamics, c.mode, c.period, m, q, jq).map(|t| t.current)
            }
        };
        let r = &mut self.report;
        if sent.is_some_and(|s| s.iter().any(|i| i.abs() > bound)) {
            r.ff_bounded += n;
        }
        r.samples += n;
        for (j, i) in need.current.iter().enumerate() {
            r.sum_sq[j] += i * i * n as f64;
            r.peak[j].update(i.abs(), t, label, origin);
        }
        for (leg, f) in need.ball_force.iter().enumerate() {
            let before = r.ball_force.value;
            r.ball_force.update(f.norm(), t, label, origin);
            if r.ball_force.value > before {
                r.ball_leg = leg;
            }
        }
        let available = c.available();
        if let Some((joint, i)) = need
            .current
            .iter()
            .enumerate()
            .find(|(_, i)| i.abs() > available)
        {
            return Err(OverBudget {
                joint,
                need: i.abs(),
                available,
            });
        }
        Ok(need.current)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{inverse, jacobian};
    use crate::pose::Pose;

    /// The currents of a pure z heave `z = A sin ωt` at its crest (largest
    /// acceleration, downwards), with `payload` kg.
    fn crest(payload: f64, amp: f64, freq: f64) -> Result<Joints, OverBudget> {
        let model = RobotModel::default_model().with_payload(payload);
        let mut b = Budget::new(&model, BudgetConfig::from_model(&model));
        let w = std::f64::consts::TAU * freq;
        let mut m = State::default();
        // Trough: the platform at −A accelerating upwards at A ω².
        m.p[2] = -amp;
        m.a[2] = amp * w * w;
        let pose = Pose::from_relative(&model.home, m.p);
        let q = inverse(&model, &pose).unwrap();
        let jq = jacobian(&model, &pose, &q);
        b.sample(&m, &q, &jq, 0.0, 0, 0, 1)
    }

    #[test]
    fn at_rest_the_budget_is_the_gravity_current() {
        let model = RobotModel::default_model().with_payload(1.2);
        let mut b = Budget::new(&model, BudgetConfig::from_model(&model));
        let pose = model.home;
        let q = inverse(&model, &pose).unwrap();
        let jq = jacobian(&model, &pose, &q);
        let i = b.sample(&State::default(), &q, &jq, 0.0, 0, 0, 10).unwrap();
        let g = Dynamics::new(&model).gravity(&[0.0; 6]).unwrap();
        for j in 0..NJ {
            assert!((i[j] - g.current[j]).abs() < 1e-9);
        }
        let rms = b.report.rms();
        for j in 0..NJ {
            assert!((rms[j] - g.current[j].abs()).abs() < 1e-9);
        }
        assert_eq!(b.report.samples, 10);
        assert!(b.report.headroom() < model.actuator.current_limit);
    }

    #[test]
    fn more_payload_needs_more_current() {
        let light = crest(0.3, 0.01, 10.0).unwrap();
        let heavy = crest(1.2, 0.01, 10.0).unwrap();
        let peak = |i: &Joints| i.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(peak(&heavy) > peak(&light));
    }

    /// The ±20 mm heave at 10 Hz: the payload at which it stops fitting the
    /// budget, found by bisection; both sides are checked.
    #[test]
    fn the_ten_hertz_heave_has_a_payload_boundary() {
        let fits = |kg: f64| crest(kg, 0.02, 10.0).is_ok();
        assert!(!fits(1.2), "1.2 kg at 10 Hz ±20 mm must exceed the budget");
        assert!(fits(0.0), "the bare platform must fit");
        let (mut lo, mut hi) = (0.0, 1.2);
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if fits(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        assert!(fits(lo) && !fits(hi + 1e-6));
        let e = crest(hi + 1e-3, 0.02, 10.0).unwrap_err();
        assert!(e.need > e.available);
    }
}

//! Predicted beside measured motor currents: where the model and the machine
//! differ.
//!
//! The prediction is the controller's `full` feed-forward law
//! ([`crate::control::feedforward`], the same function `mpscript check`
//! budgets with): the closed chain's inverse dynamics of the commanded
//! motion, with the payload. It comes from one of two places
//! ([`PredictionSource`]):
//!
//! - **the log's `iff_<JOINT>_A`**, when the run sent that law (`--control
//!   full`): it is the law as the loop evaluated it, on the safety filter's
//!   own rates and accelerations and with the payload the run was given.
//!   Whether the log's `i_ff` is that law is checked, not assumed: at up to
//!   [`SPOT_ROWS`] rows spread over the run, the law recomputed from the
//!   logged setpoint must agree with it within 5 % of its peak. Rows where
//!   the controller bounded the feed-forward (`ff_bounded`) get the law
//!   recomputed, since the bounded value is not what the motion needed;
//! - **the law applied to the logged setpoint** otherwise (`pd` and
//!   `gravity` runs, logs without `i_ff`): the commanded pose (`setpoint_*`,
//!   what the controller tracked, after the safety filter), its rates and
//!   accelerations by central differences, the joints sent (`qref_*`), the
//!   Jacobian there, and the payload of the robot model the report is given
//!   (`mpscript report --payload`).
//!
//! Rows in the drivers' safe mode or after a fault (`safe`, `fault`) are left
//! out: no PD and no feed-forward act there.
//!
//! Per joint: peak |i| and RMS of both, the difference of the peaks and the
//! RMS of the difference `i_predicted − i_measured` over the rows.

use crate::control::{feedforward, ControlMode};
use crate::dynamics::Dynamics;
use crate::kinematics::{inverse, jacobian};
use crate::log::read::RunLog;
use crate::log::TickFlags;
use crate::pose::{Pose, State};
use crate::robot::{Joints, RobotModel, NJ};
use crate::units::coords_to_si;

/// Rows at which the log's `i_ff` is compared with the law before it is
/// taken as the prediction.
pub const SPOT_ROWS: usize = 64;

/// Largest disagreement at the spot rows, as a share of the log's peak
/// `i_ff` there, for the log's `i_ff` to count as the `full` law.
pub const SPOT_TOLERANCE: f64 = 0.05;

/// Where the predicted currents come from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PredictionSource {
    /// The log's `i_ff` (the run sent the `full` law); `recomputed` rows
    /// were bounded in the run and have the law recomputed.
    Logged { recomputed: usize },
    /// The law applied to the logged setpoint with `payload_kg`;
    /// `logged_differs`: the log has a non-zero `i_ff` that is not this law
    /// (a `gravity` run, or a run with another payload).
    Computed {
        payload_kg: f64,
        logged_differs: bool,
    },
}

impl PredictionSource {
    /// One sentence for the documents: which and why.
    pub fn describe(&self) -> String {
        match self {
            PredictionSource::Logged { recomputed } => format!(
                "The predicted current is the log's feed-forward i_ff: the run sent the `full` \
                 law (the log's i_ff agrees with the law recomputed from the setpoint), and the \
                 loop evaluated it on the safety filter's own rates with the run's payload{}.",
                if *recomputed > 0 {
                    format!(
                        "; at the {recomputed} rows where the controller bounded it, the law is \
                         recomputed from the setpoint"
                    )
                } else {
                    String::new()
                }
            ),
            PredictionSource::Computed {
                payload_kg,
                logged_differs,
            } => format!(
                "The predicted current is the `full` feed-forward law (the one `mpscript check` \
                 budgets with) applied to the logged setpoint, its rates and accelerations by \
                 central differences, with a payload of {payload_kg} kg (the robot model given \
                 to the report: `--payload`){}.",
                if *logged_differs {
                    "; the log's own i_ff is not this law (a `gravity` run, or the run had \
                     another payload)"
                } else {
                    "; the run sent no feed-forward of its own"
                }
            ),
        }
    }
}

/// Predicted against measured currents of a run.
#[derive(Clone, Debug)]
pub struct CurrentComparison {
    pub source: PredictionSource,
    /// Rows compared.
    pub rows: usize,
    /// Peak |i| predicted and measured per joint (A).
    pub predicted_peak: Joints,
    pub measured_peak: Joints,
    /// RMS predicted and measured per joint (A).
    pub predicted_rms: Joints,
    pub measured_rms: Joints,
    /// RMS of `predicted − measured` per joint (A).
    pub difference_rms: Joints,
}

impl CurrentComparison {
    /// Peak predicted less peak measured (A) per joint.
    pub fn peak_difference(&self) -> Joints {
        std::array::from_fn(|j| self.predicted_peak[j] - self.measured_peak[j])
    }

    /// The joint whose prediction differs most (largest RMS difference).
    pub fn worst(&self) -> usize {
        (0..NJ)
            .max_by(|&a, &b| self.difference_rms[a].total_cmp(&self.difference_rms[b]))
            .unwrap_or(0)
    }
}

/// Rows where the law applies (not safe mode, no fault).
fn counted(flags: TickFlags) -> bool {
    !flags.intersects(TickFlags::SAFE | TickFlags::FAULT)
}

/// The `full` law at row `i` of `log` (sample period `dt`), from the logged
/// setpoint and joint references; `None` where it cannot be evaluated (an
/// unreachable pose, a singular Jacobian, a missing value).
fn law_at(
    dynamics: &Dynamics,
    model: &RobotModel,
    log: &RunLog,
    i: usize,
    dt: f64,
) -> Option<Joints> {
    let n = log.len();
    let p = |k: usize| coords_to_si(std::array::from_fn(|a| log.setpoint[a][k]));
    let (lo, hi) = (i.saturating_sub(1), (i + 1).min(n - 1));
    let (pl, pi, ph) = (p(lo), p(i), p(hi));
    let v = std::array::from_fn(|a| (ph[a] - pl[a]) / ((hi - lo).max(1) as f64 * dt));
    // Second differences centred at the nearest interior row.
    let c = i.clamp(1, n.saturating_sub(2).max(1));
    let acc = if n >= 3 {
        let (a0, a1, a2) = (p(c - 1), p(c), p(c + 1));
        std::array::from_fn(|a| (a2[a] - 2.0 * a1[a] + a0[a]) / (dt * dt))
    } else {
        [0.0; 6]
    };
    if pi.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let pose = Pose::from_relative(&model.home, pi);
    let q_ref: Joints = std::array::from_fn(|j| log.q_ref[j][i]);
    let q = if q_ref.iter().all(|x| x.is_finite()) {
        q_ref
    } else {
        inverse(model, &pose).ok()?
    };
    let jq = jacobian(model, &pose, &q);
    let m = State { p: pi, v, a: acc };
    feedforward(dynamics, ControlMode::Full, dt, &m, &q, &jq)
        .map(|t| t.current)
        .filter(|c| c.iter().all(|x| x.is_finite()))
}

/// Compare the predicted currents of `log` (sample period `dt`) with the
/// measured ones, by the law with `model`'s payload where the log's `i_ff`
/// is not that law. Also returns the predicted current per joint and row
/// (A; NaN on the rows left out), for the figure.
pub fn compare(log: &RunLog, model: &RobotModel, dt: f64) -> (CurrentComparison, [Vec<f64>; NJ]) {
    let n = log.len();
    let dynamics = Dynamics::new(model);
    let law = |i: usize| law_at(&dynamics, model, log, i, dt);

    // Is the log's i_ff the `full` law? Spot rows spread over the run.
    let logged = log.i_ff.as_ref().filter(|iff| {
        iff.iter()
            .any(|c| c.iter().any(|x| x.is_finite() && *x != 0.0))
    });
    let spot: Vec<usize> = (0..SPOT_ROWS)
        .map(|k| (k * n + n / 2) / SPOT_ROWS)
        .filter(|&i| {
            i > 0
                && i + 1 < n
                && counted(log.flags[i])
                && !log.flags[i].intersects(TickFlags::FF_BOUNDED)
        })
        .collect();
    let is_law = logged.is_some_and(|iff| {
        let (mut worst, mut peak, mut compared) = (0.0f64, 0.0f64, 0);
        for &i in &spot {
            let Some(c) = law(i) else { continue };
            compared += 1;
            for j in 0..NJ {
                worst = worst.max((iff[j][i] - c[j]).abs());
                peak = peak.max(iff[j][i].abs());
            }
        }
        compared > 0 && worst <= SPOT_TOLERANCE * peak.max(0.1)
    });

    let mut predicted: [Vec<f64>; NJ] = std::array::from_fn(|_| vec![f64::NAN; n]);
    let source = match (logged, is_law) {
        (Some(iff), true) => {
            let mut recomputed = 0;
            for i in 0..n {
                if !counted(log.flags[i]) {
                    continue;
                }
                if log.flags[i].intersects(TickFlags::FF_BOUNDED) {
                    recomputed += 1;
                    if let Some(c) = law(i) {
                        for j in 0..NJ {
                            predicted[j][i] = c[j];
                        }
                    }
                } else {
                    for j in 0..NJ {
                        predicted[j][i] = iff[j][i];
                    }
                }
            }
            PredictionSource::Logged { recomputed }
        }
        _ => {
            // One inverse dynamics per row: the rows in two halves on two threads.
            let half = n / 2;
            let run = |range: std::ops::Range<usize>| -> Vec<Option<Joints>> {
                range
                    .map(|i| if counted(log.flags[i]) { law(i) } else { None })
                    .collect()
            };
            let (a, b) = std::thread::scope(|sc| {
                let h = sc.spawn(|| run(half..n));
                let a = run(0..half);
                (a, h.join())
            });
            let b = b.unwrap_or_else(|_| run(half..n));
            for (i, c) in a.into_iter().chain(b).enumerate() {
                if let Some(c) = c {
                    for j in 0..NJ {
                        predicted[j][i] = c[j];
                    }
                }
            }
            PredictionSource::Computed {
                payload_kg: model.payload.mass,
                logged_differs: logged.is_some(),
            }
        }
    };

    let mut rows = 0usize;
    let mut pp = [0.0f64; NJ];
    let mut mp = [0.0f64; NJ];
    let mut ps = [0.0f64; NJ];
    let mut ms = [0.0f64; NJ];
    let mut ds = [0.0f64; NJ];
    for i in 0..n {
        let ok = (0..NJ).all(|j| predicted[j][i].is_finite() && log.current[j][i].is_finite());
        if !ok {
            continue;
        }
        rows += 1;
        for j in 0..NJ {
            let (p, m) = (predicted[j][i], log.current[j][i]);
            pp[j] = pp[j].max(p.abs());
            mp[j] = mp[j].max(m.abs());
            ps[j] += p * p;
            ms[j] += m * m;
            ds[j] += (p - m) * (p - m);
        }
    }
    let rms = |s: &Joints| -> Joints {
        std::array::from_fn(|j| {
            if rows > 0 {
                (s[j] / rows as f64).sqrt()
            } else {
                f64::NAN
            }
        })
    };
    let comparison = CurrentComparison {
        source,
        rows,
        predicted_peak: pp,
        measured_peak: mp,
        predicted_rms: rms(&ps),
        measured_rms: rms(&ms),
        difference_rms: rms(&ds),
    };
    (comparison, predicted)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::synth::SyntheticLog;
    use crate::units::coords_from_si;
    use std::f64::consts::TAU;

    /// A 2 s x and z sine (2 Hz, ±15 / ±8 mm) at 1 kHz: the setpoint, the
    /// joints of its IK, and the `full` law's currents from the *analytic*
    /// rates and accelerations (not differenced) with `model`.
    fn sine_log(model: &RobotModel) -> (SyntheticLog, [Vec<f64>; NJ]) {
        let n = 2000;
        let dt = 0.001;
        let mut s = SyntheticLog::still(n, dt);
        let dynamics = Dynamics::new(model);
        let w = TAU * 2.0;
        let mut law: [Vec<f64>; NJ] = std::array::from_fn(|_| vec![0.0; n]);
        for i in 0..n {
            let t = s.t[i];
            let (ax, az) = (0.015, 0.008);
            let mut m = State::default();
            m.p[0] = ax * (w * t).sin();
            m.v[0] = ax * w * (w * t).cos();
            m.a[0] = -ax * w * w * (w * t).sin();
            m.p[2] = az * (w * t).cos();
            m.v[2] = -az * w * (w * t).sin();
            m.a[2] = -az * w * w * (w * t).cos();
            let pose = Pose::from_relative(&model.home, m.p);
            let q = inverse(model, &pose).unwrap();
            let jq = jacobian(model, &pose, &q);
            let c = feedforward(&dynamics, ControlMode::Full, dt, &m, &q, &jq)
                .unwrap()
                .current;
            let mm = coords_from_si(m.p);
            for a in 0..6 {
                s.target[a][i] = mm[a];
                s.setpoint[a][i] = mm[a];
                s.estimate[a][i] = mm[a];
            }
            for j in 0..NJ {
                s.q_ref[j][i] = q[j];
                s.q[j][i] = q[j];
                law[j][i] = c[j];
            }
        }
        (s, law)
    }

    fn read(s: &SyntheticLog) -> RunLog {
        RunLog::from_reader(s.to_csv().as_bytes(), "mem").unwrap()
    }

    fn peak(v: &[f64]) -> f64 {
        v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
    }

    #[test]
    fn where_the_machine_draws_more_than_the_model_the_table_shows_it() {
        let model = RobotModel::default_model().with_payload(1.2);
        let (mut s, law) = sine_log(&model);
        // The machine: the model's currents, but FR_HFE draws 30 % more.
        let odd = 4;
        for j in 0..NJ {
            let k = if j == odd { 1.3 } else { 1.0 };
            s.current[j] = law[j].iter().map(|c| k * c).collect();
        }
        let log = read(&s);
        let (c, predicted) = compare(&log, &model, 0.001);
        assert_eq!(
            c.source,
            PredictionSource::Computed {
                payload_kg: 1.2,
                logged_differs: false
            }
        );
        assert_eq!(c.rows, 2000);
        for j in 0..NJ {
            // The law from differenced setpoints is the law of the analytic motion.
            assert!(
                (c.predicted_peak[j] - peak(&law[j])).abs() < 0.005 * peak(&law[j]) + 1e-3,
                "{j}: {} vs {}",
                c.predicted_peak[j],
                peak(&law[j])
            );
            let rel = c.peak_difference()[j] / c.measured_peak[j];
            if j == odd {
                assert!((rel - (1.0 / 1.3 - 1.0)).abs() < 0.01, "{rel}");
            } else {
                assert!(rel.abs() < 0.01, "{j}: {rel}");
            }
        }
        assert_eq!(c.worst(), odd);
        let d_odd = c.difference_rms[odd];
        assert!((d_odd - 0.3 * c.predicted_rms[odd]).abs() < 0.01 * d_odd);
        assert!(predicted[odd].iter().all(|x| x.is_finite()));
    }

    #[test]
    fn a_logged_full_feed_forward_is_the_prediction_and_another_one_is_not() {
        let model = RobotModel::default_model().with_payload(1.2);
        let (mut s, law) = sine_log(&model);
        s.current = law.clone();
        s.i_ff = law.clone();
        // Two rows where the controller bounded the feed-forward.
        for i in [700, 701] {
            s.flags[i] |= TickFlags::FF_BOUNDED;
            for j in 0..NJ {
                s.i_ff[j][i] = 0.5 * law[j][i];
            }
        }
        let log = read(&s);
        let (c, predicted) = compare(&log, &model, 0.001);
        assert_eq!(c.source, PredictionSource::Logged { recomputed: 2 });
        for j in 0..NJ {
            assert_eq!(predicted[j][100], law[j][100]);
            assert!((predicted[j][700] - law[j][700]).abs() < 0.01 * peak(&law[j]) + 1e-3);
        }
        // The same log's i_ff, reported with the wrong payload: not this
        // model's law, so the law is recomputed with the model's payload.
        let light = RobotModel::default_model().with_payload(0.0);
        let (c, _) = compare(&log, &light, 0.001);
        assert_eq!(
            c.source,
            PredictionSource::Computed {
                payload_kg: 0.0,
                logged_differs: true
            }
        );
        assert!(c.predicted_peak.iter().sum::<f64>() < c.measured_peak.iter().sum::<f64>());
        // Safe-mode rows are left out.
        let mut s2 = s.clone();
        s2.flags[10..60]
            .iter_mut()
            .for_each(|f| *f |= TickFlags::SAFE);
        let (c, predicted) = compare(&read(&s2), &model, 0.001);
        assert_eq!(c.rows, 1950);
        assert!(predicted[0][30].is_nan());
    }
}

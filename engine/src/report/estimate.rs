//! The platform pose a report analyses: the estimate the engine logged, or
//! one recomputed from the measured joint angles — the rigid fit of the four
//! ball joints ([`crate::kinematics::forward`]) or, for comparison, the
//! paper's diagonal method ([`crate::kinematics::forward_paper`]).
//!
//! A log whose `est_*` columns are empty (the engine could not estimate) is
//! analysed with the rigid fit instead, and the report says so.

use super::error::ReportError;
use crate::kinematics::{forward, forward_paper};
use crate::log::read::{LogError, RunLog};
use crate::robot::{Joints, RobotModel, NJ};

/// Which pose estimate the report uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Estimator {
    /// The logged `est_*` columns (the engine's rigid-fit forward kinematics).
    #[default]
    Log,
    /// Recomputed from the measured joints: least-squares rigid fit.
    Fit,
    /// Recomputed from the measured joints: the paper's diagonal method.
    Paper,
}

impl Estimator {
    /// Parse an option value.
    pub fn parse(s: &str) -> Result<Estimator, ReportError> {
        match s {
            "log" => Ok(Estimator::Log),
            "fit" => Ok(Estimator::Fit),
            "paper" => Ok(Estimator::Paper),
            _ => Err(ReportError::Option(format!(
                "unknown estimator `{s}`: use `log`, `fit` or `paper`"
            ))),
        }
    }

    /// The option value.
    pub fn name(self) -> &'static str {
        match self {
            Estimator::Log => "log",
            Estimator::Fit => "fit",
            Estimator::Paper => "paper",
        }
    }

    /// One line saying what it is.
    pub fn describe(self) -> &'static str {
        match self {
            Estimator::Log => "the engine's logged estimate (rigid fit of the four ball joints)",
            Estimator::Fit => {
                "recomputed from the measured joints: least-squares rigid fit of the four ball joints"
            }
            Estimator::Paper => {
                "recomputed from the measured joints: the paper's method (crossing of the diagonals, two edges)"
            }
        }
    }
}

/// A pose estimate per row of a log.
#[derive(Clone, Debug)]
pub struct PoseEstimate {
    /// Pose relative to home `[x, y, z]` mm, `[roll, pitch, yaw]` deg.
    pub pose: [Vec<f64>; 6],
    /// Rigid-fit residual (mm); NaN for the paper's method.
    pub residual_mm: Vec<f64>,
    /// The estimator actually used.
    pub estimator: Estimator,
}

/// The pose estimate of every row of `log`.
pub fn estimate(
    log: &RunLog,
    model: &RobotModel,
    which: Estimator,
) -> Result<PoseEstimate, ReportError> {
    match which {
        Estimator::Log => {
            if first_non_finite(&log.estimate).is_some() {
                // the engine could not estimate some rows: recompute them all
                return recompute(log, model, Estimator::Fit);
            }
            Ok(PoseEstimate {
                pose: log.estimate.clone(),
                residual_mm: log.residual_mm.clone(),
                estimator: Estimator::Log,
            })
        }
        Estimator::Fit | Estimator::Paper => recompute(log, model, which),
    }
}

fn recompute(
    log: &RunLog,
    model: &RobotModel,
    which: Estimator,
) -> Result<PoseEstimate, ReportError> {
    let n = log.len();
    let mut pose: [Vec<f64>; 6] = std::array::from_fn(|_| Vec::with_capacity(n));
    let mut residual = Vec::with_capacity(n);
    let mut q: Joints = [0.0; NJ];
    for i in 0..n {
        for j in 0..NJ {
            q[j] = log.q[j][i];
            if !q[j].is_finite() {
                return Err(ReportError::Log(LogError::Invalid {
                    source_name: log.source.clone(),
                    message: format!(
                        "data row {} (t = {:.3} s): the measured joint angle `q_{}_rad` is \
                         missing, so the pose cannot be estimated from the joints",
                        i + 1,
                        log.t[i],
                        crate::robot::JOINT_NAMES[j]
                    ),
                }));
            }
        }
        let (p, r) = match which {
            Estimator::Paper => (forward_paper(model, &q), f64::NAN),
            _ => {
                let e = forward(model, &q);
                (e.pose, e.residual * 1e3)
            }
        };
        let c = p.relative_mm_deg(&model.home);
        for k in 0..6 {
            pose[k].push(c[k]);
        }
        residual.push(r);
    }
    Ok(PoseEstimate {
        pose,
        residual_mm: residual,
        estimator: which,
    })
}

fn first_non_finite(c: &[Vec<f64>; 6]) -> Option<(usize, usize)> {
    let n = c[0].len();
    (0..n).find_map(|i| (0..6).find(|&a| !c[a][i].is_finite()).map(|a| (a, i)))
}

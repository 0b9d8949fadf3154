//! The platform pose a report analyses: the estimate the engine logged, or
//! one recomputed from the measured joint angles.

use super::error::ReportError;
use super::read::RunLog;
use crate::robot::RobotModel;

/// Which pose estimate the report uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Estimator {
    /// The logged `est_*` columns (the engine's rigid-fit forward kinematics).
    #[default]
    Log,
}

impl Estimator {
    /// Parse an option value.
    pub fn parse(s: &str) -> Result<Estimator, ReportError> {
        match s {
            "log" => Ok(Estimator::Log),
            _ => Err(ReportError::Option(format!(
                "unknown estimator `{s}`: use `log`"
            ))),
        }
    }

    /// The option value.
    pub fn name(self) -> &'static str {
        match self {
            Estimator::Log => "log",
        }
    }

    /// One line saying what it is.
    pub fn describe(self) -> &'static str {
        match self {
            Estimator::Log => "the engine's logged estimate (rigid fit of the four ball joints)",
        }
    }
}

/// The pose estimate (mm, deg relative to home) and fit residual (mm) per row.
pub fn estimate(
    log: &RunLog,
    _model: &RobotModel,
    which: Estimator,
) -> Result<([Vec<f64>; 6], Vec<f64>), ReportError> {
    match which {
        Estimator::Log => {
            if let Some((a, i)) = first_non_finite(&log.estimate) {
                return Err(ReportError::Invalid {
                    source_name: log.source.clone(),
                    message: format!(
                        "data row {} (t = {:.3} s) has no estimate `est_{}`: recompute it \
                         from the joints with --estimator fit",
                        i + 1,
                        log.t[i],
                        super::metrics::AXES[a]
                    ),
                });
            }
            Ok((log.estimate.clone(), log.residual_mm.clone()))
        }
    }
}

fn first_non_finite(c: &[Vec<f64>; 6]) -> Option<(usize, usize)> {
    let n = c[0].len();
    (0..n).find_map(|i| (0..6).find(|&a| !c[a][i].is_finite()).map(|a| (a, i)))
}

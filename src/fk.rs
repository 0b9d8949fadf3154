//! `mpscript fk`: joint angles on stdin → poses on stdout.

use crate::common::{Failure, RobotArgs};
use clap::{Args, ValueEnum};
use engine::kinematics::table::{fk_table, FkMethod, PoseFormat};
use std::io;

/// Forward kinematics of a CSV table of joint angles.
///
/// Input columns `[t,]FL_HAA,…,HR_KFE` (rad, the robot's convention; a
/// `status` column from `mpscript ik` is honoured). Output:
/// `[t,]x_mm,…,yaw_deg,residual_mm,status` (with `--absolute-si`:
/// `tx,…,rz`), `residual_mm` the RMS residual of the rigid fit.
#[derive(Args, Debug)]
pub struct FkArgs {
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Write absolute poses in the paper's format `tx,ty,tz,rx,ry,rz` (m, rad).
    #[arg(long)]
    pub absolute_si: bool,
    /// How to estimate the pose.
    #[arg(long, value_enum, default_value_t = Method::Fit)]
    pub method: Method,
}

/// Pose estimation method.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Method {
    /// Least-squares rigid fit of the four ball joints.
    Fit,
    /// The paper's diagonal method.
    Paper,
}

pub fn run(args: &FkArgs) -> Result<(), Failure> {
    let model = args.robot.load()?;
    let format = if args.absolute_si {
        PoseFormat::AbsoluteSi
    } else {
        PoseFormat::RelativeMmDeg
    };
    let method = match args.method {
        Method::Fit => FkMethod::Fit,
        Method::Paper => FkMethod::Paper,
    };
    let summary = fk_table(
        &model,
        format,
        method,
        io::stdin().lock(),
        io::stdout().lock(),
        |e| eprintln!("stdin line {}: {}", e.line, e.message),
    )
    .or_else(|e| match e.is_closed_pipe() {
        true => Ok(Default::default()),
        false => Err(Failure::Setup(format!("fk: {e}"))),
    })?;
    if summary.malformed > 0 {
        return Err(Failure::Violation(format!(
            "fk: {} malformed line(s) skipped",
            summary.malformed
        )));
    }
    Ok(())
}

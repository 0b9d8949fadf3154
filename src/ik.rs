//! `mpscript ik`: poses on stdin → joint angles on stdout.

use crate::common::{Failure, RobotArgs};
use clap::Args;
use engine::kinematics::table::{ik_table, PoseFormat};
use std::io;

/// Inverse kinematics of a CSV table of poses.
///
/// Input columns `[t,]x_mm,y_mm,z_mm,roll_deg,pitch_deg,yaw_deg` relative to
/// home (with `--absolute-si`: `tx,ty,tz,rx,ry,rz` in m and rad, absolute).
/// Output: `[t,]FL_HAA,…,HR_KFE,status` (rad, the robot's convention);
/// `status` is `ok` or why the pose is unreachable.
#[derive(Args, Debug)]
pub struct IkArgs {
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Poses are absolute, in the paper's format `tx,ty,tz,rx,ry,rz` (m, rad).
    #[arg(long)]
    pub absolute_si: bool,
}

pub fn run(args: &IkArgs) -> Result<(), Failure> {
    let model = args.robot.load()?;
    let format = if args.absolute_si {
        PoseFormat::AbsoluteSi
    } else {
        PoseFormat::RelativeMmDeg
    };
    let summary = ik_table(
        &model,
        format,
        io::stdin().lock(),
        io::stdout().lock(),
        |e| eprintln!("stdin line {}: {}", e.line, e.message),
    )
    .or_else(|e| match e.is_closed_pipe() {
        true => Ok(Default::default()),
        false => Err(Failure::Setup(format!("ik: {e}"))),
    })?;
    if summary.malformed > 0 {
        return Err(Failure::Violation(format!(
            "ik: {} malformed line(s) skipped",
            summary.malformed
        )));
    }
    Ok(())
}

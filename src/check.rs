//! `mpscript check SCRIPT`: the dry run. Samples the whole script at 1 kHz
//! through IK and every limit, without a backend, and prints what it found.
//! Exit 1 on the first violation, 2 on a script or setup error.

use crate::common::{Failure, RobotArgs};
use clap::Args;
use engine::kinematics::Joint;
use engine::script::check::{check_program, limit_name, CheckReport};
use engine::script::Program;
use std::path::PathBuf;

/// Dry-run a script through IK and every limit.
#[derive(Args, Debug)]
pub struct CheckArgs {
    /// The script (`.rhai`).
    pub script: PathBuf,
    /// Write every sampled setpoint (t, pose in mm/deg, label) to this CSV file.
    #[arg(long, value_name = "FILE")]
    pub dump: Option<PathBuf>,
    #[command(flatten)]
    pub robot: RobotArgs,
}

const AXES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

fn dump(path: &PathBuf, r: &CheckReport, labels: &[String]) -> Result<(), Failure> {
    let mut w = csv::Writer::from_path(path)
        .map_err(|e| Failure::Setup(format!("cannot write {}: {e}", path.display())))?;
    let io = |e: csv::Error| Failure::Setup(format!("cannot write {}: {e}", path.display()));
    w.write_record([
        "t_s",
        "x_mm",
        "y_mm",
        "z_mm",
        "roll_deg",
        "pitch_deg",
        "yaw_deg",
        "label",
    ])
    .map_err(io)?;
    for sp in &r.samples {
        let c = engine::units::coords_from_si(sp.pose);
        let mut rec: Vec<String> = vec![format!("{:.3}", sp.t)];
        rec.extend(c.iter().map(|v| format!("{v:.6}")));
        rec.push(labels.get(sp.label as usize).cloned().unwrap_or_default());
        w.write_record(&rec).map_err(io)?;
    }
    w.flush()
        .map_err(|e| Failure::Setup(format!("cannot write {}: {e}", path.display())))
}

pub fn run(args: &CheckArgs) -> Result<(), Failure> {
    let model = args.robot.load()?;
    let mut program =
        Program::from_file(&args.script).map_err(|e| Failure::Setup(e.to_string()))?;
    let report = check_program(&mut program, &model, args.dump.is_some())
        .map_err(|e| Failure::Setup(e.to_string()))?;
    if let Some(path) = &args.dump {
        let labels = program
            .labels()
            .lock()
            .map(|l| l.names().to_vec())
            .unwrap_or_default();
        dump(path, &report, &labels)?;
    }
    if let Some(v) = &report.violation {
        println!(
            "{}: checked {:.3} s before the violation",
            args.script.display(),
            v.t
        );
        return Err(Failure::Violation(v.message.clone()));
    }
    print_report(&args.script, &report);
    Ok(())
}

fn print_report(script: &std::path::Path, r: &CheckReport) {
    println!("{}: ok, within every limit", script.display());
    println!(
        "  duration        {:.3} s ({} setpoints at 1 kHz)",
        r.duration, r.setpoints
    );
    println!("  range of motion (relative to home)");
    for (i, (lo, hi)) in r.range.iter().enumerate() {
        let (k, unit) = if i < 3 {
            (1e3, "mm")
        } else {
            (180.0 / std::f64::consts::PI, "deg")
        };
        println!(
            "    {:<6} {:>9.3} .. {:>9.3} {unit}",
            AXES[i],
            lo * k,
            hi * k
        );
    }
    println!(
        "  peak velocity   {:.1} mm/s, {:.1} deg/s",
        r.peak_speed.0 * 1e3,
        r.peak_speed.1.to_degrees()
    );
    println!(
        "  peak accel.     {:.2} m/s² ({:.2} g), {:.0} deg/s²",
        r.peak_accel.0,
        r.peak_accel.0 / 9.81,
        r.peak_accel.1.to_degrees()
    );
    let (qd, j, t) = r.peak_joint_speed;
    println!(
        "  peak joint speed {:.2} rad/s ({} at t = {:.3} s)",
        qd,
        Joint::from_index(j),
        t
    );
    if let Some(s) = r.smallest {
        let unit = match s.limit {
            engine::kinematics::Limit::Reach(_) => "mm",
            engine::kinematics::Limit::Workspace(a) if a < 3 => "mm",
            _ => "deg",
        };
        let v = if unit == "mm" {
            s.margin * 1e3
        } else {
            s.margin.to_degrees()
        };
        let origin = r
            .origins
            .get(s.origin as usize)
            .cloned()
            .unwrap_or_default();
        println!(
            "  smallest margin {:.1}% of home's: {v:.2} {unit} to the {} at t = {:.3} s ({origin})",
            s.fraction * 100.0,
            limit_name(s.limit),
            s.t
        );
    }
}

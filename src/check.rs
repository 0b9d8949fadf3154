//! `mpscript check SCRIPT`: the dry run. Samples the whole script at 1 kHz
//! through IK, every limit and the motor-current budget (the controller's
//! own feed-forward law, with `--payload`, `--gains` and `--control` as a
//! run takes them), without a backend, and prints what it found. Exit 1 on
//! the first violation, 2 on a script or setup error.

use crate::common::{ControlArgs, Failure, LoadArgs, RobotArgs};
use clap::Args;
use engine::control::ControlConfig;
use engine::kinematics::Joint;
use engine::robot::JOINT_NAMES;
use engine::script::budget::{BudgetConfig, BudgetReport};
use engine::script::check::{check_program_until, limit_name, CheckReport};
use engine::script::Program;
use std::path::PathBuf;

/// Dry-run a script through IK, every limit and the motor-current budget.
#[derive(Args, Debug)]
pub struct CheckArgs {
    /// The script (`.rhai`).
    pub script: PathBuf,
    /// Write every sampled setpoint (t, pose in mm/deg, label, the current
    /// each joint needs in A) to this CSV file.
    #[arg(long, value_name = "FILE")]
    pub dump: Option<PathBuf>,
    /// The pose stream depth the run will use (`run --ring N`): a stretch
    /// of script computation longer than half of it is warned about.
    #[arg(long, default_value_t = crate::common::RUN_RING, value_name = "N", value_parser = crate::common::ring_depth)]
    pub ring: usize,
    /// How much of the motion to check (s): an open-ended script (a
    /// `loop { play(...) }`) is checked over its first SECONDS, and so is
    /// a longer finite one.
    #[arg(long, default_value_t = crate::common::HORIZON, value_name = "SECONDS", value_parser = crate::common::horizon)]
    pub horizon: f64,
    #[command(flatten)]
    pub load: LoadArgs,
    #[command(flatten)]
    pub control: ControlArgs,
    #[command(flatten)]
    pub robot: RobotArgs,
}

use engine::pose::AXES;

fn dump(path: &PathBuf, r: &CheckReport, labels: &[String]) -> Result<(), Failure> {
    let mut w = csv::Writer::from_path(path)
        .map_err(|e| Failure::Setup(format!("cannot write {}: {e}", path.display())))?;
    let io = |e: csv::Error| Failure::Setup(format!("cannot write {}: {e}", path.display()));
    let mut head: Vec<String> = [
        "t_s",
        "x_mm",
        "y_mm",
        "z_mm",
        "roll_deg",
        "pitch_deg",
        "yaw_deg",
        "label",
    ]
    .map(String::from)
    .to_vec();
    head.extend(JOINT_NAMES.iter().map(|n| format!("i_{n}_A")));
    w.write_record(&head).map_err(io)?;
    for (k, sp) in r.samples.iter().enumerate() {
        let c = engine::units::coords_from_si(sp.state.p);
        let mut rec: Vec<String> = vec![format!("{:.3}", sp.t)];
        rec.extend(c.iter().map(|v| format!("{v:.6}")));
        rec.push(labels.get(sp.label as usize).cloned().unwrap_or_default());
        if let Some(i) = r.currents.get(k) {
            rec.extend(i.iter().map(|v| format!("{v:.4}")));
        }
        w.write_record(&rec).map_err(io)?;
    }
    w.flush()
        .map_err(|e| Failure::Setup(format!("cannot write {}: {e}", path.display())))
}

pub fn run(args: &CheckArgs) -> Result<(), Failure> {
    if args.load.auto() {
        return Err(Failure::Setup(
            "--payload auto: the tare estimates the payload at the start of a run (`mpscript run`); `check` needs a mass: give --payload KG".into(),
        ));
    }
    let model = args.load.model(args.robot.load()?)?;
    let mut cfg = ControlConfig::from_model(&model);
    args.load.apply_gains(&model, &mut cfg)?;
    args.control.apply_mode(&mut cfg)?;
    cfg.check_hold(&model).map_err(|e| {
        Failure::Setup(format!(
            "with --control {}: {e}; a run would refuse to arm",
            cfg.mode
        ))
    })?;
    let budget = BudgetConfig::new(&model, &cfg);
    let script = engine::script::ScriptConfig::for_script_file(&args.script).for_robot(&model);
    let mut program =
        Program::from_file_with(&args.script, script).map_err(|e| Failure::Setup(e.to_string()))?;
    let report = check_program_until(
        &mut program,
        &model,
        Some(budget),
        args.dump.is_some(),
        args.horizon,
    )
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
    if report.duration <= 0.0 {
        println!(
            "{}: ok, but it plays no motion: nothing would move (a recipe library is checked \
             through a script that imports it and plays its recipes)",
            args.script.display()
        );
        return Ok(());
    }
    print_report(&args.script, &report, args.ring);
    if let Some(b) = &report.budget {
        print_budget(b, &report, model.payload.mass);
    }
    Ok(())
}

/// ` (where)`, or nothing when `where` is empty.
fn in_parens(place: &str) -> String {
    if place.is_empty() {
        String::new()
    } else {
        format!(" ({place})")
    }
}

/// The motor-current budget: per joint the peak and RMS current the motion
/// needs, where the peak is, the ball-joint force and the headroom.
fn print_budget(b: &BudgetReport, r: &CheckReport, payload: f64) {
    let c = b.config;
    let name = |ids: (u16, u32)| {
        let label = r.labels.get(ids.0 as usize).cloned().unwrap_or_default();
        let origin = origin_name(r, ids.1);
        if label.is_empty() {
            origin
        } else {
            format!("\"{label}\", {origin}")
        }
    };
    println!(
        "  motor current (payload {payload:.2} kg, --control {}; needed by the motion: the `full` feed-forward)",
        c.mode
    );
    println!("    joint     peak A   RMS A   at t (s)  segment");
    let rms = b.rms();
    for (j, p) in b.peak.iter().enumerate() {
        println!(
            "    {:<8} {:>7.2} {:>7.2} {:>10.3}  {}",
            JOINT_NAMES[j],
            p.value,
            rms[j],
            p.t,
            name((p.label, p.origin))
        );
    }
    let (j, w) = b.worst();
    println!(
        "  headroom        {:.2} A of the {:.2} A limit ({:.0} %) at t = {:.3} s on {}{}; the budget allows {:.2} A ([limits] current_margin {:.0} %)",
        b.headroom(),
        c.i_max,
        b.headroom() / c.i_max * 100.0,
        w.t,
        JOINT_NAMES[j],
        in_parens(&name((w.label, w.origin))),
        c.available(),
        c.margin * 100.0
    );
    let f = b.ball_force;
    println!(
        "  peak ball-joint force {:.1} N (leg {}) at t = {:.3} s",
        f.value,
        engine::robot::Leg::ALL[b.ball_leg].name(),
        f.t
    );
    if b.ff_bounded > 0 {
        println!(
            "  feed-forward   above its bound ({:.0} % of the limit, `[control] feedforward_share`) for {} ms: the feedback makes up the rest there",
            c.feedforward_share * 100.0,
            b.ff_bounded
        );
    }
}

/// The `file:line:col` of a setpoint's origin id.
fn origin_name(r: &CheckReport, id: u32) -> String {
    r.origins.get(id as usize).cloned().unwrap_or_default()
}

fn print_report(script: &std::path::Path, r: &CheckReport, ring: usize) {
    match r.horizon {
        Some(h) => {
            println!(
                "{}: open-ended: the first {h:.3} s checked, within every limit",
                script.display()
            );
            println!(
                "  the motion plays on beyond them: `run` checks them before it arms and every later setpoint live, before it is queued; `--horizon SECONDS` checks more here"
            );
        }
        None => println!("{}: ok, within every limit", script.display()),
    }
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
        let origin = origin_name(r, s.origin);
        println!(
            "  smallest margin {:.1}% of home's: {v:.2} {unit} to the {} at t = {:.3} s{}",
            s.fraction * 100.0,
            limit_name(s.limit),
            s.t,
            in_parens(&origin)
        );
    }
    if let Some(c) = r.longest_compute {
        let origin = origin_name(r, c.origin);
        println!(
            "  script compute  longest {:.1} ms between two setpoints, before t = {:.3} s{} (`run` buffers {:.0} ms ahead)",
            c.seconds * 1e3,
            c.t,
            in_parens(&origin),
            ring as f64
        );
        if c.seconds * 1e3 > ring as f64 * 0.5 {
            println!(
                "  warning: the script computed for {:.0} ms without a setpoint; a real-time run streams only what it buffered ahead ({:.0} ms): compute before the first play, or give --ring more",
                c.seconds * 1e3,
                ring as f64
            );
        }
    }
}

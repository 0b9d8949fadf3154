//! `mpscript report LOG.csv`: tables and plots of a run log.

use crate::common::{Failure, LoadArgs, RobotArgs};
use clap::Args;
use engine::report::{generate, Estimator, ReportOptions};
use engine::robot::Leg;
use std::path::PathBuf;

/// Arguments of `mpscript report`.
#[derive(Args, Debug)]
pub struct ReportArgs {
    /// The run log (CSV written by `mpscript run`).
    #[arg(value_name = "LOG.csv")]
    pub log: PathBuf,
    /// Output folder (default: `<log name>-report` next to the log).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Leg of the joint-angle and current figure (robot naming: FL, FR, HL, HR).
    #[arg(long, default_value = "FR", value_parser = parse_leg)]
    pub leg: Leg,
    /// Pose estimate: `log` (the engine's), `fit` (rigid fit from the joints)
    /// or `paper` (the paper's diagonal method from the joints).
    #[arg(long, default_value = "log", value_parser = parse_estimator)]
    pub estimator: Estimator,
    /// Butterworth low-pass order (zero phase, applied forward and backward).
    #[arg(long, default_value_t = 2)]
    pub order: usize,
    /// Low-pass cutoff frequency (Hz).
    #[arg(long, default_value_t = 50.0)]
    pub cutoff: f64,
    /// Payload the run carried (kg), for the predicted currents of a run
    /// that sent no `full` feed-forward; default: the robot description's.
    #[arg(long, value_name = "KG", allow_negative_numbers = true)]
    pub payload: Option<f64>,
    #[command(flatten)]
    pub robot: RobotArgs,
}

fn parse_leg(s: &str) -> Result<Leg, String> {
    Leg::parse(s).ok_or_else(|| format!("unknown leg `{s}`: use FL, FR, HL or HR"))
}

fn parse_estimator(s: &str) -> Result<Estimator, String> {
    Estimator::parse(s).map_err(|e| e.to_string())
}

/// Run `mpscript report`.
pub fn run(args: &ReportArgs) -> Result<(), Failure> {
    let load = LoadArgs {
        payload: args.payload.map(crate::common::PayloadArg::Kg),
        gains: None,
    };
    let model = load.model(args.robot.load()?)?;
    let opts = ReportOptions {
        out_dir: args.out.clone(),
        leg: args.leg,
        estimator: args.estimator,
        order: args.order,
        cutoff_hz: args.cutoff,
        ..Default::default()
    };
    let r = generate(&args.log, &opts, &model).map_err(|e| Failure::Setup(e.to_string()))?;
    let w = &r.metrics.whole;
    if let Some(note) = &r.cut_note {
        println!("{}: {note}", args.log.display());
    }
    println!(
        "{} rows, {:.3} s at {:.1} Hz, estimate: {}",
        r.rows,
        r.duration_s,
        r.sample_rate_hz,
        r.estimator.name()
    );
    println!(
        "RMSE whole run: x {:.3}  y {:.3}  z {:.3}  mean {:.3} mm | roll {:.3}  pitch {:.3}  yaw {:.3}  mean {:.3} deg",
        w.rmse[0],
        w.rmse[1],
        w.rmse[2],
        w.mean_translation(),
        w.rmse[3],
        w.rmse[4],
        w.rmse[5],
        w.mean_rotation()
    );
    for s in &r.metrics.segments {
        let e = &s.errors;
        println!(
            "  {:<24} x {:.3}  y {:.3}  z {:.3} mm | roll {:.3}  pitch {:.3}  yaw {:.3} deg",
            s.name, e.rmse[0], e.rmse[1], e.rmse[2], e.rmse[3], e.rmse[4], e.rmse[5]
        );
    }
    for r in &r.metrics.frequency {
        for o in std::iter::once(&r.estimate).chain(r.imu.as_ref()) {
            if let Some(res) = &o.features.resonance {
                println!(
                    "frequency response {} {} → {}: resonance {:.3} Hz, ζ {:.3}",
                    r.segment,
                    engine::report::metrics::AXES[r.axis],
                    o.name,
                    res.f_n,
                    res.zeta
                );
            }
        }
    }
    if !r.markers.is_empty() {
        println!("markers: {}", r.markers.len());
        for (t, text) in &r.markers {
            println!("  t = {t:8.3} s  {text}");
        }
    }
    if let Some(c) = &r.metrics.cueing {
        print_cueing(c);
    }
    for (k, s) in r.metrics.verdict.segments.iter().enumerate() {
        let head = if k == 0 { "verdict:" } else { "" };
        println!("{head:<9} {s}");
    }
    println!("wrote {}", r.markdown.display());
    println!("wrote {}", r.html.display());
    println!(
        "and {} figures (PNG and SVG) in {}",
        r.images.len() / 2,
        r.out_dir.display()
    );
    Ok(())
}

/// The cueing section's lines: per axis, perceived, vehicle against platform.
fn print_cueing(c: &engine::report::cueing::CueingMetrics) {
    use engine::report::cueing::{CHANNELS, UNITS};
    let num = |v: f64, d: usize| {
        if v.is_finite() {
            format!("{v:.d$}")
        } else {
            "–".to_string()
        }
    };
    println!(
        "cueing {:.3}–{:.3} s, vehicle against platform at the head, perceived (estimate low-passed {} Hz, order {}):",
        c.t0, c.t1, c.filter_cutoff_hz, c.filter_order
    );
    for (k, a) in c.perceived.iter().enumerate() {
        println!(
            "  {:<4} RMSE {} {:<6} correlation {:>6}  delay {:>5} ms  scale {:>6}  false cues {} ({} %)",
            CHANNELS[k],
            num(a.rmse, 3),
            UNITS[k],
            num(a.correlation, 3),
            num(a.delay_s * 1e3, 0),
            num(a.scale, 3),
            a.false_cues,
            num(100.0 * a.false_share, 1)
        );
    }
    let used = c.workspace_use();
    println!(
        "  rotation felt alone {} %  tilt rate max {} deg/s, above {} deg/s (+{} %) for {} s  workspace used x {} %  y {} %  z {} %  roll {} %  pitch {} %  yaw {} %",
        num(100.0 * c.rotation_felt_alone_share, 1),
        num(c.tilt_rate_max_deg_s, 2),
        num(c.tilt_rate_limit_deg_s, 1),
        num(100.0 * engine::report::cueing::TILT_RATE_MARGIN, 0),
        num(c.tilt_rate_over_s, 2),
        num(100.0 * used[0], 0),
        num(100.0 * used[1], 0),
        num(100.0 * used[2], 0),
        num(100.0 * used[3], 0),
        num(100.0 * used[4], 0),
        num(100.0 * used[5], 0)
    );
}

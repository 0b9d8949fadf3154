//! The comparison of docs/cueing.md: the classical washout and the optimal
//! cueing side by side on the brake, slalom and lap maneuvers (their
//! packets at 60/s, the cueing at 100 Hz, the same workspace), offline —
//! the platform follows each pose target exactly — and what the occupant
//! would feel compared with the vehicle's motion scaled as the cueings
//! scale it (their default force scale, 0.045; `--scale S` to change it).
//! Prints a Markdown table.
//!
//! The cueings' parameters are their defaults (the "car" preset's), or:
//! `--classical-scale S` the classical washout's force scale (0.045),
//! `--tilt-lp W` its tilt low-pass corner (rad/s; 15), `--tilt-zeta Z` its
//! damping (0.7), `--translation-gain G` its translation gain (0.3),
//! `--translation-hp W` its translation high-pass corner (rad/s; 4),
//! `--optimal-scale S` the optimal cueing's force scale (0.045).
//!
//! `cargo run --release -p mpscript-cueing --example compare [-- FLAGS]`

use cueing::evaluate::{run, samples, Figures, Settings};
use cueing::maneuver::Maneuver;
use cueing::preview::Preview;
use cueing::{ClassicalWashout, OptimalCueing, OptimalParams};

fn main() {
    let mut args = std::env::args().skip(1);
    let mut p = OptimalParams {
        // Offline: the solver has the time it needs (the time per update
        // is the benchmark's).
        solver_time_limit_s: f64::INFINITY,
        ..OptimalParams::default()
    };
    let mut classical = p.washout;
    let mut scale = p.force_scale;
    while let Some(a) = args.next() {
        match (a.as_str(), args.next().map(|v| v.parse::<f64>())) {
            ("--scale", Some(Ok(v))) if v > 0.0 => scale = v,
            ("--classical-scale", Some(Ok(v))) if v > 0.0 => classical.force_scale = v,
            ("--tilt-lp", Some(Ok(v))) if v > 0.0 => classical.tilt_lp_rad_s = v,
            ("--tilt-zeta", Some(Ok(v))) if v > 0.0 => classical.tilt_zeta = v,
            ("--translation-gain", Some(Ok(v))) if v >= 0.0 => classical.translation_gain = [v; 3],
            ("--translation-hp", Some(Ok(v))) if v > 0.0 => classical.translation_hp_rad_s = v,
            ("--optimal-scale", Some(Ok(v))) if v > 0.0 => p.force_scale = v,
            _ => {
                eprintln!("usage: compare [--scale S] [--classical-scale S] [--tilt-lp W] [--tilt-zeta Z] [--translation-gain G] [--translation-hp W] [--optimal-scale S] (S > 0: the vehicle's scale the platform is compared with, the classical washout's and the optimal cueing's force scales; W rad/s)");
                std::process::exit(2);
            }
        }
    }
    let s = Settings {
        vehicle_scale: scale,
        ..Settings::default()
    };
    let ws = &p.washout.workspace;
    println!(
        "vehicle scale {scale}; classical force scale {}, tilt low-pass {} rad/s at damping {}, translation gain {}, translation high-pass {} rad/s; optimal force scale {}",
        classical.force_scale,
        classical.tilt_lp_rad_s,
        classical.tilt_zeta,
        classical.translation_gain[0],
        classical.translation_hp_rad_s,
        p.force_scale
    );
    println!("perceived specific force x and y (otolith), angular velocity (canal)\n");
    println!("| maneuver | cueing | correlation | RMSE (m/s²) | delay (ms) | false cues: force / rotation | tilt rate max (°/s) | workspace use | rate RMSE (°/s) |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for m in [Maneuver::Brake, Maneuver::Slalom, Maneuver::Lap] {
        let mut w = ClassicalWashout::new(classical, s.rate_hz);
        let c = Figures::of(&run(m, |v| w.step(v), &s), ws, &s);
        let drive = Preview::new(samples(m, &s));
        let mut w = ClassicalWashout::new(classical, s.rate_hz).with_preview(&drive);
        let ca = Figures::of(&run(m, |v| w.step(v), &s), ws, &s);
        let mut o = OptimalCueing::new(p, s.rate_hz).expect("valid parameters");
        let f = Figures::of(&run(m, |v| o.step(v), &s), ws, &s);
        let mut ahead = OptimalCueing::new(p, s.rate_hz)
            .expect("valid parameters")
            .with_preview(drive);
        let a = Figures::of(&run(m, |v| ahead.step(v), &s), ws, &s);
        for (name, x) in [
            ("classical", &c),
            ("classical, the drive ahead", &ca),
            ("optimal", &f),
            ("optimal, the drive ahead", &a),
        ] {
            println!(
                "| {} | {name} | {:.2} | {:.3} | {:.0} | {} / {} | {:.2} | {:.0} % | {:.2} |",
                m.name(),
                x.force_correlation,
                x.force_rmse,
                1000.0 * x.force_delay_s,
                x.false_force_cues,
                x.false_rotation_cues,
                x.tilt_rate_max_deg_s,
                100.0 * x.workspace_use,
                x.rate_rmse.to_degrees(),
            );
        }
        println!(
            "| {} | optimal vs classical | | {:+.1} % (the drive ahead, each: {:+.1} %) | | | | | |",
            m.name(),
            100.0 * (f.force_rmse / c.force_rmse - 1.0),
            100.0 * (a.force_rmse / ca.force_rmse - 1.0),
        );
        if o.fallbacks() > 0 {
            eprintln!("{}: {} fallbacks", m.name(), o.fallbacks());
        }
    }
}

//! The gain sets of the robot description against what bounds them: the
//! loaded modes and their margins against a delay of the drivers' PD law
//! (`Dynamics::linearise`, `Linearisation::delay_margins`), the platform's
//! stiffness, the current the PD takes for a joint error and for one
//! encoder count, and the joint error that fills the feedback's headroom.
//!
//! `cargo run --release -p mpscript-engine --example gain_margins [-- PAYLOAD_KG [KP,KD ...]]`
//!
//! Without gains on the command line: every `[gains.NAME]` set of the
//! embedded description.

use engine::dynamics::Dynamics;
use engine::robot::RobotModel;
use std::f64::consts::TAU;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let payload: f64 = args.first().map_or(1.2, |a| a.parse().expect("PAYLOAD_KG"));
    let model = RobotModel::default_model().with_payload(payload);
    let mut sets: Vec<(String, f64, f64)> = model
        .gain_sets
        .iter()
        .map(|(n, g)| (n.clone(), g.kp, g.kd))
        .collect();
    if args.len() > 1 {
        sets = args[1..]
            .iter()
            .map(|a| {
                let (p, d) = a.split_once(',').expect("KP,KD");
                (a.clone(), p.parse().expect("KP"), d.parse().expect("KD"))
            })
            .collect();
    }
    let act = model.actuator;
    let ktg = act.torque_per_amp();
    let count = TAU / (act.encoder_counts_per_turn * act.gear); // rad at the joint
    let count_rate = count * act.driver_rate_hz; // one count over one driver sample
    let ff_share = model.control.feedforward_share;
    let headroom = (1.0 - ff_share) * act.current_limit; // A left to the feedback
    let d = Dynamics::new(&model);
    println!(
        "payload {payload} kg; one encoder count {:.3e} rad at the joint, {:.3} rad/s over one {} kHz sample; feedback headroom {headroom:.1} A ({:.0} % of {} A)",
        count,
        count_rate,
        act.driver_rate_hz / 1e3,
        (1.0 - ff_share) * 100.0,
        act.current_limit
    );
    for (name, kp, kd) in sets {
        let lin = d.linearise(&[0.0; 6], kp, kd).expect("home reachable");
        let modes = lin.modes();
        let margins = lin.delay_margins();
        let worst = margins
            .iter()
            .min_by(|a, b| a.delay.total_cmp(&b.delay))
            .expect("six modes");
        let k = lin.stiffness;
        println!("\n{name}: kp {kp} N·m/rad, kd {kd} N·m·s/rad");
        println!(
            "  loaded stiffness x {:.0} N/m, y {:.0} N/m, z {:.0} N/m, roll {:.1} pitch {:.1} yaw {:.1} N·m/rad; sag z {:.3} mm",
            k[(0, 0)],
            k[(1, 1)],
            k[(2, 2)],
            k[(3, 3)],
            k[(4, 4)],
            k[(5, 5)],
            lin.sag()[2] * 1e3
        );
        for (m, dm) in modes.iter().zip(margins.iter()) {
            let axis = m
                .shape
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
                .map_or(0, |(i, _)| i);
            println!(
                "  mode {:6.2} Hz  ζ {:.3}  ({}) crossover {:6.2} Hz, phase margin {:5.1}°, delay margin {:7.3} ms",
                m.frequency_hz,
                m.zeta,
                ["x", "y", "z", "roll", "pitch", "yaw"][axis],
                dm.crossover_hz,
                dm.phase_margin_deg,
                dm.delay * 1e3
            );
        }
        println!(
            "  smallest delay margin {:.3} ms ({:.0} driver samples); PD current per encoder count: kp {:.4} A, kd {:.3} A; joint error filling the {headroom:.1} A headroom {:.2}°",
            worst.delay * 1e3,
            worst.delay * act.driver_rate_hz,
            kp * count / ktg,
            kd * count_rate / ktg,
            (headroom * ktg / kp).to_degrees()
        );
    }
}

//! The reduced-coordinate engine against the rapier engine: the same
//! machine from the same description, integrated two independent ways —
//! rapier's multibodies with impulse loop closures, and the chain's six
//! reduced coordinates with the engine's IK and Lagrangian dynamics.
//! Static sag, energy and power balance, mirror symmetry, B1 (shortened)
//! under `pd` and `full` through the engine's controller, and the loaded
//! x–pitch mode.

// Per-axis loops over parallel fixed-size arrays read best as index loops.
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use engine::backend::{Backend, BackendState, JointCommand};
use engine::control::ControlMode;
use engine::log::{TickFlags, TickRecord};
use engine::motion::{CircleSpec, Motion, SineSpec};
use engine::robot::{RobotModel, NJ};
use nalgebra::{SVector, Vector3};
use sim::{MotorMode, SimConfig, SimEngine};
use std::f64::consts::TAU;
use std::sync::Arc;

/// The simulator of every test here on `engine`, with the description's
/// gravity; rapier with the drivers' law explicit, as the reduced engine
/// integrates it.
fn config(model: &RobotModel, engine: SimEngine) -> SimConfig {
    SimConfig {
        engine,
        gravity: model.gravity,
        motor_mode: MotorMode::Explicit,
        ..SimConfig::default()
    }
}

/// Mean true z offset from home (m) over the last 0.5 s of a 2.5 s hold of
/// the start joints with the model's gains.
fn sag(model: &RobotModel, engine: SimEngine) -> f64 {
    let mut sim = simulator(model, config(model, engine));
    let cmd = hold(model, sim.start_joints());
    let mut s = BackendState::default();
    let (mut dz, mut n) = (0.0, 0.0);
    for k in 0..2500 {
        sim.write(&cmd).unwrap();
        sim.read(&mut s).unwrap();
        if k >= 2000 {
            dz += s.true_pose.unwrap()[2] - model.home.position().z;
            n += 1.0;
        }
    }
    dz / n
}

#[test]
fn static_sag_agrees_with_rapier_within_one_percent() {
    let model = paper_robot().with_payload(1.2);
    let rapier = sag(&model, SimEngine::Rapier);
    let reduced = sag(&model, SimEngine::Reduced);
    let e = (reduced - rapier).abs() / rapier.abs();
    println!(
        "sag: reduced {:.4} mm, rapier {:.4} mm ({:.3} %)",
        reduced * 1e3,
        rapier * 1e3,
        e * 100.0
    );
    assert!(rapier < -5e-3, "the platform sags: {rapier} m");
    assert!(e < 0.01, "reduced {reduced} m vs rapier {rapier} m");
}

/// A reduced simulator started with a twist of the platform, no gravity,
/// the joints held by springs alone (the robot's kp, no kd: the drivers'
/// law at 10 kHz), `viscous` joint friction. Every tick for 2 s: the
/// energy (the mechanism's plus the springs' `½ kp (q_ref − q)²`) and the
/// work the friction has taken out so far.
fn oscillate(viscous: f64) -> (Vec<f64>, Vec<f64>, f64) {
    let model = paper_robot().with_payload(0.3);
    let cfg = SimConfig {
        engine: SimEngine::Reduced,
        gravity: 0.0,
        quantize_encoders: false,
        viscous: [viscous; 3],
        ..SimConfig::default()
    };
    let mut sim = simulator(&model, cfg);
    let q0 = sim.start_joints();
    let kp = model.gains.kp;
    let springs = JointCommand::track(q0, [0.0; NJ], kp, 0.0, model.actuator.current_limit);
    let r = sim.reduced_mut().unwrap();
    r.set_twist(
        &Vector3::new(0.03, -0.02, 0.04),
        &Vector3::new(0.3, -0.2, 0.25),
    );
    sim.refresh();
    let energy_of = |sim: &sim::SimBackend| {
        let (q, _) = sim.true_joints();
        let spring: f64 = (0..NJ).map(|j| 0.5 * kp * (q0[j] - q[j]).powi(2)).sum();
        sim.energy().unwrap().total() + spring
    };
    let (mut energy, mut dissipated) = (vec![energy_of(&sim)], vec![0.0]);
    let mut s = BackendState::default();
    let mut moved: f64 = 0.0;
    let mut prev_power = power(&sim, viscous);
    let mut work = 0.0;
    for _ in 0..2000 {
        sim.write(&springs).unwrap();
        sim.read(&mut s).unwrap();
        let p = power(&sim, viscous);
        // Trapezoidal rule over the period.
        work += 0.5 * (p + prev_power) * PERIOD;
        prev_power = p;
        energy.push(energy_of(&sim));
        dissipated.push(work);
        moved = moved.max((s.true_pose.unwrap()[2] - model.home.position().z).abs());
    }
    (energy, dissipated, moved)
}

/// Power the viscous friction takes out of the joints (W).
fn power(sim: &sim::SimBackend, viscous: f64) -> f64 {
    let (_, v) = sim.true_joints();
    v.iter().map(|w| viscous * w * w).sum()
}

#[test]
fn energy_is_conserved_without_damping_and_balanced_with_it() {
    let (energy, _, moved) = oscillate(0.0);
    let e0 = energy[0];
    let (lo, hi) = energy
        .iter()
        .fold((e0, e0), |(lo, hi), e| (lo.min(*e), hi.max(*e)));
    println!(
        "no damping: energy {e0:.6} J, range [{lo:.6}, {hi:.6}] J ({:.4} %); z moved {:.2} mm",
        (hi - lo) / e0 * 100.0,
        moved * 1e3
    );
    assert!(e0 > 1e-4 && moved > 1e-4);
    assert!((hi - lo) / e0 < 0.01, "energy drifted over [{lo}, {hi}] J");

    // With viscous friction: E(t) + ∫ Σ b q̇² dt = E(0).
    let (energy, dissipated, _) = oscillate(0.002);
    let e0 = energy[0];
    let lost = e0 - energy[energy.len() - 1];
    let worst = energy
        .iter()
        .zip(&dissipated)
        .map(|(e, w)| (e + w - e0).abs())
        .fold(0.0, f64::max);
    println!(
        "viscous 0.002 N·m·s/rad: {:.1} % of {e0:.6} J dissipated; balance off by {:.2e} J at worst ({:.3} % of the loss)",
        lost / e0 * 100.0,
        worst,
        worst / lost * 100.0
    );
    assert!(lost > 0.1 * e0, "the friction dissipates: {lost} of {e0} J");
    assert!(worst < 0.02 * lost, "power balance off by {worst} J");
}

#[test]
fn a_z_sine_moves_the_legs_mirror_symmetrically() {
    // A platform with its centre of mass on the axis.
    let mut model = paper_robot();
    model.platform.com.x = 0.0;
    model.platform.com.y = 0.0;
    let mut sim = simulator(
        &model,
        SimConfig {
            quantize_encoders: false,
            ..config(&model, SimEngine::Reduced)
        },
    );
    let q0 = sim.start_joints();
    let poses = |t: f64| {
        rel(
            &model,
            [0.0, 0.0, 0.015 * (TAU * 2.0 * t).sin(), 0.0, 0.0, 0.0],
        )
    };
    let (mut worst, mut swing, mut lateral): (f64, f64, f64) = (0.0, 0.0, 0.0);
    play(&mut sim, &poses, 1.0, |_, _, s| {
        let q = s.q;
        for k in 0..3 {
            let fl = q[k];
            let fr = if k == 0 { -q[3 + k] } else { q[3 + k] };
            let hl = if k == 0 { q[6 + k] } else { -q[6 + k] };
            let hr = -q[9 + k];
            for other in [fr, hl, hr] {
                worst = worst.max((fl - other).abs());
            }
        }
        swing = swing.max((q[2] - q0[2]).abs());
        let p = s.true_pose.unwrap();
        let h = model.home.coords();
        lateral = lateral.max((p[0] - h[0]).abs()).max((p[1] - h[1]).abs());
    });
    println!(
        "worst asymmetry {worst:.2e} rad over a knee swing of {swing:.3} rad; x, y within {:.2e} m",
        lateral
    );
    assert!(swing > 0.05);
    assert!(worst < 1e-6, "asymmetry {worst} rad");
    assert!(lateral < 1e-6, "the platform strayed {lateral} m sideways");
}

/// B1 shortened: per axis a 2 Hz sine (±20 mm, ±10°) of `per_axis` s with
/// B1's 0.5 s ramps, one axis after the other, each labelled by its axis.
fn b1_short(per_axis: f64) -> Motion {
    let mut m: Option<Motion> = None;
    for axis in 0..6 {
        let amplitude = if axis < 3 { 0.020 } else { 10f64.to_radians() };
        let s = Motion::sine(SineSpec {
            axis,
            amplitude,
            freq: 2.0,
            duration: per_axis,
            ramp: 0.5,
            ..SineSpec::default()
        });
        m = Some(match m {
            None => s,
            Some(m) => m.then(&s),
        });
    }
    m.unwrap()
}

/// Per axis, the RMS of true − previous target (over that axis's own
/// segment with [`Segments::PerAxis`], the report's layout for B1); and the
/// peak |current| of the run.
fn figures(recs: &[TickRecord], seg: Segments) -> ([f64; 6], f64) {
    let own = TickFlags::APPROACH | TickFlags::STOPPING | TickFlags::HOLD;
    let (mut sum, mut n) = ([0.0f64; 6], [0usize; 6]);
    let mut t0 = None;
    for w in recs.windows(2) {
        let (prev, r) = (&w[0], &w[1]);
        if r.flags.intersects(own) || prev.flags.intersects(own) {
            continue;
        }
        let start = *t0.get_or_insert(prev.t);
        match seg {
            Segments::PerAxis(per_axis) => {
                let axis = (((r.t - start) / per_axis) as usize).min(5);
                sum[axis] += (r.true_pose[axis] - prev.target[axis]).powi(2);
                n[axis] += 1;
            }
            Segments::Whole => {
                for axis in 0..6 {
                    sum[axis] += (r.true_pose[axis] - prev.target[axis]).powi(2);
                    n[axis] += 1;
                }
            }
        }
    }
    let peak = recs
        .iter()
        .flat_map(|r| r.current.iter())
        .fold(0.0f64, |m, i| m.max(i.abs()));
    (
        std::array::from_fn(|a| (sum[a] / n[a].max(1) as f64).sqrt()),
        peak,
    )
}

/// B2 shortened: the circle and wobble (radius 30 mm, 15°, 2 Hz, clockwise
/// both) for 3 rounds with 0.5 s ramps instead of 20 with 1 s. 2.5 s.
fn b2_short() -> Motion {
    Motion::prim(CircleSpec {
        radius: 0.030,
        angle: 15f64.to_radians(),
        freq: 2.0,
        rounds: 3.0,
        translate: 1.0,
        rotate: 1.0,
        ramp: 0.5,
    })
}

/// B3 shortened: the 10 Hz sine of ±10 mm along z for 1 s (0.1 s ramps,
/// the script's default) instead of 3 s.
fn b3_short() -> Motion {
    Motion::sine(SineSpec {
        axis: 2,
        amplitude: 0.010,
        freq: 10.0,
        duration: 1.0,
        ramp: 0.1,
        ..SineSpec::default()
    })
}

/// The identification rehearsal's excitation (`stdlib/ident.rhai`'s
/// `multisine`: two sines per axis, 0.5–3.1 Hz, all six axes at once)
/// shortened to 4 s with its 1 s ramps instead of 20 s.
fn excitation_short() -> Motion {
    let parts: [(usize, f64, f64); 12] = [
        (0, 12.0, 0.8),
        (0, 6.0, 2.3),
        (1, 12.0, 0.9),
        (1, 6.0, 2.7),
        (2, 10.0, 1.1),
        (2, 5.0, 3.1),
        (3, 6.0, 0.6),
        (3, 3.0, 1.9),
        (4, 6.0, 0.7),
        (4, 3.0, 2.1),
        (5, 6.0, 0.5),
        (5, 3.0, 1.7),
    ];
    let mut m: Option<Motion> = None;
    for (axis, amplitude, freq) in parts {
        let amplitude = if axis < 3 {
            amplitude * 1e-3
        } else {
            amplitude.to_radians()
        };
        let s = Motion::sine(SineSpec {
            axis,
            amplitude,
            freq,
            duration: 4.0,
            ramp: 1.0,
            ..SineSpec::default()
        });
        m = Some(match m {
            None => s,
            Some(m) => Motion::Sum(Arc::new(m), Arc::new(s)),
        });
    }
    m.unwrap()
}

/// How a run's ticks are split into the per-axis RMSE: B1 each axis over
/// its own segment, the others every axis over the whole motion.
#[derive(Clone, Copy)]
enum Segments {
    /// One segment of this length (s) per axis, in axis order.
    PerAxis(f64),
    /// The whole motion for every axis.
    Whole,
}

/// The reduced engine against rapier on `motion` under `mode`: per-axis
/// RMSE within 3 % of rapier's or 0.02 mm / 0.01°, whichever is larger;
/// the peak current within 2 %. Rapier runs the drivers' law explicitly
/// at every substep ([`MotorMode::Explicit`]), the law the reduced engine
/// integrates. Under `full`, where what is left is a few hundredths of a
/// millimetre, rapier's two integrations of the same law (explicit, and its
/// implicit motor) differ from each other by up to 0.035 mm / 0.011°, more
/// than the bound: there the reduced engine must lie within the bound of
/// the range the two span.
fn agrees(name: &str, model: &RobotModel, motion: &Motion, mode: ControlMode, seg: Segments) {
    agrees_on(name, model, motion, mode, seg, |engine| {
        config(model, engine)
    });
}

/// [`agrees`] with the simulator's configuration of each engine from `cfg`.
fn agrees_on(
    name: &str,
    model: &RobotModel,
    motion: &Motion,
    mode: ControlMode,
    seg: Segments,
    cfg: impl Fn(SimEngine) -> SimConfig,
) {
    let on = |config: SimConfig| {
        let mut sim = simulator(model, config);
        figures(&controlled(model, &mut sim, motion, mode), seg)
    };
    let (rapier, peak_rapier) = on(cfg(SimEngine::Rapier));
    let (reduced, peak_reduced) = on(cfg(SimEngine::Reduced));
    // Rapier's spread: its implicit motor beside its explicit law (`full`).
    let implicit = (mode == ControlMode::Full).then(|| {
        on(SimConfig {
            motor_mode: MotorMode::Implicit,
            ..cfg(SimEngine::Rapier)
        })
        .0
    });
    let unit = |a: usize| if a < 3 { 1e3 } else { 1f64.to_degrees() };
    for a in 0..6 {
        println!(
            "{name} {mode} {}: reduced {:.4}, rapier {:.4} ({:+.2} %){}",
            engine::pose::AXES[a],
            reduced[a] * unit(a),
            rapier[a] * unit(a),
            (reduced[a] / rapier[a] - 1.0) * 100.0,
            implicit.map_or(String::new(), |i| format!(
                ", rapier's implicit motor {:.4}",
                i[a] * unit(a)
            ))
        );
    }
    println!(
        "{name} {mode} peak current: reduced {peak_reduced:.3} A, rapier {peak_rapier:.3} A ({:+.2} %)",
        (peak_reduced / peak_rapier - 1.0) * 100.0
    );
    for a in 0..6 {
        let floor = if a < 3 { 0.02e-3 } else { 0.01f64.to_radians() };
        let bound = (0.03 * rapier[a]).max(floor);
        let (lo, hi) = match implicit {
            Some(i) => (rapier[a].min(i[a]), rapier[a].max(i[a])),
            None => (rapier[a], rapier[a]),
        };
        assert!(
            reduced[a] >= lo - bound && reduced[a] <= hi + bound,
            "{name} {mode} {}: reduced {} vs rapier {lo}..{hi}",
            engine::pose::AXES[a],
            reduced[a],
        );
    }
    assert!(
        (peak_reduced - peak_rapier).abs() <= 0.02 * peak_rapier,
        "{name} {mode} peak current {peak_reduced} A vs {peak_rapier} A"
    );
}

/// B1 (1.5 s per axis) under `mode`, 1.2 kg.
fn b1_agrees(mode: ControlMode) {
    let per_axis = 1.5;
    let model = paper_robot().with_payload(1.2);
    agrees(
        "B1",
        &model,
        &b1_short(per_axis),
        mode,
        Segments::PerAxis(per_axis),
    );
}

#[test]
fn b1_under_pd_agrees_with_rapier() {
    b1_agrees(ControlMode::Pd);
}

#[test]
fn b1_under_gravity_agrees_with_rapier() {
    b1_agrees(ControlMode::Gravity);
}

#[test]
fn b1_under_full_agrees_with_rapier() {
    b1_agrees(ControlMode::Full);
}

/// B2 (3 rounds) under `mode`, 1.2 kg.
fn b2_agrees(mode: ControlMode) {
    let model = paper_robot().with_payload(1.2);
    agrees("B2", &model, &b2_short(), mode, Segments::Whole);
}

#[test]
fn b2_under_pd_agrees_with_rapier() {
    b2_agrees(ControlMode::Pd);
}

#[test]
fn b2_under_gravity_agrees_with_rapier() {
    b2_agrees(ControlMode::Gravity);
}

#[test]
fn b2_under_full_agrees_with_rapier() {
    b2_agrees(ControlMode::Full);
}

/// B3 (1 s of the 10 Hz sine) under `mode`, 0.3 kg as the paper ran it.
fn b3_agrees(mode: ControlMode) {
    let model = paper_robot().with_payload(0.3);
    agrees("B3", &model, &b3_short(), mode, Segments::Whole);
}

#[test]
fn b3_under_pd_agrees_with_rapier() {
    b3_agrees(ControlMode::Pd);
}

#[test]
fn b3_under_gravity_agrees_with_rapier() {
    b3_agrees(ControlMode::Gravity);
}

#[test]
fn b3_under_full_agrees_with_rapier() {
    b3_agrees(ControlMode::Full);
}

/// The identification excitation (4 s) under `mode` on the rehearsal's
/// machine (`docs/identify.md`): 1.0 kg with its centre of mass 15 mm off
/// in x, viscous 0.05 N·m·s/rad, Coulomb 0.02 N·m and armature 5e-4 kg·m²
/// on every joint — what the rehearsal identifies must be there in both
/// engines alike.
fn excitation_agrees(mode: ControlMode) {
    let mut model = paper_robot().with_payload(1.0);
    model.payload.com.x += 0.015;
    let joints = engine::robot::JointDynamics {
        viscous: [0.05; 3],
        coulomb: [0.02; 3],
        armature: [5e-4; 3],
    };
    agrees_on(
        "excitation",
        &model,
        &excitation_short(),
        mode,
        Segments::Whole,
        |engine| config(&model, engine).with_joints(&joints),
    );
}

#[test]
fn the_identification_excitation_under_pd_agrees_with_rapier() {
    excitation_agrees(ControlMode::Pd);
}

#[test]
fn the_identification_excitation_under_gravity_agrees_with_rapier() {
    excitation_agrees(ControlMode::Gravity);
}

#[test]
fn the_identification_excitation_under_full_agrees_with_rapier() {
    excitation_agrees(ControlMode::Full);
}

/// The loaded x–pitch mode by free decay: gravity on, 1.2 kg, robot gains,
/// the platform released from its sag with a push along the mode. Frequency
/// from the zero crossings of x about its mean, damping from successive peaks.
fn x_pitch_decay(engine: SimEngine) -> (f64, f64) {
    let model = paper_robot().with_payload(1.2);
    let mut sim = simulator(
        &model,
        SimConfig {
            quantize_encoders: false,
            ..config(&model, engine)
        },
    );
    let q0 = sim.start_joints();
    let cmd = hold(&model, q0);
    let mut s = BackendState::default();
    // Settle into the sag first.
    for _ in 0..3000 {
        sim.write(&cmd).unwrap();
    }
    // A push along x: a short force through the joints' feed-forward.
    let ktg = model.actuator.torque_per_amp();
    let jq = platform_jacobian(&model, &model.home, &q0);
    let mut kick = cmd;
    let f = SVector::<f64, 6>::from_column_slice(&[3.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let tau = jq * (jq.transpose() * jq).try_inverse().unwrap() * f;
    for j in 0..NJ {
        kick.i_ff[j] = tau[j] / ktg;
    }
    for _ in 0..20 {
        sim.write(&kick).unwrap();
    }
    let mut x = Vec::new();
    for _ in 0..4000 {
        sim.write(&cmd).unwrap();
        sim.read(&mut s).unwrap();
        x.push(s.true_pose.unwrap()[0]);
    }
    let mean = x[2000..].iter().sum::<f64>() / 2000.0;
    let x: Vec<f64> = x.iter().map(|v| v - mean).collect();
    let mut crossings = Vec::new();
    for i in 1..x.len() {
        if x[i - 1] < 0.0 && x[i] >= 0.0 {
            crossings.push((i - 1) as f64 + x[i - 1] / (x[i - 1] - x[i]));
        }
    }
    let f =
        (crossings.len() - 1) as f64 / ((crossings[crossings.len() - 1] - crossings[0]) * PERIOD);
    let mut peaks = Vec::new();
    for i in 1..x.len() - 1 {
        if x[i] > x[i - 1] && x[i] >= x[i + 1] && x[i] > 0.0 {
            peaks.push(x[i]);
        }
    }
    let n = (peaks.len() - 1).min(6);
    let delta = (peaks[0] / peaks[n]).ln() / n as f64;
    (f, delta / (TAU * TAU + delta * delta).sqrt())
}

#[test]
fn the_loaded_x_pitch_mode_agrees_with_rapier_within_one_percent() {
    let (f_rapier, z_rapier) = x_pitch_decay(SimEngine::Rapier);
    let (f_reduced, z_reduced) = x_pitch_decay(SimEngine::Reduced);
    let lin = {
        let model = paper_robot().with_payload(1.2);
        let (kp, kd) = (model.gains.kp, model.gains.kd);
        let lin = engine::dynamics::Dynamics::new(&model)
            .linearise(&[0.0; 6], kp, kd)
            .unwrap();
        *lin.modes()
            .iter()
            .max_by(|a, b| a.shape[0].abs().total_cmp(&b.shape[0].abs()))
            .unwrap()
    };
    println!(
        "x–pitch mode: reduced {f_reduced:.4} Hz ζ {z_reduced:.4}, rapier {f_rapier:.4} Hz ζ {z_rapier:.4}, linearised {:.4} Hz ζ {:.4}",
        lin.frequency_hz, lin.zeta
    );
    assert!((f_reduced - f_rapier).abs() < 0.01 * f_rapier);
    assert!((z_reduced - z_rapier).abs() < 0.01 * z_rapier.max(0.05));
}

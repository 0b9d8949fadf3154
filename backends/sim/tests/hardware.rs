//! The `hardware` profile on the simulator: the command path's latency as
//! the backend applies it, the belts' compliance in series with the
//! drivers' stiffness (the static sag grows by `(kp + k) / k`), the dead
//! band adding to it, and the profile's refusal on rapier.

mod common;

use common::*;
use engine::backend::{Backend, BackendState};
use engine::control::ControlMode;
use engine::log::{TickFlags, TickRecord};
use engine::motion::{CircleSpec, Hold, Motion, SineSpec};
use engine::robot::{RobotModel, NJ};
use sim::{ProfileError, SimConfig, SimEngine, SimProfile};

/// The description's `hardware` profile, with `edit` made to it.
fn hardware(model: &RobotModel, edit: impl Fn(&mut engine::robot::HardwareProfile)) -> SimConfig {
    let mut m = model.clone();
    edit(
        m.hardware
            .as_mut()
            .expect("the embedded description has [sim.hardware]"),
    );
    SimConfig {
        gravity: model.gravity,
        ..SimConfig::default()
    }
    .with_profile(&m, SimProfile::Hardware)
    .unwrap()
}

#[test]
fn the_drivers_apply_each_command_latency_ticks_late() {
    let model = paper_robot();
    for latency in [0u32, 1, 3] {
        let mut sim = simulator(&model, hardware(&model, |h| h.latency_ticks = latency));
        let q0 = sim.start_joints();
        let armed = *sim.applied();
        let mut written = Vec::new();
        for k in 0..8 {
            let mut cmd = hold(&model, q0);
            cmd.i_ff = [0.01 * k as f64; NJ];
            sim.write(&cmd).unwrap();
            written.push(cmd);
            let expect = if k >= latency as usize {
                written[k - latency as usize].i_ff[0]
            } else {
                armed.i_ff[0]
            };
            assert_eq!(sim.applied().i_ff[0], expect, "latency {latency}, tick {k}");
        }
    }
}

/// Mean true z offset from home (m) over the last 0.5 s of a 3 s hold of
/// the start joints under `pd` (no feed-forward).
fn sag(model: &RobotModel, config: SimConfig) -> f64 {
    let mut sim = simulator(model, config);
    let cmd = hold(model, sim.start_joints());
    let mut s = BackendState::default();
    let (mut dz, mut n) = (0.0, 0.0);
    for k in 0..3000 {
        sim.write(&cmd).unwrap();
        sim.read(&mut s).unwrap();
        if k >= 2500 {
            dz += s.true_pose.unwrap()[2] - model.home.position().z;
            n += 1.0;
        }
    }
    dz / n
}

#[test]
fn the_belts_soften_the_static_hold_as_springs_in_series() {
    let model = paper_robot().with_payload(1.2);
    let ideal = sag(
        &model,
        SimConfig {
            gravity: model.gravity,
            ..SimConfig::default()
        },
    );
    let k = model.hardware.unwrap().belt_stiffness;
    let kp = model.gains.kp;
    let rigid_band = sag(&model, hardware(&model, |h| h.backlash = 0.0));
    let expect = (kp + k) / k;
    let with_band = sag(&model, hardware(&model, |_| ()));
    println!(
        "sag: ideal {:.4} mm, hardware without backlash {:.4} mm (×{:.4}, springs in series ×{expect:.4}), with backlash {:.4} mm",
        ideal * 1e3,
        rigid_band * 1e3,
        rigid_band / ideal,
        with_band * 1e3
    );
    assert!(ideal < -5e-3);
    assert!(
        (rigid_band / ideal - expect).abs() < 0.005,
        "ratio {} vs {expect}",
        rigid_band / ideal
    );
    assert!(
        with_band < rigid_band - 1e-5,
        "the dead band adds to the sag"
    );
}

#[test]
fn rapier_and_a_description_without_the_table_refuse_the_profile() {
    let model = RobotModel::default_model();
    let rapier = SimConfig {
        engine: SimEngine::Rapier,
        ..SimConfig::default()
    };
    assert_eq!(
        rapier.with_profile(&model, SimProfile::Hardware),
        Err(ProfileError::NotOnRapier)
    );
    let mut bare = model.clone();
    bare.hardware = None;
    assert_eq!(
        SimConfig::default().with_profile(&bare, SimProfile::Hardware),
        Err(ProfileError::NoHardwareTable)
    );
    let ideal = SimConfig::default()
        .with_profile(&model, SimProfile::Ideal)
        .unwrap();
    assert_eq!(ideal.profile(), SimProfile::Ideal);
    assert_eq!(ideal, SimConfig::default());
}

/// The paper's benchmarks as the scripts play them (`stdlib/paper.rhai`),
/// each with its segments: B1's six 3 s sines (0.5 s ramps) between 2 s
/// holds, B2's 20 rounds of the circle (1 s ramps), B3's 3 s of 10 Hz
/// (0.1 s ramps), every one after the 2 s hold at home. Per axis, the
/// times `[t0, t1)` of its own segment.
fn benchmark(name: &str) -> (Motion, f64, [(f64, f64); 6]) {
    let hold = |d: f64| {
        Motion::prim(Hold {
            pose: Some([0.0; 6]),
            duration: d,
        })
    };
    match name {
        "B1" => {
            let mut m = hold(2.0);
            let mut seg = [(0.0, 0.0); 6];
            for (axis, s) in seg.iter_mut().enumerate() {
                let t0 = m.duration();
                let amplitude = if axis < 3 { 0.020 } else { 10f64.to_radians() };
                m = m
                    .then(&Motion::sine(SineSpec {
                        axis,
                        amplitude,
                        freq: 2.0,
                        duration: 3.0,
                        ramp: 0.5,
                        ..SineSpec::default()
                    }))
                    .then(&hold(2.0));
                *s = (t0, t0 + 3.0);
            }
            (m, 1.2, seg)
        }
        "B2" => {
            let c = CircleSpec {
                radius: 0.030,
                angle: 15f64.to_radians(),
                freq: 2.0,
                rounds: 20.0,
                translate: 1.0,
                rotate: 1.0,
                ramp: 1.0,
            };
            let d = c.duration();
            (hold(2.0).then(&Motion::prim(c)), 1.2, [(2.0, 2.0 + d); 6])
        }
        _ => {
            let s = Motion::sine(SineSpec {
                axis: 2,
                amplitude: 0.010,
                freq: 10.0,
                duration: 3.0,
                ramp: 0.1,
                ..SineSpec::default()
            });
            (hold(2.0).then(&s), 0.3, [(2.0, 5.0); 6])
        }
    }
}

/// Per axis the RMSE of target − true pose over its own segment (the
/// report's table, the same row's target), and the peak |current|.
fn table_row(recs: &[TickRecord], seg: &[(f64, f64); 6]) -> ([f64; 6], f64) {
    let own = TickFlags::APPROACH | TickFlags::STOPPING | TickFlags::HOLD;
    let (mut sum, mut n) = ([0.0f64; 6], [0usize; 6]);
    let t0 = recs
        .iter()
        .find(|r| !r.flags.intersects(own))
        .map_or(0.0, |r| r.t);
    for r in recs {
        for a in 0..6 {
            let t = r.t - t0;
            if !r.flags.intersects(own) && t >= seg[a].0 && t < seg[a].1 {
                sum[a] += (r.true_pose[a] - r.target[a]).powi(2);
                n[a] += 1;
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

/// The benchmarks under `ideal` and `hardware`, `pd` and `full`, robot
/// gains, with and without the command sent one latency ahead: the table
/// of docs/benchmarks.md, *The hardware profile*. A measurement, not a
/// check (`cargo test --release -p mpscript-sim --test hardware -- --ignored
/// --nocapture`); it asserts only that every run ended cleanly.
#[test]
#[ignore = "the benchmarks' table under the hardware profile: 60 s of motion per row"]
fn the_benchmarks_under_the_hardware_profile() {
    for name in ["B1", "B2", "B3"] {
        let (motion, kg, seg) = benchmark(name);
        let model = paper_robot().with_payload(kg);
        let hw = model.hardware.unwrap();
        // The controller told the friction `mpscript identify` would measure.
        let told = RobotModel {
            joints: hw.joints,
            ..model.clone()
        };
        let k = hw.belt_stiffness;
        for (profile, mode, ctl, lead, belt, what) in [
            (SimProfile::Ideal, ControlMode::Pd, &model, 0, 0.0, "—"),
            (SimProfile::Ideal, ControlMode::Full, &model, 0, 0.0, "—"),
            (SimProfile::Hardware, ControlMode::Pd, &model, 0, 0.0, "—"),
            (SimProfile::Hardware, ControlMode::Full, &model, 0, 0.0, "—"),
            (
                SimProfile::Hardware,
                ControlMode::Full,
                &told,
                0,
                0.0,
                "friction told",
            ),
            (
                SimProfile::Hardware,
                ControlMode::Full,
                &told,
                1,
                0.0,
                "+ one tick ahead",
            ),
            (
                SimProfile::Hardware,
                ControlMode::Full,
                &told,
                1,
                k,
                "+ belt wind-up",
            ),
        ] {
            let config = SimConfig {
                gravity: model.gravity,
                ..SimConfig::default()
            }
            .with_profile(&model, profile)
            .unwrap();
            let mut sim = simulator(&model, config);
            let recs = controlled_with(ctl, &mut sim, &motion, mode, lead, belt);
            let (rmse, peak) = table_row(&recs, &seg);
            println!(
                "| {name} | {} | `{mode}` | {what} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {peak:.2} |",
                profile.name(),
                rmse[0] * 1e3,
                rmse[1] * 1e3,
                rmse[2] * 1e3,
                rmse[3].to_degrees(),
                rmse[4].to_degrees(),
                rmse[5].to_degrees(),
            );
        }
    }
}

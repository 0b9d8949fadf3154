use super::*;
use crate::evaluate::{run, samples, Figures, Settings};
use crate::maneuver::{Maneuver, ManeuverRun};

const RATE: f64 = 100.0;
const DT: f64 = 1.0 / RATE;

/// Offline, the solver is given all the time it needs: the figures are the
/// algorithm's, not the machine's load.
fn offline() -> OptimalParams {
    OptimalParams {
        solver_time_limit_s: f64::INFINITY,
        ..OptimalParams::default()
    }
}

/// [`offline`] with a strong cue (force scale 0.15): the vehicle's
/// 8–12 m/s² at the tilt's limit, as the tests of the limits need.
fn strong() -> OptimalParams {
    OptimalParams {
        force_scale: 0.15,
        ..offline()
    }
}

/// Step `cue` at 100 Hz for `seconds` on `sample(t)` at 60 Hz.
fn drive(
    seconds: f64,
    mut cue: impl FnMut(Option<&VehicleState>) -> Target,
    mut sample: impl FnMut(f64) -> Option<VehicleState>,
) -> Vec<Target> {
    let mut next = 0.0;
    (0..(seconds * RATE) as usize)
        .map(|i| {
            let t = i as f64 * DT;
            let s = if t + 1e-9 >= next {
                next += 1.0 / 60.0;
                sample(t)
            } else {
                None
            };
            cue(s.as_ref())
        })
        .collect()
}

fn steady(fx: f64, fy: f64) -> impl FnMut(f64) -> Option<VehicleState> {
    move |t| {
        let mut s = VehicleState::at_rest(t);
        s.specific_force.x = fx;
        s.specific_force.y = fy;
        Some(s)
    }
}

/// Largest change per step of each axis.
fn max_steps(out: &[Target]) -> Target {
    let mut m = [0.0f64; 6];
    for w in out.windows(2) {
        for i in 0..6 {
            m[i] = m[i].max((w[1][i] - w[0][i]).abs());
        }
    }
    m
}

#[test]
fn a_sustained_braking_tilts_to_the_limit_at_the_tilt_rate_with_no_false_cue() {
    let mut cue = OptimalCueing::new(strong(), RATE).unwrap();
    let out = drive(15.0, |s| cue.step(s), steady(-12.0, 0.0));
    let end = out.last().unwrap();
    assert!((end[4] - 10.0).abs() < 0.05, "the tilt's limit: {end:?}");
    let fastest = max_steps(&out)[4] / DT;
    assert!(fastest <= 3.0 + 1e-6, "{fastest}°/s");
    // Felt forward or backward, the platform's specific force never
    // pushes forward (a false cue).
    let f = crate::evaluate::feel(&out, DT, &Settings::default()).f;
    let most = f.iter().map(|v| v.x).fold(f64::NEG_INFINITY, f64::max);
    assert!(most <= 0.17, "f_x up to {most} m/s²");
    assert!(f[1400].x < -1.6, "g·sin 10° at the end: {}", f[1400].x);
    assert!(out.iter().all(|p| p[0].abs() <= 20.0), "the workspace");
    assert_eq!(cue.fallbacks(), 0);
    assert_eq!(cue.solves(), out.len() as u64);
}

#[test]
fn the_lap_keeps_the_workspace_the_tilt_rate_and_the_engines_velocity_limit() {
    let mut p = offline();
    // A tight engine limit on translation speed: 40 mm/s.
    p.limits.velocity[..3].copy_from_slice(&[0.04; 3]);
    let mut cue = OptimalCueing::new(p, RATE).unwrap();
    let mut car = ManeuverRun::new(Maneuver::Lap);
    let out = drive(40.0, |s| cue.step(s), |_| Some(car.step(1.0 / 60.0)));
    for pose in &out {
        assert!(pose[..3].iter().all(|v| v.abs() <= 20.0), "{pose:?}");
        assert!(pose[3..].iter().all(|v| v.abs() <= 12.0), "{pose:?}");
    }
    let steps = max_steps(&out);
    for (i, s) in steps[..3].iter().enumerate() {
        assert!(s / DT <= 40.0 + 1e-3, "axis {i}: {} mm/s", s / DT);
    }
    assert!(
        steps[3] / DT <= 3.0 + 1e-6 && steps[4] / DT <= 3.0 + 1e-6,
        "{steps:?}"
    );
    assert!(steps[0] / DT > 20.0, "the limit is used: {steps:?}");
    assert_eq!(cue.fallbacks(), 0);
}

#[test]
fn a_failing_solver_falls_back_to_the_classical_washout_without_a_jump() {
    // One iteration never solves: every update falls back.
    let p = OptimalParams {
        solver_max_iter: 1,
        ..offline()
    };
    let mut cue = OptimalCueing::new(p, RATE).unwrap();
    let mut classical = ClassicalWashout::new(p.washout, RATE);
    let mut car = ManeuverRun::new(Maneuver::Brake);
    let mut both = Vec::new();
    drive(
        10.0,
        |s| {
            let o = cue.step(s);
            both.push((o, classical.step(s)));
            o
        },
        |_| Some(car.step(1.0 / 60.0)),
    );
    assert_eq!(cue.solves(), 0);
    assert_eq!(cue.fallbacks(), both.len() as u64);
    // After the blend (0.5 s) and the tilt's catching up, the classical
    // washout's output itself.
    for (o, c) in &both[300..] {
        for i in 0..6 {
            assert!((o[i] - c[i]).abs() < 1e-9, "{o:?} {c:?}");
        }
    }
    let out: Vec<Target> = both.iter().map(|(o, _)| *o).collect();
    let steps = max_steps(&out);
    assert!(
        steps[..3].iter().all(|v| *v < 0.5),
        "mm per step: {steps:?}"
    );
    assert!(
        steps[3..].iter().all(|v| *v < 0.1),
        "deg per step: {steps:?}"
    );
}

#[test]
fn a_pause_mid_corner_goes_to_neutral_and_resumes_without_a_jump() {
    let mut cue = OptimalCueing::new(strong(), RATE).unwrap();
    let mut turn = steady(-8.0, 8.0);
    let out = drive(
        20.0,
        |s| cue.step(s),
        |t| {
            let mut s = turn(t)?;
            s.flags.paused = (6.0..12.0).contains(&t);
            Some(s)
        },
    );
    let at = |t: f64| out[(t * RATE) as usize];
    assert!(at(5.9)[3] > 3.0 && at(5.9)[4] > 3.0, "{:?}", at(5.9));
    assert!(at(11.9).iter().all(|v| v.abs() < 1e-6), "{:?}", at(11.9));
    assert!(at(19.9)[3] > 3.0, "{:?}", at(19.9));
    let steps = max_steps(&out);
    assert!(
        steps[..3].iter().all(|v| *v < 0.5),
        "mm per step: {steps:?}"
    );
    assert!(
        steps[3..].iter().all(|v| *v < 0.1),
        "deg per step: {steps:?}"
    );
    assert!(
        steps[3] / DT <= 3.0 + 1e-6,
        "tilt rate {}°/s",
        steps[3] / DT
    );
    assert_eq!(cue.mode(), Mode::Active);
}

#[test]
fn silence_holds_then_returns_to_neutral() {
    let mut cue = OptimalCueing::new(offline(), RATE).unwrap();
    let mut turn = steady(0.0, 3.0);
    let out = drive(
        12.0,
        |s| cue.step(s),
        |t| if t < 6.0 { turn(t) } else { None },
    );
    let at = |t: f64| out[(t * RATE) as usize];
    assert_eq!(at(6.2), at(6.9), "held");
    assert!(at(11.9).iter().all(|v| v.abs() < 1e-6), "{:?}", at(11.9));
    assert!(max_steps(&out)[3] / DT <= 3.0 + 1e-6);
}

#[test]
fn bad_parameters_are_refused_with_their_name() {
    for (p, rate, name) in [
        (OptimalParams::default(), 50.0, "rate_hz"),
        (
            OptimalParams {
                r_accel: 0.0,
                ..OptimalParams::default()
            },
            100.0,
            "r_accel",
        ),
        (
            OptimalParams {
                blocks: [1, 1, 0, 3, 6, 8],
                ..OptimalParams::default()
            },
            100.0,
            "blocks",
        ),
    ] {
        let e = OptimalCueing::new(p, rate).err().expect("refused");
        assert!(e.to_string().contains(name), "{e}");
    }
}

/// The comparison of docs/cueing.md: on brake, slalom and lap, the vehicle
/// scaled as both cueings scale it (their default, the "car" preset's),
/// the optimal cueing is felt closer than the classical washout; both
/// correlate (≥ 0.8 classical, ≥ 0.9 optimal), the brake and the slalom
/// within 100 ms (the lap's corners are not: docs/cueing.md says why).
#[test]
fn the_optimal_cueing_is_felt_closer_than_the_classical_washout() {
    let p = offline();
    assert_eq!(p.force_scale, p.washout.force_scale, "one scale for both");
    let s = Settings {
        vehicle_scale: p.force_scale,
        ..Settings::default()
    };
    for m in [Maneuver::Brake, Maneuver::Slalom, Maneuver::Lap] {
        let mut w = ClassicalWashout::new(p.washout, s.rate_hz);
        let c = Figures::of(&run(m, |v| w.step(v), &s), &p.washout.workspace, &s);
        let mut o = OptimalCueing::new(p, s.rate_hz).unwrap();
        let f = Figures::of(&run(m, |v| o.step(v), &s), &p.washout.workspace, &s);
        assert!(c.force_correlation >= 0.8, "{m:?}: classical {c:?}");
        assert!(f.force_correlation >= 0.9, "{m:?}: optimal {f:?}");
        if m != Maneuver::Lap {
            assert!(c.force_delay_s <= 0.1 + 1e-9, "{m:?}: classical {c:?}");
            assert!(f.force_delay_s <= 0.1 + 1e-9, "{m:?}: optimal {f:?}");
        }
        assert!(c.tilt_rate_max_deg_s <= 3.0 + 1e-6, "{m:?}: {c:?}");
        assert_eq!(c.false_force_cues, 0, "{m:?}: classical {c:?}");
        assert_eq!(f.false_force_cues, 0, "{m:?}: optimal {f:?}");
        assert!(
            f.force_rmse <= 0.85 * c.force_rmse,
            "{m:?}: optimal {f:?}, classical {c:?}"
        );
        assert!(
            f.force_correlation > c.force_correlation,
            "{m:?}: {f:?} {c:?}"
        );
        assert!(f.tilt_rate_max_deg_s <= 3.0 + 1e-6, "{m:?}: {f:?}");
        assert!(f.workspace_use <= 1.0, "{m:?}: {f:?}");
        assert_eq!(o.fallbacks(), 0, "{m:?}");
        if m == Maneuver::Brake {
            assert_eq!(c.false_rotation_cues, 0, "{c:?}");
            assert_eq!(f.false_rotation_cues, 0, "{f:?}");
        }
    }
}

/// With the drive ahead (a recorded drive's [`Preview`]), the optimal
/// cueing tilts before the vehicle's change instead of after it: every
/// maneuver, the lap's corners included, within 100 ms either way, felt
/// closer than with the newest sample held, and at least 15 % closer than
/// the classical washout with the drive ahead too; no rotation felt alone,
/// the tilt within 3°/s; no false cue of force on the brake and the
/// slalom, and on the lap at most 0.1 % of its updates (where the tilt
/// sets off ahead of a change).
#[test]
fn the_drive_ahead_brings_the_laps_corners_within_100_ms() {
    let p = offline();
    let s = Settings {
        vehicle_scale: p.force_scale,
        ..Settings::default()
    };
    for m in [Maneuver::Brake, Maneuver::Slalom, Maneuver::Lap] {
        let mut held = OptimalCueing::new(p, s.rate_hz).unwrap();
        let f = Figures::of(&run(m, |v| held.step(v), &s), &p.washout.workspace, &s);
        let mut ahead = OptimalCueing::new(p, s.rate_hz)
            .unwrap()
            .with_preview(Preview::new(samples(m, &s)));
        let tr = run(m, |v| ahead.step(v), &s);
        let a = Figures::of(&tr, &p.washout.workspace, &s);
        let mut classical =
            ClassicalWashout::new(p.washout, s.rate_hz).with_preview(&Preview::new(samples(m, &s)));
        let c = Figures::of(&run(m, |v| classical.step(v), &s), &p.washout.workspace, &s);
        assert!(a.force_delay_s.abs() <= 0.1 + 1e-9, "{m:?}: {a:?}");
        assert!(a.force_rmse < f.force_rmse, "{m:?}: {a:?} against {f:?}");
        assert!(
            a.force_rmse <= 0.85 * c.force_rmse,
            "{m:?}: {a:?} against the classical {c:?}"
        );
        assert!(a.force_correlation >= 0.9, "{m:?}: {a:?}");
        assert_eq!(a.false_rotation_cues, 0, "{m:?}: {a:?}");
        assert!(a.tilt_rate_max_deg_s <= 3.0 + 1e-6, "{m:?}: {a:?}");
        assert!(a.workspace_use <= 1.0, "{m:?}: {a:?}");
        let share = a.false_force_cues as f64 / tr.t.len() as f64;
        match m {
            Maneuver::Lap => assert!(share <= 1e-3, "{a:?}"),
            _ => assert_eq!(a.false_force_cues, 0, "{m:?}: {a:?}"),
        }
        assert_eq!(ahead.fallbacks(), 0, "{m:?}");
    }
}

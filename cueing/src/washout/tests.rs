use super::*;
use crate::maneuver::{Maneuver, ManeuverRun};
use crate::vehicle::Flags;
use crate::vestibular::PlatformMotion;

const RATE: f64 = 100.0;
const DT: f64 = 1.0 / RATE;

/// Step a washout at 100 Hz for `seconds`, feeding `sample(t)` (a 60 Hz
/// stream: a sample at the first step after each 1/60 s).
fn run(
    p: WashoutParams,
    seconds: f64,
    mut sample: impl FnMut(f64) -> Option<VehicleState>,
) -> (Vec<Target>, Vec<Option<VehicleState>>, ClassicalWashout) {
    let mut w = ClassicalWashout::new(p, RATE);
    let mut out = Vec::new();
    let mut fed = Vec::new();
    let mut next = 0.0;
    for i in 0..(seconds * RATE) as usize {
        let t = i as f64 * DT;
        let s = if t + 1e-9 >= next {
            next += 1.0 / 60.0;
            sample(t)
        } else {
            None
        };
        out.push(w.step(s.as_ref()));
        fed.push(s);
    }
    (out, fed, w)
}

fn steady(fx: f64, fy: f64, wz: f64) -> impl FnMut(f64) -> Option<VehicleState> {
    move |t| {
        let mut s = VehicleState::at_rest(t);
        s.specific_force.x = fx;
        s.specific_force.y = fy;
        s.angular_velocity.z = wz;
        Some(s)
    }
}

/// The defaults with a strong cue (force scale 0.6, translation gain 0.1
/// to keep ±20 mm): the tilts of a 1.5 m/s² turn are several degrees,
/// what a mode change must not jump.
fn strong() -> WashoutParams {
    WashoutParams {
        force_scale: 0.6,
        translation_gain: [0.1; 3],
        ..Default::default()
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
fn a_sustained_braking_tilts_until_gravity_renders_it_at_the_tilt_rate() {
    let p = WashoutParams {
        force_scale: 1.0,
        translation_gain: [0.1; 3],
        ..Default::default()
    };
    let (out, _, w) = run(p, 20.0, steady(-1.5, 0.0, 0.0));
    let end = out.last().unwrap();
    let rendered = G * end[4].to_radians().sin();
    assert!(
        (rendered - 1.5).abs() < 0.01,
        "g·sin(pitch) = {rendered} m/s², pitch {}°",
        end[4]
    );
    // The tilt never turns faster than 3°/s (pitch is the tilt alone here).
    let fastest = max_steps(&out)[4] / DT;
    assert!(fastest <= 3.0 + 1e-9, "{fastest}°/s");
    // Reaching 8.8° at 3°/s takes ≈ 2.9 s: it is still short at 2.5 s.
    assert!(out[250][4] < 8.0, "{}", out[250][4]);
    // The translation has washed out to neutral.
    assert!(end[0].abs() < 0.05, "x = {} mm", end[0]);
    assert_eq!(w.mode(), Mode::Active);
}

#[test]
fn a_brake_maneuver_gives_no_false_cue_and_stays_in_the_workspace() {
    let mut car = ManeuverRun::new(Maneuver::Brake);
    let mut vehicle = Vec::new();
    let (out, fed, _) = run(WashoutParams::default(), 14.0, |_| {
        Some(car.step(1.0 / 60.0))
    });
    let mut last = VehicleState::at_rest(0.0);
    for s in &fed {
        if let Some(s) = s {
            last = *s;
        }
        vehicle.push(last.specific_force.x);
    }
    let mut motion = PlatformMotion::new(DT);
    let mut false_cues = 0;
    let mut strongest: f64 = 0.0;
    for (i, pose) in out.iter().enumerate() {
        if let Some((f, _)) = motion.step(*pose) {
            // The platform's f at the previous step, against the vehicle's there.
            let v = vehicle[i - 1];
            strongest = strongest.min(f.x);
            if f.x * v < 0.0 && f.x.abs() > 0.17 || (v.abs() < 0.17 && f.x > 0.17) {
                false_cues += 1;
            }
        }
    }
    assert_eq!(false_cues, 0);
    // 6 m/s² at the scale 0.045: 0.27 m/s², above the 0.17 m/s² threshold.
    assert!(strongest < -0.2, "the brake is felt: {strongest} m/s²");
    for pose in &out {
        assert!(pose[..3].iter().all(|v| v.abs() <= 20.0), "{pose:?}");
        assert!(pose[3..].iter().all(|v| v.abs() <= 12.0), "{pose:?}");
    }
}

#[test]
fn a_lap_stays_in_the_workspace_with_the_tilt_rate_kept() {
    let mut car = ManeuverRun::new(Maneuver::Lap);
    let (out, _, _) = run(WashoutParams::default(), 45.0, |_| {
        Some(car.step(1.0 / 60.0))
    });
    for pose in &out {
        assert!(pose[..3].iter().all(|v| v.abs() <= 20.0), "{pose:?}");
        assert!(pose[3..].iter().all(|v| v.abs() <= 12.0), "{pose:?}");
    }
    // Roll carries the tilt and the roll channel (ω_x = 0 on this flat lap).
    let fastest = max_steps(&out)[3] / DT;
    assert!(fastest <= 3.0 + 1e-9, "{fastest}°/s");
}

#[test]
fn stale_holds_then_returns_to_neutral_and_a_resume_ramps_in_without_a_jump() {
    // A left turn, silent from 6 s to 10 s, then again.
    let mut turn = steady(0.0, 1.5, 0.2);
    let (out, _, _) = run(strong(), 18.0, |t| {
        if (6.0..10.0).contains(&t) {
            None
        } else {
            turn(t)
        }
    });
    let at = |t: f64| out[(t * RATE) as usize];
    // Held: from 100 ms after the last sample to 1 s after it, nothing moves.
    assert_eq!(at(6.2), at(6.9));
    // Back to neutral after 1 s more, over ≥ 2 s.
    assert!(at(7.5)[3] < at(6.9)[3], "returning");
    assert!(
        at(9.9).iter().all(|v| v.abs() < 1e-6),
        "neutral: {:?}",
        at(9.9)
    );
    // Ramped in again, the roll toward the turn's tilt.
    assert!(at(17.9)[3] > 4.0, "{:?}", at(17.9));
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
        steps[3] / DT <= 3.0 + 1e-9,
        "tilt rate {}°/s",
        steps[3] / DT
    );
}

#[test]
fn a_pause_mid_corner_goes_to_neutral_and_nothing_jumps_on_unpause() {
    let mut turn = steady(-1.0, 1.5, 0.0);
    let (out, _, w) = run(strong(), 20.0, |t| {
        let mut s = turn(t)?;
        s.flags.paused = (6.0..12.0).contains(&t);
        Some(s)
    });
    let at = |t: f64| out[(t * RATE) as usize];
    assert!(at(5.9)[3] > 3.0 && at(5.9)[4] > 3.0, "{:?}", at(5.9));
    assert!(at(11.9).iter().all(|v| v.abs() < 1e-6), "{:?}", at(11.9));
    assert!(at(19.9)[3] > 3.0, "{:?}", at(19.9));
    let steps = max_steps(&out);
    assert!(steps.iter().all(|v| *v < 0.1), "{steps:?}");
    assert_eq!(w.mode(), Mode::Active);
}

#[test]
fn a_replay_and_a_spectator_view_move_nothing() {
    for flags in [
        Flags {
            replay: true,
            ..Flags::DRIVING
        },
        Flags {
            in_control: false,
            ..Flags::DRIVING
        },
    ] {
        let mut turn = steady(-3.0, 3.0, 0.5);
        let (out, _, w) = run(WashoutParams::default(), 3.0, |t| {
            let mut s = turn(t)?;
            s.flags = flags;
            Some(s)
        });
        assert!(out.iter().all(|p| p.iter().all(|v| *v == 0.0)), "{flags:?}");
        assert_eq!(w.mode(), Mode::Waiting);
    }
}

#[test]
fn a_spike_in_the_stream_moves_nothing_that_the_stream_alone_does_not() {
    let p = WashoutParams::default();
    let (clean, _, _) = run(p, 10.0, steady(-1.0, 0.0, 0.0));
    let mut n = 0;
    let (spiked, _, w) = run(p, 10.0, |t| {
        n += 1;
        let mut s = steady(-1.0, 0.0, 0.0)(t)?;
        if n == 200 {
            s.specific_force.x = 1e6;
            s.angular_velocity.z = -1e6;
        }
        Some(s)
    });
    assert_eq!(w.spikes(), 2);
    for (a, b) in clean.iter().zip(&spiked) {
        for i in 0..6 {
            assert!((a[i] - b[i]).abs() < 0.05, "{a:?} {b:?}");
        }
    }
}

#[test]
fn non_finite_samples_are_ignored_and_read_as_silence() {
    let (out, _, w) = run(WashoutParams::default(), 4.0, |t| {
        let mut s = steady(-1.0, 0.0, 0.0)(t)?;
        if t > 2.0 {
            s.specific_force.x = f64::NAN;
        }
        Some(s)
    });
    assert_eq!(w.mode(), Mode::Neutral);
    assert!(max_steps(&out).iter().all(|v| *v < 0.1));
}

/// A recorded drive's tilt is centred on each change: a 4 m/s² brake
/// (1.05° at the force scale) starting at 3 s has half its pitch at the
/// step, where a live cue has none, and every maneuver then feels within
/// 100 ms of the vehicle (the lap's corners included, 250 ms live), closer
/// than live, with no false cue on the brake and the tilt within 3°/s.
#[test]
fn the_drive_ahead_centres_the_tilt_on_each_change() {
    let braking = |t: f64| {
        let mut s = VehicleState::at_rest(t);
        s.specific_force.x = if t >= 3.0 { -4.0 } else { 0.0 };
        s
    };
    let drive: Vec<VehicleState> = (0..600).map(|k| braking(k as f64 / 60.0)).collect();
    let preview = Preview::new(drive.clone());
    let pitch_at_step = |ahead: bool| {
        let mut w = ClassicalWashout::new(WashoutParams::default(), RATE);
        if ahead {
            w = w.with_preview(&preview);
        }
        let mut next = 0;
        let mut pitch = 0.0;
        for i in 0..(3.0 * RATE) as usize {
            let t = i as f64 * DT;
            let s = (next < drive.len() && drive[next].t <= t + 1e-9).then(|| {
                next += 1;
                drive[next - 1]
            });
            pitch = w.step(s.as_ref())[4];
        }
        pitch
    };
    let full = (4.0 * 0.045 / G).asin().to_degrees();
    let (live, ahead) = (pitch_at_step(false), pitch_at_step(true));
    assert!(live.abs() < 0.05 * full, "live {live}°");
    assert!(
        (ahead - 0.5 * full).abs() < 0.1 * full,
        "ahead {ahead}° of {full}°"
    );

    use crate::evaluate::{run, samples, Figures, Settings};
    let p = WashoutParams::default();
    let s = Settings {
        vehicle_scale: p.force_scale,
        ..Settings::default()
    };
    for m in [Maneuver::Brake, Maneuver::Slalom, Maneuver::Lap] {
        let mut live = ClassicalWashout::new(p, s.rate_hz);
        let l = Figures::of(&run(m, |v| live.step(v), &s), &p.workspace, &s);
        let mut ahead =
            ClassicalWashout::new(p, s.rate_hz).with_preview(&Preview::new(samples(m, &s)));
        let a = Figures::of(&run(m, |v| ahead.step(v), &s), &p.workspace, &s);
        assert!(a.force_delay_s.abs() <= 0.1 + 1e-9, "{m:?}: {a:?}");
        assert!(a.force_rmse < l.force_rmse, "{m:?}: {a:?} against {l:?}");
        assert!(a.force_correlation >= 0.8, "{m:?}: {a:?}");
        assert!(a.tilt_rate_max_deg_s <= 3.0 + 1e-6, "{m:?}: {a:?}");
        assert!(a.workspace_use <= 1.0, "{m:?}: {a:?}");
        if m == Maneuver::Brake {
            assert_eq!(a.false_force_cues, 0, "{a:?}");
        }
    }
}

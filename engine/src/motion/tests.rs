//! Tests of motion values: closed forms and derivatives, resolution and joins.

// Tests compare several coordinate arrays index by index.
#![allow(clippy::needless_range_loop)]

use super::*;
use crate::pose::Pose;
use nalgebra::{Rotation3, Vector3};
use std::f64::consts::PI;
use std::sync::Arc;

const TOL: f64 = 1e-12;

/// Numerical derivative of `eval(t).p` and `eval(t).v` for cross-checks.
fn fd(m: &Motion, t: f64) -> (Coords, Coords) {
    let h = 1e-6;
    let (a, b) = (m.eval(t - h).unwrap(), m.eval(t + h).unwrap());
    (
        std::array::from_fn(|i| (b.p[i] - a.p[i]) / (2.0 * h)),
        std::array::from_fn(|i| (b.v[i] - a.v[i]) / (2.0 * h)),
    )
}

fn assert_derivatives(m: &Motion, ts: &[f64], tol: f64) {
    for &t in ts {
        let k = m.eval(t).unwrap();
        let (v, a) = fd(m, t);
        for i in 0..6 {
            assert!(
                (k.v[i] - v[i]).abs() < tol,
                "{m:?} v[{i}] at {t}: {} vs {}",
                k.v[i],
                v[i]
            );
            assert!(
                (k.a[i] - a[i]).abs() < tol * 100.0,
                "{m:?} a[{i}] at {t}: {} vs {}",
                k.a[i],
                a[i]
            );
        }
    }
}

#[test]
fn sine_matches_closed_form() {
    let s = SineSpec {
        axis: 0,
        amplitude: 0.02,
        freq: 2.0,
        phase: 0.0,
        duration: 3.0,
        ramp: 0.5,
        pivot: [0.0; 3],
    };
    let m = Motion::sine(s);
    for t in [0.5, 0.8, 1.3, 2.5, 1.0 + 1.0 / 3.0] {
        let w = 2.0 * PI * 2.0;
        let k = m.eval(t).unwrap();
        assert!((k.p[0] - 0.02 * (w * t).sin()).abs() < TOL);
        assert!((k.v[0] - 0.02 * w * (w * t).cos()).abs() < 1e-11);
        assert!((k.a[0] + 0.02 * w * w * (w * t).sin()).abs() < 1e-10);
        assert_eq!(&k.p[1..], &[0.0; 5]);
    }
    // Ramps: starts and ends at rest at home.
    for t in [0.0, 3.0] {
        let k = m.eval(t).unwrap();
        assert!(k.p[0].abs() < TOL && k.v[0].abs() < TOL && k.a[0].abs() < TOL);
    }
    // In the ramp: e(t)·A·sin ωt with the minimum-jerk envelope.
    let t = 0.2;
    let u: f64 = t / 0.5;
    let e = 10.0 * u.powi(3) - 15.0 * u.powi(4) + 6.0 * u.powi(5);
    assert!((m.eval(t).unwrap().p[0] - e * 0.02 * (4.0 * PI * t).sin()).abs() < TOL);
    assert_derivatives(&m, &[0.1, 0.3, 1.7, 2.7], 1e-6);
}

#[test]
fn pivoted_sine_keeps_pivot_fixed() {
    let c = [0.0, 0.0, 0.05];
    let m = Motion::sine(SineSpec {
        axis: 3,
        amplitude: 0.17,
        freq: 2.0,
        duration: 3.0,
        ramp: 0.5,
        pivot: c,
        ..SineSpec::default()
    });
    for t in [0.7, 1.1, 2.2] {
        let k = m.eval(t).unwrap();
        let th = 0.17 * (4.0 * PI * t).sin();
        let rc = Rotation3::from_axis_angle(&Vector3::x_axis(), th) * Vector3::from(c);
        let expect = Vector3::from(c) - rc;
        for i in 0..3 {
            assert!((k.p[i] - expect[i]).abs() < TOL);
        }
        assert!((k.p[3] - th).abs() < TOL);
        // The pivot point of the platform stays where it was.
        let pose = Pose::from_coords(k.p);
        assert!((pose.transform(&Vector3::from(c)) - Vector3::from(c)).norm() < 1e-15);
    }
    assert_derivatives(&m, &[0.3, 1.1, 2.9], 1e-6);
}

#[test]
fn about_with_three_angles_matches_finite_differences() {
    let c = [0.01, -0.02, 0.05];
    let inner = Motion::custom(
        2.0,
        Arc::new(|t: f64| {
            Ok([
                0.0,
                0.0,
                0.0,
                0.2 * t.sin(),
                0.3 * (2.0 * t).sin(),
                0.1 * t * t,
            ])
        }),
    );
    // Analytic inner for an exact comparison: use a sum of sines instead.
    let s = |axis, f: f64| {
        Motion::sine(SineSpec {
            axis,
            amplitude: 0.2,
            freq: f,
            duration: 2.0,
            ..SineSpec::default()
        })
    };
    let m = Motion::About(
        Arc::new(Motion::Sum(
            Arc::new(Motion::Sum(Arc::new(s(3, 0.7)), Arc::new(s(4, 1.1)))),
            Arc::new(s(5, 0.4)),
        )),
        c,
    );
    assert_derivatives(&m, &[0.2, 0.9, 1.6], 1e-6);
    assert!(inner.eval(1.0).is_ok());
}

#[test]
fn chirp_matches_closed_form() {
    let m = Motion::prim(ChirpSpec {
        axis: 1,
        amplitude: 0.005,
        f0: 1.0,
        f1: 5.0,
        duration: 4.0,
        ramp: 0.5,
    });
    for t in [0.6, 2.0, 3.3] {
        let phi = 2.0 * PI * (t + 0.5 * t * t);
        assert!((m.eval(t).unwrap().p[1] - 0.005 * phi.sin()).abs() < TOL);
    }
    assert_derivatives(&m, &[0.2, 1.0, 3.8], 1e-6);
}

#[test]
fn circle_matches_closed_form() {
    let spec = CircleSpec {
        radius: 0.03,
        angle: 15f64.to_radians(),
        freq: 2.0,
        rounds: 20.0,
        translate: 1.0,
        rotate: 1.0,
        ramp: 1.0,
    };
    let m = Motion::prim(spec.clone());
    assert!((m.duration() - 12.0).abs() < TOL);
    let w = 4.0 * PI;
    for t in [1.0, 2.3, 5.55, 10.9] {
        let k = m.eval(t).unwrap();
        let th = 15f64.to_radians();
        assert!((k.p[0] - 0.03 * (w * t).cos()).abs() < TOL);
        assert!((k.p[1] + 0.03 * (w * t).sin()).abs() < TOL);
        assert!((k.p[3] - th * (w * t).sin()).abs() < TOL);
        assert!((k.p[4] - th * (w * t).cos()).abs() < TOL);
        assert!(k.p[2].abs() < TOL && k.p[5].abs() < TOL);
    }
    let ccw = Motion::prim(CircleSpec {
        translate: -1.0,
        rotate: 0.0,
        ..spec
    });
    let k = ccw.eval(2.3).unwrap();
    assert!((k.p[1] - 0.03 * (w * 2.3).sin()).abs() < TOL);
    assert!(k.p[3].abs() < TOL && k.p[4].abs() < TOL);
    for t in [0.0, 12.0] {
        let k = m.eval(t).unwrap();
        assert!(k.p.iter().chain(&k.v).all(|x| x.abs() < TOL), "{k:?}");
    }
    assert_derivatives(&m, &[0.4, 3.3, 11.5], 1e-6);
}

#[test]
fn move_to_is_minimum_jerk() {
    let target = [0.01, 0.0, 0.02, 0.0, 0.1, 0.0];
    let m = Motion::prim(MoveTo {
        from: None,
        target,
        duration: 2.0,
    });
    for t in [0.0, 0.5, 1.0, 1.7, 2.0] {
        let u: f64 = t / 2.0;
        let s = 10.0 * u.powi(3) - 15.0 * u.powi(4) + 6.0 * u.powi(5);
        let k = m.eval(t).unwrap();
        for i in 0..6 {
            assert!((k.p[i] - target[i] * s).abs() < TOL);
        }
    }
    let e = m.end().unwrap();
    assert!(e.v.iter().chain(&e.a).all(|x| x.abs() < TOL));
    assert_derivatives(&m, &[0.3, 1.2], 1e-6);
    // Bound to a start, it starts there.
    let from = [0.0, 0.01, 0.0, 0.0, 0.0, 0.0];
    let r = m.resolve(&Kin::rest(from), &JoinConfig::default()).unwrap();
    assert_eq!(r.eval(0.0).unwrap().p, from);
    assert_eq!(r.eval(2.0).unwrap().p, target);
}

#[test]
fn monotone_waypoints_never_leave_the_range_of_their_neighbours() {
    // Random paths (a small LCG, reproducible), uneven segment times.
    let mut seed = 12345u64;
    let mut rnd = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut overshoot_cr = 0.0f64;
    for _ in 0..50 {
        let pts: Vec<(Coords, f64)> = (0..6)
            .map(|_| {
                // a coordinate may repeat (flat) or turn round
                let c: Coords = std::array::from_fn(|_| {
                    let r = rnd();
                    if r < 0.2 {
                        0.0
                    } else {
                        0.02 * (r - 0.5)
                    }
                });
                (c, 0.2 + rnd())
            })
            .collect();
        let shaped = |shape| {
            Motion::prim(Waypoints {
                from: Some([0.0; 6]),
                points: Arc::new(pts.clone()),
                shape,
            })
        };
        let (mono, cr) = (
            shaped(WaypointShape::Monotone),
            shaped(WaypointShape::CatmullRom),
        );
        let mut start = 0.0;
        let mut from: Coords = [0.0; 6];
        for (to, d) in &pts {
            for k in 0..=200 {
                let t = start + d * k as f64 / 200.0;
                let (pm, pc) = (mono.eval(t).unwrap().p, cr.eval(t).unwrap().p);
                for j in 0..6 {
                    let (lo, hi) = (from[j].min(to[j]), from[j].max(to[j]));
                    assert!(
                        pm[j] >= lo - 1e-12 && pm[j] <= hi + 1e-12,
                        "coordinate {j} at t = {t}: {} outside [{lo}, {hi}]",
                        pm[j]
                    );
                    overshoot_cr = overshoot_cr.max(lo - pc[j]).max(pc[j] - hi);
                }
            }
            start += d;
            from = *to;
        }
        assert_derivatives(&mono, &[0.1, start * 0.3, start * 0.7], 1e-6);
    }
    // The same paths through Catmull-Rom slopes do overshoot: the test
    // sees an overshoot when there is one.
    assert!(
        overshoot_cr > 1e-4,
        "Catmull-Rom overshoot {overshoot_cr} m"
    );
}

#[test]
fn step_hold_and_waypoints() {
    let target = [0.0, 0.0, 0.01, 0.0, 0.0, 0.0];
    let st = Motion::prim(Step { target, hold: 1.0 });
    let k = st.eval(0.0).unwrap();
    assert!(k.step && k.p == target);
    assert!(!st.eval(0.5).unwrap().step);
    let h = Motion::prim(Hold {
        pose: None,
        duration: 1.0,
    })
    .resolve(&Kin::rest(target), &JoinConfig::default())
    .unwrap();
    assert_eq!(h.eval(0.3).unwrap(), Kin::rest(target));

    let a = [0.01, 0.0, 0.0, 0.0, 0.0, 0.0];
    let b = [0.01, 0.01, 0.0, 0.0, 0.0, 0.0];
    let w = Motion::prim(Waypoints {
        from: None,
        points: Arc::new(vec![(a, 1.0), (b, 2.0)]),
        shape: WaypointShape::CatmullRom,
    });
    assert!((w.duration() - 3.0).abs() < TOL);
    assert!(w.eval(0.0).unwrap().p.iter().all(|x| x.abs() < TOL));
    let k1 = w.eval(1.0).unwrap();
    for i in 0..6 {
        assert!((k1.p[i] - a[i]).abs() < TOL);
    }
    // Passes through a with the Catmull-Rom velocity (b − home) / 3 s.
    assert!((k1.v[1] - 0.01 / 3.0).abs() < 1e-12 && (k1.v[0] - 0.01 / 3.0).abs() < 1e-12);
    let e = w.end().unwrap();
    assert!((0..6).all(|i| (e.p[i] - b[i]).abs() < TOL) && e.v.iter().all(|x| x.abs() < TOL));
    assert_derivatives(&w, &[0.5, 0.99, 1.01, 2.5], 1e-6);
}

#[test]
fn combinators() {
    let s = Motion::sine(SineSpec {
        axis: 2,
        amplitude: 0.01,
        freq: 1.0,
        duration: 2.0,
        ..SineSpec::default()
    });
    let base = |t: f64| 0.01 * (2.0 * PI * t).sin();
    let sc = Motion::Scale(Arc::new(s.clone()), 2.0);
    assert!((sc.eval(0.3).unwrap().p[2] - 2.0 * base(0.3)).abs() < TOL);
    let sp = Motion::Speed(Arc::new(s.clone()), 2.0);
    assert!((sp.duration() - 1.0).abs() < TOL);
    assert!((sp.eval(0.3).unwrap().p[2] - base(0.6)).abs() < TOL);
    assert_derivatives(&sp, &[0.2, 0.7], 1e-6);
    let rv = Motion::Reverse(Arc::new(s.clone()));
    assert!((rv.eval(0.3).unwrap().p[2] - base(1.7)).abs() < TOL);
    assert_derivatives(&rv, &[0.2, 0.7], 1e-6);
    let rp = Motion::Repeat(Arc::new(s.clone()), 3);
    assert!((rp.duration() - 6.0).abs() < TOL);
    assert!((rp.eval(4.3).unwrap().p[2] - base(0.3)).abs() < 1e-12);
    let x = Motion::sine(SineSpec {
        axis: 0,
        amplitude: 0.01,
        freq: 1.0,
        duration: 1.0,
        ..SineSpec::default()
    });
    let sum = Motion::Sum(Arc::new(s.clone()), Arc::new(x));
    let k = sum.eval(0.25).unwrap();
    assert!((k.p[0] - 0.01).abs() < TOL && (k.p[2] - 0.01).abs() < TOL);
    assert!((sum.duration() - 2.0).abs() < TOL);
    let l = Motion::Label(Arc::new(s.clone()), 7, "z".into());
    assert_eq!(l.eval(1.0).unwrap().label, 7);
}

#[test]
fn blend_is_smooth() {
    let a = Motion::prim(Hold {
        pose: Some([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]),
        duration: 2.0,
    });
    let b = Motion::sine(SineSpec {
        axis: 2,
        amplitude: 0.01,
        freq: 1.0,
        duration: 3.0,
        ..SineSpec::default()
    });
    let m = Motion::Blend(Arc::new(a), Arc::new(b), 1.0);
    assert!((m.duration() - 4.0).abs() < TOL);
    assert!((m.eval(0.5).unwrap().p[0] - 0.01).abs() < TOL);
    assert!((m.eval(2.5).unwrap().p[2] - 0.01 * (2.0 * PI * 1.5).sin()).abs() < TOL);
    assert_derivatives(&m, &[1.2, 1.5, 1.9], 1e-6);
}

#[test]
fn sequences_join_continuously() {
    let a = Motion::prim(MoveTo {
        from: None,
        target: [0.01, 0.0, 0.0, 0.0, 0.0, 0.0],
        duration: 1.0,
    });
    // b starts at home: resolving inserts a transition back.
    let b = Motion::sine(SineSpec {
        axis: 2,
        amplitude: 0.01,
        freq: 1.0,
        duration: 1.0,
        ..SineSpec::default()
    });
    let cfg = JoinConfig::default();
    let r = a.then(&b).resolve(&Kin::default(), &cfg).unwrap();
    let Motion::Seq(parts) = &r else { panic!() };
    assert_eq!(parts.len(), 3, "a transition is inserted");
    let d0 = parts[0].duration();
    let d1 = parts[1].duration();
    assert!(d1 >= cfg.min_duration);
    for tj in [d0, d0 + d1] {
        let (k0, k1) = (r.eval(tj - 1e-9).unwrap(), r.eval(tj + 1e-9).unwrap());
        for i in 0..6 {
            assert!((k0.p[i] - k1.p[i]).abs() < 1e-9);
            assert!((k0.v[i] - k1.v[i]).abs() < 1e-6);
        }
    }
    // A step is not smoothed.
    let st = Motion::prim(Step {
        target: [0.0, 0.0, 0.005, 0.0, 0.0, 0.0],
        hold: 1.0,
    });
    let r = a.then(&st).resolve(&Kin::default(), &cfg).unwrap();
    let Motion::Seq(parts) = &r else { panic!() };
    assert_eq!(parts.len(), 2);
}

#[test]
fn quintic_meets_both_states() {
    let from = Kin::new(
        [0.01, 0.0, 0.0, 0.0, 0.0, 0.1],
        [0.05, 0.0, 0.0, 0.0, 0.0, -0.2],
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    let to = Kin::new(
        [0.0, 0.02, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.03, 0.0, 0.0, 0.0, 0.0],
        [0.0; 6],
    );
    let m = transition(&from, &to, &JoinConfig::default()).unwrap();
    let (k0, k1) = (m.eval(0.0).unwrap(), m.end().unwrap());
    for i in 0..6 {
        assert!(
            (k0.p[i] - from.p[i]).abs() < TOL
                && (k0.v[i] - from.v[i]).abs() < TOL
                && (k0.a[i] - from.a[i]).abs() < 1e-9
        );
        assert!(
            (k1.p[i] - to.p[i]).abs() < TOL
                && (k1.v[i] - to.v[i]).abs() < 1e-11
                && (k1.a[i] - to.a[i]).abs() < 1e-9
        );
    }
    assert_derivatives(&m, &[0.05, 0.1], 1e-6);
}

#[test]
fn closure_derivatives_by_differences() {
    let m = Motion::custom(
        2.0,
        Arc::new(|t: f64| Ok([0.0, 0.0, 0.01 * t * t * t, 0.0, 0.0, 0.0])),
    );
    for t in [0.0, 0.5, 1.999, 2.0] {
        let k = m.eval(t).unwrap();
        assert!((k.p[2] - 0.01 * t * t * t).abs() < TOL);
        assert!((k.v[2] - 0.03 * t * t).abs() < 1e-7, "v at {t}: {}", k.v[2]);
        assert!((k.a[2] - 0.06 * t).abs() < 1e-3, "a at {t}: {}", k.a[2]);
    }
    let bad = Motion::custom(
        1.0,
        Arc::new(|t: f64| Ok([f64::NAN * t, 0.0, 0.0, 0.0, 0.0, 0.0])),
    );
    assert!(matches!(
        bad.eval(0.5),
        Err(MotionError::NotFinite { what: "pose", .. })
    ));
}

/// A primitive made outside the table: the combinators, the joins and the
/// messages take it through the trait alone.
#[test]
fn a_new_primitive_is_one_impl_of_the_trait() {
    /// z rising at 0.01 m/s from where it is bound.
    struct Rise {
        from: Option<Coords>,
        duration: f64,
    }
    impl Primitive for Rise {
        fn duration(&self) -> f64 {
            self.duration
        }
        fn name(&self) -> String {
            "rise".into()
        }
        fn eval(&self, t: f64) -> Result<Kin, MotionError> {
            let mut k = Kin::rest(self.from.unwrap_or_default());
            k.p[2] += 0.01 * t;
            k.v[2] = 0.01;
            Ok(k)
        }
        fn bind(&self, from: Coords) -> Option<Motion> {
            self.from.is_none().then(|| {
                Motion::prim(Rise {
                    from: Some(from),
                    duration: self.duration,
                })
            })
        }
    }
    let rise = Motion::prim(Rise {
        from: None,
        duration: 2.0,
    });
    assert_eq!(format!("{rise:?}"), "rise, 2.000 s");
    let start = Kin::rest([0.0, 0.0, 0.005, 0.0, 0.0, 0.0]);
    let r = rise.resolve(&start, &JoinConfig::default()).unwrap();
    assert!((r.eval(1.0).unwrap().p[2] - 0.015).abs() < TOL, "bound");

    // After a hold at rest, a join brings the platform up to its speed.
    let hold = Motion::prim(Hold {
        pose: Some([0.0; 6]),
        duration: 1.0,
    });
    let m = hold
        .then(&rise)
        .resolve(&Kin::default(), &JoinConfig::default());
    let Motion::Seq(parts) = &m.unwrap() else {
        panic!("not a sequence")
    };
    assert_eq!(parts.len(), 3, "{parts:?}");
    assert!(parts[1].describe().starts_with("join"), "{:?}", parts[1]);
    // The join ends where the new primitive starts (a quintic evaluated at
    // its end: within rounding).
    let (end, start) = (parts[1].end().unwrap(), parts[2].eval(0.0).unwrap());
    assert!((start.v[2] - 0.01).abs() < TOL, "{start:?}");
    assert!(states_meet(&end, &start, &JoinConfig::default()), "{end:?}");
    let fast = Motion::Speed(Arc::new(rise), 2.0);
    assert!((fast.duration() - 1.0).abs() < TOL);
    assert!((fast.eval(0.5).unwrap().v[2] - 0.02).abs() < TOL);
}

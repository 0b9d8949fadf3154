//! Tests of the dynamics against the physics they must obey: finite
//! differences of the IK, the power balance of the whole mechanism, the
//! Lagrange form from the energy, mirror symmetry, and the recovery of known
//! parameters by the regressor.

use super::*;
use crate::kinematics::{inverse_unchecked, jacobian};
use crate::pose::{euler_rate_matrix, Coords, Pose};
use crate::robot::{Joints, RobotModel, NJ};
use nalgebra::{DMatrix, DVector, SMatrix, SVector, Vector3};
use std::f64::consts::TAU;

fn model() -> RobotModel {
    RobotModel::default_model().with_payload(1.2)
}

/// A smooth multi-axis motion relative to home: per axis a sum of two
/// sines (amplitudes in m and rad, frequencies 0.7–4.3 Hz), its rates and
/// accelerations, from a small deterministic generator.
struct Smooth {
    amp: [[f64; 2]; 6],
    freq: [[f64; 2]; 6],
    phase: [[f64; 2]; 6],
}

impl Smooth {
    fn new(seed: u64) -> Smooth {
        let mut s = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut m = Smooth {
            amp: [[0.0; 2]; 6],
            freq: [[0.0; 2]; 6],
            phase: [[0.0; 2]; 6],
        };
        for ax in 0..6 {
            let scale = if ax < 3 { 0.012 } else { 0.08 };
            for k in 0..2 {
                m.amp[ax][k] = scale * (0.3 + next());
                m.freq[ax][k] = 0.7 + 3.6 * next();
                m.phase[ax][k] = TAU * next();
            }
        }
        m
    }

    /// (p, v, a) at time t.
    fn at(&self, t: f64) -> (Coords, Coords, Coords) {
        let (mut p, mut v, mut a) = ([0.0; 6], [0.0; 6], [0.0; 6]);
        for ax in 0..6 {
            for k in 0..2 {
                let w = TAU * self.freq[ax][k];
                let arg = w * t + self.phase[ax][k];
                let amp = self.amp[ax][k];
                p[ax] += amp * arg.sin();
                v[ax] += amp * w * arg.cos();
                a[ax] -= amp * w * w * arg.sin();
            }
        }
        (p, v, a)
    }
}

fn ik(m: &RobotModel, p: &Coords) -> Joints {
    inverse_unchecked(m, &Pose::from_relative(&m.home, *p)).unwrap()
}

fn dot(a: &Joints, b: &Joints) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[test]
fn joint_motion_matches_finite_differences_of_the_ik() {
    let m = model();
    let d = Dynamics::new(&m);
    let motion = Smooth::new(1);
    let mut worst_qd: f64 = 0.0;
    let mut worst_qdd: f64 = 0.0;
    for k in 0..20 {
        let t = 0.05 * k as f64;
        let (p, v, a) = motion.at(t);
        let jm = d.joint_motion(&p, &v, &a).unwrap();
        // The IK along the path p(t + s) = p + v s + a s²/2 (a quadratic
        // in the coordinates: its derivatives at s = 0 are exactly v, a).
        let path = |s: f64| -> Joints {
            let mut ps = p;
            for i in 0..6 {
                ps[i] += v[i] * s + 0.5 * a[i] * s * s;
            }
            ik(&m, &ps)
        };
        // Fourth-order central differences.
        let h = 2.5e-4;
        let (q2, q1, q0, qm1, qm2) = (path(2.0 * h), path(h), path(0.0), path(-h), path(-2.0 * h));
        let (mut nd, mut ndd, mut ed, mut edd) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for j in 0..NJ {
            let fd_v = (-q2[j] + 8.0 * q1[j] - 8.0 * qm1[j] + qm2[j]) / (12.0 * h);
            let fd_a =
                (-q2[j] + 16.0 * q1[j] - 30.0 * q0[j] + 16.0 * qm1[j] - qm2[j]) / (12.0 * h * h);
            assert_eq!(jm.q[j], q0[j]);
            nd = nd.max(fd_v.abs());
            ndd = ndd.max(fd_a.abs());
            ed = ed.max((jm.qd[j] - fd_v).abs());
            edd = edd.max((jm.qdd[j] - fd_a).abs());
        }
        worst_qd = worst_qd.max(ed / nd);
        worst_qdd = worst_qdd.max(edd / ndd);
    }
    println!("q̇ relative error {worst_qd:.2e}, q̈ relative error {worst_qdd:.2e}");
    assert!(worst_qd < 1e-8, "q̇ off by {worst_qd:e} (relative)");
    assert!(worst_qdd < 1e-8, "q̈ off by {worst_qdd:e} (relative)");
}

#[test]
fn joint_accelerations_need_the_centripetal_term() {
    // A steady rotation (no coordinate acceleration) still accelerates the
    // joints: q̈ = J̇q t, which a q̈ = Jq ṫ model would miss.
    let m = model();
    let d = Dynamics::new(&m);
    let jm = d
        .joint_motion(&[0.0; 6], &[0.25, 0.0, 0.0, 0.0, 0.0, 1.0], &[0.0; 6])
        .unwrap();
    let peak = jm.qdd.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    assert!(peak > 0.1, "q̈ = {:?}", jm.qdd);
}

#[test]
fn power_balance_along_a_random_smooth_motion() {
    // Σ τ·q̇ = d/dt (kinetic + potential), every term of the model at once.
    for seed in [2, 3] {
        let m = model();
        let d = Dynamics::new(&m);
        let motion = Smooth::new(seed);
        let energy = |t: f64| {
            let (p, v, _) = motion.at(t);
            d.energy(&p, &v).unwrap().total()
        };
        let mut worst: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for k in 0..100 {
            let t = 0.01 * k as f64;
            let (p, v, a) = motion.at(t);
            let tau = d.inverse_dynamics(&p, &v, &a).unwrap().tau;
            let qd = d.joint_motion(&p, &v, &a).unwrap().qd;
            let power = dot(&tau, &qd);
            let h = 1e-4;
            // Fourth-order central difference.
            let de = (-energy(t + 2.0 * h) + 8.0 * energy(t + h) - 8.0 * energy(t - h)
                + energy(t - 2.0 * h))
                / (12.0 * h);
            worst = worst.max((power - de).abs());
            scale = scale.max(power.abs());
        }
        println!(
            "seed {seed}: power balance residual {worst:.3e} W over a peak power of {scale:.3} W \
             ({:.2e} relative)",
            worst / scale
        );
        assert!(scale > 0.1, "the motion does work: {scale} W");
        assert!(worst < 1e-6 * scale, "residual {worst:e} W of {scale} W");
    }
}

#[test]
fn the_weight_is_carried_by_the_ball_joints_at_rest() {
    let m = model();
    let d = Dynamics::new(&m);
    for p in [[0.0; 6], [0.02, -0.01, 0.015, 0.1, -0.05, 0.15]] {
        let t = d.gravity(&p).unwrap();
        let total: Vector3<f64> = t.ball_force.iter().sum();
        let weight = m.carried_mass() * m.gravity;
        assert!(
            (total - Vector3::new(0.0, 0.0, weight)).norm() < 1e-9 * weight,
            "{total}"
        );
        // ... and the platform's moment about its centre of mass vanishes.
        let pose = Pose::from_relative(&m.home, p);
        let com = pose.transform(&d.carried().com);
        let mut moment = Vector3::zeros();
        for (leg, f) in m.legs.iter().zip(t.ball_force) {
            moment += (pose.transform(&leg.ball_in_platform) - com).cross(&f);
        }
        assert!(moment.norm() < 1e-9, "{moment}");
    }
}

#[test]
fn a_symmetric_motion_gives_mirrored_torques() {
    let mut m = model();
    m.platform.com.x = 0.0;
    m.platform.com.y = 0.0;
    let d = Dynamics::new(&m);
    let motion = Smooth::new(4);
    // Robot legs FL, FR, HL, HR. Left/right mirror (y → −y): HAA flips,
    // HFE and KFE stay; front/hind mirror (x → −x): HFE and KFE flip.
    let lr = [-1.0, 1.0, 1.0];
    let fh = [1.0, -1.0, -1.0];
    let mut checked = 0.0f64;
    for k in 0..20 {
        let t = 0.037 * k as f64;
        let (p, v, a) = motion.at(t);
        let keep = |c: Coords, axes: [usize; 3]| {
            let mut o = [0.0; 6];
            for ax in axes {
                o[ax] = c[ax];
            }
            o
        };
        // x, z, pitch: symmetric about the xz plane.
        let xz = [0, 2, 4];
        let tau = d
            .inverse_dynamics(&keep(p, xz), &keep(v, xz), &keep(a, xz))
            .unwrap()
            .tau;
        for (l, r) in [(0, 1), (2, 3)] {
            for j in 0..3 {
                let (tl, tr) = (tau[3 * l + j], tau[3 * r + j]);
                assert!(
                    (tr - lr[j] * tl).abs() < 1e-12,
                    "xz: leg {l} joint {j}: {tl} vs {tr}"
                );
                checked = checked.max(tl.abs());
            }
        }
        // y, z, roll: symmetric about the yz plane.
        let yz = [1, 2, 3];
        let tau = d
            .inverse_dynamics(&keep(p, yz), &keep(v, yz), &keep(a, yz))
            .unwrap()
            .tau;
        for (f, h) in [(0, 2), (1, 3)] {
            for j in 0..3 {
                let (tf, th) = (tau[3 * f + j], tau[3 * h + j]);
                assert!(
                    (th - fh[j] * tf).abs() < 1e-12,
                    "yz: leg {f} joint {j}: {tf} vs {th}"
                );
            }
        }
    }
    assert!(
        checked > 0.1,
        "torques of the size of the weight: {checked}"
    );
}

#[test]
fn lagrange_form_agrees_with_newton_euler() {
    let m = model();
    let d = Dynamics::new(&m);
    let motion = Smooth::new(5);
    for k in 0..10 {
        let (p, v, a) = motion.at(0.09 * k as f64);
        let pm = d.platform_motion(&p, &v, &a);
        let q = ik(&m, &p);
        let jq = jacobian(&m, &pm.pose, &q);
        let mm = d.mass_matrix_at(&pm, &q, &jq);
        assert!((mm - mm.transpose()).norm() < 1e-12 * mm.norm());
        assert!(mm.cholesky().is_some(), "M positive definite");
        let td = SVector::<f64, 6>::new(
            pm.acc.x,
            pm.acc.y,
            pm.acc.z,
            pm.omega_dot.x,
            pm.omega_dot.y,
            pm.omega_dot.z,
        );
        let h = d.bias_at(&pm, &q, &jq);
        let tau = d.torques_at(&pm, &q, &jq).tau;
        let lhs = mm * td + h;
        let rhs = d.project(&jq, &tau);
        assert!((lhs - rhs).norm() < 1e-9 * rhs.norm(), "{lhs} vs {rhs}");
        // The kinetic energy written from the bodies is ½ tᵀ M t.
        let t = SVector::<f64, 6>::from(pm.twist());
        let kin = d.energy(&p, &v).unwrap().kinetic;
        let quad = 0.5 * t.dot(&(mm * t));
        assert!(
            (kin - quad).abs() < 1e-12 * quad.max(1e-9),
            "{kin} vs {quad}"
        );
    }
}

#[test]
fn bias_matches_the_euler_lagrange_equations_of_the_energy() {
    // In pose coordinates p: K = ½ ṗᵀ Mp(p) ṗ with Mp = Tᵀ M T (T = ∂t/∂ṗ),
    // V(p) the potential. At p̈ = 0 the Euler–Lagrange equations read
    // Tᵀ Q = Ṁp ṗ − ½ ∂p(ṗᵀ Mp ṗ) + ∂p V, with Q the Newton–Euler
    // generalised force: M from the links' Jacobians, V from the bodies'
    // heights, both finite-differenced here.
    let m = model();
    let d = Dynamics::new(&m);
    let t_of = |p: &Coords| {
        let e = euler_rate_matrix(p[3], p[4], p[5]);
        let r = m.home.rotation();
        let mut t = SMatrix::<f64, 6, 6>::zeros();
        t.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        t.fixed_view_mut::<3, 3>(3, 3).copy_from(&(r * e));
        t
    };
    let mp = |p: &Coords| {
        let t = t_of(p);
        t.transpose() * d.mass_matrix(p).unwrap() * t
    };
    let motion = Smooth::new(6);
    for k in 0..6 {
        let (p, v, _) = motion.at(0.13 * k as f64);
        let vd = SVector::<f64, 6>::from(v);
        let q_gen = t_of(&p).transpose()
            * SVector::<f64, 6>::from(d.inverse_dynamics(&p, &v, &[0.0; 6]).unwrap().wrench);
        let h = 2.5e-4;
        let shifted = |dir: &Coords, s: f64| {
            let mut o = p;
            for i in 0..6 {
                o[i] += dir[i] * s;
            }
            o
        };
        let mdot = (mp(&shifted(&v, h)) - mp(&shifted(&v, -h))) / (2.0 * h);
        let mut grad_k = SVector::<f64, 6>::zeros();
        let mut grad_v = SVector::<f64, 6>::zeros();
        for i in 0..6 {
            let mut e = [0.0; 6];
            e[i] = 1.0;
            let (pp, pm) = (shifted(&e, h), shifted(&e, -h));
            grad_k[i] = 0.5 * (vd.dot(&(mp(&pp) * vd)) - vd.dot(&(mp(&pm) * vd))) / (2.0 * h);
            let pot = |x: &Coords| d.energy(x, &[0.0; 6]).unwrap().potential;
            grad_v[i] = (pot(&pp) - pot(&pm)) / (2.0 * h);
        }
        let el = mdot * vd - grad_k + grad_v;
        let err = (el - q_gen).norm();
        println!(
            "Euler–Lagrange vs Newton–Euler: {err:.2e} of {:.3}",
            q_gen.norm()
        );
        assert!(err < 1e-6 * q_gen.norm(), "{el} vs {q_gen}");
    }
}

#[test]
fn min_norm_distribution_is_the_least_current_and_saturation_is_flagged() {
    let m = model();
    let d = Dynamics::new(&m);
    let (p, v, a) = Smooth::new(7).at(0.3);
    let pm = d.platform_motion(&p, &v, &a);
    let q = ik(&m, &p);
    let jq = jacobian(&m, &pm.pose, &q);
    let t = d.torques_at(&pm, &q, &jq);
    assert!(!t.saturated && t.peak_current > 0.1);
    let i_max = t.current.iter().fold(0.0f64, |x, i| x.max(i.abs()));
    assert_eq!(i_max, t.peak_current);
    // Any internal force (Jqᵀ δ = 0) keeps the wrench and adds current.
    let tau = SVector::<f64, 12>::from(t.tau);
    let proj = SMatrix::<f64, 12, 12>::identity()
        - jq * (jq.transpose() * jq).try_inverse().unwrap() * jq.transpose();
    for k in 0..12 {
        let delta = proj * SVector::<f64, 12>::from_fn(|j, _| ((j * 7 + k * 3) % 5) as f64 - 2.0);
        let other = tau + delta * 0.1;
        assert!((jq.transpose() * (other - tau)).norm() < 1e-12);
        assert!(other.norm_squared() >= tau.norm_squared());
    }
    // 50 g of vertical acceleration needs far more than 12 A.
    let t = d
        .inverse_dynamics(&[0.0; 6], &[0.0; 6], &[0.0, 0.0, 500.0, 0.0, 0.0, 0.0])
        .unwrap();
    assert!(t.saturated && t.peak_current > m.actuator.current_limit);
}

/// The torques of the module's steps 2–5 as written: each leg's motion
/// and Newton–Euler with its inertia turned into the robot frame
/// ([`Dynamics::generalized_force`]), then `Jq (JqᵀJq)⁻¹ Q` by nalgebra's
/// Cholesky: the reference the per-tick [`Dynamics::torques_at`] must match.
fn torques_reference(
    d: &Dynamics,
    pm: &PlatformMotion,
    q: &Joints,
    jq: &SMatrix<f64, 12, 6>,
) -> (Joints, [Vector3<f64>; 4], [f64; 6]) {
    let (tau_free, wrench) = d.generalized_force(pm, q, jq);
    let tau = jq * (jq.transpose() * jq).cholesky().unwrap().solve(&wrench);
    let balls = [0, 1, 2, 3].map(|i| {
        let a_inv = jq.fixed_view::<3, 3>(3 * i, 0);
        a_inv.transpose() * (tau.fixed_rows::<3>(3 * i) - tau_free.fixed_rows::<3>(3 * i))
    });
    (tau.into(), balls, wrench.into())
}

/// Largest |a − b| over the largest |b|.
fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let err = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    err / scale
}

#[test]
fn per_tick_torques_match_the_reference_computation() {
    let mut worst: f64 = 0.0;
    for payload in [0.0, 1.2] {
        let m = RobotModel::default_model().with_payload(payload);
        let d = Dynamics::new(&m);
        for seed in 0..10 {
            let motion = Smooth::new(100 + seed);
            for k in 0..20 {
                // Rates and accelerations scaled apart from the pose: states
                // no single smooth path goes through, up to ~10 g and 30 rad/s².
                let (p, mut v, mut a) = motion.at(0.037 * k as f64);
                let (sv, sa) = (0.5 + 0.25 * (k % 7) as f64, 0.2 + 0.4 * (k % 5) as f64);
                v.iter_mut().for_each(|x| *x *= sv);
                a.iter_mut().for_each(|x| *x *= sa);
                let pm = d.platform_motion(&p, &v, &a);
                let q = ik(&m, &p);
                let jq = jacobian(&m, &pm.pose, &q);
                let fast = d.torques_at(&pm, &q, &jq);
                let (tau, balls, wrench) = torques_reference(&d, &pm, &q, &jq);
                let flat = |b: &[Vector3<f64>; 4]| -> Vec<f64> {
                    b.iter().flat_map(|f| [f.x, f.y, f.z]).collect()
                };
                for e in [
                    rel_err(&fast.tau, &tau),
                    rel_err(&fast.wrench, &wrench),
                    rel_err(&flat(&fast.ball_force), &flat(&balls)),
                ] {
                    worst = worst.max(e);
                }
                assert_eq!(fast.current, d.currents(&fast.tau));
            }
        }
    }
    println!("per-tick torques vs reference: worst relative error {worst:.2e}");
    assert!(worst < 1e-9, "off by {worst:e} (relative)");
}

/// Torques of the motor on friction and rotor inertia.
fn friction_torques(theta: &Theta, jm: &JointMotion, eps: f64) -> Joints {
    let mut tau = [0.0; NJ];
    for j in 0..NJ {
        let k = j % 3;
        tau[j] = theta.viscous[k] * jm.qd[j]
            + theta.coulomb[k] * regressor::smooth_sign(jm.qd[j], eps)
            + theta.armature[k] * jm.qdd[j];
    }
    tau
}

#[test]
fn regressor_recovers_known_parameters_from_exact_data() {
    // The "machine": a 1.0 kg payload 15 mm off centre, with joint friction
    // and armature. The fit knows only the bare description.
    let mut truth_model = RobotModel::default_model().with_payload(1.0);
    truth_model.payload.com += Vector3::new(0.015, -0.008, 0.004);
    let truth = Dynamics::new(&truth_model);
    let mut theta = Theta::of(&truth);
    theta.viscous = [0.05, 0.04, 0.06];
    theta.coulomb = [0.02, 0.025, 0.015];
    theta.armature = [5e-4, 4e-4, 6e-4];
    theta.check(1e-9).unwrap();
    let eps = 0.05;
    let fit = Dynamics::new(&RobotModel::default_model());
    let motion = Smooth::new(8);
    let n = 300;
    let mut a_mat = DMatrix::<f64>::zeros(6 * n, N_THETA);
    let mut b_vec = DVector::<f64>::zeros(6 * n);
    for k in 0..n {
        let (p, v, a) = motion.at(0.01 * k as f64);
        let jm = truth.joint_motion(&p, &v, &a).unwrap();
        let rigid = truth.inverse_dynamics(&p, &v, &a).unwrap().tau;
        let fric = friction_torques(&theta, &jm, eps);
        // The joints also fight each other: an internal force that the
        // projection must remove.
        let pm = fit.platform_motion(&p, &v, &a);
        let jq = jacobian(&truth_model, &pm.pose, &jm.q);
        let proj = SMatrix::<f64, 12, 12>::identity()
            - jq * (jq.transpose() * jq).try_inverse().unwrap() * jq.transpose();
        let fight = proj * SVector::<f64, 12>::from_fn(|j, _| ((j + k) % 4) as f64 - 1.5);
        let mut tau = [0.0; NJ];
        for j in 0..NJ {
            tau[j] = rigid[j] + fric[j] + 0.3 * fight[j];
        }
        let r = fit.regressor_at(&pm, &jm.q, &jm.qd, &jm.qdd, &jq, eps);
        // The joint-measured route gives the same regressor.
        let rj = fit.regressor_from_joints(&jm.q, &jm.qd, &jm.qdd, eps);
        assert!(
            (r.y - rj.y).norm() < 1e-7 * r.y.norm(),
            "{}",
            (r.y - rj.y).norm()
        );
        assert!((r.y0 - rj.y0).norm() < 1e-7 * r.y0.norm());
        let lhs = fit.project(&jq, &tau) - r.y0;
        a_mat.view_mut((6 * k, 0), (6, N_THETA)).copy_from(&r.y);
        b_vec.rows_mut(6 * k, 6).copy_from(&lhs);
    }
    let svd = a_mat.clone().svd(true, true);
    let cond = svd.singular_values.max() / svd.singular_values.min();
    let est = svd.solve(&b_vec, 1e-14).unwrap();
    let est = Theta::from_vector(&SVector::<f64, N_THETA>::from_column_slice(est.as_slice()));
    let (tv, ev) = (theta.to_vector(), est.to_vector());
    println!("condition number {cond:.3e}");
    for i in 0..N_THETA {
        let tol = 1e-6 * tv[i].abs().max(1e-3);
        println!("{:>14} {:+.9e} fit {:+.9e}", THETA_NAMES[i], tv[i], ev[i]);
        assert!(
            (ev[i] - tv[i]).abs() < tol,
            "{}: {} vs {}",
            THETA_NAMES[i],
            ev[i],
            tv[i]
        );
    }
    est.check(1e-6).unwrap();
    let com = est.payload_com().unwrap();
    assert!((com - truth_model.payload.com).norm() < 1e-6);
}

#[test]
fn consistency_checks_catch_impossible_parameters() {
    let d = Dynamics::new(&model());
    let good = Theta::of(&d);
    good.check(1e-9).unwrap();
    let mut t = good;
    t.payload_mass = -0.1;
    assert!(matches!(
        t.check(1e-9),
        Err(ConsistencyError::Negative {
            name: "payload.mass",
            ..
        })
    ));
    assert_eq!(t.clamped().payload_mass, 0.0);
    let mut t = good;
    t.coulomb[1] = -0.01;
    assert!(matches!(
        t.check(1e-9),
        Err(ConsistencyError::Negative {
            name: "coulomb.hfe",
            ..
        })
    ));
    let mut t = good;
    // Inertia about the COM with one moment beyond the sum of the others.
    let c = t.payload_com().unwrap();
    let i_c = nalgebra::Matrix3::from_diagonal(&Vector3::new(1e-3, 1e-3, 3e-3));
    t.payload_inertia = i_c + body::parallel_axis(&c) * t.payload_mass;
    assert!(matches!(
        t.check(1e-9),
        Err(ConsistencyError::Triangle { .. })
    ));
    let mut t = good;
    t.payload_inertia = body::parallel_axis(&c) * t.payload_mass
        - nalgebra::Matrix3::from_diagonal(&Vector3::new(1e-3, 0.0, 0.0));
    assert!(matches!(
        t.check(1e-9),
        Err(ConsistencyError::NotPositive { .. })
    ));
}

/// The PD springs' and gravity's potential energy at pose coordinates `p`
/// with the joints holding `qr`: `½ kp |q_r − q(p)|² + V_g(p)`.
fn held_potential(d: &Dynamics, p: &Coords, qr: &Joints, kp: f64) -> f64 {
    let m = d.model();
    let q = inverse_unchecked(m, &Pose::from_relative(&m.home, *p)).unwrap();
    let springs: f64 = (0..NJ).map(|j| 0.5 * kp * (qr[j] - q[j]).powi(2)).sum();
    springs + d.energy(p, &[0.0; 6]).unwrap().potential
}

#[test]
fn the_loaded_linearisation_is_the_energys_minimum_and_hessian() {
    let m = model();
    let (kp, kd) = (m.gain_sets["robot"].kp, m.gain_sets["robot"].kd);
    let d = Dynamics::new(&m);
    let lin = d.linearise(&[0.0; 6], kp, kd).unwrap();
    let qr = inverse_unchecked(&m, &m.home).unwrap();
    let v = |p: &Coords| held_potential(&d, p, &qr, kp);
    let p0 = lin.equilibrium;
    // The equilibrium: the potential's gradient vanishes there (against
    // the weight's scale: m g ≈ 40 N times 1 mm).
    let h = 1e-4;
    let shifted = |i: usize, a: f64, j: usize, b: f64| {
        let mut p = p0;
        p[i] += a;
        p[j] += b;
        p
    };
    // (the load pushes with ≈ K · sag ≈ 20 N at the reference itself)
    let hg = 1e-5;
    for i in 0..6 {
        let g = (v(&shifted(i, hg, i, 0.0)) - v(&shifted(i, -hg, i, 0.0))) / (2.0 * hg);
        assert!(g.abs() < 1e-3, "∂V/∂p[{i}] = {g} at the equilibrium");
    }
    // K is V's Hessian there: conservative springs and weight.
    let mut worst: f64 = 0.0;
    let scale = (0..6)
        .map(|i| lin.stiffness[(i, i)].abs())
        .fold(0.0, f64::max);
    for i in 0..6 {
        for j in 0..6 {
            let hij =
                (v(&shifted(i, h, j, h)) - v(&shifted(i, h, j, -h)) - v(&shifted(i, -h, j, h))
                    + v(&shifted(i, -h, j, -h)))
                    / (4.0 * h * h);
            worst = worst.max((hij - lin.stiffness[(i, j)]).abs());
        }
    }
    assert!(
        worst < 2e-3 * scale,
        "K differs from the Hessian by {worst} (scale {scale})"
    );
    // The load sags the platform and softens it: the lowest mode is lower
    // than without gravity, where home is the equilibrium.
    let mut free = m.clone();
    free.gravity = 0.0;
    let lin0 = Dynamics::new(&free).linearise(&[0.0; 6], kp, kd).unwrap();
    assert!(
        lin0.sag().iter().all(|s| s.abs() < 1e-9),
        "{:?}",
        lin0.sag()
    );
    assert!(lin.sag()[2].abs() > 1e-3, "{:?}", lin.sag());
    assert!(lin.modes()[0].frequency_hz < lin0.modes()[0].frequency_hz);
}

#[test]
fn without_gravity_the_platform_follows_a_slow_reference_exactly() {
    let mut m = model();
    m.gravity = 0.0;
    let lin = Dynamics::new(&m)
        .linearise(&[0.0; 6], m.gain_sets["robot"].kp, m.gain_sets["robot"].kd)
        .unwrap();
    // No load: the stiffness is the elastic Jpᵀ kp Jp alone...
    let d = (lin.stiffness - lin.reference_stiffness).abs().max();
    assert!(d < 1e-4 * lin.stiffness.abs().max(), "{d}");
    // ...so at 0 Hz a reference displacement moves the pose by itself.
    for from in 0..6 {
        for to in 0..6 {
            let h = lin.response(0.0, from, to);
            let want = if from == to { 1.0 } else { 0.0 };
            assert!(
                (h.re - want).abs() < 1e-6 && h.im.abs() < 1e-9,
                "{from}→{to}: {h}"
            );
        }
    }
    // Every mode lightly damped and in order; the poles' damping matches
    // the modal damping φᵀ D φ / 2ω of the mass-normalised shapes to 10 %.
    let modes = lin.modes();
    for w in modes.windows(2) {
        assert!(w[0].frequency_hz <= w[1].frequency_hz);
    }
    for mode in modes {
        assert!(mode.zeta > 0.0 && mode.zeta < 1.0, "{mode:?}");
        let phi = SVector::<f64, 6>::from(mode.shape);
        let mass = (phi.transpose() * lin.mass * phi)[0];
        let omega = ((phi.transpose() * lin.stiffness * phi)[0] / mass).sqrt();
        let modal = (phi.transpose() * lin.damping * phi)[0] / (2.0 * omega * mass);
        assert!(
            (omega / TAU - mode.frequency_hz).abs() < 0.05 * mode.frequency_hz,
            "{mode:?}"
        );
        assert!(
            (modal - mode.zeta).abs() < 0.1 * mode.zeta,
            "{modal} vs {mode:?}"
        );
    }
}

/// The loaded linear model with the PD law acting `delay` late,
/// `M p̈ + (K − Kr) p + Kr p(t − τ) + D ṗ(t − τ) = 0`, integrated in time
/// (symplectic Euler, `steps_per_delay` steps per delay) from the shape
/// `p0` over `duration` s. Returns the ratio of the largest mass-norm
/// amplitude over the last tenth of the run to that over the first tenth.
fn delayed_growth(lin: &Linearisation, p0: &[f64; 6], delay: f64, dt: f64, duration: f64) -> f64 {
    let minv = lin.mass.try_inverse().unwrap();
    let load = lin.stiffness - lin.reference_stiffness;
    let n = (delay / dt).round() as usize;
    let steps = (duration / dt) as usize;
    let mut p = SVector::<f64, 6>::from(*p0);
    let mut v = SVector::<f64, 6>::zeros();
    let mut hist = vec![(p, v); n.max(1)];
    let (mut first, mut last) = (0.0f64, 0.0f64);
    for step in 0..steps {
        let slot = step % hist.len();
        let (pd, vd) = hist[slot];
        hist[slot] = (p, v);
        let a = -minv * (load * p + lin.reference_stiffness * pd + lin.damping * vd);
        v += a * dt;
        p += v * dt;
        let amp = (p.transpose() * lin.mass * p)[0].sqrt();
        if step < steps / 10 {
            first = first.max(amp);
        } else if step >= steps - steps / 10 {
            last = last.max(amp);
        }
    }
    last / first
}

#[test]
fn the_delay_margins_bound_the_delayed_systems_stability() {
    let m = model();
    let d = Dynamics::new(&m);
    for name in ["robot", "stiff"] {
        let g = m.gain_sets[name];
        let (kp, kd) = (g.kp, g.kd);
        let lin = d.linearise(&[0.0; 6], kp, kd).unwrap();
        let margins = lin.delay_margins();
        let modes = lin.modes();
        for (dm, mode) in margins.iter().zip(modes.iter()) {
            // The same modes as the poles' (to 5 %; an overdamped mode has
            // no pole pair).
            if mode.frequency_hz.is_finite() && mode.zeta < 0.5 {
                assert!(
                    (dm.frequency_hz - mode.frequency_hz).abs() < 0.05 * mode.frequency_hz,
                    "{name}: {dm:?} against {mode:?}"
                );
            }
            assert!(
                dm.delay > 0.0 && dm.crossover_hz >= dm.frequency_hz,
                "{dm:?}"
            );
        }
        // The mode with the smallest margin: below it the delayed 6-DoF
        // system decays, above it it grows.
        let worst = margins
            .iter()
            .min_by(|a, b| a.delay.total_cmp(&b.delay))
            .unwrap();
        let p0 = worst.shape.map(|x| x * 1e-3);
        let dt = worst.delay / 200.0;
        let duration = 60.0 / worst.crossover_hz;
        let below = delayed_growth(&lin, &p0, 0.7 * worst.delay, dt, duration);
        let above = delayed_growth(&lin, &p0, 1.3 * worst.delay, dt, duration);
        assert!(
            below < 0.5 && above > 2.0,
            "{name}: margin {worst:?}: growth {below} at 0.7 τ, {above} at 1.3 τ"
        );
    }
}

#[test]
fn joint_terms_are_the_descriptions_friction_and_armature_and_zero_at_rest() {
    let mut m = RobotModel::default_model();
    let d0 = Dynamics::new(&m);
    let (p, v, a) = (
        [0.004, -0.003, 0.006, 0.05, -0.04, 0.03],
        [0.05, 0.04, -0.03, 0.4, 0.3, -0.2],
        [1.0, -0.8, 0.5, 6.0, -5.0, 4.0],
    );
    let pm = d0.platform_motion(&p, &v, &a);
    let pose = pm.pose;
    let q = inverse_unchecked(&m, &pose).unwrap();
    let jq = jacobian(&m, &pose, &q);
    // No [sim] terms: nothing added.
    assert_eq!(d0.joint_terms(&pm, &q, &jq, 0.1), [0.0; NJ]);
    m.joints.viscous = [0.05, 0.04, 0.03];
    m.joints.coulomb = [0.02, 0.025, 0.015];
    m.joints.armature = [5e-4, 4e-4, 3e-4];
    let d = Dynamics::new(&m);
    let jm = d.joint_motion_at(&pm, &q, &jq);
    let mut theta = Theta::of(&d);
    theta.viscous = m.joints.viscous;
    theta.coulomb = m.joints.coulomb;
    theta.armature = m.joints.armature;
    let want = friction_torques(&theta, &jm, 0.1);
    let got = d.joint_terms(&pm, &q, &jq, 0.1);
    for j in 0..NJ {
        assert!(
            (got[j] - want[j]).abs() < 1e-12,
            "joint {j}: {} vs {}",
            got[j],
            want[j]
        );
    }
    assert!(got.iter().any(|t| t.abs() > 1e-3), "{got:?}");
    // At rest the smooth sign is 0: the feed-forward does not push.
    let rest = d.platform_motion(&p, &[0.0; 6], &[0.0; 6]);
    assert_eq!(d.joint_terms(&rest, &q, &jq, 0.1), [0.0; NJ]);
    // Added to the rigid torques, and the currents follow.
    let rigid = d.torques_at(&pm, &q, &jq);
    let all = d.plus_joint_torques(rigid, &got);
    for j in 0..NJ {
        assert!((all.tau[j] - rigid.tau[j] - got[j]).abs() < 1e-12);
        assert!((all.current[j] - all.tau[j] / m.actuator.torque_per_amp()).abs() < 1e-12);
    }
}

#[test]
fn inertia_entries_round_trip_in_the_regressor_order() {
    use super::body::{inertia_entries, inertia_from_entries};
    let i = nalgebra::Matrix3::new(1.0, 0.4, 0.5, 0.4, 2.0, 0.6, 0.5, 0.6, 3.0);
    let e = inertia_entries(&i);
    assert_eq!(e, [1.0, 2.0, 3.0, 0.4, 0.5, 0.6]);
    assert_eq!(inertia_from_entries(&e), i);
    // Theta's vector carries them at θ[4..10], in the names' order.
    let mut t = Theta::of(&Dynamics::new(
        &RobotModel::default_model().with_payload(1.0),
    ));
    t.payload_inertia = i;
    let v = t.to_vector();
    assert_eq!(&v.as_slice()[4..10], &e);
    assert_eq!(super::THETA_NAMES[7], "payload.ixy");
    assert_eq!(Theta::from_vector(&v), t);
}

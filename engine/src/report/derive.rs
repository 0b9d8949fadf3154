//! Derivatives of a sampled pose: linear velocity and acceleration by central
//! differences, angular velocity and acceleration from the rotation matrices.
//!
//! - Velocity `v_i = (x_{i+1} − x_{i−1}) / 2h`, acceleration
//!   `a_i = (x_{i+1} − 2x_i + x_{i−1}) / h²` (one-sided at the two ends). The
//!   sign is that of d/dt: a rising position has a positive velocity.
//! - Angular velocity in the fixed frame from `R_{i+1} · R_{i−1}ᵀ = exp([ω] · 2h)`
//!   (the log map of the relative rotation), never from differences of Euler
//!   angles; body rates (platform frame, what a gyro measures) are `Rᵢᵀ ω`.
//!   Angular acceleration by central differences of ω; in the platform frame
//!   it is `Rᵀ α` (the `ω × ω` term vanishes).
//! - [`imu_prediction`] gives what an IMU at a point of the platform should
//!   read: specific force `Rᵀ (a + α × r + ω × (ω × r) − g)` and gyro `Rᵀ ω`.

use nalgebra::{Matrix3, Rotation3, Vector3};

/// Central differences of `x` sampled every `h` seconds.
pub fn velocity(x: &[f64], h: f64) -> Vec<f64> {
    let n = x.len();
    let mut v = vec![0.0; n];
    if n < 2 {
        return v;
    }
    for i in 1..n - 1 {
        v[i] = (x[i + 1] - x[i - 1]) / (2.0 * h);
    }
    v[0] = (x[1] - x[0]) / h;
    v[n - 1] = (x[n - 1] - x[n - 2]) / h;
    v
}

/// Second central differences of `x` sampled every `h` seconds.
pub fn acceleration(x: &[f64], h: f64) -> Vec<f64> {
    let n = x.len();
    let mut a = vec![0.0; n];
    if n < 3 {
        return a;
    }
    for i in 1..n - 1 {
        a[i] = (x[i + 1] - 2.0 * x[i] + x[i - 1]) / (h * h);
    }
    a[0] = a[1];
    a[n - 1] = a[n - 2];
    a
}

/// Angular velocity in the fixed frame (rad/s) of a sampled rotation.
pub fn angular_velocity(r: &[Rotation3<f64>], h: f64) -> Vec<Vector3<f64>> {
    let n = r.len();
    let mut w = vec![Vector3::zeros(); n];
    if n < 2 {
        return w;
    }
    let rate =
        |a: &Rotation3<f64>, b: &Rotation3<f64>, span: f64| log_map(&(b * a.inverse())) / span;
    for i in 1..n - 1 {
        w[i] = rate(&r[i - 1], &r[i + 1], 2.0 * h);
    }
    w[0] = rate(&r[0], &r[1], h);
    w[n - 1] = rate(&r[n - 2], &r[n - 1], h);
    w
}

/// The log map of a rotation: its axis scaled by its angle (rad).
///
/// The angle is `atan2(sin θ, cos θ)` from the skew part and the trace, so a
/// rotation of a few µrad whose trace rounds above 3 (where `acos` of the
/// trace alone gives NaN) still gives its small angle.
pub fn log_map(r: &Rotation3<f64>) -> Vector3<f64> {
    let m = r.matrix();
    let skew = Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    );
    let sin = 0.5 * skew.norm();
    let cos = 0.5 * (m.trace() - 1.0);
    if sin <= f64::MIN_POSITIVE {
        return Vector3::zeros();
    }
    skew * (sin.atan2(cos) / (2.0 * sin))
}

/// Central differences of a vector signal.
pub fn vector_rate(w: &[Vector3<f64>], h: f64) -> Vec<Vector3<f64>> {
    let n = w.len();
    let mut a = vec![Vector3::zeros(); n];
    if n < 2 {
        return a;
    }
    for i in 1..n - 1 {
        a[i] = (w[i + 1] - w[i - 1]) / (2.0 * h);
    }
    a[0] = (w[1] - w[0]) / h;
    a[n - 1] = (w[n - 1] - w[n - 2]) / h;
    a
}

/// Rotation of pose coordinates `roll, pitch, yaw` (rad): `Rz·Ry·Rx`.
pub fn rotation(roll: f64, pitch: f64, yaw: f64) -> Rotation3<f64> {
    Rotation3::from_euler_angles(roll, pitch, yaw)
}

/// Velocities and accelerations of a sampled pose, SI units, in the frame
/// the pose is expressed in (home frame) unless a field says otherwise.
#[derive(Clone, Debug, Default)]
pub struct PoseRates {
    /// Linear velocity of P's origin (m/s), `[x, y, z]`.
    pub velocity: [Vec<f64>; 3],
    /// Linear acceleration of P's origin (m/s²).
    pub acceleration: [Vec<f64>; 3],
    /// Angular velocity in the fixed frame (rad/s).
    pub omega: Vec<Vector3<f64>>,
    /// Angular velocity in the platform frame (rad/s): body rates.
    pub omega_body: [Vec<f64>; 3],
    /// Angular acceleration in the fixed frame (rad/s²).
    pub alpha: Vec<Vector3<f64>>,
    /// Angular acceleration in the platform frame (rad/s²).
    pub alpha_body: [Vec<f64>; 3],
    /// The rotations the rates came from.
    pub rotations: Vec<Rotation3<f64>>,
}

/// Derive [`PoseRates`] from a pose in log units (`[x, y, z]` mm, `[roll, pitch,
/// yaw]` deg), sampled every `h` s.
pub fn motion(pose_mm_deg: &[Vec<f64>; 6], h: f64) -> PoseRates {
    let n = pose_mm_deg[0].len();
    let pos: Vec<Vec<f64>> = (0..3)
        .map(|a| pose_mm_deg[a].iter().map(|v| v * 1e-3).collect())
        .collect();
    let rotations: Vec<Rotation3<f64>> = (0..n)
        .map(|i| {
            rotation(
                pose_mm_deg[3][i].to_radians(),
                pose_mm_deg[4][i].to_radians(),
                pose_mm_deg[5][i].to_radians(),
            )
        })
        .collect();
    let omega = angular_velocity(&rotations, h);
    let alpha = vector_rate(&omega, h);
    let body = |w: &[Vector3<f64>]| -> [Vec<f64>; 3] {
        let b: Vec<Vector3<f64>> = w
            .iter()
            .zip(&rotations)
            .map(|(w, r)| r.inverse() * w)
            .collect();
        std::array::from_fn(|k| b.iter().map(|v| v[k]).collect())
    };
    PoseRates {
        velocity: std::array::from_fn(|a| velocity(&pos[a], h)),
        acceleration: std::array::from_fn(|a| acceleration(&pos[a], h)),
        omega_body: body(&omega),
        alpha_body: body(&alpha),
        omega,
        alpha,
        rotations,
    }
}

/// What an IMU at `r_p` (m, in the platform frame) should read, given the
/// platform's [`PoseRates`] and gravity `g` (m/s², in the frame of the pose, e.g.
/// `[0, 0, −9.81]`): `(specific force, gyro)` in the platform frame, each
/// `[x, y, z]` per sample.
pub fn imu_prediction(
    m: &PoseRates,
    r_p: &Vector3<f64>,
    g: &Vector3<f64>,
) -> ([Vec<f64>; 3], [Vec<f64>; 3]) {
    let n = m.rotations.len();
    let mut f: [Vec<f64>; 3] = std::array::from_fn(|_| Vec::with_capacity(n));
    for i in 0..n {
        let r: &Matrix3<f64> = m.rotations[i].matrix();
        let rw = r * r_p;
        let a0 = Vector3::new(
            m.acceleration[0][i],
            m.acceleration[1][i],
            m.acceleration[2][i],
        );
        let w = m.omega[i];
        let a = a0 + m.alpha[i].cross(&rw) + w.cross(&w.cross(&rw));
        let sf = r.transpose() * (a - g);
        for k in 0..3 {
            f[k].push(sf[k]);
        }
    }
    (f, m.omega_body.clone())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn angular_velocity_of_nanoradian_steps_is_finite_and_right() {
        // A platform settling at rest: relative rotations from 1e-4 down
        // to 1e-12 rad between samples, about oblique axes.
        let h = 0.001;
        let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
        let mut angle = 0.0;
        let mut r = Vec::new();
        let mut rates = Vec::new();
        for i in 0..400 {
            let step = 1e-4 * 10f64.powf(-(i as f64) / 50.0);
            rates.push(step / h);
            angle += step;
            r.push(
                Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle)
                    * Rotation3::from_euler_angles(1e-3, -2e-3, 0.5),
            );
        }
        let w = angular_velocity(&r, h);
        for (i, wi) in w.iter().enumerate().skip(1).take(398) {
            assert!(wi.iter().all(|x| x.is_finite()), "sample {i}: {wi}");
            // Central difference of a geometric sequence: mean of two steps.
            let want = 0.5 * (rates[i] + rates[i + 1]);
            assert!(
                (wi.norm() - want).abs() <= 1e-6 * want + 1e-9,
                "sample {i}: |ω| {} vs {want}",
                wi.norm()
            );
        }
    }

    #[test]
    fn the_log_map_of_tiny_rotations_is_their_rotation_vector() {
        // Rotation steps of a yaw sine at 1 kHz: a few mrad to sub-µrad.
        let mut above_one = 0;
        for i in 0..20_000 {
            let t = i as f64 * 1e-3;
            let amp = 10f64.to_radians() * (2.0 * PI * 2.0 * t).sin();
            let (a, b) = (
                rotation(0.001, -0.002, amp),
                rotation(0.001, -0.002, amp + 1e-7 * (i % 97) as f64),
            );
            let rel = b * a.inverse();
            if 0.5 * (rel.matrix().trace() - 1.0) > 1.0 {
                above_one += 1;
            }
            let w = log_map(&rel);
            assert!(w.iter().all(|x| x.is_finite()), "step {i}: {w:?}");
            let back = Rotation3::from_scaled_axis(w);
            assert!(
                (back.matrix() - rel.matrix()).abs().max() < 1e-15,
                "step {i}"
            );
        }
        // Rounding puts some traces above 3: `acos` of the trace alone gives NaN there.
        assert!(above_one > 0);
        let big = Vector3::new(0.3, -1.2, 0.7);
        assert!((log_map(&Rotation3::from_scaled_axis(big)) - big).norm() < 1e-12);
    }

    #[test]
    fn sine_derivatives_match_analytic() {
        let h = 0.001;
        let (amp, f) = (0.02, 2.0);
        let w = 2.0 * PI * f;
        let t: Vec<f64> = (0..3000).map(|i| i as f64 * h).collect();
        let x: Vec<f64> = t.iter().map(|t| amp * (w * t).sin()).collect();
        let v = velocity(&x, h);
        let a = acceleration(&x, h);
        let (vmax, amax) = (amp * w, amp * w * w);
        for i in 10..t.len() - 10 {
            let ve = amp * w * (w * t[i]).cos();
            let ae = -amp * w * w * (w * t[i]).sin();
            assert!(
                (v[i] - ve).abs() <= 0.005 * vmax,
                "v at {i}: {} vs {ve}",
                v[i]
            );
            assert!(
                (a[i] - ae).abs() <= 0.005 * amax,
                "a at {i}: {} vs {ae}",
                a[i]
            );
        }
        // the sign: rising position, positive velocity
        assert!(v[1] > 0.0);
    }

    #[test]
    fn body_rates_match_a_known_rotation() {
        // R(t) = R_a(w1 t) · R_b(w2 t): ω = w1 a + w2 R_a(w1 t) b (fixed frame),
        // body rates ω_b = Rᵀ ω, angular acceleration α = w1 w2 a × (R_a b).
        let a = Vector3::new(0.3, -0.5, 0.8).normalize();
        let b = Vector3::new(0.9, 0.2, -0.1).normalize();
        let (w1, w2) = (1.3, -2.1);
        let h = 0.001;
        let ua = nalgebra::Unit::new_normalize(a);
        let ub = nalgebra::Unit::new_normalize(b);
        let rot = |t: f64| {
            Rotation3::from_axis_angle(&ua, w1 * t) * Rotation3::from_axis_angle(&ub, w2 * t)
        };
        let rs: Vec<Rotation3<f64>> = (0..2000).map(|i| rot(i as f64 * h)).collect();
        let om = angular_velocity(&rs, h);
        let al = vector_rate(&om, h);
        for i in (5..1995).step_by(7) {
            let t = i as f64 * h;
            let rb = Rotation3::from_axis_angle(&ua, w1 * t) * b;
            let expect = w1 * a + w2 * rb;
            assert!(
                (om[i] - expect).norm() < 1e-5 * expect.norm(),
                "{i}: {} vs {expect}",
                om[i]
            );
            // body rates: ω_b = w1 R_b(w2 t)ᵀ a + w2 b
            let body = rs[i].inverse() * om[i];
            let body_expect = w1 * (Rotation3::from_axis_angle(&ub, w2 * t).inverse() * a) + w2 * b;
            assert!(
                (body - body_expect).norm() < 1e-5 * body_expect.norm(),
                "{i}: {body} vs {body_expect}"
            );
            let alpha = w1 * w2 * a.cross(&rb);
            assert!(
                (al[i] - alpha).norm() < 1e-4 * alpha.norm().max(1.0),
                "{i}: {} vs {alpha}",
                al[i]
            );
        }
    }

    #[test]
    fn imu_at_rest_reads_gravity_up() {
        let pose: [Vec<f64>; 6] =
            std::array::from_fn(|k| vec![if k == 3 { 10.0 } else { 0.0 }; 50]);
        let m = motion(&pose, 0.001);
        let g = Vector3::new(0.0, 0.0, -9.81);
        let (f, gyro) = imu_prediction(&m, &Vector3::new(0.0, 0.0, -0.06), &g);
        // rolled 10°: gravity seen in the platform frame
        let r = rotation(10f64.to_radians(), 0.0, 0.0);
        let expect = r.inverse() * Vector3::new(0.0, 0.0, 9.81);
        for k in 0..3 {
            assert!((f[k][25] - expect[k]).abs() < 1e-9);
            assert!(gyro[k][25].abs() < 1e-12);
        }
    }
}

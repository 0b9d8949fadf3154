//! Second-order kinematics of the closed chain.
//!
//! From pose coordinates relative to home `p`, their rates `v` and
//! accelerations `a` ([`PlatformMotion::new`]):
//!
//! - twist `t = [v_o; ω]` (W; `v_o` the velocity of P's origin) and its
//!   derivative `ṫ = [a_o; ω̇]`, with `ω = R_H E(p) ṗ_rot` and
//!   `ω̇ = R_H (E ä_rot + Ė ṗ_rot)` (`E` = [`crate::pose::euler_rate_matrix`],
//!   `R_H` the home orientation; the same map as
//!   [`crate::pose::coord_rates_to_twist`], and its derivative);
//! - per leg, the ball-joint centre's acceleration
//!   `b̈ = a_o + ω̇ × ρ + ω × (ω × ρ)` (ρ = R · ball), then
//!   `q̇ = Jleg⁻¹ ḃ` and `q̈ = Jleg⁻¹ (b̈ − J̇leg q̇)`, where `J̇leg q̇` is the
//!   ball's acceleration at `q̈ = 0` from a forward pass of the leg's link
//!   velocities. Stacked: `q̇ = Jq t`, `q̈ = Jq ṫ + J̇q t`.
//!
//! `Jleg⁻¹` comes out of the engine's 12×6 Jacobian
//! ([`crate::kinematics::jacobian`]): its rows `3i..3i+3`, columns 0..3 are
//! `Jleg⁻¹ Mᵀ` (M the mounting rotation), so the tick that already has it
//! pays for no inverse here.

use super::model::{Dynamics, LegDyn};
use crate::kinematics::{inverse_unchecked, jacobian, IkError};
use crate::pose::{euler_rate_matrix_sc, Coords, Pose};
use crate::robot::Joints;
use nalgebra::{Matrix3, Rotation3, SMatrix, Unit, Vector3};

/// The platform's motion in W at one instant.
#[derive(Clone, Copy, Debug)]
pub struct PlatformMotion {
    /// P in W.
    pub pose: Pose,
    /// Rotation of P in W.
    pub rot: Matrix3<f64>,
    /// Velocity of P's origin (m/s, W).
    pub vel: Vector3<f64>,
    /// Angular velocity (rad/s, W).
    pub omega: Vector3<f64>,
    /// Acceleration of P's origin (m/s², W).
    pub acc: Vector3<f64>,
    /// Angular acceleration (rad/s², W).
    pub omega_dot: Vector3<f64>,
}

/// Joint angles, velocities and accelerations (rad, rad/s, rad/s²), robot order.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointMotion {
    pub q: Joints,
    pub qd: Joints,
    pub qdd: Joints,
}

/// `dE/dt` of the Euler-rate matrix along rates `dc`, from the sine and
/// cosine of pitch and of yaw (E depends on those two angles only).
#[inline]
pub(crate) fn euler_rate_matrix_dot(
    (sp, cp): (f64, f64),
    (sy, cy): (f64, f64),
    dc: &[f64; 3],
) -> Matrix3<f64> {
    let (dp, dy) = (dc[1], dc[2]);
    Matrix3::new(
        -cy * sp * dp - sy * cp * dy,
        -cy * dy,
        0.0,
        -sy * sp * dp + cy * cp * dy,
        -sy * dy,
        0.0,
        -cp * dp,
        0.0,
        0.0,
    )
}

impl PlatformMotion {
    /// The motion from pose coordinates relative to `home` (rotation
    /// `home_r`), their rates and accelerations.
    ///
    /// # Real-time
    /// No allocation.
    pub fn new(home: &Pose, home_r: &Matrix3<f64>, p: &Coords, v: &Coords, a: &Coords) -> Self {
        let pose = Pose::from_relative(home, *p);
        let dang = [v[3], v[4], v[5]];
        // E and Ė from one sine and cosine of pitch and yaw.
        let (sp, cp) = p[4].sin_cos();
        let (sy, cy) = p[5].sin_cos();
        let e = euler_rate_matrix_sc((sp, cp), (sy, cy));
        let de = euler_rate_matrix_dot((sp, cp), (sy, cy), &dang);
        let rate = Vector3::new(v[3], v[4], v[5]);
        let acc_rot = Vector3::new(a[3], a[4], a[5]);
        PlatformMotion {
            pose,
            rot: pose.rotation(),
            vel: home_r * Vector3::new(v[0], v[1], v[2]),
            omega: home_r * (e * rate),
            acc: home_r * Vector3::new(a[0], a[1], a[2]),
            omega_dot: home_r * (e * acc_rot + de * rate),
        }
    }

    /// The twist `[v_o; ω]` (W).
    pub fn twist(&self) -> [f64; 6] {
        let (v, w) = (self.vel, self.omega);
        [v.x, v.y, v.z, w.x, w.y, w.z]
    }

    /// The same pose at rest.
    pub fn at_rest(&self) -> Self {
        PlatformMotion {
            vel: Vector3::zeros(),
            omega: Vector3::zeros(),
            acc: Vector3::zeros(),
            omega_dot: Vector3::zeros(),
            ..*self
        }
    }

    /// The same pose and velocity, no acceleration (ṫ = 0).
    pub fn unaccelerated(&self) -> Self {
        PlatformMotion {
            acc: Vector3::zeros(),
            omega_dot: Vector3::zeros(),
            ..*self
        }
    }
}

/// One leg's link frames, robot frame: link k is the child of joint k
/// (shoulder, upper leg, lower leg).
#[derive(Clone, Copy, Debug)]
pub(crate) struct LegKin {
    /// Link rotations.
    pub rot: [Matrix3<f64>; 3],
    /// Link origins (the joints' positions).
    pub p: [Vector3<f64>; 3],
    /// Joint axes, turned.
    pub z: [Vector3<f64>; 3],
    /// Ball-joint centre.
    pub foot: Vector3<f64>,
    /// Centres of mass of the three bodies.
    pub com: [Vector3<f64>; 3],
}

/// Link velocities and accelerations of one leg (robot frame).
#[derive(Clone, Copy, Debug)]
pub(crate) struct LegRates {
    /// Angular velocities and accelerations of the links.
    pub w: [Vector3<f64>; 3],
    pub wd: [Vector3<f64>; 3],
    /// Velocity and acceleration of each link origin.
    pub v: [Vector3<f64>; 3],
    pub a: [Vector3<f64>; 3],
}

/// Forward kinematics of a leg's frames.
///
/// # Real-time
/// No allocation.
#[inline]
pub(crate) fn leg_kin(ld: &LegDyn, q: &[f64]) -> LegKin {
    // Link 0's parent is the robot frame itself: no product with the identity.
    let r0 = *Rotation3::from_axis_angle(&Unit::new_unchecked(ld.axes[0]), q[0]).matrix();
    let r1 = *Rotation3::from_axis_angle(&Unit::new_unchecked(ld.axes[1]), q[1]).matrix();
    let r2 = *Rotation3::from_axis_angle(&Unit::new_unchecked(ld.axes[2]), q[2]).matrix();
    let rot1 = r0 * r1;
    let rot = [r0, rot1, rot1 * r2];
    let p0 = ld.origins[0];
    let p1 = p0 + r0 * ld.origins[1];
    let p = [p0, p1, p1 + rot1 * ld.origins[2]];
    let z = [ld.axes[0], r0 * ld.axes[1], rot1 * ld.axes[2]];
    let foot = p[2] + rot[2] * ld.foot;
    let com = [0, 1, 2].map(|k| p[k] + rot[k] * ld.bodies[k].com);
    LegKin {
        rot,
        p,
        z,
        foot,
        com,
    }
}

/// Forward pass of link velocities and accelerations (base fixed).
///
/// # Real-time
/// No allocation.
#[inline]
pub(crate) fn leg_rates(k: &LegKin, qd: &[f64], qdd: &[f64]) -> LegRates {
    let mut r = LegRates {
        w: [Vector3::zeros(); 3],
        wd: [Vector3::zeros(); 3],
        v: [Vector3::zeros(); 3],
        a: [Vector3::zeros(); 3],
    };
    let (mut w, mut wd, mut v, mut a) = (
        Vector3::zeros(),
        Vector3::zeros(),
        Vector3::zeros(),
        Vector3::zeros(),
    );
    let mut prev = k.p[0];
    for j in 0..3 {
        let d = k.p[j] - prev;
        v += w.cross(&d);
        a += wd.cross(&d) + w.cross(&w.cross(&d));
        let zq = k.z[j] * qd[j];
        wd += k.z[j] * qdd[j] + w.cross(&zq);
        w += zq;
        r.w[j] = w;
        r.wd[j] = wd;
        r.v[j] = v;
        r.a[j] = a;
        prev = k.p[j];
    }
    r
}

/// Acceleration of the point `x` fixed in link `j`.
#[inline]
pub(crate) fn point_acc(k: &LegKin, r: &LegRates, j: usize, x: &Vector3<f64>) -> Vector3<f64> {
    let d = x - k.p[j];
    r.a[j] + r.wd[j].cross(&d) + r.w[j].cross(&r.w[j].cross(&d))
}

/// Velocity of the point `x` fixed in link `j`.
#[inline]
pub(crate) fn point_vel(k: &LegKin, r: &LegRates, j: usize, x: &Vector3<f64>) -> Vector3<f64> {
    r.v[j] + r.w[j].cross(&(x - k.p[j]))
}

impl Dynamics {
    /// The platform's motion in W for coordinates relative to home.
    ///
    /// # Real-time
    /// No allocation.
    pub fn platform_motion(&self, p: &Coords, v: &Coords, a: &Coords) -> PlatformMotion {
        PlatformMotion::new(&self.model.home, &self.home_r, p, v, a)
    }

    /// Joint velocities and accelerations of leg `i` (robot order) for the
    /// platform motion `pm`, at its joints `q` (the IK solution) with `jq`
    /// the 12×6 Jacobian; also the leg's frames.
    ///
    /// # Real-time
    /// No allocation.
    #[inline]
    pub(crate) fn leg_motion(
        &self,
        i: usize,
        pm: &PlatformMotion,
        q: &Joints,
        jq: &SMatrix<f64, 12, 6>,
    ) -> (LegKin, [f64; 3], [f64; 3]) {
        let ld = &self.legs[i];
        let ql = &q[3 * i..3 * i + 3];
        let kin = leg_kin(ld, ql);
        // Jleg⁻¹ Mᵀ and −Jleg⁻¹ Mᵀ [ρ]×: the leg's rows of Jq.
        let a_inv = jq.fixed_view::<3, 3>(3 * i, 0).into_owned();
        let b = jq.fixed_view::<3, 3>(3 * i, 3).into_owned();
        let qd = a_inv * pm.vel + b * pm.omega;
        let qd = [qd.x, qd.y, qd.z];
        // Ball acceleration at q̈ = 0 (J̇leg q̇), robot frame.
        let rates0 = leg_rates(&kin, &qd, &[0.0; 3]);
        let bias = point_acc(&kin, &rates0, 2, &kin.foot);
        let rho = pm.rot * ld.ball;
        let ball_acc = pm.acc + pm.omega_dot.cross(&rho) + pm.omega.cross(&pm.omega.cross(&rho));
        let qdd = a_inv * (ball_acc - self.mount_r * bias);
        (kin, qd, [qdd.x, qdd.y, qdd.z])
    }

    /// Joint motion for a platform motion, at its IK solution `q` and the
    /// Jacobian `jq` ([`crate::kinematics::jacobian`]) the tick already has.
    ///
    /// # Real-time
    /// No allocation.
    pub fn joint_motion_at(
        &self,
        pm: &PlatformMotion,
        q: &Joints,
        jq: &SMatrix<f64, 12, 6>,
    ) -> JointMotion {
        let mut out = JointMotion {
            q: *q,
            ..JointMotion::default()
        };
        for i in 0..4 {
            let (_, qd, qdd) = self.leg_motion(i, pm, q, jq);
            out.qd[3 * i..3 * i + 3].copy_from_slice(&qd);
            out.qdd[3 * i..3 * i + 3].copy_from_slice(&qdd);
        }
        out
    }

    /// Joint motion for pose coordinates relative to home, their rates and
    /// accelerations: IK (solvability only), Jacobian, then
    /// [`Dynamics::joint_motion_at`].
    ///
    /// # Real-time
    /// No allocation.
    pub fn joint_motion(&self, p: &Coords, v: &Coords, a: &Coords) -> Result<JointMotion, IkError> {
        let pm = self.platform_motion(p, v, a);
        let q = inverse_unchecked(&self.model, &pm.pose)?;
        let jq = jacobian(&self.model, &pm.pose, &q);
        Ok(self.joint_motion_at(&pm, &q, &jq))
    }
}

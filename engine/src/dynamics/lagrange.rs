//! The closed chain in task space: `M(x) ṫ + h(x, t) = Jqᵀ τ`.
//!
//! `x` is the platform pose, `t = [v_o; ω]` its twist (W, `v_o` the velocity
//! of P's origin), `ṫ = [a_o; ω̇]`; `Jqᵀ τ` is the generalised force of the
//! joint torques (N, N·m about P's origin, W). With q̇ = Jq t the kinetic
//! energy is `½ tᵀ M t`:
//!
//! - `M = M_P + Σ_legs Jq,iᵀ M_leg,i Jq,i` (6×6, symmetric positive
//!   definite): the platform's spatial inertia at P's origin plus each leg's
//!   joint-space mass matrix (from its links' Jacobians) carried through the
//!   chain — the basis for modal analysis (with the joints' stiffness
//!   `Jqᵀ K Jq` it gives the platform's modes) and for the dry run's current
//!   budget;
//! - `h` — velocity (centripetal, Coriolis, including `J̇q t`) and gravity
//!   terms: the generalised force of the Newton–Euler route at `ṫ = 0`.
//!
//! [`Dynamics::energy`] is the mechanism's kinetic and potential energy,
//! written from the bodies' velocities and heights, for the power balance.

use super::body::Body;
use super::model::Dynamics;
use super::motion::{leg_kin, leg_rates, point_vel, PlatformMotion};
use crate::kinematics::{inverse_unchecked, jacobian, IkError};
use crate::pose::Coords;
use crate::robot::Joints;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Energy of the mechanism (J).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Energy {
    /// Kinetic energy of the leg links, the platform and the payload.
    pub kinetic: f64,
    /// Gravitational potential energy, zero at z = 0 of W.
    pub potential: f64,
}

impl Energy {
    /// Kinetic plus potential.
    pub fn total(&self) -> f64 {
        self.kinetic + self.potential
    }
}

/// `[c]×`, the cross-product matrix.
#[inline]
fn skew(c: &Vector3<f64>) -> Matrix3<f64> {
    c.cross_matrix()
}

/// Spatial inertia at the frame origin of `body` with rotation `rot`
/// (W axes): `[[m I, −m [c]×], [m [c]×, I_o]]`.
#[inline]
pub(crate) fn spatial_inertia(body: &Body, rot: &Matrix3<f64>) -> SMatrix<f64, 6, 6> {
    let c = rot * body.com;
    let m = body.mass;
    let i_o = rot * body.inertia * rot.transpose() + super::body::parallel_axis(&c) * m;
    let mut s = SMatrix::<f64, 6, 6>::zeros();
    s.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(Matrix3::identity() * m));
    s.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-skew(&c) * m));
    s.fixed_view_mut::<3, 3>(3, 0).copy_from(&(skew(&c) * m));
    s.fixed_view_mut::<3, 3>(3, 3).copy_from(&i_o);
    s
}

impl Dynamics {
    /// One leg's joint-space mass matrix (3×3) at its joints `ql`.
    ///
    /// # Real-time
    /// No allocation.
    pub(crate) fn leg_mass_matrix(&self, i: usize, ql: &[f64]) -> Matrix3<f64> {
        let ld = &self.legs[i];
        let kin = leg_kin(ld, ql);
        let mut m = Matrix3::zeros();
        for k in 0..3 {
            let body = &ld.bodies[k];
            let mut jv = Matrix3::zeros();
            let mut jw = Matrix3::zeros();
            for j in 0..=k {
                jv.set_column(j, &kin.z[j].cross(&(kin.com[k] - kin.p[j])));
                jw.set_column(j, &kin.z[j]);
            }
            let inertia = kin.rot[k] * body.inertia * kin.rot[k].transpose();
            m += jv.transpose() * jv * body.mass + jw.transpose() * inertia * jw;
        }
        m
    }

    /// The task-space mass matrix at a pose, its IK solution `q` and Jacobian `jq`.
    ///
    /// # Real-time
    /// No allocation.
    pub fn mass_matrix_at(
        &self,
        pm: &PlatformMotion,
        q: &Joints,
        jq: &SMatrix<f64, 12, 6>,
    ) -> SMatrix<f64, 6, 6> {
        let mut m = spatial_inertia(&self.carried, &pm.rot);
        for i in 0..4 {
            let ml = self.leg_mass_matrix(i, &q[3 * i..3 * i + 3]);
            let rows = jq.fixed_view::<3, 6>(3 * i, 0);
            m += rows.transpose() * ml * rows;
        }
        m
    }

    /// The task-space mass matrix `M(x)` at pose coordinates `p` relative to
    /// home (kg, kg·m, kg·m² blocks; twist coordinates `[v_o; ω]`).
    ///
    /// # Real-time
    /// No allocation.
    pub fn mass_matrix(&self, p: &Coords) -> Result<SMatrix<f64, 6, 6>, IkError> {
        let pm = self.platform_motion(p, &[0.0; 6], &[0.0; 6]);
        let q = inverse_unchecked(&self.model, &pm.pose)?;
        let jq = jacobian(&self.model, &pm.pose, &q);
        Ok(self.mass_matrix_at(&pm, &q, &jq))
    }

    /// The bias `h(x, t)` at a motion's pose and velocity (its acceleration
    /// is ignored), IK solution `q`, Jacobian `jq`.
    ///
    /// # Real-time
    /// No allocation.
    pub fn bias_at(
        &self,
        pm: &PlatformMotion,
        q: &Joints,
        jq: &SMatrix<f64, 12, 6>,
    ) -> SVector<f64, 6> {
        self.generalized_force(&pm.unaccelerated(), q, jq).1
    }

    /// The bias `h(x, t)` at pose coordinates `p` and rates `v` (relative to home).
    ///
    /// # Real-time
    /// No allocation.
    pub fn bias(&self, p: &Coords, v: &Coords) -> Result<SVector<f64, 6>, IkError> {
        let pm = self.platform_motion(p, v, &[0.0; 6]);
        let q = inverse_unchecked(&self.model, &pm.pose)?;
        let jq = jacobian(&self.model, &pm.pose, &q);
        Ok(self.bias_at(&pm, &q, &jq))
    }

    /// Kinetic and potential energy of the whole mechanism at pose
    /// coordinates `p` and rates `v` (relative to home).
    ///
    /// # Real-time
    /// No allocation.
    pub fn energy(&self, p: &Coords, v: &Coords) -> Result<Energy, IkError> {
        let pm = self.platform_motion(p, v, &[0.0; 6]);
        let q = inverse_unchecked(&self.model, &pm.pose)?;
        let jq = jacobian(&self.model, &pm.pose, &q);
        let mut kinetic = 0.0;
        let mut potential = 0.0;
        let g = self.gravity_w;
        let mut add = |body: &Body,
                       com_w: &Vector3<f64>,
                       v_c: &Vector3<f64>,
                       w: &Vector3<f64>,
                       inertia: &Matrix3<f64>| {
            kinetic += 0.5 * body.mass * v_c.norm_squared() + 0.5 * w.dot(&(inertia * w));
            potential -= body.mass * g.dot(com_w);
        };
        for i in 0..4 {
            let ld = &self.legs[i];
            let (kin, qd, _) = self.leg_motion(i, &pm, &q, &jq);
            let rates = leg_rates(&kin, &qd, &[0.0; 3]);
            for k in 0..3 {
                let body = &ld.bodies[k];
                let v_c = point_vel(&kin, &rates, k, &kin.com[k]);
                let inertia = kin.rot[k] * body.inertia * kin.rot[k].transpose();
                let com_w = self.mount_r * kin.com[k] + self.mount_t;
                add(body, &com_w, &v_c, &rates.w[k], &inertia);
            }
        }
        let b = &self.carried;
        let c = pm.rot * b.com;
        let v_c = pm.vel + pm.omega.cross(&c);
        let inertia = pm.rot * b.inertia * pm.rot.transpose();
        add(b, &(pm.pose.position() + c), &v_c, &pm.omega, &inertia);
        Ok(Energy { kinetic, potential })
    }
}

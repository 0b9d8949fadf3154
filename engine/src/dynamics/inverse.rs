//! Inverse dynamics of the closed chain: the joint torques that produce a
//! platform motion.
//!
//! 1. Second-order kinematics ([`super::motion`]): q̇, q̈ of every leg.
//! 2. Each leg's recursive Newton–Euler with no load at its tip:
//!    `τ_free` (its links' inertia, Coriolis, centripetal and gravity terms).
//! 3. The platform with its payload, one rigid body: the wrench about P's
//!    origin the legs must apply, `W = [m (a_c − g); I_c ω̇ + ω × I_c ω + c × m (a_c − g)]`.
//! 4. The four ball-joint forces `f_i` (legs on the platform, W) add
//!    `Jlegᵀ f_i` to their leg's torques, and must sum to `W`. With
//!    `τ = τ_free + Δτ` that constraint is `Jqᵀ Δτ = W`, i.e.
//!    `Jqᵀ τ = Q := W + Jqᵀ τ_free` — six equations, twelve torques: a
//!    six-dimensional family of internal forces (the legs pushing against
//!    each other through the platform) that does no work.
//! 5. The distribution: with equal kt·gear on every joint, the least
//!    Σ current² is the least ‖τ‖², the minimum-norm solution
//!    `τ = Jq (JqᵀJq)⁻¹ Q` (one 6×6 Cholesky solve). The ball-joint forces
//!    follow: `f_i = (Jleg⁻¹ Mᵀ)ᵀ (τ_i − τ_free,i)`.
//!
//! Near the current limit: the rule does not clip or reshape anything — it
//! spreads the load over all twelve joints, which is the right rule as long
//! as no joint saturates. [`Torques`] reports the peak current and a
//! `saturated` flag (peak above the description's `actuator.current_limit`);
//! a caller that sends these torques as feed-forward must bound them itself
//! (a saturated joint no longer delivers its share, the platform wrench is
//! then wrong however the rest is distributed) — the dry run refuses such a
//! motion, the controller clamps its feed-forward share.

use super::model::Dynamics;
use super::motion::{leg_rates, point_acc, LegKin, LegRates, PlatformMotion};
use crate::kinematics::{inverse_unchecked, jacobian, IkError};
use crate::pose::Coords;
use crate::robot::{Joints, NJ};
use nalgebra::{SMatrix, SVector, Vector3};

/// The joint torques of a motion, and what follows from them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Torques {
    /// Joint torques (N·m), robot order: the least-Στ² solution.
    pub tau: Joints,
    /// Motor currents `τ / (kt · gear)` (A).
    pub current: Joints,
    /// Force of each leg (robot order) on the platform at its ball joint (N, W).
    pub ball_force: [Vector3<f64>; 4],
    /// The generalised force `Q = Jqᵀ τ` (N, N·m about P's origin, W):
    /// `M ṫ + h` of [`super::lagrange`].
    pub wrench: [f64; 6],
    /// Largest |current| (A).
    pub peak_current: f64,
    /// Some joint needs more than `actuator.current_limit`.
    pub saturated: bool,
}

impl Dynamics {
    /// Newton–Euler of one leg's links, with the force `tip` (robot frame)
    /// that the leg exerts on the platform at its ball joint: the three joint
    /// torques.
    ///
    /// # Real-time
    /// No allocation.
    #[inline]
    pub(crate) fn leg_rnea(
        &self,
        i: usize,
        kin: &LegKin,
        rates: &LegRates,
        tip: &Vector3<f64>,
    ) -> [f64; 3] {
        let ld = &self.legs[i];
        let g = self.gravity_r;
        let mut f = *tip;
        let mut n = (kin.foot - kin.p[2]).cross(tip);
        let mut tau = [0.0; 3];
        for k in (0..3).rev() {
            let body = &ld.bodies[k];
            let c = kin.com[k];
            let a_c = point_acc(kin, rates, k, &c);
            let force = (a_c - g) * body.mass;
            let inertia = kin.rot[k] * body.inertia * kin.rot[k].transpose();
            let w = rates.w[k];
            let moment = inertia * rates.wd[k] + w.cross(&(inertia * w));
            if k < 2 {
                // Carry the child's force and moment to this link's origin.
                n += (kin.p[k + 1] - kin.p[k]).cross(&f);
            }
            n += moment + (c - kin.p[k]).cross(&force);
            f += force;
            tau[k] = kin.z[k].dot(&n);
        }
        tau
    }

    /// The wrench about P's origin (W) that moves rigid body `b` (given in
    /// P) with the platform along `pm`, against gravity.
    ///
    /// # Real-time
    /// No allocation.
    #[inline]
    pub(crate) fn body_wrench(
        &self,
        b: &super::body::Body,
        pm: &PlatformMotion,
    ) -> SVector<f64, 6> {
        let c = pm.rot * b.com;
        let (w, wd) = (pm.omega, pm.omega_dot);
        let a_c = pm.acc + wd.cross(&c) + w.cross(&w.cross(&c));
        let force = (a_c - self.gravity_w) * b.mass;
        let inertia = pm.rot * b.inertia * pm.rot.transpose();
        let moment = inertia * wd + w.cross(&(inertia * w)) + c.cross(&force);
        SVector::<f64, 6>::new(force.x, force.y, force.z, moment.x, moment.y, moment.z)
    }

    /// Each leg's unloaded Newton–Euler torques `τ_free` and the generalised
    /// force `Q = W + Jqᵀ τ_free` for motion `pm` at joints `q`, Jacobian `jq`.
    ///
    /// # Real-time
    /// No allocation.
    pub(crate) fn generalized_force(
        &self,
        pm: &PlatformMotion,
        q: &Joints,
        jq: &SMatrix<f64, 12, 6>,
    ) -> (SVector<f64, 12>, SVector<f64, 6>) {
        self.generalized_force_of(&self.carried, pm, q, jq)
    }

    /// [`Dynamics::generalized_force`] with `platform` as the rigid body the
    /// legs carry.
    ///
    /// # Real-time
    /// No allocation.
    pub(crate) fn generalized_force_of(
        &self,
        platform: &super::body::Body,
        pm: &PlatformMotion,
        q: &Joints,
        jq: &SMatrix<f64, 12, 6>,
    ) -> (SVector<f64, 12>, SVector<f64, 6>) {
        let mut tau_free = SVector::<f64, 12>::zeros();
        for i in 0..4 {
            let (kin, qd, qdd) = self.leg_motion(i, pm, q, jq);
            let rates = leg_rates(&kin, &qd, &qdd);
            let t = self.leg_rnea(i, &kin, &rates, &Vector3::zeros());
            tau_free.fixed_rows_mut::<3>(3 * i).copy_from_slice(&t);
        }
        let wrench = self.body_wrench(platform, pm) + jq.transpose() * tau_free;
        (tau_free, wrench)
    }

    /// The torques of motion `pm` at its IK solution `q` and Jacobian `jq`:
    /// the per-tick entry point (the tick has both already).
    ///
    /// A singular `JqᵀJq` (a leg at a singular configuration, which the IK
    /// refuses) gives NaN torques and `saturated = true`.
    ///
    /// # Real-time
    /// No allocation, no lock, no formatting: fixed-size types only.
    pub fn torques_at(&self, pm: &PlatformMotion, q: &Joints, jq: &SMatrix<f64, 12, 6>) -> Torques {
        let (tau_free, wrench) = self.generalized_force(pm, q, jq);
        let tau = match (jq.transpose() * jq).cholesky() {
            Some(ch) => jq * ch.solve(&wrench),
            None => SVector::<f64, 12>::repeat(f64::NAN),
        };
        let mut ball_force = [Vector3::zeros(); 4];
        for (i, f) in ball_force.iter_mut().enumerate() {
            let a_inv = jq.fixed_view::<3, 3>(3 * i, 0);
            let d = tau.fixed_rows::<3>(3 * i) - tau_free.fixed_rows::<3>(3 * i);
            *f = a_inv.transpose() * d;
        }
        let tau: Joints = tau.into();
        let current = self.currents(&tau);
        let peak_current = current.iter().fold(0.0f64, |m, i| m.max(i.abs()));
        Torques {
            tau,
            current,
            ball_force,
            wrench: wrench.into(),
            peak_current,
            saturated: peak_current.is_nan() || peak_current > self.current_limit,
        }
    }

    /// The torques of a motion given as pose coordinates relative to home,
    /// rates and accelerations (what `Setpoint` and the safety filter's
    /// `AxisState` hold): IK, Jacobian, [`Dynamics::torques_at`].
    ///
    /// # Real-time
    /// No allocation.
    pub fn inverse_dynamics(&self, p: &Coords, v: &Coords, a: &Coords) -> Result<Torques, IkError> {
        let pm = self.platform_motion(p, v, a);
        let q = inverse_unchecked(&self.model, &pm.pose)?;
        let jq = jacobian(&self.model, &pm.pose, &q);
        Ok(self.torques_at(&pm, &q, &jq))
    }

    /// The torques that hold the platform still at `p` (relative to home)
    /// against gravity.
    ///
    /// # Real-time
    /// No allocation.
    pub fn gravity(&self, p: &Coords) -> Result<Torques, IkError> {
        self.inverse_dynamics(p, &[0.0; 6], &[0.0; 6])
    }

    /// The joint-space torques `J_q ᵀ`-projected: `Jqᵀ τ` (the generalised
    /// force the joints exert on the platform coordinates).
    ///
    /// # Real-time
    /// No allocation.
    pub fn project(&self, jq: &SMatrix<f64, 12, 6>, tau: &[f64; NJ]) -> SVector<f64, 6> {
        jq.transpose() * SVector::<f64, 12>::from(*tau)
    }
}

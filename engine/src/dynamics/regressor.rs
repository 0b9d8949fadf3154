//! The identification regressor: the closed chain's dynamics are linear in
//! the payload's inertial parameters and in the joints' friction and
//! armature.
//!
//! The internal forces of the chain are not determined by its dynamics (they
//! depend on how the joints fight each other), so the identifiable relation
//! is the task-space projection of the measured torques:
//!
//! `Jqᵀ τ_measured = Jqᵀ (τ_rigid + τ_friction + τ_armature) = Y θ + y0`
//!
//! per sample, six equations: `y0` (6) the known part — the legs and the
//! bare platform of the description, `M ṫ + h` without payload — and
//! `Y` (6 × [`N_THETA`]) the columns of the unknowns `θ` ([`Theta`], in
//! [`THETA_NAMES`] order):
//!
//! | index | θ | unit |
//! |---|---|---|
//! | 0 | payload mass `m` | kg |
//! | 1–3 | first moment `m·c` (x, y, z in P) | kg·m |
//! | 4–9 | inertia about P's origin, P axes: `Ixx, Iyy, Izz, Ixy, Ixz, Iyz` | kg·m² |
//! | 10–12 | viscous friction per joint kind HAA, HFE, KFE: `τ = b q̇` | N·m·s/rad |
//! | 13–15 | Coulomb friction per joint kind: `τ = c · s(q̇)` | N·m |
//! | 16–18 | armature (reflected rotor inertia) per joint kind: `τ = I_a q̈` | kg·m² |
//!
//! `s(q̇) = tanh(q̇ / ε)` is a smooth sign with velocity scale `ε` (rad/s)
//! chosen by the caller (`ε = 0`: the plain sign). Friction is the torque
//! the motor spends on it (positive along the motion).
//!
//! Stack the samples' `Y` and `Jqᵀ τ_measured − y0` and solve by (weighted)
//! least squares; [`Theta::check`] says whether a fit is physically
//! consistent (mass, friction and armature not negative, the payload's
//! inertia about its centre of mass positive semi-definite and obeying the
//! triangle inequality).

use super::body::{inertia_entries, inertia_from_entries};
use super::model::Dynamics;
use super::motion::PlatformMotion;
use crate::kinematics::{forward, jacobian};
use crate::robot::Joints;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Number of identified parameters.
pub const N_THETA: usize = 19;

/// Names of the parameters in `θ` order.
pub const THETA_NAMES: [&str; N_THETA] = [
    "payload.mass",
    "payload.mcx",
    "payload.mcy",
    "payload.mcz",
    "payload.ixx",
    "payload.iyy",
    "payload.izz",
    "payload.ixy",
    "payload.ixz",
    "payload.iyz",
    "viscous.haa",
    "viscous.hfe",
    "viscous.kfe",
    "coulomb.haa",
    "coulomb.hfe",
    "coulomb.kfe",
    "armature.haa",
    "armature.hfe",
    "armature.kfe",
];

/// One sample's regressor: `Jqᵀ τ_measured = y θ + y0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Regressor {
    /// 6 × [`N_THETA`].
    pub y: SMatrix<f64, 6, N_THETA>,
    /// The known part (N, N·m about P's origin, W).
    pub y0: SVector<f64, 6>,
}

/// The identified parameters, named.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Theta {
    /// kg
    pub payload_mass: f64,
    /// `m · c` in P (kg·m).
    pub payload_first_moment: Vector3<f64>,
    /// Inertia about P's origin, P axes (kg·m²).
    pub payload_inertia: Matrix3<f64>,
    /// Per joint kind HAA, HFE, KFE.
    pub viscous: [f64; 3],
    pub coulomb: [f64; 3],
    pub armature: [f64; 3],
}

/// Why a parameter set is not physically consistent.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConsistencyError {
    #[error("{name} = {value:.4e} is negative: a mass, friction or armature cannot be; the data do not excite it enough, or the model lacks a term")]
    Negative { name: &'static str, value: f64 },
    #[error("the payload's inertia about its centre of mass is not positive semi-definite (principal moments {moments:?} kg·m²): the fit of its inertia is not trustworthy, fix it to a block estimate")]
    NotPositive { moments: [f64; 3] },
    #[error("the payload's principal moments {moments:?} kg·m² break the triangle inequality (no rigid body has them): fix the inertia to a block estimate")]
    Triangle { moments: [f64; 3] },
    #[error("a payload of zero mass with a non-zero first moment or inertia: fix the payload's centre of mass and inertia, or add mass")]
    Massless,
}

impl Theta {
    /// The payload of `dynamics` (its description's block), no friction, no armature.
    pub fn of(dynamics: &Dynamics) -> Theta {
        let p = dynamics.payload();
        Theta {
            payload_mass: p.mass,
            payload_first_moment: p.com * p.mass,
            payload_inertia: p.inertia_about_origin(),
            viscous: [0.0; 3],
            coulomb: [0.0; 3],
            armature: [0.0; 3],
        }
    }

    /// As a vector in [`THETA_NAMES`] order.
    pub fn to_vector(&self) -> SVector<f64, N_THETA> {
        let h = self.payload_first_moment;
        let mut t = SVector::<f64, N_THETA>::zeros();
        t.fixed_rows_mut::<4>(0)
            .copy_from_slice(&[self.payload_mass, h.x, h.y, h.z]);
        t.fixed_rows_mut::<6>(4)
            .copy_from_slice(&inertia_entries(&self.payload_inertia));
        t.fixed_rows_mut::<3>(10).copy_from_slice(&self.viscous);
        t.fixed_rows_mut::<3>(13).copy_from_slice(&self.coulomb);
        t.fixed_rows_mut::<3>(16).copy_from_slice(&self.armature);
        t
    }

    /// From a vector in [`THETA_NAMES`] order.
    pub fn from_vector(t: &SVector<f64, N_THETA>) -> Theta {
        Theta {
            payload_mass: t[0],
            payload_first_moment: Vector3::new(t[1], t[2], t[3]),
            payload_inertia: inertia_from_entries(&[t[4], t[5], t[6], t[7], t[8], t[9]]),
            viscous: [t[10], t[11], t[12]],
            coulomb: [t[13], t[14], t[15]],
            armature: [t[16], t[17], t[18]],
        }
    }

    /// The payload's centre of mass in P (m), if it has mass.
    pub fn payload_com(&self) -> Option<Vector3<f64>> {
        (self.payload_mass > 0.0).then(|| self.payload_first_moment / self.payload_mass)
    }

    /// The payload's inertia about its own centre of mass (kg·m²), if it has mass.
    pub fn payload_inertia_at_com(&self) -> Option<Matrix3<f64>> {
        let c = self.payload_com()?;
        Some(self.payload_inertia - super::body::parallel_axis(&c) * self.payload_mass)
    }

    /// Physical consistency: mass, friction and armature not negative; a
    /// massless payload has no first moment nor inertia; a massive one has
    /// an inertia about its centre of mass that is positive semi-definite
    /// and obeys the triangle inequality. `tol` is the relative slack of the
    /// inertia checks (e.g. 1e-9 for exact data, a few % for a fit).
    pub fn check(&self, tol: f64) -> Result<(), ConsistencyError> {
        let v = self.to_vector();
        for k in [0, 10, 11, 12, 13, 14, 15, 16, 17, 18] {
            if v[k] < 0.0 {
                return Err(ConsistencyError::Negative {
                    name: THETA_NAMES[k],
                    value: v[k],
                });
            }
        }
        let Some(i_c) = self.payload_inertia_at_com() else {
            let scale = self.payload_first_moment.norm() + self.payload_inertia.norm();
            return if scale == 0.0 {
                Ok(())
            } else {
                Err(ConsistencyError::Massless)
            };
        };
        let e = i_c.symmetric_eigenvalues();
        let moments = [e[0], e[1], e[2]];
        let slack = tol * e.abs().max();
        if moments.iter().any(|m| *m < -slack) {
            return Err(ConsistencyError::NotPositive { moments });
        }
        for k in 0..3 {
            if moments[k] > moments[(k + 1) % 3] + moments[(k + 2) % 3] + slack {
                return Err(ConsistencyError::Triangle { moments });
            }
        }
        Ok(())
    }

    /// The same with every mass, friction and armature clamped at zero: the
    /// simplest projection onto the consistent set for a bounded solve.
    pub fn clamped(&self) -> Theta {
        let c = |a: [f64; 3]| a.map(|x| x.max(0.0));
        Theta {
            payload_mass: self.payload_mass.max(0.0),
            viscous: c(self.viscous),
            coulomb: c(self.coulomb),
            armature: c(self.armature),
            ..*self
        }
    }
}

/// `I ω = L(ω) · [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`.
#[inline]
fn inertia_columns(w: &Vector3<f64>) -> SMatrix<f64, 3, 6> {
    SMatrix::<f64, 3, 6>::new(
        w.x, 0.0, 0.0, w.y, w.z, 0.0, //
        0.0, w.y, 0.0, w.x, 0.0, w.z, //
        0.0, 0.0, w.z, 0.0, w.x, w.y,
    )
}

/// A smooth sign: `tanh(v / eps)`, or the sign for `eps = 0`.
///
/// # Real-time
/// No allocation.
#[inline]
pub fn smooth_sign(v: f64, eps: f64) -> f64 {
    if eps > 0.0 {
        (v / eps).tanh()
    } else if v == 0.0 {
        0.0
    } else {
        v.signum()
    }
}

impl Dynamics {
    /// The regressor of one sample: platform motion `pm`, joint motion
    /// (`q`, `qd`, `qdd`), Jacobian `jq` at `q`; `coulomb_eps` the smooth
    /// sign's velocity scale (rad/s).
    ///
    /// # Real-time
    /// No allocation.
    pub fn regressor_at(
        &self,
        pm: &PlatformMotion,
        q: &Joints,
        qd: &Joints,
        qdd: &Joints,
        jq: &SMatrix<f64, 12, 6>,
        coulomb_eps: f64,
    ) -> Regressor {
        let (_, y0) = self.generalized_force_of(&self.platform, pm, q, jq);
        let mut y = SMatrix::<f64, 6, N_THETA>::zeros();
        // The payload: body-frame Newton–Euler, linear in (m, m c, I_o).
        let rt = pm.rot.transpose();
        let a_b = rt * (pm.acc - self.gravity_w);
        let w_b = rt * pm.omega;
        let al_b = rt * pm.omega_dot;
        let mut put = |col: usize, f_b: Vector3<f64>, n_b: Vector3<f64>| {
            let (f, n) = (pm.rot * f_b, pm.rot * n_b);
            y.fixed_view_mut::<3, 1>(0, col).copy_from(&f);
            y.fixed_view_mut::<3, 1>(3, col).copy_from(&n);
        };
        put(0, a_b, Vector3::zeros());
        for k in 0..3 {
            let e = Vector3::ith(k, 1.0);
            put(
                1 + k,
                al_b.cross(&e) + w_b.cross(&w_b.cross(&e)),
                e.cross(&a_b),
            );
        }
        let li = inertia_columns(&al_b) + w_b.cross_matrix() * inertia_columns(&w_b);
        for k in 0..6 {
            put(4 + k, Vector3::zeros(), li.column(k).into_owned());
        }
        // Joint friction and armature, per joint kind.
        for j in 0..12 {
            let kind = j % 3;
            let row = jq.row(j).transpose();
            for (col, value) in [
                (10 + kind, qd[j]),
                (13 + kind, smooth_sign(qd[j], coulomb_eps)),
                (16 + kind, qdd[j]),
            ] {
                let mut c = y.column_mut(col);
                c += row * value;
            }
        }
        Regressor { y, y0 }
    }

    /// The regressor of one sample measured in the joints (angles,
    /// velocities, accelerations, as a log gives them after filtering): the
    /// pose by forward kinematics, the twist and its derivative by least
    /// squares through `Jq` (`q̇ = Jq t`, `q̈ = Jq ṫ + J̇q t`). The friction
    /// and armature columns use the joint values as measured.
    ///
    /// # Real-time
    /// No allocation.
    pub fn regressor_from_joints(
        &self,
        q: &Joints,
        qd: &Joints,
        qdd: &Joints,
        coulomb_eps: f64,
    ) -> Regressor {
        self.regressor_and_jacobian_from_joints(q, qd, qdd, coulomb_eps)
            .0
    }

    /// [`Dynamics::regressor_from_joints`], and the Jacobian `Jq` at the
    /// pose of `q` it was built with (to project the measured torques).
    ///
    /// # Real-time
    /// No allocation.
    pub fn regressor_and_jacobian_from_joints(
        &self,
        q: &Joints,
        qd: &Joints,
        qdd: &Joints,
        coulomb_eps: f64,
    ) -> (Regressor, SMatrix<f64, 12, 6>) {
        let est = forward(&self.model, q);
        let pose = est.pose;
        let jq = jacobian(&self.model, &pose, q);
        let jt = jq.transpose();
        let lsq = |rhs: SVector<f64, 12>| match (jt * jq).cholesky() {
            Some(ch) => ch.solve(&(jt * rhs)),
            None => SVector::<f64, 6>::repeat(f64::NAN),
        };
        let t = lsq(SVector::<f64, 12>::from(*qd));
        let mut pm = PlatformMotion {
            pose,
            rot: pose.rotation(),
            vel: Vector3::new(t[0], t[1], t[2]),
            omega: Vector3::new(t[3], t[4], t[5]),
            acc: Vector3::zeros(),
            omega_dot: Vector3::zeros(),
        };
        // J̇q t: the joint accelerations at ṫ = 0.
        let bias = self.joint_motion_at(&pm, q, &jq).qdd;
        let mut rhs = SVector::<f64, 12>::zeros();
        for j in 0..12 {
            rhs[j] = qdd[j] - bias[j];
        }
        let td = lsq(rhs);
        pm.acc = Vector3::new(td[0], td[1], td[2]);
        pm.omega_dot = Vector3::new(td[3], td[4], td[5]);
        (self.regressor_at(&pm, q, qd, qdd, &jq, coulomb_eps), jq)
    }
}

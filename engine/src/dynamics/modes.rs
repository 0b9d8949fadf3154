//! The platform's small motions about a commanded pose: the joints' PD
//! law linearised at the loaded equilibrium, with gravity.
//!
//! With the drivers' PD alone (`--control pd`) the joints hold the
//! reference `q_r = IK(x_r)` with `τ = kp (q_r − q) + kd (q̇_r − q̇)`; the
//! platform settles where that torque carries the weight. In pose
//! coordinates `p` (relative to home, m and rad, as `stream::Setpoint`
//! carries them) the generalised force on the platform is
//!
//! `F(p) = Jpᵀ kp (q_r − q(p)) − Q_g(p)`,  `Jp = ∂q/∂p`,
//!
//! with `Q_g` the generalised force that holds the mechanism against gravity
//! ([`Dynamics::gravity`]). [`Dynamics::linearise`] finds the equilibrium
//! `F(p₀) = 0` (Newton steps) and there:
//!
//! - the stiffness `K = −∂F/∂p` (central differences): the elastic
//!   `Jpᵀ kp Jp` plus the geometric terms of the load — the weight acting
//!   through the changing geometry, and the holding torque `kp (q_r − q)`
//!   through the changing Jacobian. Both vanish without gravity, where the
//!   equilibrium is the commanded pose;
//! - the damping `D = Jpᵀ kd Jp` and the mass matrix `M = Tᵀ M_twist T`
//!   ([`Dynamics::mass_matrix`], `T = ∂[v_o; ω]/∂ṗ`);
//! - the input matrices: a small motion `δx_r` of the reference pushes with
//!   `Jpᵀ kp Jp δx_r + D δẋ_r` (the reference's joint rates being `Jp ẋ_r`).
//!
//! So `M δp̈ + D δṗ + K δp = Kr δx_r + D δẋ_r`: [`Linearisation::modes`]
//! are the poles of that system, [`Linearisation::response`] its transfer
//! function from one reference axis to one pose axis — what the report's
//! frequency response estimates on the simulator or the machine.
//!
//! [`Linearisation::delay_margins`] asks how late the PD law may act before
//! a mode goes unstable. In the mass-normalised undamped shapes `φ` of
//! `(M, K)` a mode has the PD's spring `k = φᵀ Kr φ`, the load's part
//! `g = φᵀ (K − Kr) φ = ω² − k` and the damping `d = φᵀ D φ` (the small
//! coupling of the modes through `D` left out). With the PD acting `τ`
//! late, `s² + g + (k + d s) e^{−sτ} = 0`: the loop gain
//! `|k + jdω| / |ω² − g|` crosses 1 at
//! `ω_c² = a + √(a² − g² + k²)`, `a = g + d²/2`, with the phase margin
//! `φ_m = atan2(d ω_c, k)`, and the mode reaches the edge of stability at
//! the delay `τ = φ_m / ω_c`. A test checks it against the delayed 6-DoF
//! system integrated in time.
//!
//! ```
//! use engine::dynamics::Dynamics;
//! use engine::robot::RobotModel;
//! let model = RobotModel::default_model().with_payload(1.2);
//! let g = model.gains;
//! let lin = Dynamics::new(&model).linearise(&[0.0; 6], g.kp, g.kd).unwrap();
//! // The PD alone lets the platform sag under the weight (z of P is down).
//! assert!(lin.sag()[2].abs() > 1e-3);
//! let lowest = lin.modes()[0];
//! assert!(lowest.frequency_hz > 0.5 && lowest.zeta > 0.0 && lowest.zeta < 1.0);
//! ```

use super::model::Dynamics;
use crate::kinematics::{inverse_unchecked, IkError};
use crate::pose::{Coords, Pose};
use crate::robot::{Joints, NJ};
use nalgebra::{Complex, SMatrix, SVector};
use std::f64::consts::TAU;

type M6 = SMatrix<f64, 6, 6>;

/// Finite-difference step of the pose coordinates (m, rad).
const STEP: f64 = 1e-6;
/// Newton steps towards the equilibrium, and the residual (N, N·m) that ends them.
const NEWTON_STEPS: usize = 20;
const NEWTON_TOL: f64 = 1e-9;

/// The linear model of the platform about its loaded equilibrium, in pose
/// coordinates relative to home (m, rad; forces N and N·m dual to them).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Linearisation {
    /// The commanded pose `x_r`.
    pub reference: Coords,
    /// The equilibrium `p₀` under the PD law and gravity.
    pub equilibrium: Coords,
    /// Joint angles there (rad).
    pub q: Joints,
    /// `M` (kg, kg·m, kg·m²).
    pub mass: M6,
    /// `K = −∂F/∂p` (N/m, N, N·m/rad), elastic and geometric.
    pub stiffness: M6,
    /// `D = Jpᵀ kd Jp` (N·s/m … N·m·s/rad).
    pub damping: M6,
    /// `Kr = Jpᵀ kp Jp`: the push of a reference displacement.
    pub reference_stiffness: M6,
}

/// How much delay of the PD law one mode tolerates
/// ([`Linearisation::delay_margins`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DelayMargin {
    /// The mode's undamped natural frequency (Hz).
    pub frequency_hz: f64,
    /// Where the PD loop's gain crosses 1 (Hz).
    pub crossover_hz: f64,
    /// The phase margin there (degrees).
    pub phase_margin_deg: f64,
    /// The delay of the PD law that brings the mode to the edge of
    /// stability (s).
    pub delay: f64,
    /// Mass-normalised undamped mode shape (pose coordinates).
    pub shape: [f64; 6],
}

/// One mode of vibration: a pole pair of the linear model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mode {
    /// Undamped natural frequency `|λ| / 2π` (Hz).
    pub frequency_hz: f64,
    /// Damping ratio `−Re λ / |λ|`.
    pub zeta: f64,
    /// Undamped mode shape (pose coordinates, unit length).
    pub shape: [f64; 6],
}

impl Dynamics {
    /// The PD law's generalised force on pose coordinates `p`, holding the
    /// reference joints `qr` with stiffness `kp` against gravity; the
    /// joints at `p` and `Jp = ∂q/∂p`.
    fn pd_force(
        &self,
        p: &Coords,
        qr: &Joints,
        kp: f64,
    ) -> Result<(SVector<f64, 6>, Joints, SMatrix<f64, 12, 6>), IkError> {
        let q = self.ik(p)?;
        let jp = self.pose_jacobian(p)?;
        let dq = SVector::<f64, NJ>::from_fn(|j, _| qr[j] - q[j]);
        let t = self.rate_map(p);
        let hold = self.gravity(p)?;
        let qg = SVector::<f64, 6>::from(hold.wrench);
        Ok((jp.transpose() * dq * kp - t.transpose() * qg, q, jp))
    }

    fn ik(&self, p: &Coords) -> Result<Joints, IkError> {
        inverse_unchecked(&self.model, &Pose::from_relative(&self.model.home, *p))
    }

    /// `Jp = ∂q/∂p` by central differences of the IK.
    fn pose_jacobian(&self, p: &Coords) -> Result<SMatrix<f64, 12, 6>, IkError> {
        let mut jp = SMatrix::<f64, 12, 6>::zeros();
        for k in 0..6 {
            let (mut a, mut b) = (*p, *p);
            a[k] += STEP;
            b[k] -= STEP;
            let (qa, qb) = (self.ik(&a)?, self.ik(&b)?);
            for j in 0..NJ {
                jp[(j, k)] = (qa[j] - qb[j]) / (2.0 * STEP);
            }
        }
        Ok(jp)
    }

    /// `T`: pose-coordinate rates to the twist `[v_o; ω]` (W).
    fn rate_map(&self, p: &Coords) -> M6 {
        let mut t = M6::zeros();
        for k in 0..6 {
            let mut v = [0.0; 6];
            v[k] = 1.0;
            let tw = self.platform_motion(p, &v, &[0.0; 6]).twist();
            for (i, x) in tw.iter().enumerate() {
                t[(i, k)] = *x;
            }
        }
        t
    }

    /// The linear model about the equilibrium of the PD law (`kp` N·m/rad,
    /// `kd` N·m·s/rad, the same on every joint) holding the pose `reference`
    /// (relative to home) under the description's gravity. See the module
    /// documentation.
    pub fn linearise(
        &self,
        reference: &Coords,
        kp: f64,
        kd: f64,
    ) -> Result<Linearisation, IkError> {
        let qr = self.ik(reference)?;
        let stiffness_at = |p: &Coords| -> Result<M6, IkError> {
            let mut k = M6::zeros();
            for c in 0..6 {
                let (mut a, mut b) = (*p, *p);
                a[c] += STEP;
                b[c] -= STEP;
                let fa = self.pd_force(&a, &qr, kp)?.0;
                let fb = self.pd_force(&b, &qr, kp)?.0;
                k.set_column(c, &(-(fa - fb) / (2.0 * STEP)));
            }
            Ok(k)
        };
        let mut p = *reference;
        for _ in 0..NEWTON_STEPS {
            let f = self.pd_force(&p, &qr, kp)?.0;
            if f.norm() < NEWTON_TOL {
                break;
            }
            let k = stiffness_at(&p)?;
            let Some(dp) = k.lu().solve(&f) else { break };
            for (x, d) in p.iter_mut().zip(dp.iter()) {
                *x += d;
            }
        }
        let (_, q, jp) = self.pd_force(&p, &qr, kp)?;
        let k = stiffness_at(&p)?;
        let t = self.rate_map(&p);
        let m_twist = self.mass_matrix(&p)?;
        let jtj = jp.transpose() * jp;
        Ok(Linearisation {
            reference: *reference,
            equilibrium: p,
            q,
            mass: t.transpose() * m_twist * t,
            stiffness: (k + k.transpose()) * 0.5,
            damping: jtj * kd,
            reference_stiffness: jtj * kp,
        })
    }
}

impl Linearisation {
    /// Equilibrium minus reference (m, rad).
    pub fn sag(&self) -> Coords {
        let mut s = [0.0; 6];
        for (i, v) in s.iter_mut().enumerate() {
            *v = self.equilibrium[i] - self.reference[i];
        }
        s
    }

    /// The six modes, lowest first: the poles of `M s² + D s + K`, each
    /// with the undamped shape nearest in frequency.
    pub fn modes(&self) -> [Mode; 6] {
        let Some(minv) = self.mass.try_inverse() else {
            return [Mode {
                frequency_hz: f64::NAN,
                zeta: f64::NAN,
                shape: [f64::NAN; 6],
            }; 6];
        };
        // State [δp; δṗ]: A = [[0, I], [−M⁻¹K, −M⁻¹D]].
        let mut a = SMatrix::<f64, 12, 12>::zeros();
        a.fixed_view_mut::<6, 6>(0, 6)
            .copy_from(&SMatrix::<f64, 6, 6>::identity());
        a.fixed_view_mut::<6, 6>(6, 0)
            .copy_from(&(-minv * self.stiffness));
        a.fixed_view_mut::<6, 6>(6, 6)
            .copy_from(&(-minv * self.damping));
        let poles = a.complex_eigenvalues();
        let mut up: Vec<Complex<f64>> = poles.iter().copied().filter(|l| l.im > 0.0).collect();
        up.sort_by(|x, y| x.norm().total_cmp(&y.norm()));
        // Undamped shapes: K φ = ω² M φ through the Cholesky factor of M.
        let shapes = self.mass.cholesky().map(|ch| {
            let l = ch.l();
            let li = l.try_inverse().unwrap_or_else(M6::zeros);
            let s = li * self.stiffness * li.transpose();
            let e = ((s + s.transpose()) * 0.5).symmetric_eigen();
            let mut v: Vec<(f64, SVector<f64, 6>)> = (0..6)
                .map(|i| {
                    let phi = li.transpose() * e.eigenvectors.column(i);
                    (e.eigenvalues[i], phi / phi.norm())
                })
                .collect();
            v.sort_by(|x, y| x.0.total_cmp(&y.0));
            v
        });
        let mut out = [Mode {
            frequency_hz: f64::NAN,
            zeta: f64::NAN,
            shape: [f64::NAN; 6],
        }; 6];
        for (i, m) in out.iter_mut().enumerate() {
            if let Some(l) = up.get(i) {
                m.frequency_hz = l.norm() / TAU;
                m.zeta = -l.re / l.norm();
            }
            if let Some(v) = shapes.as_ref().and_then(|s| s.get(i)) {
                m.shape = v.1.into();
            }
        }
        out
    }

    /// Each mode's margin against a delay of the joints' PD law, lowest
    /// mode first (see the module documentation). NaN if `M` is not
    /// positive definite.
    pub fn delay_margins(&self) -> [DelayMargin; 6] {
        let mut out = [DelayMargin {
            frequency_hz: f64::NAN,
            crossover_hz: f64::NAN,
            phase_margin_deg: f64::NAN,
            delay: f64::NAN,
            shape: [f64::NAN; 6],
        }; 6];
        let Some(ch) = self.mass.cholesky() else {
            return out;
        };
        let Some(li) = ch.l().try_inverse() else {
            return out;
        };
        let s = li * self.stiffness * li.transpose();
        let e = ((s + s.transpose()) * 0.5).symmetric_eigen();
        let mut order: Vec<usize> = (0..6).collect();
        order.sort_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]));
        for (m, &i) in out.iter_mut().zip(order.iter()) {
            // φᵀ M φ = 1.
            let phi = li.transpose() * e.eigenvectors.column(i);
            let quad = |a: &M6| (phi.transpose() * a * phi)[0];
            let (w2, k, d) = (
                quad(&self.stiffness),
                quad(&self.reference_stiffness),
                quad(&self.damping),
            );
            let g = w2 - k;
            let a = g + 0.5 * d * d;
            let wc = (a + (a * a - g * g + k * k).sqrt()).sqrt();
            let pm = (d * wc).atan2(k);
            *m = DelayMargin {
                frequency_hz: w2.max(0.0).sqrt() / TAU,
                crossover_hz: wc / TAU,
                phase_margin_deg: pm.to_degrees(),
                delay: pm / wc,
                shape: phi.into(),
            };
        }
        out
    }

    /// The transfer function from reference axis `from` to pose axis `to`
    /// at `f_hz`: `[(M s² + D s + K)⁻¹ (Kr + D s)]_(to, from)`, s = j2πf.
    pub fn response(&self, f_hz: f64, from: usize, to: usize) -> Complex<f64> {
        let s = Complex::new(0.0, TAU * f_hz);
        let c = |m: &M6| m.map(|v| Complex::new(v, 0.0));
        let z = c(&self.mass) * (s * s) + c(&self.damping) * s + c(&self.stiffness);
        let b = c(&self.reference_stiffness) + c(&self.damping) * s;
        match z.lu().solve(&b.column(from).into_owned()) {
            Some(x) => x[to],
            None => Complex::new(f64::NAN, f64::NAN),
        }
    }
}

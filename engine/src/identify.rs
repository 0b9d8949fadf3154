//! Identification: the machine's payload, joint friction and armature fitted
//! from a logged run, by least squares on the dynamics regressor
//! ([`crate::dynamics::Regressor`]).
//!
//! [`identify`] takes what a real robot gives — joint angles, velocities and
//! motor currents, never the simulator's true pose — and:
//!
//! 1. low-passes the angles, velocities and currents with the report's
//!    zero-phase Butterworth ([`LowPass`]; order 2, 10 Hz by default),
//!    differentiates the filtered velocities for the accelerations, and drops
//!    the filter's edge transients (0.25 s at each end) and the rows in safe
//!    mode or at a fault;
//! 2. keeps every `decimate`-th row (4: 250 Hz, well above the 10 Hz band)
//!    where every joint moves at least [`IdentifyOptions::reversal_speed`]
//!    (clear of the sticking of dry friction at reversals), and builds each one's regressor from the joints
//!    ([`Dynamics::regressor_and_jacobian_from_joints`]: pose by forward
//!    kinematics, twist through `Jq`), with the measured torques
//!    `τ = kt · gear · i` projected to `Jqᵀ τ − y0 = Y θ`;
//! 3. solves the weighted least squares with the weight `(JqᵀJq)⁻¹ / (kt·gear)²`
//!    per sample: `rᵀ (JqᵀJq)⁻¹ r` is the squared norm of the smallest joint
//!    torques whose projection is the residual `r`, so the fit minimises the
//!    RMS of the currents its model leaves unexplained (the internal forces
//!    the joints fight each other with are in `Jqᵀ`'s null space and drop
//!    out), and [`Fit::rms_after`] is that RMS;
//! 4. keeps it physically consistent (mass, friction and armature ≥ 0) by
//!    an active set: the most negative of them is fixed at 0 and the rest
//!    refitted, until none is negative; and fits the payload's inertia only
//!    when the data excite it (the scaled condition number with it at most
//!    [`IdentifyOptions::max_condition`]) and the result is a rigid body's
//!    ([`Theta::check`]) — otherwise the inertia is the description's solid
//!    block of the identified mass and centre of mass, refitted to a fixed
//!    point.
//!
//! The standard errors are `σ √((YᵀWY)⁻¹)ₖₖ` with `σ²` the weighted residual
//! variance: they take the residuals as independent, which filtered samples
//! are not, so they are a lower bound (the spread between runs is the honest
//! figure; see `docs/identify.md`).
//!
//! A log that cannot determine a parameter (a motion that leaves its column
//! of the regressor dependent on others) is refused with
//! [`IdentifyError::Unidentifiable`], naming the parameters and the motion
//! that would excite them.

use crate::dynamics::{body, Dynamics, Theta, N_THETA, THETA_NAMES};
use crate::log::read::LogError;
use crate::log::read::RunLog;
use crate::log::TickFlags;
use crate::report::smooth::{LowPass, SmoothError};
use crate::robot::{Joints, RobotModel, NJ};
use nalgebra::{DMatrix, DVector, SMatrix, SVector, Vector3};
use std::fmt::Write as _;

/// Settings of [`identify`]; [`Default`] is what `mpscript identify` uses.
#[derive(Clone, Debug)]
pub struct IdentifyOptions {
    /// Butterworth order of the zero-phase low-pass (2).
    pub order: usize,
    /// Its cutoff (Hz): 10, above the excitation's 3.1 Hz and its harmonics.
    pub cutoff_hz: f64,
    /// Every `decimate`-th filtered row is fitted (4: 250 Hz at 1 kHz).
    pub decimate: usize,
    /// Velocity scale of the Coulomb term's smooth sign `tanh(q̇ / ε)`
    /// (rad/s): the feed-forward's, [`crate::control::FF_COULOMB_EPS`].
    pub coulomb_eps: f64,
    /// Shortest usable log (s): 5.
    pub min_seconds: f64,
    /// Largest scaled condition number a fitted set may have (1e4); above it
    /// the payload's inertia is fixed to the block, and if the rest is still
    /// above it the log is refused.
    pub max_condition: f64,
    /// The drivers' joint-side PD gains of the run `(kp, kd)` (N·m/rad,
    /// N·m·s/rad), or `None` to take the logged currents as they are. A
    /// logged current is the drivers' at the end of its control period; over
    /// the period (its reference fixed) the PD's current falls by
    /// `(kp q̇ + kd q̈) T / (kt·gear)`, so the period's mean, which moves the
    /// joints, is the logged one plus a share of that: half for a law that
    /// runs continuously ([`DriverLaw::Continuous`]), less for one that runs
    /// in steps ([`DriverLaw::Steps`]). At the stiff gains (10, 0.5) and
    /// T = 1 ms, half of it is a viscous 0.005 N·m·s/rad and an armature
    /// 2.5e-4 kg·m² the fit would otherwise miss.
    pub pd_gains: Option<(f64, f64)>,
    /// How the drivers' law ran within a control period.
    pub driver_law: DriverLaw,
    /// Samples where any joint's filtered speed is below this (rad/s, 0.2)
    /// are left out: around a reversal a joint with dry friction sticks, and
    /// its friction is then no function of its velocity — it turns with
    /// the drive, ahead of the velocity, like the acceleration, and the fit
    /// read it as armature (+30 % on HAA and HFE with it, within 3 % without;
    /// see `docs/identify.md`). The log's span still counts for
    /// [`IdentifyOptions::min_seconds`].
    pub reversal_speed: f64,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        IdentifyOptions {
            order: 2,
            cutoff_hz: 10.0,
            decimate: 4,
            coulomb_eps: crate::control::FF_COULOMB_EPS,
            min_seconds: 5.0,
            max_condition: 1e4,
            pd_gains: None,
            driver_law: DriverLaw::Continuous,
            reversal_speed: 0.2,
        }
    }
}

/// How the drivers' PD law runs within one control period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DriverLaw {
    /// Continuously: the simulator's drivers, implicit joint motors of its
    /// solver.
    Continuous,
    /// In `n` steps per period, each computed at the start of its step and
    /// held through it, the last one's current logged: a board's drivers
    /// (the description's `actuator.driver_rate_hz` × the period).
    Steps(f64),
}

impl DriverLaw {
    /// The period's mean current less the logged one, as a share of the
    /// PD's fall over the period: ½ continuously; in `n` steps of falling
    /// currents `i₁ … iₙ`, `mean − iₙ = (n − 1) / 2n` of the fall (0.45 at
    /// 10 steps, 0.4 at 5, none at 1).
    pub fn mean_share(self) -> f64 {
        match self {
            DriverLaw::Continuous => 0.5,
            DriverLaw::Steps(n) if n >= 1.0 => (n - 1.0) / (2.0 * n),
            DriverLaw::Steps(_) => 0.0,
        }
    }
}

/// Why a log could not be identified.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    #[error(transparent)]
    Log(#[from] LogError),
    #[error("{source_name}: {0}", source_name = .1)]
    Filter(SmoothError, String),
    #[error("{source_name}: the log has no {what} column (`{column}`): identification needs the joint angles, velocities and motor currents of a run logged by `mpscript run`")]
    MissingColumns {
        source_name: String,
        what: &'static str,
        column: &'static str,
    },
    #[error("{source_name}: the log has no measured motor current (every one is 0 or the commanded feed-forward's echo): it was recorded on a backend that measures none (`--backend kinematic`); record the run on the simulator or the robot")]
    NoCurrents { source_name: String },
    #[error("{source_name}: row {row}: {column} is not finite ({value}): identification needs every joint angle, velocity and current")]
    NonFinite {
        source_name: String,
        row: usize,
        column: String,
        value: f64,
    },
    #[error("{source_name}: {seconds:.2} s of usable motion (not in safe mode, clear of the filter's edges), identification needs at least {need:.1} s: record a longer run, e.g. `ident::excite(20)` from stdlib/ident.rhai")]
    TooShort {
        source_name: String,
        seconds: f64,
        need: f64,
    },
    #[error("{source_name}: the motion does not excite {} (scaled condition number {condition:.3e}, at most {max:.0e} is usable): {}; `ident::excite(20)` from stdlib/ident.rhai excites them all", .params.join(", "), .hints.join("; "))]
    Unidentifiable {
        source_name: String,
        params: Vec<&'static str>,
        hints: Vec<&'static str>,
        condition: f64,
        max: f64,
    },
}

/// How a parameter's value was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// Fitted freely.
    Fitted,
    /// Fitted value would be negative: fixed at 0 (physical consistency).
    AtZero,
    /// Not excited enough: the description's block of the fitted mass and
    /// centre of mass (payload inertia only).
    Block,
}

/// The result of [`identify`].
#[derive(Clone, Debug)]
pub struct Fit {
    pub theta: Theta,
    /// Standard error per parameter ([`THETA_NAMES`] order); 0 where not fitted.
    pub std_error: [f64; N_THETA],
    pub status: [Status; N_THETA],
    /// Residual current RMS per joint (A) of the description's model
    /// (its payload, its `[sim]` friction and armature).
    pub rms_before: f64,
    /// The same with the identified parameters.
    pub rms_after: f64,
    /// Scaled condition number of the fitted set (columns scaled to unit norm).
    pub condition: f64,
    /// Samples fitted, and the seconds of log they span.
    pub samples: usize,
    pub seconds: f64,
    /// The payload block's size the inertia and the fragment use (m).
    pub payload_size: Vector3<f64>,
    /// How fast the joints' own time ran against the log's clock
    /// ([`time_rate`]): its mean, lowest and highest over the log (its
    /// first and last 0.25 s left out).
    pub time_rate: (f64, f64, f64),
}

/// Motion that excites each parameter ([`THETA_NAMES`] order).
const HINTS: [&str; N_THETA] = [
    "payload.mass needs the home hold and vertical (z) motion",
    "payload.mcx needs pitch tilts",
    "payload.mcy needs roll tilts",
    "payload.mcz needs roll and pitch tilts with x and y accelerations",
    "payload inertia needs angular accelerations on roll, pitch and yaw",
    "payload inertia needs angular accelerations on roll, pitch and yaw",
    "payload inertia needs angular accelerations on roll, pitch and yaw",
    "payload inertia needs angular accelerations on roll, pitch and yaw",
    "payload inertia needs angular accelerations on roll, pitch and yaw",
    "payload inertia needs angular accelerations on roll, pitch and yaw",
    "viscous friction needs every joint kind moving both ways at several speeds (all six axes)",
    "viscous friction needs every joint kind moving both ways at several speeds (all six axes)",
    "viscous friction needs every joint kind moving both ways at several speeds (all six axes)",
    "Coulomb friction needs every joint kind reversing often (sines on all six axes)",
    "Coulomb friction needs every joint kind reversing often (sines on all six axes)",
    "Coulomb friction needs every joint kind reversing often (sines on all six axes)",
    "armature needs fast joint accelerations (sines of 2 Hz and more on all six axes)",
    "armature needs fast joint accelerations (sines of 2 Hz and more on all six axes)",
    "armature needs fast joint accelerations (sines of 2 Hz and more on all six axes)",
];

/// Parameters that may not be negative.
const NON_NEGATIVE: [usize; 10] = [0, 10, 11, 12, 13, 14, 15, 16, 17, 18];
/// The payload's inertia about P's origin.
const INERTIA: std::ops::Range<usize> = 4..10;

type Normal = SMatrix<f64, N_THETA, N_THETA>;
type Vec19 = SVector<f64, N_THETA>;

/// The weighted normal equations of the whole log: `N = Σ YᵀWY`,
/// `r = Σ YᵀWb`, `s = Σ bᵀWb`, over `n` samples.
#[derive(Clone, Copy)]
struct System {
    n: Normal,
    r: Vec19,
    s: f64,
    samples: usize,
}

impl System {
    fn zero() -> System {
        System {
            n: Normal::zeros(),
            r: Vec19::zeros(),
            s: 0.0,
            samples: 0,
        }
    }

    fn add(&mut self, o: &System) {
        self.n += o.n;
        self.r += o.r;
        self.s += o.s;
        self.samples += o.samples;
    }

    /// Weighted residual sum of squares at `theta` (A²).
    fn residual(&self, theta: &Vec19) -> f64 {
        (self.s - 2.0 * theta.dot(&self.r) + (theta.transpose() * self.n * theta)[0]).max(0.0)
    }

    /// RMS per joint of the unexplained current (A).
    fn rms(&self, theta: &Vec19) -> f64 {
        (self.residual(theta) / (NJ * self.samples.max(1)) as f64).sqrt()
    }

    /// Scaled condition number of the `free` columns, and the parameters
    /// that the weakest directions are made of (empty when well posed).
    fn condition(&self, free: &[usize], max: f64) -> (f64, Vec<usize>) {
        let k = free.len();
        let d: Vec<f64> = free.iter().map(|&i| self.n[(i, i)].sqrt()).collect();
        let dead: Vec<usize> = free
            .iter()
            .zip(&d)
            .filter(|(_, d)| d.is_nan() || **d <= 1e-12)
            .map(|(&i, _)| i)
            .collect();
        if !dead.is_empty() {
            return (f64::INFINITY, dead);
        }
        let s = DMatrix::from_fn(k, k, |a, b| self.n[(free[a], free[b])] / (d[a] * d[b]));
        let e = s.symmetric_eigen();
        let (lo, hi) = e
            .eigenvalues
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(l, h), &x| (l.min(x), h.max(x)));
        let cond = if lo > 0.0 {
            (hi / lo).sqrt()
        } else {
            f64::INFINITY
        };
        let mut weak = Vec::new();
        for (c, &lambda) in e.eigenvalues.iter().enumerate() {
            if lambda.is_nan() || lambda <= 0.0 || (hi / lambda).sqrt() > max {
                for a in 0..k {
                    if e.eigenvectors[(a, c)].abs() > 0.3 && !weak.contains(&free[a]) {
                        weak.push(free[a]);
                    }
                }
            }
        }
        weak.sort_unstable();
        (cond, weak)
    }

    /// Least squares over `free`, the others held at `theta`'s values.
    fn solve(&self, free: &[usize], theta: &Vec19) -> Option<Vec19> {
        let k = free.len();
        let fixed: Vec<usize> = (0..N_THETA).filter(|i| !free.contains(i)).collect();
        let a = DMatrix::from_fn(k, k, |x, y| self.n[(free[x], free[y])]);
        let b = DVector::from_fn(k, |x, _| {
            self.r[free[x]]
                - fixed
                    .iter()
                    .map(|&f| self.n[(free[x], f)] * theta[f])
                    .sum::<f64>()
        });
        let sol = a.cholesky()?.solve(&b);
        let mut out = *theta;
        for (x, &i) in free.iter().enumerate() {
            out[i] = sol[x];
        }
        Some(out)
    }

    /// Standard errors of `free` at `theta`.
    fn std_errors(&self, free: &[usize], theta: &Vec19) -> [f64; N_THETA] {
        let k = free.len();
        let dof = (6 * self.samples).saturating_sub(k).max(1) as f64;
        let sigma2 = self.residual(theta) / dof;
        let a = DMatrix::from_fn(k, k, |x, y| self.n[(free[x], free[y])]);
        let mut se = [0.0; N_THETA];
        if let Some(inv) = a.try_inverse() {
            for (x, &i) in free.iter().enumerate() {
                se[i] = (sigma2 * inv[(x, x)].max(0.0)).sqrt();
            }
        }
        se
    }
}

/// The description's solid block of mass `m` with centre of mass `c` (in P):
/// its inertia about P's origin, in [`THETA_NAMES`] order.
fn block_inertia(m: f64, c: &Vector3<f64>, size: &Vector3<f64>) -> [f64; 6] {
    let (a, b, h) = (size.x, size.y, size.z);
    let own = Vector3::new(b * b + h * h, a * a + h * h, a * a + b * b) * (m / 12.0);
    let i = nalgebra::Matrix3::from_diagonal(&own) + body::parallel_axis(c) * m;
    body::inertia_entries(&i)
}

fn with_block(theta: &Vec19, size: &Vector3<f64>) -> Vec19 {
    let m = theta[0].max(0.0);
    let c = if m > 1e-6 {
        Vector3::new(theta[1], theta[2], theta[3]) / m
    } else {
        Vector3::zeros()
    };
    let mut t = *theta;
    for (k, v) in block_inertia(m, &c, size).into_iter().enumerate() {
        t[4 + k] = v;
    }
    t
}

/// The filtered joints of a log: angles, velocities, accelerations,
/// currents, per joint.
struct JointTraces {
    q: [Vec<f64>; NJ],
    qd: [Vec<f64>; NJ],
    qdd: [Vec<f64>; NJ],
    i: [Vec<f64>; NJ],
    /// [`Fit::time_rate`].
    rate: (f64, f64, f64),
}

/// How fast the time of the joints' samples ran against the log's clock,
/// per sample: `dτ/dt`, from the measured velocities against the
/// derivative of the measured positions, the ratio of their products
/// smoothed by the fit's own low-pass `lp`, over every joint. A
/// board whose clock lost ticks under load (its plant ran 0.8 % slower than
/// the log's clock on average in a rehearsal over raw Ethernet, in bursts)
/// makes every acceleration differentiated in the log's time that much too
/// small there, and the fit read the missing inertia as armature. 1 where
/// nothing moves (below 0.05 rad/s RMS over the joints).
fn time_rate(
    q: &[Vec<f64>; NJ],
    qd: &[Vec<f64>; NJ],
    dt: f64,
    lp: &LowPass,
) -> Result<Vec<f64>, SmoothError> {
    let n = q[0].len();
    let (mut num, mut den) = (vec![0.0; n], vec![0.0; n]);
    for j in 0..NJ {
        let dq = crate::report::derive::velocity(&q[j], dt);
        for k in 0..n {
            num[k] += dq[k] * qd[j][k];
            den[k] += qd[j][k] * qd[j][k];
        }
    }
    let (num, den) = (lp.apply_named(&num, "q·v")?, lp.apply_named(&den, "v²")?);
    let still = 0.05 * 0.05 * NJ as f64;
    Ok((0..n)
        .map(|k| match den[k] > still {
            true => (num[k] / den[k]).clamp(0.5, 2.0),
            false => 1.0,
        })
        .collect())
}

fn check_log(log: &RunLog) -> Result<(), IdentifyError> {
    let src = || log.source.clone();
    // No measurement: all 0, or the commanded feed-forward echoed back, at
    // once or a tick late (what the kinematic backend reports).
    let echoed = log.i_ff.as_ref().is_some_and(|ff| {
        (0..2).any(|lag| {
            ff.iter().zip(&log.current).all(|(f, c)| {
                f.iter()
                    .zip(c.iter().skip(lag))
                    .all(|(a, b)| (a - b).abs() < 1e-6)
            })
        })
    });
    if echoed || log.current.iter().all(|c| c.iter().all(|x| *x == 0.0)) {
        return Err(IdentifyError::NoCurrents { source_name: src() });
    }
    let groups: [(&str, &[Vec<f64>; NJ]); 3] = [("q", &log.q), ("v", &log.v), ("i", &log.current)];
    for (name, g) in groups {
        for (j, col) in g.iter().enumerate() {
            if let Some((row, v)) = col.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(IdentifyError::NonFinite {
                    source_name: src(),
                    row: row + 2,
                    column: format!("{name}_{}", crate::robot::JOINT_NAMES[j]),
                    value: *v,
                });
            }
        }
    }
    Ok(())
}

fn filtered(
    log: &RunLog,
    dt: f64,
    tpa: f64,
    opts: &IdentifyOptions,
) -> Result<JointTraces, IdentifyError> {
    let fe = |e| IdentifyError::Filter(e, log.source.clone());
    let lp = LowPass::new(opts.order, opts.cutoff_hz, 1.0 / dt).map_err(fe)?;
    let run = |g: &[Vec<f64>; NJ], name: &str| -> Result<[Vec<f64>; NJ], IdentifyError> {
        let mut out: [Vec<f64>; NJ] = Default::default();
        for j in 0..NJ {
            out[j] = lp.apply_named(&g[j], name).map_err(fe)?;
        }
        Ok(out)
    };
    let q = run(&log.q, "q")?;
    let qd = run(&log.v, "v")?;
    // Accelerations in the joints' own time: the log's derivative over the
    // rate at which that time ran.
    let rate = time_rate(&q, &qd, dt, &lp).map_err(fe)?;
    let mut qdd = qd.clone().map(|v| crate::report::derive::velocity(&v, dt));
    for x in qdd.iter_mut() {
        for (a, r) in x.iter_mut().zip(&rate) {
            *a /= r;
        }
    }
    let edge = rate.len().min((0.25 / dt).ceil() as usize);
    let inner = &rate[edge..rate.len() - edge];
    let stats = (
        inner.iter().sum::<f64>() / inner.len().max(1) as f64,
        inner.iter().copied().fold(f64::INFINITY, f64::min),
        inner.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    let mut i = run(&log.current, "i")?;
    if let Some((kp, kd)) = opts.pd_gains {
        let half = opts.driver_law.mean_share() * dt / tpa;
        for j in 0..NJ {
            for (k, x) in i[j].iter_mut().enumerate() {
                *x += (kp * qd[j][k] + kd * qdd[j][k]) * half;
            }
        }
    }
    Ok(JointTraces {
        q,
        qd,
        qdd,
        i,
        rate: stats,
    })
}

/// One sample's contribution to the normal equations.
fn sample(dyn_: &Dynamics, s: &JointTraces, k: usize, eps: f64, tpa: f64) -> Option<System> {
    let at = |g: &[Vec<f64>; NJ]| -> Joints { std::array::from_fn(|j| g[j][k]) };
    let (q, qd, qdd, i) = (at(&s.q), at(&s.qd), at(&s.qdd), at(&s.i));
    let (reg, jq) = dyn_.regressor_and_jacobian_from_joints(&q, &qd, &qdd, eps);
    let tau = SVector::<f64, NJ>::from(i.map(|x| x * tpa));
    let b = jq.transpose() * tau - reg.y0;
    let w = (jq.transpose() * jq).try_inverse()? / (tpa * tpa);
    if !(b.iter().all(|x| x.is_finite()) && reg.y.iter().all(|x| x.is_finite())) {
        return None;
    }
    let yw = reg.y.transpose() * w;
    Some(System {
        n: yw * reg.y,
        r: yw * b,
        s: (b.transpose() * w * b)[0],
        samples: 1,
    })
}

/// Identify the payload, joint friction and armature from `log`, with the
/// legs and bare platform of `model` known. `progress(done, total)` is
/// called as samples are processed.
pub fn identify(
    log: &RunLog,
    model: &RobotModel,
    opts: &IdentifyOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Fit, IdentifyError> {
    let src = log.source.clone();
    check_log(log)?;
    let dt = log.sample_period()?;
    let edge = (0.25 / dt).ceil() as usize;
    let n = log.len();
    let rows: Vec<usize> = (edge..n.saturating_sub(edge))
        .step_by(opts.decimate.max(1))
        .filter(|&k| !log.flags[k].intersects(TickFlags::SAFE | TickFlags::FAULT))
        .collect();
    let seconds = rows.len() as f64 * opts.decimate.max(1) as f64 * dt;
    if seconds < opts.min_seconds || n < 3 * edge {
        return Err(IdentifyError::TooShort {
            source_name: src,
            seconds,
            need: opts.min_seconds,
        });
    }
    let tpa = model.actuator.torque_per_amp();
    let signals = filtered(log, dt, tpa, opts)?;
    let rows: Vec<usize> = rows
        .into_iter()
        .filter(|&k| (0..NJ).all(|j| signals.qd[j][k].abs() >= opts.reversal_speed))
        .collect();
    let dynamics = Dynamics::new(model);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let part = |chunk: &[usize]| {
        let mut sys = System::zero();
        for (c, &k) in chunk.iter().enumerate() {
            if let Some(s) = sample(&dynamics, &signals, k, opts.coulomb_eps, tpa) {
                sys.add(&s);
            }
            if c % 256 == 255 {
                let d = done.fetch_add(256, std::sync::atomic::Ordering::Relaxed) + 256;
                progress(d.min(rows.len()), rows.len());
            }
        }
        sys
    };
    let (a, b) = rows.split_at(rows.len() / 2);
    let sys = std::thread::scope(|sc| {
        let h = sc.spawn(|| part(b));
        let mut sys = part(a);
        match h.join() {
            Ok(other) => sys.add(&other),
            Err(_) => sys.add(&part(b)),
        }
        sys
    });
    progress(rows.len(), rows.len());
    solve(&sys, model, opts, src, seconds, signals.rate)
}

fn solve(
    sys: &System,
    model: &RobotModel,
    opts: &IdentifyOptions,
    src: String,
    seconds: f64,
    time_rate: (f64, f64, f64),
) -> Result<Fit, IdentifyError> {
    let size = model.payload.size;
    let mut before = Theta::of(&Dynamics::new(model));
    before.viscous = model.joints.viscous;
    before.coulomb = model.joints.coulomb;
    before.armature = model.joints.armature;
    let before = before.to_vector();

    let all: Vec<usize> = (0..N_THETA).collect();
    let core: Vec<usize> = (0..N_THETA).filter(|i| !INERTIA.contains(i)).collect();
    let (cond_all, _) = sys.condition(&all, opts.max_condition);
    let fit_inertia = cond_all <= opts.max_condition;
    let mut status = [Status::Fitted; N_THETA];
    let mut free = if fit_inertia {
        all.clone()
    } else {
        core.clone()
    };
    let (mut condition, weak) = sys.condition(&free, opts.max_condition);
    if condition > opts.max_condition {
        return Err(IdentifyError::Unidentifiable {
            source_name: src,
            hints: dedup(weak.iter().map(|&i| HINTS[i])),
            params: weak.iter().map(|&i| THETA_NAMES[i]).collect(),
            condition,
            max: opts.max_condition,
        });
    }
    let mut theta = Vec19::zeros();
    let mut inertia_block = !fit_inertia;
    for _attempt in 0..2 {
        theta = active_set(sys, &mut free, &mut status, &theta, &size, inertia_block).ok_or_else(
            || IdentifyError::Unidentifiable {
                source_name: src.clone(),
                params: free.iter().map(|&i| THETA_NAMES[i]).collect(),
                hints: dedup(free.iter().map(|&i| HINTS[i])),
                condition,
                max: opts.max_condition,
            },
        )?;
        if inertia_block || Theta::from_vector(&theta).check(0.05).is_ok() {
            break;
        }
        // A fitted inertia no rigid body has: take the block instead.
        inertia_block = true;
        status = [Status::Fitted; N_THETA];
        free = core.clone();
        condition = sys.condition(&free, opts.max_condition).0;
    }
    if inertia_block {
        for i in INERTIA {
            status[i] = Status::Block;
        }
    }
    let std_error = sys.std_errors(&free, &theta);
    Ok(Fit {
        theta: Theta::from_vector(&theta),
        std_error,
        status,
        rms_before: sys.rms(&before),
        rms_after: sys.rms(&theta),
        condition,
        samples: sys.samples,
        seconds,
        payload_size: size,
        time_rate,
    })
}

fn dedup(it: impl Iterator<Item = &'static str>) -> Vec<&'static str> {
    let mut v: Vec<&'static str> = Vec::new();
    for s in it {
        if !v.contains(&s) {
            v.push(s);
        }
    }
    v
}

/// Least squares over `free` with the non-negative parameters kept ≥ 0: the
/// most negative one is fixed at 0 (and leaves `free`) until none is. With
/// `block`, the inertia follows the fitted mass and centre of mass (a fixed
/// point: three refits).
fn active_set(
    sys: &System,
    free: &mut Vec<usize>,
    status: &mut [Status; N_THETA],
    start: &Vec19,
    size: &Vector3<f64>,
    block: bool,
) -> Option<Vec19> {
    let mut theta = *start;
    for i in 0..N_THETA {
        if !free.contains(&i) && !INERTIA.contains(&i) {
            theta[i] = 0.0;
        }
    }
    loop {
        let rounds = if block { 4 } else { 1 };
        for _ in 0..rounds {
            if block {
                theta = with_block(&theta, size);
            }
            theta = sys.solve(free, &theta)?;
        }
        let worst = NON_NEGATIVE
            .iter()
            .copied()
            .filter(|i| free.contains(i) && theta[*i] < 0.0)
            .min_by(|a, b| theta[*a].total_cmp(&theta[*b]));
        match worst {
            None => {
                if block {
                    theta = with_block(&theta, size);
                }
                return Some(theta);
            }
            Some(i) => {
                theta[i] = 0.0;
                status[i] = Status::AtZero;
                free.retain(|&f| f != i);
            }
        }
    }
}

fn unit(i: usize) -> &'static str {
    match i {
        0 => "kg",
        1..=3 => "kg·m",
        4..=9 => "kg·m²",
        10..=12 => "N·m·s/rad",
        13..=15 => "N·m",
        _ => "kg·m²",
    }
}

impl Fit {
    /// The payload's centre of mass in P (m), if it has mass.
    pub fn payload_com(&self) -> Option<Vector3<f64>> {
        self.theta.payload_com()
    }

    /// The table `mpscript identify` prints.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let v = self.theta.to_vector();
        let _ = writeln!(
            s,
            "{:<14} {:>12} {:>12}  {:<10} status",
            "parameter", "value", "std error", "unit"
        );
        for i in 0..N_THETA {
            let status = match self.status[i] {
                Status::Fitted => "fitted",
                Status::AtZero => "at 0 (fit was negative)",
                Status::Block => "block of the fitted mass and centre of mass (not excited)",
            };
            let se = if self.status[i] == Status::Fitted {
                format!("{:12.3e}", self.std_error[i])
            } else {
                format!("{:>12}", "-")
            };
            let _ = writeln!(
                s,
                "{:<14} {:>12.4e} {se}  {:<10} {status}",
                THETA_NAMES[i],
                v[i],
                unit(i)
            );
        }
        if let Some(c) = self.payload_com() {
            let _ = writeln!(
                s,
                "payload centre of mass in P: [{:.2}, {:.2}, {:.2}] mm",
                c.x * 1e3,
                c.y * 1e3,
                c.z * 1e3
            );
        }
        let _ = writeln!(
            s,
            "residual current RMS per joint: {:.4} A with the description's model, {:.4} A identified",
            self.rms_before, self.rms_after
        );
        let (mean, lo, hi) = self.time_rate;
        let _ = writeln!(
            s,
            "time base: the joints' own time ran at {:.2} % of the log's clock ({:.2} to {:.2} % locally; positions against velocities), accelerations taken in it",
            mean * 100.0,
            lo * 100.0,
            hi * 100.0
        );
        let _ = writeln!(
            s,
            "condition number (scaled columns): {:.1}; {} samples over {:.1} s",
            self.condition, self.samples, self.seconds
        );
        s
    }

    /// The TOML fragment: `[sim]` and `[payload]` tables of a robot
    /// description. `source` names the log in its heading comment.
    pub fn to_toml(&self, source: &str) -> String {
        let t = &self.theta;
        let f = |a: [f64; 3]| format!("[{:.6e}, {:.6e}, {:.6e}]", a[0], a[1], a[2]);
        let c = self.payload_com().unwrap_or_else(Vector3::zeros);
        let [ixx, iyy, izz, ixy, ixz, iyz] = body::inertia_entries(&t.payload_inertia);
        let z = self.payload_size;
        format!(
            "# Identified by `mpscript identify` from {source}: {} samples over {:.1} s,\n\
             # condition number {:.1}, residual current RMS {:.4} A (description: {:.4} A).\n\
             # Replace the description's [sim] and [payload] tables with these.\n\
             [sim]\n\
             viscous = {}    # N·m·s/rad, HAA HFE KFE\n\
             coulomb = {}    # N·m\n\
             armature = {}   # kg·m²\n\
             \n\
             [payload]\n\
             mass = {:.6}\n\
             com = [{:.6}, {:.6}, {:.6}]\n\
             size = [{}, {}, {}]\n\
             # inertia about P's origin (kg·m²), {}: Ixx {:.4e}, Iyy {:.4e}, Izz {:.4e}, Ixy {:.4e}, Ixz {:.4e}, Iyz {:.4e}\n",
            self.samples,
            self.seconds,
            self.condition,
            self.rms_after,
            self.rms_before,
            f(t.viscous),
            f(t.coulomb),
            f(t.armature),
            t.payload_mass,
            c.x,
            c.y,
            c.z,
            z.x,
            z.y,
            z.z,
            if self.status[4] == Status::Block {
                "the block's (not excited)"
            } else {
                "fitted"
            },
            ixx,
            iyy,
            izz,
            ixy,
            ixz,
            iyz,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Joints sampled on a board clock that runs at 97 % of the log's, then
    /// 80 % for half a second (a burst of lost ticks): the rate read from
    /// positions against velocities is the board's, there and elsewhere; on
    /// a true clock it is 1.
    #[test]
    fn the_time_rate_is_read_from_positions_against_velocities() {
        let dt = 1e-3;
        let n = 6000;
        let board = |k: usize| match k {
            3000..=3500 => 0.80,
            _ => 0.97,
        };
        let mut tau = vec![0.0; n];
        for k in 1..n {
            tau[k] = tau[k - 1] + board(k) * dt;
        }
        let lp = LowPass::new(2, 10.0, 1.0 / dt).unwrap();
        let signal = |tau: &[f64], f: &dyn Fn(f64) -> f64| -> [Vec<f64>; NJ] {
            std::array::from_fn(|j| tau.iter().map(|&t| f(t + 0.3 * j as f64)).collect())
        };
        let w = 2.0 * std::f64::consts::PI * 1.3;
        let q = signal(&tau, &|t| 0.2 * (w * t).sin());
        let v = signal(&tau, &|t| 0.2 * w * (w * t).cos());
        let r = time_rate(&q, &v, dt, &lp).unwrap();
        assert!((r[1500] - 0.97).abs() < 2e-3, "{}", r[1500]);
        assert!((r[3250] - 0.80).abs() < 2e-2, "{}", r[3250]);
        assert!((r[5000] - 0.97).abs() < 2e-3, "{}", r[5000]);

        // A true clock: 1, within the central difference's 1e-4.
        let tau: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
        let q = signal(&tau, &|t| 0.2 * (w * t).sin());
        let v = signal(&tau, &|t| 0.2 * w * (w * t).cos());
        let r = time_rate(&q, &v, dt, &lp).unwrap();
        assert!(r[300..n - 300].iter().all(|x| (x - 1.0).abs() < 1e-4));
        // Nothing moving: as logged.
        let still: [Vec<f64>; NJ] = std::array::from_fn(|_| vec![0.1; n]);
        let zero: [Vec<f64>; NJ] = std::array::from_fn(|_| vec![0.0; n]);
        let r = time_rate(&still, &zero, dt, &lp).unwrap();
        assert!(r.iter().all(|&x| x == 1.0));
    }
}

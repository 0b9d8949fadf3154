//! The optimal (model-predictive) cueing: at every update, the platform's
//! motion over a horizon that makes what the occupant feels closest to what
//! the vehicle's occupant feels, within the workspace, the tilt rate and the
//! engine's own limits.
//!
//! Each update (at the washout's rate, ≥ 100 Hz; the engine interpolates to
//! 1 kHz):
//! 1. the safety state machine and the input conditioning are the classical
//!    washout's ([`ClassicalWashout`], run alongside: its output is also the
//!    fallback);
//! 2. four decoupled problems, each a quadratic program solved by Clarabel:
//!    surge + pitch, sway + roll, heave, yaw. A horizontal pair's model
//!    (small angles): platform position `p`, velocity `v`, tilt `θ`;
//!    inputs the acceleration `a` and the tilt rate `ω`; the platform's
//!    specific force `a − g·θ` (surge; `a + g·φ` sway) and angular velocity
//!    `ω`, against the vehicle's (held constant over the horizon: constant
//!    prediction), each difference through the otolith and canal models
//!    ([`crate::vestibular`]), whose states are part of the model;
//! 3. cost: the perceived specific-force and angular-velocity errors, plus
//!    small pulls of `p`, `v`, `θ` home and input weights, integrated over
//!    the horizon;
//! 4. constraints: `|p|` within the [`crate::Workspace`], `|v|` and `|a|`
//!    within the engine's [`EngineLimits`], `|θ|` within the tilt limit and
//!    the workspace's rotation, `|ω|` within the tilt rate (3°/s) and the
//!    engine's rate limit;
//! 5. the first input is applied to the model (the plan's first step is one
//!    update long), whose positions and angles are the pose target; the
//!    roll and pitch go through the washout's tilt path (rate-limited, so
//!    every return to neutral keeps the tilt rate), the rest through its
//!    blends and soft limit.
//!
//! The programs are condensed: the states are eliminated, the variables are
//! the inputs over [`BLOCKS`] blocks of the horizon (move blocking), and the
//! matrices of the cost and constraints are built once — an update only
//! writes the linear cost and the bounds (`update_q`, `update_b`), so the
//! KKT system's pattern and its symbolic factorisation are reused.
//! Clarabel is an interior-point method and has no warm start.
//!
//! A solver failure or time-out ([`OptimalParams::solver_time_limit_s`])
//! applies the last plan's next input for that update and blends toward the
//! classical washout's output over [`OptimalParams::fallback_blend_s`]; it
//! is counted ([`OptimalCueing::fallbacks`]). Nothing jumps: the blend is
//! smooth and the tilt stays rate-limited.
//!
//! ```
//! use cueing::optimal::{OptimalCueing, OptimalParams};
//! use cueing::VehicleState;
//! let mut cue = OptimalCueing::new(OptimalParams::default(), 100.0).unwrap();
//! let mut braking = VehicleState::at_rest(0.0);
//! braking.specific_force.x = -6.0;
//! let mut pose = [0.0; 6];
//! for i in 0..600 {
//!     braking.t = i as f64 / 100.0;
//!     pose = cue.step(Some(&braking));
//! }
//! // 6 m/s² at the force scale 0.045: g·sin(pitch) = 0.27 m/s², 1.6°.
//! assert!(pose[4] > 1.0, "a sustained braking pitches the nose down: {pose:?}");
//! // Each step solved, or (on a loaded machine, past the time limit) fell back.
//! assert_eq!(cue.solves() + cue.fallbacks(), 600);
//! ```
//!
//! Not real-time: an update solves four small programs (well under 2 ms:
//! `cargo bench -p mpscript-cueing --bench mpc`, docs/cueing.md); it runs on
//! the script thread.

use crate::filter::smoothstep;
use crate::preview::Preview;
use crate::vehicle::{VehicleState, G};
use crate::vestibular::{CanalParams, OtolithParams};
use crate::washout::{ClassicalWashout, Mode, Target, WashoutParams};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverError, SolverStatus,
};
use nalgebra::{DMatrix, DVector, Vector3};

/// How many input blocks the horizon has.
pub const BLOCKS: usize = 6;

/// The engine's own limits of the pose (the robot description's `[limits]`
/// `velocity` and `acceleration`), per axis `[x, y, z, roll, pitch, yaw]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EngineLimits {
    /// Largest velocity (m/s, rad/s).
    pub velocity: [f64; 6],
    /// Largest acceleration (m/s², rad/s²).
    pub acceleration: [f64; 6],
}

impl Default for EngineLimits {
    /// The Solo-12 platform's (`engine/robot/solo12-platform.toml`).
    fn default() -> Self {
        Self {
            velocity: [1.5, 1.5, 1.5, 15.0, 15.0, 15.0],
            acceleration: [100.0, 100.0, 100.0, 1000.0, 1000.0, 1000.0],
        }
    }
}

/// The optimal cueing's parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OptimalParams {
    /// The safety state machine, input conditioning, workspace, tilt limit
    /// and rate — and the fallback washout.
    pub washout: WashoutParams,
    /// The engine's limits.
    pub limits: EngineLimits,
    /// Otolith model in the cost.
    pub otolith: OtolithParams,
    /// Canal model in the cost.
    pub canal: CanalParams,
    /// Scale of the vehicle's specific force the platform aims at
    /// (dimensionless; 0.045, the classical washout's: a car's 6 m/s²
    /// braking as 0.27 m/s², above the 0.17 m/s² threshold, a 1.6° tilt
    /// the 3°/s rate reaches in 0.5 s).
    pub force_scale: f64,
    /// Scale of the vehicle's angular velocity (dimensionless; 0.3).
    pub rate_scale: f64,
    /// Length of the horizon's steps after the first, which is one update
    /// (s; 0.1).
    pub step_s: f64,
    /// Steps per input block (move blocking): the horizon is their sum.
    pub blocks: [usize; BLOCKS],
    /// Weight of the perceived specific-force error (per (m/s²)²·s).
    pub w_force: f64,
    /// Weight of the raw specific-force error, unfiltered (per (m/s²)²·s):
    /// keeps the platform from moves the otolith model barely perceives,
    /// such as a pulse the wrong way to gain room.
    pub w_force_raw: f64,
    /// Weight of the perceived angular-velocity error (per (rad/s)²·s).
    pub w_rate: f64,
    /// Pull of the translation home (per m²·s).
    pub w_position: f64,
    /// Pull of the translation's velocity (per (m/s)²·s).
    pub w_velocity: f64,
    /// Pull of the tilt level (per rad²·s).
    pub w_tilt: f64,
    /// Pull of the yaw home (per rad²·s).
    pub w_yaw: f64,
    /// Weight of the acceleration input (per (m/s²)²·s).
    pub r_accel: f64,
    /// Weight of the tilt- and yaw-rate inputs (per (rad/s)²·s).
    pub r_rate: f64,
    /// The solver's iteration limit.
    pub solver_max_iter: u32,
    /// The solver's time limit per program (s).
    pub solver_time_limit_s: f64,
    /// The blend to the fallback and back (s).
    pub fallback_blend_s: f64,
}

impl Default for OptimalParams {
    fn default() -> Self {
        Self {
            washout: WashoutParams::default(),
            limits: EngineLimits::default(),
            otolith: OtolithParams::default(),
            canal: CanalParams::default(),
            force_scale: 0.045,
            rate_scale: 0.3,
            step_s: 0.1,
            blocks: [1, 1, 2, 3, 6, 8],
            w_force: 1.0,
            w_force_raw: 1.0,
            w_rate: 1.0,
            w_position: 10.0,
            w_velocity: 1.0,
            w_tilt: 0.1,
            w_yaw: 1.0,
            r_accel: 1e-3,
            r_rate: 1e-2,
            solver_max_iter: 50,
            solver_time_limit_s: 0.002,
            fallback_blend_s: 0.5,
        }
    }
}

/// Why an optimal cueing cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum OptimalError {
    /// A parameter out of its range.
    #[error("optimal cueing: `{name}` is {value}: {what}")]
    Param {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        what: &'static str,
    },
    /// The solver refused the program.
    #[error("optimal cueing: the solver refused the {axis} program: {source}")]
    Solver {
        /// Which program.
        axis: &'static str,
        /// The solver's reason.
        source: SolverError,
    },
}

/// A continuous linear model `x' = A x + B u + E w` with its cost outputs
/// `y = C x + D u + F w` (weighted), bounded state outputs `|G x| ≤ g`, and
/// bounded, weighted inputs.
struct Model {
    name: &'static str,
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    e: DMatrix<f64>,
    c: DMatrix<f64>,
    d: DMatrix<f64>,
    f: DMatrix<f64>,
    wy: Vec<f64>,
    g: DMatrix<f64>,
    g_max: Vec<f64>,
    /// Whether a bounded output is checked at every step (a position), or
    /// only where a block ends (a velocity or an angle: linear in time
    /// within a block, so at its largest at an end).
    g_every_step: Vec<bool>,
    u_max: Vec<f64>,
    r: Vec<f64>,
}

/// Zero-order-hold discretisation over `h`: `(Ad, Bd, Ed)`.
fn discretise(m: &Model, h: f64) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let (nx, nu, nw) = (m.a.nrows(), m.b.ncols(), m.e.ncols());
    let n = nx + nu + nw;
    let mut aug = DMatrix::<f64>::zeros(n, n);
    aug.view_mut((0, 0), (nx, nx)).copy_from(&(&m.a * h));
    aug.view_mut((0, nx), (nx, nu)).copy_from(&(&m.b * h));
    aug.view_mut((0, nx + nu), (nx, nw)).copy_from(&(&m.e * h));
    let x = aug.exp();
    (
        x.view((0, 0), (nx, nx)).into_owned(),
        x.view((0, nx), (nx, nu)).into_owned(),
        x.view((0, nx + nu), (nx, nw)).into_owned(),
    )
}

/// The upper triangle (`upper`) or all of a dense matrix, its zeros left out.
fn csc(m: &DMatrix<f64>, upper: bool) -> CscMatrix<f64> {
    let (rows, cols) = m.shape();
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for c in 0..cols {
        for r in 0..rows {
            if (upper && r > c) || m[(r, c)] == 0.0 {
                continue;
            }
            rowval.push(r);
            nzval.push(m[(r, c)]);
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

/// One decoupled problem, condensed, with its solver and its model's state.
struct Axis {
    nu: usize,
    /// The update's step `(Ad, Bd, Ed)`.
    step: (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>),
    /// `q = qx x₀ + qw w`, `w` the references of the horizon's steps
    /// stacked.
    qx: DMatrix<f64>,
    qw: DMatrix<f64>,
    /// State-bound rows: `G x_k = gx x₀ + gw w + (…) U`, each `≤ g_max`.
    gx: DMatrix<f64>,
    gw: DMatrix<f64>,
    g_max: DVector<f64>,
    /// Scratch of the state-bound rows' offsets.
    offset: DVector<f64>,
    q: DVector<f64>,
    qv: Vec<f64>,
    b: Vec<f64>,
    solver: DefaultSolver<f64>,
    /// The model's state (the platform as planned, and the perceived
    /// errors).
    x: DVector<f64>,
    /// The latest plan (inputs per block) and how old it is (s).
    plan: Vec<f64>,
    plan_age: f64,
    /// Steps per block, the first step's length and the others'.
    blocks: [usize; BLOCKS],
    dt: f64,
    h: f64,
}

impl Axis {
    fn new(m: Model, p: &OptimalParams, dt: f64) -> Result<Self, OptimalError> {
        let (nx, nu, nw) = (m.a.nrows(), m.b.ncols(), m.e.ncols());
        let nb = BLOCKS * nu;
        let n: usize = p.blocks.iter().sum();
        let first = discretise(&m, dt);
        let rest = discretise(&m, p.step_s);
        let mut block_of = Vec::with_capacity(n);
        for (j, len) in p.blocks.iter().enumerate() {
            block_of.extend(std::iter::repeat_n(j, *len));
        }
        let ng = m.g.nrows();
        // The bounded rows: (step, output).
        let mut ends = vec![false; n];
        let mut at = 0;
        for len in p.blocks {
            at += len;
            ends[at - 1] = true;
        }
        let bounded: Vec<(usize, usize)> = (0..n)
            .flat_map(|k| (0..ng).map(move |j| (k, j)))
            .filter(|&(k, j)| m.g_every_step[j] || ends[k])
            .collect();
        let nr = bounded.len();
        let mut pm = DMatrix::<f64>::zeros(nb, nb);
        // The reference is one per step (`w_k` over step k, stacked): a
        // drive's preview, or the newest sample held (constant prediction).
        let mut qx = DMatrix::<f64>::zeros(nb, nx);
        let mut qw = DMatrix::<f64>::zeros(nb, n * nw);
        let mut gu = DMatrix::<f64>::zeros(nr, nb);
        let mut gx = DMatrix::<f64>::zeros(nr, nx);
        let mut gw = DMatrix::<f64>::zeros(nr, n * nw);
        let mut phi = DMatrix::<f64>::identity(nx, nx);
        let mut gamma = DMatrix::<f64>::zeros(nx, nb);
        let mut psi = DMatrix::<f64>::zeros(nx, n * nw);
        let wy = DMatrix::from_diagonal(&DVector::from_column_slice(&m.wy));
        let mut row = 0;
        for (k, &j) in block_of.iter().enumerate() {
            let (ad, bd, ed, h) = if k == 0 {
                (&first.0, &first.1, &first.2, dt)
            } else {
                (&rest.0, &rest.1, &rest.2, p.step_s)
            };
            phi = ad * &phi;
            gamma = ad * &gamma;
            let mut cols = gamma.columns_mut(j * nu, nu);
            cols += bd;
            psi = ad * &psi;
            let mut cols = psi.columns_mut(k * nw, nw);
            cols += ed;
            // The cost's outputs at the step's end, with the step's input
            // and reference.
            let mut gy = &m.c * &gamma;
            let mut cols = gy.columns_mut(j * nu, nu);
            cols += &m.d;
            let hx = &m.c * &phi;
            let mut hw = &m.c * &psi;
            let mut cols = hw.columns_mut(k * nw, nw);
            cols += &m.f;
            let gyw = gy.transpose() * &wy * h;
            pm += &gyw * &gy;
            qx += &gyw * hx;
            qw += &gyw * hw;
            while row < nr && bounded[row].0 == k {
                let o = bounded[row].1;
                gu.row_mut(row).copy_from(&(m.g.row(o) * &gamma));
                gx.row_mut(row).copy_from(&(m.g.row(o) * &phi));
                gw.row_mut(row).copy_from(&(m.g.row(o) * &psi));
                row += 1;
            }
            for i in 0..nu {
                pm[(j * nu + i, j * nu + i)] += m.r[i] * h;
            }
        }
        // Rows: +G x ≤ g, −G x ≤ g where bounded, then ±u ≤ u_max.
        let rows = 2 * nr + 2 * nb;
        let mut a = DMatrix::<f64>::zeros(rows, nb);
        a.rows_mut(0, nr).copy_from(&gu);
        a.rows_mut(nr, nr).copy_from(&(-&gu));
        let mut b = vec![0.0; rows];
        for i in 0..nb {
            a[(2 * nr + i, i)] = 1.0;
            a[(2 * nr + nb + i, i)] = -1.0;
            b[2 * nr + i] = m.u_max[i % nu];
            b[2 * nr + nb + i] = m.u_max[i % nu];
        }
        let g_max = DVector::from_fn(nr, |r, _| m.g_max[bounded[r].1]);
        b[..nr].copy_from_slice(g_max.as_slice());
        b[nr..2 * nr].copy_from_slice(g_max.as_slice());
        let settings = DefaultSettings {
            verbose: false,
            presolve_enable: false,
            max_iter: p.solver_max_iter,
            time_limit: p.solver_time_limit_s,
            tol_gap_abs: 1e-6,
            tol_gap_rel: 1e-6,
            tol_feas: 1e-7,
            ..DefaultSettings::default()
        };
        let q = DVector::zeros(nb);
        let solver = DefaultSolver::new(
            &csc(&pm, true),
            q.as_slice(),
            &csc(&a, false),
            &b,
            &[NonnegativeConeT(rows)],
            settings,
        )
        .map_err(|source| OptimalError::Solver {
            axis: m.name,
            source,
        })?;
        Ok(Self {
            nu,
            step: first,
            qx,
            qw,
            gx,
            gw,
            offset: DVector::zeros(nr),
            g_max,
            qv: vec![0.0; nb],
            q,
            b,
            solver,
            x: DVector::zeros(nx),
            plan: vec![0.0; nb],
            plan_age: 0.0,
            blocks: p.blocks,
            dt,
            h: p.step_s,
        })
    }

    /// The model at rest, no plan.
    fn reset(&mut self) {
        self.x.fill(0.0);
        self.plan.fill(0.0);
        self.plan_age = 0.0;
    }

    /// The last plan's input at its current age (zero past its horizon).
    fn planned(&self, i: usize) -> f64 {
        let k = if self.plan_age < 0.5 * self.dt {
            0
        } else {
            1 + ((self.plan_age - self.dt) / self.h + 1e-9).floor() as usize
        };
        let mut start = 0;
        for (j, len) in self.blocks.iter().enumerate() {
            if k < start + len {
                return self.plan[j * self.nu + i];
            }
            start += len;
        }
        0.0
    }

    /// Solve from the model's state toward the references `w` (one per
    /// step of the horizon, stacked), apply the first input for one update
    /// under the first reference; `false` when the solver failed (the last
    /// plan's next input applied instead).
    fn update(&mut self, w: &DVector<f64>) -> bool {
        self.q.gemv(1.0, &self.qx, &self.x, 0.0);
        self.q.gemv(1.0, &self.qw, w, 1.0);
        self.offset.gemv(1.0, &self.gx, &self.x, 0.0);
        self.offset.gemv(1.0, &self.gw, w, 1.0);
        let n = self.offset.len();
        for r in 0..n {
            self.b[r] = self.g_max[r] - self.offset[r];
            self.b[n + r] = self.g_max[r] + self.offset[r];
        }
        self.qv.copy_from_slice(self.q.as_slice());
        let ok =
            self.solver.update_q(&self.qv).is_ok() && self.solver.update_b(&self.b).is_ok() && {
                self.solver.solve();
                matches!(
                    self.solver.solution.status,
                    SolverStatus::Solved | SolverStatus::AlmostSolved
                )
            };
        if ok {
            self.plan.copy_from_slice(&self.solver.solution.x);
            self.plan_age = 0.0;
        }
        let u = DVector::from_fn(self.nu, |i, _| self.planned(i));
        self.plan_age += self.dt;
        let (ad, bd, ed) = &self.step;
        let nw = ed.ncols();
        self.x = ad * &self.x + bd * u + ed * w.rows(0, nw);
        ok
    }
}

/// Which entries of the models' states are the pose.
const P: usize = 0;
const THETA: usize = 2;

/// The optimal cueing and its safety state machine, stepped at a fixed rate.
pub struct OptimalCueing {
    p: OptimalParams,
    dt: f64,
    washout: ClassicalWashout,
    /// Surge + pitch, sway + roll, heave, yaw.
    axes: [Axis; 4],
    /// The references over the horizon, per step (stacked).
    refs: [DVector<f64>; 4],
    /// Each step's end after now (s).
    ends: Vec<f64>,
    /// A recorded drive's samples ahead, and the drive's time now (s).
    preview: Option<Preview>,
    now: f64,
    /// 0: the optimal output; 1: the fallback's.
    mix: f64,
    solves: u64,
    fallbacks: u64,
}

impl OptimalCueing {
    /// An optimal cueing stepped `rate_hz` times a second (≥ 100 Hz).
    pub fn new(p: OptimalParams, rate_hz: f64) -> Result<Self, OptimalError> {
        let check = |name, value: f64, ok: bool, what| {
            if ok {
                Ok(())
            } else {
                Err(OptimalError::Param { name, value, what })
            }
        };
        check("rate_hz", rate_hz, rate_hz >= 100.0, "updates at ≥ 100 Hz")?;
        check("step_s", p.step_s, p.step_s > 0.0, "a positive step")?;
        let shortest = p.blocks.iter().copied().min().unwrap_or(0);
        check(
            "blocks",
            shortest as f64,
            shortest > 0,
            "each block one step or more",
        )?;
        for (name, v) in [
            ("w_force", p.w_force),
            ("w_force_raw", p.w_force_raw),
            ("w_rate", p.w_rate),
            ("w_position", p.w_position),
            ("w_velocity", p.w_velocity),
            ("w_tilt", p.w_tilt),
            ("w_yaw", p.w_yaw),
            ("r_accel", p.r_accel),
            ("r_rate", p.r_rate),
        ] {
            check(name, v, v >= 0.0 && v.is_finite(), "a weight ≥ 0")?;
        }
        check(
            "r_accel",
            p.r_accel.min(p.r_rate),
            p.r_accel > 0.0 && p.r_rate > 0.0,
            "input weights > 0 (a strictly convex program)",
        )?;
        let dt = 1.0 / rate_hz;
        let steps: usize = p.blocks.iter().sum();
        let axes = [
            Axis::new(pair(&p, 0), &p, dt)?,
            Axis::new(pair(&p, 1), &p, dt)?,
            Axis::new(heave(&p), &p, dt)?,
            Axis::new(yaw(&p), &p, dt)?,
        ];
        Ok(Self {
            p,
            dt,
            washout: ClassicalWashout::new(p.washout, rate_hz),
            axes,
            refs: [
                DVector::zeros(2 * steps),
                DVector::zeros(2 * steps),
                DVector::zeros(steps),
                DVector::zeros(steps),
            ],
            ends: (0..steps).map(|k| dt + k as f64 * p.step_s).collect(),
            preview: None,
            now: 0.0,
            mix: 0.0,
            solves: 0,
            fallbacks: 0,
        })
    }

    /// Plan toward a recorded drive's samples ahead (perfect prediction)
    /// instead of the newest one held over the horizon. The samples go
    /// through the input clamp, not the spike limiter; past the drive's
    /// end the newest sample is held.
    pub fn with_preview(mut self, preview: Preview) -> Self {
        self.preview = Some(preview);
        self
    }

    /// What it is doing (the safety state machine's mode).
    pub fn mode(&self) -> Mode {
        self.washout.mode()
    }

    /// The parameters.
    pub fn params(&self) -> &OptimalParams {
        &self.p
    }

    /// The rate it is stepped at (Hz).
    pub fn rate_hz(&self) -> f64 {
        1.0 / self.dt
    }

    /// Updates that solved their programs.
    pub fn solves(&self) -> u64 {
        self.solves
    }

    /// Updates where a program failed or timed out (the fallback used).
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks
    }

    /// Spikes the input's limiter caught.
    pub fn spikes(&self) -> u64 {
        self.washout.spikes()
    }

    /// One step: `sample` is the motion sample that arrived since the last
    /// step, if one did. Returns the pose target.
    pub fn step(&mut self, sample: Option<&VehicleState>) -> Target {
        let resuming = matches!(self.washout.mode(), Mode::Waiting | Mode::Neutral)
            && sample.is_some_and(|s| s.is_finite() && s.flags.drives());
        match sample {
            Some(s) => self.now = s.t,
            None => self.now += self.dt,
        }
        let Self {
            p,
            dt,
            washout,
            axes,
            refs,
            ends,
            preview,
            now,
            mix,
            solves,
            fallbacks,
        } = self;
        washout.step_with(sample, |(f, w), dynamic, tilt| {
            if resuming {
                axes.iter_mut().for_each(Axis::reset);
                *mix = 0.0;
            }
            for (k, end) in ends.iter().enumerate() {
                let ahead = preview
                    .as_ref()
                    .and_then(|d| d.at(*now + end))
                    .filter(|s| s.is_finite() && s.flags.drives());
                let (f, w) = match ahead {
                    Some(s) => p
                        .washout
                        .condition
                        .clamp(s.specific_force, s.angular_velocity),
                    None => (f, w),
                };
                let f = f * p.force_scale;
                let w: Vector3<f64> = w * p.rate_scale;
                refs[0].rows_mut(2 * k, 2).copy_from_slice(&[f.x, w.y]);
                refs[1].rows_mut(2 * k, 2).copy_from_slice(&[f.y, w.x]);
                refs[2][k] = f.z - G * p.force_scale;
                refs[3][k] = w.z;
            }
            let mut ok = true;
            for (axis, r) in axes.iter_mut().zip(refs.iter()) {
                ok &= axis.update(r);
            }
            if ok {
                *solves += 1;
            } else {
                *fallbacks += 1;
            }
            let rate = *dt / p.fallback_blend_s.max(*dt);
            *mix = if ok { *mix - rate } else { *mix + rate }.clamp(0.0, 1.0);
            if *mix >= 1.0 && !ok {
                // Fully on the fallback: start the plan again from rest,
                // blended in when the solver recovers.
                axes.iter_mut().for_each(Axis::reset);
            }
            let optimal = [
                1000.0 * axes[0].x[P],
                1000.0 * axes[1].x[P],
                1000.0 * axes[2].x[P],
                0.0,
                0.0,
                axes[3].x[0].to_degrees(),
            ];
            let optimal_tilt = [axes[1].x[THETA].to_degrees(), axes[0].x[THETA].to_degrees()];
            let m = smoothstep(*mix);
            for (d, o) in dynamic.iter_mut().zip(optimal) {
                *d = m * *d + (1.0 - m) * o;
            }
            for (t, o) in tilt.iter_mut().zip(optimal_tilt) {
                *t = m * *t + (1.0 - m) * o;
            }
        })
    }
}

/// Otolith constants as the model uses them: `(K, τa, d2 = τL τS, d1 = τL + τS)`.
fn otolith(p: &OptimalParams) -> (f64, f64, f64, f64) {
    let o = &p.otolith;
    (o.k, o.tau_a, o.tau_l * o.tau_s, o.tau_l + o.tau_s)
}

/// Canal constants: `(d2 = τ1 τa, d1 = τ1 + τa)`.
fn canal(p: &OptimalParams) -> (f64, f64) {
    let c = &p.canal;
    (c.tau_1 * c.tau_a, c.tau_1 + c.tau_a)
}

/// A horizontal pair: `axis` 0 surge + pitch (`f = a − g θ`), 1 sway + roll
/// (`f = a + g φ`). States `p, v, θ, o₀, o₁, c₀, c₁`; inputs `a, ω`;
/// reference `f, ω` of the vehicle.
fn pair(p: &OptimalParams, axis: usize) -> Model {
    let sigma = if axis == 0 { -1.0 } else { 1.0 };
    let (k, ta, d2, d1) = otolith(p);
    let (c2, c1) = canal(p);
    let mut a = DMatrix::zeros(7, 7);
    let mut b = DMatrix::zeros(7, 2);
    let mut e = DMatrix::zeros(7, 2);
    a[(0, 1)] = 1.0;
    b[(1, 0)] = 1.0;
    b[(2, 1)] = 1.0;
    // The otolith of the specific-force error a + σ g θ − f.
    a[(3, 4)] = 1.0;
    a[(4, 2)] = sigma * G / d2;
    a[(4, 3)] = -1.0 / d2;
    a[(4, 4)] = -d1 / d2;
    b[(4, 0)] = 1.0 / d2;
    e[(4, 0)] = -1.0 / d2;
    // The canal of the angular-velocity error ω − ω_vehicle.
    a[(5, 6)] = 1.0;
    a[(6, 5)] = -1.0 / c2;
    a[(6, 6)] = -c1 / c2;
    b[(6, 1)] = 1.0 / c2;
    e[(6, 1)] = -1.0 / c2;
    // Cost outputs: perceived force error, perceived rate error, p, v, θ,
    // raw force error.
    let mut c = DMatrix::zeros(6, 7);
    let mut d = DMatrix::zeros(6, 2);
    let mut f = DMatrix::zeros(6, 2);
    c[(5, 2)] = sigma * G;
    d[(5, 0)] = 1.0;
    f[(5, 0)] = -1.0;
    c[(0, 3)] = k;
    c[(0, 4)] = k * ta;
    c[(1, 5)] = -1.0;
    c[(1, 6)] = -c1;
    d[(1, 1)] = 1.0;
    f[(1, 1)] = -1.0;
    c[(2, 0)] = 1.0;
    c[(3, 1)] = 1.0;
    c[(4, 2)] = 1.0;
    let mut g = DMatrix::zeros(3, 7);
    g[(0, 0)] = 1.0;
    g[(1, 1)] = 1.0;
    g[(2, 2)] = 1.0;
    let ws = &p.washout.workspace;
    let rot = 4 - axis; // pitch for surge, roll for sway
    let tilt_max = p
        .washout
        .tilt_max_deg
        .min(ws.rotation_deg[rot - 3])
        .to_radians();
    let tilt_rate = p
        .washout
        .tilt_rate_deg_s
        .to_radians()
        .min(p.limits.velocity[rot]);
    Model {
        name: if axis == 0 {
            "surge and pitch"
        } else {
            "sway and roll"
        },
        a,
        b,
        e,
        c,
        d,
        f,
        wy: vec![
            p.w_force,
            p.w_rate,
            p.w_position,
            p.w_velocity,
            p.w_tilt,
            p.w_force_raw,
        ],
        g,
        g_max: vec![
            ws.translation_mm[axis] / 1000.0,
            p.limits.velocity[axis],
            tilt_max,
        ],
        g_every_step: vec![true, false, false],
        u_max: vec![p.limits.acceleration[axis], tilt_rate],
        r: vec![p.r_accel, p.r_rate],
    }
}

/// Heave: states `p, v, o₀, o₁`; input `a`; reference `f_z − g`.
fn heave(p: &OptimalParams) -> Model {
    let (k, ta, d2, d1) = otolith(p);
    let mut a = DMatrix::zeros(4, 4);
    let mut b = DMatrix::zeros(4, 1);
    let mut e = DMatrix::zeros(4, 1);
    a[(0, 1)] = 1.0;
    b[(1, 0)] = 1.0;
    a[(2, 3)] = 1.0;
    a[(3, 2)] = -1.0 / d2;
    a[(3, 3)] = -d1 / d2;
    b[(3, 0)] = 1.0 / d2;
    e[(3, 0)] = -1.0 / d2;
    let mut c = DMatrix::zeros(4, 4);
    let mut d = DMatrix::zeros(4, 1);
    let mut f = DMatrix::zeros(4, 1);
    c[(0, 2)] = k;
    c[(0, 3)] = k * ta;
    c[(1, 0)] = 1.0;
    c[(2, 1)] = 1.0;
    d[(3, 0)] = 1.0;
    f[(3, 0)] = -1.0;
    let mut g = DMatrix::zeros(2, 4);
    g[(0, 0)] = 1.0;
    g[(1, 1)] = 1.0;
    Model {
        name: "heave",
        a,
        b,
        e,
        c,
        d,
        f,
        wy: vec![p.w_force, p.w_position, p.w_velocity, p.w_force_raw],
        g,
        g_max: vec![
            p.washout.workspace.translation_mm[2] / 1000.0,
            p.limits.velocity[2],
        ],
        g_every_step: vec![true, false],
        u_max: vec![p.limits.acceleration[2]],
        r: vec![p.r_accel],
    }
}

/// Yaw: states `ψ, c₀, c₁`; input `ω`; reference `ω_z`.
fn yaw(p: &OptimalParams) -> Model {
    let (c2, c1) = canal(p);
    let mut a = DMatrix::zeros(3, 3);
    let mut b = DMatrix::zeros(3, 1);
    let mut e = DMatrix::zeros(3, 1);
    b[(0, 0)] = 1.0;
    a[(1, 2)] = 1.0;
    a[(2, 1)] = -1.0 / c2;
    a[(2, 2)] = -c1 / c2;
    b[(2, 0)] = 1.0 / c2;
    e[(2, 0)] = -1.0 / c2;
    let mut c = DMatrix::zeros(2, 3);
    let mut d = DMatrix::zeros(2, 1);
    let mut f = DMatrix::zeros(2, 1);
    c[(0, 1)] = -1.0;
    c[(0, 2)] = -c1;
    d[(0, 0)] = 1.0;
    f[(0, 0)] = -1.0;
    c[(1, 0)] = 1.0;
    let mut g = DMatrix::zeros(1, 3);
    g[(0, 0)] = 1.0;
    Model {
        name: "yaw",
        a,
        b,
        e,
        c,
        d,
        f,
        wy: vec![p.w_rate, p.w_yaw],
        g,
        g_max: vec![p.washout.workspace.rotation_deg[2].to_radians()],
        g_every_step: vec![false],
        u_max: vec![p.limits.velocity[5]],
        r: vec![p.r_rate],
    }
}

#[cfg(test)]
mod tests;

//! The tare: the payload's mass from the gravity currents of the home hold
//! at the start of a run, measured before the motion starts.
//!
//! A run starts at rest at home (the scripts open with `hold(home(), 2)`).
//! While the target stays there, still, the control loop's [`Tare`]:
//!
//! 1. lets the platform settle for [`TareSettings::settle`] (0.5 s): on the
//!    simulator it starts unloaded at home and sags under the payload's
//!    weight, on the robot the arming's hold has just handed over;
//! 2. averages the measured joint angles and motor currents over the next
//!    [`TareSettings::window`] (0.5 s), while the platform **dithers**: a
//!    small sine about home ([`TareSettings::dither_at`]; 1.5 mm along z at
//!    4 Hz by default, faded in over the settling's last 0.25 s and out
//!    over the 0.25 s after the window), so that every joint slides both
//!    ways and its dry friction averages out of the currents;
//! 3. fits the payload mass by a one-parameter least squares: at rest the
//!    motors hold the legs, the bare platform (the known part `y0` of the
//!    identification regressor, [`Dynamics::regressor_and_jacobian_from_joints`])
//!    and `m` times the payload's gravity column, its centre of mass where
//!    the description puts it — in task space, `Jqᵀ τ − y0 = m · y_c`, with
//!    the weight `(JqᵀJq)⁻¹` of `mpscript identify` (the internal forces
//!    the legs fight each other with drop out), so
//!    `m = y_cᵀ W (Jqᵀ τ − y0) / y_cᵀ W y_c`.
//!
//! Over whole periods of the dither the inertial and viscous torques
//! average to zero, and so does the dry friction's: the motion is half-wave
//! antisymmetric, and so is the friction torque it meets once each joint
//! slides (a joint held still by its stiction carries an unknown share of
//! the weight, up to its Coulomb torque — 11 % of the payload's weight on
//! the simulator with 0.02 N·m). Without the dither (`[control]
//! tare_dither` all 0) the tare subtracts the description's Coulomb
//! friction along each joint's settling motion instead ([`payload_mass`]).
//! The dither runs only when the pose stream shows the target holding home
//! until its fade-out ends ([`Tare::dither_lookahead`]): a motion that
//! leaves home earlier is never dithered into. Its ticks are flagged
//! `TickFlags::TARE_DITHER` and, like the engine's other own motions, left out of
//! the tracking errors.
//!
//! The result ([`TareEstimate`]) is published once through a [`TareCell`]
//! (atomics: the control thread never waits); `mpscript run` warns when it
//! differs from the payload it was told by more than the tolerance
//! ([`TareEstimate::mismatch`]: 15 % or 0.1 kg, whichever is larger), and
//! with `--payload auto` the controller's feed-forward takes the estimate
//! from the next tick on, before the script leaves home.
//!
//! ```
//! use engine::dynamics::Dynamics;
//! use engine::robot::RobotModel;
//! use engine::tare::{Tare, TareSettings, TareState};
//! let model = RobotModel::default_model();
//! let truth = Dynamics::new(&model.clone().with_payload(1.0));
//! let q = model.home_joints();
//! // The currents that hold a 1 kg payload at home.
//! let g = truth.gravity(&[0.0; 6]).unwrap();
//! let i = truth.currents(&g.tau);
//! let mut tare = Tare::new(TareSettings::default(), 0.3);
//! let told = Dynamics::new(&model.with_payload(0.3));
//! for k in 0..1001 {
//!     tare.observe(&told, k as f64 * 1e-3, true, &q, &i);
//! }
//! let TareState::Done(e) = tare.state() else { panic!("no estimate") };
//! assert!((e.mass - 1.0).abs() < 1e-6);
//! assert!(e.mismatch());
//! ```

use crate::dynamics::Dynamics;
use crate::pose::State;
use crate::robot::{ControlModel, Joints, NJ};
use nalgebra::{SMatrix, SVector};
use std::fmt;
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};

/// How the tare is taken (from `[control] tare_settle`, `tare_window`,
/// `tare_tolerance` of the robot description).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TareSettings {
    /// Time to settle at home before averaging (s), typically 0.5.
    pub settle: f64,
    /// Averaging window (s), typically 0.5; 0 turns the tare off.
    pub window: f64,
    /// Relative tolerance of the told payload (0.15) ...
    pub tolerance: f64,
    /// ... and the absolute one (kg, 0.1): the larger of the two applies.
    pub tolerance_kg: f64,
    /// The dither's amplitude per axis `[x, y, z, roll, pitch, yaw]` (m,
    /// rad); all 0 turns it off ([`TareSettings::dither_at`]).
    pub dither: [f64; 6],
    /// The dither's frequency (Hz): a whole number of periods in the window.
    pub dither_hz: f64,
}

impl Default for TareSettings {
    /// The description's defaults ([`ControlModel`]'s).
    fn default() -> Self {
        let c = ControlModel::default();
        TareSettings {
            settle: c.tare_settle,
            window: c.tare_window,
            tolerance: c.tare_tolerance[0],
            tolerance_kg: c.tare_tolerance[1],
            dither: c.tare_dither,
            dither_hz: c.tare_dither_hz,
        }
    }
}

/// Quintic smoothstep on [0, 1] and its first two derivatives in `u`.
fn smoothstep(u: f64) -> (f64, f64, f64) {
    if u <= 0.0 {
        (0.0, 0.0, 0.0)
    } else if u >= 1.0 {
        (1.0, 0.0, 0.0)
    } else {
        let (u2, u3) = (u * u, u * u * u);
        (
            u3 * (10.0 - 15.0 * u + 6.0 * u2),
            30.0 * u2 * (1.0 - u) * (1.0 - u),
            60.0 * u * (1.0 - u) * (1.0 - 2.0 * u),
        )
    }
}

impl TareSettings {
    /// The hold at home the tare needs at the start of a run (s).
    pub fn hold(&self) -> f64 {
        self.settle + self.window
    }

    /// Whether the home hold is dithered: an amplitude, a frequency, a
    /// window and a settling time to fade in over.
    pub fn dithers(&self) -> bool {
        self.window > 0.0
            && self.settle > 0.0
            && self.dither_hz > 0.0
            && self.dither.iter().any(|a| *a != 0.0)
    }

    /// The dither's fade in and out (s): half the settling time, at most 0.25 s.
    pub fn dither_ramp(&self) -> f64 {
        (0.5 * self.settle).min(0.25)
    }

    /// The dither at `t` (s since the start of the run) for a hold whose
    /// averaging ends (or was cut short) at `end`, as an offset of the
    /// target (pose, rates, accelerations in m and rad): `A · e(t) · sin(2π f (t −
    /// settle))`, `e` fading in over the ramp before the window, 1 through
    /// it, fading out over the ramp after `end` (each fade a quintic
    /// smoothstep, so the offset starts and ends with no step in position,
    /// rate or acceleration). `None` outside.
    ///
    /// Why: a joint at rest is held partly by its dry friction, by an
    /// amount that depends on where it came to rest. Moved back and forth
    /// through a whole number of periods, each joint slides both ways; the
    /// motion is half-wave antisymmetric (`d(t + T/2) = −d(t)`), so is the
    /// friction torque it meets, and its mean over the window is zero; so
    /// are the inertial and viscous torques'. What is left in the mean
    /// current is the gravity the tare weighs (the configuration's change
    /// enters to second order in the amplitude).
    ///
    /// # Real-time
    /// A few floating-point operations.
    pub fn dither_at(&self, t: f64, end: f64) -> Option<State> {
        if !self.dithers() {
            return None;
        }
        let ramp = self.dither_ramp();
        let start = self.settle - ramp;
        if t < start || t > end + ramp || end < start {
            return None;
        }
        let (ei, di, ddi) = smoothstep((t - start) / ramp);
        let (eo, dob, ddo) = smoothstep((t - end) / ramp);
        let (eo, dob, ddo) = (1.0 - eo, -dob, -ddo);
        let k = 1.0 / ramp;
        let e = ei * eo;
        let de = k * (di * eo + ei * dob);
        let dde = k * k * (ddi * eo + 2.0 * di * dob + ei * ddo);
        let w = std::f64::consts::TAU * self.dither_hz;
        let (s, c) = (w * (t - self.settle)).sin_cos();
        let mut d = State::default();
        for i in 0..6 {
            let amp = self.dither[i];
            d.p[i] = amp * e * s;
            d.v[i] = amp * (de * s + e * w * c);
            d.a[i] = amp * (dde * s + 2.0 * de * w * c - e * w * w * s);
        }
        Some(d)
    }
}

/// The tare's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TareEstimate {
    /// Estimated payload mass (kg), at least 0.
    pub mass: f64,
    /// The payload the run was told (kg): `--payload` or the description's.
    pub told: f64,
    /// The averaging window (s since the start of the run).
    pub from: f64,
    pub to: f64,
    /// Ticks averaged.
    pub samples: u32,
    /// The larger of the relative and absolute tolerances, in kg.
    pub tolerance_kg: f64,
}

impl TareEstimate {
    /// Whether the estimate and the told payload differ by more than the
    /// tolerance (15 % of the told payload or 0.1 kg, whichever is larger).
    pub fn mismatch(&self) -> bool {
        (self.mass - self.told).abs() > self.tolerance_kg
    }

    /// The operator's warning when [`TareEstimate::mismatch`].
    pub fn warning(&self) -> String {
        format!(
            "warning: the tare at home (t = {:.2}–{:.2} s, before the motion) weighs the payload {:.3} kg, \
             not the {:.3} kg the run was told (more than {:.3} kg apart): the feed-forward is off by the difference; \
             check the payload, give `--payload {:.2}`, or `--payload auto` to use the estimate",
            self.from, self.to, self.mass, self.told, self.tolerance_kg, self.mass
        )
    }
}

/// Where the tare is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TareState {
    /// Settling or averaging.
    Waiting,
    /// Estimated.
    Done(TareEstimate),
    /// The target left home (or the platform stopped) at `at` s, before
    /// the tare's hold was over: no estimate.
    Missed { at: f64 },
    /// Turned off (`tare_window = 0`).
    Off,
}

impl fmt::Display for TareState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TareState::Done(e) => write!(
                f,
                "payload {:.3} kg from the gravity currents at home (t = {:.2}–{:.2} s, {} ticks); told {:.3} kg{}",
                e.mass,
                e.from,
                e.to,
                e.samples,
                e.told,
                if e.mismatch() {
                    format!(", more than {:.3} kg apart", e.tolerance_kg)
                } else {
                    ", within the tolerance".into()
                }
            ),
            TareState::Missed { at } => write!(
                f,
                "not measured: the motion left home at t = {at:.3} s, before the end of the hold the tare needs \
                 (`[control] tare_settle` + `tare_window`); start the script with `hold(home(), 2)`"
            ),
            TareState::Waiting => write!(f, "not measured: the run ended first"),
            TareState::Off => write!(f, "off (`[control] tare_window = 0`)"),
        }
    }
}

/// The tare's accumulator, owned by the control loop. Fixed-size, `Copy`.
#[derive(Clone, Copy, Debug)]
pub struct Tare {
    settings: TareSettings,
    told: f64,
    q: Joints,
    i: Joints,
    n: u32,
    from: f64,
    /// The joints at the first tick: where the settling started from.
    q0: Option<Joints>,
    /// Ticks of the window the dither ran through ([`Tare::dither`]).
    dithered: u32,
    /// Whether the dither runs: decided once, when it is due to start
    /// ([`Tare::dither_lookahead`]).
    dither_on: Option<bool>,
    state: TareState,
}

impl Tare {
    /// A tare for a run told a payload of `told` kg.
    pub fn new(settings: TareSettings, told: f64) -> Tare {
        Tare {
            settings,
            told,
            q: [0.0; NJ],
            i: [0.0; NJ],
            n: 0,
            from: 0.0,
            q0: None,
            dithered: 0,
            dither_on: None,
            state: if settings.window > 0.0 {
                TareState::Waiting
            } else {
                TareState::Off
            },
        }
    }

    /// Where it is.
    pub fn state(&self) -> TareState {
        self.state
    }

    /// The dither to add to the target at `t` (s since the start of the
    /// run; [`TareSettings::dither_at`]): from the ramp before the window
    /// until the ramp after it, or after the moment the target left home.
    /// The control loop calls it on the ticks it follows the script's
    /// target; a window it ran through entirely is averaged without the
    /// dry-friction correction of [`payload_mass`].
    ///
    /// # Real-time
    pub fn dither(&mut self, t: f64) -> Option<State> {
        if self.dither_on != Some(true) {
            return None;
        }
        let end = match self.state {
            TareState::Waiting => self.settings.hold(),
            TareState::Done(e) => e.to,
            TareState::Missed { at } => at,
            TareState::Off => return None,
        };
        let d = self.settings.dither_at(t, end)?;
        if self.state == TareState::Waiting && t >= self.settings.settle {
            self.dithered += 1;
        }
        Some(d)
    }

    /// When the dither is due to start at `t` and not yet decided: how many
    /// setpoints, one per `period`, must be seen holding home still from
    /// now for it to end before the target may leave (its fade-out
    /// included). The control loop looks that far down the pose stream and
    /// says what it saw ([`Tare::decide_dither`]): a motion that leaves home
    /// earlier, or is not known that far ahead (the prompt's short ring),
    /// is never dithered into.
    pub fn dither_lookahead(&self, t: f64, period: f64) -> Option<usize> {
        let s = &self.settings;
        if self.dither_on.is_some()
            || self.state != TareState::Waiting
            || !s.dithers()
            || t < s.settle - s.dither_ramp()
        {
            return None;
        }
        Some(((s.hold() + s.dither_ramp() - t) / period).ceil().max(0.0) as usize + 1)
    }

    /// Whether the target holds home long enough for the dither (see
    /// [`Tare::dither_lookahead`]).
    pub fn decide_dither(&mut self, holds_home: bool) {
        self.dither_on = Some(holds_home);
    }

    /// One tick at time `t` (s since the start of the run): `at_home` says
    /// the target is at home, still, and the platform under control; `q`
    /// the measured joint angles (rad), `i` the motor currents (A).
    /// Returns the new state on the tick it changes (once per run).
    ///
    /// # Real-time
    /// No allocation; the estimate (one regressor, a 6 × 6 solve) on one tick.
    pub fn observe(
        &mut self,
        dynamics: &Dynamics,
        t: f64,
        at_home: bool,
        q: &Joints,
        i: &Joints,
    ) -> Option<TareState> {
        if self.state != TareState::Waiting {
            return None;
        }
        let s = self.settings;
        if !at_home {
            self.state = TareState::Missed { at: t };
            return Some(self.state);
        }
        if self.q0.is_none() {
            self.q0 = Some(*q);
        }
        if t < s.settle {
            return None;
        }
        if self.n == 0 {
            self.from = t;
        }
        for j in 0..NJ {
            self.q[j] += q[j];
            self.i[j] += i[j];
        }
        self.n += 1;
        if t + 1e-9 < s.settle + s.window {
            return None;
        }
        let n = self.n as f64;
        let (qm, im) = (self.q.map(|x| x / n), self.i.map(|x| x / n));
        let q0 = self.q0.unwrap_or(qm);
        // Dithered, each joint slid both ways: its dry friction averages out.
        let settled: Joints = if self.dithered >= self.n {
            [0.0; NJ]
        } else {
            std::array::from_fn(|j| qm[j] - q0[j])
        };
        self.state = TareState::Done(TareEstimate {
            mass: payload_mass(dynamics, &qm, &im, &settled).max(0.0),
            told: self.told,
            from: self.from,
            to: t,
            samples: self.n,
            tolerance_kg: (s.tolerance * self.told).max(s.tolerance_kg),
        });
        Some(self.state)
    }
}

/// A joint that settled by less than this (rad) did not slide into its
/// rest: its static friction is unknown, taken as 0.
const SLID: f64 = 1e-4;

/// The payload mass (kg) whose weight, with its centre of mass where
/// `dynamics`' description puts it, best explains the motor currents `i`
/// (A) that hold the platform at rest at joint angles `q`. Not clamped.
///
/// `settled` is how far each joint moved into that rest while settling
/// (rad). A joint that slid there stopped where the drive's imbalance fell
/// to its dry friction, so its friction still carries the description's
/// Coulomb torque `c` (`[sim] coulomb`, e.g. identified) against that
/// motion: the rigid torque is the motor's minus `c · sign(settled)`
/// (nothing without a Coulomb term in the description).
///
/// # Real-time
/// No allocation.
pub fn payload_mass(dynamics: &Dynamics, q: &Joints, i: &Joints, settled: &Joints) -> f64 {
    let zero = [0.0; NJ];
    let (reg, jq) = dynamics.regressor_and_jacobian_from_joints(q, &zero, &zero, 0.0);
    let model = dynamics.model();
    let c = model.payload.com;
    let col: SVector<f64, 6> = reg.y.column(0) + reg.y.fixed_columns::<3>(1) * c;
    let tpa = model.actuator.torque_per_amp();
    let tau = SVector::<f64, NJ>::from_fn(|j, _| {
        let stick = if settled[j].abs() > SLID {
            model.joints.coulomb[j % 3] * settled[j].signum()
        } else {
            0.0
        };
        i[j] * tpa - stick
    });
    let b = jq.transpose() * tau - reg.y0;
    let jtj: SMatrix<f64, 6, 6> = jq.transpose() * jq;
    let Some(w) = jtj.try_inverse() else {
        return f64::NAN;
    };
    let wc = w * col;
    let den = col.dot(&wc);
    if den > 0.0 {
        wc.dot(&b) / den
    } else {
        f64::NAN
    }
}

/// The tare's result, published once by the control thread and read by
/// any other (atomics; the writer never waits).
#[derive(Debug, Default)]
pub struct TareCell {
    /// 0 waiting, 1 done, 2 missed, 3 off: stored last.
    state: AtomicU8,
    f: [AtomicU64; 5],
    samples: AtomicU64,
}

impl TareCell {
    /// Publish `state` (once per run).
    ///
    /// # Real-time
    /// A few atomic stores.
    pub fn publish(&self, state: TareState) {
        let put = |k: usize, v: f64| self.f[k].store(v.to_bits(), Ordering::Relaxed);
        let code = match state {
            TareState::Waiting => 0,
            TareState::Done(e) => {
                for (k, v) in [e.mass, e.told, e.from, e.to, e.tolerance_kg]
                    .into_iter()
                    .enumerate()
                {
                    put(k, v);
                }
                self.samples.store(e.samples as u64, Ordering::Relaxed);
                1
            }
            TareState::Missed { at } => {
                put(2, at);
                2
            }
            TareState::Off => 3,
        };
        self.state.store(code, Ordering::Release);
    }

    /// What has been published.
    pub fn get(&self) -> TareState {
        let code = self.state.load(Ordering::Acquire);
        let f = |k: usize| f64::from_bits(self.f[k].load(Ordering::Relaxed));
        match code {
            1 => TareState::Done(TareEstimate {
                mass: f(0),
                told: f(1),
                from: f(2),
                to: f(3),
                tolerance_kg: f(4),
                samples: self.samples.load(Ordering::Relaxed) as u32,
            }),
            2 => TareState::Missed { at: f(2) },
            3 => TareState::Off,
            _ => TareState::Waiting,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::RobotModel;

    fn holding(kg: f64, com: [f64; 3]) -> (Joints, Joints) {
        let mut m = RobotModel::default_model().with_payload(kg);
        m.payload.com = nalgebra::Vector3::from(com);
        let d = Dynamics::new(&m);
        let g = d.gravity(&[0.0; 6]).expect("home");
        (m.home_joints(), d.currents(&g.tau))
    }

    #[test]
    fn exact_currents_give_the_mass() {
        let told = Dynamics::new(&RobotModel::default_model().with_payload(0.3));
        for kg in [0.0, 0.5, 1.0, 1.5] {
            let (q, i) = holding(kg, [0.0, 0.0, told.model().payload.com.z]);
            let m = payload_mass(&told, &q, &i, &[0.0; NJ]);
            assert!((m - kg).abs() < 1e-6, "{kg} kg estimated as {m}");
        }
    }

    #[test]
    fn an_off_centre_payload_still_weighs_its_mass() {
        // The COM 15 mm off in x: the fit's column keeps the described COM,
        // the tilt torque is not in its span, the weight is.
        let told = Dynamics::new(&RobotModel::default_model().with_payload(1.0));
        let z = told.model().payload.com.z;
        let (q, i) = holding(1.0, [0.015, 0.0, z]);
        let m = payload_mass(&told, &q, &i, &[0.0; NJ]);
        assert!((m - 1.0).abs() < 0.02, "{m}");
    }

    #[test]
    fn the_state_machine_settles_averages_and_publishes() {
        let d = Dynamics::new(&RobotModel::default_model());
        let (q, i) = holding(1.0, [0.0, 0.0, d.model().payload.com.z]);
        let mut tare = Tare::new(TareSettings::default(), 0.3);
        let mut changed = Vec::new();
        for k in 0..2000 {
            if let Some(s) = tare.observe(&d, k as f64 * 1e-3, true, &q, &i) {
                changed.push((k, s));
            }
        }
        assert_eq!(changed.len(), 1);
        let (k, TareState::Done(e)) = changed[0] else {
            panic!("{changed:?}")
        };
        assert_eq!(k, 1000);
        assert_eq!(e.samples, 501);
        assert!(e.mismatch() && (e.mass - 1.0).abs() < 1e-6);
        let cell = TareCell::default();
        assert_eq!(cell.get(), TareState::Waiting);
        cell.publish(TareState::Done(e));
        assert_eq!(cell.get(), TareState::Done(e));
        assert!(e.warning().contains("1.000 kg") && e.warning().contains("0.300 kg"));
    }

    #[test]
    fn the_dither_is_smooth_and_its_rates_are_its_derivatives() {
        let s = TareSettings::default();
        let (ramp, end) = (s.dither_ramp(), s.hold());
        assert_eq!(s.dither_at(s.settle - ramp - 1e-6, end), None);
        assert_eq!(s.dither_at(end + ramp + 1e-6, end), None);
        let h = 1e-6;
        let mut peak = 0.0f64;
        // Through the fades and the window, and a hold cut short at 0.62 s.
        for end in [end, 0.62] {
            for k in 0..=1400 {
                let t = s.settle - ramp + k as f64 * 1e-3;
                let at = |t: f64| s.dither_at(t, end).unwrap_or_default();
                let (d, m, p) = (at(t), at(t - h), at(t + h));
                let v = (p.p[2] - m.p[2]) / (2.0 * h);
                let a = (p.p[2] - 2.0 * d.p[2] + m.p[2]) / (h * h);
                assert!((v - d.v[2]).abs() < 1e-6, "t {t}: v {v} vs {}", d.v[2]);
                assert!(
                    (a - d.a[2]).abs() < 2e-3 * (1.0 + d.a[2].abs()),
                    "t {t}: a {a} vs {}",
                    d.a[2]
                );
                assert_eq!(d.p[0], 0.0);
                peak = peak.max(d.p[2].abs());
            }
        }
        assert!((peak - s.dither[2]).abs() < 1e-6, "{peak}");
        // Starts and ends at rest: no step in position, rate or acceleration.
        for t in [s.settle - ramp, end + ramp] {
            let d = s.dither_at(t, end).unwrap();
            assert!(
                d.p[2].abs() < 1e-12 && d.v[2].abs() < 1e-12 && d.a[2].abs() < 1e-9,
                "{d:?}"
            );
        }
        // Over the window, half-wave antisymmetric: its mean is zero.
        let n = (s.window / 1e-3).round() as usize;
        let mean: f64 = (0..n)
            .map(|k| s.dither_at(s.settle + k as f64 * 1e-3, end).unwrap().p[2])
            .sum::<f64>()
            / n as f64;
        assert!(mean.abs() < 1e-12, "{mean}");
        for k in 0..n / 2 {
            let t = s.settle + k as f64 * 1e-3;
            let half = 0.5 / s.dither_hz;
            let (a, b) = (
                s.dither_at(t, end).unwrap(),
                s.dither_at(t + half, end).unwrap(),
            );
            assert!((a.p[2] + b.p[2]).abs() < 1e-12);
        }
        let off = TareSettings {
            dither: [0.0; 6],
            ..s
        };
        assert_eq!(off.dither_at(0.7, end), None);
        // No settling to fade in over: no dither (rather than a step).
        let no_settle = TareSettings { settle: 0.0, ..s };
        assert_eq!(no_settle.dither_at(0.0, 0.5), None);
    }

    /// One joint: a PD to the dithered reference, dry friction that sticks
    /// below `c`, a constant gravity torque. The mean drive torque over the
    /// window is the gravity torque, wherever the joint came to rest; at rest
    /// without the dither it is off by up to the friction.
    #[test]
    fn a_dither_averages_dry_friction_out_of_a_joint_s_holding_torque() {
        let (kp, kd, inertia, c, g) = (10.0, 0.5, 2e-3, 0.02, 0.3);
        let s = TareSettings::default();
        let amp = 0.006; // rad of the joint for the platform's dither
        let dt = 1e-5;
        let hold = |dither: bool, q0: f64| {
            let (mut q, mut v, mut sum, mut n) = (q0, 0.0f64, 0.0, 0usize);
            let steps = (s.hold() / dt).round() as usize;
            for k in 0..steps {
                let t = k as f64 * dt;
                let r = if dither {
                    s.dither_at(t, s.hold())
                        .map(|d| d.p[2] / s.dither[2] * amp)
                        .unwrap_or(0.0)
                } else {
                    0.0
                };
                // The rest the joint would take without friction is g / kp
                // below the reference.
                let drive = kp * (r - q) - kd * v;
                let free = drive - g;
                let friction = if v.abs() > 1e-9 {
                    -c * v.signum()
                } else if free.abs() <= c {
                    -free
                } else {
                    -c * free.signum()
                };
                let acc = (free + friction) / inertia;
                let v_next = v + acc * dt;
                // Dry friction stops the joint rather than reverse it.
                v = if v != 0.0 && v_next.signum() != v.signum() {
                    0.0
                } else {
                    v_next
                };
                q += v * dt;
                if t >= s.settle {
                    sum += drive;
                    n += 1;
                }
            }
            sum / n as f64
        };
        let band = c / kp;
        for q0 in [-g / kp - 0.9 * band, -g / kp, -g / kp + 0.9 * band] {
            let still = hold(false, q0);
            let dithered = hold(true, q0);
            assert!(
                (dithered - g).abs() < 0.02 * c,
                "from {q0}: {dithered} vs gravity {g}"
            );
            if q0 != -g / kp {
                assert!((still - g).abs() > 0.5 * c, "from {q0}: {still}");
            }
        }
    }

    #[test]
    fn leaving_home_early_misses_and_the_tolerance_is_the_larger() {
        let d = Dynamics::new(&RobotModel::default_model());
        let (q, i) = holding(0.5, [0.0; 3]);
        let mut tare = Tare::new(TareSettings::default(), 0.5);
        assert_eq!(tare.observe(&d, 0.0, true, &q, &i), None);
        assert_eq!(
            tare.observe(&d, 0.7, false, &q, &i),
            Some(TareState::Missed { at: 0.7 })
        );
        assert_eq!(tare.observe(&d, 0.8, true, &q, &i), None);
        let e = |mass, told| TareEstimate {
            mass,
            told,
            from: 0.5,
            to: 1.0,
            samples: 501,
            tolerance_kg: (0.15f64 * told).max(0.1),
        };
        assert!(!e(0.39, 0.3).mismatch());
        assert!(e(0.41, 0.3).mismatch());
        assert!(!e(2.29, 2.0).mismatch());
        assert!(e(2.31, 2.0).mismatch());
    }
}

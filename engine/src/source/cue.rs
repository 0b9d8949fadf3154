//! The cue source: a vehicle's motion, through a cueing algorithm, into one
//! setpoint per control period.
//!
//! 1. **Samples** ([`CueSource::offer`]): motion samples of the vehicle
//!    (a game's telemetry, [`super::vehicle::LiveVehicle`], or a recorded
//!    drive, [`super::vehicle::RecordedVehicle`]) as they arrive; the newest
//!    since the last algorithm step is the one it takes (the others are
//!    counted, [`CueSource::superseded`]).
//! 2. **Cueing**: the algorithm ([`cueing::Cueing`], the classical washout or
//!    another) stepped at its own fixed rate — the classical one at the
//!    control rate, so a packet moves the very next setpoint — with its
//!    safety modes (stale hold, neutral, ramp-in) built in.
//! 3. **Smoothing**: the pose target through a critically damped
//!    second-order low-pass at [`SMOOTH_HZ`] (≈ 10 ms of delay): the
//!    algorithm holds a sample until the next arrives, and the steps of a
//!    60 packet/s input are what it takes out.
//! 4. **Timed poses**: each step's pose, stamped with its step's time,
//!    goes into a [`TimedPoseSource`], whose critically damped 10 Hz
//!    tracking makes position, velocity and acceleration consistent and
//!    joins the stream to the platform where it is; on roll and pitch it
//!    runs at 20 Hz ([`TRACK_BANDWIDTH_PER_AXIS`]) with a third of its
//!    velocity feed-forward ([`TRACK_FEEDFORWARD`]), so the platform never
//!    tilts faster than the cue's tilt rate. Together the two
//!    attenuate a 60 packet/s input's 60 Hz content about 1000 times.
//! 5. **Setpoints**: the tracking's acceleration integrated by the
//!    trapezoid into velocity and pose, so that each setpoint's pose is the
//!    last one's plus the mean of their velocities over the period (what
//!    the engine's continuity checks expect of a motion); it stays within
//!    half a period's motion of the tracking's own pose.
//! 6. **Additive effects** ([`CueSource::with_effects`],
//!    [`cueing::effects`]): road texture, kerbs and engine vibration
//!    (1–10 Hz, heave and roll) rendered every control period from the
//!    newest sample's effect inputs, on only while the algorithm is active,
//!    followed by a critically damped second-order filter at [`SMOOTH_HZ`]
//!    integrated by the trapezoid (an 8 Hz vibration keeps 93 % of its
//!    amplitude), and added to the setpoint — after the 10 Hz tracking,
//!    which would halve them. The sum goes to the engine's limits and
//!    safety filter like any setpoint.
//!
//! A cue of a live source is open-ended and not checked ahead by a dry run
//! ([`CueSource::OPEN_ENDED`], [`CueSource::BRAKE_AHEAD`]); a recorded drive's
//! cue is a motion of known length that `check` checks like any other.
//!
//! ```
//! use cueing::{ClassicalWashout, VehicleState, WashoutParams};
//! use engine::pose::State;
//! use engine::robot::RobotModel;
//! use engine::source::CueSource;
//! let limits = RobotModel::default_model().limits;
//! let washout = ClassicalWashout::new(WashoutParams::default(), 1000.0);
//! let mut cue = CueSource::new(Box::new(washout), &limits, 1e-3, State::default());
//! let mut braking = VehicleState::at_rest(0.0);
//! braking.specific_force.x = -4.0;
//! for k in 0..6000 {
//!     if k % 16 == 0 {
//!         braking.t = k as f64 * 1e-3;
//!         cue.offer(braking);
//!     }
//!     cue.step();
//! }
//! // Sustained braking: the nose pitched down (positive pitch); 4 m/s² at
//! // the "car" force scale 0.045 is g·sin(pitch) = 0.18 m/s², 1.05°.
//! assert!(cue.output().p[4] > 0.8f64.to_radians(), "{:?}", cue.output().p);
//! ```
//!
//! # Real-time
//! Stepping is plain arithmetic on fixed-size state with the classical
//! washout (it runs on the script thread all the same); the optimal
//! cueing's updates solve and allocate.

use super::timed::{SourceStep, TimedPoseSource};
use crate::pose::State;
use crate::robot::PoseLimits;
use crate::units::coords_to_si;
use cueing::cue::{Mode, Target};
use cueing::{Cueing, EffectParams, EffectRenderer, VehicleState};

/// Corner of the smoothing low-pass (Hz).
pub const SMOOTH_HZ: f64 = 30.0;

/// The tracking's velocity feed-forward per axis
/// ([`TimedPoseSource::with_tracking`]): whole on translation and yaw
/// (onsets with no lag), a third on roll and pitch, where the tilt runs at
/// its rate limit: the platform then never turns faster than the cue asks
/// (the tilt's 3°/s), at a lag of `2/ω` ([`TRACK_BANDWIDTH_PER_AXIS`]).
pub const TRACK_FEEDFORWARD: [f64; 6] = [1.0, 1.0, 1.0, 1.0 / 3.0, 1.0 / 3.0, 1.0];

/// The tracking's bandwidth per axis (rad/s): the timed source's 10 Hz, and
/// twice it on roll and pitch, whose lag `2/ω` is then 16 ms (the
/// tracking there, a second order with no zero, takes out a 60 packet/s
/// input's steps better than the whole feed-forward's at 10 Hz).
pub const TRACK_BANDWIDTH_PER_AXIS: [f64; 6] = {
    let w = super::timed::TRACK_BANDWIDTH;
    [w, w, w, 2.0 * w, 2.0 * w, w]
};

/// A critically damped second-order low-pass per axis, stepped at `dt`.
#[derive(Clone, Copy, Debug, Default)]
struct Smooth {
    p: [f64; 6],
    v: [f64; 6],
}

impl Smooth {
    fn step(&mut self, x: &[f64; 6], dt: f64) -> [f64; 6] {
        let w = 2.0 * std::f64::consts::PI * SMOOTH_HZ;
        for i in 0..6 {
            let a = w * w * (x[i] - self.p[i]) - 2.0 * w * self.v[i];
            self.v[i] += a * dt;
            self.p[i] += self.v[i] * dt;
        }
        self.p
    }
}

/// A critically damped second-order low-pass at [`SMOOTH_HZ`] per axis,
/// integrated by the trapezoid: each step's pose is the last one's plus the
/// mean of their velocities (the setpoints' own rule), exactly.
#[derive(Clone, Copy, Debug, Default)]
struct Follow {
    s: State,
}

impl Follow {
    fn step(&mut self, x: &[f64; 6], dt: f64) -> State {
        let w = 2.0 * std::f64::consts::PI * SMOOTH_HZ;
        let s = &mut self.s;
        for i in 0..6 {
            let (p0, v0, a0) = (s.p[i], s.v[i], s.a[i]);
            // a₁ = w²(x − p₁) − 2w v₁ with p₁, v₁ the trapezoid's of a₀, a₁.
            let rhs = w * w * (x[i] - p0 - dt * v0 - 0.25 * dt * dt * a0)
                - 2.0 * w * (v0 + 0.5 * dt * a0);
            let a1 = rhs / (1.0 + w * dt + 0.25 * w * w * dt * dt);
            let v1 = v0 + 0.5 * dt * (a0 + a1);
            s.p[i] = p0 + 0.5 * dt * (v0 + v1);
            s.v[i] = v1;
            s.a[i] = a1;
        }
        *s
    }
}

/// A cueing algorithm's poses as setpoints (see the module's front page).
pub struct CueSource {
    algo: Box<dyn Cueing>,
    /// Control periods per algorithm step.
    every: u64,
    /// Control period (s).
    dt: f64,
    timed: TimedPoseSource,
    ticks: u64,
    pending: Option<VehicleState>,
    /// The newest sample the algorithm took.
    taken: Option<VehicleState>,
    target: Target,
    /// The last step's algorithm step took a new sample.
    took: bool,
    smooth: Smooth,
    /// The setpoint: the tracking's acceleration, integrated by the trapezoid.
    out: State,
    offered: u64,
    superseded: u64,
    /// The additive effects and their filter's state, when any is on.
    effects: Option<(EffectRenderer, Follow)>,
}

impl CueSource {
    /// A live cue is open-ended: it ends on silence or a stop, not by itself.
    pub const OPEN_ENDED: bool = true;
    /// A live cue is not dry-run ahead: the control thread brakes ahead of
    /// limits.
    pub const BRAKE_AHEAD: bool = true;

    /// The cue of `algo`, with control period `dt` (s), starting at `from`
    /// (the state the last motion ended in, relative to home).
    pub fn new(algo: Box<dyn Cueing>, limits: &PoseLimits, dt: f64, from: State) -> Self {
        let every = (1.0 / (algo.rate_hz() * dt)).round().max(1.0) as u64;
        CueSource {
            algo,
            every,
            dt,
            timed: TimedPoseSource::new(limits, dt, limits.stale, from)
                .with_tracking(TRACK_BANDWIDTH_PER_AXIS, TRACK_FEEDFORWARD),
            ticks: 0,
            pending: None,
            taken: None,
            target: [0.0; 6],
            took: false,
            smooth: Smooth::default(),
            out: from,
            offered: 0,
            superseded: 0,
            effects: None,
        }
    }

    /// The cue with additive effects `p` (none when every gain is 0),
    /// added after the tracking (the front page's step 6).
    pub fn with_effects(mut self, p: EffectParams) -> Self {
        self.effects = p
            .any()
            .then(|| (EffectRenderer::new(p, self.dt), Follow::default()));
        self
    }

    /// A motion sample arrived: the next algorithm step takes it (or a
    /// newer one).
    pub fn offer(&mut self, s: VehicleState) {
        self.offered += 1;
        if self.pending.replace(s).is_some() {
            self.superseded += 1;
        }
    }

    /// One control period: an algorithm step when one is due, then the
    /// timed-pose source's step.
    pub fn step(&mut self) -> SourceStep {
        self.took = false;
        if self.ticks % self.every == 0 {
            let s = self.pending.take();
            self.took = s.is_some();
            if let Some(s) = &s {
                self.taken = Some(*s);
                if let Some((fx, _)) = &mut self.effects {
                    fx.offer(s);
                }
            }
            self.target = self.algo.step(s.as_ref());
        }
        let pose = self.smooth.step(&coords_to_si(self.target), self.dt);
        let t = self.ticks as f64 * self.dt;
        self.timed.pose(Some(t), pose);
        self.ticks += 1;
        let step = self.timed.step();
        let (dt, a) = (self.dt, step.state.a);
        let o = &mut self.out;
        for i in 0..6 {
            let v = o.v[i] + 0.5 * (o.a[i] + a[i]) * dt;
            o.p[i] += 0.5 * (o.v[i] + v) * dt;
            o.v[i] = v;
            o.a[i] = a[i];
        }
        let mut state = self.out;
        if let Some((fx, follow)) = &mut self.effects {
            let on = self.algo.mode() == Mode::Active;
            let e = follow.step(&coords_to_si(fx.step(on)), self.dt);
            for i in 0..6 {
                state.p[i] += e.p[i];
                state.v[i] += e.v[i];
                state.a[i] += e.a[i];
            }
        }
        SourceStep { state, ..step }
    }

    /// The last setpoint's state (m, m/s, m/s²; rad, …, relative to home),
    /// the effects included.
    pub fn output(&self) -> State {
        let mut s = self.out;
        if let Some((_, f)) = &self.effects {
            for i in 0..6 {
                s.p[i] += f.s.p[i];
                s.v[i] += f.s.v[i];
                s.a[i] += f.s.a[i];
            }
        }
        s
    }

    /// The algorithm's pose target now (mm, deg).
    pub fn target(&self) -> Target {
        self.target
    }

    /// The newest vehicle sample the algorithm took.
    pub fn vehicle(&self) -> Option<&VehicleState> {
        self.taken.as_ref()
    }

    /// The sample the last step took, if it took one.
    pub fn took(&self) -> Option<&VehicleState> {
        self.taken.as_ref().filter(|_| self.took)
    }

    /// Whether a sample waits for the next algorithm step.
    pub fn pending(&self) -> bool {
        self.pending.is_some()
    }

    /// The algorithm's mode.
    pub fn mode(&self) -> Mode {
        self.algo.mode()
    }

    /// The algorithm's name.
    pub fn algorithm(&self) -> &'static str {
        self.algo.name()
    }

    /// Spikes the algorithm's input limiter caught.
    pub fn spikes(&self) -> u64 {
        self.algo.spikes()
    }

    /// Samples offered, and those a newer one replaced before a step took them.
    pub fn offered(&self) -> u64 {
        self.offered
    }

    /// Samples a newer one replaced before a step took them.
    pub fn superseded(&self) -> u64 {
        self.superseded
    }

    /// Time since the cue started (s).
    pub fn time(&self) -> f64 {
        self.ticks as f64 * self.dt
    }

    /// At neutral and at rest: the algorithm waits or has returned, its
    /// target is home, and the setpoints have come to rest there (within
    /// 1 µm, 1 µm/s).
    pub fn settled(&self) -> bool {
        let out = self.output();
        matches!(self.algo.mode(), Mode::Neutral | Mode::Waiting)
            && self.target.iter().all(|v| v.abs() < 1e-9)
            && self.smooth.p.iter().all(|v| v.abs() < 1e-7)
            && out.p.iter().all(|v| v.abs() < 1e-6)
            && out.v.iter().all(|v| v.abs() < 1e-6)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::RobotModel;
    use cueing::maneuver::{Maneuver, ManeuverRun};
    use cueing::{ClassicalWashout, WashoutParams};

    /// Play `maneuver` at `rate` packets/s through the cue at 1 kHz: the
    /// setpoints' states.
    fn play(maneuver: Maneuver, rate: f64, seconds: f64) -> Vec<State> {
        let limits = RobotModel::default_model().limits;
        let w = ClassicalWashout::new(WashoutParams::default(), 1000.0);
        let mut cue = CueSource::new(Box::new(w), &limits, 1e-3, State::default());
        let mut car = ManeuverRun::new(maneuver);
        let mut next = 0.0;
        let mut out = Vec::new();
        for k in 0..(seconds * 1000.0) as usize {
            let t = k as f64 * 1e-3;
            if t + 1e-9 >= next {
                let mut s = car.step(1.0 / rate);
                s.t = next;
                cue.offer(s);
                next += 1.0 / rate;
            }
            out.push(cue.step().state);
        }
        out
    }

    /// The amplitude of `x`'s component at `f` Hz (sampled at 1 kHz).
    fn amplitude_at(x: &[f64], f: f64) -> f64 {
        let (mut c, mut s) = (0.0, 0.0);
        for (k, v) in x.iter().enumerate() {
            let ph = 2.0 * std::f64::consts::PI * f * k as f64 * 1e-3;
            c += v * ph.cos();
            s += v * ph.sin();
        }
        2.0 * (c * c + s * s).sqrt() / x.len() as f64
    }

    /// At 60 packets/s the setpoints' acceleration has no staircase buzz:
    /// its 60 Hz component is below 1 % of the acceleration's RMS, on every
    /// axis that moves.
    #[test]
    fn sixty_packets_a_second_leave_no_sixty_hertz_in_the_acceleration() {
        let out = play(Maneuver::Slalom, 60.0, 12.0);
        for axis in [1, 3, 5] {
            let a: Vec<f64> = out[2000..].iter().map(|s| s.a[axis]).collect();
            let rms = (a.iter().map(|v| v * v).sum::<f64>() / a.len() as f64).sqrt();
            let buzz = amplitude_at(&a, 60.0);
            assert!(rms > 0.0, "axis {axis} moves");
            assert!(
                buzz <= 0.01 * rms,
                "axis {axis}: 60 Hz {buzz:.3e} against RMS {rms:.3e}"
            );
        }
    }

    /// The platform never turns faster than the washout's tilt (3°/s) on
    /// a brake or a lap, whose tilts run at that rate: the roll and pitch
    /// tracking's feed-forward is a third ([`TRACK_FEEDFORWARD`]), which
    /// never overshoots a rate, where the whole one overshoots the rate
    /// limit's corners by 15 %.
    #[test]
    fn the_setpoints_tilt_no_faster_than_the_washouts_tilt_rate() {
        for m in [Maneuver::Brake, Maneuver::Lap] {
            let fastest = play(m, 60.0, m.duration_s())
                .iter()
                .map(|s| s.v[3].abs().max(s.v[4].abs()))
                .fold(0.0, f64::max)
                .to_degrees();
            let limit = WashoutParams::default().tilt_rate_deg_s;
            assert!(
                fastest <= limit * 1.0001 && fastest > 0.95 * limit,
                "{m:?}: {fastest}°/s"
            );
        }
    }

    /// The stream is continuous: each setpoint's pose is the last plus its
    /// velocity's trapezoid (the timed source's integration).
    #[test]
    fn a_cue_is_continuous_and_ends_settled_at_home() {
        let limits = RobotModel::default_model().limits;
        let w = ClassicalWashout::new(WashoutParams::default(), 1000.0);
        let mut cue = CueSource::new(Box::new(w), &limits, 1e-3, State::default());
        let mut car = ManeuverRun::new(Maneuver::Brake);
        let mut last = cue.output();
        let mut k = 0usize;
        while k < 30_000 && !(k > 20_000 && cue.settled()) {
            if k % 16 == 0 && k < 8000 {
                let mut s = car.step(0.016);
                s.t = k as f64 * 1e-3;
                cue.offer(s);
            }
            let st = cue.step().state;
            for i in 0..6 {
                assert!((st.p[i] - last.p[i]).abs() < 1e-3, "no jump at {k}");
            }
            last = st;
            k += 1;
        }
        assert!(
            cue.settled(),
            "back at home after the drive: {:?}",
            cue.output()
        );
        assert_eq!(cue.superseded(), 0);
    }
}

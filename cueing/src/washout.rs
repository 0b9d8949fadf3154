//! The classical washout (Conrad & Schmidt; Reid & Nahon), with the safety
//! state machine around it: vehicle state → platform pose targets.
//!
//! Each step, at a fixed rate:
//! 1. condition: clamp the input and limit spikes per axis
//!    ([`crate::condition`]);
//! 2. scale: specific force by [`WashoutParams::force_scale`], angular
//!    velocity by [`WashoutParams::rate_scale`];
//! 3. translation: `(f − (0, 0, g))` × [`WashoutParams::translation_gain`]
//!    through a 3rd-order high-pass (2nd order at `translation_hp_rad_s`,
//!    `translation_zeta`, times 1st order at `translation_break_rad_s`),
//!    integrated twice: `p = 1/(s² + 2ζω s + ω²) · s/(s + ωb) · a`;
//! 4. tilt coordination: the horizontal specific force through a 2nd-order
//!    low-pass (`tilt_lp_rad_s`, `tilt_zeta`), `pitch = asin(−f_x/g)`,
//!    `roll = asin(f_y/g)`, within `tilt_max_deg`, rate-limited to
//!    `tilt_rate_deg_s` (3°/s: below what is felt as rotation); on a
//!    recorded drive ([`ClassicalWashout::with_preview`]) half of each
//!    tilt the rate limit stretches out starts before the change it cues;
//! 5. rotation: the angular velocity through `s/(s² + 2ζω s + ω²)`
//!    (`rotation_hp_rad_s`, `rotation_zeta`) — high-passed and integrated;
//! 6. sum, and a soft limit into the [`Workspace`].
//!
//! Safety (none optional): the platform moves only on motion samples; no
//! sample for `stale_s` (100 ms) → hold; still none after `return_after_s`
//! (1 s) → back to neutral over at least `return_s` (2 s); paused, replay or
//! not in control → neutral the same way; motion again → the filters
//! restart at the new state and ramp in over `ramp_s` (2 s). Every change
//! of mode is a blend: the output never jumps, and the tilt never turns
//! faster than its limit, returns included.
//!
//! ```
//! use cueing::{ClassicalWashout, VehicleState, WashoutParams};
//! let mut w = ClassicalWashout::new(WashoutParams::default(), 100.0);
//! let mut braking = VehicleState::at_rest(0.0);
//! braking.specific_force.x = -6.0;
//! let mut pose = [0.0; 6];
//! for i in 0..1000 {
//!     braking.t = i as f64 / 100.0;
//!     pose = w.step(Some(&braking));
//! }
//! // 6 m/s² at the force scale 0.045: g·sin(pitch) = 0.27 m/s², 1.6°.
//! assert!(pose[4] > 1.0, "a sustained braking pitches the nose down: {pose:?}");
//! ```
//!
//! # Real-time
//! [`ClassicalWashout::step`] is allocation-free.

use crate::condition::{ConditionParams, Conditioner};
use crate::filter::{rate_limit, smoothstep, soft_limit, Tf2};
use crate::preview::Preview;
use crate::vehicle::{VehicleState, G};
use nalgebra::Vector3;

/// Platform pose targets relative to home: `[x, y, z]` mm, `[roll, pitch,
/// yaw]` deg (`R = Rz·Ry·Rx`).
pub type Target = [f64; 6];

/// The room the cue may use, each axis ± this about home.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Workspace {
    /// Translation half-ranges x, y, z (mm).
    pub translation_mm: [f64; 3],
    /// Rotation half-ranges roll, pitch, yaw (deg).
    pub rotation_deg: [f64; 3],
}

impl Default for Workspace {
    /// ±20 mm, ±12°: inside the platform's reach at every pose of the
    /// others.
    fn default() -> Self {
        Self {
            translation_mm: [20.0; 3],
            rotation_deg: [12.0; 3],
        }
    }
}

/// The washout's parameters (the "car" values by default).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WashoutParams {
    /// Input clamp and spike limiter.
    pub condition: ConditionParams,
    /// Scale of the specific force (dimensionless; 0.045: a car's 4–7 m/s²
    /// felt as 0.18–0.32 m/s², above the 0.17 m/s² threshold, by a tilt of
    /// 1–2° that the 3°/s rate follows; larger scales are stronger cues
    /// the rate limit delays, docs/cueing.md).
    pub force_scale: f64,
    /// Scale of the angular velocity (dimensionless; 0.3–1).
    pub rate_scale: f64,
    /// Gain of the translation channel, per axis (dimensionless; 0.3 of
    /// the scaled force keeps ±20 mm at the car's scale).
    pub translation_gain: [f64; 3],
    /// Translation high-pass corner ω (rad/s; 1–7).
    pub translation_hp_rad_s: f64,
    /// Translation high-pass damping ζ (0.7–1).
    pub translation_zeta: f64,
    /// Third-order break ωb (rad/s; 0.1–0.5).
    pub translation_break_rad_s: f64,
    /// Tilt low-pass corner (rad/s; 15: the rate limit keeps the tilt
    /// unfelt, the low-pass only delays; the literature's 2–5 goes with
    /// larger scales).
    pub tilt_lp_rad_s: f64,
    /// Tilt low-pass damping (0.7: less delay than 1 for the same corner).
    pub tilt_zeta: f64,
    /// Tilt rate limit (deg/s; 3).
    pub tilt_rate_deg_s: f64,
    /// Largest tilt (deg; g·sin 10° = 1.70 m/s²).
    pub tilt_max_deg: f64,
    /// Rotation high-pass corner (rad/s; 0.5–1).
    pub rotation_hp_rad_s: f64,
    /// Rotation high-pass damping.
    pub rotation_zeta: f64,
    /// No motion sample for this long → hold (s).
    pub stale_s: f64,
    /// Held this long → back to neutral (s).
    pub return_after_s: f64,
    /// Shortest return to neutral (s).
    pub return_s: f64,
    /// Ramp-in after a resume (s).
    pub ramp_s: f64,
    /// The room to use.
    pub workspace: Workspace,
}

impl Default for WashoutParams {
    fn default() -> Self {
        Self {
            condition: ConditionParams::default(),
            force_scale: 0.045,
            rate_scale: 0.5,
            translation_gain: [0.3, 0.3, 0.3],
            translation_hp_rad_s: 4.0,
            translation_zeta: 1.0,
            translation_break_rad_s: 0.3,
            tilt_lp_rad_s: 15.0,
            tilt_zeta: 0.7,
            tilt_rate_deg_s: 3.0,
            tilt_max_deg: 10.0,
            rotation_hp_rad_s: 1.0,
            rotation_zeta: 1.0,
            stale_s: 0.1,
            return_after_s: 1.0,
            return_s: 2.0,
            ramp_s: 2.0,
            workspace: Workspace::default(),
        }
    }
}

impl WashoutParams {
    /// The presets' names: "car", "rally", "flight".
    pub const PRESETS: [&'static str; 3] = ["car", "rally", "flight"];

    /// A preset by name (`stdlib/cueing.rhai` documents each value):
    /// - "car": the defaults — a road or race car, sustained cues by tilt,
    ///   onsets by translation;
    /// - "rally": rougher roads and harder inputs — more translation, a
    ///   higher spike threshold, a faster tilt low-pass;
    /// - "flight": an aircraft — smaller sustained forces, more rotation
    ///   (rates scaled 0.8, a slower rotation high-pass), up to 12° of
    ///   tilt, a slower translation high-pass.
    pub fn preset(name: &str) -> Option<WashoutParams> {
        let car = WashoutParams::default();
        match name {
            "car" => Some(car),
            "rally" => Some(WashoutParams {
                condition: ConditionParams {
                    force_spike: 12.0,
                    ..car.condition
                },
                translation_gain: [0.4, 0.4, 0.4],
                tilt_lp_rad_s: 20.0,
                ..car
            }),
            "flight" => Some(WashoutParams {
                force_scale: 0.035,
                rate_scale: 0.8,
                rotation_hp_rad_s: 0.5,
                tilt_max_deg: 12.0,
                translation_hp_rad_s: 3.0,
                ..car
            }),
            _ => None,
        }
    }
}

/// What the washout is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// No motion sample yet: neutral.
    Waiting,
    /// Cueing.
    Active,
    /// Motion samples stopped: holding the last pose.
    Hold,
    /// Going to (or at) neutral: stale for long, or paused, replay, not in control.
    Neutral,
}

/// A blend from one value to another over a duration, smoothstep-shaped.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Blend {
    from: f64,
    to: f64,
    t: f64,
    dur: f64,
}

impl Blend {
    const fn at(v: f64) -> Self {
        Self {
            from: v,
            to: v,
            t: 0.0,
            dur: 0.0,
        }
    }
    fn to(from: f64, to: f64, dur: f64) -> Self {
        Self {
            from,
            to,
            t: 0.0,
            dur,
        }
    }
    fn value(&self) -> f64 {
        if self.dur <= 0.0 {
            return self.to;
        }
        self.from + (self.to - self.from) * smoothstep(self.t / self.dur)
    }
    fn advance(&mut self, dt: f64) {
        self.t = (self.t + dt).min(self.dur);
    }
}

/// The filters' state.
#[derive(Clone, Copy, Debug)]
struct Channels {
    translation: [(Tf2, Tf2); 3],
    tilt_lp: [Tf2; 2],
    rotation: [Tf2; 3],
}

impl Channels {
    fn new(p: &WashoutParams, dt: f64) -> Self {
        let (w, z) = (p.translation_hp_rad_s, p.translation_zeta);
        let tr = (
            Tf2::new([0.0, 0.0, 1.0], [1.0, 2.0 * z * w, w * w], dt),
            Tf2::high_pass1(p.translation_break_rad_s, dt),
        );
        let (wr, zr) = (p.rotation_hp_rad_s, p.rotation_zeta);
        let rot = Tf2::new([0.0, 1.0, 0.0], [1.0, 2.0 * zr * wr, wr * wr], dt);
        Self {
            translation: [tr; 3],
            tilt_lp: [Tf2::low_pass2(p.tilt_lp_rad_s, p.tilt_zeta, dt); 2],
            rotation: [rot; 3],
        }
    }
}

/// A recorded drive's tilt, planned over the whole drive: each sample's
/// tilt target (the input clamp, the force scale, `tilt_max_deg`; no
/// low-pass, which would only delay) rate-limited forward in time (behind
/// each change) and backward (ahead of it), each at twice the tilt rate,
/// and the two averaged; then the same forward and backward at the tilt
/// rate. The result is centred on each change: a step's tilt is a ramp at
/// the tilt rate, half of it before the step and half after, and it never
/// turns faster than the tilt rate.
#[derive(Clone, Debug)]
struct TiltAhead {
    /// Drive time (s) and roll, pitch (deg), times rising.
    path: Vec<(f64, [f64; 2])>,
}

impl TiltAhead {
    fn new(p: &WashoutParams, drive: &Preview) -> Self {
        let t: Vec<f64> = drive.samples().iter().map(|s| s.t).collect();
        let targets: Vec<[f64; 2]> = drive
            .samples()
            .iter()
            .map(|s| {
                if s.is_finite() && s.flags.drives() {
                    let (f, _) = p.condition.clamp(s.specific_force, s.angular_velocity);
                    tilt_of(p, f.x * p.force_scale, f.y * p.force_scale)
                } else {
                    [0.0; 2]
                }
            })
            .collect();
        let centred = |v: &[[f64; 2]], rate: f64| {
            let (behind, ahead) = (limited(&t, v, rate, true), limited(&t, v, rate, false));
            behind
                .iter()
                .zip(&ahead)
                .map(|(b, a)| [0.5 * (b[0] + a[0]), 0.5 * (b[1] + a[1])])
                .collect::<Vec<_>>()
        };
        let r = p.tilt_rate_deg_s;
        let path = centred(&centred(&targets, 2.0 * r), r);
        Self {
            path: t.into_iter().zip(path).collect(),
        }
    }

    /// The tilt at drive time `t`, linearly between samples; `None`
    /// outside the drive.
    fn at(&self, t: f64) -> Option<[f64; 2]> {
        let n = self.path.partition_point(|(ts, _)| *ts <= t);
        if n == 0 || n == self.path.len() {
            return None;
        }
        let ((t0, a), (t1, b)) = (self.path[n - 1], self.path[n]);
        let x = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
        Some(std::array::from_fn(|i| a[i] + (b[i] - a[i]) * x))
    }
}

/// `v` (at times `t`, rising) rate-limited to `rate` per second, forward
/// in time (each change followed) or backward (each change led).
fn limited(t: &[f64], v: &[[f64; 2]], rate: f64, forward: bool) -> Vec<[f64; 2]> {
    let mut out = v.to_vec();
    let n = out.len();
    for k in 1..n {
        let (from, to) = if forward {
            (k - 1, k)
        } else {
            (n - k, n - k - 1)
        };
        let step = rate * (t[from] - t[to]).abs();
        let last = out[from];
        for (x, l) in out[to].iter_mut().zip(last) {
            *x = x.clamp(l - step, l + step);
        }
    }
    out
}

/// Roll and pitch (deg) that render the scaled horizontal specific force
/// `fx`, `fy` (m/s²) by gravity, within `tilt_max_deg`.
fn tilt_of(p: &WashoutParams, fx: f64, fy: f64) -> [f64; 2] {
    let max = p.tilt_max_deg.to_radians().sin() * G;
    let (fx, fy) = (fx.clamp(-max, max), fy.clamp(-max, max));
    [(fy / G).asin().to_degrees(), (-fx / G).asin().to_degrees()]
}

/// The classical washout and its safety state machine, stepped at a fixed
/// rate.
#[derive(Clone, Debug)]
pub struct ClassicalWashout {
    p: WashoutParams,
    dt: f64,
    fresh: Channels,
    ch: Channels,
    cond: Conditioner,
    mode: Mode,
    since_sample: f64,
    /// The latest sample's specific force and angular velocity, conditioned.
    input: (Vector3<f64>, Vector3<f64>),
    /// The filters' translation + rotation output (mm, deg), tilt apart.
    dynamic: Target,
    /// What the filters' output was when the last return began.
    old: Target,
    old_fade: Blend,
    gain: Blend,
    tilt_target: [f64; 2],
    /// Roll, pitch of tilt coordination (deg).
    tilt: [f64; 2],
    /// A recorded drive's tilt, and the drive's time now (s).
    ahead: Option<TiltAhead>,
    now: f64,
    out: Target,
}

impl ClassicalWashout {
    /// A washout stepped `rate_hz` times a second.
    pub fn new(p: WashoutParams, rate_hz: f64) -> Self {
        let dt = 1.0 / rate_hz;
        let ch = Channels::new(&p, dt);
        Self {
            p,
            dt,
            fresh: ch,
            ch,
            cond: Conditioner::default(),
            mode: Mode::Waiting,
            since_sample: f64::INFINITY,
            input: (Vector3::new(0.0, 0.0, G), Vector3::zeros()),
            dynamic: [0.0; 6],
            old: [0.0; 6],
            old_fade: Blend::at(0.0),
            gain: Blend::at(0.0),
            tilt_target: [0.0; 2],
            tilt: [0.0; 2],
            ahead: None,
            now: 0.0,
            out: [0.0; 6],
        }
    }

    /// Tilt as a recorded drive asks, planned over the drive: half of each
    /// tilt that the rate limit stretches out comes before its change, half
    /// after, where a live cue can only start it at the change. Past the
    /// drive's end, as live.
    pub fn with_preview(mut self, drive: &Preview) -> Self {
        self.ahead = Some(TiltAhead::new(&self.p, drive));
        self
    }

    /// What it is doing.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The parameters.
    pub fn params(&self) -> &WashoutParams {
        &self.p
    }

    /// The rate it is stepped at (Hz).
    pub fn rate_hz(&self) -> f64 {
        1.0 / self.dt
    }

    /// Spikes the input's limiter caught.
    pub fn spikes(&self) -> u64 {
        self.cond.spikes()
    }

    /// One step: `sample` is the motion sample that arrived since the last
    /// step, if one did. Returns the pose target.
    ///
    /// # Real-time
    /// Allocation-free.
    pub fn step(&mut self, sample: Option<&VehicleState>) -> Target {
        self.step_with(sample, |_, _, _| {})
    }

    /// [`Self::step`] with another cueing law inside the same safety state
    /// machine: in the active mode, after the classical filters have run,
    /// `law` gets the conditioned input (specific force m/s², angular
    /// velocity rad/s) and the filters' translation + rotation (mm, deg) and
    /// tilt target (roll, pitch deg), and may replace them. The blends,
    /// the tilt's rate limit and the workspace's soft limit apply to what it
    /// leaves (`crate::optimal` uses it).
    pub(crate) fn step_with(
        &mut self,
        sample: Option<&VehicleState>,
        law: impl FnOnce((Vector3<f64>, Vector3<f64>), &mut Target, &mut [f64; 2]),
    ) -> Target {
        self.since_sample += self.dt;
        match sample {
            Some(s) => self.now = s.t,
            None => self.now += self.dt,
        }
        let sample = sample.filter(|s| s.is_finite());
        match sample {
            Some(s) if s.flags.drives() => {
                if matches!(self.mode, Mode::Waiting | Mode::Neutral) {
                    self.resume(s);
                }
                let dt = self.since_sample.min(1.0);
                self.input =
                    self.cond
                        .step(&self.p.condition, s.specific_force, s.angular_velocity, dt);
                self.mode = Mode::Active;
                self.since_sample = 0.0;
            }
            Some(_) => {
                self.since_sample = 0.0;
                if matches!(self.mode, Mode::Active | Mode::Hold) {
                    self.go_neutral();
                }
            }
            None => match self.mode {
                Mode::Active if self.since_sample > self.p.stale_s => self.mode = Mode::Hold,
                Mode::Hold if self.since_sample > self.p.return_after_s => self.go_neutral(),
                _ => {}
            },
        }
        match self.mode {
            Mode::Hold => return self.out,
            Mode::Active => {
                self.run_filters();
                law(self.input, &mut self.dynamic, &mut self.tilt_target);
            }
            Mode::Waiting | Mode::Neutral => {}
        }
        self.compose()
    }

    /// Restart the filters at `s` and ramp them in from nothing.
    fn resume(&mut self, s: &VehicleState) {
        self.ch = self.fresh;
        self.cond.reset();
        let f = s.specific_force * self.p.force_scale;
        self.ch.tilt_lp[0].settle(f.x);
        self.ch.tilt_lp[1].settle(f.y);
        self.dynamic = [0.0; 6];
        self.gain = Blend::to(0.0, 1.0, self.p.ramp_s);
    }

    /// Fade what the filters give now to nothing, and the tilt to level.
    fn go_neutral(&mut self) {
        let now = self.dynamic_now();
        self.old = now;
        self.old_fade = Blend::to(1.0, 0.0, self.p.return_s);
        self.gain = Blend::at(0.0);
        self.dynamic = [0.0; 6];
        self.tilt_target = [0.0; 2];
        self.mode = Mode::Neutral;
    }

    fn dynamic_now(&self) -> Target {
        let (o, g) = (self.old_fade.value(), self.gain.value());
        std::array::from_fn(|i| o * self.old[i] + g * self.dynamic[i])
    }

    /// Steps 2–5 of the pipeline on the latest conditioned sample (held
    /// between samples: the filters run at the step rate).
    fn run_filters(&mut self) {
        let p = &self.p;
        let (f, w) = self.input;
        let f = f * p.force_scale;
        let w = w * p.rate_scale;
        let a = [f.x, f.y, f.z - G * p.force_scale];
        for (i, ai) in a.iter().enumerate() {
            let (second, first) = &mut self.ch.translation[i];
            self.dynamic[i] = 1000.0 * second.step(first.step(p.translation_gain[i] * ai));
        }
        let fx = self.ch.tilt_lp[0].step(f.x);
        let fy = self.ch.tilt_lp[1].step(f.y);
        self.tilt_target = tilt_of(p, fx, fy);
        if let Some(planned) = self.ahead.as_ref().and_then(|a| a.at(self.now)) {
            self.tilt_target = planned;
        }
        for i in 0..3 {
            self.dynamic[3 + i] = self.ch.rotation[i].step(w[i]).to_degrees();
        }
    }

    /// Step 6: blend, tilt at its rate, sum, soft-limit.
    fn compose(&mut self) -> Target {
        self.gain.advance(self.dt);
        self.old_fade.advance(self.dt);
        let dynamic = self.dynamic_now();
        let g = self.gain.value();
        let step = self.p.tilt_rate_deg_s * self.dt;
        for i in 0..2 {
            self.tilt[i] = rate_limit(self.tilt[i], g * self.tilt_target[i], step);
        }
        let ws = &self.p.workspace;
        let tilt = [0.0, 0.0, 0.0, self.tilt[0], self.tilt[1], 0.0];
        let (t, r) = (ws.translation_mm, ws.rotation_deg);
        let limits = [t[0], t[1], t[2], r[0], r[1], r[2]];
        for (i, out) in self.out.iter_mut().enumerate() {
            *out = soft_limit(dynamic[i] + tilt[i], limits[i]);
        }
        self.out
    }
}

#[cfg(test)]
mod tests;

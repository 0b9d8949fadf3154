//! Additive effects: small vertical and roll motions rendered from the
//! vehicle's effect inputs ([`crate::vehicle::Effects`]) and added after
//! the cueing algorithm — what the platform's 10 Hz bandwidth can render
//! and a large hexapod's cannot.
//!
//! Each effect lies in the band [`BAND_HZ`] (1–10 Hz), has one gain (0
//! switches it off) and needs its input in the packets (an effect whose
//! input the format lacks renders nothing):
//! - **road texture** from the suspension travel: the four wheels' travel
//!   through a band-pass (2nd-order high-pass at 1 Hz, 2nd-order low-pass
//!   at 10 Hz), their mean as heave and their left-right difference as
//!   roll, times [`EffectParams::road_gain`] (mm of platform per mm of
//!   travel);
//! - **kerbs** from the rumble strips: a [`EffectParams::kerb_hz`] (8 Hz)
//!   vibration of [`EffectParams::kerb_mm`] (mm) per unit of rumble, on the
//!   side whose wheels are on the strip (both: heave; one side: heave and
//!   roll);
//! - **engine vibration** from the engine speed: a heave vibration of
//!   [`EffectParams::engine_mm`] (mm) at [`EffectParams::engine_rpm_max`],
//!   proportionally less below, at a frequency rising with the speed from
//!   2 Hz at standstill to 10 Hz at `engine_rpm_max` (the firing frequency
//!   itself, 30–300 Hz, is far above any platform's bandwidth).
//!
//! A side's motion becomes a roll about the platform's centre with a lever
//! of [`ROLL_LEVER_MM`]. Every effect fades in and out over
//! [`EffectParams::fade_s`]: out when the cue is not active (waiting,
//! holding a stale stream, at or going to neutral, paused), in again when it
//! is; amplitudes change through a 10 Hz low-pass, so a kerb's edge does
//! not jump. The output is an offset of the pose target; the engine adds
//! it after the algorithm's, and it goes through the engine's limits and
//! safety filter with the rest.
//!
//! ```
//! use cueing::effects::{EffectParams, EffectRenderer};
//! use cueing::VehicleState;
//! let mut fx = EffectRenderer::new(EffectParams::default(), 0.001);
//! let mut on_kerb = VehicleState::at_rest(0.0);
//! on_kerb.effects.rumble = Some([1.0; 4]);
//! fx.offer(&on_kerb);
//! let peak = (0..1000).map(|_| fx.step(true)[2].abs()).fold(0.0, f64::max);
//! assert!(peak > 0.5 * EffectParams::default().kerb_mm, "{peak}");
//! ```
//!
//! # Real-time
//! [`EffectRenderer::step`] is allocation-free; the type is `Copy`.

use crate::filter::Tf2;
use crate::vehicle::VehicleState;
use crate::washout::Target;
use std::f64::consts::TAU;

/// The band the effects are rendered in (Hz).
pub const BAND_HZ: (f64, f64) = (1.0, 10.0);

/// The lever a side's vertical motion turns into a roll with (mm).
pub const ROLL_LEVER_MM: f64 = 150.0;

/// The effects' gains (the "car" values by default).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EffectParams {
    /// Road texture: platform motion per suspension travel in the band
    /// (mm per mm; 0.3; 0 off).
    pub road_gain: f64,
    /// Kerbs: vibration amplitude per unit of rumble (mm; 0.3; 0 off).
    pub kerb_mm: f64,
    /// Kerbs: the vibration's frequency (Hz, within [`BAND_HZ`]; 8).
    pub kerb_hz: f64,
    /// Engine: vibration amplitude at `engine_rpm_max` (mm; 0.05; 0 off).
    pub engine_mm: f64,
    /// Engine: the speed the amplitude and frequency are largest at (rev/min; 8000).
    pub engine_rpm_max: f64,
    /// Fade in and out (s; 0.3).
    pub fade_s: f64,
}

impl Default for EffectParams {
    fn default() -> Self {
        Self {
            road_gain: 0.3,
            kerb_mm: 0.3,
            kerb_hz: 8.0,
            engine_mm: 0.05,
            engine_rpm_max: 8000.0,
            fade_s: 0.3,
        }
    }
}

impl EffectParams {
    /// Every effect off.
    pub const OFF: EffectParams = EffectParams {
        road_gain: 0.0,
        kerb_mm: 0.0,
        kerb_hz: 8.0,
        engine_mm: 0.0,
        engine_rpm_max: 8000.0,
        fade_s: 0.3,
    };

    /// A preset's effects by name ("car", "rally", "flight"; as
    /// [`crate::WashoutParams::preset`]): the rally car's rougher, the
    /// aircraft's without kerbs.
    pub fn preset(name: &str) -> Option<EffectParams> {
        let car = EffectParams::default();
        match name {
            "car" => Some(car),
            "rally" => Some(EffectParams {
                road_gain: 0.5,
                kerb_mm: 0.4,
                ..car
            }),
            "flight" => Some(EffectParams {
                road_gain: 0.2,
                kerb_mm: 0.0,
                engine_mm: 0.03,
                ..car
            }),
            _ => None,
        }
    }

    /// Whether any effect is on.
    pub fn any(&self) -> bool {
        self.road_gain > 0.0 || self.kerb_mm > 0.0 || self.engine_mm > 0.0
    }
}

/// A band-pass: 2nd-order high-pass then 2nd-order low-pass (Butterworth).
#[derive(Clone, Copy, Debug)]
struct BandPass(Tf2, Tf2);

impl BandPass {
    fn new(dt: f64) -> Self {
        let z = std::f64::consts::FRAC_1_SQRT_2;
        BandPass(
            Tf2::high_pass2(TAU * BAND_HZ.0, z, dt),
            Tf2::low_pass2(TAU * BAND_HZ.1, z, dt),
        )
    }
    fn step(&mut self, x: f64) -> f64 {
        self.1.step(self.0.step(x))
    }
}

/// The effects, stepped every control period.
#[derive(Clone, Copy, Debug)]
pub struct EffectRenderer {
    p: EffectParams,
    dt: f64,
    /// The newest sample's inputs: suspension travel left, right (mm),
    /// rumble left, right, engine speed (rev/min).
    suspension: Option<[f64; 2]>,
    rumble: [f64; 2],
    rpm: f64,
    road: [BandPass; 2],
    /// Amplitude low-passes: kerb left, right, engine.
    amp: [Tf2; 3],
    kerb_phase: f64,
    engine_phase: f64,
    fade: f64,
}

impl EffectRenderer {
    /// Effects stepped every `dt` seconds.
    pub fn new(p: EffectParams, dt: f64) -> Self {
        let amp = Tf2::low_pass2(TAU * BAND_HZ.1, 1.0, dt);
        Self {
            p,
            dt,
            suspension: None,
            rumble: [0.0; 2],
            rpm: 0.0,
            road: [BandPass::new(dt); 2],
            amp: [amp; 3],
            kerb_phase: 0.0,
            engine_phase: 0.0,
            fade: 0.0,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &EffectParams {
        &self.p
    }

    /// A motion sample arrived: its effect inputs are the ones rendered
    /// until the next (a format without one renders nothing of it).
    pub fn offer(&mut self, s: &VehicleState) {
        let e = &s.effects;
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        self.suspension = e.suspension_m.filter(|w| finite(w)).map(|w| {
            [
                500.0 * (w[0] + w[2]), // left: front-left, rear-left (mm, mean)
                500.0 * (w[1] + w[3]),
            ]
        });
        self.rumble = e.rumble.filter(|r| finite(r)).map_or([0.0; 2], |r| {
            [
                r[0].max(r[2]).clamp(0.0, 1.0),
                r[1].max(r[3]).clamp(0.0, 1.0),
            ]
        });
        self.rpm = e.rpm.filter(|r| r.is_finite()).map_or(0.0, |r| r.max(0.0));
    }

    /// One control period: the effects' offset of the pose target, `[x, y,
    /// z]` mm and `[roll, pitch, yaw]` deg (only z and roll move). `on`:
    /// the cue is active (driving, fresh samples); off, every effect fades
    /// out.
    ///
    /// # Real-time
    /// Allocation-free.
    pub fn step(&mut self, on: bool) -> Target {
        let p = &self.p;
        let rate = self.dt / p.fade_s.max(self.dt);
        self.fade = if on {
            self.fade + rate
        } else {
            self.fade - rate
        }
        .clamp(0.0, 1.0);
        // Road texture: the band of each side's travel.
        let (sl, sr) = match self.suspension {
            Some([l, r]) => (self.road[0].step(l), self.road[1].step(r)),
            None => (self.road[0].step(0.0), self.road[1].step(0.0)),
        };
        let road = [p.road_gain * sl, p.road_gain * sr];
        // Kerbs: each side's rumble, its amplitude smoothed.
        let kl = self.amp[0].step(p.kerb_mm * self.rumble[0]);
        let kr = self.amp[1].step(p.kerb_mm * self.rumble[1]);
        self.kerb_phase = (self.kerb_phase + TAU * p.kerb_hz * self.dt) % TAU;
        let ks = self.kerb_phase.sin();
        // Engine: amplitude and frequency with the speed.
        let share = (self.rpm / p.engine_rpm_max.max(1.0)).min(1.0);
        let ea = self.amp[2].step(p.engine_mm * share);
        let f = BAND_HZ.0 + 1.0 + (BAND_HZ.1 - BAND_HZ.0 - 1.0) * share;
        self.engine_phase = (self.engine_phase + TAU * f * self.dt) % TAU;
        let engine = ea * self.engine_phase.sin();
        let left = road[0] + kl * ks;
        let right = road[1] + kr * ks;
        let z = 0.5 * (left + right) + engine;
        let roll = (0.5 * (left - right) / ROLL_LEVER_MM).atan().to_degrees();
        let m = crate::filter::smoothstep(self.fade);
        [0.0, 0.0, m * z, m * roll, 0.0, 0.0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maneuver::{Maneuver, ManeuverRun};

    /// Drive `maneuver`'s packets at 60/s through the effects at 1 kHz for
    /// `secs`: the heave and roll offsets.
    fn render(p: EffectParams, maneuver: Maneuver, secs: f64, on: bool) -> Vec<[f64; 2]> {
        let mut fx = EffectRenderer::new(p, 1e-3);
        let mut car = ManeuverRun::new(maneuver);
        (0..(secs * 1000.0) as usize)
            .map(|k| {
                if k % 16 == 0 {
                    fx.offer(&car.step(0.016));
                }
                let o = fx.step(on);
                [o[2], o[3]]
            })
            .collect()
    }

    /// The share of `x`'s power (1 kHz samples) between `lo` and `hi` Hz,
    /// and its RMS.
    fn band_share(x: &[f64], lo: f64, hi: f64) -> (f64, f64) {
        let n = x.len();
        let (mut inside, mut all) = (0.0, 0.0);
        for k in 1..n / 2 {
            let f = k as f64 * 1000.0 / n as f64;
            if f > 60.0 {
                break;
            }
            let (mut c, mut s) = (0.0, 0.0);
            for (i, v) in x.iter().enumerate() {
                let ph = TAU * k as f64 * i as f64 / n as f64;
                c += v * ph.cos();
                s += v * ph.sin();
            }
            let pw = c * c + s * s;
            all += pw;
            if (lo..=hi).contains(&f) {
                inside += pw;
            }
        }
        let rms = (x.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
        (inside / all, rms)
    }

    #[test]
    fn a_kerb_vibrates_the_platform_in_the_band_and_nothing_with_no_gain() {
        // The kerbs maneuver's first kerb: 3 s to 4 s. (Its road texture
        // is at 15 Hz, above the band: the kerb effect alone here.)
        let kerb = EffectParams {
            road_gain: 0.0,
            ..EffectParams::default()
        };
        let out = render(kerb, Maneuver::Kerbs, 5.0, true);
        let z: Vec<f64> = out[3000..4000].iter().map(|o| o[0]).collect();
        let (share, rms) = band_share(&z, BAND_HZ.0, BAND_HZ.1);
        assert!(share > 0.9, "{share}");
        assert!(rms > 0.15, "{rms} mm");
        // Before the kerb only the engine's 0.05 mm hum.
        let before = out[1000..2900]
            .iter()
            .map(|o| o[0].abs())
            .fold(0.0, f64::max);
        assert!(before < 0.06, "{before} mm");
        let none = render(EffectParams::OFF, Maneuver::Kerbs, 5.0, true);
        assert!(none.iter().all(|o| o[0] == 0.0 && o[1] == 0.0));
    }

    #[test]
    fn a_kerb_on_one_side_rolls_toward_it_and_effects_fade_out_when_off() {
        let mut fx = EffectRenderer::new(EffectParams::default(), 1e-3);
        let mut s = VehicleState::at_rest(0.0);
        s.effects.rumble = Some([1.0, 0.0, 1.0, 0.0]);
        fx.offer(&s);
        let mut roll_z = 0.0;
        for _ in 0..1000 {
            let o = fx.step(true);
            roll_z += o[2] * o[3];
        }
        // The left side rising with the heave is a positive roll (the
        // left side up, REP 103).
        assert!(roll_z > 0.0, "{roll_z}");
        let off: Vec<f64> = (0..1000).map(|_| fx.step(false)[2]).collect();
        assert!(off[400..].iter().all(|z| *z == 0.0), "faded out in 0.3 s");
        // Never a jump: 1 ms steps of an 8 Hz 0.3 mm vibration are < 0.02 mm.
        let mut fx = EffectRenderer::new(EffectParams::default(), 1e-3);
        let mut last = 0.0;
        for k in 0..3000 {
            if k == 500 {
                fx.offer(&s);
            }
            let z = fx.step(true)[2];
            assert!((z - last).abs() < 0.02, "{k}: {last} → {z}");
            last = z;
        }
    }

    #[test]
    fn road_texture_follows_the_suspension_in_the_band_and_ignores_its_slow_travel() {
        let mut fx = EffectRenderer::new(
            EffectParams {
                kerb_mm: 0.0,
                engine_mm: 0.0,
                ..EffectParams::default()
            },
            1e-3,
        );
        let mut s = VehicleState::at_rest(0.0);
        let mut z = Vec::new();
        for k in 0..4000 {
            let t = k as f64 * 1e-3;
            if k % 16 == 0 {
                // 20 mm of slow (0.2 Hz) travel and ±2 mm of 5 Hz texture.
                let w = 0.02 * (TAU * 0.2 * t).sin() + 0.002 * (TAU * 5.0 * t).sin();
                s.effects.suspension_m = Some([w; 4]);
                fx.offer(&s);
            }
            z.push(fx.step(true)[2]);
        }
        let tail = &z[2000..];
        let (share, rms) = band_share(tail, 4.0, 6.0);
        assert!(share > 0.8, "{share}");
        // 0.3 × 2 mm amplitude: an RMS near 0.42 mm.
        assert!((0.3..0.5).contains(&rms), "{rms}");
    }
}

//! A maneuver through a cueing, offline: what the vehicle's occupant and
//! the platform's would feel, and the figures that compare them.
//!
//! [`run`] steps a cueing law (any `FnMut(Option<&VehicleState>) -> Target`,
//! e.g. [`crate::ClassicalWashout::step`] or
//! [`crate::OptimalCueing::step`]) at the update rate on a maneuver's
//! packets (60/s, as `telemetry fake` sends them), the platform following
//! each pose target exactly. [`feel`] turns the poses into the specific
//! force and angular velocity at the occupant's head (second differences of
//! the head's position, gravity through the attitude: a tilt reads as a
//! horizontal force), and both the vehicle's and the platform's through the
//! otolith and canal models ([`crate::vestibular`]). [`Figures::of`]
//! compares them:
//! - perceived specific force (x and y together): Pearson correlation, RMSE,
//!   delay (the lag of the cross-correlation's peak, the platform behind
//!   positive);
//! - perceived angular velocity (three axes): correlation and RMSE;
//! - false cues: updates where the platform's specific force (x or y) is
//!   above the threshold and opposite the vehicle's (or, while the
//!   vehicle's is below the threshold, opposite its last cue: a washout's
//!   overshoot); and updates where a roll or pitch rotation is felt (the
//!   canal's output above the threshold) while the vehicle's is not;
//! - the largest tilt rate (roll, pitch) and the workspace use (the largest
//!   share of an axis's range).
//!
//! ```
//! use cueing::evaluate::{run, Figures, Settings};
//! use cueing::maneuver::Maneuver;
//! use cueing::{ClassicalWashout, WashoutParams};
//! let s = Settings::default();
//! let mut w = ClassicalWashout::new(WashoutParams::default(), s.rate_hz);
//! let trace = run(Maneuver::Brake, |v| w.step(v), &s);
//! let f = Figures::of(&trace, &WashoutParams::default().workspace, &s);
//! assert_eq!(f.false_force_cues, 0);
//! ```

use crate::maneuver::{Maneuver, ManeuverRun};
use crate::vehicle::{VehicleState, G};
use crate::vestibular::{rotation_deg, Canal, CanalParams, Otolith, OtolithParams, PlatformMotion};
use crate::washout::{Target, Workspace};
use nalgebra::Vector3;

/// How a run is made and judged.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// The cueing's update rate (Hz; 100).
    pub rate_hz: f64,
    /// The vehicle's packet rate (Hz; 60).
    pub packet_hz: f64,
    /// The occupant's head from the platform's centre, platform frame (m).
    pub head_m: Vector3<f64>,
    /// Specific-force thresholds x, y, z (m/s²; 0.17, 0.17, 0.28).
    pub force_threshold: [f64; 3],
    /// Rotation thresholds roll, pitch, yaw (deg/s; 3.0, 3.6, 2.6).
    pub rotation_threshold_deg_s: [f64; 3],
    /// Largest lag the delay is looked for at, either way (s; 2).
    pub max_lag_s: f64,
    /// The scale of the vehicle's motion the platform's is compared with
    /// (its specific force's departure from 1 g and its angular velocity;
    /// dimensionless, 1 = the vehicle's own).
    pub vehicle_scale: f64,
    /// The otolith model.
    pub otolith: OtolithParams,
    /// The canal model.
    pub canal: CanalParams,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            packet_hz: 60.0,
            head_m: Vector3::zeros(),
            force_threshold: [0.17, 0.17, 0.28],
            rotation_threshold_deg_s: [3.0, 3.6, 2.6],
            max_lag_s: 2.0,
            vehicle_scale: 1.0,
            otolith: OtolithParams::default(),
            canal: CanalParams::default(),
        }
    }
}

/// One run, per update: the vehicle's and the platform's specific force
/// (m/s²) and angular velocity (rad/s), raw and perceived, and the poses.
#[derive(Clone, Debug, Default)]
pub struct Trace {
    /// The update's time (s).
    pub t: Vec<f64>,
    /// The pose targets (mm, deg).
    pub poses: Vec<Target>,
    /// The vehicle's latest sample's specific force, scaled by
    /// [`Settings::vehicle_scale`].
    pub vehicle_f: Vec<Vector3<f64>>,
    /// The vehicle's angular velocity, scaled likewise.
    pub vehicle_w: Vec<Vector3<f64>>,
    /// The platform's specific force at the head.
    pub platform_f: Vec<Vector3<f64>>,
    /// The platform's angular velocity.
    pub platform_w: Vec<Vector3<f64>>,
    /// The vehicle's specific force through the otolith model.
    pub felt_vehicle_f: Vec<Vector3<f64>>,
    /// The vehicle's angular velocity through the canal model.
    pub felt_vehicle_w: Vec<Vector3<f64>>,
    /// The platform's specific force through the otolith model.
    pub felt_platform_f: Vec<Vector3<f64>>,
    /// The platform's angular velocity through the canal model.
    pub felt_platform_w: Vec<Vector3<f64>>,
}

/// The platform's motion at the head, one value per pose.
#[derive(Clone, Debug, Default)]
pub struct Felt {
    /// Specific force (m/s²).
    pub f: Vec<Vector3<f64>>,
    /// Angular velocity (rad/s).
    pub w: Vec<Vector3<f64>>,
    /// The specific force through the otolith model.
    pub felt_f: Vec<Vector3<f64>>,
    /// The angular velocity through the canal model.
    pub felt_w: Vec<Vector3<f64>>,
}

/// The platform's specific force and angular velocity at the head from its
/// poses every `dt`, raw and perceived: one per pose, the first two (before
/// a second difference exists) at rest.
pub fn feel(poses: &[Target], dt: f64, s: &Settings) -> Felt {
    let rest = Vector3::new(0.0, 0.0, G);
    let mut motion = PlatformMotion::new(dt);
    let mut f = vec![rest; poses.len()];
    let mut w = vec![Vector3::zeros(); poses.len()];
    for (i, pose) in poses.iter().enumerate() {
        let q = rotation_deg(pose[3], pose[4], pose[5]);
        let head = Vector3::new(pose[0], pose[1], pose[2]) / 1000.0 + q * s.head_m;
        let at_head = [
            1000.0 * head.x,
            1000.0 * head.y,
            1000.0 * head.z,
            pose[3],
            pose[4],
            pose[5],
        ];
        if let Some((fi, wi)) = motion.step(at_head) {
            f[i - 1] = fi;
            w[i - 1] = wi;
        }
    }
    if poses.len() >= 2 {
        let n = poses.len();
        f[n - 1] = f[n - 2];
        w[n - 1] = w[n - 2];
    }
    let (felt_f, felt_w) = perceive(&f, &w, dt, s);
    Felt {
        f,
        w,
        felt_f,
        felt_w,
    }
}

/// `f` and `w` through the otolith (settled at rest: 1 g up) and the canal.
pub fn perceive(
    f: &[Vector3<f64>],
    w: &[Vector3<f64>],
    dt: f64,
    s: &Settings,
) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    let mut otolith = Otolith::new(s.otolith, dt);
    otolith.settle(Vector3::new(0.0, 0.0, G));
    let mut canal = Canal::new(s.canal, dt);
    (
        f.iter().map(|v| otolith.step(*v)).collect(),
        w.iter().map(|v| canal.step(*v)).collect(),
    )
}

/// The samples [`run`] drives `maneuver` with: its packets at
/// `packet_hz` for its duration (a recorded drive of it, for a preview).
pub fn samples(maneuver: Maneuver, s: &Settings) -> Vec<VehicleState> {
    let mut car = ManeuverRun::new(maneuver);
    let n = (maneuver.duration_s() * s.packet_hz).ceil() as usize;
    (0..n).map(|_| car.step(1.0 / s.packet_hz)).collect()
}

/// Drive `maneuver` (its packets at `packet_hz`, for its duration) through
/// `cue` stepped at `rate_hz`; the platform follows the poses exactly.
pub fn run(
    maneuver: Maneuver,
    mut cue: impl FnMut(Option<&VehicleState>) -> Target,
    s: &Settings,
) -> Trace {
    let dt = 1.0 / s.rate_hz;
    let mut car = ManeuverRun::new(maneuver);
    let mut tr = Trace::default();
    let mut next = 0.0;
    let mut last = VehicleState::at_rest(0.0);
    for i in 0..(maneuver.duration_s() * s.rate_hz).round() as usize {
        let t = i as f64 * dt;
        let sample = if t + 1e-9 >= next {
            next += 1.0 / s.packet_hz;
            Some(car.step(1.0 / s.packet_hz))
        } else {
            None
        };
        if let Some(v) = sample {
            last = v;
        }
        tr.poses.push(cue(sample.as_ref()));
        tr.t.push(t);
        let rest = Vector3::new(0.0, 0.0, G);
        tr.vehicle_f
            .push(rest + (last.specific_force - rest) * s.vehicle_scale);
        tr.vehicle_w.push(last.angular_velocity * s.vehicle_scale);
    }
    let felt = feel(&tr.poses, dt, s);
    (tr.platform_f, tr.platform_w) = (felt.f, felt.w);
    (tr.felt_platform_f, tr.felt_platform_w) = (felt.felt_f, felt.felt_w);
    let (vf, vw) = perceive(&tr.vehicle_f, &tr.vehicle_w, dt, s);
    (tr.felt_vehicle_f, tr.felt_vehicle_w) = (vf, vw);
    tr
}

/// The figures of one run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Figures {
    /// Perceived specific force x and y: Pearson correlation.
    pub force_correlation: f64,
    /// Perceived specific force x and y: RMSE (m/s²).
    pub force_rmse: f64,
    /// Perceived specific force: the cross-correlation's peak lag (s,
    /// platform behind positive).
    pub force_delay_s: f64,
    /// Perceived angular velocity: correlation (NaN when neither moves).
    pub rate_correlation: f64,
    /// Perceived angular velocity: RMSE (rad/s).
    pub rate_rmse: f64,
    /// Updates with a specific-force cue opposite the vehicle's.
    pub false_force_cues: usize,
    /// Updates with a roll or pitch rotation felt that the vehicle has not.
    pub false_rotation_cues: usize,
    /// The largest roll or pitch rate (deg/s).
    pub tilt_rate_max_deg_s: f64,
    /// The largest share of an axis's range used (0–1).
    pub workspace_use: f64,
}

/// Pearson correlation and RMSE of paired samples.
pub fn compare(pairs: impl Iterator<Item = (f64, f64)> + Clone) -> (f64, f64) {
    let (mut n, mut sa, mut sb) = (0.0, 0.0, 0.0);
    for (a, b) in pairs.clone() {
        n += 1.0;
        sa += a;
        sb += b;
    }
    let (ma, mb) = (sa / n, sb / n);
    let (mut cab, mut caa, mut cbb, mut se) = (0.0, 0.0, 0.0, 0.0);
    for (a, b) in pairs {
        cab += (a - ma) * (b - mb);
        caa += (a - ma) * (a - ma);
        cbb += (b - mb) * (b - mb);
        se += (a - b) * (a - b);
    }
    (cab / (caa * cbb).sqrt(), (se / n).sqrt())
}

impl Figures {
    /// The figures of `tr` against the workspace `ws`.
    pub fn of(tr: &Trace, ws: &Workspace, s: &Settings) -> Figures {
        let dt = 1.0 / s.rate_hz;
        let n = tr.t.len();
        let axes = [0usize, 1];
        let pairs = || {
            axes.iter().flat_map(move |&a| {
                (0..n).map(move |i| (tr.felt_vehicle_f[i][a], tr.felt_platform_f[i][a]))
            })
        };
        let (force_correlation, force_rmse) = compare(pairs());
        let rates = || {
            (0..3).flat_map(move |a| {
                (0..n).map(move |i| (tr.felt_vehicle_w[i][a], tr.felt_platform_w[i][a]))
            })
        };
        let (rate_correlation, rate_rmse) = compare(rates());
        // The delay: the cross-correlation of the mean-removed signals,
        // summed over x and y, at its peak.
        let max_lag = (s.max_lag_s * s.rate_hz).round() as isize;
        let mean = |v: &[Vector3<f64>], a: usize| v.iter().map(|x| x[a]).sum::<f64>() / n as f64;
        let means: Vec<(f64, f64)> = axes
            .iter()
            .map(|&a| (mean(&tr.felt_vehicle_f, a), mean(&tr.felt_platform_f, a)))
            .collect();
        let mut best = (f64::NEG_INFINITY, 0isize);
        for lag in -max_lag..=max_lag {
            let mut c = 0.0;
            for (k, &a) in axes.iter().enumerate() {
                for i in 0..n as isize {
                    let j = i + lag;
                    if j < 0 || j >= n as isize {
                        continue;
                    }
                    c += (tr.felt_vehicle_f[i as usize][a] - means[k].0)
                        * (tr.felt_platform_f[j as usize][a] - means[k].1);
                }
            }
            if c > best.0 {
                best = (c, lag);
            }
        }
        // False cues.
        let mut false_force_cues = 0;
        let mut last_sign = [0.0f64; 2];
        let mut false_rotation_cues = 0;
        for i in 0..n {
            let mut false_here = false;
            for a in axes {
                let (v, p) = (tr.vehicle_f[i][a], tr.platform_f[i][a]);
                let th = s.force_threshold[a];
                if v.abs() >= th {
                    last_sign[a] = v.signum();
                }
                let sign = if v.abs() >= th {
                    v.signum()
                } else {
                    last_sign[a]
                };
                if p.abs() > th && p * sign < 0.0 {
                    false_here = true;
                }
            }
            false_force_cues += usize::from(false_here);
            let felt = |a: usize| {
                let th = s.rotation_threshold_deg_s[a].to_radians();
                tr.felt_platform_w[i][a].abs() > th && tr.felt_vehicle_w[i][a].abs() <= th
            };
            false_rotation_cues += usize::from(felt(0) || felt(1));
        }
        let mut tilt_rate_max_deg_s: f64 = 0.0;
        for w in tr.poses.windows(2) {
            for a in [3, 4] {
                tilt_rate_max_deg_s = tilt_rate_max_deg_s.max((w[1][a] - w[0][a]).abs() / dt);
            }
        }
        let (t, r) = (ws.translation_mm, ws.rotation_deg);
        let range = [t[0], t[1], t[2], r[0], r[1], r[2]];
        let workspace_use = tr
            .poses
            .iter()
            .flat_map(|p| (0..6).map(move |a| p[a].abs() / range[a]))
            .fold(0.0, f64::max);
        Figures {
            force_correlation,
            force_rmse,
            force_delay_s: best.1 as f64 * dt,
            rate_correlation,
            rate_rmse,
            false_force_cues,
            false_rotation_cues,
            tilt_rate_max_deg_s,
            workspace_use,
        }
    }
}

/// The lag (samples, `b` behind `a` positive) within ±`max_lag` at which
/// the cross-correlation of the mean-removed `a` and `b` peaks: the delay
/// of [`Figures::of`], one axis. 0 for empty signals.
pub fn peak_lag(a: &[f64], b: &[f64], max_lag: usize) -> isize {
    let n = a.len().min(b.len());
    if n == 0 {
        return 0;
    }
    let mean = |v: &[f64]| v[..n].iter().sum::<f64>() / n as f64;
    let (ma, mb) = (mean(a), mean(b));
    let max_lag = max_lag.min(n - 1) as isize;
    let mut best = (f64::NEG_INFINITY, 0isize);
    for lag in -max_lag..=max_lag {
        let (i0, i1) = ((-lag).max(0) as usize, (n as isize - lag.max(0)) as usize);
        let c: f64 = (i0..i1)
            .map(|i| (a[i] - ma) * (b[(i as isize + lag) as usize] - mb))
            .sum();
        if c > best.0 {
            best = (c, lag);
        }
    }
    best.1
}

/// The scale at which `b` renders `a`: the least-squares gain `k` of
/// `b − mean b ≈ k (a − mean a)` (1 = full scale, negative = the wrong
/// way; NaN when `a` does not move).
pub fn scale(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len()) as f64;
    let ma = a.iter().sum::<f64>() / n;
    let mb = b.iter().sum::<f64>() / n;
    let (mut cab, mut caa) = (0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        cab += (x - ma) * (y - mb);
        caa += (x - ma) * (x - ma);
    }
    if caa > 0.0 {
        cab / caa
    } else {
        f64::NAN
    }
}

/// Per sample, whether the platform's `p` is a false cue of the vehicle's
/// `v` (both departures from rest): above `threshold` and opposite `v`'s
/// sign — or, while `v` is below the threshold, opposite its last cue's (a
/// washout's overshoot). [`Figures::of`]'s rule, one axis.
pub fn false_cues(v: &[f64], p: &[f64], threshold: f64) -> Vec<bool> {
    let mut last_sign = 0.0f64;
    v.iter()
        .zip(p)
        .map(|(&v, &p)| {
            if v.abs() >= threshold {
                last_sign = v.signum();
            }
            p.abs() > threshold && p * last_sign < 0.0
        })
        .collect()
}

/// Whether a rotation is felt on the platform that the vehicle has not:
/// the platform's canal output `p` above `threshold` (rad/s) while the
/// vehicle's `v` is not — [`Figures::of`]'s false rotation cue, one axis
/// (what a tilt coordination faster than the threshold gives).
pub fn felt_alone(v: f64, p: f64, threshold: f64) -> bool {
    p.abs() > threshold && v.abs() <= threshold
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ClassicalWashout, WashoutParams};

    #[test]
    fn a_pure_tilt_is_felt_as_a_sustained_forward_force() {
        // Pitch nose down to 5° at 2.5°/s, then hold for 30 s.
        let dt = 0.01;
        let s = Settings::default();
        let poses: Vec<Target> = (0..3200)
            .map(|i| {
                let pitch = (i as f64 * dt * 2.5).min(5.0);
                [0.0, 0.0, 0.0, 0.0, pitch, 0.0]
            })
            .collect();
        let Felt { f, w, felt_f, .. } = feel(&poses, dt, &s);
        let raw = -G * 5f64.to_radians().sin();
        assert!((f[3000].x - raw).abs() < 1e-6, "{}", f[3000].x);
        assert!(w[3000].norm() < 1e-9);
        // The otolith keeps K = 0.4 of a sustained force: still there 10 s
        // and 30 s on.
        let k = OtolithParams::default().k;
        for i in [1200, 3100] {
            let felt = felt_f[i].x;
            assert!(felt < 0.9 * k * raw, "felt {felt} at {} s", i as f64 * dt);
            assert!(felt > 1.3 * k * raw, "felt {felt} at {} s", i as f64 * dt);
        }
        assert!(felt_f[3100].y.abs() < 1e-9);
    }

    #[test]
    fn the_classical_washout_gives_no_false_cue_on_the_brake() {
        let s = Settings::default();
        let p = WashoutParams::default();
        let mut w = ClassicalWashout::new(p, s.rate_hz);
        let tr = run(Maneuver::Brake, |v| w.step(v), &s);
        let f = Figures::of(&tr, &p.workspace, &s);
        assert_eq!(f.false_force_cues, 0, "{f:?}");
        assert!(f.force_correlation > 0.4, "the brake is felt: {f:?}");
        assert!(f.tilt_rate_max_deg_s <= 3.0 + 1e-9, "{f:?}");
    }

    #[test]
    fn a_platform_standing_still_is_a_false_cue_nowhere_and_correlates_with_nothing() {
        let s = Settings::default();
        let tr = run(Maneuver::Brake, |_| [0.0; 6], &s);
        let f = Figures::of(&tr, &Workspace::default(), &s);
        assert_eq!(f.false_force_cues, 0);
        assert_eq!(f.workspace_use, 0.0);
        assert!(f.force_correlation.is_nan(), "{f:?}");
        // The RMSE is the vehicle's own perceived force.
        assert!(f.force_rmse > 0.5, "{f:?}");
    }

    #[test]
    fn a_platform_pushing_the_wrong_way_is_counted_as_false_cues() {
        let s = Settings::default();
        let p = WashoutParams::default();
        let mut w = ClassicalWashout::new(p, s.rate_hz);
        // The washout's pose mirrored front to back: the brake pitches the
        // nose up.
        let tr = run(
            Maneuver::Brake,
            |v| {
                let mut pose = w.step(v);
                pose[0] = -pose[0];
                pose[4] = -pose[4];
                pose
            },
            &s,
        );
        let f = Figures::of(&tr, &p.workspace, &s);
        assert!(f.false_force_cues > 100, "{f:?}");
        assert!(f.force_correlation < 0.0, "{f:?}");
    }

    #[test]
    fn the_per_axis_measures_find_a_delay_a_scale_and_a_wrong_sign() {
        let v: Vec<f64> = (0..400).map(|i| (i as f64 * 0.05).sin()).collect();
        // Half the vehicle's, 7 samples late.
        let p: Vec<f64> = (0..400)
            .map(|i| 0.5 * ((i as f64 - 7.0) * 0.05).sin())
            .collect();
        assert_eq!(peak_lag(&v, &p, 50), 7);
        assert_eq!(peak_lag(&p, &v, 50), -7);
        let k = scale(&v, &v.iter().map(|x| 0.5 * x).collect::<Vec<_>>());
        assert!((k - 0.5).abs() < 1e-12, "{k}");
        assert!(scale(&[1.0; 10], &v[..10]).is_nan());
        let flipped: Vec<f64> = v.iter().map(|x| -x).collect();
        let wrong = false_cues(&v, &flipped, 0.17);
        assert!(wrong.iter().filter(|w| **w).count() > 300);
        assert!(false_cues(&v, &v, 0.17).iter().all(|w| !w));
        assert!(felt_alone(0.0, 0.1, 0.05) && !felt_alone(0.1, 0.1, 0.05));
    }
}

//! What the occupant would feel: the cueing section of a cued run's report.
//!
//! A cued run logs the vehicle's state it cued (the `veh_*` columns,
//! [`crate::log::vehicle`]). [`analyse`] sets the platform's motion beside
//! it, at the occupant's head and in the vehicle's frame (x forward, y left,
//! z up):
//!
//! 1. the rows of the cue: from the first with a vehicle sample to the row
//!    of its last (past it nothing is known of the vehicle: the platform's
//!    hold and return to neutral are the cue ending), over the rows where
//!    the platform tracks the script (the approach before and the stop
//!    after apart); the vehicle at rest where the cue renders rest (a game
//!    paused, in a menu or a replay: `veh_flags` other than 1; a source
//!    silent for longer than the washout holds, 1 s);
//! 2. the estimated pose low-passed forward and backward
//!    ([`super::smooth::LowPass`], the report's order at its acceleration
//!    cutoff, 10 Hz: a second derivative amplifies noise as f²; the log's
//!    first and last 1/cutoff s, where the filter's edges bend the second
//!    derivative, left out), then taken at the cueing's evaluation rate,
//!    100 Hz ([`RATE_HZ`]);
//! 3. its specific force `f = Rᵀ (a − g)` (second differences of the head's
//!    position, gravity through the attitude: a tilt reads as a horizontal
//!    force) and angular velocity, at the head position the cue renders
//!    (the platform's centre) — [`cueing::evaluate::feel`];
//! 4. the vehicle's and the platform's through the otolith and canal models
//!    ([`cueing::vestibular`]);
//! 5. per axis, raw and perceived ([`AxisFigures`]): RMSE, Pearson
//!    correlation, delay (the cross-correlation's peak), scale (the
//!    regression gain) and false cues (the platform's cue above the
//!    perception threshold and opposite the vehicle's) — the measures of
//!    [`cueing::evaluate`]; and for the whole cue: a roll or pitch rotation
//!    felt that the vehicle has not (tilt coordination felt as rotation),
//!    the workspace used against the cue's and the time above the tilt-rate
//!    limit ([`CueingMetrics`]).
//!
//! ```
//! use engine::report::cueing::{analyse, CHANNELS};
//! use engine::log::VehicleColumns;
//! // Ten seconds of a platform at home and a vehicle at rest: nothing is
//! // felt on either, and nothing false.
//! let n = 10_000;
//! let t: Vec<f64> = (0..n).map(|i| i as f64 * 1e-3).collect();
//! let pose: [Vec<f64>; 6] = std::array::from_fn(|_| vec![0.0; n]);
//! let vehicle = VehicleColumns {
//!     t: t.clone(),
//!     f: [vec![0.0; n], vec![0.0; n], vec![cueing::G; n]],
//!     w: std::array::from_fn(|_| vec![0.0; n]),
//!     q: std::array::from_fn(|_| vec![f64::NAN; n]),
//!     flags: vec![1; n],
//! };
//! let c = analyse(&t, &pose, &vec![true; n], &vehicle, 2, 10.0)?
//!     .expect("a cue");
//! for (k, name) in CHANNELS.iter().enumerate() {
//!     assert_eq!(c.metrics.perceived[k].false_cues, 0, "{name}");
//! }
//! # Ok::<(), engine::report::ReportError>(())
//! ```

use super::error::ReportError;
use super::smooth::LowPass;
use crate::log::read::RunLog;
use crate::log::{VehicleColumns, VEHICLE_COLUMNS};
use ::cueing::evaluate::{self, Settings};
use ::cueing::{Target, WashoutParams, Workspace, G};
use nalgebra::Vector3;

/// The rate the cue is evaluated at (Hz): the cueing's own measures' rate
/// ([`Settings::rate_hz`]).
pub const RATE_HZ: f64 = 100.0;

/// How far above the tilt-rate limit a rate counts as an excursion (a
/// share of the limit: 2 %). A tilt riding at the limit reads within
/// ±0.3 % of it from the estimate differentiated (a cued brake on the
/// simulator); the 10 Hz tracking's overshoot at a tilt's turn reads 5 %.
pub const TILT_RATE_MARGIN: f64 = 0.02;

/// The six channels compared: specific force x, y, z and angular velocity
/// x, y, z (roll, pitch, yaw rates), vehicle frame.
pub const CHANNELS: [&str; 6] = ["f_x", "f_y", "f_z", "ω_x", "ω_y", "ω_z"];

/// The channels' units.
pub const UNITS: [&str; 6] = ["m/s²", "m/s²", "m/s²", "rad/s", "rad/s", "rad/s"];

/// One channel, vehicle against platform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisFigures {
    /// Root-mean-square difference (the channel's unit).
    pub rmse: f64,
    /// Pearson correlation (NaN when either does not move: varies by less
    /// than a hundredth of the threshold).
    pub correlation: f64,
    /// The cross-correlation's peak lag (s, the platform behind positive;
    /// NaN with the correlation).
    pub delay_s: f64,
    /// The platform's regression gain on the vehicle (1 = full scale; NaN
    /// with the correlation).
    pub scale: f64,
    /// Updates (at [`RATE_HZ`]) where the platform's cue is above the
    /// threshold and opposite the vehicle's.
    pub false_cues: usize,
    /// Their share of the cue's time (0–1).
    pub false_share: f64,
}

/// The cueing section's numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct CueingMetrics {
    /// The rows of the cue: first and last time (s).
    pub t0: f64,
    pub t1: f64,
    /// The evaluation rate (Hz; [`RATE_HZ`]).
    pub rate_hz: f64,
    /// The low-pass on the estimate before differentiating it: order and
    /// cutoff (Hz).
    pub filter_order: usize,
    pub filter_cutoff_hz: f64,
    /// Per channel ([`CHANNELS`]): through the otolith and canal models.
    pub perceived: [AxisFigures; 6],
    /// Per channel: raw.
    pub raw: [AxisFigures; 6],
    /// The perception thresholds per channel (m/s², rad/s).
    pub thresholds: [f64; 6],
    /// Updates where a roll or pitch rotation is felt on the platform that
    /// the vehicle has not, and their share of the time.
    pub rotation_felt_alone: usize,
    pub rotation_felt_alone_share: f64,
    /// Peak |x|, |y|, |z| (mm) and |roll|, |pitch|, |yaw| (deg) of the
    /// estimate over the cue.
    pub peak: [f64; 6],
    /// The cue's workspace the peaks are measured against.
    pub workspace: Workspace,
    /// The largest roll or pitch rate (deg/s).
    pub tilt_rate_max_deg_s: f64,
    /// The tilt-rate limit (deg/s; 3).
    pub tilt_rate_limit_deg_s: f64,
    /// Time with the roll or pitch rate above the limit by more than
    /// [`TILT_RATE_MARGIN`] (s).
    pub tilt_rate_over_s: f64,
}

impl CueingMetrics {
    /// The share of the workspace used per axis (0–1 inside it).
    pub fn workspace_use(&self) -> [f64; 6] {
        let (t, r) = (self.workspace.translation_mm, self.workspace.rotation_deg);
        let range = [t[0], t[1], t[2], r[0], r[1], r[2]];
        std::array::from_fn(|k| self.peak[k] / range[k])
    }
}

/// The traces of the section's plots, at [`RATE_HZ`]: per channel
/// ([`CHANNELS`]) the vehicle's and the platform's, raw and perceived.
#[derive(Clone, Debug, Default)]
pub struct CueTraces {
    /// Time (s, the log's).
    pub t: Vec<f64>,
    pub vehicle: [Vec<f64>; 6],
    pub platform: [Vec<f64>; 6],
    pub felt_vehicle: [Vec<f64>; 6],
    pub felt_platform: [Vec<f64>; 6],
}

/// What [`analyse`] found.
#[derive(Clone, Debug)]
pub struct Cueing {
    pub metrics: CueingMetrics,
    pub traces: CueTraces,
}

/// The `veh_*` columns of a log read with a column table that holds them
/// ([`RunLog::column`]); `None` when it does not.
pub fn vehicle_of(log: &RunLog) -> Option<VehicleColumns> {
    let col = |k: usize| log.column(VEHICLE_COLUMNS[k]);
    let mut v = VehicleColumns {
        t: col(0)?,
        ..VehicleColumns::default()
    };
    for k in 0..3 {
        v.f[k] = col(1 + k)?;
        v.w[k] = col(4 + k)?;
    }
    for k in 0..4 {
        v.q[k] = col(7 + k)?;
    }
    v.flags = col(11)?
        .iter()
        .map(|f| if f.is_finite() { *f as u32 } else { 0 })
        .collect();
    Some(v)
}

/// The standard deviation of `x`.
fn std_dev(x: &[f64]) -> f64 {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    (x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n).sqrt()
}

/// Vector `i` of three columns.
fn at(c: &[Vec<f64>; 3], i: usize) -> Vector3<f64> {
    Vector3::new(c[0][i], c[1][i], c[2][i])
}

/// The cue of a log: its time `t`, the estimated pose (mm, deg, relative to
/// home, unfiltered, finite), which rows the platform tracks the script in
/// and the vehicle's columns; the estimate low-passed at `cutoff_hz`
/// (Butterworth of `order`, zero phase; at most 40 Hz) before it is
/// differentiated. `None` when no tracked row has a vehicle sample, or the
/// log is shorter than the filter's padding.
pub fn analyse(
    t: &[f64],
    pose: &[Vec<f64>; 6],
    tracked: &[bool],
    vehicle: &VehicleColumns,
    order: usize,
    cutoff_hz: f64,
) -> Result<Option<Cueing>, ReportError> {
    let n = t.len().min(vehicle.t.len()).min(tracked.len());
    if n < 3 {
        return Ok(None);
    }
    let dt = (t[n - 1] - t[0]) / (n - 1) as f64;
    let step = ((1.0 / (RATE_HZ * dt)).round() as usize).max(1);
    let dt_c = step as f64 * dt;
    let cutoff = cutoff_hz.min(0.4 * RATE_HZ.min(1.0 / dt));
    let filter = LowPass::new(order, cutoff, 1.0 / dt)?;
    if n < filter.min_len() {
        return Ok(None);
    }
    // The whole log filtered, its ends (where the zero-phase filter's
    // extension bends the second derivative) left out.
    let edge = ((1.0 / cutoff / dt).ceil() as usize).min(n / 2);
    let Some(i0) = (edge..n - edge).find(|&i| tracked[i] && vehicle.f[0][i].is_finite()) else {
        return Ok(None);
    };
    let Some(i1) = (i0..n - edge).rev().find(|&i| tracked[i]).map(|i| i + 1) else {
        return Ok(None);
    };
    // Up to the vehicle's last sample: past it nothing is known of the
    // vehicle, and the platform's hold and return to neutral are the cue
    // ending, not a rendering of it.
    let last_sample = (i0 + 1..i1)
        .rev()
        .find(|&i| vehicle.t[i].is_finite() && vehicle.t[i] != vehicle.t[i - 1])
        .unwrap_or(i0);
    let i1 = i1.min(last_sample + 1);
    if (i1 - i0) / step < 8 {
        return Ok(None);
    }
    let mut smooth: [Vec<f64>; 6] = Default::default();
    for k in 0..6 {
        let mut x =
            filter.apply_named(&pose[k][..n], &format!("cue_{}", super::metrics::AXES[k]))?;
        x.truncate(i1);
        x.drain(..i0);
        smooth[k] = x;
    }
    let rows: Vec<usize> = (0..i1 - i0).step_by(step).collect();
    let poses: Vec<Target> = rows
        .iter()
        .map(|&r| std::array::from_fn(|k| smooth[k][r]))
        .collect();

    // The vehicle's samples on the same rows, the last one held where a row
    // has none. What the cue renders as rest is rest: a game paused, in a
    // menu or a replay, and a source silent for longer than the washout
    // holds its last sample.
    let rest = Vector3::new(0.0, 0.0, G);
    let hold_s = WashoutParams::default().return_after_s;
    let (mut vf, mut vw) = (
        Vec::with_capacity(rows.len()),
        Vec::with_capacity(rows.len()),
    );
    let (mut last_f, mut last_w) = (rest, Vector3::zeros());
    let (mut last_t, mut since) = (f64::NAN, t[i0]);
    for &r in &rows {
        let i = i0 + r;
        let (f, w) = (at(&vehicle.f, i), at(&vehicle.w, i));
        if f.iter().all(|x| x.is_finite()) {
            last_f = f;
        }
        if w.iter().all(|x| x.is_finite()) {
            last_w = w;
        }
        if vehicle.t[i] != last_t {
            (last_t, since) = (vehicle.t[i], t[i]);
        }
        let drives = vehicle.flags[i] == 1;
        if drives && t[i] - since <= hold_s {
            vf.push(last_f);
            vw.push(last_w);
        } else {
            vf.push(rest);
            vw.push(Vector3::zeros());
        }
    }

    let s = Settings {
        rate_hz: 1.0 / dt_c,
        ..Settings::default()
    };
    let felt = evaluate::feel(&poses, dt_c, &s);
    let (felt_vf, felt_vw) = evaluate::perceive(&vf, &vw, dt_c, &s);
    // What the otolith reads at rest (1 g up, through its static gain): the
    // perceived specific force's zero.
    let felt_rest = evaluate::perceive(&[rest], &[Vector3::zeros()], dt_c, &s).0[0];

    let column = |v: &[Vector3<f64>], a: usize| v.iter().map(|x| x[a]).collect::<Vec<f64>>();
    let split = |f: &[Vector3<f64>], w: &[Vector3<f64>]| -> [Vec<f64>; 6] {
        std::array::from_fn(|k| {
            if k < 3 {
                column(f, k)
            } else {
                column(w, k - 3)
            }
        })
    };
    let traces = CueTraces {
        t: rows.iter().map(|&r| t[i0 + r]).collect(),
        vehicle: split(&vf, &vw),
        platform: split(&felt.f, &felt.w),
        felt_vehicle: split(&felt_vf, &felt_vw),
        felt_platform: split(&felt.felt_f, &felt.felt_w),
    };
    let thresholds: [f64; 6] = std::array::from_fn(|k| {
        if k < 3 {
            s.force_threshold[k]
        } else {
            s.rotation_threshold_deg_s[k - 3].to_radians()
        }
    });
    let max_lag = (s.max_lag_s * s.rate_hz).round() as usize;
    let m = rows.len();
    let figures = |v: &[Vec<f64>; 6], p: &[Vec<f64>; 6], zero: Vector3<f64>| -> [AxisFigures; 6] {
        std::array::from_fn(|k| {
            let (mut correlation, rmse) =
                evaluate::compare(v[k].iter().copied().zip(p[k].iter().copied()));
            // A signal that varies by less than a hundredth of its threshold
            // (a float's rounding, a packet's f32) does not move: nothing to
            // correlate, delay or scale.
            let still = |x: &[f64]| std_dev(x) < 0.01 * thresholds[k];
            if still(&v[k]) || still(&p[k]) {
                correlation = f64::NAN;
            }
            // False cues compare departures from rest (the z axis's 1 g).
            let z = if k < 3 { zero[k] } else { 0.0 };
            let dv: Vec<f64> = v[k].iter().map(|x| x - z).collect();
            let dp: Vec<f64> = p[k].iter().map(|x| x - z).collect();
            let false_cues = evaluate::false_cues(&dv, &dp, thresholds[k])
                .iter()
                .filter(|w| **w)
                .count();
            AxisFigures {
                rmse,
                correlation,
                // No delay between signals of which one does not move.
                delay_s: if correlation.is_finite() {
                    evaluate::peak_lag(&v[k], &p[k], max_lag) as f64 * dt_c
                } else {
                    f64::NAN
                },
                scale: if correlation.is_finite() {
                    evaluate::scale(&v[k], &p[k])
                } else {
                    f64::NAN
                },
                false_cues,
                false_share: false_cues as f64 / m as f64,
            }
        })
    };
    let perceived = figures(&traces.felt_vehicle, &traces.felt_platform, felt_rest);
    let raw = figures(&traces.vehicle, &traces.platform, rest);
    let rotation_felt_alone = (0..m)
        .filter(|&i| {
            (3..5).any(|k| {
                evaluate::felt_alone(
                    traces.felt_vehicle[k][i],
                    traces.felt_platform[k][i],
                    thresholds[k],
                )
            })
        })
        .count();

    // The tilt rate: roll and pitch of the smoothed pose, differenced.
    let limit = WashoutParams::default().tilt_rate_deg_s;
    let rates: Vec<f64> = poses
        .windows(2)
        .map(|w| {
            (3..5)
                .map(|k| (w[1][k] - w[0][k]).abs() / dt_c)
                .fold(0.0, f64::max)
        })
        .collect();
    let peak: [f64; 6] = std::array::from_fn(|k| {
        pose[k][i0..i1]
            .iter()
            .filter(|v| v.is_finite())
            .fold(0.0f64, |a, v| a.max(v.abs()))
    });
    let metrics = CueingMetrics {
        t0: t[i0],
        t1: t[i1 - 1],
        rate_hz: 1.0 / dt_c,
        filter_order: filter.order,
        filter_cutoff_hz: filter.cutoff_hz,
        perceived,
        raw,
        thresholds,
        rotation_felt_alone,
        rotation_felt_alone_share: rotation_felt_alone as f64 / m as f64,
        peak,
        workspace: Workspace::default(),
        tilt_rate_max_deg_s: rates.iter().copied().fold(0.0, f64::max),
        tilt_rate_limit_deg_s: limit,
        tilt_rate_over_s: rates
            .iter()
            .filter(|r| **r > limit * (1.0 + TILT_RATE_MARGIN))
            .count() as f64
            * dt_c,
    };
    Ok(Some(Cueing { metrics, traces }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ::cueing::vestibular::rotation_deg;
    use std::f64::consts::PI;

    /// The platform's motion: x, y (mm), roll and pitch (deg) as sines
    /// of these amplitudes and frequencies (Hz).
    const MOTION: [(f64, f64); 4] = [(15.0, 0.5), (15.0, 1.0), (8.0, 0.12), (6.0, 0.1)];

    /// Value and first two derivatives of sine `k` of [`MOTION`] at `t`.
    fn sine(k: usize, t: f64) -> [f64; 3] {
        let (a, f) = MOTION[k];
        let w = 2.0 * PI * f;
        [
            a * (w * t).sin(),
            a * w * (w * t).cos(),
            -a * w * w * (w * t).sin(),
        ]
    }

    /// A platform moving as [`MOTION`], and a vehicle whose specific force
    /// and angular velocity are exactly the platform's, `flip_y` negating
    /// its y force.
    fn exact(flip_y: bool) -> (Vec<f64>, [Vec<f64>; 6], VehicleColumns) {
        let (n, dt) = (20_000, 1e-3);
        let t: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
        let mut pose: [Vec<f64>; 6] = std::array::from_fn(|_| vec![0.0; n]);
        let mut v = VehicleColumns {
            t: t.clone(),
            f: std::array::from_fn(|_| vec![0.0; n]),
            w: std::array::from_fn(|_| vec![0.0; n]),
            q: std::array::from_fn(|_| vec![f64::NAN; n]),
            flags: vec![1; n],
        };
        for (i, &ti) in t.iter().enumerate() {
            let [x, y, roll, pitch] = std::array::from_fn(|k| sine(k, ti));
            pose[0][i] = x[0];
            pose[1][i] = y[0];
            pose[3][i] = roll[0];
            pose[4][i] = pitch[0];
            // f = Rᵀ (a − g), a the second derivative of the position.
            let a = Vector3::new(x[2], y[2], 0.0) / 1000.0;
            let q = rotation_deg(roll[0], pitch[0], 0.0);
            let f = q.inverse_transform_vector(&(a + Vector3::new(0.0, 0.0, G)));
            v.f[0][i] = f.x;
            v.f[1][i] = if flip_y { -f.y } else { f.y };
            v.f[2][i] = f.z;
            // Body rates of R = Ry·Rx (no yaw): (φ', θ' cos φ, −θ' sin φ).
            let (phi, dphi, dtheta) = (
                roll[0].to_radians(),
                roll[1].to_radians(),
                pitch[1].to_radians(),
            );
            v.w[0][i] = dphi;
            v.w[1][i] = dtheta * phi.cos();
            v.w[2][i] = -dtheta * phi.sin();
        }
        (t, pose, v)
    }

    #[test]
    fn a_platform_that_reproduces_the_vehicle_correlates_without_delay_or_false_cue() {
        let (t, pose, v) = exact(false);
        let c = analyse(&t, &pose, &vec![true; t.len()], &v, 2, 10.0)
            .unwrap()
            .expect("a cue");
        let m = &c.metrics;
        for (k, name) in CHANNELS.iter().enumerate() {
            if k != 2 {
                for (what, a) in [("perceived", &m.perceived[k]), ("raw", &m.raw[k])] {
                    assert!(a.correlation > 0.99, "{what} {name}: {a:?}");
                    assert!(a.delay_s.abs() < 0.011, "{what} {name}: {a:?}");
                    assert!((a.scale - 1.0).abs() < 0.05, "{what} {name}: {a:?}");
                }
            }
            assert_eq!(m.perceived[k].false_cues, 0, "{name}: {:?}", m.perceived[k]);
            assert_eq!(m.raw[k].false_cues, 0, "{name}: {:?}", m.raw[k]);
        }
        // Identical rotations: only where both cross a threshold can one be
        // felt and the other not, for an update or two.
        assert!(m.rotation_felt_alone_share < 0.005, "{m:?}");
        // The tilt rate from the smoothed pose against its exact value.
        let rate = |ti: f64| sine(2, ti)[1].abs().max(sine(3, ti)[1].abs());
        let cue = || t.iter().filter(|ti| (m.t0..=m.t1).contains(*ti));
        let over = cue().filter(|ti| rate(**ti) > 3.06).count() as f64 * 1e-3;
        assert!((m.tilt_rate_over_s - over).abs() < 0.1, "{over} s: {m:?}");
        let max = cue().map(|ti| rate(*ti)).fold(0.0, f64::max);
        assert!(
            (m.tilt_rate_max_deg_s - max).abs() < 0.02,
            "{max}°/s: {m:?}"
        );
        let used = m.workspace_use();
        assert!((used[0] - 0.75).abs() < 1e-3, "{used:?}");
        assert!((used[3] - 8.0 / 12.0).abs() < 1e-3, "{used:?}");
    }

    #[test]
    fn a_platform_pushing_the_wrong_way_on_one_axis_gives_false_cues_on_it() {
        let (t, pose, v) = exact(true);
        let c = analyse(&t, &pose, &vec![true; t.len()], &v, 2, 10.0)
            .unwrap()
            .expect("a cue");
        let m = &c.metrics;
        for a in [&m.perceived[1], &m.raw[1]] {
            assert!(a.correlation < -0.99, "{a:?}");
            assert!(a.false_share > 0.5, "{a:?}");
            assert!(a.scale < 0.0, "{a:?}");
        }
        assert_eq!(m.perceived[0].false_cues, 0, "{:?}", m.perceived[0]);
        assert_eq!(m.raw[0].false_cues, 0, "{:?}", m.raw[0]);
    }

    #[test]
    fn rows_before_the_first_vehicle_sample_and_untracked_rows_are_left_out() {
        let (t, pose, mut v) = exact(false);
        for k in 0..3 {
            v.f[k][..3000].fill(f64::NAN);
        }
        let mut tracked = vec![true; t.len()];
        tracked[18_000..].fill(false);
        let c = analyse(&t, &pose, &tracked, &v, 2, 10.0)
            .unwrap()
            .expect("a cue");
        assert_eq!((c.metrics.t0, c.metrics.t1), (3.0, 17.999));
        assert_eq!(c.traces.t.len(), 1500);
        // No vehicle sample on a tracked row: no cue.
        for k in 0..3 {
            v.f[k][..18_000].fill(f64::NAN);
        }
        assert!(analyse(&t, &pose, &tracked, &v, 2, 10.0).unwrap().is_none());
    }

    /// The cue ends at the vehicle's last sample: the platform's hold and
    /// return to neutral after it are left out.
    #[test]
    fn the_cue_ends_at_the_vehicles_last_sample() {
        let (t, mut pose, mut v) = exact(false);
        // The drive's samples end at 15 s; the platform then fades home.
        let frozen = v.t[15_000];
        v.t[15_000..].fill(frozen);
        for k in 0..6 {
            let from = pose[k][15_000];
            for i in 15_000..t.len() {
                pose[k][i] = from * (1.0 - (i - 15_000) as f64 / 5000.0);
            }
        }
        let c = analyse(&t, &pose, &vec![true; t.len()], &v, 2, 10.0)
            .unwrap()
            .expect("a cue");
        assert!((c.metrics.t1 - 15.0).abs() < 1e-9, "{:?}", c.metrics);
        let fx = &c.metrics.perceived[0];
        assert!(fx.correlation > 0.99 && fx.delay_s.abs() < 0.011, "{fx:?}");
    }

    #[test]
    fn a_paused_game_and_a_silent_source_read_as_the_rest_the_cue_renders() {
        let (t, pose, mut v) = exact(false);
        // Paused from 5 s to 8 s; silent from 12 s to 15 s (its time
        // frozen), then driving again.
        v.flags[5000..8000].fill(3);
        let frozen = v.t[12_000];
        v.t[12_000..15_000].fill(frozen);
        for k in 0..3 {
            let held = v.f[k][12_000];
            v.f[k][12_000..15_000].fill(held);
        }
        let c = analyse(&t, &pose, &vec![true; t.len()], &v, 2, 10.0)
            .unwrap()
            .expect("a cue");
        let tr = &c.traces;
        let at = |ts: f64| tr.t.iter().position(|x| *x >= ts).unwrap();
        let fx = |i: usize| tr.vehicle[0][i];
        assert_eq!(fx(at(6.0)), 0.0, "paused");
        assert!(
            fx(at(4.9)).abs() > 0.1 && fx(at(8.1)).abs() > 0.1,
            "driving"
        );
        // Held for a second, then rest.
        assert_eq!(fx(at(12.9)), v.f[0][12_000]);
        assert_eq!((fx(at(13.1)), tr.vehicle[2][at(13.1)]), (0.0, G));
    }
}

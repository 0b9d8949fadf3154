//! What a report computes from a log before anything is drawn: the
//! [`Analysis`] (steps 1 to 6 of [`super::generate`]), with the options
//! ([`ReportOptions`]) and the numbers ([`ReportMetrics`]) it yields.

use super::cueing::{CueTraces, CueingMetrics};
use super::currents::{self, CurrentComparison};
use super::derive::{self, PoseRates};
use super::error::ReportError;
use super::estimate::{estimate, Estimator};
use super::frequency::{self, AxisResponse};
use super::metrics::{self, CurrentStats, Lag, PoseErrors, Segment, Stats, Timing};
use super::plot::{colors, Band, Panel, Series};
use super::smooth::LowPass;
use crate::log::read::{LogError, RunLog};
use crate::log::TickFlags;
use crate::robot::{Leg, RobotModel, NJ};
use crate::verdict::{SegmentTally, Verdict, ENGINE_MOTION};
use nalgebra::Vector3;
use std::path::PathBuf;

/// Standard gravity (m/s²), for the IMU comparison.
const G: f64 = 9.80665;

/// What the report does; every field has a default.
#[derive(Clone, Debug)]
pub struct ReportOptions {
    /// Output folder; default: `<log stem>-report` next to the log.
    pub out_dir: Option<PathBuf>,
    /// Leg of the joint figure (robot naming), default FR.
    pub leg: Leg,
    /// Pose estimate to analyse, default the logged one.
    pub estimator: Estimator,
    /// Butterworth order, default 2.
    pub order: usize,
    /// Low-pass cutoff (Hz), default 50.
    pub cutoff_hz: f64,
    /// Tracking lag searched within ± this (s), default 0.25.
    pub lag_window_s: f64,
    /// Histogram bins, default 40.
    pub bins: usize,
    /// Low-pass cutoff (Hz) before the second derivatives (the acceleration
    /// panels and peaks), default 10: a second derivative amplifies noise by
    /// f², so the 50 Hz of the velocities leaves mostly noise in it.
    pub accel_cutoff_hz: f64,
}

impl Default for ReportOptions {
    fn default() -> Self {
        ReportOptions {
            out_dir: None,
            leg: Leg::FR,
            estimator: Estimator::default(),
            order: 2,
            cutoff_hz: 50.0,
            lag_window_s: 0.25,
            bins: 40,
            accel_cutoff_hz: 10.0,
        }
    }
}

/// All the numbers of a report.
#[derive(Clone, Debug)]
pub struct ReportMetrics {
    /// Target vs estimate over the whole run.
    pub whole: PoseErrors,
    /// Target vs estimate per labelled segment.
    pub segments: Vec<Segment>,
    /// Each axis over its own segment (the paper's B1 row), with the segment names.
    pub own_segment: Option<([f64; 6], [String; 6])>,
    /// Estimate vs true pose, and target vs true pose (simulator logs).
    pub estimate_vs_true: Option<PoseErrors>,
    pub target_vs_true: Option<PoseErrors>,
    /// Joint RMSE `q − q_ref` per joint (deg).
    pub joint_rmse_deg: [f64; NJ],
    pub currents: CurrentStats,
    /// The feed-forward currents' statistics, in logs that have them.
    pub feedforward: Option<CurrentStats>,
    /// The currents the model predicts beside the measured ones, per joint.
    pub predicted_currents: CurrentComparison,
    pub lag: Lag,
    pub timing: Timing,
    /// Rigid-fit residual (mm).
    pub residual_mm: Stats,
    /// Peak speed (m/s) and acceleration (m/s²) of the filtered estimate,
    /// over the rows where the platform tracks the script.
    pub peak_speed: f64,
    pub peak_acceleration: f64,
    /// Peak speed and acceleration while the engine moved on its own (the
    /// approach to the start, stops, parking), when it did.
    pub engine_peaks: Option<(f64, f64)>,
    /// Peak angular speed (rad/s) and acceleration (rad/s²), tracked rows.
    pub peak_angular_speed: f64,
    pub peak_angular_acceleration: f64,
    /// Good / degraded / failed per labelled segment.
    pub verdict: Verdict,
    /// Frequency responses of the segments with broadband excitation.
    pub frequency: Vec<AxisResponse>,
    /// IMU measured vs predicted: RMS difference of specific force (m/s²)
    /// and gyro (rad/s) per axis.
    pub imu_rms_difference: Option<([f64; 3], [f64; 3])>,
    /// What the occupant would feel, vehicle against platform: in the log
    /// of a cued run (its `veh_*` columns).
    pub cueing: Option<CueingMetrics>,
}

/// What a report produced.
#[derive(Clone, Debug)]
pub struct ReportSummary {
    pub out_dir: PathBuf,
    pub markdown: PathBuf,
    pub html: PathBuf,
    /// Every PNG and SVG written.
    pub images: Vec<PathBuf>,
    pub rows: usize,
    pub duration_s: f64,
    pub sample_rate_hz: f64,
    pub estimator: Estimator,
    pub metrics: ReportMetrics,
    /// [`RunLog::cut_note`] of the log: it was cut short mid-row.
    pub cut_note: Option<String>,
    /// The log's markers: `(t_s, text)`.
    pub markers: Vec<(f64, String)>,
}

/// Specific force (m/s²) and gyro (rad/s) traces, `[x, y, z]`, platform frame.
pub type ImuTraces = ([Vec<f64>; 3], [Vec<f64>; 3]);

/// Everything computed from a log, before drawing.
pub(crate) struct Analysis<'a> {
    pub log: &'a RunLog,
    pub opts: &'a ReportOptions,
    pub model: &'a RobotModel,
    pub dt: f64,
    pub filter: LowPass,
    pub estimate: [Vec<f64>; 6],
    pub motion: PoseRates,
    /// IMU predicted from the estimate: specific force, gyro.
    pub imu_predicted: Option<ImuTraces>,
    pub metrics: ReportMetrics,
    /// x and y (or roll and pitch) move together: the path figure is drawn.
    pub circle: bool,
    /// Accelerations for the panels, low-passed at `accel_cutoff_hz`:
    /// linear (m/s²) and angular in the platform frame (rad/s²).
    pub acceleration: [Vec<f64>; 3],
    pub alpha_body: [Vec<f64>; 3],
    /// Rows where the platform tracks the script (no engine motion flag).
    pub tracked: Vec<bool>,
    /// Shaded spans of the time axes: labelled segments, the engine's own motion.
    pub bands: Vec<Band>,
    /// The estimator used (the logged estimate falls back to the fit when empty).
    pub estimator: Estimator,
    /// Predicted current per joint and row (A), NaN where left out.
    pub predicted_current: [Vec<f64>; NJ],
    /// The cueing section's traces, in the report of a cued run.
    pub cueing: Option<CueTraces>,
}

fn unwrap_deg(x: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(x.len());
    let mut off = 0.0;
    for (i, &v) in x.iter().enumerate() {
        if i > 0 {
            let d = v + off - out[i - 1];
            if d > 180.0 {
                off -= 360.0;
            } else if d < -180.0 {
                off += 360.0;
            }
        }
        out.push(v + off);
    }
    out
}

pub(crate) fn analyse<'a>(
    log: &'a RunLog,
    opts: &'a ReportOptions,
    model: &'a RobotModel,
) -> Result<Analysis<'a>, ReportError> {
    let dt = log.sample_period()?;
    let filter = LowPass::new(opts.order, opts.cutoff_hz, 1.0 / dt)?;
    if log.len() < filter.min_len() {
        return Err(ReportError::Log(LogError::TooShort {
            source_name: log.source.clone(),
            rows: log.len(),
            seconds: log.duration(),
            need: filter.min_len(),
            why: format!(
                "the zero-phase {}th-order filter pads {} samples at each end",
                opts.order,
                filter.padding()
            ),
            hint: if opts.order > 1 {
                " (or lower --order)".to_string()
            } else {
                String::new()
            },
        }));
    }
    // The predicted currents (an inverse dynamics per row) on a second
    // thread, beside the estimate, the filters and the spectra.
    std::thread::scope(|sc| {
        let currents = sc.spawn(|| currents::compare(log, model, dt));
        let joined = move || {
            currents
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
        };
        analyse_rows(log, opts, model, dt, filter, joined)
    })
}

/// [`analyse`] of a log long enough for its filter; `currents` gives the
/// predicted currents.
fn analyse_rows<'a>(
    log: &'a RunLog,
    opts: &'a ReportOptions,
    model: &'a RobotModel,
    dt: f64,
    filter: LowPass,
    currents: impl FnOnce() -> (CurrentComparison, [Vec<f64>; NJ]),
) -> Result<Analysis<'a>, ReportError> {
    let super::estimate::PoseEstimate {
        pose: est,
        residual_mm: residual,
        estimator,
    } = estimate(log, model, opts.estimator)?;
    let mut filtered: [Vec<f64>; 6] = Default::default();
    for k in 0..6 {
        let x = if k >= 3 {
            unwrap_deg(&est[k])
        } else {
            est[k].clone()
        };
        filtered[k] = filter.apply_named(&x, &format!("est_{}", metrics::AXES[k]))?;
    }
    let motion = derive::motion(&filtered, dt);

    let n = log.len();
    let whole = metrics::pose_errors(&log.target, &est, 0..n);
    let segments = metrics::segments(&log.label, &log.label_names, &log.t, &log.target, &est);
    let own_segment = metrics::own_segment_errors(&segments, &log.target);
    let (estimate_vs_true, target_vs_true) = match &log.true_pose {
        Some(tp) => (
            Some(metrics::pose_errors(tp, &est, 0..n)),
            Some(metrics::pose_errors(&log.target, tp, 0..n)),
        ),
        None => (None, None),
    };
    let tracked: Vec<bool> = log
        .flags
        .iter()
        .map(|f| !f.intersects(ENGINE_MOTION))
        .collect();
    // Second derivatives from a lower cutoff: the acceleration's noise grows as f².
    let accel_filter = LowPass::new(
        opts.order,
        opts.accel_cutoff_hz.min(opts.cutoff_hz),
        1.0 / dt,
    )?;
    let mut acceleration: [Vec<f64>; 3] = Default::default();
    let mut alpha_body: [Vec<f64>; 3] = Default::default();
    for k in 0..3 {
        let v = accel_filter.apply_named(&motion.velocity[k], &format!("v{}", metrics::AXES[k]))?;
        acceleration[k] = derive::velocity(&v, dt);
        let w = accel_filter.apply_named(&motion.omega_body[k], &format!("omega_{k}"))?;
        alpha_body[k] = derive::velocity(&w, dt);
    }
    let norm3 = |v: &[Vec<f64>; 3], i: usize| Vector3::new(v[0][i], v[1][i], v[2][i]).norm();
    let peak = |v: &[Vec<f64>; 3], want: bool| {
        (0..n)
            .filter(|&i| tracked[i] == want)
            .map(|i| norm3(v, i))
            .fold(f64::NAN, f64::max)
    };
    let speed = peak(&motion.velocity, true);
    let accel = peak(&acceleration, true);
    let engine_peaks = tracked
        .iter()
        .any(|t| !t)
        .then(|| (peak(&motion.velocity, false), peak(&acceleration, false)));
    let peak_angular_speed = peak(&motion.omega_body, true);
    let peak_angular_acceleration = peak(&alpha_body, true);

    // The verdict, as the live run judges it (same rows, same numbers).
    let mut tally = SegmentTally::new(model.limits.tracking);
    for i in 0..n {
        let tg: [f64; 6] = std::array::from_fn(|k| log.target[k][i]);
        let es: [f64; 6] = std::array::from_fn(|k| est[k][i]);
        let id = log.label[i];
        tally.add(
            id,
            &log.label_names[id as usize],
            log.t[i],
            &tg,
            &es,
            log.flags[i],
        );
    }
    let verdict = tally.finish();

    // Frequency response of every segment (or the whole run) with broadband excitation.
    let mut spans: Vec<(String, usize, usize)> = segments
        .iter()
        .map(|s| (s.name.clone(), s.start, s.end))
        .collect();
    if spans.is_empty() {
        spans.push(("whole run".to_string(), 0, n));
    }
    let mut responses = Vec::new();
    for (name, a, b) in &spans {
        let (a, b) = (*a, *b);
        let tg: [&[f64]; 6] = std::array::from_fn(|k| &log.target[k][a..b]);
        let es: [&[f64]; 6] = std::array::from_fn(|k| &est[k][a..b]);
        let imu: Option<[&[f64]; 6]> = log
            .imu
            .as_ref()
            .map(|m| std::array::from_fn(|k| &m[k][a..b]));
        responses.extend(frequency::segment_responses(
            name,
            (log.t[a], log.t[b - 1]),
            &tg,
            &es,
            imu.as_ref(),
            dt,
        ));
    }

    let bands = time_bands(log, &segments);

    // IMU: what the estimate predicts at the IMU point, gravity in the home frame.
    let g_home = model.home.0.rotation.inverse() * Vector3::new(0.0, 0.0, -G);
    let (imu_predicted, imu_rms_difference) = match &log.imu {
        Some(m) => {
            let p = derive::imu_prediction(&motion, &model.platform.imu_position, &g_home);
            let rms = |pred: &[Vec<f64>; 3], off: usize| -> [f64; 3] {
                std::array::from_fn(|k| {
                    let (mut s, mut c) = (0.0, 0usize);
                    for (a, b) in pred[k].iter().zip(&m[off + k]) {
                        if b.is_finite() {
                            s += (a - b) * (a - b);
                            c += 1;
                        }
                    }
                    if c > 0 {
                        (s / c as f64).sqrt()
                    } else {
                        f64::NAN
                    }
                })
            };
            let d = (rms(&p.0, 0), rms(&p.1, 3));
            (Some(p), Some(d))
        }
        None => (None, None),
    };
    let circle = is_circle(log);
    let (predicted_currents, predicted_current) = currents();
    let metrics = ReportMetrics {
        whole,
        segments,
        own_segment,
        estimate_vs_true,
        target_vs_true,
        joint_rmse_deg: metrics::joint_rmse_deg(&log.q_ref, &log.q),
        currents: metrics::current_stats(
            &log.current,
            &log.flags,
            model.actuator.current_limit,
            dt,
        ),
        feedforward: log
            .i_ff
            .as_ref()
            .map(|i_ff| metrics::current_stats(i_ff, &log.flags, model.actuator.current_limit, dt)),
        predicted_currents,
        lag: metrics::lag(&log.target, &est, dt, opts.lag_window_s),
        timing: metrics::timing(dt, &log.period_error_us, &log.compute_us, &log.flags),
        residual_mm: Stats::of(&residual),
        peak_speed: speed,
        peak_acceleration: accel,
        engine_peaks,
        peak_angular_speed,
        peak_angular_acceleration,
        verdict,
        frequency: responses,
        imu_rms_difference,
        cueing: None,
    };
    Ok(Analysis {
        log,
        opts,
        model,
        dt,
        filter,
        estimate: est,
        motion,
        imu_predicted,
        metrics,
        circle,
        acceleration,
        alpha_body,
        tracked,
        bands,
        estimator,
        predicted_current,
        cueing: None,
    })
}

/// A circle run: a label says so, or x and y (or roll and pitch) move at the
/// same time for most of the moving samples.
fn is_circle(log: &RunLog) -> bool {
    if log
        .label_names
        .iter()
        .any(|l| l.to_ascii_lowercase().contains("circle"))
    {
        return true;
    }
    let together = |a: usize, b: usize| -> bool {
        let amp = |k: usize| log.target[k].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let (ra, rb) = (amp(a), amp(b));
        if ra < 1e-3 || rb < 1e-3 {
            return false;
        }
        let (mut both, mut any) = (0usize, 0usize);
        for i in 0..log.len() {
            let ma = log.target[a][i].abs() > 0.2 * ra;
            let mb = log.target[b][i].abs() > 0.2 * rb;
            if ma || mb {
                any += 1;
            }
            if ma && mb {
                both += 1;
            }
        }
        any > 0 && both * 2 > any
    };
    together(0, 1) || together(3, 4)
}

/// Shaded spans of the time axes: each labelled segment (named, alternating
/// fills) and the engine's own motion — the approach to the start, the
/// tare's dither, the stops and parking (grey).
fn time_bands(log: &RunLog, segments: &[metrics::Segment]) -> Vec<Band> {
    let mut bands: Vec<Band> = segments
        .iter()
        .enumerate()
        .map(|(k, s)| Band {
            x0: s.t0,
            x1: s.t1,
            label: s.name.clone(),
            fill: colors::SEGMENT_FILL[k % 2],
        })
        .collect();
    for (mask, name) in [
        (TickFlags::APPROACH, "approach"),
        (TickFlags::TARE_DITHER, "tare"),
        (TickFlags::STOPPING | TickFlags::PARK, "stop"),
    ] {
        let mut i = 0;
        let n = log.len();
        while i < n {
            if !log.flags[i].intersects(mask) {
                i += 1;
                continue;
            }
            let mut j = i;
            while j + 1 < n && log.flags[j + 1].intersects(mask) {
                j += 1;
            }
            bands.push(Band {
                x0: log.t[i],
                x1: log.t[j],
                label: name.to_string(),
                fill: colors::ENGINE_FILL,
            });
            i = j + 1;
        }
    }
    bands
}

impl Analysis<'_> {
    /// A time panel with the run's segments shaded and named.
    pub(super) fn time_panel(&self, title: &str, y_label: &str, series: Vec<Series>) -> Panel {
        let mut p = Panel::lines(title, super::plot::TIME_LABEL, y_label, series);
        p.bands = self.bands.clone();
        p
    }

    /// A y range over the tracked rows of these signals, when the engine
    /// moved on its own at some time (its start-up transient is then clipped
    /// at the frame instead of squashing the panel).
    pub(super) fn tracked_range(&self, signals: &[&[f64]]) -> Option<(f64, f64)> {
        if self.tracked.iter().all(|t| *t) {
            return None;
        }
        let vals = signals.iter().flat_map(|s| {
            s.iter()
                .zip(&self.tracked)
                .filter(|(_, t)| **t)
                .map(|(v, _)| *v)
        });
        let r = super::plot::padded_range(vals);
        (r.0.is_finite() && r.1.is_finite()).then_some(r)
    }
}

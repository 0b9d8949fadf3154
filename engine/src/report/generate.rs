//! The report pipeline: log → estimate → filter → derivatives → metrics →
//! figures → `report.md` and `report.html`.
//!
//! 1. read the log and its sample period (from the time column);
//! 2. take the pose estimate ([`Estimator`]);
//! 3. low-pass it forward and backward (Butterworth, order and cutoff from
//!    [`ReportOptions`]) — the log must be longer than the filter's padding;
//! 4. derive velocity, acceleration and body rates of the filtered pose;
//! 5. metrics on the unfiltered estimate (an offset or a delay shows exactly);
//!    peaks of speed and acceleration over the rows where the platform tracks
//!    the script (the approach, stops and holds apart: [`ENGINE_MOTION`]);
//! 6. the frequency response of each segment with broadband excitation
//!    ([`frequency`]) and the tracking verdict per segment ([`crate::verdict`]);
//! 7. figures (PNG and SVG) and the two documents.

use super::currents::{self, CurrentComparison};
use super::derive::{self, Motion};
use super::error::ReportError;
use super::estimate::{estimate, Estimator};
use super::filter::LowPass;
use super::frequency::{self, AxisResponse};
use super::metrics::{self, CurrentStats, Lag, PoseErrors, Segment, Stats, Timing};
use super::plot::{colors, Band, Figure, Marker, Panel, PanelKind, Rule, Series};
use super::read::RunLog;
use super::render;
use crate::log::{F_APPROACH, F_PARK, F_STOPPING};
use crate::robot::{Leg, RobotModel, NJ};
use crate::verdict::{SegmentTally, Verdict, ENGINE_MOTION};
use nalgebra::Vector3;
use std::path::{Path, PathBuf};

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
    pub motion: Motion,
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
}

/// The default output folder for a log: `<stem>-report` beside it.
pub fn default_out_dir(log_path: &Path) -> PathBuf {
    let stem = log_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "run".to_string());
    log_path
        .parent()
        .unwrap_or(Path::new("."))
        .join(format!("{stem}-report"))
}

/// Make the report of the run log at `log_path`.
pub fn generate(
    log_path: &Path,
    opts: &ReportOptions,
    model: &RobotModel,
) -> Result<ReportSummary, ReportError> {
    let log = RunLog::read(log_path)?;
    let out_dir = opts
        .out_dir
        .clone()
        .unwrap_or_else(|| default_out_dir(log_path));
    generate_from_log(&log, opts, model, &out_dir)
}

/// Make the report of a log already read, into `out_dir`.
pub fn generate_from_log(
    log: &RunLog,
    opts: &ReportOptions,
    model: &RobotModel,
    out_dir: &Path,
) -> Result<ReportSummary, ReportError> {
    let a = analyse(log, opts, model)?;
    std::fs::create_dir_all(out_dir).map_err(|e| ReportError::write(out_dir, e))?;
    let figures = figures(&a);
    // Figures are independent: draw them on two threads.
    let render_all = |figs: &[Figure]| -> Vec<Result<(PathBuf, PathBuf), ReportError>> {
        figs.iter()
            .map(|f| {
                f.render(out_dir)
                    .map_err(|e| ReportError::write(&out_dir.join(&f.name), e))
            })
            .collect()
    };
    let (first, second) = figures.split_at(figures.len() / 2);
    let mut results = std::thread::scope(|sc| {
        let h = sc.spawn(|| render_all(second));
        let mut r = render_all(first);
        match h.join() {
            Ok(rest) => r.extend(rest),
            Err(_) => r.push(Err(ReportError::write(
                out_dir,
                "a drawing thread panicked",
            ))),
        }
        r
    })
    .into_iter();
    let mut images = Vec::new();
    let mut drawn = Vec::new();
    for f in &figures {
        let (png, svg) = results
            .next()
            .unwrap_or_else(|| Err(ReportError::write(out_dir, "a figure was not drawn")))?;
        images.push(png.clone());
        images.push(svg);
        drawn.push((f.title.clone(), png));
    }
    let (markdown, html) = render::write(&a, &drawn, out_dir)?;
    Ok(ReportSummary {
        out_dir: out_dir.to_path_buf(),
        markdown,
        html,
        images,
        rows: log.len(),
        duration_s: log.duration(),
        sample_rate_hz: 1.0 / a.dt,
        estimator: a.estimator,
        metrics: a.metrics,
    })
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
        return Err(ReportError::TooShort {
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
        });
    }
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
    let tracked: Vec<bool> = log.flags.iter().map(|f| f & ENGINE_MOTION == 0).collect();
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
    let (predicted_currents, predicted_current) = currents::compare(log, model, dt);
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
/// fills) and the engine's own motion — the approach to the start, the stops
/// and parking (grey).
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
    for (mask, name) in [(F_APPROACH, "approach"), (F_STOPPING | F_PARK, "stop")] {
        let mut i = 0;
        let n = log.len();
        while i < n {
            if log.flags[i] & mask == 0 {
                i += 1;
                continue;
            }
            let mut j = i;
            while j + 1 < n && log.flags[j + 1] & mask != 0 {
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
    fn time_panel(&self, title: &str, y_label: &str, series: Vec<Series>) -> Panel {
        let mut p = Panel::lines(title, "time (s)", y_label, series);
        p.bands = self.bands.clone();
        p
    }

    /// A y range over the tracked rows of these signals, when the engine
    /// moved on its own at some time (its start-up transient is then clipped
    /// at the frame instead of squashing the panel).
    fn tracked_range(&self, signals: &[&[f64]]) -> Option<(f64, f64)> {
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

/// Names of the segments during which both axes move, for a title.
fn moving_segments(a: &Analysis, ax: usize, ay: usize) -> String {
    let names: Vec<&str> = a
        .metrics
        .segments
        .iter()
        .filter(|s| {
            let amp = |k: usize| {
                let v = &a.log.target[k][s.start..s.end];
                let (lo, hi) = v
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
                        (l.min(*x), h.max(*x))
                    });
                hi - lo
            };
            amp(ax) > 1e-3 && amp(ay) > 1e-3
        })
        .map(|s| s.name.as_str())
        .collect();
    if names.is_empty() {
        "whole run".to_string()
    } else {
        names.join(", ")
    }
}

/// Target solid, true dotted, estimate dashed on top; when estimate and true
/// agree within about a pixel, only the estimate and a note.
fn pose_series(
    a: &Analysis,
    k: usize,
    range: std::ops::Range<usize>,
) -> (Vec<Series>, Option<String>) {
    let log = a.log;
    let t = &log.t[range.clone()];
    let mut series =
        vec![Series::time("target", colors::TARGET, t, &log.target[k][range.clone()]).width(2)];
    let mut note = None;
    if let Some(tp) = &log.true_pose {
        let (lo, hi) = super::plot::padded_range(
            log.target[k][range.clone()]
                .iter()
                .chain(&a.estimate[k][range.clone()])
                .copied(),
        );
        let pixel = (hi - lo) / 250.0;
        let worst = range
            .clone()
            .map(|i| metrics::axis_error(k, a.estimate[k][i], tp[k][i]).abs())
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max);
        if worst <= pixel {
            note = Some(format!(
                "true pose = estimate within {worst:.3} {} (one line)",
                metrics::AXIS_UNITS[k]
            ));
        } else {
            series.push(
                Series::time("true", colors::TRUE, t, &tp[k][range.clone()])
                    .dotted()
                    .width(3),
            );
        }
    }
    series.push(
        Series::time("estimate", colors::ESTIMATE, t, &a.estimate[k][range])
            .dashed()
            .width(2),
    );
    (series, note)
}

fn figures(a: &Analysis) -> Vec<Figure> {
    let log = a.log;
    let t = &log.t;
    let mut out = Vec::new();
    let leg = a.opts.leg;
    let names = ["HAA", "HFE", "KFE"];
    let all = 0..log.len();

    // 1. joints of one leg, as the paper's Figure 5
    let mut panels = Vec::new();
    for (k, jn) in names.iter().enumerate() {
        let j = 3 * leg.index() + k;
        let deg = |v: &[f64]| v.iter().map(|x| x.to_degrees()).collect::<Vec<_>>();
        panels.push(a.time_panel(
            &format!("{}_{} joint angle", leg.name(), jn),
            "angle (deg)",
            vec![
                Series::time("reference", colors::TARGET, t, &deg(&log.q_ref[j])),
                Series::time("measured", colors::ESTIMATE, t, &deg(&log.q[j])).dashed(),
            ],
        ));
        let lim = a.model.actuator.current_limit;
        let mut p = a.time_panel(
            &format!("{}_{} motor current", leg.name(), jn),
            "current (A)",
            vec![Series::time("current", colors::BLUE, t, &log.current[j])],
        );
        for v in [lim, -lim] {
            p.rules.push(Rule {
                vertical: false,
                value: v,
                label: if v > 0.0 {
                    format!("limit ±{lim} A")
                } else {
                    String::new()
                },
                color: colors::LIMIT,
            });
        }
        let (lo, hi) = super::plot::padded_range(log.current[j].iter().copied().chain([lim, -lim]));
        p.y_range = Some((lo, hi));
        panels.push(p);
    }
    out.push(Figure {
        name: format!("joints_{}", leg.name()),
        title: format!("Leg {}: joint angles and motor currents", leg.name()),
        rows: 3,
        cols: 2,
        size: (1400, 1050),
        panels,
    });

    // 1b. predicted beside measured currents: one panel per leg
    let pc = &a.metrics.predicted_currents;
    let mut panels = Vec::new();
    for leg in Leg::ALL {
        let mut series = Vec::new();
        let mut signals: Vec<&[f64]> = Vec::new();
        for (k, jn) in names.iter().enumerate() {
            let j = 3 * leg.index() + k;
            series.push(Series::time(
                &format!("{jn} measured"),
                colors::AXES[k],
                t,
                &log.current[j],
            ));
            series.push(
                Series::time(
                    &format!("{jn} predicted"),
                    colors::AXES[k],
                    t,
                    &a.predicted_current[j],
                )
                .dashed(),
            );
            signals.push(&log.current[j]);
            signals.push(&a.predicted_current[j]);
        }
        let worst = (0..3)
            .map(|k| 3 * leg.index() + k)
            .max_by(|&x, &y| pc.difference_rms[x].total_cmp(&pc.difference_rms[y]))
            .unwrap_or(3 * leg.index());
        let mut p = a.time_panel(
            &format!(
                "Leg {}: most apart {} (RMS difference {:.2} A)",
                leg.name(),
                crate::robot::JOINT_NAMES[worst],
                pc.difference_rms[worst]
            ),
            "current (A)",
            series,
        );
        p.y_range = a.tracked_range(&signals);
        panels.push(p);
    }
    out.push(Figure {
        name: "currents".into(),
        title: "Motor currents: measured (solid) and predicted by the model's feed-forward law (dashed)"
            .into(),
        rows: 2,
        cols: 2,
        size: (1400, 900),
        panels,
    });

    // 2. the six pose panels
    let mut panels = Vec::new();
    for k in [0, 3, 1, 4, 2, 5] {
        let (series, note) = pose_series(a, k, all.clone());
        let unit = format!("{} ({})", metrics::AXES[k], metrics::AXIS_UNITS[k]);
        let mut p = a.time_panel(&unit, &unit, series);
        p.note = note;
        panels.push(p);
    }
    out.push(Figure {
        name: "pose".into(),
        title: if log.true_pose.is_some() {
            "Platform pose relative to home: target (solid), true (dotted), estimate (dashed)"
                .into()
        } else {
            "Platform pose relative to home: target (solid), estimate (dashed)".into()
        },
        rows: 3,
        cols: 2,
        size: (1400, 1050),
        panels,
    });

    // 3. velocities and accelerations
    let m = &a.motion;
    let xyz = |name: &str, unit: &str, v: [&[f64]; 3], labels: [&str; 3], clip: bool| {
        let mut p = a.time_panel(
            name,
            &format!("{name} ({unit})"),
            (0..3)
                .map(|k| Series::time(labels[k], colors::AXES[k], t, v[k]))
                .collect(),
        );
        if clip {
            p.y_range = a.tracked_range(&v);
            if p.y_range.is_some() {
                p.note =
                    Some("range of the tracked motion; the engine's own motion is clipped".into());
            }
        }
        p
    };
    let acc = &a.acceleration;
    let alpha = &a.alpha_body;
    out.push(Figure {
        name: "motion".into(),
        title: format!(
            "Velocity (low-pass {} Hz) and acceleration (low-pass {} Hz) of the estimate, order {}, zero phase",
            a.opts.cutoff_hz,
            a.opts.accel_cutoff_hz.min(a.opts.cutoff_hz),
            a.opts.order
        ),
        rows: 2,
        cols: 2,
        size: (1400, 1000),
        panels: vec![
            xyz(
                "linear velocity",
                "m/s",
                [&m.velocity[0], &m.velocity[1], &m.velocity[2]],
                ["vx", "vy", "vz"],
                true,
            ),
            xyz(
                "angular velocity, platform frame",
                "rad/s",
                [&m.omega_body[0], &m.omega_body[1], &m.omega_body[2]],
                ["ωx", "ωy", "ωz"],
                true,
            ),
            xyz(
                "linear acceleration",
                "m/s²",
                [&acc[0], &acc[1], &acc[2]],
                ["ax", "ay", "az"],
                true,
            ),
            xyz(
                "angular acceleration, platform frame",
                "rad/s²",
                [&alpha[0], &alpha[1], &alpha[2]],
                ["αx", "αy", "αz"],
                true,
            ),
        ],
    });

    // IMU comparison
    if let (Some(meas), Some((f, g))) = (&log.imu, &a.imu_predicted) {
        let mut panels = Vec::new();
        for k in 0..3 {
            let ax = ["x", "y", "z"][k];
            for (title, unit, mv, pv) in [
                (
                    format!("specific force {ax}"),
                    "specific force (m/s²)",
                    &meas[k],
                    &f[k],
                ),
                (
                    format!("gyro {ax}"),
                    "angular velocity (rad/s)",
                    &meas[3 + k],
                    &g[k],
                ),
            ] {
                let mut p = a.time_panel(
                    &title,
                    unit,
                    vec![
                        Series::time("IMU", colors::IMU, t, mv).width(2),
                        Series::time("from estimate", colors::ESTIMATE, t, pv).dashed(),
                    ],
                );
                p.y_range = a.tracked_range(&[mv, pv]);
                panels.push(p);
            }
        }
        out.push(Figure {
            name: "imu".into(),
            title: "IMU (platform frame): measured (solid) vs predicted from the estimate (dashed)"
                .into(),
            rows: 3,
            cols: 2,
            size: (1400, 1050),
            panels,
        });
    }

    // 4. paths
    if a.circle {
        let xy_panel = |kx: usize, ky: usize| {
            let lx = format!("{} ({})", metrics::AXES[kx], metrics::AXIS_UNITS[kx]);
            let ly = format!("{} ({})", metrics::AXES[ky], metrics::AXIS_UNITS[ky]);
            let mut p = Panel::lines(
                &format!(
                    "{}–{}: {}",
                    metrics::AXES[kx],
                    metrics::AXES[ky],
                    moving_segments(a, kx, ky)
                ),
                &lx,
                &ly,
                vec![
                    Series::xy("target", colors::TARGET, &log.target[kx], &log.target[ky]),
                    Series::xy(
                        "estimate",
                        colors::ESTIMATE,
                        &a.estimate[kx],
                        &a.estimate[ky],
                    )
                    .dashed(),
                ],
            );
            p.kind = PanelKind::EqualAxes;
            p
        };
        out.push(Figure {
            name: "path".into(),
            title: format!("Path of the platform: {}", moving_segments(a, 0, 1)),
            rows: 1,
            cols: 2,
            size: (1400, 700),
            panels: vec![xy_panel(0, 1), xy_panel(3, 4)],
        });
    }

    // 5. the worst segment, zoomed
    if let Some(f) = worst_segment_figure(a) {
        out.push(f);
    }

    // 6. frequency responses
    out.extend(frequency_figures(a));

    // 7. error histograms
    let mut panels = Vec::new();
    for k in 0..6 {
        let e: Vec<f64> = (0..log.len())
            .filter(|&i| a.tracked[i])
            .map(|i| metrics::axis_error(k, a.estimate[k][i], log.target[k][i]))
            .collect();
        let u = metrics::AXIS_UNITS[k];
        let mut p = Panel::lines(
            &format!(
                "{} error, RMSE {:.3} {u}",
                metrics::AXES[k],
                a.metrics.whole.rmse[k]
            ),
            &format!("estimate − target ({u})"),
            "samples",
            vec![Series::values("", colors::AXES[k % 3], &e)],
        );
        p.kind = PanelKind::Histogram(a.opts.bins);
        panels.push(p);
    }
    out.push(Figure {
        name: "error_histograms".into(),
        title: "Tracking error per axis, rows where the platform tracks the script".into(),
        rows: 2,
        cols: 3,
        size: (1400, 800),
        panels,
    });
    out
}

/// The segment with the worst verdict figure, its worst axis over a few
/// periods in the middle: the lag and the amplitude error are visible.
fn worst_segment_figure(a: &Analysis) -> Option<Figure> {
    let log = a.log;
    let v = a
        .metrics
        .verdict
        .segments
        .iter()
        .filter(|s| s.tracked > 0)
        .max_by(|x, y| x.worst_relative().0.total_cmp(&y.worst_relative().0))?;
    let (rel, group) = v.worst_relative();
    let axes = if group == "rotation" { 3..6 } else { 0..3 };
    let k = axes.max_by(|&p, &q| v.rmse[p].total_cmp(&v.rmse[q]))?;
    let i0 = log.t.iter().position(|t| *t >= v.t0)?;
    let i1 = log.t.iter().rposition(|t| *t <= v.t1)? + 1;
    if i1 <= i0 + 2 {
        return None;
    }
    // the target's dominant period from its crossings of the mean
    let x = &log.target[k][i0..i1];
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    let crossings = x
        .windows(2)
        .filter(|w| (w[0] - mean) * (w[1] - mean) < 0.0)
        .count();
    let span = log.t[i1 - 1] - log.t[i0];
    let window = if crossings >= 2 {
        (3.0 * 2.0 * span / crossings as f64).clamp(0.5, span)
    } else {
        span.min(2.0)
    };
    let mid = 0.5 * (log.t[i0] + log.t[i1 - 1]);
    let (w0, w1) = (mid - 0.5 * window, mid + 0.5 * window);
    let j0 = log.t.iter().position(|t| *t >= w0)?.max(i0);
    let j1 = (log.t.iter().rposition(|t| *t <= w1)? + 1).min(i1);
    if j1 <= j0 + 1 {
        return None;
    }
    let u = metrics::AXIS_UNITS[k];
    let (series, note) = pose_series(a, k, j0..j1);
    let mut p = Panel::lines(
        &format!("{} in “{}”", metrics::AXES[k], v.name),
        "time (s)",
        &format!("{} ({u})", metrics::AXES[k]),
        series,
    );
    p.note = note;
    let err: Vec<f64> = (j0..j1)
        .map(|i| metrics::axis_error(k, a.estimate[k][i], log.target[k][i]))
        .collect();
    let mut e = Panel::lines(
        &format!("error, RMSE {:.3} {u} over the segment", v.rmse[k]),
        "time (s)",
        &format!("estimate − target ({u})"),
        vec![Series::time(
            "estimate − target",
            colors::ESTIMATE,
            &log.t[j0..j1],
            &err,
        )],
    );
    e.rules.push(Rule {
        vertical: false,
        value: 0.0,
        label: String::new(),
        color: colors::LIMIT,
    });
    Some(Figure {
        name: "worst_segment".into(),
        title: format!(
            "Worst segment: “{}” ({}), {} error {:.1} % of its amplitude",
            v.name,
            v.grade.name(),
            group,
            100.0 * rel
        ),
        rows: 2,
        cols: 1,
        size: (1400, 800),
        panels: vec![p, e],
    })
}

/// One figure per segment with a frequency response: per axis its gain,
/// phase and coherence on a log frequency axis.
fn frequency_figures(a: &Analysis) -> Vec<Figure> {
    let mut out = Vec::new();
    let rs = &a.metrics.frequency;
    let mut names: Vec<&str> = Vec::new();
    for r in rs {
        if !names.contains(&r.segment.as_str()) {
            names.push(&r.segment);
        }
    }
    for (si, name) in names.iter().enumerate() {
        let axes: Vec<&AxisResponse> = rs.iter().filter(|r| r.segment == *name).collect();
        let mut panels = Vec::new();
        for r in &axes {
            let ax = metrics::AXES[r.axis];
            let outputs: Vec<&frequency::OutputResponse> =
                std::iter::once(&r.estimate).chain(r.imu.as_ref()).collect();
            let style = |o: &frequency::OutputResponse, s: Series| {
                if o.name == "IMU" {
                    s
                } else {
                    s.dashed()
                }
            };
            let color = |o: &frequency::OutputResponse| {
                if o.name == "IMU" {
                    colors::IMU
                } else {
                    colors::ESTIMATE
                }
            };
            // gain
            let mut series: Vec<Series> = outputs
                .iter()
                .map(|o| style(o, Series::time(&o.name, color(o), &r.f, &o.gain_db())))
                .collect();
            let feat = &r.estimate.features;
            let mut markers = Vec::new();
            let mut rules = vec![Rule {
                vertical: false,
                value: -3.0,
                label: "−3 dB".into(),
                color: colors::LIMIT,
            }];
            if let Some(res) = &feat.resonance {
                let fit: Vec<f64> =
                    r.f.iter()
                        .map(|f| 20.0 * res.model(*f).norm().log10())
                        .collect();
                series.push(Series::time("2nd-order fit", colors::BLACK, &r.f, &fit).dotted());
                markers.push(Marker {
                    x: res.f_peak,
                    y: 20.0 * res.peak_gain.log10(),
                    label: format!("f_n {:.2} Hz, ζ {:.3}", res.f_n, res.zeta),
                    color: colors::BLACK,
                });
            }
            if let Some(frequency::Bandwidth::At(f)) = feat.bandwidth {
                rules.push(Rule {
                    vertical: true,
                    value: f,
                    label: format!("−3 dB at {f:.2} Hz"),
                    color: colors::REDDISH_PURPLE,
                });
            }
            let mut g = Panel::lines(
                &format!("{ax}: gain, target → output"),
                "frequency (Hz)",
                "gain (dB)",
                series,
            );
            g.x_log = true;
            g.rules = rules;
            g.markers = markers;
            let gains: Vec<f64> = outputs.iter().flat_map(|o| o.gain_db()).collect();
            let (lo, hi) = super::plot::padded_range(gains.iter().copied().chain([-3.0, 0.0]));
            g.y_range = Some((lo.max(-40.0), hi.min(40.0)));
            panels.push(g);
            // phase
            let mut p = Panel::lines(
                &format!("{ax}: phase"),
                "frequency (Hz)",
                "phase (deg)",
                outputs
                    .iter()
                    .map(|o| style(o, Series::time(&o.name, color(o), &r.f, &o.phase_deg())))
                    .collect(),
            );
            p.x_log = true;
            panels.push(p);
            // coherence
            let mut c = Panel::lines(
                &format!("{ax}: coherence"),
                "frequency (Hz)",
                "γ²",
                outputs
                    .iter()
                    .map(|o| style(o, Series::time(&o.name, color(o), &r.f, &o.coherence)))
                    .collect(),
            );
            c.x_log = true;
            c.y_range = Some((0.0, 1.05));
            c.rules.push(Rule {
                vertical: false,
                value: frequency::MIN_COHERENCE,
                label: format!("{} (used above)", frequency::MIN_COHERENCE),
                color: colors::LIMIT,
            });
            panels.push(c);
        }
        let rows = axes.len();
        let r0 = axes[0];
        out.push(Figure {
            name: format!("frequency_{}", si + 1),
            title: format!(
                "Frequency response in “{}” ({:.1}–{:.1} s; Welch, {} averages, {:.3} Hz resolution; H1)",
                name, r0.t0, r0.t1, r0.averages, r0.resolution_hz
            ),
            rows,
            cols: 3,
            size: (1400, (60 + 300 * rows) as u32),
            panels,
        });
    }
    out
}

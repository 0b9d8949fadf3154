//! The report pipeline: log → estimate → filter → derivatives → metrics →
//! figures → `report.md` and `report.html`.
//!
//! 1. read the log and its sample period (from the time column);
//! 2. take the pose estimate ([`Estimator`]);
//! 3. low-pass it forward and backward (Butterworth, order and cutoff from
//!    [`ReportOptions`]) — the log must be longer than the filter's padding;
//! 4. derive velocity, acceleration and body rates of the filtered pose;
//! 5. metrics on the unfiltered estimate (an offset or a delay shows exactly);
//! 6. figures (PNG and SVG) and the two documents.

use super::derive::{self, Motion};
use super::error::ReportError;
use super::estimate::{estimate, Estimator};
use super::filter::LowPass;
use super::metrics::{self, CurrentStats, Lag, PoseErrors, Segment, Stats, Timing};
use super::plot::{Figure, Panel, PanelKind, Series, PALETTE};
use super::read::RunLog;
use super::render;
use crate::robot::{Leg, RobotModel, NJ};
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
    pub lag: Lag,
    pub timing: Timing,
    /// Rigid-fit residual (mm).
    pub residual_mm: Stats,
    /// Peak speed (m/s) and acceleration (m/s²) of the filtered estimate.
    pub peak_speed: f64,
    pub peak_acceleration: f64,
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
    pub circle: bool,
    /// The estimator used (the logged estimate falls back to the fit when empty).
    pub estimator: Estimator,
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
    let speed = (0..n)
        .map(|i| {
            Vector3::new(
                motion.velocity[0][i],
                motion.velocity[1][i],
                motion.velocity[2][i],
            )
            .norm()
        })
        .fold(0.0, f64::max);
    let accel = (0..n)
        .map(|i| {
            Vector3::new(
                motion.acceleration[0][i],
                motion.acceleration[1][i],
                motion.acceleration[2][i],
            )
            .norm()
        })
        .fold(0.0, f64::max);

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
        feedforward: log.i_ff.as_ref().map(|i_ff| {
            metrics::current_stats(i_ff, &log.flags, model.actuator.current_limit, dt)
        }),
        lag: metrics::lag(&log.target, &est, dt, opts.lag_window_s),
        timing: metrics::timing(dt, &log.period_error_us, &log.compute_us, &log.flags),
        residual_mm: Stats::of(&residual),
        peak_speed: speed,
        peak_acceleration: accel,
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
        estimator,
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

fn figures(a: &Analysis) -> Vec<Figure> {
    let log = a.log;
    let t = &log.t;
    let mut out = Vec::new();
    let leg = a.opts.leg;
    let names = ["HAA", "HFE", "KFE"];

    // 1. joints of one leg, as the paper's Figure 5
    let mut panels = Vec::new();
    for (k, jn) in names.iter().enumerate() {
        let j = 3 * leg.index() + k;
        let deg = |v: &[f64]| v.iter().map(|x| x.to_degrees()).collect::<Vec<_>>();
        panels.push(Panel {
            title: format!("{}_{} joint angle", leg.name(), jn),
            x_label: "time (s)".into(),
            y_label: "angle (deg)".into(),
            kind: PanelKind::Lines,
            series: vec![
                Series::time("target", PALETTE[0], t, &deg(&log.q_ref[j])),
                Series::time("actual", PALETTE[1], t, &deg(&log.q[j])),
            ],
        });
        let lim = a.model.actuator.current_limit;
        panels.push(Panel {
            title: format!("{}_{} motor current", leg.name(), jn),
            x_label: "time (s)".into(),
            y_label: "current (A)".into(),
            kind: PanelKind::Lines,
            series: vec![
                Series::time("current", PALETTE[2], t, &log.current[j]),
                Series::time(
                    &format!("limit ±{lim} A"),
                    PALETTE[5],
                    &[t[0], t[t.len() - 1]],
                    &[lim, lim],
                ),
                Series::time("", PALETTE[5], &[t[0], t[t.len() - 1]], &[-lim, -lim]),
            ],
        });
    }
    out.push(Figure {
        name: format!("joints_{}", leg.name()),
        title: format!("Leg {}: joint angles and motor currents", leg.name()),
        rows: 3,
        cols: 2,
        size: (1400, 1050),
        panels,
    });

    // 2. the six pose panels
    let mut panels = Vec::new();
    for k in [0, 3, 1, 4, 2, 5] {
        let mut series = vec![
            Series::time("target", PALETTE[0], t, &log.target[k]),
            Series::time("estimate", PALETTE[1], t, &a.estimate[k]),
        ];
        if let Some(tp) = &log.true_pose {
            series.push(Series::time("true", PALETTE[2], t, &tp[k]));
        }
        panels.push(Panel {
            title: format!("{} ({})", metrics::AXES[k], metrics::AXIS_UNITS[k]),
            x_label: "time (s)".into(),
            y_label: format!("{} ({})", metrics::AXES[k], metrics::AXIS_UNITS[k]),
            kind: PanelKind::Lines,
            series,
        });
    }
    out.push(Figure {
        name: "pose".into(),
        title: "Platform pose relative to home: target vs estimate".into(),
        rows: 3,
        cols: 2,
        size: (1400, 1050),
        panels,
    });

    // 3. velocities and accelerations
    let m = &a.motion;
    let xyz = |name: &str, unit: &str, v: [&[f64]; 3], labels: [&str; 3]| Panel {
        title: name.to_string(),
        x_label: "time (s)".into(),
        y_label: format!("{name} ({unit})"),
        kind: PanelKind::Lines,
        series: (0..3)
            .map(|k| Series::time(labels[k], PALETTE[k], t, v[k]))
            .collect(),
    };
    out.push(Figure {
        name: "motion".into(),
        title: format!(
            "Velocity and acceleration of the estimate (low-pass {} Hz, order {}, zero phase)",
            a.opts.cutoff_hz, a.opts.order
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
            ),
            xyz(
                "angular velocity, platform frame",
                "rad/s",
                [&m.omega_body[0], &m.omega_body[1], &m.omega_body[2]],
                ["ωx", "ωy", "ωz"],
            ),
            xyz(
                "linear acceleration",
                "m/s²",
                [&m.acceleration[0], &m.acceleration[1], &m.acceleration[2]],
                ["ax", "ay", "az"],
            ),
            xyz(
                "angular acceleration, platform frame",
                "rad/s²",
                [&m.alpha_body[0], &m.alpha_body[1], &m.alpha_body[2]],
                ["αx", "αy", "αz"],
            ),
        ],
    });

    // IMU comparison
    if let (Some(meas), Some((f, g))) = (&log.imu, &a.imu_predicted) {
        let mut panels = Vec::new();
        for k in 0..3 {
            let ax = ["x", "y", "z"][k];
            panels.push(Panel {
                title: format!("specific force {ax}"),
                x_label: "time (s)".into(),
                y_label: "specific force (m/s²)".into(),
                kind: PanelKind::Lines,
                series: vec![
                    Series::time("IMU", PALETTE[3], t, &meas[k]),
                    Series::time("from estimate", PALETTE[1], t, &f[k]),
                ],
            });
            panels.push(Panel {
                title: format!("gyro {ax}"),
                x_label: "time (s)".into(),
                y_label: "angular velocity (rad/s)".into(),
                kind: PanelKind::Lines,
                series: vec![
                    Series::time("IMU", PALETTE[3], t, &meas[3 + k]),
                    Series::time("from estimate", PALETTE[1], t, &g[k]),
                ],
            });
        }
        out.push(Figure {
            name: "imu".into(),
            title: "IMU (platform frame): measured vs predicted from the estimate".into(),
            rows: 3,
            cols: 2,
            size: (1400, 1050),
            panels,
        });
    }

    // 4. circles
    if a.circle {
        out.push(Figure {
            name: "circle".into(),
            title: "Circle: x–y path and roll–pitch wobble".into(),
            rows: 1,
            cols: 2,
            size: (1400, 700),
            panels: vec![
                Panel {
                    title: "x–y".into(),
                    x_label: "x (mm)".into(),
                    y_label: "y (mm)".into(),
                    kind: PanelKind::EqualAxes,
                    series: vec![
                        Series::xy("target", PALETTE[0], &log.target[0], &log.target[1]),
                        Series::xy("estimate", PALETTE[1], &a.estimate[0], &a.estimate[1]),
                    ],
                },
                Panel {
                    title: "roll–pitch".into(),
                    x_label: "roll (deg)".into(),
                    y_label: "pitch (deg)".into(),
                    kind: PanelKind::EqualAxes,
                    series: vec![
                        Series::xy("target", PALETTE[0], &log.target[3], &log.target[4]),
                        Series::xy("estimate", PALETTE[1], &a.estimate[3], &a.estimate[4]),
                    ],
                },
            ],
        });
    }

    // 5. error histograms
    let mut panels = Vec::new();
    for k in 0..6 {
        let e: Vec<f64> = (0..log.len())
            .map(|i| metrics::axis_error(k, a.estimate[k][i], log.target[k][i]))
            .collect();
        let u = metrics::AXIS_UNITS[k];
        panels.push(Panel {
            title: format!(
                "{} error, RMSE {:.3} {u}",
                metrics::AXES[k],
                a.metrics.whole.rmse[k]
            ),
            x_label: format!("estimate − target ({u})"),
            y_label: "samples".into(),
            kind: PanelKind::Histogram(a.opts.bins),
            series: vec![Series::values(metrics::AXES[k], PALETTE[k], &e)],
        });
    }
    out.push(Figure {
        name: "error_histograms".into(),
        title: "Tracking error per axis, whole run".into(),
        rows: 2,
        cols: 3,
        size: (1400, 800),
        panels,
    });
    out
}

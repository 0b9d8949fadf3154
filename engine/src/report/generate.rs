//! The report pipeline: log → estimate → filter → derivatives → metrics →
//! figures → `report.md` and `report.html`.
//!
//! 1. read the log and its sample period (from the time column);
//! 2. take the pose estimate ([`super::estimate::Estimator`]);
//! 3. low-pass it forward and backward (Butterworth, order and cutoff from
//!    [`ReportOptions`]) — the log must be longer than the filter's padding;
//! 4. derive velocity, acceleration and body rates of the filtered pose;
//! 5. metrics on the unfiltered estimate (an offset or a delay shows exactly);
//!    peaks of speed and acceleration over the rows where the platform tracks
//!    the script (the approach, stops and holds apart: [`crate::verdict::ENGINE_MOTION`]);
//! 6. the frequency response of each segment with broadband excitation
//!    ([`super::frequency`]) and the tracking verdict per segment ([`crate::verdict`]);
//! 7. in a cued run's log, what the occupant would feel, vehicle against
//!    platform ([`super::cueing`]);
//! 8. figures (PNG and SVG) and the two documents.
//!
//! Steps 1 to 6 are [`super::analysis`]; this module draws the figures and
//! hands them to [`super::render`].

use super::error::ReportError;
use super::frequency::{self, AxisResponse};
use super::metrics;
use super::plot::{colors, Drawn, Figure, Marker, Panel, PanelKind, Rule, Series};
use super::render;
use crate::log::read::RunLog;
use crate::log::VehicleColumns;
use crate::robot::{Leg, RobotModel};
use std::path::{Path, PathBuf};

use super::analysis::{analyse, Analysis, ReportOptions, ReportSummary};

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
    std::thread::scope(|sc| {
        // The replay's scripts are the same in every report: packed on a
        // second thread while the log is read.
        sc.spawn(crate::view::assets::inline_modules);
        let log = RunLog::read(log_path)?;
        let out_dir = opts
            .out_dir
            .clone()
            .unwrap_or_else(|| default_out_dir(log_path));
        // A cued run's vehicle columns, from the file when the column table
        // does not hold them.
        let vehicle = match super::cueing::vehicle_of(&log) {
            Some(v) => Some(v),
            None => crate::log::read_vehicle(log_path)?,
        };
        write_report(&log, vehicle.as_ref(), opts, model, &out_dir)
    })
}

/// Make the report of a log already read, into `out_dir`.
pub fn generate_from_log(
    log: &RunLog,
    opts: &ReportOptions,
    model: &RobotModel,
    out_dir: &Path,
) -> Result<ReportSummary, ReportError> {
    std::thread::scope(|sc| {
        // (Already packing, or packed, when `generate` read the log.)
        sc.spawn(crate::view::assets::inline_modules);
        let vehicle = super::cueing::vehicle_of(log);
        write_report(log, vehicle.as_ref(), opts, model, out_dir)
    })
}

/// [`generate_from_log`] with the vehicle's columns of a cued run, the
/// replay's scripts packing meanwhile.
fn write_report(
    log: &RunLog,
    vehicle: Option<&VehicleColumns>,
    opts: &ReportOptions,
    model: &RobotModel,
    out_dir: &Path,
) -> Result<ReportSummary, ReportError> {
    let mut a = analyse(log, opts, model)?;
    if let Some(v) = vehicle {
        add_cueing(&mut a, v)?;
    }
    std::fs::create_dir_all(out_dir).map_err(|e| ReportError::write(out_dir, e))?;
    let mut figures = figures(&a);
    mark_time_plots(&mut figures, &log.markers);
    // Figures are independent and of uneven cost: two threads take the
    // next one not yet drawn until none is left.
    let next = std::sync::atomic::AtomicUsize::new(0);
    let render_some = || -> Vec<(usize, Result<Drawn, ReportError>)> {
        let mut done = Vec::new();
        loop {
            let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let Some(f) = figures.get(i) else {
                return done;
            };
            let r = f.render(out_dir).map_err(|error| ReportError::Figure {
                path: out_dir.join(&f.name),
                error,
            });
            done.push((i, r));
        }
    };
    let mut drawn_in_any_order = std::thread::scope(|sc| {
        let h = sc.spawn(render_some);
        let mut r = render_some();
        match h.join() {
            Ok(rest) => r.extend(rest),
            Err(_) => r.push((
                0,
                Err(ReportError::write(out_dir, "a drawing thread panicked")),
            )),
        }
        r
    });
    drawn_in_any_order.sort_by_key(|(i, r)| (*i, r.is_ok()));
    let mut results = drawn_in_any_order.into_iter().map(|(_, r)| r);
    let mut images = Vec::new();
    let mut drawn = Vec::new();
    for f in &figures {
        let d = results
            .next()
            .unwrap_or_else(|| Err(ReportError::write(out_dir, "a figure was not drawn")))?;
        images.push(d.png.clone());
        images.push(d.svg.clone());
        drawn.push((f.title.clone(), d));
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
        cut_note: log.cut_note(),
        markers: log.markers.clone(),
    })
}

/// The cueing section of a cued run, `vehicle` its `veh_*` columns: the
/// estimate low-passed at the acceleration cutoff before it is
/// differentiated twice.
fn add_cueing(a: &mut Analysis, vehicle: &VehicleColumns) -> Result<(), ReportError> {
    let cutoff = a.opts.accel_cutoff_hz.min(a.opts.cutoff_hz);
    if let Some(c) = super::cueing::analyse(
        &a.log.t,
        &a.estimate,
        &a.tracked,
        vehicle,
        a.opts.order,
        cutoff,
    )? {
        a.metrics.cueing = Some(c.metrics);
        a.cueing = Some(c.traces);
    }
    Ok(())
}

/// Markers as labelled dashed vertical lines on every panel whose x axis
/// is the log's time (labels only while there are few enough to read).
fn mark_time_plots(figures: &mut [Figure], markers: &[(f64, String)]) {
    const LABELLED: usize = 12;
    for p in figures
        .iter_mut()
        .flat_map(|f| f.panels.iter_mut())
        .filter(|p| p.time_axis)
    {
        for (t, text) in markers {
            p.rules.push(Rule {
                vertical: true,
                value: *t,
                label: if markers.len() <= LABELLED {
                    text.chars().take(40).collect()
                } else {
                    String::new()
                },
                color: colors::REDDISH_PURPLE,
            });
        }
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

    // What the occupant would feel, vehicle against platform
    out.extend(cueing_figures(a));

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
        super::plot::TIME_LABEL,
        &format!("{} ({u})", metrics::AXES[k]),
        series,
    );
    p.note = note;
    let err: Vec<f64> = (j0..j1)
        .map(|i| metrics::axis_error(k, a.estimate[k][i], log.target[k][i]))
        .collect();
    let mut e = Panel::lines(
        &format!("error, RMSE {:.3} {u} over the segment", v.rmse[k]),
        super::plot::TIME_LABEL,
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

/// In a cued run's report, the vehicle's and the platform's specific force
/// and angular velocity per axis: perceived (through the otolith and canal
/// models), and raw.
fn cueing_figures(a: &Analysis) -> Vec<Figure> {
    let (Some(c), Some(m)) = (&a.cueing, &a.metrics.cueing) else {
        return Vec::new();
    };
    let labels = ["specific force", "angular velocity"];
    let figure = |perceived: bool| {
        let (v, p) = if perceived {
            (&c.felt_vehicle, &c.felt_platform)
        } else {
            (&c.vehicle, &c.platform)
        };
        let mut panels = Vec::new();
        for axis in 0..3 {
            for (g, label) in labels.iter().enumerate() {
                let k = 3 * g + axis;
                let fig = if perceived {
                    &m.perceived[k]
                } else {
                    &m.raw[k]
                };
                panels.push(a.time_panel(
                    &format!(
                        "{} {}: {}",
                        label,
                        super::cueing::CHANNELS[k],
                        if fig.correlation.is_finite() {
                            format!(
                                "correlation {:.2}, delay {} ms",
                                fig.correlation,
                                (fig.delay_s * 1e3).round()
                            )
                        } else {
                            "one of the two does not move".into()
                        }
                    ),
                    &format!("{} ({})", label, super::cueing::UNITS[k]),
                    vec![
                        Series::time("vehicle", colors::TARGET, &c.t, &v[k]).width(2),
                        Series::time("platform", colors::ESTIMATE, &c.t, &p[k])
                            .dashed()
                            .width(2),
                    ],
                ));
            }
        }
        Figure {
            name: if perceived {
                "cueing_perceived"
            } else {
                "cueing_raw"
            }
            .into(),
            title: format!(
                "What the occupant would feel{}: vehicle (solid), platform (dashed), at the head",
                if perceived {
                    " (otolith and canal models)"
                } else {
                    ", raw"
                }
            ),
            rows: 3,
            cols: 2,
            size: (1400, 1050),
            panels,
        }
    };
    vec![figure(true), figure(false)]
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

#[cfg(test)]
mod marker_tests {
    use super::*;

    #[test]
    fn markers_are_drawn_on_the_time_plots_only() {
        let time = Panel::lines("z", super::super::plot::TIME_LABEL, "mm", Vec::new());
        let freq = Panel::lines("gain", "frequency (Hz)", "dB", Vec::new());
        let mut figs = vec![Figure {
            name: "f".into(),
            title: "f".into(),
            rows: 1,
            cols: 2,
            size: (800, 400),
            panels: vec![time, freq],
        }];
        mark_time_plots(
            &mut figs,
            &[(1.25, "stimulus".into()), (3.5, "response".into())],
        );
        let rules = &figs[0].panels[0].rules;
        assert_eq!(rules.len(), 2);
        assert!(rules[0].vertical);
        assert_eq!(
            (rules[0].value, rules[0].label.as_str()),
            (1.25, "stimulus")
        );
        assert!(figs[0].panels[1].rules.is_empty());
    }
}

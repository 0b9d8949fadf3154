//! The report documents: `report.md` (tables, images linked beside it) and
//! `report.html` (one self-contained page: the same tables, the PNGs inline
//! as base64 data URIs, no scripts, no external resources).

use super::analysis::Analysis;
use super::cueing::{AxisFigures, CueingMetrics};
use super::error::ReportError;
use super::frequency::{Bandwidth, MIN_COHERENCE};
use super::metrics::{PoseErrors, Stats, AXES};
use super::plot::Drawn;
use crate::robot::{Leg, JOINT_NAMES};
use crate::verdict::Verdict;
use base64::Engine as _;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A table: header and rows of cell text.
#[derive(Clone, Debug, Default)]
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Table {
    fn new(header: &[&str]) -> Table {
        Table {
            header: header.iter().map(|s| s.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    fn row(&mut self, cells: Vec<String>) {
        self.rows.push(cells);
    }

    /// GitHub-flavoured Markdown.
    pub fn to_markdown(&self) -> String {
        let esc = |s: &str| s.replace('|', "\\|");
        let mut s = String::new();
        let _ = writeln!(
            s,
            "| {} |",
            self.header
                .iter()
                .map(|h| esc(h))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        let _ = writeln!(
            s,
            "|{}|",
            self.header
                .iter()
                .enumerate()
                .map(|(i, _)| if i == 0 { "---" } else { "---:" })
                .collect::<Vec<_>>()
                .join("|")
        );
        for r in &self.rows {
            let _ = writeln!(
                s,
                "| {} |",
                r.iter().map(|c| esc(c)).collect::<Vec<_>>().join(" | ")
            );
        }
        s
    }

    /// An HTML `<table>`.
    pub fn to_html(&self) -> String {
        let mut s = String::from("<table>\n<thead><tr>");
        for h in &self.header {
            let _ = write!(s, "<th>{}</th>", html_escape(h));
        }
        s.push_str("</tr></thead>\n<tbody>\n");
        for r in &self.rows {
            s.push_str("<tr>");
            for c in r {
                let _ = write!(s, "<td>{}</td>", html_escape(c));
            }
            s.push_str("</tr>\n");
        }
        s.push_str("</tbody>\n</table>\n");
        s
    }
}

/// Escape text for HTML.
pub fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn f(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "–".to_string()
    }
}

fn pose_row(name: String, span: String, e: &PoseErrors) -> Vec<String> {
    let r = e.rmse;
    vec![
        name,
        span,
        f(r[0], 3),
        f(r[1], 3),
        f(r[2], 3),
        f(e.mean_translation(), 3),
        f(r[3], 3),
        f(r[4], 3),
        f(r[5], 3),
        f(e.mean_rotation(), 3),
    ]
}

const POSE_HEADER: [&str; 10] = [
    "segment",
    "time (s)",
    "x (mm)",
    "y (mm)",
    "z (mm)",
    "mean (mm)",
    "roll (deg)",
    "pitch (deg)",
    "yaw (deg)",
    "mean (deg)",
];

/// Width and height of a PNG, from its header.
fn figure_size(png: &[u8]) -> (u32, u32) {
    let be = |i: usize| {
        png.get(i..i + 4)
            .map_or(0, |b| u32::from_be_bytes([b[0], b[1], b[2], b[3]]))
    };
    (be(16), be(20))
}

/// ` data-time-axes="…"`: the figure's PNG size and its time axes
/// (`[left, right, top, bottom, t0, t1]` in PNG pixels and s) for the
/// replay's player, which maps a click to a time and draws the replay's
/// time over the figure; "" when the figure has no time axis.
fn time_axes_attribute(d: &Drawn, (w, h): (u32, u32)) -> String {
    if d.time_axes.is_empty() || w == 0 || h == 0 {
        return String::new();
    }
    let mut s = format!(" data-time-axes=\"{{&quot;size&quot;:[{w},{h}],&quot;axes&quot;:[");
    for (i, a) in d.time_axes.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        let _ = write!(
            s,
            "[{},{},{},{},{:.6},{:.6}]",
            a.left, a.right, a.top, a.bottom, a.t0, a.t1
        );
    }
    s.push_str("]}\"");
    s
}

/// A section of the report: a heading, a paragraph and tables.
struct Section {
    title: String,
    text: String,
    tables: Vec<Table>,
}

fn sections(a: &Analysis) -> Vec<Section> {
    let m = &a.metrics;
    let log = a.log;
    let mut out = Vec::new();

    // Tracking error
    let mut t = Table::new(&POSE_HEADER);
    t.row(pose_row(
        "whole run".into(),
        format!("{}–{}", f(log.t[0], 3), f(log.t[log.len() - 1], 3)),
        &m.whole,
    ));
    for s in &m.segments {
        t.row(pose_row(
            s.name.clone(),
            format!("{}–{}", f(s.t0, 3), f(s.t1, 3)),
            &s.errors,
        ));
    }
    let mut text = "RMSE between the target pose and the estimate (unfiltered), relative to \
                    home; means of the three translations and of the three rotations."
        .to_string();
    if let Some((r, which)) = &m.own_segment {
        let e = PoseErrors {
            rmse: *r,
            samples: 0,
        };
        let mut row = pose_row("each axis in its own segment".into(), "".into(), &e);
        let (mt, mr) = (mean_finite(&r[0..3]), mean_finite(&r[3..6]));
        row[5] = f(mt, 3);
        row[9] = f(mr, 3);
        t.row(row);
        let _ = write!(
            text,
            " The last row takes each axis over the segment where its target moves most \
             (the paper's B1 table): {}.",
            (0..6)
                .filter(|&k| !which[k].is_empty())
                .map(|k| format!("{} in “{}”", AXES[k], which[k]))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    out.push(Section {
        title: "Tracking error".into(),
        text,
        tables: vec![t],
    });

    if let (Some(et), Some(tt)) = (&m.estimate_vs_true, &m.target_vs_true) {
        let mut t = Table::new(&POSE_HEADER);
        t.rows
            .push(pose_row("estimate vs true".into(), "whole run".into(), et));
        t.rows
            .push(pose_row("target vs true".into(), "whole run".into(), tt));
        t.header[0] = "comparison".into();
        out.push(Section {
            title: "Estimate and target against the true pose".into(),
            text: "RMSE against the simulator's true platform pose: how good the estimator \
                   is, and how well the platform really followed."
                .into(),
            tables: vec![t],
        });
    }

    // Lag
    let mut t = Table::new(&["axis", "lag (ms)", "lag (samples)"]);
    for k in 0..6 {
        if let Some(l) = m.lag.per_axis[k] {
            t.row(vec![
                AXES[k].into(),
                f(l * 1e3, 1),
                format!("{}", (l / a.dt).round()),
            ]);
        }
    }
    let text = match m.lag.max {
        Some((k, l)) => format!(
            "Delay of the estimate behind the target that maximises their cross-correlation, \
             searched within ±{} ms, for the axes that move. Largest: {} ms ({}).",
            f(m.lag.window * 1e3, 0),
            f(l * 1e3, 1),
            AXES[k]
        ),
        None => "No axis of the target moves: no tracking lag to measure.".into(),
    };
    out.push(Section {
        title: "Tracking lag".into(),
        text,
        tables: if t.rows.is_empty() { vec![] } else { vec![t] },
    });

    // Joints
    let mut t = Table::new(&["leg", "HAA (deg)", "HFE (deg)", "KFE (deg)", "mean (deg)"]);
    for leg in Leg::ALL {
        let j = 3 * leg.index();
        let r = &m.joint_rmse_deg[j..j + 3];
        t.row(vec![
            leg.name().into(),
            f(r[0], 3),
            f(r[1], 3),
            f(r[2], 3),
            f(mean_finite(r), 3),
        ]);
    }
    out.push(Section {
        title: "Joint-angle error".into(),
        text: "RMSE between the joint references sent and the measured joint angles \
               (robot leg names; the paper's hip, upper and lower joints are HAA, HFE, KFE)."
            .into(),
        tables: vec![t],
    });

    // Currents
    let c = &m.currents;
    let mut t = match &m.feedforward {
        Some(_) => Table::new(&[
            "joint",
            "peak |i| (A)",
            "RMS (A)",
            "time at limit (s)",
            "peak |i_ff| (A)",
            "RMS i_ff (A)",
        ]),
        None => Table::new(&["joint", "peak |i| (A)", "RMS (A)", "time at limit (s)"]),
    };
    for j in 0..JOINT_NAMES.len() {
        let mut row = vec![
            JOINT_NAMES[j].into(),
            f(c.peak[j], 3),
            f(c.rms[j], 3),
            f(c.time_at_limit[j], 3),
        ];
        if let Some(ff) = &m.feedforward {
            row.push(f(ff.peak[j], 3));
            row.push(f(ff.rms[j], 3));
        }
        t.row(row);
    }
    out.push(Section {
        title: "Motor currents".into(),
        text: format!(
            "Current limit {} A (robot description); time at the limit counts samples with \
             |i| within 0.1 % of it. The saturation flag was set for {} s.{}",
            c.limit,
            f(c.saturated_flag_time, 3),
            match &m.feedforward {
                Some(ff) => {
                    let sum = |v: &[f64; 12]| v.iter().map(|x| x * x).sum::<f64>();
                    let share = (sum(&ff.rms) / sum(&c.rms).max(f64::MIN_POSITIVE)).sqrt();
                    let peak = ff.peak.iter().fold(0.0f64, |a, b| a.max(*b));
                    format!(
                        " The feed-forward current i_ff (the model's share, sent with the \
                         PD references) peaked at {} A ({} % of the limit); its RMS is {} % \
                         of the RMS current.",
                        f(peak, 3),
                        f(100.0 * peak / c.limit, 1),
                        f(100.0 * share, 1)
                    )
                }
                None => String::new(),
            }
        ),
        tables: vec![t],
    });

    // Predicted beside measured currents
    let pc = &m.predicted_currents;
    let mut t = Table::new(&[
        "joint",
        "peak predicted (A)",
        "peak measured (A)",
        "peak difference (A)",
        "peak difference (%)",
        "RMS predicted (A)",
        "RMS measured (A)",
        "RMS of the difference (A)",
    ]);
    let dpeak = pc.peak_difference();
    for j in 0..JOINT_NAMES.len() {
        t.row(vec![
            JOINT_NAMES[j].into(),
            f(pc.predicted_peak[j], 3),
            f(pc.measured_peak[j], 3),
            f(dpeak[j], 3),
            f(100.0 * dpeak[j] / pc.measured_peak[j], 1),
            f(pc.predicted_rms[j], 3),
            f(pc.measured_rms[j], 3),
            f(pc.difference_rms[j], 3),
        ]);
    }
    let w = pc.worst();
    out.push(Section {
        title: "Predicted and measured currents".into(),
        text: format!(
            "{} Over {} rows (safe mode and faults left out). The prediction differs most on {}: \
             RMS difference {} A, peak {} A predicted against {} A measured. A feed-forward \
             that tracks well carries most of the current, so a large difference points at \
             the model (payload, friction, rotor inertia) or at tracking errors the PD corrects.",
            pc.source.describe(),
            pc.rows,
            JOINT_NAMES[w],
            f(pc.difference_rms[w], 3),
            f(pc.predicted_peak[w], 3),
            f(pc.measured_peak[w], 3)
        ),
        tables: vec![t],
    });

    // Motion
    let mut t = Table::new(&["quantity", "value"]);
    t.row(vec!["peak speed (m/s)".into(), f(m.peak_speed, 4)]);
    t.row(vec![
        "peak acceleration (m/s²)".into(),
        f(m.peak_acceleration, 3),
    ]);
    t.row(vec![
        "peak acceleration (g)".into(),
        f(m.peak_acceleration / 9.80665, 3),
    ]);
    t.row(vec![
        "peak angular speed (rad/s)".into(),
        f(m.peak_angular_speed, 3),
    ]);
    t.row(vec![
        "peak angular acceleration (rad/s²)".into(),
        f(m.peak_angular_acceleration, 2),
    ]);
    if let Some((v, acc)) = m.engine_peaks {
        t.row(vec![
            "engine's own motion (approach, stops): peak speed (m/s)".into(),
            f(v, 4),
        ]);
        t.row(vec![
            "engine's own motion: peak acceleration (g)".into(),
            f(acc / 9.80665, 3),
        ]);
    }
    if let Some((fr, gr)) = &m.imu_rms_difference {
        for k in 0..3 {
            t.row(vec![
                format!(
                    "IMU specific force {} − predicted, RMS (m/s²)",
                    ["x", "y", "z"][k]
                ),
                f(fr[k], 4),
            ]);
        }
        for k in 0..3 {
            t.row(vec![
                format!("IMU gyro {} − predicted, RMS (rad/s)", ["x", "y", "z"][k]),
                f(gr[k], 4),
            ]);
        }
    }
    out.push(Section {
        title: "Motion".into(),
        text: format!(
            "From the estimate low-passed forward and backward (Butterworth, order {}, \
             cutoff {} Hz, sample rate {} Hz from the log's time column); accelerations \
             from the velocities low-passed again at {} Hz (a second derivative amplifies \
             noise as f²). Peaks over the rows where the platform tracks the script: \
             the engine's own motion (approach to the start, stops, holds) apart.",
            a.filter.order,
            a.filter.cutoff_hz,
            f(a.filter.sample_rate_hz, 3),
            a.opts.accel_cutoff_hz.min(a.opts.cutoff_hz)
        ),
        tables: vec![t],
    });

    // Frequency response
    if !m.frequency.is_empty() {
        let mut t = Table::new(&[
            "segment",
            "axis",
            "output",
            "band (Hz)",
            "mean γ²",
            "−3 dB bandwidth (Hz)",
            "resonance f_n (Hz)",
            "ζ",
            "peak gain (dB)",
        ]);
        for r in &m.frequency {
            for o in std::iter::once(&r.estimate).chain(r.imu.as_ref()) {
                let ft = &o.features;
                let bw = match ft.bandwidth {
                    Some(Bandwidth::At(v)) => f(v, 2),
                    Some(Bandwidth::Above(v)) => format!("> {}", f(v, 2)),
                    Some(Bandwidth::Below(v)) => format!("< {}", f(v, 2)),
                    None => "–".into(),
                };
                let (fnat, zeta, peak) = match &ft.resonance {
                    Some(res) => (
                        f(res.f_n, 3),
                        f(res.zeta, 3),
                        f(20.0 * res.peak_gain.log10(), 1),
                    ),
                    None => ("–".into(), "–".into(), "–".into()),
                };
                t.row(vec![
                    r.segment.clone(),
                    AXES[r.axis].into(),
                    o.name.clone(),
                    format!("{}–{}", f(r.f[0], 2), f(r.f[r.f.len() - 1], 2)),
                    f(ft.mean_coherence, 3),
                    bw,
                    fnat,
                    zeta,
                    peak,
                ]);
            }
        }
        out.push(Section {
            title: "Frequency response".into(),
            text: format!(
                "Per axis of each segment whose target has broadband excitation (a sweep, a \
                 multisine, steps), the transfer function from the target to the estimate \
                 (and to the IMU: target acceleration or rate against specific force or gyro, \
                 1 = perfect tracking): H1 = S_xy / S_xx with Welch averaging (Hann windows, \
                 50 % overlap), coherence γ². Bandwidth: where the gain first falls below \
                 −3 dB; resonance: the gain's peak, with natural frequency and damping from a \
                 second-order fit around it. Only bins with γ² ≥ {} count.",
                MIN_COHERENCE
            ),
            tables: vec![t],
        });
    }

    if let Some(c) = &m.cueing {
        out.push(cueing_section(c));
    }

    // Timing
    let tm = &m.timing;
    let mut t = Table::new(&["quantity", "mean", "p50", "p99", "p99.9", "max"]);
    let stat_row = |name: &str, s: &Stats| {
        vec![
            name.to_string(),
            f(s.mean, 1),
            f(s.p50, 1),
            f(s.p99, 1),
            f(s.p999, 1),
            f(s.max, 1),
        ]
    };
    t.row(stat_row("period error (µs)", &tm.period_error_us));
    t.row(stat_row("compute time (µs)", &tm.compute_us));
    t.row(stat_row("fit residual (mm)", &m.residual_mm));
    let mut flags = Table::new(&["flag", "ticks", "time (s)"]);
    for (name, count) in &tm.flag_counts {
        if *count > 0 {
            flags.row(vec![
                name.to_string(),
                count.to_string(),
                f(*count as f64 * a.dt, 3),
            ]);
        }
    }
    let mut tables = vec![t];
    let mut text = format!(
        "{} ticks at {} ms ({} s).",
        log.len(),
        f(tm.period * 1e3, 3),
        f(log.duration(), 3)
    );
    if flags.rows.is_empty() {
        text.push_str(" No flag was raised.");
    } else {
        tables.push(flags);
    }
    out.push(Section {
        title: "Loop timing and flags".into(),
        text,
        tables,
    });
    if !log.markers.is_empty() {
        let mut t = Table::new(&["t (s)", "marker"]);
        for (time, text) in &log.markers {
            t.row(vec![f(*time, 3), text.clone()]);
        }
        out.push(Section {
            title: "Markers".into(),
            text: format!(
                "{} markers other programs wrote into the log (the `marker` column), at the tick they arrived; the time plots draw them as dashed lines.",
                log.markers.len()
            ),
            tables: vec![t],
        });
    }
    out
}

/// What the occupant would feel: per axis, vehicle against platform,
/// perceived and raw; rotation felt alone, workspace and tilt rate.
fn cueing_section(c: &CueingMetrics) -> Section {
    use super::cueing::{CHANNELS, UNITS};
    let axis_table = |figs: &[AxisFigures; 6]| {
        let mut t = Table::new(&[
            "axis",
            "unit",
            "RMSE",
            "correlation",
            "delay (ms)",
            "scale",
            "false cues",
            "false cues (% of time)",
        ]);
        for k in 0..6 {
            let a = &figs[k];
            t.row(vec![
                CHANNELS[k].into(),
                UNITS[k].into(),
                f(a.rmse, 3),
                f(a.correlation, 3),
                f(a.delay_s * 1e3, 0),
                f(a.scale, 3),
                a.false_cues.to_string(),
                f(100.0 * a.false_share, 1),
            ]);
        }
        t
    };
    let mut perceived = axis_table(&c.perceived);
    perceived.header[0] = "perceived".into();
    let mut raw = axis_table(&c.raw);
    raw.header[0] = "raw".into();
    let mut room = Table::new(&["axis", "peak", "limit", "used (%)"]);
    let used = c.workspace_use();
    let (tr, rot) = (c.workspace.translation_mm, c.workspace.rotation_deg);
    for k in 0..6 {
        let (limit, unit) = if k < 3 {
            (tr[k], "mm")
        } else {
            (rot[k - 3], "deg")
        };
        room.row(vec![
            AXES[k].into(),
            format!("{} {unit}", f(c.peak[k], 2)),
            format!("±{} {unit}", f(limit, 0)),
            f(100.0 * used[k], 1),
        ]);
    }
    let mut tilt = Table::new(&["quantity", "value"]);
    tilt.row(vec![
        "largest roll or pitch rate (deg/s)".into(),
        f(c.tilt_rate_max_deg_s, 2),
    ]);
    tilt.row(vec![
        format!(
            "time above the {} deg/s tilt-rate limit by more than {} % (s)",
            f(c.tilt_rate_limit_deg_s, 1),
            f(100.0 * super::cueing::TILT_RATE_MARGIN, 0)
        ),
        f(c.tilt_rate_over_s, 2),
    ]);
    tilt.row(vec![
        "roll or pitch rotation felt that the vehicle has not (updates)".into(),
        c.rotation_felt_alone.to_string(),
    ]);
    tilt.row(vec![
        "… share of the time (%)".into(),
        f(100.0 * c.rotation_felt_alone_share, 1),
    ]);
    let th = c.thresholds;
    let o = ::cueing::vestibular::OtolithParams::default();
    let cn = ::cueing::vestibular::CanalParams::default();
    Section {
        title: "What the occupant would feel".into(),
        text: format!(
            "The vehicle's motion the cue took (the log's veh_* columns) against the \
             platform's, at the occupant's head (the platform's centre, where the cue renders \
             it), vehicle frame (x forward, y left, z up), over {}–{} s: from the first \
             vehicle sample, the rows where the platform tracks the script. The platform's \
             specific force f = Rᵀ(a − g) and angular velocity come from the estimated pose, \
             low-passed forward and backward (Butterworth, order {}, cutoff {} Hz: a second \
             derivative amplifies noise as f²) and differentiated twice at {} Hz. Perceived: \
             through the otolith (K {}, τa {} s, τL {} s, τS {} s) and canal (τ1 {} s, \
             adaptation {} s) models. Delay: the lag of the cross-correlation's peak, the \
             platform behind positive; scale: the platform's regression gain on the vehicle \
             (1 = full scale). A false cue is an update where the platform's cue is above the \
             threshold ({}, {}, {} m/s²; {}, {}, {} deg/s) and opposite the vehicle's (or, \
             while the vehicle's is below it, opposite its last cue); f_z from 1 g. The \
             workspace is the cue's default; the tilt rate counts the rotation channel's \
             roll and pitch too.",
            f(c.t0, 3),
            f(c.t1, 3),
            c.filter_order,
            f(c.filter_cutoff_hz, 1),
            f(c.rate_hz, 0),
            o.k,
            o.tau_a,
            o.tau_l,
            o.tau_s,
            cn.tau_1,
            cn.tau_a,
            th[0],
            th[1],
            th[2],
            f(th[3].to_degrees(), 1),
            f(th[4].to_degrees(), 1),
            f(th[5].to_degrees(), 1),
        ),
        tables: vec![perceived, raw, room, tilt],
    }
}

fn mean_finite(v: &[f64]) -> f64 {
    let w: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if w.is_empty() {
        f64::NAN
    } else {
        w.iter().sum::<f64>() / w.len() as f64
    }
}

fn intro(a: &Analysis) -> Vec<(String, String)> {
    let mut info = vec![("log".into(), a.log.source.clone())];
    if let Some(note) = a.log.cut_note() {
        info.push(("cut short".into(), note));
    }
    info.extend([
        (
            "rows".into(),
            format!(
                "{} ({} s at {} Hz)",
                a.log.len(),
                f(a.log.duration(), 3),
                f(1.0 / a.dt, 1)
            ),
        ),
        (
            "estimate".into(),
            if a.estimator == a.opts.estimator {
                format!("{} — {}", a.estimator.name(), a.estimator.describe())
            } else {
                format!(
                    "{} — {} (the log's estimate has empty rows)",
                    a.estimator.name(),
                    a.estimator.describe()
                )
            },
        ),
        (
            "true pose".into(),
            if a.log.true_pose.is_some() {
                "yes (simulator)"
            } else {
                "no"
            }
            .into(),
        ),
        (
            "IMU".into(),
            if a.log.imu.is_some() { "yes" } else { "no" }.into(),
        ),
        ("robot".into(), a.model.name.clone()),
    ]);
    info
}

const VERDICT_TEXT: &str = "One line per labelled segment, over the rows where the platform \
     tracks the script: the RMS error vector over the motion's amplitude (translations and \
     rotations apart) and the share of time at the current limit, against `[limits] \
     tracking_warn` and `tracking_fail` of the robot description. `mpscript run` prints the \
     same lines and exits with 3 when a segment failed.";

/// `(grade, rest of the line)` per segment of the verdict.
fn verdict_lines(v: &Verdict) -> Vec<(&'static str, String)> {
    v.segments
        .iter()
        .map(|s| {
            (
                s.grade.name(),
                format!(
                    "{} ({}–{} s): {}",
                    s.name,
                    f(s.t0, 3),
                    f(s.t1, 3),
                    s.reason()
                ),
            )
        })
        .collect()
}

/// Write `report.md` and `report.html` into `dir`; `images` are the
/// figures' titles and what was drawn (PNG and SVG in `dir`, time axes).
pub(crate) fn write(
    a: &Analysis,
    images: &[(String, Drawn)],
    dir: &Path,
) -> Result<(PathBuf, PathBuf), ReportError> {
    let secs = sections(a);
    let info = intro(a);

    let mut md = String::from("# Run report\n\n");
    for (k, v) in &info {
        let _ = writeln!(md, "- **{k}**: {v}");
    }
    md.push('\n');
    for s in &secs {
        let _ = writeln!(md, "## {}\n\n{}\n", s.title, s.text);
        for t in &s.tables {
            md.push_str(&t.to_markdown());
            md.push('\n');
        }
    }
    md.push_str("## Figures\n\n");
    for (title, d) in images {
        let file = d.png.file_name().unwrap_or_default().to_string_lossy();
        let svg = file.replace(".png", ".svg");
        let _ = writeln!(md, "### {title}\n\n![{title}]({file})\n\n([SVG]({svg}))\n");
    }

    let verdict = verdict_lines(&a.metrics.verdict);
    md.push_str("## Verdict\n\n");
    md.push_str(VERDICT_TEXT);
    md.push_str("\n\n");
    for (grade, line) in &verdict {
        let _ = writeln!(md, "- **{grade}** {line}");
    }

    let mut html = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>Run report</title>\n<style>\n\
         body{font-family:'DejaVu Sans',Arial,sans-serif;margin:2em auto;max-width:1450px;color:#222;padding:0 1em}\n\
         table{border-collapse:collapse;margin:0.6em 0 1.4em}\n\
         th,td{border:1px solid #ccc;padding:0.25em 0.7em;text-align:right}\n\
         th:first-child,td:first-child{text-align:left}\n\
         thead{background:#f0f3f7}\n\
         img{max-width:100%;border:1px solid #ddd;display:block}\n\
         .mp-figure{position:relative;display:inline-block;max-width:100%}\n\
         .mp-figure img[data-time-axes]{cursor:crosshair}\n\
         .mp-mark{position:absolute;width:0;border-left:1px solid #d55e00;pointer-events:none}\n\
         dt{font-weight:bold;float:left;width:7em}dd{margin-left:8em}\n\
         ul.verdict li.good b{color:#009e73}ul.verdict li.degraded b{color:#e69f00}ul.verdict li.failed b{color:#d55e00}\n\
         </style>\n</head>\n<body>\n<h1>Run report</h1>\n<dl>\n",
    );
    for (k, v) in &info {
        let _ = writeln!(
            html,
            "<dt>{}</dt><dd>{}</dd>",
            html_escape(k),
            html_escape(v)
        );
    }
    html.push_str("</dl>\n");
    for s in &secs {
        let _ = writeln!(
            html,
            "<h2>{}</h2>\n<p>{}</p>",
            html_escape(&s.title),
            html_escape(&s.text)
        );
        for t in &s.tables {
            html.push_str(&t.to_html());
        }
    }
    html.push_str(&super::replay::section(a));
    html.push_str("<h2>Figures</h2>\n");
    for (title, d) in images {
        let bytes = std::fs::read(&d.png).map_err(|e| ReportError::write(&d.png, e))?;
        let b64 = base64::engine::general_purpose::STANDARD.encode(&bytes);
        let _ = writeln!(
            html,
            "<h3>{t}</h3>\n<div class=\"mp-figure\"><img alt=\"{t}\"{axes} src=\"data:image/png;base64,{b64}\"></div>",
            t = html_escape(title),
            axes = time_axes_attribute(d, figure_size(&bytes))
        );
    }
    let _ = writeln!(
        html,
        "<h2>Verdict</h2>\n<p>{}</p>\n<ul class=\"verdict\">",
        html_escape(VERDICT_TEXT)
    );
    for (grade, line) in &verdict {
        let _ = writeln!(
            html,
            "<li class=\"{grade}\"><b>{grade}</b> {}</li>",
            html_escape(line)
        );
    }
    html.push_str("</ul>\n</body>\n</html>\n");

    let md_path = dir.join("report.md");
    let html_path = dir.join("report.html");
    std::fs::write(&md_path, md).map_err(|e| ReportError::write(&md_path, e))?;
    std::fs::write(&html_path, html).map_err(|e| ReportError::write(&html_path, e))?;
    Ok((md_path, html_path))
}

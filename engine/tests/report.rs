//! End-to-end tests of the report on synthetic logs with known content:
//! the tables report the known error and lag, the filter matches scipy, the
//! figures are real pictures and the HTML page renders in a browser.

#![allow(clippy::needless_range_loop)] // parallel per-axis arrays

use engine::log::read::LogError;
use engine::pose::Pose;
use engine::report::smooth::LowPass;
use engine::report::synth::SyntheticLog;
use engine::report::{generate, Estimator, ReportError, ReportOptions};
use engine::robot::RobotModel;
use std::f64::consts::PI;
use std::path::Path;

const DT: f64 = 0.001;

/// A B1-like log: 1 s at home, 2 s of x sine (label "x sine"), 0.5 s home,
/// 2 s of y sine ("y sine"), 0.5 s home, 2 s of roll sine ("roll sine").
/// The estimate is the target + 1 mm in x everywhere, and the y and roll
/// sines delayed by `lag` samples.
fn b1_like(lag: usize) -> SyntheticLog {
    let n = 8000;
    let mut s = SyntheticLog::still(n, DT);
    s.has_true = true;
    let w = 2.0 * PI * 2.0;
    let seg = |i: usize, a: usize, b: usize| i >= a && i < b;
    for i in 0..n {
        let t = s.t[i];
        let td = t - lag as f64 * DT;
        if seg(i, 1000, 3000) {
            s.labels[i] = "x sine".into();
            s.target[0][i] = 20.0 * (w * (t - 1.0)).sin();
        }
        if seg(i, 3500, 5500) {
            s.labels[i] = "y sine".into();
            s.target[1][i] = 20.0 * (w * (t - 3.5)).sin();
        }
        if seg(i, 5500 + lag, 5500 + lag + 2000) {
            s.estimate[1][i] = 20.0 * (w * (td - 3.5)).sin();
        }
        if seg(i, 6000, 8000) {
            s.labels[i] = "roll sine".into();
            s.target[3][i] = 10.0 * (w * (t - 6.0)).sin();
        }
        if seg(i, 6000 + lag, 8000) {
            s.estimate[3][i] = 10.0 * (w * (td - 6.0)).sin();
        }
        s.estimate[0][i] = s.target[0][i] + 1.0;
        if !seg(i, 3500, 8000) {
            s.estimate[1][i] = s.target[1][i];
        }
        for k in 0..6 {
            s.true_pose[k][i] = s.target[k][i];
        }
        s.current[4][i] = 3.0 * (w * t).sin();
        s.compute_us[i] = 20.0 + (i % 7) as f64;
        s.period_error_us[i] = (i % 11) as f64;
    }
    // the y estimate: delayed copy of the y target
    for i in 0..n {
        s.estimate[1][i] = if i >= lag { s.target[1][i - lag] } else { 0.0 };
        s.estimate[3][i] = if i >= lag { s.target[3][i - lag] } else { 0.0 };
    }
    s
}

fn rms_of(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0);
    for x in v {
        s += x * x;
        n += 1;
    }
    (s / n as f64).sqrt()
}

#[test]
fn known_offset_and_lag_come_out_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let lag = 17;
    let s = b1_like(lag);
    let log = dir.path().join("b1.csv");
    s.write(&log).unwrap();
    let opts = ReportOptions {
        out_dir: Some(dir.path().join("out")),
        ..Default::default()
    };
    let r = generate(&log, &opts, &RobotModel::default_model()).unwrap();
    let m = &r.metrics;

    // x: 1 mm everywhere
    assert!((m.whole.rmse[0] - 1.0).abs() < 1e-9, "{}", m.whole.rmse[0]);
    assert_eq!(m.segments.len(), 3);
    assert_eq!(m.segments[0].name, "x sine");
    assert_eq!((m.segments[0].start, m.segments[0].end), (1000, 3000));
    for seg in &m.segments {
        assert!((seg.errors.rmse[0] - 1.0).abs() < 1e-9);
        assert!(seg.errors.rmse[2].abs() < 1e-12 && seg.errors.rmse[5].abs() < 1e-12);
    }
    assert!(m.segments[0].errors.rmse[1].abs() < 1e-12);
    // y and roll: the RMSE of a delayed copy, computed independently
    let ey = rms_of((3500..5500).map(|i| s.estimate[1][i] - s.target[1][i]));
    assert!((m.segments[1].errors.rmse[1] - ey).abs() < 1e-9);
    // the lag: exactly `lag` samples on y and roll
    assert!(
        (m.lag.per_axis[1].unwrap() - lag as f64 * DT).abs() < 1e-12,
        "{:?}",
        m.lag
    );
    assert!(
        (m.lag.per_axis[3].unwrap() - lag as f64 * DT).abs() < 1e-12,
        "{:?}",
        m.lag
    );
    assert!(m.lag.per_axis[0].unwrap().abs() < 1e-12);
    assert_eq!(m.lag.per_axis[2], None);
    // the paper's row: x over "x sine", y over "y sine", roll over "roll sine"
    let (own, which) = m.own_segment.clone().unwrap();
    assert_eq!(which[0], "x sine");
    assert_eq!(which[1], "y sine");
    assert_eq!(which[3], "roll sine");
    assert!((own[0] - 1.0).abs() < 1e-9);
    // true pose: the estimate is off by exactly the same
    assert!((m.estimate_vs_true.unwrap().rmse[0] - 1.0).abs() < 1e-9);
    assert!(m
        .target_vs_true
        .unwrap()
        .rmse
        .iter()
        .all(|v| v.abs() < 1e-12));
    // currents
    assert!((m.currents.peak[4] - 3.0).abs() < 1e-3);
    assert!((m.currents.rms[4] - 3.0 / 2f64.sqrt()).abs() < 1e-3);
    assert_eq!(m.timing.compute_us.max, 26.0);

    // the tables carry the numbers
    let md = std::fs::read_to_string(&r.markdown).unwrap();
    assert!(md.contains("| x sine | 1.000–2.999 | 1.000 |"), "{md}");
    assert!(
        md.contains(&format!("| y | {:.1} | {lag} |", lag as f64)),
        "{md}"
    );
    for img in &r.images {
        assert!(img.exists(), "{}", img.display());
    }
    let html = std::fs::read_to_string(&r.html).unwrap();
    assert!(html.contains("data:image/png;base64,"));
    assert!(!html.contains("src=\"http"));
}

#[test]
fn filter_matches_scipy_reference() {
    // engine/tests/data/filter_reference.csv, made by make_filter_reference.py (scipy 1.17.1)
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/filter_reference.csv");
    let text = std::fs::read_to_string(path).unwrap();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); 4];
    for line in text.lines().skip(1) {
        for (k, v) in line.split(',').enumerate() {
            cols[k].push(v.parse().unwrap());
        }
    }
    assert_eq!(cols[0].len(), 2000);
    for (k, (order, fc)) in [(2, 50.0), (4, 20.0), (3, 120.0)].into_iter().enumerate() {
        let lp = LowPass::new(order, fc, 1000.0).unwrap();
        let y = lp.apply(&cols[0]).unwrap();
        let worst = y
            .iter()
            .zip(&cols[k + 1])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 1e-10,
            "order {order} at {fc} Hz: worst difference {worst:e}"
        );
    }
}

#[test]
fn short_log_gets_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("short.csv");
    SyntheticLog::still(8, DT).write(&log).unwrap();
    let e = generate(
        &log,
        &ReportOptions::default(),
        &RobotModel::default_model(),
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            ReportError::Log(LogError::TooShort {
                rows: 8,
                need: 10,
                ..
            })
        ),
        "{e}"
    );
    let msg = e.to_string();
    assert!(
        msg.contains("8 rows") && msg.contains("record a longer run"),
        "{msg}"
    );
    // an impossible cutoff for 1 kHz
    SyntheticLog::still(100, DT).write(&log).unwrap();
    let opts = ReportOptions {
        cutoff_hz: 700.0,
        ..Default::default()
    };
    let e = generate(&log, &opts, &RobotModel::default_model()).unwrap_err();
    assert!(e.to_string().contains("--cutoff"), "{e}");
    // not a log at all
    std::fs::write(&log, "hello\nworld\n").unwrap();
    let e = generate(
        &log,
        &ReportOptions::default(),
        &RobotModel::default_model(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("not a run-log header"), "{e}");
}

fn decode_png(path: &Path) -> (u32, u32, Vec<u8>, png::ColorType) {
    let mut dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    // the figures are palette images: read them as RGB
    dec.set_transformations(png::Transformations::EXPAND);
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf, info.color_type)
}

/// Distinct colours, and the share of pixels that are not the background.
fn variety(buf: &[u8], channels: usize) -> (usize, f64) {
    let mut seen = std::collections::HashSet::new();
    let mut ink = 0usize;
    let px = buf.len() / channels;
    for p in buf.chunks(channels) {
        seen.insert(p[..3.min(channels)].to_vec());
        if p[..3.min(channels)].iter().any(|&c| c < 200) {
            ink += 1;
        }
    }
    (seen.len(), ink as f64 / px as f64)
}

fn circle_log() -> SyntheticLog {
    let n = 3000;
    let mut s = SyntheticLog::still(n, DT);
    s.has_imu = true;
    let w = 2.0 * PI * 2.0;
    for i in 0..n {
        let t = s.t[i];
        s.labels[i] = "circle".into();
        s.target[0][i] = 30.0 * (w * t).cos();
        s.target[1][i] = -30.0 * (w * t).sin();
        s.target[3][i] = 15.0 * (w * t).sin();
        s.target[4][i] = 15.0 * (w * t).cos();
        for k in 0..6 {
            s.estimate[k][i] = 0.95 * s.target[k][i] + 0.2;
        }
        s.imu[2][i] = 9.81;
        for j in 0..12 {
            s.q_ref[j][i] = 0.1 * (w * t + j as f64).sin();
            s.q[j][i] = 0.09 * (w * t + j as f64 - 0.1).sin();
            s.current[j][i] = 12.0 * (w * t + j as f64).sin().clamp(-0.8, 0.8) / 0.8;
        }
    }
    s
}

#[test]
fn figures_are_pictures_and_the_page_renders() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("circle.csv");
    circle_log().write(&log).unwrap();
    let r = generate(
        &log,
        &ReportOptions::default(),
        &RobotModel::default_model(),
    )
    .unwrap();
    assert_eq!(r.out_dir, dir.path().join("circle-report"));
    let names: Vec<String> = r
        .images
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    for want in [
        "joints_FR.png",
        "currents.png",
        "pose.png",
        "motion.png",
        "imu.png",
        "path.png",
        "worst_segment.png",
        "error_histograms.png",
        "pose.svg",
    ] {
        assert!(
            names.iter().any(|n| n == want),
            "{want} missing from {names:?}"
        );
    }
    for p in r.images.iter().filter(|p| p.extension().unwrap() == "png") {
        let (w, h, buf, ct) = decode_png(p);
        let expect = match p.file_stem().unwrap().to_str().unwrap() {
            "path" => (1400, 700),
            "currents" => (1400, 900),
            "error_histograms" | "worst_segment" => (1400, 800),
            "motion" => (1400, 1000),
            _ => (1400, 1050),
        };
        assert_eq!((w, h), expect, "{}", p.display());
        let channels = match ct {
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            other => panic!("unexpected colour type {other:?}"),
        };
        let (colours, ink) = variety(&buf, channels);
        assert!(colours > 50, "{}: only {colours} colours", p.display());
        assert!(ink > 0.01 && ink < 0.6, "{}: ink share {ink}", p.display());
    }
    let svg = std::fs::read_to_string(dir.path().join("circle-report/pose.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("<polyline") && svg.contains("time (s)"));
    // saturation: the clamped currents sit at the 12 A limit part of the time
    assert!(r.metrics.currents.time_at_limit[0] > 0.3);

    // the HTML page in a headless browser
    let chromium = Path::new("/usr/bin/chromium");
    let ready = if chromium.exists() {
        Ok(())
    } else {
        Err("/usr/bin/chromium is not installed (./test.sh installs it as root): the HTML page was not opened in a browser".to_string())
    };
    if testkit::prerequisite("figures_are_pictures_and_the_page_renders", ready).is_err() {
        return;
    }
    let shot = dir.path().join("shot.png");
    let profile = dir.path().join("profile");
    let out = std::process::Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            // WebGL for the replay's 3D scene, in software: without these
            // headless Chromium sometimes gives no WebGL context at all.
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--hide-scrollbars",
            "--enable-logging=stderr",
            "--window-size=1400,2400",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("file://{}", r.html.display()))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "chromium failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let log = String::from_utf8_lossy(&out.stderr);
    for bad in ["Uncaught", "Failed to load resource", "Not allowed to load"] {
        assert!(!log.contains(bad), "the page logged `{bad}`:\n{log}");
    }
    let (w, h, buf, ct) = decode_png(&shot);
    assert_eq!((w, h), (1400, 2400));
    let channels = if ct == png::ColorType::Rgba { 4 } else { 3 };
    let (colours, ink) = variety(&buf, channels);
    assert!(
        colours > 50 && ink > 0.01,
        "blank screenshot: {colours} colours, ink {ink}"
    );
}

/// Joints from inverse kinematics of the target + 1 mm in x: the estimators
/// recompute the pose from them.
fn joints_log(model: &RobotModel, tilt: bool) -> SyntheticLog {
    let n = 1500;
    let mut s = SyntheticLog::still(n, DT);
    let w = 2.0 * PI * 2.0;
    for i in 0..n {
        let t = s.t[i];
        let c = [
            10.0 * (w * t).sin(),
            5.0 * (w * t).cos(),
            3.0 * (w * t).sin(),
            if tilt { 4.0 * (w * t).sin() } else { 0.0 },
            if tilt { -3.0 * (w * t).cos() } else { 0.0 },
            if tilt { 2.0 * (w * t).sin() } else { 0.0 },
        ];
        let mut actual = c;
        actual[0] += 1.0;
        let q =
            engine::kinematics::inverse(model, &Pose::from_relative_mm_deg(&model.home, actual))
                .unwrap();
        for k in 0..6 {
            s.target[k][i] = c[k];
            s.estimate[k][i] = f64::NAN; // the engine's estimate is missing
        }
        s.residual_mm[i] = f64::NAN;
        for j in 0..12 {
            s.q[j][i] = q[j];
            s.q_ref[j][i] = q[j];
        }
    }
    s
}

#[test]
fn estimators_recompute_the_pose_from_the_joints() {
    let model = RobotModel::default_model();
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("joints.csv");
    joints_log(&model, true).write(&log).unwrap();
    // the log's estimate is empty: the report falls back to the rigid fit
    for est in [Estimator::Log, Estimator::Fit] {
        let opts = ReportOptions {
            estimator: est,
            out_dir: Some(dir.path().join(format!("out-{}", est.name()))),
            ..Default::default()
        };
        let r = generate(&log, &opts, &model).unwrap();
        assert_eq!(r.estimator, Estimator::Fit);
        let e = r.metrics.whole.rmse;
        assert!((e[0] - 1.0).abs() < 1e-9, "x {}", e[0]);
        assert!(e[1..].iter().all(|v| v.abs() < 1e-9), "{e:?}");
        assert!(r.metrics.residual_mm.max < 1e-9);
    }
    // the paper's method is exact without tilt
    joints_log(&model, false).write(&log).unwrap();
    let opts = ReportOptions {
        estimator: Estimator::Paper,
        out_dir: Some(dir.path().join("out-paper")),
        ..Default::default()
    };
    let r = generate(&log, &opts, &model).unwrap();
    assert_eq!(r.estimator, Estimator::Paper);
    let e = r.metrics.whole.rmse;
    assert!((e[0] - 1.0).abs() < 1e-9, "x {}", e[0]);
    assert!(e[1..].iter().all(|v| v.abs() < 1e-9), "{e:?}");
}

#[test]
fn filtered_sine_derivatives_match_analytic() {
    // The report's path: filter the estimate, then differentiate.
    use engine::report::derive::motion;
    let n = 4000;
    let (amp_mm, f) = (20.0, 2.0);
    let w = 2.0 * PI * f;
    let t: Vec<f64> = (0..n).map(|i| i as f64 * DT).collect();
    let lp = LowPass::new(2, 50.0, 1.0 / DT).unwrap();
    let mut pose: [Vec<f64>; 6] = std::array::from_fn(|_| vec![0.0; n]);
    pose[1] = lp
        .apply(&t.iter().map(|t| amp_mm * (w * t).sin()).collect::<Vec<_>>())
        .unwrap();
    pose[5] = lp
        .apply(&t.iter().map(|t| 10.0 * (w * t).sin()).collect::<Vec<_>>())
        .unwrap();
    let m = motion(&pose, DT);
    let (vmax, amax) = (amp_mm * 1e-3 * w, amp_mm * 1e-3 * w * w);
    let (wmax, almax) = (10f64.to_radians() * w, 10f64.to_radians() * w * w);
    for i in 200..n - 200 {
        let v = amp_mm * 1e-3 * w * (w * t[i]).cos();
        let a = -amp_mm * 1e-3 * w * w * (w * t[i]).sin();
        assert!((m.velocity[1][i] - v).abs() < 0.005 * vmax, "v at {i}");
        assert!((m.acceleration[1][i] - a).abs() < 0.005 * amax, "a at {i}");
        // yaw only: body rate about z is the yaw rate
        let wz = 10f64.to_radians() * w * (w * t[i]).cos();
        let az = -10f64.to_radians() * w * w * (w * t[i]).sin();
        assert!((m.omega_body[2][i] - wz).abs() < 0.005 * wmax, "ω at {i}");
        assert!((m.alpha_body[2][i] - az).abs() < 0.005 * almax, "α at {i}");
        assert!(m.omega_body[0][i].abs() < 1e-12 && m.velocity[0][i].abs() < 1e-12);
    }
}

/// A z chirp through a known second-order system (natural frequency 3 Hz,
/// ζ = 0.1, numerator `2ζω s + ω²` as a position servo's), after a start-up
/// approach with an acceleration spike: the report finds the mode, keeps the
/// spike out of the peaks, and ends with the verdict.
#[test]
fn a_chirp_gives_the_frequency_response_and_the_start_up_stays_apart() {
    let (fn_hz, zeta) = (3.0, 0.1);
    let wn = 2.0 * PI * fn_hz;
    let approach = 1000;
    let n = approach + 40_000;
    let mut s = SyntheticLog::still(n, DT);
    s.has_imu = true;
    // the approach: a jump of 5 mm in z, smoothed over 20 ms (≈ 50 m/s²)
    for i in 0..approach {
        s.flags[i] = engine::log::TickFlags::APPROACH;
        let t = s.t[i];
        let r = ((t - 0.5) / 0.02).clamp(0.0, 1.0);
        s.target[2][i] = -5.0 + 5.0 * (3.0 * r * r - 2.0 * r * r * r);
        s.estimate[2][i] = s.target[2][i];
    }
    // the chirp 0.5 → 8 Hz over 40 s, amplitude 1 mm; its response by
    // integrating x'' = ω²(u − x) + 2ζω(u' − x') in 20 substeps per sample
    let (f0, f1, dur) = (0.5, 8.0, 40.0);
    let u = |t: f64| (2.0 * PI * (f0 * t + 0.5 * (f1 - f0) / dur * t * t)).sin();
    let du = |t: f64| {
        2.0 * PI
            * (f0 + (f1 - f0) / dur * t)
            * (2.0 * PI * (f0 * t + 0.5 * (f1 - f0) / dur * t * t)).cos()
    };
    let (mut x, mut v) = (0.0f64, 0.0f64);
    let sub = 20;
    let h = DT / sub as f64;
    for i in approach..n {
        let t0 = (i - approach) as f64 * DT;
        s.labels[i] = "z chirp".into();
        s.target[2][i] = u(t0);
        s.estimate[2][i] = x;
        s.imu[2][i] = 9.81;
        for k in 0..sub {
            // RK2 (midpoint) on the state (x, v)
            let t = t0 + k as f64 * h;
            let acc = |t: f64, x: f64, v: f64| wn * wn * (u(t) - x) + 2.0 * zeta * wn * (du(t) - v);
            let a1 = acc(t, x, v);
            let (xm, vm) = (x + 0.5 * h * v, v + 0.5 * h * a1);
            let a2 = acc(t + 0.5 * h, xm, vm);
            x += h * vm;
            v += h * a2;
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("chirp.csv");
    s.write(&log).unwrap();
    let r = generate(
        &log,
        &ReportOptions::default(),
        &RobotModel::default_model(),
    )
    .unwrap();
    let m = &r.metrics;
    let z = m
        .frequency
        .iter()
        .find(|a| a.axis == 2)
        .expect("a z response");
    assert_eq!(z.segment, "z chirp");
    assert!(m.frequency.iter().all(|a| a.axis == 2), "only z is excited");
    let res = z.estimate.features.resonance.expect("the mode");
    assert!((res.f_n - fn_hz).abs() < 0.02 * fn_hz, "{res:?}");
    assert!((res.zeta - zeta).abs() < 0.10 * zeta, "{res:?}");
    assert!(
        z.estimate.features.mean_coherence > 0.95,
        "{:?}",
        z.estimate.features
    );
    // the −3 dB bandwidth of (2ζωs + ω²)/(s² + 2ζωs + ω²) solved numerically
    let gain = |f: f64| num_complex_gain(f, wn, zeta);
    let mut lo = fn_hz;
    let mut hi = 3.0 * fn_hz;
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if gain(mid) > std::f64::consts::FRAC_1_SQRT_2 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    match z.estimate.features.bandwidth {
        Some(engine::report::frequency::Bandwidth::At(f)) => {
            assert!(
                (f - lo).abs() < 0.03 * lo,
                "bandwidth {f} Hz, expected {lo} Hz"
            )
        }
        other => panic!("bandwidth {other:?}"),
    }
    // the approach's spike (75 m/s² before the filters) is apart
    let (_, engine_acc) = m.engine_peaks.expect("engine motion");
    // tracked: at most max over the sweep of |H(f)|·(2πf)²·1 mm (steady state)
    let bound = (0..=750)
        .map(|k| 0.5 + 0.01 * k as f64)
        .map(|f| gain(f) * (2.0 * PI * f).powi(2) * 1e-3)
        .fold(0.0, f64::max);
    assert!(engine_acc > 1.5 * bound, "{engine_acc} vs {bound}");
    assert!(
        m.peak_acceleration < 1.1 * bound,
        "{} vs {bound}",
        m.peak_acceleration
    );
    // figures and documents
    assert!(r.images.iter().any(|p| p.ends_with("frequency_1.png")));
    let md = std::fs::read_to_string(&r.markdown).unwrap();
    assert!(md.contains("## Frequency response"), "{md}");
    let tail = md.rsplit("## Verdict").next().unwrap();
    assert!(tail.contains("z chirp (1.000–40.999 s)"), "{tail}");
    assert!(
        md.trim_end()
            .lines()
            .last()
            .unwrap()
            .starts_with("- **good** z chirp")
            || md.contains("- **failed** z chirp")
            || md.contains("- **degraded** z chirp"),
        "{tail}"
    );
}

/// |(2ζω s + ω²)/(s² + 2ζω s + ω²)| at `f` Hz.
fn num_complex_gain(f: f64, wn: f64, zeta: f64) -> f64 {
    let w = 2.0 * PI * f;
    let (nr, ni) = (wn * wn, 2.0 * zeta * wn * w);
    let (dr, di) = (wn * wn - w * w, 2.0 * zeta * wn * w);
    ((nr * nr + ni * ni) / (dr * dr + di * di)).sqrt()
}

/// A B1-sized log (32.5 s at 1 kHz): six 3 s sines one after another, as
/// the paper's B1, with noise on the estimate, the IMU and the currents
/// (noise makes figures harder to compress than the simulator's smooth
/// curves).
fn b1_sized(model: &RobotModel) -> SyntheticLog {
    let n = 32_500;
    let mut s = SyntheticLog::still(n, DT);
    s.has_true = true;
    s.has_imu = true;
    let w = 2.0 * PI * 2.0;
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut noise = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let names = [
        "x-sine",
        "y-sine",
        "z-sine",
        "roll-sine",
        "pitch-sine",
        "yaw-sine",
    ];
    for i in 0..n {
        let t = s.t[i];
        let k = ((t - 2.5) / 5.0).floor();
        let in_seg = (0.0..6.0).contains(&k) && t - 2.5 - 5.0 * k < 3.0;
        if in_seg {
            let k = k as usize;
            s.labels[i] = names[k].into();
            let amp = if k < 3 { 20.0 } else { 10.0 };
            s.target[k][i] = amp * (w * (t - 2.5 - 5.0 * k as f64)).sin();
        }
        let c: [f64; 6] = std::array::from_fn(|a| s.target[a][i]);
        let q = engine::kinematics::inverse(model, &Pose::from_relative_mm_deg(&model.home, c))
            .unwrap();
        for a in 0..6 {
            s.estimate[a][i] = c[a] + 0.05 * noise();
            s.true_pose[a][i] = c[a] + 0.02 * noise();
        }
        s.imu[2][i] = 9.81 + 0.05 * noise();
        for j in 0..12 {
            s.q[j][i] = q[j];
            s.q_ref[j][i] = q[j];
            s.current[j][i] = 2.0 * (w * t + j as f64).sin() + 0.3 * noise();
            s.i_ff[j][i] = 2.0 * (w * t + j as f64).sin();
        }
    }
    s
}

#[test]
fn a_b1_sized_report_with_its_replay_stays_under_3_mb() {
    let dir = tempfile::tempdir().unwrap();
    let model = RobotModel::default_model();
    let log = dir.path().join("b1.csv");
    b1_sized(&model).write(&log).unwrap();
    let r = generate(&log, &ReportOptions::default(), &model).unwrap();
    let html = std::fs::read_to_string(&r.html).unwrap();
    let figures: usize = html
        .split("data:image/png;base64,")
        .skip(1)
        .map(|s| s.find('"').unwrap())
        .sum();
    let frames = html
        .split("id=\"mp-frames\">")
        .nth(1)
        .map(|s| s.find('<').unwrap())
        .expect("the replay's frames are in the page");
    let mb = |b: usize| b as f64 / 1e6;
    eprintln!(
        "B1-sized report.html: {:.2} MB (figures {:.2} MB, replay frames {:.2} MB, the rest {:.2} MB)",
        mb(html.len()),
        mb(figures),
        mb(frames),
        mb(html.len() - figures - frames)
    );
    assert!(
        html.len() <= 3_000_000,
        "report.html is {:.2} MB, over 3 MB",
        mb(html.len())
    );
    // each figure a palette PNG: 8 bits a pixel
    for p in r.images.iter().filter(|p| p.extension().unwrap() == "png") {
        let dec = png::Decoder::new(std::fs::File::open(p).unwrap());
        let reader = dec.read_info().unwrap();
        assert_eq!(
            reader.info().color_type,
            png::ColorType::Indexed,
            "{}",
            p.display()
        );
    }
}

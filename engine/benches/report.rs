//! Benchmark of the report: a 60 s, 1 kHz run log (60 000 rows, true pose and
//! IMU columns; the first 10 s an x sweep, so the frequency response is part
//! of it) → tables, figures (PNG + SVG), report.md and report.html; and a
//! 60 s log that is one x sweep through a lightly damped mode (the frequency
//! response over the whole log: 16 384-sample windows and the resonance fit).
//!
//! `cargo bench -p mpscript-engine --bench report`

use criterion::{criterion_group, criterion_main, Criterion};
use engine::log::read::RunLog;
use engine::report::synth::SyntheticLog;
use engine::report::{generate, ReportOptions};
use engine::robot::RobotModel;
use std::f64::consts::PI;
use std::time::Duration;

/// A B1-like 60 s log: six 10 s segments, one axis each: an x sweep
/// 0.5 → 8 Hz, then 2 Hz sines; the estimate lags 12 ms at 97 % amplitude.
fn b1_log(n: usize) -> SyntheticLog {
    let mut s = SyntheticLog::still(n, 0.001);
    s.has_true = true;
    s.has_imu = true;
    let w = 2.0 * PI * 2.0;
    let names = [
        "x chirp",
        "y sine",
        "z sine",
        "roll sine",
        "pitch sine",
        "yaw sine",
    ];
    for i in 0..n {
        let t = s.t[i];
        let k = (i / 10_000).min(5);
        s.labels[i] = names[k].to_string();
        let amp = if k < 3 { 20.0 } else { 10.0 };
        // x: a linear sweep 0.5 → 8 Hz over its 10 s; the others 2 Hz sines
        let wave = |t: f64| {
            if k == 0 {
                (2.0 * PI * (0.5 * t + 0.5 * 7.5 / 10.0 * t * t)).sin()
            } else {
                (w * t).sin()
            }
        };
        s.target[k][i] = amp * wave(t);
        for a in 0..6 {
            s.setpoint[a][i] = s.target[a][i];
            s.estimate[a][i] = 0.97 * (if a == k { amp * wave(t - 0.012) } else { 0.0 }) + 0.1;
            s.true_pose[a][i] = s.estimate[a][i] + 0.01;
        }
        s.imu[2][i] = 9.81 + 0.1 * (w * t).cos();
        for j in 0..12 {
            s.q_ref[j][i] = 0.8 + 0.2 * (w * t + j as f64).sin();
            s.q[j][i] = 0.8 + 0.19 * (w * t + j as f64 - 0.05).sin();
            s.v[j][i] = 0.2 * w * (w * t + j as f64).cos();
            s.current[j][i] = 5.0 * (w * t + j as f64).cos();
        }
        s.residual_mm[i] = 0.01;
        s.period_error_us[i] = (i % 13) as f64;
        s.compute_us[i] = 30.0 + (i % 17) as f64;
    }
    s
}

/// A 60 s x sweep 0.5 → 5 Hz (±1 mm) through a 2.2 Hz, ζ = 0.09 mode,
/// integrated per sample (semi-implicit Euler): one labelled segment.
fn sweep_log(n: usize) -> SyntheticLog {
    let mut s = SyntheticLog::still(n, 0.001);
    s.has_true = true;
    s.has_imu = true;
    let (dt, duration) = (0.001, n as f64 * 0.001);
    let (wn, zeta) = (2.0 * PI * 2.2, 0.09);
    let (mut y, mut dy) = (0.0, 0.0);
    for i in 0..n {
        let t = s.t[i];
        s.labels[i] = "x-chirp".to_string();
        let x = (2.0 * PI * (0.5 * t + 0.5 * 4.5 / duration * t * t)).sin();
        dy += dt * (wn * wn * (x - y) - 2.0 * zeta * wn * dy);
        y += dt * dy;
        s.target[0][i] = x;
        s.setpoint[0][i] = x;
        s.estimate[0][i] = y;
        s.true_pose[0][i] = y;
        s.imu[2][i] = 9.81;
        for j in 0..12 {
            s.q_ref[j][i] = 0.8 + 0.01 * x;
            s.q[j][i] = 0.8 + 0.01 * y;
            s.v[j][i] = 0.01 * dy;
            s.current[j][i] = 0.5 * y;
        }
        s.residual_mm[i] = 0.01;
        s.period_error_us[i] = (i % 13) as f64;
        s.compute_us[i] = 30.0 + (i % 17) as f64;
    }
    s
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("b1-60s.csv");
    b1_log(60_000).write(&log).unwrap();
    let model = RobotModel::default_model();
    let opts = ReportOptions {
        out_dir: Some(dir.path().join("out")),
        ..Default::default()
    };
    let mut g = c.benchmark_group("report");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    g.bench_function("read 60 s log", |b| b.iter(|| RunLog::read(&log).unwrap()));
    g.bench_function("generate 60 s log", |b| {
        b.iter(|| generate(&log, &opts, &model).unwrap())
    });
    let sweep = dir.path().join("sweep-60s.csv");
    sweep_log(60_000).write(&sweep).unwrap();
    g.bench_function("generate 60 s sweep log", |b| {
        b.iter(|| generate(&sweep, &opts, &model).unwrap())
    });
    g.finish();
}

// Criterion's own charts would need a system font: the figures of the report
// are what is measured here, so criterion draws none.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);

//! End-to-end tests of the motor-current budget of `mpscript check` (and of
//! `run`'s preflight): the paper's scripts pass with their payloads and
//! report per-joint currents; a 10 Hz ±20 mm heave fails on current with
//! 1.2 kg and passes with a payload below the boundary the model gives; a
//! move that is fine kinematically but needs too much current at one instant
//! is refused there; bad `--payload`, `--gains` and `--control` exit 2
//! before any sampling; `--dump` carries the currents; the currents it
//! predicts are the ones a simulator run with `--control full` measures.

use engine::log::read::RunLog;
use engine::robot::{RobotModel, JOINT_NAMES};
use engine::script::budget::BudgetConfig;
use engine::script::check::check_program;
use engine::script::{Program, ScriptConfig};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn mpscript(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mpscript"))
        .args(args)
        .current_dir(root())
        .env_remove("MPSCRIPT_PATH")
        .output()
        .expect("run mpscript")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn write(dir: &Path, name: &str, src: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, src).unwrap();
    p
}

/// The peak current per joint from `check`'s table (A), by joint name.
fn peaks(stdout: &str) -> Vec<(String, f64)> {
    stdout
        .lines()
        .filter_map(|l| {
            let mut w = l.split_whitespace();
            let name = w.next()?;
            JOINT_NAMES.contains(&name).then(|| {
                let peak: f64 = w.next().unwrap().parse().unwrap();
                (name.to_string(), peak)
            })
        })
        .collect()
}

/// The dry run of `src` in-process, with the budget of the description's
/// gains and mode and `payload` kg: the violation's time, if any.
fn budget_violation(src: &str, payload: f64) -> Option<f64> {
    let model = RobotModel::default_model().with_payload(payload);
    let mut p = Program::compile("heave.rhai", src, ScriptConfig::default()).unwrap();
    let r = check_program(
        &mut p,
        &model,
        Some(BudgetConfig::from_model(&model)),
        false,
    )
    .unwrap();
    r.violation.map(|v| v.t)
}

#[test]
fn the_paper_scripts_pass_with_their_payloads_and_report_each_joint() {
    let model = RobotModel::default_model();
    let available = (1.0 - model.limits.current_margin) * model.actuator.current_limit;
    for (script, kg) in [
        ("scripts/paper_sine.rhai", "1.2"),
        ("scripts/paper_highfreq.rhai", "0.3"),
    ] {
        let out = mpscript(&["check", script, "--payload", kg]);
        let stdout = text(&out.stdout);
        assert!(
            out.status.success(),
            "{script}: {stdout}{}",
            text(&out.stderr)
        );
        let p = peaks(&stdout);
        assert_eq!(p.len(), 12, "{script}: {stdout}");
        for (name, i) in &p {
            // Every joint carries some of the weight, none beyond the budget.
            assert!(*i > 0.0 && *i <= available, "{script} {name}: {i} A");
        }
        assert!(stdout.contains("headroom"), "{stdout}");
        assert!(stdout.contains("peak ball-joint force"), "{stdout}");
    }
    // More payload, more current: B1 with 1.2 kg against the bare platform.
    let bare = peaks(&text(
        &mpscript(&["check", "scripts/paper_sine.rhai"]).stdout,
    ));
    let heavy = peaks(&text(
        &mpscript(&["check", "scripts/paper_sine.rhai", "--payload", "1.2"]).stdout,
    ));
    let top = |v: &[(String, f64)]| v.iter().fold(0.0f64, |m, (_, i)| m.max(*i));
    assert!(top(&heavy) > top(&bare), "{heavy:?} vs {bare:?}");
}

const HEAVE: &str = "play(hold(0.2));\nplay(sine(#{ axis: \"z\", amplitude: 20, freq: 10, duration: 1 }).label(\"heave\"));\n";

#[test]
fn a_ten_hertz_heave_fails_on_current_with_a_heavy_payload_and_passes_below_the_boundary() {
    // It is within every kinematic limit: without the budget it passes.
    let model = RobotModel::default_model().with_payload(1.2);
    let mut p = Program::compile("heave.rhai", HEAVE, ScriptConfig::default()).unwrap();
    let r = check_program(&mut p, &model, None, false).unwrap();
    assert!(r.violation.is_none(), "{:?}", r.violation);

    // The payload boundary of the budget, by bisection on the model.
    assert!(budget_violation(HEAVE, 1.2).is_some());
    assert!(budget_violation(HEAVE, 0.0).is_none());
    let (mut lo, mut hi) = (0.0, 1.2);
    while hi - lo > 0.005 {
        let mid = 0.5 * (lo + hi);
        if budget_violation(HEAVE, mid).is_none() {
            lo = mid;
        } else {
            hi = mid;
        }
    }

    let dir = tempfile::tempdir().unwrap();
    let script = write(dir.path(), "heave.rhai", HEAVE);
    let s = script.to_str().unwrap();
    let out = mpscript(&["check", s, "--payload", "1.2"]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stdout));
    let err = text(&out.stderr);
    let t = budget_violation(HEAVE, 1.2).unwrap();
    assert!(
        err.contains(&format!("t = {t:.3} s (")) && err.contains("heave.rhai:2:1"),
        "{err}"
    );
    assert!(
        err.contains("on joint") && err.contains("A available"),
        "{err}"
    );
    assert!(err.contains("in segment \"heave\""), "{err}");
    assert!(err.contains("lighten the payload"), "{err}");
    assert!(t > 0.2 && t < 1.2, "{t}");

    // Just below the boundary it passes, just above it fails.
    let below = format!("{:.3}", (lo - 0.01).max(0.0));
    let above = format!("{:.3}", hi + 0.01);
    let out = mpscript(&["check", s, "--payload", &below]);
    assert!(out.status.success(), "{below} kg: {}", text(&out.stderr));
    let out = mpscript(&["check", s, "--payload", &above]);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{above} kg: {}",
        text(&out.stdout)
    );

    // `run`'s preflight refuses it before arming.
    let log = dir.path().join("heave.csv");
    let out = mpscript(&[
        "run",
        s,
        "--backend",
        "kinematic",
        "--fast",
        "--payload",
        "1.2",
        "--log",
        log.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(
        err.contains("preflight refused to arm") && err.contains("A available"),
        "{err}"
    );
    assert!(!log.exists(), "nothing ran");
}

#[test]
fn a_short_sharp_move_is_refused_at_the_instant_it_needs_too_much_current() {
    // 40 mm up in 65 ms, minimum-jerk: within the velocity, acceleration and
    // jerk limits (so the safety filter passes it unaltered), but its
    // acceleration peak needs more current than the motors have.
    let src = "play(hold(0.5));\nplay(move_to(pose(#{ z: 40 }), 0.065));\nplay(hold(0.5));\n";
    let model = RobotModel::default_model().with_payload(1.2);
    let mut p = Program::compile("jump.rhai", src, ScriptConfig::default()).unwrap();
    let r = check_program(&mut p, &model, None, false).unwrap();
    assert!(
        r.violation.is_none(),
        "kinematically fine: {:?}",
        r.violation
    );
    let t = budget_violation(src, 1.2).expect("refused on current");
    assert!((0.5..=0.565).contains(&t), "during the move: {t}");

    let dir = tempfile::tempdir().unwrap();
    let script = write(dir.path(), "jump.rhai", src);
    let out = mpscript(&["check", script.to_str().unwrap(), "--payload", "1.2"]);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(
        err.contains(&format!("t = {t:.3} s (")) && err.contains("jump.rhai:2:1"),
        "{err}"
    );
}

#[test]
fn bad_payload_gains_or_control_exit_2_before_any_sampling() {
    let max = RobotModel::default_model().limits.payload_max;
    let absurd = format!("{}", max + 1.0);
    for (args, says) in [
        (vec!["--payload", "-1"], "--payload -1: give a mass in kg"),
        (vec!["--payload", "NaN"], "--payload NaN: give a mass in kg"),
        (vec!["--payload", "inf"], "--payload inf: give a mass in kg"),
        (vec!["--payload", absurd.as_str()], "[limits] payload_max"),
        (vec!["--gains", "nope"], "--gains nope: no such gain set"),
        (vec!["--control", "fast"], "--control fast"),
    ] {
        let mut a = vec!["check", "scripts/paper_sine.rhai"];
        a.extend(&args);
        let out = mpscript(&a);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            text(&out.stderr)
        );
        let err = text(&out.stderr);
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(out.stdout.is_empty(), "{args:?}: sampled anyway");
    }
}

#[test]
fn dump_carries_the_current_each_joint_needs() {
    let dir = tempfile::tempdir().unwrap();
    let script = write(
        dir.path(),
        "still.rhai",
        "play(hold(0.3));\nplay(sine(#{ axis: \"x\", amplitude: 10, freq: 2, duration: 0.5 }));\n",
    );
    let csv_path = dir.path().join("still.csv");
    let out = mpscript(&[
        "check",
        script.to_str().unwrap(),
        "--payload",
        "1.2",
        "--dump",
        csv_path.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let mut r = csv::Reader::from_path(&csv_path).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let rows: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
    assert_eq!(rows.len(), 801);
    let model = RobotModel::default_model().with_payload(1.2);
    let g = engine::dynamics::Dynamics::new(&model)
        .gravity(&[0.0; 6])
        .unwrap();
    for (j, name) in JOINT_NAMES.iter().enumerate() {
        let col = header
            .iter()
            .position(|h| *h == format!("i_{name}_A"))
            .unwrap_or_else(|| panic!("no i_{name}_A in {header:?}"));
        // At rest at home: the gravity current.
        let first: f64 = rows[0][col].parse().unwrap();
        assert!((first - g.current[j]).abs() < 1e-3, "{name}: {first}");
        // The sine moves it.
        let moved = rows
            .iter()
            .any(|row| (row[col].parse::<f64>().unwrap() - first).abs() > 1e-3);
        assert!(moved, "{name}");
    }
}

/// The largest |value| of each `i_<JOINT>_A` column of a run's log (A).
fn measured_peaks(log: &Path) -> [f64; 12] {
    let run = RunLog::read(log).expect("the run log");
    std::array::from_fn(|j| run.current[j].iter().fold(0.0f64, |m, v| m.max(v.abs())))
}

/// The simulator with the full feed-forward draws the currents the dry run
/// predicts: the first segment of B1 (x at 2 Hz, ±20 mm) and two rounds of
/// B2's circle, with 1.2 kg. When tracking is good the feed-forward is most
/// of the current, so the peaks agree within 10 %.
#[test]
fn predicted_peak_currents_match_a_simulator_run_with_the_full_feed_forward() {
    let dir = tempfile::tempdir().unwrap();
    for (name, src) in [
        (
            "b1_x",
            "play(hold(0.3));\nplay(sine(#{ axis: \"x\", amplitude: 20, freq: 2, duration: 1.5 }));\n",
        ),
        (
            "b2_circle",
            "play(hold(0.3));\nplay(circle(#{ radius: 30, angle: 15, freq: 2, rounds: 2, translate: \"cw\", rotate: \"cw\" }));\n",
        ),
    ] {
        let model = RobotModel::default_model().with_payload(1.2);
        let mut cfg = engine::control::ControlConfig::from_model(&model);
        cfg.mode = engine::control::ControlMode::Full;
        let mut p = Program::compile(name, src, ScriptConfig::default()).unwrap();
        let r = check_program(&mut p, &model, Some(BudgetConfig::new(&model, &cfg)), false)
            .unwrap();
        assert!(r.violation.is_none(), "{name}: {:?}", r.violation);
        let b = r.budget.unwrap();
        let predicted = b.worst().1.value;

        let script = write(dir.path(), &format!("{name}.rhai"), src);
        let log = dir.path().join(format!("{name}.csv"));
        let out = mpscript(&[
            "run",
            script.to_str().unwrap(),
            "--backend",
            "sim",
            "--fast",
            "--control",
            "full",
            "--payload",
            "1.2",
            "--log",
            log.to_str().unwrap(),
        ]);
        assert!(
            matches!(out.status.code(), Some(0) | Some(3)),
            "{name}: {}{}",
            text(&out.stdout),
            text(&out.stderr)
        );
        let measured = measured_peaks(&log);
        let top = measured.iter().fold(0.0f64, |m, v| m.max(*v));
        let rel = (predicted - top).abs() / top;
        eprintln!(
            "{name}: predicted peak {predicted:.3} A, measured {top:.3} A ({:.1} %); per joint predicted {:?} measured {:?}",
            rel * 100.0,
            b.peak.map(|p| (p.value * 100.0).round() / 100.0),
            measured.map(|v| (v * 100.0).round() / 100.0)
        );
        assert!(rel < 0.10, "{name}: predicted {predicted} A, measured {top} A");
        // Joint by joint too, for the joints that carry the motion.
        for (j, m) in measured.iter().enumerate() {
            if *m > 1.0 {
                let p = b.peak[j].value;
                assert!(
                    (p - m).abs() / m < 0.10,
                    "{name} {}: predicted {p} A, measured {m} A",
                    JOINT_NAMES[j]
                );
            }
        }
        // The report of the run shows the same: its predicted currents (the
        // log's i_ff, a `full` run) beside the measured ones; and the law
        // recomputed from the logged setpoint when the log had no i_ff.
        let opts = engine::report::ReportOptions {
            out_dir: Some(dir.path().join(format!("{name}-report"))),
            ..Default::default()
        };
        let rep = engine::report::generate(&log, &opts, &model).unwrap();
        let pc = &rep.metrics.predicted_currents;
        assert!(
            matches!(pc.source, engine::report::currents::PredictionSource::Logged { .. }),
            "{name}: {:?}",
            pc.source
        );
        let mut run_log = engine::log::read::RunLog::read(&log).unwrap();
        run_log.i_ff = None;
        let dt = run_log.sample_period().unwrap();
        let (computed, _) = engine::report::currents::compare(&run_log, &model, dt);
        assert!(matches!(
            computed.source,
            engine::report::currents::PredictionSource::Computed { .. }
        ));
        for (j, m) in measured.iter().enumerate() {
            if *m > 1.0 {
                for (what, p) in [
                    ("logged i_ff", pc.predicted_peak[j]),
                    ("recomputed", computed.predicted_peak[j]),
                ] {
                    eprintln!(
                        "{name} {} report, {what}: predicted {p:.3} A, measured {m:.3} A",
                        JOINT_NAMES[j]
                    );
                    assert!(
                        (p - m).abs() / m < 0.10,
                        "{name} {} report ({what}): predicted {p} A, measured {m} A",
                        JOINT_NAMES[j]
                    );
                }
                assert!((pc.measured_peak[j] - m).abs() < 1e-9);
            }
        }
        let md = std::fs::read_to_string(&rep.markdown).unwrap();
        assert!(md.contains("## Predicted and measured currents"), "{name}");
        assert!(rep.out_dir.join("currents.png").exists());
    }
}

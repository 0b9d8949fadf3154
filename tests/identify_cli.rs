//! End-to-end tests of `mpscript identify`: the fit of a 20 s excitation run
//! on a simulator with parameters the fit is not told, and each bad input
//! (exit 2, nothing written).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mpscript"))
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `mpscript run SCRIPT --fast --log LOG ARGS…`, which must succeed (a
/// degraded verdict, exit 3, is fine: the excitation is not a benchmark).
fn record(script: &Path, log: &Path, args: &[&str]) {
    let out = bin()
        .arg("run")
        .arg(script)
        .arg("--fast")
        .arg("--log")
        .arg(log)
        .args(args)
        .output()
        .expect("mpscript runs");
    let code = out.status.code();
    assert!(
        matches!(code, Some(0) | Some(3)),
        "run {}: {code:?}\n{}{}",
        script.display(),
        text(&out.stdout),
        text(&out.stderr)
    );
}

fn identify(log: &Path, out: &Path, args: &[&str]) -> Output {
    bin()
        .arg("identify")
        .arg(log)
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .expect("mpscript runs")
}

/// The numbers of `key = …` in the `[table]` of a TOML fragment.
fn numbers(toml: &str, table: &str, key: &str) -> Vec<f64> {
    let body = toml
        .split(&format!("\n[{table}]\n"))
        .nth(1)
        .unwrap_or_else(|| panic!("no [{table}] in\n{toml}"));
    let line = body
        .lines()
        .find(|l| l.starts_with(&format!("{key} =")))
        .unwrap_or_else(|| panic!("no {key} in [{table}] of\n{toml}"));
    let value = line.split('=').nth(1).unwrap();
    let value = value.split('#').next().unwrap();
    value
        .trim()
        .trim_start_matches('[')
        .trim_end_matches(']')
        .split(',')
        .map(|x| x.trim().parse::<f64>().unwrap())
        .collect()
}

/// The hidden simulator of the issue: viscous 0.05 N·m·s/rad, Coulomb
/// 0.02 N·m, armature 5e-4 kg·m², a 1.0 kg payload with its centre of mass
/// 15 mm off-centre (along x); the controller and the fit are told a bare
/// platform (`--payload 0`) and a frictionless description. ≈ 25 s on a
/// loaded 2-core machine (debug build).
#[test]
fn identify_recovers_the_hidden_simulator() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("excite.csv");
    let hidden = [
        "--sim-viscous",
        "0.05",
        "--sim-coulomb",
        "0.02",
        "--sim-armature",
        "5e-4",
        "--sim-payload",
        "1.0",
        "--sim-com-offset",
        "15",
    ];
    let mut args = vec!["--payload", "0"];
    args.extend(hidden);
    record(&root().join("scripts/identify.rhai"), &log, &args);
    let out_path = dir.path().join("model.toml");
    let out = identify(&log, &out_path, &["--payload", "0"]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", text(&out.stderr));
    assert!(stdout.contains("condition number"), "{stdout}");
    assert!(stdout.contains("residual current RMS"), "{stdout}");
    let toml = std::fs::read_to_string(&out_path).expect("the fragment is written");
    let within = |what: &str, got: f64, want: f64, share: f64| {
        assert!(
            (got - want).abs() <= share * want,
            "{what}: identified {got}, hidden {want} (more than {} % off)\n{stdout}",
            share * 100.0
        );
    };
    within(
        "payload mass",
        numbers(&toml, "payload", "mass")[0],
        1.0,
        0.10,
    );
    // The hidden centre of mass: the description's, shifted 15 mm along x.
    let mut want = engine::robot::RobotModel::default_model().payload.com;
    want.x += 0.015;
    let com = numbers(&toml, "payload", "com");
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        assert!(
            (com[k] - want[k]).abs() <= 0.002,
            "COM {axis}: identified {:.2} mm, hidden {:.2} mm (more than 2 mm off)\n{stdout}",
            com[k] * 1e3,
            want[k] * 1e3
        );
    }
    for (k, v) in numbers(&toml, "sim", "viscous").into_iter().enumerate() {
        within(&format!("viscous[{k}]"), v, 0.05, 0.10);
    }
    // Measured (docs/identify.md): the simulator's dry friction is soft near
    // rest and its armature adds to the fit's on HAA and HFE; the bounds
    // are the measured errors with a margin, wider than the 10 %.
    for (k, c) in numbers(&toml, "sim", "coulomb").into_iter().enumerate() {
        within(&format!("coulomb[{k}]"), c, 0.02, 0.20);
    }
    for (k, a) in numbers(&toml, "sim", "armature").into_iter().enumerate() {
        within(&format!("armature[{k}]"), a, 5e-4, 0.40);
    }
}

/// Every refusal: exit 2, a message that says what to do, nothing written.
fn refused(log: &Path, want: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("model.toml");
    let out = identify(log, &out_path, &[]);
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{}{stderr}", text(&out.stdout));
    for w in want {
        assert!(stderr.contains(w), "`{w}` not in: {stderr}");
    }
    assert!(stderr.contains("nothing written"), "{stderr}");
    assert!(!out_path.exists(), "a fragment was written on failure");
}

#[test]
fn identify_refuses_a_log_without_currents_or_joints_or_too_short() {
    let dir = tempfile::tempdir().unwrap();
    // The kinematic backend measures no currents.
    let script = dir.path().join("z.rhai");
    std::fs::write(
        &script,
        "play(hold(home(), 1).then(sine(#{ axis: \"z\", amplitude: 10, freq: 1.1, duration: 6 })));\n",
    )
    .unwrap();
    let kin = dir.path().join("kin.csv");
    record(&script, &kin, &["--backend", "kinematic"]);
    refused(&kin, &["motor current", "--backend kinematic"]);

    // No joint columns at all.
    let bare = dir.path().join("bare.csv");
    std::fs::write(&bare, "tick,t_s\n0,0.000\n1,0.001\n").unwrap();
    refused(
        &bare,
        &["bare.csv", "joint angles, velocities and motor currents"],
    );

    // The same z motion on the simulator: currents, but only 7 s of one
    // axis: too little excitation, and (cut to 2 s) too short.
    let sim = dir.path().join("sim.csv");
    record(&script, &sim, &[]);
    refused(
        &sim,
        &[
            "does not excite",
            "viscous.kfe",
            "moving both ways",
            "ident::excite",
        ],
    );
    let all = std::fs::read_to_string(&sim).unwrap();
    let short: String = all.lines().take(2001).map(|l| format!("{l}\n")).collect();
    let short_log = dir.path().join("short.csv");
    std::fs::write(&short_log, short).unwrap();
    refused(&short_log, &["at least 5.0 s", "longer run"]);
}

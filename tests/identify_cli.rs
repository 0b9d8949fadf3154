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
    // The hidden joints and payload mass (its centre of mass given apart).
    let hidden = [
        "--sim-viscous",
        "0.05",
        "--sim-coulomb",
        "0.02",
        "--sim-armature",
        "5e-4",
        "--sim-payload",
        "1.0",
    ];
    // On rapier: its joints' Coulomb friction is a true dry friction, the
    // law the fit identifies; the reduced engine smooths it near zero speed
    // (docs/simulator.md), which reads some 10 % low in this fit.
    let mut args = vec![
        "--payload",
        "0",
        "--sim-com-offset",
        "15",
        "--sim-engine",
        "rapier",
    ];
    args.extend(hidden);
    record(&root().join("scripts/identify.rhai"), &log, &args);
    // The same log cut in the middle of a row (a killed run): fitted up to there.
    let whole = std::fs::read(&log).unwrap();
    let cut_at = whole[..whole.len() * 9 / 10]
        .iter()
        .rposition(|&b| b == b'\n')
        .unwrap()
        + 40;
    let cut = dir.path().join("cut.csv");
    std::fs::write(&cut, &whole[..cut_at]).unwrap();
    let out = identify(&cut, &dir.path().join("cut.toml"), &["--payload", "0"]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", text(&out.stderr));
    assert!(
        stdout.contains("in the middle of a row (cut short); fitted up to there"),
        "{stdout}"
    );
    assert!(stdout.contains("condition number"), "{stdout}");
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
    // The 10 % (measured, docs/identify.md: Coulomb −0.6 / −2.3 /
    // −9.2 %, armature +0.7 / +3.8 / −1.8 %, with the samples around
    // reversals left out; with them the armature was +26 to +29 %).
    for (k, c) in numbers(&toml, "sim", "coulomb").into_iter().enumerate() {
        within(&format!("coulomb[{k}]"), c, 0.02, 0.10);
    }
    for (k, a) in numbers(&toml, "sim", "armature").into_iter().enumerate() {
        within(&format!("armature[{k}]"), a, 5e-4, 0.10);
    }

    // Closing the loop: B1 on the same hidden simulator, its controller
    // given the identified `[sim]` and `[payload]`, tracks each axis's sine
    // within the 1 mm / 0.3° over its own segment, against the true
    // pose (measured: 0.12–0.16 mm, 0.056–0.060°; told the mass only, a
    // frictionless centred model: 0.99–1.63 mm, 0.45–0.56°).
    let desc = std::fs::read_to_string(root().join("engine/robot/solo12-platform.toml")).unwrap();
    let list = |v: &[f64]| {
        let items: Vec<String> = v.iter().map(|x| format!("{x:e}")).collect();
        format!("[{}]", items.join(", "))
    };
    let mut robot = desc.clone();
    let mut swap = |from: &str, to: String| {
        assert!(robot.contains(from), "no `{from}` in the description");
        robot = robot.replacen(from, &to, 1);
    };
    let mass = numbers(&toml, "payload", "mass")[0];
    swap("mass = 0.0 ", format!("mass = {mass:e} "));
    swap("com = [0.0, 0.0, 0.030]", format!("com = {}", list(&com)));
    for key in ["viscous", "coulomb", "armature"] {
        let v = numbers(&toml, "sim", key);
        swap(
            &format!("{key} = [0.0, 0.0, 0.0]"),
            format!("{key} = {}", list(&v)),
        );
    }
    let robot_path = dir.path().join("identified-robot.toml");
    std::fs::write(&robot_path, &robot).unwrap();
    let b1 = dir.path().join("b1.csv");
    record(
        &root().join("scripts/paper_sine.rhai"),
        &b1,
        &[
            "--control",
            "full",
            "--robot",
            robot_path.to_str().unwrap(),
            // The payload's centre of mass where it was: the controller's
            // description now puts it there too.
            "--sim-com",
            "15,0,30",
        ]
        .iter()
        .chain(&hidden)
        .copied()
        .collect::<Vec<_>>(),
    );
    let log = engine::log::read::RunLog::read(&b1).unwrap();
    let truth = log.true_pose.as_ref().expect("the simulator's true pose");
    let segments = [
        "x-sine",
        "y-sine",
        "z-sine",
        "roll-sine",
        "pitch-sine",
        "yaw-sine",
    ];
    for (axis, name) in segments.iter().enumerate() {
        let id = log
            .label_names
            .iter()
            .position(|l| l == name)
            .unwrap_or_else(|| panic!("no segment {name} in B1's log")) as u32;
        let rows: Vec<usize> = (0..log.t.len()).filter(|&k| log.label[k] == id).collect();
        let sq: f64 = rows
            .iter()
            .map(|&k| (truth[axis][k] - log.target[axis][k]).powi(2))
            .sum();
        let rmse = (sq / rows.len() as f64).sqrt();
        let bound = if axis < 3 { 1.0 } else { 0.3 };
        eprintln!("B1 {name}: RMSE {rmse:.3} (mm or °) with the identified model");
        assert!(
            rmse <= bound,
            "B1 {name}: RMSE {rmse:.3} with the identified model, beyond {bound}"
        );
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

/// `mpscript run SCRIPT --fast --log LOG ARGS…` on the simulator: its output.
fn run_sim(script: &Path, log: &Path, args: &[&str]) -> Output {
    bin()
        .arg("run")
        .arg(script)
        .arg("--fast")
        .arg("--log")
        .arg(log)
        .args(args)
        .output()
        .expect("mpscript runs")
}

/// The tare of the home hold (issue 16, item 4): on the simulator carrying
/// 1.0 kg, a run told 0.3 kg is warned before the motion starts, with an
/// estimate within 5 % (measured: 1.000 kg); `--payload auto` runs the
/// feed-forward with the estimate (its currents then those of a run told
/// 1.0 kg, to 1 %); with dry friction in the joints, known to the
/// description, still within 5 % (measured: 1.000 kg). ≈ 6 s.
#[test]
fn the_tare_warns_before_the_motion_and_auto_uses_it() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("hold-then-z.rhai");
    std::fs::write(
        &script,
        "play(hold(home(), 1.5).then(sine(#{ axis: \"z\", amplitude: 5, freq: 1, duration: 1 })));\n",
    )
    .unwrap();
    let sim = ["--sim-payload", "1.0"];
    let told = dir.path().join("told.csv");
    let out = run_sim(&script, &told, &[&sim[..], &["--payload", "0.3"]].concat());
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert!(
        stderr.contains("warning: the tare at home") && stderr.contains("not the 0.300 kg"),
        "{stderr}"
    );
    let (mass, to) = testkit::tare_of(&stdout);
    assert!((mass - 1.0).abs() <= 0.05, "tare {mass} kg of 1.0 kg");
    // Before the motion: the window ended while the target was still home.
    let log = engine::log::read::RunLog::read(&told).unwrap();
    let first_move = (0..log.len())
        .find(|&k| (0..6).any(|a| log.target[a][k].abs() > 1e-9))
        .map(|k| log.t[k])
        .expect("the motion");
    assert!(
        to < first_move,
        "tare until {to} s, motion from {first_move} s"
    );

    // `auto`: the estimate in the feed-forward from the end of the tare on.
    let auto = dir.path().join("auto.csv");
    let out = run_sim(&script, &auto, &[&sim[..], &["--payload", "auto"]].concat());
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert!(
        stderr.contains("the feed-forward uses it") && !stderr.contains("warning"),
        "{stderr}"
    );
    let (auto_mass, _) = testkit::tare_of(&stdout);
    assert!((auto_mass - 1.0).abs() <= 0.05, "{auto_mass}");
    let exact = dir.path().join("exact.csv");
    run_sim(&script, &exact, &[&sim[..], &["--payload", "1.0"]].concat());
    let (a, e) = (
        engine::log::read::RunLog::read(&auto).unwrap(),
        engine::log::read::RunLog::read(&exact).unwrap(),
    );
    let (fa, fe) = (a.i_ff.unwrap(), e.i_ff.unwrap());
    let k_hold = a.t.iter().position(|t| *t >= 1.2).unwrap();
    let k_move = a.t.iter().position(|t| *t >= 2.0).unwrap();
    let peak = fe.iter().map(|c| c[k_move].abs()).fold(0.0, f64::max);
    for k in [k_hold, k_move] {
        for j in 0..12 {
            assert!(
                (fa[j][k] - fe[j][k]).abs() <= 0.01 * peak,
                "joint {j} at {} s: i_ff {} A with auto, {} A told 1.0 kg",
                a.t[k],
                fa[j][k],
                fe[j][k]
            );
        }
    }
    // Dry friction: a joint that slid into its rest is held partly by its
    // friction (without it in the description: 0.886 kg); with the
    // description's Coulomb friction (`[sim] coulomb`, e.g. identified)
    // the tare takes it out (measured: 1.000 kg).
    let toml = std::fs::read_to_string(root().join("engine/robot/solo12-platform.toml"))
        .unwrap()
        .replacen(
            "coulomb = [0.0, 0.0, 0.0]",
            "coulomb = [0.02, 0.02, 0.02]",
            1,
        );
    let robot = dir.path().join("coulomb.toml");
    std::fs::write(&robot, toml).unwrap();
    let dry = dir.path().join("dry.csv");
    let robot_arg = robot.to_str().unwrap();
    let out = run_sim(
        &script,
        &dry,
        &[&sim[..], &["--payload", "0.3", "--robot", robot_arg]].concat(),
    );
    let (dry_mass, _) = testkit::tare_of(&text(&out.stdout));
    assert!((dry_mass - 1.0).abs() <= 0.05, "with friction: {dry_mass}");
    // The machine's dry friction not told: the hold's dither averages it
    // out (at rest: 0.886 kg; measured dithered: 1.001 kg).
    let untold = dir.path().join("untold.csv");
    let out = run_sim(
        &script,
        &untold,
        &[&sim[..], &["--payload", "0.3", "--sim-coulomb", "0.02"]].concat(),
    );
    let (untold_mass, _) = testkit::tare_of(&text(&out.stdout));
    assert!(
        (untold_mass - 1.0).abs() <= 0.05,
        "friction not told: {untold_mass}"
    );
    // The dither: flagged through the window, 1.5 mm along z, gone before the motion.
    let log = engine::log::read::RunLog::read(&untold).unwrap();
    let flagged: Vec<f64> = (0..log.len())
        .filter(|&k| log.flags[k].intersects(engine::log::TickFlags::TARE_DITHER))
        .map(|k| log.t[k])
        .collect();
    let (first, last) = (flagged[0], flagged[flagged.len() - 1]);
    assert!(
        first <= 0.26 && (1.24..1.26).contains(&last),
        "dithered {first}–{last} s"
    );
    let z = log.column("setpoint_z_mm").expect("setpoint_z_mm");
    let peak = (0..log.len())
        .filter(|&k| log.t[k] < 1.5)
        .map(|k| z[k].abs())
        .fold(0.0, f64::max);
    assert!((peak - 1.5).abs() < 0.05, "dither peak {peak} mm");

    // Before the tare, the description's payload (none): a lighter feed-forward.
    let k0 = a.t.iter().position(|t| *t >= 0.2).unwrap();
    let sum = |f: &[Vec<f64>; 12]| f.iter().map(|c| c[k0].abs()).sum::<f64>();
    assert!(sum(&fa) < sum(&fe) - 0.1, "{} vs {}", sum(&fa), sum(&fe));
}

/// A motion that leaves home at once gives the tare no hold: said in the
/// summary, and with `auto` a warning that the description's payload stays;
/// `check` refuses `auto` (exit 2).
#[test]
fn no_hold_no_tare() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("z-now.rhai");
    std::fs::write(
        &script,
        "play(sine(#{ axis: \"z\", amplitude: 5, freq: 1, duration: 1 }));\n",
    )
    .unwrap();
    let log = dir.path().join("now.csv");
    let out = run_sim(&script, &log, &["--payload", "auto"]);
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert!(stdout.contains("tare:       not measured"), "{stdout}");
    // Nor a dither: the motion is never dithered into.
    let run = engine::log::read::RunLog::read(&log).unwrap();
    assert!(
        run.flags
            .iter()
            .all(|f| !f.intersects(engine::log::TickFlags::TARE_DITHER)),
        "a motion leaving home at once was dithered"
    );
    assert!(
        stderr.contains("--payload auto: the tare is not measured")
            && stderr.contains("keeps the description's payload"),
        "{stderr}"
    );
    let out = bin()
        .arg("check")
        .arg(&script)
        .args(["--payload", "auto"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("`check` needs a mass"));
}

//! End-to-end tests of `mpscript check` and `mpscript recipes`: every
//! example script and every stdlib recipe passes the dry run; a pose out of
//! reach fails with its location and exit code 1.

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

fn rhai_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "rhai"))
        .collect();
    v.sort();
    v
}

#[test]
fn every_example_script_passes_check() {
    let files = rhai_files(&root().join("scripts"));
    assert!(files.len() >= 6, "{files:?}");
    for f in files {
        let out = mpscript(&["check", f.to_str().unwrap()]);
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{}: {}\n{}",
            f.display(),
            text,
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(text.contains("ok, within every limit"), "{text}");
        assert!(text.contains("peak joint speed"), "{text}");
    }
}

#[test]
fn every_stdlib_module_passes_check_through_its_self_test() {
    let dir = tempfile::tempdir().unwrap();
    for f in rhai_files(&root().join("stdlib")) {
        let name = f.file_stem().unwrap().to_str().unwrap().to_string();
        let text = std::fs::read_to_string(&f).unwrap();
        // The self-test calls every documented recipe.
        let demo = text.split("fn demo()").nth(1).expect("a demo() self-test");
        let module = engine::script::recipes::parse(&name, &f, &text);
        for r in module.recipes.iter().filter(|r| r.name != "demo") {
            assert!(
                demo.contains(&format!("{}(", r.name)),
                "{name}::demo() skips {}",
                r.name
            );
        }
        let script = dir.path().join(format!("selftest_{name}.rhai"));
        std::fs::write(
            &script,
            format!("import \"{name}\" as m;\nplay(m::demo());\n"),
        )
        .unwrap();
        let out = mpscript(&["check", script.to_str().unwrap()]);
        assert!(
            out.status.success(),
            "{name}: {}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn out_of_reach_is_a_violation_with_its_location() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("reach.rhai");
    std::fs::write(&script, "wait(1);\nplay(move_to(pose(#{ z: 150 }), 2));\n").unwrap();
    let out = mpscript(&["check", script.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    let loc = format!("({}:2:1) is out of reach: ", script.display());
    assert!(err.starts_with("error: pose at t = "), "{err}");
    assert!(err.contains(&loc), "{err}");
}

#[test]
fn script_errors_exit_2_with_location() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("typo.rhai");
    std::fs::write(&script, "play(sinee(#{ axis: \"z\" }));\n").unwrap();
    let out = mpscript(&["check", script.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unknown function: `sinee (map)`"), "{err}");
    assert!(err.contains("did you mean `sine`?"), "{err}");
}

#[test]
fn dump_writes_every_setpoint() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("poses.csv");
    let out = mpscript(&[
        "check",
        "scripts/wave.rhai",
        "--dump",
        csv.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let currents: Vec<String> = engine::robot::JOINT_NAMES
        .iter()
        .map(|n| format!("i_{n}_A"))
        .collect();
    assert_eq!(
        lines.next().map(String::from),
        Some(format!(
            "t_s,x_mm,y_mm,z_mm,roll_deg,pitch_deg,yaw_deg,label,{}",
            currents.join(",")
        ))
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 16001);
    assert!(rows[5000].contains(",wave,"), "{}", rows[5000]);
    assert_eq!(rows[5000].split(',').count(), 8 + 12);
}

#[test]
fn recipes_lists_stdlib() {
    let out = mpscript(&["recipes"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for s in [
        "paper::b1()",
        "shapes::figure_eight(width, period, rounds)",
        "tuning::sweep(",
    ] {
        assert!(text.contains(s), "{s} missing from:\n{text}");
    }
    let out = mpscript(&["recipes", "paper"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("B1: the 6-DoF sine sequence") && !text.contains("shapes::"),
        "{text}"
    );
    assert!(
        !text.lines().any(|l| l.trim() == "paper::demo()")
            && text.contains("self-test: paper::demo()"),
        "demo() is the self-test, not a recipe:\n{text}"
    );
    let out = mpscript(&["recipes", "nope"]);
    assert_eq!(out.status.code(), Some(2));
    let out = mpscript(&["recipes", "shape"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("did you mean \"shapes\"?"), "{err}");
}

#[test]
fn every_join_of_the_examples_is_continuous() {
    use engine::script::producer::discontinuity;
    use engine::script::{Program, VecSink};
    let mut files = rhai_files(&root().join("scripts"));
    let dir = tempfile::tempdir().unwrap();
    for f in rhai_files(&root().join("stdlib")) {
        let name = f.file_stem().unwrap().to_str().unwrap().to_string();
        let script = dir.path().join(format!("selftest_{name}.rhai"));
        std::fs::write(
            &script,
            format!("import \"{name}\" as m;\nplay(m::demo());\n"),
        )
        .unwrap();
        files.push(script);
    }
    for f in files {
        let mut p = Program::from_file(&f).unwrap();
        let (sink, r) = p.run(VecSink::default());
        r.unwrap();
        let sps = &sink.setpoints;
        let joins = sps
            .iter()
            .filter(|s| s.flags & engine::stream::SP_SEGMENT_START != 0)
            .count();
        assert!(joins >= 1);
        // Position within 1 µm and velocity within 1 mm/s of the trapezoid of
        // the derivatives at every sample, joins included (steps excepted).
        if let Some((i, what)) = discontinuity(sps, 1e-3, 1e-6, 1e-3) {
            panic!("{}: jump at sample {i}: {what}", f.display());
        }
    }
}

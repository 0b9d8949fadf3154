//! `mpscript report` end to end: exit codes, output files, messages.

use engine::report::synth::SyntheticLog;
use std::process::Command;

fn mpscript() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mpscript"))
}

#[test]
fn report_writes_its_files_and_prints_the_table() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.csv");
    let mut s = SyntheticLog::still(2000, 0.001);
    for i in 0..2000 {
        s.labels[i] = if i >= 500 {
            "z sine".into()
        } else {
            String::new()
        };
        s.target[2][i] = 10.0 * (s.t[i] * 12.566).sin();
        s.estimate[2][i] = s.target[2][i] + 1.0;
    }
    s.write(&log).unwrap();
    let out = dir.path().join("out");
    let o = mpscript()
        .arg("report")
        .arg(&log)
        .arg("--out")
        .arg(&out)
        .args(["--leg", "hl", "--order", "2", "--cutoff", "40"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("z 1.000"), "{stdout}");
    assert!(stdout.contains("z sine"), "{stdout}");
    for f in ["report.md", "report.html", "joints_HL.png", "pose.svg"] {
        assert!(out.join(f).exists(), "{f}");
    }
}

#[test]
fn bad_input_exits_2_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("short.csv");
    SyntheticLog::still(5, 0.001).write(&log).unwrap();
    let o = mpscript().arg("report").arg(&log).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("record a longer run"), "{err}");
    let o = mpscript()
        .arg("report")
        .arg(dir.path().join("missing.csv"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot read the run log"));
    let o = mpscript()
        .args(["report", "x.csv", "--estimator", "magic"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("use `log`, `fit` or `paper`"));
}

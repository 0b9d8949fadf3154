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
    // A log without the vehicle's columns has no cueing section.
    assert!(!stdout.contains("cueing"), "{stdout}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(!md.contains("What the occupant would feel"));
    assert!(!out.join("cueing_perceived.png").exists());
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

/// A log cut in the middle of a row (a killed run, a full disk) is reported
/// up to its last complete row, and both the summary and report.md say
/// where it ends; the exit code is that of the complete log's report.
#[test]
fn a_log_cut_mid_row_is_reported_up_to_there() {
    let dir = tempfile::tempdir().unwrap();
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
    let csv = s.to_csv();
    // Cut 35 fields into the row after 1351 complete rows (line 1353).
    let start = csv.match_indices('\n').nth(1351).unwrap().0 + 1;
    let row = &csv[start..];
    let into = row.match_indices(',').nth(34).unwrap().0;
    let cut = dir.path().join("cut.csv");
    std::fs::write(&cut, &csv[..start + into]).unwrap();
    let out = dir.path().join("out");
    let o = mpscript()
        .arg("report")
        .arg(&cut)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let note =
        "the log ends at t = 1.350 s in the middle of a row (cut short); reported up to there";
    assert!(stdout.contains(note), "{stdout}");
    assert!(stdout.contains("1351 rows"), "{stdout}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains(note), "{md}");
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("cut short"), "report.html says it too");
    // Damage before the end is still refused, with its line.
    let mut lines: Vec<&str> = csv.lines().collect();
    lines[700] = &lines[700][..200];
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, lines.join("\n") + "\n").unwrap();
    let o = mpscript().arg("report").arg(&bad).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("line 701 has"), "{err}");
}

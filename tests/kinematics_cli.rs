//! End-to-end tests of `mpscript ik` and `mpscript fk`.

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn run(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_mpscript"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the mpscript binary runs");
    // Written from a thread: a table larger than the pipe's buffer would
    // otherwise block on a child that waits to write its own output.
    let mut input = child.stdin.take().unwrap();
    let stdin = stdin.to_string();
    let writer = std::thread::spawn(move || input.write_all(stdin.as_bytes()));
    let out = child.wait_with_output().unwrap();
    writer.join().unwrap().unwrap();
    out
}

fn text(b: &[u8]) -> String {
    String::from_utf8(b.to_vec()).unwrap()
}

/// Rows of a CSV text as fields, header first.
fn rows(s: &str) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_reader(s.as_bytes());
    let mut out = vec![r.headers().unwrap().iter().map(String::from).collect()];
    for rec in r.records() {
        out.push(rec.unwrap().iter().map(String::from).collect());
    }
    out
}

#[test]
fn ik_then_fk_round_trip() {
    let mut poses = String::from("t,x_mm,y_mm,z_mm,roll_deg,pitch_deg,yaw_deg\n");
    let mut want = Vec::new();
    for k in 0..50 {
        let s = k as f64 / 50.0 * std::f64::consts::TAU;
        let c = [
            30.0 * s.sin(),
            -20.0 * (2.0 * s).sin(),
            25.0 * s.cos(),
            5.0 * (3.0 * s).sin(),
            -6.0 * s.cos(),
            8.0 * (2.0 * s).cos(),
        ];
        poses.push_str(&format!(
            "{},{},{},{},{},{},{}\n",
            k as f64 * 0.001,
            c[0],
            c[1],
            c[2],
            c[3],
            c[4],
            c[5]
        ));
        want.push(c);
    }
    let ik = run(&["ik"], &poses);
    assert!(ik.status.success(), "{}", text(&ik.stderr));
    let joints = text(&ik.stdout);
    let jr = rows(&joints);
    assert_eq!(jr[0][0], "t");
    assert_eq!(jr[0][1], "FL_HAA");
    assert_eq!(jr[0][12], "HR_KFE");
    assert_eq!(jr[0][13], "status");
    assert_eq!(jr.len(), 51);
    assert!(jr[1..].iter().all(|r| r[13] == "ok"));

    let fk = run(&["fk"], &joints);
    assert!(fk.status.success(), "{}", text(&fk.stderr));
    let pr = rows(&text(&fk.stdout));
    assert_eq!(
        pr[0],
        [
            "t",
            "x_mm",
            "y_mm",
            "z_mm",
            "roll_deg",
            "pitch_deg",
            "yaw_deg",
            "residual_mm",
            "status"
        ]
    );
    for (k, r) in pr[1..].iter().enumerate() {
        assert_eq!(
            r[0].parse::<f64>().unwrap(),
            k as f64 * 0.001,
            "t passes through"
        );
        for i in 0..6 {
            let v: f64 = r[i + 1].parse().unwrap();
            assert!(
                (v - want[k][i]).abs() < 1e-6,
                "row {k} col {i}: {v} vs {}",
                want[k][i]
            );
        }
        assert!(r[7].parse::<f64>().unwrap() < 1e-6);
        assert_eq!(r[8], "ok");
    }
}

#[test]
fn malformed_line_is_reported_with_its_number_and_exit_1() {
    let input = "x_mm,y_mm,z_mm,roll_deg,pitch_deg,yaw_deg\n\
                 0,0,0,0,0,0\n\
                 0,0,zero,0,0,0\n\
                 5,0,0,0,0,0\n";
    let out = run(&["ik"], input);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.contains("line 3"), "{err}");
    assert!(err.contains("z_mm"), "{err}");
    // The tool went on: both good lines are in the output.
    let r = rows(&text(&out.stdout));
    assert_eq!(r.len(), 3);
    assert!(r[1..].iter().all(|r| r[12] == "ok"));

    let joints =
        "FL_HAA,FL_HFE,FL_KFE,FR_HAA,FR_HFE,FR_KFE,HL_HAA,HL_HFE,HL_KFE,HR_HAA,HR_HFE,HR_KFE\n\
                  1,2,3\n";
    let out = run(&["fk"], joints);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("line 2"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn unreachable_pose_gets_its_reason_in_the_status_column() {
    let out = run(
        &["ik"],
        "x_mm,y_mm,z_mm,roll_deg,pitch_deg,yaw_deg\n0,0,0,0,0,45\n",
    );
    assert!(out.status.success());
    let r = rows(&text(&out.stdout));
    assert!(r[1][..12].iter().all(|f| f.is_empty()));
    assert!(r[1][12].contains("yaw = 45.0°"), "{}", r[1][12]);
    // fk passes it through.
    let fk = run(&["fk"], &text(&out.stdout));
    assert!(fk.status.success());
    let p = rows(&text(&fk.stdout));
    assert_eq!(p[1].len(), 8);
    assert!(p[1][7].contains("yaw"), "{:?}", p[1]);
}

#[test]
fn absolute_si_format() {
    // Home in the paper's format: 250 mm above W, no rotation.
    let out = run(
        &["ik", "--absolute-si"],
        "tx,ty,tz,rx,ry,rz\n0,0,0.25,0,0,0\n0.01,0,0.26,0,0.05,0\n",
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let joints = text(&out.stdout);
    let r = rows(&joints);
    let fl_kfe: f64 = r[1][2].parse().unwrap();
    assert!((fl_kfe - -1.62213).abs() < 1e-5, "{fl_kfe}");

    let fk = run(&["fk", "--absolute-si"], &joints);
    assert!(fk.status.success());
    let p = rows(&text(&fk.stdout));
    assert_eq!(p[0][..6], ["tx", "ty", "tz", "rx", "ry", "rz"]);
    let want = [0.01, 0.0, 0.26, 0.0, 0.05, 0.0];
    for i in 0..6 {
        let v: f64 = p[2][i].parse().unwrap();
        assert!((v - want[i]).abs() < 1e-10, "col {i}: {v}");
    }
    // Relative output of the same joints: 10 mm, 10 mm, 2.865°.
    let rel = rows(&text(&run(&["fk"], &joints).stdout));
    let x: f64 = rel[2][0].parse().unwrap();
    let pitch: f64 = rel[2][4].parse().unwrap();
    assert!((x - 10.0).abs() < 1e-6 && (pitch - 0.05f64.to_degrees()).abs() < 1e-6);
}

#[test]
fn paper_method_is_selectable() {
    let ik = run(
        &["ik"],
        "x_mm,y_mm,z_mm,roll_deg,pitch_deg,yaw_deg\n5,5,5,0,0,10\n",
    );
    let fk = run(&["fk", "--method", "paper"], &text(&ik.stdout));
    assert!(fk.status.success(), "{}", text(&fk.stderr));
    let p = rows(&text(&fk.stdout));
    let yaw: f64 = p[1][5].parse().unwrap();
    assert!((yaw - 10.0).abs() < 1e-6, "{yaw}");
}

#[test]
fn missing_header_column_is_a_usage_error() {
    let out = run(&["ik"], "x_mm,y_mm\n1,2\n");
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("no column `z_mm`"),
        "{}",
        text(&out.stderr)
    );
}

/// `check --dump` output goes through `ik` with its `t_s` column, and `fk`
/// reads a run log's measured joints (`q_*_rad`, `t_s`) as they are: the
/// poses it gives are the log's own estimates.
#[test]
fn the_time_column_passes_through_and_fk_reads_a_run_log() {
    let dir = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let script = root.join("scripts/wave.rhai");
    let dump = dir.path().join("dump.csv");
    let out = run(
        &[
            "check",
            script.to_str().unwrap(),
            "--dump",
            dump.to_str().unwrap(),
        ],
        "",
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let poses = std::fs::read_to_string(&dump).unwrap();
    let out = run(&["ik"], &poses);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let joints = rows(&text(&out.stdout));
    assert_eq!(joints[0][0], "t_s");
    let dumped = rows(&poses);
    assert_eq!(joints.len(), dumped.len());
    assert_eq!(joints[5000][0], dumped[5000][0]);

    let log = dir.path().join("run.csv");
    let out = run(
        &[
            "run",
            script.to_str().unwrap(),
            "--backend",
            "kinematic",
            "--fast",
            "--log",
            log.to_str().unwrap(),
        ],
        "",
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let log_text = std::fs::read_to_string(&log).unwrap();
    let out = run(&["fk"], &log_text);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let poses = rows(&text(&out.stdout));
    let logged = rows(&log_text);
    assert_eq!(poses[0][0], "t_s");
    assert_eq!(poses.len(), logged.len());
    let col = |r: &[Vec<String>], name: &str| r[0].iter().position(|h| h == name).unwrap();
    let (pz, lz) = (col(&poses, "z_mm"), col(&logged, "est_z_mm"));
    let (pt, lt) = (col(&poses, "t_s"), col(&logged, "t_s"));
    for k in [1000, 5000, 9000] {
        assert_eq!(poses[k][pt], logged[k][lt]);
        let (a, b): (f64, f64) = (
            poses[k][pz].parse().unwrap(),
            logged[k][lz].parse().unwrap(),
        );
        assert!(
            (a - b).abs() < 2e-3,
            "row {k}: fk {a} mm, the log's estimate {b} mm"
        );
    }
}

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
    child
        .stdin
        .take()
        .unwrap()
        .write_all(stdin.as_bytes())
        .unwrap();
    child.wait_with_output().unwrap()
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

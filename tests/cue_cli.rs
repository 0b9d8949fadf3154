//! End-to-end tests of cued runs: `mpscript run` of a two-line cueing
//! script fed by `mpscript telemetry fake` (or a test sender) on 127.0.0.1,
//! on the kinematic backend with the wall clock, and `mpscript check` of a
//! recorded drive's cue.
//!
//! Timing margins: a fake sends 60 packets/s by its own clock; the tests
//! ask only for what a run of that length implies at a tenth of the rate
//! (a loaded 2-core machine delays a sleeper, it does not stop it), and end
//! each live run on 1 s of silence after the sender stops.

use std::net::UdpSocket;
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mpscript"))
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A UDP port free now on 127.0.0.1.
fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `dir/name`, written with `text`.
fn write_in(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn write_script(dir: &Path, port: u16, extra: &str) -> std::path::PathBuf {
    write_in(
        dir,
        "cue.rhai",
        &format!(
            "let car = telemetry(\"forza\", #{{ port: {port}, address: \"127.0.0.1\" }});\nplay(cue(car, #{{ preset: \"car\", end_after_silence: 1{extra} }}));\n"
        ),
    )
}

fn spawn_run(script: &Path, log: &Path) -> Child {
    bin()
        .args(["run", script.to_str().unwrap(), "--backend", "kinematic"])
        .args(["--log", log.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("mpscript runs")
}

/// Wait for `child` at most `secs`, killing it beyond.
fn wait(mut child: Child, secs: u64) -> Output {
    let until = Instant::now() + Duration::from_secs(secs);
    while Instant::now() < until {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    let out = child.wait_with_output().unwrap();
    panic!(
        "did not end within {secs} s:\n{}\n{}",
        text(&out.stdout),
        text(&out.stderr)
    );
}

/// The number in `text` right after `before`.
fn number_after(text: &str, before: &str) -> Option<u64> {
    let at = text.find(before)? + before.len();
    text[at..]
        .trim_start()
        .split(|c: char| !c.is_ascii_digit())
        .next()?
        .parse()
        .ok()
}

/// The newcomer's path: a fake Forza sends a slalom, a two-line script
/// cues it, the run ends on the silence after the fake stops, and the
/// platform moved (roll and yaw follow the slalom).
#[test]
fn a_fake_forza_slalom_is_cued_live_and_the_run_ends_on_silence() {
    let dir = tempfile::tempdir().unwrap();
    let port = free_port();
    let script = write_script(dir.path(), port, "");
    let log = dir.path().join("cue.csv");
    let run = spawn_run(&script, &log);
    // The run binds the port once armed; packets before that are lost.
    std::thread::sleep(Duration::from_millis(1500));
    let to = format!("127.0.0.1:{port}");
    let fake = bin()
        .args(["telemetry", "fake", "forza", "--maneuver", "slalom"])
        .args(["--to", &to, "--seconds", "6"])
        .output()
        .unwrap();
    assert!(fake.status.success(), "{}", text(&fake.stderr));
    let out = wait(run, 120);
    let (so, se) = (text(&out.stdout), text(&out.stderr));
    assert_eq!(out.status.code(), Some(0), "{so}\n{se}");
    let motion = number_after(&se, "packets: motion").expect("the packet count");
    assert!(motion >= 36, "6 s at 60/s: {motion} motion packets\n{se}");
    let logged = std::fs::read_to_string(&log).unwrap();
    let header: Vec<&str> = logged.lines().next().unwrap().split(',').collect();
    let roll = header
        .iter()
        .position(|h| *h == "setpoint_roll_deg")
        .unwrap();
    let peak = logged
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(roll)?.parse::<f64>().ok())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(peak > 0.5, "the slalom rolls the platform: peak {peak}°");
}

/// Bad input from a test sender: wrong sizes, another game's packets, NaN
/// fields, a 10⁶ m/s² spike, a timestamp going backwards and a flood of
/// motion packets — each counted or refused, the run ends normally and the
/// platform stays within its cue (no jump from the spike).
#[test]
fn bad_packets_are_counted_and_refused_and_nothing_jumps() {
    use cueing::forza::{encode, ForzaFormat, MOTORSPORT_LEN};
    use cueing::VehicleState;
    let dir = tempfile::tempdir().unwrap();
    let port = free_port();
    let script = write_script(dir.path(), port, "");
    let log = dir.path().join("bad.csv");
    let run = spawn_run(&script, &log);
    std::thread::sleep(Duration::from_millis(1500));
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let to = format!("127.0.0.1:{port}");
    let mut buf = [0u8; MOTORSPORT_LEN];
    let mut s = VehicleState::at_rest(0.0);
    let start = Instant::now();
    let mut k = 0u32;
    while start.elapsed() < Duration::from_secs(3) {
        s.t = k as f64 / 60.0;
        s.specific_force.x = -2.0;
        let n = encode(&s, ForzaFormat::Sled, &mut buf);
        match k {
            60 => {
                s.specific_force.x = 1e6;
                let n = encode(&s, ForzaFormat::Sled, &mut buf);
                tx.send_to(&buf[..n], &to).unwrap();
            }
            61 => {
                tx.send_to(&buf[..100], &to).unwrap(); // a wrong size
                tx.send_to(&[0u8; 1349], &to).unwrap(); // an F1 motion packet's size
            }
            62 => {
                s.specific_force.y = f64::NAN;
                let n = encode(&s, ForzaFormat::Sled, &mut buf);
                tx.send_to(&buf[..n], &to).unwrap();
                s.specific_force.y = 0.0;
            }
            63 => {
                let mut back = s;
                back.t = 0.1;
                let n = encode(&back, ForzaFormat::Sled, &mut buf);
                tx.send_to(&buf[..n], &to).unwrap();
            }
            90 => {
                // A flood: 20 000 motion packets as fast as they go.
                for i in 0..20_000 {
                    let mut f = s;
                    f.t = s.t + i as f64 * 1e-6;
                    let n = encode(&f, ForzaFormat::Sled, &mut buf);
                    let _ = tx.send_to(&buf[..n], &to);
                }
            }
            _ => {
                tx.send_to(&buf[..n], &to).unwrap();
            }
        }
        k += 1;
        std::thread::sleep(Duration::from_millis(16));
    }
    let out = wait(run, 120);
    let se = text(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{}\n{se}", text(&out.stdout));
    for (what, at_least) in [
        ("(size", 2),
        ("not finite", 1),
        ("out of order", 1),
        ("spikes limited", 1),
    ] {
        let n = if what == "spikes limited" {
            // "N spikes limited": the number before it.
            se.split(" spikes limited")
                .next()
                .and_then(|h| h.rsplit(' ').next())
                .and_then(|n| n.parse::<u64>().ok())
                .unwrap_or(0)
        } else {
            number_after(&se, what).unwrap_or(0)
        };
        assert!(n >= at_least, "{what}: {n}\n{se}");
    }
    assert!(se.contains("packets refused so far; the last:"), "{se}");
    let logged = std::fs::read_to_string(&log).unwrap();
    let header: Vec<&str> = logged.lines().next().unwrap().split(',').collect();
    let x = header.iter().position(|h| *h == "setpoint_x_mm").unwrap();
    let peak = logged
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(x)?.parse::<f64>().ok())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(peak <= 20.0, "x stays within the cue's ±20 mm: {peak} mm");
}

/// A port another program holds is a setup error naming the port, exit 2,
/// before anything moves.
#[test]
fn a_port_in_use_is_refused_with_what_to_do() {
    let dir = tempfile::tempdir().unwrap();
    let holder = UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = holder.local_addr().unwrap().port();
    let script = write_script(dir.path(), port, "");
    let log = dir.path().join("busy.csv");
    let out = wait(spawn_run(&script, &log), 120);
    let se = text(&out.stdout) + &text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{se}");
    assert!(se.contains(&format!("UDP port {port} is taken")), "{se}");
    assert!(se.contains("cue.rhai:2"), "{se}");
}

/// `check` of a recorded drive's cue checks it like any script.
#[test]
fn check_checks_a_recorded_drive_like_any_script() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("drive.rhai");
    std::fs::write(
        &script,
        "import \"cueing\" as c;\nplay(cue(maneuver(\"lap\"), c::car()));\n",
    )
    .unwrap();
    let out = bin()
        .args(["check", script.to_str().unwrap()])
        .output()
        .unwrap();
    let so = text(&out.stdout);
    assert!(out.status.success(), "{so}\n{}", text(&out.stderr));
    assert!(so.contains("ok, within every limit"), "{so}");
}

/// A cued brake on the simulator, then its report: the cueing section
/// with a row per axis, perceived and raw, and the brake felt forward and
/// backward the right way (a positive correlation of f_x, no false cue of
/// the raw f_x: the washout's tilt never pushes the wrong way).
#[test]
fn the_report_of_a_cued_brake_says_what_the_occupant_would_feel() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("brake.rhai");
    std::fs::write(&script, "play(cue(maneuver(\"brake\")));\n").unwrap();
    let log = dir.path().join("brake.csv");
    let run = bin()
        .args(["run", script.to_str().unwrap()])
        .args(["--log", log.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}\n{}",
        text(&run.stdout),
        text(&run.stderr)
    );
    let out = bin()
        .args(["report", log.to_str().unwrap()])
        .output()
        .unwrap();
    let so = text(&out.stdout);
    assert!(out.status.success(), "{so}\n{}", text(&out.stderr));
    assert!(so.contains("cueing "), "{so}");
    let row = |name: &str| {
        so.lines()
            .find(|l| l.trim_start().starts_with(&format!("{name} ")))
            .unwrap_or_else(|| panic!("no {name} row:\n{so}"))
            .to_string()
    };
    for name in ["f_x", "f_y", "f_z", "ω_x", "ω_y", "ω_z"] {
        let r = row(name);
        assert!(r.contains("RMSE") && r.contains("false cues"), "{r}");
    }
    let fx = row("f_x");
    let corr: f64 = fx
        .split("correlation")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no correlation in {fx}"));
    assert!(corr > 0.2, "the brake is felt as a brake: {fx}");
    let md = std::fs::read_to_string(dir.path().join("brake-report/report.md")).unwrap();
    let section = md
        .split("## What the occupant would feel")
        .nth(1)
        .expect("the cueing section in report.md");
    let raw_fx = section
        .lines()
        .skip_while(|l| !l.starts_with("| raw "))
        .find(|l| l.starts_with("| f_x "))
        .expect("the raw f_x row");
    let cells: Vec<&str> = raw_fx.split('|').map(str::trim).collect();
    assert_eq!(cells[7], "0", "no false cue of the raw f_x: {raw_fx}");
    assert!(md.contains("cueing_perceived.png") && md.contains("cueing_raw.png"));
    let html = std::fs::read_to_string(dir.path().join("brake-report/report.html")).unwrap();
    assert!(html.contains("<h2>What the occupant would feel</h2>"));
}

/// `dir/brake.rhai`: `maneuver("brake")` cued at the "car" preset by
/// `algorithm` ("classical" or "optimal").
fn brake_script(dir: &Path, algorithm: &str) -> std::path::PathBuf {
    write_in(
        dir,
        "brake.rhai",
        &format!(
            "play(cue(maneuver(\"brake\"), #{{ preset: \"car\", algorithm: \"{algorithm}\" }}));\n"
        ),
    )
}

/// A cued log's vehicle columns are the samples the platform's motion was
/// made from, row by row: under the virtual clock the script runs seconds
/// ahead of the control thread, and while the control thread approaches
/// the first pose it takes nothing. No approach row has a sample, and from
/// the first row with one to the drive's last sample the vehicle's time
/// advances with the log's (within a packet's 1/60 s and a tick). The samples were once filed by
/// the tick the script thread guessed when it made them, the approach
/// left out: a brake logged 0.5 s before the motion it caused.
#[test]
fn a_cued_logs_vehicle_columns_keep_time_with_its_motion() {
    let dir = tempfile::tempdir().unwrap();
    let script = brake_script(dir.path(), "classical");
    let log = dir.path().join("brake.csv");
    let run = bin()
        .args(["run", script.to_str().unwrap(), "--fast"])
        .args(["--log", log.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}\n{}",
        text(&run.stdout),
        text(&run.stderr)
    );
    let logged = std::fs::read_to_string(&log).unwrap();
    let header: Vec<&str> = logged.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (t_i, veh_i, flags_i) = (col("t_s"), col("veh_t_s"), col("flags"));
    const APPROACH: u64 = 1024;
    let mut first: Option<(f64, f64)> = None;
    let last_sample = logged
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(veh_i)?.parse::<f64>().ok())
        .fold(f64::MIN, f64::max);
    let mut rows = 0;
    for line in logged.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let t: f64 = f[t_i].parse().unwrap();
        let flags: u64 = f[flags_i].parse().unwrap();
        let Ok(veh) = f[veh_i].parse::<f64>() else {
            continue;
        };
        assert!(
            flags & APPROACH == 0,
            "a vehicle sample (t {veh} s) on an approach row at {t} s"
        );
        let (t0, v0) = *first.get_or_insert((t, veh));
        if veh >= last_sample {
            // The drive is over: its last sample holds while the cue settles.
            continue;
        }
        let drift = (veh - v0) - (t - t0);
        assert!(
            drift.abs() <= 1.0 / 60.0 + 2e-3,
            "at {t:.3} s the vehicle's time is {veh:.3} s: {drift:+.3} s from the log's since the first sample ({v0:.3} s at {t0:.3} s)"
        );
        rows += 1;
    }
    let (t0, _) = first.expect("vehicle samples in the log");
    assert!(t0 > 0.1, "the first sample after the approach: {t0} s");
    assert!(
        rows > 9_000,
        "{rows} rows with a sample over the 10 s drive"
    );
}

/// The peak |value| of `column` in the log `logged`.
fn peak_of(logged: &str, column: &str) -> f64 {
    let header: Vec<&str> = logged.lines().next().unwrap().split(',').collect();
    let i = header.iter().position(|h| *h == column).unwrap();
    logged
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(i)?.parse::<f64>().ok())
        .fold(0.0f64, |m, v| m.max(v.abs()))
}

/// A recorded brake cued by the optimal (model-predictive) cueing runs end
/// to end on the kinematic backend: exit 0, the nose pitched down, every
/// setpoint within the cue's workspace (±20 mm, ±12°); `check` finds it
/// within every limit.
#[test]
fn an_optimal_brake_runs_end_to_end_within_the_limits() {
    let dir = tempfile::tempdir().unwrap();
    let script = brake_script(dir.path(), "optimal");
    let log = dir.path().join("brake.csv");
    let out = bin()
        .args([
            "run",
            script.to_str().unwrap(),
            "--backend",
            "kinematic",
            "--fast",
        ])
        .args(["--log", log.to_str().unwrap()])
        .output()
        .unwrap();
    let (so, se) = (text(&out.stdout), text(&out.stderr));
    assert_eq!(out.status.code(), Some(0), "{so}\n{se}");
    let logged = std::fs::read_to_string(&log).unwrap();
    let pitch = peak_of(&logged, "setpoint_pitch_deg");
    // 6 m/s² at the "car" scale, 0.045: g·sin(pitch) = 0.27 m/s², 1.6°.
    assert!(pitch > 1.0, "the brake pitches the platform: {pitch}°");
    for (c, max) in [
        ("setpoint_x_mm", 20.0),
        ("setpoint_y_mm", 20.0),
        ("setpoint_z_mm", 20.0),
        ("setpoint_roll_deg", 12.0),
        ("setpoint_pitch_deg", 12.0),
        ("setpoint_yaw_deg", 12.0),
    ] {
        let p = peak_of(&logged, c);
        assert!(p <= max + 1e-3, "{c}: {p}");
    }
    let out = bin()
        .args(["check", script.to_str().unwrap()])
        .output()
        .unwrap();
    let so = text(&out.stdout);
    assert!(out.status.success(), "{so}\n{}", text(&out.stderr));
    assert!(so.contains("ok, within every limit"), "{so}");
}

/// The additive effects at their largest gains over the kerbs maneuver
/// are checked like any motion, and stay within every limit of the
/// platform.
#[test]
fn the_largest_effects_over_kerbs_stay_within_every_limit() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("kerbs.rhai");
    std::fs::write(
        &script,
        "play(cue(maneuver(\"kerbs\"), #{ preset: \"rally\", road_gain: 2, kerb_gain: 2, engine_gain: 1 }));\n",
    )
    .unwrap();
    let out = bin()
        .args(["check", script.to_str().unwrap()])
        .output()
        .unwrap();
    let so = text(&out.stdout);
    assert!(out.status.success(), "{so}\n{}", text(&out.stderr));
    assert!(so.contains("ok, within every limit"), "{so}");
}

/// `telemetry fake forza --maneuver kerbs` exercises the kerb effect live:
/// over the first kerb (3 s to 4 s of the fake) the platform vibrates by
/// about the kerb gain (0.3 mm at 8 Hz), and with `effects: false` it
/// does not. Measured on the heave less its mean over one 8 Hz period
/// (125 ticks): the vibration whole, the washout's slower heave (its
/// onset, its return) mostly gone.
#[test]
fn a_fake_forza_over_kerbs_vibrates_the_platform_live() {
    let heave = |extra: &str| -> f64 {
        let dir = tempfile::tempdir().unwrap();
        let port = free_port();
        let script = write_script(dir.path(), port, extra);
        let log = dir.path().join("kerbs.csv");
        let run = spawn_run(&script, &log);
        std::thread::sleep(Duration::from_millis(1500));
        let to = format!("127.0.0.1:{port}");
        let fake = bin()
            .args(["telemetry", "fake", "forza", "--maneuver", "kerbs"])
            .args(["--to", &to, "--seconds", "5"])
            .output()
            .unwrap();
        assert!(fake.status.success(), "{}", text(&fake.stderr));
        let out = wait(run, 120);
        assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
        let logged = std::fs::read_to_string(&log).unwrap();
        let header: Vec<&str> = logged.lines().next().unwrap().split(',').collect();
        let i = header.iter().position(|h| *h == "setpoint_z_mm").unwrap();
        let z: Vec<f64> = logged
            .lines()
            .skip(1)
            .filter_map(|l| l.split(',').nth(i)?.parse::<f64>().ok())
            .collect();
        z.windows(125)
            .map(|w| (w[62] - w.iter().sum::<f64>() / 125.0).abs())
            .fold(0.0f64, f64::max)
    };
    let on = heave("");
    let off = heave(", effects: false");
    assert!(on > 0.2, "the kerb vibrates the platform: {on} mm");
    assert!(off < 0.1, "no effects, no vibration: {off} mm");
}

//! End-to-end tests of `mpscript run`: a complete log on the kinematic
//! backend, each way a run fails (message, exit code, smooth stop, complete
//! log), Ctrl-C, reproducibility, and the README's example script.

use engine::log::read::RunLog;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mpscript"))
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn write(dir: &Path, name: &str, src: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, src).unwrap();
    p
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("mpscript runs")
}

/// `mpscript run SCRIPT --backend kinematic FLAGS… [--log LOG]`.
fn run_kinematic(script: &Path, flags: &[&str], log: Option<&Path>) -> Output {
    let mut cmd = bin();
    cmd.arg("run")
        .arg(script)
        .args(["--backend", "kinematic"])
        .args(flags);
    if let Some(l) = log {
        cmd.arg("--log").arg(l);
    }
    cmd.output().expect("mpscript runs")
}

/// The log, read by the engine's reader.
struct Log(RunLog);

impl Log {
    fn read(path: &Path) -> Log {
        Log(RunLog::read(path).unwrap())
    }

    fn col(&self, name: &str) -> Vec<f64> {
        self.0
            .column(name)
            .unwrap_or_else(|| panic!("no column {name}"))
    }

    /// Every tick present and time increasing.
    fn assert_complete(&self) {
        for (i, t) in self.col("tick").iter().enumerate() {
            assert_eq!(*t as usize, i);
        }
        let t = self.col("t_s");
        assert!(t.windows(2).all(|w| w[1] > w[0]));
    }

    /// Ticks flagged as underruns.
    fn underruns(&self) -> usize {
        self.col("flags")
            .iter()
            .filter(|f| {
                engine::log::TickFlags::from_bits(**f as u32)
                    .intersects(engine::log::TickFlags::UNDERRUN)
            })
            .count()
    }

    /// Largest jerk of the commanded setpoint along `axis` (mm/s³).
    fn max_jerk(&self, axis: &str) -> f64 {
        self.max_jerk_where(axis, u32::MAX)
    }

    /// Largest jerk along `axis` over the rows with one of the `mask` flags.
    fn max_jerk_where(&self, axis: &str, mask: u32) -> f64 {
        let p = self.col(&format!("setpoint_{axis}"));
        let flags = self.col("flags");
        (3..p.len())
            .filter(|i| mask == u32::MAX || flags[*i] as u32 & mask != 0)
            .map(|i| ((p[i] - 3.0 * p[i - 1] + 3.0 * p[i - 2] - p[i - 3]) / 1e-9).abs())
            .fold(0.0, f64::max)
    }
}

#[test]
fn wave_on_the_kinematic_backend_gives_a_complete_log() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("wave.csv");
    let out = run_kinematic(Path::new("scripts/wave.rhai"), &["--fast"], Some(&log));
    assert!(
        out.status.success(),
        "{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    let stdout = text(&out.stdout);
    assert!(stdout.contains("stopped:    end of script"), "{stdout}");
    assert!(stdout.contains("0 dropped records"), "{stdout}");
    let l = Log::read(&log);
    l.assert_complete();
    assert!(l.0.len() >= 16_000, "{} rows", l.0.len());
    // The estimate read at tick k answers the command of tick k − 1.
    let flags = l.col("flags");
    for axis in ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg", "yaw_deg"] {
        let est = l.col(&format!("est_{axis}"));
        let target = l.col(&format!("target_{axis}"));
        for k in 1..est.len() {
            if !engine::log::TickFlags::from_bits(flags[k] as u32)
                .intersects(engine::log::TickFlags::STOPPING | engine::log::TickFlags::HOLD)
            {
                assert!((est[k] - target[k - 1]).abs() < 1e-6, "{axis} at {k}");
            }
        }
    }
    assert_eq!(l.0.label_names[l.0.label[5000] as usize], "wave");
    // The summary says how large the log is.
    let size = std::fs::metadata(&log).unwrap().len() as f64 / 1e6;
    let line = format!("  log:        {} ({size:.1} MB)", log.display());
    assert!(stdout.contains(&line), "no `{line}` in {stdout}");
}

/// One rule for every subcommand: 2 for usage, setup and script errors
/// (wherever found), 1 for a valid script's motion beyond a limit.
#[test]
fn exit_codes_follow_one_rule_in_every_subcommand() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let syntax = write(d, "syntax.rhai", "play(hold(1)\n");
    let types = write(d, "types.rhai", "play(1 + \"a\");\n");
    let reach = write(d, "reach.rhai", "play(move_to(pose(#{ z: 500 }), 2));\n");
    let missing = d.join("missing.rhai");
    let folder = d.join("folder.rhai");
    std::fs::create_dir(&folder).unwrap();
    let log = d.join("log.csv");
    let p = |p: &Path| p.to_str().unwrap().to_string();
    let kin = [
        "--backend",
        "kinematic",
        "--fast",
        "--log",
        log.to_str().unwrap(),
    ];
    let mut cases: Vec<(Vec<String>, i32)> = Vec::new();
    for script in [&syntax, &types, &missing, &folder] {
        let mut run = vec!["run".to_string(), p(script)];
        run.extend(kin.iter().map(|s| s.to_string()));
        cases.push((run, 2));
        cases.push((vec!["check".into(), p(script)], 2));
    }
    let mut run = vec!["run".to_string(), p(&reach)];
    run.extend(kin.iter().map(|s| s.to_string()));
    cases.push((run, 1));
    cases.push((vec!["check".into(), p(&reach)], 1));
    for sub in ["report", "identify", "fk", "ik"] {
        cases.push((vec![sub.into(), p(&d.join("missing.csv"))], 2));
        cases.push((vec![sub.into(), p(&folder)], 2));
    }
    cases.push((vec!["run".into(), "--no-such-flag".into()], 2));
    for (args, code) in cases {
        let out = bin().args(&args).output().unwrap();
        assert_eq!(
            out.status.code(),
            Some(code),
            "mpscript {}: {}",
            args.join(" "),
            text(&out.stderr)
        );
        assert!(
            text(&out.stderr).contains("error"),
            "mpscript {}: no error message",
            args.join(" ")
        );
    }
}

#[test]
fn what_a_script_prints_is_printed_once() {
    let dir = tempfile::tempdir().unwrap();
    let script = write(
        dir.path(),
        "says.rhai",
        "print(\"hello from the script\");\nplay(hold(0.2));\n",
    );
    // The dry run says nothing of its own; the run prints it.
    let out = run_kinematic(&script, &["--fast", "--no-log"], None);
    let all = text(&out.stdout) + text(&out.stderr).as_str();
    assert!(out.status.success(), "{all}");
    assert_eq!(all.matches("hello from the script").count(), 1, "{all}");
    // `check` prints it, as the run would.
    let out = run(&["check", script.to_str().unwrap()]);
    assert!(text(&out.stdout).contains("hello from the script"));
}

#[test]
fn a_script_that_plays_nothing_says_so_and_arms_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let script = write(dir.path(), "none.rhai", "let a = 1;\n");
    let log = dir.path().join("none.csv");
    let out = run_kinematic(&script, &["--fast"], Some(&log));
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(
        text(&out.stdout).contains("plays no motion: nothing to run, the platform was not armed"),
        "{}",
        text(&out.stdout)
    );
    assert!(!log.exists(), "armed for nothing");
    let out = run(&["check", script.to_str().unwrap()]);
    let stdout = text(&out.stdout);
    assert!(out.status.success());
    assert!(stdout.contains("ok, but it plays no motion"), "{stdout}");
    assert!(!stdout.contains("()"), "an empty location: {stdout}");
}

#[test]
fn lsl_with_the_virtual_clock_is_refused_before_arming() {
    let dir = tempfile::tempdir().unwrap();
    let script = write(
        dir.path(),
        "up.rhai",
        "play(sine(#{ axis: \"z\", amplitude: 2, freq: 1, duration: 0.5 }));\n",
    );
    let log = dir.path().join("up.csv");
    let out = run_kinematic(&script, &["--fast", "--lsl"], Some(&log));
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    let err = text(&out.stderr);
    assert!(
        err.contains("--lsl with --fast") && err.contains("drop one of them"),
        "{err}"
    );
    assert!(!log.exists(), "armed although refused");
}

#[test]
fn no_log_writes_no_file_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let script = write(dir.path(), "hold.rhai", "play(hold(0.5));\n");
    let out = bin()
        .current_dir(dir.path())
        .arg("run")
        .arg(&script)
        .args(["--backend", "kinematic", "--fast", "--no-log"])
        .output()
        .unwrap();
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", text(&out.stderr));
    assert!(stdout.contains("  log:        none\n"), "{stdout}");
    assert!(!dir.path().join("logs").exists(), "a log folder was made");
    // A report needs a log: the two do not go together.
    let out = run_kinematic(&script, &["--fast", "--no-log", "--report"], None);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("--report"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn fast_runs_are_byte_identical() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
    for log in [&a, &b] {
        let out = run_kinematic(Path::new("scripts/closure.rhai"), &["--fast"], Some(log));
        assert!(out.status.success(), "{}", text(&out.stderr));
    }
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

#[test]
fn runtime_error_at_two_seconds_stops_smoothly() {
    let dir = tempfile::tempdir().unwrap();
    let script = write(
        dir.path(),
        "fails.rhai",
        "play(motion(4.0, |t| {\n    if t >= 2.0 { throw \"sensor table ran out\"; }\n    pose(#{ z: 10 * sin(6.283 * t) })\n}));\n",
    );
    let log = dir.path().join("fails.csv");
    let out = run_kinematic(&script, &["--no-preflight"], Some(&log));
    // A script error, found mid-run: exit 2 as everywhere else.
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stdout));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("stopped:    script error"), "{stdout}");
    assert!(stdout.contains("sensor table ran out"), "{stdout}");
    assert!(
        stdout.contains("fails.rhai:2"),
        "the script location: {stdout}"
    );
    assert!(stdout.contains("t = 2.000 s"), "the motion time: {stdout}");
    let l = Log::read(&log);
    l.assert_complete();
    let t = l.col("t_s");
    assert!(*t.last().unwrap() > 1.9 && *t.last().unwrap() < 3.0);
    assert!(l.max_jerk("z_mm") < 2.5e6, "jerk {}", l.max_jerk("z_mm"));
}

#[test]
fn out_of_reach_without_preflight_is_refused_live() {
    let dir = tempfile::tempdir().unwrap();
    let script = write(
        dir.path(),
        "reach.rhai",
        "play(move_to(pose(#{ z: 10 }), 1.0));\nplay(move_to(pose(#{ x: 200 }), 1.0));\n",
    );
    let log = dir.path().join("reach.csv");
    let out = run_kinematic(&script, &["--fast", "--no-preflight"], Some(&log));
    assert_eq!(out.status.code(), Some(1));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("heads out of reach"), "{stdout}");
    assert!(stdout.contains("braked short of the limit"), "{stdout}");
    assert!(stdout.contains("reach.rhai:2"), "{stdout}");
    let l = Log::read(&log);
    l.assert_complete();
    // It braked before the limit: no pose was ever rejected by the IK (flag
    // 8), so the joints followed the stop ramp instead of halting at once.
    let flags = l.col("flags");
    assert!(flags.iter().all(|f| *f as u32 & 8 == 0), "a rejected pose");
    assert!(flags.iter().any(|f| *f as u32 & 16 != 0), "no stop ramp");
    let x = l.col("setpoint_x_mm");
    assert!(x.iter().all(|v| *v < 98.0), "past the pivot limit");
    assert!(l.max_jerk("x_mm") < 2.5e6, "jerk {}", l.max_jerk("x_mm"));
    // Joint accelerations: the stop ramp (20 m/s²) needs ~110 rad/s²; holding
    // the joints at the first rejected pose (the fallback) was a halt from
    // 0.66 rad/s within a tick, 650 rad/s².
    let acc = engine::robot::JOINT_NAMES
        .iter()
        .map(|n| {
            let q = l.col(&format!("qref_{n}_rad"));
            (2..q.len())
                .map(|i| (q[i] - 2.0 * q[i - 1] + q[i - 2]).abs() / 1e-6)
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    assert!(acc < 250.0, "joint acceleration {acc} rad/s²");

    // With the preflight, the platform never moves at all.
    let out = run_kinematic(&script, &["--fast"], None);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("preflight refused to arm"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn nan_from_a_closure_stops_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let script = write(
        dir.path(),
        "nan.rhai",
        "play(motion(3.0, |t| pose(#{ z: if t < 1.5 { 5.0 * t } else { sqrt(-1.0) } })));\n",
    );
    let log = dir.path().join("nan.csv");
    let out = run_kinematic(&script, &["--fast", "--no-preflight"], Some(&log));
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stdout));
    let all = text(&out.stdout) + text(&out.stderr).as_str();
    assert!(all.contains("NaN") || all.contains("not a finite"), "{all}");
    let l = Log::read(&log);
    l.assert_complete();
    assert!(l.col("setpoint_z_mm").iter().all(|v| v.is_finite()));
}

/// `run` buffers ahead (`--ring`, 2000 setpoints by default): a script
/// that computes for about 100 ms between two plays streams on in real
/// time without an underrun, and `check` names that stretch. The margin: a
/// stretch up to the 2 s buffer would do, so a loaded machine that makes
/// the loop 10 times slower still passes.
#[test]
fn a_script_that_computes_between_two_plays_runs_from_its_buffer() {
    let dir = tempfile::tempdir().unwrap();
    let script = write(
        dir.path(),
        "pause.rhai",
        "play(sine(#{ axis: \"z\", amplitude: 5, freq: 1, duration: 2 }));\nlet s = 0.0;\nfor i in 0..400000 { s += i * 0.5; }\nplay(sine(#{ axis: \"z\", amplitude: 5, freq: 1, duration: 1 }));\n",
    );
    let out = bin().arg("check").arg(&script).output().unwrap();
    let stdout = text(&out.stdout);
    let line = stdout
        .lines()
        .find(|l| l.contains("script compute"))
        .unwrap_or_else(|| panic!("no compute line in:\n{stdout}"));
    let ms: f64 = line
        .split("longest ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{line}"));
    assert!(ms > 20.0 && line.contains("pause.rhai:4:1"), "{line}");
    assert!(!stdout.contains("warning: the script computed"), "{stdout}");
    // Judged against a ring of about the stretch (twice what it warns
    // beyond: a second measurement may come out up to 2× faster), warned.
    let ring = (ms as usize).max(2).to_string();
    let out = bin()
        .args(["check", "--ring", &ring])
        .arg(&script)
        .output()
        .unwrap();
    let warned = text(&out.stdout);
    assert!(
        warned.contains("warning: the script computed for") && warned.contains("give --ring more"),
        "--ring {ring}:\n{warned}"
    );
    let log = dir.path().join("pause.csv");
    let out = run_kinematic(&script, &[], Some(&log));
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stdout));
    let l = Log::read(&log);
    l.assert_complete();
    let underruns = l.underruns();
    assert_eq!(underruns, 0, "a {ms:.0} ms stretch ran the stream dry");
}

/// A script that computes for half a second between two plays, with no
/// closure, run on a short ring without the dry run: the stream runs dry,
/// the run stops, and the message names the work between plays (not only
/// closures) and the ways out.
#[test]
fn a_stretch_of_work_between_plays_is_named_when_it_runs_the_stream_dry() {
    let dir = tempfile::tempdir().unwrap();
    let script = write(
        dir.path(),
        "long_pause.rhai",
        "play(hold(0.2));\nlet s = 0.0;\nfor i in 0..2000000 { s += i * 0.5; }\nplay(sine(#{ axis: \"z\", amplitude: 5, freq: 1, duration: 1 }));\n",
    );
    let log = dir.path().join("long_pause.csv");
    let out = run_kinematic(&script, &["--no-preflight", "--ring", "20"], Some(&log));
    let stdout = text(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    assert!(
        stdout.contains("the script fell behind: no setpoint for")
            && stdout.contains("between two plays")
            && stdout.contains("--ring"),
        "{stdout}"
    );
    Log::read(&log).assert_complete();
}

/// A script error ends a real-time run where the script failed: what it
/// produced before the error (buffered ahead) is played first, then the
/// smooth stop.
#[test]
fn a_script_error_stops_where_the_script_failed() {
    let dir = tempfile::tempdir().unwrap();
    let script = write(
        dir.path(),
        "late_error.rhai",
        "play(move_to(pose(#{ z: 8 }), 1.0).then(hold(0.5)));\nplay(no_such_motion(1));\n",
    );
    let log = dir.path().join("late_error.csv");
    let out = run_kinematic(&script, &["--no-preflight"], Some(&log));
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stdout));
    assert!(
        text(&out.stderr).contains("no_such_motion")
            || text(&out.stdout).contains("no_such_motion")
    );
    let l = Log::read(&log);
    l.assert_complete();
    let z = l.col("target_z_mm");
    let top = z.iter().cloned().fold(f64::MIN, f64::max);
    assert!(
        (top - 8.0).abs() < 1e-6,
        "the move to z 8 mm was cut at {top} mm"
    );
}

#[test]
fn a_script_that_falls_behind_underruns_then_stops() {
    let dir = tempfile::tempdir().unwrap();
    // Each sample of this closure costs milliseconds: the script cannot keep
    // up with the 1 kHz loop.
    let script = write(
        dir.path(),
        "slow.rhai",
        "play(motion(5.0, |t| {\n    let s = 0.0;\n    for i in 0..8000 { s += sin(i * 0.001); }\n    pose(#{ z: 2 * sin(t) + s * 0.0 })\n}));\n",
    );
    let log = dir.path().join("slow.csv");
    let out = run_kinematic(&script, &["--no-preflight"], Some(&log));
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stdout));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("the script fell behind"), "{stdout}");
    let l = Log::read(&log);
    l.assert_complete();
    let underruns = l.underruns();
    assert!(underruns >= 50, "{underruns} underrun ticks");
    // The stop itself is jerk-limited (limits.stop_jerk = 2e6 mm/s³).
    let stop = (engine::log::TickFlags::STOPPING | engine::log::TickFlags::HOLD).bits();
    assert!(
        l.max_jerk_where("z_mm", stop) < 2.5e6,
        "{}",
        l.max_jerk_where("z_mm", stop)
    );
}

static SIGNAL_RUNS: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Wait until process `pid` has a thread whose name starts with `name`
/// (`/proc/PID/task/*/comm`, 15 characters at most).
fn wait_for_thread(pid: u32, name: &str, timeout_s: f64) {
    let t0 = std::time::Instant::now();
    loop {
        let found = std::fs::read_dir(format!("/proc/{pid}/task"))
            .into_iter()
            .flatten()
            .flatten()
            .any(|t| {
                std::fs::read_to_string(t.path().join("comm"))
                    .is_ok_and(|c| c.trim_end().starts_with(name))
            });
        if found {
            return;
        }
        assert!(
            t0.elapsed().as_secs_f64() < timeout_s,
            "no thread `{name}` in process {pid} after {timeout_s} s"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// A signal about 1 s into `scripts/wave.rhai` on the kinematic backend: the
/// run stops smoothly (the stop ramp's flag in the log, the jerk bounded),
/// prints its summary and leaves a complete log.
fn signal_mid_run(sig: nix::sys::signal::Signal, code: i32, said: &str) {
    // One at a time (each arms a SCHED_FIFO control thread on the last
    // core), and a 0.5 s ring: a loaded machine that starves the script
    // thread must not end the run as fallen behind before the signal.
    let _serial = SIGNAL_RUNS.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("signal.csv");
    let child = bin()
        .args([
            "run",
            "scripts/wave.rhai",
            "--backend",
            "kinematic",
            "--ring",
            "500",
            "--log",
            log.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Mid-run: 1 s after the signal watch is up (the run armed), however
    // long a loaded machine takes to get there.
    wait_for_thread(child.id(), "mpscript-signal", 60.0);
    std::thread::sleep(std::time::Duration::from_millis(1000));
    let pid = nix::unistd::Pid::from_raw(child.id() as i32);
    nix::sys::signal::kill(pid, sig).unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(code),
        "{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    assert!(text(&out.stdout).contains(said), "{}", text(&out.stdout));
    assert!(
        text(&out.stdout).contains("run summary"),
        "{}",
        text(&out.stdout)
    );
    let l = Log::read(&log);
    l.assert_complete();
    let t = *l.col("t_s").last().unwrap();
    assert!(t > 0.5 && t < 10.0, "stopped at {t}");
    let stopping = l
        .col("flags")
        .iter()
        .filter(|f| {
            engine::log::TickFlags::from_bits(**f as u32)
                .intersects(engine::log::TickFlags::STOPPING)
        })
        .count();
    assert!(stopping > 0);
    assert!(l.max_jerk("z_mm") < 2.5e6);
}

#[test]
fn sigint_mid_run_stops_smoothly_with_a_complete_log() {
    signal_mid_run(
        nix::sys::signal::Signal::SIGINT,
        130,
        "interrupted (Ctrl-C): smooth stop",
    );
}

#[test]
fn sigterm_and_sighup_do_what_the_first_ctrl_c_does() {
    signal_mid_run(
        nix::sys::signal::Signal::SIGTERM,
        143,
        "terminated (SIGTERM): smooth stop",
    );
    signal_mid_run(
        nix::sys::signal::Signal::SIGHUP,
        129,
        "terminated (SIGHUP): smooth stop",
    );
}

#[test]
fn a_log_that_cannot_be_written_is_refused_before_arming() {
    let dir = tempfile::tempdir().unwrap();
    // A directory where the log should be; a path under a file.
    let file = write(dir.path(), "plain", "x");
    for log in [dir.path().to_path_buf(), file.join("log.csv")] {
        let out = run(&[
            "run",
            "scripts/wave.rhai",
            "--backend",
            "kinematic",
            "--fast",
            "--log",
            log.to_str().unwrap(),
        ]);
        assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
        let err = text(&out.stderr);
        assert!(err.contains("log") && err.contains("--log"), "{err}");
        assert!(!text(&out.stdout).contains("run summary"), "it armed");
    }
}

#[test]
fn a_full_disk_is_refused_before_arming_and_stops_a_run_that_fills_it() {
    // Full from the start: /dev/full takes no byte.
    let out = run(&[
        "run",
        "scripts/wave.rhai",
        "--backend",
        "kinematic",
        "--fast",
        "--log",
        "/dev/full",
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("is the disk full?"),
        "{}",
        text(&out.stderr)
    );

    // Full after a fraction of a second: a 256 KiB tmpfs (the log grows at
    // ≈ 1.5 MB/s).
    let Ok(()) = testkit::prerequisite(
        "a_full_disk_stops_a_run",
        testkit::root("to mount a small tmpfs"),
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("small");
    std::fs::create_dir(&mnt).unwrap();
    let mounted = std::process::Command::new("mount")
        .args([
            "-t",
            "tmpfs",
            "-o",
            "size=256k",
            "tmpfs",
            mnt.to_str().unwrap(),
        ])
        .status()
        .is_ok_and(|s| s.success());
    let Ok(()) = testkit::prerequisite(
        "a_full_disk_stops_a_run",
        if mounted {
            Ok(())
        } else {
            Err("mount -t tmpfs failed".into())
        },
    ) else {
        return;
    };
    let log = mnt.join("run.csv");
    let out = run(&[
        "run",
        "scripts/wave.rhai",
        "--backend",
        "kinematic",
        "--log",
        log.to_str().unwrap(),
    ]);
    let _ = std::process::Command::new("umount").arg(&mnt).status();
    let err = text(&out.stderr);
    assert!(err.contains("writing the log failed at t = "), "{err}");
    assert!(err.contains("stopping smoothly"), "{err}");
    assert_eq!(out.status.code(), Some(2), "{err}");
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains("stopped:    the log could not be written: smooth stop"),
        "a smooth stop: {stdout}"
    );
}

#[test]
fn the_ring_is_bounded() {
    for n in ["0", "4000000000", "many"] {
        let out = run(&[
            "run",
            "scripts/wave.rhai",
            "--backend",
            "kinematic",
            "--fast",
            "--ring",
            n,
        ]);
        assert_eq!(out.status.code(), Some(2), "--ring {n}");
        assert!(
            text(&out.stderr).contains("setpoints"),
            "--ring {n}: {}",
            text(&out.stderr)
        );
    }
}

#[test]
fn the_readme_script_passes_check() {
    let readme = std::fs::read_to_string("README.md").unwrap();
    let start = readme.find("```rhai\n").expect("a rhai block") + 8;
    let end = start + readme[start..].find("```").unwrap();
    // The README's script is scripts/tour.rhai, beside the table it plays.
    let tour = std::fs::read_to_string("scripts/tour.rhai").unwrap();
    assert_eq!(
        &readme[start..end],
        tour,
        "the README's script and scripts/tour.rhai differ"
    );
    let out = run(&["check", "scripts/tour.rhai"]);
    assert!(
        out.status.success(),
        "{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
}

#[test]
fn a_saturating_step_on_the_simulator_shows_in_the_log() {
    // The paper's simulator gains (kp 20 N·m/rad) with their ±2 N·m limit
    // (8.89 A) and the PD alone: a fast 60 mm step with 0.45 kg. The motion
    // itself needs less than the limit (a description keeping no current
    // margin lets the preflight's budget pass it), but the PD's transient
    // drives the currents to the limit.
    let dir = tempfile::tempdir().unwrap();
    let script = write(
        dir.path(),
        "step.rhai",
        // A fast 60 mm step within the jerk limit (a true jump is refused
        // by the preflight): 75 ms, minimum-jerk.
        "play(hold(0.3));\nplay(move_to(pose(#{ z: 60 }), 0.075).then(hold(0.625)).label(\"step\"));\n",
    );
    let from = "current_margin = 0.1";
    assert!(engine::robot::DEFAULT_DESCRIPTION.contains(from));
    let robot = write(
        dir.path(),
        "no_margin.toml",
        &engine::robot::DEFAULT_DESCRIPTION.replace(from, "current_margin = 0.0"),
    );
    let log = dir.path().join("step.csv");
    let out = run(&[
        "run",
        script.to_str().unwrap(),
        "--fast",
        "--gains",
        "paper_sim",
        "--control",
        "pd",
        "--payload",
        "0.45",
        "--robot",
        robot.to_str().unwrap(),
        "--log",
        log.to_str().unwrap(),
    ]);
    // It completes; a step that saturates may well be judged a failed
    // tracking (exit 3), which is the verdict's business, not this test's.
    assert!(
        matches!(out.status.code(), Some(0) | Some(3)),
        "{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    let l = Log::read(&log);
    l.assert_complete();
    let limit = 2.0 / 0.225;
    let saturated = l
        .col("flags")
        .iter()
        .filter(|f| {
            engine::log::TickFlags::from_bits(**f as u32)
                .intersects(engine::log::TickFlags::SATURATED)
        })
        .count();
    assert!(saturated > 0, "no tick at the current limit");
    for name in engine::robot::JOINT_NAMES {
        let peak = l
            .col(&format!("i_{name}_A"))
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(
            peak <= limit + 1e-9,
            "{name}: {peak} A over the {limit} A limit"
        );
    }
}

// ---------------------------------------------------------------------------
// A script can never crash or hang the engine: each class end to end, with
// and without the preflight (then the live run must refuse it itself).

/// `run` with a deadline: a hang fails the test instead of blocking it.
fn run_kinematic_within(script: &Path, flags: &[&str], log: &Path, secs: u64) -> Output {
    let mut cmd = bin();
    cmd.arg("run")
        .arg(script)
        .args(["--backend", "kinematic", "--fast"])
        .args(flags)
        .arg("--log")
        .arg(log)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped());
    let mut child = cmd.spawn().expect("mpscript runs");
    let t0 = std::time::Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if t0.elapsed().as_secs() > secs {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "mpscript run {} hung: {}{}",
                script.display(),
                text(&out.stdout),
                text(&out.stderr)
            );
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

#[test]
fn hostile_scripts_are_refused_before_arming_or_stopped_smoothly() {
    let dir = tempfile::tempdir().unwrap();
    let deep = "play(hold(0.5));\nlet m = sine(#{ axis: \"z\", amplitude: 5, freq: 1, duration: 3 });\nfor i in 0..20000 { m = m.scale(1.0); }\nplay(m);\n";
    write(
        dir.path(),
        "cyc_a.rhai",
        "import \"cyc_b\" as b;\nfn f() { 1 }\n",
    );
    write(
        dir.path(),
        "cyc_b.rhai",
        "import \"cyc_a\" as a;\nfn g() { 2 }\n",
    );
    let cases = [
        ("deep.rhai", deep, "nests combinators 201 deep"),
        (
            "cycle.rhai",
            "play(hold(0.5));\nimport \"cyc_a\" as a;\nplay(hold(0.5));\n",
            "import cycle",
        ),
        (
            "reentrant.rhai",
            "play(hold(0.5));\nplay(motion(1, |t| { play(hold(1)); pose(#{ z: t }) }));\n",
            "play() cannot be called inside a motion closure",
        ),
        (
            "long.rhai",
            "play(hold(0.5));\nplay(hold(1e30));\n",
            "a program may last at most 24.0 h",
        ),
    ];
    for (name, src, says) in cases {
        let script = write(dir.path(), name, src);
        // With the preflight: refused before anything moves.
        let log = dir.path().join(format!("{name}.pre.csv"));
        let out = run_kinematic_within(&script, &[], &log, 120);
        let all = text(&out.stdout) + text(&out.stderr).as_str();
        assert_eq!(out.status.code(), Some(2), "{name}: {all}");
        assert!(all.contains(says), "{name}: {all}");
        assert!(!log.exists(), "{name}: armed although refused");
        // Without it: the live run stops smoothly, with a complete log.
        let log = dir.path().join(format!("{name}.live.csv"));
        let out = run_kinematic_within(&script, &["--no-preflight"], &log, 120);
        let all = text(&out.stdout) + text(&out.stderr).as_str();
        assert_eq!(out.status.code(), Some(2), "{name}: {all}");
        assert!(all.contains(says), "{name}: {all}");
        if !log.exists() {
            // Imports are resolved when the script compiles: refused before arming.
            assert_eq!(name, "cycle.rhai", "{all}");
            continue;
        }
        assert!(all.contains("stopped:    script error"), "{name}: {all}");
        let l = Log::read(&log);
        l.assert_complete();
        assert!(
            l.max_jerk("z_mm") < 2.5e6,
            "{name}: jerk {}",
            l.max_jerk("z_mm")
        );
    }
}

#[test]
fn a_one_sample_move_is_refused_by_the_preflight_with_its_rate() {
    let dir = tempfile::tempdir().unwrap();
    let script = write(
        dir.path(),
        "spike.rhai",
        "play(move_to(pose(#{ z: 80 }), 0.001));\n",
    );
    let log = dir.path().join("spike.csv");
    let out = run_kinematic_within(&script, &[], &log, 120);
    let all = text(&out.stdout) + text(&out.stderr).as_str();
    assert_eq!(out.status.code(), Some(1), "{all}");
    assert!(all.contains("preflight refused to arm"), "{all}");
    assert!(
        all.contains("moves z by 80.000 mm in one sample: that needs 80000 mm/s"),
        "{all}"
    );
    assert!(!log.exists());
}

#[test]
fn an_unknown_control_mode_is_refused_before_arming() {
    let out = run_kinematic(
        Path::new("scripts/wave.rhai"),
        &["--fast", "--control", "nope"],
        None,
    );
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    let err = text(&out.stderr);
    assert!(
        err.contains("--control nope") && err.contains("pd, gravity or full"),
        "{err}"
    );
    assert!(
        !err.contains("preflight:"),
        "refused before the preflight: {err}"
    );
}

#[test]
fn a_payload_the_model_cannot_hold_is_refused_before_arming() {
    // 100 kg on the platform: gravity alone needs more than the feed-forward
    // bound (0.75 × 12 A) on the knees — and more than the 12 A limit, so
    // the PD alone is refused too. (A description that allows that payload.)
    let dir = tempfile::tempdir().unwrap();
    let text_of = engine::robot::DEFAULT_DESCRIPTION;
    assert!(text_of.contains("payload_max = "));
    let robot = write(
        dir.path(),
        "heavy.toml",
        &text_of
            .lines()
            .map(|l| {
                if l.starts_with("payload_max = ") {
                    "payload_max = 200.0".to_string()
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n"),
    );
    for mode in ["full", "gravity", "pd"] {
        let out = run_kinematic(
            Path::new("scripts/wave.rhai"),
            &[
                "--fast",
                "--payload",
                "100",
                "--control",
                mode,
                "--robot",
                robot.to_str().unwrap(),
            ],
            None,
        );
        assert_eq!(out.status.code(), Some(2), "{mode}: {}", text(&out.stderr));
        let err = text(&out.stderr);
        assert!(
            err.contains("100 kg payload needs") && err.contains("nothing moved"),
            "{mode}: {err}"
        );
    }
}

/// A run that completes with a segment's tracking worse than
/// `[limits] tracking_fail` exits with 3 and says which; within it, 0.
#[test]
fn failed_tracking_exits_3_with_the_verdict() {
    let dir = tempfile::tempdir().unwrap();
    let script = write(
        dir.path(),
        "sine.rhai",
        "play(sine(#{ axis: \"x\", amplitude: 10, freq: 2, duration: 2 }).label(\"x-sine\"));\n",
    );
    // the kinematic backend answers one tick late: 2 Hz × 1 ms ≈ 0.9 % of the amplitude
    let out = run_kinematic(&script, &["--fast"], None);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", text(&out.stderr));
    assert!(
        stdout.contains("verdict:") && stdout.contains("x-sine") && stdout.contains("good"),
        "{stdout}"
    );
    // the same run judged against a 0.1 % fail level
    let desc = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/engine/robot/solo12-platform.toml"
    ))
    .unwrap();
    let strict = desc.replace(
        "tracking_fail = { relative_rmse = 0.50, saturation = 0.10 }",
        "tracking_fail = { relative_rmse = 0.001, saturation = 0.10 }",
    );
    assert_ne!(desc, strict, "the description's tracking_fail line changed");
    let strict = strict.replace(
        "tracking_warn = { relative_rmse = 0.10, saturation = 0.01 }",
        "tracking_warn = { relative_rmse = 0.001, saturation = 0.01 }",
    );
    let robot = write(dir.path(), "strict.toml", &strict);
    let mut cmd = bin();
    cmd.arg("run")
        .arg(&script)
        .args(["--backend", "kinematic", "--fast", "--robot"])
        .arg(&robot);
    let out = cmd.output().unwrap();
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert_eq!(out.status.code(), Some(3), "{stdout}{stderr}");
    assert!(
        stdout.contains("x-sine") && stdout.contains("failed"),
        "{stdout}"
    );
    assert!(
        stderr.contains("tracking failed in x-sine") && stderr.contains("tracking_fail"),
        "{stderr}"
    );
}

#[test]
fn a_one_sample_step_without_preflight_is_jerk_limited_on_the_simulator() {
    // The 80 mm z step in one sample that the preflight refuses, run live:
    // the safety filter turns it into a move within `limits.velocity`,
    // `acceleration` and `jerk`. Without a preflight the run also brakes
    // ahead of any limit (a stop on the stop ramp, `limits.stop_acceleration`
    // and `stop_jerk`, from the commanded state must end within reach; 80 mm
    // is 6.6 mm short of the IK's bound): either way the simulated platform
    // stays within reach (the IK's bound along z, and the workspace box).
    use engine::kinematics::inverse;
    use engine::pose::Pose;
    use engine::robot::RobotModel;
    let model = RobotModel::default_model();
    let reach_z = {
        // The highest z the IK accepts (every joint and pivot limit).
        let ok = |z: f64| {
            inverse(
                &model,
                &Pose::from_relative(&model.home, [0.0, 0.0, z, 0.0, 0.0, 0.0]),
            )
            .is_ok()
        };
        let (mut lo, mut hi) = (0.0, model.limits.workspace_max[2] * 2.0);
        assert!(ok(lo) && !ok(hi));
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if ok(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    };
    let z_max = reach_z.min(model.limits.workspace_max[2]);
    assert!(z_max > 0.08, "the step's target is in reach: {z_max}");
    let dir = tempfile::tempdir().unwrap();
    let script = write(
        dir.path(),
        "spike.rhai",
        "play(move_to(pose(#{ z: 80 }), 0.001));\nplay(hold(0.5));\n",
    );
    let log = dir.path().join("spike.csv");
    let out = run(&[
        "run",
        script.to_str().unwrap(),
        "--fast",
        "--no-preflight",
        "--log",
        log.to_str().unwrap(),
    ]);
    let all = text(&out.stdout) + text(&out.stderr).as_str();
    match out.status.code() {
        Some(0) | Some(3) => {}
        Some(1) => assert!(all.contains("braked short of the limit"), "{all}"),
        _ => panic!("{all}"),
    }
    let l = Log::read(&log);
    l.assert_complete();
    let clamped = l
        .col("flags")
        .iter()
        .filter(|f| {
            engine::log::TickFlags::from_bits(**f as u32)
                .intersects(engine::log::TickFlags::CLAMP_ACC | engine::log::TickFlags::CLAMP_VEL)
        })
        .count();
    assert!(clamped > 0, "the step is limited");
    let dt = 1e-3;
    let z: Vec<f64> = l.col("setpoint_z_mm").iter().map(|v| v * 1e-3).collect();
    let lim = &model.limits;
    for w in z.windows(4) {
        let v = (w[3] - w[2]).abs() / dt;
        let a = (w[3] - 2.0 * w[2] + w[1]).abs() / (dt * dt);
        let j = (w[3] - 3.0 * w[2] + 3.0 * w[1] - w[0]).abs() / (dt * dt * dt);
        assert!(v <= lim.velocity[2] * (1.0 + 1e-6), "v {v}");
        assert!(a <= lim.acceleration[2] * (1.0 + 1e-6), "a {a}");
        assert!(j <= lim.jerk[2] * (1.0 + 1e-6), "j {j}");
    }
    let peak_set = z.iter().fold(f64::MIN, |m, v| m.max(*v));
    let peak = l.col("true_z_mm").iter().fold(f64::MIN, |m, v| m.max(*v)) * 1e-3;
    eprintln!("setpoint z at most {peak_set} m, true z at most {peak} m, bound {z_max} m");
    assert!(peak_set < z_max, "setpoint z {peak_set} m beyond {z_max} m");
    assert!(peak < z_max, "true z {peak} m beyond {z_max} m");
}

/// `./run.sh`, `./test.sh`, `.ci/run`, the README and the docs let cargo
/// find its own binary: none of their commands names a path under
/// `target/`, which moves with `CARGO_TARGET_DIR` (a shared target folder).
#[test]
fn the_commands_given_to_users_let_cargo_find_its_binary() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = vec![
        root.join("run.sh"),
        root.join("test.sh"),
        root.join(".ci/run"),
        root.join("README.md"),
    ];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    docs.sort();
    assert!(docs.len() > 5, "docs/ read");
    files.extend(docs);
    let mut found = Vec::new();
    for f in &files {
        let src = std::fs::read_to_string(f).unwrap();
        for (i, line) in src.lines().enumerate() {
            for bad in ["target/release/", "target/debug/", "./target/"] {
                if line.contains(bad) {
                    found.push(format!("{}:{}: {}", f.display(), i + 1, line.trim()));
                }
            }
        }
    }
    assert!(
        found.is_empty(),
        "paths under target/:\n{}",
        found.join("\n")
    );
    let run_sh = std::fs::read_to_string(root.join("run.sh")).unwrap();
    assert!(run_sh.contains("cargo run --release --locked"), "{run_sh}");
}

/// An open-ended script whose violation lies beyond the preflight's
/// horizon: the preflight passes what it checked and says the rest is
/// checked live; the look-ahead refuses the violation at least 1 s before
/// it would play, in the dry run's words (time, script line, limit, hint);
/// the platform stops smoothly short of it, no pose rejected; exit 1.
#[test]
fn an_open_ended_violation_beyond_the_horizon_is_refused_ahead_of_the_platform() {
    let dir = tempfile::tempdir().unwrap();
    // ±5 mm, then ±105 mm from t = 2 s: beyond a ball joint's pivot at 3.155 s.
    let script = write(
        dir.path(),
        "growing.rhai",
        "let a = 5;\nloop {\n    play(sine(#{ axis: \"z\", amplitude: a, freq: 1, duration: 2 }));\n    a += 100;\n}\n",
    );
    let dry = run(&["check", script.to_str().unwrap(), "--horizon", "10"]);
    assert_eq!(dry.status.code(), Some(1));
    let dry = text(&dry.stderr);
    let message = dry
        .lines()
        .find_map(|l| l.strip_prefix("error: "))
        .expect("the dry run's violation")
        .to_string();
    assert!(message.starts_with("pose at t = 3.155 s ("), "{message}");

    let log = dir.path().join("growing.csv");
    // The wall clock: the ring is 2 s of motion ahead of the platform.
    let out = run_kinematic(&script, &["--horizon", "1"], Some(&log));
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert_eq!(out.status.code(), Some(1), "{stdout}{stderr}");
    assert!(
        stderr.contains("preflight: the first 1.000 s of motion within every limit"),
        "{stderr}"
    );
    assert!(stderr.contains("checked live"), "{stderr}");
    let ahead: f64 = stderr
        .split("look-ahead: refused ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no refusal: {stderr}"));
    assert!(ahead >= 1.0, "refused only {ahead} s ahead: {stderr}");
    assert!(
        stderr.contains(&format!("error: the look-ahead refused: {message}")),
        "the dry run's message: {stderr}"
    );
    let l = Log::read(&log);
    l.assert_complete();
    let flags = l.col("flags");
    let rejected = engine::log::TickFlags::REJECTED.bits();
    assert!(
        flags.iter().all(|f| *f as u32 & rejected == 0),
        "a pose rejected"
    );
    assert!(
        flags
            .iter()
            .any(|f| engine::log::TickFlags::from_bits(*f as u32)
                .intersects(engine::log::TickFlags::STOPPING)),
        "no smooth stop"
    );
    // It came to rest before the refused pose's time (the motion starts at
    // once: its first pose is home), then held the stop's 0.2 s.
    let end = *l.col("t_s").last().unwrap();
    assert!(end < 3.155 + 0.2, "ran until {end} s");
    assert!(l.max_jerk("z_mm") < 2.5e6, "jerk {}", l.max_jerk("z_mm"));
}

/// A finite script shorter than the horizon: the preflight checks it whole
/// before anything moves, as it always did.
#[test]
fn a_finite_script_within_the_horizon_is_preflighted_whole() {
    let dir = tempfile::tempdir().unwrap();
    let script = write(
        dir.path(),
        "short.rhai",
        "play(sine(#{ axis: \"z\", amplitude: 5, freq: 1, duration: 1 }));\n",
    );
    let out = run_kinematic(&script, &["--fast", "--horizon", "10", "--no-log"], None);
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(
        stderr.contains("preflight: 1.000 s of motion within every limit and the current budget"),
        "{stderr}"
    );
    assert!(!stderr.contains("look-ahead"), "{stderr}");
    assert!(text(&out.stdout).contains("stopped:    end of script"));
}

#[test]
fn a_recipe_modules_closure_runs_and_two_fast_runs_are_byte_identical() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "lib1.rhai",
        "import \"lib2\" as l2;\n\
         fn bounce(h, d) { motion(d, |t| pose(#{ z: h * sin(3.14159 * t / d) })) }\n\
         private fn side(a, t) { a * l2::ease(t) }\n\
         fn sway(a, d) { motion(d, |t| pose(#{ y: side(a, t / d) })) }\n",
    );
    write(
        dir.path(),
        "lib2.rhai",
        "fn ease(u) { let s = sin(3.14159 * u); s * s }\n",
    );
    let script = write(
        dir.path(),
        "main.rhai",
        "import \"lib1\" as l;\nplay(l::bounce(5, 2).then(relative(l::sway(3, 1))));\n",
    );
    let (a, b) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
    for log in [&a, &b] {
        let out = run_kinematic(&script, &["--fast"], Some(log));
        assert!(
            out.status.success(),
            "{}{}",
            text(&out.stdout),
            text(&out.stderr)
        );
    }
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let l = Log::read(&a);
    l.assert_complete();
    let peak = |axis: &str| l.col(axis).iter().fold(0.0f64, |m, v| m.max(*v));
    assert!(
        (peak("target_z_mm") - 5.0).abs() < 1e-3,
        "{}",
        peak("target_z_mm")
    );
    assert!(
        (peak("target_y_mm") - 3.0).abs() < 1e-3,
        "{}",
        peak("target_y_mm")
    );
}

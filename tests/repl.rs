//! End-to-end tests of `mpscript repl` through a pseudo-terminal: each test
//! runs the REPL in its own tmux server (a real terminal, so the line editor
//! and its external printer are the ones a user gets), types commands,
//! asserts on the screen, then reads the run log.
//!
//! Without tmux the tests print why and skip.

use engine::log::read::RunLog;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_mpscript");

/// A REPL running in a private tmux server.
struct Repl {
    socket: String,
    dir: tempfile::TempDir,
    /// One session at a time: each arms a real-time control thread (SCHED_FIFO,
    /// a pinned core kept awake), and on a 2-core machine two of them starve
    /// the prompts' own threads.
    _one_at_a_time: std::sync::MutexGuard<'static, ()>,
}

static SESSIONS: std::sync::Mutex<()> = std::sync::Mutex::new(());

impl Repl {
    /// Start `mpscript repl --backend kinematic` with a log in a fresh folder;
    /// `None` (and a message) when tmux is missing.
    fn start(name: &str) -> Option<Repl> {
        Self::start_with(name, "")
    }

    /// Same, with more options for `mpscript repl`.
    fn start_with(name: &str, extra: &str) -> Option<Repl> {
        let r = Self::launch(
            name,
            &format!("repl --backend kinematic --log log.csv {extra}"),
        )?;
        r.wait_for("mp> ", 1, 20.0);
        Some(r)
    }

    /// `mpscript ARGS` in a terminal of its own, in a fresh folder (the
    /// working directory); `None` (and a message) when tmux is missing.
    fn launch(name: &str, args: &str) -> Option<Repl> {
        Self::launch_env(name, "", args)
    }

    /// [`Repl::launch`] with `env` (`VAR=value …`) in the process's
    /// environment.
    fn launch_env(name: &str, env: &str, args: &str) -> Option<Repl> {
        testkit::prerequisite(name, testkit::have("tmux")).ok()?;
        let one_at_a_time = SESSIONS.lock().unwrap_or_else(|e| e.into_inner());
        let dir = tempfile::tempdir().expect("temp dir");
        let socket = format!("mpscript-test-{}-{name}", std::process::id());
        let cmd = format!(
            "cd {d} && XDG_DATA_HOME={d}/data {env} {BIN} {args}; echo EXITED $?; sleep 600",
            d = dir.path().display(),
        );
        let ok = Command::new("tmux")
            .args([
                "-L",
                &socket,
                "new-session",
                "-d",
                "-x",
                "200",
                "-y",
                "50",
                &cmd,
            ])
            .status()
            .expect("run tmux")
            .success();
        assert!(ok, "tmux new-session failed");
        let _ = Command::new("tmux")
            .args(["-L", &socket, "set-option", "-g", "history-limit", "20000"])
            .status();
        Some(Repl {
            socket,
            dir,
            _one_at_a_time: one_at_a_time,
        })
    }

    fn log(&self) -> PathBuf {
        self.dir.path().join("log.csv")
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }

    fn tmux(&self, args: &[&str]) -> String {
        let out = Command::new("tmux")
            .args(["-L", &self.socket])
            .args(args)
            .output()
            .expect("run tmux");
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// Everything on the terminal so far.
    fn screen(&self) -> String {
        self.tmux(&["capture-pane", "-p", "-J", "-S", "-", "-t", "0"])
    }

    /// Wait until `needle` appears at least `n` times; the screen.
    fn wait_for(&self, needle: &str, n: usize, timeout_s: f64) -> String {
        let t0 = Instant::now();
        loop {
            let s = self.screen();
            if s.matches(needle).count() >= n {
                return s;
            }
            if t0.elapsed().as_secs_f64() > timeout_s {
                panic!("`{needle}` ×{n} did not appear within {timeout_s} s; the screen:\n{s}");
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Type a line and wait for the next prompt.
    fn line(&self, text: &str) -> String {
        let prompts = self.screen().matches("mp> ").count();
        self.tmux(&["send-keys", "-t", "0", "-l", text]);
        self.tmux(&["send-keys", "-t", "0", "Enter"]);
        self.wait_for("mp> ", prompts + 1, 10.0)
    }

    fn key(&self, key: &str) {
        self.tmux(&["send-keys", "-t", "0", key]);
    }

    /// The share of one core the `mpscript` process used over `d` (its user
    /// and system time from `/proc`, against the wall clock).
    fn cpu_share_over(&self, d: Duration) -> f64 {
        let shell: u32 = self
            .tmux(&["list-panes", "-t", "0", "-F", "#{pane_pid}"])
            .trim()
            .parse()
            .expect("the pane's pid");
        let pid = std::fs::read_dir("/proc")
            .unwrap()
            .flatten()
            .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
            .find(|&p| {
                proc_stat(p).is_some_and(|(name, f)| {
                    name == "mpscript" && f.get(1).and_then(|pp| pp.parse().ok()) == Some(shell)
                })
            })
            .expect("the mpscript process under the pane's shell");
        let ticks = || -> f64 {
            let (_, f) = proc_stat(pid).expect("the process is running");
            // utime and stime: fields 14 and 15, the 12th and 13th after the name.
            f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()
        };
        // Clock ticks per second (`getconf CLK_TCK`; 100 on Linux).
        let hz: f64 = Command::new("getconf")
            .arg("CLK_TCK")
            .output()
            .ok()
            .and_then(|o| String::from_utf8_lossy(&o.stdout).trim().parse().ok())
            .unwrap_or(100.0);
        let (c0, t0) = (ticks(), Instant::now());
        std::thread::sleep(d);
        (ticks() - c0) / hz / t0.elapsed().as_secs_f64()
    }

    /// Ctrl-D, then wait for the exit status.
    fn exit(&self) -> String {
        self.key("C-d");
        self.wait_for("EXITED", 1, 20.0)
    }

    /// The estimate line of the last `pose` output (mm, deg).
    fn estimate(&self) -> [f64; 6] {
        let s = self.line("pose");
        let line = s
            .lines()
            .rev()
            .find(|l| l.starts_with("estimate"))
            .expect("an estimate line");
        let nums: Vec<f64> = line
            .split_whitespace()
            .filter_map(|w| w.parse::<f64>().ok())
            .collect();
        assert_eq!(nums.len(), 6, "six numbers in {line}");
        std::array::from_fn(|i| nums[i])
    }
}

/// A process's name and the fields of `/proc/PID/stat` after it (the
/// state first), if it runs.
fn proc_stat(pid: u32) -> Option<(String, Vec<String>)> {
    let st = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let (head, tail) = st.rsplit_once(')')?;
    let name = head.split_once('(')?.1.to_string();
    Some((name, tail.split_whitespace().map(String::from).collect()))
}

impl Drop for Repl {
    fn drop(&mut self) {
        let _ = Command::new("tmux")
            .args(["-L", &self.socket, "kill-server"])
            .status();
    }
}

/// The log, read by the engine's reader.
struct Log(RunLog);

impl Log {
    fn read(path: &Path) -> Log {
        Log(RunLog::read(path).expect("the log exists and reads"))
    }

    fn col(&self, name: &str) -> Vec<f64> {
        self.0
            .column(name)
            .unwrap_or_else(|| panic!("no column {name}"))
    }
}

/// The tick printed by `timing on` for the last sent command.
fn last_sent_tick(screen: &str) -> u64 {
    let line = screen
        .lines()
        .rev()
        .find(|l| l.starts_with("sent at tick "))
        .expect("a `sent at tick` line");
    line["sent at tick ".len()..]
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

#[test]
fn jog_moves_the_estimate_by_5_mm() {
    let Some(r) = Repl::start("jog") else { return };
    let before = r.estimate();
    r.line("timing on");
    let s = r.line("jog z +5");
    let sent = last_sent_tick(&s);
    r.wait_for("done: jog z +5", 1, 10.0);
    std::thread::sleep(Duration::from_millis(100));
    let after = r.estimate();
    assert!(
        (after[2] - before[2] - 5.0).abs() < 0.1,
        "z moved {:.4} mm, not 5",
        after[2] - before[2]
    );
    for i in [0, 1, 3, 4, 5] {
        assert!((after[i] - before[i]).abs() < 0.01, "axis {i} moved");
    }
    r.exit();
    // In the log: the target starts to change after the line was sent, and
    // the estimate ends 5 mm up.
    let log = Log::read(&r.log());
    let z = log.col("target_z_mm");
    let first = (1..z.len()).find(|&k| z[k] != z[k - 1]).expect("z moved");
    assert!(
        first as u64 >= sent,
        "the motion began before the command was sent"
    );
    let est = log.col("est_z_mm");
    assert!((est[est.len() - 1] - 5.0).abs() < 0.1);
    println!(
        "latency: {} ms from Enter to the first setpoint change",
        first as u64 - sent
    );
}

#[test]
fn an_error_prints_a_message_and_does_not_move() {
    let Some(r) = Repl::start("error") else {
        return;
    };
    r.line("pose(");
    r.wait_for("error: syntax error", 1, 5.0);
    r.line("no_such_function(1)");
    r.wait_for("unknown function", 1, 5.0);
    r.line("jog z +500");
    r.wait_for("out of reach", 1, 5.0);
    r.line("jog q 1");
    r.wait_for("unknown axis `q`", 1, 5.0);
    let e = r.estimate();
    assert!(
        e.iter().all(|v| v.abs() < 1e-3),
        "the platform moved: {e:?}"
    );
    // The session goes on: a correct line still works.
    r.line("let a = 2 + 3; a");
    r.wait_for("\n5", 1, 5.0);
    // A pose value prints as a pose.
    r.line("home()");
    r.wait_for("pose(0, 0, 0, 0, 0, 0)", 1, 5.0);
    r.exit();
    let log = Log::read(&r.log());
    for name in [
        "target_x_mm",
        "target_z_mm",
        "target_roll_deg",
        "target_yaw_deg",
    ] {
        assert!(log.col(name).iter().all(|v| *v == 0.0), "{name} left home");
    }
}

#[test]
fn run_refuses_a_script_that_needs_too_much_current_before_anything_moves() {
    // A description carrying 1.2 kg: a 10 Hz ±20 mm heave, within every
    // kinematic limit, needs more current than the budget leaves.
    let robots = tempfile::tempdir().unwrap();
    let robot = robots.path().join("heavy.toml");
    let from = "mass = 0.0                          # kg";
    assert!(engine::robot::DEFAULT_DESCRIPTION.contains(from));
    std::fs::write(
        &robot,
        engine::robot::DEFAULT_DESCRIPTION.replace(from, "mass = 1.2"),
    )
    .unwrap();
    let Some(r) = Repl::start_with("budget", &format!("--robot {}", robot.display())) else {
        return;
    };
    let file = r.path().join("heave.rhai");
    std::fs::write(
        &file,
        "play(sine(#{ axis: \"z\", amplitude: 20, freq: 10, duration: 1 }));\n",
    )
    .unwrap();
    r.line(&format!("run {}", file.display()));
    let screen = r.wait_for("the platform did not move", 1, 20.0);
    assert!(screen.contains("A available"), "{screen}");
    // The same motion typed at the prompt: checked whole before any of it
    // is sent.
    r.line(r#"play(sine(#{ axis: "z", amplitude: 20, freq: 10, duration: 1 }))"#);
    let screen = r.wait_for("the platform did not move for it", 1, 20.0);
    assert!(screen.contains("beyond the"), "{screen}");
    let e = r.estimate();
    assert!(
        e.iter().all(|v| v.abs() < 1e-3),
        "the platform moved: {e:?}"
    );
    r.exit();
    let log = Log::read(&r.log());
    assert!(
        log.col("target_z_mm").iter().all(|v| *v == 0.0),
        "the target left home"
    );
}

/// An open-ended file at the prompt needs no flag: `run FILE` checks its
/// first ten minutes, says the rest is checked live, and plays it until
/// stopped.
#[test]
fn run_plays_an_open_ended_file_after_checking_its_horizon() {
    let Some(r) = Repl::start("open") else { return };
    let file = r.path().join("forever.rhai");
    std::fs::write(
        &file,
        "loop { play(sine(#{ axis: \"z\", amplitude: 5, freq: 1, duration: 2 })); }\n",
    )
    .unwrap();
    r.tmux(&[
        "send-keys",
        "-t",
        "0",
        "-l",
        &format!("run {}", file.display()),
    ]);
    r.tmux(&["send-keys", "-t", "0", "Enter"]);
    // 600 s of motion checked: a few seconds of an unoptimised build on a
    // loaded machine.
    let screen = r.wait_for("the rest is checked live", 1, 120.0);
    assert!(
        screen.contains("open-ended: the first 600.000 s checked, within every limit"),
        "{screen}"
    );
    let t0 = Instant::now();
    while r.estimate()[2].abs() < 0.5 {
        assert!(t0.elapsed() < Duration::from_secs(20), "it never moved");
        std::thread::sleep(Duration::from_millis(50));
    }
    r.line("stop");
    r.wait_for("stopped", 1, 10.0);
    r.exit();
}

/// Ticks after `from` until the target stops changing, and the largest
/// second and third differences of the z setpoint (mm per tick², tick³).
fn motion_end_and_smoothness(log: &Log, from: usize) -> (usize, f64, f64) {
    let z = log.col("target_z_mm");
    let last_change = (from.max(1)..z.len())
        .rev()
        .find(|&k| z[k] != z[k - 1])
        .unwrap_or(from);
    let s = log.col("setpoint_z_mm");
    let d2 = (2..s.len())
        .map(|k| (s[k] - 2.0 * s[k - 1] + s[k - 2]).abs())
        .fold(0.0, f64::max);
    let d3 = (3..s.len())
        .map(|k| (s[k] - 3.0 * s[k - 1] + 3.0 * s[k - 2] - s[k - 3]).abs())
        .fold(0.0, f64::max);
    (last_change, d2, d3)
}

/// A smooth stop stays within the robot's stop acceleration and jerk (the
/// control thread's own stop profile); cutting the sine would be a velocity
/// step of up to 0.063 mm per tick.
fn assert_smooth(d2: f64, d3: f64) {
    let l = engine::robot::RobotModel::default_model().limits;
    let dt = 1e-3;
    let (a, j) = (l.stop_acceleration[2] * 1e3, l.stop_jerk[2] * 1e3);
    assert!(
        d2 <= 1.05 * a * dt * dt,
        "second difference {d2} mm/tick²: beyond {a} mm/s²"
    );
    assert!(
        d3 <= 1.05 * j * dt * dt * dt,
        "third difference {d3} mm/tick³: beyond {j} mm/s³"
    );
}

const SINE: &str = r#"play(sine(#{ axis: "z", amplitude: 10, freq: 1, duration: 5 }))"#;

#[test]
fn stop_ends_a_sine_smoothly() {
    let Some(r) = Repl::start("stop") else { return };
    r.line("timing on");
    r.line(SINE);
    std::thread::sleep(Duration::from_millis(1500));
    let s = r.line("stop");
    let sine_tick = last_sent_tick(&s); // `stop` prints none: the sine's
    let s = r.wait_for("stopped", 1, 5.0);
    assert!(!s.contains("done: input"), "the sine ran to its end");
    std::thread::sleep(Duration::from_millis(300));
    r.exit();
    let log = Log::read(&r.log());
    let (end, d2, d3) = motion_end_and_smoothness(&log, sine_tick as usize);
    // Stopped within about 2 s of starting a 5 s sine (1.5 s + braking).
    assert!(
        end < sine_tick as usize + 2500,
        "the motion went on until tick {end} (the sine was sent at {sine_tick})"
    );
    assert_smooth(d2, d3);
}

#[test]
fn ctrl_c_stops_the_motion_and_the_prompt_survives() {
    let Some(r) = Repl::start("ctrlc") else {
        return;
    };
    r.line(SINE);
    std::thread::sleep(Duration::from_millis(1200));
    r.key("C-c");
    r.wait_for("stop (Ctrl-C)", 1, 5.0);
    r.wait_for("stopped", 1, 5.0);
    // The prompt still works.
    r.line("jog x +2");
    r.wait_for("done: jog x +2", 1, 10.0);
    std::thread::sleep(Duration::from_millis(100));
    let s = r.screen();
    assert!(!s.contains("done: input"), "the sine ran to its end");
    r.exit();
    let log = Log::read(&r.log());
    let (_, d2, d3) = motion_end_and_smoothness(&log, 0);
    assert_smooth(d2, d3);
}

#[test]
fn ctrl_d_exits_with_a_complete_log() {
    let Some(r) = Repl::start("ctrld") else {
        return;
    };
    r.line("jog y +3 over 0.2");
    r.wait_for("done: jog y +3", 1, 10.0);
    let s = r.exit();
    assert!(s.contains("EXITED 0"), "exit status: {s}");
    let ticks: u64 = s
        .lines()
        .find_map(|l| {
            let l = l.trim();
            let rest = l.strip_prefix("duration:")?;
            let inside = rest.split('(').nth(1)?;
            inside.split_whitespace().next()?.parse().ok()
        })
        .expect("the summary's tick count");
    let log = Log::read(&r.log());
    let tick = log.col("tick");
    assert_eq!(tick.len() as u64, ticks, "one row per tick");
    assert!(
        tick.iter().enumerate().all(|(i, t)| *t == i as f64),
        "ticks in order, none missing"
    );
    let y = log.col("est_y_mm");
    assert!((y[y.len() - 1] - 3.0).abs() < 0.1);
    // History was saved in the data folder.
    let h = std::fs::read_to_string(r.path().join("data/mpscript/history")).expect("history");
    assert!(h.contains("jog y +3 over 0.2"));
}

/// Latency from Enter on `jog z ±1` to the first setpoint change on the
/// control thread, in ticks (ms), from the engine time printed at Enter and
/// the log. A measurement, not a check: run it with
/// `cargo test --test repl latency -- --ignored --nocapture`
/// (`REPL_IDLE_LEAD=N` sets `--idle-lead N`).
#[test]
#[ignore]
fn latency() {
    let extra = "";
    let Some(r) = Repl::start_with("latency", extra) else {
        return;
    };
    r.line("timing on");
    let mut sent = Vec::new();
    for k in 0..20 {
        let s = r.line(if k % 2 == 0 {
            "jog z +1 over 0.2"
        } else {
            "jog z -1 over 0.2"
        });
        sent.push(last_sent_tick(&s) as usize);
        r.wait_for("done: jog z", k + 1, 10.0);
        std::thread::sleep(Duration::from_millis(50 + 37 * (k as u64 % 5)));
    }
    r.exit();
    let z = Log::read(&r.log()).col("target_z_mm");
    let mut lat: Vec<usize> = sent
        .iter()
        .map(|&t| {
            (t + 1..z.len())
                .find(|&k| z[k] != z[k - 1])
                .expect("a change")
                - t
        })
        .collect();
    lat.sort();
    println!(
        "latency over {} jogs {extra}: min {} ms, median {} ms, max {} ms",
        lat.len(),
        lat[0],
        lat[lat.len() / 2],
        lat[lat.len() - 1]
    );
}

#[test]
fn estop_ends_the_engine_in_safe_mode_and_arm_starts_another() {
    let Some(r) = Repl::start("estop") else {
        return;
    };
    r.line(SINE);
    std::thread::sleep(Duration::from_millis(800));
    r.tmux(&["send-keys", "-t", "0", "-l", "estop"]);
    r.tmux(&["send-keys", "-t", "0", "Enter"]);
    let s = r.wait_for("`arm` starts it again", 1, 20.0);
    assert!(s.contains("stopped:    emergency stop"), "{s}");
    // The engine's last message ends its line: the summary starts its own.
    assert!(
        s.lines().any(|l| l.starts_with("run summary")) && !s.contains("stoppedrun summary"),
        "{s}"
    );
    let log = Log::read(&r.log());
    let flags = log.col("flags");
    let safe = engine::log::TickFlags::SAFE.bits();
    assert!(
        flags.iter().any(|f| *f as u32 & safe != 0),
        "no tick in safe mode"
    );
    assert!(
        flags[flags.len() - 1] as u32 & safe != 0,
        "did not end in safe mode"
    );
    // Without the engine a command is refused; `arm` starts a new one on
    // a fresh backend, logging to the session log's name with `-2`.
    r.tmux(&["send-keys", "-t", "0", "-l", "jog z +2"]);
    r.key("Enter");
    r.wait_for("type `arm` first", 1, 10.0);
    // (The screen is the whole scrollback: counts include the first engine's.)
    let prompts = r.screen().matches("mp> ").count();
    r.tmux(&["send-keys", "-t", "0", "-l", "arm"]);
    r.key("Enter");
    r.wait_for("`help` for commands", 2, 20.0);
    r.wait_for("mp> ", prompts + 1, 20.0);
    r.line("jog z +2");
    r.wait_for("done: jog z +2", 1, 10.0);
    std::thread::sleep(Duration::from_millis(100));
    let e = r.estimate();
    assert!(
        (e[2] - 2.0).abs() < 0.1,
        "z = {} mm after the re-armed jog",
        e[2]
    );
    // Ctrl-D at the stopped prompt after a second estop: exit 130.
    r.tmux(&["send-keys", "-t", "0", "-l", "estop"]);
    r.tmux(&["send-keys", "-t", "0", "Enter"]);
    r.wait_for("`arm` starts it again", 2, 20.0);
    let s = r.exit();
    assert!(s.contains("EXITED 130"), "{s}");
    let second = r.log().with_file_name("log-2.csv");
    let log = Log::read(&second);
    let z = log.col("target_z_mm");
    assert!(
        z.iter().any(|v| (v - 2.0).abs() < 1e-6),
        "the second log has the jog"
    );
}

#[test]
fn continuous_jog_moves_while_a_key_is_held_and_stops_on_release() {
    let Some(r) = Repl::start("keyjog") else {
        return;
    };
    r.tmux(&["send-keys", "-t", "0", "-l", "jog"]);
    r.key("Enter");
    r.wait_for("continuous jog at 20.0 mm/s", 1, 10.0);
    // PageUp held for 1 s (auto-repeat every 40 ms), then Shift+Up briefly.
    // On a loaded machine each key takes longer to send: the bounds below
    // use the time the keys really took.
    let t0 = std::time::Instant::now();
    for _ in 0..25 {
        r.key("PageUp");
        std::thread::sleep(Duration::from_millis(40));
    }
    let held = t0.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_millis(1500));
    for _ in 0..5 {
        r.key("S-Up");
        std::thread::sleep(Duration::from_millis(40));
    }
    std::thread::sleep(Duration::from_millis(1500));
    r.key("Escape");
    r.wait_for("left the continuous jog", 1, 10.0);
    let e = r.estimate();
    // 20 mm/s while the repeats came, plus the release gap (150 ms after
    // the last repeat, 650 ms after a first press); a repeat later than the
    // gap (a loaded machine) releases the key for a while: half of it at least.
    let (lo, hi) = (0.5 * 20.0 * held, 20.0 * (held + 0.65) + 2.0);
    assert!(
        e[2] > lo && e[2] < hi,
        "z = {} mm, keys held {held:.2} s",
        e[2]
    );
    assert!(e[4] > 1.0 && e[4] < 10.0, "pitch = {} deg", e[4]);
    for i in [0, 1, 3, 5] {
        assert!(e[i].abs() < 0.01, "axis {i} moved: {e:?}");
    }
    r.exit();
    let log = Log::read(&r.log());
    let z = log.col("target_z_mm");
    // At rest before Esc: the last second of the jog holds still.
    let last_change = (1..z.len()).rev().find(|&k| z[k] != z[k - 1]).unwrap();
    let pitch = log.col("target_pitch_deg");
    let pitch_end = (1..pitch.len())
        .rev()
        .find(|&k| pitch[k] != pitch[k - 1])
        .unwrap();
    assert!(
        last_change < pitch_end,
        "z still moved after the pitch keys"
    );
    // The jog's own profile (the target) speeds up and slows down within
    // the jog's jerk; what was commanded (the setpoint) within the stop
    // limits whatever happened; and the control thread, which makes the
    // jog itself, never ran dry.
    let limits = engine::robot::RobotModel::default_model().limits;
    let j = limits.jog_jerk[2] * 1e3 * 1e-9;
    let d3_target = (3..z.len())
        .map(|k| (z[k] - 3.0 * z[k - 1] + 3.0 * z[k - 2] - z[k - 3]).abs())
        .fold(0.0, f64::max);
    assert!(
        d3_target <= 1.001 * j,
        "target third difference {d3_target} mm/tick³ > {j}"
    );
    let (_, d2, d3) = motion_end_and_smoothness(&log, 0);
    assert_smooth(d2, d3);
    let flags = log.col("flags");
    let underruns = flags
        .iter()
        .filter(|f| {
            engine::log::TickFlags::from_bits(**f as u32)
                .intersects(engine::log::TickFlags::UNDERRUN)
        })
        .count();
    assert_eq!(underruns, 0, "underruns during a jog");
    assert!(
        flags
            .iter()
            .any(|f| engine::log::TickFlags::from_bits(*f as u32)
                .intersects(engine::log::TickFlags::JOG)),
        "the control thread made the jog"
    );
}

/// In the continuous jog, `2` chooses steps of 1 mm (0.5° for
/// rotations): one tap of PageUp moves z by exactly 1 mm, one of
/// Shift+Right rolls 0.5°; `0` goes back to the continuous jog and
/// `jog speed 500` is held to the fastest the keys allow.
#[test]
fn a_tap_in_step_mode_moves_one_step() {
    let Some(r) = Repl::start("keystep") else {
        return;
    };
    r.line("jog speed 500");
    r.wait_for("continuous jog at 100.0 mm/s", 1, 10.0);
    r.line("jog speed 20 10");
    r.tmux(&["send-keys", "-t", "0", "-l", "jog"]);
    r.key("Enter");
    r.wait_for("continuous jog at 20.0 mm/s", 2, 10.0);
    r.key("2");
    r.wait_for("jog in steps of 1 mm, 0.5 deg", 1, 10.0);
    r.key("PageUp");
    std::thread::sleep(Duration::from_millis(1200));
    r.key("S-Right");
    std::thread::sleep(Duration::from_millis(1200));
    r.key("0");
    r.wait_for("jog in continuous", 1, 10.0);
    r.key("Escape");
    r.wait_for("left the continuous jog", 1, 10.0);
    let e = r.estimate();
    assert!(
        (e[2] - 1.0).abs() < 1e-3,
        "z = {} mm after one 1 mm step",
        e[2]
    );
    assert!(
        (e[3] - 0.5).abs() < 1e-3,
        "roll = {} deg after one 0.5° step",
        e[3]
    );
    for i in [0, 1, 4, 5] {
        assert!(e[i].abs() < 1e-3, "axis {i} moved: {e:?}");
    }
    r.exit();
}

#[test]
fn now_replaces_a_sine_with_a_smooth_blend() {
    let Some(r) = Repl::start("now") else { return };
    r.line(SINE);
    std::thread::sleep(Duration::from_millis(1200));
    r.line("jog x +5 now");
    r.wait_for("replaced the running motion", 1, 5.0);
    r.wait_for("done: jog x +5", 1, 10.0);
    std::thread::sleep(Duration::from_millis(100));
    assert!(
        !r.screen().contains("done: input"),
        "the sine ran to its end"
    );
    let e = r.estimate();
    assert!((e[0] - 5.0).abs() < 0.1, "x = {} mm", e[0]);
    // A script file in place of a running sine.
    let file = r.path().join("up.rhai");
    std::fs::write(&file, "play(move_to(pose(#{ y: 2 }), 0.5));\n").unwrap();
    r.line(SINE);
    std::thread::sleep(Duration::from_millis(700));
    r.line(&format!("run {} now", file.display()));
    r.wait_for("replaced the running motion", 2, 5.0);
    r.wait_for("done: run", 1, 10.0);
    std::thread::sleep(Duration::from_millis(100));
    let e = r.estimate();
    assert!((e[1] - 2.0).abs() < 0.1 && e[0].abs() < 0.1, "{e:?}");
    r.exit();
    let log = Log::read(&r.log());
    let (_, d2, d3) = motion_end_and_smoothness(&log, 0);
    assert_smooth(d2, d3);
    // A blend, not a stop: when the jog begins (x starts to move), z is
    // still in the sine's motion. A stop first would have brought it to rest
    // (speed and acceleration both zero, the stop profile ends that way);
    // at the sine's crest the speed is near zero but the acceleration is
    // the sine's full 395 mm/s², so either one shows the blend.
    let z = log.col("setpoint_z_mm");
    let x = log.col("setpoint_x_mm");
    let k = (2..x.len())
        .find(|&k| (x[k] - x[0]).abs() > 1e-3)
        .expect("x moved");
    let vz = (z[k] - z[k - 1]) / 1e-3;
    let az = (z[k] - 2.0 * z[k - 1] + z[k - 2]) / 1e-6;
    // (Unless the script thread fell behind at the hand-over: then the
    // control thread held, flag 1, which a loaded machine may cause.)
    let flags = log.col("flags");
    let held = flags[k.saturating_sub(100)..k]
        .iter()
        .any(|f| *f as u32 & 1 != 0);
    assert!(
        held || vz.abs() > 1.0 || az.abs() > 50.0,
        "z at {vz} mm/s and {az} mm/s² when the jog began (tick {k}); z {:?}",
        &z[k.saturating_sub(5)..k + 1]
    );
}

#[test]
fn log_start_and_stop_write_a_second_log_and_jogs_are_functions() {
    let Some(r) = Repl::start("sidelog") else {
        return;
    };
    let part = r.path().join("part.csv");
    r.line(&format!("log start {}", part.display()));
    r.wait_for("logging to", 1, 5.0);
    r.line(r#"jog("z", 3); jog("roll", -2, 0.5)"#);
    r.wait_for("done: input", 1, 10.0);
    std::thread::sleep(Duration::from_millis(100));
    let s = r.line("log stop");
    assert!(s.contains("rows, t ="), "{s}");
    let e = r.estimate();
    assert!(
        (e[2] - 3.0).abs() < 0.1 && (e[3] + 2.0).abs() < 0.01,
        "{e:?}"
    );
    r.line("go_to(pose(0, 0, 500, 0, 0, 0))");
    r.wait_for("out of reach", 1, 5.0);
    r.line("go_home()");
    r.wait_for("done: input", 2, 10.0);
    r.exit();
    let whole = Log::read(&r.log());
    let side = Log::read(&part);
    let header = |p: &Path| {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .next()
            .map(String::from)
    };
    assert_eq!(header(&part), header(&r.log()));
    let ticks = side.col("tick");
    assert!(
        ticks.windows(2).all(|w| w[1] == w[0] + 1.0),
        "ticks missing"
    );
    assert!(ticks.len() > 800, "{} rows", ticks.len());
    let z = side.col("target_z_mm");
    assert!(z[0].abs() < 1e-9 && (z[z.len() - 1] - 3.0).abs() < 1e-6);
    // The same rows as the whole session's log.
    let first = ticks[0] as usize;
    let wz = whole.col("target_z_mm");
    assert_eq!(&wz[first..first + z.len()], &z[..]);
    assert!(wz[wz.len() - 1].abs() < 1e-9, "home at the end");
}

/// `speed 200%` typed while a 4 s goto plays: the goto itself speeds up
/// (a feed override, ramped over 0.5 s) and ends at its target, smoothly.
/// Done after 2.125 s + half the time it had played when the speed changed
/// (4 s unchanged); typed 1 s in, the bounds allow it to land from 0.85 s
/// to 2.5 s in.
#[test]
fn speed_acts_on_the_motion_playing_now() {
    let Some(r) = Repl::start("feed") else { return };
    r.line("timing on");
    let s = r.line("goto z 10 over 4");
    let tick = last_sent_tick(&s);
    std::thread::sleep(Duration::from_millis(1000));
    let s = r.line("speed 200%");
    assert!(s.contains("the motion playing now ramps to it"), "{s}");
    let s = r.wait_for("done: goto", 1, 10.0);
    let line = s.lines().find(|l| l.starts_with("done: goto")).unwrap();
    let seconds: f64 = line
        .trim_start_matches("done: goto (")
        .trim_end_matches(" s)")
        .parse()
        .unwrap_or_else(|_| panic!("no duration in `{line}`"));
    assert!(
        (2.55..3.375).contains(&seconds),
        "the 4 s goto took {seconds} s"
    );
    let e = r.estimate();
    assert!((e[2] - 10.0).abs() < 1e-3, "z = {} mm", e[2]);
    r.exit();
    let log = Log::read(&r.log());
    let (_, d2, d3) = motion_end_and_smoothness(&log, tick as usize);
    assert_smooth(d2, d3);
}

/// An operator's habits at the prompt, through the terminal: `run FILE`
/// refuses a file out of reach before anything moves, names a file's own
/// errors, imports from the file's folder; a partial `goto` keeps the other
/// axes and `at` sets its speed; `time()` is the engine's; `help` explains a
/// verb and a recipe (with an example call); `status` says paused.
#[test]
fn run_goto_help_time_and_status_as_an_operator_types_them() {
    let Some(r) = Repl::start("operator") else {
        return;
    };
    // Idle at the prompt, the control loop sleeps between ticks at rest: a
    // small share of a core (measured 6 %; 102 % when it spun), asserted
    // below half of one.
    let busy = r.cpu_share_over(Duration::from_secs(2));
    eprintln!("idle prompt: {:.1} % of a core", busy * 100.0);
    assert!(
        busy < 0.5,
        "an idle prompt used {:.0} % of a core",
        busy * 100.0
    );
    let dir = r.path().join("work");
    std::fs::create_dir(&dir).unwrap();
    let put = |name: &str, src: &str| {
        let p = dir.join(name);
        std::fs::write(&p, src).unwrap();
        p.display().to_string()
    };
    put(
        "mine.rhai",
        "fn nudge() { move_to(pose(#{ z: 2 }), 0.1) }\n",
    );
    let reach = put(
        "reach.rhai",
        "play(move_to(pose(#{ x: 60, roll: 20 }), 1));\n",
    );
    let bad = put("bad.rhai", "play(hold(0.05));\nplay(no_such_motion(1));\n");
    let good = put(
        "good.rhai",
        "import \"mine\" as mine;\nplay(mine::nudge());\n",
    );

    let s = r.line(&format!("run {reach}"));
    let s = if s.contains("the platform did not move") {
        s
    } else {
        r.wait_for("the platform did not move", 1, 20.0)
    };
    assert!(s.contains(&format!("run {reach}: refused")), "{s}");
    r.line(&format!("run {bad}"));
    let s = r.wait_for(&format!("{bad}:2:"), 1, 20.0);
    assert!(
        s.contains("no_such_motion") && !s.contains("<input>"),
        "{s}"
    );
    r.line(&format!("run {good}"));
    r.wait_for(&format!("done: run {good}"), 1, 20.0);

    r.line("goto z 10");
    let s = r.wait_for("done: goto", 1, 20.0);
    // The engine's message, printed while the prompt waited, lands above
    // the prompt: the prompt is the last line, alone.
    std::thread::sleep(Duration::from_millis(200));
    let s = if s.lines().rev().find(|l| !l.trim().is_empty()) == Some("mp>") {
        s
    } else {
        r.screen()
    };
    let lines: Vec<&str> = s.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.last().map(|l| l.trim_end()), Some("mp>"), "{s}");
    assert!(!s.contains("mp> done:"), "{s}");
    r.line("goto x 5 at 20");
    let s = r.wait_for("done: goto", 2, 20.0);
    let last = s.lines().rfind(|l| l.starts_with("done: goto")).unwrap();
    // A minimum-jerk move peaks at 1.875 times its mean speed: 5 mm at a
    // peak of 20 mm/s takes 0.469 s.
    assert!(last.contains("(0.469 s)"), "{last}");
    let e = r.estimate();
    let want = [5.0, 0.0, 10.0, 0.0, 0.0, 0.0];
    for i in 0..6 {
        assert!(
            (e[i] - want[i]).abs() < 1e-3,
            "estimate {e:?}, want {want:?}"
        );
    }

    let s = r.line("time()");
    let t: f64 = s
        .lines()
        .rev()
        .filter_map(|l| l.trim().parse().ok())
        .next()
        .unwrap_or_else(|| panic!("no time in:\n{s}"));
    let status = r.line("status");
    let engine_t: f64 = status
        .lines()
        .rev()
        .find_map(|l| {
            l.strip_prefix("phase ")
                .and_then(|l| l.split("  t ").nth(1))
        })
        .and_then(|l| l.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no engine time in:\n{status}"));
    assert!(
        t > 1.0 && t <= engine_t,
        "time() {t} s, then the engine at {engine_t} s"
    );

    let s = r.line("help goto");
    assert!(
        s.contains("goto AXIS VALUE") && s.contains("at MM/S"),
        "{s}"
    );
    let s = r.line("help shapes::helix");
    assert!(
        s.contains("shapes::helix(radius, height, freq, turns)")
            && s.contains("e.g. shapes::helix(15, 10, 0.5, 3)"),
        "{s}"
    );

    r.line("goto z 0 over 4");
    std::thread::sleep(Duration::from_millis(300));
    r.line("pause");
    std::thread::sleep(Duration::from_millis(500));
    let s = r.line("status");
    assert!(
        s.lines().rev().any(|l| l.starts_with("phase paused")),
        "{s}"
    );
    r.line("resume");
    r.wait_for("done: goto", 3, 20.0);
    r.exit();
}

/// `mpscript run` on a terminal: its progress line names every axis (x, y,
/// z, roll, pitch, yaw: "y" once stood for both y and yaw).
#[test]
fn the_progress_line_of_a_run_names_every_axis() {
    let scripts = tempfile::tempdir().unwrap();
    let script = scripts.path().join("z.rhai");
    std::fs::write(
        &script,
        "play(sine(#{ axis: \"z\", amplitude: 5, freq: 1, duration: 4 }));\n",
    )
    .unwrap();
    let run = format!("run {} --backend kinematic --no-log", script.display());
    let Some(r) = Repl::launch("progress", &run) else {
        return;
    };
    let s = r.wait_for("underruns", 1, 20.0);
    let line = s
        .lines()
        .find(|l| l.contains("underruns"))
        .expect("the progress line");
    for word in [
        " x ", " y ", " z ", " mm ", "roll ", "pitch ", "yaw ", "|I|max",
    ] {
        assert!(line.contains(word), "`{word}` missing from `{line}`");
    }
    let s = r.wait_for("EXITED", 1, 30.0);
    assert!(s.contains("EXITED 0"), "{s}");
}

/// A WebSocket client of `repl --listen` / `run --listen`.
type Ws = tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<std::net::TcpStream>>;

/// The protocol's address a `--listen` run printed (`ws://ADDR/control`).
fn listen_addr(screen: &str) -> String {
    let rest = screen
        .split("remote control: ws://")
        .nth(1)
        .expect("the line that says where the protocol is served");
    rest.split('/').next().unwrap().to_string()
}

fn ws_client(addr: &str, name: &str) -> (Ws, serde_json::Value) {
    let (mut ws, _) = tungstenite::connect(format!("ws://{addr}/control")).expect("connect");
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    }
    ws_send(
        &mut ws,
        serde_json::json!({"op":"hello","client":name,"version":1}),
    );
    let w = ws_next(&mut ws, "welcome");
    (ws, w)
}

fn ws_send(ws: &mut Ws, v: serde_json::Value) {
    ws.send(tungstenite::Message::text(v.to_string()))
        .expect("send");
}

/// The next message whose op is `op` (others skipped), within 5 s.
fn ws_next(ws: &mut Ws, op: &str) -> serde_json::Value {
    let deadline = Instant::now() + Duration::from_secs(5);
    while Instant::now() < deadline {
        match ws.read() {
            Ok(tungstenite::Message::Text(t)) => {
                let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap();
                if v["op"] == op {
                    return v;
                }
            }
            Ok(_) => {}
            Err(e) => panic!("waiting for {op}: {e}"),
        }
    }
    panic!("no {op} within 5 s");
}

#[test]
fn listen_shares_control_between_the_prompt_and_a_client() {
    let Some(r) = Repl::start_with("listen", "--listen 127.0.0.1:0") else {
        return;
    };
    let addr = listen_addr(&r.screen());
    let (mut ws, w) = ws_client(&addr, "experiment");
    assert!(w["controller"].is_null(), "nobody has control yet: {w}");

    // A motion command at the prompt takes control for it.
    r.line("jog z +2");
    r.wait_for("done: jog z +2", 1, 10.0);
    let s = r.line("status");
    assert!(s.contains("control: the prompt"), "{s}");
    let (_, w2) = ws_client(&addr, "watcher");
    assert_eq!(w2["controller"], "the prompt", "{w2}");
    ws_send(&mut ws, serde_json::json!({"op":"acquire","id":1}));
    let e = ws_next(&mut ws, "error");
    assert_eq!(e["code"], "busy", "{e}");
    assert!(e["message"].as_str().unwrap().contains("the prompt"), "{e}");

    // The prompt releases it; the client takes it and drives.
    let s = r.line("release");
    assert!(s.contains("released control"), "{s}");
    ws_send(&mut ws, serde_json::json!({"op":"acquire","id":2}));
    ws_next(&mut ws, "acquired");
    let z0 = r.estimate()[2];
    let s = r.line("jog z +1");
    assert!(
        s.contains("error: experiment has control"),
        "the prompt is refused with the holder's name: {s}"
    );
    let s = r.line("status");
    assert!(s.contains("control: experiment"), "{s}");
    for k in 0..600 {
        let z = 2.0 + 3.0 * (k as f64 / 600.0);
        ws_send(&mut ws, serde_json::json!({"op":"pose","pose":{"z": z}}));
        std::thread::sleep(Duration::from_millis(2));
    }
    ws_send(&mut ws, serde_json::json!({"op":"release"}));
    ws_next(&mut ws, "released");
    std::thread::sleep(Duration::from_millis(500));
    let z1 = r.estimate()[2];
    assert!(
        z1 - z0 > 2.0,
        "the client's stream moved the platform up (z {z0:.2} → {z1:.2} mm), the prompt's refused jog did not run"
    );
    // Control is free again: the prompt takes it back by moving.
    r.line("jog z -1");
    r.wait_for("done: jog z -1", 1, 10.0);
    let s = r.line("status");
    assert!(s.contains("control: the prompt"), "{s}");
    drop(ws);
    let out = r.exit();
    assert!(out.contains("serve summary"), "{out}");
    assert!(
        out.contains("control     the prompt") && out.contains("control     experiment"),
        "the summary says who had control when: {out}"
    );
}

/// `repl --ros2`: the node shares the prompt's control token; `~/status`
/// names the prompt while it holds it, the prompt's `status` names the node.
#[cfg(feature = "ros2")]
#[test]
fn ros2_shares_control_with_the_prompt() {
    use ros2::msg::{DiagnosticStatus, PoseStamped, Time};
    use ros2_client::qos::{History, WhenFull};
    use ros2_client::{
        Context, ContextOptions, MessageTypeName, Name, NodeName, NodeOptions, QosProfile,
    };
    // A domain of its own (tests/ros2.rs uses 100–219).
    let domain = 225 + (std::process::id() % 8) as u16;
    let Some(r) = Repl::launch_env(
        "ros2",
        &format!("ROS_DOMAIN_ID={domain}"),
        "repl --backend kinematic --log log.csv --ros2",
    ) else {
        return;
    };
    let screen = r.wait_for("mp> ", 1, 30.0);
    assert!(
        screen.contains(&format!("ROS 2 node /mpscript on domain {domain}")),
        "{screen}"
    );
    let context = Context::with_options(ContextOptions::new().domain_id(domain)).unwrap();
    let mut node = context
        .new_node(
            NodeName::new("/", "lab_peer").unwrap(),
            NodeOptions::new().enable_rosout(false),
        )
        .unwrap();
    let reliable = QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .history(History::KeepLast { depth: 20 });
    let best_effort = QosProfile::subscription_default()
        .reliability_best_effort()
        .history(History::KeepLast { depth: 100 });
    let topic = |node: &mut ros2_client::Node, base: &str, pkg: &str, ty: &str, q: &QosProfile| {
        node.create_topic(
            &Name::new("/mpscript", base).unwrap(),
            MessageTypeName::new(pkg, ty),
            q,
        )
        .unwrap()
    };
    let t = topic(
        &mut node,
        "status",
        "diagnostic_msgs",
        "DiagnosticStatus",
        &reliable,
    );
    let status = node
        .create_subscription::<DiagnosticStatus>(&t, None)
        .unwrap();
    let t = topic(
        &mut node,
        "pose",
        "geometry_msgs",
        "PoseStamped",
        &best_effort,
    );
    let pose = node.create_subscription::<PoseStamped>(&t, None).unwrap();
    let t = topic(
        &mut node,
        "pose_cmd",
        "geometry_msgs",
        "PoseStamped",
        &reliable,
    );
    let cmd = node.create_publisher::<PoseStamped>(&t, None).unwrap();
    let newest_status = |want: &dyn Fn(&DiagnosticStatus) -> bool, what: &str| {
        let t0 = Instant::now();
        loop {
            while let Ok(Some((st, _))) = status.take() {
                if want(&st) {
                    return st;
                }
            }
            assert!(t0.elapsed() < Duration::from_secs(20), "{what} within 20 s");
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    let value = |st: &DiagnosticStatus, k: &str| st.value(k).unwrap_or("").to_string();
    let home = {
        let t0 = Instant::now();
        loop {
            if let Ok(Some((m, _))) = pose.take() {
                break m;
            }
            assert!(t0.elapsed() < Duration::from_secs(20), "a measured pose");
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    let stream = |dz: f64, for_ms: u64| {
        let mut up = home.clone();
        up.pose.position.z += dz;
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_millis(for_ms) {
            up.header.stamp = Time::from_secs(
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .unwrap()
                    .as_secs_f64(),
            );
            cmd.publish(up.clone()).unwrap();
            std::thread::sleep(Duration::from_millis(10));
        }
    };

    // The prompt moves: it holds control, and ~/status says so.
    r.line("jog z +2");
    r.wait_for("done: jog z +2", 1, 10.0);
    newest_status(
        &|st| value(st, "controller") == "the prompt",
        "the prompt named",
    );
    // The node's stream is refused while the prompt holds control.
    stream(0.005, 500);
    let st = newest_status(&|st| value(st, "refused_busy") != "0", "busy counted");
    assert_eq!(value(&st, "forwarded"), "0", "{st:?}");

    // Released at the prompt: the stream takes control and moves.
    let s = r.line("release");
    assert!(s.contains("released control"), "{s}");
    let z0 = r.estimate()[2];
    stream(0.005, 1500);
    let s = r.line("status");
    assert!(s.contains("control: ros2:/mpscript"), "{s}");
    let z1 = r.estimate()[2];
    assert!(
        z1 - z0 > 2.0,
        "the stream moved the platform: z {z0:.2} → {z1:.2} mm"
    );
    let out = r.exit();
    assert!(out.contains("ros2 node /mpscript"), "{out}");
}

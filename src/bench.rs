//! `mpscript bench`: measured performance of the engine on this machine.
//!
//! - `mpscript bench loop [SECONDS]`: the 1 kHz loop under the wall clock on
//!   the kinematic backend, with a script streaming a sine; prints the
//!   period-error histogram and deadline misses (`--spin MS` sets how long
//!   it spins before each deadline instead of sleeping).
//! - `mpscript bench stalls [SECONDS]`: the machine itself: a SCHED_FIFO
//!   thread on the control core spins and counts the gaps it sees, the floor
//!   of any loop's lateness here.
//! - `mpscript bench fast [SECONDS]`: the same engine under the virtual clock
//!   (script sampling + ring + tick with IK, dynamics and FK, no physics);
//!   prints ticks per second for the controller modes `pd` and `full` in
//!   the same run (alternating, the best of three rounds each, and their
//!   ratio: the machine is shared and noisy), then with the CSV log.
//!   `--control MODE` measures that one mode only.
//! - `mpscript bench sim [SECONDS]`: the simulator's engines, `rapier` and
//!   `reduced` (ideal, and under the `hardware` profile), alternating (the
//!   best of three rounds each): the backend's
//!   own µs per 1 ms tick while tracking a sine on every axis (1.2 kg, the
//!   description's gains), then the whole engine under the virtual clock
//!   on each (`--control full`, no log).
//! - `mpscript bench identify LOG.csv`: `mpscript identify`'s read and fit
//!   of a log, the best of three each.
//! - `mpscript bench remote [SECONDS]`: `serve`'s engine in this process
//!   on the kinematic backend with a client streaming poses at 1 kHz, one
//!   subscribing at 250 Hz and one that subscribes and never reads: a
//!   pose's arrival → the control thread's take of the first setpoint that
//!   uses it (p50/p99/max), the underruns (ticks that found the ring
//!   empty), the states delivered per second, the quiet stream's hold and release, and
//!   the 1 kHz loop's period error beside the same loop without clients,
//!   run first in the same sitting.
//! - `mpscript bench ros2 [SECONDS]`: the same engine with its ROS 2 node
//!   (`ROS_DOMAIN_ID`'s domain) and a node of this process on loopback
//!   streaming `PoseStamped` at 250 Hz and subscribing to `/joint_states`:
//!   a pose's arrival at the node → the first setpoint that uses it
//!   (p50/p99/max), the joint states delivered per second of 250, and the
//!   1 kHz loop's period error beside the same loop without the node, run
//!   first in the same sitting.

use crate::common::{Failure, RobotArgs};
use clap::{Args, Subcommand};
use engine::backend::KinematicBackend;
use engine::log::stats::LATENESS_BOUNDS_US;
use engine::robot::ControlMode;
use engine::run::{self, ProducerContext, RunOptions, RunSummary, ScriptBody};
use engine::script::{Program, ScriptConfig};
use std::time::Instant;

/// Measure the engine.
#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub what: BenchWhat,
    #[command(flatten)]
    pub robot: RobotArgs,
}

#[derive(Subcommand, Debug)]
pub enum BenchWhat {
    /// The 1 kHz loop paced by the wall clock: period error and deadline misses.
    Loop {
        /// Seconds to run.
        #[arg(default_value_t = 60.0)]
        seconds: f64,
        /// Do not ask for SCHED_FIFO, core pinning and mlockall.
        #[arg(long)]
        no_realtime: bool,
        /// Spin this long (ms) before each deadline instead of sleeping
        /// (1 = never sleep: the control core stays busy).
        #[arg(long, value_name = "MS")]
        spin: Option<f64>,
        /// Let the control core idle between ticks (no SCHED_IDLE spinner on it).
        #[arg(long)]
        no_keep_awake: bool,
        /// Serve the live view meanwhile (what a watching page costs the loop).
        #[command(flatten)]
        view: crate::common::ViewArgs,
    },
    /// The machine's own stalls: a SCHED_FIFO thread on the control core
    /// spins and records every gap it sees (the floor of the loop's lateness).
    Stalls {
        /// Seconds to run.
        #[arg(default_value_t = 60.0)]
        seconds: f64,
    },
    /// The engine under the virtual clock: ticks per second, `pd` against
    /// `full` in the same run.
    Fast {
        /// Seconds of motion to run.
        #[arg(default_value_t = 60.0)]
        seconds: f64,
        /// Measure this controller mode only (`pd`, `gravity` or `full`);
        /// default: `pd` and `full`, alternating, and their ratio.
        #[arg(long, value_name = "MODE")]
        control: Option<String>,
    },
    /// The simulator's engines, `rapier` and `reduced` (ideal, and the
    /// `hardware` profile): µs per tick of the backend alone, and of the
    /// whole engine under the virtual clock.
    Sim {
        /// Seconds of motion per round.
        #[arg(default_value_t = 10.0)]
        seconds: f64,
    },
    /// The remote-control protocol: a streamed pose's way to the control
    /// thread, subscription rates, the stale rule, and what clients cost
    /// the 1 kHz loop (beside the loop without them).
    Remote {
        /// Seconds of streaming (and of the loop without clients).
        #[arg(default_value_t = 20.0)]
        seconds: f64,
        /// Do not ask for SCHED_FIFO, core pinning and mlockall.
        #[arg(long)]
        no_realtime: bool,
    },
    /// The ROS 2 node: a `PoseStamped`'s arrival → the first setpoint
    /// using it, `/joint_states` delivered per second, and what the node
    /// costs the 1 kHz loop (beside the loop without it).
    Ros2 {
        /// Seconds of streaming (and of the loop without the node).
        #[arg(default_value_t = 20.0)]
        seconds: f64,
        /// Do not ask for SCHED_FIFO, core pinning and mlockall.
        #[arg(long)]
        no_realtime: bool,
    },
    /// `mpscript identify`'s time on a log: reading it, and the fit, the
    /// best of `rounds` each.
    Identify {
        /// The run log (CSV).
        #[arg(value_name = "LOG.csv")]
        log: std::path::PathBuf,
        /// Rounds (the best is reported: the machine is shared).
        #[arg(long, default_value_t = 3)]
        rounds: usize,
    },
}

fn sine_script(seconds: f64) -> String {
    format!(
        "play(sine(#{{ axis: \"z\", amplitude: 10, freq: 2, duration: {seconds:.3} }}) \
         + sine(#{{ axis: \"roll\", amplitude: 5, freq: 1, duration: {seconds:.3} }}));"
    )
}

fn producer(seconds: f64) -> Result<ScriptBody, Failure> {
    let mut program =
        Program::compile("bench.rhai", &sine_script(seconds), ScriptConfig::default())
            .map_err(|e| Failure::Setup(e.to_string()))?;
    Ok(Box::new(move |ctx: ProducerContext| {
        let (_, r) = program.run(ctx.sink);
        r.map(|_| ()).map_err(Into::into)
    }))
}

#[allow(clippy::too_many_arguments)]
fn run_once(
    model: &engine::robot::RobotModel,
    mode: Option<ControlMode>,
    seconds: f64,
    fast: bool,
    realtime: bool,
    spin: Option<f64>,
    keep_awake: bool,
    log: Option<std::path::PathBuf>,
    view: Option<view::ViewServer>,
) -> Result<(RunSummary, f64), Failure> {
    let backend = Box::new(KinematicBackend::new(model, model.home_joints()));
    run_on(
        model, backend, mode, seconds, fast, realtime, spin, keep_awake, log, view,
    )
}

/// [`run_once`] on `backend`.
#[allow(clippy::too_many_arguments)]
fn run_on(
    model: &engine::robot::RobotModel,
    backend: Box<dyn engine::backend::Backend>,
    mode: Option<ControlMode>,
    seconds: f64,
    fast: bool,
    realtime: bool,
    spin: Option<f64>,
    keep_awake: bool,
    log: Option<std::path::PathBuf>,
    view: Option<view::ViewServer>,
) -> Result<(RunSummary, f64), Failure> {
    let mut opts = RunOptions::new(model);
    opts.keep_awake = keep_awake;
    opts.fast = fast;
    opts.realtime = realtime;
    opts.log_path = log;
    if let Some(mode) = mode {
        opts.control.mode = mode;
    }
    if let Some(ms) = spin {
        opts.spin = (ms * 1e-3).clamp(0.0, opts.control.period);
    }
    let spin_s = opts.spin;
    let t0 = Instant::now();
    let h = run::start(model, backend, opts, producer(seconds)?)
        .map_err(|e| Failure::Setup(e.to_string()))?;
    let view = crate::common::serve_view(view, model, &h);
    let s = h.join();
    if let Some(v) = view {
        println!(
            "  view: {} page(s) watching at the end, {} dropped",
            v.pages(),
            v.dropped()
        );
    }
    if !fast {
        println!("  spin before each deadline: {:.3} ms", spin_s * 1e3);
    }
    Ok((s, t0.elapsed().as_secs_f64()))
}

/// The backend's own time per tick (µs, wall) over `seconds` of a 2 Hz
/// sine on every axis at once (±5 mm, ±2°), joint references from the IK.
fn sim_tick_us(
    model: &engine::robot::RobotModel,
    config: sim::SimConfig,
    seconds: f64,
) -> Result<f64, Failure> {
    use engine::backend::{Backend, JointCommand};
    let engine = config.engine;
    let mut sim = sim::SimBackend::new(model, config);
    let period = 1e-3;
    sim.connect(period)
        .map_err(|e| Failure::Setup(e.to_string()))?;
    sim.arm().map_err(|e| Failure::Setup(e.to_string()))?;
    let n = (seconds / period).round() as usize;
    let g = model.gains;
    let i_max = model.actuator.current_limit;
    let commands: Vec<JointCommand> = (0..n)
        .map(|k| {
            let s = (std::f64::consts::TAU * 2.0 * k as f64 * period).sin();
            let rel = [
                5e-3 * s,
                5e-3 * s,
                5e-3 * s,
                0.035 * s,
                0.035 * s,
                0.035 * s,
            ];
            let pose = engine::pose::Pose::from_relative(&model.home, rel);
            let q = engine::kinematics::inverse(model, &pose).unwrap_or(sim.start_joints());
            JointCommand::track(q, [0.0; 12], g.kp, g.kd, i_max)
        })
        .collect();
    let t0 = Instant::now();
    for c in &commands {
        sim.write(c)
            .map_err(|f| Failure::Setup(format!("bench sim ({}): {f}", engine.name())))?;
    }
    Ok(t0.elapsed().as_secs_f64() / n.max(1) as f64 * 1e6)
}

/// `mpscript bench sim SECONDS`: both engines, alternating, best of three.
fn bench_sim(model: &engine::robot::RobotModel, seconds: f64) -> Result<(), Failure> {
    let model = model.with_payload(1.2);
    use sim::{SimEngine, SimProfile};
    let engines = [
        (SimEngine::Rapier, SimProfile::Ideal),
        (SimEngine::Reduced, SimProfile::Ideal),
        (SimEngine::Reduced, SimProfile::Hardware),
    ];
    println!("bench sim: {seconds} s of motion per round, 1.2 kg, the description's gains");
    let (mut tick, mut whole) = ([f64::INFINITY; 3], [f64::INFINITY; 3]);
    let mut ticks = 0;
    for _ in 0..3 {
        for (k, (engine, profile)) in engines.iter().enumerate() {
            let config = crate::backends::sim_config(&model, Some(*engine), Some(*profile))?;
            tick[k] = tick[k].min(sim_tick_us(&model, config, seconds)?);
            let backend = Box::new(sim::SimBackend::new(&model, config));
            let (s, wall) = run_on(
                &model,
                backend,
                Some(ControlMode::Full),
                seconds,
                true,
                false,
                None,
                false,
                None,
                None,
            )?;
            ticks = s.ticks;
            whole[k] = whole[k].min(wall / s.ticks.max(1) as f64 * 1e6);
        }
    }
    for (k, (engine, profile)) in engines.iter().enumerate() {
        println!(
            "  --sim-engine {} --sim-profile {}: the backend {:.1} µs/tick ({:.0}× real time); the whole engine (--fast --control full, {ticks} ticks) {:.1} µs/tick ({:.0}× real time); best of 3",
            engine.name(),
            profile.name(),
            tick[k],
            1e3 / tick[k],
            whole[k],
            1e3 / whole[k]
        );
    }
    println!(
        "  reduced / rapier: the backend {:.1}× faster, the whole engine {:.1}×",
        tick[0] / tick[1],
        whole[0] / whole[1]
    );
    Ok(())
}

/// `mpscript bench identify LOG.csv`: the best of `rounds` reads and fits.
fn bench_identify(
    model: &engine::robot::RobotModel,
    log: &std::path::Path,
    rounds: usize,
) -> Result<(), Failure> {
    let (mut read_s, mut fit_s) = (f64::INFINITY, f64::INFINITY);
    let mut rows = 0;
    let mut samples = 0;
    let opts = engine::identify::IdentifyOptions {
        pd_gains: Some((model.gains.kp, model.gains.kd)),
        ..Default::default()
    };
    for _ in 0..rounds.max(1) {
        let t0 = Instant::now();
        let l = engine::log::read::RunLog::read(log).map_err(|e| Failure::Setup(e.to_string()))?;
        read_s = read_s.min(t0.elapsed().as_secs_f64());
        rows = l.len();
        let t1 = Instant::now();
        let fit = engine::identify::identify(&l, model, &opts, &|_, _| {})
            .map_err(|e| Failure::Setup(e.to_string()))?;
        fit_s = fit_s.min(t1.elapsed().as_secs_f64());
        samples = fit.samples;
    }
    println!(
        "bench identify: {} ({rows} rows, {samples} samples fitted), best of {rounds}: read {read_s:.3} s, fit {fit_s:.3} s, total {:.3} s",
        log.display(),
        read_s + fit_s
    );
    Ok(())
}

pub fn run(args: &BenchArgs) -> Result<(), Failure> {
    let model = args.robot.load()?;
    match args.what {
        BenchWhat::Identify { ref log, rounds } => bench_identify(&model, log, rounds)?,
        BenchWhat::Sim { seconds } => bench_sim(&model, seconds)?,
        BenchWhat::Remote {
            seconds,
            no_realtime,
        } => bench_remote(&model, seconds, !no_realtime)?,
        BenchWhat::Ros2 {
            seconds,
            no_realtime,
        } => bench_ros2(&model, seconds, !no_realtime)?,
        BenchWhat::Loop {
            seconds,
            no_realtime,
            spin,
            no_keep_awake,
            ref view,
        } => {
            println!("bench loop: {seconds} s of 1 kHz control on the kinematic backend");
            let (s, wall) = run_once(
                &model,
                None,
                seconds,
                false,
                !no_realtime,
                spin,
                !no_keep_awake,
                None,
                view.bind()?,
            )?;
            println!("  {}", s.grant.describe());
            let t = &s.timing;
            println!(
                "  period error: p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs",
                t.p50_us, t.p99_us, t.p999_us, t.max_us
            );
            let mut low = 0;
            let cells: Vec<String> = t
                .lateness_histogram
                .iter()
                .enumerate()
                .map(|(i, n)| match LATENESS_BOUNDS_US.get(i) {
                    Some(hi) => {
                        let c = format!("{low}–{hi} µs: {n}");
                        low = *hi;
                        c
                    }
                    None => format!("≥ {low} µs: {n}"),
                })
                .collect();
            println!("  lateness histogram (ticks): {}", cells.join(", "));
            println!(
                "  deadline misses (a tick later than 1 ms): {}",
                s.counters.deadline_misses
            );
            println!(
                "  tick compute: p99 {:.1} µs, max {:.1} µs",
                t.compute_p99_us, t.compute_max_us
            );
            println!(
                "  underruns {}; {} ticks in {wall:.3} s",
                s.counters.underruns, s.ticks
            );
        }
        BenchWhat::Stalls { seconds } => {
            let steal0 = steal_ticks();
            let (grant, r) = std::thread::spawn(move || {
                let grant = engine::clock::realtime_setup(true);
                (grant, engine::clock::stall_probe(seconds, 0.8e-3))
            })
            .join()
            .map_err(|_| Failure::Setup("the probe thread failed".into()))?;
            let steal = steal_ticks().zip(steal0).map(|(a, b)| a.saturating_sub(b));
            println!("bench stalls: {seconds} s, spinning 0.8 ms of every 1 ms");
            println!("  {}", grant.describe());
            println!(
                "  watched {:.3} s; gaps ≥ 100 µs: {}, ≥ 500 µs: {}, ≥ 1 ms: {} ({:.1} per minute watched); longest {:.1} µs",
                r.watched,
                r.gaps_100us,
                r.gaps_500us,
                r.gaps_1ms,
                r.gaps_1ms as f64 / r.watched.max(1e-9) * 60.0,
                r.max_gap * 1e6
            );
            if let Some(t) = steal {
                println!("  steal time reported by the hypervisor meanwhile: {} ms (all cores, 10 ms ticks)", t * 10);
            }
        }
        BenchWhat::Fast {
            seconds,
            ref control,
        } => {
            let modes = match control {
                Some(name) => vec![ControlMode::parse(name)
                    .map_err(|e| Failure::Setup(format!("--control {name}: {e}")))?],
                None => vec![ControlMode::Pd, ControlMode::Full],
            };
            println!(
                "bench fast: {seconds} s of motion under the virtual clock, kinematic backend"
            );
            // Alternate the modes, best of three rounds each: a shared
            // machine's load then weighs on both alike.
            let mut best = vec![0.0f64; modes.len()];
            let mut ticks = 0;
            for _ in 0..3 {
                for (mode, best) in modes.iter().zip(best.iter_mut()) {
                    let (s, wall) = run_once(
                        &model,
                        Some(*mode),
                        seconds,
                        true,
                        false,
                        None,
                        false,
                        None,
                        None,
                    )?;
                    *best = best.max(s.ticks as f64 / wall);
                    ticks = s.ticks;
                }
            }
            for (mode, rate) in modes.iter().zip(&best) {
                println!(
                    "  --control {mode}, without log: {ticks} ticks, best of 3: {rate:.0} ticks/s ({:.0}× real time, {:.2} µs/tick)",
                    rate / 1000.0,
                    1e6 / rate
                );
            }
            if let [pd, full] = best[..] {
                println!(
                    "  full / pd: {:.3} of the rate; the dynamics stage costs {:.2} µs/tick",
                    full / pd,
                    1e6 / full - 1e6 / pd
                );
            }
            let mode = *modes.last().unwrap_or(&ControlMode::Full);
            let log =
                std::env::temp_dir().join(format!("mpscript-bench-{}.csv", std::process::id()));
            let (s, wall) = run_once(
                &model,
                Some(mode),
                seconds,
                true,
                false,
                None,
                false,
                Some(log.clone()),
                None,
            )?;
            let _ = std::fs::remove_file(&log);
            println!(
                "  --control {mode}, with CSV log: {} ticks in {wall:.3} s = {:.0} ticks/s ({:.0}× real time)",
                s.ticks,
                s.ticks as f64 / wall,
                s.ticks as f64 / wall / 1000.0
            );
        }
    }
    Ok(())
}

/// The hypervisor's steal time of all cores so far, in clock ticks
/// (`/proc/stat`), when the kernel reports it.
fn steal_ticks() -> Option<u64> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let cpu = stat.lines().find(|l| l.starts_with("cpu "))?;
    cpu.split_whitespace().nth(8)?.parse().ok()
}

type Ws = tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<std::net::TcpStream>>;

/// A protocol client named `name` on `addr`, past `hello`.
fn bench_client(addr: std::net::SocketAddr, name: &str) -> Result<Ws, Failure> {
    let fail = |e: String| Failure::Setup(format!("bench remote: client {name}: {e}"));
    let (mut ws, _) =
        tungstenite::connect(format!("ws://{addr}/control")).map_err(|e| fail(e.to_string()))?;
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_ref() {
        let _ = s.set_nodelay(true);
        let _ = s.set_read_timeout(Some(std::time::Duration::from_millis(20)));
    }
    let hello = serde_json::json!({"op":"hello","client":name,"version":1});
    ws.send(tungstenite::Message::text(hello.to_string()))
        .map_err(|e| fail(e.to_string()))?;
    Ok(ws)
}

/// The next message's op (and event kind) within `within`, if any.
fn next_op(ws: &mut Ws, within: std::time::Duration) -> Option<(String, String)> {
    let deadline = Instant::now() + within;
    while Instant::now() < deadline {
        match ws.read() {
            Ok(tungstenite::Message::Text(t)) => {
                let v: serde_json::Value = serde_json::from_str(t.as_str()).ok()?;
                let op = v["op"].as_str().unwrap_or("").to_string();
                let kind = v["kind"].as_str().unwrap_or("").to_string();
                return Some((op, kind));
            }
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => return None,
        }
    }
    None
}

/// What the streaming client saw.
struct Streamed {
    sent: u64,
    /// From its last pose to the `stale` event, and to `control_lost` (s).
    stale_after: Option<f64>,
    lost_after: Option<f64>,
}

/// Stream a 0.5 Hz sine in z (±5 mm) at 1 kHz for `seconds`, paced by
/// deadlines, then go quiet and wait for the stale event and the release.
fn stream_poses(addr: std::net::SocketAddr, seconds: f64) -> Result<Streamed, Failure> {
    use std::time::Duration;
    let mut ws = bench_client(addr, "bench-stream")?;
    let send = |ws: &mut Ws, v: serde_json::Value| {
        ws.send(tungstenite::Message::text(v.to_string()))
            .map_err(|e| Failure::Setup(format!("bench remote: the stream: {e}")))
    };
    send(&mut ws, serde_json::json!({"op":"acquire"}))?;
    while let Some((op, _)) = next_op(&mut ws, Duration::from_secs(5)) {
        if op == "acquired" {
            break;
        }
        if op == "error" {
            return Err(Failure::Setup("bench remote: acquire refused".into()));
        }
    }
    let t0 = Instant::now();
    let mut sent = 0u64;
    let mut last = t0;
    while t0.elapsed().as_secs_f64() < seconds {
        let due = t0 + Duration::from_micros(1000 * sent);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let t = t0.elapsed().as_secs_f64();
        let z = 5.0 * (2.0 * std::f64::consts::PI * 0.5 * t).sin();
        send(
            &mut ws,
            serde_json::json!({"op":"pose","t":t,"pose":{"z":z}}),
        )?;
        last = Instant::now();
        sent += 1;
    }
    let (mut stale_after, mut lost_after) = (None, None);
    while lost_after.is_none() && last.elapsed() < Duration::from_secs(3) {
        match next_op(&mut ws, Duration::from_millis(100)) {
            Some((op, kind)) if op == "event" && kind == "stale" && stale_after.is_none() => {
                stale_after = Some(last.elapsed().as_secs_f64())
            }
            Some((op, kind)) if op == "event" && kind == "control_lost" => {
                lost_after = Some(last.elapsed().as_secs_f64())
            }
            _ => {}
        }
    }
    Ok(Streamed {
        sent,
        stale_after,
        lost_after,
    })
}

/// Subscribe at 250 Hz and count the states of the `seconds` after the
/// first one: states per second.
fn subscribe(addr: std::net::SocketAddr, seconds: f64) -> Result<f64, Failure> {
    let mut ws = bench_client(addr, "bench-subscribe")?;
    ws.send(tungstenite::Message::text(
        serde_json::json!({"op":"subscribe","rate":250}).to_string(),
    ))
    .map_err(|e| Failure::Setup(format!("bench remote: subscribe: {e}")))?;
    let mut first = None;
    let mut n = 0u64;
    let limit = std::time::Duration::from_secs_f64(seconds + 5.0);
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        match next_op(&mut ws, std::time::Duration::from_millis(100)) {
            Some((op, _)) if op == "state" => {
                let f = *first.get_or_insert_with(Instant::now);
                if f.elapsed().as_secs_f64() >= seconds {
                    break;
                }
                n += 1;
            }
            Some(_) => {}
            None if first.is_some() => break,
            None => {}
        }
    }
    let span = first.map_or(0.0, |f| f.elapsed().as_secs_f64());
    Ok(n as f64 / span.max(1e-9))
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// `serve`'s engine armed at home on the kinematic backend, probed, and
/// its server's sockets on loopback, for the benches of its transports:
/// the engine, where it listens, the probe and the control period (s). It
/// spins at rest too, as the loop without clients does: the settling second
/// and the stale wait are then paced as a stream is.
fn served_engine(
    model: &engine::robot::RobotModel,
    realtime: bool,
) -> Result<
    (
        crate::live_engine::Live,
        remote::Bound,
        std::sync::Arc<engine::live::StreamProbe>,
        f64,
    ),
    Failure,
> {
    let probe = std::sync::Arc::new(engine::live::StreamProbe::default());
    let mut opts = RunOptions::new(model);
    opts.realtime = realtime;
    opts.keep_awake = true;
    opts.rest_asleep = false;
    <engine::source::TimedPoseSource as engine::source::Source>::configure(&mut opts.control);
    let period = opts.control.period;
    let pending = crate::live_engine::prepare_probed(model, opts, Some(probe.clone()));
    let bound = crate::live_engine::bind("127.0.0.1:0", None, Vec::new(), None)?;
    let live = pending.arm_on(
        model,
        Box::new(KinematicBackend::new(model, model.home_joints())),
    )?;
    Ok((live, bound, probe, period))
}

fn bench_remote(
    model: &engine::robot::RobotModel,
    seconds: f64,
    realtime: bool,
) -> Result<(), Failure> {
    use std::sync::atomic::Ordering;
    println!(
        "bench remote: {seconds} s of 1 kHz control on the kinematic backend without clients, then {seconds} s of `serve`'s engine with a client streaming poses at 1 kHz, one subscribing at 250 Hz and one that never reads"
    );
    let (alone, _) = run_once(
        model, None, seconds, false, realtime, None, true, None, None,
    )?;
    let (live, bound, probe, period) = served_engine(model, realtime)?;
    let serving = live.serve(
        model,
        bound,
        remote::Controller::new(),
        live.events.clone(),
        None,
    )?;
    let addr = serving.server.local_addr();
    // The engine settles at home first (arming, its approach): what is
    // measured is a stream into a running engine.
    std::thread::sleep(std::time::Duration::from_secs(1));
    // The one that never reads: its messages pile up and are dropped.
    let mut deaf = bench_client(addr, "bench-deaf")?;
    deaf.send(tungstenite::Message::text(
        serde_json::json!({"op":"subscribe","rate":250}).to_string(),
    ))
    .map_err(|e| Failure::Setup(format!("bench remote: {e}")))?;
    let sub = std::thread::spawn(move || subscribe(addr, seconds));
    let streamed = stream_poses(addr, seconds)?;
    let rate = sub
        .join()
        .map_err(|_| Failure::Setup("bench remote: the subscriber failed".into()))??;
    let remote = serving.server.shutdown();
    drop(deaf);
    live.stop_flag.store(true, Ordering::SeqCst);
    let _ = live.control.send(engine::live::ControlMsg::Quit);
    let crate::live_engine::Live { handle, .. } = live;
    let with = handle.join();
    drop(serving.view);

    let samples = probe.samples();
    let mut lat: Vec<f64> = samples.iter().map(|s| s.latency(period) * 1e3).collect();
    lat.sort_by(f64::total_cmp);
    // The older measure beside it: the push plus a period per setpoint
    // queued ahead (it leaves out the wait for the next tick).
    let mut pushed: Vec<f64> = samples
        .iter()
        .map(|s| (s.to_push + s.ahead as f64 * period) * 1e3)
        .collect();
    pushed.sort_by(f64::total_cmp);
    let timed = samples.iter().filter(|s| s.to_take.is_some()).count();
    println!("  {}", with.grant.describe());
    println!(
        "  pose arrival → the control thread takes the first setpoint that uses it ({} of {} poses, {timed} timed by the take clock): p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        lat.len(),
        streamed.sent,
        percentile(&lat, 0.5),
        percentile(&lat, 0.99),
        lat.last().copied().unwrap_or(f64::NAN)
    );
    println!(
        "  (arrival → its push, plus a period per setpoint queued ahead: p50 {:.3} ms, p99 {:.3} ms)",
        percentile(&pushed, 0.5),
        percentile(&pushed, 0.99),
    );
    println!(
        "  underruns (the control thread found the ring empty and held): {} in {} ticks",
        with.counters.underruns, with.ticks
    );
    println!("  subscribe at 250 Hz: {rate:.1} states/s");
    println!(
        "  the client that never read: {} messages dropped for it",
        remote.dropped
    );
    let ms = |v: Option<f64>| v.map_or("never".to_string(), |v| format!("{:.1} ms", v * 1e3));
    println!(
        "  quiet stream (stale_ms {:.0}): `stale` {} after the last pose, control released {} after it",
        model.limits.stale * 1e3,
        ms(streamed.stale_after),
        ms(streamed.lost_after)
    );
    let (a, w) = (&alone.timing, &with.timing);
    println!(
        "  loop period error p99: {:.1} µs without clients, {:.1} µs with them ({:+.1} µs); max {:.1} / {:.1} µs; deadline misses {} / {}",
        a.p99_us,
        w.p99_us,
        w.p99_us - a.p99_us,
        a.max_us,
        w.max_us,
        alone.counters.deadline_misses,
        with.counters.deadline_misses
    );
    Ok(())
}

#[cfg(not(feature = "ros2"))]
fn bench_ros2(
    _model: &engine::robot::RobotModel,
    _seconds: f64,
    _realtime: bool,
) -> Result<(), Failure> {
    Err(Failure::Setup(
        "bench ros2: this mpscript was built without ROS 2: build it with `--features ros2`".into(),
    ))
}

#[cfg(feature = "ros2")]
fn bench_ros2(
    model: &engine::robot::RobotModel,
    seconds: f64,
    realtime: bool,
) -> Result<(), Failure> {
    use ros2::msg::{Header, JointState, PoseStamped, Time};
    use ros2::ros2_client::qos::History;
    use ros2::ros2_client::{
        Context, ContextOptions, MessageTypeName, Name, NodeName, NodeOptions, QosProfile,
    };
    use std::sync::atomic::Ordering;
    use std::time::{Duration, SystemTime, UNIX_EPOCH};
    let setup = |e: String| Failure::Setup(format!("bench ros2: {e}"));
    fn dds<E: std::fmt::Debug>(e: E) -> Failure {
        Failure::Setup(format!("bench ros2: {e:?}"))
    }
    let opts_ros2 = ros2::Ros2Options::from_env("/").map_err(|e| setup(e.to_string()))?;
    println!(
        "bench ros2: {seconds} s of 1 kHz control on the kinematic backend without the node, then {seconds} s of `serve --ros2`'s engine (domain {}) with a node of this process streaming PoseStamped at 250 Hz and subscribing to /joint_states",
        opts_ros2.domain
    );
    let (alone, _) = run_once(
        model, None, seconds, false, realtime, None, true, None, None,
    )?;

    let (live, bound, probe, period) = served_engine(model, realtime)?;
    // The node stamps the probe as it takes each pose; the server does not.
    let serving = crate::live_engine::serve(
        model,
        &live.handle,
        bound,
        crate::live_engine::Link {
            control: Some(live.control.clone()),
            stop_flag: live.stop_flag.clone(),
            events: live.events.clone(),
            controller: remote::Controller::new(),
            budget: Some(live.budget),
            on_stop: None,
            probe: None,
        },
        None,
    )?;
    let node = ros2::start(
        &opts_ros2,
        ros2::NodeLink {
            server: serving.server.local_addr(),
            token: None,
            model: model.clone(),
            status: live.handle.status.clone(),
            probe: Some(probe.clone()),
        },
    )
    .map_err(|e| setup(e.to_string()))?;

    let context =
        Context::with_options(ContextOptions::new().domain_id(opts_ros2.domain)).map_err(dds)?;
    let mut peer = context
        .new_node(
            NodeName::new("/", "bench_peer").map_err(|e| setup(format!("{e:?}")))?,
            NodeOptions::new().enable_rosout(false),
        )
        .map_err(dds)?;
    let sensor = QosProfile::subscription_default()
        .reliability_best_effort()
        .history(History::KeepLast { depth: 100 });
    let name = |ns: &str, base: &str| Name::new(ns, base).map_err(|e| setup(format!("{e:?}")));
    let t = peer
        .create_topic(
            &name("/", "joint_states")?,
            MessageTypeName::new("sensor_msgs", "JointState"),
            &sensor,
        )
        .map_err(dds)?;
    let joints = peer
        .create_subscription::<JointState>(&t, None)
        .map_err(dds)?;
    let t = peer
        .create_topic(
            &name("/mpscript", "pose_cmd")?,
            MessageTypeName::new("geometry_msgs", "PoseStamped"),
            &sensor,
        )
        .map_err(dds)?;
    let cmd = peer
        .create_publisher::<PoseStamped>(&t, None)
        .map_err(dds)?;
    // Discovery, and the engine settled at home: what is measured is a
    // stream into a running engine.
    std::thread::sleep(Duration::from_secs(2));
    while let Ok(Some(_)) = joints.take() {}

    let home = ros2::convert::absolute(model, &[0.0; 6]);
    let t0 = Instant::now();
    let (mut sent, mut states) = (0u64, 0u64);
    let mut first_state: Option<Instant> = None;
    let mut last_state = t0;
    while t0.elapsed().as_secs_f64() < seconds {
        let due = t0 + Duration::from_micros(4000 * sent);
        while Instant::now() < due {
            while let Ok(Some(_)) = joints.take() {
                let now = Instant::now();
                first_state.get_or_insert(now);
                last_state = now;
                states += 1;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        let t = t0.elapsed().as_secs_f64();
        let mut pose = home;
        pose.position.z += 0.005 * (2.0 * std::f64::consts::PI * 0.5 * t).sin();
        let stamp = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_secs_f64())
            .unwrap_or(0.0);
        let _ = cmd.publish(PoseStamped {
            header: Header {
                stamp: Time::from_secs(stamp),
                frame_id: "base".into(),
            },
            pose,
        });
        sent += 1;
    }
    let node_summary = node.shutdown();
    let _ = serving.server.shutdown();
    live.stop_flag.store(true, Ordering::SeqCst);
    let _ = live.control.send(engine::live::ControlMsg::Quit);
    let crate::live_engine::Live { handle, .. } = live;
    let with = handle.join();
    drop(serving.view);

    let samples = probe.samples();
    let mut lat: Vec<f64> = samples.iter().map(|s| s.latency(period) * 1e3).collect();
    lat.sort_by(f64::total_cmp);
    let timed = samples.iter().filter(|s| s.to_take.is_some()).count();
    let span = first_state.map_or(0.0, |f| last_state.duration_since(f).as_secs_f64());
    let rate = if states > 1 {
        (states - 1) as f64 / span.max(1e-9)
    } else {
        0.0
    };
    println!("  {}", with.grant.describe());
    println!("  {node_summary}");
    println!(
        "  PoseStamped arrival → the control thread takes the first setpoint that uses it ({} of {} poses, {timed} timed by the take clock): p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        lat.len(),
        sent,
        percentile(&lat, 0.5),
        percentile(&lat, 0.99),
        lat.last().copied().unwrap_or(f64::NAN)
    );
    println!("  /joint_states received: {rate:.1} /s of 250 ({states} in {span:.3} s)");
    let (a, w) = (&alone.timing, &with.timing);
    println!(
        "  loop period error p99: {:.1} µs without the node, {:.1} µs with it ({:+.1} µs); max {:.1} / {:.1} µs; deadline misses {} / {}",
        a.p99_us,
        w.p99_us,
        w.p99_us - a.p99_us,
        a.max_us,
        w.max_us,
        alone.counters.deadline_misses,
        with.counters.deadline_misses
    );
    Ok(())
}

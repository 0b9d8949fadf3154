//! `mpscript bench`: measured performance of the engine on this machine.
//!
//! - `mpscript bench loop [SECONDS]`: the 1 kHz loop under the wall clock on
//!   the kinematic backend, with a script streaming a sine; prints the
//!   period-error histogram and deadline misses.
//! - `mpscript bench fast [SECONDS]`: the same engine under the virtual clock
//!   (script sampling + ring + tick with IK and FK, no physics), with and
//!   without the CSV log; prints ticks per second.

use crate::common::{Failure, RobotArgs};
use clap::{Args, Subcommand};
use engine::backend::KinematicBackend;
use engine::runner::{self, Producer, ProducerContext, RunOptions, RunSummary};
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
    },
    /// The engine under the virtual clock: ticks per second.
    Fast {
        /// Seconds of motion to run.
        #[arg(default_value_t = 60.0)]
        seconds: f64,
    },
}

fn sine_script(seconds: f64) -> String {
    format!(
        "play(sine(#{{ axis: \"z\", amplitude: 10, freq: 2, duration: {seconds:.3} }}) \
         + sine(#{{ axis: \"roll\", amplitude: 5, freq: 1, duration: {seconds:.3} }}));"
    )
}

fn producer(seconds: f64) -> Result<Producer, Failure> {
    let mut program =
        Program::compile("bench.rhai", &sine_script(seconds), ScriptConfig::default())
            .map_err(|e| Failure::Setup(e.to_string()))?;
    Ok(Box::new(move |ctx: ProducerContext| {
        let (_, r) = program.run(ctx.sink);
        r.map(|_| ()).map_err(|e| e.to_string())
    }))
}

fn run_once(
    model: &engine::robot::RobotModel,
    seconds: f64,
    fast: bool,
    realtime: bool,
    log: Option<std::path::PathBuf>,
) -> Result<(RunSummary, f64), Failure> {
    let mut opts = RunOptions::new(model);
    opts.fast = fast;
    opts.realtime = realtime;
    opts.log_path = log;
    let backend = Box::new(KinematicBackend::new(model, model.home_joints()));
    let t0 = Instant::now();
    let h = runner::start(model, backend, opts, producer(seconds)?)
        .map_err(|e| Failure::Setup(e.to_string()))?;
    let s = h.join();
    Ok((s, t0.elapsed().as_secs_f64()))
}

pub fn run(args: &BenchArgs) -> Result<(), Failure> {
    let model = args.robot.load()?;
    match args.what {
        BenchWhat::Loop {
            seconds,
            no_realtime,
        } => {
            let (s, wall) = run_once(&model, seconds, false, !no_realtime, None)?;
            println!("bench loop: {seconds} s of 1 kHz control on the kinematic backend");
            println!("  {}", s.grant.describe());
            let t = &s.timing;
            println!(
                "  period error: p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs",
                t.p50_us, t.p99_us, t.p999_us, t.max_us
            );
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
        BenchWhat::Fast { seconds } => {
            println!(
                "bench fast: {seconds} s of motion under the virtual clock, kinematic backend"
            );
            let (s, wall) = run_once(&model, seconds, true, false, None)?;
            println!(
                "  without log: {} ticks in {wall:.3} s = {:.0} ticks/s ({:.0}× real time)",
                s.ticks,
                s.ticks as f64 / wall,
                s.ticks as f64 / wall / 1000.0
            );
            let log =
                std::env::temp_dir().join(format!("mpscript-bench-{}.csv", std::process::id()));
            let (s, wall) = run_once(&model, seconds, true, false, Some(log.clone()))?;
            let _ = std::fs::remove_file(&log);
            println!(
                "  with CSV log: {} ticks in {wall:.3} s = {:.0} ticks/s ({:.0}× real time)",
                s.ticks,
                s.ticks as f64 / wall,
                s.ticks as f64 / wall / 1000.0
            );
        }
    }
    Ok(())
}

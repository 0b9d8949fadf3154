//! What every subcommand shares: the `--robot` option and error → exit code
//! (0 ok, 1 violation, 2 usage or setup, 3 completed but degraded, 130 Ctrl-C).

use clap::Args;
use engine::control::{ControlConfig, ControlMode};
use engine::robot::RobotModel;
use std::path::PathBuf;
use std::process::ExitCode;

/// `--robot FILE`: the robot description (default: the embedded one).
#[derive(Args, Debug, Clone)]
pub struct RobotArgs {
    /// Robot description file (TOML); default: the embedded Solo-12 platform.
    #[arg(long, value_name = "FILE", global = true)]
    pub robot: Option<PathBuf>,
}

impl RobotArgs {
    /// Load and validate the robot description.
    pub fn load(&self) -> Result<RobotModel, Failure> {
        match &self.robot {
            Some(p) => RobotModel::from_file(p).map_err(|e| Failure::Setup(e.to_string())),
            None => Ok(RobotModel::default_model()),
        }
    }
}

/// Deepest pose stream `--ring` takes (setpoints): 10 s of motion queued
/// ahead of the platform at 1 kHz (the default, 20, is 20 ms).
pub const MAX_RING: usize = 10_000;

/// `--ring N`: a pose stream depth from 1 to [`MAX_RING`] setpoints.
pub fn ring_depth(s: &str) -> Result<usize, String> {
    let n: usize = s
        .parse()
        .map_err(|_| format!("`{s}` is not a number of setpoints"))?;
    if (1..=MAX_RING).contains(&n) {
        Ok(n)
    } else {
        Err(format!(
            "{n} setpoints: the pose stream holds 1 to {MAX_RING} (each is 1 ms of motion; 20 is the default)"
        ))
    }
}

/// How a subcommand failed: decides the exit code.
#[derive(Debug)]
pub enum Failure {
    /// The script or the run found a violation (exit 1); the message was printed.
    Violation(String),
    /// Usage or setup error (exit 2).
    Setup(String),
    /// The run completed but its result is degraded (exit 3): the tracking
    /// verdict failed, or the link's quality was degraded.
    Degraded(String),
    /// Stopped by Ctrl-C (exit 130, as a shell reports SIGINT).
    Interrupted,
    /// Stopped smoothly on SIGTERM or SIGHUP (exit 128 + the signal: 143, 129).
    Terminated(i32),
}

impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Self {
        Failure::Setup(format!("{e:#}"))
    }
}

/// Print a failure and turn it into the process exit code.
pub fn exit(result: Result<(), Failure>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Violation(m)) => {
            if !m.is_empty() {
                eprintln!("error: {m}");
            }
            ExitCode::from(1)
        }
        Err(Failure::Setup(m)) => {
            eprintln!("error: {m}");
            ExitCode::from(2)
        }
        Err(Failure::Degraded(m)) => {
            if !m.is_empty() {
                eprintln!("error: {m}");
            }
            ExitCode::from(3)
        }
        Err(Failure::Interrupted) => ExitCode::from(130),
        Err(Failure::Terminated(signal)) => ExitCode::from((128 + signal).clamp(0, 255) as u8),
    }
}

/// `--control pd|gravity|full`: what the controller adds to the drivers' PD.
#[derive(Args, Debug, Clone)]
pub struct ControlArgs {
    /// Controller mode: `pd` (the drivers' PD alone, the paper's), `gravity`
    /// (plus gravity compensation) or `full` (plus the closed chain's inverse
    /// dynamics); default: the robot description's `[control] mode`.
    #[arg(long, value_name = "MODE")]
    pub control: Option<String>,
}

impl ControlArgs {
    /// Set the mode of `cfg`, then check that the controller can hold the
    /// platform and payload of `model` at home: before anything is armed.
    pub fn apply(&self, model: &RobotModel, cfg: &mut ControlConfig) -> Result<(), Failure> {
        if let Some(name) = &self.control {
            cfg.mode = ControlMode::parse(name)
                .map_err(|e| Failure::Setup(format!("--control {name}: {e}")))?;
        }
        cfg.check_hold(model).map_err(|e| {
            Failure::Setup(format!(
                "cannot arm with --control {}: {e}; nothing moved",
                cfg.mode
            ))
        })
    }
}

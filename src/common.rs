//! What every subcommand shares: the `--robot` option and error → exit code.

use clap::Args;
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

/// How a subcommand failed: decides the exit code.
#[derive(Debug)]
pub enum Failure {
    /// The script or the run found a violation (exit 1); the message was printed.
    Violation(String),
    /// Usage or setup error (exit 2).
    Setup(String),
    /// Stopped by Ctrl-C (exit 130, as a shell reports SIGINT).
    Interrupted,
    /// The run completed, but degraded: its link to the robot was beyond a
    /// threshold of the description's `[link]` (exit 3); the summary says how.
    Degraded(String),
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
        Err(Failure::Interrupted) => ExitCode::from(130),
        Err(Failure::Degraded(m)) => {
            eprintln!("warning: {m}");
            ExitCode::from(3)
        }
    }
}

//! `mpscript`: the command-line shell over the engine and its backends.
//!
//! Parses arguments, dispatches to one file per subcommand, and maps errors
//! to exit codes: 0 ok, 1 the script or run found a violation, 2 a usage or
//! setup error. Logic lives in the libraries.

#![forbid(unsafe_code)]

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod backends;
mod calibrate;
mod common;
mod fake_board;
mod fk;
mod ik;
mod report;
mod run;

/// Real-time motion engine for the upside-down Solo-12 6-DoF motion platform.
#[derive(Parser)]
#[command(name = "mpscript", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Inverse kinematics: poses (CSV on stdin) → joint angles (CSV on stdout).
    Ik(ik::IkArgs),
    /// Forward kinematics: joint angles (CSV on stdin) → poses (CSV on stdout).
    Fk(fk::FkArgs),
    /// Run a motion script on the platform (simulator by default).
    Run(run::RunArgs),
    /// Tables and plots of a run log: tracking errors, joints, currents, timing.
    Report(report::ReportArgs),
    /// Find the Solo-12's encoder indexes; `--measure` writes its offsets file.
    Calibrate(calibrate::CalibrateArgs),
    /// Run a fake ODRI master board on a network interface (rehearsals, tests).
    FakeBoard(fake_board::FakeBoardArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result: Result<(), common::Failure> = match &cli.command {
        Command::Ik(a) => ik::run(a),
        Command::Fk(a) => fk::run(a),
        Command::Run(a) => run::run(a),
        Command::Report(a) => report::run(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::FakeBoard(a) => fake_board::run(a),
    };
    common::exit(result)
}

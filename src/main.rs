//! `mpscript`: the command-line shell over the engine and its backends.
//!
//! Parses arguments, dispatches to one file per subcommand, and maps errors
//! to exit codes: 0 ok, 1 the script or run found a violation, 2 a usage or
//! setup error. Logic lives in the libraries.

#![forbid(unsafe_code)]

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod calibrate;
mod common;
mod fake_board;

/// Real-time motion engine for the upside-down Solo-12 6-DoF motion platform.
#[derive(Parser)]
#[command(name = "mpscript", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a fake ODRI master board on a network interface (rehearsals, tests).
    FakeBoard(fake_board::FakeBoardArgs),
    /// Find the Solo-12's encoder indexes; `--measure` writes its offsets file.
    Calibrate(calibrate::CalibrateArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result: Result<(), common::Failure> = match cli.command {
        Command::FakeBoard(a) => fake_board::run(a),
        Command::Calibrate(a) => calibrate::run(a),
    };
    common::exit(result)
}

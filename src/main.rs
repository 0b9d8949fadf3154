//! `mpscript`: the command-line shell over the engine and its backends.
//!
//! Parses arguments, dispatches to one file per subcommand, and maps errors
//! to exit codes: 0 ok, 1 the script or run found a violation, 2 a usage or
//! setup error. Logic lives in the libraries.

#![forbid(unsafe_code)]

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod common;
mod report;

/// Real-time motion engine for the upside-down Solo-12 6-DoF motion platform.
#[derive(Parser)]
#[command(name = "mpscript", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Tables and plots of a run log: tracking errors, joints, currents, timing.
    Report(report::ReportArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result: Result<(), common::Failure> = match cli.command {
        Command::Report(a) => report::run(&a),
    };
    common::exit(result)
}

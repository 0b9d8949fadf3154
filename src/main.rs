//! `mpscript`: the command-line shell over the engine and its backends.
//!
//! Parses arguments, dispatches to one file per subcommand, and maps errors
//! to exit codes: 0 ok, 1 the script or run found a violation, 2 a usage or
//! setup error. Logic lives in the libraries.

#![forbid(unsafe_code)]

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod check;
mod common;
mod recipes;

/// Real-time motion engine for the upside-down Solo-12 6-DoF motion platform.
#[derive(Parser)]
#[command(name = "mpscript", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Dry-run a script at 1 kHz through IK and every limit, without a backend.
    Check(check::CheckArgs),
    /// List the recipe modules on the search path and their recipes.
    Recipes(recipes::RecipesArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result: Result<(), common::Failure> = match cli.command {
        Command::Check(a) => check::run(&a),
        Command::Recipes(a) => recipes::run(&a),
    };
    common::exit(result)
}

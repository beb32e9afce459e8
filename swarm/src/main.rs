//! `swarm`: the command line of the formation-flight system.
//!
//! - `swarm sim`: one offline run (log, metrics, figures) from a TOML file and/or flags.
//! - `swarm reproduce`: the paper's whole study and REPORT.md.
//!
//! Bad configuration exits with code 2 before anything is written; run-time failures exit 1.

mod offline;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "swarm", version, about = "Leader-follower quadrotor formation flight: H-infinity vs integral backstepping")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Fly one scenario offline and write log.csv, metrics.json and SVG figures.
    Sim(offline::SimArgs),
    /// Run the paper's whole study (both controllers, every case) and write REPORT.md.
    Reproduce(offline::ReproduceArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sim(args) => offline::sim(args),
        Command::Reproduce(args) => offline::reproduce(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(offline::Failure::Usage(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
        Err(offline::Failure::Run(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

//! `convoy`: a convoy of unicycle robots driven by guidance laws.
//!
//! The binary is thin: it parses arguments, loads launch files through
//! `convoy-config` and runs the core. Each subcommand lives in its own module.

mod sim_cmd;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(name = "convoy", version, about = "A convoy of wheeled robots driven by guidance laws")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a launch file offline, deterministically, and write trajectory.csv and metrics.json.
    Sim(sim_cmd::SimArgs),
    /// Validate launch files and print what they describe.
    Check {
        /// Launch files (launch_configs/*.yaml).
        #[arg(required = true)]
        configs: Vec<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sim(args) => sim_cmd::run(&args),
        Command::Check { configs } => sim_cmd::check(&configs),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            for cause in e.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            ExitCode::from(2)
        }
    }
}

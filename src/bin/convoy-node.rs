//! `convoy-node`: the plant, leader and follower nodes alone, for
//! `convoy launch` and `convoy bench` to start. It takes the same arguments
//! as `convoy plant`, `convoy leader` and `convoy follower` and runs the
//! same code (`src/nodes/`, the library both binaries link). Without the
//! simulator, the analysis, the reports and the bag code, its code is two
//! thirds of `convoy`'s, and a follower keeps less of it resident (see
//! BENCHMARKS.md).

use clap::{Parser, Subcommand};
use convoy::nodes;
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(name = "convoy-node", version, about = "convoy's plant, leader and follower nodes (as `convoy plant` etc.)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The plant node: integrates every robot and publishes its odometry.
    Plant(nodes::plant::PlantArgs),
    /// The leader node: drives robot 0 along the launch file's trajectory.
    Leader(nodes::leader::LeaderArgs),
    /// A follower node: drives one robot behind its leader.
    Follower(nodes::follower::FollowerArgs),
}

fn main() -> ExitCode {
    let Some((argv, ros_args)) = nodes::split_args() else { return ExitCode::from(2) };
    let cli = Cli::parse_from(argv);
    let result = match cli.command {
        Command::Plant(args) => nodes::run_node(&ros_args, nodes::plant::run(args)),
        Command::Leader(args) => nodes::run_node(&ros_args, nodes::leader::run(args)),
        Command::Follower(args) => {
            let ros = ros_args.clone();
            nodes::run_node(&ros_args, nodes::follower::run(args, ros))
        }
    };
    nodes::exit_code(result)
}

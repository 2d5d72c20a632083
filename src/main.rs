//! `convoy`: a convoy of unicycle robots driven by guidance laws.
//!
//! The binary is thin: it parses arguments, loads launch files through
//! `convoy-config` and runs the core. Each subcommand lives in its own module.

mod analyze;
mod bag_cmd;
mod bag_control;
mod bag_topics;
mod bench;
mod keystore_cmd;
mod launch;
mod node_process;
mod offline;
mod play;
mod progress;
mod record;
mod sim_cmd;
mod storage_args;
mod sweep;
mod topic_filter;

use clap::{Parser, Subcommand};
use convoy::nodes;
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
    /// Run a launch file offline over a grid of settings, in parallel: sweep.csv and a report.
    Sweep(sweep::SweepArgs),
    /// Launch a convoy: the plant, the leader and one process per follower.
    Launch(launch::LaunchArgs),
    /// The plant node: integrates every robot and publishes its odometry.
    Plant(nodes::plant::PlantArgs),
    /// The leader node: drives robot 0 along the launch file's trajectory.
    Leader(nodes::leader::LeaderArgs),
    /// A follower node: drives one robot behind its leader.
    Follower(nodes::follower::FollowerArgs),
    /// Record the convoy's topics (or those named, or --all) into a rosbag2 bag (MCAP).
    Record(record::RecordArgs),
    /// Republish a bag's messages with their recorded timing.
    Play(play::PlayArgs),
    /// Analyse a bag or a trajectory.csv: metrics.json, the paper's figures and index.html.
    Analyze(analyze::AnalyzeArgs),
    /// Inspect or repair a bag.
    #[command(subcommand)]
    Bag(bag_cmd::BagCommand),
    /// Benchmark the distributed convoy against an rclpy follower: latency, CPU, memory, start-up.
    Bench(bench::BenchArgs),
    /// Make or check an SROS2 keystore for a secured convoy (ROS_SECURITY_*).
    #[command(subcommand)]
    Keystore(keystore_cmd::KeystoreCommand),
    /// Validate launch files, check that the share one host runs fits it (RustDDS numbers 120
    /// participants per domain on a host), and print what they describe.
    Check {
        /// Launch files (launch_configs/*.yaml).
        #[arg(required = true)]
        configs: Vec<PathBuf>,
        /// Check the share of `convoy launch --nodes NAMES` (ranges such as
        /// follower_1-40 allowed) instead of the whole convoy on one host.
        #[arg(long, value_delimiter = ',', value_name = "NAMES")]
        nodes: Vec<String>,
        /// As `convoy launch --plant-per-robot`: one plant per robot.
        #[arg(long)]
        plant_per_robot: bool,
        /// As `convoy launch --record DIR`: count the recorder too.
        #[arg(long)]
        record: bool,
    },
}

fn main() -> ExitCode {
    let Some((argv, ros_args)) = nodes::split_args() else { return ExitCode::from(2) };
    let cli = Cli::parse_from(argv);
    let result = match cli.command {
        Command::Sim(args) => sim_cmd::run(&args),
        Command::Sweep(args) => sweep::run(&args),
        Command::Check { configs, nodes, plant_per_robot, record } => {
            launch::check(&configs, &launch::HostShare { nodes, plant_per_robot, record })
        }
        Command::Bench(args) => bench::run(&args),
        Command::Bag(bag_cmd::BagCommand::Control(command)) => {
            let (control, args) = command.parts();
            ros_node(&ros_args, bag_control::call(control, args))
        }
        Command::Bag(command) => bag_cmd::run(&command),
        Command::Keystore(command) => keystore_cmd::run(&command),
        Command::Analyze(args) => analyze::run(&args),
        Command::Record(args) => ros_node_local(&ros_args, record::run(args)),
        Command::Play(args) => ros_node(&ros_args, play::run(args)),
        Command::Launch(args) => launch_convoy(args),
        Command::Plant(args) => ros_node(&ros_args, nodes::plant::run(args)),
        Command::Leader(args) => ros_node(&ros_args, nodes::leader::run(args)),
        Command::Follower(args) => {
            let ros = ros_args.clone();
            ros_node(&ros_args, nodes::follower::run(args, ros))
        }
    };
    nodes::exit_code(result)
}

/// Runs the launcher; a node that died makes the exit code 1.
fn launch_convoy(args: launch::LaunchArgs) -> anyhow::Result<()> {
    nodes::init_logging(None);
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    if runtime.block_on(launch::run(args))? {
        Ok(())
    } else {
        std::process::exit(1)
    }
}

/// Runs one ROS node process (see [`nodes::run_node`]).
fn ros_node(
    ros_args: &convoy_ros::args::RosArgs,
    node: impl std::future::Future<Output = anyhow::Result<()>>,
) -> anyhow::Result<()> {
    nodes::run_node(ros_args, node)
}

/// [`ros_node`] inside a `LocalSet`, for nodes that spawn a task per subscription.
fn ros_node_local(
    ros_args: &convoy_ros::args::RosArgs,
    node: impl std::future::Future<Output = anyhow::Result<()>>,
) -> anyhow::Result<()> {
    nodes::init_logging(ros_args.log_level.as_deref());
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    tokio::task::LocalSet::new().block_on(&runtime, node)
}

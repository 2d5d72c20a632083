//! `convoy sim`.

use anyhow::{Context, Result};
use convoy_config::LaunchConfig;
use convoy_core::{Event, FollowerMetrics, OffsetChange};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Arguments of `convoy sim`.
#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// The launch file.
    pub config: PathBuf,
    /// Where to write trajectory.csv and metrics.json.
    #[arg(long, short, default_value = "out/sim")]
    pub out: PathBuf,
    /// Overrides the file's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Overrides the file's duration, seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Also write the run as a rosbag2 bag (MCAP) here, with the topics and
    /// types a launched run has: every /robotI/odom and /robotI/cmd_vel.
    #[arg(long, value_name = "DIR")]
    pub bag: Option<PathBuf>,
    /// The bag's MCAP layout (with --bag).
    #[command(flatten)]
    pub storage: crate::storage_args::StorageArgs,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// The offline run as a bag: simulated time is the log and publish time.
struct SimBag {
    writer: convoy_bag::BagWriter,
    odom: Vec<convoy_bag::TopicId>,
    cmd: Vec<convoy_bag::TopicId>,
}

impl SimBag {
    fn create(dir: &Path, cfg: &LaunchConfig, storage: convoy_bag::StorageConfig) -> Result<Self> {
        let text = std::fs::read_to_string(&cfg.file).with_context(|| format!("reading {}", cfg.file.display()))?;
        let options = convoy_bag::WriterOptions {
            ros_distro: crate::bag_topics::ros_distro(),
            extra_metadata: vec![crate::bag_topics::config_record(&text, &cfg.file)],
            storage,
            ..convoy_bag::WriterOptions::default()
        };
        let mut writer = convoy_bag::BagWriter::create(dir, options)?;
        let (mut odom, mut cmd) = (Vec::new(), Vec::new());
        let mut writers = std::collections::BTreeMap::new();
        for (name, kind) in crate::bag_topics::convoy_topics(cfg.robots()) {
            let id = writer.add_topic(&kind.spec(&name))?;
            match kind {
                crate::bag_topics::Recordable::Odometry => odom.push(id),
                _ => cmd.push(id),
            }
            writers.insert(name, crate::bag_topics::SIM_WRITER.to_owned());
        }
        // One process wrote every topic, on the simulator's one clock.
        writer.update_metadata(crate::bag_topics::WRITERS_RECORD, writers)?;
        Ok(Self { writer, odom, cmd })
    }

    /// One step: each command published on cmd_vel this step (what the
    /// leader's script and each follower that ran a cycle sent), then every
    /// robot's odometry.
    fn step(
        &mut self,
        t_secs: f64,
        samples: &[convoy_core::RobotSample],
        commands: &[Option<convoy_core::Command>],
    ) -> Result<()> {
        let ns = (t_secs * 1e9).round() as u64;
        let stamp = convoy_ros::msg::Time::from_nanos(ns as i64);
        for (i, c) in commands.iter().enumerate() {
            let Some(c) = c else { continue };
            let twist = convoy_ros::msg::Twist::from_command(*c);
            self.writer.write(self.cmd[i], ns, ns, &convoy_ros::cdr::encode(&twist)?)?;
        }
        for (i, s) in samples.iter().enumerate() {
            let odom = convoy_ros::msg::Odometry::from_state(i, &s.pose, s.command, stamp);
            self.writer.write(self.odom[i], ns, ns, &convoy_ros::cdr::encode(&odom)?)?;
        }
        Ok(())
    }
}

pub fn run(args: &SimArgs) -> Result<()> {
    let mut cfg = LaunchConfig::load(&args.config)?;
    if let Some(seed) = args.seed {
        cfg.seed = seed;
    }
    if let Some(d) = args.duration {
        cfg.override_duration(d)?;
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let csv_path = args.out.join("trajectory.csv");
    let mut csv = BufWriter::new(File::create(&csv_path).with_context(|| format!("creating {}", csv_path.display()))?);
    convoy_report::trajectory_csv::write_header(&mut csv)?;
    let storage = args.storage.config()?;
    let mut bag = args.bag.as_deref().map(|dir| SimBag::create(dir, &cfg, storage)).transpose()?;

    let steps = (cfg.duration_secs * cfg.rate_hz).round() as u64;
    // Runs below two million robot-steps finish too fast to need progress.
    let long = steps.saturating_mul(cfg.robots() as u64) >= 2_000_000;
    let mut progress = crate::progress::Progress::new("simulating", steps, !args.quiet && long);
    let mut k = 0;
    let file = crate::offline::simulate(&cfg, |t, sim| {
        convoy_report::trajectory_csv::write_set(&mut csv, t, sim.samples())?;
        if let Some(bag) = &mut bag {
            bag.step(t, sim.samples(), sim.commands())?;
        }
        if !args.quiet {
            report_events(t, sim.events());
        }
        progress.tick(k);
        k += 1;
        Ok(())
    })?;
    csv.flush()?;
    if let Some(bag) = bag {
        let m = bag.writer.finish()?;
        if !args.quiet {
            println!(
                "wrote bag {}: {} messages on {} topics",
                args.bag.as_deref().unwrap_or(Path::new("")).display(),
                m.message_count,
                m.topics_with_message_count.len()
            );
        }
    }
    progress.done();
    convoy_report::write_metrics_file(&args.out, &file)?;
    if !args.quiet {
        print_summary(&cfg, &file.followers, &args.out);
    }
    Ok(())
}

/// Says what the followers' loops reported, as the follower nodes log it.
fn report_events(t_secs: f64, events: &[(usize, Event)]) {
    for (robot, e) in events {
        match e {
            Event::LawRefused(why) => eprintln!("warning: R{robot} at t = {t_secs:.3} s: law refused: {why}; commanding zero while it refuses"),
            Event::LawResumed => eprintln!("R{robot} at t = {t_secs:.3} s: the law computes again"),
            Event::Stale { timeout_secs } => eprintln!("warning: R{robot} at t = {t_secs:.3} s: leader odometry stale (none for {timeout_secs} s); commanding zero"),
            Event::Following { first: false } => eprintln!("R{robot} at t = {t_secs:.3} s: leader odometry back; following"),
            Event::Offset { source, change: change @ (OffsetChange::Jumped { .. } | OffsetChange::Drifting { .. }) } => {
                eprintln!("warning: R{robot} at t = {t_secs:.3} s: {} odometry: {change}", source.name())
            }
            Event::ConvoyLeaderStale { timeout_secs } => eprintln!("warning: R{robot} at t = {t_secs:.3} s: convoy leader odometry stale (none for {timeout_secs} s); following the predecessor alone"),
            Event::ConvoyLeaderHeard { first: false } => eprintln!("R{robot} at t = {t_secs:.3} s: convoy leader odometry back; feeding its speed forward"),
            Event::Following { first: true }
            | Event::ConvoyLeaderHeard { first: true }
            | Event::Rejected { .. }
            | Event::Offset { .. } => {}
        }
    }
}

fn print_summary(cfg: &LaunchConfig, followers: &[FollowerMetrics], out: &Path) {
    println!(
        "convoy sim: {} | {} robots, d = {} m, {} s at {} Hz, seed {} | metrics after {} s",
        cfg.name,
        cfg.robots(),
        cfg.spacing_m,
        cfg.duration_secs,
        cfg.rate_hz,
        cfg.seed,
        cfg.transient_secs
    );
    print!("{}", convoy_report::metrics_table(followers));
    println!("wrote {0}/trajectory.csv and {0}/metrics.json", out.display());
}

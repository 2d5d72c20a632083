//! `convoy analyze INPUT --out REPORT`: turns a bag (recorded live or written
//! by `convoy sim --bag`) or a trajectory.csv into metrics, figures and an
//! HTML page (convoy-report).
//!
//! From a bag, the robots' states come from `/robotI/odom`, grouped by the
//! plant's stamp (the plant stamps every robot of one step alike), and the
//! saturated commands from `/robotI/cmd_vel` run through the robot's limits
//! against the velocity the plant last applied. The launch file comes from
//! the bag's `convoy` record, or from `--config`.
//!
//! Which robots one plant stamped comes from the bag's `convoy_writers`
//! record (the participants that wrote each topic): robots of one writer
//! share its clock and are grouped by stamp, however late the recorder
//! logged them. Only robots of different writers (a plant per robot) are
//! compared to decide whether their clocks disagree, as the live monitor
//! does. A bag without the record (an older recorder's) has every robot
//! compared.

use crate::bag_topics::{Recordable, CONFIG_RECORD, WRITERS_RECORD};
use anyhow::{bail, Context as _, Result};
use convoy_bag::Bag;
use convoy_config::LaunchConfig;
use convoy_core::{noise::robot_seed, Command, NoiseSource, Pipeline, Pose, Relative, RobotSample};
use convoy_report::Run;
use convoy_ros::cdr;
use convoy_ros::msg::{Odometry, Twist};
use std::path::{Path, PathBuf};

/// Arguments of `convoy analyze`.
#[derive(Debug, clap::Args)]
pub struct AnalyzeArgs {
    /// A bag directory, or a trajectory.csv written by `convoy sim` or `convoy launch --out`.
    pub input: PathBuf,
    /// The report directory: metrics.json, figures (PNG, SVG), index.html.
    #[arg(long)]
    pub out: PathBuf,
    /// The launch file of the run; default: the one stored in the bag (or named in the
    /// metrics.json beside a trajectory.csv).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// How many newer stamps a sample set may wait behind for its last robot
/// (10 s at 100 Hz): a bag's messages are in receive order, which differs
/// from stamp order by a few milliseconds.
const SET_WINDOW: usize = 1000;

/// What the report needs beyond the metrics, collected set by set.
struct Collected {
    t_secs: Vec<f64>,
    poses: Vec<Vec<Pose>>,
    speeds_mps: Vec<Vec<f64>>,
    noise: Vec<Vec<(f64, f64)>>,
    sensors: Vec<Option<NoiseSource>>,
}

impl Collected {
    fn new(cfg: &LaunchConfig) -> Self {
        let n = cfg.robots();
        Self {
            t_secs: Vec::new(),
            poses: vec![Vec::new(); n],
            speeds_mps: vec![Vec::new(); n],
            noise: vec![Vec::new(); n - 1],
            sensors: cfg
                .followers
                .iter()
                .enumerate()
                .map(|(k, f)| (!f.noise.is_none()).then(|| NoiseSource::new(f.noise, robot_seed(cfg.seed, k + 1))))
                .collect(),
        }
    }

    fn take(&mut self, t: f64, set: &[RobotSample]) {
        self.t_secs.push(t);
        for (k, sensor) in self.sensors.iter_mut().enumerate() {
            if let Some(sensor) = sensor {
                let (leader, me) = (&set[k], &set[k + 1]);
                let rel = Relative::between(&me.pose, &leader.pose);
                let reading = sensor.read(rel.los_rad, leader.command.v_mps, leader.pose.theta_rad);
                self.noise[k].push((t, reading.los_noise_rad));
            }
        }
        for ((p, v), s) in self.poses.iter_mut().zip(&mut self.speeds_mps).zip(set) {
            p.push(s.pose);
            v.push(s.command.v_mps);
        }
    }
}

pub fn run(args: &AnalyzeArgs) -> Result<()> {
    let input = &args.input;
    let (cfg, bag) = if input.is_dir() {
        let bag = Bag::open(input)?;
        let cfg = match &args.config {
            Some(path) => LaunchConfig::load(path)?,
            None => config_from_bag(&bag)?,
        };
        (cfg, Some(bag))
    } else if input.extension().is_some_and(|e| e == "csv") {
        let cfg = match &args.config {
            Some(path) => LaunchConfig::load(path)?,
            None => config_beside_csv(input)?,
        };
        (cfg, None)
    } else if !input.exists() {
        bail!("{}: no such bag directory or trajectory.csv", input.display());
    } else {
        bail!("{}: neither a bag directory nor a .csv file", input.display());
    };
    let limits = cfg.limits();
    let mc = cfg.metrics_config();
    let headways_secs = mc.headways_secs.clone();
    let mut pipeline = Pipeline::new(mc, limits, cfg.rate_hz, SET_WINDOW);
    let mut collected = Collected::new(&cfg);
    let (source, rejected) = match &bag {
        Some(bag) => {
            (format!("bag {}", bag.dir().display()), from_bag(bag, &cfg, args.quiet, &mut pipeline, &mut collected)?)
        }
        None => (format!("trajectory {}", input.display()), from_csv(input, &cfg, &mut pipeline, &mut collected)?),
    };
    anyhow::ensure!(
        pipeline.sets() >= 2,
        "{}: only {} complete sample sets of the {} robots (is this the right launch file?)",
        input.display(),
        pipeline.sets(),
        cfg.robots()
    );
    if let Some(moved) = pipeline.moved_onto_receivers_clock().filter(|_| !args.quiet) {
        eprintln!("convoy analyze: {}", moved.describe("the bag's log"));
    }
    let result = pipeline.finish();
    let file = convoy_report::metrics_file(&cfg, &source, result.span_secs, result.sets, result.followers, result.gaps);
    let run = Run {
        name: cfg.name.clone(),
        source: source.clone(),
        spacing_m: cfg.spacing_m,
        laws: cfg.followers.iter().map(|f| f.law.law.name().to_owned()).collect(),
        t_secs: collected.t_secs,
        poses: collected.poses,
        speeds_mps: collected.speeds_mps,
        headways_secs,
        noise: collected.noise,
        gaps: file.gaps.clone(),
    };
    let followers = file.followers.clone();
    let files = convoy_report::write_report(&run, file, &args.out)?;
    if !args.quiet {
        println!(
            "convoy analyze: {} | {} | {} sample sets over {:.1} s, {} gaps{}",
            cfg.name,
            source,
            result.sets,
            result.span_secs,
            run.gaps.len(),
            if rejected > 0 { format!(", {rejected} non-finite samples rejected") } else { String::new() }
        );
        print!("{}", convoy_report::metrics_table(&followers));
        println!("wrote {} files to {} (open {}/index.html)", files.len(), args.out.display(), args.out.display());
    }
    Ok(())
}

fn config_from_bag(bag: &Bag) -> Result<LaunchConfig> {
    let record = bag.metadata_record(CONFIG_RECORD)?.with_context(|| {
        format!("{}: the bag holds no launch file (record it with --config); pass --config", bag.dir().display())
    })?;
    let text = record.get("config_yaml").context("the bag's convoy record has no config_yaml")?;
    let file = record.get("config_file").map_or_else(|| PathBuf::from("(bag)"), PathBuf::from);
    Ok(LaunchConfig::from_yaml_str(text, &file)?)
}

fn config_beside_csv(csv: &Path) -> Result<LaunchConfig> {
    let metrics = csv.with_file_name("metrics.json");
    let text = std::fs::read_to_string(&metrics).with_context(|| {
        format!("{}: no metrics.json beside it to name the launch file; pass --config", csv.display())
    })?;
    let value: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", metrics.display()))?;
    let path = value["config"].as_str().with_context(|| format!("{}: no \"config\" field", metrics.display()))?;
    Ok(LaunchConfig::load(Path::new(path))?)
}

/// `/robotI/leaf` → (I, leaf).
fn robot_topic(name: &str) -> Option<(usize, &str)> {
    let rest = name.strip_prefix("/robot")?;
    let (i, leaf) = rest.split_once('/')?;
    Some((i.parse().ok()?, leaf))
}

/// Feeds a bag's odometry and commands through the pipeline; returns the
/// non-finite samples rejected.
fn from_bag(bag: &Bag, cfg: &LaunchConfig, quiet: bool, pipeline: &mut Pipeline, out: &mut Collected) -> Result<u64> {
    let n = cfg.robots();
    let meta = bag.metadata();
    for i in 0..n {
        let name = convoy_ros::names::odom_topic(i);
        match meta.topic(&name) {
            None => bail!(
                "{}: no {name} in the bag, but the launch file has {n} robots (topics: {})",
                bag.dir().display(),
                meta.topics_with_message_count
                    .iter()
                    .map(|t| t.topic_metadata.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            Some(t) if Recordable::from_type_name(&t.topic_metadata.type_name) != Some(Recordable::Odometry) => bail!(
                "{}: {name} has type {}, expected nav_msgs/msg/Odometry",
                bag.dir().display(),
                t.topic_metadata.type_name
            ),
            Some(_) => {}
        }
    }
    tell_sources(bag, n, quiet, pipeline)?;
    let total = bag.metadata().message_count;
    let mut progress = crate::progress::Progress::new("decoding bag", total, !quiet && total > 200_000);
    let mut rejected = 0;
    let dir = bag.dir().display().to_string();
    // One file at a time, in the order it was written: a long bag is never held whole.
    bag.for_each_message(
        |done, _| progress.tick(done),
        |m| {
            let Some((i, leaf)) = robot_topic(&m.topic.name).filter(|(i, _)| *i < n) else { return Ok(()) };
            pipeline.heard(&m.topic.name, m.log_time_ns as i64);
            let undecodable = |e: convoy_ros::RosError| convoy_bag::Error::BadMessage {
                bag: dir.clone(),
                topic: m.topic.name.clone(),
                reason: e.to_string(),
            };
            match leaf {
                "odom" => {
                    let odom: Odometry = cdr::decode(m.data).map_err(undecodable)?;
                    let Ok(state) = odom.to_state() else {
                        rejected += 1;
                        return Ok(());
                    };
                    let sample = RobotSample { pose: state.pose, command: state.twist, saturated: false };
                    pipeline.odometry_received(i, state.stamp_nanos, m.log_time_ns as i64, sample, |t, set| {
                        out.take(t, set)
                    });
                }
                "cmd_vel" if Recordable::from_type_name(&m.topic.type_name) == Some(Recordable::Twist) => {
                    let twist: Twist = cdr::decode(m.data).map_err(undecodable)?;
                    match twist.to_command() {
                        Ok(cmd) => pipeline.command(i, cmd),
                        Err(_) => rejected += 1,
                    }
                }
                _ => {}
            }
            Ok(())
        },
    )?;
    pipeline.flush(|t, set| out.take(t, set));
    progress.done();
    Ok(rejected)
}

/// Tells the pipeline which robots' odometry the same writers wrote, from the
/// bag's [`WRITERS_RECORD`] (robots with the same list of writers are one
/// source).
fn tell_sources(bag: &Bag, n: usize, quiet: bool, pipeline: &mut Pipeline) -> Result<()> {
    let Some(writers) = bag.last_metadata_record(WRITERS_RECORD)? else {
        if !quiet {
            eprintln!(
                "convoy analyze: {} names no writers (an older recorder's bag): every robot's log times are \
                 compared to tell whether one plant stamped them",
                bag.dir().display()
            );
        }
        return Ok(());
    };
    let mut sources: Vec<&str> = Vec::new();
    for i in 0..n {
        let Some(list) = writers.get(&convoy_ros::names::odom_topic(i)) else { continue };
        let id = sources.iter().position(|s| s == list).unwrap_or_else(|| {
            sources.push(list);
            sources.len() - 1
        });
        pipeline.source(i, id as u128);
    }
    Ok(())
}

/// Feeds a trajectory.csv's rows through the pipeline; returns the
/// non-finite rows rejected.
fn from_csv(path: &Path, cfg: &LaunchConfig, pipeline: &mut Pipeline, out: &mut Collected) -> Result<u64> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    let expected = convoy_report::trajectory_csv::HEADER;
    anyhow::ensure!(
        header.trim() == expected,
        "{}: line 1 is {header:?}, expected the header {expected}",
        path.display()
    );
    let n = cfg.robots();
    let mut rejected = 0;
    for (k, line) in lines.enumerate() {
        let v = convoy_report::trajectory_csv::parse_row(line).map_err(|j| {
            anyhow::anyhow!("{}: line {}: field {j} of {line:?} is not a number", path.display(), k + 2)
        })?;
        let robot = v[1] as usize;
        anyhow::ensure!(
            robot < n,
            "{}: line {}: robot {robot}, but the launch file has {n} robots",
            path.display(),
            k + 2
        );
        if v.iter().any(|x| !x.is_finite()) {
            rejected += 1;
            continue;
        }
        // The file's times have microsecond resolution.
        let stamp_nanos = (v[0] * 1e6).round() as i64 * 1000;
        pipeline.heard("trajectory.csv", stamp_nanos);
        let sample =
            RobotSample { pose: Pose::new(v[2], v[3], v[4]), command: Command::new(v[5], v[6]), saturated: false };
        pipeline.odometry(robot, stamp_nanos, sample, |t, set| out.take(t, set));
    }
    Ok(rejected)
}

//! `convoy analyze INPUT --out REPORT`: turns a bag (recorded live or written
//! by `convoy sim --bag`) or a trajectory.csv into metrics, figures and an
//! HTML page (convoy-report).
//!
//! From a bag, the robots' states come from `/robotI/odom`, grouped by the
//! plant's stamp (the plant stamps every robot of one step alike), and the
//! saturated commands from `/robotI/cmd_vel` run through the robot's limits
//! against the velocity the plant last applied. The launch file comes from
//! the bag's `convoy` record, or from `--config`.

use crate::bag_topics::{Recordable, CONFIG_RECORD};
use anyhow::{bail, Context as _, Result};
use convoy_bag::Bag;
use convoy_config::LaunchConfig;
use convoy_core::{
    metrics_config, noise::robot_seed, Command, FollowerMetrics, MetricsAccumulator, NoiseSource, Pose, Relative,
    RobotSample, Unwrapper,
};
use convoy_report::{Gap, Run};
use convoy_ros::cdr;
use convoy_ros::msg::{Odometry, Twist};
use std::collections::BTreeMap;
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

/// Everything read from the input, before the metrics.
struct Samples {
    source: String,
    t_secs: Vec<f64>,
    sets: Vec<Vec<RobotSample>>,
    saturated: Option<Vec<u64>>,
    gaps: Vec<Gap>,
    rejected: u64,
}

pub fn run(args: &AnalyzeArgs) -> Result<()> {
    let input = &args.input;
    let (cfg, samples) = if input.is_dir() {
        let bag = Bag::open(input)?;
        let cfg = match &args.config {
            Some(path) => LaunchConfig::load(path)?,
            None => config_from_bag(&bag)?,
        };
        let samples = from_bag(&bag, &cfg, args.quiet)?;
        (cfg, samples)
    } else if input.extension().is_some_and(|e| e == "csv") {
        let cfg = match &args.config {
            Some(path) => LaunchConfig::load(path)?,
            None => config_beside_csv(input)?,
        };
        let samples = from_csv(input, &cfg)?;
        (cfg, samples)
    } else if !input.exists() {
        bail!("{}: no such bag directory or trajectory.csv", input.display());
    } else {
        bail!("{}: neither a bag directory nor a .csv file", input.display());
    };
    anyhow::ensure!(
        samples.sets.len() >= 2,
        "{}: only {} complete sample sets of the {} robots (is this the right launch file?)",
        input.display(),
        samples.sets.len(),
        cfg.robots()
    );

    let n = cfg.robots();
    let mut metrics = MetricsAccumulator::new(metrics_config(
        cfg.leader.as_ref(),
        &cfg.followers,
        &cfg.initial,
        cfg.spacing_m,
        cfg.transient_secs,
    ));
    let mut unwrap = vec![Unwrapper::new(); n];
    let mut poses: Vec<Vec<Pose>> = vec![Vec::with_capacity(samples.sets.len()); n];
    let mut noise: Vec<Vec<(f64, f64)>> = vec![Vec::new(); n - 1];
    let mut sensors: Vec<Option<NoiseSource>> = cfg
        .followers
        .iter()
        .enumerate()
        .map(|(k, f)| (!f.noise.is_none()).then(|| NoiseSource::new(f.noise, robot_seed(cfg.seed, k + 1))))
        .collect();
    // Time from the first sample: a recording is stamped on the wall clock.
    let t0 = samples.t_secs[0];
    let t_secs: Vec<f64> = samples.t_secs.iter().map(|t| t - t0).collect();
    for (t, set) in t_secs.iter().zip(&samples.sets) {
        let mut set = set.clone();
        for (s, u) in set.iter_mut().zip(&mut unwrap) {
            s.pose.theta_rad = u.update(s.pose.theta_rad);
        }
        metrics.push(*t, &set);
        for (k, sensor) in sensors.iter_mut().enumerate() {
            if let Some(sensor) = sensor {
                let (leader, me) = (&set[k], &set[k + 1]);
                let rel = Relative::between(&me.pose, &leader.pose);
                let reading = sensor.read(rel.los_rad, leader.command.v_mps, leader.pose.theta_rad);
                noise[k].push((*t, reading.los_noise_rad));
            }
        }
        for (p, s) in poses.iter_mut().zip(&set) {
            p.push(s.pose);
        }
    }
    let mut followers: Vec<FollowerMetrics> = metrics.finish();
    if let Some(saturated) = &samples.saturated {
        for m in &mut followers {
            m.saturated_commands = saturated[m.robot];
        }
    }
    let run = Run {
        name: cfg.name.clone(),
        source: samples.source.clone(),
        spacing_m: cfg.spacing_m,
        laws: cfg.followers.iter().map(|f| f.law.law.name().to_owned()).collect(),
        t_secs,
        poses,
        noise,
        gaps: samples.gaps.clone(),
    };
    let files = convoy_report::write_report(&run, &followers, &args.out)?;
    if !args.quiet {
        println!(
            "convoy analyze: {} | {} | {} sample sets over {:.1} s, {} gaps{}",
            cfg.name,
            samples.source,
            samples.sets.len(),
            run.t_secs.last().copied().unwrap_or(0.0),
            samples.gaps.len(),
            if samples.rejected > 0 {
                format!(", {} non-finite samples rejected", samples.rejected)
            } else {
                String::new()
            }
        );
        crate::sim_cmd::print_table(&followers);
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

/// The sample sets in which every robot has a sample, in time order, with their times
/// (the key times `secs_per_key`); a set missing a robot (a lost sample) is left out.
fn complete_sets(
    by_key: BTreeMap<i64, Vec<Option<RobotSample>>>,
    secs_per_key: f64,
) -> (Vec<f64>, Vec<Vec<RobotSample>>) {
    by_key
        .into_iter()
        .filter(|(_, set)| set.iter().all(Option::is_some))
        .map(|(key, set)| (key as f64 * secs_per_key, set.into_iter().flatten().collect()))
        .unzip()
}

/// `/robotI/leaf` → (I, leaf).
fn robot_topic(name: &str) -> Option<(usize, &str)> {
    let rest = name.strip_prefix("/robot")?;
    let (i, leaf) = rest.split_once('/')?;
    Some((i.parse().ok()?, leaf))
}

/// Gaps longer than five periods of the plant in a topic's log times.
fn gaps_of(topic: &str, times_ns: &[u64], start_ns: u64, rate_hz: f64) -> Vec<Gap> {
    let limit_ns = (5.0 / rate_hz * 1e9) as u64;
    times_ns
        .windows(2)
        .filter(|w| w[1] - w[0] > limit_ns)
        .map(|w| Gap {
            topic: topic.to_owned(),
            start_secs: (w[0] - start_ns) as f64 * 1e-9,
            duration_secs: (w[1] - w[0]) as f64 * 1e-9,
        })
        .collect()
}

fn from_bag(bag: &Bag, cfg: &LaunchConfig, quiet: bool) -> Result<Samples> {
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
    let total = bag.metadata().message_count;
    let mut progress = crate::progress::Progress::new("decoding bag", total, !quiet && total > 200_000);
    let limits: Vec<_> = std::iter::once(cfg.leader_limits).chain(cfg.followers.iter().map(|f| f.limits)).collect();
    let dt = 1.0 / cfg.rate_hz;
    let mut pending: BTreeMap<i64, Vec<Option<RobotSample>>> = BTreeMap::new();
    let mut applied = vec![Command::STOP; n];
    let mut saturated = vec![0u64; n];
    let mut log_times: BTreeMap<String, Vec<u64>> = BTreeMap::new();
    let mut rejected = 0;
    let dir = bag.dir().display().to_string();
    // One file at a time, in the order it was written: a long bag is never held whole.
    bag.for_each_message(
        |done, _| progress.tick(done),
        |m| {
            let Some((i, leaf)) = robot_topic(&m.topic.name).filter(|(i, _)| *i < n) else { return Ok(()) };
            log_times.entry(m.topic.name.clone()).or_default().push(m.log_time_ns);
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
                    applied[i] = state.twist;
                    let slot = pending.entry(state.stamp_nanos).or_insert_with(|| vec![None; n]);
                    slot[i] = Some(RobotSample { pose: state.pose, command: state.twist, saturated: false });
                }
                "cmd_vel" if Recordable::from_type_name(&m.topic.type_name) == Some(Recordable::Twist) => {
                    let twist: Twist = cdr::decode(m.data).map_err(undecodable)?;
                    match twist.to_command() {
                        Ok(cmd) => saturated[i] += u64::from(limits[i].saturate(cmd, applied[i], dt).1),
                        Err(_) => rejected += 1,
                    }
                }
                _ => {}
            }
            Ok(())
        },
    )?;
    progress.done();
    let (t_secs, sets) = complete_sets(pending, 1e-9);
    let start_ns = meta.starting_time_ns;
    let gaps = log_times.iter().flat_map(|(topic, times)| gaps_of(topic, times, start_ns, cfg.rate_hz)).collect();
    Ok(Samples {
        source: format!("bag {}", bag.dir().display()),
        t_secs,
        sets,
        saturated: Some(saturated),
        gaps,
        rejected,
    })
}

fn from_csv(path: &Path, cfg: &LaunchConfig) -> Result<Samples> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    anyhow::ensure!(
        header.trim() == "t,robot,x,y,theta,v,omega",
        "{}: line 1 is {header:?}, expected the header t,robot,x,y,theta,v,omega",
        path.display()
    );
    let n = cfg.robots();
    let mut by_time: BTreeMap<i64, Vec<Option<RobotSample>>> = BTreeMap::new();
    let mut rejected = 0;
    for (k, line) in lines.enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        let parse = |j: usize| -> Result<f64> {
            fields.get(j).and_then(|f| f.trim().parse::<f64>().ok()).with_context(|| {
                format!("{}: line {}: field {} of {line:?} is not a number", path.display(), k + 2, j + 1)
            })
        };
        let robot = parse(1)? as usize;
        anyhow::ensure!(
            robot < n,
            "{}: line {}: robot {robot}, but the launch file has {n} robots",
            path.display(),
            k + 2
        );
        let v: Vec<f64> = (0..7).map(parse).collect::<Result<_>>()?;
        if v.iter().any(|x| !x.is_finite()) {
            rejected += 1;
            continue;
        }
        let key = (v[0] * 1e6).round() as i64;
        let slot = by_time.entry(key).or_insert_with(|| vec![None; n]);
        slot[robot] = Some(RobotSample {
            pose: Pose::new(v[2], v[3], v[4]),
            command: Command::new(v[5], v[6]),
            saturated: false,
        });
    }
    let (t_secs, sets) = complete_sets(by_time, 1e-6);
    let stamps: Vec<u64> = t_secs.iter().map(|t| (t * 1e9) as u64).collect();
    let gaps = gaps_of("trajectory.csv", &stamps, stamps.first().copied().unwrap_or(0), cfg.rate_hz);
    Ok(Samples { source: format!("trajectory {}", path.display()), t_secs, sets, saturated: None, gaps, rejected })
}

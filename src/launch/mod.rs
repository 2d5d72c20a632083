//! `convoy launch CONFIG`: starts the plant, one process per follower and,
//! once every follower follows its leader, the leader, from a launch file
//! (the run's time starts with the leader's script, as in the offline
//! simulator); prefixes their log lines with their node names, shows a live
//! status line, and shuts everything down cleanly, as
//! `ros2 launch` does: SIGINT, then SIGTERM after 5 s, then SIGKILL after 5 s
//! more. A node that dies ends the run with a non-zero exit, unless the file
//! asks for `respawn: true`.

mod console;
pub(crate) mod monitor;

use crate::nodes::follower::control_loop_status_name;
use crate::nodes::{shutdown_signal, Endpoint, PARENT_PID_ENV};
use anyhow::{Context as _, Result};
use console::Console;
use convoy_config::LaunchConfig;
use convoy_core::FollowerMetrics;
use convoy_ros::msg::DiagnosticStatus;
use convoy_ros::names;
use futures::StreamExt;
use rustix::process::{kill_process, Pid, Signal};
use std::path::PathBuf;
use std::process::{ExitStatus, Stdio};
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::sync::mpsc;

/// Arguments of `convoy launch`.
#[derive(Debug, clap::Args)]
pub struct LaunchArgs {
    /// The launch file (the same files `convoy sim` reads).
    pub config: PathBuf,
    /// How long to run, seconds; default: the file's `duration_secs`.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Write the live run's trajectory.csv and metrics.json here, in the
    /// offline simulator's format.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Record the run into this bag directory (rosbag2, MCAP): every robot's
    /// odometry and command, and the launch file for `convoy analyze`.
    #[arg(long, value_name = "DIR")]
    pub record: Option<PathBuf>,
    /// The `--record` bag's MCAP layout (chunks, compression, CRCs), as `convoy record`'s.
    #[command(flatten)]
    pub record_storage: crate::storage_args::StorageArgs,
    /// Start only these nodes (comma separated: plant (or plant_I with
    /// --plant-per-robot), leader, follower_I, record), for a convoy spread
    /// over several machines or containers.
    #[arg(long, value_delimiter = ',', value_name = "NAMES")]
    pub nodes: Vec<String>,
    /// Run on simulated time: the plant publishes /clock and every node uses it.
    #[arg(long, conflicts_with = "plant_per_robot")]
    pub sim_time: bool,
    /// One plant process per robot (`plant_I`, running `convoy plant
    /// --robots I`), each stamping its robot's odometry on its own clock, as
    /// each robot's base driver would on its own computer.
    #[arg(long)]
    pub plant_per_robot: bool,
    /// Print nothing but node logs and errors.
    #[arg(long, short)]
    pub quiet: bool,
    /// The scheduling policy of the followers and the leader (`--sched` of
    /// each): with `batch`, one that wakes does not preempt another node,
    /// the plant included (see BENCHMARKS.md). The plant keeps the default.
    #[arg(long, value_enum, default_value_t = crate::nodes::sched::Sched::ON_SHARED_HOST)]
    pub sched: crate::nodes::sched::Sched,
    /// The nice value the convoy runs at, -20 to 19: the launcher sets its own
    /// (its monitor), and every node it starts (plant, followers, leader,
    /// recorder) inherits it, so that other busy processes on the host do not
    /// delay the convoy's steps and commands. Raising a priority needs root,
    /// CAP_SYS_NICE or an RLIMIT_NICE that permits it; where the host refuses,
    /// the launcher says so once and the convoy runs at the value it has.
    #[arg(long, default_value_t = crate::nodes::sched::CONTROL_NICE, allow_negative_numbers = true,
          value_parser = clap::value_parser!(i32).range(-20..=19))]
    pub nice: i32,
    /// Refuse to start unless every node of this launch (its monitor
    /// included) would run secured: `ROS_SECURITY_ENABLE=true` and each
    /// one's enclave in the keystore, where Permissive would run the ones
    /// without credentials unsecured.
    #[arg(long)]
    pub require_security: bool,
}

/// How long each stage of the shutdown escalation waits.
const ESCALATION: Duration = Duration::from_secs(5);

/// How long the launcher waits for a hub node (recorder, plant) to be
/// discovered before it starts the nodes after it anyway.
const HUB_WAIT: Duration = Duration::from_secs(20);

/// One node process the launcher runs.
#[derive(Debug, Clone)]
struct NodeSpec {
    name: String,
    args: Vec<String>,
    /// Whether `respawn: true` restarts it (not the recorder: its bag is finished or lost).
    respawn: bool,
    /// For a node that every other node talks to (the recorder, a plant):
    /// the topic and side whose discovery by the monitor shows it is up. It
    /// starts, and is up, before the nodes after it (see
    /// [`crate::nodes::LOOPBACK_ANNOUNCED_IDS`]).
    hub: Option<(String, Endpoint)>,
    /// For the leader: started only once every follower this launcher
    /// started follows its leader (see [`wait_for_followers`]).
    after_followers: bool,
}

/// A node that is running, and how to reach it.
#[derive(Debug)]
struct Running {
    spec: NodeSpec,
    pid: Option<u32>,
    done: bool,
}

/// A message from a node's watcher task.
#[derive(Debug)]
enum Event {
    Exited { index: usize, generation: u32, status: std::io::Result<ExitStatus> },
}

/// How the launcher starts its nodes: the launch file they read and the
/// clock and scheduling they run on.
struct Starts<'a> {
    config: &'a str,
    sim_time: bool,
    sched: crate::nodes::sched::Sched,
    nice: i32,
}

impl Starts<'_> {
    /// With the nice value each control node would set by default, made
    /// what the launcher runs at: inherited already, so no node tries (and
    /// warns) again.
    fn niced(&self, mut args: Vec<String>) -> Vec<String> {
        args.extend(["--nice".into(), self.nice.to_string()]);
        args
    }

    /// With the launch's scheduling policy too (followers and the leader).
    fn scheduled(&self, mut args: Vec<String>) -> Vec<String> {
        args.extend(["--sched".into(), self.sched.arg().into()]);
        self.niced(args)
    }

    /// On simulated time when the launch is.
    fn timed(&self, mut args: Vec<String>) -> Vec<String> {
        if self.sim_time {
            args.push("--sim-time".into());
        }
        args
    }

    /// The recorder into `dir` of every live topic.
    fn recorder(&self, cfg: &LaunchConfig, dir: &str) -> NodeSpec {
        let mut args: Vec<String> =
            vec!["record".into(), "-o".into(), dir.into(), "--config".into(), self.config.into()];
        args.extend(crate::bag_topics::live_topics(cfg.robots()).into_iter().map(|(name, _)| name));
        NodeSpec {
            name: "record".into(),
            args,
            respawn: false,
            hub: Some((names::odom_topic(0), Endpoint::Reader)),
            after_followers: false,
        }
    }

    /// The plant of every robot (`None`), or of robot `i` alone.
    fn plant(&self, robot: Option<usize>) -> NodeSpec {
        let args = match robot {
            None => self.timed(vec!["plant".into(), "--config".into(), self.config.into()]),
            Some(i) => vec!["plant".into(), "--config".into(), self.config.into(), "--robots".into(), i.to_string()],
        };
        NodeSpec {
            name: names::plant_node(robot.as_ref().map(std::slice::from_ref)),
            args: self.niced(args),
            respawn: true,
            hub: Some((names::odom_topic(robot.unwrap_or(0)), Endpoint::Writer)),
            after_followers: false,
        }
    }

    fn follower(&self, i: usize) -> NodeSpec {
        let args = vec!["follower".into(), "--robot".into(), i.to_string(), "--config".into(), self.config.into()];
        NodeSpec {
            name: names::follower_node(i),
            args: self.scheduled(self.timed(args)),
            respawn: true,
            hub: None,
            after_followers: false,
        }
    }

    fn leader(&self) -> NodeSpec {
        NodeSpec {
            name: names::LEADER_NODE.into(),
            args: self.scheduled(vec!["leader".into(), "--config".into(), self.config.into()]),
            respawn: true,
            hub: None,
            after_followers: true,
        }
    }
}

fn node_specs(
    cfg: &LaunchConfig,
    config: &str,
    sim_time: bool,
    plant_per_robot: bool,
    record: Option<&str>,
    sched: crate::nodes::sched::Sched,
    nice: i32,
) -> Vec<NodeSpec> {
    let starts = Starts { config, sim_time, sched, nice };
    let mut specs = Vec::new();
    // The recorder starts first, so that it is subscribed before the plant's first sample.
    if let Some(dir) = record {
        specs.push(starts.recorder(cfg, dir));
    }
    if plant_per_robot {
        specs.extend((0..cfg.robots()).map(|i| starts.plant(Some(i))));
    } else {
        specs.push(starts.plant(None));
    }
    specs.extend((1..cfg.robots()).map(|i| starts.follower(i)));
    // Last, once the followers follow: a leader that drove off while they
    // started would leave the first of them a gap to catch up, which
    // velocity pursuit passes on, larger, down the chain (BENCHMARKS.md).
    if cfg.leader.is_some() {
        specs.push(starts.leader());
    }
    specs
}

/// `--nodes` names with ranges written out: `follower_1-40` is `follower_1`
/// to `follower_40`, `plant_0-9` likewise; any other name stays as it is.
fn expand_node_names(names: &[String]) -> Vec<String> {
    let mut out = Vec::with_capacity(names.len());
    for name in names {
        let range = name.rsplit_once('_').and_then(|(prefix, range)| {
            let (a, b) = range.split_once('-')?;
            let (a, b) = (a.parse::<usize>().ok()?, b.parse::<usize>().ok()?);
            (a <= b).then(|| (a..=b).map(|i| format!("{prefix}_{i}")).collect::<Vec<_>>())
        });
        match range {
            Some(expanded) => out.extend(expanded),
            None => out.push(name.clone()),
        }
    }
    out
}

/// The nodes of `all` that `--nodes` names (all of them when it names
/// none); the recorder, when there is one, is kept either way (`--record`
/// asks for it by itself). An unknown name is refused with the known ones.
fn select_nodes(all: Vec<NodeSpec>, nodes: &[String], config: &std::path::Path) -> Result<Vec<NodeSpec>> {
    if nodes.is_empty() {
        return Ok(all);
    }
    for name in nodes {
        if !all.iter().any(|s| &s.name == name) {
            let known: Vec<&str> = all.iter().map(|s| s.name.as_str()).collect();
            let known = match known.len() {
                0..=12 => known.join(", "),
                n => format!(
                    "{}, …, {} ({n} nodes; a range such as follower_1-10 names several)",
                    known[..6].join(", "),
                    known[n - 1]
                ),
            };
            anyhow::bail!("--nodes: no node named {name:?} in {}; it has {known}", config.display());
        }
    }
    Ok(all.into_iter().filter(|s| nodes.contains(&s.name) || s.name == "record").collect())
}

/// The DDS participants one launcher runs on its host: each of its nodes,
/// and its own monitor.
fn participants_on_host(specs: &[NodeSpec]) -> usize {
    specs.len() + 1
}

/// Refuses a launch whose participants RustDDS cannot number on one host
/// (see [`convoy_ros::env::PARTICIPANT_IDS`]): the followers past the limit
/// would never start, and the ones before it would run beside them for
/// nothing. `whole` says whether `specs` is the whole launch file (no `--nodes`).
fn fits_one_host(cfg: &LaunchConfig, specs: &[NodeSpec], config: &std::path::Path, whole: bool) -> Result<()> {
    let limit = usize::from(convoy_ros::env::PARTICIPANT_IDS);
    let needed = participants_on_host(specs);
    if needed <= limit {
        return Ok(());
    }
    let count = |pred: &dyn Fn(&str) -> bool| specs.iter().filter(|s| pred(&s.name)).count();
    let followers = count(&|n| n.starts_with("follower_"));
    let plants = count(&|n| n == names::PLANT_NODE || n.starts_with("plant_"));
    let others = specs.len() - followers - plants;
    let robots = cfg.robots();
    let allowed = if whole {
        // Each robot past the first adds a follower, and with a plant per robot a plant too.
        let per_robot = if plants > 1 { 2 } else { 1 };
        let over = (needed - limit).div_ceil(per_robot);
        format!("allowed on one host: robots up to {}", robots.saturating_sub(over))
    } else {
        format!("allowed: {limit} participants on one host, so fewer nodes in this host's --nodes")
    };
    // The example's shares: two halves, or hosts of 100 followers.
    const SHARE: usize = 100;
    let first = (robots / 2).clamp(1, SHARE);
    anyhow::bail!(
        "{}: robots: {robots} puts {needed} DDS participants on this host ({followers} followers, {plants} \
         plant(s), {others} other node(s) and the launcher's monitor), but RustDDS numbers at most {limit} \
         participants of one domain on one host (ids 0-{}), fewer if tools or other nodes share the domain; \
         {allowed}. Spread the convoy over hosts, with DDS between them: run convoy launch on each with its share, \
         for example --nodes plant,leader,follower_1-{first} on one and --nodes follower_{}-{} on the next{} \
         (docs/across-machines.md)",
        config.display(),
        limit - 1,
        first + 1,
        (first + SHARE).min(robots - 1),
        if first + SHARE < robots - 1 { ", and so on" } else { "" },
    )
}

/// Which share of a launch file one host runs, as `convoy launch`'s
/// `--nodes`, `--plant-per-robot` and `--record` give it.
#[derive(Debug, Clone, Default)]
pub struct HostShare {
    /// The nodes `--nodes` names (every node when empty).
    pub nodes: Vec<String>,
    /// One plant per robot.
    pub plant_per_robot: bool,
    /// A recorder too.
    pub record: bool,
}

/// How many DDS participants a launch of `cfg` (from `config`) would put
/// on one host running `share`; refused as `convoy launch` refuses it.
fn participants_of_share(cfg: &LaunchConfig, config: &std::path::Path, share: &HostShare) -> Result<usize> {
    let path = config.to_str().context("the launch file's path is not UTF-8")?;
    let sched = crate::nodes::sched::Sched::ON_SHARED_HOST;
    let all = node_specs(cfg, path, false, share.plant_per_robot, share.record.then_some("bag"), sched, 0);
    Ok(participants_on_host(&share_specs(all, cfg, config, &share.nodes)?))
}

/// The nodes of `all` that `--nodes` (`names`, ranges allowed) gives one
/// host, refused unless they fit on it: what `convoy launch` starts and
/// what `convoy check` counts.
fn share_specs(
    all: Vec<NodeSpec>,
    cfg: &LaunchConfig,
    config: &std::path::Path,
    names: &[String],
) -> Result<Vec<NodeSpec>> {
    let nodes = expand_node_names(names);
    let specs = select_nodes(all, &nodes, config)?;
    fits_one_host(cfg, &specs, config, nodes.is_empty())?;
    Ok(specs)
}

/// The DDS node name a launched node takes (the recorder's is `convoy_record`).
fn dds_node_name(spec: &NodeSpec) -> &str {
    if spec.name == "record" {
        names::RECORDER_NODE
    } else {
        &spec.name
    }
}

/// How the nodes `node_names` of one launch would run under `security`:
/// `Ok(None)` when each runs secured, or security is off and not required;
/// a warning naming the ones that would run unsecured (enabled, Permissive,
/// their enclave's files missing); an error naming them where
/// `require` (`--require-security`), and naming the ones that Enforce would
/// refuse (each node would refuse by itself, one by one, later).
fn security_of_share(
    security: &convoy_ros::security::SecurityEnv,
    node_names: &[&str],
    require: bool,
) -> Result<Option<String>> {
    use convoy_ros::security::Secured;
    if !security.enabled {
        anyhow::ensure!(
            !require,
            "--require-security: ROS_SECURITY_ENABLE is not true, so all {} nodes of this launch would run unsecured",
            node_names.len()
        );
        return Ok(None);
    }
    let mut unsecured = Vec::new();
    let mut refused = Vec::new();
    for &name in node_names {
        match security.decide(name) {
            Ok(Secured::Unsecured(why)) => unsecured.push((name, why)),
            Ok(_) => {}
            Err(e) => refused.push((name, e.to_string())),
        }
    }
    let list = |nodes: &[(&str, String)]| nodes.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ");
    if let Some((_, first)) = refused.first() {
        anyhow::bail!(
            "{} of {} nodes would refuse to start ({}); the first: {first}",
            refused.len(),
            node_names.len(),
            list(&refused)
        );
    }
    let Some((_, first)) = unsecured.first() else { return Ok(None) };
    let summary = format!(
        "{} of {} nodes would run UNSECURED ({}), anyone on the domain able to read and drive them; the first: {first}",
        unsecured.len(),
        node_names.len(),
        list(&unsecured)
    );
    anyhow::ensure!(
        !require,
        "--require-security: {summary}. Create their enclaves (convoy keystore create) or point ROS_SECURITY_KEYSTORE \
         at the keystore that has them"
    );
    Ok(Some(format!(
        "warning: security: {summary}. The plant and each follower among them report it at ERROR on /diagnostics; \
         --require-security (or ROS_SECURITY_STRATEGY=Enforce) refuses such a launch"
    )))
}

/// `convoy check`: loads each launch file as `convoy launch` would, and
/// checks that the share of it one host runs fits on that host; says what
/// it found for each, and fails if any is refused.
pub fn check(configs: &[PathBuf], share: &HostShare) -> Result<()> {
    let mut failed = 0;
    for path in configs {
        match LaunchConfig::load(path).map_err(anyhow::Error::from).and_then(|cfg| {
            let participants = participants_of_share(&cfg, path, share)?;
            Ok((cfg, participants))
        }) {
            Ok((cfg, participants)) => println!(
                "ok  {}: {} robots, leader {}, {} s at {} Hz; {participants} DDS participants on this host",
                path.display(),
                cfg.robots(),
                cfg.leader.as_ref().map_or("external", |t| t.name()),
                cfg.duration_secs,
                cfg.rate_hz
            ),
            Err(e) => {
                eprintln!("error: {e:#}");
                failed += 1;
            }
        }
    }
    anyhow::ensure!(failed == 0, "{failed} of {} launch files are invalid", configs.len());
    Ok(())
}

/// Starts one node process with its output forwarded, and a task that
/// reports its exit.
fn spawn(
    spec: &NodeSpec,
    index: usize,
    generation: u32,
    console: &Arc<Console>,
    events: &mpsc::UnboundedSender<Event>,
) -> Result<u32> {
    let mut child = tokio::process::Command::new(crate::node_process::program_for(&spec.args)?)
        .args(&spec.args)
        .envs(crate::node_process::node_env())
        .env(PARENT_PID_ENV, std::process::id().to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        // Its own process group: a terminal's Ctrl-C reaches the launcher,
        // which then stops the nodes in order.
        .process_group(0)
        .spawn()
        .with_context(|| format!("starting {}", spec.name))?;
    let pid = child.id().context("child has no pid")?;
    type Output = Box<dyn tokio::io::AsyncRead + Unpin + Send>;
    let outputs: [(Option<Output>, bool); 2] = [
        (child.stdout.take().map(|s| Box::new(s) as Output), false),
        (child.stderr.take().map(|s| Box::new(s) as Output), true),
    ];
    for (stream, to_stderr) in outputs {
        if let Some(stream) = stream {
            let console = Arc::clone(console);
            let name = spec.name.clone();
            tokio::spawn(async move {
                let mut lines = BufReader::new(stream).lines();
                while let Ok(Some(line)) = lines.next_line().await {
                    console.line(&name, &line, to_stderr);
                }
            });
        }
    }
    let events = events.clone();
    tokio::spawn(async move {
        let status = child.wait().await;
        let _ = events.send(Event::Exited { index, generation, status });
    });
    Ok(pid)
}

fn signal(pid: u32, sig: Signal) {
    if let Some(pid) = i32::try_from(pid).ok().and_then(Pid::from_raw) {
        let _ = kill_process(pid, sig);
    }
}

/// What `convoy launch` settles before anything starts: the launch file,
/// the nodes of this host's share, and the monitor's name.
struct Plan {
    cfg: LaunchConfig,
    /// The launch file's path, as the nodes are given it.
    config: String,
    console: Arc<Console>,
    specs: Vec<NodeSpec>,
    monitor_name: String,
}

/// Checks everything the launch names (the recording, the nodes, whether
/// they fit and how they are secured) before anything is made: no
/// directory, no participant (the monitor's included).
fn plan(args: &LaunchArgs) -> Result<Plan> {
    let mut cfg = LaunchConfig::load(&args.config)?;
    if let Some(d) = args.duration {
        cfg.override_duration(d)?;
    }
    let config = args.config.to_str().context("the launch file's path is not UTF-8")?.to_string();
    let console = Arc::new(Console::new());
    // First, so that the monitor's DDS threads and every node started inherit it.
    if let Err(e) = crate::nodes::sched::set_nice(args.nice) {
        console.line("launch", &format!("warning: --nice {}: {e}", args.nice), true);
    }
    let nice = crate::nodes::sched::current_nice().unwrap_or(args.nice);
    let record = match &args.record {
        Some(dir) => {
            anyhow::ensure!(!dir.exists(), "--record {}: the bag directory exists already", dir.display());
            Some(dir.to_str().context("the --record path is not UTF-8")?.to_string())
        }
        None => None,
    };
    // The recording's layout, checked before anything starts (a bad preset or file is named).
    args.record_storage.config()?;
    let storage = args.record_storage.to_args();
    anyhow::ensure!(
        record.is_some() || storage.is_empty(),
        "{} applies to the recording: give --record DIR too",
        storage.first().map_or("", String::as_str)
    );
    let mut all = node_specs(&cfg, &config, args.sim_time, args.plant_per_robot, record.as_deref(), args.sched, nice);
    if let Some(recorder) = all.iter_mut().find(|s| s.name == "record") {
        recorder.args.extend(storage);
    }
    let specs = share_specs(all, &cfg, &args.config, &args.nodes)?;
    // One launcher per robot computer (each with --nodes plant_I,follower_I)
    // gives each monitor its own name; the one that runs the leader keeps the usual one.
    let monitor_name = if args.nodes.is_empty() || args.nodes.iter().any(|n| n == names::LEADER_NODE) {
        names::MONITOR_NODE.to_string()
    } else {
        // A range's hyphen is no character of a ROS name.
        format!("{}_{}", names::MONITOR_NODE, args.nodes.join("_").replace('-', "_to_"))
    };
    // Which nodes would run unsecured, said once here rather than in each of
    // a hundred nodes' logs, or refused.
    let security = convoy_ros::RosEnv::from_env()?.security;
    let node_names: Vec<&str> = specs.iter().map(dds_node_name).chain([monitor_name.as_str()]).collect();
    if let Some(warning) = security_of_share(&security, &node_names, args.require_security)? {
        console.line("launch", &warning, true);
    }
    Ok(Plan { cfg, config, console, specs, monitor_name })
}

/// The nodes a launcher started, and what it does when one exits.
struct Nodes {
    running: Vec<Running>,
    /// Each node's start count, so that an old process's exit is told from its successor's.
    generations: Vec<u32>,
    /// Nodes to start again, and when.
    respawns: Vec<(usize, tokio::time::Instant)>,
    /// The node whose death fails the run.
    failed: Option<String>,
    console: Arc<Console>,
    tx: mpsc::UnboundedSender<Event>,
}

impl Nodes {
    fn start(&mut self, spec: &NodeSpec) -> Result<()> {
        let index = self.running.len();
        let pid = spawn(spec, index, 0, &self.console, &self.tx)?;
        self.running.push(Running { spec: spec.clone(), pid: Some(pid), done: false });
        Ok(())
    }

    /// Stops every node still running, saying why.
    async fn stop_all(&mut self, rx: &mut mpsc::UnboundedReceiver<Event>, reason: &str) {
        self.console.finish();
        self.console.line("launch", &format!("shutting down: {reason}"), true);
        shutdown_children(&mut self.running, rx, &self.generations, &self.console).await;
    }

    /// When the next respawn is due.
    fn next_respawn(&self) -> Option<tokio::time::Instant> {
        self.respawns.iter().map(|(_, at)| *at).min()
    }

    /// Starts again every node whose respawn is due.
    fn respawn_due(&mut self) -> Result<()> {
        let now = tokio::time::Instant::now();
        let due: Vec<usize> = self.respawns.iter().filter(|(_, at)| *at <= now).map(|(i, _)| *i).collect();
        self.respawns.retain(|(_, at)| *at > now);
        for index in due {
            self.generations[index] += 1;
            let pid = spawn(&self.running[index].spec, index, self.generations[index], &self.console, &self.tx)?;
            self.running[index].pid = Some(pid);
            self.running[index].done = false;
            self.console.line("launch", &format!("respawned {}", self.running[index].spec.name), true);
        }
        Ok(())
    }

    /// A node exited: it is respawned (`respawn: true`), or the launch
    /// ends, why returned. An exit of a process already replaced is no news.
    fn exited(
        &mut self,
        cfg: &LaunchConfig,
        index: usize,
        generation: u32,
        status: std::io::Result<ExitStatus>,
    ) -> Option<String> {
        if generation != self.generations[index] {
            return None;
        }
        let node = &mut self.running[index];
        node.done = true;
        node.pid = None;
        let name = node.spec.name.clone();
        let how = match &status {
            Ok(s) => s.to_string(),
            Err(e) => e.to_string(),
        };
        if cfg.respawn && node.spec.respawn {
            let line = format!("{name} died ({how}); respawning in {} s", cfg.respawn_delay_secs);
            self.console.line("launch", &line, true);
            self.respawns.push((index, tokio::time::Instant::now() + Duration::from_secs_f64(cfg.respawn_delay_secs)));
            None
        } else {
            self.failed = Some(format!("{name} died ({how})"));
            Some(format!("{name} died"))
        }
    }
}

/// Starts the nodes in order: each hub once the previous is up, the leader
/// once the followers follow. Returns why the launch was interrupted, if it was.
async fn start_all(
    plan: &Plan,
    nodes: &mut Nodes,
    monitor: &mut monitor::Monitor,
    rx: &mut mpsc::UnboundedReceiver<Event>,
    shutdown: &mut (impl std::future::Future<Output = Result<&'static str>> + Unpin),
    quiet: bool,
) -> Result<Option<String>> {
    // The followers this launcher starts (with --nodes, maybe not all).
    let followers: Vec<usize> =
        (1..plan.cfg.robots()).filter(|&i| plan.specs.iter().any(|s| s.name == names::follower_node(i))).collect();
    for spec in &plan.specs {
        if spec.after_followers {
            let wait = wait_for_followers(monitor, &followers, rx, shutdown, &plan.console, quiet).await;
            if let Some(why) = after_wait(wait, &nodes.tx) {
                return Ok(Some(why));
            }
            // The run, its duration and its sample sets start with the
            // leader's script, as the offline simulator's do.
            monitor.start_now();
        }
        nodes.start(spec)?;
        if let Some((topic, side)) = &spec.hub {
            let wait = wait_for_hub(&monitor.ros, &spec.name, topic, *side, rx, shutdown, &plan.console).await;
            if let Some(why) = after_wait(wait, &nodes.tx) {
                return Ok(Some(why));
            }
        }
    }
    Ok(None)
}

/// Watches the running convoy until its duration is up, a signal, or a
/// node's death that ends it; then stops every node.
async fn supervise(
    cfg: &LaunchConfig,
    nodes: &mut Nodes,
    monitor: &mut monitor::Monitor,
    rx: &mut mpsc::UnboundedReceiver<Event>,
    shutdown: &mut (impl std::future::Future<Output = Result<&'static str>> + Unpin),
    quiet: bool,
) -> Result<()> {
    let console = Arc::clone(&nodes.console);
    let diagnostics = monitor.diagnostics.take();
    let reports = futures::stream::iter(diagnostics.iter()).flat_map(|s| s.async_stream());
    futures::pin_mut!(reports);
    let tf_sub = monitor.tf.take().context("the monitor's /tf subscription, taken once")?;
    let frames = tf_sub.async_stream();
    futures::pin_mut!(frames);
    // Counted from the last node's start (the leader's, where there is one).
    let deadline = tokio::time::sleep(Duration::from_secs_f64(cfg.duration_secs));
    futures::pin_mut!(deadline);
    let mut status_tick = tokio::time::interval(Duration::from_secs(if console.is_tty() { 1 } else { 5 }));
    let reason = loop {
        let next_respawn = nodes.next_respawn();
        tokio::select! {
            why = &mut *shutdown => break why?.to_string(),
            () = &mut deadline => break format!("{} s elapsed", cfg.duration_secs),
            Some(msg) = frames.next() => if let Ok((tf, info)) = msg {
                monitor.take_tf(&tf, &info)?;
                if let Some(news) = monitor.news() {
                    console.line("monitor", &news, false);
                }
            },
            Some(report) = reports.next() => if let Ok((array, info)) = report {
                monitor.take_diagnostics(&array, &info);
            },
            _ = status_tick.tick() => if !quiet {
                console.status(monitor::status_line(monitor.latest.as_ref()));
            },
            () = async { match next_respawn { Some(at) => tokio::time::sleep_until(at).await, None => std::future::pending().await } } => {
                nodes.respawn_due()?;
            },
            Some(Event::Exited { index, generation, status }) = rx.recv() => {
                if let Some(why) = nodes.exited(cfg, index, generation, status) {
                    break why;
                }
            },
        }
    };
    nodes.stop_all(rx, &reason).await;
    Ok(())
}

pub async fn run(args: LaunchArgs) -> Result<bool> {
    let plan = plan(&args)?;
    if let Some(out) = &args.out {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    }
    let csv = args.out.as_ref().map(|o| o.join("trajectory.csv"));
    // The monitor first, then each hub once it is up, then the rest: on
    // loopback every node must find the hubs and the monitor, which it does
    // only if they hold the first participant ids (see LOOPBACK_ANNOUNCED_IDS).
    let mut monitor = monitor::Monitor::new(&plan.cfg, csv.as_deref(), &plan.monitor_name)?;
    let shutdown = shutdown_signal();
    futures::pin_mut!(shutdown);
    let (tx, mut rx) = mpsc::unbounded_channel();
    let mut nodes = Nodes {
        running: Vec::with_capacity(plan.specs.len()),
        generations: vec![0u32; plan.specs.len()],
        respawns: Vec::new(),
        failed: None,
        console: Arc::clone(&plan.console),
        tx,
    };
    let interrupted = start_all(&plan, &mut nodes, &mut monitor, &mut rx, &mut shutdown, args.quiet).await?;
    let (cfg, console) = (&plan.cfg, &plan.console);
    if !args.quiet {
        console.status(format!(
            "launched {} nodes from {} for {} s",
            nodes.running.len(),
            plan.config,
            cfg.duration_secs
        ));
    }
    match interrupted {
        Some(why) => nodes.stop_all(&mut rx, &why).await,
        None => {
            supervise(cfg, &mut nodes, &mut monitor, &mut rx, &mut shutdown, args.quiet).await?;
        }
    }
    let result = monitor.finish()?;
    monitor.ros.stop().await;
    let samples = result.sets;
    let file =
        convoy_report::metrics_file(cfg, "convoy launch", result.span_secs, samples, result.followers, result.gaps);
    if let Some(out) = &args.out {
        convoy_report::write_metrics_file(out, &file)?;
    }
    if !args.quiet {
        print_summary(cfg, &file.followers, samples);
    }
    match nodes.failed {
        Some(why) => {
            eprintln!("error: {why}");
            Ok(false)
        }
        None => Ok(true),
    }
}

/// How a wait before a node's start ended (for a hub node to be
/// discovered, for the followers to follow).
enum HubWait {
    /// The monitor discovered it (or the followers follow), or the wait gave up.
    Up,
    /// A node exited first; the event is for the main loop.
    Exited(Event),
    /// The launcher was told to stop.
    Interrupted(String),
}

/// Acts on how a wait before the next node's start ended: a node's exit
/// goes to the main loop (which respawns it or fails the run), and the
/// reason to stop, if the launcher was told to, is returned.
fn after_wait(wait: HubWait, events: &mpsc::UnboundedSender<Event>) -> Option<String> {
    match wait {
        HubWait::Up => None,
        HubWait::Exited(event) => {
            let _ = events.send(event);
            None
        }
        HubWait::Interrupted(why) => Some(why),
    }
}

/// Waits until the monitor discovers hub node `name` (an endpoint on
/// `topic`), until a node exits, or for [`HUB_WAIT`] (then says so and goes on).
async fn wait_for_hub(
    monitor: &crate::nodes::RosNode,
    name: &str,
    topic: &str,
    side: Endpoint,
    rx: &mut mpsc::UnboundedReceiver<Event>,
    shutdown: &mut (impl std::future::Future<Output = Result<&'static str>> + Unpin),
    console: &Console,
) -> HubWait {
    let give_up = tokio::time::Instant::now() + HUB_WAIT;
    let mut check = tokio::time::interval(Duration::from_millis(20));
    loop {
        tokio::select! {
            why = &mut *shutdown => return HubWait::Interrupted(why.map_or_else(|e| e.to_string(), str::to_string)),
            Some(event) = rx.recv() => return HubWait::Exited(event),
            _ = check.tick() => {
                if monitor.discovered(topic, side) {
                    return HubWait::Up;
                }
                if tokio::time::Instant::now() >= give_up {
                    console.line(
                        "launch",
                        &format!("{name} not discovered within {} s; starting the other nodes anyway", HUB_WAIT.as_secs()),
                        true,
                    );
                    return HubWait::Up;
                }
            }
        }
    }
}

/// How long the launcher waits for the followers to follow before it starts
/// the leader anyway (99 followers start in 3-10 s on two cores).
const FOLLOWERS_WAIT: Duration = Duration::from_secs(60);

/// How long a follower whose `/diagnostics` the monitor has not heard must
/// have commanded its robot (its plant reports the robot moving on its
/// commands) to count as following.
const COMMANDING_FOR: Duration = Duration::from_secs(3);

/// Where the wait for one follower stands.
#[derive(Debug, Clone, Copy, Default)]
struct FollowerReady {
    /// What its last control-loop status said (None: none heard).
    following: Option<bool>,
    /// When its plant first reported its robot moving on its commands.
    commanding_since: Option<tokio::time::Instant>,
}

impl FollowerReady {
    /// Whether it follows: its status says so, or, where the monitor has
    /// heard no status of it (under load RustDDS's discovery can leave one
    /// writer unmatched for minutes), it has commanded its robot for
    /// [`COMMANDING_FOR`], which it does from its first own odometry, from
    /// the plant that publishes its leader's too.
    fn ready(&self, now: tokio::time::Instant) -> bool {
        match self.following {
            Some(following) => following,
            None => self.commanding_since.is_some_and(|t| now - t >= COMMANDING_FOR),
        }
    }
}

/// Waits until each of `followers` (robot indices) follows its leader
/// ([`FollowerReady`]: its control-loop status on `/diagnostics` is OK once
/// it has its leader's odometry, which the plant publishes before the
/// leader drives), so that the leader starts a convoy at rest at its
/// spacing; until a node exits; or for [`FOLLOWERS_WAIT`] (then says which
/// do not follow, and goes on).
async fn wait_for_followers(
    monitor: &mut monitor::Monitor,
    followers: &[usize],
    rx: &mut mpsc::UnboundedReceiver<Event>,
    shutdown: &mut (impl std::future::Future<Output = Result<&'static str>> + Unpin),
    console: &Console,
    quiet: bool,
) -> HubWait {
    if followers.is_empty() {
        return HubWait::Up;
    }
    // Out of the monitor while the wait reads it, which hands it each report too.
    let diagnostics = monitor.diagnostics.take();
    let mut wait = FollowersWait {
        followers,
        statuses: followers.iter().enumerate().map(|(k, &i)| (control_loop_status_name(i), k)).collect(),
        ready: vec![FollowerReady::default(); followers.len()],
        started: tokio::time::Instant::now(),
    };
    // The stream goes before the subscription is handed back.
    let outcome = {
        let reports = futures::stream::iter(diagnostics.iter()).flat_map(|s| s.async_stream());
        futures::pin_mut!(reports);
        let mut tick = tokio::time::interval(Duration::from_secs(if console.is_tty() { 1 } else { 5 }));
        let mut check = tokio::time::interval(Duration::from_millis(500));
        loop {
            tokio::select! {
                why = &mut *shutdown => break HubWait::Interrupted(why.map_or_else(|e| e.to_string(), str::to_string)),
                Some(event) = rx.recv() => break HubWait::Exited(event),
                Some(report) = reports.next() => if let Ok((array, info)) = report {
                    wait.take(&array);
                    monitor.take_diagnostics(&array, &info);
                },
                _ = check.tick() => if wait.over(console, quiet) {
                    break HubWait::Up;
                },
                _ = tick.tick() => if !quiet {
                    let count = wait.ready_count(tokio::time::Instant::now());
                    console.status(format!("waiting for the followers to follow: {count} of {}", followers.len()));
                },
            }
        }
    };
    monitor.diagnostics = diagnostics;
    outcome
}

/// Where the wait for the followers stands.
struct FollowersWait<'a> {
    /// Their robot indices.
    followers: &'a [usize],
    /// Each one's control-loop status name, and its index in `followers`.
    statuses: std::collections::HashMap<String, usize>,
    ready: Vec<FollowerReady>,
    started: tokio::time::Instant,
}

impl FollowersWait<'_> {
    /// A `/diagnostics` message: a follower's control-loop status says
    /// whether it follows; a plant's status of a follower's robot, level OK,
    /// says the robot moves on its commands.
    fn take(&mut self, array: &convoy_ros::msg::DiagnosticArray) {
        for status in &array.status {
            if let Some(&k) = self.statuses.get(&status.name) {
                self.ready[k].following = Some(status.level == DiagnosticStatus::OK);
            } else if let Some(i) = names::plant_robot_status_robot(&status.name) {
                let k = self.followers.iter().position(|&f| f == i);
                if let Some(k) = k.filter(|_| status.level == DiagnosticStatus::OK) {
                    self.ready[k].commanding_since.get_or_insert_with(tokio::time::Instant::now);
                }
            }
        }
    }

    fn ready_count(&self, now: tokio::time::Instant) -> usize {
        self.ready.iter().filter(|r| r.ready(now)).count()
    }

    /// Whether the wait is over: every follower follows, or [`FOLLOWERS_WAIT`]
    /// is up (then says which do not); said on the console.
    fn over(&self, console: &Console, quiet: bool) -> bool {
        let now = tokio::time::Instant::now();
        let n = self.followers.len();
        if self.ready_count(now) == n {
            if !quiet {
                let unheard = self.ready.iter().filter(|r| r.following.is_none()).count();
                let by_commands = if unheard > 0 {
                    format!(", {unheard} of them by their robots moving on their commands: their own /diagnostics not heard")
                } else {
                    String::new()
                };
                let secs = self.started.elapsed().as_secs_f64();
                let line = format!("every follower follows ({n} in {secs:.1} s{by_commands}); starting the leader");
                console.line("launch", &line, false);
            }
            return true;
        }
        if self.started.elapsed() < FOLLOWERS_WAIT {
            return false;
        }
        let behind: Vec<String> = (self.followers.iter().zip(&self.ready))
            .filter(|(_, r)| !r.ready(now))
            .map(|(&i, _)| names::follower_node(i))
            .collect();
        let line = format!(
            "{} of {n} followers do not follow their leaders within {} s ({}); starting the leader anyway",
            behind.len(),
            FOLLOWERS_WAIT.as_secs(),
            behind.join(", ")
        );
        console.line("launch", &line, true);
        true
    }
}

/// SIGINT every node, then SIGTERM after 5 s, then SIGKILL after 5 s more.
async fn shutdown_children(
    running: &mut [Running],
    rx: &mut mpsc::UnboundedReceiver<Event>,
    generations: &[u32],
    console: &Console,
) {
    for (stage, sig) in [("SIGINT", Signal::INT), ("SIGTERM", Signal::TERM), ("SIGKILL", Signal::KILL)] {
        let alive: Vec<&Running> = running.iter().filter(|r| !r.done).collect();
        if alive.is_empty() {
            return;
        }
        if stage != "SIGINT" {
            let names: Vec<&str> = alive.iter().map(|r| r.spec.name.as_str()).collect();
            console.line("launch", &format!("{} still running; sending {stage}", names.join(", ")), true);
        }
        for r in &alive {
            if let Some(pid) = r.pid {
                signal(pid, sig);
            }
        }
        let wait = tokio::time::sleep(ESCALATION);
        futures::pin_mut!(wait);
        while running.iter().any(|r| !r.done) {
            tokio::select! {
                () = &mut wait => break,
                Some(Event::Exited { index, generation, .. }) = rx.recv() => if generation == generations[index] {
                    running[index].done = true;
                    running[index].pid = None;
                },
            }
        }
    }
}

fn print_summary(cfg: &LaunchConfig, metrics: &[FollowerMetrics], samples: u64) {
    println!(
        "convoy launch: {} | {} robots | {} odometry sets | metrics after {} s",
        cfg.name,
        cfg.robots(),
        samples,
        cfg.transient_secs
    );
    print!("{}", convoy_report::metrics_table(metrics));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nodes::sched::Sched;

    #[test]
    fn a_follower_follows_by_its_status_or_where_none_was_heard_by_commanding_for_a_while() {
        let t0 = tokio::time::Instant::now();
        let later = t0 + COMMANDING_FOR;
        let status = |following| FollowerReady { following: Some(following), commanding_since: Some(t0) };
        assert!(status(true).ready(t0));
        // A status that says it waits outweighs its commands (zero, while it waits).
        assert!(!status(false).ready(later));
        let unheard = FollowerReady { following: None, commanding_since: Some(t0) };
        assert!(!unheard.ready(later - Duration::from_millis(1)));
        assert!(unheard.ready(later));
        assert!(!FollowerReady::default().ready(later));
    }

    #[test]
    fn the_leader_starts_last_once_the_followers_follow() {
        let file = concat!(env!("CARGO_MANIFEST_DIR"), "/launch_configs/example1-circle-velocity-pursuit.yaml");
        let cfg = LaunchConfig::load(std::path::Path::new(file)).expect("example launch file");
        for plant_per_robot in [false, true] {
            let specs = node_specs(&cfg, file, false, plant_per_robot, Some("bag"), Sched::Batch, -10);
            let last = specs.last().expect("nodes");
            assert_eq!(last.name, names::LEADER_NODE);
            assert!(last.after_followers);
            assert!(specs.iter().filter(|s| s.after_followers).count() == 1, "{specs:?}");
            assert_eq!(specs.iter().filter(|s| s.args[0] == "follower").count(), cfg.robots() - 1);
        }
    }

    #[test]
    fn every_control_node_is_told_the_launchers_nice_value_and_the_recorder_inherits_it() {
        let file = concat!(env!("CARGO_MANIFEST_DIR"), "/launch_configs/example1-circle-velocity-pursuit.yaml");
        let cfg = LaunchConfig::load(std::path::Path::new(file)).expect("example launch file");
        for plant_per_robot in [false, true] {
            for nice in [-10, 0] {
                let specs = node_specs(&cfg, file, false, plant_per_robot, Some("bag"), Sched::Batch, nice);
                for s in &specs {
                    let given =
                        s.args.windows(2).filter(|w| w[0] == "--nice").map(|w| w[1].clone()).collect::<Vec<_>>();
                    let expected = if s.args[0] == "record" { vec![] } else { vec![nice.to_string()] };
                    assert_eq!(given, expected, "{}: {:?}", s.name, s.args);
                }
            }
        }
    }

    #[test]
    fn the_followers_and_the_leader_get_the_launchers_scheduling_policy_and_the_plant_keeps_its_own() {
        let file = concat!(env!("CARGO_MANIFEST_DIR"), "/launch_configs/example1-circle-velocity-pursuit.yaml");
        let cfg = LaunchConfig::load(std::path::Path::new(file)).expect("example launch file");
        for sched in [Sched::Batch, Sched::Other] {
            let specs = node_specs(&cfg, file, false, false, Some("bag"), sched, -10);
            assert!(specs.iter().any(|s| s.args[0] == "leader") && specs.iter().any(|s| s.args[0] == "plant"));
            for s in &specs {
                let given = s.args.windows(2).any(|w| w[0] == "--sched" && w[1] == sched.arg());
                assert_eq!(given, s.args[0] == "leader" || s.args[0] == "follower", "{}: {:?}", s.name, s.args);
            }
        }
    }

    #[test]
    fn node_ranges_are_written_out_and_other_names_kept() {
        let names = |v: &[&str]| expand_node_names(&v.iter().map(|s| s.to_string()).collect::<Vec<_>>());
        assert_eq!(
            names(&["plant", "follower_2-4", "leader"]),
            ["plant", "follower_2", "follower_3", "follower_4", "leader"]
        );
        assert_eq!(names(&["plant_0-1"]), ["plant_0", "plant_1"]);
        // Not ranges: kept as written, and refused later if no node has that name.
        assert_eq!(
            names(&["follower_4-2", "follower_x-3", "follower_3"]),
            ["follower_4-2", "follower_x-3", "follower_3"]
        );
    }

    #[test]
    fn a_share_is_counted_with_its_monitor_and_refused_past_the_hosts_ids() {
        let dir = tempfile::tempdir().expect("tmp");
        let example = concat!(env!("CARGO_MANIFEST_DIR"), "/launch_configs/example1-circle-velocity-pursuit.yaml");
        let text = std::fs::read_to_string(example).expect("example");
        let file = |robots: usize| {
            let p = dir.path().join(format!("r{robots}.yaml"));
            std::fs::write(&p, text.replace("robots: 6\n", &format!("robots: {robots}\n"))).expect("write");
            (LaunchConfig::load(&p).expect("valid"), p)
        };
        let share = |nodes: &[&str], plant_per_robot, record| HostShare {
            nodes: nodes.iter().map(|s| s.to_string()).collect(),
            plant_per_robot,
            record,
        };
        let (cfg, p) = file(118);
        assert_eq!(participants_of_share(&cfg, &p, &share(&[], false, false)).expect("fits"), 120);
        assert!(participants_of_share(&cfg, &p, &share(&[], false, true)).is_err(), "a recorder is one more");
        let (cfg, p) = file(119);
        let e = participants_of_share(&cfg, &p, &share(&[], false, false)).expect_err("121 participants");
        assert!(format!("{e}").contains("robots up to 118"), "{e}");
        assert_eq!(participants_of_share(&cfg, &p, &share(&["follower_1-118"], false, false)).expect("fits"), 119);
        let e =
            participants_of_share(&cfg, &p, &share(&["follower_1-119"], false, false)).expect_err("no follower_119");
        assert!(format!("{e}").contains("follower_119"), "{e}");
        let (cfg, p) = file(59);
        assert_eq!(participants_of_share(&cfg, &p, &share(&[], true, false)).expect("fits"), 119);
    }

    #[test]
    fn the_nodes_that_would_run_unsecured_are_named_once_and_refused_where_security_is_required() {
        use convoy_ros::security::{enclave_dir, enclave_of, SecurityEnv, Strategy, ENCLAVE_FILES};
        let keystore = tempfile::tempdir().expect("tmp");
        // The plant's enclave has its files; the followers' and the monitor's do not.
        let plant = enclave_dir(keystore.path(), &enclave_of(names::PLANT_NODE));
        std::fs::create_dir_all(&plant).expect("mkdir");
        for f in ENCLAVE_FILES {
            std::fs::write(plant.join(f), "").expect("write");
        }
        let nodes = [names::PLANT_NODE, "follower_1", "follower_2", names::MONITOR_NODE];
        let on = |strategy| SecurityEnv {
            enabled: true,
            strategy,
            keystore: Some(keystore.path().to_path_buf()),
            enclave_override: None,
        };
        let warning = security_of_share(&on(Strategy::Permissive), &nodes, false).expect("runs").expect("warns");
        assert!(
            warning.contains("3 of 4 nodes would run UNSECURED (follower_1, follower_2, convoy_launch)"),
            "{warning}"
        );
        assert!(warning.contains("enclaves/convoy/follower_1/") && warning.contains("--require-security"), "{warning}");
        let e = security_of_share(&on(Strategy::Permissive), &nodes, true).expect_err("required");
        assert!(format!("{e}").starts_with("--require-security: 3 of 4 nodes would run UNSECURED"), "{e}");
        let e = security_of_share(&on(Strategy::Enforce), &nodes, false).expect_err("Enforce refuses");
        assert!(
            format!("{e}").contains("3 of 4 nodes would refuse to start (follower_1, follower_2, convoy_launch)"),
            "{e}"
        );
        assert_eq!(security_of_share(&on(Strategy::Permissive), &nodes[..1], true).expect("secured"), None);
        assert_eq!(security_of_share(&SecurityEnv::OFF, &nodes, false).expect("off"), None);
        let e = security_of_share(&SecurityEnv::OFF, &nodes, true).expect_err("off but required");
        assert!(format!("{e}").contains("ROS_SECURITY_ENABLE is not true"), "{e}");
    }
}

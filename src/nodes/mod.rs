//! The ROS 2 nodes, each run as its own process: `convoy plant`,
//! `convoy leader` and `convoy follower --robot I`. Each is an adapter that
//! joins ROS I/O (convoy-ros) to the core (convoy-core); this module holds
//! what they share: start-up, logging and clean shutdown.

pub mod follower;
pub mod leader;
pub mod plant;
pub mod sched;
pub mod ticker;
mod writers;

use anyhow::{Context as _, Result};
use convoy_ros::{names, RosEnv};
use ros2_client::{Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, Subscription};
use std::time::Duration;

/// Set by `convoy launch` on its children: the launcher's process id. A child
/// whose parent is no longer that process shuts down, so a launcher killed
/// with SIGKILL leaves no orphans.
pub const PARENT_PID_ENV: &str = "CONVOY_LAUNCH_PID";

/// The default log filter: convoy's own messages at info; the DDS stack only
/// when it fails (RustDDS reports every discovery step at info and some
/// harmless shutdown steps as errors; ros2-client's node reports a spinner
/// already stopped, which [`RosNode::stop`] does on purpose). `RUST_LOG`
/// overrides it.
pub const DEFAULT_LOG_FILTER: &str =
    "warn,rustdds=off,ros2_client=error,ros2_client::node=off,convoy=info,convoy_ros=info";

/// Installs the log subscriber of a node process: to stderr, level from
/// `--ros-args --log-level` or `RUST_LOG` (default [`DEFAULT_LOG_FILTER`]).
pub fn init_logging(level: Option<&str>) {
    let filter = match level {
        Some(l) => tracing_subscriber::EnvFilter::new(format!("{DEFAULT_LOG_FILTER},convoy={l}")),
        None => tracing_subscriber::EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(DEFAULT_LOG_FILTER)),
    };
    use std::io::IsTerminal;
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_target(false)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .try_init();
}

/// This host's wall clock, nanoseconds since the Unix epoch (0 before it):
/// the clock odometry is stamped on, and RustDDS's reception and source
/// timestamps are read on.
pub fn wall_nanos() -> i64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as i64)
}

/// This process's arguments with `--ros-args …` split off (see
/// [`convoy_ros::args::split_ros_args`]); a bad one is printed as an error,
/// and `None` returned.
pub fn split_args() -> Option<(Vec<String>, convoy_ros::args::RosArgs)> {
    convoy_ros::args::split_ros_args(std::env::args().collect()).map_err(|e| eprintln!("error: {e}")).ok()
}

/// Runs one ROS node process on a single-threaded tokio runtime (RustDDS has
/// its own threads; the node's work is light and this keeps it cheap).
pub fn run_node(
    ros_args: &convoy_ros::args::RosArgs,
    node: impl std::future::Future<Output = anyhow::Result<()>>,
) -> anyhow::Result<()> {
    init_logging(ros_args.log_level.as_deref());
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(node)
}

/// Prints an error's chain once and gives the process's exit code (2 on error).
pub fn exit_code(result: anyhow::Result<()>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            for cause in e.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            std::process::ExitCode::from(2)
        }
    }
}

/// A running node: its ros2-client node, the spinner task that serves its
/// parameters and graph information, and the context under both. Fields
/// drop in order: node before context.
pub struct RosNode {
    pub node: Node,
    spinner: Option<tokio::task::JoinHandle<()>>,
    /// Whether its DDS is confined to loopback ([`RosEnv::loopback_only`]).
    loopback_only: bool,
    /// Its node name.
    name: String,
    /// Why it runs unsecured although security is enabled (Permissive, its
    /// credentials missing); `None` when secured or off.
    unsecured: Option<String>,
    _context: Context,
}

impl std::fmt::Debug for RosNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosNode")
            .field("participant_id", &self.participant_id())
            .field("loopback_only", &self.loopback_only)
            .finish_non_exhaustive()
    }
}

/// On loopback, participants announce themselves only to the first
/// participant ids (see [`LOOPBACK_ANNOUNCED_IDS`]): the nodes every other
/// node talks to (the plant, the recorder, the launcher's monitor, the
/// bench's probe) must hold one, and a follower or the leader, which talk
/// only to a plant, take an id above them ([`IdPlacement::AfterAnnounced`];
/// see [`Reannounce`]).
/// `convoy launch` and `convoy bench` start those nodes first, and such a
/// node warns when it holds no announced id.
pub use convoy_ros::{IdPlacement, LOOPBACK_ANNOUNCED_IDS};

/// Which side of a topic a discovered endpoint is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    Writer,
    Reader,
}

impl RosNode {
    /// Its `NAME: security` status at ERROR, for its `/diagnostics`, while
    /// it runs unsecured with `ROS_SECURITY_ENABLE=true` (under Permissive,
    /// its enclave's files missing): a monitor sees which nodes of a fleet
    /// anyone on the domain can drive, not only the node's own log.
    pub fn security_status(&self) -> Option<convoy_ros::msg::DiagnosticStatus> {
        self.unsecured.as_ref().map(|why| convoy_ros::msg::DiagnosticStatus {
            level: convoy_ros::msg::DiagnosticStatus::ERROR,
            name: format!("{}: security", self.name),
            message: "runs UNSECURED although ROS_SECURITY_ENABLE=true".into(),
            hardware_id: String::new(),
            values: vec![convoy_ros::msg::KeyValue { key: "why".into(), value: why.clone() }],
        })
    }

    /// The context under the node (its DDS participant and discovery).
    pub fn context(&self) -> &Context {
        &self._context
    }

    /// Its DDS participant's id (which sets its ports; see [`LOOPBACK_ANNOUNCED_IDS`]).
    pub fn participant_id(&self) -> u16 {
        self._context.domain_participant().participant_id()
    }

    /// For a node every other node must reach (a plant, the recorder, a
    /// monitor): warns when, confined to loopback, it holds a participant id
    /// that RustDDS does not announce to, so that nodes with such ids never
    /// discover it (see [`LOOPBACK_ANNOUNCED_IDS`]).
    pub fn warn_unless_announced(&self, talks_to: &str) {
        let id = self.participant_id();
        if self.loopback_only && id >= LOOPBACK_ANNOUNCED_IDS {
            tracing::warn!(
                "DDS participant id {id}: on loopback, participants announce themselves only to ids 0-{}, which other \
                 nodes hold, so {talks_to} (ids {} and up) will not discover this node; start it before the \
                 others that take the lowest ids (convoy launch does), or stop one of them",
                LOOPBACK_ANNOUNCED_IDS - 1,
                LOOPBACK_ANNOUNCED_IDS
            );
        }
    }

    /// Whether this node's participant has discovered a remote writer (or
    /// reader) on the ROS topic `topic`; a remote endpoint implies that its
    /// participant, and so its participant id, exists.
    pub fn discovered(&self, topic: &str, side: Endpoint) -> bool {
        let dds = names::dds_topic(topic);
        let dp = self._context.domain_participant();
        match side {
            Endpoint::Writer => dp.discovered_writers().iter().any(|w| w.publication_topic_data.topic_name == dds),
            Endpoint::Reader => dp.discovered_readers().iter().any(|r| r.subscription_topic_data.topic_name == dds),
        }
    }

    /// Stops the spinner and waits for it, so that its readers go before the
    /// DDS participant does (otherwise RustDDS logs errors on exit).
    pub async fn stop(&mut self) {
        self.node.stop_spinner();
        if let Some(handle) = self.spinner.take() {
            let _ = tokio::time::timeout(Duration::from_secs(1), handle).await;
        }
    }
}

/// Whether this process's DDS participant still has its threads.
///
/// RustDDS 0.15 ends its event loop and its discovery thread when their poll
/// fails, and on Linux `epoll_wait` fails with EINTR after the process was
/// stopped and continued (SIGSTOP then SIGCONT, a debugger, a frozen cgroup),
/// with or without a signal handler. The participant is then dead while the
/// node runs on: a follower frozen for a second never heard odometry or sent
/// a command again. A node that finds them gone builds its participant again
/// ([`dds_participant_dead`] says so). Linux only (the threads' names in
/// `/proc/self/task`); elsewhere, and where `/proc` cannot be read, `true`.
pub fn dds_threads_alive() -> bool {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else { return true };
    let names: Vec<String> = tasks
        .filter_map(|t| std::fs::read_to_string(t.ok()?.path().join("comm")).ok())
        .map(|n| n.trim().to_string())
        .collect();
    if names.is_empty() {
        return true;
    }
    // The kernel keeps 15 bytes of a thread's name: "RustDDS Participant N
    // event loop" and "RustDDS discovery thread".
    let has = |prefix: &str| names.iter().any(|n| n.starts_with(prefix));
    has("RustDDS Partici") && has("RustDDS discove")
}

/// For a node's periodic check: whether its participant must be built
/// again because [`dds_threads_alive`] found its threads gone, said in the
/// log when so.
pub fn dds_participant_dead() -> bool {
    let dead = !dds_threads_alive();
    if dead {
        tracing::warn!(
            "its DDS participant's threads have ended (RustDDS ends them when a poll is interrupted, as after \
             SIGSTOP and SIGCONT); building the participant again, its state kept"
        );
    }
    dead
}

/// A node on the domain and network the environment names, with its
/// spinner (parameter services, graph information) running.
pub fn start_node(name: &str, options: NodeOptions) -> Result<RosNode> {
    start_node_in(&RosEnv::from_env()?, name, options)
}

/// A node on the domain and network of `env`, with its spinner running; its
/// participant takes the lowest free id (a node others must reach).
pub fn start_node_in(env: &RosEnv, name: &str, options: NodeOptions) -> Result<RosNode> {
    start_node_placed(env, name, options, IdPlacement::Lowest)
}

/// As [`start_node_in`], its participant id placed as `placement` says.
pub fn start_node_placed(env: &RosEnv, name: &str, options: NodeOptions, placement: IdPlacement) -> Result<RosNode> {
    let secured = env.security.decide(name)?;
    match &secured {
        convoy_ros::security::Secured::Off => {}
        convoy_ros::security::Secured::Unsecured(warning) => tracing::warn!("{warning}"),
        convoy_ros::security::Secured::Enclave { name: enclave, dir } => {
            // Our own check first: RustDDS's refusals do not always name the file.
            convoy_keystore::check_enclave(dir)
                .map_err(|e| anyhow::anyhow!("security: enclave {enclave} of {name} is not valid: {e}"))?;
        }
    }
    let context = env.context_placed(&secured, placement)?;
    if let convoy_ros::security::Secured::Enclave { name: enclave, dir } = &secured {
        tracing::info!("DDS Security on: enclave {enclave} ({})", dir.display());
    }
    let node_name = NodeName::new("/", name).map_err(|e| anyhow::anyhow!("node name {name:?}: {e:?}"))?;
    let mut node = context.new_node(node_name, options).map_err(|e| anyhow::anyhow!("creating node {name}: {e:?}"))?;
    let spinner = node.spinner().map_err(|e| anyhow::anyhow!("spinner of {name}: {e:?}"))?;
    let spinner = tokio::spawn(async move {
        if let Err(e) = spinner.spin().await {
            tracing::error!("spinner stopped: {e:?}");
        }
    });
    if env.range == convoy_ros::DiscoveryRange::Off {
        tracing::warn!(
            "ROS_AUTOMATIC_DISCOVERY_RANGE=OFF: RustDDS cannot turn discovery off; \
             {name} is confined to this host's loopback instead"
        );
    }
    tracing::info!(
        "node {name} on ROS_DOMAIN_ID {} ({:?}{}), DDS participant id {}",
        env.domain_id,
        env.range,
        env.address.map(|a| format!(", address {a}")).unwrap_or_default(),
        context.domain_participant().participant_id()
    );
    let unsecured = match secured {
        convoy_ros::security::Secured::Unsecured(why) => Some(why),
        _ => None,
    };
    Ok(RosNode {
        node,
        spinner: Some(spinner),
        loopback_only: env.loopback_only(),
        name: name.to_string(),
        unsecured,
        _context: context,
    })
}

fn topic_name(topic: &str) -> Result<Name> {
    let (ns, base) = names::split(topic);
    Name::new(ns, base).map_err(|e| anyhow::anyhow!("topic name {topic:?}: {e:?}"))
}

/// The topic `topic` of type `pkg/msg/Type` with QoS `qos`.
fn topic(
    node: &Node,
    topic: &str,
    pkg: &str,
    ty: &str,
    qos: &ros2_client::QosProfile,
) -> Result<ros2_client::dds::rustdds::Topic> {
    node.create_topic(&topic_name(topic)?, MessageTypeName::new(pkg, ty), qos)
        .map_err(|e| anyhow::anyhow!("topic {topic}: {e:?}"))
}

/// A publisher of `pkg/msg/Type` on `topic` with the control QoS.
pub fn publisher<M: serde::Serialize>(node: &mut Node, name: &str, pkg: &str, ty: &str) -> Result<Publisher<M>> {
    publisher_with(node, name, pkg, ty, convoy_ros::qos::control())
}

/// A subscription to `pkg/msg/Type` on `topic` with the control QoS
/// (`CONVOY_CONTROL_QOS` overrides it, for experiments).
pub fn subscription<M: 'static>(node: &mut Node, name: &str, pkg: &str, ty: &str) -> Result<Subscription<M>> {
    let t = topic(node, name, pkg, ty, &convoy_ros::qos::control())?;
    let qos = std::env::var(convoy_ros::qos::CONTROL_QOS_ENV).ok();
    let qos = convoy_ros::qos::control_subscription_from(qos.as_deref())?;
    create_subscription(node, &t, name, qos)
}

/// How often a subscription is tried again while RustDDS's queue of new
/// readers is full, and how long apart: up to 10 s in all.
const READER_QUEUE_RETRIES: u32 = 500;
const READER_QUEUE_WAIT: Duration = Duration::from_millis(20);

/// Creates a reader, waiting while RustDDS's queue of readers to add is full.
/// That queue holds 100 and its participant's event loop drains it; a node
/// that makes more readers than that while the loop is starved of CPU (a
/// plant of 100 robots, a monitor of 50, or the bench's probe, on two busy
/// cores) got "Cannot add DataReader ... sending on a full channel" and
/// failed to start. The reader that failed is dropped, which withdraws it
/// from discovery again, so the same call is made again once the loop has
/// had time to drain the queue.
fn create_subscription<M: 'static>(
    node: &mut Node,
    topic: &ros2_client::dds::rustdds::Topic,
    name: &str,
    qos: ros2_client::QosProfile,
) -> Result<Subscription<M>> {
    let mut retries = 0;
    loop {
        match node.create_subscription(topic, Some(qos.clone())) {
            Ok(s) => {
                if retries > 0 {
                    tracing::debug!("subscription to {name}: made after {retries} waits for RustDDS's reader queue");
                }
                return Ok(s);
            }
            Err(e) if retries < READER_QUEUE_RETRIES && format!("{e:?}").contains("full channel") => {
                retries += 1;
                std::thread::sleep(READER_QUEUE_WAIT);
            }
            Err(e) => anyhow::bail!("subscription to {name}: {e:?}"),
        }
    }
}

/// A subscription to `pkg/msg/Type` on `topic` with the given QoS (both the
/// topic's and the reader's).
pub fn subscription_with<M: 'static>(
    node: &mut Node,
    name: &str,
    pkg: &str,
    ty: &str,
    qos: ros2_client::QosProfile,
) -> Result<Subscription<M>> {
    let t = topic(node, name, pkg, ty, &qos)?;
    create_subscription(node, &t, name, qos)
}

/// A publisher of `pkg/msg/Type` on `topic` with the given QoS.
pub fn publisher_with<M: serde::Serialize>(
    node: &mut Node,
    name: &str,
    pkg: &str,
    ty: &str,
    qos: ros2_client::QosProfile,
) -> Result<Publisher<M>> {
    let t = topic(node, name, pkg, ty, &qos)?;
    node.create_publisher(&t, Some(qos)).map_err(|e| anyhow::anyhow!("publisher on {name}: {e:?}"))
}

/// The plant's `/clock` publisher (rosgraph_msgs/Clock), on simulated time.
pub fn clock_publisher(node: &mut Node) -> Result<Publisher<convoy_ros::msg::Clock>> {
    publisher_with(node, names::CLOCK_TOPIC, "rosgraph_msgs", "Clock", convoy_ros::qos::clock())
}

/// A subscription to `/clock` (rosgraph_msgs/Clock), for nodes on simulated time.
pub fn clock_subscription(node: &mut Node) -> Result<Subscription<convoy_ros::msg::Clock>> {
    subscription_with(node, names::CLOCK_TOPIC, "rosgraph_msgs", "Clock", convoy_ros::qos::clock())
}

/// How long a node must have heard nothing, after its interfaces changed,
/// before it rebuilds its DDS participant.
pub const REBUILD_AFTER_QUIET: Duration = Duration::from_secs(2);

/// Notices that the network a node's DDS participant was built on changed
/// (an interface gone, or back under another name or index, as a robot's
/// Wi-Fi can): RustDDS's sockets and multicast memberships stay on the
/// interface they were made for, so such a node is deaf (or mute: a node
/// beside it on the same host may still reach it, while nobody else hears
/// its announcements) for good unless it builds its participant again. It
/// rebuilds once the new network has held still for one check, if an
/// interface it was built on is gone, or if it heard nothing for
/// [`REBUILD_AFTER_QUIET`] after any other change.
#[derive(Debug)]
pub struct NetWatch {
    built_on: convoy_ros::NetworkSnapshot,
    /// A changed network seen at the last check: it must hold still for one
    /// more check (an interface that just came back may not carry multicast
    /// yet, and a participant built then would announce itself to no one).
    candidate: Option<convoy_ros::NetworkSnapshot>,
    last_heard: std::time::Instant,
    said: bool,
}

impl NetWatch {
    /// Watches the interfaces `env` uses, as they are now.
    pub fn new(env: &RosEnv) -> Self {
        Self { built_on: env.interfaces(), candidate: None, last_heard: std::time::Instant::now(), said: false }
    }

    /// The node heard something.
    pub fn heard(&mut self) {
        self.last_heard = std::time::Instant::now();
    }

    /// Called now and then: the environment to rebuild the participant on,
    /// when the interfaces changed (see the type's notes); says what it
    /// found and does.
    pub fn check(&mut self, env: &RosEnv) -> Option<RosEnv> {
        let quiet = self.last_heard.elapsed();
        let now = env.interfaces();
        if now == self.built_on {
            self.candidate = None;
            return None;
        }
        // A co-located node (its own plant) that rebuilt first is heard
        // again, but a participant whose interface is gone stays mute to the
        // rest of the network: that alone is reason enough.
        let lost = now.lost_from(&self.built_on);
        if quiet < REBUILD_AFTER_QUIET && !lost {
            return None;
        }
        if !now.usable() {
            self.waiting(&now, "");
            self.candidate = None;
            return None;
        }
        if self.candidate.as_ref() != Some(&now) {
            self.candidate = Some(now);
            return None;
        }
        match env.again() {
            Ok((next, moved)) => {
                let on = match (moved, next.address) {
                    (Some(name), Some(a)) => format!(" on {name}, which now holds {a}"),
                    _ => String::new(),
                };
                let why = if quiet >= REBUILD_AFTER_QUIET {
                    format!("nothing heard for {:.1} s", quiet.as_secs_f64())
                } else {
                    "its interface is gone".to_string()
                };
                tracing::warn!(
                    "network changed (was {}, now {}) and {why}; rebuilding the DDS participant{on}",
                    self.built_on,
                    now
                );
                Some(next)
            }
            Err(e) => {
                self.waiting(&now, &format!(": {e}"));
                None
            }
        }
    }

    /// Says once that the network changed and the node waits for it.
    fn waiting(&mut self, now: &convoy_ros::NetworkSnapshot, why: &str) {
        if !self.said {
            tracing::warn!("network changed (was {}, now {now}); waiting for it to return{why}", self.built_on);
            self.said = true;
        }
    }
}

/// Announces a follower or the leader again when a plant it talks to does
/// not know it. On loopback a participant above the announced ids
/// ([`IdPlacement::AfterAnnounced`]) announces itself to the plants' ids
/// when it is built and then only every 10 s (RustDDS's participant
/// announcement period); a plant that starts, or restarts, after it misses
/// the first and would find it up to 10 s late. So while it knows no remote
/// endpoint of one of the topics it needs (a writer of a topic it listens
/// to, a reader of one it publishes), and its discovery has learnt nothing
/// new for a while (on a busy host discovery itself takes seconds), its
/// participant is built again, which announces it at once: after 1 s
/// without news, then 2 s, 4 s and 4 s. That covers one announcement period;
/// after that the periodic announcements do, and a plant that is gone for
/// good costs no more rebuilds. It starts over once every topic has its
/// remote endpoint again.
#[derive(Debug)]
pub struct Reannounce {
    /// Since when discovery has learnt nothing new (or since the last rebuild).
    since: std::time::Instant,
    /// Rebuilds since every topic last had its remote endpoint.
    attempts: usize,
    /// How many remote writers and readers its participant knew at the last check.
    known: usize,
    /// When each topic's remote endpoint was last known without looking (a
    /// sample came, or, for a published topic, a reader matched).
    heard: Vec<Option<std::time::Instant>>,
}

impl Reannounce {
    /// For a node that needs `topics` topics.
    pub fn new(topics: usize) -> Self {
        Self { since: std::time::Instant::now(), attempts: 0, known: 0, heard: vec![None; topics] }
    }

    /// Its participant was just built (again): the wait starts now, and the
    /// first check only counts what discovery knows. Without this, a build
    /// that took longer than the first wait (seconds on a busy host) was
    /// followed at once by another.
    pub fn built(&mut self) {
        self.since = std::time::Instant::now();
        self.known = usize::MAX;
    }

    /// The `topic`th topic's remote endpoint is known (a sample of it came,
    /// or a reader matched a publication): no need to look.
    pub fn heard(&mut self, topic: usize) {
        if let Some(h) = self.heard.get_mut(topic) {
            *h = Some(std::time::Instant::now());
        }
    }

    /// The waits without news before each rebuild.
    const WAITS: [Duration; 4] =
        [Duration::from_secs(1), Duration::from_secs(2), Duration::from_secs(4), Duration::from_secs(4)];
    /// How often [`Reannounce::due`] should be asked.
    pub const CHECK_PERIOD: Duration = Duration::from_millis(250);

    /// Whether `ros`'s participant should be built again now, to announce
    /// it: it holds an unannounced id on loopback, knows no remote endpoint
    /// on the side given of one of `topics` (a [`Endpoint::Writer`] of a
    /// topic it listens to, a [`Endpoint::Reader`] of one it publishes), and
    /// its discovery has learnt nothing new for the current wait.
    pub fn due(&mut self, ros: &RosNode, topics: &[(&str, Endpoint)]) -> bool {
        if !ros.loopback_only || ros.participant_id() < LOOPBACK_ANNOUNCED_IDS {
            return false;
        }
        let now = std::time::Instant::now();
        let recent = |k: usize| self.heard.get(k).copied().flatten().is_some_and(|t| now - t < Self::CHECK_PERIOD * 2);
        if (0..topics.len()).all(recent) {
            self.since = now;
            self.attempts = 0;
            return false;
        }
        let dp = ros.context().domain_participant();
        let writers = dp.discovered_writers();
        let readers = dp.discovered_readers();
        let missing: Vec<String> = topics
            .iter()
            .enumerate()
            .filter(|(k, _)| !recent(*k))
            .map(|(_, t)| *t)
            .filter(|(topic, side)| {
                let dds = names::dds_topic(topic);
                match side {
                    Endpoint::Writer => !writers.iter().any(|w| w.publication_topic_data.topic_name == dds),
                    Endpoint::Reader => !readers.iter().any(|r| r.subscription_topic_data.topic_name == dds),
                }
            })
            .map(|(topic, side)| format!("{} of {topic}", if side == Endpoint::Writer { "writer" } else { "reader" }))
            .collect();
        if missing.is_empty() {
            self.since = now;
            self.attempts = 0;
            return false;
        }
        let known = writers.len() + readers.len();
        if known != self.known {
            // Discovery is still learning: no announcement was missed yet.
            self.known = known;
            self.since = now;
            return false;
        }
        let Some(wait) = Self::WAITS.get(self.attempts) else { return false };
        if now.duration_since(self.since) < *wait {
            return false;
        }
        if self.attempts == 0 {
            tracing::info!(
                "no {} known: announcing its participant again, a few times (a plant that started after it has \
                 missed its announcement)",
                missing.join(" or ")
            );
        }
        self.since = now;
        self.attempts += 1;
        true
    }
}

/// How often plants and followers publish `/diagnostics`, as diagnostic_updater does.
pub const DIAGNOSTICS_PERIOD: Duration = Duration::from_secs(1);

/// The `/diagnostics` publisher (diagnostic_msgs/DiagnosticArray).
pub fn diagnostics_publisher(node: &mut Node) -> Result<Publisher<convoy_ros::msg::DiagnosticArray>> {
    publisher_with(node, names::DIAGNOSTICS_TOPIC, "diagnostic_msgs", "DiagnosticArray", convoy_ros::qos::diagnostics())
}

/// One key and value of a diagnostic status.
pub fn kv(key: &str, value: impl std::fmt::Display) -> convoy_ros::msg::KeyValue {
    convoy_ros::msg::KeyValue { key: key.to_owned(), value: value.to_string() }
}

/// A diagnostic array stamped `stamp_nanos` holding `status`.
pub fn diagnostic_array(
    stamp_nanos: i64,
    status: Vec<convoy_ros::msg::DiagnosticStatus>,
) -> convoy_ros::msg::DiagnosticArray {
    convoy_ros::msg::DiagnosticArray {
        header: convoy_ros::msg::Header {
            stamp: convoy_ros::msg::Time::from_nanos(stamp_nanos),
            frame_id: String::new(),
        },
        status,
    }
}

/// Resolves when the process should stop: SIGINT, SIGTERM, or (under
/// `convoy launch`) the launcher gone.
pub async fn shutdown_signal() -> Result<&'static str> {
    use tokio::signal::unix::{signal, SignalKind};
    let mut int = signal(SignalKind::interrupt()).context("SIGINT handler")?;
    let mut term = signal(SignalKind::terminate()).context("SIGTERM handler")?;
    let parent: Option<u32> = std::env::var(PARENT_PID_ENV).ok().and_then(|p| p.parse().ok());
    let orphaned = async move {
        match parent {
            None => std::future::pending::<()>().await,
            Some(pid) => loop {
                tokio::time::sleep(Duration::from_millis(250)).await;
                if std::os::unix::process::parent_id() != pid {
                    return;
                }
            },
        }
    };
    Ok(tokio::select! {
        _ = int.recv() => "SIGINT",
        _ = term.recv() => "SIGTERM",
        () = orphaned => "launcher gone",
    })
}

/// The current ROS time of `node` in nanoseconds (simulated if `use_sim_time`).
pub fn now_nanos(node: &Node) -> i64 {
    node.time_now().to_nanos()
}

//! `convoy record`: a ROS 2 node that subscribes to the convoy's topics (or
//! those named, or every topic of a type convoy knows) and writes a rosbag2
//! bag directory in MCAP storage, as `ros2 bag record -s mcap` does.
//!
//! Log time is the instant DDS received the sample, on this host's clock
//! (rosbag2's receive time), not when this node got round to it; publish time
//! is the DDS source timestamp. Every file also carries a `convoy_writers`
//! record ([`crate::bag_topics::WRITERS_RECORD`]): the DDS participants that
//! wrote each topic, so that `convoy analyze` knows which robots one plant
//! stamped, however late their samples were logged. SIGINT or SIGTERM
//! finishes the bag and says how long samples waited in this node; after
//! SIGKILL, `convoy bag reindex` recovers everything up to the last chunk, and
//! chunks close at least once a second.
//!
//! Its services are rosbag2's ([`crate::bag_control`]): `~/pause`,
//! `~/resume`, `~/is_paused`, `~/split_bagfile`, and in `--snapshot-mode`
//! `~/snapshot`, which writes the in-memory buffer of the newest messages
//! (bounded by `--max-cache-size` and `--max-cache-duration`) into a file of
//! its own.

use crate::bag_control::{Answer, Control, ControlServers};
use crate::bag_topics::{self, Recordable};
use crate::nodes::{shutdown_signal, start_node, subscription_with, RosNode};
use crate::topic_filter::TopicFilter;
use anyhow::{Context as _, Result};
use convoy_bag::cache::{CachedMessage, SnapshotCache};
use convoy_bag::{BagWriter, TopicId, WriterOptions};
use convoy_ros::msg::{Clock, DiagnosticArray, Odometry, TfMessage, Twist, TwistStamped};
use futures::StreamExt;
use ros2_client::{NodeOptions, Subscription};
use serde::{de::DeserializeOwned, Serialize};
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::{Duration, SystemTime, UNIX_EPOCH};
use tokio::sync::mpsc;
use tracing::{info, warn};

/// Arguments of `convoy record`.
#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    /// Topics to record (types by convoy's naming convention, or as discovered).
    pub topics: Vec<String>,
    /// Record every topic whose type convoy knows, as it is discovered.
    #[arg(long, short)]
    pub all: bool,
    /// Choose more topics as they are discovered, or leave some out.
    #[command(flatten)]
    pub filter: crate::topic_filter::FilterFlags,
    /// The bag directory to create; default rosbag2_YYYY_MM_DD-HH_MM_SS.
    #[arg(long, short)]
    pub output: Option<PathBuf>,
    /// The launch file of the run, stored in the bag for `convoy analyze`.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Split to a new file after this many bytes.
    #[arg(long, value_name = "BYTES")]
    pub max_bag_size: Option<u64>,
    /// Split to a new file after this many seconds.
    #[arg(long, value_name = "SECS")]
    pub max_bag_duration: Option<f64>,
    /// Close the open chunk at least this often, seconds (what a SIGKILL can lose).
    #[arg(long, default_value_t = 1.0, value_name = "SECS")]
    pub flush_interval: f64,
    /// The MCAP files' layout: chunks, compression, CRCs.
    #[command(flatten)]
    pub storage: crate::storage_args::StorageArgs,
    /// Keep the newest messages in memory only, and write them to the bag
    /// when `~/snapshot` is called (`convoy bag snapshot`); each snapshot is a
    /// file of its own.
    #[arg(long)]
    pub snapshot_mode: bool,
    /// The snapshot buffer's bound in payload bytes; 0: no size bound.
    #[arg(long, value_name = "BYTES", requires = "snapshot_mode", default_value_t = DEFAULT_CACHE_BYTES)]
    pub max_cache_size: u64,
    /// The snapshot buffer's bound in time: a snapshot holds what was received
    /// at most this long before it was asked for, seconds; 0: no time bound.
    #[arg(long, value_name = "SECS", requires = "snapshot_mode", default_value_t = 0.0)]
    pub max_cache_duration: f64,
    /// Start paused: nothing is recorded until `~/resume` (`convoy bag resume`).
    #[arg(long)]
    pub start_paused: bool,
}

/// rosbag2's default `--max-cache-size`, 100 MiB.
const DEFAULT_CACHE_BYTES: u64 = 100 * 1024 * 1024;

/// What is done with the samples: written, held for a snapshot, or (paused) dropped.
struct Recording {
    bag: BagWriter,
    writers: Writers,
    waits: Waits,
    paused: bool,
    /// Snapshot mode's buffer.
    cache: Option<SnapshotCache>,
    /// Samples dropped while paused.
    dropped_paused: u64,
    snapshots: u32,
}

impl Recording {
    /// Takes one sample; a topic's first sample from a participant updates
    /// the bag's record of writers first.
    fn take(&mut self, s: Sample) -> Result<()> {
        if self.paused {
            self.dropped_paused += 1;
            return Ok(());
        }
        if self.writers.note(s.topic, self.bag.topic_name(s.topic)?, s.writer) {
            self.bag.update_metadata(bag_topics::WRITERS_RECORD, self.writers.record())?;
        }
        self.waits.take(s.waited_ns);
        match &mut self.cache {
            Some(cache) => {
                let Sample { topic, log_time_ns, publish_time_ns, data, .. } = s;
                cache.push(CachedMessage { topic, log_time_ns, publish_time_ns, data });
                Ok(())
            }
            None => Ok(self.bag.write(s.topic, s.log_time_ns, s.publish_time_ns, &s.data)?),
        }
    }

    /// Takes every sample already waiting in the channel.
    fn take_waiting(&mut self, rx: &mut mpsc::UnboundedReceiver<Sample>) -> Result<()> {
        while let Ok(s) = rx.try_recv() {
            self.take(s)?;
        }
        Ok(())
    }

    /// Writes the snapshot buffer as it is at `now_ns` into a file of its own
    /// (its `convoy_snapshot` record says when); false if not in snapshot mode.
    fn snapshot(&mut self, now_ns: u64, max_duration_ns: u64) -> Result<bool> {
        let Some(cache) = &mut self.cache else { return Ok(false) };
        let messages = cache.take(now_ns);
        let record = [
            ("trigger_time_ns".to_owned(), now_ns.to_string()),
            ("max_cache_duration_ns".to_owned(), max_duration_ns.to_string()),
            ("messages".to_owned(), messages.len().to_string()),
        ];
        self.bag.write_file_metadata(SNAPSHOT_RECORD, record.into_iter().collect())?;
        for m in &messages {
            self.bag.write(m.topic, m.log_time_ns, m.publish_time_ns, &m.data)?;
        }
        self.snapshots += 1;
        let span = match (messages.first(), messages.last()) {
            (Some(a), Some(b)) => format!(
                "received {:.3} s to {:.3} s before it",
                now_ns.saturating_sub(a.log_time_ns) as f64 * 1e-9,
                now_ns.saturating_sub(b.log_time_ns) as f64 * 1e-9
            ),
            _ => "nothing held".to_owned(),
        };
        info!("snapshot {} at {now_ns} ns: {} messages, {span}", self.snapshots, messages.len());
        self.bag.split()?;
        Ok(true)
    }

    /// Answers one of the recorder's services.
    fn control(&mut self, control: Control, max_duration_ns: u64) -> Result<Answer> {
        Ok(match control {
            Control::Pause => {
                if !self.paused {
                    info!("paused: samples are dropped until ~/resume");
                }
                self.paused = true;
                Answer::Done
            }
            Control::Resume => {
                if self.paused {
                    info!("resumed ({} samples dropped while paused so far)", self.dropped_paused);
                }
                self.paused = false;
                Answer::Done
            }
            Control::IsPaused => Answer::Paused(self.paused),
            Control::SplitBagfile => {
                if self.bag.split()? {
                    info!("split: going on in file {}", self.bag.files().len() - 1);
                }
                Answer::Done
            }
            Control::Snapshot => Answer::Success(self.snapshot(wall_ns(), max_duration_ns)?),
            Control::TogglePaused | Control::PlayNext => Answer::Done,
        })
    }
}

/// The MCAP metadata record of a file a snapshot wrote: `trigger_time_ns`
/// (when `~/snapshot` was answered, on this host's clock, as log times are),
/// `max_cache_duration_ns`, `messages`.
pub const SNAPSHOT_RECORD: &str = "convoy_snapshot";

/// One received sample, on its way to the bag writer.
struct Sample {
    topic: TopicId,
    log_time_ns: u64,
    publish_time_ns: u64,
    /// The DDS participant that wrote it ([`convoy_ros::writer_participant`]).
    writer: u128,
    /// How long it waited in this node after DDS received it, ns.
    waited_ns: u64,
    data: Vec<u8>,
}

/// The participants that wrote each topic, in the order they first did:
/// the bag's [`bag_topics::WRITERS_RECORD`], kept up to date.
#[derive(Debug, Default)]
struct Writers {
    by_topic: std::collections::BTreeMap<TopicId, (String, Vec<u128>)>,
}

impl Writers {
    /// Notes that `writer` wrote on `topic` (named `name`); true if that is new.
    fn note(&mut self, topic: TopicId, name: &str, writer: u128) -> bool {
        let (_, seen) = self.by_topic.entry(topic).or_insert_with(|| (name.to_owned(), Vec::new()));
        let new = !seen.contains(&writer);
        if new {
            seen.push(writer);
        }
        new
    }

    /// The record: topic name → its writers' GUID prefixes, comma separated.
    fn record(&self) -> std::collections::BTreeMap<String, String> {
        self.by_topic
            .values()
            .map(|(name, ws)| {
                (name.clone(), ws.iter().map(|w| convoy_ros::participant_hex(*w)).collect::<Vec<_>>().join(","))
            })
            .collect()
    }
}

/// How long samples waited in this node between DDS's receipt and the writer.
#[derive(Debug, Default)]
struct Waits {
    samples: u64,
    over_10_ms: u64,
    over_100_ms: u64,
    max_ns: u64,
}

impl Waits {
    fn take(&mut self, waited_ns: u64) {
        self.samples += 1;
        self.over_10_ms += u64::from(waited_ns > 10_000_000);
        self.over_100_ms += u64::from(waited_ns > 100_000_000);
        self.max_ns = self.max_ns.max(waited_ns);
    }
}

impl std::fmt::Display for Waits {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "samples waited in this node up to {:.1} ms after DDS received them ({} of {} over 10 ms, {} over 100 ms; \
             their log time is DDS's receipt, so the wait does not move them)",
            self.max_ns as f64 * 1e-6,
            self.over_10_ms,
            self.samples,
            self.over_100_ms
        )
    }
}

fn wall_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

/// The default bag name, as `ros2 bag record` makes it (UTC).
fn default_output() -> PathBuf {
    let (y, mo, d, h, mi, s) = convoy_bag::info::utc_datetime(wall_ns());
    PathBuf::from(format!("rosbag2_{y}_{mo:02}_{d:02}-{h:02}_{mi:02}_{s:02}"))
}

fn check(args: &RecordArgs) -> Result<TopicFilter> {
    let filter = args.filter.filter(args.all, &args.topics)?;
    anyhow::ensure!(
        args.flush_interval.is_finite() && args.flush_interval > 0.0 && args.flush_interval <= 60.0,
        "--flush-interval = {} is out of range: allowed (0, 60] s",
        args.flush_interval
    );
    if let Some(d) = args.max_bag_duration {
        anyhow::ensure!(d.is_finite() && d > 0.0, "--max-bag-duration = {d} is out of range: allowed > 0 s");
    }
    if let Some(b) = args.max_bag_size {
        anyhow::ensure!(b >= 1024, "--max-bag-size = {b} is out of range: allowed ≥ 1024 bytes (rosbag2's minimum)");
    }
    anyhow::ensure!(
        args.max_cache_duration.is_finite() && (0.0..=86_400.0).contains(&args.max_cache_duration),
        "--max-cache-duration = {} is out of range: allowed 0 (no bound) to 86400 s",
        args.max_cache_duration
    );
    if args.snapshot_mode {
        SnapshotCache::new(args.max_cache_size, cache_duration_ns(args))?;
    }
    Ok(filter)
}

fn cache_duration_ns(args: &RecordArgs) -> u64 {
    (args.max_cache_duration * 1e9).round() as u64
}

/// The bag's layout, its distribution, and the launch file it records
/// (checked now: a bag whose configuration cannot be analysed is worth an
/// early error).
fn writer_options(args: &RecordArgs) -> Result<WriterOptions> {
    let mut options = WriterOptions {
        max_bag_size_bytes: args.max_bag_size,
        max_bag_duration_ns: args.max_bag_duration.map(|s| (s * 1e9) as u64),
        flush_interval_ns: (args.flush_interval * 1e9) as u64,
        ros_distro: bag_topics::ros_distro(),
        storage: args.storage.config()?,
        ..WriterOptions::default()
    };
    if let Some(path) = &args.config {
        convoy_config::LaunchConfig::load(path)?;
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        options.extra_metadata.push(bag_topics::config_record(&text, path));
    }
    Ok(options)
}

/// The topics the recorder subscribed, and those it cannot record.
struct Topics<'a> {
    filter: &'a TopicFilter,
    tx: mpsc::UnboundedSender<Sample>,
    subscribed: BTreeSet<String>,
    skipped: BTreeSet<String>,
}

impl Topics<'_> {
    /// Subscribes the named topics of a known type at once, so that nothing
    /// their publishers send after start-up is missed.
    fn subscribe_named(&mut self, ros: &mut RosNode, bag: &mut BagWriter) -> Result<()> {
        for name in self.filter.named() {
            if let Some(kind) = Recordable::by_convention(name).filter(|k| self.filter.takes(name, &k.type_name())) {
                subscribe(ros, bag, name, kind, &self.tx)?;
                self.subscribed.insert(name.clone());
            }
        }
        Ok(())
    }

    /// Subscribes every topic discovered since that the filter takes.
    fn discover(&mut self, ros: &mut RosNode, bag: &mut BagWriter) {
        for t in ros.context().discovered_topics() {
            // DDS names ROS topics "rt/robot0/odom"; services (rq/, rr/) are not recorded.
            let name = match t.name.strip_prefix("rt/") {
                Some(rest) => format!("/{rest}"),
                None if t.name.starts_with('/') => t.name.clone(),
                None => continue,
            };
            if self.subscribed.contains(&name) {
                continue;
            }
            match Recordable::from_dds_name(&t.type_name) {
                Some(kind) if !self.filter.takes(&name, &kind.type_name()) => {}
                Some(kind) => match subscribe(ros, bag, &name, kind, &self.tx) {
                    Ok(()) => {
                        info!("recording {name} ({})", kind.type_name());
                        self.subscribed.insert(name);
                    }
                    Err(e) => {
                        if self.skipped.insert(name.clone()) {
                            warn!("cannot record {name}: {e:#}");
                        }
                    }
                },
                // --all skips foreign types quietly; a named topic says why once.
                None => {
                    if self.skipped.insert(name.clone()) && self.filter.names(&name) {
                        warn!("topic {name} has type {}, which convoy cannot record", t.type_name);
                    }
                }
            }
        }
    }
}

pub async fn run(args: RecordArgs) -> Result<()> {
    let filter = check(&args)?;
    let options = writer_options(&args)?;
    let output = args.output.clone().unwrap_or_else(default_output);
    let bag = BagWriter::create(&output, options)?;
    let mut ros = start_node(convoy_ros::names::RECORDER_NODE, NodeOptions::new().start_parameter_services(false))?;
    ros.warn_unless_announced("the nodes it records");

    let cache = if args.snapshot_mode {
        Some(SnapshotCache::new(args.max_cache_size, cache_duration_ns(&args))?)
    } else {
        None
    };
    let controls: Vec<Control> =
        Control::RECORDER.into_iter().filter(|c| args.snapshot_mode || *c != Control::Snapshot).collect();
    let servers = ControlServers::create(&mut ros, convoy_ros::names::RECORDER_NODE, &controls)?;
    let requests = servers.requests();
    futures::pin_mut!(requests);
    let (tx, mut rx) = mpsc::unbounded_channel::<Sample>();
    let mut rec = Recording {
        bag,
        writers: Writers::default(),
        waits: Waits::default(),
        paused: args.start_paused,
        cache,
        dropped_paused: 0,
        snapshots: 0,
    };
    let mut topics = Topics { filter: &filter, tx, subscribed: BTreeSet::new(), skipped: BTreeSet::new() };
    topics.subscribe_named(&mut ros, &mut rec.bag)?;
    info!(
        "{} to {} ({} topics so far){}",
        if args.snapshot_mode { "holding snapshots for" } else { "recording" },
        output.display(),
        topics.subscribed.len(),
        if args.start_paused { "; paused until ~/resume" } else { "" }
    );

    let shutdown = shutdown_signal();
    futures::pin_mut!(shutdown);
    let mut poll = tokio::time::interval(Duration::from_millis(200));
    let reason = loop {
        tokio::select! {
            why = &mut shutdown => break why?,
            Some(s) = rx.recv() => rec.take(s)?,
            Some((control, id)) = requests.next() => {
                if control == Control::Snapshot {
                    // What DDS received before the request goes in: the
                    // forwarding tasks run first, and their samples are taken.
                    tokio::task::yield_now().await;
                    rec.take_waiting(&mut rx)?;
                }
                let answer = rec.control(control, cache_duration_ns(&args))?;
                servers.answer(control, id, answer).await;
            }
            _ = poll.tick() => {
                rec.bag.tick(wall_ns())?;
                topics.discover(&mut ros, &mut rec.bag);
            },
        }
    };
    // What arrived before the signal is taken too (a snapshot buffer is not written).
    rec.take_waiting(&mut rx)?;
    let Recording { bag, waits, dropped_paused, snapshots, .. } = rec;
    let metadata = bag.finish()?;
    let modes = match (args.snapshot_mode, dropped_paused) {
        (true, _) => format!("; {snapshots} snapshots"),
        (false, 0) => String::new(),
        (false, n) => format!("; {n} samples dropped while paused"),
    };
    info!(
        "stopped ({reason}); wrote {} messages on {} topics to {}{modes}; {waits}",
        metadata.message_count,
        metadata.topics_with_message_count.len(),
        output.display()
    );
    ros.stop().await;
    Ok(())
}

fn subscribe(
    ros: &mut RosNode,
    bag: &mut BagWriter,
    name: &str,
    kind: Recordable,
    tx: &mpsc::UnboundedSender<Sample>,
) -> Result<()> {
    let topic = bag.add_topic(&kind.spec(name))?;
    let (pkg, ty) = kind.parts();
    let qos = match kind {
        Recordable::Clock => convoy_ros::qos::clock(),
        _ => convoy_ros::qos::recorder(),
    };
    match kind {
        Recordable::Odometry => forward(subscription_with::<Odometry>(&mut ros.node, name, pkg, ty, qos)?, topic, tx),
        Recordable::Twist => forward(subscription_with::<Twist>(&mut ros.node, name, pkg, ty, qos)?, topic, tx),
        Recordable::TwistStamped => {
            forward(subscription_with::<TwistStamped>(&mut ros.node, name, pkg, ty, qos)?, topic, tx)
        }
        Recordable::Clock => forward(subscription_with::<Clock>(&mut ros.node, name, pkg, ty, qos)?, topic, tx),
        Recordable::Tf => forward(subscription_with::<TfMessage>(&mut ros.node, name, pkg, ty, qos)?, topic, tx),
        Recordable::Diagnostics => {
            forward(subscription_with::<DiagnosticArray>(&mut ros.node, name, pkg, ty, qos)?, topic, tx)
        }
    }
    Ok(())
}

/// A task that turns each sample of `sub` into CDR and hands it to the writer.
fn forward<M>(sub: Subscription<M>, topic: TopicId, tx: &mpsc::UnboundedSender<Sample>)
where
    M: Serialize + DeserializeOwned + 'static,
{
    let tx = tx.clone();
    tokio::task::spawn_local(async move {
        let stream = sub.async_stream();
        futures::pin_mut!(stream);
        while let Some(item) = stream.next().await {
            let Ok((message, info)) = item else { continue };
            let now_ns = wall_ns();
            // When DDS received it: this task may run long after, on a busy host.
            let log_time_ns = info.received_timestamp().map_or(now_ns, |t| t.to_nanos().max(0) as u64);
            let publish_time_ns = info.source_timestamp().map_or(log_time_ns, |t| t.to_nanos().max(0) as u64);
            let (writer, waited_ns) = (convoy_ros::writer_participant(&info), now_ns.saturating_sub(log_time_ns));
            match convoy_ros::cdr::encode(&message) {
                Ok(data) => {
                    let sample = Sample { topic, log_time_ns, publish_time_ns, writer, waited_ns, data };
                    if tx.send(sample).is_err() {
                        break;
                    }
                }
                Err(e) => warn!("dropping a sample that does not serialize: {e}"),
            }
        }
    });
}

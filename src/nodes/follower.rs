//! `convoy follower --robot I`: one follower robot, in its own process. It
//! subscribes to its leader's odometry (R_{I−1}) and its own, feeds every
//! sample with its receive time to the core's [`FollowerLoop`] (the loop the
//! offline simulator runs), and publishes the command it returns on its
//! `cmd_vel`. Its law, spacing, gains, noise and filter are ROS parameters.
//! Every second it reports its state, its leader's age, each source's clock
//! offset estimate and the samples it rejected on `/diagnostics`.

use super::RosNode;
use super::{diagnostic_array, diagnostics_publisher, kv, DIAGNOSTICS_PERIOD};
use super::{publisher, shutdown_signal, start_node_placed, subscription, Endpoint, IdPlacement, NetWatch, Reannounce};
use anyhow::{Context as _, Result};
use convoy_config::LaunchConfig;
use convoy_core::noise::robot_seed;
use convoy_core::{
    Command, Event, FollowerLoop, FollowerParams, Gains, Inbound, Law, LawParams, LinkKind, LoopSettings, LoopState,
    NetworkParams, OdomSample, OffsetChange, Rejection, SimOptions, Source, SpacingPolicy,
};
use convoy_ros::args::RosArgs;
use convoy_ros::msg::{Clock, DiagnosticArray, DiagnosticStatus, Odometry, Twist, TwistStamped};
use convoy_ros::names;
use convoy_ros::params::FollowerSettings;
use futures::{FutureExt, StreamExt};
use ros2_client::NodeOptions;
use ros2_client::{Publisher, Subscription};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use tracing::{error, info, warn};

/// Arguments of `convoy follower`.
#[derive(Debug, clap::Args)]
pub struct FollowerArgs {
    /// Which robot this follower drives (1 to N−1); its leader is robot − 1.
    #[arg(long)]
    pub robot: usize,
    /// The launch file its settings come from; without it: velocity pursuit,
    /// d = 0.5 m, default gains, no noise, no filter.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Take "now" from /clock (the plant's `--sim-time`) instead of the wall clock.
    #[arg(long)]
    pub sim_time: bool,
    /// Also publish each command the law computed on /robotI/cmd_vel_stamped,
    /// stamped with the own odometry sample it answers, so `convoy bench` can
    /// measure the loop (and when each follower first answered its leader).
    #[arg(long, hide = true)]
    pub stamped_cmd: bool,
    #[command(flatten)]
    pub scheduling: super::sched::Scheduling,
}

/// Settings shared with the parameter callbacks, and a version the control
/// loop watches so a change takes effect on the next cycle.
struct Shared {
    settings: Mutex<FollowerSettings>,
    version: AtomicU64,
}

fn lock(shared: &Shared) -> std::sync::MutexGuard<'_, FollowerSettings> {
    // A panicking callback cannot leave the settings half-written (set() is
    // all-or-nothing), so a poisoned lock still holds valid settings.
    shared.settings.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// A source's clock minus this host's wall clock, less the minimum one-way
/// delay, seconds, from its offset estimate (received − stamp on the loop's
/// clock) and `wall_minus_now` (this host's wall clock minus the loop's).
fn wall_offset_secs(estimate_nanos: i64, wall_minus_now: i64) -> f64 {
    -(estimate_nanos + wall_minus_now) as f64 * 1e-9
}

/// Logs what the loop reports, as a ROS user expects: each change of state
/// once, rejections the first time and every hundredth. `wall_minus_now`
/// turns an offset from the loop's clock (monotonic) into one from this
/// host's wall clock, which is what a user can compare.
fn log_event(event: &Event, wall_minus_now: i64) {
    match event {
        Event::Rejected { source, why, count } => {
            if *count == 1 || count % 100 == 0 {
                let what = match why {
                    Rejection::NonFinite => "non-finite odometry",
                    Rejection::Backwards => "odometry whose stamp goes backwards",
                };
                warn!("{} odometry: ignored {what}; {count} so far", source.name());
            }
        }
        Event::Following { first } => info!("leader odometry {}; following", if *first { "received" } else { "back" }),
        Event::Stale { timeout_secs } => {
            warn!("leader odometry stale (none for {timeout_secs} s); commanding zero")
        }
        Event::ConvoyLeaderHeard { first } => {
            info!("convoy leader odometry {}; feeding its speed forward", if *first { "received" } else { "back" })
        }
        Event::ConvoyLeaderStale { timeout_secs } => {
            warn!("convoy leader odometry stale (none for {timeout_secs} s); following the predecessor alone")
        }
        Event::LawRefused(e) => error!("law refused: {e}; commanding zero while it refuses"),
        Event::LawResumed => info!("law computes again; following"),
        Event::Offset { source, change: OffsetChange::Settled { offset_secs } } => {
            let offset = wall_offset_secs((offset_secs * 1e9).round() as i64, wall_minus_now);
            info!(
                "{} odometry: its clock reads {offset:+.6} s from this host's wall clock, less the minimum one-way delay; predicting",
                source.name()
            )
        }
        Event::Offset { source, change } => warn!("{} odometry: {change}", source.name()),
    }
}

/// The launch file's network model applied at this follower's receive side,
/// as an emulation: each sample that DDS delivers is sent through the core's
/// [`Inbound`] (dropped, or held back for its extra delay), and the
/// follower's clock is shifted by its offset and drift.
struct Emulation {
    inbound: Inbound,
    /// The instant the emulated clock's drift counts from: the first sample's arrival.
    start_nanos: Option<i64>,
}

impl Emulation {
    /// This follower's emulated clock at `now_nanos` of its real one (wall
    /// or /clock); the first call sets the drift's origin.
    fn local_nanos(&mut self, now_nanos: i64) -> i64 {
        self.start_nanos.get_or_insert(now_nanos);
        self.local_nanos_at(now_nanos).unwrap_or(now_nanos)
    }

    /// The same once the origin is set (a sample was delivered); `None` before.
    fn local_nanos_at(&self, now_nanos: i64) -> Option<i64> {
        self.start_nanos.map(|start| start + self.inbound.clock.local_nanos(now_nanos - start))
    }

    /// How long until the next held sample is due, from `now_nanos`.
    fn next_due(&self, now_nanos: i64) -> Option<std::time::Duration> {
        self.inbound.next_arrival_nanos().map(|at| std::time::Duration::from_nanos((at - now_nanos).max(0) as u64))
    }
}

/// The follower's diagnostic status at `now` (its loop's clock);
/// `wall_minus_now` turns clock offsets into offsets from this host's wall clock.
fn status(
    i: usize,
    control: &FollowerLoop,
    now: i64,
    wall_minus_now: i64,
    lost: Option<(u64, u64)>,
) -> DiagnosticStatus {
    let s = control.settings();
    // The loop's state changes on its own odometry; when that stops too, the
    // leader's age still tells (the plant stops a robot whose commands stop).
    let silent = control.leader_age_nanos(now).is_some_and(|a| a as f64 * 1e-9 > s.stale_timeout_secs);
    let (level, message) = match control.state() {
        LoopState::Waiting => (DiagnosticStatus::WARN, "waiting for leader odometry; commanding zero"),
        LoopState::Following if silent => {
            (DiagnosticStatus::ERROR, "no odometry for longer than the timeout; not commanding")
        }
        LoopState::Following if control.params().law.topology.hears_leader() && !control.feeds_convoy_leader() => {
            (DiagnosticStatus::WARN, "following the predecessor alone: convoy leader odometry stale")
        }
        LoopState::Following => (DiagnosticStatus::OK, "following"),
        LoopState::Stale => (DiagnosticStatus::ERROR, "leader odometry stale; commanding zero"),
        LoopState::LawRefused => (DiagnosticStatus::ERROR, "law refused; commanding zero"),
    };
    let p = control.params();
    let r = control.rejections();
    let mut values = vec![
        kv("state", format!("{:?}", control.state()).to_lowercase()),
        kv("law", p.law.law.name()),
        kv("spacing_m", p.law.spacing_m),
        kv("spacing_policy", p.law.policy.name()),
        kv("headway_s", p.law.policy.headway_secs()),
        kv("topology", p.law.topology.name()),
        kv("leader_weight", p.law.topology.leader_weight()),
        kv(
            "leader_age_s",
            control.leader_age_nanos(now).map_or("none".to_string(), |a| format!("{:.3}", a as f64 * 1e-9)),
        ),
        kv("stale_timeout_s", s.stale_timeout_secs),
        kv("predict", s.predict),
        kv("min_delay_s", s.min_delay_secs),
    ];
    for source in [Source::Leader, Source::Own] {
        let c = control.clock(source);
        let name = source.name();
        // The source's clock, as seen from this host's wall clock, less the minimum delay.
        let offset =
            c.estimate_nanos().map_or("none".to_string(), |e| format!("{:+.6}", wall_offset_secs(e, wall_minus_now)));
        values.push(kv(&format!("{name}_clock_offset_s"), offset));
        values.push(kv(&format!("{name}_clock_estimate"), c.status().name()));
        values.push(kv(
            &format!("{name}_clock_drift_ppm"),
            c.drift_ppm().map_or("none".to_string(), |d| format!("{:+.0}", -d)),
        ));
    }
    values.extend([
        kv("leader_non_finite_rejected", r.leader_non_finite),
        kv("leader_backwards_rejected", r.leader_backwards),
        kv("own_non_finite_rejected", r.own_non_finite),
        kv("own_backwards_rejected", r.own_backwards),
    ]);
    if p.law.topology.hears_leader() {
        values.push(kv("convoy_leader_non_finite_rejected", r.convoy_leader_non_finite));
        values.push(kv("convoy_leader_backwards_rejected", r.convoy_leader_backwards));
    }
    if let Some((lost, thinned)) = lost {
        values.push(kv("emulated_lost", lost));
        values.push(kv("emulated_thinned", thinned));
    }
    DiagnosticStatus {
        level,
        name: control_loop_status_name(i),
        message: message.to_owned(),
        hardware_id: format!("robot{i}"),
        values,
    }
}

/// The name of follower `i`'s control-loop status on `/diagnostics`
/// (`node: part`, as diagnostic_updater names it). Its level is OK only
/// while it follows its leader: `convoy launch` waits for that from every
/// follower before it starts the leader.
pub fn control_loop_status_name(i: usize) -> String {
    format!("{}: control loop", names::follower_node(i))
}

/// "Now" on this follower's clock: its monotonic clock (which no NTP step
/// or wall-clock change moves), or on simulated time the last /clock
/// (`before_first_clock` until one came).
fn clock_nanos(sim_time: bool, sim_now: Option<i64>, before_first_clock: i64, epoch: std::time::Instant) -> i64 {
    if sim_time {
        sim_now.unwrap_or(before_first_clock)
    } else {
        epoch.elapsed().as_nanos() as i64
    }
}

/// How far ahead of the last /clock a sample's stamp may move this
/// follower's simulated clock (see [`sim_clock_after`]), nanoseconds: a few
/// steps of any plant's; a stamp further ahead is on another clock, and
/// moves nothing.
const SIM_STAMP_LEAD_MAX_NANOS: i64 = 100_000_000;

/// On simulated time, the follower's clock once its own odometry stamped
/// `stamp_nanos` came. The plant stamps each step's odometry with the
/// /clock it publishes at that step, so the clock reads at least the stamp,
/// even when the sample overtook that step's /clock on its way (two topics
/// race through DDS). Without this, the cycles whose odometry came first
/// ran one step in the past, and which message won decided how old a
/// leader sample looked: one of the two causes found for a simulated-time
/// convoy 1-3 mm off on a busy host (the other, the plant's burst of
/// missed steps, is [`super::ticker::Missed::Delay`]'s; docs/testing.md).
fn sim_clock_after(sim_now: Option<i64>, stamp_nanos: i64) -> Option<i64> {
    match sim_now {
        Some(now) if stamp_nanos > now && stamp_nanos - now <= SIM_STAMP_LEAD_MAX_NANOS => Some(stamp_nanos),
        other => other,
    }
}

/// At most how many leader samples one take goes through (the reader keeps 10).
const LEADER_TAKE_MAX: usize = 32;

/// Moves every leader sample waiting in the leader reader's queue into
/// `pending` (as `kind`: the predecessor's or the convoy leader's), each
/// with its reception time on the loop's clock: `now(stamp)`
/// (the loop's clock now, or on simulated time before the first /clock the
/// sample's stamp) less how long ago, on the wall clock, RustDDS received
/// it. That age is bounded by the time since the queue was last drained
/// (`drained`, on the monotonic clock, plus [`DRAIN_SLACK_NANOS`]): no
/// sample in the queue can have waited longer. So a step of the wall clock
/// between RustDDS's receipt and this take (an NTP step, or a clock that one
/// thread sees stepped before another, as libfaketime's does for up to a
/// second) moves a sample by one cycle at most, not by the step; it once
/// moved one by a second, which looked like a jump of the offset and a
/// stale leader at once. A sample that fails to deserialize is skipped, as
/// the stream skipped it.
///
/// On simulated time (`sim_time`) no age is taken off: the loop's clock is
/// the last /clock, which a wall-clock age does not measure, and the clock
/// is the one every node shares, so the loop predicts each sample by
/// `now − stamp` (a known offset of 0) whatever its receipt time says.
///
/// `leader` is the reader's stream, polled with a waker that does nothing:
/// a leader sample must not wake this thread (the own sample does), and a
/// poll of the stream takes from the reader's queue without `take()`'s
/// drain of the reader's notification socket, three `recvfrom` calls a
/// cycle that nothing here waits on.
fn take_leader(
    leader: &mut (impl futures::Stream<Item = ros2_client::ReadResult<(Odometry, ros2_client::MessageInfo)>> + Unpin),
    kind: LinkKind,
    now: impl Fn(i64) -> i64,
    sim_time: bool,
    drained: &mut Option<std::time::Instant>,
    pending: &mut Vec<(LinkKind, OdomSample, i64)>,
) {
    let wall_now = super::wall_nanos();
    let waited_max = drained.map_or(1_000_000_000, |t| (t.elapsed().as_nanos() as i64).min(1_000_000_000));
    *drained = Some(std::time::Instant::now());
    let mut cx = std::task::Context::from_waker(futures::task::noop_waker_ref());
    for _ in 0..LEADER_TAKE_MAX {
        match leader.poll_next_unpin(&mut cx) {
            std::task::Poll::Ready(Some(Ok((odom, info)))) => {
                let age = match info.received_timestamp() {
                    Some(r) if !sim_time => (wall_now - r.to_nanos()).clamp(0, waited_max + DRAIN_SLACK_NANOS),
                    _ => 0,
                };
                let sample = odom.to_sample();
                pending.push((kind, sample, now(sample.stamp_nanos) - age));
            }
            std::task::Poll::Ready(Some(Err(_))) => continue,
            std::task::Poll::Ready(None) | std::task::Poll::Pending => break,
        }
    }
}

/// Which of the node's odometry topics (in `Reannounce`'s order) a sample
/// of `kind` came on.
fn reannounce_index(kind: LinkKind) -> usize {
    match kind {
        LinkKind::Leader => 0,
        LinkKind::Own => 1,
        LinkKind::ConvoyLeader => 2,
    }
}

/// What a leader sample's age may exceed the time since the last drain by:
/// RustDDS stamps a sample's receipt a moment before the sample is in the
/// queue, so one received just before a drain may be taken at the next.
const DRAIN_SLACK_NANOS: i64 = 2_000_000;

/// The node's options: its parameters as they are now, checked by the
/// core's validation, and applied to the shared settings.
fn node_options(shared: &Arc<Shared>) -> NodeOptions {
    let mut options = NodeOptions::new();
    for (name, value) in lock(shared).to_ros() {
        options = options.declare_parameter(name, value);
    }
    let check = Arc::clone(shared);
    let apply = Arc::clone(shared);
    options
        .parameter_validator(Box::new(move |name, value| lock(&check).clone().set(name, value)))
        .parameter_set_action(Box::new(move |name, value| {
            let mut settings = lock(&apply);
            let before = settings.clone();
            settings.set(name, value)?;
            // ros2-client also calls this for every declared value at start-up;
            // only a real change is news.
            if *settings != before {
                apply.version.fetch_add(1, Ordering::SeqCst);
                info!("parameter {name} = {value:?}; takes effect on the next cycle");
            }
            Ok(())
        }))
}

/// One follower's part of the launch file (or, without one, velocity
/// pursuit at d = 0.5 m with default gains), with `--ros-args -p` applied:
/// its parameters, its settings as ROS parameters, and the noise seed.
fn launch_settings(
    robot: usize,
    cfg: Option<&LaunchConfig>,
    ros_args: &RosArgs,
) -> Result<(FollowerParams, FollowerSettings, u64)> {
    let (params, seed) = match cfg {
        Some(cfg) => {
            let p = cfg.followers.get(robot - 1).copied().with_context(|| {
                format!("--robot {robot}: {} has robots 1 to {} as followers", cfg.file.display(), cfg.followers.len())
            })?;
            (p, cfg.seed)
        }
        None => (FollowerParams::new(LawParams::new(Law::VelocityPursuit, 0.5, Gains::DEFAULT)?), 0),
    };
    let mut settings = FollowerSettings::from_params(&params);
    if let Some(cfg) = cfg {
        settings.stale_timeout_secs = cfg.stale_timeout_secs;
    }
    for (name, value) in &ros_args.params {
        settings.set(name, value).map_err(|reason| anyhow::anyhow!("--ros-args -p {name}: {reason}"))?;
    }
    let params = settings.to_params().map_err(|e| anyhow::anyhow!(e))?;
    Ok((params, settings, seed))
}

/// Says whom robot `i` follows, and how.
fn log_plan(i: usize, params: &FollowerParams) {
    if params.law.topology.hears_leader() {
        info!(
            "robot {i} feeds forward the convoy leader's speed from {}, C1 = {}",
            names::odom_topic(0),
            params.law.topology.leader_weight()
        );
    }
    match params.law.policy {
        SpacingPolicy::ConstantDistance => {
            info!("robot {i} follows robot {} with {}, d = {} m", i - 1, params.law.law.name(), params.law.spacing_m)
        }
        SpacingPolicy::TimeHeadway { headway_secs } => info!(
            "robot {i} follows robot {} with {}, d = {} m + {headway_secs} s × its speed",
            i - 1,
            params.law.law.name(),
            params.law.spacing_m
        ),
    }
}

/// The launch file's network model at follower `i`'s receive side, said in its log.
fn emulation(net: &NetworkParams, seed: u64, i: usize) -> Emulation {
    let (link, clock) = net.followers[i - 1];
    info!(
        "emulating the launch file's network at this receive side: latency {} s, jitter {} s ({:?}), loss {}, \
         bursts {}, odometry at {}, clock offset {} s, drift {} ppm",
        link.latency_secs,
        link.jitter_secs,
        link.jitter,
        link.loss,
        link.burst.map_or("off".to_string(), |b| format!("{b:?}")),
        link.odom_rate_hz.map_or("every sample".to_string(), |r| format!("{r} Hz")),
        clock.offset_secs,
        clock.drift_ppm
    );
    Emulation { inbound: Inbound::new(link, clock, seed, i), start_nanos: None }
}

/// A leader reader's samples, as the node's streams yield them.
type OdomRead = ros2_client::ReadResult<(Odometry, ros2_client::MessageInfo)>;

/// One build of the node: its DDS participant, readers and writers.
struct Built {
    ros: RosNode,
    leader: Subscription<Odometry>,
    own: Subscription<Odometry>,
    /// The convoy leader's odometry, beyond R₁ under leader_predecessor.
    convoy_leader: Option<Subscription<Odometry>>,
    /// /clock, on simulated time.
    clock: Option<Subscription<Clock>>,
    cmd: Publisher<Twist>,
    /// Each command the law computed, stamped (`--stamped-cmd`).
    stamped: Option<Publisher<TwistStamped>>,
    diagnostics: Publisher<DiagnosticArray>,
}

impl Built {
    /// The node and its command writer alone, for the last command: its
    /// readers and other writers go first.
    fn into_stopping(self) -> (RosNode, Publisher<Twist>) {
        let Built { ros, cmd, leader, own, convoy_leader, clock, stamped, diagnostics } = self;
        drop((leader, own, convoy_leader, clock, stamped, diagnostics));
        (ros, cmd)
    }
}

/// Why a build of the node ended.
enum Outcome {
    /// A signal: the node stops.
    Shutdown(&'static str),
    /// The node is built again, on `env` (the network changed under it
    /// when `network_changed`; otherwise a plant missed its announcement).
    Rebuild { env: convoy_ros::RosEnv, network_changed: bool },
}

/// A follower's state across the builds of its node: its loop, the
/// emulated network, its parameters, its clock, and the samples waiting
/// for the loop.
struct Follower {
    i: usize,
    /// On simulated time (/clock).
    sim: bool,
    stamped_cmd: bool,
    hears_convoy_leader: bool,
    /// The launch file's clocks are one (`followers.clocks: synchronized`).
    clocks_synchronized: bool,
    /// The launch file's loop options and plant rate, which a parameter change keeps.
    options: SimOptions,
    rate_hz: f64,
    shared: Arc<Shared>,
    seen_version: u64,
    control: FollowerLoop,
    emulation: Option<Emulation>,
    /// The last /clock, on simulated time.
    sim_now: Option<i64>,
    /// The loop runs on the monotonic clock from here (or on /clock).
    epoch: std::time::Instant,
    /// This host's wall clock minus the loop's, read once at the first build.
    wall_minus_now: Option<i64>,
    events: Vec<Event>,
    /// Samples taken from the readers, for the loop (or the emulated network).
    pending: Vec<(LinkKind, OdomSample, i64)>,
    /// The predecessor's, the own and (beyond R₁, under leader_predecessor)
    /// the convoy leader's odometry; the order is `reannounce_index`'s.
    topics: Vec<String>,
}

impl Follower {
    fn new(args: &FollowerArgs, ros_args: &RosArgs) -> Result<Self> {
        anyhow::ensure!(
            args.robot >= 1,
            "--robot: {} is out of range; allowed 1 or more (robot 0 is the leader)",
            args.robot
        );
        let i = args.robot;
        let cfg = args.config.as_deref().map(LaunchConfig::load).transpose()?;
        let (params, settings, seed) = launch_settings(i, cfg.as_ref(), ros_args)?;
        log_plan(i, &params);
        let options = cfg.as_ref().map_or_else(SimOptions::default, LaunchConfig::sim_options);
        let rate_hz = cfg.as_ref().map_or(100.0, |c| c.rate_hz);
        let control = FollowerLoop::new(params, loop_settings(&options, rate_hz, &settings), robot_seed(seed, i));
        if !control.settings().predict {
            info!("prediction to now is off (followers.predict: false)");
        }
        let hears_convoy_leader = params.law.topology.hears_leader();
        let mut topics = vec![names::odom_topic(i - 1), names::odom_topic(i)];
        if hears_convoy_leader && i > 1 {
            topics.push(names::odom_topic(0));
        }
        Ok(Self {
            i,
            sim: args.sim_time,
            stamped_cmd: args.stamped_cmd,
            hears_convoy_leader,
            clocks_synchronized: options.clocks_synchronized,
            emulation: options.network.as_ref().map(|net| emulation(net, seed, i)),
            options,
            rate_hz,
            shared: Arc::new(Shared { settings: Mutex::new(settings), version: AtomicU64::new(0) }),
            seen_version: 0,
            control,
            sim_now: None,
            epoch: std::time::Instant::now(),
            wall_minus_now: None,
            events: Vec::new(),
            pending: Vec::new(),
            topics,
        })
    }

    /// The loop's clock now; on simulated time before the first /clock, `before_first_clock`.
    fn now(&self, before_first_clock: i64) -> i64 {
        clock_nanos(self.sim, self.sim_now, before_first_clock, self.epoch)
    }

    fn wall_minus_now(&self) -> i64 {
        self.wall_minus_now.unwrap_or(0)
    }

    /// Starts the node, its readers and writers; at the first build, reads
    /// this host's wall clock against the loop's.
    fn build(&mut self, env: &convoy_ros::RosEnv) -> Result<Built> {
        let i = self.i;
        let mut ros =
            start_node_placed(env, &names::follower_node(i), node_options(&self.shared), IdPlacement::AfterAnnounced)?;
        if self.wall_minus_now.is_none() {
            let wall_minus_now =
                if self.sim { 0 } else { super::now_nanos(&ros.node) - self.epoch.elapsed().as_nanos() as i64 };
            self.wall_minus_now = Some(wall_minus_now);
            self.know_clocks(wall_minus_now);
        }
        let node = &mut ros.node;
        let odometry = odometry_reader;
        Ok(Built {
            leader: odometry(node, i - 1)?,
            own: odometry(node, i)?,
            convoy_leader: if self.hears_convoy_leader && i > 1 { Some(odometry(node, 0)?) } else { None },
            cmd: publisher::<Twist>(node, &names::cmd_vel_topic(i), "geometry_msgs", "Twist")?,
            stamped: if self.stamped_cmd {
                Some(super::publisher_with::<TwistStamped>(
                    node,
                    &names::cmd_vel_stamped_topic(i),
                    "geometry_msgs",
                    "TwistStamped",
                    convoy_ros::qos::echo(),
                )?)
            } else {
                None
            },
            clock: if self.sim { Some(super::clock_subscription(node)?) } else { None },
            diagnostics: diagnostics_publisher(node)?,
            ros,
        })
    }

    /// Where the plants' clocks are known to be the loop's (synchronized
    /// clocks, or /clock), tells the loop their offset.
    fn know_clocks(&mut self, wall_minus_now: i64) {
        if !(self.clocks_synchronized || self.sim) || self.control.settings().known_offset_nanos.is_some() {
            return;
        }
        // The plants stamp on wall clocks that agree with this one, or on
        // the /clock this loop runs on (then `wall_minus_now` is 0).
        let s = LoopSettings { known_offset_nanos: Some(-wall_minus_now), ..*self.control.settings() };
        self.control.set_params(*self.control.params(), s);
        if self.sim {
            info!("simulated time (/clock): one clock for every node; prediction covers each sample's whole delay");
        } else {
            info!("clocks synchronized (followers.clocks): prediction covers each sample's whole delay");
        }
    }

    /// Runs one build of the node until a signal, or until it must be built again.
    async fn serve(
        &mut self,
        built: &Built,
        env: &convoy_ros::RosEnv,
        reannounce: &mut Reannounce,
        diagnostics_ticker: &mut tokio::time::Interval,
        shutdown: &mut (impl std::future::Future<Output = Result<&'static str>> + Unpin),
    ) -> Result<Outcome> {
        let topics = self.topics.clone();
        let sources: Vec<(&str, Endpoint)> = topics.iter().map(|t| (t.as_str(), Endpoint::Writer)).collect();
        let mut watch = NetWatch::new(env);
        let mut reannounce_ticker = tokio::time::interval(Reannounce::CHECK_PERIOD);
        // Only the own odometry wakes this thread. The command answers own
        // odometry, so a leader sample is used at the next own sample in any
        // case; it waits in its reader's queue (keep-last 10) until then and
        // is taken, with its reception time, just before it (see take_leader).
        let own_odometry = built.own.async_stream();
        let leader_odometry = built.leader.async_stream();
        // Taken as the leader's is, just before each own sample.
        let convoy_leader_odometry = futures::stream::iter(built.convoy_leader.iter()).flat_map(|s| s.async_stream());
        let clock_stream = futures::stream::iter(built.clock.iter()).flat_map(|s| s.async_stream());
        futures::pin_mut!(own_odometry, leader_odometry, convoy_leader_odometry, clock_stream);
        // When the leaders' queues were last drained (see take_leader).
        let mut drained = [None; 2];
        let rebuild = |network_changed| Ok(Outcome::Rebuild { env: env.clone(), network_changed });
        loop {
            let due = self.next_due();
            tokio::select! {
                why = &mut *shutdown => return Ok(Outcome::Shutdown(why?)),
                _ = diagnostics_ticker.tick() => {
                    // So that the leader's age and rejections are current even while no own odometry comes.
                    self.take_leaders(&mut leader_odometry, &mut convoy_leader_odometry, &mut drained);
                    self.feed_pending(built, &mut watch, reannounce);
                    self.publish_diagnostics(built);
                    if let Some(next) = watch.check(env) {
                        return Ok(Outcome::Rebuild { env: next, network_changed: true });
                    }
                    if super::dds_participant_dead() {
                        return rebuild(false);
                    }
                }
                _ = reannounce_ticker.tick() => if reannounce.due(&built.ros, &sources) {
                    return rebuild(false);
                },
                Some(Ok((clock, _))) = clock_stream.next() => self.sim_now = Some(clock.clock.to_nanos()),
                Some(msg) = own_odometry.next() => if let Ok((odom, _)) = msg {
                    let sample = odom.to_sample();
                    if self.sim {
                        self.sim_now = sim_clock_after(self.sim_now, sample.stamp_nanos);
                    }
                    self.take_leaders(&mut leader_odometry, &mut convoy_leader_odometry, &mut drained);
                    let at = self.now(sample.stamp_nanos);
                    self.pending.push((LinkKind::Own, sample, at));
                    self.feed_pending(built, &mut watch, reannounce);
                },
                () = async { match due { Some(d) => tokio::time::sleep(d).await, None => std::future::pending().await } } => {
                    self.deliver_arrived(built);
                },
            }
        }
    }

    /// How long until the emulated network's next held sample is due (at
    /// once, on simulated time before the first /clock).
    fn next_due(&self) -> Option<std::time::Duration> {
        let em = self.emulation.as_ref()?;
        let next = em.inbound.next_arrival_nanos()?;
        em.next_due(self.now(next))
    }

    /// Moves the predecessor's and the convoy leader's queued samples into `pending`.
    fn take_leaders(
        &mut self,
        leader: &mut (impl futures::Stream<Item = OdomRead> + Unpin),
        convoy_leader: &mut (impl futures::Stream<Item = OdomRead> + Unpin),
        drained: &mut [Option<std::time::Instant>; 2],
    ) {
        let (sim, sim_now, epoch) = (self.sim, self.sim_now, self.epoch);
        let now = |stamp| clock_nanos(sim, sim_now, stamp, epoch);
        take_leader(leader, LinkKind::Leader, now, sim, &mut drained[0], &mut self.pending);
        take_leader(convoy_leader, LinkKind::ConvoyLeader, now, sim, &mut drained[1], &mut self.pending);
    }

    /// Hands every pending sample, in order, to the loop (or to the emulated network).
    fn feed_pending(&mut self, built: &Built, watch: &mut NetWatch, reannounce: &mut Reannounce) {
        // Taken and put back, so that its room is kept from cycle to cycle.
        let mut pending = std::mem::take(&mut self.pending);
        for (kind, sample, at) in pending.drain(..) {
            watch.heard();
            reannounce.heard(reannounce_index(kind));
            match &mut self.emulation {
                None => self.deliver(built, kind, sample, at),
                Some(em) => {
                    em.inbound.send(kind, sample, at);
                }
            }
        }
        self.pending = pending;
    }

    /// Delivers every sample the emulated network holds that is due now.
    fn deliver_arrived(&mut self, built: &Built) {
        let now = self.now(i64::MAX);
        while let Some((kind, sample, _)) = self.emulation.as_mut().and_then(|em| em.inbound.pop_arrived(now)) {
            let at = self.now(sample.stamp_nanos);
            let local = self.emulation.as_mut().map_or(at, |em| em.local_nanos(at));
            self.deliver(built, kind, sample, local);
        }
    }

    /// Feeds one delivered sample to the loop and publishes the command due.
    fn deliver(&mut self, built: &Built, kind: LinkKind, sample: OdomSample, now: i64) {
        match kind {
            LinkKind::Leader => {
                self.control.on_leader(sample, now, &mut self.events);
                // R₁'s leader is the convoy leader.
                if self.i == 1 && self.hears_convoy_leader {
                    self.control.on_convoy_leader(sample, now, &mut self.events);
                }
                self.log_events();
            }
            LinkKind::ConvoyLeader => {
                self.control.on_convoy_leader(sample, now, &mut self.events);
                self.log_events();
            }
            LinkKind::Own => {
                self.apply_changed_parameters();
                let cycle = self.control.on_own(sample, now, &mut self.events);
                self.log_events();
                if let Some(cycle) = cycle {
                    publish_command(built, &cycle, sample.stamp_nanos);
                }
            }
        }
    }

    fn log_events(&mut self) {
        let wall_minus_now = self.wall_minus_now();
        self.events.drain(..).for_each(|e| log_event(&e, wall_minus_now));
    }

    /// Gives the loop the parameters a user changed since the last cycle.
    fn apply_changed_parameters(&mut self) {
        let version = self.shared.version.load(Ordering::SeqCst);
        if version == self.seen_version {
            return;
        }
        self.seen_version = version;
        let s = lock(&self.shared).clone();
        // Valid by construction: every change passed the validator.
        if let Ok(p) = s.to_params() {
            let known_offset_nanos = self.control.settings().known_offset_nanos;
            let settings = LoopSettings { known_offset_nanos, ..loop_settings(&self.options, self.rate_hz, &s) };
            self.control.set_params(p, settings);
        }
    }

    /// Publishes the follower's status, on its (emulated) clock.
    fn publish_diagnostics(&self, built: &Built) {
        let now = self.now(0);
        let now = self.emulation.as_ref().and_then(|em| em.local_nanos_at(now)).unwrap_or(now);
        let lost = self.emulation.as_ref().map(|em| em.inbound.counts());
        let wall_minus_now = self.wall_minus_now();
        let stamp = if self.sim { now } else { now + wall_minus_now };
        let mut statuses = vec![status(self.i, &self.control, now, wall_minus_now, lost)];
        statuses.extend(built.ros.security_status());
        let _ = built.diagnostics.publish(diagnostic_array(stamp, statuses));
    }

    /// Says why the follower stops, and what it ignored.
    fn log_stop(&self, reason: &str) {
        let r = self.control.rejections();
        let lost = self.emulation.as_ref().map_or(String::new(), |em| {
            let (lost, thinned) = em.inbound.counts();
            format!("; emulated network lost {lost} and thinned {thinned} samples")
        });
        let convoy_leader = if self.hears_convoy_leader {
            format!(
                "; convoy leader {} non-finite, {} backwards",
                r.convoy_leader_non_finite, r.convoy_leader_backwards
            )
        } else {
            String::new()
        };
        info!(
            "stopping ({reason}); ignored odometry: leader {} non-finite, {} backwards; own {} non-finite, {} backwards{convoy_leader}{lost}",
            r.leader_non_finite, r.leader_backwards, r.own_non_finite, r.own_backwards
        );
    }
}

/// The loop's settings from the launch file's options and a follower's
/// settings (its staleness timeout is a parameter); the clocks' offset is
/// left unknown, for the node to read once it runs.
fn loop_settings(options: &SimOptions, rate_hz: f64, s: &FollowerSettings) -> LoopSettings {
    LoopSettings {
        stale_timeout_secs: s.stale_timeout_secs,
        known_offset_nanos: None,
        ..options.loop_settings(rate_hz)
    }
}

/// A reader of robot `robot`'s odometry.
fn odometry_reader(node: &mut ros2_client::Node, robot: usize) -> Result<Subscription<Odometry>> {
    subscription::<Odometry>(node, &names::odom_topic(robot), "nav_msgs", "Odometry")
}

/// Publishes a cycle's command, and (`--stamped-cmd`) its stamped echo.
fn publish_command(built: &Built, cycle: &convoy_core::Cycle, stamp_nanos: i64) {
    let twist = Twist::from_command(cycle.command);
    let _ = built.cmd.publish(twist);
    // Echoed only when the law ran: a zero command while waiting
    // or stale answers no leader sample.
    if let Some(p) = built.stamped.as_ref().filter(|_| cycle.output.is_some()) {
        let stamp = convoy_ros::msg::Time::from_nanos(stamp_nanos);
        let header = convoy_ros::msg::Header { stamp, frame_id: convoy_ros::names::ODOM_FRAME.into() };
        let _ = p.publish(TwistStamped { header, twist });
    }
}

pub async fn run(args: FollowerArgs, ros_args: RosArgs) -> Result<()> {
    let mut follower = Follower::new(&args, &ros_args)?;
    let shutdown = shutdown_signal().fuse();
    futures::pin_mut!(shutdown);
    let mut env = convoy_ros::RosEnv::from_env()?;
    // Once its arguments are known good, and before its DDS participant
    // starts the threads that inherit it.
    args.scheduling.apply();
    let mut diagnostics_ticker = tokio::time::interval(DIAGNOSTICS_PERIOD);
    let mut reannounce = Reannounce::new(follower.topics.len());
    let mut rebuilds = 0u32;
    let mut rebuilt_for_network = false;
    // The node and its DDS participant, built again (with the loop's state
    // kept) when the network changed under it (see NetWatch), or to announce
    // it again to a plant that missed it (see Reannounce).
    loop {
        let mut built = follower.build(&env)?;
        reannounce.built();
        if rebuilt_for_network {
            info!("rebuilt its DDS participant ({rebuilds} so far); its state kept, it listens again");
        }
        match follower.serve(&built, &env, &mut reannounce, &mut diagnostics_ticker, &mut shutdown).await? {
            Outcome::Shutdown(reason) => {
                let (mut ros, cmd) = built.into_stopping();
                let _ = cmd.publish(Twist::from_command(Command::STOP));
                follower.log_stop(reason);
                ros.stop().await;
                return Ok(());
            }
            Outcome::Rebuild { env: next, network_changed } => {
                // The old node's readers and writers go with it.
                built.ros.stop().await;
                env = next;
                rebuilds += u32::from(network_changed);
                rebuilt_for_network = network_changed;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: i64 = 1_000_000;

    #[test]
    fn own_odometry_that_overtook_its_clock_moves_the_simulated_clock_to_its_stamp() {
        // The step's odometry came before its /clock: the clock reads the stamp.
        assert_eq!(sim_clock_after(Some(1000 * MS), 1010 * MS), Some(1010 * MS));
        // A stamp behind the clock (a late sample) moves nothing.
        assert_eq!(sim_clock_after(Some(1000 * MS), 990 * MS), Some(1000 * MS));
        // Before the first /clock nothing is known; a stamp far ahead is another clock.
        assert_eq!(sim_clock_after(None, 1010 * MS), None);
        assert_eq!(sim_clock_after(Some(1000 * MS), 1000 * MS + SIM_STAMP_LEAD_MAX_NANOS + 1), Some(1000 * MS));
    }
}

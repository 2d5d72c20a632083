//! `convoy follower --robot I`: one follower robot, in its own process. It
//! subscribes to its leader's odometry (R_{I−1}) and its own, feeds every
//! sample with its receive time to the core's [`FollowerLoop`] (the loop the
//! offline simulator runs), and publishes the command it returns on its
//! `cmd_vel`. Its law, spacing, gains, noise and filter are ROS parameters.
//! Every second it reports its state, its leader's age, each source's clock
//! offset estimate and the samples it rejected on `/diagnostics`.

use super::{diagnostic_array, diagnostics_publisher, kv, DIAGNOSTICS_PERIOD};
use super::{publisher, shutdown_signal, start_node_placed, subscription, Endpoint, IdPlacement, NetWatch, Reannounce};
use anyhow::{Context as _, Result};
use convoy_config::LaunchConfig;
use convoy_core::noise::robot_seed;
use convoy_core::{
    Command, Event, FollowerLoop, FollowerParams, Gains, Inbound, Law, LawParams, LinkKind, LoopSettings, LoopState,
    OdomSample, OffsetChange, Rejection, Source, SpacingPolicy,
};
use convoy_ros::args::RosArgs;
use convoy_ros::msg::{DiagnosticStatus, Odometry, Twist, TwistStamped};
use convoy_ros::names;
use convoy_ros::params::FollowerSettings;
use futures::{FutureExt, StreamExt};
use ros2_client::NodeOptions;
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
    /// This follower's emulated clock at `now_nanos` of its real one (wall or /clock).
    fn local_nanos(&mut self, now_nanos: i64) -> i64 {
        let start = *self.start_nanos.get_or_insert(now_nanos);
        start + self.inbound.clock.local_nanos(now_nanos - start)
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

pub async fn run(args: FollowerArgs, ros_args: RosArgs) -> Result<()> {
    anyhow::ensure!(
        args.robot >= 1,
        "--robot: {} is out of range; allowed 1 or more (robot 0 is the leader)",
        args.robot
    );
    let cfg = args.config.as_deref().map(LaunchConfig::load).transpose()?;
    let (params, seed) = match &cfg {
        Some(cfg) => {
            let p = cfg.followers.get(args.robot - 1).copied().with_context(|| {
                format!(
                    "--robot {}: {} has robots 1 to {} as followers",
                    args.robot,
                    cfg.file.display(),
                    cfg.followers.len()
                )
            })?;
            (p, cfg.seed)
        }
        None => (FollowerParams::new(LawParams::new(Law::VelocityPursuit, 0.5, Gains::DEFAULT)?), 0),
    };
    let mut settings = FollowerSettings::from_params(&params);
    if let Some(cfg) = &cfg {
        settings.stale_timeout_secs = cfg.stale_timeout_secs;
    }
    for (name, value) in &ros_args.params {
        settings.set(name, value).map_err(|reason| anyhow::anyhow!("--ros-args -p {name}: {reason}"))?;
    }
    let params = settings.to_params().map_err(|e| anyhow::anyhow!(e))?;
    let shared = Arc::new(Shared { settings: Mutex::new(settings.clone()), version: AtomicU64::new(0) });

    let i = args.robot;
    let hears_convoy_leader = params.law.topology.hears_leader();
    if hears_convoy_leader {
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
    let loop_settings = |s: &FollowerSettings| LoopSettings {
        stale_timeout_secs: s.stale_timeout_secs,
        predict: cfg.as_ref().is_none_or(|c| c.predict),
        min_delay_secs: cfg.as_ref().map_or(0.0, |c| c.min_delay_secs),
        // Set once the wall clock's offset from the loop's is read (below).
        known_offset_nanos: None,
        nominal_period_secs: 1.0 / cfg.as_ref().map_or(100.0, |c| c.rate_hz),
        own_from_commands: cfg.as_ref().is_some_and(|c| c.own_from_commands),
    };
    let mut control = FollowerLoop::new(params, loop_settings(&settings), robot_seed(seed, i));
    if !control.settings().predict {
        info!("prediction to now is off (followers.predict: false)");
    }
    let mut emulation = cfg.as_ref().and_then(|c| c.network.as_ref()).map(|net| {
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
    });
    let mut seen_version = 0;
    let mut sim_now: Option<i64> = None;
    let mut events = Vec::new();
    let mut pending = Vec::new();
    let shutdown = shutdown_signal().fuse();
    futures::pin_mut!(shutdown);
    // The loop runs on the monotonic clock from `epoch` (or on /clock).
    let epoch = std::time::Instant::now();
    let mut wall_minus_now = None;
    let mut env = convoy_ros::RosEnv::from_env()?;
    // Once its arguments are known good, and before its DDS participant
    // starts the threads that inherit it.
    args.scheduling.apply();
    let mut diagnostics_ticker = tokio::time::interval(DIAGNOSTICS_PERIOD);
    let mut rebuilds = 0u32;
    let mut rebuilt_for_network = false;
    let clocks_synchronized = cfg.as_ref().is_some_and(|c| c.clocks_synchronized);
    // The predecessor's, the own and (beyond R₁, under leader_predecessor)
    // the convoy leader's odometry; the order is `reannounce_index`'s.
    let mut topics = vec![names::odom_topic(i - 1), names::odom_topic(i)];
    let own_convoy_leader_sub = hears_convoy_leader && i > 1;
    if own_convoy_leader_sub {
        topics.push(names::odom_topic(0));
    }
    let sources: Vec<(&str, Endpoint)> = topics.iter().map(|t| (t.as_str(), Endpoint::Writer)).collect();
    let mut reannounce = Reannounce::new(sources.len());

    // The node and its DDS participant, built again (with the loop's state
    // kept) when the network changed under it (see NetWatch), or to announce
    // it again to a plant that missed it (see Reannounce).
    let (reason, cmd_pub, mut ros) = 'rebuild: loop {
        let mut ros =
            start_node_placed(&env, &names::follower_node(i), node_options(&shared), IdPlacement::AfterAnnounced)?;
        reannounce.built();
        if rebuilt_for_network {
            info!("rebuilt its DDS participant ({rebuilds} so far); its state kept, it listens again");
        }
        // This host's wall clock minus the loop's clock, read at one instant.
        let wall_minus_now = *wall_minus_now.get_or_insert_with(|| {
            if args.sim_time {
                0
            } else {
                super::now_nanos(&ros.node) - epoch.elapsed().as_nanos() as i64
            }
        });
        if (clocks_synchronized || args.sim_time) && control.settings().known_offset_nanos.is_none() {
            // The plants stamp on wall clocks that agree with this one, or on
            // the /clock this loop runs on (then `wall_minus_now` is 0).
            let s = LoopSettings { known_offset_nanos: Some(-wall_minus_now), ..*control.settings() };
            control.set_params(*control.params(), s);
            if args.sim_time {
                info!("simulated time (/clock): one clock for every node; prediction covers each sample's whole delay");
            } else {
                info!("clocks synchronized (followers.clocks): prediction covers each sample's whole delay");
            }
        }
        let leader_sub = subscription::<Odometry>(&mut ros.node, &names::odom_topic(i - 1), "nav_msgs", "Odometry")?;
        let own_sub = subscription::<Odometry>(&mut ros.node, &names::odom_topic(i), "nav_msgs", "Odometry")?;
        let convoy_leader_sub = if own_convoy_leader_sub {
            Some(subscription::<Odometry>(&mut ros.node, &names::odom_topic(0), "nav_msgs", "Odometry")?)
        } else {
            None
        };
        let cmd_pub = publisher::<Twist>(&mut ros.node, &names::cmd_vel_topic(i), "geometry_msgs", "Twist")?;
        let stamped_pub = if args.stamped_cmd {
            Some(super::publisher_with::<TwistStamped>(
                &mut ros.node,
                &names::cmd_vel_stamped_topic(i),
                "geometry_msgs",
                "TwistStamped",
                convoy_ros::qos::echo(),
            )?)
        } else {
            None
        };
        let clock_sub = if args.sim_time { Some(super::clock_subscription(&mut ros.node)?) } else { None };
        let diagnostics_pub = diagnostics_publisher(&mut ros.node)?;
        let mut watch = NetWatch::new(&env);
        let mut reannounce_ticker = tokio::time::interval(Reannounce::CHECK_PERIOD);
        // Only the own odometry wakes this thread. The command answers own
        // odometry, so a leader sample is used at the next own sample in any
        // case; it waits in its reader's queue (keep-last 10) until then and
        // is taken, with its reception time, just before it (see take_leader).
        let own_odometry = own_sub.async_stream();
        let leader_odometry = leader_sub.async_stream();
        // Taken as the leader's is, just before each own sample.
        let convoy_leader_odometry = futures::stream::iter(convoy_leader_sub.iter()).flat_map(|s| s.async_stream());
        let clock_stream = futures::stream::iter(clock_sub.iter()).flat_map(|s| s.async_stream());
        futures::pin_mut!(own_odometry, leader_odometry, convoy_leader_odometry, clock_stream);
        // When the leader's queue was last drained (see take_leader).
        let mut drained: Option<std::time::Instant> = None;
        let mut convoy_leader_drained: Option<std::time::Instant> = None;

        // Feeds one delivered sample to the loop and publishes the command due.
        let mut deliver = |control: &mut FollowerLoop, kind: LinkKind, sample: OdomSample, now: i64| {
            match kind {
                LinkKind::Leader => {
                    control.on_leader(sample, now, &mut events);
                    // R₁'s leader is the convoy leader.
                    if i == 1 && hears_convoy_leader {
                        control.on_convoy_leader(sample, now, &mut events);
                    }
                    events.drain(..).for_each(|e| log_event(&e, wall_minus_now));
                    return;
                }
                LinkKind::ConvoyLeader => {
                    control.on_convoy_leader(sample, now, &mut events);
                    events.drain(..).for_each(|e| log_event(&e, wall_minus_now));
                    return;
                }
                LinkKind::Own => {}
            }
            let version = shared.version.load(Ordering::SeqCst);
            if version != seen_version {
                seen_version = version;
                let s = lock(&shared).clone();
                // Valid by construction: every change passed the validator.
                if let Ok(p) = s.to_params() {
                    let known_offset_nanos = control.settings().known_offset_nanos;
                    control.set_params(p, LoopSettings { known_offset_nanos, ..loop_settings(&s) });
                }
            }
            let cycle = control.on_own(sample, now, &mut events);
            events.drain(..).for_each(|e| log_event(&e, wall_minus_now));
            if let Some(cycle) = cycle {
                let twist = Twist::from_command(cycle.command);
                let _ = cmd_pub.publish(twist);
                // Echoed only when the law ran: a zero command while waiting
                // or stale answers no leader sample.
                if let Some(p) = stamped_pub.as_ref().filter(|_| cycle.output.is_some()) {
                    let stamp = convoy_ros::msg::Time::from_nanos(sample.stamp_nanos);
                    let header = convoy_ros::msg::Header { stamp, frame_id: convoy_ros::names::ODOM_FRAME.into() };
                    let _ = p.publish(TwistStamped { header, twist });
                }
            }
        };

        let sim = args.sim_time;
        // Moves the predecessor's and the convoy leader's queued samples into `pending`.
        macro_rules! take_leaders {
            () => {
                let now = |stamp| clock_nanos(sim, sim_now, stamp, epoch);
                take_leader(&mut leader_odometry, LinkKind::Leader, now, sim, &mut drained, &mut pending);
                take_leader(
                    &mut convoy_leader_odometry,
                    LinkKind::ConvoyLeader,
                    now,
                    sim,
                    &mut convoy_leader_drained,
                    &mut pending,
                );
            };
        }
        // Hands every pending sample, in order, to the loop (or to the emulated network).
        macro_rules! feed_pending {
            () => {
                for (kind, sample, at) in pending.drain(..) {
                    watch.heard();
                    reannounce.heard(reannounce_index(kind));
                    match &mut emulation {
                        None => deliver(&mut control, kind, sample, at),
                        Some(em) => {
                            em.inbound.send(kind, sample, at);
                        }
                    }
                }
            };
        }
        let outcome = loop {
            // Held samples are due from their arrival (at once, on simulated time before the first /clock).
            let due = emulation.as_ref().and_then(|em| {
                let next = em.inbound.next_arrival_nanos()?;
                em.next_due(clock_nanos(sim, sim_now, next, epoch))
            });
            tokio::select! {
                why = &mut shutdown => break Err(why),
                _ = diagnostics_ticker.tick() => {
                    // So that the leader's age and rejections are current even while no own odometry comes.
                    take_leaders!();
                    feed_pending!();
                    let now = clock_nanos(sim, sim_now, 0, epoch);
                    let now = emulation
                        .as_ref()
                        .and_then(|em| em.start_nanos.map(|s| s + em.inbound.clock.local_nanos(now - s)))
                        .unwrap_or(now);
                    let lost = emulation.as_ref().map(|em| em.inbound.counts());
                    let stamp = if sim { now } else { now + wall_minus_now };
                    let mut statuses = vec![status(i, &control, now, wall_minus_now, lost)];
                    statuses.extend(ros.security_status());
                    let _ = diagnostics_pub.publish(diagnostic_array(stamp, statuses));
                    if let Some(next) = watch.check(&env) {
                        break Ok((next, true));
                    }
                    if super::dds_participant_dead() {
                        break Ok((env.clone(), false));
                    }
                }
                _ = reannounce_ticker.tick() => if reannounce.due(&ros, &sources) {
                    break Ok((env.clone(), false));
                },
                Some(Ok((clock, _))) = clock_stream.next() => sim_now = Some(clock.clock.to_nanos()),
                Some(msg) = own_odometry.next() => if let Ok((odom, _)) = msg {
                    let sample = odom.to_sample();
                    if sim {
                        sim_now = sim_clock_after(sim_now, sample.stamp_nanos);
                    }
                    take_leaders!();
                    pending.push((LinkKind::Own, sample, clock_nanos(sim, sim_now, sample.stamp_nanos, epoch)));
                    feed_pending!();
                },
                () = async { match due { Some(d) => tokio::time::sleep(d).await, None => std::future::pending().await } } => {
                    if let Some(em) = &mut emulation {
                        let now = clock_nanos(sim, sim_now, i64::MAX, epoch);
                        while let Some((kind, sample, _)) = em.inbound.pop_arrived(now) {
                            let local = em.local_nanos(clock_nanos(sim, sim_now, sample.stamp_nanos, epoch));
                            deliver(&mut control, kind, sample, local);
                        }
                    }
                },
            }
        };
        match outcome {
            Err(why) => break 'rebuild (why?, cmd_pub, ros),
            Ok((next, network_changed)) => {
                // The old node's readers and writers go with this scope.
                ros.stop().await;
                env = next;
                rebuilds += u32::from(network_changed);
                rebuilt_for_network = network_changed;
            }
        }
    };
    let _ = cmd_pub.publish(Twist::from_command(Command::STOP));
    let r = control.rejections();
    let lost = emulation.as_ref().map_or(String::new(), |em| {
        let (lost, thinned) = em.inbound.counts();
        format!("; emulated network lost {lost} and thinned {thinned} samples")
    });
    let convoy_leader = if hears_convoy_leader {
        format!("; convoy leader {} non-finite, {} backwards", r.convoy_leader_non_finite, r.convoy_leader_backwards)
    } else {
        String::new()
    };
    info!(
        "stopping ({reason}); ignored odometry: leader {} non-finite, {} backwards; own {} non-finite, {} backwards{convoy_leader}{lost}",
        r.leader_non_finite, r.leader_backwards, r.own_non_finite, r.own_backwards
    );
    ros.stop().await;
    Ok(())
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

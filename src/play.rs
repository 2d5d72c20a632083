//! `convoy play DIR`: republishes a bag's messages on their topics with the
//! recorded timing (scaled by `--rate`), once or in a loop, as `ros2 bag play`
//! does. Messages are published in log-time order; `--start-offset` and
//! `--playback-duration` cut the bag's time, `--remap` renames topics, and
//! `--clock` publishes `/clock` from the bag's time, so that nodes on
//! simulated time follow the replay. Its services are rosbag2's player's
//! ([`crate::bag_control`]): `~/pause`, `~/resume`, `~/toggle_paused`,
//! `~/is_paused` and `~/play_next`; `--start-paused` waits for them.

use crate::bag_control::{Answer, Control, ControlServers};
use crate::bag_topics::Recordable;
use crate::nodes::{publisher_with, shutdown_signal, start_node};
use anyhow::{Context as _, Result};
use convoy_bag::{Bag, Reliability};
use convoy_ros::msg::{Clock, DiagnosticArray, Odometry, TfMessage, Twist, TwistStamped};
use convoy_ros::{cdr, names};
use futures::StreamExt;
use ros2_client::qos::{History, WhenFull};
use ros2_client::{NodeOptions, Publisher};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;
use tokio::time::Instant;
use tracing::info;

/// Arguments of `convoy play`.
#[derive(Debug, clap::Args)]
pub struct PlayArgs {
    /// The bag directory.
    pub bag: PathBuf,
    /// Playback speed: 2 plays twice as fast.
    #[arg(long, short, default_value_t = 1.0)]
    pub rate: f64,
    /// Start again from the beginning when the bag ends.
    #[arg(long = "loop", short = 'l')]
    pub repeat: bool,
    /// Wait this long after creating the publishers (and after
    /// `--wait-for-subscribers`, if given) before the first message, seconds.
    #[arg(long, short, default_value_t = 0.0)]
    pub delay: f64,
    /// Play only these topics (as `ros2 bag play --topics`); every topic of the bag if none.
    #[arg(long, num_args = 1..)]
    pub topics: Vec<String>,
    /// Before the first message, wait until every topic played has a matching
    /// subscription (as `ros2 topic pub --wait-matching-subscriptions`), at
    /// most this long, seconds; then play anyway, naming the topics without one.
    /// A fixed `--delay` is a guess: on a busy host, secured discovery of one
    /// topic can take longer than it, and that topic's first seconds then go
    /// to nobody.
    #[arg(long, value_name = "SECS")]
    pub wait_for_subscribers: Option<f64>,
    /// Start this far into the bag (from its first message), seconds.
    #[arg(long, default_value_t = 0.0, value_name = "SECS")]
    pub start_offset: f64,
    /// Play only this much of the bag's time, from the start offset, seconds [default: to the end].
    #[arg(long, value_name = "SECS")]
    pub playback_duration: Option<f64>,
    /// Publish a topic under another name, FROM:=TO (repeatable), as ros2 bag play --remap.
    #[arg(long, short = 'm', value_name = "FROM:=TO")]
    pub remap: Vec<String>,
    /// Publish /clock (rosgraph_msgs/Clock) from the bag's time at this rate, Hz
    /// [40 when given without a rate, as ros2 bag play --clock].
    #[arg(long, num_args = 0..=1, default_missing_value = "40", value_name = "HZ")]
    pub clock: Option<f64>,
    /// Start paused: nothing is played until `~/resume` (`convoy bag resume
    /// convoy_play`) or `~/play_next` (`convoy bag play-next`).
    #[arg(long)]
    pub start_paused: bool,
}

/// Where playback is in the bag's time: it runs at `rate` from `start`, and
/// stands still while paused.
#[derive(Debug, Clone, Copy)]
struct Playhead {
    start: Instant,
    paused_at: Option<Instant>,
    rate: f64,
}

impl Playhead {
    fn new(now: Instant, rate: f64, paused: bool) -> Self {
        Playhead { start: now, paused_at: paused.then_some(now), rate }
    }

    /// The bag time reached at `now`, ns after the start offset.
    fn offset_ns(&self, now: Instant) -> f64 {
        let at = self.paused_at.unwrap_or(now);
        at.saturating_duration_since(self.start).as_secs_f64() * self.rate * 1e9
    }

    /// When a message `offset_ns` into the played stretch is due; never while paused.
    fn due(&self, offset_ns: u64) -> Option<Instant> {
        match self.paused_at {
            Some(_) => None,
            None => Some(self.start + Duration::from_secs_f64(offset_ns as f64 * 1e-9 / self.rate)),
        }
    }

    fn paused(&self) -> bool {
        self.paused_at.is_some()
    }

    fn pause(&mut self, now: Instant) {
        self.paused_at.get_or_insert(now);
    }

    /// Goes on from where it was paused.
    fn resume(&mut self, now: Instant) {
        if let Some(at) = self.paused_at.take() {
            self.start += now.saturating_duration_since(at);
        }
    }

    /// While paused, moves to `offset_ns` (the message play-next published).
    fn move_to(&mut self, offset_ns: u64) {
        if let Some(at) = self.paused_at {
            let back = Duration::from_secs_f64(offset_ns as f64 * 1e-9 / self.rate);
            self.start = at.checked_sub(back).unwrap_or(self.start);
        }
    }
}

/// The topic each bag topic is published on: `FROM:=TO` rules over the
/// topics played; an error naming the rule that is wrong.
fn remapping(rules: &[String], played: &[&str]) -> Result<BTreeMap<String, String>> {
    let mut to: BTreeMap<String, String> = played.iter().map(|t| (t.to_string(), t.to_string())).collect();
    for rule in rules {
        let Some((from, target)) = rule.split_once(":=") else {
            anyhow::bail!("--remap {rule:?}: give FROM:=TO (/robot1/odom:=/replay/odom)");
        };
        anyhow::ensure!(
            to.contains_key(from),
            "--remap {rule:?}: {from} is not a topic played (played: {})",
            played.join(", ")
        );
        let valid = target.starts_with('/')
            && target.len() > 1
            && !target.ends_with('/')
            && !target.contains("//")
            && target.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/');
        anyhow::ensure!(valid, "--remap {rule:?}: {target:?} is not an absolute ROS topic name");
        to.insert(from.to_string(), target.to_string());
    }
    let mut seen = std::collections::BTreeSet::new();
    if let Some(dup) = to.values().find(|t| !seen.insert(t.as_str())) {
        anyhow::bail!("--remap: two topics would be published on {dup}");
    }
    Ok(to)
}

/// Checks the time options: a start offset ≥ 0, a duration > 0, a clock rate in (0, 1000] Hz.
fn check_times(args: &PlayArgs) -> Result<()> {
    crate::topic_filter::check_cut(args.start_offset, "--playback-duration", args.playback_duration)?;
    if let Some(hz) = args.clock {
        anyhow::ensure!(
            hz.is_finite() && hz > 0.0 && hz <= 1000.0,
            "--clock = {hz} is out of range: allowed (0, 1000] Hz"
        );
    }
    Ok(())
}

enum Pub {
    Odometry(Publisher<Odometry>),
    Twist(Publisher<Twist>),
    TwistStamped(Publisher<TwistStamped>),
    Clock(Publisher<Clock>),
    Tf(Publisher<TfMessage>),
    Diagnostics(Publisher<DiagnosticArray>),
}

impl Pub {
    fn subscription_count(&self, node: &ros2_client::Node) -> usize {
        match self {
            Pub::Odometry(p) => p.get_subscription_count(node),
            Pub::Twist(p) => p.get_subscription_count(node),
            Pub::TwistStamped(p) => p.get_subscription_count(node),
            Pub::Clock(p) => p.get_subscription_count(node),
            Pub::Tf(p) => p.get_subscription_count(node),
            Pub::Diagnostics(p) => p.get_subscription_count(node),
        }
    }

    fn publish(&self, data: &[u8]) -> Result<()> {
        let sent = match self {
            Pub::Odometry(p) => p.publish(cdr::decode(data)?).is_ok(),
            Pub::Twist(p) => p.publish(cdr::decode(data)?).is_ok(),
            Pub::TwistStamped(p) => p.publish(cdr::decode(data)?).is_ok(),
            Pub::Clock(p) => p.publish(cdr::decode(data)?).is_ok(),
            Pub::Tf(p) => p.publish(cdr::decode(data)?).is_ok(),
            Pub::Diagnostics(p) => p.publish(cdr::decode(data)?).is_ok(),
        };
        if !sent {
            tracing::warn!("a sample could not be sent");
        }
        Ok(())
    }
}

/// Checks the rate, the delay and the wait before anything is opened.
fn check_args(args: &PlayArgs) -> Result<()> {
    anyhow::ensure!(
        args.rate.is_finite() && args.rate > 0.0 && args.rate <= 1000.0,
        "--rate = {} is out of range: allowed (0, 1000]",
        args.rate
    );
    anyhow::ensure!(
        args.delay.is_finite() && args.delay >= 0.0,
        "--delay = {} is out of range: allowed ≥ 0 s",
        args.delay
    );
    if let Some(w) = args.wait_for_subscribers {
        anyhow::ensure!(
            w.is_finite() && (0.0..=3600.0).contains(&w),
            "--wait-for-subscribers = {w} is out of range: allowed 0 to 3600 s"
        );
    }
    check_times(args)
}

/// What a run plays: the bag's messages in the topics and stretch asked
/// for, the bag time they count from, and the topic each is published on.
struct Selection {
    messages: Vec<convoy_bag::BagMessage>,
    /// The start of the stretch played, bag time (ns).
    from_ns: u64,
    /// Each topic played, and the topic it is published on.
    names: BTreeMap<String, String>,
}

fn select(args: &PlayArgs, bag: &Bag) -> Result<Selection> {
    let in_bag: Vec<&str> =
        bag.metadata().topics_with_message_count.iter().map(|t| t.topic_metadata.name.as_str()).collect();
    if let Some(t) = args.topics.iter().find(|t| !in_bag.contains(&t.as_str())) {
        anyhow::bail!("--topics {t}: {} has no such topic (it has {})", bag.dir().display(), in_bag.join(", "));
    }
    let mut messages = bag.read_messages(|_, _| {})?;
    // The bag's time starts at its first message, whatever is played.
    let bag_start_ns = messages.iter().map(|m| m.log_time_ns).min().unwrap_or(0);
    let from_ns = bag_start_ns.saturating_add((args.start_offset * 1e9) as u64);
    let until_ns = args.playback_duration.map_or(u64::MAX, |d| from_ns.saturating_add((d * 1e9) as u64));
    messages.retain(|m| wanted(args, &m.topic.name) && (from_ns..until_ns).contains(&m.log_time_ns));
    let played: Vec<&str> = in_bag.iter().copied().filter(|t| wanted(args, t)).collect();
    let names = remapping(&args.remap, &played)?;
    if args.clock.is_some() {
        if let Some((from, _)) = names.iter().find(|(_, to)| to.as_str() == names::CLOCK_TOPIC) {
            anyhow::bail!(
                "--clock: the bag's {from} would be published on /clock beside the player's own; \
                 leave it out with --topics, or remap it"
            );
        }
    }
    Ok(Selection { messages, from_ns, names })
}

/// Whether `--topics` plays the bag topic `name` (every topic without it).
fn wanted(args: &PlayArgs, name: &str) -> bool {
    args.topics.is_empty() || args.topics.iter().any(|t| t == name)
}

/// A writer on `name` for the bag topic `m`, with the QoS it was offered
/// with (volatile: a late joiner gets no old samples).
fn publisher_for(node: &mut ros2_client::Node, bag: &Bag, m: &convoy_bag::TopicMetadata, name: &str) -> Result<Pub> {
    let kind = Recordable::from_type_name(&m.type_name).with_context(|| {
        format!("{}: topic {} has type {}, which convoy cannot play", bag.dir().display(), m.name, m.type_name)
    })?;
    let offered = m.offered_qos_profiles.first().copied().unwrap_or_else(|| kind.offered_qos());
    let base = ros2_client::QosProfile::publisher_default()
        .durability(ros2_client::qos::Durability::Volatile)
        .history(History::KeepLast { depth: offered.depth.max(1) as usize });
    let qos = match offered.reliability {
        Reliability::BestEffort => base.reliability_best_effort(),
        _ => base.reliability_reliable(WhenFull::Wait(Duration::from_millis(100))),
    };
    let (pkg, ty) = kind.parts();
    Ok(match kind {
        Recordable::Odometry => Pub::Odometry(publisher_with(node, name, pkg, ty, qos)?),
        Recordable::Twist => Pub::Twist(publisher_with(node, name, pkg, ty, qos)?),
        Recordable::TwistStamped => Pub::TwistStamped(publisher_with(node, name, pkg, ty, qos)?),
        Recordable::Clock => Pub::Clock(publisher_with(node, name, pkg, ty, qos)?),
        Recordable::Tf => Pub::Tf(publisher_with(node, name, pkg, ty, qos)?),
        Recordable::Diagnostics => Pub::Diagnostics(publisher_with(node, name, pkg, ty, qos)?),
    })
}

/// Waits up to `secs` until every topic played has a subscriber; says which have none.
async fn wait_for_subscribers(secs: f64, pubs: &BTreeMap<String, Pub>, node: &ros2_client::Node) {
    let until = tokio::time::Instant::now() + Duration::from_secs_f64(secs);
    let unheard =
        || -> Vec<&String> { pubs.iter().filter(|(_, p)| p.subscription_count(node) == 0).map(|(t, _)| t).collect() };
    while !unheard().is_empty() && tokio::time::Instant::now() < until {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let unheard = unheard();
    if unheard.is_empty() {
        info!("every topic has a subscriber");
    } else {
        tracing::warn!(
            "no subscriber after {secs} s on {}; playing anyway",
            unheard.iter().map(|t| t.as_str()).collect::<Vec<_>>().join(", ")
        );
    }
}

/// Playback under way: the messages, where it is in them, and /clock.
struct Playback<'a> {
    selection: &'a Selection,
    pubs: &'a BTreeMap<String, Pub>,
    /// /clock's writer and period, with `--clock`.
    clock: Option<(Publisher<Clock>, Duration)>,
    repeat: bool,
    head: Playhead,
    /// The next message to publish.
    k: usize,
}

impl Playback<'_> {
    fn publish(&self, k: usize) -> Result<()> {
        let m = &self.selection.messages[k];
        match self.pubs.get(&m.topic.name) {
            Some(p) => p.publish(&m.data),
            None => Ok(()),
        }
    }

    /// How far into the stretch played message `k` is, ns.
    fn offset_ns(&self, k: usize) -> u64 {
        self.selection.messages.get(k).map_or(0, |m| m.log_time_ns - self.selection.from_ns)
    }

    /// What a request to the player's services does.
    fn answer(&mut self, control: Control) -> Result<Answer> {
        let now = Instant::now();
        let head = &mut self.head;
        Ok(match control {
            Control::Pause => {
                head.pause(now);
                Answer::Done
            }
            Control::Resume => {
                head.resume(now);
                Answer::Done
            }
            Control::TogglePaused if head.paused() => {
                head.resume(now);
                Answer::Done
            }
            Control::TogglePaused => {
                head.pause(now);
                Answer::Done
            }
            Control::IsPaused => Answer::Paused(head.paused()),
            Control::PlayNext if head.paused() && self.k < self.selection.messages.len() => {
                self.publish(self.k)?;
                self.head.move_to(self.offset_ns(self.k));
                self.k += 1;
                Answer::Success(true)
            }
            _ => Answer::Success(false),
        })
    }

    /// Plays to the end (forever with `--loop`), answering the services
    /// as it goes. The bag's time from the start offset (its first
    /// message's, or later) is played from now at the rate, as ros2 bag
    /// play does; pausing stops it, and /clock then stands at the paused time.
    async fn play(&mut self, controls: &ControlServers) -> Result<()> {
        let requests = controls.requests();
        futures::pin_mut!(requests);
        let mut next_tick = Instant::now();
        let count = self.selection.messages.len();
        loop {
            if self.k == count {
                // A bag (or a cut of it) with nothing to play ends, looping or not.
                if !self.repeat || count == 0 {
                    return Ok(());
                }
                self.k = 0;
                self.head = Playhead { start: Instant::now(), ..self.head };
            }
            let due = self.head.due(self.offset_ns(self.k));
            let tick_first = due.is_none_or(|d| next_tick <= d);
            tokio::select! {
                biased;
                Some((control, id)) = requests.next() => {
                    let answer = self.answer(control)?;
                    controls.answer(control, id, answer).await;
                }
                _ = tokio::time::sleep_until(next_tick), if tick_first && self.clock.is_some() => {
                    if let Some((clock, period)) = &self.clock {
                        let bag_ns = self.selection.from_ns as f64 + self.head.offset_ns(next_tick);
                        let _ = clock.publish(Clock { clock: convoy_ros::msg::Time::from_nanos(bag_ns as i64) });
                        next_tick += *period;
                    }
                }
                _ = tokio::time::sleep_until(due.unwrap_or(next_tick)), if due.is_some() => {
                    self.publish(self.k)?;
                    self.k += 1;
                }
            }
        }
    }
}

pub async fn run(args: PlayArgs) -> Result<()> {
    check_args(&args)?;
    let bag = Bag::open(&args.bag)?;
    let selection = select(&args, &bag)?;
    let mut ros = start_node(names::PLAYER_NODE, NodeOptions::new().start_parameter_services(false))?;
    let mut pubs: BTreeMap<String, Pub> = BTreeMap::new();
    for t in bag.metadata().topics_with_message_count.iter().filter(|t| wanted(&args, &t.topic_metadata.name)) {
        let m = &t.topic_metadata;
        let name = selection.names.get(&m.name).unwrap_or(&m.name);
        pubs.insert(m.name.clone(), publisher_for(&mut ros.node, &bag, m, name)?);
    }
    // /clock at the asked rate of wall time, carrying the bag's time.
    let clock = match args.clock {
        Some(hz) => Some((crate::nodes::clock_publisher(&mut ros.node)?, Duration::from_secs_f64(1.0 / hz))),
        None => None,
    };
    info!(
        "playing {} messages on {} topics from {} at rate {}{}",
        selection.messages.len(),
        pubs.len(),
        bag.dir().display(),
        args.rate,
        if args.repeat { ", looping" } else { "" }
    );
    let controls = ControlServers::create(&mut ros, names::PLAYER_NODE, &Control::PLAYER)?;
    let shutdown = shutdown_signal();
    futures::pin_mut!(shutdown);
    let play = async {
        if let Some(secs) = args.wait_for_subscribers {
            wait_for_subscribers(secs, &pubs, &ros.node).await;
        }
        tokio::time::sleep(Duration::from_secs_f64(args.delay)).await;
        if args.start_paused {
            info!("paused until ~/resume or ~/play_next");
        }
        let head = Playhead::new(Instant::now(), args.rate, args.start_paused);
        let mut playback = Playback { selection: &selection, pubs: &pubs, clock, repeat: args.repeat, head, k: 0 };
        playback.play(&controls).await?;
        // Let reliable writers deliver the last samples before the node goes.
        tokio::time::sleep(Duration::from_millis(500)).await;
        Ok::<_, anyhow::Error>(())
    };
    let outcome = tokio::select! {
        why = &mut shutdown => { info!("stopped ({})", why?); Ok(()) }
        done = play => done,
    };
    drop(pubs);
    ros.stop().await;
    outcome
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_playhead_stands_still_while_paused_and_play_next_moves_it() {
        let t0 = Instant::now();
        let s = Duration::from_secs;
        let mut head = Playhead::new(t0, 2.0, false);
        assert_eq!(head.due(4_000_000_000), Some(t0 + s(2)), "at rate 2, 4 s of bag in 2 s");
        head.pause(t0 + s(1));
        assert_eq!(head.due(4_000_000_000), None);
        assert_eq!(head.offset_ns(t0 + s(9)), 2e9, "paused at 2 s of bag");
        head.resume(t0 + s(11));
        assert_eq!(head.offset_ns(t0 + s(12)), 4e9, "10 s paused do not count");
        assert_eq!(head.due(4_000_000_000), Some(t0 + s(12)));
        // Paused, play-next publishes the message at 7 s and the head stands there.
        head.pause(t0 + s(12));
        head.move_to(7_000_000_000);
        assert_eq!(head.offset_ns(t0 + s(20)), 7e9);
        head.resume(t0 + s(20));
        assert_eq!(head.due(8_000_000_000), Some(t0 + s(20) + Duration::from_millis(500)));
        let started_paused = Playhead::new(t0, 1.0, true);
        assert!(started_paused.paused() && started_paused.due(0).is_none());
    }

    #[test]
    fn remapping_renames_played_topics_and_refuses_what_would_collide() {
        let played = ["/robot1/odom", "/robot1/cmd_vel"];
        let rules = |r: &[&str]| remapping(&r.iter().map(|s| s.to_string()).collect::<Vec<_>>(), &played);
        let m = rules(&["/robot1/odom:=/replay/odom"]).expect("valid");
        assert_eq!(m["/robot1/odom"], "/replay/odom");
        assert_eq!(m["/robot1/cmd_vel"], "/robot1/cmd_vel");
        for (bad, says) in [
            ("/robot1/odom=/x", "give FROM:=TO"),
            ("/robot9/odom:=/x", "/robot9/odom is not a topic played"),
            ("/robot1/odom:=relative", "not an absolute ROS topic name"),
            ("/robot1/odom:=/robot1/cmd_vel", "two topics would be published on /robot1/cmd_vel"),
        ] {
            let e = rules(&[bad]).expect_err(bad).to_string();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }
}

//! `convoy play DIR`: republishes a bag's messages on their topics with the
//! recorded timing (scaled by `--rate`), once or in a loop, as `ros2 bag play`
//! does. Messages are published in log-time order.

use crate::bag_topics::Recordable;
use crate::nodes::{publisher_with, shutdown_signal, start_node};
use anyhow::{Context as _, Result};
use convoy_bag::{Bag, Reliability};
use convoy_ros::cdr;
use convoy_ros::msg::{Clock, DiagnosticArray, Odometry, TfMessage, Twist, TwistStamped};
use ros2_client::qos::{History, WhenFull};
use ros2_client::{NodeOptions, Publisher};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;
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

pub async fn run(args: PlayArgs) -> Result<()> {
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
    let bag = Bag::open(&args.bag)?;
    let in_bag: Vec<&str> =
        bag.metadata().topics_with_message_count.iter().map(|t| t.topic_metadata.name.as_str()).collect();
    if let Some(t) = args.topics.iter().find(|t| !in_bag.contains(&t.as_str())) {
        anyhow::bail!("--topics {t}: {} has no such topic (it has {})", bag.dir().display(), in_bag.join(", "));
    }
    let wanted = |name: &str| args.topics.is_empty() || args.topics.iter().any(|t| t == name);
    let mut messages = bag.read_messages(|_, _| {})?;
    messages.retain(|m| wanted(&m.topic.name));
    let mut ros = start_node("convoy_play", NodeOptions::new().start_parameter_services(false))?;
    let mut pubs: BTreeMap<String, Pub> = BTreeMap::new();
    for t in bag.metadata().topics_with_message_count.iter().filter(|t| wanted(&t.topic_metadata.name)) {
        let m = &t.topic_metadata;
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
        let node = &mut ros.node;
        let p = match kind {
            Recordable::Odometry => Pub::Odometry(publisher_with(node, &m.name, pkg, ty, qos)?),
            Recordable::Twist => Pub::Twist(publisher_with(node, &m.name, pkg, ty, qos)?),
            Recordable::TwistStamped => Pub::TwistStamped(publisher_with(node, &m.name, pkg, ty, qos)?),
            Recordable::Clock => Pub::Clock(publisher_with(node, &m.name, pkg, ty, qos)?),
            Recordable::Tf => Pub::Tf(publisher_with(node, &m.name, pkg, ty, qos)?),
            Recordable::Diagnostics => Pub::Diagnostics(publisher_with(node, &m.name, pkg, ty, qos)?),
        };
        pubs.insert(m.name.clone(), p);
    }
    info!(
        "playing {} messages on {} topics from {} at rate {}{}",
        messages.len(),
        pubs.len(),
        bag.dir().display(),
        args.rate,
        if args.repeat { ", looping" } else { "" }
    );
    let shutdown = shutdown_signal();
    futures::pin_mut!(shutdown);
    let play = async {
        if let Some(secs) = args.wait_for_subscribers {
            let until = tokio::time::Instant::now() + Duration::from_secs_f64(secs);
            let unheard = || -> Vec<&String> {
                pubs.iter().filter(|(_, p)| p.subscription_count(&ros.node) == 0).map(|(t, _)| t).collect()
            };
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
        tokio::time::sleep(Duration::from_secs_f64(args.delay)).await;
        loop {
            let start = tokio::time::Instant::now();
            let first = messages.first().map_or(0, |m| m.log_time_ns);
            for m in &messages {
                let offset = Duration::from_secs_f64((m.log_time_ns - first) as f64 * 1e-9 / args.rate);
                tokio::time::sleep_until(start + offset).await;
                if let Some(p) = pubs.get(&m.topic.name) {
                    p.publish(&m.data)?;
                }
            }
            if !args.repeat {
                // Let reliable writers deliver the last samples before the node goes.
                tokio::time::sleep(Duration::from_millis(500)).await;
                return Ok::<_, anyhow::Error>(());
            }
        }
    };
    let outcome = tokio::select! {
        why = &mut shutdown => { info!("stopped ({})", why?); Ok(()) }
        done = play => done,
    };
    drop(pubs);
    ros.stop().await;
    outcome
}

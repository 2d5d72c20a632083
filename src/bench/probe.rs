//! The benchmark's probe: a ROS node inside `convoy bench`, on the run's
//! domain, that listens to the convoy as any tf-aware tool would. The
//! plant and the followers run the same code as in production; the only
//! thing a benchmark adds is the followers' stamped echo of each command
//! their law computed (`--stamped-cmd`, `/robotI/cmd_vel_stamped`, stamped
//! with the own odometry sample it answers).
//!
//! * **Latency**: from a step's stamp (the plant stamps each step's
//!   odometry with the time it was due, on its wall clock) to follower I's
//!   write of its echo stamped with that step (the sample's source
//!   timestamp, which the follower's DDS sets, right after the command), on
//!   the same host's wall clock: the loop from odometry to command as a
//!   robot lives it, the plant's own delay in sending that step included,
//!   the probe's reception not. Every echo counts; none needs to be matched
//!   to anything else.
//! * **Start-up**: the first echo of each follower, i.e. the first command
//!   its law computed from its leader's odometry (a follower that waits for
//!   its leader commands zero and echoes nothing).
//! * **Quality**: the last follower's r − d on each `/tf`, and the distance
//!   the leader and the last follower travelled, from the same frames.

use super::measure::epoch_secs;
use crate::nodes::{start_node_in, subscription_with, Endpoint};
use anyhow::{Context as _, Result};
use convoy_ros::msg::{TfMessage, TwistStamped};
use convoy_ros::{names, DiscoveryRange, RosEnv};
use futures::StreamExt;
use ros2_client::NodeOptions;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

/// What the probe heard.
#[derive(Debug, Default)]
pub struct ProbeReport {
    /// When each follower's first answering command arrived, epoch seconds (robot 0: none).
    pub first_answer_epoch_secs: Vec<Option<f64>>,
    /// Per follower (indexed by robot, robot 0's empty), per echo: arrival
    /// (epoch s), and the latency (µs) from its stamp to the follower's
    /// write of it (its source timestamp).
    pub latency_by_robot: Vec<Vec<(f64, u32)>>,
    /// Per echo: arrival (epoch s), and how long after the follower wrote it
    /// RustDDS in the probe received it (µs): the probe's side, not the loop's.
    pub echo_delivery: Vec<(f64, u32)>,
    /// Echoes without a source timestamp, measured to their reception instead.
    pub without_source: u64,
    /// Per `/tf`: arrival (epoch s) and how long after its stamp the plant
    /// wrote it (µs, from the sample's source timestamp): the plant's own
    /// part of the latency, its ticker's lateness and the sending of every
    /// robot's odometry before it.
    pub tf_written_late: Vec<(f64, u32)>,
    /// Per `/tf`: arrival (epoch s) and the last follower's r − d, metres.
    pub last_spacing_error: Vec<(f64, f64)>,
    /// Per `/tf`: arrival (epoch s), the distance the leader and the last
    /// follower had travelled since the probe's first `/tf`, metres.
    pub travelled_m: Vec<(f64, f64, f64)>,
    /// Echoes written before their stamp by the wall clock (counted as 0 µs
    /// above): none on one host, whose processes share one clock.
    pub before_stamp: u64,
}

/// What the probe tells the bench as it happens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum News {
    /// Its node and readers are up.
    Up,
    /// It discovered the plant (a writer on `/tf`).
    Plant,
    /// Every follower has answered its leader.
    Answering,
    /// The leader's robot has moved (its `/tf` pose, 1 cm).
    LeaderDriving,
}

/// A running probe; dropped without [`Probe::finish`] (a run that failed to
/// start), it stops all the same.
pub struct Probe {
    stop: Arc<AtomicBool>,
    news: mpsc::Receiver<News>,
    heard: Vec<News>,
    thread: Option<std::thread::JoinHandle<Result<ProbeReport>>>,
}

/// A reading of `nanos` in whole microseconds: 0 for a negative one, at
/// most `u32::MAX` (over an hour).
fn micros(nanos: i64) -> u32 {
    u32::try_from(nanos.max(0) / 1000).unwrap_or(u32::MAX)
}

fn distance(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

/// The path length a robot's frames have covered.
#[derive(Debug, Default)]
struct Odometer {
    last: Option<(f64, f64)>,
    metres: f64,
}

impl Odometer {
    fn at(&mut self, position: Option<(f64, f64)>) {
        let Some(p) = position else { return };
        self.metres += self.last.map_or(0.0, |q| distance(p, q));
        self.last = Some(p);
    }
}

impl Probe {
    /// Starts the probe of a convoy of `robots` robots `spacing_m` apart on
    /// `domain`, confined to this host, secured as `security` says (its
    /// enclave is /convoy/convoy_bench_probe); returns once its node is up,
    /// so that it holds one of the participant ids every node announces
    /// itself to (see [`crate::nodes::LOOPBACK_ANNOUNCED_IDS`]).
    pub fn start(
        domain: u16,
        robots: usize,
        spacing_m: f64,
        security: convoy_ros::security::SecurityEnv,
    ) -> Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, news) = mpsc::channel();
        let env = RosEnv { domain_id: domain, range: DiscoveryRange::Localhost, address: None, security };
        let stopping = stop.clone();
        let thread = std::thread::Builder::new()
            .name("bench-probe".into())
            .spawn(move || {
                let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
                rt.block_on(listen(env, robots, spacing_m, stopping, tx))
            })
            .context("starting the probe")?;
        let mut probe = Self { stop, news, heard: Vec::new(), thread: Some(thread) };
        if !probe.wait_for(News::Up, Duration::from_secs(60)) {
            // Its thread ended (its error says why) or hung.
            probe.stop.store(true, Ordering::SeqCst);
            return match probe.thread.take().map(std::thread::JoinHandle::join) {
                Some(Ok(Err(e))) => Err(e.context("starting the probe")),
                _ => anyhow::bail!("the probe did not start within 60 s"),
            };
        }
        Ok(probe)
    }

    /// Waits until `what` was heard, up to `timeout`.
    fn wait_for(&mut self, what: News, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        while !self.heard.contains(&what) {
            match self.news.recv_timeout(end.saturating_duration_since(Instant::now())) {
                Ok(news) => self.heard.push(news),
                Err(_) => return false,
            }
        }
        true
    }

    /// Waits until the probe has discovered the plant, up to `timeout`.
    pub fn wait_for_plant(&mut self, timeout: Duration) -> bool {
        self.wait_for(News::Plant, timeout)
    }

    /// Waits until every follower has answered its leader, up to `timeout`.
    pub fn wait_until_answering(&mut self, timeout: Duration) -> bool {
        self.wait_for(News::Answering, timeout)
    }

    /// Waits until the leader's robot moves, up to `timeout`: a leader
    /// process takes its time to start (seconds, secured), and the
    /// settling time counts from its first motion.
    pub fn wait_until_leader_drives(&mut self, timeout: Duration) -> bool {
        self.wait_for(News::LeaderDriving, timeout)
    }

    /// Stops the probe and returns what it heard.
    pub fn finish(mut self) -> Result<ProbeReport> {
        self.stop.store(true, Ordering::SeqCst);
        let thread = self.thread.take().context("the probe was finished twice")?;
        thread.join().map_err(|_| anyhow::anyhow!("the probe panicked"))?
    }
}

impl Drop for Probe {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// What the probe's node keeps while it listens.
struct Listener {
    n: usize,
    spacing_m: f64,
    news: mpsc::Sender<News>,
    report: ProbeReport,
    told_answering: bool,
    told_driving: bool,
    leader: Odometer,
    tail: Odometer,
    /// Each robot's position in the last `/tf`.
    poses: Vec<Option<(f64, f64)>>,
}

impl Listener {
    /// One step's `/tf`: the plant's lateness, the last spacing, how far the leader and the tail went.
    fn on_tf(&mut self, frames: &TfMessage, info: &ros2_client::MessageInfo) {
        let (n, epoch) = (self.n, epoch_secs());
        if let (Some(written), Some(t)) = (info.source_timestamp(), frames.transforms.first()) {
            self.report.tf_written_late.push((epoch, micros(written.to_nanos() - t.header.stamp.to_nanos())));
        }
        self.poses.iter_mut().for_each(|p| *p = None);
        for t in &frames.transforms {
            if let Some(p) = names::base_frame_robot(&t.child_frame_id).and_then(|i| self.poses.get_mut(i)) {
                *p = Some((t.transform.translation.x, t.transform.translation.y));
            }
        }
        if let (Some(a), Some(b)) = (self.poses[n - 1], self.poses[n - 2]) {
            self.report.last_spacing_error.push((epoch, distance(a, b) - self.spacing_m));
        }
        self.leader.at(self.poses[0]);
        self.tail.at(self.poses[n - 1]);
        if !self.told_driving && self.leader.metres > 0.01 {
            self.told_driving = true;
            let _ = self.news.send(News::LeaderDriving);
        }
        self.report.travelled_m.push((epoch, self.leader.metres, self.tail.metres));
    }

    /// Follower `i`'s echo of a command: its first answer, and the loop's latency.
    fn on_echo(&mut self, i: usize, echo: &TwistStamped, info: &ros2_client::MessageInfo) {
        let report = &mut self.report;
        // When RustDDS received it, so that the probe's own queue does not count.
        let received_nanos = info.received_timestamp().map_or_else(crate::nodes::wall_nanos, |t| t.to_nanos());
        let epoch = received_nanos as f64 * 1e-9;
        let first = &mut report.first_answer_epoch_secs[i];
        if first.is_none() {
            *first = Some(epoch);
            if !self.told_answering && report.first_answer_epoch_secs[1..].iter().all(Option::is_some) {
                self.told_answering = true;
                let _ = self.news.send(News::Answering);
            }
        }
        // The loop ends where the follower wrote the echo (its DDS's source
        // timestamp, right after the command); without one, on reception.
        let written_nanos = match info.source_timestamp() {
            Some(w) => {
                report.echo_delivery.push((epoch, micros(received_nanos - w.to_nanos())));
                w.to_nanos()
            }
            None => {
                report.without_source += 1;
                received_nanos
            }
        };
        let nanos = written_nanos - echo.header.stamp.to_nanos();
        report.before_stamp += u64::from(nanos < 0);
        report.latency_by_robot[i].push((epoch, micros(nanos)));
    }
}

async fn listen(
    env: RosEnv,
    n: usize,
    spacing_m: f64,
    stop: Arc<AtomicBool>,
    news: mpsc::Sender<News>,
) -> Result<ProbeReport> {
    let mut ros = start_node_in(&env, "convoy_bench_probe", NodeOptions::new().start_parameter_services(false))?;
    ros.warn_unless_announced("followers");
    // Best effort, as convoy's followers subscribe: no acknowledgements to the plant.
    let qos = convoy_ros::qos::control_subscription();
    let tf = subscription_with::<TfMessage>(&mut ros.node, names::TF_TOPIC, "tf2_msgs", "TFMessage", qos.clone())?;
    let mut echoes = Vec::with_capacity(n.saturating_sub(1));
    for i in 1..n {
        let topic = names::cmd_vel_stamped_topic(i);
        echoes.push(subscription_with::<TwistStamped>(
            &mut ros.node,
            &topic,
            "geometry_msgs",
            "TwistStamped",
            qos.clone(),
        )?);
    }
    let _ = news.send(News::Up);
    let mut plant_seen = false;
    let mut listener = Listener {
        n,
        spacing_m,
        news,
        report: ProbeReport {
            first_answer_epoch_secs: vec![None; n],
            latency_by_robot: vec![Vec::new(); n],
            ..Default::default()
        },
        told_answering: false,
        told_driving: false,
        leader: Odometer::default(),
        tail: Odometer::default(),
        poses: vec![None; n],
    };
    let tf_stream = tf.async_stream();
    let mut echo_stream = futures::stream::select_all(
        echoes.iter().enumerate().map(|(k, s)| Box::pin(s.async_stream().map(move |m| (k + 1, m)))),
    );
    futures::pin_mut!(tf_stream);
    let mut check = tokio::time::interval(Duration::from_millis(50));
    loop {
        tokio::select! {
            Some(msg) = tf_stream.next() => if let Ok((frames, info)) = msg {
                listener.on_tf(&frames, &info);
            },
            Some((i, msg)) = echo_stream.next() => if let Ok((echo, info)) = msg {
                listener.on_echo(i, &echo, &info);
            },
            _ = check.tick() => {
                if stop.load(Ordering::SeqCst) {
                    break;
                }
                if !plant_seen && ros.discovered(names::TF_TOPIC, Endpoint::Writer) {
                    plant_seen = true;
                    let _ = listener.news.send(News::Plant);
                }
            },
        }
    }
    drop(echo_stream);
    ros.stop().await;
    Ok(listener.report)
}

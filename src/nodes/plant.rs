//! `convoy plant`: runs the core's [`Plant`] (limits, command timeout,
//! non-finite rejection, exact integration; the plant the offline simulator
//! runs) at the launch file's rate, publishes every robot's odometry and its
//! frame on `/tf` (odom → robotI/base_link) each step, as a diff-drive base
//! driver does, reports each robot on `/diagnostics` every second, and
//! serves `/reset`. With `--robots` it hosts only the robots named: one
//! plant per robot, each on its robot's computer and clock.

use super::ticker::{Missed, StepTicker};
use super::{
    diagnostic_array, diagnostics_publisher, kv, publisher, publisher_with, shutdown_signal, start_node_in,
    subscription, wall_nanos, NetWatch, RosNode, DIAGNOSTICS_PERIOD,
};
use anyhow::Result;
use convoy_config::LaunchConfig;
use convoy_core::{initial_line, Limits, Plant, PlantEvent, PlantRobot, Rejected};
use convoy_ros::msg::{
    Clock, DiagnosticArray, DiagnosticStatus, EmptyRequest, EmptyResponse, Odometry, TfMessage, Time, TransformStamped,
    Twist,
};
use convoy_ros::{names, qos};
use futures::{FutureExt, StreamExt};
use ros2_client::{
    Name, NodeOptions, ParameterValue, Publisher, Server, ServiceMapping, ServiceTypeName, Subscription,
};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tracing::{info, warn};

/// Arguments of `convoy plant`.
#[derive(Debug, clap::Args)]
pub struct PlantArgs {
    /// The launch file (robots, rate, initial convoy, limits).
    #[arg(long)]
    pub config: PathBuf,
    /// A robot whose last cmd_vel is older than this stops, seconds. The
    /// default is the followers' staleness timeout (the launch file's
    /// `followers.stale_timeout_secs`, 0.3 s unless set), so that a robot whose
    /// follower is cut off stops as soon as one whose leader went quiet.
    #[arg(long)]
    pub cmd_timeout: Option<f64>,
    /// Run on simulated time: stamp odometry with the plant's own time from 0
    /// and publish it on /clock. Needs a plant that hosts every robot.
    #[arg(long)]
    pub sim_time: bool,
    /// Host only these robots (comma separated, e.g. `--robots 2` on robot
    /// 2's own computer, standing in for its base driver); every robot if
    /// not given. Odometry is stamped on this process's clock, on the grid
    /// of the plant's period.
    #[arg(long, value_delimiter = ',')]
    pub robots: Vec<usize>,
    #[command(flatten)]
    pub scheduling: super::sched::Scheduling,
}

/// When the plant's steps start and their ticker. Odometry is stamped on
/// the plant's own time base, start + k·dt, the time its exact integration
/// is in: from 0 on simulated time; on wall-clock time from now, or for a
/// plant of some robots from the next multiple of the period, so that plants
/// on clocks that agree stamp alike and their steps line up.
fn first_steps(sim_time: bool, some_robots: bool, dt: f64) -> (i64, StepTicker) {
    let now = wall_nanos();
    let period_nanos = (dt * 1e9).round() as i64;
    let start_nanos = match (sim_time, some_robots) {
        (true, _) => 0,
        (false, false) => now,
        (false, true) => (now.div_euclid(period_nanos) + 1) * period_nanos,
    };
    let first_in = Duration::from_nanos((start_nanos - now).max(0) as u64);
    let missed = if sim_time { Missed::Delay } else { Missed::Burst };
    (start_nanos, StepTicker::new(first_in, Duration::from_secs_f64(dt), missed))
}

/// How many received commands a step takes first, per robot it hosts (see
/// the step in `run`).
const CMD_DRAIN_PER_ROBOT: usize = 4;

/// Hands robot `i`'s (the `k`-th hosted) received command to the plant,
/// stamped `now_nanos`, when it is taken.
fn take_command(
    plant: &mut Plant,
    watch: &mut NetWatch,
    (i, k): (usize, usize),
    msg: ros2_client::ReadResult<(Twist, ros2_client::MessageInfo)>,
    now_nanos: i64,
) {
    watch.heard();
    match msg {
        Ok((twist, _info)) => match plant.command(k, twist.to_raw_command(), now_nanos) {
            Ok(()) => {}
            Err(Rejected { count, .. }) => {
                if count == 1 || count % 100 == 0 {
                    warn!("robot {i}: rejected non-finite cmd_vel; {count} rejected so far, keeping the last good command");
                }
            }
        },
        Err(e) => warn!("robot {i}: cmd_vel read error: {e:?}"),
    }
}

/// Robot `i`'s diagnostic status at `now_nanos` (the plant's monotonic clock).
fn robot_status(node: &str, i: usize, r: &PlantRobot, now_nanos: i64, steps: u64) -> DiagnosticStatus {
    let age_secs = r.received_nanos.map(|at| (now_nanos - at) as f64 * 1e-9);
    let (level, message) = match (age_secs, r.timed_out) {
        (None, _) => (DiagnosticStatus::WARN, "waiting for cmd_vel; stopped".to_string()),
        (Some(a), true) => (DiagnosticStatus::WARN, format!("no cmd_vel for {a:.1} s; stopped")),
        (Some(_), false) => (DiagnosticStatus::OK, "moving on cmd_vel".to_string()),
    };
    DiagnosticStatus {
        level,
        name: names::plant_robot_status(node, i),
        message,
        hardware_id: format!("robot{i}"),
        values: vec![
            kv("cmd_vel_age_s", age_secs.map_or("none".to_string(), |a| format!("{a:.3}"))),
            kv("non_finite_cmd_vel_rejected", r.rejected),
            kv("saturated_commands", r.saturated_count),
            kv("x_m", format!("{:.4}", r.pose.x_m)),
            kv("y_m", format!("{:.4}", r.pose.y_m)),
            kv("theta_rad", format!("{:.4}", r.pose.theta_rad)),
            kv("v_mps", format!("{:.4}", r.applied.v_mps)),
            kv("omega_radps", format!("{:.4}", r.applied.omega_radps)),
            kv("steps", steps),
        ],
    }
}

/// The robots `--robots` names, checked against the launch file; `None`
/// when it names none (every robot).
fn hosted_robots(named: &[usize], cfg: &LaunchConfig) -> Result<Option<Vec<usize>>> {
    if named.is_empty() {
        return Ok(None);
    }
    let mut robots = named.to_vec();
    robots.sort_unstable();
    robots.dedup();
    if let Some(bad) = robots.iter().find(|&&i| i >= cfg.robots()) {
        anyhow::bail!(
            "--robots: robot {bad} is out of range; {} has robots 0 to {}",
            cfg.file.display(),
            cfg.robots() - 1
        );
    }
    Ok(Some(robots))
}

/// A command reader's samples, with the index of the hosted robot.
type CmdRead = (usize, ros2_client::ReadResult<(Twist, ros2_client::MessageInfo)>);

/// One build of the node: its DDS participant, readers, writers and service.
struct Built {
    ros: RosNode,
    odom: Vec<Publisher<Odometry>>,
    cmd: Vec<Subscription<Twist>>,
    /// /clock, on simulated time.
    clock: Option<Publisher<Clock>>,
    tf: Publisher<TfMessage>,
    diagnostics: Publisher<DiagnosticArray>,
    reset: Server<EmptyRequest, EmptyResponse>,
}

impl Built {
    /// The node alone, to stop: its readers, writers and service go first.
    fn into_ros(self) -> RosNode {
        self.ros
    }
}

/// Why a build of the node ended.
enum Outcome {
    /// A signal: the plant stops.
    Shutdown(&'static str),
    /// The network changed under it (or its participant died): built again on this.
    Rebuild(convoy_ros::RosEnv),
}

/// The plant's state across the builds of its node: the robots, their
/// steps, and what it says of them.
struct PlantNode {
    plant: Plant,
    /// Index k of the core's plant is robot `robots[k]` of the convoy.
    robots: Vec<usize>,
    /// It hosts only some robots (`--robots`).
    some_robots: bool,
    /// The hosted robots, in words.
    which: String,
    node_name: String,
    sim_time: bool,
    cmd_timeout_secs: f64,
    dt_secs: f64,
    /// The command timeout runs on this process's monotonic clock from here.
    epoch: Instant,
    /// The stamp of step 0, once the first node is up.
    start_nanos: i64,
    step: u64,
}

impl PlantNode {
    fn new(args: &PlantArgs) -> Result<Self> {
        let cfg = LaunchConfig::load(&args.config)?;
        let cmd_timeout_secs = args.cmd_timeout.unwrap_or(cfg.stale_timeout_secs);
        anyhow::ensure!(
            cmd_timeout_secs.is_finite() && cmd_timeout_secs > 0.0,
            "--cmd-timeout: {cmd_timeout_secs} is out of range; allowed a positive number of seconds"
        );
        let hosted = hosted_robots(&args.robots, &cfg)?;
        anyhow::ensure!(
            !(args.sim_time && hosted.is_some()),
            "--sim-time: simulated time needs one plant that hosts every robot (it steps them all together); \
             --robots names only {:?}",
            args.robots
        );
        let robots: Vec<usize> = hosted.clone().unwrap_or_else(|| (0..cfg.robots()).collect());
        let n = robots.len();
        let line = initial_line(&cfg.initial, cfg.spacing_m, cfg.robots());
        let all_limits = cfg.limits();
        let initial = robots.iter().map(|&i| line[i]).collect();
        let limits: Vec<Limits> = robots.iter().map(|&i| all_limits[i]).collect();
        let plant = Plant::new(initial, &limits, cfg.rate_hz, cmd_timeout_secs)?;
        let which = match &hosted {
            None => format!("{n} robots"),
            Some(r) => format!(
                "robot{} {}",
                if n == 1 { "" } else { "s" },
                r.iter().map(usize::to_string).collect::<Vec<_>>().join(", ")
            ),
        };
        info!(
            "{which} at {} Hz, cmd_vel timeout {} s, {} time",
            cfg.rate_hz,
            cmd_timeout_secs,
            if args.sim_time { "simulated" } else { "wall-clock" }
        );
        Ok(Self {
            plant,
            robots,
            some_robots: hosted.is_some(),
            which,
            node_name: names::plant_node(hosted.as_deref()),
            sim_time: args.sim_time,
            cmd_timeout_secs,
            dt_secs: 1.0 / cfg.rate_hz,
            epoch: Instant::now(),
            start_nanos: 0,
            step: 0,
        })
    }

    fn mono_nanos(&self) -> i64 {
        self.epoch.elapsed().as_nanos() as i64
    }

    /// The current step's stamp: start + k·dt.
    fn stamp_nanos(&self) -> i64 {
        self.start_nanos + (self.step as f64 * self.dt_secs * 1e9).round() as i64
    }

    /// Starts the node, its writers, readers and `/reset`.
    fn build(&self, env: &convoy_ros::RosEnv, rebuilds: u32) -> Result<Built> {
        let options = NodeOptions::new().declare_parameter("use_sim_time", ParameterValue::Boolean(false));
        let mut ros = start_node_in(env, &self.node_name, options)?;
        ros.warn_unless_announced("followers and tools");
        if rebuilds > 0 {
            info!("rebuilt its DDS participant ({rebuilds} so far); its robots kept, it listens again");
        }
        let mut odom = Vec::with_capacity(self.robots.len());
        let mut cmd = Vec::with_capacity(self.robots.len());
        for &i in &self.robots {
            odom.push(publisher::<Odometry>(&mut ros.node, &names::odom_topic(i), "nav_msgs", "Odometry")?);
            cmd.push(subscription::<Twist>(&mut ros.node, &names::cmd_vel_topic(i), "geometry_msgs", "Twist")?);
        }
        let clock = if self.sim_time { Some(super::clock_publisher(&mut ros.node)?) } else { None };
        let tf = publisher_with::<TfMessage>(&mut ros.node, names::TF_TOPIC, "tf2_msgs", "TFMessage", qos::tf())?;
        let diagnostics = diagnostics_publisher(&mut ros.node)?;
        let reset = ros
            .node
            .create_server::<EmptyRequest, EmptyResponse>(
                ServiceMapping::Enhanced,
                &Name::new("/", "reset").map_err(|e| anyhow::anyhow!("{e:?}"))?,
                &ServiceTypeName::new("std_srvs", "Empty"),
                qos::service(),
                qos::service(),
            )
            .map_err(|e| anyhow::anyhow!("/reset service: {e:?}"))?;
        Ok(Built { ros, odom, cmd, clock, tf, diagnostics, reset })
    }

    /// Runs one build of the node until a signal, or until it must be built again.
    async fn serve(
        &mut self,
        built: &Built,
        env: &convoy_ros::RosEnv,
        ticker: &mut StepTicker,
        diagnostics_ticker: &mut tokio::time::Interval,
        shutdown: &mut (impl std::future::Future<Output = Result<&'static str>> + Unpin),
    ) -> Result<Outcome> {
        let mut watch = NetWatch::new(env);
        let mut second_writers = super::writers::SecondWriters::new(built.ros.context(), &self.robots);
        let mut cmds = futures::stream::select_all(
            built.cmd.iter().enumerate().map(|(k, s)| Box::pin(s.async_stream().map(move |m| (k, m)))),
        );
        let resets = built.reset.receive_request_stream();
        futures::pin_mut!(resets);
        loop {
            tokio::select! {
                why = &mut *shutdown => return Ok(Outcome::Shutdown(why?)),
                _ = ticker.tick() => self.step(built, &mut cmds, &mut watch),
                Some((k, msg)) = cmds.next() => self.take_command(&mut watch, k, msg),
                _ = diagnostics_ticker.tick() => {
                    self.publish_diagnostics(built);
                    second_writers.check(built.ros.context());
                    if let Some(next) = watch.check(env) {
                        return Ok(Outcome::Rebuild(next));
                    }
                    if super::dds_participant_dead() {
                        return Ok(Outcome::Rebuild(env.clone()));
                    }
                }
                Some(req) = resets.next() => match req {
                    Ok((id, _)) => {
                        self.plant.reset();
                        info!("reset: {} back in the initial convoy", self.which);
                        if let Err(e) = built.reset.async_send_response(id, EmptyResponse::default()).await {
                            warn!("reset response not sent: {e:?}");
                        }
                    }
                    Err(e) => warn!("reset request error: {e:?}"),
                },
            }
        }
    }

    /// Hands the `k`-th hosted robot's received command to the plant.
    fn take_command(
        &mut self,
        watch: &mut NetWatch,
        k: usize,
        msg: ros2_client::ReadResult<(Twist, ros2_client::MessageInfo)>,
    ) {
        let now = self.mono_nanos();
        take_command(&mut self.plant, watch, (self.robots[k], k), msg, now);
    }

    /// One step: the commands received first, then every robot's odometry, /tf and /clock.
    fn step(&mut self, built: &Built, cmds: &mut (impl futures::Stream<Item = CmdRead> + Unpin), watch: &mut NetWatch) {
        // Every command already received first, so that this step judges
        // staleness on what has arrived: a plant whose task was held up (a
        // busy host) wakes to a due step and queued commands at once, and
        // with the step chosen first it stopped a robot whose commands were
        // waiting (seen under load in tests/clocks.rs: "no cmd_vel for 0.3
        // s; stopping it", "cmd_vel received" 0.2 ms later, 17 mm of spacing
        // error). At most a few a robot: a flood of commands does not hold
        // the steps up.
        for _ in 0..CMD_DRAIN_PER_ROBOT * self.robots.len() {
            let Some(Some((k, msg))) = cmds.next().now_or_never() else { break };
            self.take_command(watch, k, msg);
        }
        let stamp = Time::from_nanos(self.stamp_nanos());
        let mut frames = Vec::with_capacity(self.robots.len());
        let (robots, cmd_timeout) = (&self.robots, self.cmd_timeout_secs);
        let now = self.epoch.elapsed().as_nanos() as i64;
        self.plant.tick(now, |k, r, event| {
            let i = robots[k];
            match event {
                Some(PlantEvent::TimedOut { .. }) => warn!("robot {i}: no cmd_vel for {cmd_timeout} s; stopping it"),
                Some(PlantEvent::Moving { .. }) => info!("robot {i}: cmd_vel received; moving"),
                None => {}
            }
            let odom = Odometry::from_state(i, &r.pose, r.applied, stamp);
            frames.push(TransformStamped::robot(i, &r.pose, stamp));
            if let Err(e) = built.odom[k].publish(odom) {
                warn!("robot {i}: odometry not published: {e:?}");
            }
        });
        if let Err(e) = built.tf.publish(TfMessage { transforms: frames }) {
            warn!("/tf not published: {e:?}");
        }
        if let Some(p) = &built.clock {
            let _ = p.publish(Clock { clock: stamp });
        }
        self.step += 1;
    }

    /// Publishes every hosted robot's status.
    fn publish_diagnostics(&self, built: &Built) {
        let now = self.mono_nanos();
        let mut status: Vec<_> = (self.plant.robots().iter().zip(&self.robots))
            .map(|(r, &i)| robot_status(&self.node_name, i, r, now, self.step))
            .collect();
        status.extend(built.ros.security_status());
        let stamp = if self.sim_time { self.stamp_nanos() } else { wall_nanos() };
        let _ = built.diagnostics.publish(diagnostic_array(stamp, status));
    }

    /// Says why the plant stops, and the commands it rejected.
    fn log_stop(&self, reason: &str) {
        let rejected: Vec<String> = (self.plant.robots().iter().enumerate())
            .filter(|(_, r)| r.rejected > 0)
            .map(|(k, r)| format!("robot {}: {}", self.robots[k], r.rejected))
            .collect();
        info!(
            "stopping ({reason}) after {} steps; non-finite commands rejected: {}",
            self.step,
            if rejected.is_empty() { "none".to_string() } else { rejected.join(", ") }
        );
    }
}

pub async fn run(args: PlantArgs) -> Result<()> {
    let mut plant = PlantNode::new(&args)?;
    let mut diagnostics_ticker = tokio::time::interval(DIAGNOSTICS_PERIOD);
    // The ticker of the steps, once the first node is up.
    let mut ticker: Option<StepTicker> = None;
    let shutdown = shutdown_signal().fuse();
    futures::pin_mut!(shutdown);
    let mut env = convoy_ros::RosEnv::from_env()?;
    // Once its arguments are known good, and before its DDS participant
    // starts the threads that inherit it.
    args.scheduling.apply();
    let mut rebuilds = 0u32;
    // The node and its DDS participant, built again (the robots' state
    // kept, and their steps going on) when the network changed under it
    // (see NetWatch).
    loop {
        let mut built = plant.build(&env, rebuilds)?;
        let ticker = ticker.get_or_insert_with(|| {
            let (start_nanos, ticker) = first_steps(plant.sim_time, plant.some_robots, plant.dt_secs);
            plant.start_nanos = start_nanos;
            ticker
        });
        match plant.serve(&built, &env, ticker, &mut diagnostics_ticker, &mut shutdown).await? {
            Outcome::Shutdown(reason) => {
                let mut ros = built.into_ros();
                plant.log_stop(reason);
                ros.stop().await;
                return Ok(());
            }
            Outcome::Rebuild(next) => {
                // The old node's readers and writers go with it.
                built.ros.stop().await;
                env = next;
                rebuilds += 1;
            }
        }
    }
}

//! `convoy leader`: drives R₀ along the launch file's trajectory by
//! publishing `/robot0/cmd_vel` at the plant's rate. Its script starts when
//! the plant's first odometry of R₀ arrives. Only the plant listens to it,
//! so on loopback its participant takes an id above the announced ones, as
//! a follower's does.

use super::{publisher, shutdown_signal, start_node_placed, subscription, Endpoint, IdPlacement, Reannounce};
use anyhow::Result;
use convoy_config::LaunchConfig;
use convoy_core::Command;
use convoy_ros::msg::{Odometry, Twist};
use convoy_ros::names;
use futures::{FutureExt, StreamExt};
use ros2_client::NodeOptions;
use std::path::PathBuf;
use std::time::Duration;
use tracing::info;

/// Arguments of `convoy leader`.
#[derive(Debug, clap::Args)]
pub struct LeaderArgs {
    /// The launch file (its `leader` trajectory and `rate_hz`).
    #[arg(long)]
    pub config: PathBuf,
    #[command(flatten)]
    pub scheduling: super::sched::Scheduling,
}

/// The leader's script and where it is in it.
struct Script {
    trajectory: convoy_core::Trajectory,
    speed: convoy_core::SpeedProfile,
    dt_secs: f64,
    step: u64,
    ended: bool,
}

impl Script {
    /// The command of the next step: the script's, or zero once its path ended.
    fn next_command(&mut self) -> Command {
        let t = self.step as f64 * self.dt_secs;
        let c = self.speed.command_over(&self.trajectory, t, self.dt_secs);
        if !self.ended && self.speed.ended(&self.trajectory, t) {
            self.ended = true;
            info!("end of the path at t = {t:.2} s; stopping");
        }
        self.step += 1;
        if self.ended {
            Command::STOP
        } else {
            c
        }
    }
}

/// How a wait or a drive of one build of the node ended.
enum Outcome {
    /// The plant's first odometry came (a wait's end).
    Heard,
    /// The plant does not know this participant: build it again.
    AnnounceAgain,
    /// A signal.
    Shutdown(&'static str),
}

/// Waits for the plant's first odometry of robot 0. Only the first sample
/// matters; the subscription goes once it came, so undelivered samples do
/// not pile up behind it.
async fn wait_for_plant(
    ros: &mut super::RosNode,
    reannounce: &mut Reannounce,
    shutdown: &mut (impl std::future::Future<Output = Result<&'static str>> + Unpin),
) -> Result<Outcome> {
    let odom_topic = names::odom_topic(0);
    let odom = subscription::<Odometry>(&mut ros.node, &odom_topic, "nav_msgs", "Odometry")?;
    let first = odom.async_stream();
    futures::pin_mut!(first);
    let mut reannounce_ticker = tokio::time::interval(Reannounce::CHECK_PERIOD);
    loop {
        tokio::select! {
            why = &mut *shutdown => return Ok(Outcome::Shutdown(why?)),
            _ = first.next() => return Ok(Outcome::Heard),
            _ = reannounce_ticker.tick() => {
                if reannounce.due(ros, &[(odom_topic.as_str(), Endpoint::Writer)]) {
                    return Ok(Outcome::AnnounceAgain);
                }
            }
        }
    }
}

/// Publishes the script's commands at the plant's rate until a signal, or
/// until the node must be built again.
async fn drive(
    ros: &super::RosNode,
    cmd: &ros2_client::Publisher<Twist>,
    script: &mut Script,
    reannounce: &mut Reannounce,
    shutdown: &mut (impl std::future::Future<Output = Result<&'static str>> + Unpin),
) -> Result<Outcome> {
    let cmd_topic = names::cmd_vel_topic(0);
    let mut reannounce_ticker = tokio::time::interval(Reannounce::CHECK_PERIOD);
    let mut ticker = tokio::time::interval(Duration::from_secs_f64(script.dt_secs));
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    loop {
        tokio::select! {
            why = &mut *shutdown => return Ok(Outcome::Shutdown(why?)),
            _ = ticker.tick() => {
                let _ = cmd.publish(Twist::from_command(script.next_command()));
            }
            _ = reannounce_ticker.tick() => {
                // A matched reader is the plant: no need to look further.
                if cmd.get_subscription_count(&ros.node) > 0 {
                    reannounce.heard(0);
                }
                if reannounce.due(ros, &[(cmd_topic.as_str(), Endpoint::Reader)]) || super::dds_participant_dead() {
                    return Ok(Outcome::AnnounceAgain);
                }
            }
        }
    }
}

pub async fn run(args: LeaderArgs) -> Result<()> {
    let cfg = LaunchConfig::load(&args.config)?;
    let Some(trajectory) = cfg.leader.clone() else {
        anyhow::bail!(
            "{}: leader.trajectory is `external`: no leader node runs; publish /robot0/cmd_vel from outside",
            cfg.file.display()
        );
    };
    let env = convoy_ros::RosEnv::from_env()?;
    // Once its arguments are known good, and before its DDS participant
    // starts the threads that inherit it.
    args.scheduling.apply();
    let shutdown = shutdown_signal().fuse();
    futures::pin_mut!(shutdown);
    let mut driving = false;
    let mut reannounce = Reannounce::new(1);
    let speed = cfg.leader_speed.clone();
    info!("trajectory {} at {} speed; waiting for the plant's odometry of robot 0", trajectory.name(), speed.name());
    let mut script = Script { trajectory, speed, dt_secs: 1.0 / cfg.rate_hz, step: 0, ended: false };

    // Only the plant needs the leader, so on loopback it takes an id above
    // the announced ones and the followers never meet it (as they do not
    // meet each other). Its participant is built again, its script's place
    // kept, when the plant does not know it (see Reannounce).
    loop {
        let mut ros = start_node_placed(&env, names::LEADER_NODE, NodeOptions::new(), IdPlacement::AfterAnnounced)?;
        reannounce.built();
        let cmd = publisher::<Twist>(&mut ros.node, &names::cmd_vel_topic(0), "geometry_msgs", "Twist")?;
        if !driving {
            match wait_for_plant(&mut ros, &mut reannounce, &mut shutdown).await? {
                Outcome::Shutdown(why) => {
                    info!("stopping ({why})");
                    ros.stop().await;
                    return Ok(());
                }
                Outcome::AnnounceAgain => {
                    ros.stop().await;
                    continue;
                }
                Outcome::Heard => {}
            }
            info!("plant is up; driving");
            driving = true;
        }
        match drive(&ros, &cmd, &mut script, &mut reannounce, &mut shutdown).await? {
            Outcome::Shutdown(why) => {
                info!("stopping ({why})");
                // Leave the robot stopped rather than on its last command.
                let _ = cmd.publish(Twist::from_command(Command::STOP));
                ros.stop().await;
                return Ok(());
            }
            Outcome::AnnounceAgain | Outcome::Heard => ros.stop().await,
        }
    }
}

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

pub async fn run(args: LeaderArgs) -> Result<()> {
    let cfg = LaunchConfig::load(&args.config)?;
    let Some(trajectory) = cfg.leader.clone() else {
        anyhow::bail!(
            "{}: leader.trajectory is `external`: no leader node runs; publish /robot0/cmd_vel from outside",
            cfg.file.display()
        );
    };
    let dt = 1.0 / cfg.rate_hz;
    let env = convoy_ros::RosEnv::from_env()?;
    // Once its arguments are known good, and before its DDS participant
    // starts the threads that inherit it.
    args.scheduling.apply();
    let shutdown = shutdown_signal().fuse();
    futures::pin_mut!(shutdown);
    let cmd_topic = names::cmd_vel_topic(0);
    let odom_topic = names::odom_topic(0);
    let mut step: u64 = 0;
    let mut ended = false;
    let mut driving = false;
    let mut reannounce = Reannounce::new(1);
    let speed = cfg.leader_speed.clone();
    info!("trajectory {} at {} speed; waiting for the plant's odometry of robot 0", trajectory.name(), speed.name());

    // Only the plant needs the leader, so on loopback it takes an id above
    // the announced ones and the followers never meet it (as they do not
    // meet each other). Its participant is built again, its script's place
    // kept, when the plant does not know it (see Reannounce).
    'rebuild: loop {
        let mut ros = start_node_placed(&env, names::LEADER_NODE, NodeOptions::new(), IdPlacement::AfterAnnounced)?;
        reannounce.built();
        let cmd = publisher::<Twist>(&mut ros.node, &cmd_topic, "geometry_msgs", "Twist")?;
        let mut reannounce_ticker = tokio::time::interval(Reannounce::CHECK_PERIOD);
        if !driving {
            // Only the first sample matters; the subscription goes once it came,
            // so undelivered samples do not pile up behind it.
            let odom = subscription::<Odometry>(&mut ros.node, &odom_topic, "nav_msgs", "Odometry")?;
            let first = odom.async_stream();
            futures::pin_mut!(first);
            let announce_again = loop {
                tokio::select! {
                    why = &mut shutdown => { info!("stopping ({})", why?); ros.stop().await; return Ok(()); }
                    _ = first.next() => break false,
                    _ = reannounce_ticker.tick() => {
                        if reannounce.due(&ros, &[(odom_topic.as_str(), Endpoint::Writer)]) {
                            break true;
                        }
                    }
                }
            };
            if announce_again {
                ros.stop().await;
                continue 'rebuild;
            }
            info!("plant is up; driving");
            driving = true;
        }
        let mut ticker = tokio::time::interval(Duration::from_secs_f64(dt));
        ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
        let announce_again = loop {
            tokio::select! {
                why = &mut shutdown => { info!("stopping ({})", why?); break false; }
                _ = ticker.tick() => {
                    let t = step as f64 * dt;
                    let c = speed.command_over(&trajectory, t, dt);
                    if !ended && speed.ended(&trajectory, t) {
                        ended = true;
                        info!("end of the path at t = {t:.2} s; stopping");
                    }
                    let _ = cmd.publish(Twist::from_command(if ended { Command::STOP } else { c }));
                    step += 1;
                }
                _ = reannounce_ticker.tick() => {
                    // A matched reader is the plant: no need to look further.
                    if cmd.get_subscription_count(&ros.node) > 0 {
                        reannounce.heard(0);
                    }
                    if reannounce.due(&ros, &[(cmd_topic.as_str(), Endpoint::Reader)]) {
                        break true;
                    }
                    if super::dds_participant_dead() {
                        break true;
                    }
                }
            }
        };
        if announce_again {
            ros.stop().await;
            continue 'rebuild;
        }
        // Leave the robot stopped rather than on its last command.
        let _ = cmd.publish(Twist::from_command(Command::STOP));
        ros.stop().await;
        return Ok(());
    }
}

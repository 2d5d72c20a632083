//! `convoy leader`: drives R₀ along the launch file's trajectory by
//! publishing `/robot0/cmd_vel` at the plant's rate. Its script starts when
//! the plant's first odometry of R₀ arrives.

use super::{publisher, shutdown_signal, start_node, subscription};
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
    let mut ros = start_node(names::LEADER_NODE, NodeOptions::new())?;
    let cmd = publisher::<Twist>(&mut ros.node, &names::cmd_vel_topic(0), "geometry_msgs", "Twist")?;
    let shutdown = shutdown_signal().fuse();
    futures::pin_mut!(shutdown);

    info!("trajectory {}; waiting for the plant's odometry of robot 0", trajectory.name());
    {
        // Only the first sample matters; the subscription goes once it came,
        // so undelivered samples do not pile up behind it.
        let odom = subscription::<Odometry>(&mut ros.node, &names::odom_topic(0), "nav_msgs", "Odometry")?;
        let first = odom.async_stream();
        futures::pin_mut!(first);
        tokio::select! {
            why = &mut shutdown => { info!("stopping ({})", why?); ros.stop().await; return Ok(()); }
            _ = first.next() => {}
        }
    }
    info!("plant is up; driving");
    let mut ticker = tokio::time::interval(Duration::from_secs_f64(dt));
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    let mut step: u64 = 0;
    let mut ended = false;
    loop {
        tokio::select! {
            why = &mut shutdown => { info!("stopping ({})", why?); break; }
            _ = ticker.tick() => {
                let t = step as f64 * dt;
                let c = trajectory.command_over(t, dt);
                if !ended && trajectory.end_secs().is_some_and(|end| t >= end) {
                    ended = true;
                    info!("end of the path at t = {t:.2} s; stopping");
                }
                let _ = cmd.publish(Twist::from_command(if ended { Command::STOP } else { c }));
                step += 1;
            }
        }
    }
    // Leave the robot stopped rather than on its last command.
    let _ = cmd.publish(Twist::from_command(Command::STOP));
    ros.stop().await;
    Ok(())
}

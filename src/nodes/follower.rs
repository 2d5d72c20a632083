//! `convoy follower --robot I`: one follower robot, in its own process. It
//! subscribes to its leader's odometry (R_{I−1}) and its own, runs the core's
//! [`Follower`] on every odometry sample of its own robot, and publishes its
//! `cmd_vel`. Its law, spacing, gains, noise and filter are ROS parameters.

use super::{now_nanos, publisher, shutdown_signal, start_node, subscription};
use anyhow::{Context as _, Result};
use convoy_config::LaunchConfig;
use convoy_core::noise::robot_seed;
use convoy_core::{exact_step, Command, Follower, FollowerParams, Gains, Law, LawParams, LeaderObservation};
use convoy_ros::args::RosArgs;
use convoy_ros::msg::{OdomState, Odometry, Twist, TwistStamped};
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
    /// Also publish each command on /robotI/cmd_vel_stamped, stamped with the
    /// odometry sample it answers, so `convoy bench` can measure the loop.
    #[arg(long, hide = true)]
    pub stamped_cmd: bool,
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

/// The follower's last accepted sample of a robot's odometry.
#[derive(Debug, Default)]
struct Track {
    last: Option<OdomState>,
    non_finite: u64,
    backwards: u64,
}

impl Track {
    /// Takes a sample unless it is non-finite or older than the last one.
    fn accept(&mut self, what: &str, msg: &Odometry) -> bool {
        match msg.to_state() {
            Err(e) => {
                self.non_finite += 1;
                if self.non_finite == 1 || self.non_finite % 100 == 0 {
                    warn!("{what}: ignored non-finite odometry ({e}); {} so far", self.non_finite);
                }
                false
            }
            Ok(s) if self.last.is_some_and(|l| s.stamp_nanos < l.stamp_nanos) => {
                self.backwards += 1;
                if self.backwards == 1 || self.backwards % 100 == 0 {
                    warn!("{what}: ignored odometry whose stamp goes backwards; {} so far", self.backwards);
                }
                false
            }
            Ok(s) => {
                self.last = Some(s);
                true
            }
        }
    }
}

pub async fn run(args: FollowerArgs, ros_args: RosArgs) -> Result<()> {
    anyhow::ensure!(
        args.robot >= 1,
        "--robot: {} is out of range; allowed 1 or more (robot 0 is the leader)",
        args.robot
    );
    let (params, seed) = match &args.config {
        Some(path) => {
            let cfg = LaunchConfig::load(path)?;
            let p = cfg.followers.get(args.robot - 1).copied().with_context(|| {
                format!(
                    "--robot {}: {} has robots 1 to {} as followers",
                    args.robot,
                    path.display(),
                    cfg.followers.len()
                )
            })?;
            (p, cfg.seed)
        }
        None => (FollowerParams::new(LawParams::new(Law::VelocityPursuit, 0.5, Gains::DEFAULT)?), 0),
    };
    let mut settings = FollowerSettings::from_params(&params);
    for (name, value) in &ros_args.params {
        settings.set(name, value).map_err(|reason| anyhow::anyhow!("--ros-args -p {name}: {reason}"))?;
    }
    let params = settings.to_params().map_err(|e| anyhow::anyhow!(e))?;
    let shared = Arc::new(Shared { settings: Mutex::new(settings.clone()), version: AtomicU64::new(0) });

    let mut options = NodeOptions::new();
    for (name, value) in settings.to_ros() {
        options = options.declare_parameter(name, value);
    }
    let check = Arc::clone(&shared);
    let apply = Arc::clone(&shared);
    options = options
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
        }));

    let i = args.robot;
    let mut ros = start_node(&names::follower_node(i), options)?;
    let leader_sub = subscription::<Odometry>(&mut ros.node, &names::odom_topic(i - 1), "nav_msgs", "Odometry")?;
    let own_sub = subscription::<Odometry>(&mut ros.node, &names::odom_topic(i), "nav_msgs", "Odometry")?;
    let cmd_pub = publisher::<Twist>(&mut ros.node, &names::cmd_vel_topic(i), "geometry_msgs", "Twist")?;
    let stamped_pub = if args.stamped_cmd {
        Some(publisher::<TwistStamped>(
            &mut ros.node,
            &names::cmd_vel_stamped_topic(i),
            "geometry_msgs",
            "TwistStamped",
        )?)
    } else {
        None
    };
    let clock_sub = if args.sim_time { Some(super::clock_subscription(&mut ros.node)?) } else { None };
    let mut sim_now: Option<i64> = None;
    info!("robot {i} follows robot {} with {}, d = {} m", i - 1, params.law.law.name(), params.law.spacing_m);

    let mut follower = Follower::new(params, robot_seed(seed, i));
    let mut seen_version = 0;
    let mut stale_timeout_secs = settings.stale_timeout_secs;
    let mut leader = Track::default();
    let mut own = Track::default();
    let mut last_compute: Option<i64> = None;
    let mut stale = true;
    let mut law_failed = false;
    let leader_stream = leader_sub.async_stream();
    let own_stream = own_sub.async_stream();
    let clock_stream = futures::stream::iter(clock_sub.iter()).flat_map(|s| s.async_stream());
    futures::pin_mut!(leader_stream, own_stream, clock_stream);
    let shutdown = shutdown_signal().fuse();
    futures::pin_mut!(shutdown);

    let reason = loop {
        tokio::select! {
            why = &mut shutdown => break why?,
            Some(Ok((clock, _))) = clock_stream.next() => sim_now = Some(clock.clock.to_nanos()),
            Some(msg) = leader_stream.next() => if let Ok((odom, _)) = msg {
                leader.accept("leader odometry", &odom);
            },
            Some(msg) = own_stream.next() => {
                let Ok((odom, _)) = msg else { continue };
                if !own.accept("own odometry", &odom) {
                    continue;
                }
                let version = shared.version.load(Ordering::SeqCst);
                if version != seen_version {
                    seen_version = version;
                    let s = lock(&shared).clone();
                    stale_timeout_secs = s.stale_timeout_secs;
                    // Valid by construction: every change passed the validator.
                    if let Ok(p) = s.to_params() {
                        follower.set_params(p);
                        law_failed = false;
                    }
                }
                let now = if args.sim_time { sim_now.unwrap_or(odom.header.stamp.to_nanos()) } else { now_nanos(&ros.node) };
                let me = own.last.expect("just accepted");
                let command = match leader.last {
                    Some(l) if (now - l.stamp_nanos) as f64 * 1e-9 <= stale_timeout_secs => {
                        if stale {
                            info!("leader odometry {}; following", if last_compute.is_some() { "back" } else { "received" });
                            stale = false;
                        }
                        // Predict both robots from their stamps to now, so DDS
                        // latency does not become lag.
                        let ahead = |s: &OdomState| exact_step(&s.pose, s.twist, ((now - s.stamp_nanos).max(0)) as f64 * 1e-9);
                        let observed = LeaderObservation { pose: ahead(&l), v_mps: l.twist.v_mps, omega_radps: l.twist.omega_radps };
                        let dt = last_compute.map_or(0.0, |t| ((now - t).max(0)) as f64 * 1e-9).min(1.0);
                        last_compute = Some(now);
                        match follower.command(&ahead(&me), &observed, dt) {
                            Ok(out) => out.law.command,
                            Err(e) => {
                                if !law_failed {
                                    error!("law refused: {e}; commanding zero until a parameter changes");
                                    law_failed = true;
                                }
                                Command::STOP
                            }
                        }
                    }
                    _ => {
                        if !stale {
                            warn!("leader odometry stale (older than {stale_timeout_secs} s); commanding zero");
                            stale = true;
                        }
                        Command::STOP
                    }
                };
                let _ = cmd_pub.publish(Twist::from_command(command));
                if let Some(p) = &stamped_pub {
                    let _ = p.publish(TwistStamped { header: odom.header.clone(), twist: Twist::from_command(command) });
                }
            },
        }
    };
    let _ = cmd_pub.publish(Twist::from_command(Command::STOP));
    info!(
        "stopping ({reason}); ignored odometry: leader {} non-finite, {} backwards; own {} non-finite, {} backwards",
        leader.non_finite, leader.backwards, own.non_finite, own.backwards
    );
    ros.stop().await;
    Ok(())
}

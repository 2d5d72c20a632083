//! The launcher's monitor: a ROS node that subscribes to every robot's
//! odometry and cmd_vel and feeds them to the core's [`Pipeline`] (the one
//! `convoy analyze` runs): sample sets by stamp (or, for plants on clocks
//! that disagree, on the monitor's own clock), metrics with saturated
//! commands and gaps, the live status line and, with `--out`, a
//! trajectory.csv in the offline simulator's format.

use crate::nodes::{start_node, subscription, subscription_with, RosNode};
use anyhow::Result;
use convoy_config::LaunchConfig;
use convoy_core::{spacing_error_m, Pipeline, PipelineResult, RobotSample};
use convoy_ros::msg::{DiagnosticArray, Odometry, Twist};
use convoy_ros::names;
use ros2_client::{MessageInfo, NodeOptions, Subscription};
use std::io::Write;

/// The monitor's state.
pub struct Monitor {
    pub ros: RosNode,
    pub subs: Vec<Subscription<Odometry>>,
    pub cmd_subs: Vec<Subscription<Twist>>,
    /// `/diagnostics`, until the launcher has heard every follower follow
    /// (made with the others, before any node starts, so that every node
    /// discovers it as it discovers them); `None` where the launcher starts
    /// no leader, or where the monitor may not read it.
    pub diagnostics: Option<Subscription<DiagnosticArray>>,
    spacing_m: f64,
    /// Each follower's h, seconds (0 at constant distance).
    headways_secs: Vec<f64>,
    pipeline: Pipeline,
    odom_topics: Vec<String>,
    cmd_topics: Vec<String>,
    csv: Option<std::io::BufWriter<std::fs::File>>,
    /// The last complete sample: time since the first, and each follower's
    /// spacing error r − (d + h·v).
    pub latest: Option<(f64, Vec<f64>)>,
    /// Whether the move onto the monitor's clock was said.
    said_moved: bool,
    /// Samples received before this instant (wall clock, ns) are not the run's.
    from_nanos: i64,
}

impl Monitor {
    /// A monitor node named `name` (launchers on several computers each need
    /// their own); with `diagnostics`, it reads `/diagnostics` too, for the
    /// launcher's wait for the followers.
    pub fn new(cfg: &LaunchConfig, csv_path: Option<&std::path::Path>, name: &str, diagnostics: bool) -> Result<Self> {
        let n = cfg.robots();
        let mut ros = start_node(name, NodeOptions::new().start_parameter_services(false))?;
        ros.warn_unless_announced("the nodes it monitors");
        let mut subs = Vec::with_capacity(n);
        let mut cmd_subs = Vec::with_capacity(n);
        for i in 0..n {
            subs.push(subscription::<Odometry>(&mut ros.node, &names::odom_topic(i), "nav_msgs", "Odometry")?);
            cmd_subs.push(subscription::<Twist>(&mut ros.node, &names::cmd_vel_topic(i), "geometry_msgs", "Twist")?);
        }
        let diagnostics = match diagnostics.then(|| {
            subscription_with::<DiagnosticArray>(
                &mut ros.node,
                names::DIAGNOSTICS_TOPIC,
                "diagnostic_msgs",
                "DiagnosticArray",
                convoy_ros::qos::diagnostics(),
            )
        }) {
            None => None,
            Some(Ok(s)) => Some(s),
            Some(Err(e)) => {
                // A keystore made before the monitor read /diagnostics grants it none.
                tracing::warn!("{e:#}: the launcher takes the followers' commands as the sign that they follow");
                None
            }
        };
        let csv = match csv_path {
            None => None,
            Some(p) => {
                let mut w = std::io::BufWriter::new(std::fs::File::create(p)?);
                writeln!(w, "t,robot,x,y,theta,v,omega")?;
                Some(w)
            }
        };
        let mc = cfg.metrics_config();
        let limits = std::iter::once(cfg.leader_limits).chain(cfg.followers.iter().map(|f| f.limits)).collect();
        Ok(Self {
            ros,
            subs,
            cmd_subs,
            diagnostics,
            spacing_m: cfg.spacing_m,
            headways_secs: mc.headways_secs.clone(),
            // A set whose last sample is 50 stamps late was lost.
            pipeline: Pipeline::new(mc, limits, cfg.rate_hz, 50),
            odom_topics: (0..n).map(names::odom_topic).collect(),
            cmd_topics: (0..n).map(names::cmd_vel_topic).collect(),
            csv,
            latest: None,
            said_moved: false,
            from_nanos: i64::MIN,
        })
    }

    /// Starts the run now: samples received before (while the followers
    /// started, the convoy at rest) are left out of its sets, its metrics and
    /// its trajectory.csv, whose time then starts with the leader's script,
    /// as the offline simulator's does.
    pub fn start_now(&mut self) {
        self.from_nanos = crate::nodes::wall_nanos();
    }

    /// When a sample arrived: the time RustDDS received it (wall clock), so
    /// that a monitor falling behind its queue does not look like clocks
    /// that disagree; now, if DDS gave none.
    fn received_nanos(info: &MessageInfo) -> i64 {
        info.received_timestamp().map_or_else(crate::nodes::wall_nanos, |t| t.to_nanos())
    }

    /// Takes robot `i`'s odometry; emits every sample set that is complete.
    pub fn take(&mut self, i: usize, odom: &Odometry, info: &MessageInfo) -> Result<()> {
        let at = Self::received_nanos(info);
        if at < self.from_nanos {
            return Ok(());
        }
        self.pipeline.heard(&self.odom_topics[i], at);
        // Robots whose odometry one DDS participant writes (one plant) are
        // stamped on one clock.
        self.pipeline.source(i, convoy_ros::writer_participant(info));
        let Ok(state) = odom.to_state() else { return Ok(()) };
        let sample = RobotSample { pose: state.pose, command: state.twist, saturated: false };
        let (csv, latest, spacing_m, headways) = (&mut self.csv, &mut self.latest, self.spacing_m, &self.headways_secs);
        let mut written = Ok(());
        self.pipeline.odometry_received(i, state.stamp_nanos, at, sample, |t, set| {
            if let Some(w) = csv {
                for (i, s) in set.iter().enumerate() {
                    if written.is_ok() {
                        written = writeln!(
                            w,
                            "{t:.6},{i},{},{},{},{},{}",
                            s.pose.x_m, s.pose.y_m, s.pose.theta_rad, s.command.v_mps, s.command.omega_radps
                        );
                    }
                }
            }
            let error = |(w, h): (&[RobotSample], &f64)| {
                spacing_error_m(w[1].pose.distance_to(&w[0].pose), spacing_m, *h, w[1].command.v_mps)
            };
            *latest = Some((t, set.windows(2).zip(headways).map(error).collect()));
        });
        Ok(written?)
    }

    /// What the monitor has to say, once: that it moved from grouping by
    /// stamp onto its own clock (the robots' clocks drifted apart).
    pub fn news(&mut self) -> Option<String> {
        let moved = self.pipeline.moved_onto_receivers_clock().filter(|_| !self.said_moved)?;
        self.said_moved = true;
        Some(moved_line(&moved, "the monitor's"))
    }

    /// Takes a command sent to robot `i` (for the saturation count).
    pub fn command(&mut self, i: usize, twist: &Twist, info: &MessageInfo) {
        let at = Self::received_nanos(info);
        if at < self.from_nanos {
            return;
        }
        self.pipeline.heard(&self.cmd_topics[i], at);
        if let Ok(c) = twist.to_command() {
            self.pipeline.command(i, c);
        }
    }

    /// The metrics, string stability and gaps so far.
    pub fn finish(&mut self) -> Result<PipelineResult> {
        // Samples still held while the pipeline decides how to group them
        // (a run too short to decide) are grouped but not written.
        self.pipeline.flush(|_, _| {});
        if let Some(w) = &mut self.csv {
            w.flush()?;
        }
        Ok(self.pipeline.finish())
    }
}

/// What a pipeline's move onto `whose` clock means, in one line.
pub fn moved_line(moved: &convoy_core::Moved, whose: &str) -> String {
    format!(
        "the robots' clocks disagree by {:.2} ms at t = {:.1} s: sample sets are grouped on {whose} clock from here \
         (each robot's offset estimated), no longer by stamp",
        moved.spread_secs * 1e3,
        moved.at_secs
    )
}

/// The status line: time and each follower's spacing error.
pub fn status_line(latest: Option<&(f64, Vec<f64>)>) -> String {
    match latest {
        None => "waiting for odometry from the plant".into(),
        Some((t, errors)) => {
            let parts: Vec<String> = errors.iter().enumerate().map(|(i, e)| format!("R{} {:+.3}", i + 1, e)).collect();
            format!("t = {t:6.1} s | spacing error (m): {}", parts.join("  "))
        }
    }
}

//! The launcher's monitor: a ROS node that takes every robot's pose from
//! the plant's `/tf` and the plants' reports on `/diagnostics`, and feeds
//! them to the core's [`Pipeline`] (the one `convoy analyze` runs): sample
//! sets by stamp (or, for plants on clocks that disagree, on the monitor's
//! own clock), metrics with saturated commands and gaps, the live status
//! line and, with `--out`, a trajectory.csv in the offline simulator's format.
//!
//! **Why no `cmd_vel` readers.** It read every robot's commands for one
//! count, the saturated ones: at 100 robots and 100 Hz, 10,000 samples a
//! second, most of its cost. Each plant counts what its limits clamped, step
//! by step as the offline simulator counts, and says so once a second on
//! `/diagnostics` (`saturated_commands`); the monitor takes that.
//!
//! **Why `/tf` and not odometry.** The plant writes, each step, every robot's
//! odometry (one sample per robot) and `/tf` (one message with every robot's
//! frame). At 100 robots and 100 Hz a monitor on odometry takes 10,000
//! samples a second and makes the plant send 10,000 more; on `/tf` it takes
//! 100 messages, whatever the number of robots (with a plant per robot, one
//! message per plant per step, as many as odometry). A frame carries no velocity:
//! the monitor recovers the one the plant applied over the step from the
//! robot's pose before and after it ([`command_between`], the exact inverse
//! of the plant's integration), which is what that step's odometry carries.
//! A robot's pose whose step before was lost, or that no constant command
//! explains (a reset), gives no sample: its set is incomplete, as for a lost
//! odometry sample.

use crate::nodes::{start_node, subscription_with, RosNode};
use anyhow::Result;
use convoy_config::LaunchConfig;
use convoy_core::{command_between, spacing_error_m, Pipeline, PipelineResult, Pose, RobotSample};
use convoy_ros::msg::{DiagnosticArray, TfMessage, TransformStamped};
use convoy_ros::names;
use ros2_client::{MessageInfo, NodeOptions, Subscription};
use std::io::Write;

/// How far a robot's pose may be from where a constant command over one
/// step would put it, metres (the plant's exact integration is exact to
/// rounding, some 1e-13 m; a reset moves a robot metres).
const ONE_STEP_TOLERANCE_M: f64 = 1e-6;

/// How far apart two stamps one step apart may be from the period, ns
/// (the plant stamps on a grid rounded to the nanosecond).
const ONE_STEP_STAMP_TOLERANCE_NANOS: i64 = 1_000;

/// The monitor's state.
pub struct Monitor {
    pub ros: RosNode,
    /// `/tf`, where the plant writes every robot's frame each step (taken
    /// by the launcher's loop, which hands each message to [`Monitor::take_tf`]).
    pub tf: Option<Subscription<TfMessage>>,
    /// `/diagnostics`: the followers' reports (the launcher waits for every
    /// one to follow) and the plants' (each robot's saturated commands),
    /// made with the others, before any node starts, so that every node
    /// discovers it as it discovers them; `None` where the monitor may not
    /// read it (taken by the launcher's loop, which hands each message to
    /// [`Monitor::take_diagnostics`]).
    pub diagnostics: Option<Subscription<DiagnosticArray>>,
    /// Each robot's saturated commands as its plant counts them, since the run started.
    saturated: Vec<SaturatedCount>,
    spacing_m: f64,
    /// Each follower's h, seconds (0 at constant distance).
    headways_secs: Vec<f64>,
    pipeline: Pipeline,
    /// What a robot's silence on `/tf` is called among the gaps: `/tf robotI/base_link`.
    frame_topics: Vec<String>,
    /// Each robot's last pose on `/tf` and its stamp (ns): where its next step starts.
    last_pose: Vec<Option<(i64, Pose)>>,
    period_nanos: i64,
    /// The plant's step, seconds: `1 / rate_hz`, as its integration takes it.
    dt_secs: f64,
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
    /// A monitor node named `name` (launchers on several computers each need their own).
    pub fn new(cfg: &LaunchConfig, csv_path: Option<&std::path::Path>, name: &str) -> Result<Self> {
        let n = cfg.robots();
        let mut ros = start_node(name, NodeOptions::new().start_parameter_services(false))?;
        ros.warn_unless_announced("the nodes it monitors");
        // Best effort, as the control path's readers: a lost step is a lost
        // sample set, and a reader that never acknowledges costs the plant
        // no heartbeats and acknowledgements.
        let tf = subscription_with::<TfMessage>(
            &mut ros.node,
            names::TF_TOPIC,
            "tf2_msgs",
            "TFMessage",
            convoy_ros::qos::control_subscription(),
        )?;
        let diagnostics = match subscription_with::<DiagnosticArray>(
            &mut ros.node,
            names::DIAGNOSTICS_TOPIC,
            "diagnostic_msgs",
            "DiagnosticArray",
            convoy_ros::qos::diagnostics(),
        ) {
            Ok(s) => Some(s),
            Err(e) => {
                // A keystore made before the monitor read /diagnostics grants it none.
                tracing::warn!(
                    "{e:#}: the launcher starts the leader after {} s, and the metrics count no saturated commands",
                    super::FOLLOWERS_WAIT.as_secs()
                );
                None
            }
        };
        let csv = match csv_path {
            None => None,
            Some(p) => {
                let mut w = std::io::BufWriter::new(std::fs::File::create(p)?);
                convoy_report::trajectory_csv::write_header(&mut w)?;
                Some(w)
            }
        };
        let mc = cfg.metrics_config();
        let limits = cfg.limits();
        Ok(Self {
            ros,
            tf: Some(tf),
            diagnostics,
            saturated: vec![SaturatedCount::default(); n],
            spacing_m: cfg.spacing_m,
            headways_secs: mc.headways_secs.clone(),
            // A set whose last sample is 50 stamps late was lost.
            pipeline: Pipeline::new(mc, limits, cfg.rate_hz, 50),
            frame_topics: (0..n).map(|i| format!("{} {}", names::TF_TOPIC, names::base_frame(i))).collect(),
            last_pose: vec![None; n],
            period_nanos: (1e9 / cfg.rate_hz).round() as i64,
            dt_secs: 1.0 / cfg.rate_hz,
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

    /// The robot a frame of `/tf` is the pose of: `odom` → `robotI/base_link`, I a robot of the convoy.
    fn robot_of(&self, t: &TransformStamped) -> Option<usize> {
        if t.header.frame_id != names::ODOM_FRAME {
            return None;
        }
        let i = names::base_frame_robot(&t.child_frame_id)?;
        (i < self.last_pose.len()).then_some(i)
    }

    /// Takes a `/tf` message: each robot frame in it whose step before is
    /// known gives that robot's sample (its pose, and the velocity that
    /// moved it there); emits every sample set that is complete.
    pub fn take_tf(&mut self, tf: &TfMessage, info: &MessageInfo) -> Result<()> {
        let at = Self::received_nanos(info);
        // Robots whose frames one DDS participant writes (one plant) are
        // stamped on one clock.
        let source = convoy_ros::writer_participant(info);
        for t in &tf.transforms {
            let Some(i) = self.robot_of(t) else { continue };
            let stamp = t.header.stamp.to_nanos();
            let (p, q) = (&t.transform.translation, &t.transform.rotation);
            let pose = Pose::new(p.x, p.y, q.yaw_rad());
            // Kept before the run starts too: its first step needs the pose before it.
            let before = self.last_pose[i].replace((stamp, pose));
            if at < self.from_nanos {
                continue;
            }
            self.pipeline.heard(&self.frame_topics[i], at);
            self.pipeline.source(i, source);
            let one_step =
                |&(s, _): &(i64, Pose)| (stamp - s - self.period_nanos).abs() <= ONE_STEP_STAMP_TOLERANCE_NANOS;
            let Some(command) = before
                .filter(one_step)
                .and_then(|(_, from)| command_between(&from, &pose, self.dt_secs, ONE_STEP_TOLERANCE_M))
            else {
                continue;
            };
            self.sample(i, stamp, at, RobotSample { pose, command, saturated: false })?;
        }
        Ok(())
    }

    /// Hands robot `i`'s sample to the pipeline; writes and shows every set it completes.
    fn sample(&mut self, i: usize, stamp_nanos: i64, at: i64, sample: RobotSample) -> Result<()> {
        let (csv, latest, spacing_m, headways) = (&mut self.csv, &mut self.latest, self.spacing_m, &self.headways_secs);
        let mut written = Ok(());
        self.pipeline.odometry_received(i, stamp_nanos, at, sample, |t, set| {
            if let Some(w) = csv.as_mut().filter(|_| written.is_ok()) {
                written = convoy_report::trajectory_csv::write_set(w, t, set);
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
        Some(moved.describe("the monitor's"))
    }

    /// Takes a `/diagnostics` message: each plant's count of a robot's
    /// saturated commands.
    pub fn take_diagnostics(&mut self, array: &DiagnosticArray, info: &MessageInfo) {
        let started = Self::received_nanos(info) >= self.from_nanos;
        for status in &array.status {
            let Some(i) = names::plant_robot_status_robot(&status.name).filter(|&i| i < self.saturated.len()) else {
                continue;
            };
            let count = status.values.iter().find(|kv| kv.key == "saturated_commands");
            if let Some(count) = count.and_then(|kv| kv.value.parse::<u64>().ok()) {
                self.saturated[i].reported(count, started);
            }
        }
    }

    /// The metrics, string stability and gaps so far.
    pub fn finish(&mut self) -> Result<PipelineResult> {
        // Samples still held while the pipeline decides how to group them
        // (a run too short to decide) are grouped but not written.
        self.pipeline.flush(|_, _| {});
        for (i, count) in self.saturated.iter().enumerate() {
            self.pipeline.saturated_commands(i, count.total);
        }
        if let Some(w) = &mut self.csv {
            w.flush()?;
        }
        Ok(self.pipeline.finish())
    }
}

/// A robot's saturated commands since the run started, from its plant's
/// running count (which starts again at 0 when the plant does).
#[derive(Debug, Clone, Copy, Default)]
struct SaturatedCount {
    /// The plant's last count.
    last: Option<u64>,
    total: u64,
}

impl SaturatedCount {
    /// The plant reported `count`; what it counted since its last report is
    /// the run's once it has `started`.
    fn reported(&mut self, count: u64, started: bool) {
        let new = match self.last {
            Some(last) if count >= last => count - last,
            // A plant started again counts from 0; and a plant heard for the
            // first time within the run counted it all in the run.
            _ => count,
        };
        if started {
            self.total += new;
        }
        self.last = Some(count);
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plants_running_count_gives_the_runs_saturated_commands_across_a_restart() {
        let mut c = SaturatedCount::default();
        c.reported(5, false);
        c.reported(7, false);
        assert_eq!(c.total, 0, "before the run starts nothing counts");
        c.reported(10, true);
        assert_eq!(c.total, 3);
        // The plant started again: it counts from 0.
        c.reported(2, true);
        c.reported(4, true);
        assert_eq!(c.total, 7);
        // A plant first heard within the run counted it all in the run.
        let mut late = SaturatedCount::default();
        late.reported(6, true);
        assert_eq!(late.total, 6);
    }
}

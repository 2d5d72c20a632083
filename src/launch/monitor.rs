//! The launcher's monitor: a ROS node that subscribes to every robot's
//! odometry, groups the samples the plant stamped together, and feeds the
//! core's metrics, the live status line and, with `--out`, a trajectory.csv
//! in the offline simulator's format.

use crate::nodes::{start_node, subscription, RosNode};
use anyhow::Result;
use convoy_config::LaunchConfig;
use convoy_core::{metrics_config, FollowerMetrics, MetricsAccumulator, RobotSample, Unwrapper};
use convoy_ros::msg::Odometry;
use convoy_ros::names;
use ros2_client::{NodeOptions, Subscription};
use std::collections::BTreeMap;
use std::io::Write;

/// The monitor's state.
pub struct Monitor {
    pub ros: RosNode,
    pub subs: Vec<Subscription<Odometry>>,
    n: usize,
    spacing_m: f64,
    pending: BTreeMap<i64, Vec<Option<RobotSample>>>,
    first_stamp: Option<i64>,
    unwrap: Vec<Unwrapper>,
    metrics: MetricsAccumulator,
    csv: Option<std::io::BufWriter<std::fs::File>>,
    /// The last complete sample: time since the first, and r − d per follower.
    pub latest: Option<(f64, Vec<f64>)>,
    /// Complete samples seen.
    pub samples: u64,
}

impl Monitor {
    pub fn new(cfg: &LaunchConfig, csv_path: Option<&std::path::Path>) -> Result<Self> {
        let n = cfg.robots();
        let mut ros = start_node(names::MONITOR_NODE, NodeOptions::new().start_parameter_services(false))?;
        let mut subs = Vec::with_capacity(n);
        for i in 0..n {
            subs.push(subscription::<Odometry>(&mut ros.node, &names::odom_topic(i), "nav_msgs", "Odometry")?);
        }
        let csv = match csv_path {
            None => None,
            Some(p) => {
                let mut w = std::io::BufWriter::new(std::fs::File::create(p)?);
                writeln!(w, "t,robot,x,y,theta,v,omega")?;
                Some(w)
            }
        };
        let mc = metrics_config(cfg.leader.as_ref(), &cfg.followers, &cfg.initial, cfg.spacing_m, cfg.transient_secs);
        Ok(Self {
            ros,
            subs,
            n,
            spacing_m: cfg.spacing_m,
            pending: BTreeMap::new(),
            first_stamp: None,
            unwrap: vec![Unwrapper::new(); n],
            metrics: MetricsAccumulator::new(mc),
            csv,
            latest: None,
            samples: 0,
        })
    }

    /// Takes robot `i`'s odometry; emits every sample set that is complete.
    pub fn take(&mut self, i: usize, odom: &Odometry) -> Result<()> {
        let Ok(state) = odom.to_state() else { return Ok(()) };
        let slot = self.pending.entry(state.stamp_nanos).or_insert_with(|| vec![None; self.n]);
        slot[i] = Some(RobotSample { pose: state.pose, command: state.twist, saturated: false });
        while let Some(entry) = self.pending.first_entry() {
            if entry.get().iter().all(Option::is_some) {
                let (stamp, set) = entry.remove_entry();
                self.emit(stamp, set.into_iter().flatten().collect())?;
            } else if self.pending.len() > 50 {
                // A set that never completes (a lost sample) is dropped.
                self.pending.pop_first();
            } else {
                break;
            }
        }
        Ok(())
    }

    fn emit(&mut self, stamp: i64, mut set: Vec<RobotSample>) -> Result<()> {
        let t0 = *self.first_stamp.get_or_insert(stamp);
        let t = (stamp - t0) as f64 * 1e-9;
        for (s, u) in set.iter_mut().zip(&mut self.unwrap) {
            s.pose.theta_rad = u.update(s.pose.theta_rad);
        }
        if let Some(w) = &mut self.csv {
            for (i, s) in set.iter().enumerate() {
                writeln!(
                    w,
                    "{t:.6},{i},{},{},{},{},{}",
                    s.pose.x_m, s.pose.y_m, s.pose.theta_rad, s.command.v_mps, s.command.omega_radps
                )?;
            }
        }
        self.metrics.push(t, &set);
        let errors = set.windows(2).map(|w| w[1].pose.distance_to(&w[0].pose) - self.spacing_m).collect();
        self.latest = Some((t, errors));
        self.samples += 1;
        Ok(())
    }

    /// The per-follower metrics so far.
    pub fn finish(&mut self) -> Result<Vec<FollowerMetrics>> {
        if let Some(w) = &mut self.csv {
            w.flush()?;
        }
        Ok(self.metrics.finish())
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

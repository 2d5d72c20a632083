//! From odometry to metrics, one pipeline for every consumer: the launcher's
//! live monitor and `convoy analyze` of a bag or a trajectory.csv (and so
//! every test that checks their metrics).
//! It groups samples by the plant's stamp (the plant stamps every robot of
//! one step alike), keeps only complete sets (every robot present), unwraps
//! each heading, feeds the metrics, counts the commands the robots' limits
//! clamp, and notes the gaps in each topic.

use crate::angle::Unwrapper;
use crate::metrics::{FollowerMetrics, Gap, MetricsAccumulator, MetricsConfig, RobotSample, StringStability};
use crate::unicycle::{Command, Limits};
use std::collections::BTreeMap;

/// What the pipeline found, at the end.
#[derive(Debug, Clone, PartialEq)]
pub struct PipelineResult {
    /// Per follower, R₁ first, with saturation and gaps.
    pub followers: Vec<FollowerMetrics>,
    /// String stability over the metrics window.
    pub string_stability: StringStability,
    /// Every topic's gaps, in topic order.
    pub gaps: Vec<Gap>,
    /// Complete sets taken.
    pub sets: u64,
    /// Sets that never completed (a lost sample) and were dropped.
    pub dropped: u64,
    /// The time the sets span, seconds.
    pub span_secs: f64,
}

/// The pipeline's state.
#[derive(Debug, Clone)]
pub struct Pipeline {
    n: usize,
    window: usize,
    pending: BTreeMap<i64, Vec<Option<RobotSample>>>,
    first_key: Option<i64>,
    last_t_secs: f64,
    unwrap: Vec<Unwrapper>,
    metrics: MetricsAccumulator,
    limits: Vec<Limits>,
    dt_secs: f64,
    applied: Vec<Command>,
    saturated: Vec<u64>,
    commands_seen: bool,
    gap_limit_nanos: i64,
    start_nanos: Option<i64>,
    last_heard: BTreeMap<String, i64>,
    gaps: Vec<Gap>,
    sets: u64,
    dropped: u64,
}

impl Pipeline {
    /// A pipeline for the convoy `config` describes, whose robots have
    /// `limits` (leader first) at a plant of `rate_hz`. Sets wait for their
    /// last robot while fewer than `window` newer stamps are pending.
    pub fn new(config: MetricsConfig, limits: Vec<Limits>, rate_hz: f64, window: usize) -> Self {
        let n = config.initial.len();
        Self {
            n,
            window: window.max(1),
            pending: BTreeMap::new(),
            first_key: None,
            last_t_secs: 0.0,
            unwrap: vec![Unwrapper::new(); n],
            metrics: MetricsAccumulator::new(config),
            limits,
            dt_secs: 1.0 / rate_hz,
            applied: vec![Command::STOP; n],
            saturated: vec![0; n],
            commands_seen: false,
            gap_limit_nanos: (5.0 / rate_hz * 1e9) as i64,
            start_nanos: None,
            last_heard: BTreeMap::new(),
            gaps: Vec::new(),
            sets: 0,
            dropped: 0,
        }
    }

    /// Takes robot `robot`'s state stamped `stamp_nanos`; calls `on_set`
    /// with the time (seconds from the first set) and every robot's sample
    /// (heading unwrapped) for each set this completes, in stamp order.
    pub fn odometry(
        &mut self,
        robot: usize,
        stamp_nanos: i64,
        sample: RobotSample,
        mut on_set: impl FnMut(f64, &[RobotSample]),
    ) {
        if robot >= self.n || !sample.pose.is_finite() || !sample.command.is_finite() {
            return;
        }
        self.applied[robot] = sample.command;
        let n = self.n;
        self.pending.entry(stamp_nanos).or_insert_with(|| vec![None; n])[robot] = Some(sample);
        while let Some(entry) = self.pending.first_entry() {
            if entry.get().iter().all(Option::is_some) {
                let (stamp, set) = entry.remove_entry();
                let mut set: Vec<RobotSample> = set.into_iter().flatten().collect();
                self.emit(stamp, &mut set);
                on_set(self.last_t_secs, &set);
            } else if self.pending.len() > self.window {
                self.pending.pop_first();
                self.dropped += 1;
            } else {
                break;
            }
        }
    }

    fn emit(&mut self, stamp: i64, set: &mut [RobotSample]) {
        let t0 = *self.first_key.get_or_insert(stamp);
        let t = (stamp - t0) as f64 * 1e-9;
        for (s, u) in set.iter_mut().zip(&mut self.unwrap) {
            s.pose.theta_rad = u.update(s.pose.theta_rad);
        }
        self.metrics.push(t, set);
        self.last_t_secs = t;
        self.sets += 1;
    }

    /// Takes a command sent to `robot`: counted as saturated when its limits
    /// clamp it against the velocity the robot last reported.
    pub fn command(&mut self, robot: usize, command: Command) {
        if robot >= self.n || !command.is_finite() {
            return;
        }
        self.commands_seen = true;
        self.saturated[robot] += u64::from(self.limits[robot].saturate(command, self.applied[robot], self.dt_secs).1);
    }

    /// Notes that `topic` delivered something at `time_nanos` (a receive or
    /// log time); a silence longer than five plant periods is a gap.
    pub fn heard(&mut self, topic: &str, time_nanos: i64) {
        let start = *self.start_nanos.get_or_insert(time_nanos);
        match self.last_heard.get_mut(topic) {
            Some(last) => {
                if time_nanos - *last > self.gap_limit_nanos {
                    self.gaps.push(Gap {
                        topic: topic.to_owned(),
                        start_secs: (*last - start) as f64 * 1e-9,
                        duration_secs: (time_nanos - *last) as f64 * 1e-9,
                    });
                }
                *last = time_nanos;
            }
            None => {
                self.last_heard.insert(topic.to_owned(), time_nanos);
            }
        }
    }

    /// Complete sets so far.
    pub fn sets(&self) -> u64 {
        self.sets
    }

    /// The metrics, string stability and gaps of everything taken.
    pub fn finish(&self) -> PipelineResult {
        let mut followers = self.metrics.finish();
        let mut gaps = self.gaps.clone();
        gaps.sort_by(|a, b| a.topic.cmp(&b.topic).then(a.start_secs.total_cmp(&b.start_secs)));
        for m in &mut followers {
            if self.commands_seen {
                m.saturated_commands = self.saturated[m.robot];
            }
            let mine = gaps.iter().filter(|g| topic_robot(&g.topic) == Some(m.robot));
            for g in mine {
                m.gaps += 1;
                m.gap_secs += g.duration_secs;
            }
        }
        PipelineResult {
            string_stability: StringStability::of(&followers),
            followers,
            gaps,
            sets: self.sets,
            dropped: self.dropped + self.pending.len() as u64,
            span_secs: self.last_t_secs,
        }
    }
}

/// The robot a topic such as `/robot3/odom` belongs to.
pub fn topic_robot(topic: &str) -> Option<usize> {
    topic.strip_prefix("/robot")?.split('/').next()?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::unicycle::Pose;

    fn config(n: usize) -> MetricsConfig {
        MetricsConfig {
            spacing_m: 1.0,
            transient_secs: 0.0,
            leader_circle: None,
            pursuit_deviations_rad: vec![Some(0.0); n - 1],
            law_names: vec!["velocity_pursuit"; n - 1],
            initial: crate::sim::initial_line(&Pose::new(0.0, 0.0, 0.0), 1.0, n),
        }
    }

    fn at(x_m: f64, theta_rad: f64) -> RobotSample {
        RobotSample { pose: Pose::new(x_m, 0.0, theta_rad), command: Command::new(1.0, 0.0), saturated: false }
    }

    #[test]
    fn groups_by_stamp_keeps_complete_sets_and_unwraps_headings() {
        let mut p = Pipeline::new(config(2), vec![Limits::UNLIMITED; 2], 100.0, 3);
        let mut sets = Vec::new();
        let mut take = |t: f64, s: &[RobotSample]| sets.push((t, s.to_vec()));
        p.odometry(1, 0, at(-1.0, 3.1), &mut take);
        p.odometry(0, 0, at(0.0, 3.1), &mut take);
        // Robot 1's sample of stamp 10 ms is lost; the set is dropped once
        // more than three newer stamps wait.
        p.odometry(0, 10_000_000, at(0.01, -3.1), &mut take);
        for k in 2..6 {
            let ns = k * 10_000_000;
            p.odometry(0, ns, at(0.01 * k as f64, -3.1), &mut take);
            p.odometry(1, ns, at(0.01 * k as f64 - 1.2, -3.1), &mut take);
        }
        let r = p.finish();
        assert_eq!(sets.len(), 5);
        assert_eq!(r.dropped, 1);
        assert_eq!(sets[1].0, 0.02);
        // −3.1 after 3.1 is a turn of 0.083 rad, not of 6.2.
        assert!((sets[1].1[0].pose.theta_rad - (2.0 * std::f64::consts::PI - 3.1)).abs() < 1e-12);
        assert!((r.followers[0].spacing_error_max_m - 0.2).abs() < 1e-9);
    }

    #[test]
    fn counts_saturated_commands_and_gaps() {
        let limits = vec![Limits::UNLIMITED, Limits { v_max_mps: 0.5, ..Limits::UNLIMITED }];
        let mut p = Pipeline::new(config(2), limits, 100.0, 10);
        p.odometry(1, 0, at(-1.0, 0.0), |_, _| {});
        p.command(1, Command::new(2.0, 0.0));
        p.command(1, Command::new(0.4, 0.0));
        for (k, t) in [0, 10, 20, 200, 210].into_iter().enumerate() {
            p.heard("/robot1/odom", t * 1_000_000);
            p.heard("/robot0/odom", k as i64 * 10_000_000);
        }
        let r = p.finish();
        assert_eq!(r.followers[0].saturated_commands, 1);
        assert_eq!(r.gaps.len(), 1);
        assert_eq!(r.followers[0].gaps, 1);
        assert!((r.followers[0].gap_secs - 0.18).abs() < 1e-12);
    }
}

//! From odometry to metrics, one pipeline for every consumer: the launcher's
//! live monitor and `convoy analyze` of a bag or a trajectory.csv (and so
//! every test that checks their metrics).
//! It groups samples by the plant's stamp (the plant stamps every robot of
//! one step alike), keeps only complete sets (every robot present), unwraps
//! each heading, feeds the metrics, counts the commands the robots' limits
//! clamp, and notes the gaps in each topic.
//!
//! Robots stamped by different plants on clocks that disagree (a plant per
//! robot) cannot be grouped by stamp. Given each sample's receive time
//! ([`Pipeline::odometry_received`]), the pipeline looks at the first samples:
//! if the robots share stamps and their clocks agree to within
//! [`SAME_CLOCK_SECS`], it groups by stamp as before; otherwise it puts every
//! robot on the receiver's clock (each source's offset estimated by
//! [`ClockOffset`], the way followers do) and predicts each sample to the
//! nearest step of the plant's period on that clock, so sets line up in time.
//! Robots whose samples come from one source ([`Pipeline::source`]: one
//! plant's DDS participant) share its clock and are not compared with each
//! other: a plant sends its robots one after the other, and at N = 100 on a
//! busy machine the last one's samples arrive milliseconds after the first's.
//! While it groups by stamp it keeps estimating every robot's offset: plants
//! whose clocks agreed at first but drift apart (any two crystals do, by
//! tens of ppm) are moved onto the receiver's clock once they disagree by
//! more than [`SAME_CLOCK_SECS`], before the pairing of stamps that no longer
//! mean the same instant shows up as spacing error.

use crate::angle::Unwrapper;
use crate::clock_offset::{ClockOffset, OffsetSettings};
use crate::metrics::{FollowerMetrics, Gap, MetricsAccumulator, MetricsConfig, RobotSample, StringStability};
use crate::unicycle::exact_step;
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

/// Clocks of robots whose stamps are grouped as they are must agree to this, seconds.
pub const SAME_CLOCK_SECS: f64 = 1e-3;

/// Samples per robot the pipeline looks at before it decides how to group.
const DECIDE_AFTER: usize = 20;

/// What the pipeline holds while it decides how to group: every input in
/// order, so that commands count against the velocities they followed.
#[derive(Debug, Clone)]
enum Held {
    /// Robot, stamp, receive time, sample.
    Odometry(usize, i64, i64, RobotSample),
    /// Robot, command.
    Command(usize, Command),
}

/// How samples with receive times are grouped.
#[derive(Debug, Clone)]
enum Alignment {
    /// Not decided yet: the first inputs, held, and how many samples of each robot.
    Undecided(Vec<Held>, Vec<usize>),
    /// By stamp, as they are, while every robot's clock (still estimated) agrees.
    Stamp(Vec<ClockOffset>),
    /// On the receiver's clock.
    Receive(Vec<ClockOffset>),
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
    alignment: Alignment,
    period_nanos: i64,
    moved: Option<Moved>,
    /// Each robot's source where the receiver knows it (the DDS writer's
    /// participant): robots of one source are stamped on one clock.
    sources: Vec<Option<u128>>,
    /// Whether each robot stands for its clock: no robot before it has its source.
    own_clock: Vec<bool>,
}

/// When a pipeline that grouped by stamp moved onto the receiver's clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moved {
    /// The sets' time then, seconds.
    pub at_secs: f64,
    /// How far apart the robots' clock estimates were, seconds.
    pub spread_secs: f64,
}

impl Moved {
    /// What the move means, in one line, for a reader whose clock the sets
    /// are now grouped on (`whose`: "the monitor's", "the bag's log").
    pub fn describe(&self, whose: &str) -> String {
        format!(
            "the robots' clocks disagree by {:.2} ms at t = {:.1} s: sample sets are grouped on {whose} clock from \
             here (each robot's offset estimated), no longer by stamp",
            self.spread_secs * 1e3,
            self.at_secs
        )
    }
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
            alignment: Alignment::Undecided(Vec::new(), vec![0; n]),
            period_nanos: ((1e9 / rate_hz).round() as i64).max(1),
            moved: None,
            sources: vec![None; n],
            own_clock: vec![true; n],
        }
    }

    /// Says where `robot`'s samples come from (its odometry writer's DDS
    /// participant, as the receiver sees it). Robots of one source share
    /// one clock, so only robots of different sources are compared to decide
    /// whether clocks disagree: one plant sends its robots one after the
    /// other, and at N = 100 on a busy machine its last robot's samples
    /// arrive milliseconds after its first's, which is not a second clock.
    pub fn source(&mut self, robot: usize, source: u128) {
        let Some(s) = self.sources.get_mut(robot) else { return };
        if *s == Some(source) {
            return;
        }
        *s = Some(source);
        let sources = &self.sources;
        self.own_clock = (0..self.n).map(|r| sources[r].is_none_or(|s| !sources[..r].contains(&Some(s)))).collect();
    }

    /// Whether samples are put on the receiver's clock (`Some(true)`),
    /// grouped by stamp (`Some(false)`), or not decided yet.
    pub fn aligns_on_receive(&self) -> Option<bool> {
        match self.alignment {
            Alignment::Undecided(..) => None,
            Alignment::Stamp(_) => Some(false),
            Alignment::Receive(_) => Some(true),
        }
    }

    /// When and why the pipeline moved from grouping by stamp onto the
    /// receiver's clock, if it did.
    pub fn moved_onto_receivers_clock(&self) -> Option<Moved> {
        self.moved
    }

    /// Takes robot `robot`'s state stamped `stamp_nanos` (its plant's clock)
    /// and received at `received_nanos` (the receiver's clock, one for every
    /// robot: a monitor's, or a bag's log time); see the module's notes.
    pub fn odometry_received(
        &mut self,
        robot: usize,
        stamp_nanos: i64,
        received_nanos: i64,
        sample: RobotSample,
        mut on_set: impl FnMut(f64, &[RobotSample]),
    ) {
        self.received_dyn(robot, stamp_nanos, received_nanos, sample, &mut on_set);
    }

    fn received_dyn(
        &mut self,
        robot: usize,
        stamp_nanos: i64,
        received_nanos: i64,
        sample: RobotSample,
        on_set: &mut dyn FnMut(f64, &[RobotSample]),
    ) {
        let clocks = match &mut self.alignment {
            Alignment::Undecided(held, count) => {
                held.push(Held::Odometry(robot, stamp_nanos, received_nanos, sample));
                if let Some(c) = count.get_mut(robot) {
                    *c += 1;
                }
                if count.iter().all(|&c| c >= DECIDE_AFTER) || held.len() >= 100 * DECIDE_AFTER * self.n {
                    self.flush_dyn(on_set);
                }
                return;
            }
            Alignment::Stamp(clocks) | Alignment::Receive(clocks) => clocks,
        };
        let Some(clock) = clocks.get_mut(robot) else { return };
        clock.observe(stamp_nanos, received_nanos);
        if let Alignment::Stamp(clocks) = &mut self.alignment {
            match drifted_apart(clocks, &self.own_clock, self.period_nanos) {
                None => return self.odometry(robot, stamp_nanos, sample, on_set),
                Some((shift, spread_nanos)) => {
                    let clocks = std::mem::take(clocks);
                    self.moved = Some(Moved { at_secs: self.last_t_secs, spread_secs: spread_nanos as f64 * 1e-9 });
                    self.onto_receivers_clock(clocks, shift);
                }
            }
        }
        self.on_receivers_clock(robot, stamp_nanos, received_nanos, sample, on_set);
    }

    /// Takes a sample whose source's clock has observed it: predicted to the
    /// nearest step of the period on the receiver's clock.
    fn on_receivers_clock(
        &mut self,
        robot: usize,
        stamp_nanos: i64,
        received_nanos: i64,
        sample: RobotSample,
        on_set: &mut dyn FnMut(f64, &[RobotSample]),
    ) {
        let Alignment::Receive(clocks) = &self.alignment else { return };
        let Some(clock) = clocks.get(robot) else { return };
        let local = stamp_nanos + clock.estimate_at(received_nanos).unwrap_or(0);
        let step = (local as f64 / self.period_nanos as f64).round() as i64 * self.period_nanos;
        let mut sample = sample;
        if sample.pose.is_finite() && sample.command.is_finite() {
            sample.pose = exact_step(&sample.pose, sample.command, (step - local) as f64 / 1e9);
        }
        self.odometry(robot, step, sample, on_set);
    }

    /// From grouping by stamp to the receiver's clock, mid-run: the sets
    /// waiting and the time origin move by `shift_nanos` (the reference
    /// robot's offset, in whole periods), so the sets' times run on.
    fn onto_receivers_clock(&mut self, clocks: Vec<ClockOffset>, shift_nanos: i64) {
        self.alignment = Alignment::Receive(clocks);
        self.pending = std::mem::take(&mut self.pending).into_iter().map(|(k, v)| (k + shift_nanos, v)).collect();
        if let Some(first) = &mut self.first_key {
            *first += shift_nanos;
        }
    }

    /// Decides how to group the samples held so far, if not decided yet,
    /// and takes them; call it before [`Pipeline::finish`].
    pub fn flush(&mut self, mut on_set: impl FnMut(f64, &[RobotSample])) {
        self.flush_dyn(&mut on_set);
    }

    fn flush_dyn(&mut self, on_set: &mut dyn FnMut(f64, &[RobotSample])) {
        let Alignment::Undecided(held, _) = &mut self.alignment else { return };
        let held = std::mem::take(held);
        let n = self.n;
        // Each robot's offset from the receiver: the minimum of received − stamp.
        let mut offsets: Vec<Option<i64>> = vec![None; n];
        let clocks = &self.own_clock;
        let mut stamps: Vec<std::collections::BTreeSet<i64>> = vec![Default::default(); n];
        for h in &held {
            if let Held::Odometry(r, stamp, received, _) = *h {
                if r < n {
                    let d = received.saturating_sub(stamp);
                    offsets[r] = Some(offsets[r].map_or(d, |o: i64| o.min(d)));
                    stamps[r].insert(stamp);
                }
            }
        }
        let per_clock = || offsets.iter().zip(clocks.iter()).filter(|(_, c)| **c).filter_map(|(o, _)| *o);
        let same_clock =
            per_clock().max().zip(per_clock().min()).is_none_or(|(hi, lo)| ((hi - lo) as f64) < SAME_CLOCK_SECS * 1e9);
        let shared = stamps.iter().skip(1).all(|s| s.is_empty() || !s.is_disjoint(&stamps[0]));
        self.alignment = if same_clock && shared {
            Alignment::Stamp(vec![ClockOffset::new(OffsetSettings::default()); n])
        } else {
            Alignment::Receive(vec![ClockOffset::new(OffsetSettings::default()); n])
        };
        for h in held {
            match h {
                Held::Odometry(r, stamp, received, sample) => self.received_dyn(r, stamp, received, sample, on_set),
                Held::Command(r, command) => self.command(r, command),
            }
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
        if let Alignment::Undecided(held, _) = &mut self.alignment {
            // Only while samples with receive times are held (never for a
            // trajectory.csv, which uses `odometry` and decides nothing).
            if !held.is_empty() {
                held.push(Held::Command(robot, command));
                return;
            }
        }
        self.commands_seen = true;
        self.saturated[robot] += u64::from(self.limits[robot].saturate(command, self.applied[robot], self.dt_secs).1);
    }

    /// Takes `robot`'s count of saturated commands from elsewhere (its
    /// plant's own count, step by step): it stands for what
    /// [`Pipeline::command`] would count.
    pub fn saturated_commands(&mut self, robot: usize, count: u64) {
        if let Some(s) = self.saturated.get_mut(robot) {
            *s = count;
            self.commands_seen = true;
        }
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

/// Whether the clocks of robots grouped by stamp (one robot of each source,
/// `own_clock`) now disagree by more than
/// [`SAME_CLOCK_SECS`]: in each of the last two complete windows, the
/// robots' minima of `received − stamp` spread that far (minima, not the
/// extrapolated estimates, and twice, since a receiver that fell behind for
/// a while delays samples, but only while it lasts, and drift goes on).
/// If so, the first such robot's offset in whole `period_nanos` (what moves
/// its stamps onto the receiver's clock) and the spread, nanoseconds.
fn drifted_apart(clocks: &[ClockOffset], own_clock: &[bool], period_nanos: i64) -> Option<(i64, i64)> {
    let settled: Vec<&ClockOffset> = clocks
        .iter()
        .zip(own_clock)
        .filter(|(c, own)| **own && c.status() == crate::clock_offset::OffsetStatus::Reliable)
        .map(|(c, _)| c)
        .collect();
    let spread = |back: usize| {
        let minima: Vec<i64> = settled.iter().filter_map(|c| c.window_minima_nanos().rev().nth(back)).collect();
        (minima.len() >= 2)
            .then(|| minima.iter().max().copied().unwrap_or(0) - minima.iter().min().copied().unwrap_or(0))
    };
    let (now, before) = (spread(0)?, spread(1)?);
    let apart = |s: i64| (s as f64) >= SAME_CLOCK_SECS * 1e9;
    (apart(now) && apart(before)).then(|| {
        let first = settled[0].estimate_nanos().unwrap_or(0);
        ((first as f64 / period_nanos as f64).round() as i64 * period_nanos, now)
    })
}

/// The robot a topic such as `/robot3/odom` belongs to, or a robot's frame
/// on `/tf`, as the launcher's monitor names its silences there
/// (`/tf robot3/base_link`).
pub fn topic_robot(topic: &str) -> Option<usize> {
    let name = topic.strip_prefix("/tf ").unwrap_or(topic);
    name.trim_start_matches('/').strip_prefix("robot")?.split('/').next()?.parse().ok()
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
            headways_secs: Vec::new(),
            leader_feed_forward_secs: Vec::new(),
            excitation_hz: None,
            pursuit_deviations_rad: vec![Some(0.0); n - 1],
            law_names: vec!["velocity_pursuit"; n - 1],
            initial: crate::sim::initial_line(&Pose::new(0.0, 0.0, 0.0), 1.0, n),
        }
    }

    fn at(x_m: f64, theta_rad: f64) -> RobotSample {
        RobotSample { pose: Pose::new(x_m, 0.0, theta_rad), command: Command::new(1.0, 0.0), saturated: false }
    }

    #[test]
    fn a_gap_names_its_robot_by_topic_or_by_frame_on_tf() {
        assert_eq!(topic_robot("/robot3/odom"), Some(3));
        assert_eq!(topic_robot("/robot12/cmd_vel"), Some(12));
        assert_eq!(topic_robot("/tf robot7/base_link"), Some(7));
        assert_eq!(topic_robot("/tf"), None);
        assert_eq!(topic_robot("/diagnostics"), None);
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

    /// Robot 0 at x = t and robot 1 at x = t − 1 (both at 1 m/s), sampled
    /// every 10 ms, robot 1 `phase` later and stamped on a clock `offset`
    /// ahead; both received 0.1 ms after they were taken.
    fn two_plants(offset: i64, phase: i64) -> (Pipeline, PipelineResult, usize) {
        let mut p = Pipeline::new(config(2), vec![Limits::UNLIMITED; 2], 100.0, 10);
        let mut sets = 0;
        let ms = 1_000_000;
        for k in 0..300 {
            let t0 = k * 10 * ms;
            p.odometry_received(0, t0, t0 + ms / 10, at(t0 as f64 * 1e-9, 0.0), |_, _| sets += 1);
            let t1 = t0 + phase;
            p.odometry_received(1, t1 + offset, t1 + ms / 10, at(t1 as f64 * 1e-9 - 1.0, 0.0), |_, _| sets += 1);
        }
        p.flush(|_, _| sets += 1);
        let r = p.finish();
        (p, r, sets)
    }

    #[test]
    fn robots_on_clocks_that_disagree_are_put_on_the_receivers_clock() {
        for offset_ms in [-5000, -500, 500, 5000] {
            let (p, r, sets) = two_plants(offset_ms * 1_000_000, 3_000_000);
            assert_eq!(p.aligns_on_receive(), Some(true));
            assert!(sets >= 295, "{sets}");
            // Each sample predicted to the common step: the spacing is exact.
            assert!(r.followers[0].spacing_error_max_m < 1e-9, "{offset_ms}: {:?}", r.followers[0]);
        }
        // Stamps shared and one clock: grouped by stamp, as a single plant's.
        let (p, r, sets) = two_plants(0, 0);
        assert_eq!(p.aligns_on_receive(), Some(false));
        assert_eq!(sets, 300);
        assert!(r.followers[0].spacing_error_max_m < 1e-12);
    }

    /// Two plants whose clocks agree at the start and drift apart by 500 ppm
    /// (robot 1's runs slow; each stamps on its own clock's grid): grouped by
    /// stamp at first, then on the receiver's clock once they have disagreed
    /// by 1 ms in two windows running (4 s in: 2 mm at 1 m/s), so the spacing
    /// error stays at that, where pairing stamps alone would make it 15 mm
    /// by the end.
    #[test]
    fn plants_that_drift_apart_are_moved_onto_the_receivers_clock() {
        let mut p = Pipeline::new(config(2), vec![Limits::UNLIMITED; 2], 100.0, 10);
        let (ms, slow) = (1_000_000i64, 1.0 - 500e-6);
        let mut sets = 0;
        let mut last = 0.0;
        for k in 0..3000i64 {
            let t0 = k * 10 * ms;
            p.odometry_received(0, t0, t0 + ms / 10, at(t0 as f64 * 1e-9, 0.0), |t, _| {
                sets += 1;
                last = t;
            });
            // Robot 1's k-th step, at true time kP / (1 − ε), stamped kP.
            let t1 = (t0 as f64 / slow) as i64;
            p.odometry_received(1, t0, t1 + ms / 10, at(t1 as f64 * 1e-9 - 1.0, 0.0), |t, _| {
                sets += 1;
                last = t;
            });
        }
        let r = p.finish();
        assert_eq!(p.aligns_on_receive(), Some(true));
        assert!(sets >= 2990, "{sets}");
        // The sets' times run on across the switch, one period apart.
        assert!((last - 29.99).abs() < 0.02, "{last}");
        assert!(r.followers[0].spacing_error_max_m < 2.1e-3, "{:?}", r.followers[0]);
    }

    /// One plant, and a receiver that falls behind on robot 1's topic for
    /// 1.5 s (every sample of it 3 ms late, a backlog, a whole window's
    /// minimum among them): that is not clocks drifting apart, and the sets
    /// stay grouped by stamp, exact.
    #[test]
    fn a_receiver_that_falls_behind_for_a_while_keeps_grouping_by_stamp() {
        let mut p = Pipeline::new(config(2), vec![Limits::UNLIMITED; 2], 100.0, 10);
        let ms = 1_000_000i64;
        let mut sets = 0;
        for k in 0..3000i64 {
            let t = k * 10 * ms;
            let late = if (10_000..11_500).contains(&(k * 10)) { 3 * ms } else { 0 };
            p.odometry_received(0, t, t + ms / 10, at(t as f64 * 1e-9, 0.0), |_, _| sets += 1);
            p.odometry_received(1, t, t + ms / 10 + late, at(t as f64 * 1e-9 - 1.0, 0.0), |_, _| sets += 1);
        }
        let r = p.finish();
        assert_eq!(p.aligns_on_receive(), Some(false));
        assert_eq!(p.moved_onto_receivers_clock(), None);
        assert!(sets >= 2990, "{sets}");
        assert!(r.followers[0].spacing_error_max_m < 1e-12, "{:?}", r.followers[0]);
    }

    /// One plant of 100 robots that sends them one after the other, 50 µs
    /// apart: robot 99's samples arrive 5 ms after robot 0's, always. Told
    /// that one source writes them all, the pipeline groups by stamp, exact;
    /// not told, it takes the 5 ms for clocks that disagree.
    #[test]
    fn robots_of_one_source_share_its_clock_however_late_their_samples_arrive() {
        let n = 100;
        for told in [true, false] {
            let mut p = Pipeline::new(config(n), vec![Limits::UNLIMITED; n], 100.0, 10);
            let ms = 1_000_000i64;
            let mut sets = 0;
            for k in 0..500i64 {
                let t = k * 10 * ms;
                for r in 0..n {
                    if told {
                        p.source(r, 7);
                    }
                    let received = t + ms / 10 + r as i64 * 50_000;
                    p.odometry_received(r, t, received, at(t as f64 * 1e-9 - r as f64, 0.0), |_, _| sets += 1);
                }
            }
            let r = p.finish();
            assert_eq!(p.aligns_on_receive(), Some(!told));
            if told {
                assert_eq!(p.moved_onto_receivers_clock(), None);
                assert_eq!(sets, 500);
                assert!(r.followers.iter().all(|f| f.spacing_error_max_m < 1e-9), "{:?}", r.followers[98]);
            }
        }
        // Two sources whose clocks disagree are still told apart.
        let mut p = Pipeline::new(config(2), vec![Limits::UNLIMITED; 2], 100.0, 10);
        let ms = 1_000_000i64;
        for k in 0..300i64 {
            let t = k * 10 * ms;
            p.source(0, 1);
            p.source(1, 2);
            p.odometry_received(0, t, t + ms / 10, at(t as f64 * 1e-9, 0.0), |_, _| {});
            p.odometry_received(1, t + 500 * ms, t + ms / 10, at(t as f64 * 1e-9 - 1.0, 0.0), |_, _| {});
        }
        assert_eq!(p.aligns_on_receive(), Some(true));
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

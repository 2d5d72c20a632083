//! A follower's control loop, sans-io: it takes each odometry sample with the
//! local time it was received and returns the command to publish. Staleness,
//! stamp checks, prediction to now, parameter changes and law refusal live
//! here, so the ROS follower node and the offline simulator run the same loop.
//!
//! Times are integer nanoseconds. Stamps are in the clock of whoever stamped
//! the odometry (each robot's plant); receive times and "now" are in the
//! follower's own clock (its monotonic clock, in the node). Nothing compares
//! the two. Staleness is how long ago, on the follower's clock, the leader's
//! stamp last advanced, so it holds whatever the offset. Prediction to now
//! adds two parts: the time since the sample arrived (own clock), and how
//! much longer than the fastest recent sample it took to arrive, from each
//! source's [`ClockOffset`] estimate; the minimum one-way delay is what it
//! leaves out (see [`crate::clock_offset`]). While a source's estimate is
//! unreliable only the first part is predicted.

use crate::clock_offset::{ClockOffset, OffsetChange, OffsetSettings};
use crate::error::CoreError;
use crate::follower::{Follower, FollowerOutput, FollowerParams};
use crate::law::LeaderObservation;
use crate::unicycle::{exact_step, Command, Pose};

/// The default staleness timeout of a leader's odometry, seconds.
pub const DEFAULT_STALE_TIMEOUT_SECS: f64 = 0.3;

/// One robot's odometry as a follower receives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdomSample {
    /// When the plant took it, nanoseconds in the plant's clock.
    pub stamp_nanos: i64,
    /// The pose.
    pub pose: Pose,
    /// The velocity.
    pub twist: Command,
}

impl OdomSample {
    fn is_finite(&self) -> bool {
        self.pose.is_finite() && self.twist.is_finite()
    }
}

/// How the loop treats time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopSettings {
    /// A leader whose last sample arrived longer ago than this is stale, and
    /// the follower commands zero, seconds.
    pub stale_timeout_secs: f64,
    /// Predict both robots to now before the law runs.
    pub predict: bool,
    /// The one-way delay prediction adds to what it measures, seconds: the
    /// minimum delay, which no estimate without synchronised clocks sees
    /// (the link's latency across a network, if known; 0 on one host).
    pub min_delay_secs: f64,
    /// When the plants' clocks are known to agree with the follower's: the
    /// sources' clocks read the follower's clock minus this, nanoseconds, so
    /// a sample's whole delay is `received − stamp − offset` and prediction
    /// covers all of it, the minimum too (`min_delay_secs` is then not
    /// added). `None`: each source's offset is estimated.
    pub known_offset_nanos: Option<i64>,
    /// The time step given to the first cycle (the filter's prediction),
    /// seconds: the plant's period.
    pub nominal_period_secs: f64,
    /// Predict the follower's own pose from the commands it sent since its
    /// odometry was taken (a Smith predictor) instead of from that
    /// odometry's velocity: the robot's own speed changes within the delay
    /// then count. Off: constant velocity, as for the leader.
    pub own_from_commands: bool,
}

impl LoopSettings {
    /// The defaults for a plant at `rate_hz`: 0.3 s staleness, prediction on.
    pub fn new(rate_hz: f64) -> Self {
        Self {
            stale_timeout_secs: DEFAULT_STALE_TIMEOUT_SECS,
            predict: true,
            min_delay_secs: 0.0,
            known_offset_nanos: None,
            nominal_period_secs: 1.0 / rate_hz,
            own_from_commands: false,
        }
    }
}

/// How long the commands a follower sent are kept for its own prediction.
const SENT_KEPT_NANOS: i64 = 2_000_000_000;

/// Whose odometry a sample is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// The leader's, R_{i−1}.
    Leader,
    /// The follower's own robot's, R_i.
    Own,
    /// The convoy leader's, R₀ (heard under the leader–predecessor topology).
    ConvoyLeader,
}

impl Source {
    /// "leader", "own" or "convoy leader".
    pub fn name(self) -> &'static str {
        match self {
            Source::Leader => "leader",
            Source::Own => "own",
            Source::ConvoyLeader => "convoy leader",
        }
    }
}

/// Why a sample was not taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    /// A field is NaN or infinite.
    NonFinite,
    /// Its stamp is older than the last accepted one.
    Backwards,
}

/// Something the node should tell its user about. The loop reports each
/// change of state once, and rejections as they come (with their count, so a
/// node can log the first and every hundredth).
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A sample was ignored.
    Rejected {
        /// Whose.
        source: Source,
        /// Why.
        why: Rejection,
        /// How many of that source and kind so far.
        count: u64,
    },
    /// The leader's odometry arrived (first time) or came back after being stale.
    Following {
        /// The first time.
        first: bool,
    },
    /// The leader's odometry went stale; the follower commands zero.
    Stale {
        /// The timeout that passed, seconds.
        timeout_secs: f64,
    },
    /// The law refused to compute; the follower commands zero while it refuses.
    LawRefused(CoreError),
    /// The law computes again after refusing.
    LawResumed,
    /// The convoy leader's odometry arrived (first time) or came back: its
    /// speed is fed forward again.
    ConvoyLeaderHeard {
        /// The first time.
        first: bool,
    },
    /// The convoy leader's odometry went stale: the follower goes on with its
    /// predecessor alone (it does not stop).
    ConvoyLeaderStale {
        /// The timeout that passed, seconds.
        timeout_secs: f64,
    },
    /// A source's clock-offset estimate changed state.
    Offset {
        /// Whose clock.
        source: Source,
        /// What changed.
        change: OffsetChange,
    },
}

/// The rejection counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Rejections {
    /// Leader samples with a non-finite field.
    pub leader_non_finite: u64,
    /// Leader samples whose stamp went backwards.
    pub leader_backwards: u64,
    /// Own samples with a non-finite field.
    pub own_non_finite: u64,
    /// Own samples whose stamp went backwards.
    pub own_backwards: u64,
    /// Convoy-leader samples with a non-finite field.
    pub convoy_leader_non_finite: u64,
    /// Convoy-leader samples whose stamp went backwards.
    pub convoy_leader_backwards: u64,
}

impl Rejections {
    fn count(&mut self, source: Source, why: Rejection) -> u64 {
        let c = match (source, why) {
            (Source::Leader, Rejection::NonFinite) => &mut self.leader_non_finite,
            (Source::Leader, Rejection::Backwards) => &mut self.leader_backwards,
            (Source::Own, Rejection::NonFinite) => &mut self.own_non_finite,
            (Source::Own, Rejection::Backwards) => &mut self.own_backwards,
            (Source::ConvoyLeader, Rejection::NonFinite) => &mut self.convoy_leader_non_finite,
            (Source::ConvoyLeader, Rejection::Backwards) => &mut self.convoy_leader_backwards,
        };
        *c += 1;
        *c
    }
}

/// What the loop is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopState {
    /// No leader sample yet.
    Waiting,
    /// Computing commands from the leader's odometry.
    Following,
    /// The leader's odometry is stale; commanding zero.
    Stale,
    /// The law refuses; commanding zero while it does.
    LawRefused,
}

#[derive(Debug, Clone, Copy)]
struct Track {
    sample: OdomSample,
    /// When this sample's stamp first arrived (own clock).
    received_nanos: i64,
    /// How much later than the fastest recent sample it arrived; `None`:
    /// unknown (the offset estimate is not usable).
    excess_nanos: Option<i64>,
}

/// A follower's control loop with its state.
#[derive(Debug, Clone)]
pub struct FollowerLoop {
    follower: Follower,
    settings: LoopSettings,
    leader: Option<Track>,
    own: Option<Track>,
    leader_clock: ClockOffset,
    own_clock: ClockOffset,
    /// The convoy leader's last sample and clock, under the leader–predecessor
    /// topology.
    convoy_leader: Option<Track>,
    convoy_leader_clock: ClockOffset,
    /// Whether the last cycle fed the convoy leader's speed forward.
    convoy_leader_heard: bool,
    /// Whether any cycle has.
    convoy_leader_ever: bool,
    last_cycle_nanos: Option<i64>,
    stale_timeout_nanos: i64,
    min_delay_nanos: i64,
    state: LoopState,
    rejections: Rejections,
    /// The commands sent, with when (own clock), oldest first: kept while
    /// `own_from_commands` is on.
    sent: std::collections::VecDeque<(i64, Command)>,
}

/// One cycle's result: the command to publish, and what the controller
/// computed (`None` when the cycle commanded zero: no leader yet, stale, a
/// refusing law).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cycle {
    /// The command to publish on cmd_vel.
    pub command: Command,
    /// The controller's output, when the law ran.
    pub output: Option<FollowerOutput>,
}

fn timeout_nanos(settings: &LoopSettings) -> i64 {
    (settings.stale_timeout_secs * 1e9).round() as i64
}

fn secs(nanos: i64) -> f64 {
    // A division, not a product with 1e-9, so whole periods come out as
    // exactly 1/rate (both are the correctly rounded quotient).
    nanos as f64 / 1e9
}

impl FollowerLoop {
    /// A loop for a follower with `params`, whose noise starts from `seed`.
    pub fn new(params: FollowerParams, settings: LoopSettings, seed: u64) -> Self {
        Self {
            follower: Follower::new(params, seed),
            settings,
            leader: None,
            own: None,
            leader_clock: ClockOffset::new(OffsetSettings::default()),
            own_clock: ClockOffset::new(OffsetSettings::default()),
            convoy_leader: None,
            convoy_leader_clock: ClockOffset::new(OffsetSettings::default()),
            convoy_leader_heard: false,
            convoy_leader_ever: false,
            last_cycle_nanos: None,
            stale_timeout_nanos: timeout_nanos(&settings),
            min_delay_nanos: (settings.min_delay_secs * 1e9).round() as i64,
            state: LoopState::Waiting,
            rejections: Rejections::default(),
            sent: std::collections::VecDeque::new(),
        }
    }

    /// The controller's parameters.
    pub fn params(&self) -> &FollowerParams {
        self.follower.params()
    }

    /// The time settings.
    pub fn settings(&self) -> &LoopSettings {
        &self.settings
    }

    /// What the loop is doing.
    pub fn state(&self) -> LoopState {
        self.state
    }

    /// The clock-offset estimate of a source.
    pub fn clock(&self, source: Source) -> &ClockOffset {
        match source {
            Source::Leader => &self.leader_clock,
            Source::Own => &self.own_clock,
            Source::ConvoyLeader => &self.convoy_leader_clock,
        }
    }

    /// How long ago, at `now_nanos` (own clock), the leader's stamp last
    /// advanced; `None` before its first sample.
    pub fn leader_age_nanos(&self, now_nanos: i64) -> Option<i64> {
        self.leader.map(|t| now_nanos - t.received_nanos)
    }

    /// Whether the last cycle fed the convoy leader's speed forward (under
    /// the leader–predecessor topology, while its odometry is fresh).
    pub fn feeds_convoy_leader(&self) -> bool {
        self.convoy_leader_heard
    }

    /// The rejected samples so far.
    pub fn rejections(&self) -> &Rejections {
        &self.rejections
    }

    /// New parameters (a ROS parameter change); they take effect on the next
    /// cycle.
    pub fn set_params(&mut self, params: FollowerParams, settings: LoopSettings) {
        self.follower.set_params(params);
        self.stale_timeout_nanos = timeout_nanos(&settings);
        self.min_delay_nanos = (settings.min_delay_secs * 1e9).round() as i64;
        self.settings = settings;
    }

    fn accept(
        &mut self,
        source: Source,
        sample: OdomSample,
        received_nanos: i64,
        events: &mut impl Extend<Event>,
    ) -> bool {
        let (slot, clock) = match source {
            Source::Leader => (&mut self.leader, &mut self.leader_clock),
            Source::Own => (&mut self.own, &mut self.own_clock),
            Source::ConvoyLeader => (&mut self.convoy_leader, &mut self.convoy_leader_clock),
        };
        let why = if !sample.is_finite() {
            Rejection::NonFinite
        } else if slot.is_some_and(|t| sample.stamp_nanos < t.sample.stamp_nanos) {
            Rejection::Backwards
        } else {
            // A repeated stamp is no news: the sample's age counts from when
            // its stamp first arrived, so a source whose stamp stopped
            // advancing goes stale even while it keeps publishing.
            if let Some(t) = slot.as_mut().filter(|t| t.sample.stamp_nanos == sample.stamp_nanos) {
                t.sample = sample;
                return true;
            }
            // Estimated either way (diagnostics show it), but where the offset
            // is known (synchronised clocks, simulated time) the estimate
            // predicts nothing, so its changes are no news: a "jump" there was
            // a late sample, and saying prediction stopped would be false.
            let change = clock.observe(sample.stamp_nanos, received_nanos);
            if let Some(change) = change.filter(|_| self.settings.known_offset_nanos.is_none()) {
                events.extend([Event::Offset { source, change }]);
            }
            let excess_nanos = match self.settings.known_offset_nanos {
                Some(k) => Some((received_nanos - sample.stamp_nanos - k).max(0)),
                None => clock.excess_delay_nanos(sample.stamp_nanos, received_nanos),
            };
            *slot = Some(Track { sample, received_nanos, excess_nanos });
            return true;
        };
        let count = self.rejections.count(source, why);
        events.extend([Event::Rejected { source, why, count }]);
        false
    }

    /// Takes a leader sample received at `received_nanos` (own clock); what
    /// changed (a rejection, the offset estimate) is pushed onto `events`.
    pub fn on_leader(&mut self, sample: OdomSample, received_nanos: i64, events: &mut Vec<Event>) {
        self.accept(Source::Leader, sample, received_nanos, events);
    }

    /// Takes a sample of the convoy leader's odometry (R₀'s) received at
    /// `received_nanos` (own clock). Under the leader–predecessor topology
    /// its speed is fed forward while it is fresh; otherwise it is kept and
    /// unused. Follower 1, whose leader is R₀, is given each of its leader's
    /// samples here too.
    pub fn on_convoy_leader(&mut self, sample: OdomSample, received_nanos: i64, events: &mut Vec<Event>) {
        self.accept(Source::ConvoyLeader, sample, received_nanos, events);
    }

    /// The convoy leader's speed to feed forward at `now_nanos`: `None` when
    /// the topology does not hear it or its odometry is stale (said once,
    /// and once again when it comes back).
    fn convoy_leader_speed(&mut self, now_nanos: i64, events: &mut Vec<Event>) -> Option<f64> {
        if !self.follower.params().law.topology.hears_leader() {
            self.convoy_leader_heard = false;
            return None;
        }
        let fresh = self.convoy_leader.filter(|t| now_nanos - t.received_nanos <= self.stale_timeout_nanos);
        match (fresh.is_some(), self.convoy_leader_heard) {
            (true, false) => events.push(Event::ConvoyLeaderHeard { first: !self.convoy_leader_ever }),
            (false, true) => events.push(Event::ConvoyLeaderStale { timeout_secs: self.settings.stale_timeout_secs }),
            _ => {}
        }
        if fresh.is_some() {
            self.convoy_leader_ever = true;
        }
        self.convoy_leader_heard = fresh.is_some();
        fresh.map(|t| t.sample.twist.v_mps)
    }

    /// Takes an own sample received at `received_nanos` (own clock) and runs
    /// one cycle at that instant: the command to publish and what the law
    /// computed, or `None` when the sample was rejected and no command is
    /// due. What changed (a rejection, staleness, a refusing law) is pushed
    /// onto `events`.
    pub fn on_own(&mut self, sample: OdomSample, received_nanos: i64, events: &mut Vec<Event>) -> Option<Cycle> {
        if !self.accept(Source::Own, sample, received_nanos, events) {
            return None;
        }
        let cycle = self.cycle(received_nanos, events);
        if self.settings.own_from_commands {
            while self.sent.front().is_some_and(|(t, _)| *t < received_nanos - SENT_KEPT_NANOS) {
                self.sent.pop_front();
            }
            self.sent.push_back((received_nanos, cycle.command));
        } else {
            self.sent.clear();
        }
        Some(cycle)
    }

    /// The own robot's pose at `now_nanos`, from its odometry `t` taken
    /// `age_nanos` ago: moved on with the command that was in force then,
    /// and then with each command sent since, each from when it was sent.
    fn own_from_commands(&self, t: &Track, now_nanos: i64, age_nanos: i64) -> Pose {
        let start = now_nanos - age_nanos;
        let mut command = self.sent.iter().rev().find(|(at, _)| *at <= start).map_or(t.sample.twist, |(_, c)| *c);
        let (mut pose, mut from) = (t.sample.pose, start);
        for &(at, next) in self.sent.iter().filter(|(at, _)| *at > start && *at < now_nanos) {
            pose = exact_step(&pose, command, secs(at - from));
            (command, from) = (next, at);
        }
        exact_step(&pose, command, secs(now_nanos - from))
    }

    fn cycle(&mut self, now_nanos: i64, events: &mut Vec<Event>) -> Cycle {
        const ZERO: Cycle = Cycle { command: Command::STOP, output: None };
        let (Some(own), Some(leader)) = (self.own, self.leader) else {
            return ZERO;
        };
        if now_nanos - leader.received_nanos > self.stale_timeout_nanos {
            if self.state != LoopState::Stale && self.state != LoopState::Waiting {
                events.push(Event::Stale { timeout_secs: self.settings.stale_timeout_secs });
            }
            if self.state != LoopState::Waiting {
                self.state = LoopState::Stale;
            }
            return ZERO;
        }
        match self.state {
            LoopState::Waiting => events.push(Event::Following { first: true }),
            LoopState::Stale => events.push(Event::Following { first: false }),
            LoopState::LawRefused | LoopState::Following => {}
        }
        let refused_before = self.state == LoopState::LawRefused;
        let predict = self.settings.predict;
        // Predict both robots to now, so delivery delay does not become lag:
        // by the time since each arrived, plus its delay beyond the fastest
        // recent sample when its source's offset estimate is usable, plus the
        // minimum delay the settings give; never backwards.
        let min_delay = if self.settings.known_offset_nanos.is_some() { 0 } else { self.min_delay_nanos };
        let age = |t: &Track| now_nanos - t.received_nanos + t.excess_nanos.map_or(0, |e| e + min_delay);
        let ahead = |t: &Track| {
            let age = age(t);
            if predict && age > 0 {
                exact_step(&t.sample.pose, t.sample.twist, secs(age))
            } else {
                t.sample.pose
            }
        };
        let l = leader.sample;
        let observed =
            LeaderObservation { pose: ahead(&leader), v_mps: l.twist.v_mps, omega_radps: l.twist.omega_radps };
        let own_pose = if self.settings.own_from_commands && predict {
            let age = age(&own);
            if age > 0 {
                self.own_from_commands(&own, now_nanos, age)
            } else {
                own.sample.pose
            }
        } else {
            ahead(&own)
        };
        let dt_secs =
            self.last_cycle_nanos.map_or(self.settings.nominal_period_secs, |t| secs((now_nanos - t).max(0))).min(1.0);
        self.last_cycle_nanos = Some(now_nanos);
        let convoy_leader_v_mps = self.convoy_leader_speed(now_nanos, events);
        match self.follower.command(&own_pose, &observed, convoy_leader_v_mps, dt_secs) {
            Ok(out) => {
                if refused_before {
                    events.push(Event::LawResumed);
                }
                self.state = LoopState::Following;
                Cycle { command: out.law.command, output: Some(out) }
            }
            Err(e) => {
                if !refused_before {
                    events.push(Event::LawRefused(e));
                }
                self.state = LoopState::LawRefused;
                ZERO
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::law::{Gains, Law, LawParams};

    fn lp() -> FollowerLoop {
        let law = LawParams::new(Law::VelocityPursuit, 0.5, Gains::DEFAULT).expect("valid");
        FollowerLoop::new(FollowerParams::new(law), LoopSettings::new(100.0), 0)
    }

    fn sample(stamp_ms: i64, x_m: f64) -> OdomSample {
        OdomSample { stamp_nanos: stamp_ms * 1_000_000, pose: Pose::new(x_m, 0.0, 0.0), twist: Command::new(1.0, 0.0) }
    }

    /// One cycle: the command (`None`: rejected) and the events it reported.
    fn cycle(l: &mut FollowerLoop, s: OdomSample, at: i64) -> (Option<Command>, Vec<Event>) {
        let mut events = Vec::new();
        let c = l.on_own(s, at, &mut events);
        (c.map(|c| c.command), events)
    }

    const MS: i64 = 1_000_000;

    /// A leader sample: the events it caused.
    fn lead(l: &mut FollowerLoop, s: OdomSample, at: i64) -> Vec<Event> {
        let mut events = Vec::new();
        l.on_leader(s, at, &mut events);
        events
    }

    #[test]
    fn follows_then_goes_stale_on_its_own_clock_then_resumes() {
        let mut l = lp();
        // Own clock 1000 s ahead of the plant's: staleness never compares the two.
        let off = 1_000_000 * MS;
        assert!(lead(&mut l, sample(0, 0.5), off).is_empty());
        let (c, e) = cycle(&mut l, sample(0, 0.0), off);
        assert_eq!(e, vec![Event::Following { first: true }]);
        assert!(c.expect("accepted").v_mps > 0.0);
        // No leader sample for 301 ms of own time: stale, zero, said once.
        let (c, e) = cycle(&mut l, sample(301, 0.3), off + 301 * MS);
        assert_eq!(c, Some(Command::STOP));
        assert_eq!(e, vec![Event::Stale { timeout_secs: 0.3 }]);
        let (_, e) = cycle(&mut l, sample(311, 0.3), off + 311 * MS);
        assert!(e.is_empty());
        assert_eq!(l.state(), LoopState::Stale);
        lead(&mut l, sample(320, 0.9), off + 320 * MS);
        let (c, e) = cycle(&mut l, sample(321, 0.4), off + 321 * MS);
        assert_eq!(e, vec![Event::Following { first: false }]);
        assert!(c.expect("accepted").v_mps > 0.0);
    }

    #[test]
    fn a_leader_whose_stamp_stopped_advancing_goes_stale_though_it_keeps_publishing() {
        let mut l = lp();
        for k in 0..40 {
            // The same sample, stamp 0, every 10 ms.
            lead(&mut l, sample(0, 0.5), k * 10 * MS);
            let (c, e) = cycle(&mut l, sample(k * 10, 0.0), k * 10 * MS);
            if k * 10 <= 300 {
                assert!(c.expect("accepted").v_mps != 0.0, "{k}: {e:?}");
            } else {
                assert_eq!(c, Some(Command::STOP), "{k}");
            }
        }
        assert_eq!(l.state(), LoopState::Stale);
    }

    #[test]
    fn rejects_non_finite_and_backwards_samples_and_counts_them() {
        let mut l = lp();
        lead(&mut l, sample(10, 0.5), 10 * MS);
        let e = lead(&mut l, sample(5, 0.5), 11 * MS);
        assert_eq!(e, vec![Event::Rejected { source: Source::Leader, why: Rejection::Backwards, count: 1 }]);
        let (c, e) = cycle(&mut l, sample(10, f64::NAN), 12 * MS);
        assert_eq!(c, None);
        assert_eq!(e, vec![Event::Rejected { source: Source::Own, why: Rejection::NonFinite, count: 1 }]);
        assert_eq!(l.rejections().leader_backwards, 1);
        assert_eq!(l.rejections().own_non_finite, 1);
        // The NaN never reached the state: the next cycle is finite.
        let (c, _) = cycle(&mut l, sample(10, 0.0), 12 * MS);
        assert!(c.expect("accepted").is_finite());
    }

    /// A leader at 1 m/s sampled every 10 ms up to `last_ms`, each sample
    /// arriving 1 ms after its stamp but the last, which comes 50 ms late;
    /// the follower's clock reads `offset` ahead of the plant's. Then an own
    /// sample, standing still 0.5 m behind where the last leader sample was.
    fn late_leader(l: &mut FollowerLoop, offset: i64) -> Cycle {
        let last_ms = 110;
        for k in (0..=last_ms).step_by(10) {
            let delay = if k == last_ms { 51 } else { 1 };
            let leader = OdomSample { twist: Command::new(1.0, 0.0), ..sample(k, 0.5 + k as f64 * 1e-3) };
            lead(l, leader, offset + (k + delay) * MS);
            let own = OdomSample { twist: Command::STOP, ..sample(k, k as f64 * 1e-3) };
            l.on_own(own, offset + (k + 1) * MS, &mut Vec::new());
        }
        let own = OdomSample { twist: Command::STOP, ..sample(last_ms + 50, last_ms as f64 * 1e-3) };
        l.on_own(own, offset + (last_ms + 51) * MS, &mut Vec::new()).expect("accepted")
    }

    #[test]
    fn prediction_adds_the_delay_beyond_the_fastest_sample_and_can_be_switched_off() {
        let mut on = lp();
        let mut off = lp();
        off.set_params(*off.params(), LoopSettings { predict: false, ..*off.settings() });
        let c_on = late_leader(&mut on, 0);
        let c_off = late_leader(&mut off, 0);
        // The last leader sample took 50 ms longer than the fastest: predicted,
        // the leader is 0.55 m ahead (spacing error +0.05 m), and the follower faster.
        assert!(c_on.command.v_mps > c_off.command.v_mps + 0.04, "{c_on:?} {c_off:?}");
        assert!((c_on.output.expect("ran").true_relative.range_m - 0.55).abs() < 1e-9);
        assert!((c_off.output.expect("ran").true_relative.range_m - 0.5).abs() < 1e-9);
    }

    #[test]
    fn with_clocks_known_to_agree_prediction_covers_the_whole_delay() {
        let mut known = lp();
        known.set_params(*known.params(), LoopSettings { known_offset_nanos: Some(0), ..*known.settings() });
        // Every leader sample 1 ms late, the last 51 ms: the estimate sees 50 ms of it, the stamps all 51.
        let c = late_leader(&mut known, 0);
        assert!((c.output.expect("ran").true_relative.range_m - 0.551).abs() < 1e-9);
    }

    #[test]
    fn prediction_is_the_same_whatever_the_offset_between_the_clocks() {
        let reference = late_leader(&mut lp(), 0);
        for offset_ms in [-5000, -500, 500, 5000, 1_000_000] {
            let mut l = lp();
            assert_eq!(late_leader(&mut l, offset_ms * MS), reference, "{offset_ms} ms");
            let estimate = l.clock(Source::Leader).usable_nanos().expect("estimating");
            assert_eq!(estimate, (offset_ms + 1) * MS);
        }
    }

    #[test]
    fn a_refused_law_commands_zero_while_it_refuses_and_says_so_once() {
        let law = LawParams::new(Law::ProportionalNavigation { k: 1.1 }, 0.5, Gains::DEFAULT).expect("valid");
        let mut l = FollowerLoop::new(FollowerParams::new(law), LoopSettings::new(100.0), 0);
        lead(&mut l, sample(0, 0.5), 0);
        cycle(&mut l, sample(0, 0.0), 0).0.expect("accepted");
        // The line of sight turns by almost 180°: M(σ − σ₀) = 0.1 · 3.14 passes PN's 10° limit.
        let turned = OdomSample { pose: Pose::new(-0.5, 0.001, 0.0), ..sample(10, 0.0) };
        lead(&mut l, turned, 10 * MS);
        let (c, e) = cycle(&mut l, sample(10, 0.0), 10 * MS);
        assert!(matches!(e.as_slice(), [Event::LawRefused(CoreError::PnDeviationExceeded { .. })]));
        assert_eq!(c, Some(Command::STOP));
        let (c, e) = cycle(&mut l, sample(20, 0.0), 20 * MS);
        assert!(e.is_empty() && c == Some(Command::STOP));
        let vp = LawParams::new(Law::VelocityPursuit, 0.5, Gains::DEFAULT).expect("valid");
        l.set_params(FollowerParams::new(vp), *l.settings());
        let mut e = Vec::new();
        assert!(l.on_own(sample(30, 0.0), 30 * MS, &mut e).expect("accepted").output.is_some());
        assert_eq!(e, vec![Event::LawResumed]);
    }
    #[test]
    fn a_stale_convoy_leader_leaves_the_predecessor_alone_and_says_so_once() {
        use crate::law::Topology;
        let law = LawParams::new(Law::VelocityPursuit, 0.5, Gains::DEFAULT)
            .and_then(|l| l.with_topology(Topology::LeaderPredecessor { leader_weight: 0.5 }))
            .expect("valid");
        let mut l = FollowerLoop::new(FollowerParams::new(law), LoopSettings::new(100.0), 0);
        let head = |ms: i64| OdomSample { twist: Command::new(2.0, 0.0), ..sample(ms, 5.0) };
        let mut e = Vec::new();
        l.on_convoy_leader(head(0), 0, &mut e);
        lead(&mut l, sample(0, 0.5), 0);
        let (c, e) = cycle(&mut l, sample(0, 0.0), 0);
        assert_eq!(e, vec![Event::Following { first: true }, Event::ConvoyLeaderHeard { first: true }]);
        // At range d: 0.5 · 1 + 0.5 · 2.
        assert!((c.expect("accepted").v_mps - 1.5).abs() < 1e-12);
        assert!(l.feeds_convoy_leader());
        // The convoy leader falls silent for longer than the timeout; the predecessor does not.
        for k in 1..=40 {
            lead(&mut l, sample(k * 10, 0.5 + k as f64 * 0.01), k * 10 * MS);
            let (c, e) = cycle(&mut l, sample(k * 10, k as f64 * 0.01), k * 10 * MS);
            let v = c.expect("accepted").v_mps;
            if k * 10 <= 300 {
                assert!(e.is_empty() && (v - 1.5).abs() < 1e-9, "{k}: {v} {e:?}");
            } else if k * 10 == 310 {
                assert_eq!(e, vec![Event::ConvoyLeaderStale { timeout_secs: 0.3 }]);
                assert!((v - 1.0).abs() < 1e-9, "the predecessor alone: {v}");
            } else {
                assert!(e.is_empty() && (v - 1.0).abs() < 1e-9, "{k}: {v} {e:?}");
            }
        }
        assert_eq!(l.state(), LoopState::Following, "a stale convoy leader does not stop the follower");
        let mut e = Vec::new();
        l.on_convoy_leader(head(405), 405 * MS, &mut e);
        let (_, e) = cycle(&mut l, sample(410, 0.41), 410 * MS);
        assert_eq!(e, vec![Event::ConvoyLeaderHeard { first: false }]);
        let mut e = Vec::new();
        l.on_convoy_leader(OdomSample { twist: Command::new(f64::NAN, 0.0), ..head(420) }, 420 * MS, &mut e);
        assert_eq!(e, vec![Event::Rejected { source: Source::ConvoyLeader, why: Rejection::NonFinite, count: 1 }]);
        assert_eq!(l.rejections().convoy_leader_non_finite, 1);
    }
}

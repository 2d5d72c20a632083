//! A model of the network between the plant and a follower: delay (fixed
//! plus jitter), independent loss, Gilbert-Elliott loss bursts, a lower
//! odometry rate, and the follower's clock offset and drift. The offline
//! simulator applies it to every sample a follower receives; `convoy launch`
//! applies the same model at each follower's receive side, as an emulation.
//!
//! Deterministic: a link's random stream comes from the run's seed, the
//! follower and the link, so the same file and seed give the same run.

use crate::error::{check_range, Result};
use crate::follower_loop::OdomSample;
use crate::noise::{robot_seed, Rng};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// How jitter is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Jitter {
    /// Normal, with `jitter_secs` its standard deviation.
    #[default]
    Normal,
    /// Uniform, with `jitter_secs` its half-width.
    Uniform,
}

/// Gilbert-Elliott bursts: a link in its good state enters the bad one with
/// probability `enter` per sample, leaves it with `leave`, and loses each
/// sample in the bad state with probability `loss`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Burst {
    /// Good → bad, per sample, [0, 1].
    pub enter: f64,
    /// Bad → good, per sample, (0, 1].
    pub leave: f64,
    /// Loss probability in the bad state, [0, 1].
    pub loss: f64,
}

/// One follower's inbound link (both its leader's and its own odometry).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LinkParams {
    /// Fixed one-way delay, seconds, [0, 10].
    pub latency_secs: f64,
    /// Jitter's size, seconds, [0, 10].
    pub jitter_secs: f64,
    /// Jitter's distribution.
    pub jitter: Jitter,
    /// Independent loss probability per sample, [0, 1].
    pub loss: f64,
    /// Loss bursts on top, if any.
    pub burst: Option<Burst>,
    /// Samples reach the follower at this rate, Hz; `None`: every sample.
    pub odom_rate_hz: Option<f64>,
}

impl LinkParams {
    /// A perfect link.
    pub const PERFECT: LinkParams = LinkParams {
        latency_secs: 0.0,
        jitter_secs: 0.0,
        jitter: Jitter::Normal,
        loss: 0.0,
        burst: None,
        odom_rate_hz: None,
    };

    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        check_range("latency_secs", self.latency_secs, 0.0, 10.0, false, "[0, 10] s")?;
        check_range("jitter_secs", self.jitter_secs, 0.0, 10.0, false, "[0, 10] s")?;
        check_range("loss", self.loss, 0.0, 1.0, false, "[0, 1]")?;
        if let Some(b) = &self.burst {
            check_range("burst.enter", b.enter, 0.0, 1.0, false, "[0, 1]")?;
            check_range("burst.leave", b.leave, 0.0, 1.0, true, "(0, 1]")?;
            check_range("burst.loss", b.loss, 0.0, 1.0, false, "[0, 1]")?;
        }
        if let Some(r) = self.odom_rate_hz {
            check_range("odom_rate_hz", r, 0.0, 1.0e5, true, "(0, rate_hz] Hz")?;
        }
        Ok(())
    }
}

/// A follower's clock against the plant's: local = t + offset + drift·t.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct ClockParams {
    /// Offset, seconds, [-1e6, 1e6].
    pub offset_secs: f64,
    /// Drift, parts per million, [-1e5, 1e5].
    pub drift_ppm: f64,
}

impl ClockParams {
    /// Checks both fields.
    pub fn validate(&self) -> Result<()> {
        check_range("clock_offset_secs", self.offset_secs, -1.0e6, 1.0e6, false, "[-1e6, 1e6] s")?;
        check_range("clock_drift_ppm", self.drift_ppm, -1.0e5, 1.0e5, false, "[-100000, 100000] ppm")?;
        Ok(())
    }

    /// The follower's clock reading at plant time `t_nanos`.
    pub fn local_nanos(&self, t_nanos: i64) -> i64 {
        let t = t_nanos as f64;
        t_nanos + (self.offset_secs * 1e9 + self.drift_ppm * 1e-6 * t).round() as i64
    }

    /// Whether the clock is the plant's.
    pub fn is_identity(&self) -> bool {
        self.offset_secs == 0.0 && self.drift_ppm == 0.0
    }
}

/// The network model of a whole convoy: shared settings and per-follower
/// overrides, resolved to one entry per follower.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NetworkParams {
    /// R₁'s link and clock first.
    pub followers: Vec<(LinkParams, ClockParams)>,
}

impl NetworkParams {
    /// A perfect network for `followers` followers.
    pub fn perfect(followers: usize) -> Self {
        Self { followers: vec![(LinkParams::PERFECT, ClockParams::default()); followers] }
    }
}

/// Which of a follower's inbound streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkKind {
    /// Its leader's odometry.
    Leader = 0,
    /// Its own robot's odometry.
    Own = 1,
    /// The convoy leader's odometry, under the leader–predecessor topology.
    ConvoyLeader = 2,
}

impl LinkKind {
    /// The order of samples arriving at the same instant: the leaders' before
    /// the follower's own, whose arrival runs a cycle.
    fn rank(self) -> u8 {
        match self {
            LinkKind::Leader => 0,
            LinkKind::ConvoyLeader => 1,
            LinkKind::Own => 2,
        }
    }
}

/// One inbound stream with its random state.
#[derive(Debug, Clone)]
pub struct Link {
    params: LinkParams,
    rng: Rng,
    bad: bool,
    next_nanos: Option<i64>,
    /// Samples lost so far.
    pub lost: u64,
    /// Samples held back by the lower odometry rate so far.
    pub thinned: u64,
}

impl Link {
    /// Follower `robot`'s `kind` link in a run seeded with `seed`.
    pub fn new(params: LinkParams, seed: u64, robot: usize, kind: LinkKind) -> Self {
        let stream = match kind {
            // A stream of its own, so the two original links draw as they always did.
            LinkKind::ConvoyLeader => robot_seed(seed ^ 0x6C65_6164_6572_4C4B, robot),
            LinkKind::Leader | LinkKind::Own => robot_seed(seed ^ 0x6E65_7477_6F72_6B00, 2 * robot + kind as usize),
        };
        Self { params, rng: Rng::seeded(stream), bad: false, next_nanos: None, lost: 0, thinned: 0 }
    }

    /// The link's settings.
    pub fn params(&self) -> &LinkParams {
        &self.params
    }

    /// Sends a sample at `sent_nanos`: its arrival time, or `None` when the
    /// link drops it (loss, a burst, or the lower odometry rate).
    pub fn transmit(&mut self, sent_nanos: i64) -> Option<i64> {
        let p = self.params;
        if let Some(rate) = p.odom_rate_hz {
            let period = (1e9 / rate).round() as i64;
            // A microsecond of slack: the plant's stamps are rounded.
            let next = *self.next_nanos.get_or_insert(sent_nanos);
            if sent_nanos + 1_000 < next {
                self.thinned += 1;
                return None;
            }
            self.next_nanos = Some(next + period);
        }
        // The draws per sample depend on the link's settings only, never on
        // which branch a draw took, so a change of loss does not reshuffle
        // the jitter of every later sample.
        let lost_random = p.loss > 0.0 && self.rng.uniform() < p.loss;
        let lost_burst = match p.burst {
            None => false,
            Some(b) => {
                let (u_state, u_loss) = (self.rng.uniform(), self.rng.uniform());
                self.bad = if self.bad { u_state >= b.leave } else { u_state < b.enter };
                self.bad && u_loss < b.loss
            }
        };
        let z = if p.jitter_secs > 0.0 {
            match p.jitter {
                Jitter::Normal => self.rng.standard_normal(),
                Jitter::Uniform => 2.0 * self.rng.uniform() - 1.0,
            }
        } else {
            0.0
        };
        if lost_random || lost_burst {
            self.lost += 1;
            return None;
        }
        let delay_secs = (p.latency_secs + p.jitter_secs * z).max(0.0);
        Some(sent_nanos + (delay_secs * 1e9).round() as i64)
    }
}

/// A sample on its way to a follower, ordered by arrival; at the same instant
/// the leader's sample comes before the follower's own.
#[derive(Debug, Clone, Copy)]
struct InFlight {
    arrival_nanos: i64,
    kind: LinkKind,
    seq: u64,
    sample: OdomSample,
}

impl InFlight {
    fn key(&self) -> (i64, u8, u64) {
        (self.arrival_nanos, self.kind.rank(), self.seq)
    }
}

impl PartialEq for InFlight {
    fn eq(&self, other: &Self) -> bool {
        self.key() == other.key()
    }
}
impl Eq for InFlight {}
impl PartialOrd for InFlight {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for InFlight {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.key().cmp(&other.key())
    }
}

/// One follower's inbound network: its links, its clock, and the
/// samples in flight. The simulator sends every sample through it; the
/// follower node sends every sample DDS delivered, as an emulation.
#[derive(Debug, Clone)]
pub struct Inbound {
    /// Its leader's odometry.
    pub leader: Link,
    /// Its own robot's odometry.
    pub own: Link,
    /// The convoy leader's odometry (used under the leader–predecessor
    /// topology only; the same settings as the others).
    pub convoy_leader: Link,
    /// Its clock against the plant's.
    pub clock: ClockParams,
    queue: BinaryHeap<Reverse<InFlight>>,
    seq: u64,
}

impl Inbound {
    /// Follower `robot`'s inbound network in a run seeded with `seed`.
    pub fn new(link: LinkParams, clock: ClockParams, seed: u64, robot: usize) -> Self {
        Self {
            leader: Link::new(link, seed, robot, LinkKind::Leader),
            own: Link::new(link, seed, robot, LinkKind::Own),
            convoy_leader: Link::new(link, seed, robot, LinkKind::ConvoyLeader),
            clock,
            queue: BinaryHeap::new(),
            seq: 0,
        }
    }

    /// Sends `sample` on the `kind` link at `sent_nanos`; false when the link
    /// dropped it.
    pub fn send(&mut self, kind: LinkKind, sample: OdomSample, sent_nanos: i64) -> bool {
        let link = match kind {
            LinkKind::Leader => &mut self.leader,
            LinkKind::Own => &mut self.own,
            LinkKind::ConvoyLeader => &mut self.convoy_leader,
        };
        let Some(arrival_nanos) = link.transmit(sent_nanos) else { return false };
        self.seq += 1;
        self.queue.push(Reverse(InFlight { arrival_nanos, kind, seq: self.seq, sample }));
        true
    }

    /// When the next sample in flight arrives, if any.
    pub fn next_arrival_nanos(&self) -> Option<i64> {
        self.queue.peek().map(|Reverse(m)| m.arrival_nanos)
    }

    /// The next sample that has arrived by `now_nanos`: its link, the sample
    /// and its arrival time.
    pub fn pop_arrived(&mut self, now_nanos: i64) -> Option<(LinkKind, OdomSample, i64)> {
        if self.next_arrival_nanos()? > now_nanos {
            return None;
        }
        self.queue.pop().map(|Reverse(m)| (m.kind, m.sample, m.arrival_nanos))
    }

    /// Samples lost and thinned so far, every link.
    pub fn counts(&self) -> (u64, u64) {
        let links = [&self.leader, &self.own, &self.convoy_leader];
        (links.iter().map(|l| l.lost).sum(), links.iter().map(|l| l.thinned).sum())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn link(p: LinkParams) -> Link {
        Link::new(p, 7, 1, LinkKind::Leader)
    }

    #[test]
    fn a_perfect_link_delivers_every_sample_at_once() {
        let mut l = link(LinkParams::PERFECT);
        for k in 0..1000 {
            assert_eq!(l.transmit(k * 10_000_000), Some(k * 10_000_000));
        }
    }

    #[test]
    fn loss_and_delay_have_their_configured_statistics() {
        let p = LinkParams { latency_secs: 0.05, jitter_secs: 0.01, loss: 0.1, ..LinkParams::PERFECT };
        let mut l = link(p);
        let n = 100_000;
        let delays: Vec<f64> = (0..n).filter_map(|k| l.transmit(k).map(|a| (a - k) as f64 * 1e-9)).collect();
        let lost = 1.0 - delays.len() as f64 / n as f64;
        assert!((lost - 0.1).abs() < 0.005, "{lost}");
        let mean = delays.iter().sum::<f64>() / delays.len() as f64;
        let sd = (delays.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / delays.len() as f64).sqrt();
        assert!((mean - 0.05).abs() < 2e-4 && (sd - 0.01).abs() < 2e-4, "{mean} {sd}");
        assert!(delays.iter().all(|d| *d >= 0.0));
    }

    #[test]
    fn jitter_never_makes_delay_negative_and_uniform_stays_in_its_band() {
        let p = LinkParams { latency_secs: 0.01, jitter_secs: 0.05, ..LinkParams::PERFECT };
        let mut l = link(p);
        assert!((0..10_000).all(|k| l.transmit(k).is_some_and(|a| a >= k)));
        let mut u = link(LinkParams { jitter: Jitter::Uniform, ..p });
        assert!((0..10_000).all(|k| u.transmit(k).is_some_and(|a| a >= k && a - k <= 60_000_000)));
    }

    #[test]
    fn bursts_lose_samples_in_runs() {
        let burst = Burst { enter: 0.01, leave: 0.3, loss: 0.8 };
        let mut l = link(LinkParams { burst: Some(burst), ..LinkParams::PERFECT });
        let got: Vec<bool> = (0..200_000).map(|k| l.transmit(k).is_some()).collect();
        let lost = got.iter().filter(|g| !**g).count() as f64 / got.len() as f64;
        // Stationary bad share enter/(enter+leave) = 1/31, times 0.8.
        assert!((lost - 0.8 / 31.0).abs() < 0.004, "{lost}");
        // A loss is followed by another far more often than 2.6 %.
        let pairs = got.windows(2).filter(|w| !w[0]).count() as f64;
        let both = got.windows(2).filter(|w| !w[0] && !w[1]).count() as f64;
        assert!(both / pairs > 0.4, "{}", both / pairs);
    }

    #[test]
    fn a_lower_odometry_rate_passes_one_sample_in_five() {
        let mut l = link(LinkParams { odom_rate_hz: Some(20.0), ..LinkParams::PERFECT });
        let passed: Vec<i64> = (0..100).filter_map(|k| l.transmit(k * 10_000_000)).collect();
        assert_eq!(passed.len(), 20);
        assert!(passed.windows(2).all(|w| w[1] - w[0] == 50_000_000));
    }

    #[test]
    fn clocks_offset_and_drift() {
        let c = ClockParams { offset_secs: 0.5, drift_ppm: 200.0 };
        assert_eq!(c.local_nanos(0), 500_000_000);
        assert_eq!(c.local_nanos(10_000_000_000), 10_502_000_000);
    }
}

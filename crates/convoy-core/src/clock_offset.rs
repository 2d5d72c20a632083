//! How far another process's clock is from ours, estimated from its stamped
//! samples alone, so a follower can predict a sample to "now" without
//! synchronised clocks.
//!
//! Each sample gives `d = received − stamp`: the offset between the two
//! clocks plus that sample's one-way delay. Delays are never negative and
//! are often near their minimum, so the minimum of `d` over recent samples
//! is the offset plus the *minimum* one-way delay. That minimum delay is what
//! the estimate leaves out: a sample's predicted age, `d − estimate`, counts
//! only the delay above the minimum (jitter, a lost sample's wait, the
//! follower's own scheduling), never the minimum itself. On one host the
//! minimum is tens of microseconds; across a network it is the link's
//! latency, which prediction then does not make up for.
//!
//! The minimum is taken over windows of [`OffsetSettings::window_secs`] of
//! our own time, and the last [`WINDOWS`] windows' minima are kept. Two
//! clocks drift apart (crystals differ by tens of ppm), so the estimate is a
//! line through time: the one that lies below every kept minimum (no delay
//! is negative) and as close to them as it can, the lower envelope that
//! one-way-delay clock-skew estimation uses. Its slope is the drift, taken
//! only over minima at least [`MIN_DRIFT_SPAN_SECS`] apart: a slope from two
//! minima a period apart would read scheduling jitter of 50 µs as thousands
//! of ppm. A window whose samples all came late (a receiver that fell behind
//! for a while) lies above the line and does not move it. Before there is
//! such a span, the estimate is the lowest minimum.
//!
//! A sample that arrives more than [`OffsetSettings::jump_secs`] below the
//! line means the offset jumped (a clock was stepped): no delay is negative.
//! A window whose minimum lies that far above it may be a step too, or a
//! second in which every sample came late (on a busy host, one follower's
//! leader samples all came 50-100 ms late for a window, then on time again;
//! on a saturated one, for two or three windows in a row): it counts as a
//! jump only once [`CONFIRM_WINDOWS`] windows in a row lie off the line at
//! one new level, their distances above it within
//! [`OffsetSettings::jump_secs`]` / 5` of each other. A stepped clock moves
//! every later minimum by the same amount; late samples often come late by
//! amounts that differ from window to window (not always: a starved receiver
//! can hold one backlog for seconds, which no estimate from stamps alone can
//! tell from a step; see docs/clocks.md). Until then those windows are left
//! out of the line, and prediction goes on from the line, which predicts
//! nothing for a sample that late. A slope
//! beyond [`OffsetSettings::max_drift_ppm`], by more than what the minima's
//! own spread over their span leaves uncertain, in [`CONFIRM_WINDOWS`]
//! windows in a row, means a clock runs too fast or too slow to trust (a
//! rise of the delay level over a few windows tilts the line for a moment;
//! a clock that runs fast keeps it tilted). Either way the estimate is
//! unreliable: the follower says so once and stops predicting that source
//! until two windows agree again.

use std::collections::VecDeque;

/// How many windows' minima the estimate's line rests on (8 s of 1 s windows).
pub const WINDOWS: usize = 8;

/// The shortest span of minima a drift is measured over, seconds.
pub const MIN_DRIFT_SPAN_SECS: f64 = 2.0;

/// How many windows in a row confirm a jump above the line, or a drift
/// beyond the bound (see the module's notes).
pub const CONFIRM_WINDOWS: usize = 3;

/// The estimator's bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffsetSettings {
    /// The length of one window the minimum is taken over, seconds of our clock.
    pub window_secs: f64,
    /// A change of the offset larger than this is a jump, seconds.
    pub jump_secs: f64,
    /// A drift between the clocks faster than this is unreliable, parts per million.
    pub max_drift_ppm: f64,
}

impl Default for OffsetSettings {
    /// 1 s windows, jumps above 50 ms, drift above 5000 ppm (5 ms per
    /// second: crystals drift by tens of ppm and NTP slews at most 500).
    fn default() -> Self {
        Self { window_secs: 1.0, jump_secs: 0.05, max_drift_ppm: 5000.0 }
    }
}

/// Whether the estimate can be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OffsetStatus {
    /// No sample yet.
    Unknown,
    /// Samples within the first window: the running minimum is used, not yet checked for drift.
    Estimating,
    /// Two windows agreed.
    Reliable,
    /// The offset jumped or drifts too fast; not used until two windows agree again.
    Unreliable,
}

impl OffsetStatus {
    /// "unknown", "estimating", "reliable" or "unreliable".
    pub fn name(self) -> &'static str {
        match self {
            OffsetStatus::Unknown => "unknown",
            OffsetStatus::Estimating => "estimating",
            OffsetStatus::Reliable => "reliable",
            OffsetStatus::Unreliable => "unreliable",
        }
    }
}

/// What changed in the estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OffsetChange {
    /// The offset jumped by this much (positive: our clock moved ahead, or the source's back), seconds.
    Jumped {
        /// The jump, seconds.
        by_secs: f64,
    },
    /// The clocks drift apart faster than the bound, parts per million.
    Drifting {
        /// The measured drift.
        ppm: f64,
    },
    /// Two windows agree (first time, or again after being unreliable).
    Settled {
        /// The estimate: offset plus the minimum one-way delay, seconds.
        offset_secs: f64,
    },
}

impl std::fmt::Display for OffsetChange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            OffsetChange::Jumped { by_secs } => write!(
                f,
                "clock offset jumped by {by_secs:+.3} s; predicting from arrival only until two windows agree"
            ),
            OffsetChange::Drifting { ppm } => write!(
                f,
                "clocks drift apart at {ppm:+.0} ppm, beyond the bound; predicting from arrival only until two windows agree"
            ),
            OffsetChange::Settled { offset_secs } => {
                write!(f, "clock offset {offset_secs:+.6} s (offset plus the minimum one-way delay); predicting")
            }
        }
    }
}

/// The lowest `received − stamp` of a window, and when it was received.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Minimum {
    d_nanos: i64,
    at_nanos: i64,
}

/// The estimator of one source's clock offset.
#[derive(Debug, Clone)]
pub struct ClockOffset {
    settings: OffsetSettings,
    window_nanos: i64,
    jump_nanos: i64,
    window_start: Option<i64>,
    current: Option<Minimum>,
    /// The last windows' minima, oldest first.
    minima: VecDeque<Minimum>,
    /// The line through them (see the module's notes); `None` before a window is complete.
    line: Option<Line>,
    /// The last windows' minima above the line by more than a jump, at one
    /// level, oldest first, each with how far above it lay: a step once
    /// [`CONFIRM_WINDOWS`] of them are in a row, late samples if not.
    suspects: Vec<(Minimum, i64)>,
    /// How many windows in a row measured a drift beyond the bound.
    drifting_windows: usize,
    last_received: i64,
    status: OffsetStatus,
}

/// The estimate's line: `d` at our time `at_nanos`, changing by `ppm`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Line {
    at_nanos: i64,
    d_nanos: i64,
    ppm: f64,
    /// How far the slope is uncertain, ppm: the minima's largest distance
    /// above the line over their span (0 while the line is flat).
    uncertainty_ppm: f64,
}

impl Line {
    fn at(&self, at_nanos: i64) -> i64 {
        self.d_nanos + ((at_nanos - self.at_nanos) as f64 * self.ppm * 1e-6).round() as i64
    }

    /// The line below every minimum and closest to them on the whole (the
    /// least sum of distances above it), where they span at least
    /// `min_span_nanos`; otherwise flat at the lowest of them.
    fn under(minima: &VecDeque<Minimum>, min_span_nanos: i64) -> Option<Self> {
        let lowest = *minima.iter().min_by_key(|m| m.d_nanos)?;
        let flat = Line { at_nanos: lowest.at_nanos, d_nanos: lowest.d_nanos, ppm: 0.0, uncertainty_ppm: 0.0 };
        let (first, last) = (minima.front()?, minima.back()?);
        let span = last.at_nanos - first.at_nanos;
        if span < min_span_nanos {
            return Some(flat);
        }
        let mut best: Option<(f64, Line)> = None;
        for (i, a) in minima.iter().enumerate() {
            for b in minima.iter().skip(i + 1) {
                if b.at_nanos == a.at_nanos {
                    continue;
                }
                let slope = (b.d_nanos - a.d_nanos) as f64 / (b.at_nanos - a.at_nanos) as f64;
                let height =
                    |m: &Minimum| m.d_nanos as f64 - (a.d_nanos as f64 + slope * (m.at_nanos - a.at_nanos) as f64);
                // Below every minimum (to the rounding of a nanosecond).
                if minima.iter().any(|m| height(m) < -1.0) {
                    continue;
                }
                let sum: f64 = minima.iter().map(height).sum();
                if best.is_none_or(|(s, _)| sum < s) {
                    let spread = minima.iter().map(height).fold(0.0, f64::max);
                    let line = Line {
                        at_nanos: a.at_nanos,
                        d_nanos: a.d_nanos,
                        ppm: slope * 1e6,
                        uncertainty_ppm: spread / span as f64 * 1e6,
                    };
                    best = Some((sum, line));
                }
            }
        }
        Some(best.map_or(flat, |(_, line)| line))
    }
}

impl ClockOffset {
    /// An estimator with no samples yet.
    pub fn new(settings: OffsetSettings) -> Self {
        Self {
            settings,
            window_nanos: ((settings.window_secs * 1e9).round() as i64).max(1),
            jump_nanos: (settings.jump_secs * 1e9).round() as i64,
            window_start: None,
            current: None,
            minima: VecDeque::with_capacity(WINDOWS + 1),
            line: None,
            suspects: Vec::with_capacity(CONFIRM_WINDOWS),
            drifting_windows: 0,
            last_received: 0,
            status: OffsetStatus::Unknown,
        }
    }

    /// The drift between the clocks over the last windows, ppm (positive:
    /// the source's clock runs slower than ours); `None` before their minima
    /// span [`MIN_DRIFT_SPAN_SECS`].
    pub fn drift_ppm(&self) -> Option<f64> {
        let (first, last) = (self.minima.front()?, self.minima.back()?);
        let spans = last.at_nanos - first.at_nanos >= self.min_span_nanos();
        self.line.filter(|_| spans).map(|l| l.ppm)
    }

    fn min_span_nanos(&self) -> i64 {
        (MIN_DRIFT_SPAN_SECS * 1e9).round() as i64
    }

    /// The estimate at `at_nanos` of our clock, `received − stamp` at its
    /// minimum: the source's clock then reads `at − estimate` (less the
    /// minimum delay), nanoseconds. A sample of the window under way that
    /// lies below the line lowers it (no delay is negative).
    pub fn estimate_at(&self, at_nanos: i64) -> Option<i64> {
        let ppm = self.line.map_or(0.0, |l| l.ppm);
        let current = self.current.map(|c| c.d_nanos + ((at_nanos - c.at_nanos) as f64 * ppm * 1e-6).round() as i64);
        match (self.line.map(|l| l.at(at_nanos)), current) {
            (Some(l), Some(c)) => Some(l.min(c)),
            (l, c) => l.or(c),
        }
    }

    /// The minimum `received − stamp` of each of the last complete windows,
    /// oldest first, nanoseconds (what the estimate's line goes through).
    pub fn window_minima_nanos(&self) -> impl DoubleEndedIterator<Item = i64> + '_ {
        self.minima.iter().map(|m| m.d_nanos)
    }

    /// The estimate at the last sample's arrival, nanoseconds.
    pub fn estimate_nanos(&self) -> Option<i64> {
        self.estimate_at(self.last_received)
    }

    /// The state of the estimate.
    pub fn status(&self) -> OffsetStatus {
        self.status
    }

    /// The estimate, when it may be used for prediction.
    pub fn usable_nanos(&self) -> Option<i64> {
        self.usable_at(self.last_received)
    }

    fn usable_at(&self, at_nanos: i64) -> Option<i64> {
        match self.status {
            OffsetStatus::Estimating | OffsetStatus::Reliable => self.estimate_at(at_nanos),
            OffsetStatus::Unknown | OffsetStatus::Unreliable => None,
        }
    }

    /// How much longer than the minimum delay a sample stamped `stamp_nanos`
    /// and received at `received_nanos` took to arrive: what prediction may
    /// add to the time since it arrived. `None` while the estimate is not
    /// usable, or when the sample is later than [`OffsetSettings::jump_secs`]
    /// (a clock step not yet confirmed, or a stall: unknown either way).
    pub fn excess_delay_nanos(&self, stamp_nanos: i64, received_nanos: i64) -> Option<i64> {
        let excess = received_nanos.saturating_sub(stamp_nanos) - self.usable_at(received_nanos)?;
        (excess <= self.jump_nanos).then_some(excess.max(0))
    }

    fn restart(&mut self, d: i64, received_nanos: i64) {
        self.minima.clear();
        self.line = None;
        self.suspects.clear();
        self.drifting_windows = 0;
        self.current = Some(Minimum { d_nanos: d, at_nanos: received_nanos });
        self.window_start = Some(received_nanos);
    }

    /// Takes a sample stamped `stamp_nanos` (the source's clock) that arrived
    /// at `received_nanos` (ours); returns what changed, if anything.
    pub fn observe(&mut self, stamp_nanos: i64, received_nanos: i64) -> Option<OffsetChange> {
        let d = received_nanos.saturating_sub(stamp_nanos);
        let silent = received_nanos - self.last_received > 2 * self.window_nanos;
        self.last_received = received_nanos;
        // After a silence longer than two windows (a source that stopped, a
        // network that came back), the old windows say nothing of the new
        // samples, whose first ones may come in a burst: start again.
        if silent && self.window_start.is_some() {
            self.restart(d, received_nanos);
            self.status = OffsetStatus::Estimating;
            return None;
        }
        let Some(start) = self.window_start else {
            self.restart(d, received_nanos);
            self.status = OffsetStatus::Estimating;
            return None;
        };
        // No delay is negative: a sample far below the estimate means a clock stepped.
        if let Some(e) = self.estimate_at(received_nanos) {
            if d < e - self.jump_nanos {
                self.restart(d, received_nanos);
                return self.unreliable(OffsetChange::Jumped { by_secs: (d - e) as f64 * 1e-9 });
            }
        }
        let sample = Minimum { d_nanos: d, at_nanos: received_nanos };
        if self.current.is_none_or(|m| d < m.d_nanos) {
            self.current = Some(sample);
        }
        if received_nanos - start < self.window_nanos {
            return None;
        }
        // A window is complete: compare its minimum with the line so far.
        let current = self.current.take().unwrap_or(sample);
        self.window_start = Some(received_nanos);
        let predicted = self.line.map(|l| l.at(current.at_nanos));
        if let Some(change) = predicted.map(|p| current.d_nanos - p) {
            if change.abs() > self.jump_nanos {
                return self.off_the_line(current, change);
            }
        }
        // Back on the line: the windows before that were off it only came late.
        self.suspects.clear();
        self.minima.push_back(current);
        if self.minima.len() > WINDOWS {
            self.minima.pop_front();
        }
        self.line = Line::under(&self.minima, self.min_span_nanos());
        predicted?;
        if let Some(line) = self.line.filter(|l| l.ppm.abs() - l.uncertainty_ppm > self.settings.max_drift_ppm) {
            self.drifting_windows += 1;
            if self.drifting_windows >= CONFIRM_WINDOWS {
                return self.unreliable(OffsetChange::Drifting { ppm: line.ppm });
            }
        } else {
            self.drifting_windows = 0;
        }
        match self.status {
            OffsetStatus::Reliable => None,
            _ => {
                self.status = OffsetStatus::Reliable;
                let offset = self.estimate_at(received_nanos).unwrap_or(current.d_nanos);
                Some(OffsetChange::Settled { offset_secs: offset as f64 * 1e-9 })
            }
        }
    }

    /// A window whose minimum lies `change` off the line, by more than a
    /// jump: kept aside while it may be late samples; the offset jumped once
    /// [`CONFIRM_WINDOWS`] such windows in a row agree on the new level.
    fn off_the_line(&mut self, current: Minimum, change: i64) -> Option<OffsetChange> {
        // Compared by their distances from the line, so that a drift within
        // the bound does not part the windows of one step.
        let agree_nanos = self.jump_nanos / 5;
        let (low, high) =
            self.suspects.iter().map(|&(_, by)| by).fold((change, change), |(lo, hi), by| (lo.min(by), hi.max(by)));
        if high - low > agree_nanos {
            // Late by another amount than the windows before: not one level.
            self.suspects.clear();
        }
        self.suspects.push((current, change));
        if self.suspects.len() < CONFIRM_WINDOWS {
            return None;
        }
        // Windows in a row at one new level: the offset jumped. Only they
        // count now: the old level no longer holds.
        let by = self.suspects[0].1;
        self.minima.clear();
        self.minima.extend(self.suspects.drain(..).map(|(m, _)| m));
        self.drifting_windows = 0;
        self.line = Line::under(&self.minima, self.min_span_nanos());
        self.unreliable(OffsetChange::Jumped { by_secs: by as f64 * 1e-9 })
    }

    fn unreliable(&mut self, change: OffsetChange) -> Option<OffsetChange> {
        let was = self.status;
        self.status = OffsetStatus::Unreliable;
        (was != OffsetStatus::Unreliable).then_some(change)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: i64 = 1_000_000;

    /// Samples every 10 ms from a source whose clock is `offset` behind ours
    /// and runs slower by `ppm`, with a delay of 1 ms plus up to 2 ms; our
    /// clock reads `step` ahead of the true time.
    fn feed_stepped(
        c: &mut ClockOffset,
        ms: std::ops::Range<i64>,
        offset: i64,
        ppm: f64,
        step: i64,
    ) -> Vec<OffsetChange> {
        let mut changes = Vec::new();
        for k in ms.step_by(10) {
            let ours = k * MS;
            let theirs = ours - offset - (ours as f64 * ppm * 1e-6) as i64;
            let delay = MS + (k * 7919 % 3) * MS;
            changes.extend(c.observe(theirs, ours + delay + step));
        }
        changes
    }

    fn feed(c: &mut ClockOffset, from_ms: i64, to_ms: i64, offset: i64, ppm: f64) -> Vec<OffsetChange> {
        feed_stepped(c, from_ms..to_ms, offset, ppm, 0)
    }

    #[test]
    fn the_estimate_is_the_offset_plus_the_minimum_delay_whatever_the_offset() {
        for offset in [-5000 * MS, -500 * MS, 0, 500 * MS, 5000 * MS] {
            let mut c = ClockOffset::new(OffsetSettings::default());
            let changes = feed(&mut c, 0, 3000, offset, 0.0);
            assert_eq!(changes.len(), 1, "{changes:?}");
            assert!(matches!(changes[0], OffsetChange::Settled { .. }));
            assert_eq!(c.status(), OffsetStatus::Reliable);
            assert_eq!(c.usable_nanos(), Some(offset + MS));
        }
    }

    #[test]
    fn a_drift_of_500_ppm_is_measured_and_followed_without_lag() {
        let mut c = ClockOffset::new(OffsetSettings::default());
        let changes = feed(&mut c, 0, 60_000, 0, 500.0);
        assert!(changes.iter().all(|c| matches!(c, OffsetChange::Settled { .. })), "{changes:?}");
        // At 60 s the source is 30 ms behind: the line through the windows' minima is there.
        let e = c.usable_nanos().expect("reliable") - MS;
        assert!((30 * MS - e).abs() <= MS / 10, "{e}");
        let ppm = c.drift_ppm().expect("measured");
        assert!((ppm - 500.0).abs() < 10.0, "{ppm}");
    }

    #[test]
    fn a_step_of_either_clock_is_said_once_and_prediction_waits_until_two_windows_agree() {
        let mut c = ClockOffset::new(OffsetSettings::default());
        feed(&mut c, 0, 3000, 0, 0.0);
        // Our clock steps 1 s ahead: every sample now looks 1 s late, noticed
        // at the end of the third window at the new level (the first two could
        // have been seconds of late samples). (A step of more than two
        // windows looks like a silence, after which the estimate starts again.)
        let changes = feed_stepped(&mut c, 3000..8000, 0, 0.0, 1000 * MS);
        assert!(matches!(changes[0], OffsetChange::Jumped { by_secs } if (by_secs - 1.0).abs() < 0.01), "{changes:?}");
        assert!(matches!(changes[1], OffsetChange::Settled { .. }), "{changes:?}");
        assert_eq!(c.usable_nanos(), Some(1000 * MS + MS));
        // A sample 2 ms later than the fastest is 2 ms of excess delay; one 1 s late is unknown.
        assert_eq!(c.excess_delay_nanos(0, 1003 * MS), Some(2 * MS));
        assert_eq!(c.excess_delay_nanos(0, 2003 * MS), None);
        // The source's clock steps 1 s ahead: a sample below any delay, noticed at once.
        let ours = 8000 * MS;
        let change = c.observe(ours + 1000 * MS, ours + 1000 * MS + MS);
        assert!(matches!(change, Some(OffsetChange::Jumped { by_secs }) if (by_secs + 1.0).abs() < 0.01), "{change:?}");
        assert_eq!(c.usable_nanos(), None);
    }

    #[test]
    fn after_a_silence_the_estimate_starts_again_without_a_false_alarm() {
        let mut c = ClockOffset::new(OffsetSettings::default());
        feed(&mut c, 0, 3000, 0, 0.0);
        // 10 s of nothing, then samples that queued up arrive 20 ms late at first.
        let changes: Vec<_> =
            (0..5).filter_map(|k| c.observe((13_000 + 10 * k) * MS, (13_021 + 10 * k) * MS)).collect();
        assert!(changes.is_empty(), "{changes:?}");
        assert_eq!(c.status(), OffsetStatus::Estimating);
        let changes = feed(&mut c, 13_050, 16_000, 0, 0.0);
        assert!(changes.iter().all(|c| matches!(c, OffsetChange::Settled { .. })), "{changes:?}");
        assert_eq!(c.usable_nanos(), Some(MS));
    }

    /// A real trace of one host (tests/data/one-host-receive-delays.txt):
    /// one clock, delays from 0 to 150 ms above their least (a start-up
    /// backlog, then scheduling jitter of tenths of a millisecond). The
    /// estimator of before measured drift between two windows' minima whose
    /// samples were 9.8 ms apart and called it −24 385 ppm; this one says
    /// nothing but that it settled, and measures no drift.
    #[test]
    fn scheduling_jitter_on_one_host_is_no_drift_in_a_recorded_trace() {
        let trace = include_str!("../tests/data/one-host-receive-delays.txt");
        let offset = 1_797_520_000 * 1_000 * MS;
        let mut c = ClockOffset::new(OffsetSettings::default());
        let mut changes = Vec::new();
        for line in trace.lines().filter(|l| !l.starts_with('#')) {
            let (k, us) = line.split_once(' ').expect("two fields");
            let (k, us): (i64, i64) = (k.parse().expect("step"), us.parse().expect("delay"));
            let stamp = k * 10 * MS;
            changes.extend(c.observe(stamp, stamp + offset + 200_000 + us * 1000));
        }
        assert!(changes.iter().all(|c| matches!(c, OffsetChange::Settled { .. })), "{changes:?}");
        assert_eq!(c.status(), OffsetStatus::Reliable);
        let ppm = c.drift_ppm().expect("measured");
        assert!(ppm.abs() < 50.0, "{ppm} ppm on one clock");
        let excess = c.usable_nanos().expect("reliable") - (offset + 200_000);
        assert!((0..500_000).contains(&excess), "{excess} ns above the least delay");
    }

    /// Adversarial jitter: each window's minimum is its last sample, 50 µs,
    /// or the next window's first, 150 µs, 10 ms later. Between those two
    /// alone the offset rises 100 µs in 10 ms, 10 000 ppm; over seconds it
    /// does not move.
    #[test]
    fn minima_a_period_apart_are_no_drift() {
        let mut c = ClockOffset::new(OffsetSettings::default());
        let mut changes = Vec::new();
        for k in 0..3000i64 {
            let (window, at) = (k / 100, k % 100);
            let delay = match (window % 2, at) {
                (1, 99) => 50_000,
                (0, 0) if window > 0 => 150_000,
                _ => 300_000,
            };
            changes.extend(c.observe(k * 10 * MS, k * 10 * MS + delay));
        }
        assert!(changes.iter().all(|c| matches!(c, OffsetChange::Settled { .. })), "{changes:?}");
        assert!(c.drift_ppm().expect("measured").abs() < 100.0, "{:?}", c.drift_ppm());
    }

    /// A receiver that falls behind for a whole window (every sample of it
    /// 40 ms late, under the jump bound) is no drift and no jump, and the
    /// estimate stays at the minimum delay.
    #[test]
    fn a_window_of_late_samples_moves_nothing() {
        let mut c = ClockOffset::new(OffsetSettings::default());
        let mut changes = feed(&mut c, 0, 5000, 0, 0.0);
        for k in (5000..6000).step_by(10) {
            changes.extend(c.observe(k * MS, (k + 40) * MS));
        }
        changes.extend(feed(&mut c, 6000, 9000, 0, 0.0));
        assert!(changes.iter().all(|c| matches!(c, OffsetChange::Settled { .. })), "{changes:?}");
        assert_eq!(c.usable_nanos(), Some(MS));
    }

    /// A window in which every sample came 97 ms late, over the jump bound
    /// (one follower's leader samples did so in a launch of 100 robots on
    /// one host, then came on time again), is no jump: nothing is said, the
    /// estimate stays at the minimum delay, and the late samples are not
    /// predicted from meanwhile.
    #[test]
    fn one_window_of_samples_later_than_a_jump_is_no_jump() {
        let mut c = ClockOffset::new(OffsetSettings::default());
        let mut changes = feed(&mut c, 0, 5000, 0, 0.0);
        for k in (5000..6000).step_by(10) {
            changes.extend(c.observe(k * MS, (k + 97) * MS));
            assert_eq!(c.excess_delay_nanos(k * MS, (k + 97) * MS), None, "{k}");
        }
        changes.extend(feed(&mut c, 6000, 9000, 0, 0.0));
        assert!(changes.iter().all(|c| matches!(c, OffsetChange::Settled { .. })), "{changes:?}");
        assert_eq!(changes.len(), 1, "{changes:?}");
        assert_eq!(c.status(), OffsetStatus::Reliable);
        assert_eq!(c.usable_nanos(), Some(MS));
    }

    /// A saturated host (100 robots on 2 cores): the delay level rises and
    /// falls by tens of milliseconds over several windows, under the jump
    /// bound, or lies over it for two or three windows at levels that differ.
    /// The estimator before this rule read the first as drifts of 9 000 to
    /// 12 000 ppm and `[97, 62, 130]` as a jump of 62 ms; nothing is said now
    /// but that it settled, and the estimate stays at the minimum delay.
    #[test]
    fn a_delay_level_that_rises_and_falls_over_seconds_is_no_drift_and_no_jump() {
        for levels_ms in
            [&[20, 40, 45, 30, 10][..], &[10, 20, 30, 40, 45, 45, 30], &[45, 45, 45, 45, 20], &[97, 62, 130], &[80, 80]]
        {
            let mut c = ClockOffset::new(OffsetSettings::default());
            let mut changes = feed(&mut c, 0, 8000, 0, 0.0);
            let mut k = 800;
            for level in levels_ms {
                for _ in 0..100 {
                    // 1 ms of least delay, the window's level and up to 6 ms of jitter.
                    changes.extend(c.observe(k * 10 * MS, k * 10 * MS + MS + level * MS + (k % 7) * MS));
                    k += 1;
                }
            }
            changes.extend(feed(&mut c, k * 10, k * 10 + 10_000, 0, 0.0));
            assert!(matches!(changes[..], [OffsetChange::Settled { .. }]), "{levels_ms:?}: {changes:?}");
            assert_eq!(c.usable_nanos(), Some(MS), "{levels_ms:?}");
        }
    }

    #[test]
    fn a_clock_that_runs_far_too_fast_is_unreliable() {
        let mut c = ClockOffset::new(OffsetSettings::default());
        let changes = feed(&mut c, 0, 7000, 0, 20_000.0);
        assert!(
            matches!(changes.last(), Some(OffsetChange::Drifting { ppm }) if (ppm - 20_000.0).abs() < 1000.0),
            "{changes:?}"
        );
        assert_eq!(c.usable_nanos(), None);
    }
}

#[cfg(test)]
mod probe {
    use super::*;
    const MS: i64 = 1_000_000;
    #[test]
    fn probe_levels() {
        // settle 8 s at 1 ms, then window levels (ms above) per second, then back.
        for levels in [
            vec![20, 40, 45, 30, 10],
            vec![10, 20, 30, 40, 45, 45, 30],
            vec![45, 45, 45, 45, 20],
            vec![30, 45, 49, 49, 49, 49, 49],
            vec![80, 80],
            vec![97, 62, 130],
        ] {
            let mut c = ClockOffset::new(OffsetSettings::default());
            let mut changes = Vec::new();
            let mut k = 0i64;
            for _ in 0..800 {
                changes.extend(c.observe(k * 10 * MS, k * 10 * MS + MS));
                k += 1;
            }
            for l in &levels {
                for _ in 0..100 {
                    changes.extend(c.observe(k * 10 * MS, k * 10 * MS + MS + l * MS + (k % 7) * MS));
                    k += 1;
                }
            }
            for _ in 0..1000 {
                changes.extend(c.observe(k * 10 * MS, k * 10 * MS + MS));
                k += 1;
            }
            eprintln!("{levels:?}: {changes:?}");
        }
    }
}

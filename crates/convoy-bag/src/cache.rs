//! The recorder's snapshot buffer: the newest messages in memory, bounded by
//! their bytes and by the span of their log times, written to the bag only
//! when a snapshot is asked for (`ros2 bag record --snapshot-mode` with
//! `--max-cache-size` and `--max-cache-duration`).
//!
//! ```
//! use convoy_bag::cache::{CachedMessage, SnapshotCache};
//! use convoy_bag::TopicId;
//!
//! // 1 s of messages, however many bytes.
//! let mut cache = SnapshotCache::new(0, 1_000_000_000)?;
//! for k in 0..30u64 {
//!     let m = CachedMessage { topic: TopicId(0), log_time_ns: k * 100_000_000, publish_time_ns: 0, data: vec![0; 8] };
//!     cache.push(m);
//! }
//! // A snapshot at 2.95 s holds what was logged from 1.95 s on: 2.0 s to 2.9 s.
//! let snap = cache.take(2_950_000_000);
//! assert_eq!(snap.len(), 10);
//! assert_eq!(snap[0].log_time_ns, 2_000_000_000);
//! assert!(cache.is_empty());
//! # Ok::<(), convoy_bag::Error>(())
//! ```

use std::collections::VecDeque;

use crate::error::{Error, Result};
use crate::writer::TopicId;

/// One message held for a snapshot.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CachedMessage {
    /// Its topic in the bag.
    pub topic: TopicId,
    /// When it was received, ns since the epoch.
    pub log_time_ns: u64,
    /// When it was published, ns since the epoch.
    pub publish_time_ns: u64,
    /// Its CDR payload.
    pub data: Vec<u8>,
}

/// A circular buffer of messages in arrival order. A message that would take
/// the buffer past `max_bytes` (of payload), or whose log time is more than
/// `max_duration_ns` older than the newest one's, is dropped from the old end.
/// A bound of 0 is no bound; at least one must be set.
#[derive(Debug)]
pub struct SnapshotCache {
    max_bytes: u64,
    max_duration_ns: u64,
    bytes: u64,
    messages: VecDeque<CachedMessage>,
    dropped: u64,
}

impl SnapshotCache {
    /// An empty buffer; an error if both bounds are 0 (it would grow without end).
    pub fn new(max_bytes: u64, max_duration_ns: u64) -> Result<Self> {
        if max_bytes == 0 && max_duration_ns == 0 {
            return Err(Error::BadOption {
                option: "--max-cache-size, --max-cache-duration".to_owned(),
                reason: "snapshot mode needs a bound: give a size > 0 bytes or a duration > 0 s".to_owned(),
            });
        }
        Ok(SnapshotCache { max_bytes, max_duration_ns, bytes: 0, messages: VecDeque::new(), dropped: 0 })
    }

    /// Holds a message, dropping the oldest ones past either bound.
    pub fn push(&mut self, message: CachedMessage) {
        let newest_ns = message.log_time_ns;
        self.bytes += message.data.len() as u64;
        self.messages.push_back(message);
        while let Some(old) = self.messages.front() {
            let over_size = self.max_bytes > 0 && self.bytes > self.max_bytes && self.messages.len() > 1;
            if !(over_size || self.too_old(old.log_time_ns, newest_ns)) {
                break;
            }
            self.drop_oldest();
        }
    }

    fn too_old(&self, log_time_ns: u64, now_ns: u64) -> bool {
        self.max_duration_ns > 0 && now_ns.saturating_sub(log_time_ns) > self.max_duration_ns
    }

    fn drop_oldest(&mut self) {
        if let Some(m) = self.messages.pop_front() {
            self.bytes -= m.data.len() as u64;
            self.dropped += 1;
        }
    }

    /// Empties the buffer into a snapshot taken at `now_ns`: what it holds,
    /// less what is more than the duration bound older than `now_ns`
    /// (wherever it sits: samples of different topics arrive a little out of
    /// log-time order).
    pub fn take(&mut self, now_ns: u64) -> Vec<CachedMessage> {
        self.bytes = 0;
        let held = std::mem::take(&mut self.messages);
        let (kept, old): (Vec<_>, Vec<_>) = held.into_iter().partition(|m| !self.too_old(m.log_time_ns, now_ns));
        self.dropped += old.len() as u64;
        kept
    }

    /// Messages held.
    pub fn len(&self) -> usize {
        self.messages.len()
    }

    /// True if it holds nothing.
    pub fn is_empty(&self) -> bool {
        self.messages.is_empty()
    }

    /// Payload bytes held.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Messages dropped from the old end so far (never written).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(t_ms: u64, len: usize) -> CachedMessage {
        CachedMessage { topic: TopicId(0), log_time_ns: t_ms * 1_000_000, publish_time_ns: 0, data: vec![1; len] }
    }

    #[test]
    fn the_size_bound_keeps_the_newest_bytes() {
        let mut c = SnapshotCache::new(100, 0).expect("bounded");
        for t in 0..10 {
            c.push(msg(t, 30));
        }
        assert_eq!(c.len(), 3);
        assert_eq!(c.bytes(), 90);
        assert_eq!(c.dropped(), 7);
        let snap = c.take(1_000_000_000);
        assert_eq!(snap.iter().map(|m| m.log_time_ns / 1_000_000).collect::<Vec<_>>(), [7, 8, 9]);
        assert_eq!((c.len(), c.bytes()), (0, 0));
    }

    #[test]
    fn one_message_larger_than_the_bound_is_kept_alone() {
        let mut c = SnapshotCache::new(10, 0).expect("bounded");
        c.push(msg(0, 5));
        c.push(msg(1, 50));
        assert_eq!(c.len(), 1);
        assert_eq!(c.take(0)[0].data.len(), 50);
    }

    #[test]
    fn the_duration_bound_counts_back_from_the_newest_and_from_the_trigger() {
        let mut c = SnapshotCache::new(0, 500_000_000).expect("bounded");
        for t in (0..=2000).step_by(10) {
            c.push(msg(t, 1));
        }
        // Held: 1500 ms to 2000 ms, both ends inclusive.
        assert_eq!(c.len(), 51);
        // Triggered 200 ms after the last message: 1700 ms to 2000 ms.
        let snap = c.take(2_200_000_000);
        assert_eq!(snap.first().map(|m| m.log_time_ns), Some(1_700_000_000));
        assert_eq!(snap.len(), 31);
        // The next snapshot starts afresh.
        c.push(msg(2500, 1));
        assert_eq!(c.take(2_500_000_000).len(), 1);
    }

    #[test]
    fn a_snapshot_leaves_out_an_old_message_that_arrived_late() {
        let mut c = SnapshotCache::new(0, 1_000_000_000).expect("bounded");
        c.push(msg(1500, 1));
        // Logged earlier on another topic, handed over after.
        c.push(msg(900, 1));
        c.push(msg(2000, 1));
        let snap = c.take(2_000_000_000);
        assert_eq!(snap.iter().map(|m| m.log_time_ns / 1_000_000).collect::<Vec<_>>(), [1500, 2000]);
        assert_eq!(c.dropped(), 1);
    }

    #[test]
    fn both_bounds_apply_and_none_is_refused() {
        let mut c = SnapshotCache::new(25, 1_000_000_000).expect("bounded");
        for t in 0..5 {
            c.push(msg(t, 10));
        }
        assert_eq!(c.len(), 2, "the size bound bites first");
        let e = SnapshotCache::new(0, 0).expect_err("unbounded").to_string();
        assert!(e.contains("--max-cache-size") && e.contains("needs a bound"), "{e}");
    }
}

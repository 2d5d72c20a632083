//! The plant's step ticker. tokio's timers have a resolution of one
//! millisecond (its timer wheel, and the millisecond timeout of the
//! `epoll_wait` it parks in), so a 100 Hz plant on `tokio::time::interval`
//! stepped about a millisecond after each step was due (BENCHMARKS.md), a
//! tenth of its period, and that lateness is part of every robot's loop. On
//! Linux the ticker is a `timerfd` in the runtime's reactor instead: the
//! kernel wakes the plant within its timer slack (50 µs by default) of each
//! step.

use std::time::Duration;

/// What a ticker does with the ticks missed while the plant was busy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Missed {
    /// They come at once, one after the other (tokio's `Burst`): a plant on
    /// the wall clock catches up with its time base rather than skip steps.
    Burst,
    /// One tick comes, and the next a whole period after it (tokio's
    /// `Delay`): on simulated time the plant's steps are the clock, so a
    /// held-up plant only slows the clock down. A burst there gave the
    /// followers no time to answer the steps it squeezed together: on a
    /// host whose hypervisor took 15-50 % of the cores, a simulated-time
    /// convoy's robots drove 3-7 steps on one command, 1-4 mm off.
    Delay,
}

/// Ticks every `period` from a first instant; ticks missed while the
/// plant was busy come as [`Missed`] says.
#[derive(Debug)]
pub enum StepTicker {
    /// A periodic `timerfd`; `due` counts expirations read but not yet ticked.
    #[cfg(target_os = "linux")]
    Timerfd { fd: tokio::io::unix::AsyncFd<std::os::fd::OwnedFd>, due: u64, period: Duration, missed: Missed },
    /// tokio's interval, where there is no `timerfd`.
    Tokio(tokio::time::Interval),
}

impl StepTicker {
    /// A ticker whose first tick is `first_in` from now.
    pub fn new(first_in: Duration, period: Duration, missed: Missed) -> Self {
        #[cfg(target_os = "linux")]
        match timerfd(first_in, period) {
            Ok(fd) => return Self::Timerfd { fd, due: 0, period, missed },
            Err(e) => tracing::warn!("no timerfd ({e}): stepping on tokio's timer, up to 1 ms late"),
        }
        let mut ticker = tokio::time::interval_at(tokio::time::Instant::now() + first_in, period);
        ticker.set_missed_tick_behavior(match missed {
            Missed::Burst => tokio::time::MissedTickBehavior::Burst,
            Missed::Delay => tokio::time::MissedTickBehavior::Delay,
        });
        Self::Tokio(ticker)
    }

    /// Waits for the next tick. Cancel-safe: a tick read but not yet
    /// returned stays counted.
    pub async fn tick(&mut self) {
        match self {
            #[cfg(target_os = "linux")]
            Self::Timerfd { fd, due, period, missed } => loop {
                if *due > 0 {
                    *due -= 1;
                    return;
                }
                // Fails only when the runtime's reactor is gone, as the process ends.
                let Ok(mut ready) = fd.readable().await else { return std::future::pending().await };
                let mut expirations = [0u8; 8];
                // A timerfd read gives the expirations since the last one; one that
                // would block clears the readiness, and the loop waits again.
                if let Ok(Ok(8)) =
                    ready.try_io(|fd| rustix::io::read(fd.get_ref(), &mut expirations).map_err(std::io::Error::from))
                {
                    *due = u64::from_ne_bytes(expirations);
                    if *missed == Missed::Delay && *due > 1 {
                        // This tick now, the next a period from now (should the
                        // timer refuse, the next comes on the old grid instead).
                        *due = 1;
                        let _ = rearm(fd.get_ref(), *period, *period);
                    }
                }
            },
            Self::Tokio(ticker) => {
                ticker.tick().await;
            }
        }
    }
}

/// Sets `fd` to expire `first_in` from now and every `period` after.
#[cfg(target_os = "linux")]
fn rearm(fd: &std::os::fd::OwnedFd, first_in: Duration, period: Duration) -> std::io::Result<()> {
    use rustix::time::{timerfd_settime, Itimerspec, TimerfdTimerFlags};
    let spec = |d: Duration| rustix::time::Timespec { tv_sec: d.as_secs() as _, tv_nsec: d.subsec_nanos().into() };
    // A zero first expiry would disarm the timer.
    let first = first_in.max(Duration::from_nanos(1));
    timerfd_settime(fd, TimerfdTimerFlags::empty(), &Itimerspec { it_interval: spec(period), it_value: spec(first) })?;
    Ok(())
}

#[cfg(target_os = "linux")]
fn timerfd(first_in: Duration, period: Duration) -> std::io::Result<tokio::io::unix::AsyncFd<std::os::fd::OwnedFd>> {
    use rustix::time::{timerfd_create, TimerfdClockId, TimerfdFlags};
    let fd = timerfd_create(TimerfdClockId::Monotonic, TimerfdFlags::NONBLOCK | TimerfdFlags::CLOEXEC)?;
    rearm(&fd, first_in, period)?;
    // tokio deprecates its safe constructor because an arbitrary `AsRawFd`
    // may hand out another descriptor later; an `OwnedFd` owns its one
    // descriptor, open, for as long as the AsyncFd holds it, which is what
    // the unsafe replacement asks (and this workspace forbids unsafe code).
    #[allow(deprecated)]
    tokio::io::unix::AsyncFd::with_interest(fd, tokio::io::Interest::READABLE)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The ticker keeps its period, and keeps every tick missed while the
    /// plant was busy: ten ticks take nine periods at least (the first comes
    /// at once, and a timer never fires early); a ticker left alone for ten
    /// and a half periods has had eleven expirations, all of which its first
    /// read returns, so ten more ticks wait in it after the first.
    #[cfg(target_os = "linux")]
    #[tokio::test(flavor = "current_thread")]
    async fn ticks_every_period_and_keeps_the_ticks_missed_in_a_stall() {
        let period = Duration::from_millis(5);
        let start = std::time::Instant::now();
        let mut ticker = StepTicker::new(Duration::ZERO, period, Missed::Burst);
        for _ in 0..10 {
            ticker.tick().await;
        }
        assert!(start.elapsed() >= period * 9, "ten ticks in {:?}", start.elapsed());

        let mut stalled = StepTicker::new(Duration::ZERO, period, Missed::Burst);
        std::thread::sleep(period * 10 + period / 2);
        stalled.tick().await;
        let StepTicker::Timerfd { due, .. } = stalled else { panic!("no timerfd on Linux") };
        assert!(due >= 10, "{due} ticks waiting after the stall");
    }

    /// On simulated time a stall costs one tick, and the next comes a whole
    /// period after it: nothing waits, and no two ticks come together.
    #[cfg(target_os = "linux")]
    #[tokio::test(flavor = "current_thread")]
    async fn a_delaying_ticker_drops_the_ticks_missed_in_a_stall_and_waits_a_period_after() {
        let period = Duration::from_millis(20);
        let mut stalled = StepTicker::new(Duration::ZERO, period, Missed::Delay);
        std::thread::sleep(period * 5 + period / 2);
        stalled.tick().await;
        let after_stall = std::time::Instant::now();
        let StepTicker::Timerfd { due, .. } = &stalled else { panic!("no timerfd on Linux") };
        assert_eq!(*due, 0, "ticks left waiting after the stall");
        stalled.tick().await;
        assert!(after_stall.elapsed() >= period * 9 / 10, "the next tick came after {:?}", after_stall.elapsed());
    }
}

//! What `convoy bench` reads of its processes (CPU, threads, context
//! switches and peak memory from `/proc`), the statistics it takes of its
//! readings, and the guard that stops a process it started.

use rustix::process::{kill_process, Pid, Signal};
use serde::Serialize;
use std::process::Child;
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy, Default, Serialize)]
pub(super) struct Percentiles {
    pub(super) p50: f64,
    pub(super) p99: f64,
    pub(super) max: f64,
}

impl Percentiles {
    /// A failed run's: none measured.
    pub(super) const NONE: Self = Self { p50: f64::NAN, p99: f64::NAN, max: f64::NAN };

    /// Of `sorted` readings.
    pub(super) fn of(sorted: &[f64]) -> Self {
        Self {
            p50: percentile(sorted, 0.5),
            p99: percentile(sorted, 0.99),
            max: sorted.last().copied().unwrap_or(f64::NAN),
        }
    }
}

pub(super) fn epoch_secs() -> f64 {
    crate::nodes::wall_nanos() as f64 * 1e-9
}

/// utime + stime of a process, in clock ticks.
pub(super) fn cpu_ticks(pid: u32) -> Option<u64> {
    stat_ticks(&format!("/proc/{pid}/stat"))
}

/// A process's threads at one instant: per thread, whether it is the main
/// thread (the node's executor, Rust and rclpy alike), its CPU ticks and its
/// context switches (voluntary + involuntary: every wake-up of a thread that
/// waited is one).
#[derive(Debug, Clone, Default)]
pub(super) struct Threads(Vec<(bool, u64, u64)>);

impl Threads {
    pub(super) fn of(pid: u32) -> Option<Self> {
        let mut out = Vec::new();
        for task in std::fs::read_dir(format!("/proc/{pid}/task")).ok()?.flatten() {
            let main = task.file_name().to_str() == Some(&pid.to_string());
            let Some(cpu) = task.path().join("stat").to_str().and_then(stat_ticks) else { continue };
            let Ok(status) = std::fs::read_to_string(task.path().join("status")) else { continue };
            let switches = status
                .lines()
                .filter_map(|l| {
                    l.strip_prefix("voluntary_ctxt_switches:").or_else(|| l.strip_prefix("nonvoluntary_ctxt_switches:"))
                })
                .filter_map(|v| v.trim().parse::<u64>().ok())
                .sum();
            out.push((main, cpu, switches));
        }
        Some(Self(out))
    }

    /// How many threads.
    pub(super) fn count(&self) -> usize {
        self.0.len()
    }

    /// CPU ticks of the main thread and of the others, and every thread's switches.
    pub(super) fn totals(&self) -> (u64, u64, u64) {
        self.0.iter().fold(
            (0, 0, 0),
            |(m, o, s), &(main, cpu, sw)| {
                if main {
                    (m + cpu, o, s + sw)
                } else {
                    (m, o + cpu, s + sw)
                }
            },
        )
    }
}

/// utime + stime in a `/proc/…/stat` file, in clock ticks.
pub(super) fn stat_ticks(path: &str) -> Option<u64> {
    let stat = std::fs::read_to_string(path).ok()?;
    // Fields after the command name, which is in parentheses and may hold spaces.
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
}

/// Peak resident set (VmHWM), MB.
pub(super) fn peak_rss_mb(pid: u32) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

pub(super) fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// The µs readings whose arrival (epoch s) falls in [w0, w1), in ms, sorted.
pub(super) fn in_window_ms(readings: &[(f64, u32)], w0: f64, w1: f64) -> Vec<f64> {
    let mut ms: Vec<f64> =
        readings.iter().filter(|(at, _)| *at >= w0 && *at < w1).map(|(_, us)| f64::from(*us) / 1000.0).collect();
    ms.sort_by(f64::total_cmp);
    ms
}

pub(super) fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    v.sort_by(f64::total_cmp);
    percentile(&v, 0.5)
}

/// A child stopped with SIGINT (then SIGKILL) when dropped.
pub(super) struct Guard(pub(super) Child);

/// How long a process may take to exit after SIGINT before it is killed.
pub(super) const EXIT_GRACE: Duration = Duration::from_secs(10);

/// Sends SIGINT to every process of `guards` at once, waits up to
/// [`EXIT_GRACE`] for them all, and kills the rest: the processes that did
/// not exit by themselves, by index.
pub(super) fn stop_all(guards: &mut [&mut Guard]) -> Vec<usize> {
    for g in guards.iter() {
        if let Some(pid) = i32::try_from(g.0.id()).ok().and_then(Pid::from_raw) {
            let _ = kill_process(pid, Signal::INT);
        }
    }
    let end = Instant::now() + EXIT_GRACE;
    let mut running: Vec<usize> = (0..guards.len()).collect();
    while !running.is_empty() && Instant::now() < end {
        running.retain(|&k| !matches!(guards[k].0.try_wait(), Ok(Some(_))));
        std::thread::sleep(Duration::from_millis(20));
    }
    for &k in &running {
        let _ = guards[k].0.kill();
        let _ = guards[k].0.wait();
    }
    running
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            if let Some(pid) = i32::try_from(self.0.id()).ok().and_then(Pid::from_raw) {
                let _ = kill_process(pid, Signal::INT);
            }
            let end = Instant::now() + Duration::from_secs(10);
            while Instant::now() < end {
                if let Ok(Some(_)) = self.0.try_wait() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

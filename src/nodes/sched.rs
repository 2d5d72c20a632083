//! How the kernel schedules a node's threads: `--sched` of `convoy
//! follower` and `convoy leader`. Without the flag a node keeps the policy
//! it was started under.
//!
//! Many followers on one host all wake at the same instant, when the plant
//! publishes a step. Under the kernel's default policy (SCHED_OTHER) each
//! one that wakes may preempt the one running, and the plant's event loop
//! among them, so that a step's fan-out is cut into pieces and every cycle
//! costs more switches. Under SCHED_BATCH a node that wakes waits for the
//! running task to block or use up its turn, as the kernel does for work
//! that is not interactive; the nodes still get all the CPU they ask for,
//! only later in a busy instant. `convoy launch` and `convoy bench` start
//! followers and the leader with `--sched batch` (measured in
//! BENCHMARKS.md); the plant keeps the default, so that it preempts them and
//! steps on time.

/// A node's scheduling policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Sched {
    /// SCHED_OTHER, the kernel's default: a thread that wakes may preempt
    /// the one running.
    Other,
    /// SCHED_BATCH: a thread that wakes does not preempt the one running.
    /// For many nodes on one host. Linux only.
    Batch,
}

impl Sched {
    /// What `convoy launch` gives the followers and the leader, and `convoy
    /// bench` too, so that it measures what the launcher runs.
    pub const ON_SHARED_HOST: Sched = Sched::Batch;

    /// The value of `--sched` that selects it.
    pub const fn arg(self) -> &'static str {
        match self {
            Sched::Other => "other",
            Sched::Batch => "batch",
        }
    }

    /// The kernel's name of the policy.
    pub fn name(self) -> &'static str {
        match self {
            Sched::Other => "SCHED_OTHER",
            Sched::Batch => "SCHED_BATCH",
        }
    }

    /// Puts the calling thread under this policy, at its nice value; the
    /// threads it starts afterwards inherit it, so a node calls this before
    /// it builds its DDS participant (RustDDS's threads). A policy the
    /// kernel refuses is said and the node runs on under the one it has.
    pub fn apply(self) {
        match set_policy(self) {
            Ok(()) => tracing::info!("scheduling policy {} (--sched)", self.name()),
            Err(e) => {
                tracing::warn!("--sched: could not switch to {}: {e}; running under the policy it has", self.name())
            }
        }
    }
}

#[cfg(target_os = "linux")]
fn set_policy(sched: Sched) -> Result<(), String> {
    use thread_priority::{
        set_thread_priority_and_policy, thread_native_id, NormalThreadSchedulePolicy, ThreadPriority,
        ThreadPriorityValue, ThreadSchedulePolicy,
    };
    let policy = ThreadSchedulePolicy::Normal(match sched {
        Sched::Other => NormalThreadSchedulePolicy::Other,
        Sched::Batch => NormalThreadSchedulePolicy::Batch,
    });
    // The crate also sets the thread's nice value, from a priority of 0-99;
    // the one that maps to the present nice value keeps it (an unprivileged
    // process could not lower it again).
    let nice = rustix::process::getpriority_process(None).map_err(|e| format!("reading the nice value: {e}"))?;
    let keep = (*ThreadPriorityValue::MIN..=*ThreadPriorityValue::MAX)
        .filter_map(|p| ThreadPriorityValue::try_from(p).ok().map(ThreadPriority::Crossplatform))
        .find(|p| p.to_posix(policy).is_ok_and(|v| v == nice))
        .ok_or_else(|| format!("nice value {nice} has no priority that keeps it"))?;
    set_thread_priority_and_policy(thread_native_id(), keep, policy).map_err(|e| format!("{e:?}"))
}

#[cfg(not(target_os = "linux"))]
fn set_policy(sched: Sched) -> Result<(), String> {
    match sched {
        Sched::Other => Ok(()),
        Sched::Batch => Err("SCHED_BATCH is Linux's".into()),
    }
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;

    /// The policy of the calling thread, from the kernel.
    fn policy_now() -> thread_priority::ThreadSchedulePolicy {
        thread_priority::thread_schedule_policy().expect("reading the policy")
    }

    #[test]
    fn batch_is_applied_kept_at_the_same_nice_value_and_inherited_by_new_threads() {
        use thread_priority::{NormalThreadSchedulePolicy::Batch, ThreadSchedulePolicy::Normal};
        // In a thread of its own, so the test harness's threads keep theirs.
        std::thread::spawn(|| {
            let nice = rustix::process::getpriority_process(None).expect("nice");
            set_policy(Sched::Batch).expect("SCHED_BATCH needs no privilege");
            assert_eq!(policy_now(), Normal(Batch));
            assert_eq!(rustix::process::getpriority_process(None).expect("nice"), nice);
            let inherited = std::thread::spawn(policy_now).join().expect("child thread");
            assert_eq!(inherited, Normal(Batch));
            set_policy(Sched::Other).expect("back to SCHED_OTHER");
            assert_ne!(policy_now(), Normal(Batch));
        })
        .join()
        .expect("test thread");
    }
}

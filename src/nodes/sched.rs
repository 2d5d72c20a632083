//! How the kernel schedules a node's threads: `--sched` and `--nice` of
//! `convoy plant`, `convoy follower` and `convoy leader` ([`Scheduling`]).
//!
//! **Priority.** The plant, the followers and the leader are the convoy's
//! control path: a step, a sample, a command every period. On a host where
//! other processes keep the cores busy, the kernel shares the CPU out by
//! weight, and a node's DDS thread that has just worked through a burst (a
//! DDS Security handshake with a newcomer, a discovery storm) waits behind
//! them for its turn: measured under two busy loops on two cores, the
//! plant's event loop sat runnable for 148 ms after an 80 ms burst, and every
//! robot's command arrived more than 0.3 s late at once. So these nodes run at
//! nice [`CONTROL_NICE`] by default (a weight about nine times an ordinary
//! process's), as a ROS 2 control stack raises its control thread: on a
//! host that does not allow it (raising a priority needs root,
//! `CAP_SYS_NICE`, or an `RLIMIT_NICE` that permits it) a node says so once
//! and runs at the nice value it has. `convoy launch` and `convoy bench` set
//! their own first, so that every process they start (the recorder and the
//! rclpy peers included) inherits it, and hand the nodes what they got.
//!
//! **Policy.** Without `--sched` a node keeps the policy it was started under.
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

/// The nice value of the control path: the plant, the followers and the leader.
pub const CONTROL_NICE: i32 = -10;

/// How a node's threads are scheduled: the flags of the control nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::Args)]
pub struct Scheduling {
    /// The scheduling policy of its threads; without it, the one it was
    /// started under. `convoy launch` gives followers and the leader `batch`.
    #[arg(long, value_enum)]
    pub sched: Option<Sched>,
    /// The nice value its threads run at, -20 (most favoured) to 19: by
    /// default -10, above ordinary work on the host (see `convoy launch --help`).
    /// Raising a priority needs root, CAP_SYS_NICE or an RLIMIT_NICE that
    /// permits it; where the host refuses, the node says so and runs at the
    /// value it has.
    #[arg(long, default_value_t = CONTROL_NICE, allow_negative_numbers = true,
          value_parser = clap::value_parser!(i32).range(-20..=19))]
    pub nice: i32,
}

impl Scheduling {
    /// Applies the nice value, then the policy (which keeps it), to the
    /// calling thread: a node calls this first, before its DDS participant
    /// starts the threads that inherit both.
    pub fn apply(self) {
        if let Err(e) = set_nice(self.nice) {
            tracing::warn!("--nice {}: {e}", self.nice);
        }
        if let Some(sched) = self.sched {
            sched.apply();
        }
    }
}

/// Puts the calling thread (and so the threads and processes it starts
/// afterwards) at nice `nice`; says why not if the host refuses, and the
/// value it runs at instead.
pub fn set_nice(nice: i32) -> Result<(), String> {
    let now = rustix::process::getpriority_process(None).map_err(|e| format!("reading the nice value: {e}"))?;
    if now == nice {
        return Ok(());
    }
    match rustix::process::setpriority_process(None, nice) {
        Ok(()) => {
            tracing::info!("nice {nice} (--nice; was {now})");
            Ok(())
        }
        Err(e) => Err(format!(
            "{e}: running at nice {now}. Raising a process's priority needs root, CAP_SYS_NICE, or an RLIMIT_NICE \
             of at least {} (`- nice {nice}` in /etc/security/limits.conf); without it, other busy processes on \
             this host can delay the convoy's steps and commands",
            20 - nice
        )),
    }
}

/// The calling thread's nice value, if it can be read.
pub fn current_nice() -> Option<i32> {
    rustix::process::getpriority_process(None).ok()
}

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

    /// A less favoured nice value needs no privilege; the thread and those
    /// it starts run at it, and its policy stays.
    #[test]
    fn a_nice_value_is_set_on_the_calling_thread_and_inherited_by_new_threads() {
        std::thread::spawn(|| {
            let before = current_nice().expect("nice");
            let lower = (before + 3).min(19);
            set_nice(lower).expect("a less favoured value needs no privilege");
            assert_eq!(current_nice(), Some(lower));
            assert_eq!(std::thread::spawn(current_nice).join().expect("child"), Some(lower));
            // Asking for the value it has is no change.
            assert!(set_nice(lower).is_ok());
        })
        .join()
        .expect("test thread");
    }

    #[test]
    fn the_nice_flag_takes_negative_values_in_range_and_defaults_to_the_control_paths() {
        use clap::Parser;
        #[derive(Debug, Parser)]
        struct Node {
            #[command(flatten)]
            scheduling: Scheduling,
        }
        assert_eq!(Node::try_parse_from(["node"]).expect("defaults").scheduling.nice, CONTROL_NICE);
        assert_eq!(Node::try_parse_from(["node", "--nice", "-20"]).expect("in range").scheduling.nice, -20);
        let err = Node::try_parse_from(["node", "--nice", "20"]).expect_err("out of range").to_string();
        assert!(err.contains("--nice") && err.contains("-20..=19"), "{err}");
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

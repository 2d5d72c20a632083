//! Which program a node process runs, and the environment it gets: what
//! `convoy launch` and `convoy bench` start their plants, leaders and
//! followers with.

use anyhow::{Context as _, Result};
use std::time::Duration;

/// The subcommands `convoy-node` runs (the rest only `convoy` does).
const NODE_SUBCOMMANDS: [&str; 3] = ["plant", "leader", "follower"];

/// How much older than `convoy` a `convoy-node` beside it may be and still
/// count as built with it: one `cargo build` links the two minutes apart.
const NODE_PROGRAM_AGE_MAX: Duration = Duration::from_secs(10 * 60);

/// The program that runs `args` (a subcommand and its arguments): for a
/// plant, leader or follower [`node_program`], otherwise this binary.
pub fn program_for(args: &[String]) -> Result<std::path::PathBuf> {
    if args.first().is_some_and(|a| NODE_SUBCOMMANDS.contains(&a.as_str())) {
        node_program()
    } else {
        std::env::current_exe().context("locating the convoy binary")
    }
}

/// The program plants, leaders and followers run from: `convoy-node` next
/// to this binary, built with it by `cargo build` (it holds the nodes
/// alone, so a follower keeps less code resident; see BENCHMARKS.md). This
/// binary itself where there is no `convoy-node` (`cargo run` builds only
/// `convoy`) or where it is much older, so left from an earlier build (said
/// once, as a warning).
pub fn node_program() -> Result<std::path::PathBuf> {
    let exe = std::env::current_exe().context("locating the convoy binary")?;
    let node = exe.with_file_name("convoy-node");
    let modified = |p: &std::path::Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let Some(node_time) = modified(&node) else { return Ok(exe) };
    let older = modified(&exe).and_then(|t| t.duration_since(node_time).ok()).unwrap_or_default();
    if older > NODE_PROGRAM_AGE_MAX {
        static SAID: std::sync::Once = std::sync::Once::new();
        SAID.call_once(|| {
            tracing::warn!(
                "{} is {} min older than {}, so left from an earlier build: starting the nodes from convoy itself \
                 (cargo build --release builds both)",
                node.display(),
                older.as_secs() / 60,
                exe.display()
            )
        });
        return Ok(exe);
    }
    Ok(node)
}

/// What a node process's environment gets besides the ROS variables, each
/// unless the user set it (measured in BENCHMARKS.md):
/// - one malloc arena. glibc gives each thread that allocates an arena of
///   its own, and a follower's RustDDS threads would keep about 2.4 MB more
///   resident; its three threads allocate little, so one arena costs no
///   waiting.
/// - a fixed mmap threshold, glibc's default of 128 KiB. RustDDS receives
///   into 256 KiB buffers; once glibc has freed one mmapped buffer it raises
///   its threshold above that size (its dynamic adjustment), and from then on
///   the buffers come from the heap, where the few samples still pointing
///   into old ones keep whole buffers resident. A fixed threshold turns the
///   adjustment off: each buffer is mapped, and unmapped when its last sample
///   goes (one pair of system calls per 200 KB or so received).
pub fn node_env() -> Vec<(&'static str, &'static str)> {
    const VARS: [(&str, &str); 2] = [("MALLOC_ARENA_MAX", "1"), ("MALLOC_MMAP_THRESHOLD_", "131072")];
    VARS.into_iter().filter(|(k, _)| std::env::var_os(k).is_none()).collect()
}

//! `convoy bench`: the distributed convoy measured as it runs, side by side
//! with a follower written in rclpy (`benches/rclpy_follower.py`), in the
//! same run. For each convoy size and rate, each implementation runs
//! `--runs` times; every figure is the median over those runs.
//!
//! What it measures comes from a probe node in this process ([`probe`]); the
//! plant and the leader run exactly as in production, and each follower only
//! adds a stamped echo of the commands its law computed.
//!
//! * **Control-loop latency**: from a step's stamp (when the plant's step
//!   was due, on its wall clock) to follower I's write of the echo of the
//!   command it computed from that step's odometry (the echo's source
//!   timestamp, on the same host's wall clock). The echo carries the
//!   sample's stamp, so every echo is measured by identity, not by timing.
//! * **Cost per process**: CPU (% of one core, from /proc utime + stime over
//!   the measurement window) and peak RSS (VmHWM) of every follower and of the
//!   plant.
//! * **Start-up**: from starting the processes until every follower's first
//!   command that answers its leader's odometry (a follower without its
//!   leader commands zero and echoes nothing): DDS discovery of the plant,
//!   plus the first samples. The leader starts then (as `convoy launch`
//!   starts it), and the window begins after the settling time.
//! * **Quality**: the RMS spacing error of the last follower in the window,
//!   and how far the leader and the last follower travelled by its end: a
//!   convoy that never moved also rests at d, so "stable" needs both.
//!
//! The rclpy peer subscribes with the same QoS as convoy's followers (best
//! effort, keep-last 10; publishes reliable, keep-last 10); `rclpy-defaults`
//! runs it with rclpy's default, reliable subscriptions as well.

mod measure;
mod one;
mod probe;
mod summary;

use anyhow::{bail, Context as _, Result};
use one::{run_one, Run};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use summary::{goals, machine, summarise, table, Summary};

/// Arguments of `convoy bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Convoy sizes N (robots, leader included).
    #[arg(long, value_delimiter = ',', default_values_t = [6usize, 25, 50, 100])]
    pub sizes: Vec<usize>,
    /// Plant rates, Hz.
    #[arg(long, value_delimiter = ',', default_values_t = [100.0])]
    pub rates: Vec<f64>,
    /// Runs per configuration; figures are medians over them.
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
    /// The largest N the rclpy followers run at: on two cores, dozens of
    /// Python processes do not all start within the start-up timeout.
    #[arg(long, default_value_t = 25)]
    pub rclpy_max_size: usize,
    /// Length of each measurement window, seconds.
    #[arg(long, default_value_t = 6.0)]
    pub window_secs: f64,
    /// Which followers to run: rust, rust-secured (every process under DDS
    /// Security, Enforce, with a fresh keystore), rclpy (the same QoS as
    /// convoy's), rclpy-defaults (rclpy's default, reliable subscriptions).
    #[arg(long, value_delimiter = ',', default_values = ["rust", "rclpy"])]
    pub impls: Vec<String>,
    /// The python of an rclpy venv (tests/interop/setup.sh makes .venv-kilted).
    #[arg(long, default_value = ".venv-kilted/bin/python")]
    pub python: PathBuf,
    /// The rclpy follower.
    #[arg(long, default_value = "benches/rclpy_follower.py")]
    pub rclpy_follower: PathBuf,
    /// Where the JSON results and the runs' files go.
    #[arg(long, default_value = "out/bench")]
    pub out: PathBuf,
    /// Also write the table as Markdown here (BENCHMARKS.md).
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// The marked block of --markdown to replace: between `<!-- NAME: begin -->` and `<!-- NAME: end -->`
    /// (BENCHMARKS.md has "convoy bench" and "convoy bench security").
    #[arg(long, default_value = "convoy bench")]
    pub markdown_block: String,
    /// With rust-secured: whether the keystore's governance signs whole RTPS messages
    /// (`convoy keystore create --rtps-protection`).
    #[arg(long, value_parser = ["sign", "none"], default_value = "sign")]
    pub rtps_protection: String,
    /// First ROS_DOMAIN_ID to use; each run takes the next.
    #[arg(long, default_value_t = 150)]
    pub domain_base: u16,
    /// Wait this long after the leader's robot first moves (the leader
    /// starts once every follower answered its leader) before measuring, so that the convoy has settled on its
    /// circle, seconds; default 5 s, or 0.15 s per robot where that is longer
    /// (15 s at N = 100): the wave the leader's start sends down the chain
    /// passes the last follower first (BENCHMARKS.md).
    #[arg(long)]
    pub settle_secs: Option<f64>,
    /// Give up on a run whose followers have not all answered their leaders by then, seconds.
    #[arg(long, default_value_t = 180.0)]
    pub startup_timeout_secs: f64,
    /// The scheduling policy of the followers (Rust and rclpy alike) and the
    /// leader: `batch`, as `convoy launch` starts them, or `other`, the
    /// kernel's default (`--sched` of each; the plant keeps the default).
    #[arg(long, value_enum, default_value_t = crate::nodes::sched::Sched::ON_SHARED_HOST)]
    pub sched: crate::nodes::sched::Sched,
    /// The nice value of every process of a run, as `convoy launch --nice`:
    /// the bench sets its own and every node it starts inherits it, the
    /// rclpy followers too, so that the rows compare like with like.
    #[arg(long, default_value_t = crate::nodes::sched::CONTROL_NICE, allow_negative_numbers = true,
          value_parser = clap::value_parser!(i32).range(-20..=19))]
    pub nice: i32,
}

/// The settling time of [`BenchArgs::settle_secs`] when none is given: at
/// least this, seconds,
const SETTLE_MIN_SECS: f64 = 5.0;
/// and this per robot.
const SETTLE_PER_ROBOT_SECS: f64 = 0.15;

impl BenchArgs {
    /// How long a run of `robots` waits after the leader's start before it measures, seconds.
    fn settle_secs_for(&self, robots: usize) -> f64 {
        self.settle_secs.unwrap_or((SETTLE_PER_ROBOT_SECS * robots as f64).max(SETTLE_MIN_SECS))
    }

    /// The settling time, as the table's header says it.
    fn settle_text(&self) -> String {
        match self.settle_secs {
            Some(s) => format!("{s} s"),
            None => format!(
                "{SETTLE_MIN_SECS} s, or {SETTLE_PER_ROBOT_SECS} s per robot where longer ({} s at N = 100),",
                SETTLE_PER_ROBOT_SECS * 100.0
            ),
        }
    }
}

/// Which follower implementation a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum Impl {
    Rust,
    /// Every process of the run (the probe too) under DDS Security, with a
    /// keystore from `convoy keystore create` and `ROS_SECURITY_STRATEGY=Enforce`.
    RustSecured,
    Rclpy,
    RclpyDefaults,
}

impl Impl {
    fn name(self) -> &'static str {
        match self {
            Impl::Rust => "Rust",
            Impl::RustSecured => "Rust, DDS Security",
            Impl::Rclpy => "rclpy",
            Impl::RclpyDefaults => "rclpy, reliable",
        }
    }

    fn is_rust(self) -> bool {
        matches!(self, Impl::Rust | Impl::RustSecured)
    }
}

/// The implementations `--impls` names, checked with the other arguments.
fn checked_impls(args: &BenchArgs) -> Result<Vec<Impl>> {
    anyhow::ensure!(args.runs >= 1, "--runs: allowed 1 or more");
    anyhow::ensure!(args.window_secs > 0.0, "--window-secs: allowed a positive number of seconds");
    anyhow::ensure!(
        args.settle_secs.is_none_or(|s| s.is_finite() && s >= 0.0),
        "--settle-secs: allowed 0 or more seconds"
    );
    let mut impls = Vec::new();
    for i in &args.impls {
        impls.push(match i.as_str() {
            "rust" => Impl::Rust,
            "rust-secured" => Impl::RustSecured,
            "rclpy" => Impl::Rclpy,
            "rclpy-defaults" => Impl::RclpyDefaults,
            other => bail!("--impls: {other:?} is unknown; allowed rust, rust-secured, rclpy, rclpy-defaults"),
        });
    }
    for n in &args.sizes {
        anyhow::ensure!(*n >= 2, "--sizes: {n} robots; allowed 2 or more");
    }
    if impls.iter().any(|i| !i.is_rust()) {
        anyhow::ensure!(
            args.python.exists(),
            "{} not found: run tests/interop/setup.sh, or pass --python",
            args.python.display()
        );
        anyhow::ensure!(
            args.rclpy_follower.exists(),
            "{} not found: run from the repository root, or pass --rclpy-follower",
            args.rclpy_follower.display()
        );
    }
    Ok(impls)
}

/// One run's figures, as it ends.
fn print_run(r: &Run) {
    eprintln!(
        "  latency p50 {:.3} ms p99 {:.3} ms ({} echoes; p50 of follower 1 {:.3} ms, of follower {} \
         {:.3} ms; of it the plant's, to its /tf: p50 {:.3} ms p99 {:.3} ms; besides it, echo to \
         probe p50 {:.3} ms), follower CPU {:.2} %, RSS {:.1} MB, start-up {:.2} s",
        r.latency_ms.p50,
        r.latency_ms.p99,
        r.latency_samples,
        r.latency_p50_by_robot_ms.first().copied().unwrap_or(f64::NAN),
        r.robots - 1,
        r.latency_p50_by_robot_ms.last().copied().unwrap_or(f64::NAN),
        r.plant_tf_written_late_ms.p50,
        r.plant_tf_written_late_ms.p99,
        r.echo_delivery_ms.p50,
        r.figures.follower_cpu_pct,
        r.figures.follower_rss_mb,
        r.figures.startup_secs
    );
}

/// Every run of every size, rate and implementation; returns the runs and
/// each configuration's summary.
fn run_all(args: &BenchArgs, impls: &[Impl]) -> (Vec<Run>, Vec<Summary>) {
    let runs_of = |n: usize| impls.iter().filter(|&&i| i.is_rust() || n <= args.rclpy_max_size).count();
    let total = args.sizes.iter().map(|&n| runs_of(n)).sum::<usize>() * args.rates.len() * args.runs;
    let mut all = Vec::new();
    let mut summaries = Vec::new();
    let mut k = 0;
    for &n in &args.sizes {
        for &hz in &args.rates {
            // Interleave the implementations run by run, so a slow drift of the
            // machine affects both alike.
            let here: Vec<Impl> = impls.iter().copied().filter(|&i| i.is_rust() || n <= args.rclpy_max_size).collect();
            let mut by_impl: Vec<Vec<Run>> = vec![Vec::new(); here.len()];
            for run in 0..args.runs {
                for (j, &imp) in here.iter().enumerate() {
                    k += 1;
                    let domain = args.domain_base + (k % 80) as u16;
                    let dir = args.out.join(format!("{imp:?}-n{n}-{hz}hz-run{run}").to_lowercase());
                    eprintln!("bench {k}/{total}: {imp:?} N = {n} at {hz} Hz, run {}", run + 1);
                    let r = run_one(args, imp, n, hz, domain, &dir).unwrap_or_else(|e| {
                        eprintln!("  run failed: {e:#}");
                        Run::failed(imp, n, hz, format!("{e:#}"))
                    });
                    print_run(&r);
                    by_impl[j].push(r);
                }
            }
            for runs in by_impl {
                summaries.push(summarise(&runs));
                all.extend(runs);
            }
        }
    }
    (all, summaries)
}

pub fn run(args: &BenchArgs) -> Result<()> {
    let impls = checked_impls(args)?;
    // First, so that every process of every run inherits it (see `--nice`).
    if let Err(e) = crate::nodes::sched::set_nice(args.nice) {
        eprintln!("warning: --nice {}: {e}", args.nice);
    }
    std::fs::create_dir_all(&args.out)?;
    // As a shell would take it back: arguments with spaces quoted.
    let command =
        std::env::args().map(|a| if a.contains(' ') { format!("\"{a}\"") } else { a }).collect::<Vec<_>>().join(" ");
    let (all, summaries) = run_all(args, &impls);
    let goals = goals(&summaries);
    let machine = machine();
    let nice = crate::nodes::sched::current_nice().unwrap_or(args.nice);
    let json = serde_json::json!({
        "machine": machine, "command": command, "sched": args.sched.arg(), "nice": nice, "runs": all,
        "summaries": summaries, "goals": goals
    });
    let json_path = args.out.join("benchmarks.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&json)? + "\n")?;
    let mut text = format!(
        "Machine: {machine}. Command: `{command}`. Each figure is the median of {} runs; each run starts the leader once every follower answered its leader, and measures a {} s window starting {} after the leader's robot first moved (latency, start-up, spacing and distance from a probe node in the bench process). The followers and the leader run under {} (`--sched {}`), the plant under the kernel's default; every process at nice {nice}.\n\n",
        args.runs, args.window_secs, args.settle_text(), args.sched.name(), args.sched.arg()
    );
    text.push_str(&table(&summaries));
    text.push_str("\n| goal | measured | met |\n| --- | --- | --- |\n");
    for g in &goals {
        text.push_str(&format!(
            "| {} | {} | {} |\n",
            g.goal,
            g.measured,
            g.met.map_or("n/a", |m| if m { "yes" } else { "no" })
        ));
    }
    println!("{text}");
    println!("wrote {}", json_path.display());
    if let Some(md) = &args.markdown {
        write_markdown(md, &args.markdown_block, &text)?;
        println!("wrote {}", md.display());
    }
    Ok(())
}

/// Replaces the generated part of BENCHMARKS.md, keeping the prose around it.
fn write_markdown(path: &Path, name: &str, generated: &str) -> Result<()> {
    let (begin, end) = (format!("<!-- {name}: begin -->"), format!("<!-- {name}: end -->"));
    let old = std::fs::read_to_string(path).unwrap_or_default();
    let block = format!("{begin}\n{generated}{end}");
    let new = match (old.find(&begin), old.find(&end)) {
        (Some(b), Some(e)) if e > b => format!("{}{}{}", &old[..b], block, &old[e + end.len()..]),
        _ => format!("{old}\n{block}\n"),
    };
    std::fs::write(path, new).with_context(|| format!("writing {}", path.display()))
}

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

mod probe;

use anyhow::{bail, Context as _, Result};
use rustix::process::{kill_process, Pid, Signal};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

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

/// The measurements of one run.
#[derive(Debug, Clone, Serialize)]
struct Run {
    imp: Impl,
    robots: usize,
    rate_hz: f64,
    latency_ms: Percentiles,
    /// The latency's median of each follower, robot 1 first: the plant sends
    /// every robot's odometry in turn, robot 0 first, and the followers
    /// answer the same step on the same cores.
    latency_p50_by_robot_ms: Vec<f64>,
    /// Echoes in the window: rate × (N − 1) a second when every one arrives.
    latency_samples: usize,
    /// Echoes written before their stamp by the wall clock (counted at
    /// 0 ms); on one host there should be none.
    latency_before_stamp: u64,
    /// Echoes without a source timestamp, measured to their reception.
    latency_without_source: u64,
    /// How long after a follower wrote an echo the probe's DDS received it:
    /// the probe's side of a reading, which the latency leaves out.
    echo_delivery_ms: Percentiles,
    /// How long after its stamp the plant wrote each step's `/tf` (which
    /// follows that step's odometry): the plant's part of the latency.
    plant_tf_written_late_ms: Percentiles,
    follower_cpu_pct_mean: f64,
    follower_cpu_pct_max: f64,
    plant_cpu_pct: f64,
    follower_rss_mb_max: f64,
    plant_rss_mb: f64,
    /// Threads of a follower process (the most of any).
    follower_threads: f64,
    /// Context switches of a follower's threads per control cycle (one
    /// cycle: its own and its leader's sample in, its command and echo out),
    /// the mean over followers.
    follower_switches_per_cycle: f64,
    /// The share of a follower's CPU spent outside its main thread (the
    /// node's executor): in the middleware's threads (RustDDS's, or those of
    /// rclpy's Fast DDS), the mean over followers.
    follower_middleware_cpu_share: f64,
    startup_secs: f64,
    last_spacing_rms_m: f64,
    /// How far the leader had travelled by the window's end, metres.
    leader_travelled_m: f64,
    /// How far the last follower had, as a fraction of the leader's distance.
    last_travelled_fraction: f64,
    /// The processes that did not exit within 10 s of SIGINT and were killed.
    killed: Vec<String>,
    /// Why the run produced no figures, if it failed.
    error: Option<String>,
}

impl Run {
    /// A run that failed: its figures are missing, its reason kept.
    fn failed(imp: Impl, robots: usize, rate_hz: f64, error: String) -> Self {
        let nan = f64::NAN;
        Self {
            imp,
            robots,
            rate_hz,
            latency_ms: Percentiles::NONE,
            latency_p50_by_robot_ms: Vec::new(),
            latency_samples: 0,
            latency_before_stamp: 0,
            latency_without_source: 0,
            echo_delivery_ms: Percentiles::NONE,
            plant_tf_written_late_ms: Percentiles::NONE,
            follower_cpu_pct_mean: nan,
            follower_cpu_pct_max: nan,
            plant_cpu_pct: nan,
            follower_rss_mb_max: nan,
            plant_rss_mb: nan,
            follower_threads: nan,
            follower_switches_per_cycle: nan,
            follower_middleware_cpu_share: nan,
            startup_secs: nan,
            last_spacing_rms_m: nan,
            leader_travelled_m: nan,
            last_travelled_fraction: nan,
            killed: Vec::new(),
            error: Some(error),
        }
    }
}

#[derive(Debug, Clone, Copy, Default, Serialize)]
struct Percentiles {
    p50: f64,
    p99: f64,
    max: f64,
}

impl Percentiles {
    /// A failed run's: none measured.
    const NONE: Self = Self { p50: f64::NAN, p99: f64::NAN, max: f64::NAN };

    /// Of `sorted` readings.
    fn of(sorted: &[f64]) -> Self {
        Self {
            p50: percentile(sorted, 0.5),
            p99: percentile(sorted, 0.99),
            max: sorted.last().copied().unwrap_or(f64::NAN),
        }
    }
}

fn epoch_secs() -> f64 {
    crate::nodes::wall_nanos() as f64 * 1e-9
}

/// utime + stime of a process, in clock ticks.
fn cpu_ticks(pid: u32) -> Option<u64> {
    stat_ticks(&format!("/proc/{pid}/stat"))
}

/// A process's threads at one instant: per thread, whether it is the main
/// thread (the node's executor, Rust and rclpy alike), its CPU ticks and its
/// context switches (voluntary + involuntary: every wake-up of a thread that
/// waited is one).
#[derive(Debug, Clone, Default)]
struct Threads(Vec<(bool, u64, u64)>);

impl Threads {
    fn of(pid: u32) -> Option<Self> {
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

    /// CPU ticks of the main thread and of the others, and every thread's switches.
    fn totals(&self) -> (u64, u64, u64) {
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
fn stat_ticks(path: &str) -> Option<u64> {
    let stat = std::fs::read_to_string(path).ok()?;
    // Fields after the command name, which is in parentheses and may hold spaces.
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
}

/// Peak resident set (VmHWM), MB.
fn peak_rss_mb(pid: u32) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// The µs readings whose arrival (epoch s) falls in [w0, w1), in ms, sorted.
fn in_window_ms(readings: &[(f64, u32)], w0: f64, w1: f64) -> Vec<f64> {
    let mut ms: Vec<f64> =
        readings.iter().filter(|(at, _)| *at >= w0 && *at < w1).map(|(_, us)| f64::from(*us) / 1000.0).collect();
    ms.sort_by(f64::total_cmp);
    ms
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    v.sort_by(f64::total_cmp);
    percentile(&v, 0.5)
}

/// A child stopped with SIGINT (then SIGKILL) when dropped.
struct Guard(Child);

/// How long a process may take to exit after SIGINT before it is killed.
const EXIT_GRACE: Duration = Duration::from_secs(10);

/// Sends SIGINT to every process of `guards` at once, waits up to
/// [`EXIT_GRACE`] for them all, and kills the rest: the processes that did
/// not exit by themselves, by index.
fn stop_all(guards: &mut [&mut Guard]) -> Vec<usize> {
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

/// The convoy's spacing d, metres.
const SPACING_M: f64 = 0.5;

fn run_one(args: &BenchArgs, imp: Impl, robots: usize, rate_hz: f64, domain: u16, dir: &Path) -> Result<Run> {
    std::fs::create_dir_all(dir)?;
    let cfg = dir.join("convoy.yaml");
    // A circle wide enough for 100 robots 0.5 m apart under velocity pursuit
    // (c0² > 99 d²), the feedback gains the rclpy follower also uses.
    std::fs::write(
        &cfg,
        format!(
            "name: bench\nduration_secs: 100000\nrate_hz: {rate_hz}\nrobots: {robots}\nspacing_m: {SPACING_M}\n\
             initial: {{x_m: 0.0, y_m: 0.0, theta_rad: 0.0}}\nleader: {{trajectory: circle, v_mps: 1.0, omega_radps: 0.1}}\n\
             followers: {{law: velocity_pursuit, gains: {{k_theta_per_s: 1.0, k_r_per_s: 1.0}}}}\n"
        ),
    )?;
    let cfg_s = cfg.to_str().context("path")?;
    // The nodes as convoy launch starts them (convoy-node where it was built).
    let exe = crate::launch::node_program()?;
    let security = if imp == Impl::RustSecured {
        let keystore = dir.join("keystore");
        let _ = std::fs::remove_dir_all(&keystore);
        convoy_keystore::create(
            &keystore,
            &convoy_keystore::Plan {
                robots,
                domain_id: domain,
                valid_days: 1,
                rtps_sign: args.rtps_protection == "sign",
                // The benchmark's followers hear their predecessors only.
                hear_convoy_leader: Vec::new(),
                bags: Default::default(),
            },
        )?;
        convoy_ros::security::SecurityEnv {
            enabled: true,
            strategy: convoy_ros::security::Strategy::Enforce,
            keystore: Some(keystore),
            enclave_override: None,
        }
    } else {
        convoy_ros::security::SecurityEnv::OFF
    };
    let env = |c: &mut Command| {
        for (k, v) in security.vars() {
            match v {
                Some(v) => c.env(k, v),
                None => c.env_remove(k),
            };
        }
        c.env("ROS_DOMAIN_ID", domain.to_string())
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            // Every process of a run stops by itself if the bench is killed.
            .env(crate::nodes::PARENT_PID_ENV, std::process::id().to_string())
            .env_remove("ROS_LOCALHOST_ONLY")
            .stdin(Stdio::null());
    };
    // Listening before anything starts, so it hears every first answer.
    let mut probe = probe::Probe::start(domain, robots, SPACING_M, security.clone())?;
    let spawn_epoch = epoch_secs();
    let mut plant = Command::new(&exe);
    // convoy's nodes get what convoy launch gives them; the rclpy peer runs as a user runs it.
    // What the bench runs at (`run` set it); the nodes inherit it and are told so.
    let nice = crate::nodes::sched::current_nice().unwrap_or(args.nice).to_string();
    plant.args(["plant", "--config", cfg_s, "--nice", &nice]).envs(crate::launch::node_env());
    env(&mut plant);
    // Each process's log (the nodes' default filter) in the run's directory, for a run that fails.
    let log = |name: &str| -> Result<Stdio> {
        let path = dir.join(format!("{name}.log"));
        Ok(std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?.into())
    };
    let mut plant = Guard(plant.stdout(Stdio::null()).stderr(log("plant")?).spawn().context("starting the plant")?);
    // Up before any other node, so that it holds a participant id they all
    // announce themselves to (as convoy launch starts it).
    anyhow::ensure!(
        probe.wait_for_plant(Duration::from_secs_f64(args.startup_timeout_secs)),
        "{imp:?} N={robots} {rate_hz} Hz: the probe did not discover the plant within {} s",
        args.startup_timeout_secs
    );
    let sched = args.sched.arg();
    let mut followers = Vec::with_capacity(robots - 1);
    for i in 1..robots {
        let mut c = match imp {
            Impl::Rust | Impl::RustSecured => {
                let mut c = Command::new(&exe);
                c.args(["follower", "--robot", &i.to_string(), "--config", cfg_s, "--stamped-cmd", "--sched", sched]);
                c.args(["--nice", &nice]);
                c.envs(crate::launch::node_env());
                c
            }
            Impl::Rclpy | Impl::RclpyDefaults => {
                let mut c = Command::new(&args.python);
                c.arg(&args.rclpy_follower).args(["--robot", &i.to_string(), "--spacing", &SPACING_M.to_string()]);
                c.args(["--qos", if imp == Impl::Rclpy { "convoy" } else { "defaults" }, "--sched", sched]);
                c
            }
        };
        env(&mut c);
        followers.push(Guard(
            c.stdout(Stdio::null())
                .stderr(log(&format!("follower_{i}"))?)
                .spawn()
                .with_context(|| format!("starting follower {i}"))?,
        ));
    }
    if !probe.wait_until_answering(Duration::from_secs_f64(args.startup_timeout_secs)) {
        let report = probe.finish()?;
        let silent: Vec<String> =
            (1..robots).filter(|&i| report.first_answer_epoch_secs[i].is_none()).map(|i| i.to_string()).collect();
        bail!(
            "{imp:?} N={robots} {rate_hz} Hz: not every follower answered its leader within {} s (silent: {})",
            args.startup_timeout_secs,
            silent.join(", ")
        );
    }
    // Last, as convoy launch starts it: onto a convoy at rest at its spacing.
    let mut leader = Command::new(&exe);
    leader.args(["leader", "--config", cfg_s, "--sched", sched, "--nice", &nice]).envs(crate::launch::node_env());
    env(&mut leader);
    let mut leader = Guard(leader.stdout(Stdio::null()).stderr(log("leader")?).spawn().context("starting the leader")?);
    anyhow::ensure!(
        probe.wait_until_leader_drives(Duration::from_secs_f64(args.startup_timeout_secs)),
        "{imp:?} N={robots} {rate_hz} Hz: the leader did not drive within {} s of its start",
        args.startup_timeout_secs
    );
    std::thread::sleep(Duration::from_secs_f64(args.settle_secs_for(robots)));
    let pids: Vec<u32> = std::iter::once(plant.0.id()).chain(followers.iter().map(|f| f.0.id())).collect();
    let w0 = epoch_secs();
    let t0 = Instant::now();
    let before: Vec<Option<u64>> = pids.iter().map(|p| cpu_ticks(*p)).collect();
    let threads_before: Vec<Option<Threads>> = pids.iter().map(|p| Threads::of(*p)).collect();
    std::thread::sleep(Duration::from_secs_f64(args.window_secs));
    let after: Vec<Option<u64>> = pids.iter().map(|p| cpu_ticks(*p)).collect();
    let threads_after: Vec<Option<Threads>> = pids.iter().map(|p| Threads::of(*p)).collect();
    let elapsed = t0.elapsed().as_secs_f64();
    let cycles = rate_hz * elapsed;
    // Per follower: switches per cycle, and the middleware threads' share of its CPU.
    let (per_cycle, middleware): (Vec<f64>, Vec<f64>) = threads_before[1..]
        .iter()
        .zip(&threads_after[1..])
        .filter_map(|(b, a)| {
            let ((m0, o0, s0), (m1, o1, s1)) = (b.as_ref()?.totals(), a.as_ref()?.totals());
            let (main, others) = (m1.saturating_sub(m0), o1.saturating_sub(o0));
            let share = if main + others > 0 { others as f64 / (main + others) as f64 } else { f64::NAN };
            Some((s1.saturating_sub(s0) as f64 / cycles, share))
        })
        .unzip();
    let mean = |v: &[f64]| {
        let v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let threads = threads_after[1..].iter().flatten().map(|t| t.0.len()).max().map_or(f64::NAN, |t| t as f64);
    let w1 = epoch_secs();
    let rss: Vec<f64> = pids.iter().map(|p| peak_rss_mb(*p).unwrap_or(f64::NAN)).collect();
    let hz = rustix::param::clock_ticks_per_second() as f64;
    let cpu: Vec<f64> = before
        .iter()
        .zip(&after)
        .map(|(b, a)| match (b, a) {
            (Some(b), Some(a)) => (a - b) as f64 / hz / elapsed * 100.0,
            _ => f64::NAN,
        })
        .collect();
    let report = probe.finish()?;
    // A clean shutdown is part of the result: every process exits on SIGINT.
    let mut all: Vec<&mut Guard> = vec![&mut plant, &mut leader];
    all.extend(followers.iter_mut());
    let killed = stop_all(&mut all);
    let names: Vec<String> = killed
        .iter()
        .map(|&k| match k {
            0 => "the plant".to_string(),
            1 => "the leader".to_string(),
            k => format!("follower {}", k - 1),
        })
        .collect();
    if !names.is_empty() {
        eprintln!("  did not exit within {} s of SIGINT, killed: {}", EXIT_GRACE.as_secs(), names.join(", "));
    }
    let lat = in_window_ms(&report.latency_by_robot.concat(), w0, w1);
    let latency_p50_by_robot_ms =
        report.latency_by_robot.iter().skip(1).map(|r| Percentiles::of(&in_window_ms(r, w0, w1)).p50).collect();
    let spacing: Vec<f64> =
        report.last_spacing_error.iter().filter(|(at, _)| *at >= w0 && *at < w1).map(|(_, e)| *e).collect();
    let startup =
        report.first_answer_epoch_secs[1..].iter().map(|t| t.map_or(f64::NAN, |t| t - spawn_epoch)).fold(0.0, f64::max);
    let travelled = report.travelled_m.iter().rev().find(|(at, _, _)| *at < w1).map(|&(_, l, t)| (l, t));
    let fcpu = &cpu[1..];
    Ok(Run {
        imp,
        robots,
        rate_hz,
        latency_ms: Percentiles::of(&lat),
        latency_p50_by_robot_ms,
        latency_samples: lat.len(),
        latency_before_stamp: report.before_stamp,
        latency_without_source: report.without_source,
        echo_delivery_ms: Percentiles::of(&in_window_ms(&report.echo_delivery, w0, w1)),
        plant_tf_written_late_ms: Percentiles::of(&in_window_ms(&report.tf_written_late, w0, w1)),
        follower_cpu_pct_mean: fcpu.iter().sum::<f64>() / fcpu.len() as f64,
        follower_cpu_pct_max: fcpu.iter().copied().fold(0.0, f64::max),
        plant_cpu_pct: cpu[0],
        follower_rss_mb_max: rss[1..].iter().copied().fold(0.0, f64::max),
        plant_rss_mb: rss[0],
        follower_threads: threads,
        follower_switches_per_cycle: mean(&per_cycle),
        follower_middleware_cpu_share: mean(&middleware),
        startup_secs: startup,
        last_spacing_rms_m: if spacing.is_empty() {
            f64::NAN
        } else {
            (spacing.iter().map(|e| e * e).sum::<f64>() / spacing.len() as f64).sqrt()
        },
        leader_travelled_m: travelled.map_or(f64::NAN, |t| t.0),
        last_travelled_fraction: travelled.map_or(f64::NAN, |(l, t)| if l > 0.0 { t / l } else { 0.0 }),
        killed: names,
        error: None,
    })
}

/// The medians of one configuration's runs.
#[derive(Debug, Clone, Serialize)]
struct Summary {
    imp: Impl,
    robots: usize,
    rate_hz: f64,
    runs: usize,
    latency_p50_ms: f64,
    latency_p99_ms: f64,
    latency_max_ms: f64,
    follower_cpu_pct: f64,
    follower_cpu_pct_max: f64,
    plant_cpu_pct: f64,
    follower_rss_mb: f64,
    plant_rss_mb: f64,
    follower_threads: f64,
    follower_switches_per_cycle: f64,
    follower_middleware_cpu_share: f64,
    startup_secs: f64,
    last_spacing_rms_m: f64,
    leader_travelled_m: f64,
    last_travelled_fraction: f64,
    /// Runs that failed (their reasons are in the runs).
    failed_runs: usize,
    /// Runs in which a process had to be killed after SIGINT.
    unclean_runs: usize,
}

fn summarise(runs: &[Run]) -> Summary {
    let m = |f: fn(&Run) -> f64| median(runs.iter().map(f).collect());
    Summary {
        imp: runs[0].imp,
        robots: runs[0].robots,
        rate_hz: runs[0].rate_hz,
        runs: runs.len(),
        latency_p50_ms: m(|r| r.latency_ms.p50),
        latency_p99_ms: m(|r| r.latency_ms.p99),
        latency_max_ms: m(|r| r.latency_ms.max),
        follower_cpu_pct: m(|r| r.follower_cpu_pct_mean),
        follower_cpu_pct_max: m(|r| r.follower_cpu_pct_max),
        plant_cpu_pct: m(|r| r.plant_cpu_pct),
        follower_rss_mb: m(|r| r.follower_rss_mb_max),
        plant_rss_mb: m(|r| r.plant_rss_mb),
        follower_threads: m(|r| r.follower_threads),
        follower_switches_per_cycle: m(|r| r.follower_switches_per_cycle),
        follower_middleware_cpu_share: m(|r| r.follower_middleware_cpu_share),
        startup_secs: m(|r| r.startup_secs),
        last_spacing_rms_m: m(|r| r.last_spacing_rms_m),
        leader_travelled_m: m(|r| r.leader_travelled_m),
        last_travelled_fraction: m(|r| r.last_travelled_fraction),
        failed_runs: runs.iter().filter(|r| r.error.is_some()).count(),
        unclean_runs: runs.iter().filter(|r| !r.killed.is_empty()).count(),
    }
}

/// A goal, measured.
#[derive(Debug, Clone, Serialize)]
struct Goal {
    goal: String,
    measured: String,
    met: Option<bool>,
}

/// Whether a configuration's convoy held: every run produced figures and
/// shut down cleanly, the
/// last follower travelled at least 90 % of the leader's distance (a convoy
/// that never moved also rests at d), and its spacing error RMS is under `rms_m`.
fn held(s: &Summary, rms_m: f64) -> bool {
    s.failed_runs == 0 && s.unclean_runs == 0 && s.last_travelled_fraction >= 0.9 && s.last_spacing_rms_m < rms_m
}

fn goals(summaries: &[Summary]) -> Vec<Goal> {
    let find =
        |imp: Impl, n: usize, hz: f64| summaries.iter().find(|s| s.imp == imp && s.robots == n && s.rate_hz == hz);
    let not_run = |goal: &str| Goal { goal: goal.into(), measured: "not run".into(), met: None };
    let mut out = Vec::new();
    let goal = "at N = 25, 100 Hz: p99 loop latency ≤ 1.5 ms, follower CPU ≤ 1.0 % of a core, peak RSS ≤ 12 MB";
    out.push(match find(Impl::Rust, 25, 100.0) {
        Some(s) => Goal {
            goal: goal.into(),
            measured: format!("{:.3} ms, {:.2} %, {:.1} MB", s.latency_p99_ms, s.follower_cpu_pct, s.follower_rss_mb),
            met: Some(s.latency_p99_ms <= 1.5 && s.follower_cpu_pct <= 1.0 && s.follower_rss_mb <= 12.0),
        },
        None => not_run(goal),
    });
    let goal = "≥ 5× less CPU per follower than the rclpy peer with identical QoS, at N = 6 and N = 25";
    let mut ratios = Vec::new();
    for n in [6, 25] {
        for hz in [50.0, 100.0] {
            if let (Some(r), Some(p)) = (find(Impl::Rust, n, hz), find(Impl::Rclpy, n, hz)) {
                ratios.push((n, hz, p.follower_cpu_pct / r.follower_cpu_pct));
            }
        }
    }
    out.push(if ratios.is_empty() {
        not_run(goal)
    } else {
        Goal {
            goal: goal.into(),
            measured: ratios
                .iter()
                .map(|(n, hz, x)| format!("{x:.1}× at N = {n}, {hz} Hz"))
                .collect::<Vec<_>>()
                .join("; "),
            met: Some(ratios.iter().all(|r| r.2 >= 5.0)),
        }
    });
    let goal = "DDS Security at N = 6, 100 Hz: p99 latency and follower CPU within 1.5× of unsecured";
    out.push(match (find(Impl::Rust, 6, 100.0), find(Impl::RustSecured, 6, 100.0)) {
        (Some(r), Some(s)) => {
            let (p99, cpu) = (s.latency_p99_ms / r.latency_p99_ms, s.follower_cpu_pct / r.follower_cpu_pct);
            Goal {
                goal: goal.into(),
                measured: format!("p99 {p99:.2}×, CPU {cpu:.2}×"),
                met: Some(s.failed_runs == 0 && p99 <= 1.5 && cpu <= 1.5),
            }
        }
        _ => not_run(goal),
    });
    for n in [50, 100] {
        let goal = format!(
            "N = {n}, 100 Hz: every run held (every follower answering, the last one travelled ≥ 90 % of the leader's distance, spacing RMS < 1 cm, a clean shutdown)"
        );
        out.push(match find(Impl::Rust, n, 100.0) {
            Some(s) => Goal {
                goal,
                measured: format!(
                    "{} of {} runs failed, {} unclean; travelled {:.0} % of the leader's {:.0} m; {:.2} mm",
                    s.failed_runs,
                    s.runs,
                    s.unclean_runs,
                    s.last_travelled_fraction * 100.0,
                    s.leader_travelled_m,
                    s.last_spacing_rms_m * 1000.0
                ),
                met: Some(held(s, 0.01)),
            },
            None => Goal { goal, measured: "not run".into(), met: None },
        });
    }
    out
}

fn machine() -> String {
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, m)| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    format!("{cores} cores, {model}")
}

fn table(summaries: &[Summary]) -> String {
    let mut t = String::from(
        "| N | rate | follower | latency p50 / p99 / max (ms) | follower CPU (% core) | plant CPU | follower peak RSS (MB) | plant RSS | follower threads, switches per cycle, CPU outside the main thread | start-up (s) | last spacing RMS (mm) | travelled: leader (m), last follower |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for s in summaries {
        t.push_str(&format!(
            "| {} | {} Hz | {}{} | {:.3} / {:.3} / {:.3} | {:.2} (max {:.2}) | {:.1} | {:.1} | {:.1} | {:.0}, {:.1}, {:.0} % | {:.2} | {:.3} | {:.0}, {:.0} % |\n",
            s.robots, s.rate_hz, s.imp.name(), if s.failed_runs + s.unclean_runs > 0 { format!(" ({} of {} runs failed, {} unclean)", s.failed_runs, s.runs, s.unclean_runs) } else { String::new() }, s.latency_p50_ms, s.latency_p99_ms, s.latency_max_ms, s.follower_cpu_pct, s.follower_cpu_pct_max,
            s.plant_cpu_pct, s.follower_rss_mb, s.plant_rss_mb, s.follower_threads, s.follower_switches_per_cycle, s.follower_middleware_cpu_share * 100.0, s.startup_secs, s.last_spacing_rms_m * 1000.0,
            s.leader_travelled_m, s.last_travelled_fraction * 100.0
        ));
    }
    let cpu = |s: &Summary| s.follower_cpu_pct;
    let p99 = |s: &Summary| s.latency_p99_ms;
    let startup = |s: &Summary| s.startup_secs;
    let rss = |s: &Summary| s.follower_rss_mb;
    t.push_str(&ratio_table(
        summaries,
        Impl::Rclpy,
        1,
        &[
            ("CPU per follower, rclpy / Rust", &cpu),
            ("p99 latency, rclpy / Rust", &p99),
            ("start-up, rclpy / Rust", &startup),
        ],
    ));
    t.push_str(&ratio_table(
        summaries,
        Impl::RustSecured,
        2,
        &[
            ("secured / unsecured: p99 latency", &p99),
            ("CPU per follower", &cpu),
            ("follower RSS", &rss),
            ("start-up", &startup),
        ],
    ));
    t
}

/// One figure of a summary.
type Figure<'a> = &'a dyn Fn(&Summary) -> f64;

/// `other`'s figures over Rust's, for each size and rate both ran, with
/// `digits` decimals; empty if there is none.
fn ratio_table(summaries: &[Summary], other: Impl, digits: usize, columns: &[(&str, Figure)]) -> String {
    let rows: Vec<String> = summaries
        .iter()
        .filter(|s| s.imp == Impl::Rust)
        .filter_map(|r| {
            let o = summaries.iter().find(|s| s.imp == other && s.robots == r.robots && s.rate_hz == r.rate_hz)?;
            let cells: Vec<String> = columns.iter().map(|(_, f)| format!("{:.digits$}×", f(o) / f(r))).collect();
            Some(format!("| {} | {} Hz | {} |\n", r.robots, r.rate_hz, cells.join(" | ")))
        })
        .collect();
    if rows.is_empty() {
        return String::new();
    }
    let names: Vec<&str> = columns.iter().map(|(n, _)| *n).collect();
    format!(
        "\n| N | rate | {} |\n| --- | --- |{}\n{}",
        names.join(" | "),
        " --- |".repeat(columns.len()),
        rows.concat()
    )
}

pub fn run(args: &BenchArgs) -> Result<()> {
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
    // First, so that every process of every run inherits it (see `--nice`).
    if let Err(e) = crate::nodes::sched::set_nice(args.nice) {
        eprintln!("warning: --nice {}: {e}", args.nice);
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
    std::fs::create_dir_all(&args.out)?;
    // As a shell would take it back: arguments with spaces quoted.
    let command =
        std::env::args().map(|a| if a.contains(' ') { format!("\"{a}\"") } else { a }).collect::<Vec<_>>().join(" ");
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
                        r.follower_cpu_pct_mean,
                        r.follower_rss_mb_max,
                        r.startup_secs
                    );
                    by_impl[j].push(r);
                }
            }
            for runs in by_impl {
                summaries.push(summarise(&runs));
                all.extend(runs);
            }
        }
    }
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

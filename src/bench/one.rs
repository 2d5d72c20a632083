//! One run of `convoy bench`: one implementation, size and rate. Its phases:
//! the launch file and keystore, the probe, the plant, the followers, the
//! leader, the settling time, the measurement window, and a clean shutdown.

use super::measure::{
    cpu_ticks, epoch_secs, in_window_ms, median, peak_rss_mb, stop_all, Guard, Percentiles, Threads, EXIT_GRACE,
};
use super::probe::{self, ProbeReport};
use super::{BenchArgs, Impl};
use anyhow::{bail, Context as _, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The convoy's spacing d, metres.
const SPACING_M: f64 = 0.5;

/// The figures a run measures besides its latency, and the medians of
/// them a summary gives: in a run, the follower CPU is the mean over its
/// followers and the follower RSS the most of any.
#[derive(Debug, Clone, Copy, Serialize)]
pub(super) struct Figures {
    pub(super) follower_cpu_pct: f64,
    pub(super) follower_cpu_pct_max: f64,
    pub(super) plant_cpu_pct: f64,
    pub(super) follower_rss_mb: f64,
    pub(super) plant_rss_mb: f64,
    /// Threads of a follower process (the most of any).
    pub(super) follower_threads: f64,
    /// Context switches of a follower's threads per control cycle (one
    /// cycle: its own and its leader's sample in, its command and echo out),
    /// the mean over followers.
    pub(super) follower_switches_per_cycle: f64,
    /// The share of a follower's CPU spent outside its main thread (the
    /// node's executor): in the middleware's threads (RustDDS's, or those of
    /// rclpy's Fast DDS), the mean over followers.
    pub(super) follower_middleware_cpu_share: f64,
    pub(super) startup_secs: f64,
    pub(super) last_spacing_rms_m: f64,
    /// How far the leader had travelled by the window's end, metres.
    pub(super) leader_travelled_m: f64,
    /// How far the last follower had, as a fraction of the leader's distance.
    pub(super) last_travelled_fraction: f64,
}

impl Figures {
    /// A failed run's: none measured.
    const NONE: Self = Self::from_fields([f64::NAN; 12]);

    const fn from_fields(f: [f64; 12]) -> Self {
        Self {
            follower_cpu_pct: f[0],
            follower_cpu_pct_max: f[1],
            plant_cpu_pct: f[2],
            follower_rss_mb: f[3],
            plant_rss_mb: f[4],
            follower_threads: f[5],
            follower_switches_per_cycle: f[6],
            follower_middleware_cpu_share: f[7],
            startup_secs: f[8],
            last_spacing_rms_m: f[9],
            leader_travelled_m: f[10],
            last_travelled_fraction: f[11],
        }
    }

    fn fields(&self) -> [f64; 12] {
        [
            self.follower_cpu_pct,
            self.follower_cpu_pct_max,
            self.plant_cpu_pct,
            self.follower_rss_mb,
            self.plant_rss_mb,
            self.follower_threads,
            self.follower_switches_per_cycle,
            self.follower_middleware_cpu_share,
            self.startup_secs,
            self.last_spacing_rms_m,
            self.leader_travelled_m,
            self.last_travelled_fraction,
        ]
    }

    /// Each figure's median over `runs` (the finite ones).
    pub(super) fn median_of(runs: &[Run]) -> Self {
        let fields: Vec<[f64; 12]> = runs.iter().map(|r| r.figures.fields()).collect();
        Self::from_fields(std::array::from_fn(|j| median(fields.iter().map(|f| f[j]).collect())))
    }
}

/// The measurements of one run.
#[derive(Debug, Clone, Serialize)]
pub(super) struct Run {
    pub(super) imp: Impl,
    pub(super) robots: usize,
    pub(super) rate_hz: f64,
    pub(super) latency_ms: Percentiles,
    /// The latency's median of each follower, robot 1 first: the plant sends
    /// every robot's odometry in turn, robot 0 first, and the followers
    /// answer the same step on the same cores.
    pub(super) latency_p50_by_robot_ms: Vec<f64>,
    /// Echoes in the window: rate × (N − 1) a second when every one arrives.
    pub(super) latency_samples: usize,
    /// Echoes written before their stamp by the wall clock (counted at
    /// 0 ms); on one host there should be none.
    latency_before_stamp: u64,
    /// Echoes without a source timestamp, measured to their reception.
    latency_without_source: u64,
    /// How long after a follower wrote an echo the probe's DDS received it:
    /// the probe's side of a reading, which the latency leaves out.
    pub(super) echo_delivery_ms: Percentiles,
    /// How long after its stamp the plant wrote each step's `/tf` (which
    /// follows that step's odometry): the plant's part of the latency.
    pub(super) plant_tf_written_late_ms: Percentiles,
    #[serde(flatten)]
    pub(super) figures: Figures,
    /// The processes that did not exit within 10 s of SIGINT and were killed.
    pub(super) killed: Vec<String>,
    /// Why the run produced no figures, if it failed.
    pub(super) error: Option<String>,
}

impl Run {
    /// A run that failed: its figures are missing, its reason kept.
    pub(super) fn failed(imp: Impl, robots: usize, rate_hz: f64, error: String) -> Self {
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
            figures: Figures::NONE,
            killed: Vec::new(),
            error: Some(error),
        }
    }
}

/// Writes the run's launch file into `dir`: a circle wide enough for 100
/// robots 0.5 m apart under velocity pursuit (c0² > 99 d²), the feedback
/// gains the rclpy follower also uses.
fn write_config(dir: &Path, robots: usize, rate_hz: f64) -> Result<PathBuf> {
    let cfg = dir.join("convoy.yaml");
    std::fs::write(
        &cfg,
        format!(
            "name: bench\nduration_secs: 100000\nrate_hz: {rate_hz}\nrobots: {robots}\nspacing_m: {SPACING_M}\n\
             initial: {{x_m: 0.0, y_m: 0.0, theta_rad: 0.0}}\nleader: {{trajectory: circle, v_mps: 1.0, omega_radps: 0.1}}\n\
             followers: {{law: velocity_pursuit, gains: {{k_theta_per_s: 1.0, k_r_per_s: 1.0}}}}\n"
        ),
    )?;
    Ok(cfg)
}

/// The run's DDS Security: a keystore in `dir` under Enforce for a secured
/// run, none otherwise.
fn security(
    args: &BenchArgs,
    imp: Impl,
    robots: usize,
    domain: u16,
    dir: &Path,
) -> Result<convoy_ros::security::SecurityEnv> {
    if imp != Impl::RustSecured {
        return Ok(convoy_ros::security::SecurityEnv::OFF);
    }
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
    Ok(convoy_ros::security::SecurityEnv {
        enabled: true,
        strategy: convoy_ros::security::Strategy::Enforce,
        keystore: Some(keystore),
        enclave_override: None,
    })
}

/// How a run starts its processes: the program, launch file, domain,
/// security and scheduling they share, and where their logs go.
struct Starter<'a> {
    args: &'a BenchArgs,
    imp: Impl,
    robots: usize,
    rate_hz: f64,
    /// The nodes as convoy launch starts them (convoy-node where it was built).
    exe: PathBuf,
    cfg: String,
    domain: u16,
    dir: &'a Path,
    security: &'a convoy_ros::security::SecurityEnv,
    /// What the bench runs at (`run` set it); the nodes inherit it and are told so.
    nice: String,
}

/// The processes of a run.
struct Convoy {
    plant: Guard,
    followers: Vec<Guard>,
    leader: Guard,
}

impl Starter<'_> {
    /// What `ROS_*` and security say, and the parent's pid.
    fn env(&self, c: &mut Command) {
        for (k, v) in self.security.vars() {
            match v {
                Some(v) => c.env(k, v),
                None => c.env_remove(k),
            };
        }
        c.env("ROS_DOMAIN_ID", self.domain.to_string())
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            // Every process of a run stops by itself if the bench is killed.
            .env(crate::nodes::PARENT_PID_ENV, std::process::id().to_string())
            .env_remove("ROS_LOCALHOST_ONLY")
            .stdin(Stdio::null());
    }

    /// One of convoy's nodes: `args`, with what convoy launch gives a node.
    fn node(&self, args: &[&str]) -> Command {
        let mut c = Command::new(&self.exe);
        c.args(args).args(["--nice", &self.nice]).envs(crate::node_process::node_env());
        c
    }

    /// Starts `c` with its log (the nodes' default filter) in the run's
    /// directory, for a run that fails.
    fn spawn(&self, mut c: Command, name: &str) -> Result<Guard> {
        self.env(&mut c);
        let path = self.dir.join(format!("{name}.log"));
        let log = std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        Ok(Guard(c.stdout(Stdio::null()).stderr(log).spawn().with_context(|| format!("starting {name}"))?))
    }

    fn timeout(&self) -> Duration {
        Duration::from_secs_f64(self.args.startup_timeout_secs)
    }

    /// What a failed start says first: which run.
    fn which(&self) -> String {
        format!("{:?} N={} {} Hz", self.imp, self.robots, self.rate_hz)
    }

    fn follower(&self, i: usize) -> Command {
        let (robot, sched) = (i.to_string(), self.args.sched.arg());
        match self.imp {
            Impl::Rust | Impl::RustSecured => {
                self.node(&["follower", "--robot", &robot, "--config", &self.cfg, "--stamped-cmd", "--sched", sched])
            }
            Impl::Rclpy | Impl::RclpyDefaults => {
                let mut c = Command::new(&self.args.python);
                c.arg(&self.args.rclpy_follower).args(["--robot", &robot, "--spacing", &SPACING_M.to_string()]);
                c.args(["--qos", if self.imp == Impl::Rclpy { "convoy" } else { "defaults" }, "--sched", sched]);
                c
            }
        }
    }

    /// The plant, then (once the probe discovered it) the followers, then
    /// (once every follower answered its leader) the leader, as convoy
    /// launch starts them; returns once the leader drives.
    fn start(&self, mut probe: probe::Probe) -> Result<(Convoy, probe::Probe)> {
        let plant = self.spawn(self.node(&["plant", "--config", &self.cfg]), "plant")?;
        // Up before any other node, so that it holds a participant id they all
        // announce themselves to (as convoy launch starts it).
        anyhow::ensure!(
            probe.wait_for_plant(self.timeout()),
            "{}: the probe did not discover the plant within {} s",
            self.which(),
            self.args.startup_timeout_secs
        );
        let mut followers = Vec::with_capacity(self.robots - 1);
        for i in 1..self.robots {
            followers.push(self.spawn(self.follower(i), &format!("follower_{i}"))?);
        }
        if !probe.wait_until_answering(self.timeout()) {
            let report = probe.finish()?;
            let silent: Vec<String> = (1..self.robots)
                .filter(|&i| report.first_answer_epoch_secs[i].is_none())
                .map(|i| i.to_string())
                .collect();
            bail!(
                "{}: not every follower answered its leader within {} s (silent: {})",
                self.which(),
                self.args.startup_timeout_secs,
                silent.join(", ")
            );
        }
        // Last, as convoy launch starts it: onto a convoy at rest at its spacing.
        let leader = self.node(&["leader", "--config", &self.cfg, "--sched", self.args.sched.arg()]);
        let leader = self.spawn(leader, "leader")?;
        anyhow::ensure!(
            probe.wait_until_leader_drives(self.timeout()),
            "{}: the leader did not drive within {} s of its start",
            self.which(),
            self.args.startup_timeout_secs
        );
        Ok((Convoy { plant, followers, leader }, probe))
    }
}

impl Convoy {
    /// The plant's pid, then the followers'.
    fn pids(&self) -> Vec<u32> {
        std::iter::once(self.plant.0.id()).chain(self.followers.iter().map(|f| f.0.id())).collect()
    }

    /// Stops every process with SIGINT (a clean shutdown is part of the
    /// result); returns the ones that had to be killed, by name.
    fn stop(mut self) -> Vec<String> {
        let mut all: Vec<&mut Guard> = vec![&mut self.plant, &mut self.leader];
        all.extend(self.followers.iter_mut());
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
        names
    }
}

/// What the window read of the processes (the plant first, then the followers).
struct Window {
    /// Its ends, on the wall clock (epoch seconds).
    w0: f64,
    w1: f64,
    cpu_pct: Vec<f64>,
    rss_mb: Vec<f64>,
    /// Per follower: context switches per cycle, and the middleware threads' share of its CPU.
    switches_per_cycle: Vec<f64>,
    middleware_share: Vec<f64>,
    follower_threads: f64,
}

impl Window {
    /// Reads every process of `pids` before and after `secs`.
    fn measure(pids: &[u32], secs: f64, rate_hz: f64) -> Self {
        let w0 = epoch_secs();
        let t0 = Instant::now();
        let before: Vec<Option<u64>> = pids.iter().map(|p| cpu_ticks(*p)).collect();
        let threads_before: Vec<Option<Threads>> = pids.iter().map(|p| Threads::of(*p)).collect();
        std::thread::sleep(Duration::from_secs_f64(secs));
        let after: Vec<Option<u64>> = pids.iter().map(|p| cpu_ticks(*p)).collect();
        let threads_after: Vec<Option<Threads>> = pids.iter().map(|p| Threads::of(*p)).collect();
        let elapsed = t0.elapsed().as_secs_f64();
        let cycles = rate_hz * elapsed;
        let (switches_per_cycle, middleware_share): (Vec<f64>, Vec<f64>) = threads_before[1..]
            .iter()
            .zip(&threads_after[1..])
            .filter_map(|(b, a)| {
                let ((m0, o0, s0), (m1, o1, s1)) = (b.as_ref()?.totals(), a.as_ref()?.totals());
                let (main, others) = (m1.saturating_sub(m0), o1.saturating_sub(o0));
                let share = if main + others > 0 { others as f64 / (main + others) as f64 } else { f64::NAN };
                Some((s1.saturating_sub(s0) as f64 / cycles, share))
            })
            .unzip();
        let follower_threads =
            threads_after[1..].iter().flatten().map(Threads::count).max().map_or(f64::NAN, |t| t as f64);
        let w1 = epoch_secs();
        let rss_mb = pids.iter().map(|p| peak_rss_mb(*p).unwrap_or(f64::NAN)).collect();
        let hz = rustix::param::clock_ticks_per_second() as f64;
        let cpu_pct = (before.iter().zip(&after))
            .map(|(b, a)| match (b, a) {
                (Some(b), Some(a)) => (a - b) as f64 / hz / elapsed * 100.0,
                _ => f64::NAN,
            })
            .collect();
        Self { w0, w1, cpu_pct, rss_mb, switches_per_cycle, middleware_share, follower_threads }
    }
}

/// The mean of the finite values of `v`.
fn mean(v: &[f64]) -> f64 {
    let v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

impl Run {
    /// The run's figures from the probe's report and the window's readings.
    fn of(starter: &Starter, report: &ProbeReport, window: &Window, spawn_epoch: f64, killed: Vec<String>) -> Self {
        let (w0, w1) = (window.w0, window.w1);
        let lat = in_window_ms(&report.latency_by_robot.concat(), w0, w1);
        let latency_p50_by_robot_ms =
            report.latency_by_robot.iter().skip(1).map(|r| Percentiles::of(&in_window_ms(r, w0, w1)).p50).collect();
        let spacing: Vec<f64> =
            report.last_spacing_error.iter().filter(|(at, _)| *at >= w0 && *at < w1).map(|(_, e)| *e).collect();
        let startup = (report.first_answer_epoch_secs[1..].iter())
            .map(|t| t.map_or(f64::NAN, |t| t - spawn_epoch))
            .fold(0.0, f64::max);
        let travelled = report.travelled_m.iter().rev().find(|(at, _, _)| *at < w1).map(|&(_, l, t)| (l, t));
        let (cpu, rss) = (&window.cpu_pct, &window.rss_mb);
        let fcpu = &cpu[1..];
        let figures = Figures {
            follower_cpu_pct: fcpu.iter().sum::<f64>() / fcpu.len() as f64,
            follower_cpu_pct_max: fcpu.iter().copied().fold(0.0, f64::max),
            plant_cpu_pct: cpu[0],
            follower_rss_mb: rss[1..].iter().copied().fold(0.0, f64::max),
            plant_rss_mb: rss[0],
            follower_threads: window.follower_threads,
            follower_switches_per_cycle: mean(&window.switches_per_cycle),
            follower_middleware_cpu_share: mean(&window.middleware_share),
            startup_secs: startup,
            last_spacing_rms_m: if spacing.is_empty() {
                f64::NAN
            } else {
                (spacing.iter().map(|e| e * e).sum::<f64>() / spacing.len() as f64).sqrt()
            },
            leader_travelled_m: travelled.map_or(f64::NAN, |t| t.0),
            last_travelled_fraction: travelled.map_or(f64::NAN, |(l, t)| if l > 0.0 { t / l } else { 0.0 }),
        };
        Run {
            imp: starter.imp,
            robots: starter.robots,
            rate_hz: starter.rate_hz,
            latency_ms: Percentiles::of(&lat),
            latency_p50_by_robot_ms,
            latency_samples: lat.len(),
            latency_before_stamp: report.before_stamp,
            latency_without_source: report.without_source,
            echo_delivery_ms: Percentiles::of(&in_window_ms(&report.echo_delivery, w0, w1)),
            plant_tf_written_late_ms: Percentiles::of(&in_window_ms(&report.tf_written_late, w0, w1)),
            figures,
            killed,
            error: None,
        }
    }
}

/// Runs `imp` at `robots` and `rate_hz` on `domain`, its files in `dir`.
pub(super) fn run_one(
    args: &BenchArgs,
    imp: Impl,
    robots: usize,
    rate_hz: f64,
    domain: u16,
    dir: &Path,
) -> Result<Run> {
    std::fs::create_dir_all(dir)?;
    let cfg = write_config(dir, robots, rate_hz)?;
    let security = security(args, imp, robots, domain, dir)?;
    let starter = Starter {
        args,
        imp,
        robots,
        rate_hz,
        exe: crate::node_process::node_program()?,
        cfg: cfg.to_str().context("path")?.to_owned(),
        domain,
        dir,
        security: &security,
        nice: crate::nodes::sched::current_nice().unwrap_or(args.nice).to_string(),
    };
    // Listening before anything starts, so it hears every first answer.
    let probe = probe::Probe::start(domain, robots, SPACING_M, security.clone())?;
    let spawn_epoch = epoch_secs();
    let (convoy, probe) = starter.start(probe)?;
    std::thread::sleep(Duration::from_secs_f64(args.settle_secs_for(robots)));
    let window = Window::measure(&convoy.pids(), args.window_secs, rate_hz);
    let report = probe.finish()?;
    let killed = convoy.stop();
    Ok(Run::of(&starter, &report, &window, spawn_epoch, killed))
}

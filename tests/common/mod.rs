//! The one small harness of the process-level tests: run the built `convoy`
//! binary in a temporary directory and look at what it wrote.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A launch file shipped in `launch_configs/`.
pub fn launch_config(name: &str) -> PathBuf {
    root().join("launch_configs").join(name)
}

/// The `metrics.json` that `convoy sim`, `launch --out` or `analyze --out` wrote into `dir`.
pub fn metrics(dir: &Path) -> serde_json::Value {
    let path = dir.join("metrics.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Every shipped launch file, sorted.
pub fn launch_configs() -> Vec<PathBuf> {
    files_with_extension("launch_configs", "yaml")
}

/// The files of the repository's directory `dir` whose names end in `.ext`, sorted.
pub fn files_with_extension(dir: &str, ext: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join(dir))
        .unwrap_or_else(|e| panic!("{dir}/: {e}"))
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some(ext))
        .collect();
    v.sort();
    v
}

/// A test's working directory, removed when dropped, unless the variable
/// `CONVOY_TEST_KEEP` is set: then it is kept (its path printed), so that the
/// logs, bags and reports of a run that failed can be read afterwards
/// (`tests/soak.sh` sets it for the runs it repeats).
pub fn workdir() -> tempfile::TempDir {
    let mut dir = tempfile::Builder::new().prefix("convoy-test-").tempdir().expect("a temporary directory");
    if std::env::var_os("CONVOY_TEST_KEEP").is_some() {
        dir.disable_cleanup(true);
        eprintln!("keeping {}", dir.path().display());
    }
    dir
}

/// Says what a test measured against the bound it asserts (for
/// `tests/soak.sh`, which prints each run's figure nearest its bound):
/// `figure: NAME = VALUE (bound BOUND, P % of it)`. An upper bound; for a
/// lower one, pass the margin's complement (what is missing against what
/// may be).
pub fn figure(name: &str, value: f64, bound: f64) {
    let share = if bound != 0.0 { 100.0 * value / bound } else { f64::INFINITY };
    eprintln!("figure: {name} = {value:.6} (bound {bound}, {share:.1} % of it)");
}

/// Runs `convoy ARGS` in `dir` and returns its output.
pub fn convoy(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_convoy")).args(args).current_dir(dir).output().expect("convoy runs")
}

/// Text of a process's stderr.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Text of a process's stdout.
pub fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

// --- ROS 2 processes -------------------------------------------------------------

use std::process::{Child, ExitStatus, Stdio};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// The ROS 2 distributions whose rclpy the interoperability tests talk to.
pub const DISTROS: [&str; 2] = ["kilted", "jazzy"];

static SERIAL: Mutex<()> = Mutex::new(());

/// DDS tests of one binary run one at a time: a convoy is several processes
/// and the machine has two cores.
pub fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The python of an rclpy venv made by tests/interop/setup.sh.
pub fn venv_python(distro: &str) -> PathBuf {
    let p = root().join(format!(".venv-{distro}/bin/python"));
    assert!(
        p.exists(),
        "{} is missing: run tests/run.sh (or tests/interop/setup.sh) to install the rclpy peers",
        p.display()
    );
    p
}

/// A process that is stopped (SIGINT, then SIGKILL) when dropped, so a
/// failing test leaves nothing behind.
pub struct Proc {
    pub name: String,
    pub child: Child,
    pub log: PathBuf,
}

impl Proc {
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    pub fn signal(&self, sig: &str) {
        let _ = Command::new("kill").args([format!("-{sig}"), self.pid().to_string()]).status();
    }

    /// Waits up to `secs` for the process to exit.
    pub fn wait_for(&mut self, secs: f64) -> Option<ExitStatus> {
        let end = Instant::now() + Duration::from_secs_f64(secs);
        while Instant::now() < end {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        None
    }

    /// SIGINT, and the exit status within `secs`.
    pub fn interrupt(&mut self, secs: f64) -> Option<ExitStatus> {
        self.signal("INT");
        self.wait_for(secs)
    }

    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            self.signal("INT");
            if self.wait_for(5.0).is_none() {
                let _ = self.child.kill();
                let _ = self.child.wait();
            }
        }
    }
}

/// One test's DDS world: its own domain, confined to loopback.
pub struct Ros {
    pub domain: u16,
    pub dir: tempfile::TempDir,
}

impl Ros {
    pub fn new(domain: u16) -> Self {
        Self { domain, dir: workdir() }
    }

    /// Puts `cmd` in this test's domain, confined to loopback, unsecured.
    pub fn env(&self, cmd: &mut Command) {
        cmd.env("ROS_DOMAIN_ID", self.domain.to_string())
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            .env_remove("ROS_LOCALHOST_ONLY")
            .env_remove("CONVOY_NETWORK_ADDRESS")
            .env_remove("ROS_SECURITY_ENABLE")
            .env_remove("ROS_SECURITY_STRATEGY")
            .env_remove("ROS_SECURITY_KEYSTORE")
            .env_remove("ROS_SECURITY_ENCLAVE_OVERRIDE");
    }

    /// Runs `convoy ARGS` to its end in this test's directory and domain,
    /// with extra environment variables; returns its output.
    pub fn run(&self, args: &[&str], vars: &[(String, String)]) -> Output {
        self.run_command(Command::new(env!("CARGO_BIN_EXE_convoy")), args, vars)
    }

    /// [`Ros::run`] as an [`instrument`] (a player whose delivery is measured).
    pub fn run_instrument(&self, args: &[&str], vars: &[(String, String)]) -> Output {
        self.run_command(instrument(Path::new(env!("CARGO_BIN_EXE_convoy"))), args, vars)
    }

    fn run_command(&self, mut cmd: Command, args: &[&str], vars: &[(String, String)]) -> Output {
        cmd.args(args).current_dir(self.dir.path()).stdin(Stdio::null());
        self.env(&mut cmd);
        cmd.envs(vars.iter().map(|(k, v)| (k, v)));
        cmd.output().expect("convoy runs")
    }

    /// A path in this test's directory.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// Writes a launch file into this test's directory.
    pub fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.path(name);
        std::fs::write(&p, text).expect("write");
        p
    }

    /// A shipped example (`launch_configs/NAME`, 6 robots) with `robots`
    /// robots instead, written into this test's directory.
    pub fn example_with_robots(&self, name: &str, robots: usize) -> PathBuf {
        let text = std::fs::read_to_string(launch_config(name)).expect("the example");
        assert!(text.contains("robots: 6\n"), "{name} no longer has 6 robots");
        let stem = name.trim_end_matches(".yaml");
        self.write(
            &format!("{stem}-{robots}-robots.yaml"),
            &text.replace("robots: 6\n", &format!("robots: {robots}\n")),
        )
    }

    /// Starts `convoy ARGS`, its output in `NAME.log`.
    pub fn convoy(&self, name: &str, args: &[&str]) -> Proc {
        self.convoy_with_env(name, args, &[])
    }

    /// Starts `convoy ARGS` with extra environment variables (libfaketime's, say).
    pub fn convoy_with_env(&self, name: &str, args: &[&str], vars: &[(String, String)]) -> Proc {
        self.spawn_convoy(Command::new(env!("CARGO_BIN_EXE_convoy")), name, args, vars)
    }

    /// Starts `convoy ARGS` as an [`instrument`]: a recorder or a player
    /// that measures nodes and must keep up with them.
    pub fn convoy_instrument(&self, name: &str, args: &[&str], vars: &[(String, String)]) -> Proc {
        self.spawn_convoy(instrument(Path::new(env!("CARGO_BIN_EXE_convoy"))), name, args, vars)
    }

    fn spawn_convoy(&self, mut cmd: Command, name: &str, args: &[&str], vars: &[(String, String)]) -> Proc {
        let log = self.path(&format!("{name}.log"));
        let file = std::fs::File::create(&log).expect("log");
        cmd.args(args)
            .current_dir(self.dir.path())
            .stdin(Stdio::null())
            .stdout(file.try_clone().expect("dup"))
            .stderr(file);
        self.env(&mut cmd);
        cmd.envs(vars.iter().map(|(k, v)| (k, v)));
        Proc { name: name.into(), child: cmd.spawn().expect("convoy starts"), log }
    }

    /// Runs the rclpy peer of `distro` to completion (at most `timeout_secs`)
    /// and returns its JSON summary; panics with its output if it failed.
    pub fn peer(&self, distro: &str, args: &[&str], timeout_secs: f64) -> serde_json::Value {
        let p = self.peer_start(distro, args);
        self.peer_finish(p, timeout_secs)
    }

    /// Starts the rclpy peer of `distro` in the background, at the nodes'
    /// priority ([`instrument`]).
    pub fn peer_start(&self, distro: &str, args: &[&str]) -> Proc {
        let log = self.path(&format!("peer-{distro}-{}.log", args[0]));
        let mut cmd = instrument(&venv_python(distro));
        cmd.arg(root().join("tests/interop/peer.py")).args(args).current_dir(self.dir.path());
        cmd.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(std::fs::File::create(&log).expect("log"));
        self.env(&mut cmd);
        Proc { name: format!("peer {distro} {}", args[0]), child: cmd.spawn().expect("python starts"), log }
    }

    /// Waits for a peer started with [`Ros::peer_start`] and returns its summary.
    pub fn peer_finish(&self, mut p: Proc, timeout_secs: f64) -> serde_json::Value {
        let args = p.name.clone();
        let distro = args.clone();
        let status = p.wait_for(timeout_secs);
        let mut out = String::new();
        if let Some(mut s) = p.child.stdout.take() {
            use std::io::Read;
            let _ = s.read_to_string(&mut out);
        }
        let status = status.unwrap_or_else(|| {
            panic!("{distro} peer {args:?} timed out after {timeout_secs} s; stderr:\n{}", p.log_text())
        });
        assert!(status.success(), "{distro} peer {args:?} failed: {out}\nstderr:\n{}", p.log_text());
        serde_json::from_str(out.lines().last().unwrap_or("{}")).unwrap_or_else(|e| panic!("peer output {out:?}: {e}"))
    }
}

/// The nice value the control nodes run at (their `--nice` default).
pub const CONTROL_NICE: i32 = -10;

/// A command for `program` that runs it at [`CONTROL_NICE`] (through
/// nice(1), which adds to this process's value): a test's measuring
/// instrument (an rclpy observer, a recorder) must keep up with the nodes it
/// measures, which run at that priority; below them, on a busy machine it
/// would be the first to fall behind and the test would measure itself.
pub fn instrument(program: &Path) -> Command {
    let mut cmd = Command::new("nice");
    cmd.args(["-n", &(CONTROL_NICE - own_nice()).to_string()]).arg(program);
    cmd
}

/// This process's nice value (field 19 of /proc/self/stat).
pub fn own_nice() -> i32 {
    let stat = std::fs::read_to_string("/proc/self/stat").expect("/proc/self/stat");
    let after = &stat[stat.rfind(')').expect("comm") + 2..];
    after.split(' ').nth(16).and_then(|n| n.parse().ok()).expect("the nice field")
}

/// The pids of processes whose command line contains `needle`.
pub fn pids_matching(needle: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else { continue };
        if pid == std::process::id() {
            continue;
        }
        if let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) {
            let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
            if cmdline.contains(needle) && cmdline.contains("convoy") {
                out.push(pid);
            }
        }
    }
    out
}

/// The compression of every chunk of an MCAP file, in order (none for an
/// unchunked file), as the `mcap` crate reads it: an independent check of the
/// layout a storage preset asked for.
pub fn chunk_compressions(file: &Path) -> Vec<String> {
    let bytes = std::fs::read(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    mcap::read::LinearReader::new(&bytes)
        .expect("mcap")
        .filter_map(|r| match r.expect("a record") {
            mcap::records::Record::Chunk { header, .. } => Some(header.compression),
            _ => None,
        })
        .collect()
}

/// The writers a recording's `convoy_writers` record names for each robot's
/// odometry, `/robot0/odom` first.
pub fn odom_writers(bag: &Path, robots: usize) -> Vec<String> {
    let bag = convoy_bag::Bag::open(bag).expect("the bag opens");
    let record = bag.last_metadata_record("convoy_writers").expect("the bag reads").expect("a record of writers");
    (0..robots)
        .map(|i| record.get(&format!("/robot{i}/odom")).cloned().unwrap_or_else(|| panic!("no writer of robot {i}")))
        .collect()
}

/// Waits until `cond` holds or `secs` pass; returns whether it held.
pub fn eventually(secs: f64, mut cond: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + Duration::from_secs_f64(secs);
    while Instant::now() < end {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    cond()
}

/// Waits until a process's log contains `needle`.
pub fn log_contains(p: &Proc, needle: &str, secs: f64) -> bool {
    eventually(secs, || p.log_text().contains(needle))
}

/// Seconds since the Unix epoch, the clock the plant stamps odometry on.
pub fn epoch_secs() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).expect("after 1970").as_secs_f64()
}

/// One odometry sample as the recording peer writes it.
#[derive(Debug, Clone, Copy)]
pub struct OdomRow {
    pub stamp: f64,
    pub robot: usize,
    pub x: f64,
    pub y: f64,
    pub v: f64,
}

/// Reads the recording peer's CSV.
pub fn read_odom_csv(path: &Path) -> Vec<OdomRow> {
    let text = std::fs::read_to_string(path).expect("recording");
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().expect("number")).collect();
            OdomRow { stamp: f[0], robot: f[1] as usize, x: f[2], y: f[3], v: f[5] }
        })
        .collect()
}
pub mod faults;

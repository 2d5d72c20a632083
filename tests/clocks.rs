//! Clocks that disagree: a 5-robot convoy on Example 2's sinusoid with a
//! plant per robot, each plant and follower in its own process, where every
//! follower and all but one plant run on a clock shifted by libfaketime
//! (±0.5 s, ±5 s; LD_PRELOAD, installed by tests/run.sh), so that each
//! follower's leader and own odometry come from clocks 0.5 to 10 s apart;
//! the followers' clocks also run 500 ppm fast or slow; one follower's wall
//! clock steps 2 s ahead mid-run, as an NTP step or `date -s` would (its
//! monotonic clock, which Linux never steps, is left alone); and the last
//! robot's plant runs 500 ppm slow.
//!
//! What clock handling guarantees, and what is asserted: each follower
//! estimates each source's offset from its samples alone, and logs it: every
//! estimate equals the offset the test gave libfaketime to within 5 ms
//! (libfaketime's own offsets are exact to a millisecond or two, a follower's
//! estimate includes the minimum one-way delay, and 500 ppm adds half a
//! millisecond a second); the stepped follower, whose control runs on the
//! monotonic clock, notices nothing (no jump, never stale); no follower
//! raises a drift alarm; every follower's median spacing error stays under
//! 2 mm; and when robot 3's plant is killed, follower 4 commands zero within
//! its staleness timeout + 0.1 s, whatever its clock.
//!
//! Why the median and not the RMS: what mishandled clocks do to a convoy is a
//! steady error, as long as the run (an offset of 0.5 s taken as a delay puts
//! a follower 0.5 m off at 1 m/s; 500 ppm of drift left in, 15 mm after 30
//! s), and the median of |e| shows it whole, from 2 ms of misalignment on.
//! What a busy host does is short: all the processes stall together for 0.1
//! to 0.3 s (seen in soaks and in CI, `top` showing the hypervisor stealing
//! 10-37 %), the commands come late, and the spacing swings by centimetres
//! for a moment. The RMS counts that whole (5.3 mm in one CI run, 0.3-0.4 mm
//! in a quiet one); the median does not, unless the host stalls for half the
//! run. The RMS and the maximum are printed beside it.
//!
//! One convoy runs at a time. An earlier version ran a one-clock convoy
//! beside this one, as a reference on the same machine: 24 nodes and two
//! recorders at 100 Hz kept both cores 99.6 % busy (`top`, 2026-12-21), and
//! then commands came late at random and both convoys failed their bounds
//! together (20 mm of spacing RMS in one clock as in skewed, a stop 0.67 s
//! after the kill). The reference is now the offline model of the same
//! launch file (`convoy sim`: one clock, no delay, the same cores), printed
//! beside the live figures, not asserted: the live bag must be put on the
//! recorder's clock from receive times, where each robot's minimum one-way
//! delay is indistinguishable from its clock's offset (0.1-0.2 mm of error
//! at 1 m/s on one host). DDS stays on loopback, in this test's own domain.

mod common;

use common::{figure, serial, stderr, Ros};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const FAKETIME: &str = "/usr/lib/x86_64-linux-gnu/faketime/libfaketimeMT.so.1";
const ROBOTS: usize = 5;
/// When robot 3's plant is killed, seconds into the run; the recording
/// goes on until 2 s after, to see follower 4 stop.
const KILL_SECS: f64 = 24.0;
const STALE_TIMEOUT_SECS: f64 = 0.3;
/// How far a follower's logged estimate of a source's offset may be from
/// the offset given to libfaketime, seconds (see the module's notes).
const ESTIMATE_TOLERANCE_SECS: f64 = 5e-3;

/// One convoy's clocks: for each process, a libfaketime spec (`+5`, `-0.5`,
/// `+0 x1.0005`) or `None` for the real clock.
#[derive(Debug, Clone, Copy)]
struct Clocks {
    name: &'static str,
    plants: [Option<&'static str>; ROBOTS],
    followers: [Option<&'static str>; ROBOTS - 1],
    /// This follower's wall clock steps: (robot, seconds into the run, its spec after).
    step: Option<(usize, f64, &'static str)>,
}

/// A spec's offset, seconds (its rate aside).
fn offset_secs(spec: Option<&str>) -> f64 {
    spec.map_or(0.0, |s| s.split(' ').next().and_then(|o| o.parse().ok()).expect("an offset in seconds"))
}

/// Follower i's leader and own plants disagree by 0.5, 5.5, 10 and 5.5 s,
/// and its own clock differs from both and drifts 500 ppm against them;
/// follower 2's wall clock steps from +0.5 s to +2.5 s at 12 s. Robot 4's
/// plant runs 500 ppm slow: a robot whose wheels turn 500 ppm slow, an
/// actuator error that the constant-distance law answers with a steady
/// spacing error of about 500·10⁻⁶ · v / k_r = 0.5 mm, which no handling of
/// clocks removes.
const SKEWED: Clocks = Clocks {
    name: "skewed",
    plants: [None, Some("+0.5"), Some("-5"), Some("+5"), Some("-0.5 x0.9995")],
    followers: [Some("-0.5 x1.0005"), Some("+0.5 x0.9995"), Some("+5 x1.0005"), Some("-5 x0.9995")],
    step: Some((2, 12.0, "+2.5 x0.9995")),
};

fn epoch_nanos() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).expect("after 1970").as_nanos() as u64
}

/// The environment that puts a process on the clock `spec`; with
/// `step_file`, the spec is read from that file (re-read every second) and
/// only the wall clock is shifted.
fn faked(spec: Option<&str>, step_file: Option<&std::path::Path>) -> Vec<(String, String)> {
    let Some(spec) = spec else { return Vec::new() };
    assert!(std::path::Path::new(FAKETIME).exists(), "{FAKETIME} is missing: run tests/run.sh (it installs faketime)");
    let mut v = vec![("LD_PRELOAD".into(), FAKETIME.into())];
    match step_file {
        None => v.push(("FAKETIME".into(), spec.into())),
        Some(f) => {
            std::fs::write(f, format!("{spec}\n")).expect("step file");
            v.push(("FAKETIME_TIMESTAMP_FILE".into(), f.display().to_string()));
            v.push(("FAKETIME_CACHE_DURATION".into(), "1".into()));
            v.push(("DONT_FAKE_MONOTONIC".into(), "1".into()));
        }
    }
    v
}

/// A convoy running: its processes, its recorder and its world.
struct Running {
    clocks: Clocks,
    ros: Ros,
    /// The launch file the convoy runs.
    cfg: String,
    recorder: common::Proc,
    procs: Vec<common::Proc>,
    step_file: std::path::PathBuf,
}

/// Starts a convoy with `clocks` in `domain`: its recorder, its plants and
/// its followers (the leader comes once they follow: [`start_leader`]).
fn start(domain: u16, clocks: Clocks) -> Running {
    let ros = Ros::new(domain);
    let cfg = ros.example_with_robots("example2-sinusoid-velocity-pursuit.yaml", ROBOTS);
    let cfg = cfg.to_str().expect("utf8");
    let mut topics: Vec<String> = (0..ROBOTS).map(|i| format!("/robot{i}/odom")).collect();
    topics.extend((0..ROBOTS).map(|i| format!("/robot{i}/cmd_vel")));
    let mut args = vec!["record", "-o", "bag", "--config", cfg];
    args.extend(topics.iter().map(String::as_str));
    // The measuring instrument keeps up with the nodes it measures: it runs
    // at their priority (`convoy launch --record` starts it so), not below it.
    let recorder = ros.convoy_instrument("record", &args, &[]);
    let step_file = ros.path("step");
    let mut procs = Vec::new();
    for (i, clock) in clocks.plants.iter().enumerate() {
        let robot = i.to_string();
        procs.push(ros.convoy_with_env(
            &format!("plant_{i}"),
            &["plant", "--config", cfg, "--robots", &robot],
            &faked(*clock, None),
        ));
    }
    for (k, clock) in clocks.followers.iter().enumerate() {
        let i = k + 1;
        let file = clocks.step.filter(|s| s.0 == i).map(|_| step_file.as_path());
        let robot = i.to_string();
        procs.push(ros.convoy_with_env(
            &format!("follower_{i}"),
            &["follower", "--robot", &robot, "--config", cfg],
            &faked(*clock, file),
        ));
    }
    Running { clocks, ros, cfg: cfg.to_string(), recorder, procs, step_file }
}

/// Whether every follower of a convoy follows its leader (both odometry
/// streams heard), as `convoy launch` waits before it starts the leader.
fn all_follow(c: &Running) -> bool {
    c.procs
        .iter()
        .filter(|p| p.name.starts_with("follower_"))
        .all(|p| p.log_text().contains("leader odometry received; following"))
}

/// Starts the leader, on a convoy at rest in line (see [`all_follow`]).
fn start_leader(c: &mut Running) {
    let leader = c.ros.convoy("leader", &["leader", "--config", &c.cfg]);
    c.procs.push(leader);
}

/// What one convoy measured.
struct Outcome {
    clocks: Clocks,
    /// Each follower's spacing RMS from `convoy analyze` of the recording, metres.
    rms_m: Vec<f64>,
    /// Each follower's median |spacing error| from the same analysis, metres.
    median_m: Vec<f64>,
    /// Each follower's largest |spacing error| from the same analysis, metres.
    max_m: Vec<f64>,
    /// From the kill of robot 3's plant to follower 4's first zero command, seconds.
    stopped_after_secs: f64,
    /// Each follower's log.
    follower_logs: Vec<String>,
    logs: String,
}

impl Outcome {
    /// The convoy's spacing RMS: the root mean square of its followers', metres.
    fn convoy_rms_m(&self) -> f64 {
        (self.rms_m.iter().map(|r| r * r).sum::<f64>() / self.rms_m.len() as f64).sqrt()
    }
}

/// Stops a convoy that ran (robot 3's plant killed at `killed_ns`) and measures it.
fn finish(mut c: Running, killed_ns: u64, waited_secs: f64) -> Outcome {
    let name = c.clocks.name;
    assert!(c.recorder.interrupt(10.0).is_some_and(|s| s.success()), "{name}: recorder: {}", c.recorder.log_text());
    let mut logs = String::new();
    let mut follower_logs = Vec::new();
    for mut p in c.procs {
        if p.name != "plant_3" {
            assert!(p.interrupt(10.0).is_some(), "{name}: {} did not stop within 10 s of SIGINT", p.name);
        }
        if p.name.starts_with("follower_") {
            follower_logs.push(p.log_text());
        }
        logs.push_str(&format!("--- {}\n{}", p.name, p.log_text()));
    }
    // The file's 10 s of transient, counted from the leader's start.
    let text = std::fs::read_to_string(&c.cfg).expect("cfg");
    assert!(text.contains("transient_secs: 10\n"), "the launch file's transient changed");
    let analysis_cfg = c.ros.write(
        "analysis.yaml",
        &text.replace("transient_secs: 10\n", &format!("transient_secs: {:.2}\n", 10.0 + waited_secs)),
    );
    let o = common::convoy(
        c.ros.dir.path(),
        &["analyze", "bag", "--out", "analysis", "-q", "--config", analysis_cfg.to_str().expect("utf8")],
    );
    assert!(o.status.success(), "{name}: analyze: {}\n{logs}", stderr(&o));
    let m = common::metrics(&c.ros.path("analysis"));
    let (rms_m, median_m, max_m) = (spacing_m(&m, "rms"), spacing_m(&m, "median"), spacing_m(&m, "max"));

    // Follower 4's commands after the kill: the first zero, and nothing but zeros after it.
    let bag = convoy_bag::Bag::open(c.ros.path("bag")).expect("bag");
    let mut after: Vec<(u64, bool)> = Vec::new();
    bag.for_each_message(
        |_, _| {},
        |msg| {
            if msg.topic.name == "/robot4/cmd_vel" && msg.log_time_ns > killed_ns {
                let t: convoy_ros::msg::Twist = convoy_ros::cdr::decode(msg.data).expect("twist");
                after.push((msg.log_time_ns, t.linear.x == 0.0 && t.angular.z == 0.0));
            }
            Ok(())
        },
    )
    .expect("reads");
    after.sort_unstable();
    let first_zero =
        after.iter().position(|a| a.1).unwrap_or_else(|| panic!("{name}: follower 4 never stopped\n{logs}"));
    assert!(after[first_zero..].iter().all(|a| a.1), "{name}: follower 4 moved again after stopping");
    let stopped_after_secs = (after[first_zero].0 - killed_ns) as f64 * 1e-9;
    Outcome { clocks: c.clocks, rms_m, median_m, max_m, stopped_after_secs, follower_logs, logs }
}

/// Every offset a follower's log gives for `source` ("leader" or "own"):
/// its clock less this host's wall clock, seconds.
fn logged_offsets(log: &str, source: &str) -> Vec<f64> {
    let needle = format!("{source} odometry: its clock reads ");
    log.lines().filter_map(|l| l.split(&needle).nth(1)?.split(' ').next()?.parse().ok()).collect()
}

/// Follower i's clock handling in `o`: each logged estimate of its leader's
/// and its own plant's clock against the offsets given, nothing but the
/// stop after the kill said as a warning, and the stepped follower calm.
fn check_clock_handling(o: &Outcome) {
    let c = &o.clocks;
    for (k, log) in o.follower_logs.iter().enumerate() {
        let i = k + 1;
        let own_clock = offset_secs(c.followers[k]);
        for (source, plant) in [("leader", i - 1), ("own", i)] {
            let truth = offset_secs(c.plants[plant]) - own_clock;
            let logged = logged_offsets(log, source);
            assert!(!logged.is_empty(), "{}: follower {i} logged no estimate of its {source} clock:\n{log}", c.name);
            for estimate in logged {
                figure(
                    &format!("{}: follower {i}'s {source} clock estimate, error (s)", c.name),
                    (estimate - truth).abs(),
                    ESTIMATE_TOLERANCE_SECS,
                );
                assert!(
                    (estimate - truth).abs() <= ESTIMATE_TOLERANCE_SECS,
                    "{}: follower {i} estimates its {source} clock at {estimate:+.6} s from its own, given {truth:+.3} s:\n{log}",
                    c.name
                );
            }
        }
        let warnings: Vec<&str> = log.lines().filter(|l| l.contains("WARN")).collect();
        let allowed = |l: &&str| i == 4 && l.contains("leader odometry stale");
        assert!(
            warnings.iter().all(allowed),
            "{}: follower {i} warned (a stale leader is follower 4's after the kill only):\n{}",
            c.name,
            warnings.join("\n")
        );
    }
}

/// Each follower's spacing RMS in the offline model of `cfg` (one clock, no
/// delay), over the live analysis's window (the 10 s transient to the kill), metres.
fn offline_rms_m(ros: &Ros, cfg: &str) -> Vec<f64> {
    let out =
        common::convoy(ros.dir.path(), &["sim", cfg, "--duration", &KILL_SECS.to_string(), "--out", "offline", "-q"]);
    assert!(out.status.success(), "convoy sim: {}", stderr(&out));
    spacing_m(&common::metrics(&ros.path("offline")), "rms")
}

/// Each follower's `spacing_error_{stat}_m` in a metrics.json, metres.
fn spacing_m(metrics: &serde_json::Value, stat: &str) -> Vec<f64> {
    let key = format!("spacing_error_{stat}_m");
    metrics["followers"]
        .as_array()
        .expect("followers")
        .iter()
        .map(|f| f[&key].as_f64().unwrap_or_else(|| panic!("no {key} in {metrics}")))
        .collect()
}

#[test]
fn offsets_steps_and_drift_of_plants_and_followers_leave_the_convoy_as_good_as_one_clock() {
    let _serial = serial();
    let spawned = Instant::now();
    let mut c = start(71, SKEWED);
    // The leader drives once every follower follows, as `convoy launch`
    // starts its leader: a leader that drove off while a follower was still
    // building its participant (1.5 s once, on a busy start) opened a gap
    // whose catch-up, at constant distance, was still 37 mm of R1's spacing
    // RMS after the transient.
    assert!(
        common::eventually(60.0, || all_follow(&c)),
        "not every follower follows within 60 s:\n{}",
        c.procs.iter().map(|p| format!("--- {}\n{}", p.name, p.log_text())).collect::<String>()
    );
    start_leader(&mut c);
    // The analysis counts its transient from the first samples, which the
    // plants sent before the leader started: it skips the wait too.
    let waited_secs = spawned.elapsed().as_secs_f64();
    let start = Instant::now();
    let until = |secs: f64| {
        if let Some(d) = Duration::from_secs_f64(secs).checked_sub(start.elapsed()) {
            std::thread::sleep(d);
        }
    };
    if let Some((_, at, after)) = c.clocks.step {
        until(at);
        std::fs::write(&c.step_file, format!("{after}\n")).expect("step");
    }
    until(KILL_SECS);
    c.procs.iter().find(|p| p.name == "plant_3").expect("plant 3").signal("KILL");
    let killed = epoch_nanos();
    until(KILL_SECS + 2.0);
    let offline = offline_rms_m(&c.ros, &c.cfg);
    let o = finish(c, killed, waited_secs);

    let mm = |v: &[f64]| v.iter().map(|r| format!("{:.3}", r * 1e3)).collect::<Vec<_>>().join(" ");
    let table = format!(
        "skewed: spacing median |e| R1-R4 {} mm; RMS {} mm (convoy {:.3} mm); max {} mm; \
         stopped {:.3} s after the kill\n\
         the offline model of the same file: RMS R1-R4 {} mm",
        mm(&o.median_m),
        mm(&o.rms_m),
        o.convoy_rms_m() * 1e3,
        mm(&o.max_m),
        o.stopped_after_secs,
        mm(&offline)
    );
    eprintln!("{table}");
    let name = o.clocks.name;
    figure(&format!("{name}: follower 4 stopped after the kill (s)"), o.stopped_after_secs, STALE_TIMEOUT_SECS + 0.1);
    assert!(
        o.stopped_after_secs <= STALE_TIMEOUT_SECS + 0.1,
        "{name}: stopped {} s after the kill\n{table}",
        o.stopped_after_secs
    );
    // Every follower within 2 mm, the plant's drift included (its 0.5 mm of
    // actuator error): the median, which a clock mishandled moves and a
    // stalled host does not (the module's notes).
    for (k, &e) in o.median_m.iter().enumerate() {
        figure(&format!("{name}: R{} spacing median |e| (m)", k + 1), e, 2e-3);
        assert!(e <= 2e-3, "{name}: R{}: median |e| {e} m\n{table}\n{}", k + 1, o.logs);
    }
    check_clock_handling(&o);
}

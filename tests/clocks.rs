//! Clocks that disagree: a 5-robot convoy on Example 2's sinusoid with one
//! plant per robot, each plant and follower on its own clock shifted by
//! libfaketime (LD_PRELOAD, installed by tests/run.sh), against the same
//! convoy on one clock. The recorder and the analysis run on the real clock;
//! `convoy analyze` puts the robots on the bag's receive time. Each run ends
//! by killing robot 3's plant while robot 4's keeps publishing: follower 4
//! must command zero within its staleness timeout + 0.1 s, whatever its
//! clock. In one run follower 2's wall clock steps 2 s ahead mid-run, as an
//! NTP step or `date -s` would (its monotonic clock, which Linux never
//! steps, is left alone), and it must keep following. A case over its
//! spacing bound runs once more and fails only if it is over again (twelve
//! processes share two cores). DDS stays on loopback, in this test's own
//! domains.

mod common;

use common::{launch_config, serial, stderr, Ros};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const FAKETIME: &str = "/usr/lib/x86_64-linux-gnu/faketime/libfaketimeMT.so.1";
const ROBOTS: usize = 5;
/// Recording from the start; the metrics skip Example 2's 10 s transient.
const RECORD_SECS: f64 = 24.0;
const STALE_TIMEOUT_SECS: f64 = 0.3;

/// Each process's clock: a libfaketime spec (`+5`, `-0.5`, `+0 x1.0005`),
/// or `None` for the real one.
#[derive(Debug, Clone, Copy, Default)]
struct Clocks {
    plants: [Option<&'static str>; ROBOTS],
    followers: [Option<&'static str>; ROBOTS - 1],
    /// This follower's wall clock steps: (robot, seconds into the run, its spec after).
    step: Option<(usize, f64, &'static str)>,
}

impl Clocks {
    /// Every follower at `f`; the plants of robots 1 and 3 at `p` (so a
    /// follower's leader and own odometry come from clocks that disagree too).
    fn mixed(f: &'static str, p: &'static str) -> Self {
        Self { plants: [None, Some(p), None, Some(p), None], followers: [Some(f); ROBOTS - 1], step: None }
    }
}

struct Outcome {
    /// Each follower's spacing RMS, metres.
    rms_m: Vec<f64>,
    /// From the kill of robot 3's plant to follower 4's first zero command, seconds.
    stopped_after_secs: f64,
    logs: String,
}

impl Outcome {
    /// The convoy's spacing RMS: the root mean square over its followers, metres.
    fn convoy_rms_m(&self) -> f64 {
        (self.rms_m.iter().map(|r| r * r).sum::<f64>() / self.rms_m.len() as f64).sqrt()
    }
}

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

/// Runs the convoy with `clocks`.
fn run(domain: u16, clocks: Clocks) -> Outcome {
    let ros = Ros::new(domain);
    let text = std::fs::read_to_string(launch_config("example2-sinusoid-velocity-pursuit.yaml")).expect("cfg");
    let text = text.replace("robots: 6", &format!("robots: {ROBOTS}"));
    assert!(text.contains(&format!("robots: {ROBOTS}")));
    let cfg = ros.write("clocks.yaml", &text);
    let cfg = cfg.to_str().expect("utf8");
    let mut topics: Vec<String> = (0..ROBOTS).map(|i| format!("/robot{i}/odom")).collect();
    topics.extend((0..ROBOTS).map(|i| format!("/robot{i}/cmd_vel")));
    let mut args = vec!["record", "-o", "bag", "--config", cfg];
    args.extend(topics.iter().map(String::as_str));
    let mut recorder = ros.convoy("record", &args);
    let mut watcher = ros.convoy("watch", &["record", "-o", "stop", "/robot4/cmd_vel"]);
    let step_file = ros.path("step");
    let mut procs = Vec::new();
    for (i, clock) in clocks.plants.iter().enumerate() {
        let name = format!("plant_{i}");
        let robot = i.to_string();
        procs.push(ros.convoy_with_env(&name, &["plant", "--config", cfg, "--robots", &robot], &faked(*clock, None)));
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
    procs.push(ros.convoy("leader", &["leader", "--config", cfg]));
    let start = Instant::now();
    let until = |secs: f64| {
        if let Some(d) = Duration::from_secs_f64(secs).checked_sub(start.elapsed()) {
            std::thread::sleep(d);
        }
    };
    if let Some((_, at, after)) = clocks.step {
        until(at);
        std::fs::write(&step_file, format!("{after}\n")).expect("step");
    }
    until(RECORD_SECS);
    assert!(recorder.interrupt(10.0).is_some_and(|s| s.success()), "recorder: {}", recorder.log_text());
    until(RECORD_SECS + 0.5);
    let plant3 = procs.iter_mut().find(|p| p.name == "plant_3").expect("plant 3");
    plant3.signal("KILL");
    let killed_ns = epoch_nanos();
    until(RECORD_SECS + 2.0);
    assert!(watcher.interrupt(10.0).is_some_and(|s| s.success()), "watcher: {}", watcher.log_text());
    let mut logs = String::new();
    for mut p in procs {
        if p.name != "plant_3" {
            assert!(p.interrupt(10.0).is_some(), "{} did not stop within 10 s of SIGINT", p.name);
        }
        logs.push_str(&format!("--- {}\n{}", p.name, p.log_text()));
    }

    let o = common::convoy(ros.dir.path(), &["analyze", "bag", "--out", "analysis", "-q"]);
    assert!(o.status.success(), "analyze: {}\n{logs}", stderr(&o));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ros.path("analysis/metrics.json")).expect("metrics"))
            .expect("json");
    let rms_m = m["followers"]
        .as_array()
        .expect("followers")
        .iter()
        .map(|f| f["spacing_error_rms_m"].as_f64().expect("rms"))
        .collect();

    // Follower 4's commands after the kill: the first zero, and nothing but zeros after it.
    let bag = convoy_bag::Bag::open(ros.path("stop")).expect("watch bag");
    let mut after: Vec<(u64, bool)> = Vec::new();
    bag.for_each_message(
        |_, _| {},
        |msg| {
            if msg.log_time_ns > killed_ns {
                let t: convoy_ros::msg::Twist = convoy_ros::cdr::decode(msg.data).expect("twist");
                after.push((msg.log_time_ns, t.linear.x == 0.0 && t.angular.z == 0.0));
            }
            Ok(())
        },
    )
    .expect("reads");
    let first_zero = after.iter().position(|a| a.1).unwrap_or_else(|| panic!("follower 4 never stopped\n{logs}"));
    assert!(after[first_zero..].iter().all(|a| a.1), "follower 4 moved again after stopping");
    let stopped_after_secs = (after[first_zero].0 - killed_ns) as f64 * 1e-9;
    Outcome { rms_m, stopped_after_secs, logs }
}

#[test]
fn offsets_and_drift_of_plants_and_followers_leave_the_convoy_as_good_as_one_clock() {
    let _serial = serial();
    // The one-clock convoy varies from run to run (the plants' ticks fall
    // on the timer's millisecond grid anew each time), so it runs twice,
    // first and last, and the cases are held to the mean of the two.
    let first = run(70, Clocks::default());
    let stepped = Clocks { step: Some((2, 12.0, "+2.5")), ..Clocks::mixed("+0.5", "-0.5") };
    let fast = "+0 x1.0005";
    let slow = "+0 x0.9995";
    let drifting =
        Clocks { plants: [None; ROBOTS], followers: [Some(fast), Some(slow), Some(fast), Some(slow)], step: None };
    let cases: [(&str, Clocks); 6] = [
        ("+0.5 s, follower 2 stepped to +2.5 s at 12 s", stepped),
        ("-0.5 s", Clocks::mixed("-0.5", "+0.5")),
        ("+5 s", Clocks::mixed("+5", "-5")),
        ("-5 s", Clocks::mixed("-5", "+5")),
        ("500 ppm, followers", drifting),
        ("500 ppm, followers and plants 1 and 3", Clocks::mixed(fast, slow)),
    ];
    let mut outcomes = Vec::new();
    for (k, (name, clocks)) in cases.into_iter().enumerate() {
        outcomes.push((k as u16, name, clocks, run(72 + k as u16, clocks)));
    }
    let last = run(71, Clocks::default());
    let reference_m = (first.convoy_rms_m() + last.convoy_rms_m()) / 2.0;
    let mut table = vec![format!(
        "one clock: convoy {:.3} mm (runs {:.3} and {:.3}), {:?} and {:?}, stopped {:.3} and {:.3} s after the kill",
        reference_m * 1e3,
        first.convoy_rms_m() * 1e3,
        last.convoy_rms_m() * 1e3,
        first.rms_m,
        last.rms_m,
        first.stopped_after_secs,
        last.stopped_after_secs
    )];
    let mut failures = Vec::new();
    let line = |name: &str, o: &Outcome| {
        format!(
            "{name}: convoy {:.3} mm ({:.2}x), {:?}, stopped {:.3} s after the kill",
            o.convoy_rms_m() * 1e3,
            o.convoy_rms_m() / reference_m,
            o.rms_m,
            o.stopped_after_secs
        )
    };
    for (k, name, clocks, o) in outcomes {
        table.push(line(name, &o));
        // A plant whose clock runs slow is a robot whose wheels turn slow:
        // an actuator error of 500 ppm, which the constant-distance law
        // answers with a spacing error of about 500e-6 · v / k_r = 0.5 mm.
        // No clock handling removes that, so that case is held to 2 mm only.
        let physical = clocks.plants.iter().any(|p| p.is_some_and(|s| s.contains('x')));
        let spacing_fails =
            |o: &Outcome| (!physical && o.convoy_rms_m() > 1.5 * reference_m) || o.rms_m.iter().any(|&r| r > 2e-3);
        // Twelve processes on two shared cores: a case over the bound runs
        // once more (the table shows both), and fails only if it is over again.
        let o = if spacing_fails(&o) {
            let again = run(80 + k, clocks);
            table.push(line(&format!("{name}, run again"), &again));
            again
        } else {
            o
        };
        if spacing_fails(&o) {
            failures.push(format!("{name}: spacing\n{}", o.logs));
        }
        if clocks.step.is_some() {
            let follower_2 = o.logs.split("--- ").find(|l| l.starts_with("follower_2")).unwrap_or_default();
            assert!(!follower_2.contains("stale"), "{name}: follower 2 went stale:\n{follower_2}");
        }
        if o.stopped_after_secs > STALE_TIMEOUT_SECS + 0.1 {
            failures.push(format!("{name}: stopped {} s after the kill\n{}", o.stopped_after_secs, o.logs));
        }
        assert!(o.logs.contains("clock reads"), "{name}: no offset estimate logged");
    }
    eprintln!("{}", table.join("\n"));
    for r in [&first, &last] {
        assert!(r.stopped_after_secs <= STALE_TIMEOUT_SECS + 0.1, "one clock: {}", r.stopped_after_secs);
    }
    assert!(failures.is_empty(), "{}\n{}", table.join("\n"), failures.join("\n"));
}

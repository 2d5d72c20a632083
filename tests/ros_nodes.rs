//! The convoy as separate ROS 2 processes over real DDS: fidelity to the
//! offline simulator, a mixed-law convoy, robustness when a follower dies and
//! comes back, and the launcher's process handling. Each test has its own
//! ROS_DOMAIN_ID, confined to loopback.

mod common;

use common::{epoch_secs, eventually, launch_config, log_contains, metrics, pids_matching, read_odom_csv, serial, Ros};
use serde_json::Value;

fn f(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} in {v}"))
}

/// Tolerances: each launched radius within 2 % of sqrt(c0² − i d²) (the
/// issue's bound) and within 0.5 % of the simulator's; spacing RMS under
/// 5 mm; path and heading RMS within 10 % of the simulator's. The same holds
/// between `convoy analyze` of the run's recording (`--record`, its chunks
/// zstd as asked) and of `convoy sim --bag` on the same file.
#[test]
fn a_launched_circle_settles_on_the_closed_form_radii_and_agrees_with_convoy_sim() {
    let _serial = serial();
    let ros = Ros::new(31);
    let cfg = launch_config("example1-circle-velocity-pursuit.yaml");
    let cfg = cfg.to_str().expect("utf8");
    let live = ros.path("live");
    let live_bag = ros.path("live-bag");
    let mut launch = ros.convoy(
        "launch",
        &[
            "launch",
            cfg,
            "--duration",
            "45",
            "--out",
            live.to_str().expect("utf8"),
            "--record",
            live_bag.to_str().expect("utf8"),
            "--storage-preset-profile",
            "zstd_fast",
        ],
    );
    let status = launch.wait_for(90.0).expect("the launcher ends after --duration");
    assert!(status.success(), "{}", launch.log_text());
    let sim = ros.path("sim");
    let sim_bag = ros.path("sim-bag");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_convoy"))
        .args(["sim", cfg, "--duration", "45", "--quiet", "--out", sim.to_str().expect("utf8")])
        .args(["--bag", sim_bag.to_str().expect("utf8")])
        .output()
        .expect("sim");
    assert!(out.status.success());
    for (bag, report) in [(&live_bag, "live-report"), (&sim_bag, "sim-report")] {
        let out = common::convoy(ros.dir.path(), &["analyze", bag.to_str().expect("utf8"), "--out", report, "-q"]);
        assert!(out.status.success(), "analyze {}: {}", bag.display(), common::stderr(&out));
    }
    // The recording's layout is the one asked of the launcher: zstd chunks.
    let chunks = common::chunk_compressions(&live_bag.join("live-bag_0.mcap"));
    assert!(!chunks.is_empty() && chunks.iter().all(|c| c == "zstd"), "{chunks:?}");
    // One plant wrote every robot's odometry, and the recording says so.
    let writers = common::odom_writers(&live_bag, 6);
    assert!(writers.iter().all(|w| w == &writers[0] && w.len() == 24), "{writers:?}");
    // The monitor's live metrics against the simulator's, and the recording's analysis
    // against the simulator's bag: the same tolerances.
    compare_metrics("launched", &metrics(&live), &metrics(&sim));
    compare_metrics("recorded", &metrics(&ros.path("live-report")), &metrics(&ros.path("sim-report")));
}

/// A launched run's metrics (`what`: from the monitor, or from its recording) against
/// the simulator's: the radii of sqrt(c0² − i d²) within 2 %, and within 0.5 % of the
/// simulator's; spacing RMS under 5 mm; path and heading RMS within 10 %.
fn compare_metrics(what: &str, live: &Value, sim: &Value) {
    let (lf, sf) = (live["followers"].as_array().expect("followers"), sim["followers"].as_array().expect("followers"));
    assert_eq!(lf.len(), 5, "{live}");
    assert!(f(live, "samples") > 4000.0, "{what}: {} odometry sets", live["samples"]);
    let c0 = 0.5 / (2.0 * 0.13_f64.sin());
    for (l, s) in lf.iter().zip(sf) {
        let robot = l["robot"].as_u64().expect("robot");
        let closed = f(l, "closed_form_radius_m");
        assert!((closed - (c0 * c0 - robot as f64 * 0.25).sqrt()).abs() < 1e-4);
        let radius = f(l, "steady_state_radius_m");
        let off_sim = (radius - f(s, "steady_state_radius_m")).abs();
        common::figure(&format!("R{robot} {what}: radius off the simulator's (m)"), off_sim, 0.005 * closed);
        common::figure(&format!("R{robot} {what}: spacing RMS (m)"), f(l, "spacing_error_rms_m"), 5e-3);
        assert!((radius - closed).abs() < 0.02 * closed, "R{robot}: {what} radius {radius} vs closed form {closed}");
        assert!(off_sim < 0.005 * closed, "R{robot}: {what} radius vs sim");
        assert!(f(l, "spacing_error_rms_m") < 5e-3, "R{robot}: {what} spacing {}", l["spacing_error_rms_m"]);
        for key in ["path_error_rms_m", "heading_error_rms_rad"] {
            let (a, b) = (f(l, key), f(s, key));
            common::figure(&format!("R{robot} {what}: {key} off the simulator's"), (a - b).abs(), 0.1 * b + 1e-3);
            assert!((a - b).abs() <= 0.1 * b + 1e-3, "R{robot}: {key} {what} {a} vs sim {b}");
        }
    }
}

#[test]
fn a_mixed_law_convoy_runs() {
    let _serial = serial();
    let ros = Ros::new(32);
    let cfg = launch_config("mixed-laws.yaml");
    let out = ros.path("out");
    // A recorder beside it, choosing its topics as ros2 bag record does: the
    // odometry by a regex, the commands by type, robot 1's odometry and
    // everything of robot 2 left out, /tf and /diagnostics not chosen; its
    // chunks compressed (tests/bags.rs checks what the presets write).
    let bag = ros.path("filtered");
    let mut recorder = ros.convoy(
        "record",
        &[
            "record",
            "-o",
            bag.to_str().expect("utf8"),
            "--regex",
            "/robot[0-9]+/odom",
            "--topic-types",
            "geometry_msgs/msg/Twist",
            "--exclude-topics",
            "/robot1/odom",
            "--exclude-regex",
            ".*/robot2/.*",
            "--storage-preset-profile",
            "zstd_fast",
        ],
    );
    let mut launch = ros.convoy(
        "launch",
        &["launch", cfg.to_str().expect("utf8"), "--duration", "20", "--out", out.to_str().expect("utf8")],
    );
    // Mid-run, its ~/split_bagfile: the bag goes on in a second file.
    assert!(common::log_contains(&launch, "every follower follows", 60.0), "{}", launch.log_text());
    std::thread::sleep(std::time::Duration::from_secs(5));
    let split = ros.run(&["bag", "split-bagfile"], &[]);
    assert!(split.status.success(), "{}{}", common::stdout(&split), common::stderr(&split));
    let status = launch.wait_for(60.0).expect("ends");
    assert!(status.success(), "{}", launch.log_text());
    assert!(recorder.interrupt(20.0).expect("the recorder stops").success(), "{}", recorder.log_text());
    let recorded = convoy_bag::Bag::open(&bag).expect("the filtered bag");
    let files = &recorded.metadata().files;
    assert_eq!(files.len(), 2, "{}", recorder.log_text());
    assert!(files.iter().all(|f| f.message_count > 1000), "{files:?}");
    let mut topics: Vec<&str> =
        recorded.metadata().topics_with_message_count.iter().map(|t| t.topic_metadata.name.as_str()).collect();
    topics.sort();
    let mut expected: Vec<String> = (0..6).filter(|&i| i != 2).map(|i| format!("/robot{i}/cmd_vel")).collect();
    expected.extend([0, 3, 4, 5].map(|i| format!("/robot{i}/odom")));
    expected.sort();
    assert_eq!(topics, expected, "{}", recorder.log_text());
    // The leader starts once every follower follows, so the run opens with
    // the convoy at rest in line, d apart, as the offline simulator's does.
    assert!(launch.log_text().contains("every follower follows (5 in"), "{}", launch.log_text());
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).expect("trajectory.csv");
    let first: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect::<Vec<f64>>())
        .take_while(|r| r[0] < 1e-9)
        .collect();
    assert_eq!(first.len(), 6, "the first sample set: {first:?}");
    for r in &first[1..] {
        let (robot, x, y) = (r[1], r[2], r[3]);
        assert!((x + 0.5 * robot).hypot(y) < 0.01, "robot {robot} at ({x}, {y}) when the run starts");
    }
    let m = metrics(&out);
    let laws: Vec<&str> =
        m["followers"].as_array().expect("followers").iter().map(|f| f["law"].as_str().expect("law")).collect();
    assert_eq!(
        laws,
        ["velocity_pursuit", "deviated_pursuit", "proportional_navigation", "deviated_pursuit", "velocity_pursuit"]
    );
    for fm in m["followers"].as_array().expect("followers") {
        assert!(f(fm, "spacing_error_max_m") < 0.05, "{fm}");
        assert!(f(fm, "path_error_max_m") < 0.15, "{fm}");
    }
}

/// Under `topology: leader_predecessor` the followers beyond R₁ also
/// subscribe to /robot0/odom and feed C₁ of its speed forward. On a circle
/// that shows: each pursuer circles slower than R₀, and the leader's share
/// pulls it in by (C₁/k_r)(v − v₀), a steady range below d that grows down
/// the convoy and that the predecessor alone would not have. The launched
/// convoy keeps the ranges the offline model keeps.
#[test]
fn a_leader_predecessor_convoy_hears_the_leader_and_keeps_the_offline_models_ranges() {
    let _serial = serial();
    let ros = Ros::new(29);
    let cfg = ros.write(
        "leader-predecessor.yaml",
        "name: leader-predecessor\nduration_secs: 25\nrate_hz: 100\nrobots: 4\nspacing_m: 0.5\ntransient_secs: 15\n\
         initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}\nleader: {trajectory: circle, v_mps: 0.5, omega_radps: 0.25}\n\
         followers: {law: velocity_pursuit, topology: leader_predecessor, leader_weight: 1.0}\n",
    );
    let cfg = cfg.to_str().expect("utf8");
    let live = ros.path("live");
    let mut launch = ros.convoy("launch", &["launch", cfg, "--out", live.to_str().expect("utf8")]);
    let status = launch.wait_for(60.0).expect("the launcher ends after duration_secs");
    let log = launch.log_text();
    assert!(status.success(), "{log}");
    for i in [2, 3] {
        assert!(
            log.contains(&format!("robot {i} feeds forward the convoy leader's speed from /robot0/odom, C1 = 1")),
            "{log}"
        );
    }
    assert!(log.contains("convoy leader odometry received; feeding its speed forward"), "{log}");
    assert!(!log.contains("convoy leader odometry stale"), "{log}");
    let sim = ros.path("sim");
    let out = common::convoy(ros.dir.path(), &["sim", cfg, "--quiet", "--out", sim.to_str().expect("utf8")]);
    assert!(out.status.success(), "{}", common::stderr(&out));
    let (live, sim) = (metrics(&live), metrics(&sim));
    for (l, s) in
        live["followers"].as_array().expect("followers").iter().zip(sim["followers"].as_array().expect("followers"))
    {
        // The steady range offset |r − d|, in both: about 1.5, 2.9 and 4.3 cm.
        let (l_med, s_med) = (f(l, "spacing_error_median_m"), f(s, "spacing_error_median_m"));
        common::figure(
            &format!("R{} |r − d| median, live against offline (m)", l["robot"]),
            (l_med - s_med).abs(),
            0.002,
        );
        assert!((l_med - s_med).abs() < 0.002, "R{}: live {l_med} m, offline {s_med} m", l["robot"]);
    }
    let offset = |m: &Value, i: usize| f(&m["followers"][i], "spacing_error_median_m");
    assert!(offset(&sim, 2) > 0.01 && offset(&sim, 2) > offset(&sim, 1), "the leader's share shows: {sim}");
}

/// Freezes follower_3 for a second (SIGSTOP, SIGCONT): robot 3 drives again.
/// Kills follower_2 with SIGKILL, then restarts it by hand. Robot 2 stops
/// within the plant's 0.5 s cmd_vel timeout, robots 3 and 4 stop behind it
/// (their leader is still), nobody drifts or collides, and after the restart
/// every spacing error is back under 5 cm within 9 s.
#[test]
fn killing_a_follower_stops_the_robots_behind_it_and_a_restarted_follower_rejoins() {
    let _serial = serial();
    let ros = Ros::new(33);
    let cfg = ros.write(
        "line.yaml",
        "name: kill-and-restart\nduration_secs: 600\nrate_hz: 100\nrobots: 5\nspacing_m: 0.5\n\
         initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}\nleader: {trajectory: circle, v_mps: 0.5, omega_radps: 0.0}\n\
         followers: {law: velocity_pursuit, limits: {v_max_mps: 1.5, omega_max_radps: 4.0}}\n",
    );
    let cfg = cfg.to_str().expect("utf8");
    let csv = ros.path("odom.csv");
    let recorder =
        ros.peer_start("kilted", &["record", "--robots", "5", "--secs", "26", "--out", csv.to_str().expect("utf8")]);
    let _plant = ros.convoy("plant", &["plant", "--config", cfg]);
    let _leader = ros.convoy("leader", &["leader", "--config", cfg]);
    let followers: Vec<_> = (1..5)
        .map(|i| ros.convoy(&format!("follower_{i}"), &["follower", "--robot", &i.to_string(), "--config", cfg]))
        .collect();
    // Follower 3 frozen for a second first (SIGSTOP, then SIGCONT): RustDDS's
    // threads end when their poll is interrupted by the stop, and the
    // follower must notice and build its participant again.
    std::thread::sleep(std::time::Duration::from_secs(3));
    followers[2].signal("STOP");
    std::thread::sleep(std::time::Duration::from_secs(1));
    followers[2].signal("CONT");
    let resumed_at = epoch_secs();
    std::thread::sleep(std::time::Duration::from_secs(5));
    followers[1].signal("KILL");
    let killed_at = epoch_secs();
    std::thread::sleep(std::time::Duration::from_secs(5));
    let restarted_at = epoch_secs();
    let _again = ros.convoy("follower_2-again", &["follower", "--robot", "2", "--config", cfg]);
    let summary = ros.peer_finish(recorder, 60.0);
    assert_eq!(summary["ok"], true);

    let rows = read_odom_csv(&csv);
    let at =
        |robot: usize, lo: f64, hi: f64| rows.iter().filter(move |r| r.robot == robot && r.stamp >= lo && r.stamp < hi);
    // Robot 3 drives again after its follower's freeze, whether or not the
    // stop ended its DDS threads (the follower says so when it did).
    let rebuilt = followers[2].log_text().contains("DDS participant's threads have ended");
    eprintln!("follower 3 after SIGSTOP/SIGCONT: {}", if rebuilt { "rebuilt its participant" } else { "kept it" });
    let driving: Vec<_> = at(3, resumed_at + 3.0, killed_at).collect();
    assert!(
        driving.len() > 100 && driving.iter().all(|r| r.v > 0.3),
        "robot 3 does not drive again 3 s after its follower's freeze ({} samples, speeds {:?}):\n{}",
        driving.len(),
        driving.iter().map(|r| r.v).take(5).collect::<Vec<_>>(),
        followers[2].log_text()
    );
    // Robot 2 stops within the 0.5 s timeout (plus DDS and tick slack).
    for r in at(2, killed_at + 0.7, restarted_at) {
        assert_eq!(r.v, 0.0, "robot 2 still moves {:.2} s after its follower died", r.stamp - killed_at);
    }
    for robot in [2, 3, 4] {
        let still: Vec<_> = at(robot, killed_at + 1.5, restarted_at).collect();
        assert!(still.len() > 200, "robot {robot}: {} samples while stopped", still.len());
        assert!(still.iter().all(|r| r.v.abs() < 0.02), "robot {robot} keeps moving behind a dead follower");
        let (a, b) = (still[0], still[still.len() - 1]);
        assert!(
            (b.x - a.x).hypot(b.y - a.y) < 0.05,
            "robot {robot} drifts {:.3} m while stopped",
            (b.x - a.x).hypot(b.y - a.y)
        );
    }
    // Nobody collides: consecutive robots never closer than half the spacing.
    let mut by_stamp = std::collections::BTreeMap::<i64, [Option<(f64, f64)>; 5]>::new();
    for r in &rows {
        by_stamp.entry((r.stamp * 1e6).round() as i64).or_default()[r.robot] = Some((r.x, r.y));
    }
    let mut last_errors = Vec::new();
    for (stamp, set) in &by_stamp {
        let t = *stamp as f64 * 1e-6;
        for i in 1..5 {
            if let (Some(a), Some(b)) = (set[i - 1], set[i]) {
                let r = (a.0 - b.0).hypot(a.1 - b.1);
                assert!(r > 0.25, "robots {} and {i} within {r:.3} m", i - 1);
                if t > restarted_at + 9.0 {
                    last_errors.push((i, r - 0.5));
                }
            }
        }
    }
    assert!(!last_errors.is_empty(), "no samples after the rejoin");
    let worst = last_errors.iter().map(|(_, e)| e.abs()).fold(0.0, f64::max);
    common::figure("rejoin: largest spacing error 9 s after the restart (m)", worst, 0.05);
    for (i, e) in &last_errors {
        assert!(e.abs() < 0.05, "robot {i}: spacing error {e:.3} m 9 s after follower_2 restarted");
    }
    assert!(at(2, restarted_at + 9.0, f64::INFINITY).all(|r| r.v > 0.3), "robot 2 is not moving again");
}

fn running_launch(ros: &Ros, cfg_text: &str) -> (common::Proc, String) {
    let cfg = ros.write("convoy-under-test.yaml", cfg_text);
    let cfg = cfg.to_str().expect("utf8").to_string();
    let launch = ros.convoy("launch", &["launch", &cfg, "--duration", "300"]);
    // The launcher starts the leader once every follower follows.
    assert!(
        log_contains(&launch, "[plant]", 20.0)
            && log_contains(&launch, "every follower follows (3 in", 30.0)
            && log_contains(&launch, "[leader]", 20.0),
        "{}",
        launch.log_text()
    );
    assert_eq!(pids_matching(&cfg).len(), 1 + 1 + 1 + 3, "launcher, plant, leader and three followers");
    (launch, cfg)
}

const FOUR_ROBOTS: &str = "name: launcher\nduration_secs: 300\nrate_hz: 50\nrobots: 4\nspacing_m: 0.5\n\
    initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}\nleader: {trajectory: circle, v_mps: 0.5, omega_radps: 0.2}\n\
    followers: {law: velocity_pursuit}\n";

#[test]
fn the_launcher_shuts_down_cleanly_on_sigint_and_sigterm_and_leaves_no_orphans() {
    let _serial = serial();
    for sig in ["INT", "TERM"] {
        let ros = Ros::new(34);
        let (mut launch, cfg) = running_launch(&ros, FOUR_ROBOTS);
        launch.signal(sig);
        let status = launch.wait_for(20.0).expect("the launcher exits");
        assert!(status.success(), "SIG{sig}: {status}\n{}", launch.log_text());
        let log = launch.log_text();
        assert!(log.contains("shutting down: SIG"), "{log}");
        for node in ["plant", "leader", "follower_1", "follower_3"] {
            assert!(log.contains(&format!("[{node}]")) && log.contains("stopping (SIGINT)"), "{node}: {log}");
        }
        assert!(pids_matching(&cfg).is_empty(), "orphans after SIG{sig}: {:?}", pids_matching(&cfg));
    }
}

#[test]
fn nodes_stop_by_themselves_when_the_launcher_is_killed() {
    let _serial = serial();
    let ros = Ros::new(35);
    let (launch, cfg) = running_launch(&ros, FOUR_ROBOTS);
    launch.signal("KILL");
    assert!(eventually(5.0, || pids_matching(&cfg).is_empty()), "orphans: {:?}", pids_matching(&cfg));
}

#[test]
fn a_node_that_dies_ends_the_launch_with_a_failure_unless_respawn_is_asked() {
    let _serial = serial();
    let ros = Ros::new(36);
    let (mut launch, cfg) = running_launch(&ros, FOUR_ROBOTS);
    let victim = pids_matching(&format!("follower --robot 2 --config {cfg}"));
    assert_eq!(victim.len(), 1);
    let _ = std::process::Command::new("kill").args(["-KILL", &victim[0].to_string()]).status();
    let status = launch.wait_for(20.0).expect("the launcher exits");
    assert_eq!(status.code(), Some(1), "{}", launch.log_text());
    assert!(launch.log_text().contains("follower_2 died"));
    assert!(pids_matching(&cfg).is_empty());

    let ros = Ros::new(37);
    let (mut launch, cfg) = running_launch(&ros, &format!("{FOUR_ROBOTS}respawn: true\nrespawn_delay_secs: 0.5\n"));
    let victim = pids_matching(&format!("follower --robot 2 --config {cfg}"));
    let _ = std::process::Command::new("kill").args(["-KILL", &victim[0].to_string()]).status();
    assert!(log_contains(&launch, "respawned follower_2", 10.0), "{}", launch.log_text());
    let again = pids_matching(&format!("follower --robot 2 --config {cfg}"));
    assert!(again.len() == 1 && again != victim, "{again:?} vs {victim:?}");
    let status = launch.interrupt(20.0).expect("exits");
    assert!(status.success(), "{}", launch.log_text());
    assert!(pids_matching(&cfg).is_empty());
}

/// The launch file's network model, emulated at each follower's receive side
/// in a live run, against the same model in the offline simulator: 50 ms of
/// one-way latency and 10 % loss on Example 2's sinusoid, with prediction on
/// clocks that agree (`followers.clocks: synchronized`: one host, so the
/// whole delay is seen, DDS's own included, as the offline model sees all of
/// its own).
/// The convoy's spacing RMS (over every follower's samples) within 20 %, and
/// each follower's within 20 % or, where the error is at the level a perfect
/// network leaves on this path (0.04 mm for R1), within 0.04 mm.
#[test]
fn a_live_run_with_the_emulated_network_agrees_with_the_offline_model() {
    let _serial = serial();
    let ros = Ros::new(37);
    let text = std::fs::read_to_string(launch_config("example2-sinusoid-velocity-pursuit.yaml")).expect("cfg");
    let text = text.replace("followers:\n", "followers:\n  clocks: synchronized\n");
    assert!(text.contains("clocks: synchronized"));
    let cfg = ros.write("net.yaml", &format!("{text}network: {{latency_secs: 0.05, loss: 0.1}}\n"));
    let cfg = cfg.to_str().expect("utf8");
    let live = ros.path("live");
    let mut launch = ros.convoy("launch", &["launch", cfg, "--duration", "30", "--out", live.to_str().expect("utf8")]);
    let status = launch.wait_for(90.0).expect("the launcher ends after --duration");
    assert!(status.success(), "{}", launch.log_text());
    assert!(launch.log_text().contains("emulating the launch file's network"), "{}", launch.log_text());
    // One plant stamps every robot on one clock: grouping by stamp must hold for the whole run.
    assert!(!launch.log_text().contains("clocks disagree"), "{}", launch.log_text());
    let sim = ros.path("sim");
    let out =
        common::convoy(ros.dir.path(), &["sim", cfg, "--duration", "30", "-q", "--out", sim.to_str().expect("utf8")]);
    assert!(out.status.success(), "{}", common::stderr(&out));
    let (live, sim) = (metrics(&live), metrics(&sim));
    let (lf, sf) = (live["followers"].as_array().expect("followers"), sim["followers"].as_array().expect("followers"));
    assert_eq!(lf.len(), 5);
    let convoy_rms =
        |fs: &[Value]| (fs.iter().map(|m| f(m, "spacing_error_rms_m").powi(2)).sum::<f64>() / fs.len() as f64).sqrt();
    let (a, b) = (convoy_rms(lf), convoy_rms(sf));
    eprintln!("convoy: live {a:.6} m, offline {b:.6} m");
    common::figure("emulated network: convoy spacing RMS off the offline model's (m)", (a - b).abs(), 0.2 * b);
    assert!((a - b).abs() <= 0.2 * b, "convoy spacing RMS live {a} vs offline {b}");
    for (l, s) in lf.iter().zip(sf) {
        let (a, b) = (f(l, "spacing_error_rms_m"), f(s, "spacing_error_rms_m"));
        eprintln!("R{}: live {a:.6} m, offline {b:.6} m", l["robot"]);
        common::figure(
            &format!("emulated network: R{} spacing RMS off the offline model's (m)", l["robot"]),
            (a - b).abs(),
            (0.2 * b).max(4e-5),
        );
        assert!((a - b).abs() <= (0.2 * b).max(4e-5), "R{}: spacing RMS live {a} vs offline {b}", l["robot"]);
    }
}

/// On loopback, RustDDS announces a participant only to participant ids 0-11
/// (`lo` carries no multicast), so two processes find each other only if one
/// of them holds such an id. The nodes everyone talks to (plant, monitor,
/// leader) take the lowest free ids; followers take ids from 12 up.
/// A launch of 16 robots (18 participants with the launcher's monitor) has
/// every follower following and settled. Twelve followers started before
/// their plant leave the low ids free, and announce themselves again while
/// they know no plant: the plant finds them all within seconds. A
/// plant that finds ids 0-11 held (by twelve other plants) says that the
/// followers cannot reach it.
#[test]
fn a_convoy_of_more_processes_than_loopback_discovery_announces_to() {
    let _serial = serial();
    let ros = Ros::new(38);
    let cfg = ros.write(
        "sixteen.yaml",
        "name: sixteen\nduration_secs: 20\ntransient_secs: 10\nrate_hz: 50\nrobots: 16\nspacing_m: 0.5\n\
         initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}\nleader: {trajectory: circle, v_mps: 1.0, omega_radps: 0.1}\n\
         followers: {law: velocity_pursuit}\n",
    );
    let cfg = cfg.to_str().expect("utf8").to_string();
    let out = ros.path("out");
    let mut launch = ros.convoy("launch", &["launch", &cfg, "--out", out.to_str().expect("utf8")]);
    let status = launch.wait_for(90.0).expect("the launcher ends after duration_secs");
    let log = launch.log_text();
    assert!(status.success(), "{log}");
    assert!(!log.contains("on loopback, participants announce"), "a hub holds no announced id: {log}");
    for i in 1..16 {
        let tag = format!("[follower_{i}]");
        assert!(
            log.lines().any(|l| l.starts_with(&tag) && l.contains("leader odometry received")),
            "follower {i} never heard its leader: {log}"
        );
    }
    let m = metrics(&out);
    let followers = m["followers"].as_array().expect("followers");
    assert_eq!(followers.len(), 15, "{m}");
    for fm in followers {
        assert!(f(fm, "spacing_error_rms_m") < 0.01, "R{}: spacing {}", fm["robot"], fm["spacing_error_rms_m"]);
    }

    // The leader and twelve followers first: they take ids from 12 up, so the plant after
    // them still takes a low one, and every follower hears its leader soon.
    let ros = Ros::new(38);
    let cfg = ros.write(
        "thirteen.yaml",
        "name: thirteen\nduration_secs: 60\nrate_hz: 50\nrobots: 13\nspacing_m: 0.5\n\
         initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}\nleader: {trajectory: circle, v_mps: 1.0, omega_radps: 0.1}\n\
         followers: {law: velocity_pursuit}\n",
    );
    let cfg = cfg.to_str().expect("utf8").to_string();
    let participant_id = |p: &common::Proc| -> u16 {
        let log = p.log_text();
        let at = log.find("DDS participant id ").unwrap_or_else(|| panic!("no participant id logged: {log}"));
        let digits: String = log[at + 19..].chars().take_while(char::is_ascii_digit).collect();
        digits.parse().expect("an id")
    };
    // The leader talks only to the plant, so it takes such an id too.
    let leader = ros.convoy("leader", &["leader", "--config", &cfg]);
    assert!(log_contains(&leader, "on ROS_DOMAIN_ID", 20.0), "{}", leader.log_text());
    assert!(participant_id(&leader) >= 12, "the leader took an announced id: {}", leader.log_text());
    let followers: Vec<common::Proc> = (1..13)
        .map(|i| {
            let p = ros.convoy(&format!("follower_{i}"), &["follower", "--robot", &i.to_string(), "--config", &cfg]);
            assert!(log_contains(&p, "on ROS_DOMAIN_ID", 20.0), "follower {i}: {}", p.log_text());
            assert!(participant_id(&p) >= 12, "follower {i} took an announced id: {}", p.log_text());
            p
        })
        .collect();
    let plant = ros.convoy("plant", &["plant", "--config", &cfg]);
    assert!(log_contains(&plant, "on ROS_DOMAIN_ID", 20.0), "{}", plant.log_text());
    assert!(participant_id(&plant) < 12, "{}", plant.log_text());
    // The leader, up longest, announced itself again too, and drives once it hears the plant.
    assert!(log_contains(&leader, "plant is up; driving", 8.0), "{}", leader.log_text());
    assert!(
        leader.log_text().contains("no writer of /robot0/odom known: announcing its participant again"),
        "{}",
        leader.log_text()
    );
    // Those that knew no plant for a second announced themselves again, so
    // each finds it sooner than RustDDS's 10 s announcement period.
    for (i, p) in followers.iter().enumerate() {
        assert!(log_contains(p, "leader odometry received", 8.0), "follower {}: {}", i + 1, p.log_text());
    }
    let first = followers[0].log_text();
    assert!(first.contains("announcing its participant again"), "follower 1, first of all: {first}");
    // Its commands reach the plant: robot 0 moves.
    assert!(log_contains(&plant, "robot 0: cmd_vel received; moving", 8.0), "{}", plant.log_text());
    drop(plant);
    drop(leader);
    drop(followers);

    // Twelve plants of one robot each hold ids 0-11; a thirteenth holds 12 and says so.
    let plants: Vec<common::Proc> = (0..12)
        .map(|k| {
            let p = ros.convoy(&format!("plant_{k}"), &["plant", "--config", &cfg, "--robots", &k.to_string()]);
            assert!(log_contains(&p, "on ROS_DOMAIN_ID", 20.0), "plant {k}: {}", p.log_text());
            p
        })
        .collect();
    let plant = ros.convoy("plant_12", &["plant", "--config", &cfg, "--robots", "12"]);
    assert!(
        log_contains(
            &plant,
            "DDS participant id 12: on loopback, participants announce themselves only to ids 0-11",
            20.0
        ),
        "{}",
        plant.log_text()
    );
    drop(plants);
}

/// RustDDS numbers at most 120 participants of a domain on one host. A
/// launch that needs more is refused before anything starts, by `convoy
/// check` as by `convoy launch`, with the limit and the way out (a share per
/// host through `--nodes`, whose ranges `check` counts as `launch` would).
#[test]
fn a_convoy_past_the_hosts_participant_ids_is_refused_before_it_starts() {
    let ros = Ros::new(63);
    let cfg = ros.example_with_robots("example1-circle-velocity-pursuit.yaml", 130);
    let cfg = cfg.to_str().expect("utf8");
    let out = ros.run(&["check", cfg], &[]);
    assert!(!out.status.success(), "check of 130 robots on one host passed");
    let err = common::stderr(&out);
    for needle in [cfg, "robots: 130", "132 DDS participants", "at most 120", "robots up to 118", "--nodes"] {
        assert!(err.contains(needle), "no {needle:?} in: {err}");
    }
    // Its halves fit, as its message suggests them.
    for (nodes, participants) in [("plant,leader,follower_1-65", 68), ("follower_66-129", 65)] {
        let out = ros.run(&["check", cfg, "--nodes", nodes], &[]);
        assert!(out.status.success(), "--nodes {nodes}: {}", common::stderr(&out));
        let said = format!("{participants} DDS participants on this host");
        assert!(common::stdout(&out).contains(&said), "--nodes {nodes}: {}", common::stdout(&out));
    }
    // A plant per robot doubles the share: 118 robots no longer fit.
    let cfg_118 = ros.example_with_robots("example1-circle-velocity-pursuit.yaml", 118);
    let out = ros.run(&["check", cfg_118.to_str().expect("utf8"), "--plant-per-robot"], &[]);
    assert!(!out.status.success());
    assert!(common::stderr(&out).contains("robots up to 59"), "{}", common::stderr(&out));

    let mut launch = ros.convoy("launch", &["launch", cfg]);
    let status = launch.wait_for(30.0).expect("the launcher exits");
    assert!(!status.success());
    let log = launch.log_text();
    assert!(log.contains("at most 120") && log.contains("robots up to 118"), "{log}");
    assert!(!log.contains("[plant]") && !log.contains("[follower_"), "a node started: {log}");
}

/// A node started when every participant id of its domain is taken on this
/// host exits at once with an error that says so, names the limit and the
/// way out, never hanging and never running without DDS.
#[test]
fn a_node_that_rustdds_cannot_number_exits_with_a_clear_error() {
    let _serial = serial();
    let ros = Ros::new(62);
    let held: Vec<std::net::UdpSocket> = (0..120u16)
        .map(|id| std::net::UdpSocket::bind(("0.0.0.0", 7400 + 250 * 62 + 10 + 2 * id)).expect("a free port"))
        .collect();
    let cfg = launch_config("example1-circle-velocity-pursuit.yaml");
    let cfg = cfg.to_str().expect("utf8");
    for args in [&["follower", "--robot", "1", "--config", cfg][..], &["plant", "--config", cfg][..]] {
        let mut node = ros.convoy(args[0], args);
        let status = node.wait_for(30.0).unwrap_or_else(|| panic!("{} hung: {}", args[0], node.log_text()));
        assert!(!status.success(), "{} ran", args[0]);
        let log = node.log_text();
        for needle in ["ROS_DOMAIN_ID 62", "all 120 participant ids", "another ROS_DOMAIN_ID", "--nodes"] {
            assert!(log.contains(needle), "{}: no {needle:?} in: {log}", args[0]);
        }
    }
    drop(held);
}

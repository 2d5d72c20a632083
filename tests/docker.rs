//! The convoy across containers, through faults: docker/docker-compose.yml on
//! a real Docker engine (the plant and leader in one container, each of four
//! followers in its own), an rclpy observer in a network namespace on the
//! convoy's network, and the faults of tests/common/faults.rs: random UDP loss
//! on every follower (10 %, then 30 %), a follower's link cut for 2 s, the
//! plant's container killed and restarted, a follower that joins 10 s late.
//! The test prints what it measured and writes it, with the observer's
//! recording as a trajectory.csv, to $CONVOY_FAULT_REPORT if that is set.

mod common;

use common::faults::Deployment;
use common::{epoch_secs, serial};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::time::Duration;

const D: f64 = 0.5;
const C0: f64 = 1.0 / 0.518534;
const TOLERANCE_M: f64 = 0.05;

// The fault run's timeline, seconds from the first containers' start. Each
// phase is as long as what it measures needs, and no longer: the test is
// the suite's longest (165 s until 2026-12-21, then 125 s, now 94 s).
/// Follower 4 starts this late.
const LATE_JOINER_SECS: f64 = 10.0;
/// The settled circle: radii from here to the first loss (14 s, 1400
/// steps). Follower 4 has joined 7.5 s after its start, at 17.5 s.
const SETTLED_SECS: f64 = 24.0;
/// 10 % loss from here, 30 % from `LOSS_30_SECS`, none from `LOSS_END_SECS`;
/// each phase is judged from 3 s after its start (700 steps).
const LOSS_10_SECS: f64 = 38.0;
const LOSS_30_SECS: f64 = 48.0;
const LOSS_END_SECS: f64 = 58.0;
/// Follower 2's link is cut for 2 s from here.
const CUT_SECS: f64 = 62.0;
/// The core container is killed here, 12 s after the link returned (the
/// recovery from the cut is held to 10 s), and started again 2 s later.
const KILL_SECS: f64 = 76.0;
/// The observer's recording ends here, 16 s after the restart (the recovery
/// from it is held to 10 s, as the cut's; measured 0.6 s and 1.5 s).
const TOTAL_SECS: f64 = 94.0;
/// How long the convoy must be back after a fault, seconds.
const RECOVERY_SECS: f64 = 10.0;

/// One odometry sample the observer recorded.
#[derive(Debug, Clone, Copy)]
struct Row {
    stamp: f64,
    robot: usize,
    x: f64,
    y: f64,
    theta: f64,
    v: f64,
    omega: f64,
}

fn read_rows(path: &std::path::Path) -> Vec<Row> {
    let text = std::fs::read_to_string(path).expect("the observer's recording");
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().expect("number")).collect();
            Row { stamp: f[0], robot: f[1] as usize, x: f[2], y: f[3], theta: f[4], v: f[5], omega: f[6] }
        })
        .collect()
}

/// Every plant step the observer saw whole: stamp → the five robots.
fn steps(rows: &[Row]) -> BTreeMap<i64, Vec<Row>> {
    let mut by: BTreeMap<i64, Vec<Option<Row>>> = BTreeMap::new();
    for r in rows {
        by.entry((r.stamp * 1e6).round() as i64).or_insert_with(|| vec![None; 5])[r.robot] = Some(*r);
    }
    by.into_iter()
        .filter(|(_, v)| v.iter().all(Option::is_some))
        .map(|(k, v)| (k, v.into_iter().flatten().collect()))
        .collect()
}

fn window(steps: &BTreeMap<i64, Vec<Row>>, from: f64, to: f64) -> Vec<&Vec<Row>> {
    steps.range((from * 1e6) as i64..(to * 1e6) as i64).map(|(_, v)| v).collect()
}

/// RMS of r_i − d over a window, follower i.
fn spacing_rms(w: &[&Vec<Row>], i: usize) -> f64 {
    let e: Vec<f64> = w.iter().map(|s| (s[i].x - s[i - 1].x).hypot(s[i].y - s[i - 1].y) - D).collect();
    (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt()
}

/// Largest |r_i − d| over a window, all followers.
fn spacing_max(w: &[&Vec<Row>]) -> f64 {
    w.iter()
        .flat_map(|s| (1..5).map(move |i| ((s[i].x - s[i - 1].x).hypot(s[i].y - s[i - 1].y) - D).abs()))
        .fold(0.0, f64::max)
}

/// Radius of the least-squares circle through robot i's positions (Kåsa's fit).
fn circle_radius(w: &[&Vec<Row>], i: usize) -> f64 {
    let pts: Vec<(f64, f64)> = w.iter().map(|s| (s[i].x, s[i].y)).collect();
    let n = pts.len() as f64;
    let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
    let (mut suu, mut svv, mut suv, mut suuu, mut svvv, mut suvv, mut svuu) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (x, y) in &pts {
        let (u, v) = (x - mx, y - my);
        suu += u * u;
        svv += v * v;
        suv += u * v;
        suuu += u * u * u;
        svvv += v * v * v;
        suvv += u * v * v;
        svuu += v * u * u;
    }
    let (b1, b2) = (0.5 * (suuu + suvv), 0.5 * (svvv + svuu));
    let det = suu * svv - suv * suv;
    let (uc, vc) = ((b1 * svv - b2 * suv) / det, (suu * b2 - suv * b1) / det);
    (uc * uc + vc * vc + (suu + svv) / n).sqrt()
}

/// First time after `from` from which every |r − d| of the listed followers stays under the tolerance.
fn recovered_at(steps: &BTreeMap<i64, Vec<Row>>, from: f64, to: f64, followers: &[usize]) -> Option<f64> {
    let w: Vec<(&i64, &Vec<Row>)> = steps.range((from * 1e6) as i64..(to * 1e6) as i64).collect();
    let bad = |s: &Vec<Row>| {
        followers.iter().any(|&i| ((s[i].x - s[i - 1].x).hypot(s[i].y - s[i - 1].y) - D).abs() > TOLERANCE_M)
    };
    let last_bad = w.iter().rposition(|(_, s)| bad(s));
    match last_bad {
        None => w.first().map(|(k, _)| **k as f64 * 1e-6),
        Some(j) if j + 1 < w.len() => Some(*w[j + 1].0 as f64 * 1e-6),
        Some(_) => None,
    }
}

fn sleep_until(t: f64) {
    let now = epoch_secs();
    if t > now {
        std::thread::sleep(Duration::from_secs_f64(t - now));
    }
}

#[test]
fn a_convoy_across_containers_settles_and_survives_loss_a_cut_link_a_plant_restart_and_a_late_joiner() {
    let _serial = serial();
    let mut dep = Deployment::new("faults", 51, 51);
    let work = common::workdir();
    let followers = ["follower1", "follower2", "follower3", "follower4"];
    dep.create();
    dep.observer_namespace();

    // The observer records every robot's odometry from before the convoy starts.
    let recording = work.path().join("observed.csv");
    let recorder = dep.peer_start(
        "kilted",
        &["record", "--robots", "5", "--secs", &TOTAL_SECS.to_string(), "--out", recording.to_str().expect("utf8")],
        work.path(),
    );
    let t0 = epoch_secs();
    dep.up(&["core", "follower1", "follower2", "follower3"]);
    sleep_until(t0 + LATE_JOINER_SECS);
    // The late joiner, 10 s after the others.
    let late_at = epoch_secs();
    dep.up(&["follower4"]);

    // An rclpy observer outside the followers' containers sees every node and topic.
    sleep_until(t0 + 14.0);
    let observe = dep.peer_start(
        "jazzy",
        &[
            "observe",
            "--robots",
            "5",
            "--secs",
            "3",
            "--min-messages",
            "150",
            "--nodes",
            "plant,leader,convoy_launch,follower_1,follower_2,follower_3,follower_4",
        ],
        work.path(),
    );
    let graph = common::Ros::new(51).peer_finish(observe, 60.0);
    assert!(graph["ok"].as_bool() == Some(true), "{graph}");

    // Packet loss on every follower: 10 %, then 30 %.
    sleep_until(t0 + LOSS_10_SECS);
    for f in followers {
        dep.loss(f, 10);
    }
    sleep_until(t0 + LOSS_30_SECS);
    let dropped_10: u64 = followers.iter().map(|f| dep.dropped(f)).sum();
    for f in followers {
        dep.loss(f, 30);
    }
    sleep_until(t0 + LOSS_END_SECS);
    let dropped_30: u64 = followers.iter().map(|f| dep.dropped(f)).sum();
    for f in followers {
        dep.clear_loss(f);
    }

    // A link cut: follower 2's network for 2 s.
    sleep_until(t0 + CUT_SECS);
    let cut_at = epoch_secs();
    dep.cut("follower2");
    // `docker exec` takes a moment: the link went down between these two instants.
    let cut_done = epoch_secs();
    sleep_until(cut_at + 2.0);
    let restore_from = epoch_secs();
    dep.restore("follower2");
    let restored_at = epoch_secs();

    // A plant restart: the core container killed and started again.
    let started: Vec<String> = followers.iter().map(|f| dep.started_at(f)).collect();
    sleep_until(t0 + KILL_SECS);
    let killed_at = epoch_secs();
    dep.kill("core");
    std::thread::sleep(Duration::from_secs(2));
    dep.start("core");
    let restarted_at = epoch_secs();

    let _ = common::Ros::new(51).peer_finish(recorder, TOTAL_SECS + 60.0);
    let restarted: Vec<String> = followers.iter().map(|f| dep.started_at(f)).collect();
    dep.teardown();
    // core's launcher wrote its metrics when compose stopped it (SIGINT).
    let metrics_written = dep.out.path().join("metrics.json").exists();
    let leftovers = dep.leftovers();

    // What the observer saw (kept for docs/across-machines.md's figures when asked, before any check).
    let rows = read_rows(&recording);
    let steps = steps(&rows);
    if let Ok(dir) = std::env::var("CONVOY_FAULT_REPORT") {
        let dir = std::path::Path::new(&dir);
        std::fs::create_dir_all(dir).expect("report dir");
        let t_first = steps.keys().next().copied().unwrap_or(0) as f64 * 1e-6;
        let mut csv = String::from("t,robot,x,y,theta,v,omega\n");
        for set in steps.values() {
            for r in set {
                let _ = writeln!(
                    csv,
                    "{:.6},{},{},{},{},{},{}",
                    r.stamp - t_first,
                    r.robot,
                    r.x,
                    r.y,
                    r.theta,
                    r.v,
                    r.omega
                );
            }
        }
        std::fs::write(dir.join("trajectory.csv"), csv).expect("write");
        let rel = |t: f64| t - t_first;
        let events = format!(
            "{{\"loss_10\": [{:.2}, {:.2}], \"loss_30\": [{:.2}, {:.2}], \"cut\": [{:.2}, {:.2}], \"plant_killed\": {:.2}, \"plant_restarted\": {:.2}, \"late_joiner\": {:.2}}}\n",
            rel(t0 + LOSS_10_SECS), rel(t0 + LOSS_30_SECS), rel(t0 + LOSS_30_SECS), rel(t0 + LOSS_END_SECS), rel(cut_at), rel(restored_at), rel(killed_at), rel(restarted_at), rel(late_at)
        );
        std::fs::write(dir.join("events.json"), events).expect("write");
    }

    let mut report = String::new();
    let closed = |i: usize| (C0 * C0 - i as f64 * D * D).sqrt();
    let settled = window(&steps, t0 + SETTLED_SECS, t0 + LOSS_10_SECS);
    assert!(settled.len() > 1000, "only {} whole steps observed while settled", settled.len());
    let _ = writeln!(report, "| follower | radius (m) | closed form (m) |\n| --- | --- | --- |");
    for i in 1..5 {
        let r = circle_radius(&settled, i);
        let _ = writeln!(report, "| R{i} | {r:.4} | {:.4} |", closed(i));
        common::figure(&format!("R{i}: radius off the closed form (m)"), (r - closed(i)).abs(), 0.02 * closed(i));
        assert!((r - closed(i)).abs() < 0.02 * closed(i), "R{i}: radius {r} vs closed form {}", closed(i));
    }
    let _ = writeln!(report);
    let phase = |from: f64, to: f64| window(&steps, t0 + from, t0 + to);
    let (clean, l10, l30) = (
        phase(SETTLED_SECS + 5.0, LOSS_10_SECS),
        phase(LOSS_10_SECS + 3.0, LOSS_30_SECS),
        phase(LOSS_30_SECS + 3.0, LOSS_END_SECS),
    );
    let _ = writeln!(report, "| UDP loss on every follower | spacing error RMS R1 / R2 / R3 / R4 (µm) | max (µm) | packets the followers dropped |\n| --- | --- | --- | --- |");
    // (Each loss rule is made anew, so its counter counts that phase alone.)
    for (name, w, dropped) in [("none", &clean, 0), ("10 %", &l10, dropped_10), ("30 %", &l30, dropped_30)] {
        let rms: Vec<String> = (1..5).map(|i| format!("{:.2}", spacing_rms(w, i) * 1e6)).collect();
        let _ = writeln!(report, "| {name} | {} | {:.2} | {dropped} |", rms.join(" / "), spacing_max(w) * 1e6);
        assert!(w.len() > 500, "{name}: {} steps observed", w.len());
        common::figure(&format!("UDP loss {name}: largest spacing error (m)"), spacing_max(w), TOLERANCE_M);
        assert!(spacing_max(w) < TOLERANCE_M, "{name}: spacing error reached {} m", spacing_max(w));
    }
    assert!(dropped_10 > 1000 && dropped_30 > dropped_10, "the loss rules dropped {dropped_10} / {dropped_30} packets");
    let _ = writeln!(report);

    // The cut: robots 2, 3 and 4 stop within the staleness timeout (0.3 s, plus a step
    // and the observer's delivery), then stay put until the link returns.
    let stop_by = cut_done + 0.3 + 0.15;
    for i in 2..5 {
        let during: Vec<&Row> =
            rows.iter().filter(|r| r.robot == i && r.stamp >= stop_by && r.stamp < restore_from).collect();
        // What shows a robot at rest through the cut is its samples from the
        // window's start to its end: none faster than 5 cm/s, and the first
        // and last less than 2 cm apart. The observer's view of them may have
        // a hole: once (1 soak run in 5) every robot's odometry, robot 0's
        // too, was missing at the observer for 0.67 s from the instant the
        // link went down, while the plant publishes every step (its ticker
        // catches up, and stamps lie on the grid); the convoy is not what
        // such a hole measures. So the samples must span the window, each end
        // within 0.25 s, and number at least a third of its steps.
        let window_secs = restore_from - stop_by;
        let (first_at, last_at) =
            during.first().zip(during.last()).map_or((f64::NAN, f64::NAN), |(f, l)| (f.stamp, l.stamp));
        assert!(
            during.len() as f64 >= window_secs * 100.0 / 3.0
                && first_at - stop_by < 0.25
                && restore_from - last_at < 0.25,
            "R{i}: {} samples during the cut's {window_secs:.2} s, from {:+.3} s to {:+.3} s of it",
            during.len(),
            first_at - stop_by,
            last_at - stop_by
        );
        let moving: Vec<String> = during
            .iter()
            .filter(|r| r.v.abs() > 0.05)
            .map(|r| format!("{:+.3} s: {:.3} m/s", r.stamp - cut_done, r.v))
            .collect();
        assert!(
            moving.is_empty(),
            "R{i}: samples faster than 5 cm/s more than 0.45 s after the cut: {moving:?} (exec took {:.3} s)",
            cut_done - cut_at
        );
        let (first, last) = (during[0], during[during.len() - 1]);
        let drift = (last.x - first.x).hypot(last.y - first.y);
        common::figure(&format!("cut: R{i} drift while stopped (m)"), drift, 0.02);
        assert!(drift < 0.02, "R{i} drifted {drift} m while its follower (or its leader's) was cut off");
    }
    let cut_rec = recovered_at(&steps, restored_at, killed_at, &[2, 3, 4])
        .expect("the spacing error returns under 5 cm after the cut");
    let _ = writeln!(
        report,
        "| fault | stop | back under {} cm after |\n| --- | --- | --- |\n| follower 2's link cut for 2 s | R2-R4 at rest within 0.45 s, drift < 2 cm | {:.1} s |",
        TOLERANCE_M * 100.0,
        cut_rec - restored_at
    );
    common::figure("cut: recovery after the link's return (s)", cut_rec - restored_at, RECOVERY_SECS);
    assert!(cut_rec - restored_at < RECOVERY_SECS, "recovery after the cut took {} s", cut_rec - restored_at);

    // The plant restart: the convoy starts again from its initial line (as /reset does),
    // and no follower was restarted.
    assert_eq!(started, restarted, "a follower container was restarted");
    let after = window(&steps, restarted_at, t0 + TOTAL_SECS);
    // At least two thirds of the steps from the restart to the end.
    let expected_steps = (t0 + TOTAL_SECS - restarted_at) * 100.0;
    assert!(
        after.len() as f64 > expected_steps * 2.0 / 3.0,
        "only {} steps after the plant restart, of {expected_steps:.0}",
        after.len()
    );
    // The leader starts again from the origin at 1 m/s: wherever the observer first sees
    // it, it is no farther from the origin than it can have driven since the kill.
    let first = after[0];
    let since_kill = first[0].stamp - killed_at;
    let from_origin = first[0].x.hypot(first[0].y);
    assert!(
        from_origin <= since_kill * 1.0 + 0.1,
        "R0 {from_origin} m from the origin {since_kill} s after the kill: not reset"
    );
    let plant_rec = recovered_at(&steps, restarted_at, t0 + TOTAL_SECS, &[1, 2, 3, 4])
        .expect("the convoy comes back after the plant restart");
    let _ = writeln!(report, "| core (plant, leader) killed, restarted 2 s later | robots reset to the initial line | {:.1} s after the restart |", plant_rec - restarted_at);
    common::figure("plant restart: recovery (s)", plant_rec - restarted_at, RECOVERY_SECS);
    assert!(
        plant_rec - restarted_at < RECOVERY_SECS,
        "recovery after the plant restart took {} s",
        plant_rec - restarted_at
    );

    // The late joiner found its leader and joined.
    let joined = recovered_at(&steps, late_at, t0 + LOSS_10_SECS, &[4]).expect("the late follower joins");
    let _ = writeln!(
        report,
        "| follower 4 started 10 s late | - | joined (spacing error under 5 cm) {:.1} s after its start |",
        joined - late_at
    );
    common::figure("late joiner: joined after (s)", joined - late_at, 30.0);
    assert!(joined - late_at < 30.0);

    assert!(metrics_written, "core wrote no metrics.json on its way down");
    assert!(leftovers.is_empty(), "left behind: {leftovers:?}");
    println!("{report}");
    if let Ok(dir) = std::env::var("CONVOY_FAULT_REPORT") {
        std::fs::write(std::path::Path::new(&dir).join("faults.md"), &report).expect("write");
    }
}

/// The measurement behind the choice of control QoS (docs/across-machines.md) (run by hand:
/// `cargo test --test docker -- --ignored --nocapture`): Example 2's sinusoid
/// (the spacing error never settles to zero there) with 30 % UDP loss on every
/// follower, once per subscription QoS. It checks that every choice keeps the
/// convoy stable and prints the spacing error each reached.
#[test]
#[ignore = "a measurement of several minutes; docs/across-machines.md quotes its table"]
fn control_qos_under_loss() {
    let _serial = serial();
    let mut table = String::from("| control subscription | spacing RMS, no loss (mm) | spacing RMS, 30 % loss (mm) | max, 30 % loss (mm) |\n| --- | --- | --- | --- |\n");
    let mut lossy_rms = std::collections::BTreeMap::new();
    for qos in ["best_effort:10", "best_effort:1", "reliable:10", "reliable:100"] {
        let mut dep = Deployment::new("qos", 52, 52);
        dep.vars.push(("CONVOY_CONFIG".into(), "example2-sinusoid-velocity-pursuit.yaml".into()));
        dep.vars.push(("CONVOY_CONTROL_QOS".into(), qos.into()));
        dep.create();
        dep.observer_namespace();
        let work = common::workdir();
        let recording = work.path().join("observed.csv");
        let recorder = dep.peer_start(
            "kilted",
            &["record", "--robots", "5", "--secs", "50", "--out", recording.to_str().expect("utf8")],
            work.path(),
        );
        let t0 = epoch_secs();
        dep.up(&["core", "follower1", "follower2", "follower3", "follower4"]);
        sleep_until(t0 + 22.0);
        for f in ["follower1", "follower2", "follower3", "follower4"] {
            dep.loss(f, 30);
        }
        let _ = common::Ros::new(52).peer_finish(recorder, 120.0);
        dep.teardown();
        let steps = steps(&read_rows(&recording));
        let rms = |w: &[&Vec<Row>]| ((1..5).map(|i| spacing_rms(w, i).powi(2)).sum::<f64>() / 4.0).sqrt();
        let (clean, lossy) = (window(&steps, t0 + 12.0, t0 + 22.0), window(&steps, t0 + 25.0, t0 + 45.0));
        assert!(clean.len() > 500 && lossy.len() > 1000, "{qos}: {} / {} steps observed", clean.len(), lossy.len());
        assert!(
            spacing_max(&lossy) < TOLERANCE_M,
            "{qos}: the spacing error reached {} m under loss",
            spacing_max(&lossy)
        );
        lossy_rms.insert(qos, rms(&lossy));
        let _ = writeln!(
            table,
            "| `{qos}` | {:.3} | {:.3} | {:.3} |",
            rms(&clean) * 1e3,
            rms(&lossy) * 1e3,
            spacing_max(&lossy) * 1e3
        );
    }
    println!("{table}");
    // What docs/across-machines.md concludes from it: reliable costs more under loss, at either depth.
    let ratio = lossy_rms["reliable:10"] / lossy_rms["best_effort:10"];
    println!("reliable:10 / best_effort:10 under 30 % loss: {ratio:.2}×");
    assert!(
        lossy_rms["reliable:10"] > lossy_rms["best_effort:10"]
            && lossy_rms["reliable:100"] > lossy_rms["best_effort:10"],
        "{table}"
    );
}

/// The compose files stay valid for Debian's docker-compose 1.29, alone and
/// with the plant-per-robot override, whose robots each run their plant and
/// follower; followers.sh writes further robots either way.
#[test]
fn the_compose_files_deploy_one_plant_or_one_plant_per_robot() {
    let dir = common::root().join("docker");
    let config = |files: &[&str]| {
        let mut cmd = std::process::Command::new("docker-compose");
        for f in files {
            cmd.args(["-f", f]);
        }
        let out = cmd.arg("config").current_dir(&dir).output().expect("docker-compose runs");
        assert!(out.status.success(), "{files:?}: {}", common::stderr(&out));
        common::stdout(&out)
    };
    let one = config(&["docker-compose.yml"]);
    assert!(one.contains("- plant,leader") && !one.contains("--plant-per-robot"), "{one}");
    let per_robot = config(&["docker-compose.yml", "plant-per-robot.yml"]);
    assert!(per_robot.contains("- plant_0,leader"), "{per_robot}");
    for i in 1..=4 {
        assert!(per_robot.contains(&format!("- plant_{i},follower_{i}")), "robot {i}: {per_robot}");
    }
    let tmp = common::workdir();
    for f in ["docker-compose.yml", "plant-per-robot.yml", "followers.sh"] {
        std::fs::copy(dir.join(f), tmp.path().join(f)).expect("copy");
    }
    let written = std::process::Command::new(tmp.path().join("followers.sh"))
        .args(["6", "--plant-per-robot"])
        .output()
        .expect("followers.sh runs");
    assert!(written.status.success(), "{}", common::stderr(&written));
    let mut cmd = std::process::Command::new("docker-compose");
    cmd.args(["-f", "docker-compose.yml", "-f", "plant-per-robot.yml", "-f", "followers.yml", "config"]);
    let out = cmd.current_dir(tmp.path()).output().expect("docker-compose runs");
    assert!(out.status.success(), "{}", common::stderr(&out));
    assert!(common::stdout(&out).contains("- plant_6,follower_6"), "{}", common::stdout(&out));
    let bad =
        std::process::Command::new(tmp.path().join("followers.sh")).args(["6", "--plants"]).output().expect("runs");
    assert!(!bad.status.success() && common::stderr(&bad).contains("allowed --plant-per-robot"));
}

/// A robot's network that comes back changed: follower 2's container is taken
/// off the convoy network and put back (its interface returns, here under
/// another name). Its nodes notice that their interfaces changed while they
/// hear nothing, rebuild their DDS participants with their state kept, and
/// robot 2 is driven again within 10 s of the link's return, without a
/// restart: with the plant in core, and with robot 2's own plant in its
/// container beside its follower (docker/plant-per-robot.yml).
fn network_comes_back_changed(per_robot: bool) {
    let _serial = serial();
    let mut dep = Deployment::new(if per_robot { "rejoinpr" } else { "rejoin" }, 53, if per_robot { 54 } else { 53 });
    if per_robot {
        dep.overrides.push("plant-per-robot.yml".into());
    }
    // Where robot 2's plant runs, and so where its commands are seen.
    let plant_of_2 = if per_robot { "follower2" } else { "core" };
    dep.create();
    dep.up(&["core", "follower1", "follower2"]);
    let following = |log: &str| log.matches("following").count();
    let t0 = epoch_secs();
    while following(&dep.logs("follower2")) == 0 {
        assert!(epoch_secs() - t0 < 60.0, "follower 2 never followed:\n{}", dep.logs("follower2"));
        std::thread::sleep(Duration::from_millis(200));
    }
    std::thread::sleep(Duration::from_secs(3));
    let before = dep.interfaces("follower2");
    dep.disconnect("follower2");
    std::thread::sleep(Duration::from_secs(4));
    let ip = format!("{}.12", dep.prefix);
    dep.connect("follower2", &ip);
    let back_at = epoch_secs();
    let after = dep.interfaces("follower2");
    // The plant (in core) says when robot 2's commands stopped and when they come again.
    let moving = |log: &str| log.matches("robot 2: cmd_vel received; moving").count();
    let resumed = moving(&dep.logs(plant_of_2)) + 1;
    let mut rejoined_after = None;
    while epoch_secs() - back_at < 20.0 {
        if moving(&dep.logs(plant_of_2)) >= resumed {
            rejoined_after = Some(epoch_secs() - back_at);
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let log = dep.logs("follower2");
    dep.teardown();
    eprintln!("interfaces {before:?} then {after:?}; rejoined after {rejoined_after:?} s");
    let after_secs = rejoined_after.unwrap_or_else(|| panic!("follower 2 did not rejoin within 20 s:\n{log}"));
    common::figure("network back changed: driven again after (s)", after_secs, 10.0);
    assert!(after_secs <= 10.0, "rejoined {after_secs} s after the link's return\n{log}");
    assert!(log.contains("network changed"), "the follower says what it did:\n{log}");
    assert!(log.contains("rebuilt its DDS participant"), "{log}");
    assert_eq!(log.matches("robot 2 follows robot 1").count(), 1, "restarted instead of rebuilt:\n{log}");
    if per_robot {
        assert_eq!(
            log.matches("rebuilt its DDS participant (1 so far); its robots kept").count(),
            1,
            "plant_2:\n{log}"
        );
    }
}

#[test]
fn a_follower_whose_network_comes_back_changed_rebuilds_its_participant_and_follows_again() {
    network_comes_back_changed(false);
}

#[test]
fn a_robot_with_its_own_plant_whose_network_comes_back_changed_rebuilds_both_and_drives_again() {
    network_comes_back_changed(true);
}

//! SROS2 security end to end: a keystore made by `convoy keystore create`,
//! a convoy launched, recorded and played under `ROS_SECURITY_STRATEGY=
//! Enforce`, intruders that hold no credentials (an rclpy Kilted node and a
//! convoy node) or the wrong ones (follower 3's enclave commanding robot 2),
//! and credentials that must be refused. Each test has its own
//! ROS_DOMAIN_ID, confined to loopback.

mod common;

use common::{launch_config, metrics, serial, Ros};
use serde_json::Value;
use std::path::Path;

/// The secured convoy's robots: the leader and 3 followers.
const ROBOTS: usize = 4;

fn f(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} in {v}"))
}

/// The variables of a secured process using `keystore`.
/// The nodes' default log filter with RustDDS's authentication steps.
fn handshake_log_filter() -> String {
    format!("{},rustdds::discovery::secure_discovery=info,rustdds::security=info", convoy::nodes::DEFAULT_LOG_FILTER)
}

fn secured(keystore: &Path, strategy: &str) -> Vec<(String, String)> {
    vec![
        ("ROS_SECURITY_ENABLE".into(), "true".into()),
        ("ROS_SECURITY_STRATEGY".into(), strategy.into()),
        ("ROS_SECURITY_KEYSTORE".into(), keystore.to_str().expect("utf8").into()),
    ]
}

fn keystore(ros: &Ros, cfg: &str, more: &[&str]) -> std::path::PathBuf {
    let ks = ros.path("keystore");
    let domain = ros.domain.to_string();
    let mut args = vec!["keystore", "create", ks.to_str().expect("utf8"), "--config", cfg, "--domain", &domain];
    args.extend(more);
    let out = common::convoy(ros.dir.path(), &args);
    assert!(out.status.success(), "{}", common::stderr(&out));
    let out = common::convoy(ros.dir.path(), &["keystore", "check", ks.to_str().expect("utf8")]);
    assert!(out.status.success(), "{}", common::stderr(&out));
    // An enclave for every follower of the file, the last one included.
    let followers = convoy_config::LaunchConfig::load(Path::new(cfg)).expect("the launch file").followers.len();
    let last = format!("/convoy/follower_{followers}");
    assert!(common::stdout(&out).contains(&last), "{last}: {}", common::stdout(&out));
    ks
}

/// Each follower's settled radius within 2 % of sqrt(c0² − i d²) and spacing
/// RMS under 5 mm: Example 1 as an unsecured launch gives it (tests/ros_nodes.rs).
fn settles_on_the_closed_form(what: &str, m: &Value) {
    let fs = m["followers"].as_array().expect("followers");
    assert_eq!(fs.len(), ROBOTS - 1, "{m}");
    for l in fs {
        let robot = l["robot"].as_u64().expect("robot");
        let closed = f(l, "closed_form_radius_m");
        let radius = f(l, "steady_state_radius_m");
        common::figure(
            &format!("R{robot} {what}: radius off the closed form (m)"),
            (radius - closed).abs(),
            0.02 * closed,
        );
        common::figure(&format!("R{robot} {what}: spacing RMS (m)"), f(l, "spacing_error_rms_m"), 5e-3);
        assert!((radius - closed).abs() < 0.02 * closed, "R{robot}: {what} radius {radius} vs closed form {closed}");
        assert!(f(l, "spacing_error_rms_m") < 5e-3, "R{robot}: {what} spacing {}", l["spacing_error_rms_m"]);
    }
}

/// One secured run of Example 1, with 4 robots (45 s), holds (a), (b) and (c):
/// - (a) it settles on the closed-form radii, live and from its secured recording;
/// - (b) an unsecured rclpy node and an unsecured `convoy play` publish
///   /robot2/cmd_vel from 8 s to about 40 s, so through most of the 30-45 s
///   the metrics cover (ω = 2 rad/s; a counter-clockwise convoy's commands),
///   and robot 2 does not move off its circle,
///   while neither of them, nor an unsecured `convoy record`, reads any odometry;
/// - (c) `convoy play` holding follower 3's enclave is refused a writer on
///   /robot2/cmd_vel, and says so.
///
/// Then the secured recording, played back secured at 3× into a secured
/// recorder, arrives whole (99 % of every robot topic's messages or more).
#[test]
fn a_secured_convoy_settles_and_neither_strangers_nor_the_wrong_enclave_can_drive_a_robot() {
    let _serial = serial();
    let ros = Ros::new(45);
    // Example 1 with 4 robots, not 6. Secured, each node costs about twice
    // its unsecured CPU (every sample encrypted once and decrypted by each
    // reader): with 6 robots, the launcher's monitor, the recorder and the
    // intruders below kept both cores 99.8 % busy (`top`, 2026-12-21); then
    // a follower's commands stalled 0.3 s at random, the plant stopped its
    // robot, and that spacing transient failed the bound (7.6 mm in CI on
    // 2026-12-18; 7.3 and 8.3 mm in a whole run and a soak run on
    // 2026-12-21). With 4 robots and the intruder at 100 Hz (below) the
    // machine is about 90 % busy while the intruders run and 65 % after.
    let cfg = ros.example_with_robots("example1-circle-velocity-pursuit.yaml", ROBOTS);
    let cfg = cfg.to_str().expect("utf8");
    // The secured replay below sends the robots' commands: the player's
    // enclave is made for them (by default it may send none).
    let ks = keystore(&ros, cfg, &["--play-topics", "odom,cmd_vel"]);
    let enforce = secured(&ks, "Enforce");

    // The intruding convoy node's bag: the same convoy circling the other way.
    let ccw = std::fs::read_to_string(cfg).expect("cfg").replace("omega_radps: -0.518534", "omega_radps: 0.518534");
    assert!(ccw.contains("omega_radps: 0.518534"));
    let ccw = ros.write("ccw.yaml", &ccw);
    let ccw_bag = ros.path("ccw-bag");
    let out = common::convoy(
        ros.dir.path(),
        &["sim", ccw.to_str().expect("utf8"), "--duration", "40", "-q", "--bag", ccw_bag.to_str().expect("utf8")],
    );
    assert!(out.status.success(), "{}", common::stderr(&out));
    let ccw_bag = ccw_bag.to_str().expect("utf8");

    let live = ros.path("live");
    let bag = ros.path("secured-bag");
    // Once in a whole run (2026-12-24) the plant authenticated with no one
    // (the monitor never discovered it; no follower followed), cause not
    // found: the convoy's nodes log RustDDS's handshakes, so that the next
    // failure says where they stopped.
    let mut launch_env = enforce.clone();
    launch_env.push(("RUST_LOG".into(), handshake_log_filter()));
    let mut launch = ros.convoy_with_env(
        "launch",
        &[
            "launch",
            cfg,
            "--duration",
            "45",
            "--out",
            live.to_str().expect("utf8"),
            "--record",
            bag.to_str().expect("utf8"),
        ],
        &launch_env,
    );
    // The secured convoy takes its participant ids first. On loopback a
    // secured participant authenticates only at ids 0-11 (docs/security.md),
    // and the unsecured intruders below take ids too: started before the
    // leader on a busy machine, they pushed it to id 12, where it never
    // authenticated with the plant (no robot moved) or the recorder (no
    // /robot0/cmd_vel in the bag). So they start once the leader is up, and
    // the node holding the wrong enclave first, while an id is free for it.
    assert!(
        common::log_contains(&launch, "node leader on ROS_DOMAIN_ID", 60.0),
        "the secured leader did not start:\n{}",
        launch.log_text()
    );
    let mut wrong = vec![("ROS_SECURITY_ENCLAVE_OVERRIDE".to_string(), "/convoy/follower_3".to_string())];
    wrong.extend(enforce.iter().cloned());
    let mut refused =
        ros.convoy_with_env("wrong-enclave-play", &["play", ccw_bag, "--topics", "/robot2/cmd_vel"], &wrong);
    let status = refused.wait_for(30.0).expect("the refused node ends");
    assert!(!status.success(), "{}", refused.log_text());
    let said = refused.log_text();
    assert!(said.contains("rt/robot2/cmd_vel") && said.contains("not allowed by security"), "{said}");

    // At the control rate, 100 Hz, as a follower would command: at the
    // peer's default 300 Hz the intruder alone took a quarter of the
    // machine (rclpy, `top`), and the secured convoy then ran on a full one.
    let rclpy = ros.peer_start("kilted", &["intrude", "--robot", "2", "--secs", "30", "--rate", "100"]);
    let player = ros.convoy("intruder-play", &["play", ccw_bag, "--topics", "/robot2/cmd_vel", "--loop"]);
    let recorder_bag = ros.path("stranger-bag");
    let recorder = ros.convoy(
        "stranger-record",
        &["record", "/robot1/odom", "/robot2/odom", "-o", recorder_bag.to_str().expect("utf8")],
    );
    let intruded = ros.peer_finish(rclpy, 60.0);
    assert!(intruded["published"].as_u64().expect("published") > 2500, "{intruded}");
    assert_eq!(intruded["odom_received"], 0, "{intruded}");
    assert_eq!(intruded["cmd_vel_subscribers"], 0, "{intruded}");
    let mut recorder = recorder;
    let mut player = player;
    assert!(recorder.interrupt(20.0).expect("the recorder stops").success(), "{}", recorder.log_text());
    assert!(player.interrupt(20.0).is_some(), "{}", player.log_text());
    let info = common::convoy(ros.dir.path(), &["bag", "info", recorder_bag.to_str().expect("utf8")]);
    assert!(info.status.success(), "{}", common::stderr(&info));
    let info = common::stdout(&info);
    let count = info.lines().find_map(|l| l.strip_prefix("Messages:")).map(|n| n.trim().to_string());
    assert_eq!(count.as_deref(), Some("0"), "the stranger recorded odometry: {info}");

    let status = launch.wait_for(90.0).expect("the launcher ends after --duration");
    assert!(status.success(), "{}", launch.log_text());
    assert!(launch.log_text().contains("DDS Security on: enclave /convoy/plant"), "{}", launch.log_text());
    let live_metrics = metrics(&live);
    // Once, in a whole tests/run.sh on 2026-12-17 (not in the 4 soak runs
    // after it), no robot moved at all (R1's peak speed 0 over 1500 sets): the
    // cause is open. Say so with the launcher's log, which shows which node
    // did not start, before the figures fail on it.
    let moved = live_metrics["followers"].as_array().is_some_and(|fs| fs.iter().all(|l| f(l, "peak_speed_mps") > 0.0));
    assert!(
        moved,
        "a robot never moved in the secured launch: {live_metrics}\nthe launcher's log:\n{}",
        launch.log_text()
    );
    settles_on_the_closed_form("secured launch", &live_metrics);
    let report = ros.path("report");
    let out = common::convoy(
        ros.dir.path(),
        &["analyze", bag.to_str().expect("utf8"), "--out", report.to_str().expect("utf8"), "-q"],
    );
    assert!(out.status.success(), "{}", common::stderr(&out));
    settles_on_the_closed_form("secured recording", &metrics(&report));
    // One plant wrote every robot's odometry, and the bag says so (what the analysis groups by).
    let writers = common::odom_writers(&bag, ROBOTS);
    assert!(writers.iter().all(|w| w == &writers[0] && !w.contains(',')), "{writers:?}");

    // The secured recording, played back secured at 3× into a secured recorder.
    let replayed = ros.path("replayed-bag");
    let topics: Vec<String> =
        (0..ROBOTS).flat_map(|i| [format!("/robot{i}/odom"), format!("/robot{i}/cmd_vel")]).collect();
    let mut args = vec!["record", "-o", replayed.to_str().expect("utf8"), "--config", cfg];
    args.extend(topics.iter().map(String::as_str));
    // Recorder and player measure each other here: both at the nodes' priority (common::instrument).
    let mut rec = ros.convoy_instrument("record", &args, &enforce);
    std::thread::sleep(std::time::Duration::from_secs(3));
    // Its services, secured: the bag-control enclave may call them; the
    // operator's, which may reset and tune the convoy, may not.
    let asked = ros.run(&["bag", "is-paused"], &enforce);
    assert!(common::stdout(&asked).contains("paused = false"), "{}", common::stderr(&asked));
    let mut as_operator = vec![("ROS_SECURITY_ENCLAVE_OVERRIDE".to_string(), "/convoy/convoy_operator".to_string())];
    as_operator.extend(enforce.iter().cloned());
    let refused = ros.run(&["bag", "is-paused", "--timeout", "5"], &as_operator);
    let said = common::stderr(&refused);
    assert!(!refused.status.success(), "{said}");
    assert!(said.contains("convoy_record/is_paused") && said.contains("not allowed by security"), "{said}");
    // Once, on a loaded machine, /robot0/odom alone lost its first 1.9 s of
    // play (11.9 %) behind a fixed 2 s delay: the player now waits for every
    // topic's match, then 1 s for the recorder's side of it. It plays the
    // topics recorded here only: the bag also holds /tf and /diagnostics,
    // which nobody here subscribes to, and would wait out the 30 s for them.
    let bag_dir = bag.to_str().expect("utf8");
    let mut play_args =
        vec!["play", bag_dir, "--rate", "3", "--wait-for-subscribers", "30", "--delay", "1", "--topics"];
    play_args.extend(topics.iter().map(String::as_str));
    let play = ros.run_instrument(&play_args, &enforce);
    assert!(
        common::stderr(&play).contains("every topic has a subscriber"),
        "the player played before the recorder matched every topic: {}",
        common::stderr(&play)
    );
    assert!(play.status.success(), "{}", common::stderr(&play));
    assert!(rec.interrupt(20.0).expect("stops").success(), "{}", rec.log_text());
    let (recorded, replayed) = (counts(&ros, &bag), counts(&ros, &replayed));
    for t in &topics {
        let (a, b) = (recorded.get(t).copied().unwrap_or(0), replayed.get(t).copied().unwrap_or(0));
        common::figure(&format!("{t}: share of the secured replay lost"), 1.0 - b as f64 / a.max(1) as f64, 0.01);
        assert!(a > 3000 && b as f64 >= 0.99 * a as f64 && b <= a, "{t}: replayed {b} of {a}");
    }
}

/// Without security: the same rclpy intruder is matched by the plant and
/// reads robot 2's odometry (anyone can), and the plant warns once that
/// /robot2/cmd_vel has a second writer, naming both nodes.
#[test]
fn without_security_the_plant_names_a_second_writer_on_a_robots_cmd_vel() {
    let _serial = serial();
    let ros = Ros::new(48);
    let cfg = launch_config("example1-circle-velocity-pursuit.yaml");
    let mut launch = ros.convoy("launch", &["launch", cfg.to_str().expect("utf8"), "--duration", "20", "-q"]);
    std::thread::sleep(std::time::Duration::from_secs(6));
    let intruded = ros.peer("kilted", &["intrude", "--robot", "2", "--secs", "5"], 60.0);
    assert!(intruded["odom_received"].as_u64().expect("count") > 100, "{intruded}");
    // The plant alone: the launcher's monitor reads no command.
    assert_eq!(intruded["cmd_vel_subscribers"], 1, "{intruded}");
    let status = launch.wait_for(60.0).expect("the launcher ends");
    assert!(status.success(), "{}", launch.log_text());
    let log = launch.log_text();
    let warnings: Vec<&str> = log.lines().filter(|l| l.contains("/robot2/cmd_vel has 2 writers")).collect();
    assert_eq!(warnings.len(), 1, "{log}");
    assert!(warnings[0].contains("/follower_2") && warnings[0].contains("/peer_intrude"), "{}", warnings[0]);
    assert!(!log.contains("/robot1/cmd_vel has"), "{log}");
}

/// (d) Under Enforce a plant refuses to start, naming the file and what is
/// wrong with it, when its permissions were altered after signing, its
/// certificate expired, or its certificate comes from another CA; (e)
/// Permissive with no keystore runs unsecured and says so; (f) a secured
/// node that finds ids 0-11 held refuses to start, naming its id.
#[test]
fn bad_credentials_are_refused_under_enforce_and_permissive_without_a_keystore_warns() {
    let _serial = serial();
    let ros = Ros::new(46);
    let cfg = launch_config("example1-circle-velocity-pursuit.yaml");
    let cfg = cfg.to_str().expect("utf8");
    let ks = keystore(&ros, cfg, &[]);
    let plant = Tamper::new(&ks, "plant");
    let refused = |case: &str, file: &str, reason: &str| {
        let out = ros.run(&["plant", "--config", cfg], &secured(&ks, "Enforce"));
        let err = common::stderr(&out);
        assert!(!out.status.success(), "{case}: the plant started: {err}");
        assert!(err.contains(&format!("enclaves/convoy/plant/{file}")) && err.contains(reason), "{case}: {err}");
    };
    plant.alter_permissions("<topic>rt/robot1/cmd_vel</topic>", "<topic>rt/robot*/cmd_vel</topic>");
    refused("permissions altered after signing", "permissions.p7s", "signature does not verify");
    plant.restore();
    plant.expired_identity();
    refused("an expired certificate", "cert.pem", "expired");
    plant.restore();
    plant.foreign_identity();
    refused("a certificate from another CA", "cert.pem", "not issued by the identity CA");
    plant.restore();
    plant.sign_permissions_as(
        &ks,
        "follower_3",
        "<topic>rt/robot1/cmd_vel</topic>",
        "<topic>rt/robot*/cmd_vel</topic>",
    );
    refused("permissions signed by another enclave's key", "permissions.p7s", "permissions CA's key");
    plant.restore();

    // The player's enclave of a keystore made without --play-topics may send
    // no robot's commands: the writer is refused, and the player says so.
    let bag = ros.path("two-seconds");
    let out =
        common::convoy(ros.dir.path(), &["sim", cfg, "--duration", "2", "-q", "--bag", bag.to_str().expect("utf8")]);
    assert!(out.status.success(), "{}", common::stderr(&out));
    let out = ros.run(&["play", bag.to_str().expect("utf8"), "--topics", "/robot1/cmd_vel"], &secured(&ks, "Enforce"));
    let err = common::stderr(&out);
    assert!(!out.status.success(), "the default player drove a robot: {err}");
    assert!(err.contains("rt/robot1/cmd_vel") && err.contains("not allowed by security"), "{err}");

    // Enforce without the enclave's files at all.
    let out = ros.run(&["plant", "--config", cfg], &secured(&ros.path("no-such-keystore"), "Enforce"));
    assert!(!out.status.success());
    assert!(common::stderr(&out).contains("no-such-keystore/enclaves/convoy/plant/"), "{}", common::stderr(&out));

    // (e) Permissive, no keystore: runs, warns, and stops cleanly.
    let vars = vec![("ROS_SECURITY_ENABLE".to_string(), "true".to_string())];
    let mut p = ros.convoy_with_env("permissive-plant", &["plant", "--config", cfg], &vars);
    assert!(common::log_contains(&p, "runs UNSECURED", 20.0), "{}", p.log_text());
    // ... and says so on /diagnostics too, at ERROR, for whoever monitors the fleet.
    let seen = ros.peer("kilted", &["diagnostics", "--secs", "3"], 60.0);
    let s = &seen["statuses"]["plant: security"];
    assert_eq!(s["level"], 2, "{s}");
    assert!(s["values"]["why"].as_str().is_some_and(|w| w.contains("ROS_SECURITY_KEYSTORE is not set")), "{s}");
    assert!(p.interrupt(20.0).expect("stops").success(), "{}", p.log_text());

    // (g) A launch that would run a node unsecured, refused before it starts
    // anything under --require-security, naming the node; and under Enforce.
    std::fs::remove_dir_all(ks.join("enclaves/convoy/follower_2")).expect("remove an enclave");
    for (strategy, flag, says) in [
        ("Permissive", Some("--require-security"), "--require-security: 1 of 8 nodes would run UNSECURED (follower_2)"),
        ("Enforce", None, "1 of 8 nodes would refuse to start (follower_2)"),
    ] {
        let out = ros.run(
            &["launch", cfg, "--duration", "5"].into_iter().chain(flag).collect::<Vec<_>>(),
            &secured(&ks, strategy),
        );
        let err = common::stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{strategy}: {err}");
        assert!(err.contains(says) && err.contains("enclaves/convoy/follower_2/"), "{strategy}: {err}");
    }

    // (f) Every announced id held by other participants of the domain (here
    // their discovery ports, as a participant binds them): a secured node at
    // id 12 would never authenticate on loopback, so it refuses, saying why.
    let held: Vec<std::net::UdpSocket> = (0..convoy_ros::LOOPBACK_ANNOUNCED_IDS)
        .map(|id| {
            std::net::UdpSocket::bind((
                std::net::Ipv4Addr::UNSPECIFIED,
                convoy_ros::env::spdp_unicast_port(ros.domain, id),
            ))
            .expect("a free discovery port")
        })
        .collect();
    let out = ros.run(&["plant", "--config", cfg], &secured(&ks, "Enforce"));
    let err = common::stderr(&out);
    assert!(!out.status.success(), "a secured plant above the announced ids started: {err}");
    assert!(err.contains("DDS participant id 12") && err.contains("would never authenticate"), "{err}");
    drop(held);
    assert!(p.log_text().contains("ROS_SECURITY_KEYSTORE is not set"), "{}", p.log_text());
}

/// The same damage, given to RustDDS without convoy's own check first
/// (`RosEnv::context` builds the participant directly): DDS Security itself
/// refuses altered permissions and a certificate of another CA, so a node
/// that skipped the check would still not join.
///
/// Upstream cause, pinned here: RustDDS 0.15.1 never checks a certificate's
/// validity period (`security/certificate.rs` verifies signatures only), so
/// an expired identity certificate is accepted, its own and, in the
/// handshake, a peer's. What it does check is the permissions grant's
/// validity, and `convoy keystore create` gives each grant its
/// certificate's period: an expired identity of such a keystore comes with
/// an expired grant, which RustDDS refuses (asserted). When this test's
/// "accepted" assertion fails, upstream checks expiry itself.
#[test]
fn rustdds_itself_refuses_altered_expired_and_foreign_credentials() {
    let ros = Ros::new(47);
    let cfg = launch_config("example1-circle-velocity-pursuit.yaml");
    let ks = keystore(&ros, cfg.to_str().expect("utf8"), &[]);
    let env = |keystore: &Path| convoy_ros::RosEnv {
        domain_id: ros.domain,
        range: convoy_ros::DiscoveryRange::Localhost,
        address: None,
        security: convoy_ros::security::SecurityEnv {
            enabled: true,
            strategy: convoy_ros::security::Strategy::Enforce,
            keystore: Some(keystore.to_path_buf()),
            enclave_override: None,
        },
    };
    // The leader's participant, built by RustDDS alone.
    let build = |ks: &Path| {
        let env = env(ks);
        env.context(&env.security.decide("leader")?)
    };
    assert!(build(&ks).is_ok(), "the intact enclave is accepted");
    let leader = Tamper::new(&ks, "leader");
    let refused = |case: &str| match build(&ks) {
        Ok(_) => panic!("{case}: RustDDS accepted it"),
        Err(e) => eprintln!("{case}: {e}"),
    };
    leader.alter_permissions("rt/robot0/cmd_vel<", "rt/robot2/cmd_vel<");
    refused("permissions altered after signing");
    leader.restore();
    leader.expired_identity();
    assert!(build(&ks).is_ok(), "RustDDS now refuses an expired certificate itself (see the doc)");
    let grant = convoy_keystore::policy::grants(6, &[], &Default::default())
        .into_iter()
        .find(|g| g.enclave == "/convoy/leader")
        .expect("leader");
    let expired = convoy_keystore::xml::Validity {
        not_before: convoy_keystore::iso(PAST.not_before_unix),
        not_after: convoy_keystore::iso(PAST.not_after_unix),
    };
    let signed =
        convoy_keystore::pki::sign(&leader.ca, &convoy_keystore::xml::permissions(&grant, ros.domain, &expired))
            .expect("signed");
    std::fs::write(leader.dir.join("permissions.p7s"), signed).expect("w");
    refused("an expired certificate whose grant expired with it (as convoy keystore create makes them)");
    leader.restore();
    leader.foreign_identity();
    refused("a certificate from another CA");
    leader.restore();
    leader.sign_permissions_as(&ks, "follower_3", "rt/robot0/cmd_vel<", "rt/robot2/cmd_vel<");
    refused("permissions signed by another enclave's key, which chains to the CA");
    leader.restore();
    assert!(build(&ks).is_ok(), "restored");
}

/// Each topic's message count in `bag`, from `convoy bag info`.
fn counts(ros: &Ros, bag: &Path) -> std::collections::BTreeMap<String, u64> {
    let out = common::convoy(ros.dir.path(), &["bag", "info", bag.to_str().expect("utf8")]);
    assert!(out.status.success(), "{}", common::stderr(&out));
    common::stdout(&out)
        .lines()
        .filter_map(|l| {
            let topic = l.split("Topic: ").nth(1)?.split(' ').next()?.to_string();
            let count = l.split("Count: ").nth(1)?.split(' ').next()?.parse().ok()?;
            Some((topic, count))
        })
        .collect()
}

/// A validity period that ended in 2023.
const PAST: convoy_keystore::pki::Period =
    convoy_keystore::pki::Period { not_before_unix: 1_600_000_000, not_after_unix: 1_700_000_000 };

/// One enclave of a test keystore, to damage and to restore.
struct Tamper {
    dir: std::path::PathBuf,
    ca: convoy_keystore::pki::Ca,
    enclave: String,
    kept: Vec<(&'static str, Vec<u8>)>,
}

impl Tamper {
    fn new(ks: &Path, node: &str) -> Self {
        let dir = ks.join("enclaves/convoy").join(node);
        let kept = ["permissions.p7s", "cert.pem", "key.pem"]
            .into_iter()
            .map(|f| (f, std::fs::read(dir.join(f)).expect("read")))
            .collect();
        Self { dir, ca: convoy_keystore::pki::Ca::load(ks).expect("ca"), enclave: format!("/convoy/{node}"), kept }
    }

    fn restore(&self) {
        for (f, bytes) in &self.kept {
            std::fs::write(self.dir.join(f), bytes).expect("restore");
        }
    }

    /// Edits the signed permissions, as an attacker would, without signing again.
    fn alter_permissions(&self, from: &str, to: &str) {
        let p7s = std::fs::read_to_string(self.dir.join("permissions.p7s")).expect("read");
        let altered = p7s.replace(from, to);
        assert_ne!(altered, p7s);
        std::fs::write(self.dir.join("permissions.p7s"), altered).expect("w");
    }

    /// Edits the permissions and signs them again with another enclave's
    /// key: its certificate chains to the keystore's CA, the CA's own key
    /// is not its.
    fn sign_permissions_as(&self, ks: &Path, other: &str, from: &str, to: &str) {
        let xml = std::fs::read_to_string(self.dir.join("permissions.xml")).expect("read");
        let altered = xml.replace(from, to);
        assert_ne!(altered, xml);
        let at = ks.join("enclaves/convoy").join(other);
        let signer = convoy_keystore::pki::Ca {
            cert: convoy_keystore::pki::read_cert(&at.join("cert.pem")).expect("cert"),
            key: convoy_keystore::pki::read_key(&at.join("key.pem")).expect("key"),
        };
        let signed = convoy_keystore::pki::sign(&signer, &altered).expect("signed");
        std::fs::write(self.dir.join("permissions.p7s"), signed).expect("w");
    }

    fn identity(&self, ca: &convoy_keystore::pki::Ca, period: convoy_keystore::pki::Period) {
        let (cert, key) = convoy_keystore::pki::issue(ca, &self.enclave, period, 900).expect("issue");
        std::fs::write(self.dir.join("cert.pem"), cert.to_pem().expect("pem")).expect("w");
        std::fs::write(self.dir.join("key.pem"), key.private_key_to_pem_pkcs8().expect("pem")).expect("w");
    }

    /// The same subject from the keystore's CA, valid only in 2020-2023.
    fn expired_identity(&self) {
        self.identity(&self.ca, PAST);
    }

    /// The same subject, valid now, from a CA of someone else's.
    fn foreign_identity(&self) {
        let now = convoy_keystore::pki::Period::from_now_days(30);
        self.identity(&convoy_keystore::pki::new_ca("another CA", now).expect("ca"), now);
    }
}

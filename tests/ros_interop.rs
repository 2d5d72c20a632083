//! Interoperability with real ROS 2 peers: rclpy from Kilted and from Jazzy
//! (Fast DDS), against convoy's Rust processes over real DDS on loopback.
//! Each test has its own ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.

mod common;

use common::{launch_config, serial, Ros, DISTROS};

fn follower_nodes(n: usize) -> String {
    let mut v = vec!["plant".to_string(), "leader".to_string()];
    v.extend((1..n).map(|i| format!("follower_{i}")));
    v.join(",")
}

#[test]
fn rclpy_receives_every_odometry_and_sees_every_node_and_topic() {
    let _serial = serial();
    let ros = Ros::new(21);
    let cfg = launch_config("example1-circle-velocity-pursuit.yaml");
    let mut launch = ros.convoy("launch", &["launch", cfg.to_str().expect("utf8"), "--duration", "120"]);
    let nodes = follower_nodes(6);
    for distro in DISTROS {
        // R0 drives the clockwise circle of radius c0 = 1.9285 m centred at (0, −c0).
        let seen = ros.peer(
            distro,
            &[
                "observe",
                "--robots",
                "6",
                "--secs",
                "3",
                "--min-messages",
                "200",
                "--nodes",
                &nodes,
                "--circle-radius",
                "1.9285",
                "--center-x",
                "0",
                "--center-y",
                "-1.9285",
            ],
            90.0,
        );
        for f in ["plant", "leader", "follower_1", "follower_5"] {
            assert!(seen["nodes"].as_array().expect("nodes").iter().any(|n| n == f), "{distro}: {f} not in {seen}");
        }
    }
    let status = launch.interrupt(15.0).expect("the launcher exits on SIGINT");
    assert!(status.success(), "launcher: {status}\n{}", launch.log_text());
}

#[test]
fn rclpy_teleop_drives_an_external_leader_and_the_rust_followers_keep_their_spacing() {
    let _serial = serial();
    let ros = Ros::new(22);
    let cfg = ros.write(
        "external.yaml",
        "name: external-teleop\nduration_secs: 120\nrate_hz: 100\nrobots: 4\nspacing_m: 0.5\n\
         initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}\nleader: {trajectory: external}\n\
         followers: {law: velocity_pursuit}\n",
    );
    let mut launch = ros.convoy("launch", &["launch", cfg.to_str().expect("utf8")]);
    for distro in DISTROS {
        // Tolerance: 2 cm of spacing error after a 3 s transient, while the
        // teleop turns left then right at 0.6 m/s.
        let out = ros.peer(
            distro,
            &["teleop", "--robots", "4", "--secs", "10", "--spacing", "0.5", "--tolerance", "0.02", "--transient", "3"],
            90.0,
        );
        assert_eq!(out["ok"], true, "{distro}: {out}");
    }
    let status = launch.interrupt(15.0).expect("exits");
    assert!(status.success(), "{}", launch.log_text());
}

#[test]
fn rclpy_reads_and_sets_a_follower_parameter_and_the_behaviour_changes() {
    let _serial = serial();
    let ros = Ros::new(23);
    let cfg = ros.write(
        "dp.yaml",
        "name: parameter-change\nduration_secs: 120\nrate_hz: 100\nrobots: 3\nspacing_m: 0.5\n\
         initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}\nleader: {trajectory: circle, v_mps: 0.5, omega_radps: 0.0}\n\
         followers: {law: deviated_pursuit, alpha_rad: 0.0}\n",
    );
    let mut launch = ros.convoy("launch", &["launch", cfg.to_str().expect("utf8")]);
    // Kilted turns follower_2's deviation to 0.15 rad, then Jazzy to −0.1 rad;
    // each checks θ₂ − σ settles at the new α and that 0.5 rad is refused, then
    // switches it to a time headway and checks its range settles at d + h·v.
    for (distro, alpha, headway) in [("kilted", "0.15", "0.4"), ("jazzy", "-0.1", "0.2")] {
        let args = ["params", "--node", "follower_2", "--robot", "2", "--alpha", alpha, "--headway", headway];
        let out = ros.peer(distro, &args, 90.0);
        assert_eq!(out["ok"], true, "{distro}: {out}");
    }
    assert!(launch.log_text().contains("parameter alpha_rad = Double(-0.1)"), "{}", launch.log_text());
    let status = launch.interrupt(15.0).expect("exits");
    assert!(status.success());
}

#[test]
fn a_stale_leader_makes_its_follower_command_zero_and_it_resumes() {
    let _serial = serial();
    let ros = Ros::new(24);
    let cfg = ros.write(
        "two.yaml",
        "name: stale\nduration_secs: 60\nrate_hz: 50\nrobots: 2\nspacing_m: 0.5\n\
         initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}\nleader: {trajectory: external}\n\
         followers: {law: velocity_pursuit}\n",
    );
    for distro in DISTROS {
        // rclpy plays the plant; the Rust follower is the only convoy process.
        let follower = ros.convoy(
            &format!("follower-{distro}"),
            &["follower", "--robot", "1", "--config", cfg.to_str().expect("utf8")],
        );
        let out = ros.peer(distro, &["fake-plant", "--spacing", "0.5", "--stale-timeout", "0.3"], 90.0);
        assert_eq!(out["ok"], true, "{distro}: {out}");
        let log = follower.log_text();
        assert!(log.contains("leader odometry stale"), "{distro}: {log}");
        assert!(log.contains("leader odometry back"), "{distro}: {log}");
        assert!(log.contains("ignored non-finite odometry"), "{distro}: {log}");
    }
}

#[test]
fn nan_on_cmd_vel_is_rejected_and_reset_restores_the_convoy() {
    let _serial = serial();
    let ros = Ros::new(25);
    let cfg = ros.write(
        "plant.yaml",
        "name: nan\nduration_secs: 60\nrate_hz: 100\nrobots: 2\nspacing_m: 0.5\n\
         initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}\nleader: {trajectory: external}\n\
         followers: {law: velocity_pursuit}\n",
    );
    let mut plant = ros.convoy("plant", &["plant", "--config", cfg.to_str().expect("utf8")]);
    for distro in DISTROS {
        let out = ros.peer(distro, &["nan-cmd", "--reset-x", "-0.5"], 90.0);
        assert_eq!(out["ok"], true, "{distro}: {out}");
    }
    assert!(plant.log_text().contains("rejected non-finite cmd_vel"), "{}", plant.log_text());
    assert!(plant.interrupt(10.0).expect("exits").success());
    let log = plant.log_text();
    assert!(log.contains("non-finite commands rejected: robot 1:"), "the plant counts them: {log}");
}

#[test]
fn on_simulated_time_the_plant_publishes_clock_and_the_convoy_runs_on_it() {
    let _serial = serial();
    let ros = Ros::new(26);
    let cfg = launch_config("example2-sinusoid-velocity-pursuit.yaml");
    let out = ros.path("out");
    let mut launch = ros.convoy(
        "launch",
        &[
            "launch",
            cfg.to_str().expect("utf8"),
            "--sim-time",
            "--duration",
            "20",
            "--out",
            out.to_str().expect("utf8"),
        ],
    );
    for distro in DISTROS {
        // At least one sample in ten read (best effort, keep-last 1: see the peer's `clock`).
        let seen = ros.peer(distro, &["clock", "--secs", "3", "--min-messages", "30", "--period", "0.01"], 60.0);
        assert_eq!(seen["ok"], true, "{distro}: {seen}");
    }
    let status = launch.wait_for(60.0).expect("ends after --duration");
    assert!(status.success(), "{}", launch.log_text());
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).expect("metrics")).expect("json");
    // On /clock every node shares one clock and each follower predicts every
    // sample by now − stamp exactly: on a quiet host the median spacing error
    // is 0.04-0.23 mm and the largest 0.06-0.42 mm, where `convoy sim` gives
    // 0.04-0.06. Estimating each source's offset there instead, as between
    // machines, read the /clock's 10 ms steps as delays and put the followers
    // 3-27 mm off, all the time: the median catches that. The largest error
    // is bounded more loosely: on a host whose hypervisor takes a third to a
    // half of the cores (vmstat's `st`), a follower's command now and then
    // misses the next step and its robot drives two or three steps on one
    // command, 1-1.3 mm off for a moment (docs/testing.md, "Flakes found").
    for f in m["followers"].as_array().expect("followers") {
        let robot = &f["robot"];
        let median = f["spacing_error_median_m"].as_f64().expect("median");
        let max = f["spacing_error_max_m"].as_f64().expect("max");
        common::figure(&format!("on simulated time: R{robot} median spacing error (m)"), median, 1e-3);
        common::figure(&format!("on simulated time: R{robot} largest spacing error (m)"), max, 5e-3);
        assert!(median < 1e-3 && max < 5e-3, "on simulated time: {f}");
    }
}

/// What both independent bag readers (rosbags, mcap) decoded (tests/interop/bag_read.py).
fn read_bag_with_python(bag: &std::path::Path) -> serde_json::Value {
    let out = std::process::Command::new(common::venv_python("kilted"))
        .arg(common::root().join("tests/interop/bag_read.py"))
        .arg(bag)
        .output()
        .expect("python runs");
    assert!(out.status.success(), "bag_read.py: {}", common::stderr(&out));
    serde_json::from_slice(&out.stdout).expect("json")
}

#[test]
fn plants_and_followers_report_on_diagnostics_and_each_plant_broadcasts_its_frame_on_tf() {
    let _serial = serial();
    let ros = Ros::new(28);
    let cfg = ros.example_with_robots("example1-circle-velocity-pursuit.yaml", 3);
    let bag = ros.path("bag");
    let mut launch = ros.convoy(
        "launch",
        &[
            "launch",
            cfg.to_str().expect("utf8"),
            "--plant-per-robot",
            "--duration",
            "24",
            "--record",
            bag.to_str().expect("utf8"),
        ],
    );
    std::thread::sleep(std::time::Duration::from_secs(4));
    for distro in DISTROS {
        let seen = ros.peer(distro, &["diagnostics", "--secs", "3.5"], 60.0);
        let statuses = &seen["statuses"];
        for i in 1..3 {
            let s = &statuses[format!("follower_{i}: control loop")];
            assert_eq!(s["level"], 0, "{distro}: follower {i}: {s}");
            assert_eq!(s["message"], "following", "{distro}: {s}");
            assert_eq!(s["hardware_id"], format!("robot{i}"));
            let v = &s["values"];
            let age: f64 = v["leader_age_s"].as_str().and_then(|a| a.parse().ok()).expect("age");
            assert!(age < 0.1, "{distro}: leader age {age} s");
            // One host, one clock: the plants' clocks read the follower's, less a fraction of a millisecond.
            for source in ["leader", "own"] {
                assert_eq!(v[format!("{source}_clock_estimate")], "reliable", "{distro}: {v}");
                let offset: f64 =
                    v[format!("{source}_clock_offset_s")].as_str().and_then(|o| o.parse().ok()).expect("offset");
                assert!(offset.abs() < 0.01, "{distro}: {source} offset {offset} s");
            }
            for key in ["leader_non_finite_rejected", "own_backwards_rejected"] {
                assert_eq!(v[key], "0", "{distro}: {key}");
            }
            assert!(
                seen["counts"][format!("follower_{i}: control loop")].as_u64() >= Some(2),
                "{distro}: 1 Hz: {seen}"
            );
        }
        for i in 0..3 {
            let s = &statuses[format!("plant_{i}: robot {i}")];
            assert_eq!(s["level"], 0, "{distro}: plant {i}: {s}");
            assert_eq!(s["message"], "moving on cmd_vel");
            assert_eq!(s["values"]["non_finite_cmd_vel_rejected"], "0");
        }
    }
    // One /reset call reaches every plant, and each resets the robot it hosts.
    assert_eq!(ros.peer("kilted", &["reset", "--servers", "3"], 60.0)["servers"], 3);
    for i in 0..3 {
        let said = format!("reset: robot {i} back in the initial convoy");
        assert!(common::log_contains(&launch, &said, 5.0), "plant_{i}: {}", launch.log_text());
    }
    assert!(launch.wait_for(60.0).expect("ends after --duration").success(), "{}", launch.log_text());

    // The bag holds /tf and /diagnostics, and both readers decode them: each
    // robot's frame is where its odometry says, at the same stamp.
    let read = read_bag_with_python(&bag);
    for reader in ["rosbags", "mcap"] {
        let topics = &read[reader];
        let tf = topics["/tf"]["values"].as_array().unwrap_or_else(|| panic!("{reader}: no /tf"));
        assert!(tf.len() > 100, "{reader}: {} /tf messages", tf.len());
        assert!(topics["/diagnostics"]["count"].as_u64() >= Some(10), "{reader}: {}", topics["/diagnostics"]);
        for i in 0..3 {
            let odom = topics[format!("/robot{i}/odom")]["values"].as_array().expect("odometry");
            let by_stamp: std::collections::HashMap<i64, &serde_json::Value> =
                odom.iter().map(|o| (o[1].as_i64().expect("stamp"), o)).collect();
            let frames: Vec<&serde_json::Value> = tf
                .iter()
                .flat_map(|m| m.as_array().expect("row")[1..].iter())
                .filter(|t| t[2] == format!("robot{i}/base_link"))
                .collect();
            assert!(frames.len() > 100, "{reader}: robot {i}: {} frames", frames.len());
            let mut matched = 0;
            for t in frames {
                assert_eq!(t[1], "odom");
                if let Some(o) = by_stamp.get(&t[0].as_i64().expect("stamp")) {
                    for (tf_field, odom_field) in [(3, 2), (4, 3), (5, 4), (6, 5)] {
                        assert_eq!(t[tf_field].as_f64(), o[odom_field].as_f64(), "{reader}: robot {i}: {t} vs {o}");
                    }
                    matched += 1;
                }
            }
            assert!(matched > 100, "{reader}: robot {i}: {matched} frames matched odometry");
        }
    }
}

//! Bags across process boundaries: independent readers (Python `rosbags`, and
//! `mcap` with `mcap-ros2-support`) open what convoy writes; a recorder killed
//! with SIGKILL leaves a bag that `convoy bag reindex` repairs to an exact
//! prefix of what an rclpy publisher sent; `convoy play` of that bag reaches an
//! rclpy subscriber with the same count and order. DDS tests have their own
//! ROS_DOMAIN_ID, confined to loopback.

mod common;

use common::{convoy, log_contains, serial, stderr, stdout, venv_python, Ros};
use serde_json::Value;
use std::path::Path;

/// Both independent readers' view of a bag (tests/interop/bag_read.py).
fn read_with_python(bag: &Path) -> Value {
    let out = std::process::Command::new(venv_python("kilted"))
        .arg(common::root().join("tests/interop/bag_read.py"))
        .arg(bag)
        .output()
        .expect("python runs");
    assert!(out.status.success(), "bag_read.py failed: {}", stderr(&out));
    serde_json::from_slice(&out.stdout).expect("json")
}

fn metadata(bag: &Path) -> convoy_bag::BagMetadata {
    convoy_bag::Bag::open(bag).expect("bag opens").metadata().clone()
}

#[test]
fn independent_readers_decode_every_message_of_a_simulated_bag_as_written() {
    let tmp = common::workdir();
    let cfg = common::launch_config("example1-circle-velocity-pursuit.yaml");
    let out = convoy(
        tmp.path(),
        &["sim", cfg.to_str().expect("utf8"), "-q", "--duration", "5", "--out", "sim", "--bag", "bag"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let bag = tmp.path().join("bag");
    let meta = metadata(&bag);
    let csv = std::fs::read_to_string(tmp.path().join("sim/trajectory.csv")).expect("csv");
    // (t, robot) → (x, y, v, ω) as the simulator wrote them.
    let rows: Vec<Vec<f64>> =
        csv.lines().skip(1).map(|l| l.split(',').map(|f| f.parse().expect("number")).collect()).collect();
    let read = read_with_python(&bag);
    for reader in ["rosbags", "mcap"] {
        let topics = read[reader].as_object().expect("topics");
        assert_eq!(topics.len(), meta.topics_with_message_count.len(), "{reader}: topics");
        for t in &meta.topics_with_message_count {
            let got = &topics[&t.topic_metadata.name];
            assert_eq!(got["count"].as_u64(), Some(t.message_count), "{reader}: {}", t.topic_metadata.name);
            assert_eq!(
                got["type"].as_str().map(|s| s.replace("/msg/", "/")),
                Some(t.topic_metadata.type_name.replace("/msg/", "/"))
            );
        }
        for robot in 0..6 {
            let odom = topics[&format!("/robot{robot}/odom")]["values"].as_array().expect("values");
            let expected: Vec<&Vec<f64>> = rows.iter().filter(|r| r[1] as usize == robot).collect();
            assert_eq!(odom.len(), expected.len(), "{reader}: robot {robot}");
            for (v, r) in odom.iter().zip(&expected) {
                let v = v.as_array().expect("row");
                let stamp_ns = v[1].as_f64().expect("stamp");
                assert!((stamp_ns * 1e-9 - r[0]).abs() < 1e-9, "{reader}: stamp {stamp_ns} vs t {}", r[0]);
                assert_eq!(v[0].as_f64(), Some(stamp_ns), "{reader}: log time is the sample time");
                let (x, y) = (v[2].as_f64().expect("x"), v[3].as_f64().expect("y"));
                assert!((x - r[2]).abs() < 1e-12 && (y - r[3]).abs() < 1e-12, "{reader}: robot {robot} at {}", r[0]);
                assert!((v[6].as_f64().expect("v") - r[5]).abs() < 1e-12);
                assert_eq!(v[8].as_str(), Some("odom"));
                assert_eq!(v[9].as_str().map(str::to_owned), Some(format!("robot{robot}/base_link")));
            }
        }
    }
    assert_eq!(read["rosbags"], read["mcap"], "the two readers disagree");

    let info = convoy(tmp.path(), &["bag", "info", "bag"]);
    assert!(info.status.success(), "{}", stderr(&info));
    let text = stdout(&info);
    assert!(
        text.contains("Storage id:        mcap")
            && text.contains(&format!("Messages:          {}", meta.message_count))
    );
    assert!(
        text.contains("Topic: /robot3/odom | Type: nav_msgs/msg/Odometry | Count: 501 | Serialization Format: cdr"),
        "{text}"
    );
}

/// Each storage preset, and a storage configuration file, writes a bag that
/// both independent readers decode to exactly the default bag's messages;
/// the compressed ones are smaller, and say so in their chunks.
#[test]
fn every_storage_preset_writes_the_same_messages_that_independent_readers_decode() {
    let tmp = common::workdir();
    let cfg = common::launch_config("example1-circle-velocity-pursuit.yaml");
    std::fs::write(tmp.path().join("lz4.yaml"), "compression: Lz4\ncompressionLevel: Fast\nchunkSize: 65536\n")
        .expect("w");
    let sim = |bag: &str, storage: &[&str]| {
        let mut args = vec!["sim", cfg.to_str().expect("utf8"), "-q", "--duration", "20", "--out", "sim", "--bag", bag];
        args.extend(storage);
        let out = convoy(tmp.path(), &args);
        assert!(out.status.success(), "{bag}: {}", stderr(&out));
        let path = tmp.path().join(bag);
        let file = path.join(format!("{bag}_0.mcap"));
        (read_with_python(&path), std::fs::metadata(&file).expect("the file").len(), file)
    };
    let (plain, plain_bytes, _) = sim("none", &[]);
    for (bag, storage, compression) in [
        ("fastwrite", &["--storage-preset-profile", "fastwrite"][..], None),
        ("zstd_fast", &["--storage-preset-profile", "zstd_fast"], Some("zstd")),
        ("zstd_small", &["--storage-preset-profile", "zstd_small"], Some("zstd")),
        ("lz4", &["--storage-config-file", "lz4.yaml"], Some("lz4")),
    ] {
        let (read, bytes, file) = sim(bag, storage);
        assert_eq!(read, plain, "{bag}: the readers decoded other messages");
        let chunks = common::chunk_compressions(&file);
        match compression {
            None => assert!(chunks.is_empty(), "{bag}: {} chunks", chunks.len()),
            Some(c) => {
                assert!(!chunks.is_empty() && chunks.iter().all(|x| x == c), "{bag}: {chunks:?}");
                assert!(bytes < plain_bytes / 2, "{bag}: {bytes} bytes against {plain_bytes} uncompressed");
            }
        }
    }
}

/// Values of `topic` (Twist linear.x) as a reader decoded them, in log-time order.
fn twist_values(read: &Value, reader: &str, topic: &str) -> Vec<f64> {
    read[reader][topic]["values"]
        .as_array()
        .unwrap_or_else(|| panic!("{reader}: no {topic} in {}", read[reader]))
        .iter()
        .map(|v| v[1].as_f64().expect("linear.x"))
        .collect()
}

#[test]
fn a_recorder_killed_mid_run_is_reindexed_to_an_exact_prefix_which_plays_back_to_rclpy() {
    let _serial = serial();
    let ros = Ros::new(41);
    let bag = ros.path("killed");
    let topic = "/robot0/cmd_vel";
    // The recorder and the player are measured against an rclpy peer at the nodes' priority: so are they.
    let mut recorder = ros.convoy_instrument("record", &["record", "--all", "-o", bag.to_str().expect("utf8")], &[]);
    assert!(log_contains(&recorder, "recording to", 15.0), "{}", recorder.log_text());
    let sent = ros.path("sent.csv");
    let publisher = ros
        .peer_start("kilted", &["count-pub", "--topic", topic, "--secs", "10", "--out", sent.to_str().expect("utf8")]);
    let published = |path: &Path| -> Vec<(u64, f64)> {
        std::fs::read_to_string(path)
            .unwrap_or_default()
            .lines()
            .filter_map(|l| l.split_once(','))
            .filter_map(|(k, t)| Some((k.parse().ok()?, t.parse().ok()?)))
            .collect()
    };
    assert!(common::eventually(30.0, || published(&sent).len() >= 400), "the rclpy publisher did not start");
    recorder.signal("KILL");
    let killed_at = common::epoch_secs();
    assert!(recorder.wait_for(5.0).is_some());
    let _ = ros.peer_finish(publisher, 30.0);
    let sent = published(&sent);

    // Unfinished: the bag says so and points at the repair.
    let info = convoy(ros.dir.path(), &["bag", "info", "killed"]);
    assert!(!info.status.success() && stderr(&info).contains("reindex"), "{}", stderr(&info));
    let reindex = convoy(ros.dir.path(), &["bag", "reindex", "killed"]);
    assert!(reindex.status.success(), "{}", stderr(&reindex));
    assert!(stdout(&reindex).contains("recovered"), "{}", stdout(&reindex));

    let read = read_with_python(&bag);
    let values = twist_values(&read, "rosbags", topic);
    assert_eq!(values, twist_values(&read, "mcap", topic), "the readers disagree");
    let prefix: Vec<f64> = (0..values.len()).map(|k| k as f64).collect();
    assert_eq!(values, prefix, "the recovered messages are not a prefix of 0, 1, 2, …");
    let before = sent.iter().filter(|(_, t)| *t <= killed_at - 1.5).count();
    assert!(
        values.len() >= before,
        "recovered {} messages; {before} were sent more than 1.5 s before the kill",
        values.len()
    );
    assert!(values.len() <= sent.len());
    let angular: Vec<f64> =
        read["mcap"][topic]["values"].as_array().expect("values").iter().map(|v| v[3].as_f64().expect("z")).collect();
    assert!(angular.iter().enumerate().all(|(k, z)| (z - k as f64 / 1000.0).abs() < 1e-12));
    // Publish time is the rclpy source time of each message.
    let mcap_rows = read["mcap"][topic]["values"].as_array().expect("values");
    let meta = metadata(&bag);
    assert_eq!(meta.topic(topic).expect("topic").message_count, values.len() as u64);
    assert!(meta.topic(topic).expect("topic").topic_metadata.type_description_hash.starts_with("RIHS01_"));
    let first_log = mcap_rows[0][0].as_f64().expect("log time") * 1e-9;
    assert!((first_log - sent[0].1).abs() < 1.0, "log time {first_log} vs sent {}", sent[0].1);

    // Play it back to rclpy (Jazzy this time), twice as fast: same count, same order.
    let expect = values.len().to_string();
    let subscriber = ros.peer_start("jazzy", &["count-sub", "--topic", topic, "--expect", &expect, "--secs", "40"]);
    assert!(log_contains(&subscriber, "subscribed", 20.0), "{}", subscriber.log_text());
    let mut player = ros.convoy_instrument(
        "play",
        &["play", "killed", "--rate", "2", "--wait-for-subscribers", "30", "--delay", "1"],
        &[],
    );
    let got = ros.peer_finish(subscriber, 60.0);
    let status = player.wait_for(30.0).expect("play ends with the bag");
    assert!(status.success(), "{}", player.log_text());
    let received: Vec<f64> = got["values"].as_array().expect("values").iter().map(|v| v.as_f64().expect("x")).collect();
    assert_eq!(received, values, "rclpy received a different sequence from convoy play");
}

/// Example 1 run offline for `secs` seconds into the bag `name` of this test's directory.
fn simulated_bag(ros: &Ros, name: &str, secs: u32) -> std::path::PathBuf {
    let cfg = common::launch_config("example1-circle-velocity-pursuit.yaml");
    let bag = ros.path(name);
    let secs = secs.to_string();
    let out = convoy(
        ros.dir.path(),
        &["sim", cfg.to_str().expect("utf8"), "-q", "--duration", &secs, "--bag", bag.to_str().expect("utf8")],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    bag
}

/// `convoy play BAG` of robot 1's odometry alone, remapped to /replay/odom
/// (what [`watch_replay`] hears), once the watcher has matched; `args` more.
fn play_to_watcher(ros: &Ros, bag: &Path, args: &[&str]) -> common::Proc {
    let bag = bag.to_str().expect("utf8");
    let mut all = vec!["play", bag, "--topics", "/robot1/odom", "--remap", "/robot1/odom:=/replay/odom"];
    all.extend_from_slice(&["--wait-for-subscribers", "20"]);
    all.extend_from_slice(args);
    ros.convoy("play", &all)
}

/// The rclpy peer watching a replay of robot 1's odometry on /replay/odom
/// (and /robot1/odom, which should stay silent), once it has subscribed.
fn watch_replay(ros: &Ros, args: &[&str]) -> common::Proc {
    let mut all = vec!["replay-watch", "--topic", "/replay/odom", "--unmapped", "/robot1/odom"];
    all.extend_from_slice(args);
    let watch = ros.peer_start("kilted", &all);
    assert!(log_contains(&watch, "subscribed", 20.0), "{}", watch.log_text());
    watch
}

/// `convoy play` of 3 s from 2 s into an offline bag, one topic remapped,
/// `/clock` from the bag's time at 50 Hz, to an rclpy peer: it hears the
/// remapped topic only, the samples of [2, 5) s of the bag, and a clock that
/// runs from 2 s to 5 s.
#[test]
fn play_cuts_the_bags_time_remaps_a_topic_and_drives_clock_from_the_bag() {
    let _serial = serial();
    let ros = Ros::new(43);
    let bag = simulated_bag(&ros, "eight-seconds", 8);
    let watch = watch_replay(&ros, &["--secs", "60"]);
    let mut player = play_to_watcher(
        &ros,
        &bag,
        &["--start-offset", "2", "--playback-duration", "3", "--clock", "50", "--delay", "1"],
    );
    let seen = ros.peer_finish(watch, 90.0);
    assert!(player.wait_for(30.0).expect("play ends").success(), "{}", player.log_text());
    let numbers = |key: &str| -> Vec<f64> {
        seen[key].as_array().expect(key).iter().map(|v| v.as_f64().expect("number")).collect()
    };
    let (stamps, clock) = (numbers("stamps"), numbers("clock"));
    assert_eq!(seen["unmapped"], 0, "the bag's own topic name was published: {seen}");
    // 100 Hz in the bag: 300 samples in [2, 5) s; best effort may lose a few.
    assert!(stamps.len() >= 270 && stamps.len() <= 300, "{} samples", stamps.len());
    assert!(stamps.iter().all(|t| (2.0 - 1e-9..5.0).contains(t)), "stamps outside [2, 5): {stamps:?}");
    // 150 clock messages over 3 s; a keep-last-1 reader keeps at least a third.
    assert!(clock.len() >= 50, "{} /clock messages", clock.len());
    assert!(clock.windows(2).all(|w| w[1] > w[0]), "/clock does not increase: {clock:?}");
    assert!(clock[0] >= 2.0 - 1e-9 && clock[0] < 2.5 && *clock.last().expect("one") <= 5.0, "{clock:?}");
}

/// `convoy bag convert` merges two offline bags, keeps the odometry of a
/// stretch of their time, and recompresses it: the output holds exactly the
/// inputs' messages of that stretch on those topics, which both independent
/// readers decode, in zstd chunks, with the first input's launch file.
#[test]
fn bag_convert_merges_filters_by_topic_and_time_and_recompresses() {
    let tmp = common::workdir();
    for (bag, file) in [("a", "example1-circle-velocity-pursuit.yaml"), ("b", "example4-proportional-navigation.yaml")]
    {
        let cfg = common::launch_config(file);
        let out = convoy(
            tmp.path(),
            &[
                "sim",
                cfg.to_str().expect("utf8"),
                "-q",
                "--duration",
                "5",
                "--out",
                bag,
                "--bag",
                &format!("{bag}-bag"),
            ],
        );
        assert!(out.status.success(), "{}", stderr(&out));
    }
    let args = [
        "bag",
        "convert",
        "-i",
        "a-bag",
        "-i",
        "b-bag",
        "-o",
        "merged",
        "--exclude-regex",
        ".*/cmd_vel",
        "--start-offset",
        "1",
        "--duration",
        "2",
        "--storage-preset-profile",
        "zstd_fast",
    ];
    let out = convoy(tmp.path(), &args);
    assert!(out.status.success(), "{}", stderr(&out));
    // What the inputs hold of [1, 3) s on the odometry topics, per topic.
    let mut expected: std::collections::BTreeMap<String, u64> = std::collections::BTreeMap::new();
    for bag in ["a-bag", "b-bag"] {
        let bag = convoy_bag::Bag::open(tmp.path().join(bag)).expect("input");
        for m in bag.read_messages(|_, _| {}).expect("read") {
            if m.topic.name.ends_with("/odom") && (1_000_000_000..3_000_000_000).contains(&m.log_time_ns) {
                *expected.entry(m.topic.name.to_string()).or_default() += 1;
            }
        }
    }
    let merged = tmp.path().join("merged");
    let meta = metadata(&merged);
    let got: std::collections::BTreeMap<String, u64> =
        meta.topics_with_message_count.iter().map(|t| (t.topic_metadata.name.clone(), t.message_count)).collect();
    assert_eq!(got, expected);
    assert!(expected.values().all(|&n| n == 200 || n == 400), "{expected:?}");
    let read = read_with_python(&merged);
    for reader in ["rosbags", "mcap"] {
        for (topic, n) in &expected {
            assert_eq!(read[reader][topic]["count"].as_u64(), Some(*n), "{reader}: {topic}");
        }
    }
    let bag = convoy_bag::Bag::open(&merged).expect("merged");
    let config = bag.metadata_record("convoy").expect("records").expect("the launch file");
    assert!(config.values().any(|v| v.contains("example1")), "{config:?}");
    let zstd = common::chunk_compressions(&merged.join("merged_0.mcap")).iter().any(|c| c == "zstd");
    assert!(zstd, "no zstd chunk");
    // A topic whose type differs between inputs is refused, naming both bags.
    let mut odd =
        convoy_bag::BagWriter::create(tmp.path().join("odd"), convoy_bag::WriterOptions::default()).expect("a bag");
    let spec = convoy_bag::TopicSpec {
        name: "/robot0/odom".into(),
        type_name: "geometry_msgs/msg/Twist".into(),
        offered_qos_profiles: Vec::new(),
    };
    let id = odd.add_topic(&spec).expect("topic");
    odd.write(id, 1, 1, &[0, 1, 0, 0]).expect("a message");
    odd.finish().expect("finished");
    let out = convoy(tmp.path(), &["bag", "convert", "-i", "a-bag", "-i", "odd", "-o", "again"]);
    let err = stderr(&out);
    assert!(!out.status.success(), "merged two types on one topic");
    assert!(
        err.contains("odd: topic /robot0/odom has type geometry_msgs/msg/Twist, but nav_msgs/msg/Odometry in"),
        "{err}"
    );
    assert!(err.contains("a-bag"), "{err}");
}

/// `convoy bag …` against this test's domain: the output, whatever the exit.
fn bag_call(ros: &Ros, args: &[&str]) -> std::process::Output {
    let mut all = vec!["bag"];
    all.extend_from_slice(args);
    ros.run(&all, &[])
}

/// A recorder in snapshot mode beside a running convoy, started paused:
/// `is-paused` says so and `resume` starts it; each of two `snapshot`s
/// writes a file of its own that holds exactly the messages received in the
/// `--max-cache-duration` seconds before it was asked for (the file's
/// `convoy_snapshot` record says when), within one period of the odometry at
/// either end, which both independent readers decode. A recorder not in
/// snapshot mode has no `~/snapshot`, and one that is not there is named.
#[test]
fn a_snapshot_recorder_holds_the_last_seconds_before_each_trigger_and_answers_its_services() {
    let _serial = serial();
    let ros = Ros::new(44);
    let cfg = ros.example_with_robots("example1-circle-velocity-pursuit.yaml", 3);
    let bag = ros.path("snap");
    let mut recorder = ros.convoy_instrument(
        "record",
        &[
            "record",
            "/robot1/odom",
            "/robot2/cmd_vel",
            "-o",
            bag.to_str().expect("utf8"),
            "--snapshot-mode",
            "--max-cache-duration",
            "2",
            "--start-paused",
        ],
        &[],
    );
    assert!(log_contains(&recorder, "paused until ~/resume", 15.0), "{}", recorder.log_text());
    let out = ros.path("out");
    let mut launch = ros.convoy(
        "launch",
        &["launch", cfg.to_str().expect("utf8"), "--duration", "14", "--out", out.to_str().expect("utf8")],
    );
    let said = |o: &std::process::Output| format!("{}{}", stdout(o), stderr(o));
    let paused = bag_call(&ros, &["is-paused"]);
    assert!(stdout(&paused).contains("/convoy_record/is_paused: paused = true"), "{}", said(&paused));
    let resumed = bag_call(&ros, &["resume"]);
    assert!(resumed.status.success() && stdout(&resumed).contains("done"), "{}", said(&resumed));
    let playing = bag_call(&ros, &["is-paused"]);
    assert!(stdout(&playing).contains("paused = false"), "{}", said(&playing));
    assert!(log_contains(&launch, "every follower follows", 60.0), "{}", launch.log_text());
    let mut brackets = Vec::new();
    for _ in 0..2 {
        std::thread::sleep(std::time::Duration::from_secs(4));
        let before = common::epoch_secs();
        let snap = bag_call(&ros, &["snapshot"]);
        brackets.push((before, common::epoch_secs()));
        assert!(snap.status.success() && stdout(&snap).contains("success = true"), "{}", said(&snap));
    }
    let absent = bag_call(&ros, &["snapshot", "nobody", "--timeout", "2"]);
    assert_eq!(absent.status.code(), Some(2), "{}", said(&absent));
    assert!(stderr(&absent).contains("no snapshot service after 2 s"), "{}", stderr(&absent));
    assert!(launch.wait_for(60.0).expect("the launch ends").success(), "{}", launch.log_text());
    assert!(recorder.interrupt(20.0).expect("the recorder stops").success(), "{}", recorder.log_text());

    let meta = metadata(&bag);
    assert_eq!(meta.relative_file_paths, ["snap_0.mcap", "snap_1.mcap"], "{}", recorder.log_text());
    let (period_ns, window_ns) = (10_000_000u64, 2_000_000_000u64);
    for (k, file) in meta.relative_file_paths.iter().enumerate() {
        let contents = convoy_bag::reader::scan_file(&bag.join(file)).expect("scan");
        let record = &contents.metadata_records["convoy_snapshot"];
        let trigger: u64 = record["trigger_time_ns"].parse().expect("ns");
        let (asked, answered) = brackets[k];
        let t = trigger as f64 * 1e-9;
        assert!(t >= asked - 0.1 && t <= answered + 0.1, "snapshot {k} at {t}, asked in [{asked}, {answered}]");
        assert_eq!(record["messages"], contents.messages.len().to_string());
        for topic in ["/robot1/odom", "/robot2/cmd_vel"] {
            let times: Vec<u64> =
                contents.messages.iter().filter(|m| m.topic.name == topic).map(|m| m.log_time_ns).collect();
            let (first, last) = (times[0], *times.last().expect("messages"));
            assert!(first >= trigger - window_ns && last <= trigger, "{file} {topic}: outside the window");
            // Either end within one period of the window's, give or take the
            // jitter of delivery (half a period allowed).
            let (head, tail) = (first - (trigger - window_ns), trigger - last);
            common::figure(&format!("{file} {topic}: first message into the window, ms"), head as f64 * 1e-6, 15.0);
            common::figure(&format!("{file} {topic}: last message before the trigger, ms"), tail as f64 * 1e-6, 15.0);
            assert!(head <= period_ns * 3 / 2, "{file} {topic}: the first message is {head} ns into the window");
            assert!(tail <= period_ns * 3 / 2, "{file} {topic}: the last message is {tail} ns before the trigger");
            assert!((180..=201).contains(&times.len()), "{file} {topic}: {} messages", times.len());
        }
        // Reliable odometry: every step of the plant in the window, none missing.
        let steps: Vec<f64> = contents
            .messages
            .iter()
            .filter(|m| m.topic.name == "/robot1/odom")
            .map(|m| convoy_ros::cdr::decode::<convoy_ros::msg::Odometry>(&m.data).expect("odometry").header.stamp)
            .map(|t| t.sec as f64 + t.nanosec as f64 * 1e-9)
            .collect();
        assert!(steps.windows(2).all(|w| (w[1] - w[0] - 0.01).abs() < 1e-6), "{file}: a step is missing");
    }
    let read = read_with_python(&bag);
    for reader in ["rosbags", "mcap"] {
        let n = read[reader]["/robot1/odom"]["count"].as_u64().expect("count");
        assert_eq!(n, meta.topic("/robot1/odom").expect("topic").message_count, "{reader}");
    }
}

/// `convoy play --start-paused` plays nothing until asked: `play-next`
/// publishes one message at a time, `is-paused` and `toggle-paused` answer,
/// and after `toggle-paused` the rest of the bag follows in order; a player
/// that plays refuses `play-next`.
#[test]
fn a_paused_player_plays_one_message_at_a_time_then_resumes() {
    let _serial = serial();
    let ros = Ros::new(49);
    let bag = simulated_bag(&ros, "two-seconds", 2);
    let watch = watch_replay(&ros, &["--secs", "90", "--idle", "10"]);
    let mut player = play_to_watcher(&ros, &bag, &["--rate", "0.5", "--start-paused"]);
    assert!(log_contains(&player, "paused until", 30.0), "{}", player.log_text());
    let said = |o: &std::process::Output| format!("{}{}", stdout(o), stderr(o));
    let paused = bag_call(&ros, &["is-paused", "convoy_play"]);
    assert!(stdout(&paused).contains("/convoy_play/is_paused: paused = true"), "{}", said(&paused));
    for _ in 0..3 {
        let next = bag_call(&ros, &["play-next"]);
        assert!(next.status.success() && stdout(&next).contains("success = true"), "{}", said(&next));
    }
    // Paused for longer than the bag lasts at rate 0.5: had it played on, it would have ended.
    std::thread::sleep(std::time::Duration::from_secs(5));
    assert!(player.wait_for(0.1).is_none(), "the player went on while paused: {}", player.log_text());
    let toggled = bag_call(&ros, &["toggle-paused"]);
    assert!(toggled.status.success(), "{}", said(&toggled));
    let refused = bag_call(&ros, &["play-next"]);
    assert_eq!(refused.status.code(), Some(2), "{}", said(&refused));
    assert!(stderr(&refused).contains("success = false"), "{}", stderr(&refused));
    assert!(player.wait_for(30.0).expect("play ends").success(), "{}", player.log_text());
    let seen = ros.peer_finish(watch, 90.0);
    let stamps: Vec<f64> =
        seen["stamps"].as_array().expect("stamps").iter().map(|v| v.as_f64().expect("number")).collect();
    // The three played one by one are the bag's first three, 10 ms apart.
    assert!(stamps.len() >= 3, "{stamps:?}");
    for (k, s) in stamps.iter().take(3).enumerate() {
        assert!((s - 0.01 * k as f64).abs() < 1e-6, "message {k} at {s}: {stamps:?}");
    }
    // Then the rest, in order; best effort may lose a few.
    assert!(stamps.windows(2).all(|w| w[1] > w[0]), "{stamps:?}");
    assert!(stamps.len() >= 180 && stamps.len() <= 201, "{} samples", stamps.len());
}

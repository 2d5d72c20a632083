//! Who may publish and subscribe to what: least-privilege grants for every
//! enclave of a convoy of `robots` robots, in DDS topic names (`rt/…` for
//! topics, `rq/…Request` and `rr/…Reply` for services).
//!
//! | enclave | publishes | subscribes to |
//! | --- | --- | --- |
//! | `/convoy/plant` (every robot) | `/robotI/odom`, `/tf`, `/clock`, `/diagnostics`, `/reset`'s replies | `/robotI/cmd_vel`, `/reset`'s requests |
//! | `/convoy/plant_I` (robot I alone) | as the plant, for robot I only | as the plant, for robot I only |
//! | `/convoy/leader` | `/robot0/cmd_vel` | `/robot0/odom` (it starts from the robot's pose) |
//! | `/convoy/follower_I` | `/robotI/cmd_vel`, `/robotI/cmd_vel_stamped` (its echo for `convoy bench`), `/diagnostics` | `/robot{I−1}/odom`, `/robotI/odom`, and `/robot0/odom` under the leader–predecessor topology |
//! | `/convoy/convoy_launch` (the launcher's monitor) | nothing of the convoy's | `/tf`, `/diagnostics` |
//! | `/convoy/convoy_record` | nothing of the convoy's | what it records: every convoy topic, `/tf`, `/diagnostics`, `/clock` (or those it was created for) |
//! | `/convoy/convoy_play` | what it replays: the recorder's topics but the robots' `cmd_vel` (or those it was created for) | nothing of the convoy's |
//! | `/convoy/convoy_bag_control` | the recorder's and the player's services' requests | their replies |
//! | `/convoy/convoy_operator` | `/reset`'s requests, the followers' parameter services' requests | their replies |
//! | `/convoy/convoy_bench_probe` | nothing of the convoy's | `/tf` and every `/robotI/cmd_vel_stamped` |
//!
//! Every node also publishes and subscribes to the graph topic
//! `ros_discovery_info`, publishes `/rosout` and `/parameter_events`, and
//! subscribes to `/clock` (ros2-client's spinner reads it, for simulated
//! time), as every ROS 2 node does; nodes that serve parameters (plant, leader,
//! followers) answer their own parameter services, `rq/<node>/…` and
//! `rr/<node>/…`, and nothing else's; so do the recorder and the player, for
//! their rosbag2 services.

use convoy_names as names;
use convoy_names::dds_topic;

/// What one enclave may do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Grant {
    /// The enclave, `/convoy/follower_3`; the certificate's subject is `CN=` it.
    pub enclave: String,
    /// DDS topic names (or glob patterns) it may publish.
    pub publish: Vec<String>,
    /// DDS topic names (or glob patterns) it may subscribe to.
    pub subscribe: Vec<String>,
}

/// What the recorder and the player may touch, as ROS topic names.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct BagAccess {
    /// What `convoy play` may publish; `None`: every topic a recording of
    /// the convoy takes but the robots' `cmd_vel`, so that the player's key
    /// drives nothing.
    pub play: Option<Vec<String>>,
    /// What `convoy record` may subscribe to; `None`: every topic of the convoy.
    pub record: Option<Vec<String>>,
}

/// The topic kinds a list of topics may name for every robot at once.
pub const ROBOT_TOPIC_KINDS: [&str; 3] = ["odom", "cmd_vel", "cmd_vel_stamped"];
/// The convoy's topics a list may name by a word.
pub const CONVOY_TOPIC_WORDS: [&str; 3] = ["tf", "clock", "diagnostics"];

/// ROS topic names from `words`: a name (`/robot2/cmd_vel`, `/scan`) as it
/// is, a robot topic kind (`cmd_vel`) for each of the `robots`, and `tf`,
/// `clock` or `diagnostics` for the convoy's topics of those names.
pub fn expand_topics(robots: usize, words: &[String]) -> Result<Vec<String>, String> {
    let mut out = Vec::new();
    for w in words.iter().map(|w| w.trim()) {
        if w.starts_with('/') {
            let valid = w.len() > 1
                && !w.ends_with('/')
                && !w.contains("//")
                && w.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/');
            if !valid {
                return Err(format!("`{w}` is not a ROS topic name (/letters_digits/and_underscores)"));
            }
            out.push(w.to_string());
        } else if let Some(kind) = ROBOT_TOPIC_KINDS.iter().find(|k| **k == w) {
            out.extend((0..robots).map(|i| format!("/robot{i}/{kind}")));
        } else if CONVOY_TOPIC_WORDS.contains(&w) {
            out.push(format!("/{w}"));
        } else {
            return Err(format!(
                "`{w}`: allowed a topic name starting with /, or one of {}, {}",
                ROBOT_TOPIC_KINDS.join(", "),
                CONVOY_TOPIC_WORDS.join(", ")
            ));
        }
    }
    out.dedup();
    Ok(out)
}

/// The graph topic every node writes and reads.
pub const GRAPH_TOPIC: &str = "ros_discovery_info";

fn node(name: &str, serves_parameters: bool, publish: Vec<String>, subscribe: Vec<String>) -> Grant {
    let mut grant = Grant {
        enclave: names::enclave_of(name),
        publish: [GRAPH_TOPIC.to_string(), dds_topic("/rosout"), dds_topic("/parameter_events")]
            .into_iter()
            .chain(publish)
            .collect(),
        subscribe: [GRAPH_TOPIC.to_string(), dds_topic(names::CLOCK_TOPIC)].into_iter().chain(subscribe).collect(),
    };
    if serves_parameters {
        grant.subscribe.push(format!("rq/{name}/*"));
        grant.publish.push(format!("rr/{name}/*"));
    }
    grant
}

fn plant(name: &str, robots: &[usize]) -> Grant {
    let mut publish: Vec<String> = robots.iter().map(|&i| dds_topic(&names::odom_topic(i))).collect();
    publish.extend([names::TF_TOPIC, names::CLOCK_TOPIC, names::DIAGNOSTICS_TOPIC].map(dds_topic));
    publish.push(format!("rr/{}Reply", names::RESET_SERVICE.trim_start_matches('/')));
    let mut subscribe: Vec<String> = robots.iter().map(|&i| dds_topic(&names::cmd_vel_topic(i))).collect();
    subscribe.push(format!("rq/{}Request", names::RESET_SERVICE.trim_start_matches('/')));
    node(name, true, publish, subscribe)
}

/// The services a follower answers for its parameters (rclcpp's and rclpy's set).
pub const PARAMETER_SERVICES: [&str; 6] = [
    "describe_parameters",
    "get_parameter_types",
    "get_parameters",
    "list_parameters",
    "set_parameters",
    "set_parameters_atomically",
];

/// The operator: may reset the plant and read and set the followers'
/// parameters, and nothing else (it reads and drives no robot).
fn operator(robots: usize) -> Grant {
    let reset = names::RESET_SERVICE.trim_start_matches('/');
    let mut requests = vec![format!("rq/{reset}Request")];
    let mut replies = vec![format!("rr/{reset}Reply")];
    for i in 1..robots {
        let follower = names::follower_node(i);
        for service in PARAMETER_SERVICES {
            requests.push(format!("rq/{follower}/{service}Request"));
            replies.push(format!("rr/{follower}/{service}Reply"));
        }
    }
    node(OPERATOR_NODE, false, requests, replies)
}

/// The services of the recorder and the player, rosbag2's (`convoy bag snapshot` …).
pub const BAG_SERVICES: [(&str, &[&str]); 2] = [
    (RECORDER_NODE, &["pause", "resume", "is_paused", "split_bagfile", "snapshot"]),
    (PLAYER_NODE, &["pause", "resume", "toggle_paused", "is_paused", "play_next"]),
];

/// `convoy bag snapshot|pause|…`: may call the recorder's and the player's
/// services, and nothing else (it reads and drives no robot).
fn bag_control() -> Grant {
    let (mut requests, mut replies) = (Vec::new(), Vec::new());
    for (node_name, services) in BAG_SERVICES {
        for service in services {
            requests.push(format!("rq/{node_name}/{service}Request"));
            replies.push(format!("rr/{node_name}/{service}Reply"));
        }
    }
    node(BAG_CONTROL_NODE, false, requests, replies)
}

/// Every topic a recording of the convoy takes (and a replay sends).
fn recorded(robots: usize) -> Vec<String> {
    let mut topics = Vec::new();
    for i in 0..robots {
        topics.push(dds_topic(&names::odom_topic(i)));
        topics.push(dds_topic(&names::cmd_vel_topic(i)));
        topics.push(dds_topic(&names::cmd_vel_stamped_topic(i)));
    }
    topics.extend([names::TF_TOPIC, names::CLOCK_TOPIC, names::DIAGNOSTICS_TOPIC].map(dds_topic));
    topics
}

/// The grants of every enclave a convoy of `robots` robots (leader
/// included) uses; see the module's table. The followers in
/// `hear_convoy_leader` also read the convoy leader's odometry; `bags` says
/// what the recorder and the player may touch.
pub fn grants(robots: usize, hear_convoy_leader: &[usize], bags: &BagAccess) -> Vec<Grant> {
    let all: Vec<usize> = (0..robots).collect();
    let mut out = vec![plant(&names::plant_node(None), &all)];
    out.extend(all.iter().map(|&i| plant(&names::plant_node(Some(&[i])), &[i])));
    out.push(node(
        names::LEADER_NODE,
        true,
        vec![dds_topic(&names::cmd_vel_topic(0))],
        vec![dds_topic(&names::odom_topic(0))],
    ));
    for i in 1..robots {
        let mut reads = vec![dds_topic(&names::odom_topic(i - 1)), dds_topic(&names::odom_topic(i))];
        if i > 1 && hear_convoy_leader.contains(&i) {
            reads.push(dds_topic(&names::odom_topic(0)));
        }
        out.push(node(
            &names::follower_node(i),
            true,
            vec![
                dds_topic(&names::cmd_vel_topic(i)),
                dds_topic(&names::cmd_vel_stamped_topic(i)),
                dds_topic(names::DIAGNOSTICS_TOPIC),
            ],
            reads,
        ));
    }
    // The monitor takes every robot's pose from /tf, and reads /diagnostics:
    // the launcher starts the leader once every follower follows, and the
    // plants count each robot's saturated commands there.
    let monitored = vec![dds_topic(names::TF_TOPIC), dds_topic(names::DIAGNOSTICS_TOPIC)];
    out.push(node(names::MONITOR_NODE, false, Vec::new(), monitored));
    let dds = |topics: &[String]| topics.iter().map(|t| dds_topic(t)).collect::<Vec<_>>();
    let record = bags.record.as_deref().map_or_else(|| recorded(robots), dds);
    // The recorder and the player answer their own services (`~/pause`, `~/snapshot`, …).
    out.push(node(RECORDER_NODE, true, Vec::new(), record));
    let drives = |t: &String| (0..robots).any(|i| *t == dds_topic(&names::cmd_vel_topic(i)));
    let play = bags.play.as_deref().map_or_else(|| recorded(robots).into_iter().filter(|t| !drives(t)).collect(), dds);
    out.push(node(PLAYER_NODE, true, play, Vec::new()));
    out.push(operator(robots));
    out.push(bag_control());
    let mut probe = vec![dds_topic(names::TF_TOPIC)];
    probe.extend((1..robots).map(|i| dds_topic(&names::cmd_vel_stamped_topic(i))));
    out.push(node(PROBE_NODE, false, Vec::new(), probe));
    out
}

pub use convoy_names::{BAG_CONTROL_NODE, PLAYER_NODE, RECORDER_NODE};
/// The operator's node name: resets the plant and sets followers' parameters.
pub const OPERATOR_NODE: &str = "convoy_operator";
/// The benchmark's probe node name (`convoy bench`).
pub const PROBE_NODE: &str = "convoy_bench_probe";

#[cfg(test)]
mod tests {
    use super::*;

    fn grant<'a>(all: &'a [Grant], enclave: &str) -> &'a Grant {
        all.iter().find(|g| g.enclave == enclave).unwrap_or_else(|| panic!("no {enclave}"))
    }

    #[test]
    fn a_follower_commands_only_its_own_robot_and_reads_only_its_leader_and_itself() {
        let all = grants(4, &[], &BagAccess::default());
        let f3 = grant(&all, "/convoy/follower_3");
        let cmd: Vec<&String> = f3.publish.iter().filter(|t| t.contains("cmd_vel")).collect();
        assert_eq!(cmd, ["rt/robot3/cmd_vel", "rt/robot3/cmd_vel_stamped"]);
        let odom: Vec<&String> = f3.subscribe.iter().filter(|t| t.contains("odom")).collect();
        assert_eq!(odom, ["rt/robot2/odom", "rt/robot3/odom"]);
        assert!(f3.subscribe.contains(&"rq/follower_3/*".to_string()));
        assert!(!f3.publish.iter().chain(&f3.subscribe).any(|t| t.contains("follower_2")));
    }

    #[test]
    fn under_leader_predecessor_a_follower_also_reads_the_convoy_leader_and_no_more() {
        let all = grants(5, &[3], &BagAccess::default());
        let odom = |enclave: &str| -> Vec<String> {
            grant(&all, enclave).subscribe.iter().filter(|t| t.contains("odom")).cloned().collect()
        };
        assert_eq!(odom("/convoy/follower_3"), ["rt/robot2/odom", "rt/robot3/odom", "rt/robot0/odom"]);
        assert_eq!(odom("/convoy/follower_4"), ["rt/robot3/odom", "rt/robot4/odom"]);
        assert!(!grant(&all, "/convoy/follower_3").publish.iter().any(|t| t.contains("robot0")));
    }

    #[test]
    fn the_plant_the_leader_and_the_readers_get_what_the_table_says() {
        let all = grants(3, &[], &BagAccess::default());
        assert_eq!(all.len(), 1 + 3 + 1 + 2 + 6);
        let plant = grant(&all, "/convoy/plant");
        for i in 0..3 {
            assert!(plant.publish.contains(&format!("rt/robot{i}/odom")));
            assert!(plant.subscribe.contains(&format!("rt/robot{i}/cmd_vel")));
        }
        assert!(!plant.publish.iter().any(|t| t.contains("cmd_vel")));
        let p1 = grant(&all, "/convoy/plant_1");
        assert!(p1.publish.contains(&"rt/robot1/odom".to_string()));
        assert!(!p1.publish.contains(&"rt/robot0/odom".to_string()));
        let leader = grant(&all, "/convoy/leader");
        assert_eq!(
            leader.publish.iter().filter(|t| t.starts_with("rt/robot")).collect::<Vec<_>>(),
            ["rt/robot0/cmd_vel"]
        );
        for reader in ["/convoy/convoy_launch", "/convoy/convoy_record", "/convoy/convoy_bench_probe"] {
            assert!(!grant(&all, reader).publish.iter().any(|t| t.starts_with("rt/robot")), "{reader}");
        }
        // The launcher hears the followers follow before it starts the leader,
        // and the plants' counts of saturated commands: /tf and /diagnostics, no command.
        let monitor = &grant(&all, "/convoy/convoy_launch").subscribe;
        assert!(monitor.contains(&"rt/tf".to_string()) && monitor.contains(&"rt/diagnostics".to_string()));
        assert!(!monitor.iter().any(|t| t.starts_with("rt/robot")), "{monitor:?}");
        assert!(!grant(&all, "/convoy/convoy_play").subscribe.iter().any(|t| t.starts_with("rt/robot")));
    }

    #[test]
    fn the_player_drives_nothing_unless_it_is_created_to() {
        let cmd =
            |g: &Grant| -> Vec<String> { g.publish.iter().filter(|t| t.ends_with("/cmd_vel")).cloned().collect() };
        let all = grants(3, &[], &BagAccess::default());
        let play = grant(&all, "/convoy/convoy_play");
        assert!(cmd(play).is_empty(), "{:?}", play.publish);
        assert!(play.publish.contains(&"rt/robot2/odom".to_string()) && play.publish.contains(&"rt/tf".to_string()));
        // Created for cmd_vel: every robot's; for one topic: that one only.
        let words = |w: &[&str]| expand_topics(3, &w.iter().map(|s| s.to_string()).collect::<Vec<_>>());
        let bags = BagAccess { play: Some(words(&["cmd_vel", "tf"]).expect("valid")), record: None };
        let all = grants(3, &[], &bags);
        assert_eq!(
            cmd(grant(&all, "/convoy/convoy_play")),
            ["rt/robot0/cmd_vel", "rt/robot1/cmd_vel", "rt/robot2/cmd_vel"]
        );
        let bags = BagAccess { play: Some(words(&["/robot1/odom"]).expect("valid")), record: Some(Vec::new()) };
        let all = grants(3, &[], &bags);
        let play: Vec<&String> =
            grant(&all, "/convoy/convoy_play").publish.iter().filter(|t| t.starts_with("rt/robot")).collect();
        assert_eq!(play, ["rt/robot1/odom"]);
        assert!(!grant(&all, "/convoy/convoy_record").subscribe.iter().any(|t| t.starts_with("rt/robot")));
        for bad in ["cmdvel", "/robot1/", "robot1/odom", "/a b"] {
            let e = words(&[bad]).expect_err(bad);
            assert!(e.contains(bad), "{e}");
        }
    }

    #[test]
    fn the_operator_resets_and_sets_follower_parameters_and_nothing_else() {
        let all = grants(3, &[], &BagAccess::default());
        let op = grant(&all, "/convoy/convoy_operator");
        let own: Vec<&String> =
            op.publish.iter().chain(&op.subscribe).filter(|t| !t.starts_with("rt/") && *t != GRAPH_TOPIC).collect();
        assert!(
            own.iter().all(|t| t.starts_with("rq/reset") || t.starts_with("rr/reset") || t.contains("/follower_")),
            "{own:?}"
        );
        assert!(
            op.publish.contains(&"rq/resetRequest".to_string()) && op.subscribe.contains(&"rr/resetReply".to_string())
        );
        assert!(op.publish.contains(&"rq/follower_2/set_parametersRequest".to_string()));
        assert!(op.subscribe.contains(&"rr/follower_1/set_parametersReply".to_string()));
        // No robot topic, no plant's or leader's parameters.
        assert!(!op
            .publish
            .iter()
            .chain(&op.subscribe)
            .any(|t| t.contains("robot") || t.contains("rq/plant") || t.contains("rq/leader")));
        // Each follower answers the operator's requests: they are its own services.
        let f2 = grant(&all, "/convoy/follower_2");
        assert!(
            f2.subscribe.contains(&"rq/follower_2/*".to_string())
                && f2.publish.contains(&"rr/follower_2/*".to_string())
        );
        assert!(grant(&all, "/convoy/plant").subscribe.contains(&"rq/resetRequest".to_string()));
    }

    #[test]
    fn bag_control_calls_the_recorders_and_the_players_services_and_nothing_else() {
        let all = grants(3, &[], &BagAccess::default());
        let ctl = grant(&all, "/convoy/convoy_bag_control");
        let own: Vec<&String> =
            ctl.publish.iter().chain(&ctl.subscribe).filter(|t| !t.starts_with("rt/") && *t != GRAPH_TOPIC).collect();
        assert!(own.iter().all(|t| t.contains("/convoy_record/") || t.contains("/convoy_play/")), "{own:?}");
        assert!(ctl.publish.contains(&"rq/convoy_record/snapshotRequest".to_string()));
        assert!(ctl.subscribe.contains(&"rr/convoy_play/play_nextReply".to_string()));
        assert!(!ctl.publish.iter().chain(&ctl.subscribe).any(|t| t.contains("robot") || t.contains("reset")));
        // The recorder and the player answer them: their own services.
        let rec = grant(&all, "/convoy/convoy_record");
        assert!(rec.subscribe.contains(&"rq/convoy_record/*".to_string()));
        assert!(grant(&all, "/convoy/convoy_play").publish.contains(&"rr/convoy_play/*".to_string()));
    }
}

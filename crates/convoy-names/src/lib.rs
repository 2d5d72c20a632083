//! Node, topic, frame and service names of convoy, following ROS
//! conventions, and the SROS2 enclave each node runs in. Plain strings and
//! paths, no DDS: the ROS glue (convoy-ros, as `convoy_ros::names`) and the
//! keystore (convoy-keystore) share them.

use std::path::{Path, PathBuf};

/// The plant's node name.
pub const PLANT_NODE: &str = "plant";
/// The scripted leader's node name.
pub const LEADER_NODE: &str = "leader";
/// The launcher's monitoring node name.
pub const MONITOR_NODE: &str = "convoy_launch";
/// The recorder's node name (`convoy record`, and `convoy launch --record`).
pub const RECORDER_NODE: &str = "convoy_record";
/// The player's node name (`convoy play`).
pub const PLAYER_NODE: &str = "convoy_play";
/// The node of `convoy bag snapshot|pause|resume|…`, the client of the
/// recorder's and the player's services.
pub const BAG_CONTROL_NODE: &str = "convoy_bag_control";
/// The odometry frame every pose is in.
pub const ODOM_FRAME: &str = "odom";
/// Simulated time, when the plant runs on it.
pub const CLOCK_TOPIC: &str = "/clock";
/// Every frame, as tf2 broadcasts them.
pub const TF_TOPIC: &str = "/tf";
/// The nodes' health, as diagnostic_updater publishes it.
pub const DIAGNOSTICS_TOPIC: &str = "/diagnostics";
/// The plant's reset service (std_srvs/Empty), as turtlesim's.
pub const RESET_SERVICE: &str = "/reset";

/// The node name of a plant hosting only `robots` (`plant_2`, `plant_1_3`),
/// or [`PLANT_NODE`] for one hosting every robot (`None`).
pub fn plant_node(robots: Option<&[usize]>) -> String {
    match robots {
        None => PLANT_NODE.to_string(),
        Some(r) => {
            std::iter::once(PLANT_NODE.to_string()).chain(r.iter().map(usize::to_string)).collect::<Vec<_>>().join("_")
        }
    }
}

/// The node name of follower `i` (i ≥ 1).
pub fn follower_node(i: usize) -> String {
    format!("follower_{i}")
}

/// The velocity command topic of robot `i`.
pub fn cmd_vel_topic(i: usize) -> String {
    format!("/robot{i}/cmd_vel")
}

/// The stamped echo of robot `i`'s command (`convoy bench` only).
pub fn cmd_vel_stamped_topic(i: usize) -> String {
    format!("/robot{i}/cmd_vel_stamped")
}

/// The odometry topic of robot `i`.
pub fn odom_topic(i: usize) -> String {
    format!("/robot{i}/odom")
}

/// The body frame of robot `i`.
pub fn base_frame(i: usize) -> String {
    format!("robot{i}/base_link")
}

/// The robot whose body frame `frame` is ([`base_frame`] read back).
pub fn base_frame_robot(frame: &str) -> Option<usize> {
    frame.strip_prefix("robot")?.strip_suffix("/base_link")?.parse().ok()
}

/// The name of plant node `node`'s status of robot `robot` on
/// `/diagnostics` (`plant: robot 3`; `node: part`, as diagnostic_updater names it).
pub fn plant_robot_status(node: &str, robot: usize) -> String {
    format!("{node}: robot {robot}")
}

/// The robot a plant's status on `/diagnostics` is of ([`plant_robot_status`]
/// read back); `None` for any other status (a follower's, say).
pub fn plant_robot_status_robot(name: &str) -> Option<usize> {
    let (node, robot) = name.rsplit_once(": robot ")?;
    node.starts_with(PLANT_NODE).then_some(())?;
    robot.parse().ok()
}

/// The DDS topic of the ROS topic `ros_topic` (`/robot1/odom` is
/// `rt/robot1/odom`), as DDS Security permissions and discovery name it.
pub fn dds_topic(ros_topic: &str) -> String {
    format!("rt/{}", ros_topic.trim_start_matches('/'))
}

/// The files an SROS2 enclave holds, as rcl names them.
pub const ENCLAVE_FILES: [&str; 6] =
    ["identity_ca.cert.pem", "cert.pem", "key.pem", "permissions_ca.cert.pem", "governance.p7s", "permissions.p7s"];

/// The SROS2 enclave of the node `node_name`.
pub fn enclave_of(node_name: &str) -> String {
    format!("/convoy/{node_name}")
}

/// The directory of `enclave` in `keystore`.
pub fn enclave_dir(keystore: &Path, enclave: &str) -> PathBuf {
    keystore.join("enclaves").join(enclave.trim_start_matches('/'))
}

/// Splits an absolute topic name into ros2-client's (namespace, base name).
pub fn split(topic: &str) -> (&str, &str) {
    match topic.rfind('/') {
        Some(0) | None => ("/", topic.trim_start_matches('/')),
        Some(i) => (&topic[..i], &topic[i + 1..]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plants_status_names_its_robot_and_a_followers_does_not() {
        assert_eq!(plant_robot_status_robot(&plant_robot_status(PLANT_NODE, 3)), Some(3));
        assert_eq!(plant_robot_status_robot(&plant_robot_status(&plant_node(Some(&[7])), 7)), Some(7));
        assert_eq!(plant_robot_status_robot("follower_3: control loop"), None);
        assert_eq!(plant_robot_status_robot("follower_3: robot 3"), None);
    }

    #[test]
    fn a_body_frame_names_its_robot() {
        assert_eq!(base_frame_robot(&base_frame(42)), Some(42));
        assert_eq!(base_frame_robot("robot3/odom"), None);
        assert_eq!(base_frame_robot("odom"), None);
    }

    #[test]
    fn names_follow_ros_conventions() {
        assert_eq!(cmd_vel_topic(0), "/robot0/cmd_vel");
        assert_eq!(follower_node(4), "follower_4");
        assert_eq!(plant_node(None), "plant");
        assert_eq!(plant_node(Some(&[2])), "plant_2");
        assert_eq!(plant_node(Some(&[1, 3])), "plant_1_3");
        assert_eq!(split("/robot2/odom"), ("/robot2", "odom"));
        assert_eq!(split("/clock"), ("/", "clock"));
    }
}

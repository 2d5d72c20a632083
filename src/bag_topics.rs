//! The message types convoy records and plays: their ROS and DDS names, the
//! QoS convoy's nodes offer them with, and the topics of a convoy of N robots.

use convoy_bag::{QosProfile, Reliability, TopicSpec};
use convoy_ros::names;

/// A message type `convoy record` and `convoy play` handle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recordable {
    /// nav_msgs/msg/Odometry (the plant's `/robotI/odom`).
    Odometry,
    /// geometry_msgs/msg/Twist (`/robotI/cmd_vel`).
    Twist,
    /// geometry_msgs/msg/TwistStamped (`/robotI/cmd_vel_stamped`).
    TwistStamped,
    /// rosgraph_msgs/msg/Clock (`/clock`).
    Clock,
    /// tf2_msgs/msg/TFMessage (`/tf`, from the plants).
    Tf,
    /// diagnostic_msgs/msg/DiagnosticArray (`/diagnostics`, from plants and followers).
    Diagnostics,
}

impl Recordable {
    /// Every recordable type.
    pub const ALL: [Recordable; 6] = [
        Recordable::Odometry,
        Recordable::Twist,
        Recordable::TwistStamped,
        Recordable::Clock,
        Recordable::Tf,
        Recordable::Diagnostics,
    ];

    /// `(package, type)`.
    pub fn parts(self) -> (&'static str, &'static str) {
        match self {
            Recordable::Odometry => ("nav_msgs", "Odometry"),
            Recordable::Twist => ("geometry_msgs", "Twist"),
            Recordable::TwistStamped => ("geometry_msgs", "TwistStamped"),
            Recordable::Clock => ("rosgraph_msgs", "Clock"),
            Recordable::Tf => ("tf2_msgs", "TFMessage"),
            Recordable::Diagnostics => ("diagnostic_msgs", "DiagnosticArray"),
        }
    }

    /// `pkg/msg/Type`.
    pub fn type_name(self) -> String {
        let (pkg, ty) = self.parts();
        format!("{pkg}/msg/{ty}")
    }

    /// From `pkg/msg/Type` or `pkg/Type`.
    pub fn from_type_name(name: &str) -> Option<Self> {
        let canonical = convoy_bag::msgdef::canonical_type_name(name);
        Self::ALL.into_iter().find(|r| r.type_name() == canonical)
    }

    /// From the DDS type name discovery reports (`pkg::msg::dds_::Type_`).
    pub fn from_dds_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|r| {
            let (pkg, ty) = r.parts();
            name == format!("{pkg}::msg::dds_::{ty}_")
        })
    }

    /// The type convoy's naming convention gives a topic.
    pub fn by_convention(topic: &str) -> Option<Self> {
        match topic {
            names::CLOCK_TOPIC => return Some(Recordable::Clock),
            names::TF_TOPIC => return Some(Recordable::Tf),
            names::DIAGNOSTICS_TOPIC => return Some(Recordable::Diagnostics),
            _ => {}
        }
        let rest = topic.strip_prefix("/robot")?;
        let (index, leaf) = rest.split_once('/')?;
        index.parse::<usize>().ok()?;
        match leaf {
            "odom" => Some(Recordable::Odometry),
            "cmd_vel" => Some(Recordable::Twist),
            "cmd_vel_stamped" => Some(Recordable::TwistStamped),
            _ => None,
        }
    }

    /// The QoS convoy's publishers offer (see convoy_ros::qos).
    pub fn offered_qos(self) -> QosProfile {
        match self {
            Recordable::Clock => QosProfile::keep_last(1, Reliability::BestEffort),
            Recordable::Tf => QosProfile::keep_last(100, Reliability::Reliable),
            _ => QosProfile::keep_last(10, Reliability::Reliable),
        }
    }

    /// The bag topic for `name`.
    pub fn spec(self, name: &str) -> TopicSpec {
        TopicSpec { name: name.to_owned(), type_name: self.type_name(), offered_qos_profiles: vec![self.offered_qos()] }
    }
}

/// The topics of a convoy of `robots` robots: every odometry and every command.
pub fn convoy_topics(robots: usize) -> Vec<(String, Recordable)> {
    let mut out = Vec::new();
    for i in 0..robots {
        out.push((names::odom_topic(i), Recordable::Odometry));
    }
    for i in 0..robots {
        out.push((names::cmd_vel_topic(i), Recordable::Twist));
    }
    out
}

/// What a live recording of a convoy takes (`convoy launch --record`): its
/// [`convoy_topics`], every frame on `/tf` and the nodes' `/diagnostics`.
pub fn live_topics(robots: usize) -> Vec<(String, Recordable)> {
    let mut out = convoy_topics(robots);
    out.push((names::TF_TOPIC.to_owned(), Recordable::Tf));
    out.push((names::DIAGNOSTICS_TOPIC.to_owned(), Recordable::Diagnostics));
    out
}

/// The name of the MCAP metadata record that carries the launch file of a run.
pub const CONFIG_RECORD: &str = "convoy";

/// The name of the MCAP metadata record of who wrote each topic: topic name
/// → its writers, comma separated, in the order they first wrote: DDS
/// participants' GUID prefixes (24 hexadecimal digits) in a recording, or
/// [`SIM_WRITER`] in a bag of `convoy sim`. Robots whose odometry the same
/// writers wrote were stamped on one clock (one plant), which is what
/// `convoy analyze` needs to group them by stamp whatever their log times.
pub const WRITERS_RECORD: &str = "convoy_writers";

/// The writer [`WRITERS_RECORD`] names for every topic of `convoy sim --bag`.
pub const SIM_WRITER: &str = "convoy sim";

/// That record: the launch file's text and where it came from.
pub fn config_record(text: &str, file: &std::path::Path) -> (String, std::collections::BTreeMap<String, String>) {
    let mut map = std::collections::BTreeMap::new();
    map.insert("config_yaml".to_owned(), text.to_owned());
    map.insert("config_file".to_owned(), file.display().to_string());
    (CONFIG_RECORD.to_owned(), map)
}

/// The ROS distribution recorded in bags: `ROS_DISTRO` if set, else the one
/// convoy's messages are built for.
pub fn ros_distro() -> String {
    std::env::var("ROS_DISTRO").ok().filter(|d| !d.is_empty()).unwrap_or_else(|| "jazzy".to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn convention_and_dds_names_map_to_types() {
        assert_eq!(Recordable::by_convention("/robot3/odom"), Some(Recordable::Odometry));
        assert_eq!(Recordable::by_convention("/robot0/cmd_vel"), Some(Recordable::Twist));
        assert_eq!(Recordable::by_convention("/robotx/odom"), None);
        assert_eq!(Recordable::by_convention("/rosout"), None);
        assert_eq!(Recordable::by_convention("/tf"), Some(Recordable::Tf));
        assert_eq!(Recordable::from_dds_name("tf2_msgs::msg::dds_::TFMessage_"), Some(Recordable::Tf));
        assert_eq!(Recordable::by_convention("/diagnostics"), Some(Recordable::Diagnostics));
        assert_eq!(Recordable::from_dds_name("nav_msgs::msg::dds_::Odometry_"), Some(Recordable::Odometry));
        assert_eq!(Recordable::from_type_name("geometry_msgs/Twist"), Some(Recordable::Twist));
    }
}

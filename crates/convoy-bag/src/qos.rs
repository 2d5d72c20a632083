//! Offered QoS profiles as rosbag2 stores them (metadata version 9: policies by name,
//! durations as `sec`/`nsec`, "infinite" as RMW_DURATION_INFINITE).

use std::fmt::Write as _;

use serde::Deserialize;

/// History policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum History {
    /// Keep the last `depth` samples.
    KeepLast,
    /// Keep every sample.
    KeepAll,
    /// The middleware's default.
    SystemDefault,
}

/// Reliability policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reliability {
    /// Retransmit lost samples.
    Reliable,
    /// Send once.
    BestEffort,
    /// The middleware's default.
    SystemDefault,
}

/// Durability policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Durability {
    /// Late joiners get nothing old.
    Volatile,
    /// Late joiners get the last `depth` samples.
    TransientLocal,
    /// The middleware's default.
    SystemDefault,
}

/// A duration in a QoS profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub struct RmwTime {
    /// Whole seconds.
    pub sec: u64,
    /// Nanoseconds.
    pub nsec: u64,
}

impl RmwTime {
    /// RMW_DURATION_INFINITE, which rmw reports for "no deadline", "no lifespan".
    pub const INFINITE: RmwTime = RmwTime { sec: 9_223_372_036, nsec: 854_775_807 };
}

/// One offered QoS profile of a topic's publisher.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QosProfile {
    /// History policy.
    pub history: History,
    /// History depth (samples).
    pub depth: u32,
    /// Reliability policy.
    pub reliability: Reliability,
    /// Durability policy.
    pub durability: Durability,
    /// Deadline period.
    pub deadline: RmwTime,
    /// Lifespan of a sample.
    pub lifespan: RmwTime,
    /// Liveliness lease.
    pub liveliness_lease_duration: RmwTime,
}

impl QosProfile {
    /// Keep-last `depth`, the given reliability, volatile, no deadline or lifespan.
    pub fn keep_last(depth: u32, reliability: Reliability) -> Self {
        QosProfile {
            history: History::KeepLast,
            depth,
            reliability,
            durability: Durability::Volatile,
            deadline: RmwTime::INFINITE,
            lifespan: RmwTime::INFINITE,
            liveliness_lease_duration: RmwTime::INFINITE,
        }
    }

    fn history_str(self) -> &'static str {
        match self.history {
            History::KeepLast => "keep_last",
            History::KeepAll => "keep_all",
            History::SystemDefault => "system_default",
        }
    }

    fn reliability_str(self) -> &'static str {
        match self.reliability {
            Reliability::Reliable => "reliable",
            Reliability::BestEffort => "best_effort",
            Reliability::SystemDefault => "system_default",
        }
    }

    fn durability_str(self) -> &'static str {
        match self.durability {
            Durability::Volatile => "volatile",
            Durability::TransientLocal => "transient_local",
            Durability::SystemDefault => "system_default",
        }
    }

    /// Writes this profile as one YAML sequence item, `indent` spaces in, as yaml-cpp does.
    pub(crate) fn write_yaml_item(&self, out: &mut String, indent: usize) {
        let pad = " ".repeat(indent);
        let time = |out: &mut String, key: &str, t: RmwTime| {
            let _ = write!(out, "\n{pad}  {key}:\n{pad}    sec: {}\n{pad}    nsec: {}", t.sec, t.nsec);
        };
        let _ = write!(out, "{pad}- history: {}\n{pad}  depth: {}", self.history_str(), self.depth);
        let _ = write!(out, "\n{pad}  reliability: {}", self.reliability_str());
        let _ = write!(out, "\n{pad}  durability: {}", self.durability_str());
        time(out, "deadline", self.deadline);
        time(out, "lifespan", self.lifespan);
        let _ = write!(out, "\n{pad}  liveliness: automatic");
        time(out, "liveliness_lease_duration", self.liveliness_lease_duration);
        let _ = write!(out, "\n{pad}  avoid_ros_namespace_conventions: false");
    }
}

/// The profiles as rosbag2's `serialize_rclcpp_qos_vector` writes them into the MCAP
/// channel's `offered_qos_profiles` (a YAML sequence, no trailing newline).
pub fn serialize_profiles(profiles: &[QosProfile]) -> String {
    if profiles.is_empty() {
        return "[]".to_owned();
    }
    let mut out = String::new();
    for (i, p) in profiles.iter().enumerate() {
        if i > 0 {
            out.push('\n');
        }
        p.write_yaml_item(&mut out, 0);
    }
    out
}

/// A profile as read back from YAML (either metadata version: names or rmw enum numbers).
#[derive(Debug, Deserialize)]
pub(crate) struct RawQos {
    history: serde_yaml::Value,
    depth: u32,
    reliability: serde_yaml::Value,
    durability: serde_yaml::Value,
    deadline: RmwTime,
    lifespan: RmwTime,
    liveliness_lease_duration: RmwTime,
}

fn policy(v: &serde_yaml::Value) -> String {
    match v {
        serde_yaml::Value::Number(n) => n.to_string(),
        serde_yaml::Value::String(s) => s.clone(),
        _ => String::new(),
    }
}

impl RawQos {
    pub(crate) fn parse(&self) -> QosProfile {
        // rmw enum numbers (metadata version < 9): 0 system default, 1 keep last / reliable /
        // transient local, 2 keep all / best effort / volatile.
        let history = match policy(&self.history).as_str() {
            "keep_last" | "1" => History::KeepLast,
            "keep_all" | "2" => History::KeepAll,
            _ => History::SystemDefault,
        };
        let reliability = match policy(&self.reliability).as_str() {
            "reliable" | "1" => Reliability::Reliable,
            "best_effort" | "2" => Reliability::BestEffort,
            _ => Reliability::SystemDefault,
        };
        let durability = match policy(&self.durability).as_str() {
            "transient_local" | "1" => Durability::TransientLocal,
            "volatile" | "2" => Durability::Volatile,
            _ => Durability::SystemDefault,
        };
        QosProfile {
            history,
            depth: self.depth,
            reliability,
            durability,
            deadline: self.deadline,
            lifespan: self.lifespan,
            liveliness_lease_duration: self.liveliness_lease_duration,
        }
    }
}

/// Parses profiles from the YAML text of a channel's `offered_qos_profiles`.
pub fn parse_profiles(yaml: &str) -> Vec<QosProfile> {
    serde_yaml::from_str::<Vec<RawQos>>(yaml).map(|v| v.iter().map(RawQos::parse).collect()).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profiles_round_trip_through_yaml() {
        let p = [QosProfile::keep_last(10, Reliability::Reliable), QosProfile::keep_last(1, Reliability::BestEffort)];
        let text = serialize_profiles(&p);
        assert!(text.starts_with("- history: keep_last\n  depth: 10\n  reliability: reliable\n"), "{text}");
        assert_eq!(parse_profiles(&text), p);
    }

    #[test]
    fn version_8_numbers_parse() {
        let text = "- history: 1\n  depth: 5\n  reliability: 2\n  durability: 2\n  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n  avoid_ros_namespace_conventions: false";
        let p = parse_profiles(text);
        assert_eq!(p[0].reliability, Reliability::BestEffort);
        assert_eq!(p[0].depth, 5);
    }
}

//! rosbag2's bag metadata: `metadata.yaml` in the version-9 layout of Jazzy and Kilted,
//! and the same map serialized into the MCAP `rosbag2` metadata record.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::Deserialize;

use crate::error::{Error, Result};
use crate::qos::{self, QosProfile, RawQos};

/// The metadata version convoy writes (rosbag2 in Jazzy and Kilted).
pub const METADATA_VERSION: u32 = 9;

/// A topic as the bag describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicMetadata {
    /// Topic name, e.g. `/robot1/odom`.
    pub name: String,
    /// Type, e.g. `nav_msgs/msg/Odometry`.
    pub type_name: String,
    /// Serialization format, `cdr`.
    pub serialization_format: String,
    /// QoS profiles the topic's publishers offered.
    pub offered_qos_profiles: Vec<QosProfile>,
    /// RIHS01 hash of the type description, or empty when unknown.
    pub type_description_hash: String,
}

/// A topic and how many messages the bag holds of it.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInformation {
    /// The topic.
    pub topic_metadata: TopicMetadata,
    /// Messages of the topic in the bag.
    pub message_count: u64,
}

/// One storage file of the bag.
#[derive(Debug, Clone, PartialEq)]
pub struct FileInformation {
    /// Path relative to the bag directory.
    pub path: String,
    /// Log time of the first message, ns since the epoch.
    pub starting_time_ns: u64,
    /// Log time of the last message minus the first, ns.
    pub duration_ns: u64,
    /// Messages in the file.
    pub message_count: u64,
}

/// The whole bag's metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMetadata {
    /// Metadata layout version.
    pub version: u32,
    /// Storage plugin, `mcap`.
    pub storage_identifier: String,
    /// Last log time minus first, ns.
    pub duration_ns: u64,
    /// First log time, ns since the epoch.
    pub starting_time_ns: u64,
    /// Messages in all files.
    pub message_count: u64,
    /// Every topic, in the order it was added.
    pub topics_with_message_count: Vec<TopicInformation>,
    /// Compression format (convoy writes none).
    pub compression_format: String,
    /// Compression mode (convoy writes none).
    pub compression_mode: String,
    /// The storage files, relative to the bag directory.
    pub relative_file_paths: Vec<String>,
    /// Per-file information.
    pub files: Vec<FileInformation>,
    /// Free-form key-value data of the recording.
    pub custom_data: BTreeMap<String, String>,
    /// The ROS distribution that recorded the bag.
    pub ros_distro: String,
}

impl Default for BagMetadata {
    fn default() -> Self {
        BagMetadata {
            version: METADATA_VERSION,
            storage_identifier: "mcap".to_owned(),
            duration_ns: 0,
            starting_time_ns: 0,
            message_count: 0,
            topics_with_message_count: Vec::new(),
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: Vec::new(),
            files: Vec::new(),
            custom_data: BTreeMap::new(),
            ros_distro: String::new(),
        }
    }
}

/// Quotes a scalar the way yaml-cpp does: plain when that reads back as the same string.
fn scalar(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars().all(|c| c.is_ascii_alphanumeric() || "_/.-".contains(c))
        && !s.starts_with(['-', '.'])
        && s.parse::<f64>().is_err()
        && !matches!(s.to_ascii_lowercase().as_str(), "true" | "false" | "yes" | "no" | "on" | "off" | "null" | "~");
    if plain {
        return s.to_owned();
    }
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 => {
                let _ = write!(out, "\\x{:02x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

impl BagMetadata {
    /// The metadata map, `indent` spaces in, as yaml-cpp's emitter lays it out.
    fn write_map(&self, out: &mut String, indent: usize) {
        let p = " ".repeat(indent);
        let _ = writeln!(out, "{p}version: {}", self.version);
        let _ = writeln!(out, "{p}storage_identifier: {}", scalar(&self.storage_identifier));
        let _ = writeln!(out, "{p}duration:\n{p}  nanoseconds: {}", self.duration_ns);
        let _ = writeln!(out, "{p}starting_time:\n{p}  nanoseconds_since_epoch: {}", self.starting_time_ns);
        let _ = writeln!(out, "{p}message_count: {}", self.message_count);
        if self.topics_with_message_count.is_empty() {
            let _ = writeln!(out, "{p}topics_with_message_count: []");
        } else {
            let _ = writeln!(out, "{p}topics_with_message_count:");
        }
        for t in &self.topics_with_message_count {
            let m = &t.topic_metadata;
            let _ = writeln!(out, "{p}  - topic_metadata:");
            let _ = writeln!(out, "{p}      name: {}", scalar(&m.name));
            let _ = writeln!(out, "{p}      type: {}", scalar(&m.type_name));
            let _ = writeln!(out, "{p}      serialization_format: {}", scalar(&m.serialization_format));
            if m.offered_qos_profiles.is_empty() {
                let _ = writeln!(out, "{p}      offered_qos_profiles: []");
            } else {
                let _ = writeln!(out, "{p}      offered_qos_profiles:");
                for q in &m.offered_qos_profiles {
                    q.write_yaml_item(out, indent + 8);
                    out.push('\n');
                }
            }
            let _ = writeln!(out, "{p}      type_description_hash: {}", scalar(&m.type_description_hash));
            let _ = writeln!(out, "{p}    message_count: {}", t.message_count);
        }
        let _ = writeln!(out, "{p}compression_format: {}", scalar(&self.compression_format));
        let _ = writeln!(out, "{p}compression_mode: {}", scalar(&self.compression_mode));
        if self.relative_file_paths.is_empty() {
            let _ = writeln!(out, "{p}relative_file_paths: []");
        } else {
            let _ = writeln!(out, "{p}relative_file_paths:");
        }
        for f in &self.relative_file_paths {
            let _ = writeln!(out, "{p}  - {}", scalar(f));
        }
        if self.files.is_empty() {
            let _ = writeln!(out, "{p}files: []");
        } else {
            let _ = writeln!(out, "{p}files:");
        }
        for f in &self.files {
            let _ = writeln!(out, "{p}  - path: {}", scalar(&f.path));
            let _ = writeln!(out, "{p}    starting_time:\n{p}      nanoseconds_since_epoch: {}", f.starting_time_ns);
            let _ = writeln!(out, "{p}    duration:\n{p}      nanoseconds: {}", f.duration_ns);
            let _ = writeln!(out, "{p}    message_count: {}", f.message_count);
        }
        if self.custom_data.is_empty() {
            let _ = writeln!(out, "{p}custom_data: ~");
        } else {
            let _ = writeln!(out, "{p}custom_data:");
            for (k, v) in &self.custom_data {
                let _ = writeln!(out, "{p}  {}: {}", scalar(k), scalar(v));
            }
        }
        let _ = writeln!(out, "{p}ros_distro: {}", scalar(&self.ros_distro));
    }

    /// The text of `metadata.yaml`.
    pub fn to_yaml(&self) -> String {
        let mut out = String::from("rosbag2_bagfile_information:\n");
        self.write_map(&mut out, 2);
        out
    }

    /// The map alone, as the MCAP `rosbag2` record's `serialized_metadata` holds it.
    pub fn to_serialized(&self) -> String {
        let mut out = String::new();
        self.write_map(&mut out, 0);
        out
    }

    /// Parses `metadata.yaml` text (versions 4 to 9).
    pub fn from_yaml(text: &str, path: &Path) -> Result<Self> {
        let bad = |reason: String| Error::BadMetadata { path: path.to_owned(), reason };
        let file: RawFile = serde_yaml::from_str(text).map_err(|e| bad(e.to_string()))?;
        let raw = file.rosbag2_bagfile_information;
        let topics = raw
            .topics_with_message_count
            .into_iter()
            .map(|t| TopicInformation {
                message_count: t.message_count,
                topic_metadata: TopicMetadata {
                    name: t.topic_metadata.name,
                    type_name: t.topic_metadata.type_name,
                    serialization_format: t.topic_metadata.serialization_format,
                    offered_qos_profiles: match t.topic_metadata.offered_qos_profiles {
                        RawProfiles::Text(s) => qos::parse_profiles(&s),
                        RawProfiles::List(l) => l.iter().map(RawQos::parse).collect(),
                    },
                    type_description_hash: t.topic_metadata.type_description_hash,
                },
            })
            .collect();
        Ok(BagMetadata {
            version: raw.version,
            storage_identifier: raw.storage_identifier,
            duration_ns: raw.duration.nanoseconds,
            starting_time_ns: raw.starting_time.nanoseconds_since_epoch,
            message_count: raw.message_count,
            topics_with_message_count: topics,
            compression_format: raw.compression_format,
            compression_mode: raw.compression_mode,
            relative_file_paths: raw.relative_file_paths,
            files: raw
                .files
                .into_iter()
                .map(|f| FileInformation {
                    path: f.path,
                    starting_time_ns: f.starting_time.nanoseconds_since_epoch,
                    duration_ns: f.duration.nanoseconds,
                    message_count: f.message_count,
                })
                .collect(),
            custom_data: raw.custom_data.unwrap_or_default(),
            ros_distro: raw.ros_distro,
        })
    }

    /// The topic of the given name.
    pub fn topic(&self, name: &str) -> Option<&TopicInformation> {
        self.topics_with_message_count.iter().find(|t| t.topic_metadata.name == name)
    }
}

#[derive(Deserialize)]
struct RawFile {
    rosbag2_bagfile_information: RawMetadata,
}

#[derive(Deserialize)]
struct RawMetadata {
    version: u32,
    storage_identifier: String,
    duration: RawDuration,
    starting_time: RawStart,
    message_count: u64,
    #[serde(default)]
    topics_with_message_count: Vec<RawTopicInfo>,
    #[serde(default)]
    compression_format: String,
    #[serde(default)]
    compression_mode: String,
    #[serde(default)]
    relative_file_paths: Vec<String>,
    #[serde(default)]
    files: Vec<RawFileInfo>,
    #[serde(default)]
    custom_data: Option<BTreeMap<String, String>>,
    #[serde(default)]
    ros_distro: String,
}

#[derive(Deserialize)]
struct RawDuration {
    nanoseconds: u64,
}

#[derive(Deserialize)]
struct RawStart {
    nanoseconds_since_epoch: u64,
}

#[derive(Deserialize)]
struct RawTopicInfo {
    topic_metadata: RawTopic,
    message_count: u64,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawProfiles {
    Text(String),
    List(Vec<RawQos>),
}

impl Default for RawProfiles {
    fn default() -> Self {
        RawProfiles::List(Vec::new())
    }
}

#[derive(Deserialize)]
struct RawTopic {
    name: String,
    #[serde(rename = "type")]
    type_name: String,
    serialization_format: String,
    #[serde(default)]
    offered_qos_profiles: RawProfiles,
    #[serde(default)]
    type_description_hash: String,
}

#[derive(Deserialize)]
struct RawFileInfo {
    path: String,
    starting_time: RawStart,
    duration: RawDuration,
    message_count: u64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qos::Reliability;

    fn sample() -> BagMetadata {
        BagMetadata {
            duration_ns: 2_000_000_000,
            starting_time_ns: 1_765_000_000_123_456_789,
            message_count: 3,
            topics_with_message_count: vec![TopicInformation {
                topic_metadata: TopicMetadata {
                    name: "/robot1/odom".into(),
                    type_name: "nav_msgs/msg/Odometry".into(),
                    serialization_format: "cdr".into(),
                    offered_qos_profiles: vec![QosProfile::keep_last(10, Reliability::Reliable)],
                    type_description_hash: "RIHS01_00".into(),
                },
                message_count: 3,
            }],
            relative_file_paths: vec!["run_0.mcap".into()],
            files: vec![FileInformation {
                path: "run_0.mcap".into(),
                starting_time_ns: 1_765_000_000_123_456_789,
                duration_ns: 2_000_000_000,
                message_count: 3,
            }],
            ros_distro: "jazzy".into(),
            ..BagMetadata::default()
        }
    }

    #[test]
    fn yaml_round_trips() {
        let m = sample();
        let text = m.to_yaml();
        assert!(text.contains("\n  version: 9\n  storage_identifier: mcap\n"), "{text}");
        assert!(text.contains("        offered_qos_profiles:\n          - history: keep_last\n"), "{text}");
        assert_eq!(BagMetadata::from_yaml(&text, Path::new("metadata.yaml")).expect("parses"), m);
    }

    #[test]
    fn strings_that_are_not_plain_are_quoted() {
        assert_eq!(scalar(""), "\"\"");
        assert_eq!(scalar("/robot0/odom"), "/robot0/odom");
        assert_eq!(scalar("10"), "\"10\"");
        assert_eq!(scalar("a: b"), "\"a: b\"");
    }

    #[test]
    fn not_metadata_is_a_clear_error() {
        let err = BagMetadata::from_yaml("hello: 1", Path::new("x/metadata.yaml")).expect_err("not metadata");
        assert!(err.to_string().contains("x/metadata.yaml"), "{err}");
    }
}

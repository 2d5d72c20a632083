//! rosbag2 bags in MCAP storage, as `ros2 bag record` writes them in Jazzy and Kilted.
//!
//! - [`writer`]: an MCAP file over any `Write + Seek` ([`McapFileWriter`]) and a bag
//!   directory with split files and `metadata.yaml` ([`BagWriter`]);
//! - [`reader`]: a damage-tolerant scan of MCAP files, [`Bag`] for reading, [`reindex`];
//! - [`metadata`]: `metadata.yaml` (version 9) and the `rosbag2` MCAP metadata record;
//! - [`msgdef`]: the message definitions convoy carries, their full text and type hashes;
//! - [`qos`]: offered QoS profiles; [`info`]: what `ros2 bag info` prints;
//! - [`cache`]: the snapshot buffer of `convoy record --snapshot-mode`.
//!
//! The crate moves bytes: messages are CDR payloads that the caller serializes.
//!
//! ```
//! use std::io::Cursor;
//! use convoy_bag::{McapFileWriter, WriterOptions, TopicSpec, BagMetadata, QosProfile, Reliability};
//!
//! let spec = TopicSpec {
//!     name: "/robot0/cmd_vel".into(),
//!     type_name: "geometry_msgs/msg/Twist".into(),
//!     offered_qos_profiles: vec![QosProfile::keep_last(10, Reliability::Reliable)],
//! };
//! let mut file = McapFileWriter::new(Cursor::new(Vec::new()), "memory", &WriterOptions::default())?;
//! let topic = file.add_topic(&spec.to_metadata()?)?;
//! file.write(topic, 1_000, 900, &[0, 1, 0, 0, 0, 0, 0, 0])?;
//! let bytes = file.finish(&BagMetadata::default())?.into_inner();
//! let contents = convoy_bag::reader::scan_bytes(&bytes, "memory".as_ref())?;
//! assert_eq!(contents.messages.len(), 1);
//! assert!(contents.finished);
//! # Ok::<(), convoy_bag::Error>(())
//! ```
#![deny(missing_docs)]

pub mod cache;
pub mod error;
pub mod info;
pub mod metadata;
pub mod msgdef;
pub mod qos;
pub mod reader;
pub mod storage;
pub mod writer;

pub use error::{Error, Result};
pub use metadata::{BagMetadata, FileInformation, TopicInformation, TopicMetadata};
pub use qos::{Durability, History, QosProfile, Reliability, RmwTime};
pub use reader::{reindex, Bag, BagMessage, MessageRef};
pub use storage::StorageConfig;
pub use writer::{BagWriter, McapFileWriter, TopicId, TopicSpec, WriterOptions};

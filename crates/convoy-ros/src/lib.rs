//! The ROS 2 glue of convoy, on ros2-client's DDS backend: the context
//! (domain and network confinement from the ROS environment variables), the
//! QoS profiles, the topic and node names, time stamps, the message types
//! that mirror `msgs/` field by field with their conversions to the core's
//! types, and the follower's ROS parameters.
//!
//! The core stays free of all of it; the nodes in the `convoy` binary join
//! the two.
//!
//! ```
//! use convoy_core::{Command, Pose};
//! use convoy_ros::{msg, names};
//!
//! let twist = msg::Twist::from_command(Command::new(0.5, -0.2));
//! assert_eq!(twist.to_command()?, Command::new(0.5, -0.2));
//! let odom = msg::Odometry::from_state(3, &Pose::new(1.0, 2.0, 0.3), Command::STOP, msg::Time::from_nanos(1));
//! assert_eq!(odom.child_frame_id, "robot3/base_link");
//! assert_eq!(names::odom_topic(3), "/robot3/odom");
//! # Ok::<(), convoy_ros::RosError>(())
//! ```

#![deny(missing_docs)]

pub mod args;
pub mod cdr;
pub mod env;
pub mod msg;
pub use convoy_names as names;
pub mod params;
pub mod qos;
pub mod security;

use thiserror::Error;

pub use env::{DiscoveryRange, IdPlacement, NetworkSnapshot, RosEnv, LOOPBACK_ANNOUNCED_IDS};

/// The DDS participant that wrote a sample: the GUID prefix of its writer
/// (the first 12 bytes of the writer's GUID), as a number. Samples of one
/// participant come from one process and so were stamped on one clock.
pub fn writer_participant(info: &ros2_client::MessageInfo) -> u128 {
    let mut bytes = [0u8; 16];
    bytes[..12].copy_from_slice(&info.publisher_gid().as_bytes()[..12]);
    u128::from_be_bytes(bytes)
}

/// A participant of [`writer_participant`] as its GUID prefix is written:
/// 24 hexadecimal digits.
pub fn participant_hex(participant: u128) -> String {
    format!("{:024x}", participant >> 32)
}

/// What the ROS layer can refuse.
#[derive(Debug, Error)]
pub enum RosError {
    /// An environment variable has a value we cannot use.
    #[error("environment variable {var}={value:?} is invalid: allowed {allowed}")]
    Env {
        /// The variable.
        var: &'static str,
        /// Its value.
        value: String,
        /// What is allowed.
        allowed: std::borrow::Cow<'static, str>,
    },
    /// ros2-client or RustDDS refused to create something.
    #[error("cannot create {what}: {reason}")]
    Create {
        /// What.
        what: String,
        /// Why.
        reason: String,
    },
    /// Every participant id RustDDS numbers on this host is taken in this domain.
    #[error(
        "cannot create a DDS participant on ROS_DOMAIN_ID {domain_id}: all {limit} participant ids RustDDS numbers \
         on one host (0-{last}, RTPS's well-known discovery ports) are taken by other participants of this domain. \
         Stop some of them (tools, recorders, other convoys), use another ROS_DOMAIN_ID, or spread the convoy over \
         hosts (convoy launch --nodes on each; docs/across-machines.md)",
        last = limit - 1
    )]
    NoParticipantId {
        /// The domain.
        domain_id: u16,
        /// How many ids there are ([`crate::env::PARTICIPANT_IDS`]).
        limit: u16,
    },
    /// A message carried a value that must never reach a robot's state.
    #[error("{topic_field} is not finite ({value})")]
    NonFinite {
        /// Which field.
        topic_field: &'static str,
        /// Its value.
        value: f64,
    },
    /// DDS Security refused, or its files are missing (the message names them).
    #[error("security: {0}")]
    Security(String),
    /// A command-line ROS argument is malformed or unknown.
    #[error("--ros-args: {0}")]
    RosArgs(String),
    /// A payload that is not the CDR of the expected message.
    #[error("CDR: {0}")]
    Cdr(String),
    /// A parameter value is refused.
    #[error("parameter {name}: {reason}")]
    Parameter {
        /// The parameter.
        name: String,
        /// Why.
        reason: String,
    },
}

/// The ROS layer's result type.
pub type Result<T, E = RosError> = std::result::Result<T, E>;

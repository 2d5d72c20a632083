//! QoS profiles.
//!
//! Commands and odometry are published reliable, volatile, keep-last 10: the
//! profile rclpy and `ros2 topic` subscribe with by default, so any ROS 2
//! tool can subscribe without a QoS mismatch. Convoy's own nodes subscribe
//! best effort ([`control_subscription`]), which matches any writer. A
//! follower discards odometry older than its staleness timeout and the plant
//! stops a robot whose command is old, so a lost sample costs one step.

use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::QosProfile;
use std::time::Duration;

/// `cmd_vel` and `odom`.
pub fn control() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(10)))
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// What convoy's own nodes subscribe to `cmd_vel` and `odom` with: best
/// effort, keep-last 10. A best-effort reader matches reliable and
/// best-effort writers alike, and it sends no acknowledgements, so a
/// follower's CPU goes to control rather than to the reliability protocol;
/// a lost sample is not worth resending when the next one is 10 ms away.
pub fn control_subscription() -> QosProfile {
    QosProfile::subscription_default().history(History::KeepLast { depth: 10 })
}

/// `/clock`: best effort, latest only, as rosgraph's clock publishers use.
pub fn clock() -> QosProfile {
    QosProfile::subscription_default().history(History::KeepLast { depth: 1 })
}

/// Services (the plant's reset).
pub fn service() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// What `convoy record` subscribes with: reliable (so that a recording holds
/// every sample a reliable publisher sent), keep-last 100 to ride out a slow
/// disk. Best-effort topics (`/clock`) use [`clock`].
pub fn recorder() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(100)))
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 100 })
}

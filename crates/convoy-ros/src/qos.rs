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

/// The variable that overrides [`control_subscription`], for experiments:
/// `best_effort:DEPTH` or `reliable:DEPTH` (DEPTH 1 to 1000).
pub const CONTROL_QOS_ENV: &str = "CONVOY_CONTROL_QOS";

/// [`control_subscription`], or what `spec` (the value of
/// [`CONTROL_QOS_ENV`]) asks for instead.
pub fn control_subscription_from(spec: Option<&str>) -> crate::Result<QosProfile> {
    let Some(spec) = spec.map(str::trim).filter(|s| !s.is_empty()) else { return Ok(control_subscription()) };
    let bad = || crate::RosError::Env {
        var: CONTROL_QOS_ENV,
        value: spec.to_owned(),
        allowed: "best_effort:DEPTH or reliable:DEPTH, DEPTH from 1 to 1000".into(),
    };
    let (kind, depth) = spec.split_once(':').ok_or_else(bad)?;
    let depth: usize = depth.parse().ok().filter(|d| (1..=1000).contains(d)).ok_or_else(bad)?;
    let base = QosProfile::subscription_default().durability(Durability::Volatile).history(History::KeepLast { depth });
    match kind {
        "best_effort" => Ok(base),
        "reliable" => Ok(base.reliability_reliable(WhenFull::Wait(Duration::from_millis(10)))),
        _ => Err(bad()),
    }
}

/// `cmd_vel_stamped`, the benchmark's echo of each computed command: best
/// effort, keep-last 10. Only `convoy bench`'s probe reads it, best effort;
/// a reliable writer whose readers never acknowledge keeps RustDDS's fast
/// heartbeat (10 a second) for good, which production has no reason to pay
/// for a topic it does not publish.
pub fn echo() -> QosProfile {
    QosProfile::subscription_default().history(History::KeepLast { depth: 10 })
}

/// `/clock`: best effort, latest only, as rosgraph's clock publishers use.
pub fn clock() -> QosProfile {
    QosProfile::subscription_default().history(History::KeepLast { depth: 1 })
}

/// `/tf`: reliable, keep-last 100, volatile, as tf2_ros's broadcasters offer it.
pub fn tf() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(10)))
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 100 })
}

/// `/diagnostics`: reliable, keep-last 10, volatile (ROS's default profile).
pub fn diagnostics() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(10)))
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_control_qos_override_parses_or_names_the_variable() {
        assert!(control_subscription_from(None).is_ok());
        assert!(control_subscription_from(Some("reliable:100")).is_ok());
        assert!(control_subscription_from(Some("best_effort:1")).is_ok());
        for bad in ["reliable", "fast:10", "reliable:0", "best_effort:x"] {
            let err = control_subscription_from(Some(bad)).expect_err(bad).to_string();
            assert!(err.contains(CONTROL_QOS_ENV), "{err}");
        }
    }
}

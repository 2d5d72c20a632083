//! The ROS 2 message types convoy puts on the wire, mirroring the `.msg`
//! files in `msgs/` field by field (CDR serialises fields in order), and
//! their conversions to and from the core's types.

use crate::{names, Result, RosError};
use convoy_core::{Command, Pose};
use ros2_client::Message;
use serde::de::{Error as _, SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second, below 1e9.
    pub nanosec: u32,
}

impl Time {
    /// From nanoseconds since the epoch.
    pub fn from_nanos(nanos: i64) -> Self {
        Self { sec: nanos.div_euclid(1_000_000_000) as i32, nanosec: nanos.rem_euclid(1_000_000_000) as u32 }
    }

    /// Nanoseconds since the epoch.
    pub fn to_nanos(&self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }

    /// Seconds since the epoch.
    pub fn to_secs(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// When the data was taken.
    pub stamp: Time,
    /// The frame it is in.
    pub frame_id: String,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Point`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }
    }
}

impl Quaternion {
    /// A rotation about z by `yaw_rad`.
    pub fn from_yaw(yaw_rad: f64) -> Self {
        let (s, c) = (0.5 * yaw_rad).sin_cos();
        Self { x: 0.0, y: 0.0, z: s, w: c }
    }

    /// The rotation's yaw, radians in (−π, π].
    pub fn yaw_rad(&self) -> f64 {
        let siny = 2.0 * (self.w * self.z + self.x * self.y);
        let cosy = 1.0 - 2.0 * (self.y * self.y + self.z * self.z);
        siny.atan2(cosy)
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseMsg {
    /// Position.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity, m/s, in the body frame.
    pub linear: Vector3,
    /// Angular velocity, rad/s, in the body frame.
    pub angular: Vector3,
}

impl Message for Twist {}

impl Twist {
    /// A unicycle command: v along body x, ω about body z.
    pub fn from_command(c: Command) -> Self {
        Self {
            linear: Vector3 { x: c.v_mps, ..Default::default() },
            angular: Vector3 { z: c.omega_radps, ..Default::default() },
        }
    }

    /// The planar command as sent, non-finite values included (the plant
    /// refuses and counts those); a non-finite value in a field the plant
    /// does not use makes the command non-finite too.
    pub fn to_raw_command(&self) -> Command {
        match self.to_command() {
            Ok(c) => c,
            Err(_) => Command::new(f64::NAN, f64::NAN),
        }
    }

    /// The unicycle command it carries; every field must be finite, since a
    /// NaN must never reach a robot's state. A unicycle ignores the other axes.
    pub fn to_command(&self) -> Result<Command> {
        for (field, v) in [
            ("cmd_vel.linear.x", self.linear.x),
            ("cmd_vel.linear.y", self.linear.y),
            ("cmd_vel.linear.z", self.linear.z),
            ("cmd_vel.angular.x", self.angular.x),
            ("cmd_vel.angular.y", self.angular.y),
            ("cmd_vel.angular.z", self.angular.z),
        ] {
            if !v.is_finite() {
                return Err(RosError::NonFinite { topic_field: field, value: v });
            }
        }
        Ok(Command::new(self.linear.x, self.angular.z))
    }
}

/// `geometry_msgs/msg/TwistStamped`: a follower's command stamped with the
/// odometry sample it was computed from (the benchmark's latency probe).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistStamped {
    /// The stamp of the odometry sample the command answers.
    pub header: Header,
    /// The command.
    pub twist: Twist,
}

impl Message for TwistStamped {}

/// A row-major 6×6 covariance: `float64[36]`, a fixed-size CDR array (no length).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Covariance(pub [f64; 36]);

impl Default for Covariance {
    fn default() -> Self {
        Self([0.0; 36])
    }
}

impl Serialize for Covariance {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(36)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for Covariance {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Covariance;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("36 float64")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<Covariance, A::Error> {
                let mut out = [0.0; 36];
                for (i, slot) in out.iter_mut().enumerate() {
                    *slot = seq.next_element()?.ok_or_else(|| A::Error::invalid_length(i, &self))?;
                }
                Ok(Covariance(out))
            }
        }
        d.deserialize_tuple(36, V)
    }
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: PoseMsg,
    /// Its covariance (x, y, z, roll, pitch, yaw).
    pub covariance: Covariance,
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Its covariance.
    pub covariance: Covariance,
}

/// `nav_msgs/msg/Odometry`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Stamp and `odom` frame.
    pub header: Header,
    /// `robotI/base_link`.
    pub child_frame_id: String,
    /// The pose in `odom`.
    pub pose: PoseWithCovariance,
    /// The velocity in the body frame.
    pub twist: TwistWithCovariance,
}

impl Message for Odometry {}

/// What a follower reads from an odometry message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdomState {
    /// When, nanoseconds.
    pub stamp_nanos: i64,
    /// The pose (yaw wrapped to (−π, π]).
    pub pose: Pose,
    /// The velocity.
    pub twist: Command,
}

impl Odometry {
    /// The odometry of robot `i` at `pose` moving with `twist`.
    pub fn from_state(i: usize, pose: &Pose, twist: Command, stamp: Time) -> Self {
        Self {
            header: Header { stamp, frame_id: crate::names::ODOM_FRAME.into() },
            child_frame_id: crate::names::base_frame(i),
            pose: PoseWithCovariance {
                pose: PoseMsg {
                    position: Point { x: pose.x_m, y: pose.y_m, z: 0.0 },
                    orientation: Quaternion::from_yaw(pose.theta_rad),
                },
                covariance: Covariance::default(),
            },
            twist: TwistWithCovariance { twist: Twist::from_command(twist), covariance: Covariance::default() },
        }
    }

    /// The sample a follower's loop takes: the planar state, or, when any
    /// field is non-finite, a sample the loop refuses and counts itself.
    pub fn to_sample(&self) -> convoy_core::OdomSample {
        match self.to_state() {
            Ok(s) => convoy_core::OdomSample { stamp_nanos: s.stamp_nanos, pose: s.pose, twist: s.twist },
            Err(_) => convoy_core::OdomSample {
                stamp_nanos: self.header.stamp.to_nanos(),
                pose: Pose::new(f64::NAN, f64::NAN, f64::NAN),
                twist: Command::STOP,
            },
        }
    }

    /// The planar state it carries; refuses any non-finite field that would
    /// reach a robot's state.
    pub fn to_state(&self) -> Result<OdomState> {
        let p = &self.pose.pose;
        let q = &p.orientation;
        for (field, v) in [
            ("odom.pose.position.x", p.position.x),
            ("odom.pose.position.y", p.position.y),
            ("odom.pose.orientation.x", q.x),
            ("odom.pose.orientation.y", q.y),
            ("odom.pose.orientation.z", q.z),
            ("odom.pose.orientation.w", q.w),
        ] {
            if !v.is_finite() {
                return Err(RosError::NonFinite { topic_field: field, value: v });
            }
        }
        let twist = self.twist.twist.to_command().map_err(|e| match e {
            RosError::NonFinite { value, .. } => RosError::NonFinite { topic_field: "odom.twist.twist", value },
            other => other,
        })?;
        Ok(OdomState {
            stamp_nanos: self.header.stamp.to_nanos(),
            pose: Pose::new(p.position.x, p.position.y, q.yaw_rad()),
            twist,
        })
    }
}

/// `rosgraph_msgs/msg/Clock`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    /// The simulated time.
    pub clock: Time,
}

impl Message for Clock {}

/// `geometry_msgs/msg/Transform`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation, metres.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// The parent frame and the time.
    pub header: Header,
    /// The frame the transform points to.
    pub child_frame_id: String,
    /// The child frame's pose in the parent frame.
    pub transform: Transform,
}

impl TransformStamped {
    /// Robot `i`'s body frame in the odometry frame, as a diff-drive base
    /// driver broadcasts it.
    pub fn robot(i: usize, pose: &Pose, stamp: Time) -> Self {
        Self {
            header: Header { stamp, frame_id: names::ODOM_FRAME.into() },
            child_frame_id: names::base_frame(i),
            transform: Transform {
                translation: Vector3 { x: pose.x_m, y: pose.y_m, z: 0.0 },
                rotation: Quaternion::from_yaw(pose.theta_rad),
            },
        }
    }
}

/// `tf2_msgs/msg/TFMessage`: what `/tf` carries.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

impl Message for TfMessage {}

/// `diagnostic_msgs/msg/KeyValue`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct KeyValue {
    /// What the value is.
    pub key: String,
    /// The value, as text.
    pub value: String,
}

/// `diagnostic_msgs/msg/DiagnosticStatus`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// [`DiagnosticStatus::OK`], `WARN`, `ERROR` or `STALE`.
    pub level: u8,
    /// What is reported on, `node: part` as diagnostic_updater names it.
    pub name: String,
    /// A one-line summary.
    pub message: String,
    /// The hardware it is about (the robot).
    pub hardware_id: String,
    /// The details.
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    /// All is well.
    pub const OK: u8 = 0;
    /// Something needs attention.
    pub const WARN: u8 = 1;
    /// Not working.
    pub const ERROR: u8 = 2;
    /// No news.
    pub const STALE: u8 = 3;
}

/// `diagnostic_msgs/msg/DiagnosticArray`: what `/diagnostics` carries.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticArray {
    /// When.
    pub header: Header,
    /// One status per part reported on.
    pub status: Vec<DiagnosticStatus>,
}

impl Message for DiagnosticArray {}

/// `std_srvs/srv/Empty` request (ROS gives an empty structure one byte).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EmptyRequest {
    /// Padding that every empty ROS 2 structure carries.
    pub structure_needs_at_least_one_member: u8,
}

impl Message for EmptyRequest {}

/// `std_srvs/srv/Empty` response.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EmptyResponse {
    /// Padding that every empty ROS 2 structure carries.
    pub structure_needs_at_least_one_member: u8,
}

impl Message for EmptyResponse {}

/// The response of rosbag2_interfaces' `IsPaused`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct IsPausedResponse {
    /// Whether recording (or playback) is paused.
    pub paused: bool,
}

impl Message for IsPausedResponse {}

/// The response of rosbag2_interfaces' `Snapshot` and `PlayNext`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SuccessResponse {
    /// Whether it was done (a snapshot needs snapshot mode; play-next a paused player).
    pub success: bool,
}

impl Message for SuccessResponse {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_round_trips() {
        for k in -30..30 {
            let yaw = 0.1 * f64::from(k);
            let back = Quaternion::from_yaw(yaw).yaw_rad();
            assert!(convoy_core::wrap_to_pi(back - yaw).abs() < 1e-12);
        }
    }

    #[test]
    fn time_splits_seconds() {
        let t = Time::from_nanos(-1);
        assert_eq!((t.sec, t.nanosec), (-1, 999_999_999));
        assert_eq!(Time::from_nanos(1_500_000_000).to_secs(), 1.5);
        assert_eq!(Time::from_nanos(123_456_789_012).to_nanos(), 123_456_789_012);
    }

    #[test]
    fn non_finite_commands_are_refused() {
        let mut t = Twist::from_command(Command::new(1.0, 0.0));
        t.angular.z = f64::NAN;
        assert!(matches!(t.to_command(), Err(RosError::NonFinite { topic_field: "cmd_vel.angular.z", .. })));
        let mut o = Odometry::from_state(1, &Pose::default(), Command::STOP, Time::default());
        o.pose.pose.position.y = f64::INFINITY;
        assert!(o.to_state().is_err());
    }

    #[test]
    fn odometry_carries_the_state() {
        let o = Odometry::from_state(2, &Pose::new(1.0, -2.0, 7.0), Command::new(0.5, 0.1), Time::from_nanos(42));
        let s = o.to_state().expect("finite");
        assert_eq!(s.stamp_nanos, 42);
        assert!((s.pose.theta_rad - convoy_core::wrap_to_pi(7.0)).abs() < 1e-12);
        assert_eq!(s.twist, Command::new(0.5, 0.1));
        assert_eq!(o.header.frame_id, "odom");
    }
}

//! Stage one: the launch file exactly as written, as plain serde structs with
//! no side effects. Unknown keys are refused here; ranges are checked in
//! [`crate::validate`].

use serde::Deserialize;

/// A launch file, as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawConfig {
    /// A short name for the run.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: Option<String>,
    /// How long to run, seconds.
    pub duration_secs: f64,
    /// Plant step and odometry rate, Hz.
    pub rate_hz: f64,
    /// Robots in the convoy, leader included.
    pub robots: i64,
    /// d, metres.
    pub spacing_m: f64,
    /// Seeds the noise.
    #[serde(default)]
    pub seed: Option<u64>,
    /// Metrics ignore samples before this, seconds.
    #[serde(default)]
    pub transient_secs: Option<f64>,
    /// `convoy launch`: restart a node that dies instead of stopping the run.
    #[serde(default)]
    pub respawn: Option<bool>,
    /// `convoy launch`: wait this long before a restart, seconds.
    #[serde(default)]
    pub respawn_delay_secs: Option<f64>,
    /// R₀'s initial pose.
    pub initial: RawPose,
    /// How R₀ moves.
    pub leader: RawLeader,
    /// How the followers steer.
    pub followers: RawFollowers,
    /// The network between the plant and the followers; absent: perfect.
    #[serde(default)]
    pub network: Option<RawNetwork>,
}

/// How jitter is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RawJitter {
    /// Normal; `jitter_secs` is its standard deviation.
    Normal,
    /// Uniform; `jitter_secs` is its half-width.
    Uniform,
}

/// Gilbert-Elliott loss bursts.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBurst {
    /// Good → bad probability per sample.
    pub enter: f64,
    /// Bad → good probability per sample.
    pub leave: f64,
    /// Loss probability in the bad state.
    pub loss: f64,
}

/// The network model, shared by every follower, with per-robot overrides.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawNetwork {
    /// Fixed one-way delay, seconds.
    #[serde(default)]
    pub latency_secs: Option<f64>,
    /// Jitter's size, seconds.
    #[serde(default)]
    pub jitter_secs: Option<f64>,
    /// Jitter's distribution.
    #[serde(default)]
    pub jitter: Option<RawJitter>,
    /// Independent loss probability per sample.
    #[serde(default)]
    pub loss: Option<f64>,
    /// Loss bursts on top.
    #[serde(default)]
    pub burst: Option<RawBurst>,
    /// Samples reach the followers at this rate, Hz.
    #[serde(default)]
    pub odom_rate_hz: Option<f64>,
    /// Per-follower changes.
    #[serde(default)]
    pub overrides: Vec<RawNetworkOverride>,
}

/// One follower's network, key by key over the shared one, plus its clock.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawNetworkOverride {
    /// Which follower, 1 to robots − 1.
    pub robot: i64,
    /// Its fixed delay, seconds.
    #[serde(default)]
    pub latency_secs: Option<f64>,
    /// Its jitter, seconds.
    #[serde(default)]
    pub jitter_secs: Option<f64>,
    /// Its jitter's distribution.
    #[serde(default)]
    pub jitter: Option<RawJitter>,
    /// Its loss probability.
    #[serde(default)]
    pub loss: Option<f64>,
    /// Its bursts.
    #[serde(default)]
    pub burst: Option<RawBurst>,
    /// Its odometry rate, Hz.
    #[serde(default)]
    pub odom_rate_hz: Option<f64>,
    /// Its clock's offset from the plant's, seconds.
    #[serde(default)]
    pub clock_offset_secs: Option<f64>,
    /// Its clock's drift against the plant's, ppm.
    #[serde(default)]
    pub clock_drift_ppm: Option<f64>,
}

/// A pose.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPose {
    /// x, metres.
    pub x_m: f64,
    /// y, metres.
    pub y_m: f64,
    /// θ, radians.
    pub theta_rad: f64,
}

/// The trajectories a leader can follow.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RawTrajectory {
    /// Constant v, ω.
    Circle,
    /// θ(t) = A sin(2πt/T).
    Sinusoid,
    /// Decaying or growing curvature.
    Spiral,
    /// Lines and arcs.
    Segments,
    /// Driven from outside on /robot0/cmd_vel.
    External,
}

/// The leader, with the keys of every trajectory; which apply is checked in
/// validation so the error can say which trajectory a key belongs to.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLeader {
    /// Which trajectory.
    pub trajectory: RawTrajectory,
    /// Speed, m/s (all scripted trajectories).
    #[serde(default)]
    pub v_mps: Option<f64>,
    /// Circle: turn rate, rad/s.
    #[serde(default)]
    pub omega_radps: Option<f64>,
    /// Sinusoid: amplitude, radians.
    #[serde(default)]
    pub amplitude_rad: Option<f64>,
    /// Sinusoid: period, seconds.
    #[serde(default)]
    pub period_secs: Option<f64>,
    /// Spiral: initial curvature, 1/m.
    #[serde(default)]
    pub curvature_per_m: Option<f64>,
    /// Spiral: exponential rate of the curvature, 1/s.
    #[serde(default)]
    pub curvature_rate_per_s: Option<f64>,
    /// Segments: the path.
    #[serde(default)]
    pub segments: Option<Vec<RawSegment>>,
    /// The leader robot's limits.
    #[serde(default)]
    pub limits: Option<RawLimits>,
    /// How fast it travels its path (default: v_mps throughout).
    #[serde(default)]
    pub speed_profile: Option<RawSpeedProfile>,
}

/// Speed profiles by their launch-file names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RawProfileKind {
    /// v_mps throughout.
    Constant,
    /// v_mps + A sin(2πt/T).
    Sine,
    /// Ramps to each step's speed at its time.
    Steps,
}

/// A leader's speed profile, with the keys of every kind.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpeedProfile {
    /// Which kind.
    pub profile: RawProfileKind,
    /// Sine: A, m/s.
    #[serde(default)]
    pub amplitude_mps: Option<f64>,
    /// Sine: T, seconds.
    #[serde(default)]
    pub period_secs: Option<f64>,
    /// Steps: the ramps' |dv/dt|, m/s².
    #[serde(default)]
    pub accel_mps2: Option<f64>,
    /// Steps: the changes.
    #[serde(default)]
    pub steps: Option<Vec<RawSpeedStep>>,
}

/// One change of speed.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpeedStep {
    /// When, seconds.
    pub t_secs: f64,
    /// To what speed, m/s.
    pub v_mps: f64,
}

/// One piece of a path: `{line_m: L}` or `{arc_radius_m: R, arc_angle_rad: φ}`.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSegment {
    /// A line of this length, metres.
    #[serde(default)]
    pub line_m: Option<f64>,
    /// An arc of this radius, metres.
    #[serde(default)]
    pub arc_radius_m: Option<f64>,
    /// The arc's turn, radians, positive to the left.
    #[serde(default)]
    pub arc_angle_rad: Option<f64>,
}

/// Guidance laws by their launch-file names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RawLaw {
    /// (21), (22), (37).
    VelocityPursuit,
    /// (26), (51).
    DeviatedPursuit,
    /// (29), (32), (61).
    ProportionalNavigation,
}

/// Spacing policies by their launch-file names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RawSpacingPolicy {
    /// Keep d (the paper's).
    ConstantDistance,
    /// Keep d + h·v.
    TimeHeadway,
}

/// Information topologies by their launch-file names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RawTopology {
    /// Hear the predecessor only (the paper's).
    Predecessor,
    /// Hear the convoy leader's speed too.
    LeaderPredecessor,
}

/// Feedback gains.
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawGains {
    /// k_θ, 1/s.
    #[serde(default)]
    pub k_theta_per_s: Option<f64>,
    /// k_r, 1/s.
    #[serde(default)]
    pub k_r_per_s: Option<f64>,
}

/// The kinds of line-of-sight noise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RawLosNoise {
    /// None.
    None,
    /// White Gaussian.
    Random,
    /// n = factor · σ.
    Proportional,
}

/// Sensor noise.
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawNoise {
    /// Which line-of-sight noise.
    #[serde(default)]
    pub los: Option<RawLosNoise>,
    /// Random: its standard deviation, radians.
    #[serde(default)]
    pub los_std_rad: Option<f64>,
    /// Proportional: its factor.
    #[serde(default)]
    pub los_factor: Option<f64>,
    /// Leader speed noise, m/s.
    #[serde(default)]
    pub speed_std_mps: Option<f64>,
    /// Leader heading noise, radians.
    #[serde(default)]
    pub heading_std_rad: Option<f64>,
}

/// The leader filter.
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFilter {
    /// Switches the Kalman filter on.
    #[serde(default)]
    pub enabled: Option<bool>,
    /// Leader acceleration noise density, m²/s³.
    #[serde(default)]
    pub process_noise_m2ps3: Option<f64>,
    /// Range noise, metres.
    #[serde(default)]
    pub range_std_m: Option<f64>,
}

/// A robot's limits; an absent key means no limit.
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLimits {
    /// Largest |v|, m/s.
    #[serde(default)]
    pub v_max_mps: Option<f64>,
    /// Largest |ω|, rad/s.
    #[serde(default)]
    pub omega_max_radps: Option<f64>,
    /// Largest |dv/dt|, m/s².
    #[serde(default)]
    pub accel_max_mps2: Option<f64>,
    /// Largest |dω/dt|, rad/s².
    #[serde(default)]
    pub angular_accel_max_radps2: Option<f64>,
}

/// What every follower shares, plus per-follower overrides.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFollowers {
    /// The law.
    pub law: RawLaw,
    /// α, radians, for deviated pursuit.
    #[serde(default)]
    pub alpha_rad: Option<f64>,
    /// K for proportional navigation.
    #[serde(default)]
    pub k: Option<f64>,
    /// PN's deviation limit, radians.
    #[serde(default)]
    pub pn_max_deviation_rad: Option<f64>,
    /// What range to keep (default constant_distance).
    #[serde(default)]
    pub spacing_policy: Option<RawSpacingPolicy>,
    /// h for time_headway, seconds.
    #[serde(default)]
    pub headway_secs: Option<f64>,
    /// Whose odometry is fed forward (default predecessor).
    #[serde(default)]
    pub topology: Option<RawTopology>,
    /// C₁ for leader_predecessor, [0, 1] (default 0.5).
    #[serde(default)]
    pub leader_weight: Option<f64>,
    /// Feedback gains.
    #[serde(default)]
    pub gains: Option<RawGains>,
    /// Sensor noise.
    #[serde(default)]
    pub noise: Option<RawNoise>,
    /// Leader filter.
    #[serde(default)]
    pub filter: Option<RawFilter>,
    /// Robot limits.
    #[serde(default)]
    pub limits: Option<RawLimits>,
    /// Predict the leader's and the own odometry to now (default true).
    #[serde(default)]
    pub predict: Option<bool>,
    /// The one-way delay prediction adds to what it measures (the minimum
    /// delay, which no clock-independent estimate sees), seconds.
    #[serde(default)]
    pub min_delay_secs: Option<f64>,
    /// `independent` (default: estimate each source's offset) or
    /// `synchronized` (the plants' clocks agree with the followers').
    #[serde(default)]
    pub clocks: Option<String>,
    /// A leader whose odometry has not arrived for this long is stale, seconds.
    #[serde(default)]
    pub stale_timeout_secs: Option<f64>,
    /// `odometry` (default: predict the own pose with its odometry's
    /// velocity) or `commands` (with the commands sent since: a Smith predictor).
    #[serde(default)]
    pub own_prediction: Option<String>,
    /// Per-follower changes.
    #[serde(default)]
    pub overrides: Vec<RawOverride>,
}

/// One follower's changes to the shared settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawOverride {
    /// Which follower, 1 to robots − 1.
    pub robot: i64,
    /// Its law.
    #[serde(default)]
    pub law: Option<RawLaw>,
    /// Its α.
    #[serde(default)]
    pub alpha_rad: Option<f64>,
    /// Its K.
    #[serde(default)]
    pub k: Option<f64>,
    /// Its PN deviation limit.
    #[serde(default)]
    pub pn_max_deviation_rad: Option<f64>,
    /// Its spacing policy.
    #[serde(default)]
    pub spacing_policy: Option<RawSpacingPolicy>,
    /// Its headway, seconds.
    #[serde(default)]
    pub headway_secs: Option<f64>,
    /// Its topology.
    #[serde(default)]
    pub topology: Option<RawTopology>,
    /// Its C₁.
    #[serde(default)]
    pub leader_weight: Option<f64>,
    /// Its gains (key by key over the shared ones).
    #[serde(default)]
    pub gains: Option<RawGains>,
    /// Its noise (key by key).
    #[serde(default)]
    pub noise: Option<RawNoise>,
    /// Its filter (key by key).
    #[serde(default)]
    pub filter: Option<RawFilter>,
    /// Its limits (key by key).
    #[serde(default)]
    pub limits: Option<RawLimits>,
}

macro_rules! merge_fields {
    ($base:expr, $over:expr, $($f:ident),+) => {{
        let mut out = $base;
        $( if $over.$f.is_some() { out.$f = $over.$f; } )+
        out
    }};
}

impl RawGains {
    /// `over`'s keys on top of `self`'s.
    pub fn merged(self, over: &RawGains) -> RawGains {
        merge_fields!(self, over, k_theta_per_s, k_r_per_s)
    }
}

impl RawNoise {
    /// `over`'s keys on top of `self`'s.
    pub fn merged(self, over: &RawNoise) -> RawNoise {
        merge_fields!(self, over, los, los_std_rad, los_factor, speed_std_mps, heading_std_rad)
    }
}

impl RawFilter {
    /// `over`'s keys on top of `self`'s.
    pub fn merged(self, over: &RawFilter) -> RawFilter {
        merge_fields!(self, over, enabled, process_noise_m2ps3, range_std_m)
    }
}

impl RawLimits {
    /// `over`'s keys on top of `self`'s.
    pub fn merged(self, over: &RawLimits) -> RawLimits {
        merge_fields!(self, over, v_max_mps, omega_max_radps, accel_max_mps2, angular_accel_max_radps2)
    }
}

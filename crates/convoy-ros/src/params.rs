//! A follower's ROS 2 parameters: what `--ros-args -p name:=value`, the
//! launch file and the parameter services (rclpy's parameter client,
//! `ros2 param`) read and set.
//!
//! | parameter | type | unit | default |
//! | --- | --- | --- | --- |
//! | `law` | string | | `velocity_pursuit` (`deviated_pursuit`, `proportional_navigation`) |
//! | `spacing_m` | double | m | from the launch file |
//! | `alpha_rad` | double | rad | 0.0, in [−0.17453, 0.17453] |
//! | `k` | double | | 1.05, in (1, 1.1] |
//! | `pn_max_deviation_rad` | double | rad | 0.17453 |
//! | `k_theta_per_s`, `k_r_per_s` | double | 1/s | 1.0, in [0, 50] |
//! | `spacing_policy` | string | | `constant_distance` (`time_headway`) |
//! | `headway_secs` | double | s | 0.0, in [0, 60]; kept under `time_headway` only |
//! | `filter_enabled` | bool | | false |
//! | `filter_process_noise_m2ps3` | double | m²/s³ | 0.5 |
//! | `filter_range_std_m` | double | m | 0.005 |
//! | `noise_los` | string | | `none` (`random`, `proportional`) |
//! | `noise_los_std_rad`, `noise_los_factor` | double | rad, – | 0.0 |
//! | `noise_speed_std_mps`, `noise_heading_std_rad` | double | m/s, rad | 0.0 |
//! | `stale_timeout_secs` | double | s | 0.3, in (0, 10] |
//!
//! Every value is checked by the core's own validation before it is taken:
//! a bad value is refused with the reason, a good one takes effect on the
//! next control cycle.

use convoy_core::{
    FilterParams, FollowerParams, Gains, Law, LawParams, Limits, LosNoise, NoiseParams, SpacingPolicy, Topology,
};
use ros2_client::ParameterValue;

/// Every parameter name, in the order they are declared.
pub const FOLLOWER_PARAMETERS: &[&str] = &[
    "law",
    "spacing_m",
    "alpha_rad",
    "k",
    "pn_max_deviation_rad",
    "k_theta_per_s",
    "k_r_per_s",
    "spacing_policy",
    "headway_secs",
    "topology",
    "leader_weight",
    "filter_enabled",
    "filter_process_noise_m2ps3",
    "filter_range_std_m",
    "noise_los",
    "noise_los_std_rad",
    "noise_los_factor",
    "noise_speed_std_mps",
    "noise_heading_std_rad",
    "stale_timeout_secs",
];

pub use convoy_core::DEFAULT_STALE_TIMEOUT_SECS;

/// A follower's settings as flat parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowerSettings {
    /// The law's launch-file name.
    pub law: String,
    /// d, metres.
    pub spacing_m: f64,
    /// α, radians (deviated pursuit).
    pub alpha_rad: f64,
    /// K (proportional navigation).
    pub k: f64,
    /// PN's deviation limit, radians.
    pub pn_max_deviation_rad: f64,
    /// k_θ, 1/s.
    pub k_theta_per_s: f64,
    /// k_r, 1/s.
    pub k_r_per_s: f64,
    /// The spacing policy's launch-file name.
    pub spacing_policy: String,
    /// h, seconds (time headway).
    pub headway_secs: f64,
    /// The topology's launch-file name: fixed at start, for it decides what
    /// the node subscribes to.
    pub topology: String,
    /// C₁, the convoy leader's share of the speed fed forward (leader_predecessor).
    pub leader_weight: f64,
    /// The Kalman filter on the leader.
    pub filter_enabled: bool,
    /// Its process noise, m²/s³.
    pub filter_process_noise_m2ps3: f64,
    /// Its range noise, metres.
    pub filter_range_std_m: f64,
    /// `none`, `random` or `proportional`.
    pub noise_los: String,
    /// Random bearing noise, radians.
    pub noise_los_std_rad: f64,
    /// Proportional bearing noise factor.
    pub noise_los_factor: f64,
    /// Leader speed noise, m/s.
    pub noise_speed_std_mps: f64,
    /// Leader heading noise, radians.
    pub noise_heading_std_rad: f64,
    /// A leader whose odometry has not arrived for this long is stale, seconds.
    pub stale_timeout_secs: f64,
    /// The robot's limits (applied by the plant; not a parameter here).
    pub limits: Limits,
}

impl FollowerSettings {
    /// The settings of a validated follower.
    pub fn from_params(p: &FollowerParams) -> Self {
        let (alpha_rad, k) = match p.law.law {
            Law::VelocityPursuit => (0.0, 1.05),
            Law::DeviatedPursuit { alpha_rad } => (alpha_rad, 1.05),
            Law::ProportionalNavigation { k } => (0.0, k),
        };
        let (noise_los, noise_los_std_rad, noise_los_factor) = match p.noise.los {
            LosNoise::None => ("none", 0.0, 0.0),
            LosNoise::Random { std_rad } => ("random", std_rad, 0.0),
            LosNoise::Proportional { factor } => ("proportional", 0.0, factor),
        };
        let filter = p.filter.unwrap_or_else(|| FilterParams::for_noise(&p.noise));
        Self {
            law: p.law.law.name().into(),
            spacing_m: p.law.spacing_m,
            alpha_rad,
            k,
            pn_max_deviation_rad: p.law.pn_max_deviation_rad,
            k_theta_per_s: p.law.gains.k_theta_per_s,
            k_r_per_s: p.law.gains.k_r_per_s,
            spacing_policy: p.law.policy.name().into(),
            headway_secs: p.law.policy.headway_secs(),
            topology: p.law.topology.name().into(),
            leader_weight: match p.law.topology {
                Topology::Predecessor => Topology::DEFAULT_LEADER_WEIGHT,
                Topology::LeaderPredecessor { leader_weight } => leader_weight,
            },
            filter_enabled: p.filter.is_some(),
            filter_process_noise_m2ps3: filter.process_noise_m2ps3,
            filter_range_std_m: filter.range_std_m,
            noise_los: noise_los.into(),
            noise_los_std_rad,
            noise_los_factor,
            noise_speed_std_mps: p.noise.speed_std_mps,
            noise_heading_std_rad: p.noise.heading_std_rad,
            stale_timeout_secs: DEFAULT_STALE_TIMEOUT_SECS,
            limits: p.limits,
        }
    }

    /// Validates the settings into the core's parameters, or says why not.
    pub fn to_params(&self) -> Result<FollowerParams, String> {
        let law = match self.law.as_str() {
            "velocity_pursuit" => Law::VelocityPursuit,
            "deviated_pursuit" => Law::DeviatedPursuit { alpha_rad: self.alpha_rad },
            "proportional_navigation" => Law::ProportionalNavigation { k: self.k },
            other => {
                return Err(format!(
                    "law {other:?} is unknown: allowed velocity_pursuit, deviated_pursuit, proportional_navigation"
                ))
            }
        };
        // α and K are checked even when the current law does not use them,
        // so that switching the law later cannot meet a bad value.
        Law::DeviatedPursuit { alpha_rad: self.alpha_rad }.validate().map_err(|e| e.to_string())?;
        Law::ProportionalNavigation { k: self.k }.validate().map_err(|e| e.to_string())?;
        // h too is checked under either policy.
        SpacingPolicy::TimeHeadway { headway_secs: self.headway_secs }.validate().map_err(|e| e.to_string())?;
        let policy = match self.spacing_policy.as_str() {
            "constant_distance" => SpacingPolicy::ConstantDistance,
            "time_headway" => SpacingPolicy::TimeHeadway { headway_secs: self.headway_secs },
            other => {
                return Err(format!("spacing_policy {other:?} is unknown: allowed constant_distance, time_headway"))
            }
        };
        // C₁ too is checked under either topology.
        Topology::LeaderPredecessor { leader_weight: self.leader_weight }.validate().map_err(|e| e.to_string())?;
        let topology = match self.topology.as_str() {
            "predecessor" => Topology::Predecessor,
            "leader_predecessor" => Topology::LeaderPredecessor { leader_weight: self.leader_weight },
            other => return Err(format!("topology {other:?} is unknown: allowed predecessor, leader_predecessor")),
        };
        let law = LawParams {
            law,
            spacing_m: self.spacing_m,
            gains: Gains { k_theta_per_s: self.k_theta_per_s, k_r_per_s: self.k_r_per_s },
            pn_max_deviation_rad: self.pn_max_deviation_rad,
            policy,
            topology,
        };
        law.validate().map_err(|e| e.to_string())?;
        let los = match self.noise_los.as_str() {
            "none" => LosNoise::None,
            "random" => LosNoise::Random { std_rad: self.noise_los_std_rad },
            "proportional" => LosNoise::Proportional { factor: self.noise_los_factor },
            other => return Err(format!("noise_los {other:?} is unknown: allowed none, random, proportional")),
        };
        let noise =
            NoiseParams { los, speed_std_mps: self.noise_speed_std_mps, heading_std_rad: self.noise_heading_std_rad };
        noise.validate().map_err(|e| e.to_string())?;
        let mut filter = FilterParams::for_noise(&noise);
        filter.process_noise_m2ps3 = self.filter_process_noise_m2ps3;
        filter.range_std_m = self.filter_range_std_m;
        filter.validate().map_err(|e| e.to_string())?;
        if !(self.stale_timeout_secs.is_finite() && self.stale_timeout_secs > 0.0 && self.stale_timeout_secs <= 10.0) {
            return Err(format!("stale_timeout_secs = {} is out of range: allowed (0, 10] s", self.stale_timeout_secs));
        }
        Ok(FollowerParams { law, noise, filter: self.filter_enabled.then_some(filter), limits: self.limits })
    }

    /// Every parameter with its current value.
    pub fn to_ros(&self) -> Vec<(&'static str, ParameterValue)> {
        use ParameterValue::{Boolean, Double, String as Str};
        vec![
            ("law", Str(self.law.clone())),
            ("spacing_m", Double(self.spacing_m)),
            ("alpha_rad", Double(self.alpha_rad)),
            ("k", Double(self.k)),
            ("pn_max_deviation_rad", Double(self.pn_max_deviation_rad)),
            ("k_theta_per_s", Double(self.k_theta_per_s)),
            ("k_r_per_s", Double(self.k_r_per_s)),
            ("spacing_policy", Str(self.spacing_policy.clone())),
            ("headway_secs", Double(self.headway_secs)),
            ("topology", Str(self.topology.clone())),
            ("leader_weight", Double(self.leader_weight)),
            ("filter_enabled", Boolean(self.filter_enabled)),
            ("filter_process_noise_m2ps3", Double(self.filter_process_noise_m2ps3)),
            ("filter_range_std_m", Double(self.filter_range_std_m)),
            ("noise_los", Str(self.noise_los.clone())),
            ("noise_los_std_rad", Double(self.noise_los_std_rad)),
            ("noise_los_factor", Double(self.noise_los_factor)),
            ("noise_speed_std_mps", Double(self.noise_speed_std_mps)),
            ("noise_heading_std_rad", Double(self.noise_heading_std_rad)),
            ("stale_timeout_secs", Double(self.stale_timeout_secs)),
        ]
    }

    /// Sets one parameter, refusing a wrong type, an unknown name or a value
    /// the core refuses; on refusal the settings are unchanged.
    pub fn set(&mut self, name: &str, value: &ParameterValue) -> Result<(), String> {
        let mut next = self.clone();
        let double = |v: &ParameterValue| match v {
            ParameterValue::Double(d) => Ok(*d),
            ParameterValue::Integer(i) => Ok(*i as f64),
            other => Err(format!("expects a double, got {other:?}")),
        };
        let string = |v: &ParameterValue| match v {
            ParameterValue::String(s) => Ok(s.clone()),
            other => Err(format!("expects a string, got {other:?}")),
        };
        match name {
            "law" => next.law = string(value)?,
            "noise_los" => next.noise_los = string(value)?,
            "spacing_policy" => next.spacing_policy = string(value)?,
            "headway_secs" => next.headway_secs = double(value)?,
            "topology" => {
                let wanted = string(value)?;
                if wanted != self.topology {
                    return Err(format!(
                        "topology is fixed at start (it decides which odometry the node subscribes to): \
                         it is {:?}; set followers.topology in the launch file",
                        self.topology
                    ));
                }
            }
            "leader_weight" => next.leader_weight = double(value)?,
            "filter_enabled" => match value {
                ParameterValue::Boolean(b) => next.filter_enabled = *b,
                other => return Err(format!("expects a bool, got {other:?}")),
            },
            "spacing_m" => next.spacing_m = double(value)?,
            "alpha_rad" => next.alpha_rad = double(value)?,
            "k" => next.k = double(value)?,
            "pn_max_deviation_rad" => next.pn_max_deviation_rad = double(value)?,
            "k_theta_per_s" => next.k_theta_per_s = double(value)?,
            "k_r_per_s" => next.k_r_per_s = double(value)?,
            "filter_process_noise_m2ps3" => next.filter_process_noise_m2ps3 = double(value)?,
            "filter_range_std_m" => next.filter_range_std_m = double(value)?,
            "noise_los_std_rad" => next.noise_los_std_rad = double(value)?,
            "noise_los_factor" => next.noise_los_factor = double(value)?,
            "noise_speed_std_mps" => next.noise_speed_std_mps = double(value)?,
            "noise_heading_std_rad" => next.noise_heading_std_rad = double(value)?,
            "stale_timeout_secs" => next.stale_timeout_secs = double(value)?,
            "use_sim_time" => return Ok(()),
            other => return Err(format!("unknown parameter {other:?}; known: {}", FOLLOWER_PARAMETERS.join(", "))),
        }
        next.to_params()?;
        *self = next;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> FollowerSettings {
        let law = LawParams::new(Law::VelocityPursuit, 0.5, Gains::DEFAULT).expect("valid");
        FollowerSettings::from_params(&FollowerParams::new(law))
    }

    #[test]
    fn round_trips_through_the_core() {
        let s = settings();
        let p = s.to_params().expect("valid");
        assert_eq!(FollowerSettings::from_params(&p), s);
        assert_eq!(s.to_ros().len(), FOLLOWER_PARAMETERS.len());
    }

    #[test]
    fn good_values_take_and_bad_values_are_refused_with_a_reason() {
        let mut s = settings();
        s.set("law", &ParameterValue::String("deviated_pursuit".into())).expect("ok");
        s.set("alpha_rad", &ParameterValue::Double(0.1)).expect("ok");
        assert_eq!(s.to_params().expect("valid").law.law, Law::DeviatedPursuit { alpha_rad: 0.1 });
        let err = s.set("alpha_rad", &ParameterValue::Double(0.5)).expect_err("out of range");
        assert!(err.contains("alpha_rad") && err.contains("±10°"), "{err}");
        assert_eq!(s.alpha_rad, 0.1, "a refused value leaves the old one");
        assert!(s.set("k", &ParameterValue::Double(1.0)).is_err());
        assert!(s.set("law", &ParameterValue::String("chase".into())).is_err());
        assert!(s.set("spacing_m", &ParameterValue::String("far".into())).is_err());
        assert!(s.set("no_such", &ParameterValue::Double(1.0)).is_err());
        s.set("spacing_m", &ParameterValue::Integer(1)).expect("an integer for a double is fine");
    }

    #[test]
    fn the_spacing_policy_is_a_live_parameter() {
        let mut s = settings();
        s.set("headway_secs", &ParameterValue::Double(0.5)).expect("ok");
        assert_eq!(
            s.to_params().expect("valid").law.policy,
            SpacingPolicy::ConstantDistance,
            "h alone changes nothing"
        );
        s.set("spacing_policy", &ParameterValue::String("time_headway".into())).expect("ok");
        assert_eq!(s.to_params().expect("valid").law.policy, SpacingPolicy::TimeHeadway { headway_secs: 0.5 });
        let err = s.set("headway_secs", &ParameterValue::Double(-0.1)).expect_err("negative");
        assert!(err.contains("headway_secs") && err.contains("[0, 60] s"), "{err}");
        let err = s.set("k_r_per_s", &ParameterValue::Double(0.0)).expect_err("no spacing feedback");
        assert!(err.contains("k_r_per_s") && err.contains("time_headway"), "{err}");
        assert!(s.set("spacing_policy", &ParameterValue::String("bumper".into())).is_err());
        assert_eq!(FollowerSettings::from_params(&s.to_params().expect("valid")), s);
    }

    #[test]
    fn the_leader_weight_is_live_and_the_topology_fixed_at_start() {
        let law = LawParams::new(Law::VelocityPursuit, 0.5, Gains::DEFAULT)
            .and_then(|l| l.with_topology(Topology::LeaderPredecessor { leader_weight: 0.5 }))
            .expect("valid");
        let mut s = FollowerSettings::from_params(&FollowerParams::new(law));
        s.set("leader_weight", &ParameterValue::Double(0.8)).expect("ok");
        assert_eq!(s.to_params().expect("valid").law.topology, Topology::LeaderPredecessor { leader_weight: 0.8 });
        let err = s.set("leader_weight", &ParameterValue::Double(1.5)).expect_err("above 1");
        assert!(err.contains("leader_weight") && err.contains("[0, 1]"), "{err}");
        s.set("topology", &ParameterValue::String("leader_predecessor".into())).expect("the same value is fine");
        let err = s.set("topology", &ParameterValue::String("predecessor".into())).expect_err("fixed");
        assert!(err.contains("fixed at start") && err.contains("followers.topology"), "{err}");
        assert_eq!(FollowerSettings::from_params(&s.to_params().expect("valid")), s);
    }
}

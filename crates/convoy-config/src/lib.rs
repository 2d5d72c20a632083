//! Launch files of convoy (`launch_configs/*.yaml`), read in two stages:
//! [`raw`] parses the YAML into plain structs with no side effects, then
//! [`validate`] turns them into the core's typed parameters, refusing bad
//! values with an error that names the file, the key and the allowed range.
//!
//! ```
//! let text = r#"
//! name: demo
//! duration_secs: 10
//! rate_hz: 100
//! robots: 3
//! spacing_m: 0.5
//! initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}
//! leader: {trajectory: circle, v_mps: 1.0, omega_radps: 0.5}
//! followers: {law: velocity_pursuit}
//! "#;
//! let cfg = convoy_config::LaunchConfig::from_yaml_str(text, "demo.yaml".as_ref())?;
//! assert_eq!(cfg.robots(), 3);
//! # Ok::<(), convoy_config::ConfigError>(())
//! ```

#![deny(missing_docs)]

pub mod raw;
pub mod validate;

use convoy_core::{
    ConvoySpec, FollowerParams, Limits, MetricsConfig, NetworkParams, Pose, SimOptions, SpeedProfile, Trajectory,
};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a launch file was refused.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Read {
        /// The file.
        file: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The YAML is malformed, or has an unknown or missing key.
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: PathBuf,
        /// serde's message, which names the key and the line.
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{file}: {key}: {message}")]
    Invalid {
        /// The file.
        file: PathBuf,
        /// The key, as a path (`followers.overrides[0].alpha_rad`).
        key: String,
        /// What is wrong and what is allowed.
        message: String,
    },
}

/// The config crate's result type.
pub type Result<T, E = ConfigError> = std::result::Result<T, E>;

/// A validated launch file.
#[derive(Debug, Clone, PartialEq)]
pub struct LaunchConfig {
    /// Where it came from.
    pub file: PathBuf,
    /// Its name.
    pub name: String,
    /// Its description.
    pub description: Option<String>,
    /// How long to run, seconds.
    pub duration_secs: f64,
    /// Plant step and odometry rate, Hz.
    pub rate_hz: f64,
    /// Metrics ignore samples before this, seconds.
    pub transient_secs: f64,
    /// d, metres.
    pub spacing_m: f64,
    /// Seeds every follower's noise.
    pub seed: u64,
    /// `convoy launch` restarts a node that dies.
    pub respawn: bool,
    /// Delay before such a restart, seconds.
    pub respawn_delay_secs: f64,
    /// R₀'s initial pose.
    pub initial: Pose,
    /// R₀'s script; `None` when it is driven from outside (`external`).
    pub leader: Option<Trajectory>,
    /// How fast R₀ travels its script (`leader.speed_profile`).
    pub leader_speed: SpeedProfile,
    /// R₀'s limits.
    pub leader_limits: Limits,
    /// R₁ … R_{N−1}.
    pub followers: Vec<FollowerParams>,
    /// The followers predict their odometry to now (`followers.predict`).
    pub predict: bool,
    /// The one-way delay the followers' prediction adds, seconds (`followers.min_delay_secs`).
    pub min_delay_secs: f64,
    /// The plants' clocks agree with the followers' (`followers.clocks: synchronized`).
    pub clocks_synchronized: bool,
    /// The followers' staleness timeout, seconds (`followers.stale_timeout_secs`).
    pub stale_timeout_secs: f64,
    /// The followers predict their own pose from the commands they sent
    /// (`followers.own_prediction: commands`).
    pub own_from_commands: bool,
    /// The network model (`network:`); `None`: a perfect network.
    pub network: Option<NetworkParams>,
}

impl LaunchConfig {
    /// Reads and validates a launch file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { file: path.into(), source })?;
        Self::from_yaml_str(&text, path)
    }

    /// Parses and validates launch-file text; `file` names it in errors.
    pub fn from_yaml_str(text: &str, file: &Path) -> Result<Self> {
        let raw: raw::RawConfig =
            serde_yaml::from_str(text).map_err(|e| ConfigError::Parse { file: file.into(), message: e.to_string() })?;
        validate::validate(&raw, file)
    }

    /// Runs for `secs` instead of the file's `duration_secs` (a command line's
    /// `--duration`); the transient is cut to fit.
    pub fn override_duration(&mut self, secs: f64) -> Result<()> {
        if !(secs.is_finite() && secs > 0.0 && secs <= 1.0e6) {
            return Err(ConfigError::Invalid {
                file: self.file.clone(),
                key: "--duration".into(),
                message: format!("{secs} is out of range; allowed (0, 1e6] s"),
            });
        }
        self.duration_secs = secs;
        self.transient_secs = self.transient_secs.min(secs);
        Ok(())
    }

    /// What the metrics need of this convoy, live or recorded (see
    /// [`convoy_core::metrics_config`]).
    pub fn metrics_config(&self) -> MetricsConfig {
        convoy_core::metrics_config(
            self.leader.as_ref(),
            &self.leader_speed,
            &self.followers,
            &self.initial,
            self.spacing_m,
            self.transient_secs,
        )
    }

    /// Every robot's limits, leader first.
    pub fn limits(&self) -> Vec<Limits> {
        convoy_core::robot_limits(self.leader_limits, &self.followers)
    }

    /// Robots in the convoy, leader included.
    pub fn robots(&self) -> usize {
        self.followers.len() + 1
    }

    /// How the offline simulator runs the followers and the network; the
    /// plant's command timeout is the followers' staleness timeout, as in
    /// `convoy launch`.
    pub fn sim_options(&self) -> SimOptions {
        SimOptions {
            network: self.network.clone(),
            predict: self.predict,
            min_delay_secs: self.min_delay_secs,
            clocks_synchronized: self.clocks_synchronized,
            stale_timeout_secs: self.stale_timeout_secs,
            cmd_timeout_secs: self.stale_timeout_secs,
            own_from_commands: self.own_from_commands,
        }
    }

    /// The convoy for the offline simulator; refused for an external leader,
    /// which only a live publisher can drive.
    pub fn convoy_spec(&self) -> Result<ConvoySpec> {
        let leader = self.leader.clone().ok_or_else(|| ConfigError::Invalid {
            file: self.file.clone(),
            key: "leader.trajectory".into(),
            message: "`external` has no script to simulate offline; it needs a publisher on /robot0/cmd_vel \
                      (use `convoy launch`)"
                .into(),
        })?;
        Ok(ConvoySpec {
            spacing_m: self.spacing_m,
            initial: self.initial,
            leader,
            leader_speed: self.leader_speed.clone(),
            leader_limits: self.leader_limits,
            followers: self.followers.clone(),
            seed: self.seed,
        })
    }
}

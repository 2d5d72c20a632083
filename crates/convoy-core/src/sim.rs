//! The deterministic offline simulator: a whole convoy in one process, the
//! leader on its script and every follower running its [`Follower`].
//!
//! All followers compute from the states at t, then the plant applies each
//! robot's limits and integrates exactly to t + dt; this is the order in
//! which the ROS plant publishes odometry and the followers answer.

use crate::error::{CoreError, Result};
use crate::follower::{Follower, FollowerOutput, FollowerParams};
use crate::law::{Law, LeaderObservation};
use crate::metrics::{MetricsConfig, RobotSample};
use crate::noise::robot_seed;
use crate::trajectory::Trajectory;
use crate::unicycle::{exact_step, Command, Limits, Pose};
use serde::Serialize;

/// A whole convoy, validated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConvoySpec {
    /// d, metres (the same for every pair).
    pub spacing_m: f64,
    /// R₀'s initial pose; followers start in line behind it, d apart.
    pub initial: Pose,
    /// How the leader moves.
    pub leader: Trajectory,
    /// The leader's limits.
    pub leader_limits: Limits,
    /// One entry per follower, R₁ first.
    pub followers: Vec<FollowerParams>,
    /// Seeds every follower's noise.
    pub seed: u64,
}

impl ConvoySpec {
    /// The number of robots, leader included.
    pub fn robots(&self) -> usize {
        self.followers.len() + 1
    }

    /// The initial convoy: R₀ at `initial`, R_i at i·d behind it.
    pub fn initial_poses(&self) -> Vec<Pose> {
        initial_line(&self.initial, self.spacing_m, self.robots())
    }

    /// What the metrics need of this convoy.
    pub fn metrics_config(&self, transient_secs: f64) -> MetricsConfig {
        metrics_config(Some(&self.leader), &self.followers, &self.initial, self.spacing_m, transient_secs)
    }
}

/// What the metrics need of a convoy whose leader follows `leader` (`None`
/// when it is driven from outside), with R₀ starting at `initial`.
pub fn metrics_config(
    leader: Option<&Trajectory>,
    followers: &[FollowerParams],
    initial: &Pose,
    spacing_m: f64,
    transient_secs: f64,
) -> MetricsConfig {
    MetricsConfig {
        spacing_m,
        transient_secs,
        leader_circle: match leader {
            Some(t @ Trajectory::Circle { omega_radps, .. }) => t.circle_radius_m().map(|r| (r, omega_radps.signum())),
            _ => None,
        },
        pursuit_deviations_rad: followers
            .iter()
            .map(|f| match f.law.law {
                Law::VelocityPursuit => Some(0.0),
                Law::DeviatedPursuit { alpha_rad } => Some(alpha_rad),
                Law::ProportionalNavigation { .. } => None,
            })
            .collect(),
        law_names: followers.iter().map(|f| f.law.law.name()).collect(),
        initial: initial_line(initial, spacing_m, followers.len() + 1),
    }
}

/// A convoy of `robots` in line: R₀ at `leader`, R_i at i·`spacing_m` behind
/// it with the same heading, each pointing at its leader, so (30) holds.
pub fn initial_line(leader: &Pose, spacing_m: f64, robots: usize) -> Vec<Pose> {
    let (s, c) = leader.theta_rad.sin_cos();
    (0..robots)
        .map(|i| {
            let back = spacing_m * i as f64;
            Pose::new(leader.x_m - back * c, leader.y_m - back * s, leader.theta_rad)
        })
        .collect()
}

/// The convoy in motion.
#[derive(Debug, Clone)]
pub struct Simulation {
    spec: ConvoySpec,
    dt_secs: f64,
    step: u64,
    poses: Vec<Pose>,
    applied: Vec<Command>,
    followers: Vec<Follower>,
    samples: Vec<RobotSample>,
    outputs: Vec<Option<FollowerOutput>>,
}

impl Simulation {
    /// A convoy at t = 0 that advances `1 / rate_hz` per step.
    pub fn new(spec: ConvoySpec, rate_hz: f64) -> Result<Self> {
        crate::error::check_range("rate_hz", rate_hz, 0.0, 1.0e5, true, "(0, 100000] Hz")?;
        spec.leader.validate()?;
        for f in &spec.followers {
            f.validate()?;
        }
        let poses = spec.initial_poses();
        let n = poses.len();
        let followers =
            spec.followers.iter().enumerate().map(|(i, p)| Follower::new(*p, robot_seed(spec.seed, i + 1))).collect();
        Ok(Self {
            dt_secs: 1.0 / rate_hz,
            step: 0,
            applied: vec![Command::STOP; n],
            samples: vec![RobotSample::default(); n],
            outputs: vec![None; n],
            followers,
            poses,
            spec,
        })
    }

    /// The time of the current state, seconds.
    pub fn time_secs(&self) -> f64 {
        self.step as f64 * self.dt_secs
    }

    /// The step length, seconds.
    pub fn dt_secs(&self) -> f64 {
        self.dt_secs
    }

    /// The convoy it runs.
    pub fn spec(&self) -> &ConvoySpec {
        &self.spec
    }

    /// Every robot's pose now.
    pub fn poses(&self) -> &[Pose] {
        &self.poses
    }

    /// Moves robots by hand (a test's initial errors, a plant's reset).
    pub fn poses_mut(&mut self) -> &mut [Pose] {
        &mut self.poses
    }

    /// The samples of the last [`Simulation::advance`]: the state it started
    /// from and the commands it applied, leader first.
    pub fn samples(&self) -> &[RobotSample] {
        &self.samples
    }

    /// What each follower's controller computed on the last step (index 0,
    /// the leader, is always `None`).
    pub fn outputs(&self) -> &[Option<FollowerOutput>] {
        &self.outputs
    }

    /// Computes every robot's command at the current time, applies its limits
    /// and integrates one step.
    pub fn advance(&mut self) -> Result<()> {
        let t = self.time_secs();
        let dt = self.dt_secs;
        let leader_cmd = self.spec.leader.command_over(t, dt);
        let leader_limits = self.spec.leader_limits;
        self.apply(0, leader_cmd, &leader_limits);
        for i in 1..self.poses.len() {
            let leader = LeaderObservation {
                pose: self.poses[i - 1],
                v_mps: self.samples[i - 1].command.v_mps,
                omega_radps: self.samples[i - 1].command.omega_radps,
            };
            // The leader's sample this step holds its command from t; its pose
            // in `poses` is still the one at t (integration comes last).
            let out = self.followers[i - 1]
                .command(&self.poses[i], &leader, dt)
                .map_err(|e| CoreError::InFollower { robot: i, time_secs: t, source: Box::new(e) })?;
            self.outputs[i] = Some(out);
            let limits = self.spec.followers[i - 1].limits;
            self.apply(i, out.law.command, &limits);
        }
        for (pose, cmd) in self.poses.iter_mut().zip(&self.applied) {
            *pose = exact_step(pose, *cmd, dt);
        }
        self.step += 1;
        Ok(())
    }

    fn apply(&mut self, i: usize, requested: Command, limits: &Limits) {
        let (cmd, saturated) = limits.saturate(requested, self.applied[i], self.dt_secs);
        self.applied[i] = cmd;
        self.samples[i] = RobotSample { pose: self.poses[i], command: cmd, saturated };
    }
}

//! The deterministic offline simulator: a whole convoy in one process, the
//! leader on its script and every follower running its [`FollowerLoop`] on
//! the [`Plant`], the very cores the ROS nodes run, joined by a simulated
//! network.
//!
//! Each step at time t: the leader applies its script's command; then, robot
//! by robot, the follower takes its leader's odometry and its own, computes,
//! and the plant applies the command through the robot's limits. Last, the
//! plant integrates every robot exactly to t + dt.
//!
//! On a perfect network (no `network` in [`SimOptions`]) a follower gets its
//! leader's state at t with the command its leader applies from t: the
//! simulator's idealisation, kept so that its output stays as it always was.
//! Through a network, odometry is what the ROS plant publishes: every
//! robot's state at t with the velocity it applied up to t, sent at the start
//! of the step; each follower takes what its links delivered by t (at the
//! same instant, its leader's sample before its own) and computes on each of
//! its own samples, and its command reaches the plant at once.

use crate::error::Result;
use crate::follower::FollowerParams;
use crate::follower_loop::{Event, FollowerLoop, LoopSettings, OdomSample, DEFAULT_STALE_TIMEOUT_SECS};
use crate::law::Law;
use crate::metrics::{MetricsConfig, RobotSample};
use crate::network::{Inbound, LinkKind, NetworkParams};
use crate::noise::robot_seed;
use crate::plant::Plant;
use crate::speed::SpeedProfile;
use crate::trajectory::Trajectory;
use crate::unicycle::{Command, Limits, Pose};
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
    /// How fast it travels that path.
    pub leader_speed: SpeedProfile,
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

    /// Every robot's limits, leader first.
    pub fn limits(&self) -> Vec<Limits> {
        robot_limits(self.leader_limits, &self.followers)
    }

    /// What the metrics need of this convoy.
    pub fn metrics_config(&self, transient_secs: f64) -> MetricsConfig {
        metrics_config(
            Some(&self.leader),
            &self.leader_speed,
            &self.followers,
            &self.initial,
            self.spacing_m,
            transient_secs,
        )
    }
}

/// Every robot's limits, leader first, from the leader's and the followers'.
pub fn robot_limits(leader: Limits, followers: &[FollowerParams]) -> Vec<Limits> {
    std::iter::once(leader).chain(followers.iter().map(|f| f.limits)).collect()
}

/// What the metrics need of a convoy whose leader follows `leader` (`None`
/// when it is driven from outside) at the pace `speed`, with R₀ starting at
/// `initial`: the steady circle to compare with where the pace is constant,
/// the frequency a sine of speed drives the convoy at where it is a sine.
pub fn metrics_config(
    leader: Option<&Trajectory>,
    speed: &SpeedProfile,
    followers: &[FollowerParams],
    initial: &Pose,
    spacing_m: f64,
    transient_secs: f64,
) -> MetricsConfig {
    MetricsConfig {
        spacing_m,
        transient_secs,
        leader_circle: match leader.filter(|_| *speed == SpeedProfile::Constant) {
            Some(t @ Trajectory::Circle { omega_radps, .. }) => t.circle_radius_m().map(|r| (r, *omega_radps)),
            _ => None,
        },
        headways_secs: followers.iter().map(|f| f.law.policy.headway_secs()).collect(),
        leader_feed_forward_secs: followers
            .iter()
            .map(|f| {
                let c1 = f.law.topology.leader_weight();
                if c1 > 0.0 {
                    c1 / f.law.gains.k_r_per_s
                } else {
                    0.0
                }
            })
            .collect(),
        excitation_hz: speed.excitation_hz(),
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

/// How the simulated followers and network behave; the default is a perfect
/// network and the ROS nodes' defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    /// The network between the plant and each follower; `None`: perfect.
    pub network: Option<NetworkParams>,
    /// The followers predict their samples to now.
    pub predict: bool,
    /// The one-way delay prediction adds to what it measures, seconds.
    pub min_delay_secs: f64,
    /// The plant's clock and the followers' agree (`followers.clocks:
    /// synchronized`): prediction covers each sample's whole delay.
    pub clocks_synchronized: bool,
    /// The followers' staleness timeout, seconds.
    pub stale_timeout_secs: f64,
    /// The followers predict their own pose from the commands they sent
    /// (`followers.own_prediction: commands`).
    pub own_from_commands: bool,
    /// The plant stops a robot whose last command is older than this, seconds.
    pub cmd_timeout_secs: f64,
}

impl SimOptions {
    /// The followers' loop settings under these options, behind a plant at
    /// `rate_hz`: what the simulator gives every loop, and what a live
    /// follower starts from (which then learns its clocks' offset live).
    pub fn loop_settings(&self, rate_hz: f64) -> LoopSettings {
        LoopSettings {
            stale_timeout_secs: self.stale_timeout_secs,
            predict: self.predict,
            min_delay_secs: self.min_delay_secs,
            known_offset_nanos: self.clocks_synchronized.then_some(0),
            nominal_period_secs: 1.0 / rate_hz,
            own_from_commands: self.own_from_commands,
        }
    }
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            network: None,
            predict: true,
            min_delay_secs: 0.0,
            clocks_synchronized: false,
            stale_timeout_secs: DEFAULT_STALE_TIMEOUT_SECS,
            cmd_timeout_secs: DEFAULT_STALE_TIMEOUT_SECS,
            own_from_commands: false,
        }
    }
}

/// The convoy in motion.
#[derive(Debug, Clone)]
pub struct Simulation {
    spec: ConvoySpec,
    dt_secs: f64,
    step: u64,
    plant: Plant,
    loops: Vec<FollowerLoop>,
    network: Option<Vec<Inbound>>,
    samples: Vec<RobotSample>,
    commands: Vec<Option<Command>>,
    events: Vec<(usize, Event)>,
    scratch: Vec<Event>,
}

impl Simulation {
    /// A convoy at t = 0 on a perfect network that advances `1 / rate_hz` per step.
    pub fn new(spec: ConvoySpec, rate_hz: f64) -> Result<Self> {
        Self::with_options(spec, rate_hz, SimOptions::default())
    }

    /// A convoy at t = 0 that advances `1 / rate_hz` per step, with `options`.
    pub fn with_options(spec: ConvoySpec, rate_hz: f64, options: SimOptions) -> Result<Self> {
        crate::error::check_range("rate_hz", rate_hz, 0.0, 1.0e5, true, "(0, 100000] Hz")?;
        crate::error::check_range("stale_timeout_secs", options.stale_timeout_secs, 0.0, 1.0e6, true, "(0, 1e6] s")?;
        spec.leader.validate()?;
        spec.leader_speed.validate(spec.leader.speed_mps())?;
        for f in &spec.followers {
            f.validate()?;
        }
        let poses = spec.initial_poses();
        let n = poses.len();
        let limits = spec.limits();
        let plant = Plant::new(poses, &limits, rate_hz, options.cmd_timeout_secs)?;
        let settings = options.loop_settings(rate_hz);
        let loops = spec
            .followers
            .iter()
            .enumerate()
            .map(|(i, p)| FollowerLoop::new(*p, settings, robot_seed(spec.seed, i + 1)))
            .collect();
        let network = match options.network {
            None => None,
            Some(net) => {
                let mut inbound = Vec::with_capacity(n - 1);
                for i in 1..n {
                    let (link, clock) =
                        net.followers.get(i - 1).copied().ok_or(crate::error::CoreError::OutOfRange {
                            name: "network.followers",
                            value: net.followers.len() as f64,
                            allowed: "one entry per follower",
                        })?;
                    link.validate()?;
                    clock.validate()?;
                    inbound.push(Inbound::new(link, clock, spec.seed, i));
                }
                Some(inbound)
            }
        };
        Ok(Self {
            dt_secs: 1.0 / rate_hz,
            step: 0,
            plant,
            loops,
            network,
            samples: vec![RobotSample::default(); n],
            commands: vec![None; n],
            events: Vec::new(),
            scratch: Vec::new(),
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

    /// Every robot's pose now, leader first.
    pub fn poses(&self) -> Vec<Pose> {
        self.plant.robots().iter().map(|r| r.pose).collect()
    }

    /// Moves a robot by hand (a test's initial error).
    pub fn set_pose(&mut self, robot: usize, pose: Pose) {
        self.plant.set_pose(robot, pose);
    }

    /// The samples of the last [`Simulation::advance`]: the state it started
    /// from and the commands it applied, leader first.
    pub fn samples(&self) -> &[RobotSample] {
        &self.samples
    }

    /// The commands published on the last step: the leader's script, and
    /// each follower's last command if it ran a cycle.
    pub fn commands(&self) -> &[Option<Command>] {
        &self.commands
    }

    /// What the followers' loops reported on the last step, by robot.
    pub fn events(&self) -> &[(usize, Event)] {
        &self.events
    }

    fn now_nanos(&self) -> i64 {
        (self.step as f64 * self.dt_secs * 1e9).round() as i64
    }

    /// One step: every robot's command at the current time, through its
    /// limits, then the exact integration.
    pub fn advance(&mut self) -> Result<()> {
        let t = self.time_secs();
        let now = self.now_nanos();
        let dt = self.dt_secs;
        self.events.clear();
        self.commands.iter_mut().for_each(|c| *c = None);
        if let Some(net) = &mut self.network {
            // Through a network, odometry is what the plant node publishes:
            // every robot's pose at t with the velocity it applied up to t.
            let robots = self.plant.robots();
            let state = |r: &crate::plant::PlantRobot| OdomSample { stamp_nanos: now, pose: r.pose, twist: r.applied };
            for (k, inbound) in net.iter_mut().enumerate() {
                inbound.send(LinkKind::Leader, state(&robots[k]), now);
                inbound.send(LinkKind::Own, state(&robots[k + 1]), now);
                // Beyond R₁, whose leader is R₀ already, the convoy leader's
                // odometry is one more link.
                if k > 0 && self.spec.followers[k].law.topology.hears_leader() {
                    inbound.send(LinkKind::ConvoyLeader, state(&robots[0]), now);
                }
            }
        }
        let leader_cmd = self.spec.leader_speed.command_over(&self.spec.leader, t, dt);
        self.commands[0] = Some(leader_cmd);
        // A finite script's command is never refused.
        let _ = self.plant.command(0, leader_cmd, now);
        self.samples[0] = self.plant.apply(0, now).0;
        for i in 1..self.samples.len() {
            let lp = &mut self.loops[i - 1];
            match &mut self.network {
                None => {
                    let leader = &self.samples[i - 1];
                    let sent = OdomSample { stamp_nanos: now, pose: leader.pose, twist: leader.command };
                    lp.on_leader(sent, now, &mut self.scratch);
                    if lp.params().law.topology.hears_leader() {
                        let head = &self.samples[0];
                        let sent = OdomSample { stamp_nanos: now, pose: head.pose, twist: head.command };
                        lp.on_convoy_leader(sent, now, &mut self.scratch);
                    }
                    let r = &self.plant.robots()[i];
                    let own = OdomSample { stamp_nanos: now, pose: r.pose, twist: r.applied };
                    if let Some(cycle) = lp.on_own(own, now, &mut self.scratch) {
                        self.commands[i] = Some(cycle.command);
                        let _ = self.plant.command(i, cycle.command, now);
                    }
                }
                Some(net) => {
                    let inbound = &mut net[i - 1];
                    while let Some((kind, sample, arrival_nanos)) = inbound.pop_arrived(now) {
                        let local = inbound.clock.local_nanos(arrival_nanos);
                        match kind {
                            LinkKind::Leader => {
                                lp.on_leader(sample, local, &mut self.scratch);
                                if i == 1 && lp.params().law.topology.hears_leader() {
                                    lp.on_convoy_leader(sample, local, &mut self.scratch);
                                }
                            }
                            LinkKind::ConvoyLeader => lp.on_convoy_leader(sample, local, &mut self.scratch),
                            LinkKind::Own => {
                                if let Some(cycle) = lp.on_own(sample, local, &mut self.scratch) {
                                    self.commands[i] = Some(cycle.command);
                                    // cmd_vel reaches the plant at once.
                                    let _ = self.plant.command(i, cycle.command, arrival_nanos);
                                }
                            }
                        }
                    }
                }
            }
            if !self.scratch.is_empty() {
                self.events.extend(self.scratch.drain(..).map(|e| (i, e)));
            }
            self.samples[i] = self.plant.apply(i, now).0;
        }
        for i in 0..self.samples.len() {
            self.plant.integrate(i);
        }
        self.plant.end_tick();
        self.step += 1;
        Ok(())
    }
}

//! One follower's whole controller: its sensor (noise), its optional leader
//! filter and its guidance law. The offline simulator and the ROS follower
//! node both run exactly this.

use crate::error::Result;
use crate::filter::{FilterParams, LeaderFilter, LeaderMeasurement};
use crate::kinematics::Relative;
use crate::law::{Guidance, LawOutput, LawParams, LeaderObservation};
use crate::noise::{NoiseParams, NoiseSource};
use crate::unicycle::{Limits, Pose};
use serde::Serialize;

/// Everything that defines one follower, validated.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FollowerParams {
    /// Its law, spacing and gains.
    pub law: LawParams,
    /// Its sensor's noise.
    pub noise: NoiseParams,
    /// Its leader filter, if switched on.
    pub filter: Option<FilterParams>,
    /// Its robot's limits (applied by the plant).
    pub limits: Limits,
}

impl FollowerParams {
    /// A noiseless, unfiltered, unlimited follower.
    pub fn new(law: LawParams) -> Self {
        Self { law, noise: NoiseParams::default(), filter: None, limits: Limits::UNLIMITED }
    }

    /// Checks every part.
    pub fn validate(&self) -> Result<()> {
        self.law.validate()?;
        self.noise.validate()?;
        if let Some(f) = &self.filter {
            f.validate()?;
        }
        Ok(())
    }
}

/// What a follower computed on one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerOutput {
    /// The law's output, command included.
    pub law: LawOutput,
    /// The true geometry, before noise.
    pub true_relative: Relative,
    /// The noise on σ this cycle, radians.
    pub los_noise_rad: f64,
}

/// A follower's controller with its state.
#[derive(Debug, Clone, PartialEq)]
pub struct Follower {
    params: FollowerParams,
    guidance: Guidance,
    noise: NoiseSource,
    // Boxed: most followers have none, and the filter is as large as the rest
    // of the follower, which matters to a convoy of thousands in cache.
    filter: Option<Box<LeaderFilter>>,
}

impl Follower {
    /// A follower whose noise stream starts from `seed`.
    pub fn new(params: FollowerParams, seed: u64) -> Self {
        Self {
            params,
            guidance: Guidance::new(params.law),
            noise: NoiseSource::new(params.noise, seed),
            filter: params.filter.map(|f| Box::new(LeaderFilter::new(f))),
        }
    }

    /// The parameters.
    pub fn params(&self) -> &FollowerParams {
        &self.params
    }

    /// Replaces the parameters (a ROS parameter change); takes effect on the
    /// next cycle. A filter switched on starts fresh.
    pub fn set_params(&mut self, params: FollowerParams) {
        self.guidance.set_params(params.law);
        self.noise.set_params(params.noise);
        match (params.filter, &mut self.filter) {
            (None, _) => self.filter = None,
            (Some(f), Some(existing)) => existing.set_params(f),
            (Some(f), None) => self.filter = Some(Box::new(LeaderFilter::new(f))),
        }
        self.params = params;
    }

    /// Forgets all state (the law's σ₀, the filter), as at start-up.
    pub fn reset(&mut self) {
        self.guidance.reset();
        if let Some(f) = &mut self.filter {
            f.reset();
        }
    }

    /// Computes the command for a follower at `own` whose leader truly is
    /// `leader`; `dt_secs` is the time since the previous cycle (for the
    /// filter's prediction). `convoy_leader_v_mps`: the convoy leader's speed,
    /// when the follower hears it and it is fresh (its odometry carries its
    /// own speed, so no noise is drawn on it).
    pub fn command(
        &mut self,
        own: &Pose,
        leader: &LeaderObservation,
        convoy_leader_v_mps: Option<f64>,
        dt_secs: f64,
    ) -> Result<FollowerOutput> {
        let true_relative = Relative::between(own, &leader.pose);
        if self.params.noise.is_none() && self.filter.is_none() {
            let law = self.guidance.command_from(leader, true_relative, convoy_leader_v_mps)?;
            return Ok(FollowerOutput { law, true_relative, los_noise_rad: 0.0 });
        }
        let reading = self.noise.read(true_relative.los_rad, leader.v_mps, leader.pose.theta_rad);
        let law = match &mut self.filter {
            Some(filter) => {
                let m = LeaderMeasurement {
                    range_m: true_relative.range_m,
                    los_rad: reading.los_rad,
                    v_mps: reading.v_mps,
                    theta_rad: reading.theta_rad,
                    omega_radps: leader.omega_radps,
                };
                let estimate = filter.update(own, &m, dt_secs);
                self.guidance.command(own, &estimate, None, convoy_leader_v_mps)?
            }
            None => {
                let seen = LeaderObservation {
                    pose: Pose::new(leader.pose.x_m, leader.pose.y_m, reading.theta_rad),
                    v_mps: reading.v_mps,
                    omega_radps: leader.omega_radps,
                };
                self.guidance.command(
                    own,
                    &seen,
                    Some(crate::angle::wrap_to_pi(reading.los_rad)),
                    convoy_leader_v_mps,
                )?
            }
        };
        Ok(FollowerOutput { law, true_relative, los_noise_rad: reading.los_noise_rad })
    }
}

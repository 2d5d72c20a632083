//! The three guidance laws for ω, each with its constant-distance law for v,
//! plus the feedback terms that the paper leaves out (docs/laws.md).
//!
//! | law | ω (paper) | v (paper) | heading reference θ_ref |
//! | --- | --- | --- | --- |
//! | velocity pursuit | σ' (22) | v_i cos δ_i (37) | σ (21) |
//! | deviated pursuit | σ' (22) | v_i cos δ_i / cos α (51) | σ + α (26) |
//! | proportional navigation | K σ' (29) | v_i cos δ_i / cos ψ (61) | σ + ψ, ψ = M(σ − σ₀) |
//!
//! With feedback, each law commands
//!
//! ```text
//! v = v_law + k_r (r − d)
//! ω = K σ' + k_θ · wrap(θ_ref − θ)        (K = 1 for the pursuits)
//! ```
//!
//! where σ' comes from (16) with the commanded v. The paper's law is the case
//! k_θ = k_r = 0. Why the gains keep the paper's properties:
//!
//! * The heading error e = θ_ref − θ obeys e' = θ_ref' − ω = −k_θ e, because
//!   θ_ref' is exactly the feed-forward term. So e → 0 exponentially and the
//!   manifold θ = θ_ref that the paper assumes (30) becomes attracting instead
//!   of merely invariant.
//! * On that manifold δ_{i+1} = ψ, and (15) gives r' = −k_r cos ψ (r − d), so
//!   r → d exponentially (cos ψ > 0 since |ψ| ≤ 10°).
//! * Where e = 0 and r = d both terms vanish, so the closed-loop motion is
//!   the paper's: the bounds of Props 1, 4, 7 and the tracking of Props 2, 3,
//!   5, 6, 8, 9 hold unchanged. The property tests check this numerically.
//!
//! **Time headway.** Under [`SpacingPolicy::TimeHeadway`] the range to keep
//! grows with the follower's own speed: r_des = d + h·v. Written with the
//! measured speed, v = v_law + k_r (r − d − h·v_meas), the law feeds a
//! delayed copy of its own speed back, which amplifies near ωτ = π. So the
//! law solves the headway for the speed it commands instead:
//!
//! ```text
//! v = v_law + k_r (r − d − h·v)   ⇒   v = (v_law + k_r (r − d)) / (1 + k_r h)
//! ```
//!
//! At rest on a line the predecessor's speed reaches the follower through
//! H(s) = (s + k_r) / ((1 + k_r h) s + k_r), whose gain is below 1 at every
//! frequency once h > 0 (at h = 0 it is exactly 1, and any delay pushes it
//! above). With a loop delay τ it stays at most 1 while
//! k_r h² + 2h(1 − k_r τ) ≥ 2τ, that is h ≳ τ for k_r τ ≪ 1 (docs/string-stability.md
//! derives both). The headway applies to forward motion: a follower backing up
//! (v < 0) keeps d, so the law is continuous through v = 0. It needs k_r > 0,
//! for without spacing feedback nothing acts on the range.
//!
//! **Leader information.** Under [`Topology::LeaderPredecessor`] the follower
//! also hears the convoy leader's odometry and blends its speed v₀ into the
//! feed-forward, weighted by C₁ (PATH's cooperative cruise control, in the
//! speed domain of a kinematic robot):
//!
//! ```text
//! v = (1 − C₁) v_law + C₁ v₀ + k_r (r − d)        (a headway solves for v as above)
//! ```
//!
//! On a line, with u the speed's deviation from v₀ and e = r − d, each pair
//! obeys e' = C₁ u_{i−1} − k_r e and u_i = (1 − C₁) u_{i−1} + k_r e, so
//! u_i = H(s) u_{i−1} with H(s) = ((1 − C₁) s + k_r) / (s + k_r): |H(jω)| < 1
//! at every ω > 0 for 0 < C₁ ≤ 1, at constant distance. The leader's share
//! does not pass down the chain, so a delay τ on the predecessor's link
//! multiplies only the (1 − C₁) part (docs/string-stability.md). Only the
//! speed is fed forward: the heading law, and so the path, stays the
//! predecessor's. While the leader's odometry is stale the follower keeps
//! going on its predecessor alone (C₁ = 0).
//!
//! The default gains, k_θ = k_r = 1 s⁻¹, give one-second time constants:
//! slower than the law's own heading dynamics (v_i/d, 2 s⁻¹ at 1 m/s and
//! d = 0.5 m), so the feedback only removes drift (latency, discretisation,
//! noise, a lost message) and does not fight the law.
//!
//! **Proportional navigation, frame-invariant.** (32) writes θ = K σ with
//! absolute angles, which depends on where the world's x axis points and
//! blows up (61) for a convoy that keeps turning. This crate measures the
//! deviation from the line of sight at the moment the law starts, σ₀:
//! θ_ref = σ + ψ with ψ = M(σ − σ₀), σ unwrapped so it stays continuous. At
//! the start θ = σ, as (30) requires, and ψ' = M σ' keeps ω = K σ' exact.
//! Before cos ψ gets small the law stops with
//! [`CoreError::PnDeviationExceeded`], by default at |ψ| = 10°, the
//! paper's own tolerance α_T for a deviated pursuit.

use crate::angle::{wrap_to_pi, Unwrapper};
use crate::error::{check_range, CoreError, Result};
use crate::kinematics::Relative;
use crate::unicycle::{Command, Pose};
use serde::Serialize;

/// α_T, the largest deviation angle of a deviated pursuit: 10°.
pub const ALPHA_MAX_RAD: f64 = 10.0 * std::f64::consts::PI / 180.0;
/// The largest navigation constant K for a convoy: 1.1 (η_max = 0.1).
pub const K_MAX: f64 = 1.1;
/// Below this range the line of sight is undefined.
pub const MIN_RANGE_M: f64 = 1e-6;

/// Which guidance law a follower uses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "law", rename_all = "snake_case")]
pub enum Law {
    /// θ_{i+1} = σ (21).
    VelocityPursuit,
    /// θ_{i+1} = σ + α (26), α ∈ [−10°, 10°].
    DeviatedPursuit {
        /// The constant deviation α, radians.
        alpha_rad: f64,
    },
    /// ω_{i+1} = K σ' (29), 1 < K ≤ 1.1.
    ProportionalNavigation {
        /// The navigation constant K.
        k: f64,
    },
}

impl Law {
    /// The law's name as written in launch files.
    pub fn name(&self) -> &'static str {
        match self {
            Law::VelocityPursuit => "velocity_pursuit",
            Law::DeviatedPursuit { .. } => "deviated_pursuit",
            Law::ProportionalNavigation { .. } => "proportional_navigation",
        }
    }

    /// Checks α and K against the paper's ranges.
    pub fn validate(&self) -> Result<()> {
        match *self {
            Law::VelocityPursuit => Ok(()),
            Law::DeviatedPursuit { alpha_rad } => check_range(
                "alpha_rad",
                alpha_rad,
                -ALPHA_MAX_RAD,
                ALPHA_MAX_RAD,
                false,
                "[-0.17453, 0.17453] rad (±10°)",
            )
            .map(|_| ()),
            Law::ProportionalNavigation { k } => check_range("k", k, 1.0, K_MAX, true, "(1, 1.1]").map(|_| ()),
        }
    }

    /// The factor K on σ' in ω: 1 for the pursuits.
    #[inline]
    fn los_rate_factor(&self) -> f64 {
        match *self {
            Law::ProportionalNavigation { k } => k,
            _ => 1.0,
        }
    }
}

/// Feedback gains on heading and spacing (docs/laws.md). Zero gains give
/// the paper's pure feed-forward law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Gains {
    /// k_θ, on the heading error wrap(θ_ref − θ), 1/s. Default 1.
    pub k_theta_per_s: f64,
    /// k_r, on the spacing error r − d, 1/s. Default 1.
    pub k_r_per_s: f64,
}

impl Gains {
    /// The paper's law: no feedback.
    pub const PAPER: Gains = Gains { k_theta_per_s: 0.0, k_r_per_s: 0.0 };
    /// The documented defaults.
    pub const DEFAULT: Gains = Gains { k_theta_per_s: 1.0, k_r_per_s: 1.0 };

    /// Checks that both gains are finite and within [0, 50] 1/s.
    pub fn validate(&self) -> Result<()> {
        check_range("k_theta_per_s", self.k_theta_per_s, 0.0, 50.0, false, "[0, 50] 1/s")?;
        check_range("k_r_per_s", self.k_r_per_s, 0.0, 50.0, false, "[0, 50] 1/s")?;
        Ok(())
    }
}

impl Default for Gains {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// How a follower chooses the range it keeps to its predecessor.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
#[serde(tag = "spacing_policy", rename_all = "snake_case")]
pub enum SpacingPolicy {
    /// The paper's: keep d whatever the speed.
    #[default]
    ConstantDistance,
    /// Keep d + h·v, v the follower's own (forward) speed.
    TimeHeadway {
        /// h, seconds.
        headway_secs: f64,
    },
}

impl SpacingPolicy {
    /// The largest headway a launch file may ask for, seconds.
    pub const MAX_HEADWAY_SECS: f64 = 60.0;

    /// The policy's name as written in launch files.
    pub fn name(&self) -> &'static str {
        match self {
            SpacingPolicy::ConstantDistance => "constant_distance",
            SpacingPolicy::TimeHeadway { .. } => "time_headway",
        }
    }

    /// h, seconds: 0 at constant distance.
    #[inline]
    pub fn headway_secs(&self) -> f64 {
        match *self {
            SpacingPolicy::ConstantDistance => 0.0,
            SpacingPolicy::TimeHeadway { headway_secs } => headway_secs,
        }
    }

    /// Checks h.
    pub fn validate(&self) -> Result<()> {
        match *self {
            SpacingPolicy::ConstantDistance => Ok(()),
            SpacingPolicy::TimeHeadway { headway_secs } => {
                check_range("headway_secs", headway_secs, 0.0, Self::MAX_HEADWAY_SECS, false, "[0, 60] s").map(|_| ())
            }
        }
    }
}

/// Whose odometry a follower's speed law feeds forward.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
#[serde(tag = "topology", rename_all = "snake_case")]
pub enum Topology {
    /// The paper's: its predecessor's only.
    #[default]
    Predecessor,
    /// Its predecessor's, and the convoy leader's speed weighted by C₁.
    LeaderPredecessor {
        /// C₁, the convoy leader's share of the speed fed forward, [0, 1].
        leader_weight: f64,
    },
}

impl Topology {
    /// C₁ when a launch file names the topology without a weight: PATH's 0.5.
    pub const DEFAULT_LEADER_WEIGHT: f64 = 0.5;

    /// The topology's name as written in launch files.
    pub fn name(&self) -> &'static str {
        match self {
            Topology::Predecessor => "predecessor",
            Topology::LeaderPredecessor { .. } => "leader_predecessor",
        }
    }

    /// C₁: 0 when only the predecessor is heard.
    #[inline]
    pub fn leader_weight(&self) -> f64 {
        match *self {
            Topology::Predecessor => 0.0,
            Topology::LeaderPredecessor { leader_weight } => leader_weight,
        }
    }

    /// Whether the follower needs the convoy leader's odometry.
    pub fn hears_leader(&self) -> bool {
        matches!(self, Topology::LeaderPredecessor { .. })
    }

    /// Checks C₁.
    pub fn validate(&self) -> Result<()> {
        match *self {
            Topology::Predecessor => Ok(()),
            Topology::LeaderPredecessor { leader_weight } => {
                check_range("leader_weight", leader_weight, 0.0, 1.0, false, "[0, 1]").map(|_| ())
            }
        }
    }
}

/// The spacing error of a follower `range_m` from its predecessor while it
/// moves at `v_mps`: r − (d + h·max(v, 0)). Every measurement of the spacing
/// error (the law, the metrics, the live status line, the report) uses this.
#[inline]
pub fn spacing_error_m(range_m: f64, spacing_m: f64, headway_secs: f64, v_mps: f64) -> f64 {
    if headway_secs == 0.0 {
        range_m - spacing_m
    } else {
        range_m - (spacing_m + headway_secs * v_mps.max(0.0))
    }
}

/// Everything that parameterises one follower's law, validated.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LawParams {
    /// The law.
    pub law: Law,
    /// d, the distance to keep to the leader, metres.
    pub spacing_m: f64,
    /// The feedback gains.
    pub gains: Gains,
    /// For proportional navigation, the largest |M(σ − σ₀)| before the law
    /// refuses to go on, radians. Default 10°.
    pub pn_max_deviation_rad: f64,
    /// What range to keep: d, or d + h·v.
    #[serde(flatten)]
    pub policy: SpacingPolicy,
    /// Whose speed is fed forward: the predecessor's, or the leader's too.
    #[serde(flatten)]
    pub topology: Topology,
}

impl LawParams {
    /// The default limit on proportional navigation's deviation: 10°.
    pub const DEFAULT_PN_MAX_DEVIATION_RAD: f64 = ALPHA_MAX_RAD;

    /// Validated parameters with the default PN limit.
    pub fn new(law: Law, spacing_m: f64, gains: Gains) -> Result<Self> {
        let p = Self {
            law,
            spacing_m,
            gains,
            pn_max_deviation_rad: Self::DEFAULT_PN_MAX_DEVIATION_RAD,
            policy: SpacingPolicy::ConstantDistance,
            topology: Topology::Predecessor,
        };
        p.validate()?;
        Ok(p)
    }

    /// The same parameters under `policy`, validated.
    pub fn with_policy(self, policy: SpacingPolicy) -> Result<Self> {
        let p = Self { policy, ..self };
        p.validate()?;
        Ok(p)
    }

    /// The same parameters with `topology`, validated.
    pub fn with_topology(self, topology: Topology) -> Result<Self> {
        let p = Self { topology, ..self };
        p.validate()?;
        Ok(p)
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        self.law.validate()?;
        check_range("spacing_m", self.spacing_m, 0.0, 1.0e3, true, "(0, 1000] m")?;
        self.gains.validate()?;
        check_range(
            "pn_max_deviation_rad",
            self.pn_max_deviation_rad,
            0.0,
            std::f64::consts::FRAC_PI_4,
            true,
            "(0, 0.7854] rad (up to 45°)",
        )?;
        self.policy.validate()?;
        self.topology.validate()?;
        if self.topology.leader_weight() > 0.0 && self.gains.k_r_per_s <= 0.0 {
            return Err(CoreError::OutOfRange {
                name: "k_r_per_s",
                value: self.gains.k_r_per_s,
                allowed: "(0, 50] 1/s under leader_predecessor (without spacing feedback the leader's speed drifts the range)",
            });
        }
        if matches!(self.policy, SpacingPolicy::TimeHeadway { .. }) && self.gains.k_r_per_s <= 0.0 {
            return Err(CoreError::OutOfRange {
                name: "k_r_per_s",
                value: self.gains.k_r_per_s,
                allowed: "(0, 50] 1/s under time_headway (without spacing feedback nothing keeps the headway)",
            });
        }
        Ok(())
    }
}

/// What a follower knows of its leader: its pose and its velocities
/// (assumption 4 of the paper), possibly measured with noise or estimated.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LeaderObservation {
    /// The leader's pose in the world frame.
    pub pose: Pose,
    /// The leader's linear velocity, m/s.
    pub v_mps: f64,
    /// The leader's angular velocity, rad/s.
    pub omega_radps: f64,
}

/// The law's output and what it saw, for logging and metrics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LawOutput {
    /// The command to send.
    pub command: Command,
    /// The pair's geometry as the law saw it.
    pub relative: Relative,
    /// The deviation from the line of sight the law aims for: 0, α or ψ.
    pub deviation_rad: f64,
    /// wrap(θ_ref − θ), radians.
    pub heading_error_rad: f64,
    /// r − (d + h·max(v, 0)), metres, v the commanded speed: r − d at
    /// constant distance.
    pub spacing_error_m: f64,
}

/// One follower's law with its state (proportional navigation's continuous
/// line-of-sight angle and σ₀).
#[derive(Debug, Clone, PartialEq)]
pub struct Guidance {
    params: LawParams,
    los_unwrapper: Unwrapper,
    los_start_rad: Option<f64>,
}

impl Guidance {
    /// A law that has not run yet.
    pub fn new(params: LawParams) -> Self {
        Self { params, los_unwrapper: Unwrapper::new(), los_start_rad: None }
    }

    /// The current parameters.
    pub fn params(&self) -> &LawParams {
        &self.params
    }

    /// Replaces the parameters; takes effect on the next call. Switching into
    /// proportional navigation starts a new σ₀.
    pub fn set_params(&mut self, params: LawParams) {
        let was_pn = matches!(self.params.law, Law::ProportionalNavigation { .. });
        let is_pn = matches!(params.law, Law::ProportionalNavigation { .. });
        self.params = params;
        if is_pn && !was_pn {
            self.reset();
        }
    }

    /// Forgets σ₀ and the unwrapped angle, as at start-up.
    pub fn reset(&mut self) {
        self.los_unwrapper = Unwrapper::new();
        self.los_start_rad = None;
    }

    /// The command for a follower at `own` behind a leader seen as `leader`.
    ///
    /// `measured_los_rad`, when given, replaces the line-of-sight angle that
    /// the poses imply (a noisy bearing sensor); the range still comes from
    /// the poses.
    ///
    /// `convoy_leader_v_mps` is the convoy leader's speed when the follower
    /// hears it and it is fresh; the law blends it in under
    /// [`Topology::LeaderPredecessor`] and ignores it otherwise.
    #[inline]
    pub fn command(
        &mut self,
        own: &Pose,
        leader: &LeaderObservation,
        measured_los_rad: Option<f64>,
        convoy_leader_v_mps: Option<f64>,
    ) -> Result<LawOutput> {
        let mut rel = Relative::between(own, &leader.pose);
        if let Some(los) = measured_los_rad {
            if !los.is_finite() {
                return Err(CoreError::NonFinite { what: "measured line-of-sight angle" });
            }
            rel = rel.with_los(own, leader.pose.theta_rad, los);
        }
        self.command_from(leader, rel, convoy_leader_v_mps)
    }

    /// [`Guidance::command`] with the geometry already computed: `rel` must be
    /// [`Relative::between`] the follower and `leader.pose` (a caller that needs it
    /// anyway saves computing it twice).
    pub fn command_from(
        &mut self,
        leader: &LeaderObservation,
        rel: Relative,
        convoy_leader_v_mps: Option<f64>,
    ) -> Result<LawOutput> {
        let p = self.params;
        // Also refuses a NaN range.
        if rel.range_m.is_nan() || rel.range_m < MIN_RANGE_M {
            return Err(CoreError::RangeTooSmall { range_m: rel.range_m, min_m: MIN_RANGE_M });
        }
        let deviation_rad = match p.law {
            Law::VelocityPursuit => 0.0,
            Law::DeviatedPursuit { alpha_rad } => alpha_rad,
            Law::ProportionalNavigation { k } => {
                let los = self.los_unwrapper.update(rel.los_rad);
                let start = *self.los_start_rad.get_or_insert(los);
                let turned_rad = los - start;
                let deviation_rad = (k - 1.0) * turned_rad;
                if deviation_rad.abs() > p.pn_max_deviation_rad {
                    return Err(CoreError::PnDeviationExceeded {
                        deviation_rad,
                        limit_rad: p.pn_max_deviation_rad,
                        turned_rad,
                    });
                }
                deviation_rad
            }
        };
        let v_pursuit = leader.v_mps * rel.delta_leader_rad.cos() / deviation_rad.cos();
        let v_law = match (p.topology, convoy_leader_v_mps) {
            (Topology::LeaderPredecessor { leader_weight: c1 }, Some(v0)) => (1.0 - c1) * v_pursuit + c1 * v0,
            _ => v_pursuit,
        };
        let k_r = p.gains.k_r_per_s;
        let (v_mps, spacing_error_m) = match p.policy {
            SpacingPolicy::ConstantDistance => {
                let e = rel.range_m - p.spacing_m;
                (v_law + k_r * e, e)
            }
            SpacingPolicy::TimeHeadway { headway_secs: h } => {
                // v = v_law + k_r (r − d − h·v), solved for v; backing up, h·v is 0.
                let constant = v_law + k_r * (rel.range_m - p.spacing_m);
                let v = if constant > 0.0 { constant / (1.0 + k_r * h) } else { constant };
                (v, spacing_error_m(rel.range_m, p.spacing_m, h, v))
            }
        };
        let los_rate = rel.los_rate_radps(leader.v_mps, v_mps);
        // θ_ref − θ = (σ + deviation) − θ = deviation − δ_{i+1}.
        let heading_error_rad = wrap_to_pi(deviation_rad - rel.delta_follower_rad);
        let omega_radps = p.law.los_rate_factor() * los_rate + p.gains.k_theta_per_s * heading_error_rad;
        Ok(LawOutput {
            command: Command::new(v_mps, omega_radps),
            relative: rel,
            deviation_rad,
            heading_error_rad,
            spacing_error_m,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(x: f64, y: f64, th: f64, v: f64) -> LeaderObservation {
        LeaderObservation { pose: Pose::new(x, y, th), v_mps: v, omega_radps: 0.0 }
    }

    #[test]
    fn pursuit_behind_a_straight_leader_copies_it() {
        let params = LawParams::new(Law::VelocityPursuit, 0.5, Gains::PAPER).expect("valid");
        let mut g = Guidance::new(params);
        let out = g.command(&Pose::new(0.0, 0.0, 0.0), &obs(0.5, 0.0, 0.0, 1.0), None, None).expect("ok");
        assert!((out.command.v_mps - 1.0).abs() < 1e-12);
        assert!(out.command.omega_radps.abs() < 1e-12);
    }

    #[test]
    fn ranges_are_enforced() {
        assert!(Law::DeviatedPursuit { alpha_rad: 0.2 }.validate().is_err());
        assert!(Law::DeviatedPursuit { alpha_rad: -0.17 }.validate().is_ok());
        assert!(Law::ProportionalNavigation { k: 1.0 }.validate().is_err());
        assert!(Law::ProportionalNavigation { k: 1.1 }.validate().is_ok());
        assert!(Law::ProportionalNavigation { k: f64::NAN }.validate().is_err());
        assert!(LawParams::new(Law::VelocityPursuit, 0.0, Gains::PAPER).is_err());
        let err = LawParams::new(Law::VelocityPursuit, 0.5, Gains { k_theta_per_s: -1.0, k_r_per_s: 0.0 });
        assert!(matches!(err, Err(CoreError::OutOfRange { name: "k_theta_per_s", .. })));
    }

    #[test]
    fn pn_refuses_before_the_cosine_gets_small() {
        let params = LawParams::new(Law::ProportionalNavigation { k: 1.1 }, 1.0, Gains::PAPER).expect("valid");
        let mut g = Guidance::new(params);
        let own = Pose::new(0.0, 0.0, 0.0);
        // Walk the leader around the follower: σ turns, ψ = 0.1 (σ − σ₀) grows.
        let mut err = None;
        for step in 0..200 {
            let a = 0.05 * f64::from(step);
            match g.command(&own, &obs(a.cos(), a.sin(), a + 1.5, 1.0), None, None) {
                Ok(out) => assert!(out.deviation_rad.abs() <= ALPHA_MAX_RAD),
                Err(e) => {
                    err = Some((a, e));
                    break;
                }
            }
        }
        let (a, e) = err.expect("the law must refuse");
        assert!(matches!(e, CoreError::PnDeviationExceeded { .. }));
        // 10° / M = 1.745 rad of line-of-sight turn.
        assert!((a - 1.745).abs() < 0.06, "{a}");
        assert!(e.to_string().contains("proportional navigation"));
    }

    #[test]
    fn pn_is_continuous_across_the_branch_cut() {
        let params = LawParams::new(Law::ProportionalNavigation { k: 1.01 }, 1.0, Gains::PAPER).expect("valid");
        let mut g = Guidance::new(params);
        let own = Pose::new(0.0, 0.0, 0.0);
        // Line of sight starts just below π and crosses to −π.
        let before = g.command(&own, &obs(-1.0, 0.01, 3.1, 1.0), None, None).expect("ok");
        let after = g.command(&own, &obs(-1.0, -0.01, 3.1, 1.0), None, None).expect("ok");
        assert!(before.deviation_rad.abs() < 1e-12);
        assert!((after.deviation_rad - 0.01 * 0.02).abs() < 1e-5, "{}", after.deviation_rad);
    }

    #[test]
    fn feedback_pulls_heading_and_spacing() {
        let params = LawParams::new(Law::VelocityPursuit, 0.5, Gains::DEFAULT).expect("valid");
        let mut g = Guidance::new(params);
        // Leader 1 m ahead, stopped; follower pointing 0.3 rad off the line of sight.
        let out = g.command(&Pose::new(0.0, 0.0, 0.3), &obs(1.0, 0.0, 0.0, 0.0), None, None).expect("ok");
        assert!((out.spacing_error_m - 0.5).abs() < 1e-12);
        assert!(out.command.v_mps > 0.0);
        assert!(out.command.omega_radps < 0.0);
    }

    fn headway(h: f64) -> LawParams {
        LawParams::new(Law::VelocityPursuit, 0.5, Gains::DEFAULT)
            .and_then(|p| p.with_policy(SpacingPolicy::TimeHeadway { headway_secs: h }))
            .expect("valid")
    }

    #[test]
    fn a_time_headway_solves_for_the_speed_it_commands() {
        let mut g = Guidance::new(headway(0.5));
        // 1.2 m behind a leader at 1 m/s: v = (1 + 1·(1.2 − 0.5)) / (1 + 0.5).
        let out = g.command(&Pose::new(0.0, 0.0, 0.0), &obs(1.2, 0.0, 0.0, 1.0), None, None).expect("ok");
        assert!((out.command.v_mps - 1.7 / 1.5).abs() < 1e-12);
        assert!((out.spacing_error_m - (1.2 - 0.5 - 0.5 * out.command.v_mps)).abs() < 1e-12);
        // At d + h·v it holds v, with no error.
        let out = g.command(&Pose::new(0.0, 0.0, 0.0), &obs(1.0, 0.0, 0.0, 1.0), None, None).expect("ok");
        assert!((out.command.v_mps - 1.0).abs() < 1e-12 && out.spacing_error_m.abs() < 1e-12);
        // Backing up it keeps d, continuously through v = 0.
        let out = g.command(&Pose::new(0.0, 0.0, 0.0), &obs(0.3, 0.0, 0.0, 0.0), None, None).expect("ok");
        assert!((out.command.v_mps + 0.2).abs() < 1e-12, "{}", out.command.v_mps);
        let out = g.command(&Pose::new(0.0, 0.0, 0.0), &obs(0.5, 0.0, 0.0, 0.0), None, None).expect("ok");
        assert_eq!(out.command.v_mps, 0.0);
    }

    #[test]
    fn a_time_headway_needs_spacing_feedback_and_a_headway_in_range() {
        let p = LawParams::new(Law::VelocityPursuit, 0.5, Gains::PAPER).expect("valid");
        let err = p.with_policy(SpacingPolicy::TimeHeadway { headway_secs: 0.5 }).expect_err("k_r = 0");
        assert!(err.to_string().contains("time_headway"), "{err}");
        let p = LawParams::new(Law::VelocityPursuit, 0.5, Gains::DEFAULT).expect("valid");
        for h in [-0.1, 61.0, f64::NAN] {
            assert!(p.with_policy(SpacingPolicy::TimeHeadway { headway_secs: h }).is_err(), "{h}");
        }
        assert_eq!(spacing_error_m(1.0, 0.5, 0.0, 3.0), 0.5, "h = 0 ignores the speed");
    }
    #[test]
    fn leader_information_blends_the_convoy_leaders_speed_into_the_feed_forward() {
        let base = LawParams::new(Law::VelocityPursuit, 0.5, Gains::DEFAULT).expect("valid");
        let lp = base.with_topology(Topology::LeaderPredecessor { leader_weight: 0.25 }).expect("valid");
        let own = Pose::new(0.0, 0.0, 0.0);
        // The predecessor 0.6 m ahead at 1 m/s, the convoy leader at 2 m/s: the
        // feed-forward is 0.75 · 1 + 0.25 · 2, plus k_r (r − d) = 0.1.
        let mut g = Guidance::new(lp);
        let out = g.command(&own, &obs(0.6, 0.0, 0.0, 1.0), None, Some(2.0)).expect("ok");
        assert!((out.command.v_mps - (1.25 + 0.1)).abs() < 1e-12, "{out:?}");
        // Without a fresh leader speed, the predecessor alone.
        let out = g.command(&own, &obs(0.6, 0.0, 0.0, 1.0), None, None).expect("ok");
        assert!((out.command.v_mps - 1.1).abs() < 1e-12, "{out:?}");
        // The paper's topology ignores a leader speed given.
        let out = Guidance::new(base).command(&own, &obs(0.6, 0.0, 0.0, 1.0), None, Some(2.0)).expect("ok");
        assert!((out.command.v_mps - 1.1).abs() < 1e-12, "{out:?}");
        // Under a headway the blend is solved for the speed like the rest: (1.25 + 0.1) / (1 + 0.5).
        let both = lp.with_policy(SpacingPolicy::TimeHeadway { headway_secs: 0.5 }).expect("valid");
        let out = Guidance::new(both).command(&own, &obs(0.6, 0.0, 0.0, 1.0), None, Some(2.0)).expect("ok");
        assert!((out.command.v_mps - 1.35 / 1.5).abs() < 1e-12, "{out:?}");
        let err = base.with_topology(Topology::LeaderPredecessor { leader_weight: 1.5 }).expect_err("above 1");
        assert!(err.to_string().contains("leader_weight"), "{err}");
    }
}

//! The relative kinematics between a leader R_i and its follower R_{i+1},
//! equations (12)-(18).

use crate::angle::wrap_to_pi;
use crate::unicycle::Pose;
use serde::Serialize;

/// The geometry of one leader–follower pair, seen from the follower.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Relative {
    /// r, the distance from follower to leader (12), metres.
    pub range_m: f64,
    /// σ, the line-of-sight angle from follower to leader (13), radians in (−π, π].
    pub los_rad: f64,
    /// δ_i = θ_i − σ, the leader's lead angle (17), wrapped.
    pub delta_leader_rad: f64,
    /// δ_{i+1} = θ_{i+1} − σ, the follower's angle to the line of sight (18), wrapped.
    pub delta_follower_rad: f64,
}

impl Relative {
    /// The geometry from the two poses. The line-of-sight angle may be
    /// replaced by a measured one with [`Relative::with_los`].
    #[inline]
    pub fn between(follower: &Pose, leader: &Pose) -> Self {
        let dx = leader.x_m - follower.x_m;
        let dy = leader.y_m - follower.y_m;
        let los_rad = dy.atan2(dx);
        Self {
            range_m: dx.hypot(dy),
            los_rad,
            delta_leader_rad: wrap_to_pi(leader.theta_rad - los_rad),
            delta_follower_rad: wrap_to_pi(follower.theta_rad - los_rad),
        }
    }

    /// The same pair with another line-of-sight angle (a measured one).
    pub fn with_los(&self, follower: &Pose, leader_theta_rad: f64, los_rad: f64) -> Self {
        Self {
            range_m: self.range_m,
            los_rad,
            delta_leader_rad: wrap_to_pi(leader_theta_rad - los_rad),
            delta_follower_rad: wrap_to_pi(follower.theta_rad - los_rad),
        }
    }

    /// r' from (15): v_i cos δ_i − v_{i+1} cos δ_{i+1}, m/s.
    #[inline]
    pub fn range_rate_mps(&self, v_leader_mps: f64, v_follower_mps: f64) -> f64 {
        v_leader_mps * self.delta_leader_rad.cos() - v_follower_mps * self.delta_follower_rad.cos()
    }

    /// σ' from (16): (v_i sin δ_i − v_{i+1} sin δ_{i+1}) / r, rad/s.
    ///
    /// This is how every law gets σ' (docs/laws.md): computed from the
    /// speeds and angles, never by differencing a noisy σ.
    #[inline]
    pub fn los_rate_radps(&self, v_leader_mps: f64, v_follower_mps: f64) -> f64 {
        (v_leader_mps * self.delta_leader_rad.sin() - v_follower_mps * self.delta_follower_rad.sin()) / self.range_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::unicycle::{exact_step, Command};

    #[test]
    fn geometry_of_a_simple_pair() {
        let rel = Relative::between(&Pose::new(0.0, 0.0, 0.0), &Pose::new(0.0, 2.0, 0.0));
        assert!((rel.range_m - 2.0).abs() < 1e-12);
        assert!((rel.los_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((rel.delta_leader_rad + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn rates_match_finite_differences() {
        let f = Pose::new(0.1, -0.2, 0.4);
        let l = Pose::new(1.0, 0.5, 1.1);
        let (vf, vl) = (0.8, 1.2);
        let rel = Relative::between(&f, &l);
        let h = 1e-6;
        let f2 = exact_step(&f, Command::new(vf, 0.0), h);
        let l2 = exact_step(&l, Command::new(vl, 0.0), h);
        let rel2 = Relative::between(&f2, &l2);
        let r_dot = (rel2.range_m - rel.range_m) / h;
        let s_dot = (rel2.los_rad - rel.los_rad) / h;
        assert!((r_dot - rel.range_rate_mps(vl, vf)).abs() < 1e-5);
        assert!((s_dot - rel.los_rate_radps(vl, vf)).abs() < 1e-5);
    }
}

//! A Kalman filter that estimates the leader's position and velocity from a
//! follower's noisy readings (the paper's conclusion mentions one; notes,
//! item 7).
//!
//! State x = [x, y, vₓ, v_y] in the world frame. The prediction turns the
//! velocity at the leader's measured ω over the step (a coordinated-turn
//! model with known turn rate), so a circling leader is not lagged; that
//! model is still linear in the state. Measurements are the leader position
//! that the range and the noisy bearing imply, and the velocity from the
//! leader's noisy speed and heading. The bearing noise is across the line of
//! sight, so the position's covariance is rotated into it.

use crate::error::{check_range, Result};
use crate::law::LeaderObservation;
use crate::noise::NoiseParams;
use crate::unicycle::Pose;
use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use serde::Serialize;

/// Tuning of the leader filter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FilterParams {
    /// Spectral density of the leader's unmodelled acceleration, m²/s³.
    /// Default 0.5.
    pub process_noise_m2ps3: f64,
    /// Standard deviation assumed for the bearing, radians.
    pub los_std_rad: f64,
    /// Standard deviation assumed for the range, metres. Default 0.005.
    pub range_std_m: f64,
    /// Standard deviation assumed for the leader's speed, m/s.
    pub speed_std_mps: f64,
    /// Standard deviation assumed for the leader's heading, radians.
    pub heading_std_rad: f64,
}

/// Floors keep the measurement covariance invertible when a sensor is perfect.
const MIN_POS_STD_M: f64 = 1e-3;
const MIN_VEL_STD_MPS: f64 = 1e-3;

impl FilterParams {
    /// Tuning that matches a sensor with `noise`.
    pub fn for_noise(noise: &NoiseParams) -> Self {
        Self {
            process_noise_m2ps3: 0.5,
            los_std_rad: noise.los_std_rad(),
            range_std_m: 0.005,
            speed_std_mps: noise.speed_std_mps,
            heading_std_rad: noise.heading_std_rad,
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        check_range("process_noise_m2ps3", self.process_noise_m2ps3, 0.0, 1.0e3, true, "(0, 1000] m²/s³")?;
        check_range("los_std_rad", self.los_std_rad, 0.0, 1.0, false, "[0, 1] rad")?;
        check_range("range_std_m", self.range_std_m, 0.0, 10.0, false, "[0, 10] m")?;
        check_range("speed_std_mps", self.speed_std_mps, 0.0, 10.0, false, "[0, 10] m/s")?;
        check_range("heading_std_rad", self.heading_std_rad, 0.0, 1.0, false, "[0, 1] rad")?;
        Ok(())
    }
}

/// The filter itself.
#[derive(Debug, Clone, PartialEq)]
pub struct LeaderFilter {
    params: FilterParams,
    state: Option<(Vector4<f64>, Matrix4<f64>)>,
}

/// One reading of the leader, in the form the filter takes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderMeasurement {
    /// Range from the follower, metres.
    pub range_m: f64,
    /// Measured line-of-sight angle, radians.
    pub los_rad: f64,
    /// Measured speed, m/s.
    pub v_mps: f64,
    /// Measured heading, radians.
    pub theta_rad: f64,
    /// Measured turn rate, rad/s.
    pub omega_radps: f64,
}

impl LeaderFilter {
    /// A filter that has seen nothing yet.
    pub fn new(params: FilterParams) -> Self {
        Self { params, state: None }
    }

    /// Forgets everything.
    pub fn reset(&mut self) {
        self.state = None;
    }

    /// Replaces the tuning; the estimate is kept.
    pub fn set_params(&mut self, params: FilterParams) {
        self.params = params;
    }

    /// The tuning.
    pub fn params(&self) -> &FilterParams {
        &self.params
    }

    /// Predicts over `dt_secs` (when it has a state), then corrects with `m`
    /// taken from a follower at `own`, and returns the estimated leader.
    pub fn update(&mut self, own: &Pose, m: &LeaderMeasurement, dt_secs: f64) -> LeaderObservation {
        let (sin_s, cos_s) = m.los_rad.sin_cos();
        let (sin_h, cos_h) = m.theta_rad.sin_cos();
        let z =
            Vector4::new(own.x_m + m.range_m * cos_s, own.y_m + m.range_m * sin_s, m.v_mps * cos_h, m.v_mps * sin_h);
        let r = self.measurement_covariance(m, (sin_s, cos_s), (sin_h, cos_h));
        let (x, p) = match self.state {
            None => (z, r),
            Some((x, p)) => {
                let (f, q) = self.transition(m.omega_radps, dt_secs);
                let x = f * x;
                let p = f * p * f.transpose() + q;
                // H = I: every state component is measured.
                let s = p + r;
                match s.try_inverse() {
                    Some(s_inv) => {
                        let k = p * s_inv;
                        let x = x + k * (z - x);
                        let i_k = Matrix4::identity() - k;
                        // Joseph form keeps P symmetric and positive.
                        let p = i_k * p * i_k.transpose() + k * r * k.transpose();
                        (x, p)
                    }
                    None => (z, r),
                }
            }
        };
        self.state = Some((x, p));
        self.estimate(x, m)
    }

    fn estimate(&self, x: Vector4<f64>, m: &LeaderMeasurement) -> LeaderObservation {
        let speed = x[2].hypot(x[3]);
        // Heading from the estimated velocity, kept on the side of the
        // measured heading (a reversing leader keeps its sign of v).
        let (theta_rad, v_mps) = if speed > 1e-3 {
            let dir = x[3].atan2(x[2]);
            let turn = crate::angle::wrap_to_pi(dir - m.theta_rad);
            if turn.abs() <= std::f64::consts::FRAC_PI_2 {
                (m.theta_rad + turn, speed)
            } else {
                (m.theta_rad + crate::angle::wrap_to_pi(turn + std::f64::consts::PI), -speed)
            }
        } else {
            (m.theta_rad, speed)
        };
        LeaderObservation { pose: Pose::new(x[0], x[1], theta_rad), v_mps, omega_radps: m.omega_radps }
    }

    fn measurement_covariance(&self, m: &LeaderMeasurement, los: (f64, f64), head: (f64, f64)) -> Matrix4<f64> {
        let p = &self.params;
        let along = p.range_std_m.max(MIN_POS_STD_M);
        let across = (m.range_m * p.los_std_rad).max(MIN_POS_STD_M);
        let pos = rotated(los, along * along, across * across);
        let v_along = p.speed_std_mps.max(MIN_VEL_STD_MPS);
        let v_across = (m.v_mps.abs() * p.heading_std_rad).max(MIN_VEL_STD_MPS);
        let vel = rotated(head, v_along * v_along, v_across * v_across);
        let mut r = Matrix4::zeros();
        r.fixed_view_mut::<2, 2>(0, 0).copy_from(&pos);
        r.fixed_view_mut::<2, 2>(2, 2).copy_from(&vel);
        r
    }

    fn transition(&self, omega_radps: f64, dt: f64) -> (Matrix4<f64>, Matrix4<f64>) {
        let a = omega_radps * dt;
        let (s, c) = a.sin_cos();
        // Position advances by B v, velocity turns by R(ω dt).
        let b = if a.abs() < 1e-9 {
            Matrix2::new(dt, -0.5 * a * dt, 0.5 * a * dt, dt)
        } else {
            Matrix2::new(s, -(1.0 - c), 1.0 - c, s) / omega_radps
        };
        let rot = Matrix2::new(c, -s, s, c);
        let mut f = Matrix4::identity();
        f.fixed_view_mut::<2, 2>(0, 2).copy_from(&b);
        f.fixed_view_mut::<2, 2>(2, 2).copy_from(&rot);
        let qd = self.params.process_noise_m2ps3;
        let (q11, q12, q22) = (qd * dt.powi(3) / 3.0, qd * dt * dt / 2.0, qd * dt);
        let mut q = Matrix4::zeros();
        for axis in 0..2 {
            q[(axis, axis)] = q11;
            q[(axis, axis + 2)] = q12;
            q[(axis + 2, axis)] = q12;
            q[(axis + 2, axis + 2)] = q22;
        }
        (f, q)
    }
}

/// The covariance with variances `along` and `across` a unit direction (sin, cos).
fn rotated((sin, cos): (f64, f64), along: f64, across: f64) -> Matrix2<f64> {
    let u = Vector2::new(cos, sin);
    let n = Vector2::new(-sin, cos);
    u * u.transpose() * along + n * n.transpose() * across
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::{LosNoise, Rng};

    #[test]
    fn averages_bearing_noise_on_a_straight_leader() {
        let noise = NoiseParams { los: LosNoise::Random { std_rad: 0.1 }, ..Default::default() };
        let mut f = LeaderFilter::new(FilterParams::for_noise(&noise));
        let mut rng = Rng::seeded(3);
        let own = Pose::new(0.0, 0.0, 0.0);
        let (mut raw_sq, mut est_sq) = (0.0, 0.0);
        let dt = 0.01;
        for k in 0..2000 {
            // Leader 1 m ahead of a follower that moves with it; both at 1 m/s.
            let t = f64::from(k) * dt;
            let own = Pose::new(own.x_m + t, 0.0, 0.0);
            let n = 0.1 * rng.standard_normal();
            let m = LeaderMeasurement { range_m: 1.0, los_rad: n, v_mps: 1.0, theta_rad: 0.0, omega_radps: 0.0 };
            let est = f.update(&own, &m, dt);
            if k > 200 {
                raw_sq += n.sin().powi(2);
                est_sq += est.pose.y_m.powi(2);
            }
        }
        assert!(est_sq < 0.1 * raw_sq, "filtered {est_sq} vs raw {raw_sq}");
    }
}

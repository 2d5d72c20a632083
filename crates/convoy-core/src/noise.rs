//! Sensor noise (Example 7, equation (75)) and the seeded random source
//! behind it.
//!
//! The generator is xoshiro256** seeded through SplitMix64, written out here
//! so that a seed gives the same numbers on every platform and every version
//! of this crate's dependencies: determinism is a contract of the simulator.

use crate::error::{check_range, Result};
use serde::Serialize;

/// A small, fast, seeded pseudo-random generator (xoshiro256**).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rng {
    s: [u64; 4],
}

impl Rng {
    /// A generator whose whole stream is fixed by `seed`.
    pub fn seeded(seed: u64) -> Self {
        let mut sm = seed;
        let mut next = || {
            sm = sm.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = sm;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        Self { s: [next(), next(), next(), next()] }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// A uniform sample in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A standard normal sample (Box–Muller; one of the pair is used so the
    /// stream stays simple to reason about).
    pub fn standard_normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]: ln is finite
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// The noise n(t) on the measured line-of-sight angle, σ_M = σ + n (75).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum LosNoise {
    /// A perfect bearing sensor.
    #[default]
    None,
    /// White Gaussian noise, seeded.
    Random {
        /// Its standard deviation, radians.
        std_rad: f64,
    },
    /// n = factor · σ; the paper's second case is factor = 1/3.
    Proportional {
        /// The factor.
        factor: f64,
    },
}

/// All the measurement noise one follower sees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct NoiseParams {
    /// Noise on the line-of-sight angle.
    pub los: LosNoise,
    /// Standard deviation of white noise on the leader's measured speed, m/s.
    pub speed_std_mps: f64,
    /// Standard deviation of white noise on the leader's measured heading, radians.
    pub heading_std_rad: f64,
}

impl NoiseParams {
    /// True when nothing is noisy.
    pub fn is_none(&self) -> bool {
        self.los == LosNoise::None && self.speed_std_mps == 0.0 && self.heading_std_rad == 0.0
    }

    /// Checks every standard deviation and factor.
    pub fn validate(&self) -> Result<()> {
        match self.los {
            LosNoise::None => {}
            LosNoise::Random { std_rad } => {
                check_range("std_rad", std_rad, 0.0, 1.0, false, "[0, 1] rad")?;
            }
            LosNoise::Proportional { factor } => {
                check_range("factor", factor, -1.0, 1.0, false, "[-1, 1]")?;
            }
        }
        check_range("speed_std_mps", self.speed_std_mps, 0.0, 10.0, false, "[0, 10] m/s")?;
        check_range("heading_std_rad", self.heading_std_rad, 0.0, 1.0, false, "[0, 1] rad")?;
        Ok(())
    }

    /// The standard deviation a filter should assume for the bearing.
    pub fn los_std_rad(&self) -> f64 {
        match self.los {
            LosNoise::None => 0.0,
            LosNoise::Random { std_rad } => std_rad,
            // A bias, not a random error: a filter cannot remove it; give it a
            // nominal spread of a quarter of the factor times π/2.
            LosNoise::Proportional { factor } => factor.abs() * std::f64::consts::FRAC_PI_8,
        }
    }
}

/// A follower's noisy sensor: parameters and its own random stream.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseSource {
    params: NoiseParams,
    rng: Rng,
}

/// One noisy reading of the leader.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// σ_M, radians.
    pub los_rad: f64,
    /// n, the noise added to σ, radians.
    pub los_noise_rad: f64,
    /// The leader's measured speed, m/s.
    pub v_mps: f64,
    /// The leader's measured heading, radians.
    pub theta_rad: f64,
}

impl NoiseSource {
    /// A sensor with its own seed.
    pub fn new(params: NoiseParams, seed: u64) -> Self {
        Self { params, rng: Rng::seeded(seed) }
    }

    /// The parameters.
    pub fn params(&self) -> &NoiseParams {
        &self.params
    }

    /// Replaces the parameters; the random stream goes on.
    pub fn set_params(&mut self, params: NoiseParams) {
        self.params = params;
    }

    /// Reads the true σ, speed and heading through the sensor. Draws from the
    /// random stream in a fixed order, so a seed fixes every reading.
    pub fn read(&mut self, los_rad: f64, v_mps: f64, theta_rad: f64) -> Reading {
        let p = self.params;
        let los_noise_rad = match p.los {
            LosNoise::None => 0.0,
            LosNoise::Random { std_rad } => std_rad * self.rng.standard_normal(),
            LosNoise::Proportional { factor } => factor * los_rad,
        };
        let v_noise = if p.speed_std_mps > 0.0 { p.speed_std_mps * self.rng.standard_normal() } else { 0.0 };
        let th_noise = if p.heading_std_rad > 0.0 { p.heading_std_rad * self.rng.standard_normal() } else { 0.0 };
        Reading {
            los_rad: los_rad + los_noise_rad,
            los_noise_rad,
            v_mps: v_mps + v_noise,
            theta_rad: theta_rad + th_noise,
        }
    }
}

/// Mixes a base seed and a robot index into that robot's own seed.
pub fn robot_seed(base_seed: u64, robot: usize) -> u64 {
    let mut r = Rng::seeded(base_seed ^ (robot as u64).wrapping_mul(0xA24B_AED4_963E_E407));
    r.next_u64()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream() {
        let mut a = Rng::seeded(7);
        let mut b = Rng::seeded(7);
        for _ in 0..100 {
            assert_eq!(a.next_u64(), b.next_u64());
        }
        assert_ne!(Rng::seeded(7).next_u64(), Rng::seeded(8).next_u64());
    }

    #[test]
    fn normal_has_unit_variance() {
        let mut r = Rng::seeded(1);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let x = r.standard_normal();
            s += x;
            s2 += x * x;
        }
        let mean = s / f64::from(n);
        let var = s2 / f64::from(n) - mean * mean;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.01, "{var}");
    }

    #[test]
    fn proportional_noise_is_a_third_of_sigma() {
        let mut src = NoiseSource::new(
            NoiseParams { los: LosNoise::Proportional { factor: 1.0 / 3.0 }, ..Default::default() },
            0,
        );
        let r = src.read(0.9, 1.0, 0.0);
        assert!((r.los_rad - 1.2).abs() < 1e-12);
        assert!((r.v_mps - 1.0).abs() < 1e-15);
    }
}

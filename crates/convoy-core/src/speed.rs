//! How fast the leader travels its path: a speed profile over the
//! trajectory's own speed v₀.
//!
//! A [`Trajectory`] fixes the path at its constant speed v₀. A profile moves
//! the leader along that same path with a speed v(t) whose distance s(t) is
//! known in closed form: the leader at time t is where the constant-speed
//! script is at path time τ = s(t)/v₀. Every trajectory keeps its shape (a
//! circle its radius, a path of lines and arcs its corners); only the pace
//! changes. These are the excitations the string-stability literature uses:
//! a sine of speed for the frequency response, and steps for stop-and-go
//! and braking.

use crate::error::{check_range, CoreError, Result};
use crate::trajectory::Trajectory;
use crate::unicycle::Command;
use serde::Serialize;
use std::f64::consts::TAU;

/// One change of a [`SpeedProfile::Steps`] profile.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SpeedStep {
    /// When the leader starts changing speed, seconds.
    pub t_secs: f64,
    /// The speed it changes to, m/s.
    pub v_mps: f64,
}

/// A piece of constant acceleration of a steps profile, from its start on
/// (made by [`SpeedProfile::steps`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Piece {
    t_secs: f64,
    s_m: f64,
    v_mps: f64,
    a_mps2: f64,
}

/// How the leader's speed varies over its trajectory's v₀.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
#[serde(tag = "profile", rename_all = "snake_case")]
pub enum SpeedProfile {
    /// v₀ throughout (every trajectory's default).
    #[default]
    Constant,
    /// v(t) = v₀ + A sin(2π t / T), A ≤ v₀ so that it never reverses.
    Sine {
        /// A, m/s.
        amplitude_mps: f64,
        /// T, seconds.
        period_secs: f64,
    },
    /// From v₀, at each step's time the speed ramps at `accel_mps2` to the
    /// step's speed (a later step takes over a ramp still running).
    Steps {
        /// The ramps' |dv/dt|, m/s².
        accel_mps2: f64,
        /// The changes, in time order.
        steps: Vec<SpeedStep>,
        /// The profile as pieces of constant acceleration: build the profile
        /// with [`SpeedProfile::steps`]; without pieces it keeps v₀.
        #[serde(skip)]
        pieces: Vec<Piece>,
    },
}

impl SpeedProfile {
    /// A steps profile from `v0_mps`, validated.
    pub fn steps(v0_mps: f64, accel_mps2: f64, steps: Vec<SpeedStep>) -> Result<Self> {
        check_range("accel_mps2", accel_mps2, 0.0, 100.0, true, "(0, 100] m/s²")?;
        let mut last_t = 0.0;
        for s in &steps {
            check_range("t_secs", s.t_secs, last_t, 1.0e6, false, "[0, 1e6] s, in increasing order")?;
            check_range("v_mps", s.v_mps, 0.0, 100.0, false, "[0, 100] m/s (a leader does not reverse)")?;
            last_t = s.t_secs;
        }
        let mut pieces = vec![Piece { t_secs: 0.0, s_m: 0.0, v_mps: v0_mps, a_mps2: 0.0 }];
        for (k, step) in steps.iter().enumerate() {
            let p = *pieces.last().expect("one piece at least");
            let (s, v) = p.at(step.t_secs);
            let a = accel_mps2.copysign(step.v_mps - v);
            let reached = step.t_secs + (step.v_mps - v).abs() / accel_mps2;
            pieces.push(Piece { t_secs: step.t_secs, s_m: s, v_mps: v, a_mps2: if step.v_mps == v { 0.0 } else { a } });
            let next = steps.get(k + 1).map_or(f64::INFINITY, |n| n.t_secs);
            if step.v_mps != v && reached < next {
                let ramp = *pieces.last().expect("just pushed");
                let (s, _) = ramp.at(reached);
                pieces.push(Piece { t_secs: reached, s_m: s, v_mps: step.v_mps, a_mps2: 0.0 });
            }
        }
        Ok(SpeedProfile::Steps { accel_mps2, steps, pieces })
    }

    /// The profile's name as written in launch files.
    pub fn name(&self) -> &'static str {
        match self {
            SpeedProfile::Constant => "constant",
            SpeedProfile::Sine { .. } => "sine",
            SpeedProfile::Steps { .. } => "steps",
        }
    }

    /// The frequency a sine drives the speed at, Hz.
    pub fn excitation_hz(&self) -> Option<f64> {
        match self {
            SpeedProfile::Sine { amplitude_mps, period_secs } if *amplitude_mps > 0.0 => Some(1.0 / period_secs),
            _ => None,
        }
    }

    /// Checks the profile against the trajectory's speed `v0_mps`.
    pub fn validate(&self, v0_mps: f64) -> Result<()> {
        match self {
            SpeedProfile::Constant => Ok(()),
            _ if v0_mps <= 0.0 => Err(CoreError::OutOfRange {
                name: "v_mps",
                value: v0_mps,
                allowed: "(0, 100] m/s under a speed profile (the path is the one travelled at v_mps)",
            }),
            SpeedProfile::Sine { amplitude_mps, period_secs } => {
                check_range("amplitude_mps", *amplitude_mps, 0.0, v0_mps, false, "[0, v_mps] m/s (speeds stay ≥ 0)")?;
                check_range("period_secs", *period_secs, 0.0, 1.0e6, true, "(0, 1e6] s")?;
                Ok(())
            }
            SpeedProfile::Steps { accel_mps2, steps, .. } => {
                Self::steps(v0_mps, *accel_mps2, steps.clone()).map(|_| ())
            }
        }
    }

    /// s(t), the distance travelled after `t_secs` along a path whose
    /// constant speed is `v0_mps`, metres.
    pub fn distance_m(&self, v0_mps: f64, t_secs: f64) -> f64 {
        match self {
            SpeedProfile::Constant => v0_mps * t_secs,
            SpeedProfile::Sine { amplitude_mps, period_secs } => {
                let w = TAU / period_secs;
                v0_mps * t_secs + amplitude_mps / w * (1.0 - (w * t_secs).cos())
            }
            SpeedProfile::Steps { pieces, .. } => {
                let k = pieces.partition_point(|p| p.t_secs <= t_secs).saturating_sub(1);
                pieces.get(k).map_or(v0_mps * t_secs, |p| p.at(t_secs).0)
            }
        }
    }

    /// v(t), m/s.
    pub fn speed_mps(&self, v0_mps: f64, t_secs: f64) -> f64 {
        match self {
            SpeedProfile::Constant => v0_mps,
            SpeedProfile::Sine { amplitude_mps, period_secs } => {
                v0_mps + amplitude_mps * (TAU * t_secs / period_secs).sin()
            }
            SpeedProfile::Steps { pieces, .. } => {
                let k = pieces.partition_point(|p| p.t_secs <= t_secs).saturating_sub(1);
                pieces.get(k).map_or(v0_mps, |p| p.at(t_secs).1)
            }
        }
    }

    /// The path time τ = s(t)/v₀ at which the constant-speed script has
    /// travelled as far as this profile at `t_secs`.
    fn path_time_secs(&self, path: &Trajectory, t_secs: f64) -> f64 {
        self.distance_m(path.speed_mps(), t_secs) / path.speed_mps()
    }

    /// The constant command that moves the leader exactly from its state at
    /// `t_secs` to its state at `t_secs + dt_secs` along `path`, at this pace.
    pub fn command_over(&self, path: &Trajectory, t_secs: f64, dt_secs: f64) -> Command {
        if *self == SpeedProfile::Constant {
            return path.command_over(t_secs, dt_secs);
        }
        let (a, b) = (self.path_time_secs(path, t_secs), self.path_time_secs(path, t_secs + dt_secs));
        Command::new(
            (path.distance_m(b) - path.distance_m(a)) / dt_secs,
            (path.turn_rad(b) - path.turn_rad(a)) / dt_secs,
        )
    }

    /// Whether a leader on `path` at this pace has reached the path's end by
    /// `t_secs` (never, for the unending paths).
    pub fn ended(&self, path: &Trajectory, t_secs: f64) -> bool {
        match path.end_secs() {
            None => false,
            Some(end) if *self == SpeedProfile::Constant => t_secs >= end,
            Some(end) => self.path_time_secs(path, t_secs) >= end,
        }
    }
}

impl Piece {
    /// Distance and speed at `t_secs` (not before the piece).
    fn at(&self, t_secs: f64) -> (f64, f64) {
        let dt = t_secs - self.t_secs;
        (self.s_m + self.v_mps * dt + 0.5 * self.a_mps2 * dt * dt, self.v_mps + self.a_mps2 * dt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sine_travels_its_mean_speed_over_each_period() {
        let p = SpeedProfile::Sine { amplitude_mps: 0.5, period_secs: 8.0 };
        p.validate(1.0).expect("valid");
        assert!((p.distance_m(1.0, 16.0) - 16.0).abs() < 1e-12);
        assert!((p.speed_mps(1.0, 2.0) - 1.5).abs() < 1e-12);
        let err = SpeedProfile::Sine { amplitude_mps: 1.5, period_secs: 8.0 }.validate(1.0).expect_err("reverses");
        assert!(err.to_string().contains("amplitude_mps"), "{err}");
    }

    #[test]
    fn steps_ramp_at_the_acceleration_and_a_later_step_takes_over() {
        // Stop and go: 1 m/s, brake at 10 s to 0 at 2 m/s², go at 20 s back to 1.
        let steps = vec![SpeedStep { t_secs: 10.0, v_mps: 0.0 }, SpeedStep { t_secs: 20.0, v_mps: 1.0 }];
        let p = SpeedProfile::steps(1.0, 2.0, steps).expect("valid");
        assert_eq!(p.speed_mps(1.0, 9.0), 1.0);
        assert!((p.speed_mps(1.0, 10.25) - 0.5).abs() < 1e-12);
        assert_eq!(p.speed_mps(1.0, 15.0), 0.0);
        // 10 m, then 0.25 m braking, then 0.25 m speeding up, then 1 m/s.
        assert!((p.distance_m(1.0, 15.0) - 10.25).abs() < 1e-12);
        assert!((p.distance_m(1.0, 25.0) - (10.5 + 4.5)).abs() < 1e-12);
        // A step before the ramp ends takes over from the speed reached.
        let steps = vec![SpeedStep { t_secs: 1.0, v_mps: 3.0 }, SpeedStep { t_secs: 1.5, v_mps: 1.0 }];
        let p = SpeedProfile::steps(1.0, 1.0, steps).expect("valid");
        assert!((p.speed_mps(1.0, 1.5) - 1.5).abs() < 1e-12);
        assert!((p.speed_mps(1.0, 2.0) - 1.0).abs() < 1e-12);
        assert_eq!(p.speed_mps(1.0, 9.0), 1.0);
    }

    #[test]
    fn bad_steps_are_refused_with_the_field() {
        let back = vec![SpeedStep { t_secs: 5.0, v_mps: 1.0 }, SpeedStep { t_secs: 4.0, v_mps: 1.0 }];
        let err = SpeedProfile::steps(1.0, 1.0, back).expect_err("out of order");
        assert!(matches!(err, CoreError::OutOfRange { name: "t_secs", .. }), "{err}");
        let negative = vec![SpeedStep { t_secs: 5.0, v_mps: -1.0 }];
        assert!(matches!(SpeedProfile::steps(1.0, 1.0, negative), Err(CoreError::OutOfRange { name: "v_mps", .. })));
        assert!(SpeedProfile::steps(1.0, 0.0, vec![]).is_err());
        let at_rest = SpeedProfile::Sine { amplitude_mps: 0.0, period_secs: 1.0 };
        assert!(matches!(at_rest.validate(0.0), Err(CoreError::OutOfRange { name: "v_mps", .. })));
    }

    #[test]
    fn the_path_keeps_its_shape_at_any_pace() {
        // A circle of radius 2 at a varying speed: every step turns by the
        // distance over the radius.
        let path = Trajectory::Circle { v_mps: 1.0, omega_radps: 0.5 };
        let p = SpeedProfile::Sine { amplitude_mps: 0.8, period_secs: 5.0 };
        for k in 0..500 {
            let c = p.command_over(&path, f64::from(k) * 0.01, 0.01);
            assert!((c.omega_radps - c.v_mps / 2.0).abs() < 1e-9, "{c:?}");
        }
        assert_eq!(SpeedProfile::Constant.command_over(&path, 3.0, 0.01), path.command_over(3.0, 0.01));
    }
}

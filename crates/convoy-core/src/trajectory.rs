//! The lead robot's scripted motions: a circle, a sinusoid, a spiral and a
//! path of lines and arcs.
//!
//! Each trajectory knows in closed form how far the leader has travelled,
//! s(t), and how far it has turned, Θ(t) = θ(t) − θ(0). The command over a
//! step is the exact mean (Δs/Δt, ΔΘ/Δt), so a leader integrated with
//! [`crate::exact_step`] stays on its script whatever the rate.

use crate::error::{check_range, CoreError, Result};
use crate::unicycle::Command;
use serde::Serialize;
use std::f64::consts::TAU;

/// One piece of a [`Trajectory::Segments`] path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Segment {
    /// A straight line.
    Line {
        /// Its length, metres.
        length_m: f64,
    },
    /// A circular arc: positive angles turn left (counter-clockwise).
    Arc {
        /// Its radius, metres.
        radius_m: f64,
        /// How far it turns, radians; the sign gives the direction.
        angle_rad: f64,
    },
}

impl Segment {
    fn length_m(&self) -> f64 {
        match *self {
            Segment::Line { length_m } => length_m,
            Segment::Arc { radius_m, angle_rad } => radius_m * angle_rad.abs(),
        }
    }

    /// Heading change after travelling `s` metres into the segment.
    fn turn_at(&self, s_m: f64) -> f64 {
        match *self {
            Segment::Line { .. } => 0.0,
            Segment::Arc { radius_m, angle_rad } => angle_rad.signum() * s_m / radius_m,
        }
    }
}

/// How the leader R₀ moves.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "trajectory", rename_all = "snake_case")]
pub enum Trajectory {
    /// Constant v and ω: a circle of radius |v/ω| (Example 1).
    Circle {
        /// Speed, m/s.
        v_mps: f64,
        /// Turn rate, rad/s; positive turns counter-clockwise.
        omega_radps: f64,
    },
    /// θ₀(t) = θ₀(0) + A sin(2π t / T) at constant speed (Example 2).
    Sinusoid {
        /// Speed, m/s.
        v_mps: f64,
        /// A, radians.
        amplitude_rad: f64,
        /// T, seconds.
        period_secs: f64,
    },
    /// Curvature κ(t) = κ₀ e^{λ t} at constant speed (Examples 3, 6): λ < 0
    /// unwinds outwards, λ > 0 winds inwards.
    Spiral {
        /// Speed, m/s.
        v_mps: f64,
        /// κ₀, 1/m; positive turns counter-clockwise.
        curvature_per_m: f64,
        /// λ, 1/s.
        curvature_rate_per_s: f64,
    },
    /// Lines and arcs at constant speed (Example 5). The leader stops at the end.
    Segments {
        /// Speed, m/s.
        v_mps: f64,
        /// The pieces, in order.
        segments: Vec<Segment>,
    },
}

impl Trajectory {
    /// The trajectory's name as written in launch files.
    pub fn name(&self) -> &'static str {
        match self {
            Trajectory::Circle { .. } => "circle",
            Trajectory::Sinusoid { .. } => "sinusoid",
            Trajectory::Spiral { .. } => "spiral",
            Trajectory::Segments { .. } => "segments",
        }
    }

    /// Checks every parameter's range.
    pub fn validate(&self) -> Result<()> {
        let speed = |v| check_range("v_mps", v, 0.0, 100.0, false, "[0, 100] m/s");
        match self {
            Trajectory::Circle { v_mps, omega_radps } => {
                speed(*v_mps)?;
                check_range("omega_radps", *omega_radps, -100.0, 100.0, false, "[-100, 100] rad/s")?;
            }
            Trajectory::Sinusoid { v_mps, amplitude_rad, period_secs } => {
                speed(*v_mps)?;
                check_range("amplitude_rad", *amplitude_rad, 0.0, std::f64::consts::PI, false, "[0, π] rad")?;
                check_range("period_secs", *period_secs, 0.0, 1.0e6, true, "(0, 1e6] s")?;
            }
            Trajectory::Spiral { v_mps, curvature_per_m, curvature_rate_per_s } => {
                speed(*v_mps)?;
                check_range("curvature_per_m", *curvature_per_m, -1.0e3, 1.0e3, false, "[-1000, 1000] 1/m")?;
                check_range("curvature_rate_per_s", *curvature_rate_per_s, -10.0, 10.0, false, "[-10, 10] 1/s")?;
            }
            Trajectory::Segments { v_mps, segments } => {
                speed(*v_mps)?;
                if segments.is_empty() {
                    return Err(CoreError::OutOfRange {
                        name: "segments",
                        value: 0.0,
                        allowed: "at least one segment",
                    });
                }
                for seg in segments {
                    match *seg {
                        Segment::Line { length_m } => {
                            check_range("length_m", length_m, 0.0, 1.0e6, true, "(0, 1e6] m")?;
                        }
                        Segment::Arc { radius_m, angle_rad } => {
                            check_range("radius_m", radius_m, 0.0, 1.0e6, true, "(0, 1e6] m")?;
                            check_range(
                                "angle_rad",
                                angle_rad.abs(),
                                0.0,
                                100.0 * TAU,
                                true,
                                "non-zero, |angle| ≤ 200π rad",
                            )?;
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// The nominal speed, m/s.
    pub fn speed_mps(&self) -> f64 {
        match self {
            Trajectory::Circle { v_mps, .. }
            | Trajectory::Sinusoid { v_mps, .. }
            | Trajectory::Spiral { v_mps, .. }
            | Trajectory::Segments { v_mps, .. } => *v_mps,
        }
    }

    /// For a circle, its radius |v/ω|, metres.
    pub fn circle_radius_m(&self) -> Option<f64> {
        match *self {
            Trajectory::Circle { v_mps, omega_radps } if omega_radps != 0.0 => Some((v_mps / omega_radps).abs()),
            _ => None,
        }
    }

    /// s(t), the distance travelled after `t_secs`, metres.
    pub fn distance_m(&self, t_secs: f64) -> f64 {
        let s = self.speed_mps() * t_secs;
        match self {
            Trajectory::Segments { segments, .. } => s.min(segments.iter().map(Segment::length_m).sum()),
            _ => s,
        }
    }

    /// Θ(t) = θ(t) − θ(0), the heading change after `t_secs`, radians.
    pub fn turn_rad(&self, t_secs: f64) -> f64 {
        match self {
            Trajectory::Circle { omega_radps, .. } => omega_radps * t_secs,
            Trajectory::Sinusoid { amplitude_rad, period_secs, .. } => {
                amplitude_rad * (TAU * t_secs / period_secs).sin()
            }
            Trajectory::Spiral { v_mps, curvature_per_m, curvature_rate_per_s } => {
                let rate = *curvature_rate_per_s;
                if rate.abs() < 1e-12 {
                    v_mps * curvature_per_m * t_secs
                } else {
                    v_mps * curvature_per_m * (rate * t_secs).exp_m1() / rate
                }
            }
            Trajectory::Segments { segments, .. } => {
                let mut left = self.distance_m(t_secs);
                let mut turned = 0.0;
                for seg in segments {
                    let len = seg.length_m();
                    let here = left.min(len);
                    turned += seg.turn_at(here);
                    left -= here;
                    if left <= 0.0 {
                        break;
                    }
                }
                turned
            }
        }
    }

    /// The total duration of a path that ends, seconds; `None` for the
    /// unending ones.
    pub fn end_secs(&self) -> Option<f64> {
        match self {
            Trajectory::Segments { v_mps, segments } if *v_mps > 0.0 => {
                Some(segments.iter().map(Segment::length_m).sum::<f64>() / v_mps)
            }
            _ => None,
        }
    }

    /// The constant command that moves the leader exactly from its scripted
    /// state at `t_secs` to its scripted state at `t_secs + dt_secs`, in
    /// distance and heading.
    pub fn command_over(&self, t_secs: f64, dt_secs: f64) -> Command {
        let t1 = t_secs + dt_secs;
        Command::new(
            (self.distance_m(t1) - self.distance_m(t_secs)) / dt_secs,
            (self.turn_rad(t1) - self.turn_rad(t_secs)) / dt_secs,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::unicycle::{exact_step, Pose};

    fn drive(tr: &Trajectory, secs: f64, dt: f64) -> Pose {
        let mut p = Pose::default();
        let steps = (secs / dt).round() as u32;
        for k in 0..steps {
            p = exact_step(&p, tr.command_over(f64::from(k) * dt, dt), dt);
        }
        p
    }

    #[test]
    fn circle_closes() {
        let tr = Trajectory::Circle { v_mps: 1.0, omega_radps: 0.5 };
        let p = drive(&tr, TAU / 0.5, TAU / 0.5 / 1000.0);
        assert!(p.x_m.abs() < 1e-9 && p.y_m.abs() < 1e-9);
    }

    #[test]
    fn square_of_lines_and_arcs_closes_at_any_rate() {
        let mut segments = Vec::new();
        for _ in 0..4 {
            segments.push(Segment::Line { length_m: 2.0 });
            segments.push(Segment::Arc { radius_m: 0.5, angle_rad: std::f64::consts::FRAC_PI_2 });
        }
        let tr = Trajectory::Segments { v_mps: 1.0, segments };
        let end = tr.end_secs().expect("ends");
        // A step that straddles a line and an arc moves on one arc with the
        // right length and turn, so each of the 8 corners is cut by O(v² dt²).
        for dt in [0.01, 0.0137, 0.1] {
            let tol = 8.0 * dt * dt;
            let p = drive(&tr, end + 1.0, dt);
            assert!(p.x_m.abs() < tol && p.y_m.abs() < tol, "dt {dt}: {p:?}");
            assert!((p.theta_rad - TAU).abs() < 1e-9);
        }
    }

    #[test]
    fn sinusoid_heading_follows_its_formula() {
        let tr = Trajectory::Sinusoid { v_mps: 1.0, amplitude_rad: 0.8, period_secs: 10.0 };
        let p = drive(&tr, 2.5, 0.01);
        assert!((p.theta_rad - 0.8).abs() < 1e-9);
    }

    #[test]
    fn spiral_curvature_decays() {
        let tr = Trajectory::Spiral { v_mps: 1.0, curvature_per_m: 1.0, curvature_rate_per_s: -0.1 };
        let w0 = tr.command_over(0.0, 0.01).omega_radps;
        let w1 = tr.command_over(10.0, 0.01).omega_radps;
        assert!((w1 / w0 - (-1.0_f64).exp()).abs() < 1e-3);
    }

    #[test]
    fn validation_names_the_field() {
        let tr = Trajectory::Sinusoid { v_mps: 1.0, amplitude_rad: 0.8, period_secs: 0.0 };
        assert!(matches!(tr.validate(), Err(CoreError::OutOfRange { name: "period_secs", .. })));
        let tr = Trajectory::Segments { v_mps: 1.0, segments: vec![] };
        assert!(tr.validate().is_err());
    }
}

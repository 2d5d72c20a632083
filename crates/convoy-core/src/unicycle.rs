//! The unicycle robot of equation (1): x' = v cos θ, y' = v sin θ, θ' = ω,
//! its exact integration over one step, and per-robot limits.

use serde::Serialize;

/// Where a robot is in the world frame. θ is continuous: it is not wrapped,
/// so a robot that turns twice has θ = 4π. Differences are wrapped where used.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Pose {
    /// x in the world frame, metres.
    pub x_m: f64,
    /// y in the world frame, metres.
    pub y_m: f64,
    /// Heading from the world x axis, radians, continuous.
    pub theta_rad: f64,
}

impl Pose {
    /// A pose from its parts.
    pub const fn new(x_m: f64, y_m: f64, theta_rad: f64) -> Self {
        Self { x_m, y_m, theta_rad }
    }

    /// Distance to another pose's position, metres.
    pub fn distance_to(&self, other: &Pose) -> f64 {
        (other.x_m - self.x_m).hypot(other.y_m - self.y_m)
    }

    /// True when every field is finite.
    pub fn is_finite(&self) -> bool {
        self.x_m.is_finite() && self.y_m.is_finite() && self.theta_rad.is_finite()
    }
}

/// The inputs of a unicycle: linear and angular velocity.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Command {
    /// Linear velocity along the heading, m/s.
    pub v_mps: f64,
    /// Angular velocity, rad/s, counter-clockwise positive.
    pub omega_radps: f64,
}

impl Command {
    /// The command that stops a robot.
    pub const STOP: Command = Command { v_mps: 0.0, omega_radps: 0.0 };

    /// A command from its parts.
    pub const fn new(v_mps: f64, omega_radps: f64) -> Self {
        Self { v_mps, omega_radps }
    }

    /// True when both fields are finite.
    pub fn is_finite(&self) -> bool {
        self.v_mps.is_finite() && self.omega_radps.is_finite()
    }
}

/// Below this |ω dt| the arc is replaced by its Taylor expansion, which is
/// exact to rounding there and avoids dividing by a tiny ω.
const STRAIGHT_LINE_TURN_RAD: f64 = 1e-6;

/// Integrates (1) exactly over `dt_secs` at a constant command.
///
/// The robot moves on a circular arc of radius v/ω, or a straight line when
/// ω = 0. Unlike Euler's method the result does not depend on how the
/// interval is cut into steps, so simulations barely depend on the rate.
#[inline]
pub fn exact_step(pose: &Pose, command: Command, dt_secs: f64) -> Pose {
    let dtheta = command.omega_radps * dt_secs;
    let distance = command.v_mps * dt_secs;
    let (sin0, cos0) = pose.theta_rad.sin_cos();
    let (dx, dy) = if dtheta.abs() < STRAIGHT_LINE_TURN_RAD {
        // Chord of a nearly straight arc, to second order in dθ.
        let half = 0.5 * dtheta;
        (distance * (cos0 - half * sin0), distance * (sin0 + half * cos0))
    } else {
        let (sin1, cos1) = (pose.theta_rad + dtheta).sin_cos();
        let radius = distance / dtheta;
        (radius * (sin1 - sin0), radius * (cos0 - cos1))
    };
    Pose { x_m: pose.x_m + dx, y_m: pose.y_m + dy, theta_rad: pose.theta_rad + dtheta }
}

/// The constant command that [`exact_step`] turns `from` into `to` over
/// `dt_secs`, if one does: the inverse of one exact step. The heading's
/// change is taken wrapped (a step turns less than half a revolution), so
/// `from` and `to` may come from wrapped angles, as from a quaternion. When
/// no command joins them to within `tolerance_m` (a pose that jumped, reset
/// or teleported, or two poses more than one step apart), `None`.
///
/// A monitor that receives each robot's pose every step (`/tf`) recovers
/// the velocity the plant applied over it, which the robot's odometry also
/// carries, without taking every odometry sample:
///
/// ```
/// use convoy_core::{command_between, exact_step, Command, Pose};
/// let from = Pose::new(3.0, -1.0, 2.9);
/// let to = exact_step(&from, Command::new(0.8, -0.4), 0.01);
/// let c = command_between(&from, &to, 0.01, 1e-9).expect("one step");
/// assert!((c.v_mps - 0.8).abs() < 1e-9 && (c.omega_radps + 0.4).abs() < 1e-9);
/// // A pose that moved sideways was not moved by any command.
/// assert_eq!(command_between(&from, &Pose::new(3.0, -1.0 + 0.01, 2.9), 0.01, 1e-6), None);
/// ```
pub fn command_between(from: &Pose, to: &Pose, dt_secs: f64, tolerance_m: f64) -> Option<Command> {
    if !(dt_secs > 0.0 && from.is_finite() && to.is_finite()) {
        return None;
    }
    let dtheta = crate::angle::wrap_to_pi(to.theta_rad - from.theta_rad);
    let (dx, dy) = (to.x_m - from.x_m, to.y_m - from.y_m);
    // The chord one metre of travel makes, in the shape exact_step gives it:
    // the displacement is this direction times the distance travelled.
    let (sin0, cos0) = from.theta_rad.sin_cos();
    let (ux, uy) = if dtheta.abs() < STRAIGHT_LINE_TURN_RAD {
        let half = 0.5 * dtheta;
        (cos0 - half * sin0, sin0 + half * cos0)
    } else {
        let (sin1, cos1) = (from.theta_rad + dtheta).sin_cos();
        ((sin1 - sin0) / dtheta, (cos0 - cos1) / dtheta)
    };
    let distance = (dx * ux + dy * uy) / (ux * ux + uy * uy);
    let off_m = (dx - distance * ux).hypot(dy - distance * uy);
    (off_m <= tolerance_m).then(|| Command::new(distance / dt_secs, dtheta / dt_secs))
}

/// What a robot can physically do. Infinite values mean "no limit".
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Limits {
    /// Largest |v|, m/s.
    pub v_max_mps: f64,
    /// Largest |ω|, rad/s.
    pub omega_max_radps: f64,
    /// Largest |dv/dt|, m/s².
    pub accel_max_mps2: f64,
    /// Largest |dω/dt|, rad/s².
    pub angular_accel_max_radps2: f64,
}

impl Limits {
    /// No limit on anything.
    pub const UNLIMITED: Limits = Limits {
        v_max_mps: f64::INFINITY,
        omega_max_radps: f64::INFINITY,
        accel_max_mps2: f64::INFINITY,
        angular_accel_max_radps2: f64::INFINITY,
    };

    /// Clamps a requested command to what the robot can do this step, given
    /// the command it applied on the previous step. Returns the command and
    /// whether anything had to be clamped.
    #[inline]
    pub fn saturate(&self, requested: Command, previous: Command, dt_secs: f64) -> (Command, bool) {
        let dv = self.accel_max_mps2 * dt_secs;
        let dw = self.angular_accel_max_radps2 * dt_secs;
        let v = clamp(requested.v_mps, previous.v_mps - dv, previous.v_mps + dv);
        let v = clamp(v, -self.v_max_mps, self.v_max_mps);
        let w = clamp(requested.omega_radps, previous.omega_radps - dw, previous.omega_radps + dw);
        let w = clamp(w, -self.omega_max_radps, self.omega_max_radps);
        let applied = Command::new(v, w);
        (applied, applied != requested)
    }
}

impl Default for Limits {
    fn default() -> Self {
        Self::UNLIMITED
    }
}

/// `f64::clamp` panics when lo > hi; with limits that cannot happen, but a
/// NaN must not panic either, so this is written out.
#[inline]
fn clamp(x: f64, lo: f64, hi: f64) -> f64 {
    if x < lo {
        lo
    } else if x > hi {
        hi
    } else {
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn command_between_inverts_an_exact_step_for_any_command_and_heading() {
        let dt = 0.01;
        for &(v, w) in &[(1.0, 0.0), (-0.5, 0.0), (0.8, 1e-7), (1.2, -0.6), (-2.0, 3.0), (0.0, 1.5), (0.0, 0.0)] {
            for k in 0..24 {
                // Headings of several turns, as the plant's continuous θ;
                // `to` read back wrapped, as from a quaternion.
                let from = Pose::new(40.0 - k as f64, -25.0 + 2.0 * k as f64, -7.0 + 0.61 * k as f64);
                let mut to = exact_step(&from, Command::new(v, w), dt);
                to.theta_rad = crate::angle::wrap_to_pi(to.theta_rad);
                let c = command_between(&from, &to, dt, 1e-9).expect("one step");
                assert!((c.v_mps - v).abs() < 1e-9 && (c.omega_radps - w).abs() < 1e-9, "{v} {w} {k}: {c:?}");
            }
        }
    }

    #[test]
    fn command_between_refuses_poses_no_step_joins() {
        let from = Pose::new(1.0, 2.0, 0.3);
        // Two steps of a changing command, and a jump back to the start of a reset.
        let two = exact_step(&exact_step(&from, Command::new(1.0, 0.0), 0.01), Command::new(1.0, 2.0), 0.01);
        assert_eq!(command_between(&from, &two, 0.01, 1e-6), None);
        assert_eq!(command_between(&Pose::new(9.0, 9.0, 1.0), &Pose::new(0.0, 0.0, 0.0), 0.01, 1e-6), None);
        assert_eq!(command_between(&from, &Pose::new(f64::NAN, 0.0, 0.0), 0.01, 1e-6), None);
        assert_eq!(command_between(&from, &from, 0.0, 1e-6), None);
    }

    #[test]
    fn straight_line() {
        let p = exact_step(&Pose::new(1.0, 2.0, 0.0), Command::new(2.0, 0.0), 0.5);
        assert_eq!(p, Pose::new(2.0, 2.0, 0.0));
    }

    #[test]
    fn full_circle_returns_home() {
        // v = 1, ω = 1: radius 1, a full turn takes 2π s.
        let mut p = Pose::new(0.0, 0.0, 0.0);
        let steps = 1000;
        let dt = 2.0 * PI / f64::from(steps);
        for _ in 0..steps {
            p = exact_step(&p, Command::new(1.0, 1.0), dt);
        }
        assert!(p.x_m.abs() < 1e-9 && p.y_m.abs() < 1e-9, "{p:?}");
        assert!((p.theta_rad - 2.0 * PI).abs() < 1e-9);
    }

    #[test]
    fn step_size_does_not_matter_at_constant_command() {
        let c = Command::new(1.3, -0.7);
        let one = exact_step(&Pose::default(), c, 2.0);
        let mut many = Pose::default();
        for _ in 0..200 {
            many = exact_step(&many, c, 0.01);
        }
        assert!(one.distance_to(&many) < 1e-12);
    }

    #[test]
    fn tiny_turn_matches_the_arc() {
        // Just under the threshold, the expansion agrees with the arc formula.
        let pose = Pose::new(0.0, 0.0, 0.3);
        let (v, w, dt) = (1.0, 0.9e-6 / 0.05, 0.05);
        let p = exact_step(&pose, Command::new(v, w), dt);
        let radius = v / w;
        let ax = radius * ((0.3 + w * dt).sin() - 0.3_f64.sin());
        let ay = radius * (0.3_f64.cos() - (0.3 + w * dt).cos());
        assert!((p.x_m - ax).abs() < 1e-9 && (p.y_m - ay).abs() < 1e-9);
    }

    #[test]
    fn saturation_clamps_and_reports() {
        let lim = Limits { v_max_mps: 1.0, omega_max_radps: 0.5, ..Limits::UNLIMITED };
        let (c, sat) = lim.saturate(Command::new(2.0, -3.0), Command::STOP, 0.01);
        assert_eq!(c, Command::new(1.0, -0.5));
        assert!(sat);
        let (c, sat) = lim.saturate(Command::new(0.5, 0.1), Command::STOP, 0.01);
        assert_eq!(c, Command::new(0.5, 0.1));
        assert!(!sat);
    }

    #[test]
    fn acceleration_limit_ramps() {
        let lim = Limits { accel_max_mps2: 1.0, ..Limits::UNLIMITED };
        let (c, sat) = lim.saturate(Command::new(5.0, 0.0), Command::new(1.0, 0.0), 0.1);
        assert!((c.v_mps - 1.1).abs() < 1e-12);
        assert!(sat);
    }
}

//! The plant, sans-io: it takes each robot's commands with the time they
//! arrived, and on each tick applies the robot's limits and the command
//! timeout and integrates exactly. Non-finite commands are rejected and
//! counted here; they never reach a robot's state. The ROS plant node and
//! the offline simulator both run this.
//!
//! A tick is two steps, so the simulator can observe between them:
//! [`Plant::apply`] decides the command a robot applies from now on (the
//! last fresh request, limited), and [`Plant::integrate`] moves the robot
//! over one period with it. The node applies then integrates each robot and
//! publishes its odometry ([`Plant::tick`]); the simulator applies every
//! robot in turn, lets the next follower compute, and integrates last.

use crate::error::{check_range, Result};
use crate::metrics::RobotSample;
use crate::unicycle::{exact_step, Command, Limits, Pose};

/// One robot as the plant holds it.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantRobot {
    /// Where it is.
    pub pose: Pose,
    /// The command it applies (after limits).
    pub applied: Command,
    /// The last command it was sent.
    pub requested: Command,
    /// When that command arrived, nanoseconds (the plant's clock).
    pub received_nanos: Option<i64>,
    /// Its last command is older than the timeout (or it has none): it stops.
    pub timed_out: bool,
    /// Whether the limits clamped the last applied command.
    pub saturated: bool,
    /// Its limits.
    pub limits: Limits,
    /// Non-finite commands rejected.
    pub rejected: u64,
    /// Applied commands the limits clamped.
    pub saturated_count: u64,
}

/// News from a tick, for the node's log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantEvent {
    /// A robot's commands stopped arriving; it stops.
    TimedOut {
        /// Which robot.
        robot: usize,
    },
    /// A robot's commands arrive again; it moves.
    Moving {
        /// Which robot.
        robot: usize,
    },
}

/// A non-finite command, refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rejected {
    /// Which robot it was for.
    pub robot: usize,
    /// How many that robot has had refused so far.
    pub count: u64,
}

/// Every robot of a convoy, integrated at a fixed rate.
#[derive(Debug, Clone)]
pub struct Plant {
    robots: Vec<PlantRobot>,
    initial: Vec<Pose>,
    dt_secs: f64,
    cmd_timeout_nanos: i64,
    ticks: u64,
}

impl Plant {
    /// Robots at `initial` with `limits` (one each), stepped at `rate_hz`; a
    /// robot whose last command is older than `cmd_timeout_secs` stops.
    pub fn new(initial: Vec<Pose>, limits: &[Limits], rate_hz: f64, cmd_timeout_secs: f64) -> Result<Self> {
        check_range("rate_hz", rate_hz, 0.0, 1.0e5, true, "(0, 100000] Hz")?;
        check_range("cmd_timeout_secs", cmd_timeout_secs, 0.0, 1.0e6, true, "(0, 1e6] s")?;
        let robots = initial.iter().zip(limits).map(|(p, l)| Self::fresh(*p, *l)).collect();
        Ok(Self {
            robots,
            initial,
            dt_secs: 1.0 / rate_hz,
            cmd_timeout_nanos: (cmd_timeout_secs * 1e9).round() as i64,
            ticks: 0,
        })
    }

    fn fresh(pose: Pose, limits: Limits) -> PlantRobot {
        PlantRobot {
            pose,
            applied: Command::STOP,
            requested: Command::STOP,
            received_nanos: None,
            timed_out: true,
            saturated: false,
            limits,
            rejected: 0,
            saturated_count: 0,
        }
    }

    /// The robots, leader first.
    pub fn robots(&self) -> &[PlantRobot] {
        &self.robots
    }

    /// Moves a robot by hand (a test's initial error).
    pub fn set_pose(&mut self, robot: usize, pose: Pose) {
        self.robots[robot].pose = pose;
    }

    /// Takes a command for `robot` that arrived at `received_nanos`; a
    /// non-finite one is refused and counted, and the last good one stays.
    pub fn command(&mut self, robot: usize, command: Command, received_nanos: i64) -> Result<(), Rejected> {
        let r = &mut self.robots[robot];
        if !command.is_finite() {
            r.rejected += 1;
            return Err(Rejected { robot, count: r.rejected });
        }
        r.requested = command;
        r.received_nanos = Some(received_nanos);
        Ok(())
    }

    /// Decides what `robot` applies from `now_nanos` on: its last command if
    /// it is fresh, zero if not, through its limits. Returns its sample (the
    /// pose now and the command from now) and any change of its state.
    pub fn apply(&mut self, robot: usize, now_nanos: i64) -> (RobotSample, Option<PlantEvent>) {
        let timeout = self.cmd_timeout_nanos;
        let first_tick = self.ticks == 0;
        let r = &mut self.robots[robot];
        let fresh = r.received_nanos.is_some_and(|at| now_nanos - at <= timeout);
        let event = if !fresh && !r.timed_out && r.received_nanos.is_some() {
            Some(PlantEvent::TimedOut { robot })
        } else if fresh && r.timed_out && !first_tick {
            Some(PlantEvent::Moving { robot })
        } else {
            None
        };
        r.timed_out = !fresh;
        let requested = if fresh { r.requested } else { Command::STOP };
        let (applied, saturated) = r.limits.saturate(requested, r.applied, self.dt_secs);
        r.applied = applied;
        r.saturated = saturated;
        r.saturated_count += u64::from(saturated);
        (RobotSample { pose: r.pose, command: applied, saturated }, event)
    }

    /// Moves `robot` over one period with the command it applies.
    pub fn integrate(&mut self, robot: usize) {
        let r = &mut self.robots[robot];
        r.pose = exact_step(&r.pose, r.applied, self.dt_secs);
    }

    /// Ends a tick (after every robot was applied and integrated).
    pub fn end_tick(&mut self) {
        self.ticks += 1;
    }

    /// One tick of the ROS plant at `now_nanos`: each robot applies its
    /// command and (after the first tick) is integrated over the period that
    /// just passed, so the command computed from one tick's odometry moves
    /// the robot to the next. `each` sees every robot's new state.
    pub fn tick(&mut self, now_nanos: i64, mut each: impl FnMut(usize, &PlantRobot, Option<PlantEvent>)) {
        let integrate = self.ticks > 0;
        for i in 0..self.robots.len() {
            let (_, event) = self.apply(i, now_nanos);
            if integrate {
                self.integrate(i);
            }
            each(i, &self.robots[i], event);
        }
        self.end_tick();
    }

    /// Every robot back at its initial pose, stopped and without a command,
    /// as at start-up; the rejection counts stay.
    pub fn reset(&mut self) {
        for (r, p) in self.robots.iter_mut().zip(&self.initial) {
            let (rejected, saturated_count) = (r.rejected, r.saturated_count);
            *r = Self::fresh(*p, r.limits);
            r.rejected = rejected;
            r.saturated_count = saturated_count;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: i64 = 1_000_000;

    fn plant(limits: Limits) -> Plant {
        Plant::new(vec![Pose::new(0.0, 0.0, 0.0)], &[limits], 100.0, 0.3).expect("valid")
    }

    #[test]
    fn a_fresh_command_moves_the_robot_and_a_stale_one_stops_it() {
        let mut p = plant(Limits::UNLIMITED);
        p.command(0, Command::new(1.0, 0.0), 0).expect("finite");
        let mut events = Vec::new();
        for k in 0..=40 {
            p.tick(k * 10 * MS, |_, _, e| events.extend(e));
        }
        // Moving for 300 ms of the 400 (the first tick only applies), then stopped.
        assert!((p.robots()[0].pose.x_m - 0.30).abs() < 1e-9, "{:?}", p.robots()[0]);
        assert_eq!(events, vec![PlantEvent::TimedOut { robot: 0 }]);
        assert_eq!(p.robots()[0].applied, Command::STOP);
        p.command(0, Command::new(1.0, 0.0), 410 * MS).expect("finite");
        p.tick(410 * MS, |_, _, e| events.extend(e));
        assert_eq!(events.last(), Some(&PlantEvent::Moving { robot: 0 }));
    }

    #[test]
    fn non_finite_commands_are_refused_and_the_last_good_one_stays() {
        let mut p = plant(Limits::UNLIMITED);
        p.command(0, Command::new(0.5, 0.0), 0).expect("finite");
        assert_eq!(p.command(0, Command::new(f64::NAN, 0.0), MS), Err(Rejected { robot: 0, count: 1 }));
        assert_eq!(p.command(0, Command::new(0.0, f64::INFINITY), MS), Err(Rejected { robot: 0, count: 2 }));
        let (s, _) = p.apply(0, 2 * MS);
        assert_eq!(s.command, Command::new(0.5, 0.0));
        assert!(p.robots()[0].pose.is_finite());
    }

    #[test]
    fn limits_clamp_and_are_counted_and_reset_restores_the_start() {
        let mut p = plant(Limits { v_max_mps: 0.2, ..Limits::UNLIMITED });
        p.command(0, Command::new(1.0, 0.0), 0).expect("finite");
        for k in 0..10 {
            p.tick(k * 10 * MS, |_, _, _| {});
        }
        assert_eq!(p.robots()[0].applied.v_mps, 0.2);
        assert_eq!(p.robots()[0].saturated_count, 10);
        p.reset();
        assert_eq!(p.robots()[0].pose, Pose::new(0.0, 0.0, 0.0));
        assert_eq!(p.robots()[0].received_nanos, None);
        assert_eq!(p.robots()[0].saturated_count, 10);
    }
}

//! The pure core of convoy: the unicycle model, the relative kinematics, the
//! paper's three guidance laws with feedback, the lead robot's trajectories,
//! sensor noise, a Kalman filter on the leader, per-follower metrics, the
//! sans-io cores of the follower and plant nodes ([`FollowerLoop`],
//! [`Plant`]), a network model, and a deterministic offline simulator that
//! drives those very cores.
//!
//! Nothing here touches ROS, DDS, async, files or a clock: every step is a
//! function of its inputs and the time step it is given. The ROS nodes and
//! the offline simulator run the same code.
//!
//! ```
//! use convoy_core::{ConvoySpec, FollowerParams, Gains, Law, LawParams, Limits, Pose, Simulation, Trajectory};
//!
//! let law = LawParams::new(Law::VelocityPursuit, 0.1, Gains::DEFAULT)?;
//! let spec = ConvoySpec {
//!     spacing_m: 0.1,
//!     initial: Pose::new(0.0, 0.0, 0.0),
//!     leader: Trajectory::Circle { v_mps: 1.0, omega_radps: 1.0 },
//!     leader_limits: Limits::UNLIMITED,
//!     leader_speed: convoy_core::SpeedProfile::Constant,
//!     followers: vec![FollowerParams::new(law)],
//!     seed: 0,
//! };
//! let mut sim = Simulation::new(spec, 100.0)?;
//! for _ in 0..3000 {
//!     sim.advance()?;
//! }
//! // R1 settles on the circle of radius sqrt(1 − 0.1²) = 0.995 (docs/laws.md),
//! // and the spacing stays d.
//! let poses = sim.poses();
//! assert!((poses[1].distance_to(&poses[0]) - 0.1).abs() < 1e-3);
//! # Ok::<(), convoy_core::CoreError>(())
//! ```

#![deny(missing_docs)]

pub mod angle;
pub mod clock_offset;
pub mod error;
pub mod filter;
pub mod follower;
pub mod follower_loop;
pub mod kinematics;
pub mod law;
pub mod metrics;
pub mod network;
pub mod noise;
pub mod pipeline;
pub mod plant;
pub mod sim;
pub mod speed;
pub mod trajectory;
pub mod unicycle;

pub use angle::{wrap_to_pi, Unwrapper};
pub use clock_offset::{ClockOffset, OffsetChange, OffsetSettings, OffsetStatus};
pub use error::{CoreError, Result};
pub use filter::{FilterParams, LeaderFilter, LeaderMeasurement};
pub use follower::{Follower, FollowerOutput, FollowerParams};
pub use follower_loop::{
    Cycle, Event, FollowerLoop, LoopSettings, LoopState, OdomSample, Rejection, Rejections, Source,
    DEFAULT_STALE_TIMEOUT_SECS,
};
pub use kinematics::Relative;
pub use law::{
    spacing_error_m, Gains, Guidance, Law, LawOutput, LawParams, LeaderObservation, SpacingPolicy, Topology,
    ALPHA_MAX_RAD, K_MAX,
};
pub use metrics::{
    pursuit_circle_radius_m, pursuit_headway_circle_radius_m, FollowerMetrics, Gap, MetricsAccumulator, MetricsConfig,
    MetricsFile, RobotSample, StringStability,
};
pub use network::{Burst, ClockParams, Inbound, Jitter, Link, LinkKind, LinkParams, NetworkParams};
pub use noise::{LosNoise, NoiseParams, NoiseSource, Rng};
pub use pipeline::{Moved, Pipeline, PipelineResult};
pub use plant::{Plant, PlantEvent, PlantRobot, Rejected};
pub use sim::{initial_line, metrics_config, robot_limits, ConvoySpec, SimOptions, Simulation};
pub use speed::{SpeedProfile, SpeedStep};
pub use trajectory::{Segment, Trajectory};
pub use unicycle::{command_between, exact_step, Command, Limits, Pose};

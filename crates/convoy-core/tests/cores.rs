//! The offline simulator and the ROS nodes run the same cores. This drives
//! [`Plant`] and one [`FollowerLoop`] per follower in the order the nodes run
//! them over a perfect network (the plant ticks and publishes every robot's
//! odometry; each follower answers its own robot's sample; the next tick
//! applies the answers), and checks it against [`Simulation`]: the only
//! difference is that live odometry carries the velocity a robot applied up
//! to its stamp, where the simulator hands a follower the command its leader
//! applies from that stamp on.

use convoy_core::{
    initial_line, noise::robot_seed, ConvoySpec, FollowerLoop, FollowerParams, Gains, Law, LawParams, Limits,
    LoopSettings, MetricsAccumulator, OdomSample, Plant, Pose, RobotSample, Simulation, Trajectory,
};

fn spec(law: Law, leader: Trajectory) -> ConvoySpec {
    let d = 0.3;
    let params = FollowerParams {
        limits: Limits { v_max_mps: 2.0, omega_max_radps: 4.0, ..Limits::UNLIMITED },
        ..FollowerParams::new(LawParams::new(law, d, Gains::DEFAULT).expect("valid"))
    };
    ConvoySpec {
        spacing_m: d,
        initial: Pose::new(0.0, 0.0, 0.0),
        leader,
        leader_limits: Limits::UNLIMITED,
        leader_speed: convoy_core::SpeedProfile::Constant,
        followers: vec![params; 4],
        seed: 3,
    }
}

/// The convoy run as the nodes run it, as metrics.
fn as_the_nodes_run_it(spec: &ConvoySpec, rate_hz: f64, secs: f64) -> Vec<convoy_core::FollowerMetrics> {
    let n = spec.robots();
    let limits: Vec<Limits> =
        std::iter::once(spec.leader_limits).chain(spec.followers.iter().map(|f| f.limits)).collect();
    let mut plant = Plant::new(initial_line(&spec.initial, spec.spacing_m, n), &limits, rate_hz, 0.3).expect("valid");
    let mut loops: Vec<FollowerLoop> = spec
        .followers
        .iter()
        .enumerate()
        .map(|(i, p)| FollowerLoop::new(*p, LoopSettings::new(rate_hz), robot_seed(spec.seed, i + 1)))
        .collect();
    let mut metrics = MetricsAccumulator::new(spec.metrics_config(secs / 2.0));
    let dt = 1.0 / rate_hz;
    let steps = (secs * rate_hz).round() as i64;
    let period = (1e9 / rate_hz).round() as i64;
    let mut prev: Vec<OdomSample> = Vec::new();
    for k in 0..=steps {
        let now = k * period;
        let mut odom = Vec::with_capacity(n);
        plant.tick(now, |_, r, _| odom.push(OdomSample { stamp_nanos: now, pose: r.pose, twist: r.applied }));
        // The previous stamp's poses with the commands applied over the period
        // that followed them: what the simulator's samples hold.
        if k > 0 {
            let set: Vec<RobotSample> = prev
                .iter()
                .zip(plant.robots())
                .map(|(o, r)| RobotSample { pose: o.pose, command: r.applied, saturated: r.saturated })
                .collect();
            metrics.push((k - 1) as f64 * dt, &set);
        }
        // The leader node's command for the coming period.
        plant.command(0, spec.leader.command_over(k as f64 * dt, dt), now).expect("finite");
        for i in 1..n {
            loops[i - 1].on_leader(odom[i - 1], now, &mut Vec::new());
            let cycle = loops[i - 1].on_own(odom[i], now, &mut Vec::new()).expect("accepted");
            plant.command(i, cycle.command, now).expect("finite");
        }
        prev = odom;
    }
    metrics.finish()
}

fn simulated(spec: &ConvoySpec, rate_hz: f64, secs: f64) -> Vec<convoy_core::FollowerMetrics> {
    let mut sim = Simulation::new(spec.clone(), rate_hz).expect("valid");
    let mut metrics = MetricsAccumulator::new(spec.metrics_config(secs / 2.0));
    for _ in 0..(secs * rate_hz).round() as u64 {
        let t = sim.time_secs();
        sim.advance().expect("runs");
        metrics.push(t, sim.samples());
    }
    metrics.finish()
}

#[test]
fn the_nodes_order_and_the_simulator_agree() {
    for (law, leader) in [
        (Law::VelocityPursuit, Trajectory::Circle { v_mps: 1.0, omega_radps: 0.5 }),
        (Law::DeviatedPursuit { alpha_rad: -0.075 }, Trajectory::Circle { v_mps: 1.0, omega_radps: 0.5 }),
        (Law::VelocityPursuit, Trajectory::Sinusoid { v_mps: 1.0, amplitude_rad: 0.8, period_secs: 10.0 }),
    ] {
        let s = spec(law, leader);
        let (live, sim) = (as_the_nodes_run_it(&s, 100.0, 60.0), simulated(&s, 100.0, 60.0));
        // Measured: radii to 12 digits, path RMS to 4, spacing RMS within
        // 0.1 mm (the leader's velocity one step older, on the sinusoid).
        for (a, b) in live.iter().zip(&sim) {
            if let (Some(ra), Some(rb)) = (a.steady_state_radius_m, b.steady_state_radius_m) {
                assert!((ra - rb).abs() < 1e-9 * rb, "{law:?} R{}: radius {ra} vs {rb}", a.robot);
            }
            let (pa, pb) = (a.path_error_rms_m, b.path_error_rms_m);
            assert!((pa - pb).abs() < 1e-3 * pb + 1e-6, "{law:?} R{}: path RMS {pa} vs {pb}", a.robot);
            let (sa, sb) = (a.spacing_error_rms_m, b.spacing_error_rms_m);
            assert!((sa - sb).abs() < 1e-4, "{law:?} R{}: spacing RMS {sa} vs {sb}", a.robot);
        }
    }
}

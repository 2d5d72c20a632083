//! Helpers shared by the core's integration tests: convoy builders, a run
//! loop, and proptest's deterministic runner.

#![allow(dead_code)]

use convoy_core::{
    ConvoySpec, FollowerMetrics, FollowerParams, Gains, Law, LawParams, Limits, MetricsAccumulator, Pose, Simulation,
    Trajectory,
};
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

/// A proptest runner whose cases are the same on every run.
pub fn deterministic_runner(cases: u32) -> TestRunner {
    let config = Config { cases, failure_persistence: None, ..Config::default() };
    TestRunner::new_with_rng(config, TestRng::deterministic_rng(RngAlgorithm::ChaCha))
}

/// A convoy of `robots` with the same law for every follower.
pub fn convoy(robots: usize, spacing_m: f64, leader: Trajectory, law: Law, gains: Gains) -> ConvoySpec {
    let params = LawParams::new(law, spacing_m, gains).expect("valid law");
    ConvoySpec {
        spacing_m,
        initial: Pose::new(0.0, 0.0, 0.0),
        leader,
        leader_limits: Limits::UNLIMITED,
        leader_speed: convoy_core::SpeedProfile::Constant,
        followers: vec![FollowerParams::new(params); robots - 1],
        seed: 0,
    }
}

/// Runs `spec` for `secs` at `rate_hz` and returns the per-follower metrics
/// after `transient_secs`.
pub fn run_metrics(spec: ConvoySpec, rate_hz: f64, secs: f64, transient_secs: f64) -> Vec<FollowerMetrics> {
    let mut sim = Simulation::new(spec, rate_hz).expect("valid spec");
    let mut metrics = MetricsAccumulator::new(sim.spec().metrics_config(transient_secs));
    let steps = (secs * rate_hz).round() as u64;
    for _ in 0..=steps {
        let t = sim.time_secs();
        sim.advance().expect("law runs");
        metrics.push(t, sim.samples());
    }
    metrics.finish()
}

//! Time headway: the steady states it has in closed form, and the string
//! stability it buys over the paper's constant distance (docs/string-stability.md
//! measures and derives both).

mod common;

use common::{convoy, run_metrics};
use convoy_core::{
    pursuit_headway_circle_radius_m, ClockParams, ConvoySpec, FollowerMetrics, Gains, Law, LinkParams,
    MetricsAccumulator, NetworkParams, SimOptions, Simulation, SpacingPolicy, SpeedProfile, StringStability, Topology,
    Trajectory,
};

fn with_headway(mut spec: ConvoySpec, headway_secs: f64) -> ConvoySpec {
    for f in &mut spec.followers {
        f.law = f.law.with_policy(SpacingPolicy::TimeHeadway { headway_secs }).expect("valid headway");
    }
    spec
}

fn with_leader_information(mut spec: ConvoySpec, leader_weight: f64) -> ConvoySpec {
    for f in &mut spec.followers {
        f.law = f.law.with_topology(Topology::LeaderPredecessor { leader_weight }).expect("valid weight");
    }
    spec
}

/// Runs `spec` for `secs` at 100 Hz with every follower's odometry
/// `latency_secs` late, and counts the whole run (the start is the
/// disturbance).
fn run_delayed(spec: ConvoySpec, secs: f64, latency_secs: f64) -> Vec<FollowerMetrics> {
    run_delayed_from(spec, secs, latency_secs, 0.0)
}

/// [`run_delayed`], counting from `transient_secs` on.
fn run_delayed_from(spec: ConvoySpec, secs: f64, latency_secs: f64, transient_secs: f64) -> Vec<FollowerMetrics> {
    run_with(spec, secs, latency_secs, transient_secs, SimOptions::default())
}

/// [`run_delayed_from`] with `options` (its network replaced by the delay).
fn run_with(
    spec: ConvoySpec,
    secs: f64,
    latency_secs: f64,
    transient_secs: f64,
    options: SimOptions,
) -> Vec<FollowerMetrics> {
    let link = LinkParams { latency_secs, ..LinkParams::PERFECT };
    let network = NetworkParams { followers: vec![(link, ClockParams::default()); spec.followers.len()] };
    let options = SimOptions { network: Some(network), ..options };
    let mut sim = Simulation::with_options(spec, 100.0, options).expect("valid spec");
    let mut metrics = MetricsAccumulator::new(sim.spec().metrics_config(transient_secs));
    for _ in 0..=(secs * 100.0).round() as u64 {
        let t = sim.time_secs();
        sim.advance().expect("law runs");
        metrics.push(t, sim.samples());
    }
    metrics.finish()
}

#[test]
fn on_a_line_each_follower_settles_at_d_plus_h_v() {
    let (d, h, v) = (0.5, 0.8, 1.2);
    let line = Trajectory::Circle { v_mps: v, omega_radps: 0.0 };
    let spec = with_headway(convoy(4, d, line, Law::VelocityPursuit, Gains::DEFAULT), h);
    let mut sim = Simulation::new(spec, 100.0).expect("valid");
    for _ in 0..6000 {
        sim.advance().expect("runs");
    }
    let poses = sim.poses();
    for (i, w) in poses.windows(2).enumerate() {
        let gap = w[1].distance_to(&w[0]);
        assert!((gap - (d + h * v)).abs() < 1e-6, "R{}: gap {gap}, wanted {}", i + 1, d + h * v);
        let speed = sim.samples()[i + 1].command.v_mps;
        assert!((speed - v).abs() < 1e-6, "R{} cruises at {speed}", i + 1);
    }
}

#[test]
fn on_a_circle_the_pursuits_settle_on_the_closed_form_radii() {
    // c0 = 2 m, Ω = 0.5 rad/s, d = 0.3 m, h = 0.5 s: each range is
    // d + hΩc, so each circle shrinks by more than at constant distance.
    let (d, h) = (0.3, 0.5);
    let lag = (d / 4.0_f64).asin();
    for (omega, law) in [
        (0.5, Law::VelocityPursuit),
        (-0.5, Law::VelocityPursuit),
        (0.5, Law::DeviatedPursuit { alpha_rad: -lag }),
        (-0.5, Law::DeviatedPursuit { alpha_rad: lag }),
    ] {
        let leader = Trajectory::Circle { v_mps: 1.0, omega_radps: omega };
        let spec = with_headway(convoy(4, d, leader, law, Gains::DEFAULT), h);
        let metrics = run_metrics(spec, 100.0, 150.0, 100.0);
        let mut c = 2.0;
        for m in &metrics {
            let alpha = match law {
                Law::DeviatedPursuit { alpha_rad } => alpha_rad,
                _ => 0.0,
            };
            c = pursuit_headway_circle_radius_m(c, omega, alpha, d, h).expect("fits");
            assert_eq!(m.closed_form_radius_m, Some(c), "the report carries the closed form");
            let fitted = m.steady_state_radius_m.expect("a circle");
            assert!((fitted - c).abs() < 1e-4, "{law:?} ω {omega} R{}: fitted {fitted}, closed form {c}", m.robot);
            // The range it keeps is d + h·v, v = Ω c.
            assert!(m.spacing_error_max_m < 1e-4, "R{} spacing error {}", m.robot, m.spacing_error_max_m);
        }
    }
}

#[test]
fn under_leader_information_the_pursuits_settle_on_the_shifted_closed_form() {
    // The same circle with C₁ = 0.5 of the convoy leader's speed fed forward,
    // at constant distance and under the headway: each follower circles
    // slower than R₀, so the leader's share pulls it in by (C₁/k_r)(v − v₀),
    // and its range is d + h·v + (C₁/k_r)(v − v₀).
    let d = 0.3;
    for (h, omega, law) in [
        (0.0, 0.5, Law::VelocityPursuit),
        (0.5, -0.5, Law::VelocityPursuit),
        (0.0, 0.5, Law::DeviatedPursuit { alpha_rad: -0.05 }),
        (0.5, 0.5, Law::DeviatedPursuit { alpha_rad: -0.05 }),
    ] {
        let leader = Trajectory::Circle { v_mps: 1.0, omega_radps: omega };
        let mut spec = with_leader_information(convoy(4, d, leader, law, Gains::DEFAULT), 0.5);
        if h > 0.0 {
            spec = with_headway(spec, h);
        }
        let metrics = run_metrics(spec, 100.0, 150.0, 100.0);
        let alpha = match law {
            Law::DeviatedPursuit { alpha_rad } => alpha_rad,
            _ => 0.0,
        };
        let (mut c, w) = (2.0, 0.5 / Gains::DEFAULT.k_r_per_s);
        for m in &metrics {
            c = pursuit_headway_circle_radius_m(c, omega, alpha, d - w * 1.0, h + w).expect("fits");
            assert_eq!(m.closed_form_radius_m, Some(c), "the report carries the closed form");
            let fitted = m.steady_state_radius_m.expect("a circle");
            assert!((fitted - c).abs() < 1e-4, "{law:?} h {h} R{}: fitted {fitted}, closed form {c}", m.robot);
        }
    }
}

#[test]
fn a_zero_headway_is_the_constant_distance_closed_form() {
    for (c0, omega, alpha, d) in [(2.0, 0.5, 0.0, 0.3), (2.0, -0.5, 0.05, 0.3), (10.0, 0.1, -0.1, 0.5)] {
        let at_zero = pursuit_headway_circle_radius_m(c0, omega, alpha, d, 0.0);
        assert_eq!(at_zero, convoy_core::pursuit_circle_radius_m(c0, f64::signum(omega), alpha, d));
        // And the headway's circle is continuous in h.
        let near = pursuit_headway_circle_radius_m(c0, omega, alpha, d, 1e-9).expect("fits");
        assert!((near - at_zero.expect("fits")).abs() < 1e-8);
    }
}

/// Sixteen robots 0.5 m apart behind a leader on a 50 m circle at 1 m/s,
/// from the line at rest: the start and the turn onto the circle are the
/// disturbance every follower passes on.
fn wide_circle(law: Law) -> ConvoySpec {
    convoy(16, 0.5, Trajectory::Circle { v_mps: 1.0, omega_radps: 0.02 }, law, Gains::DEFAULT)
}

#[test]
fn a_time_headway_is_string_stable_where_constant_distance_amplifies() {
    for latency_secs in [0.0, 0.03] {
        for law in [Law::VelocityPursuit, Law::DeviatedPursuit { alpha_rad: -0.005 }] {
            let headway = run_delayed(with_headway(wide_circle(law), 0.5), 80.0, latency_secs);
            let ss = StringStability::of(&headway);
            assert!(ss.strictly_stable, "{law:?} at {latency_secs} s: L2 ratios {:?}", ss.l2_ratios);
            for m in &headway {
                assert!(m.peak_speed_mps <= 1.0 + 1e-9, "R{} peaks at {} m/s", m.robot, m.peak_speed_mps);
                assert!(m.min_gap_m >= 0.5 - 1e-9, "R{} closes to {} m", m.robot, m.min_gap_m);
            }
            // The paper's law passes the same start on larger once delay enters.
            let constant = run_delayed(wide_circle(law), 80.0, latency_secs);
            let ss = StringStability::of(&constant);
            let tail = constant.last().expect("followers").peak_speed_mps;
            if latency_secs > 0.0 {
                assert!(!ss.strictly_stable, "{law:?}: {:?}", ss.l2_ratios);
                assert!(tail > 1.2, "{law:?}: the tail peaks at {tail} m/s");
            }
        }
    }
}

#[test]
fn under_a_sine_of_speed_a_headway_attenuates_at_every_frequency_and_constant_distance_does_not() {
    // Eight robots on a line, the leader's speed 1 ± 0.2 m/s, 30 ms of delay:
    // |Γ| is each follower's speed amplitude at the sine's frequency over its
    // predecessor's, after 20 s of settling.
    for period_secs in [20.0, 5.0, 1.0] {
        let mut spec =
            convoy(8, 0.5, Trajectory::Circle { v_mps: 1.0, omega_radps: 0.0 }, Law::VelocityPursuit, Gains::DEFAULT);
        spec.leader_speed = SpeedProfile::Sine { amplitude_mps: 0.2, period_secs };
        let secs = 20.0 + 3.0 * period_secs;
        let gains = |m: &[FollowerMetrics]| -> Vec<f64> { m.iter().map(|f| f.speed_gain.expect("a sine")).collect() };
        let headway = gains(&run_delayed_from(with_headway(spec.clone(), 0.5), secs, 0.03, 20.0));
        assert!(headway.iter().all(|g| *g <= 1.0), "T = {period_secs} s, time headway: {headway:?}");
        let constant = gains(&run_delayed_from(spec, secs, 0.03, 20.0));
        let sup = constant.iter().copied().fold(0.0, f64::max);
        assert!(sup > 1.0, "T = {period_secs} s, constant distance: {constant:?}");
    }
}

#[test]
fn predicting_the_own_pose_from_the_commands_sent_holds_a_shorter_headway() {
    // Clocks known to agree, so prediction covers the whole 30 ms: predicting
    // the follower's own pose with its odometry's (old) speed leaves its own
    // speed changes out, and h = 0.05 s amplifies; with the commands it sent
    // since (a Smith predictor) the same headway holds.
    let run = |own_from_commands: bool| {
        let spec = with_headway(wide_circle(Law::VelocityPursuit), 0.05);
        let options = SimOptions { clocks_synchronized: true, own_from_commands, ..SimOptions::default() };
        run_with(spec, 80.0, 0.03, 0.0, options)
    };
    let odometry = run(false);
    let tail = odometry.last().expect("followers").peak_speed_mps;
    assert!(tail > 1.1, "from odometry the tail peaks at only {tail} m/s");
    let commands = run(true);
    let ss = StringStability::of(&commands);
    assert!(ss.strictly_stable, "from commands: {:?}", ss.l2_ratios);
    assert!(commands.iter().all(|m| m.peak_speed_mps <= 1.0 + 1e-9));
}

#[test]
fn leader_information_holds_the_tail_at_constant_distance_where_the_predecessor_alone_amplifies() {
    // The same sixteen robots and start as above, at constant distance, 30 ms
    // on every link (the convoy leader's too): fed C₁ = 0.5 of the leader's
    // speed, the tail stays within 10 % of it; the predecessor alone passes
    // the start on larger (the test above: above 1.2 m/s).
    for law in [Law::VelocityPursuit, Law::DeviatedPursuit { alpha_rad: -0.005 }] {
        let informed = run_delayed(with_leader_information(wide_circle(law), 0.5), 80.0, 0.03);
        let tail = informed.last().expect("followers").peak_speed_mps;
        assert!(tail <= 1.1, "{law:?}: the tail peaks at {tail} m/s");
        assert!(informed.iter().all(|m| m.min_gap_m >= 0.25), "{law:?}: a gap below d/2");
    }
    // Without delay on a line every pair attenuates the start: |H(jω)| < 1
    // (docs/string-stability.md). On a circle it cannot: each pursuer circles
    // slower than R₀, the leader's share holds it (C₁/k_r)(v₀ − v) closer
    // than d, and that steady offset grows down the convoy (the test above
    // of the closed form), so deep in it the L2 ratio passes 1.
    let line = Trajectory::Circle { v_mps: 1.0, omega_radps: 0.0 };
    let on_line = convoy(16, 0.5, line, Law::VelocityPursuit, Gains::DEFAULT);
    let ss = StringStability::of(&run_delayed(with_leader_information(on_line, 0.5), 40.0, 0.0));
    assert!(ss.strictly_stable, "on a line, no delay: L2 ratios {:?}", ss.l2_ratios);
    let on_circle = run_delayed(with_leader_information(wide_circle(Law::VelocityPursuit), 0.5), 80.0, 0.0);
    let ratios = StringStability::of(&on_circle).l2_ratios;
    assert!(ratios.first().copied().flatten().is_some_and(|r| r < 1.0), "{ratios:?}");
    assert!(ratios.last().copied().flatten().is_some_and(|r| r > 1.0), "the steady offset shows: {ratios:?}");
}

#[test]
fn a_weight_of_zero_is_the_predecessor_alone_to_the_bit() {
    let spec = wide_circle(Law::VelocityPursuit);
    let alone = run_delayed(spec.clone(), 20.0, 0.03);
    let zero = run_delayed(with_leader_information(spec, 0.0), 20.0, 0.03);
    assert_eq!(format!("{alone:?}"), format!("{zero:?}"));
}

//! Propositions 1-9 as property tests: the bounds on ω (Props 1, 4, 7) and
//! the tracking of heading and speed (Props 2, 3, 5, 6, 8, 9), each with the
//! paper's pure law (zero gains) and with the feedback gains switched on; with
//! the gains on, Props 1, 4, 7 are also checked off the manifold, where the
//! feedback terms act.

mod common;

use common::deterministic_runner;
use convoy_core::{
    wrap_to_pi, ConvoySpec, FollowerParams, Gains, Guidance, Law, LawParams, LeaderObservation, Limits, Pose, Segment,
    Simulation, Trajectory, ALPHA_MAX_RAD,
};
use proptest::prelude::*;
use std::f64::consts::PI;

/// Bounded, reusable strategies.
mod strategies {
    use super::*;

    /// One of the three laws with its parameter inside the paper's range.
    pub fn law() -> impl Strategy<Value = Law> {
        prop_oneof![
            Just(Law::VelocityPursuit),
            (-ALPHA_MAX_RAD..=ALPHA_MAX_RAD).prop_map(|alpha_rad| Law::DeviatedPursuit { alpha_rad }),
            (1.0001..=1.1_f64).prop_map(|k| Law::ProportionalNavigation { k }),
        ]
    }

    /// Zero gains (the paper) or gains in [0, 3] 1/s.
    pub fn gains() -> impl Strategy<Value = Gains> {
        prop_oneof![
            Just(Gains::PAPER),
            (0.0..3.0_f64, 0.0..3.0_f64).prop_map(|(k_theta_per_s, k_r_per_s)| Gains { k_theta_per_s, k_r_per_s }),
        ]
    }

    /// d in metres.
    pub fn spacing_m() -> impl Strategy<Value = f64> {
        0.1..2.0_f64
    }

    /// The leader's speed, m/s.
    pub fn leader_speed_mps() -> impl Strategy<Value = f64> {
        0.3..2.0_f64
    }

    /// A manoeuvre: an arc of radius ≥ 2d turning up to ±1.5 rad, then a long line.
    pub fn manoeuvre() -> impl Strategy<Value = (f64, f64)> {
        (2.0..6.0_f64, 0.05..1.5_f64, any::<bool>())
            .prop_map(|(radius_in_d, angle, left)| (radius_in_d, if left { angle } else { -angle }))
    }
}

/// The deviation a law holds on its manifold, and its K.
fn deviation_and_k(law: Law, turned_rad: f64) -> (f64, f64) {
    match law {
        Law::VelocityPursuit => (0.0, 1.0),
        Law::DeviatedPursuit { alpha_rad } => (alpha_rad, 1.0),
        Law::ProportionalNavigation { k } => ((k - 1.0) * turned_rad, k),
    }
}

/// A signed offset of magnitude in `lo..hi`: never zero, so a state drawn
/// with it is off the manifold.
fn off(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    (lo..hi, any::<bool>()).prop_map(|(m, neg)| if neg { -m } else { m })
}

#[test]
fn props_1_4_7_omega_is_bounded_on_the_constant_distance_manifold() {
    let strategy = (
        (strategies::law(), strategies::gains(), strategies::spacing_m()),
        0.0..3.0_f64,                     // leader speed (any, the bound is in |v_i|)
        -PI..PI,                          // σ at the start
        -1.5..1.5_f64,                    // how far σ has turned since the start (PN's ψ = M·turn ≤ 0.15 rad)
        -PI..PI,                          // δ_i, the leader's angle to the line of sight
        (off(0.05, 0.3), off(0.05, 0.5)), // off the manifold: (r − d)/d and θ − θ_ref
    );
    deterministic_runner(512)
        .run(&strategy, |((law, gains, d), v_l, sigma0, turn, delta_l, (e_r, e_theta))| {
            let params = LawParams::new(law, d, gains).expect("valid");
            let mut g = Guidance::new(params);
            // The follower at the origin heading `theta_own`, its leader at
            // range `r` along σ, at δ_i to the line of sight.
            let at = |sigma: f64, r: f64, theta_own: f64| {
                (
                    Pose::new(0.0, 0.0, theta_own),
                    LeaderObservation {
                        pose: Pose::new(r * sigma.cos(), r * sigma.sin(), sigma + delta_l),
                        v_mps: v_l,
                        omega_radps: 0.0,
                    },
                )
            };
            // Walk the line of sight from σ₀ to σ₀ + turn in small steps so PN's
            // continuous angle follows; each point is on the law's manifold.
            let steps = 16;
            for s in 0..=steps {
                let turned = turn * f64::from(s) / f64::from(steps);
                let sigma = sigma0 + turned;
                let (psi, k) = deviation_and_k(law, turned);
                let (me, leader) = at(sigma, d, sigma + psi);
                let out = g.command(&me, &leader, None, None).expect("law runs");
                let bound = k * v_l.abs() / (d * psi.cos());
                prop_assert!(
                    out.command.omega_radps.abs() <= bound * (1.0 + 1e-9) + 1e-12,
                    "|ω| = {} > {bound} for {law:?}",
                    out.command.omega_radps
                );
                prop_assert!((out.deviation_rad - psi).abs() < 1e-9);
                prop_assert!(out.heading_error_rad.abs() < 1e-9);
            }
            if gains == Gains::PAPER {
                return Ok(());
            }
            // With the gains on, off the manifold (r ≠ d, θ ≠ θ_ref) at the
            // walk's last σ: the feedback terms are not zero, and the command
            // is the law's feed-forward plus exactly those terms, each
            // pulling back towards the manifold; |ω| stays within the bound
            // that (16) gives anywhere, K (|v_i| + |v_{i+1}|)/r + k_θ |e|.
            let sigma = sigma0 + turn;
            let (psi, k) = deviation_and_k(law, turn);
            let r = d * (1.0 + e_r);
            let (me, leader) = at(sigma, r, sigma + psi + e_theta);
            let out = g.command(&me, &leader, None, None).expect("law runs");
            prop_assert!((out.spacing_error_m - d * e_r).abs() < 1e-9);
            prop_assert!((wrap_to_pi(out.heading_error_rad + e_theta)).abs() < 1e-9);
            let v_law = v_l * delta_l.cos() / psi.cos();
            let v = out.command.v_mps;
            prop_assert!((v - v_law - gains.k_r_per_s * d * e_r).abs() < 1e-9, "v = {v} for {law:?}, {gains:?}");
            let los_rate = (v_l * delta_l.sin() - v * (psi + e_theta).sin()) / r;
            let w = out.command.omega_radps;
            let feedback = w - k * los_rate;
            prop_assert!((feedback + gains.k_theta_per_s * e_theta).abs() < 1e-9, "ω = {w} for {law:?}, {gains:?}");
            // Towards the manifold: the spacing term closes r − d, the heading term turns against e.
            prop_assert!((v - v_law) * e_r >= 0.0 && feedback * e_theta <= 0.0);
            let bound = k * (v_l.abs() + v.abs()) / r + gains.k_theta_per_s * e_theta.abs();
            prop_assert!(w.abs() <= bound * (1.0 + 1e-9) + 1e-12, "|ω| = {w} > {bound}");
            Ok(())
        })
        .expect("Props 1, 4, 7");
}

#[test]
fn props_2_3_5_6_8_9_heading_and_speed_track_the_leader() {
    let strategy = (
        strategies::law(),
        strategies::gains(),
        strategies::spacing_m(),
        strategies::leader_speed_mps(),
        -1.2..1.2_f64, // the leader's initial angle to the line of sight, δ_i(t₀)
        strategies::manoeuvre(),
    );
    deterministic_runner(48)
        .run(&strategy, |(law, gains, d, v_l, delta0, (radius_in_d, arc_angle))| {
            let arc = Segment::Arc { radius_m: radius_in_d * d, angle_rad: arc_angle };
            let arc_secs = radius_in_d * d * arc_angle.abs() / v_l;
            // Settle for 40 of the law's time constants d / v after the arc.
            let settle_secs = 40.0 * d / v_l + 2.0;
            let line = Segment::Line { length_m: v_l * (settle_secs + 5.0) };
            let spec = ConvoySpec {
                spacing_m: d,
                initial: Pose::new(0.0, 0.0, delta0),
                leader: Trajectory::Segments { v_mps: v_l, segments: vec![arc, line] },
                leader_limits: Limits::UNLIMITED,
                leader_speed: convoy_core::SpeedProfile::Constant,
                followers: vec![FollowerParams::new(LawParams::new(law, d, gains).expect("valid"))],
                seed: 0,
            };
            let mut sim = Simulation::new(spec, 200.0).expect("valid");
            // Put the follower d behind on the x axis, on the law's manifold
            // (θ = σ + deviation, which is σ = 0 at the start): (30) holds, and
            // the leader's heading differs by δ₀.
            sim.set_pose(1, Pose::new(-d, 0.0, deviation_and_k(law, 0.0).0));
            sim.set_pose(0, Pose::new(0.0, 0.0, delta0));
            let (_, k) = deviation_and_k(law, 0.0);
            let psi_max = match law {
                Law::DeviatedPursuit { alpha_rad } => alpha_rad.abs(),
                Law::ProportionalNavigation { .. } => LawParams::DEFAULT_PN_MAX_DEVIATION_RAD,
                Law::VelocityPursuit => 0.0,
            };
            let bound = k * v_l / (d * psi_max.cos());
            let total = arc_secs + settle_secs;
            let steps = (total * 200.0) as u64;
            for _ in 0..steps {
                sim.advance().expect("law runs");
                let w = sim.samples()[1].command.omega_radps;
                prop_assert!(w.abs() <= bound * 1.01 + 1e-3, "|ω| = {w} > {bound} with gains {gains:?}");
            }
            let (leader, me) = (sim.samples()[0], sim.samples()[1]);
            let heading_err = wrap_to_pi(me.pose.theta_rad - leader.pose.theta_rad);
            prop_assert!(heading_err.abs() < 1e-3, "θ_f − θ_l = {heading_err} for {law:?}, {gains:?}");
            let speed_err = me.command.v_mps - leader.command.v_mps;
            prop_assert!(speed_err.abs() < 1e-3 * v_l, "v_f − v_l = {speed_err} for {law:?}, {gains:?}");
            // The pure law holds r only up to the drift that discretisation
            // leaves (docs/laws.md: nothing corrects it); a spacing gain
            // removes the drift.
            if gains.k_r_per_s >= 0.5 {
                let spacing_err = me.pose.distance_to(&leader.pose) - d;
                prop_assert!(spacing_err.abs() < 1e-3 * d, "r − d = {spacing_err} with {gains:?}");
            }
            Ok(())
        })
        .expect("Props 2, 3, 5, 6, 8, 9");
}

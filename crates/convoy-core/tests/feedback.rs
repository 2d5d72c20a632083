//! The feedback terms (docs/laws.md): they remove errors the pure law
//! keeps, and a convoy whose leader stops comes to rest at distance d.

mod common;

use common::convoy;
use convoy_core::{wrap_to_pi, Gains, Law, Limits, Pose, Relative, Segment, Simulation, Trajectory};

/// Runs a two-robot convoy behind a straight leader, with R1 starting at 1.5 d
/// and 0.3 rad off its line of sight, and returns (|r − d|, |θ − σ|) at the end.
fn straight_with_initial_errors(gains: Gains) -> (f64, f64) {
    let d = 0.5;
    let leader = Trajectory::Circle { v_mps: 1.0, omega_radps: 0.0 };
    let mut sim = Simulation::new(convoy(2, d, leader, Law::VelocityPursuit, gains), 100.0).expect("valid");
    sim.set_pose(1, Pose::new(-1.5 * d, 0.0, 0.3));
    for _ in 0..2000 {
        sim.advance().expect("runs");
    }
    let p = sim.poses();
    let rel = Relative::between(&p[1], &p[0]);
    ((rel.range_m - d).abs(), rel.delta_follower_rad.abs())
}

#[test]
fn gains_remove_the_spacing_and_heading_errors_the_pure_law_keeps() {
    let (spacing_pure, heading_pure) = straight_with_initial_errors(Gains::PAPER);
    // The pure law holds θ − σ where it started and lets the spacing grow.
    assert!((heading_pure - 0.3).abs() < 0.01, "pure law heading offset {heading_pure}");
    assert!(spacing_pure >= 0.25, "pure law spacing error {spacing_pure}");
    let (spacing_fb, heading_fb) = straight_with_initial_errors(Gains::DEFAULT);
    assert!(spacing_fb < 1e-3, "feedback spacing error {spacing_fb}");
    assert!(heading_fb < 1e-3, "feedback heading error {heading_fb}");
}

#[test]
fn a_stopping_leader_brings_the_convoy_to_rest_at_distance_d() {
    let d = 0.5;
    let leader = Trajectory::Segments {
        v_mps: 1.0,
        segments: vec![Segment::Arc { radius_m: 3.0, angle_rad: 1.0 }, Segment::Line { length_m: 4.0 }],
    };
    let mut spec = convoy(5, d, leader.clone(), Law::VelocityPursuit, Gains::DEFAULT);
    // Followers that cannot stop at once overshoot and must back off.
    for f in &mut spec.followers {
        f.limits = Limits { accel_max_mps2: 2.0, ..Limits::UNLIMITED };
    }
    let rate = 100.0;
    let mut sim = Simulation::new(spec, rate).expect("valid");
    let stop_secs = leader.end_secs().expect("ends");
    let mut heading_at_stop = None;
    let mut sign_changes = [0u32; 5];
    let mut last_sign = [0.0_f64; 5];
    for _ in 0..(40.0 * rate) as u64 {
        sim.advance().expect("runs");
        if sim.time_secs() < stop_secs + 0.5 {
            continue;
        }
        let samples = sim.samples();
        let headings: Vec<f64> = samples.iter().map(|s| s.pose.theta_rad).collect();
        let start = heading_at_stop.get_or_insert(headings.clone());
        for i in 1..5 {
            let turned = wrap_to_pi(headings[i] - start[i]).abs();
            assert!(turned < 0.05, "R{i} turns {turned} rad after the stop: it must not circle");
            let v = samples[i].command.v_mps;
            if v.abs() > 1e-4 {
                if last_sign[i] != 0.0 && v.signum() != last_sign[i] {
                    sign_changes[i] += 1;
                }
                last_sign[i] = v.signum();
            }
        }
    }
    let p = sim.poses();
    for i in 1..5 {
        let r = p[i].distance_to(&p[i - 1]);
        assert!((r - d).abs() < 1e-3, "R{i} rests at {r} m, not d");
        assert!(sim.samples()[i].command.v_mps.abs() < 1e-3, "R{i} still moves");
        assert!(sign_changes[i] <= 1, "R{i} oscillates: v changed sign {} times", sign_changes[i]);
    }
}

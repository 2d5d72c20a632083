//! The closed forms of the notes: the steady radii under velocity pursuit
//! (item 1) and the exact path correction of deviated pursuit (item 2), and
//! proportional navigation tracking its leader (Example 4).

mod common;

use common::{convoy, run_metrics};
use convoy_core::{Gains, Law, Trajectory};

#[test]
fn velocity_pursuit_settles_on_the_smaller_circles() {
    // c0 = 2 m, d = 0.3 m, five followers: c_i = sqrt(c0² − i d²).
    for gains in [Gains::PAPER, Gains::DEFAULT] {
        let spec = convoy(6, 0.3, Trajectory::Circle { v_mps: 1.0, omega_radps: 0.5 }, Law::VelocityPursuit, gains);
        let metrics = run_metrics(spec, 100.0, 90.0, 45.0);
        for m in &metrics {
            let expected = (4.0 - m.robot as f64 * 0.09).sqrt();
            let fitted = m.steady_state_radius_m.expect("a circle");
            assert!((fitted - expected).abs() < 0.01 * expected, "R{}: {fitted} vs {expected}", m.robot);
            let closed = m.closed_form_radius_m.expect("pursuit on a circle");
            assert!((closed - expected).abs() < 1e-12);
        }
        // The paper's own number: c0 = 1, d = 0.1 gives c1 = 0.9950.
        let spec = convoy(2, 0.1, Trajectory::Circle { v_mps: 1.0, omega_radps: 1.0 }, Law::VelocityPursuit, gains);
        let m = &run_metrics(spec, 100.0, 40.0, 20.0)[0];
        let fitted = m.steady_state_radius_m.expect("a circle");
        assert!((fitted - 0.99499).abs() < 1e-3, "{fitted}");
    }
}

#[test]
fn deviated_pursuit_with_the_lag_angle_keeps_every_follower_on_the_leader_circle() {
    let (c0, d) = (2.0_f64, 0.3_f64);
    let lag = (d / (2.0 * c0)).asin();
    // Counter-clockwise needs α = −asin(d / 2c); clockwise flips the sign.
    for (omega, alpha) in [(0.5, -lag), (-0.5, lag)] {
        let spec = convoy(
            6,
            d,
            Trajectory::Circle { v_mps: 1.0, omega_radps: omega },
            Law::DeviatedPursuit { alpha_rad: alpha },
            Gains::DEFAULT,
        );
        for m in run_metrics(spec, 100.0, 90.0, 45.0) {
            let fitted = m.steady_state_radius_m.expect("a circle");
            assert!((fitted - c0).abs() < 0.01 * c0, "ω {omega}, R{}: {fitted}", m.robot);
            assert!(m.path_error_max_m < 0.01 * c0, "R{} leaves the leader's path by {}", m.robot, m.path_error_max_m);
        }
    }
}

#[test]
fn proportional_navigation_with_k_1_01_tracks_the_leader() {
    // Example 4: five robots, K = 1.01, a weaving leader.
    let leader = Trajectory::Sinusoid { v_mps: 1.0, amplitude_rad: 1.2, period_secs: 16.0 };
    let spec = convoy(5, 0.5, leader, Law::ProportionalNavigation { k: 1.01 }, Gains::DEFAULT);
    let metrics = run_metrics(spec, 100.0, 60.0, 10.0);
    for m in &metrics {
        assert!(m.spacing_error_max_m < 1e-3, "R{} spacing {}", m.robot, m.spacing_error_max_m);
        // It stays on its leader's path to within a fifth of the spacing, and its
        // heading lags its leader's by less than the leader's own swing.
        assert!(m.path_error_max_m < 0.1, "R{} path {}", m.robot, m.path_error_max_m);
        assert!(m.heading_error_max_rad < 0.5, "R{} heading {}", m.robot, m.heading_error_max_rad);
    }
}

//! Every shipped launch file validates; every kind of bad input is refused
//! with an error that names the file, the key and the allowed range.

use convoy_config::{ConfigError, LaunchConfig};
use convoy_core::{Law, SpacingPolicy, Topology};
use std::path::{Path, PathBuf};

fn launch_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../launch_configs")
}

const GOOD: &str = r#"
name: circle-velocity-pursuit
duration_secs: 60
rate_hz: 100
robots: 6
spacing_m: 0.5
initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}
leader: {trajectory: circle, v_mps: 1.0, omega_radps: 0.5}
followers:
  law: velocity_pursuit
  alpha_rad: 0.0
  k: 1.05
  overrides:
    - {robot: 3, law: deviated_pursuit, alpha_rad: -0.1}
"#;

fn parse(text: &str) -> Result<LaunchConfig, ConfigError> {
    LaunchConfig::from_yaml_str(text, Path::new("bad.yaml"))
}

/// `GOOD` with one line replaced.
fn with(from: &str, to: &str) -> String {
    assert!(GOOD.contains(from), "{from}");
    GOOD.replacen(from, to, 1)
}

fn error_of(text: &str) -> String {
    match parse(text) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn every_shipped_launch_file_validates() {
    let mut n = 0;
    for entry in std::fs::read_dir(launch_dir()).expect("launch_configs") {
        let path = entry.expect("entry").path();
        if path.extension().and_then(|e| e.to_str()) != Some("yaml") {
            continue;
        }
        let cfg = LaunchConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(cfg.robots() >= 2);
        n += 1;
    }
    assert!(n >= 7, "one launch file per paper example, found {n}");
}

#[test]
fn the_issue_example_parses_with_its_override() {
    let cfg = parse(GOOD).expect("valid");
    assert_eq!(cfg.robots(), 6);
    assert_eq!(cfg.followers[0].law.law, Law::VelocityPursuit);
    assert_eq!(cfg.followers[2].law.law, Law::DeviatedPursuit { alpha_rad: -0.1 });
    assert_eq!(cfg.transient_secs, 20.0, "default transient is a third of the run");
}

#[test]
fn bad_inputs_name_the_file_the_key_and_the_range() {
    let cases: Vec<(String, &[&str])> = vec![
        (with("spacing_m: 0.5", "spacing_m: 0.5\nspeed: 3"), &["bad.yaml", "unknown field `speed`"]),
        (with("spacing_m: 0.5\n", ""), &["bad.yaml", "missing field `spacing_m`"]),
        (with("rate_hz: 100", "rate_hz: .nan"), &["bad.yaml", "rate_hz", "not a finite number"]),
        (with("omega_radps: 0.5", "omega_radps: .inf"), &["leader.omega_radps", "finite"]),
        (with("alpha_rad: -0.1", "alpha_rad: -0.3"), &["followers.overrides[0].alpha_rad", "[-0.17453, 0.17453]"]),
        (
            with("law: velocity_pursuit", "law: proportional_navigation").replace("k: 1.05", "k: 1.2"),
            &["followers.k", "(1, 1.1]"],
        ),
        (
            with("law: velocity_pursuit", "law: proportional_navigation").replace("k: 1.05", "k: 1.0"),
            &["followers.k", "(1, 1.1]"],
        ),
        (with("robots: 6", "robots: 1"), &["robots", "allowed 2 to"]),
        (with("spacing_m: 0.5", "spacing_m: 0"), &["spacing_m", "(0, 1000] m"]),
        (with("spacing_m: 0.5", "spacing_m: -1"), &["spacing_m", "(0, 1000] m"]),
        (with("{robot: 3,", "{robot: 9,"), &["followers.overrides[0].robot", "1 to 5"]),
        (with("law: velocity_pursuit", "law: pure_pursuit"), &["unknown variant `pure_pursuit`"]),
        (
            with("omega_radps: 0.5", "amplitude_rad: 0.5"),
            &["leader.amplitude_rad", "does not apply to trajectory `circle`"],
        ),
        (with(", omega_radps: 0.5", ""), &["leader.omega_radps", "missing"]),
        (with("k: 1.05", "k: 1.05\n  gains: {k_theta_per_s: -1}"), &["followers.gains.k_theta_per_s", "[0, 50]"]),
        (with("k: 1.05", "k: 1.05\n  limits: {v_max_mps: 0}"), &["followers.limits.v_max_mps", "(0, 100]"]),
        (with("k: 1.05", "k: 1.05\n  noise: {los: random}"), &["followers.noise.los_std_rad", "missing"]),
        (with("k: 1.05", "k: 1.05\n  min_delay_secs: 2"), &["followers.min_delay_secs", "[0, 1] s"]),
        (with("k: 1.05", "k: 1.05\n  clocks: ntp"), &["followers.clocks", "independent or synchronized"]),
        (with("k: 1.05", "k: 1.05\n  own_prediction: smith"), &["followers.own_prediction", "odometry or commands"]),
        (
            with("k: 1.05", "k: 1.05\n  clocks: synchronized")
                + "network:\n  overrides:\n    - {robot: 2, clock_offset_secs: 0.5}\n",
            &["followers.clocks", "follower 2's clock"],
        ),
        (
            with("k: 1.05", "k: 1.05\n  spacing_policy: time_headway\n  headway_secs: -0.5"),
            &["bad.yaml", "followers.headway_secs", "[0, 60] s"],
        ),
        (
            with("k: 1.05", "k: 1.05\n  spacing_policy: time_headway"),
            &["followers.headway_secs", "missing", "for time_headway"],
        ),
        (with("k: 1.05", "k: 1.05\n  spacing_policy: bumper"), &["unknown variant `bumper`", "time_headway"]),
        (
            with("k: 1.05", "k: 1.05\n  spacing_policy: time_headway\n  headway_secs: 0.5\n  gains: {k_r_per_s: 0}"),
            &["followers.gains.k_r_per_s", "under time_headway"],
        ),
        (
            with("alpha_rad: -0.1}", "alpha_rad: -0.1, spacing_policy: time_headway, headway_secs: 61}"),
            &["followers.overrides[0].headway_secs", "[0, 60] s"],
        ),
        (with("k: 1.05", "k: 1.05\n  topology: everyone"), &["unknown variant `everyone`", "leader_predecessor"]),
        (
            with("k: 1.05", "k: 1.05\n  topology: leader_predecessor\n  leader_weight: 1.5"),
            &["bad.yaml", "followers.leader_weight", "[0, 1]"],
        ),
        (
            with("k: 1.05", "k: 1.05\n  topology: leader_predecessor\n  gains: {k_r_per_s: 0}"),
            &["followers.gains.k_r_per_s", "under leader_predecessor"],
        ),
        (
            with("alpha_rad: -0.1}", "alpha_rad: -0.1, leader_weight: -0.2}"),
            &["followers.overrides[0].leader_weight", "[0, 1]"],
        ),
        (
            with("omega_radps: 0.5}", "omega_radps: 0.5, speed_profile: {profile: sine, amplitude_mps: 1.5, period_secs: 10}}"),
            &["leader.speed_profile.amplitude_mps", "[0, v_mps]"],
        ),
        (
            with("omega_radps: 0.5}", "omega_radps: 0.5, speed_profile: {profile: sine, amplitude_mps: 0.5}}"),
            &["leader.speed_profile.period_secs", "missing"],
        ),
        (
            with(
                "omega_radps: 0.5}",
                "omega_radps: 0.5, speed_profile: {profile: steps, accel_mps2: 1, steps: [{t_secs: 5, v_mps: 0}, {t_secs: 9, v_mps: -1}]}}",
            ),
            &["leader.speed_profile.steps[1].v_mps", "a leader does not reverse"],
        ),
        (
            with(
                "omega_radps: 0.5}",
                "omega_radps: 0.5, speed_profile: {profile: steps, accel_mps2: 1, steps: [{t_secs: 5, v_mps: 0}, {t_secs: 4, v_mps: 1}]}}",
            ),
            &["leader.speed_profile.steps[1].t_secs", "increasing order"],
        ),
        (
            with("omega_radps: 0.5}", "omega_radps: 0.5, speed_profile: {profile: steps, accel_mps2: 0, steps: []}}"),
            &["leader.speed_profile.accel_mps2", "(0, 100]"],
        ),
        (
            with("omega_radps: 0.5}", "omega_radps: 0.5, speed_profile: {profile: sine, accel_mps2: 1}}"),
            &["leader.speed_profile.accel_mps2", "does not apply to profile `sine`"],
        ),
        (
            with("v_mps: 1.0, omega_radps: 0.5}", "v_mps: 0.0, omega_radps: 0.5, speed_profile: {profile: sine, amplitude_mps: 0, period_secs: 4}}"),
            &["leader.v_mps", "under a speed profile"],
        ),
        ("{name: [".to_string(), &["bad.yaml"]),
    ];
    for (text, needles) in cases {
        let msg = error_of(&text);
        for needle in needles {
            assert!(msg.contains(needle), "error {msg:?} lacks {needle:?}");
        }
    }
}

#[test]
fn a_time_headway_is_shared_or_per_follower() {
    let text = with("k: 1.05", "k: 1.05\n  spacing_policy: time_headway\n  headway_secs: 0.5")
        .replace("alpha_rad: -0.1}", "alpha_rad: -0.1, headway_secs: 0.8}");
    let cfg = parse(&text).expect("valid");
    let h: Vec<f64> = cfg.followers.iter().map(|f| f.law.policy.headway_secs()).collect();
    assert_eq!(h, [0.5, 0.5, 0.8, 0.5, 0.5]);
    let cfg = parse(GOOD).expect("valid");
    assert!(cfg.followers.iter().all(|f| f.law.policy == SpacingPolicy::ConstantDistance), "the default");
    // Like alpha_rad beside velocity_pursuit, h waits for its policy (a sweep
    // over spacing_policy keeps one headway_secs for every point).
    let cfg = parse(&with("k: 1.05", "k: 1.05\n  headway_secs: 0.5")).expect("valid");
    assert!(cfg.followers.iter().all(|f| f.law.policy == SpacingPolicy::ConstantDistance));
}

#[test]
fn leader_information_is_shared_or_per_follower_with_its_weight() {
    let text = with("k: 1.05", "k: 1.05\n  topology: leader_predecessor")
        .replace("alpha_rad: -0.1}", "alpha_rad: -0.1, leader_weight: 0.8}");
    let cfg = parse(&text).expect("valid");
    let w: Vec<f64> = cfg.followers.iter().map(|f| f.law.topology.leader_weight()).collect();
    assert_eq!(w, [0.5, 0.5, 0.8, 0.5, 0.5], "PATH's C1 = 0.5 unless given");
    let cfg = parse(GOOD).expect("valid");
    assert!(cfg.followers.iter().all(|f| f.law.topology == Topology::Predecessor), "the default");
}

#[test]
fn a_speed_profile_keeps_the_path_and_drops_the_steady_state() {
    let text = with(
        "omega_radps: 0.5}",
        "omega_radps: 0.5, speed_profile: {profile: steps, accel_mps2: 2, steps: [{t_secs: 10, v_mps: 0}, {t_secs: 20, v_mps: 1}]}}",
    );
    let cfg = parse(&text).expect("valid");
    assert_eq!(cfg.leader_speed.name(), "steps");
    assert!(cfg.metrics_config().leader_circle.is_none(), "no steady circle to compare with under a varying speed");
    assert!(parse(GOOD).expect("valid").metrics_config().leader_circle.is_some());
}

#[test]
fn an_external_leader_validates_but_cannot_be_simulated() {
    let cfg =
        parse(&with("{trajectory: circle, v_mps: 1.0, omega_radps: 0.5}", "{trajectory: external}")).expect("valid");
    assert!(cfg.leader.is_none());
    let err = cfg.convoy_spec().expect_err("nothing to simulate").to_string();
    assert!(err.contains("leader.trajectory") && err.contains("external"), "{err}");
}

#[test]
fn a_missing_file_is_a_read_error() {
    let err = LaunchConfig::load(Path::new("/nonexistent/convoy.yaml")).expect_err("missing").to_string();
    assert!(err.contains("/nonexistent/convoy.yaml") && err.contains("cannot read"), "{err}");
}

//! Example 7: random noise on the measured line-of-sight angle, with and
//! without the Kalman filter on the leader.

mod common;

use convoy_core::{
    ConvoySpec, FilterParams, FollowerParams, Gains, Law, LawParams, Limits, LosNoise, MetricsAccumulator, NoiseParams,
    Pose, Simulation, Trajectory,
};

struct Run {
    path_error_rms_m: f64,
    spacing_error_rms_m: f64,
    follower: Vec<Pose>,
}

fn example7(noise: NoiseParams, filtered: bool, seed: u64) -> Run {
    let law = LawParams::new(Law::VelocityPursuit, 0.5, Gains::DEFAULT).expect("valid");
    let follower = FollowerParams {
        law,
        noise,
        filter: filtered.then(|| FilterParams::for_noise(&noise)),
        limits: Limits::UNLIMITED,
    };
    let spec = ConvoySpec {
        spacing_m: 0.5,
        initial: Pose::new(0.0, 0.0, 0.0),
        leader: Trajectory::Sinusoid { v_mps: 1.0, amplitude_rad: 0.5, period_secs: 20.0 },
        leader_limits: Limits::UNLIMITED,
        leader_speed: convoy_core::SpeedProfile::Constant,
        followers: vec![follower],
        seed,
    };
    let mut sim = Simulation::new(spec, 100.0).expect("valid");
    let mut metrics = MetricsAccumulator::new(sim.spec().metrics_config(5.0));
    let mut path = Vec::new();
    for _ in 0..6000 {
        let t = sim.time_secs();
        sim.advance().expect("runs");
        metrics.push(t, sim.samples());
        path.push(sim.samples()[1].pose);
    }
    let m = &metrics.finish()[0];
    Run { path_error_rms_m: m.path_error_rms_m, spacing_error_rms_m: m.spacing_error_rms_m, follower: path }
}

fn rms_deviation(a: &[Pose], b: &[Pose]) -> f64 {
    let sq: f64 = a.iter().zip(b).skip(500).map(|(p, q)| p.distance_to(q).powi(2)).sum();
    (sq / (a.len() - 500) as f64).sqrt()
}

#[test]
fn the_kalman_filter_lowers_the_path_error_under_random_bearing_noise() {
    let noise = NoiseParams { los: LosNoise::Random { std_rad: 0.1 }, ..Default::default() };
    let clean = example7(NoiseParams::default(), false, 0);
    for seed in [7, 8, 9] {
        let raw = example7(noise, false, seed);
        let kf = example7(noise, true, seed);
        assert!(
            kf.path_error_rms_m < raw.path_error_rms_m,
            "seed {seed}: path error with filter {} vs without {}",
            kf.path_error_rms_m,
            raw.path_error_rms_m
        );
        // What the noise itself does to the path: the distance to the
        // noise-free follower. The filter removes most of it.
        let dev_raw = rms_deviation(&raw.follower, &clean.follower);
        let dev_kf = rms_deviation(&kf.follower, &clean.follower);
        assert!(dev_kf < 0.7 * dev_raw, "seed {seed}: deviation with filter {dev_kf} vs without {dev_raw}");
        assert!(kf.spacing_error_rms_m < raw.spacing_error_rms_m);
    }
}

#[test]
fn the_filter_is_transparent_without_noise() {
    let clean = example7(NoiseParams::default(), false, 0);
    let kf = example7(NoiseParams::default(), true, 0);
    assert!(rms_deviation(&kf.follower, &clean.follower) < 5e-3);
}

//! Determinism is a contract: the same convoy and seed give the same
//! trajectory, to the bit.

mod common;

use convoy_core::{
    ConvoySpec, FilterParams, FollowerParams, Gains, Law, LawParams, Limits, LosNoise, NoiseParams, Pose, Simulation,
    Trajectory,
};

fn noisy_mixed_convoy(seed: u64) -> ConvoySpec {
    let noise = NoiseParams { los: LosNoise::Random { std_rad: 0.05 }, speed_std_mps: 0.02, heading_std_rad: 0.01 };
    let laws =
        [Law::VelocityPursuit, Law::DeviatedPursuit { alpha_rad: -0.05 }, Law::ProportionalNavigation { k: 1.02 }];
    let followers = laws
        .iter()
        .enumerate()
        .map(|(i, law)| FollowerParams {
            law: LawParams::new(*law, 0.5, Gains::DEFAULT).expect("valid"),
            noise,
            filter: (i % 2 == 0).then(|| FilterParams::for_noise(&noise)),
            limits: Limits { v_max_mps: 2.0, omega_max_radps: 3.0, ..Limits::UNLIMITED },
        })
        .collect();
    ConvoySpec {
        spacing_m: 0.5,
        initial: Pose::new(1.0, -2.0, 0.3),
        leader: Trajectory::Sinusoid { v_mps: 1.0, amplitude_rad: 0.7, period_secs: 12.0 },
        leader_limits: Limits::UNLIMITED,
        leader_speed: convoy_core::SpeedProfile::Constant,
        followers,
        seed,
    }
}

fn trace(seed: u64) -> Vec<u64> {
    let mut sim = Simulation::new(noisy_mixed_convoy(seed), 100.0).expect("valid");
    let mut bits = Vec::new();
    for _ in 0..3000 {
        sim.advance().expect("runs");
        for s in sim.samples() {
            bits.extend(
                [s.pose.x_m, s.pose.y_m, s.pose.theta_rad, s.command.v_mps, s.command.omega_radps].map(f64::to_bits),
            );
        }
    }
    bits
}

#[test]
fn same_seed_same_bits() {
    assert_eq!(trace(42), trace(42));
}

#[test]
fn another_seed_another_run() {
    assert_ne!(trace(42), trace(43));
}

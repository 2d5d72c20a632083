//! One convoy step, law plus integration, for N robots, on a perfect network
//! and with 50 ms of latency, 10 ms of jitter and 10 % loss: criterion
//! reports robot-steps per second (throughput in elements).

use convoy_core::{
    ClockParams, ConvoySpec, FollowerParams, Gains, Jitter, Law, LawParams, Limits, LinkParams, NetworkParams, Pose,
    SimOptions, Simulation, Trajectory,
};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::hint::black_box;

fn convoy(robots: usize, network: Option<NetworkParams>) -> Simulation {
    let d = 0.5;
    let law = LawParams::new(Law::VelocityPursuit, d, Gains::DEFAULT).expect("valid");
    let spec = ConvoySpec {
        spacing_m: d,
        initial: Pose::new(0.0, 0.0, 0.0),
        // A gentle weave keeps every follower's law busy.
        leader: Trajectory::Sinusoid { v_mps: 1.0, amplitude_rad: 0.5, period_secs: 20.0 },
        leader_limits: Limits::UNLIMITED,
        leader_speed: convoy_core::SpeedProfile::Constant,
        followers: vec![
            FollowerParams {
                limits: Limits { v_max_mps: 2.0, omega_max_radps: 4.0, ..Limits::UNLIMITED },
                ..FollowerParams::new(law)
            };
            robots - 1
        ],
        seed: 0,
    };
    Simulation::with_options(spec, 100.0, SimOptions { network, ..SimOptions::default() }).expect("valid")
}

/// 50 ms ± 10 ms (normal) of delay and 10 % loss on every follower's samples.
fn impaired(robots: usize) -> NetworkParams {
    let link =
        LinkParams { latency_secs: 0.05, jitter_secs: 0.01, jitter: Jitter::Normal, loss: 0.1, ..LinkParams::PERFECT };
    NetworkParams { followers: vec![(link, ClockParams::default()); robots - 1] }
}

fn bench_step(c: &mut Criterion) {
    for (name, network) in [("convoy_step", false), ("convoy_step_latency_loss", true)] {
        let mut group = c.benchmark_group(name);
        for robots in [6usize, 100, 10_000] {
            group.throughput(Throughput::Elements(robots as u64));
            group.bench_with_input(BenchmarkId::from_parameter(robots), &robots, |b, &n| {
                let mut sim = convoy(n, network.then(|| impaired(n)));
                b.iter(|| {
                    sim.advance().expect("law runs");
                    black_box(sim.samples().len())
                });
            });
        }
        group.finish();
    }
}

criterion_group!(benches, bench_step);
criterion_main!(benches);

//! One convoy step, law plus integration, for N robots: criterion reports
//! robot-steps per second (throughput in elements).

use convoy_core::{ConvoySpec, FollowerParams, Gains, Law, LawParams, Limits, Pose, Simulation, Trajectory};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::hint::black_box;

fn convoy(robots: usize) -> Simulation {
    let d = 0.5;
    let law = LawParams::new(Law::VelocityPursuit, d, Gains::DEFAULT).expect("valid");
    let spec = ConvoySpec {
        spacing_m: d,
        initial: Pose::new(0.0, 0.0, 0.0),
        // A gentle weave keeps every follower's law busy.
        leader: Trajectory::Sinusoid { v_mps: 1.0, amplitude_rad: 0.5, period_secs: 20.0 },
        leader_limits: Limits::UNLIMITED,
        followers: vec![
            FollowerParams {
                limits: Limits { v_max_mps: 2.0, omega_max_radps: 4.0, ..Limits::UNLIMITED },
                ..FollowerParams::new(law)
            };
            robots - 1
        ],
        seed: 0,
    };
    Simulation::new(spec, 100.0).expect("valid")
}

fn bench_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("convoy_step");
    for robots in [6usize, 100, 10_000] {
        group.throughput(Throughput::Elements(robots as u64));
        group.bench_with_input(BenchmarkId::from_parameter(robots), &robots, |b, &n| {
            let mut sim = convoy(n);
            b.iter(|| {
                sim.advance().expect("law runs");
                black_box(sim.samples().len())
            });
        });
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);

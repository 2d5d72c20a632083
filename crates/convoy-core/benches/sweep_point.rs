//! What a `convoy sweep` point costs beside the core steps it runs: one step
//! of the string-stability goal's convoy (100 robots 0.5 m apart, the leader
//! on a 50 m circle at 1 m/s, velocity pursuit under a 0.5 s time headway,
//! 30 ms ± 5 ms of one-way delay and 10 % loss), first the core step alone,
//! then the step with the metrics taking its samples, as a sweep point does.
//!
//! The two run in one process, one after the other, so their ratio is what
//! to read (this machine's speed varies between runs). Each cycles through
//! the whole 150 s run, from rest in line to the end and again, so that its
//! time per step is the run's average: a step costs more in some parts of
//! the run than in others.

use convoy_core::{
    ClockParams, ConvoySpec, FollowerParams, Gains, Jitter, Law, LawParams, LinkParams, MetricsAccumulator,
    NetworkParams, Pose, SimOptions, Simulation, SpacingPolicy, SpeedProfile, Trajectory,
};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;

const ROBOTS: usize = 100;
const RATE_HZ: f64 = 100.0;
const RUN_STEPS: u64 = 15_000;

fn convoy() -> Simulation {
    let d = 0.5;
    let mut law = LawParams::new(Law::VelocityPursuit, d, Gains::DEFAULT).expect("valid");
    law.policy = SpacingPolicy::TimeHeadway { headway_secs: 0.5 };
    let spec = ConvoySpec {
        spacing_m: d,
        initial: Pose::new(0.0, 0.0, 0.0),
        leader: Trajectory::Circle { v_mps: 1.0, omega_radps: 0.02 },
        leader_limits: convoy_core::Limits::UNLIMITED,
        leader_speed: SpeedProfile::Constant,
        followers: vec![FollowerParams::new(law); ROBOTS - 1],
        seed: 1,
    };
    let link =
        LinkParams { latency_secs: 0.03, jitter_secs: 0.005, jitter: Jitter::Normal, loss: 0.1, ..LinkParams::PERFECT };
    let network = NetworkParams { followers: vec![(link, ClockParams::default()); ROBOTS - 1] };
    Simulation::with_options(spec, RATE_HZ, SimOptions { network: Some(network), ..SimOptions::default() })
        .expect("valid")
}

fn bench_sweep_point(c: &mut Criterion) {
    let start = convoy();
    let metrics = MetricsAccumulator::new(start.spec().metrics_config(0.0));
    let mut group = c.benchmark_group("sweep_point_100_robots");
    group.throughput(Throughput::Elements(ROBOTS as u64));
    // The state lives across criterion's samples, so that together they
    // cycle through the whole run, not its first seconds over and over.
    let (mut sim, mut k) = (start.clone(), 0);
    group.bench_function("core_step", |b| {
        b.iter(|| {
            if k == RUN_STEPS {
                (sim, k) = (start.clone(), 0);
            }
            sim.advance().expect("law runs");
            k += 1;
            black_box(sim.samples().len())
        });
    });
    let (mut sim, mut acc, mut k) = (start.clone(), metrics.clone(), 0);
    group.bench_function("core_step_and_metrics", |b| {
        b.iter(|| {
            if k == RUN_STEPS {
                (sim, acc, k) = (start.clone(), metrics.clone(), 0);
            }
            sim.advance().expect("law runs");
            acc.push(k as f64 / RATE_HZ, sim.samples());
            k += 1;
            black_box(sim.samples().len())
        });
    });
    group.finish();
}

criterion_group!(benches, bench_sweep_point);
criterion_main!(benches);

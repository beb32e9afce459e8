//! Flight-core benchmarks (issue 2 targets, 2-core machine):
//! - one agent-step (plant RK4 + controller): <= 150 ns;
//! - a 160 s two-vehicle run at 1 kHz with streaming metrics: < 0.1 s;
//! - the whole `swarm reproduce` matrix (no logs or figures): < 2 s on both cores.

use control::Target;
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use sim::runner::evaluate;
use sim::study::matrix;
use sim::{Circumstance, ControllerKind, RunSpec, Scenario};
use std::time::Duration;

fn spec(name: &str, circumstance: Circumstance, controller: ControllerKind) -> RunSpec {
    RunSpec::new(Scenario::named(name).expect("known scenario"), circumstance, controller, 1)
        .expect("default gains")
}

fn agent_step(c: &mut Criterion) {
    for kind in [ControllerKind::Hinf, ControllerKind::Ibs] {
        let s = spec("path1", Circumstance::Nominal, kind);
        let mut agent = s.agents(true).remove(0);
        // Targets along the path, precomputed: the bench times the plant and the controller only.
        let targets: Vec<Target> = (0..4096).map(|k| s.scenario.reference.sample(k as f64 * 1e-3)).collect();
        let mut k = 0u64;
        c.bench_function(&format!("agent_step/{kind}"), |b| {
            b.iter(|| {
                let target = &targets[(k % 4096) as usize];
                if k.is_multiple_of(4096) {
                    // Restart on the path so the measured state never drifts away from it.
                    agent.vehicle.state = plant::State::at_rest(targets[0].p, 0.0);
                }
                let out = agent.step(k, black_box(target), 1e-3);
                k += 1;
                black_box(out.state.p)
            })
        });
    }
}

fn full_run(c: &mut Criterion) {
    let mut g = c.benchmark_group("run");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    for kind in [ControllerKind::Hinf, ControllerKind::Ibs] {
        let s = spec("path1", Circumstance::Nominal, kind);
        g.bench_function(format!("path1_160s_two_vehicles/{kind}"), |b| {
            b.iter(|| black_box(evaluate(&s, &mut []).formation_rmse_m))
        });
    }
    g.finish();
}

fn study(c: &mut Criterion) {
    let specs: Vec<RunSpec> =
        matrix().iter().map(|case| spec(case.scenario, case.circumstance, case.controller)).collect();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut g = c.benchmark_group("study");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    g.bench_function(format!("reproduce_matrix_{}_runs_{threads}_threads", specs.len()), |b| {
        b.iter(|| {
            let next = std::sync::atomic::AtomicUsize::new(0);
            std::thread::scope(|scope| {
                for _ in 0..threads {
                    scope.spawn(|| loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(s) = specs.get(i) else { break };
                        black_box(evaluate(s, &mut []).formation_rmse_m);
                    });
                }
            });
        })
    });
    g.finish();
}

criterion_group!(benches, parts, agent_step, full_run, study);
criterion_main!(benches);

fn parts(c: &mut Criterion) {
    let s = spec("path1", Circumstance::Nominal, ControllerKind::Hinf);
    let mut agent = s.agents(true).remove(0);
    let target = s.scenario.reference.sample(3.0);
    agent.vehicle.state = plant::State::at_rest(target.p + nalgebra::Vector3::new(0.01, -0.02, 0.005), 0.01);
    let x = agent.vehicle.state;
    let params = agent.vehicle.params;
    let out = agent.controller.update(&x, &target, 0.0);
    let act = plant::mix(&out.command, &params);
    let dist = plant::Disturbance::default();
    c.bench_function("part/controller", |b| {
        b.iter(|| black_box(agent.controller.update(black_box(&x), &target, 0.0)))
    });
    c.bench_function("part/mix", |b| b.iter(|| black_box(plant::mix(black_box(&out.command), &params))));
    c.bench_function("part/rk4", |b| {
        b.iter(|| black_box(plant::rk4_step(black_box(&x), &act, &dist, &params, 1e-3)))
    });
    c.bench_function("part/disturbance_none", |b| {
        b.iter(|| black_box(agent.disturbance.sample(black_box(5), 1e-3)))
    });
}

//! One plant step, one closed-loop tick (10 ms: the driver's, the plant's
//! and the ECU's frames encoded, E2E-protected and checked, one ECU step and
//! ten plant steps), a 100 s engine-drive run at the default 1 ms step, and
//! one UDDS closed loop (#13's goal: at most 0.5 s).
use criterion::{Criterion, black_box, criterion_group, criterion_main};
use hev_plant::{Environment, Plant, VehicleParams};
use hev_sim::open_loop::PaperRun;

fn bench(c: &mut Criterion) {
    let params = VehicleParams::paper();
    let act = PaperRun::Synergy.actuators();
    let env = Environment::default();
    let mut plant = Plant::new(params.clone());
    for _ in 0..2000 {
        plant.advance(&act, &env).unwrap();
    }
    c.bench_function("plant step (1 ms, synergy, moving)", |b| {
        b.iter(|| plant.advance(black_box(&act), black_box(&env)).unwrap())
    });
    let synergy = hev_sim::Scenario::load("synergy").unwrap();
    let mut rig = hev_sim::closed_loop::Rig::new(&params, synergy.initial_soc_pct).unwrap();
    let inputs = |t_ms: u64| hev_sim::driver_node::DriverInputs::from_scenario(&synergy, t_ms as f64 / 1000.0);
    while rig.time_ms() < 20_000 {
        rig.tick(Some(&inputs(rig.time_ms()))).unwrap();
    }
    c.bench_function("closed-loop tick (10 ms, synergy, moving)", |b| {
        b.iter(|| {
            let i = inputs(rig.time_ms().min(40_000));
            rig.tick(Some(black_box(&i))).unwrap().len()
        })
    });
    let mut g = c.benchmark_group("run");
    g.sample_size(10);
    g.bench_function("100 s engine drive at 1 ms", |b| {
        b.iter(|| {
            let mut p = Plant::new(params.clone());
            let act = PaperRun::EngineDrive.actuators();
            for _ in 0..100_000 {
                p.advance(&act, &env).unwrap();
            }
            p.state().v[0]
        })
    });
    let udds = hev_sim::Scenario::load("udds").unwrap();
    g.bench_function("UDDS closed loop (1369 s)", |b| {
        b.iter(|| hev_sim::closed_loop::run(black_box(&udds), &params, None, false).unwrap().frames)
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

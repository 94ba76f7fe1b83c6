//! Time of one 10 ms control step with its frames (receive + step), in
//! Synergy at speed; `ci/ecu-cost` counts its instructions.
use criterion::{Criterion, black_box, criterion_group, criterion_main};
use hev_ecu::{Calibration, Ecu, faults::FaultMemory};

#[path = "../examples/common/traffic.rs"]
mod traffic;

fn bench(c: &mut Criterion) {
    let steps = 30_000u32;
    let t = traffic::traffic(steps);
    let mut ecu = Ecu::new(Calibration::default(), FaultMemory::default());
    let mut k = 0usize;
    c.bench_function("ECU 10 ms step with its frames", |b| {
        b.iter(|| {
            if k == t.len() {
                // start over: a fresh controller and counters from 0 again
                ecu = Ecu::new(Calibration::default(), FaultMemory::default());
                k = 0;
            }
            let now = (k as u32 + 1) * 10;
            for (id, data) in &t[k] {
                ecu.receive(now, *id, false, data);
            }
            k += 1;
            black_box(ecu.step(now))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);

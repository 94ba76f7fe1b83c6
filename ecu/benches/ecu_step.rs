//! Time of one 10 ms control step with its frames (receive + step), in
//! Synergy at speed; `ci/ecu-cost` counts its instructions.
use criterion::{Criterion, black_box, criterion_group, criterion_main};
use hev_ecu::{Calibration, Ecu, faults::FaultMemory};
use hev_protocol::Message;
use hev_protocol::e2e::E2eSender;
use hev_protocol::messages::*;

fn traffic(steps: u32) -> Vec<Vec<(u16, [u8; 8])>> {
    let mut tx = [E2eSender::new(); 5];
    (1..=steps)
        .map(|k| {
            let mut out = Vec::new();
            let mut push = |mut m: Message, tx: &mut E2eSender| {
                m.protect(tx);
                out.push((m.spec().id, *m.as_bytes()));
            };
            if k % 2 == 0 {
                let mut d = DriverCommand::new();
                d.set_throttle_pedal_pct(30.0).unwrap();
                d.set_key_on(DriverCommandKeyOn::On).unwrap();
                push(d.into(), &mut tx[0]);
                push(PlantBrakes::new().into(), &mut tx[4]);
            }
            let mut e = PlantEngine::new();
            e.set_engine_speed_rpm(1500.0).unwrap();
            push(e.into(), &mut tx[1]);
            let mut v = PlantVehicle::new();
            v.set_vehicle_speed_kph(40.0).unwrap();
            push(v.into(), &mut tx[2]);
            let mut b = PlantBattery::new();
            b.set_battery_soc_pct(50.0).unwrap();
            push(b.into(), &mut tx[3]);
            out
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let steps = 30_000u32;
    let t = traffic(steps);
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

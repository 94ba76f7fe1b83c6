//! Runs the controller over realistic, pre-encoded traffic (the driver's
//! and the plant's frames at their DBC cycle times) for N steps: the
//! workload `ci/ecu-cost` counts with callgrind, inside `Ecu::step` and
//! `Ecu::receive` only. Usage: step_cost [N]
use std::hint::black_box;

use hev_ecu::{Calibration, Ecu, faults::FaultMemory};
use hev_protocol::Message;
use hev_protocol::e2e::E2eSender;
use hev_protocol::messages::*;

fn frames(t_ms: u32, tx: &mut [E2eSender; 5]) -> Vec<(u16, [u8; 8])> {
    let mut out = Vec::new();
    let mut push = |m: Message, tx: &mut E2eSender| {
        let mut m = m;
        m.protect(tx);
        out.push((m.spec().id, *m.as_bytes()));
    };
    if t_ms.is_multiple_of(20) {
        let mut d = DriverCommand::new();
        d.set_throttle_pedal_pct(30.0).unwrap();
        d.set_key_on(DriverCommandKeyOn::On).unwrap();
        push(d.into(), &mut tx[0]);
        let mut b = PlantBrakes::new();
        b.set_sun_band_force_n(0.0).unwrap();
        push(b.into(), &mut tx[4]);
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
}

fn main() {
    let n: u32 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(10_000);
    let warm = 100;
    let mut tx = [E2eSender::new(); 5];
    let traffic: Vec<Vec<(u16, [u8; 8])>> = (1..=warm + n).map(|k| frames(k * 10, &mut tx)).collect();
    let mut ecu = Ecu::new(Calibration::default(), FaultMemory::default());
    let mut sent = 0usize;
    for (k, step) in traffic.iter().enumerate() {
        let now = (k as u32 + 1) * 10;
        for (id, data) in step {
            ecu.receive(now, *id, false, data);
        }
        sent += black_box(ecu.step(now)).len();
    }
    println!("{} steps after {warm} warm-up, mode {:?}, {sent} frames out", n, ecu.mode());
}

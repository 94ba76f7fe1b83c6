//! Runs the controller over realistic, pre-encoded traffic for N steps: the
//! workload `ci/ecu-cost` counts with callgrind, inside `Ecu::step` and
//! `Ecu::receive` only. Usage: step_cost [N]
use std::hint::black_box;

use hev_ecu::{Calibration, Ecu, faults::FaultMemory};

#[path = "common/traffic.rs"]
mod traffic;

fn main() {
    let n: u32 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(10_000);
    let warm = 100;
    let steps = traffic::traffic(warm + n);
    let mut ecu = Ecu::new(Calibration::default(), FaultMemory::default());
    let mut sent = 0usize;
    for (k, step) in steps.iter().enumerate() {
        let now = (k as u32 + 1) * 10;
        for (id, data) in step {
            ecu.receive(now, *id, false, data);
        }
        sent += black_box(ecu.step(now)).len();
    }
    println!("{} steps after {warm} warm-up, mode {:?}, {sent} frames out", n, ecu.mode());
}

//! The ECU core on a Cortex-M4F, as it would run: frames from the CAN
//! peripheral into `receive`, the 10 ms task, frames out. The peripheral is
//! stood in for by `black_box`, so the whole core is linked and measured
//! (`ci/size`), not optimised away.
#![no_std]
#![no_main]

use core::hint::black_box;

use cortex_m_rt::entry;
use hev_ecu::{Calibration, Ecu, faults::FaultMemory};
use panic_halt as _;

#[entry]
fn main() -> ! {
    let mut ecu = Ecu::new(Calibration::default(), FaultMemory::default());
    let mut now: u32 = 0;
    loop {
        let (id, data): (u16, [u8; 8]) = black_box((0x300, [0; 8]));
        ecu.receive(now, id, false, &data);
        now = now.wrapping_add(10);
        for m in ecu.step(now) {
            black_box(m.as_bytes());
        }
    }
}

//! The ECU core alone on a Cortex-M4F: frames into `receive`, the 10 ms
//! task, frames out, the peripheral stood in for by `black_box` so that the
//! whole core is linked, not optimised away. `ci/size` holds this to the
//! budgets (32 KiB flash, 4 KiB RAM); the full image (`src/main.rs`, with
//! the driver, SLCAN, storage and reporting) is measured beside it.
#![no_std]
#![no_main]

#[path = "../vectors.rs"]
mod vectors;

use core::hint::black_box;

use cortex_m_rt::entry;
use hev_ecu::{Calibration, Ecu, faults::FaultMemory};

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

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    loop {
        cortex_m::asm::wfi();
    }
}

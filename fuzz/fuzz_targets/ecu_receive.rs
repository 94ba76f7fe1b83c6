//! The firmware on an arbitrary bus: frames of any ID, kind, length and
//! content at any time, interleaved with steps. It must never panic, and
//! never command both bands.
#![no_main]
use hev_ecu::{Calibration, Ecu, faults::FaultMemory};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: &[u8]| {
    let mut ecu = Ecu::new(Calibration::default(), FaultMemory::default());
    let mut now: u32 = 0;
    let mut rest = input;
    while let Some((&op, tail)) = rest.split_first() {
        rest = tail;
        match op % 4 {
            0 => {
                now = now.wrapping_add(10);
                let _ = ecu.step(now);
                let c = ecu.command();
                let r = ecu.calibration().band_released_n;
                assert!(!(c.sun_band_force_n > r && c.ring_band_force_n > r));
            }
            _ => {
                let Some((hdr, tail)) = rest.split_first_chunk::<3>() else { return };
                let id = u16::from_le_bytes([hdr[0], hdr[1]]) & 0x7FF;
                let len = (hdr[2] as usize % 12).min(tail.len());
                let (data, tail) = tail.split_at(len);
                ecu.receive(now, id, op & 0x80 != 0, data);
                rest = tail;
            }
        }
    }
});

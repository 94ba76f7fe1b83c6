//! An ISO-TP connection on a hostile bus: frames of any length and content
//! at any time, on the physical or the functional ID, interleaved with
//! sends, polls and timeouts. It must never panic; a received message
//! never exceeds the buffer; every frame it sends is a well-formed N_PDU.
#![no_main]
use hev_ecu::isotp::{Config, IsoTp};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: &[u8]| {
    let mut tp = IsoTp::<256>::new(Config { block_size: 4, st_min: 0xF3, ..Config::default() });
    let mut now: u64 = 0;
    let mut rest = input;
    while let Some((&op, tail)) = rest.split_first() {
        rest = tail;
        now += u64::from(op >> 3) * 997;
        match op & 7 {
            0 => {
                let len = rest.first().map_or(1, |&n| usize::from(n) * 2 + 1);
                let _ = tp.send(&vec![0xA5; len]);
            }
            1 => {
                let _ = tp.check_timeouts(now);
            }
            2 | 3 => {
                if let Some(f) = tp.poll(now) {
                    // SF 1-7, FF, CF or FC: never another N_PCI type
                    assert!(f[0] >> 4 <= 3, "{f:02X?}");
                    if f[0] >> 4 == 0 {
                        assert!((1..=7).contains(&(f[0] & 0x0F)), "{f:02X?}");
                    }
                }
            }
            _ => {
                let Some((&len, tail)) = rest.split_first() else { return };
                let len = usize::from(len % 10).min(tail.len());
                let (data, tail) = tail.split_at(len);
                let _ = tp.on_frame(now, data, op & 8 != 0);
                rest = tail;
            }
        }
        assert!(tp.message().len() <= 256);
    }
});

//! The records' flash as a hostile medium (#32): slots that start as any
//! bytes (garbage at power-up, a torn write, a tool's write), corrupted
//! byte by byte between writes. The ECU restoring from them must never
//! panic; a read returns a record no longer than its block's largest; and
//! a record written is read back whole until a byte of its slot changes.
#![no_main]
use hev_ecu::Ecu;
use hev_ecu::fee::{Fee, Medium, RamMedium, slot_len};
use hev_ecu::storage::{Block, Storage, record_max};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: &[u8]| {
    let mut fee = Fee::new(RamMedium::<2>::ERASED);
    let (init, mut ops) = input.split_at(input.len().min(64));
    // the slots' first bytes from the input (the rest erased)
    for (k, &b) in init.iter().enumerate() {
        let n = Block::ALL.len();
        let (block, slot) = (Block::ALL[k % n], (k / n) % 2);
        fee.medium.with_slot(block, slot, |bytes| {
            let at = (k * 37) % bytes.len();
            bytes[at] = b;
        });
    }
    let _ = Ecu::from_storage(&mut fee, 0);
    let mut written: [Option<Vec<u8>>; Block::ALL.len()] = Default::default();
    while let Some((&op, rest)) = ops.split_first() {
        ops = rest;
        let block = Block::ALL[usize::from(op) % Block::ALL.len()];
        match op >> 6 {
            0 | 1 => {
                // a record of some length
                let n = 1 + usize::from(op & 0x3F).min(record_max(block) - 1);
                let data: Vec<u8> = (0..n).map(|i| (i as u8).wrapping_mul(op)).collect();
                if fee.write(block, &data).is_ok() {
                    written[block.index()] = Some(data);
                }
            }
            2 => {
                // a byte of a slot changes
                let Some((&at, rest)) = ops.split_first() else { break };
                ops = rest;
                let slot = usize::from(at & 1);
                fee.medium.with_slot(block, slot, |bytes| {
                    let i = usize::from(at) * 7 % slot_len(block);
                    bytes[i] ^= op | 1;
                });
                written[block.index()] = None;
            }
            _ => {
                let _ = Ecu::from_storage(&mut fee, 0);
            }
        }
        let mut buf = [0u8; 1024];
        match fee.read(block, &mut buf) {
            Ok(n) => {
                assert!(n <= record_max(block) && n > 0);
                if let Some(w) = &written[block.index()] {
                    assert_eq!(&buf[..n], &w[..], "the record written reads back");
                }
            }
            Err(_) => assert!(written[block.index()].is_none(), "a record written is there"),
        }
    }
});

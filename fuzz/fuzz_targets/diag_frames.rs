//! The ECU's diagnostics on a hostile bus: any bytes on the diagnostic IDs
//! (0x7E0, 0x7DF), at any time, interleaved with steps and with the
//! transport's polls; the ECU's own records (the DIDs of
//! dbc/diagnostics.toml, the fault memory, SecurityAccess). It must never
//! panic, every frame it sends must be a whole ISO-TP frame (8 bytes, a
//! known PCI), and every response it completes must be a positive
//! response (SID + 0x40) or a three-byte negative one (0x7F, SID, NRC).
#![no_main]
use hev_ecu::diag::{FUNCTIONAL_ID, REQUEST_ID};
use hev_ecu::isotp::{Config, Indication, IsoTp};
use hev_ecu::{Calibration, Ecu, faults::FaultMemory};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: &[u8]| {
    let mut ecu = Ecu::new(Calibration::default(), FaultMemory::default());
    // the tester's end, to see whole responses
    let mut tester: IsoTp<4095> = IsoTp::new(Config::default());
    let mut now_us: u64 = 0;
    let mut rest = input;
    while let Some((&op, tail)) = rest.split_first() {
        rest = tail;
        match op % 4 {
            0 => {
                now_us += u64::from(op >> 2) * 997;
                let _ = ecu.step((now_us / 1000) as u32);
            }
            1 => {
                now_us += u64::from(op >> 2) * 61;
                while let Some(f) = ecu.diag_poll(now_us) {
                    assert!(matches!(f[0] >> 4, 0..=3), "PCI {f:02x?}");
                    if let Some(Indication::Message) = tester.on_frame(now_us, &f, false) {
                        let r = tester.message();
                        let first = r.first().copied().unwrap_or(0);
                        assert!((first == 0x7F && r.len() == 3) || (0x50..=0xC5).contains(&first), "{r:02x?}");
                    }
                }
                let _ = ecu.take_reset_request();
            }
            _ => {
                let Some((&len, tail)) = rest.split_first() else { return };
                let len = (len as usize % 10).min(tail.len());
                let (data, tail) = tail.split_at(len);
                let id = if op & 0x80 != 0 { FUNCTIONAL_ID } else { REQUEST_ID };
                ecu.diag_receive(now_us, id, data);
                rest = tail;
            }
        }
    }
});

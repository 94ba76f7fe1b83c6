//! XCP on a hostile bus: any bytes on XCP_Command at any time, interleaved
//! with steps (which sample the DAQ lists the bytes may have set up). The
//! ECU must never panic; every packet it sends must be a whole XCP packet
//! (a response, an error with a known code, an event, or a DAQ packet whose
//! PID is an ODT the lists have); whatever the downloads wrote must pass
//! the calibration's checks; and nothing outside the ECU's segments is
//! ever read (the memory is offsets, so a wild address can only be refused).
#![no_main]
use hev_ecu::xcp::daq::MAX_ODT;
use hev_ecu::xcp::{ERR, EV, RES};
use hev_ecu::{Calibration, Ecu, faults::FaultMemory};
use libfuzzer_sys::fuzz_target;

/// The error codes the slave sends (Part 2, 1.6.3).
const ERRORS: [u8; 13] = [0x00, 0x11, 0x20, 0x21, 0x22, 0x23, 0x24, 0x26, 0x27, 0x28, 0x29, 0x2A, 0x30];

fuzz_target!(|input: &[u8]| {
    let mut ecu = Ecu::new(Calibration::default(), FaultMemory::default());
    let mut now_ms: u32 = 0;
    let mut rest = input;
    // start connected half the time, so the corpus reaches the commands
    if input.first().is_some_and(|b| b & 1 == 1) {
        ecu.xcp_receive(0, &[0xFF, 0]);
    }
    while let Some((&op, tail)) = rest.split_first() {
        rest = tail;
        if op < 0x20 {
            now_ms = now_ms.wrapping_add(10);
            let _ = ecu.step(now_ms);
        } else {
            let len = usize::from(op % 9).min(rest.len());
            let (cto, tail) = rest.split_at(len);
            ecu.xcp_receive(u64::from(now_ms) * 1000, cto);
            rest = tail;
        }
        while let Some(p) = ecu.xcp_poll() {
            match p[0] {
                RES | EV => {}
                ERR => assert!(ERRORS.contains(&p[1]), "{p:02x?}"),
                pid => assert!(usize::from(pid) < MAX_ODT, "{p:02x?}"),
            }
        }
    }
    assert!(ecu.calibration().is_plausible());
    assert!(ecu.reference_calibration().is_plausible());
});

//! The controller's tests on the target: `hev_ecu::testbench::TESTS` (Table
//! 1's modes, the band interlock, E2E, input timeouts, the stored records)
//! run on the emulated Cortex-M4, each reported over semihosting as
//! `test NAME ... ok` or `... FAILED: why`; the emulator then exits with
//! status 0 if all passed, 1 if not (semihosting exit). A panic also exits
//! 1, naming its place. Run by tests/test_firmware.py:
//!
//!   qemu-system-arm -M mps2-an386 -nographic -monitor none \
//!     -semihosting-config enable=on,target=native -kernel .../hev-ecu-target-tests
#![no_std]
#![no_main]

#[path = "../vectors.rs"]
mod vectors;

use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hio};
use hev_ecu::testbench::TESTS;

fn say(parts: &[&str]) {
    if let Ok(mut out) = hio::hstdout() {
        for p in parts {
            let _ = out.write_all(p.as_bytes());
        }
        let _ = out.write_all(b"\n");
    }
}

#[entry]
fn main() -> ! {
    let mut failed = 0usize;
    for (name, test) in TESTS {
        match test() {
            Ok(()) => say(&["test ", name, " ... ok"]),
            Err(why) => {
                failed += 1;
                say(&["test ", name, " ... FAILED: ", why]);
            }
        }
    }
    if failed == 0 {
        say(&["target tests: all passed"]);
        debug::exit(debug::EXIT_SUCCESS);
    } else {
        say(&["target tests: some FAILED"]);
        debug::exit(debug::EXIT_FAILURE);
    }
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    match info.location() {
        Some(loc) => say(&["target tests: panic at ", loc.file()]),
        None => say(&["target tests: panic"]),
    }
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

//! #32: resets at pseudo-random instants during record writes, on the
//! emulated chip. The image writes fault memories into its records'
//! "flash" (`board::NvStorage`: Fee over RAM kept across a reset, the
//! image's own storage) one after another, each a different length, while
//! SysTick is armed to reset the chip (SYSRESETREQ) after a pseudo-random
//! number of cycles. After each reset it reads the block back and checks
//! that it is the record being written when the reset came or the one
//! before it. It reports over semihosting and exits 0 after `BOOTS` resets
//! if no record was lost, 1 at the first that was.
//!
//! QEMU's `-icount shift=0` makes every instant reproducible: the same
//! resets land on the same instructions on every run. Built with the
//! feature `one-slot` (a block written in place) the same run loses records,
//! which tests/test_firmware.py also shows.
//!
//!   qemu-system-arm -M mps2-an386 -nographic -monitor none -icount shift=0 \
//!     -semihosting-config enable=on,target=native -kernel .../hev-ecu-reset-tests
#![no_std]
#![no_main]

#[allow(dead_code)]
#[path = "../board.rs"]
mod board;
#[path = "../vectors.rs"]
mod vectors;

use core::ptr::addr_of_mut;

use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::{entry, exception};
use cortex_m_semihosting::{debug, hio};
use hev_ecu::Mode;
use hev_ecu::faults::{Dtc, DtcRecord, FAULT_CAPACITY, FAULT_MEMORY_VERSION, FaultMemory, FreezeFrame};
use hev_ecu::storage::{self, Block, RecordError, StorageError};

/// Resets to survive.
const BOOTS: u32 = 1_000;
/// The harness's mark in kept RAM: set once power-up is done.
const MAGIC: u32 = 0x4845_5652;

/// The harness's own account, kept over resets beside the records: words,
/// each aligned, which a reset cannot tear.
#[derive(Clone, Copy)]
enum W {
    Magic,
    /// Resets so far.
    Boots,
    /// The number of the last record whose write returned.
    Committed,
    /// The number of the record being written (= Committed between writes).
    Attempting,
    /// SysTick cycles one write takes (measured at power-up).
    WriteTicks,
    /// Resets that came while a write was under way ...
    MidWrite,
    /// ... after which the new record was read back ...
    New,
    /// ... or the previous one.
    Previous,
    /// Records written whole.
    Writes,
}

#[unsafe(link_section = ".uninit.harness")]
static mut HARNESS: [u32; 9] = [0; 9];

fn get(w: W) -> u32 {
    // SAFETY: a word of the static, in bounds (9 words, one per W); one
    // core; volatile, as a reset may come between any two accesses.
    unsafe { core::hint::black_box(addr_of_mut!(HARNESS)).cast::<u32>().add(w as usize).read_volatile() }
}

fn set(w: W, v: u32) {
    // SAFETY: as in `get`.
    unsafe { core::hint::black_box(addr_of_mut!(HARNESS)).cast::<u32>().add(w as usize).write_volatile(v) }
}

/// Record `k`: 1 to FAULT_CAPACITY DTC records (its length varies with k),
/// each carrying k, so that a mix of two records is told from either.
fn record(k: u32) -> FaultMemory {
    let dtcs = [Dtc::DriverTimeout, Dtc::PlantE2e, Dtc::MgOverspeed, Dtc::DeadlineMiss, Dtc::EngineOverspeed];
    let mut fm = FaultMemory::default();
    let n = 1 + (k as usize) % FAULT_CAPACITY.min(dtcs.len());
    for dtc in dtcs.iter().take(n) {
        let freeze = FreezeFrame {
            time_ms: k,
            mode: Mode::Synergy,
            engine_speed_rpm: k as f32,
            vehicle_speed_kph: 40.0,
            soc_pct: 55.0,
            throttle_pct: 20.0,
            can_id: k as u16,
        };
        let rec = DtcRecord { dtc: *dtc, status: 0x2F, occurrences: k as u16, aging_cycles: 0, freeze, last_ms: k };
        let _ = fm.records.push(rec);
    }
    fm
}

fn say(parts: &[&str], nums: &[u32]) {
    if let Ok(mut out) = hio::hstdout() {
        for (i, p) in parts.iter().enumerate() {
            let _ = out.write_all(p.as_bytes());
            if let Some(n) = nums.get(i) {
                let mut buf = [0u8; 10];
                let mut at = buf.len();
                let mut v = *n;
                loop {
                    at -= 1;
                    buf[at] = b'0' + (v % 10) as u8;
                    v /= 10;
                    if v == 0 {
                        break;
                    }
                }
                let _ = out.write_all(&buf[at..]);
            }
        }
        let _ = out.write_all(b"\n");
    }
}

fn xorshift32(mut x: u32) -> u32 {
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    x
}

/// Writes record `k` as the image does: `storage::store` into its Fee.
fn write(nv: &mut board::NvStorage, k: u32) -> Result<(), RecordError> {
    storage::store(nv, Block::FaultMemory, FAULT_MEMORY_VERSION, &record(k))
}

#[exception]
fn SysTick() {
    // the reset, at the instant the pseudo-random count ran out
    cortex_m::peripheral::SCB::sys_reset();
}

#[entry]
fn main() -> ! {
    let Some(mut p) = cortex_m::Peripherals::take() else { fail("no peripherals") };
    let Some(mut nv) = board::nv_storage() else { fail("records taken twice") };
    if get(W::Magic) != MAGIC {
        // power-up: the harness and the records start from nothing
        for w in [W::Boots, W::MidWrite, W::New, W::Previous, W::Writes] {
            set(w, 0);
        }
        let empty = storage::load::<_, FaultMemory>(&mut nv, Block::FaultMemory, FAULT_MEMORY_VERSION);
        if !matches!(empty, Err(RecordError::Storage(StorageError::Empty))) {
            fail("the records are not empty at power-up");
        }
        // the first writes timed on SysTick (its 24-bit count, no
        // interrupt): the longest, with both slots written and the largest
        // record, sets the span the resets are drawn from
        p.SYST.set_clock_source(SystClkSource::Core);
        p.SYST.set_reload(0x00FF_FFFF);
        p.SYST.clear_current();
        p.SYST.enable_counter();
        let mut ticks = 0;
        for k in 1..=FAULT_CAPACITY.min(5) as u32 {
            let start = SYST::get_current();
            if write(&mut nv, k).is_err() {
                fail("a first write failed");
            }
            // a 24-bit down-counter (cleared to 0, it reloads on its first tick)
            ticks = ticks.max(start.wrapping_sub(SYST::get_current()) & 0x00FF_FFFF);
            set(W::Committed, k);
            set(W::Attempting, k);
        }
        p.SYST.disable_counter();
        set(W::WriteTicks, ticks);
        set(W::Magic, MAGIC);
        say(&["reset tests: the longest record write takes ", " SysTick cycles; ", " resets follow"], &[ticks, BOOTS]);
    } else {
        let boots = get(W::Boots) + 1;
        set(W::Boots, boots);
        let (committed, attempting) = (get(W::Committed), get(W::Attempting));
        let found = storage::load::<_, FaultMemory>(&mut nv, Block::FaultMemory, FAULT_MEMORY_VERSION);
        let k = match found {
            Ok(fm) if fm == record(attempting) => attempting,
            Ok(fm) if fm == record(committed) => committed,
            _ => {
                say(
                    &["reset tests: boot ", ": LOST: neither record ", " nor ", " reads back"],
                    &[boots, committed, attempting],
                );
                fail("a record was lost");
            }
        };
        if attempting != committed {
            set(W::MidWrite, get(W::MidWrite) + 1);
            let outcome = if k == attempting { W::New } else { W::Previous };
            set(outcome, get(outcome) + 1);
        }
        set(W::Committed, k);
        set(W::Attempting, k);
        if boots >= BOOTS {
            say(
                &[
                    "reset tests: ",
                    " resets, ",
                    " before a write was acknowledged (",
                    " read the new record back, ",
                    " the previous one); ",
                    " records written whole; none lost",
                ],
                &[boots, get(W::MidWrite), get(W::New), get(W::Previous), get(W::Writes)],
            );
            debug::exit(debug::EXIT_SUCCESS);
            fail("did not exit");
        }
    }
    // arm the reset: 1 to 3 writes' worth of cycles from now
    let span = get(W::WriteTicks).clamp(1, 0x0055_0000) * 3;
    let delay = 1 + xorshift32(get(W::Boots).wrapping_mul(0x9E37_79B9) | 1) % span;
    p.SYST.set_clock_source(SystClkSource::Core);
    p.SYST.set_reload(delay);
    // an eighth of a write's time: under -icount shift=0 a SysTick (core
    // clock, 25 MHz) cycle is 40 instructions, and `delay` spins about one
    // instruction per count
    let settle = get(W::WriteTicks) * 5;
    p.SYST.clear_current();
    p.SYST.enable_interrupt();
    p.SYST.enable_counter();
    loop {
        let k = get(W::Committed) + 1;
        set(W::Attempting, k);
        if write(&mut nv, k).is_err() {
            fail("a write failed");
        }
        // the write is done, and not yet acknowledged (as an NvM job's end
        // is notified later): a reset here must find the new record
        cortex_m::asm::delay(settle);
        set(W::Committed, k);
        set(W::Writes, get(W::Writes) + 1);
    }
}

fn fail(why: &str) -> ! {
    say(&["reset tests: FAILED: ", why], &[]);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    match info.location() {
        Some(loc) => say(&["reset tests: panic at ", loc.file()], &[]),
        None => say(&["reset tests: panic"], &[]),
    }
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

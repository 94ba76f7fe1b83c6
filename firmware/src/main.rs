//! The ECU firmware image, on an emulated Cortex-M4 (QEMU `mps2-an386`).
//!
//! - the unchanged ECU core on its [`EcuDriver`];
//! - its CAN controller: SLCAN (Lawicel ASCII) over UART0
//!   ([`slcan_can::SlcanCan`], an `embedded_can::nb::Can`), as a USB-CAN
//!   adapter speaks it, so `slcand` or python-can's `slcan` interface
//!   connects it to a bus;
//! - the 10 ms task on SysTick (real time), or on each PLANT_Sync's
//!   simulated time once one arrives (lockstep);
//! - the malfunction lamp on the FPGA's LED register (an `OutputPin`);
//! - the calibration and fault memory as postcard records in a RAM region
//!   kept over a reset ([`board::NvStorage`]);
//! - diagnostics: UDS over ISO-TP on 0x7E0/0x7DF → 0x7E8 (the core's,
//!   off the 10 ms task); a tester's 0x11 stores the records and resets
//!   the chip (SYSRESETREQ), which boots again from them;
//! - no heap; a panic prints its reason over semihosting and exits.
//!
//! Every 10 s, and when lines are discarded or the DTC count changes, it
//! prints a status line over semihosting: steps, lateness (the cold first
//! step apart), deadline misses,
//! SLCAN lines discarded, the stack's high-water mark.
#![no_std]
#![no_main]

mod board;
mod slcan_can;
mod vectors;

use core::sync::atomic::Ordering;

use cortex_m_rt::{entry, exception};
use cortex_m_semihosting::debug;
use hev_ecu::diag::Identity;
use hev_ecu::driver::EcuDriver;
use hev_ecu::faults::FaultMemory;
use hev_ecu::{Calibration, Ecu};

use board::{BoardClock, Led0, Uart0};
use slcan_can::SlcanCan;

/// The stack is painted with this at boot; the first word not holding it,
/// from the bottom, is the deepest the stack has been.
const PAINT: u32 = 0xA5A5_5A5A;

unsafe extern "C" {
    static mut __sheap: u32;
    static _stack_start: u32;
}

/// Paints the free RAM between the static data and the current stack
/// pointer (less a margin for this function's frame).
fn paint_stack() {
    let bottom = core::ptr::addr_of_mut!(__sheap);
    let sp = cortex_m::register::msp::read() as usize;
    let mut p = bottom;
    while (p as usize) < sp - 64 {
        // SAFETY: free RAM below the live stack, above the statics.
        unsafe {
            p.write_volatile(PAINT);
            p = p.add(1);
        }
    }
}

/// The stack's high-water mark, bytes: from the first unpainted word to the top.
fn stack_used_b() -> usize {
    let top = core::ptr::addr_of!(_stack_start) as usize;
    let mut p: *const u32 = core::ptr::addr_of!(__sheap);
    // SAFETY: reads of the painted region.
    while (p as usize) < top && unsafe { p.read_volatile() } == PAINT {
        p = unsafe { p.add(1) };
    }
    top - p as usize
}

#[exception]
fn SysTick() {
    board::tick_1ms();
}

/// UART0's receive interrupt (IRQ 0), the only one unmasked: it wakes the
/// core from `wfi`; it is acknowledged here and the byte is read by the
/// main loop.
#[unsafe(no_mangle)]
extern "C" fn UART0RX() {
    board::Uart0::clear_rx_interrupt();
}

/// Any other exception (the faults have HardFault): halt, naming it.
#[exception]
unsafe fn DefaultHandler(irqn: i16) {
    let mut l = Report::new();
    l.s("hev-ecu-firmware: halted: unexpected exception ").n(irqn.unsigned_abs() as u64);
    l.print();
    debug::exit(debug::EXIT_FAILURE);
}

#[entry]
fn main() -> ! {
    paint_stack();
    let Some(cp) = cortex_m::Peripherals::take() else { halt("core peripherals taken twice") };
    board::start_systick(cp.SYST);
    // before the driver reads the clock: in lockstep it is simulated time
    let lockstep_boot = board::lockstep_requested();
    board::LOCKSTEP.store(lockstep_boot, Ordering::Release);
    let Some(mut storage) = board::nv_storage() else { halt("records taken twice") };
    let ecu = Ecu::new(Calibration::default(), FaultMemory::default());
    let mut driver = EcuDriver::new(ecu, SlcanCan::new(Uart0::new()), BoardClock, Led0);
    // the stored records, into the driver's ECU in place (one ECU on the stack)
    driver.ecu.restore(&mut storage, 0);
    driver.ecu.set_identity(Identity {
        serial: "HEVRIG-AN386-0001",
        software_version: concat!("hev-fw ", env!("CARGO_PKG_VERSION"), " commit ", env!("HEV_GIT_COMMIT")),
    });
    let dtcs_kept = driver.ecu.faults().records.len();
    let mut l = Report::new();
    l.s("hev-ecu-firmware: mps2-an386, SLCAN on UART0, 10 ms task ");
    l.s(if lockstep_boot { "on each PLANT_Sync (lockstep)" } else { "on SysTick" });
    l.s("; ").n(dtcs_kept as u64).s(" DTC(s) kept");
    l.print();
    // On SysTick, the schedule starts now: the restore and the banner (slow
    // over semihosting) are start-up, not the first step's lateness.
    // Lockstep steps at the plant's simulated ticks and is left as it is.
    if !lockstep_boot {
        driver.start_now();
    }
    let (mut steps, mut misses, mut worst_late_us) = (0u32, 0u32, 0u64);
    // The first step on SysTick is cold: under QEMU's TCG the emulator
    // translates the code of the step as it first runs it, on the wall
    // clock (10.9 ms late in a CI run, 266,433 cycles against 22,467 on
    // average; under -icount that step is 450 cycles against 334:
    // measured). Its lateness is reported apart; the worst and the count
    // over 10 ms are the steps' after it.
    let mut first_late_us = 0u64;
    // core cycles per step with its frames (an instruction count under -icount)
    let (mut step_cycles_max, mut step_cycles_sum) = (0u64, 0u64);
    let (mut reported_discards, mut reported_dtcs) = (0u32, dtcs_kept);
    let mut reported_controller = hev_ecu::ControllerState::ErrorActive;
    let mut reported_secoc = None;
    loop {
        let lockstep = board::LOCKSTEP.load(Ordering::Relaxed);
        if !lockstep {
            let due = driver.deadline_us();
            let c0 = BoardClock::cycles();
            let p = driver.poll();
            if p.stepped {
                // saturating: in one whole UDDS under TCG (ci/fil-cycle, 136,000 steps) the
                // clock read once came back 9,782 cycles behind the step's
                // start, which wrapped to 2^64 - 9,782 as the maximum
                let dc = BoardClock::cycles().saturating_sub(c0);
                step_cycles_max = step_cycles_max.max(dc);
                step_cycles_sum = step_cycles_sum.wrapping_add(dc);
                steps += 1;
                let late = BoardClock::real_us().saturating_sub(due);
                if steps == 1 {
                    first_late_us = late;
                } else {
                    worst_late_us = worst_late_us.max(late);
                    if late > 10_000 {
                        misses += 1;
                    }
                }
            }
        } else {
            driver.receive_one();
            // diagnostics on the simulated clock (STmin and the ISO-TP
            // timeouts count in ticks)
            driver.send_diag(&mut hev_ecu::driver::Poll::default());
        }
        if let Some(tick) = driver.ecu.sync_pending() {
            // Lockstep from the first PLANT_Sync on: one step per tick at its
            // simulated time; the frames after it are received at the next
            // tick's time (as `hev ecu --lockstep` does).
            board::LOCKSTEP.store(true, Ordering::Release);
            let now_ms = tick.wrapping_mul(10);
            board::SIM_US.store(now_ms.wrapping_mul(1000), Ordering::Release);
            let c0 = BoardClock::cycles();
            driver.step_now(now_ms);
            let dc = BoardClock::cycles().saturating_sub(c0);
            step_cycles_max = step_cycles_max.max(dc);
            step_cycles_sum = step_cycles_sum.wrapping_add(dc);
            steps += 1;
            board::SIM_US.store(now_ms.wrapping_add(10).wrapping_mul(1000), Ordering::Release);
        }
        // the link's fault confinement (bus-off: U0001-88, nothing sent)
        driver.sync_controller_state();
        let _ = driver.persist(&mut storage);
        if driver.take_reset_request().is_some() {
            // a tester's 0x11, its response sent: the records are stored
            // (above), then the chip resets and boots from them
            let mut l = Report::new();
            l.s("hev-ecu-firmware: reset by a tester after ").n(u64::from(steps)).s(" steps");
            l.print();
            cortex_m::peripheral::SCB::sys_reset();
        }
        // SecOC's keys taken (from the records, or a tester's 0x31 0x0202)
        // or forgotten: named once, with the trip and the stack so far
        let secoc = driver.ecu.secoc_record().map(|r| r.trip);
        if secoc != reported_secoc {
            reported_secoc = secoc;
            let mut l = Report::new();
            match secoc {
                Some(trip) => l.s("hev-ecu-firmware: SecOC provisioned, trip ").n(u64::from(trip)),
                None => l.s("hev-ecu-firmware: SecOC not provisioned"),
            };
            l.s(", stack ").n(stack_used_b() as u64).s(" B");
            l.print();
        }
        let discarded = driver.can().discarded();
        let dtcs = driver.ecu.faults().records.len();
        let controller = driver.ecu.controller_state();
        if discarded != reported_discards
            || dtcs != reported_dtcs
            || controller != reported_controller
            || (steps > 0 && steps % 1000 == 0 && !driver.can().reported_at(steps))
        {
            (reported_discards, reported_dtcs, reported_controller) = (discarded, dtcs, controller);
            let mut l = Report::new();
            l.s("hev-ecu-firmware: ").n(u64::from(steps)).s(" steps, mode ").s(driver.ecu.mode().name());
            l.s(", ").n(dtcs as u64).s(" DTC(s), lateness max ").n(worst_late_us);
            l.s(" us, ").n(u64::from(misses)).s(" over 10 ms (the cold first step apart: ").n(first_late_us);
            l.s(" us), ").n(u64::from(driver.ecu.deadline_misses()));
            l.s(" deadline misses, slcan ").n(u64::from(discarded)).s(" lines discarded, ");
            l.n(u64::from(driver.can().tx_dropped())).s(" frames not sent, stack ").n(stack_used_b() as u64).s(" B");
            l.s(", controller ").s(controller_name(controller)).s(" tec ");
            l.n(u64::from(driver.can().confinement().transmit_error_count()));
            l.s(" bus-offs ").n(u64::from(driver.ecu.bus_off_count()));
            l.s(", step cycles mean ").n(step_cycles_sum / u64::from(steps.max(1))).s(" max ").n(step_cycles_max);
            l.print();
        }
        // Sleep to the next byte or SysTick (1 ms) when no byte is waiting:
        // checked with interrupts masked, so that one arriving between the
        // check and the `wfi` still wakes it.
        if !lockstep && !driver.can().rx_waiting() {
            cortex_m::asm::wfi();
        }
    }
}

/// The status line's name for a controller state.
fn controller_name(s: hev_ecu::ControllerState) -> &'static str {
    match s {
        hev_ecu::ControllerState::ErrorActive => "error-active",
        hev_ecu::ControllerState::ErrorPassive => "error-passive",
        hev_ecu::ControllerState::BusOff => "bus-off",
    }
}

/// A status line, written without `core::fmt` (which would double the
/// image): text and decimal numbers through a small buffer, which goes out
/// over semihosting whenever it fills and at the end of the line (a line
/// buffer of its own length would sit on the stack: #14's 4 KiB).
struct Report {
    buf: heapless::Vec<u8, 64>,
}

impl Report {
    fn new() -> Self {
        Report { buf: heapless::Vec::new() }
    }

    fn push(&mut self, b: u8) {
        if self.buf.is_full() {
            self.flush();
        }
        let _ = self.buf.push(b);
    }

    fn flush(&mut self) {
        if let Ok(mut out) = cortex_m_semihosting::hio::hstdout() {
            let _ = out.write_all(&self.buf);
        }
        self.buf.clear();
    }

    fn s(&mut self, text: &str) -> &mut Self {
        for b in text.bytes() {
            self.push(b);
        }
        self
    }

    fn n(&mut self, mut v: u64) -> &mut Self {
        let mut digits = [0u8; 20];
        let mut k = digits.len();
        while let Some(d) = k.checked_sub(1).and_then(|i| digits.get_mut(i)) {
            k -= 1;
            *d = b'0' + (v % 10) as u8;
            v /= 10;
            if v == 0 {
                break;
            }
        }
        for d in digits.get(k..).unwrap_or(&[]) {
            self.push(*d);
        }
        self
    }

    fn print(&mut self) {
        self.push(b'\n');
        self.flush();
    }
}

fn halt(why: &str) -> ! {
    Report::new().s("hev-ecu-firmware: halted: ").s(why).print();
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

/// A panic halts with its place (file and line) over semihosting; the
/// message itself would need `core::fmt`.
#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    let mut l = Report::new();
    l.s("hev-ecu-firmware: panic");
    if let Some(loc) = info.location() {
        l.s(" at ").s(loc.file()).s(":").n(u64::from(loc.line()));
    }
    l.print();
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

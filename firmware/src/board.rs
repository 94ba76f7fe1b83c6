//! The board: Arm MPS2 with the AN386 image (Cortex-M4 at 25 MHz), as QEMU's
//! `mps2-an386` emulates it. Only what the ECU uses: UART0 (CMSDK APB UART)
//! for SLCAN, the FPGA's LED register for the malfunction lamp, SysTick for
//! the 1 ms time base, and a RAM region the loader leaves alone as the
//! "flash" of the calibration and fault memory.
use core::sync::atomic::{AtomicBool, AtomicU32, Ordering};

use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;
use hev_ecu::driver::{Clock, systick_clocks};
use hev_ecu::fee::{Fee, Medium, slot_len};
use hev_ecu::storage::Block;

/// The core clock (MPS2: 25 MHz).
pub const SYSCLK_HZ: u32 = 25_000_000;

/// CMSDK APB UART0.
const UART0: usize = 0x4000_4000;
/// FPGA I/O: LED0 register (bit 0: LED 0).
const FPGAIO_LED0: usize = 0x4002_8000;

/// UART0 as a byte pipe, read by polling (QEMU holds bytes back while its
/// one-byte receive buffer is full, so none are lost); its receive
/// interrupt only wakes the core from `wfi`, so that a byte is taken as
/// soon as it arrives and the emulator hands over the next.
pub struct Uart0;

/// UART0's receive interrupt on the MPS2 (IRQ 0; its transmit one is 1).
#[derive(Clone, Copy)]
pub struct Uart0Rx;

// SAFETY: 0 is the MPS2 AN386's UART0 receive interrupt number.
unsafe impl cortex_m::interrupt::InterruptNumber for Uart0Rx {
    fn number(self) -> u16 {
        0
    }
}

impl Uart0 {
    const DATA: usize = UART0;
    const STATE: usize = UART0 + 0x4;
    const CTRL: usize = UART0 + 0x8;
    const INTCLEAR: usize = UART0 + 0xC;
    const BAUDDIV: usize = UART0 + 0x10;

    /// Enables transmit and receive at 115200 baud, and the receive
    /// interrupt (CTRL bit 3) in the NVIC.
    pub fn new() -> Self {
        // SAFETY: the UART's registers, at their documented addresses; only
        // this driver touches them. Unmasking IRQ 0 is sound: its handler
        // (`DefaultHandler` in main.rs) only clears the UART's flag.
        unsafe {
            core::ptr::write_volatile(Self::BAUDDIV as *mut u32, SYSCLK_HZ / 115_200);
            core::ptr::write_volatile(Self::CTRL as *mut u32, 0b1011);
            cortex_m::peripheral::NVIC::unmask(Uart0Rx);
        }
        Uart0
    }

    /// Acknowledges the receive interrupt (the byte stays for `read`).
    pub fn clear_rx_interrupt() {
        // SAFETY: a write of 1 to INTCLEAR's RX bit clears only that flag.
        unsafe { core::ptr::write_volatile(Self::INTCLEAR as *mut u32, 0b10) };
    }

    fn state(&self) -> u32 {
        // SAFETY: a read of the UART's status register.
        unsafe { core::ptr::read_volatile(Self::STATE as *const u32) }
    }

    /// A received byte, if one is waiting.
    pub fn read(&mut self) -> Option<u8> {
        if self.state() & 0b10 == 0 {
            return None;
        }
        // SAFETY: a read of the data register takes the byte.
        Some(unsafe { core::ptr::read_volatile(Self::DATA as *const u32) } as u8)
    }

    /// Sends a byte, waiting at most `spins` polls for room; false if none came.
    pub fn write(&mut self, b: u8, spins: u32) -> bool {
        for _ in 0..spins {
            if self.state() & 0b1 == 0 {
                // SAFETY: a write of the data register sends the byte.
                unsafe { core::ptr::write_volatile(Self::DATA as *mut u32, u32::from(b)) };
                return true;
            }
        }
        false
    }
}

/// The malfunction indicator lamp: LED 0 of the FPGA I/O block.
pub struct Led0;

impl embedded_hal::digital::ErrorType for Led0 {
    type Error = core::convert::Infallible;
}

impl embedded_hal::digital::OutputPin for Led0 {
    fn set_low(&mut self) -> Result<(), Self::Error> {
        // SAFETY: the LED register; only the lamp uses it.
        unsafe { core::ptr::write_volatile(FPGAIO_LED0 as *mut u32, 0) };
        Ok(())
    }

    fn set_high(&mut self) -> Result<(), Self::Error> {
        // SAFETY: as above.
        unsafe { core::ptr::write_volatile(FPGAIO_LED0 as *mut u32, 1) };
        Ok(())
    }
}

/// Milliseconds since boot, counted by the SysTick exception: the low word
/// (it wraps after 49.7 days) ...
static MS: AtomicU32 = AtomicU32::new(0);
/// ... and the high word, counted when the low one wraps (no 64-bit
/// atomics on the Cortex-M4), so that the clock never goes back (#32).
static MS_HIGH: AtomicU32 = AtomicU32::new(0);
/// In lockstep the ECU runs on the simulation's clock, not its own.
pub static LOCKSTEP: AtomicBool = AtomicBool::new(false);
/// Lockstep: the simulated time, µs (32 bits: 71 min of simulated time).
pub static SIM_US: AtomicU32 = AtomicU32::new(0);

/// Whether the loader started the image for lockstep: its semihosting
/// command line (QEMU's `-append`) holds the word `lockstep`. It then steps
/// only on PLANT_Sync from its first moment, as `hev ecu --lockstep` does,
/// and not on SysTick before the first one arrives.
pub fn lockstep_requested() -> bool {
    let mut buf = [0u8; 64];
    let mut block = [buf.as_mut_ptr() as usize, buf.len()];
    // SAFETY: SYS_GET_CMDLINE writes at most block[1] bytes into block[0]
    // and their count into block[1].
    let status =
        unsafe { cortex_m_semihosting::syscall1(cortex_m_semihosting::nr::GET_CMDLINE, block.as_mut_ptr() as usize) };
    // the line ends at its NUL (QEMU leaves the length as it was)
    let n = block[1].min(buf.len());
    let line = buf[..n].split(|b| *b == 0).next().unwrap_or(&[]);
    status == 0 && line.split(|b| *b == b' ').any(|w| w == b"lockstep")
}

/// Starts SysTick at 1 kHz from the core clock.
pub fn start_systick(mut syst: SYST) {
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(SYSCLK_HZ / 1000 - 1);
    syst.clear_current();
    syst.enable_interrupt();
    syst.enable_counter();
}

/// Called by the SysTick exception.
pub fn tick_1ms() {
    if MS.fetch_add(1, Ordering::AcqRel) == u32::MAX {
        MS_HIGH.fetch_add(1, Ordering::AcqRel);
    }
}

/// Milliseconds since boot, 64 bits: both words read again if the
/// exception came between them.
fn ms_since_boot() -> u64 {
    loop {
        let high = MS_HIGH.load(Ordering::Acquire);
        let low = MS.load(Ordering::Acquire);
        if MS_HIGH.load(Ordering::Acquire) == high {
            return (u64::from(high) << 32) | u64::from(low);
        }
    }
}

/// The ECU's clock: SysTick's milliseconds and the counter within the
/// current one in real time; the simulation's time in lockstep.
pub struct BoardClock;

impl BoardClock {
    /// Core clock cycles since boot: SysTick's milliseconds and its count
    /// within the current one (25 MHz; 64 bits of milliseconds: it does not wrap), read
    /// again if a SysTick came between the two or the counter read 0 (see
    /// `hev_ecu::driver::systick_clocks`: a pending wrap then cannot be
    /// placed). Under QEMU's `-icount shift=0` a cycle is 40 instructions,
    /// which makes this an instruction counter.
    pub fn cycles() -> u64 {
        loop {
            let ms = ms_since_boot();
            let pending_before = cortex_m::peripheral::SCB::is_pendst_pending();
            let cvr = SYST::get_current();
            let pending_after = cortex_m::peripheral::SCB::is_pendst_pending();
            if ms_since_boot() == ms
                && pending_before == pending_after
                && let Some(cycles) = systick_clocks(ms, pending_after, cvr, SYSCLK_HZ / 1000 - 1)
            {
                return cycles;
            }
        }
    }

    /// Real time since boot, µs.
    pub fn real_us() -> u64 {
        Self::cycles() / u64::from(SYSCLK_HZ / 1_000_000)
    }
}

impl Clock for BoardClock {
    fn now_us(&mut self) -> u64 {
        if LOCKSTEP.load(Ordering::Acquire) { u64::from(SIM_US.load(Ordering::Acquire)) } else { Self::real_us() }
    }
}

/// The records' "flash": two slots per block (`hev_ecu::fee`, written
/// alternately, the newest valid one read back), each as long as the block's
/// largest record and the Fee trailer (`fee::slot_len`). With the feature
/// `one-slot`, one slot per block written in place: what the reset test
/// (bin hev-ecu-reset-tests) shows loses records.
const SLOTS: usize = if cfg!(feature = "one-slot") { 1 } else { 2 };

/// The slots, in RAM the loader does not touch (`.uninit`: not zeroed at
/// boot, not reloaded on a reset), as a flash sector keeps them. Garbage at
/// power-up fails the slots' CRC-32, and the ECU starts from its defaults.
#[unsafe(link_section = ".uninit.hev_nv")]
static mut NV_CALIBRATION: [[u8; slot_len(Block::Calibration)]; SLOTS] = [[0xFF; slot_len(Block::Calibration)]; SLOTS];
#[unsafe(link_section = ".uninit.hev_nv")]
static mut NV_FAULT_MEMORY: [[u8; slot_len(Block::FaultMemory)]; SLOTS] = [[0xFF; slot_len(Block::FaultMemory)]; SLOTS];
#[unsafe(link_section = ".uninit.hev_nv")]
static mut NV_DIAGNOSTIC: [[u8; slot_len(Block::Diagnostic)]; SLOTS] = [[0xFF; slot_len(Block::Diagnostic)]; SLOTS];
#[unsafe(link_section = ".uninit.hev_nv")]
static mut NV_SECOC: [[u8; slot_len(Block::SecOc)]; SLOTS] = [[0xFF; slot_len(Block::SecOc)]; SLOTS];

/// The kept RAM as a Fee medium: one exists ([`nv_storage`] hands it out
/// once), and its slots are reached only through it, so `&mut self` is the
/// only way in. No critical section: no interrupt handler touches the
/// slots, and a reset (or the reset test's SysTick) must be able to land on
/// any instruction of a write, as a power loss does.
pub struct NvMedium(());

impl Medium for NvMedium {
    const SLOTS: usize = SLOTS;

    /// The slot. The slots are reached through `black_box`: what the
    /// "flash" holds was written before this boot (or by a tool), not by
    /// this program, so the compiler must not take their initialisers for
    /// their contents (the calibration's slots, which the image itself
    /// never writes, would fold to erased).
    fn with_slot<R>(&mut self, block: Block, slot: usize, f: impl FnOnce(&mut [u8]) -> R) -> R {
        let mut none = [0u8; 0];
        // SAFETY: the only NvMedium is borrowed mutably for this call, and
        // the reference ends with it.
        let bytes: &mut [u8] = unsafe {
            match block {
                Block::Calibration => (*core::hint::black_box(core::ptr::addr_of_mut!(NV_CALIBRATION)))
                    .get_mut(slot)
                    .map(|s| s.as_mut_slice()),
                Block::FaultMemory => (*core::hint::black_box(core::ptr::addr_of_mut!(NV_FAULT_MEMORY)))
                    .get_mut(slot)
                    .map(|s| s.as_mut_slice()),
                Block::Diagnostic => (*core::hint::black_box(core::ptr::addr_of_mut!(NV_DIAGNOSTIC)))
                    .get_mut(slot)
                    .map(|s| s.as_mut_slice()),
                Block::SecOc => {
                    (*core::hint::black_box(core::ptr::addr_of_mut!(NV_SECOC))).get_mut(slot).map(|s| s.as_mut_slice())
                }
            }
        }
        .unwrap_or(&mut none);
        f(bytes)
    }
}

/// The records' storage: Fee over the kept RAM.
pub type NvStorage = Fee<NvMedium>;

static NV_TAKEN: AtomicBool = AtomicBool::new(false);

/// The records, as the image keeps them: the first call only.
pub fn nv_storage() -> Option<NvStorage> {
    (!NV_TAKEN.swap(true, Ordering::AcqRel)).then(|| Fee::new(NvMedium(())))
}

//! The thin loop that runs the core on hardware: any
//! [`embedded_can::nb::Can`] (a chip's CAN peripheral, socketcan's
//! `CanSocket`), a [`Clock`], and the malfunction indicator lamp as an
//! `embedded_hal` [`OutputPin`].
use embedded_can::{Error as _, ErrorKind, Frame, Id, StandardId, nb::Can};
use embedded_hal::digital::OutputPin;

use crate::diag::{self, DIAG_RECORD_VERSION};
use crate::storage::{self, Block, Storage};
use crate::uds::Reset;
use crate::{CALIBRATION_VERSION, Ecu, faults};

/// Monotonic time, as a chip's timer gives it.
pub trait Clock {
    /// Microseconds since an arbitrary start (wrapping).
    fn now_us(&mut self) -> u64;
}

/// A SysTick-style timer's reading as a count of its clocks since it
/// started: `wraps` (the count its exception has kept), whether a wrap is
/// pending (its exception not yet taken: masked, or not yet delivered), and
/// the down-counter `current`, which runs `reload` → 0, pends its exception
/// on the step from 1 to 0 and reloads on the next clock (Armv7-M ARM,
/// B3.3).
///
/// `None` while the counter reads 0: that clock is the old period's last,
/// but its wrap may be pending, counted by an exception already taken
/// within the clock (QEMU holds 0 for one SysTick clock, 40 instructions
/// under `-icount shift=0`), or not pended yet (QEMU's timer expired but
/// its callback not run). No reading of the three can tell which: read
/// again. Counting it as pending put a reading one period ahead and the
/// next one a period back (a step measured as 2^64 − 24,496 cycles).
///
/// Once the counter has reloaded, a pending wrap counts. The reading is
/// monotone as long as the exception is not held off for a whole period
/// (one pending bit cannot count two wraps). It wraps after 2^64 clocks.
pub const fn systick_clocks(wraps: u64, wrap_pending: bool, current: u32, reload: u32) -> Option<u64> {
    if current == 0 {
        return None;
    }
    let period = reload as u64 + 1;
    let current = if current > reload { reload } else { current };
    let wraps = wraps.wrapping_add(wrap_pending as u64);
    Some(wraps.wrapping_mul(period).wrapping_add((reload - current) as u64))
}

/// What a pass of the loop did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Poll {
    /// Frames taken off the bus.
    pub received: u32,
    /// Whether the control step ran.
    pub stepped: bool,
    /// Frames handed to the bus.
    pub sent: u32,
    /// Frames the bus would not take (full or failed).
    pub send_failed: u32,
    /// Diagnostic frames sent (off the step: ISO-TP at its own pace).
    pub diag_sent: u32,
    /// Frames not handed to the bus because the controller is bus-off.
    pub bus_off_dropped: u32,
    /// How long the step took on the driver's clock, µs (0 if none ran).
    pub step_us: u32,
    /// XCP packets sent (off the step: responses and events).
    pub xcp_sent: u32,
}

/// A CAN device that knows its controller's fault confinement state
/// (SocketCAN from its error frames, an adapter from its status flags, the
/// simulated bus from its error counters). A board with one calls
/// [`EcuDriver::sync_controller_state`] each pass of its loop.
pub trait CanController {
    /// The controller's state now.
    fn controller_state(&mut self) -> crate::ControllerState;
}

/// Errors the loop reports (it never stops the controller).
#[derive(Debug)]
pub enum DriverError<E> {
    /// The CAN device failed.
    Can(E),
}

/// The core on a CAN device, a clock and a lamp.
pub struct EcuDriver<C, K, P> {
    /// The controller.
    pub ecu: Ecu,
    can: C,
    clock: K,
    mil: P,
    start_us: u64,
    /// The controller's time at the last poll, µs since the start: where
    /// its `u32` milliseconds are on the 64-bit line.
    last_uptime_us: u64,
    /// A diagnostic frame the device would not take yet: sent first next time.
    diag_pending: Option<[u8; 8]>,
}

impl<C, K, P> EcuDriver<C, K, P>
where
    C: Can,
    K: Clock,
    P: OutputPin,
{
    /// Wraps a controller.
    pub fn new(ecu: Ecu, can: C, mut clock: K, mil: P) -> Self {
        let start_us = clock.now_us();
        EcuDriver { ecu, can, clock, mil, start_us, last_uptime_us: 0, diag_pending: None }
    }

    /// Starts the schedule now: the controller's time 0 and its first
    /// step's deadline are this instant, not the driver's construction. A
    /// board calls it once its start-up work is done (records restored, a
    /// banner printed), before the first step, so that work is not counted
    /// as the first step's lateness.
    pub fn start_now(&mut self) {
        self.start_us = self.clock.now_us();
    }

    /// Sets the controller's time to `uptime_ms` now, as if it had run that
    /// long: its millisecond clock is a `u32`, which wraps after 49.7 days
    /// on a bench never switched off, and this is how a test reaches the
    /// wrap without running 49.7 days (#32).
    pub fn set_uptime_ms(&mut self, uptime_ms: u64) {
        self.start_us = self.clock.now_us().wrapping_sub(uptime_ms.wrapping_mul(1000));
        self.last_uptime_us = uptime_ms.wrapping_mul(1000);
    }

    /// Microseconds since the schedule started: the diagnostics' time.
    fn now_us(&mut self) -> u64 {
        self.clock.now_us().wrapping_sub(self.start_us)
    }

    /// When the next step is due, in the clock's own microseconds: the
    /// controller's deadline (a `u32` of milliseconds, which wraps) placed
    /// on the 64-bit line beside the last poll's time, so that it does not
    /// fall 49.7 days into the past when the milliseconds wrap.
    pub fn deadline_us(&self) -> u64 {
        let last_ms = self.last_uptime_us / 1000;
        let due_ms = match self.ecu.poll_at() {
            Some(d) => last_ms.wrapping_add_signed(i64::from(d.wrapping_sub(last_ms as u32) as i32)),
            None => last_ms,
        };
        self.start_us.wrapping_add(due_ms.wrapping_mul(1000))
    }

    /// When the loop has something to do next, in the clock's own
    /// microseconds: the next step, or sooner a diagnostic frame (STmin
    /// apart) or an ISO-TP timeout.
    pub fn next_wake_us(&self) -> u64 {
        let diag = self.ecu.diag_deadline_us().map(|d| self.start_us.wrapping_add(d));
        let step = self.deadline_us();
        match diag {
            Some(d) if self.diag_pending.is_some() || (d.wrapping_sub(step) as i64) < 0 => d,
            _ if self.diag_pending.is_some() => self.start_us,
            _ => step,
        }
    }

    /// Restarts the controller, as a reset does: `ecu` is the one the board
    /// made from its records; a diagnostic frame not yet sent is dropped.
    /// Its clock runs on: a board on the wall clock calls
    /// [`EcuDriver::start_now`] after it (the schedule from the restart), a
    /// lockstep one does not (the steps come at the plant's ticks, and the
    /// frames must be stamped on the same clock).
    pub fn restart(&mut self, ecu: Ecu) {
        self.ecu = ecu;
        self.diag_pending = None;
    }

    /// The reset a tester asked for (0x11), once its response has gone:
    /// the board stores its records and restarts ([`EcuDriver::restart`]).
    pub fn take_reset_request(&mut self) -> Option<Reset> {
        self.ecu.take_reset_request()
    }

    /// Takes the parts back: controller, device, lamp pin.
    pub fn into_parts(self) -> (Ecu, C, P) {
        (self.ecu, self.can, self.mil)
    }

    /// The device, e.g. to close it.
    pub fn can(&mut self) -> &mut C {
        &mut self.can
    }

    /// Takes every frame waiting, runs the step if it is due, sends; then
    /// the diagnostic frames due ([`EcuDriver::send_diag`]).
    pub fn poll(&mut self) -> Poll {
        let mut poll = self.poll_step();
        self.send_diag(&mut poll);
        poll
    }

    /// [`EcuDriver::poll`] without the diagnostic frames: a board that
    /// batches the step's frames sends those first, then calls
    /// [`EcuDriver::send_diag`] unbatched (a consecutive frame goes on the
    /// bus when its STmin has passed, not when a batch is flushed).
    pub fn poll_step(&mut self) -> Poll {
        let mut poll = Poll::default();
        // Drain the receive queue; a receive error is counted as nothing
        // received (the bus tells again with the next frame).
        for _ in 0..256 {
            if !self.receive_one() {
                break;
            }
            poll.received += 1;
        }
        self.last_uptime_us = self.now_us();
        let now = (self.last_uptime_us / 1000) as u32;
        if self.ecu.step_due(now) {
            poll = self.run_step(now, poll);
        }
        poll
    }

    /// Sends the diagnostic frames due now (a whole block at STmin 0), then
    /// the XCP packets waiting.
    pub fn send_diag(&mut self, poll: &mut Poll) {
        let Some(id) = StandardId::new(diag::RESPONSE_ID) else { return };
        if !self.ecu.may_transmit() {
            return;
        }
        self.send_iso_tp(id, poll);
        self.send_xcp(poll);
    }

    /// The XCP packets waiting, one frame each; one the device will not take
    /// goes first next time.
    fn send_xcp(&mut self, poll: &mut Poll) {
        let Some(id) = StandardId::new(crate::xcp::RESPONSE_ID) else { return };
        for _ in 0..crate::calmeas::XCP_QUEUE {
            let Some(data) = self.ecu.xcp_poll() else { return };
            let Some(frame) = C::Frame::new(id, &data) else { return };
            match self.can.transmit(&frame) {
                Ok(_) => poll.xcp_sent += 1,
                Err(e) => {
                    if matches!(e, nb::Error::Other(_)) {
                        poll.send_failed += 1;
                    }
                    self.ecu.xcp_unpoll(data);
                    return;
                }
            }
        }
    }

    fn send_iso_tp(&mut self, id: StandardId, poll: &mut Poll) {
        for _ in 0..64 {
            let data = match self.diag_pending.take() {
                Some(d) => d,
                None => {
                    let now = self.now_us();
                    match self.ecu.diag_poll(now) {
                        Some(d) => d,
                        None => return,
                    }
                }
            };
            let Some(frame) = C::Frame::new(id, &data) else { return };
            match self.can.transmit(&frame) {
                Ok(_) => {
                    poll.diag_sent += 1;
                    let now = self.now_us();
                    self.ecu.diag_frame_sent(now);
                }
                Err(nb::Error::WouldBlock) => {
                    // the device's queue is full: the same frame next pass
                    self.diag_pending = Some(data);
                    return;
                }
                Err(nb::Error::Other(_)) => {
                    poll.send_failed += 1;
                    self.diag_pending = Some(data);
                    return;
                }
            }
        }
    }

    /// Takes one frame off the bus into the controller; false if none was
    /// waiting (or the device failed). A receive overrun the device
    /// reports (`ErrorKind::Overrun`: frames lost before they were read) is
    /// counted in the controller, and reading goes on.
    pub fn receive_one(&mut self) -> bool {
        match self.can.receive() {
            Ok(f) => {
                self.take_frame(&f);
                true
            }
            Err(nb::Error::Other(e)) if e.kind() == ErrorKind::Overrun => {
                self.ecu.report_rx_overrun(1);
                true
            }
            Err(_) => false,
        }
    }

    /// Takes a frame the caller read off the bus (or held) into the
    /// controller, at the clock's time now: a diagnostic request to the
    /// UDS server, an XCP command to the slave, every other frame to the
    /// inputs. A remote frame is ignored.
    pub fn take_frame(&mut self, f: &C::Frame) {
        let now_us = self.now_us();
        let (id, ext) = match f.id() {
            Id::Standard(s) => (s.as_raw(), false),
            Id::Extended(_) => (0, true),
        };
        if f.is_remote_frame() {
            return;
        }
        if !ext && (id == diag::REQUEST_ID || id == diag::FUNCTIONAL_ID) {
            self.ecu.diag_receive(now_us, id, f.data());
        } else if !ext && id == crate::xcp::COMMAND_ID {
            self.ecu.xcp_receive(now_us, f.data());
        } else {
            self.ecu.receive((now_us / 1000) as u32, id, ext, f.data());
        }
    }

    /// Runs one step now (lockstep drivers call this on each sync tick).
    pub fn step_now(&mut self, now_ms: u32) -> Poll {
        self.run_step(now_ms, Poll::default())
    }

    fn run_step(&mut self, now_ms: u32, mut poll: Poll) -> Poll {
        let t0 = self.clock.now_us();
        let out = self.ecu.step(now_ms);
        let elapsed = self.clock.now_us().wrapping_sub(t0).min(u32::MAX as u64) as u32;
        self.ecu.report_step_time(now_ms, elapsed);
        poll.stepped = true;
        poll.step_us = elapsed;
        if self.ecu.may_transmit() {
            for m in &out {
                let Some(frame) = hev_protocol::to_frame::<C::Frame>(m) else {
                    poll.send_failed += 1;
                    continue;
                };
                match self.can.transmit(&frame) {
                    Ok(_) => poll.sent += 1,
                    Err(_) => poll.send_failed += 1,
                }
            }
        } else {
            // bus-off: the controller takes no part in the bus
            poll.bus_off_dropped += out.len() as u32;
        }
        let _ = if self.ecu.mil_on() { self.mil.set_high() } else { self.mil.set_low() };
        poll
    }

    /// Writes the records that changed: the fault memory, the calibration
    /// (a tester's 0x2E), the diagnostic record (the VIN). Returns how many
    /// it wrote.
    pub fn persist<S: Storage>(&mut self, s: &mut S) -> Result<u8, storage::RecordError> {
        let mut wrote = 0;
        // SecOC's trip first: nothing goes out under a trip not yet stored
        // (a failed store leaves it unstored, to be tried again)
        if self.ecu.take_secoc_dirty()
            && let Some(r) = self.ecu.secoc_record().copied()
        {
            if let Err(e) = storage::store(s, Block::SecOc, crate::secure::SECOC_RECORD_VERSION, &r) {
                self.ecu.secoc_store_failed();
                return Err(e);
            }
            wrote += 1;
        }
        if self.ecu.take_faults_dirty() {
            storage::store(s, Block::FaultMemory, faults::FAULT_MEMORY_VERSION, self.ecu.faults())?;
            wrote += 1;
        }
        if self.ecu.take_calibration_dirty() {
            storage::store(s, Block::Calibration, CALIBRATION_VERSION, self.ecu.calibration())?;
            wrote += 1;
        }
        if self.ecu.take_diag_dirty() {
            storage::store(s, Block::Diagnostic, DIAG_RECORD_VERSION, self.ecu.diag_record())?;
            wrote += 1;
        }
        Ok(wrote)
    }
}

impl<C, K, P> EcuDriver<C, K, P>
where
    C: Can + CanController,
    K: Clock,
    P: OutputPin,
{
    /// Reads the controller's state from the device and reports it to the
    /// controller ([`Ecu::set_controller_state`]).
    pub fn sync_controller_state(&mut self) {
        let state = self.can.controller_state();
        let now_ms = (self.now_us() / 1000) as u32;
        self.ecu.set_controller_state(state, now_ms);
    }
}

#[cfg(test)]
mod tests {
    use super::systick_clocks;

    struct FakeClock(u64);
    impl super::Clock for FakeClock {
        fn now_us(&mut self) -> u64 {
            self.0
        }
    }

    #[test]
    fn the_schedule_starts_when_the_board_says_so() {
        use embedded_hal_mock::eh1::digital::Mock as Pin;
        let ecu = crate::Ecu::new(crate::Calibration::default(), crate::faults::FaultMemory::default());
        // a clock at 5 s when the driver is made, 9 s when the board is ready
        let mut d = super::EcuDriver::new(ecu, NullCan, FakeClock(5_000_000), Pin::new(&[]));
        assert_eq!(d.deadline_us(), 5_000_000);
        d.clock.0 = 9_000_000;
        d.start_now();
        assert_eq!(d.deadline_us(), 9_000_000, "the first step is due when the board is ready");
        d.mil.done();
    }

    /// A CAN device with nothing on it.
    struct NullCan;
    impl embedded_can::nb::Can for NullCan {
        type Frame = hev_protocol::CanFrame;
        type Error = embedded_can::ErrorKind;
        fn transmit(&mut self, _: &Self::Frame) -> nb::Result<Option<Self::Frame>, Self::Error> {
            Ok(None)
        }
        fn receive(&mut self) -> nb::Result<Self::Frame, Self::Error> {
            Err(nb::Error::WouldBlock)
        }
    }

    /// A SysTick of `reload` + 1 clocks a period, read every clock while its
    /// exception is taken `delay` clocks after it pends: every reading it
    /// gives is the true count (so none goes back), and it gives one in
    /// every clock but the one the counter reads 0.
    fn read_through(reload: u32, delay: u64, clocks: u64) {
        let (mut current, mut wraps, mut pending_since) = (reload, 0u64, None::<u64>);
        let mut readings = 0u64;
        for t in 0..clocks {
            if let Some(since) = pending_since
                && t >= since + delay
            {
                wraps += 1;
                pending_since = None;
            }
            if let Some(read) = systick_clocks(wraps, pending_since.is_some(), current, reload) {
                assert_eq!(read, t, "reload {reload}, exception {delay} clocks late: clock {t}");
                readings += 1;
            }
            // the next clock: 1 -> 0 pends the exception, 0 reloads
            current = match current {
                0 => reload,
                1 => {
                    pending_since = Some(t + 1);
                    0
                }
                c => c - 1,
            };
        }
        assert_eq!(readings, clocks - clocks / (u64::from(reload) + 1), "reload {reload}: one clock a period unread");
    }

    #[test]
    fn the_reading_counts_every_clock_with_the_exception_late_or_on_time() {
        for reload in [1, 2, 3, 9, 24_999] {
            // up to a period less one clock: the limit the doc states
            for delay in
                [0, 1, 2, 5, u64::from(reload) / 2, u64::from(reload)].into_iter().filter(|d| *d <= u64::from(reload))
            {
                read_through(reload, delay, 4 * (u64::from(reload) + 1) + 7);
            }
        }
    }

    #[test]
    fn a_counter_out_of_range_reads_as_the_start_of_its_period() {
        assert_eq!(systick_clocks(3, false, u32::MAX, 99), Some(300));
        // the 24-bit counter's largest period, 2^32 wraps into it: no overflow
        assert_eq!(systick_clocks(u32::MAX as u64, true, 5, 0xFF_FFFF), Some((1u64 << 32) * (1 << 24) + 0xFF_FFFA));
        // a count of milliseconds past 2^32 (49.7 days at 1 kHz) goes on
        assert_eq!(systick_clocks(1 << 32, false, 24_999, 24_999), Some((1u64 << 32) * 25_000));
        assert_eq!(systick_clocks(7, true, 0, 99), None);
    }
}

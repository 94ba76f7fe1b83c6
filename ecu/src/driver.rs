//! The thin loop that runs the core on hardware: any
//! [`embedded_can::nb::Can`] (a chip's CAN peripheral, socketcan's
//! `CanSocket`), a [`Clock`], and the malfunction indicator lamp as an
//! `embedded_hal` [`OutputPin`].
use embedded_can::{Error as _, ErrorKind, Frame, Id, nb::Can};
use embedded_hal::digital::OutputPin;

use crate::storage::{self, Block, Storage};
use crate::{Ecu, faults};

/// Monotonic time, as a chip's timer gives it.
pub trait Clock {
    /// Microseconds since an arbitrary start (wrapping).
    fn now_us(&mut self) -> u64;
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
        EcuDriver { ecu, can, clock, mil, start_us }
    }

    fn now_ms(&mut self) -> u32 {
        (self.clock.now_us().wrapping_sub(self.start_us) / 1000) as u32
    }

    /// When the next step is due, in the clock's own microseconds.
    pub fn deadline_us(&self) -> u64 {
        self.start_us.wrapping_add(self.ecu.poll_at() as u64 * 1000)
    }

    /// Takes the parts back: controller, device, lamp pin.
    pub fn into_parts(self) -> (Ecu, C, P) {
        (self.ecu, self.can, self.mil)
    }

    /// The device, e.g. to close it.
    pub fn can(&mut self) -> &mut C {
        &mut self.can
    }

    /// Takes every frame waiting, runs the step if it is due, sends.
    pub fn poll(&mut self) -> Poll {
        let mut poll = Poll::default();
        // Drain the receive queue; a receive error is counted as nothing
        // received (the bus tells again with the next frame).
        for _ in 0..256 {
            if !self.receive_one() {
                break;
            }
            poll.received += 1;
        }
        let now = self.now_ms();
        if now.wrapping_sub(self.ecu.poll_at()) as i32 >= 0 {
            poll = self.run_step(now, poll);
        }
        poll
    }

    /// Takes one frame off the bus into the controller; false if none was
    /// waiting (or the device failed). A receive overrun the device
    /// reports (`ErrorKind::Overrun`: frames lost before they were read) is
    /// counted in the controller, and reading goes on.
    pub fn receive_one(&mut self) -> bool {
        match self.can.receive() {
            Ok(f) => {
                let now = self.now_ms();
                let (id, ext) = match f.id() {
                    Id::Standard(s) => (s.as_raw(), false),
                    Id::Extended(_) => (0, true),
                };
                if !f.is_remote_frame() {
                    self.ecu.receive(now, id, ext, f.data());
                }
                true
            }
            Err(nb::Error::Other(e)) if e.kind() == ErrorKind::Overrun => {
                self.ecu.report_rx_overrun(1);
                true
            }
            Err(_) => false,
        }
    }

    /// Runs one step now (lockstep drivers call this on each sync tick).
    pub fn step_now(&mut self, now_ms: u32) -> Poll {
        self.run_step(now_ms, Poll::default())
    }

    fn run_step(&mut self, now_ms: u32, mut poll: Poll) -> Poll {
        let t0 = self.clock.now_us();
        let out = self.ecu.step(now_ms);
        let elapsed = self.clock.now_us().wrapping_sub(t0);
        self.ecu.report_step_time(now_ms, elapsed.min(u32::MAX as u64) as u32);
        poll.stepped = true;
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
        let _ = if self.ecu.mil_on() { self.mil.set_high() } else { self.mil.set_low() };
        poll
    }

    /// Writes the fault memory if it changed.
    pub fn persist<S: Storage>(&mut self, s: &mut S) -> Result<bool, storage::RecordError> {
        if !self.ecu.take_faults_dirty() {
            return Ok(false);
        }
        storage::store(s, Block::FaultMemory, faults::FAULT_MEMORY_VERSION, self.ecu.faults())?;
        Ok(true)
    }
}

//! The driver loop over an embedded-can device, a clock and the MIL pin
//! (embedded-hal-mock).
mod common;

use std::cell::Cell;
use std::collections::VecDeque;
use std::rc::Rc;

use embedded_can::{Id, StandardId};
use embedded_hal_mock::eh1::digital::{Mock as PinMock, State, Transaction};
use hev_ecu::driver::{Clock, EcuDriver};
use hev_ecu::{Calibration, Ecu, faults::FaultMemory};
use hev_protocol::messages::*;

use common::TestFrame as F;

#[derive(Default)]
struct FakeCan {
    rx: VecDeque<F>,
    tx: Vec<F>,
    /// Receive overruns to report before the next frames.
    overruns: u32,
}

impl embedded_can::nb::Can for FakeCan {
    type Frame = F;
    type Error = embedded_can::ErrorKind;
    fn transmit(&mut self, f: &F) -> nb::Result<Option<F>, Self::Error> {
        self.tx.push(f.clone());
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<F, Self::Error> {
        if self.overruns > 0 {
            self.overruns -= 1;
            return Err(nb::Error::Other(embedded_can::ErrorKind::Overrun));
        }
        self.rx.pop_front().ok_or(nb::Error::WouldBlock)
    }
}

struct FakeClock(Rc<Cell<u64>>);
impl Clock for FakeClock {
    fn now_us(&mut self) -> u64 {
        self.0.get()
    }
}

/// Records what the controller does with its lamp.
#[derive(Default)]
struct RecordingPin(Vec<bool>);
impl embedded_hal::digital::ErrorType for RecordingPin {
    type Error = core::convert::Infallible;
}
impl embedded_hal::digital::OutputPin for RecordingPin {
    fn set_low(&mut self) -> Result<(), Self::Error> {
        self.0.push(false);
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Self::Error> {
        self.0.push(true);
        Ok(())
    }
}

fn driver_frame(tx: &mut hev_protocol::e2e::E2eSender) -> F {
    let mut m = DriverCommand::new();
    m.set_key_on(DriverCommandKeyOn::On);
    F { id: Id::Standard(StandardId::new(DriverCommand::ID).unwrap()), data: common::encode(m, tx).to_vec() }
}

#[test]
fn steps_every_10_ms_and_lights_the_lamp_when_the_plant_is_silent() {
    let time = Rc::new(Cell::new(0u64));
    let ecu = Ecu::new(Calibration::default(), FaultMemory::default());
    let mut d = EcuDriver::new(ecu, FakeCan::default(), FakeClock(time.clone()), RecordingPin::default());
    let mut tx = hev_protocol::e2e::E2eSender::new();
    let mut steps = 0;
    while steps < 150 {
        time.set(time.get() + 1000);
        if time.get().is_multiple_of(20_000) {
            let f = driver_frame(&mut tx);
            d.can().rx.push_back(f);
            d.can().rx.push_back(F { id: Id::Standard(StandardId::new(0x555).unwrap()), data: vec![1, 2] });
        }
        if d.poll().stepped {
            steps += 1;
        }
        assert!(time.get() < 2_000_000);
    }
    let (ecu, can, pin) = d.into_parts();
    assert!((1_490_000..=1_510_000).contains(&time.get()), "150 steps in 1.5 s: {}", time.get());
    let first_on = pin.0.iter().position(|x| *x).expect("lamp lit");
    // a plant frame is due within 3 cycles once the 1 s start-up grace is over
    assert!((100..=106).contains(&first_on), "lamp lit at step {first_on}");
    assert!(pin.0[first_on..].iter().all(|x| *x), "stays lit while the DTC is active");
    assert!(ecu.faults().is_active(hev_ecu::faults::Dtc::PlantTimeout));
    let ids: Vec<u16> = can
        .tx
        .iter()
        .map(|f| match f.id {
            Id::Standard(s) => s.as_raw(),
            _ => 0,
        })
        .collect();
    assert_eq!(ids.iter().filter(|i| **i == EcuActuatorCommand::ID).count(), 150);
    assert_eq!(ids.iter().filter(|i| **i == EcuStatus::ID).count(), 15, "status every 100 ms");
}

#[test]
fn lamp_is_driven_through_embedded_hal() {
    // A corrupt calibration at power-up: DTC active from the first step.
    let mut s = hev_ecu::storage::RamStorage::default();
    hev_ecu::storage::Storage::write(&mut s, hev_ecu::storage::Block::Calibration, b"not a record").unwrap();
    let ecu = Ecu::from_storage(&mut s, 0);
    let time = Rc::new(Cell::new(0u64));
    let pin =
        PinMock::new(&[Transaction::set(State::High), Transaction::set(State::High), Transaction::set(State::High)]);
    let mut d = EcuDriver::new(ecu, FakeCan::default(), FakeClock(time.clone()), pin);
    let mut steps = 0;
    while steps < 3 {
        time.set(time.get() + 1000);
        if d.poll().stepped {
            steps += 1;
        }
    }
    d.into_parts().2.done();
}

#[test]
fn a_late_step_does_not_shift_the_schedule() {
    let mut ecu = Ecu::new(Calibration::default(), FaultMemory::default());
    assert_eq!(ecu.poll_at(), None);
    assert!(ecu.step_due(0) && ecu.step_due(u32::MAX / 2 + 7), "the first step is due at once");
    ecu.step(0);
    assert_eq!(ecu.poll_at(), Some(10));
    ecu.step(14); // 4 ms late
    assert_eq!(ecu.poll_at(), Some(20), "still on the 10 ms grid");
    ecu.step(20);
    ecu.step(75); // stalled for five periods
    assert_eq!(ecu.poll_at(), Some(85), "no burst of catch-up steps");
}

#[test]
fn receive_overruns_the_device_reports_are_counted_in_the_status_and_reading_goes_on() {
    let t = Rc::new(Cell::new(0));
    let mut tx = hev_protocol::e2e::E2eSender::new();
    let can = FakeCan { rx: [driver_frame(&mut tx)].into(), overruns: 3, ..FakeCan::default() };
    let ecu = Ecu::new(Calibration::default(), FaultMemory::default());
    let mut d = EcuDriver::new(ecu, can, FakeClock(t.clone()), RecordingPin::default());
    let p = d.poll();
    assert_eq!(p.received, 4, "three overruns and the frame after them");
    assert_eq!(d.ecu.rx_overruns(), 3);
    assert_eq!(d.ecu.counters().accepted, 1, "the frame after the overruns is read");
    let (_, can, _) = d.into_parts();
    let status = can.tx.iter().find(|f| f.id == Id::Standard(StandardId::new(EcuStatus::ID).unwrap())).unwrap();
    assert_eq!(EcuStatus::from_bytes(&status.data).unwrap().rx_overrun_count(), 3);
}

#[test]
fn the_schedule_and_its_deadlines_run_on_across_the_clocks_wrap() {
    // #32: the controller's milliseconds (u32) wrap after 49.7 days; the
    // steps stay 10 ms apart across the wrap, and the deadline a host loop
    // sleeps to (deadline_us, 64 bits) keeps rising instead of falling
    // 49.7 days back (which would spin the loop flat out for good)
    let ecu = Ecu::new(Calibration::default(), FaultMemory::default());
    let time = Rc::new(Cell::new(5_000_000u64));
    let mut d = EcuDriver::new(ecu, FakeCan::default(), FakeClock(time.clone()), RecordingPin::default());
    d.set_uptime_ms((1 << 32) - 45);
    let (mut stepped_at, mut deadlines) = (Vec::new(), Vec::new());
    while time.get() < 5_000_000 + 100_000 {
        if d.poll().stepped {
            stepped_at.push(time.get());
            deadlines.push(d.deadline_us());
        }
        time.set(time.get() + 1000);
    }
    assert_eq!(stepped_at.len(), 10, "{stepped_at:?}");
    assert!(stepped_at.windows(2).all(|w| w[1] - w[0] == 10_000), "{stepped_at:?}");
    assert!(deadlines.iter().zip(&stepped_at).all(|(d, s)| *d == s + 10_000), "{deadlines:?} {stepped_at:?}");
}

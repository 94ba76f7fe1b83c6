//! A test bench: the plant and driver frames, built with the generated
//! protocol code, and a fake clock.
#![allow(dead_code)]
use hev_ecu::{Calibration, Ecu, faults::FaultMemory};
use hev_protocol::Message;
use hev_protocol::e2e::E2eSender;
use hev_protocol::messages::*;

#[derive(Clone, Copy, Debug)]
pub struct Driver {
    pub throttle_pct: f32,
    pub request: DriverCommandModeRequest,
    pub key_on: bool,
    pub sun_n: f32,
    pub ring_n: f32,
    pub mg: DriverCommandManualMgSwitch,
    pub brake_pct: f32,
}

impl Default for Driver {
    fn default() -> Self {
        Driver {
            throttle_pct: 0.0,
            request: DriverCommandModeRequest::Auto,
            key_on: true,
            sun_n: 0.0,
            ring_n: 0.0,
            mg: DriverCommandManualMgSwitch::Grounded,
            brake_pct: 0.0,
        }
    }
}

#[derive(Clone, Copy, Debug)]
pub struct Car {
    pub engine_rpm: f32,
    pub vehicle_kph: f32,
    pub soc_pct: f32,
    pub sun_applied_n: f32,
    pub ring_applied_n: f32,
    pub mg_rpm: f32,
    pub battery_a: f32,
    pub discharge_limit_a: f32,
    pub charge_limit_a: f32,
    pub drive_limited: bool,
}

impl Default for Car {
    fn default() -> Self {
        Car {
            engine_rpm: 800.0,
            vehicle_kph: 0.0,
            soc_pct: 50.0,
            sun_applied_n: 0.0,
            ring_applied_n: 0.0,
            mg_rpm: 0.0,
            battery_a: 0.0,
            discharge_limit_a: 100.0,
            charge_limit_a: 60.0,
            drive_limited: false,
        }
    }
}

pub struct Bench {
    pub ecu: Ecu,
    pub now_ms: u32,
    pub driver: Driver,
    pub car: Car,
    /// Plant frames flow (false: the plant went silent).
    pub plant_on: bool,
    pub driver_on: bool,
    /// The applied band forces follow the commands (an ideal plant).
    pub follow: bool,
    tx: [E2eSender; 8],
    pub last: Vec<Message>,
}

pub fn encode(m: impl Into<Message>, tx: &mut E2eSender) -> [u8; 8] {
    let mut m: Message = m.into();
    m.protect(tx);
    *m.as_bytes()
}

impl Bench {
    pub fn new() -> Self {
        Self::with(Ecu::new(Calibration::default(), FaultMemory::default()))
    }

    pub fn with_calibration(cal: Calibration) -> Self {
        Self::with(Ecu::new(cal, FaultMemory::default()))
    }

    pub fn with(ecu: Ecu) -> Self {
        Bench {
            ecu,
            now_ms: 0,
            driver: Driver::default(),
            car: Car::default(),
            plant_on: true,
            driver_on: true,
            follow: true,
            tx: [E2eSender::new(); 8],
            last: Vec::new(),
        }
    }

    pub fn driver_frame(&mut self) -> [u8; 8] {
        let d = self.driver;
        let mut m = DriverCommand::new();
        m.set_throttle_pedal_pct(d.throttle_pct).unwrap();
        m.set_mode_request(d.request);
        m.set_key_on(if d.key_on { DriverCommandKeyOn::On } else { DriverCommandKeyOn::Off });
        m.set_manual_sun_band_force_n(d.sun_n).unwrap();
        m.set_manual_ring_band_force_n(d.ring_n).unwrap();
        m.set_manual_mg_switch(d.mg);
        m.set_brake_pedal_pct(d.brake_pct).unwrap();
        encode(m, &mut self.tx[0])
    }

    pub fn plant_frames(&mut self) -> Vec<(u16, [u8; 8])> {
        let c = self.car;
        let mut e = PlantEngine::new();
        e.set_engine_speed_rpm(c.engine_rpm).unwrap();
        let mut v = PlantVehicle::new();
        v.set_vehicle_speed_kph(c.vehicle_kph).unwrap();
        let mut b = PlantBattery::new();
        b.set_battery_soc_pct(c.soc_pct).unwrap();
        b.set_battery_voltage_v(180.0).unwrap();
        b.set_battery_current_a(c.battery_a).unwrap();
        let mut g = PlantMotorGenerator::new();
        g.set_mg_speed_rpm(c.mg_rpm).unwrap();
        let mut d = PlantDrive::new();
        d.set_battery_discharge_limit_a(c.discharge_limit_a).unwrap();
        d.set_battery_charge_limit_a(c.charge_limit_a).unwrap();
        d.set_mg_drive_limited(c.drive_limited);
        let mut k = PlantBrakes::new();
        k.set_sun_band_force_n(c.sun_applied_n.min(8000.0)).unwrap();
        k.set_ring_band_force_n(c.ring_applied_n.min(8000.0)).unwrap();
        let mut out = vec![
            (PlantEngine::ID, encode(e, &mut self.tx[1])),
            (PlantVehicle::ID, encode(v, &mut self.tx[2])),
            (PlantBattery::ID, encode(b, &mut self.tx[3])),
            (PlantMotorGenerator::ID, encode(g, &mut self.tx[5])),
            (PlantDrive::ID, encode(d, &mut self.tx[6])),
        ];
        if self.now_ms.is_multiple_of(20) {
            out.push((PlantBrakes::ID, encode(k, &mut self.tx[4])));
        }
        out
    }

    /// 10 ms: frames at their cycle times, then the ECU's step.
    pub fn tick(&mut self) {
        self.now_ms += 10;
        if self.driver_on && self.now_ms.is_multiple_of(20) {
            let f = self.driver_frame();
            self.ecu.receive(self.now_ms, DriverCommand::ID, false, &f);
        }
        if self.plant_on {
            for (id, f) in self.plant_frames() {
                self.ecu.receive(self.now_ms, id, false, &f);
            }
        }
        self.last = self.ecu.step(self.now_ms).to_vec();
        if self.follow {
            let c = *self.ecu.command();
            self.car.sun_applied_n = c.sun_band_force_n;
            self.car.ring_applied_n = c.ring_band_force_n;
        }
    }

    pub fn run_ms(&mut self, ms: u32) {
        for _ in 0..ms / 10 {
            self.tick();
        }
    }

    /// The actuator command sent in the last step, decoded from its bytes.
    pub fn sent_command(&self) -> EcuActuatorCommand {
        for m in &self.last {
            if let Message::EcuActuatorCommand(c) = m {
                return *c;
            }
        }
        panic!("no actuator command in {:?}", self.last)
    }
}

/// A frame type for the driver tests (any ID, 0..8 bytes, no remote frames).
#[derive(Clone, Debug, PartialEq)]
pub struct TestFrame {
    pub id: embedded_can::Id,
    pub data: Vec<u8>,
}

impl embedded_can::Frame for TestFrame {
    fn new(id: impl Into<embedded_can::Id>, data: &[u8]) -> Option<Self> {
        (data.len() <= 8).then(|| TestFrame { id: id.into(), data: data.to_vec() })
    }
    fn new_remote(_: impl Into<embedded_can::Id>, _: usize) -> Option<Self> {
        None
    }
    fn is_extended(&self) -> bool {
        matches!(self.id, embedded_can::Id::Extended(_))
    }
    fn is_remote_frame(&self) -> bool {
        false
    }
    fn id(&self) -> embedded_can::Id {
        self.id
    }
    fn dlc(&self) -> usize {
        self.data.len()
    }
    fn data(&self) -> &[u8] {
        &self.data
    }
}

/// A lamp that goes nowhere.
pub struct NullPin;

impl embedded_hal::digital::ErrorType for NullPin {
    type Error = core::convert::Infallible;
}

impl embedded_hal::digital::OutputPin for NullPin {
    fn set_low(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
}

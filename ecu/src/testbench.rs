//! The controller's tests that also run on the target (`firmware/`'s
//! `hev-ecu-target-tests`, on the emulated Cortex-M4): a heap-free bench of
//! frames and a fake clock, and tests of Table 1's modes, the band
//! interlock, E2E, input timeouts and the stored records. Each test returns
//! what failed instead of panicking, so that a harness without `std` can
//! run them all and report each. The host runs the same list
//! (`every_test_passes_on_the_host`).
use heapless::Vec;
use hev_protocol::Message;
use hev_protocol::e2e::E2eSender;
use hev_protocol::messages::*;

use crate::faults::{Dtc, FAULT_MEMORY_VERSION, FaultMemory};
use crate::storage::{self, Block, RamStorage};
use crate::{CALIBRATION_VERSION, Calibration, Ecu, Mode};

/// A test: its name and its body (`Err` names what failed).
pub type TargetTest = (&'static str, fn() -> Result<(), &'static str>);

/// Fails the test with `why` unless `cond`.
macro_rules! check {
    ($cond:expr, $why:expr) => {
        if !$cond {
            return Err($why);
        }
    };
}

/// The car as the plant frames report it.
#[derive(Clone, Copy, Debug)]
pub struct Car {
    /// PLANT_Engine.
    pub engine_rpm: f32,
    /// PLANT_Vehicle.
    pub vehicle_kph: f32,
    /// PLANT_Battery.
    pub soc_pct: f32,
    /// PLANT_Brakes: the applied band forces.
    pub sun_applied_n: f32,
    /// PLANT_Brakes.
    pub ring_applied_n: f32,
}

/// An ECU with its inputs: a driver and a plant whose bands follow the
/// commands, 10 ms at a time.
pub struct Bench {
    /// The controller.
    pub ecu: Ecu,
    /// Simulated time.
    pub now_ms: u32,
    /// The driver's throttle pedal.
    pub throttle_pct: f32,
    /// The car.
    pub car: Car,
    /// Whether plant frames flow.
    pub plant_on: bool,
    tx: [E2eSender; 8],
    last: Vec<Message, 8>,
}

fn encode(m: impl Into<Message>, tx: &mut E2eSender) -> [u8; 8] {
    let mut m: Message = m.into();
    m.protect(tx);
    *m.as_bytes()
}

impl Bench {
    /// A fresh controller at rest, 800 rpm, 50 % SOC.
    pub fn new(ecu: Ecu) -> Self {
        Bench {
            ecu,
            now_ms: 0,
            throttle_pct: 0.0,
            car: Car { engine_rpm: 800.0, vehicle_kph: 0.0, soc_pct: 50.0, sun_applied_n: 0.0, ring_applied_n: 0.0 },
            plant_on: true,
            tx: [E2eSender::new(); 8],
            last: Vec::new(),
        }
    }

    /// The plant's frames of this tick (PLANT_Brakes every 20 ms).
    pub fn plant_frames(&mut self) -> Vec<(u16, [u8; 8]), 8> {
        let c = self.car;
        let mut out = Vec::new();
        let mut e = PlantEngine::new();
        e.set_engine_speed_rpm_saturating(c.engine_rpm);
        let _ = out.push((PlantEngine::ID, encode(e, &mut self.tx[1])));
        let mut v = PlantVehicle::new();
        v.set_vehicle_speed_kph_saturating(c.vehicle_kph);
        let _ = out.push((PlantVehicle::ID, encode(v, &mut self.tx[2])));
        let mut b = PlantBattery::new();
        b.set_battery_soc_pct_saturating(c.soc_pct).set_battery_voltage_v_saturating(180.0);
        let _ = out.push((PlantBattery::ID, encode(b, &mut self.tx[3])));
        let mut g = PlantMotorGenerator::new();
        g.set_mg_speed_rpm_saturating(0.0);
        let _ = out.push((PlantMotorGenerator::ID, encode(g, &mut self.tx[5])));
        let mut d = PlantDrive::new();
        d.set_battery_discharge_limit_a_saturating(100.0).set_battery_charge_limit_a_saturating(60.0);
        let _ = out.push((PlantDrive::ID, encode(d, &mut self.tx[6])));
        if self.now_ms.is_multiple_of(20) {
            let mut k = PlantBrakes::new();
            k.set_sun_band_force_n_saturating(c.sun_applied_n).set_ring_band_force_n_saturating(c.ring_applied_n);
            let _ = out.push((PlantBrakes::ID, encode(k, &mut self.tx[4])));
        }
        out
    }

    /// 10 ms: the frames at their cycle times, the step, the bands follow.
    pub fn tick(&mut self) {
        self.now_ms += 10;
        if self.now_ms.is_multiple_of(20) {
            let mut m = DriverCommand::new();
            m.set_throttle_pedal_pct_saturating(self.throttle_pct).set_key_on(DriverCommandKeyOn::On);
            let f = encode(m, &mut self.tx[0]);
            self.ecu.receive(self.now_ms, DriverCommand::ID, false, &f);
        }
        if self.plant_on {
            for (id, f) in self.plant_frames() {
                self.ecu.receive(self.now_ms, id, false, &f);
            }
        }
        self.last.clear();
        for m in self.ecu.step(self.now_ms).iter() {
            let _ = self.last.push(*m);
        }
        let c = *self.ecu.command();
        self.car.sun_applied_n = c.sun_band_force_n;
        self.car.ring_applied_n = c.ring_band_force_n;
    }

    /// `ms` of ticks.
    pub fn run_ms(&mut self, ms: u32) {
        for _ in 0..ms / 10 {
            self.tick();
        }
    }

    /// The actuator command the last step sent.
    pub fn sent_command(&self) -> Option<EcuActuatorCommand> {
        self.last.iter().find_map(|m| if let Message::EcuActuatorCommand(c) = m { Some(*c) } else { None })
    }
}

fn fresh() -> Bench {
    Bench::new(Ecu::new(Calibration::default(), FaultMemory::default()))
}

fn charges_at_standstill_with_low_throttle() -> Result<(), &'static str> {
    let mut b = fresh();
    b.throttle_pct = 5.0;
    b.tick();
    check!(b.ecu.mode() == Mode::Startup, "not in STARTUP at first");
    b.run_ms(1500);
    check!(b.ecu.mode() == Mode::Charging, "not CHARGING after 1.5 s");
    let c = b.sent_command().ok_or("no actuator command")?;
    check!(c.ring_band_force_cmd_n() == 3000.0 && c.sun_band_force_cmd_n() == 0.0, "Table 1: ring band only");
    check!(c.mg_switch_cmd() == EcuActuatorCommandMgSwitchCmd::Forward, "Table 1: MG forward");
    Ok(())
}

fn ice_only_when_the_soc_is_low() -> Result<(), &'static str> {
    let mut b = fresh();
    b.throttle_pct = 30.0;
    b.car.soc_pct = 20.0;
    b.run_ms(1500);
    check!(b.ecu.mode() == Mode::IceOnly, "not ICE_ONLY");
    let c = b.sent_command().ok_or("no actuator command")?;
    check!(c.sun_band_force_cmd_n() == 2000.0 && c.ring_band_force_cmd_n() == 0.0, "Table 1: sun band only");
    check!(c.mg_switch_cmd() == EcuActuatorCommandMgSwitchCmd::Grounded, "Table 1: MG grounded");
    Ok(())
}

fn synergy_at_speed_with_charge_to_spare() -> Result<(), &'static str> {
    let mut b = fresh();
    b.throttle_pct = 30.0;
    b.car.soc_pct = 65.0;
    b.car.vehicle_kph = 80.0;
    b.run_ms(1500);
    check!(b.ecu.mode() == Mode::Synergy, "not SYNERGY");
    let c = b.sent_command().ok_or("no actuator command")?;
    check!(c.sun_band_force_cmd_n() == 0.0 && c.ring_band_force_cmd_n() == 0.0, "Table 1: both bands released");
    check!(c.mg_switch_cmd() == EcuActuatorCommandMgSwitchCmd::Reverse, "Table 1: MG reverse");
    Ok(())
}

fn never_both_bands_across_mode_changes() -> Result<(), &'static str> {
    let mut b = fresh();
    b.throttle_pct = 5.0;
    for (ms, throttle, soc, kph) in [(1500, 5.0, 50.0, 0.0), (1500, 30.0, 20.0, 30.0), (1500, 30.0, 65.0, 80.0)] {
        b.throttle_pct = throttle;
        b.car.soc_pct = soc;
        b.car.vehicle_kph = kph;
        for _ in 0..ms / 10 {
            b.tick();
            let c = b.sent_command().ok_or("no actuator command")?;
            check!(!(c.sun_band_force_cmd_n() > 64.0 && c.ring_band_force_cmd_n() > 64.0), "both bands commanded");
        }
    }
    check!(b.ecu.mode() == Mode::Synergy, "did not reach SYNERGY");
    Ok(())
}

fn a_bad_crc_gives_the_safe_state() -> Result<(), &'static str> {
    let mut b = fresh();
    b.throttle_pct = 5.0;
    b.run_ms(1500);
    let Some((_, mut f)) = b.plant_frames().first().copied() else { return Err("no plant frame") };
    f[3] ^= 0x10;
    b.ecu.receive(b.now_ms, PlantEngine::ID, false, &f);
    b.tick();
    check!(b.ecu.mode() == Mode::Safe, "not SAFE after a bad CRC");
    check!(b.ecu.faults().is_active(Dtc::PlantE2e), "no PlantE2e DTC");
    b.run_ms(400);
    check!(b.ecu.mode() == Mode::Charging, "did not recover");
    Ok(())
}

fn a_silent_plant_gives_the_safe_state_within_100_ms() -> Result<(), &'static str> {
    let mut b = fresh();
    b.throttle_pct = 5.0;
    b.run_ms(1500);
    b.plant_on = false;
    let mut t = 0;
    while b.ecu.mode() != Mode::Safe {
        b.tick();
        t += 10;
        check!(t <= 100, "not SAFE within 100 ms");
    }
    check!(b.ecu.faults().is_active(Dtc::PlantTimeout), "no PlantTimeout DTC");
    let c = b.sent_command().ok_or("no actuator command")?;
    check!(c.mg_switch_cmd() == EcuActuatorCommandMgSwitchCmd::Grounded, "MG not grounded");
    check!(c.engine_throttle_cmd_pct() == 0.0, "throttle not closed");
    Ok(())
}

fn records_round_trip_through_storage() -> Result<(), &'static str> {
    let mut s = RamStorage::default();
    let cal = Calibration { sun_band_apply_n: 2500.0, ..Calibration::default() };
    storage::store(&mut s, Block::Calibration, CALIBRATION_VERSION, &cal).map_err(|_| "calibration not stored")?;
    let mut b = Bench::new(Ecu::from_storage(&mut s, 0));
    check!(b.ecu.calibration().sun_band_apply_n == 2500.0, "calibration not read back");
    b.throttle_pct = 30.0;
    b.car.soc_pct = 20.0;
    b.run_ms(1500);
    check!(b.sent_command().is_some_and(|c| c.sun_band_force_cmd_n() == 2500.0), "calibration not applied");
    b.car.engine_rpm = 7000.0;
    b.run_ms(20);
    check!(b.ecu.take_faults_dirty(), "overspeed stored no DTC");
    storage::store(&mut s, Block::FaultMemory, FAULT_MEMORY_VERSION, b.ecu.faults())
        .map_err(|_| "faults not stored")?;
    let back: FaultMemory =
        storage::load(&mut s, Block::FaultMemory, FAULT_MEMORY_VERSION).map_err(|_| "faults not read back")?;
    check!(&back == b.ecu.faults(), "fault memory changed on its way through storage");
    Ok(())
}

/// Every test, in order.
pub const TESTS: &[TargetTest] = &[
    ("charges_at_standstill_with_low_throttle", charges_at_standstill_with_low_throttle),
    ("ice_only_when_the_soc_is_low", ice_only_when_the_soc_is_low),
    ("synergy_at_speed_with_charge_to_spare", synergy_at_speed_with_charge_to_spare),
    ("never_both_bands_across_mode_changes", never_both_bands_across_mode_changes),
    ("a_bad_crc_gives_the_safe_state", a_bad_crc_gives_the_safe_state),
    ("a_silent_plant_gives_the_safe_state_within_100_ms", a_silent_plant_gives_the_safe_state_within_100_ms),
    ("records_round_trip_through_storage", records_round_trip_through_storage),
];

#[cfg(test)]
mod tests {
    #[test]
    fn every_test_passes_on_the_host() {
        for (name, test) in super::TESTS {
            assert_eq!(test(), Ok(()), "{name}");
        }
    }
}

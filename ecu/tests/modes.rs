#![allow(clippy::field_reassign_with_default)]
//! Table 1 modes, interlocks, supervision, fault memory: host tests with a
//! fake clock and frames built by the generated protocol code.
mod common;

use common::{Bench, encode};
use hev_ecu::faults::{Dtc, FaultMemory};
use hev_ecu::storage::{self, Block, RamStorage, Storage};
use hev_ecu::{CALIBRATION_VERSION, Calibration, Ecu, Input, InputStatus, Mode};
use hev_protocol::e2e::E2eSender;
use hev_protocol::messages::*;

fn settled(mut b: Bench) -> Bench {
    b.run_ms(1500);
    b
}

#[test]
fn starts_up_then_charges_at_standstill_with_low_throttle() {
    let mut b = Bench::new();
    b.driver.throttle_pct = 5.0;
    b.tick();
    assert_eq!(b.ecu.mode(), Mode::Startup);
    let b = settled(b);
    assert_eq!(b.ecu.mode(), Mode::Charging);
    let c = b.sent_command();
    assert_eq!(c.sun_band_force_cmd_n(), 0.0);
    assert_eq!(c.ring_band_force_cmd_n(), 3000.0);
    assert_eq!(c.mg_switch_cmd(), EcuActuatorCommandMgSwitchCmd::Forward);
    assert_eq!(c.cmd_active_mode(), EcuActuatorCommandCmdActiveMode::Charging);
    assert_eq!(c.engine_throttle_cmd_pct(), 5.0);
}

#[test]
fn ice_only_when_the_soc_is_too_low_to_motor() {
    let mut b = Bench::new();
    b.driver.throttle_pct = 30.0;
    b.car.soc_pct = 20.0;
    let b = settled(b);
    assert_eq!(b.ecu.mode(), Mode::IceOnly);
    let c = b.sent_command();
    assert_eq!(c.sun_band_force_cmd_n(), 2000.0);
    assert_eq!(c.ring_band_force_cmd_n(), 0.0);
    assert_eq!(c.mg_switch_cmd(), EcuActuatorCommandMgSwitchCmd::Grounded);
}

#[test]
fn synergy_at_high_throttle_with_charge_to_spare_at_speed() {
    // AUTO spends a surplus (SOC above the 55 % target) in Synergy from 60 km/h
    let mut b = Bench::new();
    b.driver.throttle_pct = 30.0;
    b.car.soc_pct = 65.0;
    b.car.vehicle_kph = 80.0;
    let b = settled(b);
    assert_eq!(b.ecu.mode(), Mode::Synergy);
    let c = b.sent_command();
    assert_eq!((c.sun_band_force_cmd_n(), c.ring_band_force_cmd_n()), (0.0, 0.0));
    assert_eq!(c.mg_switch_cmd(), EcuActuatorCommandMgSwitchCmd::Reverse);
}

#[test]
fn driver_request_is_honoured_and_refused_by_interlocks() {
    let mut b = Bench::new();
    b.driver.throttle_pct = 30.0;
    b.driver.request = DriverCommandModeRequest::IceOnly;
    let mut b = settled(b);
    assert_eq!(b.ecu.mode(), Mode::IceOnly);
    // Charging requested while moving: refused (AUTO's choice instead).
    b.driver.request = DriverCommandModeRequest::Charging;
    b.car.vehicle_kph = 30.0;
    b.run_ms(1000);
    assert_ne!(b.ecu.mode(), Mode::Charging);
    assert!(b.sent_command().ring_band_force_cmd_n() == 0.0);
}

#[test]
fn mode_change_waits_for_the_released_band_and_never_applies_both() {
    let mut b = Bench::new();
    b.driver.throttle_pct = 5.0;
    let mut b = settled(b);
    assert_eq!(b.ecu.mode(), Mode::Charging);
    // The plant is slow: the ring band stays applied for 300 ms after release.
    b.follow = false;
    b.car.ring_applied_n = 3000.0;
    b.driver.throttle_pct = 30.0;
    b.car.soc_pct = 20.0; // → ICE only
    b.run_ms(1000);
    assert_eq!(b.ecu.mode(), Mode::IceOnly);
    assert_eq!(b.sent_command().ring_band_force_cmd_n(), 0.0);
    assert_eq!(b.sent_command().sun_band_force_cmd_n(), 0.0, "sun waits while the plant reports the ring applied");
    b.car.ring_applied_n = 0.0;
    b.follow = true;
    b.run_ms(300);
    assert_eq!(b.sent_command().sun_band_force_cmd_n(), 2000.0);
}

#[test]
fn band_forces_are_ramped() {
    let mut b = Bench::new();
    b.driver.throttle_pct = 30.0;
    b.car.soc_pct = 20.0;
    b.run_ms(200); // inputs valid at 200 ms
    let mut last = b.sent_command().sun_band_force_cmd_n();
    assert_eq!(last, 0.0);
    let mut steps = 0;
    while b.sent_command().sun_band_force_cmd_n() < 2000.0 {
        b.tick();
        let f = b.sent_command().sun_band_force_cmd_n();
        assert!(f - last <= 200.0 + 2.0, "ramp 20 kN/s = 200 N per 10 ms: {last} -> {f}");
        last = f;
        steps += 1;
        assert!(steps < 50);
    }
    assert!(steps >= 9, "{steps} steps to 2000 N");
}

#[test]
fn manual_passes_sliders_through_the_interlocks() {
    let mut b = Bench::new();
    b.driver.request = DriverCommandModeRequest::Manual;
    b.driver.ring_n = 2500.0;
    b.driver.mg = DriverCommandManualMgSwitch::Forward;
    let mut b = settled(b);
    assert_eq!(b.ecu.mode(), Mode::Manual);
    assert_eq!(b.sent_command().ring_band_force_cmd_n(), 2500.0);
    assert_eq!(b.sent_command().mg_switch_cmd(), EcuActuatorCommandMgSwitchCmd::Forward);
    // both bands asked for: the applied one stays, the other is refused
    b.driver.sun_n = 2000.0;
    b.run_ms(500);
    let c = b.sent_command();
    assert_eq!((c.sun_band_force_cmd_n(), c.ring_band_force_cmd_n()), (0.0, 2500.0));
    // ring band at speed: released
    b.car.vehicle_kph = 20.0;
    b.driver.sun_n = 0.0;
    b.run_ms(500);
    assert_eq!(b.sent_command().ring_band_force_cmd_n(), 0.0);
    // no charging above the ceiling, no motoring below the floor
    b.car.soc_pct = 95.0;
    b.run_ms(50);
    assert_eq!(b.sent_command().mg_switch_cmd(), EcuActuatorCommandMgSwitchCmd::Grounded);
    b.driver.mg = DriverCommandManualMgSwitch::Reverse;
    b.car.soc_pct = 10.0;
    b.run_ms(50);
    assert_eq!(b.sent_command().mg_switch_cmd(), EcuActuatorCommandMgSwitchCmd::Grounded);
    b.car.soc_pct = 50.0;
    b.run_ms(50);
    assert_eq!(b.sent_command().mg_switch_cmd(), EcuActuatorCommandMgSwitchCmd::Reverse);
}

#[test]
fn engine_overspeed_cuts_the_throttle_and_sets_a_dtc() {
    let mut b = Bench::new();
    b.driver.throttle_pct = 40.0;
    let mut b = settled(b);
    b.car.engine_rpm = 6800.0;
    b.run_ms(20);
    assert_eq!(b.sent_command().engine_throttle_cmd_pct(), 0.0);
    assert!(b.ecu.faults().is_active(Dtc::EngineOverspeed));
    assert!(b.ecu.mil_on());
    b.car.engine_rpm = 6000.0;
    b.run_ms(20);
    assert_eq!(b.sent_command().engine_throttle_cmd_pct(), 40.0);
    assert!(!b.ecu.faults().is_active(Dtc::EngineOverspeed));
}

#[test]
fn plant_timeout_leads_to_the_safe_state_and_recovers() {
    let mut b = Bench::new();
    b.driver.throttle_pct = 5.0;
    let mut b = settled(b);
    assert_eq!(b.ecu.mode(), Mode::Charging);
    b.plant_on = false;
    let mut t = 0;
    while b.ecu.mode() != Mode::Safe {
        b.tick();
        t += 10;
        assert!(t <= 100, "safe within 100 ms");
    }
    assert!(t <= 40, "three missed 10 ms cycles: {t} ms");
    assert!(b.ecu.faults().is_active(Dtc::PlantTimeout));
    let c = b.sent_command();
    assert_eq!(c.mg_switch_cmd(), EcuActuatorCommandMgSwitchCmd::Grounded);
    assert_eq!(c.engine_throttle_cmd_pct(), 0.0);
    b.run_ms(300);
    assert_eq!(b.sent_command().ring_band_force_cmd_n(), 0.0, "bands released");
    // frames return: after the debounce the controller recovers
    b.plant_on = true;
    b.run_ms(100);
    assert_eq!(b.ecu.mode(), Mode::Safe, "still debouncing");
    b.run_ms(300);
    assert_eq!(b.ecu.mode(), Mode::Charging);
    assert!(!b.ecu.faults().is_active(Dtc::PlantTimeout));
    assert_eq!(b.ecu.faults().records.iter().find(|r| r.dtc == Dtc::PlantTimeout).unwrap().occurrences, 1);
}

#[test]
fn driver_timeout_leads_to_the_safe_state() {
    let mut b = Bench::new();
    b.driver.throttle_pct = 30.0;
    let mut b = settled(b);
    b.driver_on = false;
    b.run_ms(100);
    assert_eq!(b.ecu.mode(), Mode::Safe);
    assert!(b.ecu.faults().is_active(Dtc::DriverTimeout));
    assert_eq!(b.ecu.input_status(Input::Driver), InputStatus::TimedOut);
}

#[test]
fn bad_crc_leads_to_the_safe_state_and_good_frames_recover() {
    let mut b = Bench::new();
    b.driver.throttle_pct = 30.0;
    b.car.soc_pct = 65.0;
    b.car.vehicle_kph = 80.0;
    let mut b = settled(b);
    let mut f = b.plant_frames()[0].1;
    f[3] ^= 0x10;
    b.ecu.receive(b.now_ms, PlantEngine::ID, false, &f);
    b.tick();
    assert_eq!(b.ecu.mode(), Mode::Safe);
    assert!(b.ecu.faults().is_active(Dtc::PlantE2e));
    assert_eq!(b.ecu.faults().records[0].freeze.can_id, PlantEngine::ID);
    b.run_ms(400);
    assert_eq!(b.ecu.mode(), Mode::Synergy);
}

#[test]
fn a_rejected_frames_counter_does_not_move_the_stored_counter() {
    let mut b = settled(Bench::new());
    let before = b.ecu.input_counter(Input::Engine).unwrap();
    // a frame with a valid layout but a wrong CRC and a counter far ahead
    let mut tx = E2eSender::new();
    let mut f = [0u8; 8];
    for _ in 0..7 {
        f = encode(PlantEngine::new(), &mut tx);
    }
    f[0] ^= 0xFF;
    b.ecu.receive(b.now_ms, PlantEngine::ID, false, &f);
    assert_eq!(b.ecu.input_counter(Input::Engine), Some(before));
    // a replayed frame (valid CRC, the counter already accepted) and an old
    // one (valid CRC, the counter before it) are refused too
    let rejected = b.ecu.counters().e2e_rejected;
    for stale in [before, (before + 14) % 15] {
        let old = engine_frame_with_counter(stale);
        assert_eq!(old[1] & 0x0f, stale);
        b.ecu.receive(b.now_ms, PlantEngine::ID, false, &old);
        assert_eq!(b.ecu.input_counter(Input::Engine), Some(before), "counter {stale} after {before} moved it");
    }
    assert_eq!(b.ecu.counters().e2e_rejected, rejected + 2);
}

/// A PLANT_Engine frame with a valid CRC and the given alive counter.
fn engine_frame_with_counter(counter: u8) -> [u8; 8] {
    let mut tx = E2eSender::new();
    for _ in 0..15 {
        let f = encode(PlantEngine::new(), &mut tx);
        if f[1] & 0x0f == counter {
            return f;
        }
    }
    unreachable!("a sender's counter takes every value 0..=14 within 15 frames")
}

#[test]
fn wrong_dlc_unknown_ids_and_extended_ids_never_harm() {
    let mut b = settled(Bench::new());
    let counters = *b.ecu.counters();
    b.ecu.receive(b.now_ms, 0x7FF, false, &[1, 2, 3]);
    b.ecu.receive(b.now_ms, PlantEngine::ID, true, &[0; 8]);
    assert_eq!(b.ecu.counters().ignored, counters.ignored + 2);
    b.ecu.receive(b.now_ms, PlantEngine::ID, false, &[0; 5]);
    assert_eq!(b.ecu.counters().dlc_rejected, counters.dlc_rejected + 1);
    b.tick();
    assert_eq!(b.ecu.mode(), Mode::Safe);
}

#[test]
fn out_of_range_values_are_refused() {
    let mut b = settled(Bench::new());
    // ThrottlePedal is 10 bits (0..102.3) with a DBC range of 0..100
    let mut m = DriverCommand::new();
    DriverCommand::SPEC.signal("ThrottlePedal").unwrap().set_raw_unchecked(m.as_bytes_mut(), 1023);
    m.set_key_on(DriverCommandKeyOn::On);
    // the counter the ECU expects next, so that E2E passes and only the
    // range check can refuse it
    let last = b.ecu.input_counter(Input::Driver).unwrap();
    let mut tx = E2eSender::new();
    let f = loop {
        let f = encode(m, &mut tx);
        if f[1] & 0x0f == (last + 1) % 15 {
            break f;
        }
    };
    let before = *b.ecu.counters();
    b.ecu.receive(b.now_ms, DriverCommand::ID, false, &f);
    assert_eq!(b.ecu.counters().e2e_rejected, before.e2e_rejected, "E2E passed");
    assert_eq!(b.ecu.counters().range_rejected, before.range_rejected + 1, "the range check refused it");
    assert_eq!(b.ecu.counters().accepted, before.accepted);
}

#[test]
fn key_off_is_standby() {
    let mut b = Bench::new();
    b.driver.key_on = false;
    let b = settled(b);
    assert_eq!(b.ecu.mode(), Mode::Standby);
    assert!(!b.ecu.mil_on());
}

#[test]
fn calibration_and_fault_memory_round_trip_through_storage() {
    let mut s = RamStorage::default();
    let mut cal = Calibration::default();
    cal.sun_band_apply_n = 2500.0;
    storage::store(&mut s, Block::Calibration, CALIBRATION_VERSION, &cal).unwrap();
    let mut b = Bench::with(Ecu::from_storage(&mut s, 0));
    assert_eq!(b.ecu.calibration().sun_band_apply_n, 2500.0);
    assert!(!b.ecu.mil_on());
    b.driver.throttle_pct = 30.0;
    b.car.soc_pct = 20.0;
    b.run_ms(1500);
    assert_eq!(b.sent_command().sun_band_force_cmd_n(), 2500.0);
    b.car.engine_rpm = 7000.0;
    b.run_ms(20);
    assert!(b.ecu.take_faults_dirty());
    storage::store(&mut s, Block::FaultMemory, hev_ecu::faults::FAULT_MEMORY_VERSION, b.ecu.faults()).unwrap();
    let back: FaultMemory = storage::load(&mut s, Block::FaultMemory, hev_ecu::faults::FAULT_MEMORY_VERSION).unwrap();
    assert_eq!(&back, b.ecu.faults());
    assert_eq!(back.records[0].freeze.engine_speed_rpm, 7000.0);
}

#[test]
fn corrupt_or_old_calibration_falls_back_to_defaults_with_a_dtc() {
    let mut cal = Calibration::default();
    cal.ring_band_apply_n = 1234.0;
    // corrupt
    let mut s = RamStorage::default();
    storage::store(&mut s, Block::Calibration, CALIBRATION_VERSION, &cal).unwrap();
    s.calibration[6] ^= 0x01;
    let ecu = Ecu::from_storage(&mut s, 0);
    assert_eq!(ecu.calibration(), &Calibration::default());
    assert!(ecu.faults().is_active(Dtc::CalibrationInvalid));
    assert!(ecu.mil_on());
    // old version
    let mut s = RamStorage::default();
    storage::store(&mut s, Block::Calibration, CALIBRATION_VERSION - 1, &cal).unwrap();
    assert_eq!(
        storage::load::<_, Calibration>(&mut s, Block::Calibration, CALIBRATION_VERSION),
        Err(storage::RecordError::Version { found: CALIBRATION_VERSION - 1, expected: CALIBRATION_VERSION })
    );
    let ecu = Ecu::from_storage(&mut s, 0);
    assert!(ecu.faults().is_active(Dtc::CalibrationInvalid));
    // implausible values
    let mut s = RamStorage::default();
    cal.soc_floor_pct = 95.0;
    storage::store(&mut s, Block::Calibration, CALIBRATION_VERSION, &cal).unwrap();
    assert!(Ecu::from_storage(&mut s, 0).faults().is_active(Dtc::CalibrationInvalid));
    // a corrupt fault memory is cleared with its own DTC
    let mut s = RamStorage::default();
    s.write(Block::FaultMemory, b"HV\x01\x00garbage!").unwrap();
    assert!(Ecu::from_storage(&mut s, 0).faults().is_active(Dtc::FaultMemoryInvalid));
}

#[test]
fn status_frame_carries_mode_and_faults() {
    let mut b = Bench::new();
    b.driver.throttle_pct = 5.0;
    let mut b = settled(b);
    b.plant_on = false;
    b.run_ms(200);
    let status = (0..10)
        .find_map(|_| {
            b.tick();
            b.last.iter().find_map(|m| match m {
                hev_protocol::Message::EcuStatus(s) => Some(*s),
                _ => None,
            })
        })
        .unwrap();
    assert_eq!(status.active_mode(), EcuStatusActiveMode::Safe);
    assert!(status.fault_plant_timeout() && status.mil_on());
    assert!(status.dtc_count() >= 1);
}

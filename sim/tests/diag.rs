//! Diagnostics in the closed loop (#29): a fault on the bus, then its DTC
//! read back over UDS with its status byte, freeze frame (snapshot) and
//! extended data, cleared, and the memory still empty after a hard reset;
//! a calibration value out of range refused and the old kept, one in range
//! written (unlocked), stored and in force after the reset.
use hev_ecu::diag::{DTCS, DtcSpec, did, dtc_number};
use hev_ecu::faults::{Dtc, status};
use hev_ecu::isotp::Config;
use hev_ecu::uds::bench_key;
use hev_plant::VehicleParams;
use hev_sim::bus::{FaultConfig, FaultInjector, Port};
use hev_sim::closed_loop::Rig;
use hev_sim::diag_tester::DiagTester;
use hev_sim::driver_node::DriverInputs;
use hev_sim::scenario::Scenario;

type FaultyRig = Rig<FaultInjector<Port>>;

fn rig() -> (FaultyRig, Scenario, DiagTester) {
    let sc = Scenario::load("synergy").unwrap();
    let rig = Rig::with_ecu_bus(&VehicleParams::paper(), sc.initial_soc_pct, |p| {
        FaultInjector::new(p, FaultConfig::default(), 3)
    })
    .unwrap();
    let tester = DiagTester::new(rig.port(), Config { block_size: 4, st_min: 1, ..Config::default() });
    (rig, sc, tester)
}

fn run_to(rig: &mut FaultyRig, sc: &Scenario, until_ms: u64) {
    while rig.time_ms() < until_ms {
        let i = DriverInputs::from_scenario(sc, rig.time_ms() as f64 / 1000.0);
        rig.tick(Some(&i)).unwrap();
    }
}

fn ask(rig: &mut FaultyRig, sc: &Scenario, t: &mut DiagTester, req: &[u8]) -> Vec<u8> {
    let i = DriverInputs::from_scenario(sc, rig.time_ms() as f64 / 1000.0);
    t.request(rig, req, Some(&i), 1000)
        .unwrap_or_else(|e| panic!("{e}: {:?}, session {:?}", rig.ecu.ecu.diag_counters(), rig.ecu.ecu.diag_session()))
}

fn dtc_bytes(d: Dtc) -> [u8; 3] {
    let n = dtc_number(d).to_be_bytes();
    [n[1], n[2], n[3]]
}

#[test]
fn a_plant_timeout_is_read_back_cleared_and_stays_cleared_after_a_reset() {
    let (mut rig, sc, mut t) = rig();
    run_to(&mut rig, &sc, 5_000);
    // every frame lost for 200 ms: the plant's inputs time out
    rig.ecu.can().set_config(FaultConfig { burst_ppm: 1_000_000, burst_len: 1, ..FaultConfig::default() });
    run_to(&mut rig, &sc, 5_200);
    rig.ecu.can().set_config(FaultConfig::default());
    run_to(&mut rig, &sc, 6_000);
    let plant = dtc_bytes(Dtc::PlantTimeout);
    assert_eq!(DtcSpec::by_number(dtc_number(Dtc::PlantTimeout)).unwrap().code, "U0100");
    assert_eq!(plant, [0xC1, 0x00, 0x87], "U0100-87: lost communication, missing message");
    // 0x19 0x02 confirmed DTCs: U0100 among them, healed (testFailed 0) but confirmed
    let r = ask(&mut rig, &sc, &mut t, &[0x19, 0x02, status::CONFIRMED]);
    assert_eq!(&r[..3], &[0x59, 0x02, 0xFF]);
    let listed: Vec<&[u8]> = r[3..].chunks(4).collect();
    let entry = listed.iter().find(|e| e[..3] == plant).expect("U0100 listed");
    let st = entry[3];
    assert_eq!(st & status::TEST_FAILED, 0, "healed once the frames flowed again");
    for bit in [
        status::TEST_FAILED_THIS_OPERATION_CYCLE,
        status::PENDING,
        status::CONFIRMED,
        status::TEST_FAILED_SINCE_LAST_CLEAR,
    ] {
        assert_ne!(st & bit, 0, "status {st:#04x} lacks {bit:#04x}");
    }
    // the freeze frame as snapshot record 1: the car moving in Synergy at about 5 s
    let r = ask(&mut rig, &sc, &mut t, &[0x19, 0x04, plant[0], plant[1], plant[2], 0x01]);
    assert_eq!(&r[..6], &[0x59, 0x04, plant[0], plant[1], plant[2], st]);
    assert_eq!(&r[6..8], &[0x01, 6], "record 1, six identifiers");
    assert_eq!(&r[8..10], &did::ECU_TIME.to_be_bytes());
    let time_ms = u32::from_be_bytes(r[10..14].try_into().unwrap());
    assert!((5_000..5_200).contains(&time_ms), "{time_ms}");
    assert_eq!(&r[14..16], &did::ACTIVE_MODE.to_be_bytes());
    assert_eq!(r[16], hev_ecu::Mode::Synergy.code());
    assert_eq!(&r[23..25], &did::VEHICLE_SPEED.to_be_bytes());
    let kph = f32::from_be_bytes(r[25..29].try_into().unwrap());
    assert!(kph > 5.0, "{kph}");
    // extended data: one occurrence, aging 0 of 40
    let r = ask(&mut rig, &sc, &mut t, &[0x19, 0x06, plant[0], plant[1], plant[2], 0xFF]);
    assert_eq!(&r[6..11], &[0x01, 0x00, 0x01, 0x00, 40]);
    // 0x0A lists every DTC of the file
    let r = ask(&mut rig, &sc, &mut t, &[0x19, 0x0A]);
    assert_eq!(r.len(), 3 + 4 * DTCS.len());
    // 0x14 all groups, then the memory is empty, stored, and still empty after a hard reset
    assert_eq!(ask(&mut rig, &sc, &mut t, &[0x14, 0xFF, 0xFF, 0xFF]), [0x54]);
    assert_eq!(ask(&mut rig, &sc, &mut t, &[0x19, 0x01, 0xFF]), [0x59, 0x01, 0xFF, 0x00, 0x00, 0x00]);
    assert_eq!(ask(&mut rig, &sc, &mut t, &[0x11, 0x01]), [0x51, 0x01]);
    // the reset follows the response within the tick
    let i = DriverInputs::from_scenario(&sc, rig.time_ms() as f64 / 1000.0);
    rig.tick(Some(&i)).unwrap();
    assert_eq!(rig.resets, 1);
    assert_eq!(ask(&mut rig, &sc, &mut t, &[0x19, 0x02, 0xFF]), [0x59, 0x02, 0xFF]);
}

#[test]
fn a_calibration_write_out_of_range_is_refused_and_one_in_range_kept_across_a_reset() {
    let (mut rig, sc, mut t) = rig();
    run_to(&mut rig, &sc, 1_000);
    assert_eq!(&ask(&mut rig, &sc, &mut t, &[0x10, 0x03])[..2], &[0x50, 0x03]);
    let seed = ask(&mut rig, &sc, &mut t, &[0x27, 0x01]);
    let key = bench_key(u32::from_be_bytes(seed[2..6].try_into().unwrap())).to_be_bytes();
    assert_eq!(ask(&mut rig, &sc, &mut t, &[0x27, 0x02, key[0], key[1], key[2], key[3]]), [0x67, 0x02]);
    let id = did::CHARGE_CURRENT.to_be_bytes();
    let before = rig.ecu.ecu.calibration().charge_current_a;
    // 500 A: past the file's 400 A bound
    let v = 500.0f32.to_be_bytes();
    assert_eq!(ask(&mut rig, &sc, &mut t, &[0x2E, id[0], id[1], v[0], v[1], v[2], v[3]]), [0x7F, 0x2E, 0x31]);
    assert_eq!(rig.ecu.ecu.calibration().charge_current_a, before, "the old value kept");
    // a SOC floor above the ceiling: within its own bounds, refused by the record's checks
    let floor = did::SOC_FLOOR.to_be_bytes();
    let v = 99.0f32.to_be_bytes();
    assert_eq!(ask(&mut rig, &sc, &mut t, &[0x2E, floor[0], floor[1], v[0], v[1], v[2], v[3]]), [0x7F, 0x2E, 0x31]);
    let v = 30.0f32.to_be_bytes();
    assert_eq!(ask(&mut rig, &sc, &mut t, &[0x2E, id[0], id[1], v[0], v[1], v[2], v[3]]), [0x6E, id[0], id[1]]);
    assert_eq!(rig.ecu.ecu.calibration().charge_current_a, 30.0);
    assert_eq!(ask(&mut rig, &sc, &mut t, &[0x11, 0x01]), [0x51, 0x01]);
    let i = DriverInputs::from_scenario(&sc, rig.time_ms() as f64 / 1000.0);
    rig.tick(Some(&i)).unwrap();
    assert_eq!(rig.resets, 1);
    assert_eq!(rig.ecu.ecu.calibration().charge_current_a, 30.0, "stored, and restored at the reset");
    let r = ask(&mut rig, &sc, &mut t, &[0x22, id[0], id[1]]);
    assert_eq!(f32::from_be_bytes(r[3..7].try_into().unwrap()), 30.0);
}

fn unlock(rig: &mut FaultyRig, sc: &Scenario, t: &mut DiagTester) {
    assert_eq!(&ask(rig, sc, t, &[0x10, 0x03])[..2], &[0x50, 0x03]);
    let seed = ask(rig, sc, t, &[0x27, 0x01]);
    let key = bench_key(u32::from_be_bytes(seed[2..6].try_into().unwrap())).to_be_bytes();
    assert_eq!(ask(rig, sc, t, &[0x27, 0x02, key[0], key[1], key[2], key[3]]), [0x67, 0x02]);
}

#[test]
fn the_band_actuator_test_applies_each_band_in_turn_and_only_with_the_car_standing() {
    // moving (Synergy at 6 s): refused with 0x22 (ISO 14229-1 14.2.4)
    let (mut rig, sc, mut t) = rig();
    run_to(&mut rig, &sc, 6_000);
    unlock(&mut rig, &sc, &mut t);
    assert_eq!(ask(&mut rig, &sc, &mut t, &[0x31, 0x01, 0x02, 0x01]), [0x7F, 0x31, 0x22]);
    // standing with the key on and no throttle: the recharge run at rest
    let sc = Scenario::load("recharge").unwrap();
    let mut rig = Rig::with_ecu_bus(&VehicleParams::paper(), sc.initial_soc_pct, |p| {
        FaultInjector::new(p, FaultConfig::default(), 4)
    })
    .unwrap();
    let mut t = DiagTester::new(rig.port(), Config::default());
    run_to(&mut rig, &sc, 1_000);
    unlock(&mut rig, &sc, &mut t);
    let r = ask(&mut rig, &sc, &mut t, &[0x31, 0x01, 0x02, 0x01]);
    assert_eq!(&r[..6], &[0x71, 0x01, 0x02, 0x01, 0x00, 0x00], "running, phase 0");
    let start = rig.time_ms();
    let cal = *rig.ecu.ecu.calibration();
    let (mut sun_max, mut ring_max, mut both) = (0.0f32, 0.0f32, false);
    let mut ring_while_sun_phase = 0.0f32;
    while rig.time_ms() < start + 2_500 {
        let i = DriverInputs::from_scenario(&sc, rig.time_ms() as f64 / 1000.0);
        rig.tick(Some(&i)).unwrap();
        let c = rig.ecu.ecu.command();
        let dt = rig.time_ms() - start;
        if dt < 1_000 {
            sun_max = sun_max.max(c.sun_band_force_n);
            ring_while_sun_phase = ring_while_sun_phase.max(c.ring_band_force_n);
        } else if (1_300..2_000).contains(&dt) {
            ring_max = ring_max.max(c.ring_band_force_n);
        }
        both |= c.sun_band_force_n > cal.band_released_n && c.ring_band_force_n > cal.band_released_n;
        if dt < 2_000 {
            assert_eq!(c.mg_switch, hev_ecu::MgSwitch::Grounded, "{dt} ms: the MG grounded during the test");
        }
    }
    assert_eq!(sun_max, cal.sun_band_apply_n, "the sun band applied in phase 0");
    // Charging held the ring band before: it ramps off while the sun band waits (the interlock)
    assert!(ring_while_sun_phase > 0.0);
    assert_eq!(ring_max, cal.ring_band_apply_n, "then the ring band");
    assert!(!both, "never both bands");
    let r = ask(&mut rig, &sc, &mut t, &[0x31, 0x03, 0x02, 0x01]);
    assert_eq!(&r[..6], &[0x71, 0x03, 0x02, 0x01, 0x01, 0x02], "completed, both released");
    // a stop of a routine not running: out of sequence
    assert_eq!(ask(&mut rig, &sc, &mut t, &[0x31, 0x02, 0x02, 0x01]), [0x7F, 0x31, 0x24]);
}

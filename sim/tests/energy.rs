//! A car whose energy adds up, closed loop (ECU + plant on the in-process
//! bus): Charging charges from any SOC below the ceiling, the MG stays
//! within its limits in every run, the brakes hold the car on 30 %, and a
//! car that rolls back prints no mileage.
use hev_ecu::Mode;
use hev_ecu::faults::Dtc;
use hev_plant::VehicleParams;
use hev_plant::runs::summarise;
use hev_sim::bus::{FaultConfig, FaultInjector, Port};
use hev_sim::closed_loop::{self, ClosedLoop, Rig};
use hev_sim::driver_node::DriverInputs;
use hev_sim::scenario::Scenario;

fn scenario(name: &str, soc: f64, mode: &str, throttle: f64, brake: f64, grade: f64, s: f64) -> Scenario {
    Scenario {
        name: name.into(),
        duration_s: s,
        initial_soc_pct: soc,
        mode_request: mode.into(),
        throttle: vec![[0.0, throttle]],
        brake: vec![[0.0, brake]],
        grade_pct: grade,
        wind_speed_mps: 0.0,
        cycle: None,
        speed_trace: None,
    }
}

fn run(sc: &Scenario) -> ClosedLoop {
    closed_loop::run(sc, &VehicleParams::paper(), None, false).unwrap()
}

/// The MG's current, mechanical power and speed within the machine's
/// limits at every 1 ms sample of a run: 200 A, the paper's 25 kW rating,
/// 4500 rpm (the vehicle file's values, read from it).
fn assert_mg_within_limits(r: &ClosedLoop, what: &str) {
    assert_samples_within_limits(&r.result.samples, what);
}

fn assert_samples_within_limits(samples: &[hev_plant::Sample], what: &str) {
    let p = VehicleParams::paper();
    let m = &p.motor_generator;
    for x in samples {
        let w = x.mg_speed_rpm * std::f64::consts::PI / 30.0;
        assert!(x.mg_current_a.abs() <= m.max_current_a + 1e-9, "{what}: {x:?}");
        assert!((x.mg_torque_nm * w).abs() <= m.rated_power_kw * 1000.0, "{what}: {x:?}");
        assert!(x.mg_speed_rpm.abs() <= m.max_speed_rpm, "{what}: {x:?}");
        let (dis, chg) = (x.battery_discharge_limit_a, x.battery_charge_limit_a);
        assert!(x.battery_current_a <= dis + 0.5 && x.battery_current_a >= -chg - 0.5, "{what}: {x:?}");
    }
}

#[test]
fn charging_charges_from_every_start_below_the_ceiling() {
    for soc in [20.0, 50.0, 80.0, 89.0] {
        let r = run(&scenario("recharge", soc, "CHARGING", 5.0, 0.0, 0.0, 20.0));
        let s = summarise(&r.result);
        assert!(r.modes.iter().skip(100).any(|m| *m == Mode::Charging), "{soc}: {:?}", r.modes.last());
        // 20 A into 6.5 Ah is 0.085 %/s: over 15 s of Charging at least
        // +1 %, or up to the ECU's 90 % ceiling from 89 %.
        let want = (soc + 1.0).min(89.9);
        assert!(s.soc_end_pct > want, "from {soc} %: {s:?}");
        assert!(r.result.samples.iter().all(|x| x.soc_pct <= 90.1), "{soc}: stops at the ceiling");
        // Fig. 8's speeds (ξ = 2): the governed engine at 1100 rpm, the MG
        // at (1 + ξ) times it with the ring held, within 5 %; from 89 % the
        // ECU leaves Charging at the ceiling before the end.
        if soc < 85.0 {
            assert!((s.settled_engine_speed_rpm - 1100.0).abs() < 55.0, "{soc}: {s:?}");
            assert!((s.settled_mg_speed_rpm - 3300.0).abs() < 165.0, "{soc}: {s:?}");
        }
        assert_mg_within_limits(&r, &format!("charging from {soc} %"));
    }
}

#[test]
fn the_mg_stays_within_its_limits_in_every_paper_run() {
    for name in ["engine-drive", "recharge", "synergy"] {
        let r = run(&Scenario::load(name).unwrap());
        assert_mg_within_limits(&r, name);
    }
    // Synergy from a low SOC: the discharge limit fades and the ECU leaves
    // Synergy at its floor.
    let r = run(&scenario("synergy-low", 28.0, "AUTO", 30.0, 0.0, 0.0, 60.0));
    assert_mg_within_limits(&r, "synergy from 28 %");
    // Up a 10 % grade in Synergy.
    let r = run(&scenario("synergy-grade", 50.0, "SYNERGY", 40.0, 0.0, 10.0, 40.0));
    assert_mg_within_limits(&r, "synergy up 10 %");
}

#[test]
fn the_mg_stays_within_its_limits_through_bus_faults() {
    let sc = Scenario::load("synergy").unwrap();
    let mut rig =
        Rig::with_ecu_bus(&VehicleParams::paper(), 50.0, |p: Port| FaultInjector::new(p, FaultConfig::default(), 7))
            .unwrap();
    let mut samples = Vec::new();
    while rig.time_ms() < 20_000 {
        let t = rig.time_ms();
        // 300 ms of corrupted frames every 5 s, and a 1 s burst of losses
        let cfg = match t % 5000 {
            2000..=2299 => FaultConfig { bit_flip_ppm: 1_000_000, ..FaultConfig::default() },
            3000..=3999 => FaultConfig { drop_ppm: 1_000_000, ..FaultConfig::default() },
            _ => FaultConfig::default(),
        };
        rig.ecu.can().set_config(cfg);
        rig.tick(Some(&DriverInputs::from_scenario(&sc, t as f64 / 1000.0))).unwrap();
        samples.push(rig.plant.node.plant.sample());
    }
    assert!(rig.ecu.ecu.faults().records.iter().any(|r| r.dtc == Dtc::PlantE2e), "the faults happened");
    assert_samples_within_limits(&samples, "synergy through bus faults");
}

#[test]
fn the_brake_holds_the_car_on_30_percent() {
    let r = run(&scenario("hold-30", 50.0, "ICE_ONLY", 0.0, 60.0, 30.0, 30.0));
    // After the hydraulics settle the car creeps at most 1 mm/s (the
    // friction's tanh regularisation: full torque from 3 mm/s at the wheel).
    for x in r.result.samples.iter().filter(|x| x.time_s > 2.0) {
        assert!(x.vehicle_speed_kph.abs() < 0.0036, "{x:?}");
    }
    let last = r.result.samples.last().unwrap();
    assert!(last.distance_m.abs() < 0.05, "moved {} m in 30 s", last.distance_m);
    // The grade pulls with m g sin(atan 0.3) r = 1015 N.m at the wheels;
    // rolling resistance takes 70 of it and the idling driveline some; the
    // brake the rest, within the 2400 N.m that 60 % pedal offers.
    assert!(last.service_brake_torque_nm > 800.0 && last.service_brake_torque_nm < 2401.0, "{last:?}");
    assert_mg_within_limits(&r, "held on 30 %");
}

#[test]
fn a_car_that_rolls_back_prints_no_mileage() {
    for grade in [5.0, 30.0] {
        let r = run(&scenario("roll-back", 50.0, "ICE_ONLY", 0.0, 0.0, grade, 20.0));
        let s = summarise(&r.result);
        assert!(s.distance_m < -1.0, "{grade} %: rolls back without the brake: {s:?}");
        assert!(s.rolled_back && s.mileage_km_per_l.is_none(), "{grade} %: {s:?}");
        assert_mg_within_limits(&r, "rolling back");
        // and with the brake it does not
        let r = run(&scenario("held", 50.0, "ICE_ONLY", 0.0, 60.0, grade, 20.0));
        let s = summarise(&r.result);
        assert!(!s.rolled_back || s.distance_m > -0.05, "{grade} %: held: {s:?}");
    }
}

#[test]
fn from_charging_to_synergy_the_governor_keeps_the_mg_below_its_overspeed() {
    // Charging leaves the sun at 3300 rpm; released into Synergy at 30 %
    // the converter would drive the carrier, and the sun at three times it,
    // past 4300 rpm (it did, before the governor: 4321 rpm, and an
    // over-speed DTC). The ECU's governor raises the reaction current, then
    // takes the throttle back. (AUTO launches in ICE only now: the driver
    // selects Synergy at 4 s, as the paper's user does.)
    let mut rig = Rig::new(&VehicleParams::paper(), 50.0).unwrap();
    let (mut samples, mut seq) = (Vec::new(), vec![rig.ecu.ecu.mode()]);
    while rig.time_ms() < 8_000 {
        let mut i = DriverInputs { throttle_pct: 5.0, ..DriverInputs::default() };
        if rig.time_ms() >= 4_000 {
            i.throttle_pct = 30.0;
            i.request = hev_protocol::messages::DriverCommandModeRequest::Synergy;
        }
        rig.tick(Some(&i)).unwrap();
        samples.push(rig.plant.node.plant.sample());
        seq.push(rig.ecu.ecu.mode());
    }
    seq.dedup();
    assert_eq!(seq, [Mode::Startup, Mode::Charging, Mode::Synergy]);
    let cal = hev_ecu::Calibration::default();
    let max = samples.iter().map(|x| x.mg_speed_rpm.abs()).fold(0.0, f64::max);
    assert!(max < cal.mg_overspeed_rpm as f64 - 300.0, "max |MG| {max} rpm");
    assert!(!rig.ecu.ecu.faults().records.iter().any(|d| d.dtc == Dtc::MgOverspeed));
    assert_samples_within_limits(&samples, "charging to synergy");
}

#[test]
fn key_off_stops_the_engine_and_key_on_starts_it_again() {
    let mut rig = Rig::new(&VehicleParams::paper(), 50.0).unwrap();
    let drive = |rig: &mut Rig, key_on: bool, until_ms: u64| {
        let mut samples = Vec::new();
        while rig.time_ms() < until_ms {
            let i = DriverInputs {
                key_on,
                request: hev_protocol::messages::DriverCommandModeRequest::IceOnly,
                ..DriverInputs::default()
            };
            rig.tick(Some(&i)).unwrap();
            samples.push(rig.plant.node.plant.sample());
        }
        samples
    };
    let on = drive(&mut rig, true, 3_000);
    assert!((on.last().unwrap().engine_speed_rpm - 800.0).abs() < 20.0, "idling: {:?}", on.last());
    let off = drive(&mut rig, false, 8_000);
    assert_eq!(rig.ecu.ecu.mode(), Mode::Standby);
    let last = off.last().unwrap();
    assert!(last.engine_speed_rpm.abs() < 1.0, "spun down: {last:?}");
    // no fuel once the ignition is off (one frame's delay allowed)
    assert!(off.iter().skip(5).all(|x| x.fuel_rate_g_per_s == 0.0), "fuel cut");
    let again = drive(&mut rig, true, 12_000);
    let last = again.last().unwrap();
    assert!((last.engine_speed_rpm - 800.0).abs() < 20.0, "cranked and idling again: {last:?}");
    assert!(again.iter().any(|x| x.engine_speed_rpm > 100.0 && x.engine_speed_rpm < 350.0), "cranking seen");
}

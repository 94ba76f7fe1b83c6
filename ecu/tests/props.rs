//! Random sequences of inputs, timings and corrupted frames: the invariants.
mod common;

use common::Bench;
use hev_protocol::messages::*;
use proptest::prelude::*;

#[derive(Clone, Debug)]
enum Event {
    Throttle(f32),
    Brake(f32),
    Request(u8),
    Key(bool),
    Manual(f32, f32, u8),
    Speed(f32),
    Soc(f32),
    Engine(f32),
    PlantSilent(bool),
    DriverSilent(bool),
    Corrupt(usize, u8),
    Garbage(u16, Vec<u8>),
    Run(u32),
}

fn event() -> impl Strategy<Value = Event> {
    prop_oneof![
        (0.0f32..100.0).prop_map(Event::Throttle),
        (0.0f32..100.0).prop_map(Event::Brake),
        (0u8..5).prop_map(Event::Request),
        any::<bool>().prop_map(Event::Key),
        (0.0f32..8000.0, 0.0f32..8000.0, 0u8..3).prop_map(|(a, b, c)| Event::Manual(a, b, c)),
        (-50.0f32..200.0).prop_map(Event::Speed),
        (0.0f32..100.0).prop_map(Event::Soc),
        (0.0f32..8000.0).prop_map(Event::Engine),
        any::<bool>().prop_map(Event::PlantSilent),
        any::<bool>().prop_map(Event::DriverSilent),
        (0usize..8, 1u8..=255).prop_map(|(i, x)| Event::Corrupt(i, x)),
        (0u16..0x800, prop::collection::vec(any::<u8>(), 0..12)).prop_map(|(id, d)| Event::Garbage(id, d)),
        (1u32..60).prop_map(Event::Run),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    #[test]
    fn interlocks_hold_whatever_arrives(ecms in any::<bool>(), events in prop::collection::vec(event(), 1..60)) {
        // either strategy of AUTO: the interlocks hold for both
        let mut b = if ecms {
            Bench::with_calibration(hev_ecu::Calibration { strategy: hev_ecu::Strategy::Ecms, ..Default::default() })
        } else {
            Bench::new()
        };
        let cal = *b.ecu.calibration();
        let mut prev_ring = 0.0f32;
        for e in events {
            match e {
                Event::Throttle(t) => b.driver.throttle_pct = t,
                Event::Brake(p) => b.driver.brake_pct = p,
                Event::Request(r) => b.driver.request = DriverCommandModeRequest::from_raw(r as u64),
                Event::Key(k) => b.driver.key_on = k,
                Event::Manual(s, r, m) => {
                    b.driver.sun_n = s;
                    b.driver.ring_n = r;
                    b.driver.mg = DriverCommandManualMgSwitch::from_raw(m as u64);
                }
                Event::Speed(v) => b.car.vehicle_kph = v,
                Event::Soc(s) => b.car.soc_pct = s,
                Event::Engine(n) => b.car.engine_rpm = n,
                Event::PlantSilent(s) => b.plant_on = !s,
                Event::DriverSilent(s) => b.driver_on = !s,
                Event::Corrupt(i, x) => {
                    let mut f = b.driver_frame();
                    f[i] ^= x;
                    b.ecu.receive(b.now_ms, DriverCommand::ID, false, &f);
                }
                Event::Garbage(id, d) => b.ecu.receive(b.now_ms, id, id & 1 == 1, &d),
                Event::Run(n) => {
                    for _ in 0..n {
                        b.tick();
                        let c = b.sent_command();
                        let (sun, ring) = (c.sun_band_force_cmd_n(), c.ring_band_force_cmd_n());
                        prop_assert!(!(sun > cal.band_released_n && ring > cal.band_released_n), "both bands: {sun} {ring}");
                        // once the ECU knows the car is moving (the plant's frames
                        // carried the speed this tick), the ring command only falls
                        if b.plant_on && b.car.vehicle_kph.abs() >= cal.standstill_speed_kph {
                            prop_assert!(ring <= prev_ring, "ring band raised {prev_ring} -> {ring} N at {} km/h", b.car.vehicle_kph);
                        }
                        prev_ring = ring;
                        // every command inside its DBC range (the bytes decode in range)
                        prop_assert!(EcuActuatorCommand::SPEC.check_ranges(c.as_bytes()).is_ok());
                        let m = b.ecu.mode();
                        // the engine is stopped only with the key off or at a
                        // braked standstill (AUTO's engine stop), never moving
                        if c.engine_run_cmd() == EcuActuatorCommandEngineRunCmd::Off {
                            prop_assert!(matches!(m, hev_ecu::Mode::Standby | hev_ecu::Mode::EngineStop), "engine off in {m:?}");
                        }
                        if m == hev_ecu::Mode::EngineStop && b.plant_on {
                            prop_assert!(b.car.vehicle_kph.abs() < cal.standstill_speed_kph, "engine stopped at {} km/h", b.car.vehicle_kph);
                        }
                        if m == hev_ecu::Mode::Safe {
                            prop_assert_eq!(c.mg_switch_cmd(), EcuActuatorCommandMgSwitchCmd::Grounded);
                            prop_assert_eq!(c.engine_throttle_cmd_pct(), 0.0);
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn ring_band_is_never_raised_above_standstill() {
    // Direct check of the rule the proptest samples: at speed, the ring
    // command never increases.
    let mut b = Bench::new();
    b.driver.request = DriverCommandModeRequest::Manual;
    b.driver.ring_n = 4000.0;
    b.car.vehicle_kph = 30.0;
    b.run_ms(2000);
    assert_eq!(b.sent_command().ring_band_force_cmd_n(), 0.0);
}

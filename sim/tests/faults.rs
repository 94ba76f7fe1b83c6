//! Bus faults in the closed loop, injected by the seeded `FaultInjector`
//! between the bus and the ECU (no hand-written byte flips): the ECU's
//! supervision must take the safe state with the right DTC while the fault
//! lasts, and return to the paper's mode once it ends.
use hev_ecu::faults::Dtc;
use hev_ecu::{ControllerState, Mode};
use hev_plant::VehicleParams;
use hev_protocol::messages::{EcuActuatorCommand, EcuMgCommand, EcuStatus};
use hev_sim::bus::{FaultConfig, FaultInjector, Port};
use hev_sim::closed_loop::Rig;
use hev_sim::driver_node::DriverInputs;
use hev_sim::scenario::Scenario;

type FaultyRig = Rig<FaultInjector<Port>>;

fn rig(seed: u64) -> (FaultyRig, Scenario) {
    let sc = Scenario::load("synergy").unwrap();
    let rig = Rig::with_ecu_bus(&VehicleParams::paper(), sc.initial_soc_pct, |p| {
        FaultInjector::new(p, FaultConfig::default(), seed)
    })
    .unwrap();
    (rig, sc)
}

/// Runs until `until_ms`; returns the modes seen.
fn run_to(rig: &mut FaultyRig, sc: &Scenario, until_ms: u64) -> Vec<Mode> {
    let mut modes = Vec::new();
    while rig.time_ms() < until_ms {
        let i = DriverInputs::from_scenario(sc, rig.time_ms() as f64 / 1000.0);
        rig.tick(Some(&i)).unwrap();
        modes.push(rig.ecu.ecu.mode());
    }
    modes
}

#[test]
fn corrupted_frames_give_the_safe_state_and_an_e2e_dtc_then_recovery() {
    let (mut rig, sc) = rig(1);
    run_to(&mut rig, &sc, 5_000);
    assert_eq!(rig.ecu.ecu.mode(), Mode::Synergy);
    // one bit of every frame the ECU receives flips, for 300 ms
    rig.ecu.can().set_config(FaultConfig { bit_flip_ppm: 1_000_000, ..FaultConfig::default() });
    let during = run_to(&mut rig, &sc, 5_300);
    let flipped = rig.ecu.can().stats().bit_flipped;
    // every frame the ECU received in those 30 ticks (some 6 a tick)
    assert!(flipped >= 150, "{flipped} frames flipped");
    assert!(during.iter().skip(1).all(|m| *m == Mode::Safe), "{during:?}");
    assert!(rig.ecu.ecu.faults().is_active(Dtc::PlantE2e));
    assert!(rig.ecu.ecu.counters().e2e_rejected as u64 >= flipped / 2);
    assert!(rig.ecu.ecu.mil_on());
    // the plant keeps getting the ECU's (safe) commands: no plant timeout
    assert!(!rig.plant.node.safe_defaults);
    rig.ecu.can().set_config(FaultConfig::default());
    let after = run_to(&mut rig, &sc, 8_000);
    assert_eq!(*after.last().unwrap(), Mode::Synergy, "recovered after the debounce");
    assert!(!rig.ecu.ecu.faults().is_active(Dtc::PlantE2e), "the DTC heals");
}

#[test]
fn a_burst_of_lost_frames_gives_a_timeout_then_recovery() {
    let (mut rig, sc) = rig(2);
    run_to(&mut rig, &sc, 5_000);
    // every frame lost for 200 ms: longer than three cycles of every input
    rig.ecu.can().set_config(FaultConfig { burst_ppm: 1_000_000, burst_len: 1, ..FaultConfig::default() });
    let during = run_to(&mut rig, &sc, 5_200);
    assert!(during.contains(&Mode::Safe), "{during:?}");
    assert!(rig.ecu.ecu.faults().is_active(Dtc::PlantTimeout));
    assert!(rig.ecu.ecu.faults().is_active(Dtc::DriverTimeout));
    rig.ecu.can().set_config(FaultConfig::default());
    let after = run_to(&mut rig, &sc, 8_000);
    assert_eq!(*after.last().unwrap(), Mode::Synergy);
}

#[test]
fn the_same_seed_gives_the_same_run() {
    let cfg = FaultConfig { drop_ppm: 20_000, bit_flip_ppm: 5_000, ..FaultConfig::default() };
    let trace = |seed| {
        let (mut rig, sc) = rig(seed);
        rig.ecu.can().set_config(cfg);
        let modes = run_to(&mut rig, &sc, 3_000);
        (modes, rig.ecu.can().stats(), rig.plant.node.plant.sample().vehicle_speed_kph)
    };
    let a = trace(7);
    assert_eq!(a, trace(7));
    assert_ne!(a.1, trace(8).1);
}

/// The ECU's frames on the bus in the ticks until `until_ms`, the
/// controller states it was told of, and its modes.
fn run_watching(rig: &mut FaultyRig, sc: &Scenario, until_ms: u64) -> (usize, Vec<ControllerState>, Vec<Mode>) {
    let (mut sent, mut states, mut modes) = (0, Vec::new(), Vec::new());
    while rig.time_ms() < until_ms {
        let i = DriverInputs::from_scenario(sc, rig.time_ms() as f64 / 1000.0);
        let frames = rig.tick(Some(&i)).unwrap();
        sent += frames.iter().filter(|f| ECU_IDS.contains(&f.raw_id())).count();
        states.push(rig.ecu.ecu.controller_state());
        modes.push(rig.ecu.ecu.mode());
    }
    (sent, states, modes)
}

const ECU_IDS: [u32; 3] = [EcuActuatorCommand::ID as u32, EcuStatus::ID as u32, EcuMgCommand::ID as u32];

#[test]
fn a_bus_that_fails_every_transmission_takes_the_ecu_bus_off_then_it_recovers() {
    // #32: ISO 11898-1's fault confinement in the rig's bus. Every attempt
    // the ECU makes fails for 300 ms (a shorted bus): its transmit error
    // counter climbs 8 an attempt past 255 within its first frame's retries
    let (mut rig, sc) = rig(3);
    run_to(&mut rig, &sc, 5_000);
    assert_eq!((rig.ecu.ecu.mode(), rig.ecu.ecu.controller_state()), (Mode::Synergy, ControllerState::ErrorActive));
    rig.ecu.can().set_config(FaultConfig { tx_error_ppm: 1_000_000, ..FaultConfig::default() });
    let (sent, states, modes) = run_watching(&mut rig, &sc, 5_300);
    assert_eq!(states.last(), Some(&ControllerState::BusOff), "{states:?}");
    // bus-off from the first tick's transmissions (the driver reads the
    // state at the next); it recovers after 128 frames (18 ticks) and,
    // the bus still failing, goes bus-off again at its first attempt (as
    // Linux's restart-ms cycles); nothing of the ECU's reaches the bus
    let off = states.iter().filter(|s| **s == ControllerState::BusOff).count();
    assert!(off >= states.len() - 3, "{states:?}");
    assert_eq!(sent, 0, "nothing of the ECU's on the bus while it is bus-off");
    let stats = rig.ecu.can().stats();
    assert!(stats.bus_offs >= 2, "{stats:?}");
    // the driver offers nothing while it knows: only the frames of the ticks
    // in which the controller went off (three frames a tick, 30 ticks)
    assert!(stats.tx_while_bus_off <= 3 * stats.bus_offs, "{stats:?}");
    assert!(stats.rx_while_bus_off >= 128, "{stats:?}");
    assert!(rig.ecu.ecu.faults().is_active(Dtc::CanBusOff));
    assert!(rig.ecu.ecu.mil_on());
    // it hears nothing either: its inputs time out and it goes safe; the
    // plant, without its commands, applies its safe defaults
    assert_eq!(*modes.last().unwrap(), Mode::Safe);
    assert!(rig.plant.node.safe_defaults, "the plant's timeout");
    // the bus heals: after 128 frames have gone by (each ends with 11
    // recessive bits) the controller is back, the ECU sends and returns
    rig.ecu.can().set_config(FaultConfig::default());
    let (sent, states, _) = run_watching(&mut rig, &sc, 5_500);
    let back = states.iter().position(|s| *s == ControllerState::ErrorActive).expect("recovered");
    assert!(back < 20, "recovered after {back} ticks: {states:?}");
    assert!(states[back..].iter().all(|s| *s == ControllerState::ErrorActive), "{states:?}");
    assert!(sent > 0);
    let (_, _, modes) = run_watching(&mut rig, &sc, 9_000);
    assert_eq!(*modes.last().unwrap(), Mode::Synergy, "recovered after the debounce");
    assert!(!rig.ecu.ecu.faults().is_active(Dtc::CanBusOff), "the DTC heals");
    assert!(!rig.plant.node.safe_defaults);
    assert!(rig.ecu.ecu.bus_off_count() >= 2);
}

#[test]
fn half_the_transmissions_failing_pass_through_error_passive_to_bus_off() {
    // each frame fails once on average (+8) and then goes through (-1): the
    // counter climbs some 7 a frame, through 128 (error-passive, still
    // sending) to above 255 (bus-off)
    let (mut rig, sc) = rig(4);
    run_to(&mut rig, &sc, 5_000);
    rig.ecu.can().set_config(FaultConfig { tx_error_ppm: 500_000, ..FaultConfig::default() });
    let (_, states, _) = run_watching(&mut rig, &sc, 5_300);
    let passive = states.iter().position(|s| *s == ControllerState::ErrorPassive).expect("error-passive");
    let off = states.iter().position(|s| *s == ControllerState::BusOff).expect("bus-off");
    assert!(passive < off, "{states:?}");
    assert!(!rig.ecu.ecu.faults().records.iter().any(|r| r.dtc == Dtc::CanBusOff && passive == off));
    assert!(rig.ecu.ecu.faults().is_active(Dtc::CanBusOff));
}

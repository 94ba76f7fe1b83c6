//! Bus faults in the closed loop, injected by the seeded `FaultInjector`
//! between the bus and the ECU (no hand-written byte flips): the ECU's
//! supervision must take the safe state with the right DTC while the fault
//! lasts, and return to the paper's mode once it ends.
use hev_ecu::Mode;
use hev_ecu::faults::Dtc;
use hev_plant::VehicleParams;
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

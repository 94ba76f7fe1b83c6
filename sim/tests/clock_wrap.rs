//! #32: the ECU's millisecond clock is a `u32`, which wraps after 49.7 days
//! of running. Every interval the controller measures (dwell, debounces,
//! timeouts, the schedule, the diagnostics' S3 and security delay) is a
//! wrapping difference, so its behaviour must not depend on where on the
//! clock's circle a run happens. Closed-loop runs of the same drive with the
//! ECU's clock starting at 0, at half its range, and 350 s before its wrap
//! must put the same frames on the bus, byte for byte.
use hev_ecu::Mode;
use hev_ecu::faults::Dtc;
use hev_plant::VehicleParams;
use hev_sim::bus::{BusFrame, FaultConfig, FaultInjector};
use hev_sim::closed_loop::Rig;
use hev_sim::cycle::Cycle;
use hev_sim::cycle_results::{self, Powertrain};
use hev_sim::driver_model::ScenarioDriver;

/// Every frame of the first `ms` of UDDS (stops, launches, every mode), the
/// ECU's clock starting at `uptime_ms`, every frame to the ECU lost from
/// `silent.0` to `silent.1` ms (its inputs time out, the safe state, a DTC,
/// recovery); the ECU's mode changes; whether it was in the safe state with
/// the plant's timeout DTC.
fn drive(uptime_ms: u64, ms: u64, silent: (u64, u64)) -> (Vec<(u64, BusFrame)>, u32, bool) {
    let params = VehicleParams::paper();
    let c = Cycle::load("udds").unwrap();
    let sc = cycle_results::scenario(&c, Powertrain::Hybrid, 55.0);
    let mut rig =
        Rig::with_ecu_bus(&params, sc.initial_soc_pct, |p| FaultInjector::new(p, FaultConfig::default(), 1)).unwrap();
    rig.ecu.set_uptime_ms(uptime_ms);
    let mut driver = ScenarioDriver::new(&sc, &params);
    let mut frames = Vec::new();
    let mut changes = 0;
    let mut mode = rig.ecu.ecu.mode();
    let mut timed_out = false;
    while rig.time_ms() < ms {
        let t = rig.time_ms();
        let lost = FaultConfig { burst_ppm: 1_000_000, burst_len: 1, ..FaultConfig::default() };
        rig.ecu.can().set_config(if (silent.0..silent.1).contains(&t) { lost } else { FaultConfig::default() });
        let inputs = driver.inputs(t as f64 / 1000.0, rig.plant.node.plant.vehicle_speed_mps());
        frames.extend(rig.tick(Some(&inputs)).unwrap().iter().map(|f| (t, *f)));
        timed_out |= rig.ecu.ecu.mode() == Mode::Safe && rig.ecu.ecu.faults().is_active(Dtc::PlantTimeout);
        if rig.ecu.ecu.mode() != mode {
            mode = rig.ecu.ecu.mode();
            changes += 1;
        }
    }
    (frames, changes, timed_out)
}

/// The first frame where two runs differ, with its time.
fn first_difference(a: &[(u64, BusFrame)], b: &[(u64, BusFrame)]) -> Option<((u64, BusFrame), (u64, BusFrame))> {
    match a.iter().zip(b).position(|(x, y)| x != y) {
        Some(i) => Some((a[i], b[i])),
        None => (a.len() != b.len()).then(|| (a[a.len().min(b.len()) - 1], b[a.len().min(b.len()) - 1])),
    }
}

#[test]
fn a_run_across_the_clocks_wrap_puts_the_same_frames_on_the_bus() {
    // 700 s of UDDS: 18 mode changes, stops and launches on both sides of
    // the wrap, which comes 350 s in; the ECU hears nothing from 10 ms before
    // it to 300 ms after (its input timeouts run out across the wrap)
    const RUN_MS: u64 = 700_000;
    let silent = (349_990, 350_300);
    let (booted, changes, timed_out) = drive(0, RUN_MS, silent);
    assert!(timed_out, "the silence timed the inputs out");
    assert!(changes >= 15, "the drive changes mode ({changes} times)");
    assert!(booted.len() > 600_000, "{} frames", booted.len());
    for uptime_ms in [1 << 31, (1 << 32) - 350_000] {
        let (run, _, _) = drive(uptime_ms, RUN_MS, silent);
        assert_eq!(first_difference(&booted, &run), None, "the ECU's clock started at {uptime_ms} ms");
    }
}

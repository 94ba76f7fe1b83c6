//! The 1 ms step against shorter ones along a real launch: the first 25 s
//! of UDDS closed loop (the engine cranked and the sun band applied while
//! the carrier coasts through zero), its actuators replayed open loop at
//! 1 ms and at 0.25 ms. The paper runs' step-halving checks compare settled
//! speeds only; a numerical chatter (a stiff friction law linearised by its
//! tangent flips the slip's sign every step) comes and goes within a run
//! and only shows step by step.
use hev_plant::model::{CARRIER, RING};
use hev_plant::{Actuators, Environment, Plant, VehicleParams};
use hev_sim::closed_loop::Rig;
use hev_sim::cycle::Cycle;
use hev_sim::cycle_results::{Powertrain, scenario};
use hev_sim::driver_model::ScenarioDriver;

/// The actuators and environment of each 10 ms tick of UDDS's first
/// `until_ms`, closed loop at the paper's 1 ms step.
fn udds_launch(p: &VehicleParams, until_ms: u64) -> Vec<(Actuators, Environment)> {
    let sc = scenario(&Cycle::built_in("udds").expect("built in"), Powertrain::Hybrid, 55.0);
    let mut rig = Rig::new(p, sc.initial_soc_pct).expect("rig");
    let mut driver = ScenarioDriver::new(&sc, p);
    let mut ticks = Vec::new();
    while rig.time_ms() < until_ms {
        let inputs = driver.inputs(rig.time_ms() as f64 / 1000.0, rig.plant.node.plant.vehicle_speed_mps());
        rig.tick(Some(&inputs)).expect("tick");
        // what the tick's steps applied (set before them, from the frames)
        ticks.push(rig.plant.node.applied());
    }
    ticks
}

/// Carrier and ring speeds after every 1 ms, with `substeps` steps a ms.
fn replay(p: &VehicleParams, ticks: &[(Actuators, Environment)], substeps: u32) -> Vec<[f64; 2]> {
    let mut q = p.clone();
    q.solver.substeps = substeps;
    let mut plant = Plant::new(q);
    let mut out = Vec::new();
    for (act, env) in ticks {
        for _ in 0..10 {
            plant.advance(act, env).expect("step");
            let v = plant.state().v;
            out.push([v[CARRIER], v[RING]]);
        }
    }
    out
}

#[test]
fn the_1_ms_step_follows_the_launch_as_a_quarter_of_it_does() {
    let p = VehicleParams::paper();
    let ticks = udds_launch(&p, 25_000);
    // the window holds the band engaging with the engine cranking
    assert!(ticks.iter().any(|(a, _)| a.sun_band_force_n > 500.0 && a.ignition_on), "no band engagement in the window");
    let (coarse, fine) = (replay(&p, &ticks, 1), replay(&p, &ticks, 4));
    let (mut worst, mut at_ms) = ([0.0f64; 2], [0usize; 2]);
    for (k, (c, f)) in coarse.iter().zip(&fine).enumerate() {
        for m in 0..2 {
            let d = (c[m] - f[m]).abs();
            if d > worst[m] {
                (worst[m], at_ms[m]) = (d, k + 1);
            }
        }
    }
    println!(
        "1 ms against 0.25 ms: carrier {:.4} rad/s at {} ms, ring {:.4} rad/s at {} ms",
        worst[0], at_ms[0], worst[1], at_ms[1]
    );
    // a first-order step's own error here is hundredths of a rad/s; the
    // chatter the tangent slope made was ±2 rad/s (±20 rpm at the turbine)
    assert!(worst[0] < 0.2 && worst[1] < 0.2, "carrier {worst:?} rad/s off at {at_ms:?} ms");
}

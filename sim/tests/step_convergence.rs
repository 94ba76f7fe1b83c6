//! The 1 ms step against shorter ones along real launches: the first 25 s
//! of UDDS closed loop (the engine cranked and the sun band applied while
//! the carrier coasts through zero) and engine drive's first 2 s (the sun
//! band stopping the sun), their actuators replayed open loop at 1 ms and
//! at 0.25 ms. The paper runs' step-halving checks compare settled speeds
//! only; a numerical chatter (a stiff friction law linearised by its
//! tangent flips the slip's sign every step) comes and goes within a run
//! and only shows step by step.
use hev_plant::model::{CARRIER, RING};
use hev_plant::{Actuators, Environment, Plant, VehicleParams};
use hev_sim::Scenario;
use hev_sim::closed_loop::Rig;
use hev_sim::driver_model::ScenarioDriver;

/// The actuators and environment of each 10 ms tick of the scenario
/// `name`'s first `until_ms`, closed loop at the paper's 1 ms step.
fn launch(p: &VehicleParams, name: &str, until_ms: u64) -> Vec<(Actuators, Environment)> {
    let sc = Scenario::load(name).expect("built in");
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

/// Carrier, ring and sun speeds after every 1 ms, with `substeps` steps a ms.
fn replay(p: &VehicleParams, ticks: &[(Actuators, Environment)], substeps: u32) -> Vec<[f64; 3]> {
    let mut q = p.clone();
    q.solver.substeps = substeps;
    let mut plant = Plant::new(q);
    let mut out = Vec::new();
    for (act, env) in ticks {
        for _ in 0..10 {
            plant.advance(act, env).expect("step");
            let v = plant.state().v;
            out.push([v[CARRIER], v[RING], plant.sun_speed_rad_s()]);
        }
    }
    out
}

/// The largest difference between the 1 ms and the 0.25 ms replay, per
/// speed, with the millisecond it is at.
fn worst_difference(p: &VehicleParams, ticks: &[(Actuators, Environment)]) -> ([f64; 3], [usize; 3]) {
    let (coarse, fine) = (replay(p, ticks, 1), replay(p, ticks, 4));
    let (mut worst, mut at_ms) = ([0.0f64; 3], [0usize; 3]);
    for (k, (c, f)) in coarse.iter().zip(&fine).enumerate() {
        for m in 0..3 {
            let d = (c[m] - f[m]).abs();
            if d > worst[m] {
                (worst[m], at_ms[m]) = (d, k + 1);
            }
        }
    }
    println!("1 ms against 0.25 ms: carrier, ring, sun {worst:.4?} rad/s at {at_ms:?} ms");
    (worst, at_ms)
}

#[test]
fn the_1_ms_step_follows_the_launch_as_a_quarter_of_it_does() {
    let p = VehicleParams::paper();
    let ticks = launch(&p, "udds", 25_000);
    // the window holds the band engaging with the engine cranking
    assert!(ticks.iter().any(|(a, _)| a.sun_band_force_n > 500.0 && a.ignition_on), "no band engagement in the window");
    let (worst, at_ms) = worst_difference(&p, &ticks);
    // a first-order step's own error here is hundredths of a rad/s; the
    // chatter the tangent slope made was ±2 rad/s (±20 rpm at the turbine)
    assert!(worst[0] < 0.2 && worst[1] < 0.2, "carrier, ring {worst:?} rad/s off at {at_ms:?} ms");
}

#[test]
fn the_1_ms_step_stops_the_sun_as_a_quarter_of_it_does() {
    let p = VehicleParams::paper();
    let ticks = launch(&p, "engine-drive", 2_000);
    assert!(ticks.iter().any(|(a, _)| a.sun_band_force_n > 500.0), "the sun band is not applied in the window");
    // the sun's lowest speed at 1 and at 0.25 ms: it comes to rest on the
    // band without turning back (0.0125 rad/s of creep at 1 ms); the
    // tangent slope's 1 ms step swung it through zero every other step
    // (4.4, 1.8, -0.8, 3.3, 0.5, -2.3, 2.1 rad/s at 262-268 ms)
    for substeps in [1, 4] {
        let sun = replay(&p, &ticks, substeps).into_iter().map(|v| v[2]);
        let (at_ms, lowest) = sun.enumerate().fold((0, f64::MAX), |a, (k, w)| if w < a.1 { (k + 1, w) } else { a });
        println!("{substeps} steps a ms: the sun's lowest speed {lowest:.4} rad/s at {at_ms} ms");
        assert!(lowest > -1e-3, "{substeps} steps a ms: the sun turned back, {lowest} rad/s at {at_ms} ms");
    }
}

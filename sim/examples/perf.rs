//! The figures `ci/perf` prints (#15), measured in one process:
//! - `perf steps N`: N plant steps (1 ms, Synergy, moving), nothing else,
//!   for callgrind to count (ci/perf takes the difference of two N);
//! - `perf udds S [STEP_MS]`: the first S seconds of the UDDS closed loop
//!   (plant step 1 ms, or STEP_MS), for callgrind to count (ci/perf takes
//!   the difference of two S);
//! - `perf times`: the plant step's time (best of 5 × 100,000 steps), the
//!   UDDS closed loop (best and slowest of 3; at the fast step best of 5)
//!   and the three paper runs closed loop, in real-time multiples.
use std::time::Instant;

use hev_plant::{Environment, Plant, VehicleParams};
use hev_sim::open_loop::PaperRun;
use hev_sim::{Scenario, closed_loop, step};

fn warm_plant(params: &VehicleParams) -> (Plant, hev_plant::Actuators, Environment) {
    let act = PaperRun::Synergy.actuators();
    let env = Environment::default();
    let mut plant = Plant::new(params.clone());
    for _ in 0..2000 {
        plant.advance(&act, &env).expect("the paper's synergy run steps");
    }
    (plant, act, env)
}

fn main() {
    let params = VehicleParams::paper();
    let mut args = std::env::args().skip(1);
    match args.next().as_deref() {
        Some("steps") => {
            let n: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(10_000);
            let (mut plant, act, env) = warm_plant(&params);
            for _ in 0..n {
                plant.advance(std::hint::black_box(&act), &env).expect("steps");
            }
            println!("{}", plant.state().v[0]);
        }
        Some("udds") => {
            let mut udds = Scenario::load("udds").expect("built in");
            udds.duration_s = args.next().and_then(|a| a.parse().ok()).unwrap_or(60.0);
            let step_ms = args.next().and_then(|a| a.parse().ok()).unwrap_or(step::REFERENCE_STEP_MS);
            let params = step::with_step_ms(&params, step_ms).expect("a validated step");
            let r = closed_loop::run(&udds, &params, None, false).expect("UDDS runs");
            println!("{}", r.frames);
        }
        Some("times") => {
            let (mut plant, act, env) = warm_plant(&params);
            let mut best = f64::MAX;
            for _ in 0..5 {
                let t = Instant::now();
                for _ in 0..100_000 {
                    plant.advance(std::hint::black_box(&act), &env).expect("steps");
                }
                best = best.min(t.elapsed().as_secs_f64() / 100_000.0);
            }
            println!("plant_step_us {:.3}", best * 1e6);
            // best of three, and the slowest (the machine's noise)
            let udds = Scenario::load("udds").expect("built in");
            let (mut best, mut worst, mut frames) = (f64::MAX, 0.0f64, 0);
            for _ in 0..3 {
                let t = Instant::now();
                let r = closed_loop::run(&udds, &params, None, false).expect("UDDS runs");
                let s = t.elapsed().as_secs_f64();
                (best, worst, frames) = (best.min(s), worst.max(s), r.frames);
            }
            println!(
                "udds_closed_loop_s {best:.3} udds_closed_loop_slowest_s {worst:.3} x_real_time {:.0} frames {frames}",
                udds.duration_s / best
            );
            // the fast step (#33): the same loop, a plant step of 10 ms
            let fast = step::with_step_ms(&params, step::FAST_STEP_MS).expect("validated");
            let (mut best, mut fuel) = (f64::MAX, 0.0);
            for _ in 0..5 {
                let t = Instant::now();
                let r = closed_loop::run(&udds, &fast, None, false).expect("UDDS runs");
                best = best.min(t.elapsed().as_secs_f64());
                fuel = r.result.plant.state().fuel_used_g;
            }
            println!(
                "udds_fast_closed_loop_s {best:.4} udds_fast_x_real_time {:.0} udds_fast_fuel_g {fuel:.3}",
                udds.duration_s / best
            );
            let mut sim_s = 0.0;
            let t = Instant::now();
            for (name, _) in hev_sim::scenario::BUILT_IN {
                let sc = Scenario::load(name).expect("built in");
                closed_loop::run(&sc, &params, None, false).expect("paper run");
                sim_s += sc.duration_s;
            }
            println!("paper_runs_closed_loop_x_real_time {:.0}", sim_s / t.elapsed().as_secs_f64());
        }
        _ => {
            eprintln!("usage: perf steps N | perf udds S [STEP_MS] | perf times");
            std::process::exit(2);
        }
    }
}

//! Any text as a vehicle file, and any lines as `--set key=value`
//! overrides of the paper's vehicle: an error naming the key, or a vehicle
//! whose plant steps (or refuses a step) without a panic.
#![no_main]
use std::path::Path;
use std::sync::OnceLock;

use hev_plant::{Actuators, Environment, MgSwitch, Plant, VehicleParams};
use libfuzzer_sys::fuzz_target;

fn exercise(p: VehicleParams) {
    let mut plant = Plant::new(p);
    let act = Actuators { throttle_pct: 30.0, mg_switch: MgSwitch::Reverse, ..Actuators::SAFE };
    for _ in 0..20 {
        if plant.advance(&act, &Environment::default()).is_err() {
            break;
        }
        assert!(plant.state().is_finite());
    }
}

fuzz_target!(|text: &str| {
    if let Ok(p) = VehicleParams::from_toml_str(text, Path::new("fuzz.toml")) {
        exercise(p);
    }
    let sets: Vec<String> = text.lines().take(8).map(str::to_string).collect();
    static PAPER: OnceLock<VehicleParams> = OnceLock::new();
    if let Ok(p) = PAPER.get_or_init(VehicleParams::paper).with_overrides(&sets, Path::new("fuzz")) {
        exercise(p);
    }
});

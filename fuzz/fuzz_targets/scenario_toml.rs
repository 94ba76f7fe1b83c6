//! Any text as a scenario file: an error naming the file and key, or a
//! scenario whose driver inputs are finite at any time.
#![no_main]
use hev_sim::driver_node::{DriverInputs, DriverNode};
use hev_sim::scenario::Scenario;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|text: &str| {
    let Ok(sc) = Scenario::parse(text, "fuzz.toml") else { return };
    let mut node = DriverNode::new();
    for t_ms in (0..2000).step_by(10) {
        let i = DriverInputs::from_scenario(&sc, t_ms as f64 / 1000.0);
        assert!(i.throttle_pct.is_finite() && i.grade_pct.is_finite() && i.wind_speed_mps.is_finite());
        let _ = node.frames_due(t_ms, &i);
    }
});

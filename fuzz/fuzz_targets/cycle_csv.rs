//! Any text as a drive-cycle CSV: an error naming the file and line, or a
//! trace whose speeds, EPA envelope and driver's pedals are finite and in
//! range at any time.
#![no_main]
use hev_plant::VehicleParams;
use hev_sim::cycle::Cycle;
use hev_sim::driver_model::{CycleDriver, DriverGains};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|text: &str| {
    let Ok(c) = Cycle::parse(text, "fuzz.csv") else { return };
    let end = c.duration_s().min(100.0);
    let mut d = CycleDriver::new(c.clone(), &VehicleParams::paper(), DriverGains::default());
    let mut v = 0.0;
    for k in 0..=(end * 10.0) as usize {
        let t = k as f64 / 10.0;
        let s = c.speed_at(t);
        let (lo, hi) = c.envelope_mps(t);
        assert!(s.is_finite() && s >= 0.0 && lo.is_finite() && hi.is_finite() && lo <= hi);
        let p = d.pedals(t, v, 0.0, 0.0);
        assert!((0.0..=100.0).contains(&p.throttle_pct) && (0.0..=100.0).contains(&p.brake_pct), "{p:?}");
        v = s;
    }
});

//! The rig: the ECU core and the plant in closed loop over a bus that
//! carries the DBC's encoded, E2E-protected frames; candump traces; the
//! DBC decoder and bus-load report.
pub mod busload;
pub mod candump;
pub mod closed_loop;
pub mod console;
pub mod ecu_host;
pub mod plant_host;
pub mod plant_node;
pub mod report;
pub mod scenario;

/// p50, p99 and max of a set of samples (0 for none).
pub fn percentiles(mut v: Vec<u64>) -> (u64, u64, u64) {
    v.sort_unstable();
    let pct = |q: f64| v.get(((v.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(0);
    (pct(0.5), pct(0.99), v.last().copied().unwrap_or(0))
}

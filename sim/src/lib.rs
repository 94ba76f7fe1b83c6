//! The HEV rig's nodes and the in-process bus they run on. Every node runs
//! over [`embedded_can::nb::Can`]:
//! - the ECU: `hev_ecu::driver::EcuDriver` (the firmware's own driver);
//! - the plant: [`plant_node::PlantDriver`] over [`plant_node::PlantNode`];
//! - the DRIVER: [`driver_node::DriverNode`], fed by a [`scenario`] or the console.
//!
//! [`bus`] has the in-process [`bus::Loopback`] for N nodes and the seeded
//! [`bus::FaultInjector`]; [`closed_loop`] puts ECU, plant and driver on one
//! loopback bus; [`open_loop`] runs the paper's three runs with Table 1's
//! settings applied directly. Depends only on protocol, ecu and plant: the
//! SocketCAN side is `hev-host`.
pub mod bus;
pub mod candump;
pub mod closed_loop;
pub mod cycle;
pub mod cycle_results;
pub mod diag_tester;
pub mod drivability;
pub mod driver_model;
pub mod driver_node;
pub mod histogram;
pub mod keys;
pub mod live;
pub mod open_loop;
pub mod pacing;
pub mod plant_node;
pub mod results;
pub mod scenario;
pub mod step;
pub mod trace;
pub mod uds_client;

pub use scenario::{Scenario, ScenarioError};

/// What a simulation refuses.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The plant's step does not divide the ECU's 10 ms task.
    #[error("closed loop needs a plant step that divides 10 ms; solver.step_s is {step_s}")]
    Step {
        /// The vehicle file's step.
        step_s: f64,
    },
    /// A plant step that is not held to the reference's answers.
    #[error(
        "plant step {step_ms} ms: not one of the validated steps (1, 2, 5, 10 ms), which divide the ECU's 10 ms \
         task and hold the 1 ms reference's figures (docs/speed.md)"
    )]
    StepNotValidated {
        /// The step asked for.
        step_ms: u64,
    },
    /// The step given twice, as `--step-ms` and as an override.
    #[error("plant step given twice: --step-ms {step_ms} and --set solver.step_s=...; give one")]
    StepTwice {
        /// The step asked for.
        step_ms: u64,
    },
    /// The plant refused a step.
    #[error("plant at {t_ms} ms: {source}")]
    Plant {
        /// Simulated time.
        t_ms: u64,
        /// Why.
        source: hev_plant::StepError,
    },
    /// The trace could not be written.
    #[error("trace: {0}")]
    Trace(#[source] std::io::Error),
    /// A scenario did not load.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The ECU's records could not be stored.
    #[error("the ECU's records: {0}")]
    Records(String),
    /// A cycle's figures were asked of a scenario without a cycle.
    #[error("{scenario}: not a drive cycle (no `cycle` to follow)")]
    NoCycle {
        /// The scenario.
        scenario: String,
    },
}

/// An in-process bus node that simulates (a console's view of the rig)
/// reports the simulation's errors as a bus error.
impl embedded_can::Error for SimError {
    fn kind(&self) -> embedded_can::ErrorKind {
        embedded_can::ErrorKind::Other
    }
}

/// Mean and standard deviation (population) of a set of samples; zeros for
/// none. The bus monitor's and the trace report's period and jitter.
pub fn mean_and_sd(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    (mean, (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt())
}

/// p50, p99 and max of a set of samples (0 for none).
pub fn percentiles(mut v: Vec<u64>) -> (u64, u64, u64) {
    v.sort_unstable();
    let pct = |q: f64| v.get(((v.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(0);
    (pct(0.5), pct(0.99), v.last().copied().unwrap_or(0))
}

#[cfg(test)]
mod stats_tests {
    #[test]
    fn mean_and_sd_of_periods() {
        assert_eq!(super::mean_and_sd(&[]), (0.0, 0.0));
        assert_eq!(super::mean_and_sd(&[10.0, 10.0]), (10.0, 0.0));
        let (m, sd) = super::mean_and_sd(&[8.0, 12.0]);
        assert_eq!((m, sd), (10.0, 2.0));
    }
}

//! The HEV plant of Ali et al., "Modeling and Simulation of Hybrid Electric
//! Vehicles": engine (Fig. 3) with idle governor and fuel-cut limiter,
//! torque converter (Fig. 4), DC motor-generator (eq. 1), battery (eq. 2),
//! planetary power split device (eq. 7) with two brake bands (eq. 8),
//! propeller shaft, final drive, wheels (eq. 10), tyres (eq. 11) and the
//! vehicle body (eq. 9).
//!
//! The physics core ([`model`], [`params`], [`table`]) is `no_std`; loading
//! vehicle files, the open-loop runs and CSV output ([`load`], [`runs`])
//! need the `std` feature.
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod model;
pub mod params;
pub mod table;
pub mod units;

#[cfg(feature = "std")]
pub mod audit;
#[cfg(feature = "std")]
pub mod checks;
#[cfg(feature = "std")]
pub mod load;
#[cfg(feature = "std")]
pub mod runs;

pub use model::{Actuators, EnergyAccounts, Environment, MgSwitch, Plant, Sample, StepError};
pub use params::VehicleParams;

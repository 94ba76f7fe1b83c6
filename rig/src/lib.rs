//! The rig: the ECU core and the plant in closed loop over a bus that
//! carries the DBC's encoded, E2E-protected frames; candump traces; the
//! DBC decoder and bus-load report.
pub mod busload;
pub mod candump;
pub mod closed_loop;
pub mod ecu_host;
pub mod plant_host;
pub mod plant_node;
pub mod scenario;

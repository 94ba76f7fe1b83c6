//! The battery, eq. (2): open-circuit voltage over the state of charge.
use super::Plant;

impl Plant {
    /// Battery open-circuit voltage, eq. (2).
    pub fn open_circuit_voltage_v(&self, soc: f64) -> f64 {
        let b = &self.params.battery;
        let q = 1.0 - soc.clamp(0.0, 1.0);
        b.nominal_voltage_v * (1.0 - b.alpha * q / (1.0 - b.beta * q))
    }
}

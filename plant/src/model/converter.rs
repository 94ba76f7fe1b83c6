//! The torque converter (Fig. 4): pump torque on the engine, turbine torque
//! on the PSD's carrier, from the capacity and torque-ratio curves.
use super::system::{System, Vec6};
use super::{CARRIER, ENGINE, Plant};
use crate::table::Located;

/// The converter's contribution to a step: forces on (engine, carrier) and
/// their 2×2 Jacobian by forward differences.
pub(super) struct ConverterTerm {
    f0: [f64; 2],
    jac: [[f64; 2]; 2],
}

const IDX: [usize; 2] = [ENGINE, CARRIER];

impl ConverterTerm {
    /// Adds its forces and stiffness to the system.
    pub fn add_to(&self, sys: &mut System) {
        sys.q[ENGINE] += self.f0[0];
        sys.q[CARRIER] += self.f0[1];
        for (r, &ri) in IDX.iter().enumerate() {
            for (c, &ci) in IDX.iter().enumerate() {
                sys.jac[ri][ci] += self.jac[r][c];
            }
        }
    }

    /// The energy the converter turned into heat over the step.
    pub fn loss_j(&self, dv: &Vec6, vm: &Vec6, dt_s: f64) -> f64 {
        let j = &self.jac;
        let applied = [
            self.f0[0] + j[0][0] * dv[ENGINE] + j[0][1] * dv[CARRIER],
            self.f0[1] + j[1][0] * dv[ENGINE] + j[1][1] * dv[CARRIER],
        ];
        -(applied[0] * vm[ENGINE] + applied[1] * vm[CARRIER]) * dt_s
    }
}

impl Plant {
    /// Converter pump and turbine torques (Fig. 4).
    pub fn converter_torques_nm(&self, pump_rad_s: f64, turbine_rad_s: f64) -> (f64, f64) {
        let t = &self.params.torque_converter;
        let floor = t.pump_speed_floor_rad_s;
        let sr = turbine_rad_s / pump_rad_s.max(floor);
        let at = Located::near(&t.speed_ratio, sr, &self.hints.converter_ratio);
        let c = at.value(&t.capacity_nm_s2_per_rad2);
        let tr = at.value(&t.torque_ratio);
        let pump = c * pump_rad_s * libm::fabs(pump_rad_s);
        (pump, tr * pump)
    }

    /// The converter's term at the step's start.
    pub(super) fn converter_term(&self, v: &Vec6) -> ConverterTerm {
        let (tp, tt) = self.converter_torques_nm(v[ENGINE], v[CARRIER]);
        let hc = self.params.solver.converter_slope_step_rad_s;
        let (tp_e, tt_e) = self.converter_torques_nm(v[ENGINE] + hc, v[CARRIER]);
        let (tp_c, tt_c) = self.converter_torques_nm(v[ENGINE], v[CARRIER] + hc);
        ConverterTerm {
            f0: [-tp, tt],
            jac: [[-(tp_e - tp) / hc, -(tp_c - tp) / hc], [(tt_e - tt) / hc, (tt_c - tt) / hc]],
        }
    }
}

//! The torque converter (Fig. 4): pump torque on the engine, turbine torque
//! on the PSD's carrier, from the capacity and torque-ratio curves.
use super::system::{System, Vec6};
use super::{CARRIER, ENGINE, Plant};
use crate::table::Located;

/// The converter's contribution to a step: forces on (engine, carrier) and
/// their 2×2 Jacobian.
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

    /// The torques applied over the step (at the solved Δv): on the engine
    /// and on the carrier.
    pub fn applied(&self, dv: &Vec6) -> [f64; 2] {
        let j = &self.jac;
        [
            self.f0[0] + j[0][0] * dv[ENGINE] + j[0][1] * dv[CARRIER],
            self.f0[1] + j[1][0] * dv[ENGINE] + j[1][1] * dv[CARRIER],
        ]
    }

    /// The energy the converter turned into heat over the step.
    pub fn loss_j(&self, dv: &Vec6, vm: &Vec6, dt_s: f64) -> f64 {
        let applied = self.applied(dv);
        -(applied[0] * vm[ENGINE] + applied[1] * vm[CARRIER]) * dt_s
    }
}

impl Plant {
    /// Converter pump and turbine torques (Fig. 4).
    pub fn converter_torques_nm(&self, pump_rad_s: f64, turbine_rad_s: f64) -> (f64, f64) {
        let t = self.converter_term_at(pump_rad_s, turbine_rad_s);
        (-t.f0[0], t.f0[1])
    }

    /// The converter's term at the step's start.
    pub(super) fn converter_term(&self, v: &Vec6) -> ConverterTerm {
        self.converter_term_at(v[ENGINE], v[CARRIER])
    }

    /// Pump torque `C(SR) ω_p |ω_p|` and turbine torque `TR(SR)` times it
    /// (Fig. 4), SR = ω_t / max(ω_p, floor), with their derivatives by both
    /// speeds: the curves' segment slopes through SR, and the pump speed's
    /// square.
    fn converter_term_at(&self, pump_rad_s: f64, turbine_rad_s: f64) -> ConverterTerm {
        let t = &self.params.torque_converter;
        let floored = pump_rad_s.max(t.pump_speed_floor_rad_s);
        let sr = turbine_rad_s / floored;
        // ∂SR/∂ω_p (zero below the floor, where SR is against the floor) and ∂SR/∂ω_t
        let dsr_dp = if pump_rad_s > t.pump_speed_floor_rad_s { -sr / pump_rad_s } else { 0.0 };
        let dsr_dt = 1.0 / floored;
        let at = Located::near(&t.speed_ratio, sr, &self.hints.converter_ratio);
        let (c, dc) = (at.value(&t.capacity_nm_s2_per_rad2), at.slope(&t.speed_ratio, &t.capacity_nm_s2_per_rad2));
        let (tr, dtr) = (at.value(&t.torque_ratio), at.slope(&t.speed_ratio, &t.torque_ratio));
        let square = pump_rad_s * libm::fabs(pump_rad_s);
        let pump = c * square;
        let dpump = [dc * dsr_dp * square + c * 2.0 * libm::fabs(pump_rad_s), dc * dsr_dt * square];
        let dturbine = [dtr * dsr_dp * pump + tr * dpump[0], dtr * dsr_dt * pump + tr * dpump[1]];
        ConverterTerm { f0: [-pump, tr * pump], jac: [[-dpump[0], -dpump[1]], dturbine] }
    }
}

#[cfg(test)]
mod tests {
    use crate::{Plant, VehicleParams};

    /// The converter's Jacobian is the derivative of its torques: each entry
    /// agrees with a one-sided difference in that speed (from below, or from
    /// above where a speed ratio sits on a breakpoint, or between the two),
    /// over drive, stall, coupling, overrun, a pump below its speed floor
    /// and either sign of each speed.
    #[test]
    fn the_converter_jacobian_is_its_torques_derivative() {
        let plant = Plant::new(VehicleParams::paper());
        let speeds: Vec<f64> =
            (0..=60).map(|k| -150.0 + 450.0 * f64::from(k) / 60.0).chain([0.0, 2.0, 4.9, 5.1]).collect();
        let h = 1e-6;
        let mut n = 0;
        for &p in &speeds {
            for &t in &speeds {
                let at = |p: f64, t: f64| {
                    let (pump, turbine) = plant.converter_torques_nm(p, t);
                    [-pump, turbine]
                };
                let jac = plant.converter_term_at(p, t).jac;
                for (c, (dp, dt)) in [(h, 0.0), (0.0, h)].into_iter().enumerate() {
                    for (r, row) in jac.iter().enumerate() {
                        let s = row[c];
                        let below = (at(p, t)[r] - at(p - dp, t - dt)[r]) / h;
                        let above = (at(p + dp, t + dt)[r] - at(p, t)[r]) / h;
                        let near = |fd: f64| (s - fd).abs() <= 1e-4 * (1.0 + s.abs());
                        assert!(
                            near(below) || near(above) || (below.min(above) <= s && s <= below.max(above)),
                            "pump {p}, turbine {t} rad/s: d{r}/d{c} = {s}, differences {below} (below), {above} (above)"
                        );
                        n += 1;
                    }
                }
            }
        }
        assert_eq!(n, 4 * speeds.len() * speeds.len());
    }
}

//! The DC motor-generator, eq. (1), on the sun, with its switch (grounded,
//! or on the battery with either polarity) and the pack's own contactor at
//! the SOC limits. Integrated by the midpoint rule, so the machine's
//! balance V_oc·I_b = I²R + T·ω + γω² holds over every step.
use super::system::{Lin, Vec6};
use super::{EnergyAccounts, MgSwitch, Plant};

/// The machine's contribution to a step.
pub(super) struct MgTerm {
    /// Torque on the sun (weight ½: midpoint rule).
    pub lin: Lin,
    /// +1 forward, −1 reverse, 0 grounded.
    pub polarity: f64,
    /// Armature current at the step's start, and its slope in ω_s.
    i_arm0: f64,
    di_dw: f64,
    w_sun: f64,
    /// Open-circuit voltage of the pack, eq. (2), at the step's start.
    pub v_oc: f64,
}

/// Currents over a step (at the midpoint).
#[derive(Clone, Copy)]
pub(super) struct MgCurrents {
    /// Armature current.
    pub armature_a: f64,
    /// Battery current, positive discharging.
    pub battery_a: f64,
}

impl MgTerm {
    /// The currents at the midpoint sun speed.
    pub fn currents(&self, w_sun_mid: f64) -> MgCurrents {
        let i_arm = self.i_arm0 + self.di_dw * (w_sun_mid - self.w_sun);
        MgCurrents { armature_a: i_arm, battery_a: self.polarity * i_arm }
    }
}

impl Plant {
    /// The MG's term at the step's start: I_arm = (polarity·V_oc − k ω)/R;
    /// the battery supplies I_b = polarity·I_arm.
    pub(super) fn mg_term(&self, switch: MgSwitch, soc: f64, v: &Vec6) -> MgTerm {
        let p = &self.params;
        let mg = &p.motor_generator;
        let v_oc = self.open_circuit_voltage_v(soc);
        let r_b = p.battery.series_resistance_ohm;
        let (polarity, r_loop) = match switch {
            MgSwitch::Grounded => (0.0, mg.armature_resistance_ohm),
            MgSwitch::Forward => (1.0, mg.armature_resistance_ohm + r_b),
            MgSwitch::Reverse => (-1.0, mg.armature_resistance_ohm + r_b),
        };
        let k = mg.torque_constant_nm_per_a;
        let g_sun = self.g_sun();
        let w_sun = g_sun.dot(v);
        let mut i_arm0 = (polarity * v_oc - k * w_sun) / r_loop;
        let mut di_dw = -k / r_loop;
        let i_b0 = polarity * i_arm0;
        let soc_pct = soc * 100.0;
        let contactor_open = polarity != 0.0
            && ((i_b0 > 0.0 && soc_pct <= p.battery.min_soc_pct) || (i_b0 < 0.0 && soc_pct >= p.battery.max_soc_pct));
        if contactor_open {
            // The pack's own protection opens the circuit.
            i_arm0 = 0.0;
            di_dw = 0.0;
        }
        let lin =
            Lin { g: g_sun, f0: k * i_arm0 - mg.damping_nm_s_per_rad * w_sun, df: k * di_dw - mg.damping_nm_s_per_rad };
        MgTerm { lin, polarity, i_arm0, di_dw, w_sun, v_oc }
    }

    /// Books where the battery's energy went: chemical energy drawn, armature
    /// and pack resistance heat, the machine's damping. With k_t = k_v its
    /// mechanical power is accounted for by these.
    pub(super) fn book_mg(&self, e: &mut EnergyAccounts, t: &MgTerm, i: MgCurrents, w_sun_mid: f64, dt_s: f64) {
        let p = &self.params;
        let mg = &p.motor_generator;
        e.battery_chemical_j += t.v_oc * i.battery_a * dt_s;
        e.armature_loss_j += i.armature_a * i.armature_a * mg.armature_resistance_ohm * dt_s;
        if t.polarity != 0.0 {
            e.battery_resistance_loss_j += i.battery_a * i.battery_a * p.battery.series_resistance_ohm * dt_s;
        }
        e.damping_loss_j += mg.damping_nm_s_per_rad * w_sun_mid * w_sun_mid * dt_s;
    }
}

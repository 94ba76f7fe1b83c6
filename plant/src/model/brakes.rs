//! Friction service brakes at the wheels, worked by the driver's pedal
//! through the hydraulics (a first-order lag), with eq. (8)'s friction
//! shape: T = T_applied · tanh(k ω / ω_th), opposing the wheel's rotation.
//! The ECU may take part of the pedal's demand by regeneration: the brake
//! system then applies only the rest (`Actuators::regen_brake_torque_nm`).
use super::friction::friction;
use super::lag::lag;
use super::system::{Dir, Lin, Vec6};
use super::{FRONT, Plant, REAR, State};
use crate::model::Actuators;

/// The service brakes' contributions to a step.
pub(super) struct BrakeTerms {
    pub rear: Lin,
    pub front: Lin,
}

impl Plant {
    /// The friction torque the hydraulics are asked for: the pedal's demand
    /// less what the ECU says it takes by regeneration, never below zero.
    pub(super) fn service_brake_demand_nm(&self, act: &Actuators) -> f64 {
        let b = &self.params.service_brakes;
        let pedal = if act.brake_pedal_pct.is_finite() { act.brake_pedal_pct.clamp(0.0, 100.0) } else { 0.0 };
        let regen = if act.regen_brake_torque_nm.is_finite() { act.regen_brake_torque_nm.max(0.0) } else { 0.0 };
        (pedal / 100.0 * b.max_torque_nm - regen).max(0.0)
    }

    /// The applied brake torque after the hydraulic lag (`factor` = 1 −
    /// e^{−dt/τ}), into `next`.
    pub(super) fn lag_service_brakes(&self, next: &mut State, s0: &State, act: &Actuators, factor: f64) {
        let want = self.service_brake_demand_nm(act);
        next.service_brake_torque_nm = lag(s0.service_brake_torque_nm, want, factor);
    }

    /// Friction at the rear and front wheels for the applied torque in `next`.
    pub(super) fn brake_terms(&self, next: &State, v: &Vec6) -> BrakeTerms {
        let b = &self.params.service_brakes;
        let sharpness = self.d.friction_sharpness_s_per_rad[3];
        let axle = |i: usize, share: f64| {
            // the bands' friction law and its secant slope (gain 1: the torque is given)
            let (f0, df) = friction(next.service_brake_torque_nm * share, 1.0, v[i], sharpness);
            Lin { g: Dir::unit(i), f0, df }
        };
        BrakeTerms { rear: axle(REAR, 1.0 - b.front_share), front: axle(FRONT, b.front_share) }
    }
}

//! The engine (Fig. 3): torque map with idle governor and fuel-cut
//! limiter, fuel flow from the BSFC map, the ignition and the starter.
use super::system::{Dir, Lin, Vec6};
use super::{Actuators, ENGINE, Plant, State};
use crate::table::interp2_near;
use crate::units::rad_s_to_rpm;

/// The engine's contribution to a step.
pub(super) struct EngineTerm {
    /// Brake torque on the crankshaft, with its slope (implicit).
    pub lin: Lin,
    /// Brake torque at the step's start.
    pub torque_nm: f64,
    /// Throttle after the idle governor.
    pub throttle_pct: f64,
}

/// The idle governor at one pedal position.
struct Governor {
    /// The pedal, clamped to 0..100 %.
    pedal_pct: f64,
    /// The speed it holds the engine at.
    set_rpm: f64,
    /// The most throttle it may open.
    max_throttle_pct: f64,
}

impl Plant {
    /// The ignition and the starter: switched on with the engine below the
    /// starter's cut-out speed, the starter cranks until it gets there;
    /// switched off, neither fuel nor spark.
    pub(super) fn ignition(&self, next: &mut State, s0: &State, act: &Actuators) {
        let cutout = self.params.engine.starter_cutout_rpm;
        let rpm = rad_s_to_rpm(s0.v[ENGINE]);
        next.ignition_on = act.ignition_on;
        next.cranking = act.ignition_on && rpm < cutout && (s0.cranking || !s0.ignition_on);
    }

    /// Engine brake torque at a speed and pedal: map (Fig. 3), idle governor,
    /// fuel-cut limiter. Returns (torque, effective throttle).
    pub fn engine_torque_nm(&self, speed_rad_s: f64, pedal_pct: f64) -> (f64, f64) {
        self.engine_torque_with_nm(speed_rad_s, pedal_pct, true, false)
    }

    /// As [`Plant::engine_torque_nm`], with the ignition off (friction only:
    /// the closed-throttle curve, no governor) or the starter cranking (its
    /// torque added below its cut-out speed).
    pub fn engine_torque_with_nm(
        &self,
        speed_rad_s: f64,
        pedal_pct: f64,
        ignition: bool,
        cranking: bool,
    ) -> (f64, f64) {
        let e = &self.params.engine;
        let rpm = rad_s_to_rpm(speed_rad_s);
        if !ignition {
            // Neither fuel nor spark: the friction the map was built with
            // (plant/tools/engine_map.py), faded in over the first
            // 10 rad/s so that the engine comes to rest smoothly.
            let t = if speed_rad_s < 0.0 {
                -self.params.solver.stopped_engine_damping_nm_s_per_rad * speed_rad_s
            } else {
                -(e.friction_torque_nm + e.friction_torque_per_rpm_nm * rpm) * libm::tanh(speed_rad_s / 10.0)
            };
            return (t, 0.0);
        }
        self.fired_torque_nm(&self.governor(pedal_pct), speed_rad_s, cranking)
    }

    /// The idle governor's set point and authority at a pedal (over the idle
    /// range of the pedal): they depend on the pedal alone, so a step works
    /// them out once for its three evaluations of the engine.
    fn governor(&self, pedal_pct: f64) -> Governor {
        let e = &self.params.engine;
        let pedal = pedal_pct.clamp(0.0, 100.0);
        let range = e.idle_range_throttle_pct;
        let (set_rpm, authority) = if range > 0.0 {
            let frac = (pedal / range).min(1.0);
            let set = e.idle_speed_rpm + (e.idle_range_limit_rpm - e.idle_speed_rpm) * frac;
            let auth = (1.0 - (pedal - range).max(0.0) / range).clamp(0.0, 1.0);
            (set, auth)
        } else {
            (e.idle_speed_rpm, 1.0)
        };
        Governor { pedal_pct: pedal, set_rpm, max_throttle_pct: e.governor_max_throttle_pct * authority }
    }

    /// Torque with the ignition on, at a speed, under a pedal's governor:
    /// map (Fig. 3), fuel-cut limiter, starter. Returns (torque, effective
    /// throttle).
    fn fired_torque_nm(&self, g: &Governor, speed_rad_s: f64, cranking: bool) -> (f64, f64) {
        let e = &self.params.engine;
        let rpm = rad_s_to_rpm(speed_rad_s);
        let gov = (e.governor_gain_pct_per_rpm * (g.set_rpm - rpm)).clamp(0.0, g.max_throttle_pct);
        let throttle = g.pedal_pct.max(gov).min(100.0);
        let hint = (&self.hints.engine_speed, &self.hints.engine_throttle);
        let mut torque =
            interp2_near(&e.speed_axis_rpm, &e.throttle_axis_pct, &e.torque_map_nm, rpm.max(0.0), throttle, hint);
        // Fuel-cut limiter: ramp to the closed-throttle curve above max speed.
        let over = ((rpm - e.max_speed_rpm) / e.fuel_cut_band_rpm).clamp(0.0, 1.0);
        if over > 0.0 {
            let closed = interp2_near(&e.speed_axis_rpm, &e.throttle_axis_pct, &e.torque_map_nm, rpm, 0.0, hint);
            torque += over * (closed - torque);
        }
        if cranking && rpm < e.starter_cutout_rpm {
            torque += e.starter_torque_nm;
        }
        if speed_rad_s < 0.0 {
            // A stopped engine does not run backwards: strong friction.
            torque = -self.params.solver.stopped_engine_damping_nm_s_per_rad * speed_rad_s;
        }
        (torque, throttle)
    }

    /// Fuel flow at a speed and brake torque, from the BSFC map. Below the
    /// map's lowest torque the flow follows the Willans line down to zero at
    /// the friction torque; no fuel at zero pedal above idle (fuel cut on
    /// overrun) and none at the limiter.
    pub fn fuel_rate_g_per_s(&self, speed_rad_s: f64, torque_nm: f64, throttle_pct: f64) -> f64 {
        let e = &self.params.engine;
        if speed_rad_s <= 0.0 {
            return 0.0;
        }
        let rpm = rad_s_to_rpm(speed_rad_s);
        if rpm >= e.max_speed_rpm + e.fuel_cut_band_rpm || throttle_pct <= 0.0 {
            return 0.0;
        }
        let t_min = e.bsfc_torque_axis_nm[0];
        let flow = |t: f64| {
            let hint = (&self.hints.bsfc_speed, &self.hints.bsfc_torque);
            interp2_near(&e.bsfc_speed_axis_rpm, &e.bsfc_torque_axis_nm, &e.bsfc_map_g_per_kwh, rpm, t, hint)
                * t
                * speed_rad_s
                / 3.6e6
        };
        if torque_nm >= t_min {
            flow(torque_nm)
        } else {
            // Friction torque at this speed: where the closed-throttle map is.
            let hint = (&self.hints.engine_speed, &self.hints.engine_throttle);
            let friction = -interp2_near(&e.speed_axis_rpm, &e.throttle_axis_pct, &e.torque_map_nm, rpm, 0.0, hint);
            let friction = friction.max(0.1);
            flow(t_min) * ((torque_nm + friction) / (t_min + friction)).max(0.0)
        }
    }

    /// The engine's term: torque at the start of the step, slope by central
    /// difference (governor included; only a falling slope is kept, so the
    /// engine never adds stiffness that would destabilise the step).
    pub(super) fn engine_term(&self, v: &Vec6, pedal_pct: f64, ignition: bool, cranking: bool) -> EngineTerm {
        let h = self.params.solver.engine_slope_step_rad_s;
        let governor = self.governor(pedal_pct);
        let at = |w: f64| {
            if ignition {
                self.fired_torque_nm(&governor, w, cranking)
            } else {
                self.engine_torque_with_nm(w, pedal_pct, false, cranking)
            }
        };
        let (t_e, throttle_eff) = at(v[ENGINE]);
        let slope_e = (at(v[ENGINE] + h).0 - at(v[ENGINE] - h).0) / (2.0 * h);
        EngineTerm {
            lin: Lin { g: Dir::unit(ENGINE), f0: t_e, df: slope_e.min(0.0) },
            torque_nm: t_e,
            throttle_pct: throttle_eff,
        }
    }
}

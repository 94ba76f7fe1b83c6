//! The engine (Fig. 3): torque map with idle governor and fuel-cut
//! limiter, fuel flow from the BSFC map, the ignition and the starter.
use super::system::{Dir, Lin, Vec6};
use super::{Actuators, ENGINE, Plant, State};
use crate::table::{interp2_near, interp2_near_sloped};
use crate::units::{RPM_PER_RAD_S, rad_s_to_rpm};

/// The engine's contribution to a step.
pub(super) struct EngineTerm {
    /// Brake torque on the crankshaft, with its slope (implicit).
    pub lin: Lin,
    /// Throttle after the idle governor.
    pub throttle_pct: f64,
}

/// The engine's torque at a speed and its derivative by the speed there.
struct TorqueAt {
    torque_nm: f64,
    /// Throttle after the idle governor.
    throttle_pct: f64,
    /// ∂torque/∂speed.
    slope_nm_s_per_rad: f64,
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
        let t = self.engine_at(speed_rad_s, pedal_pct, ignition, cranking);
        (t.torque_nm, t.throttle_pct)
    }

    /// The engine's torque at a speed, with its slope there.
    fn engine_at(&self, speed_rad_s: f64, pedal_pct: f64, ignition: bool, cranking: bool) -> TorqueAt {
        if ignition {
            self.fired_torque(&self.governor(pedal_pct), speed_rad_s, cranking)
        } else {
            self.unfired_torque(speed_rad_s)
        }
    }

    /// A stopped engine does not run backwards, fired or not: strong
    /// viscous friction below 0 rad/s.
    fn stalled(&self, speed_rad_s: f64, throttle_pct: f64) -> TorqueAt {
        let damping = self.params.solver.stopped_engine_damping_nm_s_per_rad;
        TorqueAt { torque_nm: -damping * speed_rad_s, throttle_pct, slope_nm_s_per_rad: -damping }
    }

    /// Neither fuel nor spark: the friction the map was built with
    /// (plant/tools/engine_map.py), faded in over the first 10 rad/s so
    /// that the engine comes to rest smoothly.
    fn unfired_torque(&self, speed_rad_s: f64) -> TorqueAt {
        let e = &self.params.engine;
        if speed_rad_s < 0.0 {
            return self.stalled(speed_rad_s, 0.0);
        }
        let friction_nm = e.friction_torque_nm + e.friction_torque_per_rpm_nm * rad_s_to_rpm(speed_rad_s);
        let fade = libm::tanh(speed_rad_s / 10.0);
        // d/dω of −friction · tanh(ω/10): the friction's own rise, and the fade's
        let slope = -e.friction_torque_per_rpm_nm * RPM_PER_RAD_S * fade - friction_nm * (1.0 - fade * fade) / 10.0;
        TorqueAt { torque_nm: -friction_nm * fade, throttle_pct: 0.0, slope_nm_s_per_rad: slope }
    }

    /// The idle governor's set point and authority at a pedal (over the idle
    /// range of the pedal): they depend on the pedal alone.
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
    /// map (Fig. 3), fuel-cut limiter, starter; with its slope, the
    /// derivative of each of these at the speed (the map's cell slopes, the
    /// governor's gain while it is between its limits, the limiter's ramp).
    fn fired_torque(&self, g: &Governor, speed_rad_s: f64, cranking: bool) -> TorqueAt {
        let e = &self.params.engine;
        let rpm = rad_s_to_rpm(speed_rad_s);
        let demand = e.governor_gain_pct_per_rpm * (g.set_rpm - rpm);
        let gov = demand.clamp(0.0, g.max_throttle_pct);
        let throttle = g.pedal_pct.max(gov).min(100.0);
        if speed_rad_s < 0.0 {
            return self.stalled(speed_rad_s, throttle);
        }
        // d(throttle)/d(rpm): the governor's gain where it sets the throttle
        let governing = gov > g.pedal_pct && gov < 100.0 && demand > 0.0 && demand < g.max_throttle_pct;
        let d_throttle = if governing { -e.governor_gain_pct_per_rpm } else { 0.0 };
        let hint = (&self.hints.engine_speed, &self.hints.engine_throttle);
        let map = interp2_near_sloped(&e.speed_axis_rpm, &e.throttle_axis_pct, &e.torque_map_nm, rpm, throttle, hint);
        let (mut torque, mut slope) = (map.value, map.d_dx + map.d_dy * d_throttle);
        // Fuel-cut limiter: ramp to the closed-throttle curve above max speed.
        let ramp = (rpm - e.max_speed_rpm) / e.fuel_cut_band_rpm;
        let over = ramp.clamp(0.0, 1.0);
        if over > 0.0 {
            let closed = interp2_near_sloped(&e.speed_axis_rpm, &e.throttle_axis_pct, &e.torque_map_nm, rpm, 0.0, hint);
            let d_over = if ramp < 1.0 { 1.0 / e.fuel_cut_band_rpm } else { 0.0 };
            slope += d_over * (closed.value - torque) + over * (closed.d_dx - slope);
            torque += over * (closed.value - torque);
        }
        if cranking && rpm < e.starter_cutout_rpm {
            torque += e.starter_torque_nm;
        }
        TorqueAt { torque_nm: torque, throttle_pct: throttle, slope_nm_s_per_rad: slope * RPM_PER_RAD_S }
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

    /// The engine's term: torque at the start of the step and its slope
    /// there (governor and limiter included; only a falling slope is kept,
    /// so the engine never adds stiffness that would destabilise the step).
    pub(super) fn engine_term(&self, v: &Vec6, pedal_pct: f64, ignition: bool, cranking: bool) -> EngineTerm {
        let t = self.engine_at(v[ENGINE], pedal_pct, ignition, cranking);
        EngineTerm {
            lin: Lin { g: Dir::unit(ENGINE), f0: t.torque_nm, df: t.slope_nm_s_per_rad.min(0.0) },
            throttle_pct: t.throttle_pct,
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::units::rpm_to_rad_s;
    use crate::{Plant, VehicleParams};

    /// The engine's slope is the derivative of its torque: at every speed
    /// and pedal (idle governor acting and clamped, the map's cells, the
    /// fuel-cut limiter's ramp, the starter, ignition off, a stalled engine
    /// turning backwards) it agrees with a one-sided difference of the
    /// torque, from below or, where the speed sits on a kink (a breakpoint,
    /// the governor reaching a limit), from above, or lies between the two
    /// (at 0 rad/s: the stalled engine's damping below, the map's first cell
    /// above, and the map clamped at its first breakpoint gives 0). Away
    /// from a kink the two differences agree, so "between" is no slack.
    #[test]
    fn the_engine_slope_is_the_torques_derivative() {
        let plant = Plant::new(VehicleParams::paper());
        let h = 1e-6;
        let mut rpms: Vec<f64> = (0..=160).map(|k| -100.0 + 7600.0 * f64::from(k) / 160.0).collect();
        // the governor's band and the limiter's, densely; the map's breakpoints
        rpms.extend((0..=80).map(|k| 600.0 + 600.0 * f64::from(k) / 80.0));
        rpms.extend((0..=50).map(|k| 760.0 + f64::from(k) * 0.8)); // at pedal 0 it governs 780..800 rpm
        rpms.extend((0..=40).map(|k| 6950.0 + 300.0 * f64::from(k) / 40.0));
        rpms.extend([0.0, 345.0, 349.9, 350.1, 800.0, 1000.0, 4000.0, 7000.0, 7200.0]);
        let (mut governed, mut limited, mut jumps, mut n) = (0, 0, 0, 0);
        for &rpm in &rpms {
            let w = rpm_to_rad_s(rpm);
            for pedal in [0.0, 1.0, 2.5, 4.0, 5.0, 6.0, 8.0, 12.0, 35.0, 100.0] {
                for (ignition, cranking) in [(true, false), (true, true), (false, false)] {
                    let t = |w: f64| plant.engine_at(w, pedal, ignition, cranking).torque_nm;
                    let s = plant.engine_at(w, pedal, ignition, cranking).slope_nm_s_per_rad;
                    if (t(w + h) - t(w - h)).abs() > 1.0 {
                        // a jump, which has no derivative: only the starter's
                        // (its torque from 0 rad/s, and off at its cut-out)
                        assert!(cranking && (rpm == 0.0 || (rpm - 350.0).abs() < 1e-3), "a jump at {rpm} rpm");
                        jumps += 1;
                        continue;
                    }
                    let below = (t(w) - t(w - h)) / h;
                    let above = (t(w + h) - t(w)) / h;
                    let near = |fd: f64| (s - fd).abs() <= 1e-4 * (1.0 + s.abs());
                    assert!(
                        near(below) || near(above) || (below.min(above) <= s && s <= below.max(above)),
                        "{rpm} rpm, pedal {pedal} %, ignition {ignition}, cranking {cranking}: slope {s} N m s/rad, \
                         differences {below} (below) and {above} (above)"
                    );
                    n += 1;
                    governed += usize::from(ignition && (750.0..1100.0).contains(&rpm) && pedal < 5.0 && s < -20.0);
                    limited += usize::from(ignition && rpm > 7000.0 && rpm < 7200.0 && pedal > 30.0 && s < -0.5);
                }
            }
        }
        // the governor's gain and the limiter's ramp were among the slopes
        assert!(governed > 40 && limited > 20, "governed {governed}, limited {limited} of {n}");
        assert!(jumps <= 10 * 2, "{jumps} jumps");
    }
}

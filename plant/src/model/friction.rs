//! Friction elements, eq. (8)'s shape: the two brake bands (BB1 on the
//! ring, BB2 on the sun) and the converter's lock-up clutch, each with a
//! first-order actuator.
use super::system::{Dir, Lin, Vec6};
use super::{CARRIER, ENGINE, Plant, RING, State};
use crate::model::Actuators;
use crate::params::BrakeBandParams;

/// Band gain of eq. (8), T_max = F · (e^{μφ} − 1) · r: the torque a band
/// holds per newton of tension.
pub(super) fn band_gain_m(b: &BrakeBandParams) -> f64 {
    let phi = b.wrap_angle_deg.to_radians();
    (libm::exp(b.friction_coefficient * phi) - 1.0) * b.drum_radius_m
}

/// Friction torque opposing slip `w`, and its slope: `−T_max · tanh(k w / w_th)`.
fn friction(force_n: f64, gain_m: f64, w: f64, w_th: f64, k: f64) -> (f64, f64) {
    let th = libm::tanh(k * w / w_th);
    let tmax = force_n * gain_m;
    (-tmax * th, -tmax * k / w_th * (1.0 - th * th))
}

/// The friction elements' contributions to a step.
pub(super) struct FrictionTerms {
    pub lockup: Lin,
    pub sun_band: Lin,
    pub ring_band: Lin,
}

impl Plant {
    /// The applied forces after the actuators' first-order lag (exact for a
    /// command held over the step: `factor` = 1 − e^{−dt/τ} of sun band, ring
    /// band and lock-up clutch), written into `next`.
    pub(super) fn lag_actuators(&self, next: &mut State, s0: &State, act: &Actuators, factor: [f64; 3]) {
        let p = &self.params;
        let lag = |applied: f64, cmd: f64, max: f64, factor: f64| applied + (cmd.clamp(0.0, max) - applied) * factor;
        next.sun_band_force_n = lag(s0.sun_band_force_n, act.sun_band_force_n, p.sun_band.max_force_n, factor[0]);
        next.ring_band_force_n = lag(s0.ring_band_force_n, act.ring_band_force_n, p.ring_band.max_force_n, factor[1]);
        next.lockup_force_n = lag(s0.lockup_force_n, act.lockup_force_n, p.lockup_clutch.max_force_n, factor[2]);
    }

    /// The lock-up clutch (between pump and turbine, i.e. engine and
    /// carrier) and the two bands, at the applied forces in `next`.
    pub(super) fn friction_terms(&self, next: &State, v: &Vec6) -> FrictionTerms {
        let p = &self.params;
        let d = &self.d;
        let k = p.solver.friction_sharpness;
        let g_lu = Dir::pair(ENGINE, 1.0, CARRIER, -1.0);
        let (f_lu, df_lu) =
            friction(next.lockup_force_n, d.lockup_gain_m, g_lu.dot(v), p.lockup_clutch.threshold_speed_rad_s, k);
        let g_sun = self.g_sun();
        let w_sun = g_sun.dot(v);
        let (f_sb, df_sb) =
            friction(next.sun_band_force_n, d.sun_band_gain_m, w_sun, p.sun_band.threshold_speed_rad_s, k);
        let (f_rb, df_rb) =
            friction(next.ring_band_force_n, d.ring_band_gain_m, v[RING], p.ring_band.threshold_speed_rad_s, k);
        FrictionTerms {
            lockup: Lin { g: g_lu, f0: f_lu, df: df_lu },
            sun_band: Lin { g: g_sun, f0: f_sb, df: df_sb },
            ring_band: Lin { g: Dir::unit(RING), f0: f_rb, df: df_rb },
        }
    }
}

//! Friction elements, eq. (8)'s shape: the two brake bands (BB1 on the
//! ring, BB2 on the sun) and the converter's lock-up clutch, each with a
//! first-order actuator.
use super::lag::lag;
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

/// Friction torque opposing slip `w`, and the slope the step takes for it:
/// `−T_max · tanh(k w / w_th)`, with the secant slope
/// `−T_max · tanh(x) / w` (x = k w / w_th), not the tangent.
///
/// The step is linearly implicit: on a band this stiff (k T_max / w_th
/// is thousands of N·m·s/rad on a few hundredths of kg·m²) it is one Newton
/// step on the friction law, and Newton's step on tanh overshoots beyond
/// |x| ≈ 1.09: the slip flips sign every step, a period-2 chatter the true
/// motion does not have (UDDS at 1 ms, the sun band engaging with the
/// carrier through zero: ±0.3 rad/s from step to step, where 0.5 and
/// 0.25 ms agree on a smooth 0.1 rad/s). The secant through the origin
/// scales the force with the new slip, `f0 · w₁ / w₀`, so the slip goes to
/// zero without changing sign however stiff the band. It is the tangent at
/// zero slip and never smaller in size (tanh is concave for x > 0), and a
/// linearly implicit Euler step stays first order with any bounded slope
/// (a W-method), so only the chatter goes.
///
/// A released element (T_max = 0: no force, the usual state of two of the
/// three) skips the tanh: its torque is a zero with the sign −T_max·tanh(x)
/// has (tanh keeps x's sign, −0 included), and its slope −T_max·k/w_th
/// times a positive factor, a zero of the same sign as without it: the
/// same bits either way (tests below).
pub(super) fn friction(force_n: f64, gain_m: f64, w: f64, w_th: f64, k: f64) -> (f64, f64) {
    let x = k * w / w_th;
    let tmax = force_n * gain_m;
    if tmax == 0.0 {
        return (-tmax * libm::copysign(1.0, x), -tmax * k / w_th);
    }
    let th = libm::tanh(x);
    (-tmax * th, -tmax * k / w_th * tanh_over_x(x, th))
}

/// tanh(x) / x, given th = tanh(x): 1 − x²/3 near zero, where the quotient
/// loses its digits (|x| < 1e-4: the series' next term is under 1e-17).
fn tanh_over_x(x: f64, th: f64) -> f64 {
    if libm::fabs(x) < 1e-4 { 1.0 - x * x / 3.0 } else { th / x }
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
        let towards = |applied: f64, cmd: f64, max: f64, factor: f64| lag(applied, cmd.clamp(0.0, max), factor);
        next.sun_band_force_n = towards(s0.sun_band_force_n, act.sun_band_force_n, p.sun_band.max_force_n, factor[0]);
        next.ring_band_force_n =
            towards(s0.ring_band_force_n, act.ring_band_force_n, p.ring_band.max_force_n, factor[1]);
        next.lockup_force_n = towards(s0.lockup_force_n, act.lockup_force_n, p.lockup_clutch.max_force_n, factor[2]);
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

#[cfg(test)]
mod tests {
    use super::{friction, tanh_over_x};

    /// The law in full, tanh and all: what a released element would give
    /// without the shortcut.
    fn full(force_n: f64, gain_m: f64, w: f64, w_th: f64, k: f64) -> (f64, f64) {
        let x = k * w / w_th;
        let th = libm::tanh(x);
        let tmax = force_n * gain_m;
        (-tmax * th, -tmax * k / w_th * tanh_over_x(x, th))
    }

    /// A released element's torque and slope are the full law's, bit for
    /// bit (the sign of every zero too), at every slip: either sign, zero,
    /// tiny, huge; and an applied element takes the full law.
    #[test]
    fn a_released_element_gives_the_full_laws_bits() {
        let slips = [0.0, -0.0, 1e-300, -1e-300, 1e-5, -1e-5, 0.3, -0.3, 7.0, -7.0, 1e6, -1e6, 1e300, -1e300];
        for force_n in [0.0, -0.0, 1e-320, 250.0] {
            for gain_m in [0.0, 0.0417, 1.0] {
                for &w in &slips {
                    let (a, b) = (friction(force_n, gain_m, w, 0.5, 4.0), full(force_n, gain_m, w, 0.5, 4.0));
                    let bits = |(t, s): (f64, f64)| (t.to_bits(), s.to_bits());
                    assert_eq!(
                        bits(a),
                        bits(b),
                        "force {force_n} N, gain {gain_m} m, slip {w} rad/s: {a:?} against {b:?}"
                    );
                }
            }
        }
    }
}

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
///
/// `sharpness_s_per_rad` is k / ω_th, worked out once per vehicle.
pub(super) fn friction(force_n: f64, gain_m: f64, w: f64, sharpness_s_per_rad: f64) -> (f64, f64) {
    let x = sharpness_s_per_rad * w;
    let tmax = force_n * gain_m;
    if tmax == 0.0 {
        return (-tmax * libm::copysign(1.0, x), -tmax * sharpness_s_per_rad);
    }
    let (th, th_over_x) = tanh_and_over_x(x);
    (-tmax * th, -tmax * sharpness_s_per_rad * th_over_x)
}

/// Below this |x|, [`tanh_and_over_x`] sums tanh's series.
const TANH_SERIES_BELOW: f64 = 0.1;

/// tanh(x) and tanh(x) / x (1 at x = 0).
///
/// An element that holds (a locked clutch, a band on a stopped drum, a
/// wheel near rest) sits at small |x| most of the time: of UDDS's 2.25 M
/// tanh that reach libm's exponential (2⁻²⁶ < |x| < 20; outside it libm
/// returns x or ±1 at once), 1.76 M have |x| < 0.1 (the friction elements'
/// and the rolling resistance's, counted). There the Maclaurin series is summed
/// for tanh(x)/x = 1 − x²/3 + 2x⁴/15 − … to x¹⁴ (its next term is under
/// 1e-19 of the sum at |x| = 0.1), and tanh(x) = x · that: no exponential
/// and no quotient. Against 50-digit arithmetic (Python's `decimal`, 20,000
/// points over the range) both came within 0.502 ulp, where libm's tanh
/// errs by up to 1.48; the tests hold them to libm's within its error.
/// Above it, libm's tanh and the quotient.
pub(super) fn tanh_and_over_x(x: f64) -> (f64, f64) {
    if libm::fabs(x) >= TANH_SERIES_BELOW {
        let th = libm::tanh(x);
        return (th, th / x);
    }
    // tanh x = Σ 2^{2n} (2^{2n} − 1) B_{2n} x^{2n−1} / (2n)!
    const C: [f64; 8] = [
        1.0,
        -1.0 / 3.0,
        2.0 / 15.0,
        -17.0 / 315.0,
        62.0 / 2835.0,
        -1382.0 / 155_925.0,
        21_844.0 / 6_081_075.0,
        -929_569.0 / 638_512_875.0,
    ];
    if x == 0.0 {
        return (x, 1.0); // ±0, its sign kept (x + x·(−0) would lose −0's)
    }
    let x2 = x * x;
    // Horner from the smallest term up: x²(c1 + x²(c2 + ...)), the leading
    // term added last so that the small part keeps its digits
    let mut tail = C[7];
    for &c in C[1..7].iter().rev() {
        tail = c + x2 * tail;
    }
    // tanh(x) = x + x·(x²·tail): the small part rounds once, the sum once
    let small = x2 * tail;
    (x + x * small, C[0] + small)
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
        let d = &self.d;
        let [lockup, sun_band, ring_band, _] = d.friction_sharpness_s_per_rad;
        let g_lu = Dir::pair(ENGINE, 1.0, CARRIER, -1.0);
        let (f_lu, df_lu) = friction(next.lockup_force_n, d.lockup_gain_m, g_lu.dot(v), lockup);
        let g_sun = self.g_sun();
        let w_sun = g_sun.dot(v);
        let (f_sb, df_sb) = friction(next.sun_band_force_n, d.sun_band_gain_m, w_sun, sun_band);
        let (f_rb, df_rb) = friction(next.ring_band_force_n, d.ring_band_gain_m, v[RING], ring_band);
        FrictionTerms {
            lockup: Lin { g: g_lu, f0: f_lu, df: df_lu },
            sun_band: Lin { g: g_sun, f0: f_sb, df: df_sb },
            ring_band: Lin { g: Dir::unit(RING), f0: f_rb, df: df_rb },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{TANH_SERIES_BELOW, friction, tanh_and_over_x};

    /// The law in full, tanh and all: what a released element would give
    /// without the shortcut.
    fn full(force_n: f64, gain_m: f64, w: f64, sharpness_s_per_rad: f64) -> (f64, f64) {
        let x = sharpness_s_per_rad * w;
        let (th, th_over_x) = tanh_and_over_x(x);
        let tmax = force_n * gain_m;
        (-tmax * th, -tmax * sharpness_s_per_rad * th_over_x)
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
                    let (a, b) = (friction(force_n, gain_m, w, 8.0), full(force_n, gain_m, w, 8.0));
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

    /// Units in the last place between two numbers of one sign.
    fn ulps(a: f64, b: f64) -> u64 {
        assert_eq!(a.is_sign_negative(), b.is_sign_negative(), "{a} and {b}");
        a.abs().to_bits().abs_diff(b.abs().to_bits())
    }

    /// The series is libm's tanh within two ulps (libm's own error is up
    /// to 1.5, the series' 0.5), and tanh(x)/x within three of libm's tanh
    /// over x (a quotient's half ulp more), over its whole range (every 1e-6
    /// of it, tiny and subnormal x, ±0, either side of the switch to libm),
    /// and odd; most of its values are libm's to the bit.
    #[test]
    fn the_series_is_libms_tanh_within_its_error() {
        let mut xs: Vec<f64> = (0..=100_000).map(|k| f64::from(k) * TANH_SERIES_BELOW / 100_000.0).collect();
        xs.extend([0.0, 5e-324, 1e-310, 1e-160, 1e-20, 1.5e-8, 1e-4, TANH_SERIES_BELOW - 1e-17, 0.09999999999999999]);
        xs.extend((1..=1000).map(|k| TANH_SERIES_BELOW + f64::from(k) * 1e-6)); // libm's side
        let (mut same, mut n, mut worst) = (0, 0, 0);
        for x in xs {
            for x in [x, -x] {
                let (th, over_x) = tanh_and_over_x(x);
                let want = libm::tanh(x);
                let u = ulps(th, want);
                assert!(u <= 2, "tanh({x:e}) = {th:e}, libm {want:e}: {u} ulps");
                if x != 0.0 {
                    let q = ulps(over_x, want / x);
                    assert!(q <= 3, "tanh({x:e})/x = {over_x:e}, libm's over x {:e}: {q} ulps", want / x);
                } else {
                    assert_eq!((th.to_bits(), over_x), (x.to_bits(), 1.0), "tanh(±0) = ±0");
                }
                same += usize::from(u == 0);
                worst = worst.max(u);
                n += 1;
            }
        }
        assert!(same * 10 > n * 6, "{same} of {n} the same bits");
        // tanh correctly rounded, from 60-digit decimal arithmetic (Python's
        // `decimal`): the series gives these bits; without its x¹⁵ term it
        // does not (nor libm, at some)
        for (x, want) in [
            (0.08391803383669855, 0.0837215969492301),
            (0.0987740401746194, 0.09845406540733731),
            (0.08723713736289843, 0.08701650817238511),
            (0.09379800028280452, 0.09352388462070413),
            (0.09761392820320218, 0.09730506791632278),
            (0.09511286852411618, 0.09482709107323152),
        ] {
            assert_eq!(tanh_and_over_x(x).0, want, "tanh({x})");
            assert_eq!(tanh_and_over_x(-x).0, -want, "tanh(-{x})");
        }
        assert!(worst >= 1, "libm's tanh is not correctly rounded: some differ");
    }
}

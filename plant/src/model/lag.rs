//! The actuators' first-order lag (band and clutch apply pistons, the
//! brakes' hydraulics): exact for a command held over the step,
//! x₁ = x₀ + (x* − x₀)·(1 − e^{−dt/τ}).

/// One step of the lag from `applied` towards `target`, with `factor` =
/// 1 − e^{−dt/τ}.
///
/// The lag arrives: once the gap left is below the smallest normal `f64`
/// (2.2e-308), the result is the target itself. Without this a released
/// element's force decays geometrically through the subnormal numbers and
/// stops at the last of them (the gap times `factor` rounds to zero), so a
/// released band kept ~1e-322 N for as long as it stayed released. That
/// is no force anyone could measure, but on x86 every operation on a
/// subnormal takes a microcode assist (~100 cycles), and each step did
/// dozens of them downstream (the friction law, the solve, the books):
/// the UDDS closed loop ran 1.10 s, and 0.66 s with the CPU flushing
/// subnormals to zero. The difference from the unsnapped lag is below
/// 2.2e-308 in the state and vanishes in every sum with a normal number.
#[inline]
pub(super) fn lag(applied: f64, target: f64, factor: f64) -> f64 {
    let next = applied + (target - applied) * factor;
    if libm::fabs(target - next) < f64::MIN_POSITIVE { target } else { next }
}

#[cfg(test)]
mod tests {
    use super::lag;

    /// 1 − e^{−dt/τ} of the paper's step (1 ms) on a 50 ms actuator.
    const FACTOR: f64 = 0.019801326693244747;

    fn released_after(steps: usize, from: f64, factor: f64) -> f64 {
        (0..steps).fold(from, |x, _| lag(x, 0.0, factor))
    }

    #[test]
    fn a_released_element_reaches_zero_and_never_passes_a_subnormal() {
        let mut x = 5000.0;
        let mut steps = 0;
        while x != 0.0 {
            let next = lag(x, 0.0, FACTOR);
            assert!(next.is_normal() || next == 0.0, "step {steps}: {x:e} -> {next:e}");
            assert!(next < x, "step {steps}: the lag must decay ({x:e} -> {next:e})");
            x = next;
            steps += 1;
            assert!(steps < 100_000, "still at {x:e} after {steps} steps");
        }
        // ln(5000 / 2.2e-308) / (dt/τ = 0.02) = 35,845: the geometric decay, then one snap
        assert!((35_840..35_850).contains(&steps), "{steps} steps");
        assert_eq!(x.to_bits(), 0, "+0, not -0");
    }

    #[test]
    fn the_lag_is_the_plain_formula_while_the_gap_is_normal() {
        for (x, target) in [(0.0, 3000.0), (3000.0, 1000.0), (1e-300, 0.0), (-2.0, 5.0), (7.5, 7.5)] {
            let plain = x + (target - x) * FACTOR;
            assert_eq!(lag(x, target, FACTOR).to_bits(), plain.to_bits(), "{x} -> {target}");
        }
        // a held command stays put, a released one at rest stays at +0
        assert_eq!(lag(1234.5, 1234.5, FACTOR), 1234.5);
        assert_eq!(released_after(200_000, 0.0, FACTOR).to_bits(), 0);
        // a nonzero target: the plain formula's own fixed point, an ulp or so
        // short where gap · factor rounds away (normal numbers: no snap)
        let up = (0..100_000).fold(0.0, |x, _| lag(x, 2000.0, FACTOR));
        let down = (0..100_000).fold(4000.0, |x, _| lag(x, 2000.0, FACTOR));
        assert!((up - 2000.0).abs() < 1e-11 && (down - 2000.0).abs() < 1e-11, "{up} {down}");
    }

    #[test]
    fn without_the_snap_the_decay_stops_on_a_subnormal() {
        // what the snap is for: the plain formula's fixed point is not zero
        let plain = (0..100_000).fold(5000.0_f64, |x, _| x + (0.0 - x) * FACTOR);
        assert!(plain > 0.0 && !plain.is_normal(), "{plain:e}");
        assert_eq!(released_after(100_000, 5000.0, FACTOR), 0.0);
    }
}

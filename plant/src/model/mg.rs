//! The DC motor-generator, eq. (1), on the sun, and its drive: a
//! four-quadrant chopper (H-bridge) between the battery and the armature.
//!
//! The paper's V is "battery or applied voltage". Here the bridge applies
//! V_a = d·V_t (duty d in [−d_max, d_max] of the terminal voltage V_t), and
//! its inner current loop, much faster than the plant's 1 ms step, sets d so
//! that the armature current follows the ECU's command (ECU_MgCommand):
//!
//! - **Grounded** (Table 1's "grounds the motor generator circuit"): the
//!   bridge is off, the armature de-energised: no current while the
//!   back-EMF stays below V_t (the free-wheeling diodes block), and above it
//!   the diodes conduct into the battery, as at full duty. (Shorting the
//!   armature instead would pass k·ω/(R + R_on), some 670 A at 1000 rpm
//!   through this 0.06 Ω circuit: no drive does that.)
//! - **Electrified** (Forward or Reverse; Table 1 names the intent, the
//!   command's sign carries the direction): I_a = the command, clamped by the
//!   drive to ±`max_current_a`, to the battery's charge and discharge
//!   limits (the BMS tables) and to no further speed-up above
//!   `max_speed_rpm`. Where even full duty cannot reach it (the back-EMF is
//!   too close to V_t) the bridge saturates at ±d_max and the current is what
//!   eq. (1) then gives.
//!
//! Power at the battery: V_t·I_b = V_a·I_a + P_sw with V_a = kω + (R + R_on)·I_a
//! and P_sw = s·V_oc·|I_a| (switching), and V_t = V_oc − R_b·I_b (eq. 2 with
//! the series resistor). So I_b solves R_b·I_b² − V_oc·I_b + P = 0. The step
//! uses the midpoint rule, so V_oc·I_b = I_b²R_b + I_a²(R + R_on) + P_sw + T·ω
//! holds over every step (booked in `book_mg`).
use super::system::{Lin, Vec6};
use super::{EnergyAccounts, MgSwitch, Plant};
use crate::table::Located;
use crate::units::RAD_S_PER_RPM;

/// What limited the drive at the step's start, if anything.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DriveLimits {
    /// The command was beyond the machine's current limit.
    pub current: bool,
    /// The command would have taken the battery beyond its charge or
    /// discharge limit.
    pub battery: bool,
    /// Above the machine's top speed: no torque that speeds it up.
    pub speed: bool,
    /// Full duty could not reach the command.
    pub saturated: bool,
}

impl DriveLimits {
    /// Whether the drive gave less than the ECU asked for because of a
    /// limit (saturation is physics, not a refused request).
    pub fn limited(&self) -> bool {
        self.current || self.battery || self.speed
    }
}

/// The machine's contribution to a step.
pub(super) struct MgTerm {
    /// Torque on the sun (weight ½: midpoint rule).
    pub lin: Lin,
    /// Armature current at the step's start, and its slope in ω_s.
    i_arm0: f64,
    di_dw: f64,
    w_sun: f64,
    /// Open-circuit voltage of the pack, eq. (2), at the step's start.
    pub v_oc: f64,
    /// The battery's limits at the step's start (A, both positive).
    pub discharge_limit_a: f64,
    pub charge_limit_a: f64,
    /// What limited the drive.
    pub limits: DriveLimits,
}

/// Currents and powers over a step (at the midpoint).
#[derive(Clone, Copy, Default)]
pub(super) struct MgCurrents {
    /// Armature current.
    pub armature_a: f64,
    /// Battery current, positive discharging.
    pub battery_a: f64,
    /// Bridge duty, V_a / V_t, signed.
    pub duty: f64,
    /// Conduction loss of the bridge.
    pub conduction_w: f64,
    /// Switching loss of the bridge.
    pub switching_w: f64,
}

/// Electrical constants the drive's equations need.
#[derive(Clone, Copy)]
struct Circuit {
    k: f64,
    r_arm: f64,
    r_on: f64,
    r_b: f64,
    s_sw: f64,
    v_oc: f64,
}

impl Circuit {
    /// Battery current for armature current `i_a` at sun speed `w`:
    /// the physical (smaller) root of R_b·I_b² − V_oc·I_b + P = 0, written so
    /// that it holds for R_b = 0 and either sign of P. Beyond the pack's
    /// largest power (no real root) it returns the current at that power.
    fn battery_current(&self, i_a: f64, w: f64) -> f64 {
        if i_a == 0.0 && self.v_oc > 0.0 {
            // No armature current, no power: the root below is +0 (P is +0
            // for either zero as the switching term is), without its square
            // root (the MG grounded, or the bridge off, most of a cycle)
            return 0.0;
        }
        let p = (self.k * w + (self.r_arm + self.r_on) * i_a) * i_a + self.s_sw * self.v_oc * i_a.abs();
        let disc = (self.v_oc * self.v_oc - 4.0 * self.r_b * p).max(0.0);
        2.0 * p / (self.v_oc + libm::sqrt(disc))
    }

    /// The armature current between 0 and `i_max_a` (either sign) at which
    /// the battery current first reaches `i_b_a`, going out from zero: the
    /// root of the bridge's power balance in closed form. With u = σ·I_a ≥ 0
    /// (σ the sign of `i_max_a`), the power the bridge must take for battery
    /// current I_b is P = V_oc·I_b − R_b·I_b² (V_oc·I_b / 2 past the pack's
    /// largest power, as [`Circuit::battery_current`] has it), and
    /// P(u) = (R + R_on)·u² + (σkω + s·V_oc)·u, so u solves
    /// (R + R_on)·u² + b·u − P = 0, b = σkω + s·V_oc:
    /// - P ≥ 0 (a discharge limit): the positive root (with b < 0 the power
    ///   dips below zero first, and the crossing is still the larger root);
    /// - P < 0 (a charge limit, generating, b < 0): the smaller positive
    ///   root, where the power first falls to P.
    ///
    /// Each root in the form that subtracts nothing of like sign (no
    /// cancellation), clamped to [0, |i_max_a|]. The bisection this replaces
    /// (48 halvings of [0, i_max_a]) found the same crossing to 2⁻⁴⁸·|i_max_a|;
    /// the tests hold the two together.
    fn armature_current_for(&self, i_b_a: f64, w: f64, i_max_a: f64) -> f64 {
        let sigma = if i_max_a < 0.0 { -1.0 } else { 1.0 };
        // the inverse of `battery_current`, on its branch past the pack's
        // largest power too (where it gives 2P / V_oc)
        let p = if 2.0 * self.r_b * i_b_a > self.v_oc {
            0.5 * self.v_oc * i_b_a
        } else {
            (self.v_oc - self.r_b * i_b_a) * i_b_a
        };
        let r = self.r_arm + self.r_on;
        let b = sigma * self.k * w + self.s_sw * self.v_oc;
        let sq = libm::sqrt((b * b + 4.0 * r * p).max(0.0));
        let u = if i_b_a >= 0.0 {
            if b > 0.0 { 2.0 * p / (b + sq) } else { (sq - b) / (2.0 * r) }
        } else {
            -2.0 * p / (sq - b)
        };
        let u = if u.is_nan() { 0.0 } else { u.clamp(0.0, libm::fabs(i_max_a)) };
        sigma * u
    }

    fn terminal_v(&self, i_b: f64) -> f64 {
        self.v_oc - self.r_b * i_b
    }
}

impl Plant {
    /// The battery's discharge and charge current limits at `soc` (0..1),
    /// positive amperes: the lower of the current and the power table (at
    /// V_oc), zero past the pack's SOC cut-offs.
    pub fn battery_limits_a(&self, soc: f64) -> (f64, f64) {
        self.battery_limits_at(soc, self.open_circuit_voltage_v(soc))
    }

    /// As [`Plant::battery_limits_a`], given the open-circuit voltage there.
    fn battery_limits_at(&self, soc: f64, v_oc: f64) -> (f64, f64) {
        let b = &self.params.battery;
        let soc_pct = soc * 100.0;
        let v_oc = v_oc.max(1.0);
        let soc_at = Located::near(&b.limit_soc_axis_pct, soc_pct, &self.hints.battery_soc);
        let at = |t: &[f64]| soc_at.value(t).max(0.0);
        let a_per_kw = 1000.0 / v_oc;
        let mut dis = at(&b.discharge_current_limit_a).min(at(&b.discharge_power_limit_kw) * a_per_kw);
        let mut chg = at(&b.charge_current_limit_a).min(at(&b.charge_power_limit_kw) * a_per_kw);
        if soc_pct <= b.min_soc_pct {
            dis = 0.0;
        }
        if soc_pct >= b.max_soc_pct {
            chg = 0.0;
        }
        (dis, chg)
    }

    fn circuit(&self, v_oc: f64) -> Circuit {
        let p = &self.params;
        Circuit {
            k: p.motor_generator.torque_constant_nm_per_a,
            r_arm: p.motor_generator.armature_resistance_ohm,
            r_on: p.mg_drive.switch_resistance_ohm,
            r_b: p.battery.series_resistance_ohm,
            s_sw: p.mg_drive.switching_loss_fraction,
            v_oc,
        }
    }

    /// The MG's term at the step's start.
    pub(super) fn mg_term(&self, switch: MgSwitch, current_cmd_a: f64, soc: f64, v: &Vec6) -> MgTerm {
        let p = &self.params;
        let mg = &p.motor_generator;
        let v_oc = self.open_circuit_voltage_v(soc);
        let c = self.circuit(v_oc);
        let g_sun = self.g_sun();
        let w = g_sun.dot(v);
        let (dis, chg) = self.battery_limits_at(soc, v_oc);
        let mut limits = DriveLimits::default();
        let (i_arm0, di_dw) = if switch == MgSwitch::Grounded {
            // Bridge off: a zero reference, which only the diodes (the
            // saturated branch, above base speed) can override.
            self.bridge_current((0.0, c.battery_current(0.0, w)), w, &c, &mut limits)
        } else {
            let limited = self.limited_current(current_cmd_a, w, &c, (dis, chg), &mut limits);
            let i_ref = limited.0;
            let (i, di) = self.bridge_current(limited, w, &c, &mut limits);
            if limits.saturated && i * i_ref >= 0.0 && i.abs() < i_ref.abs() {
                // Full duty gives less than the limited reference: the
                // limits did not act.
                limits.current = false;
                limits.battery = false;
            }
            (i, di)
        };
        let gamma = mg.damping_nm_s_per_rad;
        let lin = Lin { g: g_sun, f0: c.k * i_arm0 - gamma * w, df: c.k * di_dw - gamma };
        MgTerm { lin, i_arm0, di_dw, w_sun: w, v_oc, discharge_limit_a: dis, charge_limit_a: chg, limits }
    }

    /// The command after the drive's limits: machine current, top speed,
    /// battery current (the armature current at which the battery's current
    /// is at its limit, [`Circuit::armature_current_for`]). Returns the
    /// current and the battery's current at it.
    fn limited_current(
        &self,
        cmd_a: f64,
        w: f64,
        c: &Circuit,
        (dis, chg): (f64, f64),
        l: &mut DriveLimits,
    ) -> (f64, f64) {
        let mg = &self.params.motor_generator;
        let cmd = if cmd_a.is_finite() { cmd_a } else { 0.0 };
        let mut i = cmd.clamp(-mg.max_current_a, mg.max_current_a);
        l.current = i != cmd;
        let w_max = mg.max_speed_rpm * RAD_S_PER_RPM;
        if w.abs() > w_max && i * w > 0.0 {
            i = 0.0;
            l.speed = true;
        }
        let i_b = c.battery_current(i, w);
        let bound = if i_b > dis {
            Some(dis)
        } else if i_b < -chg {
            Some(-chg)
        } else {
            None
        };
        match bound {
            Some(target) => {
                l.battery = true;
                let i = c.armature_current_for(target, w, i);
                (i, c.battery_current(i, w))
            }
            None => (i, i_b),
        }
    }

    /// The armature current the bridge gives for reference `i_ref`: the
    /// reference itself (a current source: no slope in ω) unless full duty
    /// cannot reach it. Then V_a = D·V_t with D = ±d_max, and as V_t·I_b =
    /// V_a·I_a + s·V_oc·|I_a| gives I_b = D·I_a + s·|I_a| (V_oc/V_t ≈ 1 in
    /// the small switching term), eq. (1) with V_t = V_oc − R_b·I_b is linear:
    /// I_a = (D·V_oc − kω) / (R + R_on + R_b·D·(D + s·σ)), σ = sign(I_a).
    /// `reference` is (I_ref, the battery's current at it).
    fn bridge_current(&self, reference: (f64, f64), w: f64, c: &Circuit, l: &mut DriveLimits) -> (f64, f64) {
        let (i_ref, i_b) = reference;
        let d_max = self.params.mg_drive.max_duty;
        let r_loop = c.r_arm + c.r_on;
        let v_a = c.k * w + r_loop * i_ref;
        let v_t = c.terminal_v(i_b);
        if v_a.abs() <= d_max * v_t {
            return (i_ref, 0.0);
        }
        l.saturated = true;
        let d = d_max * v_a.signum();
        let sigma = (d * c.v_oc - c.k * w).signum();
        let r_eff = r_loop + c.r_b * d * (d + c.s_sw * sigma);
        ((d * c.v_oc - c.k * w) / r_eff, -c.k / r_eff)
    }

    /// Books where the battery's energy went: chemical energy drawn, armature,
    /// bridge and pack losses, the machine's damping. With k_t = k_v its
    /// mechanical power is accounted for by these.
    pub(super) fn book_mg(&self, e: &mut EnergyAccounts, i: MgCurrents, w_sun_mid: f64, v_oc: f64, dt_s: f64) {
        let p = &self.params;
        let mg = &p.motor_generator;
        e.battery_chemical_j += v_oc * i.battery_a * dt_s;
        e.armature_loss_j += i.armature_a * i.armature_a * mg.armature_resistance_ohm * dt_s;
        e.drive_loss_j += (i.conduction_w + i.switching_w) * dt_s;
        e.battery_resistance_loss_j += i.battery_a * i.battery_a * p.battery.series_resistance_ohm * dt_s;
        e.damping_loss_j += mg.damping_nm_s_per_rad * w_sun_mid * w_sun_mid * dt_s;
    }
}

impl MgTerm {
    /// The currents at the midpoint sun speed.
    pub fn currents(&self, plant: &Plant, w_sun_mid: f64) -> MgCurrents {
        let i_a = self.i_arm0 + self.di_dw * (w_sun_mid - self.w_sun);
        let c = plant.circuit(self.v_oc);
        let i_b = c.battery_current(i_a, w_sun_mid);
        let v_t = c.terminal_v(i_b);
        let v_a = c.k * w_sun_mid + (c.r_arm + c.r_on) * i_a;
        MgCurrents {
            armature_a: i_a,
            battery_a: i_b,
            duty: if v_t > 0.0 { v_a / v_t } else { 0.0 },
            conduction_w: i_a * i_a * c.r_on,
            switching_w: c.s_sw * c.v_oc * i_a.abs(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Circuit;
    use proptest::prelude::*;

    /// The search the closed form replaced: 48 halvings of [0, i_max]
    /// keeping the side where the battery current is not yet past the
    /// target (an independent reference, not the formula again).
    fn bisection(c: &Circuit, target: f64, w: f64, i_max: f64) -> f64 {
        let over =
            |i: f64| if target >= 0.0 { c.battery_current(i, w) > target } else { c.battery_current(i, w) < target };
        let (mut lo, mut hi) = (0.0, i_max);
        for _ in 0..48 {
            let mid = 0.5 * (lo + hi);
            if over(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        lo
    }

    /// The paper's drive (vehicles/paper.toml) at a pack voltage.
    fn paper(v_oc: f64) -> Circuit {
        Circuit { k: 0.40, r_arm: 0.05, r_on: 0.01, r_b: 0.10, s_sw: 0.002, v_oc }
    }

    /// The limit at `share` (0..1) of the battery current the command
    /// `i_max` would draw at `w`: the limit acts, whatever the case drawn.
    fn check(c: &Circuit, share: f64, w: f64, i_max: f64) -> Result<(), TestCaseError> {
        let i_b = c.battery_current(i_max, w);
        let target = share * i_b;
        // where the command goes past the limit (all but a zero share of a
        // charging current)
        prop_assume!(if target >= 0.0 { i_b > target } else { i_b < target });
        let closed = c.armature_current_for(target, w, i_max);
        let reference = bisection(c, target, w, i_max);
        prop_assert!(
            (closed - reference).abs() <= 1e-9 * i_max.abs().max(1.0),
            "closed form {closed} A, bisection {reference} A (target {target} A, w {w} rad/s, command {i_max} A)"
        );
        let at = c.battery_current(closed, w);
        prop_assert!(
            (at - target).abs() <= 1e-9 * target.abs().max(1.0),
            "battery current {at} A at the root, target {target} A"
        );
        Ok(())
    }

    /// With no armature current the battery current is the formula's own
    /// +0 (its bits), at any speed and pack voltage, either zero: what the
    /// shortcut past the square root returns.
    #[test]
    fn no_armature_current_is_the_formulas_zero() {
        for v_oc in [1.0, 120.0, 184.2, 250.0] {
            let c = paper(v_oc);
            for w in [-900.0, -3.0, -0.0, 0.0, 1e-300, 5.0, 420.0, 1e6] {
                for i_a in [0.0, -0.0] {
                    let p = (c.k * w + (c.r_arm + c.r_on) * i_a) * i_a + c.s_sw * c.v_oc * libm::fabs(i_a);
                    let formula = 2.0 * p / (c.v_oc + libm::sqrt((c.v_oc * c.v_oc - 4.0 * c.r_b * p).max(0.0)));
                    let got = c.battery_current(i_a, w);
                    assert_eq!(
                        got.to_bits(),
                        formula.to_bits(),
                        "I_a {i_a}, w {w}, V_oc {v_oc}: {got} against {formula}"
                    );
                }
            }
        }
    }

    /// A limit's share of the command's battery current: a zero limit (the
    /// pack past its cut-off) one case in four.
    fn share() -> impl Strategy<Value = f64> {
        prop_oneof![1 => Just(0.0), 3 => 0.0..1.0f64]
    }

    proptest! {
        /// Motoring either way (the current with the speed), from
        /// standstill to past base speed, commands up to the drive's 200 A:
        /// discharge limits.
        #[test]
        fn the_closed_form_is_the_bisections_crossing_motoring(
            v_oc in 150.0..230.0f64, w in 0.0..900.0f64, i_max in 0.0..200.0f64, share in share(), back in any::<bool>(),
        ) {
            let (w, i_max) = if back { (-w, -i_max) } else { (w, i_max) };
            check(&paper(v_oc), share, w, i_max)?;
        }

        /// Generating (the current against the speed): charge limits, and
        /// discharge limits where the armature's loss outweighs the power
        /// generated (low speed, high current).
        #[test]
        fn the_closed_form_is_the_bisections_crossing_generating(
            v_oc in 150.0..230.0f64, w in 0.0..900.0f64, i_max in 0.0..200.0f64, share in share(), back in any::<bool>(),
        ) {
            let (w, i_max) = if back { (-w, i_max) } else { (w, -i_max) };
            check(&paper(v_oc), share, w, i_max)?;
        }

        /// Other circuits: no pack resistance, large switching losses,
        /// a stiff or a soft machine, a weak pack run past its largest power.
        #[test]
        fn the_closed_form_is_the_bisections_crossing_on_any_circuit(
            k in 0.05..2.0f64, r in 0.001..0.5f64, r_b in 0.0..0.5f64, s_sw in 0.0..0.05f64, v_oc in 50.0..600.0f64,
            w in -900.0..900.0f64, i_max in -400.0..400.0f64, share in share(),
        ) {
            let c = Circuit { k, r_arm: r * 0.8, r_on: r * 0.2, r_b, s_sw, v_oc };
            check(&c, share, w, i_max)?;
        }
    }
}

//! The MG's armature current command (ECU_MgCommand.MgCurrentCmd): what the
//! electrified Table 1 modes ask of the drive, within the battery's limits.
//!
//! - **Charging** closes the loop on the battery current: the command is
//!   the power-balance feed-forward I_a = V_b·I_ref / (k·ω) plus an integral
//!   trim on the error I_ref − I_b, with I_ref = −min(charge current,
//!   margin × BMS charge limit). The trim's sign holds because I_b ≈ d·I_a
//!   with the duty d > 0 while the MG generates at positive speed.
//! - **Synergy** asks for a reaction current (negative: the MG holds the sun
//!   against the carrier, so the ring drives the car).
//! - **The sun band's synchronisation** (out of Charging or Synergy into ICE
//!   only) brakes the sun to rest with a current against its speed.
//! - In all, the command is cut back so that the predicted battery current
//!   I_b ≈ (k·ω·I_a + R·I_a²)/V_b stays within margin × the BMS limits; the
//!   drive's own limiter is the backstop, and a DTC records it acting.
//!
//! No division by a speed or voltage near zero, no NaN out: every input is
//! a last good value from a checked frame, and the result is clamped.
use crate::Calibration;

/// What the regulator reads (last good values from the bus).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MgInputs {
    /// PLANT_MotorGenerator.MgSpeed.
    pub mg_speed_rpm: f32,
    /// PLANT_Battery.BatteryVoltage.
    pub battery_v: f32,
    /// PLANT_Battery.BatteryCurrent, positive discharging.
    pub battery_a: f32,
    /// PLANT_Drive.BatteryDischargeLimit.
    pub discharge_limit_a: f32,
    /// PLANT_Drive.BatteryChargeLimit (positive).
    pub charge_limit_a: f32,
}

/// What the regulator is asked to do.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MgGoal {
    /// Drive grounded or the mode has no use for it: command 0, trim reset.
    Off,
    /// Regulate the battery current to a charge current (Charging).
    Charge,
    /// React the carrier with the calibrated current (Synergy).
    React,
    /// Bring the sun to rest, generating: a current against its speed,
    /// `sun_sync_a_per_rpm` per rpm (the sun band's synchronisation).
    StopSun,
}

/// The regulator's state: the integral trim.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MgRegulator {
    trim_a: f32,
}

impl MgRegulator {
    /// The integrator: the trim on the feed-forward current, A.
    pub fn trim_a(&self) -> f32 {
        self.trim_a
    }
}

const RPM_TO_RAD_S: f32 = core::f32::consts::PI / 30.0;

/// Back-EMF below which Charging does not generate (about 950 rpm at the
/// default torque constant).
const MIN_CHARGING_EMF_V: f32 = 40.0;

/// Predicted battery current of armature current `i_a` at `w` rad/s.
fn battery_current(cal: &Calibration, i_a: f32, w: f32, v_b: f32) -> f32 {
    (cal.mg_torque_constant_nm_per_a * w * i_a + cal.mg_circuit_resistance_ohm * i_a * i_a) / v_b
}

impl MgRegulator {
    /// One control step of `dt_s`: the new armature current command.
    pub fn step(&mut self, goal: MgGoal, cal: &Calibration, x: &MgInputs, dt_s: f32) -> f32 {
        let i_max = cal.mg_max_current_a;
        let v_b = if x.battery_v.is_finite() { x.battery_v.max(50.0) } else { 50.0 };
        let w = x.mg_speed_rpm * RPM_TO_RAD_S;
        let emf = cal.mg_torque_constant_nm_per_a * w;
        let margin = cal.battery_limit_margin;
        let dis = (x.discharge_limit_a * margin).max(0.0);
        let chg = (x.charge_limit_a * margin).max(0.0);
        let want = match goal {
            MgGoal::Off => {
                self.trim_a = 0.0;
                0.0
            }
            MgGoal::Charge if emf < MIN_CHARGING_EMF_V => {
                // Too slow to charge (e.g. while the engine takes up the
                // carrier): a generating current would only brake the sun.
                // No command, and the trim holds.
                0.0
            }
            MgGoal::Charge => {
                let i_ref = -cal.charge_current_a.min(chg);
                let ff = v_b * i_ref / emf;
                let err = i_ref - x.battery_a;
                let span = 0.5 * i_max;
                self.trim_a = clamp(self.trim_a + cal.mg_current_ki_per_s * dt_s * err, -span, span);
                // Generating only: never motor in Charging.
                (ff + self.trim_a).min(0.0)
            }
            MgGoal::StopSun => {
                self.trim_a = 0.0;
                // a torque k·I against ω: generating, whichever way it turns
                -cal.sun_sync_a_per_rpm * x.mg_speed_rpm
            }
            MgGoal::React => {
                self.trim_a = 0.0;
                // Above the governor speed the reaction grows towards the
                // largest current, to hold the carrier back.
                let over = governor_share(cal, x.mg_speed_rpm, cal.mg_governor_rpm);
                -(cal.synergy_current_a + (i_max - cal.synergy_current_a).max(0.0) * over)
            }
        };
        let mut i = clamp(want, -i_max, i_max);
        // Keep the predicted battery current within the limits: bisection on
        // the magnitude (the prediction is monotone from 0 on the physical
        // branch), no square root needed.
        let within = |i: f32| {
            let ib = battery_current(cal, i, w, v_b);
            ib <= dis && ib >= -chg
        };
        if !within(i) {
            let (mut lo, mut hi) = (0.0f32, i);
            for _ in 0..20 {
                let mid = 0.5 * (lo + hi);
                if within(mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            i = lo;
        }
        i
    }
}

/// How far |MG speed| is into the governor's band above `from_rpm`, 0..1.
pub fn governor_share(cal: &Calibration, mg_rpm: f32, from_rpm: f32) -> f32 {
    let band = cal.mg_governor_band_rpm.max(1.0);
    clamp((mg_rpm.abs() - from_rpm) / band, 0.0, 1.0)
}

/// Synergy's engine torque limit: the share of the driver's throttle the
/// MG can still react. At launch the converter can drive the carrier harder
/// than (1 + ξ) times the MG's torque, and the sun, at (1 + ξ) times the
/// carrier with the car slow, then runs up towards its over-speed: from one
/// governor band above `mg_governor_rpm` the throttle is taken back, to
/// nothing two bands above it.
pub fn synergy_throttle_share(cal: &Calibration, mg_rpm: f32) -> f32 {
    1.0 - governor_share(cal, mg_rpm, cal.mg_governor_rpm + cal.mg_governor_band_rpm.max(1.0))
}

fn clamp(x: f32, lo: f32, hi: f32) -> f32 {
    if x.is_nan() { 0.0 } else { crate::clamp_f32(x, lo, hi) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs(rpm: f32, i_b: f32) -> MgInputs {
        MgInputs { mg_speed_rpm: rpm, battery_v: 182.0, battery_a: i_b, discharge_limit_a: 100.0, charge_limit_a: 60.0 }
    }

    #[test]
    fn charging_trims_towards_the_target_current() {
        let cal = Calibration::default();
        let mut r = MgRegulator::default();
        // Not charging enough (−5 A against −20 A): the command grows more negative.
        let a = r.step(MgGoal::Charge, &cal, &inputs(3300.0, -5.0), 0.01);
        let b = r.step(MgGoal::Charge, &cal, &inputs(3300.0, -5.0), 0.01);
        assert!(a < 0.0 && b < a, "{a} {b}");
        // Charging too much: it backs off.
        let mut r = MgRegulator::default();
        let a = r.step(MgGoal::Charge, &cal, &inputs(3300.0, -40.0), 0.01);
        let b = r.step(MgGoal::Charge, &cal, &inputs(3300.0, -40.0), 0.01);
        assert!(b > a, "{a} {b}");
    }

    #[test]
    fn the_battery_limits_bound_the_command() {
        let cal = Calibration::default();
        let mut r = MgRegulator::default();
        // Reacting at a high positive speed generates: the charge limit bounds it.
        let mut x = inputs(3000.0, 0.0);
        x.charge_limit_a = 10.0;
        let i = r.step(MgGoal::React, &cal, &x, 0.01);
        let w = 3000.0 * RPM_TO_RAD_S;
        let ib = battery_current(&cal, i, w, 182.0);
        assert!(i < 0.0 && ib >= -10.0 * cal.battery_limit_margin - 0.01, "{i} A gives {ib} A");
        assert!(ib < -8.0, "the limit is used, not just respected: {ib}");
        // No discharge allowed: motoring backwards is cut to (near) nothing.
        let mut x = inputs(-1000.0, 0.0);
        x.discharge_limit_a = 0.0;
        let i = r.step(MgGoal::React, &cal, &x, 0.01);
        assert!(battery_current(&cal, i, -1000.0 * RPM_TO_RAD_S, 182.0) <= 1e-3, "{i}");
    }

    #[test]
    fn the_first_charging_command_is_the_power_balance_feed_forward_plus_one_trim_step() {
        let cal = Calibration::default();
        let mut r = MgRegulator::default();
        let x = inputs(3300.0, 0.0);
        let i = r.step(MgGoal::Charge, &cal, &x, 0.01);
        // V_b·I_ref / (k·ω) with ω = 3300 rpm in rad/s, then Ki·dt·(I_ref − I_b)
        let w = 3300.0 * core::f32::consts::PI / 30.0;
        let want = 182.0 * -20.0 / (0.40 * w) + 20.0 * 0.01 * (-20.0 - 0.0);
        assert!((i - want).abs() < 1e-3, "{i} vs {want}");
    }

    #[test]
    fn below_40_v_of_back_emf_charging_asks_for_nothing_and_keeps_its_trim() {
        let cal = Calibration::default();
        let mut r = MgRegulator::default();
        r.step(MgGoal::Charge, &cal, &inputs(3300.0, -5.0), 0.01);
        let trim = r.trim_a;
        // 900 rpm: 37.7 V of back-EMF
        assert_eq!(r.step(MgGoal::Charge, &cal, &inputs(900.0, -5.0), 0.01), 0.0);
        assert_eq!(r.trim_a, trim);
    }

    #[test]
    fn the_limit_uses_the_circuits_resistance_in_its_prediction() {
        let cal = Calibration::default();
        let mut r = MgRegulator::default();
        // Motoring backwards at −3000 rpm against a 50 A discharge limit:
        // the command makes I_b = (k·ω·I + R·I²)/V exactly 0.9 × 50 A.
        let mut x = inputs(-3000.0, 0.0);
        x.discharge_limit_a = 50.0;
        let i = r.step(MgGoal::React, &cal, &x, 0.01);
        let w = -3000.0 * core::f32::consts::PI / 30.0;
        let ib = (0.40 * w * i + 0.06 * i * i) / 182.0;
        assert!((ib - 45.0).abs() < 0.05, "{i} A gives {ib} A");
    }

    #[test]
    fn nonsense_inputs_give_a_finite_bounded_command() {
        let cal = Calibration::default();
        let mut r = MgRegulator::default();
        for x in [
            MgInputs { mg_speed_rpm: f32::NAN, ..inputs(0.0, 0.0) },
            MgInputs { battery_v: 0.0, ..inputs(3000.0, f32::INFINITY) },
            MgInputs { battery_v: f32::NAN, ..inputs(-16000.0, -3000.0) },
        ] {
            for g in [MgGoal::Charge, MgGoal::React, MgGoal::Off] {
                let i = r.step(g, &cal, &x, 0.01);
                assert!(i.is_finite() && i.abs() <= cal.mg_max_current_a, "{g:?} {x:?}: {i}");
            }
        }
    }
}

//! The analytical checks the paper says its results were compared with,
//! as functions: the tests assert on them and `hev report` tabulates them.
use crate::model::{BODY, FRONT, REAR, Sample, State};
use crate::runs::run_open_loop;
use crate::units::rad_s_to_rpm;
use crate::{Actuators, Environment, MgSwitch, Plant, StepError, VehicleParams};

/// An analytical value beside the simulated one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Check {
    /// Closed form.
    pub expected: f64,
    /// Simulated.
    pub simulated: f64,
}

impl Check {
    /// |simulated − expected| / |expected|.
    pub fn rel_error(&self) -> f64 {
        (self.simulated - self.expected).abs() / self.expected.abs().max(f64::MIN_POSITIVE)
    }
}

/// Largest relative violation of eq. (7), (1 + ξ) ω_c = ω_s + ξ ω_r, over samples.
pub fn eq7_max_rel_error(samples: &[Sample], xi: f64) -> f64 {
    samples
        .iter()
        .map(|x| {
            let lhs = (1.0 + xi) * x.carrier_speed_rpm;
            let rhs = x.sun_speed_rpm + xi * x.ring_speed_rpm;
            (lhs - rhs).abs() / lhs.abs().max(rhs.abs()).max(1.0)
        })
        .fold(0.0, f64::max)
}

/// Largest difference between the terminal voltage and eq. (2) at the
/// sample's SOC less the series drop, volts.
pub fn eq2_max_error_v(params: &VehicleParams, samples: &[Sample]) -> f64 {
    let plant = Plant::new(params.clone());
    samples
        .iter()
        .skip(1)
        .map(|x| {
            let want = plant.open_circuit_voltage_v(x.soc_pct / 100.0)
                - params.battery.series_resistance_ohm * x.battery_current_a;
            (x.battery_voltage_v - want).abs()
        })
        .fold(0.0, f64::max)
}

/// The MG's steady no-load speed, eq. (1), rpm. The carrier is decoupled
/// from the engine (no converter torque) and the ring held, so the MG spins
/// the sun and carrier against its own damping γ and the bearings only.
pub fn mg_no_load_speed(params: &VehicleParams) -> Result<Check, StepError> {
    let mut p = params.clone();
    for c in p.torque_converter.capacity_nm_s2_per_rad2.iter_mut() {
        *c = 0.0;
    }
    p.battery.capacity_ah = 1e6; // SOC (and so V) stays put
    let act = Actuators {
        sun_band_force_n: 0.0,
        ring_band_force_n: p.ring_band.max_force_n,
        throttle_pct: 0.0,
        mg_switch: MgSwitch::Forward,
        lockup_force_n: 0.0,
        mg_current_cmd_a: p.motor_generator.max_current_a,
        ..Actuators::SAFE
    };
    let r = run_open_loop(&p, &act, &Environment::default(), 20.0, 0.1)?;
    let last = r.samples.last().copied().unwrap_or_default();
    let m = &p.motor_generator;
    let xi = p.psd.ring_to_sun_ratio;
    let v_oc = r.plant.open_circuit_voltage_v(last.soc_pct / 100.0);
    let k = m.torque_constant_nm_per_a;
    // The drive at full duty D: V_a = D·V_t, V_t = V_oc − R_b·I_b with
    // I_b = (D + s)·I (the bridge's power balance). Steady eq. (1):
    // k·I = L·ω with L = γ + c + c/(1+ξ)² (the carrier's bearing reflected
    // to the sun), and D·V_t = k·ω + (R + R_on)·I, so
    // ω = k·D·V_oc / (k² + L·(R + R_on + R_b·D·(D + s))).
    let d = p.mg_drive.max_duty;
    let r_eff = m.armature_resistance_ohm
        + p.mg_drive.switch_resistance_ohm
        + p.battery.series_resistance_ohm * d * (d + p.mg_drive.switching_loss_fraction);
    let c = p.psd.bearing_damping_nm_s_per_rad;
    let load = m.damping_nm_s_per_rad + c + c / ((1.0 + xi) * (1.0 + xi));
    Ok(Check { expected: rad_s_to_rpm(k * d * v_oc / (k * k + r_eff * load)), simulated: last.mg_speed_rpm })
}

/// Coast-down deceleration at 25 m/s against road load (aero, rolling
/// resistance, wheel bearings over the effective mass), m/s². The
/// propeller shaft is cut, so body and wheels coast alone.
pub fn coast_down(params: &VehicleParams) -> Result<Check, StepError> {
    let mut p = params.clone();
    p.driveline.propeller_shaft_stiffness_nm_per_rad = 1e-9;
    p.driveline.propeller_shaft_damping_nm_s_per_rad = 0.0;
    let mut plant = Plant::new(p.clone());
    let v0 = 25.0;
    let r = p.wheel.dynamic_radius_m;
    let mut st: State = *plant.state();
    st.v[BODY] = v0;
    st.v[REAR] = v0 / r;
    st.v[FRONT] = v0 / r;
    plant.set_state(st)?;
    let env = Environment::default();
    // let the tyre slips settle, then measure dV/dt over 0.2 s
    for _ in 0..200 {
        plant.advance(&Actuators::SAFE, &env)?;
    }
    let (t0, va) = (plant.state().time_s, plant.state().v[BODY]);
    for _ in 0..200 {
        plant.advance(&Actuators::SAFE, &env)?;
    }
    let (t1, vb) = (plant.state().time_s, plant.state().v[BODY]);
    let vm = 0.5 * (va + vb);
    let veh = &p.vehicle;
    let aero = 0.5 * veh.air_density_kg_m3 * veh.drag_coefficient * veh.frontal_area_m2 * vm * vm;
    let rolling = p.tyre.rolling_resistance_coefficient * veh.mass_kg * veh.gravity_m_s2;
    let bearings = 2.0 * p.driveline.wheel_bearing_damping_nm_s_per_rad * (vm / r) / r;
    let j_wheels = 4.0 * p.wheel.inertia_kg_m2 + p.driveline.final_drive_inertia_kg_m2;
    let m_eff = veh.mass_kg + j_wheels / (r * r);
    Ok(Check { expected: -(aero + rolling + bearings) / m_eff, simulated: (vb - va) / (t1 - t0) })
}

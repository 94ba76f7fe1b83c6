//! What the plant keeps and shows: the state, the energy accounts, the
//! outputs of the last step and the sample the DBC's signals carry.
use super::DOF;

/// Energy flows integrated from their powers since the start, in joules.
///
/// Balance: `engine + battery_chemical = Δkinetic + Δspring + losses + road`,
/// where every loss is positive when energy leaves the drivetrain.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[allow(missing_docs)]
pub struct EnergyAccounts {
    /// Engine brake (shaft) work.
    pub engine_j: f64,
    /// Chemical energy drawn from the battery, ∫ V_oc·I_b (negative: charged).
    pub battery_chemical_j: f64,
    pub converter_loss_j: f64,
    pub lockup_clutch_loss_j: f64,
    pub sun_band_loss_j: f64,
    pub ring_band_loss_j: f64,
    pub tyre_slip_loss_j: f64,
    /// Bearing and shaft damping, MG γ.
    pub damping_loss_j: f64,
    pub armature_loss_j: f64,
    /// The MG drive's conduction and switching losses.
    pub drive_loss_j: f64,
    pub battery_resistance_loss_j: f64,
    /// Friction service brakes.
    pub service_brake_loss_j: f64,
    pub rolling_resistance_j: f64,
    pub aero_j: f64,
    pub grade_j: f64,
    /// Work the half shafts delivered to the rear wheels while driving them,
    /// ∫ max(M_d·Ω, 0): the "energy delivered to the wheels" of Table 2.
    pub wheel_drive_j: f64,
}

impl EnergyAccounts {
    /// Every loss, including road load.
    pub fn losses_j(&self) -> f64 {
        self.converter_loss_j
            + self.lockup_clutch_loss_j
            + self.sun_band_loss_j
            + self.ring_band_loss_j
            + self.tyre_slip_loss_j
            + self.damping_loss_j
            + self.armature_loss_j
            + self.drive_loss_j
            + self.battery_resistance_loss_j
            + self.service_brake_loss_j
            + self.rolling_resistance_j
            + self.aero_j
            + self.grade_j
    }
}

/// The plant's state (Copy, as in fastsim).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State {
    /// Generalised velocities, see the module table.
    pub v: [f64; DOF],
    /// Propeller shaft twist, ring side minus final-drive side.
    pub shaft_twist_rad: f64,
    /// Applied band forces, after the actuator lag.
    pub sun_band_force_n: f64,
    /// Applied band forces, after the actuator lag.
    pub ring_band_force_n: f64,
    /// Applied lock-up clutch force, after the actuator lag.
    pub lockup_force_n: f64,
    /// Applied service brake torque, all wheels, after the hydraulic lag.
    pub service_brake_torque_nm: f64,
    /// The ignition as last commanded.
    pub ignition_on: bool,
    /// The starter is cranking (from the ignition's switching on at
    /// standstill until the engine reaches the starter's cut-out speed).
    pub cranking: bool,
    /// State of charge x of eq. (2), 0..=1.
    pub soc: f64,
    /// Fuel used.
    pub fuel_used_g: f64,
    /// Distance travelled.
    pub distance_m: f64,
    /// Simulated time.
    pub time_s: f64,
}

impl State {
    /// Every number of the state, the velocities first (the booleans
    /// aside): what [`State::is_finite`] checks, and what a test holds to
    /// a property value by value.
    pub fn values(&self) -> [f64; 15] {
        let [v0, v1, v2, v3, v4, v5] = self.v;
        [
            v0,
            v1,
            v2,
            v3,
            v4,
            v5,
            self.shaft_twist_rad,
            self.sun_band_force_n,
            self.ring_band_force_n,
            self.lockup_force_n,
            self.service_brake_torque_nm,
            self.soc,
            self.fuel_used_g,
            self.distance_m,
            self.time_s,
        ]
    }

    /// Whether every value is finite (the invariant of [`Plant::step`]).
    pub fn is_finite(&self) -> bool {
        all_finite(&self.values())
    }
}

/// Whether every value is finite, without a branch per value: `x * 0` is
/// ±0 for a finite `x` and NaN for an infinite or NaN one, and a sum of
/// zeros stays zero while a single NaN makes it NaN.
#[inline]
pub(crate) fn all_finite(xs: &[f64]) -> bool {
    xs.iter().fold(0.0, |acc, &x| acc + x * 0.0) == 0.0
}

/// Everything a step computed that is not state: the signals on the bus.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[allow(missing_docs)]
pub struct Outputs {
    pub engine_torque_nm: f64,
    pub effective_throttle_pct: f64,
    pub mg_torque_nm: f64,
    pub mg_current_a: f64,
    pub battery_open_circuit_v: f64,
    pub battery_voltage_v: f64,
    /// Positive: discharging.
    pub battery_current_a: f64,
    pub sun_band_torque_nm: f64,
    pub ring_band_torque_nm: f64,
    pub slip_rear: f64,
    pub slip_front: f64,
    pub fuel_rate_g_per_s: f64,
    pub shaft_torque_nm: f64,
    /// Bridge duty V_a / V_t, signed.
    pub mg_duty: f64,
    /// The battery's discharge and charge current limits (both positive).
    pub battery_discharge_limit_a: f64,
    pub battery_charge_limit_a: f64,
    /// What limited the MG's drive.
    pub drive_limits: super::mg::DriveLimits,
    /// Friction torque of the service brakes at the wheels (positive).
    pub service_brake_torque_nm: f64,
    /// Each dissipative element's applied torque or force at the solved Δv,
    /// signed, on the part it acts on: what `hev_plant::audit`'s per-element
    /// balances multiply by the logged speeds. See [`ElementForces`].
    pub elements: ElementForces,
}

/// The applied torques and forces of the dissipative elements (at the
/// solved Δv), signed as they act: on the engine for the converter's pump
/// and the lock-up clutch (whose reaction is on the turbine, the carrier),
/// on the carrier for the converter's turbine, on the wheels for the
/// service brakes, on the body for the tyres.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ElementForces {
    /// The converter's torque on the engine (negative while it loads it).
    pub converter_pump_torque_nm: f64,
    /// The converter's torque on the carrier.
    pub converter_turbine_torque_nm: f64,
    /// The lock-up clutch's torque on the engine; minus it on the carrier.
    pub lockup_torque_nm: f64,
    /// The rear service brakes' torque on their wheels.
    pub rear_brake_torque_nm: f64,
    /// The front service brakes' torque on their wheels.
    pub front_brake_torque_nm: f64,
    /// The rear tyres' longitudinal force on the body (minus it times the
    /// radius on the wheels).
    pub rear_tyre_force_n: f64,
    /// The front tyres' force on the body.
    pub front_tyre_force_n: f64,
}

/// A snapshot for logging: speeds in rpm and km/h, as the DBC carries them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[allow(missing_docs)]
pub struct Sample {
    pub time_s: f64,
    pub engine_speed_rpm: f64,
    pub engine_torque_nm: f64,
    pub turbine_speed_rpm: f64,
    pub mg_speed_rpm: f64,
    pub mg_torque_nm: f64,
    pub mg_current_a: f64,
    pub sun_speed_rpm: f64,
    pub carrier_speed_rpm: f64,
    pub ring_speed_rpm: f64,
    pub rear_wheel_speed_rpm: f64,
    pub front_wheel_speed_rpm: f64,
    pub vehicle_speed_kph: f64,
    pub soc_pct: f64,
    pub battery_voltage_v: f64,
    pub battery_current_a: f64,
    pub sun_band_force_n: f64,
    pub ring_band_force_n: f64,
    pub sun_band_torque_nm: f64,
    pub ring_band_torque_nm: f64,
    pub slip_rear: f64,
    pub fuel_rate_g_per_s: f64,
    pub fuel_used_g: f64,
    pub distance_m: f64,
    pub mg_duty: f64,
    pub battery_discharge_limit_a: f64,
    pub battery_charge_limit_a: f64,
    /// The drive gave less than commanded (current, battery or speed limit).
    pub mg_drive_limited: bool,
    pub service_brake_torque_nm: f64,
    /// The dissipative elements' applied torques and forces (not in the CSV).
    pub elements: ElementForces,
}

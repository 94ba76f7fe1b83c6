//! Vehicle parameters: one struct per component, keys with their units, as
//! in `vehicles/paper.toml`. [`VehicleParams::validate`] refuses a value
//! that would make the model meaningless (negative mass, NaN, a table that
//! is not increasing), naming the key.
use serde::{Deserialize, Serialize};

use crate::table::{self, Axis, Rows, TableError};

/// Internal combustion engine.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct EngineParams {
    pub inertia_kg_m2: f64,
    pub idle_speed_rpm: f64,
    pub max_speed_rpm: f64,
    pub fuel_cut_band_rpm: f64,
    pub idle_range_throttle_pct: f64,
    pub idle_range_limit_rpm: f64,
    pub governor_gain_pct_per_rpm: f64,
    pub governor_max_throttle_pct: f64,
    pub speed_axis_rpm: Axis,
    pub throttle_axis_pct: Axis,
    /// Brake torque, `torque_map_nm[throttle][speed]` (Fig. 3).
    pub torque_map_nm: Rows,
    pub bsfc_speed_axis_rpm: Axis,
    pub bsfc_torque_axis_nm: Axis,
    /// Brake specific fuel consumption, `[torque][speed]`.
    pub bsfc_map_g_per_kwh: Rows,
    pub fuel_density_g_per_l: f64,
    /// Lower heating value of the fuel: the fuel energy of the charge-balance
    /// correction (SAE J1711).
    pub fuel_lower_heating_value_mj_per_kg: f64,
    /// The starter's torque on the crankshaft while it cranks.
    pub starter_torque_nm: f64,
    /// Friction and pumping torque with the ignition off: a + b·rpm.
    pub friction_torque_nm: f64,
    /// Friction and pumping torque with the ignition off: a + b·rpm.
    pub friction_torque_per_rpm_nm: f64,
    /// The starter lets go at this speed.
    pub starter_cutout_rpm: f64,
}

/// Torque converter (Fig. 4).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct TorqueConverterParams {
    pub speed_ratio: Axis,
    /// Pump torque over pump speed squared, C(SR) = 1 / K(SR)^2.
    pub capacity_nm_s2_per_rad2: Axis,
    pub torque_ratio: Axis,
    pub pump_speed_floor_rad_s: f64,
}

/// The converter's lock-up clutch (pump to turbine).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct LockupClutchParams {
    pub friction_coefficient: f64,
    pub mean_radius_m: f64,
    pub friction_surfaces: u32,
    pub threshold_speed_rad_s: f64,
    pub actuator_time_constant_s: f64,
    pub max_force_n: f64,
}

/// DC motor-generator, eq. (1).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct MotorGeneratorParams {
    pub torque_constant_nm_per_a: f64,
    pub back_emf_constant_v_s_per_rad: f64,
    pub armature_resistance_ohm: f64,
    pub inertia_kg_m2: f64,
    pub damping_nm_s_per_rad: f64,
    pub rated_speed_rpm: f64,
    pub rated_power_kw: f64,
    /// Largest armature current the machine and its drive carry; the drive
    /// clamps any command beyond it.
    pub max_current_a: f64,
    /// Largest speed: above it the drive gives no torque that would speed
    /// the machine up further.
    pub max_speed_rpm: f64,
}

/// The MG's drive: a four-quadrant chopper (H-bridge) between the battery
/// and the armature, with an inner current loop much faster than the
/// plant's step (modelled as reaching its reference within the step).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct MgDriveParams {
    /// On-resistance of the two switches that conduct at any time, in
    /// series with the armature: conduction loss I²·R.
    pub switch_resistance_ohm: f64,
    /// Switching loss per unit of V_oc·|I_a|: f_sw · (t_rise + t_fall) / 2.
    pub switching_loss_fraction: f64,
    /// Largest duty the bridge reaches (dead time), 0..1.
    pub max_duty: f64,
}

/// Friction service brakes at the wheels, worked by the driver's pedal
/// through the hydraulics.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct ServiceBrakeParams {
    /// Brake torque of all four wheels together at full pedal.
    pub max_torque_nm: f64,
    /// Share of the brake torque at the front axle.
    pub front_share: f64,
    /// Slip speed at which the friction reaches its full value (eq. 8's shape).
    pub threshold_speed_rad_s: f64,
    /// Hydraulic lag, pedal to applied torque.
    pub actuator_time_constant_s: f64,
}

/// Battery, eq. (2).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct BatteryParams {
    pub nominal_voltage_v: f64,
    pub alpha: f64,
    pub beta: f64,
    pub series_resistance_ohm: f64,
    pub capacity_ah: f64,
    pub initial_soc_pct: f64,
    pub min_soc_pct: f64,
    pub max_soc_pct: f64,
    /// SOC breakpoints of the current and power limits (the BMS's tables).
    pub limit_soc_axis_pct: Axis,
    /// Largest discharge current at each SOC breakpoint.
    pub discharge_current_limit_a: Axis,
    /// Largest charge current (a positive number) at each SOC breakpoint.
    pub charge_current_limit_a: Axis,
    /// Largest discharge power at the terminals at each SOC breakpoint.
    pub discharge_power_limit_kw: Axis,
    /// Largest charge power at the terminals at each SOC breakpoint.
    pub charge_power_limit_kw: Axis,
}

/// Power split device, eq. (7).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct PsdParams {
    pub ring_to_sun_ratio: f64,
    pub sun_inertia_kg_m2: f64,
    pub carrier_inertia_kg_m2: f64,
    pub ring_inertia_kg_m2: f64,
    pub bearing_damping_nm_s_per_rad: f64,
}

/// One brake band, eq. (8).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct BrakeBandParams {
    pub friction_coefficient: f64,
    pub wrap_angle_deg: f64,
    pub drum_radius_m: f64,
    pub threshold_speed_rad_s: f64,
    pub actuator_time_constant_s: f64,
    pub max_force_n: f64,
}

/// Propeller shaft, final drive, half shafts.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct DrivelineParams {
    pub propeller_shaft_stiffness_nm_per_rad: f64,
    pub propeller_shaft_damping_nm_s_per_rad: f64,
    pub final_drive_ratio: f64,
    pub final_drive_inertia_kg_m2: f64,
    pub wheel_bearing_damping_nm_s_per_rad: f64,
}

/// Wheels, eq. (10).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct WheelParams {
    pub inertia_kg_m2: f64,
    pub dynamic_radius_m: f64,
}

/// Tyres, eq. (11) and the force-slip curve.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct TyreParams {
    pub stiffness_factor_b: f64,
    pub shape_factor_c: f64,
    pub peak_factor_d: f64,
    pub curvature_factor_e: f64,
    pub slip_speed_floor_m_s: f64,
    pub rolling_resistance_coefficient: f64,
}

/// Vehicle body, eq. (9).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct VehicleBodyParams {
    pub mass_kg: f64,
    pub frontal_area_m2: f64,
    pub drag_coefficient: f64,
    pub wheelbase_m: f64,
    pub rear_axle_load_share: f64,
    pub air_density_kg_m3: f64,
    pub gravity_m_s2: f64,
}

/// Integrator settings (as rapier's `IntegrationParameters`): the step,
/// and the numerical shapes the model uses where the paper gives a
/// discontinuity (friction at standstill, rolling resistance, a stalled
/// engine). The maps need none: the step takes their cells' own slopes.
/// Every field but the first two has a default, so a vehicle file may leave
/// them out; [`SolverParams::validate`] checks them.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SolverParams {
    /// Step of [`crate::Plant::advance`]'s callers.
    pub step_s: f64,
    /// Integrator sub-steps per step (each `step_s / substeps` long).
    pub substeps: u32,
    /// Friction of the bands and the lock-up clutch (eq. 8's shape) is
    /// `T_max · tanh(k · ω / ω_th)`: this is k (default 4, so the friction
    /// reaches 99.9 % of T_max at the band's threshold speed ω_th). Larger
    /// holds a band stiffer at standstill (the step stays stable, being
    /// implicit) and sharpens the slip-stick transition.
    #[serde(default = "default_friction_sharpness")]
    pub friction_sharpness: f64,
    /// Wheel speed over which rolling resistance ramps in, `tanh(ω / w)`
    /// (default 0.5 rad/s, 0.15 m/s at the wheel): smaller is closer to
    /// Coulomb's sign function and stiffer at standstill.
    #[serde(default = "default_rolling_ramp")]
    pub rolling_ramp_rad_s: f64,
    /// Viscous friction that keeps a stalled engine from turning backwards
    /// (default 50 N·m·s/rad); only acts at negative engine speed.
    #[serde(default = "default_stopped_engine_damping")]
    pub stopped_engine_damping_nm_s_per_rad: f64,
}

fn default_friction_sharpness() -> f64 {
    4.0
}
fn default_rolling_ramp() -> f64 {
    0.5
}
fn default_stopped_engine_damping() -> f64 {
    50.0
}

impl SolverParams {
    /// The step and the numerical shapes at their defaults.
    pub fn with_step(step_s: f64, substeps: u32) -> Self {
        SolverParams {
            step_s,
            substeps,
            friction_sharpness: default_friction_sharpness(),
            rolling_ramp_rad_s: default_rolling_ramp(),
            stopped_engine_damping_nm_s_per_rad: default_stopped_engine_damping(),
        }
    }

    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<(), ParamError> {
        within("solver.step_s", self.step_s, 1e-6, 0.01)?;
        if self.substeps == 0 || self.substeps > 1000 {
            return Err(ParamError {
                key: "solver.substeps",
                reason: ParamReason::OutOfRange { value: self.substeps as f64, min: 1.0, max: 1000.0 },
            });
        }
        positive("solver.friction_sharpness", self.friction_sharpness)?;
        positive("solver.rolling_ramp_rad_s", self.rolling_ramp_rad_s)?;
        positive("solver.stopped_engine_damping_nm_s_per_rad", self.stopped_engine_damping_nm_s_per_rad)
    }
}

/// The whole vehicle.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct VehicleParams {
    pub name: heapless::String<32>,
    pub engine: EngineParams,
    pub torque_converter: TorqueConverterParams,
    pub lockup_clutch: LockupClutchParams,
    pub motor_generator: MotorGeneratorParams,
    pub mg_drive: MgDriveParams,
    pub battery: BatteryParams,
    pub psd: PsdParams,
    pub sun_band: BrakeBandParams,
    pub ring_band: BrakeBandParams,
    pub driveline: DrivelineParams,
    pub wheel: WheelParams,
    pub tyre: TyreParams,
    pub vehicle: VehicleBodyParams,
    pub service_brakes: ServiceBrakeParams,
    pub solver: SolverParams,
}

/// What is wrong with a value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ParamReason {
    /// NaN or infinite.
    NotFinite,
    /// Must be greater than zero.
    NotPositive(f64),
    /// Must be zero or more.
    Negative(f64),
    /// Outside `[min, max]`.
    OutOfRange {
        /// The value.
        value: f64,
        /// Smallest allowed.
        min: f64,
        /// Largest allowed.
        max: f64,
    },
    /// A table is malformed.
    Table(TableError),
    /// Two values that must agree do not.
    Inconsistent(&'static str),
}

/// A refused parameter: its key (`section.key`) and why.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParamError {
    /// `section.key` as in the TOML file.
    pub key: &'static str,
    /// What is wrong.
    pub reason: ParamReason,
}

impl core::fmt::Display for ParamError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: ", self.key)?;
        match self.reason {
            ParamReason::NotFinite => write!(f, "not a finite number"),
            ParamReason::NotPositive(v) => write!(f, "must be greater than 0, is {v}"),
            ParamReason::Negative(v) => write!(f, "must not be negative, is {v}"),
            ParamReason::OutOfRange { value, min, max } => write!(f, "{value} is outside [{min}, {max}]"),
            ParamReason::Table(TableError::Empty) => write!(f, "table is empty"),
            ParamReason::Table(TableError::NotIncreasing { index }) => {
                write!(f, "breakpoint {index} is not greater than the one before (axes must increase)")
            }
            ParamReason::Table(TableError::NotFinite { index }) => write!(f, "value {index} is not finite"),
            ParamReason::Table(TableError::Shape { expected, found }) => {
                write!(f, "has {found} entries where its axis has {expected}")
            }
            ParamReason::Inconsistent(why) => write!(f, "{why}"),
        }
    }
}

fn finite(key: &'static str, v: f64) -> Result<f64, ParamError> {
    if v.is_finite() { Ok(v) } else { Err(ParamError { key, reason: ParamReason::NotFinite }) }
}

fn positive(key: &'static str, v: f64) -> Result<(), ParamError> {
    if finite(key, v)? > 0.0 { Ok(()) } else { Err(ParamError { key, reason: ParamReason::NotPositive(v) }) }
}

fn non_negative(key: &'static str, v: f64) -> Result<(), ParamError> {
    if finite(key, v)? >= 0.0 { Ok(()) } else { Err(ParamError { key, reason: ParamReason::Negative(v) }) }
}

fn within(key: &'static str, v: f64, min: f64, max: f64) -> Result<(), ParamError> {
    if (min..=max).contains(&finite(key, v)?) {
        Ok(())
    } else {
        Err(ParamError { key, reason: ParamReason::OutOfRange { value: v, min, max } })
    }
}

fn tab(key: &'static str, r: Result<(), TableError>) -> Result<(), ParamError> {
    r.map_err(|e| ParamError { key, reason: ParamReason::Table(e) })
}

fn band(prefix: &'static [&'static str; 6], b: &BrakeBandParams) -> Result<(), ParamError> {
    positive(prefix[0], b.friction_coefficient)?;
    within(prefix[1], b.wrap_angle_deg, 1.0, 720.0)?;
    positive(prefix[2], b.drum_radius_m)?;
    positive(prefix[3], b.threshold_speed_rad_s)?;
    positive(prefix[4], b.actuator_time_constant_s)?;
    positive(prefix[5], b.max_force_n)
}

impl EngineParams {
    /// Checks every value; the first problem found is returned with its key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let e = self;
        positive("engine.inertia_kg_m2", e.inertia_kg_m2)?;
        positive("engine.idle_speed_rpm", e.idle_speed_rpm)?;
        positive("engine.max_speed_rpm", e.max_speed_rpm)?;
        if e.max_speed_rpm <= e.idle_speed_rpm {
            return Err(ParamError {
                key: "engine.max_speed_rpm",
                reason: ParamReason::Inconsistent("must be above engine.idle_speed_rpm"),
            });
        }
        positive("engine.fuel_cut_band_rpm", e.fuel_cut_band_rpm)?;
        within("engine.idle_range_throttle_pct", e.idle_range_throttle_pct, 0.0, 50.0)?;
        positive("engine.idle_range_limit_rpm", e.idle_range_limit_rpm)?;
        non_negative("engine.governor_gain_pct_per_rpm", e.governor_gain_pct_per_rpm)?;
        within("engine.governor_max_throttle_pct", e.governor_max_throttle_pct, 0.0, 100.0)?;
        tab("engine.speed_axis_rpm", table::check_axis(&e.speed_axis_rpm))?;
        tab("engine.throttle_axis_pct", table::check_axis(&e.throttle_axis_pct))?;
        tab("engine.torque_map_nm", table::check_2d(&e.speed_axis_rpm, &e.throttle_axis_pct, &e.torque_map_nm))?;
        tab("engine.bsfc_speed_axis_rpm", table::check_axis(&e.bsfc_speed_axis_rpm))?;
        tab("engine.bsfc_torque_axis_nm", table::check_axis(&e.bsfc_torque_axis_nm))?;
        tab(
            "engine.bsfc_map_g_per_kwh",
            table::check_2d(&e.bsfc_speed_axis_rpm, &e.bsfc_torque_axis_nm, &e.bsfc_map_g_per_kwh),
        )?;
        if e.bsfc_torque_axis_nm[0] <= 0.0 {
            return Err(ParamError {
                key: "engine.bsfc_torque_axis_nm",
                reason: ParamReason::Inconsistent("the first torque must be above 0 N.m"),
            });
        }
        for row in &e.bsfc_map_g_per_kwh {
            for &v in row {
                positive("engine.bsfc_map_g_per_kwh", v)?;
            }
        }
        positive("engine.fuel_density_g_per_l", e.fuel_density_g_per_l)?;
        positive("engine.fuel_lower_heating_value_mj_per_kg", e.fuel_lower_heating_value_mj_per_kg)?;
        non_negative("engine.starter_torque_nm", e.starter_torque_nm)?;
        non_negative("engine.friction_torque_nm", e.friction_torque_nm)?;
        non_negative("engine.friction_torque_per_rpm_nm", e.friction_torque_per_rpm_nm)?;
        within("engine.starter_cutout_rpm", e.starter_cutout_rpm, 0.0, e.idle_speed_rpm)?;
        Ok(())
    }
}

impl TorqueConverterParams {
    /// Checks every value; the first problem found is returned with its key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let t = self;
        tab("torque_converter.speed_ratio", table::check_axis(&t.speed_ratio))?;
        tab("torque_converter.capacity_nm_s2_per_rad2", table::check_1d(&t.speed_ratio, &t.capacity_nm_s2_per_rad2))?;
        tab("torque_converter.torque_ratio", table::check_1d(&t.speed_ratio, &t.torque_ratio))?;
        for &tr in &t.torque_ratio {
            positive("torque_converter.torque_ratio", tr)?;
        }
        positive("torque_converter.pump_speed_floor_rad_s", t.pump_speed_floor_rad_s)?;
        Ok(())
    }
}

impl LockupClutchParams {
    /// Checks every value; the first problem found is returned with its key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let l = self;
        positive("lockup_clutch.friction_coefficient", l.friction_coefficient)?;
        positive("lockup_clutch.mean_radius_m", l.mean_radius_m)?;
        positive("lockup_clutch.friction_surfaces", l.friction_surfaces as f64)?;
        positive("lockup_clutch.threshold_speed_rad_s", l.threshold_speed_rad_s)?;
        positive("lockup_clutch.actuator_time_constant_s", l.actuator_time_constant_s)?;
        positive("lockup_clutch.max_force_n", l.max_force_n)?;
        Ok(())
    }
}

impl MotorGeneratorParams {
    /// Checks every value; the first problem found is returned with its key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let m = self;
        positive("motor_generator.torque_constant_nm_per_a", m.torque_constant_nm_per_a)?;
        positive("motor_generator.back_emf_constant_v_s_per_rad", m.back_emf_constant_v_s_per_rad)?;
        let (kt, kv) = (m.torque_constant_nm_per_a, m.back_emf_constant_v_s_per_rad);
        if libm::fabs(kt - kv) > 1e-9 * kv {
            return Err(ParamError {
                key: "motor_generator.torque_constant_nm_per_a",
                reason: ParamReason::Inconsistent(
                    "must equal back_emf_constant_v_s_per_rad: in SI units k_t = k_v, else eq. (1) makes or loses energy",
                ),
            });
        }
        positive("motor_generator.armature_resistance_ohm", m.armature_resistance_ohm)?;
        positive("motor_generator.inertia_kg_m2", m.inertia_kg_m2)?;
        non_negative("motor_generator.damping_nm_s_per_rad", m.damping_nm_s_per_rad)?;
        positive("motor_generator.rated_speed_rpm", m.rated_speed_rpm)?;
        positive("motor_generator.rated_power_kw", m.rated_power_kw)?;
        positive("motor_generator.max_current_a", m.max_current_a)?;
        positive("motor_generator.max_speed_rpm", m.max_speed_rpm)?;
        Ok(())
    }
}

impl MgDriveParams {
    /// Checks every value; the first problem found is returned with its key.
    pub fn validate(&self) -> Result<(), ParamError> {
        non_negative("mg_drive.switch_resistance_ohm", self.switch_resistance_ohm)?;
        within("mg_drive.switching_loss_fraction", self.switching_loss_fraction, 0.0, 0.2)?;
        within("mg_drive.max_duty", self.max_duty, 0.5, 1.0)?;
        Ok(())
    }
}

impl ServiceBrakeParams {
    /// Checks every value; the first problem found is returned with its key.
    pub fn validate(&self) -> Result<(), ParamError> {
        non_negative("service_brakes.max_torque_nm", self.max_torque_nm)?;
        within("service_brakes.front_share", self.front_share, 0.0, 1.0)?;
        positive("service_brakes.threshold_speed_rad_s", self.threshold_speed_rad_s)?;
        positive("service_brakes.actuator_time_constant_s", self.actuator_time_constant_s)?;
        Ok(())
    }
}

impl BatteryParams {
    /// Checks every value; the first problem found is returned with its key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let b = self;
        positive("battery.nominal_voltage_v", b.nominal_voltage_v)?;
        within("battery.alpha", b.alpha, 0.0, 0.99)?;
        within("battery.beta", b.beta, 0.0, 0.99)?;
        non_negative("battery.series_resistance_ohm", b.series_resistance_ohm)?;
        positive("battery.capacity_ah", b.capacity_ah)?;
        within("battery.initial_soc_pct", b.initial_soc_pct, 0.0, 100.0)?;
        within("battery.min_soc_pct", b.min_soc_pct, 0.0, 100.0)?;
        within("battery.max_soc_pct", b.max_soc_pct, b.min_soc_pct, 100.0)?;
        tab("battery.limit_soc_axis_pct", table::check_axis(&b.limit_soc_axis_pct))?;
        for (key, t) in [
            ("battery.discharge_current_limit_a", &b.discharge_current_limit_a),
            ("battery.charge_current_limit_a", &b.charge_current_limit_a),
            ("battery.discharge_power_limit_kw", &b.discharge_power_limit_kw),
            ("battery.charge_power_limit_kw", &b.charge_power_limit_kw),
        ] {
            tab(key, table::check_1d(&b.limit_soc_axis_pct, t))?;
            for &v in t.iter() {
                non_negative(key, v)?;
            }
        }
        Ok(())
    }
}

impl PsdParams {
    /// Checks every value; the first problem found is returned with its key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let p = self;
        within("psd.ring_to_sun_ratio", p.ring_to_sun_ratio, 1.01, 10.0)?;
        positive("psd.sun_inertia_kg_m2", p.sun_inertia_kg_m2)?;
        positive("psd.carrier_inertia_kg_m2", p.carrier_inertia_kg_m2)?;
        positive("psd.ring_inertia_kg_m2", p.ring_inertia_kg_m2)?;
        non_negative("psd.bearing_damping_nm_s_per_rad", p.bearing_damping_nm_s_per_rad)?;
        Ok(())
    }
}

impl DrivelineParams {
    /// Checks every value; the first problem found is returned with its key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let d = self;
        positive("driveline.propeller_shaft_stiffness_nm_per_rad", d.propeller_shaft_stiffness_nm_per_rad)?;
        non_negative("driveline.propeller_shaft_damping_nm_s_per_rad", d.propeller_shaft_damping_nm_s_per_rad)?;
        positive("driveline.final_drive_ratio", d.final_drive_ratio)?;
        non_negative("driveline.final_drive_inertia_kg_m2", d.final_drive_inertia_kg_m2)?;
        non_negative("driveline.wheel_bearing_damping_nm_s_per_rad", d.wheel_bearing_damping_nm_s_per_rad)?;
        Ok(())
    }
}

impl WheelParams {
    /// Checks every value; the first problem found is returned with its key.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("wheel.inertia_kg_m2", self.inertia_kg_m2)?;
        positive("wheel.dynamic_radius_m", self.dynamic_radius_m)?;
        Ok(())
    }
}

impl TyreParams {
    /// Checks every value; the first problem found is returned with its key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let y = self;
        positive("tyre.stiffness_factor_b", y.stiffness_factor_b)?;
        positive("tyre.shape_factor_c", y.shape_factor_c)?;
        positive("tyre.peak_factor_d", y.peak_factor_d)?;
        within("tyre.curvature_factor_e", y.curvature_factor_e, -10.0, 1.0)?;
        positive("tyre.slip_speed_floor_m_s", y.slip_speed_floor_m_s)?;
        within("tyre.rolling_resistance_coefficient", y.rolling_resistance_coefficient, 0.0, 0.5)?;
        Ok(())
    }
}

impl VehicleBodyParams {
    /// Checks every value; the first problem found is returned with its key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let v = self;
        positive("vehicle.mass_kg", v.mass_kg)?;
        positive("vehicle.frontal_area_m2", v.frontal_area_m2)?;
        non_negative("vehicle.drag_coefficient", v.drag_coefficient)?;
        positive("vehicle.wheelbase_m", v.wheelbase_m)?;
        within("vehicle.rear_axle_load_share", v.rear_axle_load_share, 0.0, 1.0)?;
        non_negative("vehicle.air_density_kg_m3", v.air_density_kg_m3)?;
        positive("vehicle.gravity_m_s2", v.gravity_m_s2)?;
        Ok(())
    }
}

impl VehicleParams {
    /// Checks every section; the first problem found is returned with its key.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.engine.validate()?;
        self.torque_converter.validate()?;
        self.lockup_clutch.validate()?;
        self.motor_generator.validate()?;
        self.mg_drive.validate()?;
        self.battery.validate()?;
        self.psd.validate()?;
        band(
            &[
                "sun_band.friction_coefficient",
                "sun_band.wrap_angle_deg",
                "sun_band.drum_radius_m",
                "sun_band.threshold_speed_rad_s",
                "sun_band.actuator_time_constant_s",
                "sun_band.max_force_n",
            ],
            &self.sun_band,
        )?;
        band(
            &[
                "ring_band.friction_coefficient",
                "ring_band.wrap_angle_deg",
                "ring_band.drum_radius_m",
                "ring_band.threshold_speed_rad_s",
                "ring_band.actuator_time_constant_s",
                "ring_band.max_force_n",
            ],
            &self.ring_band,
        )?;

        self.driveline.validate()?;
        self.wheel.validate()?;
        self.tyre.validate()?;
        self.vehicle.validate()?;
        self.service_brakes.validate()?;
        self.solver.validate()
    }
}

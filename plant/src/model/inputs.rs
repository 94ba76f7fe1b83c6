//! What comes into the plant: the actuators (ECU_ActuatorCommand), the
//! road and air (DRIVER_Environment), and why a step may be refused.

/// The MG switch: the paper "either electrifies or grounds the motor
/// generator circuit". Electrified, the drive follows the armature current
/// command whatever its sign; Forward and Reverse name Table 1's intent
/// (generating in Charging, motoring backwards in Synergy), which the ECU's
/// current regulator carries out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum MgSwitch {
    /// Terminals shorted: the armature closes through its resistance.
    #[default]
    Grounded,
    /// Electrified, Table 1's Charging: the MG generates into the battery.
    Forward,
    /// Electrified, Table 1's Synergy: the MG reacts the carrier's torque
    /// (MG speed negative once the car moves).
    Reverse,
}

/// What the controller commands (ECU_ActuatorCommand).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Actuators {
    /// Commanded tension force of the sun-side band, BB2.
    pub sun_band_force_n: f64,
    /// Commanded tension force of the ring-side band, BB1.
    pub ring_band_force_n: f64,
    /// Engine throttle, 0..=100.
    pub throttle_pct: f64,
    /// MG switch.
    pub mg_switch: MgSwitch,
    /// Commanded apply force of the converter's lock-up clutch.
    pub lockup_force_n: f64,
    /// Armature current the MG's drive is to follow (ECU_MgCommand),
    /// positive motoring forwards.
    pub mg_current_cmd_a: f64,
    /// The driver's brake pedal, 0..=100 (DRIVER_Command, through the
    /// hydraulics).
    pub brake_pedal_pct: f64,
    /// Wheel torque the ECU takes by regeneration (ECU_MgCommand): the
    /// friction brakes apply the pedal's demand less this.
    pub regen_brake_torque_nm: f64,
    /// Ignition (ECU_ActuatorCommand.EngineRunCmd): off cuts fuel and spark,
    /// the engine spins down; switched on at standstill the starter cranks it.
    pub ignition_on: bool,
}

impl Actuators {
    /// The safe defaults: bands released, MG grounded, throttle closed.
    pub const SAFE: Actuators = Actuators {
        sun_band_force_n: 0.0,
        ring_band_force_n: 0.0,
        throttle_pct: 0.0,
        mg_switch: MgSwitch::Grounded,
        lockup_force_n: 0.0,
        mg_current_cmd_a: 0.0,
        brake_pedal_pct: 0.0,
        regen_brake_torque_nm: 0.0,
        ignition_on: true,
    };
}

impl Default for Actuators {
    /// [`Actuators::SAFE`]: the engine idling, everything else released.
    fn default() -> Self {
        Actuators::SAFE
    }
}

/// Road and air (DRIVER_Environment).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Environment {
    /// Grade, rise over run, percent.
    pub grade_pct: f64,
    /// Air velocity V_D, positive in the direction of travel (tail wind).
    pub wind_speed_mps: f64,
}

/// Why a step was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StepError {
    /// An input is NaN or infinite: named.
    BadInput(&'static str),
    /// The step produced a NaN or infinity (the state is left unchanged).
    NotFinite,
    /// The linear system of the step is singular.
    Singular,
}

impl core::error::Error for StepError {}

impl core::fmt::Display for StepError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            StepError::BadInput(what) => write!(f, "input {what} is not a finite number"),
            StepError::NotFinite => write!(f, "the step produced a non-finite value; state kept"),
            StepError::Singular => write!(f, "the step's linear system is singular"),
        }
    }
}

//! The coupled HEV model and its integrator.
//!
//! Degrees of freedom (generalised velocities `v`):
//!
//! | index | what | unit |
//! |---|---|---|
//! | [`ENGINE`] | crankshaft = converter pump, ω_e | rad/s |
//! | [`CARRIER`] | PSD carrier = converter turbine, ω_c | rad/s |
//! | [`RING`] | PSD ring, ω_r | rad/s |
//! | [`REAR`] | rear (driven) wheels, Ω | rad/s |
//! | [`FRONT`] | front wheels | rad/s |
//! | [`BODY`] | vehicle speed V_x | m/s |
//!
//! The sun (and the MG on it) has no coordinate of its own: eq. (7) is a
//! holonomic constraint, ω_s = (1 + ξ) ω_c − ξ ω_r, eliminated exactly. The
//! sun's inertia enters the mass matrix through it, so sun, carrier and ring
//! accelerate together from one linear solve.
//!
//! One step solves `(M − dt·J) Δv = dt·Q(v)` (linearly implicit Euler: the
//! stiff parts — band friction near standstill, tyre slip at low speed,
//! shaft stiffness — are stable at any step). The propeller shaft's spring
//! uses the trapezoidal rule and the DC machine the midpoint rule, so they
//! neither create nor lose energy numerically. Every element's applied
//! force, times the midpoint velocity of the point it acts on, is booked as
//! its power: the energy accounts add up to the change in stored energy
//! (see [`EnergyAccounts`]).
//!
//! Invariant: a step that would leave a NaN or an infinity anywhere in the
//! state returns [`StepError::NotFinite`] and leaves the state as it was.
use nalgebra::{SMatrix, SVector};

use crate::params::VehicleParams;
use crate::table::{interp1, interp2};
use crate::units::{RAD_S_PER_RPM, rad_s_to_rpm};

/// Engine (converter pump) index in the velocity vector.
pub const ENGINE: usize = 0;
/// Carrier (converter turbine).
pub const CARRIER: usize = 1;
/// Ring.
pub const RING: usize = 2;
/// Rear wheels.
pub const REAR: usize = 3;
/// Front wheels.
pub const FRONT: usize = 4;
/// Vehicle body.
pub const BODY: usize = 5;
/// Number of degrees of freedom.
pub const DOF: usize = 6;

type Vec6 = SVector<f64, DOF>;
type Mat6 = SMatrix<f64, DOF, DOF>;

/// The MG switch: the paper "either electrifies or grounds the motor
/// generator circuit". A DC machine on a battery needs a polarity too.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum MgSwitch {
    /// Terminals shorted: the armature closes through its resistance.
    #[default]
    Grounded,
    /// On the battery, forward polarity: generates above its no-load speed
    /// (Charging), motors below it.
    Forward,
    /// On the battery, reverse polarity: motors backwards (Synergy, MG speed
    /// negative).
    Reverse,
}

/// What the controller commands (ECU_ActuatorCommand).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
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
}

impl Actuators {
    /// The safe defaults: bands released, MG grounded, throttle closed.
    pub const SAFE: Actuators = Actuators {
        sun_band_force_n: 0.0,
        ring_band_force_n: 0.0,
        throttle_pct: 0.0,
        mg_switch: MgSwitch::Grounded,
        lockup_force_n: 0.0,
    };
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
    pub battery_resistance_loss_j: f64,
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
            + self.battery_resistance_loss_j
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
    /// Whether every value is finite (the invariant of [`Plant::step`]).
    pub fn is_finite(&self) -> bool {
        self.v.iter().all(|x| x.is_finite())
            && [
                self.shaft_twist_rad,
                self.sun_band_force_n,
                self.ring_band_force_n,
                self.lockup_force_n,
                self.soc,
                self.fuel_used_g,
                self.distance_m,
                self.time_s,
            ]
            .iter()
            .all(|x| x.is_finite())
    }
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
}

/// Quantities derived once from the parameters.
#[derive(Clone, Debug)]
struct Derived {
    xi: f64,
    /// ω_s = a ω_c + b ω_r.
    sun_a: f64,
    sun_b: f64,
    mass: Mat6,
    sun_band_gain_m: f64,
    ring_band_gain_m: f64,
    lockup_gain_m: f64,
    fz_rear_n: f64,
    fz_front_n: f64,
    /// d/dω of the rolling-resistance moment's tanh, 1/(rad/s).
    rolling_sharpness: f64,
}

/// The plant: parameters, state, energy accounts.
#[derive(Clone, Debug)]
pub struct Plant {
    params: VehicleParams,
    d: Derived,
    state: State,
    initial: State,
    energy: EnergyAccounts,
    outputs: Outputs,
}

/// A linear element along one direction `g`: force `f0 + df·(gᵀΔv)`.
#[derive(Clone, Copy)]
struct Lin {
    g: Vec6,
    f0: f64,
    df: f64,
}

impl Lin {
    fn applied(&self, dv: &Vec6) -> f64 {
        self.f0 + self.df * self.g.dot(dv)
    }
}

/// Adds an element's force and (weighted) stiffness to the step's system.
fn add(q: &mut Vec6, jac: &mut Mat6, l: &Lin, weight: f64) {
    *q += l.g * l.f0;
    *jac += l.g * l.g.transpose() * (l.df * weight);
}

fn band_gain_m(b: &crate::params::BrakeBandParams) -> f64 {
    let phi = b.wrap_angle_deg.to_radians();
    (libm::exp(b.friction_coefficient * phi) - 1.0) * b.drum_radius_m
}

impl Plant {
    /// A plant at rest with the engine at idle. The parameters must have
    /// passed [`VehicleParams::validate`].
    pub fn new(params: VehicleParams) -> Self {
        let d = Self::derive(&params);
        let mut v = [0.0; DOF];
        v[ENGINE] = params.engine.idle_speed_rpm * RAD_S_PER_RPM;
        let state = State {
            v,
            shaft_twist_rad: 0.0,
            sun_band_force_n: 0.0,
            ring_band_force_n: 0.0,
            lockup_force_n: 0.0,
            soc: params.battery.initial_soc_pct / 100.0,
            fuel_used_g: 0.0,
            distance_m: 0.0,
            time_s: 0.0,
        };
        let mut plant =
            Plant { params, d, state, initial: state, energy: EnergyAccounts::default(), outputs: Outputs::default() };
        plant.outputs = plant.evaluate_outputs();
        plant
    }

    fn derive(p: &VehicleParams) -> Derived {
        let xi = p.psd.ring_to_sun_ratio;
        let (a, b) = (1.0 + xi, -xi);
        let j_sun = p.psd.sun_inertia_kg_m2 + p.motor_generator.inertia_kg_m2;
        let mut m = Mat6::zeros();
        m[(ENGINE, ENGINE)] = p.engine.inertia_kg_m2;
        m[(CARRIER, CARRIER)] = p.psd.carrier_inertia_kg_m2 + a * a * j_sun;
        m[(CARRIER, RING)] = a * b * j_sun;
        m[(RING, CARRIER)] = a * b * j_sun;
        m[(RING, RING)] = p.psd.ring_inertia_kg_m2 + b * b * j_sun;
        m[(REAR, REAR)] = 2.0 * p.wheel.inertia_kg_m2 + p.driveline.final_drive_inertia_kg_m2;
        m[(FRONT, FRONT)] = 2.0 * p.wheel.inertia_kg_m2;
        m[(BODY, BODY)] = p.vehicle.mass_kg;
        let weight = p.vehicle.mass_kg * p.vehicle.gravity_m_s2;
        Derived {
            xi,
            sun_a: a,
            sun_b: b,
            mass: m,
            sun_band_gain_m: band_gain_m(&p.sun_band),
            ring_band_gain_m: band_gain_m(&p.ring_band),
            lockup_gain_m: p.lockup_clutch.friction_coefficient
                * p.lockup_clutch.mean_radius_m
                * p.lockup_clutch.friction_surfaces as f64,
            fz_rear_n: weight * p.vehicle.rear_axle_load_share,
            fz_front_n: weight * (1.0 - p.vehicle.rear_axle_load_share),
            rolling_sharpness: 1.0 / 0.5,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &VehicleParams {
        &self.params
    }

    /// The state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The energy accounts since the start.
    pub fn energy(&self) -> &EnergyAccounts {
        &self.energy
    }

    /// The signals of the last step.
    pub fn outputs(&self) -> &Outputs {
        &self.outputs
    }

    /// ω_s from eq. (7).
    pub fn sun_speed_rad_s(&self) -> f64 {
        self.d.sun_a * self.state.v[CARRIER] + self.d.sun_b * self.state.v[RING]
    }

    /// Kinetic energy of every inertia and the vehicle, ½ vᵀ M v.
    pub fn kinetic_energy_j(&self) -> f64 {
        let v = Vec6::from(self.state.v);
        0.5 * v.dot(&(self.d.mass * v))
    }

    /// Potential energy in the propeller shaft.
    pub fn spring_energy_j(&self) -> f64 {
        0.5 * self.params.driveline.propeller_shaft_stiffness_nm_per_rad
            * (self.state.shaft_twist_rad * self.state.shaft_twist_rad)
    }

    /// Energy balance residual: sources − (Δstored + losses), joules.
    pub fn energy_residual_j(&self) -> f64 {
        let e = &self.energy;
        let v0 = Vec6::from(self.initial.v);
        let ke0 = 0.5 * v0.dot(&(self.d.mass * v0));
        let pe0 = 0.5
            * self.params.driveline.propeller_shaft_stiffness_nm_per_rad
            * (self.initial.shaft_twist_rad * self.initial.shaft_twist_rad);
        e.engine_j + e.battery_chemical_j
            - (self.kinetic_energy_j() - ke0)
            - (self.spring_energy_j() - pe0)
            - e.losses_j()
    }

    /// Replaces the state (e.g. a coast-down that starts at speed); refuses a
    /// state with a non-finite value. Energy accounts restart from it.
    pub fn set_state(&mut self, state: State) -> Result<(), StepError> {
        if !state.is_finite() {
            return Err(StepError::NotFinite);
        }
        self.state = state;
        self.initial = state;
        self.energy = EnergyAccounts::default();
        Ok(())
    }

    /// Sets the state of charge (0..=1), e.g. for a scenario's start.
    pub fn set_soc(&mut self, soc: f64) {
        if soc.is_finite() {
            self.state.soc = soc.clamp(0.0, 1.0);
        }
    }

    /// Battery open-circuit voltage, eq. (2).
    pub fn open_circuit_voltage_v(&self, soc: f64) -> f64 {
        let b = &self.params.battery;
        let q = 1.0 - soc.clamp(0.0, 1.0);
        b.nominal_voltage_v * (1.0 - b.alpha * q / (1.0 - b.beta * q))
    }

    /// Engine brake torque at a speed and pedal: map (Fig. 3), idle governor,
    /// fuel-cut limiter. Returns (torque, effective throttle).
    pub fn engine_torque_nm(&self, speed_rad_s: f64, pedal_pct: f64) -> (f64, f64) {
        let e = &self.params.engine;
        let rpm = rad_s_to_rpm(speed_rad_s);
        let pedal = pedal_pct.clamp(0.0, 100.0);
        // Idle governor over the idle range of the pedal.
        let range = e.idle_range_throttle_pct;
        let (set_rpm, authority) = if range > 0.0 {
            let frac = (pedal / range).min(1.0);
            let set = e.idle_speed_rpm + (e.idle_range_limit_rpm - e.idle_speed_rpm) * frac;
            let auth = (1.0 - (pedal - range).max(0.0) / range).clamp(0.0, 1.0);
            (set, auth)
        } else {
            (e.idle_speed_rpm, 1.0)
        };
        let gov = (e.governor_gain_pct_per_rpm * (set_rpm - rpm)).clamp(0.0, e.governor_max_throttle_pct * authority);
        let throttle = pedal.max(gov).min(100.0);
        let mut torque = interp2(&e.speed_axis_rpm, &e.throttle_axis_pct, &e.torque_map_nm, rpm.max(0.0), throttle);
        // Fuel-cut limiter: ramp to the closed-throttle curve above max speed.
        let over = ((rpm - e.max_speed_rpm) / e.fuel_cut_band_rpm).clamp(0.0, 1.0);
        if over > 0.0 {
            let closed = interp2(&e.speed_axis_rpm, &e.throttle_axis_pct, &e.torque_map_nm, rpm, 0.0);
            torque += over * (closed - torque);
        }
        if speed_rad_s < 0.0 {
            // A stopped engine does not run backwards: strong friction.
            torque = -50.0 * speed_rad_s;
        }
        (torque, throttle)
    }

    /// Fuel flow at a speed and brake torque, from the BSFC map. Below the
    /// map's lowest torque the flow follows the Willans line down to zero at
    /// the friction torque; no fuel at zero pedal above idle (fuel cut on
    /// overrun) and none at the limiter.
    pub fn fuel_rate_g_per_s(&self, speed_rad_s: f64, torque_nm: f64, throttle_pct: f64) -> f64 {
        let e = &self.params.engine;
        if speed_rad_s <= 0.0 {
            return 0.0;
        }
        let rpm = rad_s_to_rpm(speed_rad_s);
        if rpm >= e.max_speed_rpm + e.fuel_cut_band_rpm || throttle_pct <= 0.0 {
            return 0.0;
        }
        let t_min = e.bsfc_torque_axis_nm[0];
        let flow = |t: f64| {
            interp2(&e.bsfc_speed_axis_rpm, &e.bsfc_torque_axis_nm, &e.bsfc_map_g_per_kwh, rpm, t) * t * speed_rad_s
                / 3.6e6
        };
        if torque_nm >= t_min {
            flow(torque_nm)
        } else {
            // Friction torque at this speed: where the closed-throttle map is.
            let friction = -interp2(&e.speed_axis_rpm, &e.throttle_axis_pct, &e.torque_map_nm, rpm, 0.0);
            let friction = friction.max(0.1);
            flow(t_min) * ((torque_nm + friction) / (t_min + friction)).max(0.0)
        }
    }

    /// Converter pump and turbine torques (Fig. 4).
    pub fn converter_torques_nm(&self, pump_rad_s: f64, turbine_rad_s: f64) -> (f64, f64) {
        let t = &self.params.torque_converter;
        let floor = t.pump_speed_floor_rad_s;
        let sr = turbine_rad_s / pump_rad_s.max(floor);
        let c = interp1(&t.speed_ratio, &t.capacity_nm_s2_per_rad2, sr);
        let tr = interp1(&t.speed_ratio, &t.torque_ratio, sr);
        let pump = c * pump_rad_s * libm::fabs(pump_rad_s);
        (pump, tr * pump)
    }

    /// Advances by `params.solver.step_s` with `substeps` integrator steps.
    pub fn advance(&mut self, act: &Actuators, env: &Environment) -> Result<(), StepError> {
        let n = self.params.solver.substeps;
        let dt = self.params.solver.step_s / n as f64;
        for _ in 0..n {
            self.step(dt, act, env)?;
        }
        Ok(())
    }

    /// One integrator step of `dt_s`.
    pub fn step(&mut self, dt_s: f64, act: &Actuators, env: &Environment) -> Result<(), StepError> {
        for (name, v) in [
            ("sun_band_force_n", act.sun_band_force_n),
            ("ring_band_force_n", act.ring_band_force_n),
            ("throttle_pct", act.throttle_pct),
            ("lockup_force_n", act.lockup_force_n),
            ("grade_pct", env.grade_pct),
            ("wind_speed_mps", env.wind_speed_mps),
            ("dt_s", dt_s),
        ] {
            if !v.is_finite() {
                return Err(StepError::BadInput(name));
            }
        }
        if dt_s <= 0.0 {
            return Err(StepError::BadInput("dt_s"));
        }
        let p = &self.params;
        let d = &self.d;
        let s0 = self.state;
        let v = Vec6::from(s0.v);
        let mut next = s0;

        // Band actuators: first-order lag, exact for a held command.
        let lag = |applied: f64, cmd: f64, max: f64, tau: f64| {
            applied + (cmd.clamp(0.0, max) - applied) * (1.0 - libm::exp(-dt_s / tau))
        };
        next.sun_band_force_n =
            lag(s0.sun_band_force_n, act.sun_band_force_n, p.sun_band.max_force_n, p.sun_band.actuator_time_constant_s);
        next.ring_band_force_n = lag(
            s0.ring_band_force_n,
            act.ring_band_force_n,
            p.ring_band.max_force_n,
            p.ring_band.actuator_time_constant_s,
        );
        next.lockup_force_n = lag(
            s0.lockup_force_n,
            act.lockup_force_n,
            p.lockup_clutch.max_force_n,
            p.lockup_clutch.actuator_time_constant_s,
        );

        let mut q = Vec6::zeros();
        let mut jac = Mat6::zeros();
        let unit = |i: usize| {
            let mut g = Vec6::zeros();
            g[i] = 1.0;
            g
        };
        let g_sun = {
            let mut g = Vec6::zeros();
            g[CARRIER] = d.sun_a;
            g[RING] = d.sun_b;
            g
        };
        let w_sun = g_sun.dot(&v);

        // --- engine (Fig. 3): slope by central difference, governor included.
        let h = 0.5;
        let (t_e, throttle_eff) = self.engine_torque_nm(v[ENGINE], act.throttle_pct);
        let slope_e = (self.engine_torque_nm(v[ENGINE] + h, act.throttle_pct).0
            - self.engine_torque_nm(v[ENGINE] - h, act.throttle_pct).0)
            / (2.0 * h);
        let engine = Lin { g: unit(ENGINE), f0: t_e, df: slope_e.min(0.0) };
        add(&mut q, &mut jac, &engine, 1.0);

        // --- torque converter: pump torque on the engine, turbine torque on the carrier.
        let (tp, tt) = self.converter_torques_nm(v[ENGINE], v[CARRIER]);
        let hc = 0.05;
        let (tp_e, tt_e) = self.converter_torques_nm(v[ENGINE] + hc, v[CARRIER]);
        let (tp_c, tt_c) = self.converter_torques_nm(v[ENGINE], v[CARRIER] + hc);
        let conv_f0 = [-tp, tt];
        let conv_jac = [[-(tp_e - tp) / hc, -(tp_c - tp) / hc], [(tt_e - tt) / hc, (tt_c - tt) / hc]];
        q[ENGINE] += conv_f0[0];
        q[CARRIER] += conv_f0[1];
        let conv_idx = [ENGINE, CARRIER];
        for (r, &ri) in conv_idx.iter().enumerate() {
            for (c, &ci) in conv_idx.iter().enumerate() {
                jac[(ri, ci)] += conv_jac[r][c];
            }
        }

        // Friction of a band or clutch, eq. (8)'s shape, opposing slip; linearly implicit.
        let band = |force: f64, gain: f64, w: f64, w_th: f64| {
            let th = libm::tanh(4.0 * w / w_th);
            let tmax = force * gain;
            (-tmax * th, -tmax * 4.0 / w_th * (1.0 - th * th))
        };

        // --- lock-up clutch: friction between pump (engine) and turbine (carrier).
        let mut g_lu = Vec6::zeros();
        g_lu[ENGINE] = 1.0;
        g_lu[CARRIER] = -1.0;
        let (f_lu, df_lu) =
            band(next.lockup_force_n, d.lockup_gain_m, g_lu.dot(&v), p.lockup_clutch.threshold_speed_rad_s);
        let lockup = Lin { g: g_lu, f0: f_lu, df: df_lu };
        add(&mut q, &mut jac, &lockup, 1.0);

        // --- DC motor-generator, eq. (1), on the sun; midpoint rule.
        let mg = &p.motor_generator;
        let v_oc = self.open_circuit_voltage_v(s0.soc);
        let r_b = p.battery.series_resistance_ohm;
        let (polarity, r_loop) = match act.mg_switch {
            MgSwitch::Grounded => (0.0, mg.armature_resistance_ohm),
            MgSwitch::Forward => (1.0, mg.armature_resistance_ohm + r_b),
            MgSwitch::Reverse => (-1.0, mg.armature_resistance_ohm + r_b),
        };
        let k = mg.torque_constant_nm_per_a;
        // I_arm = (polarity·V_oc − k ω)/R; the battery supplies I_b = polarity·I_arm.
        let mut i_arm0 = (polarity * v_oc - k * w_sun) / r_loop;
        let mut di_dw = -k / r_loop;
        let i_b0 = polarity * i_arm0;
        let soc_pct = s0.soc * 100.0;
        let contactor_open = polarity != 0.0
            && ((i_b0 > 0.0 && soc_pct <= p.battery.min_soc_pct) || (i_b0 < 0.0 && soc_pct >= p.battery.max_soc_pct));
        if contactor_open {
            // The pack's own protection opens the circuit.
            i_arm0 = 0.0;
            di_dw = 0.0;
        }
        let mg_lin =
            Lin { g: g_sun, f0: k * i_arm0 - mg.damping_nm_s_per_rad * w_sun, df: k * di_dw - mg.damping_nm_s_per_rad };
        add(&mut q, &mut jac, &mg_lin, 0.5);

        // --- brake bands, eq. (8), opposing rotation; linearly implicit.
        let (f_sb, df_sb) = band(next.sun_band_force_n, d.sun_band_gain_m, w_sun, p.sun_band.threshold_speed_rad_s);
        let sun_band = Lin { g: g_sun, f0: f_sb, df: df_sb };
        add(&mut q, &mut jac, &sun_band, 1.0);
        let (f_rb, df_rb) =
            band(next.ring_band_force_n, d.ring_band_gain_m, v[RING], p.ring_band.threshold_speed_rad_s);
        let ring_band = Lin { g: unit(RING), f0: f_rb, df: df_rb };
        add(&mut q, &mut jac, &ring_band, 1.0);

        // --- bearing damping (sun, carrier, ring, wheels).
        let c_psd = p.psd.bearing_damping_nm_s_per_rad;
        let c_wb = p.driveline.wheel_bearing_damping_nm_s_per_rad;
        let dampers = [
            Lin { g: g_sun, f0: -c_psd * w_sun, df: -c_psd },
            Lin { g: unit(CARRIER), f0: -c_psd * v[CARRIER], df: -c_psd },
            Lin { g: unit(RING), f0: -c_psd * v[RING], df: -c_psd },
            Lin { g: unit(REAR), f0: -c_wb * v[REAR], df: -c_wb },
            Lin { g: unit(FRONT), f0: -c_wb * v[FRONT], df: -c_wb },
        ];
        for l in &dampers {
            add(&mut q, &mut jac, l, 1.0);
        }

        // --- propeller shaft: u = ω_r − i ω_w; spring (trapezoidal) + damper.
        let i_fd = p.driveline.final_drive_ratio;
        let mut g_sh = Vec6::zeros();
        g_sh[RING] = 1.0;
        g_sh[REAR] = -i_fd;
        let u0 = g_sh.dot(&v);
        let k_sh = p.driveline.propeller_shaft_stiffness_nm_per_rad;
        let c_sh = p.driveline.propeller_shaft_damping_nm_s_per_rad;
        let spring = Lin { g: g_sh, f0: -k_sh * (s0.shaft_twist_rad + 0.5 * dt_s * u0), df: -k_sh * dt_s / 4.0 };
        add(&mut q, &mut jac, &spring, 1.0);
        let shaft_damper = Lin { g: g_sh, f0: -c_sh * u0, df: -c_sh };
        add(&mut q, &mut jac, &shaft_damper, 1.0);

        // --- tyres, eq. (11) and the force-slip curve; wheels eq. (10).
        let r = p.wheel.dynamic_radius_m;
        let tyre = |w: f64, vx: f64, fz: f64| -> (f64, f64, f64, f64) {
            let ty = &p.tyre;
            let rw = r * w;
            let (den, dden_dw, dden_dv) = {
                let (a, b, fl) = (libm::fabs(rw), libm::fabs(vx), ty.slip_speed_floor_m_s);
                if a >= b && a >= fl {
                    (a, r * rw.signum(), 0.0)
                } else if b >= fl {
                    (b, 0.0, vx.signum())
                } else {
                    (fl, 0.0, 0.0)
                }
            };
            let s = (rw - vx) / den;
            let ds_dw = (r * den - (rw - vx) * dden_dw) / (den * den);
            let ds_dv = (-den - (rw - vx) * dden_dv) / (den * den);
            let x = ty.stiffness_factor_b * s;
            let phi = x - ty.curvature_factor_e * (x - libm::atan(x));
            let ang = ty.shape_factor_c * libm::atan(phi);
            let f = ty.peak_factor_d * fz * libm::sin(ang);
            let dphi_dx = 1.0 - ty.curvature_factor_e * (1.0 - 1.0 / (1.0 + x * x));
            let df_ds = ty.peak_factor_d * fz * libm::cos(ang) * ty.shape_factor_c / (1.0 + phi * phi)
                * dphi_dx
                * ty.stiffness_factor_b;
            (f, df_ds * ds_dw, df_ds * ds_dv, s)
        };
        let (fr, dfr_dw, dfr_dv, slip_r) = tyre(v[REAR], v[BODY], d.fz_rear_n);
        let (ff, dff_dw, dff_dv, slip_f) = tyre(v[FRONT], v[BODY], d.fz_front_n);
        // Force on the body F, moment on the wheel −F r.
        let tyre_terms = [(REAR, fr, dfr_dw, dfr_dv), (FRONT, ff, dff_dw, dff_dv)];
        for &(wi, f, dfw, dfv) in &tyre_terms {
            q[wi] -= f * r;
            q[BODY] += f;
            jac[(wi, wi)] -= dfw * r;
            jac[(wi, BODY)] -= dfv * r;
            jac[(BODY, wi)] += dfw;
            jac[(BODY, BODY)] += dfv;
        }
        // Rolling resistance: a moment f F_z r_d at each axle, opposing rotation.
        let f_roll = p.tyre.rolling_resistance_coefficient;
        let roll = |wi: usize, fz: f64| {
            let th = libm::tanh(v[wi] * d.rolling_sharpness);
            let m = f_roll * fz * r;
            Lin { g: unit(wi), f0: -m * th, df: -m * d.rolling_sharpness * (1.0 - th * th) }
        };
        let roll_r = roll(REAR, d.fz_rear_n);
        let roll_f = roll(FRONT, d.fz_front_n);
        add(&mut q, &mut jac, &roll_r, 1.0);
        add(&mut q, &mut jac, &roll_f, 1.0);

        // --- vehicle body, eq. (9): aero drag against the air speed, grade.
        let vb = &p.vehicle;
        let v_air = v[BODY] - env.wind_speed_mps;
        let k_aero = 0.5 * vb.air_density_kg_m3 * vb.drag_coefficient * vb.frontal_area_m2;
        let aero =
            Lin { g: unit(BODY), f0: -k_aero * v_air * libm::fabs(v_air), df: -2.0 * k_aero * libm::fabs(v_air) };
        add(&mut q, &mut jac, &aero, 1.0);
        let beta = libm::atan(env.grade_pct / 100.0);
        let grade = Lin { g: unit(BODY), f0: -vb.mass_kg * vb.gravity_m_s2 * libm::sin(beta), df: 0.0 };
        add(&mut q, &mut jac, &grade, 1.0);

        // --- solve (M − dt J) Δv = dt q.
        let a = d.mass - jac * dt_s;
        let rhs = q * dt_s;
        let dv = a.lu().solve(&rhs).ok_or(StepError::Singular)?;
        let v1 = v + dv;
        let vm = (v + v1) * 0.5;
        if !dv.iter().all(|x| x.is_finite()) {
            return Err(StepError::NotFinite);
        }

        // --- energy: each element's applied force times its midpoint velocity.
        let pw = |l: &Lin| l.applied(&dv) * l.g.dot(&vm) * dt_s;
        let mut e = self.energy;
        let engine_work = pw(&engine);
        e.engine_j += engine_work;
        let conv_applied = [
            conv_f0[0] + conv_jac[0][0] * dv[ENGINE] + conv_jac[0][1] * dv[CARRIER],
            conv_f0[1] + conv_jac[1][0] * dv[ENGINE] + conv_jac[1][1] * dv[CARRIER],
        ];
        e.converter_loss_j -= (conv_applied[0] * vm[ENGINE] + conv_applied[1] * vm[CARRIER]) * dt_s;
        // MG at the midpoint: torque, current, and where the battery's energy went.
        let w_sun_mid = g_sun.dot(&vm);
        let i_arm = i_arm0 + di_dw * (w_sun_mid - w_sun);
        let i_b = polarity * i_arm;
        e.battery_chemical_j += v_oc * i_b * dt_s;
        e.armature_loss_j += i_arm * i_arm * mg.armature_resistance_ohm * dt_s;
        if polarity != 0.0 {
            e.battery_resistance_loss_j += i_b * i_b * r_b * dt_s;
        }
        e.damping_loss_j += mg.damping_nm_s_per_rad * w_sun_mid * w_sun_mid * dt_s;
        // Balance of the machine (k_t = k_v): V_oc I_b = I² R + T ω + γ ω²,
        // so its mechanical power is accounted for by the lines above.
        e.sun_band_loss_j -= pw(&sun_band);
        e.lockup_clutch_loss_j -= pw(&lockup);
        e.ring_band_loss_j -= pw(&ring_band);
        for l in &dampers {
            e.damping_loss_j -= pw(l);
        }
        e.damping_loss_j -= pw(&shaft_damper);
        for &(wi, f, dfw, dfv) in &tyre_terms {
            let fa = f + dfw * dv[wi] + dfv * dv[BODY];
            e.tyre_slip_loss_j -= fa * (vm[BODY] - r * vm[wi]) * dt_s;
        }
        e.rolling_resistance_j -= pw(&roll_r) + pw(&roll_f);
        e.aero_j -= pw(&aero);
        e.grade_j -= pw(&grade);
        let t_shaft = -(spring.applied(&dv) + shaft_damper.applied(&dv));
        let wheel_power = t_shaft * i_fd * vm[REAR];
        e.wheel_drive_j += wheel_power.max(0.0) * dt_s;

        // --- the rest of the state.
        next.v = [v1[0], v1[1], v1[2], v1[3], v1[4], v1[5]];
        next.shaft_twist_rad = s0.shaft_twist_rad + dt_s * g_sh.dot(&vm);
        next.soc = (s0.soc - i_b * dt_s / (3600.0 * p.battery.capacity_ah)).clamp(0.0, 1.0);
        let fuel_rate = self.fuel_rate_g_per_s(v[ENGINE], t_e, throttle_eff);
        next.fuel_used_g = s0.fuel_used_g + fuel_rate * dt_s;
        next.distance_m = s0.distance_m + vm[BODY] * dt_s;
        next.time_s = s0.time_s + dt_s;
        if !next.is_finite() {
            return Err(StepError::NotFinite);
        }
        let out = Outputs {
            engine_torque_nm: engine.applied(&dv),
            effective_throttle_pct: throttle_eff,
            mg_torque_nm: k * i_arm,
            mg_current_a: i_arm,
            battery_open_circuit_v: v_oc,
            battery_voltage_v: if polarity != 0.0 { v_oc - r_b * i_b } else { v_oc },
            battery_current_a: i_b,
            sun_band_torque_nm: sun_band.applied(&dv),
            ring_band_torque_nm: ring_band.applied(&dv),
            slip_rear: slip_r,
            slip_front: slip_f,
            fuel_rate_g_per_s: fuel_rate,
            shaft_torque_nm: t_shaft,
        };
        self.state = next;
        self.energy = e;
        self.outputs = out;
        Ok(())
    }

    fn evaluate_outputs(&self) -> Outputs {
        let v_oc = self.open_circuit_voltage_v(self.state.soc);
        Outputs { battery_open_circuit_v: v_oc, battery_voltage_v: v_oc, ..Outputs::default() }
    }

    /// The state as the DBC's signals see it.
    pub fn sample(&self) -> Sample {
        let s = &self.state;
        let o = &self.outputs;
        let w_sun = self.sun_speed_rad_s();
        Sample {
            time_s: s.time_s,
            engine_speed_rpm: rad_s_to_rpm(s.v[ENGINE]),
            engine_torque_nm: o.engine_torque_nm,
            turbine_speed_rpm: rad_s_to_rpm(s.v[CARRIER]),
            mg_speed_rpm: rad_s_to_rpm(w_sun),
            mg_torque_nm: o.mg_torque_nm,
            mg_current_a: o.mg_current_a,
            sun_speed_rpm: rad_s_to_rpm(w_sun),
            carrier_speed_rpm: rad_s_to_rpm(s.v[CARRIER]),
            ring_speed_rpm: rad_s_to_rpm(s.v[RING]),
            rear_wheel_speed_rpm: rad_s_to_rpm(s.v[REAR]),
            front_wheel_speed_rpm: rad_s_to_rpm(s.v[FRONT]),
            vehicle_speed_kph: s.v[BODY] * 3.6,
            soc_pct: s.soc * 100.0,
            battery_voltage_v: o.battery_voltage_v,
            battery_current_a: o.battery_current_a,
            sun_band_force_n: s.sun_band_force_n,
            ring_band_force_n: s.ring_band_force_n,
            sun_band_torque_nm: o.sun_band_torque_nm,
            ring_band_torque_nm: o.ring_band_torque_nm,
            slip_rear: o.slip_rear,
            fuel_rate_g_per_s: o.fuel_rate_g_per_s,
            fuel_used_g: s.fuel_used_g,
            distance_m: s.distance_m,
        }
    }

    /// Ring-to-sun ratio ξ in use.
    pub fn ring_to_sun_ratio(&self) -> f64 {
        self.d.xi
    }
}

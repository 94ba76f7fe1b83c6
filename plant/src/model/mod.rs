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
//! One file per element, each giving its terms for the step and booking
//! its own work:
//!
//! | element | paper | file |
//! |---|---|---|
//! | engine: map, idle governor, fuel-cut limiter, BSFC | Fig. 3 | `engine.rs` |
//! | torque converter | Fig. 4 | `converter.rs` |
//! | brake bands BB1, BB2 and the lock-up clutch | eq. (8) | `friction.rs` |
//! | DC motor-generator, its switch and its drive (H-bridge) | eq. (1) | `mg.rs` |
//! | friction service brakes at the wheels | eq. (8)'s shape | `brakes.rs` |
//! | battery | eq. (2) | `battery.rs` |
//! | power split device | eq. (7) | the coordinates here (`g_sun`, the mass matrix) |
//! | driveline: bearings, propeller shaft, final drive | eq. (10) | `driveline.rs` |
//! | tyres and rolling resistance | eq. (11) | `tyres.rs` |
//! | vehicle body: aero drag, grade | eq. (9) | `body.rs` |
//!
//! `system.rs` holds the linear system; `step` assembles the terms, solves,
//! and books. Each element gives the step its force and the force's
//! derivatives (the maps' cell slopes for the engine and the converter, a
//! secant for friction); the numerical shapes (friction sharpness, rolling
//! ramp, a stalled engine's damping) are [`crate::params::SolverParams`].
//!
//! Invariant: a step that would leave a NaN or an infinity anywhere in the
//! state returns [`StepError::NotFinite`] and leaves the state as it was.
mod battery;
mod body;
mod brakes;
mod converter;
mod driveline;
mod engine;
mod friction;
mod inputs;
mod lag;
mod mg;
mod state;
mod system;
mod tyres;

pub use inputs::{Actuators, Environment, MgSwitch, StepError};
pub use mg::DriveLimits;
pub use state::{ElementForces, EnergyAccounts, Outputs, Sample, State};

use crate::params::VehicleParams;
use crate::table::{Hint, Memo};
use crate::units::{RAD_S_PER_RPM, rad_s_to_rpm};
use friction::band_gain_m;
use system::{Band, Dir, Mat6, System, Vec6};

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

/// Quantities derived once from the parameters.
#[derive(Clone, Debug)]
struct Derived {
    xi: f64,
    /// ω_s = a ω_c + b ω_r.
    sun_a: f64,
    sun_b: f64,
    mass: Mat6,
    /// `mass` on its band (the solve's form; see `system::CHAIN`).
    mass_band: Band,
    sun_band_gain_m: f64,
    ring_band_gain_m: f64,
    lockup_gain_m: f64,
    fz_rear_n: f64,
    fz_front_n: f64,
    /// d/dω of the rolling-resistance moment's tanh, 1/(rad/s).
    rolling_sharpness: f64,
    /// k / ω_th of the friction law (`friction.rs`): lock-up clutch, sun
    /// band, ring band, service brakes.
    friction_sharpness_s_per_rad: [f64; 4],
    /// SOC moved by one coulomb: 1 / (3600 · capacity in A·h).
    soc_per_coulomb: f64,
}

/// What a step of a given length keeps from the last one: the first-order
/// actuators' factors `1 − e^{−dt/τ}` (the same bits each time, so computed
/// once per step length) and the grade's force (once per grade).
#[derive(Clone, Copy, Debug)]
struct StepCache {
    dt_bits: u64,
    /// Sun band, ring band, lock-up clutch, service brakes.
    lag: [f64; 4],
    grade_bits: u64,
    grade_force_n: f64,
}

impl StepCache {
    /// Nothing cached (no step is NaN long).
    const EMPTY: StepCache =
        StepCache { dt_bits: f64::NAN.to_bits(), lag: [0.0; 4], grade_bits: f64::NAN.to_bits(), grade_force_n: 0.0 };
}

/// Where each table's last look-up landed ([`crate::table::Hint`]): where
/// the next search starts, never what it finds.
#[derive(Clone, Debug, Default)]
struct Hints {
    /// The engine map's speed and throttle axes (Fig. 3).
    engine_speed: Hint,
    engine_throttle: Memo,
    /// The BSFC map's speed and torque axes.
    bsfc_speed: Hint,
    bsfc_torque: Memo,
    /// The converter's speed ratio (Fig. 4).
    converter_ratio: Hint,
    /// The battery limits' SOC axis.
    battery_soc: Hint,
}

/// The plant: parameters, state, energy accounts.
#[derive(Clone, Debug)]
pub struct Plant {
    params: VehicleParams,
    d: Derived,
    cache: StepCache,
    hints: Hints,
    state: State,
    initial: State,
    energy: EnergyAccounts,
    outputs: Outputs,
}

/// Every element's contribution to one step, in the order they are
/// assembled (the order is part of the result, as floating-point sums are).
struct Terms {
    engine: engine::EngineTerm,
    converter: converter::ConverterTerm,
    friction: friction::FrictionTerms,
    mg: mg::MgTerm,
    brakes: brakes::BrakeTerms,
    driveline: driveline::DrivelineTerms,
    tyres: tyres::TyreTerms,
    body: body::BodyTerms,
}

impl Terms {
    /// The step's linear system, element by element.
    fn assemble(&self) -> System {
        let mut sys = System::new();
        sys.add(&self.engine.lin, 1.0);
        self.converter.add_to(&mut sys);
        sys.add(&self.friction.lockup, 1.0);
        sys.add(&self.mg.lin, 0.5);
        sys.add(&self.friction.sun_band, 1.0);
        sys.add(&self.friction.ring_band, 1.0);
        sys.add(&self.brakes.rear, 1.0);
        sys.add(&self.brakes.front, 1.0);
        for l in &self.driveline.dampers {
            sys.add(l, 1.0);
        }
        sys.add(&self.driveline.spring, 1.0);
        sys.add(&self.driveline.shaft_damper, 1.0);
        self.tyres.add_forces_to(&mut sys);
        sys.add(&self.tyres.roll_rear, 1.0);
        sys.add(&self.tyres.roll_front, 1.0);
        sys.add(&self.body.aero, 1.0);
        sys.add(&self.body.grade, 1.0);
        sys
    }
}

/// Refuses a non-finite input or step, naming it.
fn check_inputs(dt_s: f64, act: &Actuators, env: &Environment) -> Result<(), StepError> {
    let inputs = [
        act.sun_band_force_n,
        act.ring_band_force_n,
        act.throttle_pct,
        act.lockup_force_n,
        act.mg_current_cmd_a,
        act.brake_pedal_pct,
        act.regen_brake_torque_nm,
        env.grade_pct,
        env.wind_speed_mps,
        dt_s,
    ];
    if state::all_finite(&inputs) && dt_s > 0.0 {
        return Ok(());
    }
    // Something is wrong: name the first input that is.
    for (name, v) in [
        ("sun_band_force_n", act.sun_band_force_n),
        ("ring_band_force_n", act.ring_band_force_n),
        ("throttle_pct", act.throttle_pct),
        ("lockup_force_n", act.lockup_force_n),
        ("mg_current_cmd_a", act.mg_current_cmd_a),
        ("brake_pedal_pct", act.brake_pedal_pct),
        ("regen_brake_torque_nm", act.regen_brake_torque_nm),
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
    Ok(())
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
            service_brake_torque_nm: 0.0,
            ignition_on: true,
            cranking: false,
            soc: params.battery.initial_soc_pct / 100.0,
            fuel_used_g: 0.0,
            distance_m: 0.0,
            time_s: 0.0,
        };
        let mut plant = Plant {
            params,
            d,
            cache: StepCache::EMPTY,
            hints: Hints::default(),
            state,
            initial: state,
            energy: EnergyAccounts::default(),
            outputs: Outputs::default(),
        };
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
            // the entries above are all in the band; a zero band would be
            // refused as singular at the first step, not solved wrong
            mass_band: Band::of(&m.transpose().into()).unwrap_or_default(),
            sun_band_gain_m: band_gain_m(&p.sun_band),
            ring_band_gain_m: band_gain_m(&p.ring_band),
            lockup_gain_m: p.lockup_clutch.friction_coefficient
                * p.lockup_clutch.mean_radius_m
                * p.lockup_clutch.friction_surfaces as f64,
            fz_rear_n: weight * p.vehicle.rear_axle_load_share,
            fz_front_n: weight * (1.0 - p.vehicle.rear_axle_load_share),
            rolling_sharpness: 1.0 / p.solver.rolling_ramp_rad_s,
            friction_sharpness_s_per_rad: [
                p.lockup_clutch.threshold_speed_rad_s,
                p.sun_band.threshold_speed_rad_s,
                p.ring_band.threshold_speed_rad_s,
                p.service_brakes.threshold_speed_rad_s,
            ]
            .map(|w_th| p.solver.friction_sharpness / w_th),
            soc_per_coulomb: 1.0 / (3600.0 * p.battery.capacity_ah),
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

    /// The body's speed V_x (what the speedometer shows).
    pub fn vehicle_speed_mps(&self) -> f64 {
        self.state.v[BODY]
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

    /// Direction of the sun's speed in the coordinates, eq. (7):
    /// ω_s = (1 + ξ) ω_c − ξ ω_r.
    fn g_sun(&self) -> Dir {
        Dir::pair(CARRIER, self.d.sun_a, RING, self.d.sun_b)
    }

    /// Recomputes what the cache holds if the step's length or the grade
    /// changed.
    fn refresh_cache(&mut self, dt_s: f64, env: &Environment) {
        let p = &self.params;
        if dt_s.to_bits() != self.cache.dt_bits {
            let factor = |tau: f64| 1.0 - libm::exp(-dt_s / tau);
            self.cache.lag = [
                factor(p.sun_band.actuator_time_constant_s),
                factor(p.ring_band.actuator_time_constant_s),
                factor(p.lockup_clutch.actuator_time_constant_s),
                factor(p.service_brakes.actuator_time_constant_s),
            ];
            self.cache.dt_bits = dt_s.to_bits();
        }
        if env.grade_pct.to_bits() != self.cache.grade_bits {
            self.cache.grade_force_n = self.grade_force_n(env.grade_pct);
            self.cache.grade_bits = env.grade_pct.to_bits();
        }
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

    /// One integrator step of `dt_s`: every element contributes its terms
    /// at the step's start, one linear solve gives Δv, every element books
    /// its work at the midpoint, then the state moves on.
    pub fn step(&mut self, dt_s: f64, act: &Actuators, env: &Environment) -> Result<(), StepError> {
        check_inputs(dt_s, act, env)?;
        self.refresh_cache(dt_s, env);
        let s0 = self.state;
        let v = Vec6::from(s0.v);
        let mut next = s0;
        let lag = self.cache.lag;
        self.lag_actuators(&mut next, &s0, act, [lag[0], lag[1], lag[2]]);
        self.lag_service_brakes(&mut next, &s0, act, lag[3]);
        self.ignition(&mut next, &s0, act);
        let t = Terms {
            engine: self.engine_term(&v, act.throttle_pct, next.ignition_on, next.cranking),
            converter: self.converter_term(&v),
            friction: self.friction_terms(&next, &v),
            mg: self.mg_term(act.mg_switch, act.mg_current_cmd_a, s0.soc, &v),
            brakes: self.brake_terms(&next, &v),
            driveline: self.driveline_terms(&s0, &v, dt_s),
            tyres: self.tyre_terms(&v),
            body: self.body_terms(&v, env),
        };
        let dv = t.assemble().solve(&self.d.mass_band, dt_s)?;
        let v1 = v + dv;
        let vm = (v + v1) * 0.5;
        if !dv.iter().all(|x| x.is_finite()) {
            return Err(StepError::NotFinite);
        }
        let w_sun_mid = self.g_sun().dot(&vm);
        let currents = t.mg.currents(self, w_sun_mid);
        let shaft_torque_nm = t.driveline.shaft_torque_nm(&dv);
        let energy = self.book(&t, &dv, &vm, currents, w_sun_mid, shaft_torque_nm, dt_s);
        next.v = [v1[0], v1[1], v1[2], v1[3], v1[4], v1[5]];
        next.shaft_twist_rad = s0.shaft_twist_rad + dt_s * t.driveline.shaft_direction().dot(&vm);
        next.soc = (s0.soc - currents.battery_a * dt_s * self.d.soc_per_coulomb).clamp(0.0, 1.0);
        // fuel at the point the engine's work is booked at (its applied
        // torque, the midpoint speed): fuel over work (Table 2's g/kWh) is
        // the BSFC map's there, and the rule is second order in dt. At the
        // step's start (first order) a 10 ms step put UDDS's fuel 0.63 %
        // above the 1 ms step's; at this point 0.0003 % (#33,
        // sim/tests/plant_step.rs)
        let fuel_rate = self.fuel_rate_g_per_s(vm[ENGINE], t.engine.lin.applied(&dv), t.engine.throttle_pct);
        next.fuel_used_g = s0.fuel_used_g + fuel_rate * dt_s;
        next.distance_m = s0.distance_m + vm[BODY] * dt_s;
        next.time_s = s0.time_s + dt_s;
        if !next.is_finite() {
            return Err(StepError::NotFinite);
        }
        self.outputs = self.step_outputs(&t, &dv, currents, fuel_rate, shaft_torque_nm);
        self.state = next;
        self.energy = energy;
        Ok(())
    }

    /// Every element's applied force times the midpoint velocity of the
    /// point it acts on, booked to its account: the energy balance.
    #[allow(clippy::too_many_arguments)]
    fn book(
        &self,
        t: &Terms,
        dv: &Vec6,
        vm: &Vec6,
        i: mg::MgCurrents,
        w_sun_mid: f64,
        shaft_torque_nm: f64,
        dt_s: f64,
    ) -> EnergyAccounts {
        let pw = |l: &system::Lin| l.work_j(dv, vm, dt_s);
        let mut e = self.energy;
        e.engine_j += pw(&t.engine.lin);
        e.converter_loss_j += t.converter.loss_j(dv, vm, dt_s);
        self.book_mg(&mut e, i, w_sun_mid, t.mg.v_oc, dt_s);
        e.service_brake_loss_j -= pw(&t.brakes.rear) + pw(&t.brakes.front);
        e.sun_band_loss_j -= pw(&t.friction.sun_band);
        e.lockup_clutch_loss_j -= pw(&t.friction.lockup);
        e.ring_band_loss_j -= pw(&t.friction.ring_band);
        for l in &t.driveline.dampers {
            e.damping_loss_j -= pw(l);
        }
        e.damping_loss_j -= pw(&t.driveline.shaft_damper);
        t.tyres.book_slip(&mut e.tyre_slip_loss_j, dv, vm, dt_s);
        e.rolling_resistance_j -= pw(&t.tyres.roll_rear) + pw(&t.tyres.roll_front);
        e.aero_j -= pw(&t.body.aero);
        e.grade_j -= pw(&t.body.grade);
        let wheel_power = shaft_torque_nm * self.params.driveline.final_drive_ratio * vm[REAR];
        e.wheel_drive_j += wheel_power.max(0.0) * dt_s;
        e
    }

    /// The signals of a step: applied forces at the solved Δv.
    fn step_outputs(
        &self,
        t: &Terms,
        dv: &Vec6,
        i: mg::MgCurrents,
        fuel_rate_g_per_s: f64,
        shaft_torque_nm: f64,
    ) -> Outputs {
        let p = &self.params;
        let (v_oc, i_b) = (t.mg.v_oc, i.battery_a);
        Outputs {
            engine_torque_nm: t.engine.lin.applied(dv),
            effective_throttle_pct: t.engine.throttle_pct,
            mg_torque_nm: p.motor_generator.torque_constant_nm_per_a * i.armature_a,
            mg_current_a: i.armature_a,
            battery_open_circuit_v: v_oc,
            battery_voltage_v: v_oc - p.battery.series_resistance_ohm * i_b,
            battery_current_a: i_b,
            mg_duty: i.duty,
            battery_discharge_limit_a: t.mg.discharge_limit_a,
            battery_charge_limit_a: t.mg.charge_limit_a,
            drive_limits: t.mg.limits,
            service_brake_torque_nm: t.brakes.rear.applied(dv).abs() + t.brakes.front.applied(dv).abs(),
            elements: {
                let [pump, turbine] = t.converter.applied(dv);
                let [rear_tyre, front_tyre] = t.tyres.applied(dv);
                state::ElementForces {
                    converter_pump_torque_nm: pump,
                    converter_turbine_torque_nm: turbine,
                    lockup_torque_nm: t.friction.lockup.applied(dv),
                    rear_brake_torque_nm: t.brakes.rear.applied(dv),
                    front_brake_torque_nm: t.brakes.front.applied(dv),
                    rear_tyre_force_n: rear_tyre,
                    front_tyre_force_n: front_tyre,
                }
            },
            sun_band_torque_nm: t.friction.sun_band.applied(dv),
            ring_band_torque_nm: t.friction.ring_band.applied(dv),
            slip_rear: t.tyres.slip_rear,
            slip_front: t.tyres.slip_front,
            fuel_rate_g_per_s,
            shaft_torque_nm,
        }
    }

    fn evaluate_outputs(&self) -> Outputs {
        let v_oc = self.open_circuit_voltage_v(self.state.soc);
        let (dis, chg) = self.battery_limits_a(self.state.soc);
        Outputs {
            battery_open_circuit_v: v_oc,
            battery_voltage_v: v_oc,
            battery_discharge_limit_a: dis,
            battery_charge_limit_a: chg,
            ..Outputs::default()
        }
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
            mg_duty: o.mg_duty,
            battery_discharge_limit_a: o.battery_discharge_limit_a,
            battery_charge_limit_a: o.battery_charge_limit_a,
            mg_drive_limited: o.drive_limits.limited(),
            service_brake_torque_nm: o.service_brake_torque_nm,
            elements: o.elements,
        }
    }

    /// Ring-to-sun ratio ξ in use.
    pub fn ring_to_sun_ratio(&self) -> f64 {
        self.d.xi
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The derived quantities against closed forms written here: the mass
    /// matrix is the kinetic energy's (eq. 7 eliminates the sun, ω_s =
    /// (1 + ξ) ω_c − ξ ω_r, so its inertia and the MG's appear in the
    /// carrier and ring rows), the axle loads, the clutch's gain, the
    /// friction sharpness and the SOC per coulomb (#32: cargo-mutants found
    /// these untested by the crate's own tests).
    #[test]
    fn the_derived_quantities_are_their_closed_forms() {
        let p = VehicleParams::paper();
        let plant = Plant::new(p.clone());
        let d = &plant.d;
        let xi = p.psd.ring_to_sun_ratio;
        let j_sun = p.psd.sun_inertia_kg_m2 + p.motor_generator.inertia_kg_m2;
        for v in
            [[100.0, 80.0, 50.0, 30.0, 12.0, 31.0], [-20.0, 5.0, -60.0, 7.0, 3.0, 6.5], [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]]
        {
            let (we, wc, wr, wrear, vb, wf) = (v[ENGINE], v[CARRIER], v[RING], v[REAR], v[BODY], v[FRONT]);
            let w_sun = (1.0 + xi) * wc - xi * wr;
            let kinetic = 0.5 * p.engine.inertia_kg_m2 * we * we
                + 0.5 * p.psd.carrier_inertia_kg_m2 * wc * wc
                + 0.5 * p.psd.ring_inertia_kg_m2 * wr * wr
                + 0.5 * j_sun * w_sun * w_sun
                + 0.5 * (2.0 * p.wheel.inertia_kg_m2 + p.driveline.final_drive_inertia_kg_m2) * wrear * wrear
                + 0.5 * 2.0 * p.wheel.inertia_kg_m2 * wf * wf
                + 0.5 * p.vehicle.mass_kg * vb * vb;
            let x = Vec6::from_row_slice(&v);
            let quadratic = 0.5 * (x.transpose() * d.mass * x)[(0, 0)];
            assert!((quadratic - kinetic).abs() <= 1e-9 * kinetic.max(1.0), "{v:?}: {quadratic} vs {kinetic}");
        }
        assert!((d.sun_a - (1.0 + xi)).abs() < 1e-15 && (d.sun_b + xi).abs() < 1e-15);
        let weight = p.vehicle.mass_kg * p.vehicle.gravity_m_s2;
        assert!((d.fz_rear_n + d.fz_front_n - weight).abs() < 1e-9);
        assert!((d.fz_rear_n - weight * p.vehicle.rear_axle_load_share).abs() < 1e-9);
        let l = &p.lockup_clutch;
        assert_eq!(d.lockup_gain_m, l.friction_coefficient * l.mean_radius_m * f64::from(l.friction_surfaces));
        assert_eq!(d.friction_sharpness_s_per_rad[1], p.solver.friction_sharpness / p.sun_band.threshold_speed_rad_s);
        assert_eq!(
            d.friction_sharpness_s_per_rad[3],
            p.solver.friction_sharpness / p.service_brakes.threshold_speed_rad_s
        );
        assert_eq!(d.rolling_sharpness * p.solver.rolling_ramp_rad_s, 1.0);
        // a 1 A·h battery loses 1 % of its charge in 36 s at 1 A
        assert!((d.soc_per_coulomb * 3600.0 * p.battery.capacity_ah - 1.0).abs() < 1e-15);
    }

    #[test]
    fn the_accessors_report_the_run() {
        let p = VehicleParams::paper();
        let mut plant = Plant::new(p.clone());
        let act = Actuators { sun_band_force_n: p.sun_band.max_force_n, throttle_pct: 30.0, ..Actuators::SAFE };
        for _ in 0..2000 {
            plant.advance(&act, &Environment::default()).unwrap();
        }
        // the engine has done work, and the car moves as its state says
        assert!(plant.energy().engine_j > 1000.0, "{:?}", plant.energy());
        assert!(plant.vehicle_speed_mps() > 1.0);
        assert_eq!(plant.vehicle_speed_mps(), plant.state().v[BODY]);
        // the stored energies are their closed forms at the state reached
        let (st, xi) = (*plant.state(), p.psd.ring_to_sun_ratio);
        let v = st.v;
        let w_sun = (1.0 + xi) * v[CARRIER] - xi * v[RING];
        let j_sun = p.psd.sun_inertia_kg_m2 + p.motor_generator.inertia_kg_m2;
        let kinetic = 0.5
            * (p.engine.inertia_kg_m2 * v[ENGINE] * v[ENGINE]
                + p.psd.carrier_inertia_kg_m2 * v[CARRIER] * v[CARRIER]
                + p.psd.ring_inertia_kg_m2 * v[RING] * v[RING]
                + j_sun * w_sun * w_sun
                + (2.0 * p.wheel.inertia_kg_m2 + p.driveline.final_drive_inertia_kg_m2) * v[REAR] * v[REAR]
                + 2.0 * p.wheel.inertia_kg_m2 * v[FRONT] * v[FRONT]
                + p.vehicle.mass_kg * v[BODY] * v[BODY]);
        assert!(
            (plant.kinetic_energy_j() - kinetic).abs() <= 1e-9 * kinetic,
            "{} vs {kinetic}",
            plant.kinetic_energy_j()
        );
        assert!(st.shaft_twist_rad.abs() > 1e-6, "the shaft is twisted under drive");
        let k = p.driveline.propeller_shaft_stiffness_nm_per_rad;
        let spring = k * st.shaft_twist_rad.powi(2) / 2.0;
        assert!(
            (plant.spring_energy_j() - spring).abs() <= 1e-12 * spring.max(1e-9),
            "{} vs {spring}",
            plant.spring_energy_j()
        );
        // the books balance: sources less what is stored and lost (by
        // construction: it sums the solve's own forces) ...
        let scale = plant.energy().engine_j;
        assert!(plant.energy_residual_j().abs() < 1e-9 * scale, "{}", plant.energy_residual_j());
        // ... also from a state with energy stored at the start
        let mut coasting = Plant::new(p.clone());
        coasting.set_state(st).unwrap();
        for _ in 0..500 {
            coasting.advance(&Actuators::SAFE, &Environment::default()).unwrap();
        }
        let lost = coasting.energy().losses_j();
        assert!(lost > 1000.0, "{lost}");
        assert!(coasting.energy_residual_j().abs() < 1e-9 * kinetic, "{}", coasting.energy_residual_j());
        // ... and with the battery a source (Synergy: the MG drives the sun)
        let mut synergy = Plant::new(p.clone());
        let act = Actuators {
            throttle_pct: 30.0,
            mg_switch: crate::MgSwitch::Reverse,
            mg_current_cmd_a: -150.0,
            ..Actuators::SAFE
        };
        for _ in 0..2000 {
            synergy.advance(&act, &Environment::default()).unwrap();
        }
        let e = synergy.energy();
        assert!(e.battery_chemical_j.abs() > 10.0, "{e:?}");
        assert!(synergy.energy_residual_j().abs() < 1e-9 * e.engine_j, "{}", synergy.energy_residual_j());
    }

    #[test]
    fn fuel_distance_and_charge_integrate_the_steps_rates() {
        // fuel is the sum of each step's rate times dt, distance of its
        // speed, and the SOC falls by the charge the battery gave (#32: the
        // crate's tests did not look, cargo-mutants found)
        let p = VehicleParams::paper();
        let mut plant = Plant::new(p.clone());
        let act = Actuators {
            throttle_pct: 30.0,
            mg_switch: crate::MgSwitch::Reverse,
            mg_current_cmd_a: -150.0,
            ..Actuators::SAFE
        };
        let dt = p.solver.step_s;
        let (mut fuel_g, mut distance_m, mut charge_c) = (0.0, 0.0, 0.0);
        let soc0 = plant.state().soc;
        for _ in 0..3000 {
            let v0 = plant.state().v[BODY];
            plant.advance(&act, &Environment::default()).unwrap();
            fuel_g += plant.outputs().fuel_rate_g_per_s * dt;
            distance_m += 0.5 * (v0 + plant.state().v[BODY]) * dt;
            charge_c += plant.outputs().battery_current_a * dt;
        }
        let st = plant.state();
        assert!(fuel_g > 0.1 && (st.fuel_used_g - fuel_g).abs() < 1e-9 * fuel_g, "{} vs {fuel_g}", st.fuel_used_g);
        assert!(
            distance_m > 1.0 && (st.distance_m - distance_m).abs() < 1e-9 * distance_m,
            "{} vs {distance_m}",
            st.distance_m
        );
        assert!(charge_c.abs() > 1.0, "{charge_c}");
        let soc_drop = charge_c / (3600.0 * p.battery.capacity_ah);
        assert!(((soc0 - st.soc) - soc_drop).abs() < 1e-12, "{} vs {soc_drop}", soc0 - st.soc);
        assert!((st.time_s - 3000.0 * dt).abs() < 1e-9);
    }

    /// The books the other tests leave at rest, against their own signals
    /// (#32: cargo-mutants' survivors in `Plant::book`): the grade's work is
    /// m g sin β times the distance, the wheels' drive the shaft's positive
    /// power, the service brakes' loss their torque times the wheels'
    /// speeds (their friction saturated at speed), and a slipping sun band,
    /// lock-up clutch and ring band lose energy, never make it.
    #[test]
    fn the_grade_wheel_brake_band_and_clutch_books_are_their_signals_integrals() {
        let p = VehicleParams::paper();
        let mut plant = Plant::new(p.clone());
        let dt = p.solver.step_s;
        let hill = Environment { grade_pct: 5.0, ..Environment::default() };
        let mg_sin = p.vehicle.mass_kg * p.vehicle.gravity_m_s2 * libm::sin(libm::atan(0.05));
        let fd = p.driveline.final_drive_ratio;
        let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-9);
        // ICE only up a 5 % hill for 4 s
        let drive = Actuators { sun_band_force_n: p.sun_band.max_force_n, throttle_pct: 40.0, ..Actuators::SAFE };
        let (mut grade_j, mut wheel_j) = (0.0, 0.0);
        for _ in 0..4000 {
            let v0 = plant.state().v;
            plant.advance(&drive, &hill).unwrap();
            let v1 = plant.state().v;
            grade_j += mg_sin * 0.5 * (v0[BODY] + v1[BODY]) * dt;
            wheel_j += (plant.outputs().shaft_torque_nm * fd * 0.5 * (v0[REAR] + v1[REAR])).max(0.0) * dt;
        }
        let e = *plant.energy();
        assert!(grade_j > 1000.0 && rel(e.grade_j, grade_j) < 1e-6, "{} vs {grade_j}", e.grade_j);
        assert!(wheel_j > 1000.0 && rel(e.wheel_drive_j, wheel_j) < 1e-6, "{} vs {wheel_j}", e.wheel_drive_j);
        // the sun band let slip (a thirtieth of its force) and the lock-up
        // clutch half applied while the converter slips: both lose
        let slip = Actuators {
            sun_band_force_n: p.sun_band.max_force_n / 30.0,
            lockup_force_n: p.lockup_clutch.max_force_n / 2.0,
            throttle_pct: 60.0,
            ..Actuators::SAFE
        };
        let before = *plant.energy();
        for _ in 0..1000 {
            let e0 = *plant.energy();
            plant.advance(&slip, &hill).unwrap();
            let e1 = *plant.energy();
            assert!(e1.sun_band_loss_j >= e0.sun_band_loss_j && e1.lockup_clutch_loss_j >= e0.lockup_clutch_loss_j);
        }
        let e = *plant.energy();
        assert!(e.sun_band_loss_j - before.sun_band_loss_j > 1.0, "{e:?}");
        assert!(e.lockup_clutch_loss_j - before.lockup_clutch_loss_j > 10.0, "{e:?}");
        // the brake pedal at speed, throttle off: the service brakes' loss
        // is their torque, split between the axles, times the wheels' speeds
        let brake = Actuators { sun_band_force_n: p.sun_band.max_force_n, brake_pedal_pct: 30.0, ..Actuators::SAFE };
        let before = plant.energy().service_brake_loss_j;
        let share = p.service_brakes.front_share;
        let mut brake_j = 0.0;
        for _ in 0..500 {
            let v0 = plant.state().v;
            plant.advance(&brake, &Environment::default()).unwrap();
            let v1 = plant.state().v;
            let (wr, wf) = (0.5 * (v0[REAR] + v1[REAR]), 0.5 * (v0[FRONT] + v1[FRONT]));
            brake_j += plant.outputs().service_brake_torque_nm * ((1.0 - share) * wr + share * wf) * dt;
        }
        let lost = plant.energy().service_brake_loss_j - before;
        assert!(brake_j > 1000.0 && rel(lost, brake_j) < 0.02, "{lost} vs {brake_j}");
        // the ring band dragged while the car rolls (the sun released): it
        // loses, never makes
        let drag = Actuators { ring_band_force_n: p.ring_band.max_force_n / 30.0, ..Actuators::SAFE };
        let before = plant.energy().ring_band_loss_j;
        for _ in 0..300 {
            let e0 = plant.energy().ring_band_loss_j;
            plant.advance(&drag, &Environment::default()).unwrap();
            assert!(plant.energy().ring_band_loss_j >= e0);
        }
        assert!(plant.energy().ring_band_loss_j - before > 1.0, "{:?}", plant.energy());
    }

    /// Before its first step a plant already reports its battery's
    /// open-circuit voltage (no current: the terminal's too) and its current
    /// limits at its SOC, and the ratio ξ it was made with (#32: the
    /// survivors in `evaluate_outputs` and `ring_to_sun_ratio`).
    #[test]
    fn a_new_plant_reports_its_battery_and_ratio_before_any_step() {
        let mut p = VehicleParams::paper();
        p.psd.ring_to_sun_ratio = 2.5;
        let plant = Plant::new(p.clone());
        let (o, soc) = (plant.outputs(), plant.state().soc);
        let v_oc = plant.open_circuit_voltage_v(soc);
        let (dis, chg) = plant.battery_limits_a(soc);
        assert!(v_oc > 100.0 && dis > 10.0 && chg > 10.0, "{v_oc} V, {dis} A, {chg} A");
        assert_eq!((o.battery_open_circuit_v, o.battery_voltage_v), (v_oc, v_oc));
        assert_eq!((o.battery_discharge_limit_a, o.battery_charge_limit_a), (dis, chg));
        assert_eq!(plant.ring_to_sun_ratio(), 2.5);
    }

    #[test]
    fn a_change_of_grade_reaches_the_step() {
        // the grade force is cached by the grade's bits: a new grade must
        // reach it, as a plant made on that grade has it
        let p = VehicleParams::paper();
        let act = Actuators { sun_band_force_n: p.sun_band.max_force_n, throttle_pct: 30.0, ..Actuators::SAFE };
        let (flat, hill) = (Environment::default(), Environment { grade_pct: 10.0, ..Environment::default() });
        let mut a = Plant::new(p.clone());
        for _ in 0..500 {
            a.advance(&act, &flat).unwrap();
        }
        let mut b = Plant::new(p.clone());
        b.set_state(*a.state()).unwrap();
        let mut c = Plant::new(p.clone());
        c.set_state(*a.state()).unwrap();
        for _ in 0..500 {
            a.advance(&act, &hill).unwrap();
            b.advance(&act, &hill).unwrap();
            c.advance(&act, &flat).unwrap();
        }
        assert_eq!(a.state().v, b.state().v);
        // 10 % for 0.5 s: m g sin(atan 0.1) / m = 0.976 m/s^2 of it, some 0.49 m/s
        let lost = c.state().v[BODY] - a.state().v[BODY];
        assert!((0.3..0.6).contains(&lost), "{lost} m/s");
    }
}

//! Checks that could fail: figures recomputed after a run from its logged
//! 10 ms signals and from closed forms, with formulas written here and not
//! taken from the model (road load from V, grade and mass; power as torque
//! times speed and V·I; kinetic energy from the logged speeds). Each states
//! its tolerance and why. `tests/audit.rs` runs them on deliberately broken
//! vehicle files (a 300 %-efficient converter, a converter whose overrun
//! has the wrong sign) and expects FAIL.
//!
//! The energy residual the plant books itself ([`crate::Plant::energy_residual_j`])
//! is *not* among them: it sums the very forces of the solve and holds by
//! construction (about 1e-14 whatever the physics).
use crate::model::Sample;
use crate::runs::run_open_loop;
use crate::table::interp2;
use crate::units::RAD_S_PER_RPM;
use crate::{Actuators, Environment, MgSwitch, StepError, VehicleParams};

/// One check: what was expected, what came out, the tolerance and its reason.
#[derive(Clone, Debug, PartialEq)]
pub struct Audit {
    /// What is checked.
    pub name: &'static str,
    /// The closed form or bound.
    pub expected: f64,
    /// What the run gave.
    pub simulated: f64,
    /// Largest accepted |simulated − expected| (or shortfall, for a bound).
    pub tolerance: f64,
    /// Why that tolerance.
    pub reason: &'static str,
    /// Within the tolerance.
    pub pass: bool,
}

impl core::fmt::Display for Audit {
    /// One row: name, expected, simulated, tolerance, PASS or FAIL.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "{:<84} {:>12.5} {:>12.5} {:>10.3e}  {}",
            self.name,
            self.expected,
            self.simulated,
            self.tolerance,
            if self.pass { "PASS" } else { "FAIL" }
        )
    }
}

/// The header over [`Audit`]'s rows.
pub const HEADER: &str = "check                                                                                    expected    simulated  tolerance  result";

/// ICE only (Table 1: the sun band holds the sun) at `throttle_pct`.
fn ice_only(p: &VehicleParams, throttle_pct: f64) -> Actuators {
    Actuators { sun_band_force_n: p.sun_band.max_force_n, throttle_pct, ..Actuators::SAFE }
}

/// Kinetic energy of the car from one logged sample: the body and every
/// rotating inertia at its logged speed.
fn kinetic_energy_j(p: &VehicleParams, x: &Sample) -> f64 {
    let w = |rpm: f64| rpm * RAD_S_PER_RPM;
    let v = x.vehicle_speed_kph / 3.6;
    let half = |j: f64, w: f64| 0.5 * j * w * w;
    0.5 * p.vehicle.mass_kg * v * v
        + half(p.engine.inertia_kg_m2, w(x.engine_speed_rpm))
        + half(p.psd.carrier_inertia_kg_m2, w(x.carrier_speed_rpm))
        + half(p.psd.ring_inertia_kg_m2, w(x.ring_speed_rpm))
        + half(p.psd.sun_inertia_kg_m2 + p.motor_generator.inertia_kg_m2, w(x.sun_speed_rpm))
        + half(2.0 * p.wheel.inertia_kg_m2 + p.driveline.final_drive_inertia_kg_m2, w(x.rear_wheel_speed_rpm))
        + half(2.0 * p.wheel.inertia_kg_m2, w(x.front_wheel_speed_rpm))
}

/// Road load at speed `v` (m/s) on `grade_pct`, still air: aerodynamic drag,
/// rolling resistance f·m·g, and the grade m·g·sin(atan(grade)).
pub fn road_load_n(p: &VehicleParams, v: f64, grade_pct: f64) -> f64 {
    let b = &p.vehicle;
    let aero = 0.5 * b.air_density_kg_m3 * b.drag_coefficient * b.frontal_area_m2 * v * v.abs();
    let rolling = if v.abs() > 0.05 {
        p.tyre.rolling_resistance_coefficient * b.mass_kg * b.gravity_m_s2 * v.signum()
    } else {
        0.0
    };
    aero + rolling + b.mass_kg * b.gravity_m_s2 * (grade_pct / 100.0).atan().sin()
}

/// Power-train balance from the logged signals: what the engine's shaft
/// (T_e·ω_e) and the battery's terminals (V·I) delivered must cover the
/// change in kinetic energy plus the road load's work. What is left is the
/// drivetrain's internal losses (converter, bands, bearings, tyre slip, the
/// MG's copper): never negative.
pub fn powertrain_balance(p: &VehicleParams, samples: &[Sample], grade_pct: f64) -> Audit {
    let mut sources = 0.0;
    let mut road = 0.0;
    for w in samples.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let dt = b.time_s - a.time_s;
        let pw = |x: &Sample| {
            x.engine_torque_nm * x.engine_speed_rpm * RAD_S_PER_RPM + x.battery_voltage_v * x.battery_current_a
        };
        sources += 0.5 * (pw(a) + pw(b)) * dt;
        let road_w = |x: &Sample| {
            let v = x.vehicle_speed_kph / 3.6;
            road_load_n(p, v, grade_pct) * v
        };
        road += 0.5 * (road_w(a) + road_w(b)) * dt;
    }
    let (first, last) = (samples.first().copied().unwrap_or_default(), samples.last().copied().unwrap_or_default());
    let stored = kinetic_energy_j(p, &last) - kinetic_energy_j(p, &first);
    let internal = sources - stored - road;
    let scale = sources.abs().max(stored.abs() + road.abs()).max(1.0);
    let tol = 0.02 * scale;
    Audit {
        name: "power-train balance: sources - (stored + road load) >= 0",
        expected: 0.0,
        simulated: internal / scale,
        tolerance: 0.02,
        reason: "the trapezoid rule over 10 ms samples of fast products (launch, band engagement) errs by well under 2 % of the run's energy",
        pass: internal >= -tol,
    }
}

/// One dissipative element's balance at a logged sample: the power it
/// takes from the parts it acts on (its applied torques or forces, logged
/// signed, times the logged speeds: −Σ T·ω), which must be a loss, and the
/// power through it (Σ |T·ω|), the scale of its tolerance.
struct Element {
    name: &'static str,
    /// (loss, throughput) at a sample, W.
    power_w: fn(&VehicleParams, &Sample) -> (f64, f64),
}

const W: f64 = RAD_S_PER_RPM;

/// The elements the per-element audit balances, each on its own.
const ELEMENTS: [Element; 8] = [
    Element {
        name: "torque converter: pump power in - turbine power out >= 0 at every sample",
        power_w: |_, x| {
            let (pe, tc) = (x.elements.converter_pump_torque_nm, x.elements.converter_turbine_torque_nm);
            let (we, wc) = (x.engine_speed_rpm * W, x.carrier_speed_rpm * W);
            (-(pe * we + tc * wc), (pe * we).abs() + (tc * wc).abs())
        },
    },
    Element {
        name: "lock-up clutch: torque x slip (engine - turbine) >= 0 at every sample",
        power_w: |_, x| {
            let t = x.elements.lockup_torque_nm;
            let (we, wc) = (x.engine_speed_rpm * W, x.carrier_speed_rpm * W);
            (-t * (we - wc), t.abs() * (we.abs() + wc.abs()))
        },
    },
    Element {
        name: "sun band: -torque x sun speed >= 0 at every sample",
        power_w: |_, x| {
            let p = x.sun_band_torque_nm * x.sun_speed_rpm * W;
            (-p, p.abs())
        },
    },
    Element {
        name: "ring band: -torque x ring speed >= 0 at every sample",
        power_w: |_, x| {
            let p = x.ring_band_torque_nm * x.ring_speed_rpm * W;
            (-p, p.abs())
        },
    },
    Element {
        name: "service brakes: -torque x wheel speed >= 0 at every sample",
        power_w: |_, x| {
            let r = x.elements.rear_brake_torque_nm * x.rear_wheel_speed_rpm * W;
            let f = x.elements.front_brake_torque_nm * x.front_wheel_speed_rpm * W;
            (-(r + f), r.abs() + f.abs())
        },
    },
    Element {
        name: "tyres: force x slip speed (r.w - V) >= 0 at every sample",
        power_w: |p, x| {
            let (r, v) = (p.wheel.dynamic_radius_m, x.vehicle_speed_kph / 3.6);
            let slip = |f: f64, rpm: f64| f * (r * rpm * W - v);
            let (a, b) = (
                slip(x.elements.rear_tyre_force_n, x.rear_wheel_speed_rpm),
                slip(x.elements.front_tyre_force_n, x.front_wheel_speed_rpm),
            );
            let through = |f: f64, rpm: f64| f.abs() * (r * (rpm * W).abs() + v.abs());
            (
                a + b,
                through(x.elements.rear_tyre_force_n, x.rear_wheel_speed_rpm)
                    + through(x.elements.front_tyre_force_n, x.front_wheel_speed_rpm),
            )
        },
    },
    Element {
        name: "MG armature and bridge: battery terminal power - shaft power >= 0 at every sample",
        power_w: |_, x| {
            let (e, m) = (x.battery_voltage_v * x.battery_current_a, x.mg_torque_nm * x.mg_speed_rpm * W);
            (e - m, e.abs() + m.abs())
        },
    },
    Element {
        name: "battery series resistance: (open-circuit - terminal voltage) x current >= 0 at every sample",
        power_w: |p, x| {
            let b = &p.battery;
            // eq. (2), written out here
            let q = 1.0 - (x.soc_pct / 100.0).clamp(0.0, 1.0);
            let ocv = b.nominal_voltage_v * (1.0 - b.alpha * q / (1.0 - b.beta * q));
            ((ocv - x.battery_voltage_v) * x.battery_current_a, (ocv * x.battery_current_a).abs())
        },
    },
];

/// Relative tolerance of the per-element balances: of the power through
/// the element at that sample.
const ELEMENT_TOLERANCE: f64 = 1e-3;
/// Their absolute floor, W: a band or clutch held still creeps at a
/// fraction of a rad/s, where torque x speed is a few watts either way.
const ELEMENT_FLOOR_W: f64 = 1.0;

/// Each element's energy lost over `samples` (the trapezoid rule over their
/// times; runs joined end to end count each joint as one sample), J: what
/// shows its balance is not vacuous (an element that never acts passes any
/// balance).
pub fn element_losses_j(p: &VehicleParams, samples: &[Sample]) -> Vec<(&'static str, f64)> {
    ELEMENTS
        .iter()
        .map(|e| {
            let lost = samples
                .windows(2)
                .filter(|w| w[1].time_s > w[0].time_s)
                .map(|w| 0.5 * ((e.power_w)(p, &w[0]).0 + (e.power_w)(p, &w[1]).0) * (w[1].time_s - w[0].time_s))
                .sum();
            (e.name, lost)
        })
        .collect()
}

/// The samples of the runs [`all`] balances the elements over.
pub fn element_runs(p: &VehicleParams) -> Result<Vec<Sample>, StepError> {
    let mut samples = Vec::new();
    for (_, act) in paper_settings(p) {
        samples.extend(run_open_loop(p, &act, &Environment::default(), 40.0, 0.01)?.samples);
    }
    samples.extend(engine_braking(p)?);
    samples.extend(service_braking(p)?);
    samples.extend(band_engagements(p)?);
    Ok(samples)
}

/// Every dissipative element's own balance over `samples`: at each one its
/// loss (its applied torques or forces, logged, times the logged speeds)
/// must not be negative beyond [`ELEMENT_TOLERANCE`] of the power through it
/// and [`ELEMENT_FLOOR_W`]. Unlike the power-train balance, which sums all
/// the losses, an element that makes energy over part of its range cannot
/// hide behind the others' losses. Reported: the worst sample's loss over
/// its tolerance (below -1 fails). The battery's holds by construction of
/// its logged terminal voltage (open-circuit less R.I, R validated
/// positive): it guards that signal's sign, not the physics.
pub fn element_balances(p: &VehicleParams, samples: &[Sample]) -> Vec<Audit> {
    ELEMENTS
        .iter()
        .map(|e| {
            let worst = samples
                .iter()
                .map(|x| {
                    let (loss, through) = (e.power_w)(p, x);
                    loss / (ELEMENT_TOLERANCE * through + ELEMENT_FLOOR_W)
                })
                .fold(f64::INFINITY, f64::min);
            Audit {
                name: e.name,
                expected: 0.0,
                simulated: worst,
                tolerance: 1.0,
                reason: "loss over (0.1 % of the power through the element + 1 W): the applied torques and the speeds of one sample",
                pass: worst >= -1.0,
            }
        })
        .collect()
}

/// The car's settled top speed in ICE only at `throttle_pct` against the
/// closed-form road-load balance at the logged shaft torque:
/// T_shaft·i_fd/r = road load + wheel bearings + m_eff·a (what is left of the
/// acceleration).
pub fn top_speed(p: &VehicleParams, throttle_pct: f64) -> Result<Audit, StepError> {
    let act = ice_only(p, throttle_pct);
    let r = run_open_loop(p, &act, &Environment::default(), 400.0, 0.1)?;
    let n = r.samples.len();
    let (a, b) = (r.samples[n - 11], r.samples[n - 1]);
    let accel = (b.vehicle_speed_kph - a.vehicle_speed_kph) / 3.6 / (b.time_s - a.time_s);
    let rr = p.wheel.dynamic_radius_m;
    let shaft = r.plant.outputs().shaft_torque_nm;
    let j_wheels = 4.0 * p.wheel.inertia_kg_m2 + p.driveline.final_drive_inertia_kg_m2;
    let m_eff = p.vehicle.mass_kg + j_wheels / (rr * rr);
    let drive_n = shaft * p.driveline.final_drive_ratio / rr - m_eff * accel;
    // Solve drive = road_load(V) + 2 c_b V / r² for V by bisection.
    let bearing = |v: f64| 2.0 * p.driveline.wheel_bearing_damping_nm_s_per_rad * v / (rr * rr);
    let (mut lo, mut hi) = (0.0, 150.0);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if road_load_n(p, mid, 0.0) + bearing(mid) < drive_n {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let expected = 0.5 * (lo + hi) * 3.6;
    let simulated = b.vehicle_speed_kph;
    Ok(Audit {
        name: "top speed in ICE only (km/h) against the road-load balance",
        expected,
        simulated,
        tolerance: 0.005 * expected.max(1.0),
        reason: "tyre slip at cruise is under 0.5 %: the wheel's speed and the body's differ by it",
        pass: (simulated - expected).abs() <= 0.005 * expected.max(1.0),
    })
}

/// The converter's stall speed: turbine held (both bands on, which locks
/// the carrier), full throttle, lock-up open. The engine settles where its
/// full-load torque equals the pump's C(0)·ω², i.e. ω = K(0)·√T with the
/// K-factor K = 1/√C.
pub fn converter_stall_speed(p: &VehicleParams) -> Result<Audit, StepError> {
    let act = Actuators {
        sun_band_force_n: p.sun_band.max_force_n,
        ring_band_force_n: p.ring_band.max_force_n,
        throttle_pct: 100.0,
        mg_switch: MgSwitch::Grounded,
        ..Actuators::SAFE
    };
    let r = run_open_loop(p, &act, &Environment::default(), 10.0, 0.1)?;
    let simulated = r.samples.last().map_or(0.0, |x| x.engine_speed_rpm);
    let tc = &p.torque_converter;
    let c0 = crate::table::interp1(&tc.speed_ratio, &tc.capacity_nm_s2_per_rad2, 0.0);
    let e = &p.engine;
    let full = |rpm: f64| interp2(&e.speed_axis_rpm, &e.throttle_axis_pct, &e.torque_map_nm, rpm, 100.0);
    let (mut lo, mut hi) = (e.idle_speed_rpm, e.max_speed_rpm);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        let w = mid * RAD_S_PER_RPM;
        if full(mid) > c0 * w * w {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let expected = 0.5 * (lo + hi);
    Ok(Audit {
        name: "converter stall speed (rpm) against its K-factor",
        expected,
        simulated,
        tolerance: 0.005 * expected,
        reason: "the carrier is held by two bands' friction (tanh): it creeps by well under 0.5 % of speed ratio",
        pass: (simulated - expected).abs() <= 0.005 * expected,
    })
}

/// The MG's no-load speed (eq. 1 at full duty, [`crate::checks::mg_no_load_speed`]).
pub fn mg_no_load(p: &VehicleParams) -> Result<Audit, StepError> {
    let c = crate::checks::mg_no_load_speed(p)?;
    Ok(Audit {
        name: "MG no-load speed (rpm), eq. (1) at full duty",
        expected: c.expected,
        simulated: c.simulated,
        tolerance: 1e-3 * c.expected.abs(),
        reason: "20 s settles the machine's ~0.1 s time constant; the steady balance is exact",
        pass: c.rel_error() <= 1e-3,
    })
}

/// Coast-down deceleration at 25 m/s ([`crate::checks::coast_down`]).
pub fn coast_down(p: &VehicleParams) -> Result<Audit, StepError> {
    let c = crate::checks::coast_down(p)?;
    Ok(Audit {
        name: "coast-down at 25 m/s (m/s2) against road load",
        expected: c.expected,
        simulated: c.simulated,
        tolerance: 0.01 * c.expected.abs(),
        reason: "speed falls 1 % over the 0.2 s window: road load at its mean speed is within 1 %",
        pass: c.rel_error() <= 0.01,
    })
}

/// Step halving: the engine-drive run's final speed with the step halved.
pub fn step_halving(p: &VehicleParams) -> Result<Audit, StepError> {
    let act = ice_only(p, 30.0);
    let a = run_open_loop(p, &act, &Environment::default(), 40.0, 0.1)?;
    let mut q = p.clone();
    q.solver.substeps *= 2;
    let b = run_open_loop(&q, &act, &Environment::default(), 40.0, 0.1)?;
    let (x, y) =
        (a.samples.last().map_or(0.0, |s| s.vehicle_speed_kph), b.samples.last().map_or(0.0, |s| s.vehicle_speed_kph));
    Ok(Audit {
        name: "step halving: engine drive's 40 s speed (km/h)",
        expected: y,
        simulated: x,
        tolerance: 0.005 * y.abs().max(1.0),
        reason: "first-order implicit Euler: halving the step moves the result by its own error; 0.5 % bounds it",
        pass: (x - y).abs() <= 0.005 * y.abs().max(1.0),
    })
}

/// ICE only from 90 km/h with the throttle closed for 20 s: the car drives
/// the engine through the converter in overrun (turbine faster than pump).
/// Sampled every 10 ms.
pub fn engine_braking(p: &VehicleParams) -> Result<Vec<Sample>, StepError> {
    let act = Actuators { sun_band_force_n: p.sun_band.max_force_n, ..Actuators::SAFE };
    from_90_kph(p, &act, 20.0, |_| {})
}

/// As [`engine_braking`], with the service brakes at 40 % of the pedal for
/// 8 s: down to a stop, held there.
pub fn service_braking(p: &VehicleParams) -> Result<Vec<Sample>, StepError> {
    let act = Actuators { sun_band_force_n: p.sun_band.max_force_n, brake_pedal_pct: 40.0, ..Actuators::SAFE };
    from_90_kph(p, &act, 8.0, |_| {})
}

/// The bands engaged while they slip, as a mode change engages them: the
/// sun band from 90 km/h with the engine and carrier at 1.5 times the ring's
/// speed (the sun spinning), released at the start; then the ring band
/// applied at a third of its force from 90 km/h (it brakes the car).
pub fn band_engagements(p: &VehicleParams) -> Result<Vec<Sample>, StepError> {
    use crate::model::{CARRIER, ENGINE};
    let sun = Actuators { sun_band_force_n: p.sun_band.max_force_n, ..Actuators::SAFE };
    let mut out = from_90_kph(p, &sun, 3.0, |st| {
        st.v[CARRIER] *= 1.5;
        st.v[ENGINE] = st.v[CARRIER];
        st.sun_band_force_n = 0.0;
    })?;
    let ring = Actuators { ring_band_force_n: p.ring_band.max_force_n / 3.0, ..Actuators::SAFE };
    out.extend(from_90_kph(p, &ring, 3.0, |st| st.sun_band_force_n = 0.0)?);
    Ok(out)
}

/// `act` for `duration_s` from 90 km/h in ICE only (the state as `edit`
/// leaves it), sampled every 10 ms.
fn from_90_kph(
    p: &VehicleParams,
    act: &Actuators,
    duration_s: f64,
    edit: impl FnOnce(&mut crate::model::State),
) -> Result<Vec<Sample>, StepError> {
    use crate::model::{BODY, CARRIER, ENGINE, FRONT, REAR, RING};
    let mut plant = crate::Plant::new(p.clone());
    let v = 25.0;
    let wheel = v / p.wheel.dynamic_radius_m;
    let ring = wheel * p.driveline.final_drive_ratio;
    let xi = p.psd.ring_to_sun_ratio;
    let mut st = *plant.state();
    st.v[BODY] = v;
    st.v[REAR] = wheel;
    st.v[FRONT] = wheel;
    st.v[RING] = ring;
    st.v[CARRIER] = ring * xi / (1.0 + xi);
    st.v[ENGINE] = st.v[CARRIER];
    st.sun_band_force_n = p.sun_band.max_force_n;
    edit(&mut st);
    plant.set_state(st)?;
    let env = Environment::default();
    let every = ((0.01 / p.solver.step_s).round() as usize).max(1);
    let mut out = vec![plant.sample()];
    for i in 1..=((duration_s / p.solver.step_s).round() as usize) {
        plant.advance(act, &env)?;
        if i % every == 0 {
            out.push(plant.sample());
        }
    }
    Ok(out)
}

/// Every check on a vehicle: the balance over the paper's three settings
/// (engine drive, recharge, synergy as open-loop actuators) and engine
/// braking; each dissipative element's own balance over those runs, a stop
/// on the service brakes and the bands engaged while slipping; the closed
/// forms, step halving.
pub fn all(p: &VehicleParams) -> Result<Vec<Audit>, StepError> {
    let env = Environment::default();
    let mut out = Vec::new();
    for (name, act) in paper_settings(p) {
        let r = run_open_loop(p, &act, &env, 40.0, 0.01)?;
        let mut a = powertrain_balance(p, &r.samples, 0.0);
        a.name = match name {
            "engine drive" => "power-train balance, engine drive: internal losses >= 0",
            "recharge" => "power-train balance, recharge: internal losses >= 0",
            _ => "power-train balance, synergy: internal losses >= 0",
        };
        out.push(a);
    }
    let mut a = powertrain_balance(p, &engine_braking(p)?, 0.0);
    a.name = "power-train balance, engine braking (converter in overrun): internal losses >= 0";
    out.push(a);
    out.extend(element_balances(p, &element_runs(p)?));
    out.push(top_speed(p, 30.0)?);
    out.push(converter_stall_speed(p)?);
    out.push(mg_no_load(p)?);
    out.push(coast_down(p)?);
    out.push(step_halving(p)?);
    Ok(out)
}

/// The paper's three settings as open-loop actuators: engine drive,
/// recharge, synergy.
fn paper_settings(p: &VehicleParams) -> [(&'static str, Actuators); 3] {
    [
        ("engine drive", ice_only(p, 30.0)),
        (
            "recharge",
            Actuators {
                ring_band_force_n: p.ring_band.max_force_n,
                lockup_force_n: p.lockup_clutch.max_force_n,
                throttle_pct: 5.0,
                mg_switch: MgSwitch::Forward,
                mg_current_cmd_a: -20.0,
                ..Actuators::SAFE
            },
        ),
        (
            "synergy",
            Actuators { throttle_pct: 30.0, mg_switch: MgSwitch::Reverse, mg_current_cmd_a: -150.0, ..Actuators::SAFE },
        ),
    ]
}

//! No NaN or infinity ever leaves a step, whatever the inputs.
use hev_plant::{Actuators, Environment, MgSwitch, Plant, StepError, VehicleParams};
use proptest::prelude::*;

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -1e4..1e4f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(-1e12),
        1 => Just(1e12),
    ]
}

fn switch() -> impl Strategy<Value = MgSwitch> {
    prop_oneof![Just(MgSwitch::Grounded), Just(MgSwitch::Forward), Just(MgSwitch::Reverse)]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn every_step_leaves_a_finite_state(
        cmds in prop::collection::vec((any_f64(), any_f64(), any_f64(), switch(), any_f64(), any_f64(), any_f64(), any_f64(), any::<bool>(), 1u32..400), 1..8)
    ) {
        let mut plant = Plant::new(VehicleParams::paper());
        for (sun, ring, thr, sw, lockup, grade, mg_a, brake, ignition_on, steps) in cmds {
            let act = Actuators {
                sun_band_force_n: sun,
                ring_band_force_n: ring,
                throttle_pct: thr,
                mg_switch: sw,
                lockup_force_n: lockup,
                mg_current_cmd_a: mg_a,
                brake_pedal_pct: brake,
                regen_brake_torque_nm: 0.0,
                ignition_on,
            };
            let env = Environment { grade_pct: grade.clamp(-30.0, 30.0), wind_speed_mps: 0.0 };
            for _ in 0..steps {
                let before = *plant.state();
                match plant.advance(&act, &env) {
                    Ok(()) => {}
                    Err(StepError::BadInput(_)) => {
                        prop_assert!(![sun, ring, thr, lockup, grade, mg_a, brake].iter().all(|x| x.is_finite()));
                        prop_assert_eq!(&before, plant.state());
                        break;
                    }
                    Err(e) => prop_assert!(false, "step failed: {e}"),
                }
                let s = plant.state();
                prop_assert!(s.v.iter().all(|x| x.is_finite()), "{s:?}");
                prop_assert!(s.soc.is_finite() && (0.0..=1.0).contains(&s.soc));
                prop_assert!(s.fuel_used_g.is_finite() && s.distance_m.is_finite());
                let o = plant.outputs();
                prop_assert!(o.engine_torque_nm.is_finite() && o.mg_current_a.is_finite() && o.battery_voltage_v.is_finite());
            }
        }
    }
}

/// Each input that is not a finite number is refused by its name, and the
/// state is kept; so is a step length that is not positive.
#[test]
fn a_step_refuses_each_non_finite_input_by_name() {
    type Set = fn(&mut Actuators, &mut Environment, &mut f64, f64);
    let inputs: [(&str, Set); 10] = [
        ("sun_band_force_n", |a, _, _, x| a.sun_band_force_n = x),
        ("ring_band_force_n", |a, _, _, x| a.ring_band_force_n = x),
        ("throttle_pct", |a, _, _, x| a.throttle_pct = x),
        ("lockup_force_n", |a, _, _, x| a.lockup_force_n = x),
        ("mg_current_cmd_a", |a, _, _, x| a.mg_current_cmd_a = x),
        ("brake_pedal_pct", |a, _, _, x| a.brake_pedal_pct = x),
        ("regen_brake_torque_nm", |a, _, _, x| a.regen_brake_torque_nm = x),
        ("grade_pct", |_, e, _, x| e.grade_pct = x),
        ("wind_speed_mps", |_, e, _, x| e.wind_speed_mps = x),
        ("dt_s", |_, _, dt, x| *dt = x),
    ];
    let mut plant = Plant::new(VehicleParams::paper());
    for (name, set) in inputs {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -f64::NAN] {
            let (mut act, mut env, mut dt_s) = (Actuators::SAFE, Environment::default(), 1e-3);
            set(&mut act, &mut env, &mut dt_s, bad);
            let before = *plant.state();
            assert_eq!(plant.step(dt_s, &act, &env), Err(StepError::BadInput(name)), "{name} = {bad}");
            assert_eq!(&before, plant.state());
        }
    }
    for dt_s in [0.0, -0.0, -1e-3, f64::MIN_POSITIVE - f64::MIN_POSITIVE] {
        let err = plant.step(dt_s, &Actuators::SAFE, &Environment::default());
        assert_eq!(err, Err(StepError::BadInput("dt_s")), "dt_s = {dt_s}");
    }
    assert!(plant.step(1e-3, &Actuators::SAFE, &Environment::default()).is_ok());
}

/// A step depends only on the state, the inputs and its length: what the
/// plant keeps from one step to the next (the actuators' lag factors, the
/// grade's force) follows a change of step length or of grade. A plant that
/// has been stepping at one length and grade, and a fresh plant given the
/// same state, take the same step at another length and grade, bit for bit.
#[test]
fn a_step_after_a_change_of_length_or_grade_is_a_fresh_plants_step() {
    let params = VehicleParams::paper();
    let act = Actuators {
        sun_band_force_n: 2000.0,
        throttle_pct: 40.0,
        lockup_force_n: 500.0,
        brake_pedal_pct: 5.0,
        ..Actuators::default()
    };
    let mut running = Plant::new(params.clone());
    let flat = Environment::default();
    for _ in 0..500 {
        running.step(1e-3, &act, &flat).expect("steps");
    }
    let bits = |p: &Plant| -> Vec<u64> {
        let s = p.state();
        s.v.iter()
            .chain([s.sun_band_force_n, s.lockup_force_n, s.service_brake_torque_nm, s.fuel_used_g].iter())
            .map(|x| x.to_bits())
            .collect()
    };
    for (dt_s, grade_pct) in [(5e-4, 0.0), (5e-4, 6.0), (1e-3, 6.0), (1e-3, -3.0)] {
        let mut fresh = Plant::new(params.clone());
        fresh.set_state(*running.state()).expect("a finite state");
        let env = Environment { grade_pct, ..Environment::default() };
        running.step(dt_s, &act, &env).expect("steps");
        fresh.step(dt_s, &act, &env).expect("steps");
        assert_eq!(bits(&running), bits(&fresh), "dt {dt_s} s, grade {grade_pct} %");
    }
}

/// The drive keeps the battery within the BMS's limits when the command
/// asks for more: the armature current is cut to where the battery current
/// meets the limit at the step's start (the closed form in `mg.rs`), so at
/// the step's midpoint it is there to within what the sun's speed change
/// over one step moves it (under 0.5 A while the MG spins up, as
/// `sim/tests/energy.rs` allows), and the drive says it was limited.
/// Motoring from 20 % SOC (the discharge limit fades: 48 A there; the
/// limit acts from 0.05 s, when the sun is fast enough) until the
/// back-EMF saturates the bridge (0.87 s), then generating at 95 % (the
/// charge limit: 15 A) as the sun slows.
#[test]
fn the_drive_holds_the_battery_at_its_limits() {
    let params = VehicleParams::paper();
    let env = Environment::default();
    let mut plant = Plant::new(params);
    plant.set_soc(0.20);
    // the ring held: the MG spins the sun, 200 A forward
    let motoring = Actuators {
        ring_band_force_n: 3000.0,
        mg_switch: MgSwitch::Forward,
        mg_current_cmd_a: 200.0,
        ..Actuators::default()
    };
    let mut limited = 0;
    for _ in 0..800 {
        plant.step(1e-3, &motoring, &env).expect("steps");
        let o = plant.outputs();
        assert!(o.battery_current_a <= o.battery_discharge_limit_a + 0.5, "{o:?}");
        if o.drive_limits.battery {
            assert!((o.battery_current_a - o.battery_discharge_limit_a).abs() < 0.5, "held below the limit: {o:?}");
            limited += 1;
        }
    }
    assert!(limited > 700, "the discharge limit acted in {limited} of 800 steps");
    assert!(plant.sun_speed_rad_s() > 300.0, "the MG spun the sun up: {} rad/s", plant.sun_speed_rad_s());
    plant.set_soc(0.95);
    let generating = Actuators { mg_current_cmd_a: -200.0, ..motoring };
    let mut limited = 0;
    for _ in 0..300 {
        plant.step(1e-3, &generating, &env).expect("steps");
        let o = plant.outputs();
        assert!(o.battery_current_a >= -o.battery_charge_limit_a - 0.5, "{o:?}");
        if o.drive_limits.battery {
            assert!((o.battery_current_a + o.battery_charge_limit_a).abs() < 0.5, "held below the limit: {o:?}");
            limited += 1;
        }
    }
    assert!(limited > 290, "the charge limit acted in {limited} of 300 steps");
}

/// A released element comes to rest at zero, not on a subnormal number:
/// the actuators' lag snaps to its target once the gap is below the
/// smallest normal f64 (`model/lag.rs`). Before, a released band kept
/// ~1e-322 N for as long as it stayed released, and every operation on it
/// took a microcode assist: the UDDS closed loop ran 1.6x slower. Over an
/// apply, a release and 90 s at rest (the slowest actuator, τ = 0.1 s,
/// needs 71 s from 3 kN down to 2.2e-308) every value of the state is zero
/// or normal at every step. A band's torque (force × gain × tanh, the gain
/// under 1 m) passes through the subnormals in the last steps of its
/// force's decay, from ~1e-307 N to the snap at 2.2e-308 (79 steps for the
/// two bands here; ~75 steps is ln(4.5) at 2 % a step): those are allowed,
/// 100 at most, once per release, not for as long as the band is released.
#[test]
fn released_actuators_come_to_rest_at_zero_not_on_a_subnormal() {
    let params = VehicleParams::paper();
    let env = Environment::default();
    let mut plant = Plant::new(params);
    let applied = Actuators {
        sun_band_force_n: 2000.0,
        ring_band_force_n: 3000.0,
        lockup_force_n: 3000.0,
        brake_pedal_pct: 60.0,
        ..Actuators::default()
    };
    let released = Actuators::default();
    let normal_or_zero = |x: f64| x == 0.0 || x.is_normal();
    let mut subnormal_output_steps = 0;
    for step in 0..91_000 {
        let act = if step < 1000 { &applied } else { &released };
        plant.step(1e-3, act, &env).expect("steps");
        let s = plant.state();
        assert!(s.values().into_iter().all(normal_or_zero), "step {step}: {s:?}");
        let o = plant.sample();
        let outputs = [o.sun_band_torque_nm, o.ring_band_torque_nm, o.service_brake_torque_nm];
        if !outputs.into_iter().all(normal_or_zero) {
            subnormal_output_steps += 1;
        }
    }
    assert!(subnormal_output_steps <= 100, "{subnormal_output_steps} steps with a subnormal torque");
    let s = plant.state();
    assert_eq!(
        [s.sun_band_force_n, s.ring_band_force_n, s.lockup_force_n, s.service_brake_torque_nm],
        [0.0; 4],
        "released"
    );
}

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

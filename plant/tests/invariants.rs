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

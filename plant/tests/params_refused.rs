//! Every section's check refuses a value outside its range and names the
//! key (#32's mutants: each `validate` replaced by `Ok(())` passed the
//! crate's own tests; the vehicle-file tests that caught them are the
//! CLI's). The paper's car passes; one field broken at a time does not.
use hev_plant::VehicleParams;

fn refused(key: &str, break_it: impl FnOnce(&mut VehicleParams)) {
    let mut p = VehicleParams::paper();
    assert_eq!(p.validate(), Ok(()), "the paper's car");
    break_it(&mut p);
    match p.validate() {
        Err(e) => assert_eq!(e.key, key),
        Ok(()) => panic!("{key}: taken"),
    }
}

#[test]
fn each_section_refuses_a_value_out_of_its_range_naming_the_key() {
    refused("solver.step_s", |p| p.solver.step_s = 0.1);
    refused("solver.substeps", |p| p.solver.substeps = 0);
    refused("solver.substeps", |p| p.solver.substeps = 1001);
    refused("engine.idle_range_throttle_pct", |p| p.engine.idle_range_throttle_pct = 60.0);
    refused("lockup_clutch.mean_radius_m", |p| p.lockup_clutch.mean_radius_m = 0.0);
    refused("motor_generator.torque_constant_nm_per_a", |p| p.motor_generator.torque_constant_nm_per_a *= 1.01);
    refused("mg_drive.max_duty", |p| p.mg_drive.max_duty = 0.4);
    refused("service_brakes.front_share", |p| p.service_brakes.front_share = 1.5);
    refused("battery.alpha", |p| p.battery.alpha = 1.0);
    refused("psd.ring_to_sun_ratio", |p| p.psd.ring_to_sun_ratio = 1.0);
    refused("driveline.final_drive_ratio", |p| p.driveline.final_drive_ratio = 0.0);
    refused("wheel.dynamic_radius_m", |p| p.wheel.dynamic_radius_m = 0.0);
    refused("tyre.rolling_resistance_coefficient", |p| p.tyre.rolling_resistance_coefficient = 0.6);
    refused("sun_band.wrap_angle_deg", |p| p.sun_band.wrap_angle_deg = 0.5);
    refused("ring_band.wrap_angle_deg", |p| p.ring_band.wrap_angle_deg = 721.0);
    refused("vehicle.rear_axle_load_share", |p| p.vehicle.rear_axle_load_share = 1.2);
}

/// The bounds themselves: the largest substep count and the MG's
/// constants equal to within 1e-9 of k_v are taken, just beyond is not.
#[test]
fn the_bounds_are_taken_and_just_beyond_them_is_not() {
    let mut p = VehicleParams::paper();
    p.solver.substeps = 1000;
    assert_eq!(p.validate(), Ok(()), "1000 substeps");
    let kv = p.motor_generator.back_emf_constant_v_s_per_rad;
    p.motor_generator.torque_constant_nm_per_a = kv * (1.0 + 0.5e-9);
    assert_eq!(p.validate(), Ok(()), "k_t within 1e-9 of k_v");
    p.motor_generator.torque_constant_nm_per_a = kv * (1.0 + 2e-9);
    assert!(p.validate().is_err(), "k_t 2e-9 off k_v");
}

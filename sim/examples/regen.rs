//! Can the MG on the sun regenerate from the wheels? Open loop from 60 km/h,
//! Synergy's configuration (both bands off), throttle closed, the lock-up on
//! or off, the MG commanded to brake the ring (negative sun torque) or to
//! generate (positive sun torque at the sun's negative speed).
use hev_plant::model::{BODY, CARRIER, ENGINE, FRONT, REAR, RING};
use hev_plant::{Actuators, Environment, MgSwitch, Plant, VehicleParams};
fn main() {
    let p = VehicleParams::paper();
    for lockup in [0.0, 8000.0] {
        for i_cmd in [-150.0, 150.0] {
            let mut plant = Plant::new(p.clone());
            let v = 60.0 / 3.6;
            let wheel = v / p.wheel.dynamic_radius_m;
            let mut st = *plant.state();
            st.v[BODY] = v;
            st.v[REAR] = wheel;
            st.v[FRONT] = wheel;
            st.v[RING] = wheel * p.driveline.final_drive_ratio;
            st.v[ENGINE] = 800.0 * std::f64::consts::PI / 30.0;
            st.v[CARRIER] = st.v[ENGINE];
            plant.set_state(st).unwrap();
            let act = Actuators {
                mg_switch: MgSwitch::Reverse,
                mg_current_cmd_a: i_cmd,
                lockup_force_n: lockup,
                ..Actuators::SAFE
            };
            let mut base = plant.clone();
            let free = Actuators { mg_switch: MgSwitch::Grounded, lockup_force_n: lockup, ..Actuators::SAFE };
            for _ in 0..3000 {
                plant.advance(&act, &Environment::default()).unwrap();
                base.advance(&free, &Environment::default()).unwrap();
            }
            let (s, b) = (plant.sample(), base.sample());
            let e = plant.energy();
            println!(
                "lockup {lockup:>6} N, I_cmd {i_cmd:>6} A: after 3 s {:.2} km/h (MG off: {:.2}), engine {:.0} rpm, MG {:.0} rpm, battery chemical {:+.1} kJ (negative: charged)",
                s.vehicle_speed_kph,
                b.vehicle_speed_kph,
                s.engine_speed_rpm,
                s.mg_speed_rpm,
                e.battery_chemical_j / 1000.0
            );
        }
    }
}

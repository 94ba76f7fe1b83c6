//! The traffic of one 10 ms control step at speed in Synergy, pre-encoded
//! with real E2E counters: a driver frame and PLANT_Brakes every 20 ms,
//! PLANT_Engine, PLANT_Vehicle and PLANT_Battery every 10 ms. Shared by the
//! criterion bench (time) and `step_cost` (instructions), so both measure
//! the same work.
use hev_protocol::Message;
use hev_protocol::e2e::E2eSender;
use hev_protocol::messages::*;

/// The frames (ID, payload) of steps 1..=steps.
pub fn traffic(steps: u32) -> Vec<Vec<(u16, [u8; 8])>> {
    let mut tx = [E2eSender::new(); 5];
    (1..=steps)
        .map(|k| {
            let mut out = Vec::new();
            let mut push = |mut m: Message, tx: &mut E2eSender| {
                m.protect(tx);
                out.push((m.spec().id, *m.as_bytes()));
            };
            if k % 2 == 0 {
                let mut d = DriverCommand::new();
                d.set_throttle_pedal_pct(30.0).unwrap();
                d.set_key_on(DriverCommandKeyOn::On);
                push(d.into(), &mut tx[0]);
                push(PlantBrakes::new().into(), &mut tx[4]);
            }
            let mut e = PlantEngine::new();
            e.set_engine_speed_rpm(1500.0).unwrap();
            push(e.into(), &mut tx[1]);
            let mut v = PlantVehicle::new();
            v.set_vehicle_speed_kph(40.0).unwrap();
            push(v.into(), &mut tx[2]);
            let mut b = PlantBattery::new();
            b.set_battery_soc_pct(50.0).unwrap();
            push(b.into(), &mut tx[3]);
            out
        })
        .collect()
}

//! Runs the controller over realistic, pre-encoded traffic for N steps: the
//! workload `ci/ecu-cost` counts with callgrind, inside `Ecu::step` and
//! `Ecu::receive` only. With `daq`, an XCP master has a DAQ list of every
//! live value running on the 10 ms event (sampled inside the step). With
//! `secoc`, the ECU provisioned with SecOC keys (#31): DRIVER_Command and
//! PLANT_Battery each followed by its PDU, which the ECU verifies, and the
//! ECU's two commands each followed by the PDU it makes.
//! Usage: step_cost [N] [daq|secoc]
use std::hint::black_box;

use hev_ecu::{Calibration, Ecu, faults::FaultMemory};

#[path = "common/traffic.rs"]
mod traffic;

fn main() {
    let n: u32 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(10_000);
    let warm = 100;
    let steps = traffic::traffic(warm + n);
    let mode = std::env::args().nth(2);
    let secoc = mode.as_deref() == Some("secoc");
    let keys = hev_protocol::secured::RigKeys::derived(1);
    let mut ecu = if secoc {
        use hev_ecu::secure::{SECOC_RECORD_VERSION, SecOcRecord};
        use hev_ecu::storage::{self, Block, RamStorage};
        let mut s = RamStorage::default();
        storage::store(&mut s, Block::SecOc, SECOC_RECORD_VERSION, &SecOcRecord::new(&keys, 0)).expect("stored");
        Ecu::from_storage(&mut s, 0)
    } else {
        Ecu::new(Calibration::default(), FaultMemory::default())
    };
    let (driver_key, plant_key) =
        (hev_protocol::secoc::MacKey::new(&keys.driver), hev_protocol::secoc::MacKey::new(&keys.plant));
    let mut tx_driver = hev_protocol::secured::SecuredSender::new(hev_protocol::secured::DRIVER_COMMAND);
    let mut tx_battery = hev_protocol::secured::SecuredSender::new(hev_protocol::secured::BATTERY);
    let daq = mode.as_deref() == Some("daq");
    if daq {
        start_daq(&mut ecu);
    }
    let mut sent = 0usize;
    let mut dtos = 0usize;
    for (k, step) in steps.iter().enumerate() {
        let now = (k as u32 + 1) * 10;
        for (id, data) in step {
            ecu.receive(now, *id, false, data);
            // the PDU after its frame, made (outside the counted functions)
            // in the master's cycle of the moment
            let pdu = match (secoc, ecu.secoc_status().cycle, *id) {
                (true, Some(c), hev_protocol::messages::DriverCommand::ID) => {
                    Some((hev_protocol::messages::DriverCommandAuth::ID, tx_driver.crypto_pdu(&driver_key, c, data)))
                }
                (true, Some(c), hev_protocol::messages::PlantBattery::ID) => {
                    Some((hev_protocol::messages::PlantBatteryAuth::ID, tx_battery.crypto_pdu(&plant_key, c, data)))
                }
                _ => None,
            };
            if let Some((pid, Ok(p))) = pdu {
                ecu.receive(now, pid, false, &p);
            }
        }
        sent += black_box(ecu.step(now)).len();
        dtos += std::iter::from_fn(|| ecu.xcp_poll()).count();
    }
    println!("{} steps after {warm} warm-up, mode {:?}, {sent} frames out, {dtos} XCP packets", n, ecu.mode());
    assert!(!daq || dtos >= (warm + n) as usize, "the DAQ list ran");
    let s = ecu.secoc_status();
    assert!(
        !secoc || (s.driver.failed, s.battery.failed) == (0, 0) && s.battery.verified >= warm + n,
        "SecOC verified every PDU: {s:?}"
    );
}

/// CONNECT, then one DAQ list of every live value, packed into ODTs as a
/// master does (the first with the timestamp), started.
fn start_daq(ecu: &mut Ecu) {
    use hev_ecu::calmeas::{self, EXT_MEASUREMENT};
    use hev_ecu::xcp::{cmd, daq};
    let mut ask = |cto: &[u8]| {
        ecu.xcp_receive(0, cto);
        let r = ecu.xcp_poll();
        assert_eq!(r.map(|p| p[0]), Some(0xFF), "{cto:02X?}");
    };
    ask(&[cmd::CONNECT, 0]);
    let mut odts: Vec<Vec<(u32, u8)>> = vec![vec![]];
    let mut room = 7 - daq::TIMESTAMP_LEN;
    for f in calmeas::fields().filter(|f| f.ext == EXT_MEASUREMENT) {
        let n = f.size_b() as usize;
        if n > room {
            odts.push(vec![]);
            room = 7;
        }
        if let Some(o) = odts.last_mut() {
            o.push((f.addr, n as u8));
        }
        room -= n;
    }
    ask(&[daq::cmd::FREE_DAQ]);
    ask(&[daq::cmd::ALLOC_DAQ, 0, 1, 0]);
    ask(&[daq::cmd::ALLOC_ODT, 0, 0, 0, odts.len() as u8]);
    for (i, o) in odts.iter().enumerate() {
        ask(&[daq::cmd::ALLOC_ODT_ENTRY, 0, 0, 0, i as u8, o.len() as u8]);
    }
    for (i, o) in odts.iter().enumerate() {
        ask(&[daq::cmd::SET_DAQ_PTR, 0, 0, 0, i as u8, 0]);
        for &(addr, size) in o {
            let a = addr.to_le_bytes();
            ask(&[daq::cmd::WRITE_DAQ, 0xFF, size, EXT_MEASUREMENT, a[0], a[1], a[2], a[3]]);
        }
    }
    ask(&[daq::cmd::SET_DAQ_LIST_MODE, 0x10, 0, 0, 0, 0, 1, 0]);
    ask(&[daq::cmd::START_STOP_DAQ_LIST, 1, 0, 0]);
}

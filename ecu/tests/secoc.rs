//! The ECU's SecOC (#31) as its records and its frames show it: the trip
//! stored at start-up before anything is sent, an unprovisioned ECU as
//! before, a provisioned one acting on DRIVER_Command only once its PDU
//! verified it, the failure threshold and window of its DTC, and the
//! outbox's order and the sync's period.
use hev_ecu::faults::Dtc;
use hev_ecu::secure::{
    AUTH_FAILURE_THRESHOLD, AUTH_FAILURE_WINDOW_MS, RESET_CYCLE_MS, SECOC_RECORD_VERSION, SecOcRecord,
};
use hev_ecu::storage::{self, Block, RamStorage, Storage, StorageError};
use hev_ecu::{Ecu, Input, InputStatus};
use hev_protocol::Message;
use hev_protocol::e2e::E2eSender;
use hev_protocol::messages::*;
use hev_protocol::secoc::MacKey;
use hev_protocol::secured::{self, RigKeys, SecuredSender};

fn keys() -> RigKeys {
    RigKeys::derived(77)
}

fn provisioned(trip: u16) -> (Ecu, RamStorage) {
    let mut s = RamStorage::default();
    storage::store(&mut s, Block::SecOc, SECOC_RECORD_VERSION, &SecOcRecord::new(&keys(), trip)).unwrap();
    let ecu = Ecu::from_storage(&mut s, 0);
    (ecu, s)
}

/// The driver: DRIVER_Command frames (key on) and their PDUs.
struct Driver {
    e2e: E2eSender,
    tx: SecuredSender,
    key: MacKey,
}

impl Driver {
    fn new() -> Self {
        Driver {
            e2e: E2eSender::new(),
            tx: SecuredSender::new(secured::DRIVER_COMMAND),
            key: MacKey::new(&keys().driver),
        }
    }

    fn frame(&mut self) -> [u8; 8] {
        let mut m = DriverCommand::new();
        m.set_key_on(DriverCommandKeyOn::On);
        let mut msg = Message::from(m);
        msg.protect(&mut self.e2e);
        *msg.as_bytes()
    }

    fn pair(&mut self, cycle: (u16, u32)) -> ([u8; 8], [u8; 8]) {
        let f = self.frame();
        let pdu = self.tx.crypto_pdu(&self.key, cycle, &f).unwrap();
        (f, pdu)
    }
}

#[test]
fn the_next_trip_is_stored_at_start_up_before_anything_is_sent() {
    let (ecu, mut s) = provisioned(7);
    assert!(ecu.secoc_provisioned());
    assert_eq!(ecu.secoc_status().cycle, Some((8, 1)));
    let stored: SecOcRecord = storage::load(&mut s, Block::SecOc, SECOC_RECORD_VERSION).unwrap();
    assert_eq!(stored.trip, 8, "stored by the restore itself");
    assert_eq!(stored.keys(), keys());
    // each start the next trip
    let again = Ecu::from_storage(&mut s, 0);
    assert_eq!(again.secoc_status().cycle, Some((9, 1)));
    // the record's Debug shows the trip, never a key
    let shown = format!("{stored:?} {:?}", keys());
    assert!(shown.contains("trip: 8") && !shown.contains(&format!("{}", keys().ecu[0])), "{shown}");
}

/// A store whose SecOC block cannot be written.
struct NoSecOcWrites(RamStorage);

impl Storage for NoSecOcWrites {
    fn read(&mut self, block: Block, buf: &mut [u8]) -> Result<usize, StorageError> {
        self.0.read(block, buf)
    }
    fn write(&mut self, block: Block, data: &[u8]) -> Result<(), StorageError> {
        if block == Block::SecOc { Err(StorageError::Device) } else { self.0.write(block, data) }
    }
}

#[test]
fn a_trip_that_cannot_be_stored_is_not_used() {
    let (_, s) = provisioned(7);
    let ecu = Ecu::from_storage(&mut NoSecOcWrites(s), 0);
    assert!(!ecu.secoc_provisioned(), "a trip that might repeat after the next reset");
    // the trip counter's end: no trip left, unprovisioned (new keys needed)
    let (ecu, _) = provisioned(u16::MAX);
    assert!(!ecu.secoc_provisioned());
}

/// DRIVER_Command for 300 ms (past the recovery debounce), with or
/// without its PDU; the driver input's status after.
fn driver_status(ecu: &mut Ecu, with_pdu: bool) -> InputStatus {
    let mut d = Driver::new();
    let cycle = ecu.secoc_status().cycle.unwrap_or((0, 0));
    for t in (0..300).step_by(20) {
        let (f, pdu) = d.pair(cycle);
        ecu.receive(t, DriverCommand::ID, false, &f);
        if with_pdu {
            ecu.receive(t, DriverCommandAuth::ID, false, &pdu);
        }
    }
    ecu.input_status(Input::Driver)
}

#[test]
fn a_provisioned_ecu_takes_the_driver_only_with_its_pdu_and_an_unprovisioned_one_as_before() {
    let plain = || Ecu::from_storage(&mut RamStorage::default(), 0);
    assert_eq!(driver_status(&mut plain(), false), InputStatus::Valid, "unprovisioned: as before SecOC");
    assert_eq!(driver_status(&mut plain(), true), InputStatus::Valid, "a PDU to an unprovisioned ECU changes nothing");
    assert!(!plain().secoc_provisioned());
    let (mut ecu, _) = provisioned(0);
    assert_eq!(driver_status(&mut ecu, false), InputStatus::NotYetValid, "no PDU: nothing taken");
    assert_eq!(ecu.secoc_status().driver.unpaired, 15 - secured::HOLD as u32, "each pushed out of the held ones");
    let (mut ecu, _) = provisioned(0);
    assert_eq!(driver_status(&mut ecu, true), InputStatus::Valid);
    assert_eq!(ecu.secoc_status().driver.verified, 15);
}

/// `n` forged PDUs (a genuine frame, a PDU with its link and a wrong MAC)
/// from `t0`, `gap` ms apart.
fn forge(ecu: &mut Ecu, d: &mut Driver, t0: u32, n: u32, gap: u32) {
    let cycle = ecu.secoc_status().cycle.unwrap();
    for k in 0..n {
        let (f, mut pdu) = d.pair(cycle);
        pdu[3] ^= 0x40;
        ecu.receive(t0 + k * gap, DriverCommand::ID, false, &f);
        ecu.receive(t0 + k * gap, DriverCommandAuth::ID, false, &pdu);
    }
}

#[test]
fn the_dtc_takes_the_thresholds_failures_within_a_window_and_no_fewer() {
    let (mut ecu, _) = provisioned(0);
    let mut d = Driver::new();
    let n = u32::from(AUTH_FAILURE_THRESHOLD);
    forge(&mut ecu, &mut d, 0, n - 1, 10);
    assert!(!ecu.faults().is_active(Dtc::DriverAuthentication), "one short");
    forge(&mut ecu, &mut d, 100, 1, 10);
    assert!(ecu.faults().is_active(Dtc::DriverAuthentication), "the threshold");
    assert_eq!(ecu.secoc_status().driver.failed, n);
    // one short in each window, window after window: never set
    let (mut ecu, _) = provisioned(0);
    for w in 0..5 {
        forge(&mut ecu, &mut d, w * AUTH_FAILURE_WINDOW_MS, n - 1, 10);
    }
    assert!(!ecu.faults().is_active(Dtc::DriverAuthentication));
    // the threshold within a window that straddles two of them is counted
    // from its first failure: n - 1 at the end of one, 1 at the start of
    // the next window (1 s after the first) starts a new count
    let (mut ecu, _) = provisioned(0);
    forge(&mut ecu, &mut d, 0, n - 1, 10);
    forge(&mut ecu, &mut d, AUTH_FAILURE_WINDOW_MS, 1, 10);
    assert!(!ecu.faults().is_active(Dtc::DriverAuthentication), "a new window");
    forge(&mut ecu, &mut d, AUTH_FAILURE_WINDOW_MS + 10, n - 2, 10);
    assert!(!ecu.faults().is_active(Dtc::DriverAuthentication), "n - 1 in the new window");
    forge(&mut ecu, &mut d, AUTH_FAILURE_WINDOW_MS + 100, 1, 10);
    assert!(ecu.faults().is_active(Dtc::DriverAuthentication), "n in the new window");
}

#[test]
fn the_sync_goes_first_at_the_first_step_then_each_reset_cycle_and_each_command_is_followed_by_its_pdu() {
    let (mut ecu, _) = provisioned(3);
    let ids = |out: &[Message]| out.iter().map(|m| m.id()).collect::<Vec<_>>();
    let first = ecu.step(0);
    assert_eq!(
        ids(&first)[..5],
        [
            EcuFreshnessSync::ID,
            EcuActuatorCommand::ID,
            EcuActuatorCommandAuth::ID,
            EcuMgCommand::ID,
            EcuMgCommandAuth::ID
        ]
    );
    let sync = EcuFreshnessSync::from_bytes(first[0].as_bytes()).unwrap();
    assert_eq!((sync.trip_counter(), sync.reset_counter()), (4, 1));
    let mut syncs = vec![];
    for t in (10..=3 * RESET_CYCLE_MS).step_by(10) {
        for m in ecu.step(t) {
            if m.id() == EcuFreshnessSync::ID {
                let s = EcuFreshnessSync::from_bytes(m.as_bytes()).unwrap();
                syncs.push((t, s.reset_counter()));
            }
        }
    }
    assert_eq!(syncs, [(1000, 2), (2000, 3), (3000, 4)]);
    // unprovisioned: the frames of before SecOC
    let mut plain = Ecu::from_storage(&mut RamStorage::default(), 0);
    assert_eq!(ids(&plain.step(0))[..2], [EcuActuatorCommand::ID, EcuMgCommand::ID]);
}

/// An attacker's frames between each genuine DRIVER_Command and its PDU
/// (they win arbitration there; the link is public, so they carry the
/// genuine one's): up to HOLD − 1 of them, every genuine frame is still
/// taken and the input stays valid; HOLD of them push it out.
#[test]
fn forged_frames_between_a_frame_and_its_pdu_do_not_keep_it_out_up_to_the_held_ones() {
    for between in 0..=secured::HOLD {
        let (mut ecu, _) = provisioned(0);
        let cycle = ecu.secoc_status().cycle.unwrap();
        let mut d = Driver::new();
        for t in (0..300).step_by(20) {
            let (f, pdu) = d.pair(cycle);
            ecu.receive(t, DriverCommand::ID, false, &f);
            let mut forged = f;
            forged[3] ^= 0x80; // full throttle, the same link
            for _ in 0..between {
                ecu.receive(t, DriverCommand::ID, false, &forged);
            }
            ecu.receive(t, DriverCommandAuth::ID, false, &pdu);
        }
        let s = ecu.secoc_status().driver;
        if between < secured::HOLD {
            assert_eq!((s.verified, ecu.input_status(Input::Driver)), (15, InputStatus::Valid), "{between} between");
        } else {
            assert_eq!(s.verified, 0, "{between} between: pushed out");
        }
    }
}

//! A provisioned ECU (SecOC keys in its records, #31) on arbitrary bus
//! traffic: frames of the secured IDs and their PDUs (and any other), of any
//! length and content, interleaved with steps. Never a panic; the counts
//! only grow; and the genuine driver's next frame and PDU are then taken,
//! unless a forgery got a freshness value at or past theirs (2^-24 a PDU).
#![no_main]
use hev_ecu::Ecu;
use hev_ecu::secure::{SECOC_RECORD_VERSION, SecOcRecord};
use hev_ecu::storage::{self, Block, RamStorage};
use hev_protocol::Message;
use hev_protocol::e2e::E2eSender;
use hev_protocol::messages::{DriverCommand, DriverCommandAuth, DriverCommandKeyOn};
use hev_protocol::secoc::MacKey;
use hev_protocol::secured::{self, RigKeys, SecuredSender};
use libfuzzer_sys::fuzz_target;

const IDS: [u16; 6] = [0x100, 0x110, 0x302, 0x312, 0x0C0, 0x200];

fuzz_target!(|data: &[u8]| {
    let keys = RigKeys::derived(3);
    let mut s = RamStorage::default();
    storage::store(&mut s, Block::SecOc, SECOC_RECORD_VERSION, &SecOcRecord::new(&keys, 0)).expect("stored");
    let mut ecu = Ecu::from_storage(&mut s, 0);
    assert!(ecu.secoc_provisioned());
    let (mut now, mut rest) = (0u32, data);
    while let Some((&head, tail)) = rest.split_first() {
        let n = usize::from(head & 0x0F).min(tail.len());
        let (chunk, after) = tail.split_at(n);
        rest = after;
        if head & 0x80 != 0 {
            now = now.wrapping_add(10);
            let _ = ecu.step(now);
        }
        let before = ecu.secoc_status();
        ecu.receive(now, IDS[usize::from(head >> 4) % IDS.len()], false, chunk);
        let after = ecu.secoc_status();
        for (b, a) in [(before.driver, after.driver), (before.battery, after.battery)] {
            assert!(a.verified >= b.verified && a.failed >= b.failed && a.unpaired >= b.unpaired);
        }
    }
    // the genuine driver goes on
    let cycle = ecu.secoc_status().cycle.expect("a master");
    let mut m = DriverCommand::new();
    m.set_key_on(DriverCommandKeyOn::On);
    let mut msg = Message::from(m);
    msg.protect(&mut E2eSender::new());
    let mut tx = SecuredSender::new(secured::DRIVER_COMMAND);
    // the sender's counter past anything a short input could have sent
    for _ in 0..64 {
        let _ = tx.crypto_pdu(&MacKey::new(&keys.driver), cycle, msg.as_bytes());
    }
    let pdu = tx.crypto_pdu(&MacKey::new(&keys.driver), cycle, msg.as_bytes()).expect("secures");
    let verified = ecu.secoc_status().driver.verified;
    ecu.receive(now, DriverCommand::ID, false, msg.as_bytes());
    ecu.receive(now, DriverCommandAuth::ID, false, &pdu);
    let taken = ecu.secoc_status().driver.verified == verified + 1;
    assert!(taken || verified > 0, "the genuine pair after {} bytes", data.len());
});

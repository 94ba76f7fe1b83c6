//! Any bytes at a SecOC receiver and a freshness slave (#31): secured PDUs
//! of any length, sync messages of any content, interleaved. Never a panic;
//! a refused PDU or sync leaves the state as it was; an accepted PDU's
//! freshness value is strictly newer than the last; the genuine sender's
//! first PDU of the slave's cycle is then taken, unless the receiver already
//! holds a value of that cycle or later (a forgery's: 2^-24 a frame).
#![no_main]
use hev_protocol::secoc::{FreshnessSlave, SecOcReceiver, SecOcSender, sync_message};
use libfuzzer_sys::fuzz_target;

const KEY: [u8; 16] = [0x3C; 16];

fuzz_target!(|data: &[u8]| {
    let mut slave = FreshnessSlave::new(0x080, 1);
    slave.take_sync(&KEY, &sync_message(&KEY, 0x080, 1, 1)).expect("the genuine sync");
    let mut rx = SecOcReceiver::new(0x0200, 2);
    let mut tx = SecOcSender::new(0x0200);
    let mut rest = data;
    while let Some((&head, tail)) = rest.split_first() {
        let n = usize::from(head & 0x1F).min(tail.len());
        let (chunk, after) = tail.split_at(n);
        rest = after;
        if head & 0x80 != 0 {
            let before = slave;
            if slave.take_sync(&KEY, chunk).is_err() {
                assert_eq!(slave, before, "a refused sync moved the slave");
            }
        } else {
            let (before, last) = (rx, rx.last());
            match rx.verify(&KEY, slave.latest(), chunk) {
                Ok(v) => assert!(last.is_none_or(|l| v.freshness > l), "not newer: {v:?} after {last:?}"),
                Err(_) => assert_eq!(rx, before, "a refused PDU moved the receiver"),
            }
        }
    }
    // the genuine sender goes on in the slave's cycle: taken unless a
    // forgery (2^-24 a frame) got a value at or past its next one
    if let Some((trip, reset)) = slave.latest() {
        let genuine = tx.secure(&KEY, trip, reset, &[1; 8]).expect("secures");
        let r = rx.verify(&KEY, slave.latest(), genuine.as_bytes());
        assert!(r.is_ok() || rx.last().is_some_and(|l| (l.trip, l.reset) >= (trip, reset)), "{r:?}");
    }
});

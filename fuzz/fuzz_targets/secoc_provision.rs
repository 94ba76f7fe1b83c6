//! SecOC's provisioning routine (RoutineControl 0x31, RID 0x0202) on an
//! ECU already in the extended session and unlocked: any sub-function, any
//! option record, any number of requests, with steps in between. It must
//! never panic; every response is a three-byte negative one or the
//! routine's seven-byte positive one (so none can carry a key: the DIDs are
//! searched for the keys in ecu/tests/diag.rs); a positive start leaves the
//! ECU provisioned with exactly the keys sent, at the trip the response
//! names.
#![no_main]
use hev_ecu::diag::{REQUEST_ID, ROUTINE_SECOC_PROVISION};
use hev_ecu::isotp::{Config, Indication, IsoTp};
use hev_ecu::{Calibration, Ecu, faults::FaultMemory};
use libfuzzer_sys::fuzz_target;

/// One request, its whole response (None: none within 200 polls).
fn ask(ecu: &mut Ecu, now_us: &mut u64, req: &[u8]) -> Option<Vec<u8>> {
    let mut tp: IsoTp<4095> = IsoTp::new(Config::default());
    tp.send(req).ok()?;
    for _ in 0..200 {
        *now_us += 1000;
        while let Some(f) = tp.poll(*now_us) {
            ecu.diag_receive(*now_us, REQUEST_ID, &f);
        }
        while let Some(f) = ecu.diag_poll(*now_us) {
            if let Some(Indication::Message) = tp.on_frame(*now_us, &f, false) {
                return Some(tp.message().to_vec());
            }
        }
    }
    None
}

fuzz_target!(|input: &[u8]| {
    let mut ecu = Ecu::new(Calibration::default(), FaultMemory::default());
    let mut now_us: u64 = 0;
    let _ = ecu.step(0);
    // the extended session, unlocked with the bench key
    assert_eq!(ask(&mut ecu, &mut now_us, &[0x10, 0x03]).map(|r| r[0]), Some(0x50));
    let seed = ask(&mut ecu, &mut now_us, &[0x27, 0x01]).unwrap();
    let key = hev_ecu::uds::bench_key(u32::from_be_bytes(seed[2..6].try_into().unwrap())).to_be_bytes();
    assert_eq!(ask(&mut ecu, &mut now_us, &[0x27, 0x02, key[0], key[1], key[2], key[3]]), Some(vec![0x67, 0x02]));
    let rid = ROUTINE_SECOC_PROVISION.to_be_bytes();
    let mut rest = input;
    while let Some((&op, tail)) = rest.split_first() {
        let len = usize::from(tail.first().copied().unwrap_or(0) % 64).min(tail.len().saturating_sub(1));
        let options = tail.get(1..1 + len).unwrap_or(&[]);
        rest = tail.get(1 + len..).unwrap_or(&[]);
        // a step now and then: the S3 timer is kept alive by the requests
        if op & 0x80 != 0 {
            let _ = ecu.step((now_us / 1000) as u32);
        }
        let req = [&[0x31, op & 0x7F, rid[0], rid[1]][..], options].concat();
        let Some(r) = ask(&mut ecu, &mut now_us, &req) else { continue };
        match r.as_slice() {
            [0x7F, 0x31, _] => {}
            [0x71, sub, a, b, provisioned, hi, lo] if [*a, *b] == rid => {
                if *sub == 0x01 {
                    assert_eq!(*provisioned, 1, "{r:02x?}");
                    let rec = ecu.secoc_record().copied().expect("provisioned after a positive start");
                    let k = rec.keys();
                    assert_eq!([&k.driver[..], &k.ecu[..], &k.plant[..]].concat(), options, "the keys sent");
                    assert_eq!(rec.trip, u16::from_be_bytes([*hi, *lo]));
                }
            }
            other => panic!("response {other:02x?} to {req:02x?}"),
        }
    }
});

//! Any ID and bytes through the decoder, the range checks and E2E.
#![no_main]
use hev_protocol::{Message, e2e::E2eReceiver};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: &[u8]| {
    let Some((head, data)) = input.split_first_chunk::<2>() else { return };
    let id = u16::from_le_bytes(*head) & 0x7FF;
    if let Ok(m) = Message::decode_standard(id, data) {
        let spec = m.spec();
        let _ = spec.check_ranges(m.as_bytes());
        for s in spec.signals {
            assert!(s.get_physical(m.as_bytes()).is_finite());
            let _ = s.choice(s.get_raw(m.as_bytes()));
        }
        if let Some(cfg) = spec.e2e {
            let _ = E2eReceiver::new(2).check(cfg.data_id, m.as_bytes());
        }
    }
});

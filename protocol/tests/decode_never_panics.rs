//! Arbitrary IDs, lengths and bytes never panic the decoder, the range
//! checks or the E2E receiver.
use hev_protocol::e2e::E2eReceiver;
use hev_protocol::{DecodeError, MESSAGES, Message};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4096))]
    #[test]
    fn decoder_never_panics(id in 0u16..0x800, data in prop::collection::vec(any::<u8>(), 0..16)) {
        match Message::decode_standard(id, &data) {
            Ok(m) => {
                let spec = m.spec();
                prop_assert_eq!(spec.id, id);
                prop_assert_eq!(data.len(), 8);
                let _ = spec.check_ranges(m.as_bytes());
                let _ = spec.range_violations(m.as_bytes()).count();
                for s in spec.signals {
                    prop_assert!(s.get_physical(m.as_bytes()).is_finite());
                }
                if let Some(cfg) = spec.e2e {
                    let _ = E2eReceiver::new(2).check(cfg.data_id, m.as_bytes());
                }
            }
            Err(DecodeError::UnknownId(x)) => prop_assert!(MESSAGES.iter().all(|m| m.id as u32 != x)),
            Err(DecodeError::Dlc { expected, got, .. }) => prop_assert!(expected == 8 && got != 8),
            Err(e) => prop_assert!(false, "unexpected {e:?}"),
        }
    }
}

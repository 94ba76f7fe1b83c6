//! The fault memory decoded in place (`FaultMemory::decode_in_place`, what
//! the firmware image boots with) against postcard's own decoding of the
//! same bytes: the same records or an error on both, for random fault
//! memories and for their payloads cut short or with a byte changed.
use hev_ecu::Mode;
use hev_ecu::faults::{Dtc, DtcRecord, FAULT_CAPACITY, FaultMemory, FreezeFrame};
use proptest::prelude::*;

const DTCS: [Dtc; 10] = [
    Dtc::DriverTimeout,
    Dtc::DriverE2e,
    Dtc::PlantTimeout,
    Dtc::PlantE2e,
    Dtc::EngineOverspeed,
    Dtc::CalibrationInvalid,
    Dtc::FaultMemoryInvalid,
    Dtc::DeadlineMiss,
    Dtc::MgDriveLimit,
    Dtc::MgOverspeed,
];

fn record() -> impl Strategy<Value = DtcRecord> {
    (0usize..DTCS.len(), any::<u8>(), any::<u16>(), any::<u32>(), any::<[f32; 4]>(), any::<u16>(), any::<u32>())
        .prop_map(|(d, status, occurrences, time_ms, f, can_id, last_ms)| DtcRecord {
            dtc: DTCS[d],
            status,
            occurrences,
            aging_cycles: status >> 2,
            freeze: FreezeFrame {
                time_ms,
                mode: if status & 1 != 0 { Mode::Charging } else { Mode::Synergy },
                engine_speed_rpm: f[0],
                vehicle_speed_kph: f[1],
                soc_pct: f[2],
                throttle_pct: f[3],
                can_id,
            },
            last_ms,
        })
}

/// postcard's bytes of `v` (no `alloc` here: through a buffer).
fn bytes<T: serde::Serialize>(v: &T) -> Result<Vec<u8>, TestCaseError> {
    let mut buf = [0u8; 4096];
    postcard::to_slice(v, &mut buf).map(|b| b.to_vec()).map_err(|e| TestCaseError::fail(e.to_string()))
}

/// Both decoders on `payload`: equal records, or both refuse.
fn agree(payload: &[u8]) -> Result<(), TestCaseError> {
    let by_postcard = postcard::from_bytes::<FaultMemory>(payload).ok();
    let mut fm = FaultMemory::default();
    let in_place = fm.decode_in_place(payload).ok().map(|()| fm.clone());
    // NaN freeze-frame values compare unequal: compare the bytes again
    let enc = |m: &Option<FaultMemory>| m.as_ref().map(|m| bytes(m).ok());
    prop_assert_eq!(enc(&by_postcard), enc(&in_place), "payload {:02x?}", payload);
    if in_place.is_none() {
        prop_assert!(fm.records.is_empty(), "a refused payload left records behind");
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]

    #[test]
    fn decoding_in_place_is_postcards_decoding(
        recs in prop::collection::vec(record(), 0..=FAULT_CAPACITY),
        cut in any::<prop::sample::Index>(),
        at in any::<prop::sample::Index>(),
        x in 1u8..=255,
    ) {
        let mut fm = FaultMemory::default();
        for r in recs {
            prop_assert!(fm.records.push(r).is_ok());
        }
        let payload = bytes(&fm)?;
        agree(&payload)?;
        // cut short, and one byte changed (a length, a discriminant, a bool)
        agree(&payload[..cut.index(payload.len() + 1)])?;
        let mut bad = payload.clone();
        let i = at.index(bad.len());
        bad[i] ^= x;
        agree(&bad)?;
    }

    #[test]
    fn more_records_than_there_is_room_for_are_refused_by_both(n in (FAULT_CAPACITY as u32 + 1)..200, rec in record()) {
        // a length over the capacity, with that many records behind it
        let mut payload = bytes(&n)?;
        for _ in 0..n {
            payload.extend(bytes(&rec)?);
        }
        agree(&payload)?;
        prop_assert!(FaultMemory::default().decode_in_place(&payload).is_err());
    }
}

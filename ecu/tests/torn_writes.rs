//! #32: a reset at any instant of a record write leaves the new record or the
//! previous one, never neither (`hev_ecu::fee`).
//!
//! Each write of a run of fault memories and calibrations is torn at every
//! byte it programs: the medium as it was before the write, with the bytes
//! programmed so far (in the order a flash programs them, upwards from the
//! slot's start) and the rest either as they were or erased (0xFF, a sector
//! erased before it is programmed). The ECU restarts on each torn medium and
//! must find either the record being written or the one before it. Then 300
//! random subsets of the programmed bytes per write (any order a driver
//! might program them in). With one slot per block, written in place, the
//! same tears lose records: the test that counts them must then fail, and
//! `one_slot_loses_records` shows it does.
use hev_ecu::faults::{Dtc, FAULT_MEMORY_VERSION, FaultMemory, FreezeFrame};
use hev_ecu::fee::{Fee, Medium, RamMedium};
use hev_ecu::storage::{self, Block, RecordError};
use hev_ecu::{CALIBRATION_VERSION, Calibration, Ecu, Mode};

/// The fault memories of a run: DTCs set one by one, each a write.
fn fault_memories() -> Vec<FaultMemory> {
    let dtcs = [Dtc::DriverTimeout, Dtc::PlantE2e, Dtc::MgOverspeed, Dtc::DeadlineMiss, Dtc::EngineOverspeed];
    let mut fm = FaultMemory::default();
    let mut out = Vec::new();
    for (k, dtc) in dtcs.iter().enumerate() {
        let ff = FreezeFrame {
            time_ms: 1_000 * k as u32 + 17,
            mode: Mode::Synergy,
            engine_speed_rpm: 1500.0 + k as f32,
            vehicle_speed_kph: 40.0,
            soc_pct: 55.0 - k as f32,
            throttle_pct: 20.0,
            can_id: 0x100 + k as u16,
        };
        assert!(fm.set(*dtc, ff));
        out.push(fm.clone());
        // and one that changes a record's status in place (same length)
        assert!(fm.heal(*dtc));
        out.push(fm.clone());
    }
    out
}

/// The slot bytes of one block, every slot, as a vector.
fn image<M: Medium + Clone>(fee: &mut Fee<M>, block: Block) -> Vec<Vec<u8>> {
    (0..M::SLOTS).map(|s| fee.medium.with_slot(block, s, |b| b.to_vec())).collect()
}

fn put<M: Medium>(fee: &mut Fee<M>, block: Block, slots: &[Vec<u8>]) {
    for (s, bytes) in slots.iter().enumerate() {
        fee.medium.with_slot(block, s, |b| b.copy_from_slice(bytes));
    }
}

/// What tearing each write of `records` found, restarting the ECU on it.
#[derive(Debug, Default)]
struct Tally {
    /// Torn media an ECU restarted on.
    restarts: usize,
    /// ... that held the new record.
    new: usize,
    /// ... that held the previous one.
    previous: usize,
    /// ... that held neither (lost: a default and a DTC).
    lost: usize,
}

/// Writes `records` one after another into `block`, tearing each write at
/// every byte it programs (and at `random` random subsets of them), and
/// restarting on each torn medium. `read` gets the block's record as the
/// restarted ECU has it (None: lost); before the first write it has `initial`.
fn tear<M, T>(
    mut fee: Fee<M>,
    block: Block,
    initial: T,
    records: &[T],
    random: usize,
    write: impl Fn(&mut Fee<M>, &T) -> Result<(), RecordError>,
    read: impl Fn(&mut Fee<M>) -> Option<T>,
) -> Tally
where
    M: Medium + Clone,
    T: PartialEq + Clone + std::fmt::Debug,
{
    let mut tally = Tally::default();
    let mut rng = 0x9E37_79B9u32;
    let mut previous = initial;
    for rec in records {
        let before = image(&mut fee, block);
        write(&mut fee, rec).unwrap();
        let after = image(&mut fee, block);
        // the bytes programmed, slot by slot, in address order
        let changed: Vec<(usize, usize)> = (0..before.len())
            .flat_map(|s| (0..before[s].len()).map(move |i| (s, i)))
            .filter(|&(s, i)| before[s][i] != after[s][i])
            .collect();
        assert!(!changed.is_empty(), "a write programs something");
        let mut torn_media: Vec<Vec<Vec<u8>>> = Vec::new();
        for k in 0..=changed.len() {
            for erased in [false, true] {
                let mut torn = before.clone();
                for (j, &(s, i)) in changed.iter().enumerate() {
                    if j < k {
                        torn[s][i] = after[s][i];
                    } else if erased {
                        torn[s][i] = 0xFF;
                    }
                }
                torn_media.push(torn);
            }
        }
        for _ in 0..random {
            let mut torn = before.clone();
            for &(s, i) in &changed {
                rng ^= rng << 13;
                rng ^= rng >> 17;
                rng ^= rng << 5;
                if rng & 1 == 1 {
                    torn[s][i] = after[s][i];
                }
            }
            torn_media.push(torn);
        }
        for torn in torn_media {
            let mut restarted = Fee::new(fee.medium.clone());
            put(&mut restarted, block, &torn);
            tally.restarts += 1;
            match read(&mut restarted) {
                Some(r) if &r == rec => tally.new += 1,
                Some(r) if r == previous => tally.previous += 1,
                _ => tally.lost += 1,
            }
        }
        previous = rec.clone();
    }
    tally
}

/// The fault memory as an ECU restarted on `fee` has it (None: lost, the
/// ECU cleared it and set FaultMemoryInvalid).
fn restarted_faults<M: Medium>(fee: &mut Fee<M>) -> Option<FaultMemory> {
    let ecu = Ecu::from_storage(fee, 0);
    let lost = ecu.faults().records.iter().any(|r| r.dtc == Dtc::FaultMemoryInvalid);
    (!lost).then(|| ecu.faults().clone())
}

fn write_faults<M: Medium>(fee: &mut Fee<M>, fm: &FaultMemory) -> Result<(), RecordError> {
    storage::store(fee, Block::FaultMemory, FAULT_MEMORY_VERSION, fm)
}

/// Calibrations a tester writes one after another (a 0x2E each).
fn calibrations() -> Vec<Calibration> {
    (0..4u32)
        .map(|k| Calibration {
            min_dwell_ms: 1_000 + 250 * k,
            charge_standstill_ms: 2_000 + 100 * k,
            soc_ceiling_pct: 76.0 + k as f32,
            ..Calibration::default()
        })
        .collect()
}

fn restarted_calibration<M: Medium>(fee: &mut Fee<M>) -> Option<Calibration> {
    let ecu = Ecu::from_storage(fee, 0);
    let lost = ecu.faults().records.iter().any(|r| r.dtc == Dtc::CalibrationInvalid);
    (!lost).then(|| *ecu.calibration())
}

/// The fault memories of [`fault_memories`] written, torn and restarted on
/// a medium of `S` slots per block.
fn tear_fault_memories<const S: usize>() -> Tally {
    let records = fault_memories();
    let t = tear(
        Fee::new(RamMedium::<S>::ERASED),
        Block::FaultMemory,
        FaultMemory::default(),
        &records,
        300,
        write_faults,
        restarted_faults,
    );
    eprintln!("fault memory, {S} slot(s): {t:?}");
    t
}

#[test]
fn a_fault_memory_write_torn_at_any_byte_leaves_the_new_record_or_the_previous() {
    let records = fault_memories();
    let t = tear_fault_memories::<2>();
    assert_eq!(t.lost, 0, "{t:?}");
    // both outcomes happen: the tears are not all before or all after
    assert!(t.new > 0 && t.previous > 0, "{t:?}");
    // each write torn at each byte (two ways) and at 300 subsets
    assert!(t.restarts > records.len() * (2 * 20 + 300), "{t:?}");
}

#[test]
fn a_calibration_write_torn_at_any_byte_leaves_the_new_calibration_or_the_previous() {
    let cals = calibrations();
    let t = tear(
        Fee::new(RamMedium::<2>::ERASED),
        Block::Calibration,
        Calibration::default(),
        &cals,
        300,
        |f, c| storage::store(f, Block::Calibration, CALIBRATION_VERSION, c),
        restarted_calibration,
    );
    eprintln!("calibration, two slots: {t:?}");
    assert_eq!(t.lost, 0, "{t:?}");
    assert!(t.new > 0 && t.previous > 0, "{t:?}");
}

#[test]
fn one_slot_loses_records() {
    // the check above, on a medium written in place: it must be able to fail
    let t = tear_fault_memories::<1>();
    assert!(t.lost > t.restarts / 2, "{t:?}");
}

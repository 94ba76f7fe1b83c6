//! Non-volatile records: postcard payloads framed with a magic, a version
//! and a CRC-32, behind a small trait (a flash page on a chip, a file on
//! Linux, RAM in tests).
use postcard::experimental::max_size::MaxSize;
use serde::{Serialize, de::DeserializeOwned};

use crate::Calibration;
use crate::diag::DiagRecord;
use crate::faults::FaultMemory;

/// Which record.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Block {
    /// The calibration.
    Calibration,
    /// The fault memory.
    FaultMemory,
    /// The diagnostic record (the VIN).
    Diagnostic,
    /// The SecOC record: the keys and the freshness master's trip counter.
    SecOc,
}

impl Block {
    /// Every block.
    pub const ALL: [Block; 4] = [Block::Calibration, Block::FaultMemory, Block::Diagnostic, Block::SecOc];

    /// Its place in [`Block::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// What went wrong reading or writing a block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StorageError {
    /// Nothing stored yet.
    Empty,
    /// The device failed.
    Device,
    /// The record does not fit the buffer or the device.
    TooLarge,
}

/// A record store: one slot per [`Block`].
pub trait Storage {
    /// Reads a block into `buf`, returning its length.
    fn read(&mut self, block: Block, buf: &mut [u8]) -> Result<usize, StorageError>;
    /// Replaces a block.
    fn write(&mut self, block: Block, data: &[u8]) -> Result<(), StorageError>;

    /// Runs `f` on a block's bytes. This reads them into a buffer on the
    /// stack ([`RECORD_CAPACITY`]); a store whose bytes are in memory (a
    /// chip's flash) lends them instead, which keeps that kilobyte off a
    /// small target's stack (#14).
    fn read_with<R>(&mut self, block: Block, f: impl FnOnce(&[u8]) -> R) -> Result<R, StorageError> {
        let mut buf = [0u8; RECORD_CAPACITY];
        let n = self.read(block, &mut buf)?;
        Ok(f(buf.get(..n).ok_or(StorageError::TooLarge)?))
    }

    /// Replaces a block with what `f` writes into the room it is given,
    /// returning the length written (or why it could not). This fills a
    /// buffer on the stack and [`Storage::write`]s it; a store in memory
    /// lets `f` write in place, as a flash sector is erased and then
    /// programmed, so a failed `f` leaves the block empty there.
    fn write_with(
        &mut self,
        block: Block,
        f: impl FnOnce(&mut [u8]) -> Result<usize, RecordError>,
    ) -> Result<(), RecordError> {
        let mut buf = [0u8; RECORD_CAPACITY];
        let n = f(&mut buf)?;
        self.write(block, buf.get(..n).ok_or(RecordError::Payload)?).map_err(RecordError::Storage)
    }
}

/// Why a record could not be used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RecordError {
    /// Reading failed.
    Storage(StorageError),
    /// Not a record of ours (bad magic or too short).
    Format,
    /// Written by another layout version.
    Version {
        /// Version found.
        found: u16,
        /// Version this firmware reads.
        expected: u16,
    },
    /// CRC mismatch: the bytes are corrupt.
    Crc,
    /// postcard could not decode or encode the payload.
    Payload,
}

const MAGIC: [u8; 2] = *b"HV";
const HEADER: usize = 4;
const TRAILER: usize = 4;

/// CRC-32/ISO-HDLC (IEEE 802.3, reflected, as zlib), from the `crc` crate;
/// bitwise (no table), as flash matters more than speed for a record
/// written on a fault.
pub(crate) const CRC32: crc::Crc<u32, crc::NoTable> = crc::Crc::<u32, crc::NoTable>::new(&crc::CRC_32_ISO_HDLC);

/// CRC-32 (IEEE 802.3, reflected, as zlib) of a record.
pub fn crc32(data: &[u8]) -> u32 {
    CRC32.checksum(data)
}

/// Frames `value` as `MAGIC | version (LE) | postcard | crc32 (LE)` into
/// `buf`; returns the used part.
pub fn encode_record<'b, T: Serialize>(value: &T, version: u16, buf: &'b mut [u8]) -> Result<&'b [u8], RecordError> {
    let too_small = RecordError::Storage(StorageError::TooLarge);
    let room = buf.len().checked_sub(HEADER + TRAILER).ok_or(too_small)?;
    let [v0, v1] = version.to_le_bytes();
    buf.get_mut(..HEADER).ok_or(too_small)?.copy_from_slice(&[MAGIC[0], MAGIC[1], v0, v1]);
    let body = buf.get_mut(HEADER..HEADER + room).ok_or(too_small)?;
    let n = postcard::to_slice(value, body).map_err(|_| RecordError::Payload)?.len();
    let total = HEADER + n;
    let crc = crc32(buf.get(..total).ok_or(RecordError::Payload)?);
    buf.get_mut(total..total + TRAILER).ok_or(RecordError::Payload)?.copy_from_slice(&crc.to_le_bytes());
    buf.get(..total + TRAILER).ok_or(RecordError::Payload)
}

/// Checks and decodes a record written by [`encode_record`].
pub fn decode_record<T: DeserializeOwned>(bytes: &[u8], version: u16) -> Result<T, RecordError> {
    postcard::from_bytes(record_payload(bytes, version)?).map_err(|_| RecordError::Payload)
}

/// Checks a record's framing (magic, CRC, version) and returns its postcard
/// payload, for a decoder of its own ([`FaultMemory::decode_in_place`]).
pub fn record_payload(bytes: &[u8], version: u16) -> Result<&[u8], RecordError> {
    let split = bytes.len().checked_sub(TRAILER).filter(|n| *n >= HEADER).ok_or(RecordError::Format)?;
    let (framed, crc_bytes) = bytes.split_at(split);
    let (Some(magic), Some(v), Some(payload)) = (framed.get(..2), framed.get(2..HEADER), framed.get(HEADER..)) else {
        return Err(RecordError::Format);
    };
    if magic != MAGIC {
        return Err(RecordError::Format);
    }
    let crc = crc_bytes.try_into().map(u32::from_le_bytes).map_err(|_| RecordError::Format)?;
    if crc32(framed) != crc {
        return Err(RecordError::Crc);
    }
    let found = v.try_into().map(u16::from_le_bytes).map_err(|_| RecordError::Format)?;
    if found != version {
        return Err(RecordError::Version { found, expected: version });
    }
    Ok(payload)
}

/// Reads and decodes a block.
pub fn load<S: Storage, T: DeserializeOwned>(s: &mut S, block: Block, version: u16) -> Result<T, RecordError> {
    s.read_with(block, |bytes| decode_record(bytes, version)).map_err(RecordError::Storage)?
}

/// Encodes and writes a block.
pub fn store<S: Storage, T: Serialize>(s: &mut S, block: Block, version: u16, value: &T) -> Result<(), RecordError> {
    s.write_with(block, |room| encode_record(value, version, room).map(|bytes| bytes.len()))
}

/// Largest record, bytes (a 1 KiB flash page).
pub const RECORD_CAPACITY: usize = 1024;

/// The largest calibration record, bytes: postcard's bound on its payload
/// (`MaxSize`, derived on every type in it) and the framing.
pub const CALIBRATION_RECORD_MAX: usize = HEADER + Calibration::POSTCARD_MAX_SIZE + TRAILER;

/// The largest fault memory record (every DTC slot used), bytes.
pub const FAULT_MEMORY_RECORD_MAX: usize = HEADER + FaultMemory::POSTCARD_MAX_SIZE + TRAILER;

/// The largest diagnostic record, bytes.
pub const DIAG_RECORD_MAX: usize = HEADER + DiagRecord::POSTCARD_MAX_SIZE + TRAILER;

/// The largest SecOC record, bytes.
pub const SECOC_RECORD_MAX: usize = HEADER + crate::secure::SecOcRecord::POSTCARD_MAX_SIZE + TRAILER;

const _: () = assert!(
    CALIBRATION_RECORD_MAX <= RECORD_CAPACITY
        && FAULT_MEMORY_RECORD_MAX <= RECORD_CAPACITY
        && DIAG_RECORD_MAX <= RECORD_CAPACITY
        && SECOC_RECORD_MAX <= RECORD_CAPACITY
);

/// The largest record of a block: the room a store must give it.
pub const fn record_max(block: Block) -> usize {
    match block {
        Block::Calibration => CALIBRATION_RECORD_MAX,
        Block::FaultMemory => FAULT_MEMORY_RECORD_MAX,
        Block::Diagnostic => DIAG_RECORD_MAX,
        Block::SecOc => SECOC_RECORD_MAX,
    }
}

/// A RAM store: for tests, and for a chip without flash emulation.
#[derive(Clone, Debug, Default)]
pub struct RamStorage {
    /// Stored calibration bytes.
    pub calibration: heapless::Vec<u8, RECORD_CAPACITY>,
    /// Stored fault memory bytes.
    pub faults: heapless::Vec<u8, RECORD_CAPACITY>,
    /// Stored diagnostic record bytes.
    pub diagnostic: heapless::Vec<u8, RECORD_CAPACITY>,
    /// Stored SecOC record bytes.
    pub secoc: heapless::Vec<u8, RECORD_CAPACITY>,
}

impl Storage for RamStorage {
    fn read(&mut self, block: Block, buf: &mut [u8]) -> Result<usize, StorageError> {
        let src = match block {
            Block::Calibration => &self.calibration,
            Block::FaultMemory => &self.faults,
            Block::Diagnostic => &self.diagnostic,
            Block::SecOc => &self.secoc,
        };
        if src.is_empty() {
            return Err(StorageError::Empty);
        }
        buf.get_mut(..src.len()).ok_or(StorageError::TooLarge)?.copy_from_slice(src);
        Ok(src.len())
    }

    fn write(&mut self, block: Block, data: &[u8]) -> Result<(), StorageError> {
        let dst = match block {
            Block::Calibration => &mut self.calibration,
            Block::FaultMemory => &mut self.faults,
            Block::Diagnostic => &mut self.diagnostic,
            Block::SecOc => &mut self.secoc,
        };
        dst.clear();
        dst.extend_from_slice(data).map_err(|_| StorageError::TooLarge)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Mode;
    use crate::faults::{Dtc, DtcRecord, FAULT_CAPACITY, FreezeFrame};

    #[test]
    fn the_largest_records_are_as_long_as_their_bounds() {
        // every DTC slot used; every integer at its largest, so that each
        // varint takes its most bytes
        let freeze = FreezeFrame {
            time_ms: u32::MAX,
            mode: Mode::Synergy,
            engine_speed_rpm: f32::MAX,
            vehicle_speed_kph: f32::MAX,
            soc_pct: f32::MAX,
            throttle_pct: f32::MAX,
            can_id: u16::MAX,
        };
        let rec = DtcRecord {
            dtc: Dtc::MgOverspeed,
            status: 0xFF,
            occurrences: u16::MAX,
            aging_cycles: u8::MAX,
            freeze,
            last_ms: u32::MAX,
        };
        let mut fm = FaultMemory::default();
        for _ in 0..FAULT_CAPACITY {
            assert!(fm.records.push(rec).is_ok());
        }
        let mut buf = [0u8; RECORD_CAPACITY];
        assert_eq!(encode_record(&fm, u16::MAX, &mut buf).map(|b| b.len()), Ok(FAULT_MEMORY_RECORD_MAX));
        let cal = Calibration {
            task_period_ms: u16::MAX,
            step_budget_us: u32::MAX,
            min_dwell_ms: u32::MAX,
            timeout_cycles: u8::MAX,
            e2e_max_delta: u8::MAX,
            recovery_debounce_ms: u32::MAX,
            synergy_retry_ms: u32::MAX,
            drive_limit_debounce_ms: u32::MAX,
            charge_standstill_ms: u32::MAX,
            launch_brake_release_ms: u32::MAX,
            engine_stop_standstill_ms: u32::MAX,
            sun_sync_max_ms: u32::MAX,
            ..Calibration::default()
        };
        assert_eq!(encode_record(&cal, u16::MAX, &mut buf).map(|b| b.len()), Ok(CALIBRATION_RECORD_MAX));
        assert_eq!(record_max(Block::FaultMemory), FAULT_MEMORY_RECORD_MAX);
        assert_eq!(record_max(Block::Calibration), CALIBRATION_RECORD_MAX);
    }

    #[test]
    fn crc32_has_the_catalogue_check_value() {
        // CRC-32/ISO-HDLC's check value (the CRC of "123456789") and zlib's
        // CRC of the empty input.
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
    }
}

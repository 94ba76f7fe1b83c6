//! Records that survive a reset or a power loss at any instant, as flash
//! EEPROM emulation does (AUTOSAR SWS Flash EEPROM Emulation, "Fee": a block
//! kept in more than one place, the newest valid instance read back).
//!
//! Each [`Block`] has two slots in a [`Medium`]. A write goes into the slot
//! that does not hold the newest valid record, and only then can the new one
//! win: until its last byte is programmed its check fails, and the other
//! slot, untouched, still holds the previous record. A reset at any instant
//! of a write therefore leaves either the new record or the previous one;
//! never neither.
//!
//! A slot is laid out as its block's record bytes, then, at the slot's end, a
//! trailer written after them (a flash is programmed upwards):
//!
//! ```text
//! | record (n bytes) | unused | n: u16 LE | sequence: u32 LE | CRC-32 LE |
//! ```
//!
//! The CRC-32 (the records' own, [`crate::storage::crc32`]) covers the record's `n` bytes, `n`
//! and the sequence. The sequence number counts the block's writes; of two
//! valid slots the one whose sequence is ahead (serial number arithmetic,
//! RFC 1982, so that it may wrap) is the newest.
//!
//! A medium with one slot per block is written in place: the layout and the
//! check are the same, and a reset mid-write loses the record. That is how
//! the tests show that the second slot is what keeps it.
use crate::storage::{Block, RecordError, Storage, StorageError};

/// The trailer's length: `n`, the sequence and the CRC, bytes.
pub const TRAILER: usize = 2 + 4 + 4;

/// A slot's length for a block: its largest record and the trailer.
pub const fn slot_len(block: Block) -> usize {
    crate::storage::record_max(block) + TRAILER
}

/// Where the slots are: a flash sector's worth of bytes per slot (RAM kept
/// over a reset on the firmware image, a file in a test).
pub trait Medium {
    /// Slots per block: 2 (or 1, which is written in place and does not
    /// survive a reset mid-write).
    const SLOTS: usize;

    /// Runs `f` on slot `slot` (below [`Medium::SLOTS`]) of `block`: at
    /// least [`slot_len`] bytes, which it may read or program in place.
    fn with_slot<R>(&mut self, block: Block, slot: usize, f: impl FnOnce(&mut [u8]) -> R) -> R;
}

/// A slot's record, if its check holds: its length and sequence.
fn valid(bytes: &[u8]) -> Option<(usize, u32)> {
    let at = bytes.len().checked_sub(TRAILER)?;
    let (body, trailer) = bytes.split_at(at);
    let n = usize::from(u16::from_le_bytes(trailer.get(..2)?.try_into().ok()?));
    let seq = u32::from_le_bytes(trailer.get(2..6)?.try_into().ok()?);
    let crc = u32::from_le_bytes(trailer.get(6..10)?.try_into().ok()?);
    let record = body.get(..n)?;
    (n > 0 && check(record, trailer.get(..6)?) == crc).then_some((n, seq))
}

/// The CRC over the record and the first six bytes of the trailer.
fn check(record: &[u8], len_and_seq: &[u8]) -> u32 {
    let mut digest = crate::storage::CRC32.digest();
    digest.update(record);
    digest.update(len_and_seq);
    digest.finalize()
}

/// Whether sequence `a` is ahead of `b` (RFC 1982 over 32 bits).
const fn ahead(a: u32, b: u32) -> bool {
    a != b && a.wrapping_sub(b) < 0x8000_0000
}

/// The records of a [`Medium`], two instances per block.
#[derive(Debug)]
pub struct Fee<M> {
    /// The slots.
    pub medium: M,
}

impl<M: Medium> Fee<M> {
    /// Records in `medium`.
    pub const fn new(medium: M) -> Self {
        Fee { medium }
    }

    /// The slot holding the block's newest valid record: its index, length
    /// and sequence.
    pub fn newest(&mut self, block: Block) -> Option<(usize, usize, u32)> {
        let mut best: Option<(usize, usize, u32)> = None;
        for slot in 0..M::SLOTS {
            if let Some((n, seq)) = self.medium.with_slot(block, slot, |b| valid(b))
                && best.is_none_or(|(_, _, s)| ahead(seq, s))
            {
                best = Some((slot, n, seq));
            }
        }
        best
    }
}

fn trailer_of(bytes: &mut [u8]) -> Result<(&mut [u8], &mut [u8]), RecordError> {
    let at = bytes.len().checked_sub(TRAILER).ok_or(RecordError::Storage(StorageError::TooLarge))?;
    Ok(bytes.split_at_mut(at))
}

impl<M: Medium> Storage for Fee<M> {
    fn read(&mut self, block: Block, buf: &mut [u8]) -> Result<usize, StorageError> {
        self.read_with(block, |bytes| {
            buf.get_mut(..bytes.len()).ok_or(StorageError::TooLarge)?.copy_from_slice(bytes);
            Ok(bytes.len())
        })?
    }

    /// The newest record's bytes, lent from the medium.
    fn read_with<R>(&mut self, block: Block, f: impl FnOnce(&[u8]) -> R) -> Result<R, StorageError> {
        let (slot, n, _) = self.newest(block).ok_or(StorageError::Empty)?;
        self.medium.with_slot(block, slot, |b| b.get(..n).map(f).ok_or(StorageError::Device))
    }

    fn write(&mut self, block: Block, data: &[u8]) -> Result<(), StorageError> {
        self.write_with(block, |room| {
            room.get_mut(..data.len()).ok_or(RecordError::Storage(StorageError::TooLarge))?.copy_from_slice(data);
            Ok(data.len())
        })
        .map_err(|e| match e {
            RecordError::Storage(e) => e,
            _ => StorageError::Device,
        })
    }

    /// `f` writes the record into the other slot, in place; the trailer
    /// follows. A failed `f` leaves that slot invalid and the previous
    /// record where it was.
    fn write_with(
        &mut self,
        block: Block,
        f: impl FnOnce(&mut [u8]) -> Result<usize, RecordError>,
    ) -> Result<(), RecordError> {
        let newest = self.newest(block);
        let seq = newest.map_or(1, |(_, _, s)| s.wrapping_add(1));
        // the other slot (the first if none is valid); in place with one
        let slot = match newest {
            Some((s, _, _)) if M::SLOTS > 1 => (s + 1) % M::SLOTS,
            _ => 0,
        };
        self.medium.with_slot(block, slot, |bytes| {
            let (body, trailer) = trailer_of(bytes)?;
            let n = f(body)?;
            let len = u16::try_from(n).map_err(|_| RecordError::Storage(StorageError::TooLarge))?;
            let record = body.get(..n).filter(|r| !r.is_empty()).ok_or(RecordError::Storage(StorageError::TooLarge))?;
            let mut head = [0u8; 6];
            let (l, s) = head.split_at_mut(2);
            l.copy_from_slice(&len.to_le_bytes());
            s.copy_from_slice(&seq.to_le_bytes());
            let crc = check(record, &head);
            let (first, last) = trailer.split_at_mut(6);
            first.copy_from_slice(&head);
            last.copy_from_slice(&crc.to_le_bytes());
            Ok(())
        })
    }
}

/// A medium in RAM, for tests: `S` slots per block.
#[derive(Clone, Debug)]
pub struct RamMedium<const S: usize> {
    /// The slots, block by block ([`Block::index`]), each [`RECORD_SLOT`] long.
    pub slots: [[[u8; RECORD_SLOT]; S]; Block::ALL.len()],
}

/// The room of a [`RamMedium`]'s slots: the largest block's.
pub const RECORD_SLOT: usize = max_slot();

const fn max_slot() -> usize {
    const fn max(a: usize, b: usize) -> usize {
        if a > b { a } else { b }
    }
    let cal_faults = max(slot_len(Block::Calibration), slot_len(Block::FaultMemory));
    max(cal_faults, max(slot_len(Block::Diagnostic), slot_len(Block::SecOc)))
}

impl<const S: usize> RamMedium<S> {
    /// Every slot as an erased flash leaves it (0xFF).
    pub const ERASED: Self = RamMedium { slots: [[[0xFF; RECORD_SLOT]; S]; Block::ALL.len()] };
}

impl<const S: usize> Default for RamMedium<S> {
    fn default() -> Self {
        Self::ERASED
    }
}

impl<const S: usize> Medium for RamMedium<S> {
    const SLOTS: usize = S;

    fn with_slot<R>(&mut self, block: Block, slot: usize, f: impl FnOnce(&mut [u8]) -> R) -> R {
        let mut none = [0u8; 0];
        let bytes = self
            .slots
            .get_mut(block.index())
            .and_then(|b| b.get_mut(slot))
            .map(|s| s.as_mut_slice())
            .and_then(|s| s.get_mut(..slot_len(block)))
            .unwrap_or(&mut none);
        f(bytes)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::indexing_slicing)]
mod tests {
    use super::*;

    #[test]
    fn sequences_compare_across_the_wrap() {
        assert!(ahead(2, 1));
        assert!(!ahead(1, 2));
        assert!(!ahead(7, 7));
        assert!(ahead(0, u32::MAX));
        assert!(ahead(3, u32::MAX - 2));
        assert!(!ahead(u32::MAX, 0));
        // half the circle away: the older
        assert!(ahead(0x7FFF_FFFF, 0));
        assert!(!ahead(0x8000_0000, 0));
    }

    #[test]
    fn the_slots_alternate_and_the_newest_is_read() {
        let mut fee = Fee::new(RamMedium::<2>::ERASED);
        let mut buf = [0u8; 16];
        assert_eq!(fee.read(Block::Diagnostic, &mut buf), Err(StorageError::Empty));
        for k in 1..=5u8 {
            fee.write(Block::Diagnostic, &[k; 3]).unwrap();
            assert_eq!(fee.read(Block::Diagnostic, &mut buf), Ok(3));
            assert_eq!(buf[..3], [k; 3]);
            assert_eq!(fee.newest(Block::Diagnostic), Some((usize::from(1 - k % 2), 3, u32::from(k))));
        }
        // the other blocks are untouched
        assert_eq!(fee.read(Block::FaultMemory, &mut buf), Err(StorageError::Empty));
    }

    #[test]
    fn a_failed_write_keeps_the_previous_record() {
        let mut fee = Fee::new(RamMedium::<2>::ERASED);
        fee.write(Block::Calibration, b"old").unwrap();
        let r = fee.write_with(Block::Calibration, |room| {
            room[..2].copy_from_slice(b"ne");
            Err(RecordError::Payload)
        });
        assert_eq!(r, Err(RecordError::Payload));
        let mut buf = [0u8; 8];
        assert_eq!(fee.read(Block::Calibration, &mut buf), Ok(3));
        assert_eq!(&buf[..3], b"old");
        // an empty record is refused, and the old one kept
        assert_eq!(fee.write(Block::Calibration, b""), Err(StorageError::TooLarge));
        assert_eq!(fee.read(Block::Calibration, &mut buf), Ok(3));
    }

    #[test]
    fn the_sequence_wraps_and_the_newest_still_wins() {
        let mut fee = Fee::new(RamMedium::<2>::ERASED);
        fee.write(Block::Diagnostic, b"a").unwrap();
        // as if written 2^32 - 2 times: slot 0 at u32::MAX - 1
        fee.medium.with_slot(Block::Diagnostic, 0, |b| {
            let at = b.len() - TRAILER;
            let (body, trailer) = b.split_at_mut(at);
            trailer[2..6].copy_from_slice(&(u32::MAX - 1).to_le_bytes());
            let crc = check(&body[..1], &trailer[..6]);
            trailer[6..].copy_from_slice(&crc.to_le_bytes());
        });
        for (k, expected_seq) in [(b'b', u32::MAX), (b'c', 0), (b'd', 1)] {
            fee.write(Block::Diagnostic, &[k]).unwrap();
            let mut buf = [0u8; 1];
            assert_eq!(fee.read(Block::Diagnostic, &mut buf), Ok(1));
            assert_eq!((buf[0], fee.newest(Block::Diagnostic).map(|n| n.2)), (k, Some(expected_seq)));
        }
    }
}

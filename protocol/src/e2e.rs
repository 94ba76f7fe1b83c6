//! AUTOSAR E2E Profile 11 (variant 1A: DataIDMode BOTH) over an 8-byte payload.
//!
//! - byte 0: CRC-8 SAE J1850 (polynomial 0x1D), computed as the profile does:
//!   `Crc_CalculateCRC8` over the data ID's low byte, its high byte, then
//!   bytes 1..8, each call with start value 0xFF and `IsFirstCall = FALSE`,
//!   and the result XORed with 0xFF;
//! - low nibble of byte 1: the alive counter, 0..=14, wrapping 14 → 0.
//!
//! The data ID of each message is the DBC attribute `E2EDataId`.
//!
//! [`E2eReceiver`] is the check side. Unlike the AUTOSAR reference check,
//! which stores the received counter even for a repeated or out-of-sequence
//! frame, it moves its stored counter only on an accepted frame: a replayed
//! or corrupted frame can neither advance nor rewind it. After a real gap
//! (more than `max_delta` frames lost) it resynchronises once two
//! consecutive frames agree with each other.

/// E2E parameters of one message, from the DBC's attributes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct E2eConfig {
    /// `E2EDataId`: the 16-bit data ID mixed into the CRC.
    pub data_id: u16,
    /// `GenMsgCycleTime`.
    pub cycle_time_ms: u16,
    /// `E2ETimeoutCycles`: missed cycles before the receiver times out.
    pub timeout_cycles: u8,
}

impl E2eConfig {
    /// How long a receiver waits for the next frame before it calls the
    /// message lost.
    pub const fn timeout_ms(&self) -> u32 {
        self.cycle_time_ms as u32 * self.timeout_cycles as u32
    }
}

/// Largest alive counter value of Profile 11.
pub const COUNTER_MAX: u8 = 14;

/// The CRC register after eight shifts from each byte value (polynomial
/// 0x1D, MSB first): the Crc library's table variant, 256 B of flash for
/// one look-up a byte instead of eight shifts (the bitwise form stays in
/// the tests as the reference).
const CRC8_SAE_J1850_TABLE: [u8; 256] = {
    let mut table = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = i as u8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x80 != 0 { (crc << 1) ^ 0x1D } else { crc << 1 };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
};

/// AUTOSAR `Crc_CalculateCRC8` (CRC-8 SAE J1850: polynomial 0x1D, initial
/// value 0xFF, final XOR 0xFF), with the library's chaining semantics.
pub fn crc8_sae_j1850(data: &[u8], start_value: u8, first_call: bool) -> u8 {
    let mut crc = if first_call { 0xFF } else { start_value ^ 0xFF };
    for &b in data {
        crc = CRC8_SAE_J1850_TABLE[usize::from(crc ^ b)];
    }
    crc ^ 0xFF
}

/// The Profile 11 CRC of a payload (byte 0 is not read).
pub fn p11_crc(data_id: u16, payload: &[u8; 8]) -> u8 {
    let [lo, hi] = data_id.to_le_bytes();
    let crc = crc8_sae_j1850(&[lo], 0xFF, false);
    let crc = crc8_sae_j1850(&[hi], crc, false);
    crc8_sae_j1850(&payload[1..], crc, false) ^ 0xFF
}

/// The alive counter of a payload.
pub const fn counter_of(payload: &[u8; 8]) -> u8 {
    payload[1] & 0x0F
}

/// Writes `counter` and then the CRC into a payload.
pub fn protect(data_id: u16, counter: u8, payload: &mut [u8; 8]) {
    payload[1] = (payload[1] & 0xF0) | (counter % (COUNTER_MAX + 1));
    payload[0] = p11_crc(data_id, payload);
}

/// The sending side: one alive counter per message.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct E2eSender {
    next: u8,
}

impl E2eSender {
    /// A sender whose first frame carries counter 0.
    pub const fn new() -> Self {
        Self { next: 0 }
    }

    /// Protects a payload with the next counter value.
    pub fn protect(&mut self, data_id: u16, payload: &mut [u8; 8]) {
        protect(data_id, self.next, payload);
        self.next = if self.next >= COUNTER_MAX { 0 } else { self.next + 1 };
    }
}

/// Why a frame was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum E2eError {
    /// The CRC does not match (corrupted, or another data ID).
    Crc {
        /// CRC in the frame.
        received: u8,
        /// CRC computed over the frame.
        computed: u8,
    },
    /// Counter 15: not a Profile 11 value.
    InvalidCounter(u8),
    /// The same counter as the last accepted frame: a repeated frame.
    Repeated(u8),
    /// The counter jumped by more than `max_delta`.
    WrongSequence {
        /// Counter of the last accepted frame.
        last: u8,
        /// Counter received.
        received: u8,
    },
}

impl core::fmt::Display for E2eError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            E2eError::Crc { received, computed } => {
                write!(f, "E2E CRC mismatch: frame has {received:#04x}, computed {computed:#04x}")
            }
            E2eError::InvalidCounter(c) => write!(f, "E2E counter {c} is not a Profile 11 value (0..=14)"),
            E2eError::Repeated(c) => write!(f, "E2E counter {c} repeated"),
            E2eError::WrongSequence { last, received } => {
                write!(f, "E2E counter jumped from {last} to {received}")
            }
        }
    }
}

/// A frame accepted by [`E2eReceiver::check`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum E2eOk {
    /// The first frame since start or reset.
    Initial,
    /// The next counter value.
    Ok,
    /// Frames were lost, but no more than `max_delta - 1`.
    OkSomeLost(u8),
    /// After a gap, two consecutive frames agreed: the receiver resynchronised.
    Resynchronised,
}

/// The receiving side of one message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct E2eReceiver {
    last: Option<u8>,
    /// A counter seen out of sequence, kept to resynchronise on its successor.
    candidate: Option<u8>,
    max_delta: u8,
}

impl E2eReceiver {
    /// A receiver that accepts counter jumps of up to `max_delta`
    /// (1: no frame may be lost).
    pub const fn new(max_delta: u8) -> Self {
        Self { last: None, candidate: None, max_delta }
    }

    /// Counter of the last accepted frame.
    pub const fn last_counter(&self) -> Option<u8> {
        self.last
    }

    /// Forgets the stored counter (after a timeout): the next good frame is
    /// accepted as [`E2eOk::Initial`].
    pub fn reset(&mut self) {
        self.last = None;
        self.candidate = None;
    }

    /// Checks a payload's CRC and counter; moves the stored counter only when
    /// the frame is accepted.
    pub fn check(&mut self, data_id: u16, payload: &[u8; 8]) -> Result<E2eOk, E2eError> {
        let computed = p11_crc(data_id, payload);
        if payload[0] != computed {
            return Err(E2eError::Crc { received: payload[0], computed });
        }
        let rx = counter_of(payload);
        if rx > COUNTER_MAX {
            return Err(E2eError::InvalidCounter(rx));
        }
        let Some(last) = self.last else {
            self.last = Some(rx);
            self.candidate = None;
            return Ok(E2eOk::Initial);
        };
        let delta = (rx + COUNTER_MAX + 1 - last) % (COUNTER_MAX + 1);
        if delta == 0 {
            return Err(E2eError::Repeated(rx));
        }
        if delta <= self.max_delta {
            self.last = Some(rx);
            self.candidate = None;
            return Ok(if delta == 1 { E2eOk::Ok } else { E2eOk::OkSomeLost(delta - 1) });
        }
        if self.candidate.is_some_and(|c| rx == (c + 1) % (COUNTER_MAX + 1)) {
            self.last = Some(rx);
            self.candidate = None;
            return Ok(E2eOk::Resynchronised);
        }
        self.candidate = Some(rx);
        Err(E2eError::WrongSequence { last, received: rx })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// AUTOSAR SWS CRC Library, check values of `Crc_CalculateCRC8`.
    #[test]
    fn crc8_matches_autosar_check_values() {
        let cases: &[(&[u8], u8)] = &[
            (&[0x00, 0x00, 0x00, 0x00], 0x59),
            (&[0xF2, 0x01, 0x83], 0x37),
            (&[0x0F, 0xAA, 0x00, 0x55], 0x79),
            (&[0x00, 0xFF, 0x55, 0x11], 0xB8),
            (&[0x33, 0x22, 0x55, 0xAA, 0xBB, 0xCC, 0xDD, 0xEE, 0xFF], 0xCB),
            (&[0x92, 0x6B, 0x55], 0x8C),
            (&[0xFF, 0xFF, 0xFF, 0xFF], 0x74),
        ];
        for (data, want) in cases {
            assert_eq!(crc8_sae_j1850(data, 0xFF, true), *want, "{data:02x?}");
        }
        assert_eq!(crc8_sae_j1850(b"123456789", 0xFF, true), 0x4B);
    }

    /// The shift register, bit by bit: what the table holds.
    fn crc8_bitwise(data: &[u8], start_value: u8, first_call: bool) -> u8 {
        let mut crc = if first_call { 0xFF } else { start_value ^ 0xFF };
        for &b in data {
            crc ^= b;
            for _ in 0..8 {
                crc = if crc & 0x80 != 0 { (crc << 1) ^ 0x1D } else { crc << 1 };
            }
        }
        crc ^ 0xFF
    }

    #[test]
    fn the_table_is_the_shift_register() {
        // every register value and byte, chained and not
        for start in 0..=255u8 {
            for b in 0..=255u8 {
                assert_eq!(crc8_sae_j1850(&[b], start, false), crc8_bitwise(&[b], start, false), "{start:#x} {b:#x}");
            }
        }
        // payloads of every length from a simple generator
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut data = [0u8; 64];
        for len in 0..=data.len() {
            for b in &mut data[..len] {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                *b = x as u8;
            }
            let data = &data[..len];
            assert_eq!(crc8_sae_j1850(data, 0xFF, true), crc8_bitwise(data, 0xFF, true), "{data:02x?}");
        }
    }

    #[test]
    fn chained_calls_equal_one_call() {
        let data = [1u8, 2, 3, 4, 5, 6, 7];
        let one = crc8_sae_j1850(&data, 0xFF, true);
        let first = crc8_sae_j1850(&data[..3], 0xFF, true);
        assert_eq!(crc8_sae_j1850(&data[3..], first, false), one);
    }

    /// AUTOSAR PRS E2E Protocol, Profile 11 example (variant 1A, DataIDMode
    /// BOTH): data ID 0x123, eight zero bytes.
    #[test]
    fn p11_matches_prs_example() {
        let mut tx = E2eSender::new();
        let mut p = [0u8; 8];
        tx.protect(0x123, &mut p);
        assert_eq!(p, [0xCC, 0x00, 0, 0, 0, 0, 0, 0]);
        let mut p = [0u8; 8];
        tx.protect(0x123, &mut p);
        assert_eq!(p, [0x91, 0x01, 0, 0, 0, 0, 0, 0]);
    }

    fn frame(counter: u8) -> [u8; 8] {
        let mut p = [0, 0, 1, 2, 3, 4, 5, 6];
        protect(0x1100, counter, &mut p);
        p
    }

    #[test]
    fn receiver_sequence() {
        let mut rx = E2eReceiver::new(2);
        assert_eq!(rx.check(0x1100, &frame(13)), Ok(E2eOk::Initial));
        assert_eq!(rx.check(0x1100, &frame(14)), Ok(E2eOk::Ok));
        assert_eq!(rx.check(0x1100, &frame(0)), Ok(E2eOk::Ok), "wraps 14 → 0");
        assert_eq!(rx.check(0x1100, &frame(2)), Ok(E2eOk::OkSomeLost(1)));
        assert_eq!(rx.check(0x1100, &frame(2)), Err(E2eError::Repeated(2)));
        assert_eq!(rx.last_counter(), Some(2));
    }

    #[test]
    fn rejected_frames_do_not_move_the_stored_counter() {
        let mut rx = E2eReceiver::new(2);
        rx.check(0x1100, &frame(5)).unwrap();
        // corrupted
        let mut bad = frame(6);
        bad[4] ^= 0x40;
        assert!(matches!(rx.check(0x1100, &bad), Err(E2eError::Crc { .. })));
        // another message's data ID (masquerade)
        assert!(matches!(rx.check(0x1101, &frame(6)), Err(E2eError::Crc { .. })));
        // replayed old frame
        assert_eq!(rx.check(0x1100, &frame(1)), Err(E2eError::WrongSequence { last: 5, received: 1 }));
        assert_eq!(rx.last_counter(), Some(5));
        // the genuine successor is still accepted
        assert_eq!(rx.check(0x1100, &frame(6)), Ok(E2eOk::Ok));
    }

    #[test]
    fn resynchronises_after_a_real_gap() {
        let mut rx = E2eReceiver::new(2);
        rx.check(0x1100, &frame(0)).unwrap();
        assert!(rx.check(0x1100, &frame(8)).is_err());
        assert_eq!(rx.check(0x1100, &frame(9)), Ok(E2eOk::Resynchronised));
        assert_eq!(rx.check(0x1100, &frame(10)), Ok(E2eOk::Ok));
    }

    #[test]
    fn counter_15_is_refused() {
        let mut p = [0u8; 8];
        p[1] = 0x0F;
        p[0] = p11_crc(0x1100, &p);
        assert_eq!(E2eReceiver::new(2).check(0x1100, &p), Err(E2eError::InvalidCounter(15)));
    }
}

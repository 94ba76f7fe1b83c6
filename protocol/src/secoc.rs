//! AUTOSAR SecOC (SWS Secure Onboard Communication; PRS SecOC Protocol,
//! "profile 1: 24Bit-CMAC-8Bit-FV"): a truncated AES-128 CMAC (RFC 4493)
//! over the data ID, the authentic payload and the complete freshness value,
//! with the freshness value's low 8 bits sent beside it.
//!
//! **The secured PDU** (PRS SecOC, "Secured I-PDU"): the authentic payload,
//! then the truncated freshness value (1 byte), then the truncated
//! authenticator (the CMAC's leftmost 3 bytes).
//!
//! **Data to authenticator** (PRS SecOC, "Authenticator"): the data ID (2
//! bytes, big-endian), the authentic payload, the complete freshness value (8
//! bytes, big-endian). The complete value is never sent: the receiver
//! rebuilds it from its own state and the truncated bits, and a wrong
//! rebuild (a replay, a forgery) fails the MAC.
//!
//! **The freshness value** (SWS SecOC's freshness value manager, "Freshness
//! Value based on a trip counter, a reset counter and message counters"),
//! 64 bits, most significant first:
//!
//! | bits | field | changes |
//! |---|---|---|
//! | 63..48 | trip counter (16 bits) | +1 each key cycle, at the master's start-up; kept in the records |
//! | 47..28 | reset counter (20 bits) | +1 each reset cycle of the master (its sync message) |
//! | 27..2 | message counter (26 bits) | +1 each secured PDU sent; 0 when the reset counter moves |
//! | 1..0 | reset flag | the reset counter's low 2 bits |
//!
//! The truncated value sent is bits 7..0: the message counter's low 6 bits
//! and the reset flag. The fields' order makes the 64-bit value grow with
//! every secured PDU of a sender: a receiver accepts a value only if it is
//! strictly greater than the last it accepted (SWS SecOC, "the freshness
//! value shall be greater than the last accepted").
//!
//! This module is `no_std` and allocation-free: every buffer is a fixed
//! array, and every input length is checked before it is used.
use aes::Aes128;
use aes::cipher::{BlockEncrypt, KeyInit};

/// Bytes of the truncated authenticator (profile 1: 24 bits).
pub const MAC_BYTES: usize = 3;
/// Bytes of the truncated freshness value sent (profile 1: 8 bits).
pub const FV_TX_BYTES: usize = 1;
/// What SecOC adds to an authentic payload.
pub const AUTH_BYTES: usize = FV_TX_BYTES + MAC_BYTES;
/// The largest authentic payload this stack secures (a classic frame).
pub const MAX_AUTHENTIC_BYTES: usize = 8;

/// Bits of each counter of the freshness value.
pub const TRIP_BITS: u32 = 16;
/// Reset counter bits.
pub const RESET_BITS: u32 = 20;
/// Message counter bits.
pub const MESSAGE_BITS: u32 = 26;
/// The message counter's bits sent beside the reset flag.
pub const MESSAGE_TX_BITS: u32 = 6;

/// Largest trip counter.
pub const TRIP_MAX: u16 = u16::MAX;
/// Largest reset counter: at it, the master starts a new trip.
pub const RESET_MAX: u32 = (1 << RESET_BITS) - 1;
/// Largest message counter: at it, a sender refuses to send until the
/// next reset cycle (its value would repeat).
pub const MESSAGE_MAX: u32 = (1 << MESSAGE_BITS) - 1;

/// A 128-bit key.
pub type Key = [u8; 16];

/// The complete freshness value of one secured PDU.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Freshness {
    /// Key cycles of the freshness master.
    pub trip: u16,
    /// Reset cycles within the trip.
    pub reset: u32,
    /// Secured PDUs of this sender within the reset cycle.
    pub message: u32,
}

impl Freshness {
    /// The 64-bit value (the layout above; the reset flag from `reset`).
    pub const fn value(&self) -> u64 {
        ((self.trip as u64) << 48)
            | (((self.reset & RESET_MAX) as u64) << 28)
            | (((self.message & MESSAGE_MAX) as u64) << 2)
            | (self.reset & 3) as u64
    }

    /// The 8 bits sent: the message counter's low 6 bits, the reset flag.
    pub const fn truncated(&self) -> u8 {
        (((self.message & 0x3F) << 2) | (self.reset & 3)) as u8
    }
}

/// Why a secured PDU was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SecOcError {
    /// Shorter than the authentication information, or an authentic part
    /// longer than [`MAX_AUTHENTIC_BYTES`].
    Length(usize),
    /// No sync message accepted yet: there is no trip and reset to build
    /// the freshness value from.
    NotSynchronised,
    /// The reset flag names a reset cycle neither the receiver's nor the
    /// next nor the last one.
    ResetFlag(u8),
    /// No rebuilt freshness value made the MAC match (a forgery, a replay
    /// from another trip, or more frames lost than the attempts cover).
    Mac,
    /// The MAC matched a freshness value not newer than the last accepted:
    /// a replay.
    Replay,
    /// The sender's message counter is exhausted for this reset cycle.
    Exhausted,
    /// A sync message's reset counter beyond [`RESET_MAX`].
    Range(u32),
    /// A cryptographic PDU with no authentic frame held, or with the link
    /// of another (`secured`): nothing to authenticate.
    Unpaired,
}

/// The CMAC of `data_id || authentic || fv` (data to authenticator), all 16
/// bytes.
pub fn cmac<K: SecOcKey + ?Sized>(key: &K, data_id: u16, authentic: &[u8], fv: u64) -> [u8; 16] {
    key.cmac(&[&data_id.to_be_bytes(), authentic, &fv.to_be_bytes()])
}

/// A key as the CMAC takes it: a bare [`Key`] (its AES key schedule and
/// CMAC subkeys worked out at each use: tools, tests), or a [`MacKey`]
/// (worked out once: a node's frames).
pub trait SecOcKey {
    /// The AES-128 CMAC (RFC 4493) of the concatenation of `parts`.
    fn cmac(&self, parts: &[&[u8]]) -> [u8; 16];
}

impl SecOcKey for Key {
    fn cmac(&self, parts: &[&[u8]]) -> [u8; 16] {
        MacKey::new(self).cmac(parts)
    }
}

/// A key with its AES-128 key schedule and CMAC subkeys K1, K2 (RFC 4493,
/// 2.3) worked out once. A message is then run through the block cipher by
/// reference, 16 bytes of state: no copy of the key schedule per message
/// (`cmac::Cmac`'s clone put 388 B of it on the image's stack, its largest
/// frame with SecOC, #31).
#[derive(Clone)]
pub struct MacKey {
    cipher: Aes128,
    k1: [u8; 16],
    k2: [u8; 16],
}

impl MacKey {
    /// The key's schedule and subkeys (RFC 4493, 2.3: L = AES-128(K, 0¹²⁸),
    /// K1 = L·x, K2 = K1·x in GF(2¹²⁸)).
    pub fn new(key: &Key) -> Self {
        let cipher = Aes128::new(key.into());
        let mut l = [0u8; 16];
        cipher.encrypt_block((&mut l).into());
        let k1 = double(&l);
        let k2 = double(&k1);
        MacKey { cipher, k1, k2 }
    }
}

impl SecOcKey for MacKey {
    /// RFC 4493, 2.4: the message in 16-byte blocks, chained through the
    /// cipher; the last block XORed with K1 if it is whole, else padded
    /// (10*) and XORed with K2 (an empty message is one padded block).
    fn cmac(&self, parts: &[&[u8]]) -> [u8; 16] {
        let mut x = [0u8; 16];
        let mut block = [0u8; 16];
        let mut n = 0usize;
        for &b in parts.iter().flat_map(|p| p.iter()) {
            if n == block.len() {
                // a whole block with more to come: not the last
                xor_into(&mut x, &block);
                self.cipher.encrypt_block((&mut x).into());
                n = 0;
            }
            if let Some(slot) = block.get_mut(n) {
                *slot = b;
            }
            n += 1;
        }
        let subkey = if n == block.len() {
            &self.k1
        } else {
            if let Some(slot) = block.get_mut(n) {
                *slot = 0x80;
            }
            for slot in block.iter_mut().skip(n + 1) {
                *slot = 0;
            }
            &self.k2
        };
        xor_into(&mut block, subkey);
        xor_into(&mut x, &block);
        self.cipher.encrypt_block((&mut x).into());
        x
    }
}

/// `b`·x in GF(2¹²⁸) with RFC 4493's R = 0x87: a left shift by one bit,
/// and 0x87 into the last byte if the bit shifted out was 1.
fn double(b: &[u8; 16]) -> [u8; 16] {
    let mut out = [0u8; 16];
    let mut carry = 0u8;
    for (o, v) in out.iter_mut().zip(b.iter()).rev() {
        *o = v << 1 | carry;
        carry = v >> 7;
    }
    out[15] ^= 0x87 & 0u8.wrapping_sub(carry);
    out
}

fn xor_into(a: &mut [u8; 16], b: &[u8; 16]) {
    for (x, y) in a.iter_mut().zip(b) {
        *x ^= y;
    }
}

impl core::fmt::Debug for MacKey {
    /// Never the key: a key is not for logs.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("MacKey(..)")
    }
}

/// Whether the CMAC's leftmost [`MAC_BYTES`] equal `received`, in constant
/// time (`subtle`, as the `cmac` crate's own truncated verify).
fn mac_matches<K: SecOcKey + ?Sized>(
    key: &K,
    data_id: u16,
    authentic: &[u8],
    fv: u64,
    received: &[u8; MAC_BYTES],
) -> bool {
    use subtle::ConstantTimeEq;
    let t = cmac(key, data_id, authentic, fv);
    t.get(..MAC_BYTES).is_some_and(|t| bool::from(t.ct_eq(received)))
}

/// A secured PDU: the authentic payload and the authentication information.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Secured {
    bytes: [u8; MAX_AUTHENTIC_BYTES + AUTH_BYTES],
    len: usize,
}

impl Secured {
    /// Its bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }
}

/// The sending side of one secured PDU: its data ID and message counter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SecOcSender {
    data_id: u16,
    /// The reset cycle the counter counts in.
    at: (u16, u32),
    message: u32,
}

impl SecOcSender {
    /// A sender of `data_id`'s PDUs.
    pub const fn new(data_id: u16) -> Self {
        Self { data_id, at: (0, 0), message: 0 }
    }

    /// Secures `authentic` with the next freshness value of the reset cycle
    /// `(trip, reset)` (the freshness master's, from its sync message).
    pub fn secure<K: SecOcKey + ?Sized>(
        &mut self,
        key: &K,
        trip: u16,
        reset: u32,
        authentic: &[u8],
    ) -> Result<Secured, SecOcError> {
        if (trip, reset) != self.at {
            // a new reset cycle: the message counter starts again
            self.at = (trip, reset);
            self.message = 0;
        }
        if self.message > MESSAGE_MAX {
            return Err(SecOcError::Exhausted);
        }
        let secured = secure_with(key, self.data_id, Freshness { trip, reset, message: self.message }, authentic)?;
        // a refused payload spends no count
        self.message += 1;
        Ok(secured)
    }
}

/// The secured PDU of `authentic` with the freshness value `fv` (what a
/// sender makes; a tester or an attacker makes any).
pub fn secure_with<K: SecOcKey + ?Sized>(
    key: &K,
    data_id: u16,
    fv: Freshness,
    authentic: &[u8],
) -> Result<Secured, SecOcError> {
    let n = authentic.len();
    if n > MAX_AUTHENTIC_BYTES {
        return Err(SecOcError::Length(n));
    }
    let mac = cmac(key, data_id, authentic, fv.value());
    let mut bytes = [0u8; MAX_AUTHENTIC_BYTES + AUTH_BYTES];
    bytes[..n].copy_from_slice(authentic);
    bytes[n] = fv.truncated();
    bytes[n + 1..n + AUTH_BYTES].copy_from_slice(&mac[..MAC_BYTES]);
    Ok(Secured { bytes, len: n + AUTH_BYTES })
}

/// A verified PDU: its authentic part and the freshness value it carried.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Verified<'a> {
    /// The authentic payload.
    pub authentic: &'a [u8],
    /// The rebuilt, accepted freshness value.
    pub freshness: Freshness,
    /// Rebuilds tried beyond the first (a gap of more than 63 frames).
    pub extra_attempts: u8,
}

/// The receiving side of one secured PDU.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SecOcReceiver {
    data_id: u16,
    /// The last accepted freshness value.
    last: Option<Freshness>,
    /// Further rebuilds (each the next 64 message counts) after the first
    /// fails: SWS SecOC's `SecOCFreshnessCounterSyncAttempts`.
    sync_attempts: u8,
}

impl SecOcReceiver {
    /// A receiver of `data_id` that tries `sync_attempts` further rebuilds
    /// (64 message counts each) when the first fails.
    pub const fn new(data_id: u16, sync_attempts: u8) -> Self {
        Self { data_id, last: None, sync_attempts }
    }

    /// The last accepted freshness value.
    pub const fn last(&self) -> Option<Freshness> {
        self.last
    }

    /// The same receiver with nothing accepted yet (a reset).
    pub const fn forgotten(&self) -> Self {
        Self { last: None, ..*self }
    }

    /// Verifies a secured PDU against the reset cycle `(trip, reset)` of
    /// the receiver's last sync message (None: none accepted). Moves its
    /// state only on an accepted PDU: a forgery or a replay changes nothing.
    pub fn verify<'a, K: SecOcKey + ?Sized>(
        &mut self,
        key: &K,
        sync: Option<(u16, u32)>,
        secured: &'a [u8],
    ) -> Result<Verified<'a>, SecOcError> {
        let n = secured.len().checked_sub(AUTH_BYTES).ok_or(SecOcError::Length(secured.len()))?;
        if n > MAX_AUTHENTIC_BYTES {
            return Err(SecOcError::Length(secured.len()));
        }
        let (trip, latest_reset) = sync.ok_or(SecOcError::NotSynchronised)?;
        let (authentic, auth) = secured.split_at(n);
        let tx = auth[0];
        let mut received = [0u8; MAC_BYTES];
        received.copy_from_slice(&auth[1..]);
        // the reset cycle the sender was in: ours, or one either side of it
        // (its sync and our frames cross on the bus)
        let flag = u32::from(tx & 3);
        let reset = [latest_reset, latest_reset.wrapping_add(1), latest_reset.wrapping_sub(1)]
            .into_iter()
            .find(|r| *r <= RESET_MAX && r & 3 == flag)
            .ok_or(SecOcError::ResetFlag(tx & 3))?;
        // the message counter: the last accepted one's high bits with the
        // received low 6, one more 64 when the low bits did not grow
        let low = u32::from(tx >> 2);
        let base = match self.last {
            Some(l) if (l.trip, l.reset) == (trip, reset) => Some(l.message),
            _ => None,
        };
        let mut message = match base {
            Some(m) if low > (m & 0x3F) => (m & !0x3F) | low,
            Some(m) => ((m & !0x3F) + 0x40) | low,
            None => low,
        };
        for attempt in 0..=self.sync_attempts {
            if message > MESSAGE_MAX {
                break;
            }
            let fv = Freshness { trip, reset, message };
            if mac_matches(key, self.data_id, authentic, fv.value(), &received) {
                if self.last.is_some_and(|l| fv <= l) {
                    return Err(SecOcError::Replay);
                }
                self.last = Some(fv);
                return Ok(Verified { authentic, freshness: fv, extra_attempts: attempt });
            }
            message += 0x40;
        }
        Err(SecOcError::Mac)
    }
}

/// The freshness master's sync message (SWS SecOC's freshness value
/// manager, "TripResetSyncMsg"): the trip and reset counters, authenticated
/// with the master's key over its own data ID and the value (trip, reset,
/// message 0).
pub const SYNC_BYTES: usize = 2 + 3 + MAC_BYTES;

/// The sync message's payload (`ECU_FreshnessSync`'s signals, little-endian
/// as the DBC's): trip (bytes 0..2), reset (bytes 2..5), the CMAC's leftmost
/// 3 bytes (5..8), the CMAC over the data ID, bytes 0..5 and the value.
pub fn sync_message<K: SecOcKey + ?Sized>(key: &K, data_id: u16, trip: u16, reset: u32) -> [u8; SYNC_BYTES] {
    let mut p = [0u8; SYNC_BYTES];
    p[..2].copy_from_slice(&trip.to_le_bytes());
    p[2..5].copy_from_slice(&reset.to_le_bytes()[..3]);
    let fv = Freshness { trip, reset, message: 0 }.value();
    let mac = cmac(key, data_id, &p[..5], fv);
    p[5..].copy_from_slice(&mac[..MAC_BYTES]);
    p
}

/// A slave's view of the freshness master: the latest sync it verified
/// since its own start, and the floor a sync must be newer than (from its
/// records: a sync of an earlier key cycle, or the master's last ones
/// before the slave's reset, replayed, is refused).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FreshnessSlave {
    data_id: u16,
    latest: Option<(u16, u32)>,
    floor: Option<(u16, u32)>,
}

impl FreshnessSlave {
    /// A slave that has accepted no sync, and accepts none of a trip below
    /// `min_trip` (the last trip it stored).
    pub const fn new(data_id: u16, min_trip: u16) -> Self {
        // every sync has a reset counter of 1 or more: (min_trip, 0) lets
        // the trip itself through
        Self { data_id, latest: None, floor: Some((min_trip, 0)) }
    }

    /// A slave resumed from the cycle it last took (kept in its records
    /// across its own reset): it refuses every sync not newer, a replay of
    /// the master's last ones among them, and has no cycle to verify frames
    /// in until the master's next sync (a replay of that last cycle's frames
    /// would otherwise meet receivers that forgot what they accepted).
    pub const fn resume(data_id: u16, last: (u16, u32)) -> Self {
        Self { data_id, latest: None, floor: Some(last) }
    }

    /// The latest verified reset cycle.
    pub const fn latest(&self) -> Option<(u16, u32)> {
        self.latest
    }

    /// Takes a sync message; returns the trip to store when it starts a new
    /// one. Refused: a bad MAC, a length, or a reset cycle not newer than the
    /// latest (a replayed sync).
    pub fn take_sync<K: SecOcKey + ?Sized>(&mut self, key: &K, payload: &[u8]) -> Result<Option<u16>, SecOcError> {
        let p: &[u8; SYNC_BYTES] = payload.try_into().map_err(|_| SecOcError::Length(payload.len()))?;
        let trip = u16::from_le_bytes([p[0], p[1]]);
        let reset = u32::from_le_bytes([p[2], p[3], p[4], 0]);
        if reset > RESET_MAX {
            return Err(SecOcError::Range(reset));
        }
        let fv = Freshness { trip, reset, message: 0 }.value();
        let mut received = [0u8; MAC_BYTES];
        received.copy_from_slice(&p[5..]);
        if !mac_matches(key, self.data_id, &p[..5], fv, &received) {
            return Err(SecOcError::Mac);
        }
        if self.floor.is_some_and(|f| (trip, reset) <= f) || self.latest.is_some_and(|l| (trip, reset) <= l) {
            return Err(SecOcError::Replay);
        }
        let new_trip = self.latest.is_none_or(|(t, _)| t != trip);
        self.latest = Some((trip, reset));
        Ok(new_trip.then_some(trip))
    }
}

/// The freshness master: its trip (from the records, +1 at each start-up)
/// and its reset counter (+1 each reset cycle).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FreshnessMaster {
    trip: u16,
    reset: u32,
}

impl FreshnessMaster {
    /// The master at start-up, from the trip its records kept: the next
    /// trip (None: the trip counter is exhausted and the keys must change).
    pub fn start(stored_trip: u16) -> Option<Self> {
        Some(Self { trip: stored_trip.checked_add(1)?, reset: 1 })
    }

    /// A master at `(trip, reset)` (a test's: the counters' ends); None
    /// beyond [`RESET_MAX`] or at reset 0.
    pub const fn at(trip: u16, reset: u32) -> Option<Self> {
        if reset == 0 || reset > RESET_MAX { None } else { Some(Self { trip, reset }) }
    }

    /// The current (trip, reset) cycle.
    pub const fn cycle(&self) -> (u16, u32) {
        (self.trip, self.reset)
    }

    /// The next reset cycle; at the reset counter's end, a new trip (to
    /// store) from reset 1. None: the trip counter is exhausted.
    pub fn next_reset(&mut self) -> Option<(u16, u32)> {
        if self.reset >= RESET_MAX {
            self.trip = self.trip.checked_add(1)?;
            self.reset = 1;
        } else {
            self.reset += 1;
        }
        Some(self.cycle())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> [u8; 16] {
        let mut out = [0u8; 16];
        for (i, o) in out.iter_mut().enumerate() {
            *o = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).unwrap();
        }
        out
    }

    /// RFC 4493 section 4's four examples (AES-128, key 2b7e1516...): the
    /// CMAC this module calls, on the RFC's messages.
    #[test]
    fn the_cmac_is_rfc_4493s() {
        let key = hex("2b7e151628aed2a6abf7158809cf4f3c");
        let blocks = [
            "6bc1bee22e409f96e93d7e117393172a",
            "ae2d8a571e03ac9c9eb76fac45af8e51",
            "30c81c46a35ce411e5fbc1191a0a52ef",
            "f69f2445df4f9b17ad2b417be66c3710",
        ]
        .map(hex);
        let mut m = [0u8; 64];
        for (k, b) in blocks.iter().enumerate() {
            m[16 * k..16 * k + 16].copy_from_slice(b);
        }
        let cases = [
            (0, "bb1d6929e95937287fa37d129b756746"),
            (16, "070a16b46b4d4144f79bdd9dd04a287c"),
            (40, "dfa66747de9ae63030ca32611497c827"),
            (64, "51f0bebf7e3b9d92fc49741779363cfe"),
        ];
        for (len, want) in cases {
            let whole = MacKey::new(&key).cmac(&[&m[..len]]);
            assert_eq!(whole, hex(want), "RFC 4493 example with {len} bytes");
            // the message in parts, cut anywhere: the same MAC
            for cut in 0..=len {
                assert_eq!(key.cmac(&[&m[..cut], &[], &m[cut..len]]), hex(want), "{len} bytes cut at {cut}");
            }
        }
    }

    /// RFC 4493 section 4's subkeys (2.3, Example: Generate_Subkey).
    #[test]
    fn the_subkeys_are_rfc_4493s() {
        let k = MacKey::new(&hex("2b7e151628aed2a6abf7158809cf4f3c"));
        assert_eq!(k.k1, hex("fbeed618357133667c85e08f7236a8de"));
        assert_eq!(k.k2, hex("f7ddac306ae266ccf90bc11ee46d513b"));
    }

    proptest::proptest! {
        /// Against the RustCrypto `cmac` crate, on any key, any message up to
        /// four blocks, cut into two parts anywhere.
        #[test]
        fn the_cmac_is_the_cmac_crates(key: [u8; 16], msg in proptest::collection::vec(proptest::num::u8::ANY, 0..70), cut: usize) {
            use cmac::Mac;
            let mut reference = <cmac::Cmac<Aes128> as KeyInit>::new((&key).into());
            reference.update(&msg);
            let want: [u8; 16] = reference.finalize().into_bytes().into();
            let cut = cut % (msg.len() + 1);
            proptest::prop_assert_eq!(MacKey::new(&key).cmac(&[&msg[..cut], &msg[cut..]]), want);
        }
    }

    const KEY: Key = [7; 16];

    #[test]
    fn a_secured_pdu_verifies_once_and_its_replay_does_not() {
        let mut tx = SecOcSender::new(0x0200);
        let mut rx = SecOcReceiver::new(0x0200, 2);
        let sync = Some((3, 9));
        let a = tx.secure(&KEY, 3, 9, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap();
        assert_eq!(a.as_bytes().len(), 12);
        let v = rx.verify(&KEY, sync, a.as_bytes()).unwrap();
        assert_eq!(
            (v.authentic, v.freshness),
            (&[1u8, 2, 3, 4, 5, 6, 7, 8][..], Freshness { trip: 3, reset: 9, message: 0 })
        );
        // a replay fails the MAC: the receiver rebuilds only values newer
        // than the last it accepted, and the frame's MAC is of an older one
        assert_eq!(rx.verify(&KEY, sync, a.as_bytes()), Err(SecOcError::Mac), "the same frame again");
        let b = tx.secure(&KEY, 3, 9, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap();
        assert_ne!(a, b, "the same payload, another freshness value, another MAC");
        assert!(rx.verify(&KEY, sync, b.as_bytes()).is_ok());
        assert_eq!(rx.verify(&KEY, sync, a.as_bytes()), Err(SecOcError::Mac), "an older frame after a newer one");
        // a frame of the last reset cycle after one of this cycle: its MAC
        // is good, its value older
        let old = tx.secure(&KEY, 3, 9, &[0; 8]).unwrap();
        assert!(rx.verify(&KEY, Some((3, 10)), tx.secure(&KEY, 3, 10, &[0; 8]).unwrap().as_bytes()).is_ok());
        assert_eq!(rx.verify(&KEY, Some((3, 10)), old.as_bytes()), Err(SecOcError::Replay));
    }

    #[test]
    fn a_forgery_fails_and_changes_nothing() {
        let mut tx = SecOcSender::new(0x0201);
        let mut rx = SecOcReceiver::new(0x0201, 2);
        let sync = Some((1, 1));
        let good = tx.secure(&KEY, 1, 1, &[9; 8]).unwrap();
        for i in 0..12 {
            for bit in 0..8 {
                let mut bad = [0u8; 12];
                bad.copy_from_slice(good.as_bytes());
                bad[i] ^= 1 << bit;
                let before = rx;
                assert!(rx.verify(&KEY, sync, &bad).is_err(), "byte {i} bit {bit} flipped");
                assert_eq!(rx, before);
            }
        }
        assert_eq!(rx.verify(&[8; 16], sync, good.as_bytes()), Err(SecOcError::Mac), "another key");
        assert_eq!(
            SecOcReceiver::new(0x0202, 2).verify(&KEY, sync, good.as_bytes()),
            Err(SecOcError::Mac),
            "another data ID"
        );
        assert_eq!(rx.verify(&KEY, None, good.as_bytes()), Err(SecOcError::NotSynchronised));
        assert!(rx.verify(&KEY, sync, good.as_bytes()).is_ok());
        for len in [0, 3, 13, 40] {
            assert_eq!(rx.verify(&KEY, sync, &[0u8; 40][..len]), Err(SecOcError::Length(len)));
        }
    }

    /// Frames lost: up to 63 the low bits rebuild the counter; beyond, each
    /// further attempt covers 64 more (two: up to 191 lost); beyond those,
    /// the MAC fails until the next reset cycle's sync.
    #[test]
    fn lost_frames_are_bridged_by_the_attempts_and_no_further() {
        let sync = Some((2, 5));
        for (lost, ok, attempts) in
            [(0, true, 0), (62, true, 0), (63, true, 0), (64, true, 1), (127, true, 1), (191, true, 2), (192, false, 0)]
        {
            let mut tx = SecOcSender::new(0x0100);
            let mut rx = SecOcReceiver::new(0x0100, 2);
            rx.verify(&KEY, sync, tx.secure(&KEY, 2, 5, &[0; 8]).unwrap().as_bytes()).unwrap();
            for _ in 0..lost {
                tx.secure(&KEY, 2, 5, &[0; 8]).unwrap();
            }
            let frame = tx.secure(&KEY, 2, 5, &[0; 8]).unwrap();
            match rx.verify(&KEY, sync, frame.as_bytes()) {
                Ok(v) => {
                    assert!(ok, "{lost} lost: accepted");
                    assert_eq!((v.freshness.message, v.extra_attempts), (lost + 1, attempts), "{lost} lost");
                }
                Err(e) => assert!(!ok && e == SecOcError::Mac, "{lost} lost: {e:?}"),
            }
            // the next reset cycle's sync: the counter starts again, and verifies
            let next = Some((2, 6));
            assert!(rx.verify(&KEY, next, tx.secure(&KEY, 2, 6, &[0; 8]).unwrap().as_bytes()).is_ok());
        }
    }

    #[test]
    fn the_reset_flag_bridges_a_sync_and_frames_that_cross() {
        let mut tx = SecOcSender::new(0x0100);
        let mut rx = SecOcReceiver::new(0x0100, 0);
        // the sender is already in reset cycle 6, the receiver's sync says 5
        assert!(rx.verify(&KEY, Some((1, 5)), tx.secure(&KEY, 1, 6, &[1; 8]).unwrap().as_bytes()).is_ok());
        // the receiver has 7, a late frame of 6 (newer than its last) is taken
        let mut rx = SecOcReceiver::new(0x0100, 0);
        assert!(rx.verify(&KEY, Some((1, 7)), tx.secure(&KEY, 1, 6, &[1; 8]).unwrap().as_bytes()).is_ok());
        // two cycles away: the flag cannot say which
        let frame = tx.secure(&KEY, 1, 6, &[1; 8]).unwrap();
        let e = SecOcReceiver::new(0x0100, 0).verify(&KEY, Some((1, 8)), frame.as_bytes());
        assert_eq!(e, Err(SecOcError::ResetFlag(2)));
    }

    /// A sync message from an earlier trip (a replay after a power cycle)
    /// is refused, as is every frame of that trip; the current trip's go.
    #[test]
    fn a_power_cycle_makes_the_last_trips_frames_and_syncs_stale() {
        let old_sync = sync_message(&KEY, 0x080, 4, 17);
        let mut tx = SecOcSender::new(0x0200);
        let old_frame = tx.secure(&KEY, 4, 17, &[5; 8]).unwrap();
        // after the power cycle: the master is at trip 5, the slave stored 5
        let master = FreshnessMaster::start(4).unwrap();
        assert_eq!(master.cycle(), (5, 1));
        let mut slave = FreshnessSlave::new(0x080, 5);
        assert_eq!(slave.take_sync(&KEY, &old_sync), Err(SecOcError::Replay));
        assert_eq!(slave.take_sync(&KEY, &sync_message(&KEY, 0x080, 5, 1)), Ok(Some(5)), "a new trip: store it");
        assert_eq!(
            slave.take_sync(&KEY, &sync_message(&KEY, 0x080, 5, 1)),
            Err(SecOcError::Replay),
            "the same sync again"
        );
        assert_eq!(slave.take_sync(&KEY, &sync_message(&KEY, 0x080, 5, 2)), Ok(None));
        let mut forged = sync_message(&KEY, 0x080, 5, 3);
        forged[7] ^= 1;
        assert_eq!(slave.take_sync(&KEY, &forged), Err(SecOcError::Mac));
        let mut rx = SecOcReceiver::new(0x0200, 4);
        assert!(rx.verify(&KEY, slave.latest(), old_frame.as_bytes()).is_err(), "the old trip's frame");
        assert!(rx.verify(&KEY, slave.latest(), tx.secure(&KEY, 5, 2, &[5; 8]).unwrap().as_bytes()).is_ok());
    }

    /// The reset counter's end starts a new trip from reset 1; the values
    /// keep growing across it, so nothing of the old trip is newer.
    #[test]
    fn the_reset_counter_rolls_over_into_a_new_trip() {
        let mut m = FreshnessMaster { trip: 9, reset: RESET_MAX - 1 };
        assert_eq!(m.next_reset(), Some((9, RESET_MAX)));
        assert_eq!(m.next_reset(), Some((10, 1)));
        let last_of_old = Freshness { trip: 9, reset: RESET_MAX, message: MESSAGE_MAX };
        assert!(Freshness { trip: 10, reset: 1, message: 0 }.value() > last_of_old.value());
        let mut end = FreshnessMaster { trip: TRIP_MAX, reset: RESET_MAX };
        assert_eq!(end.next_reset(), None, "the trip counter is exhausted: new keys");
        assert_eq!(FreshnessMaster::start(TRIP_MAX), None);
    }

    /// Every payload length from 0 to 8 secures and verifies; 9 is refused
    /// without spending a message count.
    #[test]
    fn every_length_up_to_a_classic_frame_and_no_further() {
        let mut tx = SecOcSender::new(0x0100);
        let mut rx = SecOcReceiver::new(0x0100, 0);
        for n in 0..=MAX_AUTHENTIC_BYTES {
            let p = [0xA5u8; 8];
            let s = tx.secure(&KEY, 1, 1, &p[..n]).unwrap();
            assert_eq!(s.as_bytes().len(), n + AUTH_BYTES);
            let v = rx.verify(&KEY, Some((1, 1)), s.as_bytes()).unwrap();
            assert_eq!((v.authentic, v.freshness.message), (&p[..n], n as u32));
            assert_eq!(rx.last(), Some(v.freshness));
        }
        assert_eq!(tx.secure(&KEY, 1, 1, &[0; 9]), Err(SecOcError::Length(9)));
        assert_eq!(secure_with(&KEY, 1, Freshness::default(), &[0; 9]), Err(SecOcError::Length(9)));
        let next = tx.secure(&KEY, 1, 1, &[]).unwrap();
        assert_eq!(
            rx.verify(&KEY, Some((1, 1)), next.as_bytes()).unwrap().freshness.message,
            9,
            "the refusal spent no count"
        );
    }

    /// A long run of frames, each taken at the first rebuild, with gaps
    /// inside a 64-count block and across blocks: the high bits are the
    /// last accepted one's, not zero.
    #[test]
    fn a_long_run_keeps_the_counters_high_bits() {
        let mut tx = SecOcSender::new(0x0100);
        let mut rx = SecOcReceiver::new(0x0100, 0);
        let sync = Some((1, 1));
        for k in 0..300u32 {
            let s = tx.secure(&KEY, 1, 1, &[k as u8; 8]).unwrap();
            // every seventh frame lost from 200 on
            if k >= 200 && k % 7 == 0 {
                continue;
            }
            let v = rx.verify(&KEY, sync, s.as_bytes()).unwrap();
            assert_eq!((v.freshness.message, v.extra_attempts), (k, 0));
        }
    }

    /// The counters' ends: the message counter's last value is sent and
    /// taken, then the sender stops until the next cycle; a sync at the
    /// reset counter's last value is taken, beyond it refused.
    #[test]
    fn the_counters_last_values_are_used_and_no_further() {
        let mut tx = SecOcSender { data_id: 0x0100, at: (1, 1), message: MESSAGE_MAX - 1 };
        let mut rx = SecOcReceiver::new(0x0100, 0);
        rx.last = Some(Freshness { trip: 1, reset: 1, message: MESSAGE_MAX - 2 });
        for m in [MESSAGE_MAX - 1, MESSAGE_MAX] {
            let s = tx.secure(&KEY, 1, 1, &[0; 8]).unwrap();
            assert_eq!(rx.verify(&KEY, Some((1, 1)), s.as_bytes()).unwrap().freshness.message, m);
        }
        assert_eq!(tx.secure(&KEY, 1, 1, &[0; 8]), Err(SecOcError::Exhausted));
        assert!(tx.secure(&KEY, 1, 2, &[0; 8]).is_ok(), "the next reset cycle starts from 0");
        let mut slave = FreshnessSlave::new(0x080, 1);
        assert_eq!(slave.take_sync(&KEY, &sync_message(&KEY, 0x080, 1, RESET_MAX)), Ok(Some(1)));
        let mut beyond = sync_message(&KEY, 0x080, 1, RESET_MAX);
        beyond[4] = 0x10; // reset 0x10FFFF: 21 bits
        assert_eq!(slave.take_sync(&KEY, &beyond), Err(SecOcError::Range(0x10_FFFF)));
    }

    #[test]
    fn the_value_orders_as_its_fields_and_the_truncation_is_its_low_byte() {
        let a = Freshness { trip: 1, reset: 2, message: 3 };
        assert_eq!(a.value() & 0xFF, u64::from(a.truncated()));
        assert_eq!(a.value(), (1 << 48) | (2 << 28) | (3 << 2) | 2);
        let mut vs = [
            Freshness { trip: 0, reset: RESET_MAX, message: MESSAGE_MAX },
            Freshness { trip: 1, reset: 0, message: 0 },
            Freshness { trip: 1, reset: 0, message: 1 },
            Freshness { trip: 1, reset: 1, message: 0 },
        ];
        let sorted = vs;
        vs.sort();
        assert_eq!(vs, sorted);
        assert!(sorted.windows(2).all(|w| w[0].value() < w[1].value()));
    }
}

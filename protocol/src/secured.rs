//! SecOC on this rig's frames (#31): which frames are secured, the
//! cryptographic PDU beside each, the freshness value manager's sync frame,
//! and the sender and receiver a node keeps per secured frame.
//!
//! **Authentic and cryptographic PDUs** (AUTOSAR SWS SecOC, "secured I-PDU
//! ... transmitted as two messages", with a message linker): a secured
//! frame (`DRIVER_Command`, `ECU_ActuatorCommand`, `ECU_MgCommand`,
//! `PLANT_Battery`) goes on the bus unchanged, E2E-protected as before, and
//! its `*Auth` frame follows it: byte 0's low nibble the message link (the
//! authentic frame's E2E alive counter), byte 1 the freshness value's low 8
//! bits, bytes 2..5 the 24-bit MAC, bytes 5..8 zero. The MAC is
//! [`secoc`](crate::secoc)'s profile 1 over the data ID (the authentic
//! frame's CAN ID), the authentic frame's 8 bytes (its E2E CRC and counter
//! among them: E2E first, SecOC over it) and the complete freshness value.
//!
//! **The receiver** holds an authentic frame until its cryptographic PDU
//! arrives and hands it on only once that verified it: an authentic frame
//! without its PDU, a PDU without its frame or with another frame's link,
//! a MAC that fails, a replay: each is dropped and counted, and the frame
//! is treated as missing (the input's timeout is what acts on it).
//!
//! It holds the last [`HOLD`] authentic frames, not one: an attacker's
//! frame that wins arbitration between a genuine frame and its PDU (the
//! link is public: it can copy it) would otherwise push the genuine frame
//! out, and a flood would then keep every genuine frame from being taken.
//! A PDU is tried against each held frame with its link, newest first;
//! the one it verifies is taken with every older one (superseded).
use crate::messages::{
    DriverCommand, DriverCommandAuth, EcuActuatorCommand, EcuActuatorCommandAuth, EcuFreshnessSync, EcuMgCommand,
    EcuMgCommandAuth, PlantBattery, PlantBatteryAuth,
};
use crate::secoc::{
    FreshnessMaster, FreshnessSlave, SYNC_BYTES, SecOcError, SecOcKey, SecOcReceiver, SecOcSender, sync_message,
};

/// A secured frame: its authentic frame's ID (also its SecOC data ID) and
/// its cryptographic PDU's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SecuredFrame {
    /// The authentic frame (E2E-protected, unchanged).
    pub authentic_id: u16,
    /// Its cryptographic PDU.
    pub crypto_id: u16,
}

impl SecuredFrame {
    /// SecOC's data ID of the frame: the authentic frame's CAN ID.
    pub const fn data_id(self) -> u16 {
        self.authentic_id
    }
}

/// `DRIVER_Command` (the driver's key).
pub const DRIVER_COMMAND: SecuredFrame =
    SecuredFrame { authentic_id: DriverCommand::ID, crypto_id: DriverCommandAuth::ID };
/// `ECU_ActuatorCommand` (the ECU's key).
pub const ACTUATOR_COMMAND: SecuredFrame =
    SecuredFrame { authentic_id: EcuActuatorCommand::ID, crypto_id: EcuActuatorCommandAuth::ID };
/// `ECU_MgCommand` (the ECU's key).
pub const MG_COMMAND: SecuredFrame = SecuredFrame { authentic_id: EcuMgCommand::ID, crypto_id: EcuMgCommandAuth::ID };
/// `PLANT_Battery` (the plant's key: the BMS's frame in a car).
pub const BATTERY: SecuredFrame = SecuredFrame { authentic_id: PlantBattery::ID, crypto_id: PlantBatteryAuth::ID };
/// Every secured frame.
pub const SECURED: [SecuredFrame; 4] = [DRIVER_COMMAND, ACTUATOR_COMMAND, MG_COMMAND, BATTERY];

/// The freshness value manager's sync frame (`ECU_FreshnessSync`), also its
/// SecOC data ID.
pub const SYNC_ID: u16 = EcuFreshnessSync::ID;
/// The master's reset cycle: a sync, with the next reset counter, this often.
pub const RESET_CYCLE_MS: u32 = EcuFreshnessSync::CYCLE_TIME_MS as u32;
/// Authentic frames a receiver holds for their PDUs. A PDU costs at most
/// `HOLD × (1 + SYNC_ATTEMPTS)` CMACs (9), when each held frame carries its
/// link.
pub const HOLD: usize = 3;

/// Further rebuilds a receiver tries when the first fails (SWS SecOC's
/// `SecOCFreshnessCounterSyncAttempts`): with 2, up to 191 lost frames of
/// one sender in a reset cycle are bridged.
pub const SYNC_ATTEMPTS: u8 = 2;

/// The message link of an authentic frame: its E2E alive counter (the low
/// nibble of byte 1, E2E Profile 11).
pub const fn message_link(authentic: &[u8; 8]) -> u8 {
    authentic[1] & 0x0F
}

/// The 128-bit keys of one rig: a key per sender (the ECU's also signs
/// the sync frame). Never in the DBC, a trace or a log: its `Debug` prints
/// none of them.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct RigKeys {
    /// The driver node's (`DRIVER_Command`).
    pub driver: crate::secoc::Key,
    /// The ECU's (`ECU_ActuatorCommand`, `ECU_MgCommand`, the sync).
    pub ecu: crate::secoc::Key,
    /// The plant's (`PLANT_Battery`).
    pub plant: crate::secoc::Key,
}

impl RigKeys {
    /// Keys made from a seed (SplitMix64): for tests and a bench's
    /// development keys, never a car's. Each seed its own three keys.
    pub fn derived(seed: u64) -> Self {
        let mut state = seed;
        let mut key = || {
            let mut k = [0u8; 16];
            for half in k.chunks_exact_mut(8) {
                state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
                let mut z = state;
                z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
                half.copy_from_slice(&(z ^ (z >> 31)).to_le_bytes());
            }
            k
        };
        RigKeys { driver: key(), ecu: key(), plant: key() }
    }
}

impl core::fmt::Debug for RigKeys {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("RigKeys(..)")
    }
}

/// The sending side of one secured frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SecuredSender {
    frame: SecuredFrame,
    tx: SecOcSender,
}

impl SecuredSender {
    /// A sender of `frame`.
    pub const fn new(frame: SecuredFrame) -> Self {
        Self { frame, tx: SecOcSender::new(frame.data_id()) }
    }

    /// The cryptographic PDU of `authentic` (as sent: E2E-protected) in
    /// the reset cycle `(trip, reset)`, with the next message count.
    pub fn crypto_pdu<K: SecOcKey + ?Sized>(
        &mut self,
        key: &K,
        cycle: (u16, u32),
        authentic: &[u8; 8],
    ) -> Result<[u8; 8], SecOcError> {
        let secured = self.tx.secure(key, cycle.0, cycle.1, authentic)?;
        let mut pdu = [0u8; 8];
        pdu[0] = message_link(authentic);
        pdu[1..5].copy_from_slice(&secured.as_bytes()[8..12]);
        Ok(pdu)
    }
}

/// What a receiver of one secured frame has seen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SecuredStats {
    /// Authentic frames verified and handed on.
    pub verified: u32,
    /// Cryptographic PDUs whose MAC failed, replays, reset flags that name
    /// no cycle, wrong lengths: SecOC's verification failures.
    pub failed: u32,
    /// An authentic frame never authenticated (pushed out of the held ones,
    /// or superseded by a newer one taken), or a cryptographic PDU with no
    /// held frame of its link.
    pub unpaired: u32,
}

/// The receiving side of one secured frame: the authentic frame held, the
/// SecOC receiver, the counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SecuredReceiver {
    frame: SecuredFrame,
    rx: SecOcReceiver,
    /// The held frames, oldest first.
    held: [Option<[u8; 8]>; HOLD],
    /// What it has seen.
    pub stats: SecuredStats,
}

impl SecuredReceiver {
    /// A receiver of `frame`.
    pub const fn new(frame: SecuredFrame) -> Self {
        Self {
            frame,
            rx: SecOcReceiver::new(frame.data_id(), SYNC_ATTEMPTS),
            held: [None; HOLD],
            stats: SecuredStats::zero(),
        }
    }

    /// The authentic frame arrived: held until its cryptographic PDU (the
    /// oldest held, never authenticated, pushed out and counted when all
    /// [`HOLD`] are taken). Refused: a length other than 8 (not held).
    pub fn hold(&mut self, data: &[u8]) -> Result<(), SecOcError> {
        let frame: [u8; 8] = data.try_into().map_err(|_| SecOcError::Length(data.len()))?;
        if self.held[0].is_some() {
            self.stats.unpaired = self.stats.unpaired.saturating_add(1);
        }
        self.held.rotate_left(1);
        self.held[HOLD - 1] = Some(frame);
        Ok(())
    }

    /// Its cryptographic PDU arrived: the held frame it verifies in the
    /// reset cycle `sync` (the freshness master's latest), tried newest
    /// first among those with its link. That frame and every older one are
    /// then released; when none verifies, the held frames stay (the genuine
    /// PDU of one of them may still come).
    pub fn authenticate<K: SecOcKey + ?Sized>(
        &mut self,
        key: &K,
        sync: Option<(u16, u32)>,
        pdu: &[u8],
    ) -> Result<[u8; 8], SecOcError> {
        let result = self.pair(key, sync, pdu);
        let counter = match result {
            Ok(_) => &mut self.stats.verified,
            Err(SecOcError::Unpaired) => &mut self.stats.unpaired,
            Err(_) => &mut self.stats.failed,
        };
        *counter = counter.saturating_add(1);
        result
    }

    fn pair<K: SecOcKey + ?Sized>(
        &mut self,
        key: &K,
        sync: Option<(u16, u32)>,
        pdu: &[u8],
    ) -> Result<[u8; 8], SecOcError> {
        let pdu: &[u8; 8] = pdu.try_into().map_err(|_| SecOcError::Length(pdu.len()))?;
        let mut why = SecOcError::Unpaired;
        for k in (0..HOLD).rev() {
            let Some(held) = self.held[k].filter(|h| message_link(h) == pdu[0]) else { continue };
            let mut secured = [0u8; 12];
            secured[..8].copy_from_slice(&held);
            secured[8..].copy_from_slice(&pdu[1..5]);
            match self.rx.verify(key, sync, &secured) {
                Ok(_) => {
                    // older frames are superseded by this one
                    let older = self.held[..k].iter().filter(|h| h.is_some()).count() as u32;
                    self.stats.unpaired = self.stats.unpaired.saturating_add(older);
                    self.held[..=k].fill(None);
                    return Ok(held);
                }
                Err(e) => why = e,
            }
        }
        Err(why)
    }

    /// A frame of any ID off the bus: this receiver's authentic frame is
    /// held, its cryptographic PDU verifies it; None: neither.
    pub fn take<'a, K: SecOcKey + ?Sized>(
        &mut self,
        key: &K,
        sync: Option<(u16, u32)>,
        id: u16,
        data: &'a [u8],
    ) -> Option<Inbound<'a>> {
        if id == self.frame.authentic_id {
            Some(match self.hold(data) {
                Ok(()) => Inbound::Held,
                // a wrong length: the node's own DLC check refuses it
                Err(_) => Inbound::Plain(data),
            })
        } else if id == self.frame.crypto_id {
            Some(match self.authenticate(key, sync, data) {
                Ok(raw) => Inbound::Authentic(self.frame.authentic_id, raw),
                Err(e) => Inbound::Refused(self.frame.authentic_id, e),
            })
        } else {
            None
        }
    }

    /// Forgets what it has accepted and holds (the node's reset); keeps
    /// its counts.
    pub fn reset(&mut self) {
        self.rx = self.rx.forgotten();
        self.held = [None; HOLD];
    }
}

/// What a frame off the bus is to a node's SecOC receivers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Inbound<'a> {
    /// Not a secured frame of this node's: as it came.
    Plain(&'a [u8]),
    /// An authentic frame held for its cryptographic PDU.
    Held,
    /// An authentic frame its PDU verified: its ID and bytes.
    Authentic(u16, [u8; 8]),
    /// A PDU refused (the authentic frame's ID, and why): the frame is
    /// dropped.
    Refused(u16, SecOcError),
}

impl SecuredStats {
    const fn zero() -> Self {
        Self { verified: 0, failed: 0, unpaired: 0 }
    }
}

/// The ECU's sync frame for the master's current cycle.
pub fn sync_frame<K: SecOcKey + ?Sized>(key: &K, master: &FreshnessMaster) -> EcuFreshnessSync {
    let (trip, reset) = master.cycle();
    let payload: [u8; SYNC_BYTES] = sync_message(key, SYNC_ID, trip, reset);
    let mut m = EcuFreshnessSync::new();
    m.as_bytes_mut().copy_from_slice(&payload);
    m
}

/// A slave for the sync frame: new (None), or resumed from the cycle it
/// last took (its records), refusing every sync not newer.
pub const fn slave(resume: Option<(u16, u32)>) -> FreshnessSlave {
    match resume {
        Some(cycle) => FreshnessSlave::resume(SYNC_ID, cycle),
        None => FreshnessSlave::new(SYNC_ID, 0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Message;
    use crate::e2e::E2eSender;
    use crate::secoc::MacKey;

    fn key() -> MacKey {
        MacKey::new(&[0x11; 16])
    }

    /// ECU_ActuatorCommands as the ECU sends them: E2E-protected, a new
    /// counter each.
    fn commands(n: usize) -> impl Iterator<Item = [u8; 8]> {
        let mut e2e = E2eSender::new();
        (0..n).map(move |k| {
            let mut m = EcuActuatorCommand::new();
            m.set_engine_throttle_cmd_pct_saturating(k as f32);
            let mut msg = Message::from(m);
            msg.protect(&mut e2e);
            *msg.as_bytes()
        })
    }

    #[test]
    fn a_frame_and_its_pdu_verify_and_every_other_pairing_does_not() {
        let (k, cycle) = (key(), Some((3, 7)));
        let mut tx = SecuredSender::new(ACTUATOR_COMMAND);
        let mut rx = SecuredReceiver::new(ACTUATOR_COMMAND);
        let frames: [[u8; 8]; 6] = {
            let mut it = commands(6);
            core::array::from_fn(|_| it.next().unwrap())
        };
        let pdus = frames.map(|f| tx.crypto_pdu(&k, (3, 7), &f).unwrap());
        assert_eq!(pdus[0][0], message_link(&frames[0]));
        assert_eq!(&pdus[0][5..], &[0, 0, 0]);
        rx.hold(&frames[0]).unwrap();
        assert_eq!(rx.authenticate(&k, cycle, &pdus[0]), Ok(frames[0]));
        // the PDU again: nothing held
        assert_eq!(rx.authenticate(&k, cycle, &pdus[0]), Err(SecOcError::Unpaired));
        // a frame with another's PDU: no held frame has its link
        rx.hold(&frames[2]).unwrap();
        assert_eq!(rx.authenticate(&k, cycle, &pdus[1]), Err(SecOcError::Unpaired));
        // a frame changed after it was secured (one bit of the throttle):
        // the MAC fails; the frame stays held, and frames[2]'s own PDU still
        // takes frames[2]
        let mut changed = frames[3];
        changed[5] ^= 1;
        rx.hold(&changed).unwrap();
        assert_eq!(rx.authenticate(&k, cycle, &pdus[3]), Err(SecOcError::Mac));
        assert_eq!(rx.authenticate(&k, cycle, &pdus[2]), Ok(frames[2]));
        assert_eq!(rx.stats, SecuredStats { verified: 2, failed: 1, unpaired: 2 });
        // an attacker's frame with the genuine one's link, between the
        // genuine frame and its PDU: the genuine frame is still taken
        let mut forged = frames[4];
        forged[2] ^= 0xFF;
        rx.hold(&frames[4]).unwrap();
        rx.hold(&forged).unwrap();
        assert_eq!(rx.authenticate(&k, cycle, &pdus[4]), Ok(frames[4]), "the forgery in between");
        // more frames than it holds: the oldest pushed out, counted
        for _ in 0..HOLD {
            rx.hold(&forged).unwrap();
        }
        rx.hold(&frames[5]).unwrap();
        assert_eq!(rx.authenticate(&k, cycle, &pdus[5]), Ok(frames[5]));
        // lengths
        assert_eq!(rx.hold(&[0; 7]), Err(SecOcError::Length(7)));
        assert_eq!(rx.authenticate(&k, cycle, &pdus[5][..5]), Err(SecOcError::Length(5)));
        // verified: frames 0, 2, 4, 5; failed: the changed frame's MAC and
        // the short PDU; unpaired: the two PDUs above, the changed frame
        // (superseded by frames[4]), two forgeries pushed out and two
        // superseded by frames[5]
        let s = rx.stats;
        assert_eq!((s.verified, s.failed), (4, 2), "{s:?}");
        assert_eq!(s.unpaired, 2 + 1 + 2 + 2, "{s:?}");
    }

    #[test]
    fn the_sync_frame_carries_the_masters_cycle_and_a_slave_takes_it_once() {
        let k = key();
        let master = FreshnessMaster::start(41).unwrap();
        let f = sync_frame(&k, &master);
        assert_eq!((f.trip_counter(), f.reset_counter()), (42, 1));
        let mut s = slave(None);
        assert_eq!(s.take_sync(&k, f.as_bytes()), Ok(Some(42)));
        assert_eq!(s.take_sync(&k, f.as_bytes()), Err(SecOcError::Replay));
        assert_eq!(slave(Some((42, 1))).take_sync(&k, f.as_bytes()), Err(SecOcError::Replay), "resumed at this cycle");
        assert_eq!(slave(Some((43, 0))).take_sync(&k, f.as_bytes()), Err(SecOcError::Replay), "a trip below");
        assert_eq!(slave(Some((41, 900))).take_sync(&k, f.as_bytes()), Ok(Some(42)), "the next trip");
        assert_eq!(slave(None).take_sync(&MacKey::new(&[0x12; 16]), f.as_bytes()), Err(SecOcError::Mac));
    }

    #[test]
    fn a_reset_receiver_takes_the_senders_next_frame_and_keeps_its_counts() {
        let (k, cycle) = (key(), Some((1, 1)));
        let mut tx = SecuredSender::new(BATTERY);
        let mut rx = SecuredReceiver::new(BATTERY);
        for f in [[0u8; 8], [1; 8]] {
            rx.hold(&f).unwrap();
            rx.authenticate(&k, cycle, &tx.crypto_pdu(&k, (1, 1), &f).unwrap()).unwrap();
        }
        rx.hold(&[1; 8]).unwrap();
        rx.reset();
        assert_eq!(rx.authenticate(&k, cycle, &[1; 8]), Err(SecOcError::Unpaired), "nothing held after a reset");
        let f = [2u8; 8];
        rx.hold(&f).unwrap();
        assert_eq!(rx.authenticate(&k, cycle, &tx.crypto_pdu(&k, (1, 1), &f).unwrap()), Ok(f));
        assert_eq!(rx.stats.verified, 3);
    }
}

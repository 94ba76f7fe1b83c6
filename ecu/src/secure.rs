//! SecOC (#31, AUTOSAR SWS SecOC; docs/secoc.md): the ECU as the freshness
//! value manager's master and as a SecOC sender and receiver.
//!
//! - **Keys** come from the SecOC record ([`SecOcRecord`], its own block
//!   in the records), written by a provisioning tool; without one the ECU
//!   is *unprovisioned*: it neither sends nor asks for authentication, and
//!   [`Ecu::secoc_provisioned`] says so.
//! - **The master**: at start-up the trip counter is the record's + 1 and
//!   is stored at once (a replay of the last trip's frames then fails);
//!   `ECU_FreshnessSync` goes out at the first step and every
//!   [`RESET_CYCLE_MS`], each with the next reset counter.
//! - **Sending**: `ECU_ActuatorCommand` and `ECU_MgCommand`, each followed by
//!   its cryptographic PDU (its MAC under the ECU's key).
//! - **Receiving**: `DRIVER_Command` (the driver's key) and `PLANT_Battery`
//!   (the plant's) are held until their cryptographic PDU has verified
//!   them, and only then go through E2E and the range checks; a frame that
//!   fails is dropped and counted, and is missing as far as the input's
//!   supervision goes (its timeout acts, never a forged value).
//! - **The DTC**: [`AUTH_FAILURE_THRESHOLD`] verification failures of one
//!   sender within [`AUTH_FAILURE_WINDOW_MS`] set its DTC (U0455-83 for the
//!   driver, U0401-83 for the plant), at most once a window, so that a
//!   flood cannot make the fault memory write at the bus's rate; a window
//!   without a failure heals it.
use hev_protocol::messages::DriverCommand;
use hev_protocol::secoc::{FreshnessMaster, Key, MacKey, SecOcError};
use hev_protocol::secured::{self, Inbound, RigKeys, SecuredReceiver, SecuredSender, SecuredStats};
use postcard::experimental::max_size::MaxSize;
use serde::{Deserialize, Serialize};

use crate::Ecu;
use crate::faults::Dtc;

pub use hev_protocol::secured::RESET_CYCLE_MS;

/// Layout version of the SecOC record.
pub const SECOC_RECORD_VERSION: u16 = 1;

/// Verification failures of one sender within [`AUTH_FAILURE_WINDOW_MS`]
/// that set its DTC.
pub const AUTH_FAILURE_THRESHOLD: u16 = 5;
/// The window the failures are counted in, ms.
pub const AUTH_FAILURE_WINDOW_MS: u32 = 1000;

/// What the ECU keeps of SecOC (its own block, [`crate::storage::Block::SecOc`]):
/// a key per sender and the freshness master's trip counter.
#[derive(Clone, Copy, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub struct SecOcRecord {
    /// The driver node's key (`DRIVER_Command`).
    pub driver_key: Key,
    /// The ECU's own (`ECU_ActuatorCommand`, `ECU_MgCommand`, the sync).
    pub ecu_key: Key,
    /// The plant's (`PLANT_Battery`).
    pub plant_key: Key,
    /// The trip counter of the master's last start.
    pub trip: u16,
}

impl core::fmt::Debug for SecOcRecord {
    /// The trip, never a key.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("SecOcRecord").field("trip", &self.trip).finish_non_exhaustive()
    }
}

impl SecOcRecord {
    /// A record of a rig's keys, at trip `trip`.
    pub const fn new(keys: &RigKeys, trip: u16) -> Self {
        SecOcRecord { driver_key: keys.driver, ecu_key: keys.ecu, plant_key: keys.plant, trip }
    }

    /// Its keys.
    pub const fn keys(&self) -> RigKeys {
        RigKeys { driver: self.driver_key, ecu: self.ecu_key, plant: self.plant_key }
    }
}

/// The keys with their CMAC states worked out once.
struct Keys {
    driver: MacKey,
    ecu: MacKey,
    plant: MacKey,
}

impl Keys {
    /// A record's keys, out of line: each CMAC state is worked out straight
    /// into its place in the caller's value, not into a second copy of all
    /// three on the caller's stack (1.1 KiB on the image's diagnostic path).
    #[inline(never)]
    fn of(record: &SecOcRecord) -> Keys {
        Keys {
            driver: MacKey::new(&record.driver_key),
            ecu: MacKey::new(&record.ecu_key),
            plant: MacKey::new(&record.plant_key),
        }
    }
}

/// Failures of one sender: the current window's count, and whether its DTC
/// is set.
#[derive(Clone, Copy, Debug)]
struct FailureWindow {
    start_ms: Option<u32>,
    count: u16,
    /// The DTC was set in this window.
    reported: bool,
    last_failure_ms: Option<u32>,
    dtc_set: bool,
}

impl FailureWindow {
    const NEW: Self =
        FailureWindow { start_ms: None, count: 0, reported: false, last_failure_ms: None, dtc_set: false };

    /// One failure at `now_ms`: whether the DTC is to be set now (the
    /// threshold reached, once a window).
    fn failure(&mut self, now_ms: u32) -> bool {
        if self.start_ms.is_some_and(|t| now_ms.wrapping_sub(t) >= AUTH_FAILURE_WINDOW_MS) {
            *self = FailureWindow { dtc_set: self.dtc_set, ..FailureWindow::NEW };
        }
        self.start_ms.get_or_insert(now_ms);
        self.count = self.count.saturating_add(1);
        self.last_failure_ms = Some(now_ms);
        let report = self.count >= AUTH_FAILURE_THRESHOLD && !self.reported;
        self.reported |= report;
        self.dtc_set |= report;
        report
    }

    /// Whether the DTC heals at `now_ms`: set, and a whole window since the
    /// last failure.
    fn heals(&mut self, now_ms: u32) -> bool {
        let heal =
            self.dtc_set && self.last_failure_ms.is_some_and(|t| now_ms.wrapping_sub(t) >= AUTH_FAILURE_WINDOW_MS);
        self.dtc_set &= !heal;
        heal
    }
}

/// What SecOC has seen, for diagnostics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SecOcStatus {
    /// Keys provisioned: frames are authenticated.
    pub provisioned: bool,
    /// The master's (trip, reset) cycle.
    pub cycle: Option<(u16, u32)>,
    /// `DRIVER_Command`'s receiver.
    pub driver: SecuredStats,
    /// `PLANT_Battery`'s receiver.
    pub battery: SecuredStats,
    /// Secured frames the ECU could not secure (a counter exhausted).
    pub send_failures: u32,
}

/// What a provisioned ECU has beside its keys: the two are set and
/// cleared together (`Security::provision`, `Security::forget`), and read
/// together (`Security::provisioned`): a key without a master, or a master
/// without keys, takes no frame and sends none.
struct Provisioned {
    /// The record as it is to be stored (the trip moved at start-up).
    record: SecOcRecord,
    master: FreshnessMaster,
}

/// The ECU's SecOC state.
pub(crate) struct Security {
    /// None: unprovisioned. The keys apart from the rest, so that they are
    /// worked out straight into their place (`Keys::of`), not through a
    /// second copy of all three on the stack.
    keys: Option<Keys>,
    /// None: unprovisioned.
    live: Option<Provisioned>,
    record_dirty: bool,
    /// The highest trip known stored (None: none under these keys). No
    /// sync and no PDU goes out under a trip above it: a reset would start
    /// that trip again.
    durable_trip: Option<u16>,
    /// What `durable_trip` was before the last take, for a failed store.
    durable_before: Option<u16>,
    next_sync_ms: Option<u32>,
    tx_cmd: SecuredSender,
    tx_mg: SecuredSender,
    rx_driver: SecuredReceiver,
    rx_battery: SecuredReceiver,
    fail_driver: FailureWindow,
    fail_battery: FailureWindow,
    send_failures: u32,
}

impl Security {
    pub(crate) const fn new() -> Self {
        Security {
            keys: None,
            live: None,
            record_dirty: false,
            durable_trip: None,
            durable_before: None,
            next_sync_ms: None,
            tx_cmd: SecuredSender::new(secured::ACTUATOR_COMMAND),
            tx_mg: SecuredSender::new(secured::MG_COMMAND),
            rx_driver: SecuredReceiver::new(secured::DRIVER_COMMAND),
            rx_battery: SecuredReceiver::new(secured::BATTERY),
            fail_driver: FailureWindow::NEW,
            fail_battery: FailureWindow::NEW,
            send_failures: 0,
        }
    }
}

impl Security {
    /// Unprovisioned (out of line: its temporary is the whole of it).
    #[inline(never)]
    fn forget(&mut self) {
        *self = Security::new();
    }

    /// [`Ecu::provision`].
    ///
    /// Its stack is kept small: the image provisions on a tester's request,
    /// deep in the diagnostic path (#31); [`Keys::of`].
    pub(crate) fn provision(&mut self, record: SecOcRecord) {
        let Some(master) = FreshnessMaster::start(record.trip) else {
            self.forget();
            return;
        };
        self.keys = Some(Keys::of(&record));
        self.live = Some(Provisioned { record: SecOcRecord { trip: master.cycle().0, ..record }, master });
        self.record_dirty = true;
        self.durable_trip = None;
        self.durable_before = None;
        self.next_sync_ms = None;
        self.rx_driver.reset();
        self.rx_battery.reset();
    }

    /// A provisioning tool's keys (UDS, [`crate::diag::ROUTINE_SECOC_PROVISION`]):
    /// the trip goes on from the one in force if they are the keys the ECU
    /// has (a replay across the provisioning must still fail), and starts
    /// from 0 with new keys (nothing was ever sent under them). Returns the
    /// trip the master moved to; None if that trip counter is exhausted
    /// (nothing changed: new keys are needed).
    pub(crate) fn provision_keys(&mut self, keys: &RigKeys) -> Option<u16> {
        let trip = match &self.live {
            Some(p) if p.record.keys() == *keys => p.record.trip,
            _ => 0,
        };
        FreshnessMaster::start(trip)?;
        self.provision(SecOcRecord::new(keys, trip));
        self.live.as_ref().map(|p| p.record.trip)
    }

    /// The trip in force, if provisioned.
    pub(crate) fn trip(&self) -> Option<u16> {
        self.live.as_ref().map(|p| p.record.trip)
    }
}

impl Ecu {
    /// Takes a SecOC record (from the records at boot, or a provisioning
    /// tool's): the keys, and the master's next trip, which is to be
    /// stored before anything is sent under it ([`Ecu::take_secoc_dirty`]):
    /// until then no sync and no cryptographic PDU goes out. A record whose
    /// trip counter is exhausted leaves the ECU unprovisioned (the keys
    /// must change).
    pub fn provision(&mut self, record: SecOcRecord) {
        self.security.provision(record);
    }

    /// Puts the freshness master at `(trip, reset)` (a test's shortcut to a
    /// counter's end: 2^20 reset cycles are 12 days of syncs); the next sync
    /// goes out at the next step.
    #[cfg(any(test, feature = "testbench"))]
    pub fn secoc_set_cycle(&mut self, trip: u16, reset: u32) {
        let s = &mut self.security;
        if let (Some(p), Some(master)) = (s.live.as_mut(), FreshnessMaster::at(trip, reset)) {
            p.master = master;
            p.record.trip = trip;
            s.next_sync_ms = None;
        }
    }

    /// Forgets the keys: unprovisioned.
    pub fn unprovision(&mut self) {
        self.security.forget();
    }

    /// Whether SecOC keys are provisioned (frames authenticated).
    #[inline]
    pub fn secoc_provisioned(&self) -> bool {
        self.security.keys.is_some() && self.security.live.is_some()
    }

    /// The SecOC record to store (the trip as this start moved it).
    pub fn secoc_record(&self) -> Option<&SecOcRecord> {
        self.security.live.as_ref().map(|p| &p.record)
    }

    /// Whether the SecOC record changed since the last call (store it then,
    /// before the next frames go out under the new trip: none does until
    /// this call).
    pub fn take_secoc_dirty(&mut self) -> bool {
        let s = &mut self.security;
        let taken = core::mem::replace(&mut s.record_dirty, false);
        if taken && let Some(p) = s.live.as_ref() {
            s.durable_before = s.durable_trip;
            s.durable_trip = Some(p.record.trip);
        }
        taken
    }

    /// The store of the record taken with [`Ecu::take_secoc_dirty`] failed:
    /// it is unstored again, and nothing goes out under a trip above the
    /// one stored before until a store succeeds.
    pub fn secoc_store_failed(&mut self) {
        let s = &mut self.security;
        if s.live.is_some() {
            s.record_dirty = true;
            s.durable_trip = s.durable_before;
        }
    }

    /// What SecOC has seen.
    pub fn secoc_status(&self) -> SecOcStatus {
        let s = &self.security;
        SecOcStatus {
            provisioned: s.live.is_some(),
            cycle: s.live.as_ref().map(|p| p.master.cycle()),
            driver: s.rx_driver.stats,
            battery: s.rx_battery.stats,
            send_failures: s.send_failures,
        }
    }

    /// A frame through SecOC's receiving side: a secured authentic frame is
    /// held, its cryptographic PDU verifies it (or it is dropped, counted,
    /// and the sender's failure window moves).
    pub(crate) fn secoc_receive<'a>(&mut self, now_ms: u32, id: u16, data: &'a [u8]) -> Inbound<'a> {
        let s = &mut self.security;
        let (Some(keys), Some(Provisioned { master, .. })) = (s.keys.as_ref(), s.live.as_ref()) else {
            return Inbound::Plain(data);
        };
        let cycle = Some(master.cycle());
        let taken =
            s.rx_driver.take(&keys.driver, cycle, id, data).or_else(|| s.rx_battery.take(&keys.plant, cycle, id, data));
        match taken {
            None => Inbound::Plain(data),
            Some(Inbound::Refused(authentic_id, e)) if e != SecOcError::Unpaired => {
                let (window, dtc) = if authentic_id == DriverCommand::ID {
                    (&mut s.fail_driver, Dtc::DriverAuthentication)
                } else {
                    (&mut s.fail_battery, Dtc::PlantAuthentication)
                };
                if window.failure(now_ms) {
                    self.set_dtc(dtc, now_ms, authentic_id);
                }
                Inbound::Refused(authentic_id, e)
            }
            Some(other) => other,
        }
    }

    /// Each step: a sender's DTC heals a whole window after its last
    /// failure.
    pub(crate) fn secoc_supervise(&mut self, now_ms: u32) {
        if self.security.fail_driver.heals(now_ms) {
            self.heal_dtc(Dtc::DriverAuthentication);
        }
        if self.security.fail_battery.heals(now_ms) {
            self.heal_dtc(Dtc::PlantAuthentication);
        }
    }

    /// The sync frame, when one is due at `now_ms` (the first step, then
    /// each reset cycle with the next reset counter).
    pub(crate) fn secoc_sync_due(&mut self, now_ms: u32) -> Option<hev_protocol::Message> {
        let s = &mut self.security;
        let (Some(keys), Some(p)) = (s.keys.as_ref(), s.live.as_mut()) else { return None };
        match s.next_sync_ms {
            None => {}
            Some(t) if now_ms.wrapping_sub(t) < u32::MAX / 2 => {
                let mut next = p.master;
                if let Some((trip, _)) = next.next_reset()
                    && trip > p.record.trip
                {
                    // a new trip not stored ahead (below): stored first
                    p.record.trip = trip;
                    s.record_dirty = true;
                }
                if s.durable_trip.is_none_or(|d| trip_of(&next) > d) {
                    // due again at the next step, after the store
                    return None;
                }
                p.master = next;
            }
            Some(_) => return None,
        }
        // nothing under a trip not yet stored (a reset in between would
        // start the same trip again): the first sync waits for the store
        if s.durable_trip.is_none_or(|d| trip_of(&p.master) > d) {
            return None;
        }
        // the reset counter's last cycle: the next trip stored now, a
        // second ahead of the sync that starts it, which then goes out on
        // time (every node stays on one cycle, nothing is refused)
        if p.master.cycle().1 >= hev_protocol::secoc::RESET_MAX
            && p.record.trip == trip_of(&p.master)
            && let Some(t) = p.record.trip.checked_add(1)
        {
            p.record.trip = t;
            s.record_dirty = true;
        }
        s.next_sync_ms = Some(now_ms.wrapping_add(RESET_CYCLE_MS));
        Some(secured::sync_frame(&keys.ecu, &p.master).into())
    }

    /// The cryptographic PDU of a frame the ECU sends (None: unprovisioned,
    /// not a secured frame, or its counter exhausted, counted).
    pub(crate) fn secoc_crypto_pdu(&mut self, msg: &hev_protocol::Message) -> Option<hev_protocol::Message> {
        use hev_protocol::messages::{EcuActuatorCommand, EcuActuatorCommandAuth, EcuMgCommand, EcuMgCommandAuth};
        let s = &mut self.security;
        let (Some(keys), Some(Provisioned { master, .. })) = (s.keys.as_ref(), s.live.as_ref()) else { return None };
        if s.durable_trip.is_none_or(|d| trip_of(master) > d) {
            // not under a trip not yet stored
            return None;
        }
        let (tx, mut pdu) = match msg.id() {
            EcuActuatorCommand::ID => (&mut s.tx_cmd, hev_protocol::Message::from(EcuActuatorCommandAuth::new())),
            EcuMgCommand::ID => (&mut s.tx_mg, hev_protocol::Message::from(EcuMgCommandAuth::new())),
            _ => return None,
        };
        match tx.crypto_pdu(&keys.ecu, master.cycle(), msg.as_bytes()) {
            Ok(bytes) => {
                *hev_protocol::messages::bytes_mut(&mut pdu) = bytes;
                Some(pdu)
            }
            Err(_) => {
                s.send_failures = s.send_failures.saturating_add(1);
                None
            }
        }
    }
}

/// A master's trip.
fn trip_of(m: &FreshnessMaster) -> u16 {
    m.cycle().0
}

//! Fault memory: DTCs with a freeze frame, stored like any other record.
use postcard::experimental::max_size::MaxSize;
use serde::{Deserialize, Serialize};

use crate::Mode;

/// Diagnostic trouble codes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub enum Dtc {
    /// DRIVER_Command timed out.
    DriverTimeout,
    /// DRIVER_Command failed E2E or range checks.
    DriverE2e,
    /// A plant frame the ECU acts on timed out.
    PlantTimeout,
    /// A plant frame the ECU acts on failed E2E or range checks.
    PlantE2e,
    /// Engine over-speed: throttle cut.
    EngineOverspeed,
    /// Calibration block corrupt or of another version: defaults in use.
    CalibrationInvalid,
    /// Fault memory block corrupt or of another version: cleared.
    FaultMemoryInvalid,
    /// A control step overran its budget.
    DeadlineMiss,
    /// The MG's drive cut the ECU's current command (a limit the ECU should
    /// have kept within) for longer than the debounce.
    MgDriveLimit,
    /// MG above its over-speed limit: Synergy left, throttle cut.
    MgOverspeed,
}

/// What the controller saw when a DTC was first set.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, MaxSize)]
pub struct FreezeFrame {
    /// ECU time.
    pub time_ms: u32,
    /// Mode at that time.
    pub mode: Mode,
    /// Engine speed, last good value.
    pub engine_speed_rpm: f32,
    /// Vehicle speed, last good value.
    pub vehicle_speed_kph: f32,
    /// SOC, last good value.
    pub soc_pct: f32,
    /// Driver throttle, last good value.
    pub throttle_pct: f32,
    /// The message and E2E detail behind it (CAN ID, 0 if none).
    pub can_id: u16,
}

/// One stored DTC.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, MaxSize)]
pub struct DtcRecord {
    /// The code.
    pub dtc: Dtc,
    /// Set now (lamp on).
    pub active: bool,
    /// How often it was set.
    pub occurrences: u16,
    /// Freeze frame of the first occurrence.
    pub freeze: FreezeFrame,
    /// ECU time of the last occurrence.
    pub last_ms: u32,
}

/// Number of distinct DTCs the memory holds.
pub const FAULT_CAPACITY: usize = 16;

/// The fault memory.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, MaxSize)]
pub struct FaultMemory {
    /// Stored DTCs, oldest first.
    pub records: heapless::Vec<DtcRecord, FAULT_CAPACITY>,
}

/// Layout version of the fault memory record.
pub const FAULT_MEMORY_VERSION: u16 = 1;

impl FaultMemory {
    /// Decodes a fault memory's postcard payload into this one, one DTC
    /// record at a time: the outcome of `postcard::from_bytes::<FaultMemory>`
    /// (the same records, or an error where it gives one), without a second
    /// fault memory on the stack (the image's 4 KiB of RAM, #14). On an
    /// error this one is left empty.
    pub fn decode_in_place(&mut self, payload: &[u8]) -> Result<(), postcard::Error> {
        self.records.clear();
        // a heapless Vec is a postcard sequence: its length, then each element
        let r = postcard::take_from_bytes::<u32>(payload).and_then(|(n, mut rest)| {
            for _ in 0..n {
                let (rec, tail) = postcard::take_from_bytes::<DtcRecord>(rest)?;
                rest = tail;
                self.records.push(rec).map_err(|_| postcard::Error::DeserializeBadEncoding)?;
            }
            Ok(())
        });
        if r.is_err() {
            self.records.clear();
        }
        r
    }

    /// No DTCs.
    pub fn clear(&mut self) {
        self.records.clear();
    }

    /// Sets a DTC (a new occurrence if it was not active). Returns whether
    /// the memory changed.
    pub fn set(&mut self, dtc: Dtc, freeze: FreezeFrame) -> bool {
        if let Some(r) = self.records.iter_mut().find(|r| r.dtc == dtc) {
            if r.active {
                return false;
            }
            r.active = true;
            r.occurrences = r.occurrences.saturating_add(1);
            r.last_ms = freeze.time_ms;
            return true;
        }
        let rec = DtcRecord { dtc, active: true, occurrences: 1, freeze, last_ms: freeze.time_ms };
        if self.records.is_full() {
            // Drop the oldest inactive record; if all are active keep the old ones.
            match self.records.iter().position(|r| !r.active) {
                Some(i) => {
                    self.records.remove(i);
                }
                None => return false,
            }
        }
        self.records.push(rec).is_ok()
    }

    /// Clears the active flag of a DTC (healed). Returns whether it changed.
    pub fn heal(&mut self, dtc: Dtc) -> bool {
        match self.records.iter_mut().find(|r| r.dtc == dtc && r.active) {
            Some(r) => {
                r.active = false;
                true
            }
            None => false,
        }
    }

    /// Whether a DTC is active.
    pub fn is_active(&self, dtc: Dtc) -> bool {
        self.records.iter().any(|r| r.dtc == dtc && r.active)
    }

    /// Whether any DTC is active (the malfunction indicator lamp).
    pub fn any_active(&self) -> bool {
        self.records.iter().any(|r| r.active)
    }
}

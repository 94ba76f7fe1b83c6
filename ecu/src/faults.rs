//! Fault memory: DTCs with their ISO 14229-1 status byte, a freeze frame
//! and extended data (occurrence and aging counters), stored like any
//! other record. The DTC numbers (SAE J2012) are in `dbc/diagnostics.toml`.
//!
//! The status bits (ISO 14229-1:2020, D.2) as this ECU keeps them:
//! - a DTC is set (its monitor failed, after the monitor's own debounce:
//!   a timeout, a count of bad frames): testFailed,
//!   testFailedThisOperationCycle, pendingDTC, confirmedDTC (confirmed on
//!   the first failure: the debounce is the monitor's),
//!   testFailedSinceLastClear, warningIndicatorRequested (the MIL);
//!   testNotCompleted… cleared;
//! - healed (the monitor passes): testFailed and warningIndicatorRequested
//!   cleared (the MIL follows the fault);
//! - a new operation cycle (key off → on, [`FaultMemory::new_operation_cycle`]):
//!   testFailedThisOperationCycle cleared and testNotCompletedThisOperationCycle
//!   set (cleared again once the monitors have run, the cycle's first
//!   step); pendingDTC cleared where the cycle that ended had no failure;
//!   a confirmed DTC not failed in the cycle that ended ages by one, and
//!   after [`AGING_THRESHOLD_CYCLES`] is erased (D.6, aging);
//! - a DTC never stored reads 0x50 (testNotCompletedSinceLastClear and
//!   …ThisOperationCycle).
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
    /// The CAN controller went bus-off: nothing sent until it recovered.
    CanBusOff,
    /// DRIVER_Command failed SecOC's verification too often (#31).
    DriverAuthentication,
    /// PLANT_Battery failed SecOC's verification too often (#31).
    PlantAuthentication,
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

/// The DTC status bits (ISO 14229-1:2020, D.2, Table D.6).
pub mod status {
    /// bit 0: the monitor's latest result failed.
    pub const TEST_FAILED: u8 = 0x01;
    /// bit 1: failed in this operation cycle.
    pub const TEST_FAILED_THIS_OPERATION_CYCLE: u8 = 0x02;
    /// bit 2: failed in this or the last completed operation cycle.
    pub const PENDING: u8 = 0x04;
    /// bit 3: confirmed (stored; until cleared or aged out).
    pub const CONFIRMED: u8 = 0x08;
    /// bit 4: the monitor has not completed since the last clear.
    pub const TEST_NOT_COMPLETED_SINCE_LAST_CLEAR: u8 = 0x10;
    /// bit 5: failed since the last clear.
    pub const TEST_FAILED_SINCE_LAST_CLEAR: u8 = 0x20;
    /// bit 6: the monitor has not completed in this operation cycle.
    pub const TEST_NOT_COMPLETED_THIS_OPERATION_CYCLE: u8 = 0x40;
    /// bit 7: the warning indicator (the MIL) is requested.
    pub const WARNING_INDICATOR_REQUESTED: u8 = 0x80;
    /// The bits this ECU supports (DTCStatusAvailabilityMask): all.
    pub const AVAILABILITY_MASK: u8 = 0xFF;
    /// A DTC never stored since the last clear.
    pub const NOT_STORED: u8 = TEST_NOT_COMPLETED_SINCE_LAST_CLEAR | TEST_NOT_COMPLETED_THIS_OPERATION_CYCLE;
    /// What a failure sets.
    pub(crate) const ON_FAILURE: u8 = TEST_FAILED
        | TEST_FAILED_THIS_OPERATION_CYCLE
        | PENDING
        | CONFIRMED
        | TEST_FAILED_SINCE_LAST_CLEAR
        | WARNING_INDICATOR_REQUESTED;
}

/// Operation cycles without a failure before a confirmed DTC is erased
/// (ISO 14229-1, D.6: aging; 40 as OBD's warm-up cycles, ISO 15031-5).
pub const AGING_THRESHOLD_CYCLES: u8 = 40;

/// One stored DTC.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, MaxSize)]
pub struct DtcRecord {
    /// The code.
    pub dtc: Dtc,
    /// Its ISO 14229-1 status byte ([`status`]).
    pub status: u8,
    /// How often it was set (the occurrence counter).
    pub occurrences: u16,
    /// Operation cycles since it last failed (the aging counter).
    pub aging_cycles: u8,
    /// Freeze frame of the first occurrence.
    pub freeze: FreezeFrame,
    /// ECU time of the last occurrence.
    pub last_ms: u32,
}

impl DtcRecord {
    /// Failing now (testFailed): the MIL is lit for it.
    pub fn active(&self) -> bool {
        self.status & status::TEST_FAILED != 0
    }
}

/// Number of distinct DTCs the memory holds.
pub const FAULT_CAPACITY: usize = 16;

/// The fault memory.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, MaxSize)]
pub struct FaultMemory {
    /// Stored DTCs, oldest first.
    pub records: heapless::Vec<DtcRecord, FAULT_CAPACITY>,
}

/// Layout version of the fault memory record (2: the status byte and the
/// aging counter in place of an active flag).
pub const FAULT_MEMORY_VERSION: u16 = 2;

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
        let failed = |s: u8| {
            (s | status::ON_FAILURE)
                & !(status::TEST_NOT_COMPLETED_SINCE_LAST_CLEAR | status::TEST_NOT_COMPLETED_THIS_OPERATION_CYCLE)
        };
        if let Some(r) = self.records.iter_mut().find(|r| r.dtc == dtc) {
            if r.active() {
                return false;
            }
            r.status = failed(r.status);
            r.occurrences = r.occurrences.saturating_add(1);
            r.aging_cycles = 0;
            r.last_ms = freeze.time_ms;
            return true;
        }
        let rec =
            DtcRecord { dtc, status: failed(0), occurrences: 1, aging_cycles: 0, freeze, last_ms: freeze.time_ms };
        if self.records.is_full() {
            // Drop the oldest inactive record; if all are active keep the old ones.
            match self.records.iter().position(|r| !r.active()) {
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
        match self.records.iter_mut().find(|r| r.dtc == dtc && r.active()) {
            Some(r) => {
                r.status &= !(status::TEST_FAILED
                    | status::WARNING_INDICATOR_REQUESTED
                    | status::TEST_NOT_COMPLETED_SINCE_LAST_CLEAR
                    | status::TEST_NOT_COMPLETED_THIS_OPERATION_CYCLE);
                true
            }
            None => false,
        }
    }

    /// A new operation cycle begins (key off → on): the cycle that ended
    /// is judged (pendingDTC, aging) and this one starts not completed.
    /// Returns whether the memory changed.
    pub fn new_operation_cycle(&mut self) -> bool {
        let before = self.records.clone();
        for r in self.records.iter_mut() {
            if r.status & status::TEST_FAILED_THIS_OPERATION_CYCLE == 0 {
                r.status &= !status::PENDING;
                if !r.active() {
                    r.aging_cycles = r.aging_cycles.saturating_add(1);
                }
            }
            r.status = (r.status & !status::TEST_FAILED_THIS_OPERATION_CYCLE)
                | status::TEST_NOT_COMPLETED_THIS_OPERATION_CYCLE;
        }
        self.records.retain(|r| r.active() || r.aging_cycles < AGING_THRESHOLD_CYCLES);
        self.records != before
    }

    /// The monitors have run in this operation cycle (its first step).
    /// Returns whether the memory changed.
    pub fn monitors_completed(&mut self) -> bool {
        let mut changed = false;
        for r in self.records.iter_mut() {
            if r.status & status::TEST_NOT_COMPLETED_THIS_OPERATION_CYCLE != 0 {
                r.status &= !status::TEST_NOT_COMPLETED_THIS_OPERATION_CYCLE;
                changed = true;
            }
        }
        changed
    }

    /// A DTC's status byte ([`status::NOT_STORED`] if it is not stored).
    pub fn status_of(&self, dtc: Dtc) -> u8 {
        self.records.iter().find(|r| r.dtc == dtc).map_or(status::NOT_STORED, |r| r.status)
    }

    /// Whether a DTC is active.
    pub fn is_active(&self, dtc: Dtc) -> bool {
        self.records.iter().any(|r| r.dtc == dtc && r.active())
    }

    /// Whether any DTC is active (the malfunction indicator lamp).
    pub fn any_active(&self) -> bool {
        self.records.iter().any(|r| r.active())
    }
}

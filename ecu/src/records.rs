//! What the controller keeps across a reset: the calibration and the fault
//! memory, restored from [`storage`] at boot; and the glue that sets and
//! heals DTCs with their freeze frames and marks the memory to be stored.
use crate::faults::{self, Dtc, FreezeFrame};
use crate::inputs::supervisors;
use crate::storage;
use crate::{CALIBRATION_VERSION, Calibration, Ecu};

impl Ecu {
    /// Loads calibration and fault memory from storage: a missing, corrupt
    /// or old-version block falls back to defaults and sets a DTC.
    pub fn from_storage<S: storage::Storage>(s: &mut S, now_ms: u32) -> Self {
        let mut ecu = Ecu::new(Calibration::default(), faults::FaultMemory::default());
        ecu.restore(s, now_ms);
        ecu
    }

    /// [`Ecu::from_storage`] in place, on an ECU just made by [`Ecu::new`]
    /// (as a driver's is at boot): its calibration (with what `new` derives
    /// from it) and its fault memory become the stored ones. A small target
    /// keeps one ECU on its stack this way, not a second one to move into
    /// its driver (#14's 4 KiB of RAM).
    pub fn restore<S: storage::Storage>(&mut self, s: &mut S, now_ms: u32) {
        let cal_ok = match storage::load::<_, Calibration>(s, storage::Block::Calibration, CALIBRATION_VERSION) {
            Ok(c) if c.is_plausible() => {
                self.cal = c;
                true
            }
            Ok(_) => false,
            Err(storage::RecordError::Storage(storage::StorageError::Empty)) => true,
            Err(_) => false,
        };
        if !cal_ok {
            self.cal = Calibration::default();
        }
        self.cal_reference = self.cal;
        // what `new` derives from the calibration
        self.inputs.sup = supervisors(&self.cal);
        // decoded into the ECU's own fault memory, record by record: no
        // second one on the stack
        let fm = &mut self.faults;
        let read = s.read_with(storage::Block::FaultMemory, |bytes| {
            let payload = storage::record_payload(bytes, faults::FAULT_MEMORY_VERSION)?;
            fm.decode_in_place(payload).map_err(|_| storage::RecordError::Payload)
        });
        let fm_ok = match read {
            Ok(Ok(())) => true,
            Err(storage::StorageError::Empty) => {
                self.faults.clear();
                true
            }
            Ok(Err(_)) | Err(_) => {
                self.faults.clear();
                false
            }
        };
        // the VIN: a record that does not read leaves it unset (no DTC: a
        // tester writes it again)
        self.diag.record =
            storage::load(s, storage::Block::Diagnostic, crate::diag::DIAG_RECORD_VERSION).unwrap_or_default();
        self.diag.power_up(now_ms);
        // SecOC's keys and trip: none (or unreadable) leaves the ECU
        // unprovisioned (no DTC: a provisioning tool writes them)
        if let Ok(r) = storage::load::<_, crate::secure::SecOcRecord>(
            s,
            storage::Block::SecOc,
            crate::secure::SECOC_RECORD_VERSION,
        ) {
            self.provision(r);
            // the trip this start moved to, stored before anything is sent
            // under it; a store that fails leaves the ECU unprovisioned (a
            // trip that might repeat after the next reset is not used)
            let stored = self
                .secoc_record()
                .map(|r| storage::store(s, storage::Block::SecOc, crate::secure::SECOC_RECORD_VERSION, r));
            match stored {
                Some(Ok(())) => {
                    self.take_secoc_dirty();
                }
                _ => self.unprovision(),
            }
        }
        if !cal_ok {
            self.set_dtc(Dtc::CalibrationInvalid, now_ms, 0);
        }
        if !fm_ok {
            self.set_dtc(Dtc::FaultMemoryInvalid, now_ms, 0);
        }
    }

    /// The operation cycle (ISO 14229-1, D.2): a key-on begins one (the
    /// DTC status bits of the cycle that ended judged, aging), and its first
    /// step after that completes the monitors.
    pub(crate) fn operation_cycle(&mut self) {
        let key = self.inputs.values.key_on;
        let changed = if key && !self.key_was_on {
            self.cycle_monitors_pending = true;
            self.faults.new_operation_cycle()
        } else if self.cycle_monitors_pending {
            self.cycle_monitors_pending = false;
            self.faults.monitors_completed()
        } else {
            false
        };
        self.key_was_on = key;
        self.faults_dirty |= changed;
    }

    /// Whether the fault memory changed since the last call (store it then).
    pub fn take_faults_dirty(&mut self) -> bool {
        core::mem::replace(&mut self.faults_dirty, false)
    }

    fn freeze(&self, now_ms: u32, can_id: u16) -> FreezeFrame {
        let v = &self.inputs.values;
        FreezeFrame {
            time_ms: now_ms,
            mode: self.decision.mode,
            engine_speed_rpm: v.engine_rpm,
            vehicle_speed_kph: v.vehicle_kph,
            soc_pct: v.soc_pct,
            throttle_pct: v.throttle_pct,
            can_id,
        }
    }

    pub(crate) fn set_dtc(&mut self, dtc: Dtc, now_ms: u32, can_id: u16) {
        // 0x85 ControlDTCSetting off: the status bits stand still
        if !self.diag.dtc_setting_on() {
            return;
        }
        let ff = self.freeze(now_ms, can_id);
        if self.faults.set(dtc, ff) {
            self.faults_dirty = true;
        }
    }

    pub(crate) fn heal_dtc(&mut self, dtc: Dtc) {
        if !self.diag.dtc_setting_on() {
            return;
        }
        if self.faults.heal(dtc) {
            self.faults_dirty = true;
        }
    }
}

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
        if !cal_ok {
            self.set_dtc(Dtc::CalibrationInvalid, now_ms, 0);
        }
        if !fm_ok {
            self.set_dtc(Dtc::FaultMemoryInvalid, now_ms, 0);
        }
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
        let ff = self.freeze(now_ms, can_id);
        if self.faults.set(dtc, ff) {
            self.faults_dirty = true;
        }
    }

    pub(crate) fn heal_dtc(&mut self, dtc: Dtc) {
        if self.faults.heal(dtc) {
            self.faults_dirty = true;
        }
    }
}

//! Diagnostics on the bus: the ECU's ISO-TP connection (ISO 15765-2, normal
//! addressing: requests on 0x7E0 and the functional 0x7DF, responses on
//! 0x7E8, the DBC's `DIAG_*` frames), the UDS server ([`crate::uds`]) on
//! it, and the ECU's data identifiers, whose table `ecu/build.rs` makes from
//! `dbc/diagnostics.toml`.
//!
//! Off the 10 ms task: a driver hands the frames on the diagnostic IDs to
//! [`Ecu::diag_receive`] as they arrive and sends what [`Ecu::diag_poll`]
//! gives, at its own pace (STmin, the tester's flow control); a request is
//! served when its last frame arrives. A reset a tester asks for (0x11) is
//! for the board to carry out once the response has gone
//! ([`Ecu::take_reset_request`]): the board restarts the ECU from its
//! records, as a power cycle would.
use heapless::Deque;
use hev_protocol::messages::{DiagFunctionalRequest, DiagPhysicalRequest, DiagPhysicalResponse};
use postcard::experimental::max_size::MaxSize;
use serde::{Deserialize, Serialize};

use crate::faults::{self, AGING_THRESHOLD_CYCLES, Dtc, FaultMemory};
use crate::isotp::{self, Indication, IsoTp};
use crate::uds::{Application, Nrc, Outcome, Reset, Response, Server, Session};
use crate::{Calibration, Ecu, Mode};

#[allow(clippy::unreadable_literal, clippy::if_same_then_else)]
mod tables {
    use super::{
        Calibration, DidGroup, DidSpec, DidType, Dtc, DtcSpec, Nrc, Response, be, calibrated, fixed, number, put,
    };
    /// Pads an ascii value.
    const PAD_ASCII: u8 = b' ';
    include!(concat!(env!("OUT_DIR"), "/diag_tables.rs"));
}
pub use tables::{DIDS, DTCS, DidSource, did, dtc_number};

/// The server's [`View`] of an ECU (`$ecu`, a `&mut Ecu`) at `$now_ms`,
/// borrowing its fields one by one: the transport, the UDS server and the
/// XCP slave, which it leaves out, can be borrowed beside it.
macro_rules! view {
    ($ecu:expr, $now_ms:expr) => {
        $crate::diag::View {
            standstill_kph: $ecu.cal.standstill_speed_kph,
            cal: &mut $ecu.cal,
            cal_dirty: &mut $ecu.cal_dirty,
            record: &mut $ecu.diag.record,
            record_dirty: &mut $ecu.diag.record_dirty,
            identity: &$ecu.diag.identity,
            history: &$ecu.diag.history,
            mode: $ecu.decision.mode,
            values: &$ecu.inputs.values,
            counters: &$ecu.inputs.counters,
            cmd: &$ecu.cmd,
            deadline_misses: $ecu.schedule.deadline_misses,
            faults: &mut $ecu.faults,
            faults_dirty: &mut $ecu.faults_dirty,
            now_ms: $now_ms,
            actuator_test: &mut $ecu.diag.actuator_test,
            decision: &$ecu.decision,
            latches: &$ecu.latches,
            mg_current_trim_a: $ecu.mg_reg.trim_a(),
            security: &mut $ecu.security,
        }
    };
}
pub(crate) use view;

/// Physical requests, tester to ECU (DIAG_PhysicalRequest).
pub const REQUEST_ID: u16 = DiagPhysicalRequest::ID;
/// Functional requests, to every ECU (DIAG_FunctionalRequest).
pub const FUNCTIONAL_ID: u16 = DiagFunctionalRequest::ID;
/// The ECU's responses (DIAG_PhysicalResponse).
pub const RESPONSE_ID: u16 = DiagPhysicalResponse::ID;

/// The longest request the ECU takes (a WriteDataByIdentifier, or a
/// ReadDataByIdentifier of up to 127 identifiers); a longer first frame
/// gets FC.OVFLW (ISO 15765-2, 9.6.5.3).
pub const REQUEST_CAPACITY: usize = 256;

/// The ECU's side of the connection: no flow control asked of the tester
/// (BS 0, STmin 0: the frames are taken as fast as they come), N_Bs and
/// N_Cr 1000 ms (ISO 15765-2, Table 16).
pub const ISOTP: isotp::Config =
    isotp::Config { block_size: 0, st_min: 0, n_bs_ms: 1000, n_cr_ms: 1000, max_wait_frames: 10 };

/// A data identifier's wire type (big-endian, as UDS sends values).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DidType {
    /// One byte (a value table's index where it has names).
    U8,
    /// Two bytes.
    U16,
    /// Four bytes.
    U32,
    /// An IEEE 754 single.
    F32,
    /// A fixed-length string, padded with spaces.
    Ascii,
    /// A fixed-length record (its layout in the DID's text).
    Bytes,
}

/// Where a data identifier's value lives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DidGroup {
    /// The ECU's identity (ISO 14229-1, Table C.1).
    Identification,
    /// What the ECU knows now.
    Live,
    /// A calibration field.
    Calibration,
}

/// One data identifier, as `dbc/diagnostics.toml` describes it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DidSpec {
    /// The identifier.
    pub id: u16,
    /// Its name.
    pub name: &'static str,
    /// Its wire type.
    pub ty: DidType,
    /// Its length, bytes.
    pub len: u16,
    /// Where its value lives.
    pub group: DidGroup,
    /// Whether 0x2E writes it.
    pub writable: bool,
    /// Its unit ("" if none).
    pub unit: &'static str,
    /// The smallest value a write may give (calibration).
    pub min: Option<f64>,
    /// The largest value a write may give (calibration).
    pub max: Option<f64>,
    /// The names of its values, by index (empty if none).
    pub values: &'static [&'static str],
    /// What it is.
    pub text: &'static str,
}

impl DidSpec {
    /// The DID of a name.
    pub fn by_name(name: &str) -> Option<&'static DidSpec> {
        DIDS.iter().find(|d| d.name.eq_ignore_ascii_case(name))
    }

    /// The DID of an identifier.
    pub fn by_id(id: u16) -> Option<&'static DidSpec> {
        DIDS.iter().find(|d| d.id == id)
    }
}

/// One DTC, as `dbc/diagnostics.toml` describes it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DtcSpec {
    /// The ECU's code.
    pub dtc: Dtc,
    /// Its SAE J2012 code, e.g. "U0100".
    pub code: &'static str,
    /// Its three bytes: the J2012 code and the failure type byte.
    pub number: u32,
    /// What it means.
    pub text: &'static str,
}

impl DtcSpec {
    /// The DTC of its three bytes.
    pub fn by_number(number: u32) -> Option<&'static DtcSpec> {
        DTCS.iter().find(|d| d.number == number)
    }
}

/// What the ECU keeps of its diagnostics across a reset (a record of its
/// own, [`crate::storage::Block::Diagnostic`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub struct DiagRecord {
    /// The VIN written with 0x2E F190 (spaces: none written).
    pub vin: [u8; 17],
    /// Wrong SecurityAccess keys since the last right one: kept, so that a
    /// reset does not give a tester its attempts back (10.4.1).
    pub failed_attempts: u8,
}

impl Default for DiagRecord {
    fn default() -> Self {
        DiagRecord { vin: [b' '; 17], failed_attempts: 0 }
    }
}

/// Layout version of the diagnostic record.
pub const DIAG_RECORD_VERSION: u16 = 1;

/// What the board says the ECU is (F18C, F195).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Identity {
    /// F18C, the serial number.
    pub serial: &'static str,
    /// F195, the software version and commit.
    pub software_version: &'static str,
}

impl Default for Identity {
    fn default() -> Self {
        Identity { serial: "HEVRIG-0001", software_version: concat!("hev-ecu ", env!("CARGO_PKG_VERSION")) }
    }
}

/// The diagnostics' books.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DiagCounters {
    /// Requests served (whole messages).
    pub requests: u32,
    /// Responses handed to the transport.
    pub responses: u32,
    /// Receptions that failed (N_Cr, a wrong SN, too long).
    pub rx_failed: u32,
    /// Responses that did not reach the tester (N_Bs, FC.OVFLW, N_WFTmax).
    pub tx_failed: u32,
    /// Requests not served because a response was still being sent (the
    /// server serves one request at a time, ISO 14229-2, 7.2).
    pub busy: u32,
}

/// Mode changes the history keeps (DID 0x010E).
pub const MODE_HISTORY_LEN: usize = 64;

/// One mode change.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModeChange {
    /// ECU time.
    pub time_ms: u32,
    /// The mode left.
    pub from: Mode,
    /// The mode entered.
    pub to: Mode,
    /// Vehicle speed then.
    pub vehicle_speed_kph: f32,
    /// Driver throttle then.
    pub throttle_pct: f32,
}

/// The last [`MODE_HISTORY_LEN`] mode changes.
#[derive(Default)]
pub(crate) struct ModeHistory {
    changes: Deque<ModeChange, MODE_HISTORY_LEN>,
    count: u32,
}

impl ModeHistory {
    pub(crate) fn push(&mut self, c: ModeChange) {
        if self.changes.is_full() {
            self.changes.pop_front();
        }
        let _ = self.changes.push_back(c);
        self.count = self.count.wrapping_add(1);
    }

    /// DID 0x010E's bytes.
    fn write(&self, out: &mut Response) -> Result<(), Nrc> {
        put(out, &self.count.to_be_bytes())?;
        for c in &self.changes {
            put(out, &c.time_ms.to_be_bytes())?;
            put(out, &[c.from.code(), c.to.code(), 0, 0])?;
            put(out, &c.vehicle_speed_kph.to_be_bytes())?;
            put(out, &c.throttle_pct.to_be_bytes())?;
        }
        Ok(())
    }
}

/// RoutineControl's actuator test (0x31, RID 0x0201, vehicle-manufacturer
/// specific per ISO 14229-1 Annex F): with the car standing, the sun band
/// applied for [`ACTUATOR_TEST_PHASE_MS`], then the ring band as long,
/// then both released; the MG grounded and the throttle at idle meanwhile.
/// It stops if the car moves (aborted). Its routineStatusRecord: the state
/// (0 running, 1 completed, 2 aborted: the car moved, 3 stopped by the
/// tester, 0xFF never run), the phase (0 sun band, 1 ring band, 2 both
/// released) and the ms since it started (u16, saturating).
pub const ROUTINE_BAND_TEST: u16 = 0x0201;
/// RoutineControl's SecOC key provisioning (0x31, RID 0x0202, vehicle-
/// manufacturer specific per ISO 14229-1 Annex F), an end-of-line tool's:
/// - start (0x01), in the extended session and unlocked (14.2's checks,
///   as for every routine that acts): the routineControlOptionRecord is the
///   three 16-byte AES-128 keys, the driver's, the ECU's and the plant's
///   ([`SECOC_KEYS_LEN`] bytes; any other length 0x13). A key of all 0x00
///   or all 0xFF (an erased part's) is refused (0x31). The same keys as the
///   ECU has: its trip goes on; new keys: the trip starts again. Either
///   way the master moves to the next trip, which is stored before any
///   sync or PDU goes out under it (`EcuDriver::persist`). A trip counter
///   exhausted for these keys: 0x22, nothing changed.
/// - results (0x03), in any session: whether keys are provisioned, and
///   the trip. The keys are never read back, by this or any service.
/// - stop (0x02): 0x12, the routine ends as it starts.
///
/// routineStatusRecord: provisioned (0 no, 1 yes), the trip (u16).
pub const ROUTINE_SECOC_PROVISION: u16 = 0x0202;
/// The keys in the provisioning routine's option record: three AES-128 keys.
pub const SECOC_KEYS_LEN: usize = 48;

/// How long each band of the actuator test is applied.
pub const ACTUATOR_TEST_PHASE_MS: u32 = 1000;

/// The actuator test's state.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) enum ActuatorTest {
    #[default]
    NeverRun,
    Running {
        since_ms: u32,
    },
    Completed {
        since_ms: u32,
    },
    Aborted {
        since_ms: u32,
        at_ms: u32,
    },
    Stopped {
        since_ms: u32,
        at_ms: u32,
    },
}

impl ActuatorTest {
    /// The routineStatusRecord at `now_ms`.
    fn status(self, now_ms: u32) -> [u8; 4] {
        let (state, since, until) = match self {
            ActuatorTest::NeverRun => return [0xFF, 0, 0, 0],
            ActuatorTest::Running { since_ms } => (0, since_ms, now_ms),
            ActuatorTest::Completed { since_ms } => (1, since_ms, since_ms.wrapping_add(2 * ACTUATOR_TEST_PHASE_MS)),
            ActuatorTest::Aborted { since_ms, at_ms } => (2, since_ms, at_ms),
            ActuatorTest::Stopped { since_ms, at_ms } => (3, since_ms, at_ms),
        };
        let t = until.wrapping_sub(since);
        let phase = (t / ACTUATOR_TEST_PHASE_MS).min(2) as u8;
        let ms = (t.min(u32::from(u16::MAX)) as u16).to_be_bytes();
        [state, phase, ms[0], ms[1]]
    }
}

/// The diagnostic stack's state.
pub(crate) struct Diag {
    tp: IsoTp<REQUEST_CAPACITY, { crate::uds::RESPONSE_CAPACITY }>,
    server: Server,
    /// A reset to carry out once the response has gone.
    reset_after_response: Option<Reset>,
    /// A reset for the board.
    reset_due: Option<Reset>,
    pub(crate) record: DiagRecord,
    pub(crate) record_dirty: bool,
    pub(crate) identity: Identity,
    counters: DiagCounters,
    pub(crate) history: ModeHistory,
    pub(crate) actuator_test: ActuatorTest,
}

/// The freeze frame's snapshot record (0x19 0x04, record 0x01): these
/// DIDs, each read as 0x22 reads it (`dbc/diagnostics.toml`).
pub const SNAPSHOT_DIDS: [u16; 6] =
    [did::ECU_TIME, did::ACTIVE_MODE, did::ENGINE_SPEED, did::VEHICLE_SPEED, did::SOC, did::THROTTLE_PEDAL];

/// The extended data record 0x01 (0x19 0x06), 10 bytes: the occurrence
/// counter (u16), the aging counter (u8) and its threshold (u8), the ECU
/// time of the last occurrence (u32 ms), the CAN ID behind it (u16, 0 if
/// none).
pub const EXTENDED_DATA_LEN: usize = 10;

impl Diag {
    /// Whether DTC status bits are updated (0x85 ControlDTCSetting).
    pub(crate) fn dtc_setting_on(&self) -> bool {
        self.server.dtc_setting_on()
    }

    /// Whether the normal messages go out (0x28 CommunicationControl).
    pub(crate) fn tx_enabled(&self) -> bool {
        self.server.tx_enabled()
    }

    /// Whether the normal messages are taken in (0x28).
    pub(crate) fn rx_enabled(&self) -> bool {
        self.server.rx_enabled()
    }

    /// At boot, with the record restored: the security delay if the wrong
    /// keys on record reach the limit.
    pub(crate) fn power_up(&mut self, now_ms: u32) {
        self.server.power_up(now_ms, self.record.failed_attempts);
    }

    pub(crate) fn new() -> Self {
        Diag {
            tp: IsoTp::new(ISOTP),
            server: Server::new(),
            reset_after_response: None,
            reset_due: None,
            record: DiagRecord::default(),
            record_dirty: false,
            identity: Identity::default(),
            counters: DiagCounters::default(),
            history: ModeHistory::default(),
            actuator_test: ActuatorTest::default(),
        }
    }
}

fn ms(now_us: u64) -> u32 {
    (now_us / 1000) as u32
}

impl Ecu {
    /// A frame that arrived on a diagnostic ID ([`REQUEST_ID`],
    /// [`FUNCTIONAL_ID`]) at `now_us` (the driver's clock, the same as
    /// [`Ecu::diag_poll`]'s); any length, any bytes. A request whose last
    /// frame this is is served now.
    pub fn diag_receive(&mut self, now_us: u64, id: u16, data: &[u8]) {
        let functional = id == FUNCTIONAL_ID;
        if !functional && id != REQUEST_ID {
            return;
        }
        let c = &mut self.diag.counters;
        match self.diag.tp.on_frame(now_us, data, functional) {
            Some(Indication::Message) => self.serve(now_us, functional),
            Some(Indication::RxFailed(_)) => c.rx_failed = c.rx_failed.saturating_add(1),
            Some(Indication::TxFailed(_)) => {
                c.tx_failed = c.tx_failed.saturating_add(1);
                // the tester asked for the reset; its answer is lost
                self.diag.reset_due = self.diag.reset_after_response.take().or(self.diag.reset_due);
            }
            None => {}
        }
    }

    fn serve(&mut self, now_us: u64, functional: bool) {
        let Ok((request, out)) = self.diag.tp.request_and_send_buffer() else {
            self.diag.counters.busy = self.diag.counters.busy.saturating_add(1);
            return;
        };
        self.diag.counters.requests = self.diag.counters.requests.saturating_add(1);
        let mut view = view!(self, ms(now_us));
        let outcome = self.diag.server.handle(ms(now_us), request, functional, &mut view, out);
        let respond = !out.is_empty();
        if let Outcome::RespondThenReset(r) = outcome {
            self.diag.reset_after_response = Some(r);
        }
        if respond && outcome != Outcome::Silent {
            let c = &mut self.diag.counters;
            match self.diag.tp.commit_send() {
                Ok(()) => c.responses = c.responses.saturating_add(1),
                Err(_) => c.tx_failed = c.tx_failed.saturating_add(1),
            }
        }
    }

    /// The next frame to send on [`RESPONSE_ID`] at `now_us`, if one is
    /// due (a flow control, or the response's next frame as the tester's
    /// BS and STmin allow); runs the transport's timeouts and the session's
    /// S3 timer. Call it until it gives `None`, then again by
    /// [`Ecu::diag_deadline_us`].
    pub fn diag_poll(&mut self, now_us: u64) -> Option<isotp::Frame> {
        let d = &mut self.diag;
        match d.tp.check_timeouts(now_us) {
            Some(Indication::RxFailed(_)) => d.counters.rx_failed = d.counters.rx_failed.saturating_add(1),
            Some(Indication::TxFailed(_)) => d.counters.tx_failed = d.counters.tx_failed.saturating_add(1),
            _ => {}
        }
        d.server.check_s3(ms(now_us));
        let frame = d.tp.poll(now_us);
        if frame.is_none() && !d.tp.sending() {
            d.reset_due = d.reset_after_response.take().or(d.reset_due);
        }
        frame
    }

    /// The actuator test's command at `now_ms`, while it runs (the step
    /// takes it in place of Table 1's, through the same interlocks); it
    /// ends when its phases are done, and is aborted if the car moves.
    pub(crate) fn actuator_test_target(&mut self, now_ms: u32) -> Option<crate::Command> {
        let ActuatorTest::Running { since_ms } = self.diag.actuator_test else { return None };
        if self.inputs.values.vehicle_kph.abs() >= self.cal.standstill_speed_kph {
            self.diag.actuator_test = ActuatorTest::Aborted { since_ms, at_ms: now_ms };
            return None;
        }
        let t = now_ms.wrapping_sub(since_ms);
        let mut c = crate::Command::SAFE;
        if t < ACTUATOR_TEST_PHASE_MS {
            c.sun_band_force_n = self.cal.sun_band_apply_n;
        } else if t < 2 * ACTUATOR_TEST_PHASE_MS {
            c.ring_band_force_n = self.cal.ring_band_apply_n;
        } else {
            self.diag.actuator_test = ActuatorTest::Completed { since_ms };
        }
        Some(c)
    }

    /// The frame [`Ecu::diag_poll`] gave went on the bus at `now_us`: the
    /// next consecutive frame keeps STmin from then.
    pub fn diag_frame_sent(&mut self, now_us: u64) {
        self.diag.tp.frame_sent(now_us);
    }

    /// When [`Ecu::diag_poll`] has something to do next (µs, the driver's
    /// clock); None while the transport is idle (the S3 timer is checked
    /// on every poll, and a driver polls at least every step).
    pub fn diag_deadline_us(&self) -> Option<u64> {
        match self.diag.tp.deadline_us() {
            None if self.diag.reset_after_response.is_some() => Some(0),
            d => d,
        }
    }

    /// A reset a tester asked for, once its response has gone: the board
    /// restarts the ECU (its records restored, as at power-up).
    pub fn take_reset_request(&mut self) -> Option<Reset> {
        self.diag.reset_due.take()
    }

    /// The active diagnostic session.
    pub fn diag_session(&self) -> Session {
        self.diag.server.session()
    }

    /// The diagnostics' books.
    pub fn diag_counters(&self) -> &DiagCounters {
        &self.diag.counters
    }

    /// What the board says the ECU is (F18C, F195).
    pub fn set_identity(&mut self, identity: Identity) {
        self.diag.identity = identity;
    }

    /// The diagnostic record (the VIN).
    pub fn diag_record(&self) -> &DiagRecord {
        &self.diag.record
    }

    /// Whether the diagnostic record changed since the last call (store it).
    pub fn take_diag_dirty(&mut self) -> bool {
        core::mem::replace(&mut self.diag.record_dirty, false)
    }

    /// Whether the calibration changed (a 0x2E, XCP's SET_REQUEST) since
    /// the last call: the caller stores the working page now, and it
    /// becomes XCP's reference page.
    pub fn take_calibration_dirty(&mut self) -> bool {
        let dirty = core::mem::replace(&mut self.cal_dirty, false);
        if dirty {
            self.cal_reference = self.cal;
        }
        dirty
    }
}

/// The value of a DID, as 0x22 reads it (big-endian).
pub(crate) fn read_did_value(did: u16, view: &View<'_>, out: &mut Response) -> Result<(), Nrc> {
    tables::read(did, view, out).unwrap_or(Err(Nrc::RequestOutOfRange))
}

/// The value of a number DID as 0x22 reads it (big-endian) and its length,
/// without a response buffer.
pub(crate) fn read_number(did: u16, view: &View<'_>) -> Option<([u8; 4], usize)> {
    tables::read_number(did, view)
}

/// A calibration DID written as 0x2E writes it (the file's bounds, then
/// the record's plausibility; refused, the old value kept), without
/// marking the calibration to be stored: XCP's download into the working
/// page.
pub(crate) fn write_calibration(did: u16, data: &[u8], view: &mut View<'_>) -> Result<(), Nrc> {
    DidSpec::by_id(did).filter(|d| d.group == DidGroup::Calibration).ok_or(Nrc::RequestOutOfRange)?;
    tables::write(did, data, view).unwrap_or(Err(Nrc::RequestOutOfRange))
}

/// What the server sees of the ECU while it serves one request.
pub(crate) struct View<'a> {
    pub(crate) cal: &'a mut Calibration,
    pub(crate) cal_dirty: &'a mut bool,
    pub(crate) record: &'a mut DiagRecord,
    pub(crate) record_dirty: &'a mut bool,
    pub(crate) identity: &'a Identity,
    pub(crate) history: &'a ModeHistory,
    pub(crate) mode: Mode,
    pub(crate) values: &'a crate::inputs::Values,
    pub(crate) counters: &'a crate::inputs::RxCounters,
    pub(crate) cmd: &'a crate::Command,
    pub(crate) deadline_misses: u32,
    pub(crate) faults: &'a mut FaultMemory,
    pub(crate) faults_dirty: &'a mut bool,
    pub(crate) now_ms: u32,
    pub(crate) actuator_test: &'a mut ActuatorTest,
    pub(crate) standstill_kph: f32,
    pub(crate) decision: &'a crate::decision::Decision,
    pub(crate) latches: &'a crate::actuation::Latches,
    pub(crate) mg_current_trim_a: f32,
    pub(crate) security: &'a mut crate::secure::Security,
}

impl View<'_> {
    /// The stored record of a DTC number; 0x31 for a number not the ECU's.
    fn dtc_of(&self, number: u32) -> Result<(Dtc, Option<&faults::DtcRecord>), Nrc> {
        let spec = DtcSpec::by_number(number).ok_or(Nrc::RequestOutOfRange)?;
        Ok((spec.dtc, self.faults.records.iter().find(|r| r.dtc == spec.dtc)))
    }

    /// What 0x19 0x04 and 0x06 begin with: the record number checked (0x01
    /// or all, 0xFF; else 0x31), the DTC and its status appended; the stored
    /// record, None for a DTC not stored (12.3.2.4: then its number and
    /// status only).
    fn dtc_record_header(&self, dtc: u32, record: u8, out: &mut Response) -> Result<Option<faults::DtcRecord>, Nrc> {
        if !matches!(record, 0x01 | 0xFF) {
            return Err(Nrc::RequestOutOfRange);
        }
        let (code, rec) = self.dtc_of(dtc)?;
        put_dtc(out, code, self.faults.status_of(code))?;
        Ok(rec.copied())
    }
}

impl Application for View<'_> {
    fn read_did(&mut self, did: u16, _session: Session, out: &mut Response) -> Result<(), Nrc> {
        read_did_value(did, self, out)
    }

    fn write_did(&mut self, did: u16, data: &[u8], _session: Session, unlocked: bool) -> Result<(), Nrc> {
        // ISO 14229-1, 11.7.4 (Figure 19): the identifier supported and
        // writable, then the security, then the value
        let spec = DidSpec::by_id(did).filter(|d| d.writable).ok_or(Nrc::RequestOutOfRange)?;
        if spec.group == DidGroup::Calibration && !unlocked {
            return Err(Nrc::SecurityAccessDenied);
        }
        let r = tables::write(did, data, self).unwrap_or(Err(Nrc::RequestOutOfRange));
        if r.is_ok() && spec.group == DidGroup::Calibration {
            *self.cal_dirty = true;
        }
        r
    }

    fn dtcs_by_status(&mut self, mask: u8, mut out: Option<&mut Response>) -> Result<u16, Nrc> {
        let mut n = 0u16;
        for r in self.faults.records.iter().filter(|r| r.status & mask != 0) {
            n = n.saturating_add(1);
            if let Some(out) = out.as_deref_mut() {
                put_dtc(out, r.dtc, r.status)?;
            }
        }
        Ok(n)
    }

    fn supported_dtcs(&mut self, out: &mut Response) -> Result<(), Nrc> {
        for d in DTCS {
            put_dtc(out, d.dtc, self.faults.status_of(d.dtc))?;
        }
        Ok(())
    }

    fn dtc_snapshot(&mut self, dtc: u32, record: u8, out: &mut Response) -> Result<(), Nrc> {
        let Some(r) = self.dtc_record_header(dtc, record, out)? else { return Ok(()) };
        let f = r.freeze;
        put(out, &[0x01, SNAPSHOT_DIDS.len() as u8])?;
        for id in SNAPSHOT_DIDS {
            put(out, &id.to_be_bytes())?;
            match id {
                did::ECU_TIME => put(out, &f.time_ms.to_be_bytes())?,
                did::ACTIVE_MODE => put(out, &[f.mode.code()])?,
                did::ENGINE_SPEED => put(out, &f.engine_speed_rpm.to_be_bytes())?,
                did::VEHICLE_SPEED => put(out, &f.vehicle_speed_kph.to_be_bytes())?,
                did::SOC => put(out, &f.soc_pct.to_be_bytes())?,
                _ => put(out, &f.throttle_pct.to_be_bytes())?,
            }
        }
        Ok(())
    }

    fn dtc_extended_data(&mut self, dtc: u32, record: u8, out: &mut Response) -> Result<(), Nrc> {
        let Some(r) = self.dtc_record_header(dtc, record, out)? else { return Ok(()) };
        put(out, &[0x01])?;
        put(out, &r.occurrences.to_be_bytes())?;
        put(out, &[r.aging_cycles, AGING_THRESHOLD_CYCLES])?;
        put(out, &r.last_ms.to_be_bytes())?;
        put(out, &r.freeze.can_id.to_be_bytes())
    }

    fn clear_dtcs(&mut self, group: u32) -> Result<(), Nrc> {
        // 12.2.2: 0xFFFFFF all groups; else one DTC's number
        if group == 0xFF_FFFF {
            if !self.faults.records.is_empty() {
                self.faults.clear();
                *self.faults_dirty = true;
            }
            return Ok(());
        }
        let (code, _) = self.dtc_of(group)?;
        let before = self.faults.records.len();
        self.faults.records.retain(|r| r.dtc != code);
        *self.faults_dirty |= self.faults.records.len() != before;
        Ok(())
    }

    fn routine(&mut self, sub: u8, rid: u16, options: &[u8], out: &mut Response) -> Result<(), Nrc> {
        match rid {
            ROUTINE_BAND_TEST => self.band_test(sub, options, out),
            ROUTINE_SECOC_PROVISION => self.secoc_provision(sub, options, out),
            _ => Err(Nrc::RequestOutOfRange),
        }
    }

    fn failed_attempts(&self) -> u8 {
        self.record.failed_attempts
    }

    fn set_failed_attempts(&mut self, n: u8) {
        if self.record.failed_attempts != n {
            self.record.failed_attempts = n;
            *self.record_dirty = true;
        }
    }
}

impl View<'_> {
    /// [`ROUTINE_SECOC_PROVISION`].
    fn secoc_provision(&mut self, sub: u8, options: &[u8], out: &mut Response) -> Result<(), Nrc> {
        match sub {
            0x01 => {
                let keys: &[u8; SECOC_KEYS_LEN] =
                    options.try_into().map_err(|_| Nrc::IncorrectMessageLengthOrInvalidFormat)?;
                let key = |k: usize| -> Result<hev_protocol::secoc::Key, Nrc> {
                    let mut b = [0u8; 16];
                    b.copy_from_slice(keys.get(16 * k..16 * k + 16).ok_or(Nrc::RequestOutOfRange)?);
                    // an erased part's bytes are no key
                    if b.iter().all(|x| *x == 0) || b.iter().all(|x| *x == 0xFF) {
                        return Err(Nrc::RequestOutOfRange);
                    }
                    Ok(b)
                };
                let keys = hev_protocol::secured::RigKeys { driver: key(0)?, ecu: key(1)?, plant: key(2)? };
                self.security.provision_keys(&keys).ok_or(Nrc::ConditionsNotCorrect)?;
            }
            0x03 if options.is_empty() => {}
            0x03 => return Err(Nrc::IncorrectMessageLengthOrInvalidFormat),
            _ => return Err(Nrc::SubFunctionNotSupported),
        }
        let trip = self.security.trip();
        put(out, &[u8::from(trip.is_some())])?;
        put(out, &trip.unwrap_or(0).to_be_bytes())
    }

    /// [`ROUTINE_BAND_TEST`].
    fn band_test(&mut self, sub: u8, options: &[u8], out: &mut Response) -> Result<(), Nrc> {
        if !options.is_empty() {
            return Err(Nrc::IncorrectMessageLengthOrInvalidFormat);
        }
        let now = self.now_ms;
        match sub {
            0x01 => {
                // 14.2.4: refused unless the car stands (and not twice at once)
                let standing = self.values.vehicle_kph.abs() < self.standstill_kph;
                if !standing || matches!(self.actuator_test, ActuatorTest::Running { .. }) {
                    return Err(Nrc::ConditionsNotCorrect);
                }
                *self.actuator_test = ActuatorTest::Running { since_ms: now };
            }
            0x02 => match *self.actuator_test {
                ActuatorTest::Running { since_ms } => {
                    *self.actuator_test = ActuatorTest::Stopped { since_ms, at_ms: now };
                }
                // 14.2.4: a stop of a routine not running is out of sequence
                _ => return Err(Nrc::RequestSequenceError),
            },
            _ => {}
        }
        put(out, &self.actuator_test.status(now))
    }
}

fn put_dtc(out: &mut Response, dtc: Dtc, status: u8) -> Result<(), Nrc> {
    let n = dtc_number(dtc).to_be_bytes();
    put(out, &[n[1], n[2], n[3], status])
}

impl DidSource for View<'_> {
    fn calibration(&self) -> &Calibration {
        self.cal
    }
    fn calibration_mut(&mut self) -> &mut Calibration {
        self.cal
    }
    fn serial(&self, out: &mut Response) -> Result<(), Nrc> {
        put(out, self.identity.serial.as_bytes())
    }
    fn vin(&self, out: &mut Response) -> Result<(), Nrc> {
        put(out, &self.record.vin)
    }
    fn set_vin(&mut self, data: &[u8]) -> Result<(), Nrc> {
        // ISO 3779: 17 characters, digits and capitals but I, O and Q
        let ok = |b: &u8| b.is_ascii_digit() || (b.is_ascii_uppercase() && !matches!(b, b'I' | b'O' | b'Q'));
        let vin: [u8; 17] = data.try_into().map_err(|_| Nrc::IncorrectMessageLengthOrInvalidFormat)?;
        if !vin.iter().all(ok) {
            return Err(Nrc::RequestOutOfRange);
        }
        if vin != self.record.vin {
            self.record.vin = vin;
            *self.record_dirty = true;
        }
        Ok(())
    }
    fn software_version(&self, out: &mut Response) -> Result<(), Nrc> {
        put(out, self.identity.software_version.as_bytes())
    }
    fn mode(&self) -> u8 {
        self.mode.code()
    }
    fn soc_pct(&self) -> f32 {
        self.values.soc_pct
    }
    fn engine_speed_rpm(&self) -> f32 {
        self.values.engine_rpm
    }
    fn vehicle_speed_kph(&self) -> f32 {
        self.values.vehicle_kph
    }
    fn mg_speed_rpm(&self) -> f32 {
        self.values.mg.mg_speed_rpm
    }
    fn mg_current_cmd_a(&self) -> f32 {
        self.cmd.mg_current_a
    }
    fn battery_discharge_limit_a(&self) -> f32 {
        self.values.mg.discharge_limit_a
    }
    fn battery_charge_limit_a(&self) -> f32 {
        self.values.mg.charge_limit_a
    }
    fn throttle_cmd_pct(&self) -> f32 {
        self.cmd.throttle_pct
    }
    fn sun_band_cmd_n(&self) -> f32 {
        self.cmd.sun_band_force_n
    }
    fn ring_band_cmd_n(&self) -> f32 {
        self.cmd.ring_band_force_n
    }
    fn deadline_misses(&self) -> u32 {
        self.deadline_misses
    }
    fn frames_accepted(&self) -> u32 {
        self.counters.accepted
    }
    fn frames_rejected(&self) -> u32 {
        let c = self.counters;
        c.e2e_rejected.saturating_add(c.range_rejected).saturating_add(c.dlc_rejected)
    }
    fn throttle_pedal_pct(&self) -> f32 {
        self.values.throttle_pct
    }
    fn ecu_time_ms(&self) -> u32 {
        self.now_ms
    }
    fn mode_time_ms(&self) -> u32 {
        self.now_ms.wrapping_sub(self.decision.mode_since_ms)
    }
    fn mg_current_trim_a(&self) -> f32 {
        self.mg_current_trim_a
    }
    fn latches(&self) -> u8 {
        let (l, d) = (self.latches, self.decision);
        [
            l.overspeed,
            l.mg_overspeed,
            l.mg_drove_sun,
            l.sun_sync_since_ms.is_some(),
            l.drive_limited_since_ms.is_some(),
            d.request_rejected,
            d.braked_at_stop,
        ]
        .iter()
        .enumerate()
        .fold(0u8, |bits, (k, on)| bits | (u8::from(*on) << k))
    }
    fn standstill_ms(&self) -> u32 {
        match self.decision.standing {
            crate::decision::Standing::Since(t) => self.now_ms.wrapping_sub(t),
            // since the start: as long as the ECU has run
            crate::decision::Standing::SinceStart => self.now_ms,
            crate::decision::Standing::Moving => 0,
        }
    }
    fn brake_pedal_pct(&self) -> f32 {
        self.values.brake_pedal_pct
    }
    fn mode_history(&self, out: &mut Response) -> Result<(), Nrc> {
        self.history.write(out)
    }
}

/// A number's big-endian bytes in four, and how many they are.
fn number<const N: usize>(b: [u8; N]) -> ([u8; 4], usize) {
    let mut out = [0u8; 4];
    for (o, x) in out.iter_mut().zip(b) {
        *o = x;
    }
    (out, N.min(4))
}

/// Appends bytes; 0x14 if the response would not fit.
fn put(out: &mut Response, bytes: &[u8]) -> Result<(), Nrc> {
    out.extend_from_slice(bytes).map_err(|_| Nrc::ResponseTooLong)
}

/// A fixed-length value: what `f` appends, cut or padded to `len`.
fn fixed(out: &mut Response, len: usize, f: impl FnOnce(&mut Response) -> Result<(), Nrc>, pad: u8) -> Result<(), Nrc> {
    let start = out.len();
    f(out)?;
    out.truncate(start + len);
    while out.len() < start + len {
        out.push(pad).map_err(|_| Nrc::ResponseTooLong)?;
    }
    Ok(())
}

/// Exactly `N` bytes.
fn be<const N: usize>(data: &[u8]) -> Option<[u8; N]> {
    data.try_into().ok()
}

/// A calibration write: the length (0x13), the file's bounds (0x31), then
/// the whole record's plausibility (0x31); refused, the old value stays.
fn calibrated<T>(
    cal: &mut Calibration,
    length_ok: bool,
    value: Option<T>,
    set: impl FnOnce(&mut Calibration, T),
) -> Result<(), Nrc> {
    if !length_ok {
        return Err(Nrc::IncorrectMessageLengthOrInvalidFormat);
    }
    let v = value.ok_or(Nrc::RequestOutOfRange)?;
    let mut c = *cal;
    set(&mut c, v);
    if !c.is_plausible() {
        return Err(Nrc::RequestOutOfRange);
    }
    *cal = c;
    Ok(())
}

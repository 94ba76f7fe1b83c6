//! UDS server core (ISO 14229-1:2020): sessions and their timing, the
//! request checks and negative responses every service shares, and the
//! services: DiagnosticSessionControl (0x10), ECUReset (0x11),
//! ClearDiagnosticInformation (0x14), ReadDTCInformation (0x19: 0x01,
//! 0x02, 0x04, 0x06, 0x0A), ReadDataByIdentifier (0x22), SecurityAccess
//! (0x27), CommunicationControl (0x28), WriteDataByIdentifier (0x2E),
//! RoutineControl (0x31), TesterPresent (0x3E) and ControlDTCSetting
//! (0x85), over an
//! [`Application`] that holds the data identifiers and the DTCs.
//! Sans-IO and bounded: a request in, its response written into a fixed
//! buffer; the S3 and security delay timers checked at a time given. It
//! rides on [`crate::isotp`] (one message a request).
use heapless::Vec;

/// The response buffer: what one ISO-TP message of the ECU holds.
pub const RESPONSE_CAPACITY: usize = 1152;

/// A response being built.
pub type Response = Vec<u8, RESPONSE_CAPACITY>;

/// P2server_max: the server answers within 50 ms (ISO 14229-2, Table 4);
/// sent in the 0x50 response in ms.
pub const P2_SERVER_MAX_MS: u16 = 50;
/// P2*server_max: after a response-pending, 5000 ms; sent in 10 ms units.
pub const P2_STAR_SERVER_MAX_MS: u32 = 5000;
/// S3server: a non-default session ends 5000 ms after the last request
/// (ISO 14229-2, 7.5 and Table 5).
pub const S3_SERVER_MS: u32 = 5000;

/// The negative response codes this server sends (ISO 14229-1, Annex A.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Nrc {
    /// 0x11: the service is not one of this server's.
    ServiceNotSupported = 0x11,
    /// 0x12: the sub-function is not one of the service's here.
    SubFunctionNotSupported = 0x12,
    /// 0x13: the request's length or format is wrong.
    IncorrectMessageLengthOrInvalidFormat = 0x13,
    /// 0x14: the response would not fit the buffer.
    ResponseTooLong = 0x14,
    /// 0x22: the server's state does not allow the request now.
    ConditionsNotCorrect = 0x22,
    /// 0x24: a request out of its sequence (a key before its seed).
    RequestSequenceError = 0x24,
    /// 0x31: a parameter (a data identifier, a value) is out of range.
    RequestOutOfRange = 0x31,
    /// 0x33: the request needs the server unlocked (SecurityAccess).
    SecurityAccessDenied = 0x33,
    /// 0x35: the key sent is not the seed's.
    InvalidKey = 0x35,
    /// 0x36: too many wrong keys: the delay timer runs.
    ExceededNumberOfAttempts = 0x36,
    /// 0x37: the delay after too many wrong keys has not passed.
    RequiredTimeDelayNotExpired = 0x37,
    /// 0x72: writing the record to memory failed.
    GeneralProgrammingFailure = 0x72,
    /// 0x7E: the sub-function is not allowed in the active session.
    SubFunctionNotSupportedInActiveSession = 0x7E,
    /// 0x7F: the service is not allowed in the active session.
    ServiceNotSupportedInActiveSession = 0x7F,
}

impl Nrc {
    /// Not sent to a functionally addressed request (ISO 14229-1, 7.5.3.2:
    /// a functional request that no server serves gets no answer).
    fn suppressed_when_functional(self) -> bool {
        matches!(
            self,
            Nrc::ServiceNotSupported
                | Nrc::SubFunctionNotSupported
                | Nrc::RequestOutOfRange
                | Nrc::SubFunctionNotSupportedInActiveSession
                | Nrc::ServiceNotSupportedInActiveSession
        )
    }
}

/// The diagnostic sessions (ISO 14229-1, 10.2.2.1, Table 25).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Session {
    /// 0x01: the session after reset; reading only.
    Default = 0x01,
    /// 0x03: extended diagnostics; writing (unlocked).
    Extended = 0x03,
}

/// The reset a tester asked for (0x11's sub-functions, 10.3.2.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reset {
    /// 0x01: as a power cycle.
    Hard,
    /// 0x03: the application restarted.
    Soft,
}

/// What the server asks of the controller it serves: its data
/// identifiers, its DTCs, the security attempts it keeps across a reset.
pub trait Application {
    /// Appends the value of `did` to `out`; `Err(RequestOutOfRange)` for a
    /// data identifier it does not have (or not in `session`).
    fn read_did(&mut self, did: u16, session: Session, out: &mut Response) -> Result<(), Nrc>;
    /// Writes `did` from `data`, checked as the controller checks it
    /// (`RequestOutOfRange` for a value it refuses, the old one kept).
    fn write_did(&mut self, did: u16, data: &[u8], session: Session, unlocked: bool) -> Result<(), Nrc>;
    /// 0x19 0x01/0x02: appends DTC and status (4 bytes) of every stored
    /// DTC whose status has a bit of `mask`; returns how many.
    fn dtcs_by_status(&mut self, mask: u8, out: Option<&mut Response>) -> Result<u16, Nrc>;
    /// 0x19 0x0A: appends DTC and status of every DTC the server knows.
    fn supported_dtcs(&mut self, out: &mut Response) -> Result<(), Nrc>;
    /// 0x19 0x04: appends the DTC, its status and its snapshot record
    /// `record` (0xFF: all); `RequestOutOfRange` for a DTC or a record
    /// number it does not have.
    fn dtc_snapshot(&mut self, dtc: u32, record: u8, out: &mut Response) -> Result<(), Nrc>;
    /// 0x19 0x06: appends the DTC, its status and its extended data record
    /// `record` (0xFF: all).
    fn dtc_extended_data(&mut self, dtc: u32, record: u8, out: &mut Response) -> Result<(), Nrc>;
    /// 0x14: clears the DTCs of `group` (0xFFFFFF: all; else one DTC).
    fn clear_dtcs(&mut self, group: u32) -> Result<(), Nrc>;
    /// The wrong keys sent since the last right one, as kept across a reset.
    fn failed_attempts(&self) -> u8;
    /// Keeps the count of wrong keys (stored: it survives a reset).
    fn set_failed_attempts(&mut self, n: u8);
    /// 0x31: starts (0x01), stops (0x02) or reports (0x03) routine `rid`,
    /// appending its routineStatusRecord; `RequestOutOfRange` for a routine
    /// it does not have, `ConditionsNotCorrect` where the state forbids it.
    fn routine(&mut self, sub: u8, rid: u16, options: &[u8], out: &mut Response) -> Result<(), Nrc>;
}

/// Wrong keys before the delay timer runs (ISO 14229-1, 10.4.1:
/// exceededNumberOfAttempts).
pub const MAX_ATTEMPTS: u8 = 3;
/// The delay after [`MAX_ATTEMPTS`] wrong keys, and after a power-up with
/// them on record (10.4.1: requiredTimeDelayNotExpired until it passes).
pub const SECURITY_DELAY_MS: u32 = 10_000;
/// The bench's secret for SecurityAccess level 1: the key is the
/// CRC-32/ISO-HDLC over the secret and the seed's four bytes, big-endian
/// (Python: `zlib.crc32(secret + seed)`). A bench key, not a production
/// scheme: a production part takes its secret from provisioning and a MAC
/// for the function (SecOC's AES-CMAC, #31).
pub const BENCH_SECRET: &[u8; 16] = b"hev-rig bench 01";

/// The key for `seed` ([`BENCH_SECRET`]).
pub fn bench_key(seed: u32) -> u32 {
    let mut buf = [0u8; 20];
    for (d, s) in buf.iter_mut().zip(BENCH_SECRET.iter().chain(seed.to_be_bytes().iter())) {
        *d = *s;
    }
    crate::storage::crc32(&buf)
}

/// What to do with the response built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Send it.
    Respond,
    /// Send nothing (suppressPosRspMsgIndicationBit, or an NRC not sent
    /// to a functional request, or nothing to answer).
    Silent,
    /// Send it, then reset the controller as asked.
    RespondThenReset(Reset),
}

/// The server's state: the session and its S3 timer, SecurityAccess (the
/// seed sent, unlocked, the delay timer), what CommunicationControl and
/// ControlDTCSetting switched off.
pub struct Server {
    session: Session,
    last_request_ms: u32,
    unlocked: bool,
    seed: Option<u32>,
    rng: u32,
    delay_until_ms: Option<u32>,
    tx_enabled: bool,
    rx_enabled: bool,
    dtc_setting_on: bool,
}

impl Default for Server {
    fn default() -> Self {
        Server::new()
    }
}

const SPRMIB: u8 = 0x80;

impl Server {
    /// After reset: the default session, locked.
    pub const fn new() -> Self {
        Server {
            session: Session::Default,
            last_request_ms: 0,
            unlocked: false,
            seed: None,
            rng: 0x9E37_79B9,
            delay_until_ms: None,
            tx_enabled: true,
            rx_enabled: true,
            dtc_setting_on: true,
        }
    }

    /// At power-up with `failed_attempts` wrong keys on record: at the
    /// limit the delay timer runs from `now_ms` (10.4.1), so a reset does
    /// not give a tester its attempts back.
    pub fn power_up(&mut self, now_ms: u32, failed_attempts: u8) {
        if failed_attempts >= MAX_ATTEMPTS {
            self.delay_until_ms = Some(now_ms.wrapping_add(SECURITY_DELAY_MS));
        }
    }

    /// Whether the server is unlocked (SecurityAccess level 1).
    pub fn unlocked(&self) -> bool {
        self.unlocked
    }

    /// Whether the controller's normal messages may be sent (0x28).
    pub fn tx_enabled(&self) -> bool {
        self.tx_enabled
    }

    /// Whether the controller's normal messages are to be received (0x28).
    pub fn rx_enabled(&self) -> bool {
        self.rx_enabled
    }

    /// Whether DTC status bits are updated (0x85).
    pub fn dtc_setting_on(&self) -> bool {
        self.dtc_setting_on
    }

    /// The active session.
    pub fn session(&self) -> Session {
        self.session
    }

    /// S3server: a non-default session ends `S3_SERVER_MS` after the last
    /// request (any request restarts it, TesterPresent the cheapest).
    /// Returns whether it ended now.
    pub fn check_s3(&mut self, now_ms: u32) -> bool {
        if self.session != Session::Default && now_ms.wrapping_sub(self.last_request_ms) >= S3_SERVER_MS {
            self.enter(Session::Default);
            return true;
        }
        false
    }

    fn enter(&mut self, s: Session) {
        self.session = s;
        // 10.2.1: every session change re-locks the server
        self.unlocked = false;
        self.seed = None;
        if s == Session::Default {
            // 10.2.1: back in the default session, what 0x28 and 0x85
            // switched off is on again
            self.tx_enabled = true;
            self.rx_enabled = true;
            self.dtc_setting_on = true;
        }
    }

    fn delay_running(&mut self, now_ms: u32, app: &mut impl Application) -> bool {
        match self.delay_until_ms {
            Some(until) if (now_ms.wrapping_sub(until) as i32) < 0 => true,
            Some(_) => {
                // passed: the attempts start over
                self.delay_until_ms = None;
                app.set_failed_attempts(0);
                false
            }
            None => false,
        }
    }

    /// Serves one request (a whole ISO-TP message) at `now_ms`;
    /// `functional`: it came on the functional ID. The response is in `out`.
    pub fn handle(
        &mut self,
        now_ms: u32,
        request: &[u8],
        functional: bool,
        app: &mut impl Application,
        out: &mut Response,
    ) -> Outcome {
        out.clear();
        let Some(&sid) = request.first() else { return Outcome::Silent };
        self.last_request_ms = now_ms;
        let result = match sid {
            0x10 => self.session_control(request, out),
            0x11 => self.ecu_reset(request, out),
            0x14 => clear_dtcs(request, app, out),
            0x19 => read_dtc_information(request, app, out),
            0x22 => self.read_data(request, app, out),
            0x27 => self.security_access(now_ms, request, app, out),
            0x28 => self.communication_control(request, out),
            0x2E => self.write_data(request, app, out),
            0x31 => self.routine_control(request, app, out),
            0x3E => tester_present(request, out),
            0x85 => self.control_dtc_setting(request, out),
            _ => Err(Nrc::ServiceNotSupported),
        };
        match result {
            Ok(outcome) => {
                // 7.5: the positive response suppressed on request
                let suppress = request.get(1).is_some_and(|b| b & SPRMIB != 0) && has_sub_function(sid);
                match (outcome, suppress) {
                    (Outcome::RespondThenReset(r), _) => {
                        if suppress {
                            out.clear();
                        }
                        Outcome::RespondThenReset(r)
                    }
                    (_, true) => {
                        out.clear();
                        Outcome::Silent
                    }
                    (o, false) => o,
                }
            }
            Err(nrc) if functional && nrc.suppressed_when_functional() => {
                out.clear();
                Outcome::Silent
            }
            Err(nrc) => {
                out.clear();
                let _ = out.extend_from_slice(&[0x7F, sid, nrc as u8]);
                Outcome::Respond
            }
        }
    }

    fn session_control(&mut self, req: &[u8], out: &mut Response) -> Result<Outcome, Nrc> {
        let sub = sub_function(req)?;
        let s = match sub {
            0x01 => Session::Default,
            0x03 => Session::Extended,
            _ => return Err(Nrc::SubFunctionNotSupported),
        };
        exact_length(req, 2)?;
        self.enter(s);
        let p2 = P2_SERVER_MAX_MS.to_be_bytes();
        let p2_star = ((P2_STAR_SERVER_MAX_MS / 10) as u16).to_be_bytes();
        push(out, &[0x50, s as u8, p2[0], p2[1], p2_star[0], p2_star[1]])?;
        Ok(Outcome::Respond)
    }

    fn ecu_reset(&mut self, req: &[u8], out: &mut Response) -> Result<Outcome, Nrc> {
        let sub = sub_function(req)?;
        let r = match sub {
            0x01 => Reset::Hard,
            0x03 => Reset::Soft,
            _ => return Err(Nrc::SubFunctionNotSupported),
        };
        exact_length(req, 2)?;
        push(out, &[0x51, sub])?;
        Ok(Outcome::RespondThenReset(r))
    }

    fn read_data(&mut self, req: &[u8], app: &mut impl Application, out: &mut Response) -> Result<Outcome, Nrc> {
        // 11.2.2: one or more two-byte identifiers
        let dids = req.get(1..).unwrap_or(&[]);
        if dids.is_empty() || dids.len() % 2 != 0 {
            return Err(Nrc::IncorrectMessageLengthOrInvalidFormat);
        }
        push(out, &[0x62])?;
        let mut any = false;
        for pair in dids.chunks_exact(2) {
            let did = u16::from_be_bytes([pair.first().copied().unwrap_or(0), pair.get(1).copied().unwrap_or(0)]);
            let mark = out.len();
            push(out, &did.to_be_bytes())?;
            // F186 (ActiveDiagnosticSessionDataIdentifier, C.1) is the server's own
            let read =
                if did == 0xF186 { push(out, &[self.session as u8]) } else { app.read_did(did, self.session, out) };
            match read {
                Ok(()) => any = true,
                // 11.2.4: an identifier not supported is left out; none → 0x31
                Err(Nrc::RequestOutOfRange) => out.truncate(mark),
                Err(e) => return Err(e),
            }
        }
        if any { Ok(Outcome::Respond) } else { Err(Nrc::RequestOutOfRange) }
    }

    fn security_access(
        &mut self,
        now_ms: u32,
        req: &[u8],
        app: &mut impl Application,
        out: &mut Response,
    ) -> Result<Outcome, Nrc> {
        // 10.4.2: not in the default session (Figure 5: the session first)
        if self.session == Session::Default {
            return Err(Nrc::ServiceNotSupportedInActiveSession);
        }
        let sub = sub_function(req)?;
        match sub {
            // requestSeed, level 1: no securityAccessDataRecord here
            0x01 => {
                exact_length(req, 2)?;
                if self.delay_running(now_ms, app) {
                    return Err(Nrc::RequiredTimeDelayNotExpired);
                }
                // 10.4.1: an unlocked server answers a seed of zeros
                let seed = if self.unlocked {
                    0
                } else {
                    // fresh per request: xorshift over a state stirred with
                    // the request's time (never 0: 0 means unlocked)
                    let mut x = self.rng ^ now_ms.wrapping_mul(0x9E37_79B9);
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    self.rng = x;
                    let s = if x == 0 { 1 } else { x };
                    self.seed = Some(s);
                    s
                };
                let s = seed.to_be_bytes();
                push(out, &[0x67, 0x01, s[0], s[1], s[2], s[3]])?;
                Ok(Outcome::Respond)
            }
            // sendKey, level 1
            0x02 => {
                exact_length(req, 6)?;
                if self.delay_running(now_ms, app) {
                    return Err(Nrc::RequiredTimeDelayNotExpired);
                }
                let Some(seed) = self.seed.take() else { return Err(Nrc::RequestSequenceError) };
                let key = u32::from_be_bytes([
                    req.get(2).copied().unwrap_or(0),
                    req.get(3).copied().unwrap_or(0),
                    req.get(4).copied().unwrap_or(0),
                    req.get(5).copied().unwrap_or(0),
                ]);
                if key == bench_key(seed) {
                    self.unlocked = true;
                    if app.failed_attempts() != 0 {
                        app.set_failed_attempts(0);
                    }
                    push(out, &[0x67, 0x02])?;
                    return Ok(Outcome::Respond);
                }
                let n = app.failed_attempts().saturating_add(1);
                app.set_failed_attempts(n);
                if n >= MAX_ATTEMPTS {
                    self.delay_until_ms = Some(now_ms.wrapping_add(SECURITY_DELAY_MS));
                    Err(Nrc::ExceededNumberOfAttempts)
                } else {
                    Err(Nrc::InvalidKey)
                }
            }
            _ => Err(Nrc::SubFunctionNotSupported),
        }
    }

    fn communication_control(&mut self, req: &[u8], out: &mut Response) -> Result<Outcome, Nrc> {
        if self.session == Session::Default {
            return Err(Nrc::ServiceNotSupportedInActiveSession);
        }
        let sub = sub_function(req)?;
        let (rx, tx) = match sub {
            0x00 => (true, true),
            0x01 => (true, false),
            0x02 => (false, true),
            0x03 => (false, false),
            _ => return Err(Nrc::SubFunctionNotSupported),
        };
        exact_length(req, 3)?;
        // 10.5.2.3: communicationType, normal communication messages (bits
        // 0-1 = 1 or 3); the network-management ones are not this ECU's
        match req.get(2).map(|c| c & 0x03) {
            Some(0x01 | 0x03) => {}
            _ => return Err(Nrc::RequestOutOfRange),
        }
        self.rx_enabled = rx;
        self.tx_enabled = tx;
        push(out, &[0x68, sub])?;
        Ok(Outcome::Respond)
    }

    fn control_dtc_setting(&mut self, req: &[u8], out: &mut Response) -> Result<Outcome, Nrc> {
        if self.session == Session::Default {
            return Err(Nrc::ServiceNotSupportedInActiveSession);
        }
        let sub = sub_function(req)?;
        let on = match sub {
            0x01 => true,
            0x02 => false,
            _ => return Err(Nrc::SubFunctionNotSupported),
        };
        // 10.10.2: DTCSettingControlOptionRecord is optional; none taken here
        exact_length(req, 2)?;
        self.dtc_setting_on = on;
        push(out, &[0xC5, sub])?;
        Ok(Outcome::Respond)
    }

    fn routine_control(&mut self, req: &[u8], app: &mut impl Application, out: &mut Response) -> Result<Outcome, Nrc> {
        // 14.2: a routine's results (0x03) read in any session; starting
        // and stopping it (an actuator test moves the car's parts) in the
        // extended session only (0x7E in the default one, Figure 6's
        // sub-function-in-session check), and unlocked
        let sub = sub_function(req)?;
        if !matches!(sub, 0x01..=0x03) {
            return Err(Nrc::SubFunctionNotSupported);
        }
        let acts = sub != 0x03;
        if acts && self.session == Session::Default {
            return Err(Nrc::SubFunctionNotSupportedInActiveSession);
        }
        let (Some(&hi), Some(&lo)) = (req.get(2), req.get(3)) else {
            return Err(Nrc::IncorrectMessageLengthOrInvalidFormat);
        };
        if acts && !self.unlocked {
            return Err(Nrc::SecurityAccessDenied);
        }
        push(out, &[0x71, sub, hi, lo])?;
        app.routine(sub, u16::from_be_bytes([hi, lo]), req.get(4..).unwrap_or(&[]), out)?;
        Ok(Outcome::Respond)
    }

    fn write_data(&mut self, req: &[u8], app: &mut impl Application, out: &mut Response) -> Result<Outcome, Nrc> {
        // 7.5, Figure 5: the session is checked before the request's format
        if self.session == Session::Default {
            return Err(Nrc::ServiceNotSupportedInActiveSession);
        }
        // 11.7.2: an identifier and at least one byte of data
        let (Some(&hi), Some(&lo), Some(data)) = (req.get(1), req.get(2), req.get(3..)) else {
            return Err(Nrc::IncorrectMessageLengthOrInvalidFormat);
        };
        if data.is_empty() {
            return Err(Nrc::IncorrectMessageLengthOrInvalidFormat);
        }
        app.write_did(u16::from_be_bytes([hi, lo]), data, self.session, self.unlocked)?;
        push(out, &[0x6E, hi, lo])?;
        Ok(Outcome::Respond)
    }
}

fn three_bytes(req: &[u8], at: usize) -> u32 {
    (0..3).fold(0u32, |acc, k| acc << 8 | u32::from(req.get(at + k).copied().unwrap_or(0)))
}

fn clear_dtcs(req: &[u8], app: &mut impl Application, out: &mut Response) -> Result<Outcome, Nrc> {
    // 12.2.2: groupOfDTC, three bytes (no memory selection here)
    exact_length(req, 4)?;
    app.clear_dtcs(three_bytes(req, 1))?;
    push(out, &[0x54])?;
    Ok(Outcome::Respond)
}

fn read_dtc_information(req: &[u8], app: &mut impl Application, out: &mut Response) -> Result<Outcome, Nrc> {
    let sub = sub_function(req)?;
    let avail = crate::faults::status::AVAILABILITY_MASK;
    match sub {
        // 12.3.2.2: DTCStatusMask
        0x01 => {
            exact_length(req, 3)?;
            let mask = req.get(2).copied().unwrap_or(0);
            let n = app.dtcs_by_status(mask, None)?.to_be_bytes();
            // DTCFormatIdentifier 0x00: SAE_J2012-DA_DTCFormat_00
            push(out, &[0x59, 0x01, avail, 0x00, n[0], n[1]])?;
        }
        0x02 => {
            exact_length(req, 3)?;
            let mask = req.get(2).copied().unwrap_or(0);
            push(out, &[0x59, 0x02, avail])?;
            app.dtcs_by_status(mask, Some(out))?;
        }
        // DTCMaskRecord (3 bytes) and the record number
        0x04 | 0x06 => {
            exact_length(req, 6)?;
            let (dtc, record) = (three_bytes(req, 2), req.get(5).copied().unwrap_or(0));
            push(out, &[0x59, sub])?;
            if sub == 0x04 {
                app.dtc_snapshot(dtc, record, out)?;
            } else {
                app.dtc_extended_data(dtc, record, out)?;
            }
        }
        0x0A => {
            exact_length(req, 2)?;
            push(out, &[0x59, 0x0A, avail])?;
            app.supported_dtcs(out)?;
        }
        _ => return Err(Nrc::SubFunctionNotSupported),
    }
    Ok(Outcome::Respond)
}

fn tester_present(req: &[u8], out: &mut Response) -> Result<Outcome, Nrc> {
    // 10.7.2: zeroSubFunction only
    if sub_function(req)? != 0 {
        return Err(Nrc::SubFunctionNotSupported);
    }
    exact_length(req, 2)?;
    push(out, &[0x7E, 0x00])?;
    Ok(Outcome::Respond)
}

/// A service's sub-function without its SPRMIB (7.5, Figure 6: the
/// minimum length checked first).
fn sub_function(req: &[u8]) -> Result<u8, Nrc> {
    req.get(1).map(|b| b & !SPRMIB).ok_or(Nrc::IncorrectMessageLengthOrInvalidFormat)
}

/// The service-specific length check, after the sub-function's (Figure 6).
fn exact_length(req: &[u8], n: usize) -> Result<(), Nrc> {
    if req.len() == n { Ok(()) } else { Err(Nrc::IncorrectMessageLengthOrInvalidFormat) }
}

/// Whether the service's second byte is a sub-function (with the SPRMIB).
fn has_sub_function(sid: u8) -> bool {
    matches!(sid, 0x10 | 0x11 | 0x19 | 0x27 | 0x28 | 0x31 | 0x3E | 0x85)
}

fn push(out: &mut Response, bytes: &[u8]) -> Result<(), Nrc> {
    out.extend_from_slice(bytes).map_err(|_| Nrc::ResponseTooLong)
}

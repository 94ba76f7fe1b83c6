//! UDS server core (ISO 14229-1:2020): sessions and their timing, the
//! request checks and negative responses every service shares, and the
//! services that need no more than that: DiagnosticSessionControl (0x10),
//! ECUReset (0x11), TesterPresent (0x3E), ReadDataByIdentifier (0x22) and
//! WriteDataByIdentifier (0x2E) over an [`Application`]'s data
//! identifiers. Sans-IO and bounded: a request in, its response written
//! into a fixed buffer; the S3 timeout checked at a time given. It rides
//! on [`crate::isotp`] (one message a request).
use heapless::Vec;

/// The response buffer: what one ISO-TP message of the ECU holds.
pub const RESPONSE_CAPACITY: usize = 512;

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
    /// 0x31: a parameter (a data identifier, a value) is out of range.
    RequestOutOfRange = 0x31,
    /// 0x33: the request needs the server unlocked (SecurityAccess).
    SecurityAccessDenied = 0x33,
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
/// identifiers, and a reset once the response has gone.
pub trait Application {
    /// Appends the value of `did` to `out`; `Err(RequestOutOfRange)` for a
    /// data identifier it does not have (or not in `session`).
    fn read_did(&mut self, did: u16, session: Session, out: &mut Response) -> Result<(), Nrc>;
    /// Writes `did` from `data`, checked as the controller checks it
    /// (`RequestOutOfRange` for a value it refuses, the old one kept).
    fn write_did(&mut self, did: u16, data: &[u8], session: Session, unlocked: bool) -> Result<(), Nrc>;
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

/// The server's state: the session and its S3 timer, and whether it is
/// unlocked (SecurityAccess, which #29 adds; locked until then).
pub struct Server {
    session: Session,
    last_request_ms: u32,
    unlocked: bool,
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
        Server { session: Session::Default, last_request_ms: 0, unlocked: false }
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
            0x22 => self.read_data(request, app, out),
            0x2E => self.write_data(request, app, out),
            0x3E => tester_present(request, out),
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

fn tester_present(req: &[u8], out: &mut Response) -> Result<Outcome, Nrc> {
    // 10.5.2: zeroSubFunction only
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
    matches!(sid, 0x10 | 0x11 | 0x3E)
}

fn push(out: &mut Response, bytes: &[u8]) -> Result<(), Nrc> {
    out.extend_from_slice(bytes).map_err(|_| Nrc::ResponseTooLong)
}

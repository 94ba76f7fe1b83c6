//! A UDS client (ISO 14229-1) for the ECU, over any transport that carries
//! a request and gives back its response: the in-process rig
//! ([`InProcess`], on the simulated clock) or any CAN device with
//! ISO-TP on the wall clock ([`CanTransport`]: SocketCAN for `hev diag
//! --can`). It decodes what the ECU answers with the ECU's own tables
//! (`hev_ecu::diag`, made from `dbc/diagnostics.toml`): DIDs by name with
//! their units, DTCs with their SAE J2012 codes, status bits, snapshot and
//! extended data.
use std::fmt;
use std::time::{Duration, Instant};

use embedded_can::nb::Can;
use embedded_can::{Error as _, Frame as _, Id, StandardId};
use hev_ecu::diag::{DIDS, DidSpec, DidType, DtcSpec, REQUEST_ID, RESPONSE_ID};
use hev_ecu::faults::status;
use hev_ecu::isotp::{self, Indication, IsoTp};

use crate::SimError;
use crate::closed_loop::Rig;
use crate::diag_tester::{DiagTester, TesterError};
use crate::driver_node::DriverInputs;

/// Why a request did not give what was asked.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The ECU refused it (a negative response).
    #[error("the ECU refused {service:#04x} with NRC {nrc:#04x} ({})", nrc_name(*nrc))]
    Negative {
        /// The service.
        service: u8,
        /// The negative response code.
        nrc: u8,
    },
    /// No response in time.
    #[error("no response to {service:#04x} within {ms} ms")]
    Timeout {
        /// The service.
        service: u8,
        /// How long it waited.
        ms: u64,
    },
    /// The transport failed.
    #[error("ISO-TP: {0:?}")]
    Transport(isotp::TpError),
    /// A response that is not the request's.
    #[error("the response {0:02X?} does not answer the request")]
    Unexpected(Vec<u8>),
    /// A DID or a value the user gave that the ECU's tables do not have.
    #[error("{0}")]
    Usage(String),
    /// The CAN device failed.
    #[error("CAN: {0}")]
    Bus(String),
    /// The in-process rig failed.
    #[error(transparent)]
    Sim(#[from] SimError),
}

impl From<TesterError> for ClientError {
    fn from(e: TesterError) -> Self {
        match e {
            TesterError::Sim(e) => ClientError::Sim(e),
            TesterError::Timeout { sid, ms } => ClientError::Timeout { service: sid, ms },
            TesterError::Transport(e) => ClientError::Transport(e),
            TesterError::Request(n) => ClientError::Usage(format!("a request of {n} bytes cannot be sent")),
        }
    }
}

/// ISO 14229-1's name of a negative response code (Annex A.1).
pub fn nrc_name(nrc: u8) -> &'static str {
    match nrc {
        0x10 => "generalReject",
        0x11 => "serviceNotSupported",
        0x12 => "subFunctionNotSupported",
        0x13 => "incorrectMessageLengthOrInvalidFormat",
        0x14 => "responseTooLong",
        0x22 => "conditionsNotCorrect",
        0x24 => "requestSequenceError",
        0x31 => "requestOutOfRange",
        0x33 => "securityAccessDenied",
        0x35 => "invalidKey",
        0x36 => "exceededNumberOfAttempts",
        0x37 => "requiredTimeDelayNotExpired",
        0x72 => "generalProgrammingFailure",
        0x78 => "requestCorrectlyReceived-ResponsePending",
        0x7E => "subFunctionNotSupportedInActiveSession",
        0x7F => "serviceNotSupportedInActiveSession",
        _ => "?",
    }
}

/// What carries a request to the ECU and its response back.
pub trait Transport {
    /// The response to `request` (a negative one too), within `timeout_ms`.
    fn exchange(&mut self, request: &[u8], timeout_ms: u64) -> Result<Vec<u8>, ClientError>;
}

/// The in-process rig with a tester on one of its ports; the DRIVER node
/// holds `driver` while requests run (None: the rig's inputs as they are).
pub struct InProcess<'a, E: Can<Frame = crate::bus::BusFrame> + hev_ecu::driver::CanController> {
    /// The rig.
    pub rig: &'a mut Rig<E>,
    /// The tester on it.
    pub tester: DiagTester,
    /// The DRIVER node's inputs meanwhile.
    pub driver: Option<DriverInputs>,
}

impl<E: Can<Frame = crate::bus::BusFrame> + hev_ecu::driver::CanController> Transport for InProcess<'_, E> {
    fn exchange(&mut self, request: &[u8], timeout_ms: u64) -> Result<Vec<u8>, ClientError> {
        Ok(self.tester.request(self.rig, request, self.driver.as_ref(), timeout_ms)?)
    }
}

/// ISO-TP on the wall clock over any CAN device (a SocketCAN socket): the
/// tester's end, requests on 0x7E0, responses from 0x7E8, asking for
/// `cfg`'s block size and STmin.
pub struct CanTransport<C: Can> {
    can: C,
    tp: IsoTp<{ isotp::MAX_MESSAGE }>,
    start: Instant,
}

impl<C: Can> CanTransport<C> {
    /// The tester's end on `can` (non-blocking receive).
    pub fn new(can: C, cfg: isotp::Config) -> Self {
        CanTransport { can, tp: IsoTp::new(cfg), start: Instant::now() }
    }

    fn now_us(&self) -> u64 {
        self.start.elapsed().as_micros() as u64
    }

    /// The CAN device back (a provisioning before a run hands it on).
    pub fn into_inner(self) -> C {
        self.can
    }
}

impl<C: Can> Transport for CanTransport<C> {
    fn exchange(&mut self, request: &[u8], timeout_ms: u64) -> Result<Vec<u8>, ClientError> {
        let service = request.first().copied().unwrap_or(0);
        self.tp.send(request).map_err(|_| ClientError::Usage(format!("a request of {} bytes", request.len())))?;
        let end = Instant::now() + Duration::from_millis(timeout_ms);
        let (Some(req_id), Some(resp_id)) = (StandardId::new(REQUEST_ID), StandardId::new(RESPONSE_ID)) else {
            return Err(ClientError::Usage("the diagnostic IDs are not 11-bit".into()));
        };
        while Instant::now() < end {
            let mut busy = false;
            while let Some(f) = self.tp.poll(self.now_us()) {
                let frame = C::Frame::new(req_id, &f).ok_or_else(|| ClientError::Bus("frame".into()))?;
                loop {
                    match self.can.transmit(&frame) {
                        Ok(_) => break,
                        Err(nb::Error::WouldBlock) => std::thread::sleep(Duration::from_micros(100)),
                        Err(nb::Error::Other(e)) => return Err(ClientError::Bus(format!("{:?}", e.kind()))),
                    }
                }
                busy = true;
            }
            loop {
                let f = match self.can.receive() {
                    Ok(f) => f,
                    Err(nb::Error::WouldBlock) => break,
                    // an overrun: the frames go on (the transport's SN tells a loss)
                    Err(nb::Error::Other(_)) => continue,
                };
                busy = true;
                if f.id() != Id::Standard(resp_id) {
                    continue;
                }
                match self.tp.on_frame(self.now_us(), f.data(), false) {
                    Some(Indication::Message) => {
                        let r = self.tp.message().to_vec();
                        // 0x78: responsePending, the answer still to come (P2* from now)
                        if r.len() == 3 && r.first() == Some(&0x7F) && r.get(2) == Some(&0x78) {
                            continue;
                        }
                        return Ok(r);
                    }
                    Some(Indication::RxFailed(e) | Indication::TxFailed(e)) => return Err(ClientError::Transport(e)),
                    None => {}
                }
            }
            if let Some(Indication::RxFailed(e) | Indication::TxFailed(e)) = self.tp.check_timeouts(self.now_us()) {
                return Err(ClientError::Transport(e));
            }
            if !busy {
                std::thread::sleep(Duration::from_micros(200));
            }
        }
        self.tp.cancel_send();
        Err(ClientError::Timeout { service, ms: timeout_ms })
    }
}

/// A DID's value, decoded.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// A number, with the DID's unit.
    Number(f64, &'static str),
    /// A name from the DID's value table (and its raw value).
    Named(&'static str, u64),
    /// A string (its padding stripped).
    Text(String),
    /// A record's bytes.
    Bytes(Vec<u8>),
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            // an f32's shortest form where the value is one (not 50.04999923706055)
            Value::Number(v, unit) => {
                let single = *v as f32;
                if f64::from(single) == *v {
                    write!(f, "{single}")?
                } else {
                    write!(f, "{v}")?
                }
                if unit.is_empty() { Ok(()) } else { write!(f, " {unit}") }
            }
            Value::Named(n, raw) => write!(f, "{n} ({raw})"),
            Value::Text(s) => write!(f, "{s:?}"),
            Value::Bytes(b) => {
                write!(f, "{} bytes:", b.len())?;
                for x in b.iter().take(32) {
                    write!(f, " {x:02X}")?;
                }
                if b.len() > 32 { write!(f, " …") } else { Ok(()) }
            }
        }
    }
}

/// The DID of a name (case-insensitive) or a number (0x…).
pub fn did_by_name(name: &str) -> Result<&'static DidSpec, ClientError> {
    let by_id = name
        .strip_prefix("0x")
        .or_else(|| name.strip_prefix("0X"))
        .and_then(|h| u16::from_str_radix(h, 16).ok())
        .and_then(DidSpec::by_id);
    by_id.or_else(|| DidSpec::by_name(name)).ok_or_else(|| {
        let names: Vec<&str> = DIDS.iter().map(|d| d.name).collect();
        ClientError::Usage(format!("no data identifier {name:?}; the ECU's are: {}", names.join(", ")))
    })
}

/// A DID's value from its bytes.
pub fn decode(d: &DidSpec, b: &[u8]) -> Value {
    let be4 = |b: &[u8]| b.get(..4).and_then(|x| <[u8; 4]>::try_from(x).ok()).unwrap_or([0; 4]);
    let raw: Option<u64> = match d.ty {
        DidType::U8 => b.first().map(|&x| u64::from(x)),
        DidType::U16 => b.get(..2).map(|x| u64::from(u16::from_be_bytes([x[0], x[1]]))),
        DidType::U32 => Some(u64::from(u32::from_be_bytes(be4(b)))),
        DidType::F32 => return Value::Number(f64::from(f32::from_be_bytes(be4(b))), d.unit),
        DidType::Ascii => return Value::Text(String::from_utf8_lossy(b).trim_end().to_string()),
        DidType::Bytes => return Value::Bytes(b.to_vec()),
    };
    let raw = raw.unwrap_or(0);
    match d.values.get(raw as usize) {
        Some(name) => Value::Named(name, raw),
        None => Value::Number(raw as f64, d.unit),
    }
}

/// A DID's bytes from what a user typed: a number, a value's name, a string.
pub fn encode(d: &DidSpec, text: &str) -> Result<Vec<u8>, ClientError> {
    let bad = |why: &str| ClientError::Usage(format!("{}: {text:?} {why}", d.name));
    if let Some(i) = d.values.iter().position(|v| v.eq_ignore_ascii_case(text)) {
        return Ok(vec![i as u8]);
    }
    let int = |max: u64| -> Result<u64, ClientError> {
        let v: u64 = text.parse().map_err(|_| bad("is not a whole number"))?;
        if v > max { Err(bad("is too large")) } else { Ok(v) }
    };
    Ok(match d.ty {
        DidType::U8 => vec![int(0xFF)? as u8],
        DidType::U16 => (int(0xFFFF)? as u16).to_be_bytes().to_vec(),
        DidType::U32 => (int(0xFFFF_FFFF)? as u32).to_be_bytes().to_vec(),
        DidType::F32 => {
            let v: f32 = text.parse().map_err(|_| bad("is not a number"))?;
            if !v.is_finite() {
                return Err(bad("is not finite"));
            }
            v.to_be_bytes().to_vec()
        }
        DidType::Ascii => {
            if text.len() > d.len as usize || !text.is_ascii() {
                return Err(bad(&format!("is not ASCII of at most {} characters", d.len)));
            }
            let mut v = text.as_bytes().to_vec();
            v.resize(d.len as usize, b' ');
            v
        }
        DidType::Bytes => return Err(bad("is a record: not written")),
    })
}

/// One DTC as 0x19 reports it.
#[derive(Clone, Debug, PartialEq)]
pub struct DtcReport {
    /// Its three bytes.
    pub number: u32,
    /// The ECU's description of it.
    pub spec: Option<&'static DtcSpec>,
    /// Its status byte.
    pub status: u8,
    /// The freeze frame (snapshot record 1), DID by DID.
    pub snapshot: Vec<(&'static DidSpec, Value)>,
    /// Extended data record 1: occurrences, aging counter, aging threshold,
    /// last occurrence (ECU ms), the CAN ID behind it.
    pub extended: Option<(u16, u8, u8, u32, u16)>,
}

impl DtcReport {
    /// The J2012 code with its failure type byte, e.g. "U0100-87".
    pub fn code(&self) -> String {
        let letter = ['P', 'C', 'B', 'U'][(self.number >> 22) as usize & 3];
        format!("{letter}{:04X}-{:02X}", (self.number >> 8) & 0x3FFF, self.number & 0xFF)
    }
}

/// The names of the status bits set (ISO 14229-1, D.2).
pub fn status_names(s: u8) -> Vec<&'static str> {
    [
        (status::TEST_FAILED, "testFailed"),
        (status::TEST_FAILED_THIS_OPERATION_CYCLE, "testFailedThisOperationCycle"),
        (status::PENDING, "pendingDTC"),
        (status::CONFIRMED, "confirmedDTC"),
        (status::TEST_NOT_COMPLETED_SINCE_LAST_CLEAR, "testNotCompletedSinceLastClear"),
        (status::TEST_FAILED_SINCE_LAST_CLEAR, "testFailedSinceLastClear"),
        (status::TEST_NOT_COMPLETED_THIS_OPERATION_CYCLE, "testNotCompletedThisOperationCycle"),
        (status::WARNING_INDICATOR_REQUESTED, "warningIndicatorRequested"),
    ]
    .into_iter()
    .filter(|(b, _)| s & b != 0)
    .map(|(_, n)| n)
    .collect()
}

/// The client.
pub struct Client<T: Transport> {
    /// What carries its requests.
    pub transport: T,
    /// How long it waits for a response (P2*server_max, 5000 ms, by default).
    pub timeout_ms: u64,
}

impl<T: Transport> Client<T> {
    /// A client over `transport`.
    pub fn new(transport: T) -> Self {
        Client { transport, timeout_ms: u64::from(hev_ecu::uds::P2_STAR_SERVER_MAX_MS) }
    }

    /// Any request; its positive response, or the NRC as an error.
    pub fn request(&mut self, req: &[u8]) -> Result<Vec<u8>, ClientError> {
        let service = req.first().copied().unwrap_or(0);
        let r = self.transport.exchange(req, self.timeout_ms)?;
        match r.as_slice() {
            [0x7F, s, nrc] if *s == service => Err(ClientError::Negative { service, nrc: *nrc }),
            [first, ..] if *first == service.wrapping_add(0x40) => Ok(r),
            _ => Err(ClientError::Unexpected(r)),
        }
    }

    /// 0x10: the default (false) or the extended (true) session.
    pub fn session(&mut self, extended: bool) -> Result<(), ClientError> {
        self.request(&[0x10, if extended { 0x03 } else { 0x01 }]).map(|_| ())
    }

    /// The extended session, then 0x27 level 1 with the bench key.
    pub fn unlock(&mut self) -> Result<(), ClientError> {
        self.session(true)?;
        let r = self.request(&[0x27, 0x01])?;
        let seed = r.get(2..6).and_then(|s| <[u8; 4]>::try_from(s).ok()).ok_or(ClientError::Unexpected(r.clone()))?;
        let key = hev_ecu::uds::bench_key(u32::from_be_bytes(seed)).to_be_bytes();
        self.request(&[0x27, 0x02, key[0], key[1], key[2], key[3]]).map(|_| ())
    }

    /// 0x22 of several DIDs; each value decoded.
    pub fn read(&mut self, dids: &[&'static DidSpec]) -> Result<Vec<(&'static DidSpec, Value)>, ClientError> {
        let mut req = vec![0x22];
        for d in dids {
            req.extend_from_slice(&d.id.to_be_bytes());
        }
        let r = self.request(&req)?;
        let mut rest = r.get(1..).unwrap_or(&[]);
        let mut out = Vec::new();
        while rest.len() >= 2 {
            let id = u16::from_be_bytes([rest[0], rest[1]]);
            let d = DidSpec::by_id(id).ok_or_else(|| ClientError::Unexpected(r.clone()))?;
            let n = d.len as usize;
            let bytes = rest.get(2..2 + n).ok_or_else(|| ClientError::Unexpected(r.clone()))?;
            out.push((d, decode(d, bytes)));
            rest = &rest[2 + n..];
        }
        Ok(out)
    }

    /// 0x2E.
    pub fn write(&mut self, d: &DidSpec, bytes: &[u8]) -> Result<(), ClientError> {
        let mut req = vec![0x2E];
        req.extend_from_slice(&d.id.to_be_bytes());
        req.extend_from_slice(bytes);
        self.request(&req).map(|_| ())
    }

    /// The DTCs whose status has a bit of `mask` (0x19 0x02), each with its
    /// snapshot (0x19 0x04) and extended data (0x19 0x06).
    pub fn dtcs(&mut self, mask: u8) -> Result<Vec<DtcReport>, ClientError> {
        let r = self.request(&[0x19, 0x02, mask])?;
        let mut out = Vec::new();
        for e in r.get(3..).unwrap_or(&[]).chunks_exact(4) {
            let number = u32::from(e[0]) << 16 | u32::from(e[1]) << 8 | u32::from(e[2]);
            let dtc = [e[0], e[1], e[2]];
            let mut rep = DtcReport {
                number,
                spec: DtcSpec::by_number(number),
                status: e[3],
                snapshot: Vec::new(),
                extended: None,
            };
            let s = self.request(&[0x19, 0x04, dtc[0], dtc[1], dtc[2], 0x01])?;
            // 0x59 0x04 DTC(3) status, then record 1: its number, the DID count, DID + data each
            if let Some(&count) = s.get(7) {
                let mut rest = s.get(8..).unwrap_or(&[]);
                for _ in 0..count {
                    let Some(id) = rest.get(..2).map(|x| u16::from_be_bytes([x[0], x[1]])) else { break };
                    let Some(d) = DidSpec::by_id(id) else { break };
                    let Some(bytes) = rest.get(2..2 + d.len as usize) else { break };
                    rep.snapshot.push((d, decode(d, bytes)));
                    rest = &rest[2 + d.len as usize..];
                }
            }
            let x = self.request(&[0x19, 0x06, dtc[0], dtc[1], dtc[2], 0x01])?;
            if let Some(b) = x.get(7..17) {
                rep.extended = Some((
                    u16::from_be_bytes([b[0], b[1]]),
                    b[2],
                    b[3],
                    u32::from_be_bytes([b[4], b[5], b[6], b[7]]),
                    u16::from_be_bytes([b[8], b[9]]),
                ));
            }
            out.push(rep);
        }
        Ok(out)
    }

    /// 0x14, all groups.
    pub fn clear(&mut self) -> Result<(), ClientError> {
        self.request(&[0x14, 0xFF, 0xFF, 0xFF]).map(|_| ())
    }

    /// SecOC's keys into the ECU (RoutineControl 0x31 0x01, RID
    /// [`hev_ecu::diag::ROUTINE_SECOC_PROVISION`]): the extended session,
    /// unlocked with the bench key, the three keys as the routine's option
    /// record; then the default session again. Returns the trip the ECU's
    /// freshness master moved to (it sends under it once it is stored).
    pub fn provision_secoc(&mut self, keys: &hev_protocol::secured::RigKeys) -> Result<u16, ClientError> {
        self.unlock()?;
        let rid = hev_ecu::diag::ROUTINE_SECOC_PROVISION.to_be_bytes();
        let mut req = vec![0x31, 0x01, rid[0], rid[1]];
        for k in [keys.driver, keys.ecu, keys.plant] {
            req.extend_from_slice(&k);
        }
        let r = self.request(&req)?;
        let trip = match r.as_slice() {
            [0x71, 0x01, a, b, 1, hi, lo] if [*a, *b] == rid => u16::from_be_bytes([*hi, *lo]),
            _ => return Err(ClientError::Unexpected(r)),
        };
        self.session(false)?;
        Ok(trip)
    }

    /// 0x11: hard (true) or soft.
    pub fn reset(&mut self, hard: bool) -> Result<(), ClientError> {
        self.request(&[0x11, if hard { 0x01 } else { 0x03 }]).map(|_| ())
    }
}

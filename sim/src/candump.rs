//! can-utils' candump log format: `(1700000000.000000) vcan0 123#0011223344556677`.
use std::fmt::Write as _;

/// One frame of a log line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LogFrame {
    /// Seconds since the epoch (or since the start of the run).
    pub time_us: u64,
    /// Interface name.
    pub channel: String,
    /// CAN ID.
    pub id: u32,
    /// 29-bit ID (written with 8 hex digits).
    pub extended: bool,
    /// Payload.
    pub data: Vec<u8>,
}

/// Formats a frame as a candump log line (no newline).
pub fn format_line(time_us: u64, channel: &str, id: u32, extended: bool, data: &[u8]) -> String {
    let mut s = String::with_capacity(48);
    let _ = write!(s, "({}.{:06}) {} ", time_us / 1_000_000, time_us % 1_000_000, channel);
    if extended {
        let _ = write!(s, "{id:08X}#");
    } else {
        let _ = write!(s, "{id:03X}#");
    }
    for b in data {
        let _ = write!(s, "{b:02X}");
    }
    s
}

/// A trace being written: every frame a candump line on `out`, naming
/// `channel`, each stamped at its time or 1 µs after the line before,
/// whichever is later (distinct stamps in send order, as a replay needs).
/// The one place a trace is written: the closed loop (simulated time), the
/// plant host (simulated or wall time) and the console (wall time).
pub struct Capture<W: std::io::Write> {
    out: W,
    channel: String,
    last_us: Option<u64>,
}

impl<W: std::io::Write> Capture<W> {
    /// A trace on `out` naming `channel`.
    pub fn new(out: W, channel: &str) -> Self {
        Capture { out, channel: channel.to_string(), last_us: None }
    }

    /// The stamp of a frame at `time_us` (µs since the epoch).
    pub fn stamp(&mut self, time_us: u64) -> u64 {
        let t = time_us.max(self.last_us.map_or(0, |l| l + 1));
        self.last_us = Some(t);
        t
    }

    /// Writes a frame at `time_us`.
    pub fn frame(&mut self, time_us: u64, id: u32, extended: bool, data: &[u8]) -> std::io::Result<()> {
        let t = self.stamp(time_us);
        writeln!(self.out, "{}", format_line(t, &self.channel, id, extended, data))
    }

    /// Writes any `embedded_can` frame at `time_us`.
    pub fn embedded<F: embedded_can::Frame>(&mut self, time_us: u64, f: &F) -> std::io::Result<()> {
        self.frame(time_us, hev_protocol::id_raw(f.id()), f.is_extended(), f.data())
    }

    /// The channel the lines name.
    pub fn set_channel(&mut self, channel: &str) {
        self.channel = channel.to_string();
    }

    /// Flushes the lines.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }

    /// The writer.
    pub fn into_inner(self) -> W {
        self.out
    }
}

/// Why a line is not a candump log frame; each says what is wrong.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum LineError {
    /// It does not start with `(`.
    #[error("expected '(' and a timestamp")]
    NoTimestamp,
    /// The timestamp's `)` is missing.
    #[error("timestamp not closed with ')'")]
    TimestampNotClosed,
    /// The timestamp has no `.`.
    #[error("timestamp has no '.'")]
    TimestampNoDot,
    /// The seconds are not a number.
    #[error("bad seconds {0:?}")]
    Seconds(String),
    /// The microseconds are not six digits.
    #[error("microseconds {0:?} are not 6 digits")]
    MicrosecondsLength(String),
    /// The microseconds are not a number.
    #[error("bad microseconds {0:?}")]
    Microseconds(String),
    /// The timestamp does not fit 64 bits of µs.
    #[error("timestamp too large")]
    TimestampTooLarge,
    /// No interface name.
    #[error("no interface name")]
    NoInterface,
    /// No `ID#DATA`.
    #[error("no ID#DATA")]
    NoFrame,
    /// `ID#DATA` without the `#`.
    #[error("{0:?} has no '#'")]
    NoHash(String),
    /// An ID of neither 3 nor 8 hex digits.
    #[error("ID {id:?} has {digits} hex digits (3 for 11-bit, 8 for 29-bit)")]
    IdLength {
        /// The ID as written.
        id: String,
        /// Its length.
        digits: usize,
    },
    /// The ID is not hex.
    #[error("ID {0:?} is not hex")]
    IdNotHex(String),
    /// The ID is above 0x7FF (11-bit) or 0x1FFFFFFF (29-bit).
    #[error("ID {0} out of range")]
    IdOutOfRange(String),
    /// A remote frame.
    #[error("remote frames carry no data")]
    Remote,
    /// A CAN FD frame (`ID##`).
    #[error("CAN FD frames are not used on this bus")]
    Fd,
    /// The data are not hex.
    #[error("data {0:?} is not hex")]
    DataNotHex(String),
    /// The data are not 0 to 8 whole bytes.
    #[error("data {0:?} is not 0..8 whole bytes")]
    DataLength(String),
    /// Something after the frame that is not a candump flag.
    #[error("unexpected text after the frame")]
    TrailingText,
}

/// Parses a candump log line; the error says what is wrong.
pub fn parse_line(line: &str) -> Result<LogFrame, LineError> {
    use LineError as E;
    let line = line.trim();
    let rest = line.strip_prefix('(').ok_or(E::NoTimestamp)?;
    let (ts, rest) = rest.split_once(')').ok_or(E::TimestampNotClosed)?;
    let (sec, usec) = ts.split_once('.').ok_or(E::TimestampNoDot)?;
    let sec: u64 = sec.parse().map_err(|_| E::Seconds(sec.into()))?;
    if usec.len() != 6 {
        return Err(E::MicrosecondsLength(usec.into()));
    }
    let usec: u64 = usec.parse().map_err(|_| E::Microseconds(usec.into()))?;
    let mut parts = rest.split_whitespace();
    let channel = parts.next().ok_or(E::NoInterface)?.to_string();
    let frame = parts.next().ok_or(E::NoFrame)?;
    let (id_s, data_s) = frame.split_once('#').ok_or_else(|| E::NoHash(frame.into()))?;
    let extended = match id_s.len() {
        3 => false,
        8 => true,
        digits => return Err(E::IdLength { id: id_s.into(), digits }),
    };
    if !id_s.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(E::IdNotHex(id_s.into()));
    }
    let id = u32::from_str_radix(id_s, 16).map_err(|_| E::IdNotHex(id_s.into()))?;
    if (!extended && id > 0x7FF) || id > 0x1FFF_FFFF {
        return Err(E::IdOutOfRange(id_s.into()));
    }
    if data_s.starts_with('R') {
        return Err(E::Remote);
    }
    if data_s.starts_with('#') {
        return Err(E::Fd);
    }
    if !data_s.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(E::DataNotHex(data_s.into()));
    }
    if data_s.len() % 2 != 0 || data_s.len() > 16 {
        return Err(E::DataLength(data_s.into()));
    }
    let data = (0..data_s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&data_s[i..i + 2], 16).map_err(|_| E::DataNotHex(data_s.into())))
        .collect::<Result<Vec<u8>, _>>()?;
    if parts.next().is_some_and(|x| !x.is_empty() && !x.starts_with('T') && !x.starts_with('R')) {
        return Err(E::TrailingText);
    }
    let time_us = sec.checked_mul(1_000_000).and_then(|t| t.checked_add(usec)).ok_or(E::TimestampTooLarge)?;
    Ok(LogFrame { time_us, channel, id, extended, data })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_capture_stamps_in_send_order_at_least_1_us_apart() {
        let mut c = Capture::new(Vec::new(), "vcan0");
        // three frames of one tick, then the next tick's, then a clock that went back
        for t in [10_000_000, 10_000_000, 10_000_000, 10_010_000, 10_005_000] {
            c.frame(t, 0x123, false, &[0xAB]).unwrap();
        }
        c.set_channel("can0");
        c.frame(0, 0x1ABCDE, true, &[]).unwrap();
        let text = String::from_utf8(c.into_inner()).unwrap();
        let stamps: Vec<&str> = text.lines().map(|l| &l[1..l.find(')').unwrap()]).collect();
        assert_eq!(stamps, ["10.000000", "10.000001", "10.000002", "10.010000", "10.010001", "10.010002"]);
        assert!(text.ends_with("(10.010002) can0 001ABCDE#\n"), "{text}");
    }

    #[test]
    fn round_trip() {
        let l = format_line(1_700_000_000_123_456, "vcan0", 0x123, false, &[0, 0x11, 0xAB]);
        assert_eq!(l, "(1700000000.123456) vcan0 123#0011AB");
        let f = parse_line(&l).unwrap();
        assert_eq!((f.id, f.extended, f.data), (0x123, false, vec![0, 0x11, 0xAB]));
        assert!(parse_line("(1.000000) vcan0 12345678#").unwrap().extended);
    }

    #[test]
    fn errors_name_the_problem() {
        for (l, want) in [
            ("1.0 vcan0 123#00", "expected '('"),
            ("(1.0) vcan0 123#00", "6 digits"),
            ("(1.000000) vcan0 1234#00", "hex digits"),
            ("(1.000000) vcan0 123#0", "whole bytes"),
            ("(1.000000) vcan0 123#zz", "not hex"),
            ("(1.000000) vcan0", "no ID#DATA"),
            ("(1.000000) vcan0 FFF#", "out of range"),
            ("(1.000000) vcan0 123#0\u{e9}0", "not hex"),
            ("(1.000000) vcan0 1\u{e9}#00", "not hex"),
            ("(1.000000) vcan0 +12#00", "not hex"),
            ("(99999999999999999.000000) vcan0 123#00", "too large"),
        ] {
            let e = parse_line(l).unwrap_err().to_string();
            assert!(e.contains(want), "{l}: {e}");
        }
    }
}

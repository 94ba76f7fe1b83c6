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

/// Formats any `embedded_can` frame as a candump log line (no newline).
pub fn format_frame<F: embedded_can::Frame>(time_us: u64, channel: &str, f: &F) -> String {
    format_line(time_us, channel, hev_protocol::id_raw(f.id()), f.is_extended(), f.data())
}

/// Parses a candump log line; the error says what is wrong.
pub fn parse_line(line: &str) -> Result<LogFrame, String> {
    let line = line.trim();
    let rest = line.strip_prefix('(').ok_or("expected '(' and a timestamp")?;
    let (ts, rest) = rest.split_once(')').ok_or("timestamp not closed with ')'")?;
    let (sec, usec) = ts.split_once('.').ok_or("timestamp has no '.'")?;
    let sec: u64 = sec.parse().map_err(|_| format!("bad seconds {sec:?}"))?;
    if usec.len() != 6 {
        return Err(format!("microseconds {usec:?} are not 6 digits"));
    }
    let usec: u64 = usec.parse().map_err(|_| format!("bad microseconds {usec:?}"))?;
    let mut parts = rest.split_whitespace();
    let channel = parts.next().ok_or("no interface name")?.to_string();
    let frame = parts.next().ok_or("no ID#DATA")?;
    let (id_s, data_s) = frame.split_once('#').ok_or_else(|| format!("{frame:?} has no '#'"))?;
    let extended = match id_s.len() {
        3 => false,
        8 => true,
        n => return Err(format!("ID {id_s:?} has {n} hex digits (3 for 11-bit, 8 for 29-bit)")),
    };
    if !id_s.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(format!("ID {id_s:?} is not hex"));
    }
    let id = u32::from_str_radix(id_s, 16).map_err(|_| format!("ID {id_s:?} is not hex"))?;
    if (!extended && id > 0x7FF) || id > 0x1FFF_FFFF {
        return Err(format!("ID {id_s} out of range"));
    }
    if data_s.starts_with('R') {
        return Err("remote frames carry no data".into());
    }
    if data_s.starts_with('#') {
        return Err("CAN FD frames are not used on this bus".into());
    }
    if !data_s.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(format!("data {data_s:?} is not hex"));
    }
    if data_s.len() % 2 != 0 || data_s.len() > 16 {
        return Err(format!("data {data_s:?} is not 0..8 whole bytes"));
    }
    let data = (0..data_s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&data_s[i..i + 2], 16).map_err(|_| format!("data {data_s:?} is not hex")))
        .collect::<Result<Vec<u8>, String>>()?;
    if parts.next().is_some_and(|x| !x.is_empty() && !x.starts_with('T') && !x.starts_with('R')) {
        return Err("unexpected text after the frame".into());
    }
    let time_us = sec.checked_mul(1_000_000).and_then(|t| t.checked_add(usec)).ok_or("timestamp too large")?;
    Ok(LogFrame { time_us, channel, id, extended, data })
}

#[cfg(test)]
mod tests {
    use super::*;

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
            let e = parse_line(l).unwrap_err();
            assert!(e.contains(want), "{l}: {e}");
        }
    }
}

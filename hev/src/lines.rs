//! `hev decode` and `hev encode`: candump lines ↔ the DBC's signals, one
//! line at a time, every bad line reported with its number and counted.
use std::collections::HashMap;
use std::fs::File;
use std::io::{self, BufRead, BufWriter, Write};
use std::path::Path;

use hev_protocol::{DecodeError, Message, e2e};
use hev_sim::candump;
use hev_sim::trace::{Decoded, FrameError, TraceDecoder, Value};

use crate::CliError;

/// Runs `each` on every non-empty line of `input`; a line that is not
/// UTF-8 or that `each` refuses is counted, and the refusal (which names
/// the line) written to `out`. Returns the count of refused lines.
fn for_each_line(
    input: Box<dyn BufRead + '_>,
    out: &mut dyn Write,
    mut each: impl FnMut(usize, &str, &mut dyn Write) -> Result<(), String>,
) -> u64 {
    let mut bad = 0;
    for (i, line) in input.lines().enumerate() {
        let n = i + 1;
        let result = match &line {
            Ok(l) if l.trim().is_empty() => continue,
            Ok(l) => each(n, l, out),
            Err(_) => Err(format!("line {n}: not UTF-8")),
        };
        if let Err(e) = result {
            bad += 1;
            let _ = writeln!(out, "{e}");
        }
    }
    bad
}

fn open_input(file: Option<&Path>) -> Result<Box<dyn BufRead>, CliError> {
    Ok(match file {
        Some(p) => Box::new(io::BufReader::new(
            File::open(p).map_err(|source| CliError::Input { path: p.to_path_buf(), source })?,
        )),
        None => Box::new(io::stdin().lock()),
    })
}

/// Decodes candump lines with the DBC: one frame a line, E2E and range
/// failures flagged; exits with an error counting the lines not decoded.
pub fn decode(file: Option<&Path>, json: bool) -> Result<(), CliError> {
    let input = open_input(file)?;
    let stdout = io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    let mut decoder = TraceDecoder::new();
    let bad = for_each_line(input, &mut out, |n, line, out| {
        let f = candump::parse_line(line).map_err(|e| {
            if json {
                serde_json::json!({"line": n, "error": e.to_string()}).to_string()
            } else {
                format!("line {n}: {e}: {line}")
            }
        })?;
        let t = f.time_us as f64 / 1e6;
        let d = decoder.decode(f.id, f.extended, &f.data).map_err(|e| {
            let e = match e {
                FrameError::Extended(id) => DecodeError::ExtendedId(id).to_string(),
                FrameError::Decode { why, .. } => why.to_string(),
            };
            if json {
                serde_json::json!({"t": t, "id": f.id, "error": e}).to_string()
            } else {
                format!("{t:.6} {:03X} {e}", f.id)
            }
        })?;
        let line = if json { json_line(&d, t) } else { text_line(&d, t) };
        let _ = writeln!(out, "{line}");
        Ok(())
    });
    let _ = out.flush();
    if bad > 0 {
        return Err(CliError::Lines { count: bad, what: "decoded" });
    }
    Ok(())
}

fn json_line(d: &Decoded, t: f64) -> String {
    let spec = d.spec();
    let mut sig = serde_json::Map::new();
    for (s, v) in d.signals() {
        let v = match v {
            Value::Choice(name) => serde_json::Value::String(name.to_string()),
            Value::Physical(x) => serde_json::json!(x),
        };
        sig.insert(s.name.to_string(), v);
    }
    let mut o = serde_json::json!({"t": t, "id": spec.id, "name": spec.name, "signals": sig});
    if let Some(Err(e)) = &d.e2e {
        o["e2e_error"] = serde_json::json!(e.to_string());
    }
    let range_bad: Vec<&str> = d.out_of_range().map(|s| s.name).collect();
    if !range_bad.is_empty() {
        o["range_error"] = serde_json::json!(range_bad);
    }
    o.to_string()
}

fn text_line(d: &Decoded, t: f64) -> String {
    let spec = d.spec();
    let mut line = format!("{t:.6} {:03X} {}", spec.id, spec.name);
    for (s, v) in d.signals() {
        match v {
            Value::Choice(name) => line.push_str(&format!(" {}={name}", s.name)),
            Value::Physical(x) => line.push_str(&format!(" {}={x}{}", s.name, s.unit)),
        }
    }
    if let Some(Err(e)) = &d.e2e {
        line.push_str(&format!(" [E2E: {e}]"));
    }
    let range_bad: Vec<&str> = d.out_of_range().map(|s| s.name).collect();
    if !range_bad.is_empty() {
        line.push_str(&format!(" [out of range: {}]", range_bad.join(",")));
    }
    line
}

/// Why a JSON line is not a frame of the DBC.
#[derive(Debug, thiserror::Error)]
enum EncodeError {
    #[error("no \"name\"")]
    NoName,
    #[error("no message {0:?} in the DBC")]
    NoMessage(String),
    #[error("no \"signals\" object")]
    NoSignals,
    #[error("{message} has no signal {signal:?}")]
    NoSignal { message: &'static str, signal: String },
    #[error("{message}.{signal}: no value {choice:?} in its value table")]
    NoChoice { message: &'static str, signal: String, choice: String },
    #[error("{message}.{signal}: not a number")]
    NotANumber { message: &'static str, signal: String },
    #[error("{message}.{signal}: {value} is neither a number nor a value name")]
    NotAValue { message: &'static str, signal: String, value: String },
    #[error("{0}")]
    Range(String),
}

fn encode_one(v: &serde_json::Value) -> Result<(u16, [u8; 8]), EncodeError> {
    let name = v.get("name").and_then(|n| n.as_str()).ok_or(EncodeError::NoName)?;
    let spec = hev_protocol::MESSAGES
        .iter()
        .find(|m| m.name == name)
        .ok_or_else(|| EncodeError::NoMessage(name.to_string()))?;
    let message = spec.name;
    let signals = v.get("signals").and_then(|s| s.as_object()).ok_or(EncodeError::NoSignals)?;
    let mut data = [0u8; 8];
    for (sig_name, value) in signals {
        let signal = || sig_name.to_string();
        let sig = spec.signal(sig_name).ok_or_else(|| EncodeError::NoSignal { message, signal: signal() })?;
        match value {
            serde_json::Value::String(choice) => {
                let raw = sig
                    .choices
                    .iter()
                    .find(|(_, n)| n == choice)
                    .map(|(r, _)| *r)
                    .ok_or_else(|| EncodeError::NoChoice { message, signal: signal(), choice: choice.clone() })?;
                sig.set_raw_checked(&mut data, raw).map_err(|e| EncodeError::Range(e.to_string()))?;
            }
            serde_json::Value::Number(n) => {
                let x = n.as_f64().ok_or_else(|| EncodeError::NotANumber { message, signal: signal() })?;
                sig.set_physical(&mut data, x).map_err(|e| EncodeError::Range(e.to_string()))?;
            }
            other => return Err(EncodeError::NotAValue { message, signal: signal(), value: other.to_string() }),
        }
    }
    Ok((spec.id, data))
}

/// Encodes JSON lines into candump lines with the DBC's range checks;
/// with `e2e`, fills each frame's alive counter and CRC from its message's
/// `E2EDataId`, one counter sequence per message across the input (so the
/// frames pass the ECU's E2E check in order). Exits with an error counting
/// the lines refused.
pub fn encode(e2e: bool) -> Result<(), CliError> {
    let stdout = io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    let mut senders: HashMap<u16, e2e::E2eSender> = HashMap::new();
    let bad = for_each_line(Box::new(io::stdin().lock()), &mut out, |n, line, out| {
        let v = serde_json::from_str::<serde_json::Value>(line).map_err(|e| format!("line {n}: {e}"))?;
        let (id, mut data) = encode_one(&v).map_err(|e| format!("line {n}: {e}"))?;
        if e2e {
            let mut m = Message::decode_standard(id, &data).map_err(|e| format!("line {n}: {e}"))?;
            m.protect(senders.entry(id).or_default());
            data = *m.as_bytes();
        }
        let _ = writeln!(out, "{}", candump::format_line(0, "vcan0", id as u32, false, &data));
        Ok(())
    });
    let _ = out.flush();
    if bad > 0 {
        return Err(CliError::Lines { count: bad, what: "encoded" });
    }
    Ok(())
}

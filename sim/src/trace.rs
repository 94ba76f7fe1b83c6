//! One trace pipeline for every reader of the bus: a frame (from a candump
//! line or a live bus) decoded with the DBC, E2E-checked by one receiver
//! per message, range-checked, its signals named and scaled
//! ([`TraceDecoder`]); and the timing figures of a message's frames
//! ([`Timing`]). `hev decode`, `hev report --from`, `hevrig.decode` and
//! the console read the bus through these.
use std::collections::HashMap;

use hev_protocol::e2e::{E2eError, E2eReceiver};
use hev_protocol::{DecodeError, Message, MessageSpec, SignalSpec};

/// The largest counter jump a reader of a trace accepts (AUTOSAR E2E
/// MaxDeltaCounter): a trace may have lost a frame or two.
pub const TRACE_MAX_DELTA: u8 = 3;

/// Why a frame is not a message of the DBC.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// A 29-bit ID: the DBC has none.
    #[error("extended ID {0:08X}: not in the DBC")]
    Extended(u32),
    /// An ID the DBC does not define, or a wrong length.
    #[error("{id:03X}: {why}")]
    Decode {
        /// The ID.
        id: u32,
        /// Why (the protocol crate is no_std: not a `source`).
        why: DecodeError,
    },
}

/// A frame of the DBC, checked.
#[derive(Clone, Copy, Debug)]
pub struct Decoded {
    /// The message.
    pub msg: Message,
    /// Its E2E check (None: the message carries no E2E).
    pub e2e: Option<Result<(), E2eError>>,
}

/// A signal's value: its value table's name, or its physical value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    /// A value-table entry.
    Choice(&'static str),
    /// Scaled, in the signal's unit.
    Physical(f64),
}

impl Decoded {
    /// The message's entry in the DBC.
    pub fn spec(&self) -> &'static MessageSpec {
        self.msg.spec()
    }

    /// Whether it failed its E2E check.
    pub fn e2e_failed(&self) -> bool {
        matches!(self.e2e, Some(Err(_)))
    }

    /// The signals outside their DBC range.
    pub fn out_of_range(&self) -> impl Iterator<Item = &'static SignalSpec> + '_ {
        self.spec().range_violations(self.msg.as_bytes())
    }

    /// Each signal with its value.
    pub fn signals(&self) -> impl Iterator<Item = (&'static SignalSpec, Value)> + '_ {
        let bytes = self.msg.as_bytes();
        self.spec().signals.iter().map(move |s| {
            let v = match s.choice(s.get_raw(bytes)) {
                Some(name) => Value::Choice(name),
                None => Value::Physical(s.get_physical(bytes)),
            };
            (s, v)
        })
    }
}

/// Decodes frames in the order they were on the bus, with one E2E
/// receiver per message (each message's counter runs on its own).
#[derive(Default)]
pub struct TraceDecoder {
    receivers: HashMap<u16, E2eReceiver>,
}

impl TraceDecoder {
    /// A decoder that has seen nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// The next frame.
    pub fn decode(&mut self, id: u32, extended: bool, data: &[u8]) -> Result<Decoded, FrameError> {
        if extended {
            return Err(FrameError::Extended(id));
        }
        let msg = Message::decode_standard(id as u16, data).map_err(|why| FrameError::Decode { id, why })?;
        let spec = msg.spec();
        let e2e = spec.e2e.map(|c| {
            let rx = self.receivers.entry(spec.id).or_insert_with(|| E2eReceiver::new(TRACE_MAX_DELTA));
            rx.check(c.data_id, msg.as_bytes()).map(|_| ())
        });
        Ok(Decoded { msg, e2e })
    }
}

/// The timing of one message's frames.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timing {
    /// Mean period between frames, ms.
    pub mean_period_ms: f64,
    /// Standard deviation of the period (population), ms.
    pub jitter_ms: f64,
    /// Longest gap, ms.
    pub max_gap_ms: f64,
}

impl Timing {
    /// From the frames' times in order, s (zeros for fewer than two).
    pub fn of(times_s: &[f64]) -> Timing {
        let gaps: Vec<f64> = times_s.windows(2).map(|w| 1000.0 * (w[1] - w[0])).collect();
        let (mean_period_ms, jitter_ms) = crate::mean_and_sd(&gaps);
        Timing { mean_period_ms, jitter_ms, max_gap_ms: gaps.iter().copied().fold(0.0, f64::max) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hev_protocol::e2e::E2eSender;
    use hev_protocol::messages::PlantEngine;

    fn engine(tx: &mut E2eSender, rpm: f32) -> [u8; 8] {
        let mut m = PlantEngine::new();
        m.set_engine_speed_rpm_saturating(rpm);
        let mut msg = Message::from(m);
        msg.protect(tx);
        *msg.as_bytes()
    }

    #[test]
    fn frames_decode_with_their_checks_and_errors_name_the_frame() {
        let mut d = TraceDecoder::new();
        let mut tx = E2eSender::new();
        let a = engine(&mut tx, 1500.0);
        let ok = d.decode(u32::from(PlantEngine::ID), false, &a).unwrap();
        assert_eq!(ok.e2e, Some(Ok(())));
        let rpm = ok.signals().find(|(s, _)| s.name == "EngineSpeed").map(|(_, v)| v);
        assert_eq!(rpm, Some(Value::Physical(1500.0)));
        // the same frame again: its counter repeats, the E2E check fails
        assert!(d.decode(u32::from(PlantEngine::ID), false, &a).unwrap().e2e_failed());
        // a flipped bit: the CRC fails
        let mut b = engine(&mut tx, 1500.0);
        b[3] ^= 0x10;
        assert!(d.decode(u32::from(PlantEngine::ID), false, &b).unwrap().e2e_failed());
        assert_eq!(d.decode(0x1234_5678, true, &a).unwrap_err().to_string(), "extended ID 12345678: not in the DBC");
        assert!(d.decode(0x7FF, false, &a).unwrap_err().to_string().starts_with("7FF: "));
    }

    #[test]
    fn timing_of_a_message() {
        assert_eq!(Timing::of(&[]), Timing::default());
        assert_eq!(Timing::of(&[1.0]), Timing::default());
        let t = Timing::of(&[0.0, 0.010, 0.020, 0.050]);
        assert!((t.mean_period_ms - 50.0 / 3.0).abs() < 1e-9 && (t.max_gap_ms - 30.0).abs() < 1e-9, "{t:?}");
        assert!(t.jitter_ms > 9.0, "{t:?}");
    }
}

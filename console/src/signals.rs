//! The last good frame of each message on the bus, decoded with the DBC:
//! what the panels show. A frame that fails its E2E check is counted and
//! kept out; one out of its DBC range is counted and shown.
use std::collections::HashMap;
use std::time::{Duration, Instant};

use hev_protocol::Message;
use hev_sim::trace::TraceDecoder;

/// One message's last good frame and its errors.
pub(crate) struct LastFrame {
    /// When it arrived.
    at: Instant,
    msg: Message,
    pub(crate) e2e_errors: u64,
    range_errors: u64,
}

/// Every message seen, by CAN ID.
#[derive(Default)]
pub(crate) struct SignalStore {
    decoder: TraceDecoder,
    frames: HashMap<u16, LastFrame>,
    /// Frames of IDs the DBC does not define (or of the wrong length).
    pub(crate) unknown: u64,
}

impl SignalStore {
    /// Takes a frame that arrived at `now`.
    pub(crate) fn take(&mut self, id: u16, data: &[u8], now: Instant) {
        let Ok(d) = self.decoder.decode(u32::from(id), false, data) else {
            self.unknown += 1;
            return;
        };
        let last =
            self.frames.entry(id).or_insert_with(|| LastFrame { at: now, msg: d.msg, e2e_errors: 0, range_errors: 0 });
        if d.e2e_failed() {
            last.e2e_errors += 1;
            return;
        }
        if d.out_of_range().next().is_some() {
            last.range_errors += 1;
        }
        last.at = now;
        last.msg = d.msg;
    }

    /// A message's last frame while it is fresh: three of its cycles have
    /// not passed without a good one.
    pub(crate) fn fresh(&self, id: u16) -> Option<&Message> {
        let f = self.frames.get(&id)?;
        let cycle = f.msg.spec().cycle_time_ms.max(10) as u64;
        (f.at.elapsed() <= Duration::from_millis(3 * cycle + 50)).then_some(&f.msg)
    }

    /// A signal's physical value, if its message is fresh.
    pub(crate) fn value(&self, id: u16, signal: &str) -> Option<f64> {
        let m = self.fresh(id)?;
        let sig = m.spec().signal(signal)?;
        Some(sig.get_physical(m.as_bytes()))
    }

    /// A signal's value-table name, if its message is fresh and it has one.
    pub(crate) fn choice(&self, id: u16, signal: &str) -> Option<&'static str> {
        let m = self.fresh(id)?;
        let sig = m.spec().signal(signal)?;
        sig.choice(sig.get_raw(m.as_bytes()))
    }

    /// Frames refused by E2E, over every message.
    pub(crate) fn e2e_errors(&self) -> u64 {
        self.frames.values().map(|f| f.e2e_errors).sum()
    }

    /// Frames with a signal outside its DBC range (shown, still taken:
    /// the ECU refuses them, the console shows what the bus carried).
    pub(crate) fn range_errors(&self) -> u64 {
        self.frames.values().map(|f| f.range_errors).sum()
    }

    /// Messages that timed out, by CAN ID, without the node prefix.
    pub(crate) fn stale(&self) -> Vec<&'static str> {
        let mut stale: Vec<(u16, &'static str)> = self
            .frames
            .iter()
            .filter(|(id, _)| self.fresh(**id).is_none())
            .map(|(id, f)| {
                let n = f.msg.spec().name;
                (*id, n.split_once('_').map(|x| x.1).unwrap_or(n))
            })
            .collect();
        stale.sort_unstable();
        stale.into_iter().map(|x| x.1).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hev_protocol::messages::DriverCommand;

    #[test]
    fn frames_out_of_range_and_frames_failing_e2e_are_counted_apart() {
        let mut s = SignalStore::default();
        let data_id = DriverCommand::E2E.map(|c| c.data_id).unwrap_or(0);
        let now = Instant::now();
        // throttle raw 0xFFF (the DBC's range ends at 100 %), counter 0, a good CRC
        let mut out_of_range = [0, 0, 0xFF, 0x0F, 0, 0, 0, 0];
        hev_protocol::e2e::protect(data_id, 0, &mut out_of_range);
        s.take(DriverCommand::ID, &out_of_range, now);
        assert_eq!((s.range_errors(), s.e2e_errors()), (1, 0));
        // the next counter with a flipped CRC
        let mut bad_crc = [0; 8];
        hev_protocol::e2e::protect(data_id, 1, &mut bad_crc);
        bad_crc[0] ^= 0xFF;
        s.take(DriverCommand::ID, &bad_crc, now);
        assert_eq!((s.range_errors(), s.e2e_errors()), (1, 1));
        assert_eq!(s.unknown, 0);
    }
}

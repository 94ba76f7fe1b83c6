//! The bus monitor's figures: per CAN ID its count, and its rate, period
//! and jitter over a sliding window, with the bytes that changed lately.
use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

use hev_protocol::Message;
use hev_sim::trace::Timing;

/// The window for rates, periods and jitter.
const WINDOW: Duration = Duration::from_secs(2);

/// A byte that changed this recently is highlighted.
const CHANGED_FOR: Duration = Duration::from_secs(1);

/// Nodes the monitor filters by (`n` steps through them).
pub(crate) const NODE_FILTERS: [&str; 4] = ["all", "DRIVER", "ECU", "PLANT"];

/// One CAN ID's traffic.
#[derive(Clone, Debug, Default)]
struct IdTraffic {
    count: u64,
    recent: VecDeque<Instant>,
    last_data: Vec<u8>,
    /// When each byte last changed.
    changed_at: [Option<Instant>; 8],
}

/// A row of the bus monitor, as drawn (kept while paused).
#[derive(Clone, Debug, PartialEq)]
pub struct MonitorRow {
    /// CAN ID.
    pub id: u16,
    /// The DBC's name, or "?" for an ID it does not define.
    pub name: &'static str,
    /// Sending node (the DBC's transmitter).
    pub sender: &'static str,
    /// Frames since the console started.
    pub count: u64,
    /// Frames per second over the last 2 s.
    pub rate_hz: f64,
    /// Mean period over the last 2 s, ms.
    pub period_ms: f64,
    /// Standard deviation of the period over the last 2 s, ms.
    pub jitter_ms: f64,
    /// The last payload, hex.
    pub data: String,
    /// Which of its bytes changed in the last second.
    pub changed: Vec<bool>,
}

/// Every ID's traffic since the console started.
#[derive(Default)]
pub(crate) struct TrafficStats {
    ids: BTreeMap<u16, IdTraffic>,
}

impl TrafficStats {
    /// Counts a frame that arrived at `now`.
    pub(crate) fn count(&mut self, id: u16, data: &[u8], now: Instant) {
        let t = self.ids.entry(id).or_default();
        t.count += 1;
        t.recent.push_back(now);
        while t.recent.front().is_some_and(|x| now.duration_since(*x) > WINDOW) {
            t.recent.pop_front();
        }
        for (k, b) in data.iter().enumerate().take(8) {
            if t.last_data.get(k) != Some(b) && t.count > 1 {
                t.changed_at[k] = Some(now);
            }
        }
        t.last_data.clear();
        t.last_data.extend_from_slice(data);
    }

    /// The rows now: every ID seen (sent by `node`, or all), with its
    /// count, and its rate, period and jitter over the window.
    pub(crate) fn rows(&self, node: &str) -> Vec<MonitorRow> {
        let now = Instant::now();
        self.ids
            .iter()
            .filter_map(|(id, t)| {
                let spec = Message::decode_standard(*id, &t.last_data).ok().map(|m| m.spec());
                let (name, sender) = spec.map_or(("?", "?"), |s| (s.name, s.transmitter));
                if node != "all" && sender != node {
                    return None;
                }
                let recent: Vec<&Instant> = t.recent.iter().filter(|x| now.duration_since(**x) <= WINDOW).collect();
                let times_s: Vec<f64> = recent.iter().map(|x| x.duration_since(*recent[0]).as_secs_f64()).collect();
                let Timing { mean_period_ms: period_ms, jitter_ms, .. } = Timing::of(&times_s);
                let changed = (0..t.last_data.len().min(8))
                    .map(|k| t.changed_at[k].is_some_and(|c| now.duration_since(c) <= CHANGED_FOR))
                    .collect();
                Some(MonitorRow {
                    id: *id,
                    name,
                    sender,
                    count: t.count,
                    rate_hz: recent.len() as f64 / WINDOW.as_secs_f64(),
                    period_ms,
                    jitter_ms,
                    data: t.last_data.iter().map(|b| format!("{b:02X}")).collect(),
                    changed,
                })
            })
            .collect()
    }
}
